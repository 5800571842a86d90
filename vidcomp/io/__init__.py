"""File access: images (OpenImageIO), atomic outputs."""

from .images import read_image, write_image, atomic_path

__all__ = ["read_image", "write_image", "atomic_path"]
