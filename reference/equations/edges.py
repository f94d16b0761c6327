"""The curves where the image jumps, and the boundary term of a pixel's derivative along them.

The report's image is a pixel's mean over its ``S x S`` points
(``render.samples``), the box of the pixel. As ``S`` grows that mean is the
integral ``I_p = (1/|p|) int_p L(s) ds`` over the pixel's box ``p`` in the
plane of ray slopes ``s = (x/f, y/f)``, and its derivative with respect to a
scene value ``theta`` has two parts (Reynolds' transport theorem; Li et al.
2018, "Differentiable Monte Carlo Ray Tracing through Edge Sampling")::

    dI_p/dtheta = (1/|p|) int_p dL/dtheta ds                       (interior)
                + (1/|p|) int_{curves in p} [L] v dl                 (boundary)

where ``[L]`` is the jump of the radiance across a curve and ``v`` the
curve's velocity along its normal. Every curve here is the zero set of a
function ``F(s; theta)`` written in closed form, so that ``v`` is the
implicit-function formula ``v = (dF/dtheta) / |grad_s F|``, the speed at which
the side ``F > 0`` grows, and ``[L] = L(F > 0 side) - L(F < 0 side)``.

The curves of the report's image, each as ``F`` (the ``*_function``\\ s)
and as points (the ``*_circle``\\ s and :func:`cast_from_light`, closed form in the
angle ``phi`` around a circle in space, projected by :func:`project`):

=================================  ==============================  =========================================
discontinuity                      ``F``                           points
=================================  ==============================  =========================================
a sphere's silhouette              :func:`discriminant` of the     the tangency circle seen from the camera
                                   camera ray, > 0 on the sphere   (:func:`tangency_circle`)
two spheres' intersection          ``z_j - z_i``, > 0 where ``i``  the circle where the surfaces meet
                                   is in front                     (:func:`intersection_circle`)
a shadow edge                      :func:`discriminant` of the     the blocker's terminator circle
                                   shadow ray, > 0 in shadow       (:func:`terminator_circle`) cast along
                                                                   the light onto the receiver
                                                                   (:func:`cast_from_light`)
a stripe band's edge               ``n.axis - u_b``                :func:`band_circle`
the terminator, where ``lit``      ``n.l``, > 0 lit                :func:`terminator_circle` on the receiver
cuts the specular term
=================================  ==============================  =========================================

Which side is which, and whether a curve is seen at all (a silhouette behind
another sphere, a shadow on a hidden side), is not decided here: the jump is
the renderer's own radiance just on either side (on a sphere's side of its
silhouette, at the tangency point itself), and a stretch of a curve
that a nearer sphere hides (the nearest hit beside it is not a sphere the
curve lies on) has a jump of 0.

The quadrature is the midpoint rule in ``phi`` (:func:`midpoint_angles`),
each node's arc the chord between the two half-step points around it
(:func:`arc_weights`), cut by the pixels' boxes (:func:`pixel_pieces`), so
that each pixel's part of the curve is its own. Where the jump itself
jumps along a curve (a silhouette passing behind another sphere, a shadow
edge meeting a silhouette) the rule alone is off by up to a node's arc,
``1/K`` with ``K`` nodes, and the place is found by a search that cuts the node's arc in 256
(:mod:`reference.drjit_backend.boundary`). A curve that ends (a shadow edge where the light's rays
graze the receiver, or where its blocker meets the receiver; a curve on a sphere where it crosses the
rim) runs over each stretch of its circle that is drawn, from end to end. The error then falls faster than
``1/K``: ``tests/test_edges.py`` measures about ``1/K^1.5`` (from 4 to 64
nodes a pixel, by about 60), and below ``1e-4`` at the default 16.
"""

from __future__ import annotations

import math

import numpy as np

from .vectors import dot


def discriminant(origin, d, centre, r):
    """The quarter discriminant of the report's quadratic for the ray ``origin + t d``: > 0 where it meets the sphere.

    "a = (x^+y^+1), b = (-2Ax-2By-2C), c = (A^+B^+C^-r^)" for a ray from the
    origin with ``d = (x, y, 1)``; from any ``origin``, with ``g = centre -
    origin``, ``a = d.d``, ``b = -2 g.d``, ``c = g.g - r^2``, and
    ``(b^2 - 4ac)/4 = (g.d)^2 - (d.d)(g.g - r^2)``. Its zero set over the
    camera's rays is the sphere's silhouette: "culling all problems where this
    is the case" is the outside. Over shadow rays toward a light, it is the
    edge of the blocker's shadow. Plain arithmetic: any array type, and
    differentiable where it is.

    Parameters
    ----------
    origin, d, centre : 3-tuples of floats or arrays
    r : float or array

    Examples
    --------
    The camera's rays ``(t, 0, 1)`` and a sphere of radius 3 at ``z = 5``:
    ``25 - 16 (1 + t^2)``, 9 on the axis, 0 on the ray tangent to it
    (``t = 3/4``), < 0 past it.

    >>> [discriminant((0.0, 0.0, 0.0), (t, 0.0, 1.0), (0.0, 0.0, 5.0), 3.0) for t in (0.0, 0.75, 1.0)]
    [9.0, 0.0, -7.0]
    """
    g = tuple(c - o for c, o in zip(centre, origin))
    h = dot(g, d)
    return h * h - dot(d, d) * (dot(g, g) - r * r)


def tangency_circle(eye, centre, r):
    """The circle of points where rays from ``eye`` touch the sphere: ``(middle, radius, normal)``.

    With ``g = centre - eye``, ``D = |g|``: the points ``X`` of the sphere with
    ``(X - eye).(X - centre) = 0`` lie in the plane across ``g`` at ``middle =
    eye + g (1 - r^2/D^2)``, at ``radius = r sqrt(D^2 - r^2)/D`` from it. From
    the camera (``eye = 0``) they make the silhouette; from a point light the
    edge of the lit cap (the terminator) and the rim of the blocker's shadow cone.

    >>> middle, radius, normal = tangency_circle((0.0, 0.0, 0.0), (0.0, 0.0, 5.0), 3.0)
    >>> middle.tolist(), round(radius, 12), normal.tolist()
    ([0.0, 0.0, 3.2], 2.4, [0.0, 0.0, 1.0])
    """
    eye, centre = np.asarray(eye, np.float64), np.asarray(centre, np.float64)
    g = centre - eye
    d2 = float(g @ g)
    return eye + g * (1 - r * r / d2), r * math.sqrt(max(d2 - r * r, 0.0) / d2), g / math.sqrt(d2)


def terminator_circle(centre, r, direction):
    """A directional light's terminator on a sphere, ``n.l = 0``: the great circle across ``direction``.

    >>> middle, radius, normal = terminator_circle((1.0, 2.0, 3.0), 0.5, (0.0, 0.6, -0.8))
    >>> middle.tolist(), radius, normal.tolist()
    ([1.0, 2.0, 3.0], 0.5, [0.0, 0.6, -0.8])
    """
    direction = np.asarray(direction, np.float64)
    return np.asarray(centre, np.float64), float(r), direction / np.linalg.norm(direction)


def intersection_circle(c1, r1, c2, r2):
    """The circle where two spheres' surfaces meet, ``(middle, radius, normal)``, or ``None`` where they do not.

    With ``D = |c2 - c1|``, the plane of the circle is ``a = (D^2 + r1^2 - r2^2)/(2D)``
    from ``c1`` toward ``c2``, and its radius ``sqrt(r1^2 - a^2)``.

    >>> middle, radius, normal = intersection_circle((0.0, 0.0, 5.0), 1.0, (0.0, 1.0, 5.0), 1.0)
    >>> middle.tolist(), round(float(radius), 12), normal.tolist()
    ([0.0, 0.5, 5.0], 0.866025403784, [0.0, 1.0, 0.0])
    >>> intersection_circle((0.0, 0.0, 5.0), 1.0, (0.0, 3.0, 5.0), 1.0) is None
    True
    """
    c1, c2 = np.asarray(c1, np.float64), np.asarray(c2, np.float64)
    gap = float(np.linalg.norm(c2 - c1))
    if not abs(r1 - r2) < gap < r1 + r2:
        return None
    a = (gap * gap + r1 * r1 - r2 * r2) / (2 * gap)
    normal = (c2 - c1) / gap
    return c1 + a * normal, math.sqrt(max(r1 * r1 - a * a, 0.0)), normal


def band_circle(centre, r, axis, u):
    """Where a stripe pattern's band index changes: the circle ``n.axis = u`` on the sphere.

    :func:`reference.equations.albedo.stripes`'s band ``k = floor((u + 1)/2 count)``
    changes at ``u_b = 2b/count - 1``, ``b = 1 .. count-1``.

    >>> middle, radius, normal = band_circle((0.0, 0.0, 5.0), 2.0, (1.0, 0.0, 0.0), 0.6)
    >>> middle.tolist(), round(radius, 12), normal.tolist()
    ([1.2, 0.0, 5.0], 1.6, [1.0, 0.0, 0.0])
    """
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    return np.asarray(centre, np.float64) + r * u * axis, r * math.sqrt(max(1 - u * u, 0.0)), axis


def band_edges(count: int) -> list[float]:
    """``u_b = 2b/count - 1`` for ``b = 1 .. count-1``: the values of ``n.axis`` where a band ends.

    >>> band_edges(4)
    [-0.5, 0.0, 0.5]
    """
    return [2 * b / count - 1 for b in range(1, int(count))]


def _crossing_quadratic(y, centre, r, middle, normal):
    """:func:`line_crossings`'s quadratic in ``x`` along each line ``y``: ``(qa, qb, qc)``, and what its near-side
    test needs, ``(k, b, e)``."""
    y = np.asarray(y, np.float64)
    (A, B, C), (gx, gy, gz) = np.asarray(centre, np.float64), np.asarray(normal, np.float64)
    k = float(np.dot(normal, middle))
    D = A * A + B * B + C * C - r * r
    b, e = B * y + C, gy * y + gz  # d.c = A x + b, d.g = gx x + e
    qa = np.full_like(y, k * k - 2 * k * A * gx + D * gx * gx)
    qb = -2 * k * (A * e + b * gx) + 2 * D * gx * e
    qc = k * k * (y * y + 1) - 2 * k * b * e + D * e * e
    return (qa, qb, qc), (k, b, e)


def _near(x, y, centre, normal, k, b, e):
    """Whether the crossings ``x`` (``(L, 2)``) of the lines ``y`` lie on the sphere's near side (and ``z > 0``)."""
    A, gx = float(centre[0]), float(normal[0])
    with np.errstate(all="ignore"):
        z = k / (gx * x + e[:, None])
        vertex = (A * x + b[:, None]) / (x * x + (y * y + 1)[:, None])
        return np.isfinite(x) & (z > 0) & (z <= vertex * (1 + 1e-12))


def line_crossings(y, centre, r, middle, normal):
    """Where each line of rays ``(x, y, 1)`` (one ``y`` per line) crosses a circle ``(middle, normal)`` drawn on
    the sphere ``(centre, r)`` on its near side: the slopes ``x``, ``(L, 2)``, NaN where there is none.

    The circle is the sphere cut by the plane ``P.g = k`` (``g = normal``,
    ``k = normal.middle``: a terminator, a band's edge). A ray's point there
    is ``P = z d``, ``d = (x, y, 1)``, ``z = k/(d.g)``; on the sphere it solves the report's quadratic,
    "a = (x^+y^+1), b = (-2Ax-2By-2C), c = (A^+B^+C^-r^)":
    ``z^2 |d|^2 - 2 z (d.c) + |c|^2 - r^2 = 0``. Times ``(d.g)^2`` that is a
    quadratic in ``x``: ``k^2 |d|^2 - 2 k (d.c)(d.g) + (|c|^2 - r^2)(d.g)^2 = 0``.
    A root is on the near side where ``z`` is at most the vertex
    ``(d.c)/|d|^2`` (the closer root of the hit's quadratic is ``(h - sqrt(Q))/a``,
    at most ``h/a``), and ``z > 0``. A plane that holds the camera (``k = 0``)
    is seen edge-on: the line ``d.g = 0``, where the ray meets the sphere.

    The plane ``X = 0.5`` on the unit sphere at ``(0, 0, 5)``: along ``y = 0`` the near side's point is at
    ``z = 5 - sqrt(0.75)`` (the far side's, ``5 + sqrt(0.75)``, is left out); the line ``y = 0.3`` passes
    above the circle.

    >>> x = line_crossings(np.array([0.0, 0.3]), (0.0, 0.0, 5.0), 1.0, (0.5, 0.0, 5.0), (1.0, 0.0, 0.0))
    >>> np.round(x, 12).tolist(), round(0.5 / (5 - 0.75 ** 0.5), 12)
    ([[0.120948977398, nan], [nan, nan]], 0.120948977398)
    """
    y = np.asarray(y, np.float64)
    (qa, qb, qc), (k, b, e) = _crossing_quadratic(y, centre, r, middle, normal)
    with np.errstate(all="ignore"):
        if abs(k) <= 1e-14 * np.linalg.norm(centre) * np.linalg.norm(normal):
            # the plane holds the camera: the circle is seen edge-on, a line, d.g = 0, crossed where the ray
            # (all of it in the plane) meets the sphere
            x = -e / float(normal[0])
            Q = discriminant((0.0, 0.0, 0.0), (x, y, np.ones_like(y)), centre, r)
            return np.stack([np.where(Q >= 0, x, np.nan), np.full_like(y, np.nan)], axis=1)
        root = np.sqrt(qb * qb - 4 * qa * qc)
        # the two roots without cancellation (qb and the root added with qb's sign); a linear one where qa is 0
        far = -(qb + np.copysign(root, qb)) / 2
        x = np.stack([far / qa, qc / far], axis=1)
        x = np.where((qa == 0)[:, None], np.stack([-qc / qb, np.full_like(y, np.nan)], axis=1), x)
    return np.where(_near(x, y, centre, normal, k, b, e), x, np.nan)


def line_tangencies(centre, r, middle, normal):
    """The lines ``y`` (up to 2, NaN where none) tangent to the image of a circle ``(middle, normal)`` drawn on
    the sphere ``(centre, r)``, at a point on its near side: where :func:`line_crossings`' two roots meet, its
    quadratic's discriminant, itself a quadratic in ``y`` (``qa`` is constant, ``qb`` linear, ``qc`` quadratic).

    The circle ``Z = 4.5`` on the unit sphere at ``(0, 0, 5)``, of radius ``sqrt(0.75)``, all on the near side:
    its image is a circle of radius ``sqrt(0.75)/4.5``.

    >>> y = line_tangencies((0.0, 0.0, 5.0), 1.0, (0.0, 0.0, 4.5), (0.0, 0.0, 1.0))
    >>> np.round(np.sort(y), 12).tolist(), round(0.75 ** 0.5 / 4.5, 12)
    ([-0.19245008973, 0.19245008973], 0.19245008973)
    """
    (qa, qb, qc), _ = _crossing_quadratic(np.array([0.0, 1.0, -1.0]), centre, r, middle, normal)
    discriminant = qb * qb - 4 * qa * qc  # at y = 0, 1, -1: its quadratic's coefficients from three values
    c0, c2 = discriminant[0], (discriminant[1] + discriminant[2]) / 2 - discriminant[0]
    c1 = (discriminant[1] - discriminant[2]) / 2
    with np.errstate(all="ignore"):
        root = math.sqrt(c1 * c1 - 4 * c2 * c0) if c1 * c1 >= 4 * c2 * c0 else math.nan
        y = np.array([-c1 - root, -c1 + root]) / (2 * c2)
        (qa, qb, _), (k, b, e) = _crossing_quadratic(y, centre, r, middle, normal)
        x = (-qb / (2 * qa))[:, None] * np.ones(2)
    return np.where(_near(x, y, centre, normal, k, b, e)[:, 0], y, np.nan)


def circles_meet(centre, r, first, second):
    """The points where two circles drawn on the sphere ``(centre, r)`` meet, ``(2, 3)`` (NaN rows where they
    do not): each circle a plane's cut, ``(middle, normal)`` (the plane ``P.normal = middle.normal``).

    The planes meet along ``x0 + t u``, ``u = n1 x n2``, ``x0`` the point of
    both nearest the origin; the sphere cuts that line where
    ``|u|^2 t^2 + 2 u.(x0 - c) t + |x0 - c|^2 - r^2 = 0``.

    >>> meet = circles_meet((0.0, 0.0, 5.0), 1.0, ((0.0, 0.0, 5.0), (1.0, 0.0, 0.0)), ((0.0, 0.0, 5.0), (0.0, 1.0, 0.0)))
    >>> sorted(np.round(meet, 12).tolist())  # two great circles: the sphere's poles along z
    [[0.0, 0.0, 4.0], [0.0, 0.0, 6.0]]
    """
    c = np.asarray(centre, np.float64)
    (m1, n1), (m2, n2) = ((np.asarray(a, np.float64), np.asarray(b, np.float64)) for a, b in (first, second))
    k1, k2 = n1 @ m1, n2 @ m2
    u = np.cross(n1, n2)
    uu, n12 = u @ u, n1 @ n2
    if uu <= 1e-24 * (n1 @ n1) * (n2 @ n2):  # parallel planes: the circles meet nowhere, or are one
        return np.full((2, 3), np.nan)
    x0 = ((k1 * (n2 @ n2) - k2 * n12) * n1 + (k2 * (n1 @ n1) - k1 * n12) * n2) / uu
    g = x0 - c
    half_b, rest = u @ g, g @ g - r * r
    quarter = half_b * half_b - uu * rest
    if quarter < 0:
        return np.full((2, 3), np.nan)
    t = (-half_b + np.array([-1.0, 1.0]) * math.sqrt(quarter)) / uu
    return x0 + t[:, None] * u


def circle_points(middle, radius, normal, phi):
    """Points ``middle + radius (cos phi e1 + sin phi e2)`` of a circle across ``normal``, shape ``(K, 3)``.

    ``e1``, ``e2`` complete ``normal`` to a right-handed frame (Frisvad's).

    >>> p = circle_points((0.0, 0.0, 5.0), 2.0, (0.0, 0.0, 1.0), np.array([0.0, np.pi / 2]))
    >>> np.round(np.linalg.norm(p - (0.0, 0.0, 5.0), axis=1), 12).tolist(), np.round(p[:, 2], 12).tolist()
    ([2.0, 2.0], [5.0, 5.0])
    """
    n = np.asarray(normal, np.float64)
    sign = math.copysign(1.0, n[2])
    a = -1 / (sign + n[2])
    b = n[0] * n[1] * a
    e1 = np.array([1 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]])
    e2 = np.array([b, sign + n[1] * n[1] * a, -n[1]])
    phi = np.asarray(phi, np.float64)[:, None]
    return np.asarray(middle, np.float64) + radius * (np.cos(phi) * e1 + np.sin(phi) * e2)


def first_root(origin, d, centre, r):
    """The first ``t > 0`` where ``origin + t d`` enters the sphere, ``inf`` where it does not, or starts inside.

    With ``g = centre - origin``: ``h = g.d``, ``c = g.g - r^2``, the quarter
    discriminant ``h^2 - (d.d) c``, and the closer root in the form without
    cancellation, ``c/(h + sqrt(disc))`` (as
    :func:`reference.equations.shadow.segment_blocked` takes it), in plain
    float64: the curves' points need no more than their own roundoff.
    ``origin`` and ``d`` have shape ``(K, 3)``.

    >>> float(first_root(np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), (0.0, 0.0, 5.0), 1.0)[0])
    4.0
    """
    g = np.asarray(centre, np.float64) - origin
    h = np.einsum("ki,ki->k", g, d)
    c = np.einsum("ki,ki->k", g, g) - r * r
    quarter = h * h - np.einsum("ki,ki->k", d, d) * c
    with np.errstate(all="ignore"):
        t = c / (h + np.sqrt(np.maximum(quarter, 0)))
    return np.where((h > 0) & (quarter >= 0) & (c > 0), t, np.inf)


def cast_from_light(points, light_direction, light_position, centre, r):
    """The points where the light's rays through ``points`` (``(K, 3)``) next meet a receiving sphere.

    A directional light's rays run along ``-direction`` (the direction points
    toward the light), a point light's away from ``position``. Where the ray
    misses the receiver (or starts inside it), the row is NaN. A blocker's
    terminator cast so is the edge of its shadow on the receiver.

    >>> cast_from_light(np.array([[0.0, 0.0, 2.0]]), (0.0, 0.0, -1.0), None, (0.0, 0.0, 5.0), 1.0).tolist()
    [[0.0, 0.0, 4.0]]
    """
    if light_position is None:
        d = np.broadcast_to(-np.asarray(light_direction, np.float64), points.shape)
    else:
        d = points - np.asarray(light_position, np.float64)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
    t = first_root(points, d, centre, r)
    out = points + t[:, None] * d
    out[~np.isfinite(t)] = np.nan
    return out


def project(points):
    """Camera-space points ``(K, 3)`` to ray slopes ``(K, 2)``: ``(X/Z, Y/Z)``, NaN where ``Z <= 0``.

    "a ray is projected from the origin through the point ... P(z) = [z(x/f), z(y/f), z]".

    >>> project(np.array([[1.0, 2.0, 4.0], [1.0, 1.0, -1.0]])).tolist()
    [[0.25, 0.5], [nan, nan]]
    """
    z = points[:, 2:3]
    with np.errstate(all="ignore"):
        return np.where(z > 0, points[:, :2] / np.where(z > 0, z, 1), np.nan)


def midpoint_angles(count: int) -> tuple[np.ndarray, np.ndarray]:
    """The midpoint rule's nodes in ``[0, 2 pi)`` and the half-step points around them.

    Returns ``(nodes, ends)``: ``count`` nodes ``(q + 1/2) 2pi/count`` and the
    ``count + 1`` points ``q 2pi/count`` between them; node ``q``'s arc is the
    chord from ``ends[q]`` to ``ends[q + 1]`` (:func:`arc_weights`).

    >>> nodes, ends = midpoint_angles(4)
    >>> (nodes / np.pi).tolist(), (ends / np.pi).tolist()
    ([0.25, 0.75, 1.25, 1.75], [0.0, 0.5, 1.0, 1.5, 2.0])
    """
    ends = np.arange(count + 1) * (2 * math.pi / count)
    return ends[:-1] + math.pi / count, ends


def arc_weights(ends):
    """Each node's length of curve: the chord between the images of its two half-step points (``(K+1, 2)``,
    or ``(..., K+1, 2)`` for several curves).

    >>> s = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])
    >>> arc_weights(s).tolist()
    [5.0, 1.0]
    """
    return np.linalg.norm(np.diff(ends, axis=-2), axis=-1)


def pixel_coordinates(s, camera):
    """Ray slopes ``s`` (``(K, 2)``) in pixels: ``(u, v)``, pixel ``(i, j)`` (render orientation: ``i``
    along X) holding the points with ``floor(u) = i``, ``floor(v) = j``.

    Pixel ``i`` spans ``x/W in [i/N - 1/2, (i+1)/N - 1/2]``, the box of its
    ``S x S`` points (:func:`reference.camera.image_plane_x`); ``y`` as
    :func:`reference.camera.image_plane_y`.

    >>> from reference.scene import Camera
    >>> pixel_coordinates(np.array([[-0.2, 0.2], [0.3, 0.0]]), Camera(resolution=(4, 4))).tolist()
    [[1.2, 2.8], [3.2, 2.0]]
    """
    n, m = camera.resolution
    scale = camera.focal_length / camera.field_of_view
    return np.stack([(s[:, 0] * scale + 0.5) * n, (s[:, 1] * scale * n / m + 0.5) * m], axis=1)


def pixel_pieces(a, b, camera):
    """The chords ``a -> b`` (``(K, 2)`` ray slopes each, shorter than a pixel) cut by the pixels' boxes.

    Returns ``(i, j, fraction)``, each ``(K, 3)``: up to three pieces per
    chord (it crosses at most one line of the grid along each axis), the
    pixel of each (``i = N``, ``j = M`` outside the image) and its share of
    the chord's length (0 for a piece that is not there). The box of each
    pixel is then followed exactly, whatever the quadrature's nodes.

    >>> from reference.scene import Camera
    >>> i, j, fraction = pixel_pieces(np.array([[0.1, 0.1]]), np.array([[0.35, 0.1]]), Camera(resolution=(4, 4)))
    >>> i.tolist(), j.tolist(), np.round(fraction, 12).tolist()
    ([[2, 3, 4]], [[2, 2, 4]], [[0.6, 0.4, 0.0]])
    """
    n, m = camera.resolution
    pa, pb = pixel_coordinates(a, camera), pixel_coordinates(b, camera)
    crossing = []  # per axis, where the chord crosses a line of the grid, in (0, 1); 1 where it does not
    with np.errstate(all="ignore"):
        for axis in (0, 1):
            lo, hi = np.floor(pa[:, axis]), np.floor(pb[:, axis])
            line = np.maximum(lo, hi)
            t = (line - pa[:, axis]) / (pb[:, axis] - pa[:, axis])
            crossing.append(np.where((lo != hi) & (t > 0) & (t < 1), t, 1.0))
    cuts = np.stack([np.zeros(len(a)), np.minimum(*crossing), np.maximum(*crossing), np.ones(len(a))], axis=1)
    fraction = np.diff(cuts, axis=1)
    middle = (cuts[:, :-1] + cuts[:, 1:]) / 2
    point = pa[:, None, :] + middle[..., None] * (pb - pa)[:, None, :]
    with np.errstate(invalid="ignore"):
        i, j = np.floor(point[..., 0]), np.floor(point[..., 1])
        inside = (i >= 0) & (i < n) & (j >= 0) & (j < m) & (fraction > 0)
    return (np.where(inside, i, n).astype(np.int64), np.where(inside, j, m).astype(np.int64),
            np.where(inside, fraction, 0.0))


def pixel_area(camera) -> float:
    """The area of a pixel's box in the plane of ray slopes: ``(W/(N f))^2``.

    >>> pixel_area(__import__("reference").Camera(resolution=(4, 4), field_of_view=2.0, focal_length=1.0))
    0.25
    """
    return (camera.field_of_view / (camera.resolution[0] * camera.focal_length)) ** 2
