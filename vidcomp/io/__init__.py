"""File access: images (OpenImageIO), atomic outputs."""

from .images import atomic_path, image_complete, read_image, write_image

__all__ = ["read_image", "write_image", "atomic_path", "image_complete"]
