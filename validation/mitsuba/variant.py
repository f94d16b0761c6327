"""Which Mitsuba 3 variant the validation runs in, which libLLVM it loads, and why.

``cuda_ad_rgb`` where a GPU works, else ``llvm_ad_rgb`` where Dr.Jit's LLVM
backend renders, else ``scalar_rgb``. Each candidate is probed in a
*subprocess* by a real render (:mod:`validation.mitsuba.probe`): an LLVM older than 17
aborts the whole process on the first real kernel (Dr.Jit 1.5 emits
``llvm.minimum``, which that LLVM cannot select), while a trivial kernel still
works, so only a render of what the validation renders can tell. A command may name
its own candidates (``raycast spectral``: ``llvm_ad_spectral``, else
``scalar_spectral``); they are probed the same way, the probe rendering what
a spectral variant renders there.

The libLLVM Dr.Jit loads is chosen by :func:`reference.libllvm.prepare_libllvm`
(imported here, one definition for the drjit backend and the validation),
before ``drjit`` is first imported.

Mitsuba is imported only inside functions, so importing this module costs nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

from reference.errors import SceneError
from reference.libllvm import LIBLLVM_VARIABLE, prepare_libllvm

#: The variants tried, fastest first.
PREFERRED = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")


class FallbackWarning(UserWarning):
    """Mitsuba falls back from a JIT variant to a scalar one (slow); the message says why.

    :func:`choose_variant` prints the same words as its one ``notice:`` line,
    so this warning is ignored unless a filter asks for it: a test run does
    (``tests/conftest.py``), and shows it in its warnings summary, which ``-q``
    keeps.
    """


class SlowFallbackWarning(FallbackWarning):
    """The fallback is to ``scalar_spectral``, too slow for the spectral study (its 1024 samples per pixel): the
    test suite turns this warning into an error, so such tests fail with the probe's reason instead of crawling."""


warnings.filterwarnings("ignore", category=FallbackWarning)  # said by the notice line; a test run shows it


def is_scalar(variant: str) -> bool:
    """Whether ``variant`` is one of Mitsuba's scalar variants (one ray at a time; no JIT, no libLLVM, not probed)."""
    return variant.startswith("scalar")


def loaded_libllvm() -> dict | None:
    """The libLLVM this process loaded: ``{"path": ..., "version": "23.1.4"}``.

    The path is read from the process's memory map, the version from Dr.Jit
    (``None`` each where none was loaded). ``None`` where ``drjit`` has not
    been imported: then no library is loaded yet, and none is loaded here.
    """
    if "drjit" not in sys.modules:
        return None
    import drjit as dr

    version = dr.detail.llvm_version()
    path = None
    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            found = [line.split()[-1] for line in maps if "libLLVM" in line and "/" in line]
        path = found[0] if found else None
    except OSError:
        path = os.environ.get(LIBLLVM_VARIABLE)
    return {"path": path, "version": ".".join(map(str, version)) if min(version) >= 0 else None}


def describe_libllvm(libllvm: dict | None) -> str:
    """``libLLVM 23.1.4 at /path/libLLVM.so.23.1``, for reports (``libLLVM: none loaded`` where none)."""
    if not libllvm or not libllvm.get("version"):
        return "libLLVM: none loaded"
    return f"libLLVM {libllvm['version']} at {libllvm['path']}"


def probe(variant: str, timeout: float = 300.0) -> tuple[bool, str, dict]:
    """Render :mod:`validation.mitsuba.probe`'s scene in ``variant`` in a subprocess: ``(works, why not, libllvm)``.

    ``libllvm`` is :func:`loaded_libllvm` of the subprocess (empty where it
    did not get that far). The subprocess inherits this process's
    environment, :data:`LIBLLVM_VARIABLE` included.
    """
    prepare_libllvm()
    try:
        done = subprocess.run([sys.executable, "-m", "validation.mitsuba.probe", variant], capture_output=True,
                              text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f"probe timed out after {timeout:.0f} s", {}
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    report = json.loads(lines[-1]) if lines else {}
    if done.returncode == 0 and report.get("works"):
        return True, "", report.get("libllvm", {})
    if report.get("why"):
        return False, report["why"], report.get("libllvm", {})
    errors = [line for line in done.stderr.strip().splitlines() if line.strip()]
    first = next((line for line in errors if "LLVM ERROR" in line or "Error" in line),
                 errors[-1] if errors else f"exit code {done.returncode}")
    first = first.split(". ")[0][:120]
    return False, first if done.returncode > 0 else f"killed by signal {-done.returncode}: {first}", {}


def built_variants() -> tuple[str, ...]:
    """The variants this Mitsuba build was compiled with."""
    prepare_libllvm()
    import mitsuba as mi

    return tuple(mi.variants())


def choose_variant(requested: str | None = None, preferred: tuple[str, ...] = PREFERRED) -> tuple[str, str]:
    """The variant to run in and the reason, e.g. ``("llvm_ad_rgb", "cuda_ad_rgb: ...; llvm_ad_rgb: probe rendered")``.

    Parameters
    ----------
    requested : str or None
        A variant named by the user (``--variant``): used as it is if this
        Mitsuba build has it. ``None``: the first of ``preferred`` whose
        probe passes; falling back to the last of them (a scalar variant,
        not probed) prints a one-line notice on stderr.
    preferred : tuple of str
        The variants supported, fastest first (default :data:`PREFERRED`, the
        RGB ones; ``raycast spectral`` passes its spectral ones).

    Raises
    ------
    SceneError
        ``requested`` is not a variant of this Mitsuba build, or is not one of
        ``preferred``.
    """
    variants = built_variants()
    if requested is not None:
        if requested not in variants:
            raise SceneError("--variant", "", f"unknown Mitsuba variant {requested!r}; this build has "
                             + ", ".join(v for v in variants))
        if requested not in preferred:
            raise SceneError("--variant", "", f"{requested!r} is not supported here; choose from "
                             + ", ".join(preferred))
        return requested, "requested with --variant"
    failures = []
    for variant in preferred[:-1]:
        if variant not in variants:
            failures.append(f"{variant}: not in this build")
            continue
        works, why, libllvm = probe(variant)
        if works:
            loaded = f" (libLLVM {libllvm['version']})" if libllvm.get("version") and "llvm" in variant else ""
            return variant, "; ".join(failures + [f"{variant}: probe rendered{loaded}"])
        failures.append(f"{variant}: {why}")
    fallback = preferred[-1]
    reason = "; ".join(failures) + f"; {fallback}: the fallback"
    notice = f"notice: Mitsuba runs in {fallback} (slow) because {reason}"
    print(notice, file=sys.stderr)
    warnings.warn(notice, SlowFallbackWarning if fallback == "scalar_spectral" else FallbackWarning, stacklevel=2)
    return fallback, reason


def use_variant(name: str):
    """Set Mitsuba's variant to ``name`` and return the ``mitsuba`` module.

    Mitsuba's log is cut to its errors: its warnings are ANSI-coloured lines on
    stdout (``WARN [Sphere] 'to_world' transform shouldn't contain non-uniform
    scaling!`` for a radius of 1e-12, which is uniform), and a command says what
    matters in its own words.

    A variant this machine cannot start (``cuda_ad_rgb`` without CUDA) is a
    :class:`SceneError` against ``--variant``, in one line.
    """
    prepare_libllvm()
    import mitsuba as mi

    try:
        mi.set_variant(name)
    except (ImportError, RuntimeError, AttributeError) as error:
        words = " ".join(str(error).split()) or type(error).__name__
        raise SceneError("--variant", "", f"{name} cannot run on this machine: {words}") from None
    mi.set_log_level(mi.LogLevel.Error)
    return mi


def available_variants(variants, command: str) -> tuple[str, ...]:
    """Those of ``variants`` that run here: in this Mitsuba build and, for JIT variants, passing the probe.

    The probe (:func:`probe`) runs in a subprocess, as an old libLLVM aborts
    the process. A one-line notice on stderr names each variant left out, and
    why (``command`` begins it, e.g. ``raycast bench``).
    """
    try:
        present = built_variants()
    except ImportError as error:
        print(f"{command}: Mitsuba not measured: {error}", file=sys.stderr)
        return ()
    chosen = []
    for variant in variants:
        works, why = (variant in present, "not in this Mitsuba build")
        if works and not is_scalar(variant):
            works, why, _ = probe(variant)
        if works:
            chosen.append(variant)
        else:
            print(f"{command}: {variant} not measured: {why}", file=sys.stderr)
    return tuple(chosen)
