"""The peak memory of a render, estimated before any work, and the memory there is to hold it.

A render that cannot fit ends before it starts, in one line (:func:`check_memory`), instead of a
``MemoryError`` traceback or a process the system kills part-way. The estimate adds what a render
holds at once: the interpreter and its libraries, the outputs it returns, the working set of the
backend (the NumPy backend's tiles, one per thread; the drjit backend's samples in flight, one chunk of
:data:`CHUNK_SAMPLES` at most, and that chunk's outputs twice where the image is rendered in chunks), one image
more per post step (:mod:`reference.post` works in place beside one copy), and the copy the writer
of the output format makes (8-bit RGB for PNG, float32 for EXR; NPZ is written in pieces).

The constants were measured with ``ru_maxrss`` on Linux (``docs/examples/example.toml``, float64):
NumPy's interpreter with the backend imported holds 45 MiB; Dr.Jit's, with its LLVM back end, 150 MiB: 110
MiB measured at 8^2 with an empty kernel cache (LLVM then compiles the kernel in the process; 87 MiB with a filled
one), and Fig 1's PNG at 1024^2, 2x2 samples, peaked at 193 MiB warm, 217 cold and once 233 while other processes
loaded the machine, which a 130 MiB base missed by 0.3 %. Its kernel 24 bytes per float64 sample (three values per sample: the radiance before the pixel's
mean) at 512^2 with 2x2 and 4x4 samples.
"""

from __future__ import annotations

import resource

import numpy as np

from .errors import SceneError

MIB = 2**20
#: The interpreter, NumPy and the project's modules, before a render (NumPy backend).
BASE_NUMPY = 45 * MIB
#: The same with Dr.Jit and its LLVM back end loaded (drjit backend).
BASE_DRJIT = 150 * MIB
#: The NumPy backend's working set per thread: a tile's samples times the arrays its hit and shading hold.
TILE_ARRAYS = 48
#: The drjit backend's bytes per sample in flight, in units of the precision's item size.
DRJIT_VALUES_PER_SAMPLE = 3
#: The samples one drjit kernel launch renders at most: a larger image is rendered in chunks of whole pixel rows
#: (:func:`chunk_rows`), each the same kernel (its first row an opaque value), by
#: :func:`reference.drjit_backend.render.render`. Every value of a launch lives in memory at once (the samples'
#: radiance before their mean: 12 bytes a sample in float32), so a chunk bounds the peak; at 1448^2 with
#: ``samples = 8`` (134 million samples) a single launch took 3.4 GB and then died with SIGSEGV. With chunks of
#: 2^22 samples Fig 1's NPZ at 4096^2 peaked at 1.005 GiB, with 2^21 at 0.86 GiB (the 1 GiB target). Here, not in
#: the backend, so that the estimate reads it without loading Dr.Jit.
CHUNK_SAMPLES = 1 << 21
#: Output format -> bytes per pixel of the copy its writer makes, and whether that copy is of the image's dtype.
WRITER_BYTES = {".png": 3 * 2, ".exr": 3 * 4 * 2, ".npz": 0, "": 0}


def output_bytes(n: int, m: int, itemsize: int, outputs) -> int:
    """Bytes of the arrays a render returns: ``image`` and ``normal`` (3 values a pixel), ``z``, ``sphere`` (int32).

    >>> output_bytes(2, 2, 8, ("image", "z", "sphere", "normal"))
    240
    """
    per_pixel = {"image": 3 * itemsize, "z": itemsize, "sphere": 4, "normal": 3 * itemsize}
    return n * m * sum(per_pixel[name] for name in set(outputs))


def chunk_rows(m: int, samples: int) -> int:
    """The pixel rows of one drjit kernel launch on an image ``m`` pixels wide at ``samples^2`` samples a pixel:
    as many as :data:`CHUNK_SAMPLES` holds, at least one.

    >>> chunk_rows(1024, 1), chunk_rows(4096, 2), chunk_rows(2**20, 4)
    (2048, 128, 1)
    """
    return max(1, CHUNK_SAMPLES // (m * samples * samples))


def drjit_samples_in_flight(scene) -> int:
    """The samples the drjit backend evaluates at once: those of one chunk of :func:`chunk_rows` rows (the
    whole image where it has fewer rows).

    >>> from reference import Scene, Camera, RenderSettings
    >>> drjit_samples_in_flight(Scene(camera=Camera(resolution=(4096, 4096)), render=RenderSettings(samples=2)))
    2097152
    """
    n, m = scene.camera.resolution
    s = scene.render.samples
    return min(n, chunk_rows(m, s)) * m * s * s


def peak_bytes(scene, outputs=("image",), suffix: str = "", backend: str | None = None,
               threads: int | None = None) -> int:
    """The estimated peak memory, in bytes, of rendering ``scene`` to ``outputs`` and writing a ``suffix`` file.

    Parameters
    ----------
    scene : Scene
        Its resolution, samples, precision and post steps are what count.
    outputs : sequence of str
        The arrays the render returns (:data:`reference.result.OUTPUTS`).
    suffix : str
        The output file's format (``".png"``, ``".exr"``, ``".npz"``), or ``""`` where nothing is written.
    backend : str, optional
        ``"numpy"`` or ``"drjit"`` (default: the scene's ``render.backend``).
    threads : int, optional
        The NumPy backend's threads (default: the CPUs this process may use).

    Returns
    -------
    int
        Bytes; an estimate from the constants of this module, within about 20 % of the measured peak.

    Examples
    --------
    >>> from reference import Scene, Camera, RenderSettings
    >>> scene = Scene(camera=Camera(resolution=(4096, 4096)), render=RenderSettings(samples=1))
    >>> round(peak_bytes(scene, ("image",), ".png", "numpy", threads=2) / 2**20)
    537
    """
    n, m = scene.camera.resolution
    settings = scene.render
    itemsize = np.dtype(settings.precision).itemsize
    backend = backend or settings.backend
    image = n * m * 3 * itemsize
    total = output_bytes(n, m, itemsize, outputs)
    if "image" in outputs:
        total += image * len(settings.post)
    writer = WRITER_BYTES.get(suffix.lower(), 0)
    total += n * m * writer
    if backend == "drjit":
        total += BASE_DRJIT + drjit_samples_in_flight(scene) * DRJIT_VALUES_PER_SAMPLE * itemsize
        rows = chunk_rows(m, settings.samples)
        if rows < n:  # in chunks: each chunk's outputs, as Dr.Jit's arrays and NumPy's, beside the whole image's
            total += 2 * output_bytes(rows, m, itemsize, outputs)
    else:
        from .numpy_backend.loop import TILE_SAMPLES, cpu_count

        s = settings.samples
        step = max(1, TILE_SAMPLES // s)
        tile = min(n, step) * s * min(m, step) * s
        total += BASE_NUMPY + (threads or cpu_count()) * tile * TILE_ARRAYS * itemsize
    return int(total)


def available_bytes() -> tuple[int | None, str]:
    """The memory this process may still take, and where the limit comes from; ``(None, "")`` where none is known.

    The smallest of the system's available memory (``MemAvailable``), the
    control group's limit less its use (cgroup v2 ``memory.max``), and the
    address-space limit (``ulimit -v``) less the process's size now.
    """
    limits = []
    meminfo = _read("/proc/meminfo")
    for line in meminfo.splitlines():
        if line.startswith("MemAvailable:"):
            limits.append((int(line.split()[1]) * 1024, "the memory available"))
    cgroup = _read("/proc/self/cgroup").strip().rpartition(":")[2]
    if cgroup:
        folder = f"/sys/fs/cgroup{cgroup.rstrip('/')}"
        high, used = _read(f"{folder}/memory.max").strip(), _read(f"{folder}/memory.current").strip()
        if high.isdigit() and used.isdigit():
            limits.append((int(high) - int(used), "the control group's memory limit"))
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        size = _vm_size()
        limits.append((soft - size, "the address-space limit (ulimit -v)"))
    if not limits:
        return None, ""
    return min(limits)


def _vm_size() -> int:
    for line in _read("/proc/self/status").splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    return 0


def _read(path: str) -> str:
    try:
        with open(path, encoding="ascii", errors="replace") as handle:
            return handle.read()
    except OSError:
        return ""


def gib(size: int) -> str:
    """``size`` bytes in words: ``1.5 GiB``, ``300 MiB``.

    >>> gib(3 * 2**29), gib(300 * 2**20)
    ('1.5 GiB', '300 MiB')
    """
    return f"{size / 2**30:.3g} GiB" if size >= 2**30 else f"{size / 2**20:.3g} MiB"


def check_memory(scene, outputs=("image",), suffix: str = "", limit: int | None = None,
                 backend: str | None = None) -> int:
    """The estimate of :func:`peak_bytes`, or a :class:`SceneError` where it passes ``limit`` or the memory available.

    ``limit`` is ``--max-memory`` (bytes); without it the limit is :func:`available_bytes`.
    """
    need = peak_bytes(scene, outputs, suffix, backend)
    if limit is not None:
        have, where = limit, "--max-memory"
    else:
        have, where = available_bytes()
        if have is None:
            return need
    if need > have:
        n, m = scene.camera.resolution
        raise SceneError(scene.source, "", f"a render of {n} x {m} pixels at {scene.render.samples}^2 samples needs "
                         f"about {gib(need)}, more than {gib(max(have, 0))} ({where}); lower camera.resolution or "
                         "render.samples, or raise --max-memory")
    return need
