"""The z-buffer of a tile: the nearest hit per sample.

Report section 1: "we simply iterate through every object in our universe,
and see if the ray intersects the object ... If it intersects multiple
objects, we simply render only point with the closest non-negative Z."
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..culling import spheres_in_tile
from ..sphere_arrays import SphereArrays


def nearest(sx, sy, spheres: SphereArrays, boxes: np.ndarray, row0: int, col0: int,
            hit: Callable[..., np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The nearest hit's ``z`` and sphere index on the tile of rays ``sx x sy`` (ties: the sphere listed first).

    ``(row0, col0)`` is the tile's first sample; only the spheres whose
    footprint box meets the tile are tested (:func:`reference.culling.spheres_in_tile`),
    in the order they are listed, with ``hit`` (:attr:`reference.numerics.Numerics.hit`).
    Returns ``z`` (``inf`` for none) and the index (``-1`` for none), shape ``(sx.size, sy.size)``.
    """
    z = np.full((sx.size, sy.size), np.inf, sx.dtype)
    ids = np.full(z.shape, -1, np.int32)
    for index in spheres_in_tile(boxes, row0, sx.size, col0, sy.size):
        box_k0, box_k1, box_l0, box_l1 = boxes[index].tolist()
        a0, a1 = max(box_k0 - row0, 0), min(box_k1 - row0, sx.size)
        b0, b1 = max(box_l0 - col0, 0), min(box_l1 - col0, sy.size)
        A, B, C = spheres.center[index]
        candidate = hit(sx[a0:a1, None], sy[None, b0:b1], A, B, C, spheres.radius[index])
        block_z, block_ids = z[a0:a1, b0:b1], ids[a0:a1, b0:b1]
        closer = candidate < block_z
        np.copyto(block_z, candidate, where=closer)
        np.copyto(block_ids, index, where=closer)
    return z, ids


def hit_indices(hit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of a tile's hits, in row-major order (``np.nonzero``, faster)."""
    return np.divmod(np.flatnonzero(hit), hit.shape[1])
