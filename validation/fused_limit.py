"""The smallest fused Dr.Jit kernel of a scene's image: the bound the drjit backend is measured against.

``raycast bench``'s ``limit`` row. The same image as the drjit backend
(``render.numerics = "report"``, one sample per pixel, uniform albedos, no
post steps), written as plainly as Dr.Jit allows: no culling, no symbolic
loops, no gathers; every sphere and every light unrolled in Python, their
values Python floats (literals of the kernel, which LLVM folds), the shadow
segment of each light tested against every other sphere. Its kernel grows
with ``spheres x lights`` (and ``spheres^2 x lights`` with shadows), so it is
the fastest possible only on few spheres: it is a bound, not a renderer.

Per sample, as :func:`reference.shading.radiance` with the report's
formulas: the nearest non-negative root of each sphere's quadratic ("only
taking the closer root"), ``P(z) = [z(x/f), z(y/f), z]``, ``n = (P - c)/r``,
``v = -P/|P|``, and per light ``L_c (lambert_c max(0, n.l) + specular_c
max(0, v.R)^k)``, times 1 where no other sphere meets the segment toward
the light (``shadows = true``), summed over the ambient term and multiplied
by the albedo and the dynamic-range scale. The segment test is the plain
one, ``h = (c - P).l``, ``disc = h^2 - |c - P|^2 + r^2``, blocked where
``P`` is inside (``|c - P|^2 - r^2 < r^2 ((1 - 1024 eps)^2 - 1)``, the
backend's margin) or ``h > 0``, ``disc >= 0`` and ``h - sqrt(disc) <
distance``; the backend's is the stable form of the same test, so the two
images can differ only at pixels whose verdict is within a rounding of a
shadow's edge (:data:`AGREEMENT`).
"""

from __future__ import annotations

import math

import numpy as np

from reference.camera import move_universe, ray_slopes
from reference.dynamic_range import dynamic_range_scale
from reference.post import flip

#: How far the limit's image may be from the drjit backend's (largest absolute difference, by precision), as
#: ``tests/test_fused_limit.py`` checks it on Fig 1 and on scenes with point lights and shadows: the same
#: operations in the same order, so the same values but where a shadow verdict lies within a rounding of a
#: shadow's edge (the backend's segment test is the stable one), which these scenes do not have.
AGREEMENT = {"float64": 1e-12, "float32": 1e-6}


def supports(scene) -> str | None:
    """Why the limit kernel cannot render ``scene``, or ``None`` where it can."""
    if scene.render.numerics != "report":
        return "the limit kernel renders numerics = \"report\" only"
    if scene.render.samples != 1:
        return "the limit kernel renders one sample per pixel only"
    if scene.render.post:
        return "the limit kernel has no post steps"
    if not all(a.uniform for s in scene.spheres for a in s.albedo):
        return "the limit kernel renders uniform albedos only"
    return None


def _drjit():
    """Dr.Jit, its libLLVM chosen first (:func:`reference.libllvm.prepare_libllvm`), as the drjit backend loads it."""
    from reference.libllvm import prepare_libllvm

    prepare_libllvm()
    import drjit

    return drjit


def _positive_part(x):
    """``max(0, x)``, NaN kept, by a select: an older libLLVM's x86 backend cannot lower ``dr.maximum`` of a
    lane it has folded to a scalar (``LLVM ERROR: Cannot select: fmaximum``), which this kernel's literals lead to."""
    return _drjit().select(x < 0, 0, x)


def _types(precision: str, where: str):
    module = getattr(_drjit(), where)
    return (module.Float64 if precision == "float64" else module.Float32), module.UInt32


def trace(scene, where: str = "llvm"):
    """The image's three channels, flat in render orientation, not evaluated (Dr.Jit arrays on ``where``)."""
    dr = _drjit()

    why = supports(scene)
    if why is not None:
        raise ValueError(why)
    dtype = np.dtype(scene.render.precision)
    Float, UInt = _types(scene.render.precision, where)
    moved = move_universe(scene)
    n, m = scene.camera.resolution
    x_slopes, y_slopes = (Float(a) for a in ray_slopes(moved.camera, 1, dtype))
    index = dr.arange(UInt, n * m)
    sx, sy = dr.gather(Float, x_slopes, index // m), dr.gather(Float, y_slopes, index % m)
    # each sphere's values in the precision (NumPy scalars: per-sphere constants rounded as the kernel would)
    spheres = [(tuple(dtype.type(v) for v in s.center), dtype.type(s.radius)) for s in moved.spheres]

    # "we simply iterate through every object in our universe": every sphere, unrolled
    z = dr.full(Float, math.inf, n * m)
    ids = dr.full(UInt, len(spheres), n * m)
    a = sx * sx + sy * sy + 1
    for j, ((A, B, C), r) in enumerate(spheres):
        b = float(-2 * A) * sx - float(2 * B) * sy - float(2 * C)
        c = float(A * A + B * B + C * C - r * r)
        disc = b * b - 4 * a * c
        root = (-b - dr.sqrt(_positive_part(disc))) / (2 * a)
        closer = (disc >= 0) & (root >= 0) & (root < z)
        z, ids = dr.select(closer, root, z), dr.select(closer, j, ids)
    hit = ids < len(spheres)

    def per_sphere(values):  # one value per hit sphere, by selects on the id (no gather), in the precision
        out = Float(values[-1] if values else 0.0)
        for j in range(len(values) - 2, -1, -1):
            out = dr.select(ids == j, Float(values[j]), out)
        return out

    centre = [per_sphere([float(c[i]) for c, _ in spheres]) for i in range(3)]
    radius = per_sphere([float(r) for _, r in spheres])
    p = (z * sx, z * sy, z)
    normal = [(p[i] - centre[i]) / radius for i in range(3)]
    length = dr.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
    w_camera = [-q / length for q in p]
    weights = {name: [per_sphere([float(getattr(s, name)[ch]) for s in moved.spheres]) for ch in range(3)]
               for name in ("ambient", "lambert", "specular")}
    albedo = [per_sphere([float(s.albedo[ch].peak) for s in moved.spheres]) for ch in range(3)]
    k = float(dtype.type(moved.camera.specular_exponent))
    inside_factor = float((1 - 1024 * np.finfo(dtype).eps) ** 2 - 1)
    total = list(weights["ambient"])
    for light in moved.lights:
        if light.direction is not None:
            w_light, distance = [float(v) for v in light.direction], math.inf
        else:
            offset = [float(q) - pi for q, pi in zip(light.position, p)]
            distance = dr.sqrt(offset[0] * offset[0] + offset[1] * offset[1] + offset[2] * offset[2])
            w_light = [o / distance for o in offset]
        n_l = normal[0] * w_light[0] + normal[1] * w_light[1] + normal[2] * w_light[2]
        lam = _positive_part(n_l)
        reflected = [2 * n_l * normal[i] - w_light[i] for i in range(3)]
        spec = dr.power(_positive_part(w_camera[0] * reflected[0] + w_camera[1] * reflected[1]
                                       + w_camera[2] * reflected[2]), k)
        lit = Float(1)
        if scene.render.shadows:
            blocked = n_l <= 0
            for j, (c, r) in enumerate(spheres):
                g = [float(c[i]) - p[i] for i in range(3)]
                h = g[0] * w_light[0] + g[1] * w_light[1] + g[2] * w_light[2]
                cc = g[0] * g[0] + g[1] * g[1] + g[2] * g[2] - float(r * r)
                disc = h * h - cc
                meets = (cc < float(r * r) * inside_factor) | ((h > 0) & (disc >= 0)
                                                               & (h - dr.sqrt(_positive_part(disc)) < distance))
                blocked |= (ids != j) & meets
            lit = dr.select(blocked, 0, lit)
        rgb = [float(v) for v in np.asarray(light.rgb, dtype)]
        for ch in range(3):
            total[ch] = total[ch] + rgb[ch] * ((weights["lambert"][ch] * lam + weights["specular"][ch] * spec) * lit)
    scale = float(dtype.type(dynamic_range_scale(scene.render, len(scene.lights))))
    return tuple(dr.select(hit, albedo[ch] * total[ch], 0) * scale for ch in range(3))


def render_image(scene, where: str = "llvm") -> np.ndarray:
    """The limit kernel's image ``(N, M, 3)`` in output orientation, as :func:`reference.render` returns it."""
    dr = _drjit()

    channels = trace(scene, where)
    dr.eval(*channels)
    n, m = scene.camera.resolution
    return flip(np.stack([c.numpy().reshape(n, m) for c in channels], axis=-1))
