"""The camera-space spheres as arrays, for gathering per hit by sphere index."""

from __future__ import annotations

from itertools import chain
from operator import attrgetter

import numpy as np

from .scene import CameraSpaceScene


class SphereArrays:
    """Centres, radii, weights and albedo of a camera-space scene's spheres, in one precision.

    Attributes are ``(count, 3)`` or ``(count,)`` arrays in the order the
    spheres are listed; ``albedo`` keeps each sphere's three entries,
    ``uniform_albedo`` the value of the uniform ones (0 for patterns) and
    ``patterned`` whether any entry is not uniform.
    """

    def __init__(self, scene: CameraSpaceScene, dtype):
        if not isinstance(scene, CameraSpaceScene):
            raise TypeError("SphereArrays needs a camera-space scene (reference.camera.move_universe)")
        spheres = scene.spheres
        self.count = len(spheres)
        # every number of every sphere in one pass (a Python loop over 100,000 spheres per field cost a tenth
        # of a second each), in float64 as the scene holds them; rounded to ``dtype`` once, below
        table = np.fromiter(chain.from_iterable((*s.center, s.radius, *s.ambient, *s.lambert, *s.specular)
                                                for s in spheres), np.float64, 13 * self.count).reshape(-1, 13)
        #: The centres and radii in float64, whatever ``dtype``: the culling bounds are computed in float64.
        self.center64, self.radius64 = table[:, 0:3], table[:, 3]
        self.center, self.radius = self.center64.astype(dtype), self.radius64.astype(dtype)
        self.ambient, self.lambert, self.specular = (table[:, i:i + 3].astype(dtype) for i in (4, 7, 10))
        self.albedo = [s.albedo for s in spheres]
        self.patterned = not all(map(attrgetter("uniform"), chain.from_iterable(self.albedo)))
        # a uniform entry is a float (its peak): read as one array, without a call per entry, where all are
        entries = (chain.from_iterable(self.albedo) if not self.patterned
                   else (a.peak if a.uniform else 0 for e in self.albedo for a in e))
        self.uniform_albedo = np.fromiter(entries, np.float64, 3 * self.count).astype(dtype).reshape(-1, 3)

    @staticmethod
    def gather(columns: np.ndarray, which: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The three columns of a ``(count, 3)`` array at the spheres ``which`` (one index per hit), each
        its own contiguous array."""
        return tuple(np.take(columns[:, i], which) for i in range(3))

    def geometry(self, which: np.ndarray) -> tuple[tuple, np.ndarray]:
        """Centres (a 3-tuple of ``(n,)`` arrays) and radii ``(n,)`` of the spheres ``which``."""
        return self.gather(self.center, which), np.take(self.radius, which)
