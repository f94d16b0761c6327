"""Gradients of the drjit backend's image with respect to scene fields, and the fields a fit may free."""

from __future__ import annotations

import re

import drjit as dr
import numpy as np

from .. import camera as camera_rays
from ..errors import SceneError
from ..scene import CameraSpaceScene, Scene
from .device import Types, types
from .kernel import image as image_channels
from .scene_arrays import Spheres

#: The scene fields :func:`gradient` differentiates, by the last part of their dotted name.
SPHERE_FIELDS = ("center", "radius", "albedo", "ambient", "lambert", "specular")
LIGHT_FIELDS = ("color", "intensity", "direction", "position")
CAMERA_FIELDS = ("specular_exponent",)


def field_value(scene: Scene, field: str):
    """The value of a dotted field (``spheres[1].albedo``, ``lights[0].color``) as a float or 3-tuple.

    Raises
    ------
    SceneError
        The field does not exist, is not differentiable here, or is not a number or list of numbers.
    """
    match = re.fullmatch(r"(spheres|lights)\[(\d+)\]\.(\w+)|camera\.(\w+)", field.strip())
    if match is None:
        raise SceneError(scene.source, field, "expected spheres[i].FIELD, lights[i].FIELD or camera.FIELD")
    kind, index, name, camera_name = match.groups()
    if camera_name is not None:
        if camera_name not in CAMERA_FIELDS:
            raise SceneError(scene.source, field, f"not differentiable; choose from camera.{', camera.'.join(CAMERA_FIELDS)}")
        return getattr(scene.camera, camera_name)
    items = scene.spheres if kind == "spheres" else scene.lights
    known = SPHERE_FIELDS if kind == "spheres" else LIGHT_FIELDS
    if int(index) >= len(items):
        raise SceneError(scene.source, field, f"no {kind[:-1]} {index}: the scene has {len(items)}")
    if name not in known:
        raise SceneError(scene.source, field, f"not differentiable; choose from {', '.join(known)}")
    value = getattr(items[int(index)], name)
    if value is None or (isinstance(value, tuple) and not all(isinstance(v, (int, float)) for v in value)):
        raise SceneError(scene.source, field, f"must be a number or a list of numbers, got {value!r}")
    return value


class Parameters:
    """Gradient-carrying copies of scene fields (world space, as the scene file has them).

    :meth:`attach` adds each one's gradient to the camera-space values the
    kernel uses, as ``value + (expression - detach(expression))``: the value
    stays exactly the scene's (the NumPy backend's), the derivative is that
    of the expression (the camera move, the normalisation of a direction,
    ``L_c = color_c intensity``).
    """

    def __init__(self, scene: Scene, fields, T: Types):
        self.scene, self.T = scene, T
        self.variables = {}
        for field in fields:
            value = field_value(scene, field)
            width = 3 if isinstance(value, tuple) else 1
            values = value if width == 3 else (value,)
            variable = [T.Float(dtype_value) for dtype_value in np.asarray(values, scene.render.precision)]
            for v in variable:
                dr.enable_grad(v)
            self.variables[field.strip()] = variable

    def _get(self, field, default):
        return self.variables.get(field, default)

    def attach(self, moved: CameraSpaceScene, spheres: Spheres, T: Types) -> dict:
        rotation, position = camera_rays.camera_from_world(self.scene.camera)

        def point(p):
            return [sum(float(rotation[i, j]) * (p[j] - float(position[j])) for j in range(3)) for i in range(3)]

        def direction(d):
            length = dr.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            return [sum(float(rotation[i, j]) * d[j] / length for j in range(3)) for i in range(3)]

        def grad_only(expression):
            return expression - dr.detach(expression)

        lane = dr.arange(T.UInt, spheres.count + 1)
        out = {}
        for field, variable in self.variables.items():
            if field.startswith("spheres["):
                index = int(field[8:field.index("]")])
                name = field.rsplit(".", 1)[1]

                def add(array, expression):
                    return array + dr.select(lane == index, grad_only(expression), 0)

                if name == "center":
                    spheres.center = [add(a, e) for a, e in zip(spheres.center, point(variable))]
                elif name == "radius":
                    spheres.radius = add(spheres.radius, variable[0])
                elif name == "albedo":
                    spheres.uniform_albedo = [add(a, e) for a, e in zip(spheres.uniform_albedo, variable)]
                else:
                    setattr(spheres, name, [add(a, e) for a, e in zip(getattr(spheres, name), variable)])
            elif field == "camera.specular_exponent":
                value = dr.opaque(T.Float, np.dtype(moved.render.precision).type(moved.camera.specular_exponent))
                out[field] = value + grad_only(variable[0])
        dtype = np.dtype(moved.render.precision)
        for index, light in enumerate(moved.lights):
            original = self.scene.lights[index]
            color = self._get(f"lights[{index}].color", None)
            intensity = self._get(f"lights[{index}].intensity", None)
            if color is not None or intensity is not None:
                color = color or [T.Float(v) for v in original.color]
                intensity = (intensity or [T.Float(original.intensity)])[0]
                out[f"lights[{index}].rgb"] = tuple(dr.opaque(T.Float, v) + grad_only(c * intensity)
                                                    for v, c in zip(np.asarray(light.rgb, dtype), color))
            for name, transform, value in (("direction", direction, light.direction), ("position", point, light.position)):
                variable = self._get(f"lights[{index}].{name}", None)
                if variable is not None:
                    out[f"lights[{index}].{name}"] = tuple(dr.opaque(T.Float, dtype.type(v)) + grad_only(e)
                                                          for v, e in zip(value, transform(variable)))
        return out

    def gradients(self) -> dict:
        """Each field's gradient, shaped as its value: a float, or an array of 3."""
        out = {}
        for field, variable in self.variables.items():
            values = np.array([dr.grad(v).numpy()[0] for v in variable], np.float64)
            out[field] = values if len(variable) == 3 else float(values[0])
        return out


def image_tensor(scene: Scene, T: Types, params=None):
    """The image as a Dr.Jit tensor ``(N, M, 3)`` in output orientation (flipped), differentiable.

    Post steps are image operations of the NumPy backend and are not
    differentiated: a scene with ``post`` steps is refused.
    """
    if scene.render.post:
        raise SceneError(scene.source, "render.post", "gradients and fits are of the image before post steps; "
                         "remove them (render.post=[])")
    channels, _, _ = image_channels(camera_rays.move_universe(scene), T, params)
    n, m = scene.camera.resolution
    q = dr.arange(T.UInt, n * m * 3)
    out_pixel, c = q // 3, q % 3
    pixel = (n - 1 - out_pixel // m) * m + out_pixel % m  # the flip: the largest X in the top row
    value = dr.select(c == 0, dr.gather(T.Float, channels[0], pixel),
                      dr.select(c == 1, dr.gather(T.Float, channels[1], pixel), dr.gather(T.Float, channels[2], pixel)))
    return T.Tensor(value, shape=(n, m, 3))


def gradient(scene: Scene, loss, fields, *, where: str | None = None) -> tuple[float, dict]:
    """``loss(image)`` and its derivative with respect to each of ``fields``.

    Parameters
    ----------
    scene : Scene
        Rendered in its precision and numerics (``post`` must be empty).
    loss : callable
        Takes the image, a Dr.Jit tensor ``(N, M, 3)`` in output orientation
        as :func:`reference.render` returns it, and returns a Dr.Jit
        scalar, e.g. ``lambda image: dr.mean(dr.square(image - target))``.
    fields : sequence of str
        Dotted fields as in ``--set``: ``spheres[i].center``, ``.radius``,
        ``.albedo`` (constant), ``.ambient``, ``.lambert``, ``.specular``;
        ``lights[i].color``, ``.intensity``, ``.direction``, ``.position``;
        ``camera.specular_exponent``. World space, as in the scene file; a
        direction's derivative is that of the normalised direction.

    Returns
    -------
    (float, dict)
        The loss, and per field its gradient (a float, or an array of 3).

    Notes
    -----
    What is differentiated is the image at fixed discrete decisions: which
    sphere each sample hits, whether a light is blocked (shadows), which
    stripe band a normal falls in, and which side of each ``max(0, .)`` or
    clip it is on. The motion of silhouettes, shadow edges and stripe edges
    with a parameter (a discontinuity of the image) is not differentiated.
    """
    T = types(scene.render.precision, where)
    params = Parameters(scene, fields, T)
    value = loss(image_tensor(scene, T, params))
    dr.backward(value)
    return float(value.numpy().ravel()[0]), params.gradients()
