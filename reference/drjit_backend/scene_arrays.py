"""The scene as Dr.Jit arrays: spheres, lights and the culling grids of the kernel's loops."""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import numpy as np

from ..culling import light_frame, sample_boxes
from ..scene import CameraSpaceScene
from ..sphere_arrays import SphereArrays
from .device import Types, aligned

#: Samples along one side of a culling tile: a power of two from ``TILE[0]`` to ``TILE[1]`` (:func:`tile_size`).
TILE = (4, 16)
#: Cells along one side of a directional light's shadow grid, at most (the grid has about ``2 sqrt(count)`` a
#: side, so a cell holds a few discs at any sphere count up to about 260,000: at 64, 100,000 spheres put about
#: 25 candidates in a cell and the shadow loops took twice as long).
SHADOW_GRID = 1024


@dataclass(frozen=True)
class LightValues:
    """One camera-space light as Dr.Jit values: ``rgb`` (``L_c``), and ``direction`` or ``position``."""

    rgb: tuple
    direction: tuple | None
    position: tuple | None
    grid: "Grid"


@dataclass(frozen=True)
class Grid:
    """Candidate lists of a 2-D grid of cells (CSR): cell ``c`` holds ``index[start[c]:start[c + 1]]``.

    A point ``(u, v)`` is in cell ``(floor((u - u0) inverse), floor((v - v0) inverse))``,
    ``inverse = 1/size`` (times, not over: a rounding apart from the cells' own
    binning, far inside the discs' margin), clamped to the ``cells x cells``
    grid (``size = inf``: one cell). For a directional light, ``axes`` holds
    the rows ``e1, e2, w`` of the light's frame
    (:func:`reference.culling.light_frame`) and ``discs`` per sphere ``(u, v,
    w, reach)``: its centre in that frame and its radius widened by the margin
    of :func:`reference.culling.blockers`. ``u0``, ``v0``, ``inverse`` and
    ``axes`` are Dr.Jit values read from memory at an opaque index (:func:`shadow_grid`), not literals:
    the kernel is the same whatever the geometry; ``cells`` follows from the sphere count alone (the kernel's shape).
    """

    start: object
    index: object
    u0: object
    v0: object
    inverse: object
    cells: int
    axes: tuple | None = None
    discs: tuple | None = None


def _csr(lo_u, hi_u, lo_v, hi_v, cells: int, T: Types) -> tuple:
    """Per cell the items whose inclusive cell box ``[lo_u, hi_u] x [lo_v, hi_v]`` covers it, in item order."""
    return tuple(T.UInt(a.astype(np.uint32)) for a in _csr_arrays(lo_u, hi_u, lo_v, hi_v, cells))


def _csr_arrays(lo_u, hi_u, lo_v, hi_v, cells, base=0, total: int | None = None) -> tuple:
    """:func:`_csr` as NumPy arrays: ``start`` (``total + 1``, default ``cells^2 + 1``) and ``index`` (the
    items' numbers, with a spare 0 at the end). Each item's box lies in a grid of ``cells`` a side whose first
    cell is ``base`` (both broadcast with the boxes: several grids in one list); the part of a box outside
    its grid is left out.

    By array operations, never a loop over items or cells: each box is clipped to its grid, expanded into
    its rows (a repeat per item) and each row into its cells (a repeat per row: no division), and the
    (cell, item) pairs, packed into one 64-bit key ``cell 2^b + item``, are sorted by NumPy's sort of
    integers (vectorised; a stable argsort, or a radix sort of 16-bit digits, took two to three times as
    long at 10^6 spheres). A key's order is the cell's, then the item's: items stay in
    listed order within a cell.

    >>> start, index = _csr_arrays([0, 1], [1, 1], [0, 0], [0, 1], 2)
    >>> start.tolist(), index.tolist()
    ([0, 1, 1, 3, 4], [0, 0, 1, 1, 0])
    """
    lo_u, hi_u, lo_v, hi_v = (np.asarray(v, np.int64).reshape(-1) for v in (lo_u, hi_u, lo_v, hi_v))
    cells, base = (np.broadcast_to(np.asarray(v, np.int64), lo_u.shape) for v in (cells, base))
    total = int(cells[0]) ** 2 if total is None else total
    # each box clipped to its grid: the cells of the box inside the grid (a box of NaN bounds, from a NaN scene
    # built in code, is empty or a clipped one: more candidates, never fewer)
    lo_u, lo_v = np.maximum(lo_u, 0), np.maximum(lo_v, 0)
    hi_u, hi_v = np.minimum(hi_u, cells - 1), np.minimum(hi_v, cells - 1)
    rows, cols = np.maximum(hi_u - lo_u + 1, 0), np.maximum(hi_v - lo_v + 1, 0)
    rows = np.where(cols > 0, rows, 0)
    first = base + lo_u * cells + lo_v  # each box's first cell; its rows are ``cells`` apart
    row_item = np.repeat(np.arange(lo_u.size), rows)  # item by item, each its rows
    row_start = np.repeat(first - (np.cumsum(rows) - rows) * cells, rows) + np.arange(row_item.size) * cells[row_item]
    row_cols = cols[row_item]
    pairs = int(row_cols.sum())
    cell_ids = np.repeat(row_start - (np.cumsum(row_cols) - row_cols), row_cols) + np.arange(pairs)
    bits = max(int(lo_u.size).bit_length(), 1)
    start = np.zeros(total + 1, np.int64)
    np.cumsum(np.bincount(cell_ids, minlength=total), out=start[1:])
    index = np.zeros(pairs + 1, np.int64)
    # the keys fit in 63 bits wherever the lists fit in memory: ``start`` already holds ``total`` 8-byte entries
    keys = (cell_ids << bits) | np.repeat(row_item, row_cols)
    keys.sort()
    index[:-1] = keys & ((1 << bits) - 1)
    return start, index


def tile_size(count: int, rows: int, cols: int) -> int:
    """The side of a culling tile, in samples, for ``count`` spheres on ``rows x cols`` samples.

    The power of two within :data:`TILE` nearest to ``sqrt(rows cols / count)``: about one sphere's
    share of the image per tile, so a tile lists a few footprint boxes whatever the count (at a
    fixed side of 16, 100,000 spheres on 1024^2 put about 30 boxes in each tile). A function of the
    counts alone, so the kernel is the same whatever the geometry.

    >>> [tile_size(count, 1024, 1024) for count in (1_000, 20_000, 100_000)]
    [16, 8, 4]
    """
    share = math.sqrt(rows * cols / max(count, 1))
    return int(min(TILE[1], max(TILE[0], 2 ** round(math.log2(share)))))


def tile_grid(scene: CameraSpaceScene, spheres: SphereArrays, samples: int, T: Types) -> tuple:
    """The footprint boxes of ``scene``'s ``spheres`` binned into square tiles of :func:`tile_size`
    samples: ``(start, index, tiles_y, side, boxes)``."""
    n, m = scene.camera.resolution
    rows, cols = n * samples, m * samples
    side = tile_size(spheres.count, rows, cols)
    tiles = max(-(-rows // side), -(-cols // side))
    boxes = sample_boxes(scene.camera, spheres, samples, True)
    k0, k1, l0, l1 = boxes.T if boxes.size else (np.zeros(0, np.int64),) * 4
    empty = (k0 >= k1) | (l0 >= l1)
    start, index = _csr(np.where(empty, 1, k0 // side), np.where(empty, 0, (k1 - 1) // side),
                        l0 // side, (l1 - 1) // side, tiles, T)
    box_arrays = tuple(T.UInt(np.append(b, 0).astype(np.uint32)) for b in (k0, k1, l0, l1))
    return start, index, tiles, side, box_arrays


@dataclass(frozen=True)
class GridArrays:
    """The shadow grids of a list of lights as NumPy arrays, in one CSR list.

    Light ``l``'s ``cells[l]^2`` cells are ``start[base[l]:base[l] + cells[l]^2 + 1]``, offsets into the
    shared ``index`` of sphere indices. ``directional[l]``: a grid across the light's direction, with
    ``u0``, ``v0``, ``inverse`` (:class:`Grid`) and the frame ``axes[l]`` (3 x 3); else (a point light,
    or a centre that is not finite) one cell of every sphere, a frame of zeros and discs of infinite
    reach. ``discs[l]`` (4 x count): each sphere's ``(u, v, w, reach)`` in light ``l``'s frame.
    """

    directional: np.ndarray
    cells: np.ndarray
    base: np.ndarray
    start: np.ndarray
    index: np.ndarray
    u0: np.ndarray
    v0: np.ndarray
    inverse: np.ndarray
    axes: np.ndarray
    discs: np.ndarray


#: The (light, sphere) pairs whose discs are binned in one batch, at most (it bounds the temporary arrays).
GRID_BATCH = 1 << 20


def _grid_arrays(spheres: SphereArrays, lights) -> GridArrays:
    """:func:`shadow_grid`'s lists and frames of every light of ``lights``, as NumPy values, by array
    operations over lights and spheres together (a Python loop over 2000 lights cost half a second)."""
    count, lights = spheres.count, list(lights)
    centre, radius = spheres.center64, spheres.radius64
    directional = np.array([light.direction is not None for light in lights], bool).reshape(-1)
    directional &= count > 0 and bool(np.isfinite(centre).all())
    side = int(min(SHADOW_GRID, max(1, math.ceil(2 * math.sqrt(count)))))
    cells = np.where(directional, side, 1)
    axes, discs = np.zeros((len(lights), 3, 3)), np.zeros((len(lights), 4, count))
    discs[:, 3] = math.inf
    u0, v0, inverse = (np.zeros(len(lights)) for _ in range(3))
    first, last = (np.zeros((len(lights), 2, count), np.int64) for _ in range(2))
    which = np.flatnonzero(directional)
    if which.size:
        reach = radius + 1e-4 * (np.abs(centre).max() + radius.max())
        axes[which] = light_frame([lights[k].direction for k in which])
        for batch in np.array_split(which, math.ceil(which.size * count / GRID_BATCH)):
            # per light, u, v and w each a contiguous row (a third of the time of strided columns)
            uvw = np.einsum("sj,lij->lis", centre, axes[batch])
            lo, hi = uvw[:, :2] - reach, uvw[:, :2] + reach
            origin = lo.min(axis=2)
            size = np.maximum((hi - origin[..., None]).max(axis=(1, 2)) / side, 1e-300)
            for bound, out in ((lo, first), (hi, last)):
                out[batch] = np.clip(np.floor((bound - origin[..., None]) / size[:, None, None]), 0, side - 1)
            u0[batch], v0[batch], inverse[batch] = origin[:, 0], origin[:, 1], np.minimum(1 / size, 1e300)
            discs[batch, :3], discs[batch, 3] = uvw, reach
    base = np.cumsum(cells ** 2) - cells ** 2
    start, items = _csr_arrays(first[:, 0], last[:, 0], first[:, 1], last[:, 1], np.repeat(cells, count),
                               np.repeat(base, count), int((cells ** 2).sum()))
    index = np.zeros_like(items)
    index[:-1] = items[:-1] % max(count, 1)  # the item numbers run light by light over the spheres
    return GridArrays(directional, cells, base, start, index, u0, v0, inverse, axes, discs)


def shadow_grid(scene: CameraSpaceScene, spheres: SphereArrays, light, T: Types, base=None) -> Grid:
    """The spheres that can block a segment toward ``light``, binned by where the segment starts.

    Directional: a segment from ``P`` along ``w`` can only meet a sphere whose
    disc, projected along ``w``, holds ``P``'s projection; the discs (widened
    by a margin far above rounding, as :func:`reference.culling.blockers`) are
    binned into a grid of the plane across ``w``. A point light: one cell of
    every sphere. The grid's origin, cell size and frame (12 numbers) are one array, each read at the
    opaque index ``base`` (default an opaque 0) plus its place, not yet evaluated: :func:`light_values`
    evaluates them with the lights' values in one small kernel (an opaque value each was a launch each).
    """
    dtype = np.dtype(scene.render.precision)
    arrays = _grid_arrays(spheres, [light])
    start, index = (T.UInt(a.astype(np.uint32)) for a in (arrays.start, arrays.index))
    if not arrays.directional[0]:
        return Grid(start, index, 0.0, 0.0, 0.0, 1)
    discs = tuple(T.Float(np.append(a, 0).astype(dtype)) for a in arrays.discs[0])
    largest = float(np.finfo(dtype).max)  # a value beyond the precision as its largest finite value
    numbers = np.clip([arrays.u0[0], arrays.v0[0], arrays.inverse[0], *arrays.axes[0].reshape(-1)], -largest, largest)
    table = T.Float(numbers.astype(dtype))
    base = dr.opaque(T.UInt, 0) if base is None else base
    value = [dr.gather(T.Float, table, base + k) for k in range(12)]
    return Grid(start, index, *value[:3], int(arrays.cells[0]), (tuple(value[3:6]), tuple(value[6:9]), tuple(value[9:12])),
                discs)


@dataclass(frozen=True)
class LightTable:
    """Every camera-space light as arrays, one entry per light, for the kernel's symbolic loop over lights.

    ``rgb`` (3 arrays, ``L_c``), ``vector`` (3: the direction, or the
    position), ``point`` (whether the light is a point); and the shadow grids
    of all lights as one :class:`Grid` each row of which is a light's:
    ``start`` holds every light's cell starts one after the other, each
    offset into the shared ``index``, and ``base[l]`` is light ``l``'s first
    cell; ``cells``, ``u0``, ``v0``, ``inverse`` and the frame ``axes`` (3 x 3
    arrays) are per light, and ``discs`` holds ``count + 1`` entries per
    light from ``disc_base[l]``. A point light's grid is one cell of every
    sphere with a frame of zeros and discs of infinite reach, so the same
    code bins and filters every light (its cell is 0, every sphere a candidate).
    """

    count: int
    rgb: tuple
    vector: tuple
    point: object
    kinds: frozenset
    base: object
    disc_base: object
    grid: Grid


def light_table(scene: CameraSpaceScene, sphere_arrays: SphereArrays, T: Types, dtype) -> LightTable:
    """:class:`LightTable` of ``scene``'s lights (its values, not differentiable); ``sphere_arrays`` its spheres."""
    lights = scene.lights
    spheres = sphere_arrays.count
    grids = _grid_arrays(sphere_arrays, lights)
    # each light's discs, and a spare 0 after them
    discs = np.concatenate([grids.discs, np.zeros((len(lights), 4, 1))], axis=2).transpose(1, 0, 2).reshape(4, -1)

    def column(values, kind=None):
        values = np.asarray(values)
        return (kind or T.Float)(values.astype(np.uint32 if kind is T.UInt else dtype))

    vector = np.array([light.direction if light.direction is not None else light.position for light in lights])
    grid = Grid(T.UInt(grids.start.astype(np.uint32)), T.UInt(grids.index.astype(np.uint32)),
                column(grids.u0), column(grids.v0), column(np.minimum(grids.inverse, np.finfo(dtype).max)),
                column(grids.cells, T.UInt), tuple(tuple(column(grids.axes[:, i, j]) for j in range(3)) for i in range(3)),
                tuple(column(row) for row in discs))
    return LightTable(len(lights), tuple(column(np.array([light.rgb for light in lights])[:, c]) for c in range(3)),
                      tuple(column(vector[:, i]) for i in range(3)),
                      T.Bool(np.array([light.direction is None for light in lights])),
                      frozenset("point" if light.direction is None else "directional" for light in lights),
                      column(grids.base, T.UInt), column(np.arange(len(lights)) * (spheres + 1), T.UInt), grid)


class Spheres:
    """:class:`reference.sphere_arrays.SphereArrays` as Dr.Jit arrays (one entry per sphere, plus a spare
    for empty scenes), with each channel's albedo patterns as :attr:`reference.albedo.Albedo.bands`.

    Made from a scene by :meth:`of`; from its :meth:`columns` alone (a PyTree: the arrays, and the count
    and flags that shape the kernel's code) inside a frozen function
    (:func:`reference.drjit_backend.kernel.radiance_at`), where :attr:`arrays` is ``None``."""

    #: The keys of :meth:`columns`.
    KEYS = ("count", "use_lambert", "use_specular", "center", "radius", "ambient", "lambert", "specular",
            "uniform_albedo", "pattern")

    def __init__(self, columns: dict, T: Types, arrays: SphereArrays | None = None):
        #: The :class:`~reference.sphere_arrays.SphereArrays` the columns are made of (for the culling grids).
        self.arrays = arrays
        self._uint = T.UInt
        self._index, self._at, self._entries = None, {}, {}
        self.count, self.use_lambert, self.use_specular = columns["count"], columns["use_lambert"], columns["use_specular"]
        self.center, self.radius = columns["center"], columns["radius"]
        self.ambient, self.lambert, self.specular = columns["ambient"], columns["lambert"], columns["specular"]
        self.uniform_albedo, self.pattern = columns["uniform_albedo"], columns["pattern"]

    @classmethod
    def of(cls, scene: CameraSpaceScene, T: Types, dtype) -> "Spheres":
        """The spheres of ``scene`` in ``dtype``."""
        arrays = SphereArrays(scene, dtype)

        def column(values):
            return aligned(T.Float, np.append(np.asarray(values, dtype), 0).astype(dtype))

        columns = {"count": arrays.count, "use_lambert": bool(arrays.lambert.any()),
                   "use_specular": bool(arrays.specular.any()),
                   "center": [column(arrays.center[:, i]) for i in range(3)], "radius": column(arrays.radius),
                   **{name: [column(getattr(arrays, name)[:, c]) for c in range(3)]
                      for name in ("ambient", "lambert", "specular", "uniform_albedo")},
                   "pattern": ([cls._bands([entries[c] for entries in arrays.albedo], T, column) for c in range(3)]
                               if arrays.patterned else [None] * 3)}
        return cls(columns, T, arrays)

    def columns(self) -> dict:
        """The arrays and flags these spheres hold now (:data:`KEYS`)."""
        return {key: getattr(self, key) for key in self.KEYS}

    def read_entries(self):
        """Every sphere's entry of each column (centre, radius, weights, uniform albedo) as a value of one entry,
        all read by one small kernel before the render's, for :meth:`entry`: read inside the render's kernel,
        each was read again in every vector of lanes (the kernel took three times as long); read at a literal
        index, each was a copy of its own before the kernel."""
        columns = [*self.center, self.radius, *self.ambient, *self.lambert, *self.specular, *self.uniform_albedo]
        self._entries = {(column.index, j): dr.gather(type(column), column, self.at(j))
                         for column in columns for j in range(self.count)}
        dr.eval(*self._entries.values())

    def read_wide(self, width: int):
        """Every sphere's entry of each column that carries a gradient, as a value of ``width`` entries (one per
        sample), for :meth:`entry`: a reverse pass then adds each entry's derivative by a scatter that runs in
        the pass's one kernel; a value of one entry takes its derivative by a reduction, one kernel each that
        runs the whole pass again (11 kernels for a centre, a radius and a direction, two spheres)."""
        zero = dr.zeros(self._uint, width)
        columns = [*self.center, self.radius, *self.ambient, *self.lambert, *self.specular, *self.uniform_albedo]
        self._entries.update({(column.index, j): dr.gather(type(column), column, zero + self.at(j))
                              for column in columns if dr.grad_enabled(column) for j in range(self.count)})

    def entry(self, column, j: int):
        """``column[j]`` as a value of one entry: the one :meth:`read_entries` read, where it read this column
        (not one a gradient has since replaced), else a gather the render's kernel does."""
        found = self._entries.get((column.index, j))
        return found if found is not None else dr.gather(type(column), column, self.at(j))

    def at(self, j: int):
        """Sphere ``j``'s index as a value of one entry that the kernel reads, an opaque base plus ``j``: Dr.Jit
        reads a gather at a literal index on the host before the kernel, one copy for each (56 of them on Fig 1,
        shadows on); all of these share one opaque value."""
        if j not in self._at:
            if self._index is None:
                self._index = dr.opaque(self._uint, 0)
            self._at[j] = self._index + j
        return self._at[j]

    @staticmethod
    def _bands(entries, T: Types, column) -> dict | None:
        """One channel's patterns as columns ``on`` (not uniform), ``axis``, ``count``, ``low``, ``high``;
        ``None`` where every sphere's entry is uniform."""
        if all(entry.uniform for entry in entries):
            return None
        bands = [entry.bands for entry in entries]
        axis = np.array([b[0] for b in bands], np.float64).reshape(-1, 3)
        return {"on": T.Bool(np.append([not entry.uniform for entry in entries], False)),
                "axis": [column(axis[:, i]) for i in range(3)],
                **{key: column([b[i] for b in bands]) for i, key in ((1, "count"), (2, "low"), (3, "high"))}}


def light_values(scene: CameraSpaceScene, spheres: SphereArrays, T: Types, dtype, grads: dict,
                 grids: bool = True, base=None) -> list[LightValues]:
    """The camera-space lights as Dr.Jit values (read from memory: one kernel whatever their values), with the
    shadow grids of ``scene``'s ``spheres`` (``grids = False``: none, where the kernel tests every sphere).

    Every light's six numbers are one array, read at an opaque base plus their place by one small kernel
    before the render's (each read left lazy was done again inside the render's loops, ten times its time;
    an opaque value each was one launch each, 12 on Fig 1)."""
    numbers = np.array([[*light.rgb, *(light.direction if light.direction is not None else light.position)]
                        for light in scene.lights], np.float64).reshape(-1)
    table = T.Float(numbers.astype(dtype))
    base = dr.opaque(T.UInt, 0) if base is None else base  # an opaque 0 (the spheres' :meth:`Spheres.at`)

    def read(light: int, first: int):
        return tuple(dr.gather(T.Float, table, base + (6 * light + first + c)) for c in range(3))

    def value(key: str, light: int, first: int):  # a differentiated value where gradients ask for one
        return grads[key] if key in grads else read(light, first)

    lights = []
    for index, light in enumerate(scene.lights):
        rgb = value(f"lights[{index}].rgb", index, 0)
        direction = position = None
        if light.direction is not None:
            direction = value(f"lights[{index}].direction", index, 3)
        else:
            position = value(f"lights[{index}].position", index, 3)
        lights.append(LightValues(rgb, direction, position, shadow_grid(scene, spheres, light, T, base) if grids else None))
    grid_values = [v for light in lights if light.grid is not None and light.grid.axes is not None
                   for v in (light.grid.u0, light.grid.v0, light.grid.inverse, *(a for row in light.grid.axes for a in row))]
    dr.eval(*(v for light in lights for part in (light.rgb, light.direction, light.position) if part is not None
              for v in part if not dr.grad_enabled(v)), *grid_values)
    return lights
