"""The two numerics of a render: the report's formulas as written, or stable ones.

The scene file's ``render.numerics`` names one of two sets of formulas:
``"report"``, the report's own, line for line, and ``"stable"``, the same
quantities computed free of the cancellation, overflow and underflow that
make the report's fragile at extreme scales (docs/stability.md).
They differ in six places, the members of :class:`Numerics`: the hit, the
surface point and normal, the view vector, the light vector and its distance,
the specular term and saturation.
:func:`numerics_for` makes the set once per render, for one array type's
:class:`~reference.equations.ops.Ops`; the backends call its members and
never ask which set they hold. Each member is the equation of
:mod:`reference.equations` as its module holds it when the set is made.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from .equations import hit, lights, shading
from .equations.ops import NUMPY, Ops


@dataclass(frozen=True)
class Numerics:
    """One set of formulas, bound to one array type; see the module docstring.

    Attributes
    ----------
    name : str
        The scene file's value, ``"report"`` or ``"stable"``.
    hit : callable
        ``hit(sx, sy, A, B, C, r) -> z``, the closer root, ``inf`` for none.
    surface : callable
        ``surface(sx, sy, z, center, radius) -> (P, n)``, one hit per entry, 3-tuples.
    toward_camera : callable
        ``toward_camera(P) -> v``, "the unit vector toward the camera".
    toward_light : callable
        ``toward_light(direction, position, P) -> (w_light, distance)``, the unit vector toward a light.
    specular : callable
        ``specular(v, R, k)``, the specular term.
    saturate : callable
        ``saturate(values)``: what becomes of values that overflow or have no
        value (applied to light directions, to each light's running sum, and to
        the final image), elementwise on one array.
    """

    name: str
    hit: Callable
    surface: Callable
    toward_camera: Callable
    toward_light: Callable
    specular: Callable
    saturate: Callable


def saturate(values, ops: Ops = NUMPY):
    """Overflow saturates at the precision's largest finite value; a term with no
    defined value (``inf * 0``, ``x^NaN``) counts as 0.

    >>> saturate(np.array([np.inf, -np.inf, np.nan, 1.5])).tolist()
    [1.7976931348623157e+308, -1.7976931348623157e+308, 0.0, 1.5]
    """
    largest = ops.largest(values)
    return ops.where(ops.isnan(values), 0, ops.clip(values, -largest, largest))


def as_computed(values, ops: Ops = NUMPY):
    """The report's rule: values stay as IEEE arithmetic left them (``inf``, ``NaN``)."""
    return values


def overflowed(values: np.ndarray) -> int:
    """How many of ``values`` overflowed their precision: ``inf`` or ``NaN`` (as the report's formulas
    leave them), or at the largest finite value (where the stable ones saturate them)."""
    largest = np.finfo(values.dtype).max
    return int(np.count_nonzero(~np.isfinite(values)) + np.count_nonzero(values == largest)
               + np.count_nonzero(values == -largest))


def report(ops: Ops) -> Numerics:
    """``numerics = "report"``: the report's formulas, as written."""
    return Numerics("report", hit=partial(hit.hit_report, ops=ops), surface=partial(hit.surface_report, ops=ops),
                    toward_camera=partial(shading.toward_camera_report, ops=ops),
                    toward_light=partial(lights.toward_light, ops=ops),
                    specular=partial(shading.specular_report, ops=ops), saturate=partial(as_computed, ops=ops))


def stable(ops: Ops) -> Numerics:
    """``numerics = "stable"``."""
    return Numerics("stable", hit=partial(hit.hit_stable, ops=ops), surface=partial(hit.surface_stable, ops=ops),
                    toward_camera=partial(shading.toward_camera_stable, ops=ops),
                    toward_light=partial(lights.toward_light_stable, ops=ops),
                    specular=partial(shading.specular_stable, ops=ops), saturate=partial(saturate, ops=ops))


#: The sets by the scene file's name.
NUMERICS = {"report": report, "stable": stable}


def numerics_for(name: str, ops: Ops = NUMPY) -> Numerics:
    """The :class:`Numerics` a scene's ``render.numerics`` names, for the array type of ``ops``."""
    return NUMERICS[name](ops)
