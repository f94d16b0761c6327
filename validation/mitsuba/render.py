"""Rendering our scenes in Mitsuba: load once, render many times, images in our units and orientation.

An image comes back as ``reference.render(scene).image`` does: float64
``(N, M, 3)``, output orientation, linear, times our dynamic-range scale (our
code multiplies Mitsuba's film by it: the declarations' ``scaling``,
:mod:`validation.attribution`), with our post steps applied (:func:`render_loaded`); :func:`render_raw` gives
the film's every channel, unscaled (the ``moment`` integrator's variance).
Loading does not compile the render kernel; the first render does.

Mitsuba is imported only inside these functions (the variant set by the caller,
except in :func:`mitsuba_renderer`, which sets it).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from reference.post import apply_steps
from reference.scene import Scene
from reference.dynamic_range import dynamic_range_scale

from .. import attribution
from ..attribution import Declaration
from .scene import load_dict, to_mitsuba_dict
from .variant import use_variant


@dataclass(frozen=True)
class LoadedDirect:
    """A scene loaded into Mitsuba once, to be rendered many times (:func:`render_loaded`).

    ``mitsuba_scene`` is the ``mitsuba.Scene``; ``scale`` our dynamic-range
    scale and ``post`` our post steps, applied to each image; ``spp`` the
    samples per pixel.
    """

    mitsuba_scene: object
    scale: float
    post: tuple
    spp: int


def load_direct(scene: Scene, spp: int, jitter: bool, seed: int = 0, integrator: dict | None = None,
                declaration: Declaration | None = None) -> LoadedDirect:
    """Load ``scene`` into Mitsuba as a check's ``declaration`` says (else with ``integrator``, else ``direct``).

    The variant must already be set (:func:`validation.mitsuba.variant.use_variant`).
    Loading does not compile the render kernel; the first :func:`render_loaded` does.
    """
    if declaration is None and integrator is None:
        integrator = {"type": "direct"}
    data = to_mitsuba_dict(scene, declaration, integrator=integrator, spp=spp, jitter=jitter, seed=seed)
    scale = dynamic_range_scale(scene.render, len(scene.lights))
    return LoadedDirect(load_dict(data), scale, scene.render.post, spp)


def render_raw(loaded: LoadedDirect, seed: int = 0) -> np.ndarray:
    """Mitsuba's film, every channel, float64 ``(N, M, C)``, unscaled (returns once the kernel is done)."""
    import mitsuba as mi

    return np.array(mi.render(loaded.mitsuba_scene, seed=seed, spp=loaded.spp), dtype=np.float64)


def render_loaded(loaded: LoadedDirect, seed: int = 0) -> np.ndarray:
    """Render a loaded scene: float64 ``(N, M, 3)``, output orientation, linear, scaled, post applied.

    Returns only once Mitsuba's kernel has finished (the image is copied to
    NumPy, which waits for it); time it with ``dr.sync_thread()`` around the
    call (:func:`validation.timing.timed`).
    """
    image = render_raw(loaded, seed)[..., :3] * loaded.scale
    return apply_steps(image, loaded.post)


def render_direct(scene: Scene, *, spp: int, jitter: bool, seed: int = 0) -> np.ndarray:
    """Mitsuba's own direct-lighting image of ``scene``, comparable to ``reference.render(scene).image``.

    Mitsuba's ``direct`` integrator, ``spp`` stratified samples per pixel
    (jittered or at stratum centres), box filter; float64 ``(N, M, 3)`` in our
    output orientation, linear, times our dynamic-range scale, our post steps
    applied. The variant must already be set. With several lights and no
    jitter, ``direct`` samples the same light at every pixel centre: use
    :func:`render_centres` for a deterministic image.
    """
    return render_loaded(load_direct(scene, spp, jitter, seed), seed)


def render_centres(scene: Scene) -> np.ndarray:
    """Mitsuba's image at pixel centres with every light summed, as the pixel-centre comparison declares it
    (:func:`validation.attribution.pixel_centres`: our :mod:`validation.mitsuba.all_lights`, the scene's own shadows)."""
    return render_loaded(load_direct(scene, 1, False, 0, declaration=attribution.pixel_centres(scene)), 0)


def mitsuba_renderer(scene, variant: str, jitter: bool = True):
    """``render(spp) -> image``: Mitsuba's ``direct`` on ``scene`` in ``variant``; loading is done here, untimed.

    ``jitter``: samples uniform over each pixel's strata (the pixel-area
    average), or at their centres. The scene is translated by
    :mod:`validation.mitsuba.scene` (the one translation of our scenes to Mitsuba).
    """
    use_variant(variant)
    loaded = load_direct(scene, spp=1, jitter=jitter)

    def render_spp(spp):
        return render_loaded(replace(loaded, spp=spp), seed=0)

    return render_spp
