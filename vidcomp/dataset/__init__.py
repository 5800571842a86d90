"""Illumination datasets (spec section 2): reading, validation, packed stores."""

from .format import Dataset, load_dataset, fit_sphere, match_background, DATASET_FORMAT
from .store import pack_dataset, PACK_DIR

__all__ = ["Dataset", "load_dataset", "fit_sphere", "match_background", "pack_dataset", "DATASET_FORMAT", "PACK_DIR"]
