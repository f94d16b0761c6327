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

from . import attribution, fused_limit
from .mitsuba import all_lights
from .many_spheres import clustered_field, deep_field, sphere_field
from .measure import describe, environment_relative, machine, time_call
from .mitsuba.render import load_direct, render_loaded
from .records import FLAG, LIST, NUMBER, OBJECT, TEXT, Field, Schema, check_writable, markdown_table, write_json
from .timing import timed
from .mitsuba.variant import available_variants, loaded_libllvm, use_variant

#: The project's root (where ``figures/`` lives).
ROOT = Path(__file__).resolve().parents[1]
#: Fig 1's scene file.
FIG1 = "figures/scenes/fig01_*.toml"
#: The throughput's scenes (the documented scene set), by name: Fig 1 (2 spheres, 2 lights), two spheres whose
#: shadows are seen (2 lights), 100 small spheres (2 lights), and a cluster of :data:`CLUSTER` spheres in 1% of
#: the image (:func:`validation.many_spheres.clustered_field`, built in code: :data:`GENERATED`).
SCENES = {"fig1": FIG1, "two_spheres": "validation/bench_scenes/two_spheres_shadows.toml",
          "many_spheres": "validation/bench_scenes/many_spheres.toml", "clustered": "clustered_field"}
#: The spheres of the clustered scene and of the clustered series (:func:`cluster_series`).
CLUSTER = 10_000
#: The scenes of :data:`SCENES` built in code, by name: the function of :mod:`validation.many_spheres` and its count.
GENERATED = {"clustered": (clustered_field, CLUSTER)}
#: The scenes the NumPy backend's rows run on (with shadows it takes minutes a render on the clustered scene).
NUMPY_SCENES = ("fig1", "two_spheres", "many_spheres")
#: :attr:`Renderer.needs` of the drjit backend's rows on the CPU (Dr.Jit's LLVM backend, :func:`drjit_devices`).
DRJIT = "drjit"
#: :attr:`Renderer.needs` of the drjit backend's rows on a CUDA device (where :func:`drjit_devices` finds one).
DRJIT_CUDA = "drjit cuda"
THROUGHPUT_RESOLUTION = 1024
RESOLUTIONS = (256, 512, 1024, 2048, 4096)
#: The sphere-count series: :func:`validation.many_spheres.sphere_field` (20% of the image covered, two lights),
#: shadows on, at :data:`THROUGHPUT_RESOLUTION`.
SPHERE_COUNTS = (10, 100, 1_000, 10_000, 20_000, 100_000, 1_000_000)
#: From this count on, the series' scenes hold their spheres as columns (:func:`reference.scene_from_arrays`).
TABLE_COUNT = 10_000
#: The NumPy backend's own sphere-count series (shadows off, as since issue 9): 1 to 1000 spheres.
NUMPY_SPHERE_COUNTS = (1, 10, 100, 1000)
#: The light-count series: Fig 1's spheres under :func:`lights_around` directional lights, shadows on, 16 x 16.
LIGHT_COUNTS = (1, 10, 100, 1000, 2000)
LIGHT_RESOLUTION = 16
#: The largest count each series row is measured at, by (renderer, variant, integrator), where its cost would
#: dominate the run: the NumPy backend with shadows takes about 10 s a render at 1000 spheres at 1024^2 on 2
#: cores (its shadows-off series, ``numpy_spheres``, goes to 1000), Mitsuba's ``load_dict`` about 15 s at
#: 100,000 spheres (its render is timed, its load is not, but is paid).
SERIES_CAPS = {("reference", "numpy float64", "report"): 100, ("mitsuba", "llvm_ad_rgb", "direct"): 20_000,
               ("reference", "drjit float32", "report"): 1_000_000}
#: The largest count of the drjit rows on the CPU, and the time its render must stay under (issue 33: 10^6
#: spheres at 1024^2 under 3 s), seconds.
MILLION, MILLION_SECONDS = 1_000_000, 3.0
#: The light-count series measures every renderer at every count (NumPy's 2000 lights at 16^2: seconds).
LIGHT_CAPS: dict = {}
#: Interleaved rounds of each point of the sphere- and light-count series.
SERIES_ROUNDS = 3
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
    Field("scaling", OBJECT, "the reference's series: {resolution, spheres, numpy_spheres, lights, settings, "
                             "render_command}, rows of SCALING"),
    Field("targets", LIST, "one TARGET row per target"),
))
#: One renderer at one point of the sphere- or light-count series (:func:`series_points`).
_SERIES_POINT = (
    Field("renderer", TEXT, "reference or mitsuba"), Field("variant", TEXT, "as in THROUGHPUT"),
    Field("integrator", TEXT, "report (ours, shadows on) or direct (Mitsuba's default, one light sample)"),
    Field("device", TEXT, "where it ran, as in THROUGHPUT"),
    Field("seconds", NUMBER, "median seconds of the interleaved rounds"),
    Field("seconds_spread", LIST, "[min, max] seconds over the rounds"),
    Field("kernel_seconds", NUMBER, "median over the rounds of the Dr.Jit kernels' execution seconds (Dr.Jit's "
                                    "kernel history; 0 for the NumPy backend): the rest of seconds is host work, "
                                    "reading the scene and building its arrays and culling grids"),
    Field("first_call_seconds", NUMBER, "seconds of the warm-up call"),
    Field("compile_seconds", NUMBER, "JIT compile seconds of the warm-up call (0 for the NumPy backend)"),
    Field("speedup_over_mitsuba_direct", NUMBER, "Mitsuba direct's seconds over this row's in the same round, "
                                                 "median over the rounds (null: Mitsuba not measured at this point)"),
    Field("speedup_over_mitsuba_direct_spread", LIST, "[min, max] of that ratio over the rounds"),
    Field("rounds", NUMBER, "interleaved rounds measured"),
)
_RATE = (Field("seconds", NUMBER, "median seconds of the calls after the warm-up"),
         Field("rays_per_second", NUMBER, "camera rays N M S^2 over seconds"),
         Field("first_call_seconds", NUMBER, "seconds of the warm-up call"))
#: One renderer's throughput on one scene (a :class:`Renderer` of :data:`RENDERERS`).
THROUGHPUT = Schema("one throughput row of raycast bench --json", (
    Field("scene", TEXT, "the scene's name in SCENES"),
    Field("renderer", TEXT, "reference, limit (validation.fused_limit: the smallest fused Dr.Jit kernel of the "
                            "same image), mitsuba or raycast render (the CLI, a subprocess)"),
    Field("variant", TEXT, "numpy float64 / float32 or drjit float64 / float32 (the reference's backends), "
                           "fused float64 / float32 (the limit), or the Mitsuba variant"),
    Field("device", TEXT, "where it ran: numpy, drjit llvm or drjit cuda (RenderResult.backend), or the Mitsuba "
                          "variant's llvm, cuda or scalar"),
    Field("integrator", TEXT, "what is rendered: report (ours, shadows on), report_no_shadows (ours, shadows "
                              "off: the cost of shadows), all_lights or direct (Mitsuba)"),
    Field("equal_work", FLAG, "whether the row renders the reference's image with the reference's rays"),
    Field("seconds", NUMBER, "median seconds of the interleaved rounds"),
    Field("seconds_spread", LIST, "[min, max] seconds over the rounds"),
    Field("round_seconds", LIST, "seconds in each round, in order (ratios are taken round by round)"),
    Field("kernel_seconds", NUMBER, "median over the rounds of the Dr.Jit kernels' execution seconds (Dr.Jit's "
                                    "kernel history; 0 where no Dr.Jit kernel runs): the kernel-only time beside "
                                    "seconds, the time of reference.render (what users get)"),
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
        Field("spheres", NUMBER, "sphere count (validation.many_spheres.sphere_field, shadows on)"),
        Field("covered_fraction", NUMBER, "share of pixels hit"), *_SERIES_POINT)),
    "clusters": Schema("one clustered-series row of raycast bench --json", (
        Field("field", TEXT, "spread, clustered or deep (CLUSTER_FIELDS)"), Field("spheres", NUMBER, "sphere count"),
        Field("covered_fraction", NUMBER, "share of pixels lit"),
        Field("renderer", TEXT, "reference"), Field("variant", TEXT, "as in THROUGHPUT"),
        Field("device", TEXT, "where it ran"), Field("seconds", NUMBER, "median seconds of the interleaved rounds"),
        Field("seconds_spread", LIST, "[min, max] seconds over the rounds"),
        Field("kernel_seconds", NUMBER, "median of the Dr.Jit kernels' execution seconds"),
        Field("first_call_seconds", NUMBER, "seconds of the warm-up call"),
        Field("compile_seconds", NUMBER, "JIT compile seconds of the warm-up call"),
        Field("rounds", NUMBER, "interleaved rounds measured"))),
    "million": Schema("one million-sphere row of raycast bench --json", (
        Field("spheres", NUMBER, "sphere count (a table: reference.scene_from_arrays)"),
        Field("resolution", NUMBER, "image side, pixels"), Field("variant", TEXT, "drjit float32"),
        Field("first_call_seconds", NUMBER, "seconds of the render in a fresh process (its compile included)"),
        Field("peak_memory_bytes", NUMBER, "peak resident set of that fresh process"))),
    "numpy_spheres": Schema("one NumPy sphere-count row of raycast bench --json", (
        Field("spheres", NUMBER, "sphere count (validation.many_spheres.sphere_field, shadows off)"),
        Field("covered_fraction", NUMBER, "share of pixels hit"), *_RATE)),
    "lights": Schema("one light-count row of raycast bench --json", (
        Field("lights", NUMBER, "light count (lights_around, on Fig 1's spheres, shadows on, 16 x 16)"),
        *_SERIES_POINT,
        Field("peak_memory_bytes", NUMBER, "peak resident set of a fresh process rendering the image"))),
    "settings": Schema("one settings row of raycast bench --json", (
        Field("numerics", TEXT, "report or stable"), Field("precision", TEXT, "float64 or float32"), *_RATE,
        Field("time_ratio", NUMBER, "seconds over those of report/float64"))),
    "render_command": Schema("one raycast render row of raycast bench --json", (
        Field("format", TEXT, "the output file's suffix: .png, .exr or .npz"),
        Field("resolution", NUMBER, "image side, pixels (Fig 1, shadows on)"),
        Field("backend", TEXT, "render.backend: numpy or drjit"),
        Field("post", TEXT, "the render.post step applied, a name of COMMAND_POSTS (blur, bloom), or empty for none"),
        Field("kernel_cache", TEXT, "the drjit backend's on-disk kernel cache (~/.drjit) at the start: empty "
                                    "(a fresh HOME) or warm (the same HOME, after one run); none for numpy"),
        Field("seconds", NUMBER, "wall seconds of the fresh process, interpreter start-up included"),
        Field("compile_seconds", NUMBER, "JIT compile seconds in it, from Dr.Jit's kernel history (0 for numpy)"),
        Field("kernels", NUMBER, "JIT kernels it launched"),
        Field("cache_hits", NUMBER, "of those, the ones found in Dr.Jit's kernel cache (in memory or on disk)"),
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
    Field("note", TEXT, "what bounds or explains the value, computed from the same run (empty: nothing to add)"),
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

where = [a.split("=", 1)[1] for a in sys.argv[2:] if a.startswith("--where=")]
scene = load_scene(sys.argv[1], [a for a in sys.argv[2:] if not a.startswith("--where=")])
before = high_water()
tracemalloc.start()
if where:
    from validation.bench import drjit_render
    drjit_render()(scene, ("image",), where=where[0])
else:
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
    """The scene file of :data:`SCENES` named ``name`` (not one of :data:`GENERATED`)."""
    return fig1_path() if name == "fig1" else ROOT / SCENES[name]


def throughput_scene(name: str):
    """The throughput's scene ``name``: its file (or :data:`GENERATED` function) at
    :data:`THROUGHPUT_RESOLUTION`, ``shadows = true``."""
    if name in GENERATED:
        field, count = GENERATED[name]
        scene = field(count, resolution=THROUGHPUT_RESOLUTION)
        return replace(scene, render=replace(scene.render, shadows=True))
    return with_resolution(load_scene(scene_path(name), ["render.shadows=true"]), THROUGHPUT_RESOLUTION)


def scene_label(name: str) -> str:
    """Where the throughput scene ``name`` comes from: its file relative to the project's root, or the call."""
    if name in GENERATED:
        field, count = GENERATED[name]
        return f"validation.many_spheres.{field.__name__}({count})"
    return str(scene_path(name).relative_to(ROOT))


def drjit_render():
    """The drjit backend's ``render(scene, outputs, where=)`` (:func:`reference.drjit_backend.render.render`);
    importing it chooses the libLLVM Dr.Jit loads."""
    from reference.drjit_backend.render import render

    return render


def drjit_devices() -> tuple[str, ...]:
    """The :attr:`Renderer.needs` of the drjit rows that run here: :data:`DRJIT` where Dr.Jit's LLVM backend
    renders (libLLVM new enough), :data:`DRJIT_CUDA` where it finds a CUDA device; a one-line notice on stderr
    for each that does not run, and for a CUDA device found."""
    try:
        drjit_render()
        from reference.drjit_backend.device import LLVM_MAJOR
    except (ImportError, SceneError) as error:
        print(f"raycast bench: the drjit backend not measured: {error}", file=sys.stderr)
        return ()
    import drjit as dr

    found = []
    version = dr.detail.llvm_version()
    if dr.has_backend(dr.JitBackend.LLVM) and version[0] >= LLVM_MAJOR:
        found.append(DRJIT)
    else:
        print(f"raycast bench: the drjit rows on llvm not measured: libLLVM {'.'.join(map(str, version))} is older "
              f"than {LLVM_MAJOR}", file=sys.stderr)
    if dr.has_backend(dr.JitBackend.CUDA):
        found.append(DRJIT_CUDA)
        print("raycast bench: a CUDA device was found: the drjit rows also run on cuda", file=sys.stderr)
    return tuple(found)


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


def _no_shadows(scene):
    return replace(scene, render=replace(scene.render, shadows=False))


def _reference(precision: str, backend: str = "numpy", where: str = "llvm", shadows: bool = True) -> Renderer:
    """The reference's row in ``precision`` with ``backend``; the drjit backend on ``where`` (llvm or cuda);
    ``shadows = False``: the same scene without shadows (integrator ``report_no_shadows``, the cost of shadows)."""

    def prepare(scene):
        case = replace(scene, render=replace(scene.render, precision=precision, backend=backend,
                                             shadows=scene.render.shadows and shadows))
        if backend != DRJIT:
            return (lambda: render(case, outputs=("image",), progress=False)), None
        call = drjit_render()
        return (lambda: call(case, ("image",), where=where)), DRJIT

    row = Renderer("reference", f"{backend} {precision}", "report", True, prepare, ours_rays,
                   scenes=tuple(SCENES) if backend == DRJIT else NUMPY_SCENES, precision=precision, output=_ours)
    if not shadows:
        row = replace(row, integrator="report_no_shadows", equal_work=False, scenes=("fig1", "two_spheres"),
                      count=lambda scene: ours_rays(_no_shadows(scene)))
    if backend == DRJIT and where == "cuda":
        row = replace(row, needs=DRJIT_CUDA)
    elif backend == DRJIT:
        row = replace(row, needs=DRJIT, cold_compile=lambda name: cold_compile_seconds(name, precision))
    return row


def _limit(precision: str, where: str = "llvm") -> Renderer:
    """The ``limit`` row: :mod:`validation.fused_limit`'s kernel of the same image, on Fig 1."""

    def prepare(scene):
        case = replace(scene, render=replace(scene.render, precision=precision))
        drjit_render()  # the libLLVM, as the backend's rows load it
        return (lambda: fused_limit.render_image(case, where)), DRJIT

    return Renderer("limit", f"fused {precision}", "report", True, prepare, ours_rays, scenes=("fig1", "two_spheres"),
                    needs=DRJIT if where == "llvm" else DRJIT_CUDA, precision=precision,
                    output=lambda image: (image, f"drjit {where}"))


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
        loaded = load_direct(scene, 1, False, 0, declaration=attribution.bench(integrator))
        return (lambda: render_loaded(loaded, 0)), variant

    device = next((d for d in ("cuda", "llvm") if variant.startswith(d)), "scalar")
    count = all_lights_rays if integrator == all_lights.NAME else direct_rays
    scenes = tuple(SCENES) if integrator == all_lights.NAME else ("fig1", "two_spheres")
    return Renderer("mitsuba", variant, integrator, integrator == all_lights.NAME, prepare, count, variant, scenes,
                    output=lambda image: (image, device))


def _command_line() -> Renderer:
    """``raycast render SCENE -o OUT.png`` in a fresh process: start-up, loading and PNG writing included."""

    def prepare(scene):
        n, m = scene.camera.resolution
        options = ["--set", f"camera.resolution=[{n}, {m}]", "--set", f"render.shadows={str(scene.render.shadows).lower()}"]
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])

        def call():  # each call's output in its own temporary folder, removed after it (nothing left behind)
            with tempfile.TemporaryDirectory(prefix="raycast-bench-") as folder:
                return subprocess.run([sys.executable, "-m", "raycast", "render", str(fig1_path()), "-o",
                                       str(Path(folder) / "out.png"), *options], env=env, check=True,
                                      capture_output=True)

        return call, None

    return Renderer("raycast render", "numpy float64", "report", True, prepare, ours_rays)


#: The drjit rows, on the CPU and where a CUDA device is found on it (each also measured by the GPU script).
DRJIT_RENDERERS = (*(row(precision, *args) for where in ("llvm", "cuda") for precision in ("float64", "float32")
                      for row, args in ((_reference, (DRJIT, where)), (_limit, (where,)))),
                   *(_reference("float32", DRJIT, where, shadows=False) for where in ("llvm", "cuda")))
#: The throughput table's rows, the first the reference every ratio is taken to.
RENDERERS = (
    _reference("float64"),
    _reference("float32"),
    *DRJIT_RENDERERS,
    _mitsuba("llvm_ad_rgb", all_lights.NAME),
    _mitsuba("llvm_ad_rgb", "direct"),
    _mitsuba("scalar_rgb", "direct"),
    _command_line(),
)


def _once(call, clock) -> tuple[float, float, int, float, object]:
    """``call()`` timed by ``clock`` (:class:`Renderer`): its seconds, JIT compile seconds, kernels found in
    Dr.Jit's kernel cache, the kernels' execution seconds, and its result. A Mitsuba variant is set first,
    untimed; Dr.Jit's clocks stop after ``dr.sync_thread()`` (:func:`timed`)."""
    if clock is None:
        start = time.perf_counter()
        result = call()
        return time.perf_counter() - start, 0.0, 0, 0.0, result
    if clock != DRJIT:
        use_variant(clock)
    result, timing = timed(clock, call)
    return timing.wall, timing.compile, timing.cache_hits, timing.execution, result


def interleaved_runs(calls: list, rounds: int) -> list[list[tuple[float, float]]]:
    """``rounds`` rounds calling each ``(call, clock)`` once in turn (A B A B ...): per call, its seconds
    and its Dr.Jit kernels' execution seconds (0 for NumPy), round by round."""
    runs = [[] for _ in calls]
    for _ in range(rounds):
        for k, (call, clock) in enumerate(calls):
            wall, _, _, execution, _ = _once(call, clock)
            runs[k].append((wall, execution))
    return runs


def interleaved(calls: list, rounds: int) -> list[list[float]]:
    """:func:`interleaved_runs`' seconds alone: per call, its seconds round by round."""
    return [[wall for wall, _ in runs] for runs in interleaved_runs(calls, rounds)]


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
    runs = interleaved_runs(calls, rounds)
    seconds = [[wall for wall, _ in run] for run in runs]
    counts = [r.count(scene) for r in usable]
    outputs = [r.output(result) for r, (*_, result) in zip(usable, warm)]
    warm = [timing for *timing, _ in warm]  # the images are in outputs
    mitsuba = next((k for k, r in enumerate(usable) if r.needs == "llvm_ad_rgb" and r.integrator == all_lights.NAME),
                   None)
    numpy_image = {r.precision: image for r, (image, _) in zip(usable, outputs) if r.variant.startswith("numpy ")
                   and r.renderer == "reference"}
    rows = []
    for k, (r, count, times, run) in enumerate(zip(usable, counts, seconds, runs)):
        first, compile_seconds, hits, _ = warm[k]
        image, device = outputs[k]
        speedup, speedup_spread = _median_and_spread([t / ours for ours, t in zip(seconds[0], times)])
        over_mitsuba, over_mitsuba_spread = _median_and_spread(
            [theirs / t for theirs, t in zip(seconds[mitsuba], times)] if mitsuba is not None else [])
        median = statistics.median(times)
        rows.append({
            "scene": name, "renderer": r.renderer, "variant": r.variant, "device": device,
            "integrator": r.integrator, "equal_work": r.equal_work,
            "seconds": median, "seconds_spread": [min(times), max(times)], "round_seconds": list(times),
            "kernel_seconds": statistics.median(execution for _, execution in run),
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


#: ``raycast render`` run by its own entry point in a fresh process; prints its exit code, peak memory and, with
#: ``render.backend=drjit``, the JIT kernels it launched, their compile seconds and how many the cache held.
_COMMAND_MEMORY = _HIGH_WATER + """
drjit = "render.backend=drjit" in sys.argv
if drjit:
    from reference.libllvm import prepare_libllvm
    prepare_libllvm()
    import drjit as dr
    dr.set_flag(dr.JitFlag.KernelHistory, True)
from raycast.cli import main
code = main(sys.argv[1:])
kernels = [k for k in dr.kernel_history() if "codegen_time" in k] if drjit else []
print(json.dumps({"code": code, "peak": high_water(), "kernels": len(kernels),
                  "compile": sum(k["codegen_time"] + k["backend_time"] for k in kernels) / 1000,
                  "cache_hits": sum(1 for k in kernels if k.get("cache_hit"))}))
"""
#: The output formats whose ``raycast render`` peak memory is measured (series ``render_command``).
COMMAND_FORMATS = (".png", ".exr", ".npz")
#: The post steps whose ``raycast render`` peak memory is measured at the largest resolution, by name: Fig 10's
#: blur and the default bloom (docs/scene.md), each the ``render.post`` of a ``--set``.
COMMAND_POSTS = {"blur": '{op = "blur", axis = "x", radius = 1}', "bloom": '{op = "bloom"}'}


def run_command(path: Path, suffix: str, size: int, overrides=(), home: str | None = None) -> dict:
    """``raycast render PATH -o OUT.suffix`` at ``size x size`` (``--set`` each of ``overrides``) in a fresh process:
    its wall seconds and what :data:`_COMMAND_MEMORY` prints. ``home``: the process's ``HOME`` (where Dr.Jit keeps
    its on-disk kernel cache, ``~/.drjit``).

    The command as users run it: parsing, loading, rendering, encoding and
    writing the file, the peak resident set measured by ``VmHWM`` as
    :func:`peak_memory` measures it.
    """
    with tempfile.TemporaryDirectory() as folder:
        argv = ["render", str(path), "-o", str(Path(folder) / f"out{suffix}"), "--set",
                f"camera.resolution=[{size}, {size}]", *(arg for o in overrides for arg in ("--set", o))]
        env = {**_environment(), **({"HOME": home} if home else {})}
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", _COMMAND_MEMORY, *argv], env=env, capture_output=True,
                              text=True, check=True)
        seconds = time.perf_counter() - start
    measured = json.loads(done.stdout.strip().splitlines()[-1])
    if measured["code"] != 0:
        raise RuntimeError(f"raycast {' '.join(argv)} exited {measured['code']}: {done.stderr.strip()}")
    return {**measured, "seconds": seconds}


def command_peak_memory(path: Path, suffix: str, size: int) -> int:
    """Peak resident set, in bytes, of ``raycast render PATH -o OUT.suffix`` at ``size x size`` in a fresh process
    (:func:`run_command`)."""
    return run_command(path, suffix, size)["peak"]


def _command_row(measured: dict, suffix: str, size: int, backend: str, cache: str, post: str = "") -> dict:
    return {"format": suffix, "resolution": size, "backend": backend, "kernel_cache": cache, "post": post,
            "seconds": measured["seconds"], "compile_seconds": measured["compile"], "kernels": measured["kernels"],
            "cache_hits": measured["cache_hits"], "peak_memory_bytes": measured["peak"]}


def command_series(path: Path, variants=(DRJIT,)) -> list[dict]:
    """``raycast render`` in fresh processes: to each of :data:`COMMAND_FORMATS` at the largest of
    :data:`RESOLUTIONS` with the NumPy backend and with the drjit backend, and to .png with each of
    :data:`COMMAND_POSTS` on both backends; and its first-call time at
    :data:`THROUGHPUT_RESOLUTION` to .png, shadows on, NumPy against drjit, the latter with an empty and with a
    warm on-disk kernel cache (two processes with one fresh ``HOME``)."""
    size = RESOLUTIONS[-1]
    rows = [_command_row(run_command(path, suffix, size), suffix, size, "numpy", "none") for suffix in COMMAND_FORMATS]
    if DRJIT in variants:  # the 1 GiB target in every format with the drjit backend too (its samples in chunks)
        rows += [_command_row(run_command(path, suffix, size, ["render.backend=drjit"]), suffix, size, "drjit", "warm")
                 for suffix in COMMAND_FORMATS if suffix != ".npz"]
    for name, step in COMMAND_POSTS.items():  # the 1 GiB target with every post step too
        for backend in ("numpy", DRJIT) if DRJIT in variants else ("numpy",):
            measured = run_command(path, ".png", size, [f"render.post=[{step}]", f"render.backend={backend}"])
            rows.append(_command_row(measured, ".png", size, backend, "warm" if backend == DRJIT else "none", name))
    shadows = "render.shadows=true"
    rows.append(_command_row(run_command(path, ".png", THROUGHPUT_RESOLUTION, [shadows]), ".png",
                             THROUGHPUT_RESOLUTION, "numpy", "none"))
    if DRJIT in variants:
        with tempfile.TemporaryDirectory() as home:
            for cache in ("empty", "warm"):
                measured = run_command(path, ".png", THROUGHPUT_RESOLUTION, [shadows, "render.backend=drjit"], home)
                rows.append(_command_row(measured, ".png", THROUGHPUT_RESOLUTION, "drjit", cache))
        rows.append(_command_row(run_command(path, ".npz", size, ["render.backend=drjit"]), ".npz", size, "drjit",
                                 "warm"))
    return rows


def command_targets(rows: list[dict]) -> list[dict]:
    """Each ``raycast render`` row's peak memory: under 1 GiB."""
    return [TARGET.check({"name": f"render_command_peak_memory_gib_{row['format'][1:]}_{row['resolution']}"
                                  + (f"_{row['post']}" if row.get("post") else "")
                                  + (f"_drjit_{row['kernel_cache']}" if row.get("backend") == DRJIT else ""),
                          "value": row["peak_memory_bytes"] / GIB, "target": 1.0, "comparison": "<=",
                          "status": "pass" if row["peak_memory_bytes"] <= GIB else "short", "note": ""})
            for row in rows]


def resolution_series(path: Path, scene) -> list[dict]:
    """Time and peak memory of the reference at each of :data:`RESOLUTIONS`."""
    rows = []
    for size in RESOLUTIONS:
        measured = time_reference(with_resolution(scene, size))
        memory = peak_memory(path, [f"camera.resolution=[{size}, {size}]"])
        rows.append({"resolution": size, **measured, "peak_memory_bytes": memory["peak"],
                     "memory_before_render_bytes": memory["before"], "array_peak_bytes": memory["arrays"]})
    return rows


#: The rows of the sphere- and light-count series: the NumPy backend, the drjit backend (float32 on the CPU, and on
#: cuda where found; float64 too for the lights, against the NumPy backend's float64) and Mitsuba's ``direct``.
SERIES_RENDERERS = (_reference("float64"), _reference("float32", DRJIT), _reference("float32", DRJIT, "cuda"),
                    _mitsuba("llvm_ad_rgb", "direct"))
LIGHT_RENDERERS = (_reference("float64"), _reference("float64", DRJIT), _reference("float32", DRJIT),
                   _reference("float32", DRJIT, "cuda"))


def _capped(renderers, variants, count: int, caps=SERIES_CAPS) -> list:
    """The renderers that run here and are measured at ``count`` (``caps``: :data:`SERIES_CAPS` or :data:`LIGHT_CAPS`)."""
    return [r for r in renderers if (r.needs is None or r.needs in variants)
            and count <= caps.get((r.renderer, r.variant, r.integrator), math.inf)]


def series_points(scene, renderers, rounds: int = SERIES_ROUNDS) -> list[dict]:
    """Each renderer on ``scene``, interleaved after one warm-up call each: median seconds and spread, and
    Mitsuba ``direct``'s time over each row's, round by round (where a ``direct`` row is among them)."""
    calls = [r.prepare(scene) for r in renderers]
    warm = [_once(call, clock) for call, clock in calls]
    runs = interleaved_runs(calls, rounds)
    seconds = [[wall for wall, _ in run] for run in runs]
    direct = next((k for k, r in enumerate(renderers) if r.integrator == "direct"), None)
    rows = []
    for r, (first, compile_seconds, _, _, result), times, run in zip(renderers, warm, seconds, runs):
        over, spread = _median_and_spread([theirs / t for theirs, t in zip(seconds[direct], times)]
                                          if direct is not None else [])
        rows.append({"renderer": r.renderer, "variant": r.variant, "integrator": r.integrator,
                     "device": r.output(result)[1], "seconds": statistics.median(times),
                     "seconds_spread": [min(times), max(times)],
                     "kernel_seconds": statistics.median(execution for _, execution in run),
                     "first_call_seconds": first,
                     "compile_seconds": compile_seconds, "speedup_over_mitsuba_direct": over,
                     "speedup_over_mitsuba_direct_spread": spread, "rounds": rounds})
    return rows


def sphere_series(variants=(), counts=SPHERE_COUNTS, rounds: int = SERIES_ROUNDS) -> list[dict]:
    """:data:`SERIES_RENDERERS` on ``counts`` small spheres at constant covered area
    (:func:`validation.many_spheres.sphere_field`), shadows on, 1024^2; each renderer up to its :data:`SERIES_CAPS`."""
    rows = []
    for count in counts:
        scene = sphere_field(count, resolution=THROUGHPUT_RESOLUTION, table=count >= TABLE_COUNT)
        scene = replace(scene, render=replace(scene.render, shadows=True))
        covered = float((render(scene, outputs=("sphere",), progress=False).sphere >= 0).mean()) \
            if count <= 1000 or DRJIT not in variants else float((drjit_render()(
                replace(scene, render=replace(scene.render, backend=DRJIT)), ("sphere",), where="llvm").sphere >= 0
            ).mean())
        rows += [{"spheres": count, "covered_fraction": covered, **row}
                 for row in series_points(scene, _capped(SERIES_RENDERERS, variants, count), rounds)]
    return rows


#: The fields of the clustered series, by name: :data:`CLUSTER` spheres spread over the image (the sphere-count
#: series' scene), packed into 1% of it, and spread over depths 5 to 100 (:mod:`validation.many_spheres`).
CLUSTER_FIELDS = {"spread": lambda count, **options: sphere_field(count, table=True, **options),
                  "clustered": clustered_field, "deep": deep_field}


def cluster_series(variants=(), count: int = CLUSTER, rounds: int = SERIES_ROUNDS) -> list[dict]:
    """The drjit rows of :data:`SERIES_RENDERERS` on each of :data:`CLUSTER_FIELDS` (shadows on, 1024^2), all
    fields interleaved in each round: where the uniform grids serve a cluster or a range of depths worse than
    the spread scene of the same count."""
    renderers = [r for r in _capped(SERIES_RENDERERS, variants, count) if r.needs in (DRJIT, DRJIT_CUDA)]
    scenes = {name: field(count, resolution=THROUGHPUT_RESOLUTION) for name, field in CLUSTER_FIELDS.items()}
    scenes = {name: replace(scene, render=replace(scene.render, shadows=True)) for name, scene in scenes.items()}
    points = [(name, r) for name in scenes for r in renderers]
    calls = [r.prepare(scenes[name]) for name, r in points]
    warm = [_once(call, clock) for call, clock in calls]
    runs = interleaved_runs(calls, rounds)
    rows = []
    for (name, r), (first, compile_seconds, _, _, result), run in zip(points, warm, runs):
        times = [wall for wall, _ in run]
        hit = float((result.image.max(axis=-1) > 0).mean()) if result is not None and result.image is not None else None
        rows.append({"field": name, "spheres": count, "covered_fraction": hit, "renderer": r.renderer,
                     "variant": r.variant, "device": r.output(result)[1], "seconds": statistics.median(times),
                     "seconds_spread": [min(times), max(times)],
                     "kernel_seconds": statistics.median(execution for _, execution in run),
                     "first_call_seconds": first, "compile_seconds": compile_seconds, "rounds": rounds})
    return rows


#: A fresh process rendering :data:`MILLION` spheres as columns at 1024^2 with the drjit backend in float32,
#: shadows on: prints its seconds and the peak resident set.
_MILLION_MEMORY = _HIGH_WATER + """
import time
from dataclasses import replace
import reference.drjit_backend  # noqa: F401  (chooses the libLLVM before Dr.Jit loads one)
from reference import render
from validation.many_spheres import sphere_field

scene = sphere_field(int(sys.argv[1]), resolution=int(sys.argv[2]), table=True)
scene = replace(scene, render=replace(scene.render, shadows=True, backend="drjit", precision="float32"))
start = time.perf_counter()
render(scene, outputs=("image",))
print(json.dumps({"seconds": time.perf_counter() - start, "peak": high_water()}))
"""


def million_series(variants=(DRJIT,)) -> list[dict]:
    """The peak resident set of a fresh process rendering :data:`MILLION` spheres (a table) at 1024^2 with the
    drjit backend, float32, shadows on, and the seconds of that first render (its compile included)."""
    if DRJIT not in variants:
        return []
    done = subprocess.run([sys.executable, "-c", _MILLION_MEMORY, str(MILLION), str(THROUGHPUT_RESOLUTION)],
                          env=_environment(), capture_output=True, text=True, check=True)
    measured = json.loads(done.stdout.strip().splitlines()[-1])
    return [{"spheres": MILLION, "resolution": THROUGHPUT_RESOLUTION, "variant": "drjit float32",
             "first_call_seconds": measured["seconds"], "peak_memory_bytes": measured["peak"]}]


def numpy_sphere_series() -> list[dict]:
    """The NumPy backend on :data:`NUMPY_SPHERE_COUNTS` small spheres at constant covered area, shadows off, 1024^2."""
    rows = []
    for count in NUMPY_SPHERE_COUNTS:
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


def light_scene(scene, count: int):
    """``scene``'s spheres under ``count`` :func:`lights_around`, shadows on, at :data:`LIGHT_RESOLUTION`."""
    return with_resolution(replace(scene, lights=lights_around(count), render=replace(scene.render, shadows=True)),
                           LIGHT_RESOLUTION)


def light_series(scene, variants=(), counts=LIGHT_COUNTS, rounds: int = SERIES_ROUNDS) -> list[dict]:
    """:data:`LIGHT_RENDERERS` on ``scene``'s spheres under ``counts`` directional lights (:func:`light_scene`),
    and each one's peak memory in a fresh process (:func:`scene_peak_memory`)."""
    rows = []
    for count in counts:
        case = light_scene(scene, count)
        usable = _capped(LIGHT_RENDERERS, variants, count, LIGHT_CAPS)
        for r, row in zip(usable, series_points(case, usable, rounds)):
            backend, precision = r.variant.split()
            where = row["device"].split()[-1]
            memory = scene_peak_memory(case, [f"render.backend={backend}", f"render.precision={precision}"],
                                       where if backend == DRJIT else None)
            rows.append({"lights": count, **row, "peak_memory_bytes": memory["peak"]})
    return rows


def scene_peak_memory(scene, overrides: list[str], where: str | None = None) -> dict:
    """:func:`peak_memory` of ``scene`` (written to a scene file first); the drjit backend on ``where``."""
    from raycast.fit import write_scene

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scene.toml"
        write_scene(path, scene)
        return peak_memory(path, [*overrides, *((f"--where={where}",) if where else ())])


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


#: The scenes of the limit row (validation.fused_limit unrolls every pair of spheres: few spheres only), of
#: Mitsuba's ``direct`` rows and of the shadows-off rows.
LIMIT_SCENES = ("fig1", "two_spheres")
#: The throughput targets: (name, scene, Mitsuba's variant and integrator, the reference's variant, required
#: speed-up): the NumPy backend on Fig 1; the drjit backend on every scene in each precision against
#: ``all_lights`` (3x, issue 22; it was 2x in issue 17) and on Fig 1 against ``direct``, Mitsuba's default (3x).
THROUGHPUT_TARGETS = (
    ("fig1_1024_equal_work_float64_over_llvm_ad_rgb_all_lights", "fig1", ("llvm_ad_rgb", all_lights.NAME),
     "numpy float64", 0.5),
    ("fig1_1024_equal_work_float32_over_llvm_ad_rgb_all_lights", "fig1", ("llvm_ad_rgb", all_lights.NAME),
     "numpy float32", 0.5),
    ("fig1_1024_reference_over_scalar_rgb_direct", "fig1", ("scalar_rgb", "direct"), "numpy float64", 2.0),
    *((f"{scene}_1024_drjit_{precision}_over_llvm_ad_rgb_all_lights", scene, ("llvm_ad_rgb", all_lights.NAME),
       f"drjit {precision}", 3.0) for scene in SCENES for precision in ("float64", "float32")),
    *((f"{scene}_1024_drjit_{precision}_over_llvm_ad_rgb_direct", scene, ("llvm_ad_rgb", "direct"),
       f"drjit {precision}", 3.0) for scene in LIMIT_SCENES for precision in ("float64", "float32")),
)
#: The drjit backend's time over the ``limit`` row's (validation.fused_limit), at most, by precision (issue 33:
#: 1.3 in float32), on each of :data:`LIMIT_SCENES`.
LIMIT_TARGET = {"float64": 1.5, "float32": 1.3}
#: The drjit backend's time with shadows over its time without, at most (issue 33), on each of :data:`LIMIT_SCENES`.
SHADOWS_TARGET = 1.3
#: 100,000 spheres' time over 1000's, at most (issue 33; 10 before), and the clustered scenes' over the spread
#: one's of the same count (:func:`cluster_series`), at most.
SPHERES_TARGET, CLUSTER_TARGET = 5.0, 2.0


def _series_seconds(rows, key: str, variant: str, field: str = "seconds") -> dict:
    """``{count: seconds}`` (or another ``field``) of the CPU rows of ``variant`` in a sphere- or light-count series."""
    return {row[key]: row[field] for row in rows if row["variant"] == variant and row["device"] != "drjit cuda"}


def targets(throughput_rows, resolution_rows, sphere_rows, light_rows=(), numpy_sphere_rows=(), cluster_rows=(),
            million_rows=()) -> list[dict]:
    """The targets (:data:`THROUGHPUT_TARGETS`, the limit, memory, sphere and light counts), each ``pass`` or ``short``.

    A throughput target's value is Mitsuba's seconds over the reference's in
    the same round, the median over the rounds, on the same image: the equal-work ones against
    ``all_lights``, the ``scalar_rgb`` one against ``direct`` (what a
    Mitsuba user runs there; Python's ``all_lights`` would be timed, not Mitsuba).
    The drjit rows on a CUDA device have no targets. A series target is
    skipped where its points were not measured.
    """
    cpu_rows = [row for row in throughput_rows if row["renderer"] != "raycast render" and row.get("device") != "drjit cuda"]
    seconds_of = {(row["scene"], row["variant"], row["integrator"]): row["round_seconds"] for row in cpu_rows}
    kernel_of = {(row["scene"], row["variant"], row["integrator"]): row.get("kernel_seconds") for row in cpu_rows}
    rows = []

    def target(name, value, goal, at_least, note=""):
        passed = value >= goal if at_least else value <= goal
        rows.append(TARGET.check({"name": name, "value": value, "target": goal,
                                  "comparison": ">=" if at_least else "<=", "status": "pass" if passed else "short",
                                  "note": note}))

    def ratios(theirs_key, ours_key):
        return [theirs / mine for theirs, mine in zip(seconds_of[theirs_key], seconds_of[ours_key])]

    def ratio(theirs_key, ours_key):
        return statistics.median(ratios(theirs_key, ours_key))

    for name, scene, mitsuba, ours, goal in THROUGHPUT_TARGETS:
        theirs_key, ours_key = (scene, *mitsuba), (scene, ours, "report")
        limit_key = (scene, ours.replace("drjit", "fused"), "report")
        if theirs_key in seconds_of and ours_key in seconds_of:
            note = ""
            if ours.startswith("drjit") and limit_key in seconds_of:  # what one fused kernel reaches, same rounds
                note = (f"the limit row reaches {ratio(theirs_key, limit_key):.3g}; the drjit backend takes "
                        f"{ratio(ours_key, limit_key):.3g} times its time")
            elif ours.startswith("drjit"):
                note = ("no limit row on this scene: the limit kernel unrolls every sphere, and with shadows "
                        "every pair of spheres, per light (validation/fused_limit.py)")
            target(name, ratio(theirs_key, ours_key), goal, True, note)
    for scene in LIMIT_SCENES:
        for precision in ("float64", "float32"):
            ours_key, limit_key = (scene, f"drjit {precision}", "report"), (scene, f"fused {precision}", "report")
            if ours_key in seconds_of and limit_key in seconds_of:
                spread = ratios(ours_key, limit_key)
                target(f"{scene}_1024_drjit_{precision}_time_over_limit", statistics.median(spread),
                       LIMIT_TARGET[precision], False, f"round by round from {min(spread):.3g} to {max(spread):.3g}"
                       + _kernel_note(kernel_of.get(ours_key), kernel_of.get(limit_key), seconds_of[ours_key],
                                      "the limit's"))
        on_key, off_key = (scene, "drjit float32", "report"), (scene, "drjit float32", "report_no_shadows")
        if on_key in seconds_of and off_key in seconds_of:
            spread = ratios(on_key, off_key)
            target(f"{scene}_1024_drjit_float32_shadows_on_over_off", statistics.median(spread), SHADOWS_TARGET, False,
                   f"round by round from {min(spread):.3g} to {max(spread):.3g}"
                   + _kernel_note(kernel_of.get(on_key), kernel_of.get(off_key), seconds_of[on_key], "shadows off's"))
    largest = resolution_rows[-1]
    target(f"peak_memory_gib_{largest['resolution']}", largest["peak_memory_bytes"] / GIB, 1.0, False)
    numpy_spheres = {row["spheres"]: row for row in numpy_sphere_rows}
    if {10, 1000} <= set(numpy_spheres):
        few, many = numpy_spheres[10], numpy_spheres[1000]
        target("time_1000_spheres_over_10", many["seconds"] / few["seconds"], 3.0, False,
               f"{many['seconds']:.3g} s against {few['seconds']:.3g} s, one timed render each; their first calls, "
               f"{many['first_call_seconds']:.3g} s and {few['first_call_seconds']:.3g} s, give "
               f"{many['first_call_seconds'] / few['first_call_seconds']:.3g} times")
    drjit_spheres = _series_seconds(sphere_rows, "spheres", "drjit float32")
    if {1000, 100_000} <= set(drjit_spheres):
        kernel = _series_seconds(sphere_rows, "spheres", "drjit float32", "kernel_seconds")
        host = drjit_spheres[100_000] - kernel[100_000]
        target("drjit_float32_time_100000_spheres_over_1000", drjit_spheres[100_000] / drjit_spheres[1000],
               SPHERES_TARGET, False, f"the kernels' execution grows {kernel[100_000] / kernel[1000]:.3g} times "
                      f"({kernel[1000]:.3g} s to {kernel[100_000]:.3g} s); of the {drjit_spheres[100_000]:.3g} s "
                      f"at 100,000 spheres, {host:.3g} s is host work that grows with the count (reading the "
                      "spheres from the scene, their footprints and culling grids)")
    if MILLION in drjit_spheres:
        kernel = _series_seconds(sphere_rows, "spheres", "drjit float32", "kernel_seconds")[MILLION]
        peak = next((row["peak_memory_bytes"] for row in million_rows), None)
        target(f"drjit_float32_{MILLION}_spheres_seconds", drjit_spheres[MILLION], MILLION_SECONDS, False,
               f"kernels {kernel:.3g} s, host work {drjit_spheres[MILLION] - kernel:.3g} s (the spheres' footprints "
               "and culling lists, built in NumPy on the host)"
               + (f"; peak resident set of a fresh process {peak / GIB:.3g} GiB" if peak is not None else ""))
    fields = {row["field"]: row for row in cluster_rows if row["variant"] == "drjit float32"
              and row["device"] != "drjit cuda"}
    for name in ("clustered", "deep"):
        if {name, "spread"} <= set(fields):
            mine, spread = fields[name], fields["spread"]
            target(f"drjit_float32_{name}_{mine['spheres']}_over_spread", mine["seconds"] / spread["seconds"],
                   CLUSTER_TARGET, False, f"kernels {mine['kernel_seconds']:.3g} s against the spread scene's "
                   f"{spread['kernel_seconds']:.3g} s ({mine['kernel_seconds'] / spread['kernel_seconds']:.3g} times); "
                   f"lit share {mine['covered_fraction']:.3g} against {spread['covered_fraction']:.3g}")
    at_20k = [row["speedup_over_mitsuba_direct"] for row in sphere_rows if row["spheres"] == 20_000
              and row["variant"] == "drjit float32" and row["device"] != "drjit cuda"
              and row["speedup_over_mitsuba_direct"] is not None]
    if at_20k:
        target("drjit_float32_20000_spheres_over_llvm_ad_rgb_direct", at_20k[0], 10.0, True)
    numpy_lights, drjit_lights = (_series_seconds(light_rows, "lights", v) for v in ("numpy float64", "drjit float64"))
    most = max(LIGHT_COUNTS)
    if most in numpy_lights and most in drjit_lights:
        target(f"drjit_float64_{most}_lights_time_over_numpy", drjit_lights[most] / numpy_lights[most], 10.0, False)
    memory = {row["lights"]: row["peak_memory_bytes"] for row in light_rows if row["variant"] == "drjit float64"
              and row["device"] != "drjit cuda"}
    if {1, most} <= set(memory):
        target(f"drjit_float64_peak_memory_{most}_lights_over_1", memory[most] / memory[1], 1.1, False)
    return rows


def _kernel_note(ours, theirs, round_seconds, whose: str) -> str:
    """What the kernels took beside a ratio's rows (Dr.Jit's kernel history, medians over the same rounds): the
    rest of a row's time is host work (the scene's arrays and culling grids, the outputs' copies)."""
    if not ours or not theirs:
        return ""
    host = statistics.median(round_seconds) - ours
    return (f"; kernels {ours:.3g} s against {whose} {theirs:.3g} s ({ours / theirs:.3g} times), host work "
            f"{host:.3g} s of this row's {statistics.median(round_seconds):.3g} s")


def main(args) -> int:
    """``raycast bench [--json FILE]``: measure, print the tables, optionally write JSON."""
    json_path = check_writable(args.json) if args.json else None
    path = fig1_path()
    scene = with_resolution(load_scene(path), THROUGHPUT_RESOLUTION)
    variants = available_variants(MITSUBA_VARIANTS, "raycast bench")
    runs_here = (*variants, *drjit_devices())
    info = machine()
    print(f"Machine: {describe(info)}")
    if DRJIT_CUDA in runs_here:
        print("A CUDA device was found: the drjit rows run on llvm (the CPU) and on cuda.")
    results = {"machine": info, "scenes": {name: scene_label(name) for name in SCENES},
               "resolution": THROUGHPUT_RESOLUTION, "shadows": True}
    stages = [("throughput", lambda: [row for name in SCENES
                                      for row in throughput(throughput_scene(name), runs_here, name=name)]),
              ("resolution", lambda: resolution_series(path, scene)), ("spheres", lambda: sphere_series(runs_here)),
              ("clusters", lambda: cluster_series(runs_here)), ("million", lambda: million_series(runs_here)),
              ("numpy_spheres", numpy_sphere_series),
              ("lights", lambda: light_series(scene, runs_here)), ("settings", lambda: settings_series(scene)),
              ("render_command", lambda: command_series(path, runs_here))]
    measured = {}
    for name, measure in tqdm(stages, desc="bench", unit="series", disable=not sys.stderr.isatty(), file=sys.stderr):
        measured[name] = measure()
    results["throughput"] = measured.pop("throughput")
    results["load_average_after"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    info["libllvm"] = environment_relative(loaded_libllvm())  # loaded by the first Mitsuba measurement
    results["scaling"] = {name: [SCALING[name].check(row) for row in rows] for name, rows in measured.items()}
    print_results(results)
    results["targets"] = targets(results["throughput"], results["scaling"]["resolution"],
                                 results["scaling"]["spheres"], results["scaling"]["lights"],
                                 results["scaling"]["numpy_spheres"], results["scaling"]["clusters"],
                                 results["scaling"]["million"]) \
        + command_targets(results["scaling"]["render_command"])
    _print("Targets", results["targets"], ["name", "value", "comparison", "target", "status", "note"])
    if json_path is not None:
        write_json(json_path, DOCUMENT.check(results))
    return 0


#: The columns printed of the sphere- and light-count series.
_SERIES_COLUMNS = ["renderer", "variant", "device", "integrator", "seconds", "seconds_spread", "first_call_seconds",
                   "speedup_over_mitsuba_direct", "speedup_over_mitsuba_direct_spread"]


def print_results(results: dict) -> None:
    """The tables of what was measured (the ``throughput`` rows and each ``scaling`` series present)."""
    if "throughput" in results:
        _print("Throughput at 1024 x 1024, 1 sample per pixel, shadows on (interleaved rounds, scene by scene)",
               results["throughput"], ["scene", "renderer", "variant", "device", "integrator", "equal_work",
                                       "seconds", "seconds_spread", "shadow_rays", "rays_per_second",
                                       "first_call_seconds", "compile_seconds", "cold_compile_seconds",
                                       "reference_speedup", "speedup_over_mitsuba", "speedup_over_mitsuba_spread",
                                       "max_abs_difference_to_mitsuba", "max_abs_difference_to_reference"])
    tables = {
        "resolution": ("Resolution (Fig 1)", ["resolution", "seconds", "rays_per_second", "peak_memory_bytes",
                                               "array_peak_bytes"]),
        "spheres": ("Sphere count at constant covered area (validation.many_spheres.sphere_field), shadows on, "
                    "1024 x 1024; NumPy up to 100 spheres, Mitsuba up to 20,000 (SERIES_CAPS)",
                    ["spheres", "covered_fraction", *_SERIES_COLUMNS]),
        "clusters": (f"{CLUSTER} spheres spread, in 1% of the image and over depths 5 to 100 (shadows on, "
                     "1024 x 1024, interleaved)", ["field", "covered_fraction", "variant", "device", "seconds",
                                                   "seconds_spread", "kernel_seconds", "first_call_seconds"]),
        "million": ("10^6 spheres as a table (reference.scene_from_arrays), 1024 x 1024, a fresh process",
                    ["spheres", "variant", "first_call_seconds", "peak_memory_bytes"]),
        "numpy_spheres": ("Sphere count, the NumPy backend, shadows off (1024 x 1024)",
                          ["spheres", "covered_fraction", "seconds", "rays_per_second"]),
        "lights": (f"Lights (Fig 1's spheres, lights_around, shadows on, {LIGHT_RESOLUTION} x {LIGHT_RESOLUTION})",
                   ["lights", *_SERIES_COLUMNS[:6], "peak_memory_bytes"]),
        "settings": ("Numerics and precision (Fig 1, 1024 x 1024)", ["numerics", "precision", "seconds", "time_ratio"]),
        "render_command": ("raycast render -o OUT (Fig 1), each a fresh process",
                           ["format", "resolution", "backend", "kernel_cache", "seconds", "compile_seconds", "kernels",
                            "cache_hits", "peak_memory_bytes"]),
    }
    for name, rows in results.get("scaling", {}).items():
        title, columns = tables[name]
        _print(title, rows, columns)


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

