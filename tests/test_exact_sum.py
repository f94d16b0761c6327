"""The error-free transformations of :mod:`reference.equations.exact_sum`, against exact rationals.

Seeded random operands across scales 1e-8 to 1e8, in float64 and float32;
every result is compared with :class:`fractions.Fraction` arithmetic on the
same floats.
"""

from fractions import Fraction

import numpy as np
import pytest

from reference.equations.exact_sum import dot2, two_sum
from reference.equations.ops import split, two_product

DTYPES = (np.float64, np.float32)


def operands(rng, dtype, size=2000):
    """Random signs and significands times ``10^k``, ``k`` uniform in ``[-8, 8]``."""
    return (rng.choice([-1.0, 1.0], size) * rng.uniform(1, 10, size) * 10.0 ** rng.uniform(-8, 8, size)).astype(dtype)


def exact(values):
    return [Fraction(float(v)) for v in np.ravel(values)]


@pytest.mark.parametrize("dtype", DTYPES)
def test_two_sum_is_exact(rng, dtype):
    a, b = operands(rng, dtype), operands(rng, dtype)
    s, e = two_sum(a, b)
    assert s.dtype == dtype and np.array_equal(s, a + b)
    for x, y, s_i, e_i in zip(exact(a), exact(b), exact(s), exact(e)):
        assert s_i + e_i == x + y


@pytest.mark.parametrize("dtype", DTYPES)
def test_split_halves_are_exact_and_short(rng, dtype):
    """``a = hi + lo``, each with at most half the significand's bits, so their products are exact."""
    a = operands(rng, dtype)
    hi, lo = split(a)
    half = -(-(np.finfo(dtype).nmant + 1) // 2)
    for x, h, l in zip(exact(a), exact(hi), exact(lo)):
        assert h + l == x
        assert significant_bits(h) <= half and significant_bits(l) <= half


def significant_bits(q: Fraction) -> int:
    """Bits of the odd integer ``m`` in ``q = m 2^k`` (0 for 0)."""
    m = abs(q.numerator)
    return (m >> ((m & -m).bit_length() - 1)).bit_length() if m else 0


@pytest.mark.parametrize("dtype", DTYPES)
def test_two_product_is_exact(rng, dtype):
    a, b = operands(rng, dtype), operands(rng, dtype)
    p, e = two_product(a, b)
    assert p.dtype == dtype and np.array_equal(p, a * b)
    for x, y, p_i, e_i in zip(exact(a), exact(b), exact(p), exact(e)):
        assert p_i + e_i == x * y


def test_float32_products_are_exact_in_float64(rng):
    """24 + 24 significand bits fit float64's 53: the product rounds to itself, and TwoProduct's error is 0."""
    a, b = operands(rng, np.float32), operands(rng, np.float32)
    wide = a.astype(np.float64) * b.astype(np.float64)
    for x, y, w in zip(exact(a), exact(b), exact(wide)):
        assert w == x * y
    assert not two_product(a.astype(np.float64), b.astype(np.float64))[1].any()


@pytest.mark.parametrize("dtype", DTYPES)
def test_dot2_is_as_accurate_as_twice_the_precision(rng, dtype):
    """``|hi + lo - x.y| <= gamma_n^2 sum |x_i y_i|`` on random dot products of 6 terms."""
    n, trials = 6, 300
    u = Fraction(float(np.finfo(dtype).eps)) / 2
    gamma = n * u / (1 - n * u)
    xs, ys = operands(rng, dtype, (n, trials)), operands(rng, dtype, (n, trials))
    hi, lo = dot2(list(xs), list(ys))
    assert hi.dtype == dtype and np.array_equal(hi, hi + lo)
    for k in range(trials):
        x, y = exact(xs[:, k]), exact(ys[:, k])
        value = sum(x_i * y_i for x_i, y_i in zip(x, y))
        assert abs(Fraction(float(hi[k])) + Fraction(float(lo[k])) - value) <= gamma**2 * sum(
            abs(x_i * y_i) for x_i, y_i in zip(x, y))


@pytest.mark.parametrize("dtype", DTYPES)
def test_dot2_keeps_the_digits_that_the_plain_sum_loses(rng, dtype):
    """``x^2 + y^2 - z^2`` with ``z`` a part in 10^4 short of ``hypot(x, y)`` (the report's ``c``
    when the camera nearly touches a sphere): the plain sum is off by thousands of u, Dot2 is within
    one rounding (u, times 1 + gamma_3^2 (x^2 + y^2 + z^2)/|c|) of the exact value."""
    eps = np.finfo(dtype).eps
    x = operands(rng, dtype, 500)
    y = (x * dtype(1e-2) * rng.uniform(1, 2, 500).astype(dtype)).astype(dtype)
    z = (np.hypot(x.astype(np.float64), y.astype(np.float64)) * (1 - 1e-4)).astype(dtype)
    naive = x * x + y * y - z * z
    hi, _ = dot2([x, y, z], [x, y, -z])
    worst_naive = worst_dot2 = 0.0
    for xi, yi, zi, n_i, h_i in zip(exact(x), exact(y), exact(z), exact(naive), exact(hi)):
        value = xi * xi + yi * yi - zi * zi
        if value:
            worst_naive = max(worst_naive, float(abs(n_i - value) / abs(value)))
            worst_dot2 = max(worst_dot2, float(abs(h_i - value) / abs(value)))
    assert worst_dot2 <= eps / 2 * 1.05 and worst_naive > 1000 * eps
