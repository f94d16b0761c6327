"""The operations of :class:`reference.equations.ops.Ops` on Dr.Jit arrays.

With these, the kernel runs the equations of :mod:`reference.equations`
exactly as the NumPy backend does. Each is the Dr.Jit counterpart of the
NumPy function of the same role; where Dr.Jit lacks one (``frexp``,
``ldexp``) or its special values differ from NumPy's (``power``), it is
written here from its definition.
"""

from __future__ import annotations

import contextlib
import math

import drjit as dr
import numpy as np

from ..equations.ops import Ops

#: Dr.Jit's floating-point types and their NumPy dtypes.
DTYPES = {dr.VarType.Float32: np.float32, dr.VarType.Float64: np.float64}


def fma_two_product(a, b):
    """TwoProduct by a fused multiply-add: ``(p, e)``, ``p = fl(a b)``, ``e = fma(a, b, -p)``.

    Ogita-Rump-Oishi 2005, Algorithm 3.5: exact under the same conditions as
    Dekker's splitting (:func:`reference.equations.ops.two_product`), so the
    pair is the NumPy backend's to the bit, in 2 operations where Dekker's takes 17.
    """
    p = a * b
    return p, dr.fma(a, b, -p)


def exponent(x):
    """``numpy.frexp``'s exponent of a Float64 array (``2^(e-1) <= |x| < 2^e``), as Int32; 0 for 0.

    Read from the bits of ``x`` (a subnormal first scaled by ``2^64``).
    """
    Int = dr.int32_array_t(type(x))
    x = dr.abs(x)
    tiny = x < 2.0 ** -1022
    bits = dr.reinterpret_array(dr.uint64_array_t(type(x)), dr.select(tiny, x * 2.0 ** 64, x))
    e = Int((bits >> 52) & 0x7FF) - 1022 - dr.select(tiny, Int(64), Int(0))
    return dr.select(x > 0, e, Int(0))


def ldexp(x, e):
    """``x 2^e`` (``numpy.ldexp``) for a Float64 array ``x`` and an Int32 array ``e``.

    ``2^e = 2^(e - e//2) 2^(e//2)``, each factor a normal float64 built from
    its exponent bits (so any ``|e| <= 2044``); for ``e < 0`` the first factor
    is the one nearer 1, so the first product is exact and only the last can
    round, where the result is subnormal; for ``e > 0`` neither rounds unless
    the result overflows.
    """
    half = e >> 1
    Float, UInt = dr.float64_array_t(type(e)), dr.uint64_array_t(type(e))

    def power_of_two(k):
        return dr.reinterpret_array(Float, UInt(k + 1023) << 52)

    return x * power_of_two(e - half) * power_of_two(half)


def power(b, k):
    """``b^k`` for ``b >= 0`` (or NaN) with NumPy's special values: ``x^0 = 1`` (NaN too), ``0^k = 0``
    for ``k > 0``, ``1^NaN = 1``, and NaN otherwise where ``b`` or ``k`` is NaN.

    ``dr.power`` is ``exp2(k log2 b)``: within a few ulps of the image's
    peak of NumPy's ``pow`` (its error, relative, is about ``k |log b|`` ulps,
    and ``b^k k |log b| <= 1/e``). The gradient is taken on a safe base, so
    ``0^k`` has no NaN derivative in ``k``. A whole exponent known when the
    kernel is traced (a Python ``float``: not differentiated) is a chain of
    multiplications instead (``dr.power``'s repeated squaring, about ``log2 k``
    of them, a relative error below ``k`` ulps, within the same bound), some
    fifty operations fewer per light and sample.

    Dr.Jit 1.5's float64 ``exp2(x)`` is ``-inf`` for ``x`` in ``[-1024, -1023.5)``
    (its ``2^n`` built from exponent bits wraps at ``n = -1024``), so a ``b^k``
    there, positive and below ``2^-1023.5``, came out ``-inf``; it is 0, as
    ``exp2`` already flushes every result below ``2^-1022``. No ``b^k`` of a
    positive ``b`` is negative, so the select changes nothing else.
    """
    positive = b > 0
    if isinstance(k, (float, np.floating)):  # NumPy's special values, decided while tracing
        k = float(k)
        if k == 0:
            return dr.full(type(b), 1, dr.width(b))
        value = _not_negative(dr.power(dr.select(positive, b, 1), k))
        return dr.select(positive, value, dr.select(b == 0, 0, b))  # 0^k = 0 for k > 0; NaN stays NaN
    value = _not_negative(dr.power(dr.select(positive, b, 1), k))
    value = dr.select(positive, value, dr.select(b == 0, dr.select(k > 0, 0, math.nan), b))  # NaN stays NaN
    value = dr.select((b == 1) & dr.isnan(k), 1, value)
    return dr.select(k == 0, 1, value)


def _not_negative(value):
    """``value`` with its negative entries (``exp2``'s ``-inf`` of :func:`power`) set to 0; NaN stays NaN."""
    return dr.select(value < 0, 0, value)


def _is_array(value) -> bool:
    return dr.is_array_v(value)


def cast(value, like):
    """``value`` as an array of ``like``'s type (a Dr.Jit array of it already stays as it is)."""
    return value if type(value) is type(like) else type(like)(value)


def wide(value):
    """``value`` in float64: a Dr.Jit array as Float64, a Python number as it is."""
    return dr.float64_array_t(type(value))(value) if _is_array(value) else value


def narrow(value, like):
    """A Float64 ``value`` rounded once to ``like``'s type."""
    return type(like)(value)


def _dtype(like):
    return DTYPES[dr.type_v(like)]


#: Dr.Jit's operations.
DRJIT = Ops(
    name="drjit", where=dr.select, sqrt=dr.sqrt, abs=dr.abs, floor=dr.floor, hypot=dr.hypot,
    maximum=dr.maximum, minimum=dr.minimum, clip=dr.clip, isnan=dr.isnan, isfinite=dr.isfinite, power=power,
    two_product=fma_two_product, exponent=exponent, ldexp=ldexp, cast=cast, wide=wide, narrow=narrow,
    eps=lambda like: np.finfo(_dtype(like)).eps, largest=lambda like: float(np.finfo(_dtype(like)).max),
    detach=dr.detach, quiet=contextlib.nullcontext,
)

__all__ = ["DRJIT", "DTYPES", "exponent", "fma_two_product", "ldexp", "power"]
