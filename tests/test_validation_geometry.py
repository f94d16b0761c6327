"""Geometry cross-checks against Mitsuba 3, and the Mitsuba facts the translation relies on.

Marker ``validation``: skipped (with the reason) only when mitsuba cannot be imported.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from reference import Camera, Scene, Sphere, render
from validation_fixtures import (EXTRA_SCENES, FIGURE_SCENES, GEOMETRY_SCENES, chosen_variant, mi,  # noqa: F401
                                 require_mitsuba, small)

pytestmark = pytest.mark.validation
require_mitsuba()

from validation import geometry  # noqa: E402
from validation.mitsuba import trace as mitsuba_trace
from validation.bounds import SAFETY_FACTOR, UNIT_ROUNDOFF  # noqa: E402
from validation.mitsuba.scene import fov_degrees, to_mitsuba_dict  # noqa: E402
from validation.rays import primary_rays  # noqa: E402
from validation.mitsuba.variant import choose_variant, use_variant  # noqa: E402


def _sensor(mi, **params):
    data = {"type": "perspective", "fov": 90.0, "near_clip": 0.01,
            "film": {"type": "hdrfilm", "width": 200, "height": 100}}
    data.update(params)
    return mi.load_dict(data)


def _sample_ray(mi, sensor, x, y):
    if mi.variant().startswith("scalar"):
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(x, y), mi.Point2f(0.5, 0.5))
        return np.array(ray.o), np.array(ray.d)
    ray, _ = sensor.sample_ray(mi.Float(0.0), mi.Float(0.5), mi.Point2f(x, y), mi.Point2f(0.5, 0.5))
    return np.array(ray.o)[:, 0], np.array(ray.d)[:, 0]


# --- facts of Mitsuba 3 the translation relies on ------------------------------------------------


def test_perspective_looks_along_z_with_y_up_and_x_left(mi):
    sensor = _sensor(mi)
    _, centre = _sample_ray(mi, sensor, 0.5, 0.5)
    _, left = _sample_ray(mi, sensor, 0.0, 0.5)
    _, top = _sample_ray(mi, sensor, 0.5, 0.0)
    np.testing.assert_allclose(centre, [0, 0, 1], atol=1e-6)
    assert left[0] > 0.5 and abs(left[1]) < 1e-6  # film left edge: +X
    assert top[1] > 0.2 and abs(top[0]) < 1e-6  # film top edge: +Y


def test_fov_axis_defaults_to_x_and_pixels_are_square(mi):
    sensor = _sensor(mi)  # 200 x 100 film, fov 90 degrees, no fov_axis given
    _, left = _sample_ray(mi, sensor, 0.0, 0.5)
    _, top = _sample_ray(mi, sensor, 0.5, 0.0)
    assert left[0] / left[2] == pytest.approx(math.tan(math.radians(45)), rel=1e-6)  # the width spans the fov
    assert top[1] / top[2] == pytest.approx(0.5, rel=1e-6)  # the height spans width * 100/200


def test_rays_start_on_the_near_clip_plane(mi):
    sensor = _sensor(mi, near_clip=0.25)
    origin, direction = _sample_ray(mi, sensor, 0.1, 0.8)
    assert origin[2] == pytest.approx(0.25, rel=1e-6)
    np.testing.assert_allclose(origin, direction * 0.25 / direction[2], rtol=1e-5)


def test_stratified_sampler_without_jitter_puts_samples_at_stratum_centres(mi):
    for count, expected in ((1, [0.5]), (4, [0.25, 0.75])):
        sampler = mi.load_dict({"type": "stratified", "sample_count": count, "jitter": False})
        if mi.variant().startswith("scalar"):
            sampler.seed(0)
            points = []
            for _ in range(count):
                points.append(tuple(np.array(sampler.next_2d())))
                sampler.advance()
            points = np.array(points)
        else:
            sampler.seed(0, count)
            points = np.array(sampler.next_2d()).T
        assert sorted(set(points[:, 0].round(12))) == expected
        assert sorted(set(points[:, 1].round(12))) == expected


def test_hdrfilm_default_filter_is_gaussian_and_box_covers_one_pixel(mi):
    film = mi.load_dict({"type": "hdrfilm", "width": 4, "height": 4})
    assert "Gaussian" in str(film.rfilter())
    box = mi.load_dict({"type": "hdrfilm", "width": 4, "height": 4, "rfilter": {"type": "box"}})
    assert "Box" in str(box.rfilter()) and box.rfilter().radius() == pytest.approx(0.5)


def test_translated_camera_matches_our_pixel_grid(mi):
    """Mitsuba's sensor from ``to_mitsuba_dict`` at pixel centres gives our rays (non-square, wide)."""
    scene = Scene(camera=Camera(field_of_view=3.0, focal_length=1.5, resolution=(5, 8)),
                  spheres=(Sphere((0.0, 0.0, 5.0), 1.0),))
    assert fov_degrees(scene) == pytest.approx(math.degrees(2 * math.atan(3.0 * 8 / 5 / 3.0)))
    sensor = mi.load_dict(to_mitsuba_dict(scene, integrator={"type": "aov", "aovs": "p:position"})).sensors()[0]
    _, d_mitsuba = mitsuba_trace.sensor_rays(mi, sensor, 5, 8)
    rays = primary_rays(scene)
    angles = geometry._angle_deg(d_mitsuba.reshape(-1, 3), rays.direction.reshape(-1, 3))
    assert angles.max() < math.degrees(SAFETY_FACTOR * UNIT_ROUNDOFF["float32"])
    # the output's top row is our largest X, its left column our smallest Y
    assert d_mitsuba[0, 3, 0] > 0 and d_mitsuba[-1, 3, 0] < 0 and d_mitsuba[2, 0, 1] < 0


# --- variant choice ------------------------------------------------------------------------------


def test_unknown_variant_is_a_user_error():
    from reference import SceneError

    with pytest.raises(SceneError, match="unknown Mitsuba variant"):
        choose_variant("no_such_variant")
    assert choose_variant("scalar_rgb") == ("scalar_rgb", "requested with --variant")


# --- the comparisons -----------------------------------------------------------------------------


def test_fourteen_figure_scenes_are_found():
    assert len(FIGURE_SCENES) == 14, [p.name for p in FIGURE_SCENES]


def test_geometry_scenes_are_found():
    names = {p.stem for p in GEOMETRY_SCENES}
    assert {"geo_overlap_ties", "geo_camera_moved", "geo_wide_fov", "geo_narrow_fov", "geo_behind_camera",
            "geo_inside_sphere"} <= names


def _assert_passes(summary):
    assert summary["unexplained_disagreements"] == 0, summary
    assert summary["image_unexplained"] == 0, summary
    assert summary["z_beyond_bound"] == 0 and summary["normal_beyond_bound"] == 0, summary
    assert summary["camera_rays_beyond_bound"] == 0, summary
    assert summary["image_position_beyond_bound"] == 0, summary
    assert summary["passed"]


@pytest.mark.parametrize("path", FIGURE_SCENES + GEOMETRY_SCENES + EXTRA_SCENES, ids=lambda p: p.stem)
def test_scene_geometry_agrees_with_mitsuba(mi, chosen_variant, path):
    summary = geometry.check_scene(small(path), chosen_variant[0], chosen_variant[1], mutants=()).summary
    _assert_passes(summary)
    assert summary["variant"] == chosen_variant[0]


def test_ties_and_camera_inside_are_explained(mi, chosen_variant):
    ties = geometry.check_scene(small(GEOMETRY_SCENES[0].with_name("geo_overlap_ties.toml")), chosen_variant[0], mutants=())
    assert ties.summary["sphere_disagreements"] > 0  # the sphere listed twice: Mitsuba picks either
    assert ties.summary["explained"].get("tie", 0) == ties.summary["sphere_disagreements"]
    inside = geometry.check_scene(small(GEOMETRY_SCENES[0].with_name("geo_inside_sphere.toml")), chosen_variant[0], mutants=())
    assert inside.summary["image_explained"].get("camera inside sphere", 0) > 0
    assert inside.summary["unexplained_disagreements"] == 0  # trace_front steps over the far wall


def test_scalar_variant_agrees_on_a_small_scene():
    mi = use_variant("scalar_rgb")
    scene = small(GEOMETRY_SCENES[0].with_name("geo_camera_moved.toml"), side=24)
    _assert_passes(geometry.check_scene(scene, "scalar_rgb", mutants=()).summary)


def test_negative_control_a_sphere_moved_by_one_part_in_ten_thousand_fails(mi, chosen_variant):
    scene = small(GEOMETRY_SCENES[0].with_name("geo_camera_moved.toml"))
    sphere = scene.spheres[0]
    moved = replace(sphere, center=tuple(c * (1 + 1e-4) for c in sphere.center))
    ours = replace(scene, spheres=(moved,) + scene.spheres[1:])
    summary = geometry.check_scene(ours, chosen_variant[0], mitsuba_side=scene, mutants=()).summary
    assert not summary["passed"]
    assert summary["z_beyond_bound"] > 0


def test_cli_writes_report_and_json(mi, chosen_variant, tmp_path):
    from raycast.cli import main

    scene = GEOMETRY_SCENES[0].with_name("geo_overlap_ties.toml")
    small_file = tmp_path / "ties.toml"
    small_file.write_text(scene.read_text() + "", encoding="utf-8")
    out = tmp_path / "result.json"
    code = main(["validate", "geometry", str(small_file), "--variant", chosen_variant[0],
                 "--report", str(tmp_path / "report"), "--json", str(out)])
    assert code == 0
    result = json.loads(out.read_text())["ties"]
    for key in ("variant", "pixels", "mask_disagreements", "sphere_disagreements", "unexplained_disagreements",
                "max_rel_z_error", "max_normal_angle_deg", "max_camera_ray_angle_deg", "seconds"):
        assert key in result
    assert result["variant"] == chosen_variant[0] and result["variant_reason"] == "requested with --variant"
    report = (tmp_path / "report" / "geometry.md").read_text()
    assert "llvm" in report or "scalar" in report or "cuda" in report
    assert (tmp_path / "report" / "ties_geometry.png").exists()  # the tie disagreements, drawn


def test_shape_index_numbering_is_not_ours_and_aov_image_maps_it(mi):
    """In the JIT variants ``shape_index`` is Mitsuba's registry id, which grows with every scene loaded
    in the process; :func:`aov_image` maps each value to our sphere by the hit positions."""
    if mi.variant().startswith("scalar"):
        pytest.skip("registry ids are a JIT-variant fact")
    scene = Scene(camera=Camera(resolution=(6, 6)), spheres=(Sphere((0.0, -1.0, 5.0), 1.0), Sphere((0.0, 1.0, 5.0), 1.0)))
    data = to_mitsuba_dict(scene, integrator={"type": "aov", "aovs": "id:shape_index"})
    loaded = [mi.load_dict(data) for _ in range(2)]  # both alive: two sets of registry ids
    raw = [set(np.unique(np.array(mi.render(s))[..., -1])) - {0.0} for s in loaded]
    assert len(raw[0]) == len(raw[1]) == 2 and raw[0] != raw[1]
    _, ours = geometry.aov_image(mi, scene)
    expected = render(scene, outputs=("sphere",)).sphere
    np.testing.assert_array_equal(ours, expected)


@pytest.mark.slow
def test_every_scene_at_its_own_resolution(mi, chosen_variant):
    """The CLI's run: every figure and geometry scene at its file's resolution (seconds in llvm_ad_rgb)."""
    from reference import load_scene

    for path in FIGURE_SCENES + GEOMETRY_SCENES:
        _assert_passes(geometry.check_scene(load_scene(path), chosen_variant[0], mutants=()).summary)


# --- the camera-ray angle bound grows with the image plane ------------------------------------------


@pytest.mark.parametrize("resolution", [(1, 400), (4, 400), (400, 1), (16, 4000)], ids=str)
def test_a_wide_image_with_nothing_wrong_passes(mi, chosen_variant, resolution):
    """Mitsuba's camera rays are off ours by its float32 film position times the image plane's half-extent (163
    u_s at [1, 400]): a constant K u_s failed these with 0 disagreements; E_cam = K u_s max(1, s_X, s_Y) holds."""
    scene = Scene(camera=Camera(resolution=resolution), spheres=(Sphere(center=(0.0, 0.0, 5.0), radius=1.0),))
    summary = geometry.check_scene(scene, chosen_variant[0], mutants=()).summary
    assert summary["camera_rays_beyond_bound"] == 0 and summary["unexplained_disagreements"] == 0, summary
    assert summary["passed"], summary
    half = max(scene.camera.field_of_view / 2 * m / n for n, m in [resolution])
    assert summary["camera_ray_angle_bound_deg"] == pytest.approx(
        math.degrees(SAFETY_FACTOR * (UNIT_ROUNDOFF["float32"] + UNIT_ROUNDOFF["float64"]) * max(1.0, half)))


def test_the_camera_ray_bound_is_tight_on_the_validation_scenes(mi, chosen_variant):
    """Held both ways: no ray beyond E_cam, and some scene's rays use a tenth of it (geo_wide_fov, a quarter),
    so E_cam x 10 fails here. The wide [4, 400] image uses more than a twentieth."""
    worst = {}
    for path in [FIGURE_SCENES[0], *GEOMETRY_SCENES]:
        summary = geometry.check_scene(small(path, 128), chosen_variant[0], mutants=()).summary
        assert summary["camera_rays_beyond_bound"] == 0, (path.stem, summary)
        worst[path.stem] = summary["worst_camera_angle_to_bound"]
    assert 0.1 <= max(worst.values()) <= 1.0, worst
    wide = Scene(camera=Camera(resolution=(4, 400)), spheres=(Sphere(center=(0.0, 0.0, 5.0), radius=1.0),))
    assert 0.05 <= geometry.check_scene(wide, chosen_variant[0], mutants=()).summary["worst_camera_angle_to_bound"] <= 1
