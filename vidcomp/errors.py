"""Errors vidcomp raises at its boundaries.

Every problem with what a user gave us (a file, a flag, a value) is an
:class:`InputError`: the CLI prints its one-line message and exits with 2.
"""

from __future__ import annotations

import os

__all__ = ["VidcompError", "InputError"]


class VidcompError(Exception):
    """Base class of vidcomp's own errors."""


class InputError(VidcompError, ValueError):
    """Bad input: names the file (or parameter) and what is wrong with it.

    Parameters
    ----------
    where : str or os.PathLike
        The file or parameter at fault.
    what : str
        What is wrong, in a few words (no trailing full stop).
    """

    def __init__(self, where, what: str):
        self.where = os.fspath(where) if isinstance(where, os.PathLike) else str(where)
        self.what = what
        super().__init__(f"{self.where}: {what}")
