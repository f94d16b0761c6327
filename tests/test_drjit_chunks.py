"""The drjit backend's render in chunks of pixel rows (reference.memory.CHUNK_SAMPLES): the same
outputs as one launch, bit for bit; a render of 134 million samples that used to die with SIGSEGV; a shadow
step whose hit points are not finite, inside its grid; and the bench's command row leaving no file behind."""

import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

drjit = pytest.importorskip("drjit", reason="drjit is not installed")

import reference  # noqa: E402
from reference import load_scene, memory  # noqa: E402
import reference.drjit_backend  # noqa: E402,F401

ROOT = Path(__file__).resolve().parents[1]
#: The module (the package's ``render`` is its function).
drjit_render = sys.modules["reference.drjit_backend.render"]


@pytest.mark.parametrize("path, settings", [
    ("figures/scenes/fig01_two_spheres.toml", ["render.samples=3", "render.shadows=true"]),
    ("figures/scenes/fig10_zoom_blur.toml", ["render.samples=2", "render.precision=float32"]),
])
def test_chunks_of_rows_give_the_whole_image_bit_for_bit(monkeypatch, path, settings):
    scene = load_scene(ROOT / path, ["camera.resolution=[37, 29]", "render.backend=drjit", *settings])
    whole = reference.render(scene)
    # 4 rows of 29 pixels of s^2 samples a launch, plus a few: chunks of 4 rows and a last one of 1
    s = scene.render.samples
    monkeypatch.setattr(memory, "CHUNK_SAMPLES", 4 * 29 * s * s + 3)
    launches = []
    evaluate = drjit_render._evaluate
    monkeypatch.setattr(drjit_render, "_evaluate", lambda *a: launches.append(a[-1]) or evaluate(*a))
    chunked = reference.render(scene)
    assert launches[:2] == [(0, 4), (4, 4)] and launches[-1] == (36, 1) and len(launches) == 10
    for name in ("image", "z", "sphere", "normal"):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole, name), err_msg=name)


@pytest.mark.slow
def test_134_million_samples_render_in_chunks(tmp_path):
    # 1448^2 pixels at samples = 8: one launch took 3.4 GB and died with SIGSEGV (exit 139, nothing on stderr)
    done = subprocess.run([sys.executable, "-m", "raycast", "render", str(ROOT / "figures/scenes/fig01_two_spheres.toml"),
                           "-o", str(tmp_path / "big.png"), "--set", "camera.resolution=[1448, 1448]",
                           "--set", "render.samples=8", "--set", "render.backend=drjit"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "big.png").stat().st_size > 0


def test_a_point_not_finite_stays_inside_the_shadow_grid():
    # an overflowed hit point's projection: the cell index is clamped, whatever the scene checks upstream promise
    from reference.drjit_backend.device import types
    from reference.drjit_backend.kernel import grid_cell
    from reference.drjit_backend.scene_arrays import Grid

    T = types("float32", "llvm")
    inf, nan = float("inf"), float("nan")
    u = T.Float([inf, -inf, nan, 0.5, 1e30, -1e30, 3.5, inf])
    v = T.Float([0.5, nan, nan, inf, -inf, 1e30, 2.5, inf])
    grid = Grid(None, None, drjit.opaque(T.Float, 0.0), drjit.opaque(T.Float, 0.0), drjit.opaque(T.Float, 1.0), 4)
    assert grid_cell(T, u, v, grid).numpy().tolist() == [12, 0, 0, 3, 12, 3, 14, 15]


def test_the_bench_command_row_leaves_no_file_behind(monkeypatch, tmp_path):
    from validation import bench

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    scene = bench.with_resolution(load_scene(bench.fig1_path()), 8)
    call, _ = bench._command_line().prepare(scene)
    call()
    call()
    assert list(tmp_path.iterdir()) == []
