"""The report's pinhole camera (section 1) and camera moves by moving the universe.

"my camera consists of a focal point (the origin) and a rectangular surface on
the XY plane of width "fieldOfView" and distance "focalLength" ... This
rectangle is composed of an N by M array of points where N is the X resolution
and M is the Y resolution". X points up, Y to the right, the camera looks
along +Z.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .scene import Camera, CameraSpaceScene, Scene
from .scene_table import SphereTable


def image_plane_x(camera: Camera, samples: int = 1, dtype=np.float64) -> np.ndarray:
    """X coordinates of the image-plane points, one per row of the image.

    Pixel ``i`` of ``N`` (``i`` along X) holds ``S`` points
    ``x = ((i + (s + 0.5)/S)/N - 0.5) * W``, ``W`` = ``field_of_view``: the
    report's "rectangular surface ... of width "fieldOfView"". With ``S = 1``
    that is the pixel centre ``((i + 0.5)/N - 0.5) * W``. The ``N*S`` points
    are the centres of an ``N*S``-point grid, returned in that order.

    >>> image_plane_x(Camera(resolution=(4, 4), field_of_view=2.0)).tolist()
    [-0.75, -0.25, 0.25, 0.75]
    """
    n = camera.resolution[0] * samples
    k = np.arange(n, dtype=np.float64)
    return (((k + 0.5) / n - 0.5) * camera.field_of_view).astype(dtype)


def image_plane_y(camera: Camera, samples: int = 1, dtype=np.float64) -> np.ndarray:
    """Y coordinates of the image-plane points, one per column of the image.

    ``y = ((j + (s + 0.5)/S)/M - 0.5) * W * M/N``: the plane's extent along Y
    is ``W * M/N`` so that pixels are square.

    >>> image_plane_y(Camera(resolution=(2, 4), field_of_view=2.0)).tolist()
    [-1.5, -0.5, 0.5, 1.5]
    """
    n, m = camera.resolution
    k = np.arange(m * samples, dtype=np.float64)
    return (((k + 0.5) / (m * samples) - 0.5) * camera.field_of_view * m / n).astype(dtype)


def ray_slopes(camera: Camera, samples: int = 1, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """The rays' slopes ``(x/f, y/f)``, shapes ``(N*S,)`` and ``(M*S,)``.

    "a ray is projected from the origin through the point into space, such that
    F_x(z) = x/z and F_y(z) = y/z. Thus, a point on the ray is
    P(z) = [z(x/f), z(y/f), z]."

    >>> [s.tolist() for s in ray_slopes(Camera(resolution=(2, 2), field_of_view=2.0, focal_length=2.0))]
    [[-0.25, 0.25], [-0.25, 0.25]]
    """
    f = np.dtype(dtype).type(camera.focal_length)
    return image_plane_x(camera, samples, dtype) / f, image_plane_y(camera, samples, dtype) / f


def world_from_camera_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """``R = R_yaw @ R_pitch @ R_roll`` (angles in degrees), camera axes as columns.

    - yaw > 0 turns the view from +Z toward +Y (right), a rotation about X;
    - pitch > 0 turns the view from +Z toward -X (down): the report's "turning
      the camera "down" (pitch forward around Y)";
    - roll > 0 turns the camera's up axis from +X toward +Y, about Z.

    A yaw of 90 degrees turns the view (the third column) to +Y:

    >>> np.round(world_from_camera_rotation(90.0, 0.0, 0.0)[:, 2], 12).tolist()
    [0.0, 1.0, 0.0]
    """
    r_yaw, r_pitch, r_roll = (np.array(r, dtype=np.float64) for r in axis_rotations(
        *(f(math.radians(angle)) for angle in (yaw, pitch, roll) for f in (math.cos, math.sin))))
    return r_yaw @ r_pitch @ r_roll


def axis_rotations(cy, sy, cp, sp, cr, sr):
    """``R_yaw``, ``R_pitch``, ``R_roll`` of :func:`world_from_camera_rotation` from the cosine and sine of
    each angle, as nested tuples of plain arithmetic (any array type: the gradients' Dr.Jit values).

    >>> axis_rotations(1.0, 0.0, 0.0, 1.0, 1.0, 0.0)[1]
    ((0.0, 0, -1.0), (0, 1, 0), (1.0, 0, 0.0))
    """
    return (((1, 0, 0), (0, cy, sy), (0, -sy, cy)),
            ((cp, 0, -sp), (0, 1, 0), (sp, 0, cp)),
            ((cr, -sr, 0), (sr, cr, 0), (0, 0, 1)))


def camera_from_world(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of ``world_from_camera = T(position) R``: ``(R^T, position)``.

    A world point maps as ``p_camera = R^T (p_world - position)``, a direction
    as ``d_camera = R^T d_world``.
    """
    rotation = world_from_camera_rotation(camera.yaw, camera.pitch, camera.roll)
    return rotation.T, np.asarray(camera.position, dtype=np.float64)


def move_universe(scene: Scene) -> CameraSpaceScene:
    """The same scene in camera space: seen from a camera at the origin looking along +Z.

    "rotate and track the camera, which is equivalent (in fact, implemented by)
    moving the entire universe around us in a rather geocentric fashion."
    Sphere centres, light directions and positions and pattern axes are mapped
    by ``camera_from_world``; the returned camera has no position or rotation.
    A scene whose camera is not moved keeps its coordinates.
    """
    if isinstance(scene, CameraSpaceScene):
        return scene
    fields = {name: getattr(scene, name) for name in ("camera", "render", "spheres", "lights", "source")}
    cam = scene.camera
    if not cam.moved:
        return CameraSpaceScene(**fields)
    rotation, position = camera_from_world(cam)

    def point(p):
        return tuple(float(v) for v in rotation @ (np.asarray(p, dtype=np.float64) - position))

    def direction(d):
        return tuple(float(v) for v in rotation @ np.asarray(d, dtype=np.float64))

    if isinstance(scene.spheres, SphereTable):  # columns: moved as columns
        spheres = scene.spheres.moved(rotation, position)
    else:
        spheres = tuple(
            replace(s, center=point(s.center), albedo=tuple(a.rotated(rotation) for a in s.albedo)) for s in scene.spheres
        )
    lights = tuple(
        replace(light, direction=direction(light.direction)) if light.direction is not None
        else replace(light, position=point(light.position))
        for light in scene.lights
    )
    still = replace(cam, position=(0.0, 0.0, 0.0), yaw=0.0, pitch=0.0, roll=0.0)
    return CameraSpaceScene(**{**fields, "camera": still, "spheres": spheres, "lights": lights})
