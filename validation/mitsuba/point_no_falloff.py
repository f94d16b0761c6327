"""The report's point light, which has no falloff, as a Mitsuba emitter (Python plugin).

The report's light "strength" does not depend on distance; Mitsuba's ``point``
emitter falls off as ``1/d^2``. Rather than add an inverse-square option to the
reference (which would then be checked instead of the report's model), this
emitter is Mitsuba's point light without the ``1/d^2``: ``sample_direction``
returns the direction and distance to ``position`` and the weight
``intensity`` (which :mod:`validation.mitsuba.scene` sets to ``pi L``, as the
``irradiance`` of a directional light). This emitter is ours; the shadow rays
toward it are Mitsuba's ``ray_test``, and the integrator that samples it is the
check's (:mod:`validation.attribution`: Mitsuba's ``direct`` or our
:mod:`validation.mitsuba.all_lights`). ``intensity`` is Mitsuba's ``d65`` texture of the RGB,
as Mitsuba's parser makes of an emitter's ``rgb``: the RGB itself in RGB variants,
an emission spectrum whose colour is the RGB in spectral ones.

Mitsuba is imported only in :func:`register`.
"""

from __future__ import annotations

#: The plugin name used in scene dictionaries.
NAME = "point_no_falloff"


def register() -> None:
    """Register the emitter with the current Mitsuba variant."""
    import drjit as dr
    import mitsuba as mi

    class PointNoFalloff(mi.Emitter):
        """Parameters: ``position`` (world space), ``intensity`` (RGB)."""

        def __init__(self, props):
            mi.Emitter.__init__(self, props)
            self.m_flags = +mi.EmitterFlags.DeltaPosition
            self.position = mi.ScalarPoint3f(props.get("position", [0.0, 0.0, 0.0]))
            rgb = props.get("intensity", [1.0, 1.0, 1.0])
            rgb = [float(rgb)] * 3 if isinstance(rgb, (int, float)) else [float(v) for v in rgb]
            self.rgb = mi.ScalarColor3f(rgb)
            self.intensity = mi.load_dict({"type": "d65", "color": rgb})

        def sample_direction(self, it, sample, active=True):
            ds = mi.DirectionSample3f() if mi.variant().startswith("scalar") else dr.zeros(mi.DirectionSample3f)
            ds.p = mi.Point3f(self.position)
            ds.n = 0.0
            ds.uv = 0.0
            ds.time = it.time
            ds.pdf = 1.0
            ds.delta = True
            ds.emitter = self if mi.variant().startswith("scalar") else mi.EmitterPtr(self)
            offset = ds.p - it.p
            ds.dist = dr.norm(offset)
            ds.d = offset / ds.dist
            return ds, dr.select(active, self.strength(it, active), 0.0)

        def strength(self, it, active):
            """``intensity`` at the interaction's wavelengths (its RGB in RGB variants)."""
            si = mi.SurfaceInteraction3f() if mi.variant().startswith("scalar") else dr.zeros(mi.SurfaceInteraction3f)
            si.wavelengths = it.wavelengths
            return self.intensity.eval(si, active)

        def pdf_direction(self, it, ds, active=True):
            return mi.Float(0.0)

        def eval_direction(self, it, ds, active=True):
            return dr.select(active, self.strength(it, active), 0.0)

        def eval(self, si, active=True):
            return mi.Spectrum(0.0)

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            raise NotImplementedError("PointNoFalloff.sample_ray: not used by the direct integrators")

        def sample_wavelengths(self, si, sample, active=True):
            return mi.Spectrum(0.0), mi.Spectrum(1.0)

        def bbox(self):
            return mi.ScalarBoundingBox3f(self.position)

        def to_string(self):
            return f"PointNoFalloff[position={self.position}, intensity={self.rgb}]"

    mi.register_emitter(NAME, PointNoFalloff)
