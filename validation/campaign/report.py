"""The campaign's report, ``DIR/report.md`` and ``DIR/report.html``, and its summary (``--json``), from the database.

Counts per check and verdict; the error over its bound per check (a
histogram of ``log10(error / bound)``: a bound is sound where nothing passes
1, and tight where something reaches a tenth of it); the worst scenes with
``validate``'s report pictures; the coverage table of the generator's
features; scenes per second of each run; and, where the campaign ran on the
mutants of :mod:`validation.mutants`, how many of the first scenes reject each.
"""

from __future__ import annotations

import html
import json
import math
import sqlite3
from pathlib import Path

from ..records import write_text
from .checks import CHECKS, CRASH, FAIL, NOT_TESTED, PASS, VERDICTS
from .generator import FEATURES

#: Worst scenes shown with pictures, per check that makes them.
WORST = 3
#: The checks whose outcomes carry validate's report pictures.
PICTURED = ("geometry", "shading")


def summary(connection: sqlite3.Connection, seed: int) -> dict:
    """The campaign's numbers: verdict counts per check, ratios, coverage, runs, mutants, failures (JSON-ready)."""
    q = connection.execute
    scenes = q("SELECT COUNT(*) FROM scenes WHERE mutant = '' AND seed = ?", (seed,)).fetchone()[0]
    checks = [c for (c,) in q("SELECT DISTINCT check_name FROM results WHERE mutant = '' AND seed = ? ORDER BY "
                              "check_name", (seed,))]
    order = [c for c in CHECKS if c in checks] + [c for c in checks if c not in CHECKS]
    counts = {c: {v: 0 for v in VERDICTS} for c in order}
    for check, verdict, n in q("SELECT check_name, verdict, COUNT(*) FROM results WHERE mutant = '' AND seed = ? "
                               "GROUP BY check_name, verdict", (seed,)):
        counts[check][verdict] = n
    ratios = {c: {"max": None, "at_least_a_tenth": 0, "beyond": 0, "with_bound": 0} for c in order}
    for check, worst, tenth, beyond, n in q(
            "SELECT check_name, MAX(ratio), SUM(ratio >= 0.1), SUM(ratio > 1), COUNT(ratio) FROM results "
            "WHERE mutant = '' AND seed = ? GROUP BY check_name", (seed,)):
        ratios[check] = {"max": worst, "at_least_a_tenth": tenth or 0, "beyond": beyond or 0, "with_bound": n}
    seconds = {c: s for c, s in q("SELECT check_name, AVG(seconds) FROM results WHERE mutant = '' AND seed = ? "
                                  "GROUP BY check_name", (seed,))}
    coverage = {f: {"scenes": 0, "failing": 0} for f in FEATURES}
    for feature, n, failing in q(
            "SELECT f.feature, COUNT(*), SUM(EXISTS (SELECT 1 FROM results r WHERE r.mutant = f.mutant AND "
            "r.seed = f.seed AND r.idx = f.idx AND r.verdict IN ('fail', 'crash'))) FROM features f "
            "WHERE f.mutant = '' AND f.seed = ? GROUP BY f.feature", (seed,)):
        coverage[feature] = {"scenes": n, "failing": failing or 0}
    failures = [{"index": i, "check": c, "verdict": v, "message": m} for i, c, v, m in q(
        "SELECT idx, check_name, verdict, message FROM results WHERE mutant = '' AND seed = ? AND verdict IN "
        "('fail', 'crash') ORDER BY idx, check_name", (seed,))]
    runs = [{"workers": w, "scenes": n, "seconds": s, "scenes_per_second": n / s if s else None,
             "mutants": None if m is None else json.loads(m)}
            for w, n, s, m in q("SELECT workers, scenes, seconds, mutants FROM runs WHERE scenes > 0 ORDER BY run")]
    mutants = {}
    for mutant, n, rejecting, first in q(
            "SELECT s.mutant, COUNT(*), SUM(EXISTS (SELECT 1 FROM results r WHERE r.mutant = s.mutant AND "
            "r.seed = s.seed AND r.idx = s.idx AND r.verdict = 'fail')), MIN(CASE WHEN EXISTS (SELECT 1 FROM "
            "results r WHERE r.mutant = s.mutant AND r.seed = s.seed AND r.idx = s.idx AND r.verdict = 'fail') "
            "THEN s.idx END) FROM scenes s WHERE s.mutant != '' AND s.seed = ? GROUP BY s.mutant", (seed,)):
        by_check = dict(q("SELECT check_name, COUNT(*) FROM results WHERE mutant = ? AND seed = ? AND verdict = "
                          "'fail' GROUP BY check_name", (mutant, seed)).fetchall())
        mutants[mutant] = {"scenes": n, "rejecting": rejecting or 0, "first_rejecting": first, "by_check": by_check}
    meta = {k: json.loads(v) for k, v in q("SELECT key, value FROM campaign")}
    return {"seed": seed, "scenes": scenes, "generator_version": meta.get("generator_version"),
            "versions": meta.get("versions"), "variant": meta.get("variant"), "checks": counts, "ratios": ratios,
            "mean_seconds": seconds, "coverage": coverage, "failures": failures, "runs": runs, "mutants": mutants}


def _table(headers, rows) -> list:
    return [("table", headers, [[str(c) for c in row] for row in rows])]


def _pass(mutants) -> str:
    """A run's pass in words: ``reference``, ``mutants`` or ``unknown``."""
    if mutants is None:
        return "unknown"
    return "reference" if list(mutants) == [""] else "mutants" if "" not in mutants else "reference and mutants"


def _ratio_text(value) -> str:
    return "—" if value is None else f"{value:.3g}"


def blocks(doc: dict, pictures: dict) -> list:
    """The report as blocks (``("h", text)``, ``("p", text)``, ``("table", headers, rows)``, ``("img", src, alt)``)."""
    out = [("h1", f"raycast campaign: seed {doc['seed']}, {doc['scenes']} scenes"),
           ("p", f"Mitsuba variant {doc['variant']}; versions: "
                 + ", ".join(f"{k} {v}" for k, v in (doc["versions"] or {}).items())
                 + f"; generator version {doc['generator_version']} (validation/campaign/generator.py).")]
    out += [("h2", "Verdicts per check")]
    out += _table(["check", *VERDICTS, "mean seconds"],
                  [[c, *(n[v] for v in VERDICTS), f"{doc['mean_seconds'].get(c) or 0:.3f}"]
                   for c, n in doc["checks"].items()])
    out += [("h2", "Error over bound"),
            ("p", "Per check, the worst error over its bound, and how many scenes reach a tenth of it (tight) or "
                  "pass 1 (a failure)."), ("img", "report_ratios.png", "log10(error / bound) per check")]
    out += _table(["check", "scenes with a bound", "worst error / bound", "scenes >= 0.1", "scenes > 1"],
                  [[c, r["with_bound"], _ratio_text(r["max"]), r["at_least_a_tenth"], r["beyond"]]
                   for c, r in doc["ratios"].items()])
    out += [("h2", "Failures")]
    if doc["failures"]:
        out += _table(["scene", "check", "verdict", "message", "shrunk scene"],
                      [[f["index"], f["check"], f["verdict"], f["message"][:300],
                        f"failures/{f['check'] if f['verdict'] == FAIL else 'crash'}-{f['index']}.toml"]
                       for f in doc["failures"]])
    else:
        out += [("p", "None.")]
    out += [("h2", "Worst scenes")]
    for (check, index), names in pictures.items():
        out += [("h3", f"{check}, scene {index}")] + [("img", f"pictures/{n}", n) for n in names]
    out += [("h2", "Coverage"), ("p", "Scenes holding each feature or special value of the generator.")]
    out += _table(["feature", "meaning", "scenes", "failing"],
                  [[f, FEATURES.get(f, ""), c["scenes"], c["failing"]] for f, c in doc["coverage"].items()])
    out += [("h2", "Scenes per second")]
    out += [("p", "Each pass of a command over its scenes, the reference's or the mutants' (a mutant pass reruns "
                  "scenes whose kernels are compiled already, so only the reference's passes measure fresh scenes; "
                  "'unknown': a run recorded before the database said which).")]
    out += _table(["run", "pass", "workers", "scenes", "seconds", "scenes per second"],
                  [[k + 1, _pass(r.get("mutants")), r["workers"], r["scenes"], f"{r['seconds']:.1f}",
                    _ratio_text(r["scenes_per_second"])] for k, r in enumerate(doc["runs"])])
    if doc["mutants"]:
        out += [("h2", "Mutants"), ("p", "Each mutant of validation/mutants.py run on the first scenes: how many "
                                         "reject it (a check fails).")]
        out += _table(["mutant", "scenes", "rejecting", "first rejecting scene", "by check"],
                      [[m, r["scenes"], r["rejecting"], "—" if r["first_rejecting"] is None else r["first_rejecting"],
                        ", ".join(f"{c} {n}" for c, n in sorted(r["by_check"].items())) or "—"]
                       for m, r in doc["mutants"].items()])
    return out


def markdown(blocks_: list) -> str:
    lines = []
    for block in blocks_:
        kind = block[0]
        if kind.startswith("h"):
            lines += ["#" * int(kind[1]) + " " + block[1], ""]
        elif kind == "p":
            lines += [block[1], ""]
        elif kind == "img":
            lines += [f"![{block[2]}]({block[1]})", ""]
        else:
            headers, rows = block[1], block[2]
            lines += ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
            lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows] + [""]
    return "\n".join(lines)


def to_html(blocks_: list, title: str) -> str:
    body = []
    for block in blocks_:
        kind = block[0]
        if kind.startswith("h"):
            body.append(f"<{kind}>{html.escape(block[1])}</{kind}>")
        elif kind == "p":
            body.append(f"<p>{html.escape(block[1])}</p>")
        elif kind == "img":
            body.append(f'<img src="{html.escape(block[1])}" alt="{html.escape(block[2])}" style="max-width:32%">')
        else:
            head = "".join(f"<th>{html.escape(h)}</th>" for h in block[1])
            rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in block[2])
            body.append(f"<table border=1 cellspacing=0 cellpadding=3><tr>{head}</tr>{rows}</table>")
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title></head>"
            f"<body>\n" + "\n".join(body) + "\n</body></html>\n")


def ratio_plot(connection: sqlite3.Connection, seed: int, path: Path) -> None:
    """Histograms of ``log10(error / bound)`` per check, with the lines at a tenth and at 1."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from reference.output import atomic_path

    data = {}
    for check, ratio in connection.execute("SELECT check_name, ratio FROM results WHERE mutant = '' AND seed = ? "
                                           "AND ratio > 0", (seed,)):
        data.setdefault(check, []).append(math.log10(ratio))
    fig, axes = plt.subplots(1, max(1, len(data)), figsize=(3.2 * max(1, len(data)), 2.6), squeeze=False)
    for axis, (check, values) in zip(axes[0], sorted(data.items())):
        axis.hist(values, bins=np.linspace(min(-6, min(values)), max(1, max(values)), 30), color="#4477aa")
        axis.axvline(-1, color="#999999", linestyle="--", linewidth=1)
        axis.axvline(0, color="#cc3311", linewidth=1)
        axis.set_title(check, fontsize=9)
        axis.set_xlabel("log10(error / bound)", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def worst_scenes(connection: sqlite3.Connection, seed: int) -> list[tuple[str, int]]:
    """Per pictured check, the scenes that fail, else those nearest their bound (at most :data:`WORST`)."""
    chosen = []
    for check in PICTURED:
        rows = connection.execute(
            "SELECT idx FROM results WHERE mutant = '' AND seed = ? AND check_name = ? AND verdict IN ('pass', "
            "'fail') ORDER BY verdict = 'fail' DESC, ratio DESC LIMIT ?", (seed, check, WORST)).fetchall()
        chosen += [(check, i) for (i,) in rows]
    return chosen


def write_report(out: Path, connection: sqlite3.Connection, client, settings) -> dict:
    """``out/report.md``, ``out/report.html``, their plot and pictures (rendered on the cluster of ``client``, or
    here where it is ``None``); the summary, ``out/summary.json``."""
    from ..report_pictures import write_scene
    from .worker import scene_pictures

    doc = summary(connection, settings.seed)
    ratio_plot(connection, settings.seed, out / "report_ratios.png")
    pictures = {}
    wanted = worst_scenes(connection, settings.seed)
    futures = [client.submit(scene_pictures, settings, index, check, pure=False) if client else None
               for check, index in wanted]
    for (check, index), future in zip(wanted, futures):
        try:  # without a client (a recheck run here), in this process
            result = future.result() if future is not None else scene_pictures(settings, index, check)
        except Exception:  # noqa: BLE001  (a scene that crashes its worker has no pictures; its row says so)
            result = None
        if result is not None:
            pictures[(check, index)], _ = write_scene(out / "pictures", f"{check}-{index}", result)
    parts = blocks(doc, pictures)
    write_text(out / "report.md", markdown(parts))
    write_text(out / "report.html", to_html(parts, f"raycast campaign, seed {settings.seed}"))
    write_text(out / "summary.json", json.dumps(doc, indent=2) + "\n")
    return doc


__all__ = ["summary", "write_report", "PASS", "FAIL", "NOT_TESTED", "CRASH"]
