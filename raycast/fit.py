"""Fitting scene fields to a target image by gradient descent through the drjit backend.

``raycast fit TARGET --scene START.toml [--set FIELD=VALUE]... --free FIELD... [--steps N] [--lr LR]
[--out FIT.toml] [--report DIR]``

The loss is the mean squared difference between the render and the target
over every pixel and channel (for a PNG target, the render clipped to
``[0, 1]`` as a PNG stores it); its gradient comes from
:func:`reference.gradient`, the steps from Dr.Jit's Adam
(``drjit.opt.Adam``) with the learning rate of :func:`schedule`: from
``--lr`` (default :data:`LEARNING_RATE`) at the first step, decaying
geometrically to a hundredth of it at the last. After each step the fields
are put back into the scene file's ranges (colours and weights ``>= 0``, a
radius ``> 0``) and the scene is validated as a file is (directions
normalised). A free field is a scene field (``spheres[0].center``) or one
component of a list (``spheres[0].center[0]``): the other components stay
as they are. Dr.Jit is imported only when a fit runs.

A fit ends before its first step, in one line, where it cannot work: a
target with NaN or infinite values, or a free field on which the image does
not depend at the start (its gradient is exactly 0: a light of intensity 0,
a scene with no sphere the light reaches, ``camera.specular_exponent`` with
no specular sphere); exit code 2. A fit whose loss ends above where it
started ends in one line, exit code 1, and writes nothing. Otherwise it
prints what the loss did (start, end, its lowest and when) and, per field,
where it went, how far it moved over the last tenth of the steps (how still
it ended) and the loss's gradient there (:meth:`Fit.report`).

The gradient of a geometric field (a centre, a radius, a light's direction
or position, the camera's position or angles) includes the motion of silhouettes and shadow edges
(:func:`reference.gradient`), so a fit of the geometry converges where the
image has occlusion and shadows.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from raycast.targets import read_target
from reference.errors import SceneError, printable
from reference.output import atomic_path
from reference.scene import Scene
from reference.scenefile import apply_override, load_scene, scene_from_dict, scene_to_dict
from validation.records import check_writable, write_text

#: Adam's first learning rate (the fields' units per step); it decays to a hundredth over the steps.
LEARNING_RATE = 0.02
#: The learning rate of the last step, as a share of the first.
FINAL_SHARE = 0.01
STEPS = 200

#: Fields that must stay > 0 (others that are numbers >= 0 are clamped at 0; positions, centres
#: and directions are free).
_POSITIVE = ("radius",)
_FREE_SIGN = ("center", "position", "direction", "yaw", "pitch", "roll")


@dataclass(frozen=True)
class Fit:
    """What :func:`fit` returns: the fitted scene, the loss before each step and at the end, the field values
    at the start and the end, each field's move over the last tenth of the steps (how far from still it
    ended), the loss's gradient with respect to it at the end, and the free fields' values at each step."""

    scene: Scene
    losses: tuple[float, ...]
    start: dict
    values: dict
    last_moves: dict
    final_gradient: dict
    history: tuple = ()

    def report(self) -> list[str]:
        """The lines ``raycast fit`` prints: what the loss did, and per field where it went and how still it ended.

        >>> Fit(None, (1.0, 0.5, 0.25), {"spheres[0].radius": 1.0}, {"spheres[0].radius": 0.75},
        ...     {"spheres[0].radius": 0.001}, {"spheres[0].radius": 0.01}).report()[0]
        'loss 1 -> 0.25 (x 0.25) in 2 steps, lowest 0.25 at step 2'
        """
        losses = np.asarray(self.losses)
        lowest = int(np.argmin(losses))
        lines = [f"loss {losses[0]:.4g} -> {losses[-1]:.4g} (x {losses[-1] / losses[0]:.3g}) in {len(losses) - 1} "
                 f"steps, lowest {losses[lowest]:.4g} at step {lowest}" if losses[0] > 0 else
                 f"loss {losses[0]:.4g} -> {losses[-1]:.4g} in {len(losses) - 1} steps"]
        for f in self.values:
            lines.append(f"{f}: {np.array2string(np.asarray(self.start[f]), precision=6)} -> "
                         f"{np.array2string(np.asarray(self.values[f]), precision=6)}; moved "
                         f"{np.linalg.norm(np.asarray(self.values[f]) - np.asarray(self.start[f])):.4g} in all and "
                         f"{self.last_moves[f]:.2g} over the last tenth of the steps; gradient at the end "
                         f"{np.array2string(np.asarray(self.final_gradient[f]), precision=3)}")
        return lines




def schedule(step: int, steps: int, first: float = LEARNING_RATE) -> float:
    """Adam's learning rate at ``step`` (0-based) of ``steps``: ``first 0.01^(step/(steps-1))``, as ``--help`` states it.

    >>> schedule(0, 200, 0.5), schedule(199, 200, 0.5)
    (0.5, 0.005)
    """
    return first * FINAL_SHARE ** (step / max(1, steps - 1))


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


class _Free:
    """The free fields of a fit: each a scene field or one component of it, and the scene fields they belong to."""

    def __init__(self, scene: Scene, fields, field_value, split_field):
        self.names = [f.strip() for f in fields]
        self.parts = [split_field(f) for f in self.names]
        self.bases = list(dict.fromkeys(base for base, _ in self.parts))
        self.start_values = {base: np.array(field_value(scene, base), np.float64) for base in self.bases}
        seen = set()
        for name, (base, k) in zip(self.names, self.parts):
            value = self.start_values[base]
            if k is not None and value.ndim == 0:
                raise SceneError(scene.source, name, f"{base} is a number, not a list: free it as {base}")
            if k is not None and k >= value.size:
                raise SceneError(scene.source, name, f"{base} has {value.size} components, 0-{value.size - 1}")
            parts = set(range(value.size)) if k is None else {k}
            if {(base, j) for j in parts} & seen:
                raise SceneError(scene.source, name, f"{base} is freed more than once")
            seen |= {(base, j) for j in parts}

    def start(self) -> dict:
        """Each free field's value at the start (an array, or a float)."""
        return self.pick(self.start_values)

    def pick(self, values: dict) -> dict:
        """Each free field's part of the scene fields' ``values`` (values or gradients)."""
        return {name: np.asarray(values[base], np.float64) if k is None else float(np.asarray(values[base])[k])
                for name, (base, k) in zip(self.names, self.parts)}

    def scene_values(self, free: dict) -> dict:
        """The scene fields' values with the free components set (others as at the start)."""
        out = {base: value.copy() for base, value in self.start_values.items()}
        for name, (base, k) in zip(self.names, self.parts):
            if k is None:
                out[base] = np.asarray(free[name], np.float64).reshape(out[base].shape)
            else:
                out[base][k] = free[name]
        return out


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
        Dotted fields, as :func:`reference.gradient` takes them,
        or one component of one (``spheres[0].center[0]``).
    steps : int
        Adam steps.
    learning_rate : float
        The first step's learning rate; the schedule is :func:`schedule`.
    clip : bool
        Compare the render clipped to ``[0, 1]`` (a PNG target).
    progress : bool, optional
        Show a progress bar with the loss on stderr (default: where stderr is a terminal).

    Raises
    ------
    SceneError
        A field is unknown or not differentiable, the target's size is not the
        scene's, or a free field does not affect the image at the start.
    """
    from reference import gradient
    from reference.drjit_backend.device import types  # first: it chooses the libLLVM Dr.Jit loads
    from reference.drjit_backend.gradients import field_value, split_field

    import drjit as dr
    from drjit.opt import Adam

    n, m = scene.camera.resolution
    if target.shape != (n, m, 3):
        raise SceneError("target", "", f"is {target.shape[0]} x {target.shape[1]} pixels, the scene renders {n} x {m}")
    if not (math.isfinite(learning_rate) and learning_rate > 0):
        raise SceneError("--lr", "", f"must be a finite number > 0, got {learning_rate:g}")
    free = _Free(scene, fields, field_value, split_field)
    start = free.start()
    T = types(scene.render.precision)
    goal = T.Tensor(target.astype(scene.render.precision))

    def loss(image):
        image = dr.clip(image, 0, 1) if clip else image
        return dr.mean(dr.square(image - goal), axis=None).array

    optimizer = Adam(lr=learning_rate)
    for f, value in start.items():
        optimizer[f] = T.Float(np.atleast_1d(value))
    _check_affects(gradient, scene, free, T)
    losses, history = [], []
    show = sys.stderr.isatty() if progress is None else progress
    current = scene
    with tqdm(total=steps, desc="fit", unit="step", disable=not show, file=sys.stderr) as bar:
        for step in range(steps + 1):
            values = {f: _in_range(base, optimizer[f].numpy().astype(np.float64), np.atleast_1d(start[f]))
                      for f, (base, _) in zip(free.names, free.parts)}
            values = {f: v if np.ndim(start[f]) else v[0] for f, v in values.items()}
            current = with_values(scene, free.scene_values(values))
            value, grads = gradient(current, loss, free.bases)
            grads = free.pick(grads)
            losses.append(value)
            history.append(free.pick({base: field_value(current, base) for base in free.bases}))
            bar.set_postfix(loss=f"{value:.4g}")
            if step == steps:
                break
            for f in free.names:
                dr.set_grad(optimizer[f], T.Float(np.atleast_1d(grads[f])))
            optimizer.set_learning_rate(schedule(step, steps, learning_rate))
            optimizer.step()
            bar.update()
    final = history[-1]
    back = history[-1 - max(1, steps // 10)]
    moves = {f: float(np.linalg.norm(np.asarray(final[f]) - np.asarray(back[f]))) for f in final}
    return Fit(current, tuple(losses), start, final, moves, grads, tuple(history))


def _check_affects(gradient, scene: Scene, free: _Free, T) -> None:
    """A :class:`SceneError` naming the first free field on which the image does not depend at the start.

    The test is the gradient of a fixed random weighting of the image's
    values (not of the loss, which is flat where the start is the target):
    exactly 0 for a field the image does not depend on, almost never
    otherwise. Dr.Jit refuses the backward pass where no free field enters
    the image at all.
    """
    import drjit as dr

    n, m = scene.camera.resolution
    weights = T.Tensor(np.random.default_rng(0).uniform(0.5, 1.5, (n, m, 3)).astype(scene.render.precision))
    try:
        _, grads = gradient(scene, lambda image: dr.sum(image * weights, axis=None).array, free.bases)
    except RuntimeError as error:
        if "does not depend on the input variable" not in str(error):
            raise
        grads = {base: np.zeros_like(value) for base, value in free.start_values.items()}
    for field, value in free.pick(grads).items():
        if not np.any(np.asarray(value) != 0):
            raise SceneError(scene.source, field, "the image does not depend on it at the start (e.g. a light of "
                             "intensity 0, no sphere, no lit sphere, or a specular exponent with no specular sphere); "
                             "nothing to fit")


def write_scene(path: str | Path, scene: Scene, comment: str = "") -> None:
    """``scene`` as a complete scene file (every field written out; ``raycast render`` loads it)."""
    import tomli_w

    header = "".join(f"# {printable(line)}\n" for line in comment.split("\n")) if comment else ""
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
    """``raycast fit TARGET --scene START.toml --free FIELD... [--steps N] [--lr LR] [--out FIT.toml] [--report DIR]``."""
    if args.steps < 1:
        raise SceneError("--steps", "", f"must be >= 1, got {args.steps}")
    out = check_writable(args.out)
    if out.suffix.lower() != ".toml":
        raise SceneError(str(out), "", "the fitted scene must end in .toml")
    report = check_writable(args.report, folder=True) if args.report else None
    scene = load_scene(args.scene, args.set)
    target = read_target(args.target, args.encode, scene.camera.resolution)
    result = fit(scene, target, args.free, steps=args.steps, learning_rate=args.lr,
                 clip=Path(args.target).suffix.lower() == ".png")
    if result.losses[-1] > result.losses[0]:
        lowest = int(np.argmin(result.losses))
        print(f"raycast fit: the loss grew from {result.losses[0]:.4g} to {result.losses[-1]:.4g} in {args.steps} "
              f"steps (lowest {result.losses[lowest]:.4g} at step {lowest}): try a smaller --lr or a start nearer "
              f"the target; nothing written", file=sys.stderr)
        return 1
    lines = [f"raycast fit {args.target} from {args.scene}:", *result.report()]
    write_scene(out, result.scene, "\n".join(lines))
    if report is not None:
        report.mkdir(parents=True, exist_ok=True)
        plot_losses(report / "loss.png", result.losses)
    print("\n".join(lines))
    return 0
