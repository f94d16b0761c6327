"""The NumPy backend's render: the loop over tiles and threads that puts the equations together.

The report's loop, section 1: "For each of these points, a ray is projected
from the origin through the point into space ... Then, we simply iterate
through every object in our universe, and see if the ray intersects the
object ... If it intersects multiple objects, we simply render only point with
the closest non-negative Z." Here the image is cut into tiles (memory stays
bounded at any resolution, and the work fits in cache), rendered on one thread
per CPU (NumPy releases the GIL in its loops; tiles never overlap, so the
image is the same whatever the order), and each sphere is tested only on the
tiles and samples inside its screen footprint (:mod:`reference.culling`).
Each tile's hits come from :mod:`.zbuffer` and its shading from :mod:`.radiance`.
"""

from __future__ import annotations

import os
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from tqdm import tqdm

from .. import camera as camera_rays
from .. import dynamic_range, post
from ..culling import sample_boxes
from ..numerics import numerics_for
from ..result import OUTPUTS, RenderResult
from ..scene import Scene
from ..sphere_arrays import SphereArrays
from .radiance import radiance
from .zbuffer import hit_indices, nearest

#: Samples along one side of a tile.
TILE_SAMPLES = 128


def render(scene: Scene, outputs=OUTPUTS, *, footprint_culling: bool = True, progress: bool | None = None
           ) -> RenderResult:
    """Render ``scene`` with NumPy; see :func:`reference.render` for the arguments."""
    with np.errstate(all="ignore"):  # overflow is the numerics' to handle (docs/stability.md)
        return _render(scene, outputs, footprint_culling, progress)


def _render(scene: Scene, outputs, footprint_culling: bool, progress: bool | None) -> RenderResult:
    scene = camera_rays.move_universe(scene)
    camera, settings = scene.camera, scene.render
    numerics = numerics_for(settings.numerics)
    dtype = np.dtype(settings.precision)
    n, m = camera.resolution
    s = settings.samples
    spheres = SphereArrays(scene, dtype)
    want_image = "image" in outputs
    want_geometry = bool({"z", "sphere", "normal"} & set(outputs))

    sample_rays = camera_rays.ray_slopes(camera, s, dtype)
    boxes = sample_boxes(camera, spheres, s, footprint_culling)
    centre_rays = camera_rays.ray_slopes(camera, 1, dtype) if s > 1 else sample_rays
    centre_boxes = sample_boxes(camera, spheres, 1, footprint_culling) if s > 1 else boxes

    image = np.zeros((n, m, 3), dtype) if want_image else None
    z_out = np.full((n, m), np.inf, dtype) if want_geometry else None
    id_out = np.full((n, m), -1, np.int32) if want_geometry else None
    normal_out = np.zeros((n, m, 3), dtype) if "normal" in outputs else None

    step = max(1, TILE_SAMPLES // s)
    tiles = [(i, j) for i in range(0, n, step) for j in range(0, m, step)]
    scale = dynamic_range.dynamic_range_scale(settings, len(scene.lights))

    def render_tile(tile):
        """One tile, written into its own block of the outputs (tiles never overlap)."""
        with np.errstate(all="ignore"):  # NumPy's error state is per thread
            shade_tile(tile)

    def shade_tile(tile):
        i0, j0 = tile
        i1, j1 = min(i0 + step, n), min(j0 + step, m)
        z = ids = None
        if want_image:
            rows, cols = slice(i0 * s, i1 * s), slice(j0 * s, j1 * s)
            sx, sy = sample_rays[0][rows], sample_rays[1][cols]
            z, ids = nearest(sx, sy, spheres, boxes, rows.start, cols.start, numerics.hit)
            block = image[i0:i1, j0:j1]
            if s == 1:
                radiance(sx, sy, z, ids, scene, spheres, numerics, out=block)
            else:
                samples = radiance(sx, sy, z, ids, scene, spheres, numerics)
                block[...] = samples.reshape(i1 - i0, s, j1 - j0, s, 3).mean(axis=(1, 3))
                z = ids = None
            block *= dtype.type(scale)  # the dynamic-range scale, while the block is in cache
        if want_geometry:
            sx, sy = centre_rays[0][i0:i1], centre_rays[1][j0:j1]
            if z is None:
                z, ids = nearest(sx, sy, spheres, centre_boxes, i0, j0, numerics.hit)
            z_out[i0:i1, j0:j1], id_out[i0:i1, j0:j1] = z, ids
            if normal_out is not None:
                hit = ids >= 0
                rows_hit, cols_hit = hit_indices(hit)
                _, normals = numerics.surface(sx[rows_hit], sy[cols_hit], z[hit], *spheres.geometry(ids[hit]))
                normal_out[i0:i1, j0:j1][rows_hit, cols_hit] = np.stack(normals, axis=-1)

    show = sys.stderr.isatty() if progress is None else progress
    workers = _workers(len(tiles))
    pool = ThreadPoolExecutor(max_workers=workers) if workers > 1 else None
    try:
        done = pool.map(render_tile, tiles) if pool is not None else map(render_tile, tiles)
        for _ in tqdm(done, total=len(tiles), desc="render", unit="tile", delay=1.0, disable=not show,
                      file=sys.stderr):
            pass
    finally:  # on an error or Ctrl-C, the tiles not started are dropped
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    if want_image:
        image = post.apply_steps(image, settings.post)
        for start in range(0, n, step):  # in place, a tile's rows at a time: never a second image in memory
            image[start:start + step] = numerics.saturate(image[start:start + step])
    return RenderResult(
        image=post.flip(image) if want_image else None,
        z=post.flip(z_out) if "z" in outputs else None,
        sphere=post.flip(id_out) if "sphere" in outputs else None,
        normal=post.flip(normal_out) if normal_out is not None else None,
        dynamic_range_scale=scale,
    )


def cpu_count() -> int:
    """CPUs this process may run on (its affinity, where the system tells it)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _workers(tiles: int) -> int:
    """Threads for the tiles: one per CPU the process may use (NumPy releases the GIL in its loops).

    One tile (every image up to ``TILE_SAMPLES`` samples a side) is rendered on
    the calling thread: starting a pool costs more than such a render.
    """
    return max(1, min(cpu_count(), tiles))
