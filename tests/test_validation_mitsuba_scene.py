"""The scene translation holds only what the scene needs (no Mitsuba needed to build the dict's plugins)."""

import math

import pytest

from conftest import make_scene
from validation_fixtures import chosen_variant, mi, plugin_types, require_mitsuba  # noqa: F401

pytestmark = pytest.mark.validation
require_mitsuba()

from validation.mitsuba import scene as mitsuba_scene, phong_bsdf, point_no_falloff, stripes_texture  # noqa: E402



def test_lambert_only_scene_uses_builtin_plugins_only(chosen_variant, mi):
    scene = make_scene([{"center": [0, 0, 5], "radius": 1, "albedo": [0.5, 0.6, 0.7], "lambert": [1, 0.5, 0.2]}],
                       [{"direction": [1, 1, -1], "color": [1, 0.8, 0.5], "intensity": 2}])
    data = mitsuba_scene.to_mitsuba_dict(scene, integrator={"type": "direct"})
    assert plugin_types(data) == {"direct", "perspective", "hdrfilm", "box", "stratified", "sphere", "diffuse", "rgb",
                            "directional"}
    assert data["sphere_0000"]["bsdf"]["reflectance"]["value"] == pytest.approx([0.5, 0.3, 0.14])
    light = data["light_0000"]
    direction = [1 / math.sqrt(3), 1 / math.sqrt(3), -1 / math.sqrt(3)]
    assert light["direction"] == pytest.approx([-v for v in direction])  # where light travels
    assert light["irradiance"]["value"] == pytest.approx([2 * math.pi, 1.6 * math.pi, math.pi])  # E = pi L


def test_plugins_appear_only_where_the_scene_needs_them(chosen_variant, mi):
    scene = make_scene([{"center": [0, 0, 5], "radius": 1, "specular": 0.5},
                        {"center": [2, 0, 5], "radius": 1, "albedo": {"pattern": "stripes"}, "ambient": 0.2}],
                       [{"position": [0, 0, 0]}])
    data = mitsuba_scene.to_mitsuba_dict(scene, integrator={"type": "direct"})
    assert data["sphere_0000"]["bsdf"]["type"] == phong_bsdf.NAME and "emitter" not in data["sphere_0000"]
    assert data["sphere_0001"]["bsdf"]["type"] == "diffuse"
    assert data["sphere_0001"]["bsdf"]["reflectance"]["type"] == stripes_texture.NAME
    assert data["sphere_0001"]["emitter"]["radiance"]["high_r"] == pytest.approx(0.2)  # albedo high x ambient
    assert data["light_0000"]["type"] == point_no_falloff.NAME


def test_sensor_geometry(chosen_variant, mi):
    scene = make_scene([{"center": [0, 0, 5], "radius": 1}], camera={"resolution": [100, 300], "field_of_view": 2,
                                                                       "focal_length": 4})
    sensor = mitsuba_scene.to_mitsuba_dict(scene, integrator={"type": "direct"})["sensor"]
    assert sensor["film"]["width"] == 300 and sensor["film"]["height"] == 100
    assert sensor["fov"] == pytest.approx(math.degrees(2 * math.atan(2 * 3 / 8)))
    assert sensor["near_clip"] == pytest.approx(mitsuba_scene.NEAR_CLIP * 6.0)  # farthest sphere point: 6
    assert sensor["sampler"] == {"type": "stratified", "sample_count": 1, "jitter": False, "seed": 0}
