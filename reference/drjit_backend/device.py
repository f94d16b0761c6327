"""The device and the Dr.Jit array types of the drjit backend."""

from __future__ import annotations

from dataclasses import dataclass

import drjit as dr

from ..errors import SceneError
from ..libllvm import libllvm_fix

#: The oldest libLLVM Dr.Jit's LLVM backend renders with (older ones abort on its kernels).
LLVM_MAJOR = 17


def device() -> tuple[str, str]:
    """The Dr.Jit device the drjit backend runs on, and why: ``("cuda", ...)`` where Dr.Jit finds a CUDA
    device, else ``("llvm", ...)``.

    Raises
    ------
    SceneError
        Dr.Jit has neither backend, or its libLLVM is older than :data:`LLVM_MAJOR`.
    """
    if dr.has_backend(dr.JitBackend.CUDA):
        return "cuda", "a CUDA device was found"
    version = dr.detail.llvm_version()
    if dr.has_backend(dr.JitBackend.LLVM) and version[0] >= LLVM_MAJOR:
        return "llvm", f"no CUDA device; Dr.Jit's LLVM backend on the CPU (libLLVM {'.'.join(map(str, version))})"
    found = f"libLLVM {'.'.join(map(str, version))}" if version[0] >= 0 else "no libLLVM"
    raise SceneError("render.backend", "", f"Dr.Jit found no CUDA device and {found}; its LLVM backend needs "
                     f"libLLVM >= {LLVM_MAJOR}: {libllvm_fix()}")


@dataclass(frozen=True)
class Types:
    """The Dr.Jit array types of one precision on one device (always the AD variants)."""

    Float: type
    UInt: type
    Int: type
    Bool: type
    Tensor: type
    Array3: type


def types(precision: str, where: str | None = None) -> Types:
    """The array types for ``precision`` (``"float64"`` or ``"float32"``) on ``where`` (default :func:`device`)."""
    module = getattr(dr, where or device()[0]).ad
    if precision == "float64":
        return Types(module.Float64, module.UInt32, module.Int32, module.Bool, module.TensorXf64, module.Array3f64)
    return Types(module.Float, module.UInt32, module.Int32, module.Bool, module.TensorXf, module.Array3f)
