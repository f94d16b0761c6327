"""The boundary term of the image's derivative: the jumps along silhouettes, intersections, shadow and band edges.

:func:`reference.drjit_backend.gradients.gradient` differentiates the kernel
with its discrete decisions fixed (which sphere a sample hits, whether a light
is blocked, which band a normal is in): the interior term. What the motion of
the curves where those decisions change adds is
``(1/|p|) int_{curves in p} [L] v dl`` per pixel ``p``
(:mod:`reference.equations.edges`). Here, each curve of the scene in camera
space (:func:`curves`) is sampled at its quadrature nodes; the jump ``[L]``
at each node is the kernel's radiance just on either side of it
(:meth:`Shading.kernel_at`, :func:`jumps`); and the velocity ``v = (dF/dtheta)/|grad_s F|`` comes
from Dr.Jit's derivatives of the curve's closed-form ``F`` (:data:`FUNCTIONS`).
In these steps, after the interior term's kernels are launched: :func:`boundary_points` (the curves,
their normals and the silhouette correction's points, on the host while those kernels run) and
:func:`shade_boundary` (the jumps, one launch); :func:`place_junctions` (the junctions along them,
one launch); :func:`shade_correction` (the radiance's derivatives at the correction's points, launched);
then :func:`boundary_loss` and
:func:`silhouette_correction`, scalars whose gradient, with respect to the
fields the :class:`~reference.drjit_backend.gradients.Parameters` carry, is
their part of the loss's gradient; their value is 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import drjit as dr
import numpy as np

from .. import camera as camera_rays
from .. import dynamic_range
from ..equations import edges, hit
from ..equations.ops import NUMPY
from ..equations.vectors import dot
from ..albedo import Stripes
from ..numerics import numerics_for
from ..scene import CameraSpaceScene
from ..numpy_backend.radiance import shade
from ..sphere_arrays import SphereArrays
from .device import aligned
from .kernel import radiance_at, radiance_values
from .ops import DRJIT

#: Quadrature nodes per pixel of a curve's length in the image, and at least :data:`MIN_NODES` per curve: the
#: jump and the velocity vary with the angle around the curve, and on a sphere a few pixels wide 16 a pixel
#: left the L2 loss's radius 0.7 % off at 24 x 24 (``tests/test_edges.py``, a sum whose pixels' parts
#: cancel to a tenth), 1024 a curve 0.1 %.
NODES_PER_PIXEL = 16
MIN_NODES = 1024
#: The jump is taken from the radiance this fraction of a pixel, and 4 times it, on either side of a node,
#: along the curve's normal (:func:`jump`).
SIDE = 1e-6


@dataclass(frozen=True)
class Curve:
    """One discontinuity curve's quadrature: ``kind`` (a key of :data:`FUNCTIONS`), the spheres and light it
    belongs to, the band's axis and value (stripes); ``points_at(phi)``, its camera-space points at the angles
    ``phi``; the nodes' angles ``phi`` (a step of ``step`` apart), their ray slopes ``s`` (``(K, 2)``), the
    chords of their arcs, from ``start`` to ``end`` (``(K, 2)`` each), the chords' pieces in the pixels'
    boxes, ``pieces`` (:func:`reference.equations.edges.pixel_pieces` of ``start`` and ``end``), and
    ``neighbours`` (``K - 1``), whether each node and the next are neighbours, with no node left out
    between (where the curve leaves the image, or the near side of its sphere, it is cut)."""

    kind: str
    spheres: tuple
    light: int | None
    band: tuple | None
    points_at: object
    phi: np.ndarray
    step: float
    s: np.ndarray
    start: np.ndarray
    end: np.ndarray
    pieces: tuple
    neighbours: np.ndarray


# --- the curves' functions F(s; theta), > 0 on the side named ----------------------------------------


def _camera_ray(sx, sy):
    return (sx * 0, sy * 0, sx * 0), (sx, sy, sx * 0 + 1)


def _surface(sx, sy, values, k):
    """``P`` and ``n`` on sphere ``k`` at the rays ``(sx, sy)``: the report's closer root and ``(P - c)/r``."""
    centre, r = values.center(k), values.radius(k)
    z = hit.hit_report(sx, sy, *centre, r, ops=DRJIT)
    p = (z * sx, z * sy, z)
    return p, tuple((p_i - c_i) / r for p_i, c_i in zip(p, centre))


def _toward(values, light, p):
    direction, position = values.light(light)
    return direction if position is None else tuple(q - p_i for q, p_i in zip(position, p))


def silhouette(sx, sy, values, curve):
    """> 0 where the camera's ray meets sphere ``curve.spheres[0]``."""
    (j,) = curve.spheres
    return edges.discriminant(*_camera_ray(sx, sy), values.center(j), values.radius(j))


def intersection(sx, sy, values, curve):
    """``z_j - z_i``: > 0 where sphere ``i`` is in front."""
    i, j = curve.spheres
    return (hit.hit_report(sx, sy, *values.center(j), values.radius(j), ops=DRJIT)
            - hit.hit_report(sx, sy, *values.center(i), values.radius(i), ops=DRJIT))


def shadow(sx, sy, values, curve):
    """> 0 where the ray from the receiver's point toward the light meets the blocker (in its shadow)."""
    blocker, receiver = curve.spheres
    p, _ = _surface(sx, sy, values, receiver)
    return edges.discriminant(p, _toward(values, curve.light, p), values.center(blocker), values.radius(blocker))


def band(sx, sy, values, curve):
    """``n.axis - u``: > 0 on the band side of larger ``n.axis`` (the axis turns with the camera's angles)."""
    (k,) = curve.spheres
    axis, u = curve.band
    _, n = _surface(sx, sy, values, k)
    return dot(n, values.axis(k, axis)) - u


def terminator(sx, sy, values, curve):
    """``n.l``: > 0 on the lit side."""
    (k,) = curve.spheres
    p, n = _surface(sx, sy, values, k)
    return dot(n, _toward(values, curve.light, p))


FUNCTIONS = {"silhouette": silhouette, "intersection": intersection, "shadow": shadow, "band": band,
             "terminator": terminator}


# --- the curves' nodes ----------------------------------------------------------------------------


@dataclass(frozen=True)
class _Spec:
    """A curve before its nodes: its :class:`Curve` names, the circle ``(middle, radius, normal)`` it is drawn
    from, ``cast = (direction, position, centre, r)`` where a light casts that circle onto a receiving sphere
    (a shadow edge), the spheres ``on`` (``(centre, r)`` each) whose surface it lies on (those of its spheres
    that :data:`ON` names, set by :func:`curves`), and ``span = (a, b)``, the circle's angles between which a
    shadow edge is cast (:func:`_spans`; ``None``: all of it)."""

    kind: str
    spheres: tuple
    light: int | None = None
    band: tuple | None = None
    circle: tuple = ()
    cast: tuple | None = None
    on: tuple = ()
    span: tuple | None = None

    def points_at(self, phi):
        """The curve's camera-space points at the angles ``phi`` (``(K, 3)``); with a ``span``, ``phi`` in
        ``[0, 2 pi]`` runs over it as ``a + (b - a)(1 - cos(phi/2))/2``, its nodes closer together toward its
        ends."""
        if self.span is not None:
            a, b = self.span
            phi = a + (b - a) * (1 - np.cos(np.asarray(phi, np.float64) / 2)) / 2
        points = edges.circle_points(*self.circle, phi)
        return points if self.cast is None else edges.cast_from_light(points, *self.cast)

    def shown(self, points):
        """Whether each of its camera-space ``points`` (``(K, 3)``) is drawn: cast (finite), and on the near
        side of every sphere the curve lies on (:func:`_near_side`)."""
        drawn = np.all(np.isfinite(points), axis=1)
        if self.on:
            with np.errstate(invalid="ignore"):
                drawn &= _near_side([self.on], [len(points)], edges.project(points), points[:, 2])
        return drawn


#: Rounds of :func:`_spans`, each cutting the interval around an end of a shadow edge in :data:`SECTIONS`: from
#: the sketch's chord (a :data:`SKETCH`-th of the circle), four place it to some 1e-12 of the angle.
SPAN_ROUNDS = 4
#: The points of a circle at which :func:`_nodes` sketches a curve: its length in the image, and where it is
#: drawn (:func:`_spans`). A stretch drawn between two of them is not seen: at 256, a shadow edge between
#: a receiver's rim and its terminator, 0.006 rad of the blocker's terminator and a fifth of a pixel long
#: (the cast point moves as the square root of the angle there), had 2 of the whole circle's nodes, and a
#: pixel's derivative was 1.5 % off (``tests/test_edges.py``); at 1024 it has its own.
SKETCH = 1024


def _spans(spec: _Spec, ends, cast) -> list:
    """``spec`` as one spec per stretch of the circle that it is drawn over (:meth:`_Spec.shown`), each with
    its span, where the sketch's points (at the angles ``ends``, ``0`` to ``2 pi``; ``cast``, whether each
    is drawn) show some stretches and not all of it; else ``[spec]``. Each end is found by
    :data:`SPAN_ROUNDS` rounds that cut the interval between a drawn point and one that is not.

    A shadow edge ends where the light's rays from the blocker's terminator graze the receiver (its own
    terminator), and where the terminator enters the receiver (the two spheres meet). The midpoint rule
    over the whole circle then dropped the node whose arc passed an end, and left out the curve between its
    last node's arc and the end: up to a node's arc where the jump times the velocity does not vanish (at a
    graze the cast point moves as the square root of the angle to the end), 5 % of a pixel's derivative.
    Over each span, in ``(1 - cos(phi/2))/2``, the nodes reach both ends and draw together toward them as
    the square root takes away. A curve on a sphere ends where it crosses the sphere's rim, onto its far
    side: a band's edge 20 degrees from the rim, its nodes over the whole circle, took a node's arc too much
    or too little there, 20 % of a centre's gradient whose parts cancel, and 2 % at 64 times the nodes."""
    change = np.flatnonzero(cast[1:] != cast[:-1])
    if len(change) == 0:  # every point drawn, or none
        return [spec]
    lo, hi = ends[change], ends[change + 1]  # per end, the angles around it, drawn at lo where cast[change]
    inside = cast[change]

    def past(phi):  # the cuts whose being drawn differs from lo's
        return spec.shown(spec.points_at(phi.ravel())).reshape(phi.shape) != inside[:, None]

    for _ in range(SPAN_ROUNDS):
        lo, hi = _narrowed(lo, hi, past)
    end = np.where(inside, lo, hi)  # the cast side of each end
    if inside[0]:  # the first stretch runs from the last end round to the first: start it there
        end = np.roll(end, 1)
    start, stop = end[0::2], end[1::2]
    return [replace(spec, span=(a, b if b > a else b + 2 * math.pi)) for a, b in zip(start, stop)]


def _points(specs: list, phi: list):
    """Each spec's :meth:`_Spec.points_at` at its angles ``phi[k]``, one array: ``(sum K, 3)``."""
    return np.concatenate([spec.points_at(angles) for spec, angles in zip(specs, phi)])


def _nodes(specs: list, camera) -> list[Curve]:
    """The :class:`Curve` of each of ``specs`` with as many midpoint nodes as its length in pixels asks (from
    :data:`SKETCH` chords), none where none of its arcs lies in the image; every curve's points in one pass of each
    step. A curve on the surface of the spheres ``on`` keeps the nodes on their near side only: on the far
    side the sphere itself hides the curve (and the near side's point on the same ray may lie on a curve of
    the same equation: a band's circle whose plane holds the camera is seen edge-on, its two halves on one
    line). Stretches hidden by another sphere are kept: their jump is 0."""
    if not specs:
        return []
    pixel = math.sqrt(edges.pixel_area(camera))
    _, ends = edges.midpoint_angles(SKETCH)
    points = _points(specs, [ends] * len(specs)).reshape(len(specs), len(ends), 3)
    spanned = [_spans(spec, ends, spec.shown(points[k])) if spec.cast is not None or spec.on else [spec]
               for k, spec in enumerate(specs)]
    if any(len(group) != 1 or group[0] is not spec for group, spec in zip(spanned, specs)):  # again, over the spans
        specs = [each for group in spanned for each in group]
        points = _points(specs, [ends] * len(specs)).reshape(len(specs), len(ends), 3)
    sketch = edges.project(points.reshape(-1, 3))
    length = np.nansum(edges.arc_weights(sketch.reshape(len(specs), len(ends), 2)), axis=-1) / pixel
    live = [k for k in range(len(specs)) if np.isfinite(length[k]) and length[k] > 0]
    if not live:
        return []
    count = [max(MIN_NODES, int(math.ceil(length[k] * NODES_PER_PIXEL))) for k in live]
    # per curve its nodes, then its ends: one call for all (a shadow edge's points are rays cast each time)
    angles = [np.concatenate(edges.midpoint_angles(c)) for c in count]
    points = _points([specs[k] for k in live], angles)
    s_all = edges.project(points)
    first = np.cumsum([0] + [len(a) for a in angles])[:-1]
    node = np.concatenate([f + np.arange(c) for f, c in zip(first, count)])
    start = np.concatenate([f + c + np.arange(c) for f, c in zip(first, count)])
    s, begin, end = s_all[node], s_all[start], s_all[start + 1]
    keep = np.all(np.isfinite(s), axis=1) & np.all(np.isfinite(begin), axis=1) & np.all(np.isfinite(end), axis=1)
    pieces = edges.pixel_pieces(begin, end, camera)
    keep &= (pieces[2].sum(axis=1) > 0) & _near_side([specs[k].on for k in live], count, s, points[node, 2])
    kept = np.flatnonzero(keep)  # every curve's kept nodes, in order: each curve's a slice of them
    phi = np.concatenate([a[:c] for a, c in zip(angles, count)])[kept]
    s, begin, end, pieces = s[kept], begin[kept], end[kept], tuple(piece[kept] for piece in pieces)
    bounds = np.searchsorted(kept, np.cumsum([0] + count))
    out = []
    for index, k in enumerate(live):
        part = slice(bounds[index], bounds[index + 1])
        if part.stop == part.start:
            continue
        spec = specs[k]
        out.append(Curve(spec.kind, tuple(spec.spheres), spec.light, spec.band, spec.points_at, phi[part],
                         2 * math.pi / count[index], s[part], begin[part], end[part],
                         tuple(piece[part] for piece in pieces), np.diff(kept[part]) == 1))
    return out


def _near_side(on: list, count: list, s, z):
    """Whether each point of a sphere (ray slopes ``s``, depth ``z``; ``count[c]`` of them per curve, in
    order) lies on the near side of every sphere its curve lies on (``on[c]``, ``(centre, r)`` each): the
    report's closer root along its ray is its own point, the root below the middle ``-b/(2a)`` of the
    report's quadratic, "a = (x^+y^+1), b = (-2Ax-2By-2C)": ``z (x^2 + y^2 + 1) < Ax + By + C``. Where the
    roots meet, at the rim, the closer root carries a rounding of some 1e-8 of the radius over some 1e-5
    radians of a curve that crosses the rim; the middle none.

    >>> s, z = np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([3.0, 5.0])  # a sphere at z = 4: its near and far
    >>> _near_side([(((0.0, 0.0, 4.0), 1.0),)], [2], s, z).tolist()
    [True, False]
    """
    keep = np.ones(len(s), bool)
    curve_of = np.repeat(np.arange(len(on)), count)
    for slot in range(max(len(spheres) for spheres in on)):  # the first sphere of each curve, then the second
        sphere = [spheres[slot] if len(spheres) > slot else None for spheres in on]
        rows = np.flatnonzero(np.array([each is not None for each in sphere])[curve_of])
        centre = np.array([each[0] if each else (0.0, 0.0, 0.0) for each in sphere], np.float64)[curve_of[rows]]
        x, y = s[rows, 0], s[rows, 1]
        with np.errstate(all="ignore"):
            keep[rows] &= z[rows] * (x * x + y * y + 1) < centre[:, 0] * x + centre[:, 1] * y + centre[:, 2]
    return keep


def curves(moved, spheres: set, lights: set) -> list[Curve]:
    """Every discontinuity curve of ``moved`` (a camera-space scene) that moves with the spheres ``spheres`` or
    the lights ``lights`` (indices), as quadrature nodes.

    Silhouettes of those spheres; the intersections of pairs with one of
    them; with ``render.shadows``, every shadow edge that a blocker casts on a
    receiver along a light where one of the three moves (pairs whose discs,
    seen along the light, cannot meet are skipped), and each specular
    sphere's terminator; stripe bands' edges on those spheres.
    """
    camera, out = moved.camera, []
    centre = [np.asarray(s.center, np.float64) for s in moved.spheres]
    radius = [float(s.radius) for s in moved.spheres]
    geometry = list(zip(centre, radius))
    for j in sorted(spheres):
        if centre[j] @ centre[j] > radius[j] ** 2:  # the camera is outside the sphere
            out.append(_Spec("silhouette", (j,), circle=edges.tangency_circle((0.0, 0.0, 0.0), centre[j], radius[j])))
    for i in range(len(geometry)):
        for j in range(i + 1, len(geometry)):
            circle = edges.intersection_circle(centre[i], radius[i], centre[j], radius[j]) if (
                i in spheres or j in spheres) else None
            if circle is not None:
                out.append(_Spec("intersection", (i, j), circle=circle))
    for k in sorted(spheres):
        for channel in moved.spheres[k].albedo:
            if isinstance(channel, Stripes):
                for u in edges.band_edges(channel.count):
                    out.append(_Spec("band", (k,), band=(tuple(channel.axis), u),
                                     circle=edges.band_circle(centre[k], radius[k], channel.axis, u)))
    if moved.render.shadows:
        out += _shadow_specs(moved, spheres, lights, geometry)
    return _nodes([replace(spec, on=tuple(geometry[j] for j in spec.spheres[ON[spec.kind]])) for spec in _unique(out)],
                  camera)


def _shadow_specs(moved, spheres: set, lights: set, geometry: list) -> list:
    """:func:`curves`' shadow edges and terminators, as :class:`_Spec`."""
    out = []
    for index, light in enumerate(moved.lights):
        direction = None if light.direction is None else np.asarray(light.direction, np.float64)
        position = None if light.position is None else np.asarray(light.position, np.float64)
        for k in range(len(geometry)):
            if (k in spheres or index in lights) and np.any(moved.spheres[k].specular):
                circle = _rim(light, *geometry[k])
                if circle is not None:
                    out.append(_Spec("terminator", (k,), index, circle=circle))
        for j in range(len(geometry)):
            circle = _rim(light, *geometry[j])  # the blocker's
            if circle is None:
                continue
            for k in range(len(geometry)):
                if k == j or not ({j, k} & spheres or index in lights) or not _may_cast(
                        *geometry[j], *geometry[k], direction, position):
                    continue
                out.append(_Spec("shadow", (j, k), index, circle=circle, cast=(direction, position, *geometry[k])))
    return out


def _rim(light, centre, r):
    """A light's terminator on the sphere ``(centre, r)``, where its rays touch it: ``(middle, radius,
    normal)``, or ``None`` for a point light inside the sphere."""
    if light.position is None:
        return edges.terminator_circle(centre, r, np.asarray(light.direction, np.float64))
    position = np.asarray(light.position, np.float64)
    if np.linalg.norm(position - centre) <= r:
        return None
    return edges.tangency_circle(position, centre, r)


def _unique(specs):
    """Each band curve once (a pattern shared by the three channels gives the same circle three times)."""
    seen, out = set(), []
    for spec in specs:
        key = (spec.kind, spec.spheres, spec.light, spec.band)
        if key not in seen:
            seen.add(key)
            out.append(spec)
    return out


def _may_cast(cj, rj, ck, rk, direction, position):
    """Whether blocker ``j``'s shadow can fall on receiver ``k``: their discs seen along the light meet, and
    ``k`` does not lie wholly toward the light from ``j``; for a directional light, on ``k``'s lit side (past
    its terminator ``lit`` is false whatever blocks the light, and a shadow there is no edge): a lit point
    ``c_k + r_k n`` (``n.l > 0``) lies farther toward the light than ``c_k``, and ``j`` blocks its ray only
    if ``j`` reaches beyond it, so only if ``j`` reaches beyond ``c_k``: ``(c_j - c_k).l + r_j > 0``."""
    if position is None:
        gap = ck - cj
        along = gap @ direction
        return bool(np.linalg.norm(gap - along * direction) < rj + rk and along < rj)
    a, b = cj - position, ck - position
    da, db = np.linalg.norm(a), np.linalg.norm(b)
    if db <= rk or da <= rj:
        return True
    angle = math.acos(float(np.clip(a @ b / (da * db), -1, 1)))
    return bool(angle < math.asin(min(1.0, rj / da)) + math.asin(min(1.0, rk / db)) and da - rj < db + rk)


# --- the jumps ------------------------------------------------------------------------------------


class Shading:
    """The NumPy backend's radiance (after the dynamic-range scale) at any rays of a camera-space scene, in
    float64 (:meth:`at`), or the kernel's (:meth:`kernel_at`)."""

    def __init__(self, moved, numerics: str | None = None):
        self.scene = replace(moved, render=replace(moved.render, precision="float64", post=(),
                                                   numerics=numerics or moved.render.numerics))
        self.numerics = numerics_for(self.scene.render.numerics)
        self.scale = dynamic_range.dynamic_range_scale(self.scene.render, len(self.scene.lights))
        self._kernel = {}  # per array types, the scene's values as the kernel reads them (:meth:`kernel_values`)

    @functools.cached_property
    def spheres(self) -> SphereArrays:
        """The scene's spheres as NumPy's shading reads them (:meth:`at`), made where first asked: a gradient
        shades by the kernel alone (:meth:`kernel_at`)."""
        return SphereArrays(self.scene, np.float64)

    def at(self, s) -> np.ndarray:
        """The radiance at the rays ``s`` (``(K, 2)`` slopes): ``(K, 3)``.

        The nearest hit is the report's loop ("we simply iterate through every
        object in our universe ... render only point with the closest
        non-negative Z", the numerics' hit per sphere), and the shading is
        :func:`reference.numpy_backend.radiance.shade` at those hits.
        """
        return self.on(s, *self.front(s))

    def front(self, s):
        """The nearest hit's ``z`` and sphere (-1 for none) at the rays ``s``."""
        z = np.full(len(s), np.inf)
        ids = np.full(len(s), -1)
        for j in range(self.spheres.count):
            candidate = self.numerics.hit(s[:, 0], s[:, 1], *self.spheres.center64[j], self.spheres.radius64[j])
            closer = candidate < z
            z, ids = np.where(closer, candidate, z), np.where(closer, j, ids)
        return z, ids

    def on(self, s, z, ids) -> np.ndarray:
        """The radiance at the rays ``s`` as if they met the spheres ``ids`` at ``z`` (``(K, 3)``, 0 where
        ``ids`` is -1): :func:`reference.numpy_backend.radiance.shade`."""
        out = np.zeros((len(s), 3))
        hit = ids >= 0
        if hit.any():
            out[hit] = shade(np.ascontiguousarray(s[hit, 0]), np.ascontiguousarray(s[hit, 1]), z[hit], ids[hit],
                             self.scene, self.spheres, self.numerics)
        return out * self.scale

    def kernel_values(self, T64) -> dict:
        """The scene's values as :func:`reference.drjit_backend.kernel.radiance_at` reads them, made at the
        first call in these types."""
        if T64 not in self._kernel:
            self._kernel[T64] = radiance_values(self.scene, T64)
        return self._kernel[T64]

    def kernel_at(self, s, T64, forced=None):
        """:meth:`at` by the drjit kernel (:func:`reference.drjit_backend.kernel.radiance_at`, in float64): the
        same nearest hits and shading in one compiled launch, where NumPy's cost grows with the points and
        the spheres. ``forced = (z, ids)`` (per ray): the shading as if the rays whose ``ids`` is not -1 met
        that sphere at that ``z`` (:meth:`on`). Returns the radiance ``(K, 3)``, and the nearest hit's ``z``
        and sphere (-1 for none)."""
        if len(s) == 0:
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64)
        sx, sy = aligned(T64.Float, s[:, 0]), aligned(T64.Float, s[:, 1])
        radiance, z, ids = radiance_at(self.kernel_values(T64), sx, sy,
                                       forced=None if forced is None else _forced(T64, *forced))
        dr.eval(*radiance, z, ids)
        return (np.stack([c.numpy() for c in radiance], axis=1) * self.scale, z.numpy(),
                ids.numpy().view(np.int32))  # 0xFFFFFFFF: -1

    def launch_derivatives(self, corrected, T64):
        """The radiance's derivative in ``z`` at the rays ``corrected`` (:func:`z_derivative` of the kernel's
        shading at ``z + NUDGE z``, ``z - NUDGE z`` and ``z``, ``z`` their nearest hits'): one launch of the
        shading for the three sets of rays, and one of the differences, launched and not waited for. Returns
        the Dr.Jit arrays of the derivatives ``(r, g, b)`` and of the nearest sphere (``0xFFFFFFFF`` for none),
        for :func:`on_host`; ``None`` where there are no rays."""
        n = len(corrected)
        if n == 0:
            return None
        sx, sy = aligned(T64.Float, corrected[:, 0]), aligned(T64.Float, corrected[:, 1])
        lane, width = dr.arange(T64.UInt, 3 * n), dr.opaque(T64.UInt, n)  # opaque: one kernel
        ray = dr.select(lane < width, lane, dr.select(lane < 2 * width, lane - width, lane - 2 * width))
        nudge = dr.select(lane < width, T64.Float(NUDGE), dr.select(lane < 2 * width, T64.Float(-NUDGE), T64.Float(0)))
        radiance, z, ids = radiance_at(self.kernel_values(T64), dr.gather(T64.Float, sx, ray),
                                       dr.gather(T64.Float, sy, ray), nudge)
        dr.eval(*radiance, z, ids)
        scale = dr.opaque(T64.Float, self.scale)

        def lanes(first):  # the scaled radiance at the n lanes from ``first``
            index = dr.arange(T64.UInt, n) + first
            return [dr.gather(T64.Float, c, index) * scale for c in radiance], index

        (plus, index), (minus, _), (at, _) = (lanes(first) for first in (0, width, 2 * width))
        derivative = z_derivative(plus, at, minus, NUDGE * dr.gather(T64.Float, z, index), DRJIT)
        near = dr.gather(T64.UInt, ids, index)
        dr.eval(*derivative, near)
        return (*derivative, near)

    def kernel_derivatives(self, corrected, T64):
        """:meth:`launch_derivatives`, waited for: the derivatives ``(K, 3)`` and the nearest sphere (-1 for
        none)."""
        return on_host(self.launch_derivatives(corrected, T64))


def on_host(launched):
    """:meth:`Shading.launch_derivatives`' arrays on the host, when their kernels are done: the derivatives
    ``(K, 3)`` and the nearest sphere (-1 for none)."""
    if launched is None:
        return np.zeros((0, 3)), np.zeros(0, np.int32)
    *derivative, near = launched
    return np.stack([c.numpy() for c in derivative], axis=1), near.numpy().view(np.int32)  # 0xFFFFFFFF: -1


def _forced(T64, z, ids):
    """:func:`reference.drjit_backend.kernel.radiance_at`'s ``forced`` hits from NumPy's ``z`` and ``ids``
    (-1: none)."""
    return aligned(T64.Float, np.asarray(z, np.float64)), aligned(T64.UInt, np.asarray(ids, np.int64).astype(np.uint32))


#: Which of a :class:`Curve`'s spheres it lies on, by kind (:func:`sides`, :func:`_visible`; a silhouette lies
#: on none: its sphere's side is shaded at its tangency point, :func:`jump_points`).
ON = {"silhouette": slice(0, 0), "intersection": slice(0, 2), "shadow": slice(1, 2), "band": slice(0, 1),
      "terminator": slice(0, 1)}
#: The most times :func:`sides` quarters a point's distance.
SIDE_ROUNDS = 40


def sides(curve: Curve, s, normal, side: float, spheres) -> np.ndarray:
    """The jumps' distance from ``curve`` at its points ``s`` (its ``normal`` there): ``side``, quartered
    until the rays on either side meet every sphere of ``spheres`` (the scene's) that the curve lies on
    (:data:`ON`; the discriminant > 0, at most :data:`SIDE_ROUNDS` times).

    A curve on a sphere that ends at the sphere's silhouette (a band's edge, a shadow's edge or a
    terminator that crosses the rim, a circle where two spheres meet) has its image tangent to the
    silhouette there. Over a stretch next to the end, a point ``side`` along the curve's normal lies past
    the silhouette, where the sphere is not hit: its jump was taken as 0, and a junction placed where
    that stretch ends (a band's edge crossing the rim at 20 degrees lost 0.1 % of its part of a radius'
    gradient, whatever the nodes: 5 % of a gradient whose parts cancel, against the pixel integrals'
    differences).

    A band's edge on a sphere at ``z = 4`` of radius 1, whose rim is at ``x = tan(asin(1/4)) = 0.2581989``
    along ``y = 0``: at its middle, and 4e-7 inside the rim, where a quarter of 1e-6 stays inside.

    >>> from types import SimpleNamespace as Sphere
    >>> band = Curve("band", (0,), None, None, None, *[None] * 7)
    >>> s, normal = np.array([[0.0, 0.0], [0.2581984897, 0.0]]), np.array([[1.0, 0.0], [1.0, 0.0]])
    >>> sides(band, s, normal, 1e-6, [Sphere(center=(0.0, 0.0, 4.0), radius=1.0)]).tolist()
    [1e-06, 2.5e-07]
    """
    out = np.full(len(s), float(side))
    on = [spheres[j] for j in curve.spheres[ON[curve.kind]]]
    for _ in range(SIDE_ROUNDS if on else 0):
        past = np.zeros(len(s), bool)
        for sphere in on:
            for sign in (1, -1):
                p = s + sign * out[:, None] * normal
                with np.errstate(invalid="ignore"):  # a node off its curve has no normal: its jump is 0
                    past |= edges.discriminant(*_camera_ray(p[:, 0], p[:, 1]), sphere.center, sphere.radius) <= 0
        if not past.any():
            break
        out[past] /= 4
    return out


def jump_points(s, normal, side, rim, owner):
    """The rays whose radiance gives the jump across a curve at its points ``s`` (:func:`jumps`), and their
    forced hits ``(z, ids)`` (-1: none; :meth:`Shading.kernel_at`): ``side`` (one, or per point: :func:`sides`)
    along the curve's ``normal`` on either side, and where ``rim`` (per point: the ``z`` of a silhouette's
    tangency point on the sphere ``owner``, NaN off a silhouette) is finite, the point itself, shaded at the
    tangency point."""
    curved = np.flatnonzero(np.isfinite(rim))
    side = np.broadcast_to(np.asarray(side, np.float64), len(s))[:, None]
    rays = np.concatenate([s + side * normal, s - side * normal, s[curved]])
    z, ids = np.zeros(len(rays)), np.full(len(rays), -1)
    z[2 * len(s):], ids[2 * len(s):] = rim[curved], owner[curved]
    return rays, (z, ids)


def jumps(radiance, silhouette):
    """The jump of the radiance across the curve, ``L(F > 0) - L(F < 0)``, ``(K, 3)``, from the radiance at
    :func:`jump_points`.

    On a sphere's side of its silhouette (``F > 0`` where ``silhouette``) the
    radiance's limit is the shading at the tangency point itself (the ray
    along the curve, shaded at the curve's point on its sphere:
    :func:`jump_points`). Near the curve the normal turns as the square root of
    the distance ``e`` to it, and the image of a band's edge, a terminator or a
    shadow's edge on the sphere is tangent to the silhouette where it crosses
    the rim: at a distance ``e`` the band, or the light, can be another than
    the rim's for a stretch of the curve that goes as ``sqrt(e)``. An
    extrapolation from the radiance at ``e`` and ``4e`` (``2 L(e) - L(4e)``)
    placed the junction there up to a sixteenth of a pixel away (2 % of a
    pixel). Every other side is smooth up to the curve (the other side of a
    silhouette, either side of the other curves), and its radiance at ``e`` is
    ``L0 + O(e)``.
    """
    k = len(silhouette)
    curved = np.flatnonzero(silhouette)
    plus, minus = radiance[:k].copy(), radiance[k:2 * k]
    plus[curved] = radiance[2 * k:]
    return plus - minus


#: Rounds of the search that places a junction along a curve, each cutting its interval in :data:`SECTIONS`
#: (to a node's arc over 256): one round of 256 places it as two of 16 do, in one shading call instead of two
#: (the points are few; a call's cost is its own).
ROUNDS = 1
SECTIONS = 256


def _narrowed(lo, hi, past):
    """One round of a search that cuts each interval ``[lo, hi]`` in :data:`SECTIONS`: ``past(phi)`` tells,
    for the cuts' angles ``phi`` (``(P, SECTIONS - 1)``), which lie past the place sought. Returns the piece
    that holds it, from the last cut before the first one past it (none past: the last piece)."""
    phi = lo[:, None] + (hi - lo)[:, None] * (np.arange(1, SECTIONS) / SECTIONS)
    beyond = past(phi)
    first = np.where(beyond.any(axis=1), np.argmax(beyond, axis=1), phi.shape[1])
    return lo + (hi - lo) * first / SECTIONS, lo + (hi - lo) * (first + 1) / SECTIONS


def junction_pairs(curve, jump):
    """The pairs ``(q, q + 1)`` of neighbouring nodes between which the jump itself jumps: where its change is
    above 3 times that over both neighbouring pairs (a smooth but steep jump changes alike over neighbouring
    pairs) and above ``1e-6`` of the largest jump; and both pairs around a node whose jump differs from both
    its neighbours', each change above 3 times that over the pair beyond it (two junctions within a node's
    arcs: a silhouette's background passing from one sphere to another and back, where a third sphere's
    silhouette and shadow meet it, a 2 % error in a pixel); and every pair of a run of up to
    :data:`NARROW` neighbouring pairs, each change above 3 times those over the pairs just outside the run
    (a feature a few nodes wide between two junctions: where a silhouette's background is, for two nodes,
    a sphere that meets it, whose radiance turns as the square root of the distance to its own silhouette,
    a 1 % error in a pixel). Returns the ``q``."""
    steps = np.linalg.norm(np.diff(jump, axis=0), axis=1)
    if len(steps) < 3:
        return np.zeros(0, np.int64)
    neighbours = curve.neighbours
    left = np.concatenate([[0.0], steps[:-1]])
    right = np.concatenate([steps[1:], [0.0]])
    big = neighbours & (steps > 1e-6 * np.abs(jump).max())
    single = big & (steps > 3 * np.maximum(left, right))
    spike = big[:-1] & big[1:] & (steps[:-1] > 3 * left[:-1]) & (steps[1:] > 3 * right[1:])
    found = single | np.concatenate([spike, [False]]) | np.concatenate([[False], spike])
    for size in range(3, min(NARROW, len(steps)) + 1):  # the runs of ``size`` pairs from each q
        count = len(steps) - size + 1
        run = np.stack([steps[start:start + count] for start in range(size)])
        runs = np.all(np.stack([big[start:start + count] for start in range(size)]), axis=0) & (
            run.min(axis=0) > 3 * np.maximum(left[:count], right[size - 1:]))
        for start in range(size):
            found[start:start + count] |= runs
    return np.flatnonzero(found)


#: The longest run of neighbouring pairs that :func:`junction_pairs` takes whole.
NARROW = 4


def junctions(shading, found, pairs, side, T64):
    """The angle of each junction, for every curve at once: ``pairs`` holds per curve ``(q, normal, jump)``,
    the left nodes, the normal and the nodes' jumps. Each round cuts each junction's interval in
    :data:`SECTIONS` and keeps the piece where the jump (at one distance: only which of the two it is nearer
    matters; 0 where :func:`_visible` says the curve is not seen) passes from the left node's to the
    right's: one shading call per round for every junction, as a bisection of ``ROUNDS log2(SECTIONS)``
    steps places it.

    Returns per curve the junctions' angles, and the first round's cuts: their ray slopes ``(P, SECTIONS - 1,
    2)`` and jumps ``(P, SECTIONS - 1, 3)`` (:func:`boundary_loss` integrates each junction's interval by
    them, :func:`_by_cuts`)."""
    curve_of = np.concatenate([np.full(len(q), c) for c, (q, _, _) in enumerate(pairs)])
    if len(curve_of) == 0:
        return [np.zeros(0) for _ in pairs], [(np.zeros((0, SECTIONS - 1, 2)), np.zeros((0, SECTIONS - 1, 3)))
                                              for _ in pairs]
    lo = np.concatenate([found[c].phi[q] for c, (q, _, _) in enumerate(pairs)])
    hi = np.concatenate([found[c].phi[q + 1] for c, (q, _, _) in enumerate(pairs)])
    normal = np.concatenate([n[q] for q, n, _ in pairs])
    left = np.concatenate([j[q] for q, _, j in pairs])
    right = np.concatenate([j[q + 1] for q, _, j in pairs])
    cuts = []

    def past(phi):  # (P, SECTIONS - 1): the cuts on the right node's side
        s, rim, owner = np.empty(phi.shape + (2,)), np.full(phi.shape, np.nan), np.full(phi.shape, -1)
        normals, distance = np.repeat(normal, phi.shape[1], axis=0).reshape(phi.shape + (2,)), np.empty(phi.shape)
        for c in np.unique(curve_of):
            mine = curve_of == c
            points = found[c].points_at(phi[mine].ravel())
            s[mine] = edges.project(points).reshape(-1, phi.shape[1], 2)
            distance[mine] = sides(found[c], s[mine].reshape(-1, 2), normals[mine].reshape(-1, 2), side,
                                   shading.scene.spheres).reshape(-1, phi.shape[1])
            if found[c].kind == "silhouette":  # its sphere's side shaded at the tangency point (:func:`jumps`)
                rim[mine], owner[mine] = points[:, 2].reshape(-1, phi.shape[1]), found[c].spheres[0]
        here, (inner, outer) = _jumps_at(shading, s.reshape(-1, 2), normals.reshape(-1, 2), distance.ravel(),
                                         rim.ravel(), owner.ravel(), T64)
        here = here.reshape(phi.shape + (3,))
        seen = np.zeros(phi.shape, bool)
        for c in np.unique(curve_of):
            mine = np.repeat(curve_of == c, phi.shape[1])
            seen.ravel()[mine] = _visible(found[c], inner[mine], outer[mine])
        here = np.where(seen[..., None], here, 0.0)
        cuts.append((s, here))
        return ~(np.linalg.norm(here - left[:, None], axis=2) <= np.linalg.norm(here - right[:, None], axis=2))

    for _ in range(ROUNDS):
        lo, hi = _narrowed(lo, hi, past)
    phi = (lo + hi) / 2
    s, here = cuts[0]  # the first round's
    return ([phi[curve_of == c] for c in range(len(pairs))],
            [(s[curve_of == c], here[curve_of == c]) for c in range(len(pairs))])


def _jumps_at(shading, s, normal, side, rim, owner, T64):
    """The jumps across a curve at its points ``s`` (:func:`jumps`) as at its nodes (:func:`shade_boundary`):
    the kernel's radiance (:meth:`Shading.kernel_at`) at :func:`jump_points`, ``side`` along its ``normal``
    either way, and where ``rim`` (per point) is finite, a silhouette's tangency point's ``z`` on the sphere
    ``owner``, that side shaded at the tangency point itself. Returns the jumps ``(K, 3)``, and the nearest
    sphere on the ``F > 0`` side and on the other (-1 for none)."""
    rays, forced = jump_points(s, normal, side, rim, owner)
    radiance, z, front = shading.kernel_at(rays, T64, forced=forced)
    return jumps(radiance, np.isfinite(rim)), (_tangent_side(front, z, rim, owner), front[len(s):2 * len(s)])


def _tangent_side(front, z, rim, owner):
    """The nearest hit on each point's ``F > 0`` side, from the hits as found at :func:`jump_points`' rays
    (``front``, ``z``), a silhouette's taken at its tangency point as its shading is (:func:`jumps`): its
    sphere ``owner``, unless the point's own ray meets another sphere before the tangency point's ``z``
    (``rim``). Judged at the side's ray instead, whose near hit lies closer by the square root of the sides'
    distance, the place where a silhouette passes into a sphere that it meets was off by a hundredth of a
    radian along it (0.3 % of a radius' gradient, against the visible area's, as a polygon)."""
    k = len(rim)
    plus = front[:k].copy()
    curved = np.flatnonzero(np.isfinite(rim))
    found, depth = front[2 * k:], z[2 * k:]  # each silhouette point's own ray: its nearest hit as found
    plus[curved] = np.where((found == owner[curved]) | (found < 0) | (depth >= rim[curved]), owner[curved], found)
    return plus


# --- the boundary term ------------------------------------------------------------------------------


@dataclass
class Boundary:
    """What the boundary term and the silhouette correction need of the scene and not of the loss.

    :func:`boundary_points` makes the geometry (``curves``; per curve ``normals``, ``(ok,
    norm, normal)``: whether a node is on its curve, ``|grad_s F|`` and the unit
    normal; ``windows``, the correction's points per sphere, ``(k, s, weight,
    i, j)``), with small kernels of its own; :func:`shade_boundary` the radiance
    (``jumps``, per curve ``(q, jump)``: the left nodes of the junctions, the
    nodes' jumps); :func:`place_junctions` the junctions' angles per curve, and
    the cuts of their intervals (``cuts``, per curve their ray slopes and jumps, :func:`junctions`);
    :func:`shade_correction` the radiance's derivative
    in ``z`` at the windows' points, all windows' in order (``derivatives``,
    :meth:`Shading.launch_derivatives`' arrays, read by :func:`on_host`).
    """

    moved: CameraSpaceScene
    side: float  # the jumps' distance from a curve (:data:`SIDE` of a pixel), in slopes
    curves: list[Curve]
    normals: list[tuple]
    windows: list[tuple]
    jumps: list[tuple] | None = None
    junctions: list[np.ndarray] | None = None
    cuts: list[np.ndarray] | None = None
    derivatives: tuple | None = None


def boundary_points(moved, fixed, T64, spheres: set, lights: set, samples: int) -> Boundary:
    """The curves of ``moved`` that move with ``spheres`` or ``lights``, their normals, and the silhouette
    correction's points (:class:`Boundary`); ``fixed`` the camera-space geometry (:class:`Geometry`) without
    gradients."""
    side = SIDE * math.sqrt(edges.pixel_area(moved.camera))
    found = curves(moved, spheres, lights)
    launched = []
    for curve in found:  # one curve at a time: each curve's kernels its own (see :func:`_settled`)
        sx, sy = aligned(T64.Float, curve.s[:, 0]), aligned(T64.Float, curve.s[:, 1])
        dr.enable_grad(sx, sy)
        F = FUNCTIONS[curve.kind](sx, sy, fixed, curve)
        dr.backward(F, flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)
        launched.append((dr.grad(sx), dr.grad(sy), dr.detach(F)))
        dr.eval(*launched[-1])  # launched, not waited for: the host makes the correction's points meanwhile
    shadows = [curve for curve in found if curve.kind == "shadow"]
    windows = correction_points(moved, spheres, samples, shadows)
    normals = []
    for curve, (gx, gy, F) in zip(found, launched):
        gradient = np.stack([gx.numpy(), gy.numpy()], axis=1)
        norm = np.linalg.norm(gradient, axis=1)
        # a node is on the curve where F is 0 to well within the sides' distance (on a hidden stretch, such as
        # a terminator on the sphere's far side, F of the front hit is not 0: the jump there is 0)
        ok = np.isfinite(norm) & (norm > 0) & (np.abs(F.numpy()) <= 0.1 * side * norm)
        norm = np.where(ok, norm, 1)
        normals.append((ok, norm, gradient / norm[:, None]))
    return Boundary(moved, side, found, normals, windows)


def shade_boundary(found: Boundary, shading: Shading, T64) -> Boundary:
    """``found`` with the jumps along every curve, by the kernel's nearest hits and shading
    (:meth:`Shading.kernel_at`, one launch), and the left nodes of its junctions (:func:`junction_pairs`)."""
    curves_ = found.curves
    # per node, on a silhouette its tangency point's z on its sphere (NaN elsewhere), and the curve's sphere
    rim = np.concatenate([curve.points_at(curve.phi)[:, 2] if curve.kind == "silhouette"
                          else np.full(len(curve.s), np.nan) for curve in curves_] or [np.zeros(0)])
    sphere = np.concatenate([np.full(len(curve.s), curve.spheres[0]) for curve in curves_] or [np.zeros(0, np.int64)])
    side = np.concatenate([sides(curve, curve.s, normal, found.side, found.moved.spheres)
                           for curve, (_, _, normal) in zip(curves_, found.normals)] or [np.zeros(0)])
    jumping, rims = jump_points(np.concatenate([curve.s for curve in curves_] or [np.zeros((0, 2))]),
                                np.concatenate([normal for _, _, normal in found.normals] or [np.zeros((0, 2))]),
                                side, rim, sphere)
    silhouette = np.isfinite(rim)
    radiance, z, front = shading.kernel_at(jumping, T64, forced=rims)
    pairs = []
    ends = np.cumsum([len(curve.s) for curve in curves_])[:-1]
    k = len(silhouette)  # the nearest hit just on either side of each node
    beside = zip(np.split(_tangent_side(front, z, rim, sphere), ends), np.split(front[k:2 * k], ends))
    for curve, (ok, _, _), jump, (inner, outer) in zip(curves_, found.normals,
                                                       np.split(jumps(radiance, silhouette), ends), beside):
        jump = np.where((ok & _visible(curve, inner, outer))[:, None], jump, 0.0)
        pairs.append((junction_pairs(curve, jump), jump))
    return replace(found, jumps=pairs)


def shade_correction(found: Boundary, shading: Shading, T64) -> Boundary:
    """``found`` with the radiance's derivative in ``z`` at the correction's points
    (:meth:`Shading.launch_derivatives`, in the report's numerics, the correction's), launched and not
    waited for: after the junctions' search, whose shading would wait for it, its kernels run while the host
    makes the curves' coefficients (:func:`boundary_loss`), and :func:`silhouette_correction` reads them. One
    launch for these rays and the jumps' took half as long again as the two apart, the forced hits read in
    every lane; waited for at once, they were 5 % of a gradient."""
    derivative = shading if shading.scene.render.numerics == "report" else Shading(found.moved, "report")
    corrected = np.concatenate([s for _, s, _, _, _ in found.windows] or [np.zeros((0, 2))])
    return replace(found, derivatives=derivative.launch_derivatives(corrected, T64))


#: The correction's step in ``z`` for the radiance's derivative there (:func:`z_derivative`), in ``z``.
NUDGE = 1e-7


def z_derivative(plus, at, minus, step, ops=NUMPY):
    """The radiance's derivative in ``z`` from its values at ``z + step``, ``z`` and ``z - step`` (each a tuple
    of the channels ``(r, g, b)``): the central difference, or where the two one-sided differences disagree
    by more than half their magnitudes (summed over the channels), the smaller of them. ``ops``: NumPy's or
    Dr.Jit's (the kernel's, :meth:`Shading.kernel_derivatives`).

    The radiance jumps where a point's normal crosses a stripe band's edge or it passes into a shadow;
    within a step of that (1e-7 of ``z``), the central difference is the jump over twice the step, which a
    point of the correction's weight carried to its sum (a point a hundred-thousandth of a pixel from a band
    edge moved a pixel's correction ten times over). The side away from the jump is smooth.

    >>> at, minus, step = np.array([2.0]), np.array([1.0]), np.array([1.0])
    >>> z_derivative((np.array([3.0]), at, at), (at, at, at), (minus, at, at), step)[0].tolist()
    [1.0]
    >>> z_derivative((np.array([9.0]), at, at), (at, at, at), (minus, at, at), step)[0].tolist()  # a jump ahead
    [1.0]
    """
    ahead = [p - a for p, a in zip(plus, at)]
    behind = [a - m for a, m in zip(at, minus)]
    size_ahead = ops.abs(ahead[0]) + ops.abs(ahead[1]) + ops.abs(ahead[2])
    size_behind = ops.abs(behind[0]) + ops.abs(behind[1]) + ops.abs(behind[2])
    apart = [ops.abs(a - b) for a, b in zip(ahead, behind)]
    jumped = apart[0] + apart[1] + apart[2] > (size_ahead + size_behind) / 2
    smooth_ahead = size_ahead <= size_behind
    return tuple(ops.where(jumped, ops.where(smooth_ahead, a, b) / step, (p - m) / (2 * step))
                 for a, b, p, m in zip(ahead, behind, plus, minus))


def _visible(curve: Curve, plus, minus) -> np.ndarray:
    """Whether each node of ``curve`` is seen, from the nearest hits just on its ``F > 0`` side (``plus``) and
    on the other (``minus``): each is a sphere the curve lies on (a shadow edge's receiver, either of two that
    meet, the sphere of a band's edge or of a terminator; a silhouette's sphere on its inner side alone).

    Elsewhere either a nearer sphere hides the curve (a shadow edge also its own blocker), and the radiance on
    either side is the hiding sphere's, whose difference over the sides' distance is no jump (a hidden
    sphere's centre took a gradient of 1e-6 from it); or one side passes a silhouette, where a curve on a
    sphere meets its edge, and the difference is that silhouette's jump, which its own curve carries (a
    terminator's last node a millionth of a pixel inside the silhouette moved one pixel's derivative by
    3 %). The jump there is 0."""
    own = np.array(curve.spheres if curve.kind == "silhouette" else curve.spheres[ON[curve.kind]])
    seen = np.any(plus[:, None] == own, axis=1)  # a curve lies on one or two spheres: NumPy's isin is slower
    return seen if curve.kind == "silhouette" else seen & np.any(minus[:, None] == own, axis=1)


def place_junctions(found: Boundary, shading: Shading, T64) -> Boundary:
    """``found`` with the angle of each junction along its curves (:func:`junctions`: one launch of the
    kernel's shading, :meth:`Shading.kernel_at`)."""
    pairs = [(q, normal, jump) for (q, jump), (_, _, normal) in zip(found.jumps, found.normals)]
    placed, cuts = junctions(shading, found.curves, pairs, found.side, T64) if pairs else ([], [])
    return replace(found, junctions=placed, cuts=cuts)


def boundary_loss(found: Boundary, values, image_grad: np.ndarray, T64, settle=None):
    """A Dr.Jit scalar of value 0 whose gradient is the boundary term of the loss's.

    Per node ``q`` of a curve, the coefficient ``sum_pieces g_p . [L]_q
    w_piece / (|grad_s F| |p|)`` (``g_p`` the loss's derivative with respect
    to pixel ``p``, the pieces the node's arc cut by the pixels' boxes) times
    ``F(s_q; theta) - detach(F)``: its gradient is the node's share of
    ``sum_p g_p (1/|p|) int [L] v dl``. Between the two nodes of a junction (:func:`junctions`) the jump
    is integrated by the cuts of its search instead (:func:`_by_cuts`).

    Parameters
    ----------
    found : Boundary
        The curves and their radiance (:func:`shade_boundary`).
    values
        The camera-space geometry (:class:`Geometry`) carrying the fields' gradients.
    image_grad : (N, M, 3) array
        The loss's derivative with respect to each pixel, render orientation.
    T64 : Types
        The float64 types of the device.
    settle : callable, optional
        Evaluates the fields' gradients: each curve's term is then
        differentiated in turn (:func:`_settled`), and the scalar returned is 0
        with no gradient left.
    """
    camera = found.moved.camera
    area = edges.pixel_area(camera)
    padded = _padded(image_grad)
    total = T64.Float(0)
    for curve, (ok, norm, _), (q, jump), cut in zip(found.curves, found.normals, found.jumps, found.cuts):
        weight = np.linalg.norm(curve.end - curve.start, axis=1)
        seen = _seen(padded, curve.pieces)  # the loss's weight of the node's arc
        coefficient = np.einsum("kc,kc->k", seen, jump) * weight / (norm * area)
        if len(q):
            _by_cuts(coefficient, curve, q, jump, cut, padded, norm, area, camera)
        coefficient = np.where(ok, coefficient, 0.0)
        used = np.flatnonzero(coefficient)
        if len(used) == 0:
            continue
        sx, sy = aligned(T64.Float, curve.s[used, 0]), aligned(T64.Float, curve.s[used, 1])
        F = FUNCTIONS[curve.kind](sx, sy, values, curve)
        total = _settled(total + dr.sum(aligned(T64.Float, coefficient[used]) * (F - dr.detach(F))), settle)
    return total


def _by_cuts(coefficient, curve, q, jump, cut, padded, norm, area, camera):
    """Adds to the nodes' ``coefficient`` each junction's interval ``[phi_q, phi_q+1]`` integrated by the
    jumps at its :data:`SECTIONS` - 1 cuts (``cut``, their ray slopes and jumps from :func:`junctions`' first
    round) and the two nodes: a trapezoid per section, each cut by the pixels' boxes, and each half of the
    interval given to its node (the velocity there is the node's) in place of that node's own jump over it.

    The jump switches within a section (a 256th of a node's arc). What lies between the nodes comes in
    whole: a stretch narrower than a node's arc whose jump is neither node's (where a silhouette comes out
    of a sphere that it meets, its background is that sphere for a few thousandths of a pixel, seen by no
    node: 0.6 % of a pixel), and a jump that turns steeply beside the junction (a background sphere near its
    own silhouette, whose radiance turns as the square root of the distance: given the next node's jump, the
    stretch between the junction and the arcs' common end left a pixel 0.33 % off; ``tests/test_edges.py``)."""
    cut_s, cut_jump = cut
    values = np.concatenate([jump[q][:, None], cut_jump, jump[q + 1][:, None]], axis=1)  # (P, S + 1, 3)
    points = np.concatenate([curve.s[q][:, None], cut_s, curve.s[q + 1][:, None]], axis=1)
    a, b = points[:, :-1].reshape(-1, 2), points[:, 1:].reshape(-1, 2)
    g = _seen(padded, edges.pixel_pieces(a, b, camera)).reshape(len(q), SECTIONS, 3)
    length = np.linalg.norm(b - a, axis=1).reshape(len(q), SECTIONS)
    mean = (values[:, :-1] + values[:, 1:]) / 2
    part = np.einsum("psc,psc->ps", g, mean) * length
    half = SECTIONS // 2
    np.add.at(coefficient, q, part[:, :half].sum(axis=1) / (norm[q] * area))
    np.add.at(coefficient, q + 1, part[:, half:].sum(axis=1) / (norm[q + 1] * area))
    # the nodes' own halves of the interval, taken away
    for node, (x, y) in ((q, (points[:, 0], points[:, half])), (q + 1, (points[:, half], points[:, -1]))):
        g = _seen(padded, edges.pixel_pieces(x, y, camera))
        np.subtract.at(coefficient, node, np.einsum("kc,kc->k", g, jump[node]) * np.linalg.norm(y - x, axis=1)
                       / (norm[node] * area))


def _seen(padded, pieces):
    """The loss's weight of chords cut by the pixels' boxes (``pieces``, from
    :func:`reference.equations.edges.pixel_pieces`): per chord, ``sum_pieces g_p fraction`` over ``padded``
    (:func:`_padded`), ``(K, 3)``."""
    i, j, fraction = pieces
    return np.einsum("kpc,kp->kc", _pixels(padded, i, j), fraction)


def _pixels(padded, i, j):
    """``padded[i, j]``, by ``np.take`` of the flattened pixels: NumPy's indexing of rows of three by two
    index arrays took three to four times as long."""
    return padded.reshape(-1, 3).take(i * padded.shape[1] + j, axis=0)


def _padded(image_grad):
    """``image_grad`` with a row ``N`` and a column ``M`` of zeros: the index of a point outside the image."""
    padded = np.zeros((image_grad.shape[0] + 1, image_grad.shape[1] + 1, 3))
    padded[:-1, :-1] = image_grad
    return padded


def _settled(total, settle):
    """With ``settle`` (a function that evaluates the fields' gradients), ``total``'s gradient taken now, one
    curve at a time: each curve's kernels are then its own, of its kind's code, whatever the curves' sizes
    (evaluated together, curves of one size would share a kernel, and a change of geometry would compile
    new ones). Returns what is left to differentiate."""
    if settle is None or not dr.grad_enabled(total):
        return total
    dr.backward(total, flags=dr.ADFlag.ClearInterior)  # keep the graph: the fields' values serve the next curve
    settle()
    return dr.zeros(type(total), 1)


#: Gauss-Legendre nodes per piece of a line in :func:`silhouette_correction` (the pieces cut wherever the
#: integrand jumps or bends; their integrand includes the share :func:`_taper`, a polynomial of degree 5 in
#: the distance: 3 nodes and :data:`GAUSS_Y` lines give the integral of 8 times both to 3e-3,
#: ``tests/test_edges.py``).
GAUSS = 3
#: How far from a silhouette, in pixels, :func:`silhouette_correction`'s share tapers to 0: the lattice sums
#: the rest, whose scale is this (at 2 pixels, the L2 radius of ``tests/test_edges.py`` moved by 2.6 % from
#: 8^2 samples to 32^2; at 3, by 0.5 %).
NEAR = 3.0
#: Gauss-Legendre lines in ``y`` per piece of a row of pixels, in ``theta`` (:func:`correction_points`).
GAUSS_Y = 6


def correction_points(moved, spheres: set, samples: int, shadows: list = ()) -> list:
    """The points of :func:`silhouette_correction` near the silhouettes of the spheres ``spheres``, per sphere
    ``(k, s, weight, i, j)``: the rays ``s`` (``(K, 2)``), each one's weight in its pixel ``(i, j)``.

    The lattice's points within :data:`NEAR` pixels of each root of ``Q`` along their line (constant ``y``),
    weighted ``-1/(S^2 sqrt(Q))`` times the share :func:`_taper`: that share of the interior term's sum there,
    taken away. In its place the integral of the same share over each pixel: along lines of constant ``y`` in
    ``[y0, y1]`` (the silhouette's bottom and top), the Gauss-Legendre nodes in ``t`` of each piece of the
    windows (:data:`GAUSS`, their weights those of ``(1/width) int_a^c dx/sqrt(Q)`` times the line's share and
    the taper's), the pieces cut at the pixels' edges and where the line crosses a kink of the radiance
    (:func:`kinks`), another sphere's silhouette or the circle where another sphere meets this one, and kept
    within half a specular lobe (:func:`_lobe`); the lines at Gauss-Legendre nodes in ``theta`` (:data:`GAUSS_Y`, each line's
    share ``(1/width) dy``), ``y = c - h cos(theta)`` on each piece of ``[y0, y1]`` cut at the rows' edges,
    where the silhouette crosses a column's edge, and where a kink meets the silhouette or is tangent to the
    lines. Not the lattice's lines: a line's ``int dx/sqrt(Q)`` over its chord is ``pi/sqrt(alpha)`` however
    short the chord, so across the lines it jumps from that to 0 at the top and bottom, and a pixel's part of
    it goes as a square root of ``y`` where the chord's end crosses the pixel's column; the lattice's lines
    summed it with an error of up to a line's share there.
    """
    camera = moved.camera
    n, m = camera.resolution
    xs, ys = camera_rays.ray_slopes(camera, samples, np.float64)
    width = camera.field_of_view / (n * camera.focal_length)  # a pixel, in slopes
    edge = camera.field_of_view / (2 * camera.focal_length)
    nodes, gauss_weights = _gauss_legendre(GAUSS)
    out = []
    for k in sorted(spheres):
        (A, B, C), r = moved.spheres[k].center, moved.spheres[k].radius
        if not _in_front(moved.spheres[k]):
            continue
        D = A * A + B * B + C * C - r * r
        alpha = D - A * A

        lattice = np.flatnonzero(_chord((A, B, C), r, ys)[1] > 0)
        if len(lattice) == 0:
            continue
        y0, y1 = _extent((A, B, C), r)
        planes, lobe = kinks(moved, k), _lobe(moved, k)
        received = [c for c in shadows if c.spheres[1] == k]
        near = _meeting(moved, k)
        y_lines, share_lines, row_lines = _lines_across(moved, k, planes, (y0, y1), width, (y1 - y0) / 2 * lobe / 2,
                                                        received, near)
        inside = (row_lines >= 0) & (row_lines < m) & (share_lines > 0)
        # the lines: the lattice's (its points, weighted -1/(S^2 sqrt(Q))), then the Gauss-Legendre lines
        # (their exact integrals in x, each weighted its share (1/width) dy)
        y = np.concatenate([ys[lattice], y_lines[inside]])
        share = np.concatenate([np.zeros(len(lattice)), share_lines[inside]])
        row_of = np.concatenate([lattice // samples, row_lines[inside]]).astype(np.int64)
        on_lattice = np.arange(len(y)) < len(lattice)
        middle, half = _chord((A, B, C), r, y)
        half = np.where(np.isnan(half), 0.0, half)  # 0 where a line at the top or bottom just misses, by a rounding
        x0, x1 = middle - half, middle + half
        reach = NEAR * width
        # both windows of every line, and the pixels each may reach: the piece of [lo, hi] in the offset-th
        # pixel from the one holding lo, one entry per (window, offset)
        lo = np.concatenate([x0, np.maximum(x1 - reach, middle)])
        hi = np.concatenate([np.minimum(x0 + reach, middle), x1])
        offset = np.arange(int(NEAR) + 2)
        first = (np.floor((lo + edge) / width)[:, None] + offset).ravel()
        window = np.repeat(np.arange(len(lo)), len(offset))
        line = window % len(y)
        a = np.maximum(lo[window], first * width - edge)
        c = np.minimum(hi[window], (first + 1) * width - edge)
        row = first.astype(np.int64)
        keep = (c > a) & (row >= 0) & (row < n) & (half[line] > 0)
        if not keep.any():
            continue
        a, c, row, line = a[keep], c[keep], row[keep], line[keep]
        yy, mid, hh, col = y[line], middle[line], half[line], row_of[line]
        ta = np.arccos(np.clip((mid - a) / hh, -1, 1))
        tc = np.arccos(np.clip((mid - c) / hh, -1, 1))
        cuts = _cuts_along(moved, k, planes, y, middle, half, received, near)
        rows = np.flatnonzero(~on_lattice[line])  # the lattice's lines: their points alone, below
        piece, t_lo, t_hi = _pieces(rows, ta[rows], tc[rows], cuts[line[rows]])
        part, t_lo, t_hi = _split(t_lo, t_hi, lobe / 2)
        piece = piece[part]
        # the exact integral: (line's share) (1/width) int_a^c C/sqrt(Q) dx
        tt = (t_lo + t_hi)[:, None] / 2 + (t_hi - t_lo)[:, None] / 2 * nodes
        ww = (t_hi - t_lo)[:, None] / 2 * gauss_weights / math.sqrt(alpha) * (share[line[piece]] / width)[:, None]
        xx = mid[piece, None] - hh[piece, None] * np.cos(tt)
        ww = ww * _taper(xx, mid[piece, None], hh[piece, None], reach)
        # minus the lattice's sum: (1/S^2) sum over the lattice's points in [a, c) of C/sqrt(Q), its lines only
        k_lo = np.ceil((a + edge) / width * samples - 0.5).astype(np.int64)
        k_hi = np.ceil((c + edge) / width * samples - 0.5).astype(np.int64)
        count = np.where(on_lattice[line], k_hi - k_lo, 0)
        which = np.repeat(np.arange(len(a)), count)
        index = k_lo[which] + _ranks(count)
        sx = xs[np.clip(index, 0, len(xs) - 1)]
        q = (A * sx + B * yy[which] + C) ** 2 - (sx * sx + yy[which] ** 2 + 1) * D
        s = np.concatenate([np.stack([xx.ravel(), np.repeat(yy[piece], GAUSS)], axis=1),
                            np.stack([sx, yy[which]], axis=1)])
        summed = np.where(q > 0, -1 / (samples**2 * np.sqrt(np.where(q > 0, q, 1))), 0.0)
        weight = np.concatenate([ww.ravel(), summed * _taper(sx, mid[which], hh[which], reach)])
        i = np.concatenate([np.repeat(row[piece], GAUSS), row[which]])
        j = np.concatenate([np.repeat(col[piece], GAUSS), col[which]])
        out.append((k, s, weight, i, j))
    return out


def _taper(x, middle, half, reach):
    """The share of :func:`silhouette_correction` at ``x`` on a chord ``middle +- half``: 1 at either end, 0
    from ``reach`` inside it on, a smootherstep ``1 - (6u^5 - 15u^4 + 10u^3)`` of the distance ``u`` (in
    ``reach``) from the end between. The correction takes this share of the part ``C/sqrt(Q)``, and the
    lattice sums the rest, ``(1 - share) C/sqrt(Q)``: smooth (the share is twice differentiable), where a share
    that stopped at ``reach`` would leave the lattice a jump, an error of the order of the part there and of
    the lattice's spacing (a highlight a pixel or two from a silhouette took a 10 % error)."""
    def falling(u):
        u = np.clip(u, 0, 1)
        return 1 - u * u * u * (10 - 15 * u + 6 * u * u)

    return 1 - (1 - falling((x - (middle - half)) / reach)) * (1 - falling((middle + half - x) / reach))


#: The sharpest specular lobe :func:`_lobe` follows, as its exponent: a sharper one takes this one's pieces
#: (at 64 x 64, 30 times the points of the default exponent's; the pieces grow as the exponent, and without
#: a bound an exponent of 10^6 would take some 3 x 10^8 points). Past it the correction's accuracy is not measured.
SHARPEST_LOBE = 1000.0


def _lobe(moved, k: int) -> float:
    """The angle over which sphere ``k``'s radiance turns: where it is specular, the width ``1/sqrt(k)`` of the
    lobe ``max(0, v.R)^k`` (``k`` at most :data:`SHARPEST_LOBE`), else infinite. :func:`correction_points`
    keeps its pieces within half of it, in ``t`` along a line and, across the lines, in ``y`` (in the
    silhouette's half-height): a highlight near the silhouette turns within a pixel's piece, which is long in
    ``t`` there (``x = m - h cos t``)."""
    exponent = moved.camera.specular_exponent
    if not np.any(moved.spheres[k].specular) or exponent <= 0:
        return math.inf
    return 1 / math.sqrt(min(exponent, SHARPEST_LOBE))


def _pieces(rows, lo, hi, cuts):
    """The pieces of the windows ``[lo, hi]`` (the windows ``rows``) between the cuts that lie inside them
    (``cuts``, ``(P, C)``: each window's line's, in order, NaN last): each piece's window, start and end, in
    the windows' order and along each, pieces of length 0 left out.

    >>> piece, lo, hi = _pieces(np.array([7, 9]), np.array([0.0, 0.0]), np.array([1.0, 1.0]),
    ...                         np.array([[0.5, np.nan], [1.0, 2.0]]))
    >>> piece.tolist(), lo.tolist(), hi.tolist()
    ([7, 7, 9], [0.0, 0.5, 0.0], [0.5, 1.0, 1.0])
    """
    inside = (cuts > lo[:, None]) & (cuts < hi[:, None])  # NaN: neither
    within = np.count_nonzero(inside, axis=1)
    first = np.cumsum(within + 1) - (within + 1)  # each window's first piece
    size = int(within.sum()) + len(lo)  # a piece more than cuts in each window
    start, end = np.empty(size), np.empty(size)
    start[first], end[first + within] = lo, hi
    window, _ = np.nonzero(inside)  # row by row: each window's cuts in order
    rank = _ranks(within)
    start[first[window] + rank + 1] = end[first[window] + rank] = cuts[inside]
    piece = np.repeat(rows, within + 1)
    used = end > start
    return piece[used], start[used], end[used]


def _ranks(counts):
    """Each entry's place in its group, for groups of ``counts`` entries laid end to end.

    >>> _ranks(np.array([2, 0, 3])).tolist()
    [0, 1, 0, 1, 2]
    """
    return np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)


def _split(lo, hi, longest: float):
    """The pieces ``[lo, hi]`` cut into equal parts no longer than ``longest``: each part's piece, start, end."""
    parts = np.maximum(1, np.ceil((hi - lo) / longest)).astype(np.int64)
    piece = np.repeat(np.arange(len(lo)), parts)
    offset = _ranks(parts)
    span = ((hi - lo) / parts)[piece]
    start = lo[piece] + offset * span
    return piece, start, start + span


def _chord(centre, r, y):
    """The chord of the sphere ``(centre, r)`` along each line ``y`` of the camera's rays ``(x, y, 1)``: its
    middle and half-width in ``x`` (NaN where the line misses the sphere). Along the line the discriminant
    (:func:`reference.equations.edges.discriminant`) is ``Q(x) = (A x + b)^2 - (x^2 + y^2 + 1) D``, ``b = B y +
    C``, ``D = |c|^2 - r^2``: ``-alpha x^2 + 2 A b x + b^2 - (y^2 + 1) D``, ``alpha = D - A^2``, whose roots
    are ``A b/alpha +- sqrt((A b)^2 + alpha (b^2 - (y^2 + 1) D))/alpha``."""
    A, B, C = centre
    D = A * A + B * B + C * C - r * r
    alpha = D - A * A
    b = B * y + C
    with np.errstate(invalid="ignore", divide="ignore"):
        return A * b / alpha, np.sqrt((A * b) ** 2 + alpha * (b * b - (y * y + 1) * D)) / alpha


def _lines_across(moved, k: int, planes: list, span: tuple, width: float, longest: float = math.inf,
                  shadows: list = (), near: list = ()):
    """:func:`correction_points`' lines across sphere ``k``'s silhouette, ``span = (y0, y1)`` its bottom and top:
    their ``y``, each one's share ``(1/width) dy`` and its row of pixels.

    ``[y0, y1]`` is cut at the rows' edges, where the silhouette crosses a column's edge (``Q = 0`` at ``x``
    that edge, a quadratic in ``y``), where a kink of the radiance (``planes``, :func:`kinks`) or the circle
    where another sphere meets this one meets the silhouette, is tangent to the lines, crosses a pixel's
    column or passes behind another silhouette (:func:`_traces`), where the shadow
    edges cast on this sphere (``shadows``) turn, end or pass a silhouette (:func:`_turns`), and where the
    silhouette of a sphere whose image meets this one's (``near``, :func:`_meeting`) turns or crosses it
    (:func:`_crossing_silhouettes`);
    on each piece the Gauss-Legendre nodes in ``theta``
    (:data:`GAUSS_Y`), ``y = c - h cos(theta)``. At each cut a pixel's part of a line's integral goes as a
    square root of ``y`` (a chord's end, or a kink's crossing, enters or leaves the pixel's piece of the
    line), which ``theta`` takes away.
    """
    camera = moved.camera
    n, m = camera.resolution
    edge, edge_y = camera.field_of_view / (2 * camera.focal_length), m * width / 2
    (A, B, C), r = moved.spheres[k].center, moved.spheres[k].radius
    D = A * A + B * B + C * C - r * r
    column = np.arange(n + 1) * width - edge
    e = A * column + C  # Q(x, y) = (B y + e)^2 - (y^2 + x^2 + 1) D: (B^2 - D) y^2 + 2 B e y + e^2 - (x^2 + 1) D
    ca, cb, cc = B * B - D, 2 * B * e, e * e - (column * column + 1) * D
    with np.errstate(invalid="ignore"):
        crossings = (-cb[:, None] + np.array([-1.0, 1.0]) * np.sqrt(cb * cb - 4 * ca * cc)[:, None]) / (2 * ca)
    middle, _, normal = edges.tangency_circle((0.0, 0.0, 0.0), (A, B, C), r)
    planes = list(planes) + [(circle[0], circle[2]) for other, circle in near
                             if circle is not None and _in_front(other)]
    near = [other for other, _ in near if _in_front(other)]
    hiding = [_crossing_silhouettes(moved.spheres[k], other, (middle, normal)) for other in near]
    meeting = [edges.circles_meet((A, B, C), r, plane, (middle, normal)) for plane in planes]
    tangent = [edges.line_tangencies((A, B, C), r, *plane) for plane in planes]
    y0, y1 = span
    behind = [_in_windows((A, B, C), r, *_traces((A, B, C), r, plane, near, column), NEAR * width) for plane in planes]
    cuts = np.concatenate([[y0, y1], np.arange(m + 1) * width - edge_y, crossings.ravel(), *hiding, *behind,
                           *(_turns(curve, near) for curve in shadows),
                           *(p[:, 1] / p[:, 2] for p in meeting), *tangent])
    cuts = np.unique(cuts[(cuts >= y0) & (cuts <= y1)])
    _, lo, hi = _split(cuts[:-1], cuts[1:], longest)
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    nodes, weights = _gauss_legendre(GAUSS_Y)
    theta = (nodes + 1) * (math.pi / 2)
    y = (centre[:, None] - half[:, None] * np.cos(theta)).ravel()
    share = (half[:, None] * np.sin(theta) * weights * (math.pi / 2) / width).ravel()
    return y, share, np.floor((np.repeat(centre, GAUSS_Y) + edge_y) / width)


def _cuts_along(moved, k: int, planes: list, y, middle, half, shadows: list = (), near: list = ()):
    """Where each line ``y`` of :func:`correction_points` (its chord on sphere ``k`` ``middle +- half``) crosses
    a kink of the radiance (``planes``, :func:`kinks`), the circle where another sphere meets this one, or
    another sphere's silhouette (where one hides the other; ``near``, :func:`_meeting`: a sphere whose image
    does not meet this one's crosses no chord), or a shadow edge cast on this one (``shadows``): as ``t`` of
    ``x = middle - half cos(t)``, each line's in order, NaN (none) last."""
    (A, B, C), r = moved.spheres[k].center, moved.spheres[k].radius
    crossing = [edges.line_crossings(y, (A, B, C), r, *plane) for plane in planes]
    for other, circle in near:
        if circle is not None:
            crossing.append(edges.line_crossings(y, (A, B, C), r, circle[0], circle[2]))
        middle_o, half_o = _chord(other.center, other.radius, y)
        crossing.append(middle_o[:, None] + np.array([-1.0, 1.0]) * half_o[:, None])
    crossing += [_crossings(y, curve) for curve in shadows]
    if not crossing:
        return np.zeros((len(y), 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sort(np.arccos(np.clip((middle[:, None] - np.concatenate(crossing, axis=1)) / half[:, None], -1, 1)),
                       axis=1)


def _extent(centre, r):
    """The bottom and top ``y0 < y1`` of the silhouette of the sphere ``(centre, r)`` (the camera outside it,
    its centre ahead): the roots of the discriminant's, a quadratic in ``y`` (< 0 at ``y^2``), of the chord's
    half-width (:func:`_chord`)."""
    A, B, C = centre
    D = A * A + B * B + C * C - r * r
    alpha = D - A * A
    qa, qb, qc = A * A * B * B + alpha * (B * B - D), 2 * B * C * (A * A + alpha), A * A * C * C + alpha * (C * C - D)
    root = math.sqrt(max(qb * qb - 4 * qa * qc, 0.0))
    return tuple(sorted(((-qb - root) / (2 * qa), (-qb + root) / (2 * qa))))


def _crossing_silhouettes(sphere, other, tangency):
    """The ``y`` where the silhouette of ``other`` turns (its bottom and top, :func:`_extent`) and where it
    crosses that of ``sphere`` (``tangency``, its tangency circle's plane ``(middle, normal)``): the rays that
    touch both, ``v.c/sqrt(D) = |v|`` for each (``D = |c|^2 - r^2``), lie on the plane through the camera
    ``v.(c/sqrt(D) - c'/sqrt(D')) = 0``, which cuts the tangency circle in two points
    (:func:`reference.equations.edges.circles_meet`). ``NaN`` where they do not cross."""
    (c, r), (c2, r2) = ((np.asarray(s.center, np.float64), float(s.radius)) for s in (sphere, other))
    normal = c / math.sqrt(c @ c - r * r) - c2 / math.sqrt(c2 @ c2 - r2 * r2)
    meet = edges.circles_meet(c, r, (np.zeros(3), normal), tangency)
    return np.concatenate([_extent(c2, r2), meet[:, 1] / meet[:, 2]])


#: Points of a circle on the sphere at which :func:`_traces` looks for where it passes behind a silhouette.
TRACE_POINTS = 256


def _traces(centre, r, plane, near: list, columns):
    """The points ``(x, y)`` where the circle that ``plane`` (``(middle, normal)``, ``middle`` its centre)
    draws on the sphere ``(centre, r)`` crosses a pixel's column (``x`` one of ``columns``), and where it
    passes behind the silhouette of one of the spheres ``near`` or out from behind it. There a kink of the
    radiance enters or leaves a pixel's piece of a line, or a line's visible stretch, and the integral across
    the lines bends.

    The circle is ``p = m + u cos(phi) + w sin(phi)``; it crosses the plane ``x = c z`` of a column where
    ``(m_x - c m_z) + (u_x - c u_z) cos(phi) + (w_x - c w_z) sin(phi) = 0``, in closed form. It passes a
    silhouette where that sphere's discriminant along the ray through ``p`` changes sign: over
    :data:`TRACE_POINTS` points of the circle, each crossing placed between two by linear interpolation."""
    middle, normal = (np.asarray(v, np.float64) for v in plane)
    offset = middle - np.asarray(centre, np.float64)
    radius = math.sqrt(max(r * r - float(offset @ offset), 0.0))
    u, w = edges.circle_points(middle, radius, normal, np.array([0.0, math.pi / 2])) - middle
    columns = np.asarray(columns, np.float64)
    a, b, c = (v[0] - columns * v[2] for v in (middle, u, w))
    with np.errstate(all="ignore"):
        turn = np.arccos(-a / np.hypot(b, c))
        phi = (np.arctan2(c, b)[:, None] + np.array([-1.0, 1.0]) * turn[:, None]).ravel()
    phi = phi[np.isfinite(phi)]
    crossing = np.zeros((0, 3))
    if len(near):
        points = edges.circle_points(middle, radius, normal, np.arange(TRACE_POINTS + 1) * (2 * math.pi / TRACE_POINTS))
        f = np.stack([edges.discriminant(np.zeros_like(points).T, points.T, other.center, other.radius)
                      for other in near], axis=1)
        crossing = _sign_changes(f, points)
    points = np.concatenate([edges.circle_points(middle, radius, normal, phi), crossing])
    with np.errstate(all="ignore"):
        return points[:, 0] / points[:, 2], points[:, 1] / points[:, 2]


def _in_windows(centre, r, x, y, reach: float):
    """The ``y`` of the points ``(x, y)`` that lie in the correction's windows of the sphere ``(centre, r)``:
    on its chord along their line, within ``reach`` of one of its ends."""
    middle, half = _chord(centre, r, y)
    with np.errstate(invalid="ignore"):
        depth = half - np.abs(x - middle)
        return y[(depth >= 0) & (depth <= reach)]


def _turns(curve: Curve, near: list):
    """The ``y`` where ``curve``'s nodes turn back in ``y`` (a line of constant ``y`` is tangent to it there),
    where a run of its neighbouring nodes ends (it meets a silhouette, or leaves the image) and where it
    crosses the silhouette of one of the spheres ``near`` (which may hide it from there on): at the nearest
    node, or between two by the discriminant's linear interpolation."""
    y = curve.s[:, 1]
    apart = np.flatnonzero(~curve.neighbours)
    dy = np.diff(y)
    turn = np.flatnonzero(dy[1:] * dy[:-1] < 0) + 1
    out = [y[turn], y[apart], y[apart + 1], y[[0, -1]]]
    for sphere in near:
        Q = edges.discriminant(*_camera_ray(curve.s[:, 0], curve.s[:, 1]), sphere.center, sphere.radius)
        out.append(_sign_changes(Q[:, None], y[:, None])[:, 0])
    return np.concatenate(out)


def _sign_changes(f, values):
    """Where each column of ``f`` (``(K, C)``, along a sequence of ``K`` points) changes sign between two
    neighbouring points: ``values`` (``(K, ...)``, at the points) there by linear interpolation in ``f``, one
    row per change."""
    q, which = np.nonzero(f[1:] * f[:-1] < 0)
    t = f[q, which] / (f[q, which] - f[q + 1, which])
    return values[q] + t.reshape((-1,) + (1,) * (values.ndim - 1)) * (values[q + 1] - values[q])


def _crossings(y, curve: Curve):
    """Where each line ``y`` crosses ``curve``, in ``x``: on the chords between its neighbouring nodes, a line's
    in any order, NaN past them (``(L, C)``). A chord is a 16th of a pixel long, and its point within about
    its length squared times the curve's curvature of the curve's."""
    neighbours = np.flatnonzero(curve.neighbours)
    a, b = curve.s[neighbours], curve.s[neighbours + 1]
    order = np.argsort(y)
    start = np.searchsorted(y[order], np.minimum(a[:, 1], b[:, 1]), side="right")
    count = np.searchsorted(y[order], np.maximum(a[:, 1], b[:, 1]), side="right") - start
    chord = np.repeat(np.arange(len(a)), count)
    line = order[start[chord] + _ranks(count)]
    a, b = a[chord], b[chord]
    x = a[:, 0] + (y[line] - a[:, 1]) / (b[:, 1] - a[:, 1]) * (b[:, 0] - a[:, 0])
    per_line = np.bincount(line, minlength=len(y))
    out = np.full((len(y), max(per_line.max(initial=0), 1)), np.nan)
    sort = np.argsort(line, kind="stable")
    out[line[sort], _ranks(per_line)] = x[sort]
    return out


def _in_front(sphere) -> bool:
    """Whether the camera is outside ``sphere`` and its centre ahead: its silhouette a closed curve."""
    (A, B, C), r = sphere.center, sphere.radius
    D = A * A + B * B + C * C - r * r
    return C > 0 and D > 0 and D - A * A > 0  # the last: alpha of :func:`_chord`


def _meeting(moved, k: int) -> list:
    """The spheres other than ``k`` whose image may meet sphere ``k``'s (:func:`_seen_near`), each with the
    circle where it meets sphere ``k`` (``None`` where they do not meet): ``(sphere, circle)``, computed once
    for :func:`correction_points`' cuts along and across its lines."""
    (A, B, C), r = moved.spheres[k].center, moved.spheres[k].radius
    return [(moved.spheres[j], edges.intersection_circle((A, B, C), r, moved.spheres[j].center,
                                                         moved.spheres[j].radius)) for j in _seen_near(moved, k)]


def _seen_near(moved, k: int) -> list:
    """The spheres other than ``k`` whose image may meet sphere ``k``'s, and which may hide it or meet it: the
    cones from the camera around them overlap (a sphere around the camera's point, or behind it, always
    counts), and the sphere's nearest point is not farther than sphere ``k``'s farthest (a sphere wholly
    behind ``k`` neither hides it nor meets it, and its silhouette bends nothing of ``k``'s correction)."""
    centre = np.array([sphere.center for sphere in moved.spheres], np.float64)
    radius = np.array([sphere.radius for sphere in moved.spheres], np.float64)
    distance = np.linalg.norm(centre, axis=1)
    with np.errstate(all="ignore"):
        half = np.arcsin(np.clip(radius / distance, 0, 1))
        between = np.arccos(np.clip(centre @ centre[k] / (distance * distance[k]), -1, 1))
    near = (between <= half + half[k]) | (distance <= radius) | (distance[k] <= radius[k]) \
        | (centre[:, 2] <= radius) | ~np.isfinite(between)
    near &= ~(distance - radius > distance[k] + radius[k])
    near[k] = False
    return np.flatnonzero(near).tolist()


def kinks(moved, k: int) -> list:
    """The circles on sphere ``k`` of ``moved`` across which the radiance's derivative in ``z`` jumps, as
    ``(middle, normal)`` (the plane ``P.normal = middle.normal``): each light's terminator where the sphere has
    a Lambertian or a specular weight (``max(0, n.l)`` has a kink there, and with shadows on, ``lit`` cuts the
    specular term), and each stripe band's edge (the albedo jumps). :func:`correction_points` cuts its
    pieces there: Gauss-Legendre across a kink converges as a low power of its nodes. A shadow edge that
    another sphere casts on this one is no circle, and its pieces are cut at its curve's nodes
    (:func:`_crossings`). Left whole: the specular's own ``max(0, v.R)`` (a kink only where the exponent is
    below 2, and not a circle), the saturation's clip."""
    sphere = moved.spheres[k]
    centre, r = np.asarray(sphere.center, np.float64), float(sphere.radius)
    out = []
    if np.any(sphere.lambert) or np.any(sphere.specular):
        for light in moved.lights:
            circle = _rim(light, centre, r)
            if circle is not None:
                out.append((circle[0], circle[2]))
    bands = {(tuple(channel.axis), u) for channel in sphere.albedo if isinstance(channel, Stripes)
             for u in edges.band_edges(channel.count)}
    for axis, u in sorted(bands):
        circle = edges.band_circle(centre, r, axis, u)
        out.append((circle[0], circle[2]))
    return out


def silhouette_correction(found: Boundary, values, image_grad, T64, settle=None):
    """A Dr.Jit scalar of value 0 whose gradient corrects the interior term's sum next to the silhouettes.

    Inside a sphere's silhouette the hit's ``z = (h - sqrt(Q))/a`` has
    ``dz/dtheta = (dh/dtheta - (dQ/dtheta)/(2 sqrt(Q)))/a``: the interior
    term's integrand has a part ``C/sqrt(Q)``, ``C = -(dL/dz)(dQ/dtheta)/(2a)``,
    integrable but unbounded at the silhouette (``Q = 0``), which the render's
    ``S x S`` points sum with an error that falls only as ``S^(-1/2)`` and
    varies from one ``S`` to the next by percents. Along a line of the
    lattice (constant ``y``), ``Q`` is a quadratic in ``x``, ``alpha (x - x0)(x1 - x)``,
    and ``x = m - h cos t`` takes the root away: ``dx/sqrt(Q) = dt/sqrt(alpha)``.
    Near each root, a share of the part (1 at the root, tapering smoothly to 0
    at :data:`NEAR` pixels, :func:`_taper`) has its integral over each pixel's
    box replace the lattice's sum of it (:func:`correction_points`; ``dL/dz``
    there, on the sphere where it is the nearest, from :func:`shade_correction`);
    what the lattice still sums is smooth. Along lines of constant ``y``,
    Gauss-Legendre in ``t`` (:data:`GAUSS` nodes a piece), the pieces cut at
    the pixels' edges and wherever ``C`` jumps or bends (:func:`kinks`, the
    other spheres' silhouettes and the circles where they meet this one, the
    shadow edges other spheres cast on this one), and
    kept within half a specular lobe (:func:`_lobe`); across them,
    Gauss-Legendre lines in ``y`` (:data:`GAUSS_Y` a piece of a row, each row
    cut where a silhouette or a kink's trace crosses a pixel's column or starts
    on a line, where a shadow edge turns, ends or passes behind a silhouette, and where another
    sphere's silhouette turns or crosses this one's). The lattice's own lines, tangent to the silhouette at its top and
    bottom, summed this part with an error of up to a line's share there.
    """
    padded = _padded(image_grad)
    total = T64.Float(0)
    dL, nearest = on_host(found.derivatives)
    ends = np.cumsum([len(s) for _, s, *_ in found.windows])[:-1]
    for (k, s, weight, i, j), dL, nearest in zip(found.windows, np.split(dL, ends), np.split(nearest, ends)):
        dL = np.where((nearest == k)[:, None], dL, 0.0)  # where sphere k is not the nearest, no part of it
        a = 1 + s[:, 0] ** 2 + s[:, 1] ** 2
        coefficient = weight * np.einsum("kc,kc->k", _pixels(padded, i, j), -dL) / (2 * a)
        used = np.flatnonzero(coefficient)
        if len(used) == 0:
            continue
        sx, sy = aligned(T64.Float, s[used, 0]), aligned(T64.Float, s[used, 1])
        Q = edges.discriminant(*_camera_ray(sx, sy), values.center(k), values.radius(k))
        total = _settled(total + dr.sum(aligned(T64.Float, coefficient[used]) * (Q - dr.detach(Q))), settle)
    return total


@functools.cache
def _gauss_legendre(count: int):
    """Gauss-Legendre nodes and weights on ``[-1, 1]`` (NumPy's, computed once per count)."""
    return np.polynomial.legendre.leggauss(count)

