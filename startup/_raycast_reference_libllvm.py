"""Choose Dr.Jit's libLLVM before ``drjit`` or ``mitsuba`` is first imported, whatever the user imports first.

This module is installed at the top of ``site-packages`` with the project, and
``raycast_reference_libllvm.pth`` imports it when the environment's Python
starts. It only puts :class:`ChooseLibLLVM` on ``sys.meta_path`` (no other
import, so start-up stays as fast as before). When ``drjit`` or ``mitsuba`` is
first imported, the finder steps aside and calls
:func:`reference.libllvm.prepare_libllvm`, which sets ``DRJIT_LIBLLVM_PATH``
to this environment's libLLVM unless the user has set it. Without it, Dr.Jit
1.5 loads the system's libLLVM, and on a system whose libLLVM is older than 17
the first render aborts with ``LLVM ERROR: Cannot select ... fminimum``.

Set ``RAYCAST_NO_LIBLLVM_HOOK=1`` to leave Dr.Jit's own choice alone.
"""

import os
import sys

#: The modules whose first import loads libLLVM (Mitsuba imports Dr.Jit).
TRIGGERS = ("drjit", "mitsuba")
#: Set (to anything non-empty) to turn the hook off.
OFF_VARIABLE = "RAYCAST_NO_LIBLLVM_HOOK"


class ChooseLibLLVM:
    """A meta path finder that finds nothing: on the first import of a trigger it chooses the libLLVM, then leaves."""

    @classmethod
    def find_spec(cls, name, path=None, target=None):
        if name.partition(".")[0] in TRIGGERS:
            uninstall()
            try:
                from reference.libllvm import prepare_libllvm
            except ImportError:  # the project's package was removed: leave Dr.Jit's own choice
                return None
            prepare_libllvm()
        return None


def install():
    """Put :class:`ChooseLibLLVM` first on ``sys.meta_path``, unless it is turned off or Dr.Jit is loaded."""
    if os.environ.get(OFF_VARIABLE) or any(name in sys.modules for name in TRIGGERS):
        return
    if ChooseLibLLVM not in sys.meta_path:
        sys.meta_path.insert(0, ChooseLibLLVM)


def uninstall():
    """Take :class:`ChooseLibLLVM` off ``sys.meta_path``."""
    while ChooseLibLLVM in sys.meta_path:
        sys.meta_path.remove(ChooseLibLLVM)


install()
