"""``raycast campaign``: every check on thousands of generated scenes, on a Dask cluster, into a database.

Scene ``index`` of seed ``S`` is drawn by :mod:`validation.campaign.generator`;
every check of :mod:`validation.campaign.checks` runs on it in a Dask worker
(:mod:`validation.campaign.worker`); the client writes each scene's rows into
``DIR/campaign.sqlite`` (:mod:`validation.campaign.database`) as it arrives,
shrinks nothing itself (the workers do) but writes each failure's shrunk
scene to ``DIR/failures/<check>-<index>.toml``, and at the end writes
``DIR/report.md`` and ``DIR/report.html`` (:mod:`validation.campaign.report`).

Rerunning the same command resumes: only the scenes missing from the
database are run. By default the cluster is a ``dask.distributed``
``LocalCluster`` with one single-threaded worker process per core; with
``scheduler``, an existing cluster's scheduler address. A worker that dies
mid-scene (SIGKILL, a segfault) has its scene retried by the scheduler on
another worker, up to its ``distributed.scheduler.allowed-failures``
(:data:`ALLOWED_FAILURES` on a local cluster); a scene that kills its worker
on every try is recorded as a crash, with its scene file. A database the
campaign cannot write (a full disk, a lock held too long by another
process) ends it with one line and exit code 2; the scenes already written
stay.

``recheck`` (``--recheck CHECK``) runs one check again on every recorded
scene, the mutants' included, and replaces its rows: a changed bound reaches
the database without a new campaign.

From Python::

    from validation.campaign import run_campaign
    summary = run_campaign(20, seed=1, out="out/campaign")
"""

from __future__ import annotations

import errno
import os
import shlex
import sqlite3
import sys
import time
from dataclasses import dataclass, replace
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from reference.errors import SceneError

from . import database
from .checks import CHECKS, CRASH, FAIL, OPTIONAL_CHECKS
from .generator import FEATURES, GENERATOR_VERSION, dict_without_empty, generate
from .worker import Faults, Settings, choose, run_scene

__all__ = ["ALLOWED_FAILURES", "Recheck", "Summary", "recheck", "run_campaign", "main"]

#: How many times a local cluster's scheduler runs a scene whose worker dies before it gives up (a crash).
ALLOWED_FAILURES = 2
#: The database's file name inside ``DIR``.
DATABASE = "campaign.sqlite"


@dataclass(frozen=True)
class Summary:
    """What a campaign did: scenes run now and in all, failures and crashes (of the reference), seconds."""

    scenes_run: int
    scenes: int
    failures: int
    crashes: int
    seconds: float
    workers: int


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "not installed"


def _cluster(scheduler: str | None, workers: int | None):
    """A ``Client`` of the cluster at ``scheduler``, or of a new ``LocalCluster`` (one process per core)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="30s"), None
        except (OSError, TimeoutError) as error:
            raise SceneError("--scheduler", "", f"no Dask scheduler answers at {scheduler}: {error}") from None
    with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1", silence_logs=50)
    return Client(cluster), cluster


def _stopped(path: Path, error: BaseException) -> SceneError:
    """The one-line error of a database or output the campaign cannot write."""
    if isinstance(error, sqlite3.Error):
        text = str(error)
        why = ("another process holds a lock on it" if "locked" in text else
               "the disk is full" if "full" in text else text)
        return SceneError(str(path), "", f"cannot write the campaign's database: {why}; the scenes already "
                          "written are kept, rerun the same command to resume")
    why = "the disk is full" if getattr(error, "errno", None) in (errno.ENOSPC, errno.EFBIG) else str(error)
    return SceneError(str(path), "", f"cannot write: {why}")


def _failures_folder(out: Path, mutant: str) -> Path:
    return out / "failures" if not mutant else out / "mutants" / mutant / "failures"


def _write_failures(out: Path, mutant: str, index: int, rows) -> None:
    from ..records import write_text

    for row in rows:
        if row.outcome.verdict == FAIL and row.shrunk:
            message = row.outcome.message.replace("\n", " ")
            write_text(_failures_folder(out, mutant) / f"{row.check}-{index}.toml",
                       f"# raycast campaign: check {row.check} fails on scene {index} (shrunk)"
                       f"{' under mutant ' + mutant if mutant else ''}:\n# {message}\n{row.shrunk}")


def _write_crash_file(out: Path, mutant: str, index: int, scene_toml: str, message: str) -> None:
    from ..records import write_text

    write_text(_failures_folder(out, mutant) / f"crash-{index}.toml", f"# raycast campaign: scene {index} killed its worker on every "
               f"try{' under mutant ' + mutant if mutant else ''}:\n# {message}\n{scene_toml}")


def _scene_file(seed: int, index: int) -> str:
    import tomli_w

    return tomli_w.dumps(dict_without_empty(generate(seed, index)[0]))


def run_campaign(scenes: int, seed: int, out: str | Path, *, scheduler: str | None = None,
                 workers: int | None = None, mutants: tuple[str, ...] = ("",), ztest: bool = False,
                 variant: str | None = None, shrink: bool = True, report: bool = True,
                 faults: Faults = Faults(), progress: bool | None = None,
                 lock_timeout: float = database.LOCK_TIMEOUT, command: str = "") -> Summary:
    """Run scenes ``0 .. scenes - 1`` of ``seed`` not yet in ``out/campaign.sqlite``; write the report.

    Parameters
    ----------
    scenes, seed : int
        How many scenes, and the seed they are drawn from.
    out : path
        The folder of the database, the failures and the report.
    scheduler : str, optional
        An existing Dask scheduler's address (``tcp://host:port``); else a ``LocalCluster``.
    workers : int, optional
        The local cluster's worker processes (default: one per core).
    mutants : tuple of str
        ``""`` for the reference, and names of :data:`validation.mutants.MUTANTS` to run the same scenes on.
    ztest : bool
        Run ``validate shading``'s Z-test too (slow).
    faults : Faults
        Faults injected on purpose (tests).

    Returns
    -------
    Summary
        Of the reference's campaign (``mutant = ""``) where it ran, else of the last mutant's.
    """
    from tqdm import tqdm
    from distributed import as_completed

    out = Path(out)
    path = out / DATABASE
    checks = tuple(CHECKS) + (tuple(OPTIONAL_CHECKS) if ztest else ())
    try:
        out.mkdir(parents=True, exist_ok=True)
        connection = database.connect(path, lock_timeout)
        stored = database.meta(connection)
        if stored and stored.get("generator_version") != GENERATOR_VERSION:
            raise SceneError(str(path), "", f"was written by generator version {stored.get('generator_version')}, "
                             f"this is version {GENERATOR_VERSION}: use another --out")
    except (sqlite3.Error, OSError) as error:
        raise _stopped(path, error) from None
    start = time.perf_counter()
    run, ran = None, 0
    client, cluster = _cluster(scheduler, workers)
    try:
        if scheduler:
            client.wait_for_workers(1, timeout=300)
        workers_now = len(client.scheduler_info(n_workers=-1)["workers"]) if scheduler else (workers or os.cpu_count())
        chosen = client.submit(choose, variant, pure=False).result()
        from .worker import WarmUp

        client.register_plugin(WarmUp(chosen))
        try:
            database.set_meta(connection, {
                "generator_version": GENERATOR_VERSION, "features": FEATURES, "seed": seed, "scenes": scenes,
                "checks": list(checks), "variant": chosen,
                "versions": {name: _version(name) for name in ("raycast-reference", "mitsuba", "drjit", "distributed")}})
            run = database.start_run(connection, int(workers_now or 0), command or f"run_campaign({scenes}, {seed})",
                                     mutants)
        except sqlite3.Error as error:
            raise _stopped(path, error) from None
        settings = Settings(seed=seed, variant=chosen, checks=checks, shrink=shrink, faults=faults)
        show = sys.stderr.isatty() if progress is None else progress
        for mutant in mutants:
            missing = [i for i in range(scenes) if i not in database.done(connection, mutant, seed)]
            mine = replace(settings, mutant=mutant)
            futures = {client.submit(run_scene, mine, i, key=f"scene-{mutant or 'reference'}-{seed}-{i}",
                                     retries=1): i for i in missing}
            failures = 0
            bar = tqdm(total=len(missing), desc=f"campaign {mutant}".strip(), unit="scene", file=sys.stderr,
                       disable=not show)
            for future in as_completed(futures):
                index = futures.pop(future)
                try:
                    if future.status == "error":
                        error = future.exception()
                        message = f"{type(error).__name__}: {error}".replace("\n", " ")[:2000]
                        database.write_crash(connection, mutant, seed, index, _scene_file(seed, index),
                                             generate(seed, index)[1], checks, message)
                        _write_crash_file(out, mutant, index, _scene_file(seed, index), message)
                        failures += 1
                    else:
                        result = future.result()
                        database.write_scene(connection, mutant, seed, result)
                        _write_failures(out, mutant, result.index, result.rows)
                        failures += any(r.outcome.verdict == FAIL for r in result.rows)
                except (sqlite3.Error, OSError) as error:
                    raise _stopped(path, error) from None
                future.release()
                ran += 1
                bar.update()
                bar.set_postfix(failures=failures)
            bar.close()
        seconds = time.perf_counter() - start
        try:
            database.finish_run(connection, run, ran, seconds)
            run = None
            if report:
                from .report import write_report

                write_report(out, connection, client, settings)
        except (sqlite3.Error, OSError) as error:
            raise _stopped(path, error) from None
    finally:
        if run is not None:  # interrupted: the run's scenes so far still count for scenes per second
            try:
                database.finish_run(connection, run, ran, time.perf_counter() - start)
            except sqlite3.Error:
                pass
        client.close()
        if cluster is not None:
            cluster.close()
    counts = dict(connection.execute(
        "SELECT verdict, COUNT(DISTINCT idx) FROM results WHERE mutant = ? AND seed = ? GROUP BY verdict",
        (mutants[0], seed)).fetchall())
    total = len(database.done(connection, mutants[0], seed))
    connection.close()
    return Summary(ran, total, counts.get(FAIL, 0), counts.get(CRASH, 0), seconds, int(workers_now or 0))


@dataclass(frozen=True)
class Recheck:
    """What a recheck did: the rows recomputed, those whose verdict or ratio changed, and seconds."""

    rows: int
    changed: int
    seconds: float


#: Scenes per task and per transaction of a recheck.
RECHECK_BATCH = 50


def recheck(check: str, scenes: int, seed: int, out: str | Path, *, scheduler: str | None = None,
            workers: int | None = None, shrink: bool = True, local: bool = False, batch: int = RECHECK_BATCH,
            report: bool = True, progress: bool | None = None,
            lock_timeout: float = database.LOCK_TIMEOUT) -> Recheck:
    """Check ``check`` again on every recorded scene ``0 .. scenes - 1`` of ``seed``, the mutants' included.

    Each scene's row is recomputed as the campaign computed it
    (:func:`validation.campaign.worker.recheck_scenes`: the scene drawn
    from ``(seed, index)``, a mutant's under :func:`validation.mutants.mutated`
    and :func:`validation.mutants.our_scene`, Mitsuba's variant the
    campaign's) and replaces the stored one, ``batch`` scenes per task and per
    transaction; the check's failure files are rewritten (the reference's
    failures shrunk, unless ``shrink`` is false; the mutants', as in a
    campaign, not), then the report and ``summary.json``. Scenes that crashed
    their worker keep their rows. On the cluster of ``scheduler``, a
    ``LocalCluster`` of ``workers``, or, with ``local``, in this process. A
    recheck is not a run: ``runs`` (scenes per second) is left as it was.
    """
    from tqdm import tqdm

    from .worker import WarmUp, recheck_scenes

    out = Path(out)
    path = out / DATABASE
    if not path.is_file():
        raise SceneError(str(path), "", "no campaign database to recheck (run raycast campaign first)")
    try:
        connection = database.connect(path, lock_timeout)
        stored = database.meta(connection)
        pending = {}
        for mutant, index in connection.execute(
                "SELECT mutant, idx FROM scenes WHERE seed = ? AND idx < ? AND status = 'done' ORDER BY mutant, idx",
                (seed, scenes)):
            pending.setdefault(mutant, []).append(index)
        before = {(m, i): (v, r) for m, i, v, r in connection.execute(
            "SELECT mutant, idx, verdict, ratio FROM results WHERE seed = ? AND check_name = ?", (seed, check))}
    except (sqlite3.Error, OSError) as error:
        raise _stopped(path, error) from None
    if stored.get("generator_version") != GENERATOR_VERSION:
        raise SceneError(str(path), "", f"was written by generator version {stored.get('generator_version')}, "
                         f"this is version {GENERATOR_VERSION}: its scenes cannot be drawn again")
    settings = Settings(seed=seed, variant=stored.get("variant") or "", checks=(check,), shrink=shrink)
    tasks = [(replace(settings, mutant=mutant, shrink=shrink and not mutant), tuple(indices[k:k + batch]))
             for mutant, indices in pending.items() for k in range(0, len(indices), batch)]
    start, rows, changed = time.perf_counter(), 0, 0
    client = cluster = None
    if not local:
        client, cluster = _cluster(scheduler, workers)
    show = sys.stderr.isatty() if progress is None else progress
    try:
        if client is not None:
            client.register_plugin(WarmUp(settings.variant))
            from distributed import as_completed

            futures = {client.submit(recheck_scenes, *task, pure=False, retries=1): k for k, task in enumerate(tasks)}
            done = ((futures[f], f.result()) for f in as_completed(futures))
        else:
            done = enumerate(recheck_scenes(*task) for task in tasks)
        bar = tqdm(total=sum(len(t[1]) for t in tasks), desc=f"recheck {check}", unit="scene", file=sys.stderr,
                   disable=not show)
        for k, result in done:
            mutant = tasks[k][0].mutant
            try:
                database.replace_results(connection, mutant, seed, result)
                for index, row in result:
                    (_failures_folder(out, mutant) / f"{check}-{index}.toml").unlink(missing_ok=True)
                    _write_failures(out, mutant, index, (row,))
            except (sqlite3.Error, OSError) as error:
                raise _stopped(path, error) from None
            rows += len(result)
            changed += sum(before.get((mutant, i)) != (r.outcome.verdict, database._finite(r.outcome.ratio))
                           for i, r in result)
            bar.update(len(tasks[k][1]))
        bar.close()
        seconds = time.perf_counter() - start
        try:
            rechecks = {**stored.get("rechecks", {}), check: {"rows": rows, "changed": changed, "at": time.time()}}
            database.set_meta(connection, {"rechecks": rechecks})
            if report:
                from .report import write_report

                write_report(out, connection, client, replace(settings, checks=tuple(stored.get("checks", CHECKS))))
        except (sqlite3.Error, OSError) as error:
            raise _stopped(path, error) from None
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        connection.close()
    return Recheck(rows, changed, seconds)


def _copy_summary(out, json_path) -> None:
    """``--json FILE``: ``out/summary.json`` copied there, if asked (a failed copy ends in one line, exit 2)."""
    import shutil

    if json_path:
        try:
            shutil.copyfile(Path(out) / "summary.json", json_path)
        except OSError as error:
            raise _stopped(Path(json_path), error) from None


def main(args) -> int:
    """``raycast campaign --scenes N --seed S --out DIR [--scheduler ADDRESS] [--workers K] ...``."""
    from ..mutants import MUTANTS

    command = shlex.join(["raycast", *sys.argv[1:]])
    if args.recheck:
        done = recheck(args.recheck, args.scene_count, args.seed, args.out, scheduler=args.scheduler,
                       workers=args.workers, shrink=not args.no_shrink)
        _copy_summary(args.out, args.json)
        connection = database.connect(Path(args.out) / DATABASE)
        failing = connection.execute("SELECT COUNT(DISTINCT idx) FROM results WHERE mutant = '' AND seed = ? AND "
                                     "verdict IN ('fail', 'crash')", (args.seed,)).fetchone()[0]
        connection.close()
        print(f"raycast campaign: {args.recheck} rechecked on {done.rows} recorded scenes in {args.out} (the "
              f"mutants' included) in {done.seconds:.1f} s, {done.changed} rows changed; {failing} reference scenes "
              f"failing; report: {Path(args.out) / 'report.html'}", file=sys.stderr)
        return 1 if failing else 0
    summary = run_campaign(args.scene_count, args.seed, args.out, scheduler=args.scheduler, workers=args.workers,
                           ztest=args.ztest, variant=args.variant, shrink=not args.no_shrink, command=command,
                           report=not args.mutants)
    if args.mutants:
        run_campaign(min(args.mutants, args.scene_count), args.seed, args.out, scheduler=args.scheduler,
                     workers=args.workers, mutants=tuple(m.name for m in MUTANTS), ztest=args.ztest,
                     variant=args.variant, shrink=False, command=command)
    _copy_summary(args.out, args.json)
    print(f"raycast campaign: {summary.scenes} scenes in {args.out} ({summary.scenes_run} run now in "
          f"{summary.seconds:.1f} s on {summary.workers} worker{'s' if summary.workers != 1 else ''}); "
          f"{summary.failures} failing, {summary.crashes} "
          f"crashed; report: {Path(args.out) / 'report.html'}", file=sys.stderr)
    return 1 if summary.failures or summary.crashes else 0
