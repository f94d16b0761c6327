"""Stable numerics at any scale: a scene with a point light scaled by 1e-300 ... 1e300 renders the image of scale 1.

The report's light vector ``(position - P)/sqrt(dot(offset, offset))`` squares the offset, which underflows at
1e-200 (an image peak of 8.5e307) and overflows at 1e200 (black where the point light shines); the stable mode's
takes the length by ``hypot`` (reference.equations.lights.toward_light_stable), as its hit and normals do.
"""

from dataclasses import replace

import numpy as np
import pytest

from reference import load_scene, render
from test_drjit_render import ROOT

SCALES = (1e-300, 1e-200, 1e-160, 1e200, 1e300)


def scaled(scene, s):
    """``scene`` with every length times ``s``: centres, radii, point lights and the camera's position."""
    spheres = tuple(replace(x, center=tuple(c * s for c in x.center), radius=x.radius * s) for x in scene.spheres)
    lights = tuple(replace(light, position=tuple(c * s for c in light.position)) if light.position else light
                   for light in scene.lights)
    camera = replace(scene.camera, position=tuple(c * s for c in scene.camera.position))
    return replace(scene, camera=camera, spheres=spheres, lights=lights)


@pytest.mark.parametrize("backend", ["numpy", "drjit"])
@pytest.mark.parametrize("shadows", [False, True])
def test_stable_mode_renders_a_point_light_alike_at_any_scale(backend, shadows):
    if backend == "drjit":
        pytest.importorskip("drjit", reason="drjit is not installed (pip install '.[drjit]')")
    scene = load_scene(ROOT / "figures/scenes/fig01_two_spheres.toml", [
        "camera.resolution=[24, 24]", "render.numerics=stable", f"render.shadows={str(shadows).lower()}",
        f"render.backend={backend}", "lights[1]={position = [-2, 1, 0.5]}", "camera.position=[0.1, 0, 0]"])
    reference_image = render(scene).image
    assert reference_image.max() > 0.5
    for s in SCALES:
        image = render(scaled(scene, s)).image
        error = np.abs(image - reference_image).max()
        assert error <= 1e-12 * reference_image.max(), (s, error, image.max())
