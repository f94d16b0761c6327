"""The NumPy backend: the report's loop over rays and spheres, as tiles of arrays on threads.

:mod:`.loop` cuts the image into tiles and renders them on one thread per
CPU; :mod:`.zbuffer` finds each sample's nearest hit, :mod:`.radiance` shades
it, :mod:`.shadows` tests its shadow segments. Every formula they apply is a
function of :mod:`reference.equations`, called with NumPy arrays.
"""

from .loop import render

__all__ = ["render"]
