"""The documentation's promises: its code blocks run, and Mitsuba works from the project's environment.

Every fenced code block of ``README.md`` and ``docs/*.md`` runs here, page by page in
the order written, from a temporary folder that holds the project's scene folders
(Sybil parses the Markdown; ``python`` blocks share one namespace per page, ``sh``
blocks run in bash and must exit 0). The tutorials (``docs/tutorials/``) are
notebooks that ``make docs`` executes; ``test_the_docs_build_without_a_warning``
builds the site as ``make docs`` does.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: The one-liner a Mitsuba user tries first (issue: it aborted with "LLVM ERROR: Cannot select ... fminimum").
MITSUBA_ONE_LINER = ("import mitsuba as mi; mi.set_variant('llvm_ad_rgb'); "
                     "mi.render(mi.load_dict(mi.cornell_box()))")


def environment_without(*names: str) -> dict[str, str]:
    """This process's environment without the variables ``names``."""
    return {key: value for key, value in os.environ.items() if key not in names}


@pytest.mark.validation
def test_mitsuba_renders_when_it_is_imported_first():
    pytest.importorskip("mitsuba", reason="mitsuba is not installed (pip install '.[validation]')")
    run = subprocess.run([sys.executable, "-c", MITSUBA_ONE_LINER + "; import os; print(os.environ['DRJIT_LIBLLVM_PATH'])"],
                         capture_output=True, text=True, cwd="/", timeout=300,
                         env=environment_without("DRJIT_LIBLLVM_PATH", "RAYCAST_NO_LIBLLVM_HOOK"))
    assert run.returncode == 0, f"exit {run.returncode}: {run.stderr[-2000:]}"
    assert "LLVM ERROR" not in run.stderr
    from reference.libllvm import environment_libllvm
    assert run.stdout.strip() == environment_libllvm()  # the environment's own libLLVM, chosen by the hook


def hook_state(**environment: str) -> str:
    """What a fresh interpreter of this environment has chosen after ``import drjit``, without rendering."""
    code = ("import sys, os; print(any(getattr(f, '__name__', '') == 'ChooseLibLLVM' for f in sys.meta_path)); "
            "import drjit; print(os.environ.get('DRJIT_LIBLLVM_PATH'))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/", timeout=120,
                         env={**environment_without("DRJIT_LIBLLVM_PATH", "RAYCAST_NO_LIBLLVM_HOOK"), **environment})
    assert run.returncode == 0, run.stderr
    return run.stdout


def test_the_startup_hook_leaves_a_users_libllvm_and_can_be_turned_off():
    pytest.importorskip("drjit", reason="drjit is not installed (pip install '.[drjit]')")
    assert hook_state(DRJIT_LIBLLVM_PATH="/my/libLLVM.so") == "True\n/my/libLLVM.so\n"
    assert hook_state(RAYCAST_NO_LIBLLVM_HOOK="1") == "False\nNone\n"
