"""The report's shading: ambient + Lambertian + specular, per colour channel.

Report section 1: "Ambient light is simple: this component is always there and
always at a strength of 1. Lambertian reflectance is zero or the dot product of
the surface normal and the unit vector toward the light source (whichever is
greater), and specular reflectance is calculated in a multi-step process". Per
channel ``c``, with ``L_c = color_c * intensity``::

    I_c = albedo_c(P) (ambient_c + sum_lights L_c (lambert_c max(0, n.l)
                                                   + specular_c max(0, v.R)^k))

One function per term (:func:`lambertian`, :func:`reflect` and
:func:`specular_report`, the view vector :func:`toward_camera_report`), one
for a light's share of the sum (:func:`add_light`) and one for the albedo's
factor (:func:`shaded`). The specular term and the view vector have a stable
form beside the report's (``render.numerics = "stable"``).
"""

from __future__ import annotations

from .ops import NUMPY, Ops
from .vectors import dot, unit_stable


def lambertian(n, w_light, ops: Ops = NUMPY):
    """"zero or the dot product of the surface normal and the unit vector toward
    the light source (whichever is greater)": ``max(0, n.l)``.

    >>> float(lambertian((0.0, 0.0, -1.0), (0.0, 0.6, -0.8))), float(lambertian((0.0, 0.0, -1.0), (0.0, 0.0, 1.0)))
    (0.8, 0.0)
    """
    return ops.maximum(0, dot(n, w_light))


def reflect(n, w_light):
    """"the reflectance of the unit vector of the incoming light by the normal
    vector": ``R = 2 (n.l) n - l``. Arguments in the order of
    :func:`lambertian`: the normal, then the light.

    >>> reflect((0.0, 0.0, -1.0), (0.0, 0.6, -0.8))
    (0.0, -0.6, -0.8)
    """
    twice = 2 * dot(n, w_light)
    return tuple(twice * n_i - w_i for n_i, w_i in zip(n, w_light))


def toward_camera_report(p, ops: Ops = NUMPY):
    """"the unit vector toward the camera" at points ``p``: ``-P/|P|``.

    >>> [float(c) for c in toward_camera_report((0.0, 3.0, 4.0))]
    [-0.0, -0.6, -0.8]
    """
    with ops.quiet():
        length = ops.sqrt(dot(p, p))
        return tuple(-c / length for c in p)


def toward_camera_stable(p, ops: Ops = NUMPY):
    """``-P/|P|`` with the length by ``hypot`` (:func:`reference.equations.vectors.unit_stable`), free of
    overflow where ``|P|^2`` would overflow.

    >>> [float(c) for c in toward_camera_stable((0.0, 3e300, 4e300))]
    [-0.0, -0.6, -0.8]
    >>> [float(c) for c in toward_camera_report((0.0, 3e300, 4e300))]
    [-0.0, -0.0, -0.0]
    """
    return unit_stable(tuple(-c for c in p), ops=ops)


def specular_report(w_camera, reflected, k, ops: Ops = NUMPY):
    """The report's three steps, as written.

    "1. Let "thetaC" be the dot product of the unit vector toward the camera and
    the reflectance of the unit vector of the incoming light by the normal
    vector. 2. Let b be the maximum of 0 and thetaC. 3. Let the final specular
    reflectance be b raised to the "specularconstant"": ``max(0, v.R)^k``.
    Rounding can put ``v.R`` a little above 1, which a large ``k`` amplifies.

    >>> float(specular_report((0.0, 0.6, 0.8), (0.0, 0.6, 0.8), 10.0)), float(specular_report((0.0, 0.0, 1.0), (0.0, 0.5, 0.5), 3.0))
    (1.0, 0.125)
    """
    with ops.quiet():
        return ops.power(ops.maximum(0, dot(w_camera, reflected)), k)


def specular_stable(w_camera, reflected, k, ops: Ops = NUMPY):
    """The same term with ``thetaC`` clamped to ``[0, 1]``: ``clip(v.R, 0, 1)^k``.

    >>> float(specular_stable((1.0, 0.0, 0.0), (1.0 + 2.0**-52, 0.0, 0.0), 1e20))
    1.0
    >>> float(specular_report((1.0, 0.0, 0.0), (1.0 + 2.0**-52, 0.0, 0.0), 1e20))
    inf
    """
    return ops.power(ops.clip(dot(w_camera, reflected), 0, 1), k)


def add_light(total, rgb, lambert, specular, lam, spec, lit=None, ops: Ops = NUMPY):
    """One light's share of the sum: ``total_c + L_c (lambert_c max(0, n.l) + specular_c max(0, v.R)^k)``.

    "Once we combine these values, weighted according to our sphere's
    attributes, we have a brightness for the pixel". Per channel ``c`` of the
    3-tuples ``total``, ``rgb`` (``L_c``), ``lambert`` and ``specular`` (the
    sphere's weights); ``lam`` is :func:`lambertian`, ``spec`` the specular
    term, either ``None`` where its weights are 0 on every sphere (it is not
    computed, and adds nothing). ``lit`` (``shadows = true``): 1 where the light
    reaches the point, 0 where it is blocked.

    A specular weight of 0 adds nothing even where the term is not finite: the
    sphere has no specular term, as a scene whose weights are all 0 has none.
    (In report numerics a camera on a surface leaves ``v = -P/|P|`` undefined
    at ``P = 0``; IEEE's ``0 * nan`` would make the pixel NaN on a sphere the
    term does not belong to.) A nonzero weight keeps a non-finite term.

    >>> [float(c) for c in add_light((0.125,) * 3, (1.0, 0.5, 0.0), (1.0,) * 3, (0.5,) * 3, 0.75, 0.25)]
    [1.0, 0.5625, 0.125]
    >>> [float(c) for c in add_light((0.0,) * 3, (1.0,) * 3, (1.0,) * 3, (0.0, 0.0, 1.0), 0.5, float("nan"))]
    [0.5, 0.5, nan]
    """
    out = []
    for c in range(3):
        term = lambert[c] * lam if lam is not None else 0
        if spec is not None:
            with ops.quiet():
                absent = (specular[c] == 0) & ~ops.isfinite(spec)
            term = term + ops.where(absent, 0, specular[c] * spec)
        if lit is not None:
            term = term * lit
        out.append(total[c] + rgb[c] * term)
    return tuple(out)


def shaded(albedo, total):
    """The albedo applied: "each sphere has an albedo (also per color channel), which is simply a scalar
    value applied to our light function": ``I_c = albedo_c total_c``.

    >>> shaded((1.0, 0.4, 0.0), (0.5, 0.5, 0.5))
    (0.5, 0.2, 0.0)
    """
    return tuple(a * t for a, t in zip(albedo, total))
