"""The one place that defines how kernels are compiled.

Every compiled kernel in ahrskit is decorated with :func:`njit` from this module: numba's
``njit`` with ``cache=True`` (the second process start loads machine code from
``__pycache__`` instead of compiling) and ``fastmath=False`` (results must not depend on
re-association; and no fused multiply-add either: contraction depends on how the code is
inlined, and the batch and streaming paths of a filter, the same functions arranged
differently, must give the same bits).

Set ``AHRSKIT_DISABLE_JIT=1`` to run every kernel as plain Python, for debugging and
coverage.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

JIT_DISABLED = os.environ.get("AHRSKIT_DISABLE_JIT", "") not in ("", "0")

if JIT_DISABLED:

    def njit(*args: Any, **kwargs: Any) -> Any:
        """Identity decorator (jit switched off by ``AHRSKIT_DISABLE_JIT=1``)."""
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f

else:
    import numba

    def njit(*args: Any, **kwargs: Any) -> Any:
        """``numba.njit`` with ahrskit's options (``cache=True``, no fastmath)."""
        options = {"cache": True, "fastmath": False, "nogil": True}
        options.update(kwargs)
        if len(args) == 1 and callable(args[0]):
            return numba.njit(**options)(args[0])
        return numba.njit(*args, **options)


#: Quaternions per block of a stream's output pool (see :func:`pool_append`).
POOL_SIZE = 64

if JIT_DISABLED:

    def buffer_at(address: int, size: int) -> Any:
        """The float64 array of ``size`` items at the raw ``address`` (see below)."""
        import ctypes

        import numpy as np

        return np.ctypeslib.as_array((ctypes.c_double * size).from_address(address))

else:
    from numba import types
    from numba.extending import intrinsic, overload

    _BUFFER_TYPE = types.Array(types.float64, 1, "C")

    @intrinsic
    def buffer_at(typingctx, address, size):
        """The float64 array of ``size`` items at the raw ``address``, inside a kernel.

        For the streaming entry points: an integer argument costs the call ~10 ns to
        convert, an array ~50 ns (numba wraps every array it receives). The caller keeps
        the array alive for as long as its address is used (a stream holds its buffer).
        Like numba's ``carray`` (the array has no MemInfo), but an intrinsic, so that it
        also works in kernels compiled without numba's runtime (``_nrt=False``).
        """
        sig = _BUFFER_TYPE(types.intp, types.intp)

        def codegen(context, builder, signature, args):
            data = builder.inttoptr(args[0], context.get_value_type(
                types.CPointer(types.float64)))
            ary = context.make_array(_BUFFER_TYPE)(context, builder)
            itemsize = context.get_constant(types.intp, 8)
            context.populate_array(ary, data=data, shape=[args[1]], strides=[itemsize],
                                   itemsize=itemsize, meminfo=None)
            return ary._getvalue()

        return sig, codegen


def pool_append(b, slot, pool_address, quat):
    """Write the quaternion ``quat`` (4-tuple) into the next row of a stream's output pool.

    The pool is a (POOL_SIZE, 4) float64 array at ``pool_address`` (0: no pool, returns 0);
    ``b[slot]`` counts its filled rows. Returns the row written; the counter wraps after
    the last row, when the caller must hand over a new pool (rows once returned to a user
    are never written again). A returned row is a fresh quaternion without a per-sample
    allocation: a view costs the caller half of a copy. Plain Python, and compiled as a
    called function for kernels (like :func:`buffer_at`: after editing either, clear the
    numba caches of the kernels that use them).
    """
    if pool_address == 0:
        return 0
    row = int(b[slot])
    p = buffer_at(pool_address + 32 * row, 4)
    p[0], p[1], p[2], p[3] = quat
    b[slot] = float(row + 1) if row + 1 < POOL_SIZE else 0.0
    return row


if not JIT_DISABLED:

    # a called function, not inline="always": inlined, numba 0.68 dropped the counter's store
    # into a buffer_at array (tests/test_fastmath.py: the rows advance)
    @overload(pool_append)
    def _pool_append_compiled(b, slot, pool_address, quat):
        return pool_append
