"""Error bounds of the comparisons with Mitsuba: unit roundoffs, the safety factor, the hit's margins.

For a ray from ``o`` along unit ``d`` and a sphere of centre ``c``, radius
``r``, with ``D = |c - o|``, the hit is decided by the sign of ``disc = r^2 -
|l|^2`` (``l`` the centre's offset from the ray) and ``t = h - sqrt(disc)``,
``h = (c - o).d``. To first order, with ``u_s`` the unit roundoff of
Mitsuba's stored values (rays, centres: float32 in every RGB variant), ``u_a``
that of its quadratic (float32 in the JIT variants, float64 in
``scalar_rgb``) plus ours (the scene's ``precision``)::

    dl     = u_s (|c| + |o| + D)                    (rounded positions and direction)
    E_disc = K (2 r dl + u_a (2 D^2 + r^2))         (error of disc)
    E_t    = K (dl + u_a D) + E_disc / (2 sqrt(disc))
    E_n    = E_t / r + K u_a                        (normal angle, radians)

and the camera rays' angle by ``E_cam = K u_s max(1, s_X, s_Y)``
(:func:`camera_ray_bound`, ``s`` the half-extents of the image plane over
``f``), with ``K`` the :data:`SAFETY_FACTOR`, stated once here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reference.scene import Scene

from .rays import Rays

#: Unit roundoff ``u`` of each floating-point precision (half the machine epsilon).
UNIT_ROUNDOFF = {"float32": 2.0**-24, "float64": 2.0**-53}
#: The precision each Mitsuba variant intersects spheres in: the JIT variants
#: (``*_ad_*``) solve the sphere's quadratic in float32, ``scalar_rgb`` in float64
#: (Mitsuba's ``sphere.cpp``: float64 unless CUDA or AD).
ARITHMETIC_PRECISION = {"cuda_ad_rgb": "float32", "llvm_ad_rgb": "float32", "scalar_rgb": "float64"}
#: The precision Mitsuba stores rays, points and transforms in: float32 in all
#: three RGB variants (``scalar_rgb``'s ``Float`` is ``float``).
STORAGE_PRECISION = {"cuda_ad_rgb": "float32", "llvm_ad_rgb": "float32", "scalar_rgb": "float32"}
#: ``K``, the safety factor of every error bound: an upper bound on the number of
#: rounded operations in each chain (a transform, a dot product, the quadratic, a
#: sqrt), each contributing at most one unit roundoff at first order.
SAFETY_FACTOR = 16.0


@dataclass(frozen=True)
class Roundoff:
    """The unit roundoffs of one comparison: Mitsuba's storage and arithmetic, each plus ours."""

    storage: float
    arithmetic: float

    @classmethod
    def of(cls, variant: str, precision: str) -> "Roundoff":
        """The roundoffs of Mitsuba's ``variant`` against our render in ``precision``."""
        ours = UNIT_ROUNDOFF[precision]
        return cls(UNIT_ROUNDOFF[STORAGE_PRECISION[variant]] + ours,
                   UNIT_ROUNDOFF[ARITHMETIC_PRECISION[variant]] + ours)


@dataclass(frozen=True)
class Margins:
    """Per sphere and pixel, shapes (spheres, N, M): ``disc = r^2 - |l|^2``, closer root ``t`` (nan: no root),
    and the bounds ``e_disc``, ``e_t``, ``e_normal`` of the module docstring."""

    disc: np.ndarray
    t: np.ndarray
    e_disc: np.ndarray
    e_t: np.ndarray
    e_normal: np.ndarray

    def ambiguous(self, visible: np.ndarray, t_visible: np.ndarray, start=0.0) -> np.ndarray:
        """Per pixel, whether the visible surface is decided within rounding: which sphere is seen may differ.

        ``visible`` (N, M) is the visible sphere (-1: none) and ``t_visible``
        its hit distance. Ambiguous where some sphere's hit decision is within
        its bound (``|disc| <= E_disc``) no farther than the visible hit
        (``t <= t_visible + E_t`` of both; ``t`` undefined counts as nearer: a
        silhouette), or another sphere's root is within ``E_t`` of each of
        the visible one's (a tie), or some sphere's closer root is within
        ``E_t`` of the rays' ``start`` (:meth:`at_start`: a camera on a
        surface).
        """
        index = np.where(visible >= 0, visible, 0)
        e_visible = np.where(visible >= 0, at_sphere(self.e_t, index), 0.0)
        far = np.where(visible >= 0, t_visible, np.inf)
        other = np.arange(self.disc.shape[0])[:, None, None] != visible[None]
        with np.errstate(invalid="ignore"):
            front = np.isnan(self.t) | (self.t <= far + e_visible + self.e_t)
            tie = (visible >= 0) & other & (np.abs(self.t - far) <= self.e_t + e_visible)
        return (np.any((np.abs(self.disc) <= self.e_disc) & front, axis=0) | np.any(tie, axis=0)
                | np.any(self.at_start(start), axis=0))

    def closer_root(self, visible: np.ndarray, t_visible: np.ndarray) -> np.ndarray:
        """Per pixel, whether the visible hit (sphere ``visible``, -1: none, at distance ``t_visible``) is that
        sphere's closer root ``t`` within its ``E_t``: the report's hit is ("only taking the closer root");
        a far wall, the root the report culls where the camera is inside ("If the z we get from this is
        negative, we're either inside the sphere or behind it"), is not."""
        index = np.where(visible >= 0, visible, 0)
        with np.errstate(invalid="ignore"):
            return (visible >= 0) & (np.abs(t_visible - at_sphere(self.t, index)) <= at_sphere(self.e_t, index))

    def far_wall_tie(self, hits, visible: np.ndarray, t_visible: np.ndarray) -> np.ndarray:
        """Per pixel (N, M), whether the visible hit ties with a far wall Mitsuba's trace stepped over: it is
        its sphere's closer root (:meth:`closer_root`) and lies within its ``E_t`` of a stretch of the ray
        that ``hits`` (:class:`validation.mitsuba.trace.Hits`, flattened) stepped over past another sphere's
        back face (:meth:`~validation.mitsuba.trace.Hits.stepped_over`)."""
        index = np.where(visible >= 0, visible, 0)
        slack = np.where(visible >= 0, at_sphere(self.e_t, index), 0.0)
        with np.errstate(invalid="ignore"):  # inf * length where nothing is seen
            stepped = hits.stepped_over(t_visible.ravel(), slack.ravel(), visible.ravel()).reshape(visible.shape)
        return stepped & self.closer_root(visible, t_visible)

    def at_start(self, start=0.0) -> np.ndarray:
        """Per sphere and pixel (spheres, N, M), whether a root lies within ``E_t`` of the ray's start.

        A ray starts at ``t = start`` (0: at the camera; Mitsuba's primary
        rays start on its near clip, :data:`validation.mitsuba.scene.NEAR_CLIP`),
        and a root before it is not seen: the report culls ``z < 0`` ("we're
        either inside the sphere or behind it"), Mitsuba's sphere takes the far
        root where the near one is below the ray's start. A closer root ``t``
        with ``-E_t <= t <= start + E_t`` (a camera on, or within rounding
        of, the sphere's surface) may therefore be seen by one renderer and
        not the other, which then sees the same sphere's far wall or what lies
        behind: whether it is in front is decided within ``t``'s own error
        bound ``E_t``, as a silhouette is within ``E_disc``. The same holds
        for the far root ``t + 2 sqrt(disc)`` (its error bound is ``E_t``'s
        form too): a ray that leaves the sphere at the camera may see its
        inside wall at the ray's start in the renderer whose ray starts first.

        >>> m = Margins(*(np.array([[[v]]]) for v in (1.0, -1e-9, 1e-6, 1e-8, 1e-8)))
        >>> bool(m.at_start()[0, 0, 0]), bool(Margins(*(np.array([[[v]]]) for v in (1.0, -1e-7, 1e-6, 1e-8, 1e-8))).at_start()[0, 0, 0])
        (True, False)
        """
        with np.errstate(invalid="ignore"):  # nan: no root
            far = self.t + 2 * np.sqrt(np.maximum(self.disc, 0.0))
            return ((self.t >= -self.e_t) & (self.t <= start + self.e_t)
                    | (far >= -self.e_t) & (far <= start + self.e_t))


def margins(scene: Scene, rays: Rays, roundoff: Roundoff) -> Margins:
    """The hit-decision and ``z`` error bounds of every sphere on every ray (float64)."""
    K = SAFETY_FACTOR
    shape = (len(scene.spheres),) + rays.length.shape
    disc, t, e_disc, e_t, e_normal = (np.empty(shape) for _ in range(5))
    o = rays.origin
    for index, sphere in enumerate(scene.spheres):
        c, r = np.asarray(sphere.center, dtype=np.float64), float(sphere.radius)
        oc = c - o
        big_d = float(np.linalg.norm(oc))
        h = rays.direction @ oc
        disc[index] = r * r - (big_d * big_d - h * h)
        with np.errstate(invalid="ignore"):
            t[index] = h - np.sqrt(disc[index])
        dl = roundoff.storage * (np.linalg.norm(c) + np.linalg.norm(o) + big_d)
        e_disc[index] = K * (2 * r * dl + roundoff.arithmetic * (2 * big_d**2 + r * r))
        with np.errstate(divide="ignore", invalid="ignore"):
            e_t[index] = K * (dl + roundoff.arithmetic * big_d) + e_disc[index] / (2 * np.sqrt(np.maximum(disc[index], 0)))
        e_normal[index] = e_t[index] / r + K * roundoff.arithmetic
    return Margins(disc, t, e_disc, e_t, e_normal)


def camera_ray_bound(scene: Scene, roundoff: Roundoff) -> float:
    """The bound (radians) of the angle between Mitsuba's camera ray and ours at any pixel centre.

    Mitsuba maps a film position ``(x, y)`` in ``[0, 1]^2``, stored in float32,
    through its sample-to-camera transform to the slopes ``(2y - 1) s_X`` and
    ``(2x - 1) s_Y``, with ``s_X = W / (2 f)`` and ``s_Y = W M / (2 N f)`` the
    half-extents of our image plane over the focal length (``s_Y = tan(fov/2)``,
    the ``fov`` Mitsuba is given). Each slope is off by the film position's
    rounding times ``2 s`` plus the transform's roundings of terms as large as
    ``s`` (and ``tan(fov/2)``'s own, whose relative error from the rounded
    ``fov`` grows like ``s`` as ``fov`` nears 180 degrees, moving a ray's angle by
    at most ``s`` times it); the normalisation and the rotation to world space add
    roundings relative to 1. A slope error ``ds`` turns the direction by at most
    ``ds``, so to first order the angle is at most ``u_s (c_1 + c_2 s)`` with
    ``c_1 + c_2`` the chain's rounded operations, and::

        E_cam = K u_s max(1, s_X, s_Y)

    A constant ``K u_s`` would fail a wide image with no error in it: at
    ``resolution = [1, 400]`` (``s_Y = 200``) Mitsuba's rays are ``163 u_s``
    from ours.

    >>> from reference.scene import Camera
    >>> wide = Scene(camera=Camera(resolution=(1, 400)))
    >>> camera_ray_bound(wide, Roundoff(2.0**-24, 2.0**-24)) / (SAFETY_FACTOR * 2.0**-24)
    200.0
    >>> camera_ray_bound(Scene(), Roundoff(2.0**-24, 2.0**-24)) / (SAFETY_FACTOR * 2.0**-24)
    1.0
    """
    camera = scene.camera
    n, m = camera.resolution
    s_x = camera.field_of_view / (2 * camera.focal_length)
    return SAFETY_FACTOR * roundoff.storage * max(1.0, s_x, s_x * m / n)


def at_sphere(per_sphere: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``per_sphere[index[i, j], i, j]``: a (spheres, N, M) margin at each pixel's sphere (0 without spheres)."""
    if per_sphere.shape[0] == 0:
        return np.zeros(index.shape)
    return np.take_along_axis(per_sphere, index[None], axis=0)[0]


# --- shadow segments -----------------------------------------------------------------------------

#: Mitsuba's ``math::RayEpsilon`` in its float32 variants (``include/mitsuba/core/math.h``:
#: ``dr::Epsilon<float> * 1500``, ``Epsilon = 2^-24``), and ``ShadowEpsilon = 10 RayEpsilon``.
RAY_EPSILON = 1500 * 2.0**-24
SHADOW_EPSILON = 10 * RAY_EPSILON


def spawn_offset(p: np.ndarray) -> np.ndarray:
    """Mitsuba 3.9.1's offset of a ray spawned at surface points ``p`` (n, 3): ``mag = (1 + max|p_i|) RayEpsilon``.

    ``Interaction::offset_p`` (``include/mitsuba/render/interaction.h``) moves
    the origin to ``p + mag n``, and ``spawn_ray_to`` stops the segment toward
    a point at ``dist (1 - ShadowEpsilon)``.
    """
    return (1.0 + np.max(np.abs(p), axis=-1)) * RAY_EPSILON


@dataclass(frozen=True)
class SegmentMargins:
    """One blocker against shadow segments from points ``p`` toward a light, per point (n,), float64.

    ``l_minus_r``: ``|l| - r``, ``l`` the blocker centre's offset from the
    segment's line (negative: the line enters the blocker); ``h`` the distance
    along the segment to the closest approach; ``t0`` the closer root
    ``h - sqrt(r^2 - |l|^2)`` (``h`` where the line misses); ``distance`` the
    light's (``inf``: directional); ``mag`` Mitsuba's origin offset
    (:func:`spawn_offset`); ``tolerance`` how far ``|l|`` may differ between
    the two renderers, ``mag + e_l`` with ``e_l`` the rounding of both sides
    plus the hit point's own error; ``t0_low``, ``t0_high`` the range ``t0``
    may take in the other renderer; ``flippable`` where the verdict "blocked"
    may differ (:func:`segment_margins`).
    """

    l_minus_r: np.ndarray
    h: np.ndarray
    t0: np.ndarray
    distance: np.ndarray
    mag: np.ndarray
    tolerance: np.ndarray
    t0_low: np.ndarray
    t0_high: np.ndarray
    flippable: np.ndarray


def segment_margins(p: np.ndarray, w_light: np.ndarray, distance: np.ndarray, center, radius: float,
                    e_point: np.ndarray, roundoff: Roundoff, light_position=None,
                    offset: bool = True) -> SegmentMargins:
    """The shadow-segment verdict of one blocker at points ``p`` (n, 3) toward unit ``w_light`` (n, 3).

    With ``f = p - c``, ``h = -f.w``, ``|l| = |f + h w|`` and ``t0 = h - sqrt(r^2 - |l|^2)``
    (the quantities of :func:`reference.equations.shadow.segment_blocked`), the other
    renderer's line is off by at most ``tolerance = mag + e_l``::

        e_l = K (u_s (|p| + |c| + |f| + |q|) + u_a (|f| + r)) + e_point

    (``q`` a point light's position, stored rounded; ``e_point`` the bound of
    the two hit points' distance, :attr:`Margins.e_t`), so its ``|l|`` lies in
    ``|l| -+ tolerance`` and its entry point in ``[t0_low, t0_high] =
    [h - sqrt(r^2 - (|l| - tolerance)^2), h - sqrt(r^2 - (|l| + tolerance)^2)]``
    widened by ``tolerance + ShadowEpsilon distance`` (Mitsuba's segment ends
    at ``dist (1 - ShadowEpsilon)``). The verdict "blocked" (``|l| < r`` and
    ``0 < t0 < distance``) may differ where

    - the blocker's silhouette grazes the line: ``| |l| - r | <= tolerance``
      with ``[t0_low, t0_high]`` meeting ``[0, distance]``; or
    - the entry lies at an end: ``|l| <= r + tolerance`` with ``0`` or
      ``distance`` in ``[t0_low, t0_high]``; or
    - the segment starts on the blocker's surface: ``| |f| - r | <=
      tolerance``. Both renderers block a segment that starts inside a
      blocker (:func:`reference.equations.shadow.segment_blocked`; Mitsuba's
      ray meets the far wall), so where Mitsuba's offset start may lie inside
      and ours outside the verdict may differ even as the segment heads away
      from the blocker (``h < 0``, no entry ahead): a point beside a sphere
      that touches it (campaign scene 1442).

    ``offset = False`` leaves Mitsuba's origin offset out (``mag = 0``): the
    bound as if Mitsuba spawned its shadow rays at the hit point, to show that
    the offset is needed.
    """
    K = SAFETY_FACTOR
    c = np.asarray(center, dtype=np.float64)
    f = p - c
    h = -np.einsum("ij,ij->i", f, w_light)
    ell = np.linalg.norm(f + h[:, None] * w_light, axis=-1)
    mag = spawn_offset(p) if offset else np.zeros(p.shape[0])
    q = 0.0 if light_position is None else float(np.linalg.norm(light_position))
    f_norm = np.linalg.norm(f, axis=-1)
    e_l = K * (roundoff.storage * (np.linalg.norm(p, axis=-1) + np.linalg.norm(c) + f_norm + q)
               + roundoff.arithmetic * (f_norm + radius)) + e_point
    tolerance = mag + e_l

    def root(offset):
        return np.sqrt(np.maximum(radius * radius - np.maximum(offset, 0.0) ** 2, 0.0))

    along = tolerance + np.where(np.isfinite(distance), SHADOW_EPSILON * distance, 0.0)
    t0 = h - root(ell)
    t0_low = h - root(ell - tolerance) - along
    t0_high = h - root(ell + tolerance) + along
    l_minus_r = ell - radius
    with np.errstate(invalid="ignore"):
        on_segment = (t0_high >= 0) & (t0_low <= distance)
        at_an_end = (t0_low <= 0) & (t0_high >= 0) | np.isfinite(distance) & (t0_low <= distance) & (t0_high >= distance)
    flippable = ((np.abs(l_minus_r) <= tolerance) & on_segment | (l_minus_r <= tolerance) & at_an_end
                 | (np.abs(f_norm - radius) <= tolerance))
    return SegmentMargins(l_minus_r, h, t0, distance, mag, tolerance, t0_low, t0_high, flippable)
