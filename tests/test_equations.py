"""Each equation of :mod:`reference.equations`, on NumPy and on Dr.Jit arrays, in both precisions.

The backends run the same functions; these tests give each one golden values
(by hand, or exact) and its special cases: 0, inf, NaN and subnormal inputs,
exactly tangent rays, a normal exactly on a stripe axis, the stable form's
near-touch inputs and the rays of the stability catalogue. Every case runs on
the four array types (Mitsuba's ``variants_all`` style), and where a golden
value is not known the four must agree with NumPy's float64 rounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from reference.equations import albedo, exact_sum, hit, lights, shading, shadow, vectors
from reference.equations.ops import NUMPY, Ops

BACKENDS = [("numpy", "float64"), ("numpy", "float32"), ("drjit", "float64"), ("drjit", "float32")]
#: The float64 array types alone, for the cases float32 cannot hold.
FLOAT64 = [b for b in BACKENDS if b[1] == "float64"]


@dataclass(frozen=True)
class Backend:
    """One array type: its ops, a constructor from NumPy values and a way back."""

    name: str
    precision: str
    ops: Ops
    array: type | None

    def __call__(self, values):
        values = np.asarray(values, self.precision)
        if self.array is None:
            return values
        return self.array(values)

    def numpy(self, value):
        if self.array is None or not hasattr(value, "numpy"):
            return np.asarray(value)
        return np.asarray(value.numpy())

    @property
    def eps(self) -> float:
        return float(np.finfo(self.precision).eps)


@pytest.fixture(params=BACKENDS, ids=[f"{b}-{p}" for b, p in BACKENDS])
def backend(request):
    name, precision = request.param
    if name == "numpy":
        return Backend(name, precision, NUMPY, None)
    pytest.importorskip("drjit", reason="drjit is not installed")
    from reference.drjit_backend.device import types
    from reference.drjit_backend.ops import DRJIT

    return Backend(name, precision, DRJIT, types(precision).Float)


def axial(b: Backend, count=1):
    """Slopes of the axial ray ``(0, 0, 1)``."""
    return b(np.zeros(count)), b(np.zeros(count))


# --- the hit -----------------------------------------------------------------------------------------

HITS = [hit.hit_report, hit.hit_stable]


@pytest.mark.parametrize("hit_of", HITS, ids=["report", "stable"])
@pytest.mark.parametrize("centre, radius, expected", [
    ((0.0, 0.0, 5.0), 1.0, 4.0),  # the pole
    ((1.0, 0.0, 5.0), 1.0, 5.0),  # tangent: discriminant exactly 0, kept ("culling" only a negative one)
    ((2.0, 0.0, 5.0), 1.0, math.inf),  # a miss
    ((0.0, 0.0, -5.0), 1.0, math.inf),  # behind the camera
    ((0.0, 0.0, 0.5), 1.0, math.inf),  # the camera inside: the closer root is negative
    ((0.0, 0.0, 1.0), 1.0, 0.0),  # the camera on the surface: z = 0 is kept
    ((0.0, 0.0, 0.0), 0.0, 0.0),  # a sphere of radius 0 at the origin
], ids=["pole", "tangent", "miss", "behind", "inside", "on-surface", "point"])
def test_hit_golden_values(backend, hit_of, centre, radius, expected):
    z = backend.numpy(hit_of(*axial(backend), *centre, radius, ops=backend.ops))
    assert z.dtype == np.dtype(backend.precision) and z.tolist() == [expected]


@pytest.mark.parametrize("hit_of", HITS, ids=["report", "stable"])
def test_hit_of_non_finite_inputs_is_culled(backend, hit_of):
    sx = backend([math.inf, math.nan, 0.0, 0.0])
    sy = backend([0.0, 0.0, 0.0, 0.0])
    z = backend.numpy(hit_of(sx, sy, 0.0, 0.0, 5.0, 1.0, ops=backend.ops))
    assert z.tolist()[:2] == [math.inf, math.inf] and z.tolist()[2:] == [4.0, 4.0]
    z = backend.numpy(hit_of(sx, sy, 0.0, 0.0, math.nan, 1.0, ops=backend.ops))
    assert not np.isfinite(z).any()


def test_stable_hit_of_subnormal_and_huge_spheres(backend):
    # the pole of a sphere scaled to the precision's subnormal range, and to near its largest value:
    # z = 4 s, within the stable form's few roundoffs (subnormals carry fewer digits)
    tiny = float(np.finfo(backend.precision).smallest_normal) / 2 ** 10
    huge = float(np.finfo(backend.precision).max) / 8
    for scale, tolerance in ((tiny, 2.0 ** -12), (huge, 4 * backend.eps)):
        z = backend.numpy(hit.hit_stable(*axial(backend), 0.0, 0.0, 5 * scale, scale, ops=backend.ops))
        assert abs(float(z[0]) / (4 * scale) - 1) <= tolerance, (scale, z)


@pytest.mark.parametrize("backend", FLOAT64, indirect=True, ids=lambda b: "-".join(b))
def test_stable_hit_decides_a_tiny_spheres_miss_on_normal_numbers(backend):
    # a unit sphere 2.7e154 away, rays passing 8 and 24 radii from its centre: a miss, exactly (the
    # discriminant over r^2 is -63 and -575). Scaled to at most 1, r^2 and |centre x d|^2 are subnormal,
    # which Dr.Jit's vectorised kernels flush to 0 (16 lanes: the vectorised path): a discriminant of 0,
    # a tangent hit, until quadratic scaled them again. Float32 cannot hold the scene: float64 only.
    sx = backend(np.tile([2.983336292480082e-154, 8.950008877440247e-154], 8))
    sy = backend(np.zeros(16))
    z = backend.numpy(hit.hit_stable(sx, sy, 0.0, 0.0, 2.6815615859885194e+154, 1.0, ops=backend.ops))
    assert z.tolist() == [math.inf] * 16
    blocked = shadow.segment_blocked((backend(np.zeros(16)),) * 3, (sx, sy, backend(np.ones(16))), math.inf,
                                     (0.0, 0.0, 2.6815615859885194e+154), 1.0, ops=backend.ops)
    assert not backend.numpy(blocked).any()


def test_report_hit_overflows_where_the_stable_one_does_not(backend):
    huge = float(np.finfo(backend.precision).max) / 8
    assert backend.numpy(hit.hit_report(*axial(backend), 0.0, 0.0, 5 * huge, huge, ops=backend.ops)).tolist() == [math.inf]


def test_stable_hit_keeps_the_digits_of_a_near_touch(backend):
    # the camera a relative 1e-6 (float32: 1e-3) outside a unit sphere: z = gap exactly in exact arithmetic
    gap = 1e-6 if backend.precision == "float64" else 1e-3
    C = float(np.asarray(1 + gap, backend.precision))
    exact = C - 1  # the stored centre's exact gap (Sterbenz: exact)
    z = float(backend.numpy(hit.hit_stable(*axial(backend), 0.0, 0.0, C, 1.0, ops=backend.ops))[0])
    assert abs(z / exact - 1) <= 3 * backend.eps / 2


def test_quadratic_and_offset_golden_values(backend):
    h, c, quarter, k = hit.quadratic((0.0, 0.0, 1.0), ((0.0, 0.0), (0.0, 0.0), (5.0, 0.0)), 1.0, ops=NUMPY)
    assert (float(h[0]), float(c[0]), float(quarter[0]) * 4.0 ** int(k)) == (5.0, 24.0, 1.0)
    offset = hit.offset_stable(*axial(backend), 0.0, 0.0, 5.0, 1.0, ops=backend.ops)
    assert [backend.numpy(o).tolist() for o in offset] == [[0.0], [0.0], [-1.0]]


def test_surface_report_and_stable_agree_at_the_pole(backend):
    sx, sy = axial(backend)
    z = backend([4.0])
    centre = tuple(backend([v]) for v in (0.0, 0.0, 5.0))
    for surface in (hit.surface_report, hit.surface_stable):
        p, n = surface(sx, sy, z, centre, backend([1.0]), ops=backend.ops)
        assert [backend.numpy(c).tolist() for c in p] == [[0.0], [0.0], [4.0]]
        assert [abs(v) for c in n for v in backend.numpy(c).tolist()] == [0.0, 0.0, 1.0]
        assert backend.numpy(n[2]).tolist() == [-1.0]


#: Rays of the catalogue where Dr.Jit's float32 arithmetic differs from NumPy's, measured: the report's
#: formula with every coefficient in float32's subnormal range (the discriminant's roundings differ there).
KNOWN_DIFFERENCES = {("drjit", "float32"): ["scale_1e-20 hit_report"]}


def test_both_backends_give_numpy_z_bit_for_bit_on_the_stability_catalogue(backend):
    from validation.stability.cases import cases

    failed = []
    for case in cases():
        if case.fan is None:
            continue
        (A, B, C), r = case.scene.spheres[0].center, case.scene.spheres[0].radius
        fx, fy = (np.asarray(v, backend.precision) for v in case.fan)
        for hit_of in HITS:
            expected = hit_of(fx, fy, A, B, C, r)
            got = backend.numpy(hit_of(backend(fx), backend(fy), A, B, C, r, ops=backend.ops))
            if not np.array_equal(got, expected, equal_nan=True):
                failed.append(f"{case.name} {hit_of.__name__}")
    assert failed == KNOWN_DIFFERENCES.get((backend.name, backend.precision), [])


# --- shading -----------------------------------------------------------------------------------------


def test_lambertian_is_clamped_at_zero(backend):
    n = tuple(backend([v, v]) for v in (0.0, 0.0, -1.0))
    w = (backend([0.0, 0.0]), backend([0.6, 0.0]), backend([-0.8, 1.0]))
    assert backend.numpy(shading.lambertian(n, w, ops=backend.ops)).tolist() == pytest.approx([0.8, 0.0], abs=backend.eps)


def test_reflect_mirrors_about_the_normal(backend):
    n = tuple(backend([v]) for v in (0.0, 0.0, -1.0))
    w = tuple(backend([v]) for v in (0.0, 0.6, -0.8))
    r = [backend.numpy(c)[0] for c in shading.reflect(n, w)]
    assert r == pytest.approx([0.0, -0.6, -0.8], abs=2 * backend.eps)


@pytest.mark.parametrize("specular", [shading.specular_report, shading.specular_stable], ids=["report", "stable"])
def test_specular_special_values(backend, specular):
    # v.R = 1, 0.5, 0, -1 and NaN; exponents 3 and 0 (x^0 = 1, NaN too, as NumPy's pow)
    values = [1.0, 0.5, 0.0, -1.0, math.nan]
    v = (backend(values), backend([0.0] * 5), backend([0.0] * 5))
    R = (backend([1.0] * 5), backend([0.0] * 5), backend([0.0] * 5))
    got = backend.numpy(specular(v, R, np.dtype(backend.precision).type(3.0), ops=backend.ops)).tolist()
    assert got[:4] == [1.0, 0.125, 0.0, 0.0] and math.isnan(got[4])
    got = backend.numpy(specular(v, R, np.dtype(backend.precision).type(0.0), ops=backend.ops)).tolist()
    assert got == [1.0] * 5


def test_stable_specular_clamps_a_rounding_above_one(backend):
    above = 1 + backend.eps
    v = (backend([above]), backend([0.0]), backend([0.0]))
    R = (backend([1.0]), backend([0.0]), backend([0.0]))
    k = np.dtype(backend.precision).type(1e30)
    assert backend.numpy(shading.specular_stable(v, R, k, ops=backend.ops)).tolist() == [1.0]
    assert backend.numpy(shading.specular_report(v, R, k, ops=backend.ops)).tolist() == [math.inf]


@pytest.mark.parametrize("toward", [shading.toward_camera_report, shading.toward_camera_stable], ids=["report", "stable"])
def test_toward_camera_is_minus_p_over_its_length(backend, toward):
    p = tuple(backend([v]) for v in (0.0, 3.0, 4.0))
    assert [backend.numpy(c)[0] for c in toward(p, ops=backend.ops)] == pytest.approx([0.0, -0.6, -0.8], abs=backend.eps)


def test_toward_camera_stable_survives_a_length_beyond_the_precision(backend):
    big = float(np.finfo(backend.precision).max) / 4
    p = tuple(backend([v]) for v in (0.0, 3 * big / 5, 4 * big / 5))
    got = [backend.numpy(c)[0] for c in shading.toward_camera_stable(p, ops=backend.ops)]
    assert got == pytest.approx([0.0, -0.6, -0.8], abs=2 * backend.eps)
    assert not np.isfinite(backend.numpy(shading.toward_camera_report(p, ops=backend.ops)[1])[0]) or \
        backend.numpy(shading.toward_camera_report(p, ops=backend.ops)[1])[0] == 0


def test_add_light_and_shaded_are_the_report_sum(backend):
    total = tuple(backend([0.125]) for _ in range(3))
    out = shading.add_light(total, (1.0, 0.5, 0.0), (1.0, 1.0, 1.0), (0.5, 0.5, 0.5), backend([0.75]), backend([0.25]),
                            backend([1.0]))
    assert [backend.numpy(c)[0] for c in out] == [1.0, 0.5625, 0.125]
    blocked = shading.add_light(total, (1.0, 0.5, 0.0), (1.0, 1.0, 1.0), (0.5, 0.5, 0.5), backend([0.75]), None,
                                backend([0.0]))
    assert [backend.numpy(c)[0] for c in blocked] == [0.125] * 3
    assert [backend.numpy(c)[0] for c in shading.shaded((backend([1.0]), 0.4, 0.0), out)] == pytest.approx(
        [1.0, 0.225, 0.0], rel=backend.eps)
    undefined = shading.add_light(total, (1.0,) * 3, (1.0,) * 3, (0.0, 0.0, 1.0), backend([0.75]),
                                  backend([float("nan")]), ops=backend.ops)  # a weight of 0 adds nothing
    got = [backend.numpy(c)[0] for c in undefined]
    assert got[:2] == [0.875, 0.875] and np.isnan(got[2])


# --- albedo, lights, shadows, vectors, exact sums ----------------------------------------------------


def test_stripes_at_the_poles_and_band_edges(backend):
    # four bands along X: -X is band 0 (high); the pole +X (u = 1 exactly) is in the last band (odd: low),
    # not in a band of its own (min(count - 1, ...))
    u = backend([-1.0, -0.5, -0.25, 0.0, 0.25, 1.0])
    zero = backend([0.0] * 6)
    low, high = backend([0.2]), backend([1.0])
    got = backend.numpy(albedo.stripes((u, zero, zero), (1.0, 0.0, 0.0), 4, low, high, ops=backend.ops)).tolist()
    assert got == [float(np.asarray(v, backend.precision)) for v in (1.0, 0.2, 0.2, 1.0, 1.0, 0.2)]


def test_stripes_of_a_nan_normal_is_the_low_value(backend):
    nan = backend([math.nan])
    got = backend.numpy(albedo.stripes((nan, nan, nan), (1.0, 0.0, 0.0), 4, backend([0.25]), backend([1.0]),
                                       ops=backend.ops)).tolist()
    assert got == [0.25]


def test_toward_light(backend):
    p = tuple(backend([v]) for v in (1.0, 2.0, 3.0))
    w, distance = lights.toward_light(None, (1.0, 5.0, 7.0), p, ops=backend.ops)
    assert [backend.numpy(c)[0] for c in w] == pytest.approx([0.0, 0.6, 0.8], abs=backend.eps)
    assert backend.numpy(distance).tolist() == [5.0]
    assert lights.toward_light((0.0, 0.0, 1.0), None, p, ops=backend.ops) == ((0.0, 0.0, 1.0), math.inf)


def test_segment_blocked(backend):
    o = tuple(backend([0.0, 0.0, 0.0]) for _ in range(3))
    d = (backend([0.0, 0.0, 0.0]), backend([0.0, 0.0, 0.0]), backend([1.0, 1.0, 1.0]))
    t_max = backend([4.5, 3.5, math.inf])
    got = backend.numpy(shadow.segment_blocked(o, d, t_max, (0.0, 0.0, 5.0), 1.0, ops=backend.ops)).tolist()
    assert got == [True, False, True]
    # leaving the sphere's own surface outward (a sphere listed twice) does not block
    assert backend.numpy(shadow.segment_blocked(o, d, t_max, (0.0, 0.0, -1.0), 1.0, ops=backend.ops)).tolist() == \
        [False] * 3
    # starting inside a sphere blocks every direction
    assert backend.numpy(shadow.segment_blocked(o, d, t_max, (0.0, 0.0, -0.5), 1.0, ops=backend.ops)).tolist() == \
        [True] * 3


def test_may_shadow_only_other_spheres():
    assert shadow.may_shadow(np.array([0, 1, 2]), 1).tolist() == [True, False, True]


def test_unit_stable_of_huge_tiny_and_zero_vectors(backend):
    big = float(np.finfo(backend.precision).max) / 2
    tiny = float(np.finfo(backend.precision).smallest_subnormal) * 4
    v = (backend([0.6 * big, 3 * tiny, 0.0]), backend([0.8 * big, 4 * tiny, 0.0]), backend([0.0, 0.0, 0.0]))
    got = np.stack([backend.numpy(c) for c in vectors.unit_stable(v, ops=backend.ops)], axis=-1)
    np.testing.assert_allclose(got[0], [0.6, 0.8, 0.0], atol=2 * backend.eps)
    np.testing.assert_allclose(got[1], [0.6, 0.8, 0.0], atol=2 * backend.eps)
    assert got[2].tolist() == [0.0, 0.0, 0.0]


def test_exact_sums_are_exact(backend):
    x = 1 + 2.0 ** -(12 if backend.precision == "float32" else 30)
    hi, lo = exact_sum.dot2([backend([x]), backend([1.0])], [backend([x]), backend([-1.0])], ops=backend.ops)
    hi, lo = float(backend.numpy(hi)[0]), float(backend.numpy(lo)[0])
    e = 2 * (x - 1)
    assert hi + lo == e + (x - 1) ** 2 and hi == np.asarray(e + (x - 1) ** 2, backend.precision)
    p, err = backend.ops.two_product(backend([x]), backend([x]))
    assert float(backend.numpy(p)[0]) + float(backend.numpy(err)[0]) == x * x
    s, e2 = exact_sum.two_sum(backend([1.0]), backend([backend.eps / 4]))
    assert (float(backend.numpy(s)[0]), float(backend.numpy(e2)[0])) == (1.0, backend.eps / 4)


@pytest.mark.parametrize("backend", FLOAT64, indirect=True, ids=lambda b: "-".join(b))
def test_scaled_exponent_of_zero_subnormal_and_non_finite(backend):
    # scaled works on float64, the stable sums' precision
    values = backend([0.0, 5e-324, 3.0, math.inf, math.nan])
    *scaled_values, e = exact_sum.scaled(values, ops=backend.ops)
    assert backend.numpy(e).tolist() == [0, -1073, 2, 0, 0]
