"""``raycast campaign``: the generator, the checks (each seen to fail on a bug), and short campaigns.

The campaigns themselves start a Dask cluster (seconds): the one here and
those of ``tests/test_campaign_faults.py`` (20 scenes under a minute, the
``--scheduler`` path, the faults) are marked slow.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from dataclasses import replace
from unittest import mock

import numpy as np
import pytest

from reference import Camera, Light, Scene, Sphere
from reference.render import BACKENDS
from reference.scene import RenderSettings
from reference.scenefile import scene_from_dict
from validation.campaign import checks
from validation.campaign.generator import FEATURES, generate
from validation.campaign.worker import Settings, run_check
from validation.mutants import MUTANTS_BY_NAME, mutated


def test_generator_is_deterministic_valid_and_covers_every_feature():
    seen = set()
    for index in range(400):
        data, features = generate(7, index)
        if index < 100:
            assert generate(7, index) == (data, features)
            scene_from_dict(data)  # every drawn scene is a valid scene file
        seen.update(features)
    assert generate(7, 0) != generate(8, 0)
    assert seen == set(FEATURES), f"never drawn: {sorted(set(FEATURES) - seen)}"


def test_generator_draws_special_values_exactly():
    for index in range(200):
        data, features = generate(3, index)
        position = np.array(data["camera"]["position"])
        if "camera_at_centre" in features:
            assert any(np.array_equal(np.array(s["center"]), position) or np.allclose(s["center"], position,
                       rtol=1e-12, atol=1e-12 * max(1.0, float(np.abs(position).max())))
                       for s in data["spheres"])
        if "light_between_spheres" in features:
            assert data["render"]["shadows"] is True
            assert any("position" in light for light in data["lights"])


def _rotated_scene(**render):
    return Scene(camera=Camera(resolution=(12, 10), yaw=25.0, pitch=-10.0, roll=5.0, position=(0.5, -0.2, 0.1)),
                 render=RenderSettings(**render),
                 spheres=(Sphere(center=(0.3, 1.5, 5.0), radius=1.0), Sphere(center=(-0.5, 2.5, 7.0), radius=1.5)),
                 lights=(Light(direction=(1.0, 1.0, -1.0)),))


def test_universe_check_passes_the_reference_and_rejects_a_flipped_yaw():
    scene = _rotated_scene()
    assert checks.universe(scene, scene, "").verdict == checks.PASS
    with mutated(MUTANTS_BY_NAME["yaw_sign_flipped"]):
        outcome = checks.universe(scene, scene, "")
    assert outcome.verdict == checks.FAIL and "another sphere" in outcome.message


#: Campaign seed 1's scenes nearest the universe check's bound, shrunk, by branch of the bound, each with the
#: fraction of the bound its error reaches (a tenth or more where the campaign's reaches it): x10 of any
#: term of :func:`validation.campaign.checks.universe_bound` or of the transforms' spread drops it below.
#: The rotated camera's error is the rotation's own roundings, whose last bits NumPy's sine and cosine give
#: differently from one version or CPU to the next: 0.02 or more where it was written, 0.012 with NumPy
#: 2.4.6 on a later install; its fraction asked is 0.005 (x10 of the whole bound drops it below).
UNIVERSE_NEAR_BOUND = {
    "964: stable, the camera translated with the scene": (0.1, {
        "camera": {"focal_length": 0.403, "field_of_view": 0.0544, "resolution": [2, 2]},
        "render": {"numerics": "stable", "precision": "float64"},
        "spheres": [{"center": [-0.372, 0.303, 8.01], "radius": 2.24}]}),
    "1988: the report form's own error": (0.04, {
        "camera": {"focal_length": 1.1088135237391499, "field_of_view": 0.5325153253348494, "resolution": [14, 11]},
        "render": {"numerics": "report", "precision": "float64"},
        "spheres": [{"center": [1.261072324221191, 0.8219919475324823, 5.57370076832237],
                     "radius": 0.1437477503101299}]}),
    "1591: the camera rotated": (0.005, {
        "camera": {"focal_length": 203.58385715346884, "field_of_view": 271.0556005351697, "resolution": [3, 2],
                   "yaw": -161.01191810609203, "roll": -108.37370003447086},
        "render": {"numerics": "stable", "precision": "float64"},
        "spheres": [{"center": [654.0, -1188.0, -2559.0], "radius": 1175.0}]}),
}


@pytest.mark.parametrize("name", UNIVERSE_NEAR_BOUND)
def test_universe_bound_is_reached_on_campaign_scenes(name):
    reached, data = UNIVERSE_NEAR_BOUND[name]
    scene = scene_from_dict(data)
    outcome = checks.universe(scene, scene, "")
    assert outcome.verdict == checks.PASS and reached <= outcome.ratio <= 1, outcome


def test_root_change_bounds_the_closer_roots_change_and_is_reached():
    r, centre, direction = 1.0, np.array([0.3, 0.4, 5.0]), np.array([0.0, 0.0, 1.0])

    def root(c):
        h = c @ direction
        return h - np.sqrt(r * r - (c @ c - h * h))

    ell = np.hypot(0.3, 0.4)
    disc = r * r - ell**2
    for step in (1e-3, 1e-6):
        worst = 0.0
        for dc in step * np.array([[1.0, 0, 0], [0, 0, 1.0], [-0.6, -0.8, 0], [0.6, 0.8, 0]]):
            change = abs(root(centre + dc) - root(centre))
            bound = float(checks.root_change(step, disc, r))
            assert change <= bound
            worst = max(worst, change / bound)
        assert worst > 0.5  # toward the ray (|l| shrinks): the first-order slope 1 + |l| / sqrt(disc) is met


def test_stored_difference_is_an_ulp_only_across_a_rounding_boundary():
    assert checks.stored_difference([1.0, 3.0], 1e-14, "float32").tolist() == [0.0, 0.0]
    tie = 1.0 + 2.0**-24  # halfway between two float32 numbers
    assert checks.stored_difference([tie], 1e-14, "float32").tolist() == [2.0**-23]
    assert checks.stored_difference([tie], 1e-14, "float64").tolist() == [1e-14]


def test_documented_rotation_is_the_reference_rotation():
    from reference.camera import world_from_camera_rotation

    for angles in ((25.0, -10.0, 5.0), (90.0, 180.0, -90.0), (0.0, 0.0, 33.0)):
        np.testing.assert_allclose(checks.documented_rotation(*angles), world_from_camera_rotation(*angles),
                                   atol=1e-15)


def test_numerics_check_passes_and_rejects_a_wrong_report_root():
    scene = _rotated_scene(precision="float32")
    passed = checks.numerics(scene, scene, "")
    assert passed.verdict == checks.PASS and 0 < passed.ratio < 1
    farther = MUTANTS_BY_NAME["farther_root"].patches[0]
    with mock.patch("reference.equations.hit.hit_report", farther[2](None)):
        failed = checks.numerics(scene, scene, "")
    assert failed.verdict == checks.FAIL and "z differs" in failed.message


def test_numerics_check_says_not_tested_where_the_report_form_overflows():
    scene = Scene(camera=Camera(resolution=(4, 4)), render=RenderSettings(precision="float32"),
                  spheres=(Sphere(center=(0.0, 0.0, 1e19), radius=1e18),))
    outcome = checks.numerics(scene, scene, "")
    assert outcome.verdict == checks.NOT_TESTED and "overflows" in outcome.message


def test_backends_check_passes_and_rejects_an_image_two_percent_off():
    pytest.importorskip("drjit")
    scene = _rotated_scene(shadows=True)
    assert checks.backends(scene, scene, "").verdict == checks.PASS
    numpy_render = BACKENDS["numpy"]

    def brighter(*args, **kwargs):
        result = numpy_render(*args, **kwargs)
        return replace(result, image=result.image * 1.02)

    with mock.patch.dict(BACKENDS, numpy=brighter):
        outcome = checks.backends(scene, scene, "")
    assert outcome.verdict == checks.FAIL and "image differs" in outcome.message


def test_a_check_that_raises_is_a_failure_with_the_exception():
    with mock.patch.dict(checks.CHECKS, numerics=lambda ours, theirs, variant: 1 / 0):
        outcome = run_check("numerics", generate(1, 0)[0], "s", Settings(seed=1, variant=""))
    assert outcome.verdict == checks.FAIL and "ZeroDivisionError" in outcome.message


def test_shrinking_keeps_the_check_failing(tmp_path):
    from validation.campaign.shrink import shrink
    from reference.scenefile import load_scene
    import tomli_w

    def fails(data):  # a stand-in bug: any sphere of radius above 0.5 whose centre's z exceeds 4
        return any(s["radius"] > 0.5 and s["center"][2] > 4 for s in data["spheres"])

    data = next(d for d, _ in map(lambda i: generate(5, i), range(100))
                if len(d["spheres"]) >= 3 and sum(fails({"spheres": [s]}) for s in d["spheres"]) == 1)
    small = shrink(data, fails)
    assert fails(small) and len(small["spheres"]) == 1 and small["lights"] == []
    path = tmp_path / "small.toml"
    path.write_text(tomli_w.dumps(small))
    load_scene(path)  # a scene file a user can run


@pytest.mark.slow
def test_campaign_cli_runs_resumes_and_writes_its_report(tmp_path):
    pytest.importorskip("distributed")
    pytest.importorskip("mitsuba")
    out = tmp_path / "campaign"
    command = [sys.executable, "-m", "raycast", "campaign", "--scenes", "3", "--seed", "1", "--out", str(out)]
    first = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    db = sqlite3.connect(out / "campaign.sqlite")
    rows = db.execute("SELECT idx, check_name, verdict FROM results ORDER BY idx, check_name").fetchall()
    assert len(rows) == 3 * len(checks.CHECKS) and {r[2] for r in rows} <= {checks.PASS, checks.NOT_TESTED}
    assert db.execute("SELECT DISTINCT warm_ups FROM scenes").fetchall() == [(1,)]
    versions = db.execute("SELECT value FROM campaign WHERE key = 'versions'").fetchone()[0]
    assert "mitsuba" in versions and "drjit" in versions
    for name in ("report.md", "report.html", "report_ratios.png", "summary.json"):
        assert (out / name).is_file()
    assert "| backends | 3 |" in (out / "report.md").read_text() or "backends" in (out / "report.md").read_text()
    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "(0 run now" in again.stderr, again.stderr
    assert db.execute("SELECT COUNT(*) FROM results").fetchone()[0] == len(rows)


def test_a_lambert_weight_above_one_is_compared_against_mitsuba():
    # found by the campaign: Mitsuba's diffuse refuses a reflectance albedo * lambert above 1 (a RuntimeError)
    pytest.importorskip("mitsuba")
    from validation.mitsuba.variant import choose_variant, use_variant

    variant = choose_variant()[0]
    use_variant(variant)
    scene = Scene(camera=Camera(resolution=(8, 8)), spheres=(Sphere(center=(0.0, 0.0, 5.0), radius=1.0, lambert=2.0,
                                                                    albedo=0.8),),
                  lights=(Light(direction=(1.0, 1.0, -1.0)),))
    assert checks.shading(scene, scene, variant).verdict == checks.PASS
