"""Repeated timing of renders for the studies, and the machine the times were measured on.

Every time we report is the median of repeated calls made after a first,
warm-up call. Mitsuba calls are timed by :func:`validation.timing.timed`
(the clock stops after ``dr.sync_thread()``; the JIT compile time is read from
Dr.Jit's kernel history and reported apart, from the first call). A call
that takes longer than :data:`LONG_CALL` is timed once: at that length a
warm-up changes nothing we can measure (the JIT compile takes ~0.1 s here),
and repeating it would double the longest runs of the studies. Calls that
launch work asynchronously are given a ``sync`` that waits for it before the
clock stops (for Mitsuba: ``drjit.sync_thread()``).
"""

from __future__ import annotations

import os
import platform
import statistics
import sys  # noqa: F401 (the doctests read sys.prefix)
import time
from dataclasses import dataclass
from importlib import metadata

from reference.numpy_backend.loop import cpu_count
from reference.shareable import scrub_paths

from .records import NUMBER, OBJECT, TEXT, Field, Schema
from .timing import timed
from .mitsuba.variant import describe_libllvm, loaded_libllvm

#: Repeats after the warm-up call, unless the warm-up call alone took longer than :data:`LONG_CALL`.
REPEATS = 3
#: Seconds; a first call slower than this is the measurement itself (no repeats).
LONG_CALL = 5.0


@dataclass(frozen=True)
class Measurement:
    """Seconds of one measured call.

    Attributes
    ----------
    first : the first (warm-up) call, compile and cache misses included.
    seconds : median of the ``repeats`` calls after it: the steady-state time
        (``first`` itself where ``repeats`` is 0, a call over :data:`LONG_CALL`).
    repeats : how many calls the median is over.
    compile_seconds : JIT compile time of the first call (Dr.Jit's kernel
        history; 0 for NumPy and Mitsuba's scalar variants).
    """

    first: float
    seconds: float
    repeats: int
    compile_seconds: float = 0.0


def time_call(call, *, variant: str | None = None, repeats: int = REPEATS) -> tuple[Measurement, object]:
    """Time ``call()``: one warm-up call, then the median of ``repeats`` more.

    Parameters
    ----------
    call : callable
        Does the work and returns its result (the last call's result is returned).
    variant : str, optional
        The Mitsuba variant ``call`` renders in: each call is then timed by
        :func:`validation.timing.timed` (synchronised, compile time apart).
    repeats : int
        Calls after the warm-up; none when the first call took over :data:`LONG_CALL` seconds.
    """

    def once():
        if variant is not None:
            result, measured = timed(variant, call)
            return measured.wall, measured.compile, result
        start = time.perf_counter()
        result = call()
        return time.perf_counter() - start, 0.0, result

    first, compile_seconds, result = once()
    if first > LONG_CALL:
        return Measurement(first, first, 0, compile_seconds), result
    times = []
    for _ in range(repeats):
        seconds, _, result = once()
        times.append(seconds)
    return Measurement(first, statistics.median(times), repeats, compile_seconds), result


#: The ``machine`` object of the studies' JSON (:func:`machine`).
MACHINE = Schema("the machine of raycast convergence, bench and stability --json", (
    Field("cpu", TEXT, "the CPU model (/proc/cpuinfo)"),
    Field("cores", NUMBER, "CPUs this process may run on"),
    Field("system", TEXT, "operating system and kernel release"),
    Field("python", TEXT, "Python version"),
    Field("numpy", TEXT, "numpy version"),
    Field("mitsuba", TEXT, "mitsuba version (null: not installed)"),
    Field("drjit", TEXT, "drjit version (null: not installed)"),
    Field("load_average_1min", NUMBER, "the system's load when measuring began (above 0: the CPUs were shared)"),
    Field("libllvm", OBJECT, "the libLLVM loaded: {path, version}; null where Mitsuba was not measured"),
))


def machine() -> dict:
    """The machine and software the times were measured on (a flat dictionary).

    ``load_average_1min`` is the system's load when measuring began: above
    zero, other processes shared the CPUs with the timed work.
    """

    def version(package):
        try:
            return metadata.version(package)
        except metadata.PackageNotFoundError:
            return None

    return MACHINE.check({
        "cpu": _cpu_model(),
        "cores": cpu_count(),
        "system": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "numpy": version("numpy"),
        "mitsuba": version("mitsuba"),
        "drjit": version("drjit"),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "libllvm": environment_relative(loaded_libllvm()),
    })


def environment_relative(libllvm: dict | None) -> dict | None:
    """``libllvm`` with its path scrubbed (:func:`reference.shareable.scrub_paths`): ``<environment>/lib/...``.

    A record then names the library the environment installed, not the folder of the machine that made it.

    >>> environment_relative({"path": sys.prefix + "/lib/libLLVM.so.23.1", "version": "23.1.4"})["path"]
    '<environment>/lib/libLLVM.so.23.1'
    >>> environment_relative({"path": "/usr/lib/libLLVM-15.so", "version": "15.0.6"})["path"]
    '/usr/lib/libLLVM-15.so'
    """
    if not libllvm or not libllvm.get("path"):
        return libllvm
    return {**libllvm, "path": scrub_paths(libllvm["path"])}


def describe(info: dict) -> str:
    """One line naming the machine, for reports: ``Intel ... (2 cores), Linux ..., numpy 2.4, mitsuba 3.9.1``."""
    packages = ", ".join(f"{name} {info[name]}" for name in ("python", "numpy", "mitsuba", "drjit") if info.get(name))
    if info.get("libllvm"):
        packages += ", " + describe_libllvm(info["libllvm"])
    load = info.get("load_average_1min")
    busy = f", load average {load:.2f} at the start" if load is not None else ""
    return f"{info['cpu']} ({info['cores']} cores), {info['system']}, {packages}{busy}"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
