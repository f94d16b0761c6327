"""The drjit backend's render: the kernel's outputs evaluated in one pass (in chunks of rows where the samples
exceed :data:`reference.memory.CHUNK_SAMPLES`, :func:`reference.memory.chunk_rows`), then post steps and the
flip."""

from __future__ import annotations

import drjit as dr
import numpy as np

from .. import camera as camera_rays
from .. import dynamic_range, memory, post
from ..numerics import numerics_for
from ..result import OUTPUTS, RenderResult
from ..scene import Scene
from .device import device, types
from .kernel import image as image_channels
from .kernel import interleaved, trace


def render(scene: Scene, outputs=OUTPUTS, *, where: str | None = None, footprint_culling: bool = True,
           progress: bool | None = None) -> RenderResult:
    """Render ``scene`` with Dr.Jit: the same :class:`~reference.result.RenderResult` as the NumPy backend.

    Parameters
    ----------
    scene : Scene
    outputs : sequence of str
        Any of ``"image"``, ``"z"``, ``"sphere"``, ``"normal"``.
    where : str, optional
        ``"llvm"`` or ``"cuda"``; default :func:`reference.drjit_backend.device.device`. The
        result's ``backend`` names the one that ran (``"drjit llvm"``).
    footprint_culling, progress : optional
        The NumPy backend's options (:func:`reference.render`); the kernel culls by its own grids and
        shows no progress bar.
    """
    where = where or device()[0]
    T = types(scene.render.precision, where)
    moved = camera_rays.move_universe(scene)
    n, m = scene.camera.resolution
    s = scene.render.samples
    want_image, want_geometry = "image" in outputs, bool({"z", "sphere", "normal"} & set(outputs))
    scale = dynamic_range.dynamic_range_scale(scene.render, len(scene.lights))
    step = memory.chunk_rows(m, s)  # rows of pixels per kernel launch
    image = z = ids = normal = None
    for first in range(0, n, step):  # each chunk copied into the whole image: never two whole images in memory
        part = _evaluate(moved, T, want_image, want_geometry, (first, min(step, n - first)))
        if first == 0 and step >= n:
            image, z, ids, normal = part
            break
        if first == 0:
            image, z, ids, normal = (None if a is None else np.empty((n, *a.shape[1:]), a.dtype) for a in part)
        for whole, chunk in zip((image, z, ids, normal), part):
            if chunk is not None:
                whole[first:first + chunk.shape[0]] = chunk
    if want_image:
        # post steps and the final saturation on the host, as in the NumPy backend
        image = numerics_for(scene.render.numerics).saturate(post.apply_steps(image, scene.render.post))
    return RenderResult(
        image=post.flip(image) if image is not None else None,
        z=post.flip(z) if "z" in outputs else None,
        sphere=post.flip(ids) if "sphere" in outputs else None,
        normal=post.flip(normal) if "normal" in outputs else None,
        dynamic_range_scale=scale,
        backend=f"drjit {where}",
    )


def _evaluate(moved, T, want_image: bool, want_geometry: bool, rows: tuple[int, int]) -> tuple:
    """The outputs of the pixel rows ``rows = (first, count)`` of the camera-space scene ``moved``, as NumPy
    arrays ``(image, z, ids, normal)`` (``None`` where not wanted): every output in one kernel, the channels
    interleaved in it, so that NumPy's views of them need no copy."""
    n, m = rows[1], moved.camera.resolution[1]
    channels = geometry = None
    if want_image:
        channels, centre, _ = image_channels(moved, T, rows=rows)
        if moved.render.samples == 1:
            geometry = centre
    if want_geometry and geometry is None:
        _, *geometry = trace(moved, T, 1, rows=rows)
    image = interleaved(T, channels) if channels is not None else None
    if want_geometry:
        z, ids, normal = geometry
        ids = dr.select(ids == 0xFFFFFFFF, -1, T.Int(ids))
        normal = interleaved(T, normal)
    dr.eval(*(v for v in (image,) if v is not None), *((z, ids, normal) if want_geometry else ()))
    image = image.numpy().reshape(n, m, 3) if image is not None else None
    if not want_geometry:
        return image, None, None, None
    return image, z.numpy().reshape(n, m), ids.numpy().reshape(n, m), normal.numpy().reshape(n, m, 3)
