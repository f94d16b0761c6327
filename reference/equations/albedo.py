"""The albedo patterns: "a sphere painted with high and low albedo stripes" (report, Fig. 2).

Report section 1: "each sphere has an albedo (also per color channel), which is
simply a scalar value applied to our light function"; Fig. 14: "our RGB albedo
values don't need to have the same function". A constant albedo needs no
equation; the scene's pattern types (:class:`reference.albedo.Stripes`) call
:func:`stripes`.
"""

from __future__ import annotations

from .ops import NUMPY, Ops
from .vectors import dot


def stripes(n, axis, count, low, high, ops: Ops = NUMPY):
    """Equal-height bands along ``axis``: "high and low albedo stripes" (Fig. 2).

    With ``u = n . axis`` (``n`` the unit normal, both in the same space),
    ``k = min(count - 1, floor((u + 1)/2 * count))``; the value is ``high`` for
    even ``k`` and ``low`` for odd ``k``. The ``min`` puts the pole
    ``n = axis`` (``u = 1``) in the last band, not in a band of its own.

    Parameters
    ----------
    n : 3-tuple of arrays
        Unit normals.
    axis : 3-tuple of floats or arrays
        Unit axis of the bands.
    count : int or array
        Number of bands.
    low, high : float or array
        The two albedo values.

    Examples
    --------
    Four bands along X, from the pole ``-X`` (band 0, high) to ``+X`` (band 3, low):

    >>> import numpy as np
    >>> u = np.array([-1.0, -0.25, 0.25, 1.0])
    >>> stripes((u, 0 * u, 0 * u), (1.0, 0.0, 0.0), 4, 0.2, 1.0).tolist()
    [1.0, 0.2, 1.0, 0.2]
    """
    u = dot(n, axis)
    k = ops.minimum(count - 1, ops.floor((u + 1) / 2 * count))
    return ops.where(k - 2 * ops.floor(k / 2) == 0, high, low)
