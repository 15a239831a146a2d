"""The SPH rates (physics terms): every pair evaluated once, race-free by tile colouring.

For particle i (sums over neighbours j within the kernel support, grad = grad_i W_ij):

* continuity, eq 9:   drho_i/dt = sum_j m_j v_ij . grad
  plus, optionally, density diffusion (Molteni & Colagrossi 2009 with the hydrostatic
  correction of Fourtakas et al. 2019), fluid-fluid pairs only:
  D_i = 2 delta h C sum_j (rho_j - rho_i - rho0 g.x_ji / C^2) (x_ji . grad) / (r^2 + eta^2) m_j / rho_j
  The hydrostatic density difference rho0 g.x_ji / C^2 is removed from the diffused
  difference, so a resting column keeps its hydrostatic density profile.
* momentum, eqs 10, 12, 13 with sigma = -P I + tau:
  dv_i/dt = g - sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2 + Pi_ij) grad + sum_j m_j B_ij v_ij
  The Newtonian viscous stress tau = 2 mu eps_dot enters through Morris et al. (1997)'s
  pairwise form of div(tau)/rho for incompressible flow (mu laplacian v / rho),
  B_ij = (mu_i + mu_j) (x_ij . grad) / (rho_i rho_j (r^2 + eta^2)) <= 0; water mu = 0.0015 Pa s.
  Pi_ij is Monaghan's artificial viscosity (alpha term, approaching pairs only):
  Pi_ij = -alpha cbar_ij mu_ij / rhobar_ij, mu_ij = h v_ij.x_ij / (r^2 + eta^2).
* energy, eq 11 (sigma = -P I), with the viscous dissipation written so that
  kinetic + potential + internal energy is conserved pairwise:
  de_i/dt = 1/2 sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2 + Pi_ij) v_ij . grad - 1/2 sum_j m_j B_ij |v_ij|^2

eta^2 = 0.01 h^2. Boundary (wall) particles get drho/dt and de/dt from fluid neighbours
(dynamic boundary particles); their ``acc`` is the force of the fluid on them per unit mass
(no gravity), which the integrator does not apply but which sums to the fluid force on a
wall or structure. Wall-wall pairs are skipped, and in 3D the pairs of two entries whose
rates are not written (halo, symmetry images).

The particles ("local + halo") come in any order with the counting sort's index into cell
order; rates are written for the local entries (index < n_own), at their own indices. Halo
entries take part in the pairs but their own rates are neither complete nor written.

Implementation (for speed; the physics is that of the plain gather loop in
``benchmarks/bench_rates.py``, to rounding):

1. Every term above is antisymmetric or symmetric in (i, j), so in 3D each pair is
   evaluated once and added to both particles (half-shell search): from particle i, the
   cell rows ahead of it (dz > 0; dz = 0 and dy > 0) and, in its own row, the entries
   after it (``_pairs_loop``). In 2D, at about 20 neighbours, the gather form is faster:
   each particle sums over all its neighbours and writes only its own entries
   (``_gather_loop``). Both share the per-pair arithmetic (``_pair``).
2. In 3D, races are excluded by colouring, not locks: a pair reaches at most ``reach``
   cell layers ahead in z and ``reach`` to either side in y, so tiles of ``reach``
   layers in z by ``reach`` rows in y, taken in 6 colours (z-tile mod 2, y-tile mod 3),
   never write the same particle within one colour. Each colour is one parallel loop over
   its tiles. The order of the sums does not depend on the number of threads.
3. Inputs are gathered through the index and packed once into a record per particle (``_NR`` float64: position,
   velocity, m, rho, P/rho^2, c, and 1/rho, negative for walls) and into x/y/z arrays for
   the search; in 2D z = v_z = 0.
4. The search reads float32 copies of the positions and tests 8 candidates at a time with
   one vector compare (``fluid_sph.simd``), appending the hits through a 256-entry table
   (``_scan8``); rows whose cells all lie beyond the support are skipped. Its radius has a
   margin (``_search_s2``) that keeps every pair of the plain loop's float64 test; the few
   pairs it adds lie in a shell beyond the support (about 3e-5 of it thick in the 1.6 m
   dam-break tank), where every kernel and so every pair term vanishes. The pair terms are
   float64. Against the float64 search in blocks of 4: the 3D loop about 10 % faster (the
   benchmark block and the A1 dam-break column alike), the 2D one 6-8 % on the block
   (``benchmarks/bench_ab.py``, AMD EPYC; README).
5. The 3D pair terms (``_pair_terms``) first copy the neighbours' records into a contiguous
   buffer, 4 records at a time with in-register transposes (``simd.make_gather4``), then
   run one loop without branches that LLVM vectorises, compiled once per kernel (the
   kernel id is a literal there, so no other kernel's branch is left in the loop): the
   kernel derivative is written with max(., 0) so that it vanishes outside its support, the
   reciprocals 1/r, 1/(r^2 + eta^2) and 1/(rho_i + rho_j) come from one division, the
   "approaching pairs only" test is min(v_ij . x_ij, 0). That loop is compiled with
   fastmath flags {reassoc, contract, nsz, arcp}; the density difference rho_j - rho_i of
   the diffusion term is formed outside them (``_psi``), so no cancellation is
   reassociated. It returns particle i's sums and leaves the j-side terms in a buffer that
   ``_scatter`` adds to the neighbours, 4 at a time (``simd.make_scatter_add4``, with the
   same multiply and add per entry as a scalar loop). The neighbours are padded to a
   multiple of 4 with a far, massless dummy record, so the vector loop leaves no pair to a
   scalar remainder, and both functions are inlined into the per-thread function
   ``_tiles_sums`` (together 7-11 % faster, ``benchmarks/bench_ab.py``).
   ``tests/test_rates_consistency.py`` checks the result against a plain all-pairs
   reference to 1e-9 relative.

6. Dry walls are passed over. A wall pairs only with fluid entries (wall-wall pairs are
   skipped), so a wall with no fluid entry in the rows it would scan has no pair, and its
   sums stay zero. A prefix count of the fluid entries in cell order (``_fluid_prefix``)
   answers that per row in O(1): per cell of walls (``_dry``, 3D) and per wall. The
   result is the same bit for bit. In a tank most walls are dry: the 3D dam break at dp
   0.01 m has 135,516 wall particles, 14,737 of them within a support of the water at the
   start. The threads' tiles weigh dry walls at a fiftieth (``_colour_bounds``).
   ``benchmarks/bench_ab.py --scene dam-break --set dim=3 --set dp=0.01``: 1.114 on two
   threads, 1.234 on one at dp 0.012; ``benchmarks/bench_dry_walls.py``: the rates with
   every wall over those without the dry walls 1.36 / 1.62 on 1 / 2 threads, 1.64 / 1.96
   before (AMD EPYC; README).

A degenerate input (two particles at the same position, rho = 0) gives inf/NaN in the rates,
which the solver's guards report, rather than a ZeroDivisionError.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import literally, njit, prange, uint64

from .simd import make_gather4, make_scatter_add4, mask8, store8

FLUID = 0

#: fields of the packed per-particle record; _IRS is 1/rho for fluid, -1/rho for walls
_NR = 11
_X, _VX, _M, _RHO, _PR2, _C, _IRS = 0, 3, 6, 7, 8, 9, 10
#: per-particle sums: a_x, a_y, a_z, drho/dt, de/dt
_NA = 5
#: copies of 4 records into / weighted adds of 4 columns from the per-pair buffers
_gather4 = make_gather4(_NR)
_scatter_add4 = make_scatter_add4(_NA)
#: fastmath flags of the pair loop (no 'afn', no 'nnan'/'ninf': NaN still propagates)
_FM = {"reassoc", "contract", "nsz", "arcp"}
#: initial capacity of the per-task neighbour buffers (not a power of two: the rows of the
#: (fields, capacity) buffers would share cache sets)
_CAP0 = 600
#: particles per prange task of the gather form
_NCHUNK = 256
#: the dummy record's coordinates (m): beyond any support, and its squares stay finite
_FAR = 1e10
#: 'no particle to exclude' for _scan8 (the 3D half-shell rows never contain i)
_NO_SELF = np.uint64(2**64 - 1)
#: unit roundoff of float32 (the search's positions, _search_s2)
_U32 = 2.0**-24

#: compaction table for blocks of 8 candidates (_scan8): _LUT8[8 b + k] (uint8) is the
#: position of the k-th set bit of the 8-bit mask b (0 past the last one), _POP8[b] the
#: number of set bits
_LUT8 = np.zeros(256 * 8, dtype=np.uint8)
_POP8 = np.zeros(256, dtype=np.uint64)
for _b in range(256):
    _bits = [k for k in range(8) if _b >> k & 1]
    _POP8[_b] = len(_bits)
    _LUT8[8 * _b : 8 * _b + len(_bits)] = _bits


@njit(cache=True, error_model="numpy")
def _psi(rhoj, rhoi, hyd):
    """rho_j - rho_i + hydrostatic part, evaluated without fastmath (no reassociation)."""
    return (rhoj - rhoi) + hyd


@njit(cache=True)
def _search_s2(origin, cell, counts, s2):
    """The squared search radius (float32) of _scan8 for the grid (origin (3,) m, cell m,
    counts (3,)) of a search with squared radius s2 (m^2): s2 (1 + delta), so that every
    pair with |x_i - x_j|^2 < s2 in float64 also passes the float32 test.

    The bound: the positions lie in the grid's box, |x| <= L; each float32 coordinate is
    within u L of its float64 value (u = 2^-24), so a difference is within E = 2 u L before
    its own rounding, and for r < s = sqrt(s2) the float32 r^2 (one subtraction, three
    squares, two additions, each within a factor 1 + u) stays below
    s^2 (1 + 2 sqrt(3) E/s + 3 (E/s)^2) (1 + u)^6. delta is twice that with e = 2 u (L/s + 1)
    >= E/s, plus 16 u for the roundings (and that of s2 to float32): for the 1.6 m
    dam-break tank at s = 0.024 m, delta = 5.7e-5."""
    big = 0.0
    for d in range(3):
        big = max(big, abs(origin[d]), abs(origin[d] + counts[d] * cell))
    e = 2.0 * _U32 * (big / math.sqrt(s2) + 1.0)
    delta = 2.0 * (2.0 * math.sqrt(3.0) * e + 3.0 * e * e + 8.0 * _U32)
    return np.float32(s2 * (1.0 + delta))


@njit(cache=True, error_model="numpy")
def _scan8(X, Y, Z, FL, wall, ACT, passive, lo, hi, ui, xi, yi, zi, s2, buf, m):
    """Append the j in [lo, hi), j != ui, with |x_i - x_j|^2 < s2 in float32 (X, Y, Z, xi,
    yi, zi and s2 float32, s2 from _search_s2) to buf[m:] (fluid j only if ``wall``; active
    j only if ``passive``, i.e. i is a halo or image entry whose rates are not written);
    returns the new count. ui = _NO_SELF: no entry to exclude (the 3D half-shell rows never
    contain i). The self test sits behind that check, which LLVM takes out of the loop:
    without it the 3D loop ran 4.6 % slower (one A/B).

    Blocks of 8 candidates give an 8-bit mask (simd.mask8) whose set bits are appended in
    one 8-lane store (simd.store8, through _LUT8/_POP8). Reads up to 7 entries past hi (the
    arrays are padded) and writes up to 7 past the new count (buf has room). Blocks of 16
    (two compares, two stores) were slower: 0.77 of this in one A/B.
    """
    for b in range((hi - lo + uint64(7)) // uint64(8)):
        j0 = lo + uint64(8) * b
        msk = mask8(X, Y, Z, j0, xi, yi, zi, s2)
        if wall:  # a wall particle skips wall-wall pairs
            for k in range(8):
                msk &= ~(uint64(not FL[j0 + uint64(k)]) << uint64(k))
        if passive:  # a pair of two unwritten entries changes no written rate
            for k in range(8):
                msk &= ~(uint64(not ACT[j0 + uint64(k)]) << uint64(k))
        rem = hi - j0
        if rem < uint64(8):
            msk &= (uint64(1) << rem) - uint64(1)
        if ui != _NO_SELF:
            d = ui - j0  # wraps (huge) for ui < j0
            if d < uint64(8):
                msk &= ~(uint64(1) << d)
        store8(buf, m, _LUT8, msk * uint64(8), j0)
        m += _POP8[msk]
    return m


@njit(cache=True, error_model="numpy", fastmath=_FM, inline="always")
def _pair(
    dxx, dyy, dzz, vxij, vyij, vzij, rhoi, rhoj, prs, csum, irs, tmu, kernel, invh, wfac,
    eta2, ghc, gx, gy, gz, ah,
):  # fmt: skip
    """The terms of one pair (x_ij, v_ij) = (dxx.., vxij..); prs = P_i/rho_i^2 + P_j/rho_j^2,
    csum = c_i + c_j, irs = the record's 1/rho_j (negative for a wall j), tmu = 2 mu / rho_i,
    kernel = the kernel id (0 cubic, 1 quartic, 2 Wendland), a literal in the loops that
    call this (numba.literally), so that each kernel gets its own loop with the other
    kernels' branches pruned: with a run-time id LLVM evaluates all three and selects,
    about 5 % slower. The callers branch on the id outside these loops, in the parallel
    loop itself: behind a function of its own, not inlined, the call cost another 10 %.

    Returns (cont, fpsi, irf, ep, tx, ty, tz), with which particle i gets
    drho/dt += m_j (cont - dd_i irf fpsi), 2 de/dt += m_j ep, dv/dt += m_j t, and j gets
    drho/dt += m_i (cont + dd_j irf_i fpsi), 2 de/dt += m_i ep, dv/dt -= m_i t:
    cont = fr v_ij.x_ij (eq 9), fpsi = fr psi r^2/(r^2 + eta^2) (diffusion), irf = 1/rho_j
    for fluid j else 0, ep = qa v_ij.x_ij - qb |v_ij|^2 (eq 11 + viscous dissipation),
    t = qb v_ij - qa x_ij (eqs 10, 12, 13), qa = fr (prs + Pi_ij), qb = B_ij / m_j.
    """
    r2 = dxx * dxx + dyy * dyy + dzz * dzz
    r = math.sqrt(r2)
    r2e = r2 + eta2
    rsum = rhoi + rhoj
    p = r2e * rsum
    rin = 1.0 / (r * p)
    inv_r = rin * p  # 1 / r
    rr = rin * r  # 1 / ((r^2 + eta^2) (rho_i + rho_j))
    inv_r2e = rr * rsum  # 1 / (r^2 + eta^2)
    # kernel derivative df/dq at q = r/h (eqs 3-5), zero beyond the support
    q = r * invh
    if kernel == 0:
        t = max(2.0 - q, 0.0)
        dsh = (-3.0 + 2.25 * q) * q if q <= 1.0 else -0.75 * t * t
    elif kernel == 1:
        t1 = max(2.5 - q, 0.0)
        t2 = max(1.5 - q, 0.0)
        t3 = max(0.5 - q, 0.0)
        dsh = -4.0 * t1 * t1 * t1 + 20.0 * t2 * t2 * t2 - 40.0 * t3 * t3 * t3
    else:
        t = max(2.0 - q, 0.0)
        dsh = -10.0 * q * t * t * t
    fr = wfac * dsh * inv_r  # grad_i W_ij = fr * x_ij
    vdotx = vxij * dxx + vyij * dyy + vzij * dzz
    g = r2 * inv_r2e  # r^2 / (r^2 + eta^2)
    # density diffusion, psi_ij = rho_j - rho_i + rho0 g.x_ij / C^2 (psi_ji = -psi_ij)
    psi = _psi(rhoj, rhoi, ghc * (gx * dxx + gy * dyy + gz * dzz))
    fpsi = fr * g * psi
    # P_i/rho_i^2 + P_j/rho_j^2 + Pi_ij (approaching pairs only), times fr
    qa = fr * (prs - ah * csum * min(vdotx, 0.0) * rr)
    # B_ij / m_j = 2 mu (x_ij . grad) / (rho_i rho_j (r^2 + eta^2)) (Morris viscosity)
    qb = tmu * abs(irs) * g * fr
    v2 = vxij * vxij + vyij * vyij + vzij * vzij
    ep = qa * vdotx - qb * v2
    return (
        fr * vdotx, fpsi, max(irs, 0.0), ep,
        qb * vxij - qa * dxx, qb * vyij - qa * dyy, qb * vzij - qa * dzz,
    )  # fmt: skip


@njit(cache=True, inline="always")
def _own(R, i):
    """Particle i's record: x, y, z, v_x, v_y, v_z, rho, P/rho^2, c, 1/rho, and 1.0 for a
    fluid particle (0.0 for a wall)."""
    b = _NR * i
    irs = R[b + _IRS]
    return (
        R[b], R[b + 1], R[b + 2], R[b + 3], R[b + 4], R[b + 5], R[b + _RHO], R[b + _PR2],
        R[b + _C], abs(irs), 1.0 if irs > 0.0 else 0.0,
    )  # fmt: skip


@njit(cache=True, error_model="numpy", fastmath=_FM)
def _pair_sums(kernel, R, buf, m, i, pc):
    """Sums over all m neighbours buf[:m] of particle i (the gather form, used in 2D):
    (a_x, a_y, a_z, drho/dt, 2 de/dt) without gravity. pc: the pair constants (invh, wfac,
    eta2, dd, ghc, gx, gy, gz, two_mu, ah) of _pair_constants. kernel: a literal (see _pair)."""
    literally(kernel)
    invh, wfac, eta2, dd, ghc, gx, gy, gz, two_mu, ah = pc
    xi, yi, zi, vxi, vyi, vzi, rhoi, pri, ci, iri, fluid_i = _own(R, i)
    ddi = dd * fluid_i  # density diffusion, fluid-fluid pairs only
    tmu = two_mu * iri
    ax = 0.0
    ay = 0.0
    az = 0.0
    dr = 0.0
    den = 0.0
    for k in range(m):
        bj = _NR * buf[k]
        mj = R[bj + _M]
        cont, fpsi, irf, ep, tx, ty, tz = _pair(
            xi - R[bj], yi - R[bj + 1], zi - R[bj + 2], vxi - R[bj + 3], vyi - R[bj + 4],
            vzi - R[bj + 5], rhoi, R[bj + _RHO], pri + R[bj + _PR2], ci + R[bj + _C],
            R[bj + _IRS], tmu, kernel, invh, wfac, eta2, ghc, gx, gy, gz, ah,
        )  # fmt: skip
        dr += mj * (cont - ddi * irf * fpsi)
        den += mj * ep
        ax += mj * tx
        ay += mj * ty
        az += mj * tz
    return ax, ay, az, dr, den


@njit(cache=True, error_model="numpy", fastmath=_FM, inline="always")
def _pair_terms(kernel, R, buf, m, i, pc, G, T):
    """Pair terms of particle i with its m half-shell neighbours buf[:m] (the symmetric
    form, used in 3D). pc: the pair constants (invh, wfac, eta2, dd, ghc, gx, gy, gz,
    two_mu, ah) of _pair_constants: dd = 2 delta h C, two_mu = 2 mu, ah = alpha h.

    Returns i's sums (a_x, a_y, a_z, drho/dt, 2 de/dt) without gravity. For each pair k
    leaves in T[:, k] what particle j receives, before the factor m_i: the acceleration
    vector with its sign for i (j gets -m_i T[0:3, k]), drho/dt (m_i T[3, k]) and 2 de/dt
    (m_i T[4, k] / 2). The neighbours' records are first copied into G (fields, k), 4 at a
    time (simd.make_gather4): with contiguous operands and results LLVM vectorises the loop.
    buf is padded to a multiple of 4 with the dummy record that _pack puts after the last
    entry (far away, massless: its terms are exactly 0), and the loop runs over the padded
    count, so no pair is left to a scalar remainder (the sums differ from the unpadded
    loop's in the last bits only, as they are added in other vector lanes).

    Inlined (at Numba's IR level) into _tiles_sums, with _scatter, where both were a call
    per particle: with the padding, the 3D loop 7-11 % faster (``benchmarks/bench_ab.py``,
    AMD EPYC; README). kernel: a literal there (see _pair).
    """
    invh, wfac, eta2, dd, ghc, gx, gy, gz, two_mu, ah = pc
    dummy = uint64((R.shape[0] - 4) // _NR - 1)  # _pack's dummy record
    for k in range(3):
        buf[m + uint64(k)] = dummy
    cap = uint64(G.shape[1])
    m4 = (m + uint64(3)) & ~uint64(3)
    for k in range(0, m4, 4):
        _gather4(R, buf, uint64(k), G, cap)
    xi, yi, zi, vxi, vyi, vzi, rhoi, pri, ci, iri, fluid_i = _own(R, i)
    ddi = dd * fluid_i  # density diffusion, fluid-fluid pairs only
    ddj = dd * iri * fluid_i  # j side: dd m_i / rho_i, over m_i
    tmu = two_mu * iri
    ax = 0.0
    ay = 0.0
    az = 0.0
    dr = 0.0
    den = 0.0
    for k in range(m4):
        mj = G[_M, k]
        rhoj = G[_RHO, k]
        cont, fpsi, irf, ep, tx, ty, tz = _pair(
            xi - G[0, k], yi - G[1, k], zi - G[2, k], vxi - G[3, k], vyi - G[4, k],
            vzi - G[5, k], rhoi, rhoj, pri + G[_PR2, k], ci + G[_C, k], G[_IRS, k], tmu,
            kernel, invh, wfac, eta2, ghc, gx, gy, gz, ah,
        )  # fmt: skip
        dr += mj * (cont - ddi * irf * fpsi)
        den += mj * ep
        ax += mj * tx
        ay += mj * ty
        az += mj * tz
        T[0, k] = tx
        T[1, k] = ty
        T[2, k] = tz
        T[3, k] = cont + ddj * irf * rhoj * fpsi  # irf rho_j: 1 for a fluid j, else 0
        T[4, k] = ep
    return ax, ay, az, dr, den


@njit(cache=True, error_model="numpy", inline="always")
def _scatter(A, buf, m, T, mi, w):
    """A[buf[k], f] += w[f] T[f, k] for the m pairs: the j-side terms of _pair_terms of a
    particle of mass mi, with w = (-mi, -mi, -mi, mi, mi / 2) (written into the scratch
    array w); 4 pairs at a time (simd.make_scatter_add4)."""
    w[0] = -mi
    w[1] = -mi
    w[2] = -mi
    w[3] = mi
    w[4] = 0.5 * mi
    m4 = m & ~uint64(3)
    cap = uint64(T.shape[1])
    for k in range(0, m4, 4):
        _scatter_add4(A, buf, uint64(k), T, cap, w)
    for k in range(m4, m):
        j = buf[k]
        for f in range(_NA):
            A[j, f] += w[f] * T[f, k]


@njit(cache=True, error_model="numpy")
def _put_motion(x, v, k, dim, i, X, Y, Z, R):
    """Entry i's position and velocity from row k of x, v (_pack)."""
    b = _NR * i
    X[i] = x[k, 0]
    Y[i] = x[k, 1]
    Z[i] = x[k, 2] if dim == 3 else 0.0
    for d in range(3):
        R[b + _X + d] = x[k, d] if d < dim else 0.0
        R[b + _VX + d] = v[k, d] if d < dim else 0.0


@njit(cache=True, error_model="numpy")
def _put_values(m, rho, p, c, kind, k, i, FL, R):
    """Entry i's m, rho, P/rho^2, c and fluid flag from element k of the arrays (_pack)."""
    b = _NR * i
    fl = kind[k] == FLUID
    FL[i] = fl
    r = rho[k]
    R[b + _M] = m[k]
    R[b + _RHO] = r
    R[b + _PR2] = p[k] / (r * r)
    R[b + _C] = c[k]
    R[b + _IRS] = 1.0 / r if fl else -1.0 / r


@njit(cache=True, parallel=True, error_model="numpy")
def _pack(x, v, m, rho, p, c, kind, xh, vh, mh, rhoh, ph, ch, kindh, pos_src, val_src, n_own,
          X, Y, Z, FL, R, A, active):  # fmt: skip
    """Packed copies for the loops, gathered from unsorted arrays into the given arrays (X, Y, Z, FL: N + 8;
    R: _NR (N + 1) + 4; A: (N, _NA); active: N + 8, with N = len(pos_src)): entry i of the packed
    (cell-ordered) arrays is position x[pos_src[i]], velocity v[pos_src[i]] and the values
    m, rho, P/rho^2 (formed here from p and rho), c, kind of particle val_src[i] (pos_src =
    val_src without symmetry images; an image takes its position from the extended x and its
    values from the particle it copies); active[i] = pos_src[i] < n_own (the entries whose
    rates are written). X, Y, Z: float32 positions for the search (_scan8), padded for
    its blocks of 8; FL:
    fluid flags; R: the records for the pair terms, then a dummy record N that pads the 3D
    pair loop's blocks of 4 (_pair_terms: at 1e10 m, massless, so its pair terms are 0 and
    finite), then padding for simd's gather4; A: zeroed per-particle sums.

    xh, vh, mh, rhoh, ph, ch, kindh: a second source, read-only entries (another rank's halo)
    that follow the first without being copied onto it: index pos_src[i] >= len(x) is row
    pos_src[i] - len(x) of xh, vh, and val_src[i] >= len(m) element val_src[i] - len(m) of
    the others (empty arrays: none)."""
    n = pos_src.shape[0]
    dim = x.shape[1]
    nx = x.shape[0]
    nv = m.shape[0]
    for k in range(n, n + 8):
        X[k] = 0.0
        Y[k] = 0.0
        Z[k] = 0.0
        FL[k] = False
        active[k] = False
    for k in range(_NR * n, _NR * (n + 1) + 4):
        R[k] = 0.0
    for d in range(3):
        R[_NR * n + _X + d] = _FAR
    R[_NR * n + _RHO] = 1.0
    R[_NR * n + _IRS] = 1.0
    for i in prange(n):
        ip = pos_src[i]
        iv = val_src[i]
        active[i] = ip < n_own
        if ip < nx:
            _put_motion(x, v, ip, dim, i, X, Y, Z, R)
        else:
            _put_motion(xh, vh, ip - nx, dim, i, X, Y, Z, R)
        if iv < nv:
            _put_values(m, rho, p, c, kind, iv, i, FL, R)
        else:
            _put_values(mh, rhoh, ph, ch, kindh, iv - nv, i, FL, R)
        for k in range(_NA):
            A[i, k] = 0.0


class PackBuffers:
    """The packed arrays of :func:`compute_rates`, kept between calls.

    Allocating them afresh every step (25 MB for 157,000 particles in 3D) costs page faults
    that the rates then pay: 4-6 ms a step in ``benchmarks/bench_rates.py``. They grow by
    10 % when a call needs more entries (symmetry images vary from step to step).
    """

    def __init__(self):
        self.capacity = 0

    def views(self, n: int):
        """(X, Y, Z, FL, R, A, active) views for n entries; X, Y, Z float32 (_scan8)."""
        if n > self.capacity:
            cap = int(1.1 * n) + 16
            self._x = np.empty(cap + 8, dtype=np.float32)
            self._y = np.empty(cap + 8, dtype=np.float32)
            self._z = np.empty(cap + 8, dtype=np.float32)
            self._fl = np.empty(cap + 8, dtype=np.bool_)
            self._r = np.empty(_NR * (cap + 1) + 4)
            self._a = np.empty((cap, _NA))
            self._act = np.empty(cap + 8, dtype=np.bool_)
            self.capacity = cap
        return (
            self._x[: n + 8], self._y[: n + 8], self._z[: n + 8], self._fl[: n + 8],
            self._r[: _NR * (n + 1) + 4], self._a[:n], self._act[: n + 8],
        )  # fmt: skip


@njit(cache=True)
def _cell_of(xi, yi, zi, origin, inv, counts, dim):
    """Cell coordinates (position - origin) / cell side and the clamped cell indices of the
    point (xi, yi, zi); the z index is 0 in 2D. The same operations as
    ``neighbours.cell_index``, so a particle finds the cell the counting sort put it in: not
    inlined at Numba's IR level, where it would take the fastmath flags of _tiles_sums
    (which may turn (x - o) * (1 / cell) into (x - o) / cell, an ulp apart)."""
    fx = (xi - origin[0]) * inv
    fy = (yi - origin[1]) * inv
    fz = (zi - origin[2]) * inv
    cx = min(max(int(fx), 0), counts[0] - 1)
    cy = min(max(int(fy), 0), counts[1] - 1)
    cz = min(max(int(fz), 0), counts[2] - 1) if dim == 3 else 0
    return fx, fy, fz, cx, cy, cz


@njit(cache=True)
def _tile(t, p_out, p_in, ni, c_inner, reach, dim, nzc, ny):
    """Cell rows [za, zb) x [ya, yb) of task t in the colour (p_out, p_in) of _pairs_loop."""
    so = p_out + 2 * (t // ni)
    si = p_in + c_inner * (t % ni)
    if dim == 3:
        za = so * reach
        ya = si * reach
        return za, min(za + reach, nzc), ya, min(ya + reach, ny)
    ya = so * reach
    return 0, 1, ya, min(ya + reach, ny)


@njit(cache=True)
def _gap(d, c, f, cell, eps):
    """Distance (m) along one axis from a particle at cell coordinate f (position over cell
    side) to the layer of cells c = its own + d; 0 for its own layer, less a rounding margin."""
    if d > 0:
        return max((c - f) * cell - eps, 0.0)
    if d < 0:
        return max((f - c - 1) * cell - eps, 0.0)
    return 0.0


@njit(cache=True)
def split_by_load(load, parts):
    """Bounds b (parts + 1,) of contiguous task ranges [b[k], b[k + 1]) with near-equal load.

    A task goes to the earlier part when the middle of its load lies before that part's
    share, so each part's load is within one task's load of sum(load) / parts. A prange over
    the parts then splits the work evenly, where a prange over the tasks splits their count
    (numba's OpenMP layer hands each thread an equal contiguous block of iterations).

    Args:
        load: (n,) each task's estimated work, >= 0. parts: number of ranges, >= 1.
    """
    n = load.shape[0]
    b = np.empty(parts + 1, dtype=np.int64)
    total = 0.0
    for t in range(n):
        total += load[t]
    b[0] = 0
    acc = 0.0
    t = 0
    for k in range(1, parts):
        target = total * k / parts
        while t < n and acc + 0.5 * load[t] < target:
            acc += load[t]
            t += 1
        b[k] = t
    b[parts] = n
    return b


@njit(cache=True, error_model="numpy", fastmath=_FM)
def _tiles_sums(kernel, t0, t1, p_out, p_in, ni, c_inner, X, Y, Z, FL, R, A, active, dim,
                cell_start, origin, cell, counts, reach, s2, pc, FC):  # fmt: skip
    """The pair sums of tiles [t0, t1) of the colour (p_out, p_in) of _pairs_loop: one
    thread's share, compiled as a function of its own, not in the parallel loop's body,
    whose parfor passes then cost more compile time (``bench_compile.py --alone
    _rates_pairs_0``, AMD EPYC: 6.9-7.8 s of CPU against 10.0-11.2 s; and the step ran
    13-15 % faster so, README). kernel: a literal (see _pair).

    Compiled with the pair loop's fastmath flags, which _pair_terms, inlined here, needs
    for its vector sums. They leave the search as stated (every float64 neighbour, see
    _search_s2): the distance test is simd.mask8's own IR (no flags), _scan8, _search_s2
    and _gap are functions of their own (LLVM keeps their flags when it inlines them), and
    what is left here (cell coordinates, one row test against s2 of gaps already shortened
    by eps) can change by an ulp at most, far below eps.

    FC: (n + 1,) the fluid entries before each entry (``_fluid_prefix``): a wall whose
    half-shell rows hold no fluid entry pairs with nothing (wall-wall pairs are skipped),
    so it is passed over without its scan, the same sums bit for bit. In a tank most walls
    are such dry walls: the 3D dam break at dp 0.01 m has 135,516 wall particles, 14,737 of
    them within a support of the water at the start."""
    literally(kernel)
    inv = 1.0 / cell
    eps = 1e-7 * cell
    nz_reach = reach if dim == 3 else 0
    nx, ny, nzc = counts[0], counts[1], counts[2]
    n_rows = (2 * reach + 1) * (2 * reach + 1)
    s2f = _search_s2(origin, cell, counts, s2)  # the float32 search's radius
    for t in range(t0, t1):
        # the tile's rows written out, not through _tile: with the call here the
        # loop ran about 10 % slower on one thread (3 A/B pairs, dam-break column A2)
        so = p_out + 2 * (t // ni)
        si = p_in + c_inner * (t % ni)
        if dim == 3:
            za = so * reach
            zb = min(za + reach, nzc)
            ya = si * reach
            yb = min(ya + reach, ny)
        else:
            za = 0
            zb = 1
            ya = so * reach
            yb = min(ya + reach, ny)
        # per-tile buffers, as small as they start (as before the split by load)
        cap = _CAP0
        # neighbour indices of one particle; with total + 4 <= cap (below) store8's writes,
        # up to 7 past the count, end by cap + 3
        buf = np.empty(cap + 8, dtype=np.uint64)
        G = np.empty((_NR, cap))
        T = np.empty((_NA, cap))
        w = np.empty(_NA)  # scratch for the j-side weights of _scatter
        row_lo = np.empty(n_rows, dtype=np.uint64)
        row_hi = np.empty(n_rows, dtype=np.uint64)
        for zr in range(za, zb):
            for yr in range(ya, yb):
                row = nx * (yr + ny * zr)
                for cxc in range(nx):
                    ca = cell_start[row + cxc]
                    cb = cell_start[row + cxc + 1]
                    if ca == cb:
                        continue
                    if FC[cb] == FC[ca] and _dry(
                        FC, cell_start, cxc, yr, zr, ca, nx, ny, nzc, reach, nz_reach, True
                    ):
                        continue  # walls only, and no fluid entry in any row they scan
                    for i in range(ca, cb):
                        xi = R[_NR * i]  # float64, from the record (X, Y, Z are float32)
                        yi = R[_NR * i + 1]
                        zi = R[_NR * i + 2]
                        fx, fy, fz, cx, cy, cz = _cell_of(xi, yi, zi, origin, inv, counts, dim)
                        x0 = max(cx - reach, 0)
                        x1 = min(cx + reach, nx - 1)
                        # the half-shell rows: their ranges first, then the scan
                        nr = 0
                        total = uint64(0)
                        for dz in range(0, nz_reach + 1):
                            z = cz + dz
                            if z >= nzc:
                                continue
                            # distance from x_i to the plane of cells z (0 for its own)
                            tz = _gap(dz, z, fz, cell, eps)
                            for dy in range(-reach if dz > 0 else 0, reach + 1):
                                y = cy + dy
                                if y < 0 or y >= ny:
                                    continue
                                ty = _gap(dy, y, fy, cell, eps)
                                if ty * ty + tz * tz >= s2:  # the row is beyond the support
                                    continue
                                base = nx * (y + ny * z)
                                lo = uint64(cell_start[base + x0])
                                hi = uint64(cell_start[base + x1 + 1])
                                if dy == 0 and dz == 0:  # own row: the entries after i
                                    lo = uint64(i + 1)
                                if hi > lo:
                                    row_lo[nr] = lo
                                    row_hi[nr] = hi
                                    nr += 1
                                    total += hi - lo
                        wall_i = not FL[i]
                        if wall_i:  # a dry wall: no fluid entry in its rows, no pair
                            nf = 0
                            for r in range(nr):
                                nf += FC[row_hi[r]] - FC[row_lo[r]]
                            if nf == 0:
                                continue
                        if total + uint64(4) > uint64(cap):  # gather4 writes 4 at a time
                            cap = 2 * total + 75
                            buf = np.empty(cap + 8, dtype=np.uint64)
                            G = np.empty((_NR, cap))
                            T = np.empty((_NA, cap))
                        passive = not active[i]
                        m = uint64(0)
                        xf = np.float32(xi)  # as _pack rounds X, Y, Z
                        yf = np.float32(yi)
                        zf = np.float32(zi)
                        for r in range(nr):
                            m = _scan8(
                            X, Y, Z, FL, wall_i, active, passive, row_lo[r], row_hi[r],
                            _NO_SELF, xf, yf, zf, s2f, buf, m,
                        )  # fmt: skip
                        # the kernel id a constant: one compiled loop per kernel (_pair)
                        ax, ay, az, dr, den = _pair_terms(kernel, R, buf, m, i, pc, G, T)
                        A[i, 0] += ax
                        A[i, 1] += ay
                        A[i, 2] += az
                        A[i, 3] += dr
                        A[i, 4] += 0.5 * den
                        _scatter(A, buf, m, T, R[_NR * i + _M], w)


@njit(cache=True)
def _dry(FC, cell_start, cx, cy, cz, own_lo, nx, ny, nzc, reach, nz_reach, half):
    """True when no fluid entry lies in the rows of cells around cell (cx, cy, cz), x within
    reach: with ``half`` the half shell of _tiles_sums (dz in [0, reach], dy >= 0 in its own
    plane, its own row from entry own_lo on), else the full shell of the gather form (dz,
    dy in [-reach, reach]). Each is a superset of the rows an entry of that cell scans (the
    scans also skip rows beyond the support), so a wall there pairs with nothing."""
    x0 = max(cx - reach, 0)
    x1 = min(cx + reach, nx - 1)
    for dz in range(0 if half else -nz_reach, nz_reach + 1):
        z = cz + dz
        if z < 0 or z >= nzc:
            continue
        for dy in range(0 if half and dz == 0 else -reach, reach + 1):
            y = cy + dy
            if y < 0 or y >= ny:
                continue
            base = nx * (y + ny * z)
            lo = own_lo if half and dy == 0 and dz == 0 else cell_start[base + x0]
            if FC[cell_start[base + x1 + 1]] > FC[lo]:
                return False
    return True


@njit(cache=True)
def _fluid_prefix(FL, n):
    """(n + 1,) int64: the fluid entries among the first q packed entries, q = 0..n."""
    FC = np.empty(n + 1, dtype=np.int64)
    k = 0
    for q in range(n):
        FC[q] = k
        if FL[q]:
            k += 1
    FC[n] = k
    return FC


@njit(cache=True)
def _colour_bounds(cell_start, counts, reach, dim, parts, FC):
    """The colours of _pairs_loop and each thread's tiles in each: returns (shape, bounds),
    shape (colours, 4) int64 rows (p_out, p_in, ni, c_inner) (the colour's parities, its
    tiles along the inner axis and the inner axis' colours), bounds (colours, parts + 1)
    the tile ranges of :func:`split_by_load` by the tiles' loads: their entries, the walls
    of rows with no fluid entry within ``reach`` rows (dry walls, passed over in
    _tiles_sums) at a fiftieth of the others. FC: the fluid prefix (``_fluid_prefix``)."""
    nx, ny, nzc = counts[0], counts[1], counts[2]
    # tiles of `reach` cell layers: outer axis z (3D) or y (2D), 2 colours; inner axis y
    # (3D only), 3 colours
    if dim == 3:
        n_outer = (nzc + reach - 1) // reach
        n_inner = (ny + reach - 1) // reach
        c_inner = 3
    else:
        n_outer = (ny + reach - 1) // reach
        n_inner = 1
        c_inner = 1
    # the fluid and wall entries in each row of cells (z, y), then the tiles' loads
    row_f = np.empty((nzc, ny))
    row_w = np.empty((nzc, ny))
    for zr in range(nzc):
        for yr in range(ny):
            row = nx * (yr + ny * zr)
            a = cell_start[row]
            b = cell_start[row + nx]
            row_f[zr, yr] = FC[b] - FC[a]
            row_w[zr, yr] = (b - a) - row_f[zr, yr]
    rz = reach if dim == 3 else 0
    row_n = np.empty((nzc, ny))
    for zr in range(nzc):
        for yr in range(ny):
            wet = False
            for z in range(max(zr - rz, 0), min(zr + rz + 1, nzc)):
                for y in range(max(yr - reach, 0), min(yr + reach + 1, ny)):
                    if row_f[z, y] > 0:
                        wet = True
            row_n[zr, yr] = row_f[zr, yr] + row_w[zr, yr] * (1.0 if wet else 0.02)
    shape = np.empty((2 * c_inner, 4), dtype=np.int64)
    bounds = np.empty((2 * c_inner, parts + 1), dtype=np.int64)
    for colour in range(2 * c_inner):
        p_out = colour % 2
        p_in = colour // 2
        no = (n_outer - p_out + 1) // 2
        ni = (n_inner - p_in + c_inner - 1) // c_inner
        load = np.zeros(no * ni)
        for t in range(no * ni):
            za, zb, ya, yb = _tile(t, p_out, p_in, ni, c_inner, reach, dim, nzc, ny)
            for zr in range(za, zb):
                for yr in range(ya, yb):
                    load[t] += row_n[zr, yr]
        b = split_by_load(load, parts)
        for k in range(parts + 1):  # element by element: no row assignment's shape checks
            bounds[colour, k] = b[k]
        shape[colour, 0] = p_out
        shape[colour, 1] = p_in
        shape[colour, 2] = ni
        shape[colour, 3] = c_inner
    return shape, bounds


@njit(inline="always")
def _pairs_loop(kernel, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts,
                reach, s2, pc, parts):  # fmt: skip
    """The sums A of the packed particles in the symmetric form: each pair once, tiles in
    colours (3D). kernel: the kernel id, a constant in the function this is inlined into
    (``_rates_pairs_<kernel>``, see ``RATES_PAIRS``), s2: support^2, pc: the pair constants
    of _pair_constants, parts: the threads (numba.get_num_threads() of the caller: read
    inside, it keeps the kernel out of Numba's cache).

    Pairs of two inactive entries (halo or symmetry images, whose rates are not written)
    are skipped: on two ranks of a 3D dam break they were 7.6 % of all pairs.

    The tiles of a colour are shared over the threads by their entry counts
    (:func:`split_by_load`), not by their number: a tank's tiles above the water hold only
    wall particles, and an equal count of tiles per thread left the 3D dam break's step
    1.2-1.3 times faster on two threads than on one."""
    # the colours' tile shapes and the threads' tile ranges (serial, a function of its own:
    # outside the parallel loop's function they cost it no compile time)
    FC = _fluid_prefix(FL, cell_start[-1])  # the dry walls' test in _tiles_sums
    shape, bounds = _colour_bounds(cell_start, counts, reach, dim, parts, FC)
    for colour in range(shape.shape[0]):
        p_out = shape[colour, 0]
        p_in = shape[colour, 1]
        ni = shape[colour, 2]
        c_inner = shape[colour, 3]
        for k in prange(parts):
            _tiles_sums(kernel, bounds[colour, k], bounds[colour, k + 1], p_out, p_in, ni,
                        c_inner, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell,
                        counts, reach, s2, pc, FC)  # fmt: skip


@njit(inline="always")
def _gather_loop(kernel, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts,
                 reach, s2, pc):  # fmt: skip
    """The sums A of the active packed particles in the gather form: each particle sums
    over all its neighbours and writes only its own entries (2D). kernel: as in
    :func:`_pairs_loop` (``RATES_GATHER``)."""
    n = A.shape[0]
    inv = 1.0 / cell
    eps = 1e-7 * cell
    nz_reach = reach if dim == 3 else 0
    nx, ny, nzc = counts[0], counts[1], counts[2]
    s2f = _search_s2(origin, cell, counts, s2)
    FC = _fluid_prefix(FL, cell_start[-1])  # the dry walls' test
    for c in prange(_NCHUNK):
        buf = np.empty(n + 8, dtype=np.uint64)  # neighbour indices of one particle
        for i in range((n * c) // _NCHUNK, (n * (c + 1)) // _NCHUNK):
            if not active[i]:
                continue
            xi = R[_NR * i]
            yi = R[_NR * i + 1]
            zi = R[_NR * i + 2]
            fx, fy, fz, cx, cy, cz = _cell_of(xi, yi, zi, origin, inv, counts, dim)
            x0 = max(cx - reach, 0)
            x1 = min(cx + reach, nx - 1)
            wall_i = not FL[i]
            if wall_i and _dry(FC, cell_start, cx, cy, cz, 0, nx, ny, nzc, reach, nz_reach, False):
                for k in range(_NA):  # a dry wall: the sums of no pair (_tiles_sums)
                    A[i, k] = 0.0
                continue
            xf = np.float32(xi)
            yf = np.float32(yi)
            zf = np.float32(zi)
            m = uint64(0)
            for dz in range(-nz_reach, nz_reach + 1):
                z = cz + dz
                if z < 0 or z >= nzc:
                    continue
                tz = _gap(dz, z, fz, cell, eps)
                for dy in range(-reach, reach + 1):
                    y = cy + dy
                    if y < 0 or y >= ny:
                        continue
                    ty = _gap(dy, y, fy, cell, eps)
                    if ty * ty + tz * tz >= s2:  # the whole row is beyond the support
                        continue
                    base = nx * (y + ny * z)
                    lo = uint64(cell_start[base + x0])
                    hi = uint64(cell_start[base + x1 + 1])
                    m = _scan8(
                        X, Y, Z, FL, wall_i, active, False, lo, hi, uint64(i), xf, yf, zf, s2f,
                        buf, m,
                    )  # fmt: skip
            ax, ay, az, dr, den = _pair_sums(kernel, R, buf, m, i, pc)  # a constant (_pair)
            A[i, 0] = ax
            A[i, 1] = ay
            A[i, 2] = az
            A[i, 3] = dr
            A[i, 4] = 0.5 * den


# One compiled loop per kernel, each with only its own pair terms: a first run compiles the
# kernel it uses, not all three as when the id was a run-time argument with a branch per
# kernel (``benchmarks/bench_compile.py``, AMD EPYC: the 3D loop 9-11 s of CPU against 13-17
# s, 2D 4.4 against 7.7 s). The loops are inlined at Numba's IR level, so their prange is
# each wrapper's. Written out, not made by a factory: closures from one factory share a
# qualified name, and so one entry of Numba's cache index, and would load each other's code.
@njit(cache=True, parallel=True, error_model="numpy")
def _rates_pairs_0(X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                   s2, pc, parts):  # fmt: skip
    _pairs_loop(0, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                s2, pc, parts)  # fmt: skip


@njit(cache=True, parallel=True, error_model="numpy")
def _rates_pairs_1(X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                   s2, pc, parts):  # fmt: skip
    _pairs_loop(1, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                s2, pc, parts)  # fmt: skip


@njit(cache=True, parallel=True, error_model="numpy")
def _rates_pairs_2(X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                   s2, pc, parts):  # fmt: skip
    _pairs_loop(2, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                s2, pc, parts)  # fmt: skip


@njit(cache=True, parallel=True, error_model="numpy")
def _rates_gather_0(X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                    s2, pc):  # fmt: skip
    _gather_loop(0, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                 s2, pc)  # fmt: skip


@njit(cache=True, parallel=True, error_model="numpy")
def _rates_gather_1(X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                    s2, pc):  # fmt: skip
    _gather_loop(1, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                 s2, pc)  # fmt: skip


@njit(cache=True, parallel=True, error_model="numpy")
def _rates_gather_2(X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                    s2, pc):  # fmt: skip
    _gather_loop(2, X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts, reach,
                 s2, pc)  # fmt: skip


#: the 3D symmetric loop and the 2D gather loop of each kernel id (kernels.kernel_id)
RATES_PAIRS = (_rates_pairs_0, _rates_pairs_1, _rates_pairs_2)
RATES_GATHER = (_rates_gather_0, _rates_gather_1, _rates_gather_2)


def _pair_constants(dim, h, wfac, mu, alpha, delta, gvec, rho0, c0):
    """The pair constants pc = (1/h, wfac, eta^2 = 0.01 h^2, dd = 2 delta h C, rho0/C^2,
    gravity x, y, z (z = 0 in 2D), 2 mu, alpha h) of the loops."""
    g = np.asarray(gvec, dtype=np.float64)
    return (
        1.0 / h, float(wfac), 0.01 * h * h, 2.0 * delta * h * c0 if delta > 0.0 else 0.0,
        rho0 / (c0 * c0), float(g[0]), float(g[1]), float(g[2]) if dim == 3 else 0.0,
        2.0 * mu if mu > 0.0 else 0.0, alpha * h if alpha > 0.0 else 0.0,
    )  # fmt: skip


def _sums(X, Y, Z, FL, R, A, active, dim, cell_start, grid, kernel, support, pc):
    """Fill the per-particle sums A with the form that suits dim (see compute_rates)."""
    origin, cell, counts, reach = grid
    s2 = float(support) * float(support)
    if dim == 3:
        RATES_PAIRS[kernel](X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts,
                            reach, s2, pc, numba.get_num_threads())  # fmt: skip
    else:
        RATES_GATHER[kernel](X, Y, Z, FL, R, A, active, dim, cell_start, origin, cell, counts,
                             reach, s2, pc)  # fmt: skip


@njit(cache=True, parallel=True, error_model="numpy")
def _finish(A, FL, active, pos_src, R, gx, gy, gz, acc, drho, de):
    """Rates of the active entries from the sums A, written at pos_src[i] of the unsorted
    outputs; gravity for fluid particles. Walls get the fluid force per unit wall mass, no
    gravity (they are not integrated).

    Returns (max (c + |v|) m/s, max |a| m/s^2) over the active fluid entries: the limits
    of the stable time step (eq 35), with the same operations as
    ``integrator.step_limits`` on the written rates, so that the solver needs no pass of
    its own for them."""
    dim = acc.shape[1]
    cmax = 0.0
    amax = 0.0
    for i in prange(A.shape[0]):
        if not active[i]:
            continue
        k = pos_src[i]
        drho[k] = A[i, 3]
        de[k] = A[i, 4]
        fl = 1.0 if FL[i] else 0.0
        ax = A[i, 0] + fl * gx
        ay = A[i, 1] + fl * gy
        acc[k, 0] = ax
        acc[k, 1] = ay
        a2 = ax * ax + ay * ay
        if dim == 3:
            az = A[i, 2] + fl * gz
            acc[k, 2] = az
            a2 += az * az
        if FL[i]:
            b = _NR * i + _VX
            v2 = 0.0
            for d in range(dim):
                v2 += R[b + d] * R[b + d]
            cmax = max(cmax, R[_NR * i + _C] + np.sqrt(v2))
            amax = max(amax, np.sqrt(a2))
    return cmax, amax


def _no_halo(dim: int) -> tuple:
    """The empty second source of _pack: (x, v, m, rho, p, c, kind) with no rows."""
    e = np.empty(0)
    return (np.empty((0, dim)), np.empty((0, dim)), e, e, e, e, np.empty(0, dtype=np.int8))


def compute_rates(
    x, v, m, rho, p, c, kind, pos_src, val_src, n_own, cell_start, origin, cell, counts,
    reach, kernel, h, support, wfac, mu, alpha, delta, gvec, rho0, c0, acc, drho, de,
    buffers: PackBuffers | None = None, halo: tuple | None = None,
):  # fmt: skip
    """Rates of the particles, gathered into cell order through an index, written back at
    the particles' own indices (no sorted copies between the cell list and the loops).

    Args:
        x, v: (M, dim) positions (m) and velocities (m/s) of the particles and their images,
            in any order.
        m, rho, p, c, kind: (K,) mass kg, density kg/m^3, pressure Pa, sound speed m/s, kind
            (int8, 0 = fluid, >0 = boundary) of the particles an entry takes its values from.
        pos_src: (N,) index into x, v of the cell-ordered entry i (the counting sort's
            order); val_src: (N,) index into m, rho, p, c, kind (the same array without
            symmetry images). n_own: rates are written for the entries with pos_src < n_own
            (the others are halo entries: read, never written).
        cell_start: (n_cells + 1,) from the counting sort of x[pos_src]. origin (3,), cell
            (m), counts (3,), reach (cells per support radius): its grid.
        kernel: kernel id. h: smoothing length (m). support: support radius (m).
        wfac: sigma_d / h^(dim+1). mu: dynamic viscosity Pa s. alpha: artificial viscosity.
        delta: density diffusion. gvec: (3,) gravity m/s^2. rho0, c0: reference density and
            sound speed.
        acc: (n_own, dim) out, m/s^2; drho: (n_own,) out, kg/m^3/s; de: (n_own,) out, J/kg/s,
            at the entries' own indices (pos_src).
        buffers: a PackBuffers kept by the caller between calls (None: allocate).
        halo: None, or (x, v, m, rho, p, c, kind) of entries that follow those of x, v
            (positions: index pos_src >= len(x)) and of m ... kind (values: val_src >=
            len(m)), read in place: another rank's halo, which the caller then need not
            copy onto its own arrays. Their rates are not written (their position indices
            are >= n_own).

    Returns:
        (cmax, amax): max (c + |v|) in m/s and max |a| in m/s^2 over the written fluid
        entries (the time-step limits of ``integrator.step_limits``, bit for bit).

    The symmetric form (each pair once) is used in 3D, where it is about 1.2x faster at
    56 neighbours; the gather form in 2D, where it is about 1.15x faster at 20
    (``benchmarks/bench_rates.py``). Both give the same rates to rounding.
    """
    dim = x.shape[1]
    pc = _pair_constants(dim, h, wfac, mu, alpha, delta, gvec, rho0, c0)
    buffers = PackBuffers() if buffers is None else buffers
    X, Y, Z, FL, R, A, active = buffers.views(pos_src.shape[0])
    if halo is None:
        halo = _no_halo(x.shape[1])
    _pack(x, v, m, rho, p, c, kind, *halo, pos_src, val_src, n_own, X, Y, Z, FL, R, A, active)
    _sums(X, Y, Z, FL, R, A, active, dim, cell_start, (origin, cell, counts, reach), kernel,
          support, pc)  # fmt: skip
    return _finish(A, FL, active, pos_src, R, pc[5], pc[6], pc[7], acc, drho, de)
