"""What a render returns, whichever backend ran it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The arrays :func:`reference.render` can return.
OUTPUTS = ("image", "z", "sphere", "normal")


@dataclass(frozen=True)
class RenderResult:
    """What :func:`reference.render` returns, all in output orientation (after the flip).

    image : (N, M, 3) float, unclipped, after the dynamic-range scale and post.
    z : (N, M) camera-space z of the nearest hit at the pixel centre, ``inf`` for none.
    sphere : (N, M) int32 index of that sphere in the scene, ``-1`` for none.
    normal : (N, M, 3) camera-space unit normal there, 0 for none.
    Arrays not asked for are ``None``.
    backend : which backend ran: ``"numpy"``, or ``"drjit llvm"`` / ``"drjit cuda"`` (the drjit
    backend and the Dr.Jit device it ran on, :func:`reference.drjit_backend.device.device`).
    """

    image: np.ndarray | None
    z: np.ndarray | None
    sphere: np.ndarray | None
    normal: np.ndarray | None
    dynamic_range_scale: float
    backend: str = "numpy"
