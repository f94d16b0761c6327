"""Fitting scene fields to a target image by gradient descent through the drjit backend.

``raycast fit TARGET --scene START.toml [--set FIELD=VALUE]... --free FIELD... [--steps N] [--out FIT.toml]
[--report DIR]``

The loss is the mean squared difference between the render and the target
over every pixel and channel (for a PNG target, the render clipped to
``[0, 1]`` as a PNG stores it); its gradient comes from
:func:`reference.gradient`, the steps from Dr.Jit's Adam
(``drjit.opt.Adam``) with a learning rate decaying geometrically from
:data:`LEARNING_RATE` to a hundredth of it. After each step the fields are
put back into the scene file's ranges (colours and weights ``>= 0``, a
radius ``> 0``) and the scene is validated as a file is (directions
normalised). Dr.Jit is imported only when a fit runs.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reference.errors import SceneError
from reference.output import atomic_path
from reference.scene import Scene
from reference.scenefile import apply_override, load_scene, scene_from_dict, scene_to_dict
from validation.records import check_writable, write_text

#: Adam's first learning rate (the fields' units per step); it decays to a hundredth over the steps.
LEARNING_RATE = 0.02
STEPS = 200
#: Fields that must stay > 0 (others that are numbers >= 0 are clamped at 0; positions, centres
#: and directions are free).
_POSITIVE = ("radius",)
_FREE_SIGN = ("center", "position", "direction")


@dataclass(frozen=True)
class Fit:
    """What :func:`fit` returns: the fitted scene, the loss before each step and at the end, the field values."""

    scene: Scene
    losses: tuple[float, ...]
    start: dict
    values: dict


def read_target(path: str | Path, encoding: str = "linear") -> np.ndarray:
    """A target image ``(N, M, 3)`` in output orientation, as ``raycast render`` writes it.

    ``.exr``: linear RGB; ``.npz``: its ``image`` array; ``.png``: 8-bit
    values over 255, decoded from sRGB with colour-science if ``encoding = "srgb"``.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError(str(path), "", "no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".exr":
            import OpenEXR

            with OpenEXR.File(str(path)) as exr:
                image = np.asarray(exr.channels()["RGB"].pixels, np.float64)
        elif suffix == ".npz":
            with np.load(path) as arrays:
                if "image" not in arrays.files:
                    raise SceneError(str(path), "", "has no 'image' array")
                image = np.asarray(arrays["image"], np.float64)
        elif suffix == ".png":
            from PIL import Image

            image = np.asarray(Image.open(path).convert("RGB"), np.float64) / 255
            if encoding == "srgb":
                import colour

                image = colour.cctf_decoding(image, function="sRGB")
        else:
            raise SceneError(str(path), "", f"target must end in .exr, .npz or .png, got {suffix or 'no suffix'!r}")
    except SceneError:
        raise
    except Exception as error:  # a damaged file: one line, no traceback
        raise SceneError(str(path), "", f"cannot read the image: {error}") from None
    if image.ndim != 3 or image.shape[2] != 3:
        raise SceneError(str(path), "", f"must be an RGB image, got an array of shape {image.shape}")
    return image


def with_values(scene: Scene, values: dict) -> Scene:
    """``scene`` with each dotted field set to its value (a float or 3 numbers), validated as a file is."""
    data = scene_to_dict(scene)
    for field, value in values.items():
        text = ("[" + ", ".join(repr(float(v)) for v in value) + "]") if np.ndim(value) else repr(float(value))
        data = apply_override(data, f"{field}={text}", scene.source)
    return scene_from_dict(data, scene.source)


def _in_range(field: str, value: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The value put back into the scene file's range for its field."""
    name = field.rsplit(".", 1)[1]
    if name in _FREE_SIGN:
        return value
    if name in _POSITIVE:
        return np.maximum(value, 1e-6 * np.abs(start))
    return np.maximum(value, 0)


def fit(scene: Scene, target: np.ndarray, fields, *, steps: int = STEPS, learning_rate: float = LEARNING_RATE,
        clip: bool = False, progress: bool | None = None) -> Fit:
    """Recover ``fields`` of ``scene`` from ``target`` by gradient descent (Adam) on the mean squared error.

    Parameters
    ----------
    scene : Scene
        The start; its other fields stay as they are.
    target : ndarray, shape (N, M, 3)
        In output orientation, the scene's resolution.
    fields : sequence of str
        Dotted fields, as :func:`reference.gradient` takes them.
    steps : int
        Adam steps.
    clip : bool
        Compare the render clipped to ``[0, 1]`` (a PNG target).
    """
    from reference import gradient
    from reference.drjit_backend.device import types  # first: it chooses the libLLVM Dr.Jit loads
    from reference.drjit_backend.gradients import field_value

    import drjit as dr
    from drjit.opt import Adam

    n, m = scene.camera.resolution
    if target.shape != (n, m, 3):
        raise SceneError("target", "", f"is {target.shape[0]} x {target.shape[1]} pixels, the scene renders {n} x {m}")
    fields = [f.strip() for f in fields]
    start = {f: np.array(field_value(scene, f), np.float64) for f in fields}
    T = types(scene.render.precision)
    goal = T.Tensor(target.astype(scene.render.precision))

    def loss(image):
        image = dr.clip(image, 0, 1) if clip else image
        return dr.mean(dr.square(image - goal), axis=None).array

    optimizer = Adam(lr=learning_rate)
    for f, value in start.items():
        optimizer[f] = T.Float(np.atleast_1d(value))
    losses = []
    show = sys.stderr.isatty() if progress is None else progress
    current = scene
    with tqdm(total=steps, desc="fit", unit="step", disable=not show, file=sys.stderr) as bar:
        for step in range(steps + 1):
            values = {f: _in_range(f, optimizer[f].numpy().astype(np.float64), start[f]) for f in fields}
            values = {f: v if start[f].ndim else v[0] for f, v in values.items()}
            current = with_values(scene, values)
            value, grads = gradient(current, loss, fields)
            losses.append(value)
            if step == steps:
                break
            for f in fields:
                dr.set_grad(optimizer[f], T.Float(np.atleast_1d(grads[f])))
            optimizer.set_learning_rate(learning_rate * 0.01 ** (step / max(1, steps - 1)))
            optimizer.step()
            bar.set_postfix(loss=f"{value:.3g}")
            bar.update()
    final = {f: np.array(field_value(current, f), np.float64) for f in fields}
    return Fit(current, tuple(losses), start, final)


def write_scene(path: str | Path, scene: Scene, comment: str = "") -> None:
    """``scene`` as a complete scene file (every field written out; ``raycast render`` loads it)."""
    import tomli_w

    header = "".join(f"# {line}\n" for line in comment.splitlines())
    write_text(path, header + tomli_w.dumps(scene_to_dict(scene)))


def plot_losses(path: str | Path, losses) -> None:
    """The loss against the step, log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(5, 3.2))
    axis.semilogy(np.maximum(np.asarray(losses), 1e-300))
    axis.set_xlabel("Adam step")
    axis.set_ylabel("mean squared error")
    axis.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=120, format="png")
    plt.close(figure)


def main(args) -> int:
    """``raycast fit TARGET --scene START.toml --free FIELD... [--steps N] [--out FIT.toml] [--report DIR]``."""
    if args.steps < 1:
        raise SceneError("--steps", "", f"must be >= 1, got {args.steps}")
    out = check_writable(args.out)
    if out.suffix.lower() != ".toml":
        raise SceneError(str(out), "", "the fitted scene must end in .toml")
    report = check_writable(args.report, folder=True) if args.report else None
    scene = load_scene(args.scene, args.set)
    target = read_target(args.target, args.encode)
    result = fit(scene, target, args.free, steps=args.steps, clip=Path(args.target).suffix.lower() == ".png")
    lines = [f"raycast fit {args.target} from {args.scene}: loss {result.losses[0]:.4g} -> {result.losses[-1]:.4g} "
             f"in {args.steps} steps"]
    for f in result.values:
        lines.append(f"{f}: {np.array2string(result.start[f], precision=6)} -> "
                     f"{np.array2string(result.values[f], precision=6)}")
    write_scene(out, result.scene, "\n".join(lines))
    if report is not None:
        report.mkdir(parents=True, exist_ok=True)
        plot_losses(report / "loss.png", result.losses)
    print("\n".join(lines))
    return 0
