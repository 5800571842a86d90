"""Relighting an illumination dataset under novel lights (paper section 2)."""

from .methods import METHODS, RelightInfo, relight, validate_method
from .triangulation import LightTriangulation, triangulate_lights

__all__ = ["relight", "RelightInfo", "METHODS", "validate_method", "LightTriangulation", "triangulate_lights"]
