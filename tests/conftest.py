"""Shared fixtures: a seeded random generator and small scene builders."""

import numpy as np
import pytest

import reference


def pytest_configure(config):
    """Choose the libLLVM before any test imports drjit, which loads it on import (reference.libllvm).

    A fallback of Mitsuba to ``scalar_spectral`` is an error here: the spectral tests need a JIT variant to
    finish in time, so they fail with the probe's reason (validation.mitsuba.variant.SlowFallbackWarning). Any other
    fallback from a JIT variant is a warning, in the summary that ``-q`` shows.
    """
    from reference.libllvm import prepare_libllvm

    prepare_libllvm()
    config.addinivalue_line("filterwarnings", "always::validation.mitsuba.variant.FallbackWarning")
    config.addinivalue_line("filterwarnings", "error::validation.mitsuba.variant.SlowFallbackWarning")  # takes precedence


def pytest_report_header(config):
    return ("mitsuba: a fallback from a JIT variant is a FallbackWarning in the warnings summary; "
            "one to scalar_spectral fails the tests that need it")

#: The one tolerance of analytic float64 checks (colour-science style: defined once).
TOLERANCE = 1e-12


@pytest.fixture
def rng():
    """A seeded generator, so every random case is reproducible."""
    return np.random.default_rng(20261213)


def make_scene(spheres=(), lights=(), **tables):
    """A validated scene from plain dictionaries, e.g. ``make_scene([{"center": [0, 0, 5], "radius": 1}])``."""
    data = {"spheres": list(spheres), "lights": list(lights), **tables}
    return reference.scene_from_dict(data, "<test>")
