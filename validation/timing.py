"""Timing Mitsuba work honestly: wall clock after ``dr.sync_thread()``, compile time apart.

In the JIT variants ``mi.render`` and ``ray_intersect`` return before their
kernels run (mitsuba 3.9.1's ``mi.render`` returns an *unevaluated* tensor, so
``dr.sync_thread()`` alone does not run it: the timed function must evaluate
its result, e.g. by copying it to NumPy), and the first call of a kernel also
compiles it (unless Dr.Jit's kernel cache already holds it). :func:`timed`
synchronises before stopping the clock and reads Dr.Jit's kernel history, so
compile (code generation + LLVM backend) and execution time are reported
separately.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .mitsuba.variant import is_scalar


@dataclass(frozen=True)
class Timing:
    """``wall`` seconds of the call (synchronised); from Dr.Jit's kernel history, ``compile``
    and ``execution`` seconds summed over its kernels, ``kernels`` launched, ``cache_hits`` among them."""

    wall: float
    compile: float
    execution: float
    kernels: int
    cache_hits: int


def timed(variant: str, function, *args, **kwargs):
    """``(function(*args, **kwargs), Timing)``, the clock stopped after ``dr.sync_thread()``."""
    if is_scalar(variant):
        start = time.perf_counter()
        result = function(*args, **kwargs)
        wall = time.perf_counter() - start
        return result, Timing(wall, 0.0, wall, 0, 0)
    import drjit as dr

    dr.sync_thread()
    was = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()  # clears the history
    try:
        start = time.perf_counter()
        result = function(*args, **kwargs)
        dr.sync_thread()
        wall = time.perf_counter() - start
        history = [k for k in dr.kernel_history() if "codegen_time" in k]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, was)
    compile_ms = sum(k["codegen_time"] + k["backend_time"] for k in history)
    execution_ms = sum(k["execution_time"] for k in history)
    hits = sum(1 for k in history if k.get("cache_hit"))
    return result, Timing(wall, compile_ms / 1000, execution_ms / 1000, len(history), hits)
