"""Dynamic range (report sections 5 and 7): the one scalar every brightness is multiplied by."""

from __future__ import annotations

from .scene import RenderSettings


def dynamic_range_scale(settings: RenderSettings, light_count: int) -> float:
    """The scalar every brightness is multiplied by.

    Report section 5: "The idea is simply to multiply every brightness by a
    scalar to bring down the maximum possible brightness (2, if each light is
    0 to 1) to our highest expressible value." With ``dynamic_range = "lights"``
    the scale is ``1 / max(1, number of lights)``; a number is used as it is.

    >>> from reference.scene import RenderSettings
    >>> dynamic_range_scale(RenderSettings(), 2), dynamic_range_scale(RenderSettings(dynamic_range=0.25), 2)
    (0.5, 0.25)
    """
    if settings.dynamic_range == "lights":
        return 1.0 / max(1, light_count)
    return float(settings.dynamic_range)

