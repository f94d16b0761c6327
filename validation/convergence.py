"""Error against run time: the reference's stratified pixel average, on both backends, and Mitsuba's ``direct``.

``raycast convergence SCENE... [--resolution R] [--report DIR] [--json FILE]``

Every method renders the same scene at the same resolution and is compared
with one ground truth, the pixel-area average of the scene: the reference at
``samples = S`` (an ``S x S`` stratified grid per pixel) in float64, with
``S`` = :data:`GROUND_TRUTH_SAMPLES`. That it has converged is shown, not
assumed: the ground truth is rendered again with twice as many points per
pixel along each axis (``2S``), and the RMSE between the two
(``s_vs_2s_rmse``, "S vs 2S") is its own error, which must lie below every
error plotted.

The methods: the reference at samples 1, 2, 4, 8, 16, 32 in float64 and
float32 (``S^2`` points per pixel, deterministic), on the NumPy backend and,
where Dr.Jit is installed, on the drjit backend (``drjit float64``, ``drjit
float32``: the same image, another speed), and Mitsuba's ``direct``
integrator in ``llvm_ad_rgb`` and ``scalar_rgb`` at 1 to 1024 samples per
pixel, jittered in the strata of its ``stratified`` sampler (Monte Carlo: error
~ 1/sqrt(spp), or faster where stratification helps). Every scene is rendered
with ``render.shadows = true`` (:data:`STUDY_OVERRIDES`), as Mitsuba traces
shadow rays and the two must converge to the same image. Each point's
time is the median of repeats after a warm-up call (:mod:`validation.measure`),
with the LLVM JIT compile time of the first call reported on its own;
scene loading is not timed. Errors are those of :mod:`validation.metrics`.
:func:`equal_error` gives the time each method needs to reach a given error,
the report's table "time to equal error".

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

from reference.errors import SceneError, printable
from reference.output import atomic_path
from reference.post import apply_steps, flip
from reference import render
from reference.scene import MAX_SAMPLES
from reference.scenefile import load_scene

from .measure import describe, environment_relative, machine, time_call
from .metrics import RELATIVE_MSE_EPSILON, errors
from .mitsuba.render import mitsuba_renderer
from .records import (FLAG, LIST, NUMBER, OBJECT, TEXT, Field, Schema, check_writable, markdown_table, write_json,
                      write_text)
from .mitsuba.variant import available_variants, loaded_libllvm

#: ``S`` of the ground truth: ``S x S`` stratified points per pixel, float64.
GROUND_TRUTH_SAMPLES = 64
#: The reference's ``samples`` settings studied (``S x S`` points per pixel).
REFERENCE_SAMPLES = (1, 2, 4, 8, 16, 32)
REFERENCE_PRECISIONS = ("float64", "float32")
#: The reference's backends studied; ``drjit`` where Dr.Jit can be imported (:func:`available_backends`).
REFERENCE_BACKENDS = ("numpy", "drjit")
#: The errors of the time-to-error table, besides the smallest one every method reaches.
ERROR_TARGETS = (1e-2, 3e-3, 1e-3)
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
    Field("precision_or_variant", TEXT, "float64 or float32 (reference, NumPy backend), drjit float64 or drjit "
                                        "float32 (reference, drjit backend), llvm_ad_rgb or scalar_rgb (mitsuba)"),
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


def available_backends(backends=REFERENCE_BACKENDS) -> tuple[str, ...]:
    """Those of ``backends`` that run here: ``drjit`` only where Dr.Jit can be imported."""
    from importlib.util import find_spec

    return tuple(b for b in backends if b != "drjit" or find_spec("drjit") is not None)


def reference_points(scene, truth: np.ndarray, progress=None, backends=("numpy",)) -> list[dict]:
    """Time and error of the reference at each of :data:`REFERENCE_SAMPLES` and :data:`REFERENCE_PRECISIONS`,
    on each of ``backends`` (the drjit backend's points are labelled ``drjit float64``, ``drjit float32``)."""
    points = []
    for backend in backends:
        for precision in REFERENCE_PRECISIONS:
            label = precision if backend == "numpy" else f"{backend} {precision}"
            for samples in REFERENCE_SAMPLES:
                settings = replace(scene.render, samples=samples, precision=precision, backend=backend)
                case = replace(scene, render=settings)
                timing, image = time_call(lambda: render(case, outputs=("image",), progress=False).image,
                                          variant=None if backend == "numpy" else backend)
                points.append(_point("reference", label, samples, samples * samples, timing, image, truth))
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
          overrides=STUDY_OVERRIDES, backends=("numpy",)) -> dict:
    """The whole study of one scene file: ground truth, its check, and every method's points."""
    scene = at_resolution(load_scene(path, list(overrides)), resolution)
    truth, check = ground_truth(scene)
    points = reference_points(scene, truth, progress, backends)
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
        # float32 and float64 (and the two backends) make nearly the same image, so their curves coincide
        # against samples: each gets its own marker, size and dash, the larger hollow ones drawn first.
        style = _curve_style(method, kind)
        by_time.plot([p["seconds"] for p in points], [p["rmse"] for p in points], label=label, **style)
        by_samples.plot([p["samples_per_pixel"] for p in points], [p["rmse"] for p in points], label=label,
                        **style)
        if method == "mitsuba":
            last = points[-1]
            for axis, x_key in ((by_time, "seconds"), (by_samples, "samples_per_pixel")):
                xs = np.array([points[0][x_key], last[x_key]])
                axis.plot(xs, last["rmse"] * np.sqrt(last[x_key] / xs), ":", color="grey", linewidth=1)
    # a scene every method renders exactly (all black) has no error to put on a log scale: its axis is linear
    positive = any(p["rmse"] > 0 for p in result["points"]) or result["s_vs_2s_rmse"] > 0
    for axis in (by_time, by_samples):
        axis.set_xscale("log")
        axis.set_yscale("log" if positive else "linear")
        axis.axhline(result["s_vs_2s_rmse"], color="black", linestyle="--", linewidth=0.8,
                     label=f"ground truth's own error (S = {result['ground_truth_samples']} vs "
                           f"2S = {2 * result['ground_truth_samples']})")
        axis.set_ylabel("RMSE against ground truth")
        axis.grid(True, which="both", alpha=0.3)
    by_time.set_xlabel("seconds per image (median after warm-up)")
    by_samples.set_xlabel("samples per pixel")
    by_samples.legend(fontsize=7, title="dotted: 1/sqrt(spp)", title_fontsize=7)
    n, m = result["resolution"]
    figure.suptitle(f"{printable(Path(result['scene']).name)} at {n} x {m}", fontsize=10)
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=120, format="png")
    plt.close(figure)


#: Marker, size and line style per method: (method, precision or variant) -> matplotlib keywords.
_STYLES = {
    ("reference", "float64"): dict(marker="o", markersize=9, linestyle="-", markerfacecolor="none"),
    ("reference", "float32"): dict(marker="o", markersize=4, linestyle="--"),
    ("reference", "drjit float64"): dict(marker="D", markersize=7, linestyle="-.", markerfacecolor="none"),
    ("reference", "drjit float32"): dict(marker="D", markersize=3, linestyle=":"),
}


def _curve_style(method: str, kind: str) -> dict:
    """How one method's curve is drawn, so that curves with the same errors stay visible."""
    return {"linewidth": 1.2, **_STYLES.get((method, kind), dict(marker="s", markersize=5, linestyle="-"))}


def method_label(point: dict) -> str:
    """A convergence method and its precision or variant, as one label (``reference float64``)."""
    return f"{point['method']} {point['precision_or_variant']}"


def methods(points: list[dict]) -> dict[str, list[dict]]:
    """The points of one scene grouped by :func:`method_label`, each group sorted by samples."""
    groups: dict[str, list[dict]] = {}
    for point in points:
        groups.setdefault(method_label(point), []).append(point)
    return {label: sorted(group, key=lambda p: p["samples"]) for label, group in groups.items()}


def equal_error(points: list[dict], target: float | None = None) -> tuple[float | None, dict[str, dict | None]]:
    """Each method's fastest point whose RMSE is at most ``target``, by default the smallest RMSE every method reaches.

    Returns ``(target, {label: point or None})``, ``None`` for a method that never reaches it; ``target`` is
    ``None`` when some method has no finite RMSE at all.

    >>> points = [{"method": "a", "precision_or_variant": "x", "samples": s, "seconds": s, "rmse": 1 / s}
    ...           for s in (1, 2, 4)] + [{"method": "b", "precision_or_variant": "y", "samples": 1,
    ...                                   "seconds": 0.1, "rmse": 0.5}]
    >>> target, fastest = equal_error(points)
    >>> target, fastest["a x"]["seconds"], fastest["b y"]["seconds"]
    (0.5, 2, 0.1)
    >>> equal_error(points, 0.25)[1]["b y"] is None
    True
    """
    groups = methods(points)
    if target is None:
        best = []
        for group in groups.values():
            finite = [p["rmse"] for p in group if p["rmse"] is not None and math.isfinite(p["rmse"])]
            if not finite:
                return None, {label: None for label in groups}
            best.append(min(finite))
        target = max(best)
    fastest = {}
    for label, group in groups.items():
        reached = [p for p in group if p["rmse"] is not None and p["rmse"] <= target and p["seconds"] is not None]
        fastest[label] = min(reached, key=lambda p: p["seconds"]) if reached else None
    return target, fastest


def equal_error_rows(result: dict) -> tuple[list[str], list[list]]:
    """The time-to-error table of one scene: a row per error (the common one, then :data:`ERROR_TARGETS`),
    a column per method, the seconds of its fastest point that reaches the error (``None``: not reached)."""
    labels = list(methods(result["points"]))
    common, _ = equal_error(result["points"])
    targets = ([common] if common is not None else []) + [t for t in ERROR_TARGETS if common is None or t != common]
    rows = []
    for target in targets:
        _, fastest = equal_error(result["points"], target)
        rows.append([target, *(None if fastest[label] is None else fastest[label]["seconds"] for label in labels)])
    return ["RMSE at most", *(f"{label} (s)" for label in labels)], rows


def s_vs_2s_words(result: dict) -> str:
    """The ground truth's check, "S vs 2S", in words."""
    s = result["ground_truth_samples"]
    verdict = ("below" if result["ground_truth_converged"] else "NOT below")
    return (f"S vs 2S: the ground truth is our float64 render at S = {s} ({s} x {s} points per pixel); rendered "
            f"again at 2S = {2 * s} ({2 * s} x {2 * s} points), it changes by an RMSE of "
            f"{result['s_vs_2s_rmse']:.3g}, its own error, which is {verdict} the smallest error plotted "
            f"({result['smallest_rmse_plotted']:.3g})"
            + (": the curves measure the methods, not the ground truth." if result["ground_truth_converged"]
               else ": below that error the curves measure the ground truth, not the methods."))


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
        header, rows = equal_error_rows(result)
        lines += [
            f"## {name}", "",
            f"![{name}]({Path(result['scene']).stem}.png)", "",
            s_vs_2s_words(result), "",
            "Time to error: the seconds each method's fastest point needs to reach an RMSE at most that of the "
            "row (the first row: the smallest RMSE every method reaches); \"n/a\": not reached.", "",
            markdown_table(header, rows, missing="n/a"), "",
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
    backends = available_backends()
    total = len(args.scenes) * (len(REFERENCE_SAMPLES) * len(REFERENCE_PRECISIONS) * len(backends)
                                + len(MITSUBA_SPP) * len(variants))
    results = {"machine": machine(), "resolution": resolution, "ground_truth_samples": GROUND_TRUTH_SAMPLES,
               "relmse_epsilon": RELATIVE_MSE_EPSILON, "scenes": []}
    with tqdm(total=total, desc="convergence", unit="point", disable=not sys.stderr.isatty(), file=sys.stderr) as bar:
        for path in args.scenes:
            results["scenes"].append(study(path, resolution, variants, bar, overrides, backends))
    results["machine"]["libllvm"] = environment_relative(loaded_libllvm())  # loaded by the first Mitsuba measurement
    for result in results["scenes"]:
        print(f"{result['scene']}: {s_vs_2s_words(result)}")
        for p in result["points"]:
            print(f"  {p['method']:9s} {p['precision_or_variant']:13s} spp {p['samples_per_pixel']:5d} "
                  f"{p['seconds']:9.4f} s  RMSE {p['rmse']:.3g}  FLIP {p['flip']:.3g}")
        common, fastest = equal_error(result["points"])
        if common is not None:
            print(f"  time to RMSE {common:.3g} (the smallest every method reaches): "
                  + ", ".join(f"{label} {p['seconds']:.3g} s" for label, p in fastest.items() if p is not None))
    if report is not None:
        report.mkdir(parents=True, exist_ok=True)
        for result in results["scenes"]:
            plot(result, report / f"{Path(result['scene']).stem}.png")
        write_text(report / "convergence.md", markdown(results))
    if json_path is not None:
        write_json(json_path, DOCUMENT.check(results))
    return 0

