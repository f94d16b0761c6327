"""``raycast validate geometry``: our camera and hits against Mitsuba 3's, ray by ray.

Three comparisons on every pixel, of what Mitsuba computes here: its camera
and its ray/sphere intersection (the spheres are given bare, with no BSDF or
light; :func:`validation.attribution.geometry`):

1. **camera**: Mitsuba's ``sensor.sample_ray`` at each pixel centre against our
   primary ray (the angle between the directions);
2. **geometry**: our primary rays given to Mitsuba's ``scene.ray_intersect``:
   hit mask, which sphere, ``z`` and the normal against ours;
3. **image**: Mitsuba's ``aov`` integrator (its camera, its intersection; hit
   position and shape index at pixel centres) against our render, end to end,
   so our camera mapping, orientation and flip are checked too.

Where the two disagree the disagreement must be explained: a pixel whose ray
passes a sphere's silhouette within the rounding error of the hit decision,
or a tie between two spheres within the rounding error of ``z``, or a sphere
that contains the camera (the report culls the far root, Mitsuba sees the
inside wall: comparison 3 only; comparison 2 skips back-facing hits, see
:func:`validation.mitsuba.trace.trace_front`), or a camera on a sphere's
surface within rounding: a root within its ``E_t`` of the ray's start (the
camera, or Mitsuba's near clip in comparison 3), so that whether the sphere
is in front is decided by rounding (:meth:`validation.bounds.Margins.at_start`). Any other disagreement, and any ``z`` or normal outside
its error bound, fails the scene.

The error bounds (:mod:`validation.bounds`) are first-order rounding errors
of the hit decision, ``z`` and the normal, times the safety factor ``K``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reference.camera import world_from_camera_rotation
from reference.output import write_png
from reference import render
from reference.scene import Scene

from . import attribution
from .bounds import SAFETY_FACTOR, Margins, Roundoff, at_sphere, camera_ray_bound, margins
from .mitsuba.scene import NEAR_CLIP, load_dict, scene_extent, to_mitsuba_dict
from .mitsuba.trace import sensor_rays, trace_front
from .mutants import MUTANTS, NOT_SEEN, cell, matrix_markdown, mutated, our_scene, rejected_text
from .rays import contains_camera, primary_rays, render_ours
from .records import FLAG, NUMBER, OBJECT, TEXT, Field, Schema, write_text
from .report_pictures import Pictures, explained_text, write_index
from .runner import RUN_FIELDS, run_checks
from .timing import timed
from .mitsuba.variant import describe_libllvm, loaded_libllvm


# --- Mitsuba's side ------------------------------------------------------------------------------


def aov_image(mi, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Mitsuba's ``aov`` render at pixel centres: world hit position (N, M, 3) and our sphere index (N, M).

    Mitsuba's ``shape_index`` numbering differs between variants, so each
    value is mapped to the sphere on whose surface its pixels' positions lie.
    """
    data = to_mitsuba_dict(scene, attribution.geometry(scene), spp=1, jitter=False)
    image = np.array(mi.render(load_dict(data), spp=1), dtype=np.float64)
    position, shape_index = image[..., :3], np.rint(image[..., 3]).astype(np.int64)
    ours = np.full(shape_index.shape, -1, dtype=np.int64)
    hit = shape_index != 0
    centres = np.array([s.center for s in scene.spheres], dtype=np.float64).reshape(-1, 3)
    radii = np.array([s.radius for s in scene.spheres], dtype=np.float64)
    for value in np.unique(shape_index[hit]):
        mine = shape_index == value
        gap = np.abs(np.linalg.norm(position[mine][:, None, :] - centres[None], axis=-1) - radii) / radii
        ours[mine] = np.argmin(np.median(gap, axis=0))
    return position, ours


# --- the comparisons -----------------------------------------------------------------------------


#: Why a pixel's disagreement is explained, by code in the explanation image.
REASONS = {1: "silhouette", 2: "tie", 3: "camera inside sphere", 4: "near clip", 5: "camera on surface"}
#: The reasons comparison 2 can give: its rays step over back-facing hits (:func:`trace_front`), so a
#: sphere containing the camera is not seen there, and they are not clipped near the camera. Those two
#: reasons are comparison 3's alone; the pixels they explain are counted there.
RAY_REASONS = (1, 2, 5)


def explain(ours: np.ndarray, theirs: np.ndarray, marg: Margins, inside: np.ndarray, start=0.0,
            stepped: np.ndarray | None = None) -> np.ndarray:
    """Per pixel, 0 where the two sphere indices agree, else the code of :data:`REASONS` (-1: unexplained).

    ``ours`` and ``theirs`` are sphere indices (-1: no hit) on the same rays.
    Silhouette: the ray is within ``E_disc`` of grazing either sphere. Tie:
    both spheres are hit and their ``t`` differ by at most ``E_t`` of each.
    Camera inside: Mitsuba's sphere contains the camera (comparison 3). Near
    clip (code 4) is decided by the caller, which knows the near-clip distance.
    Camera on surface (code 5): either sphere's closer root is within its
    ``E_t`` of the rays' ``start`` (:meth:`validation.bounds.Margins.at_start`;
    ``start``: 0, or per pixel where the rays start on Mitsuba's near clip),
    so whether it lies in front of the camera is decided within rounding.
    A tie (code 2) with a far wall, too (comparison 2): ``stepped`` (N, M)
    marks the rays where our hit lies within its ``E_t`` of a stretch
    Mitsuba's trace stepped over past another sphere's back face
    (:meth:`validation.mitsuba.trace.Hits.stepped_over`): our sphere's front
    wall and the far wall of the sphere the ray leaves (which the report
    culls) are at the same distance within that step and rounding. A hit on
    that far wall itself is no tie: it is the culled root, so the caller
    marks only hits on another sphere that are their sphere's closer root
    (:meth:`validation.bounds.Margins.far_wall_tie`; the far wall of a sphere
    that coincides with the one left would otherwise pass).
    """
    on_surface = marg.at_start(start)
    codes = np.where(ours == theirs, 0, -1)
    differ = np.nonzero(codes)
    for i, j in zip(*differ):
        a, b = int(ours[i, j]), int(theirs[i, j])
        involved = [k for k in (a, b) if k >= 0]
        if any(abs(marg.disc[k, i, j]) <= marg.e_disc[k, i, j] for k in involved):
            codes[i, j] = 1
        elif a >= 0 and b >= 0 and abs(marg.t[a, i, j] - marg.t[b, i, j]) <= marg.e_t[a, i, j] + marg.e_t[b, i, j]:
            codes[i, j] = 2
        elif b >= 0 and inside[b]:
            codes[i, j] = 3
        elif any(on_surface[k, i, j] for k in involved):
            codes[i, j] = 5
        elif a >= 0 and stepped is not None and stepped[i, j]:
            codes[i, j] = 2
    return codes


def _angle_deg(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Angle between rows of unit-ish vectors, degrees (robust at small angles)."""
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    w = w / np.linalg.norm(w, axis=-1, keepdims=True)
    return np.degrees(2 * np.arctan2(np.linalg.norm(u - w, axis=-1), np.linalg.norm(u + w, axis=-1)))


#: One scene's record in ``raycast validate geometry --json`` (an object keyed by scene name).
SCHEMA = Schema("one scene of raycast validate geometry --json", RUN_FIELDS + (
    Field("pixels", NUMBER, "pixels compared, N M"),
    Field("mask_disagreements", NUMBER, "comparison 2: pixels where one renderer hits a sphere and the other none"),
    Field("sphere_disagreements", NUMBER, "comparison 2: pixels where both hit, different spheres"),
    Field("unexplained_disagreements", NUMBER, "comparison 2: disagreements neither a silhouette nor a tie explains"),
    Field("explained", OBJECT, "comparison 2: explained disagreements per reason (RAY_REASONS of REASONS; "
                               "a reason absent: none)"),
    Field("max_rel_z_error", NUMBER, "comparison 2: largest |z_mitsuba - z|/z where both hit the same sphere"),
    Field("z_beyond_bound", NUMBER, "comparison 2: pixels whose z error exceeds E_t"),
    Field("max_normal_angle_deg", NUMBER, "comparison 2: largest angle between the normals, degrees"),
    Field("normal_beyond_bound", NUMBER, "comparison 2: pixels whose normal angle exceeds E_n"),
    Field("max_camera_ray_angle_deg", NUMBER, "comparison 1: largest angle between Mitsuba's camera ray and ours"),
    Field("camera_ray_angle_bound_deg", NUMBER, "comparison 1: its bound, K u_s max(1, s_X, s_Y) "
                                                "(validation.bounds.camera_ray_bound), degrees"),
    Field("camera_rays_beyond_bound", NUMBER, "comparison 1: camera rays beyond the bound"),
    Field("image_disagreements", NUMBER, "comparison 3: pixels whose sphere differs from ours"),
    Field("image_unexplained", NUMBER, "comparison 3: of them, unexplained"),
    Field("image_explained", OBJECT, "comparison 3: explained disagreements per reason (REASONS; a reason absent: none)"),
    Field("image_max_position_error", NUMBER, "comparison 3: largest distance of Mitsuba's hit position from ours"),
    Field("image_position_beyond_bound", NUMBER, "comparison 3: pixels whose position error exceeds its bound"),
    Field("worst_z_error_to_bound", NUMBER, "largest z error over its bound (above 1: beyond)"),
    Field("worst_normal_angle_to_bound", NUMBER, "largest normal angle over its bound"),
    Field("worst_camera_angle_to_bound", NUMBER, "largest camera-ray angle over its bound"),
    Field("load_seconds", NUMBER, "seconds to render ours and load the scene into Mitsuba"),
    Field("intersect_seconds", NUMBER, "seconds of trace_front (synchronised)"),
    Field("intersect_compile_seconds", NUMBER, "of them, JIT compile (Dr.Jit's kernel history)"),
    Field("intersect_kernel_seconds", NUMBER, "of them, kernel execution"),
    Field("intersect_kernel_cache_hits", TEXT, "kernels found in Dr.Jit's cache / kernels launched"),
    Field("seconds", NUMBER, "seconds of the whole scene's check"),
    Field("passed", FLAG, "no unexplained disagreement and every error within its bound"),
    Field("mutants", OBJECT, "the three comparisons on each mutant of the reference (validation.mutants): {name: "
          "{changed_pixels: pixels whose z, sphere or normal it changes, rejected: a comparison fails}}"),
))


@dataclass(frozen=True)
class GeometryCheck:
    """The outcome of one scene: the JSON summary and the images of what disagrees."""

    summary: dict
    images: dict
    pictures: Pictures | None = None  # ours, Mitsuba's and their difference, for every report (report_pictures)


def _differ(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per pixel, whether two renders' outputs differ (NaN equal to NaN), any trailing axis reduced."""
    differ = (a != b) & ~(np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f" else a != b
    return differ.reshape(differ.shape[0], differ.shape[1], -1).any(axis=-1)


def mutant_cells(scene: Scene, variant: str, reason: str, ours, mutants=MUTANTS) -> dict:
    """The three comparisons on each mutant of the reference (:mod:`validation.mutants`), Mitsuba given ``scene``.

    ``ours``: the reference's z, sphere and normal outputs. A mutant that
    changes none of them at any pixel is not compared; one that fails a
    comparison is rejected.
    """
    cells = {}
    for mutant in mutants:
        mine_scene = our_scene(mutant, scene)
        with mutated(mutant):
            mine = render(mine_scene, outputs=("z", "sphere", "normal"))
            changed = _differ(mine.z, ours.z) | _differ(mine.sphere, ours.sphere) | _differ(mine.normal, ours.normal)
            rejected = bool(changed.any()) and not check_scene(mine_scene, variant, reason, mitsuba_side=scene,
                                                               mutants=()).summary["passed"]
        cells[mutant.name] = cell(np.count_nonzero(changed), rejected)
    return cells


def check_scene(scene: Scene, variant: str, reason: str = "", *, mitsuba_side: Scene | None = None,
                mutants=MUTANTS) -> GeometryCheck:
    """Run the three comparisons on ``scene`` (the variant must be set), and on each of ``mutants``
    (:func:`mutant_cells`); see the module docstring.

    ``mitsuba_side``: a different scene for Mitsuba to render (negative
    controls: a sphere moved in one of the two must fail).
    """
    import mitsuba as mi

    start = time.perf_counter()
    n, m = scene.camera.resolution
    roundoff = Roundoff.of(variant, scene.render.precision)
    rays = primary_rays(scene)
    marg = margins(scene, rays, roundoff)
    inside = contains_camera(scene)
    ours = render_ours(scene, ("z", "sphere", "normal"))

    theirs_scene = scene if mitsuba_side is None else mitsuba_side
    mi_scene = load_dict(to_mitsuba_dict(theirs_scene, attribution.geometry(theirs_scene)))
    loaded = time.perf_counter()

    # 1. camera
    _, d_sensor = sensor_rays(mi, mi_scene.sensors()[0], n, m)
    camera_angle = _angle_deg(d_sensor.reshape(-1, 3), rays.direction.reshape(-1, 3)).reshape(n, m)
    camera_bound = math.degrees(camera_ray_bound(scene, roundoff))

    # 2. geometry: our rays through Mitsuba's ray_intersect
    hits, timing = timed(variant, trace_front, mi, mi_scene, rays.origin, rays.direction.reshape(-1, 3))
    theirs = hits.index.reshape(n, m)
    mask_disagree = (theirs >= 0) != (ours.sphere >= 0)
    sphere_disagree = (theirs >= 0) & (ours.sphere >= 0) & (theirs != ours.sphere)
    codes = explain(ours.sphere, theirs, marg, np.zeros_like(inside),
                    stepped=marg.far_wall_tie(hits, ours.sphere, ours.z * rays.length))
    same = (theirs >= 0) & (theirs == ours.sphere)
    z_theirs = hits.distance.reshape(n, m) / rays.length
    rel_z = np.zeros((n, m))
    rel_z[same] = np.abs(z_theirs[same] - ours.z[same]) / ours.z[same]
    rotation = world_from_camera_rotation(scene.camera.yaw, scene.camera.pitch, scene.camera.roll)
    n_ours_world = ours.normal @ rotation.T
    normal_angle = np.zeros((n, m))
    normal_angle[same] = _angle_deg(hits.normal.reshape(n, m, 3)[same], n_ours_world[same])
    k_same = np.where(same, ours.sphere, 0)
    e_t, e_n = at_sphere(marg.e_t, k_same), at_sphere(marg.e_normal, k_same)
    z_error = np.where(same, np.abs(z_theirs - np.where(same, ours.z, 0)) * rays.length, 0.0)
    z_beyond = same & (z_error > e_t)
    normal_beyond = same & (np.radians(normal_angle) > e_n)

    # 3. image: Mitsuba's camera and aov integrator, end to end
    position, aov_ids = aov_image(mi, theirs_scene)
    near = NEAR_CLIP * scene_extent(scene)
    ray_start = near * rays.length  # Mitsuba's camera rays start on the near-clip plane
    image_codes = explain(ours.sphere, aov_ids, marg, inside, ray_start)
    near_clip = (image_codes == -1) & (ours.sphere >= 0) & (aov_ids < 0) & (ours.z * rays.length <= 2 * near)
    image_codes[near_clip] = 4
    image_same = (aov_ids >= 0) & (aov_ids == ours.sphere)
    p_ours = rays.origin + (np.where(ours.sphere >= 0, ours.z, 0.0) * rays.length)[..., None] * rays.direction
    p_error = np.zeros((n, m))
    p_error[image_same] = np.linalg.norm(position[image_same] - p_ours[image_same], axis=-1)
    image_beyond = image_same & (p_error > e_t + math.radians(camera_bound) * np.linalg.norm(p_ours, axis=-1))
    # our hit within E_t of Mitsuba's ray start: Mitsuba may see the same sphere's far wall (code 5)
    seen_past = image_beyond & at_sphere(marg.at_start(ray_start), np.where(image_same, ours.sphere, 0)).astype(bool)
    image_codes[seen_past] = 5
    image_beyond &= ~seen_past
    seconds = time.perf_counter() - start

    unexplained = int(np.count_nonzero(codes < 0))
    summary = {
        "variant": variant,
        "variant_reason": reason,
        "libllvm": loaded_libllvm(),
        "pixels": int(n * m),
        "mask_disagreements": int(np.count_nonzero(mask_disagree)),
        "sphere_disagreements": int(np.count_nonzero(sphere_disagree)),
        "unexplained_disagreements": unexplained,
        "explained": {REASONS[c]: int(np.count_nonzero(codes == c)) for c in RAY_REASONS if np.any(codes == c)},
        "max_rel_z_error": float(rel_z.max(initial=0.0)),
        "z_beyond_bound": int(np.count_nonzero(z_beyond)),
        "max_normal_angle_deg": float(normal_angle.max(initial=0.0)),
        "normal_beyond_bound": int(np.count_nonzero(normal_beyond)),
        "max_camera_ray_angle_deg": float(camera_angle.max()),
        "camera_ray_angle_bound_deg": camera_bound,
        "camera_rays_beyond_bound": int(np.count_nonzero(camera_angle > camera_bound)),
        "image_disagreements": int(np.count_nonzero(image_codes)),
        "image_unexplained": int(np.count_nonzero(image_codes < 0)),
        "image_explained": {REASONS[c]: int(np.count_nonzero(image_codes == c))
                            for c in REASONS if np.any(image_codes == c)},
        "image_max_position_error": float(p_error.max(initial=0.0)),
        "image_position_beyond_bound": int(np.count_nonzero(image_beyond)),
        "worst_z_error_to_bound": _worst_ratio(z_error, e_t, same),
        "worst_normal_angle_to_bound": _worst_ratio(np.radians(normal_angle), e_n, same),
        "worst_camera_angle_to_bound": float(camera_angle.max() / camera_bound),
        "load_seconds": loaded - start,
        "intersect_seconds": timing.wall,
        "intersect_compile_seconds": timing.compile,
        "intersect_kernel_seconds": timing.execution,
        "intersect_kernel_cache_hits": f"{timing.cache_hits}/{timing.kernels}",
        "seconds": seconds,
    }
    summary["passed"] = (summary["unexplained_disagreements"] == 0 and summary["z_beyond_bound"] == 0
                         and summary["normal_beyond_bound"] == 0 and summary["camera_rays_beyond_bound"] == 0
                         and summary["image_unexplained"] == 0 and summary["image_position_beyond_bound"] == 0)
    summary["mutants"] = mutant_cells(scene, variant, reason, ours, mutants)
    summary["seconds"] = time.perf_counter() - start
    SCHEMA.check(summary)
    images = {}
    if np.any(codes) or z_beyond.any() or normal_beyond.any():
        images["geometry"] = _code_image(codes, z_beyond | normal_beyond)
    if np.any(image_codes) or image_beyond.any():
        images["image"] = _code_image(image_codes, image_beyond)
    return GeometryCheck(summary, images, Pictures(n_ours_world * 0.5 + 0.5, hits.normal.reshape(n, m, 3) * 0.5 + 0.5,
                                                   rel_z, codes, REASONS, "relative z error", "world-space normals"))


def _worst_ratio(error: np.ndarray, bound: np.ndarray, where: np.ndarray) -> float:
    """The largest ``error / bound`` over ``where`` (0 if empty): how much of its bound an error uses."""
    if not where.any():
        return 0.0
    return float(np.max(error[where] / bound[where]))


#: Colours of the difference images: agree (black), explained (by reason), unexplained (red).
_COLOURS = {0: (0, 0, 0), 1: (0.2, 0.4, 1.0), 2: (1.0, 1.0, 0.2), 3: (0.3, 0.3, 0.3), 4: (0.2, 1.0, 0.2),
            -1: (1.0, 0.0, 0.0)}


def _code_image(codes: np.ndarray, beyond: np.ndarray) -> np.ndarray:
    image = np.zeros(codes.shape + (3,))
    for code, colour in _COLOURS.items():
        image[codes == code] = colour
    image[beyond] = (1.0, 0.0, 1.0)
    return image


# --- the command ---------------------------------------------------------------------------------


def _row(name: str, s: dict) -> str:
    return (f"| {name} | {s['pixels']} | {s['mask_disagreements']} | {s['sphere_disagreements']} | "
            f"{s['unexplained_disagreements']} | {s['max_rel_z_error']:.2e} ({s['worst_z_error_to_bound']:.2g}) | "
            f"{s['max_normal_angle_deg']:.2e} ({s['worst_normal_angle_to_bound']:.2g}) | "
            f"{s['max_camera_ray_angle_deg']:.2e} / {s['camera_ray_angle_bound_deg']:.2e} | "
            f"{s['image_disagreements']} ({s['image_unexplained']}) | "
            f"{s['intersect_seconds']:.3f} ({s['intersect_compile_seconds']:.3f}) | "
            f"{'pass' if s['passed'] else '**FAIL**'} |")


def bounds_text(s: dict) -> str:
    """Each comparison's largest error beside its bound, in a few words (the console line and the index).

    >>> bounds_text({"max_rel_z_error": 3e-6, "worst_z_error_to_bound": 0.016, "max_normal_angle_deg": 8e-4,
    ...              "worst_normal_angle_to_bound": 0.011, "max_camera_ray_angle_deg": 5.8e-6,
    ...              "camera_ray_angle_bound_deg": 5.5e-5})
    'max rel z 3.0e-06 (0.016 of its bound), normal 8.0e-04° (0.011 of its bound), camera ray 5.8e-06° (bound 5.5e-05°)'
    """
    return (f"max rel z {s['max_rel_z_error']:.1e} ({s['worst_z_error_to_bound']:.2g} of its bound), "
            f"normal {s['max_normal_angle_deg']:.1e}° ({s['worst_normal_angle_to_bound']:.2g} of its bound), "
            f"camera ray {s['max_camera_ray_angle_deg']:.1e}° (bound {s['camera_ray_angle_bound_deg']:.1e}°)")


def write_markdown(folder: Path, results: dict[str, GeometryCheck], variant: str, reason: str,
                   untested: dict | None = None) -> None:
    """The Markdown report (a table of every scene) and its difference images, written atomically; ``untested``:
    the records of the scenes not compared (:func:`validation.runner.outside_mitsuba`), listed with why."""
    untested = untested or {}
    lines = [
        "# Geometry validation against Mitsuba 3", "",
        f"Variant: `{variant}` ({reason}; {describe_libllvm(loaded_libllvm())}). Bounds: K = {SAFETY_FACTOR:g} times the first-order rounding error "
        "(see `validation/bounds.py`).", "",
        "| scene | pixels | mask diff | sphere diff | unexplained | max rel z error (worst error / bound) "
        "| max normal angle, deg (worst angle / bound) | max camera ray angle / bound (deg) "
        "| image diff (unexplained) | intersect s (of it compile) | result |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, check in results.items():
        lines.append(_row(name, check.summary))
    for name, record in untested.items():
        lines.append(f"| {name} | — | — | — | — | — | — | — | — | — | NOT TESTED: {record['not_tested']} |")
    if any(check.images for check in results.values()):  # the legend of the disagreement images, where written
        lines += ["", "Explained disagreements: silhouette (blue), tie (yellow), camera inside a sphere (grey), "
                  "near clip (green); unexplained (red); z or normal beyond its bound (magenta).", ""]
    lines += ["", "Every scene's pictures, ours, Mitsuba's and their difference, are in `index.md`.", ""]
    for name, check in results.items():
        explained = ", ".join(f"{k}: {v}" for k, v in check.summary["explained"].items()) or "none"
        image_explained = ", ".join(f"{k}: {v}" for k, v in check.summary["image_explained"].items()) or "none"
        lines.append(f"- **{name}**: rays explained — {explained}; image explained — {image_explained}.")
        for kind, image in check.images.items():
            png = folder / f"{name}_{kind}.png"
            folder.mkdir(parents=True, exist_ok=True)
            write_png(png, image)
            lines.append(f"  ![{name} {kind}]({png.name})")
    lines += ["", "## Mutants of the reference", "",
              "Each mutant (`validation/mutants.py`) is a one-line bug swapped into the reference, or one channel's "
              "Lambert weight changed in the scene it renders; Mitsuba's side is unchanged. The check rejects it (✗) "
              "where one of its comparisons fails; · : it changes no z, sphere or normal. A mutant that changes none "
              f"on any scene is {NOT_SEEN} (a shading bug, say), unless it is declared equivalent.", "",
              *matrix_markdown({name: check.summary for name, check in results.items()})]
    write_text(folder / "geometry.md", "\n".join(lines) + "\n")
    write_index(folder, "geometry", results, _describe, untested)


def _describe(name: str, s: dict) -> str:
    return (f"{name}: {'pass' if s['passed'] else 'FAIL'} ({s['mask_disagreements']} mask, "
            f"{s['sphere_disagreements']} sphere disagreements, {s['unexplained_disagreements']} unexplained; "
            f"{bounds_text(s)}; {rejected_text(s['mutants'])}; {s['seconds']:.2f} s)"
            + (f"; {why}" if (why := explained_text(s["explained"])) else ""))


def main(args) -> int:
    """``raycast validate geometry SCENE... [--variant V] [--report DIR] [--json FILE]``."""
    return run_checks(args, check_scene, _describe, write_markdown)
