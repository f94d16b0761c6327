"""The variant and libLLVM choice (validation.mitsuba.variant): a probe that renders, a fallback that says why.

The probe renders in a subprocess; these tests run it, and the commands, in
subprocesses too, with ``DRJIT_LIBLLVM_PATH`` set to libraries that fail:
once drjit is imported its libLLVM is loaded for good, so a library can only
be changed in a new process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from validation_fixtures import ROOT, chosen_variant, require_mitsuba  # noqa: F401 (a fixture)

require_mitsuba()

from validation.mitsuba import probe as probe_module  # noqa: E402
from reference.libllvm import LIBLLVM_VARIABLE, environment_libllvm  # noqa: E402
from validation.mitsuba.variant import PREFERRED, loaded_libllvm  # noqa: E402

pytestmark = pytest.mark.validation

#: The system libLLVM of a stock Debian 12, too old for Dr.Jit 1.5 (where this machine has it).
SYSTEM_LLVM_15 = Path("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1")
#: The notice a fallback prints, alone on its line.
NOTICE = "notice: Mitsuba runs in scalar_rgb (slow) because "


def environment(libllvm: str | None) -> dict:
    """This process's environment with ``DRJIT_LIBLLVM_PATH`` set to ``libllvm``, or unset (``None``)."""
    env = {k: v for k, v in os.environ.items() if k != LIBLLVM_VARIABLE}
    if libllvm is not None:
        env[LIBLLVM_VARIABLE] = libllvm
    return env


def run_python(code: str, libllvm: str | None) -> subprocess.CompletedProcess:
    """``python -c code`` in a fresh process whose ``DRJIT_LIBLLVM_PATH`` is ``libllvm`` (or unset)."""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=environment(libllvm),
                          cwd=ROOT, timeout=600)


CHOOSE = "from validation.mitsuba.variant import choose_variant; print(choose_variant()[0])"
#: The same for raycast spectral's candidates.
CHOOSE_SPECTRAL = ("from validation.spectral import SPECTRAL_VARIANTS; from validation.mitsuba.variant import choose_variant; "
                   "print(choose_variant(None, SPECTRAL_VARIANTS)[0])")


def test_the_probe_scene_has_the_closed_form_of_its_centre_pixel():
    scene = probe_module.probe_scene()
    directional, point = probe_module.closed_form(scene)
    # directional: n.l = 0.8, R = (-0.6, 0, -0.8), v.R = 0.8; lambert 0.8, specular 0.5, k = 4
    assert directional == pytest.approx(np.array([0.9, 0.6, 0.3]) * (0.8 * 0.8 + 0.5 * 0.8**4) * [1, 0.5, 0.25])
    # point at (0, 1.5, 0) seen from P = (0, 0, 2): l = (0, 0.6, -0.8), the same cosines
    assert point == pytest.approx(np.array([0.9, 0.6, 0.3]) * (0.8 * 0.8 + 0.5 * 0.8**4) * [0.3, 1.5, 0.75])


def test_without_a_users_choice_the_environments_llvm_is_loaded_and_renders():
    library = environment_libllvm()
    if library is None:
        pytest.skip("karellen-llvm-core is not installed in this environment (no wheel for this platform)")
    works, why, libllvm = probe_with(None)
    assert works, why
    assert libllvm["path"] == library and int(libllvm["version"].split(".")[0]) >= 17


def test_this_process_loaded_the_chosen_library(chosen_variant):
    import drjit  # noqa: F401  (loads libLLVM, as Mitsuba does)

    libllvm = loaded_libllvm()
    if chosen_variant[0] == "llvm_ad_rgb":
        assert int(libllvm["version"].split(".")[0]) >= 17 and Path(libllvm["path"]).is_file()
    assert chosen_variant[0] in PREFERRED and chosen_variant[1]


@pytest.mark.parametrize("choose, probed, fallback", [(CHOOSE, "llvm_ad_rgb", "scalar_rgb"),
                                                     (CHOOSE_SPECTRAL, "llvm_ad_spectral", "scalar_spectral")])
def test_a_file_that_is_not_llvm_falls_back_to_scalar_with_one_notice(tmp_path, choose, probed, fallback):
    fake = tmp_path / "libLLVM.so.99"
    fake.write_text("not a library\n")
    done = run_python(choose, str(fake))
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [fallback]
    lines = done.stderr.strip().splitlines()
    notices = [line for line in lines if line.startswith(NOTICE.replace("scalar_rgb", fallback))]
    assert len(notices) == 1 and f"{probed}: " in notices[0], done.stderr


@pytest.mark.skipif(not SYSTEM_LLVM_15.exists(), reason=f"{SYSTEM_LLVM_15} is not on this machine")
def test_the_stock_libllvm_15_renders_nothing_and_falls_back():
    works, why, _ = probe_with(str(SYSTEM_LLVM_15))
    assert not works and ("signal" in why or "Cannot select" in why), why
    done = run_python(CHOOSE, str(SYSTEM_LLVM_15))
    assert done.stdout.split() == ["scalar_rgb"] and done.stderr.count(NOTICE) == 1, done.stderr


def probe_with(libllvm: str | None) -> tuple[bool, str, dict]:
    """:func:`validation.mitsuba.variant.probe` of ``llvm_ad_rgb`` in a process whose ``DRJIT_LIBLLVM_PATH`` is ``libllvm``."""
    code = "import json; from validation.mitsuba.variant import probe; print(json.dumps(probe('llvm_ad_rgb')))"
    done = run_python(code, libllvm)
    return tuple(json.loads(done.stdout.strip().splitlines()[-1]))


def test_validate_geometry_records_the_variant_and_libllvm(tmp_path):
    """The issue's "done when", as a user without DRJIT_LIBLLVM_PATH runs it."""
    if environment_libllvm() is None:
        pytest.skip("this environment brings no libLLVM (no karellen-llvm-core wheel for this platform)")
    out = tmp_path / "geometry.json"
    done = subprocess.run([sys.executable, "-m", "raycast", "validate", "geometry",
                           "figures/scenes/fig01_two_spheres.toml", "--json", str(out)],
                          capture_output=True, text=True, cwd=ROOT, env=environment(None), timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads(out.read_text())["fig01_two_spheres"]
    assert summary["variant"] == "llvm_ad_rgb", summary["variant_reason"]
    assert int(summary["libllvm"]["version"].split(".")[0]) >= 17
    recorded = summary["libllvm"]["path"]  # the environment's own, written without this machine's path
    assert recorded.startswith("<environment>/") and Path(recorded.replace("<environment>", sys.prefix, 1)).is_file()


# --------------------------------------------------------------------------- spectral variants

def test_the_spectral_probe_scene_is_achromatic_with_the_rgb_closed_form():
    scene = probe_module.spectral_probe_scene()
    assert all(tuple(sphere.albedo) == probe_module.GREY for sphere in scene.spheres)
    assert all(light.color == (1.0, 1.0, 1.0) for light in scene.lights)
    # the closed form does not depend on the field of view: the centre pixel's ray is the optical axis
    grey = np.array(probe_module.GREY) * (0.8 * 0.8 + 0.5 * 0.8**4)
    directional, point = probe_module.closed_form(scene)
    assert directional == pytest.approx(grey) and point == pytest.approx(grey * 1.5)


def test_the_spectral_probe_renders_in_llvm_ad_spectral():
    if environment_libllvm() is None:
        pytest.skip("this environment brings no libLLVM (no karellen-llvm-core wheel for this platform)")
    code = "import json; from validation.mitsuba.variant import probe; print(json.dumps(probe('llvm_ad_spectral')))"
    works, why, libllvm = json.loads(run_python(code, None).stdout.strip().splitlines()[-1])
    assert works, why
    assert int(libllvm["version"].split(".")[0]) >= 17
    done = run_python(CHOOSE_SPECTRAL, None)
    assert done.stdout.split() == ["llvm_ad_spectral"], done.stderr


def test_the_spectral_probe_fails_a_render_two_percent_off_its_closed_form():
    """2 % is 20 times the spectral probe's tolerance (the measured error is 2e-4)."""
    code = ("from validation.mitsuba import probe\nfrom validation.mitsuba.variant import prepare_libllvm\nprepare_libllvm()\n"
            "probe.closed_form = (lambda f: lambda scene: [1.02 * t for t in f(scene)])(probe.closed_form)\n"
            "print(repr(probe.check('llvm_ad_spectral')))")
    done = run_python(code, None)
    assert done.returncode == 0, done.stderr
    assert "moment rendered" in done.stdout, done.stdout


# --------------------------------------------------------------------------- a test run's fallbacks


def _failing_probes(monkeypatch):
    from validation.mitsuba import variant

    monkeypatch.setattr(variant, "built_variants", lambda: ("scalar_rgb", "llvm_ad_rgb", "scalar_spectral",
                                                             "llvm_ad_spectral"))
    monkeypatch.setattr(variant, "probe", lambda name: (False, "RuntimeError: the probe's own words", {}))
    return variant


def test_a_fallback_is_a_warning_the_quiet_summary_shows(monkeypatch, capsys):
    variant = _failing_probes(monkeypatch)
    with pytest.warns(variant.FallbackWarning, match="llvm_ad_rgb: RuntimeError: the probe's own words"):
        assert variant.choose_variant()[0] == "scalar_rgb"
    assert capsys.readouterr().err.startswith(NOTICE)


def test_a_fallback_to_scalar_spectral_fails_the_test_with_the_probes_reason(monkeypatch):
    from validation.spectral import SPECTRAL_VARIANTS

    variant = _failing_probes(monkeypatch)
    with pytest.raises(variant.SlowFallbackWarning, match="llvm_ad_spectral: RuntimeError: the probe's own words"):
        variant.choose_variant(None, SPECTRAL_VARIANTS)


def test_the_command_line_says_a_fallback_once(tmp_path):
    """raycast prints the notice line, and no warning besides."""
    fake = tmp_path / "libLLVM.so.99"
    fake.write_text("not a library\n")
    scene = tmp_path / "s.toml"
    scene.write_text("[camera]\nresolution = [2, 2]\n")
    done = subprocess.run([sys.executable, "-m", "raycast", "validate", "geometry", str(scene)], capture_output=True,
                          text=True, env=environment(str(fake)), cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()  # Dr.Jit's own jit_find_library() lines come first
    assert [line for line in lines if NOTICE in line] == [next(line for line in lines if line.startswith(NOTICE))]
    assert "Warning" not in done.stderr and lines[-2].startswith("s: pass"), lines
    assert lines[-1].startswith("note: this check rejects 0 of the 13 mutants"), lines  # none changes an empty scene


def test_every_scene_of_the_validation_loads_on_one_thread(monkeypatch, tmp_path, capsys):
    import mitsuba

    from raycast.cli import main

    calls = []
    original = mitsuba.load_dict

    def recording(data, *args, **kwargs):
        if data.get("type") == "scene":
            calls.append(kwargs.get("parallel", args[0] if args else True))
        return original(data, *args, **kwargs)

    monkeypatch.setattr(mitsuba, "load_dict", recording)
    scene = tmp_path / "s.toml"
    scene.write_text("[camera]\nresolution = [4, 4]\n[[spheres]]\ncenter = [0, 0, 5]\nradius = 1\n[[lights]]\n"
                     "position = [0, 1, 0]\n")
    for extra in ([], ["--spp", "1"]):
        kind = "shading" if extra else "geometry"
        assert main(["validate", kind, str(scene), "--variant", "scalar_rgb", *extra]) in (0, 1, 3)  # 3: not tested
    capsys.readouterr()
    assert calls and set(calls) == {False}, calls
