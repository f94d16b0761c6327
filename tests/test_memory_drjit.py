"""The drjit backend's memory estimate (reference.memory): one chunk of samples in flight, not the whole image,
and still at least the peak resident set a fresh ``raycast render`` process measures."""

from pathlib import Path

import pytest

pytest.importorskip("drjit", reason="drjit is not installed")

from reference import load_scene, memory  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIG1 = ROOT / "figures/scenes/fig01_two_spheres.toml"


def _scene(size: int, samples: int, *settings):
    return load_scene(FIG1, [f"camera.resolution=[{size}, {size}]", f"render.samples={samples}",
                             "render.backend=drjit", *settings])


def test_the_samples_in_flight_are_one_chunk():
    # 1448^2 at 8^2 samples: 134 million samples, rendered 2^21 at a time (whole rows of 1448 x 64 samples)
    scene = _scene(1448, 8)
    rows = memory.chunk_rows(1448, 8)
    assert rows == memory.CHUNK_SAMPLES // (1448 * 64) and rows * 1448 * 64 <= memory.CHUNK_SAMPLES
    assert memory.drjit_samples_in_flight(scene) == rows * 1448 * 64
    assert memory.drjit_samples_in_flight(_scene(64, 2)) == 64 * 64 * 4  # fewer rows than a chunk: the image
    # the render that peaked at 307 MB (tests/test_drjit_chunks.py) is not refused at 1 GiB, as the whole
    # image's 3.2 GB of samples was
    assert memory.peak_bytes(scene, ("image",), ".png", "drjit") < 2**30


@pytest.mark.parametrize("suffix, size, samples, settings", [
    (".png", 1024, 2, ()),  # two chunks of 512 rows
    (".npz", 1024, 2, ()),  # every output, in chunks
    (".png", 512, 1, ("render.precision=float32",)),  # one launch
])
def test_the_estimate_bounds_the_measured_peak(suffix, size, samples, settings, tmp_path):
    from validation import bench

    overrides = ["render.backend=drjit", f"render.samples={samples}", *settings]
    # with an empty kernel cache (a fresh HOME), the larger peak: LLVM compiles the kernel in the process
    peak = bench.run_command(FIG1, suffix, size, overrides, home=str(tmp_path))["peak"]
    scene = _scene(size, samples, *settings)
    estimate = memory.peak_bytes(scene, ("image", "z", "sphere", "normal") if suffix == ".npz" else ("image",),
                                 suffix, "drjit")
    # an upper bound (the check refuses no render that fits), and not one so loose that it refuses a fitting one
    assert peak <= estimate <= 1.6 * peak, (peak / 2**20, estimate / 2**20)
