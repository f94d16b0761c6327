"""Our scene as a Mitsuba 3 scene dictionary: the one place the translation lives.

Facts of Mitsuba 3.9.1 this relies on (each checked in ``tests/test_validation_*.py``):

- the ``perspective`` sensor looks along its local +Z with +Y up and +X to the
  image's *left*; ``look_at(origin=0, target=+Z, up=+X)`` therefore puts our X
  (up) on the image's up axis and our Y on its right, so Mitsuba's film rows
  and columns are our output orientation (largest X in the top row);
- ``fov_axis`` defaults to ``x`` (the film's width, our Y) and pixels are
  square, so ``fov = 2 atan(W M / (2 N f))``, our image plane's extent along Y;
- rays start on the near-clip plane, so ``near_clip`` is set small (hits
  closer than it are missed; see :data:`NEAR_CLIP`);
- the ``stratified`` sampler with ``jitter = False`` and one sample puts it
  at the pixel centre, and ``hdrfilm``'s default filter is a gaussian, so the
  filter is ``box`` (a box over the pixel: a pixel-area average);
- ``diffuse`` returns ``reflectance cos / pi`` and a ``directional`` emitter of
  ``irradiance`` E gives ``reflectance E cos / pi``: with ``E = pi L`` and
  ``reflectance = albedo lambert`` that is the report's Lambertian term;
  ``direction`` is the direction light travels, the negative of our "toward
  the light".

The camera is placed as our scene file defines it, ``world_from_camera =
T(position) R_yaw R_pitch R_roll``, but built from Mitsuba's own transforms
(``translate``, ``rotate``, ``look_at``), and spheres and lights are given in
world space, so Mitsuba checks our camera moves too.
"""

from __future__ import annotations

import math

import numpy as np

from reference.scene import Scene, Sphere

from .. import attribution
from . import all_lights, phong_bsdf, point_no_falloff, stripes_texture
from ..attribution import Declaration

#: Mitsuba's near-clip distance, relative to the scene's extent (hits closer are missed).
NEAR_CLIP = 1e-6


def fov_degrees(scene: Scene) -> float:
    """Mitsuba's horizontal ``fov``: our image plane's extent ``W M / N`` along Y at distance ``f``."""
    camera = scene.camera
    n, m = camera.resolution
    return math.degrees(2 * math.atan(camera.field_of_view * m / n / (2 * camera.focal_length)))


def scene_extent(scene: Scene) -> float:
    """The largest distance from the camera to any point of any sphere (at least 1)."""
    position = np.asarray(scene.camera.position, dtype=np.float64)
    far = [np.linalg.norm(np.asarray(s.center) - position) + s.radius for s in scene.spheres]
    return max([1.0, *far])


def world_from_sensor(scene: Scene):
    """Mitsuba's sensor ``to_world``: our camera pose, then our axes onto Mitsuba's.

    ``rotate`` is right-handed, so yaw (+Z toward +Y, about X) is ``-yaw``,
    pitch (+Z toward -X, about Y) is ``-pitch``, roll (+X toward +Y, about Z)
    is ``+roll``.
    """
    import mitsuba as mi

    camera = scene.camera
    return (mi.ScalarTransform4f()
            .translate(list(camera.position))
            .rotate([1, 0, 0], -camera.yaw)
            .rotate([0, 1, 0], -camera.pitch)
            .rotate([0, 0, 1], camera.roll)
            .look_at(origin=[0, 0, 0], target=[0, 0, 1], up=[1, 0, 0]))


def sphere_id(index: int) -> str:
    """The Mitsuba object id of our sphere ``index``."""
    return f"sphere_{index:04d}"


def sphere_index(shape_id: str) -> int:
    """Our sphere index from a Mitsuba shape id (inverse of :func:`sphere_id`)."""
    return int(shape_id.rsplit("_", 1)[1])


def _rgb(value) -> dict:
    return {"type": "rgb", "value": [float(v) for v in value]}


def albedo_texture(sphere: Sphere, weights, *, emission: bool = False) -> dict:
    """``albedo_c(P) weight_c`` as the texture :func:`validation.attribution.texture_of` chooses: Mitsuba's
    constant ``rgb``, or our :mod:`validation.mitsuba.stripes_texture`.

    ``emission``: the texture is an emitter's radiance (in spectral variants an
    emission spectrum, as Mitsuba's parser makes of an emitter's ``rgb``).
    """
    if attribution.texture_of(sphere) == attribution.CONSTANT:
        return _rgb([a.peak * w for a, w in zip(sphere.albedo, weights)])
    texture = {"type": stripes_texture.NAME, **({"emission": True} if emission else {})}
    for c, entry, weight in zip(stripes_texture.CHANNELS, sphere.albedo, weights):
        axis, count, low, high = entry.bands
        texture.update({f"axis_{c}": list(axis), f"count_{c}": int(count), f"low_{c}": low * weight,
                        f"high_{c}": high * weight})
    return texture


def sphere_dict(sphere: Sphere, specular_exponent: float, *, gated: bool = True, shades: bool = True) -> dict:
    """A sphere with its BSDF and, where it has ambient, its emission, each the part :mod:`validation.attribution`
    chooses for it.

    Lambert-only spheres get Mitsuba's ``diffuse`` with ``reflectance =
    albedo lambert``; spheres with a specular term our report's BSDF
    (:mod:`validation.mitsuba.phong_bsdf`), its specular term gated by ``n.l > 0``
    where ``gated`` (the reference with ``shadows = true``), else as the
    report writes it. The albedo is Mitsuba's constant ``rgb`` where uniform,
    else our :mod:`validation.mitsuba.stripes_texture`. Ambient is emission (report:
    "ambient components (object-based) are identical to emissive components"):
    an ``area`` emitter of radiance ``albedo ambient``. ``shades = False``: the
    bare sphere (Mitsuba's default BSDF, never evaluated by the geometry check).
    """
    shape = {"type": attribution.SPHERE.name, "center": list(sphere.center), "radius": float(sphere.radius)}
    if not shades:
        return shape
    if attribution.bsdf_of(sphere) == attribution.PHONG:
        shape["bsdf"] = {"type": phong_bsdf.NAME, "albedo": albedo_texture(sphere, (1.0, 1.0, 1.0)),
                         "lambert": _rgb(sphere.lambert), "specular": _rgb(sphere.specular),
                         "exponent": float(specular_exponent), "gated": bool(gated)}
    else:
        shape["bsdf"] = {"type": attribution.DIFFUSE.name, "reflectance": albedo_texture(sphere, sphere.lambert)}
    if attribution.ambient_of(sphere) is not None:
        shape["emitter"] = {"type": attribution.AREA.name,
                            "radiance": albedo_texture(sphere, sphere.ambient, emission=True)}
    return shape


def light_dict(light) -> dict:
    """A light with ``E = pi L``: ``directional`` (travelling along ``-direction``) or the report's point."""
    strength = _rgb([math.pi * v for v in light.rgb])
    if attribution.emitter_of(light) == attribution.DIRECTIONAL:
        return {"type": attribution.DIRECTIONAL.name, "direction": [-float(v) for v in light.direction],
                "irradiance": strength}
    return {"type": point_no_falloff.NAME, "position": list(light.position), "intensity": strength}


def load_dict(data: dict):
    """``mitsuba.load_dict(data)`` on one thread (``parallel=False``): every scene of the validation is loaded so.

    Mitsuba 3.9.1 instantiates a dictionary's plugins on several threads. Once in
    a few full test runs the probe's load failed, in a fresh process, with
    ``failed to instantiate emitter plugin of type "directional":
    basic_string::_M_create`` (a corrupted string length), next to our Python
    emitter, whose constructor loads a texture itself. It did not recur in
    20,000 loads in one process nor in 200 fresh processes, so its cause is not
    shown; the threaded instantiation is the one concurrent step of a load, and
    on one thread it is gone. A validated scene holds a few hundred plugins at
    most, so the cost is small.
    """
    import mitsuba as mi

    return mi.load_dict(data, parallel=False)


def register_plugins() -> None:
    """Register the Python plugins this translation and the declarations may use with the current variant."""
    all_lights.register()
    stripes_texture.register()
    phong_bsdf.register()
    point_no_falloff.register()


def to_mitsuba_dict(scene: Scene, declaration: Declaration | None = None, *, integrator: dict | None = None,
                    spp: int = 1, jitter: bool = False, seed: int = 0) -> dict:
    """The Mitsuba scene dictionary of ``scene`` (world space), built as a check's ``declaration`` says.

    Parameters
    ----------
    scene : reference.Scene
        As loaded (camera pose and world-space spheres, lights, pattern axes),
        with the shadow setting the check compares.
    declaration : validation.attribution.Declaration
        The check's declaration: its integrator, and whether the spheres are
        shaded (:attr:`~validation.attribution.Declaration.shades`).
    integrator : dict
        Instead of a declaration, an integrator's dictionary (tests, the
        probe), e.g. ``{"type": "direct"}``; the spheres are shaded.
    spp : int
        Samples per pixel; the ``stratified`` sampler rounds it up to a square.
    jitter : bool
        ``False``: every sample at its stratum's centre (one sample: the
        pixel centre); ``True``: uniformly jittered in its stratum.
    seed : int
        The sampler's seed.

    Returns
    -------
    dict
        For :func:`mitsuba.load_dict`. Spheres are ``sphere_%04d`` (see
        :func:`sphere_index`), lights ``light_%04d``. The scene's post steps
        and dynamic-range scale are not in it (image operations, applied by
        the caller).
    """
    if declaration is not None:
        integrator = declaration.integrator_dict() or {"type": attribution.AOV.name}
    shades = declaration is None or declaration.shades
    register_plugins()
    n, m = scene.camera.resolution
    extent = scene_extent(scene)
    data = {
        "type": "scene",
        "integrator": integrator,
        "sensor": {
            "type": attribution.PERSPECTIVE.name,
            "fov": fov_degrees(scene),
            "fov_axis": "x",
            "near_clip": NEAR_CLIP * extent,
            "far_clip": 4 * extent,
            "to_world": world_from_sensor(scene),
            "film": {"type": "hdrfilm", "width": int(m), "height": int(n), "rfilter": {"type": "box"},
                     "pixel_format": "rgb", "component_format": "float32"},
            "sampler": {"type": "stratified", "sample_count": int(spp), "jitter": bool(jitter), "seed": int(seed)},
        },
    }
    for index, sphere in enumerate(scene.spheres):
        data[sphere_id(index)] = sphere_dict(sphere, scene.camera.specular_exponent, gated=scene.render.shadows,
                                             shades=shades)
    for index, light in enumerate(scene.lights if shades else ()):
        data[f"light_{index:04d}"] = light_dict(light)
    return data
