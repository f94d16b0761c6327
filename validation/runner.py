"""Running a ``raycast validate`` check on every scene file: load them all, choose the variant, check each.

Every Markdown file and JSON the checks write names the Mitsuba variant that
ran and why it was chosen (:func:`validation.variant.choose_variant`).
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reference.scenefile import load_scene

from .records import OBJECT, TEXT, Field, write_json
from .variant import choose_variant, use_variant

#: The fields every per-scene record of a ``raycast validate`` command begins with.
RUN_FIELDS = (
    Field("variant", TEXT, "the Mitsuba variant that ran"),
    Field("variant_reason", TEXT, "why that variant was chosen (validation.variant.choose_variant)"),
    Field("libllvm", OBJECT, "the libLLVM loaded: {path, version} (validation.variant.loaded_libllvm); null if none"),
)


def scene_names(paths) -> dict[str, Path]:
    """A unique name per scene file: its stem, with its folder prefixed where two stems collide, and a number
    where that still collides (a file given twice is checked, and reported, twice: ``b`` and ``b_2``)."""
    paths = [Path(p) for p in paths]
    folders = {stem: {p.parent for p in paths if p.stem == stem} for stem in {p.stem for p in paths}}
    wanted = [p.stem if len(folders[p.stem]) == 1 or not p.parent.name else f"{p.parent.name}_{p.stem}"
              for p in paths]
    names, seen = {}, Counter()
    for name, path in zip(wanted, paths):
        seen[name] += 1
        unique = name if wanted.count(name) == 1 or seen[name] == 1 else f"{name}_{seen[name]}"
        while unique in names or (unique != name and unique in wanted):
            seen[name] += 1
            unique = f"{name}_{seen[name]}"
        names[unique] = path
    return names


#: The lengths Mitsuba's float32 may square: a distance or radius outside becomes inf or 0 when squared.
MITSUBA_LENGTHS = (math.sqrt(float(np.finfo(np.float32).tiny)), math.sqrt(float(np.finfo(np.float32).max)) / 4)


def outside_mitsuba(scene) -> str:
    """Why Mitsuba cannot render ``scene`` as we do, or ``""``: a length beyond :data:`MITSUBA_LENGTHS`.

    Mitsuba stores rays and shapes in float32 and squares lengths (the hit's quadratic, a light's distance);
    its far clip is 4 times the scene's extent. A scene of a centre at 1e300 or scaled by 1e-200 is outside:
    such a scene is reported as not tested, with this reason, not compared.
    """
    low, high = MITSUBA_LENGTHS
    def distance(point) -> float:
        return math.hypot(*(p - c for p, c in zip(point, scene.camera.position)))

    lengths = [(f"spheres[{i}].radius", s.radius) for i, s in enumerate(scene.spheres)]
    lengths += [(f"spheres[{i}].center (its distance from the camera)", distance(s.center))
                for i, s in enumerate(scene.spheres)]
    lengths += [(f"lights[{i}].position (its distance from the camera)", distance(light.position))
                for i, light in enumerate(scene.lights) if light.position is not None]
    for where, length in lengths:
        if length > high or (where.endswith("radius") and length < low):
            return (f"outside Mitsuba's range: {where} is {length:.3g}; Mitsuba squares lengths in float32, so "
                    f"they must lie within {low:.2g} to {high:.2g}")
    return ""


def run_checks(args, check, describe, write_markdown) -> int:
    """Load every scene (all first, so a bad file fails before any work), choose the variant, check each.

    ``check(scene, variant, reason)`` returns an object with a ``summary``
    dict (``passed``: True, False, or None where the scene cannot be
    checked); ``describe(name, summary)`` is its one-line result on stderr;
    ``write_markdown(folder, results, variant, reason)`` writes the Markdown
    file (``--report DIR``).
    Exit code 0 when no scene failed, 1 otherwise.
    """
    scenes = {name: load_scene(path) for name, path in scene_names(args.scenes).items()}
    variant, reason = choose_variant(args.variant)
    use_variant(variant)
    results, untested = {}, {}
    for name, scene in tqdm(scenes.items(), desc="validate", unit="scene", disable=not sys.stderr.isatty(),
                            file=sys.stderr):
        why = outside_mitsuba(scene)
        if why:
            untested[name] = {"variant": variant, "variant_reason": reason, "passed": None, "not_tested": why}
            tqdm.write(f"{name}: NOT TESTED ({why})", file=sys.stderr)
            continue
        with np.errstate(all="ignore"):  # a hostile scene's overflow is the check's to report, not NumPy's
            results[name] = check(scene, variant, reason)
        tqdm.write(describe(name, results[name].summary), file=sys.stderr)
    if args.report:
        write_markdown(Path(args.report), results, variant, reason)
    if args.json:
        summaries = {name: result.summary for name, result in results.items()} | untested
        write_json(Path(args.json), {name: summaries[name] for name in scenes})
    return 0 if all(result.summary["passed"] is not False for result in results.values()) else 1
