"""Illumination datasets (spec section 2): reading, validation, packed stores."""

from .format import Dataset, load_dataset, fit_sphere, DATASET_FORMAT
from .store import pack_dataset, PACK_DIR

__all__ = ["Dataset", "load_dataset", "fit_sphere", "pack_dataset", "DATASET_FORMAT", "PACK_DIR"]
