"""Shading cross-checks against Mitsuba 3, and the Mitsuba facts the translation relies on.

Marker ``validation``: skipped (with the reason) only when mitsuba cannot be imported.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from reference import render, scene_from_dict
from reference.equations.albedo import stripes
from validation_fixtures import (EXTRA_SCENES, FIGURE_SCENES, SHADING_SCENES, chosen_variant, mi,  # noqa: F401
                                 require_mitsuba, small)

pytestmark = pytest.mark.validation
require_mitsuba()

from validation import shading  # noqa: E402
from validation.mitsuba import all_lights, render as mitsuba_render, phong_bsdf, point_no_falloff, stripes_texture  # noqa: E402
from validation.mitsuba.scene import register_plugins, to_mitsuba_dict  # noqa: E402
from validation.runner import exit_status  # noqa: E402
from validation.mitsuba.variant import use_variant  # noqa: E402

#: Pixel-centre agreement of a one-sphere scene rendered in float32 by Mitsuba.
FLOAT32_RENDER = 1e-5


def _one_sphere(lights, **sphere):
    return scene_from_dict({"camera": {"resolution": [9, 9]},
                            "spheres": [{"center": [0, 0, 5], "radius": 1, **sphere}], "lights": lights}, "<test>")


def _centre(image):
    return image[image.shape[0] // 2, image.shape[1] // 2]


def _mitsuba_image(mi, scene, integrator, spp=1, jitter=False):
    data = to_mitsuba_dict(scene, integrator=integrator, spp=spp, jitter=jitter)
    return np.array(mi.render(mi.load_dict(data), spp=spp), dtype=np.float64)[..., :3]


def _frame_interaction(mi, wi):
    si = mi.SurfaceInteraction3f()
    si.wi = mi.Vector3f(*(float(v) for v in wi))
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    return si


# --- facts of Mitsuba 3 the translation relies on ------------------------------------------------


def test_diffuse_returns_reflectance_cos_over_pi(mi):
    bsdf = mi.load_dict({"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.5, 0.2]}})
    theta = 0.7
    wo = mi.Vector3f(math.sin(theta), 0.0, math.cos(theta))
    value = np.array(bsdf.eval(mi.BSDFContext(), _frame_interaction(mi, (0, 0, 1)), wo)).ravel()
    np.testing.assert_allclose(value, np.array([0.8, 0.5, 0.2]) * math.cos(theta) / math.pi, rtol=1e-6)


def test_directional_irradiance_gives_reflectance_e_cos_over_pi_along_its_direction(mi):
    """At the centre pixel the normal faces the camera; ``direction`` is where light travels."""
    scene = _one_sphere([], lambert=0.6)
    data = to_mitsuba_dict(scene, integrator={"type": "direct"})
    data["light"] = {"type": "directional", "direction": [0, 0, 1], "irradiance": {"type": "rgb", "value": 2.0}}
    centre = _centre(np.array(mi.render(mi.load_dict(data), spp=1)))
    np.testing.assert_allclose(centre[:3], 0.6 * 2.0 / math.pi, rtol=FLOAT32_RENDER)
    data["light"]["direction"] = [0, 0, -1]  # travelling away from the camera: the visible side is dark
    assert np.all(_centre(np.array(mi.render(mi.load_dict(data), spp=1)))[:3] == 0)


def test_delta_only_bsdf_flags_make_direct_skip_light_sampling(mi):
    register_plugins()

    class DeltaOnly(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.m_flags = mi.BSDFFlags.DeltaReflection | mi.BSDFFlags.FrontSide
            self.m_components = [self.m_flags]

        def eval(self, ctx, si, wo, active=True):
            return mi.Color3f(1.0)

        def pdf(self, ctx, si, wo, active=True):
            return mi.Float(0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return mi.Color3f(1.0), mi.Float(0.0)

        def sample(self, ctx, si, sample1, sample2, active=True):
            return dr_zeros_sample(mi), mi.Color3f(0.0)

    mi.register_bsdf("delta_only_test", DeltaOnly)
    scene = _one_sphere([{"direction": [0, 0, -1]}])
    data = to_mitsuba_dict(scene, integrator={"type": "direct"})
    data["sphere_0000"]["bsdf"] = {"type": "delta_only_test"}
    assert np.all(np.array(mi.render(mi.load_dict(data), spp=1)) == 0)
    data["sphere_0000"]["bsdf"] = {"type": phong_bsdf.NAME, "albedo": {"type": stripes_texture.NAME, "high_r": 1.0,
                                                                        "high_g": 1.0, "high_b": 1.0}}
    assert np.array(mi.render(mi.load_dict(data), spp=1)).max() > 0.5  # the same flags with Glossy: lit


def dr_zeros_sample(mi):
    import drjit as dr

    return dr.zeros(mi.BSDFSample3f)


def test_direct_picks_one_emitter_per_sample_and_weights_it_by_the_count(mi):
    """Two lights at fixed pixel-centre samples: ``direct`` shows twice one of them, never their sum."""
    red, blue = {"direction": [0, 0, -1], "color": [1, 0, 0]}, {"direction": [0, 1, -1], "color": [0, 0, 1]}
    both = _mitsuba_image(mi, _one_sphere([red, blue]), {"type": "direct"})
    alone = [_mitsuba_image(mi, _one_sphere([light]), {"type": "direct"}) for light in (red, blue)]
    lit = both.max(axis=-1) > 0
    matches = [np.all(np.abs(both - 2 * a).max(axis=-1)[lit] < 1e-5) for a in alone]
    assert any(matches) and not np.allclose(both, alone[0] + alone[1])
    register_plugins()
    all_lights.register()
    summed = _mitsuba_image(mi, _one_sphere([red, blue]), {"type": all_lights.NAME})
    np.testing.assert_allclose(summed, alone[0] + alone[1], atol=1e-6)


def test_emitter_samples_multiplies_delta_lights_by_k(mi):
    """mitsuba 3.9.1 (PR 1863): ``emitter_samples = k`` scales delta-light contributions by k, so we keep 1."""
    scene = _one_sphere([{"direction": [0.3, 0.2, -1]}])
    one = _mitsuba_image(mi, scene, {"type": "direct"})
    three = _mitsuba_image(mi, scene, {"type": "direct", "emitter_samples": 3})
    lit = one > 1e-3
    np.testing.assert_allclose(three[lit] / one[lit], 3.0, rtol=1e-5)


def test_direct_traces_shadow_rays(mi):
    scene = scene_from_dict({"camera": {"resolution": [16, 16], "field_of_view": 1.2},
                             "spheres": [{"center": [0, 0, 6], "radius": 2}, {"center": [0, 1.5, 3.5], "radius": 0.4}],
                             "lights": [{"direction": [0, 1, -0.4]}]}, "<test>")
    theirs = _mitsuba_image(mi, scene, {"type": "direct"})
    ours = render(scene).image  # shadows = false: the small sphere's shadow is not there
    shadow_on = render(replace(scene, render=replace(scene.render, shadows=True))).image
    shadowed = (ours.max(-1) > 0.1) & (shadow_on.max(-1) == 0)
    assert shadowed.any() and np.all(theirs[shadowed] == 0)


def test_builtin_point_light_falls_off_and_ours_does_not(mi):
    register_plugins()
    builtin = mi.load_dict({"type": "point", "position": [0, 0, 0], "intensity": {"type": "rgb", "value": 1.0}})
    ours = mi.load_dict({"type": point_no_falloff.NAME, "position": [0, 0, 0], "intensity": {"type": "rgb", "value": 1.0}})
    weights = {}
    for name, emitter in (("builtin", builtin), ("ours", ours)):
        values = []
        for distance in (1.0, 4.0):
            it = mi.Interaction3f()
            it.p = mi.Point3f(0, 0, distance)
            ds, weight = emitter.sample_direction(it, mi.Point2f(0.5, 0.5))
            assert np.allclose(np.array(ds.d).ravel(), [0, 0, -1]) and np.isclose(float(np.ravel(ds.dist)[0]), distance)
            values.append(float(np.ravel(np.array(weight))[0]))
        weights[name] = values
    assert weights["builtin"][0] / weights["builtin"][1] == pytest.approx(16.0, rel=1e-6)
    assert weights["ours"][0] == weights["ours"][1] == pytest.approx(1.0)


def test_area_emitter_lights_other_spheres_under_direct_but_not_all_lights(mi):
    scene = scene_from_dict({"camera": {"resolution": [24, 24], "field_of_view": 1.5},
                             "spheres": [{"center": [0, -0.7, 5], "radius": 0.6, "ambient": 2.0, "lambert": 0},
                                         {"center": [0, 0.7, 5], "radius": 0.6}], "lights": []}, "<test>")
    register_plugins()
    all_lights.register()
    ours = render(scene, outputs=("image", "sphere"))
    second = ours.sphere == 1
    direct = _mitsuba_image(mi, scene, {"type": "direct"}, spp=64, jitter=True)
    summed = _mitsuba_image(mi, scene, {"type": all_lights.NAME})
    assert direct[second].max() > 0.01  # the ambient sphere lights its neighbour
    assert np.all(summed[second] == 0) and np.all(ours.image[second] == 0)


# --- our plugins ---------------------------------------------------------------------------------


def test_phong_bsdf_eval_is_the_report_formula(mi, rng):
    register_plugins()
    albedo, lambert, specular, k = 0.7, np.array([0.9, 0.5, 0.1]), np.array([0.2, 0.6, 1.0]), 12.0
    bsdf = mi.load_dict({"type": phong_bsdf.NAME, "exponent": k,
                         "albedo": {"type": stripes_texture.NAME, "high_r": albedo, "high_g": albedo, "high_b": albedo},
                         "lambert": {"type": "rgb", "value": list(lambert)},
                         "specular": {"type": "rgb", "value": list(specular)}})
    for _ in range(20):
        wi, wo = (v / np.linalg.norm(v) for v in (rng.normal(size=3), rng.normal(size=3)))
        wi[2], wo[2] = abs(wi[2]), abs(wo[2])
        reflected = 2 * wo[2] * np.array([0, 0, 1.0]) - wo  # R = 2 (n.l) n - l
        expected = albedo * (lambert * wo[2] + specular * max(0.0, wi @ reflected) ** k) / math.pi
        value = np.array(bsdf.eval(mi.BSDFContext(), _frame_interaction(mi, wi), mi.Vector3f(*map(float, wo)))).ravel()
        np.testing.assert_allclose(value, expected, rtol=1e-5, atol=1e-7)
        below = np.array(bsdf.eval(mi.BSDFContext(), _frame_interaction(mi, wi), mi.Vector3f(float(wo[0]), float(wo[1]), float(-wo[2]))))
        assert np.all(below == 0)  # a light below the surface is blocked by the sphere itself


def test_phong_bsdf_sampling_passes_mitsubas_chi2(mi, chosen_variant):
    if mi.variant().startswith("scalar"):
        pytest.skip("mitsuba.chi2 needs a vectorised variant")
    from mitsuba.chi2 import BSDFAdapter, ChiSquareTest, SphericalDomain

    register_plugins()
    plugin = {"type": phong_bsdf.NAME, "exponent": 8.0,
              "albedo": {"type": stripes_texture.NAME, "high_r": 1.0, "high_g": 1.0, "high_b": 1.0},
              "specular": {"type": "rgb", "value": 0.5}}
    for wi in ([0, 0, 1], [0.6, 0.0, 0.8]):
        sample, pdf = BSDFAdapter(phong_bsdf.NAME, plugin, wi=wi)
        test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf, sample_dim=3)
        assert test.run(), test.messages


def test_stripes_texture_equals_the_stripes_rule(mi, rng):
    register_plugins()
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    texture = mi.load_dict({"type": stripes_texture.NAME, "axis_r": list(axis), "count_r": 7, "low_r": 0.2, "high_r": 0.9,
                            "high_g": 0.4, "low_g": 0.4, "high_b": 0.0})
    normals = rng.normal(size=(200, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    expected = stripes(tuple(normals.T), tuple(axis), 7, 0.2, 0.9)
    for n, value in zip(normals, expected):
        si = mi.SurfaceInteraction3f()
        si.n = mi.Normal3f(*map(float, n))
        got = np.array(texture.eval(si)).ravel()
        assert got[0] == pytest.approx(value, rel=1e-6) and got[1] == pytest.approx(0.4) and got[2] == 0


@pytest.mark.parametrize("count", [4, 7])
def test_stripes_texture_clamps_the_pole_as_the_stripes_rule_does(mi, count):
    """At the pole, n = axis, ``(n.axis + 1)/2 count`` is ``count`` exactly: the band is clamped to ``count - 1``
    in the report's rule and in the plugin alike (unclamped, the pole's band has the other parity). No pixel
    centre of the validation scenes lies at a pole, so random normals never test it."""
    register_plugins()
    texture = mi.load_dict({"type": stripes_texture.NAME, "axis_r": [0.0, 0.0, 1.0], "count_r": count, "low_r": 0.2,
                            "high_r": 0.9, "high_g": 0.4, "low_g": 0.4, "high_b": 0.0})
    for pole in ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)):
        si = mi.SurfaceInteraction3f()
        si.n = mi.Normal3f(*pole)
        expected = float(stripes(tuple(np.array([[c] for c in pole])), (0.0, 0.0, 1.0), count, 0.2, 0.9)[0])
        assert np.array(texture.eval(si)).ravel()[0] == pytest.approx(expected, rel=1e-6), (pole, expected)


# --- the comparisons -----------------------------------------------------------------------------

#: The most samples per pixel the tests' statistical check may choose (the CLI's default is 4096).
TEST_SPP = 1024
#: Our sub-pixel grid in the tests (the CLI's is 16 x 16).
TEST_OUR_SAMPLES = 8


def test_shading_scenes_are_found():
    names = {p.stem for p in SHADING_SCENES}
    assert {"shade_coloured_lights", "shade_point_and_directional", "shade_specular_high", "shade_specular_low",
            "shade_channel_weights", "shade_patterns", "shade_shadows"} <= names
    assert len(FIGURE_SCENES) == 14


@pytest.mark.parametrize("path", FIGURE_SCENES + SHADING_SCENES, ids=lambda p: p.stem)
def test_scene_shading_agrees_with_mitsuba(mi, chosen_variant, path):
    summary = shading.check_scene(small(path), chosen_variant[0], chosen_variant[1], max_spp=TEST_SPP,
                                  our_samples=TEST_OUR_SAMPLES, mutants=()).summary
    assert summary["expressible"], summary["why_not"]
    assert summary["unexplained_pixels"] == 0, summary
    if summary["constant_image"]:
        assert summary["statistical_status"] == "constant, equal" and summary["ztest_pass_fraction"] is None, summary
    else:  # the check has power: it sees a 1 % bias, and rejects ours x 1.02
        assert summary["min_detectable_bias"] <= shading.TARGET_BIAS, summary
        assert summary["ztest_pass_fraction"] >= summary["ztest_required_fraction"], summary
        assert summary["negative_control_rejected"] is True, summary
    assert summary["passed"] is True and summary["variant"] == chosen_variant[0]


def test_a_constant_image_is_compared_exactly_and_a_difference_fails(mi, chosen_variant, monkeypatch):
    """fig07 renders all zeros: compared pixel by pixel, no Z-test; a Mitsuba image off by one pixel fails."""
    scene = small(_scene("fig07_blackbody"))
    summary = shading.check_scene(scene, chosen_variant[0], max_spp=TEST_SPP, our_samples=TEST_OUR_SAMPLES, mutants=()).summary
    assert summary["constant_image"] is True and summary["ztest_pass_fraction"] is None
    assert summary["statistical_passed"] is True and summary["constant_pixels_differing"] == 0
    true_moments = shading.moments

    def one_pixel_lit(*args):
        mean, variance, rgb, timing = true_moments(*args)
        rgb = rgb.copy()
        rgb[3, 4, 1] = 1e-3
        return mean, variance, rgb, timing

    monkeypatch.setattr(shading, "moments", one_pixel_lit)
    summary = shading.check_scene(scene, chosen_variant[0], max_spp=TEST_SPP, our_samples=TEST_OUR_SAMPLES, mutants=()).summary
    assert summary["passed"] is False and summary["constant_pixels_differing"] == 1


def test_a_check_without_power_is_not_tested_and_not_a_pass(mi, chosen_variant):
    """At most 4 samples per pixel the Z-test cannot see a 1 % bias on the dim fig06: not tested, passed null."""
    scene = small(_scene("fig06_no_green_light"))
    summary = shading.check_scene(scene, chosen_variant[0], max_spp=4, pilot_spp=4, our_samples=TEST_OUR_SAMPLES, mutants=()).summary
    assert summary["min_detectable_bias"] > shading.TARGET_BIAS
    assert summary["statistical_status"] == "not tested" and summary["statistical_passed"] is None
    assert summary["negative_control_rejected"] is None and summary["passed"] is None


@pytest.mark.parametrize("name", ["fig02_stripes", "fig08_turquoise_light", "shade_patterns", "fig10_zoom_blur",
                                  "fig12_white_20", "shade_coloured_lights"])
def test_negative_control_ours_times_1_02_is_rejected(mi, chosen_variant, name):
    path = next(p for p in FIGURE_SCENES + SHADING_SCENES if p.stem == name)
    summary = shading.check_scene(small(path), chosen_variant[0], max_spp=TEST_SPP, our_samples=TEST_OUR_SAMPLES, mutants=()).summary
    assert summary["negative_control_rejected"] is True, summary
    assert summary["negative_control_pass_fraction"] < shading.REQUIRED_FRACTION


def _exponent_up_2_percent(scene):
    return replace(scene, camera=replace(scene.camera, specular_exponent=scene.camera.specular_exponent * 1.02))


def _lambert_up_one_permille(scene):
    return replace(scene, spheres=tuple(replace(s, lambert=tuple(v * 1.001 for v in s.lambert)) for s in scene.spheres))


@pytest.mark.parametrize("name, perturb", [("shade_specular_low", _exponent_up_2_percent),
                                           ("fig02_stripes", _lambert_up_one_permille)])
def test_pixel_centre_negative_controls_are_caught(mi, chosen_variant, name, perturb):
    """Our exponent off by 2 %, or our Lambert weight off by 0.1 %: unexplained pixels at pixel centres."""
    path = next(p for p in FIGURE_SCENES + SHADING_SCENES if p.stem == name)
    scene = shading.comparable(small(path))
    centres = shading.compare_centres(scene, chosen_variant[0], render(perturb(scene)).image)
    assert np.count_nonzero(centres.explanation.codes < 0) > 100


def _scene(name):
    return next(p for p in FIGURE_SCENES + SHADING_SCENES if p.stem == name)


def test_fig12_largest_error_is_two_shadow_segments_within_mitsubas_origin_offset(mi, chosen_variant):
    """At fig12's own 512 x 512 the 5.18 error's pixels are decided by a shadow segment grazing sphere 0,
    within Mitsuba's origin offset ``mag``; with the offset left out of the bound, one is unexplained."""
    from reference import load_scene

    scene = shading.comparable(load_scene(_scene("fig12_white_20")), shadows_forced=True)  # its shadow edges
    ours = render(scene).image
    centres = shading.compare_centres(scene, chosen_variant[0], ours)
    codes = centres.explanation.codes
    assert np.count_nonzero(codes) == 2 and np.all(codes[codes != 0] == 2)
    assert centres.error.max() > 5
    listed = centres.explanation.shadow_pixels
    assert len(listed) == 2
    for pixel in listed:
        (segment,) = pixel["segments"]
        assert (segment["light"], segment["blocker"]) == (1, 0)
        assert segment["l_minus_r"] < 0 and abs(segment["l_minus_r"]) <= segment["tolerance"]
        assert segment["mag"] == pytest.approx(segment["tolerance"], rel=0.3)  # the offset, not rounding, explains it
    unmodelled = shading.explain(scene, chosen_variant[0], centres.error, centres.bound, centres.discrepancy,
                                 offset=False)
    assert np.count_nonzero(unmodelled.codes < 0) >= 1


def test_a_blocker_moved_by_a_pixel_leaves_its_shadow_edge_unexplained(mi, chosen_variant):
    """Mitsuba given shade_shadows with its small blocker moved one pixel's footprint along the camera's
    line of sight: the shadow edge moves, and the pixels between the edges are beyond every bound."""
    scene = shading.comparable(small(_scene("shade_shadows")))
    ours = render(scene).image
    blocker = scene.spheres[1]
    centre = np.asarray(blocker.center) - np.asarray(scene.camera.position)
    distance = np.linalg.norm(centre)
    pixel = distance * scene.camera.field_of_view / scene.camera.resolution[0]  # x = z W / N
    moved = tuple(np.asarray(blocker.center) + pixel * centre / distance)
    theirs_scene = replace(scene, spheres=(scene.spheres[0], replace(blocker, center=moved), *scene.spheres[2:]))
    centres = shading.compare_centres(scene, chosen_variant[0], ours, mitsuba_side=theirs_scene)
    unexplained = centres.explanation.codes < 0
    ids = render(scene, outputs=("sphere",)).sphere
    assert np.count_nonzero(unexplained & (ids == 0)) > 0  # on the big sphere, in the shadow
    assert np.count_nonzero(shading.compare_centres(scene, chosen_variant[0], ours).explanation.codes < 0) == 0


def test_scalar_variant_agrees_on_a_small_scene():
    use_variant("scalar_rgb")
    path = next(p for p in SHADING_SCENES if p.stem == "shade_point_and_directional")
    summary = shading.check_scene(small(path, side=16), "scalar_rgb", max_spp=64, our_samples=4, mutants=()).summary
    assert summary["unexplained_pixels"] == 0 and summary["deterministic_max_abs_error_inner"] < FLOAT32_RENDER
    assert summary["statistical_status"] in ("passed", "not tested"), summary  # 16 x 16 pixels: little power


def test_camera_inside_a_sphere_is_compared_with_its_back_faces_stepped_over(mi, chosen_variant):
    """The report culls the sphere around the camera; all_lights steps over its inside wall, so both sides
    see the small sphere inside it, and nothing else."""
    scene = scene_from_dict({"camera": {"resolution": [8, 8]},
                             "spheres": [{"center": [0, 0, 0.5], "radius": 3}, {"center": [0, 0, 2], "radius": 0.5}],
                             "lights": [{"direction": [0, 0, -1]}]}, "<test>")
    summary = shading.check_scene(scene, chosen_variant[0], max_spp=TEST_SPP, our_samples=TEST_OUR_SAMPLES,
                                  mutants=()).summary
    assert summary["expressible"] is True and summary["unexplained_pixels"] == 0
    assert summary["statistical_integrator"] == "all_lights" and "inside wall" in summary["statistical_note"]
    assert summary["passed"] is not False
    assert np.count_nonzero(render(shading.comparable(scene)).image) > 0


def test_render_direct_is_comparable_to_our_image(mi):
    """One light, pixel centres: Mitsuba's own ``direct`` equals our image, scale and post included."""
    path = next(p for p in FIGURE_SCENES if p.stem.startswith("fig10"))  # zoomed out, with a blur
    scene = small(path)
    scene = replace(scene, lights=scene.lights[:1])
    ours = render(replace(scene, render=replace(scene.render, shadows=True))).image
    theirs = mitsuba_render.render_direct(scene, spp=1, jitter=False)
    assert theirs.shape == ours.shape and theirs.dtype == np.float64
    assert np.abs(theirs - ours).max() < FLOAT32_RENDER


def test_cli_writes_report_and_json(mi, chosen_variant, tmp_path):
    from raycast.cli import main

    path = next(p for p in SHADING_SCENES if p.stem == "shade_specular_low")
    small_file = tmp_path / "low.toml"
    small_file.write_text(path.read_text() + "\n[camera]\n" if "[camera]" not in path.read_text() else
                          path.read_text().replace("[camera]", "[camera]\nresolution = [32, 32]"), encoding="utf-8")
    out = tmp_path / "result.json"
    code = main(["validate", "shading", str(small_file), "--variant", chosen_variant[0], "--spp", "64",
                 "--report", str(tmp_path / "report"), "--json", str(out)])
    result = json.loads(out.read_text())["low"]
    assert code == exit_status([result["passed"]])  # 3 where the z-test lacks the power at 64 spp, not 0
    for key in ("variant", "deterministic_max_abs_error", "deterministic_mean_abs_error", "unexplained_pixels",
                "ztest_pass_fraction", "ztest_required_fraction", "negative_control_rejected", "delta_e2000_mean",
                "flip_mean", "seconds", "min_detectable_bias", "constant_image", "statistical_status"):
        assert key in result
    assert result["variant"] == chosen_variant[0] and result["pixels"] == 32 * 32
    assert chosen_variant[0] in (tmp_path / "report" / "shading.md").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("path", FIGURE_SCENES + SHADING_SCENES, ids=lambda p: p.stem)
def test_scene_shading_at_its_own_resolution(mi, chosen_variant, path):
    """The CLI's run (spp chosen up to 4096, 16 x 16 of ours), at the scene file's resolution."""
    from reference import load_scene

    summary = shading.check_scene(load_scene(path), chosen_variant[0], mutants=()).summary
    assert summary["unexplained_pixels"] == 0, summary
    assert summary["passed"] is True, summary
    assert summary["constant_image"] or summary["min_detectable_bias"] <= shading.TARGET_BIAS, summary


def test_a_failing_scene_writes_image_reference_error_and_p_values(mi, chosen_variant, tmp_path, monkeypatch):
    """A reference 5 % too bright fails the Z-test; the report then carries the four images."""
    from dataclasses import replace

    true_render = shading.render

    def too_bright(scene, outputs=("image",), **kwargs):
        result = true_render(scene, outputs=outputs, **kwargs)
        return result if result.image is None else replace(result, image=result.image * 1.05)

    monkeypatch.setattr(shading, "render", too_bright)
    check = shading.check_scene(small(SHADING_SCENES[0]), chosen_variant[0], max_spp=TEST_SPP,
                                our_samples=TEST_OUR_SAMPLES, mutants=())
    assert check.summary["passed"] is False
    assert check.summary["ztest_pass_fraction"] < shading.REQUIRED_FRACTION
    shading.write_markdown(tmp_path, {"bright": check}, chosen_variant[0], "test", TEST_SPP)
    for name in ("image", "reference", "error", "pvalue"):
        assert (tmp_path / f"bright_ztest_{name}.exr").stat().st_size > 0
    assert "**FAIL**" in (tmp_path / "shading.md").read_text()


def test_a_sphere_listed_twice_does_not_shadow_itself(mi, chosen_variant):
    """geo_overlap_ties: a twin's surface holds every shading point, and must not shadow it by rounding."""
    path = SHADING_SCENES[0].parent / "geo_overlap_ties.toml"
    check = shading.check_scene(small(path), chosen_variant[0], max_spp=TEST_SPP, our_samples=TEST_OUR_SAMPLES, mutants=())
    assert check.summary["unexplained_pixels"] == 0, check.summary
    assert check.summary["ztest_pass_fraction"] >= shading.REQUIRED_FRACTION, check.summary


def test_mi_render_returns_before_its_kernel_runs(mi):
    """In the JIT variants ``mi.render`` returns an unevaluated tensor: ``dr.sync_thread()`` alone does not
    run it, so a timer must evaluate it (``dr.eval``, or a copy to NumPy as :func:`mitsuba_render.render_raw` does)."""
    if mi.variant().startswith("scalar"):
        pytest.skip("a JIT-variant fact")
    import drjit as dr

    loaded = mitsuba_render.load_direct(small(SHADING_SCENES[0], side=16), 4, True)
    image = mi.render(loaded.mitsuba_scene, spp=4)
    assert image.array.state == dr.VarState.Unevaluated
    dr.sync_thread()
    assert image.array.state == dr.VarState.Unevaluated
    dr.eval(image)
    assert image.array.state == dr.VarState.Evaluated


# --- false failures: a constant image, a 1 x 1 image, --spp below the pilot --------------------------


def test_an_ambient_only_sphere_filling_the_view_is_constant_and_passes_within_its_bound(mi, chosen_variant):
    """Mitsuba's float32 mean of a constant image is not our float64 value (1.2e-8 off at 0.3): compared within
    constant_bound, K u (1 + spp) |value|, it passes; compared exactly, it failed."""
    scene = scene_from_dict({"camera": {"resolution": [8, 8]},
                             "spheres": [{"center": [0, 0, 3], "radius": 2.9, "ambient": 0.3, "lambert": 0,
                                          "specular": 0}], "lights": [{"direction": [1, 1, -1]}]}, "<test>")
    summary = shading.check_scene(scene, chosen_variant[0], max_spp=64, our_samples=4, mutants=()).summary
    assert summary["constant_image"] is True and summary["constant_pixels_differing"] == 0, summary
    assert 0 < summary["constant_max_abs_error"] <= summary["constant_bound"], summary
    assert summary["constant_bound"] == pytest.approx(shading.constant_bound(0.3, shading.PILOT_SPP,
                                                                            chosen_variant[0], "float64"))
    assert summary["passed"] is True


def test_a_one_pixel_image_is_not_a_constant_image(mi, chosen_variant):
    """A 1 x 1 image is one pixel average, not one radiance: it goes to the Z-test (here without the power to see
    1 %, so NOT TESTED, as 2 x 2 is), never to the exact comparison that failed every 1 x 1 image."""
    white = scene_from_dict({"camera": {"resolution": [1, 1]}, "spheres": [{"center": [0.3, 0, 5], "radius": 1}],
                             "lights": [{"direction": [1, 1, -1]}]}, "<test>")  # grey: R = G = B
    summary = shading.check_scene(white, chosen_variant[0], max_spp=64, our_samples=4, mutants=()).summary
    assert summary["constant_image"] is False and summary["ztest_pass_fraction"] is not None, summary
    assert summary["passed"] is not False, summary


def test_spp_below_the_pilot_is_the_spp_recorded(mi, chosen_variant, tmp_path):
    """--spp 1 caps the pilot too: the record says 1 sample, not the pilot's 16 (and without power: exit 3)."""
    from raycast.cli import main
    from validation.runner import NOT_TESTED

    path = next(p for p in SHADING_SCENES if p.stem == "shade_specular_low")
    small_file = tmp_path / "low.toml"
    small_file.write_text(path.read_text().replace("[camera]", "[camera]\nresolution = [8, 8]"), encoding="utf-8")
    out = tmp_path / "result.json"
    assert main(["validate", "shading", str(small_file), "--variant", chosen_variant[0], "--spp", "1",
                 "--json", str(out)]) == NOT_TESTED
    result = json.loads(out.read_text())["low"]
    assert result["spp"] == 1 and result["pilot_spp"] == 1 and result["statistical_status"] == "not tested", result


@pytest.mark.parametrize("path", EXTRA_SCENES, ids=lambda p: p.stem)
def test_the_extra_scenes_agree_with_mitsuba(mi, chosen_variant, path):
    """The stable numerics (no other validation scene uses them) and a pixel centre at a stripe pole (which a
    stripes plugin without its pole clamp renders in the other band: 0.8 off, unexplained), at their own size."""
    from reference import load_scene

    scene = load_scene(path)
    summary = shading.check_scene(scene, chosen_variant[0], max_spp=TEST_SPP, our_samples=TEST_OUR_SAMPLES,
                                  mutants=()).summary
    assert summary["unexplained_pixels"] == 0 and summary["passed"] is True, summary
    assert summary["constant_image"] is False and summary["min_detectable_bias"] <= shading.TARGET_BIAS, summary
    if path.stem == "stable_numerics":
        assert scene.render.numerics == "stable"
