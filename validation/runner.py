"""Running a ``raycast validate`` check on every scene file: load them all, choose the variant, check each.

Every Markdown file and JSON the checks write names the Mitsuba variant that
ran and why it was chosen (:func:`validation.mitsuba.variant.choose_variant`). The
command's exit status says what its verdicts mean (:func:`exit_status`): 0
every scene passed, 1 a scene failed, :data:`NOT_TESTED` (3) none failed but
some scene was not tested, so "pass" would claim what no check saw.
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reference.errors import EXIT_CHECK_FAILED, EXIT_NOT_TESTED, EXIT_OK
from reference.scenefile import load_scene

from .mutants import unseen_text
from .records import OBJECT, TEXT, Field, write_json
from .mitsuba.variant import choose_variant, use_variant

#: The fields every per-scene record of a ``raycast validate`` command begins with.
RUN_FIELDS = (
    Field("variant", TEXT, "the Mitsuba variant that ran"),
    Field("variant_reason", TEXT, "why that variant was chosen (validation.mitsuba.variant.choose_variant)"),
    Field("libllvm", OBJECT, "the libLLVM loaded: {path, version} (validation.mitsuba.variant.loaded_libllvm); null if none"),
)


#: The exit status of a ``validate`` command where no scene failed and some scene was not tested (a verdict of
#: ``None``): neither a pass (0) nor a failure (1); the one code of every command (:mod:`reference.errors`).
NOT_TESTED = EXIT_NOT_TESTED


def exit_status(verdicts) -> int:
    """The exit status of a ``validate`` command from its scenes' verdicts (``True``, ``False`` or ``None``).

    >>> exit_status([True, True]), exit_status([True, None]), exit_status([None, False]), exit_status([])
    (0, 3, 1, 0)
    """
    verdicts = list(verdicts)
    if any(v is False for v in verdicts):
        return EXIT_CHECK_FAILED
    return NOT_TESTED if any(v is None for v in verdicts) else EXIT_OK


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


#: The lengths Mitsuba's float32 handles: a radius at least ``sqrt(tiny)`` (its square is normal), a distance from
#: the camera at most 2**60 (``sqrt(max) / 16``: at 1.8e18 Mitsuba's hits are ours, at 5e18 some are missed).
MITSUBA_LENGTHS = (math.sqrt(float(np.finfo(np.float32).tiny)), 2.0**60)
#: The largest float32, which a light's ``pi L`` must not pass.
FLOAT32_MAX = float(np.finfo(np.float32).max)


def outside_mitsuba(scene) -> str:
    """Why Mitsuba cannot render ``scene`` as we do, or ``""``.

    Mitsuba stores rays and shapes in float32 and squares lengths (the hit's
    quadratic, a light's distance): a radius or distance outside
    :data:`MITSUBA_LENGTHS` is outside its range (a centre at 1e300, a scene
    scaled by 1e200 or by 1e-200). So is a sphere wholly nearer than its near
    clip (which it cannot see), a field of view of 180 degrees or more in
    float32 (its sensor refuses it), and a light whose ``pi L`` overflows
    float32. Such a scene is reported as not tested, with this reason.
    """
    from .mitsuba.scene import NEAR_CLIP, fov_degrees, scene_extent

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
    near = NEAR_CLIP * scene_extent(scene)
    for i, sphere in enumerate(scene.spheres):
        if distance(sphere.center) + sphere.radius < near:
            return f"outside Mitsuba's range: spheres[{i}] lies wholly within its near clip, {near:.2g} from the camera"
    fov = float(np.float32(fov_degrees(scene)))
    if not 0 < fov < 180:
        return f"outside Mitsuba's range: the horizontal field of view is {fov:g} degrees in float32, not in (0, 180)"
    for i, light in enumerate(scene.lights):
        if math.pi * max(light.rgb) > FLOAT32_MAX:
            return f"outside Mitsuba's range: lights[{i}]'s pi L is {math.pi * max(light.rgb):.3g}, beyond float32"
    return ""


def run_checks(args, check, describe, write_markdown) -> int:
    """Load every scene (all first, so a bad file fails before any work), choose the variant, check each.

    ``check(scene, variant, reason)`` returns an object with a ``summary``
    dict (``passed``: True, False, or None where the scene cannot be
    checked); ``describe(name, summary)`` is its one-line result on stderr;
    ``write_markdown(folder, results, variant, reason, untested)`` writes the
    Markdown file (``--report DIR``), ``untested`` the records of the scenes
    outside Mitsuba's range (:func:`outside_mitsuba`), which its index explains.
    Exit status :func:`exit_status`: 0 every scene passed, 1 some scene
    failed, :data:`NOT_TESTED` some scene was not tested and none failed.
    After the scenes, one line says which mutants of the reference
    (:mod:`validation.mutants`) no scene's check rejected
    (:func:`validation.mutants.unseen_text`), so a pass is not read as having
    seen them.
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
        write_markdown(Path(args.report), results, variant, reason, untested)
    if args.json:
        summaries = {name: result.summary for name, result in results.items()} | untested
        write_json(Path(args.json), {name: summaries[name] for name in scenes})
    records = {name: result.summary for name, result in results.items() if result.summary.get("mutants")}
    if records and (unseen := unseen_text(records)):
        tqdm.write(unseen, file=sys.stderr)
    return exit_status([result.summary["passed"] for result in results.values()]
                       + [record["passed"] for record in untested.values()])
