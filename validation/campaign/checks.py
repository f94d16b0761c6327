"""The campaign's checks: each the project's own check, run on one generated scene, with a verdict.

Every check takes our scene (what the reference renders), Mitsuba's side
(the same scene, except under a per-channel control mutant of
:mod:`validation.mutants`) and the Mitsuba variant, and returns an
:class:`Outcome`: ``pass``, ``fail`` with its message, or ``not tested``
with the reason. Where the check has an error bound, the outcome carries the
worst error over its bound (``ratio``): above 1 is a failure; the campaign's
report plots it, so a bound that is never approached shows.

:data:`CHECKS` maps each name to its function:

- ``backends``: the NumPy and drjit backends agree as docs/drjit.md states
  (hit masks identical or explained by the rounding bounds; ``z`` bit for bit;
  normals bit for bit in the report's numerics, within 8 u in the stable;
  the image within ``8 u (1 + k)`` of its peak, plus the specular power's
  change where ``k < 1`` and the post steps' gain: :func:`image_bound`;
  non-finite values equal);
- ``numerics``: the report's and the stable hit agree on every hit/miss
  verdict outside the rounding band of the hit decision, and on ``z`` within
  the report form's first-order error bound (:func:`validation.bounds.margins`
  in the scene's precision) plus the stable form's ``5 u``;
- ``geometry``: ``raycast validate geometry``'s three comparisons
  (:func:`validation.geometry.check_scene`);
- ``shading``: ``raycast validate shading``'s pixel-centre comparison
  (:func:`validation.shading.compare_centres`), every pixel beyond the bound
  explained;
- ``universe``: "moving the camera is moving the universe the other way":
  the scene rendered with its camera moved against the same scene moved into
  camera space here, by rotations built from the documented conventions
  (not :func:`reference.camera.world_from_camera_rotation`), hits outside
  the rounding band and ``z`` within :func:`universe_bound`: the two
  transforms' rounding carried through the root (:func:`root_change`), plus
  each render's own error of its hit form; a scene whose camera is not moved
  is compared with the scene and camera translated together;
- ``ztest`` (only when asked: it is slow): ``validate shading``'s Z-test with power.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from reference import render
from reference.errors import SceneError
from reference.scene import Scene, check_range

from ..bounds import UNIT_ROUNDOFF, Roundoff, margins
from ..rays import contains_camera, primary_rays, render_ours
from ..report_pictures import Pictures

PASS, FAIL, NOT_TESTED, CRASH = "pass", "fail", "not tested", "crash"
#: Every verdict a row of the campaign's database may hold.
VERDICTS = (PASS, FAIL, NOT_TESTED, CRASH)


@dataclass(frozen=True)
class Outcome:
    """One check on one scene: ``verdict`` (:data:`VERDICTS`), ``message`` (why it failed, or why not tested),
    the worst ``error`` and its ``bound`` where the check has one (``ratio = error / bound``), and the
    pictures of ``validate``'s reports where the check makes them."""

    verdict: str
    message: str = ""
    error: float | None = None
    bound: float | None = None
    ratio: float | None = None
    pictures: Pictures | None = None


def _ratio(error: np.ndarray, bound: np.ndarray) -> tuple[float | None, float | None, float | None]:
    """The worst ``error / bound`` over the entries, with its error and bound (``None`` where there are none)."""
    error, bound = np.asarray(error, dtype=np.float64).ravel(), np.asarray(bound, dtype=np.float64).ravel()
    keep = np.isfinite(error) & np.isfinite(bound)
    error, bound = error[keep], bound[keep]
    if error.size == 0:
        return None, None, None
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(error == 0, 0.0, error / bound)
    k = int(np.nanargmax(ratio))
    return float(error[k]), float(bound[k]), float(ratio[k])


def _unit_roundoff(scene: Scene) -> float:
    return UNIT_ROUNDOFF[scene.render.precision]


def _outcome(problems: list[str], error=None, bound=None, ratio=None, pictures=None) -> Outcome:
    return Outcome(FAIL if problems else PASS, "; ".join(problems), error, bound, ratio, pictures)


# --- the backends --------------------------------------------------------------------------------

#: The image bound of docs/drjit.md, ``8 u (1 + k)`` of the peak, and the stable normals' ``8 u``.
IMAGE_BOUND = 8.0
STABLE_NORMAL_BOUND = 8.0


def backends(ours: Scene, theirs: Scene, variant: str) -> Outcome:
    """The NumPy and the drjit backend agree as docs/drjit.md promises (module docstring)."""
    from ..geometry import explain

    try:
        from reference.drjit_backend.device import device  # noqa: F401  (Dr.Jit imports here)
    except ImportError as error:
        return Outcome(NOT_TESTED, f"the drjit backend cannot be imported: {error}")
    numpy_result = render(replace(ours, render=replace(ours.render, backend="numpy")))
    drjit_result = render(replace(ours, render=replace(ours.render, backend="drjit")))
    u = _unit_roundoff(ours)
    problems = []
    a, b = numpy_result.sphere, drjit_result.sphere
    if ours.spheres:
        codes = explain(a, b, margins(ours, primary_rays(ours), Roundoff(u, 2 * u)), contains_camera(ours))
        if (codes < 0).any():
            problems.append(f"{int((codes < 0).sum())} pixels hit different spheres beyond the rounding bound")
    same = a == b
    hit = same & (a >= 0)
    z_differ = (drjit_result.z[hit] != numpy_result.z[hit]) & ~(np.isnan(drjit_result.z[hit]) & np.isnan(numpy_result.z[hit]))
    if z_differ.any():
        problems.append(f"z differs at {int(z_differ.sum())} pixels (docs: bit for bit)")
    normal_error = np.abs(drjit_result.normal - numpy_result.normal)[hit]
    if ours.render.numerics == "report" and (normal_error > 0).any():
        problems.append(f"normals differ at {int(np.any(normal_error > 0, axis=-1).sum())} pixels (docs: bit for bit)")
    elif normal_error.max(initial=0) > STABLE_NORMAL_BOUND * u:
        problems.append(f"normals differ by {normal_error.max() / u:.3g} u (bound {STABLE_NORMAL_BOUND:g} u)")
    bound = image_bound(ours, numpy_result, drjit_result, hit)
    finite = np.isfinite(numpy_result.image)
    if not np.array_equal(finite, np.isfinite(drjit_result.image)) or not np.array_equal(
            numpy_result.image[~finite], drjit_result.image[~finite], equal_nan=True):
        problems.append("the images' non-finite values differ (they must be equal)")
    error = np.where(finite & np.isfinite(drjit_result.image), np.abs(drjit_result.image - numpy_result.image), 0.0)
    if not ours.render.post:  # post steps mix pixels: compare everywhere, else where the hit agrees
        error, bound = error[same], bound[same]
    worst, worst_bound, ratio = _ratio(error, bound)
    if ratio is not None and ratio > 1:
        problems.append(f"image differs by {worst:.3g}, beyond its bound {worst_bound:.3g} (8 u (1 + k) of the "
                        "peak, the specular power's change near v.R = 0 where k < 1, and the post steps' gain)")
    return _outcome(problems, worst, worst_bound, ratio)


def image_bound(scene: Scene, numpy_result, drjit_result, hit: np.ndarray) -> np.ndarray:
    """Per pixel and channel, the bound of ``|image_drjit - image_numpy|`` (docs/drjit.md, derived here).

    Before post steps: ``8 u (1 + k)`` of the finite peak (Dr.Jit's ``x^k`` is
    ``exp2(k log2 x)``, and the stable normals differ by an ulp of ``hypot``:
    a relative error of ``v.R`` is multiplied by ``k``), plus, where ``k < 1``,
    the specular power's change over the normals' measured difference ``dn``:
    ``R = 2 (n.l) n - l`` moves by ``4 |dn|``, and ``max(0, v.R)^k`` by
    :func:`validation.shading.power_change` over that, which near ``v.R = 0``
    is up to ``(4 |dn|)^k``, beyond any multiple of ``u`` (the slope ``k
    x^(k-1)`` has no bound there), times each light's ``albedo L specular``.
    The post steps are the same function in both backends
    (:func:`reference.post.apply_steps`), so the difference after them is at
    most the one before times their gain (:func:`post_gain`) plus their own
    rounding.
    """
    from reference.dynamic_range import dynamic_range_scale

    from ..shading import lit_cosines, power_change

    u = _unit_roundoff(scene)
    k = scene.camera.specular_exponent
    pre = numpy_result.image
    if scene.render.post:
        pre = render(replace(scene, render=replace(scene.render, post=(), backend="numpy")), ("image",)).image
    finite = pre[np.isfinite(pre)]
    peak = float(np.abs(finite).max(initial=0))
    bound = np.full(pre.shape, IMAGE_BOUND * u * (1 + k) * peak)
    moved = hit & np.any(drjit_result.normal != numpy_result.normal, axis=-1)
    if k < 1 and moved.any():
        dn = np.linalg.norm(np.asarray(drjit_result.normal, dtype=np.float64)[moved]
                            - np.asarray(numpy_result.normal, dtype=np.float64)[moved], axis=-1)
        sphere = numpy_result.sphere[moved]
        specular = np.array([s.specular for s in scene.spheres]).reshape(-1, 3)[sphere]
        albedo = np.array([[a.peak for a in s.albedo] for s in scene.spheres]).reshape(-1, 3)[sphere]
        scale = dynamic_range_scale(scene.render, len(scene.lights))
        lit = lit_cosines(scene, numpy_result.z, numpy_result.normal, moved)
        for light, v_r in zip(scene.lights, lit.v_r):
            bound[moved] += albedo * np.asarray(light.rgb) * scale * specular * power_change(v_r, 4 * dn, k)[:, None]
    if scene.render.post:
        gain, rounding = post_gain(pre, scene.render.post, u)
        bound = np.full(pre.shape, gain * float(bound.max(initial=0)) + rounding)
    return bound


def post_gain(image: np.ndarray, steps, u: float) -> tuple[float, float]:
    """How much the post ``steps`` can grow a difference between two images near ``image``: ``(gain, rounding)``.

    A blur is a mean (gain 1); a bloom adds ``strength`` times the blurred
    excess over the threshold, so its gain is ``1 + strength`` (linear) or
    ``1 + 2 strength max(0, peak - threshold)`` (quadratic: the slope of the
    squared excess at the step's largest input). Each step rounds its sums:
    up to ``2 (2 (2 radius + 1) + 3) u`` of its output's peak between the two
    images (two blurs of ``2 radius + 1`` terms, a subtraction, a product and a sum).

    >>> from reference.scene import Bloom
    >>> post_gain(np.full((2, 2, 3), 2.0), (Bloom(threshold=1.0, strength=0.5, radius=0, falloff="quadratic"),), 0.0)
    (2.0, 0.0)
    """
    from reference.post import apply_steps
    from reference.scene import Bloom

    gain, rounding = 1.0, 0.0
    for step in steps:
        peak = float(np.abs(image[np.isfinite(image)]).max(initial=0))
        if isinstance(step, Bloom):
            slope = 1.0 if step.falloff == "linear" else 2 * max(0.0, peak - step.threshold)
            gain *= 1 + step.strength * slope
        image = apply_steps(image, (step,))
        out = float(np.abs(image[np.isfinite(image)]).max(initial=0))
        rounding = rounding * (gain if isinstance(step, Bloom) else 1) + 2 * (2 * (2 * step.radius + 1) + 3) * u * out
    return gain, rounding


# --- report against stable numerics ----------------------------------------------------------------

#: The stable hit's own bound on ``|z - z*| / z*`` (docs/stability.md).
STABLE_Z_BOUND = 5.0


def numerics(ours: Scene, theirs: Scene, variant: str) -> Outcome:
    """The report's and the stable hit agree on verdicts outside the band and on ``z`` within the report's bound."""
    scene = replace(ours, render=replace(ours.render, samples=1, post=(), backend="numpy"))
    if not scene.spheres:
        return Outcome(NOT_TESTED, "no sphere")
    u = _unit_roundoff(scene)
    tiny, huge = float(np.finfo(scene.render.precision).tiny), float(np.finfo(scene.render.precision).max)
    rays = primary_rays(scene)
    position = np.asarray(scene.camera.position, dtype=np.float64)
    slope = float(rays.length.max())
    for k, sphere in enumerate(scene.spheres):
        distance = float(np.linalg.norm(np.asarray(sphere.center) - position)) + sphere.radius
        if 16 * (distance * slope) ** 2 > huge:
            return Outcome(NOT_TESTED, f"the report form's b^2 overflows {scene.render.precision} at spheres[{k}] "
                           "(docs/stability.md: huge scales)")
        if sphere.radius**2 < tiny / u:
            return Outcome(NOT_TESTED, f"spheres[{k}]'s r^2 is near {scene.render.precision}'s underflow, where "
                           "neither form is first-order accurate")
    report = render(replace(scene, render=replace(scene.render, numerics="report")), ("z", "sphere"),
                    footprint_culling=False)
    stable = render(replace(scene, render=replace(scene.render, numerics="stable")), ("z", "sphere"),
                    footprint_culling=False)
    marg = margins(scene, rays, Roundoff(u, u))
    with np.errstate(invalid="ignore"):
        t_report, t_stable = report.z * rays.length, stable.z * rays.length
        band = (marg.ambiguous(report.sphere, t_report) | marg.ambiguous(stable.sphere, t_stable)
                | np.any(np.abs(marg.t) <= marg.e_t, axis=0))  # z >= 0 decided within rounding
    wrong = (report.sphere != stable.sphere) & ~band
    problems = []
    if wrong.any():
        i, j = np.argwhere(wrong)[0]
        problems.append(f"{int(wrong.sum())} hit/miss verdicts differ outside the band (first at pixel [{i}, {j}]: "
                        f"report sphere {report.sphere[i, j]}, stable {stable.sphere[i, j]})")
    both = (report.sphere == stable.sphere) & (report.sphere >= 0) & ~band
    index = np.where(both, report.sphere, 0)
    e_t = np.take_along_axis(marg.e_t, index[None], axis=0)[0]
    bound = e_t / rays.length + STABLE_Z_BOUND * u * np.abs(stable.z)
    with np.errstate(invalid="ignore"):  # inf - inf where neither hits
        error = np.abs(report.z - stable.z)
    worst_error, worst_bound, ratio = _ratio(error[both], bound[both])
    beyond = both & (error > bound)
    if beyond.any():
        problems.append(f"z differs beyond the report form's bound at {int(beyond.sum())} pixels (worst "
                        f"{ratio:.3g} times its bound)")
    return _outcome(problems, worst_error, worst_bound, ratio)


# --- against Mitsuba ---------------------------------------------------------------------------------


def _outside(theirs: Scene) -> str:
    from ..runner import outside_mitsuba

    return outside_mitsuba(theirs)


def geometry(ours: Scene, theirs: Scene, variant: str) -> Outcome:
    """``raycast validate geometry``'s three comparisons (:func:`validation.geometry.check_scene`)."""
    from ..geometry import check_scene

    why = _outside(theirs)
    if why:
        return Outcome(NOT_TESTED, why)
    if not ours.spheres:
        return Outcome(NOT_TESTED, "no sphere")
    result = check_scene(ours, variant, mitsuba_side=theirs if theirs != ours else None, mutants=())
    s = result.summary
    ratios = {"z": s["worst_z_error_to_bound"], "normal": s["worst_normal_angle_to_bound"],
              "camera ray": s["worst_camera_angle_to_bound"]}
    worst = max(ratios, key=ratios.get)
    problems = [f"{s[key]} {what}" for key, what in (
        ("unexplained_disagreements", "unexplained hit disagreements"), ("z_beyond_bound", "z beyond the bound"),
        ("normal_beyond_bound", "normals beyond the bound"), ("camera_rays_beyond_bound", "camera rays beyond the bound"),
        ("image_unexplained", "unexplained aov disagreements"),
        ("image_position_beyond_bound", "aov positions beyond the bound")) if s[key]]
    return Outcome(PASS if s["passed"] else FAIL, "; ".join(problems) + (f" (worst: {worst})" if problems else ""),
                   None, None, ratios[worst], result.pictures)


def shading(ours: Scene, theirs: Scene, variant: str) -> Outcome:
    """``raycast validate shading``'s pixel-centre comparison: every pixel beyond its bound explained."""
    from ..mitsuba.render import render_centres
    from ..shading import comparable, compare_centres, CAUSES

    why = _outside(theirs)
    if why:
        return Outcome(NOT_TESTED, why)
    base, theirs_base = comparable(ours), comparable(theirs)
    image = render_ours(base, ("image",)).image
    mitsuba = render_centres(theirs_base)
    compared = compare_centres(base, variant, image, mitsuba, mitsuba_side=theirs_base if theirs_base != base else None)
    codes = compared.explanation.codes
    within = codes == 0
    error, bound, ratio = _ratio(compared.error[within], compared.bound[within])
    pictures = Pictures(image, mitsuba, compared.error.max(axis=-1), codes, CAUSES, "absolute error, largest channel",
                        "pixel centres")
    unexplained = int(np.count_nonzero(codes < 0))
    problems = []
    if unexplained:
        i, j = np.argwhere(codes < 0)[0]
        problems.append(f"{unexplained} pixels beyond the bound unexplained (first [{i}, {j}]: error "
                        f"{compared.error[i, j].max():.3g}, bound {compared.bound[i, j].max():.3g})")
    return _outcome(problems, error, bound, ratio, pictures)


def ztest(ours: Scene, theirs: Scene, variant: str) -> Outcome:
    """``raycast validate shading``'s Z-test with power (``statistical_check``), where asked for."""
    from ..shading import check_scene

    why = _outside(theirs)
    if why:
        return Outcome(NOT_TESTED, why)
    if ours != theirs:
        return Outcome(NOT_TESTED, "a control mutant's scene: the Z-test compares one scene with itself")
    s = check_scene(ours, variant, max_spp=1024, mutants=()).summary
    if s["statistical_passed"] is None:
        return Outcome(NOT_TESTED, f"the Z-test has no power: {s['statistical_status']}")
    if s["statistical_passed"]:
        return Outcome(PASS)
    return Outcome(FAIL, f"Z-test: {s['statistical_status']}, pass fraction {s['ztest_pass_fraction']}")


# --- moving the universe ------------------------------------------------------------------------------

#: The roundoffs (of ``|p - o|``) by which :func:`universe`'s two float64 camera transforms may differ, counted
#: in :func:`transform_error`.
TRANSFORM_ROUNDINGS = 42.0


def _plane_rotation(degrees: float, e1, e2) -> np.ndarray:
    """The rotation by ``degrees`` in the plane of orthonormal ``e1``, ``e2`` that turns ``e1`` toward ``e2``.

    >>> np.round(_plane_rotation(90.0, (0, 0, 1), (0, 1, 0)) @ (0, 0, 1), 12).tolist()
    [0.0, 1.0, 0.0]
    """
    e1, e2 = np.asarray(e1, dtype=np.float64), np.asarray(e2, dtype=np.float64)
    angle = math.radians(degrees)
    return (np.eye(3) + math.sin(angle) * (np.outer(e2, e1) - np.outer(e1, e2))
            + (math.cos(angle) - 1) * (np.outer(e1, e1) + np.outer(e2, e2)))


def documented_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """``world_from_camera``'s rotation from docs/scene.md's words alone: yaw turns the view from +Z toward +Y,
    pitch from +Z toward -X, roll the up axis from +X toward +Y, applied as ``R_yaw R_pitch R_roll``."""
    x, y, z = np.eye(3)
    return _plane_rotation(yaw, z, y) @ _plane_rotation(pitch, z, -x) @ _plane_rotation(roll, x, y)


def _moved(scene: Scene, point, direction, camera) -> Scene:
    """``scene`` with every point, direction and pattern axis mapped, and ``camera`` in place of its own."""
    spheres = tuple(replace(s, center=tuple(point(s.center)), albedo=tuple(
        replace(a, axis=tuple(direction(a.axis))) if hasattr(a, "axis") else a for a in s.albedo))
        for s in scene.spheres)
    lights = tuple(replace(light, direction=tuple(direction(light.direction))) if light.direction is not None
                   else replace(light, position=tuple(point(light.position))) for light in scene.lights)
    return replace(scene, camera=camera, spheres=spheres, lights=lights)


def transform_error(offset) -> float:
    """The bound, per component, of the difference of the two float64 camera transforms of :func:`universe`.

    ``offset`` is ``v = p - o``. Both transforms start from the same float64
    angles (``math.radians``) and the same ``math.cos`` and ``math.sin`` of
    them, so their exact results are one and the same ``R^T v``. Counted to
    first order, with ``u = 2^-53``, each rounding meeting a factor of
    ``|R| <= 1`` (a rotation's rows and columns are unit vectors, so a dot
    product of one with ``v`` is at most ``|v|``):

    - :func:`reference.camera.world_from_camera_rotation`: ``R_yaw R_pitch``
      has one product per entry (``u``), its product with ``R_roll`` two and a
      sum, so ``R``'s entries are within ``3 u``; ``R^T v`` adds ``3 u |v|``
      (three products and two sums), ``R``'s error ``3 sqrt(3) u |v|``, and
      ``v``'s rounding ``u |v|``: under ``10 u |v|``;
    - :func:`documented_rotation`: each plane rotation's diagonal is ``1 +
      (cos - 1)`` (within ``3 u``), the first product's entries are within
      ``7 u``, the second's within ``7 sqrt(2) u + 3 sqrt(2) u + 2 u < 16 u``;
      ``R^T v`` adds ``3 u |v|``, ``16 sqrt(3) u |v|`` and ``u |v|``: under
      ``32 u |v|``;

    together :data:`TRANSFORM_ROUNDINGS` ``u |v|``.

    >>> transform_error((3.0, 0.0, 4.0)) / 2.0**-53
    210.0
    """
    return TRANSFORM_ROUNDINGS * UNIT_ROUNDOFF["float64"] * float(np.linalg.norm(np.asarray(offset, dtype=np.float64)))


def stored_difference(known, spread, precision: str) -> np.ndarray:
    """How far a value within ``spread`` of the float64 ``known`` can be from it once both are stored in ``precision``.

    The reference stores its camera-space inputs in the scene's precision by
    rounding to nearest, which is monotone: a float64 value in ``[known -
    spread, known + spread]`` rounds into ``[fl(known - spread), fl(known +
    spread)]``. In float64 the difference is ``spread`` itself; in float32 it
    is 0 unless the interval holds a rounding boundary, then one ulp (a
    spread of a few float64 roundoffs almost never does).

    >>> float(stored_difference(1.0, 1e-15, "float32")), float(stored_difference(1.0, 1e-15, "float64"))
    (0.0, 1e-15)
    >>> float(stored_difference(1.0 + 2.0**-24, 1e-15, "float32")) == 2.0**-23  # a float32 tie: one ulp
    True
    """
    known, spread = np.asarray(known, dtype=np.float64), np.asarray(spread, dtype=np.float64)
    if precision == "float64":
        return np.broadcast_to(spread, np.broadcast(known, spread).shape).copy()
    dtype = np.dtype(precision).type
    low, high = (np.nextafter(known - spread, -np.inf), np.nextafter(known + spread, np.inf))  # outward
    here = dtype(known).astype(np.float64)
    return np.maximum(np.abs(dtype(low).astype(np.float64) - here), np.abs(dtype(high).astype(np.float64) - here))


def root_change(dc, disc, r):
    """The bound of the closer root's change ``|t(c + dc) - t(c)|`` when a sphere's centre moves by ``|dc|``.

    With ``t = c.d - sqrt(disc)``, ``disc = r^2 - |l|^2`` and ``l`` the
    centre's offset from the unit ray ``d``: ``c.d`` moves by at most ``|dc|``,
    ``|l|`` by at most ``|dc|``, so ``disc`` by at most ``|dc| (2 |l| + |dc|)``,
    and ``|sqrt(x) - sqrt(y)| = |x - y| / (sqrt(x) + sqrt(y))``::

        |dt| <= |dc| (1 + (2 |l| + |dc|) / (sqrt(disc) + sqrt(max(0, disc - |dc| (2 |l| + |dc|)))))

    exact (not first order) for exact arithmetic on either input; ``|dc|
    (1 + |l| / sqrt(disc))`` to first order. ``nan`` where the ray misses.

    >>> round(float(root_change(1e-12, 1.0, 1.0)) / 1e-12, 6)  # a central ray: the root moves as the centre does
    1.0
    >>> round(float(root_change(1e-12, 0.01, 1.0)) / 1e-12, 6)  # near the silhouette: |l| / sqrt(disc) ~ 10
    10.949874
    """
    dc, disc, r = (np.asarray(v, dtype=np.float64) for v in (dc, disc, r))
    with np.errstate(invalid="ignore", divide="ignore"):
        ell = np.sqrt(np.maximum(r * r - disc, 0.0))
        moved = dc * (2 * ell + dc)
        return np.where(disc >= 0, dc * (1 + (2 * ell + dc) / (np.sqrt(disc) + np.sqrt(np.maximum(disc - moved, 0)))),
                        np.nan)


def universe_bound(scene: Scene, rays, marg, known, spread, a, b) -> np.ndarray:
    """Per sphere and pixel (spheres, N, M), the bound of ``|z_a - z_b|`` of :func:`universe`'s two renders.

    The two renders run the same code on the same rays (the camera's
    intrinsics are the same, so the slopes ``x/f``, ``y/f`` are rounded
    alike); only the camera-space centres they store differ, by the rounding
    of the two float64 transforms (:func:`transform_error`) and then of
    the storage in the scene's precision (:func:`stored_difference` about
    ``known``, the centres computed without the renderer's transform: those
    of the check's own moved scene, or the scene's own where the camera is
    not moved). So, with ``z = t / |d|``::

        |z_a - z_b| <= root_change(|dc|, disc, r) / |d| + e_z(a) + e_z(b)

    (i) the stored centres' difference ``|dc|`` through :func:`root_change`,
    and (ii) each render's own arithmetic error on its stored inputs,
    ``e_z``: the stable hit's ``5 u z`` (docs/stability.md,
    :data:`STABLE_Z_BOUND`), or the report form's first-order bound on its
    own arithmetic, :attr:`validation.bounds.Margins.e_t` with no storage
    roundoff (``K (u D + E_disc / (2 sqrt(disc)))``, ``E_disc = K u (2 D^2 +
    r^2)``) over ``|d|``. ``marg`` is :func:`validation.bounds.margins` of
    ``Roundoff(0, u)``; ``spread`` the per-component bound of the two
    transforms' float64 difference; ``a``, ``b`` the two renders' ``z``.
    """
    u = _unit_roundoff(scene)
    dc = np.linalg.norm(stored_difference(known, spread, scene.render.precision), axis=-1)  # (spheres,)
    radius = np.array([s.radius for s in scene.spheres], dtype=np.float64)
    inputs = root_change(dc[:, None, None], marg.disc, radius[:, None, None]) / rays.length
    if scene.render.numerics == "stable":
        with np.errstate(invalid="ignore"):
            own = STABLE_Z_BOUND * u * (np.abs(a) + np.abs(b))
        return inputs + own[None]
    return inputs + 2 * marg.e_t / rays.length


def universe(ours: Scene, theirs: Scene, variant: str) -> Outcome:
    """Moving the camera is moving the universe the other way (module docstring; bound: :func:`universe_bound`)."""
    scene = replace(ours, render=replace(ours.render, post=(), backend="numpy"))
    if not scene.spheres:
        return Outcome(NOT_TESTED, "no sphere")
    cam = scene.camera
    centres = np.array([s.center for s in scene.spheres], dtype=np.float64)
    if cam.moved:  # the universe moved into camera space here, the camera left at the origin
        rotation = documented_rotation(cam.yaw, cam.pitch, cam.roll).T
        position = np.asarray(cam.position, dtype=np.float64)
        other = _moved(scene, lambda p: (float(v) for v in rotation @ (np.asarray(p) - position)),
                       lambda d: (float(v) for v in rotation @ np.asarray(d)),
                       replace(cam, position=(0.0, 0.0, 0.0), yaw=0.0, pitch=0.0, roll=0.0))
        known = np.array([s.center for s in other.spheres], dtype=np.float64)
        spread = np.array([transform_error(c - position) for c in centres])[:, None]
    else:  # the camera and the universe moved together, by half the first sphere's centre
        shift = 0.5 * np.asarray(scene.spheres[0].center, dtype=np.float64)
        other = _moved(scene, lambda p: (float(v) for v in np.asarray(p) + shift), lambda d: d,
                       replace(cam, position=tuple(float(v) for v in shift)))
        known = centres  # the other render's centres are (c + s) - s, each sum rounded once: 2 u (|c| + |s|)
        spread = 2 * UNIT_ROUNDOFF["float64"] * (np.abs(centres) + np.abs(shift)) * (1 + UNIT_ROUNDOFF["float64"])
    try:
        check_range(other)
    except SceneError as error:  # a moved number out of the precision's range: the comparison does not exist
        return Outcome(NOT_TESTED, f"the moved scene is not a valid scene: {error}")
    a = render(scene, ("z", "sphere"), footprint_culling=False)
    b = render(other, ("z", "sphere"), footprint_culling=False)
    u = _unit_roundoff(scene)
    rays = primary_rays(scene)
    marg = margins(scene, rays, Roundoff(2 * u, 2 * u))  # the band: which sphere is seen is decided within it
    with np.errstate(invalid="ignore"):
        band = (marg.ambiguous(a.sphere, a.z * rays.length) | marg.ambiguous(b.sphere, b.z * rays.length)
                | np.any(np.abs(marg.t) <= marg.e_t, axis=0))
    problems = []
    wrong = (a.sphere != b.sphere) & ~band
    if wrong.any():
        i, j = np.argwhere(wrong)[0]
        problems.append(f"{int(wrong.sum())} pixels see another sphere once the universe is moved (first "
                        f"[{i}, {j}]: {a.sphere[i, j]} against {b.sphere[i, j]})")
    both = (a.sphere == b.sphere) & (a.sphere >= 0) & ~band
    per_sphere = universe_bound(scene, rays, margins(scene, rays, Roundoff(0.0, u)), known, spread,
                                np.where(both, a.z, 0.0), np.where(both, b.z, 0.0))
    bound = np.take_along_axis(per_sphere, np.where(both, a.sphere, 0)[None], axis=0)[0]
    with np.errstate(invalid="ignore"):
        error = np.abs(a.z.astype(np.float64) - b.z.astype(np.float64))
    worst_error, worst_bound, ratio = _ratio(error[both], bound[both])
    beyond = both & (error > bound)
    if beyond.any():
        problems.append(f"z differs beyond the bound of the transforms' rounding and each render's own at "
                        f"{int(beyond.sum())} pixels")
    return _outcome(problems, worst_error, worst_bound, ratio)


#: The checks every scene runs, by name, in order.
CHECKS = {"backends": backends, "numerics": numerics, "geometry": geometry, "shading": shading, "universe": universe}
#: The checks run only when asked (``--ztest``).
OPTIONAL_CHECKS = {"ztest": ztest}
