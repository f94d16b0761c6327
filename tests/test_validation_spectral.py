"""``raycast spectral``: the white control, the colour-science pixel check, the spectra, bad input.

Marker ``validation``: skipped (with the reason) only when mitsuba cannot be imported.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from raycast.cli import main
from validation_fixtures import FIGURE_SCENES, ROOT, require_mitsuba

pytestmark = pytest.mark.validation
require_mitsuba()

from validation import spectral  # noqa: E402
from validation.mitsuba.variant import choose_variant, use_variant  # noqa: E402

#: Test resolution: the longer image side, in pixels.
SIDE = 32
#: Agreement of two float32 evaluations of the same closed form.
FLOAT32 = 1e-5


@pytest.fixture(scope="module")
def mi():
    """Mitsuba in the spectral variant the command would choose."""
    variant, _ = choose_variant(None, spectral.SPECTRAL_VARIANTS)
    return use_variant(variant)


@pytest.fixture(scope="module")
def observers(mi):
    return spectral.Observer.at(1.0), spectral.Observer.at(spectral.MITSUBA_TABLE_STEP)


def _figure(number: int):
    from reference.scenefile import load_scene

    path = next(p for p in FIGURE_SCENES if p.name.startswith(f"fig{number:02d}_"))
    return spectral.at_side(load_scene(path), SIDE)


def _surface_at(mi, wavelengths):
    import drjit as dr

    si = mi.SurfaceInteraction3f() if mi.variant().startswith("scalar") else dr.zeros(mi.SurfaceInteraction3f)
    si.wavelengths = mi.Spectrum(*wavelengths)
    return si


# --- the spectra are Mitsuba's -------------------------------------------------------------------


@pytest.mark.parametrize("rgb", [(0.95, 0.25, 0.15), (0.0, 1.0, 0.0), (0.5, 0.5, 0.5), (1.0, 0.4, 0.0)])
def test_sigmoid_spectrum_is_mitsubas_srgb_texture(mi, rgb):
    wavelengths = (412.0, 487.5, 555.0, 640.0)
    texture = mi.load_dict({"type": "srgb", "color": list(rgb)})
    theirs = np.array(texture.eval(_surface_at(mi, wavelengths))).ravel()
    ours = spectral.sigmoid_spectrum(spectral.coefficients(rgb), np.array(wavelengths))
    np.testing.assert_allclose(ours, theirs, rtol=FLOAT32, atol=FLOAT32)


@pytest.mark.parametrize("rgb", [(np.pi, np.pi, np.pi), (0.0, 0.0, np.pi), (0.0, 1.0, 0.85)])
def test_emission_spectrum_is_mitsubas_d65_of_the_rgb(mi, observers, rgb):
    """On the 5 nm grid of both tables; D65 normalised to luminance 1 by colour-science, not Mitsuba's constant.

    The two normalisations differ by 0.11 % (colour-science's D65 ends at 780 nm, Mitsuba's table at 830 nm).
    """
    observer = observers[0]
    wavelengths = (450.0, 500.0, 560.0, 620.0)
    texture = mi.load_dict({"type": "d65", "color": list(rgb)})
    theirs = np.array(texture.eval(_surface_at(mi, wavelengths))).ravel()
    ours = np.interp(wavelengths, observer.wavelengths, observer.emission(rgb))
    np.testing.assert_allclose(ours, theirs, rtol=2e-3)


def test_white_light_is_d65_and_its_colour_is_white(observers):
    colour = spectral.colour_science()
    observer = observers[0]
    xyz = observer.xyz(observer.emission((1.0, 1.0, 1.0)))
    rgb = colour.XYZ_to_RGB(xyz, colour.RGB_COLOURSPACES["sRGB"], apply_cctf_encoding=False)
    np.testing.assert_allclose(rgb, 1.0, atol=2e-3)


# --- the white control and the pixel check -------------------------------------------------------


def test_white_control_agrees_with_our_render(mi, observers):
    result = spectral.white_control(mi.variant(), *observers, SIDE)
    record = result.record
    assert record["passed"]
    assert record["delta_e2000_mean"] < spectral.WHITE_CONTROL_LIMIT
    assert record["delta_e2000_p95"] < spectral.WHITE_CONTROL_LIMIT
    assert record["lit_pixels"] > SIDE * SIDE / 8
    assert record["pixel_checks"] and record["pixel_checks_passed"]


@pytest.mark.parametrize("factor", [(1.0, 1.0, 1.02), (1.05, 1.05, 1.05)])
def test_white_control_rejects_a_white_point_or_brightness_error(mi, observers, factor):
    """A 2 % error in one channel, or 5 % in all three, fails the control (ΔE2000 forgives 2 % of lightness)."""
    result = spectral.white_control(mi.variant(), *observers, SIDE)
    delta_e = spectral.delta_e2000(result.ours * np.array(factor), result.spectral)[result.lit]
    assert np.mean(delta_e) > spectral.WHITE_CONTROL_LIMIT


def test_pixel_checks_of_figure_5_pass_with_mitsubas_spectra(mi, observers):
    """Stripes (the Python texture) of an orange albedo under a white light, at three pixels."""
    checks = spectral.pixel_checks(spectral.comparable(_figure(5)), mi.variant(), *observers)
    assert len(checks) == len(spectral.CHECK_QUANTILES)
    assert all(check["passed"] for check in checks), checks
    assert all(check["delta_e2000"] < 0.1 for check in checks)


def test_pixel_checks_reject_a_flat_illuminant(mi, observers, monkeypatch):
    """The tolerance is tight enough to tell D65 from an equal-energy light of the same luminance."""
    flat = np.full(observers[0].wavelengths.shape, 1.0)
    monkeypatch.setattr(spectral.Observer, "illuminant", lambda self: flat / self.xyz(flat)[1])
    checks = spectral.pixel_checks(spectral.comparable(_figure(5)), mi.variant(), *observers)
    assert checks and not any(check["passed"] for check in checks)


def test_figure_7_is_not_black_in_the_spectral_render(mi, observers):
    study = spectral.study_scene(_figure(7), mi.variant(), *observers, checks=False)
    record = study.record
    assert record["ours_lit_luminance_max"] == 0.0
    assert record["spectral_lit_lightness_max"] > spectral.BLACK_LIGHTNESS
    sentence = spectral.figure7_sentence({"fig07_blackbody": record})
    assert "is not black" in sentence
    assert f"{record['spectral_lit_luminance_max']:.3g}" in sentence
    assert "is black:" in spectral.figure7_sentence({"fig07_blackbody": {**record, "spectral_lit_lightness_max": 0.5}})


# --- the command ---------------------------------------------------------------------------------


def test_command_writes_json_report_and_maps(tmp_path, capsys):
    scene = ROOT / "validation" / "scenes" / "spectral_green_under_magenta.toml"
    json_path, report = tmp_path / "spectral.json", tmp_path / "report"
    code = main(["spectral", str(scene), "--resolution", str(SIDE), "--json", str(json_path), "--report", str(report)])
    assert code == 0
    results = json.loads(json_path.read_text())
    record = results["scenes"]["spectral_green_under_magenta"]
    assert record["ours_lit_luminance_max"] == 0.0
    assert record["delta_e2000_mean"] > 10 * results["white_control"]["delta_e2000_mean"]
    assert (report / "spectral_green_under_magenta_delta_e.png").stat().st_size > 0
    assert "spectral_green_under_magenta" in (report / "spectral.md").read_text()
    white, out = results["white_control"], capsys.readouterr().out
    # the console's white-control line shows the statistics its verdict uses: the fully lit pixels' mean and p95
    assert (f"over its {white['fully_lit_pixels']} fully lit pixels mean {white['fully_lit_delta_e2000_mean']:.3g}, "
            f"p95 {white['fully_lit_delta_e2000_p95']:.3g} (pass: both below the limit {white['limit']})") in out, out


def _one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, capsys):
    json_path = tmp_path / "out.json"
    assert "missing.toml" in _one_line_error(capsys, ["spectral", str(tmp_path / "missing.toml"),
                                                      "--json", str(json_path)])
    bright = tmp_path / "bright.toml"
    bright.write_text('[[spheres]]\ncenter = [0, 0, 4]\nradius = 1\nalbedo = [1.5, 0.2, 0.2]\n')
    err = _one_line_error(capsys, ["spectral", str(bright), "--json", str(json_path)])
    assert "bright.toml: spheres[0].albedo" in err
    fig = str(FIGURE_SCENES[0])
    assert "--variant" in _one_line_error(capsys, ["spectral", fig, "--variant", "llvm_ad_rgb", "--json", str(json_path)])
    assert "--resolution" in _one_line_error(capsys, ["spectral", fig, "--resolution", "0"])
    assert not json_path.exists()


def test_reflectance_check_names_albedo_times_lambert(tmp_path):
    from reference.errors import SceneError
    from reference.scenefile import scene_from_dict

    scene = scene_from_dict({"spheres": [{"center": [0, 0, 4], "radius": 1, "albedo": 0.9, "lambert": 1.2}]}, "s.toml")
    with pytest.raises(SceneError, match=r"spheres\[0\]\.lambert"):
        spectral.check_reflectances(scene)
    spectral.check_reflectances(replace(scene, spheres=(replace(scene.spheres[0], lambert=(1.0, 1.0, 1.0)),)))
