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
- central differences at the steps :data:`EDGE_STEPS` (extrapolated alike) of
  the pixel integrals by a quadrature that follows the edges
  (:func:`edge_integrals`), which converge where the lattice's cannot: the
  front sphere's silhouette has an extreme about 0.03 pixels inside a pixel,
  whose value goes as the 3/2 power of that depth, and the lattice's steps
  (0.08 pixels of edge motion at the smallest) move it across the pixel's
  edge; on the L2 loss's radius, where that pixel's weight differs from its
  neighbour's, the lattice's differences were 7 % above this reference (one
  pixel: -7.2 on the lattice, -11.04 by a quadrature of that pixel alone that
  splits each line at the silhouette's root);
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
rounds, the median ratio and its range), cold (the first calls of a fresh
process, with an empty Dr.Jit kernel cache and with a filled one), and warm in
fresh processes with glibc's heap pad and without (``MALLOC_TOP_PAD_``). Mitsuba's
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


def finite_differences(scene, fd_scene, target, steps, image_of=None):
    """Per loss and field: ``(value, spread)`` of the loss's derivative by central differences of the image
    at ``steps`` (``h, 2h, 4h``) extrapolated to 0 (:func:`richardson`):
    ``sum_p (dloss/dI_p) (I_p(theta + h) - I_p(theta - h))/(2h)``, the loss's derivative ``dloss/dI_p`` at
    ``scene``'s image (``1`` for ``J``, ``2 (I - target)/n`` for the mean squared difference), the image's
    at ``fd_scene`` (more samples: converged). ``image_of(scene)``: the image differenced, by default
    :func:`reference.render`'s."""
    from reference import render

    image_of = image_of or (lambda moved: render(moved).image)
    image = render(scene).image
    weights = {"sum": np.ones_like(image), "L2": 2 * (image - target) / image.size}
    out = {}
    for loss, fields in FIELDS.items():
        for field, component in fields:
            values = []
            for h in steps:
                plus, minus = (image_of(_moved(fd_scene, field, component, s * h)) for s in (1, -1))
                values.append(float((weights[loss] * (plus - minus)).sum() / (2 * h)))
            out[(loss, field, component)] = richardson(values)
    return out


#: The steps of :func:`edge_integrals`' differences: an edge moves a few thousandths of a pixel, well
#: inside the distance of any silhouette's extreme to a pixel's edge in the table's scene.
EDGE_STEPS = (2e-5, 4e-5, 8e-5)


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
    process, then ``repeats`` rounds of a render, a gradient, the interior term alone and a gradient in each
    of the fields alone (``"fields"``, the unit of Mitsuba's times), interleaved: the seconds of each, per
    round; then ``repeats`` gradients by step (``"stages"``, :func:`_stage_times`), and their minor page
    faults per gradient (``"faults"``)."""
    import resource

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
           "ours_first": clock(lambda: gradient(scene, loss, TIMED_FIELDS)), "render": [], "ours": [], "interior": [],
           "fields": {field: [] for field in TIMED_FIELDS}}
    for field in TIMED_FIELDS:  # each field's first call apart from the rounds
        gradient(scene, loss, [field])
    for _ in range(repeats):
        out["render"].append(clock(lambda: render(scene)))
        out["ours"].append(clock(lambda: gradient(scene, loss, TIMED_FIELDS)))
        out["interior"].append(clock(lambda: gradient(scene, loss, TIMED_FIELDS, boundary=False)))
        for field, times in out["fields"].items():
            times.append(clock(lambda: gradient(scene, loss, [field])))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    out["stages"] = _stage_times(lambda: gradient(scene, loss, TIMED_FIELDS), repeats)
    out["faults"] = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / repeats
    return out


def _scene_and_target(size: int, spp: int):
    """The table's scene (:func:`table_scene`) and the L2 loss's target: its image with the front sphere
    moved by :data:`TARGET_MOVE`."""
    from reference import render

    scene = table_scene(size, spp)
    return scene, render(_moved(scene, "spheres[0].center", None, np.array(TARGET_MOVE))).image


#: The boundary term's steps (:mod:`reference.drjit_backend.boundary`), in the order a gradient calls them.
STAGES = ("boundary_points", "shade_boundary", "place_junctions", "shade_correction", "boundary_loss",
          "silhouette_correction")


def _stage_times(call, repeats: int) -> dict:
    """Where ``call`` (a gradient) spends its time: per call, the seconds inside each of :data:`STAGES` (a
    step that reads a kernel's result waits in it for the kernels before it) and ``"total"``, over ``repeats``
    calls of its own after the timed rounds (each step wrapped by a clock, five calls a gradient)."""
    from reference.drjit_backend import boundary

    spent = {name: [] for name in (*STAGES, "total")}

    def clocked(name, step):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return step(*args, **kwargs)
            finally:
                spent[name][-1] += time.perf_counter() - start
        return timed

    steps = {name: getattr(boundary, name) for name in STAGES}
    try:
        for name, step in steps.items():
            setattr(boundary, name, clocked(name, step))
        for _ in range(repeats):
            for values in spent.values():
                values.append(0.0)
            start = time.perf_counter()
            call()
            spent["total"][-1] = time.perf_counter() - start
    finally:
        for name, step in steps.items():
            setattr(boundary, name, step)
    return spent


def cost(size: int = 64, spp: int = 4, repeats: int = 9, cold: bool = True, heap_rounds: int = 3) -> dict:
    """What a gradient costs against a plain render of the same scene (drjit backend), warm and cold.

    Warm: ``repeats`` interleaved rounds (render, gradient, interior term alone) after a first call of
    each; per round the ratio of the gradient's time to the render's, their median and range. Cold: the
    first render and the first gradient of a fresh process whose Dr.Jit kernel cache is empty (``HOME`` a
    new folder: every kernel compiled), and of one whose cache is warm (a second run of the same command:
    kernels loaded from the cache). Where a warm gradient's time goes: the host's seconds in each step of the
    boundary term (:func:`_stage_times`, ``calls["stages"]``). The heap: ``heap_rounds`` pairs of fresh
    processes, alternated, each the warm median ratio and a gradient's page faults (:func:`_warm_ratio`),
    one without and one with glibc's ``MALLOC_TOP_PAD_`` at :data:`TOP_PAD` (glibc keeps 128 KiB free at the
    heap's top by default and gives the rest back to the system, and a gradient's NumPy temporaries fault it
    in again page by page). Each of :data:`TIMED_FIELDS` alone, as Mitsuba's times are per field: its ratio in
    the same rounds (``"field_ratio"``). Returns the seconds and the ratios."""
    import tempfile

    calls = _timed_calls(*_scene_and_target(size, spp), repeats)
    out = {"size": size, "spp": spp, "repeats": repeats, "calls": calls, "ratio": _spread(calls["ours"], calls),
           "interior_ratio": _spread(calls["interior"], calls),
           "field_ratio": {field: _spread(times, calls) for field, times in calls["fields"].items()}}
    if cold:
        with tempfile.TemporaryDirectory() as home:
            # the first with an empty kernel cache, the second with the first's
            out["cold"], out["cached"] = (_in_process(f"_first_calls({size}, {spp})", {"HOME": home}) for _ in range(2))
    if heap_rounds:
        runs = {"plain": [], "padded": []}
        for _ in range(heap_rounds):  # alternated: this machine's speed drifts over minutes
            for name, env in (("plain", {}), ("padded", {"MALLOC_TOP_PAD_": str(TOP_PAD)})):
                runs[name].append(_in_process(f"_warm_ratio({size}, {spp}, {repeats})", env))
        out["heap"] = {"top_pad": TOP_PAD, **runs}
    return out


def _spread(times: list, calls: dict) -> dict:
    """The median, least and largest of ``times`` over the render's in the same rounds (``calls["render"]``)."""
    ratios = [t / r for t, r in zip(times, calls["render"])]
    return {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios)}


#: The pad that glibc keeps free at the heap's top in :func:`cost`'s second set of processes
#: (``MALLOC_TOP_PAD_``, bytes; glibc's default is 128 KiB).
TOP_PAD = 16_000_000


def _in_process(call: str, env: dict):
    """The JSON that ``call`` (a function of this module, with its arguments) returns, run in a fresh
    process with ``env`` added to this one's environment."""
    import os
    import subprocess
    import sys

    code = f"import json; from validation.edge_gradients import {call.split('(')[0]}; print(json.dumps({call}))"
    done = subprocess.run([sys.executable, "-c", code], env={**os.environ, **env}, capture_output=True, text=True,
                          check=True, cwd=Path(__file__).resolve().parent.parent)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _warm_ratio(size: int, spp: int, repeats: int) -> dict:
    """In a fresh process: a warm gradient's time against a plain render's, the median of ``repeats``
    interleaved rounds, and a gradient's minor page faults (:func:`_timed_calls`)."""
    calls = _timed_calls(*_scene_and_target(size, spp), repeats)
    return {"ratio": statistics.median(g / r for g, r in zip(calls["ours"], calls["render"])),
            "faults": calls["faults"]}


def _first_calls(size: int, spp: int) -> dict:
    """In a fresh process: the first render's and the first gradient's seconds, and a warm render's."""
    calls = _timed_calls(*_scene_and_target(size, spp), 1)
    return {"render_first": calls["render_first"], "ours_first": calls["ours_first"],
            "render": calls["render"][0], "ours": calls["ours"][0]}


def measure(size: int = 64, spp: int = 16, fd_spp: int = 64, seeds: int = 4, steps=(0.005, 0.01, 0.02),
            with_mitsuba: bool = True, time_spp: int = 4) -> dict:
    """Every row of the table and the times, as JSON-ready data."""
    from dataclasses import replace

    scene, target = _scene_and_target(size, spp)
    fd_scene = replace(scene, render=replace(scene.render, samples=fd_spp))
    fd = finite_differences(scene, fd_scene, target, steps)
    edge = finite_differences(scene, scene, target, EDGE_STEPS, edge_integrals)
    full, _ = ours(scene, target)
    interior, _ = ours(scene, target, boundary=False)
    timed, timed_target = _scene_and_target(size, time_spp)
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
                         "fd": fd[key][0], "fd_spread": fd[key][1], "edge_fd": edge[key][0],
                         "edge_fd_spread": edge[key][1], "ours": full[key], "interior": interior[key],
                         **{name: column.get(key) for name, column in columns.items()}})
    return {"size": size, "spp": spp, "fd_spp": fd_spp, "seeds": seeds, "steps": list(steps),
            "edge_steps": list(EDGE_STEPS), "rows": rows,
            "times": times, "time_spp": time_spp, "cost": costs}


def _cell(value, fd):
    if value is None:
        return "n/a"
    mean, spread = value if isinstance(value, (list, tuple)) else (value, None)
    text = f"{mean:.4g}" + (f" ± {spread:.2g}" if spread is not None else "")
    return text + (f" ({100 * (mean / fd - 1):+.1f} %)" if fd else "")


#: What each of :data:`STAGES` does, for the table's sentence.
STAGE_WORDS = {"boundary_points": "the curves, their normals and the correction's points (while the interior term's "
                                  "kernels run)",
               "shade_boundary": "their shading (one launch)",
               "place_junctions": "the junctions (one launch)",
               "shade_correction": "the correction's derivatives in z (two launches, not waited for)",
               "boundary_loss": "the curves' coefficients and reverse passes",
               "silhouette_correction": "the silhouette correction's (its wait for those included)"}


def _stages_sentence(stages: dict) -> str:
    """Where a gradient's time goes, from :func:`_stage_times`: each step's median milliseconds, the rest."""
    median = {name: 1e3 * statistics.median(values) for name, values in stages.items()}
    rest = statistics.median([1e3 * (total - sum(stages[name][k] for name in STAGES))
                              for k, total in enumerate(stages["total"])])
    steps = ", ".join(f"{STAGE_WORDS[name]} {median[name]:.2g}" for name in STAGES)
    return (f"Where ours goes (milliseconds on the host, the median of {len(stages['total'])} more calls of "
            f"{median['total']:.3g}): {steps}; the rest, the interior term (its tracing, and waits for its kernels), "
            f"{rest:.2g}")


def _heap_sentence(heap: dict) -> str:
    """What glibc's pad at the heap's top does to a gradient, from :func:`cost`'s alternated processes."""
    median = {name: {key: statistics.median(run[key] for run in heap[name]) for key in ("ratio", "faults")}
              for name in ("plain", "padded")}
    padded = round(median["padded"]["faults"])
    return (f"With `MALLOC_TOP_PAD_={heap['top_pad']}` in the environment, ours is "
            f"{median['padded']['ratio']:.2g} × the render and takes {padded} page fault{'' if padded == 1 else 's'} "
            f"a gradient; without, {median['plain']['ratio']:.2g} × and {median['plain']['faults']:.0f} (the "
            f"medians of {len(heap['plain'])} fresh processes each, alternated): by default glibc keeps 128 KiB "
            f"free at the heap's top and gives the rest back to the system, and each gradient's NumPy temporaries "
            f"fault it in again")


def table(data: dict) -> str:
    """The Markdown table of :func:`measure`'s data."""
    names = [n for n in ("direct", "projective", "projective_independent") if n in data["rows"][0]]
    heads = {"direct": "Mitsuba `direct` AD", "projective": "`direct_projective` (stratified)",
             "projective_independent": "`direct_projective` (independent)"}
    edge = "edge_fd" in data["rows"][0]
    lines = [f"| loss | field | FD ({data['fd_spp']}² spp) | " + ("FD, edges followed | " if edge else "")
             + "ours | interior only | " + " | ".join(heads[n] for n in names) + " |",
             "|:--|:--|--:|" + ("--:|" if edge else "") + "--:|--:|" + "--:|" * len(names)]
    for row in data["rows"]:
        fd = row["edge_fd"] if edge else row["fd"]  # the percentages: against the reference that follows the edges
        lines.append(f"| {row['loss']} | `{row['field']}` | {row['fd']:.4g} ± {row['fd_spread']:.2g} | "
                     + (f"{_cell((row['edge_fd'], row['edge_fd_spread']), row['fd'])} | " if edge else "")
                     + f"{_cell(row['ours'], fd)} | {_cell(row['interior'], fd)} | "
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
        if "field_ratio" in c:
            alone = ", ".join(f"`{field}` {spread['median']:.2g} ×" for field, spread in c["field_ratio"].items())
            parts.append(f"ours in one field alone, as Mitsuba's, {alone} (a light's direction moves no "
                         f"silhouette, and takes neither the silhouettes' curves nor their correction)")
        parts += [f"{heads[n]} {times[n]:.3g} s" for n in names]
        first = "; ".join(f"{label}: the render {c[key]['render_first']:.2g} s, ours {c[key]['ours_first']:.2g} s"
                          for key, label in (("cold", "empty kernel cache"), ("cached", "filled cache"))
                          if key in c)
        timing = (f"Time per gradient of the L2 loss in the centre, radius and direction, at {data['time_spp'] ** 2} "
                  f"samples per pixel, warm (the median; Mitsuba's per field): " + "; ".join(parts)
                  + (f". The first calls of a fresh process ({first})" if first else "")
                  + (f". {_stages_sentence(c['calls']['stages'])}" if "stages" in c["calls"] else "")
                  + (f". {_heap_sentence(c['heap'])}" if "heap" in c else ""))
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
    if "edge_steps" in data:
        fd += (f"; FD, edges followed: the same differences at steps {', '.join(map(str, data['edge_steps']))} "
               f"of the pixel integrals by a quadrature cut at every edge, tangency and crossing of the image's "
               f"curves (where a silhouette's extreme lies just inside a pixel, the first column's steps move it "
               f"across the pixel's edge); the percentages are against it, its own against the first column")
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



# --- a reference that follows the image's edges ----------------------------------------------------


def _cosine_nodes(count: int):
    """Gauss-Legendre nodes on ``[0, 1]`` mapped by ``(1 - cos(pi t))/2``, and their weights: an integrand
    that goes as the square root of the distance to either end of the piece becomes smooth in ``t``."""
    t, w = np.polynomial.legendre.leggauss(count)
    t, w = (t + 1) / 2, w / 2
    return (1 - np.cos(np.pi * t)) / 2, w * np.pi / 2 * np.sin(np.pi * t)


def _curve_points(moved):
    """Per curve of ``moved`` (a camera-space scene of spheres and lights): a function from angles to its
    camera-space points (the silhouettes, the circles where two spheres meet, the stripes' band edges, and
    with shadows every shadow edge and terminator)."""
    from reference.albedo import Stripes
    from reference.equations import edges

    centre = [np.asarray(s.center, np.float64) for s in moved.spheres]
    radius = [float(s.radius) for s in moved.spheres]
    out = []
    for c, r in zip(centre, radius):
        if c @ c > r * r:
            out.append(lambda phi, k=edges.tangency_circle((0.0, 0.0, 0.0), c, r): edges.circle_points(*k, phi))
    for i in range(len(centre)):
        for j in range(i + 1, len(centre)):
            met = edges.intersection_circle(centre[i], radius[i], centre[j], radius[j])
            if met is not None:
                out.append(lambda phi, k=met: edges.circle_points(*k, phi))
    for c, r, sphere in zip(centre, radius, moved.spheres):
        for axis, count in {(tuple(a.axis), a.count) for a in sphere.albedo if isinstance(a, Stripes)}:
            for u in edges.band_edges(count):
                out.append(lambda phi, k=edges.band_circle(c, r, axis, u): edges.circle_points(*k, phi))
    if not moved.render.shadows:
        return out
    for light in moved.lights:
        direction = None if light.direction is None else np.asarray(light.direction, np.float64)
        position = None if light.position is None else np.asarray(light.position, np.float64)
        for j, (cj, rj) in enumerate(zip(centre, radius)):
            if position is None:
                rim = edges.terminator_circle(cj, rj, direction)
            elif np.linalg.norm(cj - position) > rj:
                rim = edges.tangency_circle(position, cj, rj)
            else:
                continue
            out.append(lambda phi, k=rim: edges.circle_points(*k, phi))  # the terminator on sphere j
            for ck, rk in zip(centre, radius):
                if ck is not cj:
                    out.append(lambda phi, k=rim, ck=ck, rk=rk, d=direction, p=position: edges.cast_from_light(
                        edges.circle_points(*k, phi), d, p, ck, rk))  # this light's, not the loop's last
    return out


def _curve_v(moved, points, along: int = 1):
    """``v(phi)``: the pixel coordinate ``v`` (``along = 0``: ``u``) of a curve's points at the angles ``phi``."""
    from reference.equations import edges

    return lambda phi: edges.pixel_coordinates(edges.project(points(phi)), moved.camera)[:, along]


def _ends(v, phi, cast):
    """Where a curve stops being cast between neighbouring angles of ``phi`` (``cast``, whether ``v`` is finite at
    each: a shadow edge ends where the light's rays graze its receiver), by bisection to roundoff: the ends'
    angles, and each one's neighbour in ``phi`` on its cast side. Near such an end the cast point moves as the
    square root of the angle, so the polyline's last segment can stop well short of the end in the image (the
    whole of ``tests/test_edges.py``'s ``BRIEF``, a fifth of a pixel, spans 0.006 rad), and the lines that
    crossed the curve there were not cut: on its ``RIMMED`` the differences spread by 7.6 % of a radius'.

    >>> end, last = _ends(lambda phi: np.where(phi < 1.0, phi, np.nan), np.array([0.0, 0.5, 1.5]),
    ...                   np.array([True, True, False]))
    >>> np.round(end, 12).tolist(), last.tolist()
    ([1.0], [0.5])
    """
    q = np.flatnonzero(cast[:-1] != cast[1:])
    good, bad = np.where(cast[q], phi[q], phi[q + 1]), np.where(cast[q], phi[q + 1], phi[q])
    last = good.copy()
    for _ in range(60):
        mid = (good + bad) / 2
        finite = np.isfinite(v(mid))
        good, bad = np.where(finite, mid, good), np.where(finite, bad, mid)
    return good, last


def _extremes_v(moved, dense: int = 4096) -> np.ndarray:
    """The pixel coordinate ``v`` of every curve's local extremes in ``v`` (where a line of constant ``y`` is
    tangent to it): bracketed on ``dense`` angles, refined by golden sections to roundoff."""
    out = []
    golden = (np.sqrt(5) - 1) / 2
    for points in _curve_points(moved):
        v = _curve_v(moved, points)
        closed = np.arange(dense + 1) * (2 * np.pi / dense)
        around = v(closed)
        out.append(v(_ends(v, closed, np.isfinite(around))[0]))  # where a line stops crossing it
        phi, values = closed[:-1], around[:-1]
        for sign in (1, -1):
            a = sign * values
            left, right = np.roll(a, 1), np.roll(a, -1)
            found = np.flatnonzero(np.isfinite(a) & np.isfinite(left) & np.isfinite(right) & (a > left)
                                   & (a >= right))
            lo, hi = phi[found] - 2 * np.pi / dense, phi[found] + 2 * np.pi / dense
            for _ in range(80):
                x1, x2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
                larger = sign * v(x1) > sign * v(x2)
                hi, lo = np.where(larger, x2, hi), np.where(larger, lo, x1)
            out.append(v((lo + hi) / 2))
    out = np.concatenate(out) if out else np.zeros(0)
    return out[np.isfinite(out)]


def _crossings(moved, lines_v, dense: int = 4096, along: int = 1):
    """Where each curve crosses each line ``v = lines_v[l]``: ``(line, u)`` pairs, found as sign changes of
    ``v(phi) - v_l`` on ``dense`` angles and refined by bisection in ``phi`` (hidden stretches included: a
    cut there costs nothing). ``along = 0``: the lines ``u = lines_v[l]``, and the ``v`` of the crossings."""
    from reference.equations import edges

    found_lines, found_u = [], []
    phi = np.arange(dense + 1) * (2 * np.pi / dense)
    order = np.argsort(lines_v)
    sorted_v = lines_v[order]
    for points in _curve_points(moved):
        v = _curve_v(moved, points, along)
        values = v(phi)
        # the polyline's segments, and at each end of a stretch where the curve is cast, the piece from the last
        # angle cast to the end (:func:`_ends`)
        ended, last = _ends(v, phi, np.isfinite(values))
        seg_lo, seg_hi = np.concatenate([phi[:-1], last]), np.concatenate([phi[1:], ended])
        a, b = np.concatenate([values[:-1], v(last)]), np.concatenate([values[1:], v(ended)])
        # the lines strictly between the ends of each segment, by a search in the sorted lines
        ok = np.isfinite(a) & np.isfinite(b)
        low, high = np.where(ok, np.minimum(a, b), 0.0), np.where(ok, np.maximum(a, b), 0.0)
        first = np.searchsorted(sorted_v, low, side="right")
        count = np.maximum(np.searchsorted(sorted_v, high, side="left") - first, 0)
        q = np.repeat(np.arange(len(a)), count)
        line = order[np.repeat(first, count) + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)]
        lo, hi = seg_lo[q], seg_hi[q]
        target = lines_v[line]
        below = a[q] < target
        for _ in range(55):
            mid = (lo + hi) / 2
            under = v(mid) < target
            go_right = under == below
            lo, hi = np.where(go_right, mid, lo), np.where(go_right, hi, mid)
        u = edges.pixel_coordinates(edges.project(points((lo + hi) / 2)), moved.camera)[:, 1 - along]
        found_lines.append(line)
        found_u.append(u)
    if not found_lines:
        return np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(found_lines), np.concatenate(found_u)


def _meetings_v(moved, dense: int = 256) -> np.ndarray:
    """The pixel coordinate ``v`` where two curves cross in the image (a shadow edge passing behind a
    silhouette): crossings of their ``dense``-point polylines, refined by Newton's method in the two angles."""
    from reference.equations import edges

    def uv(points, phi):
        return edges.pixel_coordinates(edges.project(points(phi)), moved.camera)

    curves = _curve_points(moved)
    phi = np.arange(dense + 1) * (2 * np.pi / dense)
    out = []
    for a in range(len(curves)):
        for b in range(a + 1, len(curves)):
            pa, pb = uv(curves[a], phi), uv(curves[b], phi)
            p0, r = pa[:-1, None, :], (pa[1:] - pa[:-1])[:, None, :]
            q0, s = pb[None, :-1, :], (pb[1:] - pb[:-1])[None, :, :]
            with np.errstate(all="ignore"):
                cross = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
                t = ((q0 - p0)[..., 0] * s[..., 1] - (q0 - p0)[..., 1] * s[..., 0]) / cross
                w = ((q0 - p0)[..., 0] * r[..., 1] - (q0 - p0)[..., 1] * r[..., 0]) / cross
            i, j = np.nonzero((t >= 0) & (t < 1) & (w >= 0) & (w < 1))
            if len(i) == 0:
                continue
            x, y = phi[i] + t[i, j] * (phi[1] - phi[0]), phi[j] + w[i, j] * (phi[1] - phi[0])
            for _ in range(30):  # Newton on uv_a(x) - uv_b(y) = 0
                e = 1e-7
                f = uv(curves[a], x) - uv(curves[b], y)
                da = (uv(curves[a], x + e) - uv(curves[a], x - e)) / (2 * e)
                db = -(uv(curves[b], y + e) - uv(curves[b], y - e)) / (2 * e)
                det = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
                with np.errstate(all="ignore"):
                    x = x - (f[:, 0] * db[:, 1] - f[:, 1] * db[:, 0]) / det
                    y = y - (da[:, 0] * f[:, 1] - da[:, 1] * f[:, 0]) / det
            out.append(uv(curves[a], x)[:, 1])
    out = np.concatenate(out) if out else np.zeros(0)
    return out[np.isfinite(out)]


def edge_integrals(scene, rows: int = 12, nodes: int = 6) -> np.ndarray:
    """The image's pixel integrals ``(1/|p|) int_p L ds`` (``(N, M, 3)``, output orientation) by a
    quadrature that follows its edges, as a reference for derivatives by differences at small steps.

    Each pixel row (a range of ``y``) is cut at every curve's extremes in
    ``y`` and where a shadow edge ends at a graze (:func:`_extremes_v`,
    :func:`_ends`); on each piece, ``rows`` lines of constant
    ``y`` at cosine-mapped Gauss-Legendre nodes (:func:`_cosine_nodes`: an
    integrand that goes as the square root of the distance to an end, as at a
    silhouette's extreme, is smooth in the node's variable). Each line is cut
    at the pixels' edges and wherever a curve crosses it (:func:`_crossings`:
    silhouettes, shadow edges up to their ends, terminators, each from its closed form), and
    each piece takes ``nodes`` cosine-mapped nodes. The nodes move with the
    curves, so the quadrature is a smooth function of the scene's values
    between the events where two cuts meet: central differences converge in
    the step where the lattice's (a step must move an edge across many of its
    points) cannot, as at a silhouette's extreme a fraction of a pixel inside
    a pixel. Radiance: the renderer's
    (:class:`reference.drjit_backend.boundary.Shading`), in float64.
    """
    from reference import camera as camera_rays
    from reference.drjit_backend.boundary import Shading

    moved = camera_rays.move_universe(scene)
    camera = moved.camera
    n, m = camera.resolution
    scale = camera.focal_length / camera.field_of_view
    cut, weight = _cosine_nodes(rows)
    x_cut, x_weight = _cosine_nodes(nodes)
    # the rows' cuts: where a line of constant y is tangent to a curve, a curve crosses a pixel's edge or
    # two curves cross
    _, at_edges = _crossings(moved, np.arange(n + 1, dtype=np.float64), along=0)
    extremes = np.sort(np.concatenate([_extremes_v(moved), at_edges, _meetings_v(moved)]))
    lines_v, lines_w = [], []
    for j in range(m):
        v_cuts = np.concatenate([[j], extremes[(extremes > j) & (extremes < j + 1)], [j + 1]])
        for a, b in zip(v_cuts[:-1], v_cuts[1:]):
            lines_v.append(a + (b - a) * cut)
            lines_w.append((b - a) * weight)
    lines_v, lines_w = np.concatenate(lines_v), np.concatenate(lines_w)
    line_of, crossing_u = _crossings(moved, lines_v)
    order = np.argsort(line_of, kind="stable")
    line_of, crossing_u = line_of[order], crossing_u[order]
    starts = np.searchsorted(line_of, np.arange(len(lines_v) + 1))
    u_edges = np.arange(n + 1, dtype=np.float64)
    points, weights, pixels = [], [], []
    for k, (v, wv) in enumerate(zip(lines_v, lines_w)):
        u = crossing_u[starts[k]:starts[k + 1]]
        us = np.sort(np.concatenate([u_edges, u[(u > 0) & (u < n)]]))
        lo, hi = us[:-1], us[1:]
        keep = hi > lo
        lo, hi = lo[keep], hi[keep]
        pu = lo[:, None] + (hi - lo)[:, None] * x_cut
        points.append(np.stack([pu.ravel(), np.full(pu.size, v)], axis=1))
        weights.append(((hi - lo)[:, None] * x_weight * wv).ravel())
        pixels.append(np.repeat(np.floor((lo + hi) / 2).astype(np.int64) * m + int(np.floor(v)), nodes))
    uv = np.concatenate(points)
    s = np.stack([(uv[:, 0] / n - 0.5) / scale, (uv[:, 1] / m - 0.5) * m / (scale * n)], axis=1)
    radiance = Shading(moved).at(s)
    out = np.zeros((n * m, 3))
    np.add.at(out, np.concatenate(pixels), radiance * np.concatenate(weights)[:, None])
    return out.reshape(n, m, 3)[::-1]  # output orientation: the largest X in the top row


if __name__ == "__main__":
    raise SystemExit(main())
