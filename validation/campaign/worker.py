"""What a Dask worker runs: the warm-up (Mitsuba and Dr.Jit imported once per worker) and one scene's checks.

A task is :func:`run_scene`: scene ``index`` of the campaign drawn
(:func:`validation.campaign.generator.generate`), every check of
:mod:`validation.campaign.checks` run on it, each failing check's scene
shrunk (:mod:`validation.campaign.shrink`), and the results returned to the
client, which alone writes the database. A check that raises is a failure
with the exception as its message (a bug the campaign found); a worker that
dies is the scheduler's to retry.

:class:`Faults` injects the faults the tests need (a SIGKILL on a scene's
first try, a segfault on every try, a slow scene); a campaign run from the
command line has none.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import tomli_w

try:
    from distributed import WorkerPlugin
except ImportError:  # without the campaign extra: run_scene still runs in this process
    WorkerPlugin = object

from reference.errors import SceneError
from reference.scenefile import scene_from_dict

from .checks import CHECKS, FAIL, OPTIONAL_CHECKS, Outcome
from .generator import dict_without_empty, generate
from .shrink import shrink

#: How many times this process has warmed up (the tests read it: once per worker).
_WARM_UPS = []


@dataclass(frozen=True)
class Faults:
    """Faults injected on purpose, for the tests of item "faults lose nothing" (docs/campaign.md).

    ``kill_once``: scene indices whose first try kills its worker with SIGKILL
    (the first try is marked by a file in ``marker_dir``, so the retry runs);
    ``crash``: indices that segfault their worker on every try; ``sleep``:
    seconds each scene waits first (so a test can interrupt a campaign mid-way).
    """

    kill_once: frozenset = frozenset()
    crash: frozenset = frozenset()
    marker_dir: str = ""
    sleep: float = 0.0

    def inject(self, index: int) -> None:
        if self.sleep:
            time.sleep(self.sleep)
        if index in self.crash:
            ctypes.string_at(0)  # a segfault, as a library's would be
        if index in self.kill_once:
            marker = Path(self.marker_dir) / f"killed-{index}"
            if not marker.exists():
                marker.write_text(str(os.getpid()))
                os.kill(os.getpid(), signal.SIGKILL)


@dataclass(frozen=True)
class Settings:
    """What every scene task of one campaign needs: its seed, Mitsuba's variant, the checks, the mutant, faults."""

    seed: int
    variant: str
    checks: tuple[str, ...] = tuple(CHECKS)
    mutant: str = ""
    shrink: bool = True
    shrink_budget: int = 20
    faults: Faults = field(default_factory=Faults)


@dataclass(frozen=True)
class CheckRow:
    """One (scene, check) result: the outcome, its seconds, and the shrunk scene file where it failed."""

    check: str
    outcome: Outcome
    seconds: float
    shrunk: str = ""


@dataclass(frozen=True)
class SceneResult:
    """One scene's results, as the client writes them: its scene file, features, rows and timings."""

    index: int
    scene_toml: str
    features: tuple[str, ...]
    rows: tuple[CheckRow, ...]
    seconds: float
    worker: str
    warm_ups: int


def choose(requested: str | None) -> str:
    """Mitsuba's variant on this worker (:func:`validation.mitsuba.variant.choose_variant`), run once per campaign."""
    from ..mitsuba.variant import choose_variant

    return choose_variant(requested)[0]


def warm_up(variant: str) -> None:
    """Import Mitsuba and Dr.Jit, set ``variant``, and render a small scene on both, once in this process.

    An empty ``variant``: nothing (a run of the checks that need neither, as docs/campaign.md's queries).
    """
    if _WARM_UPS or not variant:
        return
    from reference import Camera, Light, Scene, Sphere, render
    from reference.scene import RenderSettings

    from ..mitsuba.render import render_centres
    from ..mitsuba.variant import use_variant

    use_variant(variant)
    scene = Scene(camera=Camera(resolution=(4, 4)), spheres=(Sphere(center=(0.0, 0.0, 5.0), radius=1.0),),
                  lights=(Light(direction=(1.0, 1.0, -1.0)),))
    render(scene)
    try:
        render(Scene(camera=scene.camera, spheres=scene.spheres, lights=scene.lights,
                     render=RenderSettings(backend="drjit")))
    except ImportError:  # the backends check says "not tested" on each scene
        pass
    render_centres(scene)
    _WARM_UPS.append(os.getpid())


class WarmUp(WorkerPlugin):
    """A Dask worker plugin: :func:`warm_up` when a worker starts (``Client.register_plugin``)."""

    name = "raycast-campaign-warm-up"

    def __init__(self, variant: str):
        self.variant = variant

    def setup(self, worker=None):
        warm_up(self.variant)

    def teardown(self, worker=None):
        pass


def _mutant(name: str):
    from ..mutants import MUTANTS_BY_NAME

    return MUTANTS_BY_NAME[name] if name else None


def run_check(name: str, data: dict, source: str, settings: Settings) -> Outcome:
    """Check ``name`` on the scene file ``data``, under the campaign's mutant: our side mutated, Mitsuba's not."""
    from contextlib import nullcontext

    import numpy as np

    from ..mutants import mutated, our_scene

    check = {**CHECKS, **OPTIONAL_CHECKS}[name]
    scene = scene_from_dict(data, source)
    mutant = _mutant(settings.mutant)
    ours = our_scene(mutant, scene) if mutant else scene
    with (mutated(mutant) if mutant else nullcontext()), np.errstate(all="ignore"):
        try:
            return check(ours, scene, settings.variant)
        except SceneError:
            raise
        except Exception as error:  # noqa: BLE001  (a check that raises has found a bug: a failure, with it)
            return Outcome(FAIL, f"raised {type(error).__name__}: {error}")


def _fails(name: str, settings: Settings):
    def fails(data: dict) -> bool:
        return run_check(name, data, "<shrinking>", settings).verdict == FAIL
    return fails


def check_row(name: str, data: dict, source: str, settings: Settings) -> CheckRow:
    """Check ``name`` on the scene file ``data`` (:func:`run_check`), timed, its scene shrunk where it fails."""
    begun = time.perf_counter()
    outcome = run_check(name, data, source, settings)
    seconds = time.perf_counter() - begun
    shrunk = ""
    if outcome.verdict == FAIL and settings.shrink:
        small = shrink(data, _fails(name, settings), settings.shrink_budget)
        shrunk = tomli_w.dumps(dict_without_empty(small))
    return CheckRow(name, outcome, seconds, shrunk)


def _source(settings: Settings, index: int) -> str:
    return f"campaign seed {settings.seed} scene {index}"


def run_scene(settings: Settings, index: int) -> SceneResult:
    """Scene ``index``: drawn, every check run, each failure shrunk; the rows for the client to write."""
    start = time.perf_counter()
    warm_up(settings.variant)
    settings.faults.inject(index)
    data, features = generate(settings.seed, index)
    rows = [check_row(name, data, _source(settings, index), settings) for name in settings.checks]
    return SceneResult(index, tomli_w.dumps(dict_without_empty(data)), tuple(features), tuple(rows),
                       time.perf_counter() - start, f"{socket.gethostname()}:{os.getpid()}", len(_WARM_UPS))


def recheck_scenes(settings: Settings, indices: tuple[int, ...]) -> list[tuple[int, CheckRow]]:
    """``settings.checks`` again on each scene of ``indices``, as :func:`run_scene` runs them (``raycast campaign
    --recheck``): drawn from ``(seed, index)``, under ``settings.mutant``; one batch, for one transaction."""
    warm_up(settings.variant)
    rows = []
    for index in indices:
        data, _ = generate(settings.seed, index)
        rows += [(index, check_row(name, data, _source(settings, index), settings)) for name in settings.checks]
    return rows


def scene_pictures(settings: Settings, index: int, check: str):
    """The pictures of ``validate``'s reports for ``check`` on scene ``index`` (``None`` where it makes none)."""
    warm_up(settings.variant)
    data, _ = generate(settings.seed, index)
    return run_check(check, data, _source(settings, index), settings).pictures
