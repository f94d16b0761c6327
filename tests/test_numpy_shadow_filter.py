"""The NumPy backend's shadow segments (reference.numpy_backend.shadows.segment): the floating-point filter first,
the stable test only where it cannot decide, and the verdicts those of the stable test alone, bit for bit.

On the segments of tests/test_shadow_filter.py (fuzzed scenes at scales 1e-3 to 1e3, and the hit points of the
stability catalogue, each starting on a surface) in both precisions, and on the NumPy images of the catalogue's
shadowed scenes; the segments sent to the stable test are counted.
"""

from dataclasses import replace

import numpy as np
import pytest

from reference import render
from reference.equations import shadow
from reference.numpy_backend import shadows
from tests.test_shadow_filter import PRECISIONS, catalogue_segments, fuzzed_segments, shadowed
from validation.stability.cases import cases


def compare(segments, monkeypatch):
    """``(segments, sent, differing)``: how many segments there were, how many of them the filtered test sent to
    the stable test, and how many verdicts differ between the filtered and the stable-only test."""
    sent = []
    stable = shadow.segment_blocked

    def counted(origin, *args, **kwargs):
        sent.append(np.size(origin[0]))
        return stable(origin, *args, **kwargs)

    total = differing = 0
    for origin, direction, t_max, centres, radii in segments:
        with np.errstate(all="ignore"):
            for centre, radius in zip(centres, radii):
                alone = shadows.segment(origin, direction, t_max, tuple(centre), radius, filtered=False)
                with monkeypatch.context() as patch:
                    patch.setattr(shadow, "segment_blocked", counted)
                    filtered = shadows.segment(origin, direction, t_max, tuple(centre), radius)
                assert filtered.dtype == alone.dtype == bool and filtered.shape == alone.shape
                total += alone.size
                differing += int((filtered != alone).sum())
    return total, sum(sent), differing


@pytest.mark.parametrize("precision", PRECISIONS)
def test_filtered_verdicts_are_the_stable_ones_on_fuzzed_segments(rng, precision, monkeypatch):
    total, sent, differing = compare(fuzzed_segments(rng, np.dtype(precision)), monkeypatch)
    assert differing == 0
    # few fall back: below one in a hundred (a quarter of these segments aim exactly at a rim, a third end
    # exactly at the sphere they aim at), and some do (the stable test is exercised)
    assert 0 < sent <= 1e-2 * total, f"{sent} of {total} sent to the stable test"


@pytest.mark.parametrize("precision", PRECISIONS)
def test_filtered_verdicts_are_the_stable_ones_on_the_stability_catalogue(precision, monkeypatch):
    total, sent, differing = compare(catalogue_segments(np.dtype(precision)), monkeypatch)
    assert total > 10_000
    assert differing == 0
    # every segment starts on the sphere tested (a sphere listed twice): those the filter cannot tell from the
    # surface fall back, and the others are decided in the render's precision
    assert 0 < sent < total, f"{sent} of {total} sent to the stable test"


def test_a_wrong_filter_is_caught(rng, monkeypatch):
    # the check itself: without the bound (K = 0) the filtered verdicts differ from the stable ones
    monkeypatch.setattr(shadow, "FILTER_SAFETY", 0.0)
    *_, differing = compare(fuzzed_segments(rng, np.dtype("float32")), monkeypatch)
    assert differing > 0


@pytest.mark.parametrize("precision", PRECISIONS)
def test_numpy_images_with_the_filter_are_the_stable_ones_bit_for_bit(precision, monkeypatch):
    compared = 0
    for case in cases(resolution=16):
        scene = shadowed(case.scene)
        scene = replace(scene, render=replace(scene.render, precision=precision, backend="numpy"))
        with np.errstate(all="ignore"):
            filtered = render(scene)
            with monkeypatch.context() as patch:
                patch.setattr(shadows, "segment", lambda *args: shadow.segment_blocked(*args[:5]))
                alone = render(scene)
        np.testing.assert_array_equal(filtered.image, alone.image, err_msg=case.name)
        np.testing.assert_array_equal(filtered.z, alone.z, err_msg=case.name)
        compared += 1
    assert compared > 10
