"""``raycast campaign --recheck CHECK``: one check recomputed on every recorded scene, and the runs' migration.

The campaign here is written without a cluster (the checks that need no
Mitsuba, as docs/campaign.md's queries are), on the reference and on the
mutant ``yaw_sign_flipped``, which the ``universe`` check rejects on scene 2
of seed 1; the recheck through Dask and the command line is marked slow.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys

import pytest

from validation.campaign import database, recheck
from validation.campaign.generator import GENERATOR_VERSION
from validation.campaign.report import summary
from validation.campaign.worker import Settings, run_check, run_scene
from validation.campaign.generator import generate

CHECKS = ("numerics", "universe")
MUTANT = "yaw_sign_flipped"


def _campaign(out):
    db = database.connect(out / "campaign.sqlite")
    database.set_meta(db, {"generator_version": GENERATOR_VERSION, "variant": "", "checks": list(CHECKS), "seed": 1})
    for mutant in ("", MUTANT):
        settings = Settings(seed=1, variant="", checks=CHECKS, mutant=mutant, shrink=False)
        for index in range(3):
            database.write_scene(db, mutant, 1, run_scene(settings, index))
    return db


def _rows(db):
    return db.execute("SELECT mutant, idx, check_name, verdict, message, error, bound, ratio FROM results "
                      "ORDER BY mutant, idx, check_name").fetchall()


def test_recheck_replaces_one_checks_rows_under_each_mutant_and_is_idempotent(tmp_path):
    db = _campaign(tmp_path)
    fresh = _rows(db)
    db.execute("UPDATE results SET verdict = 'fail', message = 'a stale bound', ratio = 7.0, seconds = 99.0 "
               "WHERE check_name = 'universe'")
    stale = tmp_path / "failures" / "universe-1.toml"
    stale.parent.mkdir()
    stale.write_text("# raycast campaign: check universe fails on scene 1 (a stale bound)\n")
    first = recheck("universe", 3, 1, tmp_path, local=True)
    assert (first.rows, first.changed) == (6, 6)
    assert _rows(db) == fresh  # every universe row back to what the campaign computed, the others untouched
    seconds = db.execute("SELECT DISTINCT seconds FROM results WHERE check_name = 'universe'").fetchall()
    assert seconds == [(99.0,)]  # each row keeps the campaign's time: a recheck is not a run
    assert not stale.exists()  # it passes now: its failure file is gone
    verdicts = {(m, i): v for m, i, c, v, *_ in _rows(db) if c == "universe"}
    expected = run_check("universe", generate(1, 2)[0], "s", Settings(seed=1, variant="", mutant=MUTANT))
    assert verdicts[("", 2)] == "pass" and verdicts[(MUTANT, 2)] == expected.verdict == "fail"  # under its mutant
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["ratios"]["universe"]["max"] == max(r for m, _, c, *_, r in fresh if c == "universe" and not m)
    assert database.meta(db)["rechecks"]["universe"]["rows"] == 6
    runs = db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    second = recheck("universe", 3, 1, tmp_path, local=True)
    assert (second.rows, second.changed) == (6, 0) and _rows(db) == fresh
    assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == runs  # a recheck is not a run


def test_recheck_needs_a_campaign(tmp_path):
    from reference.errors import SceneError

    with pytest.raises(SceneError, match="no campaign database"):
        recheck("universe", 3, 1, tmp_path, local=True)


def test_old_runs_are_classified_by_their_command_or_left_out(tmp_path):
    path = tmp_path / "campaign.sqlite"
    old = sqlite3.connect(path)
    old.executescript(database.SCHEMA.replace(", mutants TEXT", ""))
    old.executemany("INSERT INTO runs (started, finished, workers, scenes, seconds, command) VALUES (0, 1, ?, ?, ?, ?)",
                    [(2, 100, 50.0, "raycast campaign --scenes 100 --seed 1 --out o"),
                     (2, 260, 10.0, "raycast campaign --scenes 100 --seed 1 --mutants 20 --out o"),
                     (1, 20, 40.0, "run_campaign(20, 1)")])
    old.commit()
    old.close()
    db = database.connect(path)
    assert db.execute("SELECT mutants FROM runs ORDER BY run").fetchall() == [('[""]',), (None,), (None,)]
    run = database.start_run(db, 2, "run_campaign(4, 1)", ("", MUTANT))
    database.finish_run(db, run, 4, 2.0)
    assert [r["mutants"] for r in summary(db, 1)["runs"]] == [[""], None, None, ["", MUTANT]]


@pytest.mark.slow
def test_recheck_from_the_command_line_through_dask(tmp_path):
    db = _campaign(tmp_path)
    fresh = _rows(db)
    db.execute("UPDATE results SET ratio = 7.0 WHERE check_name = 'universe' AND mutant = ?", (MUTANT,))
    done = subprocess.run([sys.executable, "-m", "raycast", "campaign", "--scenes", "3", "--seed", "1", "--out",
                           str(tmp_path), "--recheck", "universe", "--workers", "1", "--json",
                           str(tmp_path / "s.json")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "universe rechecked on 6 recorded scenes" in done.stderr
    assert _rows(db) == fresh and (tmp_path / "s.json").is_file() and (tmp_path / "report.html").is_file()


def test_the_speed_paragraph_extrapolates_from_reference_passes_only():
    from paper.campaign import speed_paragraph

    def run(workers, rate, mutants):
        return {"workers": workers, "scenes": 100, "seconds": 100 / rate, "scenes_per_second": rate,
                "mutants": mutants}

    runs = [run(2, 0.4, [""]), run(2, 3.8, ["farther_root"]), run(1, 0.5, [""]), run(1, 9.0, None)]
    text = speed_paragraph({"runs": runs})
    assert "0.50 scenes per second on 1 worker and 0.40 scenes per second on 2 workers" in text
    assert "1 older run of unknown pass" in text and "3.8" not in text and "9.0" not in text
    hours = 100_000 / (0.2 * 100) / 3600  # the slowest per-worker rate, 0.4 / 2
    assert f"0.20 to 0.50 scenes per second per worker, 100 workers would run 100,000 scenes in 0.6 to {hours:.1f} " \
           "hours" in text
    assert speed_paragraph({"runs": runs[1:2]}).startswith("*Scenes per second not measured")
