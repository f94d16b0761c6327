"""Other projects' ray/sphere tests (:mod:`validation.stability.peer_cases`), run on both hit forms.

The cases of Mitsuba 3, pbrt-v4, Ray Tracing Gems ch. 7 and LASS, mapped exactly into the report's
camera, with exact answers computed once (``scripts/peer_cases.py``, committed as
``tests/data/peer_cases/peer_cases.npz``). Per precision and backend:

- the stable form: no wrong hit/miss verdict outside the silhouette band, ``z`` within 0.5 ulp of the
  exact root (plus what the final rounding of a float64 pair to float32 adds), and on every case at most
  0.25 ulp worse than the best of the peers' formulations (:mod:`validation.stability.peers`);
- the report form: its formula's measured error is what its roundings allow (a first-order bound of the
  textbook quadratic), no more; its wrong verdicts lie where that bound straddles the sign.
"""

from __future__ import annotations

import sys
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from reference import load_scene, render
from reference.camera import move_universe, ray_slopes
from reference.equations.exact_sum import scaled
from reference.equations.hit import hit_report, hit_stable, offset_stable, quadratic
from reference.equations.shadow import segment_blocked
from reference.post import flip
from validation.stability import peer_cases, peers
from validation.stability.exact import exact_hit
from validation.stability.peer_cases import FIELDS, PRECISIONS, PeerRays

DATA = Path(__file__).parent / "data" / "peer_cases"
BACKENDS = [(b, p) for b in ("numpy", "drjit") for p in PRECISIONS]
#: The stable form's z error, in ulps of the exact root: the float64 pair z_hi + z_lo rounded once
#: (0.5 ulp, and the pair's own error, O(u) ulp), and in float32 that float64 value rounded again
#: (2^-29 ulp more).
STABLE_ULPS = 0.5 + 2.0**-20
#: How much worse than the best peer the stable form may be on a case (issue #28).
PEER_MARGIN = 0.25


@pytest.fixture(scope="module")
def data():
    with np.load(DATA / "peer_cases.npz") as f:
        names = [str(n) for n in f["groups"]]
        rays = {p: PeerRays(p, *(f[f"{p}/{k}"] for k in FIELDS)) for p in PRECISIONS}
    return names, rays


def _ops(backend: str, precision: str):
    if backend == "numpy":
        from reference.equations.ops import NUMPY

        return NUMPY, lambda a: a, np.asarray
    pytest.importorskip("drjit", reason="drjit is not installed")
    from reference.drjit_backend.device import types
    from reference.drjit_backend.ops import DRJIT

    Float = types(precision).Float
    return DRJIT, Float, lambda a: np.asarray(a.numpy())


def test_the_file_holds_the_rays_the_definitions_give(data):
    names, rays = data
    which = peer_cases.groups()
    assert names == [g.name for g in which]
    for precision in PRECISIONS:
        again = peer_cases.stored_rays(precision, which)
        for key in ("group", "sx", "sy", "A", "B", "C", "r"):  # np.geomspace's last bits follow the CPU
            stored = getattr(rays[precision], key)
            assert again[key].shape == stored.shape and np.all(
                np.abs(again[key] - stored) <= VECTOR_ULPS * np.spacing(np.abs(stored))), (precision, key)
        for key in ("sx", "sy", "A", "B", "C", "r"):  # each stored value is one of the precision's numbers
            values = getattr(rays[precision], key)
            assert np.array_equal(values.astype(precision).astype(np.float64), values)


def test_a_sample_of_the_exact_answers_is_computed_again(data):
    _, rays = data
    rng = np.random.default_rng(28)
    for precision in PRECISIONS:
        r = rays[precision]
        for i in rng.choice(len(r.sx), 40, replace=False):
            exact = exact_hit(*(Fraction(float(getattr(r, k)[i])) for k in ("sx", "sy", "A", "B", "C", "r")))
            assert exact.hit == bool(r.hit[i])
            if exact.hit:
                assert float(exact.z) == r.z_hi[i]
                assert abs(Fraction(float(r.z_hi[i])) + Fraction(float(r.z_lo[i])) - Fraction(exact.z)) \
                    <= abs(Fraction(exact.z)) * Fraction(2) ** -100


def test_the_exact_answers_agree_with_lass_s_mpmath_values(data):
    # LASS's t1Expected was computed with mpmath from the same ray (test_prim_ray_3d_sphere_3d.py) and
    # rounded to float64; times the direction's z it is our z, to the rounding of both.
    names, rays = data
    r = rays["float64"]
    for group in peer_cases.lass_groups():
        for ray, z in group.reference_z:
            i = np.flatnonzero(r.group == names.index(group.name))[ray]
            assert abs(r.z_hi[i] - z) <= 2 * np.spacing(z), group.name


def test_the_mapping_into_the_camera_is_exact():
    # A ray along -Z from (1, 2, 3), a sphere at (1, 2, -7): mirrored, the centre is 10 ahead on the axis.
    assert peer_cases._camera_ray((1.0, 2.0, 3.0), (0.0, 0.0, -1.0), (1.0, 2.0, -7.0)) == (0, 0, 0, 0, 10)
    # A direction with z = 0 has its z swapped with its largest component (a right-angle turn).
    assert peer_cases._camera_ray((0.0, -10.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.0)) == (0, 0, 0, 0, 10)
    # Only the slopes are rounded, once: 1/3 to the nearest float32, not through float64 first.
    third = peer_cases.round_to(Fraction(1, 3), "float32")
    assert third == float(np.float32(1 / 3)) and peer_cases.round_to(Fraction(1, 3), "float64") == 1 / 3
    tie = Fraction(1) + Fraction(1, 2**24)  # a float32 tie: to even (1); just above it, up; below, down
    assert peer_cases.round_to(tie, "float32") == 1.0
    assert peer_cases.round_to(tie + Fraction(1, 2**80), "float32") == 1 + 2.0**-23
    assert peer_cases.round_to(tie - Fraction(1, 2**80), "float32") == 1.0
    assert peer_cases.round_to(-tie - Fraction(1, 2**80), "float32") == -(1 + 2.0**-23)


@pytest.mark.parametrize("backend, precision", BACKENDS, ids=[f"{b}-{p}" for b, p in BACKENDS])
def test_the_stable_form_is_right_on_every_peer_case(data, backend, precision):
    names, all_rays = data
    rays = all_rays[precision]
    ops, array, back = _ops(backend, precision)
    args = peers.inputs(rays)
    z = back(hit_stable(*(array(a) for a in args), ops=ops)).astype(np.float64)
    if backend == "drjit":  # the very same function: Dr.Jit's arrays give NumPy's z bit for bit
        assert np.array_equal(z, np.asarray(hit_stable(*args), np.float64))
    found = np.isfinite(z)
    wrong = (found != rays.hit) & ~rays.band
    assert not wrong.any(), [names[g] for g in rays.group[wrong]]
    errors = peers.ulp_errors(z, rays)[~rays.band]
    assert np.nanmax(errors) <= STABLE_ULPS


@pytest.mark.parametrize("precision", PRECISIONS)
def test_the_stable_form_is_never_worse_than_the_best_peer_by_more_than_a_quarter_ulp(data, precision):
    names, rays = data
    rows = peers.table_rows({precision: rays[precision]}, names)
    stable = {row["group"]: row for row in rows if row["formulation"] == "stable"}
    for name, row in stable.items():
        if row["max_ulps"] is not None and row["best_peer_ulps"] is not None:
            assert row["max_ulps"] <= row["best_peer_ulps"] + PEER_MARGIN, name
        assert row["wrong_verdicts"] == 0, name
    # The peers are measured, not assumed: on the ground spheres and pbrt's random rays the best peer is
    # several ulps off in both precisions (thousands on the ground), where the stable form is correctly rounded.
    for name in ("rtg_ground_1e04", "rtg_ground_1e06", "pbrt_fullsphere_reintersect_primary"):
        assert stable[name]["best_peer_ulps"] > 4, name


def _textbook_bound(rays: PeerRays):
    """A first-order bound on the report form's rounding, per ray, from the stored inputs.

    With ``S = A^2 + B^2 + C^2 + r^2`` and ``Bb = 2(|A sx| + |B sy| + |C|)``, each of ``a``, ``b``, ``c``
    is within ``gamma_4`` of the magnitudes it sums, so ``b^2 - 4ac`` is within ``E = 8 u (Bb^2 + 4 a S)``
    of the exact discriminant ``D``, and ``z = (-b - sqrt(disc))/2a`` within
    ``(4 u Bb + E / (2 sqrt(D)) + 2 u sqrt(D)) / 2a + 4 u z``. ``D`` and ``c`` come from the stable
    form's :func:`reference.equations.hit.quadratic` (pairs, within ``u_64^2`` of their terms, far below
    ``E``), in float64. Returns ``D``, ``E``, the z bound, ``S`` and ``c``.
    """
    u = 2.0 ** -(24 if rays.precision == "float32" else 53)
    sx, sy, A, B, C, r = (getattr(rays, k) for k in ("sx", "sy", "A", "B", "C", "r"))
    *scaled_lengths, e = scaled(A, B, C, r)
    h, c, quarter, k = quadratic((sx, sy, 1.0), [(v, 0.0) for v in scaled_lengths[:3]], scaled_lengths[3])
    D = 4 * np.ldexp(quarter[0] + quarter[1], 2 * k + 2 * e)
    c = np.ldexp(c[0] + c[1], 2 * e)
    a = sx * sx + sy * sy + 1
    S = A * A + B * B + C * C + r * r
    Bb = 2 * (np.abs(A * sx) + np.abs(B * sy) + np.abs(C))
    E = 8 * u * (Bb * Bb + 4 * a * S)
    root = np.sqrt(np.maximum(D, 0))
    with np.errstate(divide="ignore"):
        bound = (4 * u * Bb + E / (2 * root) + 2 * u * root) / (2 * a) + 4 * u * rays.z_hi
    return D, E, bound, S, c


@pytest.fixture(scope="module")
def textbook_bounds(data):
    return {p: _textbook_bound(data[1][p]) for p in PRECISIONS}


@pytest.mark.parametrize("backend, precision", BACKENDS, ids=[f"{b}-{p}" for b, p in BACKENDS])
def test_the_report_form_errs_only_as_its_roundings_allow(data, textbook_bounds, backend, precision):
    # The report's formula stays as written: its errors are measured (the stability table), and here
    # bounded by what its own roundings allow. A wrong verdict is only where the discriminant's bound
    # straddles 0 or c is within its rounding of 0 (the camera on the surface); a z only as far as the
    # first-order bound. A factor 1.02 on sqrt(disc) breaks both.
    names, all_rays = data
    rays = all_rays[precision]
    ops, array, back = _ops(backend, precision)
    z = back(hit_report(*(array(a) for a in peers.inputs(rays)), ops=ops)).astype(np.float64)
    D, E, bound, S, c_exact = textbook_bounds[precision]
    u = 2.0 ** -(24 if precision == "float32" else 53)
    found = np.isfinite(z)
    wrong = found != rays.hit
    explained = (np.abs(D) <= E) | (np.abs(c_exact) <= 8 * u * S)
    assert not (wrong & ~explained).any(), [names[g] for g in rays.group[wrong & ~explained]]
    both = found & rays.hit
    error = np.abs((z - rays.z_hi) - rays.z_lo)
    assert (error[both] <= bound[both]).all()
    assert wrong.sum() > 0  # the report form does get verdicts wrong on these cases: the bound is not idle


def test_a_zero_h_takes_the_closer_side_in_the_shadow_segment_and_the_offset():
    # The same pattern as the stable hit's: h = g.d exactly 0. A segment leaving perpendicular to the
    # centre's direction only moves away from it, so it is blocked only from inside the sphere.
    o = (np.zeros(1), np.zeros(1), np.zeros(1))
    d = (np.ones(1), np.zeros(1), np.zeros(1))
    assert not segment_blocked(o, d, np.inf, (0.0, 0.0, 5.0), 1.0)[0]
    assert segment_blocked(o, d, np.inf, (0.0, 0.0, 0.5), 1.0)[0]
    # offset_stable's P - centre at h = 0: the closer point -sqrt(disc)/a d behind the camera, not the far one.
    zero = np.zeros(1)
    offset = [float(c[0]) for c in offset_stable(zero, zero, 0.0, 0.0, 0.0, 2.0)]
    assert offset == [0.0, 0.0, -2.0]


#: How far NumPy's vector math (``power``, ``exp``, ``sin`` and the like) may move a value, in ulps of its
#: precision, from one install to another: its kernels follow the instructions the CPU has at run time, and
#: its version.
VECTOR_ULPS = 4


def test_stable_images_change_only_in_the_last_bits_of_z_and_toward_the_exact_root():
    # The figures rendered small in stable numerics by the stable hit before its last roundings were
    # carried as pairs (scripts/peer_cases_images.py, committed): no verdict moves; the z that move, move
    # by at most 2 ulp and each one toward the exact root (or stays as close); an image value changes only
    # at a pixel whose z moved (or, where the scene blurs, within the blur of one), and by a few roundings.
    sys.path.insert(0, str(Path(__file__).parent.parent / "scripts"))
    import peer_cases_images

    moved = {}
    with np.load(DATA / "stable_images_before.npz") as before:
        for key, value in sorted(peer_cases_images.stable_renders().items(), key=lambda kv: not kv[0].endswith("/z")):
            scene_name, precision, what = key.split("/")
            old = before[key]
            if what == "z":
                assert np.array_equal(np.isfinite(old), np.isfinite(value)), key
                changed = (old != value) & np.isfinite(old)
                spacing = np.spacing(np.abs(old[changed]))
                assert (np.abs(old[changed] - value[changed]) <= 2 * spacing).all(), key
                moved[(scene_name, precision)] = (changed, old, value)
            else:
                # past the pixels whose z moved, only the last bits of NumPy's vector math, which follow the
                # CPU's instructions (AVX-512 or not) and NumPy's version: two float32 pixels moved by 2 ulp on a
                # later install (an AVX-512 CPU, NumPy 2.4.6)
                ulps = np.abs(old - value) / np.spacing(np.abs(old).astype(old.dtype))
                changed_pixels = (ulps > VECTOR_ULPS).any(axis=-1)
                z_moved = moved[(scene_name, precision)][0]
                scene = load_scene(Path(peer_cases_images.ROOT) / "figures" / "scenes" / f"{scene_name}.toml")
                if scene.render.post:  # a blur spreads a pixel's change over its radius
                    z_moved = _dilate(z_moved, max(step.radius for step in scene.render.post))
                assert not (changed_pixels & ~z_moved).any(), key
                assert np.allclose(old, value, rtol=1e-12 if precision == "float64" else 0, atol=0) or (
                    ulps.max() <= VECTOR_ULPS), key
    assert not any(changed.any() for (_, precision), (changed, _, _) in moved.items() if precision == "float32")
    count = 0
    for (scene_name, precision), (changed, old, new) in moved.items():
        if not changed.any():
            continue
        scene = load_scene(Path(peer_cases_images.ROOT) / "figures" / "scenes" / f"{scene_name}.toml")
        scene = replace(scene, camera=replace(scene.camera, resolution=(peer_cases_images.SIZE,) * 2),
                        render=replace(scene.render, numerics="stable", precision=precision))
        sphere = flip(render(scene, outputs=("sphere",), progress=False).sphere)
        camera_space = move_universe(scene)
        sx, sy = ray_slopes(camera_space.camera, 1, np.dtype(precision))
        old_r, new_r, changed_r = flip(old), flip(new), flip(changed)
        for i, j in zip(*np.nonzero(changed_r)):
            s = camera_space.spheres[sphere[i, j]]
            exact = exact_hit(*(Fraction(float(v)) for v in (sx[i], sy[j], *s.center, s.radius)))
            assert exact.hit
            z_star = Fraction(exact.z)
            assert abs(Fraction(float(new_r[i, j])) - z_star) <= abs(Fraction(float(old_r[i, j])) - z_star)
            count += 1
    assert count > 0  # the change is seen: float64 z moved by the final rounding on the figures' spheres


def _dilate(mask, steps):
    out = mask.copy()
    for _ in range(steps):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out
