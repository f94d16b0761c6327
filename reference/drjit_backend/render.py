"""The drjit backend's render: the kernel's outputs evaluated in one pass, then post steps and the flip."""

from __future__ import annotations

import drjit as dr

from .. import camera as camera_rays
from .. import dynamic_range, post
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
    want_geometry = bool({"z", "sphere", "normal"} & set(outputs))
    channels = geometry = None
    scale = dynamic_range.dynamic_range_scale(scene.render, len(scene.lights))
    if "image" in outputs:
        channels, centre, scale = image_channels(moved, T)
        if scene.render.samples == 1:
            geometry = centre
    if want_geometry and geometry is None:
        _, *geometry = trace(moved, T, 1)
    # every output in one kernel, the channels interleaved in it, so that NumPy's views of them need no copy
    image = interleaved(T, channels) if channels is not None else None
    if want_geometry:
        z, ids, normal = geometry
        ids = dr.select(ids == 0xFFFFFFFF, -1, T.Int(ids))
        normal = interleaved(T, normal)
    dr.eval(*(v for v in (image,) if v is not None), *((z, ids, normal) if want_geometry else ()))
    if image is not None:
        image = image.numpy().reshape(n, m, 3)
        # post steps and the final saturation on the host, as in the NumPy backend
        image = numerics_for(scene.render.numerics).saturate(post.apply_steps(image, scene.render.post))
    if want_geometry:
        z, ids, normal = z.numpy().reshape(n, m), ids.numpy().reshape(n, m), normal.numpy().reshape(n, m, 3)
    return RenderResult(
        image=post.flip(image) if image is not None else None,
        z=post.flip(z) if "z" in outputs else None,
        sphere=post.flip(ids) if "sphere" in outputs else None,
        normal=post.flip(normal) if "normal" in outputs else None,
        dynamic_range_scale=scale,
        backend=f"drjit {where}",
    )
