"""The vector intrinsics of the neighbour search against their scalar expressions."""

import numpy as np
from numba import njit, uint64

from fluid_sph.rates import _LUT
from fluid_sph.simd import mask4, store4


@njit
def _masks(X, Y, Z, xi, yi, zi, s2):
    n = X.shape[0] - 3
    vec = np.empty(n, dtype=np.uint64)
    ref = np.empty(n, dtype=np.uint64)
    for j0 in range(n):
        vec[j0] = mask4(X, Y, Z, uint64(j0), xi, yi, zi, s2)
        m = uint64(0)
        for k in range(4):
            dx = xi - X[j0 + k]
            dy = yi - Y[j0 + k]
            dz = zi - Z[j0 + k]
            m |= uint64(dx * dx + dy * dy + dz * dz < s2) << uint64(k)
        ref[j0] = m
    return vec, ref


def test_mask4_matches_scalar_distance_test():
    rng = np.random.default_rng(3)
    X, Y, Z = (rng.uniform(-1.0, 1.0, 4003) for _ in range(3))
    # candidates exactly on the sphere r^2 = s2 (not inside) and at the centre (inside)
    X[10:14] = [0.5, 0.0, 0.0, 0.0]
    Y[10:14] = [0.0, 0.5, 0.0, 0.0]
    Z[10:14] = [0.0, 0.0, 0.5, 0.0]
    vec, ref = _masks(X, Y, Z, 0.0, 0.0, 0.0, 0.25)
    np.testing.assert_array_equal(vec, ref)
    assert vec[10] == 0b1000
    assert 0 < np.mean([bin(int(v)).count("1") for v in vec]) < 4  # both outcomes occur


def test_mask4_nan_position_is_never_a_neighbour():
    X = np.array([np.nan, 0.0, 0.0, 0.0])
    vec, ref = _masks(X, np.zeros(4), np.zeros(4), 0.0, 0.0, 0.0, 1.0)
    assert vec[0] == ref[0] == 0b1110


@njit
def _store(buf, m, b4, j0):
    store4(buf, uint64(m), _LUT, uint64(b4), uint64(j0))


def test_store4_writes_four_offset_indices():
    for msk in range(16):
        buf = np.full(10, 99, dtype=np.uint64)
        _store(buf, 3, 4 * msk, 1000)
        np.testing.assert_array_equal(buf[3:7], 1000 + _LUT[4 * msk : 4 * msk + 4])
        assert np.all(buf[:3] == 99) and np.all(buf[7:] == 99)
        bits = [k for k in range(4) if msk >> k & 1]
        np.testing.assert_array_equal(
            buf[3 : 3 + len(bits)], 1000 + np.array(bits, dtype=np.uint64)
        )
