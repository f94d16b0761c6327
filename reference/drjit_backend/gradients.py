"""Gradients of the drjit backend's image with respect to scene fields, and the fields a fit may free."""

from __future__ import annotations

import math
import re

import drjit as dr
import numpy as np

from .. import camera as camera_rays
from ..albedo import Stripes
from ..errors import SceneError
from ..scene import CameraSpaceScene, Scene
from .device import Types, aligned, types
from .kernel import image as image_channels
from .scene_arrays import Spheres

#: The scene fields :func:`gradient` differentiates, by the last part of their dotted name.
SPHERE_FIELDS = ("center", "radius", "albedo", "ambient", "lambert", "specular")
LIGHT_FIELDS = ("color", "intensity", "direction", "position")
CAMERA_FIELDS = ("specular_exponent", "position", "yaw", "pitch", "roll")
#: The camera's angles (degrees): free, they turn the universe about the camera.
ANGLES = ("yaw", "pitch", "roll")


def split_field(field: str) -> tuple[str, int | None]:
    """A dotted field and its component: ``spheres[0].center[2]`` is component 2 of ``spheres[0].center``.

    >>> split_field("spheres[0].center[2]"), split_field("lights[1].color")
    (('spheres[0].center', 2), ('lights[1].color', None))
    """
    match = re.fullmatch(r"(.+\.\w+)\[(\d+)\]", field.strip())
    return (match[1], int(match[2])) if match else (field.strip(), None)


def field_value(scene: Scene, field: str):
    """The value of a dotted field (``spheres[1].albedo``, ``lights[0].color``) as a float or 3-tuple; of one
    component of a list (``spheres[0].center[0]``), a float.

    Raises
    ------
    SceneError
        The field does not exist, is not differentiable here, or is not a number or list of numbers.
    """
    whole, component = split_field(field)
    if component is not None:
        value = field_value(scene, whole)
        if not isinstance(value, tuple):
            raise SceneError(scene.source, field, f"{whole} is a number, not a list: use {whole}")
        if component >= len(value):
            raise SceneError(scene.source, field, f"{whole} has {len(value)} components, 0-{len(value) - 1}")
        return value[component]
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


def grad_only(expression):
    """``expression - detach(expression)``: 0, with the expression's derivative."""
    return expression - dr.detach(expression)


class Geometry:
    """The camera-space spheres and lights of ``moved`` as float64 Dr.Jit values (opaque: one kernel whatever
    the scene), for the boundary term's curves (:mod:`reference.drjit_backend.boundary`); ``carried`` adds
    gradients, per ``(name, index)``: ``center``, ``radius`` (spheres), ``direction``, ``position`` (lights),
    ``axis`` (a stripe pattern's, indexed ``(sphere, its camera-space axis)``: the camera's angles turn it),
    each a list of values or a function that makes it, called where a curve first asks (a camera move
    carries every sphere's, and a scene's curves touch few of them)."""

    def __init__(self, moved: CameraSpaceScene, T64: Types, carried: dict):
        self.moved, self.T64, self.carried = moved, T64, carried
        self._opaque = {}

    def _value(self, name, index, values):
        key = (name, index)
        if key not in self._opaque:  # each made once: an opaque value is a copy to memory
            self._opaque[key] = [dr.opaque(self.T64.Float, float(v)) for v in values]
        base = self._opaque[key]
        extra = self.carried.get((name, index))
        if extra is None:
            return base
        if callable(extra):  # made once, where a curve first asks
            extra = self.carried[(name, index)] = extra()
        return [b + e for b, e in zip(base, extra)]

    def center(self, j):
        return tuple(self._value("center", j, self.moved.spheres[j].center))

    def radius(self, j):
        return self._value("radius", j, (self.moved.spheres[j].radius,))[0]

    def axis(self, j, axis):
        """Sphere ``j``'s stripe axis ``axis`` (camera space, as ``moved`` has it)."""
        return tuple(self._value("axis", (j, tuple(axis)), axis))

    def light(self, index):
        light = self.moved.lights[index]
        if light.position is None:
            return tuple(self._value("direction", index, light.direction)), None
        return None, tuple(self._value("position", index, light.position))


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
        # a component (spheres[0].center[0]) differentiates its whole field; gradients() returns its part
        self.requested = [(field.strip(), *split_field(field)) for field in fields]
        for field in dict.fromkeys(whole for _, whole, _ in self.requested):
            value = field_value(scene, field)
            width = 3 if isinstance(value, tuple) else 1
            values = value if width == 3 else (value,)
            # opaque: the kernel is the same whatever the values (a literal would be compiled into it)
            variable = [dr.opaque(T.Float, v) for v in np.asarray(values, scene.render.precision)]
            for v in variable:
                dr.enable_grad(v)
            self.variables[field.strip()] = variable

    def _get(self, field, default):
        return self.variables.get(field, default)

    def _camera_move(self, T: Types, dtype):
        """``point(p)`` and ``direction(d)``: world-space values to camera space, as Dr.Jit expressions (the
        direction normalised), the camera's rotation and position opaque (one kernel whatever the camera).
        Where a camera field is free, its derivative is in them: ``R^T`` of the angles
        (:func:`reference.camera.axis_rotations`), ``p - position``."""
        rotation, position = camera_rays.camera_from_world(self.scene.camera)
        rotation = [[dr.opaque(T.Float, dtype.type(rotation[i, j])) for j in range(3)] for i in range(3)]
        position = [dr.opaque(T.Float, dtype.type(position[j])) for j in range(3)]
        if self._camera_turned():
            turned = self._rotation(T, dtype)
            rotation = [[rotation[i][j] + grad_only(turned[j][i]) for j in range(3)] for i in range(3)]  # R^T
        free = self.variables.get("camera.position")
        if free is not None:
            position = [p + grad_only(T.Float(v)) for p, v in zip(position, free)]

        def point(p):
            return [sum(rotation[i][j] * (T.Float(p[j]) - position[j]) for j in range(3)) for i in range(3)]

        def direction(d):
            d = [T.Float(c) for c in d]
            length = dr.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            return [sum(rotation[i][j] * d[j] / length for j in range(3)) for i in range(3)]

        return point, direction

    def _rotation(self, T: Types, dtype):
        """``R = R_yaw R_pitch R_roll`` as Dr.Jit expressions of the angles (degrees), the free ones the
        variables, the others opaque."""
        trig = []
        for name in ANGLES:
            angle = self.variables.get(f"camera.{name}", [dr.opaque(T.Float, dtype.type(getattr(self.scene.camera, name)))])
            radians = T.Float(angle[0]) * (math.pi / 180)
            trig += [dr.cos(radians), dr.sin(radians)]
        r_yaw, r_pitch, r_roll = camera_rays.axis_rotations(*trig)

        def product(a, b):
            return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]

        return product(product(r_yaw, r_pitch), r_roll)

    def _camera_free(self) -> bool:
        """Whether a camera field that moves the universe (its position or an angle) is free."""
        return any(f"camera.{name}" in self.variables for name in ("position", *ANGLES))

    def _camera_turned(self) -> bool:
        """Whether one of the camera's angles is free: the universe, and every stripe pattern's axis, turns."""
        return any(f"camera.{name}" in self.variables for name in ANGLES)

    def moving(self) -> tuple[set, set]:
        """The spheres and lights (indices) whose geometry a requested field moves: their curves move."""
        spheres, lights = set(), set()
        for field in self.variables:
            match = re.fullmatch(r"(spheres|lights)\[(\d+)\]\.(center|radius|direction|position)", field)
            if match:
                (spheres if match[1] == "spheres" else lights).add(int(match[2]))
        if self._camera_free():  # the camera moves every curve
            spheres, lights = set(range(len(self.scene.spheres))), set(range(len(self.scene.lights)))
        return spheres, lights

    def _world(self, T: Types, dtype, field: str, value):
        """The field's variable where it is free, else its world-space value, opaque."""
        variable = self.variables.get(field)
        return variable if variable is not None else [dr.opaque(T.Float, dtype.type(v)) for v in value]

    def camera_space(self, moved: CameraSpaceScene, T64: Types):
        """The camera-space geometry as float64 Dr.Jit values, ``(values, fixed)``: :class:`Geometry`
        accessors, ``values`` carrying the requested fields' gradients (``value + (e - detach(e))``),
        ``fixed`` the same values without."""
        dtype = np.dtype(np.float64)
        point, direction = self._camera_move(T64, dtype)
        camera = self._camera_free()
        turned = self._camera_turned()
        carried = {}  # (name, index) -> a function making the gradient's part, called for the curves' spheres only

        def part(transform, field, value):
            return lambda: [grad_only(e) for e in transform(self._world(T64, dtype, field, value))]

        for j, sphere in enumerate(self.scene.spheres):
            field = f"spheres[{j}].center"
            if camera or field in self.variables:
                carried[("center", j)] = part(point, field, sphere.center)
            if f"spheres[{j}].radius" in self.variables:
                carried[("radius", j)] = part(lambda r: [T64.Float(r[0])], f"spheres[{j}].radius", (sphere.radius,))
            if turned:  # a band's edge turns with the axis (inside a band the albedo is constant: no interior part)
                for world, seen in zip(sphere.albedo, moved.spheres[j].albedo):
                    if isinstance(world, Stripes):  # the axis is no field: its world value, opaque
                        carried[("axis", (j, tuple(seen.axis)))] = part(direction, "", world.axis)
        for index, light in enumerate(self.scene.lights):
            for name, transform, value in (("direction", direction, light.direction),
                                           ("position", point, light.position)):
                field = f"lights[{index}].{name}"
                if value is not None and (camera or field in self.variables):
                    carried[(name, index)] = part(transform, field, value)
        return Geometry(moved, T64, carried), Geometry(moved, T64, {})

    def attach(self, moved: CameraSpaceScene, spheres: Spheres, T: Types) -> dict:
        dtype = np.dtype(moved.render.precision)
        point, direction = self._camera_move(T, dtype)
        camera = self._camera_free()

        lane = dr.arange(T.UInt, spheres.count + 1)
        out = {}
        for field, variable in self.variables.items():
            if field.startswith("spheres["):
                index = int(field[8:field.index("]")])
                name = field.rsplit(".", 1)[1]

                def add(array, expression):
                    return array + dr.select(lane == index, grad_only(expression), 0)

                if name == "center":
                    continue  # with every centre the camera moves, below
                elif name == "radius":
                    spheres.radius = add(spheres.radius, variable[0])
                elif name == "albedo":
                    spheres.uniform_albedo = [add(a, e) for a, e in zip(spheres.uniform_albedo, variable)]
                else:
                    setattr(spheres, name, [add(a, e) for a, e in zip(getattr(spheres, name), variable)])
            elif field == "camera.specular_exponent":
                value = dr.opaque(T.Float, np.dtype(moved.render.precision).type(moved.camera.specular_exponent))
                out[field] = value + grad_only(variable[0])
        if camera:  # every centre moves: the world's centres as columns, the free ones' variables in them
            world = [aligned(T.Float, np.append([sphere.center[i] for sphere in self.scene.spheres], 0).astype(dtype))
                     for i in range(3)]
            for j in range(len(self.scene.spheres)):
                free = self.variables.get(f"spheres[{j}].center")
                if free is not None:
                    world = [w + dr.select(lane == j, grad_only(T.Float(v)), 0) for w, v in zip(world, free)]
            spheres.center = [a + grad_only(e) for a, e in zip(spheres.center, point(world))]
        else:
            for j in range(len(self.scene.spheres)):
                free = self.variables.get(f"spheres[{j}].center")
                if free is not None:
                    spheres.center = [a + dr.select(lane == j, grad_only(e), 0)
                                      for a, e in zip(spheres.center, point(free))]
        for index, light in enumerate(moved.lights):
            original = self.scene.lights[index]
            color = self._get(f"lights[{index}].color", None)
            intensity = self._get(f"lights[{index}].intensity", None)
            if color is not None or intensity is not None:
                color = color or [dr.opaque(T.Float, dtype.type(v)) for v in original.color]
                intensity = (intensity or [dr.opaque(T.Float, dtype.type(original.intensity))])[0]
                out[f"lights[{index}].rgb"] = tuple(dr.opaque(T.Float, v) + grad_only(c * intensity)
                                                    for v, c in zip(np.asarray(light.rgb, dtype), color))
            for name, transform, value, world in (("direction", direction, light.direction, original.direction),
                                                  ("position", point, light.position, original.position)):
                field = f"lights[{index}].{name}"
                if value is not None and (camera or field in self.variables):  # a camera move moves every light
                    out[field] = tuple(dr.opaque(T.Float, dtype.type(v)) + grad_only(e)
                                       for v, e in zip(value, transform(self._world(T, dtype, field, world))))
        # every differentiated value as wide as the kernel: the reverse pass is then one kernel (a value of one
        # entry takes its derivative by a reduction of its own, which runs the whole pass again)
        n, m = moved.camera.resolution
        width = n * m * moved.render.samples ** 2
        spheres.read_wide(width)
        zero = dr.zeros(T.UInt, width)

        def wide(value):
            return dr.gather(T.Float, value, zero) if dr.grad_enabled(value) else value

        return {key: tuple(wide(v) for v in value) if isinstance(value, tuple) else wide(value)
                for key, value in out.items()}

    def settle(self) -> None:
        """Evaluate every field's gradient as it stands (``dr.eval``)."""
        dr.eval(*(dr.grad(v) for variable in self.variables.values() for v in variable))

    def gradients(self) -> dict:
        """Each requested field's gradient, shaped as its value: a float (a number, or one component), or an
        array of 3."""
        out = {}
        for field, whole, component in self.requested:
            variable = self.variables[whole]
            values = np.array([dr.grad(v).numpy()[0] for v in variable], np.float64)
            out[field] = float(values[component]) if component is not None else (
                values if len(variable) == 3 else float(values[0]))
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


def gradient(scene: Scene, loss, fields, *, where: str | None = None, boundary: bool = True) -> tuple[float, dict]:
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
        ``camera.specular_exponent``, ``camera.position``, ``camera.yaw``,
        ``.pitch``, ``.roll`` (degrees; a stripe pattern's axis turns with them); or one component of a list field
        (``spheres[0].center[0]``). World space, as in the scene file; a
        direction's derivative is that of the normalised direction.
    boundary : bool
        Add the boundary term (default): the motion of silhouettes, of the
        curves where two spheres meet, of shadow edges, of stripe band edges
        and of the terminator where a shadow cuts the specular term. Without
        it, the interior term alone (what automatic differentiation of the
        kernel gives, as Mitsuba's ``direct`` integrator does).

    Returns
    -------
    (float, dict)
        The loss, and per field its gradient (a float, or an array of 3).

    Notes
    -----
    The image is a pixel's mean over its ``S x S`` points, the box of the
    pixel; what is differentiated is its limit as ``S`` grows, the pixel's
    integral. Its derivative is the interior term, the kernel differentiated
    at fixed discrete decisions (which sphere each sample hits, whether a light
    is blocked, which stripe band a normal falls in, which side of each
    ``max(0, .)``), its integral taken by the render's own ``S x S`` points;
    plus the boundary term, the integral along each curve where those
    decisions change of the jump in radiance times the curve's normal velocity
    (:mod:`reference.drjit_backend.boundary`, the curves in closed form in
    :mod:`reference.equations.edges`), by a deterministic quadrature.
    """
    from . import boundary as edges_term

    T = types(scene.render.precision, where)
    params = Parameters(scene, fields, T)
    spheres, lights = params.moving()
    edged = boundary and bool(spheres or lights)
    image = image_tensor(scene, T, params)
    # the loss's derivative with respect to each pixel, then the chain rule into the interior term
    pixels = T.Tensor(dr.detach(image.array), image.shape)
    dr.enable_grad(pixels)
    value = loss(pixels)
    dr.backward(value)
    per_pixel = dr.grad(pixels).array
    dr.backward(dr.sum(image.array * per_pixel), flags=dr.ADFlag.Default | dr.ADFlag.AllowNoGrad)
    if edged:
        dr.schedule(per_pixel)
        params.settle()  # launches the interior term's kernels and returns: the host makes the curves meanwhile
        moved = camera_rays.move_universe(scene)
        T64 = types("float64", where)
        values, fixed = params.camera_space(moved, T64)
        shading = edges_term.Shading(moved)
        found = edges_term.boundary_points(moved, fixed, T64, spheres, lights, scene.render.samples)
        found = edges_term.place_junctions(edges_term.shade_boundary(found, shading, T64), shading, T64)
        found = edges_term.shade_correction(found, shading, T64)  # launched: read by silhouette_correction
        n, m = scene.camera.resolution
        per_pixel = np.asarray(per_pixel.numpy(), np.float64).reshape(n, m, 3)[::-1]  # render orientation
        edges_term.boundary_loss(found, values, per_pixel, T64, params.settle)
        edges_term.silhouette_correction(found, values, per_pixel, T64, params.settle)
    return float(value.numpy().ravel()[0]), params.gradients()
