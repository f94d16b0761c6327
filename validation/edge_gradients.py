"""Geometric gradients against finite differences and Mitsuba 3, on a scene with occlusion and a shadow.

``python -m validation.edge_gradients --json FILE [--size N] [--spp S] [--fd-spp S] [--seeds K] [--time-spp S]``

The scene (:func:`table_scene`): a Lambert-only front sphere before a large
background sphere, one directional light, shadows on, ``N x N`` pixels. For
each field, the derivative of two losses, ``J = sum(image)`` and the mean
squared difference to a target rendered with the front sphere moved by
``(0.05, -0.04, 0)``, by

- central finite differences of :func:`reference.render`'s image at
  ``--fd-spp`` samples a side (converged), at two steps (their mean, and half
  their difference as the spread), times the loss's derivative with respect to
  each pixel at the image of ``--spp`` samples (the loss of the image the
  gradient is taken of);
- :func:`reference.gradient` at ``--spp`` (ours, with the boundary term), and
  without the boundary term (``boundary=False``: the interior term alone);
- Mitsuba's ``direct`` integrator differentiated by Dr.Jit (its AD: the
  interior term), and ``direct_projective`` (projective sampling of the
  silhouettes, Zhang et al. 2023) with the translation's default sampler
  (``stratified``, no jitter) and with ``independent``, each over ``--seeds``
  seeds (mean and spread), at ``--spp``^2 samples per pixel. The Mitsuba scene
  is :func:`validation.mitsuba_scene.to_mitsuba_dict`'s translation; its image
  has no dynamic-range scale, which is applied to its gradients. A sphere's
  centre and radius are Mitsuba's ``to_world`` of the sphere (a translation
  and a scale about the centre); a light's direction is not a parameter the
  translation exposes to Mitsuba's AD, and has no Mitsuba entry.

Each method's time per gradient (the median of 3 warm calls) is recorded
with a plain render's (:func:`reference.render`, drjit backend), at
``--time-spp`` samples a side (default 4: 16 per pixel).
:func:`table` writes the Markdown table that ``make paper`` includes
(``paper/generated/edge_gradients.md``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

#: The fields of the table, per loss: (field, component).
FIELDS = {"sum": (("spheres[0].center", 0), ("spheres[0].radius", None), ("lights[0].direction", 0),
                  ("lights[0].direction", 1)),
          "L2": (("spheres[0].center", 0), ("spheres[0].center", 1), ("spheres[0].radius", None))}
#: The move of the front sphere that renders the L2 loss's target.
TARGET_MOVE = (0.05, -0.04, 0.0)


def table_scene(size: int = 64, spp: int = 16):
    """The table's scene at ``size`` x ``size`` pixels and ``spp`` samples a side (drjit backend)."""
    from reference import scene_from_dict

    return scene_from_dict({
        "camera": {"resolution": [size, size]},
        "render": {"backend": "drjit", "samples": spp, "shadows": True},
        "spheres": [{"center": [0.1, 0.15, 4.0], "radius": 0.7, "albedo": [0.9, 0.5, 0.3]},
                    {"center": [0.0, -0.3, 9.0], "radius": 4.0, "albedo": [0.4, 0.8, 0.6]}],
        "lights": [{"direction": [0.5, 0.6, -1.0]}]}, "<edge_gradients>")


def _with(scene, field, value):
    from raycast.fit import with_values

    return with_values(scene, {field: np.asarray(value, np.float64)})


def _moved(scene, field, component, delta):
    from reference.drjit_backend.gradients import field_value

    value = np.array(field_value(scene, field), np.float64)
    if component is None:
        value = value + delta
    else:
        value[component] += delta
    return _with(scene, field, value)


def finite_differences(scene, fd_scene, target, steps):
    """Per loss and field: ``(mean, spread)`` over ``steps`` of the loss's derivative by central differences
    of the image: ``sum_p (dloss/dI_p) (I_p(theta + h) - I_p(theta - h))/(2h)``, the loss's derivative
    ``dloss/dI_p`` at ``scene``'s image (``1`` for ``J``, ``2 (I - target)/n`` for the mean squared
    difference), the image's at ``fd_scene`` (more samples: converged)."""
    from reference import render

    image = render(scene).image
    weights = {"sum": np.ones_like(image), "L2": 2 * (image - target) / image.size}
    out = {}
    for loss, fields in FIELDS.items():
        for field, component in fields:
            values = []
            for h in steps:
                plus, minus = (render(_moved(fd_scene, field, component, s * h)).image for s in (1, -1))
                values.append(float((weights[loss] * (plus - minus)).sum() / (2 * h)))
            out[(loss, field, component)] = (float(np.mean(values)), float(np.ptp(values) / 2))
    return out


def ours(scene, target, boundary=True):
    """Per loss and field, :func:`reference.gradient`'s value; and its time per gradient (s)."""
    import drjit as dr

    from reference import gradient
    from reference.drjit_backend.device import types

    T = types(scene.render.precision)
    goal = T.Tensor(target)
    losses = {"sum": lambda image: dr.sum(image, axis=None).array,
              "L2": lambda image: dr.mean(dr.square(image - goal), axis=None).array}
    out, times = {}, []
    for loss, fields in FIELDS.items():
        names = sorted({f for f, _ in fields})
        for _ in range(3):
            start = time.perf_counter()
            _, grads = gradient(scene, losses[loss], names, boundary=boundary)
            times.append(time.perf_counter() - start)
        for field, component in fields:
            value = np.atleast_1d(grads[field])
            out[(loss, field, component)] = float(value[0 if component is None else component])
    return out, statistics.median(times)


def mitsuba(scene, target, integrator: str, sampler: str | None, seeds: int, spp: int):
    """Per loss and sphere field, Mitsuba's gradient over ``seeds`` seeds: ``(mean, spread)``; and its time
    per gradient (s). ``sampler``: ``None`` for the translation's (``stratified``), or a sampler's name."""
    import drjit as dr

    from reference.dynamic_range import dynamic_range_scale
    from validation.mitsuba.scene import load_dict, sphere_id, to_mitsuba_dict
    from validation.mitsuba.variant import use_variant

    mi = use_variant("llvm_ad_rgb")
    scale = dynamic_range_scale(scene.render, len(scene.lights))
    results, times = {}, []
    for seed in range(seeds):
        data = to_mitsuba_dict(scene, integrator={"type": integrator}, spp=spp * spp, seed=seed)
        if sampler is not None:
            data["sensor"]["sampler"] = {"type": sampler, "sample_count": spp * spp, "seed": seed}
        loaded = load_dict(data)
        params = mi.traverse(loaded)
        key = f"{sphere_id(0)}.to_world"
        original = mi.Transform4f(params[key])
        centre = np.array(scene.spheres[0].center, np.float64)
        goal = mi.TensorXf(np.asarray(target, np.float32) / scale)
        for loss, fields in FIELDS.items():
            for field, component in fields:
                if not field.startswith("spheres[0]"):
                    continue
                theta = mi.Float(0.0)
                dr.enable_grad(theta)
                if field.endswith("radius"):
                    factor = 1 + theta / scene.spheres[0].radius
                    move = (mi.Transform4f().translate(centre.tolist()) @ mi.Transform4f().scale(factor)
                            @ mi.Transform4f().translate((-centre).tolist()))
                else:
                    offset = [theta if k == component else 0.0 for k in range(3)]
                    move = mi.Transform4f().translate(offset)
                params[key] = move @ original
                params.update()
                start = time.perf_counter()
                image = mi.render(loaded, params, seed=seed, spp=spp * spp)
                value = dr.sum(image, axis=None) * scale if loss == "sum" else dr.mean(
                    dr.square(image * scale - goal * scale), axis=None)
                dr.backward(value)
                grad = float(dr.grad(theta)[0])
                times.append(time.perf_counter() - start)
                results.setdefault((loss, field, component), []).append(grad)
                params[key] = original
                params.update()
    return ({k: (float(np.mean(v)), float(np.ptp(v) / 2)) for k, v in results.items()}, statistics.median(times))


def render_time(scene) -> float:
    """The median of 3 warm renders of ``scene`` (s)."""
    from reference import render

    render(scene)
    times = []
    for _ in range(3):
        start = time.perf_counter()
        render(scene)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def measure(size: int = 64, spp: int = 16, fd_spp: int = 64, seeds: int = 4, steps=(0.02, 0.04),
            with_mitsuba: bool = True, time_spp: int = 4) -> dict:
    """Every row of the table and the times, as JSON-ready data."""
    from dataclasses import replace

    from reference import render

    scene = table_scene(size, spp)
    moved = _moved(scene, "spheres[0].center", None, np.array(TARGET_MOVE))
    target = render(moved).image
    fd_scene = replace(scene, render=replace(scene.render, samples=fd_spp))
    fd = finite_differences(scene, fd_scene, target, steps)
    full, _ = ours(scene, target)
    interior, _ = ours(scene, target, boundary=False)
    timed = table_scene(size, time_spp)
    timed_target = render(_moved(timed, "spheres[0].center", None, np.array(TARGET_MOVE))).image
    times = {"render": render_time(timed), "ours": ours(timed, timed_target)[1],
             "interior": ours(timed, timed_target, boundary=False)[1]}
    columns = {}
    if with_mitsuba:
        for name, integrator, sampler in (("direct", "direct", None), ("projective", "direct_projective", None),
                                          ("projective_independent", "direct_projective", "independent")):
            columns[name], _ = mitsuba(scene, target, integrator, sampler, seeds, spp)
            times[name] = mitsuba(timed, timed_target, integrator, sampler, 1, time_spp)[1]
    rows = []
    for loss, fields in FIELDS.items():
        for field, component in fields:
            key = (loss, field, component)
            rows.append({"loss": loss, "field": field if component is None else f"{field}[{component}]",
                         "fd": fd[key][0], "fd_spread": fd[key][1], "ours": full[key], "interior": interior[key],
                         **{name: column.get(key) for name, column in columns.items()}})
    return {"size": size, "spp": spp, "fd_spp": fd_spp, "seeds": seeds, "steps": list(steps), "rows": rows,
            "times": times, "time_spp": time_spp}


def _cell(value, fd):
    if value is None:
        return "n/a"
    mean, spread = value if isinstance(value, (list, tuple)) else (value, None)
    text = f"{mean:.4g}" + (f" ± {spread:.2g}" if spread is not None else "")
    return text + (f" ({100 * (mean / fd - 1):+.1f} %)" if fd else "")


def table(data: dict) -> str:
    """The Markdown table of :func:`measure`'s data."""
    names = [n for n in ("direct", "projective", "projective_independent") if n in data["rows"][0]]
    heads = {"direct": "Mitsuba `direct` AD", "projective": "`direct_projective` (stratified)",
             "projective_independent": "`direct_projective` (independent)"}
    lines = [f"| loss | field | FD ({data['fd_spp']}² spp) | ours | interior only | "
             + " | ".join(heads[n] for n in names) + " |",
             "|:--|:--|--:|--:|--:|" + "--:|" * len(names)]
    for row in data["rows"]:
        fd = row["fd"]
        lines.append(f"| {row['loss']} | `{row['field']}` | {fd:.4g} ± {row['fd_spread']:.2g} | "
                     f"{_cell(row['ours'], fd)} | {_cell(row['interior'], fd)} | "
                     + " | ".join(_cell(row[n], fd) for n in names) + " |")
    times = data["times"]
    parts = [f"a plain render (drjit, {data['time_spp'] ** 2} spp) {times['render']:.3g} s",
             f"ours {times['ours']:.3g} s "
             f"({times['ours'] / times['render']:.2g} × the render)",
             f"the interior term alone {times['interior']:.3g} s ({times['interior'] / times['render']:.2g} ×)"]
    parts += [f"{heads[n]} {times[n]:.3g} s" for n in names]
    lines.append("")
    lines.append(f"Table: {data['size']} × {data['size']} pixels, {data['spp']}² samples per pixel (Mitsuba: "
                 f"{data['spp'] ** 2} per pixel, mean ± half the range over {data['seeds']} seeds); finite "
                 f"differences at steps {', '.join(map(str, data['steps']))} (± half their difference). "
                 f"Time per gradient at {data['time_spp'] ** 2} samples per pixel, for both losses' fields (median "
                 f"of 3 warm calls; Mitsuba's per field): " + "; ".join(parts) + ".")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m validation.edge_gradients", description=__doc__.split("\n")[0])
    parser.add_argument("--json", required=True, help="the data file to write")
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--spp", type=int, default=16, help="samples a side of the gradients (the render's samples)")
    parser.add_argument("--time-spp", type=int, default=4, help="samples a side of the timed gradients")
    parser.add_argument("--fd-spp", type=int, default=64)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--markdown", default=None, help="also write the table here")
    parser.add_argument("--no-mitsuba", action="store_true")
    args = parser.parse_args(argv)
    data = measure(args.size, args.spp, args.fd_spp, args.seeds, with_mitsuba=not args.no_mitsuba,
                   time_spp=args.time_spp)
    from validation.records import write_text

    write_text(args.json, json.dumps(data, indent=1) + "\n")
    if args.markdown:
        write_text(args.markdown, table(data))
    print(table(data))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
