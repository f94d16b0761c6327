"""``raycast spectral``: the report's RGB colour model against Mitsuba 3's spectral rendering, in CIEDE2000.

The report: "we simply fall back on the traditional RGB color model and render
three brightnesses: one per color channel". Light and surfaces are spectra, and
the product of two RGB triples is not the RGB of the product of their spectra.
This study renders each scene twice, with the same geometry and the report's
shading model:

- **ours**: :func:`reference.render`, three channels;
- **spectral**: Mitsuba 3's spectral variant (``llvm_ad_spectral``, else
  ``scalar_spectral``) through the one translation of our scenes,
  :mod:`validation.mitsuba.scene`, and the project's plugins. Reflectances
  (``albedo_c lambert_c``, and the weights of the report's BSDF) become the
  smooth spectra of Jakob & Hanika (2019), looked up in Mitsuba's precomputed
  table (``srgb`` texture, ``src/spectra/srgb.cpp``: ``srgb_model_fetch``). A
  light of RGB ``C`` becomes Mitsuba's ``d65`` emission spectrum of ``C``
  (``src/spectra/d65.cpp``, which Mitsuba's parser makes of an emitter's ``rgb``
  in spectral variants, ``src/core/properties.cpp``):
  ``E(λ) = 2 max(C) · S_{C / (2 max C)}(λ) · D65(λ) / Y(D65)``, the upsampled
  reflectance spectrum of the colour scaled so its largest channel is 1/2, times
  the CIE D65 illuminant normalised to luminance 1. Its colour is ``C``: a white
  light ``[1, 1, 1]`` is D65 itself. The film integrates the sampled
  wavelengths against the CIE 1931 2° observer and stores linear sRGB.

Both images are sampled on the same points: ours with ``samples = S`` (an
``S x S`` grid of stratum centres per pixel), Mitsuba's with the ``stratified``
sampler without jitter and ``S²`` samples (the same centres, each with its own
stratified wavelength sample), every light summed at each point
(our :mod:`validation.mitsuba.all_lights`), shadows on and post steps off in both
(:func:`validation.attribution.spectral`). So the images differ by the colour model and by Mitsuba's
wavelength sampling only, which the white control bounds.

Both are converted to CIE Lab (D65) by colour-science
(:func:`validation.perceptual.srgb_to_lab`, not clipped) and compared per pixel
by CIEDE2000 over the *lit* pixels: those where a light reaches some sample point
(or the sphere there has ambient), whatever the colours.

Checks, each of which fails the command (exit code 1):

- **white control** (:data:`WHITE_CONTROL`): albedo 1 under a white light must
  agree with our render to a mean and a 95th percentile ΔE2000 over its fully
  lit pixels (every one of a pixel's points lit) below :data:`WHITE_CONTROL_LIMIT`,
  so that a difference elsewhere is the colour model's, not a normalisation.
  Its statistics over all lit pixels, and its largest ΔE2000, are reported too:
  the largest lie at partly lit edge pixels, where Mitsuba's wavelength sampling
  is noisiest (each pixel's ``S²`` points share ``4 S²`` wavelengths per pass,
  and only the lit points' count). Edge pixels are why the control is judged on
  the fully lit ones: the fewer pixels the disc spans, the more of its lit pixels
  are edge pixels (28 of 60 at 16 pixels), and at 8 or 16 pixels the 95th
  percentile over all lit pixels fell on them (0.52, 0.51) for any scene. The
  control is rendered at least :data:`WHITE_CONTROL_MIN_SIDE` pixels wide, where
  its disc has fully lit pixels;
- **pixel checks** (:func:`pixel_checks`): at a few pixels of each scene's
  Lambert-only version, Mitsuba's XYZ against the Lambertian term's colour
  computed by colour-science from the same spectra (reflectance x illuminant x
  CIE 1931 2° observer), within a computed tolerance.

SciPy is not used: colour-science's Jakob 2019 recovery would optimise its own
coefficients, close to but not the spectra Mitsuba renders with; the spectra
compared here are Mitsuba's table's, evaluated by the model's closed form
(:func:`sigmoid_spectrum`), and the table's own fidelity is reported
(``reflectance_round_trip_max``: the sRGB of each looked-up spectrum under D65
against the RGB it was looked up for).

``--report DIR`` writes ``spectral.md`` (settings, table, sentences, maps),
``spectral_summary.md`` (the table and sentences alone) and one
``NAME_delta_e.png`` per scene and for the white control (ours, the spectral
render and the ΔE2000 map of the lit pixels, with a colour bar).

``--json FILE`` writes one :data:`DOCUMENT`: its ``white_control`` a
:data:`CONTROL`, its ``scenes`` each a :data:`SCHEMA` (keyed by scene name),
their ``pixel_checks`` each a :data:`PIXEL_CHECK`.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reference.dynamic_range import dynamic_range_scale
from reference.errors import SceneError, printable
from reference.output import atomic_path
from reference import render
from reference.scene import Light, Scene, Sphere
from reference.scenefile import load_scene, scene_from_dict

from . import attribution
from .measure import describe, machine
from .mitsuba.render import load_direct, render_raw
from .perceptual import colour_science, delta_e2000, srgb_to_lab
from .records import (FLAG, LIST, NUMBER, OBJECT, TEXT, Field, Schema, check_writable, markdown_table, write_json,
                      write_text)
from .runner import RUN_FIELDS, scene_names
from .mitsuba.variant import choose_variant, loaded_libllvm, use_variant

#: The spectral variants, fastest first; the last is the fallback.
SPECTRAL_VARIANTS = ("llvm_ad_spectral", "scalar_spectral")
#: Longer image side of the study, in pixels.
DEFAULT_RESOLUTION = 64
#: ``S``: ``S x S`` sample points per pixel in both renderers (Mitsuba: ``S²`` samples).
SAMPLES = 32
#: Mitsuba renders averaged per image, each with new wavelengths at the same points (:func:`render_spectral`).
PASSES = 4
#: The white control's mean and 95th percentile ΔE2000 over its fully lit pixels must stay below this.
WHITE_CONTROL_LIMIT = 0.5
#: The white control's smallest side, pixels: at 8 its disc has 4 fully lit pixels, at 16 it has 32.
WHITE_CONTROL_MIN_SIDE = 16
#: Albedo 1 under one white light: the white control.
WHITE_CONTROL = {
    "camera": {"resolution": [DEFAULT_RESOLUTION, DEFAULT_RESOLUTION]},
    "spheres": [{"center": [0.0, 0.0, 4.0], "radius": 1.0, "albedo": 1.0}],
    "lights": [{"direction": [1.0, 1.0, -1.0]}],
}
#: Pixels checked against colour-science per scene, at these quantiles of the candidates' brightness.
CHECK_QUANTILES = (0.1, 0.5, 0.9)
#: Standard errors of Mitsuba's wavelength sampling a pixel check allows.
CHECK_SIGMAS = 5.0
#: A check pixel's lit points all have ``n.l`` above this (away from the terminator).
CHECK_MIN_COSINE = 0.1
#: Rounding factor of the check's float32 term, ``K u (1 + D/r) |XYZ|`` (Mitsuba's float32 rays and normals).
ROUNDING_K = 16
#: Mitsuba's wavelength range (``MI_CIE_MIN``, ``MI_CIE_MAX`` in ``include/mitsuba/core/spectrum.h``), nm.
WAVELENGTHS = (360.0, 830.0)
#: The step of Mitsuba's CIE and D65 tables (95 samples over its range), nm.
MITSUBA_TABLE_STEP = 5.0
#: Below this L* (of 100 for white) a render is called black.
BLACK_LIGHTNESS = 1.0

#: One pixel of :func:`pixel_checks`.
PIXEL_CHECK = Schema("one pixel check of raycast spectral --json", (
    Field("pixel", LIST, "[i, j], output orientation"),
    Field("reflectance_rgb", LIST, "albedo x lambert there, RGB"),
    Field("xyz_mitsuba", LIST, "Mitsuba's XYZ there, times our dynamic-range scale"),
    Field("xyz_expected", LIST, "the Lambertian term's XYZ by colour-science from the same spectra"),
    Field("tolerance", LIST, "per component: sampling + 1 nm against 5 nm tables + float32 rounding"),
    Field("tolerance_sampling", LIST, "per component: CHECK_SIGMAS standard errors of the wavelength sampling"),
    Field("delta_e2000", NUMBER, "CIEDE2000 between the expected and Mitsuba's XYZ"),
    Field("passed", FLAG, "every component within its tolerance"),
))
_SCENE_FIELDS = (
    Field("scene", TEXT, "the scene file"),
    Field("resolution", LIST, "[N, M] pixels rendered"),
    Field("lit_pixels", NUMBER, "pixels a light reaches at some sample point (or with ambient): those compared"),
    Field("delta_e2000_mean", NUMBER, "mean CIEDE2000 between ours and the spectral render over the lit pixels"),
    Field("delta_e2000_p95", NUMBER, "its 95th percentile"),
    Field("delta_e2000_max", NUMBER, "its largest value"),
    Field("ours_lit_luminance_max", NUMBER, "largest luminance Y of our render over the lit pixels (white: 1)"),
    Field("spectral_lit_luminance_max", NUMBER, "largest luminance Y of the spectral render over the lit pixels"),
    Field("spectral_lit_luminance_mean", NUMBER, "mean luminance Y of the spectral render over the lit pixels"),
    Field("spectral_lit_lightness_max", NUMBER, "largest CIE L* of the spectral render over the lit pixels"),
    Field("reflectance_round_trip_max", NUMBER, "largest channel error of a looked-up reflectance's sRGB under D65"),
    Field("pixel_checks", LIST, "one PIXEL_CHECK per checked pixel"),
    Field("pixel_checks_passed", FLAG, "every pixel check passed"),
    Field("seconds", NUMBER, "seconds of this scene's study"),
)
#: One scene's record in ``raycast spectral --json`` (``scenes``, keyed by scene name).
SCHEMA = Schema("one scene of raycast spectral --json", _SCENE_FIELDS)
#: The white control's record: a scene record and its verdict.
CONTROL = Schema("the white control of raycast spectral --json", _SCENE_FIELDS + (
    Field("fully_lit_pixels", NUMBER, "pixels all of whose S x S points a light reaches"),
    Field("fully_lit_delta_e2000_mean", NUMBER, "mean ΔE2000 over the fully lit pixels"),
    Field("fully_lit_delta_e2000_p95", NUMBER, "95th percentile ΔE2000 over the fully lit pixels"),
    Field("limit", NUMBER, "WHITE_CONTROL_LIMIT, the bound of the mean and 95th percentile ΔE2000"),
    Field("passed", FLAG, "mean and 95th percentile ΔE2000 over the fully lit pixels below the limit"),
))
#: The whole of ``raycast spectral --json``.
DOCUMENT = Schema("raycast spectral --json", (Field("machine", OBJECT, "validation.measure.MACHINE"),) + RUN_FIELDS + (
    Field("resolution", NUMBER, "the longer image side of every scene, pixels"),
    Field("samples", NUMBER, "S: S x S sample points per pixel in both renderers"),
    Field("spp", NUMBER, "Mitsuba's samples per pixel per pass, S^2"),
    Field("passes", NUMBER, "Mitsuba renders averaged per image, each with new wavelengths"),
    Field("white_control", OBJECT, "the CONTROL record"),
    Field("scenes", OBJECT, "one SCHEMA record per scene, keyed by scene name"),
    Field("figure7_sentence", TEXT, "whether Figure 7's sphere is black in the spectral render (null: not run)"),
    Field("passed", FLAG, "the white control and every pixel check passed"),
    Field("seconds", NUMBER, "seconds of the whole run"),
))


# --- the scenes ----------------------------------------------------------------------------------


def comparable(scene: Scene, samples: int = SAMPLES) -> Scene:
    """``scene`` as both renderers render it: shadows on, no post steps, ``samples = S``."""
    return replace(scene, render=replace(scene.render, shadows=True, post=(), samples=samples))


def at_side(scene: Scene, side: int) -> Scene:
    """``scene`` with its longer image side ``side`` pixels, keeping the aspect."""
    n, m = scene.camera.resolution
    scale = side / max(n, m)
    return replace(scene, camera=replace(scene.camera, resolution=(max(1, round(n * scale)), max(1, round(m * scale)))))


def check_reflectances(scene: Scene) -> None:
    """Raise :class:`SceneError` where a reflectance is outside ``[0, 1]``: Mitsuba's table clips it."""
    for index, sphere in enumerate(scene.spheres):
        albedo = [a.peak for a in sphere.albedo]
        lambert = [a * w for a, w in zip(albedo, sphere.lambert)]
        for field, values in (("albedo", albedo), ("lambert", lambert), ("specular", sphere.specular)):
            if max(values) > 1.0:
                shown = "albedo x lambert" if field == "lambert" else field
                raise SceneError(scene.source, f"spheres[{index}].{field}",
                                 f"spectral rendering needs {shown} <= 1 per channel (Mitsuba's upsampling "
                                 f"table clips reflectances above 1), got {max(values):g}")


def white_scene(scene: Scene, lights: tuple[Light, ...]) -> Scene:
    """``scene``'s geometry, every sphere albedo 1, Lambert-only, under white ``lights`` at intensity 1, unscaled.

    Its image is the mean over each pixel's points of ``sum_l max(0, n.l)`` over
    the unblocked ``lights``: the geometry factor of the Lambertian term.
    """
    spheres = tuple(Sphere(s.center, s.radius) for s in scene.spheres)
    white = tuple(replace(light, color=(1.0, 1.0, 1.0), intensity=1.0) for light in lights)
    return replace(scene, spheres=spheres, lights=white, render=replace(scene.render, dynamic_range=1.0))


def lambert_only(scene: Scene) -> Scene:
    """``scene`` without specular and ambient terms: the Lambertian term alone."""
    spheres = tuple(replace(s, specular=(0.0, 0.0, 0.0), ambient=(0.0, 0.0, 0.0)) for s in scene.spheres)
    return replace(scene, spheres=spheres)


def lit_pixels(scene: Scene) -> np.ndarray:
    """Pixels where a light reaches some sample point, or whose sphere has ambient (shadows on)."""
    lit = render(white_scene(scene, scene.lights), outputs=("image",), progress=False).image[..., 0] > 0
    ambient = [i for i, s in enumerate(scene.spheres) if any(s.ambient)]
    if ambient:
        sphere = render(points(scene), outputs=("sphere",), progress=False).sphere
        n, m = scene.camera.resolution
        s = scene.render.samples
        lit |= np.isin(sphere, ambient).reshape(n, s, m, s).any(axis=(1, 3))
    return lit


def points(scene: Scene) -> Scene:
    """``scene`` at ``S`` times the resolution and one sample: its pixel centres are the ``S x S`` points."""
    n, m = scene.camera.resolution
    s = scene.render.samples
    return replace(scene, camera=replace(scene.camera, resolution=(n * s, m * s)),
                   render=replace(scene.render, samples=1))


def per_point(image: np.ndarray, samples: int) -> np.ndarray:
    """A render of :func:`points` as ``(N, M, S*S, ...)``: each pixel's points."""
    n, m = image.shape[0] // samples, image.shape[1] // samples
    blocks = image.reshape(n, samples, m, samples, *image.shape[2:])
    return np.moveaxis(blocks, 2, 1).reshape(n, m, samples * samples, *image.shape[2:])


# --- Mitsuba's spectral image --------------------------------------------------------------------


@dataclass(frozen=True)
class SpectralImage:
    """Mitsuba's image: linear sRGB, XYZ, and the per-sample variance of XYZ, all times our scale."""

    rgb: np.ndarray
    xyz: np.ndarray
    xyz_variance: np.ndarray
    spp: int


def render_spectral(scene: Scene, passes: int = PASSES) -> SpectralImage:
    """Mitsuba's image of ``scene`` (the spectral variant set), every light summed at each of the S x S points.

    The ``moment`` integrator around :mod:`validation.mitsuba.all_lights` gives the
    film's RGB, the mean XYZ and its second moment per pixel. The image is the
    mean of ``passes`` renders with seeds ``0 .. passes - 1``: the points are the
    same stratum centres in each, the wavelengths are drawn anew (the sampler's
    strata are permuted by the seed), so the image holds ``passes S²`` wavelength
    samples per pixel.
    """
    spp = scene.render.samples ** 2
    loaded = load_direct(scene, spp, jitter=False, declaration=attribution.spectral(scene))
    raw = np.mean([render_raw(loaded, seed) for seed in range(passes)], axis=0)
    xyz = raw[..., 3:6] * loaded.scale
    return SpectralImage(raw[..., :3] * loaded.scale, xyz,
                         np.maximum(raw[..., 6:9] * loaded.scale**2 - xyz**2, 0.0), spp * passes)


# --- the same spectra, by colour-science ---------------------------------------------------------


def sigmoid_spectrum(coefficients, wavelengths: np.ndarray) -> np.ndarray:
    """Jakob & Hanika (2019), eq. 3: ``S(λ) = 1/2 + x / (2 sqrt(1 + x²))``, ``x = c0 λ² + c1 λ + c2``.

    As Mitsuba's ``srgb_model_eval`` (``include/mitsuba/render/srgb.h``): λ in
    nm, and an infinite ``c2`` (a channel-free black or white) gives 0 or 1.
    """
    c0, c1, c2 = (float(c) for c in coefficients)
    if math.isinf(c2):
        return np.full(np.shape(wavelengths), 0.5 + 0.5 * math.copysign(1.0, c2))
    x = (c0 * wavelengths + c1) * wavelengths + c2
    return np.maximum(0.0, 0.5 + 0.5 * x / np.sqrt(1.0 + x * x))


def coefficients(rgb) -> tuple[float, float, float]:
    """Mitsuba's table coefficients of a reflectance RGB in ``[0, 1]`` (``srgb_model_fetch``)."""
    import mitsuba as mi

    return tuple(float(c) for c in mi.srgb_model_fetch(mi.ScalarColor3f(*(float(v) for v in rgb))))


@dataclass(frozen=True)
class Observer:
    """Tabulated data for the integrals at 1 nm over Mitsuba's range: CIE 1931 2° and D65 (colour-science)."""

    wavelengths: np.ndarray
    cmfs: np.ndarray
    d65: np.ndarray

    @classmethod
    def at(cls, step: float = 1.0) -> Observer:
        """The tables at ``step`` nm, linearly interpolated back to 1 nm (``step = 5``: Mitsuba's tables)."""
        colour = colour_science()
        wavelengths = np.arange(WAVELENGTHS[0], WAVELENGTHS[1] + 0.5, 1.0)
        coarse = np.arange(WAVELENGTHS[0], WAVELENGTHS[1] + 0.5, step)
        shape = colour.SpectralShape(WAVELENGTHS[0], WAVELENGTHS[1], 1.0)
        cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape)
        d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)  # tabulated to 780 nm, held constant beyond
        cmf = np.stack([np.interp(wavelengths, coarse, cmfs.values[::int(step), k]) for k in range(3)], axis=-1)
        return cls(wavelengths, cmf, np.interp(wavelengths, coarse, d65.values[::int(step)]))

    def xyz(self, spectrum: np.ndarray) -> np.ndarray:
        """``X, Y, Z = ∫ S x̄, ∫ S ȳ, ∫ S z̄ / ∫ ȳ``: Mitsuba's film normalisation (``MI_CIE_Y_NORMALIZATION``)."""
        return spectrum @ self.cmfs / np.sum(self.cmfs[:, 1])

    def illuminant(self) -> np.ndarray:
        """D65 normalised to luminance 1 (Mitsuba's ``MI_CIE_D65_NORMALIZATION``, computed here)."""
        return self.d65 / self.xyz(self.d65)[1]

    def emission(self, rgb) -> np.ndarray:
        """Mitsuba's ``d65`` spectrum of an emitter's RGB: ``2 max(C) S_{C/(2 max C)}(λ) D65(λ)``."""
        factor = 2.0 * max(rgb)
        if factor == 0.0:
            return np.zeros(self.wavelengths.shape)
        return factor * sigmoid_spectrum(coefficients(np.asarray(rgb) / factor), self.wavelengths) * self.illuminant()

    def reflectance(self, rgb) -> np.ndarray:
        """Mitsuba's ``srgb`` reflectance spectrum of ``rgb``."""
        return sigmoid_spectrum(coefficients(rgb), self.wavelengths)


def reflectance_round_trip(rgb, observer: Observer) -> float:
    """Largest channel error of the sRGB of ``rgb``'s looked-up spectrum under D65 (the table's fidelity)."""
    colour = colour_science()
    xyz = observer.xyz(observer.reflectance(rgb) * observer.illuminant())
    back = colour.XYZ_to_RGB(xyz, colour.RGB_COLOURSPACES["sRGB"], apply_cctf_encoding=False)
    return float(np.max(np.abs(back - np.asarray(rgb))))


# --- the checks ----------------------------------------------------------------------------------


def pixel_checks(scene: Scene, variant: str, observer: Observer, coarse: Observer) -> list[dict]:
    """Mitsuba's XYZ at a few pixels of ``scene``'s Lambert-only version against colour-science's.

    The pixels (:data:`CHECK_QUANTILES` of the candidates' brightness) see one
    sphere and one reflectance at all their points, and each light is either
    blocked at all of them or lit with ``n.l > CHECK_MIN_COSINE``. There the
    Lambertian term is, per light ``l`` of RGB ``L_l``, spectrally the reflectance
    ``R(λ)`` (of ``albedo lambert``) times ``E_l(λ)`` (the ``d65`` spectrum of
    ``π L_l``, Mitsuba's irradiance) over ``π``, times the pixel's mean
    ``max(0, n.l)`` over its unblocked points ``G_l`` (our renderer, white
    scene), so ``XYZ = scale sum_l G_l XYZ(R E_l) / π`` with colour-science's
    tables at 1 nm. Tolerance per component: :data:`CHECK_SIGMAS` standard
    errors of Mitsuba's wavelength sampling (the moment's per-sample variance
    over ``S²``), plus the difference between 1 nm data and Mitsuba's 5 nm
    tables (``coarse``), plus ``K u (1 + D/r) |XYZ|`` for Mitsuba's float32 rays
    and normals.
    """
    colour = colour_science()
    base = lambert_only(scene)
    s = base.render.samples
    fine = points(base)
    sphere = per_point(render(fine, outputs=("sphere",), progress=False).sphere, s)
    no_lights = replace(fine, lights=(), spheres=tuple(replace(sp, ambient=(1.0, 1.0, 1.0)) for sp in base.spheres),
                        render=replace(fine.render, dynamic_range=1.0))
    albedo = per_point(render(no_lights, outputs=("image",), progress=False).image, s)
    geometry = [per_point(render(white_scene(fine, (light,)), outputs=("image",), progress=False).image[..., 0], s)
                for light in base.lights]
    uniform = np.all(sphere == sphere[..., :1], axis=-1) & (sphere[..., 0] >= 0)
    uniform &= np.all(albedo == albedo[..., :1, :], axis=(-1, -2))
    total = np.zeros(uniform.shape)
    for g in geometry:
        uniform &= np.all(g == 0, axis=-1) | np.all(g > CHECK_MIN_COSINE, axis=-1)
        total += g.mean(axis=-1)
    candidates = np.argwhere(uniform & (total > 0))
    if not len(candidates):
        return []
    order = candidates[np.argsort(total[tuple(candidates.T)], kind="stable")]
    chosen = sorted({tuple(order[min(len(order) - 1, int(q * len(order)))]) for q in CHECK_QUANTILES})
    image = render_spectral(base)
    scale = dynamic_range_scale(base.render, len(base.lights))
    u = 2.0**-24
    checks = []
    for i, j in chosen:
        index = int(sphere[i, j, 0])
        lambert = np.asarray(base.spheres[index].lambert)
        reflectance_rgb = albedo[i, j, 0] * lambert
        distance = np.linalg.norm(np.asarray(base.spheres[index].center) - np.asarray(base.camera.position))
        expected, table = np.zeros(3), np.zeros(3)
        for g, light in zip(geometry, base.lights):
            weight = scale * g[i, j].mean() / math.pi
            rgb = [math.pi * c for c in light.rgb]
            fine_xyz = observer.xyz(observer.reflectance(reflectance_rgb) * observer.emission(rgb))
            coarse_xyz = coarse.xyz(coarse.reflectance(reflectance_rgb) * coarse.emission(rgb))
            expected += weight * fine_xyz
            table += weight * np.abs(fine_xyz - coarse_xyz)
        measured = image.xyz[i, j]
        sampling = CHECK_SIGMAS * np.sqrt(image.xyz_variance[i, j] / image.spp)
        rounding = ROUNDING_K * u * (1 + distance / base.spheres[index].radius) * np.abs(expected)
        tolerance = sampling + table + rounding
        delta_e = colour.delta_E(colour.XYZ_to_Lab(expected), colour.XYZ_to_Lab(measured), method="CIE 2000")
        checks.append(PIXEL_CHECK.check({
            "pixel": [int(i), int(j)],
            "reflectance_rgb": [float(v) for v in reflectance_rgb],
            "xyz_mitsuba": [float(v) for v in measured],
            "xyz_expected": [float(v) for v in expected],
            "tolerance": [float(v) for v in tolerance],
            "tolerance_sampling": [float(v) for v in sampling],
            "delta_e2000": float(delta_e),
            "passed": bool(np.all(np.abs(measured - expected) <= tolerance)),
        }))
    return checks


# --- one scene -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class SceneStudy:
    """One scene's record (JSON) and its images: ours, the spectral render, the ΔE2000 map, the lit mask."""

    record: dict
    ours: np.ndarray
    spectral: np.ndarray
    delta_e: np.ndarray
    lit: np.ndarray


def study_scene(scene: Scene, variant: str, observer: Observer, coarse: Observer, *, checks: bool = True) -> SceneStudy:
    """Render ``scene`` both ways (variant set), compare in ΔE2000, run the pixel checks; see the module docstring."""
    start = time.perf_counter()
    base = comparable(scene)
    ours = render(base, outputs=("image",), progress=False).image
    spectral = render_spectral(base)
    lit = lit_pixels(base)
    delta_e = np.asarray(delta_e2000(ours, spectral.rgb))
    lab = srgb_to_lab(spectral.rgb)
    values = delta_e[lit] if lit.any() else np.zeros(1)
    reflectances = {tuple(float(value) * w for value, w in zip(values, s.lambert))
                    for s in base.spheres for values in _albedo_values(s)}
    record = {
        "scene": base.source,
        "resolution": list(base.camera.resolution),
        "lit_pixels": int(np.count_nonzero(lit)),
        "delta_e2000_mean": float(values.mean()),
        "delta_e2000_p95": float(np.percentile(values, 95)),
        "delta_e2000_max": float(values.max()),
        "ours_lit_luminance_max": float(np.max(_luminance(ours)[lit], initial=0.0)),
        "spectral_lit_luminance_max": float(np.max(spectral.xyz[..., 1][lit], initial=0.0)),
        "spectral_lit_luminance_mean": float(spectral.xyz[..., 1][lit].mean()) if lit.any() else 0.0,
        "spectral_lit_lightness_max": float(np.max(lab[..., 0][lit], initial=0.0)),
        "reflectance_round_trip_max": max(reflectance_round_trip(np.clip(rgb, 0, 1), observer) for rgb in reflectances)
        if reflectances else 0.0,
    }
    record["pixel_checks"] = pixel_checks(base, variant, observer, coarse) if checks else []
    record["pixel_checks_passed"] = all(c["passed"] for c in record["pixel_checks"])
    record["seconds"] = time.perf_counter() - start
    return SceneStudy(SCHEMA.check(record), ours, spectral.rgb, delta_e, lit)


def _albedo_values(sphere: Sphere) -> list[tuple[float, float, float]]:
    """The albedo RGB of ``sphere``'s high stripes and of its low ones (the same for a constant albedo)."""
    bands = [a.bands for a in sphere.albedo]  # (axis, count, low, high), scaled
    return [tuple(b[3] for b in bands), tuple(b[2] for b in bands)]


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """``Y`` of linear sRGB (colour-science's matrix)."""
    colour = colour_science()
    return colour.RGB_to_XYZ(rgb, colour.RGB_COLOURSPACES["sRGB"], apply_cctf_decoding=False)[..., 1]


def fully_lit(scene: Scene) -> np.ndarray:
    """Pixels all of whose ``S x S`` points a light reaches (no partly lit edge pixel)."""
    image = render(white_scene(points(scene), scene.lights), outputs=("image",), progress=False).image[..., 0]
    return per_point(image > 0, scene.render.samples).all(axis=2)


def white_control(variant: str, observer: Observer, coarse: Observer, resolution: int) -> SceneStudy:
    """:data:`WHITE_CONTROL` at ``resolution`` (at least :data:`WHITE_CONTROL_MIN_SIDE`): its record gains the
    statistics over its fully lit pixels (:func:`fully_lit`), ``limit`` and ``passed`` (their mean and p95 below it)."""
    scene = at_side(scene_from_dict(WHITE_CONTROL, "<white control>"), max(resolution, WHITE_CONTROL_MIN_SIDE))
    result = study_scene(scene, variant, observer, coarse)
    inner = fully_lit(comparable(scene))
    values = result.delta_e[inner]
    mean, p95 = float(values.mean()), float(np.percentile(values, 95))
    record = {**result.record, "fully_lit_pixels": int(np.count_nonzero(inner)), "fully_lit_delta_e2000_mean": mean,
              "fully_lit_delta_e2000_p95": p95, "limit": WHITE_CONTROL_LIMIT,
              "passed": bool(max(mean, p95) < WHITE_CONTROL_LIMIT)}
    return replace(result, record=CONTROL.check(record))


# --- reports -------------------------------------------------------------------------------------


def white_control_line(record: dict) -> str:
    """The console line of the white control: the statistics its verdict uses (the fully lit pixels' mean and
    p95, against the limit) first, then those over every lit pixel, which partly lit edge pixels raise.

    >>> print(white_control_line({"fully_lit_pixels": 32, "fully_lit_delta_e2000_mean": 0.041,
    ...     "fully_lit_delta_e2000_p95": 0.086, "limit": 0.5, "passed": True, "lit_pixels": 52,
    ...     "delta_e2000_mean": 0.2, "delta_e2000_p95": 0.514, "delta_e2000_max": 0.9}))
    white control: ΔE2000 over its 32 fully lit pixels mean 0.041, p95 0.086 (pass: both below the limit 0.5); over all 52 lit pixels mean 0.2, p95 0.514, max 0.9
    """
    verdict = "pass: both below" if record["passed"] else "FAIL: not both below"
    return (f"white control: ΔE2000 over its {record['fully_lit_pixels']} fully lit pixels mean "
            f"{record['fully_lit_delta_e2000_mean']:.3g}, p95 {record['fully_lit_delta_e2000_p95']:.3g} "
            f"({verdict} the limit {record['limit']}); over all {record['lit_pixels']} lit pixels mean "
            f"{record['delta_e2000_mean']:.3g}, p95 {record['delta_e2000_p95']:.3g}, max {record['delta_e2000_max']:.3g}")


def figure7_sentence(records: dict[str, dict]) -> str | None:
    """Whether Figure 7's sphere is black in the spectral render, and how bright it is (``None``: not run)."""
    name = next((n for n in records if n.startswith("fig07")), None)
    if name is None:
        return None
    r = records[name]
    black = r["spectral_lit_lightness_max"] < BLACK_LIGHTNESS
    verdict = "is black" if black else "is not black"
    return (f"In the spectral render Figure 7's sphere {verdict}: where our RGB render's brightest lit pixel has "
            f"luminance {r['ours_lit_luminance_max']:.3g}, the spectral render's lit pixels reach luminance "
            f"{r['spectral_lit_luminance_max']:.3g} (mean {r['spectral_lit_luminance_mean']:.3g}; white is 1), "
            f"a lightness L* of {r['spectral_lit_lightness_max']:.3g} of 100, "
            f"{r['delta_e2000_mean']:.3g} ΔE2000 from our render on average.")


def _checks_text(record: dict) -> str:
    checks = record["pixel_checks"]
    if not checks:
        return "none (no uniform lit pixel)"
    passed = sum(c["passed"] for c in checks)
    worst = max(c["delta_e2000"] for c in checks)
    return f"{passed} / {len(checks)} (ΔE2000 ≤ {worst:.2g})"


def summary_markdown(results: dict) -> str:
    """The per-scene table, the white control and the Figure 7 sentence (the README's generated region)."""
    white = results["white_control"]
    rows = [[f"`{name}`", r["lit_pixels"], r["delta_e2000_mean"], r["delta_e2000_p95"], r["delta_e2000_max"],
             r["spectral_lit_luminance_max"], _checks_text(r)] for name, r in results["scenes"].items()]
    lines = [
        markdown_table(["scene", "lit pixels", "mean ΔE2000", "p95 ΔE2000", "max ΔE2000", "spectral max Y",
                        "pixel checks passed"], rows), "",
        f"White control (albedo 1, white light): ΔE2000 mean {white['delta_e2000_mean']:.3g}, p95 "
        f"{white['delta_e2000_p95']:.3g}, max {white['delta_e2000_max']:.3g} over its lit pixels; over its "
        f"{white['fully_lit_pixels']} fully lit pixels mean {white['fully_lit_delta_e2000_mean']:.3g}, p95 "
        f"{white['fully_lit_delta_e2000_p95']:.3g} (limit {white['limit']} for both: "
        f"{'pass' if white['passed'] else '**FAIL**'}); pixel checks {_checks_text(white)}. Measured by `raycast spectral` in "
        f"`{results['variant']}` at {results['resolution']} pixels, {results['samples']} x {results['samples']} points "
        f"per pixel, in {results['seconds']:.0f} s on {results['machine']['cores']} cores.",
    ]
    if results.get("figure7_sentence"):
        lines += ["", results["figure7_sentence"]]
    return "\n".join(lines) + "\n"


def markdown(results: dict) -> str:
    """The report: settings, :func:`summary_markdown`, and the ΔE maps."""
    lines = [
        "# RGB against spectral rendering", "",
        f"Machine: {describe(results['machine'])}. Mitsuba variant `{results['variant']}` "
        f"({results['variant_reason']}).", "",
        f"Each scene at {results['resolution']} pixels on its longer side, {results['samples']} x "
        f"{results['samples']} points per pixel in both renderers (Mitsuba: stratified, no jitter, "
        f"{results['spp']} samples in each of {results['passes']} passes), shadows on, post steps off. Reflectances "
        "are Mitsuba's Jakob & Hanika (2019) spectra, lights its `d65` emission spectra of their RGB. ΔE2000 over "
        "the lit pixels, CIE Lab (D65) by colour-science. Pixel checks: Mitsuba's XYZ against colour-science's "
        "Lambertian term from the same spectra, within the computed tolerance.", "",
        summary_markdown(results),
    ]
    lines += [f"![{name}]({name}_delta_e.png)" for name in ["white_control", *results["scenes"]]]
    return "\n".join(lines) + "\n"


def plot(result: SceneStudy, name: str, path: Path) -> None:
    """Ours, the spectral render (sRGB-encoded, clipped) and the ΔE2000 map over lit pixels, with a colour bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colour = colour_science()
    figure, axes = plt.subplots(1, 3, figsize=(10.5, 3.6))
    for axis, image, title in ((axes[0], result.ours, "ours (RGB)"), (axes[1], result.spectral, "Mitsuba spectral")):
        axis.imshow(colour.cctf_encoding(np.clip(image, 0, 1), function="sRGB"), interpolation="nearest")
        axis.set_title(title, fontsize=9)
    shown = np.ma.masked_where(~result.lit, result.delta_e)
    mapped = axes[2].imshow(shown, cmap="magma", vmin=0.0, interpolation="nearest")
    axes[2].set_title("ΔE2000 (lit pixels)", fontsize=9)
    figure.colorbar(mapped, ax=axes[2], fraction=0.046, pad=0.04, label="ΔE2000")
    for axis in axes:
        axis.set_xticks([])
        axis.set_yticks([])
    r = result.record
    figure.suptitle(f"{printable(name)}: ΔE2000 mean {r['delta_e2000_mean']:.3g}, p95 {r['delta_e2000_p95']:.3g}, "
                    f"max {r['delta_e2000_max']:.3g}", fontsize=10)
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=110)
    plt.close(figure)


# --- the command ---------------------------------------------------------------------------------


def main(args) -> int:
    """``raycast spectral SCENE... [--json FILE] [--report DIR] [--variant V] [--resolution R]``."""
    start = time.perf_counter()
    report = check_writable(args.report, folder=True) if args.report else None
    json_path = check_writable(args.json) if args.json else None
    resolution = DEFAULT_RESOLUTION if getattr(args, "resolution", None) is None else args.resolution
    if not 1 <= resolution <= 1024:
        raise SceneError("--resolution", "", f"must be 1..1024 pixels, got {resolution}")
    scenes = {name: at_side(load_scene(path), resolution) for name, path in scene_names(args.scenes).items()}
    for scene in scenes.values():
        check_reflectances(scene)
    variant, reason = choose_variant(args.variant, SPECTRAL_VARIANTS)
    use_variant(variant)
    observer, coarse = Observer.at(1.0), Observer.at(MITSUBA_TABLE_STEP)
    white = white_control(variant, observer, coarse, resolution)
    studies = {}
    for name, scene in tqdm(scenes.items(), desc="spectral", unit="scene", disable=not sys.stderr.isatty(),
                            file=sys.stderr):
        studies[name] = study_scene(scene, variant, observer, coarse)
        r = studies[name].record
        tqdm.write(f"{name}: ΔE2000 mean {r['delta_e2000_mean']:.3g}, p95 {r['delta_e2000_p95']:.3g}, "
                   f"max {r['delta_e2000_max']:.3g} over {r['lit_pixels']} lit pixels; pixel checks "
                   f"{_checks_text(r)} ({r['seconds']:.1f} s)", file=sys.stderr)
    records = {name: study.record for name, study in studies.items()}
    results = {
        "machine": machine(), "variant": variant, "variant_reason": reason, "libllvm": loaded_libllvm(),
        "resolution": resolution,
        "samples": SAMPLES, "spp": SAMPLES**2, "passes": PASSES, "white_control": white.record, "scenes": records,
        "figure7_sentence": figure7_sentence(records),
    }
    results["passed"] = bool(white.record["passed"] and white.record["pixel_checks_passed"]
                             and all(r["pixel_checks_passed"] for r in records.values()))
    if report is not None:
        report.mkdir(parents=True, exist_ok=True)
        for name, study in {"white_control": white, **studies}.items():
            plot(study, name, report / f"{name}_delta_e.png")
    results["seconds"] = time.perf_counter() - start
    DOCUMENT.check(results)
    print(white_control_line(white.record))
    if results["figure7_sentence"]:
        print(results["figure7_sentence"])
    if report is not None:
        write_text(report / "spectral.md", markdown(results))
        write_text(report / "spectral_summary.md", summary_markdown(results))
    if json_path is not None:
        write_json(json_path, results)
    return 0 if results["passed"] else 1
