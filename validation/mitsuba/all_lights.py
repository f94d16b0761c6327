"""A deterministic direct-lighting integrator: every light, once, at each sample.

Mitsuba's built-in ``direct`` integrator picks *one* emitter per sample and
weights it by the emitter count; at fixed pixel-centre samples (stratified,
no jitter) that is always the same emitter, so with several lights its
pixel-centre image is not their sum. This integrator visits every light
instead, with Mitsuba's own pieces: the camera ray, ``scene.ray_intersect``,
each emitter's ``sample_direction``, the shadow ray ``scene.ray_test`` of
``si.spawn_ray_to`` (as ``Scene::sample_emitter_direction`` does), the BSDF's
``eval`` and the surface's own emission (the report's ambient,
``si.emitter(scene).eval``). Emission does not light other spheres here: the
report's ambient belongs to its own sphere. ``shadows = false`` (the
scene's own setting, :mod:`validation.attribution`) traces no shadow ray.
``front_steps = n`` steps over up to ``n`` back-facing hits, as
:func:`validation.mitsuba.trace.trace_front` does: with the camera inside
``n`` spheres, the report's visible surface is the nearest front-facing hit
(it culls a sphere whose closer root is behind the camera). Its steps are
``trace_front``'s: the first of :func:`validation.mitsuba.trace.step_past`,
grown by ``GROWTH`` up to ``RETRIES`` times where the restarted ray meets
the sphere it has just left again.

This integrator is ours, not Mitsuba's: where it renders, Mitsuba computes
the camera rays, the intersections, the shadow rays and its emitters' and
BSDFs' values, while the sum over lights, what is summed and when a light
counts are our code. Which checks it renders is declared in
:mod:`validation.attribution` (the pixel-centre comparison, the z-test on some
scenes, the spectral study, the equal-work row of :mod:`validation.bench`). The radiance is a ``mi.Spectrum``: three channels in RGB variants, the
sampled wavelengths' values in spectral ones.

Mitsuba is imported only in :func:`register`.
"""

from __future__ import annotations

#: The plugin name used in scene dictionaries.
NAME = "all_lights"


def register() -> None:
    """Register the integrator with the current Mitsuba variant."""
    import drjit as dr
    import mitsuba as mi

    from .trace import GROWTH, RETRIES, STEP_ROUNDOFFS, storage_roundoff

    first = STEP_ROUNDOFFS * storage_roundoff(mi.variant())
    scalar = mi.variant().startswith("scalar")

    class AllLights(mi.SamplingIntegrator):
        def __init__(self, props):
            mi.SamplingIntegrator.__init__(self, props)
            self.shadows = bool(props.get("shadows", True))
            self.front_steps = int(props.get("front_steps", 0))

        def front(self, scene, ray, active):
            """The nearest front-facing hit: up to ``front_steps`` back faces stepped over along the ray."""
            si = scene.ray_intersect(mi.Ray3f(ray), active)
            # the smallest sphere's radius: the step's scale where |ray.o| + t is 0 (as step_past)
            scale = min((dr.min(shape.bbox().extents()) / 2 for shape in scene.shapes()), default=1.0)
            if self.front_steps == 0:
                return si
            rounds = self.front_steps * (RETRIES + 1)
            if scalar:
                last, last_t, eps, tries = None, 0.0, 0.0, 0
                for round in range(rounds + 1):
                    if not si.is_valid():
                        return si
                    t = dr.norm(si.p - ray.o)
                    if si.shape.id() == last:  # the sphere just left, met again within rounding
                        tries, eps = tries + 1, eps * GROWTH
                        if tries > RETRIES:
                            break
                    elif dr.dot(si.n, ray.d) <= 0:
                        return si
                    else:
                        last, last_t, eps, tries = si.shape.id(), t, first * dr.maximum(dr.norm(ray.o) + t, scale), 0
                    if round == rounds:
                        break
                    si = scene.ray_intersect(mi.Ray3f(ray.o + (last_t + eps) * ray.d, ray.d))
                si.t = dr.inf  # still on a back face, or on the sphere left: a miss, as in trace_front
                return si
            width = dr.width(si.t)
            last, left = dr.zeros(mi.UInt32, width), mi.Bool(False)  # the sphere the ray last left, if any
            last_t, eps, tries = dr.zeros(mi.Float, width), dr.zeros(mi.Float, width), dr.zeros(mi.UInt32, width)
            for _ in range(rounds):
                t, key = dr.norm(si.p - ray.o), dr.reinterpret_array(mi.UInt32, si.shape)
                again = mi.Bool(active) & si.is_valid() & left & (key == last)
                back = mi.Bool(active) & si.is_valid() & ~again & (dr.dot(si.n, ray.d) > 0)
                tries = dr.select(again, tries + 1, dr.select(back, 0, tries))
                again &= tries <= RETRIES
                eps = dr.select(again, eps * GROWTH,
                                dr.select(back, first * dr.maximum(dr.norm(ray.o) + t, scale), eps))
                last_t, last, left = dr.select(back, t, last_t), dr.select(back, key, last), left | back
                go = back | again
                si = dr.select(go, scene.ray_intersect(mi.Ray3f(ray.o + (last_t + eps) * ray.d, ray.d), go), si)
            key = dr.reinterpret_array(mi.UInt32, si.shape)
            unresolved = si.is_valid() & ((left & (key == last)) | (dr.dot(si.n, ray.d) > 0))
            si.t = dr.select(unresolved, dr.inf, si.t)  # a miss, as trace_front leaves such a ray
            return si

        def sample(self, scene, sampler, ray, medium=None, active=True):
            si = self.front(scene, ray, active)
            valid = mi.Bool(active) & si.is_valid()
            if scalar and not valid:  # a miss has no shape to ask for its BSDF
                return mi.Spectrum(0.0), valid, []
            ctx = mi.BSDFContext()
            bsdf = si.bsdf(ray)
            emitter = si.emitter(scene, valid)  # the sphere's own emission: the report's ambient
            if emitter is None:  # scalar variants: no emitter here
                radiance = mi.Spectrum(0.0)
            else:
                radiance = dr.select(valid, emitter.eval(si, valid), 0.0)
            for emitter in scene.emitters():
                if mi.has_flag(emitter.flags(), mi.EmitterFlags.Surface):
                    continue
                ds, weight = emitter.sample_direction(si, mi.Point2f(0.5, 0.5), valid)
                if self.shadows:
                    blocked = scene.ray_test(si.spawn_ray_to(ds.p), valid)
                    visible = (valid and not blocked) if scalar else valid & ~blocked
                else:
                    visible = valid
                f = bsdf.eval(ctx, si, si.to_local(ds.d), visible)
                radiance += dr.select(visible, f * weight, 0.0)
            return radiance, valid, []

        def to_string(self):
            return f"AllLights[shadows={self.shadows}]"

    mi.register_integrator(NAME, AllLights)
