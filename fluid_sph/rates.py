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
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .kernels import dshape

FLUID = 0


@njit(cache=True, parallel=True)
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
    inv = 1.0 / cell
    s2 = support * support
    eta2 = 0.01 * h * h
    nz_reach = reach if dim == 3 else 0
    dd = 2.0 * delta * h * c0
    ghc = rho0 / (c0 * c0)
    gx = gvec[0]
    gy = gvec[1]
    gz = gvec[2]
    two_mu = 2.0 * mu
    for i in prange(n):
        if not active[i]:
            continue
        xi = xs[i, 0]
        yi = xs[i, 1]
        zi = 0.0
        vxi = vs[i, 0]
        vyi = vs[i, 1]
        vzi = 0.0
        if dim == 3:
            zi = xs[i, 2]
            vzi = vs[i, 2]
        rhoi = rhos[i]
        pri = pr2s[i]
        ci = cs[i]
        fluid_i = kinds[i] == FLUID
        cx = min(max(int((xi - origin[0]) * inv), 0), counts[0] - 1)
        cy = min(max(int((yi - origin[1]) * inv), 0), counts[1] - 1)
        cz = 0
        if dim == 3:
            cz = min(max(int((zi - origin[2]) * inv), 0), counts[2] - 1)
        x0 = max(cx - reach, 0)
        x1 = min(cx + reach, counts[0] - 1)
        ax = 0.0
        ay = 0.0
        az = 0.0
        dr = 0.0
        den = 0.0
        for dz in range(-nz_reach, nz_reach + 1):
            z = cz + dz
            if z < 0 or z >= counts[2]:
                continue
            for dy in range(-reach, reach + 1):
                y = cy + dy
                if y < 0 or y >= counts[1]:
                    continue
                base = counts[0] * (y + counts[1] * z)
                for j in range(cell_start[base + x0], cell_start[base + x1 + 1]):
                    dxx = xi - xs[j, 0]
                    dyy = yi - xs[j, 1]
                    dzz = 0.0
                    if dim == 3:
                        dzz = zi - xs[j, 2]
                    r2 = dxx * dxx + dyy * dyy + dzz * dzz
                    if r2 >= s2 or j == i:
                        continue
                    fluid_j = kinds[j] == FLUID
                    if not (fluid_i or fluid_j):
                        continue
                    r = np.sqrt(r2)
                    fr = wfac * dshape(kernel, r / h) / r  # grad = fr * x_ij
                    mj = ms[j]
                    vxij = vxi - vs[j, 0]
                    vyij = vyi - vs[j, 1]
                    vzij = 0.0
                    if dim == 3:
                        vzij = vzi - vs[j, 2]
                    vdotx = vxij * dxx + vyij * dyy + vzij * dzz
                    vdotg = fr * vdotx
                    # continuity, eq 9
                    dr += mj * vdotg
                    rhoj = rhos[j]
                    xdotg = fr * r2  # x_ij . grad (<= 0)
                    if delta > 0.0 and fluid_i and fluid_j:
                        # density diffusion with hydrostatic correction (Fourtakas 2019)
                        gdotxji = -(gx * dxx + gy * dyy + gz * dzz)
                        psi = rhoj - rhoi - ghc * gdotxji
                        dr += dd * psi * (-xdotg) / (r2 + eta2) * mj / rhoj
                    a_ij = pri + pr2s[j]
                    if alpha > 0.0 and vdotx < 0.0:
                        muij = h * vdotx / (r2 + eta2)
                        a_ij -= alpha * 0.5 * (ci + cs[j]) * muij / (0.5 * (rhoi + rhoj))
                    b_ij = 0.0
                    if mu > 0.0:
                        b_ij = two_mu * xdotg / (rhoi * rhoj * (r2 + eta2))
                    # energy, eq 11 (+ viscous dissipation)
                    v2 = vxij * vxij + vyij * vyij + vzij * vzij
                    den += 0.5 * mj * (a_ij * vdotg - b_ij * v2)
                    # momentum, eq 10 (on a wall particle: the force of the fluid on it)
                    s = mj * a_ij * fr
                    bv = mj * b_ij
                    ax += -s * dxx + bv * vxij
                    ay += -s * dyy + bv * vyij
                    az += -s * dzz + bv * vzij
        drho[i] = dr
        de[i] = den
        if not fluid_i:  # walls: fluid force per unit wall mass, no gravity (not integrated)
            gx0, gy0, gz0 = 0.0, 0.0, 0.0
        else:
            gx0, gy0, gz0 = gx, gy, gz
        acc[i, 0] = ax + gx0
        acc[i, 1] = ay + gy0
        if dim == 3:
            acc[i, 2] = az + gz0
