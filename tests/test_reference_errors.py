"""Every bad input ends in one clear line naming the file and field, exit code 2, and no output file."""

import os
import textwrap
import tomllib

import numpy as np
import pytest

from raycast.cli import main

GOOD = """
[[spheres]]
center = [0, 0, 5]
radius = 1
[[lights]]
direction = [1, 1, -1]
"""

CASES = {
    # name: (scene text, field expected in the message, words expected in the message)
    "invalid TOML": ("[camera\nfocal_length = 1", "", "invalid TOML"),
    "unknown key": ("[camera]\nfocal_lenght = 2", "camera.focal_lenght", "did you mean 'focal_length'"),
    "unknown table": ("[cammera]\n", "cammera", "did you mean 'camera'"),
    "wrong type": ("[camera]\nfocal_length = \"one\"", "camera.focal_length", "must be a number"),
    "wrong length": ("[[spheres]]\ncenter = [0, 5]\nradius = 1", "spheres[0].center", "list of 3 numbers"),
    "not finite": ("[[spheres]]\ncenter = [0, nan, 5]\nradius = 1", "spheres[0].center[1]", "finite"),
    "infinite": ("[camera]\nfield_of_view = inf", "camera.field_of_view", "finite"),
    "radius zero": ("[[spheres]]\ncenter = [0, 0, 5]\nradius = 0", "spheres[0].radius", "must be > 0, got 0"),
    "radius negative": (GOOD + "[[spheres]]\ncenter = [0, 0, 5]\nradius = -1", "spheres[1].radius",
                        "must be > 0, got -1"),
    "missing radius": ("[[spheres]]\ncenter = [0, 0, 5]", "spheres[0].radius", "required"),
    "focal length": ("[camera]\nfocal_length = 0", "camera.focal_length", "must be > 0"),
    "field of view": ("[camera]\nfield_of_view = -1", "camera.field_of_view", "must be > 0"),
    "resolution < 1": ("[camera]\nresolution = [0, 5]", "camera.resolution[0]", "between 1 and"),
    "resolution shape": ("[camera]\nresolution = 64", "camera.resolution", "[N, M]"),
    "resolution float": ("[camera]\nresolution = [64.5, 64]", "camera.resolution[0]", "integer"),
    "resolution huge": ("[camera]\nresolution = [60000, 60000]", "camera.resolution", "more than"),
    "samples huge": ("[camera]\nresolution = [16384, 16384]\n[render]\nsamples = 4", "camera.resolution",
                     "more than"),
    "both light kinds": ("[[lights]]\ndirection = [0, 0, -1]\nposition = [0, 0, 0]", "lights[0]", "got both"),
    "no light kind": ("[[lights]]\ncolor = [1, 0, 0]", "lights[0]", "got neither"),
    "zero direction": ("[[lights]]\ndirection = [0, 0, 0]", "lights[0].direction", "non-zero"),
    "negative colour": ("[[lights]]\ndirection = [0, 0, -1]\ncolor = [1, -0.5, 0]", "lights[0].color[1]",
                        ">= 0"),
    "negative intensity": ("[[lights]]\ndirection = [0, 0, -1]\nintensity = -2", "lights[0].intensity", ">= 0"),
    "negative weight": ("[[spheres]]\ncenter = [0, 0, 5]\nradius = 1\nspecular = -0.1", "spheres[0].specular",
                        ">= 0"),
    "negative albedo": ("[[spheres]]\ncenter = [0, 0, 5]\nradius = 1\nalbedo = [1, 1, -1]",
                        "spheres[0].albedo[2]", ">= 0"),
    "bad pattern": ("[[spheres]]\ncenter = [0, 0, 5]\nradius = 1\nalbedo = {pattern = \"dots\"}",
                    "spheres[0].albedo.pattern", "\"stripes\""),
    "bad post op": ("[render]\npost = [{op = \"sharpen\"}]", "render.post[0].op", "\"blur\" or \"bloom\""),
    "bad post axis": ("[render]\npost = [{op = \"blur\", axis = \"z\"}]", "render.post[0].axis", "\"x\" or"),
    "bad numerics": ("[render]\nnumerics = \"exact\"", "render.numerics", "\"report\" or \"stable\""),
    "bad shadows": ("[render]\nshadows = 1", "render.shadows", "true or false"),
}


def run(tmp_path, capsys, text, out_name="out.png", extra=()):
    scene = tmp_path / "scene.toml"
    scene.write_text(textwrap.dedent(text))
    out = tmp_path / out_name
    code = main(["render", str(scene), "-o", str(out), *extra])
    return code, capsys.readouterr(), out, scene


@pytest.mark.parametrize("name", CASES)
def test_bad_scene(tmp_path, capsys, name):
    text, field, words = CASES[name]
    code, captured, out, scene = run(tmp_path, capsys, text)
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"{scene}: ")
    if field:
        assert f": {field}: " in lines[0]
    assert words in lines[0]
    assert not out.exists()
    assert os.listdir(tmp_path) == ["scene.toml"]  # no temporary file left behind either


def test_invalid_toml_names_line_and_column(tmp_path, capsys):
    code, captured, _, _ = run(tmp_path, capsys, "[camera]\nfocal_length = = 2\n")
    assert code == 2 and "line 2" in captured.err and "column" in captured.err


def test_missing_file(tmp_path, capsys):
    code = main(["render", str(tmp_path / "nope.toml"), "-o", str(tmp_path / "out.png")])
    err = capsys.readouterr().err
    assert code == 2 and err.strip() == f"{tmp_path / 'nope.toml'}: no such file"


def test_unwritable_output_path(tmp_path, capsys):
    code, captured, _, _ = run(tmp_path, capsys, GOOD, out_name="missing/folder/out.png")
    assert code == 2 and "cannot write" in captured.err and "does not exist" in captured.err


def test_unknown_output_suffix(tmp_path, capsys):
    code, captured, _, _ = run(tmp_path, capsys, GOOD, out_name="out.jpg")
    assert code == 2 and ".png" in captured.err and not (tmp_path / "out.jpg").exists()


@pytest.mark.parametrize("override, field", [("render.numerics=fast", "render.numerics"),
                                             ("spheres[3].radius=2", "spheres[3].radius"),
                                             ("spheres[0].center[1]=nan", "spheres[0].center[1]"),
                                             ("camera.resolution", "")])
def test_bad_override_is_named_against_the_override(tmp_path, capsys, override, field):
    code, captured, out, _ = run(tmp_path, capsys, GOOD, extra=["--set", "render.samples=2", "--set", override])
    lines = captured.err.splitlines()
    assert code == 2 and len(lines) == 1 and not out.exists()
    assert lines[0].startswith(f"--set {override}: {field + ': ' if field else ''}"), lines[0]


def test_a_mistake_in_the_file_is_named_against_the_file_despite_overrides(tmp_path, capsys):
    code, captured, _, scene = run(tmp_path, capsys, GOOD + "[camera]\nfocal_length = 0\n",
                                   extra=["--set", "camera.field_of_view=2", "--set", "camera.resolution[0]=8"])
    assert code == 2 and captured.err.startswith(f"{scene}: camera.focal_length: ")


def test_override_inside_a_field_the_file_leaves_at_its_default(tmp_path, capsys):
    code, _, out, _ = run(tmp_path, capsys, GOOD, out_name="out.npz", extra=["--set", "camera.resolution[0]=16"])
    assert code == 0 and np.load(out)["image"].shape == (16, 256, 3)


def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    import reference.output as output

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    scene = tmp_path / "scene.toml"
    scene.write_text(GOOD)
    assert main(["render", str(scene), "-o", str(tmp_path / "out.npz")]) == 2
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]
    assert output.FORMATS  # the module under test is the one patched


def test_good_scene_writes_each_format(tmp_path, capsys):
    import OpenEXR
    from PIL import Image

    for name in ("out.png", "out.exr", "out.npz"):
        code, _, out, _ = run(tmp_path, capsys, GOOD + "[camera]\nresolution = [20, 30]\n", out_name=name)
        assert code == 0 and out.exists()
    png = np.asarray(Image.open(tmp_path / "out.png"))
    assert png.shape == (20, 30, 3) and png.dtype == np.uint8 and png.max() > 0
    with OpenEXR.File(str(tmp_path / "out.exr")) as exr:
        rgb = exr.channels()["RGB"].pixels
    arrays = np.load(tmp_path / "out.npz")
    assert set(arrays.files) == {"image", "z", "sphere", "normal", "backend"} and arrays["backend"] == "numpy"
    np.testing.assert_allclose(rgb, arrays["image"].astype(np.float32))
    np.testing.assert_array_equal(png, np.round(np.clip(arrays["image"], 0, 1) * 255).astype(np.uint8))
    assert np.isinf(arrays["z"][0, 0]) and arrays["sphere"][0, 0] == -1


def test_scenes_built_in_code_are_checked_by_the_same_rules():
    import reference

    good = reference.Scene(spheres=(reference.Sphere(center=(0.0, 0.0, 5.0), radius=1.0),),
                           lights=(reference.Light(direction=(0.0, 0.0, -2.0)),), source="built.py")
    assert good.lights[0].direction == (0.0, 0.0, -1.0)  # stored as a unit vector, as the loader stores it
    assert reference.render(good).sphere.max() == 0
    with pytest.raises(reference.SceneError, match=r"^Sphere: radius: must be > 0, got -1$"):
        reference.Sphere(center=(0.0, 0.0, 5.0), radius=-1.0)
    with pytest.raises(reference.SceneError, match=r"^built.py: camera.resolution: .* more than"):
        reference.Scene(camera=reference.Camera(resolution=(16384, 16384)),
                        render=reference.RenderSettings(samples=4), source="built.py")


# A value built in code and the same value in a file: the same problem, at the type's field and at the file's path.
BUILT = {
    "sphere radius": ("Sphere", dict(center=(0, 0, 5), radius=0), "radius",
                      "[[spheres]]\ncenter = [0, 0, 5]\nradius = 0", "spheres[0].radius"),
    "sphere centre": ("Sphere", dict(center=(0, float("nan"), 5), radius=1), "center[1]",
                      "[[spheres]]\ncenter = [0, nan, 5]\nradius = 1", "spheres[0].center[1]"),
    "sphere albedo": ("Sphere", dict(center=(0, 0, 5), radius=1, albedo=(1, 1, -1)), "albedo[2]",
                      "[[spheres]]\ncenter = [0, 0, 5]\nradius = 1\nalbedo = [1, 1, -1]", "spheres[0].albedo[2]"),
    "stripes count": ("Stripes", dict(count=0), "count",
                      "[[spheres]]\ncenter = [0, 0, 5]\nradius = 1\nalbedo = {pattern = \"stripes\", count = 0}",
                      "spheres[0].albedo.count"),
    "camera resolution": ("Camera", dict(resolution=(0, 5)), "resolution[0]",
                          "[camera]\nresolution = [0, 5]", "camera.resolution[0]"),
    "camera focal length": ("Camera", dict(focal_length=0), "focal_length",
                            "[camera]\nfocal_length = 0", "camera.focal_length"),
    "light kinds": ("Light", dict(direction=(0, 0, -1), position=(0, 0, 0)), "",
                    "[[lights]]\ndirection = [0, 0, -1]\nposition = [0, 0, 0]", "lights[0]"),
    "light direction": ("Light", dict(direction=(0, 0, 0)), "direction",
                        "[[lights]]\ndirection = [0, 0, 0]", "lights[0].direction"),
    "light colour": ("Light", dict(direction=(0, 0, -1), color=(1, -0.5, 0)), "color[1]",
                     "[[lights]]\ndirection = [0, 0, -1]\ncolor = [1, -0.5, 0]", "lights[0].color[1]"),
    "render numerics": ("RenderSettings", dict(numerics="exact"), "numerics",
                        "[render]\nnumerics = \"exact\"", "render.numerics"),
    "render shadows": ("RenderSettings", dict(shadows=1), "shadows", "[render]\nshadows = 1", "render.shadows"),
    "blur axis": ("Blur", dict(axis="z"), "axis", "[render]\npost = [{op = \"blur\", axis = \"z\"}]",
                  "render.post[0].axis"),
    "bloom falloff": ("Bloom", dict(falloff="cubic"), "falloff",
                      "[render]\npost = [{op = \"bloom\", falloff = \"cubic\"}]", "render.post[0].falloff"),
}


@pytest.mark.parametrize("name", BUILT)
def test_a_type_built_in_code_raises_the_loaders_error(name):
    import reference

    kind, values, field, text, path = BUILT[name]
    with pytest.raises(reference.SceneError) as built:
        getattr(reference, kind)(**values)
    with pytest.raises(reference.SceneError) as loaded:
        reference.scene_from_dict(tomllib.loads(text), "scene.toml")
    assert (built.value.source, built.value.field) == (kind, field)
    assert (loaded.value.source, loaded.value.field) == ("scene.toml", path)
    assert built.value.problem == loaded.value.problem


def test_camera_space_is_a_type_of_its_own():
    import reference
    from reference.camera import move_universe

    scene = reference.Scene(camera=reference.Camera(yaw=10.0),
                            spheres=(reference.Sphere(center=(0.0, 0.0, 5.0), radius=1.0),))
    moved = move_universe(scene)
    assert isinstance(moved, reference.CameraSpaceScene) and not moved.camera.moved
    assert move_universe(moved) is moved
    assert moved.spheres[0].center != scene.spheres[0].center
    with pytest.raises(reference.SceneError, match="camera-space"):
        reference.CameraSpaceScene(camera=reference.Camera(pitch=1.0))


def test_render_does_not_import_mitsuba(tmp_path):
    import subprocess
    import sys

    scene = tmp_path / "scene.toml"
    scene.write_text(GOOD + "[camera]\nresolution = [8, 8]\n")
    code = (
        "import sys; from raycast.cli import main; "
        f"rc = main(['render', {str(scene)!r}, '-o', {str(tmp_path / 'out.png')!r}]); "
        "assert rc == 0; print(sorted(m for m in sys.modules if m.split('.')[0] in ('mitsuba', 'drjit')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
