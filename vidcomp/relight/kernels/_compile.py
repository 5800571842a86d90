"""How the kernels are compiled: :func:`jit`, whose cache sees the whole kernel package, and two intrinsics.

Numba's on-disk cache keys a function on its own source file only, so a
kernel compiled with helpers inlined from another file would keep running
the old helpers after they are edited.  Every kernel here is compiled by
:func:`jit`, whose cache stamp is a hash of all the package's source files:
an edit to any of them recompiles every kernel.
"""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

import numba as nb
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.caching import (CompileResultCacheImpl, FunctionCache, InTreeCacheLocator,
                                UserProvidedCacheLocator, UserWideCacheLocator)
from numba.extending import intrinsic

__all__ = ["jit", "package_stamp", "FASTMATH", "prefetch", "fetch_add"]

# LLVM may contract a*b+c into FMAs and take reciprocals; it may not assume
# the absence of NaN or inf (the kernels test for NaN depth).
FASTMATH = {"contract", "arcp", "nsz", "afn"}


@cache
def package_stamp() -> str:
    """SHA-256 over the source of every module of this package (names and contents)."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class _PackageStamp:
    def get_source_stamp(self):
        return package_stamp()


class _UserProvided(_PackageStamp, UserProvidedCacheLocator):
    pass


class _InTree(_PackageStamp, InTreeCacheLocator):
    pass


class _UserWide(_PackageStamp, UserWideCacheLocator):
    pass


class _PackageCacheImpl(CompileResultCacheImpl):
    _locator_classes = [_UserProvided, _InTree, _UserWide]  # numba's own order: NUMBA_CACHE_DIR first


class _PackageCache(FunctionCache):
    _impl_class = _PackageCacheImpl


def jit(fn=None, *, cache: bool = True, **options):
    """``numba.njit(**options)``, cached (unless ``cache=False``) under :func:`package_stamp`.

    Functions compiled only as inlined parts of others (``inline="always"``)
    need no cache of their own; pass ``cache=False``.
    """
    def wrap(f):
        disp = nb.njit(**options)(f)
        if cache:
            disp._cache = _PackageCache(disp.py_func)
        return disp
    return wrap if fn is None else wrap(fn)


@intrinsic
def prefetch(typingctx, arr, idx):
    """Ask for the cache line holding ``arr[idx]`` (LLVM's ``prefetch``, read, kept in every level: prefetcht0
    on x86).  A hint: it never faults, and a line already cached costs one instruction."""
    if not isinstance(arr, types.Array) or not isinstance(idx, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0")
        builder.call(fn, [builder.bitcast(builder.gep(ary.data, [args[1]]), i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()
    return types.void(arr, idx), codegen


@intrinsic
def fetch_add(typingctx, counter):
    """Add one to ``counter[0]`` atomically and return its value before (LLVM's ``atomicrmw add``, monotonic:
    the threads only need to agree on who took which value).  The kernels' threads take work items from it."""
    if not isinstance(counter, types.Array) or counter.dtype != types.int64:
        return None

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        return builder.atomic_rmw("add", ary.data, ir.Constant(ir.IntType(64), 1), "monotonic")
    return types.int64(counter), codegen
