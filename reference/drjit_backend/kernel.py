"""The drjit backend's kernel: the report's loop over rays, spheres and lights as symbolic Dr.Jit loops.

The report's loop, "we simply iterate through every object in our universe",
is a symbolic ``dr.while_loop`` over arrays of spheres: the kernel's size does
not grow with their number. Each ray visits only the spheres whose footprint
box (:func:`reference.culling.sample_boxes`, the boxes of the NumPy backend)
holds its sample: the boxes are binned into square tiles
(:func:`~reference.drjit_backend.scene_arrays.tile_size` samples a side), a ray loops
over its tile's list, stepping past the spheres whose box does not hold it by
compares alone, and runs the hit formula only inside a box. Shadow segments
toward a directional light visit only the spheres whose disc, seen along the
light, holds the segment's start (a grid in the plane across the light,
:func:`reference.culling.light_frame`), and of those test only the ones whose
widened disc holds it and whose far side lies beyond it; toward a point
light, every sphere; never the point's own sphere. Up to :data:`UNROLLED_SPHERES` spheres a segment is
tested against every other sphere, unrolled. Each segment test is the floating-point filter of
:func:`reference.equations.shadow.segment_filter` in the render's precision; the stable test in twice
the precision runs only in the lanes it leaves undecided, and decides as it did on every segment.

Every formula is a function of :mod:`reference.equations`, called with Dr.Jit
arrays and :data:`reference.drjit_backend.ops.DRJIT`, through the
:class:`~reference.numerics.Numerics` of ``render.numerics``.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import drjit as dr
import numpy as np

from .. import camera as camera_rays
from .. import dynamic_range
from ..equations import albedo as patterns
from ..equations import shading, shadow
from ..equations.vectors import dot
from ..numerics import numerics_for
from ..scene import CameraSpaceScene
from .device import Types
from .ops import DRJIT
from .scene_arrays import Grid, LightTable, Spheres, light_table, light_values, tile_grid

#: Up to this many spheres the kernel's nearest hit tests every sphere, unrolled (no culling lists, no symbolic
#: loop: on few spheres their bookkeeping costs more than the tests it saves), and reads the hit sphere's values
#: by selects; above it, the culling lists in symbolic loops. ``scripts/crossover.py`` measures the crossover
#: (``sphere_field`` scenes, shadows on, 512^2, float32): on a shared 2-core CPU the culled kernel took 1.8x the
#: unrolled one's time at 2 spheres, 1.1x at 12, 1.0x at 16 and 0.7x at 24.
UNROLLED_SPHERES = 12
#: From this many lights on, the lights are a symbolic loop over arrays (the kernel's size no longer grows with
#: their count); below it, unrolled. Gradients always unroll them.
LIGHT_LOOP = 8


def _per_sphere(T, which, spheres: Spheres):
    """``pick(array) = array[which]``, the hit sphere's entry of a per-sphere array: up to
    :data:`UNROLLED_SPHERES` spheres by selects on ``which`` among the entries (each read once for the whole
    image, at :meth:`Spheres.at`; a vector gather per sample costs more), else a gather."""
    count = spheres.count
    if count > UNROLLED_SPHERES or count == 0:
        return lambda array: dr.gather(type(array), array, which)
    chosen = [which == j for j in range(count - 1)]

    def pick(array):
        value = spheres.entry(array, count - 1)
        for j in range(count - 2, -1, -1):
            value = dr.select(chosen[j], spheres.entry(array, j), value)
        return value

    return pick


def trace(scene: CameraSpaceScene, T: Types, samples: int, params=None, *, filtered: bool = True,
          rows: tuple[int, int] | None = None):
    """The kernel's values at every sample of ``scene`` (in camera space), not yet evaluated.

    Returns ``(radiance, z, ids, normal)``: radiance ``(r, g, b)`` before the
    dynamic-range scale, ``z`` (``inf``: no hit), the sphere index (-1), the
    unit normal, one entry per sample in row-major sample order (pixel, then
    its ``S x S`` points). As :func:`reference.numpy_backend.radiance.radiance`,
    with the :class:`~reference.numerics.Numerics` of ``render.numerics``.
    ``params`` (:class:`reference.drjit_backend.gradients.Parameters`) puts
    gradients on scene values; the values themselves are always those of ``scene``. ``filtered = False``
    runs the stable segment test on every shadow candidate, without :func:`reference.equations.shadow.segment_filter`
    (the same image, bit for bit: ``tests/test_shadow_filter.py``). ``rows = (first, count)``: only the
    samples of those rows of pixels (the offset is opaque: every chunk of rows is the same kernel).
    """
    dtype = np.dtype(scene.render.precision)
    formulas = numerics_for(scene.render.numerics, DRJIT)
    n, m = scene.camera.resolution
    s = samples
    spheres = Spheres.of(scene, T, dtype)
    if spheres.count <= UNROLLED_SPHERES and params is None:
        spheres.read_entries()
    grads = params.attach(scene, spheres, T) if params is not None else {}
    lights, k_exp = _lighting(scene, T, spheres, grads, params is not None)
    x_slopes, y_slopes = (T.Float(a) for a in camera_rays.ray_slopes(scene.camera, s, dtype))

    first, count = rows if rows is not None else (0, n)
    index = dr.arange(T.UInt, count * m * s * s) + (spheres.at(0) + first * m * s * s)  # opaque: one kernel
    pixel, sub = index // (s * s), index % (s * s)
    k = (pixel // m) * s + sub // s
    col = (pixel % m) * s + sub % s
    sx, sy = dr.gather(T.Float, x_slopes, k), dr.gather(T.Float, y_slopes, col)

    centre = [dr.detach(c) for c in spheres.center]
    radius = dr.detach(spheres.radius)
    if spheres.count <= UNROLLED_SPHERES:
        z, ids = _nearest_unrolled(T, formulas, sx, sy, centre, radius, spheres)
    else:
        z, ids = _nearest_culled(T, formulas, scene, spheres.arrays, s, k, col, sx, sy, centre, radius)
    return _shade(T, formulas, spheres, lights, k_exp, grads, sx, sy, z, ids, bool(scene.render.shadows),
                  params is not None, filtered)


#: The shapes of scene whose traced kernels are kept (:func:`_frozen`, :func:`frozen_for`).
RECORDINGS = 64


def _frozen(function):
    """``function`` frozen (``dr.freeze``): its recordings, one per shape of its arguments, kept for the
    :data:`RECORDINGS` last used; a new shape is traced again without a warning (each scene's layout is one)."""
    return dr.freeze(function, limit=RECORDINGS, warn_after=RECORDINGS + 1)


def radiance_at(values: dict, sx, sy, nudge=None, forced=None):
    """The kernel's radiance (before the dynamic-range scale) where the rays ``(sx, sy)`` first meet a sphere,
    and that hit, not yet evaluated: :func:`trace`'s nearest hit and shading at any rays (the boundary term's,
    on either side of its curves), every sphere tested (:func:`_nearest_unrolled`, or past
    :data:`UNROLLED_SPHERES` :func:`_nearest_looped`). With ``nudge`` (per ray), the shading is at ``z +
    nudge z`` (the boundary term's central differences in ``z``), the hit's ``z`` returned as found. With
    ``forced = (z, ids)`` (per ray), the rays whose ``ids`` is not ``0xFFFFFFFF`` are shaded as if they met
    that sphere at that ``z`` (the boundary term's silhouettes, at their tangency points). Returns ``((r, g,
    b), z, ids)``, the hits as found: ``inf`` and ``0xFFFFFFFF`` where nothing is hit.

    ``values``: the scene's, as arrays (:func:`radiance_values`), made once for any number of calls. They
    are the arguments of a function traced once for each shape of the scene (its counts, kinds of light,
    weights that are 0, whole exponent) and replayed after (:func:`_radiance_at`, ``dr.freeze``): its
    Python ran every call, 2 ms of a gradient's boundary term at 64 x 64. Each shape has a frozen function
    of its own (:func:`frozen_for`)."""
    return frozen_for(shape_of(values))(values, sx, sy, nudge, forced)


def shape_of(value):
    """What of :func:`radiance_values`' ``value`` is not an array, walked through its dicts, sequences and
    dataclasses: its counts, flags, exponent, numerics and array types, which shape the traced code. The key
    of :func:`frozen_for`: Dr.Jit 1.5's ``dr.freeze`` did not tell apart two calls whose arguments differ
    in one of several Python bools (a dict of ``True``, ``False`` and a third bool was traced once for both
    values of the third), and the boundary term's shading of a scene without shadows replayed that of one
    with them (a radius 17 % off, after the other scene's gradient in the same process).

    >>> shape_of({"count": 2, "shadows": True, "x": dr.llvm.Float([1.0]), "numerics": "report"})
    (('count', 2), ('shadows', True), ('x', <class 'drjit.llvm.Float'>), ('numerics', 'report'))
    """
    if isinstance(value, type):
        return value
    if dr.is_array_v(value):
        return type(value)
    if isinstance(value, dict):
        return tuple((key, shape_of(item)) for key, item in value.items())
    if isinstance(value, (list, tuple)):
        return (type(value), *(shape_of(item) for item in value))
    if dataclasses.is_dataclass(value):
        return (type(value), *(shape_of(getattr(value, field.name)) for field in dataclasses.fields(value)))
    return value


@functools.lru_cache(maxsize=RECORDINGS)
def frozen_for(shape):
    """:func:`_radiance_at` frozen (:func:`_frozen`) for one ``shape`` of scene (:func:`shape_of`), made at
    its first call; the :data:`RECORDINGS` last used kept."""
    return _frozen(_radiance_at)


def radiance_values(scene: CameraSpaceScene, T: Types) -> dict:
    """What :func:`radiance_at` reads of ``scene`` in the types ``T``: its spheres' columns
    (:meth:`Spheres.columns`), its lights and specular exponent (:func:`_lighting`), and the choices that
    shape the kernel's code (``T``, the numerics, shadows on or off)."""
    spheres = Spheres.of(scene, T, np.dtype(scene.render.precision))
    lights, k_exp = _lighting(scene, T, spheres, {}, False)
    return {"columns": spheres.columns(), "lights": lights, "k_exp": k_exp, "types": T,
            "numerics": scene.render.numerics, "shadows": bool(scene.render.shadows)}


def _radiance_at(values: dict, sx, sy, nudge, forced):
    """:func:`radiance_at`'s body, frozen once per shape of scene (:func:`frozen_for`)."""
    T, formulas = values["types"], numerics_for(values["numerics"], DRJIT)
    spheres = Spheres(values["columns"], T)
    if spheres.count <= UNROLLED_SPHERES:
        spheres.read_entries()
        z, ids = _nearest_unrolled(T, formulas, sx, sy, spheres.center, spheres.radius, spheres)
    else:
        z, ids = _nearest_looped(T, formulas, sx, sy, spheres.center, spheres.radius, spheres.count)
    at, which = z if nudge is None else dr.select(nudge == 0, z, z + nudge * z), ids
    if forced is not None:
        chosen = forced[1] != 0xFFFFFFFF
        at, which = dr.select(chosen, forced[0], at), dr.select(chosen, forced[1], which)
    return _shade(T, formulas, spheres, values["lights"], values["k_exp"], {}, sx, sy, at, which, values["shadows"],
                  False, True)[0], z, ids


def _lighting(scene: CameraSpaceScene, T: Types, spheres: Spheres, grads: dict, differentiated: bool):
    """The lights as :func:`_shade` takes them, and the specular exponent (``None`` where no light is
    shaded): a :class:`LightTable` for the symbolic loop over lights (from :data:`LIGHT_LOOP` lights on,
    not differentiated), else :func:`light_values`' list, with the shadow grids past
    :data:`UNROLLED_SPHERES` spheres."""
    dtype = np.dtype(scene.render.precision)
    if not scene.lights or not (spheres.use_lambert or spheres.use_specular):
        return [], None
    k_exp = grads.get("camera.specular_exponent", _exponent(T, dtype.type(scene.camera.specular_exponent)))
    if not differentiated and len(scene.lights) >= LIGHT_LOOP:
        return light_table(scene, spheres.arrays, T, dtype), k_exp
    shadow_grids = bool(scene.render.shadows) and spheres.count > UNROLLED_SPHERES
    return light_values(scene, spheres.arrays, T, dtype, grads, shadow_grids, spheres.at(0)), k_exp


def _shade(T, formulas, spheres: Spheres, lights, k_exp, grads, sx, sy, z, ids, shadows: bool, differentiated: bool,
           filtered: bool):
    """:func:`trace`'s shading of the rays ``(sx, sy)`` at their hits ``(z, ids)`` under ``lights`` and the
    specular exponent ``k_exp`` (:func:`_lighting`): ``(radiance, z, ids, normal)``. ``differentiated``: the
    hit's ``z`` again, from the spheres' values that carry gradients."""
    hit = ids != 0xFFFFFFFF
    which = dr.select(hit, ids, 0)
    pick = _per_sphere(T, which, spheres)
    center = tuple(pick(c) for c in spheres.center)
    r = pick(spheres.radius)
    if differentiated:  # the hit's z again, outside the loop, so that it carries the gradient of the centre and radius
        z = dr.select(hit, formulas.hit(sx, sy, *center, r), math.inf)

    # "the point of intersection ... P(z) = [z(x/f), z(y/f), z]. We can compute the surface normal"
    p, normal = formulas.surface(sx, sy, dr.select(hit, z, 0), center, r)

    total = [pick(a) for a in spheres.ambient]
    lambert = [pick(a) for a in spheres.lambert]
    specular = [pick(a) for a in spheres.specular]
    if k_exp is not None:
        w_camera = formulas.toward_camera(p) if spheres.use_specular else None  # only where a specular term needs it

        def add(total, rgb, w_light, distance, grid, base=0, disc_base=0):  # one light's term, as the report sums it
            w_light = tuple(formulas.saturate(c) for c in w_light)
            lam = shading.lambertian(normal, w_light, ops=DRJIT) if spheres.use_lambert else None
            spec = (formulas.specular(w_camera, shading.reflect(normal, w_light), k_exp)
                    if spheres.use_specular else None)
            lit = None
            if shadows:
                mask = _lit(T, p, normal, w_light, distance, hit, which, spheres, grid, base, disc_base, filtered)
                if differentiated:  # kept in memory by the kernel that makes the image (below): its reverse pass reads it
                    dr.schedule(mask)
                lit = dr.select(mask, T.Float(1), T.Float(0))
            summed = shading.add_light(total, rgb, lambert, specular, lam, spec, lit, ops=DRJIT)
            return tuple(formulas.saturate(c) for c in summed)

        if isinstance(lights, LightTable):
            total = _light_loop(T, tuple(total), p, lights, add, formulas.toward_light)
        else:
            for light in lights:
                w_light, distance = formulas.toward_light(light.direction, light.position, p)
                total = add(total, light.rgb, w_light, distance, light.grid)
    if differentiated:
        # the discrete decisions (the hit sphere; above, each light's shadow mask) are written by the kernel that
        # makes the image, and the reverse pass reads them: it would otherwise run the nearest-hit and shadow
        # tests again (the table scene's reverse pass took 1.5 ms, and 0.85 ms reading them)
        dr.schedule(ids)
    radiance = tuple(dr.select(hit, c, 0) for c in shading.shaded(_albedo(normal, which, spheres, pick), total))
    normal = tuple(dr.select(hit, c, 0) for c in normal)
    return radiance, z, dr.select(hit, T.UInt(ids), 0xFFFFFFFF), normal


def _nearest_culled(T, formulas, scene, arrays, s, k, col, sx, sy, centre, radius):
    """The nearest hit by the culling lists: a symbolic loop over the sample's tile's spheres, each tested
    only inside its footprint box. ``(z, ids)``, ``inf`` and ``0xFFFFFFFF`` where nothing is hit."""
    # "we simply iterate through every object in our universe ... render only point with the closest
    # non-negative Z"
    start, listed, tiles, side, (k0, k1, l0, l1) = tile_grid(scene, arrays, s, T)
    tile = (k // side) * tiles + col // side
    first, end = dr.gather(T.UInt, start, tile), dr.gather(T.UInt, start, tile + 1)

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

    z, ids, _ = dr.while_loop((dr.full(T.Float, math.inf, dr.width(sx)), dr.full(T.UInt, 0xFFFFFFFF, dr.width(sx)),
                               next_inside(T.UInt(first))), lambda z, ids, slot: slot < end, nearest,
                              label="nearest sphere")
    return z, ids


def _nearest_unrolled(T, formulas, sx, sy, centre, radius, spheres: Spheres):
    """The nearest hit testing every sphere, unrolled: "we simply iterate through every object in our
    universe ... render only point with the closest non-negative Z"; the first of equal roots wins, as in the loop."""
    z = dr.full(T.Float, math.inf, dr.width(sx))
    ids = dr.full(T.UInt, 0xFFFFFFFF, dr.width(sx))
    for j in range(spheres.count):
        at = spheres.at(j)
        candidate = formulas.hit(sx, sy, *(spheres.entry(c, j) for c in centre), spheres.entry(radius, j))
        closer = candidate < z
        z, ids = dr.select(closer, candidate, z), dr.select(closer, at, ids)
    return z, ids


def _nearest_looped(T, formulas, sx, sy, centre, radius, count: int):
    """The nearest hit testing every sphere in a symbolic loop (rays off the render's lattice, which its culling
    grids do not cover): "we simply iterate through every object in our universe ... render only point with
    the closest non-negative Z"; the first of equal roots wins, as in :func:`_nearest_unrolled`."""
    def body(j, z, ids):
        candidate = formulas.hit(sx, sy, *(dr.gather(T.Float, c, j) for c in centre), dr.gather(T.Float, radius, j))
        closer = candidate < z
        return j + 1, dr.select(closer, candidate, z), dr.select(closer, j, ids)

    end = dr.opaque(T.UInt, count)  # one kernel whatever the count
    state = (dr.zeros(T.UInt, dr.width(sx)), dr.full(T.Float, math.inf, dr.width(sx)),
             dr.full(T.UInt, 0xFFFFFFFF, dr.width(sx)))
    return dr.while_loop(state, lambda j, z, ids: j < end, body, label="every sphere")[1:]


def _exponent(T, k):
    """The specular exponent as the kernel takes it: a whole ``k`` (below ``2^24``) as a Python ``float``, which
    :func:`reference.drjit_backend.ops.power` raises to by multiplications (one kernel per such ``k``), any other as an opaque value (one
    kernel whatever its value)."""
    if math.isfinite(k) and k == math.floor(k) and 0 <= k < 2**24:
        return float(k)
    return dr.opaque(T.Float, k)


def _light_loop(T, total, p, table: LightTable, add, toward_light):
    """The sum over lights as a symbolic loop over :class:`LightTable`'s arrays: the kernel's size does not
    grow with the light count (nor its values enter it: the count is opaque). ``add(total, rgb, w_light,
    distance, grid, base, disc_base)`` is one light's term, as in the unrolled sum; ``toward_light`` is the
    numerics' (:attr:`reference.numerics.Numerics.toward_light`)."""
    grid = table.grid

    def body(light, *total):
        def at(array):
            return dr.gather(type(array), array, light)

        rgb, vector = tuple(at(c) for c in table.rgb), tuple(at(c) for c in table.vector)
        if table.kinds == {"directional"}:
            w_light, distance = toward_light(vector, None, p)
        elif table.kinds == {"point"}:
            w_light, distance = toward_light(None, vector, p)
        else:  # both kinds: each light's own
            point = at(table.point)
            w_dir, _ = toward_light(vector, None, p)
            w_point, distance = toward_light(None, vector, p)
            w_light = tuple(dr.select(point, a, b) for a, b in zip(w_point, w_dir))
            distance = dr.select(point, distance, math.inf)
        view = Grid(grid.start, grid.index, at(grid.u0), at(grid.v0), at(grid.inverse), at(grid.cells),
                    tuple(tuple(at(a) for a in row) for row in grid.axes), grid.discs)
        return (light + 1, *add(total, rgb, w_light, distance, view, at(table.base), at(table.disc_base)))

    count = dr.opaque(T.UInt, table.count)
    state = dr.while_loop((dr.zeros(T.UInt, dr.width(p[2])), *total), lambda light, *_: light < count, body,
                          label="lights")
    return tuple(state[1:])


def _lit(T, p, normal, w_light, distance, hit, which, spheres: Spheres, grid: Grid, base=0, disc_base=0,
         filtered: bool = True):
    """``shadows = true``: true where the light counts at ``P`` (``n.l > 0``, no other sphere on the segment).

    As :func:`reference.numpy_backend.shadows.lit`; each segment by :func:`_segment` (the filter in the render's
    precision, the stable test only where it cannot decide). Up to :data:`UNROLLED_SPHERES` spheres, every other
    sphere is tested, unrolled. Above, the spheres tested are those of the light's grid cell
    (:func:`reference.drjit_backend.scene_arrays.shadow_grid`; in the loop over
    lights, light ``l``'s cells from ``base`` and its discs from
    ``disc_base`` of :class:`~reference.drjit_backend.scene_arrays.LightTable`'s),
    in a symbolic loop that stops at the first blocker. Of those, a
    directional light's segment from ``P`` is tested only against the spheres
    whose disc seen along the light, widened as in
    :func:`reference.culling.blockers`, holds ``P`` and whose far side lies
    beyond ``P`` along the light: that bound, per point where NumPy's is per
    set of points, is as conservative, so the verdicts are those of testing
    every sphere. A point's own sphere is never its blocker
    (:func:`reference.equations.shadow.may_shadow`).
    """
    p, normal, w_light = ([dr.detach(c) for c in v] for v in (p, normal, w_light))
    distance = distance if isinstance(distance, float) else dr.detach(distance)
    lit = hit & (dot(normal, w_light) > 0)
    centre = [dr.detach(c) for c in spheres.center]
    radius = dr.detach(spheres.radius)
    if spheres.count <= UNROLLED_SPHERES:  # every other sphere, unrolled: the filter costs less than the lists
        blocked = dr.zeros(T.Bool, dr.width(which))
        for j in range(spheres.count):
            center = [spheres.entry(c, j) for c in centre]
            active = lit & ~blocked & shadow.may_shadow(j, which)
            blocked |= active & _segment(p, w_light, distance, center, spheres.entry(radius, j), filtered, active)
        return lit & ~blocked
    if grid.axes is None:
        cell = dr.zeros(T.UInt, dr.width(which))
    else:
        # the frame, origin and cell size are opaque values (one kernel whatever the geometry); the cell count
        # follows from the sphere count (the kernel's shape)
        u, v, w = (p[0] * axis[0] + p[1] * axis[1] + p[2] * axis[2] for axis in grid.axes)
        cell = grid_cell(T, u, v, grid)
    cell = base + cell
    first, end = dr.gather(T.UInt, grid.start, cell), dr.gather(T.UInt, grid.start, cell + 1)

    def may_block(slot):
        listed = slot < end
        j = dr.gather(T.UInt, grid.index, slot, listed)
        candidate = listed & shadow.may_shadow(j, which)
        if grid.discs is not None:
            cu, cv, cw, reach = (dr.gather(T.Float, a, disc_base + j, listed) for a in grid.discs)
            du, dv = u - cu, v - cv
            candidate &= (du * du + dv * dv <= reach * reach) & (cw + reach >= w)
        return candidate

    def next_candidate(slot):  # the next listed sphere that may block (a loop of gathers and compares, no segment test)
        return dr.while_loop((slot,), lambda slot: (slot < end) & ~may_block(slot), lambda slot: (slot + 1,),
                             label="shadow candidates")[0]

    def body(blocked, slot):
        j = dr.gather(T.UInt, grid.index, slot)
        center = [dr.gather(T.Float, c, j) for c in centre]
        return blocked | _segment(p, w_light, distance, center, dr.gather(T.Float, radius, j), filtered), \
            next_candidate(slot + 1)

    blocked, _ = dr.while_loop((dr.zeros(T.Bool, dr.width(which)), next_candidate(T.UInt(dr.select(lit, first, end)))),
                               lambda blocked, slot: (slot < end) & ~blocked, body, label="shadow")
    return lit & ~blocked


def grid_cell(T, u, v, grid: Grid):
    """The cell of ``grid`` that holds the point ``(u, v)`` of the light's plane, clamped to the grid: a point
    that is not finite (an overflowed hit) is in cell 0 along a NaN coordinate, in the last cell along an
    infinite one, so the cell index stays inside the grid whatever the scene checks upstream promise
    (``tests/test_drjit_chunks.py``)."""
    last = T.Float(grid.cells - 1)

    def index(x, origin):  # NaN > 0 is false: 0
        x = dr.floor((x - origin) * grid.inverse)
        return T.UInt(dr.select(x > 0, dr.minimum(x, last), 0))

    return index(u, grid.u0) * grid.cells + index(v, grid.v0)


def _segment(p, w_light, distance, center, r, filtered: bool, active=True):
    """Whether the segment from ``p`` toward the light meets the sphere ``(center, r)``: the verdict of
    :func:`reference.equations.shadow.segment_blocked`, by :func:`~reference.equations.shadow.segment_filter` in
    the render's precision and, only in the lanes it leaves undecided, the stable test in twice the precision
    (a symbolic ``if``: a vector of lanes all decided skips it). ``filtered = False``: the stable test alone."""
    if not filtered:
        return shadow.segment_blocked(p, w_light, distance, center, r, ops=DRJIT)
    meets, decided = shadow.segment_filter(p, w_light, distance, center, r, ops=DRJIT)
    return dr.if_stmt((meets,), active & ~decided, lambda meets: shadow.segment_blocked(p, w_light, distance, center, r, ops=DRJIT),
                      lambda meets: meets, label="stable shadow test")


def _albedo(normal, which, spheres: Spheres, pick):
    """Per-sample RGB albedo, as the NumPy backend's: uniform entries picked (:func:`_per_sphere`), patterns
    evaluated (:func:`reference.equations.albedo.stripes` of their bands) where a sphere has one."""
    out = []
    for c in range(3):
        value = pick(spheres.uniform_albedo[c])
        pattern = spheres.pattern[c]
        if pattern is not None:
            band = patterns.stripes(normal, [pick(a) for a in pattern["axis"]],
                                    *(pick(pattern[key]) for key in ("count", "low", "high")), ops=DRJIT)
            value = dr.select(pick(pattern["on"]), band, value)
        out.append(value)
    return tuple(out)


def image(scene: CameraSpaceScene, T: Types, params=None, *, filtered: bool = True,
          rows: tuple[int, int] | None = None):
    """The image as flat ``(N M,)`` arrays per channel (render orientation), scaled by the dynamic range."""
    s = scene.render.samples
    radiance, z, ids, normal = trace(scene, T, s, params, filtered=filtered, rows=rows)
    if s > 1:  # the mean of the S x S points of each pixel: their sum over S^2, as numpy.mean
        # the three channels evaluated together first: a block sum evaluates its input, and one channel at a
        # time would run the whole kernel once per channel
        dr.eval(*radiance)
        radiance = tuple(dr.block_sum(c, s * s) / (s * s) for c in radiance)
    scale = dynamic_range.dynamic_range_scale(scene.render, len(scene.lights))
    dtype = np.dtype(scene.render.precision)
    return tuple(c * dr.opaque(T.Float, dtype.type(scale)) for c in radiance), (z, ids, normal), scale


def interleaved(T: Types, values):
    """Arrays of one length as one, entry ``i`` of ``values[c]`` at ``3 i + c``: NumPy's ``(..., 3)`` layout."""
    out = dr.empty(type(values[0]), 3 * dr.width(values[0]))
    dr.scatter(out, T.Array3(*values), dr.arange(T.UInt, dr.width(values[0])))
    return out
