"""The SPH rates (physics terms), one gather loop: each particle writes only its own entries.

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
wall or structure. Wall-wall pairs are skipped.

All arrays are in cell order ("local + halo"); rates are computed for entries whose
``active`` flag is set (local particles), halo entries are read only.

Implementation (for speed; the physics is that of the plain gather loop above, to rounding):

1. The inputs are copied once into a packed record per particle (``_NR`` float64: position,
   velocity, m, rho, P/rho^2, c, m/rho, 1/rho or 0 for walls) and into separate x/y/z arrays
   for the search; in 2D z = v_z = 0.
2. Per particle, the candidates of the ``(2 reach + 1)^(dim - 1)`` contiguous cell rows are
   tested without branches (``_scan``): blocks of 4 candidates give a 4-bit mask of
   "r^2 < support^2, j != i" (and, for a wall particle, "j is fluid"), whose set bits are
   appended to the neighbour list through a 16-entry table. Rows whose cells all lie beyond
   the support in y/z are skipped. The neighbour set and its order are exactly those of the
   plain loop.
3. The pair terms run over that list in one loop without branches (``_pair_sums``): the
   kernel derivative is written with max(., 0) so that it vanishes outside its support, the
   three reciprocals 1/r, 1/(r^2 + eta^2) and 1/(rho_i + rho_j) come from one division, the
   "approaching pairs only" test is min(v_ij . x_ij, 0), and ``error_model="numpy"`` removes
   the zero-division checks, so LLVM vectorises the loop. That loop alone is compiled with
   fastmath flags {reassoc, contract, nsz, arcp} (summation order of the five sums, FMA);
   the density difference rho_j - rho_i of the diffusion term is formed outside them
   (``_psi``), so no cancellation is reassociated. ``tests/test_rates_consistency.py`` checks
   the result against a plain all-pairs reference to 1e-9 relative.

A degenerate input (two particles at the same position, rho = 0) gives inf/NaN in the rates,
which the solver's guards report, rather than a ZeroDivisionError.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, uint64

FLUID = 0

#: fields of the packed per-particle record
_NR = 12
_X, _VX, _M, _RHO, _PR2, _C, _VOL, _IRHO = 0, 3, 6, 7, 8, 9, 10, 11
#: fastmath flags of the pair loop (no 'afn', no 'nnan'/'ninf': NaN still propagates)
_FM = {"reassoc", "contract", "nsz", "arcp"}
#: particles per prange task
_NCHUNK = 256

#: compaction tables for blocks of 4 candidates: _LUT[4 b + k] is the position of the k-th set
#: bit of the 4-bit mask b (0 past the last one), _POP[b] the number of set bits
_LUT = np.zeros(64, dtype=np.uint64)
_POP = np.zeros(16, dtype=np.uint64)
for _b in range(16):
    _bits = [k for k in range(4) if _b >> k & 1]
    _POP[_b] = len(_bits)
    _LUT[4 * _b : 4 * _b + len(_bits)] = _bits


@njit(cache=True, error_model="numpy")
def _psi(rhoj, rhoi, hyd):
    """rho_j - rho_i + hydrostatic part, evaluated without fastmath (no reassociation)."""
    return (rhoj - rhoi) + hyd


@njit(cache=True, error_model="numpy", fastmath=_FM)
def _pair_sums(R, buf, m, bi, kernel, invh, wfac, eta2, ddi, ghc, gx, gy, gz, two_mu_i, ah):
    """Sums over the m neighbours buf[:m] of the particle whose record starts at R[bi].

    Returns (ax, ay, az, drho, de) without gravity. ddi = 2 delta h C (0 for a wall particle),
    two_mu_i = 2 mu / rho_i, ah = alpha h.
    """
    xi = R[bi]
    yi = R[bi + 1]
    zi = R[bi + 2]
    vxi = R[bi + 3]
    vyi = R[bi + 4]
    vzi = R[bi + 5]
    rhoi = R[bi + _RHO]
    pri = R[bi + _PR2]
    ci = R[bi + _C]
    ax = 0.0
    ay = 0.0
    az = 0.0
    dr = 0.0
    den = 0.0
    for k in range(m):
        bj = _NR * buf[k]
        dxx = xi - R[bj]
        dyy = yi - R[bj + 1]
        dzz = zi - R[bj + 2]
        r2 = dxx * dxx + dyy * dyy + dzz * dzz
        r = math.sqrt(r2)
        mj = R[bj + _M]
        rhoj = R[bj + _RHO]
        r2e = r2 + eta2
        rsum = rhoi + rhoj
        p = r2e * rsum
        rin = 1.0 / (r * p)
        inv_r = rin * p  # 1 / r
        rr = rin * r  # 1 / ((r^2 + eta^2) (rho_i + rho_j))
        inv_r2e = rr * rsum  # 1 / (r^2 + eta^2)
        # kernel derivative df/dxi at q = r/h (eqs 3-5), zero beyond the support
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
        fr = wfac * dsh * inv_r  # grad = fr * x_ij
        f = mj * fr
        vxij = vxi - R[bj + 3]
        vyij = vyi - R[bj + 4]
        vzij = vzi - R[bj + 5]
        vdotx = vxij * dxx + vyij * dyy + vzij * dzz
        g = r2 * inv_r2e  # r^2 / (r^2 + eta^2)
        # continuity (eq 9) + density diffusion (fluid-fluid; R[_IRHO] = 0 for walls)
        psi = _psi(rhoj, rhoi, ghc * (gx * dxx + gy * dyy + gz * dzz))
        dr += f * (vdotx - ddi * psi * g * R[bj + _IRHO])
        # P_i/rho_i^2 + P_j/rho_j^2 + Pi_ij, Pi_ij for approaching pairs only
        vneg = min(vdotx, 0.0)
        a_ij = pri + R[bj + _PR2] - ah * (ci + R[bj + _C]) * vneg * rr
        # m_j B_ij (Morris viscosity)
        bm = two_mu_i * g * fr * R[bj + _VOL]
        v2 = vxij * vxij + vyij * vyij + vzij * vzij
        s = f * a_ij
        den += s * vdotx - bm * v2
        ax += bm * vxij - s * dxx
        ay += bm * vyij - s * dyy
        az += bm * vzij - s * dzz
    return ax, ay, az, dr, 0.5 * den


@njit(cache=True, error_model="numpy")
def _scan(X, Y, Z, lo, hi, ui, xi, yi, zi, s2, buf, m):
    """Append the j != ui in [lo, hi) with |x_i - x_j|^2 < s2 to buf[m:]; returns the count.

    Branch-free: blocks of 4 candidates give a 4-bit mask, whose set bits are appended
    through _LUT/_POP (4 unconditional stores). Reads up to 3 entries past hi (the arrays
    are padded) and writes up to 3 past the new count (buf has room).
    """
    for b in range((hi - lo + uint64(3)) // uint64(4)):
        j0 = lo + uint64(4) * b
        msk = uint64(0)
        for k in range(4):
            j = j0 + uint64(k)
            dx = xi - X[j]
            dy = yi - Y[j]
            dz = zi - Z[j]
            msk |= uint64(dx * dx + dy * dy + dz * dz < s2) << uint64(k)
        rem = hi - j0
        if rem < uint64(4):
            msk &= (uint64(1) << rem) - uint64(1)
        d = ui - j0  # wraps (huge) for ui < j0
        if d < uint64(4):
            msk &= ~(uint64(1) << d)
        b4 = msk * uint64(4)
        buf[m] = j0 + _LUT[b4]
        buf[m + uint64(1)] = j0 + _LUT[b4 + uint64(1)]
        buf[m + uint64(2)] = j0 + _LUT[b4 + uint64(2)]
        buf[m + uint64(3)] = j0 + _LUT[b4 + uint64(3)]
        m += _POP[msk]
    return m


@njit(cache=True, error_model="numpy")
def _scan_wall(X, Y, Z, FL, lo, hi, ui, xi, yi, zi, s2, buf, m):
    """As _scan, keeping fluid particles only (a wall particle skips wall-wall pairs)."""
    for b in range((hi - lo + uint64(3)) // uint64(4)):
        j0 = lo + uint64(4) * b
        msk = uint64(0)
        for k in range(4):
            j = j0 + uint64(k)
            dx = xi - X[j]
            dy = yi - Y[j]
            dz = zi - Z[j]
            msk |= uint64((dx * dx + dy * dy + dz * dz < s2) & FL[j]) << uint64(k)
        rem = hi - j0
        if rem < uint64(4):
            msk &= (uint64(1) << rem) - uint64(1)
        d = ui - j0
        if d < uint64(4):
            msk &= ~(uint64(1) << d)
        b4 = msk * uint64(4)
        buf[m] = j0 + _LUT[b4]
        buf[m + uint64(1)] = j0 + _LUT[b4 + uint64(1)]
        buf[m + uint64(2)] = j0 + _LUT[b4 + uint64(2)]
        buf[m + uint64(3)] = j0 + _LUT[b4 + uint64(3)]
        m += _POP[msk]
    return m


@njit(cache=True, parallel=True, error_model="numpy")
def compute_rates(
    xs,
    vs,
    ms,
    rhos,
    pr2s,
    cs,
    kinds,
    active,
    cell_start,
    origin,
    cell,
    counts,
    reach,
    kernel,
    h,
    support,
    wfac,
    mu,
    alpha,
    delta,
    gvec,
    rho0,
    c0,
    acc,
    drho,
    de,
):
    """Rates of every active particle, written at the same (sorted) index.

    Args:
        xs, vs: (N, dim) positions (m) and velocities (m/s), in cell order.
        ms, rhos: (N,) mass (kg), density (kg/m^3). pr2s: (N,) P/rho^2. cs: (N,) sound speed.
        kinds: (N,) int8, 0 = fluid, >0 = boundary. active: (N,) bool, compute rates for these.
        cell_start: (n_cells + 1,) from the counting sort. origin (3,), cell (m), counts (3,).
        reach: cells per support radius. kernel: kernel id. h: smoothing length (m).
        support: support radius (m). wfac: sigma_d / h^(dim+1).
        mu: dynamic viscosity Pa s. alpha: artificial viscosity. delta: density diffusion.
        gvec: (3,) gravity m/s^2. rho0, c0: reference density and sound speed.
        acc: (N, dim) out, m/s^2. drho: (N,) out, kg/m^3/s. de: (N,) out, J/kg/s.
    """
    n = xs.shape[0]
    dim = xs.shape[1]
    # packed copies: x/y/z for the search, one record per particle for the pair terms
    X = np.zeros(n + 4)  # padded for the blocks of 4 in _scan
    Y = np.zeros(n + 4)
    Z = np.zeros(n + 4)
    FL = np.zeros(n + 4, dtype=np.bool_)
    R = np.empty(_NR * n)
    for i in prange(n):
        b = _NR * i
        X[i] = xs[i, 0]
        Y[i] = xs[i, 1]
        if dim == 3:
            Z[i] = xs[i, 2]
        fl = kinds[i] == FLUID
        FL[i] = fl
        for d in range(3):
            R[b + _X + d] = xs[i, d] if d < dim else 0.0
            R[b + _VX + d] = vs[i, d] if d < dim else 0.0
        R[b + _M] = ms[i]
        R[b + _RHO] = rhos[i]
        R[b + _PR2] = pr2s[i]
        R[b + _C] = cs[i]
        R[b + _VOL] = ms[i] / rhos[i]
        R[b + _IRHO] = 1.0 / rhos[i] if fl else 0.0
    inv = 1.0 / cell
    s2 = support * support
    eta2 = 0.01 * h * h
    invh = 1.0 / h
    nz_reach = reach if dim == 3 else 0
    dd = 2.0 * delta * h * c0 if delta > 0.0 else 0.0
    ghc = rho0 / (c0 * c0)
    gx = gvec[0]
    gy = gvec[1]
    gz = gvec[2] if dim == 3 else 0.0
    two_mu = 2.0 * mu if mu > 0.0 else 0.0
    ah = alpha * h if alpha > 0.0 else 0.0
    eps = 1e-7 * cell  # margin for the rounding of the cell assignment
    nx = counts[0]
    ny = counts[1]
    nzc = counts[2]
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    for c in prange(_NCHUNK):
        buf = np.empty(n + 4, dtype=np.uint64)  # neighbour indices of one particle
        for i in range((n * c) // _NCHUNK, (n * (c + 1)) // _NCHUNK):
            if not active[i]:
                continue
            ui = uint64(i)
            xi = X[i]
            yi = Y[i]
            zi = Z[i]
            fluid_i = FL[i]
            fx = (xi - ox) * inv
            fy = (yi - oy) * inv
            fz = (zi - oz) * inv
            cx = min(max(int(fx), 0), nx - 1)
            cy = min(max(int(fy), 0), ny - 1)
            cz = 0
            if dim == 3:
                cz = min(max(int(fz), 0), nzc - 1)
            x0 = max(cx - reach, 0)
            x1 = min(cx + reach, nx - 1)
            m = uint64(0)
            for dz in range(-nz_reach, nz_reach + 1):
                z = cz + dz
                if z < 0 or z >= nzc:
                    continue
                # distance from x_i to the plane of cells z (0 for its own plane)
                tz = 0.0
                if dz > 0:
                    tz = max((z - fz) * cell - eps, 0.0)
                elif dz < 0:
                    tz = max((fz - z - 1) * cell - eps, 0.0)
                for dy in range(-reach, reach + 1):
                    y = cy + dy
                    if y < 0 or y >= ny:
                        continue
                    ty = 0.0
                    if dy > 0:
                        ty = max((y - fy) * cell - eps, 0.0)
                    elif dy < 0:
                        ty = max((fy - y - 1) * cell - eps, 0.0)
                    if ty * ty + tz * tz >= s2:  # the whole row is beyond the support
                        continue
                    base = nx * (y + ny * z)
                    lo = uint64(cell_start[base + x0])
                    hi = uint64(cell_start[base + x1 + 1])
                    if fluid_i:
                        m = _scan(X, Y, Z, lo, hi, ui, xi, yi, zi, s2, buf, m)
                    else:
                        m = _scan_wall(X, Y, Z, FL, lo, hi, ui, xi, yi, zi, s2, buf, m)
            bi = _NR * i
            ax, ay, az, dr, den = _pair_sums(
                R, buf, m, bi, kernel, invh, wfac, eta2, dd if fluid_i else 0.0, ghc,
                gx, gy, gz, two_mu / rhos[i], ah,
            )  # fmt: skip
            drho[i] = dr
            de[i] = den
            if fluid_i:
                acc[i, 0] = ax + gx
                acc[i, 1] = ay + gy
                if dim == 3:
                    acc[i, 2] = az + gz
            else:  # walls: fluid force per unit wall mass, no gravity (not integrated)
                acc[i, 0] = ax
                acc[i, 1] = ay
                if dim == 3:
                    acc[i, 2] = az
