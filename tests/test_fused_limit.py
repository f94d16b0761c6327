"""The ``limit`` row's kernel (validation.fused_limit) renders the drjit backend's image, within its stated bound."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import reference
from reference.scenefile import load_scene

pytest.importorskip("drjit")
from validation import fused_limit  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIG1 = ROOT / "figures/scenes/fig01_two_spheres.toml"


def drjit_image(scene):
    return reference.render(replace(scene, render=replace(scene.render, backend="drjit"))).image


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("shadows", ["true", "false"])
def test_the_limit_renders_fig1_as_the_drjit_backend(precision, shadows):
    scene = load_scene(FIG1, ["camera.resolution=[48, 40]", f"render.precision={precision}",
                              f"render.shadows={shadows}"])
    ours, limit = drjit_image(scene), fused_limit.render_image(scene)
    assert limit.shape == (48, 40, 3) and limit.dtype == np.dtype(precision)
    assert np.abs(limit - ours).max() <= fused_limit.AGREEMENT[precision]
    assert (limit.max(axis=-1) > 0).mean() > 0.2  # the spheres are there (a quarter of the image)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_the_limit_renders_point_lights_ambient_and_cast_shadows_as_the_backend(precision, rng):
    """Four spheres in a row along a point light's and a directional light's rays: shadows cast on each other."""
    spheres = [{"center": [float(x), float(y), 6.0 + x], "radius": 0.6, "albedo": list(rng.uniform(0.2, 1, 3)),
                "ambient": 0.05, "specular": 0.3} for x, y in ((-1.2, 0.3), (0.0, 0.0), (1.1, -0.4), (0.2, 1.2))]
    lights = [{"position": [4.0, 2.0, 2.0], "color": [1.0, 0.8, 0.6]}, {"direction": [-1.0, -0.3, -0.2]}]
    scene = reference.scene_from_dict({"camera": {"resolution": [40, 40], "specular_exponent": 7.5},
                                       "render": {"shadows": True, "precision": precision},
                                       "spheres": spheres, "lights": lights}, "<test>")
    ours, limit = drjit_image(scene), fused_limit.render_image(scene)
    no_shadows = replace(scene, render=replace(scene.render, shadows=False))
    assert np.abs(drjit_image(no_shadows) - ours).max() > 0.05  # there are shadows to get right
    assert np.abs(limit - ours).max() <= fused_limit.AGREEMENT[precision]


@pytest.mark.parametrize("override, reason", [
    ("render.numerics=stable", "numerics"), ("render.samples=2", "one sample"),
    ("spheres[0].albedo.pattern=stripes", "uniform albedos"),
])
def test_the_limit_refuses_what_it_does_not_render(override, reason):
    if "pattern" in override:
        scene = load_scene(ROOT / "figures/scenes/fig02_stripes.toml")
    else:
        scene = load_scene(FIG1, [override])
    assert reason in fused_limit.supports(scene)
    with pytest.raises(ValueError, match=reason):
        fused_limit.trace(scene)
    assert fused_limit.supports(load_scene(FIG1)) is None
