"""The benchmark: the reference's throughput against Mitsuba in the same run, and how it scales.

``raycast bench [--json FILE]`` (``make bench``)

- Throughput on :data:`SCENES`, the report's Fig 1 and the many-spheres
  scene (100 small spheres), at 1024 x 1024, one sample per pixel, with
  ``shadows = true``, on **equal work and the same image**: the
  reference's ``render`` (what ``raycast render`` runs, start-up and file
  writing excluded) with the NumPy backend and with the drjit backend
  (``render.backend = "drjit"``, :mod:`reference.drjit_backend`), each in
  float64 and float32 with ``numerics = "report"``, against Mitsuba
  rendering that image with every light, shadow rays, no BSDF sampling and
  no jitter (:mod:`validation.all_lights` in ``llvm_ad_rgb``); beside them,
  on Fig 1, Mitsuba's own ``direct`` (one light per sample, a shadow ray and
  a BSDF ray) in ``llvm_ad_rgb`` and ``scalar_rgb``, what a Mitsuba user
  would run, and ``raycast render -o OUT.png`` as a subprocess, the path
  users take. The rows are :data:`RENDERERS`, each a :class:`Renderer`
  measured the same way (a row is added by adding one). Measurements are
  interleaved, scene by scene: after one warm-up call each (its time and
  its JIT compile time, from Dr.Jit's kernel history, reported apart; for
  the drjit backend also with an empty kernel cache, in a fresh process),
  :data:`REPEATS` rounds call every renderer once in turn; each row reports
  the median seconds (the time with the kernel cache warm) and their
  spread, its time over the reference's and Mitsuba ``all_lights``' time over
  its own, round by round (median and spread), and how far its image is from
  Mitsuba's and from the NumPy backend's (largest absolute difference); the
  machine's load is read before and after.
- Rays per second counts every ray traced (:class:`RayCount`): camera rays,
  and the shadow rays each side traces, counted on the image rendered.
- Scaling of the reference: resolution 256^2 to 4096^2 (time, and the peak
  resident memory of a render in a fresh process), sphere count 1 to 1000
  at constant covered area (:func:`validation.many_spheres.sphere_field`),
  lights 1 to 16, and the cost of ``numerics = "stable"`` and
  ``precision = "float32"``; and the peak resident memory of ``raycast
  render -o OUT`` itself, the command users run, to PNG, EXR and NPZ at 4096^2.
- Targets, each reported as ``pass`` or ``short``: the reference (float64,
  and float32) at least 0.5x Mitsuba's ``all_lights`` in ``llvm_ad_rgb`` on
  equal work on Fig 1, and at least 2x ``scalar_rgb``'s ``direct``; the drjit
  backend at least 2x ``all_lights`` on each scene, in each precision; peak memory under
  1 GiB at 4096^2, of the render and of ``raycast render`` to each format;
  1000 small spheres at most 3x the time of 10.

Scaling times are medians of repeats after a warm-up call (:mod:`validation.measure`).

``--json FILE`` writes one :data:`DOCUMENT`: its ``throughput`` rows are
:data:`THROUGHPUT` records, its ``targets`` :data:`TARGET` records, and its
``scaling`` series those of :data:`SCALING`. A target's ``value`` for the
throughput targets is Mitsuba's seconds over ours in the same round (our
speed-up), the median over the rounds.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reference.errors import SceneError
from reference import render
from reference.scene import Light
from reference.scenefile import load_scene

from . import all_lights
from .many_spheres import sphere_field
from .measure import describe, environment_relative, machine, time_call
from .mitsuba_render import load_direct, render_loaded
from .records import FLAG, LIST, NUMBER, OBJECT, TEXT, Field, Schema, check_writable, markdown_table, write_json
from .timing import timed
from .variant import available_variants, loaded_libllvm, use_variant

#: The project's root (where ``figures/`` lives).
ROOT = Path(__file__).resolve().parents[1]
#: Fig 1's scene file.
FIG1 = "figures/scenes/fig01_*.toml"
#: The throughput's scenes, by name: Fig 1 (2 spheres, 2 lights) and 100 small spheres (2 lights).
SCENES = {"fig1": FIG1, "many_spheres": "validation/bench_scenes/many_spheres.toml"}
#: :attr:`Renderer.needs` of the drjit backend's rows (runs where :func:`drjit_device` finds a device).
DRJIT = "drjit"
THROUGHPUT_RESOLUTION = 1024
RESOLUTIONS = (256, 512, 1024, 2048, 4096)
SPHERE_COUNTS = (1, 10, 100, 1000)
LIGHT_COUNTS = (1, 2, 4, 8, 16)
MITSUBA_VARIANTS = ("llvm_ad_rgb", "scalar_rgb")
GIB = 2**30
#: Calls timed after the warm-up (median): more than the studies' default, as the machine may be shared.
REPEATS = 7

#: The document of ``raycast bench --json``.
DOCUMENT = Schema("raycast bench --json", (
    Field("machine", OBJECT, "validation.measure.MACHINE"),
    Field("scenes", OBJECT, "the throughput's scene files by name (SCENES), relative to the project's root"),
    Field("resolution", NUMBER, "the throughput's image side, pixels"),
    Field("throughput", LIST, "one THROUGHPUT row per scene and renderer of RENDERERS that runs here"),
    Field("shadows", FLAG, "whether the throughput scene renders shadows (true: equal work with all_lights)"),
    Field("load_average_after", NUMBER, "the system's 1-minute load when the throughput rounds ended"),
    Field("scaling", OBJECT, "the reference's series: {resolution, spheres, lights, settings, render_command}, "
                             "rows of SCALING"),
    Field("targets", LIST, "one TARGET row per target"),
))
_RATE = (Field("seconds", NUMBER, "median seconds of the calls after the warm-up"),
         Field("rays_per_second", NUMBER, "camera rays N M S^2 over seconds"),
         Field("first_call_seconds", NUMBER, "seconds of the warm-up call"))
#: One renderer's throughput on one scene (a :class:`Renderer` of :data:`RENDERERS`).
THROUGHPUT = Schema("one throughput row of raycast bench --json", (
    Field("scene", TEXT, "the scene's name in SCENES"),
    Field("renderer", TEXT, "reference, mitsuba or raycast render (the CLI, a subprocess)"),
    Field("variant", TEXT, "numpy float64 / float32 or drjit float64 / float32 (the reference's backends), "
                           "or the Mitsuba variant"),
    Field("device", TEXT, "where it ran: numpy, drjit llvm or drjit cuda (RenderResult.backend), or the Mitsuba "
                          "variant's llvm, cuda or scalar"),
    Field("integrator", TEXT, "what is rendered: report (ours, shadows on), all_lights or direct (Mitsuba)"),
    Field("equal_work", FLAG, "whether the row renders the reference's image with the reference's rays"),
    Field("seconds", NUMBER, "median seconds of the interleaved rounds"),
    Field("seconds_spread", LIST, "[min, max] seconds over the rounds"),
    Field("round_seconds", LIST, "seconds in each round, in order (ratios are taken round by round)"),
    Field("camera_rays", NUMBER, "camera rays traced per render"),
    Field("shadow_rays", NUMBER, "shadow rays traced per render (RayCount)"),
    Field("other_rays", NUMBER, "other rays traced per render (direct's BSDF samples)"),
    Field("ray_count_rule", TEXT, "how the rays are counted"),
    Field("rays_per_second", NUMBER, "every ray traced (camera + shadow + other) over the median seconds"),
    Field("first_call_seconds", NUMBER, "seconds of the warm-up call"),
    Field("compile_seconds", NUMBER, "JIT compile seconds of the warm-up call, from Dr.Jit's kernel history "
                                     "(0 for the NumPy backend)"),
    Field("compile_cache_hits", NUMBER, "kernels of the warm-up call found in Dr.Jit's kernel cache (their "
                                        "compile is then near 0)"),
    Field("cold_compile_seconds", NUMBER, "the drjit backend's JIT compile seconds with an empty kernel cache (a "
                                          "fresh process, cold_compile_seconds()); null for the other rows"),
    Field("ratio_to_reference", NUMBER, "rays per second over the reference float64's"),
    Field("reference_speedup", NUMBER, "this row's seconds over the reference float64's in the same round, median "
          "over the rounds (the same image: above 1, the reference is faster)"),
    Field("reference_speedup_spread", LIST, "[min, max] of reference_speedup over the rounds"),
    Field("speedup_over_mitsuba", NUMBER, "Mitsuba all_lights' (llvm_ad_rgb) seconds over this row's in the same "
                                          "round, median over the rounds (above 1: this row is faster)"),
    Field("speedup_over_mitsuba_spread", LIST, "[min, max] of speedup_over_mitsuba over the rounds"),
    Field("max_abs_difference_to_mitsuba", NUMBER, "largest absolute difference of this row's image to Mitsuba "
                                                   "all_lights' (null: no image, or no Mitsuba row)"),
    Field("max_abs_difference_to_reference", NUMBER, "largest absolute difference of this row's image to the "
                                                     "NumPy backend's in its precision (null: no image)"),
    Field("rounds", NUMBER, "interleaved rounds measured"),
))
#: The rows of each of the reference's scaling series, by series name.
SCALING = {
    "resolution": Schema("one resolution row of raycast bench --json", (
        Field("resolution", NUMBER, "image side, pixels"), *_RATE,
        Field("peak_memory_bytes", NUMBER, "peak resident set of a fresh process rendering the image"),
        Field("memory_before_render_bytes", NUMBER, "the same, before the render"),
        Field("array_peak_bytes", NUMBER, "peak of the render's own allocations (tracemalloc)"))),
    "spheres": Schema("one sphere-count row of raycast bench --json", (
        Field("spheres", NUMBER, "sphere count"), Field("covered_fraction", NUMBER, "share of pixels hit"),
        *_RATE)),
    "lights": Schema("one light-count row of raycast bench --json", (Field("lights", NUMBER, "light count"), *_RATE)),
    "settings": Schema("one settings row of raycast bench --json", (
        Field("numerics", TEXT, "report or stable"), Field("precision", TEXT, "float64 or float32"), *_RATE,
        Field("time_ratio", NUMBER, "seconds over those of report/float64"))),
    "render_command": Schema("one output-format row of raycast bench --json", (
        Field("format", TEXT, "the output file's suffix: .png, .exr or .npz"),
        Field("resolution", NUMBER, "image side, pixels (Fig 1)"),
        Field("peak_memory_bytes", NUMBER, "peak resident set of a fresh process running raycast render -o OUT "
                                           "(its main(), as the console script): load, render, encode, write"))),
}
#: One performance target.
TARGET = Schema("one target row of raycast bench --json", (
    Field("name", TEXT, "the target's name"),
    Field("value", NUMBER, "the measured value"),
    Field("target", NUMBER, "the required value"),
    Field("comparison", TEXT, ">= or <=: how value must compare with target"),
    Field("status", TEXT, "pass or short"),
))

_HIGH_WATER = """
import json, sys

def high_water():
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmHWM:"))
"""
_PEAK_MEMORY = _HIGH_WATER + """
import tracemalloc
from reference import render
from reference.scenefile import load_scene

scene = load_scene(sys.argv[1], sys.argv[2:])
before = high_water()
tracemalloc.start()
render(scene, outputs=("image",), progress=False)
arrays = tracemalloc.get_traced_memory()[1]
print(json.dumps({"before": before, "peak": high_water(), "arrays": arrays}))
"""


def fig1_path() -> Path:
    """Fig 1's scene file, ``figures/scenes/fig01_*.toml``."""
    found = sorted(ROOT.glob(FIG1))
    if not found:
        raise SceneError(str(ROOT / FIG1), "", "no Fig 1 scene file found")
    return found[0]


def scene_path(name: str) -> Path:
    """The scene file of :data:`SCENES` named ``name``."""
    return fig1_path() if name == "fig1" else ROOT / SCENES[name]


def throughput_scene(name: str):
    """The throughput's scene ``name``: its file at :data:`THROUGHPUT_RESOLUTION`, ``shadows = true``."""
    return with_resolution(load_scene(scene_path(name), ["render.shadows=true"]), THROUGHPUT_RESOLUTION)


def drjit_device() -> str | None:
    """The Dr.Jit device the drjit backend runs on here (:func:`reference.drjit_backend.device.device`), or ``None``
    with a one-line notice on stderr where it cannot run (Dr.Jit missing, or its libLLVM too old)."""
    try:
        from reference.drjit_backend import device as drjit_device

        return drjit_device.device()[0]
    except (ImportError, SceneError) as error:
        print(f"raycast bench: the drjit backend not measured: {error}", file=sys.stderr)
        return None


def with_resolution(scene, n: int, m: int | None = None):
    """``scene`` rendered at ``n x m`` pixels (``m = n`` if not given)."""
    return replace(scene, camera=replace(scene.camera, resolution=(n, n if m is None else m)))


def rays(scene) -> int:
    """Camera rays of one render: ``N M S^2``."""
    n, m = scene.camera.resolution
    return n * m * scene.render.samples**2


def time_reference(scene) -> dict:
    """Seconds and rays per second of the reference rendering ``scene``'s image."""
    timing, _ = time_call(lambda: render(scene, outputs=("image",), progress=False), repeats=REPEATS)
    return {"seconds": timing.seconds, "rays_per_second": rays(scene) / timing.seconds,
            "first_call_seconds": timing.first}


@dataclass(frozen=True)
class RayCount:
    """Rays one render traces: ``camera``, ``shadow`` and ``other`` (BSDF samples), and the rule counted by."""

    camera: int
    shadow: int
    other: int
    rule: str

    @property
    def total(self) -> int:
        return self.camera + self.shadow + self.other


def lit_sides(scene) -> tuple[int, int]:
    """Hits of ``scene``'s camera rays, and the (hit, light) pairs with ``n.l > 0``, counted on our render.

    The pairs are the points :func:`reference.numpy_backend.shadows.lit` sends a shadow
    segment from (with ``n.l <= 0`` a sphere's own body blocks the light).
    """
    from reference.camera import world_from_camera_rotation

    from .rays import primary_rays, toward_light_rows

    ours = render(scene, outputs=("z", "sphere", "normal"), progress=False)
    hit = ours.sphere >= 0
    rays = primary_rays(scene)
    rotation = world_from_camera_rotation(scene.camera.yaw, scene.camera.pitch, scene.camera.roll)
    normal = ours.normal[hit] @ rotation.T
    point = rays.origin + (ours.z[hit] * rays.length[hit])[:, None] * rays.direction[hit]
    pairs = 0
    for light in scene.lights:
        w_light, _ = toward_light_rows(light, point)
        pairs += int(np.count_nonzero(np.einsum("ij,ij->i", normal, w_light) > 0))
    return int(np.count_nonzero(hit)), pairs


def ours_rays(scene) -> RayCount:
    """The reference: ``N M S^2`` camera rays; with shadows, one segment per hit and light with ``n.l > 0``."""
    if scene.render.samples != 1:
        raise ValueError("the benchmark counts rays at one sample per pixel")
    hits, pairs = lit_sides(scene)
    shadow = pairs if scene.render.shadows else 0
    return RayCount(rays(scene), shadow, 0, "camera N M; shadow: hits x lights with n.l > 0 (numpy_backend.shadows.lit)")


def all_lights_rays(scene) -> RayCount:
    """Mitsuba's ``all_lights``: one camera ray per pixel, one ``ray_test`` per hit and light."""
    hits, _ = lit_sides(scene)
    n, m = scene.camera.resolution
    return RayCount(n * m, hits * len(scene.lights), 0, "camera N M; shadow: hits x lights (all_lights.py)")


def direct_rays(scene) -> RayCount:
    """Mitsuba's ``direct`` at 1 spp: one camera ray, and per hit one emitter shadow ray and one BSDF ray."""
    hits, _ = lit_sides(scene)
    n, m = scene.camera.resolution
    return RayCount(n * m, hits, hits, "camera N M; per hit one emitter shadow ray and one BSDF-sampled ray")


@dataclass(frozen=True)
class Renderer:
    """One row of the throughput table, measured as every other row is.

    ``prepare(scene) -> (call, clock)``: loads what the renderer needs
    (untimed) and returns a call that renders ``scene``'s image once,
    returning only when it is done, and the clock it is timed by (:func:`_once`):
    ``None`` (the wall clock), a Mitsuba variant (set first, then timed by
    :func:`validation.timing.timed`), or :data:`DRJIT` (timed the same way,
    no variant). ``count(scene)`` gives the rays of one render. ``needs``: the
    Mitsuba variant it runs in, or :data:`DRJIT` (``None``: nothing). ``scenes``:
    the names of :data:`SCENES` it runs on. ``precision``: the reference's
    precision (its image is compared with the NumPy backend's in it).
    ``output(result) -> (image, device)``: the image the call returned
    (``None``: none to compare) and where it ran. ``cold_compile(name)``: its
    JIT compile seconds on that scene with an empty kernel cache (``None``:
    not measured).
    """

    renderer: str
    variant: str
    integrator: str
    equal_work: bool
    prepare: Callable
    count: Callable
    needs: str | None = None
    scenes: tuple[str, ...] = ("fig1",)
    precision: str | None = None
    output: Callable = lambda result: (None, "numpy")
    cold_compile: Callable = lambda name: None


def _ours(result) -> tuple:
    """A :class:`reference.RenderResult`'s image and the backend that ran."""
    return result.image, result.backend


def _reference(precision: str, backend: str = "numpy") -> Renderer:
    def prepare(scene):
        case = replace(scene, render=replace(scene.render, precision=precision, backend=backend))
        return (lambda: render(case, outputs=("image",), progress=False)), DRJIT if backend == DRJIT else None

    row = Renderer("reference", f"{backend} {precision}", "report", True, prepare, ours_rays, scenes=tuple(SCENES),
                   precision=precision, output=_ours)
    if backend == DRJIT:
        row = replace(row, needs=DRJIT, cold_compile=lambda name: cold_compile_seconds(name, precision))
    return row


#: A fresh process's first drjit render of a throughput scene: prints its compile seconds and cache hits.
_COLD_COMPILE = """
import json, sys
from dataclasses import replace
import reference.drjit_backend  # noqa: F401  (chooses the libLLVM before Dr.Jit loads one)
from reference import render
from validation.bench import throughput_scene
from validation.timing import timed

scene = throughput_scene(sys.argv[1])
scene = replace(scene, render=replace(scene.render, backend="drjit", precision=sys.argv[2]))
timing = timed("llvm", lambda: render(scene, outputs=("image",), progress=False))[1]
print(json.dumps({"compile": timing.compile, "cache_hits": timing.cache_hits}))
"""


def cold_compile_seconds(name: str, precision: str) -> float:
    """JIT compile seconds of the drjit backend's render of the throughput scene ``name`` with an empty kernel
    cache: a fresh process whose ``HOME`` (where Dr.Jit keeps its cache, ``~/.drjit``) is an empty folder."""
    with tempfile.TemporaryDirectory() as home:
        done = subprocess.run([sys.executable, "-c", _COLD_COMPILE, name, precision],
                              env={**_environment(), "HOME": home}, capture_output=True, text=True, check=True)
    measured = json.loads(done.stdout.strip().splitlines()[-1])
    if measured["cache_hits"]:
        raise RuntimeError(f"the kernel cache was not empty for {name} {precision}")
    return measured["compile"]


def _mitsuba(variant: str, integrator: str) -> Renderer:
    def prepare(scene):
        use_variant(variant)
        loaded = load_direct(scene, 1, False, 0, integrator={"type": integrator})
        return (lambda: render_loaded(loaded, 0)), variant

    device = next((d for d in ("cuda", "llvm") if variant.startswith(d)), "scalar")
    count = all_lights_rays if integrator == all_lights.NAME else direct_rays
    scenes = tuple(SCENES) if integrator == all_lights.NAME else ("fig1",)
    return Renderer("mitsuba", variant, integrator, integrator == all_lights.NAME, prepare, count, variant, scenes,
                    output=lambda image: (image, device))


def _command_line() -> Renderer:
    """``raycast render SCENE -o OUT.png`` in a fresh process: start-up, loading and PNG writing included."""

    def prepare(scene):
        folder = Path(tempfile.mkdtemp(prefix="raycast-bench-"))
        n, m = scene.camera.resolution
        command = [sys.executable, "-m", "raycast", "render", str(fig1_path()), "-o", str(folder / "out.png"),
                   "--set", f"camera.resolution=[{n}, {m}]", "--set", f"render.shadows={str(scene.render.shadows).lower()}"]
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
        return (lambda: subprocess.run(command, env=env, check=True, capture_output=True)), None

    return Renderer("raycast render", "numpy float64", "report", True, prepare, ours_rays)


#: The throughput table's rows, the first the reference every ratio is taken to.
RENDERERS = (
    _reference("float64"),
    _reference("float32"),
    _reference("float64", DRJIT),
    _reference("float32", DRJIT),
    _mitsuba("llvm_ad_rgb", all_lights.NAME),
    _mitsuba("llvm_ad_rgb", "direct"),
    _mitsuba("scalar_rgb", "direct"),
    _command_line(),
)


def _once(call, clock) -> tuple[float, float, int, object]:
    """``call()`` timed by ``clock`` (:class:`Renderer`): its seconds, JIT compile seconds, kernels found in
    Dr.Jit's kernel cache, and its result. A Mitsuba variant is set first, untimed; Dr.Jit's clocks stop
    after ``dr.sync_thread()`` (:func:`timed`)."""
    if clock is None:
        start = time.perf_counter()
        result = call()
        return time.perf_counter() - start, 0.0, 0, result
    if clock != DRJIT:
        use_variant(clock)
    result, timing = timed(clock, call)
    return timing.wall, timing.compile, timing.cache_hits, result


def interleaved(calls: list, rounds: int) -> list[list[float]]:
    """``rounds`` rounds calling each ``(call, clock)`` once in turn (A B A B ...): per call, its seconds."""
    seconds = [[] for _ in calls]
    for _ in range(rounds):
        for k, (call, clock) in enumerate(calls):
            seconds[k].append(_once(call, clock)[0])
    return seconds


def _median_and_spread(ratios: list[float]) -> tuple:
    return (statistics.median(ratios), [min(ratios), max(ratios)]) if ratios else (None, None)


def _largest_difference(image, other) -> float | None:
    return None if image is None or other is None else float(np.max(np.abs(image - other)))


def throughput(scene, variants, renderers=RENDERERS, rounds: int = REPEATS, name: str = "fig1") -> list[dict]:
    """Each renderer that runs here (what it needs in ``variants``) on the scene ``name`` of :data:`SCENES`
    (``scene``), interleaved after one warm-up call each; ratios to the first renderer (the reference
    float64) and of Mitsuba's ``all_lights``, round by round, and the images' largest differences."""
    usable = [r for r in renderers if name in r.scenes and (r.needs is None or r.needs in variants)]
    calls = [r.prepare(scene) for r in usable]
    warm = [_once(call, clock) for call, clock in calls]
    seconds = interleaved(calls, rounds)
    counts = [r.count(scene) for r in usable]
    outputs = [r.output(result) for r, (*_, result) in zip(usable, warm)]
    warm = [timing for *timing, _ in warm]  # the images are in outputs
    mitsuba = next((k for k, r in enumerate(usable) if r.needs == "llvm_ad_rgb" and r.integrator == all_lights.NAME),
                   None)
    numpy_image = {r.precision: image for r, (image, _) in zip(usable, outputs) if r.variant.startswith("numpy ")
                   and r.renderer == "reference"}
    rows = []
    for k, (r, count, times) in enumerate(zip(usable, counts, seconds)):
        first, compile_seconds, hits = warm[k]
        image, device = outputs[k]
        speedup, speedup_spread = _median_and_spread([t / ours for ours, t in zip(seconds[0], times)])
        over_mitsuba, over_mitsuba_spread = _median_and_spread(
            [theirs / t for theirs, t in zip(seconds[mitsuba], times)] if mitsuba is not None else [])
        median = statistics.median(times)
        rows.append({
            "scene": name, "renderer": r.renderer, "variant": r.variant, "device": device,
            "integrator": r.integrator, "equal_work": r.equal_work,
            "seconds": median, "seconds_spread": [min(times), max(times)], "round_seconds": list(times),
            "camera_rays": count.camera, "shadow_rays": count.shadow, "other_rays": count.other,
            "ray_count_rule": count.rule, "rays_per_second": count.total / median,
            "first_call_seconds": first, "compile_seconds": compile_seconds, "compile_cache_hits": hits,
            "cold_compile_seconds": r.cold_compile(name),
            "ratio_to_reference": (count.total / median) / (counts[0].total / statistics.median(seconds[0])),
            "reference_speedup": speedup, "reference_speedup_spread": speedup_spread,
            "speedup_over_mitsuba": over_mitsuba, "speedup_over_mitsuba_spread": over_mitsuba_spread,
            "max_abs_difference_to_mitsuba": (_largest_difference(image, outputs[mitsuba][0])
                                              if mitsuba is not None and r.precision else None),
            "max_abs_difference_to_reference": _largest_difference(image, numpy_image.get(r.precision or "float64")),
            "rounds": rounds})
    return [THROUGHPUT.check(row) for row in rows]


def peak_memory(path: Path, overrides: list[str]) -> dict:
    """Peak memory of a fresh process rendering the scene file's image, in bytes.

    ``peak``: the process's peak resident set (``VmHWM`` of ``/proc/self/status``:
    interpreter, libraries and arrays; unlike ``ru_maxrss`` it does not
    inherit the parent's peak across ``fork``/``exec``); ``before``: the same
    after importing and loading, before the render; ``arrays``: the peak of
    the render's own allocations as traced by ``tracemalloc`` (NumPy reports
    its arrays to it).
    """
    done = subprocess.run([sys.executable, "-c", _PEAK_MEMORY, str(path), *overrides], env=_environment(),
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def _environment() -> dict:
    """The environment of a measuring subprocess: this project first on its path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


#: ``raycast render`` run by its own entry point in a fresh process; prints its exit code and peak memory.
_COMMAND_MEMORY = _HIGH_WATER + """
from raycast.cli import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "peak": high_water()}))
"""
#: The output formats whose ``raycast render`` peak memory is measured (series ``render_command``).
COMMAND_FORMATS = (".png", ".exr", ".npz")


def command_peak_memory(path: Path, suffix: str, size: int) -> int:
    """Peak resident set, in bytes, of ``raycast render PATH -o OUT.suffix`` at ``size x size`` in a fresh process.

    The command as users run it: parsing, loading, rendering, encoding and
    writing the file, measured by ``VmHWM`` as :func:`peak_memory` is.
    """
    with tempfile.TemporaryDirectory() as folder:
        argv = ["render", str(path), "-o", str(Path(folder) / f"out{suffix}"), "--set",
                f"camera.resolution=[{size}, {size}]"]
        done = subprocess.run([sys.executable, "-c", _COMMAND_MEMORY, *argv], env=_environment(),
                              capture_output=True, text=True, check=True)
    measured = json.loads(done.stdout)
    if measured["code"] != 0:
        raise RuntimeError(f"raycast {' '.join(argv)} exited {measured['code']}: {done.stderr.strip()}")
    return measured["peak"]


def command_series(path: Path) -> list[dict]:
    """Peak memory of ``raycast render`` to each of :data:`COMMAND_FORMATS` at the largest of :data:`RESOLUTIONS`."""
    size = RESOLUTIONS[-1]
    return [{"format": suffix, "resolution": size, "peak_memory_bytes": command_peak_memory(path, suffix, size)}
            for suffix in COMMAND_FORMATS]


def command_targets(rows: list[dict]) -> list[dict]:
    """Each format's ``raycast render`` peak memory: under 1 GiB."""
    return [TARGET.check({"name": f"render_command_peak_memory_gib_{row['format'][1:]}_{row['resolution']}",
                          "value": row["peak_memory_bytes"] / GIB, "target": 1.0, "comparison": "<=",
                          "status": "pass" if row["peak_memory_bytes"] <= GIB else "short"}) for row in rows]


def resolution_series(path: Path, scene) -> list[dict]:
    """Time and peak memory of the reference at each of :data:`RESOLUTIONS`."""
    rows = []
    for size in RESOLUTIONS:
        measured = time_reference(with_resolution(scene, size))
        memory = peak_memory(path, [f"camera.resolution=[{size}, {size}]"])
        rows.append({"resolution": size, **measured, "peak_memory_bytes": memory["peak"],
                     "memory_before_render_bytes": memory["before"], "array_peak_bytes": memory["arrays"]})
    return rows


def sphere_series() -> list[dict]:
    """The reference on :data:`SPHERE_COUNTS` small spheres at constant covered area, 1024^2."""
    rows = []
    for count in SPHERE_COUNTS:
        scene = sphere_field(count, resolution=THROUGHPUT_RESOLUTION)
        covered = float((render(scene, outputs=("sphere",), progress=False).sphere >= 0).mean())
        rows.append({"spheres": count, "covered_fraction": covered, **time_reference(scene)})
    return rows


def lights_around(count: int) -> tuple[Light, ...]:
    """``count`` white directional lights spread evenly on a cone around the camera's back axis."""
    lights = []
    for k in range(count):
        angle = 2 * math.pi * k / count
        x, y, z = math.cos(angle), math.sin(angle), -1.0
        length = math.sqrt(x * x + y * y + z * z)
        lights.append(Light(direction=(x / length, y / length, z / length)))
    return tuple(lights)


def light_series(scene) -> list[dict]:
    """The reference on ``scene``'s spheres under 1 to 16 directional lights."""
    return [{"lights": count, **time_reference(replace(scene, lights=lights_around(count)))}
            for count in LIGHT_COUNTS]


def settings_series(scene) -> list[dict]:
    """The cost of ``numerics`` and ``precision``: each combination's time over report/float64's."""
    rows = []
    for numerics in ("report", "stable"):
        for precision in ("float64", "float32"):
            case = replace(scene, render=replace(scene.render, numerics=numerics, precision=precision))
            rows.append({"numerics": numerics, "precision": precision, **time_reference(case)})
    base = rows[0]["seconds"]
    for row in rows:
        row["time_ratio"] = row["seconds"] / base
    return rows


#: The throughput targets: (name, scene, Mitsuba's variant and integrator, the reference's variant, required
#: speed-up): the NumPy backend on Fig 1, and the drjit backend on every scene in each precision (2x, issue 17).
THROUGHPUT_TARGETS = (
    ("fig1_1024_equal_work_float64_over_llvm_ad_rgb_all_lights", "fig1", ("llvm_ad_rgb", all_lights.NAME),
     "numpy float64", 0.5),
    ("fig1_1024_equal_work_float32_over_llvm_ad_rgb_all_lights", "fig1", ("llvm_ad_rgb", all_lights.NAME),
     "numpy float32", 0.5),
    ("fig1_1024_reference_over_scalar_rgb_direct", "fig1", ("scalar_rgb", "direct"), "numpy float64", 2.0),
    *((f"{scene}_1024_drjit_{precision}_over_llvm_ad_rgb_all_lights", scene, ("llvm_ad_rgb", all_lights.NAME),
       f"drjit {precision}", 2.0) for scene in SCENES for precision in ("float64", "float32")),
)


def targets(throughput_rows, resolution_rows, sphere_rows) -> list[dict]:
    """The targets (:data:`THROUGHPUT_TARGETS`, memory, sphere count), each ``pass`` or ``short``.

    A throughput target's value is Mitsuba's seconds over the reference's in
    the same round, the median over the rounds, on the same image: the equal-work ones against
    ``all_lights``, the ``scalar_rgb`` one against ``direct`` (what a
    Mitsuba user runs there; Python's ``all_lights`` would be timed, not Mitsuba).
    """
    seconds_of = {(row["scene"], row["variant"], row["integrator"]): row["round_seconds"] for row in throughput_rows
                  if row["renderer"] != "raycast render"}
    rows = []

    def target(name, value, goal, at_least):
        passed = value >= goal if at_least else value <= goal
        rows.append(TARGET.check({"name": name, "value": value, "target": goal,
                                  "comparison": ">=" if at_least else "<=", "status": "pass" if passed else "short"}))

    for name, scene, mitsuba, ours, goal in THROUGHPUT_TARGETS:
        theirs_key, ours_key = (scene, *mitsuba), (scene, ours, "report")
        if theirs_key in seconds_of and ours_key in seconds_of:
            ratios = [theirs / mine for theirs, mine in zip(seconds_of[theirs_key], seconds_of[ours_key])]
            target(name, statistics.median(ratios), goal, True)
    largest = resolution_rows[-1]
    target(f"peak_memory_gib_{largest['resolution']}", largest["peak_memory_bytes"] / GIB, 1.0, False)
    seconds = {row["spheres"]: row["seconds"] for row in sphere_rows}
    target("time_1000_spheres_over_10", seconds[1000] / seconds[10], 3.0, False)
    return rows


def main(args) -> int:
    """``raycast bench [--json FILE]``: measure, print the tables, optionally write JSON."""
    json_path = check_writable(args.json) if args.json else None
    path = fig1_path()
    scene = with_resolution(load_scene(path), THROUGHPUT_RESOLUTION)
    variants = available_variants(MITSUBA_VARIANTS, "raycast bench")
    runs_here = (*variants, *((DRJIT,) if drjit_device() is not None else ()))
    info = machine()
    print(f"Machine: {describe(info)}")
    results = {"machine": info, "scenes": {name: str(scene_path(name).relative_to(ROOT)) for name in SCENES},
               "resolution": THROUGHPUT_RESOLUTION, "shadows": True}
    stages = [("throughput", lambda: [row for name in SCENES
                                      for row in throughput(throughput_scene(name), runs_here, name=name)]),
              ("resolution", lambda: resolution_series(path, scene)), ("spheres", sphere_series),
              ("lights", lambda: light_series(scene)), ("settings", lambda: settings_series(scene)),
              ("render_command", lambda: command_series(path))]
    measured = {}
    for name, measure in tqdm(stages, desc="bench", unit="series", disable=not sys.stderr.isatty(), file=sys.stderr):
        measured[name] = measure()
    results["throughput"] = measured.pop("throughput")
    results["load_average_after"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    info["libllvm"] = environment_relative(loaded_libllvm())  # loaded by the first Mitsuba measurement
    results["scaling"] = {name: [SCALING[name].check(row) for row in rows] for name, rows in measured.items()}
    _print("Throughput at 1024 x 1024, 1 sample per pixel, shadows on (interleaved rounds, scene by scene)",
           results["throughput"], ["scene", "renderer", "variant", "device", "integrator", "equal_work", "seconds",
                                   "seconds_spread", "shadow_rays", "rays_per_second", "first_call_seconds",
                                   "compile_seconds", "cold_compile_seconds", "reference_speedup", "speedup_over_mitsuba",
                                   "speedup_over_mitsuba_spread", "max_abs_difference_to_mitsuba",
                                   "max_abs_difference_to_reference"])
    _print("Resolution (Fig 1)", results["scaling"]["resolution"],
           ["resolution", "seconds", "rays_per_second", "peak_memory_bytes", "array_peak_bytes"])
    _print("Sphere count at constant covered area (1024 x 1024)", results["scaling"]["spheres"],
           ["spheres", "covered_fraction", "seconds", "rays_per_second"])
    _print("Lights (Fig 1's spheres, 1024 x 1024)", results["scaling"]["lights"],
           ["lights", "seconds", "rays_per_second"])
    _print("Numerics and precision (Fig 1, 1024 x 1024)", results["scaling"]["settings"],
           ["numerics", "precision", "seconds", "time_ratio"])
    _print("raycast render -o OUT (Fig 1)", results["scaling"]["render_command"],
           ["format", "resolution", "peak_memory_bytes"])
    results["targets"] = targets(results["throughput"], results["scaling"]["resolution"],
                                 results["scaling"]["spheres"]) + command_targets(results["scaling"]["render_command"])
    _print("Targets", results["targets"], ["name", "value", "comparison", "target", "status"])
    if json_path is not None:
        write_json(json_path, DOCUMENT.check(results))
    return 0


def _print(title: str, rows: list[dict], columns: list[str]) -> None:
    def value(row, column):
        v = row.get(column)
        if column.endswith("_bytes"):
            return f"{v / 2**20:.0f} MiB"
        if column == "rays_per_second":
            return f"{v / 1e6:.2f} M"
        if isinstance(v, list):
            return "–".join(f"{x:.3g}" for x in v)
        if isinstance(v, float):
            return f"{v:.4g}"
        return v

    header = [c.replace("_bytes", "").replace("rays_per_second", "rays/s") for c in columns]
    print(f"\n{title}\n" + markdown_table(header, [[value(r, c) for c in columns] for r in rows]))

