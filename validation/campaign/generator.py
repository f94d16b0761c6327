"""The campaign's scenes: one scene file per ``(seed, index)``, drawn over the whole scene format.

Each scene is drawn by ``numpy.random.default_rng([seed, index])``, so scene
``index`` of seed ``S`` is the same on every machine, whatever the order the
cluster runs them in, and a resumed campaign draws what an uninterrupted one
draws. The scene is returned as a scene file's dictionary (the TOML's
tables), with the list of the features and special values it holds
(:data:`FEATURES`), which the campaign's database and report count.

The distribution (docs/campaign.md states it too):

- **scale**: every length (centres, radii, camera position, point lights)
  is multiplied by one scale ``s``: ``s = 1`` with probability 0.3, else
  ``10^U(-2, 2)`` (0.5) or ``10^U(-17, 17)`` (0.2), log-uniform over the
  lengths Mitsuba's float32 can square (``validation.runner.MITSUBA_LENGTHS``).
- **camera**: resolution ``N, M`` uniform in 4..20; ``field_of_view / focal_length``
  ``10^U(-1.5, 0.7)``, focal length ``s 10^U(-1, 1)``; position 0 (0.5) or
  ``s`` times a normal draw; yaw, pitch and roll each 0 (0.5), a multiple of
  90 degrees (0.15) or uniform in (-180, 180); specular exponent 0 (0.1), an
  integer 1..100 (0.3) or ``10^U(-2, 4)``.
- **render**: numerics report or stable (0.5 each), float32 or float64 (0.5
  each), samples 1 (0.7) or 2..3, shadows (0.5), backend numpy or drjit, post
  steps: none (0.6), a blur, a bloom of either falloff, or both.
- **spheres**: 1..6, each seen through a random point of the image plane at a
  distance ``10^U(0.2, 2)`` focal lengths from the camera, radius
  ``10^U(-2, -0.3)`` of that distance; albedo a constant (0.5), an RGB triple,
  stripes (one pattern or one per channel), axes along a coordinate axis
  (0.3); weights each 0 (0.2), an integer 1..3 (0.2) or uniform.
- **lights**: 0..4, directional or point (0.5 each), colours 0, 1 or uniform
  per channel, intensity 0 (0.05), an integer (0.2) or ``10^U(-2, 2)``;
  directions along an axis with probability 0.3.
- **special values**, each drawn with its probability: a ray tangent to a
  sphere at a pixel centre (0.15), a camera on (0.05), inside (0.05) or at
  the centre of (0.05) a sphere, touching (0.1), coincident (0.05) and nested
  (0.1) spheres, a light grazing a sphere at a visible point (0.1), a point
  light between two spheres with shadows on (0.15: the segment must stop at
  the light), a stripe pole at a pixel centre (0.1), integer coordinates (0.1).

Examples
--------
>>> scene, features = generate(1, 0)
>>> scene == generate(1, 0)[0] and scene != generate(1, 1)[0]
True
>>> set(features) <= set(FEATURES)
True
"""

from __future__ import annotations

import numpy as np

from reference.camera import world_from_camera_rotation

#: Bump when the distribution changes: a database of another generator version is not resumed.
GENERATOR_VERSION = 1

#: Every feature and special value a scene may hold, with what it means (the report's coverage table).
FEATURES = {
    "scale_extreme": "lengths scaled by 10^U(-17, 17)",
    "camera_moved": "camera position away from the origin",
    "camera_rotated": "nonzero yaw, pitch or roll",
    "right_angles": "a camera angle that is a multiple of 90 degrees",
    "exponent_zero": "specular exponent exactly 0",
    "exponent_integer": "integer specular exponent",
    "stable": "numerics = \"stable\"",
    "float32": "precision = \"float32\"",
    "samples": "samples > 1",
    "shadows": "shadows = true",
    "drjit": "backend = \"drjit\"",
    "blur": "a blur post step",
    "bloom": "a bloom post step",
    "many_spheres": "4 or more spheres",
    "stripes": "a striped albedo",
    "per_channel_albedo": "an albedo with its own function per channel",
    "zero_weight": "an ambient, Lambert or specular weight exactly 0",
    "no_lights": "no light",
    "point_light": "a point light",
    "directional_light": "a directional light",
    "axis_direction": "a light direction or stripe axis along a coordinate axis",
    "zero_intensity": "a light of intensity 0",
    "tangent_ray": "a sphere tangent to a pixel centre's ray",
    "camera_on_sphere": "the camera on a sphere's surface",
    "camera_inside_sphere": "the camera inside a sphere",
    "camera_at_centre": "the camera at a sphere's centre",
    "touching_spheres": "two spheres touching",
    "coincident_spheres": "two identical spheres",
    "nested_spheres": "a sphere inside another",
    "grazing_light": "a light grazing a sphere at a visible point",
    "light_between_spheres": "a point light between two spheres, shadows on",
    "stripe_pole": "a stripe pole at a pixel centre",
    "integer_coordinates": "centres and radii rounded to integers",
}


def _log_uniform(rng, low: float, high: float) -> float:
    return float(10.0 ** rng.uniform(low, high))


def _pick(rng, options, weights):
    return options[int(rng.choice(len(options), p=np.asarray(weights) / sum(weights)))]


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _axis(rng) -> list[float]:
    """A coordinate axis, either sign."""
    v = [0.0, 0.0, 0.0]
    v[int(rng.integers(3))] = float(rng.choice([-1.0, 1.0]))
    return v


def _direction(rng, features: set) -> list[float]:
    if rng.random() < 0.3:
        features.add("axis_direction")
        return _axis(rng)
    return [float(v) for v in _unit(rng.normal(size=3))]


def _weight(rng, features: set) -> float | list[float]:
    kind = _pick(rng, ("zero", "integer", "uniform", "rgb"), (0.2, 0.2, 0.4, 0.2))
    if kind == "zero":
        features.add("zero_weight")
        return 0.0
    if kind == "integer":
        return float(rng.integers(1, 4))
    if kind == "rgb":
        return [float(v) for v in rng.uniform(0, 1, 3)]
    return float(rng.uniform(0, 1))


def _stripes(rng, features: set, axis=None) -> dict:
    if axis is None:
        axis = _axis(rng) if rng.random() < 0.3 else [float(v) for v in _unit(rng.normal(size=3))]
        if all(abs(a) in (0.0, 1.0) for a in axis):
            features.add("axis_direction")
    return {"pattern": "stripes", "axis": list(axis), "count": int(rng.integers(1, 12)),
            "low": float(rng.uniform(0, 1)), "high": float(rng.uniform(0, 1))}


def _albedo(rng, features: set):
    kind = _pick(rng, ("constant", "rgb", "stripes", "per_channel"), (0.4, 0.2, 0.25, 0.15))
    if kind == "constant":
        return float(rng.uniform(0, 1))
    if kind == "rgb":
        return [float(v) for v in rng.uniform(0, 1, 3)]
    features.add("stripes")
    if kind == "stripes":
        return _stripes(rng, features)
    features.add("per_channel_albedo")
    return [_stripes(rng, features) if rng.random() < 0.6 else float(rng.uniform(0, 1)) for _ in range(3)]


def _pixel_direction(rng, n: int, m: int, fov: float, f: float, centre: bool) -> np.ndarray:
    """A camera-space ray direction ``(x/f, y/f, 1)`` through a pixel centre (``centre``) or any image point."""
    i, j = (int(rng.integers(n)), int(rng.integers(m))) if centre else (rng.uniform(0, n) - 0.5, rng.uniform(0, m) - 0.5)
    x = ((i + 0.5) / n - 0.5) * fov
    y = ((j + 0.5) / m - 0.5) * fov * m / n
    return np.array([x / f, y / f, 1.0])


def generate(seed: int, index: int) -> tuple[dict, list[str]]:
    """Scene ``index`` of campaign ``seed``: a scene file's dictionary, and the features it holds (sorted).

    Parameters
    ----------
    seed, index : int
        The campaign's seed and the scene's number, from 0.

    Returns
    -------
    scene : dict
        The TOML tables (``camera``, ``render``, ``spheres``, ``lights``), as
        :func:`reference.scenefile.scene_from_dict` reads them.
    features : list of str
        The keys of :data:`FEATURES` the scene holds.
    """
    rng = np.random.default_rng([seed, index])
    features: set[str] = set()
    scale_kind = _pick(rng, ("one", "moderate", "extreme"), (0.3, 0.5, 0.2))
    scale = {"one": 1.0, "moderate": _log_uniform(rng, -2, 2), "extreme": _log_uniform(rng, -17, 17)}[scale_kind]
    if scale_kind == "extreme":
        features.add("scale_extreme")

    # --- camera
    n, m = (int(v) for v in rng.integers(4, 21, 2))
    f = scale * _log_uniform(rng, -1, 1)
    fov = f * _log_uniform(rng, -1.5, 0.7)
    position = np.zeros(3)
    if rng.random() < 0.5:
        features.add("camera_moved")
        position = scale * rng.normal(size=3) * 3
    angles = []
    for _ in range(3):
        kind = _pick(rng, ("zero", "right", "any"), (0.5, 0.15, 0.35))
        angles.append(0.0 if kind == "zero" else float(90 * rng.integers(-2, 3)) if kind == "right"
                      else float(rng.uniform(-180, 180)))
        if kind == "right":
            features.add("right_angles")
    if any(angles):
        features.add("camera_rotated")
    exponent_kind = _pick(rng, ("zero", "integer", "any"), (0.1, 0.3, 0.6))
    exponent = {"zero": 0.0, "integer": float(rng.integers(1, 101)), "any": _log_uniform(rng, -2, 4)}[exponent_kind]
    if exponent_kind != "any":
        features.add(f"exponent_{exponent_kind}")

    # --- render
    render = {"numerics": _pick(rng, ("report", "stable"), (1, 1)), "precision": _pick(rng, ("float64", "float32"), (1, 1)),
              "samples": 1 if rng.random() < 0.7 else int(rng.integers(2, 4)), "shadows": bool(rng.random() < 0.5),
              "backend": _pick(rng, ("numpy", "drjit"), (1, 1))}
    post = []
    post_kind = _pick(rng, ("none", "blur", "bloom", "both"), (0.6, 0.15, 0.15, 0.1))
    if post_kind in ("blur", "both"):
        post.append({"op": "blur", "axis": _pick(rng, ("x", "y"), (1, 1)), "radius": int(rng.integers(0, 3))})
    if post_kind in ("bloom", "both"):
        post.append({"op": "bloom", "threshold": float(rng.uniform(0, 1)), "strength": float(rng.uniform(0, 2)),
                     "radius": int(rng.integers(0, 3)), "falloff": _pick(rng, ("linear", "quadratic"), (1, 1))})

    # --- spheres, drawn in camera space through the image, then moved with the camera
    rotation = world_from_camera_rotation(*angles)

    def world(p_camera) -> np.ndarray:
        return rotation @ np.asarray(p_camera, dtype=np.float64) + position

    spheres_camera = []  # (centre, radius) in camera space
    for _ in range(int(rng.integers(1, 7))):
        distance = f * _log_uniform(rng, 0.2, 2)
        d = _pixel_direction(rng, n, m, fov, f, centre=False)
        spheres_camera.append((_unit(d) * distance, distance * _log_uniform(rng, -2, -0.3)))
    if rng.random() < 0.15:  # a ray tangent to a sphere at a pixel centre: the centre r off the ray, square to it
        features.add("tangent_ray")
        d = _unit(_pixel_direction(rng, n, m, fov, f, centre=True))
        side = _unit(np.cross(d, rng.normal(size=3)))
        distance = f * _log_uniform(rng, 0.3, 1.5)
        radius = distance * _log_uniform(rng, -2, -0.5)
        spheres_camera.append((d * distance + side * radius, radius))
    for name in ("camera_on_sphere", "camera_inside_sphere", "camera_at_centre"):
        if rng.random() < 0.05:
            features.add(name)
            radius = f * _log_uniform(rng, -0.5, 1)
            offset = {"camera_on_sphere": radius, "camera_inside_sphere": radius * rng.uniform(0.1, 0.9),
                      "camera_at_centre": 0.0}[name]
            spheres_camera.append((_unit(rng.normal(size=3)) * offset, radius))
    (c0, r0) = spheres_camera[0]
    if rng.random() < 0.1:
        features.add("touching_spheres")
        r1 = r0 * _log_uniform(rng, -1, 0.5)
        spheres_camera.append((c0 + _unit(rng.normal(size=3)) * (r0 + r1), r1))
    if rng.random() < 0.05:
        features.add("coincident_spheres")
        spheres_camera.append((c0.copy(), r0))
    if rng.random() < 0.1:
        features.add("nested_spheres")
        r1 = r0 * rng.uniform(0.1, 0.8)
        spheres_camera.append((c0 + _unit(rng.normal(size=3)) * (r0 - r1) * rng.uniform(0, 1), r1))
    pole = None
    if rng.random() < 0.1:  # a stripe pole (u = 1) at a pixel centre: the centre on that pixel's ray
        features.add("stripe_pole")
        d = _unit(_pixel_direction(rng, n, m, fov, f, centre=True))
        distance = f * _log_uniform(rng, 0.3, 1.5)
        spheres_camera.append((d * distance, distance * _log_uniform(rng, -1.5, -0.5)))
        pole = len(spheres_camera) - 1
    integer = rng.random() < 0.1
    if integer:  # the camera's position too, so that a centre drawn at it stays there
        features.add("integer_coordinates")
        position = np.round(position)
    spheres = []
    for k, (c, r) in enumerate(spheres_camera):
        centre, radius = world(c), float(r)
        if integer:
            centre, radius = np.round(centre), float(max(1.0, round(radius)))
        albedo = _albedo(rng, features)
        if k == pole:
            features.add("stripes")
            albedo = _stripes(rng, features, axis=[float(v) for v in -_unit(rotation @ c)])
        spheres.append({"center": [float(v) for v in centre], "radius": radius, "albedo": albedo,
                        "ambient": _weight(rng, features), "lambert": _weight(rng, features),
                        "specular": _weight(rng, features)})
    if len(spheres) >= 4:
        features.add("many_spheres")

    # --- lights
    lights = []
    for _ in range(int(rng.integers(0, 5))):
        light = {"color": [float(v) for v in rng.choice([0.0, 1.0, rng.uniform(0, 1)], 3)] if rng.random() < 0.3
                 else [float(v) for v in rng.uniform(0, 1, 3)]}
        intensity_kind = _pick(rng, ("zero", "integer", "any"), (0.05, 0.2, 0.75))
        light["intensity"] = {"zero": 0.0, "integer": float(rng.integers(1, 4)),
                              "any": _log_uniform(rng, -2, 2)}[intensity_kind]
        if intensity_kind == "zero":
            features.add("zero_intensity")
        if rng.random() < 0.5:
            light["direction"] = _direction(rng, features)
        else:
            c, r = spheres_camera[int(rng.integers(len(spheres_camera)))]
            light["position"] = [float(v) for v in world(c + _unit(rng.normal(size=3)) * r * _log_uniform(rng, 0.1, 1.5))]
        lights.append(light)
    if rng.random() < 0.1:  # grazing: a directional light square to the normal at the sphere's point facing the camera
        features.add("grazing_light")
        c, r = spheres_camera[0]
        normal = -_unit(c) if np.linalg.norm(c) > 0 else np.array([0.0, 0.0, -1.0])
        w = _unit(np.cross(normal, rng.normal(size=3)))
        lights.append({"direction": [float(v) for v in rotation @ w], "intensity": 1.0})
    if len(spheres_camera) >= 2 and rng.random() < 0.15:  # a point light between two spheres, shadows on
        features.add("light_between_spheres")
        (a, ra), (b, rb) = spheres_camera[0], spheres_camera[1]
        gap = np.linalg.norm(b - a)
        if gap > ra + rb:
            t = ra + rng.uniform(0.2, 0.8) * (gap - ra - rb)
            between = a + (b - a) / gap * t
        else:
            between = (a + b) / 2
        lights.append({"position": [float(v) for v in world(between)], "intensity": 1.0})
        render["shadows"] = True
    for light in lights:
        features.add("point_light" if "position" in light else "directional_light")
    if not lights:
        features.add("no_lights")

    for key, value in (("stable", render["numerics"] == "stable"), ("float32", render["precision"] == "float32"),
                       ("samples", render["samples"] > 1), ("shadows", render["shadows"]),
                       ("drjit", render["backend"] == "drjit"),
                       ("blur", any(p["op"] == "blur" for p in post)),
                       ("bloom", any(p["op"] == "bloom" for p in post))):
        if value:
            features.add(key)
    render["post"] = post
    camera = {"focal_length": float(f), "field_of_view": float(fov), "resolution": [n, m],
              "specular_exponent": exponent, "position": [float(v) for v in position],
              "yaw": angles[0], "pitch": angles[1], "roll": angles[2]}
    return {"camera": camera, "render": render, "spheres": spheres, "lights": lights}, sorted(features)


def dict_without_empty(scene: dict) -> dict:
    """``scene`` with its empty lists left out, as TOML writes it (an empty ``lights`` array is fine too)."""
    return {k: v for k, v in scene.items() if v != []}


__all__ = ["FEATURES", "GENERATOR_VERSION", "generate", "dict_without_empty"]
