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

The names are imported on first use, so that ``import vidcomp`` (and the command line's
start, where Ctrl-C must end cleanly) does not load numba, OpenCV and OpenImageIO up front.
"""

import importlib
import sys
import types

__version__ = "0.1.0"

# public name -> the module that defines it
_EXPORTS = {
    "make_relighter": ".backend",
    "Dataset": ".dataset", "load_dataset": ".dataset", "pack_dataset": ".dataset",
    "InputError": ".errors", "VidcompError": ".errors",
    "read_image": ".io", "write_image": ".io",
    "AreaLight": ".lights", "DirectionalLight": ".lights", "EnvironmentLight": ".lights", "PointLight": ".lights",
    "load_lights": ".lights", "parse_lights": ".lights",
    "METHODS": ".relight", "Relighter": ".relight", "RelightInfo": ".relight",
}

__all__ = sorted(_EXPORTS) + ["relight", "__version__"]


class _Package(types.ModuleType):
    """``vidcomp.relight`` is the function, as the public API has it, though a subpackage has that name
    too: importing the subpackage sets the package's attribute to it, which this property ignores."""

    @property
    def relight(self):
        return importlib.import_module(".relight", __name__).relight

    @relight.setter
    def relight(self, value):
        pass


sys.modules[__name__].__class__ = _Package


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'vidcomp' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
