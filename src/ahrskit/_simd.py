r"""Four float64 lanes as one value in compiled kernels: LLVM's ``<4 x double>``.

numba runs LLVM without its SLP vectoriser (it miscompiled; numba PR #8852), so scalar code
that does the same thing to four neighbouring floats stays scalar. A kernel that works on
rows of a dense matrix (the smoother's 8×8 products) can say so explicitly with these
functions: a row of eight is a pair of :data:`f64x4` values, and each operation is one AVX
instruction where the machine has AVX (LLVM splits or scalarises it elsewhere, with the same
results). The value lives in registers across loop iterations (a loop-carried tuple of eight
floats is spilled to memory at every iteration).

* :func:`v4_load` / :func:`v4_store` — ``b[o:o+4]`` of a 1-D C-contiguous float64 array
  (no bounds check);
* :func:`v4_fma` — :math:`λ v + a` per lane with one rounding (``llvm.fma``: the same bits
  as :func:`ahrskit._fastmath.fma` on each lane);
* :func:`v4_scale` — :math:`s v`; :func:`v4_add`, :func:`v4_sub` — :math:`u ± v` (the same
  roundings as the scalar expressions lane by lane); :func:`v4_of` — the vector of four floats.

Usage (compiled with ``error_model="numpy"``)::

    acc = v4_of(0.0, 0.0, 0.0, 0.0)
    for m in range(8):
        acc = v4_fma(lam[m], v4_load(b, 8 * m), acc)
    v4_store(b, 64, acc)

Each typer accepts exactly these argument types and rejects anything else (a numba typing
error at compile time, not a miscompiled kernel). With ``AHRSKIT_DISABLE_JIT=1`` the
functions are plain Python on 4-tuples, with the same one-rounding multiply-add as
:func:`ahrskit._fastmath.fma`. They are intrinsics, not cached functions: an edit
here drops the caches of their users (:mod:`ahrskit._jit`).
"""

from __future__ import annotations

from typing import Any

from ahrskit._jit import JIT_DISABLED

__all__ = ["f64x4", "v4_add", "v4_fma", "v4_load", "v4_of", "v4_scale", "v4_store", "v4_sub"]

if JIT_DISABLED:
    f64x4: Any = tuple

    def v4_load(b, o):
        """``b[o:o+4]`` as a 4-tuple."""
        return b[o], b[o + 1], b[o + 2], b[o + 3]

    def v4_store(b, o, v):
        """``b[o:o+4] = v``."""
        b[o], b[o + 1], b[o + 2], b[o + 3] = v

    def v4_fma(lam, v, acc):
        """``lam * v + acc`` per lane, one rounding."""
        from ahrskit._fastmath import fma

        return tuple(fma(lam, x, a) for x, a in zip(v, acc, strict=True))

    def v4_scale(v, s):
        """``s * v`` per lane."""
        return tuple(x * s for x in v)

    def v4_add(u, v):
        """``u + v`` per lane."""
        return tuple(x + y for x, y in zip(u, v, strict=True))

    def v4_sub(u, v):
        """``u - v`` per lane."""
        return tuple(x - y for x, y in zip(u, v, strict=True))

    def v4_of(a, b, c, d):
        """The four floats as one value."""
        return a, b, c, d

else:
    from llvmlite import ir
    from numba.core import cgutils, types
    from numba.core.datamodel import models, register_default
    from numba.extending import intrinsic

    class F64x4Type(types.Type):
        """numba type of four float64 lanes (kernel-internal: never boxed to Python)."""

        def __init__(self) -> None:
            super().__init__(name="f64x4")

    f64x4 = F64x4Type()
    _VEC = ir.VectorType(ir.DoubleType(), 4)
    _I32 = ir.IntType(32)

    @register_default(F64x4Type)
    class _F64x4Model(models.PrimitiveModel):
        def __init__(self, dmm, fe_type):
            super().__init__(dmm, fe_type, _VEC)

    def _splat(builder, x):
        v = builder.insert_element(ir.Constant(_VEC, ir.Undefined), x, _I32(0))
        return builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(_I32, 4), [0] * 4))

    def _is_buffer(b, o) -> bool:
        """A 1-D C-contiguous float64 array and an integer offset (what the typers take)."""
        return (isinstance(b, types.Array) and b.dtype == types.float64 and b.ndim == 1
                and b.layout == "C" and isinstance(o, types.Integer))

    def _are(kind, *args) -> bool:
        return all(a == f64x4 if kind == "v" else isinstance(a, (types.Float, types.Integer))
                   for a in args)

    def _lanes_at(context, builder, arytype, ary, offset):
        data = context.make_array(arytype)(context, builder, ary).data
        return builder.bitcast(builder.gep(data, [offset]), _VEC.as_pointer())

    @intrinsic
    def v4_load(typingctx, b, o):
        """``b[o:o+4]`` of a float64 array as one value (no bounds check)."""
        if not _is_buffer(b, o):
            return None

        def codegen(context, builder, sig, args):
            return builder.load(_lanes_at(context, builder, sig.args[0], *args), align=8)

        return f64x4(b, o), codegen

    @intrinsic
    def v4_store(typingctx, b, o, v):
        """``b[o:o+4] = v`` (no bounds check)."""
        if not (_is_buffer(b, o) and _are("v", v)):
            return None

        def codegen(context, builder, sig, args):
            ptr = _lanes_at(context, builder, sig.args[0], args[0], args[1])
            builder.store(args[2], ptr, align=8)
            return context.get_dummy_value()

        return types.void(b, o, v), codegen

    @intrinsic
    def v4_fma(typingctx, lam, v, acc):
        """``lam * v + acc`` per lane, one rounding (``llvm.fma.v4f64``)."""
        if not (_are("s", lam) and _are("v", v, acc)):
            return None

        def codegen(context, builder, sig, args):
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(_VEC, [_VEC] * 3), "llvm.fma.v4f64")
            return builder.call(fn, [_splat(builder, args[0]), args[1], args[2]])

        return f64x4(types.float64, f64x4, f64x4), codegen

    @intrinsic
    def v4_scale(typingctx, v, s):
        """``s * v`` per lane."""
        if not (_are("v", v) and _are("s", s)):
            return None

        def codegen(context, builder, sig, args):
            return builder.fmul(args[0], _splat(builder, args[1]))

        return f64x4(f64x4, types.float64), codegen

    @intrinsic
    def v4_add(typingctx, u, v):
        """``u + v`` per lane."""
        if not _are("v", u, v):
            return None

        def codegen(context, builder, sig, args):
            return builder.fadd(args[0], args[1])

        return f64x4(f64x4, f64x4), codegen

    @intrinsic
    def v4_sub(typingctx, u, v):
        """``u - v`` per lane."""
        if not _are("v", u, v):
            return None

        def codegen(context, builder, sig, args):
            return builder.fsub(args[0], args[1])

        return f64x4(f64x4, f64x4), codegen

    @intrinsic
    def v4_of(typingctx, a, b, c, d):
        """The four floats as one value."""
        if not _are("s", a, b, c, d):
            return None

        def codegen(context, builder, sig, args):
            v = ir.Constant(_VEC, ir.Undefined)
            for lane, x in enumerate(args):
                v = builder.insert_element(v, x, _I32(lane))
            return v

        return f64x4(types.float64, types.float64, types.float64, types.float64), codegen
