"""Compute backends: numpy/numba (the reference) and torch (GPU), chosen once per pipeline."""

from __future__ import annotations

from ..errors import InputError

__all__ = ["resolve_device", "DEVICES"]

DEVICES = ("cpu", "cuda", "auto")


def resolve_device(name: str) -> str:
    """'cpu' (numpy/numba), 'cuda' (torch on the GPU) or 'auto' (cuda when torch sees one, else cpu)."""
    if name not in DEVICES:
        raise InputError("--device", f"unknown device {name!r}; valid: {', '.join(DEVICES)}")
    if name == "cpu":
        return "cpu"
    try:
        import torch
    except ImportError:
        if name == "cuda":
            raise InputError("--device", "cuda needs PyTorch: pip install 'vidcomp[gpu]'") from None
        return "cpu"
    if torch.cuda.is_available():
        return "cuda"
    if name == "cuda":
        raise InputError("--device", "PyTorch sees no CUDA device")
    return "cpu"
