"""Analytic answers of the report's equations on cases with closed forms."""

import math

import numpy as np
import pytest

import reference
from reference.equations.albedo import stripes
from reference.camera import ray_slopes
from reference.culling import footprint
from reference.equations.hit import hit_report, hit_stable

from conftest import TOLERANCE, make_scene

ODD = {"camera": {"resolution": [65, 65]}}  # pixel (32, 32) is exactly on the axis


def centre(array):
    return array[32, 32]


@pytest.mark.parametrize("numerics", ["report", "stable"])
def test_axis_sphere_centre_pixel_z_normal_and_lambert(numerics):
    light = np.array([1.0, 2.0, -3.0]) / math.sqrt(14)
    scene = make_scene(
        [{"center": [0, 0, 5], "radius": 1, "albedo": 0.5, "lambert": [1.0, 0.5, 0.25]}],
        [{"direction": [1, 2, -3], "color": [1, 1, 0.5], "intensity": 2}],
        camera=ODD["camera"], render={"numerics": numerics},
    )
    result = reference.render(scene)
    assert centre(result.z) == 4.0  # z = C - r exactly
    assert centre(result.sphere) == 0
    np.testing.assert_allclose(centre(result.normal), [0, 0, -1], atol=TOLERANCE)
    cos = -light[2]  # n . l with n = (0, 0, -1)
    expected = 0.5 * np.array([1.0, 0.5, 0.25]) * np.array([2.0, 2.0, 1.0]) * cos
    np.testing.assert_allclose(centre(result.image), expected, rtol=TOLERANCE)


def test_specular_peak_when_light_is_behind_the_camera():
    # l = v = -n at the centre pixel: R = 2(n.l)n - l = v, so max(0, v.R)^k = 1 for any k.
    scene = make_scene(
        [{"center": [0, 0, 5], "radius": 1, "lambert": 0, "specular": [0.2, 0.4, 0.8]}],
        [{"direction": [0, 0, -1]}], camera={"resolution": [65, 65], "specular_exponent": 37.0},
    )
    np.testing.assert_allclose(centre(reference.render(scene).image), [0.2, 0.4, 0.8], rtol=TOLERANCE)


def test_ambient_alone_is_albedo_times_ambient():
    scene = make_scene([{"center": [0, 0, 5], "radius": 1, "albedo": [1, 0.5, 0], "ambient": 0.3}], [])
    image = reference.render(scene).image
    hit = reference.render(scene).sphere >= 0
    np.testing.assert_allclose(image[hit], np.broadcast_to([0.3, 0.15, 0.0], image[hit].shape), rtol=TOLERANCE)
    assert np.all(image[~hit] == 0)


def test_dynamic_range_scale_halves_with_two_lights_and_takes_a_number():
    base = dict(spheres=[{"center": [0, 0, 5], "radius": 1}], camera=ODD["camera"])
    one = make_scene(lights=[{"direction": [0, 0, -1]}], **base)
    two = make_scene(lights=[{"direction": [0, 0, -1]}] * 2, **base)
    fixed = make_scene(lights=[{"direction": [0, 0, -1]}] * 2, render={"dynamic_range": 0.25}, **base)
    assert reference.render(one).dynamic_range_scale == 1.0
    assert reference.render(two).dynamic_range_scale == 0.5
    np.testing.assert_allclose(centre(reference.render(two).image), centre(reference.render(one).image))
    np.testing.assert_allclose(centre(reference.render(fixed).image), 0.5 * centre(reference.render(one).image))


def test_hit_points_lie_on_the_sphere_and_are_the_closer_root(rng):
    sx, sy = rng.uniform(-0.3, 0.3, 4000), rng.uniform(-0.3, 0.3, 4000)
    A, B, C, r = 0.4, -0.2, 6.0, 1.5
    for hit in (hit_report, hit_stable):
        z = hit(sx, sy, A, B, C, r)
        ok = np.isfinite(z)
        assert ok.sum() > 1000
        p = np.stack([z * sx, z * sy, z], -1)[ok]
        np.testing.assert_allclose(np.linalg.norm(p - [A, B, C], axis=1), r, rtol=1e-12)
        # the far root of the same ray is at least as far: z is the nearer intersection
        d = np.stack([sx, sy, np.ones_like(sx)], -1)[ok]
        c = np.array([A, B, C])
        t0 = d @ c / np.einsum("ij,ij->i", d, d)
        assert np.all(z[ok] <= t0 + 1e-12)
        # rays that miss are exactly those whose distance to the centre exceeds r
        dist = np.linalg.norm(np.cross(d, c), axis=1) / np.linalg.norm(d, axis=1)
        assert np.all(dist <= r * (1 + 1e-12))
        missed = ~np.isfinite(z)
        dmiss = np.stack([sx, sy, np.ones_like(sx)], -1)[missed]
        assert np.all(np.linalg.norm(np.cross(dmiss, c), axis=1) / np.linalg.norm(dmiss, axis=1) >= r * (1 - 1e-12))


def test_camera_inside_a_sphere_sees_nothing_of_it():
    for hit in (hit_report, hit_stable):
        assert np.all(np.isinf(hit(np.array([0.0, 0.3]), np.array([0.0, -0.1]), 0.0, 0.0, 0.5, 2.0)))


def test_sphere_behind_the_camera_is_culled_and_has_an_empty_footprint():
    for hit in (hit_report, hit_stable):
        assert np.all(np.isinf(hit(np.array([0.0]), np.array([0.0]), 0.0, 0.0, -5.0, 1.0)))
    x_lo, x_hi, y_lo, y_hi = footprint(0.0, 0.0, -5.0, 1.0, 1.0)
    assert x_lo > x_hi and y_lo > y_hi


def test_footprint_is_the_tangent_cone():
    # A sphere at distance 5 with radius 3 on the axis: tangent half-angle asin(3/5), tan = 3/4.
    x_lo, x_hi, y_lo, y_hi = footprint(0.0, 0.0, 5.0, 3.0, 2.0)
    np.testing.assert_allclose([x_lo, x_hi, y_lo, y_hi], [-1.5, 1.5, -1.5, 1.5], rtol=TOLERANCE)


def test_stripes_bands_have_equal_height_and_alternate():
    u = np.linspace(-1, 1, 8001)
    n = np.stack([u, np.sqrt(1 - u * u), np.zeros_like(u)], -1)
    values = stripes(tuple(n.T), (1.0, 0.0, 0.0), 8, 0.2, 1.0)
    assert values[0] == 1.0 and values[-1] == 0.2  # k = 0 (even) at u = -1, k = 7 (odd) at u = 1
    edges = np.flatnonzero(np.diff(values) != 0)
    np.testing.assert_allclose(u[edges], -1 + 0.25 * np.arange(1, 8), atol=3e-4)


def test_point_light_has_no_falloff():
    near = make_scene([{"center": [0, 0, 5], "radius": 1}], [{"position": [0, 0, 2]}], **ODD)
    far = make_scene([{"center": [0, 0, 5], "radius": 1}], [{"position": [0, 0, -200]}], **ODD)
    np.testing.assert_allclose(centre(reference.render(near).image), [1, 1, 1], rtol=TOLERANCE)
    np.testing.assert_allclose(centre(reference.render(far).image), [1, 1, 1], rtol=TOLERANCE)


def test_shadows_fall_where_the_segment_to_the_light_meets_another_sphere():
    light = np.array([0.6, 0.0, -0.8])
    scene = make_scene(
        [{"center": [0, 0, 30], "radius": 20}, {"center": [-1.5, 0, 6], "radius": 0.7}],
        [{"direction": light.tolist()}], camera={"resolution": [129, 129], "field_of_view": 1.2},
        render={"shadows": True},
    )
    result = reference.render(scene)
    unshadowed = reference.render(
        reference.scene_from_dict({**reference.scenefile.scene_to_dict(scene), "render": {}}, "<test>"))
    back = result.sphere == 0
    sx, sy = ray_slopes(scene.camera)
    p = result.z[..., None] * np.stack(np.broadcast_arrays(sx[::-1, None], sy[None, :], 1.0), -1)
    # independent closed form: distance from the occluder's centre to the ray P + t l, t > 0
    offset = np.array([-1.5, 0, 6]) - p
    along = offset @ light
    distance = np.linalg.norm(offset - along[..., None] * light, axis=-1)
    expected = back & (along > 0) & (distance < 0.7)
    clear = back & ((distance > 0.7 * (1 + 1e-9)) | (along <= 0))
    assert expected.sum() > 50 and clear.sum() > 50
    assert np.all(result.image[expected] == 0)
    np.testing.assert_array_equal(result.image[clear], unshadowed.image[clear])
    # self-shadowing: where n.l <= 0 the sphere's own body blocks the light
    facing_away = back & (np.einsum("ijk,k->ij", result.normal, light) <= 0)
    assert np.all(result.image[facing_away] == 0)


def test_a_sphere_listed_twice_does_not_shadow_its_own_surface():
    one = {"center": [0.3, -0.2, 5], "radius": 1, "specular": 0.3}
    lights = [{"direction": [1, 0.5, -1]}, {"position": [-3, 2, 0]}]
    for precision in ("float64", "float32"):
        render = {"shadows": True, "precision": precision}
        single = reference.render(make_scene([one], lights, render=render)).image
        twice = reference.render(make_scene([one, one], lights, render=render)).image
        np.testing.assert_array_equal(twice, single)
