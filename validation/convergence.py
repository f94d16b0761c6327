"""Error against run time: the reference's stratified pixel average and Mitsuba's ``direct``.

``raycast convergence SCENE... [--resolution R] [--report DIR] [--json FILE]``

Every method renders the same scene at the same resolution and is compared
with one ground truth, the pixel-area average of the scene: the reference at
``samples = S`` (an ``S x S`` stratified grid per pixel) in float64, with
``S`` = :data:`GROUND_TRUTH_SAMPLES`. That it has converged is shown, not
assumed: the RMSE between ``S`` and ``2S`` (``s_vs_2s_rmse``) is reported and
must lie below every error plotted.

The methods: the reference at samples 1, 2, 4, 8, 16, 32 in float64 and
float32 (``S^2`` points per pixel, deterministic), and Mitsuba's ``direct``
integrator in ``llvm_ad_rgb`` and ``scalar_rgb`` at 1 to 1024 samples per
pixel, jittered in the strata of its ``stratified`` sampler (Monte Carlo: error
~ 1/sqrt(spp), or faster where stratification helps). Every scene is rendered
with ``render.shadows = true`` (:data:`STUDY_OVERRIDES`), as Mitsuba traces
shadow rays and the two must converge to the same image. Each point's
time is the median of repeats after a warm-up call (:mod:`validation.measure`),
with the LLVM JIT compile time of the first call reported on its own;
scene loading is not timed. Errors are those of :mod:`validation.metrics`.

``--json FILE`` writes one :data:`DOCUMENT`, its ``scenes`` each a
:data:`SCENE`, their ``points`` each a :data:`POINT`.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reference.errors import SceneError
from reference.post import apply_steps, flip
from reference import render
from reference.scene import MAX_SAMPLES
from reference.scenefile import load_scene

from .measure import describe, machine, time_call
from .metrics import RELATIVE_MSE_EPSILON, errors
from .mitsuba_render import mitsuba_renderer
from .records import (FLAG, LIST, NUMBER, OBJECT, TEXT, Field, Schema, check_writable, markdown_table, write_json,
                      write_text)
from .variant import available_variants, loaded_libllvm

#: ``S`` of the ground truth: ``S x S`` stratified points per pixel, float64.
GROUND_TRUTH_SAMPLES = 64
#: The reference's ``samples`` settings studied (``S x S`` points per pixel).
REFERENCE_SAMPLES = (1, 2, 4, 8, 16, 32)
REFERENCE_PRECISIONS = ("float64", "float32")
#: Mitsuba's samples per pixel studied.
MITSUBA_SPP = (1, 4, 16, 64, 256, 1024)
MITSUBA_VARIANTS = ("llvm_ad_rgb", "scalar_rgb")
#: Longer side of the study's image, in pixels (see the report for why it is small).
DEFAULT_RESOLUTION = 64
#: Overrides applied to every scene of the study: Mitsuba traces shadow rays, so the
#: reference must too for both to converge to the same image.
STUDY_OVERRIDES = ("render.shadows=true",)


#: The document of ``raycast convergence --json``.
DOCUMENT = Schema("raycast convergence --json", (
    Field("machine", OBJECT, "validation.measure.MACHINE"),
    Field("resolution", NUMBER, "the study's longer image side, pixels"),
    Field("ground_truth_samples", NUMBER, "S of the ground truth"),
    Field("relmse_epsilon", NUMBER, "epsilon of the relative MSE"),
    Field("scenes", LIST, "one SCENE per scene file"),
))
#: One scene of :data:`DOCUMENT`.
SCENE = Schema("one scene of raycast convergence --json", (
    Field("scene", TEXT, "the scene file"),
    Field("resolution", LIST, "[N, M] pixels rendered"),
    Field("overrides", LIST, "the --set overrides applied (render.shadows=true first)"),
    Field("ground_truth_samples", NUMBER, "S of the ground truth"),
    Field("s_vs_2s_rmse", NUMBER, "RMSE between the ground truth at S and at 2S"),
    Field("smallest_rmse_plotted", NUMBER, "the smallest RMSE of any point"),
    Field("ground_truth_converged", FLAG, "s_vs_2s_rmse below smallest_rmse_plotted"),
    Field("points", LIST, "one POINT per method and sample count"),
))
#: One point (method, precision or variant, sample count) of a :data:`SCENE`.
POINT = Schema("one point of raycast convergence --json", (
    Field("method", TEXT, "reference or mitsuba"),
    Field("precision_or_variant", TEXT, "float64 or float32 (reference), llvm_ad_rgb or scalar_rgb (mitsuba)"),
    Field("samples", NUMBER, "the reference's S, or Mitsuba's spp"),
    Field("samples_per_pixel", NUMBER, "S^2, or spp"),
    Field("seconds", NUMBER, "median seconds of the calls after the warm-up"),
    Field("compile_seconds", NUMBER, "JIT compile seconds of the first call"),
    Field("first_call_seconds", NUMBER, "seconds of the warm-up call"),
    Field("repeats", NUMBER, "calls the median is over"),
    Field("rmse", NUMBER, "RMSE against the ground truth (validation.metrics)"),
    Field("relmse", NUMBER, "relative MSE against the ground truth"),
    Field("max_error", NUMBER, "largest absolute error"),
    Field("flip", NUMBER, "mean LDR-FLIP"),
    Field("delta_e2000", NUMBER, "mean CIEDE2000"),
))


def at_resolution(scene, size: int):
    """The scene with its camera resolution scaled so that the longer side is ``size`` pixels."""
    n, m = scene.camera.resolution
    scale = size / max(n, m)
    resolution = (max(1, round(n * scale)), max(1, round(m * scale)))
    return replace(scene, camera=replace(scene.camera, resolution=resolution))


def pixel_average(scene, samples: int) -> np.ndarray:
    """The reference's float64 image at ``samples = S``, for any ``S`` (also above the scene file's limit).

    ``S`` above :data:`~reference.scenefile.MAX_SAMPLES` is rendered at ``k``
    times the resolution with ``S/k`` samples and averaged over ``k x k``
    blocks: pixel ``i``'s points ``((i + (s + 0.5)/S)/N - 0.5) W`` are exactly
    those of the ``k`` finer pixels ``k i .. k i + k - 1`` at ``S/k`` samples
    each, so the result is the same ``S x S`` average (up to the order of the
    sums). ``post`` steps are applied after the average.
    """
    factor = math.ceil(samples / MAX_SAMPLES)
    if samples % factor:
        raise ValueError(f"samples = {samples} above {MAX_SAMPLES} must be a multiple of {factor}")
    n, m = scene.camera.resolution
    settings = replace(scene.render, samples=samples // factor, precision="float64", post=())
    fine = replace(scene, render=settings, camera=replace(scene.camera, resolution=(n * factor, m * factor)))
    image = render(fine, outputs=("image",), progress=False).image
    if factor > 1:
        image = image.reshape(n, factor, m, factor, 3).mean(axis=(1, 3))
    return flip(apply_steps(flip(image), scene.render.post)) if scene.render.post else image


def ground_truth(scene, samples: int = GROUND_TRUTH_SAMPLES) -> tuple[np.ndarray, float]:
    """The ground truth at ``S = samples`` and the RMSE between it and ``2S`` (its own error, bounded)."""
    truth = pixel_average(scene, samples)
    finer = pixel_average(scene, 2 * samples)
    return truth, float(np.sqrt(np.mean((truth - finer) ** 2)))


def reference_points(scene, truth: np.ndarray, progress=None) -> list[dict]:
    """Time and error of the reference at each of :data:`REFERENCE_SAMPLES` and :data:`REFERENCE_PRECISIONS`."""
    points = []
    for precision in REFERENCE_PRECISIONS:
        for samples in REFERENCE_SAMPLES:
            settings = replace(scene.render, samples=samples, precision=precision)
            case = replace(scene, render=settings)
            timing, image = time_call(lambda: render(case, outputs=("image",), progress=False).image)
            points.append(_point("reference", precision, samples, samples * samples, timing, image, truth))
            if progress is not None:
                progress.update()
    return points


def mitsuba_points(scene, truth: np.ndarray, variant: str, progress=None) -> list[dict]:
    """Time and error of Mitsuba's ``direct`` (jittered) at each of :data:`MITSUBA_SPP` in ``variant``."""
    render_spp = mitsuba_renderer(scene, variant)
    points = []
    for spp in MITSUBA_SPP:
        timing, image = time_call(lambda: render_spp(spp), variant=variant)
        points.append(_point("mitsuba", variant, spp, spp, timing, np.asarray(image), truth))
        if progress is not None:
            progress.update()
    return points


def _point(method, precision_or_variant, samples, samples_per_pixel, timing, image, truth) -> dict:
    return POINT.check({
        "method": method,
        "precision_or_variant": precision_or_variant,
        "samples": samples,
        "samples_per_pixel": samples_per_pixel,
        "seconds": timing.seconds,
        "compile_seconds": timing.compile_seconds,
        "first_call_seconds": timing.first,
        "repeats": timing.repeats,
        **errors(image, truth),
    })


def study(path: str, resolution: int = DEFAULT_RESOLUTION, variants=MITSUBA_VARIANTS, progress=None,
          overrides=STUDY_OVERRIDES) -> dict:
    """The whole study of one scene file: ground truth, its check, and every method's points."""
    scene = at_resolution(load_scene(path, list(overrides)), resolution)
    truth, check = ground_truth(scene)
    points = reference_points(scene, truth, progress)
    for variant in variants:
        points += mitsuba_points(scene, truth, variant, progress)
    plotted = min(p["rmse"] for p in points)
    return SCENE.check({
        "scene": str(path),
        "resolution": list(scene.camera.resolution),
        "overrides": list(overrides),
        "ground_truth_samples": GROUND_TRUTH_SAMPLES,
        "s_vs_2s_rmse": check,
        "smallest_rmse_plotted": plotted,
        "ground_truth_converged": bool(check < plotted),
        "points": points,
    })


def plot(result: dict, path: Path) -> None:
    """Log-log RMSE against seconds and against samples per pixel, per method, with 1/sqrt(spp) slopes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (by_time, by_samples) = plt.subplots(1, 2, figsize=(11, 4.2))
    for (method, kind), points in _series(result["points"]).items():
        label = f"{method} {kind}"
        marker = "o" if method == "reference" else "s"
        by_time.loglog([p["seconds"] for p in points], [p["rmse"] for p in points], marker=marker, label=label)
        by_samples.loglog([p["samples_per_pixel"] for p in points], [p["rmse"] for p in points], marker=marker,
                          label=label)
        if method == "mitsuba":
            last = points[-1]
            for axis, x_key in ((by_time, "seconds"), (by_samples, "samples_per_pixel")):
                xs = np.array([points[0][x_key], last[x_key]])
                axis.loglog(xs, last["rmse"] * np.sqrt(last[x_key] / xs), ":", color="grey", linewidth=1)
    for axis in (by_time, by_samples):
        axis.axhline(result["s_vs_2s_rmse"], color="black", linestyle="--", linewidth=0.8,
                     label=f"ground truth S={result['ground_truth_samples']} vs 2S")
        axis.set_ylabel("RMSE against ground truth")
        axis.grid(True, which="both", alpha=0.3)
    by_time.set_xlabel("seconds per image (median after warm-up)")
    by_samples.set_xlabel("samples per pixel")
    by_samples.legend(fontsize=7, title="dotted: 1/sqrt(spp)", title_fontsize=7)
    n, m = result["resolution"]
    figure.suptitle(f"{Path(result['scene']).name} at {n} x {m}", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def _series(points: list[dict]) -> dict:
    series = {}
    for point in points:
        series.setdefault((point["method"], point["precision_or_variant"]), []).append(point)
    return series


def markdown(results: dict) -> str:
    """The report: the machine, the settings, and per scene the check and a table of every point."""
    lines = [
        "# Error against run time", "",
        f"Machine: {describe(results['machine'])}.", "",
        f"Ground truth: the reference in float64 at samples = {GROUND_TRUTH_SAMPLES} "
        f"({GROUND_TRUTH_SAMPLES}^2 stratified points per pixel); `S vs 2S` is its RMSE against "
        f"samples = {2 * GROUND_TRUTH_SAMPLES}. Times: median of repeats after a warm-up call; `compile s` "
        "is the JIT compile time of the first call (Dr.Jit's kernel history; near 0 where Dr.Jit's kernel cache "
        "on disk already holds the kernel from an earlier run). Calls over 5 s are timed once. "
        "Scene loading is not timed. "
        f"relMSE = mean((x - y)^2 / (y^2 + {RELATIVE_MSE_EPSILON:g})); FLIP: mean LDR-FLIP (67 ppd) of the "
        "images clipped to [0, 1] (validation.perceptual, as in the shading validation).",
        f"Resolution: {results['resolution']} pixels on the longer side, so that the whole study "
        "(Mitsuba scalar_rgb at 1024 spp, with the report's specular BSDF in Python, included) stays "
        "within about ten minutes on this machine. Every scene is rendered with `render.shadows = true` "
        "(Mitsuba traces shadow rays; without them the two would converge to different images) and "
        "Mitsuba's `stratified` sampler, jittered.", "",
    ]
    for result in results["scenes"]:
        name = Path(result["scene"]).name
        verdict = "below" if result["ground_truth_converged"] else "NOT below"
        lines += [
            f"## {name}", "",
            f"![{name}]({Path(result['scene']).stem}.png)", "",
            f"S vs 2S RMSE {result['s_vs_2s_rmse']:.3g}: {verdict} the smallest error plotted "
            f"({result['smallest_rmse_plotted']:.3g}).", "",
        ]
        rows = [[p["method"], p["precision_or_variant"], p["samples"], p["samples_per_pixel"], p["seconds"],
                 p["compile_seconds"], p["rmse"], p["relmse"], p["max_error"], p["flip"]] for p in result["points"]]
        lines += [markdown_table(["method", "precision / variant", "samples", "spp", "seconds", "compile s", "RMSE",
                                  "relMSE", "max error", "FLIP"], rows), ""]
    return "\n".join(lines)


def main(args) -> int:
    """``raycast convergence SCENE... [--resolution R] [--report DIR] [--json FILE]``."""
    report = check_writable(args.report, folder=True) if args.report else None
    json_path = check_writable(args.json) if args.json else None
    resolution = DEFAULT_RESOLUTION if getattr(args, "resolution", None) is None else args.resolution
    if not 1 <= resolution <= 4096:
        raise SceneError("--resolution", "", f"must be 1..4096 pixels, got {resolution}")
    overrides = [*STUDY_OVERRIDES, *(getattr(args, "set", None) or [])]
    for path in args.scenes:
        load_scene(path, overrides)  # every scene checked before the long work starts
    variants = available_variants(MITSUBA_VARIANTS, "raycast convergence")
    total = len(args.scenes) * (len(REFERENCE_SAMPLES) * len(REFERENCE_PRECISIONS) + len(MITSUBA_SPP) * len(variants))
    results = {"machine": machine(), "resolution": resolution, "ground_truth_samples": GROUND_TRUTH_SAMPLES,
               "relmse_epsilon": RELATIVE_MSE_EPSILON, "scenes": []}
    with tqdm(total=total, desc="convergence", unit="point", disable=not sys.stderr.isatty(), file=sys.stderr) as bar:
        for path in args.scenes:
            results["scenes"].append(study(path, resolution, variants, bar, overrides))
    results["machine"]["libllvm"] = loaded_libllvm()  # loaded by the first Mitsuba measurement
    for result in results["scenes"]:
        print(f"{result['scene']}: S vs 2S RMSE {result['s_vs_2s_rmse']:.3g} "
              f"(smallest plotted {result['smallest_rmse_plotted']:.3g})")
        for p in result["points"]:
            print(f"  {p['method']:9s} {p['precision_or_variant']:11s} spp {p['samples_per_pixel']:5d} "
                  f"{p['seconds']:9.4f} s  RMSE {p['rmse']:.3g}  FLIP {p['flip']:.3g}")
    if report is not None:
        report.mkdir(parents=True, exist_ok=True)
        for result in results["scenes"]:
            plot(result, report / f"{Path(result['scene']).stem}.png")
        write_text(report / "convergence.md", markdown(results))
    if json_path is not None:
        write_json(json_path, DOCUMENT.check(results))
    return 0

