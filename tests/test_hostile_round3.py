"""Hostile input, round 3: one output never replaces another, modes, fsync, memory, pipes, names, messages, the API.

Each test fails on the code before the fix it guards: the output plan, the one
message writer, the temporary files' names, the memory estimate, the blur's
running sums, the target reader, the API's argument checks.
"""

import json
import os
import resource
import socket
import stat
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import raycast.cli
from raycast.cli import main
from reference import output
from reference.errors import SceneError
from test_cli_hostile import GOOD
from test_hostile_output import _no_work, _one_line

ROOT = Path(__file__).resolve().parents[1]
RAYCAST = [sys.executable, "-m", "raycast"]


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(GOOD)
    return path


# --- 1, 14. one output-path plan: no output replaces another, found before any work ----------------------------

PLANS = {
    "geometry --json onto its Markdown": (["validate", "geometry", "{scene}", "--report", "{R}", "--json",
                                           "{R}/geometry.md"], "--report"),
    "geometry --json onto a picture": (["validate", "geometry", "{scene}", "--report", "{R}", "--json",
                                        "{R}/s_ours.png"], "s_*"),
    "shading --json onto index.md": (["validate", "shading", "{scene}", "--report", "{R}", "--json", "{R}/index.md"],
                                     "index.md"),
    "stability --json onto its table": (["stability", "--report", "{R}", "--json", "{R}/stability.md"], "stability.md"),
    "--report X --json X": (["stability", "--report", "{R}/X", "--json", "{R}/X"], "--report"),
    "spectral --json onto a map": (["spectral", "{scene}", "--report", "{R}", "--json", "{R}/s_delta_e.png"],
                                   "s_delta_e.png"),
    "convergence --json onto a plot": (["convergence", "{scene}", "--report", "{R}", "--json", "{R}/s.png"], "s.png"),
    "convergence: two plots of one name": (["convergence", "{scene}", "{other}", "--report", "{R}"], "one plot"),
    "fit --out onto its loss plot": (["fit", "{scene}", "--scene", "{other}", "--free", "spheres[0].radius", "--out",
                                      "{R}/loss.png", "--report", "{R}"], "loss.png"),
}


@pytest.mark.parametrize("case", PLANS)
def test_two_outputs_that_are_one_file_are_refused_before_any_work(tmp_path, capsys, monkeypatch, scene, case):
    _no_work(monkeypatch)
    argv, words = PLANS[case]
    (tmp_path / "R").mkdir()
    (tmp_path / "R" / "keep.md").write_text("old")
    (tmp_path / "b").mkdir()
    other = tmp_path / "b" / "s.toml"
    other.write_text(GOOD)
    argv = [a.format(scene=scene, other=other, R=tmp_path / "R") for a in argv]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert words in line and ("replace another" in line or "one plot" in line), line
    assert sorted(p.name for p in (tmp_path / "R").iterdir()) == ["keep.md"]


def test_a_command_never_writes_one_file_twice(tmp_path):
    """The plan's net at run time: a second write of a path the command wrote is refused, the first kept."""
    from validation.records import write_text

    with output.protected([]):
        write_text(tmp_path / "a.md", "first")
        with pytest.raises(SceneError, match="wrote it already"):
            write_text(tmp_path / "a.md", "second")
    assert (tmp_path / "a.md").read_text() == "first"


@pytest.mark.parametrize("path, words", [("/dev/stdout", "not a regular file"), ("/proc/x.png", "takes no new file")])
def test_outputs_no_file_can_be_made_at_are_refused_while_parsing(capsys, monkeypatch, scene, path, words):
    """``--json /dev/stdout`` into a pipe and ``-o /proc/x.png`` passed the checks and failed after the work."""
    _no_work(monkeypatch)
    read, write = os.pipe()
    saved = os.dup(1)
    os.dup2(write, 1)
    try:
        code = main(["render", str(scene), "-o", path]) if path.endswith(".png") else \
            main(["validate", "geometry", str(scene), "--json", path])
    finally:
        os.dup2(saved, 1)
        for fd in (read, write, saved):
            os.close(fd)
    assert code == 2
    assert words in _one_line(capsys)


def test_nothing_written_is_said_where_there_was_no_old_file(tmp_path):
    (tmp_path / "out.png").mkdir()
    with pytest.raises(SceneError) as error:
        with output.atomic_path(tmp_path / "out.png") as tmp:
            tmp.write_text("x")
    assert "nothing written" in str(error.value) and "old file" not in str(error.value)


# --- 2. modes: never setuid, setgid or sticky -----------------------------------------------------------------

def test_an_overwritten_file_keeps_its_permission_bits_but_never_setuid_setgid_or_sticky(tmp_path):
    path = tmp_path / "out.md"
    path.write_text("old")
    os.chmod(path, 0o7755)
    with output.atomic_path(path) as tmp:
        tmp.write_text("new")
    assert path.read_text() == "new"
    assert stat.S_IMODE(path.stat().st_mode) == 0o755


# --- 3. fsync before the rename; a killed writer's temporary file removed by the next write -------------------

def test_the_file_and_its_folder_are_synced_around_the_rename(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}"))),
                                                 real_fsync(fd)))
    monkeypatch.setattr(os, "replace", lambda a, b: (events.append(("replace", str(b))), real_replace(a, b)))
    with output.atomic_path(tmp_path / "out.md") as tmp:
        tmp.write_text("x")
    kinds = [kind for kind, _ in events]
    assert kinds == ["fsync", "replace", "fsync"], events
    assert Path(events[0][1]).name.startswith(".out.") and events[2][1] == str(tmp_path)


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_killed_writers_temporary_file_is_removed_by_the_next_write(tmp_path):
    prefix, suffix = output.temporary_name("old.npz", tag=f"{output._host()}-{_dead_pid()}-")
    stale = tmp_path / f"{prefix}abcdefgh{suffix}"
    stale.write_bytes(b"x" * 1000)
    live_prefix, _ = output.temporary_name("old.npz", tag=f"{output._host()}-{os.getpid()}-")
    live = tmp_path / f"{live_prefix}abcdefgh{suffix}"
    live.write_bytes(b"x")
    other_host = tmp_path / f".old.{'0000' if output._host() != '0000' else '0001'}-{_dead_pid()}-abcdefgh.npz"
    other_host.write_bytes(b"x")
    with output.atomic_path(tmp_path / "old.npz") as tmp:
        tmp.write_bytes(b"new")
    assert not stale.exists()
    assert live.exists() and other_host.exists()  # a live writer's, and another machine's, are left alone


def test_a_sigkilled_render_leaves_a_file_the_next_render_removes(tmp_path, scene):
    out = tmp_path / "old.npz"
    code = ("import os, signal, reference.output as o\n"
            f"with o.atomic_path({str(out)!r}) as tmp:\n    tmp.write_bytes(b'x' * 10000)\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n")
    assert subprocess.run([sys.executable, "-c", code]).returncode == -9
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".old.")]
    assert main(["render", str(scene), "-o", str(out)]) == 0
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".old.")]


# --- 4. memory: an estimate before any work; MemoryError in one line; a blur whose cost does not grow ----------

def test_a_render_that_cannot_fit_is_refused_before_any_work(capsys, scene):
    assert main(["render", str(scene), "-o", str(scene.with_suffix(".png")), "--max-memory", "1M"]) == 2
    line = _one_line(capsys)
    assert "needs about" in line and "--max-memory" in line
    assert not scene.with_suffix(".png").exists()


def test_a_16384_render_under_ulimit_v_is_one_line(tmp_path, scene):
    """Under ``ulimit -v 3000000`` a legal 16384^2 render was a 23-line ``_ArrayMemoryError`` traceback."""
    limit = 3_000_000 * 1024

    def limited():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    done = subprocess.run([*RAYCAST, "render", str(scene), "-o", str(tmp_path / "big.png"), "--set",
                           "camera.resolution=[16384, 16384]"], capture_output=True, text=True, preexec_fn=limited,
                          cwd=ROOT)
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.splitlines()) == 1 and "ulimit -v" in done.stderr, done.stderr


def test_memory_error_anywhere_is_one_line(capsys, monkeypatch, scene):
    def exhausted(args):
        np.empty(2**62, np.uint8)

    monkeypatch.setattr(raycast.cli, "run_render", exhausted)
    assert main(["render", str(scene), "-o", str(scene.with_suffix(".png"))]) == 2
    assert "out of memory (unable to allocate" in _one_line(capsys)


def test_the_estimate_grows_with_what_a_render_holds():
    from reference import Bloom, Camera, RenderSettings, Scene
    from reference.memory import peak_bytes

    small = Scene(camera=Camera(resolution=(512, 512)))
    big = Scene(camera=Camera(resolution=(1024, 1024)))
    post = Scene(camera=Camera(resolution=(1024, 1024)), render=RenderSettings(post=(Bloom(),)))
    image = 1024 * 1024 * 3 * 8
    assert peak_bytes(big, ("image",), ".png", "numpy", 1) - peak_bytes(small, ("image",), ".png", "numpy", 1) == \
        3 * 512 * 512 * (24 + 6)
    assert peak_bytes(post, ("image",), "", "numpy", 1) - peak_bytes(big, ("image",), "", "numpy", 1) == image


def _direct_blur(image, axis, radius):
    """The definition: the sum of the 2r + 1 shifted copies, edges repeated, over 2r + 1."""
    pad = [(0, 0)] * image.ndim
    pad[axis] = (radius, radius)
    padded = np.pad(image, pad, mode="edge")
    size = image.shape[axis]
    total = sum(np.take(padded, np.arange(k, k + size), axis=axis) for k in range(2 * radius + 1))
    return total / image.dtype.type(2 * radius + 1)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("radius", [1, 2, 5, 40, 300])
def test_the_running_sum_blur_is_the_direct_mean_within_its_rounding(dtype, radius):
    from reference.post import box_blur

    rng = np.random.default_rng(radius)
    image = (rng.random((37, 23, 3)) ** 3 * 100).astype(dtype)
    w = 2 * radius + 1
    for axis in (0, 1):
        ours, direct = box_blur(image, axis, radius), _direct_blur(image.astype(np.float64), axis, radius)
        assert ours.dtype == dtype
        # both sum w positive values: each within (w - 1) u of the exact sum, relative
        bound = 2 * (w + 1) * np.finfo(dtype).eps / 2 * direct
        assert np.all(np.abs(ours - direct) <= bound), np.max(np.abs(ours - direct) / bound)


def test_the_blur_and_bloom_hold_one_image_beside_the_input():
    """The box blur of radius r held 2r + 1 shifted copies in flight and a padded copy (3 images and more)."""
    from reference import Bloom
    from reference.post import bloom, box_blur

    image = np.random.default_rng(0).random((1024, 1024, 3))
    for run in (lambda: box_blur(image, 0, 64), lambda: bloom(image, Bloom(radius=64))):
        tracemalloc.start()
        run()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < 1.3 * image.nbytes, peak / image.nbytes


def test_the_blurred_figure_is_byte_identical_to_the_committed_one():
    """The running sums change a blur's last bits at most: Figure 10's 8-bit pixels stay as committed."""
    from PIL import Image

    from reference import load_scene, render
    from reference.encoding import encode_8bit

    image = render(load_scene(ROOT / "figures/scenes/fig10_zoom_blur.toml"), outputs=("image",), progress=False).image
    committed = np.asarray(Image.open(ROOT / "figures/out/fig10_zoom_blur.png").convert("RGB"))
    assert np.array_equal(encode_8bit(image), committed)


# --- 5, 6, 13. one writer: a closed pipe changes nothing but itself; control characters and non-UTF-8 names ----

def test_every_line_goes_through_the_one_writer_escaped(capsys, monkeypatch, scene):
    def noisy(args):
        print("title \x1b]0;owned\x07 done")
        print("name \udcff\x1b[31m", file=sys.stderr)
        return 0

    monkeypatch.setattr(raycast.cli, "run_render", noisy)
    assert main(["render", str(scene), "-o", str(scene.with_suffix(".png"))]) == 0
    captured = capsys.readouterr()
    assert captured.out == "title \\x1b]0;owned\\x07 done\n"
    assert captured.err == "name \\udcff\\x1b[31m\n"


class _ClosedPipe:
    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")

    def fileno(self):
        raise ValueError("no fd")


def test_a_closed_pipe_changes_neither_the_files_nor_the_exit_code(monkeypatch, tmp_path, scene):
    written = tmp_path / "r.md"

    def run(args):
        for _ in range(3):
            print("pass")
        output.atomic_path  # the work goes on after the reader has gone
        from validation.records import write_text
        write_text(written, "report")
        return 1

    monkeypatch.setattr(raycast.cli, "run_render", run)
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    assert main(["render", str(scene), "-o", str(scene.with_suffix(".png"))]) == 1
    assert written.read_text() == "report"


def _fit_target(tmp_path, scene) -> Path:
    target = tmp_path / "t.npz"
    assert main(["render", str(scene), "-o", str(target)]) == 0
    return target


def test_fit_into_a_closed_pipe_with_a_non_utf8_hostile_name_in_the_c_locale(tmp_path, scene):
    """``fit ... | true`` exited 1 without its scene; a name not UTF-8 crashed the writer; an OSC sequence in a
    name reached the scene's header raw, which its own ``render`` refuses."""
    target = _fit_target(tmp_path, scene)
    hostile = os.fsencode(tmp_path) + b"/t\xff\x1b]0;x\x07.npz"
    os.rename(target, hostile)
    out = tmp_path / "fit.toml"
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0"}
    child = subprocess.Popen([*map(os.fsencode, RAYCAST), b"fit", hostile, b"--scene", os.fsencode(scene),
                              b"--free", b"spheres[0].radius", b"--steps", b"1", b"--out", os.fsencode(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=ROOT)
    child.stdout.close()
    err = child.stderr.read().decode("ascii", "replace")
    assert child.wait() == 0, err
    assert err == ""
    assert main(["render", str(out), "-o", str(tmp_path / "again.png")]) == 0
    assert "\\x1b]0;x\\x07" in out.read_text(encoding="utf-8")


def test_a_report_naming_a_file_not_utf8_is_written(tmp_path):
    from validation.records import write_text

    write_text(tmp_path / "r.md", "scene s\udcff.toml: pass\n")
    assert (tmp_path / "r.md").read_text(encoding="utf-8") == "scene s\\udcff.toml: pass\n"


# --- 7. a manifest number beyond float64; a variant that cannot run here -----------------------------------------

@pytest.mark.parametrize("number", ["Infinity", "1e400", "-Infinity"])
def test_a_manifest_number_beyond_range_is_an_unreadable_manifest(tmp_path, number):
    from figures.build import MANIFEST, find_figures, read_manifest

    (tmp_path / MANIFEST).write_text('{"figures": [{"number": %s}]}' % number)
    assert read_manifest(tmp_path, find_figures()) == {}


def test_a_cuda_variant_without_cuda_is_one_line():
    from validation.mitsuba.variant import built_variants, use_variant

    if "cuda_ad_rgb" not in built_variants():
        pytest.skip("this Mitsuba build has no cuda_ad_rgb")
    try:
        use_variant("cuda_ad_rgb")
    except SceneError as error:
        assert str(error).startswith("--variant: cuda_ad_rgb cannot run on this machine: ")
        assert "\n" not in str(error)
    else:
        pytest.skip("CUDA runs here")


# --- 8. the Python API ---------------------------------------------------------------------------------------

def test_zero_dimensional_arrays_are_numbers():
    from reference import Sphere

    sphere = Sphere(center=(0, 0, 5), radius=1, ambient=np.array(0.5), albedo=np.array(0.3))
    assert sphere.ambient == (0.5, 0.5, 0.5)
    assert [float(a) for a in sphere.albedo] == [0.3, 0.3, 0.3]


@pytest.fixture(scope="module")
def drjit_scene():
    from reference import load_scene

    return load_scene(ROOT / "docs/examples/example.toml", ["camera.resolution=[8, 8]", "render.backend=drjit"])


def _mse(image):
    import drjit as dr

    return dr.mean(dr.square(image), axis=None).array


@pytest.mark.parametrize("case, words", [
    (lambda s, g: g(s, _mse, ["spheres[0].center[7]"]), "spheres[0].center has 3 components"),
    (lambda s, g: g(s, _mse, []), "fields must name at least one field"),
    (lambda s, g: g(s, _mse, "spheres[0].radius"), "fields must be a sequence"),
    (lambda s, g: g(s, _mse, ["spheres[0].radius"], where="bogus"), "where must be"),
    (lambda s, g: g(s, lambda image: image.array, ["spheres[0].radius"]), "loss must return one number, got 192"),
], ids=["component 7", "no field", "a string", "where", "a loss of many values"])
def test_gradient_refuses_each_argument_by_name(drjit_scene, monkeypatch, case, words):
    import reference.drjit_backend.gradients as kernel
    from reference import gradient

    renders = []
    real = kernel.image_tensor
    monkeypatch.setattr(kernel, "image_tensor", lambda *a, **k: (renders.append(1), real(*a, **k))[1])
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        case(drjit_scene, gradient)
    assert len(renders) <= 1 and ("loss" in words or not renders)  # refused before any render, but the loss's


def test_save_refuses_what_it_would_write_wrongly(tmp_path):
    from reference import Camera, Scene, Sphere, render, save

    scene = Scene(camera=Camera(resolution=(4, 4)), spheres=[Sphere(center=(0, 0, 5), radius=1)])
    image = render(scene, outputs=("image",))
    for call, words in [(lambda: save(render(scene, outputs=("z",)), tmp_path / "x.png"), "has no image"),
                        (lambda: save(image, tmp_path / "x.png", "sRGB"), "'linear' or 'srgb', got 'sRGB'"),
                        (lambda: save(image, tmp_path / "x.exr", "srgb"), "applies to .png only"),
                        (lambda: save("image", tmp_path / "x.png"), "must be a RenderResult")]:
        with pytest.raises(ValueError, match=words):
            call()
    assert list(tmp_path.iterdir()) == []


def test_render_reads_a_generator_of_outputs_once():
    from reference import Camera, Scene, Sphere, render

    scene = Scene(camera=Camera(resolution=(4, 4)), spheres=[Sphere(center=(0, 0, 5), radius=1)])
    result = render(scene, outputs=(name for name in ("image", "z")))
    assert result.image is not None and result.z is not None


# --- 10. EXR range ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("value, words", [(1e39, "which would be inf"), (1e-50, "which would be 0")])
def test_values_float32_cannot_hold_are_refused_for_exr(tmp_path, value, words):
    image = np.full((2, 3, 3), value)
    with pytest.raises(SceneError, match=words):
        output.write_exr(tmp_path / "x.exr", image)
    assert list(tmp_path.iterdir()) == []
    output.write_exr(tmp_path / "ok.exr", np.full((2, 3, 3), 3e38))


# --- 12. fit targets -------------------------------------------------------------------------------------------

def test_a_16_bit_grey_png_target_keeps_its_values(tmp_path):
    from PIL import Image

    from raycast.targets import read_target

    Image.fromarray(np.full((4, 5), 16384, np.uint16)).save(tmp_path / "t.png")
    image = read_target(tmp_path / "t.png", shape=(4, 5))
    assert image.shape == (4, 5, 3) and np.allclose(image, 16384 / 65535)


@pytest.mark.parametrize("array, words", [(np.ones((2, 2, 3), complex), "complex128"),
                                          (np.ones((2, 2, 3), bool), "bool")])
def test_npz_targets_of_values_that_are_not_real_numbers_are_refused(tmp_path, array, words):
    from raycast.targets import read_target

    np.savez(tmp_path / "t.npz", image=array)
    with pytest.raises(SceneError, match=words):
        read_target(tmp_path / "t.npz")


@pytest.mark.parametrize("channels", ["RGBA", "Y"])
def test_rgba_and_y_exr_targets_are_read(tmp_path, channels):
    import OpenEXR

    from raycast.targets import read_target

    pixels = np.full((3, 4, 4), 0.25, np.float32)
    pixels[..., 3] = 1
    data = pixels if channels == "RGBA" else np.ascontiguousarray(pixels[..., 0])
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                      {channels: data}) as exr:
        exr.write(str(tmp_path / "t.exr"))
    assert np.array_equal(read_target(tmp_path / "t.exr", shape=(3, 4)), np.full((3, 4, 3), 0.25))


def test_an_npy_named_npz_is_one_line(tmp_path):
    from raycast.targets import read_target

    np.save(tmp_path / "t.npy", np.ones((2, 2, 3)))
    os.rename(tmp_path / "t.npy", tmp_path / "t.npz")
    with pytest.raises(SceneError, match="a single .npy array named .npz"):
        read_target(tmp_path / "t.npz")


def _png_header_only(path: Path, width: int, height: int) -> None:
    """A PNG signature and header claiming ``width x height`` RGB pixels, and no pixels: only a header can be read."""
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk)


def _npz_header_only(path: Path, shape) -> None:
    """An NPZ whose ``image.npy`` has the header of ``shape`` float64 values, and 16 bytes of them."""
    import io
    import zipfile

    entry = io.BytesIO()
    np.lib.format.write_array_header_1_0(entry, {"descr": "<f8", "fortran_order": False, "shape": shape})
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("image.npy", entry.getvalue() + bytes(16))


def test_a_target_of_the_wrong_size_is_refused_from_its_header(tmp_path):
    """A small PNG of 12000^2 pixels cost 24 s and 4.4 GB before its size was compared, and an NPZ that inflates
    to gigabytes was decoded: here each has a header and no pixels, so only the header can be what is read."""
    from raycast.targets import read_target

    _png_header_only(tmp_path / "t.png", 12000, 12000)
    _npz_header_only(tmp_path / "t.npz", (30000, 30000, 3))
    with pytest.raises(SceneError, match="is 12000 x 12000 pixels, the scene renders 8 x 8"):
        read_target(tmp_path / "t.png", shape=(8, 8))
    with pytest.raises(SceneError, match="is 30000 x 30000 pixels, the scene renders 8 x 8"):
        read_target(tmp_path / "t.npz", shape=(8, 8))


def test_a_field_freed_twice_in_two_spellings_is_refused(tmp_path, capsys, scene):
    target = _fit_target(tmp_path, scene)
    capsys.readouterr()
    assert main(["fit", str(target), "--scene", str(scene), "--free", "spheres[00].radius", "spheres[0].radius",
                 "--out", str(tmp_path / "fit.toml")]) == 2
    assert "freed more than once" in _one_line(capsys)


# --- 15. NOT TESTED has its own exit code -----------------------------------------------------------------------

def test_not_tested_is_exit_code_3_documented_once():
    from reference.errors import EXIT_NOT_TESTED

    assert EXIT_NOT_TESTED == 3
    assert "3 not tested" in (ROOT / "docs/cli.md").read_text(encoding="utf-8")


# --- 17. noise -------------------------------------------------------------------------------------------------

def test_an_unusable_home_says_nothing(tmp_path, scene):
    env = {**os.environ, "HOME": "/proc/version"}
    env.pop("MPLCONFIGDIR", None)
    done = subprocess.run([*RAYCAST, "render", str(scene), "-o", str(tmp_path / "o.png"), "--set",
                           "render.backend=drjit"], capture_output=True, text=True, env=env, cwd=ROOT)
    assert done.returncode == 0 and done.stderr == "" and done.stdout == "", (done.stdout, done.stderr)


@pytest.mark.parametrize("argv", [["render", "", "-o", "x.png"], ["validate", "geometry", ""]])
def test_an_empty_scene_name_is_named_as_empty(capsys, argv):
    assert main(argv) == 2
    assert 'argument SCENE: "" (an empty name names no file)' in _one_line(capsys)


def test_an_output_that_begins_with_a_dash_is_a_value(tmp_path, monkeypatch, scene):
    monkeypatch.chdir(tmp_path)
    assert main(["render", str(scene), "-o", "-.png"]) == 0
    assert (tmp_path / "-.png").stat().st_size > 0


def test_a_black_scene_named_not_in_utf8_plots_without_a_word(tmp_path):
    """matplotlib said "Data has no positive values" for a scene every method renders exactly (RMSE 0), and a
    file name not UTF-8 in the title crashed the plot."""
    import warnings

    from validation.convergence import plot

    points = [{"method": method, "precision_or_variant": "float64", "seconds": 0.01 * spp, "samples_per_pixel": spp,
               "rmse": 0.0} for method in ("numpy", "mitsuba") for spp in (1, 4, 16)]
    result = {"scene": "bl\udcffack.toml", "resolution": [8, 8], "points": points, "s_vs_2s_rmse": 0.0,
              "ground_truth_samples": 64}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plot(result, tmp_path / "black.png")
    assert (tmp_path / "black.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_validate_report_of_a_scene_named_not_in_utf8_is_written(tmp_path):
    """``validate --report`` printed "pass", then crashed in matplotlib on the name of a file not UTF-8."""
    from collections import namedtuple

    from validation.report_pictures import Pictures, write_index

    ours = np.zeros((6, 8, 3))
    theirs = ours.copy()
    theirs[2, 2] = 0.9
    pictures = Pictures(ours, theirs, np.abs(theirs - ours).max(axis=-1), np.zeros((6, 8), int), {},
                        "absolute error", "pixel centres")
    check = namedtuple("Check", "summary pictures")({"passed": True}, pictures)
    write_index(tmp_path, "shading", {"v\udcffx": check}, lambda name, s: f"{name}: pass")
    assert "v\\udcffx: pass" in (tmp_path / "index.md").read_text(encoding="utf-8")
    assert os.fsencode(tmp_path / "v\udcffx_difference.png").endswith(b"v\xffx_difference.png")
    assert (tmp_path / "v\udcffx_difference.png").is_file()


def test_figures_that_cannot_fit_are_refused_before_any_work(tmp_path, capsys, monkeypatch):
    _no_work(monkeypatch)
    assert main(["figures", "--out", str(tmp_path / "figs"), "--only", "1", "--max-memory", "10M"]) == 2
    assert "needs about" in _one_line(capsys)
    assert not (tmp_path / "figs").exists() or not any((tmp_path / "figs").iterdir())
