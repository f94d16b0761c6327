"""Who computes what in each check against Mitsuba 3: Mitsuba's own components and ours, declared once.

A check against Mitsuba checks only what Mitsuba computes. Each check here
(:data:`CHECKS`: geometry, pixel centres, z-test, spectral, bench) declares, per
scene, a :class:`Declaration`: for each component of :data:`COMPONENTS` (sensor,
intersection, emitters, BSDFs, textures, integrator, the scaling applied
afterwards) the :class:`Part` that computes it, Mitsuba's built-in plugin or
one of ours. The declaration is what the check builds its Mitsuba scene from
(:func:`validation.mitsuba.scene.to_mitsuba_dict` takes it): the integrator,
whether the scene's spheres are shaded at all, how shadows are set, and, per
sphere and light, the plugin :func:`bsdf_of`, :func:`texture_of`,
:func:`emitter_of` and :func:`ambient_of` choose. :func:`uses` lists the parts
a check uses on a scene; :func:`table_rows` counts them over a set of scenes,
the table the README and the paper show (``paper/tables.py: attribution_table``).

Examples
--------
>>> from reference.scenefile import scene_from_dict
>>> scene = scene_from_dict({"spheres": [{"center": [0, 0, 5], "radius": 1, "specular": 0.5}],
...                          "lights": [{"direction": [0, 0, -1]}]}, "<doc>")
>>> [str(part) for part in uses(pixel_centres(scene), scene)["bsdf"]]
['ours `lambert_phong`']
>>> str(pixel_centres(scene).integrator), pixel_centres(scene).shadows
('ours `all_lights`', 'the scene’s own')
"""

from __future__ import annotations

from dataclasses import dataclass, field

from reference.scene import Scene, Sphere

#: Who wrote a component: Mitsuba 3's built-in plugins and methods, ours (this project's code), or none used.
MITSUBA = "Mitsuba"
OURS = "ours"
NONE = "none"


@dataclass(frozen=True)
class Part:
    """A component and who wrote it: ``owner`` (:data:`MITSUBA`, :data:`OURS`, :data:`NONE`) and ``name``, the
    plugin type in the scene dictionary or the function that computes it."""

    owner: str
    name: str = ""

    def __str__(self) -> str:
        return self.owner if self.owner == NONE else f"{self.owner} `{self.name}`"


#: The translation's parts, per sphere and light (validation/mitsuba/scene.py builds each from its name).
PERSPECTIVE = Part(MITSUBA, "perspective")
SPHERE = Part(MITSUBA, "sphere")
DIRECTIONAL = Part(MITSUBA, "directional")
POINT = Part(OURS, "point_no_falloff")
AREA = Part(MITSUBA, "area")
DIFFUSE = Part(MITSUBA, "diffuse")
PHONG = Part(OURS, "lambert_phong")
CONSTANT = Part(MITSUBA, "rgb")
STRIPES = Part(OURS, "stripes_albedo")
ALL_LIGHTS = Part(OURS, "all_lights")
DIRECT = Part(MITSUBA, "direct")
AOV = Part(MITSUBA, "aov")
#: The ``aov`` integrator's outputs, comparison 3 of the geometry check (and the normals of the shading check).
AOVS = "p:position,id:shape_index,n:sh_normal"
MOMENT = Part(MITSUBA, "moment")
DYNAMIC_RANGE = Part(OURS, "dynamic_range_scale")
UNUSED = Part(NONE)

#: The components every declaration names, in the table's order, with their column headings.
COMPONENTS = {"sensor": "Sensor", "intersection": "Intersection, shadow rays", "emitter": "Emitters",
              "bsdf": "BSDF", "texture": "Texture", "integrator": "Integrator", "scaling": "Scaling afterwards"}


def bsdf_of(sphere: Sphere) -> Part:
    """A sphere's BSDF: Mitsuba's ``diffuse`` where it is Lambert-only with ``albedo lambert <= 1`` in every
    channel (``diffuse`` refuses a reflectance above 1; a Lambert weight of 2 is a valid scene), else ours
    (the report's specular term, here 0)."""
    diffuse = not any(sphere.specular) and all(a.peak * w <= 1 for a, w in zip(sphere.albedo, sphere.lambert))
    return DIFFUSE if diffuse else PHONG


def texture_of(sphere: Sphere) -> Part:
    """A sphere's albedo: Mitsuba's constant ``rgb`` where every channel is uniform, else our stripes."""
    return CONSTANT if all(a.uniform for a in sphere.albedo) else STRIPES


def ambient_of(sphere: Sphere) -> Part | None:
    """A sphere's ambient: Mitsuba's ``area`` emitter (report: ambient is emission), or None without ambient."""
    return AREA if any(sphere.ambient) else None


def emitter_of(light) -> Part:
    """A light: Mitsuba's ``directional``, or our point light without ``1/d^2`` (the report's has no falloff)."""
    return DIRECTIONAL if light.direction is not None else POINT


@dataclass(frozen=True)
class Declaration:
    """What one check gives Mitsuba to compute on one scene, and what it computes itself.

    ``integrator`` renders the image (:data:`UNUSED` where the check calls
    Mitsuba's methods directly), inside ``wrapper`` when not ``None``
    (``moment``, for the per-pixel variance); ``options`` are the integrator's
    properties. ``shades``: whether the spheres' BSDFs, textures and the lights
    are given to Mitsuba at all (the geometry check gives bare spheres).
    ``shadows``: how the compared scene's shadows are set, with the reason where
    they are forced. ``scaling``: what our code applies to Mitsuba's film.
    ``notes``: per component, what the table should add to the part's name.
    """

    check: str
    integrator: Part
    shades: bool = True
    shadows: str = "the scene’s own"
    wrapper: Part | None = None
    options: tuple = ()
    sensor: Part = PERSPECTIVE
    intersection: Part = SPHERE
    scaling: Part = DYNAMIC_RANGE
    notes: tuple = field(default=())

    def integrator_dict(self) -> dict | None:
        """The integrator's Mitsuba dictionary, or ``None`` where no integrator renders."""
        if self.integrator is UNUSED:
            return None
        inner = {"type": self.integrator.name, **dict(self.options)}
        return {"type": self.wrapper.name, "nested": inner} if self.wrapper is not None else inner


#: Where our ``all_lights`` renders, Mitsuba's shadow rays are traced only for a scene with shadows.
SHADOW_RAYS_NOTE = ("intersection", "shadow rays only where the scene has shadows")
#: Why Mitsuba's ``direct`` renders with shadows on whatever the scene says.
DIRECT_SHADOWS = "on (Mitsuba’s `direct` always traces shadow rays; it is chosen only where that changes no pixel)"


def _shadowless_differs(scene: Scene) -> bool:
    """Whether ``shadows = true`` would change our render of ``scene`` (a scene with shadows off)."""
    from dataclasses import replace

    from reference.render import render

    if scene.render.shadows:
        return False
    base = replace(scene, render=replace(scene.render, post=(), samples=1))
    on = replace(base, render=replace(base.render, shadows=True))
    return bool((render(base, outputs=("image",)).image != render(on, outputs=("image",)).image).any())


def geometry(scene: Scene) -> Declaration:
    """``raycast validate geometry``: Mitsuba's camera and intersection, no shading, no scaling."""
    return Declaration("geometry", AOV, shades=False, shadows="not rendered", scaling=UNUSED, options=(("aovs", AOVS),),
                       notes=(("sensor", "comparisons 1 and 3; comparison 2 traces our rays"),
                              ("integrator", "hit position and shape index")))


def _all_lights_options(scene: Scene, shadows: bool) -> tuple:
    """``all_lights``' properties: its shadows, and, with the camera inside spheres, as many back faces to step
    over (the report's visible surface is the nearest front-facing hit)."""
    from .rays import contains_camera

    inside = int(sum(contains_camera(scene))) if scene.spheres else 0
    return (("shadows", bool(shadows)),) + ((("front_steps", inside),) if inside else ())


def pixel_centres(scene: Scene) -> Declaration:
    """``raycast validate shading``, comparison 1: every light at pixel centres, the scene's own shadows."""
    return Declaration("pixel centres", ALL_LIGHTS, options=_all_lights_options(scene, scene.render.shadows),
                       notes=(SHADOW_RAYS_NOTE,))


def ztest(scene: Scene) -> Declaration:
    """``raycast validate shading``, comparison 2: Mitsuba's ``direct`` where it renders the scene's own image.

    Our ``all_lights`` instead where ``direct`` cannot: several lights
    (``direct`` picks one per sample, and a 1 % bias would need far more
    samples), ambient on one of several spheres (``direct`` lets that emission
    light the others), or a scene with shadows off whose image shadows change.
    """
    from .rays import contains_camera

    if scene.spheres and any(contains_camera(scene)):
        reason = "direct would see the inside wall of the sphere that contains the camera"
    elif len(scene.spheres) > 1 and any(any(s.ambient) for s in scene.spheres):
        reason = "direct would let ambient emission light the other spheres"
    elif len(scene.lights) > 1:
        reason = "direct picks one light per sample: a 1 % bias would need far more samples"
    elif _shadowless_differs(scene):
        reason = "direct always traces shadow rays, and this scene has none"
    else:
        return Declaration("z-test", DIRECT, shadows=DIRECT_SHADOWS, wrapper=MOMENT)
    return Declaration("z-test", ALL_LIGHTS, options=_all_lights_options(scene, scene.render.shadows),
                       wrapper=MOMENT, notes=(("integrator", reason), SHADOW_RAYS_NOTE))


def spectral(scene: Scene) -> Declaration:
    """``raycast spectral``: every light at fixed points, shadows on in both renders (a study of the colour model)."""
    return Declaration("spectral", ALL_LIGHTS, options=(("shadows", True),), wrapper=MOMENT,
                       shadows="on in both renders (a study of the colour model, not of shading)")


def bench(integrator: str) -> Declaration:
    """``raycast bench``'s Mitsuba rows: ``all_lights`` (equal work: the reference's image) or Mitsuba's ``direct``."""
    if integrator == ALL_LIGHTS.name:
        return Declaration("bench (equal work)", ALL_LIGHTS, options=(("shadows", True),), shadows="on")
    return Declaration("bench (`direct`)", DIRECT, shadows="on (Mitsuba’s `direct` always traces shadow rays)",
                       notes=(("integrator", "not equal work: one light per sample"),))


#: Every check's declaration, by name; bench by its rows' integrators.
CHECKS = {"geometry": geometry, "pixel centres": pixel_centres, "z-test": ztest, "spectral": spectral,
          "bench (equal work)": lambda scene: bench(ALL_LIGHTS.name), "bench (`direct`)": lambda scene: bench("direct")}


def uses(declaration: Declaration, scene: Scene | None = None) -> dict[str, list[Part]]:
    """The parts ``declaration`` uses on ``scene``, per component of :data:`COMPONENTS` (each list unique, ordered).

    Without ``scene`` the scene-dependent components (emitters, BSDFs, textures) are empty.
    """
    emitters, bsdfs, textures = [], [], []
    if declaration.shades and scene is not None:
        emitters = [emitter_of(light) for light in scene.lights] + [p for s in scene.spheres if (p := ambient_of(s))]
        bsdfs = [bsdf_of(s) for s in scene.spheres]
        textures = [texture_of(s) for s in scene.spheres]
    integrator = [declaration.integrator] + ([declaration.wrapper] if declaration.wrapper else [])
    parts = {"sensor": [declaration.sensor], "intersection": [declaration.intersection], "emitter": emitters,
             "bsdf": bsdfs, "texture": textures, "integrator": integrator, "scaling": [declaration.scaling]}
    return {key: list(dict.fromkeys(value)) or [UNUSED] for key, value in parts.items()}


def ours(declaration: Declaration, scene: Scene) -> set[str]:
    """The components in which our code computes part of what ``declaration`` compares on ``scene``."""
    return {key for key, parts in uses(declaration, scene).items() if any(p.owner == OURS for p in parts)}


def table_rows(scenes: dict[str, Scene], checks: dict | None = None) -> list[dict]:
    """Per check, per component: each part it uses over ``scenes`` and on how many of them.

    Returns one dict per check: ``check``, ``shadows`` (the distinct settings,
    joined), ``scenes`` (the count), and per component of :data:`COMPONENTS` a
    list of ``(part, count, note)``.
    """
    rows = []
    for name, declare in (checks or CHECKS).items():
        counts = {key: {} for key in COMPONENTS}
        shadows, notes = {}, {}
        for scene in scenes.values():
            declaration = declare(scene)
            shadows[declaration.shadows] = None
            for key, note in declaration.notes:
                notes.setdefault(key, {})[note] = None
            for key, parts in uses(declaration, scene).items():
                for part in parts:
                    counts[key][part] = counts[key].get(part, 0) + 1
        row = {"check": name, "shadows": "; ".join(shadows), "scenes": len(scenes)}
        for key in COMPONENTS:
            note = "; ".join(notes.get(key, {}))
            row[key] = [(part, n, note) for part, n in counts[key].items()]
        rows.append(row)
    return rows
