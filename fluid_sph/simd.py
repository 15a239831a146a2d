"""Vector operations of the rates kernel, written as LLVM IR (Numba intrinsics).

Numba leaves LLVM's SLP vectoriser off (numba#8852), so a block of distance tests written
as scalar code stays scalar. These intrinsics emit the vector code directly; LLVM lowers
them for whatever the host has (with AVX2 one 8-wide ``vcmpps`` + ``vmovmskps`` and 256-bit
stores; narrower operations otherwise). Two for the neighbour search:

* ``mask8(X, Y, Z, j0, xi, yi, zi, s2)`` (float32 arrays and scalars): bit k (k = 0..7) of
  the result is ``(xi - X[j0+k])^2 + (yi - Y[j0+k])^2 + (zi - Z[j0+k])^2 < s2``, evaluated
  in float32 with the same IEEE operations, in the same order and without contraction, as
  the scalar float32 expression. (The float32 test keeps every float64 neighbour only
  with the margin of ``rates._search_s2``.)
* ``store8(buf, m, lut8, b8, j0)``: ``buf[m:m+8] = lut8[b8:b8+8] + j0``, a uint8 table
  widened to the uint64 ``buf``, one 8-lane store.

and two for moving per-particle records between the particle arrays and the contiguous
per-pair buffers of the pair loop, 4 particles at a time, with 4 x 4 transposes in
registers instead of one scalar store per field (the scalar copies were bound by the one
store per cycle of the core):

* ``make_gather4(nr)(R, buf, k, G, cap)``: ``G[f * cap + k + l] = R[nr * buf[k + l] + f]``
  for l = 0..3 and f < nr (R holds records of nr float64, G is the flat (nr, cap) buffer).
* ``make_scatter_add4(nf)(A, buf, k, T, cap, w)``:
  ``A[buf[k + l], f] += w[f] * T[f * cap + k + l]`` for l = 0..3 and f < nf (A is (N, nf)
  C-contiguous, T the flat (nf, cap) buffer, w (nf,)), each entry with one multiply and one
  add, as the scalar loop; the buf[k:k+4] must differ.

None checks bounds: the callers pad their arrays (entries read or written up to 8 past the
last valid one by mask8 and store8, 4 by the others; the gather reads up to 3 float64 past
a record). ``tests/test_simd.py`` compares each with its scalar expression.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

_I32 = ir.IntType(32)
_I64 = ir.IntType(64)
_V4D = ir.VectorType(ir.DoubleType(), 4)


def _splat(builder, value, vty):
    """A vector of type vty with every lane equal to value."""
    v = builder.insert_element(ir.Constant(vty, ir.Undefined), value, ir.Constant(_I32, 0))
    zeros = ir.Constant(ir.VectorType(_I32, vty.count), [0] * vty.count)
    return builder.shuffle_vector(v, ir.Constant(vty, ir.Undefined), zeros)


def _load_vec(context, builder, arr_type, arr, index, vty, align):
    """Load of arr[index:index + vty.count] as a vector of type vty (alignment: the
    element's size)."""
    data = context.make_array(arr_type)(context, builder, arr).data
    ptr = builder.bitcast(builder.gep(data, [index]), vty.as_pointer())
    return builder.load(ptr, align=align)


@intrinsic
def mask8(typingctx, X, Y, Z, j0, xi, yi, zi, s2):
    """8-bit mask of the candidates j0..j0+7 (float32 arrays) within sqrt(s2) of (xi, yi,
    zi) (float32 scalars), in float32 as (dx^2 + dy^2) + dz^2 < s2; see module."""
    sig = types.uint64(X, Y, Z, j0, xi, yi, zi, s2)

    def codegen(context, builder, signature, args):
        Xa, Ya, Za, j, px, py, pz, r2max = args
        at = signature.args
        vty = ir.VectorType(ir.FloatType(), 8)
        dx, dy, dz = (
            builder.fsub(_splat(builder, p, vty), _load_vec(context, builder, at[k], a, j, vty, 4))
            for k, (p, a) in enumerate(((px, Xa), (py, Ya), (pz, Za)))
        )
        # (dx^2 + dy^2) + dz^2, as the scalar expression
        r2 = builder.fadd(
            builder.fadd(builder.fmul(dx, dx), builder.fmul(dy, dy)), builder.fmul(dz, dz)
        )
        inside = builder.fcmp_ordered("<", r2, _splat(builder, r2max, vty))
        return builder.zext(builder.bitcast(inside, ir.IntType(8)), ir.IntType(64))

    return sig, codegen


@intrinsic
def store8(typingctx, buf, m, lut8, b8, j0):
    """buf[m:m+8] = lut8[b8:b8+8] (uint8, widened) + j0 (uint64 buf), one store; see module."""
    sig = types.void(buf, m, lut8, b8, j0)

    def codegen(context, builder, signature, args):
        bufa, pos, luta, row, base = args
        at = signature.args
        i8v = ir.VectorType(ir.IntType(8), 8)
        i64v = ir.VectorType(ir.IntType(64), 8)
        idx = builder.zext(_load_vec(context, builder, at[2], luta, row, i8v, 1), i64v)
        data = context.make_array(at[0])(context, builder, bufa).data
        dst = builder.bitcast(builder.gep(data, [pos]), i64v.as_pointer())
        builder.store(builder.add(idx, _splat(builder, base, i64v)), dst, align=8)
        return context.get_dummy_value()

    return sig, codegen


def _data(context, builder, arr_type, arr):
    """Pointer to the first element of an array argument."""
    return context.make_array(arr_type)(context, builder, arr).data


def _at(builder, ptr, offset, k=0):
    """Pointer to ptr[offset + k], k a Python int."""
    return builder.gep(ptr, [builder.add(offset, ir.Constant(_I64, k)) if k else offset])


def _vec_at(builder, ptr, offset, k=0):
    """The <4 x double> pointer to ptr[offset + k : offset + k + 4]."""
    return builder.bitcast(_at(builder, ptr, offset, k), _V4D.as_pointer())


def _shuffle(builder, a, b, lanes):
    return builder.shuffle_vector(a, b, ir.Constant(ir.VectorType(_I32, 4), lanes))


def _transpose4(builder, v0, v1, v2, v3):
    """Rows of the 4 x 4 matrix whose columns are v0..v3 (lane f of row l is lane l of vf)."""
    t0 = _shuffle(builder, v0, v1, [0, 4, 2, 6])
    t1 = _shuffle(builder, v0, v1, [1, 5, 3, 7])
    t2 = _shuffle(builder, v2, v3, [0, 4, 2, 6])
    t3 = _shuffle(builder, v2, v3, [1, 5, 3, 7])
    return (
        _shuffle(builder, t0, t2, [0, 1, 4, 5]),
        _shuffle(builder, t1, t3, [0, 1, 4, 5]),
        _shuffle(builder, t0, t2, [2, 3, 6, 7]),
        _shuffle(builder, t1, t3, [2, 3, 6, 7]),
    )


def make_gather4(nr):
    """The gather of 4 records of ``nr`` float64 into columns of G; see module."""
    groups = (nr + 3) // 4

    @intrinsic
    def gather4(typingctx, R, buf, k, G, cap):
        sig = types.void(R, buf, k, G, cap)

        def codegen(context, builder, signature, args):
            Ra, bufa, kk, Ga, cc = args
            at = signature.args
            rdata = _data(context, builder, at[0], Ra)
            bdata = _data(context, builder, at[1], bufa)
            gdata = _data(context, builder, at[3], Ga)
            recs = []  # recs[l][g]: fields 4g..4g+3 of record buf[k + l]
            for lane in range(4):
                base = builder.mul(
                    builder.load(_at(builder, bdata, kk, lane)), ir.Constant(_I64, nr)
                )
                recs.append(
                    [
                        builder.load(_vec_at(builder, rdata, base, 4 * g), align=8)
                        for g in range(groups)
                    ]
                )
            for g in range(groups):
                rows = _transpose4(builder, *(recs[lane][g] for lane in range(4)))
                for f in range(min(4, nr - 4 * g)):
                    off = builder.add(builder.mul(ir.Constant(_I64, 4 * g + f), cc), kk)
                    builder.store(rows[f], _vec_at(builder, gdata, off), align=8)
            return context.get_dummy_value()

        return sig, codegen

    return gather4


def make_scatter_add4(nf):
    """The weighted add of 4 columns of T to rows of A; see module."""
    groups = nf // 4

    @intrinsic
    def scatter_add4(typingctx, A, buf, k, T, cap, w):
        sig = types.void(A, buf, k, T, cap, w)

        def codegen(context, builder, signature, args):
            Aa, bufa, kk, Ta, cc, wa = args
            at = signature.args
            adata = _data(context, builder, at[0], Aa)
            bdata = _data(context, builder, at[1], bufa)
            tdata = _data(context, builder, at[3], Ta)
            wdata = _data(context, builder, at[5], wa)
            zero = ir.Constant(_I64, 0)
            rows = []  # rows[f]: T[f, k:k+4]
            for f in range(nf):
                off = builder.add(builder.mul(ir.Constant(_I64, f), cc), kk)
                rows.append(builder.load(_vec_at(builder, tdata, off), align=8))
            cols = [[] for _ in range(4)]  # cols[l][g]: T[4g:4g+4, k + l]
            wv = []
            for g in range(groups):
                for lane, c in enumerate(_transpose4(builder, *rows[4 * g : 4 * g + 4])):
                    cols[lane].append(c)
                wv.append(builder.load(_vec_at(builder, wdata, zero, 4 * g), align=8))
            ws = [builder.load(_at(builder, wdata, zero, f)) for f in range(4 * groups, nf)]
            for lane in range(4):
                base = builder.mul(
                    builder.load(_at(builder, bdata, kk, lane)), ir.Constant(_I64, nf)
                )
                for g in range(groups):
                    p = _vec_at(builder, adata, base, 4 * g)
                    add = builder.fmul(wv[g], cols[lane][g])
                    builder.store(builder.fadd(builder.load(p, align=8), add), p, align=8)
                for f in range(4 * groups, nf):
                    p = _at(builder, adata, base, f)
                    lane_f = builder.extract_element(rows[f], ir.Constant(_I32, lane))
                    add = builder.fmul(ws[f - 4 * groups], lane_f)
                    builder.store(builder.fadd(builder.load(p), add), p)
            return context.get_dummy_value()

        return sig, codegen

    return scatter_add4
