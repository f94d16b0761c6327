"""Shadows in the NumPy backend: each light's shadow segments, tested against the spheres that may block them."""

from __future__ import annotations

import numpy as np

from ..culling import blockers
from ..equations import shadow
from ..equations.vectors import dot
from ..sphere_arrays import SphereArrays


def lit(p, n, w_light, distance, which, spheres: SphereArrays, light, filtered: bool = True) -> np.ndarray:
    """Per hit, 1 where ``light`` is not blocked and 0 where it is (``p``, ``n``, ``w_light``: 3-tuples).

    A sphere's own body blocks every light with ``n.l <= 0``; other spheres
    (:func:`reference.equations.shadow.may_shadow`) block where they meet the
    segment from ``P`` to the light (:func:`segment`). Only the spheres that
    can block one of the lit points are tested (:func:`reference.culling.blockers`).
    ``filtered = False``: every segment by the stable test alone (the same verdicts).
    """
    unblocked = np.asarray(dot(n, w_light) > 0)
    for index in blockers(np.stack(_rows(p, unblocked), axis=-1), light, spheres):
        others = unblocked & shadow.may_shadow(index, which)
        if others.any():
            blocked = segment(_rows(p, others), _rows(w_light, others), _rows([distance], others)[0],
                              tuple(spheres.center[index]), spheres.radius[index], filtered)
            unblocked[np.flatnonzero(others)[blocked]] = False
    return unblocked.astype(p[0].dtype)


def segment(origin, direction, t_max, center, r, filtered: bool = True) -> np.ndarray:
    """Whether each segment from ``origin`` along ``direction`` meets the sphere ``(center, r)`` before ``t_max``:
    the verdict of :func:`reference.equations.shadow.segment_blocked`, bit for bit.

    :func:`~reference.equations.shadow.segment_filter` decides in the render's
    precision with a forward error bound; only the segments it leaves undecided
    (a segment leaving a surface, a grazing one, one ending near its first root)
    go to the stable test, as in the drjit kernel. ``filtered = False``: the
    stable test on every segment.

    Examples
    --------
    >>> o, d = (np.zeros(3),) * 3, (np.zeros(3), np.zeros(3), np.ones(3))
    >>> segment(o, d, np.array([4.5, 3.5, 4.0]), (0.0, 0.0, 5.0), 1.0).tolist()
    [True, False, False]
    """
    if not filtered:
        return shadow.segment_blocked(origin, direction, t_max, center, r)
    blocked, decided = shadow.segment_filter(origin, direction, t_max, center, r)
    undecided = ~decided
    if undecided.any():
        blocked[undecided] = shadow.segment_blocked(_rows(origin, undecided), _rows(direction, undecided),
                                                    _rows([t_max], undecided)[0], center, r)
    return blocked


def _rows(vector, mask):
    """The entries ``mask`` of each component (a component every hit shares stays as it is; every entry kept:
    the components themselves)."""
    if mask.all():
        return tuple(vector)
    return tuple(c[mask] if np.ndim(c) else c for c in vector)
