"""Two 4-wide vector operations for the neighbour search, written as LLVM IR (Numba intrinsics).

Numba leaves LLVM's SLP vectoriser off (numba#8852), so a block of 4 distance tests written
as scalar code stays scalar. These intrinsics emit the vector code directly; LLVM lowers
them for whatever the host has (AVX2 ``vcmppd`` + ``vmovmskpd`` and one 256-bit store on
x86-64 with AVX2; pairs of SSE2 operations otherwise).

* ``mask4(X, Y, Z, j0, xi, yi, zi, s2)``: bit k (k = 0..3) of the result is
  ``(xi - X[j0+k])^2 + (yi - Y[j0+k])^2 + (zi - Z[j0+k])^2 < s2``, evaluated with the
  same IEEE operations, in the same order and without contraction, as the scalar
  expression, so it selects exactly the same neighbours.
* ``store4(buf, m, lut, b4, j0)``: ``buf[m:m+4] = lut[b4:b4+4] + j0``, one vector store.

Neither checks bounds: the callers pad their arrays (4 entries past the last one read or
written). ``tests/test_simd.py`` compares both with the scalar expressions.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

_I32 = ir.IntType(32)


def _splat(builder, value, vty):
    """A vector of type vty with every lane equal to value."""
    v = builder.insert_element(ir.Constant(vty, ir.Undefined), value, ir.Constant(_I32, 0))
    zeros = ir.Constant(ir.VectorType(_I32, vty.count), [0] * vty.count)
    return builder.shuffle_vector(v, ir.Constant(vty, ir.Undefined), zeros)


def _load4(context, builder, arr_type, arr, index, vty):
    """Unaligned load of arr[index:index+4] as a vector of type vty."""
    data = context.make_array(arr_type)(context, builder, arr).data
    ptr = builder.bitcast(builder.gep(data, [index]), vty.as_pointer())
    return builder.load(ptr, align=8)


@intrinsic
def mask4(typingctx, X, Y, Z, j0, xi, yi, zi, s2):
    """4-bit mask of the candidates j0..j0+3 within sqrt(s2) of (xi, yi, zi); see module."""
    sig = types.uint64(X, Y, Z, j0, xi, yi, zi, s2)

    def codegen(context, builder, signature, args):
        Xa, Ya, Za, j, px, py, pz, r2max = args
        at = signature.args
        vty = ir.VectorType(ir.DoubleType(), 4)
        dx = builder.fsub(_splat(builder, px, vty), _load4(context, builder, at[0], Xa, j, vty))
        dy = builder.fsub(_splat(builder, py, vty), _load4(context, builder, at[1], Ya, j, vty))
        dz = builder.fsub(_splat(builder, pz, vty), _load4(context, builder, at[2], Za, j, vty))
        # (dx^2 + dy^2) + dz^2, as the scalar expression
        r2 = builder.fadd(
            builder.fadd(builder.fmul(dx, dx), builder.fmul(dy, dy)), builder.fmul(dz, dz)
        )
        inside = builder.fcmp_ordered("<", r2, _splat(builder, r2max, vty))
        return builder.zext(builder.bitcast(inside, ir.IntType(4)), ir.IntType(64))

    return sig, codegen


@intrinsic
def store4(typingctx, buf, m, lut, b4, j0):
    """buf[m:m+4] = lut[b4:b4+4] + j0 (uint64 arrays) as one vector store; see module."""
    sig = types.void(buf, m, lut, b4, j0)

    def codegen(context, builder, signature, args):
        bufa, pos, luta, row, base = args
        vty = ir.VectorType(ir.IntType(64), 4)
        idx = _load4(context, builder, signature.args[2], luta, row, vty)
        data = context.make_array(signature.args[0])(context, builder, bufa).data
        dst = builder.bitcast(builder.gep(data, [pos]), vty.as_pointer())
        builder.store(builder.add(idx, _splat(builder, base, vty)), dst, align=8)
        return context.get_dummy_value()

    return sig, codegen
