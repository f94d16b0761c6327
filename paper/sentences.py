"""The sentences of the paper that state measured numbers, written from the results.

``paper.md`` types no measured value; where its prose needs one, it includes a
paragraph written here from the same rows as the tables, so a verdict such as
"below" or "all" is computed, never typed.
"""

from __future__ import annotations

import math
import re

from validation.spectral import BLACK_LIGHTNESS

from .records import finite
from .tables import beyond_bounds, by_cause, equal_error, modes, number_text, required_text


def _value_text(value: object) -> str:
    """A machine field's value: an object (the libLLVM loaded: path, version) as its values, else a number or text."""
    if isinstance(value, dict):
        return ", ".join(number_text(v) for v in value.values())
    return number_text(value)


def machine_text(machine: object) -> str:
    """A command's ``machine`` field in words: text as is, an object as ``key: value`` pairs."""
    if isinstance(machine, dict):
        return "; ".join(f"{key.replace('_', ' ')}: {_value_text(value)}" for key, value in machine.items())
    return number_text(machine)


def _count(n: int, one: str, many: str | None = None) -> str:
    return f"{number_text(n)} {one if n == 1 else (many or one + 's')}"


def _worst(values) -> str:
    """The largest of ``values``: ``inf`` or ``NaN`` if any is, ``n/a`` if none was measured."""
    values = [v for v in values if v is not None]
    if not values:
        return "n/a"
    if any(math.isnan(v) for v in values):
        return "NaN"
    return number_text(max(values))


def _listed(items: list[str]) -> str:
    """``a``, ``a and b``, ``a, b and c``."""
    return " and ".join(items) if len(items) < 3 else ", ".join(items[:-1]) + " and " + items[-1]


def _names(rows: list[dict]) -> str:
    return ", ".join(f"`{r['scene']}`" for r in rows)


#: How the geometry paragraph counts the disagreements each reason of ``validation.geometry.REASONS`` explains.
CAUSE_WORDS = {"silhouette": ("at a silhouette", "at a silhouette"), "tie": ("tie", "ties"),
               "camera inside sphere": ("with the camera inside a sphere", "with the camera inside a sphere"),
               "near clip": ("at the near clip", "at the near clip")}


def purpose(comment: str) -> str:
    """What a scene is for, from the comment its file opens with: its first clause (up to ``:`` or ``.``),
    without what it says in parentheses.

    Examples
    --------
    >>> purpose("A sphere containing the camera: the report keeps only the closer root.")
    'A sphere containing the camera'
    >>> purpose("A narrow field of view (fieldOfView = 0.02 at f = 1: 1.1 degrees) on far spheres: a telephoto view")
    'A narrow field of view on far spheres'
    """
    plain = re.sub(r"\s*\([^()]*\)", "", comment)
    return re.split(r"[:.](?:\s|$)", plain, maxsplit=1)[0].strip()


def _where(counts: dict[str, int], purposes: dict[str, str]) -> str:
    """Where the bulk of ``counts`` (scene -> pixels, each above 0) lies: the scene with the most, and what it is for."""
    scene = max(counts, key=counts.get)
    named = f"`{scene}`" + (f" (“{purposes[scene]}”)" if purposes.get(scene) else "")
    if len(counts) == 1:
        return f"all in {named}"
    return f"{number_text(counts[scene])} in {named}, the rest in {_count(len(counts) - 1, 'other scene')}"


def _by_cause(geometry: list[dict], comparison: int, unexplained: str, purposes: dict[str, str]) -> str:
    """The disagreements of one comparison (2: rays, 3: image), per cause with where they lie, then the unexplained."""
    parts = []
    for reason in dict.fromkeys(reason for r in geometry for reason in by_cause(r)):
        counts = {r["scene"]: by_cause(r)[reason][comparison - 2] for r in geometry}
        counts = {scene: n for scene, n in counts.items() if n}
        if counts:
            one, many = CAUSE_WORDS.get(reason, (f"explained by {reason}", f"explained by {reason}"))
            parts.append(f"{_count(sum(counts.values()), one, many)}, {_where(counts, purposes)}")
    wrong = [r for r in geometry if r[unexplained]]
    parts.append(f"{_count(sum(r[unexplained] for r in wrong), 'pixel')} unexplained, in {_names(wrong)}"
                 if wrong else "none unexplained")
    return "; ".join(parts)


def geometry_paragraph(geometry: list[dict], purposes: dict[str, str] | None = None) -> str:
    """What the geometry comparison found over all scenes: the disagreements per cause and comparison, and
    where most of each lie (``purposes``: scene -> what its file says it is for), errors beyond their bounds,
    and the worst errors."""
    purposes = purposes or {}
    mask = sum(r["mask_disagreements"] for r in geometry)
    sphere = sum(r["sphere_disagreements"] for r in geometry)
    image = sum(r["image_disagreements"] for r in geometry)
    beyond = [r for r in geometry if beyond_bounds(r)]
    count = sum(beyond_bounds(r) for r in beyond)
    return (
        f"Geometry was compared on {_count(len(geometry), 'scene')} "
        f"({_count(sum(r['pixels'] for r in geometry), 'pixel')}). "
        f"Through Mitsuba's intersection the hit mask differs at {_count(mask, 'pixel')} and the sphere "
        f"at {_count(sphere, 'pixel')}: {_by_cause(geometry, 2, 'unexplained_disagreements', purposes)}. "
        f"In Mitsuba's own render the sphere differs at {_count(image, 'pixel')}: "
        f"{_by_cause(geometry, 3, 'image_unexplained', purposes)}. "
        + (f"{_count(count, 'error')} {'lies' if count == 1 else 'lie'} beyond {'its' if count == 1 else 'their'} "
           f"bound, in {_names(beyond)}; "
           if beyond else "No z, normal, ray or position error lies beyond its bound; ")
        + f"the largest relative z error is {_worst(r['max_rel_z_error'] for r in geometry)}, "
        f"normal angle {_worst(r['max_normal_angle_deg'] for r in geometry)}° and "
        f"camera-ray angle {_worst(r['max_camera_ray_angle_deg'] for r in geometry)}°.\n"
    )


def shading_paragraph(shading: list[dict]) -> str:
    """What the shading comparison found, over all scenes it could compare."""
    compared = [r for r in shading if "skipped" not in r]
    skipped = [r for r in shading if "skipped" in r]
    constant = [r for r in compared if r["constant_image"]]
    tested = [r for r in compared if not r["constant_image"] and r["statistical_status"] != "not tested"]
    untested = [r for r in compared if not r["constant_image"] and r["statistical_status"] == "not tested"]
    passed = [r for r in tested if r["ztest_pass_fraction"] is not None and r["ztest_required_fraction"] is not None
              and r["ztest_pass_fraction"] >= r["ztest_required_fraction"]]
    rejected = [r for r in tested if r["negative_control_rejected"]]
    biases = finite(r["min_detectable_bias"] for r in tested)
    powers = sorted({r["ztest_power"] for r in tested if r["ztest_power"] is not None})
    targets = ", ".join(number_text(t) for t in sorted({r["target_bias"] for r in compared
                                                        if r["target_bias"] is not None})) or "n/a"
    grazing = sum(r["explained_grazing"] or 0 for r in compared)
    return (
        f"Shading was compared on {_count(len(compared), 'scene')}"
        + (f" ({number_text(len(skipped))} not expressible in Mitsuba: {_names(skipped)})" if skipped else "")
        + ". At pixel centres the largest error is "
        f"{_worst(r['deterministic_max_abs_error'] for r in compared)}; of "
        f"{_count(sum(r['pixels_beyond_bound'] or 0 for r in compared), 'pixel')} beyond the rounding bound, "
        f"{number_text(sum(r['explained_silhouette'] or 0 for r in compared))} lie within the primary hit's bound, "
        f"{number_text(sum(r['explained_shadow_boundary'] or 0 for r in compared))} within a shadow segment's"
        + (f", {number_text(grazing)} at a terminator" if grazing else "")
        + f", {number_text(sum(r['unexplained_pixels'] or 0 for r in compared))} are unexplained, and the largest "
        f"error elsewhere is {_worst(r['deterministic_max_abs_error_inner'] for r in compared)}. "
        f"The z-test passes on {number_text(len(passed))} of {_count(len(tested), 'scene')}"
        + ("" if len(passed) == len(tested) else f" (not on {_names([r for r in tested if r not in passed])})")
        + (f", sees a uniform scaling of {number_text(max(biases))} at power "
           f"{', '.join(number_text(p) for p in powers)}," if biases else "")
        + f" and rejects the negative control on {number_text(len(rejected))}"
        + (f"; {_count(len(constant), 'constant image')} compared exactly ({_names(constant)})" if constant else "")
        + f". Tested means seeing a uniform scaling of {targets}: "
        + (f"{_count(len(untested), 'scene')} not tested ({_names(untested)})" if untested else "no scene untested")
        + ".\n"
    )


def spectral_paragraph(spectral: dict) -> str:
    """Whether Figure 7's sphere is black in the spectral render (largest L* below ``BLACK_LIGHTNESS``), and how bright."""
    figure7 = [r for r in spectral["scenes"] if r["scene"].startswith("fig07")]
    if not figure7:
        return "Figure 7 was not rendered spectrally.\n"
    (r,) = figure7
    black = r["spectral_lit_lightness_max"] < BLACK_LIGHTNESS
    return (f"In the spectral render Figure 7's sphere is {'black' if black else 'not black'}: luminance up to "
            f"{number_text(r['spectral_lit_luminance_max'])}, L* {number_text(r['spectral_lit_lightness_max'])}.\n")


def _roundoff_text(unit_roundoff: object) -> str:
    if isinstance(unit_roundoff, dict):
        return ", ".join(f"{number_text(v)} in `{k}`" for k, v in unit_roundoff.items())
    return number_text(unit_roundoff)


def stability_paragraph(stability: dict) -> str:
    """Per numerics mode: wrong verdicts, non-finite outputs and the worst z error, with the case it came from."""
    cases = stability["cases"]
    parts = [f"Against exact arithmetic (unit roundoff {_roundoff_text(stability['unit_roundoff'])}), "
             f"over {_count(len(set(c['case'] for c in cases)), 'case')}:"]
    for numerics in sorted({n for n, _ in modes(cases)}):
        mine = [c for c in cases if c["numerics"] == numerics]
        wrong = sum(c["wrong_verdicts"] or 0 for c in mine)
        nonfinite = sum(c["nonfinite_outputs"] or 0 for c in mine)
        measured = [c for c in mine if c["max_rel_z_error"] is not None]
        if measured:
            worst = max(measured, key=lambda c: (math.isnan(c["max_rel_z_error"]), c["max_rel_z_error"]))
            worst_text = (f"its worst relative z error is {number_text(worst['max_rel_z_error'])} "
                          f"(`{worst['case']}`, `{worst['precision']}`)")
        else:
            worst_text = "no z error was measured"
        parts.append(f"`numerics = \"{numerics}\"` gives {_count(wrong, 'wrong hit/miss verdict')} away from the "
                     f"silhouette band and {_count(nonfinite, 'non-finite output value')}; {worst_text}.")
        ratios = [c["max_z_error_over_bound"] for c in mine if c.get("max_z_error_over_bound") is not None]
        if numerics == "stable" and ratios and stability.get("z_bound"):
            within = all(r <= 1 for r in ratios)
            parts.append(f"Its worst ratio of z error to the bound `{stability['z_bound']}` is "
                         f"{_worst(ratios)}, {'within' if within else 'BEYOND'} the bound"
                         + ("" if within else f" on {_count(sum(r > 1 for r in ratios), 'case and precision', 'cases and precisions')}")
                         + ".")
    return " ".join(parts) + "\n"


def convergence_paragraph(convergence: dict) -> str:
    """Whether each scene's ground truth has converged (its S against 2S RMSE below every plotted RMSE), and the machine."""
    scenes = convergence["scenes"]
    samples = sorted({s["ground_truth_samples"] for s in scenes}, key=str)
    below, not_below = [], []
    for scene in scenes:
        errors = finite(p["rmse"] for p in scene["points"])
        check = scene["s_vs_2s_rmse"]
        if check is not None and errors and check < min(errors):
            below.append(check / min(errors))
        else:
            smallest = number_text(min(errors)) if errors else "n/a"
            not_below.append(f"`{scene['scene']}` ({number_text(check)} against {smallest})")
    side = number_text(convergence["resolution"])
    text = (f"The study renders at {side} pixels on the longer side, where fixed costs dominate the timings. "
            f"The ground truth, our own render, uses S = {', '.join(number_text(n) for n in samples)}; "
            "its RMSE between S and 2S "
            f"is below the smallest plotted RMSE on {number_text(len(below))} of {_count(len(scenes), 'scene')}")
    if below:
        text += f" (at most {number_text(max(below))} of it)"
    if not_below:
        text += f", and NOT on {', '.join(not_below)}"
    return text + f". Timings were measured on {machine_text(convergence['machine'])}.\n"


def equal_error_paragraph(convergence: dict) -> str:
    """Per scene, the fastest method to the error every method reaches."""
    parts = []
    for scene in convergence["scenes"]:
        target, fastest = equal_error(scene["points"])
        timed = {label: p["seconds"] for label, p in fastest.items() if p is not None}
        if target is None or not timed:
            continue
        label = min(timed, key=timed.get)
        parts.append(f"on `{scene['scene']}`, {label} reaches an RMSE of {number_text(target)} first, "
                     f"in {number_text(timed[label])} s")
    if not parts:
        return "No method pair reached a common error.\n"
    return "At equal error, " + "; ".join(parts) + ".\n"


def _span(values) -> str:
    """The smallest and largest of ``values``, as one number where they agree."""
    low, high = min(values), max(values)
    return number_text(low) if number_text(low) == number_text(high) else f"{number_text(low)}–{number_text(high)}"


def _equal_work(bench: dict) -> tuple[list[str], dict, dict, str]:
    """The scenes with equal-work rows of Mitsuba and of the NumPy backend (float64), those rows by scene, and
    the image size in words."""
    equal = [r for r in bench["throughput"] if r["equal_work"]]
    mitsuba = {r["scene"]: r for r in equal if r["renderer"] == "mitsuba"}
    numpy = {r["scene"]: r for r in equal if r["renderer"] == "reference" and r["variant"] == "numpy float64"}
    scenes = [name for name in bench["scenes"] if name in mitsuba and name in numpy]
    side = bench["resolution"]
    square = {r["camera_rays"] for r in equal} == {side * side}
    return scenes, mitsuba, numpy, (f"{number_text(side)} × {number_text(side)}" if square
                                    else f"{number_text(side)}-pixel")


def bench_paragraph(bench: dict, purposes: dict[str, str] | None = None) -> str:
    """What equal work means, the rays each side traces, the resolution and scenes, the equal-work ratios with
    their spread, the drjit backend's warm ratios and cold compile, the targets, and the machine."""
    purposes = purposes or {}
    rows = bench["throughput"]
    scenes, mitsuba, numpy, size = _equal_work(bench)
    named = ", ".join(f"`{name}`" + (f" ({purposes[name]})" if purposes.get(name) else "") for name in scenes)
    text = (f"The benchmark renders {size} images at one sample per pixel of {named}. Equal work means the same "
            "image, every light at each pixel centre with shadows, not the same rays: Mitsuba's row runs our "
            "`all_lights` integrator, which traces a shadow ray for every hit and light, where the reference "
            "traces one only where n·l > 0 (" + "; ".join(
                f"`{name}`: {number_text(numpy[name]['shadow_rays'])} against {number_text(mitsuba[name]['shadow_rays'])}, "
                f"{number_text(100 * (mitsuba[name]['shadow_rays'] / numpy[name]['shadow_rays'] - 1), 2)} % more"
                for name in scenes if numpy[name]["shadow_rays"]) + "). ")
    text += ("On equal work Mitsuba takes " + "; ".join(
        f"{number_text(mitsuba[name]['reference_speedup'])} of the NumPy backend's time on `{name}` (from "
        f"{number_text((mitsuba[name]['reference_speedup_spread'] or (None, None))[0])} to "
        f"{number_text((mitsuba[name]['reference_speedup_spread'] or (None, None))[1])})" for name in scenes)
        + f", over {_count(mitsuba[scenes[0]]['rounds'], 'interleaved round')}. " if scenes else "")
    drjit = [r for r in rows if str(r["variant"]).startswith("drjit ") and r["speedup_over_mitsuba"] is not None]
    if drjit:
        cold = [r for r in drjit if r["cold_compile_seconds"] is not None and r["seconds"]]
        text += (f"With its kernel cache warm, the drjit backend is {_span([r['speedup_over_mitsuba'] for r in drjit])} "
                 "times as fast as Mitsuba")
        text += (f"; with it empty, its compile alone takes "
                 f"{_span([r['cold_compile_seconds'] / r['seconds'] for r in cold])} times one warm render "
                 "(cold and warm times side by side in the table). " if cold else ". ")
    targets = bench["targets"]
    met = [t for t in targets if str(t["status"]).lower() in ("pass", "passed", "met", "ok")]
    short = [t for t in targets if t not in met]
    text += f"The benchmark met {number_text(len(met))} of its {_count(len(targets), 'target')}"
    text += "." if not short else "; short: " + "; ".join(
        f"{t['name']} ({number_text(t['value'])}, required {required_text(t)}"
        + (f": {t['note']})" if t.get("note") else ")") for t in short) + "."
    after = bench.get("load_average_after")
    return (text + f" Measured on {machine_text(bench['machine'])}"
            + (f"; load average {number_text(after)} when the throughput rounds ended" if after is not None else "")
            + ".\n")


def bench_summary(bench: dict) -> str:
    """The paper's benchmark sentences: equal work and the rays each side traces, the resolution and scenes, the
    equal-work ratios with their spread, and the drjit backend's warm ratios beside its cold compile."""
    rows = bench["throughput"]
    scenes, mitsuba, numpy, size = _equal_work(bench)
    if not scenes:
        return "The benchmark has no equal-work rows.\n"
    traced = [n for n in scenes if numpy[n]["shadow_rays"]]
    more = _listed([number_text(100 * (mitsuba[n]['shadow_rays'] / numpy[n]['shadow_rays'] - 1), 2) for n in traced])
    ratios = _listed([f"{number_text(mitsuba[n]['reference_speedup'])} ("
                      f"{_span(mitsuba[n]['reference_speedup_spread'] or [mitsuba[n]['reference_speedup']])})"
                      for n in scenes])
    text = (f"On {size} images of {_listed([f'`{n}`' for n in scenes])}, equal work means the same image, every "
            "light at each pixel centre with shadows, not the same rays: Mitsuba's row runs our `all_lights`, which "
            f"traces {more} % more shadow rays than the reference{' respectively' if len(traced) > 1 else ''}, "
            f"and takes {ratios} of the NumPy backend's time, over "
            f"{_count(mitsuba[scenes[0]]['rounds'], 'interleaved round')}.")
    drjit = [r for r in rows if str(r["variant"]).startswith("drjit ") and r["speedup_over_mitsuba"] is not None]
    cold = [r for r in drjit if r["cold_compile_seconds"] is not None and r["seconds"]]
    if drjit:
        text += (f" With a warm kernel cache the drjit backend is {_span([r['speedup_over_mitsuba'] for r in drjit])} "
                 "times as fast as Mitsuba")
        text += (f"; with an empty one its compile alone takes {_span([r['cold_compile_seconds'] / r['seconds'] for r in cold])} "
                 "times a warm render." if cold else ".")
    return text + "\n"


def mutants_paragraph(classes: dict[str, dict]) -> str:
    """How many mutants the checks reject, how many are equivalent, and which are blind spots."""
    if not classes:
        return "No mutant was run.\n"
    kinds = {kind: [n for n, c in classes.items() if c["class"] == kind] for kind in ("rejected", "equivalent",
                                                                                      "blind spot")}
    blind = kinds["blind spot"]
    return (f"Of {_count(len(classes), 'mutant')}, {number_text(len(kinds['rejected']))} "
            f"{'is' if len(kinds['rejected']) == 1 else 'are'} rejected by some scene, "
            f"{number_text(len(kinds['equivalent']))} equivalent, "
            + (f"{_count(len(blind), 'blind spot')}: {', '.join(f'`{n}`' for n in blind)}" if blind
               else "none a blind spot") + ".\n")
