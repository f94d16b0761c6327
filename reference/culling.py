"""Footprint culling: test each sphere only on the samples inside its screen footprint.

Beyond the report, which tests every ray against every sphere ("we simply
iterate through every object in our universe"): a ray can only meet a sphere
inside the sphere's projection on the image plane, so each sphere gets a box
of sample indices (:func:`sample_boxes`) bounding that projection
(:func:`footprint`), and a tile tests only the spheres whose box meets it
(:func:`spheres_in_tile`). The boxes are conservative, so the image is that
of testing every sphere on every sample (``footprint_culling=False`` in
:func:`reference.render`).

Shadow segments are culled alike: :func:`blockers` bounds the spheres that
may meet a set of segments toward one light, in the frame of
:func:`light_frame` for a directional light.
"""

from __future__ import annotations

import math

import numpy as np

from .equations.exact_sum import dot2, scaled
from .sphere_arrays import SphereArrays


def footprint(A, B, C, r, focal_length):
    """Conservative image-plane box ``(x_lo, x_hi, y_lo, y_hi)`` of a sphere's projection.

    Seen along Y, the sphere is a disk of centre ``(A, C)`` and radius ``r``;
    a ray can only meet the sphere if its slope angle ``atan(x/f)`` lies
    between the disk's two tangents from the origin,
    ``atan2(A, C) -+ asin(r / hypot(A, C))`` (evaluated as
    ``atan2(r, sqrt(A^2 + C^2 - r^2))``, see :func:`_tangent_range`). So the plane coordinate ``x``
    lies in ``f tan`` of that interval; likewise ``y`` with ``(B, C)``.
    Unbounded sides are ``-inf``/``inf``; a sphere wholly behind the camera
    gives an empty box (``lo > hi``); a camera inside the disk, the whole line.
    Computed in float64 whatever the render's precision.
    """
    return (*_tangent_range(A, C, r, focal_length), *_tangent_range(B, C, r, focal_length))


def _tangent_range(u, w, r, f):
    """``f tan`` of the tangents' angles from the origin to the disk of centre ``(u, w)``, radius ``r``.

    ``asin(r/d)`` is written ``atan2(r, sqrt(d^2 - r^2))``, with
    ``d^2 - r^2 = u^2 + w^2 - r^2`` by :func:`reference.exact_sum.dot2` on
    lengths scaled by a power of two: no digit is lost when the camera nearly
    touches the disk (``d -> r``), where ``asin`` of a rounded ``r/d`` would
    lose them. Elementwise over arrays of disks (float64).
    """
    u, w, r = (np.asarray(v, np.float64) for v in (u, w, r))
    u_s, w_s, r_s, _ = scaled(u, w, r)
    excess = dot2((u_s, w_s, r_s), (u_s, w_s, -r_s))[0]
    outside = excess > 0  # else the camera is inside the disk (or a value is not finite): the whole line
    with np.errstate(invalid="ignore"):
        centre, half = np.arctan2(u, w), np.arctan2(r_s, np.sqrt(np.where(outside, excess, 1.0)))
        lo, hi = centre - half, centre + half
        x_lo = np.where(lo > -math.pi / 2, f * np.tan(lo), -math.inf)
        x_hi = np.where(hi < math.pi / 2, f * np.tan(hi), math.inf)
    behind = (lo >= math.pi / 2) | (hi <= -math.pi / 2)  # an empty range: lo > hi
    x_lo, x_hi = np.where(behind, math.inf, x_lo), np.where(behind, -math.inf, x_hi)
    return np.where(outside, x_lo, -math.inf)[()], np.where(outside, x_hi, math.inf)[()]  # scalars for scalars


def sample_boxes(camera, spheres: SphereArrays, samples: int, culling: bool) -> np.ndarray:
    """Per sphere, the half-open sample-index box ``(k0, k1, l0, l1)`` its footprint covers, shape ``(count, 4)``.

    ``camera`` is the camera-space scene's, ``spheres`` its spheres; ``culling = False`` gives every sphere
    the whole image.
    """
    n, m = camera.resolution
    rows, cols = n * samples, m * samples
    if not culling:
        return np.tile(np.array([0, rows, 0, cols], np.int64), (spheres.count, 1))
    x_lo, x_hi, y_lo, y_hi = footprint(*spheres.center64.T, spheres.radius64, camera.focal_length)
    return np.stack([*index_range(x_lo, x_hi, camera.field_of_view, rows),
                     *index_range(y_lo, y_hi, camera.field_of_view * m / n, cols)], axis=-1).reshape(-1, 4)


def index_range(lo, hi, width: float, count: int):
    """Indices ``k`` whose point ``((k + 0.5)/count - 0.5) width`` may lie in ``[lo, hi]``, one spare each side.

    Elementwise over arrays of ranges: ``(first, last)``, int64, half-open (``0, 0`` for an empty range).
    """
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        index_lo = np.floor((lo / width + 0.5) * count - 0.5) - 1
        index_hi = np.ceil((hi / width + 0.5) * count - 0.5) + 2
    first = np.where(lo == -math.inf, 0, np.clip(np.nan_to_num(index_lo), 0, count)).astype(np.int64)
    last = np.where(hi == math.inf, count, np.clip(np.nan_to_num(index_hi), 0, count)).astype(np.int64)
    empty = lo > hi
    first = np.where(empty, 0, first)
    return first, np.where(empty, 0, np.maximum(first, last))


def spheres_in_tile(boxes: np.ndarray, row0: int, rows: int, col0: int, cols: int) -> list[int]:
    """Indices, in the order listed, of the spheres whose box meets the tile of ``rows x cols`` samples at ``(row0, col0)``."""
    k0, k1, l0, l1 = boxes.T
    meets = (k0 < row0 + rows) & (k1 > row0) & (l0 < col0 + cols) & (l1 > col0) & (k0 < k1) & (l0 < l1)
    return np.flatnonzero(meets).tolist()


def blockers(points, light, spheres: SphereArrays) -> list[int]:
    """Indices of the spheres that may meet the segment from one of ``points`` to ``light``.

    A conservative bound, in float64 with a margin far above rounding: for a
    directional light, the sphere's disc seen along the light must overlap the
    points' bounding box seen so, and its far side lie beyond the nearest
    point along the light; for a point light, the sphere's box must overlap
    the box of the points and the light's position.
    """
    if points.shape[0] == 0:
        return []
    points = points.astype(np.float64)
    center, radius = spheres.center64, spheres.radius64  # float64, as the scene holds them
    if light.direction is not None:
        axes = light_frame(light.direction)
        points, center = axes @ points.T, center @ axes.T  # the points as rows of components (a fast reduction)
        lo, hi = points.min(axis=1), points.max(axis=1)
        hi[2] = np.inf  # along the light, only the near end bounds the segments
    else:
        position = np.asarray(light.position, np.float64)
        points = np.ascontiguousarray(points.T)
        lo, hi = np.minimum(points.min(axis=1), position), np.maximum(points.max(axis=1), position)
    if not (np.isfinite(lo).all() and np.isfinite(center).all()):
        return list(range(spheres.count))
    margin = 1e-4 * (np.abs(lo).max() + np.abs(np.where(np.isfinite(hi), hi, 0)).max()
                     + np.abs(center).max() + radius.max())
    reach = radius[:, None] + margin
    possible = ((center + reach >= lo) & (center - reach <= hi)).all(axis=1)
    return np.flatnonzero(possible).tolist()


def light_frame(direction) -> np.ndarray:
    """Rows ``e1, e2, w`` (float64): an orthonormal frame whose third axis is a directional light's ``w``.

    ``e1`` and ``e2`` span the plane across the light, in which a sphere seen
    along the light is a disc of its radius. ``direction`` may be an array of
    directions ``(..., 3)``: one frame each, ``(..., 3, 3)``.

    >>> light_frame((0.0, 0.0, 1.0)).tolist()
    [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    w = np.asarray(direction, np.float64)
    helper = np.eye(3)[np.argmin(np.abs(w), axis=-1)]
    e1 = np.cross(w, helper)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    return np.stack([e1, np.cross(w, e1), w], axis=-2)
