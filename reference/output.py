"""Writing renders: PNG, EXR or NPZ, always whole or not at all.

Every write goes to a temporary file in the destination's directory that is
renamed into place only once complete, so an interrupted or failed write never
leaves a partial output file.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import SceneError
from .result import RenderResult
from .encoding import encode_8bit

#: Output suffixes and what they hold.
FORMATS = {
    ".png": "8-bit RGB, clipped to [0, 1] (optionally sRGB-encoded)",
    ".exr": "linear float32 RGB, unclipped",
    ".npz": "arrays image, z, sphere, normal (unclipped float), and backend: the backend that ran",
}


def check_writable(path: str | Path, *, folder: bool = False) -> Path:
    """``path`` as a file to write, or with ``folder=True`` a folder (created with its parents if missing).

    Called on every output path before any work, so a mistake in one ends
    with one line (:class:`SceneError`), not a lost run: a file's folder must
    exist and be writable, and the file must not be a folder (nor end in
    ``/``); a folder must not be a file, and its nearest existing parent must
    be a writable folder.
    """
    text, path = str(path), Path(path)
    if folder:
        if path.exists() and not path.is_dir():
            raise SceneError(text, "", "cannot write: not a folder")
        parent = path
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
    else:
        if text.endswith(("/", os.sep)) or path.is_dir():
            raise SceneError(text, "", "cannot write: is a folder, not a file")
        parent = path.parent
    if not parent.is_dir():
        raise SceneError(text, "", f"cannot write: folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise SceneError(text, "", f"cannot write: folder {str(parent)!r} is not writable")
    return path


def check_output_path(path: str | Path) -> Path:
    """A render's output path (:func:`check_writable`), or a :class:`SceneError` if its suffix is not in :data:`FORMATS`."""
    checked = check_writable(path)
    suffix = checked.suffix.lower()
    if suffix not in FORMATS:
        raise SceneError(str(path), "", f"output must end in {', '.join(FORMATS)}, got {suffix or 'no suffix'!r}")
    return checked


@contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside ``path``; rename it to ``path`` if the block succeeds."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent or ".")
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_png(path, image: np.ndarray, encoding: str = "linear") -> None:
    """``image`` (N, M, 3) as an 8-bit PNG: clipped, quantised (:func:`reference.encoding.encode_8bit`)."""
    from PIL import Image

    with atomic_path(path) as tmp:
        Image.fromarray(encode_8bit(image, encoding), mode="RGB").save(tmp, format="PNG")


def write_exr(path, image: np.ndarray) -> None:
    """``image`` (N, M, 3) as linear float32 RGB OpenEXR, unclipped."""
    import OpenEXR

    pixels = np.ascontiguousarray(image, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, {"RGB": pixels}) as exr:
            exr.write(str(tmp))


def write_npz(path, result: RenderResult) -> None:
    """The render's arrays (``image``, ``z``, ``sphere``, ``normal``) as a compressed NPZ, and ``backend``:
    which backend ran (:attr:`reference.result.RenderResult.backend`, a string array: ``"drjit llvm"``)."""
    arrays = {k: getattr(result, k) for k in ("image", "z", "sphere", "normal") if getattr(result, k) is not None}
    arrays["backend"] = np.array(result.backend)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez_compressed(handle, **arrays)


def write_render(path, result: RenderResult, encoding: str = "linear") -> None:
    """Write ``result`` in the format its suffix names (see :data:`FORMATS`)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        write_png(path, result.image, encoding)
    elif suffix == ".exr":
        write_exr(path, result.image)
    else:
        write_npz(path, result)


def save(result: RenderResult, path, encoding: str = "linear") -> None:
    """Write a render's ``result`` to ``path``, in the format its suffix names (PNG, EXR or NPZ; :data:`FORMATS`).

    The path is checked first (:func:`check_output_path`), and the file is written whole or not at all.
    ``encoding`` (``"linear"`` or ``"srgb"``) applies to PNG.
    """
    write_render(check_output_path(path), result, encoding)


def outputs_for(path) -> tuple[str, ...]:
    """The render outputs a file of this suffix holds: only those are computed."""
    return ("image", "z", "sphere", "normal") if Path(path).suffix.lower() == ".npz" else ("image",)
