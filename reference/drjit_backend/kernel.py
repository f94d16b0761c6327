"""The drjit backend's kernel: the report's loop over rays, spheres and lights as symbolic Dr.Jit loops.

The report's loop, "we simply iterate through every object in our universe",
is a symbolic ``dr.while_loop`` over arrays of spheres: the kernel's size does
not grow with their number. Each ray visits only the spheres whose footprint
box (:func:`reference.culling.sample_boxes`, the boxes of the NumPy backend)
holds its sample: the boxes are binned into tiles of
:data:`~reference.drjit_backend.scene_arrays.TILE` samples a side, a ray loops
over its tile's list, stepping past the spheres whose box does not hold it by
compares alone, and runs the hit formula only inside a box. Shadow segments
toward a directional light visit only the spheres whose disc, seen along the
light, holds the segment's start (a grid in the plane across the light,
:func:`reference.culling.light_frame`), and of those test only the ones whose
widened disc holds it and whose far side lies beyond it; toward a point
light, every sphere; never the point's own sphere.

Every formula is a function of :mod:`reference.equations`, called with Dr.Jit
arrays and :data:`reference.drjit_backend.ops.DRJIT`, through the
:class:`~reference.numerics.Numerics` of ``render.numerics``.
"""

from __future__ import annotations

import math

import drjit as dr
import numpy as np

from .. import camera as camera_rays
from .. import dynamic_range
from ..equations import albedo as patterns
from ..equations import lights, shading, shadow
from ..equations.vectors import dot
from ..numerics import numerics_for
from ..scene import CameraSpaceScene
from .device import Types
from .ops import DRJIT
from .scene_arrays import TILE, LightValues, Spheres, light_values, tile_grid


def _gather(T, array, index, active=True):
    """``array[index]``; an array of one entry (a value every sphere shares, :class:`Spheres`) as it is."""
    if dr.width(array) == 1:
        return array
    return dr.gather(T.Float, array, index, active)


def trace(scene: CameraSpaceScene, T: Types, samples: int, params=None):
    """The kernel's values at every sample of ``scene`` (in camera space), not yet evaluated.

    Returns ``(radiance, z, ids, normal)``: radiance ``(r, g, b)`` before the
    dynamic-range scale, ``z`` (``inf``: no hit), the sphere index (-1), the
    unit normal, one entry per sample in row-major sample order (pixel, then
    its ``S x S`` points). As :func:`reference.numpy_backend.radiance.radiance`,
    with the :class:`~reference.numerics.Numerics` of ``render.numerics``.
    ``params`` (:class:`reference.drjit_backend.gradients.Parameters`) puts
    gradients on scene values; the values themselves are always those of ``scene``.
    """
    dtype = np.dtype(scene.render.precision)
    formulas = numerics_for(scene.render.numerics, DRJIT)
    n, m = scene.camera.resolution
    s = samples
    spheres = Spheres(scene, T, dtype)
    grads = params.attach(scene, spheres, T) if params is not None else {}
    x_slopes, y_slopes = (T.Float(a) for a in camera_rays.ray_slopes(scene.camera, s, dtype))

    index = dr.arange(T.UInt, n * m * s * s)
    pixel, sub = index // (s * s), index % (s * s)
    k = (pixel // m) * s + sub // s
    col = (pixel % m) * s + sub % s
    sx, sy = dr.gather(T.Float, x_slopes, k), dr.gather(T.Float, y_slopes, col)

    # "we simply iterate through every object in our universe ... render only point with the closest
    # non-negative Z": a symbolic loop over the tile's spheres, each tested only inside its footprint box.
    start, listed, tiles, (k0, k1, l0, l1) = tile_grid(scene, s, T)
    tile = (k // TILE) * tiles + col // TILE
    first, end = dr.gather(T.UInt, start, tile), dr.gather(T.UInt, start, tile + 1)
    centre = [dr.detach(c) for c in spheres.center]
    radius = dr.detach(spheres.radius)

    def inside(slot):  # whether the listed sphere's footprint box holds the sample
        listed_here = slot < end
        j = dr.gather(T.UInt, listed, slot, listed_here)
        return listed_here & ((dr.gather(T.UInt, k0, j) <= k) & (k < dr.gather(T.UInt, k1, j))
                              & (dr.gather(T.UInt, l0, j) <= col) & (col < dr.gather(T.UInt, l1, j)))

    def next_inside(slot):  # the next listed sphere whose box holds the sample (no hit test on the way)
        return dr.while_loop((slot,), lambda slot: (slot < end) & ~inside(slot), lambda slot: (slot + 1,),
                             label="footprint boxes")[0]

    def nearest(z, ids, slot):
        j = dr.gather(T.UInt, listed, slot)
        A, B, C = (dr.gather(T.Float, c, j) for c in centre)
        candidate = formulas.hit(sx, sy, A, B, C, dr.gather(T.Float, radius, j))
        closer = candidate < z
        return dr.select(closer, candidate, z), dr.select(closer, T.UInt(j), ids), next_inside(slot + 1)

    z, ids, _ = dr.while_loop((dr.full(T.Float, math.inf, dr.width(index)), dr.full(T.UInt, 0xFFFFFFFF, dr.width(index)),
                               next_inside(T.UInt(first))), lambda z, ids, slot: slot < end, nearest,
                              label="nearest sphere")
    hit = ids != 0xFFFFFFFF
    which = dr.select(hit, ids, 0)
    center = tuple(_gather(T, c, which) for c in spheres.center)
    r = _gather(T, spheres.radius, which)
    if params is not None:  # the hit's z again, outside the loop, so that it carries the gradient of the centre and radius
        z = dr.select(hit, formulas.hit(sx, sy, *center, r), math.inf)

    # "the point of intersection ... P(z) = [z(x/f), z(y/f), z]. We can compute the surface normal"
    p, normal = formulas.surface(sx, sy, dr.select(hit, z, 0), center, r)

    total = [_gather(T, a, which) for a in spheres.ambient]
    lambert = [_gather(T, a, which) for a in spheres.lambert]
    specular = [_gather(T, a, which) for a in spheres.specular]
    values = light_values(scene, T, dtype, grads)
    if values and (spheres.use_lambert or spheres.use_specular):
        k_exp = grads.get("camera.specular_exponent", _exponent(T, dtype.type(scene.camera.specular_exponent)))
        w_camera = formulas.toward_camera(p) if spheres.use_specular else None  # only where a specular term needs it
        for light in values:
            w_light, distance = lights.toward_light(light.direction, light.position, p, ops=DRJIT)
            w_light = tuple(formulas.saturate(c) for c in w_light)
            lam = shading.lambertian(normal, w_light, ops=DRJIT) if spheres.use_lambert else None
            spec = (formulas.specular(w_camera, shading.reflect(normal, w_light), k_exp)
                    if spheres.use_specular else None)
            lit = _lit(T, p, normal, w_light, distance, hit, which, spheres, light) if scene.render.shadows else None
            total = shading.add_light(total, light.rgb, lambert, specular, lam, spec, lit)
            total = tuple(formulas.saturate(c) for c in total)
    radiance = tuple(dr.select(hit, c, 0) for c in shading.shaded(_albedo(T, normal, which, spheres), total))
    normal = tuple(dr.select(hit, c, 0) for c in normal)
    return radiance, z, dr.select(hit, T.UInt(ids), 0xFFFFFFFF), normal


def _exponent(T, k):
    """The specular exponent as the kernel takes it: a whole ``k`` (below ``2^24``) as a Python ``float``, which
    :func:`reference.drjit_backend.ops.power` raises to by multiplications (one kernel per such ``k``), any other as an opaque value (one
    kernel whatever its value)."""
    if math.isfinite(k) and k == math.floor(k) and 0 <= k < 2**24:
        return float(k)
    return dr.opaque(T.Float, k)


def _lit(T, p, normal, w_light, distance, hit, which, spheres: Spheres, light: LightValues):
    """``shadows = true``: 1 where the light counts at ``P`` (``n.l > 0``, no other sphere on the segment), else 0.

    As :func:`reference.numpy_backend.shadows.lit`; the spheres tested are those of the
    light's grid cell (:func:`reference.drjit_backend.scene_arrays.shadow_grid`), in a symbolic loop that stops
    at the first blocker. Of those, a directional light's segment from ``P``
    is tested only against the spheres whose disc seen along the light, widened
    as in :func:`reference.culling.blockers`, holds ``P`` and whose far side lies
    beyond ``P`` along the light: that bound, per point where NumPy's is per
    set of points, is as conservative, so the verdicts are those of testing
    every sphere. A point's own sphere is never its blocker (:func:`reference.equations.shadow.may_shadow`).
    """
    p, normal, w_light = ([dr.detach(c) for c in v] for v in (p, normal, w_light))
    distance = distance if isinstance(distance, float) else dr.detach(distance)
    lit = hit & (dot(normal, w_light) > 0)
    grid = light.grid
    if grid.axes is None:
        cell = dr.zeros(T.UInt, dr.width(which))
    else:
        u, v, w = (p[0] * axis[0] + p[1] * axis[1] + p[2] * axis[2] for axis in grid.axes)
        # times 1/size, not over size: a rounding apart from the cells' own binning, far inside the discs' margin
        inverse = min(1 / grid.size, 1e300)
        iu = T.UInt(dr.clip(dr.floor((u - grid.u0) * inverse), 0, grid.cells - 1))
        iv = T.UInt(dr.clip(dr.floor((v - grid.v0) * inverse), 0, grid.cells - 1))
        cell = iu * grid.cells + iv
    first, end = dr.gather(T.UInt, grid.start, cell), dr.gather(T.UInt, grid.start, cell + 1)
    centre = [dr.detach(c) for c in spheres.center]
    radius = dr.detach(spheres.radius)

    def may_block(slot):
        listed = slot < end
        j = dr.gather(T.UInt, grid.index, slot, listed)
        candidate = listed & shadow.may_shadow(j, which)
        if grid.discs is not None:
            cu, cv, cw, reach = (dr.gather(T.Float, a, j, listed) for a in grid.discs)
            du, dv = u - cu, v - cv
            candidate &= (du * du + dv * dv <= reach * reach) & (cw + reach >= w)
        return candidate

    def next_candidate(slot):  # the next listed sphere that may block (a loop of gathers and compares, no segment test)
        return dr.while_loop((slot,), lambda slot: (slot < end) & ~may_block(slot), lambda slot: (slot + 1,),
                             label="shadow candidates")[0]

    def body(blocked, slot):
        j = dr.gather(T.UInt, grid.index, slot)
        center = [dr.gather(T.Float, c, j) for c in centre]
        meets = shadow.segment_blocked(p, w_light, distance, center, dr.gather(T.Float, radius, j), ops=DRJIT)
        return blocked | meets, next_candidate(slot + 1)

    blocked, _ = dr.while_loop((dr.zeros(T.Bool, dr.width(which)), next_candidate(T.UInt(dr.select(lit, first, end)))),
                               lambda blocked, slot: (slot < end) & ~blocked, body, label="shadow")
    return dr.select(lit & ~blocked, T.Float(1), T.Float(0))


def _albedo(T, normal, which, spheres: Spheres):
    """Per-sample RGB albedo, as the NumPy backend's: uniform entries gathered, patterns evaluated
    (:func:`reference.equations.albedo.stripes` of their bands) where a sphere has one."""
    out = []
    for c in range(3):
        value = _gather(T, spheres.uniform_albedo[c], which)
        pattern = spheres.pattern[c]
        if pattern is not None:
            band = patterns.stripes(normal, [_gather(T, a, which) for a in pattern["axis"]],
                                    *(_gather(T, pattern[key], which) for key in ("count", "low", "high")), ops=DRJIT)
            value = dr.select(dr.gather(T.Bool, pattern["on"], which), band, value)
        out.append(value)
    return tuple(out)


def image(scene: CameraSpaceScene, T: Types, params=None):
    """The image as flat ``(N M,)`` arrays per channel (render orientation), scaled by the dynamic range."""
    s = scene.render.samples
    radiance, z, ids, normal = trace(scene, T, s, params)
    if s > 1:  # the mean of the S x S points of each pixel: their sum over S^2, as numpy.mean
        radiance = tuple(dr.block_sum(c, s * s) / (s * s) for c in radiance)
    scale = dynamic_range.dynamic_range_scale(scene.render, len(scene.lights))
    dtype = np.dtype(scene.render.precision)
    return tuple(c * dr.opaque(T.Float, dtype.type(scale)) for c in radiance), (z, ids, normal), scale


def interleaved(T: Types, values):
    """Arrays of one length as one, entry ``i`` of ``values[c]`` at ``3 i + c``: NumPy's ``(..., 3)`` layout."""
    out = dr.empty(type(values[0]), 3 * dr.width(values[0]))
    dr.scatter(out, T.Array3(*values), dr.arange(T.UInt, dr.width(values[0])))
    return out
