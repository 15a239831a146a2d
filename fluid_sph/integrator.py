"""Leap-frog time stepping (eqs 16-20) and the always-on guards, as Numba kernels.

One step k -> k+1 with velocities at half steps (v^{k-1/2} stored) and density, energy and
positions at whole steps:

    v~        = v^{k-1/2} + dt_{k-1/2} a^{k-1}             (forward estimate of v^{k+1/2})
    a^k, drho^k, de^k = rates(x^k, v~, rho^k, e^k)
    v^{k+1/2} = v^{k-1/2} + (dt_{k-1/2} + dt_{k+1/2})/2 a^k   (eqs 16-17; dt_{-1/2} = 0)
    rho^{k+1} = rho^k + dt_{k+1/2} drho^k                     (eq 18)
    e^{k+1}   = e^k + dt_{k+1/2} de^k                         (eq 19)
    x^{k+1}   = x^k + dt_{k+1/2} v^{k+1/2}                    (eq 20)

Eq 20 prints v^k; we use the half-step velocity v^{k+1/2} of the central-difference scheme
(with the averaged v^k the position update would lose its dt^2 a/2 term and be first
order). The variable-step form of eq 17 uses the mean of the neighbouring steps.

Which velocity the rates see matters for stability. With v^k (the average of eq 17's
neighbours, predicted as v^{k-1/2} + dt/2 a^{k-1}) the dam break needs beta <~ 0.5 with the
acoustic candidate 0.25 h / (c + |v|); with v^{k-1/2} it is unstable even at beta = 0.7.
With v~, the estimate of v^{k+1/2}, the density update of eq 18 pairs with the velocity that
moves the particles over the step (the symplectic ordering of the wave equation's leap-frog)
and beta = 1 runs stably. The price is a first-order energy mismatch of about
dt^2/2 sum m |a|^2 per step, which the solver accumulates as ``energy_error_estimate``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

FLUID = 0
MOVING_WALL = 2
#: chunks of the leap-frog pass (its sums are those of the chunks, in order)
_LF_CHUNKS = 64


@njit(cache=True, parallel=True)
def predict_velocity(v, acc, kind, dt_prev, out):
    """out = v^{k-1/2} + dt_{k-1/2} a^{k-1} for fluid particles, v for walls."""
    n, dim = v.shape
    for i in prange(n):
        if kind[i] == FLUID:
            for d in range(dim):
                out[i, d] = v[i, d] + dt_prev * acc[i, d]
        else:
            for d in range(dim):
                out[i, d] = v[i, d]


@njit(cache=True)
def _leapfrog_range(i0, i1, x, v, rho, e, m, acc, drho, de, kind, kick, dt, wall_v, gvec,
                    rho_lo, rho_hi, lo, hi):  # fmt: skip
    """:func:`leapfrog` for the particles [i0, i1); returns their (kinetic, potential,
    internal, wall power, sum m|a|^2, suspects, max |v^{k+1/2}|^2 of the fluid)."""
    dim = x.shape[1]
    vmax2 = 0.0
    ke = 0.0
    pe = 0.0
    ue = 0.0
    pw = 0.0
    ma2 = 0.0
    suspects = 0
    for i in range(i0, i1):
        ue += m[i] * e[i]
        r = rho[i] + dt * drho[i]
        rho[i] = r
        e[i] += dt * de[i]
        k = kind[i]
        # not (inside): NaN compares false, so a NaN density is a suspect too
        bad = not (r >= rho_lo and r <= rho_hi)
        if k == FLUID:
            v2 = 0.0
            gx = 0.0
            a2 = 0.0
            vn2 = 0.0
            for d in range(dim):
                a2 += acc[i, d] * acc[i, d]
                vold = v[i, d]
                vnew = vold + kick * acc[i, d]
                vk = 0.5 * (vold + vnew)
                v2 += vk * vk
                gx += gvec[d] * x[i, d]
                v[i, d] = vnew
                vn2 += vnew * vnew
                xn = x[i, d] + dt * vnew
                x[i, d] = xn
                if not (xn >= lo[d] and xn <= hi[d] and np.isfinite(vnew)):
                    bad = True
            ke += 0.5 * m[i] * v2
            pe -= m[i] * gx
            ma2 += m[i] * a2
            # not (<=): a NaN speed is the largest
            if not (vn2 <= vmax2):
                vmax2 = vn2
        else:
            if k == MOVING_WALL:
                p = 0.0
                for d in range(dim):
                    v[i, d] = wall_v[d]
                    p -= m[i] * acc[i, d] * wall_v[d]
                    x[i, d] += dt * wall_v[d]
                pw += p
            for d in range(dim):
                if not (np.isfinite(x[i, d]) and np.isfinite(v[i, d])):
                    bad = True
        if bad:
            suspects += 1
    return ke, pe, ue, pw, ma2, suspects, vmax2


@njit(cache=True, parallel=True)
def leapfrog(x, v, rho, e, m, acc, drho, de, kind, dt_prev, dt, wall_v, gvec, rho_lo, rho_hi,
             lo, hi):  # fmt: skip
    """Advance one step in place; returns (kinetic, potential, internal, wall power,
    sum m|a|^2, suspects, vmax).

    The energies are those of level k: kinetic from v^k = (v^{k-1/2} + v^{k+1/2})/2,
    potential -m g.x^k of the fluid, internal sum m e^k of every particle. The wall power
    is the work rate of moving walls on the fluid, -sum m_j a_j . v_j over moving walls.

    Args:
        x, v: (N, dim) positions and half-step velocities, updated in place.
        rho, e: (N,) updated in place. m: (N,). acc, drho, de: rates at level k.
        kind: (N,) int8. dt_prev, dt: dt_{k-1/2}, dt_{k+1/2} in s.
        wall_v: (dim,) velocity of moving walls, m/s. gvec: (3,) gravity, m/s^2.
        rho_lo, rho_hi, lo, hi: the guards' density interval (kg/m^3) and domain box (dim,)
            (m): ``suspects`` counts the particles that may break a guard after the step
            (:func:`check` names the first; 0 means none does), so that the serial check
            runs only when one might (the pass over the particles is this one).

    vmax is the largest fluid speed |v^{k+1/2}| (m/s), the one that moved the fluid over
    the step (eq 20): dt vmax bounds every fluid particle's move (``fluid_sph.drywalls``).
    """
    n = x.shape[0]
    kick = 0.5 * (dt_prev + dt)
    # chunks of a fixed count, each summed by a function of its own: the sums do not
    # depend on the threads, and the parallel loop compiles in a fraction of the time of
    # one with six reductions
    nc = min(_LF_CHUNKS, max(n, 1))
    part = np.empty((nc, 6))
    bad = np.empty(nc, dtype=np.int64)
    for c in prange(nc):
        s0, s1, s2, s3, s4, s5, s6 = _leapfrog_range(
            (n * c) // nc, (n * (c + 1)) // nc, x, v, rho, e, m, acc, drho, de, kind, kick,
            dt, wall_v, gvec, rho_lo, rho_hi, lo, hi,
        )  # fmt: skip
        part[c, 0] = s0
        part[c, 1] = s1
        part[c, 2] = s2
        part[c, 3] = s3
        part[c, 4] = s4
        part[c, 5] = s6
        bad[c] = s5
    ke = 0.0
    pe = 0.0
    ue = 0.0
    pw = 0.0
    ma2 = 0.0
    vmax2 = 0.0
    suspects = 0
    for c in range(nc):
        ke += part[c, 0]
        pe += part[c, 1]
        ue += part[c, 2]
        pw += part[c, 3]
        ma2 += part[c, 4]
        suspects += bad[c]
        if not (part[c, 5] <= vmax2):
            vmax2 = part[c, 5]
    return ke, pe, ue, pw, ma2, suspects, np.sqrt(vmax2)


@njit(cache=True)
def check(x, v, rho, kind, rho_lo, rho_hi, lo, hi):
    """First particle that breaks a guard: returns (index, code); code 0 = none.

    Codes: 1 non-finite position/velocity/density, 2 density out of [rho_lo, rho_hi],
    3 position outside the domain box [lo, hi].
    """
    n, dim = x.shape
    for i in range(n):
        r = rho[i]
        if not np.isfinite(r):
            return i, 1
        for d in range(dim):
            if not (np.isfinite(x[i, d]) and np.isfinite(v[i, d])):
                return i, 1
        if r < rho_lo or r > rho_hi:
            return i, 2
        if kind[i] == FLUID:
            for d in range(dim):
                if x[i, d] < lo[d] or x[i, d] > hi[d]:
                    return i, 3
    return -1, 0


@njit(cache=True, parallel=True)
def step_limits(v, acc, c, kind):
    """max over fluid particles of (c + |v|) in m/s and of |a| in m/s^2."""
    n, dim = v.shape
    cmax = 0.0
    amax = 0.0
    for i in prange(n):
        if kind[i] != FLUID:
            continue
        v2 = 0.0
        a2 = 0.0
        for d in range(dim):
            v2 += v[i, d] * v[i, d]
            a2 += acc[i, d] * acc[i, d]
        cmax = max(cmax, c[i] + np.sqrt(v2))
        amax = max(amax, np.sqrt(a2))
    return cmax, amax
