"""The derived bounds are tight, not only sound: each is held both ways.

A bound that only holds (no error beyond it) would hold multiplied by 10, and a check that used it would then let
through an error ten times the rounding it claims to allow. So each bound here is also shown to be reached:

- where the errors against Mitsuba or exact arithmetic reach at least a tenth of the bound on some scene, that
  scene's worst ``error / bound`` is asserted to lie in ``[0.1, 1]`` (the shading pixel-centre bound, each of its
  two parts, on ``validation/scenes/extra/stripe_pole.toml``; the stable numerics' z, normal and shading bounds on
  the stability cases; the camera-ray angle bound, in ``tests/test_validation_geometry.py``);
- where no scene's rounding reaches a tenth of it (the hit's ``E_t``, ``E_n`` and ``E_disc``: Mitsuba's errors
  use 0.01 to 0.03 of ``E_t`` and ``E_n``, and at a silhouette 0.001 of ``E_disc``, whose first-order terms count
  a cancellation Mitsuba's intersection avoids), a change sized by the bound itself, half of it and three times
  it, is let through and rejected: the check is seen to draw its line at the bound, not ten times beyond.

Each assertion fails when its bound is multiplied by 10 (``docs/validation.md``, "How tight the bounds are").
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from reference import load_scene, render, scene_from_dict
from validation import stability
from validation.bounds import SAFETY_FACTOR, UNIT_ROUNDOFF, Roundoff, margins
from validation.stability import cases, exact_truth, measure
from validation_fixtures import ROOT, chosen_variant, mi, require_mitsuba  # noqa: F401

POLE = ROOT / "validation" / "scenes" / "extra" / "stripe_pole.toml"
#: The least share of a bound that some scene's error must use.
TIGHT = 0.1


# --- bounds the errors reach ---------------------------------------------------------------------


@pytest.mark.validation
def test_the_pixel_centre_bound_is_reached_by_each_of_its_parts(mi, chosen_variant):
    """On the pole scene (lit along the view, so ``n.l`` turns fastest with the normal), the worst error within
    the bound uses a fifth of it. With the arithmetic part ``K u (1 + k)`` x 10 it would use 0.08; with the
    geometric part x 10, 0.03: both fail here."""
    require_mitsuba()
    from validation import shading
    from validation.mitsuba.render import render_centres

    scene = shading.comparable(load_scene(POLE))
    ours = render(scene, outputs=("image",)).image
    centres = shading.compare_centres(scene, chosen_variant[0], ours, render_centres(scene))
    within = (centres.explanation.codes == 0)[..., None]
    assert np.all(centres.error[within[..., 0]] <= centres.bound[within[..., 0]])
    arithmetic, geometric = shading.bound_parts(scene, chosen_variant[0], ours, centres.discrepancy)
    np.testing.assert_array_equal(arithmetic + geometric, centres.bound)
    worst = float(np.max(np.where(within, centres.error / centres.bound, 0.0)))
    assert TIGHT <= worst <= 1.0, worst


@pytest.mark.parametrize("bound, case_name, precision", [
    ("z", "far_unit_4100", "float64"), ("normal", "far_unit_10000", "float64"),
    ("shading", "specular_k1e-06", "float64")])
def test_the_stable_numerics_bounds_are_reached(bound, case_name, precision):
    """The stable numerics' bounds against exact arithmetic (``validation/stability``): on these cases the worst
    error uses 0.6 (z, ``Z_BOUND u``), 0.2 (normal, ``u min(NORMAL_BOUND kappa_n, NORMAL_CAP)``) and 0.24
    (shading, ``SHADING_BOUND u (1 + k) kappa_n``) of its bound, at 8 x 8 pixels."""
    (case,) = [c for c in cases(8) if c.name == case_name]
    _, errors = measure(case, "stable", precision, exact_truth(case, precision))
    u = UNIT_ROUNDOFF[precision]
    if bound == "z":
        error, limit = errors.z, stability.z_bound(u, errors.condition)
    elif bound == "normal":
        error, limit = np.radians(errors.angle), stability.normal_bound(u, errors.normal_condition)
    else:
        k = case.scene.camera.specular_exponent
        error, limit = errors.shading, stability.SHADING_BOUND * u * (1 + k) * errors.shading_normal_condition
    worst = stability._worst_ratio(error, limit)
    assert TIGHT <= worst <= 1.0, worst


# --- bounds shown tight by a change sized by the bound -------------------------------------------


def _one_sphere(resolution=(64, 64), **camera):
    return scene_from_dict({"camera": {"resolution": list(resolution), **camera},
                            "spheres": [{"center": [0, 0, 5], "radius": 1}], "lights": []}, "<test>")


def _hit_bounds(variant):
    """``E_disc``, and ``E_t`` and ``E_n`` of the ray through the centre, of :func:`_one_sphere`'s sphere (``c =
    (0, 0, 5)``, ``r = 1``, camera at the origin: ``D = 5``), from the derivation in ``validation/bounds.py``'s
    docstring, written out here so that the sizes below do not come from the code they test."""
    u = Roundoff.of(variant, "float64")
    r, big_d, c, o = 1.0, 5.0, 5.0, 0.0
    dl = u.storage * (c + o + big_d)
    e_disc = SAFETY_FACTOR * (2 * r * dl + u.arithmetic * (2 * big_d**2 + r * r))
    e_t = SAFETY_FACTOR * (dl + u.arithmetic * big_d) + e_disc / (2 * r)  # disc = r^2 on the centre ray
    return e_disc, e_t, e_t / r + SAFETY_FACTOR * u.arithmetic


@pytest.mark.validation
def test_the_hit_margins_are_the_derivation(chosen_variant):
    """The margins the checks use are the docstring's first-order bounds, no wider: on the middle pixel of the
    one-sphere scene, E_disc, E_t and E_n equal the derivation written out in :func:`_hit_bounds`."""
    from validation.rays import primary_rays

    scene = _one_sphere((65, 65))
    marg = margins(scene, primary_rays(scene), Roundoff.of(chosen_variant[0], "float64"))
    e_disc, e_t, e_n = _hit_bounds(chosen_variant[0])
    assert float(marg.e_disc[0, 32, 32]) == pytest.approx(e_disc, rel=1e-12)
    assert float(marg.e_t[0, 32, 32]) == pytest.approx(e_t, rel=1e-9)
    assert float(marg.e_normal[0, 32, 32]) == pytest.approx(e_n, rel=1e-9)


@pytest.mark.validation
@pytest.mark.parametrize("factor, beyond", [(0.5, False), (3.0, True)])
def test_z_beyond_its_bound_is_seen_at_the_bound(mi, chosen_variant, factor, beyond):
    """Our sphere moved along the view by ``factor`` E_t (the middle pixel's): half of it passes, three times it
    puts z beyond its bound, for that reason alone. With E_t x 10 the three times would pass."""
    from validation import geometry

    scene = _one_sphere((65, 65))
    _, e_t, _ = _hit_bounds(chosen_variant[0])
    ours = replace(scene, spheres=(replace(scene.spheres[0], center=(0.0, 0.0, 5.0 + factor * e_t)),))
    summary = geometry.check_scene(ours, chosen_variant[0], mitsuba_side=scene, mutants=()).summary
    assert (summary["z_beyond_bound"] > 0) is beyond, summary
    assert summary["unexplained_disagreements"] == 0 and summary["normal_beyond_bound"] == 0, summary


@pytest.mark.validation
@pytest.mark.parametrize("factor, beyond", [(0.5, False), (3.0, True)])
def test_a_normal_beyond_its_bound_is_seen_at_the_bound(mi, chosen_variant, factor, beyond):
    """Our sphere moved across the view by ``factor`` E_n r (the middle pixel's E_n): the middle pixel's normal
    turns by ``factor`` E_n, and z there stays (second order). Half of it passes, three times it is beyond."""
    from validation import geometry

    scene = _one_sphere((65, 65))
    _, _, e_n = _hit_bounds(chosen_variant[0])
    shift = factor * e_n * scene.spheres[0].radius
    ours = replace(scene, spheres=(replace(scene.spheres[0], center=(shift, 0.0, 5.0)),))
    summary = geometry.check_scene(ours, chosen_variant[0], mitsuba_side=scene, mutants=()).summary
    assert (summary["normal_beyond_bound"] > 0) is beyond, summary
    assert summary["unexplained_disagreements"] == 0, summary


@pytest.mark.validation
@pytest.mark.parametrize("factor, unexplained", [(0.5, False), (3.0, True)])
def test_a_silhouette_beyond_its_bound_is_unexplained(mi, chosen_variant, factor, unexplained):
    """A camera 1e-4 wide looking along the sphere's limb, so that pixel centres sample the discriminant finely
    across it, and Mitsuba's sphere larger by ``factor`` E_disc / (2 r): the rays it hits and we miss have
    ``|disc|`` up to ``factor`` E_disc. Half of it is explained as a silhouette; at three times, those beyond
    E_disc are not (the silhouette tolerance of ``validation.geometry.explain`` x 10 would explain them)."""
    from validation import geometry

    limb = math.degrees(math.asin(1.0 / 5.0))
    scene = _one_sphere((32, 64), field_of_view=1e-4, yaw=limb)
    e_disc, _, _ = _hit_bounds(chosen_variant[0])
    grown = replace(scene.spheres[0], radius=1.0 + factor * e_disc / 2)
    summary = geometry.check_scene(scene, chosen_variant[0], mitsuba_side=replace(scene, spheres=(grown,)),
                                   mutants=()).summary
    assert summary["mask_disagreements"] > 0, summary
    assert (summary["unexplained_disagreements"] > 0) is unexplained, summary
