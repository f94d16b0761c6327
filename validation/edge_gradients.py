"""Geometric gradients against finite differences and Mitsuba 3, on a scene with occlusion and a shadow.

``python -m validation.edge_gradients --json FILE [--size N] [--spp S] [--fd-spp S] [--seeds K] [--time-spp S]``

The scene (:func:`table_scene`): a Lambert-only front sphere before a large
background sphere, one directional light, shadows on, ``N x N`` pixels. For
each field, the derivative of two losses, ``J = sum(image)`` and the mean
squared difference to a target rendered with the front sphere moved by
``(0.05, -0.04, 0)``, by

- central finite differences of :func:`reference.render`'s image at
  ``--fd-spp`` samples a side (converged), times the loss's derivative with
  respect to each pixel at the image of ``--spp`` samples (the loss of the
  image the gradient is taken of), at the steps ``h``, ``2h``, ``4h``
  extrapolated to ``h = 0`` (Richardson: ``(4 D(h) - D(2h))/3``, whose error
  is ``O(h^4)``), their spread half the difference between the extrapolations
  from ``(h, 2h)`` and from ``(2h, 4h)``. A central difference alone is off by
  ``O(h^2)``, and on the L2 loss, whose pixel weights change sign across the
  silhouette (the target's is 0.05 away), that is percents at ``h = 0.02``:
  the mean of the differences at 0.02 and 0.04 was 5 % below the limit on
  the centre, and 40 % on the radius;
- :func:`reference.gradient` at ``--spp`` (ours, with the boundary term), and
  without the boundary term (``boundary=False``: the interior term alone);
- Mitsuba's ``direct`` integrator differentiated by Dr.Jit (its AD: the
  interior term), and ``direct_projective`` (projective sampling of the
  silhouettes, Zhang et al. 2023) with the translation's default sampler
  (``stratified``, no jitter) and with ``independent``, each over ``--seeds``
  seeds (mean and spread), at ``--spp``^2 samples per pixel. The Mitsuba scene
  is :func:`validation.mitsuba.scene.to_mitsuba_dict`'s translation; its image
  has no dynamic-range scale, which is applied to its gradients. A sphere's
  centre and radius are Mitsuba's ``to_world`` of the sphere (a translation
  and a scale about the centre); a light's direction is not a parameter the
  translation exposes to Mitsuba's AD, and has no Mitsuba entry.

The cost of ours (:func:`cost`) is a gradient's time against a plain
render's (:func:`reference.render`, drjit backend) of the same scene at
``--time-spp`` samples a side (default 4: 16 per pixel): warm (interleaved
rounds, the median ratio and its range) and cold (the first calls of a fresh
process, with an empty Dr.Jit kernel cache and with a filled one). Mitsuba's
time per gradient is the median of its calls.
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


def richardson(values) -> tuple[float, float]:
    """Central differences ``D(h), D(2h), D(4h)`` extrapolated to ``h = 0``: ``(4 D(h) - D(2h))/3``, and half
    its difference from the extrapolation from ``(2h, 4h)`` as the spread.

    ``D(h) = a + b h^2 + c h^4``: the first extrapolation is ``a - 4 c h^4``, the second ``a - 64 c h^4``.

    >>> d = [1 + 3 * h**2 + 5 * h**4 for h in (0.1, 0.2, 0.4)]
    >>> [round(v, 12) for v in richardson(d)]
    [0.998, 0.015]
    """
    first, second, third = values
    near, far = (4 * first - second) / 3, (4 * second - third) / 3
    return float(near), float(abs(near - far) / 2)


def finite_differences(scene, fd_scene, target, steps):
    """Per loss and field: ``(value, spread)`` of the loss's derivative by central differences of the image
    at ``steps`` (``h, 2h, 4h``) extrapolated to 0 (:func:`richardson`):
    ``sum_p (dloss/dI_p) (I_p(theta + h) - I_p(theta - h))/(2h)``, the loss's derivative ``dloss/dI_p`` at
    ``scene``'s image (``1`` for ``J``, ``2 (I - target)/n`` for the mean squared difference), the image's
    at ``fd_scene`` (more samples: converged)."""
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
            out[(loss, field, component)] = richardson(values)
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


#: The fields of the timed gradient: every geometric field of the table, in one call (as a fit asks).
TIMED_FIELDS = ("spheres[0].center", "spheres[0].radius", "lights[0].direction")


def _timed_calls(scene, target, repeats: int) -> dict:
    """The first call of a plain render and of a gradient (the L2 loss, :data:`TIMED_FIELDS`) in this
    process, then ``repeats`` rounds of a render, a gradient and the interior term alone, interleaved: the
    seconds of each, per round."""
    import drjit as dr

    from reference import gradient, render
    from reference.drjit_backend.device import types

    goal = types(scene.render.precision).Tensor(target)

    def loss(image):
        return dr.mean(dr.square(image - goal), axis=None).array

    def clock(call):
        start = time.perf_counter()
        call()
        return time.perf_counter() - start

    out = {"render_first": clock(lambda: render(scene)),
           "ours_first": clock(lambda: gradient(scene, loss, TIMED_FIELDS)), "render": [], "ours": [], "interior": []}
    for _ in range(repeats):
        out["render"].append(clock(lambda: render(scene)))
        out["ours"].append(clock(lambda: gradient(scene, loss, TIMED_FIELDS)))
        out["interior"].append(clock(lambda: gradient(scene, loss, TIMED_FIELDS, boundary=False)))
    return out


def cost(size: int = 64, spp: int = 4, repeats: int = 9, cold: bool = True) -> dict:
    """What a gradient costs against a plain render of the same scene (drjit backend), warm and cold.

    Warm: ``repeats`` interleaved rounds (render, gradient, interior term alone) after a first call of
    each; per round the ratio of the gradient's time to the render's, their median and range. Cold: the
    first render and the first gradient of a fresh process whose Dr.Jit kernel cache is empty (``HOME`` a
    new folder: every kernel compiled), and of one whose cache is warm (a second run of the same command:
    kernels loaded from the cache). Returns the seconds and the ratios."""
    import os
    import subprocess
    import sys
    import tempfile

    from reference import render

    scene = table_scene(size, spp)
    target = render(_moved(scene, "spheres[0].center", None, np.array(TARGET_MOVE))).image
    calls = _timed_calls(scene, target, repeats)
    ratios = [g / r for g, r in zip(calls["ours"], calls["render"])]
    interior = [g / r for g, r in zip(calls["interior"], calls["render"])]
    out = {"size": size, "spp": spp, "repeats": repeats, "calls": calls,
           "ratio": {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios)},
           "interior_ratio": {"median": statistics.median(interior), "min": min(interior), "max": max(interior)}}
    if cold:
        code = ("import json; from validation.edge_gradients import _first_calls; "
                f"print(json.dumps(_first_calls({size}, {spp})))")
        with tempfile.TemporaryDirectory() as home:
            runs = []
            for _ in range(2):  # the first with an empty kernel cache, the second with the first's
                env = {**os.environ, "HOME": home}
                done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                      check=True, cwd=Path(__file__).resolve().parent.parent)
                runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
        out["cold"], out["cached"] = runs
    return out


def _first_calls(size: int, spp: int) -> dict:
    """In a fresh process: the first render's and the first gradient's seconds, and a warm render's."""
    from reference import render

    scene = table_scene(size, spp)
    target = render(_moved(scene, "spheres[0].center", None, np.array(TARGET_MOVE))).image
    calls = _timed_calls(scene, target, 1)
    return {"render_first": calls["render_first"], "ours_first": calls["ours_first"],
            "render": calls["render"][0], "ours": calls["ours"][0]}


def measure(size: int = 64, spp: int = 16, fd_spp: int = 64, seeds: int = 4, steps=(0.005, 0.01, 0.02),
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
    costs = cost(size, time_spp)
    times = {name: statistics.median(costs["calls"][name]) for name in ("render", "ours", "interior")}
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
            "times": times, "time_spp": time_spp, "cost": costs}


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
    lines.append("")
    if "cost" in data:
        c = data["cost"]
        ratio, interior = c["ratio"], c["interior_ratio"]
        parts = [f"a plain render (drjit, {data['time_spp'] ** 2} spp) {times['render']:.3g} s",
                 f"ours {times['ours']:.3g} s, {ratio['median']:.2g} × the render "
                 f"(from {ratio['min']:.2g} to {ratio['max']:.2g} × over {c['repeats']} interleaved rounds)",
                 f"the interior term alone {interior['median']:.2g} ×"]
        parts += [f"{heads[n]} {times[n]:.3g} s" for n in names]
        first = "; ".join(f"{label}: the render {c[key]['render_first']:.2g} s, ours {c[key]['ours_first']:.2g} s"
                          for key, label in (("cold", "empty kernel cache"), ("cached", "filled cache"))
                          if key in c)
        timing = (f"Time per gradient of the L2 loss in the centre, radius and direction, at {data['time_spp'] ** 2} "
                  f"samples per pixel, warm (the median; Mitsuba's per field): " + "; ".join(parts)
                  + (f". The first calls of a fresh process ({first})" if first else ""))
    else:
        parts = [f"a plain render (drjit, {data['time_spp'] ** 2} spp) {times['render']:.3g} s",
                 f"ours {times['ours']:.3g} s ({times['ours'] / times['render']:.2g} × the render)",
                 f"the interior term alone {times['interior']:.3g} s ({times['interior'] / times['render']:.2g} ×)"]
        parts += [f"{heads[n]} {times[n]:.3g} s" for n in names]
        timing = (f"Time per gradient at {data['time_spp'] ** 2} samples per pixel, for both losses' fields (median "
                  f"of 3 warm calls; Mitsuba's per field): " + "; ".join(parts))
    fd = (f"finite differences at steps {', '.join(map(str, data['steps']))} extrapolated to 0 (± half the "
          f"difference of the two extrapolations)" if len(data["steps"]) == 3 else
          f"finite differences at steps {', '.join(map(str, data['steps']))} (± half their difference)")
    lines.append(f"Table: {data['size']} × {data['size']} pixels, {data['spp']}² samples per pixel (Mitsuba: "
                 f"{data['spp'] ** 2} per pixel, mean ± half the range over {data['seeds']} seeds); {fd}. "
                 + timing + ".")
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
