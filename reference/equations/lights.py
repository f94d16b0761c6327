"""Lights: directional and point, white or coloured (report sections 3 and 5).

"a RGB light with strengths [1,1,1] is a white light, [1,0,0] is a red light,
[1,.8,0] is a golden light". Point lights have no falloff (the report's light
"strength" does not depend on distance).
"""

from __future__ import annotations

import math

from .ops import NUMPY, Ops
from .vectors import dot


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
