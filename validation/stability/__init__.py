"""``raycast stability``: both ``numerics`` modes, both precisions, against exact arithmetic.

Each case of :mod:`validation.stability.cases` is rendered (and its ray fan
sent through the hit functions) for ``numerics`` in ``report``/``stable`` and
``precision`` in ``float32``/``float64``, and compared with the exact answer
of :mod:`validation.stability.exact` on the same stored inputs
(:mod:`validation.stability.measure` defines every figure). Writes, under
``--report DIR`` (default ``out/stability``):

- ``stability.md``: the table, per case, mode and precision, and the peers' table: other projects'
  ray/sphere cases (:mod:`.peer_cases`) through our two forms and the peers' formulations
  (:mod:`.peers`), worst ulps and wrong verdicts per case, formulation and precision;
- ``stability.json`` (or ``--json FILE``): the same rows, flat: one
  :data:`DOCUMENT` whose ``cases`` are :data:`CASE` rows; ``null`` where a
  value is not defined (no ray to compare, or an input with no exact answer);
- ``stability_z_error.png``: worst relative z error against distance/radius.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..bounds import UNIT_ROUNDOFF
from ..measure import MACHINE, describe, machine
from ..records import FLAG, LIST, NUMBER, OBJECT, TEXT, Field, Schema, write_json
from .cases import cases
from .measure import BAND, exact_truth, far_sweep, measure
from . import peer_cases, peers
from .writers import markdown_table, write_markdown, write_plot

#: The stable mode's z bound: ``|z - z*|/z* <= Z_BOUND * u`` on the stored inputs, outside the silhouette
#: band. It replaces ``4 u kappa`` (kappa: the exact condition number of z), which it undercuts everywhere,
#: since ``kappa >= 2``. It is the contract the README states; a priori the stable hit now does better,
#: ``u`` (half an ulp: z is rounded once from pairs, :func:`reference.equations.hit.hit_stable`), which
#: ``tests/test_peer_cases.py`` asserts on the peers' cases.
Z_BOUND = 5.0
#: The stable mode's normal bound: ``angle <= u * min(NORMAL_BOUND * kappa_n, NORMAL_CAP)`` radians
#: (kappa_n: the normal's condition number, ~ distance/r). The cap is a priori: the offset ``P - centre``
#: is a few roundoffs of ``r`` whatever the distance, and the normalisation adds one per component.
NORMAL_BOUND = 2.0
NORMAL_CAP = 8.0
#: The stable mode's shading bound, per pixel and channel:
#: ``|I - I*| / max I* <= SHADING_BOUND * u * (1 + k) * kappa_n`` (``k`` the specular exponent),
#: except where the sum over lights overflows before the dynamic-range scale (it saturates).
SHADING_BOUND = 2.0
#: Distances/radius of the plot's sweep.
SWEEP_RATIOS = tuple(float(x) for x in np.logspace(0.5, 10, 20))
MODES = ("report", "stable")
PRECISIONS = ("float32", "float64")

#: The document of ``raycast stability --json``.
DOCUMENT = Schema("raycast stability --json", (
    Field("machine", OBJECT, MACHINE.record),
    Field("unit_roundoff", OBJECT, "u per precision: {float32, float64}"),
    Field("silhouette_band", TEXT, "the band where verdicts are not counted, in words"),
    Field("bounds", OBJECT, "the stable mode's bounds in words: {z, normal, shading}"),
    Field("resolution", NUMBER, "R of the R x R case images"),
    Field("cases", LIST, "one CASE row per case, mode and precision"),
    Field("peers", LIST, "one PEER row per peer case, precision and formulation"),
))
#: One peer case, precision and formulation of :data:`DOCUMENT` (:mod:`validation.stability.peers`).
PEER = Schema("one peer row of raycast stability --json", (
    Field("group", TEXT, "the peer case's name (validation.stability.peer_cases)"),
    Field("repository", TEXT, "where the case comes from"),
    Field("path", TEXT, "the file there"),
    Field("test", TEXT, "the test's name there (empty for a book's example)"),
    Field("what", TEXT, "what the case does"),
    Field("precision", TEXT, "float32 or float64"),
    Field("formulation", TEXT, "report, stable, or a peer's formulation"),
    Field("max_ulps", NUMBER, "worst |z - z*| in ulps of z*, outside the silhouette band (null: no hit)"),
    Field("wrong_verdicts", NUMBER, "hit/miss verdicts unlike the exact ones, outside the band"),
    Field("band_disagreements", NUMBER, "verdicts unlike the exact ones inside the band (owed by no one)"),
    Field("rays", NUMBER, "rays of the case in this precision"),
    Field("best_peer_ulps", NUMBER, "the least max_ulps of the peers' formulations on the case"),
    Field("note", TEXT, "the stable form against the best peer, in words"),
))
#: One case, ``numerics`` mode and precision of :data:`DOCUMENT`.
CASE = Schema("one case row of raycast stability --json", (
    Field("case", TEXT, "the case's name (validation.stability.cases)"),
    Field("reason", TEXT, "why the case is stiff"),
    Field("numerics", TEXT, "report or stable"),
    Field("precision", TEXT, "float32 or float64"),
    Field("max_rel_z_error", NUMBER, "worst |z - z*|/z* outside the silhouette band"),
    Field("wrong_verdicts", NUMBER, "hit/miss verdicts unlike the exact ones, outside the band"),
    Field("max_normal_angle_deg", NUMBER, "worst angle between the normal and the exact one, degrees"),
    Field("max_shading_rel_error", NUMBER, "worst |I - I*| / max I* per pixel and channel"),
    Field("nonfinite_outputs", NUMBER, "NaN or infinite values among z, normals and pixels"),
    Field("seconds", NUMBER, "the mode's own run time (render plus fan)"),
    Field("rays_compared", NUMBER, "rays compared with the exact answer"),
    Field("max_z_error_over_bound", NUMBER, "worst z error over Z_BOUND u (above 1: beyond)"),
    Field("max_normal_error_over_bound", NUMBER, "worst normal angle over u min(NORMAL_BOUND kappa_n, NORMAL_CAP)"),
    Field("max_shading_error_over_bound", NUMBER, "worst shading error over SHADING_BOUND u (1 + k) kappa_n"),
    Field("saturates", FLAG, "the sum over lights overflows the precision before the scale: no shading bound"),
))


def run(resolution: int = 24, progress: bool = False):
    """All rows, and the far-sphere sweep for the plot: ``(rows, sweep)``."""
    rows = []
    work = [(case, precision) for case in cases(resolution) for precision in PRECISIONS]
    for case, precision in tqdm(work, desc="stability", disable=not progress, file=sys.stderr):
        truth = exact_truth(case, precision)
        u = UNIT_ROUNDOFF[precision]
        for numerics in MODES:
            row, errors = measure(case, numerics, precision, truth)
            row["rays_compared"] = int(errors.z.size) if truth is not None else None
            row["max_z_error_over_bound"] = _worst_ratio(errors.z, z_bound(u, errors.condition))
            row["max_normal_error_over_bound"] = _worst_ratio(
                np.radians(errors.angle), normal_bound(u, errors.normal_condition))
            k = case.scene.camera.specular_exponent
            row["max_shading_error_over_bound"] = _worst_ratio(
                errors.shading, SHADING_BOUND * u * (1 + k) * errors.shading_normal_condition)
            row["saturates"] = precision in case.saturates
            rows.append(CASE.check(row))
    sweep = {}
    for precision in PRECISIONS:
        for numerics, points in far_sweep(precision, SWEEP_RATIOS).items():
            sweep[(numerics, precision)] = points
    return rows, sweep, peer_rows()


def peer_rows(which=None) -> list[dict]:
    """The peers' table: each peer case through every formulation, in both precisions (checked PEER rows)."""
    which = peer_cases.groups() if which is None else which
    rays = {precision: peer_cases.peer_rays(precision, which) for precision in PRECISIONS}
    out = []
    by_name = {g.name: g for g in which}
    for row in peers.table_rows(rays, [g.name for g in which]):
        group = by_name[row["group"]]
        stable = row if row["formulation"] == "stable" else None
        out.append({**row, "repository": group.repository, "path": group.path, "test": group.test,
                    "what": group.what, "note": ""})
        if stable is not None:
            out[-1]["note"] = peers.verdict_note(stable, row["best_peer_ulps"])
    return [PEER.check(row) for row in out]


def document(rows, resolution: int, peer_table=()) -> dict:
    """The JSON document (see the module's docstring)."""
    return DOCUMENT.check({
        "machine": machine(),
        "unit_roundoff": dict(UNIT_ROUNDOFF),
        "silhouette_band": f"|impact - r| <= {BAND} u (|centre| + r)",
        "bounds": {"z": f"|z - z*|/z* <= {Z_BOUND:g} u",
                   "normal": f"angle <= u min({NORMAL_BOUND:g} kappa_n, {NORMAL_CAP:g})",
                   "shading": f"|I - I*|/max I* <= {SHADING_BOUND:g} u (1 + k) kappa_n, unless saturated"},
        "resolution": resolution,
        "cases": rows,
        "peers": list(peer_table),
    })


def main(args) -> int:
    """``raycast stability [--report DIR] [--json FILE]``."""
    folder = Path(args.report or "out/stability")
    folder.mkdir(parents=True, exist_ok=True)
    resolution = getattr(args, "resolution", None) or 24
    rows, sweep, peer_table = run(resolution, progress=sys.stderr.isatty())
    doc = document(rows, resolution, peer_table)
    preamble = (f"# Numerical stability against exact arithmetic\n\n{describe(doc['machine'])}\n\n"
                f"Unit roundoff u: float32 2^-24, float64 2^-53. Silhouette band: {doc['silhouette_band']}. "
                f"Stable-mode bounds: {doc['bounds']['z']}; {doc['bounds']['normal']}; {doc['bounds']['shading']}. "
                f"Images {resolution}x{resolution}.\n")
    peers_preamble = ("Other projects' ray/sphere tests, each ray mapped exactly into the report's camera "
                      "(validation/stability/peer_cases.py), through both forms and the peers' formulations "
                      "(validation/stability/peers.py), all under the report's rule (the closer root, culled "
                      "where negative). Per case, precision and formulation: the worst |z - z*| in ulps of the "
                      "exact z* outside the silhouette band / wrong hit/miss verdicts outside it.\n")
    write_markdown(folder / "stability.md", doc, preamble, peers_preamble)
    write_json(Path(args.json) if args.json else folder / "stability.json", doc)
    write_plot(folder / "stability_z_error.png", sweep, UNIT_ROUNDOFF)
    print(markdown_table(rows), end="")
    failures = [r for r in rows if r["numerics"] == "stable" and _stable_fails(r)]
    for r in failures:
        print(f"stable mode fails a bound: {r['case']} {r['precision']}", file=sys.stderr)
    behind = [r for r in peer_table if r["formulation"] == "stable" and _behind_peers(r)]
    for r in behind:
        print(f"stable form behind the best peer or wrong: {r['group']} {r['precision']}", file=sys.stderr)
    failures += behind
    print(f"wrote {folder / 'stability.md'}, {args.json or folder / 'stability.json'}, "
          f"{folder / 'stability_z_error.png'}", file=sys.stderr)
    return 1 if failures else 0


def z_bound(u: float, condition):
    """The stable mode's bound on ``|z - z*|/z*`` (see :data:`Z_BOUND`), per ray: it does not depend on ``kappa``."""
    return np.full_like(np.asarray(condition, dtype=np.float64), Z_BOUND * u)


def normal_bound(u: float, normal_condition):
    """The stable mode's bound on the normal's angle in radians (see :data:`NORMAL_BOUND`), per ray."""
    return u * np.minimum(NORMAL_BOUND * np.asarray(normal_condition, dtype=np.float64), NORMAL_CAP)


def _stable_fails(row) -> bool:
    shading = 0 if row["saturates"] else (row["max_shading_error_over_bound"] or 0)
    return bool(row["nonfinite_outputs"] or row["wrong_verdicts"] or shading > 1
                or (row["max_z_error_over_bound"] or 0) > 1 or (row["max_normal_error_over_bound"] or 0) > 1)


#: How far the stable form may trail the best peer's worst ulps on a peer case (issue #28's target).
PEER_MARGIN = 0.25


def _behind_peers(row) -> bool:
    """A stable row of the peers' table with a wrong verdict, or more than PEER_MARGIN ulp behind the best peer."""
    trails = (row["max_ulps"] is not None and row["best_peer_ulps"] is not None
              and row["max_ulps"] > row["best_peer_ulps"] + PEER_MARGIN)
    return bool(row["wrong_verdicts"] or trails)


def _worst_ratio(errors, bounds):
    if errors.size == 0:
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(errors == 0, 0.0, errors / bounds)
    ratio = ratio[~np.isnan(ratio)]
    return float(ratio.max()) if ratio.size else None
