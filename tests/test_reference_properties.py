"""Properties of the reference render: orientation, symmetry, culling, precision, camera moves."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import reference
from reference.camera import move_universe, world_from_camera_rotation
from reference.scenefile import scene_to_dict
from reference.equations.hit import hit_stable, offset_stable

from conftest import make_scene


def random_scene(rng, count=6, **tables):
    spheres = [
        {
            "center": [float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)), float(rng.uniform(3, 9))],
            "radius": float(rng.uniform(0.3, 1.2)),
            "albedo": [float(v) for v in rng.uniform(0.2, 1, 3)],
            "ambient": float(rng.uniform(0, 0.2)),
            "lambert": [float(v) for v in rng.uniform(0, 1, 3)],
            "specular": float(rng.uniform(0, 0.6)),
        }
        for _ in range(count)
    ]
    lights = [{"direction": [float(v) for v in rng.normal(size=3)]},
              {"position": [float(v) for v in rng.uniform(-5, 5, 3)], "color": [1.0, 0.8, 0.0]}]
    return make_scene(spheres, lights, **tables)


def test_orientation_up_is_plus_x_and_right_is_plus_y():
    scene = make_scene([{"center": [1.5, 0, 5], "radius": 0.5}, {"center": [0, 1.5, 5], "radius": 0.5}],
                       camera={"resolution": [64, 48], "field_of_view": 2.0})
    ids = reference.render(scene, outputs=("sphere",)).sphere
    assert ids.shape == (64, 48)
    rows_up = np.nonzero(ids == 0)[0]
    cols_right = np.nonzero(ids == 1)[1]
    assert rows_up.max() < 32  # +X appears in the top half
    assert cols_right.min() >= 24  # +Y appears in the right half


def test_mirror_symmetry_in_y():
    scene = make_scene([{"center": [0.4, 0, 5], "radius": 1, "specular": 0.5,
                         "albedo": {"pattern": "stripes", "axis": [1, 0, 0]}}],
                       [{"direction": [1, 0, -1]}], camera={"resolution": [40, 40]})
    result = reference.render(scene)
    np.testing.assert_array_equal(result.sphere, result.sphere[:, ::-1])
    np.testing.assert_allclose(result.image, result.image[:, ::-1], rtol=1e-13, atol=1e-15)


def test_sphere_order_does_not_change_the_image(rng):
    scene = random_scene(rng, camera={"resolution": [80, 80]})
    shuffled = replace(scene, spheres=tuple(scene.spheres[i] for i in rng.permutation(len(scene.spheres))))
    np.testing.assert_array_equal(reference.render(scene).image, reference.render(shuffled).image)


def test_exact_ties_go_to_the_sphere_listed_first():
    twins = [{"center": [0, 0, 5], "radius": 1, "albedo": 0.25}, {"center": [0, 0, 5], "radius": 1}]
    result = reference.render(make_scene(twins, [{"direction": [0, 0, -1]}], camera={"resolution": [16, 16]}))
    hit = result.sphere >= 0
    assert hit.any() and np.all(result.sphere[hit] == 0)


@pytest.mark.parametrize("numerics", ["report", "stable"])
def test_footprint_culling_equals_brute_force(rng, numerics):
    for trial in range(4):
        scene = random_scene(rng, count=8, camera={"resolution": [61, 47], "field_of_view": 1.7},
                             render={"numerics": numerics, "samples": 1 + trial % 2})
        extra = [{"center": [0.0, 0.0, -4.0], "radius": 1.0},  # behind the camera
                 {"center": [0.0, 0.0, 0.5], "radius": 2.0},  # contains the camera
                 {"center": [3.0, 0.2, 0.1], "radius": 1.0},  # straddles the image plane, off to the side
                 {"center": [20.0, 0.0, 5.0], "radius": 1.0}]  # off screen
        data = scene_to_dict(scene)
        data["spheres"] += extra
        scene = reference.scene_from_dict(data)
        culled = reference.render(scene)
        brute = reference.render(scene, footprint_culling=False)
        for name in ("image", "z", "sphere", "normal"):
            np.testing.assert_array_equal(getattr(culled, name), getattr(brute, name), err_msg=name)


def test_float32_is_close_to_float64(rng):
    scene = random_scene(rng, camera={"resolution": [64, 64]})
    wide = reference.render(scene)
    narrow = reference.render(replace(scene, render=replace(scene.render, precision="float32")))
    assert narrow.image.dtype == np.float32 and narrow.z.dtype == np.float32
    both = (wide.sphere == narrow.sphere) & (wide.sphere >= 0)
    assert (wide.sphere != narrow.sphere).mean() < 0.01  # only silhouette pixels may flip
    np.testing.assert_allclose(narrow.z[both], wide.z[both], rtol=1e-5)
    np.testing.assert_allclose(narrow.image[both], wide.image[both], rtol=1e-3, atol=1e-4)


def test_report_equals_stable_in_benign_scenes(rng):
    for _ in range(3):
        scene = random_scene(rng, camera={"resolution": [64, 64]})
        report = reference.render(scene)
        stable = reference.render(replace(scene, render=replace(scene.render, numerics="stable")))
        np.testing.assert_array_equal(report.sphere, stable.sphere)
        hit = report.sphere >= 0
        np.testing.assert_allclose(stable.z[hit], report.z[hit], rtol=1e-12)
        np.testing.assert_allclose(stable.normal, report.normal, atol=1e-11)
        np.testing.assert_allclose(stable.image, report.image, atol=1e-11)


def _rodrigues(axis, degrees):
    """A rotation matrix built independently of reference.camera (axis-angle)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    t = math.radians(degrees)
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K


def test_rotation_conventions_match_the_scene_format():
    forward = np.array([0.0, 0.0, 1.0])
    assert world_from_camera_rotation(30, 0, 0) @ forward @ [0, 1, 0] > 0  # yaw turns the view toward +Y
    assert world_from_camera_rotation(0, 30, 0) @ forward @ [1, 0, 0] < 0  # pitch turns it toward -X (down)
    assert world_from_camera_rotation(0, 0, 30) @ [1.0, 0, 0] @ [0, 1, 0] > 0  # roll turns up toward +Y
    R = world_from_camera_rotation(20, -35, 50)
    # yaw: about X by -yaw; pitch: about -Y by pitch; roll: about Z by roll
    expected = _rodrigues([1, 0, 0], -20) @ _rodrigues([0, -1, 0], -35) @ _rodrigues([0, 0, 1], 50)
    np.testing.assert_allclose(R, expected, atol=1e-15)


def test_camera_moves_equal_moving_the_spheres_by_hand(rng):
    base = random_scene(rng, camera={"resolution": [48, 48]})
    moved = replace(base, camera=replace(base.camera, position=(0.3, -0.2, -1.0), yaw=7.0, pitch=-5.0, roll=12.0))
    R = _rodrigues([1, 0, 0], -7.0) @ _rodrigues([0, -1, 0], -5.0) @ _rodrigues([0, 0, 1], 12.0)
    position = np.array([0.3, -0.2, -1.0])
    data = scene_to_dict(base)
    for sphere in data["spheres"]:
        sphere["center"] = (R.T @ (np.array(sphere["center"]) - position)).tolist()
    for light in data["lights"]:
        if "direction" in light:
            light["direction"] = (R.T @ np.array(light["direction"])).tolist()
        else:
            light["position"] = (R.T @ (np.array(light["position"]) - position)).tolist()
    by_hand = reference.scene_from_dict(data)
    a, b = reference.render(moved), reference.render(by_hand)
    np.testing.assert_array_equal(a.sphere, b.sphere)
    np.testing.assert_allclose(a.image, b.image, atol=1e-12)
    np.testing.assert_allclose(move_universe(moved).spheres[0].center, by_hand.spheres[0].center, atol=1e-14)


def test_pitch_down_moves_the_sphere_up_in_the_frame():
    scene = make_scene([{"center": [0, 0, 5], "radius": 0.5}], camera={"resolution": [64, 64]})
    down = replace(scene, camera=replace(scene.camera, pitch=5.0))
    rows = np.nonzero(reference.render(scene, outputs=("sphere",)).sphere == 0)[0]
    rows_down = np.nonzero(reference.render(down, outputs=("sphere",)).sphere == 0)[0]
    assert rows_down.mean() < rows.mean() - 5


def test_samples_average_the_supersampled_grid(rng):
    scene = random_scene(rng, camera={"resolution": [30, 20]})
    s = 3
    averaged = reference.render(replace(scene, render=replace(scene.render, samples=s))).image
    fine = reference.render(replace(scene, camera=replace(scene.camera, resolution=(90, 60))), outputs=("image",))
    block = fine.image[::-1].reshape(30, s, 20, s, 3).mean(axis=(1, 3))[::-1]
    np.testing.assert_allclose(averaged, block, rtol=1e-13, atol=1e-15)


def test_outputs_are_computed_only_when_asked():
    scene = make_scene([{"center": [0, 0, 5], "radius": 1}], [{"direction": [0, 0, -1]}])
    only = reference.render(scene, outputs=("image",))
    assert only.z is None and only.sphere is None and only.normal is None
    geometry = reference.render(scene, outputs=("z",))
    assert geometry.image is None and geometry.z is not None


def test_two_renders_are_bitwise_equal(rng):
    scene = random_scene(rng, camera={"resolution": [50, 50]}, render={"samples": 2})
    a, b = reference.render(scene), reference.render(scene)
    for name in ("image", "z", "sphere", "normal"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()


def test_tiles_do_not_show(rng):
    # a resolution that is not a multiple of the tile size renders as the brute force does
    scene = random_scene(rng, count=3, camera={"resolution": [131, 257]})
    np.testing.assert_array_equal(reference.render(scene).image,
                                  reference.render(scene, footprint_culling=False).image)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(scale=st.sampled_from([1e-8, 1e-4, 1.0, 1e4, 1e8]),
       centre=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(2.0, 50.0)),
       radius=st.floats(0.05, 1.5))
def test_stable_hits_lie_on_the_sphere_at_every_scale(scale, centre, radius):
    # Across scales 1e-8 to 1e8 the hit of every ray that meets the sphere lies on it, and the
    # stable normal is the unit offset of the hit from the centre (pbrt-style invariants).
    A, B, C = (v * scale for v in centre)
    r = radius * scale
    slopes = np.linspace(-0.6, 0.6, 41)
    z = hit_stable(slopes[:, None], slopes[None, :], A, B, C, r)
    sx, sy = np.broadcast_arrays(slopes[:, None], slopes[None, :])
    hit = np.isfinite(z)
    if not hit.any():
        return
    p = np.stack([z[hit] * sx[hit], z[hit] * sy[hit], z[hit]], -1)
    distance = np.linalg.norm(p - [A, B, C], axis=1)
    # the hit is as accurate as z: a few roundoffs of |P| (|P| <= |centre| + r)
    np.testing.assert_allclose(distance, r, atol=64 * np.finfo(float).eps * (math.hypot(A, B, C) + r))
    offset = offset_stable(sx[hit], sy[hit], A, B, C, r)
    np.testing.assert_allclose(np.linalg.norm(np.stack(offset, axis=-1), axis=1), r, rtol=1e-12)
