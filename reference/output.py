"""Writing renders: PNG, EXR or NPZ, always whole or not at all.

Every write goes to a temporary file in the destination's folder that is
renamed into place only once complete, so an interrupted or failed write never
leaves a partial output file, and a failed one keeps the old file. An output
that is a symbolic link is written through: the link stays, its target gets the
new file. An existing file keeps its permission bits. A write that fails (a full
disk, an immutable file) is one :class:`SceneError` line, and a command's inputs
are never overwritten (:func:`protected`).
"""

from __future__ import annotations

import os
import stat
import tempfile
from contextlib import contextmanager
from contextvars import ContextVar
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
#: The longest file name, in bytes, where the file system does not say (ext4, XFS, tmpfs, APFS: 255).
NAME_MAX = 255
#: The random part of a temporary file's name (:func:`tempfile.mkstemp`).
_RANDOM_CHARS = 8
#: The files (device, inode) of the running command's inputs, which no write may replace (:func:`protected`).
_INPUTS: ContextVar[frozenset] = ContextVar("inputs", default=frozenset())


def _identity(path) -> tuple[int, int] | None:
    """The file ``path`` is (device, inode), following links; ``None`` where there is none."""
    try:
        found = os.stat(path)
    except (OSError, ValueError):
        return None
    return (found.st_dev, found.st_ino) if stat.S_ISREG(found.st_mode) else None


def same_file(a, b) -> bool:
    """Whether ``a`` and ``b`` are one existing file, after links (symbolic or hard) are followed."""
    first = _identity(a)
    return first is not None and first == _identity(b)


def check_not_input(outputs: dict, inputs: dict) -> None:
    """A :class:`SceneError` if an output path is one of the inputs (the same file after resolving links).

    Parameters
    ----------
    outputs, inputs : dict
        What a message calls each path (``--json``, ``SCENE``) -> the path.
    """
    for out_name, out in outputs.items():
        for in_name, given in inputs.items():
            if out is not None and given is not None and same_file(out, given):
                raise SceneError(f"{out_name} {out}", "", f"is the input {in_name} ({given}): an output never "
                                 "overwrites an input; choose another name")


@contextmanager
def protected(inputs):
    """Within the block, :func:`atomic_path` refuses to replace any of the files ``inputs``.

    A command's file outputs are checked against its inputs before any work
    (:func:`check_not_input`); this guards what it writes into a folder
    (``--report DIR``), whose file names only the command knows.
    """
    found = {_identity(path) for path in inputs} - {None}
    token = _INPUTS.set(_INPUTS.get() | found)
    try:
        yield
    finally:
        _INPUTS.reset(token)


def _name_max(folder) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return NAME_MAX


def _problem(error: OSError) -> str:
    """An ``OSError`` as a message's words: ``no space left on device``."""
    text = os.strerror(error.errno) if error.errno else (error.strerror or str(error))
    return text[:1].lower() + text[1:]


def _kind(path: Path) -> str:
    """``"folder"``, ``"file"``, ``"missing"`` or ``"other"`` for ``path`` (links followed)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "missing"
    except NotADirectoryError:
        return "below a file"
    return "folder" if stat.S_ISDIR(mode) else "file" if stat.S_ISREG(mode) else "other"


def check_writable(path: str | Path, *, folder: bool = False) -> Path:
    """``path`` as a file to write, or with ``folder=True`` a folder (created with its parents if missing).

    Called on every output path before any work, so a mistake in one ends
    with one line (:class:`SceneError`), not a lost run: a file's folder must
    exist and be writable, the file must not be a folder (nor end in ``/``),
    and no name in the path may pass the file system's limit (255 bytes); a
    folder must not be a file, and its nearest existing parent must be a
    writable folder. A symbolic link is checked as its target, which is what
    is written.
    """
    text = str(path)
    if not text:
        raise SceneError('""', "", "cannot write: an empty name names no file")
    path = Path(path)
    try:
        return _check_writable(text, path, folder)
    except OSError as error:  # a path the system cannot even look up: too long, a loop of links, no permission
        raise SceneError(text, "", f"cannot write: {_problem(error)}") from None


def _check_writable(text: str, path: Path, folder: bool) -> Path:
    for name in path.parts:
        size = len(os.fsencode(name))
        if size > NAME_MAX:
            raise SceneError(text, "", f"cannot write: a name of {size} bytes, longer than the {NAME_MAX} a file "
                             "name may be")
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    kind = _kind(target)
    if folder and kind in ("file", "other"):
        raise SceneError(text, "", "cannot write: not a folder")
    if not folder and (text.endswith(("/", os.sep)) or kind == "folder"):
        raise SceneError(text, "", "cannot write: is a folder, not a file")
    if not folder and kind == "other":
        raise SceneError(text, "", "cannot write: not a regular file (a device or a pipe)")
    first = target if folder else target.parent
    parent = first
    while _kind(parent) in ("missing", "below a file") and parent != parent.parent:
        parent = parent.parent
    if _kind(parent) != "folder":
        raise SceneError(text, "", f"cannot write: {str(parent)!r} is a file, not a folder")
    if not folder and parent != first:
        raise SceneError(text, "", f"cannot write: folder {str(first)!r} does not exist")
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


def temporary_name(name: str, limit: int = NAME_MAX) -> tuple[str, str]:
    """The prefix and suffix of the temporary file beside ``name``: ``.NAME.`` and ``.png``, cut to fit ``limit``.

    With the random part, the whole name is at most ``limit`` bytes, so any
    name that fits the file system has a temporary name that fits too.

    Examples
    --------
    >>> temporary_name("out.png")
    ('.out.', '.png')
    >>> prefix, suffix = temporary_name("x" * 251 + ".png")
    >>> len(prefix) + 8 + len(suffix)
    255
    """
    path = Path(name)
    suffix = path.suffix if len(os.fsencode(path.suffix)) <= 16 else ""
    stem = name[: len(name) - len(suffix)] if suffix else name
    room = limit - _RANDOM_CHARS - len(os.fsencode(suffix)) - 2
    return f".{os.fsdecode(os.fsencode(stem)[:room])}.", suffix


@contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path beside ``path``; rename it to ``path`` if the block succeeds.

    A link is written through (its target is replaced, the link stays); an
    existing file keeps its permission bits, a new one gets those the umask
    allows. An ``OSError`` of the block or the rename is a :class:`SceneError`
    naming ``path``; the old file, if any, is kept, and so is any of the
    command's inputs (:func:`protected`). The temporary file is removed on any
    exception, ``KeyboardInterrupt`` and the termination signals the command
    line turns into exceptions included.
    """
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    if _identity(target) is not None and _identity(target) in _INPUTS.get():
        raise SceneError(str(path), "", "is an input of this command: an output never overwrites an input")
    existed = target.exists()
    tmp = None
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode) if existed else 0o666 & ~_umask()
        prefix, suffix = temporary_name(target.name, _name_max(target.parent or "."))
        fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=target.parent or ".")
        os.close(fd)
        yield Path(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, target)
        tmp = None
    except OSError as error:
        kept = "the old file is kept" if existed else "nothing written"
        raise SceneError(str(path), "", f"cannot write: {_problem(error)} ({kept})") from None
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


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
            try:
                exr.write(str(tmp))
            except RuntimeError as error:  # OpenEXR's words for an OSError: 'Failed to write ... No space left'
                raise OSError(None, str(error).rstrip(".").rsplit(". ", 1)[-1]) from None


def write_npz(path, result: RenderResult) -> None:
    """The render's arrays (``image``, ``z``, ``sphere``, ``normal``) as a compressed NPZ, and ``backend``:
    which backend ran (:attr:`reference.result.RenderResult.backend`, a string array: ``"drjit llvm"``)."""
    arrays = {k: getattr(result, k) for k in ("image", "z", "sphere", "normal") if getattr(result, k) is not None}
    arrays["backend"] = np.array(result.backend)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez_compressed(handle, **arrays)


def write_npz_parts(path, parts) -> None:
    """``parts``, an iterable of ``(name, array)``, as the compressed NPZ :func:`numpy.savez_compressed` writes,
    whole or not at all.

    Each array is written before the next is asked for, so a caller that makes
    them one at a time holds one at a time (``raycast render`` with the drjit
    backend, whose kernel's outputs all stay resident, renders an NPZ so).
    """
    import zipfile

    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, mode="w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as archive:
            for name, array in parts:
                with archive.open(f"{name}.npy", mode="w", force_zip64=True) as entry:
                    np.lib.format.write_array(entry, np.asanyarray(array), allow_pickle=False)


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
