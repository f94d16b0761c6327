"""Shadows in the NumPy backend: each light's shadow segments, tested against the spheres that may block them."""

from __future__ import annotations

import numpy as np

from ..culling import blockers
from ..equations import shadow
from ..equations.vectors import dot
from ..sphere_arrays import SphereArrays


def lit(p, n, w_light, distance, which, spheres: SphereArrays, light) -> np.ndarray:
    """Per hit, 1 where ``light`` is not blocked and 0 where it is (``p``, ``n``, ``w_light``: 3-tuples).

    A sphere's own body blocks every light with ``n.l <= 0``; other spheres
    (:func:`reference.equations.shadow.may_shadow`) block where they meet the
    segment from ``P`` to the light (:func:`reference.equations.shadow.segment_blocked`).
    Only the spheres that can block one of the lit points are tested
    (:func:`reference.culling.blockers`).
    """
    unblocked = np.asarray(dot(n, w_light) > 0)
    for index in blockers(np.stack(p, axis=-1)[unblocked], light, spheres):
        others = unblocked & shadow.may_shadow(index, which)
        if others.any():
            blocked = shadow.segment_blocked(_rows(p, others), _rows(w_light, others), _rows([distance], others)[0],
                                             tuple(spheres.center[index]), spheres.radius[index])
            unblocked[np.flatnonzero(others)[blocked]] = False
    return unblocked.astype(p[0].dtype)


def _rows(vector, mask):
    """The entries ``mask`` of each component (a component every hit shares stays as it is)."""
    return tuple(c[mask] if np.ndim(c) else c for c in vector)
