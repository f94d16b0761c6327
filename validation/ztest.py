"""The statistical test of Mitsuba's ``src/render/tests/test_renders.py``, and its negative control.

Per pixel and channel, ``z = |mean - reference| sqrt(spp / max(var, 1e-4))``
with ``var`` the per-sample variance of the test image (Mitsuba's ``moment``
integrator), a two-sided p-value from the standard normal, the significance
``alpha = 1 - (1 - 0.01)^(1/pixels)`` after Sidak's correction for the many
tests, and a pass when at least 99.75 % of the pixels pass (passing channels
counted over 3). As there, the test runs in XYZ.

Its power (:func:`rejection_power`, :func:`min_detectable_bias`) is computed
from the per-pixel variances, the Sidak threshold and the 99.75 % rule, and
chooses the sample count (:func:`samples_for_power`).
"""

from __future__ import annotations

import math

import numpy as np

#: The Z-test of ``test_renders.py``: significance before the Sidak correction,
#: the share of pixels that must pass, and the floor of the per-pixel variance.
SIGNIFICANCE = 0.01
REQUIRED_FRACTION = 0.9975
VARIANCE_FLOOR = 1e-4
#: The negative control: our image scaled by this must fail the Z-test.
NEGATIVE_CONTROL_SCALE = 1.02


def ztest(mean: np.ndarray, variance: np.ndarray, spp: int, reference: np.ndarray) -> np.ndarray:
    """p-values of ``test_renders.py``'s Z-test: ``z = |mean - reference| sqrt(spp / max(var, 1e-4))``."""
    from math import erf

    z = np.abs(mean - reference) * np.sqrt(spp / np.maximum(variance, VARIANCE_FLOOR))
    cdf = 0.5 * (1.0 + np.vectorize(erf)(z / math.sqrt(2.0)))
    return 2.0 * (1.0 - cdf)


def sidak_alpha(pixels: int) -> float:
    """The per-pixel significance after Sidak's correction for ``pixels`` tests."""
    return 1.0 - (1.0 - SIGNIFICANCE) ** (1.0 / pixels)


def pass_fraction(p_value: np.ndarray, alpha: float) -> float:
    """Share of pixels passing, counted as ``test_renders.py`` does (passing channels / 3)."""
    pixels = p_value.shape[0] * p_value.shape[1]
    return float(np.count_nonzero(p_value > alpha) / 3 / pixels)


#: The power at which :func:`min_detectable_bias` is stated, and the bias the check must see (1 %): the one
#: threshold of "tested". A scene whose Z-test cannot see a uniform scaling of our image by TARGET_BIAS at
#: POWER is "not tested" (the README and the paper state this value from the records' ``target_bias``).
POWER = 0.9
TARGET_BIAS = 0.01


def _normal_cdf(x: np.ndarray) -> np.ndarray:
    """The standard normal CDF, elementwise: ``erfc(-x / sqrt 2) / 2`` by the Chebyshev fit of
    Press et al., *Numerical Recipes* (``erfcc``), relative error below ``1.2e-7`` everywhere."""
    x = -np.asarray(x, dtype=np.float64) / math.sqrt(2.0)
    z = np.abs(x)
    t = 1.0 / (1.0 + 0.5 * z)
    poly = -1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 + t * (-0.18628806 + t * (
        0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277))))))))
    erfc = t * np.exp(-z * z + poly)
    return 0.5 * np.where(x >= 0, erfc, 2.0 - erfc)


def rejection_power(bias: float, variance: np.ndarray, spp: int, reference: np.ndarray, alpha: float) -> float:
    """The probability that the Z-test rejects a reference off by the relative ``bias``.

    Per pixel and channel the test's mean is normal about the true value with
    ``sigma = sqrt(var / spp)`` (``var`` the per-sample variance, taken as
    the truth), and the test's scale is ``s = sqrt(max(var, floor) / spp)``.
    A reference ``(1 + bias)`` times the true value ``x`` then fails that
    channel with probability ``p = Phi((b|x| - z s)/sigma) + Phi((-b|x| - z s)/sigma)``,
    ``z = Phi^-1(1 - alpha/2)`` (the Sidak threshold). The test rejects when
    more than ``3 P (1 -`` :data:`REQUIRED_FRACTION` ``)`` of the ``3 P``
    channels fail (the 99.75 % rule), and the count of failing channels is
    a sum of independent Bernoulli(``p``): normal, of mean ``sum p`` and
    variance ``sum p (1 - p)``, which gives the power.
    """
    from statistics import NormalDist

    z = NormalDist().inv_cdf(1 - alpha / 2)
    shift = bias * np.abs(reference).ravel()
    scale = np.sqrt(np.maximum(variance, VARIANCE_FLOOR).ravel() / spp)
    sigma = np.sqrt(np.maximum(variance, 0.0).ravel() / spp)
    fails = np.where(sigma > 0, 0.0, (shift > z * scale).astype(float))
    noisy = sigma > 0
    if noisy.any():
        fails[noisy] = (_normal_cdf((shift[noisy] - z * scale[noisy]) / sigma[noisy])
                        + _normal_cdf((-shift[noisy] - z * scale[noisy]) / sigma[noisy]))
    threshold = (1 - REQUIRED_FRACTION) * shift.size
    mean, spread = float(fails.sum()), float(np.sqrt(np.sum(fails * (1 - fails))))
    if spread == 0:
        return float(mean > threshold)
    return float(_normal_cdf((mean - threshold) / spread))


def min_detectable_bias(variance: np.ndarray, spp: int, reference: np.ndarray, alpha: float,
                        power: float = POWER) -> float:
    """The smallest relative bias the Z-test rejects with probability ``power`` (:func:`rejection_power`).

    Found by bisection over ``[1e-6, 10]`` in log scale (the power grows with
    the bias); ``inf`` where even a bias of 10 is not seen (an image too dark
    for the variance floor, say).
    """
    low, high = 1e-6, 10.0
    if rejection_power(high, variance, spp, reference, alpha) < power:
        return math.inf
    if rejection_power(low, variance, spp, reference, alpha) >= power:
        return low
    for _ in range(30):
        middle = math.sqrt(low * high)
        if rejection_power(middle, variance, spp, reference, alpha) >= power:
            high = middle
        else:
            low = middle
    return high


def samples_for_power(variance: np.ndarray, pilot_spp: int, reference: np.ndarray, alpha: float, fewest: int,
                      largest: int, bias: float = TARGET_BIAS) -> int:
    """The fewest samples per pixel, from ``fewest`` up to ``largest`` by factors of 4 (Mitsuba's
    ``stratified`` sampler takes squares of powers of two), at which a pilot's per-sample
    ``variance`` (of ``pilot_spp`` samples) predicts :func:`min_detectable_bias` ``<= bias``;
    ``largest`` if none does."""
    del pilot_spp  # the per-sample variance does not depend on it; the mean's does, through spp
    spp = fewest
    while spp < largest and min_detectable_bias(variance, spp, reference, alpha) > bias:
        spp *= 4
    return min(spp, largest)


def to_xyz(rgb: np.ndarray) -> np.ndarray:
    """Linear sRGB to XYZ with Mitsuba's own conversion (the Z-test runs in XYZ, as in ``test_renders.py``)."""
    import mitsuba as mi

    bitmap = mi.Bitmap(np.ascontiguousarray(rgb, dtype=np.float64), mi.Bitmap.PixelFormat.RGB)
    return np.array(bitmap.convert(mi.Bitmap.PixelFormat.XYZ, mi.Struct.Type.Float64, False), dtype=np.float64)
