"""Tile seams: a render over several tiles equals an untiled evaluation of the formulas at every pixel.

The renderer cuts the image into tiles of ``TILE_SAMPLES`` samples a side and
renders them on threads; every other test of whole images runs inside one
tile. Here the image is 300 x 270 pixels (3 x 3 tiles at one sample, 5 x 5 at
two), its spheres straddle the tile borders, and z, sphere, normal and image
are compared with the equations evaluated on the whole sample grid at once.
"""


import numpy as np
import pytest

from conftest import make_scene
from reference.equations.hit import hit_report

from reference.numpy_backend import loop as render_module  # noqa: E402

SPHERES = [
    {"center": [0.05, 0.02, 3.0], "radius": 0.9, "specular": 0.5, "ambient": 0.1,
     "albedo": {"pattern": "stripes", "axis": [0.3, 1.0, 0.2], "count": 7, "low": 0.25, "high": 0.9}},
    {"center": [-1.8, -0.1, 4.0], "radius": 0.8, "albedo": [0.9, 0.5, 0.2], "lambert": [1.0, 0.7, 0.4]},
    {"center": [2.2, 0.05, 5.0], "radius": 1.1, "specular": [0.3, 0.6, 0.9]},
]
LIGHTS = [{"direction": [1.0, 1.0, -1.0]}, {"position": [2.0, -2.0, 1.0], "color": [1.0, 0.8, 0.0]}]
RESOLUTION = (300, 270)


def _slopes(camera, samples):
    """``x/f`` and ``y/f`` of the image-plane points, from docs/scene.md, "Geometry and orientation"."""
    n, m = camera.resolution
    x = ((np.arange(n * samples) + 0.5) / (n * samples) - 0.5) * camera.field_of_view
    y = ((np.arange(m * samples) + 0.5) / (m * samples) - 0.5) * camera.field_of_view * m / n
    return x / camera.focal_length, y / camera.focal_length


@np.errstate(invalid="ignore", divide="ignore")  # misses carry z = inf; only hits count
def _by_formula(scene, samples):
    """z, sphere, normal and radiance on the whole ``N*S x M*S`` grid, in render orientation."""
    sx, sy = _slopes(scene.camera, samples)
    sx, sy = np.broadcast_arrays(sx[:, None], sy[None, :])
    z = np.full(sx.shape, np.inf)
    ids = np.full(sx.shape, -1)
    for index, sphere in enumerate(scene.spheres):
        candidate = hit_report(sx, sy, *sphere.center, sphere.radius)
        closer = candidate < z
        z[closer], ids[closer] = candidate[closer], index
    hit = ids >= 0
    p = np.stack([z * sx, z * sy, z], axis=-1)
    center = np.array([s.center for s in scene.spheres])[ids]
    radius = np.array([s.radius for s in scene.spheres])[ids]
    normal = np.where(hit[..., None], (p - center) / radius[..., None], 0.0)
    v = -p / np.linalg.norm(p, axis=-1, keepdims=True)
    weights = {name: np.array([getattr(s, name) for s in scene.spheres])[ids] for name in ("ambient", "lambert", "specular")}
    total = weights["ambient"].copy()
    for light in scene.lights:
        if light.direction is not None:
            w = np.broadcast_to(np.array(light.direction), p.shape)
        else:
            w = np.array(light.position) - p
            w = w / np.linalg.norm(w, axis=-1, keepdims=True)
        cosine = np.sum(normal * w, axis=-1)
        reflected = 2 * cosine[..., None] * normal - w
        specular = np.maximum(0, np.sum(v * reflected, axis=-1)) ** scene.camera.specular_exponent
        total += np.array(light.rgb) * (weights["lambert"] * np.maximum(0, cosine)[..., None]
                                        + weights["specular"] * specular[..., None])
    albedo = np.ones(total.shape)
    for index, sphere in enumerate(scene.spheres):
        for channel, entry in enumerate(sphere.albedo):
            mine = ids == index
            if entry.uniform:
                albedo[mine, channel] = entry.peak
            else:  # "high and low albedo stripes": k = min(count - 1, floor((u + 1)/2 count))
                u = normal[mine] @ np.array(entry.axis)
                k = np.minimum(entry.count - 1, np.floor((u + 1) / 2 * entry.count))
                albedo[mine, channel] = np.where(k % 2 == 0, entry.high, entry.low) * entry.scale
    radiance = np.where(hit[..., None], albedo * total, 0.0)
    return z, ids, normal, radiance


@pytest.mark.parametrize("workers", [1, 4])
@pytest.mark.parametrize("samples", [1, 2])
def test_a_render_over_several_tiles_equals_the_formulas_at_every_pixel(monkeypatch, samples, workers):
    scene = make_scene(SPHERES, LIGHTS, camera={"resolution": list(RESOLUTION), "field_of_view": 1.4},
                       render={"samples": samples})
    n, m = RESOLUTION
    assert min(n, m) * samples > render_module.TILE_SAMPLES  # several tiles along both axes
    monkeypatch.setattr(render_module, "_workers", lambda tiles: workers)
    result = render_module.render(scene)
    z, ids, normal, _ = _by_formula(scene, 1)
    *_, radiance = _by_formula(scene, samples)
    image = radiance.reshape(n, samples, m, samples, 3).mean(axis=(1, 3)) / len(scene.lights)
    seams = np.arange(render_module.TILE_SAMPLES // samples, m, render_module.TILE_SAMPLES // samples)
    assert {0, 1, 2} <= set(np.unique(ids[:, seams]))  # every sphere crosses a seam between tile columns
    np.testing.assert_array_equal(result.sphere, ids[::-1])
    np.testing.assert_allclose(result.z, z[::-1], rtol=1e-13)
    np.testing.assert_allclose(result.normal, normal[::-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.image, image[::-1], rtol=0, atol=1e-12)
