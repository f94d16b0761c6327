"""Mutants of the reference: realistic one-line bugs, and whether the checks against Mitsuba reject them.

A check that passes the reference says little until it is seen to fail a
wrong renderer. Each :class:`Mutant` here is one bug a developer could
really write, applied by swapping one equation function of the reference
through its module (``unittest.mock.patch.object`` on ``reference.equations.*``,
``reference.camera``, ``reference.dynamic_range`` or ``reference.post``; both
backends look each one up at render time), or, for the per-channel controls,
one weight of one channel changed in the scene our renderer is given.
Mitsuba's side is never changed. The validation commands run every mutant
on every scene (:func:`mutated`) and record, per scene, whether the mutant
changes our image at all and whether the check rejects it: the kill matrix.

A mutant that changes no pixel of any scene is *equivalent* there (it cannot
be seen by any check); one that changes pixels and is rejected by no scene is
a *blind spot* of the validation. One check's report calls a mutant that
changes nothing it compares *not seen by this check* (:data:`NOT_SEEN`: the
geometry check compares no shading), unless the mutant is declared equivalent
(its ``unseen``). :data:`MUTANTS` says, for each, what its bug is and what it
is expected to show.

Examples
--------
>>> [m.name for m in MUTANTS][:3]
['farther_root', 'strict_discriminant', 'exponent_plus_one']
>>> import reference.equations.shading as shading
>>> with mutated(MUTANTS_BY_NAME["exponent_plus_one"]):
...     float(shading.specular_report((0.0, 0.0, 1.0), (0.0, 0.5, 0.5), 3.0))
0.0625
>>> float(shading.specular_report((0.0, 0.0, 1.0), (0.0, 0.5, 0.5), 3.0))
0.125
"""

from __future__ import annotations

import importlib
import math
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, replace

from reference.equations.ops import NUMPY
from reference.equations.vectors import dot
from reference.scene import Scene


@dataclass(frozen=True)
class Mutant:
    """One bug: ``name``, what it does (``bug``), the functions it swaps and the scene change it makes, and,
    where no check can see it, why (``unseen``).

    ``patches``: ``(module, attribute, make)``, ``make(original)`` returning
    the function put in its place. ``scene``: a change of the scene our
    renderer is given (the per-channel controls), or ``None``.
    """

    name: str
    bug: str
    patches: tuple = ()
    scene: object = None
    unseen: str = ""


def _quadratic_report(sx, sy, A, B, C, r, ops):
    """The report's ``a``, ``b`` and discriminant, in the slopes' precision."""
    A, B, C, r = (ops.cast(v, sx) for v in (A, B, C, r))
    a = sx * sx + sy * sy + 1
    b = -2 * A * sx - 2 * B * sy - 2 * C
    return a, b, b * b - 4 * a * (A * A + B * B + C * C - r * r)


def _farther_root(original):
    def hit(sx, sy, A, B, C, r, ops=NUMPY):
        with ops.quiet():
            a, b, disc = _quadratic_report(sx, sy, A, B, C, r, ops)
            z = (-b + ops.sqrt(ops.where(disc >= 0, disc, 0))) / (2 * a)  # the bug: + for -
            return ops.where((disc >= 0) & (z >= 0), z, math.inf)
    return hit


def _strict_discriminant(original):
    def hit(sx, sy, A, B, C, r, ops=NUMPY):
        with ops.quiet():
            a, b, disc = _quadratic_report(sx, sy, A, B, C, r, ops)
            z = (-b - ops.sqrt(ops.where(disc > 0, disc, 0))) / (2 * a)
            return ops.where((disc > 0) & (z >= 0), z, math.inf)  # the bug: > for >=
    return hit


def _exponent_plus_one(original):
    return lambda w_camera, reflected, k, ops=NUMPY: original(w_camera, reflected, k + 1, ops)


def _lambert_unclamped(original):
    return lambda n, w_light, ops=NUMPY: dot(n, w_light)  # the bug: no max(0, .)


def _reflected_flipped(original):
    return lambda n, w_light: tuple(-c for c in original(n, w_light))


def _range_plus_one(original):
    def scale(settings, light_count):
        if settings.dynamic_range == "lights":
            return 1.0 / (light_count + 1)  # the bug: lights + 1
        return original(settings, light_count)
    return scale


def _band_shifted(original):
    def stripes(n, axis, count, low, high, ops=NUMPY):
        k = ops.minimum(count - 1, ops.floor((dot(n, axis) + 1) / 2 * count)) + 1  # the bug: + 1
        return ops.where(k - 2 * ops.floor(k / 2) == 0, high, low)
    return stripes


def _no_flip(original):
    return lambda array: array


def _yaw_flipped(original):
    return lambda yaw, pitch, roll: original(-yaw, pitch, roll)


def _own_sphere_shadows(original):
    return lambda blocker, which: True  # the bug: the point's own sphere is tested too


def _channel_lambert(channel: int, factor: float = 1.001):
    def perturb(scene: Scene) -> Scene:
        def one(weights):
            return tuple(w * factor if c == channel else w for c, w in enumerate(weights))
        return replace(scene, spheres=tuple(replace(s, lambert=one(s.lambert)) for s in scene.spheres))
    return perturb


HIT = "reference.equations.hit"
SHADING = "reference.equations.shading"

#: Every mutant the validation commands run, in the order of the kill matrix.
MUTANTS = (
    Mutant("farther_root", "the farther root of the quadratic chosen",
           ((HIT, "hit_report", _farther_root), (HIT, "hit_stable", _farther_root))),
    Mutant("strict_discriminant", "`>` for `>=` in the discriminant test (a tangent ray culled)",
           ((HIT, "hit_report", _strict_discriminant), (HIT, "hit_stable", _strict_discriminant)),
           unseen="its `>` is equivalent at any finite precision of comparison: it changes only rays whose "
                  "discriminant is exactly 0, and a tangent ray's verdict lies within the rounding bound of either "
                  "answer, so no check against another renderer can decide it (no pixel centre of these scenes is "
                  "one); it also computes the stable hit in the report form, which the campaign's universe check "
                  "rejects on a few stable scenes, by that form's rounding (the campaign's mutant table counts them)"),
    Mutant("exponent_plus_one", "the specular exponent k + 1",
           ((SHADING, "specular_report", _exponent_plus_one), (SHADING, "specular_stable", _exponent_plus_one))),
    Mutant("lambert_unclamped", "the Lambert term not clamped at 0", ((SHADING, "lambertian", _lambert_unclamped),)),
    Mutant("reflected_flipped", "the reflected vector's sign flipped", ((SHADING, "reflect", _reflected_flipped),)),
    Mutant("range_lights_plus_one", "dynamic range 1/(lights + 1)",
           (("reference.dynamic_range", "dynamic_range_scale", _range_plus_one),)),
    Mutant("stripe_band_shifted", "a stripe band shifted by one",
           (("reference.equations.albedo", "stripes", _band_shifted),)),
    Mutant("flip_left_out", "the vertical flip left out", (("reference.post", "flip", _no_flip),)),
    Mutant("yaw_sign_flipped", "the camera's yaw sign flipped",
           (("reference.camera", "world_from_camera_rotation", _yaw_flipped),)),
    Mutant("own_sphere_shadows", "a shadow ray that tests its own sphere",
           (("reference.equations.shadow", "may_shadow", _own_sphere_shadows),),
           unseen="changes no pixel of these scenes: a light counts only where n.l > 0, and there the segment "
                  "leaves the point's own sphere, which segment_blocked counts as a blocker only if the point is "
                  "inside it by more than a rounding; not equivalent: the campaign's shading check rejects it on a "
                  "few scenes, at points of spheres small against their distance (the campaign's mutant table "
                  "counts them)"),
    *(Mutant(f"lambert_{colour}_x1.001", f"the {colour} Lambert weight alone 0.1 % high (a per-channel control)",
             scene=_channel_lambert(c)) for c, colour in enumerate(("red", "green", "blue"))),
)
MUTANTS_BY_NAME = {m.name: m for m in MUTANTS}


@contextmanager
def mutated(mutant: Mutant):
    """Within the block, the reference renders with ``mutant``'s functions swapped in (scene changes aside:
    :func:`our_scene`)."""
    from unittest import mock

    with ExitStack() as stack:
        for module_name, attribute, make in mutant.patches:
            module = importlib.import_module(module_name)
            stack.enter_context(mock.patch.object(module, attribute, make(getattr(module, attribute))))
        yield mutant


def our_scene(mutant: Mutant, scene: Scene) -> Scene:
    """The scene our renderer is given under ``mutant`` (Mitsuba is always given ``scene``)."""
    return mutant.scene(scene) if mutant.scene is not None else scene


def verdict(changed: int, rejected: bool) -> str:
    """One cell of the kill matrix: ``rejected``, ``unchanged`` (the mutant changes no pixel) or ``accepted``."""
    return "rejected" if rejected else ("unchanged" if changed == 0 else "accepted")


#: The class, in one check's report, of a mutant that changes nothing the check compares on its scenes and is not
#: declared equivalent: it may change pixels this check does not compare (a shading bug in the geometry check).
NOT_SEEN = "not seen by this check"


def summary(records: dict[str, dict], field: str = "mutants", unchanged: str = "equivalent") -> dict[str, dict]:
    """Per mutant over the scenes' records: the scenes that reject it, those it changes, and its class.

    ``equivalent`` where it changes no pixel of any scene; ``blind spot``
    where it changes some and no scene rejects it; else ``rejected``.
    ``unchanged``: the class of a mutant that changes nothing the records
    compare, where it is not declared equivalent (its ``unseen`` text); one
    check's records give :data:`NOT_SEEN` (the records of every check: the
    default, ``equivalent``).
    """
    out = {}
    for mutant in MUTANTS:
        cells = {scene: r[field][mutant.name] for scene, r in records.items() if mutant.name in (r.get(field) or {})}
        rejecting = [s for s, c in cells.items() if c["rejected"]]
        changed = [s for s, c in cells.items() if c["changed_pixels"]]
        kind = "rejected" if rejecting else ("blind spot" if changed else
                                             ("equivalent" if mutant.unseen else unchanged))
        out[mutant.name] = {"bug": mutant.bug, "rejected_by": rejecting, "changes": changed, "class": kind,
                            "unseen": mutant.unseen}
    return out


#: One cell of the Markdown kill matrix per verdict.
CELL = {"rejected": "✗", "unchanged": "·", "accepted": "**pass**"}


def matrix_markdown(records: dict[str, dict], field: str = "mutants", unchanged: str = NOT_SEEN) -> list[str]:
    """The kill matrix of one check as Markdown lines: a row per scene, a column per mutant (✗ rejected,
    · unchanged, **pass**: changed and not rejected), then each mutant's class over all scenes (:func:`summary`,
    a mutant this check cannot see :data:`NOT_SEEN` by default)."""
    names = [m.name for m in MUTANTS]
    lines = ["| scene | " + " | ".join(f"`{n}`" for n in names) + " |", "|---|" + "---|" * len(names)]
    for scene, record in records.items():
        cells = record.get(field) or {}
        lines.append(f"| {scene} | " + " | ".join(
            CELL[verdict(cells[n]["changed_pixels"], cells[n]["rejected"])] if n in cells else "—" for n in names) + " |")
    classes = summary(records, field, unchanged)
    lines.append("| **class** | " + " | ".join(classes[n]["class"] for n in names) + " |")
    return lines


def cell(changed: int, rejected: bool) -> dict:
    """One scene's record of one mutant: the pixels it changes in our render, and whether the check rejects it."""
    return {"changed_pixels": int(changed), "rejected": bool(rejected)}


def rejected_text(cells: dict) -> str:
    """A scene's mutants in a few words: how many its check rejects, of how many that change its render.

    >>> rejected_text({"a": cell(3, True), "b": cell(0, False), "c": cell(2, False)})
    'rejects 1 of 2 mutants that change it'
    """
    changing = [c for c in cells.values() if c["changed_pixels"]]
    return f"rejects {sum(c['rejected'] for c in changing)} of {len(changing)} mutants that change it"


def unseen_text(records: dict[str, dict], field: str = "mutants") -> str:
    """One check's console line on the mutants its scenes leave unrejected (``""``: it rejects every one that is
    not declared equivalent).

    A pass says nothing of a bug the check did not see: this line names the
    mutants that change what the check compares and that no scene rejects
    (blind spots), those that some scene rejects and another, which they
    change, passes, and those that change nothing it compares on these
    scenes (:data:`NOT_SEEN`).

    >>> every = {m.name: cell(1, True) for m in MUTANTS}
    >>> unseen_text({"a": {"mutants": every}})
    ''
    >>> unseen_text({"a": {"mutants": {**every, "flip_left_out": cell(4, False), "yaw_sign_flipped": cell(0, False)}}})
    'warning: this check rejects 11 of the 13 mutants of the reference (validation/mutants.py) on these scenes; 1 changes what it compares and no scene rejects it: flip_left_out; 1 changes nothing it compares here (not seen by this check): yaw_sign_flipped'
    >>> unseen_text({"a": {"mutants": every}, "b": {"mutants": {**every, "exponent_plus_one": cell(7, False)}}})
    'warning: this check rejects 13 of the 13 mutants of the reference (validation/mutants.py) on these scenes; 1 passes on a scene it changes (rejected on others): exponent_plus_one (on b)'
    """
    classes = summary(records, field, NOT_SEEN)
    blind = [name for name, c in classes.items() if c["class"] == "blind spot"]
    not_seen = [name for name, c in classes.items() if c["class"] == NOT_SEEN]
    passing = {name: [scene for scene in c["changes"] if scene not in c["rejected_by"]]
               for name, c in classes.items() if c["class"] == "rejected"}
    passing = {name: scenes for name, scenes in passing.items() if scenes}
    if not blind and not not_seen and not passing:
        return ""
    rejected = sum(c["class"] == "rejected" for c in classes.values())
    parts = [f"{'warning' if blind or passing else 'note'}: this check rejects {rejected} of the {len(classes)} "
             "mutants of the reference (validation/mutants.py) on these scenes"]
    if blind:
        parts.append(f"{len(blind)} {'changes' if len(blind) == 1 else 'change'} what it compares and no scene "
                     f"rejects {'it' if len(blind) == 1 else 'them'}: {', '.join(blind)}")
    if passing:
        parts.append(f"{len(passing)} {'passes on a scene it changes' if len(passing) == 1 else 'pass on scenes they change'}"
                     " (rejected on others): "
                     + ", ".join(f"{name} (on {', '.join(scenes)})" for name, scenes in passing.items()))
    if not_seen:
        parts.append(f"{len(not_seen)} {'changes' if len(not_seen) == 1 else 'change'} nothing it compares here "
                     f"({NOT_SEEN}): {', '.join(not_seen)}")
    return "; ".join(parts)
