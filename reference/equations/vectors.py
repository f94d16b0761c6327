"""Vectors as 3-tuples of arrays: the dot product and the stable normalisation."""

from __future__ import annotations

from .ops import NUMPY, Ops


def dot(u, w):
    """``u0 w0 + u1 w1 + u2 w2``, in that order, elementwise over the components' arrays.

    >>> dot((1.0, 2.0, 3.0), (4.0, -5.0, 6.0))
    12.0
    """
    return u[0] * w[0] + u[1] * w[1] + u[2] * w[2]


def length_stable(v, ops: Ops = NUMPY):
    """``|v|`` by ``hypot``, so no component is squared: free of overflow and underflow at any
    scene scale (``numerics = "stable"``).

    >>> float(length_stable((3e300, 4e300, 0.0))), float(length_stable((3e-320, 0.0, 4e-320)))
    (5e+300, 5e-320)
    """
    return ops.hypot(ops.hypot(v[0], v[1]), v[2])


def unit_stable(v, ops: Ops = NUMPY, length=None):
    """``v/|v|``, ``0`` where the length is 0, the length by :func:`length_stable` (or ``length``, where
    the caller has it already).

    >>> [float(c) for c in unit_stable((3e300, 4e300, 0.0))]
    [0.6, 0.8, 0.0]
    """
    if length is None:
        length = length_stable(v, ops=ops)
    with ops.quiet():
        safe = ops.where(length > 0, length, 1)
        return tuple(c / safe for c in v)
