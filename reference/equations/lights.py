"""Lights: directional and point, white or coloured (report sections 3 and 5).

"a RGB light with strengths [1,1,1] is a white light, [1,0,0] is a red light,
[1,.8,0] is a golden light". Point lights have no falloff (the report's light
"strength" does not depend on distance).
"""

from __future__ import annotations

import math

from .ops import NUMPY, Ops
from .vectors import dot, length_stable, unit_stable


def toward_light(direction, position, p, ops: Ops = NUMPY):
    """The unit vector toward the light at points ``p`` (``w_light``), and the distance.

    Directional (``position`` is ``None``): the light's ``direction`` ("the
    unit vector toward the light source") everywhere, at infinite distance.
    Point (``direction`` is ``None``): ``(position - p)/|position - p|``.
    ``direction``, ``position`` and ``p`` are 3-tuples.

    >>> toward_light((0.0, 0.0, -1.0), None, (1.0, 2.0, 3.0))
    ((0.0, 0.0, -1.0), inf)
    >>> w, distance = toward_light(None, (1.0, 5.0, 7.0), (1.0, 2.0, 3.0))
    >>> [float(c) for c in w], float(distance)
    ([0.0, 0.6, 0.8], 5.0)
    """
    if position is None:
        return direction, math.inf
    offset = tuple(q - p_i for q, p_i in zip(position, p))
    with ops.quiet():
        distance = ops.sqrt(dot(offset, offset))
        return tuple(o / distance for o in offset), distance


def toward_light_stable(direction, position, p, ops: Ops = NUMPY):
    """:func:`toward_light` with the distance by ``hypot`` and the unit vector by
    :func:`~reference.equations.vectors.unit_stable` (``numerics = "stable"``).

    ``sqrt(dot(offset, offset))`` squares the offset: at a scene scale of 1e-200
    the square underflows to 0 (the unit vector becomes inf), at 1e200 it
    overflows (the vector becomes 0). ``hypot`` squares nothing, so the
    direction and the distance are those of scale 1 times the scale.

    >>> w, distance = toward_light_stable(None, (1e-200, 5e-200, 7e-200), (1e-200, 2e-200, 3e-200))
    >>> [round(float(c), 12) for c in w], round(float(distance) / 1e-200, 12)
    ([0.0, 0.6, 0.8], 5.0)
    >>> float(toward_light(None, (1e-200, 5e-200, 7e-200), (1e-200, 2e-200, 3e-200))[1])
    0.0
    """
    if position is None:
        return direction, math.inf
    offset = tuple(q - p_i for q, p_i in zip(position, p))
    distance = length_stable(offset, ops=ops)
    return unit_stable(offset, ops=ops, length=distance), distance
