"""The paper's plots, drawn with matplotlib (Agg) from the commands' results.

Each function takes the checked rows of :mod:`paper.records` and writes one
PNG, whole or not at all (:func:`reference.output.atomic_path`).
"""

from __future__ import annotations

import math
from pathlib import Path

from reference.output import atomic_path

from .tables import case_names, methods, modes

#: Resolution of every plot, in dots per inch.
DPI = 150


def _pyplot():
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(figure, path: Path) -> None:
    with atomic_path(path) as tmp:
        figure.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight")


def convergence_plot(scenes: list[dict], path: Path) -> None:
    """RMSE against wall time, log-log, one panel per scene, one line per method.

    Each panel carries a dashed reference slope ``RMSE ∝ t^(-1/2)`` (Monte Carlo,
    time proportional to samples) through the first point of the noisiest method.
    """
    plt = _pyplot()
    columns = min(2, len(scenes))
    rows = math.ceil(len(scenes) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(5.2 * columns, 3.8 * rows), squeeze=False)
    for ax, scene in zip(axes.flat, scenes):
        slope_anchor = None
        for label, group in methods(scene["points"]).items():
            points = [(p["seconds"], p["rmse"]) for p in group
                      if p["seconds"] and p["rmse"] and math.isfinite(p["seconds"]) and math.isfinite(p["rmse"])
                      and p["seconds"] > 0 and p["rmse"] > 0]
            if not points:
                continue
            ax.loglog(*zip(*points), marker="o", markersize=3, label=label)
            if slope_anchor is None or points[0][1] > slope_anchor[1]:
                slope_anchor = points[0]
        if slope_anchor is not None:
            t0, e0 = slope_anchor
            ts = [t0, t0 * 1e3]
            ax.loglog(ts, [e0 * (t / t0) ** -0.5 for t in ts], "k--", linewidth=0.8, label="∝ t^(-1/2)")
        ax.set_title(scene["scene"], fontsize=9)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("RMSE")
        ax.grid(True, which="both", linewidth=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(scenes):]:
        ax.set_visible(False)
    figure.tight_layout()
    _save(figure, path)
    plt.close(figure)


def stability_plot(cases: list[dict], path: Path) -> None:
    """Worst relative z error per case (log scale), one marker per numerics mode and precision.

    A zero error is drawn at the bottom edge (open marker), an infinite or NaN one
    at the top edge (cross); a case with no z error measured at all (no ray to
    compare) is left out, as the tables show.
    """
    plt = _pyplot()
    by_key = {(c["case"], c["numerics"], c["precision"]): c["max_rel_z_error"] for c in cases}
    names = [name for name in case_names(cases) if any(v is not None for (n, _, _), v in by_key.items() if n == name)]
    positive = [v for v in by_key.values() if v is not None and math.isfinite(v) and v > 0]
    low = min(positive) / 10 if positive else 1e-18
    high = max(positive) * 10 if positive else 1.0
    figure, ax = plt.subplots(figsize=(7, 0.32 * len(names) + 1.4))
    markers = "os^D"
    pairs = modes(cases)
    for k, (numerics, precision) in enumerate(pairs):
        offset = (k - (len(pairs) - 1) / 2) * 0.12
        for i, name in enumerate(names):
            value = by_key.get((name, numerics, precision))
            if value is None:
                continue
            y = i + offset
            color = f"C{k}"
            if not math.isfinite(value):
                ax.plot([high], [y], marker="x", color=color, linestyle="none")
            elif value <= 0:
                ax.plot([low], [y], marker=markers[k % 4], mfc="none", color=color, linestyle="none")
            else:
                ax.plot([value], [y], marker=markers[k % 4], color=color, linestyle="none")
        ax.plot([], [], marker=markers[k % 4], color=f"C{k}", linestyle="none", label=f"{numerics} {precision}")
    ax.set_xscale("log")
    ax.set_xlim(low / 2, high * 2)
    ax.set_yticks(range(len(names)), names, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("worst relative z error (open: 0, cross: inf or NaN)")
    ax.grid(True, axis="x", which="both", linewidth=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure.tight_layout()
    _save(figure, path)
    plt.close(figure)


def throughput_plot(bench: dict, path: Path) -> None:
    """Rays per second of each renderer on each scene, a horizontal bar each, log scale."""
    plt = _pyplot()
    rows = [r for r in bench["throughput"] if r["rays_per_second"] and math.isfinite(r["rays_per_second"])
            and r["rays_per_second"] > 0]
    labels = [f"{r.get('scene') or ''}: {r['renderer']} {r['variant'] or ''} {r.get('integrator') or ''}".strip(": ")
              for r in rows]
    figure, ax = plt.subplots(figsize=(6, 0.45 * max(1, len(rows)) + 1.2))
    ax.barh(range(len(rows)), [r["rays_per_second"] for r in rows], color=[f"C{i}" for i in range(len(rows))])
    ax.set_yticks(range(len(rows)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    if rows:  # bars start a decade below the slowest, so every bar's length shows
        ax.set_xlim(left=10 ** (math.floor(math.log10(min(r["rays_per_second"] for r in rows))) - 1))
    ax.set_xlabel("rays per second (one sample per pixel)")
    ax.grid(True, axis="x", which="both", linewidth=0.3)
    figure.tight_layout()
    _save(figure, path)
    plt.close(figure)


#: The count series of :func:`scaling_plot`: the scaling key, its count field and the axis label.
COUNT_SERIES = (("spheres", "spheres", "spheres (constant covered area, shadows on, 1024²)"),
                ("lights", "lights", "directional lights (Fig 1's spheres, shadows on, 16²)"))


def scaling_plot(bench: dict, path: Path) -> None:
    """Seconds against the sphere count and against the light count, log-log, one line per renderer.

    Each row of a series is one renderer at one count (:data:`validation.bench.SCALING`); a drjit row's
    kernels' execution seconds, where the series records them, are drawn dashed beside its total, so the
    host work (reading the scene, building its arrays and grids) is the gap between the two lines.
    """
    plt = _pyplot()
    scaling = bench.get("scaling") or {}
    series = [(key, count, label) for key, count, label in COUNT_SERIES if scaling.get(key)]
    figure, axes = plt.subplots(1, max(1, len(series)), figsize=(5.2 * max(1, len(series)), 3.8), squeeze=False)

    def name_of(row):
        return f"{row['renderer']} {row['variant']} {row['integrator']}" + (
            " (cuda)" if row.get("device") == "drjit cuda" else "")

    colours = {}  # one colour per renderer in both panels
    for key, _, _ in series:
        for row in scaling[key]:
            colours.setdefault(name_of(row), f"C{len(colours)}")
    for ax, (key, count, label) in zip(axes.flat, series):
        lines = {}
        for row in scaling[key]:
            lines.setdefault(name_of(row), []).append(row)
        for name, rows in lines.items():
            rows = sorted(rows, key=lambda r: r[count])
            ax.loglog([r[count] for r in rows], [r["seconds"] for r in rows], marker="o", markersize=3,
                      color=colours[name], label=name)
            kernel = [(r[count], r["kernel_seconds"]) for r in rows if r.get("kernel_seconds")]
            if kernel and name.startswith("reference drjit"):
                ax.loglog(*zip(*kernel), linestyle="--", linewidth=0.9, color=colours[name], label=f"{name}: kernels")
        ax.set_xlabel(label, fontsize=8)
        ax.set_ylabel("seconds per render")
        ax.grid(True, which="both", linewidth=0.3)
        ax.legend(fontsize=6)
    if not series:
        axes.flat[0].axis("off")
    figure.tight_layout()
    _save(figure, path)
    plt.close(figure)


def placeholder(words: str, path: Path) -> None:
    """A plot that says, in ``words``, why the plot it stands for is missing."""
    plt = _pyplot()
    figure, ax = plt.subplots(figsize=(6, 1.2))
    ax.axis("off")
    ax.text(0.5, 0.5, words, ha="center", va="center", fontsize=9, wrap=True)
    _save(figure, path)
    plt.close(figure)
