"""Fixtures shared by the Mitsuba cross-checks (``tests/test_validation_*.py``).

Mitsuba is imported through ``pytest.importorskip`` so that, without the
``validation`` extra, these tests are skipped with that reason and the rest of
the suite runs.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from reference import load_scene

ROOT = Path(__file__).resolve().parent.parent
#: The report's figures, one scene file each (``figures/scenes/figNN_slug.toml``).
FIGURE_SCENES = sorted((ROOT / "figures" / "scenes").glob("fig*.toml"))
#: Scenes written to stress the geometry and shading checks.
GEOMETRY_SCENES = sorted((ROOT / "validation" / "scenes").glob("geo_*.toml"))
SHADING_SCENES = sorted((ROOT / "validation" / "scenes").glob("shade_*.toml"))
#: Scenes beyond `make paper`'s set: the stable numerics, a pixel centre at a stripe pole (small, run as they are).
EXTRA_SCENES = sorted((ROOT / "validation" / "scenes" / "extra").glob("*.toml"))
#: Test resolution: the longer image side, in pixels (the CLI runs the scenes' own 256).
TEST_SIDE = 64


def require_mitsuba():
    """The ``mitsuba`` module, or a skip saying why it is missing."""
    return pytest.importorskip("mitsuba", reason="mitsuba is not installed (pip install '.[validation]')")


def small(path: Path, side: int = TEST_SIDE):
    """A scene file loaded at ``side`` pixels along its longer axis, keeping its aspect."""
    scene = load_scene(path)
    n, m = scene.camera.resolution
    scale = side / max(n, m)
    return load_scene(path, [f"camera.resolution=[{max(1, round(n * scale))}, {max(1, round(m * scale))}]"])


@pytest.fixture(scope="session")
def chosen_variant():
    """The variant :func:`validation.mitsuba.variant.choose_variant` picks here, and why."""
    require_mitsuba()
    from validation.mitsuba.variant import choose_variant

    return choose_variant()


@pytest.fixture
def mi(chosen_variant):
    """Mitsuba, set to the chosen variant (tests that switch variants get it back)."""
    from validation.mitsuba.variant import use_variant

    return use_variant(chosen_variant[0])


def plugin_types(data: dict) -> set[str]:
    """Every ``type`` in a Mitsuba scene dictionary, nested ones too."""
    found = set()
    for value in data.values():
        if isinstance(value, dict):
            found.add(value.get("type"))
            found |= plugin_types(value)
    return found
