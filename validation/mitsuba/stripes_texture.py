"""The report's albedo, per channel a constant or a stripe pattern, as a Mitsuba texture.

Report section 1: "each sphere has an albedo (also per color channel), which
is simply a scalar value applied to our light function"; Fig. 2: "a sphere
painted with high and low albedo stripes". The pattern is evaluated from
Mitsuba's own surface interaction (its world-space normal ``si.n``), with the
scene file's rule: ``u = n.axis``, ``k = min(count - 1, floor((u + 1)/2 count))``,
``high`` for even ``k``, ``low`` for odd ``k``. A constant channel is the
pattern with ``count = 1`` and ``low = high``. Weights (``lambert_c``,
``ambient_c``) are folded into ``low`` and ``high`` by
:mod:`validation.mitsuba.scene`.

The pattern takes at most ``2^3`` RGB values (``low`` or ``high`` per channel);
each is one of Mitsuba's own textures, built once: ``srgb`` for a reflectance,
``d65`` for an emission (``emission = true``: the report's ambient). In RGB
variants both are the RGB value itself; in spectral variants ``srgb`` is the
value's Jakob & Hanika (2019) upsampled reflectance spectrum and ``d65`` that
spectrum scaled to the value's maximum times CIE D65 (Mitsuba's
``src/spectra/srgb.cpp`` and ``d65.cpp``), exactly what Mitsuba makes of a
constant ``rgb`` reflectance or emission.

Mitsuba is imported only in :func:`register`.
"""

from __future__ import annotations

#: The plugin name used in scene dictionaries.
NAME = "stripes_albedo"
CHANNELS = "rgb"


def register() -> None:
    """Register the texture with the current Mitsuba variant (idempotent per variant)."""
    import drjit as dr
    import mitsuba as mi

    class StripesAlbedo(mi.Texture):
        """Per channel ``c``: ``axis_c`` (unit, world space), ``count_c``, ``low_c``, ``high_c``; ``emission``."""

        def __init__(self, props):
            mi.Texture.__init__(self, props)
            self.channels = []
            for c in CHANNELS:
                axis = props.get(f"axis_{c}", [1.0, 0.0, 0.0])
                self.channels.append((mi.ScalarVector3f(axis), int(props.get(f"count_{c}", 1)),
                                      float(props.get(f"low_{c}", 0.0)), float(props.get(f"high_{c}", 0.0))))
            kind = "d65" if props.get("emission", False) else "srgb"
            #: the channels that vary, and one Mitsuba texture per combination of low (bit set) / high
            self.varying = [i for i, (_, count, low, high) in enumerate(self.channels) if count > 1 and low != high]
            self.values = []
            for combination in range(2 ** len(self.varying)):
                rgb = [high for _, _, _, high in self.channels]
                for bit, channel in enumerate(self.varying):
                    if combination >> bit & 1:
                        rgb[channel] = self.channels[channel][2]
                self.values.append(mi.load_dict({"type": kind, "color": rgb, **_unbounded(kind)}))

        def eval(self, si, active=True):
            odd = []
            for channel in self.varying:
                axis, count, _, _ = self.channels[channel]
                u = dr.dot(si.n, mi.Vector3f(axis))
                k = dr.minimum(count - 1, dr.floor((u + 1) / 2 * count))
                odd.append(k - 2 * dr.floor(k / 2) > 0.5)
            value = self.values[0].eval(si, active)
            for combination in range(1, len(self.values)):
                chosen = True
                for bit, is_odd in enumerate(odd):
                    chosen = chosen & (is_odd == bool(combination >> bit & 1))
                value = dr.select(chosen, self.values[combination].eval(si, active), value)
            return value

        def eval_1(self, si, active=True):
            return dr.mean(self.eval(si, active))

        def mean(self):
            return sum(0.5 * (low + high) for _, _, low, high in self.channels) / 3

        def is_spatially_varying(self):
            return bool(self.varying)

        def to_string(self):
            return f"StripesAlbedo[{self.channels}]"

    mi.register_texture(NAME, StripesAlbedo)


def _unbounded(kind: str) -> dict:
    """``srgb`` accepts values above 1 only when told (as Mitsuba's parser tells it for emitters)."""
    return {"unbounded": True} if kind == "srgb" else {}
