"""Equations of state P(rho, e): Gruneisen (eqs 14, 15), Tait and linear.

The parameters travel to the Numba kernels as one float64 array ``par`` (see ``EOSParams``).

Reading of Table 1's E. Eqs 14-15 use E as internal energy *per unit reference volume*
(J/m^3 = Pa), as LS-DYNA's *EOS_GRUNEISEN E0 is; Table 1 prints E = 3.072e5 with the unit J/kg.
We take the number as the initial E0 per unit volume, 3.072e5 J/m^3, and carry on each
particle the specific internal energy e (J/kg) of eq 11, with E = rho0 * e (e0 = E0/rho0 =
307.2 J/kg). At rest (rho = rho0) the EOS then gives a background pressure
gamma0 * E0 = 0.11 * 3.072e5 = 33.8 kPa. A free surface cannot carry it: the initial state is
set hydrostatic by inverting the EOS (``invert``), so the surface particles start slightly
expanded (mu = rho/rho0 - 1 ~ -gamma0 E0 / (rho0 C^2)), and the pressure at depth d is
rho0 g d whatever E0 is. ``fsi run ... --set gruneisen_e0=0`` removes the background.
Were 3.072e5 read as J/kg (E0 = rho0 * 3.072e5 = 3.07e8 J/m^3), the background pressure would
be 33.8 MPa, which no open-surface water column can hold.

Which E eqs 14-15 take. LS-DYNA's Gruneisen EOS takes the current internal energy (the
default here: each particle's e, integrated by eq 11). The paper calls E "the initial
internal energy per unit volume"; ``EOSParams.fixed_energy`` = e0 holds E at rho0 e0 in the
pressure (eq 11 still integrates e, for the energy account). With a sound speed reduced to
about 10 times the flow speed (weakly compressible SPH), rho0 C^2 is ~3e5 Pa and the energy
term (gamma0 + a mu) rho0 e changes the pressure by 27-110 Pa per J/kg. In the A2 dam-break
column e fell from 307 to as low as -525 J/kg at some particles (README), which gave tens of
kPa of tension. What moves e: eq 11 shares each pair's pressure work equally, whatever the
particle's own pressure. At that run's 1.30 s checkpoint the share taken from the
neighbours' pressure, 1/2 sum_j m_j (P_j/rho_j^2 - P_i/rho_i^2) v_ij . grad W, spread over
-95 to +215 J/kg/s (5-95 %) at the low-e particles, against a median 5.6 J/kg/s of their own
pressure work (``benchmarks/inspect_checkpoint.py --energy-split``). The energy term's share
of dP/drho, a E0 / (rho0 C^2), is 3 at C = 17 m/s (the A1-A3 dam break) and 4e-4 at the real
C of water (1484 m/s): there, e barely moves P, as holding E fixed makes it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

EOS_NAMES = ("gruneisen", "tait", "linear")
GRUNEISEN, TAIT, LINEAR = 0, 1, 2

# indices into the parameter array
P_ID, P_RHO0, P_C, P_GAMMA, P_S1, P_S2, P_S3, P_G0, P_A, P_BG, P_EFIX, P_E0 = range(12)


@dataclass(frozen=True)
class EOSParams:
    """Equation-of-state parameters (SI units).

    Attributes:
        name: "gruneisen", "tait" or "linear".
        rho0: reference density rho0, kg/m^3.
        sound_speed: C, m/s (the intercept of the us-up curve for Gruneisen).
        tait_gamma: Tait exponent (7 for water).
        s1, s2, s3: Gruneisen slopes S1..S3 (Table 1: 1.979, 0, 0).
        gamma0: Gruneisen gamma0 (Table 1: 0.11).
        a: first-order volume correction to gamma0 (Table 1: 3).
        background: constant pressure added to the Tait and linear laws, Pa (default 0).
        fixed_energy: None: eqs 14-15 take each particle's specific internal energy e;
            a value e0 (J/kg): they take E = rho0 e0 whatever e is (see the module
            docstring). Gruneisen only.
    """

    name: str = "gruneisen"
    rho0: float = 1000.0
    sound_speed: float = 1484.0
    tait_gamma: float = 7.0
    s1: float = 1.979
    s2: float = 0.0
    s3: float = 0.0
    gamma0: float = 0.11
    a: float = 3.0
    background: float = 0.0
    fixed_energy: float | None = None

    def __post_init__(self):
        if self.name not in EOS_NAMES:
            raise ValueError(f"eos = {self.name!r} is not one of {', '.join(EOS_NAMES)}")
        if not self.rho0 > 0:
            raise ValueError(f"rho0 = {self.rho0} must be > 0 kg/m^3")
        if not self.sound_speed > 0:
            raise ValueError(f"sound_speed = {self.sound_speed} must be > 0 m/s")
        if not self.tait_gamma >= 1:
            raise ValueError(f"tait_gamma = {self.tait_gamma} must be >= 1")
        if self.fixed_energy is not None:
            if not np.isfinite(self.fixed_energy):
                raise ValueError(f"fixed_energy = {self.fixed_energy} must be finite J/kg or None")
            if self.name != "gruneisen":
                raise ValueError(
                    f"fixed_energy = {self.fixed_energy} applies to eos = 'gruneisen' only "
                    f"(eos = {self.name!r} has no energy term): allowed None"
                )

    def array(self) -> np.ndarray:
        return np.array(
            [
                EOS_NAMES.index(self.name),
                self.rho0,
                self.sound_speed,
                self.tait_gamma,
                self.s1,
                self.s2,
                self.s3,
                self.gamma0,
                self.a,
                self.background,
                0.0 if self.fixed_energy is None else 1.0,
                0.0 if self.fixed_energy is None else self.fixed_energy,
            ],
            dtype=np.float64,
        )


@njit(cache=True)
def pressure_one(rho, e, par):
    """Pressure in Pa of one particle of density rho (kg/m^3) and specific energy e (J/kg)."""
    kind = int(par[P_ID])
    rho0 = par[P_RHO0]
    c = par[P_C]
    if kind == LINEAR:
        return c * c * (rho - rho0) + par[P_BG]
    if kind == TAIT:
        g = par[P_GAMMA]
        b = rho0 * c * c / g
        return b * ((rho / rho0) ** g - 1.0) + par[P_BG]
    # Gruneisen; mu = rho/rho0 - 1, E = rho0 * e (energy per unit reference volume)
    if par[P_EFIX] > 0.0:
        e = par[P_E0]
    mu = rho / rho0 - 1.0
    big_e = rho0 * e
    g0 = par[P_G0]
    a = par[P_A]
    if mu > 0.0:  # compression, eq 14
        num = rho0 * c * c * mu * (1.0 + (1.0 - 0.5 * g0) * mu - 0.5 * a * mu * mu)
        den = 1.0 - (par[P_S1] - 1.0) * mu - par[P_S2] * mu * mu / (mu + 1.0)
        den -= par[P_S3] * mu * mu * mu / ((mu + 1.0) * (mu + 1.0))
        return num / (den * den) + (g0 + a * mu) * big_e
    # expansion, eq 15
    return rho0 * c * c * mu + (g0 + a * mu) * big_e


@njit(cache=True)
def sound_speed_one(rho, e, par):
    """Sound speed sqrt(dP/drho) in m/s, floored at 0.1 C (strong expansion)."""
    kind = int(par[P_ID])
    rho0 = par[P_RHO0]
    c = par[P_C]
    if kind == LINEAR:
        return c
    if kind == TAIT:
        r = rho / rho0
        if r < 1e-3:
            r = 1e-3
        return c * r ** (0.5 * (par[P_GAMMA] - 1.0))
    d = 1e-6 * rho0
    dpdr = (pressure_one(rho + d, e, par) - pressure_one(rho - d, e, par)) / (2.0 * d)
    cmin2 = 0.01 * c * c
    if dpdr < cmin2:
        dpdr = cmin2
    return np.sqrt(dpdr)


@njit(cache=True, inline="always")
def _gruneisen(rho, e, rho0, k, bb, ha, s1m, s2, s3, g0, a):
    """Eqs 14-15 exactly as pressure_one evaluates them (the same operations in the same
    order, so the same bits), with both branches formed and one selected: no branch, so
    that the loop over particles vectorises. k = rho0 C^2, bb = 1 - gamma0/2, ha = a/2,
    s1m = S1 - 1."""
    mu = rho / rho0 - 1.0
    big_e = rho0 * e
    gam_e = (g0 + a * mu) * big_e
    m1 = mu + 1.0
    num = k * mu * (1.0 + bb * mu - ha * mu * mu)
    den = 1.0 - s1m * mu - s2 * mu * mu / m1
    den -= s3 * mu * mu * mu / (m1 * m1)
    comp = num / (den * den) + gam_e
    expa = k * mu + gam_e
    return comp if mu > 0.0 else expa


@njit(cache=True, parallel=True)
def _pressure_and_sound_speed_gruneisen(rho, e, par, p_out, c_out):
    """:func:`pressure_and_sound_speed` for Gruneisen: a loop without branches
    (``_gruneisen``: 3 evaluations of eqs 14-15 a particle for the pressure and the central
    difference of the sound speed, the same bits as ``pressure_one`` / ``sound_speed_one``,
    about 3x faster)."""
    rho0 = par[P_RHO0]
    c = par[P_C]
    k = rho0 * c * c
    bb = 1.0 - 0.5 * par[P_G0]
    ha = 0.5 * par[P_A]
    s1m = par[P_S1] - 1.0
    s2 = par[P_S2]
    s3 = par[P_S3]
    g0 = par[P_G0]
    a = par[P_A]
    d = 1e-6 * rho0
    two_d = 2.0 * d
    cmin2 = 0.01 * c * c
    fix = par[P_EFIX] > 0.0
    e0 = par[P_E0]
    for i in prange(rho.shape[0]):
        r = rho[i]
        ei = e0 if fix else e[i]
        p_out[i] = _gruneisen(r, ei, rho0, k, bb, ha, s1m, s2, s3, g0, a)
        hi = _gruneisen(r + d, ei, rho0, k, bb, ha, s1m, s2, s3, g0, a)
        lo = _gruneisen(r - d, ei, rho0, k, bb, ha, s1m, s2, s3, g0, a)
        dpdr = (hi - lo) / two_d
        c_out[i] = np.sqrt(max(dpdr, cmin2))


@njit(cache=True, parallel=True)
def _pressure_and_sound_speed_other(rho, e, par, p_out, c_out):
    """:func:`pressure_and_sound_speed` for Tait and linear, through the per-particle
    functions."""
    for i in prange(rho.shape[0]):
        p_out[i] = pressure_one(rho[i], e[i], par)
        c_out[i] = sound_speed_one(rho[i], e[i], par)


def eos_kernel(law: int | str):
    """The Numba kernel of :func:`pressure_and_sound_speed` for the law ``law`` (an id of
    ``EOS_NAMES`` or its name): each law's loop compiles on its own, on first use."""
    if isinstance(law, str):
        if law not in EOS_NAMES:
            raise ValueError(f"eos = {law!r} is not one of {', '.join(EOS_NAMES)}")
        law = EOS_NAMES.index(law)
    return (
        _pressure_and_sound_speed_gruneisen if law == GRUNEISEN else _pressure_and_sound_speed_other
    )


def pressure_and_sound_speed(rho, e, par, p_out, c_out) -> None:
    """Fill p_out (N,) in Pa and c_out (N,) in m/s from rho (N,) and e (N,), float64, with
    the law and the parameters of the array ``par`` (``EOSParams.array()``)."""
    eos_kernel(int(par[P_ID]))(rho, e, par, p_out, c_out)


def pressure(rho, e, params: EOSParams) -> np.ndarray:
    """Vectorised P(rho, e) in Pa for arrays rho (kg/m^3) and e (J/kg)."""
    rho = np.ascontiguousarray(np.broadcast_to(rho, np.shape(rho)), dtype=np.float64).ravel()
    e = np.ascontiguousarray(np.broadcast_to(e, rho.shape), dtype=np.float64)
    p = np.empty_like(rho)
    c = np.empty_like(rho)
    pressure_and_sound_speed(rho, e, params.array(), p, c)
    return p


def sound_speed(rho, e, params: EOSParams) -> np.ndarray:
    rho = np.ascontiguousarray(rho, dtype=np.float64).ravel()
    e = np.ascontiguousarray(np.broadcast_to(e, rho.shape), dtype=np.float64)
    p = np.empty_like(rho)
    c = np.empty_like(rho)
    pressure_and_sound_speed(rho, e, params.array(), p, c)
    return c


@njit(cache=True)
def _invert(p_target, e, par, out):
    rho0 = par[P_RHO0]
    for i in range(p_target.shape[0]):
        r = rho0
        for _ in range(100):
            f = pressure_one(r, e[i], par) - p_target[i]
            cs = sound_speed_one(r, e[i], par)
            dr = f / (cs * cs)
            r -= dr
            if r < 0.05 * rho0:
                r = 0.05 * rho0
            if abs(dr) < 1e-13 * rho0:
                break
        out[i] = r


def invert(p_target, e, params: EOSParams) -> np.ndarray:
    """Density rho (kg/m^3) with P(rho, e) = p_target (Pa), by Newton iteration."""
    p_target = np.ascontiguousarray(p_target, dtype=np.float64).ravel()
    e = np.ascontiguousarray(np.broadcast_to(e, p_target.shape), dtype=np.float64)
    out = np.empty_like(p_target)
    _invert(p_target, e, params.array(), out)
    return out
