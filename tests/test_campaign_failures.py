"""The campaign's failures, fixed: each shrunk scene it committed passes its check now, and each new bound is tight.

``tests/data/campaign/fixed/CHECK-INDEX.toml`` are the scenes the 958-scene and the 2,000-scene campaigns of
seed 1 found failing, shrunk (docs/campaign.md). Every one failed its check on the code that found it; the fixes,
each a bound derived as the others are (``docs/validation.md``), or a bug fixed:

- a camera on, or within rounding of, a sphere's surface (geometry and shading): a root within its own ``E_t`` of
  the ray's start (:meth:`validation.bounds.Margins.at_start`), and :func:`validation.mitsuba.trace.trace_front`'s
  step past a back face made relative (an absolute ``1e-4`` jumped over whole spheres of a small scene);
- the shading bound's light direction toward a point light near the surface, the length of the report's
  unnormalised normal, the specular power's change near ``v.R = 0`` where ``k < 1``
  (:func:`validation.shading.power_change`), and a stripe band edge decided within the normal's bound;
- the backends' image bound: the same ``k < 1`` term, the post steps' gain, and non-finite pixels compared as
  equal values (:func:`validation.campaign.checks.image_bound`);
- of the 2,000-scene campaign, geometry and shading 1425 and 1442 and geometry 1637: the camera at a sphere's
  centre, a second sphere touching it where a narrow image (1 to 2 degrees) looks, so our hits lie ``theta^2``
  (``1e-6`` to ``3e-4``) behind the far wall. Mitsuba's camera rays were within 0.04 to 0.11 of their bound; the
  step past the far wall (``1e-4 (|o| + t)``, in :func:`validation.mitsuba.trace.trace_front` and the
  ``all_lights`` integrator) jumped over the touching sphere. The step is now the rounding of the restarted ray's
  origin, grown where it meets the sphere it left again, and a hit within its ``E_t`` of a stretch stepped over is
  a tie with that far wall (:meth:`validation.mitsuba.trace.Hits.stepped_over`);
- shading 1442 unshrunk had a second cause (``shading-1442-start``, shrunk with the step fixed): a point on the
  touching sphere lit by a light grazing along the first sphere's surface, so that Mitsuba's shadow ray, offset
  by ``mag`` along the normal, starts inside that sphere and meets its far wall. A segment that starts within
  its tolerance of a blocker's surface is now flippable (:func:`validation.bounds.segment_margins`);
- backends 1724: a drjit backend bug (tests/test_campaign_found.py).

The tightness tests below fail when the rule or bound they test is 10 times too wide.
"""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from validation_fixtures import ROOT, chosen_variant, mi, require_mitsuba  # noqa: F401

FIXED = ROOT / "tests" / "data" / "campaign" / "fixed"
FAILURES = sorted(FIXED.glob("*.toml"))
#: The least share of a bound that some scene's error must use (as tests/test_validation_tightness.py).
TIGHT = 0.1


def _check(path, variant):
    from validation.campaign.worker import Settings, run_check

    return run_check(path.stem.split("-")[0], tomllib.loads(path.read_text()), str(path),
                     Settings(seed=1, variant=variant, shrink=False))


def test_the_committed_failures_are_there():
    kinds = {path.stem.split("-")[0] for path in FAILURES}
    assert len(FAILURES) == 105 and kinds == {"backends", "geometry", "shading"}


@pytest.mark.validation
@pytest.mark.parametrize("path", FAILURES, ids=lambda path: path.stem)
def test_a_shrunk_failure_passes_its_check(path, mi, chosen_variant):
    outcome = _check(path, chosen_variant[0])
    assert outcome.verdict == "pass", outcome.message


@pytest.mark.validation
@pytest.mark.parametrize("name, low, high", [
    ("backends-293", 0.1, 1.0),   # k = 0.029, stable normals an ulp apart near v.R = 0
    ("backends-234", 0.1, 1.0),   # a quadratic bloom's gain
    ("shading-815", 0.1, 1.0),    # k = 0.24 near v.R = 0
    ("shading-850", 0.1, 1.0),    # a point light 0.02 from a sphere of radius 0.001
    ("shading-84", 0.1, 1.0),     # a point light 0.004 from the surface, a stripe band edge
])
def test_the_new_bounds_are_reached(name, low, high, mi, chosen_variant):
    """Each scene's worst error within the bound uses at least a tenth of it: ten times the new terms fails here."""
    outcome = _check(FIXED / f"{name}.toml", chosen_variant[0])
    assert outcome.verdict == "pass" and low <= outcome.ratio <= high, (outcome.ratio, outcome.message)


def _margins(t, e_t, disc=1.0):
    from validation.bounds import Margins

    one = (np.array([[[v]]], dtype=np.float64) for v in (disc, t, 1e-9, e_t, 1e-9))
    return Margins(*one)


@pytest.mark.parametrize("t, start, seen", [
    (-0.5e-6, 0.0, True), (0.5e-6, 0.0, True), (-3e-6, 0.0, False), (3e-6, 0.0, False),
    (1.5e-6, 1e-6, True), (4.5e-6, 1e-6, False)])
def test_a_camera_on_a_surface_explains_a_disagreement_within_e_t_only(t, start, seen):
    """Ours sees sphere 0, the other renderer nothing: explained (code 5) only where the closer root is within
    ``E_t = 1e-6`` of the ray's start; at three times ``E_t`` it is unexplained. A rule ten times wider fails."""
    from validation.geometry import explain

    codes = explain(np.array([[0]]), np.array([[-1]]), _margins(t, 1e-6), np.array([False]), start)
    assert codes[0, 0] == (5 if seen else -1)


def test_a_camera_on_a_surface_counts_the_far_root_too():
    """A ray leaving the sphere at the camera (far root ``t + 2 sqrt(disc)`` at ``0.5 E_t``) is explained."""
    from validation.geometry import explain

    marg = _margins(-2.0 + 0.5e-6, 1e-6, disc=1.0)
    assert explain(np.array([[-1]]), np.array([[0]]), marg, np.array([False]))[0, 0] == 5
    marg = _margins(-2.0 + 3e-6, 1e-6, disc=1.0)
    assert explain(np.array([[-1]]), np.array([[0]]), marg, np.array([False]))[0, 0] == -1


def test_the_power_change_is_the_interval_of_the_power():
    from validation.shading import power_change

    x, delta = np.array([0.0, 1e-3, 0.5, 0.9]), 1e-6
    for k in (0.03, 0.5, 1.0, 40.0):
        grid = np.linspace(-delta, delta, 2001)
        truth = np.max(np.abs(np.maximum(x[:, None] + grid, 0) ** k - np.maximum(x[:, None], 0) ** k), axis=1)
        np.testing.assert_allclose(power_change(x, np.full(4, delta), k), truth, rtol=1e-6, atol=1e-300)


def _stripe_scene(band_offset):
    """One sphere striped along +Y (count 4, so band edges at n.axis = -0.5, 0, 0.5), the middle pixel's normal
    at ``n.axis = band_offset`` (the edge at 0 plus that), lit from the camera."""
    from reference import scene_from_dict

    return scene_from_dict({
        "camera": {"resolution": [1, 1]},
        "spheres": [{"center": [0.0, float(-band_offset), 5.0], "radius": 1.0,
                     "albedo": {"pattern": "stripes", "axis": [0, 1, 0], "count": 4, "low": 0.2, "high": 0.9}}],
        "lights": [{"direction": [0.0, 0.0, -1.0]}]}, "<test>")


@pytest.mark.validation
def test_a_stripe_edge_is_explained_within_the_normal_bound_only(mi, chosen_variant):
    """A pixel whose band position is within ``count/2 (a_n + e_n + K u)`` of an edge, with the whole albedo step as
    its error, is a stripe edge (code 4); the same error three times that far from the edge is unexplained (a
    reach ten times wider would explain it)."""
    from reference import render
    from validation import shading
    from validation.bounds import SAFETY_FACTOR, Roundoff, margins
    from validation.rays import primary_rays

    variant = chosen_variant[0]

    def case(offset):
        scene = shading.comparable(_stripe_scene(offset))
        roundoff = Roundoff.of(variant, scene.render.precision)
        ours = render(scene, outputs=("image", "normal", "sphere"))
        discrepancy = shading.Discrepancy(ours.sphere, ours.sphere, np.zeros(ours.sphere.shape))
        a_n, e_n = shading.normal_spread(scene, roundoff, margins(scene, primary_rays(scene), roundoff),
                                         discrepancy, ours.normal)
        reach = 4 / 2 * (a_n[0, 0] + e_n[0, 0] + SAFETY_FACTOR * roundoff.storage)
        band = (float(ours.normal[0, 0, 1]) + 1) / 2 * 4  # the camera's +Y is the world's: no rotation
        error = np.full(ours.image.shape, 0.7 * float(ours.image[0, 0, 0]) / 0.9)  # the step from high to low
        codes = shading.explain(scene, variant, error, np.zeros(ours.image.shape), discrepancy).codes
        return int(codes[0, 0]), abs(band - 2), float(reach)

    code, distance, reach = case(0.0)
    assert code == 4 and distance <= reach
    code, distance, _ = case(1.5 * reach)  # n.axis = 1.5 reach: the band 3 reaches from its edge
    assert code == -1 and 2.5 * reach <= distance <= 3.5 * reach, (distance, reach)


def _inside_touching(gap):
    """The camera at the centre of a unit sphere, a second unit sphere behind its far wall along +Z, ``gap`` away."""
    from reference import scene_from_dict

    return scene_from_dict({
        "camera": {"resolution": [1, 1]},
        "spheres": [{"center": [0.0, 0.0, 0.0], "radius": 1.0}, {"center": [0.0, 0.0, 2.0 + gap], "radius": 1.0}],
        "lights": [{"direction": [0.0, 0.0, -1.0]}]}, "<test>")


@pytest.mark.validation
def test_trace_front_sees_a_sphere_just_behind_the_far_wall(mi, chosen_variant, monkeypatch):
    """Scenes 1425, 1442 and 1637: the camera at a sphere's centre, another sphere touching it where the camera
    looks. The step past the far wall is ``K u_s (|o| + t)``; a front wall three first steps behind is seen, and
    missed with a step ten times as long (the old ``1e-4 (|o| + t)`` missed every pixel's)."""
    from validation import attribution
    from validation.mitsuba import trace
    from validation.mitsuba.scene import load_dict, to_mitsuba_dict

    first = trace.STEP_ROUNDOFFS * trace.storage_roundoff(chosen_variant[0])
    scene = _inside_touching(3 * first)
    mi_scene = load_dict(to_mitsuba_dict(scene, attribution.geometry(scene)))
    hits = trace.trace_front(mi, mi_scene, np.zeros(3), np.array([[0.0, 0.0, 1.0]]))
    assert hits.index.tolist() == [1] and abs(hits.distance[0] - (1 + 3 * first)) < first / 4
    ray, sphere, start, end = hits.steps
    assert ray.tolist() == [0] and sphere.tolist() == [0]  # the step past the far wall of sphere 0, the camera's
    assert abs(start[0] - 1) < first / 8 and first <= end[0] - start[0] <= 1.2 * first
    monkeypatch.setattr(trace, "STEP_ROUNDOFFS", 10 * trace.STEP_ROUNDOFFS)
    assert trace.trace_front(mi, mi_scene, np.zeros(3), np.array([[0.0, 0.0, 1.0]])).index.tolist() == [-1]


def test_a_hit_is_stepped_over_only_within_its_e_t_of_the_stretch():
    """:meth:`Hits.stepped_over` (a tie, code 2 of :func:`validation.geometry.explain`): our hit on sphere 1
    ``0.5 E_t`` past a stretch stepped over sphere 0's far wall is explained, one ``3 E_t`` past it is not (a
    slack ten times wider would explain it)."""
    from validation.geometry import explain
    from validation.mitsuba.trace import Hits

    e_t = 1e-6
    hits = Hits(np.array([-1, -1]), np.full(2, np.inf), np.zeros((2, 3)),
                (np.array([0, 1]), np.array([0, 0]), np.array([1.0, 1.0]), np.array([1.0 + 1e-7, 1.0 + 1e-7])))
    stepped = hits.stepped_over(np.array([1.0 + 1e-7 + 0.5 * e_t, 1.0 + 1e-7 + 3 * e_t]), np.full(2, e_t),
                                np.array([1, 1]))
    assert stepped.tolist() == [True, False]
    marg = _margins(1.0, e_t)
    for seen, code in ((True, 2), (False, -1)):
        assert explain(np.array([[0]]), np.array([[-1]]), marg, np.array([False]),
                       stepped=np.array([[seen]]))[0, 0] == code


def test_the_far_wall_stepped_over_is_no_tie_for_a_hit_on_it():
    """The farther-root mutant's hit from inside a sphere is that sphere's far wall, the very wall Mitsuba's trace
    steps over: a tie with the stretch would explain the bug away (it did, on 91 of its 1,000 campaign scenes).
    Only a hit on another sphere is stepped over."""
    from validation.mitsuba.trace import Hits

    hits = Hits(np.array([-1, -1]), np.full(2, np.inf), np.zeros((2, 3)),
                (np.array([0, 1]), np.array([0, 0]), np.array([1.0, 1.0]), np.array([1.0 + 1e-7, 1.0 + 1e-7])))
    on_the_wall = np.array([1.0, 1.0 + 5e-8])
    assert hits.stepped_over(on_the_wall, np.full(2, 1e-6), np.array([0, 0])).tolist() == [False, False]
    assert hits.stepped_over(on_the_wall, np.full(2, 1e-6), np.array([1, 1])).tolist() == [True, True]


@pytest.mark.parametrize("centre, t, within, closer", [
    (0.0, 1.0, 0.0, False), (0.0, -1.0, 0.0, True), (5.0, 4.0, 0.5, True), (5.0, 4.0, -0.5, True),
    (5.0, 6.0, 0.0, False), (5.0, 4.0, 3.0, False)])
def test_a_hit_is_its_spheres_closer_root_within_e_t_only(centre, t, within, closer):
    """:meth:`Margins.closer_root`, which the far-wall tie requires: from the centre of a unit sphere the closer
    root is -1 and the far wall at 1 is not it; for a sphere at 5 the closer root is 4, within half its ``E_t``
    too, and the far root 6 is not, nor is a hit three ``E_t`` beyond 4 (a rule ten times wider would take it)."""
    from reference import scene_from_dict
    from validation.bounds import Roundoff, margins
    from validation.rays import primary_rays

    scene = scene_from_dict({"camera": {"resolution": [1, 1]}, "render": {"precision": "float64"},
                             "spheres": [{"center": [0.0, 0.0, centre], "radius": 1.0}]}, "<test>")
    rays = primary_rays(scene)
    marg = margins(scene, rays, Roundoff.of("scalar_rgb", "float64"))
    e_t = marg.e_t[0, 0, 0]
    assert 0 < e_t < 1e-3
    assert marg.closer_root(np.array([[0]]), np.array([[t + within * e_t]])).tolist() == [[closer]]
    assert marg.closer_root(np.array([[-1]]), np.array([[t]])).tolist() == [[False]]


@pytest.mark.validation
def test_the_farther_root_mutant_fails_geometry_on_a_doubled_sphere_around_the_camera(mi, chosen_variant):
    """Campaign scene 144: the camera at the centre of two equal spheres. The mutant shows sphere 0's far wall,
    where Mitsuba's trace steps past sphere 2's (the same wall): a hit on another sphere than the one stepped
    over, but not its closer root, so no tie. The rule without the closer root passed it."""
    from validation.campaign.generator import generate
    from validation.campaign.worker import Settings, run_check

    data, _ = generate(1, 144)
    outcome = run_check("geometry", data, "campaign seed 1 scene 144",
                        Settings(seed=1, variant=chosen_variant[0], mutant="farther_root", shrink=False))
    assert outcome.verdict == "fail" and "unexplained hit disagreements" in outcome.message, outcome.message


@pytest.mark.validation
def test_the_farther_root_mutant_fails_shading_on_coincident_spheres(mi, chosen_variant):
    """Campaign scene 3: two equal spheres in one place, the camera outside. The mutant shows sphere 0's far
    wall, which lies on the other sphere's surface, where every shadow segment may flip: the shadow rule took
    its errors for flips until the shading check asked that a pixel it explains show its sphere's closer root."""
    from validation.campaign.generator import generate
    from validation.campaign.worker import Settings, run_check

    data, features = generate(1, 3)
    assert "coincident_spheres" in features
    outcome = run_check("shading", data, "campaign seed 1 scene 3",
                        Settings(seed=1, variant=chosen_variant[0], mutant="farther_root", shrink=False))
    assert outcome.verdict == "fail" and "unexplained" in outcome.message, outcome.message


@pytest.mark.parametrize("gap, flippable", [(0.5, True), (-0.5, True), (3.0, False), (-3.0, False)])
def test_a_segment_starting_on_a_blockers_surface_is_flippable_within_the_tolerance_only(gap, flippable):
    """Scene 1442 (``shading-1442-start``): a point ``gap`` tolerances from a blocker's surface, its segment
    heading away along the surface (``h < 0``: no entry ahead). Mitsuba's offset start may lie inside the
    blocker within the tolerance, and then its ray meets the far wall: flippable; three tolerances off it is not
    (a rule ten times wider would flag it)."""
    from validation.bounds import Roundoff, segment_margins

    roundoff = Roundoff(2.0**-24, 2.0**-24)
    probe = segment_margins(np.array([[0.1, 0.0, -1.0]]), np.array([[1.0, 0.0, 0.0]]), np.array([np.inf]),
                            (0.0, 0.0, 0.0), 1.0, np.zeros(1), roundoff)
    tolerance = float(probe.tolerance[0])
    direction = np.array([0.1, 0.0, -1.0]) / np.linalg.norm([0.1, 0.0, -1.0])
    p = (1.0 + gap * tolerance) * direction[None]
    seg = segment_margins(p, np.array([[1.0, 0.0, 0.0]]), np.array([np.inf]), (0.0, 0.0, 0.0), 1.0, np.zeros(1),
                          roundoff)
    assert seg.h[0] < 0 and bool(seg.flippable[0]) == flippable, (seg.l_minus_r, seg.tolerance, seg.t0_high)
