"""One kernel per scene shape: a change of a scene's values does not compile a new Dr.Jit kernel.

A count of kernels, not a timing: every JIT kernel a render or a gradient
launches (``dr.kernel_history()``), by its hash, which is that of its code.
A value that entered such a kernel as a literal would change its code, and
so its hash, and make Dr.Jit compile it (or find it in its on-disk cache,
which would hide the compile from a count of cache misses); so would an
array the host hands over at an address of another alignment
(:func:`reference.drjit_backend.device.aligned`).
"""

from dataclasses import replace

import numpy as np
import pytest

import reference
from tests.conftest import make_scene

dr = pytest.importorskip("drjit")



def recorded(call, warm_up: bool = False):
    """``call()``'s value and the kernel history of its launches; with ``warm_up``, of its second call (the
    first may compile, or run work an earlier test left pending, in kernels of their own)."""
    if warm_up:
        call()
    dr.sync_thread()
    was = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    try:
        value = call()
        dr.sync_thread()
        return value, dr.kernel_history()
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, was)


def launched(call, warm_up: bool = False) -> set:
    """The hashes of the JIT kernels ``call()`` launched, of any size (:func:`recorded`)."""
    return {k["hash"] for k in recorded(call, warm_up)[1] if k["type"] == dr.KernelType.JIT}


#: The test scene's samples (24 x 20, one per pixel).
SAMPLES = 24 * 20


def scene_with(shadows=True, **changes):
    spheres = [{"center": [-0.4, -0.3, 5.0], "radius": 0.9, "albedo": [0.9, 0.3, 0.2], "specular": 0.4},
               {"center": [0.6, 0.4, 5.5], "radius": 0.8, "albedo": [0.2, 0.7, 0.8], "specular": 0.2},
               {"center": [0.1, -1.4, 6.5], "radius": 0.7}]
    lights = [{"direction": [1.0, 1.0, -1.0]}, {"position": [-3.0, 2.0, 0.0], "color": [1.0, 0.9, 0.8]}]
    for key, value in changes.items():
        index, field = key.split("_", 1)
        spheres[int(index)][field] = value
    return make_scene(spheres, lights, camera={"resolution": [24, 20]},
                      render={"shadows": shadows, "backend": "drjit"})


#: Five geometry values each (sphere 0's centre and radius, sphere 2's centre), shadows on.
SWEEP = [{"0_center": [-0.4 + 0.05 * k, -0.3, 5.0 - 0.1 * k], "0_radius": 0.9 - 0.03 * k,
          "2_center": [0.1, -1.4 + 0.1 * k, 6.5]} for k in range(5)]


@pytest.mark.parametrize("shadows", [True, False])
def test_a_geometry_sweep_renders_with_no_new_kernel(shadows):
    first = launched(lambda: reference.render(scene_with(shadows, **SWEEP[0])), True)  # the shape's kernels
    images = []
    new = [launched(lambda: images.append(reference.render(scene_with(shadows, **values)).image)) - first
           for values in SWEEP[1:]]
    assert first and [len(n) for n in new] == [0] * 4
    assert all(np.abs(a - b).max() > 1e-3 for a, b in zip(images, images[1:]))  # the values did change the image
    numpy = reference.render(replace(scene_with(shadows, **SWEEP[-1]), render=replace(
        scene_with(shadows).render, backend="numpy"))).image
    assert np.abs(images[-1] - numpy).max() < 1e-12  # and it is the right image


def test_a_geometry_sweep_takes_gradients_with_no_new_kernel():
    """The interior term (``boundary=False``) compiles nothing new over the sweep, nor does the boundary
    term: its kernels run over each curve's nodes, whose count follows the geometry, and a kernel's code
    does not depend on its size."""
    fields = ["spheres[0].center", "spheres[0].radius", "lights[0].color"]

    def loss(image):
        return dr.sum(image, axis=None).array

    for edges in (False, True):
        def call(values):
            return reference.gradient(scene_with(True, **values), loss, fields, boundary=edges)[1]

        first = launched(lambda: call(SWEEP[0]), True)
        grads = []
        new = [launched(lambda: grads.append(call(values))) - first for values in SWEEP[1:]]
        assert first and [len(n) for n in new] == [0] * 4, edges
        assert all(np.abs(g["spheres[0].center"]).max() > 0 for g in grads)


def test_the_frozen_shading_replays_each_geometry_with_its_own_values():
    """The boundary term's shading (:func:`reference.drjit_backend.kernel.radiance_at`) is traced once per
    shape of scene and replayed (``dr.freeze``): over the sweep, with a specular weight, a light's direction
    and a point light's colour changed too, no new recording, and at every step the kernel's hits and radiance
    are NumPy's (:class:`reference.drjit_backend.boundary.Shading`): a value the frozen function read from the
    scene, and not as an array passed in, would have been the first step's on every replay."""
    from reference.camera import move_universe
    from reference.drjit_backend import boundary, kernel
    from reference.drjit_backend.device import types

    T64 = types("float64")
    s = np.random.default_rng(3).uniform(-0.3, 0.3, (400, 2))
    recordings, images = [], []
    for k, values in enumerate(SWEEP):
        scene = scene_with(True, **values, **{"1_specular": 0.2 + 0.1 * k})
        sun, lamp = scene.lights
        scene = replace(scene, lights=(replace(sun, direction=(1.0, 1.0 - 0.2 * k, -1.0)),
                                       replace(lamp, color=(1.0, 0.9 - 0.1 * k, 0.8))))
        shading = boundary.Shading(move_universe(scene))
        radiance, z, ids = shading.kernel_at(s, T64)
        np.testing.assert_array_equal(ids, shading.front(s)[1])
        np.testing.assert_allclose(radiance, shading.at(s), rtol=0, atol=1e-12)
        recordings.append(kernel.frozen_for(kernel.shape_of(shading.kernel_values(T64))).n_recordings)
        images.append(radiance)
    assert recordings[1:] == recordings[:1] * (len(SWEEP) - 1)
    assert all(np.abs(a - b).max() > 1e-3 for a, b in zip(images, images[1:]))  # the values did change it


@pytest.mark.parametrize("first", ["shadows", "none"])
def test_the_frozen_shading_of_scenes_that_differ_in_a_flag_is_each_ones_own(first):
    """Two scenes that differ only in ``render.shadows``, shaded by the frozen kernel one after the other in
    either order, each give NumPy's radiance (:class:`reference.drjit_backend.boundary.Shading`). Frozen
    once for both, Dr.Jit 1.5 took the two for one shape (its arguments hold other Python bools too) and
    replayed the first one's kernel for the second: 0.26 off in a ray's radiance."""
    from reference.camera import move_universe
    from reference.drjit_backend import boundary
    from reference.drjit_backend.device import types

    T64 = types("float64")
    s = np.random.default_rng(4).uniform(-0.3, 0.3, (400, 2))
    lit = make_scene([{"center": [0.0, -0.29, 4.14], "radius": 0.61}, {"center": [0.19, -0.08, 5.17], "radius": 0.65},
                      {"center": [0.0, -0.3, 9.0], "radius": 4.0}],
                     [{"position": [2.91, 1.86, -0.82]}], render={"shadows": True})  # no specular weight
    scenes = {"shadows": lit, "none": replace(lit, render=replace(lit.render, shadows=False))}
    order = [first] + [name for name in scenes if name != first]
    radiance = {}
    for name in order:
        shading = boundary.Shading(move_universe(scenes[name]))
        radiance[name] = shading.kernel_at(s, T64)[0]
        np.testing.assert_allclose(radiance[name], shading.at(s), rtol=0, atol=1e-12)
    assert np.abs(radiance["shadows"] - radiance["none"]).max() > 1e-3  # the flag does change the shading


def test_a_gradient_called_again_compiles_no_variant_of_its_kernels():
    """Every kernel of a gradient with the boundary term, of any size, is one the earlier calls launched: the
    arrays the host hands to Dr.Jit sit on 64-byte boundaries (:func:`reference.drjit_backend.device.aligned`).
    Dr.Jit maps NumPy's memory and compiles a kernel for its alignment; NumPy's addresses vary from call to
    call, and the boundary term's kernels came in a new variant on most calls, each compiled anew."""
    fields = ["spheres[0].center", "spheres[0].radius", "lights[0].direction"]
    scene = scene_with(True, **SWEEP[1])

    def call():
        return reference.gradient(scene, lambda image: dr.sum(image, axis=None).array, fields)

    seen = launched(call, True) | launched(call)
    new = [len(launched(call) - seen) for _ in range(5)]
    assert seen and new == [0] * 5, new


def test_light_and_material_values_render_with_no_new_kernel():
    first = launched(lambda: reference.render(scene_with()), True)
    changed = [scene_with(**{"1_albedo": [0.3, 0.3, 0.9]}), scene_with(**{"0_specular": 0.1}),
               scene_with(**{"2_ambient": 0.2})]
    assert [launched(lambda: reference.render(s)) - first for s in changed] == [set()] * 3


def test_a_change_of_structure_compiles():
    first = launched(lambda: reference.render(scene_with()), True)
    one_light = scene_with()
    one_light = replace(one_light, lights=one_light.lights[:1])
    assert launched(lambda: reference.render(one_light)) - first


# --- the strategies: unrolled spheres, culled spheres, lights as a loop --------------------------------------

from unittest import mock  # noqa: E402

from reference.drjit_backend import kernel  # noqa: E402
from reference.scene import Light  # noqa: E402
from validation.bench import lights_around  # noqa: E402


def numpy_and_drjit(scene):
    ours = reference.render(replace(scene, render=replace(scene.render, backend="numpy")))
    theirs = reference.render(replace(scene, render=replace(scene.render, backend="drjit")))
    return ours, theirs


@pytest.mark.parametrize("unrolled_up_to", [0, 8])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_unrolled_and_culled_spheres_give_numpys_z_bit_for_bit(unrolled_up_to, precision):
    scene = scene_with(True, **SWEEP[2])
    scene = replace(scene, render=replace(scene.render, precision=precision))
    with mock.patch.object(kernel, "UNROLLED_SPHERES", unrolled_up_to):
        ours, theirs = numpy_and_drjit(scene)
    assert np.array_equal(ours.z, theirs.z) and np.array_equal(ours.sphere, theirs.sphere)
    assert np.abs(ours.image - theirs.image).max() <= (1e-12 if precision == "float64" else 1e-6)


@pytest.mark.parametrize("spheres", [3, 20])
def test_lights_as_a_loop_render_numpys_image_with_shadows_and_both_kinds(spheres, rng):
    """3 spheres (unrolled) and 20 in a cluster (culled, by each light's grid in the loop)."""
    scene = scene_with(True)
    if spheres > 3:
        cluster = [{"center": [float(x), float(y), float(z)], "radius": 0.45, "specular": 0.3}
                   for x, y, z in rng.uniform((-1.5, -1.5, 5.0), (1.5, 1.5, 8.0), (spheres, 3))]
        scene = make_scene(cluster, [], camera={"resolution": [32, 32]}, render={"shadows": True})
    lights = list(lights_around(kernel.LIGHT_LOOP + 3))
    lights[2] = Light(position=(2.0, 3.0, 1.0), color=(1.0, 0.6, 0.3))
    lights[5] = Light(direction=(0.2, -1.0, -0.4), intensity=0.5)
    ours, theirs = numpy_and_drjit(replace(scene, lights=tuple(lights)))
    assert np.abs(ours.image - theirs.image).max() <= 1e-12
    unshadowed, _ = numpy_and_drjit(replace(scene, lights=tuple(lights), render=replace(scene.render, shadows=False)))
    assert np.abs(unshadowed.image - ours.image).max() > 1e-3  # the loop's shadows are there


def test_the_kernel_does_not_grow_with_the_light_count():
    """From LIGHT_LOOP lights on: the same kernel (by hash) for 2x and 8x as many lights."""
    def kernels(count):
        scene = replace(scene_with(True), lights=lights_around(count))
        return launched(lambda: reference.render(scene), True)

    assert kernels(kernel.LIGHT_LOOP * 2) == kernels(kernel.LIGHT_LOOP * 8)
    assert kernels(kernel.LIGHT_LOOP - 1) != kernels(kernel.LIGHT_LOOP - 2)  # unrolled below


#: Launches of one render of a figure scene with shadows, at most (issue 33): kernels, copies and sets of memory,
#: each a fixed cost on a CPU. Fig 1 launched 80 (40 one-value copies, 39 one-value sets, 1 kernel), and 12
#: host calls beside them; the host calls (Dr.Jit reading one-entry values, microseconds each) are bounded apart.
LAUNCHES, HOST_CALLS = 8, 20


def test_a_figure_render_with_shadows_launches_few_operations():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "figures/scenes/fig01_two_spheres.toml"
    scene = reference.load_scene(path, ["camera.resolution=[64, 64]", "render.backend=drjit", "render.shadows=true"])
    _, history = recorded(lambda: reference.render(scene), True)
    kinds = [k["type"] for k in history]
    # the render's kernel, and the small ones that read the spheres' and the lights' values before it
    assert kinds.count(dr.KernelType.JIT) <= 3
    launches = [k for k in kinds if k in (dr.KernelType.JIT, dr.KernelType.Memcpy, dr.KernelType.Memset)]
    assert len(launches) <= LAUNCHES, f"{len(launches)} launches: {kinds}"
    assert kinds.count(dr.KernelType.LLVMHostFunc) <= HOST_CALLS


@pytest.mark.parametrize("samples", [2, 4])
def test_a_render_with_many_samples_runs_its_kernel_once(samples):
    """A pixel's mean over its ``S x S`` points is a block sum per channel, and a block sum evaluates its
    input: each channel's sum ran the whole kernel, three launches over the samples where one does the
    image's work."""
    scene = scene_with(True)
    scene = replace(scene, render=replace(scene.render, samples=samples))
    image, history = recorded(lambda: reference.render(scene).image, True)
    wide = [k for k in history if k["type"] == dr.KernelType.JIT and k["size"] == SAMPLES * samples**2]
    assert len(wide) == 1, [k["size"] for k in history if k["type"] == dr.KernelType.JIT]
    numpy = reference.render(replace(scene, render=replace(scene.render, backend="numpy"))).image
    assert np.abs(image - numpy).max() < 1e-12


@pytest.mark.parametrize("unrolled_up_to", [0, 8])
def test_a_gradients_reverse_pass_reads_the_hits_and_shadows_the_image_made(unrolled_up_to):
    """The interior term's reverse pass reads the hit sphere and each light's shadow mask that the image's
    kernel wrote, and runs neither the nearest-hit search nor a shadow test again (their loops' labels are
    in the kernel's code); the gradient is the one the kernel gives recomputing them, to rounding."""
    import re

    scene = scene_with(True, **SWEEP[2])
    scene = replace(scene, render=replace(scene.render, samples=2))  # the samples' kernels apart from the pixels'
    fields = ["spheres[0].center", "spheres[0].radius", "lights[0].direction"]

    def call():
        return reference.gradient(scene, lambda image: dr.sum(image, axis=None).array, fields, boundary=False)[1]

    labels = r"stable shadow test|shadow candidates|nearest sphere|footprint boxes"
    with mock.patch.object(kernel, "UNROLLED_SPHERES", unrolled_up_to):
        grads, history = recorded(call, True)
        forward, reverse = [k for k in history if k["type"] == dr.KernelType.JIT and k["size"] == SAMPLES * 4]
        assert re.search(labels, forward["ir"].getvalue())
        assert not re.search(labels, reverse["ir"].getvalue())
        with mock.patch.object(dr, "schedule", lambda *values: None):  # nothing kept: the reverse pass recomputes
            again = call()
    for field in fields:
        assert np.allclose(grads[field], again[field], rtol=1e-6, atol=0), field
