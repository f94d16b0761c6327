"""``raycast validate shading``: the report's shading against Mitsuba 3's direct lighting.

Two comparisons on every pixel of every scene Mitsuba can express:

1. **deterministic**, at pixel centres (stratified sampler without jitter, box
   filter, every light summed by :mod:`validation.mitsuba.all_lights`): the absolute
   error per channel in linear units before any clipping; a pixel whose error
   exceeds the rounding bound (:func:`deterministic_bound`) is explained only
   where the quantity that decides it is within its own computed bound (the
   primary hit's discriminant, a shadow segment's ``|l| - r`` and root against
   Mitsuba's ray offsets: :func:`explain`), else it is *unexplained* and fails
   the scene;
2. **statistical**, over whole pixels: Mitsuba with jittered samples (its
   built-in ``direct``, or our :mod:`validation.mitsuba.all_lights` where ``direct``
   cannot render the scene's image with the power asked:
   :func:`validation.attribution.ztest`), wrapped in ``moment`` for the per-pixel
   variance, against our render with ``samples = S`` (a pixel-area average),
   judged as Mitsuba's own ``src/render/tests/test_renders.py`` judges renders:
   a per-pixel Z-test in XYZ, Sidak-corrected significance, passing when the
   share of passing pixels is at least :data:`REQUIRED_FRACTION`. The test
   is given power (:func:`statistical_check`): a pilot's variance chooses the
   sample count, the smallest relative bias it detects is reported
   (``min_detectable_bias``), our image times 1.02 must fail it (negative
   control), a constant image is compared exactly, and a test without the
   power to see a uniform scaling by :data:`TARGET_BIAS` (1 %) is "not tested",
   never a pass. That power is against a uniform scaling only; the mutants
   (:mod:`validation.mutants`) measure the check against realistic bugs.

What is compared is our scene without post steps (image operations after
the render, not rendering), with its own shadow setting wherever the
comparison can express it: at pixel centres always (our
:mod:`validation.mitsuba.all_lights` traces shadow rays only where the scene has
shadows, and our BSDF's specular term is the report's, ungated by ``n.l``,
where it has none); in the z-test where the integrator is ours. Shadows are
forced on only where the z-test uses Mitsuba's ``direct``, which always traces
shadow rays: :func:`validation.attribution.ztest` chooses ``direct`` only
where that changes no pixel centre of our render (``shadow_pixels_changed``
counts them). A camera inside a sphere, whose inside wall Mitsuba sees and
the report culls, is compared through our ``all_lights`` stepping over back
faces (``front_steps``).

Who computes what is each comparison's declaration
(:func:`validation.attribution.pixel_centres`, :func:`validation.attribution.ztest`),
which builds its Mitsuba scene and is recorded per scene (``attribution``):
Mitsuba's camera, intersection and shadow rays everywhere; its ``diffuse``
BSDF for Lambert-only spheres, our :mod:`validation.mitsuba.phong_bsdf` (the report's
formula) for spheres with a specular term; our :mod:`validation.mitsuba.stripes_texture`
for striped albedo, our :mod:`validation.mitsuba.point_no_falloff` for point lights;
our :mod:`validation.mitsuba.all_lights` integrator at pixel centres; our
dynamic-range scale on Mitsuba's film.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from reference.camera import world_from_camera_rotation
from reference.output import write_exr, write_png
from reference import render
from reference.scene import Scene
from reference.dynamic_range import dynamic_range_scale

from . import attribution
from .bounds import (SAFETY_FACTOR, UNIT_ROUNDOFF, Roundoff, at_sphere, camera_ray_bound, margins,
                     segment_margins)
from .mitsuba.render import load_direct, render_centres, render_raw
from .mitsuba.scene import NEAR_CLIP, load_dict, scene_extent, to_mitsuba_dict
from .mitsuba.trace import trace_front
from .mutants import MUTANTS, NOT_SEEN, cell, matrix_markdown, mutated, our_scene, rejected_text
from .perceptual import perceptual
from .rays import primary_rays, render_ours, toward_light_rows
from .records import FLAG, LIST, NUMBER, OBJECT, TEXT, Field, Schema, write_text
from .report_pictures import Pictures, explained_text, write_index
from .runner import RUN_FIELDS, run_checks
from .timing import timed
from .mitsuba.variant import describe_libllvm, loaded_libllvm
from .ztest import (NEGATIVE_CONTROL_SCALE, POWER, REQUIRED_FRACTION, SIGNIFICANCE, TARGET_BIAS, min_detectable_bias,
                    pass_fraction, samples_for_power, sidak_alpha, to_xyz, ztest)

#: Our sub-pixel grid (S x S) for the statistical comparison, in the CLI.
OUR_SAMPLES = 16


# --- what is compared ----------------------------------------------------------------------------


def comparable(scene: Scene, samples: int = 1, shadows_forced: bool = False) -> Scene:
    """``scene`` without post steps, ``samples = S``, and its own shadows, or shadows on where ``shadows_forced``
    (a check whose Mitsuba integrator, ``direct``, always traces shadow rays)."""
    shadows = True if shadows_forced else scene.render.shadows
    return replace(scene, render=replace(scene.render, shadows=shadows, post=(), samples=samples))


def inexpressible(scene: Scene) -> str:
    """Why Mitsuba cannot render ``scene`` as the report does, or ``""``: no scene today.

    A camera inside spheres was the one case (the report culls such a sphere,
    Mitsuba sees its inside wall); the declarations now have our
    :mod:`validation.mitsuba.all_lights` step over those back faces (``front_steps``), as
    :func:`validation.mitsuba.trace.trace_front` does, so it is compared too.
    """
    del scene
    return ""


def forces_shadows(declaration: attribution.Declaration) -> bool:
    """Whether a declaration's integrator renders with shadows on whatever the scene says (Mitsuba's ``direct``)."""
    return declaration.integrator == attribution.DIRECT


#: The statistical check's pilot render (samples per pixel); the fewest and the most samples it may
#: choose (squares of powers of two: the Z-test's variance estimate needs more than the pilot's 16 at edges);
#: the bias its choice aims at (below TARGET_BIAS, as the final render's variance differs from the pilot's).
PILOT_SPP = 16
MIN_SPP = 64
MAX_SPP = 4096
AIMED_BIAS = 0.8 * TARGET_BIAS


def moments(loaded, seed: int, variant: str):
    """Mitsuba's ``moment`` film: mean and per-sample variance in XYZ (scaled), the RGB mean, and the timing."""
    raw, timing = timed(variant, render_raw, loaded, seed)
    scale = loaded.scale
    mean_xyz = raw[..., 3:6] * scale
    variance_xyz = np.maximum(raw[..., 6:9] * scale**2 - mean_xyz**2, 0.0)
    return mean_xyz, variance_xyz, raw[..., :3] * scale, timing


def constant_radiance(reference_rgb: np.ndarray, centres_rgb: np.ndarray | None, rtol: float = 0.0) -> bool:
    """Whether our render is one colour everywhere, not only in its pixel averages: the pixel-area averages
    ``reference_rgb`` all equal, the pixel-centre values ``centres_rgb`` (``None``: not known) all equal, and the
    two within ``rtol`` of each other (the rounding of our average of ``S x S`` samples: ``S^2 u``).

    A 1 x 1 image is always constant in its averages; whether its radiance
    is, the centre tells:

    >>> constant_radiance(np.full((1, 1, 3), 0.25), np.full((1, 1, 3), 0.3))
    False
    >>> constant_radiance(np.full((2, 2, 3), 0.29999999999999993), np.full((2, 2, 3), 0.3), rtol=64 * 2.0**-53)
    True
    >>> constant_radiance(np.tile([0.5, 0.0, 0.25], (2, 2, 1)), None)
    True
    """
    colour = reference_rgb[:1, :1]
    if not np.all(reference_rgb == colour):
        return False
    if centres_rgb is None:
        return True
    centre = centres_rgb[:1, :1]
    return bool(np.all(centres_rgb == centre) and np.all(np.abs(colour - centre) <= rtol * np.abs(centre)))


def constant_bound(value, spp: int, variant: str, precision: str):
    """The bound of Mitsuba's mean of a constant image against our ``value`` (linear units; per channel where
    ``value`` is a colour).

    Every sample of Mitsuba's is ``value`` rounded through its float32
    emitter, BSDF and film (relative ``K u``), and the film sums ``spp`` of
    them and divides by their weight: up to ``spp`` roundings more, each
    relative to the pixel. So ``|mean - value| <= K u (1 + spp) |value|``: a
    black image must stay exactly black, and an ambient-only sphere filling
    the view (Mitsuba's float32 against our float64) passes.

    >>> float(constant_bound(0.0, 16, "llvm_ad_rgb", "float64"))
    0.0
    >>> round(float(constant_bound(0.5, 16, "llvm_ad_rgb", "float64") / (16 * 17 * 0.5 * 2.0**-24)), 6)
    1.0
    """
    return SAFETY_FACTOR * Roundoff.of(variant, precision).storage * (1 + spp) * np.abs(value)


def statistical_check(base: Scene, reference_rgb: np.ndarray, variant: str, *, max_spp: int = MAX_SPP,
                      pilot_spp: int = PILOT_SPP, seed: int = 0,
                      declaration: attribution.Declaration | None = None,
                      centres_rgb: np.ndarray | None = None, our_samples: int = OUR_SAMPLES) -> tuple[dict, dict]:
    """Comparison 2: a pilot, the sample count its variance asks for, the Z-test, its power and its control.

    A constant image (:func:`constant_radiance` of ``reference_rgb`` and our
    pixel-centre image ``centres_rgb``, our ``S = our_samples``: all zero, say) is compared with the
    pilot's mean pixel by pixel within :func:`constant_bound`
    (``constant_image``): a Z-test on it could only pass. The pilot has
    ``min(pilot_spp, max_spp)`` samples. Otherwise the pilot's per-sample variance chooses the fewest
    samples (doubling up to ``max_spp``) at which the test would see a
    relative bias of :data:`AIMED_BIAS` at power :data:`POWER`
    (:func:`validation.ztest.samples_for_power`); the final render, with
    another seed, is tested, and its own variance gives the reported
    ``min_detectable_bias``. Where that exceeds :data:`TARGET_BIAS` (1 %)
    the check has no power: ``statistical_status`` is ``"not tested"``.
    ``declaration``: the z-test's (:func:`validation.attribution.ztest` of
    ``base`` if not given). Returns the record's fields and the images of a failing test.
    """
    declaration = declaration or attribution.ztest(base)
    pilot_spp = min(pilot_spp, max_spp)
    note = dict(declaration.notes).get("integrator", "")
    pilot = load_direct(base, pilot_spp, True, seed + 1, declaration=declaration)
    pilot_mean, pilot_variance, pilot_rgb, pilot_timing = moments(pilot, seed + 1, variant)
    fields = {"statistical_integrator": declaration.integrator.name, "statistical_note": note,
              "pilot_spp": int(pilot_spp), "ztest_power": POWER, "target_bias": TARGET_BIAS,
              "pilot_seconds": pilot_timing.wall}
    alpha = sidak_alpha(reference_rgb.shape[0] * reference_rgb.shape[1])
    constant = constant_radiance(reference_rgb, centres_rgb, our_samples**2 * UNIT_ROUNDOFF[base.render.precision])
    fields["constant_image"] = constant
    fields["ztest_alpha"] = alpha
    fields["ztest_required_fraction"] = REQUIRED_FRACTION
    if constant:
        value = reference_rgb[0, 0]
        bound = constant_bound(value, pilot_spp, variant, base.render.precision)
        differing = int(np.count_nonzero(np.any(~(np.abs(pilot_rgb - value) <= bound), axis=-1)))
        fields.update({"spp": int(pilot_spp), "ztest_pass_fraction": None, "min_detectable_bias": None,
                       "negative_control_pass_fraction": None, "negative_control_rejected": None,
                       "constant_pixels_differing": differing, "constant_bound": float(bound.max()),
                       "constant_max_abs_error": float(np.max(np.abs(pilot_rgb - value), initial=0.0)),
                       "statistical_status": "constant, equal" if not differing else "constant, differs",
                       "statistical_passed": not differing, "ztest_render_seconds": 0.0,
                       "ztest_render_compile_seconds": 0.0})
        return fields, {}
    reference_xyz = to_xyz(reference_rgb)
    spp = samples_for_power(pilot_variance, pilot_spp, reference_xyz, alpha, min(MIN_SPP, max_spp), max_spp,
                            AIMED_BIAS)
    loaded = load_direct(base, spp, True, seed, declaration=declaration)
    mean_xyz, variance_xyz, mean_rgb, z_timing = moments(loaded, seed, variant)
    p_value = ztest(mean_xyz, variance_xyz, spp, reference_xyz)
    fraction = pass_fraction(p_value, alpha)
    control = pass_fraction(ztest(mean_xyz, variance_xyz, spp, reference_xyz * NEGATIVE_CONTROL_SCALE), alpha)
    detectable = min_detectable_bias(variance_xyz, spp, reference_xyz, alpha)
    powered = detectable <= TARGET_BIAS
    passed = fraction >= REQUIRED_FRACTION
    fields.update({
        "spp": int(spp), "ztest_pass_fraction": fraction,
        "min_detectable_bias": detectable if np.isfinite(detectable) else None,
        "negative_control_pass_fraction": control,
        "negative_control_rejected": bool(control < REQUIRED_FRACTION) if powered else None,
        "constant_pixels_differing": None, "constant_bound": None, "constant_max_abs_error": None,
        "statistical_status": ("passed" if passed else "failed") if powered else "not tested",
        "statistical_passed": bool(passed) if powered else None,
        "ztest_render_seconds": z_timing.wall, "ztest_render_compile_seconds": z_timing.compile,
    })
    images = {}
    if not passed:
        fail = np.any(p_value <= alpha, axis=-1)
        error_image = 0.02 * mean_rgb
        error_image[fail] = 1.0
        images.update({"ztest_image.exr": mean_rgb, "ztest_reference.exr": reference_rgb,
                       "ztest_error.exr": error_image, "ztest_pvalue.exr": p_value})
    return fields, images


@dataclass(frozen=True)
class Discrepancy:
    """Mitsuba's hits of our pixel-centre rays against ours (:func:`normal_discrepancy`), per pixel.

    ``sphere``: our visible sphere (-1: none); ``mitsuba_sphere``:
    Mitsuba's; ``angle``: the angle (radians) of Mitsuba's normal to ours
    where both see the same sphere (0 elsewhere); ``gap``: there, the
    distance of Mitsuba's hit from ours along the ray (``None``: 0);
    ``hits``: Mitsuba's :class:`validation.mitsuba.trace.Hits` they came from, if any.
    """

    sphere: np.ndarray
    mitsuba_sphere: np.ndarray
    angle: np.ndarray
    gap: np.ndarray | None = None
    hits: object | None = None

    @property
    def agreed(self) -> np.ndarray:
        """Our visible sphere where Mitsuba's is the same, else -1."""
        return np.where(self.mitsuba_sphere == self.sphere, self.sphere, -1)


def deterministic_bound(scene: Scene, variant: str, image: np.ndarray, discrepancy: Discrepancy) -> np.ndarray:
    """Per-pixel, per-channel bound of the pixel-centre error (linear units): the sum of
    :func:`bound_parts`."""
    arithmetic, geometric = bound_parts(scene, variant, image, discrepancy)
    return arithmetic + geometric


def power_change(x: np.ndarray, delta: np.ndarray, k: float) -> np.ndarray:
    """The most ``max(0, x)^k`` can change when ``x`` moves by at most ``delta``: over ``[x - delta, x + delta]``.

    ``f(y) = max(0, y)^k`` is monotone, so the change is ``max(f(x + delta) - f(x), f(x) - f(x - delta))``:
    ``k max(x, 0)^(k-1) delta`` to first order where ``x`` is well above ``delta``, but at most ``delta^k``
    near ``x = 0`` when ``k < 1``, where the slope ``k x^(k-1)`` has no bound (``0^0 = 1``: ``k = 0`` is
    constant and never changes).

    >>> round(float(power_change(np.array(0.5), np.array(1e-3), 2.0)), 9)  # 0.501^2 - 0.25: about 2 x 0.5 delta
    0.001001
    >>> round(float(power_change(np.array(0.0), np.array(1e-6), 0.1)), 4)  # delta^k: no first-order bound
    0.2512
    >>> float(power_change(np.array(0.3), np.array(1e-3), 0.0))
    0.0
    """
    def f(y):
        return np.maximum(y, 0.0) ** k
    return np.maximum(f(x + delta) - f(x), f(x) - f(x - delta))


def normal_spread(scene: Scene, roundoff: Roundoff, marg, discrepancy: Discrepancy,
                  normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel (N, M), how far Mitsuba's unit normal may be from ours (``normal``, (N, M, 3)): ``(a_n, e_n)``,
    0 where they see different spheres or none (:func:`bound_parts`).

    ``a_n``, the angle: the measured one counted up to its bound ``E_n``, plus ``K u (1 + D/r)`` for
    Mitsuba's own camera ray; ``e_n``, the length: our normal's ``| |n| - 1 |`` (the report's ``(P - c)/r``
    is not renormalised: its length is off by the hit's error over ``r``), up to the same bound.
    """
    sphere = discrepancy.agreed
    hit = sphere >= 0
    index = np.where(hit, sphere, 0)
    e_normal = np.nan_to_num(at_sphere(marg.e_normal, index), nan=0.0)
    angle = np.minimum(discrepancy.angle, e_normal)
    position = np.asarray(scene.camera.position, dtype=np.float64)
    distance = np.array([np.linalg.norm(np.asarray(s.center) - position) / s.radius for s in scene.spheres])
    length = np.minimum(np.abs(np.linalg.norm(np.asarray(normal, dtype=np.float64), axis=-1) - 1), e_normal)
    return (np.where(hit, angle + SAFETY_FACTOR * roundoff.storage * (1 + distance[index]), 0.0),
            np.where(hit, length, 0.0))


@dataclass(frozen=True)
class LitCosines:
    """At the pixels of a mask, in world space: ``t`` (distance along the ray), the hit ``point`` (P, 3), and
    ``n_v`` (``n.v``, ``v`` toward the camera), and per light ``cosine`` (``n.l``), ``v_r`` (``v.R``,
    ``R = 2 (n.l) n - l``) and the light's ``distance`` (``inf``: directional), each (P,)."""

    t: np.ndarray
    point: np.ndarray
    n_v: np.ndarray
    cosine: list
    v_r: list
    distance: list


def lit_cosines(scene: Scene, z: np.ndarray, normal: np.ndarray, hit: np.ndarray) -> LitCosines:
    """The shading's cosines of a render's ``z`` and camera-space ``normal`` (output orientation) at ``hit``."""
    rays = primary_rays(scene)
    rotation = world_from_camera_rotation(scene.camera.yaw, scene.camera.pitch, scene.camera.roll)
    n_world = np.asarray(normal, dtype=np.float64)[hit] @ rotation.T
    t = np.asarray(z, dtype=np.float64)[hit] * rays.length[hit]
    view = -rays.direction[hit]
    point = rays.origin + t[:, None] * rays.direction[hit]
    cosines, v_rs, distances = [], [], []
    for light in scene.lights:
        w_light, d = toward_light_rows(light, point)
        cosine = np.einsum("ij,ij->i", n_world, w_light)
        cosines.append(cosine)
        v_rs.append(np.einsum("ij,ij->i", view, 2 * cosine[:, None] * n_world - w_light))
        distances.append(d)
    return LitCosines(t, point, np.einsum("ij,ij->i", n_world, view), cosines, v_rs, distances)


def bound_parts(scene: Scene, variant: str, image: np.ndarray,
                discrepancy: Discrepancy) -> tuple[np.ndarray, np.ndarray]:
    """The two parts of :func:`deterministic_bound`, per pixel and channel: ``(arithmetic, geometric)``.

    Arithmetic: ``K u (1 + k) max(1, |I|)``, ``u`` the unit
    roundoff of Mitsuba's stored values (float32) plus ours; the specular
    power ``(v.R)^k`` multiplies a relative error of ``v.R`` by ``k``.

    Geometry, per light: Mitsuba's normal differs from ours by the angle
    ``a_n`` that the geometry check measures on our rays (``discrepancy``,
    the result of :func:`normal_discrepancy`), counted only up to its
    computed bound ``E_n`` (a larger angle is a wrong normal, not rounding,
    and must not widen the bound: a renderer with a wrong normal fails here),
    plus ``K u (1 + D/r)`` for its own camera ray being a rounding away from
    ours; its length by ``e_n``, our normal's ``| |n| - 1 |`` (both:
    :func:`normal_spread`). The direction toward the light differs by ``a_l = K u`` (its
    rounding), and toward a point light at ``q`` also by the hit point's
    offset over the light's distance: ``a_l = K u (1 + (|q| + |P|)/d) +
    (e_P + E_cam t)/d``, ``e_P`` the measured gap between the two hits along
    the ray, counted up to its bound ``E_t``, and ``E_cam t`` the camera rays'
    angle at the hit's distance (a light near the surface turns fastest).
    So ``n.l`` moves by up to ``a_n + e_n |n.l| + a_l`` and ``v.R = 2 (n.l)(n.v)
    - l.v`` (turning ``n`` by ``a`` turns ``R`` by ``2 a``; scaling it by ``1 -
    e`` scales ``2 (n.l)(n.v)`` by ``(1 - e)^2``) by up to ``2 a_n + 4 e_n
    |n.l| |n.v| + a_l``, to first order; the pixel by up to::

        sum_lights A (lambert power_change(n.l, a_n + e_n |n.l| + a_l, 1)
                      + specular power_change(v.R, 2 a_n + 4 e_n |n.l| |n.v| + a_l, k))

    with ``A`` the sphere's largest albedo times the light's colour and the
    dynamic-range scale (as in :func:`sphere_weights`): :func:`power_change` is the change of
    ``max(0, v.R)^k`` over that range, ``k`` times it where ``v.R`` is well
    above it, but up to ``(2 a_n + a_l)^k`` near ``v.R = 0`` when ``k < 1``.
    """
    K = SAFETY_FACTOR
    u = Roundoff.of(variant, scene.render.precision).storage
    k = scene.camera.specular_exponent if any(any(s.specular) for s in scene.spheres) else 0.0
    arithmetic = K * u * (1 + k) * np.maximum(1.0, np.abs(image))
    sphere = discrepancy.agreed
    gap = np.zeros(sphere.shape) if discrepancy.gap is None else discrepancy.gap
    hit = sphere >= 0
    geometric = np.zeros(image.shape)
    if not hit.any():
        return arithmetic, geometric
    roundoff = Roundoff.of(variant, scene.render.precision)
    rays = primary_rays(scene)
    marg = margins(scene, rays, roundoff)
    index = np.where(hit, sphere, 0)
    # the measured angle and gap count only up to their own computed bounds (the geometry check's E_n, E_t)
    ours = render_ours(scene, ("z", "normal"))
    a_n, e_n = (part[hit] for part in normal_spread(scene, roundoff, marg, discrepancy, ours.normal))
    gap = np.minimum(gap[hit], np.nan_to_num(at_sphere(marg.e_t, index)[hit], nan=0.0))
    lit = lit_cosines(scene, ours.z, ours.normal, hit)
    e_point = gap + camera_ray_bound(scene, roundoff) * lit.t
    lambert = np.array([s.lambert for s in scene.spheres]).reshape(-1, 3)[sphere[hit]]
    specular = np.array([s.specular for s in scene.spheres]).reshape(-1, 3)[sphere[hit]]
    albedo = np.array([[a.peak for a in s.albedo] for s in scene.spheres]).reshape(-1, 3)[sphere[hit]]
    scale = dynamic_range_scale(scene.render, len(scene.lights))
    for light, cosine, v_r, d in zip(scene.lights, lit.cosine, lit.v_r, lit.distance):
        a_l = np.full(lit.t.shape, K * u)
        if light.position is not None:
            reach = np.linalg.norm(light.position) + np.linalg.norm(lit.point, axis=-1)
            a_l = a_l + (K * u * reach + e_point) / d
        length = e_n * np.abs(cosine)  # n scaled by 1 - e scales n.l by it, and 2 (n.l)(n.v) by (1 - e)^2
        spread = (lambert * power_change(cosine, a_n + length + a_l, 1.0)[:, None]
                  + specular * power_change(v_r, 2 * a_n + 4 * length * np.abs(lit.n_v) + a_l, k)[:, None])
        geometric[hit] += albedo * np.asarray(light.rgb) * scale * spread
    return arithmetic, geometric


def mitsuba_hits(scene: Scene):
    """Mitsuba's nearest front-facing hits of our pixel-centre rays of ``scene`` (:func:`trace_front`)."""
    import mitsuba as mi

    rays = primary_rays(scene)
    mi_scene = load_dict(to_mitsuba_dict(scene, attribution.geometry(scene)))
    return trace_front(mi, mi_scene, rays.origin, rays.direction.reshape(-1, 3))


def normal_discrepancy(scene: Scene, mitsuba_side: Scene | None = None, hits=None) -> Discrepancy:
    """Mitsuba's hits of our pixel-centre rays against ours: see :class:`Discrepancy`.

    Mitsuba's normal is that of ``scene.ray_intersect`` on our pixel-centre
    rays (:func:`validation.mitsuba.trace.trace_front`); where Mitsuba hits
    another sphere or none (a silhouette or a tie, which :func:`explain`
    decides by the bound of the hit) the angle is 0.
    ``mitsuba_side``: the scene Mitsuba is given, if not ``scene`` (negative controls);
    ``hits``: its :func:`mitsuba_hits`, if already traced.
    """
    ours = render_ours(scene, ("z", "sphere", "normal"))
    if not scene.spheres:
        return Discrepancy(ours.sphere, ours.sphere, np.zeros(ours.sphere.shape))
    hits = mitsuba_hits(scene if mitsuba_side is None else mitsuba_side) if hits is None else hits
    n, m = ours.sphere.shape
    mitsuba_sphere = hits.index.reshape(n, m)
    same = mitsuba_sphere == ours.sphere
    rotation = world_from_camera_rotation(scene.camera.yaw, scene.camera.pitch, scene.camera.roll)
    theirs = hits.normal.reshape(n, m, 3)
    mine = ours.normal @ rotation.T
    cosine = np.clip(np.einsum("ijk,ijk->ij", theirs, mine), -1.0, 1.0)
    sine = np.linalg.norm(np.cross(theirs, mine), axis=-1)
    angle = np.where(same & (ours.sphere >= 0), np.arctan2(sine, cosine), 0.0)
    rays = primary_rays(scene)
    with np.errstate(invalid="ignore"):  # inf - inf where neither hits
        gap = np.where(same & (ours.sphere >= 0), np.abs(hits.distance.reshape(n, m) - ours.z * rays.length), 0.0)
    return Discrepancy(ours.sphere, mitsuba_sphere, angle, gap, hits)


def sphere_weights(scene: Scene, lights=None) -> np.ndarray:
    """Per sphere and channel, the most its lit terms can add: ``max albedo (lambert + specular) sum L``, scaled.

    ``lights``: the lights summed (default: all of the scene's); the scale is the scene's.
    """
    scale = dynamic_range_scale(scene.render, len(scene.lights))
    lights = scene.lights if lights is None else lights
    light = np.sum([l.rgb for l in lights], axis=0) if lights else np.zeros(3)
    weights = []
    for sphere in scene.spheres:
        albedo = np.array([a.peak for a in sphere.albedo])
        weights.append(albedo * (np.asarray(sphere.lambert) + np.asarray(sphere.specular)) * light * scale)
    return np.array(weights).reshape(-1, 3)


#: Why a pixel beyond the bound is explained, by code (0: within the bound, -1: unexplained).
CAUSES = {1: "silhouette", 2: "shadow_boundary", 3: "grazing", 4: "stripe_edge"}
#: Colours of the classes image: silhouette (blue), shadow boundary (yellow), grazing (orange), unexplained (red).
_CAUSE_COLOURS = {1: (0.2, 0.4, 1.0), 2: (1.0, 1.0, 0.2), 3: (1.0, 0.6, 0.1), 4: (0.6, 0.2, 1.0),
                  -1: (1.0, 0.0, 0.0)}
#: Shadow-boundary pixels whose numbers the record lists, largest error first.
LISTED_PIXELS = 8


@dataclass(frozen=True)
class Explanation:
    """Per pixel the code of :data:`CAUSES` (0 within the bound, -1 unexplained), and the shadow-boundary
    pixels' numbers (:data:`LISTED_PIXELS` of them, largest error first)."""

    codes: np.ndarray
    shadow_pixels: list


def explain(scene: Scene, variant: str, error: np.ndarray, bound: np.ndarray,
            discrepancy: Discrepancy, offset: bool = True) -> Explanation:
    """Each pixel beyond ``bound``, explained only where the quantity deciding it is within its bound.

    In order, for a pixel whose error exceeds ``bound`` in some channel:

    1. **silhouette**: the visible surface itself may differ, some sphere's
       primary-hit discriminant being within its bound ``E_disc`` in front of
       the visible surface, or two spheres' ``t`` within ``E_t`` of each
       other, or some sphere's closer root within ``E_t`` of where Mitsuba's
       camera ray starts, on its near clip (a camera on a surface:
       :meth:`validation.bounds.Margins.ambiguous`), or our hit within its
       ``E_t`` of a stretch Mitsuba's trace of our rays stepped over past
       another sphere's back face, where it is its sphere's closer root
       (:meth:`validation.bounds.Margins.far_wall_tie`; the
       ``all_lights`` integrator steps by the same rule on Mitsuba's camera
       rays);
    2. **shadow_boundary**: on our visible sphere, for some lights the
       shadow segment's verdict is within its bound: a blocker's ``|l| - r``
       within Mitsuba's origin offset ``mag`` plus rounding, or its root
       ``t0`` within that (and ``ShadowEpsilon``) of either end
       (:func:`validation.bounds.segment_margins`), and the error is at most
       the bound plus those lights' whole terms (:func:`sphere_weights`);
    3. **grazing**: as 2, where the light is at the sphere's own terminator
       instead: ``|n.l| < sqrt(2 E_t / r) + E_n`` (a specular term is
       not zero there, and either side's ``n.l`` may have the other sign).
    4. **stripe_edge**: a striped channel's band is decided within the
       normal's bound: ``b = (n.axis + 1)/2 count`` within ``count/2 (a_n +
       e_n + K u)`` of a band edge (:func:`normal_spread`, and the rounding
       of ``n.axis``), so Mitsuba's texture may take the other
       value, and the error is at most the bound plus ``|high - low|`` times
       the most the channel's albedo multiplies (ambient plus every light's
       ``lambert + specular``, scaled).

    Rules 2 to 4 take Mitsuba's visible point to be ours, so they explain
    only a pixel whose hit is its sphere's closer root within ``E_t``
    (:meth:`validation.bounds.Margins.closer_root`; the report's always is):
    a far wall of a sphere that coincides with another lies on that sphere's
    surface, where every shadow segment may flip. Any other pixel beyond the
    bound is unexplained (-1). ``offset = False``
    leaves Mitsuba's shadow-ray origin offset out of the bound (a control).
    """
    beyond = np.any(error > bound, axis=-1)
    codes = np.where(beyond, -1, 0)
    shadow_pixels = []
    if not beyond.any() or not scene.spheres:
        return Explanation(codes, shadow_pixels)
    roundoff = Roundoff.of(variant, scene.render.precision)
    rays = primary_rays(scene)
    marg = margins(scene, rays, roundoff)
    ours = render_ours(scene, ("z", "sphere", "normal"))
    hit = ours.sphere >= 0
    index = np.where(hit, ours.sphere, 0)
    t_visible = np.where(hit, ours.z * rays.length, np.inf)
    start = NEAR_CLIP * scene_extent(scene) * rays.length  # Mitsuba's camera rays start on its near clip
    ambiguous = marg.ambiguous(ours.sphere, t_visible, start)
    if discrepancy.hits is not None:  # our hit within its E_t of a stretch Mitsuba stepped over past a back face
        ambiguous |= marg.far_wall_tie(discrepancy.hits, ours.sphere, t_visible)
    codes[beyond & ambiguous] = 1

    todo = beyond & ~ambiguous & marg.closer_root(ours.sphere, t_visible)
    if not todo.any():
        return Explanation(codes, shadow_pixels)
    rows, cols = np.nonzero(todo)
    which = ours.sphere[rows, cols]
    rotation = world_from_camera_rotation(scene.camera.yaw, scene.camera.pitch, scene.camera.roll)
    normal = ours.normal[rows, cols] @ rotation.T
    point = rays.origin + (t_visible[rows, cols])[:, None] * rays.direction[rows, cols]
    e_t, e_n = at_sphere(marg.e_t, index)[rows, cols], at_sphere(marg.e_normal, index)[rows, cols]
    radius = np.array([s.radius for s in scene.spheres])[which]
    limit = np.sqrt(2 * np.where(np.isnan(e_t), np.inf, e_t) / radius) + e_n
    allowance = np.zeros((rows.size, 3))
    segment_flip = np.zeros(rows.size, dtype=bool)
    evidence = [[] for _ in range(rows.size)]
    for k, light in enumerate(scene.lights):
        w_light, distance = toward_light_rows(light, point)
        at_terminator = np.abs(np.einsum("ij,ij->i", normal, w_light)) < limit
        flips = np.zeros(rows.size, dtype=bool)
        for j, blocker in enumerate(scene.spheres):
            seg = segment_margins(point, w_light, distance, blocker.center, blocker.radius, e_t, roundoff,
                                  light.position, offset)
            mine = seg.flippable & (which != j)
            flips |= mine
            for p in np.flatnonzero(mine):
                evidence[p].append({"light": k, "blocker": j, "l_minus_r": float(seg.l_minus_r[p]),
                                    "mag": float(seg.mag[p]), "tolerance": float(seg.tolerance[p]),
                                    "t0": float(seg.t0[p]), "distance": _finite(seg.distance[p])})
        segment_flip |= flips
        allowance += (flips | at_terminator)[:, None] * sphere_weights(scene, (light,))[which]
    stripe_flip = np.zeros(rows.size, dtype=bool)
    a_n, e_len = (part[rows, cols] for part in normal_spread(scene, roundoff, marg, discrepancy, ours.normal))
    scale = dynamic_range_scale(scene.render, len(scene.lights))
    light = np.sum([l.rgb for l in scene.lights], axis=0) if scene.lights else np.zeros(3)
    for c in range(3):
        for k, sphere in enumerate(scene.spheres):
            pattern = sphere.albedo[c]
            if not hasattr(pattern, "axis") or pattern.low == pattern.high:
                continue
            mine = which == k
            band = (normal[mine] @ np.asarray(pattern.axis, dtype=np.float64) + 1) / 2 * pattern.count
            reach = pattern.count / 2 * (a_n[mine] + e_len[mine] + SAFETY_FACTOR * roundoff.storage)
            edge = np.clip(np.rint(band), 0, pattern.count - 1)  # the nearest edge a flip can cross
            flip = np.abs(band - edge) <= reach
            stripe_flip[np.flatnonzero(mine)[flip]] = True
            most = (abs(pattern.high - pattern.low) * pattern.scale * scale
                    * (sphere.ambient[c] + light[c] * (sphere.lambert[c] + sphere.specular[c])))
            allowance[np.flatnonzero(mine)[flip], c] += most
    covered = np.all(error[rows, cols] <= bound[rows, cols] + allowance, axis=-1) & allowance.any(axis=-1)
    codes[rows[covered], cols[covered]] = np.where(segment_flip[covered], 2, np.where(stripe_flip[covered], 4, 3))
    order = np.argsort(-error[rows, cols].max(axis=-1))
    for p in order:
        if covered[p] and segment_flip[p] and len(shadow_pixels) < LISTED_PIXELS:
            shadow_pixels.append({"pixel": [int(rows[p]), int(cols[p])], "error": float(error[rows[p], cols[p]].max()),
                                  "segments": evidence[p]})
    return Explanation(codes, shadow_pixels)


def _finite(value: float) -> float | None:
    """``value``, or ``None`` where it is infinite (JSON has no infinity: a directional light's distance)."""
    return float(value) if np.isfinite(value) else None


@dataclass(frozen=True)
class CentreComparison:
    """Comparison 1 on one scene: Mitsuba's pixel-centre image, the error, its bound and each pixel's cause."""

    theirs: np.ndarray
    error: np.ndarray
    bound: np.ndarray
    discrepancy: Discrepancy
    explanation: Explanation


def compare_centres(scene: Scene, variant: str, ours: np.ndarray, theirs: np.ndarray | None = None,
                    mitsuba_side: Scene | None = None, hits=None) -> CentreComparison:
    """Mitsuba's every-light image at pixel centres against ``ours``, each pixel beyond the bound explained or not.

    ``scene`` is the comparable scene (:func:`comparable`) and ``ours`` its
    image; ``theirs`` Mitsuba's image (:func:`validation.mitsuba.render.render_centres`,
    rendered here if not given); ``mitsuba_side``, if given, is what Mitsuba
    renders instead (negative controls: a blocker moved by a pixel must leave
    pixels unexplained); ``hits``, if given, Mitsuba's :func:`mitsuba_hits` of it.
    """
    if theirs is None:
        theirs = render_centres(scene if mitsuba_side is None else mitsuba_side)
    error = np.abs(theirs - ours)
    discrepancy = normal_discrepancy(scene, mitsuba_side, hits)
    bound = deterministic_bound(scene, variant, ours, discrepancy)
    return CentreComparison(theirs, error, bound, discrepancy, explain(scene, variant, error, bound, discrepancy))


# --- mutants ----------------------------------------------------------------------------------------


def mutant_cells(base: Scene, variant: str, ours: np.ndarray, theirs: np.ndarray, mutants=MUTANTS) -> dict:
    """Comparison 1 of each mutant of the reference (:mod:`validation.mutants`) against Mitsuba's image ``theirs``.

    Mitsuba's side is ``base`` unchanged; our render is the mutant's. A mutant
    that changes no pixel of ``ours`` is not compared (it cannot be rejected);
    one that leaves a pixel unexplained is rejected.
    """
    cells = {}
    hits = mitsuba_hits(base) if mutants and base.spheres else None
    for mutant in mutants:
        mine_scene = our_scene(mutant, base)
        with mutated(mutant):
            mine = render(mine_scene, outputs=("image",)).image
            changed = int(np.count_nonzero(np.any(mine != ours, axis=-1))) if mine.shape == ours.shape else ours.size
            rejected = False
            if changed:
                compared = compare_centres(mine_scene, variant, mine, theirs, mitsuba_side=base, hits=hits)
                rejected = bool(np.any(compared.explanation.codes < 0))
        cells[mutant.name] = cell(changed, rejected)
    return cells


# --- one scene -----------------------------------------------------------------------------------


#: One scene's record in ``raycast validate shading --json`` (an object keyed by scene name).
SCHEMA = Schema("one scene of raycast validate shading --json", RUN_FIELDS + (
    Field("expressible", FLAG, "whether Mitsuba can render the scene as the report does (here: true)"),
    Field("pixels", NUMBER, "pixels compared, N M"),
    Field("shadows_compared", TEXT, "comparison 1: the scene's own shadow setting, on or off"),
    Field("ztest_shadows", TEXT, "comparison 2: the shadows compared, the scene's own or forced on (and why)"),
    Field("shadow_pixels_changed", NUMBER, "pixels that forcing shadows on changes in our pixel-centre render "
          "(0: the scene's own shadows compared)"),
    Field("attribution", OBJECT, "per comparison (pixel centres, z-test), per component, the parts that computed "
          "it: Mitsuba's or ours (validation.attribution)"),
    Field("deterministic_max_abs_error", NUMBER, "comparison 1: largest absolute error, linear units"),
    Field("deterministic_mean_abs_error", NUMBER, "comparison 1: mean absolute error"),
    Field("deterministic_max_abs_error_per_channel", LIST, "comparison 1: largest absolute error per channel, RGB"),
    Field("deterministic_mean_abs_error_per_channel", LIST, "comparison 1: mean absolute error per channel, RGB"),
    Field("deterministic_max_abs_error_inner", NUMBER,
          "comparison 1: largest error away from the explained pixels (those within the bound, and any unexplained)"),
    Field("worst_error_to_bound", NUMBER, "comparison 1: the largest error over its bound (deterministic_bound), "
          "per channel, over the pixels within it: how much of the bound the error uses (at most 1)"),
    Field("pixels_beyond_bound", NUMBER, "comparison 1: pixels whose error exceeds deterministic_bound"),
    Field("visible_surface_disagreements", NUMBER, "comparison 1: pixels where Mitsuba sees another sphere, or none"),
    Field("explained_silhouette", NUMBER, "comparison 1: of them, the visible surface within its hit bound (explain)"),
    Field("explained_shadow_boundary", NUMBER, "comparison 1: of them, a shadow segment within its bound (explain)"),
    Field("explained_grazing", NUMBER, "comparison 1: of them, a light at the sphere's terminator within its bound"),
    Field("explained_stripe_edge", NUMBER, "comparison 1: of them, a stripe band edge within the normal's bound"),
    Field("unexplained_pixels", NUMBER, "comparison 1: of them, none of these"),
    Field("shadow_boundary_pixels", LIST, "comparison 1: the largest-error shadow_boundary pixels: {pixel [row, col], "
          "error, segments: [{light, blocker, l_minus_r, mag, tolerance, t0, distance (null: directional)}]}"),
    Field("statistical_integrator", TEXT, "comparison 2: the integrator inside moment (direct or all_lights)"),
    Field("statistical_note", TEXT, "comparison 2: why it is not direct, or empty"),
    Field("our_samples", NUMBER, "comparison 2: our samples S (S x S per pixel)"),
    Field("pilot_spp", NUMBER, "comparison 2: samples per pixel of the pilot render whose variance chooses spp"),
    Field("pilot_seconds", NUMBER, "comparison 2: seconds of the pilot render"),
    Field("spp", NUMBER, "comparison 2: Mitsuba's samples per pixel, chosen from the pilot (the pilot's: constant image)"),
    Field("constant_image", FLAG, "comparison 2: our image is constant (its pixel averages and pixel centres all one "
          "value), compared pixel by pixel within constant_bound, with no Z-test"),
    Field("constant_pixels_differing", NUMBER, "comparison 2, constant image: pixels of Mitsuba's mean farther from "
          "it than constant_bound"),
    Field("constant_bound", NUMBER, "comparison 2, constant image: K u (1 + spp) |value| (constant_bound), its "
          "largest channel; null: not a constant image"),
    Field("constant_max_abs_error", NUMBER, "comparison 2, constant image: the largest |Mitsuba's mean - value|"),
    Field("ztest_alpha", NUMBER, "comparison 2: per-pixel significance after Sidak's correction"),
    Field("ztest_pass_fraction", NUMBER, "comparison 2: share of pixels passing the Z-test (null: not run)"),
    Field("ztest_required_fraction", NUMBER, "comparison 2: the share required to pass"),
    Field("ztest_power", NUMBER, "comparison 2: the power at which min_detectable_bias is stated"),
    Field("target_bias", NUMBER, "comparison 2: the relative bias the check must see (min_detectable_bias at most this)"),
    Field("min_detectable_bias", NUMBER, "comparison 2: smallest relative bias of ours the Z-test rejects at ztest_power, "
          "from the per-pixel variances, the Sidak threshold and the pass rule (validation.ztest.min_detectable_bias)"),
    Field("negative_control_pass_fraction", NUMBER, "share of pixels passing with ours x 1.02"),
    Field("negative_control_rejected", FLAG, "whether ours x 1.02 fails the Z-test; null: not tested"),
    Field("statistical_status", TEXT, "passed, failed, not tested (min_detectable_bias above target_bias), "
          "or constant, equal / constant, differs"),
    Field("statistical_passed", FLAG, "comparison 2's verdict; null: not tested"),
    Field("delta_e2000_mean", NUMBER, "comparison 1: mean CIEDE2000 of the images clipped to [0, 1]"),
    Field("flip_mean", NUMBER, "comparison 1: mean LDR-FLIP of the images clipped to [0, 1]"),
    Field("centres_seconds", NUMBER, "seconds of Mitsuba's pixel-centre render (synchronised)"),
    Field("centres_compile_seconds", NUMBER, "of them, JIT compile"),
    Field("ztest_render_seconds", NUMBER, "seconds of Mitsuba's jittered render at spp"),
    Field("ztest_render_compile_seconds", NUMBER, "of them, JIT compile"),
    Field("mutants", OBJECT, "comparison 1 on each mutant of the reference (validation.mutants): {name: "
          "{changed_pixels: pixels of our image it changes, rejected: it leaves a pixel unexplained}}"),
    Field("passed", FLAG, "no unexplained pixel and comparison 2 passed; null: comparison 2 not tested"),
    Field("seconds", NUMBER, "seconds of the whole scene's check"),
))
#: The record of a scene Mitsuba cannot express (:func:`inexpressible`), in place of :data:`SCHEMA`.
NOT_EXPRESSIBLE_SCHEMA = Schema("one scene of raycast validate shading --json that Mitsuba cannot express",
                                RUN_FIELDS + (
    Field("expressible", FLAG, "false"),
    Field("why_not", TEXT, "why Mitsuba cannot render the scene as the report does"),
    Field("passed", FLAG, "null: not compared"),
    Field("seconds", NUMBER, "seconds spent finding that out"),
))


@dataclass(frozen=True)
class ShadingCheck:
    """The outcome of one scene: the JSON summary and the images to write (name -> array)."""

    summary: dict
    images: dict
    pictures: Pictures | None = None  # ours, Mitsuba's and their difference, for every report (report_pictures)


def check_scene(scene: Scene, variant: str, reason: str = "", *, max_spp: int = MAX_SPP,
                pilot_spp: int = PILOT_SPP, our_samples: int = OUR_SAMPLES, seed: int = 0,
                mutants=MUTANTS) -> ShadingCheck:
    """Both comparisons on ``scene`` (the variant must be set), and comparison 1 on each of ``mutants``
    (:func:`mutant_cells`); see the module docstring."""
    start = time.perf_counter()
    why_not = inexpressible(scene)
    if why_not:
        return ShadingCheck(NOT_EXPRESSIBLE_SCHEMA.check({
            "variant": variant, "variant_reason": reason, "libllvm": loaded_libllvm(), "expressible": False,
            "why_not": why_not, "passed": None, "seconds": time.perf_counter() - start}), {})
    centres_declaration, z_declaration = attribution.pixel_centres(scene), attribution.ztest(scene)
    forced = forces_shadows(z_declaration)
    base, z_base = comparable(scene), comparable(scene, 1, forced)
    ours = z_centres = render_ours(base, ("image",)).image  # z_centres: the z-test scene's, at pixel centres
    if forced and not scene.render.shadows:
        z_centres = render_ours(z_base, ("image",)).image
        shadows_changed = int(np.count_nonzero(np.any(z_centres != ours, axis=-1)))
    else:
        shadows_changed = 0  # the scene's own shadows are compared

    # 1. deterministic, at pixel centres
    theirs, centre_timing = timed(variant, render_centres, base)
    centres = compare_centres(base, variant, ours, theirs)
    error, codes = centres.error, centres.explanation.codes
    inner = ~np.isin(codes, list(CAUSES))

    # 2. statistical, over whole pixels
    reference_rgb = render(comparable(scene, our_samples, forced), outputs=("image",)).image
    statistical, z_images = statistical_check(z_base, reference_rgb, variant, max_spp=max_spp, pilot_spp=pilot_spp,
                                              seed=seed, declaration=z_declaration, centres_rgb=z_centres,
                                              our_samples=our_samples)
    delta_e, flip_mean = perceptual(ours, theirs)
    mutant_results = mutant_cells(base, variant, ours, theirs, mutants)

    summary = {
        "variant": variant,
        "variant_reason": reason,
        "libllvm": loaded_libllvm(),
        "expressible": True,
        "pixels": int(ours.shape[0] * ours.shape[1]),
        "shadows_compared": "on" if base.render.shadows else "off",
        "ztest_shadows": z_declaration.shadows if forced else ("on" if scene.render.shadows else "off"),
        "shadow_pixels_changed": shadows_changed,
        "attribution": {d.check: {k: [str(p) for p in v] for k, v in attribution.uses(d, scene).items()}
                        for d in (centres_declaration, z_declaration)},
        "deterministic_max_abs_error": float(error.max(initial=0.0)),
        "deterministic_mean_abs_error": float(error.mean()),
        "deterministic_max_abs_error_per_channel": [float(v) for v in error.reshape(-1, 3).max(axis=0)],
        "deterministic_mean_abs_error_per_channel": [float(v) for v in error.reshape(-1, 3).mean(axis=0)],
        "deterministic_max_abs_error_inner": float(error[inner].max(initial=0.0)),
        "worst_error_to_bound": float(np.max(error[codes == 0] / centres.bound[codes == 0], initial=0.0)),
        "pixels_beyond_bound": int(np.count_nonzero(codes)),
        "visible_surface_disagreements": int(np.count_nonzero(centres.discrepancy.mitsuba_sphere != centres.discrepancy.sphere)),
        **{f"explained_{name}": int(np.count_nonzero(codes == code)) for code, name in CAUSES.items()},
        "unexplained_pixels": int(np.count_nonzero(codes < 0)),
        "shadow_boundary_pixels": centres.explanation.shadow_pixels,
        "our_samples": int(our_samples),
        **statistical,
        "delta_e2000_mean": delta_e,
        "flip_mean": flip_mean,
        "centres_seconds": centre_timing.wall,
        "centres_compile_seconds": centre_timing.compile,
        "mutants": mutant_results,
    }
    deterministic = summary["unexplained_pixels"] == 0
    summary["passed"] = None if deterministic and statistical["statistical_passed"] is None else bool(
        deterministic and statistical["statistical_passed"])
    summary["seconds"] = time.perf_counter() - start
    SCHEMA.check(summary)
    images = {}
    if summary["unexplained_pixels"]:
        images["deterministic_error.exr"] = error
        classes = np.zeros(error.shape)
        for code, colour in _CAUSE_COLOURS.items():
            classes[codes == code] = colour
        images["deterministic_classes.png"] = classes
    images.update(z_images)
    return ShadingCheck(summary, images, Pictures(ours, theirs, error.max(axis=-1), codes, CAUSES,
                                                  "absolute error, largest channel", "pixel centres"))


# --- the command ---------------------------------------------------------------------------------


def _row(name: str, s: dict) -> str:
    if not s["expressible"]:
        return f"| {name} | — | — | — | — | — | — | — | — | — | not expressible: {s['why_not']} |"
    return (f"| {name} | {s['deterministic_max_abs_error']:.2e} ({s['worst_error_to_bound']:.2g}) | "
            f"{s['deterministic_mean_abs_error']:.2e} | "
            f"{s['pixels_beyond_bound']} ({s['explained_silhouette']} silhouette, {s['explained_shadow_boundary']} "
            f"shadow, {s['explained_grazing']} grazing) | {s['unexplained_pixels']} | {s['spp']} | "
            f"{_statistical_text(s)} | {_bias_text(s)} | {_control_word(s['negative_control_rejected'])} | "
            f"{s['delta_e2000_mean']:.2e} | {s['flip_mean']:.2e} | "
            f"{verdict_text(s).replace('FAIL', '**FAIL**', 1) if s['passed'] is False else verdict_text(s)} |")


def verdict_text(s: dict) -> str:
    """A scene's verdict and, where the z-test could not use Mitsuba's ``direct``, which integrator it used and
    why, as a fact of the comparison, not a condition on the verdict.

    >>> verdict_text({"passed": True, "statistical_integrator": "all_lights",
    ...               "statistical_note": "direct would let ambient emission light the other spheres"})
    'pass; the z-test ran all_lights, as direct would let ambient emission light the other spheres'
    >>> verdict_text({"passed": None, "statistical_integrator": "direct", "statistical_note": ""})
    'NOT TESTED'
    """
    verdict = {True: "pass", False: "FAIL", None: "NOT TESTED"}[s["passed"]]
    if not s["statistical_note"]:
        return verdict
    return f"{verdict}; the z-test ran {s['statistical_integrator']}, as {s['statistical_note']}"


def _statistical_text(s: dict) -> str:
    if s["constant_image"]:
        return (f"constant image: {s['constant_pixels_differing']} pixels differ (error {s['constant_max_abs_error']:.1e}, "
                f"bound {s['constant_bound']:.1e})")
    return f"{s['ztest_pass_fraction']:.4f} / {s['ztest_required_fraction']} ({s['statistical_status']})"


def _bias_text(s: dict) -> str:
    if s["constant_image"]:
        return "within its bound, pixel by pixel"
    target = f" (target {100 * s['target_bias']:g} %)"
    return ("none" if s["min_detectable_bias"] is None else f"{100 * s['min_detectable_bias']:.2f} %") + target


def _control_word(rejected) -> str:
    return {True: "rejected", False: "**accepted**", None: "not tested"}[rejected]


def write_markdown(folder: Path, results: dict[str, ShadingCheck], variant: str, reason: str, max_spp: int,
                   untested: dict | None = None) -> None:
    """The Markdown report and, for failing scenes, their images, written atomically; ``untested``: the records
    of the scenes not compared (:func:`validation.runner.outside_mitsuba`), listed with why."""
    untested = untested or {}
    lines = [
        "# Shading validation against Mitsuba 3", "",
        f"Variant: `{variant}` ({reason}; {describe_libllvm(loaded_libllvm())}). Statistical check: a pilot of "
        f"{PILOT_SPP} jittered samples per pixel chooses Mitsuba's samples (at most {max_spp}) for the Z-test to see "
        f"a {100 * AIMED_BIAS:g} % bias at power {POWER}; {OUR_SAMPLES} x {OUR_SAMPLES} samples in ours; Z-test at "
        f"significance {SIGNIFICANCE} (Sidak-corrected), pass when at least {REQUIRED_FRACTION} of the pixels pass; "
        f"negative control: ours x {NEGATIVE_CONTROL_SCALE}; a constant image is compared pixel by pixel within "
        "its rounding bound (`constant_bound`). Beside each largest error, in brackets, the most of its bound an "
        "error within it uses.",
        "Who computes what: `validation/attribution.py` (the table of docs/validation.md and of the paper). Lambert-only spheres "
        "use Mitsuba's `diffuse` BSDF; spheres with a specular term our BSDF `validation/mitsuba/phong_bsdf.py`, which "
        "contains the report's formula; pixel centres are rendered by our `validation/mitsuba/all_lights.py`. Compared "
        "without post steps, with each scene's own shadows except where the z-test uses Mitsuba's `direct` "
        "(shadows on; chosen only where that changes no pixel). A pixel beyond the bound is explained only by a "
        "quantity within its own bound (`validation/shading.py: explain`).", "",
        "| scene | max abs error (most of its bound used) | mean abs error | beyond bound (explained) | unexplained "
        "| spp | Z-test pass / "
        "required | min detectable bias | ours x 1.02 | mean ΔE2000 | mean FLIP | result |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, check in results.items():
        lines.append(_row(name, check.summary))
        for image_name, image in check.images.items():
            path = folder / f"{name}_{image_name}"
            folder.mkdir(parents=True, exist_ok=True)
            (write_png if image_name.endswith(".png") else write_exr)(path, image)
            lines.append(f"|  | `{path.name}` |  |  |  |  |  |  |  |  |  |  |")
    for name, record in untested.items():
        lines.append(f"| {name} | — | — | — | — | — | — | — | — | — | — | NOT TESTED: {record['not_tested']} |")
    lines += ["", "## Mutants of the reference", "",
              "Each mutant (`validation/mutants.py`) is a one-line bug swapped into the reference, or one channel's "
              "Lambert weight changed in the scene it renders; Mitsuba's side is unchanged. Comparison 1 rejects it "
              "(✗) where it leaves a pixel unexplained; · : it changes no pixel of our image. A mutant that changes "
              f"no pixel of any scene is {NOT_SEEN} here, unless it is declared equivalent.", "",
              *matrix_markdown({name: check.summary for name, check in results.items() if check.summary["expressible"]})]
    write_text(folder / "shading.md", "\n".join(lines) + "\n")
    write_index(folder, "shading", results, _describe, untested)


def _describe(name: str, s: dict) -> str:
    if not s["expressible"]:
        return f"{name}: not expressible in Mitsuba: {s['why_not']}"
    verdict = {True: "pass", False: "FAIL", None: "NOT TESTED"}[s["passed"]]
    return (f"{name}: {verdict} (max abs error {s['deterministic_max_abs_error']:.1e}, within the bound at most "
            f"{s['worst_error_to_bound']:.2g} of it, {s['unexplained_pixels']} unexplained; {_statistical_text(s)} at "
            f"{s['spp']} spp, "
            f"min detectable bias {_bias_text(s)}; {rejected_text(s['mutants'])}; {s['seconds']:.1f} s)"
            + (f"; {why}" if (why := explained_text({c: s[f"explained_{c}"] for c in CAUSES.values()})) else ""))


def main(args) -> int:
    """``raycast validate shading SCENE... [--variant V] [--spp MAX] [--report DIR] [--json FILE]``."""

    def check(scene, variant, reason):
        return check_scene(scene, variant, reason, max_spp=args.spp)

    def report(folder, results, variant, reason, untested):
        write_markdown(folder, results, variant, reason, args.spp, untested)

    return run_checks(args, check, _describe, report)
