"""The shadow segment (``render.shadows = true``, beyond the report).

The report has no shadows; with ``shadows = true`` a light's term at a hit
point ``P`` counts only if the segment from ``P`` toward the light meets no
other sphere (:func:`may_shadow`, :func:`segment_blocked`); a sphere's own body
shadows the points where ``n.l <= 0``, which the Lambertian term's ``max``
already gives.
"""

from __future__ import annotations

from .exact_sum import scaled, two_sum
from .hit import quadratic
from .ops import NUMPY, Ops


def may_shadow(blocker, which):
    """Whether the sphere ``blocker`` is tested on the shadow segments of hits on sphere ``which``: when it
    is another sphere. A sphere listed twice does not shadow its own surface (see :func:`segment_blocked`).

    >>> may_shadow(1, 0), may_shadow(0, 0)
    (True, False)
    """
    return blocker != which


def segment_blocked(origin, direction, t_max, center, r, ops: Ops = NUMPY):
    """Whether the segment ``origin + t direction``, ``0 < t < t_max``, meets a sphere.

    ``origin`` and ``direction`` (unit) are 3-tuples, ``t_max`` broadcasts
    with them. With ``g = centre - origin`` (a pair, exact) and ``h = g.d``,
    the quadratic ``|d|^2 t^2 - 2 h t + c = 0``, ``c = |g|^2 - r^2``, is
    evaluated as :func:`reference.equations.hit.hit_stable`'s, as if in twice
    the precision: a segment leaving a surface (``c`` near 0) keeps the digits
    of ``c``, and the first root ``c/(h + sqrt(disc))`` does not cancel. When
    ``h <= 0`` the distance to the centre grows along the whole segment, so it
    is blocked only if the origin is inside the sphere, by more than a rounding
    (``|g| < r (1 - 1024 eps)``, ``eps`` the machine epsilon of the origin's
    precision): a sphere whose surface the origin lies on (a sphere listed
    twice) does not shadow it, whatever the sign of that rounding. When
    ``h > 0`` the segment heads for the centre and is blocked where the first
    root comes before ``t_max``.

    Examples
    --------
    From the origin along +Z, a unit sphere at ``z = 5`` blocks a segment
    longer than 4, not a shorter one; a segment leaving the sphere's own
    surface outward is not blocked:

    >>> import numpy as np
    >>> o, d = (np.zeros(1), np.zeros(1), np.zeros(1)), (np.zeros(1), np.zeros(1), np.ones(1))
    >>> bool(segment_blocked(o, d, 4.5, (0.0, 0.0, 5.0), 1.0)[0]), bool(segment_blocked(o, d, 3.5, (0.0, 0.0, 5.0), 1.0)[0])
    (True, False)
    >>> bool(segment_blocked(o, d, np.inf, (0.0, 0.0, -1.0), 1.0)[0])
    False
    """
    inside_factor = float((1 - 1024 * ops.eps(origin[0])) ** 2 - 1)
    centre = [ops.wide(ops.cast(c, origin[0])) for c in center]
    r = ops.wide(ops.cast(r, origin[0]))
    origin, direction = [ops.wide(o) for o in origin], tuple(ops.wide(d) for d in direction)
    with ops.quiet():
        g = [two_sum(centre[i], -origin[i]) for i in range(3)]
        *_, r, e = scaled(*(g_hi for g_hi, _ in g), r, ops=ops)
        g = [(ops.ldexp(g_hi, -e), ops.ldexp(g_lo, -e)) for g_hi, g_lo in g]
        h, c, quarter, k = quadratic(direction, g, r, ops=ops)
        inside = c[0] < r * r * inside_factor
        first = ops.ldexp(c[0] / (h[0] + ops.ldexp(ops.sqrt(ops.maximum(quarter[0], 0)), k)), e)
        return inside | ((h[0] > 0) & (quarter[0] >= 0) & (first < ops.wide(t_max)))
