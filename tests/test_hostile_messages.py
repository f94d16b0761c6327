"""Messages that say what is wrong: --set paths, values as a scene file writes them, escaped text, the Python API,
and float32's range (one rule: a refusal naming the field)."""

import pytest

import reference
from raycast.cli import main
from reference.errors import SceneError
from test_cli_hostile import GOOD


def _line(tmp_path, capsys, text=GOOD, extra=()):
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    out = tmp_path / "out.png"
    code = main(["render", str(scene), "-o", str(out), *extra])
    lines = capsys.readouterr().err.splitlines()
    assert code == 2 and len(lines) == 1 and not out.exists(), (code, lines)
    return lines[0]


@pytest.mark.parametrize("override, words", [
    ("spheres[-1].radius=2", "spheres[-1].radius: an index counts from 0; a negative one is not supported"),
    ("spheres[0.5]=2", "spheres[0.5]: an index must be a whole number 0, 1, 2, ..., got '0.5'"),
    ("camera..yaw=1", "camera..yaw: expected a field name after the '.' at character 7"),
    ("spheres[0].center[0][0]=1", "spheres[0].center[0] is the value 0, not a list"),
    ("spheres[3].radius=1", "no element 3 to override (spheres has 1: 0 to 0)"),
    ("camera.yaw.x=1", "camera.yaw: must be a number, got {x = 1}"),
    ("spheres[0].radius.x=1", "spheres[0].radius is the value 1, not a table"),
    ("[0]=1", "a field path begins with a table's name, not an index"),
    ("camera yaw=1", "is neither"),
])
def test_set_paths_are_read_exactly(tmp_path, capsys, override, words):
    line = _line(tmp_path, capsys, extra=["--set", override])
    assert line.startswith(f"--set {override}: ") and words in line, line


def test_a_nested_index_inside_a_list_is_set():
    from reference.scenefile import apply_override

    data = apply_override({"spheres": [{"center": [[0], 0, 5]}]}, "spheres[0].center[0][0]=7", "<test>")
    assert data["spheres"][0]["center"][0] == [7]


@pytest.mark.parametrize("value, words", [
    ("true", "must be a number, got true"),
    ("1979-05-27", "got 1979-05-27 (a date)"),
    ("1e-400", "must be > 0, got 1e-400 (below the smallest float64, read as 0)"),
    ("1e400", "must be finite, got 1e400 (beyond the float64 range)"),
    ('"one"', "must be a number, got 'one'"),
    ("{a = 1}", "must be a number, got {a = 1}"),
])
def test_values_are_shown_as_the_file_writes_them(tmp_path, capsys, value, words):
    line = _line(tmp_path, capsys, GOOD.replace("radius = 1", f"radius = {value}"))
    assert words in line and "True" not in line and "datetime" not in line, line


def test_a_missing_pattern_says_it_is_required(tmp_path, capsys):
    line = _line(tmp_path, capsys, GOOD.replace("radius = 1", "radius = 1\nalbedo = {axis = [1, 0, 0]}"))
    assert line.endswith('spheres[0].albedo.pattern: is required: "stripes"'), line


def test_a_long_key_is_cut_and_control_characters_are_escaped(tmp_path, capsys):
    line = _line(tmp_path, capsys, GOOD.replace("[camera]", f"[camera]\n{'k' * 100_000} = 1"))
    assert "unknown key" in line and "(100000 characters)" in line and len(line) < 400, line[:500]
    folder = tmp_path / "\x1b[31mred\nfolder"
    folder.mkdir()
    line = _line(folder, capsys, GOOD.replace("radius = 1", "radius = -1"))
    assert "\\x1b[31mred\\nfolder" in line and "\x1b" not in line


def test_a_scene_error_never_prints_a_raw_escape_sequence():
    assert str(SceneError("a\x1b]0;title\x07.toml", "", "bad")) == "a\\x1b]0;title\\x07.toml: bad"


@pytest.mark.parametrize("data", [None, [], 5, "camera", {1: 2}])
def test_scene_from_dict_refuses_anything_but_a_table_of_tables(data):
    with pytest.raises(SceneError):
        reference.scene_from_dict(data)


@pytest.mark.parametrize("field", ["lights", "spheres"])
def test_scene_lists_of_none_are_a_scene_error(field):
    with pytest.raises(SceneError, match=f"{field}: must be a list of .*, got nothing"):
        reference.Scene(**{field: None})


def test_render_outputs_as_one_string_is_a_clear_error():
    with pytest.raises(ValueError, match="outputs must be a sequence of names"):
        reference.render(reference.Scene(), outputs="image")


def test_a_dataclass_in_a_message_is_named_not_dumped():
    stripes = reference.Stripes(axis=(1.0, 0.0, 0.0))
    with pytest.raises(SceneError) as raised:
        reference.Sphere(center=(0, 0, 5), radius=stripes)
    assert str(raised.value) == "Sphere: radius: must be a number, got a Stripes"


# --- 3. float32 and values beyond its range ---------------------------------------------------------


@pytest.mark.parametrize("override, field", [
    ("spheres[0].center=[0, 0, 1e200]", "spheres[0].center[2]"),
    ("spheres[0].radius=1e-200", "spheres[0].radius"),
    ("camera.specular_exponent=1e-40", "camera.specular_exponent"),
    ("lights[0].intensity=1e39", "lights[0].intensity"),
    ('spheres[0].albedo={pattern = "stripes", scale = 1e39}', "spheres[0].albedo[0].scale"),
])
def test_float32_refuses_a_value_it_cannot_hold(tmp_path, capsys, override, field):
    line = _line(tmp_path, capsys, extra=["--set", "render.precision=float32", "--set", override])
    assert f": {field}: is " in line and 'render.precision = "float32" holds magnitudes' in line, line


def test_float32_takes_tiny_direction_components_and_float64_its_whole_normal_range(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    scene.write_text(GOOD.replace("direction = [1, 1, -1]", "direction = [1, 1e-300, -1]"))
    assert main(["render", str(scene), "-o", str(tmp_path / "a.png"), "--set", "render.precision=float32"]) == 0
    assert main(["render", str(scene), "-o", str(tmp_path / "b.png"), "--set", "spheres[0].radius=1e-300",
                 "--set", "lights[0].intensity=1e308"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("override, field", [
    ("camera.specular_exponent=5e-324", "camera.specular_exponent"),  # 0^k: 0 in NumPy, 1 in Dr.Jit (k flushed)
    ("camera.specular_exponent=1e-310", "camera.specular_exponent"),
    ("spheres[0].center=[0, 0, 5e-310]", "spheres[0].center[2]"),  # a scene scaled by 1e-310: 59 hits against 159
])
def test_a_subnormal_is_refused_in_float64_as_the_drjit_backend_flushes_it(tmp_path, capsys, override, field):
    line = _line(tmp_path, capsys, extra=["--set", override])
    assert f": {field}: is " in line and "a subnormal, which the drjit backend flushes to 0" in line, line
