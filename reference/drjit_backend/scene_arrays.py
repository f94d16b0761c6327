"""The scene as Dr.Jit arrays: spheres, lights and the culling grids of the kernel's loops."""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import numpy as np

from ..culling import light_frame, sample_boxes
from ..scene import CameraSpaceScene
from ..sphere_arrays import SphereArrays
from .device import Types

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
    ``axes`` are opaque Dr.Jit values: the kernel is the same whatever the
    geometry; ``cells`` follows from the sphere count alone (the kernel's shape).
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


def _csr_arrays(lo_u, hi_u, lo_v, hi_v, cells: int) -> tuple:
    """:func:`_csr` as NumPy arrays: ``start`` (``cells^2 + 1``) and ``index`` (with a spare 0 at the end)."""
    lo_u, hi_u, lo_v, hi_v = (np.asarray(v, np.int64).reshape(-1) for v in (lo_u, hi_u, lo_v, hi_v))
    rows, cols = np.maximum(hi_u - lo_u + 1, 0), np.maximum(hi_v - lo_v + 1, 0)
    counts = np.where((rows > 0) & (cols > 0), rows * cols, 0)
    items = np.repeat(np.arange(counts.size), counts)  # item by item, each its cells row by row
    within = np.arange(items.size) - np.repeat(np.cumsum(counts) - counts, counts)
    row, col = np.divmod(within, np.maximum(cols[items], 1))
    cell_ids = (lo_u[items] + row) * cells + lo_v[items] + col
    inside = (cell_ids >= 0) & (cell_ids < cells * cells)  # a box of NaN bounds (a NaN scene built in code): none
    items, cell_ids = items[inside], cell_ids[inside]
    order = np.argsort(cell_ids, kind="stable")  # items stay in listed order within a cell
    start = np.zeros(cells * cells + 1, np.int64)
    np.cumsum(np.bincount(cell_ids, minlength=cells * cells), out=start[1:])
    index = np.zeros(items.size + 1, np.int64)
    index[:-1] = items[order]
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


def _grid_arrays(spheres: SphereArrays, light) -> dict:
    """:func:`shadow_grid`'s lists and frame as NumPy values (``axes``/``discs`` ``None`` for one cell of every
    sphere)."""
    count = spheres.count
    centre, radius = spheres.center64, spheres.radius64
    zeros = np.zeros(count, np.int64)
    if light.direction is None or count == 0 or not np.isfinite(centre).all():
        return {"csr": _csr_arrays(zeros, zeros, zeros, zeros, 1), "u0": 0.0, "v0": 0.0, "inverse": 0.0, "cells": 1,
                "axes": None, "discs": None}
    axes = light_frame(light.direction)
    uvw = centre @ axes.T
    uv = uvw[:, :2]
    reach = radius + 1e-4 * (np.abs(centre).max() + radius.max())
    lo, hi = uv - reach[:, None], uv + reach[:, None]
    u0, v0 = lo.min(axis=0)
    cells = int(min(SHADOW_GRID, max(1, math.ceil(2 * math.sqrt(count)))))
    size = max((hi - lo.min(axis=0)).max() / cells, 1e-300)
    first = np.clip(np.floor((lo - (u0, v0)) / size), 0, cells - 1).astype(np.int64)
    last = np.clip(np.floor((hi - (u0, v0)) / size), 0, cells - 1).astype(np.int64)
    return {"csr": _csr_arrays(first[:, 0], last[:, 0], first[:, 1], last[:, 1], cells), "u0": float(u0),
            "v0": float(v0), "inverse": min(1 / size, 1e300), "cells": cells, "axes": axes,
            "discs": np.stack([*uvw.T, reach])}


def _opaque(T: Types, dtype, value):
    """``value`` as an opaque scalar of the precision (its largest finite value where it is beyond it)."""
    return dr.opaque(T.Float, dtype.type(max(min(value, np.finfo(dtype).max), -np.finfo(dtype).max)))


def shadow_grid(scene: CameraSpaceScene, spheres: SphereArrays, light, T: Types) -> Grid:
    """The spheres that can block a segment toward ``light``, binned by where the segment starts.

    Directional: a segment from ``P`` along ``w`` can only meet a sphere whose
    disc, projected along ``w``, holds ``P``'s projection; the discs (widened
    by a margin far above rounding, as :func:`reference.culling.blockers`) are
    binned into a grid of the plane across ``w``. A point light: one cell of
    every sphere.
    """
    dtype = np.dtype(scene.render.precision)
    arrays = _grid_arrays(spheres, light)
    start, index = (T.UInt(a.astype(np.uint32)) for a in arrays["csr"])
    if arrays["axes"] is None:
        return Grid(start, index, 0.0, 0.0, 0.0, 1)
    discs = tuple(T.Float(np.append(a, 0).astype(dtype)) for a in arrays["discs"])
    return Grid(start, index, *(_opaque(T, dtype, arrays[key]) for key in ("u0", "v0", "inverse")), arrays["cells"],
                tuple(tuple(_opaque(T, dtype, a) for a in row) for row in arrays["axes"]), discs)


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
    grids = [_grid_arrays(sphere_arrays, light) for light in lights]
    cells = np.array([g["cells"] ** 2 for g in grids], np.int64)
    base = np.cumsum(cells) - cells
    index_offset = np.cumsum([g["csr"][1].size - 1 for g in grids]) - np.array([g["csr"][1].size - 1 for g in grids])
    start = np.concatenate([g["csr"][0][:-1] + off for g, off in zip(grids, index_offset)]
                           + [np.array([sum(g["csr"][1].size - 1 for g in grids)])])
    index = np.concatenate([g["csr"][1][:-1] for g in grids] + [np.zeros(1, np.int64)])
    empty = np.stack([np.zeros(spheres), np.zeros(spheres), np.zeros(spheres), np.full(spheres, np.inf)])
    discs = np.concatenate([np.concatenate([g["discs"] if g["discs"] is not None else empty,
                                            np.zeros((4, 1))], axis=1) for g in grids], axis=1)
    axes = np.stack([g["axes"] if g["axes"] is not None else np.zeros((3, 3)) for g in grids])

    def column(values, kind=None):
        values = np.asarray(values)
        return (kind or T.Float)(values.astype(np.uint32 if kind is T.UInt else dtype))

    vector = np.array([light.direction if light.direction is not None else light.position for light in lights])
    grid = Grid(T.UInt(start.astype(np.uint32)), T.UInt(index.astype(np.uint32)),
                column([g["u0"] for g in grids]), column([g["v0"] for g in grids]),
                column(np.minimum([g["inverse"] for g in grids], np.finfo(dtype).max)),
                column([g["cells"] for g in grids], T.UInt),
                tuple(tuple(column(axes[:, i, j]) for j in range(3)) for i in range(3)),
                tuple(column(row) for row in discs))
    return LightTable(len(lights), tuple(column(np.array([light.rgb for light in lights])[:, c]) for c in range(3)),
                      tuple(column(vector[:, i]) for i in range(3)),
                      T.Bool(np.array([light.direction is None for light in lights])),
                      frozenset("point" if light.direction is None else "directional" for light in lights),
                      column(base, T.UInt), column(np.arange(len(lights)) * (spheres + 1), T.UInt), grid)


class Spheres:
    """:class:`reference.sphere_arrays.SphereArrays` as Dr.Jit arrays (one entry per sphere, plus a spare
    for empty scenes), with each channel's albedo patterns as :attr:`reference.albedo.Albedo.bands`."""

    def __init__(self, scene: CameraSpaceScene, T: Types, dtype):
        arrays = SphereArrays(scene, dtype)
        #: The :class:`~reference.sphere_arrays.SphereArrays` the columns are made of (for the culling grids).
        self.arrays = arrays

        def column(values):
            return T.Float(np.append(np.asarray(values, dtype), 0).astype(dtype))


        self.count = arrays.count
        self.center = [column(arrays.center[:, i]) for i in range(3)]
        self.radius = column(arrays.radius)
        for name in ("ambient", "lambert", "specular"):
            setattr(self, name, [column(getattr(arrays, name)[:, c]) for c in range(3)])
        self.use_lambert = bool(arrays.lambert.any())
        self.use_specular = bool(arrays.specular.any())
        self.uniform_albedo = [column(arrays.uniform_albedo[:, c]) for c in range(3)]
        self.pattern = ([self._bands([entries[c] for entries in arrays.albedo], T, column) for c in range(3)]
                        if arrays.patterned else [None] * 3)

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


def light_values(scene: CameraSpaceScene, spheres: SphereArrays, T: Types, dtype, grads: dict) -> list[LightValues]:
    """The camera-space lights as Dr.Jit values (opaque: one kernel whatever their values), with the shadow
    grids of ``scene``'s ``spheres``."""

    def opaque(values):
        return tuple(dr.opaque(T.Float, dtype.type(v)) for v in values)

    lights = []
    for index, light in enumerate(scene.lights):
        rgb = grads.get(f"lights[{index}].rgb", opaque(np.asarray(light.rgb, dtype)))
        direction = position = None
        if light.direction is not None:
            direction = grads.get(f"lights[{index}].direction", opaque(light.direction))
        else:
            position = grads.get(f"lights[{index}].position", opaque(light.position))
        lights.append(LightValues(rgb, direction, position, shadow_grid(scene, spheres, light, T)))
    return lights
