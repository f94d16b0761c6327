"""The campaign's database: SQLite (the standard library's ``sqlite3``), one row per (scene, check).

Only the client writes it, one transaction per scene (its scene row, its
features and its check rows together), so a client killed at any moment
leaves whole scenes only; the primary keys make a second row for the same
scene and check impossible, and a resumed campaign asks the database which
scenes are missing. Tables (docs/campaign.md has queries on them):

- ``campaign(key, value)``: the generator's version and distribution, the
  seed, the versions of the project, Mitsuba and Dr.Jit, the variant;
- ``scenes(mutant, seed, idx, status, scene_toml, seconds, worker, warm_ups)``: one per
  scene (``warm_ups``: how often its worker process had warmed up, 1), ``status`` ``done`` or ``crash`` (its worker died on every try);
- ``features(mutant, seed, idx, feature)``: the generator's features of each scene;
- ``results(mutant, seed, idx, check_name, verdict, message, error, bound,
  ratio, seconds)``: one per scene and check; ``ratio = error / bound``;
- ``runs(run, started, finished, workers, scenes, seconds, command, mutants)``:
  each pass of an invocation over one list of mutants, for scenes per second;
  ``mutants`` is that list as JSON (``[""]``: the reference alone), ``NULL``
  where it is not known (:func:`migrate`).

``mutant`` is ``''`` for the reference itself, else a name of
:data:`validation.mutants.MUTANTS`.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path

from .checks import VERDICTS

SCHEMA = f"""
CREATE TABLE IF NOT EXISTS campaign (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS scenes (
    mutant TEXT NOT NULL, seed INTEGER NOT NULL, idx INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('done', 'crash')),
    scene_toml TEXT NOT NULL, seconds REAL, worker TEXT, warm_ups INTEGER,
    PRIMARY KEY (mutant, seed, idx));
CREATE TABLE IF NOT EXISTS features (
    mutant TEXT NOT NULL, seed INTEGER NOT NULL, idx INTEGER NOT NULL, feature TEXT NOT NULL,
    PRIMARY KEY (mutant, seed, idx, feature));
CREATE TABLE IF NOT EXISTS results (
    mutant TEXT NOT NULL, seed INTEGER NOT NULL, idx INTEGER NOT NULL, check_name TEXT NOT NULL,
    verdict TEXT NOT NULL CHECK (verdict IN ({", ".join(repr(v) for v in VERDICTS)})),
    message TEXT NOT NULL, error REAL, bound REAL, ratio REAL, seconds REAL,
    PRIMARY KEY (mutant, seed, idx, check_name));
CREATE TABLE IF NOT EXISTS runs (
    run INTEGER PRIMARY KEY, started REAL NOT NULL, finished REAL, workers INTEGER, scenes INTEGER,
    seconds REAL, command TEXT NOT NULL, mutants TEXT);
"""

#: Seconds a write waits for a lock another process holds before the campaign stops (exit 2).
LOCK_TIMEOUT = 10.0


def connect(path: Path, timeout: float = LOCK_TIMEOUT) -> sqlite3.Connection:
    """Open (or create) the database at ``path`` with its tables."""
    connection = sqlite3.connect(path, timeout=timeout, isolation_level=None)
    connection.execute("PRAGMA journal_mode = DELETE")
    connection.executescript(SCHEMA)
    migrate(connection)
    return connection


def run_mutants(command: str) -> str | None:
    """Which mutants a run recorded before ``runs.mutants`` existed ran, as JSON, where its command decides it.

    ``raycast campaign`` without ``--mutants`` ran one pass, on the reference;
    with ``--mutants`` it ran two passes that share the command, the reference's
    and the mutants', and a Python call (``run_campaign(N, S)``) may have been
    given any: those are not known (``None``), and scenes per second leaves them out.

    >>> run_mutants("raycast campaign --scenes 20 --seed 1 --out o"), run_mutants("raycast campaign --mutants 5 --out o")
    ('[""]', None)
    """
    words = command.split()
    if words[:2] != ["raycast", "campaign"] or any(w == "--mutants" or w.startswith("--mutants=") for w in words):
        return None
    return json.dumps([""])


def migrate(connection: sqlite3.Connection) -> None:
    """Bring a database of an older version up to :data:`SCHEMA`: ``runs.mutants`` added, old runs classified."""
    columns = {row[1] for row in connection.execute("PRAGMA table_info(runs)")}
    if "mutants" in columns:
        return
    with _transaction(connection):
        connection.execute("ALTER TABLE runs ADD COLUMN mutants TEXT")
        for run, command in connection.execute("SELECT run, command FROM runs").fetchall():
            connection.execute("UPDATE runs SET mutants = ? WHERE run = ?", (run_mutants(command), run))


def _finite(value):
    import math

    return value if value is None or math.isfinite(value) else None


def set_meta(connection: sqlite3.Connection, values: dict) -> None:
    """Store the campaign's parameters (JSON values) in one transaction."""
    with _transaction(connection):
        connection.executemany("INSERT OR REPLACE INTO campaign (key, value) VALUES (?, ?)",
                               [(k, json.dumps(v)) for k, v in values.items()])


def meta(connection: sqlite3.Connection) -> dict:
    """The stored parameters."""
    return {k: json.loads(v) for k, v in connection.execute("SELECT key, value FROM campaign")}


def done(connection: sqlite3.Connection, mutant: str, seed: int) -> set[int]:
    """The scene indices already recorded (done or crashed) for ``mutant`` and ``seed``."""
    return {i for (i,) in connection.execute("SELECT idx FROM scenes WHERE mutant = ? AND seed = ?", (mutant, seed))}


class _transaction:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` on any error): the client's one way to write."""

    def __init__(self, connection):
        self.connection = connection

    def __enter__(self):
        self.connection.execute("BEGIN IMMEDIATE")
        return self.connection

    def __exit__(self, kind, value, traceback):
        if kind is None:
            self.connection.execute("COMMIT")
        else:
            try:
                self.connection.execute("ROLLBACK")
            except sqlite3.Error:
                pass
        return False


def write_scene(connection: sqlite3.Connection, mutant: str, seed: int, result) -> None:
    """One scene's rows (a :class:`validation.campaign.worker.SceneResult`), in one transaction."""
    with _transaction(connection):
        connection.execute("INSERT INTO scenes VALUES (?, ?, ?, 'done', ?, ?, ?, ?)",
                           (mutant, seed, result.index, result.scene_toml, result.seconds, result.worker,
                            result.warm_ups))
        connection.executemany("INSERT INTO features VALUES (?, ?, ?, ?)",
                               [(mutant, seed, result.index, f) for f in result.features])
        connection.executemany("INSERT INTO results VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                               [_result(mutant, seed, result.index, row) for row in result.rows])


def _result(mutant: str, seed: int, index: int, row) -> tuple:
    """The ``results`` row of one :class:`validation.campaign.worker.CheckRow`."""
    return (mutant, seed, index, row.check, row.outcome.verdict, row.outcome.message, _finite(row.outcome.error),
            _finite(row.outcome.bound), _finite(row.outcome.ratio), row.seconds)


def replace_results(connection: sqlite3.Connection, mutant: str, seed: int, rows) -> None:
    """Rechecked ``(index, CheckRow)`` pairs in place of their ``results`` rows' verdicts, messages, errors,
    bounds and ratios, in one transaction. A stored row keeps its ``seconds``: a recheck is not a run, and
    the time a check takes in a campaign (a fresh scene compiles its kernels) is the campaign's."""
    with _transaction(connection):
        connection.executemany(
            "INSERT INTO results VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?) "
            "ON CONFLICT (mutant, seed, idx, check_name) DO UPDATE SET verdict = excluded.verdict, "
            "message = excluded.message, error = excluded.error, bound = excluded.bound, ratio = excluded.ratio",
            [_result(mutant, seed, index, row) for index, row in rows])


def write_crash(connection: sqlite3.Connection, mutant: str, seed: int, index: int, scene_toml: str,
                features, checks, message: str) -> None:
    """A scene whose worker died on every try: its scene row ``crash``, and each check ``crash`` with ``message``."""
    with _transaction(connection):
        connection.execute("INSERT INTO scenes VALUES (?, ?, ?, 'crash', ?, NULL, NULL, NULL)",
                           (mutant, seed, index, scene_toml))
        connection.executemany("INSERT INTO features VALUES (?, ?, ?, ?)", [(mutant, seed, index, f) for f in features])
        connection.executemany("INSERT INTO results VALUES (?, ?, ?, ?, 'crash', ?, NULL, NULL, NULL, NULL)",
                               [(mutant, seed, index, check, message) for check in checks])


def start_run(connection: sqlite3.Connection, workers: int, command: str, mutants=("",)) -> int:
    """A new row of ``runs``: a pass of ``command`` on ``workers`` over ``mutants`` (``""``: the reference)."""
    with _transaction(connection):
        cursor = connection.execute("INSERT INTO runs (started, workers, command, mutants) VALUES (?, ?, ?, ?)",
                                    (time.time(), workers, command, json.dumps(list(mutants))))
    return int(cursor.lastrowid)


def finish_run(connection: sqlite3.Connection, run: int, scenes: int, seconds: float) -> None:
    with _transaction(connection):
        connection.execute("UPDATE runs SET finished = ?, scenes = ?, seconds = ? WHERE run = ?",
                           (time.time(), scenes, seconds, run))
