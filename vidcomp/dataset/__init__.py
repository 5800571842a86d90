"""Illumination datasets (docs/formats.md section 2): reading, validation, stacks, packed stores.

==========  ==============================================================
``format``  ``dataset.json``: read and validate it into a :class:`Dataset`
``stack``   image stacks (float32, float16 bits, 8-bit) and decoding them
``store``   packed, memory-mapped stores (``vidcomp pack``)
``compress``  a PCA of the images (``vidcomp pack --compress``)
==========  ==============================================================
"""

from .format import DATASET_FORMAT, Dataset, fit_sphere, load_dataset, match_background
from .stack import Stack8, decode_stack
from .store import PACK_DIR, pack_compressed
from .store import pack_dataset as _pack

__all__ = ["Dataset", "load_dataset", "fit_sphere", "match_background", "pack_dataset", "pack_compressed",
           "decode_stack", "Stack8", "DATASET_FORMAT", "PACK_DIR"]


def pack_dataset(path, *, bits: int = 16, progress=None):
    """Write the packed store of the dataset at ``path`` (``vidcomp pack``); returns its directory."""
    return _pack(load_dataset(path, images=False), bits=bits, progress=progress)
