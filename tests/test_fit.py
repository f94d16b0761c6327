"""``raycast fit`` as a user steers it: the learning rate, one component free, and one line where it cannot work."""

import doctest
import re
from pathlib import Path

import numpy as np
import pytest

from raycast import fit as fit_module
from raycast.cli import build_parser, main
from reference.scenefile import load_scene

ROOT = Path(__file__).resolve().parents[1]
STRIPES = ROOT / "figures/scenes/fig02_stripes.toml"
FIG1 = ROOT / "figures/scenes/fig01_two_spheres.toml"
SMALL = ["--set", "camera.resolution=[8, 8]"]


def run(*argv):
    return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def target(tmp_path_factory):
    """Fig 2 at 8 x 8 as .npz and .exr."""
    folder = tmp_path_factory.mktemp("targets")
    for suffix in (".npz", ".exr"):
        assert run("render", STRIPES, "-o", folder / f"t{suffix}", *SMALL) == 0
    return folder


def test_the_docstring_examples_hold():
    failed, tried = doctest.testmod(fit_module)
    assert tried > 0 and failed == 0


def test_the_help_states_the_schedule_that_runs():
    text = " ".join(build_parser()._subparsers._group_actions[0].choices["fit"].format_help().split())
    assert "LR * 0.01^(step/(N-1))" in text and "--lr LR" in text
    first, steps = 0.3, 50
    rates = [fit_module.schedule(step, steps, first) for step in range(steps)]
    assert rates[0] == first and rates[-1] == pytest.approx(first / 100, rel=1e-12)
    np.testing.assert_allclose(np.diff(np.log(rates)), np.log(0.01) / (steps - 1), rtol=1e-9)  # geometric


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "x"])
def test_a_bad_learning_rate_is_one_line(target, tmp_path, capsys, value):
    code = run("fit", target / "t.npz", "--scene", STRIPES, *SMALL, "--free", "lights[0].color", "--lr", value,
               "--out", tmp_path / "f.toml")
    error = capsys.readouterr().err.strip()
    assert code == 2 and "--lr" in error and len(error.splitlines()) == 1 and not (tmp_path / "f.toml").exists()


def test_one_free_component_moves_and_the_others_stay(tmp_path):
    """x of sphere 1's centre, from 0.15 off, at 24 x 24: recovered; y and z not touched."""
    size = ["--set", "camera.resolution=[24, 24]"]
    assert run("render", FIG1, "-o", tmp_path / "t.npz", *size) == 0
    out = tmp_path / "fit.toml"
    assert run("fit", tmp_path / "t.npz", "--scene", FIG1, *size, "--set", "spheres[1].center=[0.4, 0.5, 5.0]",
               "--free", "spheres[1].center[0]", "--steps", "80", "--lr", "0.03", "--out", out) == 0
    fitted = load_scene(out).spheres[1].center
    assert abs(fitted[0] - 0.25) < 0.01 < 0.15
    assert fitted[1:] == (0.5, 5.0)


def test_the_learning_rate_is_the_one_given(target, monkeypatch, tmp_path):
    seen = []
    real = fit_module.schedule
    monkeypatch.setattr(fit_module, "schedule", lambda step, steps, first: seen.append(first) or real(step, steps, first))
    assert run("fit", target / "t.npz", "--scene", STRIPES, *SMALL, "--free", "lights[0].color", "--steps", "3",
               "--lr", "0.125", "--out", tmp_path / "f.toml") == 0
    assert seen == [0.125] * 3


@pytest.mark.parametrize("free, message", [
    (["spheres[0].center[3]"], "spheres[0].center has 3 components, 0-2"),
    (["spheres[0].radius[0]"], "spheres[0].radius is a number, not a list"),
    (["spheres[0].center", "spheres[0].center[1]"], "spheres[0].center is freed more than once"),
])
def test_a_bad_component_is_one_line(target, tmp_path, capsys, free, message):
    code = run("fit", target / "t.npz", "--scene", STRIPES, *SMALL, "--free", *free, "--out", tmp_path / "f.toml")
    error = capsys.readouterr().err.strip()
    assert code == 2 and message in error and len(error.splitlines()) == 1


@pytest.mark.parametrize("sets, free", [
    (["spheres=[]"], "lights[0].color"),
    (["lights[0].intensity=0"], "lights[0].color"),
    (["spheres[0].specular=0"], "camera.specular_exponent"),
])
def test_a_free_field_the_image_does_not_depend_on_is_one_line(target, tmp_path, capsys, sets, free):
    sets = [arg for s in sets for arg in ("--set", s)]
    code = run("fit", target / "t.npz", "--scene", STRIPES, *SMALL, *sets, "--free", free, "--steps", "2",
               "--out", tmp_path / "f.toml")
    error = capsys.readouterr().err.strip()
    assert code == 2 and len(error.splitlines()) == 1 and not (tmp_path / "f.toml").exists()
    assert f"{free}: the image does not depend on it" in error


def test_a_fit_that_starts_at_its_target_is_not_refused(target, tmp_path):
    """The loss's gradient is 0 there; the image still depends on the field."""
    assert run("fit", target / "t.npz", "--scene", STRIPES, *SMALL, "--free", "camera.specular_exponent",
               "--steps", "1", "--out", tmp_path / "f.toml") == 0


def _bad_target(folder: Path, kind: str) -> tuple[str, str]:
    if kind == "folder":
        return str(folder), "is a folder"
    if kind == "device":
        return "/dev/null", "is not a regular file"
    if kind == "long":
        return str(folder / ("t" * 300 + ".npz")), "the file name is too long"
    if kind == "missing":
        return str(folder / "none.exr"), "no such file"
    arrays = dict(np.load(folder / "t.npz"))
    arrays["image"][0, 0, 0], arrays["image"][1, 2, 1] = np.nan, -np.inf
    np.savez(folder / f"{kind}.npz", **arrays)
    return str(folder / f"{kind}.npz"), "2 of 192 values are NaN or infinite"


@pytest.mark.parametrize("kind", ["folder", "device", "long", "missing", "nan"])
def test_a_target_that_cannot_be_fitted_gets_its_own_reason(target, tmp_path, capsys, kind):
    path, reason = _bad_target(target, kind)
    code = run("fit", path, "--scene", STRIPES, *SMALL, "--free", "lights[0].color", "--out", tmp_path / "f.toml")
    error = capsys.readouterr().err.strip()
    assert code == 2 and reason in error and len(error.splitlines()) == 1 and not (tmp_path / "f.toml").exists()
    if kind != "missing":
        assert "no such file" not in error


def test_srgb_with_an_exr_target_is_refused_as_render_refuses_it(target, tmp_path, capsys):
    fit_code = run("fit", target / "t.exr", "--scene", STRIPES, *SMALL, "--free", "lights[0].color", "--encode", "srgb",
                   "--out", tmp_path / "f.toml")
    fit_error = capsys.readouterr().err.strip()
    render_code = run("render", STRIPES, "-o", tmp_path / "r.exr", "--encode", "srgb")
    render_error = capsys.readouterr().err.strip()
    assert fit_code == render_code == 2 and fit_error == render_error
    assert re.search(r"applies to \.png only, not \.exr", fit_error)


def test_the_gradient_of_one_component_is_that_components_part_of_the_whole():
    import drjit as dr

    import reference
    from reference.drjit_backend.gradients import field_value

    scene = load_scene(FIG1, ["camera.resolution=[12, 12]"])

    def loss(image):
        return dr.sum(image * image, axis=None).array

    _, whole = reference.gradient(scene, loss, ["spheres[1].center"])
    _, parts = reference.gradient(scene, loss, ["spheres[1].center[2]", "spheres[1].center[0]"])
    assert parts == pytest.approx({"spheres[1].center[2]": whole["spheres[1].center"][2],
                                   "spheres[1].center[0]": whole["spheres[1].center"][0]}, rel=1e-12)
    assert whole["spheres[1].center"][0] != 0
    assert field_value(scene, "spheres[1].center[2]") == 5.0


# --- geometry through occlusion and shadows ----------------------------------------------------------

OCCLUDED = ["--set", "camera.resolution=[24, 24]", "--set", "render.samples=8"]


def occluded_scene(tmp_path):
    """A front sphere before a large one, one directional light, shadows on: a silhouette over the large
    sphere and a shadow edge on it, both moving with the front sphere and the light."""
    path = tmp_path / "occluded.toml"
    path.write_text('[render]\nshadows = true\nbackend = "drjit"\n\n'
                    '[[spheres]]\ncenter = [0.1, 0.15, 4.0]\nradius = 0.7\nalbedo = [0.9, 0.5, 0.3]\nambient = 0.1\n\n'
                    '[[spheres]]\ncenter = [0.0, -0.3, 9.0]\nradius = 4.0\nalbedo = [0.4, 0.8, 0.6]\nambient = 0.1\n\n'
                    '[[lights]]\ndirection = [0.5, 0.6, -1.0]\n')
    return path


def test_a_loss_that_grows_is_one_line_exit_1_and_writes_nothing(tmp_path, capsys):
    scene = occluded_scene(tmp_path)
    assert run("render", scene, "-o", tmp_path / "t.npz", *OCCLUDED) == 0
    capsys.readouterr()
    code = run("fit", tmp_path / "t.npz", "--scene", scene, *OCCLUDED, "--set", "spheres[0].radius=0.72",
               "--free", "spheres[0].radius", "--steps", "3", "--lr", "5", "--out", tmp_path / "f.toml")
    error = capsys.readouterr().err.strip()
    assert code == 1 and len(error.splitlines()) == 1 and "the loss grew from" in error
    assert not (tmp_path / "f.toml").exists()


def test_the_report_says_what_the_loss_did_and_how_still_each_field_ended(tmp_path, capsys):
    scene = occluded_scene(tmp_path)
    assert run("render", scene, "-o", tmp_path / "t.npz", *OCCLUDED) == 0
    capsys.readouterr()
    assert run("fit", tmp_path / "t.npz", "--scene", scene, *OCCLUDED, "--set", "spheres[0].radius=0.75",
               "--free", "spheres[0].radius", "--steps", "12", "--lr", "0.01", "--out", tmp_path / "f.toml") == 0
    out = capsys.readouterr().out
    loss = re.search(r"loss (\S+) -> (\S+) \(x (\S+)\) in 12 steps, lowest (\S+) at step (\d+)", out)
    assert loss and float(loss[2]) < float(loss[1])
    assert re.search(r"spheres\[0\]\.radius: 0\.75 -> 0\.7\d+; moved \S+ in all and \S+ over the last tenth of the "
                     r"steps; gradient at the end", out)
    assert out.splitlines()[1] in (tmp_path / "f.toml").read_text()  # the file's comment says the same


@pytest.mark.slow
@pytest.mark.parametrize("free, start, rate", [
    ("spheres[0].center", "[0.35, -0.05, 4.0]", []),       # 0.32 off: under half the radius (0.35)
    ("spheres[0].radius", "1.05", []),                      # half the radius off
    ("lights[0].direction", "[0.8, 0.4, -1.0]", []),
    # 4 degrees: the front sphere 0.28 off as the universe turns; Adam's steps are about the learning rate,
    # here in degrees, so it is larger
    ("camera.yaw", "4.0", ["--lr", "0.3"]),
])
def test_a_fit_of_the_geometry_converges_through_occlusion_and_a_shadow(tmp_path, free, start, rate):
    scene = occluded_scene(tmp_path)
    assert run("render", scene, "-o", tmp_path / "t.npz", *OCCLUDED) == 0
    assert run("fit", tmp_path / "t.npz", "--scene", scene, *OCCLUDED, "--set", f"{free}={start}", "--free", free,
               *rate, "--out", tmp_path / "f.toml") == 0
    from reference.drjit_backend.gradients import field_value

    fitted = np.array(field_value(load_scene(tmp_path / "f.toml"), free))
    truth = np.array(field_value(load_scene(scene), free))
    assert np.abs(fitted - truth).max() < 1e-3, (fitted, truth)
