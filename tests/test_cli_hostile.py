"""Hostile input and quiet success: never a traceback, every argument checked before the work.

Each bad input ends with exit code 2, one line on stderr and no output file;
each good run exits 0 with its file and at most one ``notice:`` line.
"""

import json
import math
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from raycast.cli import build_parser, main
from reference.scenefile import MAX_FILE_BYTES, MAX_NESTING

GOOD = """
[camera]
resolution = [8, 8]
[[spheres]]
center = [0, 0, 5]
radius = 1
[[lights]]
direction = [1, 1, -1]
"""


def render(folder: Path, capsys, text, out_name="out.png", extra=()):
    """``raycast render`` of ``text`` into ``folder``: exit code, stderr lines, the output path."""
    scene = folder / "scene.toml"
    scene.write_bytes(text if isinstance(text, bytes) else textwrap.dedent(text).encode("utf-8"))
    out = folder / out_name
    code = main(["render", str(scene), "-o", str(out), *extra])
    return code, capsys.readouterr().err.splitlines(), out


def assert_refused(code, lines, out, *words):
    """Exit 2, one line holding ``words``, no output file and no temporary file beside it."""
    assert code == 2, lines
    assert len(lines) == 1, lines
    for word in words:
        assert word in lines[0], lines[0]
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]


# --- 1, 2, 8: what a scene file may hold -----------------------------------------------------------

HOSTILE_FILES = {
    # name: (scene text or bytes, words expected in the one line)
    "integer beyond float": (GOOD + "[[spheres]]\ncenter = [0, 0, 5]\nradius = 1" + "0" * 400,
                             ["spheres[1].radius", "integer of 401 digits", "float range"]),
    "integer beyond Python's digits": (GOOD + "[[spheres]]\ncenter = [0, 0, 5]\nradius = 1" + "0" * 5000,
                                       ["more than 4300 digits"]),
    "integer resolution beyond float": ("[camera]\nresolution = [1" + "0" * 400 + ", 4]",
                                        ["camera.resolution[0]", "between 1 and 65536", "401 digits"]),
    "arrays 500 deep": ("[[spheres]]\ncenter = " + "[" * 500 + "]" * 500, ["nested deeper"]),
    "arrays 40 deep": ("[[spheres]]\ncenter = " + "[" * 40 + "]" * 40, ["spheres[0].center[0]", "nested deeper"]),
    "inline tables 500 deep": ("v = " + "{a = " * 500 + "1" + "}" * 500, ["nested deeper"]),
    "byte-order mark and a mistake": (b"\xef\xbb\xbf[camera]\nfocal_length = 0\n", ["camera.focal_length", "> 0"]),
    "not UTF-8": (b"[camera]\nfocal_length = \xff\n", ["not UTF-8"]),
    "a long list is cut": ("[[spheres]]\ncenter = [" + ", ".join(["1"] * 5000) + "]\nradius = 1",
                           ["list of 3 numbers", "(5000 entries)"]),
}


@pytest.mark.parametrize("name", HOSTILE_FILES)
def test_hostile_scene_file(tmp_path, capsys, name):
    text, words = HOSTILE_FILES[name]
    code, lines, out = render(tmp_path, capsys, text)
    assert_refused(code, lines, out, *words)
    assert len(lines[0]) < 300


def test_a_byte_order_mark_is_skipped(tmp_path, capsys):
    code, lines, out = render(tmp_path, capsys, b"\xef\xbb\xbf" + GOOD.encode())
    assert (code, lines) == (0, []) and out.exists()


@pytest.mark.parametrize("lists, words", [(MAX_NESTING - 3, "spheres[0].center: must be a list of 3 numbers"),
                                          (MAX_NESTING - 2, "nested deeper than 16 levels")])
def test_nesting_up_to_the_limit_is_read_and_checked_as_a_value(tmp_path, capsys, lists, words):
    nested = "[" * lists + "1" + "]" * lists  # the number is 3 + lists deep: the file, [[spheres]], its table, center
    code, lines, out = render(tmp_path, capsys, f"[[spheres]]\ncenter = {nested}\nradius = 1")
    assert_refused(code, lines, out, words)


def test_scene_files_are_read_with_a_bounded_read(tmp_path, capsys):
    big = tmp_path / "big.toml"
    with open(big, "wb") as handle:
        handle.truncate(MAX_FILE_BYTES + 1)
    out = tmp_path / "out.png"
    assert main(["render", str(big), "-o", str(out)]) == 2
    assert capsys.readouterr().err == f"{big}: larger than 16 MiB, the most a scene file may be\n"
    if os.path.exists("/dev/zero"):
        assert main(["render", "/dev/zero", "-o", str(out)]) == 2
        assert "larger than 16 MiB" in capsys.readouterr().err and not out.exists()


def test_a_folder_as_the_scene(tmp_path, capsys):
    assert main(["render", str(tmp_path), "-o", str(tmp_path / "out.png")]) == 2
    assert capsys.readouterr().err == f"{tmp_path}: is a folder, not a scene file\n"


@pytest.mark.parametrize("value, words", [
    ("1" + "0" * 400, ["integer of 401 digits"]),
    ("1" + "0" * 5000, ["more than 4300 digits"]),
    ("[" * 500 + "]" * 500, ["nested deeper"]),
    ("-1", ["spheres[0].radius: must be > 0, got -1"]),
])
def test_hostile_override_is_named_against_the_override(tmp_path, capsys, value, words):
    code, lines, out = render(tmp_path, capsys, GOOD, extra=["--set", f"spheres[0].radius={value}"])
    assert_refused(code, lines, out, *words)
    assert lines[0].startswith("--set spheres[0].radius=")


# --- 5: directions of any length --------------------------------------------------------------------


@pytest.mark.parametrize("length", [1e200, 1e-200, 5e-324, 1.7e308])
def test_directions_of_extreme_length_are_unit_vectors(length):
    import reference

    assert reference.Light(direction=(length, 0.0, 0.0)).direction == (1.0, 0.0, 0.0)
    assert reference.Light(direction=(0.0, -length, length)).direction == pytest.approx(
        (0.0, -math.sqrt(0.5), math.sqrt(0.5)), rel=1e-15)
    assert reference.Stripes(axis=(0.0, 0.0, length)).axis == (0.0, 0.0, 1.0)


def test_a_tiny_light_direction_renders_as_the_unit_one(tmp_path, capsys):
    unit = render(tmp_path, capsys, GOOD, out_name="unit.npz")
    tiny = render(tmp_path, capsys, GOOD.replace("direction = [1, 1, -1]", "direction = [1e-200, 1e-200, -1e-200]"),
                  out_name="tiny.npz")
    assert unit[0] == tiny[0] == 0
    np.testing.assert_allclose(np.load(unit[2])["image"], np.load(tiny[2])["image"], rtol=1e-14, atol=0)


# --- 3, 4, 8: every argument and output path checked while parsing ----------------------------------

COMMANDS = {
    # every subcommand with an output option: (argv before the option, the option)
    "render -o": (["render", "scene.toml"], "-o"),
    "figures --out": (["figures"], "--out"),
    "validate geometry --json": (["validate", "geometry", "scene.toml"], "--json"),
    "validate geometry --report": (["validate", "geometry", "scene.toml"], "--report"),
    "validate shading --json": (["validate", "shading", "scene.toml"], "--json"),
    "validate shading --report": (["validate", "shading", "scene.toml"], "--report"),
    "convergence --json": (["convergence", "scene.toml"], "--json"),
    "convergence --report": (["convergence", "scene.toml"], "--report"),
    "stability --json": (["stability"], "--json"),
    "stability --report": (["stability"], "--report"),
    "bench --json": (["bench"], "--json"),
}


def _bad_paths(folder: Path, option: str) -> dict:
    """Output paths that cannot be written: a folder where a file goes, a file where a folder goes, a missing folder."""
    (folder / "a_folder").mkdir()
    (folder / "a_file.png").write_text("keep me")
    suffix = ".png" if option == "-o" else ".json"
    wants_folder = option in ("--report", "--out")
    return {
        "wrong kind": str(folder / ("a_file.png" if wants_folder else "a_folder")),
        "missing folder": str(folder / "missing" / f"x{suffix}") if not wants_folder else str(folder / "a_file.png" / "x"),
        "trailing slash": str(folder / f"x{suffix}") + "/" if not wants_folder else str(folder / "a_file.png") + "/",
    }


@pytest.mark.parametrize("command", COMMANDS)
def test_output_paths_are_checked_before_any_work(tmp_path, capsys, monkeypatch, command):
    import importlib

    import raycast.cli

    def no_work(module):
        raise AssertionError(f"{command}: {module} imported before its arguments were checked")

    monkeypatch.setattr(raycast.cli, "importlib", type("NoImport", (), {"import_module": staticmethod(no_work)}))
    before, option = COMMANDS[command]
    for kind, path in _bad_paths(tmp_path, option).items():
        code = main([*before, option, path])
        lines = capsys.readouterr().err.splitlines()
        assert code == 2 and len(lines) == 1, (kind, lines)
        assert lines[0].startswith(f"raycast {' '.join(a for a in before if not a.endswith('.toml'))}: argument "), lines
        assert "cannot write" in lines[0], (kind, lines)
        assert (tmp_path / "a_file.png").read_text() == "keep me"
        assert not (tmp_path / "missing").exists()
    assert importlib  # the real module is untouched outside raycast.cli


@pytest.mark.parametrize("spp, words", [("0", "between 1 and 65536, got 0"), ("-4", "between 1 and 65536, got -4"),
                                        ("3", "must be a square"), ("10", "nearest are 9 and 16"),
                                        ("x", "must be an integer")])
def test_validate_shading_spp_is_a_positive_square(capsys, spp, words):
    assert main(["validate", "shading", "scene.toml", f"--spp={spp}"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and words in lines[0] and lines[0].startswith("raycast validate shading: argument --spp: ")


def test_spp_squares_are_accepted():
    parser = build_parser()
    assert [parser.parse_args(["validate", "shading", "s.toml", "--spp", v]).spp for v in ("1", "16", "65536")] == [
        1, 16, 65536]


@pytest.mark.parametrize("argv, words", [
    (["stability", "--resolution", "0"], "argument --resolution: must be between 1 and 4096, got 0"),
    (["convergence", "s.toml", "--resolution", "-3"], "argument --resolution: must be between 1 and 4096, got -3"),
    (["render", "s.toml"], "required: -o/--out"),
    (["render", "s.toml", "-o", "x.png", "--encode", "gamma"], "invalid choice: 'gamma'"),
    (["nonsense"], "invalid choice: 'nonsense'"),
])
def test_usage_errors_are_one_line(capsys, argv, words):
    assert main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and words in lines[0] and lines[0].endswith("--help)")


@pytest.mark.parametrize("suffix", [".exr", ".npz"])
def test_encode_is_refused_for_linear_formats(tmp_path, capsys, suffix):
    code, lines, out = render(tmp_path, capsys, GOOD, out_name=f"out{suffix}", extra=["--encode", "srgb"])
    assert_refused(code, lines, out, f"--encode srgb: applies to .png only, not {suffix}")


def test_version(capsys):
    from importlib.metadata import version

    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"raycast {version('raycast-reference')}\n"


def _subparsers(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                yield from _subparsers(sub)


def test_every_help_describes_its_command_and_every_argument():
    top = build_parser()
    assert "``" not in top.format_help()
    commands = dict(_subparsers(top))
    assert {"render", "figures", "validate", "geometry", "shading", "convergence", "stability", "bench"} <= set(commands)
    for name, parser in commands.items():
        assert parser.description and len(parser.description) > 40, name
        for action in parser._actions:
            if action.dest not in ("help", "kind"):
                assert action.help, f"{name} {action.dest} has no help"
    resolution = next(a for a in commands["figures"]._actions if a.dest == "resolution")
    assert "default" in resolution.help


# --- 6: figures at another resolution -----------------------------------------------------------


def test_figures_at_another_resolution_never_touch_the_committed_set(monkeypatch, tmp_path, capsys):
    from figures import build

    committed = tmp_path / "out"
    committed.mkdir()
    (committed / "manifest.json").write_text("committed")
    monkeypatch.setattr(build, "OUT", committed)
    assert build.default_out(None) == committed
    assert main(["figures", "--only", "7", "--resolution", "8"]) == 0
    assert (committed / "manifest.json").read_text() == "committed" and len(list(committed.iterdir())) == 1
    written = json.loads((tmp_path / "out-8" / "manifest.json").read_text())
    assert [e["resolution"] for e in written["figures"]] == [[8, 8]]
    assert "figures/out-8" in capsys.readouterr().out.replace(str(tmp_path), "figures")


def test_the_resolution_folders_are_ignored_by_git():
    root = Path(__file__).resolve().parents[1]
    assert "/figures/out-*/" in (root / ".gitignore").read_text().splitlines()


# --- 7: quiet success ---------------------------------------------------------------------------------


def test_srgb_encoding_is_quiet(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(GOOD)
    done = subprocess.run([sys.executable, "-m", "raycast", "render", str(scene), "-o", str(tmp_path / "o.png"),
                           "--encode", "srgb"], capture_output=True, text=True)
    assert (done.returncode, done.stderr, done.stdout) == (0, "", "")


OVERFLOWING = {
    "focal length 1e-300": ["camera.focal_length=1e-300"],
    "centre at 1e200": ["spheres[0].center=[0, 0, 1e200]", "spheres[0].radius=1e199"],
    "intensities 1.7e308": ["lights[0].intensity=1.7e308", "lights[1]={direction = [0.3, -1, -1], intensity = 1.7e308}",
                        "render.dynamic_range=1"],
}


@pytest.mark.parametrize("numerics", ["report", "stable"])
@pytest.mark.parametrize("case", OVERFLOWING)
def test_overflowing_scenes_say_at_most_one_line(tmp_path, numerics, case):
    scene = tmp_path / "scene.toml"
    scene.write_text(GOOD.replace("resolution = [8, 8]", "resolution = [200, 300]") + "[[lights]]\ndirection = [0, 1, -1]\n")
    out = tmp_path / "o.npz"
    overrides = [a for o in [f"render.numerics={numerics}", *OVERFLOWING[case]] for a in ("--set", o)]
    done = subprocess.run([sys.executable, "-W", "default", "-m", "raycast", "render", str(scene), "-o", str(out),
                           *overrides], capture_output=True, text=True)
    lines = done.stderr.splitlines()
    assert done.returncode == 0 and out.exists() and len(lines) <= 1, done.stderr
    image = np.load(out)["image"]
    overflowed = int(np.count_nonzero(~np.isfinite(image) | (np.abs(image) == np.finfo(image.dtype).max)))
    if overflowed:
        assert lines == [f"notice: {scene}: {overflowed} of {image.size} image values overflowed float64 "
                         f"(render.numerics = \"{numerics}\": "
                         + ("saturated at its largest value)" if numerics == "stable"
                            else "inf or NaN, as the report's formulas leave them)")]
    else:
        assert lines == []
    if case == "intensities 1.7e308":
        assert overflowed > 0  # the sum of two lights of 1.7e308 overflows whatever the numerics


# --- 9: memory of the command users run -------------------------------------------------------------


def _image_bytes(size: int) -> int:
    return size * size * 3 * 8


def test_png_output_holds_no_float_copy_of_the_image():
    from validation import bench

    size = 2048
    base = bench.command_peak_memory(bench.fig1_path(), ".png", 16)
    peak = bench.command_peak_memory(bench.fig1_path(), ".png", size)
    # the float64 image and its 8-bit copy (9/8 of the image); one more float copy would exceed 2, the old
    # encoding took 3 more
    assert peak - base < 2 * _image_bytes(size), (peak - base) / _image_bytes(size)


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".png", ".exr", ".npz"])
def test_every_format_stays_under_1_gib_at_4096(suffix):
    from validation import bench

    assert bench.command_peak_memory(bench.fig1_path(), suffix, 4096) < 2**30


def test_bench_records_the_command_memory_in_its_schema():
    from validation import bench

    row = {"format": ".png", "resolution": 16, "backend": "numpy", "kernel_cache": "none", "post": "",
           "seconds": 1.0, "compile_seconds": 0.0, "kernels": 0, "cache_hits": 0, "peak_memory_bytes": 2**31}
    assert bench.SCALING["render_command"].check(row) is row
    bloom = {**row, "post": "bloom", "backend": "drjit", "kernel_cache": "warm", "peak_memory_bytes": 2**29}
    targets = bench.command_targets([row, bloom])
    assert [t["status"] for t in targets] == ["short", "pass"]
    assert [t["name"] for t in targets] == ["render_command_peak_memory_gib_png_16",
                                            "render_command_peak_memory_gib_png_16_bloom_drjit_warm"]


# --- the property: any document, valid or hostile, ends in exit 0 with a file or exit 2 with one line -----

FINITE = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
EXTREME = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**420, 10**420),
                    st.sampled_from([0, -0.0, 1e-320, 1e308, -1e308, 10**400]))
TEXT = st.text(alphabet="abcdefxyz _-.", max_size=8)
KEYS = st.sampled_from(["center", "radius", "albedo", "pattern", "op", "direction", "x", "", "camera", "spheres",
                        "focal_lenght", "ä"])


def _hostile():
    scalars = st.one_of(EXTREME, FINITE, TEXT, st.booleans())
    return st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(KEYS, inner, max_size=3)), max_leaves=8)


#: Sizes: a list of many entries, built cheaply.
LONG = st.builds(lambda n, v: [v] * n, st.integers(0, 5000), st.sampled_from([1.0, 0, "x", [1, 2, 3]]))
HOSTILE = st.one_of(_hostile(), LONG)


def _or_hostile(valid):
    """Mostly ``valid``, sometimes anything at all."""
    return st.one_of(valid, valid, valid, HOSTILE)


VEC3 = st.lists(st.one_of(FINITE, FINITE, EXTREME), min_size=3, max_size=3)
RGB = st.one_of(st.floats(0, 4), st.lists(st.floats(0, 4), min_size=3, max_size=3))
STRIPES = st.fixed_dictionaries({"pattern": st.just("stripes")},
                                optional={"axis": VEC3, "count": st.integers(1, 20), "low": st.floats(0, 1),
                                          "high": st.floats(0, 1), "scale": RGB})
ALBEDO = st.one_of(st.floats(0, 1), RGB, STRIPES, st.lists(st.one_of(st.floats(0, 1), STRIPES), min_size=3,
                                                            max_size=3))
SPHERE = st.fixed_dictionaries(
    {"center": _or_hostile(VEC3), "radius": _or_hostile(st.floats(0.01, 10))},
    optional={"albedo": _or_hostile(ALBEDO), "ambient": _or_hostile(RGB), "lambert": _or_hostile(RGB),
              "specular": _or_hostile(RGB), "shininess": HOSTILE},
)
LIGHT = st.fixed_dictionaries(
    {}, optional={"direction": _or_hostile(VEC3), "position": _or_hostile(VEC3), "color": _or_hostile(RGB),
                  "intensity": _or_hostile(st.floats(0, 1e308)), "colour": HOSTILE},
)
POST = st.one_of(
    st.fixed_dictionaries({"op": st.just("blur")}, optional={"axis": st.sampled_from(["x", "y", "z"]),
                                                             "radius": st.integers(-1, 3)}),
    st.fixed_dictionaries({"op": st.just("bloom")}, optional={"threshold": st.floats(0, 2), "radius": st.integers(0, 3),
                                                              "falloff": st.sampled_from(["linear", "quadratic"])}),
    HOSTILE,
)
CAMERA = st.fixed_dictionaries(
    {}, optional={"focal_length": _or_hostile(st.floats(1e-300, 1e3)), "field_of_view": _or_hostile(st.floats(1e-6, 10)),
                  "specular_exponent": _or_hostile(st.floats(0, 100)), "position": _or_hostile(VEC3),
                  "yaw": _or_hostile(FINITE), "pitch": _or_hostile(FINITE), "roll": _or_hostile(FINITE)},
)
RENDER = st.fixed_dictionaries(
    {}, optional={"numerics": _or_hostile(st.sampled_from(["report", "stable"])),
                  "precision": _or_hostile(st.sampled_from(["float64", "float32"])),
                  "samples": _or_hostile(st.integers(1, 3)),
                  "dynamic_range": _or_hostile(st.one_of(st.just("lights"), st.floats(1e-3, 10))),
                  "shadows": _or_hostile(st.booleans()), "post": _or_hostile(st.lists(POST, max_size=2))},
)
DOCUMENT = st.fixed_dictionaries(
    {}, optional={"camera": _or_hostile(CAMERA), "render": _or_hostile(RENDER),
                  "spheres": _or_hostile(st.one_of(st.lists(_or_hostile(SPHERE), max_size=3),
                                                   st.builds(lambda n, s: [s] * n, st.integers(0, 100), SPHERE))),
                  "lights": _or_hostile(st.lists(_or_hostile(LIGHT), max_size=3)), "extra": HOSTILE},
)


def toml_value(value) -> str:
    """``value`` as a TOML value (inline tables and arrays), as a hand-written file would hold it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k, ensure_ascii=False)} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_document(document: dict) -> str:
    return "".join(f"{key} = {toml_value(value)}\n" for key, value in document.items())


RAW = st.one_of(
    st.builds(toml_document, DOCUMENT),
    st.builds(lambda doc, cut: toml_document(doc)[:cut], DOCUMENT, st.integers(0, 200)),  # a file cut short
    st.builds(lambda depth: "v = " + "[" * depth + "]" * depth, st.integers(0, 600)),
    st.builds(lambda digits: f"[[spheres]]\ncenter = [0, 0, 5]\nradius = 1{'0' * digits}", st.integers(300, 5000)),
)


def _property(text: str, capsys) -> None:
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        scene, out = folder / "scene.toml", folder / "out.png"
        scene.write_text(text, encoding="utf-8")
        code = main(["render", str(scene), "-o", str(out), "--set", "camera.resolution=[4, 3]"])
        lines = capsys.readouterr().err.splitlines()
        leftovers = sorted(p.name for p in folder.iterdir())
    if code == 0:
        assert leftovers == ["out.png", "scene.toml"], leftovers
        assert lines == [] or (len(lines) == 1 and lines[0].startswith("notice: ")), lines
    else:
        assert code == 2, (code, lines)
        assert len(lines) == 1, lines
        assert leftovers == ["scene.toml"], leftovers
        assert "Traceback" not in lines[0] and len(lines[0]) < 400


_PROPERTY = settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
                     deadline=None)


@settings(_PROPERTY, max_examples=300, derandomize=True)
@given(RAW)
def test_any_scene_document_ends_in_a_file_or_one_line(capsys, text):
    _property(text, capsys)


@pytest.mark.slow
@settings(_PROPERTY, max_examples=3000, derandomize=True)  # the same 3000 documents on every run: no flaky verdict
@given(RAW)
def test_any_scene_document_ends_in_a_file_or_one_line_many_more(capsys, text):
    _property(text, capsys)
