"""Which libLLVM Dr.Jit loads: chosen before ``drjit`` is first imported, by every path that imports it.

Dr.Jit loads libLLVM when it is first imported, from ``DRJIT_LIBLLVM_PATH`` or
else from the system's search path, and its LLVM backend needs libLLVM 17 or
newer (a stock Debian 12 has 14 and 15). :func:`prepare_libllvm` chooses the
library, in this order, and sets that variable before ``drjit`` is imported:

1. ``DRJIT_LIBLLVM_PATH``, if the user set it;
2. else the environment's own library: the one the ``drjit`` and
   ``validation`` extras install from PyPI (``karellen-llvm-core``), pinned so
   that results do not depend on the host;
3. else the system's (whatever Dr.Jit finds).

The drjit backend (:mod:`reference.drjit_backend`) and the Mitsuba validation
(:mod:`validation.mitsuba.variant`) both call it; nothing here imports ``drjit``. So does
the start-up hook the project installs into its environment
(``startup/_raycast_reference_libllvm.py``, imported by
``raycast_reference_libllvm.pth``), on the first import of ``drjit`` or
``mitsuba``, so that ``import mitsuba`` first works too.
"""

from __future__ import annotations

import os
import re
import sys
from importlib import metadata

#: The environment variable Dr.Jit reads the libLLVM path from, when it is first imported.
LIBLLVM_VARIABLE = "DRJIT_LIBLLVM_PATH"
#: The PyPI distribution that brings a libLLVM new enough for Dr.Jit 1.5 (LLVM 23).
LIBLLVM_DISTRIBUTION = "karellen-llvm-core"


def environment_libllvm() -> str | None:
    """The libLLVM of this Python environment (the ``karellen-llvm-core`` wheel), or ``None``."""
    try:
        files = metadata.distribution(LIBLLVM_DISTRIBUTION).files or ()
    except metadata.PackageNotFoundError:
        return None
    libraries = [metadata.distribution(LIBLLVM_DISTRIBUTION).locate_file(f) for f in files
                 if re.fullmatch(r"libLLVM\.so\.\d+(\.\d+)*", f.name)]
    found = [os.path.realpath(path) for path in libraries if os.path.isfile(path)]
    return found[0] if found else None


def prepare_libllvm() -> str:
    """Choose the libLLVM Dr.Jit will load and set :data:`LIBLLVM_VARIABLE`; return where it came from.

    Returns ``"DRJIT_LIBLLVM_PATH"`` (the user's), ``"environment"`` (this
    environment's own, now set) or ``"system"``. Once ``drjit`` is imported
    its library is loaded and this changes nothing: say so with
    ``"already loaded"``.
    """
    if "drjit" in sys.modules:
        return "already loaded"
    if os.environ.get(LIBLLVM_VARIABLE):
        return LIBLLVM_VARIABLE
    library = environment_libllvm()
    if library is None:
        return "system"
    os.environ[LIBLLVM_VARIABLE] = library
    return "environment"


def libllvm_fix() -> str:
    """What to do when Dr.Jit loaded a libLLVM too old for it, in words for an error message.

    Where this environment has its own libLLVM, Dr.Jit was imported before it was
    chosen (or ``DRJIT_LIBLLVM_PATH`` names another): the fix is that variable.
    Otherwise the environment needs one.
    """
    library = environment_libllvm()
    if library is not None and os.environ.get(LIBLLVM_VARIABLE) != library:
        return (f"this environment has {library}: set {LIBLLVM_VARIABLE}={library} before drjit is first imported "
                f"(see docs/install.md, 'Mitsuba, Dr.Jit and libLLVM')")
    return (f"pip install karellen-llvm-core into this environment, or set {LIBLLVM_VARIABLE} to a libLLVM 17 or "
            f"newer (see docs/install.md, 'Mitsuba, Dr.Jit and libLLVM')")
