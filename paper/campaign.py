"""The campaign's tables and paragraphs for the paper and docs/campaign.md, from ``raycast campaign --json``.

Every number comes from the summary the campaign writes
(:func:`validation.campaign.report.summary`); a field it lacks ends ``make
paper`` with one line naming the file and the field.
"""

from __future__ import annotations

from .records import DataError

#: The summary's fields the paper reads.
FIELDS = ("seed", "scenes", "checks", "ratios", "mean_seconds", "coverage", "failures", "runs", "mutants", "variant")
#: The cluster the estimate is made for.
CLUSTER_WORKERS, CLUSTER_SCENES = 100, 100_000


def checked(raw, source: str) -> dict:
    """``raw`` if it holds every field of :data:`FIELDS`, else a :class:`DataError`."""
    if not isinstance(raw, dict):
        raise DataError(source, "", "must be a JSON object (raycast campaign --json)")
    for name in FIELDS:
        if name not in raw:
            raise DataError(source, name, "missing field")
    return raw


def _ratio(value) -> str:
    return "—" if value is None else f"{value:.3g}"


def checks_table(doc: dict) -> str:
    """Verdicts per check, the worst error over its bound, the scenes within a tenth of it, and seconds per scene."""
    lines = ["| Check | pass | fail | not tested | crash | worst error / bound | scenes ≥ 0.1 of the bound | "
             "seconds per scene |", "|:--|--:|--:|--:|--:|--:|--:|--:|"]
    for check, counts in doc["checks"].items():
        ratio = doc["ratios"].get(check, {})
        lines.append(f"| `{check}` | {counts['pass']} | {counts['fail']} | {counts['not tested']} | {counts['crash']} | "
                     f"{_ratio(ratio.get('max'))} | {ratio.get('at_least_a_tenth', 0)} | "
                     f"{doc['mean_seconds'].get(check) or 0:.2f} |")
    return "\n".join(lines) + "\n"


def coverage_table(doc: dict) -> str:
    """Scenes holding each feature and special value of the generator, and how many of them failed."""
    from validation.campaign.generator import FEATURES

    lines = ["| Feature | Meaning | Scenes | Failing |", "|:--|:--|--:|--:|"]
    for feature, counts in doc["coverage"].items():
        lines.append(f"| `{feature}` | {FEATURES.get(feature, '')} | {counts['scenes']} | {counts['failing']} |")
    return "\n".join(lines) + "\n"


def mutants_table(doc: dict) -> str:
    """Per mutant of validation/mutants.py, how many of the first scenes reject it, and by which check."""
    if not doc["mutants"]:
        return "*The campaign was not run on the mutants.*\n"
    lines = ["| Mutant | Scenes | Rejecting | First rejecting scene | Rejecting, by check |", "|:--|--:|--:|--:|:--|"]
    for name, row in doc["mutants"].items():
        by_check = ", ".join(f"{c} {n}" for c, n in sorted(row["by_check"].items())) or "—"
        first = "—" if row["first_rejecting"] is None else row["first_rejecting"]
        lines.append(f"| `{name}` | {row['scenes']} | {row['rejecting']} | {first} | {by_check} |")
    return "\n".join(lines) + "\n"


def failures_table(doc: dict) -> str:
    """Each failing or crashed (scene, check) with its message and its shrunk scene's file."""
    if not doc["failures"]:
        return f"No check failed and no scene crashed on the {doc['scenes']} scenes.\n"
    lines = ["| Scene | Check | Verdict | Message | Shrunk scene |", "|--:|:--|:--|:--|:--|"]
    for f in doc["failures"]:
        name = f"{f['check'] if f['verdict'] == 'fail' else 'crash'}-{f['index']}.toml"
        message = f["message"].replace("|", "\\|")[:240]
        lines.append(f"| {f['index']} | `{f['check']}` | {f['verdict']} | {message} | `failures/{name}` |")
    return "\n".join(lines) + "\n"


def _reference(run: dict) -> bool:
    """Whether a run was a pass over reference scenes alone (a run recorded before the database said so: no)."""
    return run.get("mutants") == [""]


def _rates(doc: dict, workers: int) -> list[float]:
    """The reference passes' scenes per second on ``workers`` workers, sorted."""
    return sorted(r["scenes_per_second"] for r in doc["runs"]
                  if r["workers"] == workers and r["scenes_per_second"] and _reference(r))


def speed_paragraph(doc: dict) -> str:
    """Scenes per second at 1 and 2 workers here, and what a 100-worker cluster would take for 100,000 scenes.

    Only passes over reference scenes count: a mutant pass reruns scenes
    whose Dr.Jit kernels are compiled and cached already, several times
    faster than a fresh scene, which compiles its own, as a cluster's workers
    would, per scene shape.
    """
    parts, missing, per_worker = [], [], []
    for workers in (1, 2):
        rates = _rates(doc, workers)
        name = f"{workers} worker{'s' if workers > 1 else ''}"
        if not rates:
            missing.append(name)
            continue
        span = f"{rates[0]:.2f}" if len(rates) == 1 else f"{rates[0]:.2f} to {rates[-1]:.2f}"
        parts.append(f"{span} scenes per second on {name}")
        per_worker += [rates[0] / workers, rates[-1] / workers]
    unknown = sum(1 for r in doc["runs"] if r.get("mutants") is None)
    left_out = "mutant passes, on scenes whose Dr.Jit kernels are compiled already, left out" + (
        f", and {unknown} older run{'s' if unknown > 1 else ''} of unknown pass" if unknown else "")
    if not parts:
        return f"*Scenes per second not measured: no run is known to be a pass over reference scenes ({left_out}).*\n"
    text = (f"On this 2-core machine, shared with other work, passes over reference scenes ran {' and '.join(parts)}"
            f"{', none on ' + missing[0] if missing else ''} (wall time, the cluster's start included; "
            f"{left_out}).")
    if per_worker:
        low, high = min(per_worker), max(per_worker)
        hours = [CLUSTER_SCENES / (rate * CLUSTER_WORKERS) / 3600 for rate in (high, low)]
        span = f"{hours[0]:.1f}" if low == high else f"{hours[0]:.1f} to {hours[1]:.1f}"
        text += (f" A fresh scene compiles its kernels, as a cluster's workers would: at "
                 f"{low:.2f}{'' if low == high else f' to {high:.2f}'} scenes per second per worker, "
                 f"{CLUSTER_WORKERS} workers would run {CLUSTER_SCENES:,} scenes in {span} hours.")
    return text + "\n"


def summary_paragraph(doc: dict) -> str:
    """The campaign in a few sentences: scenes, checks, failures, bounds approached, mutants rejected."""
    failing = {f["index"] for f in doc["failures"] if f["verdict"] == "fail"}
    crashed = {f["index"] for f in doc["failures"] if f["verdict"] == "crash"}
    tight = [c for c, r in doc["ratios"].items() if r.get("max") is not None and r["max"] >= 0.1]
    loose = [c for c, r in doc["ratios"].items() if r.get("max") is not None and r["max"] < 0.1]
    text = (f"`raycast campaign` drew {doc['scenes']:,} scenes from seed {doc['seed']} and ran {len(doc['checks'])} "
            f"checks on each (Mitsuba variant `{doc['variant']}`): {len(failing)} scenes failed a check and "
            f"{len(crashed)} crashed their worker.")
    if tight:
        text += " The error reached at least a tenth of its bound in " + ", ".join(f"`{c}`" for c in tight) + "."
    if loose:
        text += " It stayed below a tenth in " + ", ".join(f"`{c}`" for c in loose) + "."
    if doc["mutants"]:
        rejected = [m for m, r in doc["mutants"].items() if r["rejecting"]]
        counts = sorted({r["scenes"] for r in doc["mutants"].values()})
        span = f"{counts[0]:,}" if len(counts) == 1 else f"{counts[0]:,} to {counts[-1]:,}"
        text += (f" Of the {len(doc['mutants'])} mutants of `validation/mutants.py`, each run on the first {span} "
                 f"scenes, {len(rejected)} were rejected.")
        for name, r in doc["mutants"].items():
            if not r["rejecting"]:
                text += f" No scene of {r['scenes']:,} rejected `{name}`, argued equivalent there."
    return text + "\n"


def files_names() -> list[str]:
    """The names of :func:`files`, for ``paper.generate.PARTS``."""
    return ["campaign_summary.md", "campaign_checks.md", "campaign_coverage.md", "campaign_mutants.md",
            "campaign_failures.md", "campaign_speed.md"]


def files(doc: dict) -> dict[str, str]:
    """The generated files: name -> Markdown."""
    return {"campaign_summary.md": summary_paragraph(doc), "campaign_checks.md": checks_table(doc),
            "campaign_coverage.md": coverage_table(doc), "campaign_mutants.md": mutants_table(doc),
            "campaign_failures.md": failures_table(doc), "campaign_speed.md": speed_paragraph(doc)}
