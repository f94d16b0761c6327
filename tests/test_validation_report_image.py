"""The shading check compares the report's own image: the scene's shadow setting, the ungated specular."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from reference import render, scene_from_dict
from validation_fixtures import chosen_variant, mi, require_mitsuba  # noqa: F401

pytestmark = pytest.mark.validation
require_mitsuba()

from validation import attribution, shading  # noqa: E402
from validation.mitsuba.render import render_centres  # noqa: E402


def _rim_lit():
    """A specular sphere lit from behind, shadows off: the report's ungated specular lights its rim."""
    return scene_from_dict({"camera": {"resolution": [48, 48], "specular_exponent": 4},
                            "render": {"shadows": False},
                            "spheres": [{"center": [0, 0, 5], "radius": 1, "lambert": 0.5, "specular": 0.8}],
                            "lights": [{"direction": [0.6, 0, 1]}]}, "<test>")


def test_a_scene_without_shadows_is_compared_with_the_ungated_specular_as_the_report_writes_it(mi, chosen_variant):
    scene = shading.comparable(_rim_lit())
    assert not scene.render.shadows and dict(attribution.pixel_centres(scene).options)["shadows"] is False
    ours = render(scene).image
    gated = render(replace(scene, render=replace(scene.render, shadows=True))).image
    rim = np.any(ours != gated, axis=-1)
    assert np.count_nonzero(rim) > 20  # the light behind the sphere lights its rim
    theirs = render_centres(scene)
    centres = shading.compare_centres(scene, chosen_variant[0], ours, theirs)
    assert np.count_nonzero(centres.explanation.codes < 0) == 0
    assert np.all(theirs[rim].max(axis=-1) > 0)  # Mitsuba's side has the rim too
    forced = render_centres(replace(scene, render=replace(scene.render, shadows=True)))  # gated, shadow rays
    assert np.count_nonzero(shading.compare_centres(scene, chosen_variant[0], ours, forced).explanation.codes < 0) > 0


def test_the_ztest_keeps_direct_only_where_forced_shadows_change_no_pixel(mi, chosen_variant):
    rim = _rim_lit()
    declaration = attribution.ztest(rim)
    assert declaration.integrator == attribution.ALL_LIGHTS and "shadow rays" in dict(declaration.notes)["integrator"]
    lit_front = replace(rim, lights=(replace(rim.lights[0], direction=(0.0, 0.0, -1.0)),))
    assert attribution.ztest(lit_front).integrator == attribution.DIRECT
    assert shading.forces_shadows(attribution.ztest(lit_front))


def test_all_lights_steps_over_back_faces_as_trace_front_does():
    inside = scene_from_dict({"spheres": [{"center": [0, 0, 0.5], "radius": 3}, {"center": [0, 0, 2], "radius": 0.5}],
                              "lights": [{"direction": [0, 0, -1]}]}, "<test>")
    assert dict(attribution.pixel_centres(inside).options)["front_steps"] == 1
    assert "front_steps" not in dict(attribution.pixel_centres(_rim_lit()).options)
