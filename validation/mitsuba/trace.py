"""Tracing our rays and Mitsuba's camera rays through a loaded Mitsuba scene.

:func:`sensor_rays` asks Mitsuba's sensor for its rays at the pixel centres;
:func:`trace_front` sends our rays through ``scene.ray_intersect`` and keeps
each ray's nearest front-facing hit, the report's visible surface. Both work
in the scalar variants (a Python loop) and the JIT variants (one array).

Mitsuba is imported by the caller (the variant set), never at import time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import sphere_index
from .variant import is_scalar

#: The first step past a back-facing hit, in unit roundoffs of Mitsuba's stored positions, of ``|origin| + t``:
#: the safety factor ``K`` of :mod:`validation.bounds`, so that the restarted ray's origin (rounded to
#: Mitsuba's storage) lies beyond the wall it left by more than its rounding.
STEP_ROUNDOFFS = 16.0
#: Each time the restarted ray meets the sphere it has just left again (the step was within the rounding
#: of that sphere's root, as at a grazing exit), the step grows by this factor, at most :data:`RETRIES` times
#: per back face (to ``4^8 = 65536`` times the first step); a ray still meeting it then is a miss.
GROWTH = 4.0
RETRIES = 8


def storage_roundoff(variant: str) -> float:
    """The unit roundoff of the positions Mitsuba's ``variant`` stores: ``2^-53`` in double variants, else ``2^-24``.

    >>> storage_roundoff("llvm_ad_rgb") == 2.0**-24, storage_roundoff("scalar_rgb_double") == 2.0**-53
    (True, True)
    """
    return 2.0**-53 if "double" in variant else 2.0**-24


def step_past(origin: np.ndarray, t, scale: float, roundoff: float):
    """The first step :func:`trace_front` takes past a back-facing hit at distance ``t``:
    :data:`STEP_ROUNDOFFS` ``roundoff (|origin| + t)``.

    Relative to the magnitudes the restarted ray's rounding grows with, so
    that it is the same fraction of the scene at every scale; ``scale`` (the
    smallest sphere's radius) where both are 0 (a camera at the origin on a
    far wall). A step of a fixed fraction (it was ``1e-4``) jumps over a
    sphere whose front face lies within that fraction behind the wall: a
    sphere touching, from outside, the one the camera is in.

    >>> float(step_past(np.zeros(3), 1e-5, 1e-6, 2.0**-24)) == 16 * 2.0**-24 * 1e-5
    True
    """
    return STEP_ROUNDOFFS * roundoff * np.maximum(np.linalg.norm(origin) + np.asarray(t), scale)


def sensor_rays(mi, sensor, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Mitsuba's camera rays at the pixel centres: origins and directions, (N, M, 3) each.

    Film position ``((col + 0.5)/M, (row + 0.5)/N)``: Mitsuba's film x runs
    along the width (our Y), its y down the rows (our X, top row first).
    """
    rows, cols = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(m) + 0.5) / m, indexing="ij")
    if is_scalar(mi.variant()):
        origins, directions = np.empty((n, m, 3)), np.empty((n, m, 3))
        for i in range(n):
            for j in range(m):
                ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(cols[i, j], rows[i, j]), mi.Point2f(0.5, 0.5))
                origins[i, j], directions[i, j] = np.array(ray.o), np.array(ray.d)
        return origins, directions
    ray, _ = sensor.sample_ray(mi.Float(0.0), mi.Float(0.5), mi.Point2f(cols.ravel(), rows.ravel()),
                               mi.Point2f(0.5, 0.5))
    return np.array(ray.o).T.reshape(n, m, 3), np.array(ray.d).T.reshape(n, m, 3)


@dataclass(frozen=True)
class Hits:
    """Mitsuba's nearest front-facing hits of our rays, flattened: ``index`` (-1: none),
    ``distance`` from the camera, world ``normal``; ``steps``: the stretches of the rays stepped over past
    back faces, as ``(ray, sphere, start, end)`` arrays (one entry per step: the sphere whose far wall it
    steps past; distances from the camera)."""

    index: np.ndarray
    distance: np.ndarray
    normal: np.ndarray
    steps: tuple = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))

    def stepped_over(self, distance: np.ndarray, slack: np.ndarray, sphere: np.ndarray) -> np.ndarray:
        """Per ray, whether a hit of sphere ``sphere`` at ``distance`` lies within ``slack`` of a stretch the
        ray stepped over past another sphere's far wall (a root there is not seen: whether it lies before or
        behind the wall is decided within the step and rounding). The far wall itself is not such a hit: the
        report culls a sphere the camera is inside, and a convex sphere is not met again once left.

        >>> hits = Hits(np.array([-1, -1]), np.full(2, np.inf), np.zeros((2, 3)),
        ...             (np.array([0, 1]), np.array([1, 1]), np.array([1.0, 1.0]), np.array([1.0 + 1e-6] * 2)))
        >>> hits.stepped_over(np.array([1.0 + 2e-6, 1.0]), np.array([2e-6, 1.0]), np.array([0, 1])).tolist()
        [True, False]
        """
        ray, stepped, start, end = self.steps
        within = np.zeros(distance.shape, dtype=bool)
        with np.errstate(invalid="ignore"):
            near = (start - slack[ray] <= distance[ray]) & (distance[ray] <= end + slack[ray])
        near &= stepped != sphere[ray]
        within[ray[near]] = True
        return within


def trace_front(mi, mi_scene, origin: np.ndarray, directions: np.ndarray) -> Hits:
    """``scene.ray_intersect`` of each ray, continued past back-facing hits.

    Mitsuba's first hit of a ray from inside a sphere is that sphere's far
    wall; the report keeps only the closer root of each sphere and culls it
    when ``z < 0`` ("we're either inside the sphere or behind it"), so the
    report's visible surface is Mitsuba's nearest *front-facing* hit. A
    back-facing hit (``n.d > 0``) at distance ``t`` is stepped over by tracing
    again from ``origin + (t + eps) d`` along the same line, ``eps =``
    :func:`step_past` (not ``si.spawn_ray``, whose offset along the
    normal would move the ray sideways). A ray that meets the sphere it has
    just left again (a root of the restarted ray within its rounding of 0)
    retries with ``eps`` times :data:`GROWTH`, at most :data:`RETRIES` times: a
    convex sphere is never met again once left. Each stretch stepped over,
    ``[t, t + eps]`` plus the restarted origin's rounding, is kept in
    :attr:`Hits.steps`. Directions are ``(P, 3)`` unit vectors.
    """
    count = directions.shape[0]
    index = np.full(count, -1, dtype=np.int64)
    distance = np.full(count, np.inf)
    normal = np.zeros((count, 3))
    ids = {shape.id(): sphere_index(shape.id()) for shape in mi_scene.shapes()}
    scale = min((float(np.min(np.array(shape.bbox().extents()))) / 2 for shape in mi_scene.shapes()), default=1.0)
    u = storage_roundoff(mi.variant())
    rounds = (len(ids) + 1) * (RETRIES + 1)
    steps = []

    def restart(last_t, eps):
        """The restarted rays' distances: their origins, and the stretch each stepped over."""
        along = last_t + eps
        return along, along * (1 + u) + u * np.linalg.norm(origin)

    if is_scalar(mi.variant()):
        for p in range(count):
            ray = mi.Ray3f(mi.Point3f(*origin), mi.Vector3f(*directions[p]))
            last, last_t, eps, tries = None, 0.0, 0.0, 0
            for _ in range(rounds):
                si = mi_scene.ray_intersect(ray)
                if not si.is_valid():
                    break
                n_world = np.array(si.n)
                t = np.linalg.norm(np.array(si.p) - origin)
                if si.shape.id() == last:
                    tries, eps = tries + 1, eps * GROWTH
                    if tries > RETRIES:
                        break
                elif n_world @ directions[p] <= 0:
                    index[p], normal[p], distance[p] = ids[si.shape.id()], n_world, t
                    break
                else:
                    last, last_t, eps, tries = si.shape.id(), t, float(step_past(origin, t, scale, u)), 0
                along, end = restart(last_t, eps)
                steps.append((p, ids[last], last_t, end))
                ray = mi.Ray3f(mi.Point3f(*(origin + along * directions[p])), mi.Vector3f(*directions[p]))
        ray_ids, stepped, start, end = (np.array([s[k] for s in steps]) for k in range(4))
        return Hits(index, distance, normal, (ray_ids.astype(np.int64), stepped.astype(np.int64), start.astype(float),
                                              end.astype(float)))

    import drjit as dr

    registry = {int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))[0]): ids[shape.id()]
                for shape in mi_scene.shapes()}
    lookup = np.full(max(registry, default=0) + 1, -1, dtype=np.int64)
    for key, value in registry.items():
        lookup[key] = value
    d = mi.Vector3f(*directions.T)
    ray = mi.Ray3f(mi.Point3f(*[np.full(count, v) for v in origin]), d)
    pending = np.ones(count, dtype=bool)
    active = mi.Bool(True)
    last = np.full(count, -1, dtype=np.int64)
    last_t, eps, tries = np.zeros(count), np.zeros(count), np.zeros(count, dtype=np.int64)
    for _ in range(rounds):
        si = mi_scene.ray_intersect(ray, active)
        fields = (si.is_valid(), si.n, si.p, dr.reinterpret_array(mi.UInt32, si.shape))
        dr.eval(*fields)  # one kernel for all four
        valid, n_world, p_world, shape_key = (np.array(f) for f in fields)
        valid &= pending
        n_world, p_world, shape_key = n_world.T, p_world.T, shape_key.astype(np.int64)
        t = np.linalg.norm(p_world - origin, axis=-1)
        again = valid & (shape_key == last)  # the sphere just left, met again within rounding
        tries[again] += 1
        eps[again] *= GROWTH
        again &= tries <= RETRIES
        back = valid & (shape_key != last) & (np.einsum("ij,ij->i", n_world, directions) > 0)
        front = valid & (shape_key != last) & ~back
        index[front] = lookup[shape_key[front]]
        normal[front] = n_world[front]
        distance[front] = t[front]
        last[back], last_t[back], tries[back] = shape_key[back], t[back], 0
        eps[back] = step_past(origin, t[back], scale, u)
        pending = back | again
        if not pending.any():
            break
        along, end = restart(last_t, eps)
        steps.append((np.nonzero(pending)[0], lookup[last[pending]], last_t[pending], end[pending]))
        ray = mi.Ray3f(mi.Point3f(*(origin + along[:, None] * directions).T), d)
        active = mi.Bool(pending)
    ray_ids, stepped, start, end = ((np.concatenate([s[k] for s in steps]) if steps else np.zeros(0))
                                    for k in range(4))
    return Hits(index, distance, normal, (ray_ids.astype(np.int64), stepped.astype(np.int64), start, end))
