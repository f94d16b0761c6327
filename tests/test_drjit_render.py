"""The drjit backend against the NumPy backend: every figure and validation scene, gradients against
central finite differences of the NumPy backend, and against Mitsuba's own AD."""

import glob
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

drjit = pytest.importorskip("drjit", reason="drjit is not installed")

from reference.drjit_backend import device as drjit_device  # noqa: E402
from reference.drjit_backend.gradients import field_value  # noqa: E402
from reference.equations import shading  # noqa: E402
from reference import gradient  # noqa: E402
from reference.errors import SceneError  # noqa: E402
from reference.libllvm import LIBLLVM_VARIABLE, environment_libllvm  # noqa: E402
from reference import render  # noqa: E402
from reference.scene import RenderSettings  # noqa: E402
from reference.scenefile import apply_override, load_scene, scene_from_dict, scene_to_dict  # noqa: E402
from validation.bounds import Roundoff, margins  # noqa: E402
from validation.geometry import explain  # noqa: E402
from validation.rays import contains_camera, primary_rays  # noqa: E402
from validation.many_spheres import sphere_field  # noqa: E402
from validation.stability.cases import cases  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted(glob.glob(str(ROOT / "figures/scenes/*.toml")) + glob.glob(str(ROOT / "validation/scenes/*.toml")))
#: Per pixel, ``|image_drjit - image_numpy| <= IMAGE_BOUND u (1 + k) peak`` (``u`` the unit roundoff,
#: ``k`` the specular exponent, ``peak`` the image's largest value): the backends differ only in
#: ``hypot`` (one ulp; the stable mode's normals) and ``x^k`` (``exp2(k log2 x)``), whose error is
#: carried to the image through the normal and the exponent, as in the stability bound ``2 u (1 + k) kappa_n``.
IMAGE_BOUND = 8.0
#: ``numerics = "stable"``: the normals' largest difference, in unit roundoffs: ``z`` and ``P - centre`` are the
#: same IEEE operations (bit for bit), and ``unit_stable``'s two ``hypot`` calls each differ by up to an ulp.
STABLE_NORMAL_BOUND = 8.0


def both(scene):
    """The NumPy and the drjit render of ``scene``."""
    return render(scene), render(replace(scene, render=replace(scene.render, backend="drjit")))


def assert_agree(scene, numpy_result, drjit_result):
    """The agreement the README states, on one scene."""
    precision = scene.render.precision
    u = float(np.finfo(precision).eps) / 2
    ours, theirs = numpy_result.sphere, drjit_result.sphere
    if scene.spheres:  # hit masks: identical, or a difference the geometry's rounding bounds explain
        marg = margins(scene, primary_rays(scene), Roundoff(u, 2 * u))
        codes = explain(ours, theirs, marg, contains_camera(scene))
        assert (codes >= 0).all(), f"{(codes < 0).sum()} unexplained hit differences"
    same = ours == theirs
    hit = same & (ours >= 0)
    # the same arithmetic, also the stable mode's twice-precision sums: bit for bit
    np.testing.assert_array_equal(drjit_result.z[hit], numpy_result.z[hit])
    if scene.render.numerics == "report":
        np.testing.assert_array_equal(drjit_result.normal[hit], numpy_result.normal[hit])
    else:
        assert np.abs(drjit_result.normal - numpy_result.normal)[hit].max(initial=0) <= STABLE_NORMAL_BOUND * u
    assert drjit_result.image.dtype == numpy_result.image.dtype
    peak = np.abs(numpy_result.image).max()
    bound = IMAGE_BOUND * u * (1 + scene.camera.specular_exponent) * peak
    error = np.abs(drjit_result.image - numpy_result.image)
    if not scene.render.post:  # post steps mix pixels: compare where the hit agrees
        error = error[same]
    if not np.isfinite(bound):  # a non-finite exponent or peak (scenes built in code): the same image
        np.testing.assert_array_equal(drjit_result.image, numpy_result.image)
        return
    assert error.max(initial=0) <= bound, f"image differs by {error.max() / (u * peak):.3g} u peak"


@pytest.mark.parametrize("numerics", ["report", "stable"])
@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("path", SCENES, ids=lambda p: Path(p).stem)
def test_agrees_with_numpy_on_every_scene(path, precision, numerics):
    scene = load_scene(path, ["camera.resolution=[40, 48]", f"render.precision={precision}",
                              f"render.numerics={numerics}"])
    assert_agree(scene, *both(scene))


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_stable_agrees_on_the_stability_catalogue(precision):
    # the stiff cases, where the twice-precision sums matter: cameras 1e-3 to 1e-12 radii from a surface,
    # scales 1e-20 to 1e20, grazing rays, NaN and infinite inputs built in code
    for case in cases():
        scene = replace(case.scene, render=replace(case.scene.render, precision=precision, numerics="stable"))
        with np.errstate(all="ignore"):
            assert_agree(scene, *both(scene))


@pytest.mark.parametrize("path", [p for p in SCENES if "fig0" in p or "shade_" in p], ids=lambda p: Path(p).stem)
def test_agrees_with_samples_and_shadows(path):
    scene = load_scene(path, ["camera.resolution=[24, 20]", "render.samples=3", "render.shadows=true"])
    numpy_result, drjit_result = both(scene)
    assert_agree(scene, numpy_result, drjit_result)
    assert np.abs(drjit_result.image - numpy_result.image).max() <= 1e-12 * max(1, numpy_result.image.max())


def test_a_thousand_spheres_agree_and_are_culled():
    scene = sphere_field(1000, resolution=96)
    scene = replace(scene, render=replace(scene.render, shadows=True))
    numpy_result, drjit_result = both(scene)
    assert (numpy_result.sphere >= 0).mean() > 0.1
    assert_agree(scene, numpy_result, drjit_result)


def test_stable_saturation_agrees():
    # two lights whose sum overflows float32: numerics = "stable" saturates each light's running sum before
    # the albedo and the dynamic-range scale (reference.numerics.saturate), so the image stays below the largest float
    scene = scene_from_dict({"camera": {"resolution": [16, 16]},
                             "render": {"numerics": "stable", "precision": "float32"},
                             "spheres": [{"center": [0, 0, 4], "radius": 1, "albedo": 0.5}],
                             "lights": [{"direction": [0, 0, -1], "intensity": 3e38},
                                        {"direction": [0.2, 0.1, -1], "intensity": 3e38}]}, "<test>")
    with np.errstate(over="ignore"):  # the overflow is the point
        numpy_result, drjit_result = both(scene)
    assert np.isfinite(numpy_result.image).all() and numpy_result.image.max() < np.finfo(np.float32).max / 2
    assert_agree(scene, numpy_result, drjit_result)


def test_a_sphere_off_by_a_factor_fails_the_agreement():
    # the check itself: a radius 1.001 times too large in the drjit render is caught
    scene = load_scene(ROOT / "figures/scenes/fig01_two_spheres.toml", ["camera.resolution=[40, 48]"])
    bigger = replace(scene, spheres=(replace(scene.spheres[0], radius=1.001),) + scene.spheres[1:])
    drjit_result = render(replace(bigger, render=replace(bigger.render, backend="drjit")))
    with pytest.raises(AssertionError):
        assert_agree(scene, render(scene), drjit_result)


def test_device_is_named():
    name, reason = drjit_device.device()
    assert name in ("llvm", "cuda") and reason
    scene = load_scene(ROOT / "figures/scenes/fig01_two_spheres.toml", ["camera.resolution=[8, 8]"])
    assert render(scene).backend == "numpy"
    assert render(replace(scene, render=replace(scene.render, backend="drjit"))).backend == f"drjit {name}"


def test_numpy_backend_never_imports_drjit(tmp_path):
    code = ("import sys; from raycast.cli import main; "
            f"main(['render', {str(ROOT / 'figures/scenes/fig02_stripes.toml')!r}, '-o', {str(tmp_path / 'a.png')!r}, "
            "'--set', 'camera.resolution=[8, 8]']); print('drjit' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


def test_the_backend_chooses_its_libllvm_before_importing_drjit(tmp_path):
    # a fresh process without DRJIT_LIBLLVM_PATH, as on a stock machine whose system libLLVM is too old:
    # the drjit backend itself must choose this environment's library before Dr.Jit loads one
    if environment_libllvm() is None:
        pytest.skip("karellen-llvm-core is not installed in this environment (no wheel for this platform)")
    path, out = ROOT / "figures/scenes/fig01_two_spheres.toml", tmp_path / "a.npz"
    size = "camera.resolution=[8, 8]"
    env = {k: v for k, v in os.environ.items() if k != LIBLLVM_VARIABLE}
    done = subprocess.run([sys.executable, "-m", "raycast", "render", str(path), "-o", str(out), "--set", size,
                           "--set", "render.backend=drjit"], capture_output=True, text=True, env=env, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # a plain successful run is silent; the NPZ says which device ran
    with np.load(out) as arrays:
        np.testing.assert_allclose(arrays["image"], render(load_scene(path, [size])).image, rtol=0, atol=1e-12)
        assert arrays["backend"] == f"drjit {drjit_device.device()[0]}"


def test_backend_is_validated():
    with pytest.raises(SceneError, match='^s.toml: render.backend: must be "numpy" or "drjit", got \'cuda\'$'):
        scene_from_dict({"render": {"backend": "cuda"}}, "s.toml")
    with pytest.raises(SceneError, match='^RenderSettings: backend: must be "numpy" or "drjit"'):
        RenderSettings(backend="cuda")


# --- gradients ---------------------------------------------------------------------------------------

#: Central-difference step (float64) and the agreement asked of AD: |ad - fd| <= GRADIENT_RTOL (|fd| + scale).
STEP = 1e-6
GRADIENT_RTOL = 1e-5


def perturbed(scene, field, component, delta):
    """``scene`` with one component of ``field`` moved by ``delta``, validated as a scene file is."""
    value = field_value(scene, field)
    values = list(value) if isinstance(value, tuple) else [value]
    values[component] += delta
    text = "[" + ", ".join(repr(float(v)) for v in values) + "]" if isinstance(value, tuple) else repr(values[0])
    return scene_from_dict(apply_override(scene_to_dict(scene), f"{field}={text}", scene.source), scene.source)


def check_gradients(scene, fields, rng):
    """The interior term (``boundary=False``) of a weighted sum over interior pixels against central differences
    of the NumPy backend.

    Interior: pixels whose image is smooth in the parameter at this step (the
    same sphere at +-h, and a second difference far below a jump), so that
    silhouettes, shadow and stripe edges, which are not differentiated, are left out.
    """
    n, m = scene.camera.resolution
    weights = rng.uniform(0.5, 1.5, (n, m, 3))
    base = render(scene)
    checked = 0
    for field in fields:
        value = field_value(scene, field)
        for component in range(3 if isinstance(value, tuple) else 1):
            plus, minus = (render(perturbed(scene, field, component, s * STEP)) for s in (1, -1))
            smooth = ((plus.sphere == base.sphere) & (minus.sphere == base.sphere))[..., None] & (
                np.abs(plus.image - 2 * base.image + minus.image) < 1e-7)
            assert smooth.mean() > 0.9
            mask = weights * smooth

            def loss(image, mask=mask):
                return drjit.sum(image * drjit_device.types("float64").Tensor(mask)).array

            _, grads = gradient(scene, loss, [field], boundary=False)
            ad = np.atleast_1d(grads[field])[component]
            fd = float((mask * (plus.image - minus.image)).sum() / (2 * STEP))
            scale = float((mask * np.abs(base.image)).sum())
            assert abs(ad - fd) <= GRADIENT_RTOL * (abs(fd) + scale), (field, component, ad, fd)
            checked += abs(fd) > 1e-3 * scale
    assert checked >= len(fields)  # most derivatives are far from zero: the check can fail


def test_gradients_match_finite_differences_fig1(rng):
    scene = load_scene(ROOT / "figures/scenes/fig01_two_spheres.toml", ["camera.resolution=[24, 24]"])
    check_gradients(scene, ["spheres[0].center", "spheres[1].radius", "spheres[0].albedo", "spheres[1].lambert",
                            "spheres[0].specular", "lights[0].color", "lights[1].intensity", "lights[0].direction",
                            "camera.specular_exponent"], rng)


def test_gradients_match_finite_differences_ambient_point_light_shadows_stable(rng):
    scene = load_scene(ROOT / "validation/scenes/shade_point_and_directional.toml",
                       ["camera.resolution=[24, 24]", "render.numerics=stable", "spheres[1].ambient=[0.3, 0.2, 0.1]",
                        "camera.yaw=3.0", "camera.position=[0.1, -0.2, 0.3]"])
    check_gradients(scene, ["spheres[1].ambient", "lights[0].position", "spheres[1].center", "lights[1].direction"],
                    rng)


def test_a_wrong_gradient_fails_the_check(rng, monkeypatch):
    # the check itself: a Lambertian term 1.02 times too large on Dr.Jit arrays only is caught
    scene = load_scene(ROOT / "figures/scenes/fig01_two_spheres.toml", ["camera.resolution=[16, 16]"])
    original = shading.lambertian

    def wrong(n, w_light, ops=None):
        return original(n, w_light, ops=ops) * 1.02 if ops is not None else original(n, w_light)

    monkeypatch.setattr(shading, "lambertian", wrong)
    with pytest.raises(AssertionError):
        check_gradients(scene, ["lights[0].color"], rng)


def test_gradient_of_a_pattern_albedo_is_refused():
    scene = load_scene(ROOT / "figures/scenes/fig02_stripes.toml")
    with pytest.raises(Exception, match="spheres.0..albedo: must be a number or a list of numbers"):
        field_value(scene, "spheres[0].albedo")


@pytest.mark.validation
def test_gradients_match_mitsuba_ad():
    # Lambert-only spheres and directional lights: Mitsuba's diffuse BSDF (reflectance = albedo lambert) and
    # directional emitters (irradiance = pi L), rendered by the all-lights integrator, differentiated by Dr.Jit
    # through Mitsuba's own code. Its image carries no dynamic-range scale (an image operation).
    pytest.importorskip("mitsuba", reason="mitsuba is not installed")
    from reference.dynamic_range import dynamic_range_scale
    from validation.mitsuba import all_lights
    from validation.mitsuba.scene import to_mitsuba_dict
    from validation.mitsuba.variant import available_variants, use_variant

    if "llvm_ad_rgb" not in available_variants(("llvm_ad_rgb",), "test"):
        pytest.skip("llvm_ad_rgb does not run here")
    scene = scene_from_dict({"camera": {"resolution": [32, 32]}, "render": {"shadows": True},
                             "spheres": [{"center": [-0.1, -0.5, 4.8], "radius": 1.0, "albedo": [0.9, 0.3, 0.2],
                                          "lambert": 0.8},
                                         {"center": [0.25, 0.5, 5.0], "radius": 1.0, "albedo": [0.2, 0.7, 0.8]}],
                             "lights": [{"direction": [1, 1, -1]},
                                        {"direction": [0.3, -1, -0.8], "color": [1, 0.8, 0.6], "intensity": 1.5}]},
                            "<test>")
    mi = use_variant("llvm_ad_rgb")
    all_lights.register()
    loaded = mi.load_dict(to_mitsuba_dict(scene, integrator={"type": all_lights.NAME}))
    params = mi.traverse(loaded)
    keys = {"spheres[0].albedo": "sphere_0000.bsdf.reflectance.value", "lights[1].color": "light_0001.irradiance.value"}
    for key in keys.values():
        drjit.enable_grad(params[key])
    params.update()
    image = loaded.integrator().render(loaded, loaded.sensors()[0], seed=0, spp=1)
    weights = np.random.default_rng(0).uniform(0.5, 1.5, (32, 32, 3))
    scale = dynamic_range_scale(scene.render, len(scene.lights))
    drjit.backward(drjit.sum(image * mi.TensorXf(weights.astype(np.float32))).array * scale)
    theirs = {field: np.array(drjit.grad(params[key])).ravel() for field, key in keys.items()}
    T = drjit_device.types("float64")
    _, ours = gradient(scene, lambda im: drjit.sum(im * T.Tensor(weights)).array, list(keys))
    # chain rule of the translation: d/d albedo = lambert d/d reflectance; d/d color = pi intensity d/d irradiance
    np.testing.assert_allclose(ours["spheres[0].albedo"], 0.8 * theirs["spheres[0].albedo"], rtol=1e-4)
    np.testing.assert_allclose(ours["lights[1].color"], np.pi * 1.5 * theirs["lights[1].color"], rtol=1e-4)


# --- raycast fit -------------------------------------------------------------------------------------


def run_cli(*argv):
    from raycast.cli import main

    return main([str(a) for a in argv])


def test_fit_recovers_fig6_light_colour_and_fig1_light_directions(tmp_path):
    # From a perturbed start, against renders of the scenes themselves. Fig 6's sphere has no blue
    # albedo, so the light's blue has no effect on the image: it is left at its value, 1.
    cases = [("fig06_no_green_light", ["lights[0].color=[0.7, 0.3, 1.0]"], ["lights[0].color"], 1e-3),
             ("fig01_two_spheres", ["lights[0].direction=[1.1, 0.9, -1.0]", "lights[1].direction=[0.35, -1.0, -0.75]"],
              ["lights[0].direction", "lights[1].direction"], 1e-4)]
    for name, start, free, tolerance in cases:
        path = ROOT / f"figures/scenes/{name}.toml"
        size = ["--set", "camera.resolution=[32, 32]"]
        assert run_cli("render", path, "-o", tmp_path / f"{name}.npz", *size) == 0
        sets = [arg for s in start for arg in ("--set", s)]
        out = tmp_path / f"{name}.fit.toml"
        assert run_cli("fit", tmp_path / f"{name}.npz", "--scene", path, *size, *sets, "--free", *free,
                       "--out", out, "--report", tmp_path / name) == 0
        truth, fitted = load_scene(path), load_scene(out)
        for field in free:
            error = np.abs(np.subtract(field_value(fitted, field), field_value(truth, field)))
            started = np.abs(np.subtract(field_value(load_scene(path, start), field),
                                         field_value(truth, field)))
            assert error.max() <= tolerance < started.max(), (field, error)
        assert (tmp_path / name / "loss.png").stat().st_size > 0
        assert run_cli("render", out, "-o", tmp_path / f"{name}.fit.png") == 0  # a complete scene file


@pytest.mark.parametrize("args, message", [
    (["--free", "spheres[0].albedo"], "spheres[0].albedo: must be a number or a list of numbers"),
    (["--free", "lights[3].color"], "lights[3].color: no light 3"),
    (["--free", "lights[0].color", "--set", "camera.resolution=[16, 16]"], "is 8 x 8 pixels, the scene renders 16 x 16"),
])
def test_fit_bad_input_exits_2_with_one_line(tmp_path, capsys, args, message):
    path = ROOT / "figures/scenes/fig02_stripes.toml"
    assert run_cli("render", path, "-o", tmp_path / "t.npz", "--set", "camera.resolution=[8, 8]") == 0
    capsys.readouterr()
    out = tmp_path / "fit.toml"
    code = run_cli("fit", tmp_path / "t.npz", "--scene", path, "--set", "camera.resolution=[8, 8]", *args,
                   "--steps", "2", "--out", out)
    error = capsys.readouterr().err.strip()
    assert code == 2 and message in error and len(error.splitlines()) == 1 and not out.exists()


def test_fit_missing_target_exits_2(tmp_path, capsys):
    code = run_cli("fit", tmp_path / "none.exr", "--scene", ROOT / "figures/scenes/fig02_stripes.toml",
                   "--free", "lights[0].color", "--out", tmp_path / "fit.toml")
    assert code == 2 and "none.exr: no such file" in capsys.readouterr().err
