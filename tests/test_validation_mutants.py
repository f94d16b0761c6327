"""The mutants of the reference: each is the bug it names, and the checks against Mitsuba reject them.

The mutant functions are checked without Mitsuba; the kill matrix on one small scene at low
resolution in the default run, and on every scene of the default validation set in ``slow``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from reference import render
from reference.scene import RenderSettings
from validation import mutants
from validation.mutants import MUTANTS, MUTANTS_BY_NAME, mutated, our_scene
from validation_fixtures import FIGURE_SCENES, chosen_variant, mi, small  # noqa: F401

import reference.camera as camera
import reference.dynamic_range as dynamic_range
import reference.equations.albedo as albedo
import reference.equations.hit as hit
import reference.equations.shading as shading_terms
import reference.equations.shadow as shadow
import reference.post as post

ROOT = Path(__file__).resolve().parent.parent


def test_every_mutant_listed_in_the_issue_is_there_with_a_unique_name():
    names = [m.name for m in MUTANTS]
    assert len(set(names)) == len(names)
    assert {"farther_root", "strict_discriminant", "exponent_plus_one", "lambert_unclamped", "reflected_flipped",
            "range_lights_plus_one", "stripe_band_shifted", "flip_left_out", "yaw_sign_flipped",
            "own_sphere_shadows", "lambert_red_x1.001", "lambert_green_x1.001", "lambert_blue_x1.001"} == set(names)


def test_each_mutant_is_the_bug_it_names_and_is_undone_after():
    zero = np.zeros(1)
    with mutated(MUTANTS_BY_NAME["farther_root"]):
        assert float(hit.hit_report(zero, zero, 0.0, 0.0, 5.0, 1.0)[0]) == 6.0  # the far pole
        assert float(hit.hit_stable(zero, zero, 0.0, 0.0, 5.0, 1.0)[0]) == 6.0
    assert float(hit.hit_report(zero, zero, 0.0, 0.0, 5.0, 1.0)[0]) == 4.0
    with mutated(MUTANTS_BY_NAME["strict_discriminant"]):
        assert math.isinf(float(hit.hit_report(zero, zero, 1.0, 0.0, 5.0, 1.0)[0]))  # the tangent ray culled
        assert float(hit.hit_report(zero, zero, 0.0, 0.0, 5.0, 1.0)[0]) == 4.0
    assert float(hit.hit_report(zero, zero, 1.0, 0.0, 5.0, 1.0)[0]) == 5.0
    with mutated(MUTANTS_BY_NAME["lambert_unclamped"]):
        assert float(shading_terms.lambertian((0.0, 0.0, -1.0), (0.0, 0.0, 1.0))) == -1.0
    with mutated(MUTANTS_BY_NAME["reflected_flipped"]):
        assert shading_terms.reflect((0.0, 0.0, -1.0), (0.0, 0.6, -0.8)) == (-0.0, 0.6, 0.8)
    with mutated(MUTANTS_BY_NAME["range_lights_plus_one"]):
        assert dynamic_range.dynamic_range_scale(RenderSettings(), 2) == pytest.approx(1 / 3)
        assert dynamic_range.dynamic_range_scale(RenderSettings(dynamic_range=0.25), 2) == 0.25
    u = np.array([-1.0, -0.25, 0.25, 1.0])
    with mutated(MUTANTS_BY_NAME["stripe_band_shifted"]):
        assert albedo.stripes((u, 0 * u, 0 * u), (1.0, 0.0, 0.0), 4, 0.2, 1.0).tolist() == [0.2, 1.0, 0.2, 1.0]
    with mutated(MUTANTS_BY_NAME["flip_left_out"]):
        assert post.flip(np.array([1, 2, 3])).tolist() == [1, 2, 3]
    with mutated(MUTANTS_BY_NAME["yaw_sign_flipped"]):
        assert np.round(camera.world_from_camera_rotation(90.0, 0.0, 0.0)[:, 2], 12).tolist() == [0.0, -1.0, 0.0]
    with mutated(MUTANTS_BY_NAME["own_sphere_shadows"]):
        assert shadow.may_shadow(0, 0)
    assert not shadow.may_shadow(0, 0) and post.flip(np.array([1, 2, 3])).tolist() == [3, 2, 1]


def test_a_per_channel_control_changes_that_channel_alone():
    scene = small(FIGURE_SCENES[0], 16)
    ours = render(scene).image
    for c, colour in enumerate(("red", "green", "blue")):
        theirs = render(our_scene(MUTANTS_BY_NAME[f"lambert_{colour}_x1.001"], scene)).image
        changed = np.any(theirs != ours, axis=(0, 1))
        assert changed[c] and np.count_nonzero(changed) == 1, colour


def test_the_kill_matrix_summary_classes_are_computed_from_the_cells():
    cells = {m.name: mutants.cell(0, False) for m in MUTANTS}
    records = {"a": {"mutants": {**cells, "farther_root": mutants.cell(5, True), "flip_left_out": mutants.cell(3, False)}},
               "b": {"mutants": cells}}
    classes = mutants.summary(records)
    assert classes["farther_root"]["class"] == "rejected" and classes["farther_root"]["rejected_by"] == ["a"]
    assert classes["flip_left_out"]["class"] == "blind spot"
    assert classes["strict_discriminant"]["class"] == "equivalent" and classes["strict_discriminant"]["unseen"]
    lines = mutants.matrix_markdown(records)
    assert lines[2].startswith("| a | ✗ |") and lines[-1].startswith("| **class** | rejected |")


def _shading_cells(variant, scene):
    from validation import shading

    base = shading.comparable(scene)
    ours = render(base, outputs=("image",)).image
    return shading.mutant_cells(base, variant, ours, shading.render_centres(base))


@pytest.mark.validation
def test_the_pixel_centre_check_rejects_the_mutants_on_fig01_every_channel_included(mi, chosen_variant):
    """Fig 1 at 64 x 64: the shading mutants and each channel's Lambert weight alone 0.1 % high leave pixels
    unexplained; a comparison that dropped one channel would accept that channel's control."""
    cells = _shading_cells(chosen_variant[0], small(FIGURE_SCENES[0]))
    for name in ("farther_root", "exponent_plus_one", "lambert_unclamped", "reflected_flipped",
                 "range_lights_plus_one", "flip_left_out", "lambert_red_x1.001", "lambert_green_x1.001",
                 "lambert_blue_x1.001"):
        assert cells[name]["changed_pixels"] > 0 and cells[name]["rejected"], (name, cells[name])
    assert cells["strict_discriminant"] == mutants.cell(0, False)


@pytest.mark.validation
@pytest.mark.parametrize("channel", range(3))
def test_an_error_in_one_channel_alone_is_unexplained(mi, chosen_variant, channel):
    """explain looks at every channel: an error far beyond any allowance in one channel leaves that pixel
    unexplained, whichever channel it is."""
    from validation import shading

    scene = shading.comparable(small(FIGURE_SCENES[0], 16))
    ours = render(scene).image
    centres = shading.compare_centres(scene, chosen_variant[0], ours)
    hit_rows, hit_cols = np.nonzero(render(scene, outputs=("sphere",)).sphere >= 0)
    i, j = hit_rows[len(hit_rows) // 2], hit_cols[len(hit_cols) // 2]
    error = np.zeros_like(centres.error)
    error[i, j, channel] = 1e3
    codes = shading.explain(scene, chosen_variant[0], error, centres.bound, centres.discrepancy).codes
    assert codes[i, j] == -1 and np.count_nonzero(codes) == 1


@pytest.mark.validation
def test_the_geometry_check_rejects_the_geometric_mutants_on_a_moved_camera(mi, chosen_variant):
    from validation import geometry

    scene = small(ROOT / "validation" / "scenes" / "geo_camera_moved.toml", 32)
    summary = geometry.check_scene(scene, chosen_variant[0], mutants=MUTANTS).summary
    assert summary["passed"]
    for name in ("farther_root", "flip_left_out", "yaw_sign_flipped"):
        assert summary["mutants"][name]["rejected"], name
    for name in ("exponent_plus_one", "lambert_blue_x1.001"):  # shading bugs change no z, sphere or normal
        assert summary["mutants"][name] == mutants.cell(0, False), name


@pytest.mark.validation
@pytest.mark.slow
def test_every_non_equivalent_mutant_is_rejected_by_some_scene_of_the_default_set(mi, chosen_variant):
    """Over every scene of `make paper`'s validation set at 64 x 64, both commands: no blind spot, and each
    equivalent mutant is one whose text says why no scene can see it."""
    from paper.generate import VALIDATION_SCENES, scene_files
    from validation import geometry, shading

    records = {}
    for path in scene_files(VALIDATION_SCENES):
        scene = small(ROOT / path)
        records[f"geometry {path}"] = geometry.check_scene(scene, chosen_variant[0]).summary
        if not shading.inexpressible(scene):
            records[f"shading {path}"] = {"mutants": _shading_cells(chosen_variant[0], scene)}
    for name, c in mutants.summary(records).items():
        assert c["class"] != "blind spot", (name, c)
        assert c["class"] == "rejected" or c["unseen"], (name, c)
