"""The stiff cases: named scenes and ray fans, each with the reason it is stiff.

Every case is a scene (rendered whole by :func:`reference.render`) and, for
the geometric cases, a fan of rays through its sphere at chosen impact
distances (sent through :func:`reference.equations.hit.hit_report` and
:func:`reference.equations.hit.hit_stable` directly). Scenes are in camera space
(the camera at the origin looking along +Z), one sphere each, built in
float64; the render stores them in the precision under test. The cases that
hold a NaN or an infinity are built from the dataclasses directly, since the
scene loader rejects them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from fractions import Fraction

import numpy as np

from reference import Light, Scene, Sphere, scene_from_dict
from reference.scene import Camera, RenderSettings, unchecked


@dataclass(frozen=True)
class Case:
    """One named case.

    name : short identifier (the table's row name).
    reason : why it is stiff, in one sentence.
    scene : the scene; its ``render.numerics`` and ``precision`` are replaced per run.
    fan : ``(sx, sy)`` float64 ray slopes for the hit functions, or ``None``.
    exact : ``False`` where an input is NaN or infinite (no exact answer; only
        non-finite outputs are counted).
    saturates : precisions in which the sum over lights overflows before the
        dynamic-range scale, so the stable mode saturates it (no shading bound there).
    """

    name: str
    reason: str
    scene: Scene
    fan: tuple[np.ndarray, np.ndarray] | None = None
    exact: bool = True
    saturates: tuple[str, ...] = ()

    @property
    def distance_over_radius(self) -> float:
        """``|centre| / r`` of the case's (first) sphere."""
        sphere = self.scene.spheres[0]
        return math.hypot(*sphere.center) / sphere.radius


#: Gaps ``(|centre| - r)/r`` of the cameras near a sphere's surface.
NEAR_SURFACE_GAPS = (1e-3, 1e-6, 1e-9, 1e-12)
#: Their centre's direction: 17 degrees off the optical axis.
NEAR_SURFACE_DIRECTION = (0.3, -1.5e-3, 1.0)

#: Impact distances ``|l|/r`` of a fan: across the disk, and grazing at ``r (1 -+ 10^-k)``.
GRAZING_EXPONENTS = tuple(range(1, 15))


def fan_rays(center, radius: float, impacts, azimuths: int = 4, max_slope: float = 1e6):
    """Slopes of rays whose line passes at ``impacts * radius`` from the centre.

    The rays turn away from the centre's direction ``c/|c|`` by
    ``asin(impact/|c|)`` along ``azimuths`` directions perpendicular to it;
    rays that cannot be written as ``(sx, sy, 1)`` with slopes up to
    ``max_slope`` are left out, and so are impacts beyond ``|c|``.
    """
    c = np.asarray(center, dtype=np.float64)
    distance = float(np.linalg.norm(c))
    towards = c / distance
    helper = np.array([0.0, 1.0, 0.0]) if abs(towards[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = helper - towards * (helper @ towards)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(towards, e1)
    sx, sy = [], []
    for impact in impacts:
        sine = impact * radius / distance
        if sine >= 1:
            continue
        cosine = math.sqrt(1 - sine * sine)
        for k in range(azimuths):
            phi = 2 * math.pi * (k + 0.125) / azimuths
            d = cosine * towards + sine * (math.cos(phi) * e1 + math.sin(phi) * e2)
            if d[2] > 0 and max(abs(d[0]), abs(d[1])) <= max_slope * d[2]:
                sx.append(d[0] / d[2])
                sy.append(d[1] / d[2])
    return np.array(sx), np.array(sy)


def standard_impacts():
    """``|l|/r`` across the disk and beyond, and grazing at ``1 -+ 10^-k``, ``k = 1..14``."""
    across = np.linspace(0.0, 1.5, 16)
    grazing = [1 + sign * 10.0 ** -k for k in GRAZING_EXPONENTS for sign in (-1, 1)]
    return np.concatenate([across, grazing])


def cases(resolution: int = 24) -> tuple[Case, ...]:
    """All cases, with ``resolution x resolution`` images."""
    n = resolution
    out = [
        _geometric("benign", "a unit sphere five radii away: the baseline where both modes are accurate",
                   (0.3, -0.2, 5.0), 1.0, n),
    ]
    for distance in (100, 200, 2000, 4100, 10_000):
        out.append(_geometric(
            f"far_unit_{distance}",
            f"a unit sphere at {distance} radii (Ray Tracing Gems ch. 7): b^2 and 4ac agree in all but "
            f"the digits of r^2, which the textbook discriminant loses once distance/r passes 1/sqrt(u)",
            (0.3, -0.2, float(distance)), 1.0, n))
    for radius, distance in ((1e-2, 1e6), (1e-3, 1e6)):
        ratio = distance / radius
        out.append(_geometric(
            f"far_small_{ratio:.0e}".replace("+", ""),
            f"a sphere of radius {radius:g} at {distance:g} (distance/r = {ratio:.0e}): past 1/sqrt(u) of "
            f"float64 the textbook discriminant is all rounding",
            (0.3 * radius, -0.2 * radius, distance), radius, n))
    gap = 3.0
    out.append(_geometric(
        "huge_close", "a sphere of radius 1e6 seen from 3 units off its surface: c = A^2+B^2+C^2-r^2 is a "
        "difference of numbers near 1e12 whose true value is 6e6",
        _along((1e-3, -2e-3, 1.0), 1e6 + gap), 1e6, n, field_of_view=1.0))
    out.append(_geometric(
        "near_touch", "the camera 1e-6 radii from the surface: z ~ 1e-6 comes from cancelling c, and the "
        "visible cap is 1.4e-3 rad wide",
        _along((1e-4, -2e-4, 1.0), 1.0 + 1e-6), 1.0, n, field_of_view=4e-3))
    for gap in NEAR_SURFACE_GAPS:
        out.append(_near_surface(gap, n))
    out.append(_geometric(
        "on_surface", "the camera exactly on the surface (c = 0 exactly, centre (1, 4, 8)/8, r = 9/8): "
        "every forward ray hits at z = 0, where P = 0 leaves the view vector undefined",
        (0.125, 0.5, 1.0), 1.125, n, field_of_view=1.0))
    out.append(_geometric(
        "inside", "the camera inside the sphere: the closer root is negative and the report culls it "
        "(no hit anywhere)",
        (0.1, -0.05, 0.3), 1.0, n, field_of_view=1.0))
    out.append(_geometric(
        "grazing", "rays at impact distance r(1 -+ 1e-k), k = 1..14, off axis: the discriminant is a tiny "
        "difference and z depends on it through a square root",
        (0.8, -0.6, 6.0), 1.0, n))
    out.append(_geometric(
        "wide_fov", "a field of view of slopes up to 1e5: a = sx^2+sy^2+1 ~ 1e10 and the hit is at z ~ 1e-4, "
        "almost perpendicular to the axis",
        (5.0, 0.3, 5e-5), 1.0, n, field_of_view=2e5))
    for scale in (1e20, 1e-20):
        out.append(_geometric(
            f"scale_{scale:.0e}".replace("+", ""),
            f"the benign scene with every length times {scale:.0e}: squared lengths "
            f"{'overflow' if scale > 1 else 'underflow'} in float32 (1e{40 if scale > 1 else -40})",
            (0.3 * scale, -0.2 * scale, 5.0 * scale), scale, n))
    for k in (0.0, 1e-6, 1e4, 1e6, 1e8):
        out.append(_shading(
            f"specular_k{k:g}".replace("+", ""),
            "specular exponent " + {0.0: "0: x^0 = 1 everywhere the cosine is kept",
                                    1e-6: "1e-6: x^k is a step at x = 0"}.get(
                k, f"{k:g}: rounding puts v.R a little above 1, and x^k amplifies it"),
            n, specular_exponent=k))
    for intensity in (20.0, 1e6, 1e30):
        out.append(_shading(
            f"intensity_{intensity:g}".replace("+", ""),
            f"light intensity {intensity:g}: radiance far above the displayable range", n,
            intensity=intensity))
    out.append(replace(_shading(
        "float32_overflow", "two lights of intensity 2e38: each term fits float32, their sum (4.8e38) does "
        "not, although the scaled radiance (2.4e38) does", n, intensity=2e38, lights=2), saturates=("float32",)))
    out.extend(_invalid(n))
    return tuple(out)


def near_surface_centre(direction, gap: float) -> tuple[float, float, float]:
    """A centre about ``1 + gap`` from the origin along ``direction``, exact in float32, for ``r = 1``.

    The coordinates are integers times ``2^-23`` (``A`` and ``C``) and a
    float32 ``B``, so both precisions store the same centre and the same gap:
    ``A`` and ``C`` are the rounded direction times ``(1 + gap) 2^23``, with
    ``C`` then moved by up to 32 units to the value whose ``B`` (the root of
    what is left of ``(1 + gap)^2``, rounded to float32) gives the gap closest
    to ``gap``. ``B`` must be small (``|B| < ~1e-3``) for float32's rounding
    of ``B^2`` to stay below ``gap``.
    """
    unit = 2.0**23
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d) * (1 + gap) * unit
    A, C0 = round(float(d[0])), round(float(d[2]))
    target = (1 + Fraction(gap)) ** 2 * unit**2
    best = None
    for C in range(C0 - 32, C0 + 33):
        rest = target - A * A - C * C
        if rest <= 0:
            continue
        B = math.copysign(float(np.float32(math.sqrt(rest))), d[1])
        stored_gap = _gap(Fraction(A), Fraction(B), Fraction(C), Fraction(unit))
        if best is None or abs(stored_gap - gap) < abs(best[0] - gap):
            best = (stored_gap, (A / unit, B / unit, C / unit))
    return best[1]


def _gap(A: Fraction, B: Fraction, C: Fraction, r: Fraction) -> float:
    """``(|centre| - r)/r``, to a float's accuracy (``c/(r (|centre| + r))`` with ``c`` exact)."""
    c = A * A + B * B + C * C - r * r
    return float(c / (r * (Fraction(math.sqrt(float(A * A + B * B + C * C))) + r)))


def _near_surface(gap: float, n: int) -> Case:
    center = near_surface_centre(NEAR_SURFACE_DIRECTION, gap)
    stored_gap = _gap(*(Fraction(v) for v in center), Fraction(1))
    return _geometric(
        f"near_surface_{gap:.0e}".replace("+", ""),
        f"the camera {stored_gap:.3g} radii from the surface of a unit sphere 17 degrees off the axis "
        f"(the same stored centre in both precisions): c = A^2+B^2+C^2-r^2 is {2 * stored_gap:.1e} of "
        f"|centre|^2, the rest of it cancels, and kappa ~ 1/gap",
        center, 1.0, n, field_of_view=1.0)


def _along(direction, distance: float):
    d = np.asarray(direction, dtype=np.float64)
    return tuple(float(v) for v in d / np.linalg.norm(d) * distance)


def _framing(center, radius: float) -> float:
    """A field of view (at ``f = 1``) that frames a sphere on the optical axis with a margin."""
    return 3.0 * radius / center[2]


def _scene_dict(center, radius, n, field_of_view, specular_exponent=20.0, intensity=1.0, lights=1):
    directions = ([0.3, 0.2, -1.0], [-0.2, 0.4, -1.0])[:lights]
    return {
        "camera": {"resolution": [n, n], "field_of_view": field_of_view, "specular_exponent": specular_exponent},
        "spheres": [{"center": list(center), "radius": radius, "ambient": 0.05, "lambert": 0.7, "specular": 0.5}],
        "lights": [{"direction": d, "intensity": intensity} for d in directions],
    }


def _geometric(name, reason, center, radius, n, field_of_view=None):
    fov = _framing(center, radius) if field_of_view is None else field_of_view
    scene = scene_from_dict(_scene_dict(center, radius, n, fov), name)
    return Case(name, reason, scene, fan=fan_rays(center, radius, standard_impacts()))


def _shading(name, reason, n, lights=1, **shading):
    """The shading scene: an odd resolution, and the first light placed so that the
    centre pixel sees the exact peak of the highlight (``v.R = 1``), where rounding
    can put the computed ``v.R`` above 1 (in float32 it does, for this centre)."""
    center, radius = (0.13, -0.05, 4.0), 1.0
    data = _scene_dict(center, radius, n | 1, 0.8, lights=lights, **shading)
    data["lights"][0]["direction"] = _mirror_of_view(center, radius)
    return Case(name, reason, scene_from_dict(data, name))


def _mirror_of_view(center, radius):
    """``l = 2 (n.v) n - v`` at the hit of the ray ``(0, 0, 1)``: there ``R = v``."""
    A, B, C = center
    p = np.array([0.0, 0.0, C - math.sqrt(radius**2 - A * A - B * B)])
    n = (p - np.asarray(center)) / radius
    v = np.array([0.0, 0.0, -1.0])
    return [float(x) for x in 2 * (n @ v) * n - v]


def _invalid(n):
    """Inputs the scene types reject, built without their checks: only non-finite outputs are counted."""
    base = scene_from_dict(_scene_dict((0.1, -0.05, 4.0), 1.0, n, 0.8), "invalid")
    sphere, light = base.spheres[0], base.lights[0]
    nan = math.nan

    def variant(spheres=None, lights=None, camera=None):
        return Scene(camera=camera or base.camera, render=RenderSettings(), spheres=spheres or base.spheres,
                     lights=lights or base.lights, source="<code>")

    return (
        Case("nan_center", "a NaN sphere coordinate: every comparison with it is false",
             variant(spheres=(unchecked(Sphere, center=(nan, 0.0, 4.0), radius=1.0, albedo=sphere.albedo,
                                        ambient=sphere.ambient, lambert=sphere.lambert, specular=sphere.specular),)),
             exact=False),
        Case("nan_light", "a NaN light direction: n.l and v.R are NaN on every hit",
             variant(lights=(unchecked(Light, direction=(nan, 0.0, -1.0)),)), exact=False),
        Case("inf_intensity", "an infinite light intensity: inf times a zero term is NaN",
             variant(lights=(unchecked(Light, direction=light.direction, intensity=math.inf),)), exact=False),
        Case("nan_exponent", "a NaN specular exponent: x^NaN is NaN",
             variant(camera=unchecked(Camera, resolution=(n, n), field_of_view=0.8, specular_exponent=nan)), exact=False),
    )
