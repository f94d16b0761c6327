"""The render's shortcuts change nothing: threads over tiles, shadow tests only against possible blockers."""

import numpy as np
import pytest

from conftest import make_scene

from reference import culling, render
from reference.numpy_backend import loop, shadows
from reference.camera import move_universe
from reference.sphere_arrays import SphereArrays


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("numerics", ["report", "stable"])
def test_shadow_blocker_cull_equals_testing_every_sphere(rng, monkeypatch, precision, numerics):
    for _ in range(6):
        count = int(rng.integers(2, 30))
        spheres = [{"center": [float(x), float(y), float(z)], "radius": float(r)} for x, y, z, r in
                   zip(rng.uniform(-2, 2, count), rng.uniform(-2, 2, count), rng.uniform(2, 8, count),
                       rng.uniform(0.1, 1.0, count))]
        lights = [{"direction": [float(v) for v in rng.normal(size=3)]},
                  {"position": [float(v) for v in rng.uniform(-4, 4, 3)]}]
        scene = make_scene(spheres, lights, camera={"resolution": [40, 32]},
                           render={"shadows": True, "precision": precision, "numerics": numerics})
        culled = render(scene, outputs=("image",)).image
        with monkeypatch.context() as patch:
            patch.setattr(shadows, "blockers", lambda points, light, spheres: list(range(spheres.count)))
            every = render(scene, outputs=("image",)).image
        assert culled.tobytes() == every.tobytes()


def test_blocker_cull_keeps_the_sphere_in_front_of_the_light_and_drops_the_ones_aside():
    scene = make_scene([{"center": [0, 0, 5], "radius": 1}, {"center": [0, 0, 2], "radius": 0.3},
                        {"center": [3, 3, 5], "radius": 0.3}], [{"direction": [0, 0, -1]}])
    spheres = SphereArrays(move_universe(scene), np.dtype(np.float64))
    points = np.array([[0.0, 0.0, 4.0], [0.1, -0.1, 4.01]])
    assert culling.blockers(points, scene.lights[0], spheres) == [0, 1]


def test_tiles_on_threads_give_the_image_of_one_tile_at_a_time(monkeypatch):
    scene = make_scene([{"center": [0.3, -0.2, 5], "radius": 1.2, "specular": 0.5, "albedo": {"pattern": "stripes"}},
                        {"center": [-0.5, 0.6, 6], "radius": 1.0, "ambient": 0.1}],
                       [{"direction": [1, 1, -1]}, {"position": [2, -2, 1], "color": [1, 0.8, 0]}],
                       camera={"resolution": [300, 270]}, render={"samples": 2, "shadows": True})
    threaded = render(scene)
    monkeypatch.setattr(loop, "_workers", lambda tiles: 1)
    serial = render(scene)
    for name in ("image", "z", "sphere", "normal"):
        assert getattr(threaded, name).tobytes() == getattr(serial, name).tobytes()
