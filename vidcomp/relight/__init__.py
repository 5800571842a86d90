"""Relighting an illumination dataset under novel lights (paper section 2).

=================  ===========================================================
``methods``        the method registry: name -> :class:`Method`
``relighter``      :class:`Relighter` (the interface), :class:`NumpyRelighter`
``lightset``       novel lights as arrays, with their fixed-distance weights
``triangulation``  the spherical triangulation of the dataset's lights
``environment``    a radiance map reduced to coefficients of dataset images
``kernels/``       the compiled numba kernels, one module per job
=================  ===========================================================
"""

from .lightset import MIN_DISTANCE_FRACTION
from .methods import METHODS, Method, validate_method
from .relighter import AUTO_TOLERANCE, NumpyRelighter, Relighter, RelightInfo, relight
from .triangulation import LightTriangulation, triangulate_lights

__all__ = ["relight", "Relighter", "NumpyRelighter", "RelightInfo", "METHODS", "Method", "validate_method",
           "LightTriangulation", "triangulate_lights", "AUTO_TOLERANCE", "MIN_DISTANCE_FRACTION"]
