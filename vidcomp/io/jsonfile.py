"""JSON documents read with errors that name the file."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import InputError

__all__ = ["read_json", "read_text"]


def read_text(path, *, missing: str = "no such file") -> str:
    """A text file's contents; any failure is an InputError naming it (``missing``: the no-file message)."""
    path = Path(path)
    if path.exists() and not path.is_file():  # a FIFO or a device would block or never end
        raise InputError(path, "not a regular file")
    try:
        return path.read_text()
    except FileNotFoundError:
        raise InputError(path, missing) from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # (ValueError: a NUL byte in the path)
        raise InputError(path, f"cannot read ({exc.__class__.__name__})") from None


def read_json(path, *, missing: str = "no such file"):
    """Parse a JSON file; any failure is an InputError naming it (``missing``: the no-file message)."""
    text = read_text(path, missing=missing)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise InputError(path, "not valid JSON here (nested too deep)") from None
