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

#: Samples along one side of a culling tile.
TILE = 16
#: Cells along one side of a directional light's shadow grid, at most.
SHADOW_GRID = 64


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

    A point ``(u, v)`` is in cell ``(floor((u - u0)/size), floor((v - v0)/size))``,
    clamped to the ``cells x cells`` grid (``size = inf``: one cell). For a
    directional light, ``discs`` holds per sphere ``(u, v, w, reach)``: its
    centre in the light's frame (:func:`reference.culling.light_frame`) and
    its radius widened by the margin of :func:`reference.culling.blockers`.
    """

    start: object
    index: object
    u0: float
    v0: float
    size: float
    cells: int
    axes: np.ndarray | None = None  # rows e1, e2, w of the light's frame, for a light's grid
    discs: tuple | None = None


def _csr(lo_u, hi_u, lo_v, hi_v, cells: int, T: Types) -> tuple:
    """Per cell the items whose inclusive cell box ``[lo_u, hi_u] x [lo_v, hi_v]`` covers it, in item order."""
    lo_u, hi_u, lo_v, hi_v = (np.asarray(v, np.int64).reshape(-1) for v in (lo_u, hi_u, lo_v, hi_v))
    rows, cols = np.maximum(hi_u - lo_u + 1, 0), np.maximum(hi_v - lo_v + 1, 0)
    counts = np.where((rows > 0) & (cols > 0), rows * cols, 0)
    items = np.repeat(np.arange(counts.size), counts)  # item by item, each its cells row by row
    within = np.arange(items.size) - np.repeat(np.cumsum(counts) - counts, counts)
    cols_of = np.maximum(cols[items], 1)
    cell_ids = (lo_u[items] + within // cols_of) * cells + lo_v[items] + within % cols_of
    order = np.argsort(cell_ids, kind="stable")  # items stay in listed order within a cell
    start = np.searchsorted(cell_ids[order], np.arange(cells * cells + 1))
    index = items[order]
    return T.UInt(start.astype(np.uint32)), T.UInt(np.append(index, 0).astype(np.uint32))


def tile_grid(scene: CameraSpaceScene, samples: int, T: Types) -> tuple:
    """The footprint boxes binned into tiles of :data:`TILE` samples: ``(start, index, tiles_y, boxes)``."""
    n, m = scene.camera.resolution
    rows, cols = n * samples, m * samples
    tiles = max(-(-rows // TILE), -(-cols // TILE))
    boxes = sample_boxes(scene, samples, True)
    k0, k1, l0, l1 = boxes.T if boxes.size else (np.zeros(0, np.int64),) * 4
    empty = (k0 >= k1) | (l0 >= l1)
    start, index = _csr(np.where(empty, 1, k0 // TILE), np.where(empty, 0, (k1 - 1) // TILE),
                        l0 // TILE, (l1 - 1) // TILE, tiles, T)
    box_arrays = tuple(T.UInt(np.append(b, 0).astype(np.uint32)) for b in (k0, k1, l0, l1))
    return start, index, tiles, box_arrays


def shadow_grid(scene: CameraSpaceScene, light, T: Types) -> Grid:
    """The spheres that can block a segment toward ``light``, binned by where the segment starts.

    Directional: a segment from ``P`` along ``w`` can only meet a sphere whose
    disc, projected along ``w``, holds ``P``'s projection; the discs (widened
    by a margin far above rounding, as :func:`reference.culling.blockers`) are
    binned into a grid of the plane across ``w``. A point light: one cell of
    every sphere.
    """
    count = len(scene.spheres)
    centre = np.array([s.center for s in scene.spheres], np.float64).reshape(-1, 3)
    radius = np.array([s.radius for s in scene.spheres], np.float64)
    if light.direction is None or count == 0 or not np.isfinite(centre).all():
        start, index = _csr([0] * count, [0] * count, [0] * count, [0] * count, 1, T)
        return Grid(start, index, 0.0, 0.0, math.inf, 1)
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
    start, index = _csr(first[:, 0], last[:, 0], first[:, 1], last[:, 1], cells, T)
    discs = tuple(T.Float(np.append(a, 0).astype(np.dtype(scene.render.precision))) for a in (*uvw.T, reach))
    return Grid(start, index, float(u0), float(v0), float(size), cells, axes, discs)


class Spheres:
    """:class:`reference.sphere_arrays.SphereArrays` as Dr.Jit arrays (one entry per sphere, plus a spare
    for empty scenes), with each channel's albedo patterns as :attr:`reference.albedo.Albedo.bands`."""

    def __init__(self, scene: CameraSpaceScene, T: Types, dtype):
        arrays = SphereArrays(scene, dtype)

        def column(values):
            return T.Float(np.append(np.asarray(values, dtype), 0).astype(dtype))

        def shared(values):  # one value for every sphere: an opaque scalar, read without a gather (:func:`reference.drjit_backend.kernel._gather`)
            values = np.asarray(values, dtype)
            return dr.opaque(T.Float, values[0]) if values.size and (values == values[0]).all() else column(values)

        self.count = arrays.count
        self.center = [column(arrays.center[:, i]) for i in range(3)]
        self.radius = column(arrays.radius)
        for name in ("ambient", "lambert", "specular"):
            setattr(self, name, [shared(getattr(arrays, name)[:, c]) for c in range(3)])
        self.use_lambert = bool(arrays.lambert.any())
        self.use_specular = bool(arrays.specular.any())
        self.uniform_albedo = [shared(arrays.uniform_albedo[:, c]) for c in range(3)]
        self.pattern = [self._bands([entries[c] for entries in arrays.albedo], T, column) for c in range(3)]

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


def light_values(scene: CameraSpaceScene, T: Types, dtype, grads: dict) -> list[LightValues]:
    """The camera-space lights as Dr.Jit values (opaque: one kernel whatever their values)."""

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
        lights.append(LightValues(rgb, direction, position, shadow_grid(scene, light, T)))
    return lights
