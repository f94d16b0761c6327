"""The camera-space spheres as arrays, for gathering per hit by sphere index."""

from __future__ import annotations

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
        self.center = np.array([s.center for s in spheres], dtype=dtype).reshape(-1, 3)
        self.radius = np.array([s.radius for s in spheres], dtype=dtype)
        self.ambient = np.array([s.ambient for s in spheres], dtype=dtype).reshape(-1, 3)
        self.lambert = np.array([s.lambert for s in spheres], dtype=dtype).reshape(-1, 3)
        self.specular = np.array([s.specular for s in spheres], dtype=dtype).reshape(-1, 3)
        self.albedo = [s.albedo for s in spheres]
        self.patterned = not all(a.uniform for s in spheres for a in s.albedo)
        # a uniform entry is a float (its peak): read as one array, without a call per entry, where all are
        entries = self.albedo if not self.patterned else [[a.peak if a.uniform else 0 for a in e] for e in self.albedo]
        self.uniform_albedo = np.array(entries, dtype=dtype).reshape(-1, 3)

    @staticmethod
    def gather(columns: np.ndarray, which: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The three columns of a ``(count, 3)`` array at the spheres ``which`` (one index per hit), each
        its own contiguous array."""
        return tuple(np.take(columns[:, i], which) for i in range(3))

    def geometry(self, which: np.ndarray) -> tuple[tuple, np.ndarray]:
        """Centres (a 3-tuple of ``(n,)`` arrays) and radii ``(n,)`` of the spheres ``which``."""
        return self.gather(self.center, which), np.take(self.radius, which)
