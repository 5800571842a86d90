"""vidcomp: image-based relighting and video compositing.

Koudelka, Magda, Belhumeur, Kriegman, "Image-based modeling and rendering of
surfaces with arbitrary BRDFs", CVPR 2001.

Public API::

    ds = vidcomp.load_dataset("samples/statue/dataset")
    lights = vidcomp.load_lights("lights.json")          # or PointLight(...), ...
    img = vidcomp.relight(ds, lights, method="depth")    # (H, W, C) float32, linear
    vidcomp.write_image("out.exr", img)
"""

from .dataset import Dataset, load_dataset, pack_dataset
from .errors import InputError, VidcompError
from .io import read_image, write_image
from .lights import AreaLight, DirectionalLight, EnvironmentLight, PointLight, load_lights, parse_lights
from .relight import METHODS, RelightInfo, relight

__version__ = "0.1.0"

__all__ = ["Dataset", "load_dataset", "pack_dataset", "InputError", "VidcompError", "read_image",
           "write_image", "AreaLight", "DirectionalLight", "EnvironmentLight", "PointLight", "load_lights",
           "parse_lights", "METHODS", "RelightInfo", "relight", "__version__"]
