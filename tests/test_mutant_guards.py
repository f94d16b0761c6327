"""Guards for one-line bugs that once survived the whole default suite (hand mutation of the suite).

Each test holds an exact property the bug breaks, on the smallest scene that shows it:

- the NumPy backend's shadow segment toward a point light stops at the light
  (``reference/numpy_backend/shadows.py``: ``distance`` not replaced by ``inf``);
- bloom's excess is clamped at 0 (``reference/post.py``: below the threshold a linear bloom would darken, a
  quadratic one brighten);
- the footprint box keeps its spare index (``reference/culling.py``: a pixel exactly on a footprint's upper edge,
  a tangent ray, is not lost with culling on).

The Mitsuba stripes plugin's pole clamp (``validation/mitsuba/stripes_texture.py``) is guarded beside its other checks,
in ``tests/test_validation_shading.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from reference import render, scene_from_dict
from reference.post import bloom
from reference.scene import Bloom


def _between(backend: str, shadows: bool) -> np.ndarray:
    """Two spheres side by side with a point light midway between them, nearer the camera."""
    return render(scene_from_dict({
        "camera": {"resolution": [48, 48], "field_of_view": 1.6},
        "render": {"shadows": shadows, "backend": backend},
        "spheres": [{"center": [0, -1.5, 5], "radius": 1}, {"center": [0, 1.5, 5], "radius": 1}],
        "lights": [{"position": [0, 0, 4.8]}]}, "<test>"), outputs=("image",)).image


@pytest.mark.parametrize("backend", ["numpy", "drjit"])
def test_a_point_light_between_two_spheres_is_blocked_by_neither(backend):
    """Each sphere's lit side faces the light, and the other sphere lies beyond the light: the segment from a lit
    point stops at the light, so shadows on change no pixel. A segment run on past the light (to infinity) meets
    the other sphere, and the lit sides render black."""
    if backend == "drjit":
        pytest.importorskip("drjit", reason="drjit is not installed")
    lit = _between(backend, shadows=False)
    assert np.count_nonzero(lit.max(axis=-1) > 0.01) >= 20  # both spheres' inner sides are lit
    np.testing.assert_array_equal(_between(backend, shadows=True), lit)


@pytest.mark.parametrize("falloff", ["linear", "quadratic"])
def test_bloom_leaves_an_image_below_its_threshold_unchanged(falloff):
    """The excess over the threshold is clamped at 0: an image wholly below it gains no glow, neither negative
    (linear) nor positive (quadratic), and a dim pixel next to a bright one gains only the bright one's share."""
    image = np.full((7, 7, 3), 0.25)
    step = Bloom(threshold=0.5, strength=2.0, radius=1, falloff=falloff)
    np.testing.assert_array_equal(bloom(image, step), image)
    image[3, 3] = 1.5  # excess 1.0 (squared: 1.0), spread over the 3 x 3 box: 1/9 per pixel, times strength 2
    glowed = bloom(image, step)
    np.testing.assert_allclose(glowed[2, 2], 0.25 + 2.0 / 9, rtol=1e-15)
    np.testing.assert_array_equal(glowed[0, 0], image[0, 0])


@pytest.mark.parametrize("backend", ["numpy", "drjit"])
@pytest.mark.parametrize("side", [-1.0, 1.0], ids=["upper edge", "lower edge"])
def test_a_tangent_pixel_on_a_footprint_edge_is_kept_with_culling(backend, side):
    """A sphere at x = -1 (or +1), radius 1, straight ahead at z = 5: the middle pixel's ray (x = 0) is tangent,
    its discriminant exactly 0, so the report's z is exactly 5, and that pixel lies on the footprint's upper (or
    lower) edge. With culling on it must be kept, as without culling; a footprint box without its spare index
    loses it (z = inf)."""
    if backend == "drjit":
        pytest.importorskip("drjit", reason="drjit is not installed")
    scene = scene_from_dict({"camera": {"resolution": [3, 3], "field_of_view": 3.0},
                             "render": {"backend": backend},
                             "spheres": [{"center": [side, 0, 5], "radius": 1}], "lights": []}, "<test>")
    z = {culling: render(scene, outputs=("z",), footprint_culling=culling).z for culling in (True, False)}
    assert float(z[False][1, 1]) == 5.0
    np.testing.assert_array_equal(z[True], z[False])
