"""Measure one case, for one ``numerics`` mode and one precision, against the exact answer.

The render (:func:`reference.render`, ``footprint_culling=False`` so every
pixel runs the mode's own hit) gives ``z``, the normal and the image at
every pixel centre; the fan's rays go through the mode's hit function
directly. Each is compared with :mod:`validation.stability.exact` on the same
stored inputs:

- **silhouette band**: a ray is in the band when its exact impact distance
  ``|l|`` is within ``BAND * u * (|centre| + r)`` of ``r`` (``u`` the unit
  roundoff of the precision): rounding the inputs alone moves the ray by that
  much, so no method owes a verdict there;
- **wrong verdicts**: hit/miss different from the exact verdict, outside the band;
- **relative z error**, **normal angle** and **shading error** over the rays
  outside the band that both hit; ``|z - z*|/z*`` (``|z|/r`` where ``z* = 0``),
  the angle between normals in degrees, and per channel
  ``|I - I*| / max I*`` (the error relative to the image's exact peak, so that
  a dark pixel's relative error does not stand for the image);
- **non-finite outputs**: NaN or ``-inf`` in ``z``, non-finite normals at
  hits, non-finite image values (``+inf`` in ``z`` means "no hit").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from reference import Sphere, render
from reference.camera import ray_slopes
from reference.numerics import numerics_for
from reference.post import flip
from reference.equations.hit import hit_report, hit_stable

from ..bounds import UNIT_ROUNDOFF
from .cases import Case, fan_rays
from .exact import ExactHit, angle_degrees, exact_hit, exact_radiance, relative_error, stored

#: The silhouette band's half-width, in units of ``u (|centre| + r)``.
BAND = 16


@dataclass(frozen=True)
class Truth:
    """The exact answers of one case in one precision: per pixel (render orientation) and per fan ray."""

    pixels: list[list[ExactHit]] | None
    radiance: list[list[tuple[float, ...] | None]] | None
    peak: float
    fan: list[ExactHit] | None


@dataclass(frozen=True)
class RayErrors:
    """Per ray outside the band that both hit: relative z error, normal angle (degrees),
    their condition numbers, and ``|centre|/r``; per pixel and channel of the image,
    the shading error and the normal's condition number there."""

    z: np.ndarray
    angle: np.ndarray
    condition: np.ndarray
    normal_condition: np.ndarray
    distance_over_radius: np.ndarray
    shading: np.ndarray
    shading_normal_condition: np.ndarray


def exact_truth(case: Case, precision: str) -> Truth | None:
    """The exact answers of ``case`` with its inputs stored in ``precision`` (``None`` if it has none)."""
    if not case.exact:
        return None
    dtype = np.dtype(precision)
    scene = case.scene
    (A, B, C), r = _stored_sphere(scene.spheres[0], dtype)
    sx, sy = ray_slopes(scene.camera, 1, dtype)
    sphere = scene.spheres[0]
    weights = [tuple(stored(dtype.type(w[ch])) for ch in range(3))
               for w in (sphere.ambient, sphere.lambert, sphere.specular, sphere.albedo)]
    lights = [(tuple(stored(dtype.type(x)) for x in light.direction), tuple(stored(dtype.type(v)) for v in light.rgb))
              for light in scene.lights]
    k = stored(dtype.type(scene.camera.specular_exponent))
    scale = stored(dtype.type(1.0 / max(1, len(scene.lights))))
    pixels, radiance, peak = [], [], 0.0
    for x in sx:
        row_hits, row_radiance = [], []
        for y in sy:
            hit = exact_hit(stored(x), stored(y), A, B, C, r)
            row_hits.append(hit)
            value = None
            if hit.hit:
                value = tuple(float(exact_radiance(
                    hit, stored(x), stored(y), weights[0][ch], weights[1][ch], weights[2][ch],
                    [(d, L[ch]) for d, L in lights], k, weights[3][ch], scale)) for ch in range(3))
                peak = max(peak, *value)
            row_radiance.append(value)
        pixels.append(row_hits)
        radiance.append(row_radiance)
    fan = None
    if case.fan is not None:
        fx, fy = (v.astype(dtype) for v in case.fan)
        fan = [exact_hit(stored(x), stored(y), A, B, C, r) for x, y in zip(fx, fy)]
    return Truth(pixels, radiance, peak, fan)


def measure(case: Case, numerics: str, precision: str, truth: Truth | None) -> tuple[dict, RayErrors]:
    """One row of the table (see :mod:`validation.stability`) and the per-ray errors behind it."""
    dtype = np.dtype(precision)
    scene = replace(case.scene, render=replace(case.scene.render, numerics=numerics, precision=precision))
    start = time.perf_counter()
    with np.errstate(all="ignore"):  # the report mode's overflows are what is measured
        result = render(scene, footprint_culling=False, progress=False)
        fan_z = fan_normal = None
        if case.fan is not None:
            fx, fy = (v.astype(dtype) for v in case.fan)
            (A, B, C), r = scene.spheres[0].center, scene.spheres[0].radius
            fan_z = numerics_for(numerics).hit(fx, fy, A, B, C, r)
            fan_normal = fan_normals(fx, fy, fan_z, scene.spheres[0], numerics)
    seconds = time.perf_counter() - start

    z, normal, image = (flip(a) for a in (result.z, result.normal, result.image))
    nonfinite = _nonfinite(z, normal, image) + (0 if fan_z is None else _nonfinite(fan_z, fan_normal))
    row = {"case": case.name, "reason": case.reason, "numerics": numerics, "precision": precision,
           "max_rel_z_error": None, "wrong_verdicts": None, "max_normal_angle_deg": None,
           "max_shading_rel_error": None, "nonfinite_outputs": int(nonfinite), "seconds": round(seconds, 4)}
    empty = np.array([])
    errors = RayErrors(*[empty] * 7)
    if truth is None:
        return row, errors

    u = UNIT_ROUNDOFF[precision]
    r_stored = float(dtype.type(scene.spheres[0].radius))
    exact_rays = [h for row_hits in truth.pixels for h in row_hits]
    z_rays = z.reshape(-1)
    normal_rays = normal.reshape(-1, 3)
    if fan_z is not None:
        exact_rays += truth.fan
        z_rays = np.concatenate([z_rays, fan_z])
        normal_rays = np.concatenate([normal_rays, fan_normal])
    wrong, z_err, angles, conditions, normal_conditions, ratios = 0, [], [], [], [], []
    for exact, z_value, n_value in zip(exact_rays, z_rays, normal_rays):
        if in_band(exact, r_stored, u):
            continue
        found = bool(np.isfinite(z_value))
        if found != exact.hit:
            wrong += 1
            continue
        if not found:
            continue
        z_err.append(z_error(z_value, exact, r_stored))
        angles.append(angle_degrees(n_value, exact.normal) if np.all(np.isfinite(n_value)) else math.nan)
        conditions.append(exact.condition)
        normal_conditions.append(exact.normal_condition)
        ratios.append(exact.distance / r_stored)
    shading, shading_conditions = [], []
    peak = truth.peak
    n_rows, n_cols = z.shape
    for i in range(n_rows):
        for j in range(n_cols):
            exact, value = truth.pixels[i][j], truth.radiance[i][j]
            if value is None or in_band(exact, r_stored, u) or not np.isfinite(z[i, j]):
                continue
            for ch in range(3):
                if np.isfinite(image[i, j, ch]) and peak > 0:
                    shading.append(abs(float(image[i, j, ch]) - value[ch]) / peak)
                    shading_conditions.append(exact.normal_condition)
    row.update(max_rel_z_error=_worst(z_err), wrong_verdicts=wrong, max_normal_angle_deg=_worst(angles),
               max_shading_rel_error=_worst(shading))
    return row, RayErrors(*(np.array(v, dtype=np.float64) for v in (
        z_err, angles, conditions, normal_conditions, ratios, shading, shading_conditions)))


def fan_normals(sx, sy, z, sphere, numerics: str) -> np.ndarray:
    """Normals at the fan's hits, by the renderer's rule for each mode (``Numerics.surface``,
    :mod:`reference.numerics`; 0 where there is no hit)."""
    dtype = sx.dtype
    out = np.zeros(sx.shape + (3,), dtype)
    hit = np.isfinite(z)
    count = int(hit.sum())
    center = tuple(np.full(count, c, dtype) for c in sphere.center)
    radius = np.full(count, sphere.radius, dtype)
    with np.errstate(all="ignore"):
        out[hit] = np.stack(numerics_for(numerics).surface(sx[hit], sy[hit], z[hit], center, radius)[1], axis=-1)
    return out


def in_band(exact: ExactHit, radius: float, u: float) -> bool:
    """Whether the ray lies in the silhouette band (see the module's docstring)."""
    return abs(exact.impact - radius) <= BAND * u * (exact.distance + radius)


def z_error(z_value, exact: ExactHit, radius: float) -> float:
    """``|z - z*|/z*``, or ``|z|/r`` where ``z* = 0``."""
    if exact.z == 0:
        return abs(float(z_value)) / radius
    return relative_error(z_value, exact.z)


def _stored_sphere(sphere, dtype):
    return tuple(stored(dtype.type(v)) for v in sphere.center), stored(dtype.type(sphere.radius))


def _nonfinite(z, normal, image=None) -> int:
    hit = np.isfinite(z)
    count = int(np.isnan(z).sum() + np.isneginf(z).sum()) + int((~np.isfinite(normal[hit])).any(axis=-1).sum())
    if image is not None:
        count += int((~np.isfinite(image)).sum())
    return count


def _worst(values) -> float | None:
    values = [v for v in values if not math.isnan(v)]
    return float(max(values)) if values else None


def far_sweep(precision: str, ratios, rays: int = 16) -> dict:
    """Worst relative z error of both modes on a unit sphere at each ``distance/r`` in ``ratios``.

    A fan of ``rays`` impact distances in ``[0, 1.5 r]`` (4 azimuths each) at
    each distance, through the hit functions. Returns
    ``{numerics: [(ratio, worst_error or None, no_wrong_verdict), ...]}``.
    """
    dtype = np.dtype(precision)
    u = UNIT_ROUNDOFF[precision]
    out = {"report": [], "stable": []}
    for ratio in ratios:
        center = (0.3, -0.2, float(ratio))
        fx, fy = (v.astype(dtype) for v in fan_rays(center, 1.0, np.linspace(0.0, 1.5, rays)))
        (A, B, C), r = _stored_sphere(Sphere(center=center, radius=1.0), dtype)
        exact = [exact_hit(stored(x), stored(y), A, B, C, r) for x, y in zip(fx, fy)]
        for numerics, hit in (("report", hit_report), ("stable", hit_stable)):
            with np.errstate(all="ignore"):
                z = hit(fx, fy, *center, 1.0)
            errors, wrong = [], 0
            for e, z_value in zip(exact, z):
                if in_band(e, 1.0, u):
                    continue
                if bool(np.isfinite(z_value)) != e.hit:
                    wrong += 1
                elif e.hit:
                    errors.append(z_error(z_value, e, 1.0))
            out[numerics].append((float(ratio), _worst(errors), wrong == 0))
    return out
