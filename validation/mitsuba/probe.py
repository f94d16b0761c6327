"""The probe of a Mitsuba variant: a tiny render of what the validation renders, against its closed form.

``python -m validation.mitsuba.probe VARIANT`` prints one JSON line, ``{"works": ...,
"why": ..., "libllvm": {...}}``, and exits 0 only when every check passes. It
is run in a subprocess by :func:`validation.mitsuba.variant.probe`: an LLVM older than
17 aborts the process at the first real kernel, and a probe in-process would
take the caller down with it.

The scene (:func:`probe_scene`) is built by :mod:`validation.mitsuba.scene`,
as every validated scene is: one sphere with the report's specular BSDF
(:mod:`validation.mitsuba.phong_bsdf`), a directional light and a point light
(:mod:`validation.mitsuba.point_no_falloff`). It is rendered at 3 x 3 pixels,
through Mitsuba's ``direct`` integrator and through the all-lights one
(:mod:`validation.mitsuba.all_lights`), and one ray is traced with ``ray_intersect``.
The centre pixel's ray is the optical axis, so the hit, its normal and each
light's term have the closed forms of :func:`closed_form`.

A spectral variant (``raycast spectral``) is probed with what that command
renders, the ``moment`` integrator around the all-lights one, on the scene
made achromatic (:func:`spectral_probe_scene`): a grey reflectance upsamples
to a flat spectrum and a white light is D65, whose colour is white, so the
closed form is the RGB one and a difference is the spectral path's, not the
colour model's. One sample at the pixel centre has four fixed wavelengths
(``stratified`` without jitter), so the centre pixel is narrowed to
:data:`SPECTRAL_FIELD_OF_VIEW` and rendered with :data:`SPECTRAL_SPP` samples,
each at another stratum of the wavelength sample; the result is compared
within :data:`SPECTRAL_TOLERANCE`.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace

import numpy as np

from reference.scene import Camera, Light, RenderSettings, Scene, Sphere

#: Relative tolerance of the probe's comparisons (Mitsuba's JIT variants compute in float32).
TOLERANCE = 1e-4
#: The sphere's centre on the optical axis, and its radius: the axis meets it at z = 2.
CENTRE_Z, RADIUS = 3.0, 1.0
#: Samples per pixel in a spectral variant: stratified wavelengths (at 256 and more the centre pixel is
#: within 2e-4 of the closed form in llvm_ad_spectral, Mitsuba 3.9.1).
SPECTRAL_SPP = 1024
#: Relative tolerance in a spectral variant: 5 x the 2e-4 measured (Mitsuba's D65 under its CIE tables
#: is white to about that).
SPECTRAL_TOLERANCE = 1e-3
#: The field of view of the spectral probe: the centre pixel's points lie within 2e-5 rad of the axis.
SPECTRAL_FIELD_OF_VIEW = 1e-4
#: The achromatic probe's albedo (grey: a flat reflectance spectrum).
GREY = (0.6, 0.6, 0.6)


def probe_scene() -> Scene:
    """One glossy sphere on the optical axis, a directional and a point light."""
    sphere = Sphere(center=(0.0, 0.0, CENTRE_Z), radius=RADIUS, albedo=(0.9, 0.6, 0.3),
                    lambert=(0.8, 0.8, 0.8), specular=(0.5, 0.5, 0.5))
    lights = (Light(direction=(0.6, 0.0, -0.8), color=(1.0, 0.5, 0.25)),
              Light(position=(0.0, 1.5, 0.0), color=(0.2, 1.0, 0.5), intensity=1.5))
    return Scene(camera=Camera(field_of_view=0.3, resolution=(3, 3), specular_exponent=4.0),
                 render=RenderSettings(shadows=True), spheres=(sphere,), lights=lights, source="<probe>")


def spectral_probe_scene() -> Scene:
    """:func:`probe_scene` with a grey albedo, white lights and the centre pixel narrowed (spectral variants)."""
    scene = probe_scene()
    spheres = tuple(replace(sphere, albedo=GREY) for sphere in scene.spheres)
    lights = tuple(replace(light, color=(1.0, 1.0, 1.0)) for light in scene.lights)
    return replace(scene, camera=replace(scene.camera, field_of_view=SPECTRAL_FIELD_OF_VIEW), spheres=spheres,
                   lights=lights)


def is_spectral(variant: str) -> bool:
    """Whether ``variant`` renders spectra (``scalar_spectral``, ``llvm_ad_spectral``, ...)."""
    return "spectral" in variant


def closed_form(scene: Scene) -> list[np.ndarray]:
    """Each light's reflected radiance at the centre pixel, RGB, before any dynamic-range scale.

    The optical axis meets the sphere at ``P = (0, 0, C - r)``, where ``n = v =
    (0, 0, -1)`` (``v``: toward the camera). Per light, with ``l`` toward it,
    ``R = 2 (n.l) n - l`` and ``L`` its colour times its intensity, the report's
    ``albedo (lambert max(0, n.l) + specular max(0, v.R)^k) L``.
    """
    (sphere,) = scene.spheres
    p, n = np.array([0.0, 0.0, CENTRE_Z - RADIUS]), np.array([0.0, 0.0, -1.0])
    terms = []
    for light in scene.lights:
        l = (np.asarray(light.direction) if light.direction is not None
             else (np.asarray(light.position) - p) / np.linalg.norm(np.asarray(light.position) - p))
        reflected = 2 * (n @ l) * n - l
        weight = (np.asarray(sphere.lambert) * max(0.0, n @ l)
                  + np.asarray(sphere.specular) * max(0.0, n @ reflected) ** scene.camera.specular_exponent)
        terms.append(np.asarray(sphere.albedo) * weight * np.asarray(light.rgb))
    return terms


def check(variant: str) -> str:
    """Render the probe scene in ``variant``; ``""`` if every check passes, else what failed."""
    import mitsuba as mi

    from . import all_lights
    from .scene import load_dict, to_mitsuba_dict

    mi.set_variant(variant)
    all_lights.register()
    spectral = is_spectral(variant)
    scene = spectral_probe_scene() if spectral else probe_scene()
    terms = closed_form(scene)
    if spectral:
        nested = {"type": all_lights.NAME}
        renders = {"moment": ({"type": "moment", "nested": nested}, SPECTRAL_SPP, [sum(terms)])}
        tolerance = SPECTRAL_TOLERANCE
    else:
        # ``direct`` samples one light per sample and weights it by the light count.
        renders = {"all_lights": ({"type": all_lights.NAME}, 1, [sum(terms)]),
                   "direct": ({"type": "direct"}, 1, [len(terms) * t for t in terms])}
        tolerance = TOLERANCE
    for name, (integrator, spp, candidates) in renders.items():
        mi_scene = load_dict(to_mitsuba_dict(scene, integrator=integrator, spp=spp))
        pixel = np.array(mi.render(mi_scene, spp=spp), dtype=np.float64)[1, 1, :3]
        if not any(np.allclose(pixel, c, rtol=tolerance, atol=tolerance) for c in candidates):
            return f"{name} rendered {pixel.round(6).tolist()}, the closed form is " \
                   f"{[c.round(6).tolist() for c in candidates]}"
    mi_hit = mi_scene.ray_intersect(mi.Ray3f(mi.Point3f(0, 0, 0), mi.Vector3f(0, 0, 1)))
    distance = float(np.ravel(np.array(mi_hit.t))[0])
    if not math.isclose(distance, CENTRE_Z - RADIUS, rel_tol=TOLERANCE):
        return f"ray_intersect found t = {distance}, expected {CENTRE_Z - RADIUS}"
    return ""


def main(argv: list[str]) -> int:
    """Print the probe's JSON line for ``argv[0]``; exit 0 when it works."""
    from reference.libllvm import prepare_libllvm

    from .variant import loaded_libllvm

    prepare_libllvm()
    try:
        why = check(argv[0])
    except Exception as error:  # a variant that cannot even start: say why, in one line
        first = str(error).splitlines()[0].split(". ")[0] if str(error) else ""
        why = f"{type(error).__name__}: {first}"[:200]
    print(json.dumps({"works": not why, "why": why, "libllvm": loaded_libllvm() or {}}))
    return 0 if not why else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
