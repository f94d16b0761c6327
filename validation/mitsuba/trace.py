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

#: Relative step past a back-facing hit in :func:`trace_front`, of ``|origin| + t`` (a sphere
#: touching the far wall from outside, within this, would be missed).
STEP = 1e-4


def step_past(origin: np.ndarray, t, scale: float):
    """How far :func:`trace_front` steps past a back-facing hit at distance ``t``: :data:`STEP` ``(|origin| + t)``.

    Relative to the magnitudes the hit's float32 rounding grows with, so that
    it is the same fraction of the scene at every scale (an absolute step of
    ``STEP`` would jump past whole spheres in a scene of size ``1e-5``);
    ``scale`` (the smallest sphere's radius) where both are 0 (a camera at the
    origin on a far wall).

    >>> float(step_past(np.zeros(3), 1e-5, 1e-6)), float(step_past(np.array([0.0, 0.0, 2.0]), 1.0, 1e-6))
    (1e-09, 0.0003)
    """
    return STEP * np.maximum(np.linalg.norm(origin) + np.asarray(t), scale)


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
    ``distance`` from the camera, world ``normal``."""

    index: np.ndarray
    distance: np.ndarray
    normal: np.ndarray


def trace_front(mi, mi_scene, origin: np.ndarray, directions: np.ndarray) -> Hits:
    """``scene.ray_intersect`` of each ray, continued past back-facing hits.

    Mitsuba's first hit of a ray from inside a sphere is that sphere's far
    wall; the report keeps only the closer root of each sphere and culls it
    when ``z < 0`` ("we're either inside the sphere or behind it"), so the
    report's visible surface is Mitsuba's nearest *front-facing* hit. A
    back-facing hit (``n.d > 0``) at distance ``t`` is stepped over by tracing
    again from ``origin + (t + eps) d`` along the same line, ``eps =``
    :func:`step_past` (not ``si.spawn_ray``, whose offset along the
    normal would move the ray sideways). Directions are ``(P, 3)`` unit vectors.
    """
    count = directions.shape[0]
    index = np.full(count, -1, dtype=np.int64)
    distance = np.full(count, np.inf)
    normal = np.zeros((count, 3))
    ids = {shape.id(): sphere_index(shape.id()) for shape in mi_scene.shapes()}
    scale = min((float(np.min(np.array(shape.bbox().extents()))) / 2 for shape in mi_scene.shapes()), default=1.0)
    if is_scalar(mi.variant()):
        for p in range(count):
            ray = mi.Ray3f(mi.Point3f(*origin), mi.Vector3f(*directions[p]))
            for _ in range(len(ids) + 1):
                si = mi_scene.ray_intersect(ray)
                if not si.is_valid():
                    break
                n_world = np.array(si.n)
                if n_world @ directions[p] <= 0:
                    index[p], normal[p] = ids[si.shape.id()], n_world
                    distance[p] = np.linalg.norm(np.array(si.p) - origin)
                    break
                t = np.linalg.norm(np.array(si.p) - origin)
                ray = mi.Ray3f(mi.Point3f(*(origin + (t + step_past(origin, t, scale)) * directions[p])),
                               mi.Vector3f(*directions[p]))
        return Hits(index, distance, normal)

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
    for _ in range(len(ids) + 1):
        si = mi_scene.ray_intersect(ray, active)
        fields = (si.is_valid(), si.n, si.p, dr.reinterpret_array(mi.UInt32, si.shape))
        dr.eval(*fields)  # one kernel for all four
        valid, n_world, p_world, shape_key = (np.array(f) for f in fields)
        valid &= pending
        n_world, p_world = n_world.T, p_world.T
        back = valid & (np.einsum("ij,ij->i", n_world, directions) > 0)
        front = valid & ~back
        index[front] = lookup[shape_key[front].astype(np.int64)]
        normal[front] = n_world[front]
        distance[front] = np.linalg.norm(p_world[front] - origin, axis=-1)
        pending = back
        if not pending.any():
            break
        t = np.linalg.norm(p_world - origin, axis=-1)
        ray = mi.Ray3f(mi.Point3f(*(origin + (t + step_past(origin, t, scale))[:, None] * directions).T), d)
        active = mi.Bool(pending)
    return Hits(index, distance, normal)
