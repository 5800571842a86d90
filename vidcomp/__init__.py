"""vidcomp: image-based relighting and video compositing.

Koudelka, Magda, Belhumeur, Kriegman, "Image-based modeling and rendering of
surfaces with arbitrary BRDFs", CVPR 2001.

Public API::

    ds = vidcomp.load_dataset("samples/statue/dataset")
    lights = vidcomp.load_lights("lights.json")          # or PointLight(...), ...
    img = vidcomp.relight(ds, lights, method="depth")    # (H, W, C) float32, linear
    vidcomp.write_image("out.exr", img)
    r = vidcomp.make_relighter(ds, device="cpu")         # or "cuda": torch on the GPU
    img, info = r.relight(lights, method="barycentric")
"""

__version__ = "0.1.0"

from .backend import make_relighter  # noqa: E402
from .dataset import Dataset, load_dataset, pack_dataset  # noqa: E402
from .errors import InputError, VidcompError  # noqa: E402
from .io import read_image, write_image  # noqa: E402
from .lights import AreaLight, DirectionalLight, EnvironmentLight, PointLight, load_lights, parse_lights  # noqa: E402
from .relight import METHODS, Relighter, RelightInfo, relight  # noqa: E402

__all__ = ["Dataset", "load_dataset", "pack_dataset", "InputError", "VidcompError", "read_image",
           "write_image", "AreaLight", "DirectionalLight", "EnvironmentLight", "PointLight", "load_lights",
           "parse_lights", "METHODS", "Relighter", "RelightInfo", "relight", "make_relighter", "__version__"]
