"""Compiling with numba so that its on-disk cache sees every file a compiled function depends on.

Numba's cache keys a function on its own source file only, so a function
compiled with helpers inlined from another file would keep running the old
helpers after they are edited.  Each group of modules that compile together
gets a :func:`make_jit` decorator whose cache stamp is a hash of all of the
group's files: an edit to any of them recompiles every function of the group.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba as nb
from numba.core.caching import (
    CompileResultCacheImpl,
    FunctionCache,
    InTreeCacheLocator,
    UserProvidedCacheLocator,
    UserWideCacheLocator,
)

__all__ = ["make_jit", "KERNELS", "COMPOSITING", "cache_is_cold"]

_ROOT = Path(__file__).resolve().parent


def _stamp(patterns) -> str:
    """SHA-256 over the names and contents of the package files matching ``patterns`` (relative to vidcomp/)."""
    h = hashlib.sha256()
    for path in sorted({p for pat in patterns for p in _ROOT.glob(pat)}):
        h.update(path.relative_to(_ROOT).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def make_jit(*patterns):
    """A ``jit(fn=None, *, cache=True, **njit_options)`` decorator for the group of files ``patterns``.

    Functions compiled only as inlined parts of others (``inline="always"``)
    need no cache of their own: pass ``cache=False``.
    """
    stamp = None

    def group_stamp():
        nonlocal stamp
        if stamp is None:
            stamp = _stamp(patterns)
        return stamp

    class Stamped:
        def get_source_stamp(self):
            return group_stamp()

    class UserProvided(Stamped, UserProvidedCacheLocator):
        pass

    class InTree(Stamped, InTreeCacheLocator):
        pass

    class UserWide(Stamped, UserWideCacheLocator):
        pass

    class Impl(CompileResultCacheImpl):
        _locator_classes = [UserProvided, InTree, UserWide]  # numba's own order: NUMBA_CACHE_DIR first

    class Cache(FunctionCache):
        _impl_class = Impl

    def jit(fn=None, *, cache: bool = True, **options):
        def wrap(f):
            disp = nb.njit(**options)(f)
            if cache:
                disp._cache = Cache(disp.py_func)
            return disp
        return wrap if fn is None else wrap(fn)

    jit.stamp = group_stamp
    return jit


# the compiled groups: the relighting kernels, and the shadow ratio with the fused composite
KERNELS = make_jit("relight/kernels/*.py")
COMPOSITING = make_jit("shadow.py", "composite.py")


def cache_is_cold(*dispatchers) -> bool:
    """True when a compiled function's on-disk cache holds nothing for the current sources (a first run,
    or the first after an edit or an upgrade): its first call compiles.  False when unknown."""
    for disp in dispatchers:
        cache = getattr(disp, "_cache", None)
        try:
            if cache is not None and not cache._cache_file._load_index():  # numba's own index, stamp-checked
                return True
        except Exception:  # noqa: BLE001 - numba's internals: unknown means "not cold"
            continue
    return False
