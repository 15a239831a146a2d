"""The vector intrinsics of the rates kernel against their scalar expressions."""

import numpy as np
import pytest
from numba import njit, uint64

from fluid_sph.rates import _LUT8
from fluid_sph.simd import make_gather4, make_scatter_add4, mask8, store8


@njit
def _masks8(X, Y, Z, xi, yi, zi, s2):
    n = X.shape[0] - 7
    vec = np.empty(n, dtype=np.uint64)
    ref = np.empty(n, dtype=np.uint64)
    for j0 in range(n):
        vec[j0] = mask8(X, Y, Z, uint64(j0), xi, yi, zi, s2)
        m = uint64(0)
        for k in range(8):  # float32 operands: float32 arithmetic, no contraction
            dx = xi - X[j0 + k]
            dy = yi - Y[j0 + k]
            dz = zi - Z[j0 + k]
            m |= uint64(dx * dx + dy * dy + dz * dz < s2) << uint64(k)
        ref[j0] = m
    return vec, ref


def test_mask8_matches_scalar_float32_distance_test():
    rng = np.random.default_rng(4)
    X, Y, Z = (rng.uniform(-1.0, 1.0, 4007).astype(np.float32) for _ in range(3))
    X[10:18] = [0.5, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0]  # on the sphere, then inside
    Y[10:18] = [0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    Z[10:18] = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    X[17] = np.nan  # never a neighbour
    f = np.float32
    vec, ref = _masks8(X, Y, Z, f(0.0), f(0.0), f(0.0), f(0.25))
    np.testing.assert_array_equal(vec, ref)
    assert vec[10] == 0b01111000
    assert 0 < np.mean([bin(int(v)).count("1") for v in vec]) < 8  # both outcomes occur


@njit
def _store8(buf, m, b8, j0):
    store8(buf, uint64(m), _LUT8, uint64(b8), uint64(j0))


def test_store8_writes_eight_offset_indices():
    for msk in range(256):
        buf = np.full(14, 99, dtype=np.uint64)
        _store8(buf, 3, 8 * msk, 1000)
        np.testing.assert_array_equal(
            buf[3:11], 1000 + _LUT8[8 * msk : 8 * msk + 8].astype(np.uint64)
        )
        assert np.all(buf[:3] == 99) and np.all(buf[11:] == 99)
        bits = [k for k in range(8) if msk >> k & 1]
        np.testing.assert_array_equal(
            buf[3 : 3 + len(bits)], 1000 + np.array(bits, dtype=np.uint64)
        )


def _gather_all(nr):
    gather4 = make_gather4(nr)

    @njit
    def run(R, buf, m, G):
        for k in range(0, m, 4):
            gather4(R, buf, uint64(k), G, uint64(G.shape[1]))

    return run


@pytest.mark.parametrize("nr", [4, 5, 8, 11])
def test_gather4_copies_records_into_columns(nr):
    """Every field of every gathered record lands in its column; nothing past the 4-wide
    blocks is written, other columns stay as they were."""
    rng = np.random.default_rng(nr)
    n = 40
    R = np.empty(nr * n + 3)  # the 3 float64 past the last record that may be read
    R[: nr * n] = rng.normal(size=nr * n)
    R[nr * n :] = np.nan
    buf = rng.choice(n, 12, replace=False).astype(np.uint64)
    buf[5] = n - 1  # the last record, read with its padding
    cap = 23  # not a multiple of 4: rows of G start unaligned
    G = np.full((nr, cap), -7.0)
    _gather_all(nr)(R, buf, 12, G)
    expected = np.array([[R[nr * int(b) + f] for b in buf] for f in range(nr)])
    np.testing.assert_array_equal(G[:, :12], expected)
    assert np.all(G[:, 12:] == -7.0)


def _scatter_all(nf):
    scatter_add4 = make_scatter_add4(nf)

    @njit
    def run(A, buf, m, T, w):
        for k in range(0, m, 4):
            scatter_add4(A, buf, uint64(k), T, uint64(T.shape[1]), w)

    return run


@pytest.mark.parametrize("nf", [4, 5, 7])
def test_scatter_add4_matches_scalar_weighted_adds(nf):
    """Bit for bit the scalar A[j, f] += w[f] * T[f, k] (one multiply, one add), and rows
    not in buf are untouched."""
    rng = np.random.default_rng(10 + nf)
    n = 30
    A = rng.normal(size=(n, nf))
    ref = A.copy()
    buf = rng.choice(n, 16, replace=False).astype(np.uint64)
    T = rng.normal(size=(nf, 21))
    w = rng.normal(size=nf)
    _scatter_all(nf)(A, buf, 16, T, w)
    for k in range(16):
        for f in range(nf):
            ref[buf[k], f] += w[f] * T[f, k]
    np.testing.assert_array_equal(A, ref)
    untouched = np.setdiff1d(np.arange(n), buf)
    assert untouched.size > 0
