"""The Mitsuba side of the validation: what the checks hand to Mitsuba 3 and read back.

- :mod:`.scene`: our scene as a Mitsuba scene dictionary (``to_mitsuba_dict``, ``load_dict``);
- the plugins, registered with the current variant: :mod:`.phong_bsdf` (the report's specular term),
  :mod:`.stripes_texture` (the striped albedo), :mod:`.point_no_falloff` (a point light without
  ``1/d^2``), :mod:`.all_lights` (every light summed at a pixel centre);
- :mod:`.render` (Mitsuba's images) and :mod:`.trace` (its camera rays and hits of our rays);
- :mod:`.variant` (choosing the variant and the libLLVM) and :mod:`.probe` (a variant tried in a subprocess).

The checks (:mod:`validation.geometry`, :mod:`validation.shading`, ...) and the studies live one level up.
Mitsuba itself is imported only where a function needs it.
"""
