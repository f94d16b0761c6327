"""The report's Lambertian + specular reflection as a Mitsuba BSDF (Python plugin).

Per channel ``c`` the report's reflected light is
``albedo_c (lambert_c max(0, n.l) + specular_c max(0, v.R)^k) L_c`` with
``R = 2(n.l)n - l`` ("the reflectance of the unit vector of the incoming light
by the normal vector"). Mitsuba's ``eval`` returns the BSDF times the cosine
foreshortening, and its lights are scaled so that a ``diffuse`` BSDF
(``reflectance cos / pi``) gives ``reflectance L cos`` (see
:mod:`validation.mitsuba.scene`: irradiance ``E = pi L``). So here::

    eval(wi, wo) = albedo(si) (lambert cos(wo) + specular max(0, wi.R(wo))^k) / pi

in the local shading frame (``n = (0, 0, 1)``, ``wi`` toward the camera, ``wo``
toward the light, ``R(wo) = (-wo.x, -wo.y, wo.z)``), 0 where ``wi`` is below the
surface, and, with ``gated = true``, 0 where ``wo`` is (the reference with
``shadows = true``: "a light counts at P only where n.l > 0"). With
``gated = false`` the specular term is the report's as written, not gated by
``n.l`` (a light behind a sphere lights its rim; docs/equations.md, "Choices"), and the
Lambert term is ``lambert max(0, cos(wo))``. This BSDF is ours: it contains the
report's formula, so where it shades a sphere, Mitsuba checks what surrounds it
(camera, intersection, light sampling, shadow rays), not the formula.
Which integrator calls it is each check's declaration
(:mod:`validation.attribution`): Mitsuba's ``direct``, or our
:mod:`validation.mitsuba.all_lights`. Spheres without a specular term use Mitsuba's
built-in ``diffuse`` instead, with no code of ours.
The weights ``lambert`` and ``specular`` are Mitsuba ``srgb`` textures, so that in
spectral variants they are spectra (a grey weight upsamples to a flat one) and the
product is taken per wavelength.

The flags declare a glossy reflection: with only delta flags Mitsuba's
``direct`` integrator skips light sampling and the image is black. Sampling
is cosine-weighted over the hemisphere (checked with ``mitsuba.chi2``).

Mitsuba is imported only in :func:`register`.
"""

from __future__ import annotations

#: The plugin name used in scene dictionaries.
NAME = "lambert_phong"


def register() -> None:
    """Register the BSDF with the current Mitsuba variant."""
    import drjit as dr
    import mitsuba as mi

    def _weight(rgb):
        """A per-channel weight as Mitsuba's ``srgb`` texture: the RGB itself, or its upsampled spectrum."""
        return mi.load_dict({"type": "srgb", "color": [float(v) for v in rgb], "unbounded": True})

    class LambertPhong(mi.BSDF):
        """Parameters: ``albedo`` (texture), ``lambert`` and ``specular`` (RGB), ``exponent`` (k), ``gated``."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            albedo = props["albedo"]  # a constant {"type": "rgb"} arrives as a colour, not a texture
            self.albedo = albedo if isinstance(albedo, mi.Texture) else mi.load_dict({"type": "srgb", "color": albedo})
            self.lambert = _weight(props.get("lambert", [1.0, 1.0, 1.0]))
            self.specular = _weight(props.get("specular", [0.0, 0.0, 0.0]))
            self.exponent = float(props.get("exponent", 20.0))
            self.gated = bool(props.get("gated", True))
            flags = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
            self.m_components = [flags]
            self.m_flags = flags

        def eval(self, ctx, si, wo, active=True):
            cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
            reflected = mi.Vector3f(-wo.x, -wo.y, wo.z)
            theta_c = dr.dot(si.wi, reflected)
            specular = dr.power(dr.maximum(0.0, theta_c), self.exponent)
            lambert, specular_weight = self.lambert.eval(si, active), self.specular.eval(si, active)
            terms = lambert * dr.maximum(0.0, cos_o) + specular_weight * specular
            value = self.albedo.eval(si, active) * terms * dr.inv_pi
            lit = (cos_o > 0) if self.gated else True
            return dr.select(active & (cos_i > 0) & lit, value, 0.0)

        def pdf(self, ctx, si, wo, active=True):
            cos_i, cos_o = mi.Frame3f.cos_theta(si.wi), mi.Frame3f.cos_theta(wo)
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            return dr.select(active & (cos_i > 0) & (cos_o > 0), pdf, 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            bs = dr.zeros(mi.BSDFSample3f)
            bs.wo = wo
            bs.pdf = self.pdf(ctx, si, wo, active)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection)
            bs.sampled_component = 0
            value = self.eval(ctx, si, wo, active)
            weight = dr.select(bs.pdf > 0, value / dr.maximum(bs.pdf, 1e-30), 0.0)
            return bs, weight

        def traverse(self, callback):
            callback.put_parameter("exponent", self.exponent, mi.ParamFlags.NonDifferentiable)

        def to_string(self):
            return (f"LambertPhong[lambert={self.lambert}, specular={self.specular}, "
                    f"exponent={self.exponent}, gated={self.gated}]")

    mi.register_bsdf(NAME, LambertPhong)
