"""Our primary rays as Mitsuba is given them: world space, unit directions, output orientation.

The report's ray through pixel ``(i, j)`` is ``P(z) = [z (x/f), z (y/f), z]``
in camera space; here it is rotated into world space by the camera's pose
(:func:`reference.camera.world_from_camera_rotation`) and flipped to the
output's orientation, where Mitsuba's film rows and columns lie.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reference import render
from reference.camera import ray_slopes, world_from_camera_rotation
from reference.equations.lights import toward_light
from reference.post import flip
from reference.result import OUTPUTS, RenderResult
from reference.scene import Scene


@dataclass(frozen=True)
class Rays:
    """Our primary rays in world space, output orientation: ``origin`` (3,), unit ``direction`` (N, M, 3).

    ``length`` (N, M) is ``|(x/f, y/f, 1)|``, so ``z = t / length`` for a hit at distance ``t``.
    """

    origin: np.ndarray
    direction: np.ndarray
    length: np.ndarray


def primary_rays(scene: Scene) -> Rays:
    """Our rays ``P(z) = [z(x/f), z(y/f), z]`` at pixel centres, in world space, flipped to output orientation."""
    camera = scene.camera
    sx, sy = ray_slopes(camera)
    d_camera = np.stack(np.broadcast_arrays(sx[:, None], sy[None, :], np.ones((1, 1))), axis=-1)
    length = np.linalg.norm(d_camera, axis=-1)
    rotation = world_from_camera_rotation(camera.yaw, camera.pitch, camera.roll)
    d_world = (d_camera / length[..., None]) @ rotation.T
    return Rays(np.asarray(camera.position, dtype=np.float64), flip(d_world), flip(length))


def contains_camera(scene: Scene) -> np.ndarray:
    """Per sphere, whether the camera is inside it (the report culls such a sphere: its root has z < 0)."""
    o = np.asarray(scene.camera.position, dtype=np.float64)
    return np.array([np.linalg.norm(np.asarray(s.center) - o) < s.radius for s in scene.spheres], dtype=bool)


def toward_light_rows(light, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reference.equations.lights.toward_light` at points given as rows ``(n, 3)``: the unit vectors
    toward ``light`` as rows ``(n, 3)``, and the distances ``(n,)`` (``inf`` for a directional light)."""
    w_light, distance = toward_light(light.direction, light.position, tuple(points.T))
    return (np.stack(np.broadcast_arrays(*w_light, points[:, 0]), axis=-1)[:, :3],
            np.broadcast_to(np.asarray(distance, points.dtype), points.shape[:1]))


def render_ours(scene: Scene, outputs: tuple[str, ...]) -> RenderResult:
    """Our render of ``scene`` for a comparison, with ``outputs`` (every output where the backend is drjit).

    The drjit backend compiles its outputs into the kernel, as it does the
    resolution, precision and sample count (a kernel compile is most of a
    small scene's check), so asking every comparison of a scene for every
    output leaves one kernel per scene shape, shared with the backends check's
    full render; the NumPy backend computes only what is asked. The values
    compared are the same either way.
    """
    return render(scene, outputs=OUTPUTS if scene.render.backend == "drjit" else outputs)
