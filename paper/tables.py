"""Markdown tables of the commands' results, as ``paper.md`` includes them.

Each function takes the checked rows of :mod:`paper.records` and returns a
pipe table (pandoc and JOSS both read them) with its caption. Numbers are
written by :func:`number_text`, so the same value reads the same everywhere.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from validation import geometry
from validation.convergence import equal_error, method_label, methods  # noqa: F401 (paper.sentences, paper.plots)
from validation.stability.writers import peers_cells

#: Significant digits of every measured number the paper shows.
DIGITS = 3


def number_text(value: object, digits: int = DIGITS) -> str:
    """A value as the paper writes it.

    Integers in full (``4096``, ``65,536``); other numbers to ``digits`` significant digits,
    in positional form from 0.001 to 100000 and as ``1.23e-7`` outside it;
    ``None`` (not measured) as ``n/a``; flags as ``yes``/``no``; text unchanged.

    Examples
    --------
    >>> [number_text(v) for v in (1.234e-7, 0.5, 12.345, 123456.0, 65536, None, True, 0.0)]
    ['1.23e-7', '0.5', '12.3', '1.23e5', '65,536', 'n/a', 'yes', '0']
    """
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        return value
    if isinstance(value, int):
        return f"{value:,}" if abs(value) >= 10_000 else str(value)
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value == 0:
        return "0"
    magnitude = abs(value)
    if 1e-3 <= magnitude < 10**digits:
        return f"{value:.{digits}g}"
    if 10**digits <= magnitude < 1e5:
        return f"{value:,.0f}"
    mantissa, exponent = f"{value:.{digits - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def percent_text(fraction: float | None) -> str:
    """A fraction as a percentage with two decimals (``0.99871`` -> ``99.87 %``)."""
    if fraction is None:
        return "n/a"
    return f"{100 * fraction:.2f} %"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _is_number(value: object) -> bool:
    """Whether a cell holds a number, or nothing that would argue against one (empty, ``n/a``)."""
    return value in (None, "", "–") or (isinstance(value, (int, float)) and not isinstance(value, bool))


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]], caption: str) -> str:
    """A pipe table: ``header``, then ``rows`` (values through :func:`number_text`), then ``Table: caption``.

    A column whose every value is a number is right-aligned, any other left-aligned.
    """
    rows = [tuple(row) for row in rows]
    for row in rows:
        if len(row) != len(header):
            raise ValueError(f"row {row!r} has {len(row)} cells for {len(header)} columns")
    numeric = [bool(rows) and all(_is_number(row[i]) for row in rows) for i in range(len(header))]
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |",
             "|" + "|".join("--:" if numeric[i] else ":--" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(_cell(number_text(v)) for v in row) + " |" for row in rows]
    return "\n".join(lines) + f"\n\nTable: {caption}\n"


def _variants(rows: list[dict]) -> str:
    """The Mitsuba variants named by ``rows``, as inline code, comma-separated."""
    names = sorted({row["variant"] for row in rows if row.get("variant")})
    return ", ".join(f"`{name}`" for name in names) or "n/a"


def by_cause(row: dict) -> dict[str, tuple[int | None, int]]:
    """Per reason of :data:`validation.geometry.REASONS`, the disagreements it explains in comparison 2 and in 3.

    ``None`` for comparison 2 where it cannot see that cause (not one of its
    :data:`~validation.geometry.RAY_REASONS`): those pixels are counted in comparison 3.
    """
    return {reason: (row["explained"].get(reason, 0) if code in geometry.RAY_REASONS else None,
                     row["image_explained"].get(reason, 0)) for code, reason in geometry.REASONS.items()}


def beyond_bounds(row: dict) -> int:
    """Pixels (and camera rays) of a geometry row whose z, normal, camera-ray or hit-position error exceeds its bound."""
    return (row["z_beyond_bound"] + row["normal_beyond_bound"] + row["camera_rays_beyond_bound"]
            + row["image_position_beyond_bound"])


def _pair(rays: int | None, image: int) -> str:
    return f"{'–' if rays is None else number_text(rays)} / {number_text(image)}"


def geometry_table(rows: list[dict]) -> str:
    """Per scene: pixels, disagreements of comparisons 2 and 3, explained per cause and unexplained, errors
    beyond their bounds, and worst errors."""
    reasons = tuple(geometry.REASONS.values())
    header = ("Scene", "Pixels", "Mask diff.", "Sphere diff.", "Image diff.",
              *(reason.capitalize() for reason in reasons), "Unexplained", "Beyond bound",
              "Max rel. z error", "Max normal angle (°)", "Max camera-ray angle (°)", "Time (s)")
    body = [(f"`{r['scene']}`", r["pixels"], r["mask_disagreements"], r["sphere_disagreements"],
             r["image_disagreements"], *(_pair(*counts) for counts in by_cause(r).values()),
             _pair(r["unexplained_disagreements"], r["image_unexplained"]), beyond_bounds(r),
             r["max_rel_z_error"], r["max_normal_angle_deg"], r["max_camera_ray_angle_deg"], r["seconds"])
            for r in rows]
    header, body = _with_passed(header, body, rows)
    caption = (f"Geometry against Mitsuba 3 ({_variants(rows)}), every pixel of every scene: where our rays "
               "through Mitsuba's intersection disagree with our hits in the hit mask or the sphere (comparison 2), "
               "and where Mitsuba's own render hits another sphere than ours (comparison 3, image); the "
               "disagreements each cause explains and those unexplained, as comparison 2 / comparison 3, with "
               "“–” where comparison 2 cannot see the cause (it steps over back-facing hits and clips nothing "
               "near the camera; those pixels are counted in comparison 3); the z, normal, camera-ray and "
               "hit-position errors beyond their bounds; and the worst z, normal and camera-ray differences"
               + (", and whether the scene passed all of the command's checks." if "Passed" in header else "."))
    return markdown_table(header, body, caption)


def _with_passed(header: tuple, body: list, rows: list[dict]) -> tuple[tuple, list]:
    """``header`` and ``body`` with a ``Passed`` column where every row says whether it passed."""
    if rows and all(r.get("passed") is not None for r in rows):
        return (*header, "Passed"), [(*line, r["passed"]) for line, r in zip(body, rows)]
    return header, body


def shading_table(rows: list[dict]) -> str:
    """Per scene: deterministic errors at pixel centres and their causes, the z-test, its power, the negative
    control, perceptual means.

    Scenes the command could not compare are listed below the table with its reason.
    """
    compared = [r for r in rows if "skipped" not in r]
    header = ("Scene", "Max abs. error", "Mean abs. error", "Beyond bound (silhouette / shadow / grazing)",
              "Unexplained px", "Max error elsewhere", "spp", "z-test pass (required)", "Min. detectable bias",
              "Control rejected", "Mean ΔE2000", "Mean FLIP", "Time (s)")
    body = [(f"`{r['scene']}`", r["deterministic_max_abs_error"], r["deterministic_mean_abs_error"],
             f"{r['pixels_beyond_bound']} ({r['explained_silhouette']} / {r['explained_shadow_boundary']} / "
             f"{r['explained_grazing']})", r["unexplained_pixels"], r["deterministic_max_abs_error_inner"], r["spp"],
             _ztest_text(r), "exact" if r["constant_image"] else percent_text(r["min_detectable_bias"]),
             r["negative_control_rejected"], r["delta_e2000_mean"], r["flip_mean"], r["seconds"]) for r in compared]
    header, body = _with_passed(header, body, compared)
    caption = (f"Direct lighting against Mitsuba 3 ({_variants(compared)}): linear errors at pixel centres; the "
               "pixels beyond the rounding bound, each explained only by a quantity within its own bound (the "
               "primary hit's discriminant, a shadow segment's distance from a blocker's silhouette or its root, "
               "against Mitsuba's ray offsets), those unexplained, and the largest error away from the explained "
               "ones; Mitsuba's samples per pixel, chosen from a pilot's variance; the share of pixels passing the "
               "per-pixel z-test over whole pixels (and the share required), the smallest relative bias it detects "
               "at its stated power, whether the scaled negative control is rejected, and perceptual summaries"
               + (", and whether the scene passed all of the command's checks." if "Passed" in header else "."))
    skipped = "".join(f"\nNot compared: `{r['scene']}`, {r['skipped']}.\n" for r in rows if "skipped" in r)
    return markdown_table(header, body, caption) + skipped


def spectral_table(spectral: dict) -> str:
    """Per scene and for the white control: CIEDE2000 against the spectral render, its lightness, the pixel checks."""
    header = ("Scene", "Lit px", "Mean ΔE2000", "p95 ΔE2000", "Max ΔE2000", "Spectral max L*",
              "Pixel checks passed", "Time (s)")
    control = spectral["white_control"]
    named = [(f"`{r['scene']}`", r) for r in spectral["scenes"]] + [("white control", control)]
    body = [(name, r["lit_pixels"], r["delta_e2000_mean"], r["delta_e2000_p95"], r["delta_e2000_max"],
             r["spectral_lit_lightness_max"], "{} / {}".format(*r["pixel_checks"]), r["seconds"]) for name, r in named]
    side, samples = number_text(spectral["resolution"]), number_text(spectral["samples"])
    caption = (f"The report's RGB colour model against Mitsuba 3's spectral rendering (`{spectral['variant']}`, "
               f"{side} pixels on the longer side, {samples} × {samples} points per pixel in both): CIEDE2000 over "
               "the lit pixels, the spectral render's largest CIE L* (white: 100), and the pixels at which "
               "Mitsuba's colour matches colour-science's Lambertian term from the same spectra. The white control "
               f"(albedo one, white light) must stay below {number_text(control['limit'])} in mean and p95"
               f" ({'passed' if control['passed'] else 'FAILED'}).")
    return markdown_table(header, body, caption)


def _ztest_text(row: dict) -> str:
    """The z-test's cell: pass share (required), or what was done instead (a constant image, no power)."""
    if row["constant_image"]:
        return str(row["statistical_status"])  # "constant, equal": compared exactly, no z-test
    text = f"{percent_text(row['ztest_pass_fraction'])} ({percent_text(row['ztest_required_fraction'])})"
    return text if row["statistical_status"] != "not tested" else text + ", not tested"


def modes(cases: list[dict]) -> list[tuple[str, str]]:
    """The ``(numerics, precision)`` pairs of the stability cases, ``report`` first, ``float32`` first."""
    return sorted({(c["numerics"], c["precision"]) for c in cases})


def case_names(cases: list[dict]) -> list[str]:
    """The stability cases' names in the order the command wrote them."""
    return list(dict.fromkeys(c["case"] for c in cases))


def _pivot(cases: list[dict], cell, caption: str) -> str:
    """One row per case, one column per (numerics, precision); ``cell(record)`` fills it."""
    pairs = modes(cases)
    by_key = {(c["case"], c["numerics"], c["precision"]): c for c in cases}
    header = ("Case", *(f"{numerics} {precision}" for numerics, precision in pairs))
    body = []
    for name in case_names(cases):
        row = [f"`{name}`"]
        for numerics, precision in pairs:
            record = by_key.get((name, numerics, precision))
            row.append(None if record is None else cell(record))
        body.append(row)
    return markdown_table(header, body, caption)


def stability_z_table(cases: list[dict]) -> str:
    """Worst relative z error against exact arithmetic, per case and per numerics mode and precision."""
    return _pivot(cases, lambda c: c["max_rel_z_error"],
                  "Worst relative z error against exact arithmetic, per case, numerics mode and precision.")


def stability_failures_table(cases: list[dict]) -> str:
    """Wrong hit/miss verdicts away from the silhouette band, and non-finite outputs, per case and mode."""
    return _pivot(cases,
                  lambda c: f"{number_text(c['wrong_verdicts'])} / {number_text(c['nonfinite_outputs'])}",
                  "Wrong hit/miss verdicts away from the silhouette band / NaN or infinite output values, "
                  "per case, numerics mode and precision.")


def stability_shading_table(cases: list[dict]) -> str:
    """Worst normal angle and worst shading relative error, per case and mode."""
    return _pivot(cases,
                  lambda c: f"{number_text(c['max_normal_angle_deg'])}° / {number_text(c['max_shading_rel_error'])}",
                  "Worst normal angle (degrees) / worst relative shading error against exact arithmetic, "
                  "per case, numerics mode and precision.")


def stability_peers_table(peers: list[dict] | None) -> str:
    """Other projects' cases through our two forms and the peers' formulations: worst ulps / wrong verdicts
    per case, precision and formulation, and where the stable form stands against the best peer
    (:func:`validation.stability.writers.peers_cells`)."""
    if not peers:
        return "*Not measured: this run's `raycast stability` JSON has no peers' table.*\n"
    header, body = peers_cells(peers)
    return markdown_table(header, body, "Other projects' ray/sphere cases against exact arithmetic: worst |z - z*| "
                          "in ulps of z* / wrong hit/miss verdicts, outside the silhouette band, per case, precision "
                          "and formulation, each under the report's rule (the closer root, culled where negative).")


def stability_cases_table(cases: list[dict]) -> str:
    """Each stability case and why it is stiff, in the command's words."""
    reasons = {}
    for c in cases:
        reasons.setdefault(c["case"], c["reason"])
    return markdown_table(("Case", "Why it is stiff"), [(f"`{k}`", v) for k, v in reasons.items()],
                          "The stability cases.")


def convergence_table(scenes: list[dict]) -> str:
    """Per scene and method: samples, RMSE at the fewest and the most samples, time and JIT compile time."""
    header = ("Scene", "Method", "Samples", "RMSE (fewest)", "RMSE (most)", "Time at most (s)", "Compile (s)")
    body = []
    for scene in scenes:
        for label, group in methods(scene["points"]).items():
            first, last = group[0], group[-1]
            body.append((f"`{scene['scene']}`", label, f"{number_text(first['samples'])}–{number_text(last['samples'])}",
                         first["rmse"], last["rmse"], last["seconds"], last["compile_seconds"]))
    return markdown_table(header, body, "Error against the pixel-area ground truth per method: RMSE at the fewest "
                          "and the most samples, wall time (median of repeats) and JIT compile time at the most.")


def equal_error_table(scenes: list[dict]) -> str:
    """Per scene, the time each method needs to reach the smallest RMSE that all of them reach."""
    labels = list(dict.fromkeys(label for s in scenes for label in methods(s["points"])))
    header = ("Scene", "Common RMSE", *(f"{label} (s)" for label in labels))
    body = []
    for scene in scenes:
        target, fastest = equal_error(scene["points"])
        row = [f"`{scene['scene']}`", target]
        for label in labels:
            point = fastest.get(label)
            row.append(None if point is None else point["seconds"])
        body.append(row)
    return markdown_table(header, body, "Time to equal error: wall time of each method's fastest point whose RMSE "
                          "is at most the smallest RMSE that every method reaches on that scene.")


def convergence_points_table(scenes: list[dict]) -> str:
    """Every convergence point, as the command measured it."""
    header = ("Scene", "Method", "Samples", "Time (s)", "Compile (s)", "RMSE", "relMSE", "Max error", "FLIP")
    body = [(f"`{s['scene']}`", method_label(p), p["samples"], p["seconds"], p["compile_seconds"],
             p["rmse"], p["relmse"], p["max_error"], p["flip"])
            for s in scenes for group in methods(s["points"]).values() for p in group]
    return markdown_table(header, body, "Every point of the error-against-time study.")


def throughput_table(bench: dict) -> str:
    """Each renderer on the benchmark scene: what it renders, its seconds and rays per second, and the
    reference's speed-up over it round by round (median and spread)."""

    def spread(values):
        return "–".join(number_text(v) for v in values) if values else "n/a"

    def with_spread(value, values):
        return "n/a" if value is None else f"{number_text(value)} ({spread(values)})"

    body = [(f"`{r['scene']}`", r["renderer"], f"`{r['variant']}`" if r["variant"] else "n/a", r["device"],
             f"`{r['integrator']}`", r["equal_work"], r["seconds"], spread(r["seconds_spread"]), r["rays_per_second"],
             r["reference_speedup"], spread(r["reference_speedup_spread"]),
             with_spread(r["speedup_over_mitsuba"], r["speedup_over_mitsuba_spread"]),
             r["max_abs_difference_to_mitsuba"], r["max_abs_difference_to_reference"], r["cold_compile_seconds"])
            for r in bench["throughput"]]
    rounds = {r["rounds"] for r in bench["throughput"]}
    return markdown_table(("Scene", "Renderer", "Variant", "Device", "Integrator", "Equal work", "Seconds",
                           "Spread (s)", "Rays per second", "Its time over the reference's", "Spread",
                           "Speed-up over `all_lights` (range)", "Max abs. difference to Mitsuba",
                           "Max abs. difference to NumPy", "Compile, empty cache (s)"), body,
                          f"Throughput at one sample per pixel, shadows on, measured in the same run in "
                          f"{' or '.join(number_text(n) for n in sorted(rounds))} interleaved rounds after a "
                          "warm-up each, scene by scene: median seconds and their range, every ray traced (camera, "
                          "shadow and BSDF rays) per second, the row's time over the reference's (NumPy, float64) "
                          "in the same round, and Mitsuba `all_lights`' time (`llvm_ad_rgb`) over the row's, "
                          "median and range; the largest absolute difference of the row's image to Mitsuba "
                          "`all_lights`' and to the NumPy backend's in its precision; the drjit backend's JIT compile "
                          "time with an empty kernel cache. Equal work: the reference's image, with its rays.")


def targets_table(bench: dict) -> str:
    """The benchmark's targets: measured value, required value and pass/short."""
    body = [(_name(t["name"]), t["value"], required_text(t), t["status"], t.get("note") or "")
            for t in bench["targets"]]
    return markdown_table(("Target", "Measured", "Required", "Status", "Note"), body,
                          "Performance targets, as the benchmark reports them, each with what bounds or explains "
                          "its value in the same run.")


def required_text(target: dict) -> str:
    """A benchmark target's required value, with its comparison where the benchmark names one (``>= 2``)."""
    if target.get("comparison"):
        return f"{target['comparison']} {number_text(target['target'])}"
    return number_text(target["target"])


def _name(name: str) -> str:
    """An identifier-like name (no spaces) in code font, any other name as is."""
    return f"`{name}`" if name and " " not in name else name


def _title(key: str) -> str:
    return key.replace("_", " ")


def scaling_tables(scaling: object) -> str:
    """The benchmark's scaling results, one table per series, whatever the series are.

    A series that is a list of objects becomes a table with their fields as
    columns; an object of plain values, a two-column table; a plain value, a line.
    """
    if not isinstance(scaling, dict) or not scaling:
        return "The benchmark reported no scaling series.\n"
    parts = []
    for key, series in scaling.items():
        if isinstance(series, list) and series and all(isinstance(item, dict) for item in series):
            columns = list(dict.fromkeys(k for item in series for k in item))
            body = [[_flat(_in_mib(c, item.get(c))) for c in columns] for item in series]
            header = [_title(c[:-len("_bytes")]) + " (MiB)" if c.endswith("_bytes") else _title(c) for c in columns]
            parts.append(markdown_table(header, body, f"Scaling: {_title(key)}."))
        elif isinstance(series, dict):
            body = [(_title(k), _flat(v)) for k, v in series.items()]
            parts.append(markdown_table(("Quantity", "Value"), body, f"Scaling: {_title(key)}."))
        else:
            parts.append(f"Scaling, {_title(key)}: {number_text(_flat(series))}.\n")
    return "\n".join(parts)


def _in_mib(column: str, value: object) -> object:
    """A ``*_bytes`` value in MiB, any other value unchanged."""
    if column.endswith("_bytes") and isinstance(value, (int, float)) and not isinstance(value, bool):
        return value / 2**20
    return value


def _flat(value: object) -> object:
    """A JSON value as one table cell: lists joined with ``×``, objects as ``k: v`` pairs."""
    if isinstance(value, list):
        return "×".join(str(v) if isinstance(v, int) else number_text(v) for v in value)
    if isinstance(value, dict):
        return ", ".join(f"{_title(k)}: {number_text(_flat(v))}" for k, v in value.items())
    return value


def _parts_text(parts: list, scenes: int) -> str:
    """One component's cell: each part with the share of scenes it is used on where not all, and the note."""
    texts = []
    note = ""
    for part, count, note in parts:
        texts.append(str(part) + ("" if count == scenes else f" ({number_text(count)} of {number_text(scenes)})"))
    return "; ".join(texts) + (f" — {note}" if note else "")


def attribution_table(rows: list[dict]) -> str:
    """Who computes what (:func:`validation.attribution.table_rows`): per check, per component, Mitsuba's part or ours."""
    from validation.attribution import COMPONENTS

    header = ("Check", "Scenes", *COMPONENTS.values(), "Shadows compared")
    body = [(row["check"], row["scenes"], *(_parts_text(row[key], row["scenes"]) for key in COMPONENTS),
             row["shadows"]) for row in rows]
    caption = ("Who computes what in each check against Mitsuba 3, generated from the declarations the checks build "
               "their Mitsuba scenes from (`validation/attribution.py`): “Mitsuba” is a built-in plugin of Mitsuba "
               "3, “ours” code of this project (a Python plugin run by Mitsuba, or our scaling of its film); where a "
               "part serves only some of the check's scenes, on how many. Where ours computes a component, Mitsuba "
               "checks only what surrounds it.")
    return markdown_table(header, body, caption)


def equal_work_table(bench: dict, purposes: dict[str, str] | None = None) -> str:
    """The equal-work rows: rays each side traces, and warm and cold times side by side."""
    header = ("Scene", "Renderer", "Variant", "Integrator", "Camera rays", "Shadow rays", "Other rays",
              "Warm median (s)", "First call (s)", "Compile, empty cache (s)", "Cold: compile + warm (s)")
    body = []
    for r in bench["throughput"]:
        if not r["equal_work"] or r["renderer"] not in ("reference", "mitsuba"):
            continue
        cold = None if r["cold_compile_seconds"] is None else r["cold_compile_seconds"] + r["seconds"]
        body.append((f"`{r['scene']}`", r["renderer"], f"`{r['variant']}`", f"`{r['integrator']}`", r["camera_rays"],
                     r["shadow_rays"], r["other_rays"], r["seconds"], r["first_call_seconds"],
                     r["cold_compile_seconds"], cold))
    from .sentences import machine_text

    purposes = purposes or {}
    scenes = "; ".join(f"`{name}`" + (f", {purposes[name]}" if purposes.get(name) else "") for name in bench["scenes"])
    caption = (f"Equal work (the same image, every light at each pixel centre with shadows) at "
               f"{number_text(bench['resolution'])} pixels on the longer side, one sample per pixel ({scenes}): the "
               "rays each renderer traces, the median time with the kernel cache warm, the first call's time, and, "
               "for the drjit backend, the compile with an empty kernel cache and that compile plus a warm render. "
               f"Measured on {machine_text(bench['machine'])}.")
    return markdown_table(header, body, caption)


def exceptions_table(geometry_rows: list[dict] | None, shading_rows: list[dict]) -> str:
    """Every exception to "the same pixel, the same value": where the checks accept a disagreement or compare
    nothing, with the pixels and scenes, and whether a computed bound covers it or it is not compared."""
    body = []

    def add(what, check, counts, treatment):
        counts = {scene: n for scene, n in counts.items() if n}
        scenes = ", ".join(f"`{s}`" for s in counts) if len(counts) <= 3 else f"{number_text(len(counts))} scenes"
        body.append((what, check, scenes or "none", sum(counts.values()), treatment))

    geometry_rows = [r for r in geometry_rows or () if "skipped" not in r]
    words = {"silhouette": ("a ray grazes a sphere's silhouette", "within the hit's computed bound E_disc"),
             "tie": ("two spheres at the same z", "within the computed bound E_t of each"),
             "near clip": ("a hit closer than Mitsuba's near clip", "within twice the near-clip distance"),
             "camera inside sphere": ("the camera inside a sphere: Mitsuba sees its inside wall, the report culls it",
                                      "not compared in Mitsuba's `aov` render; compared ray by ray and by the "
                                      "shading check, both stepping over back faces"),
             "camera on surface": ("the camera on a sphere's surface within rounding",
                                   "a root within its computed bound E_t of the rays' start")}
    for reason, (what, treatment) in words.items():
        for comparison, name in ((2, "geometry: our rays"), (3, "geometry: Mitsuba's render")):
            counts = {r["scene"]: by_cause(r)[reason][comparison - 2] for r in geometry_rows}
            if any(n is not None for n in counts.values()):
                add(what, name, {s: n or 0 for s, n in counts.items()}, treatment)
    compared = [r for r in shading_rows if "skipped" not in r]
    for field, what, treatment in (
            ("explained_silhouette", "a pixel centre whose visible surface is within its hit bound",
             "the hit decision within its computed bound; the pixel's value is then not bounded"),
            ("explained_shadow_boundary", "a shadow segment within its bound of a blocker's silhouette",
             "within the bound plus that light's whole term"),
            ("explained_grazing", "a light at the sphere's terminator", "within the bound plus that light's whole term"),
            ("explained_stripe_edge", "a stripe band edge within the normal's bound",
             "within the bound plus the albedo's jump times the most it multiplies"),
            ("shadow_pixels_changed", "shadows forced on (Mitsuba's `direct`) in a scene without shadows",
             "compared with shadows on; `direct` is chosen only where this is 0")):
        add(what, "shading: pixel centres" if field != "shadow_pixels_changed" else "shading: z-test",
            {r["scene"]: r.get(field) or 0 for r in compared}, treatment)
    pixels = {r["scene"]: r["pixels"] for r in geometry_rows}
    for r in shading_rows:
        if "skipped" in r:
            add(f"not expressible: {r['skipped']}", "shading", {r["scene"]: pixels.get(r["scene"], 0)},
                "not compared (every pixel)")
    return markdown_table(("Exception", "Check", "Scenes", "Pixels", "Treatment"), body,
                          "Every exception the checks make, generated from their records: the disagreements each "
                          "accepts only within a computed bound, and what is not compared, with its pixels.")


def mutant_classes(geometry_rows: list[dict] | None, shading_rows: list[dict]) -> dict[str, dict]:
    """Per mutant of :data:`validation.mutants.MUTANTS`, over both commands' records: the scenes whose check
    rejects it, per command, and its class (:func:`validation.mutants.summary`)."""
    from validation import mutants

    per_command = {}
    for command, rows in (("geometry", geometry_rows or []), ("shading", shading_rows)):
        per_command[command] = mutants.summary({r["scene"]: r for r in rows if r.get("mutants")})
    both = mutants.summary({f"{c}:{r['scene']}": r for c, rows in (("geometry", geometry_rows or []),
                                                                 ("shading", shading_rows))
                            for r in rows if r.get("mutants")})
    return {name: {**both[name], "geometry": per_command["geometry"][name]["rejected_by"],
                   "shading": per_command["shading"][name]["rejected_by"]} for name in both}


def _scenes_text(scenes: list[str]) -> str:
    if not scenes:
        return "none"
    return ", ".join(f"`{s}`" for s in scenes) if len(scenes) <= 2 else f"{number_text(len(scenes))} scenes"


def mutants_table(geometry_rows: list[dict] | None, shading_rows: list[dict]) -> str:
    """The kill matrix summed per mutant: the scenes each command's check rejects it on, its class, and, for a
    mutant no scene rejects, why."""
    classes = mutant_classes(geometry_rows, shading_rows)
    body = [(f"`{name}`", c["bug"], _scenes_text(c["geometry"]), _scenes_text(c["shading"]),
             number_text(len({s.split(':', 1)[1] for s in c["changes"]})), c["class"],
             c["unseen"] if c["class"] != "rejected" else "") for name, c in classes.items()]
    scenes = len({r["scene"] for r in (geometry_rows or []) + shading_rows if r.get("mutants")})
    caption = (f"Mutants of the reference (`validation/mutants.py`) against the {number_text(scenes)} scenes of "
               "`raycast validate`: each a one-line bug swapped into the reference, or one channel's Lambert weight "
               "0.1 % high; the scenes whose geometry check and whose pixel-centre shading check reject it, on "
               "how many scenes it changes our render, and its class: rejected, equivalent (it changes no pixel of "
               "any scene) or blind spot (it changes pixels, and no check rejects it). The kill matrix, scene by "
               "scene, is in the commands' reports and JSON.")
    return markdown_table(("Mutant", "Bug", "Geometry rejects on", "Shading rejects on", "Changes (scenes)",
                           "Class", "Why no scene rejects it"), body, caption)


def kill_matrix_table(geometry_rows: list[dict] | None, shading_rows: list[dict]) -> str:
    """The kill matrix, scene by scene: per mutant, G where the geometry check rejects it, S where the shading
    check does, · where it changes nothing either check sees, and **pass** where it changes the scene's render
    and neither check rejects it."""
    from validation.mutants import MUTANTS

    geometry_by = {r["scene"]: r.get("mutants") or {} for r in geometry_rows or () if "skipped" not in r}
    shading_by = {r["scene"]: r.get("mutants") or {} for r in shading_rows if "skipped" not in r}
    scenes = list(dict.fromkeys([*geometry_by, *shading_by]))
    body = []
    for scene in scenes:
        cells = []
        for mutant in MUTANTS:
            found = [(mark, by[scene][mutant.name]) for mark, by in (("G", geometry_by), ("S", shading_by))
                     if mutant.name in by.get(scene, {})]
            marks = "".join(mark for mark, c in found if c["rejected"])
            changed = any(c["changed_pixels"] for _, c in found)
            cells.append(marks or ("**pass**" if changed else ("·" if found else "–")))
        body.append((f"`{scene}`", *cells))
    caption = ("The kill matrix: for each scene of `raycast validate` and each mutant of the reference, G where the "
               "geometry check rejects it, S where the pixel-centre shading check does, · where the mutant changes "
               "nothing the checks compare, **pass** where it changes the render and no check rejects it, – where "
               "it was not run.")
    return markdown_table(("Scene", *(f"`{m.name}`" for m in MUTANTS)), body, caption)
