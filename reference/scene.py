"""The scene: camera, render settings, spheres and lights, as frozen dataclasses that check themselves.

Every default here is the documented default of the scene file format (see
docs/scene.md): a scene file states only what differs from these.
Constructing any of these types with a bad value raises
:class:`~reference.errors.SceneError` naming the type, the field and the
problem (``Sphere: radius: must be > 0, got -1``); the scene file
(:mod:`reference.scenefile`) only maps its tables onto these types and says
where in the file the field was. Values are stored in one form: floats,
tuples, unit directions. A scene is data, never mutated; a camera move gives
a :class:`CameraSpaceScene` (:func:`reference.camera.move_universe`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass, MISSING
from itertools import repeat

import numpy as np

from .albedo import Albedo, Constant, Stripes, albedo_entries
from .checks import boolean, choice, integer, number, rgb, unit, vec3
from .errors import SceneError, shown

__all__ = ["Albedo", "Bloom", "Blur", "Camera", "CameraSpaceScene", "Constant", "Light", "RenderSettings",
           "Scene", "Sphere", "Stripes", "unchecked"]

RGB = tuple[float, float, float]
Vec3 = tuple[float, float, float]

#: Largest accepted ``N * M * samples**2``: 2**28 samples, a 16384 x 16384 image at one sample.
MAX_SAMPLES_TOTAL = 2**28
#: Largest accepted resolution along one axis.
MAX_RESOLUTION = 65536
#: Largest accepted ``samples`` (S x S points per pixel).
MAX_SAMPLES = 64
#: The renderers of ``render.backend``: NumPy (:mod:`reference.render`, the definition) or Dr.Jit
#: (:mod:`reference.drjit_backend`, the same equations as one kernel).
BACKENDS = ("numpy", "drjit")
#: The magnitudes each precision holds at full precision: its smallest normal and its largest finite number.
#: A scene file's every nonzero number must lie within its precision's (docs/scene.md).
RANGES = {name: (float(np.finfo(name).tiny), float(np.finfo(name).max)) for name in ("float32", "float64")}
FLOAT32_RANGE = RANGES["float32"]
#: Fields that hold unit directions: a component below float32's range is 0 to its rounding, and is allowed.
UNIT_FIELDS = ("direction", "axis")


def _store(instance, name: str, value) -> None:
    """Set a checked field of a frozen instance (in ``__post_init__`` only)."""
    object.__setattr__(instance, name, value)


@dataclass(frozen=True)
class Camera:
    """The report's camera (section 1).

    "my camera consists of a focal point (the origin) and a rectangular surface
    on the XY plane of width "fieldOfView" and distance "focalLength"".
    ``resolution`` is ``(N, M)``: "N is the X resolution and M is the Y
    resolution". ``specular_exponent`` is the report's "specularconstant - a
    variable defined in the setup of the camera". ``position``, ``yaw``,
    ``pitch`` and ``roll`` (degrees) move the camera, which "is equivalent (in
    fact, implemented by) moving the entire universe around us".
    """

    focal_length: float = 1.0
    field_of_view: float = 1.0
    resolution: tuple[int, int] = (256, 256)
    specular_exponent: float = 20.0
    position: Vec3 = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    def __post_init__(self):
        source, res = type(self).__name__, self.resolution
        if not isinstance(res, (list, tuple)) or len(res) != 2:
            raise SceneError(source, "resolution", f"must be a list [N, M] of two integers, got {shown(res)}")
        _store(self, "resolution",
               tuple(integer(v, f"resolution[{i}]", source, lo=1, hi=MAX_RESOLUTION) for i, v in enumerate(res)))
        _store(self, "focal_length", number(self.focal_length, "focal_length", source, gt=0))
        _store(self, "field_of_view", number(self.field_of_view, "field_of_view", source, gt=0))
        _store(self, "specular_exponent", number(self.specular_exponent, "specular_exponent", source, ge=0))
        _store(self, "position", vec3(self.position, "position", source))
        for name in ("yaw", "pitch", "roll"):
            _store(self, name, number(getattr(self, name), name, source))

    @property
    def moved(self) -> bool:
        """Whether the camera is anywhere but at the origin looking along +Z."""
        return self.position != (0.0, 0.0, 0.0) or not self.yaw == self.pitch == self.roll == 0.0


@dataclass(frozen=True)
class Sphere:
    """A sphere: "each sphere is a struct that has fields for ambient,
    specular, and Lambertian light components per color channel", and "an
    albedo (also per color channel)". ``albedo`` holds one
    :class:`~reference.albedo.Albedo` per channel (a number given is stored as
    a :class:`~reference.albedo.Constant`). Weights may be given as one number
    for all three channels.
    """

    center: Vec3
    radius: float
    albedo: tuple[Albedo, Albedo, Albedo] = (1.0, 1.0, 1.0)
    ambient: RGB = (0.0, 0.0, 0.0)
    lambert: RGB = (1.0, 1.0, 1.0)
    specular: RGB = (0.0, 0.0, 0.0)

    def __post_init__(self):
        source = type(self).__name__
        _store(self, "center", vec3(self.center, "center", source))
        _store(self, "radius", number(self.radius, "radius", source, gt=0))
        _store(self, "albedo", albedo_entries(self.albedo, "albedo", source))
        for name in ("ambient", "lambert", "specular"):
            _store(self, name, rgb(getattr(self, name), name, source))


class SphereColumns:
    """Spheres given as columns: the base of :class:`reference.scene_table.SphereTable`, which a
    :class:`Scene` takes as its ``spheres`` (checked when the table is built)."""


@dataclass(frozen=True)
class Light:
    """A light, directional (``direction``: unit vector toward the light) or a
    point (``position``), exactly one of the two. "a RGB light with strengths
    [1,1,1] is a white light, [1,0,0] is a red light"; ``intensity`` scales
    the colour (report section 7: "the white light at an intensity of 1.6").
    Point lights have no falloff, as in the report. A direction is stored
    divided by its length.
    """

    direction: Vec3 | None = None
    position: Vec3 | None = None
    color: RGB = (1.0, 1.0, 1.0)
    intensity: float = 1.0

    def __post_init__(self):
        source = type(self).__name__
        has_dir, has_pos = self.direction is not None, self.position is not None
        if has_dir == has_pos:
            raise SceneError(source, "", "needs exactly one of direction or position"
                             + (", got both" if has_dir else ", got neither"))
        if has_dir:
            _store(self, "direction", unit(self.direction, "direction", source))
        else:
            _store(self, "position", vec3(self.position, "position", source))
        _store(self, "color", rgb(self.color, "color", source))
        _store(self, "intensity", number(self.intensity, "intensity", source, ge=0))

    @property
    def rgb(self) -> RGB:
        """``L_c = color_c * intensity``."""
        return tuple(c * self.intensity for c in self.color)


@dataclass(frozen=True)
class Blur:
    """Box blur over ``2 * radius + 1`` pixels along ``axis`` ("x": the
    vertical image axis, the report's X; "y": horizontal). Report section 6:
    "a simple vertical 1-pixel blur"."""

    axis: str = "x"
    radius: int = 1

    def __post_init__(self):
        source = type(self).__name__
        _store(self, "axis", choice(self.axis, ("x", "y"), "axis", source))
        _store(self, "radius", integer(self.radius, "radius", source, lo=0, hi=4096))


@dataclass(frozen=True)
class Bloom:
    """Report section 6, "linear/quadratic bloom": the excess over
    ``threshold`` (``falloff = "linear"``) or its square (``"quadratic"``),
    box-blurred over ``2 * radius + 1`` pixels in both axes, times
    ``strength``, added to the image."""

    threshold: float = 1.0
    strength: float = 1.0
    radius: int = 2
    falloff: str = "linear"

    def __post_init__(self):
        source = type(self).__name__
        _store(self, "threshold", number(self.threshold, "threshold", source, ge=0))
        _store(self, "strength", number(self.strength, "strength", source, ge=0))
        _store(self, "radius", integer(self.radius, "radius", source, lo=0, hi=4096))
        _store(self, "falloff", choice(self.falloff, ("linear", "quadratic"), "falloff", source))


@dataclass(frozen=True)
class RenderSettings:
    """How to render: see docs/scene.md, table ``[render]``."""

    numerics: str = "report"
    precision: str = "float64"
    samples: int = 1
    dynamic_range: str | float = "lights"
    shadows: bool = False
    post: tuple[Blur | Bloom, ...] = ()
    backend: str = "numpy"

    def __post_init__(self):
        source = type(self).__name__
        if self.dynamic_range != "lights":
            _store(self, "dynamic_range", number(self.dynamic_range, "dynamic_range", source, gt=0,
                                                 what='"lights" or a number'))
        _store(self, "shadows", boolean(self.shadows, "shadows", source))
        if not isinstance(self.post, (list, tuple)):
            raise SceneError(source, "post", f"must be a list of tables, got {shown(self.post)}")
        for i, step in enumerate(self.post):
            if not isinstance(step, (Blur, Bloom)):
                raise SceneError(source, f"post[{i}]", f"must be a Blur or a Bloom, got {shown(step)}")
        _store(self, "post", tuple(self.post))
        _store(self, "numerics", choice(self.numerics, ("report", "stable"), "numerics", source))
        _store(self, "precision", choice(self.precision, ("float64", "float32"), "precision", source))
        _store(self, "samples", integer(self.samples, "samples", source, lo=1, hi=MAX_SAMPLES))
        _store(self, "backend", choice(self.backend, BACKENDS, "backend", source))


@dataclass(frozen=True)
class Scene:
    """A whole scene, in world space; ``source`` names the file it came from, for messages."""

    camera: Camera = field(default_factory=Camera)
    render: RenderSettings = field(default_factory=RenderSettings)
    spheres: tuple[Sphere, ...] | SphereColumns = ()
    lights: tuple[Light, ...] = ()
    source: str = "<scene>"

    def __post_init__(self):
        for name, kind in (("camera", Camera), ("render", RenderSettings)):
            if not isinstance(getattr(self, name), kind):
                raise SceneError(self.source, name, f"must be a {kind.__name__}, got {shown(getattr(self, name))}")
        for name, kind in (("spheres", Sphere), ("lights", Light)):
            items = getattr(self, name)
            if isinstance(items, SphereColumns):  # columns, checked when built (reference.scene_table)
                continue
            if not isinstance(items, (list, tuple)):
                raise SceneError(self.source, name, f"must be a list of {kind.__name__}, got {shown(items)}")
            items = tuple(items)
            if not all(map(isinstance, items, repeat(kind))):  # one C loop; the index only for the message
                i, item = next((i, item) for i, item in enumerate(items) if not isinstance(item, kind))
                raise SceneError(self.source, f"{name}[{i}]", f"must be a {kind.__name__}, got {shown(item)}")
            _store(self, name, items)
        n, m = self.camera.resolution
        samples = self.render.samples
        if n * m * samples**2 > MAX_SAMPLES_TOTAL:
            raise SceneError(
                self.source,
                "camera.resolution",
                f"{n} x {m} pixels at render.samples = {samples} is "
                f"{n * m * samples**2} samples, more than the {MAX_SAMPLES_TOTAL} allowed",
            )


def _numbers(value, where: str, unit: bool = False):
    """Every float of a scene value, with its field path and whether it is a unit direction's component."""
    if isinstance(value, float):
        yield where, value, unit
    elif isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            yield from _numbers(item, f"{where}[{i}]", unit)
    elif is_dataclass(value) and not isinstance(value, type):
        for f in fields(value):
            if f.name != "source":
                yield from _numbers(getattr(value, f.name), f"{where}.{f.name}" if where else f.name,
                                    f.name in UNIT_FIELDS)


def check_range(scene: Scene) -> None:
    """A :class:`SceneError` for the first nonzero number of ``scene`` outside its precision's :data:`RANGES`.

    In float32 a value beyond the range would be cast to inf, or to 0 or a subnormal: a sphere would vanish,
    or a weight be lost, without a word. A subnormal (below the smallest normal number, in either precision)
    is flushed to 0 by the drjit backend, where the NumPy backend keeps it: a specular exponent of 5e-324
    gave ``0^0 = 1`` against ``0``. Unit directions may hold tiny components. The scene file applies it to
    every scene (:func:`reference.scenefile.scene_from_dict`); a scene built in code may call it, and the
    stability study, which renders such values on purpose, does not.
    """
    precision = scene.render.precision
    tiny, huge = RANGES[precision]
    for where, value, direction in _numbers(scene, ""):
        size = abs(value)
        if size > huge or (0 < size < tiny and not direction):
            side = (f"beyond {precision}'s largest number, {huge:.3g}" if size > huge
                    else f"below {precision}'s smallest normal number, {tiny:.3g} (a subnormal, which the drjit "
                         "backend flushes to 0)")
            advice = "; use float64" if precision == "float32" else ""
            raise SceneError(scene.source, where, f"is {value:g}, {side}: render.precision = \"{precision}\" "
                             f"holds magnitudes {tiny:.3g} to {huge:.3g} (or 0){advice}")


@dataclass(frozen=True)
class CameraSpaceScene(Scene):
    """A scene in camera space: the camera at the origin, looking along +Z, unrotated.

    What :func:`reference.camera.move_universe` returns and the renderer works
    in; sphere centres, light directions and positions and pattern axes are
    camera-space coordinates.
    """

    def __post_init__(self):
        super().__post_init__()
        if self.camera.moved:
            raise SceneError(self.source, "camera", "a camera-space scene's camera is at the origin, unrotated")


def unchecked(kind, **values):
    """An instance of the scene type ``kind`` built without its checks, for stress tests only.

    The numerical-stability study feeds the renderer values a scene cannot
    hold (a NaN centre, an infinite intensity); everywhere else, construct the
    types themselves.
    """
    instance = object.__new__(kind)
    for f in fields(kind):
        if f.name in values:
            value = values[f.name]
        elif f.default is not MISSING:
            value = f.default
        else:
            value = f.default_factory()
        object.__setattr__(instance, f.name, value)
    return instance
