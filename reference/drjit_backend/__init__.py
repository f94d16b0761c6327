"""The drjit backend: the renderer as one Dr.Jit kernel, fused and differentiable.

``render.backend = "drjit"`` in a scene file renders through :func:`render`.
The kernel (:mod:`.kernel`) calls the equations of :mod:`reference.equations`
with Dr.Jit arrays and this backend's operations (:data:`.ops.DRJIT`); what
is this backend's own is the device and array types (:mod:`.device`), the
scene as arrays with the culling grids (:mod:`.scene_arrays`), the symbolic
loops of the kernel, and gradients (:mod:`.gradients`). Because both
backends evaluate the same functions in the same order of operations, they
agree to the last bits where the arithmetic is the same (``+ - * /`` and
``sqrt`` are correctly rounded in both, and a fused multiply-add is exact;
``hypot`` and ``x^k`` are not, and differ by a few ulps).

Importing this package imports Dr.Jit, after choosing the libLLVM it loads
(:func:`reference.libllvm.prepare_libllvm`); :mod:`reference.render` imports
it only when a scene asks for this backend, so ``raycast render`` with the
NumPy backend never loads Dr.Jit. The device is ``cuda`` where Dr.Jit finds a
CUDA device, else ``llvm`` (:func:`.device.device`).
"""

from ..errors import SceneError
from ..libllvm import prepare_libllvm

prepare_libllvm()  # Dr.Jit loads its libLLVM when first imported: choose it before
try:
    import drjit  # noqa: F401
except ImportError as error:
    raise SceneError("render.backend", "", f"drjit is not installed ({error}); "
                     "pip install 'raycast-reference[drjit]'") from None

from .gradients import gradient  # noqa: E402
from .render import render  # noqa: E402

__all__ = ["gradient", "render"]
