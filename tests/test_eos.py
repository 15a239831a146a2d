"""Tests of fluid_sph.eos: Gruneisen (eqs 14, 15), Tait and linear laws, inversion, sound speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fluid_sph.eos import EOS_NAMES, EOSParams, invert, pressure, sound_speed

RHO0 = 1000.0
C = 1484.0
E0 = 3.072e5  # Table 1's E, read as energy per unit reference volume, J/m^3
e0 = E0 / RHO0  # specific internal energy, J/kg

GRU = EOSParams()  # Table 1: S1 = 1.979, S2 = S3 = 0, gamma0 = 0.11, a = 3
GRU_S = EOSParams(s2=0.3, s3=-0.2)  # exercises the S2, S3 terms of eq 14
TAIT = EOSParams(name="tait", background=1234.0)
LINEAR = EOSParams(name="linear", background=-50.0)


def p1(rho, e, params):
    return float(pressure(np.array([rho]), np.array([e]), params)[0])


def hugoniot(eta, p: EOSParams):
    """Shock state (rho, P, E_H) of compression eta = 1 - rho0/rho, from first principles.

    The Rankine-Hugoniot jump conditions across a steady shock of speed U_s into water at
    rest (rho0, P = 0, E = 0), particle speed u_p behind it:

        mass      rho0 U_s = rho (U_s - u_p)      =>  u_p = eta U_s
        momentum  P = rho0 U_s u_p
        energy    E_H = rho0 (e_H - e0) = P eta / 2   (per unit reference volume)

    with the shock fit U_s = C + S1 u_p + S2 u_p^2 / U_s + S3 u_p^3 / U_s^2 (LS-DYNA's), i.e.
    U_s = C / (1 - S1 eta - S2 eta^2 - S3 eta^3). Eq 14 is the Mie-Gruneisen law referenced to
    this Hugoniot, P = P_H + (gamma0 + a mu) (E - E_H), so on the Hugoniot (E = E_H) it must
    give P_H whatever gamma0 and a are.
    """
    q = 1.0 - p.s1 * eta - p.s2 * eta**2 - p.s3 * eta**3
    us = p.sound_speed / q
    up = eta * us
    rho = p.rho0 / (1.0 - eta)
    ph = p.rho0 * us * up
    return rho, ph, 0.5 * ph * eta


def hugoniot_slopes(eta, p: EOSParams):
    """dP_H/deta and dE_H/deta by hand from P_H = rho0 C^2 eta / q^2, E_H = P_H eta / 2."""
    c2 = p.rho0 * p.sound_speed**2
    q = 1.0 - p.s1 * eta - p.s2 * eta**2 - p.s3 * eta**3
    dq = -(p.s1 + 2 * p.s2 * eta + 3 * p.s3 * eta**2)
    dph = c2 * (q - 2 * eta * dq) / q**3
    deh = c2 * (eta * q - eta**2 * dq) / q**3
    return dph, deh


def gruneisen_expansion(mu, e, p: EOSParams):
    """Eq 15 written out by hand."""
    return p.rho0 * p.sound_speed**2 * mu + (p.gamma0 + p.a * mu) * p.rho0 * e


def test_defaults_are_table_1():
    assert (GRU.name, GRU.rho0, GRU.sound_speed) == ("gruneisen", 1000.0, 1484.0)
    assert (GRU.s1, GRU.s2, GRU.s3, GRU.gamma0, GRU.a) == (1.979, 0.0, 0.0, 0.11, 3.0)


GRU_H = EOSParams(gamma0=0.0, a=0.0)  # eq 14 is then the Hugoniot itself for any E


@pytest.mark.parametrize("params", [GRU, GRU_S, GRU_H])
@pytest.mark.parametrize("eta", [1e-5, 1e-4, 1e-3, 0.01, 0.05, 0.1, 0.15])
def test_gruneisen_compression_on_the_shock_hugoniot(params, eta):
    """On the Hugoniot (E = E_H), eq 14 gives the jump-condition pressure rho0 U_s u_p.

    The reference comes from the Rankine-Hugoniot conditions and the U_s-u_p fit alone (see
    ``hugoniot``), not from eq 14. Tolerance 1e-10: rho/rho0 - 1 is formed in floating point
    from rho = rho0 / (1 - eta), a relative error ~1e-16 / eta <= 1e-11 on mu.
    """
    rho, ph, eh = hugoniot(eta, params)
    assert p1(rho, eh / params.rho0, params) == pytest.approx(ph, rel=1e-10)


@pytest.mark.parametrize("params", [GRU, GRU_S])
@pytest.mark.parametrize("eta", [1e-3, 0.05, 0.15])
@pytest.mark.parametrize("e", [0.0, e0, 5 * e0, -e0])
def test_gruneisen_compression_off_hugoniot_mie_gruneisen(params, eta, e):
    """Off the Hugoniot, P - P_H = Gamma rho (e - e_H) with Gamma rho = (gamma0 + a mu) rho0.

    mu = eta / (1 - eta) by hand. Tolerance 1e-9 relative to P_H (rounding of mu, as above).
    """
    rho, ph, eh = hugoniot(eta, params)
    mu = eta / (1.0 - eta)
    expect = ph + (params.gamma0 + params.a * mu) * (params.rho0 * e - eh)
    assert p1(rho, e, params) == pytest.approx(expect, rel=1e-9, abs=1e-9 * ph)


@pytest.mark.parametrize("params", [GRU, GRU_S])
@pytest.mark.parametrize("mu", [1e-4, 3e-4, 1e-3])
@pytest.mark.parametrize("e", [0.0, e0])
def test_gruneisen_small_compression_series(params, mu, e):
    """Taylor series of eq 14 about mu = 0, worked by hand:

    N = rho0 C^2 (mu + (1 - gamma0/2) mu^2 - (a/2) mu^3), D = 1 - (S1 - 1) mu - S2 mu^2 + O(mu^3)
    (the S2 term is S2 mu^2 / (1 + mu), the S3 term O(mu^3)), so
    1 / D^2 = 1 + 2 (S1 - 1) mu + O(mu^2) and

        P = gamma0 E + (rho0 C^2 + a E) mu + rho0 C^2 (1 - gamma0/2 + 2 (S1 - 1)) mu^2 + O(mu^3).

    The linear part is the acoustic limit P ~ rho0 C^2 mu. The mu^2 coefficient is checked to
    a relative 3 mu: the next coefficient over this one is
    (3 (S1-1)^2 + 2 (S1-1)(1-gamma0/2) - a/2 + 2 S2) / (1 - gamma0/2 + 2 (S1-1)) ~ 1.3 for
    these parameters.
    """
    rho = RHO0 * (1 + mu)
    mu = rho / RHO0 - 1.0
    big_e = RHO0 * e
    lin = params.gamma0 * big_e + (RHO0 * C**2 + params.a * big_e) * mu
    quad = RHO0 * C**2 * (1 - params.gamma0 / 2 + 2 * (params.s1 - 1))
    got = (p1(rho, e, params) - lin) / mu**2
    assert got == pytest.approx(quad, rel=3 * mu)


@pytest.mark.parametrize("params", [GRU, GRU_S])
@pytest.mark.parametrize("mu", [-1e-6, -1e-3, -0.01, -0.05, -0.2])
@pytest.mark.parametrize("e", [0.0, e0])
def test_gruneisen_expansion_eq15(params, mu, e):
    rho = RHO0 * (1 + mu)
    mu = rho / RHO0 - 1.0
    assert p1(rho, e, params) == pytest.approx(gruneisen_expansion(mu, e, params), rel=1e-10)


def test_gruneisen_background_pressure_at_rest():
    # P(rho0, e0) = gamma0 E0 = gamma0 rho0 e0: 0.11 * 3.072e5 = 33.8 kPa (Table 1 reading)
    p = p1(RHO0, e0, GRU)
    assert p == pytest.approx(GRU.gamma0 * RHO0 * e0, rel=1e-14)
    assert p == pytest.approx(33_792.0, rel=1e-12)
    assert round(p / 1e3, 1) == 33.8
    assert p1(RHO0, 0.0, GRU) == 0.0


@pytest.mark.parametrize("params", [GRU, GRU_S])
@pytest.mark.parametrize("e", [0.0, e0])
def test_gruneisen_continuous_value_and_slope_at_rho0(params, e):
    # both branches meet at mu = 0 with P = gamma0 E and dP/dmu = rho0 C^2 + a E:
    # eq 14: d/dmu [rho0 C^2 mu (1 + ...)/(1 - ...)^2] at 0 is rho0 C^2, (a mu E)' = a E;
    # eq 15: rho0 C^2 + a E
    big_e = RHO0 * e
    p0 = params.gamma0 * big_e
    slope = RHO0 * C**2 + params.a * big_e  # dP/dmu
    for mu in (1e-9, -1e-9):
        assert p1(RHO0 * (1 + mu), e, params) == pytest.approx(p0 + slope * mu, abs=1e-3)
    eps = 1e-7
    right = (p1(RHO0 * (1 + eps), e, params) - p1(RHO0, e, params)) / eps
    left = (p1(RHO0, e, params) - p1(RHO0 * (1 - eps), e, params)) / eps
    assert right == pytest.approx(slope, rel=1e-5)
    assert left == pytest.approx(slope, rel=1e-5)
    assert right == pytest.approx(left, rel=1e-5)
    # and so the sound speed at rest is sqrt((rho0 C^2 + a E)/rho0) >= C; the EOS takes
    # dP/drho by a central difference of +-1e-6 rho0, which straddles the jump of d2P/dmu2
    # at rho0 (eq 14's curvature vs eq 15's none): ~7e-7 relative
    c_rest = float(sound_speed(np.array([RHO0]), np.array([e]), params)[0])
    assert c_rest == pytest.approx(math.sqrt(slope / RHO0), rel=2e-6)


@pytest.mark.parametrize("rho", [900.0, 1000.0, 1010.0, 1100.0])
def test_tait(rho):
    b = RHO0 * C**2 / 7.0
    expect = b * ((rho / RHO0) ** 7 - 1) + 1234.0
    assert p1(rho, 123.0, TAIT) == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("rho", [900.0, 1000.0, 1010.0, 1100.0])
def test_linear(rho):
    assert p1(rho, 99.0, LINEAR) == pytest.approx(C**2 * (rho - RHO0) - 50.0, rel=1e-12)


@pytest.mark.parametrize(
    "params", [GRU, GRU_S, TAIT, LINEAR, EOSParams(name="tait", tait_gamma=1.0)]
)
@pytest.mark.parametrize("e", [0.0, e0])
def test_invert_round_trip(params, e):
    p_target = np.array([0.0, 50.0, 1e3, 33.8e3, 1e5, 1e6, 1e7, -2e4])
    rho = invert(p_target, e, params)
    assert np.all(rho > 0.5 * RHO0)
    back = pressure(rho, np.full(rho.shape, e), params)
    np.testing.assert_allclose(back, p_target, rtol=1e-10, atol=1e-6)


def test_invert_hydrostatic_column_starts_expanded_at_the_surface():
    # the free surface (P = 0) of a Gruneisen column with E0 > 0 sits at rho < rho0
    rho = invert(np.array([0.0]), e0, GRU)[0]
    mu = rho / RHO0 - 1
    assert mu < 0
    assert mu == pytest.approx(-GRU.gamma0 * E0 / (RHO0 * C**2 + GRU.a * E0), rel=1e-9)


def analytic_sound_speed_sq(rho, e, p: EOSParams) -> float:
    """dP/drho at fixed e, differentiated by hand (no finite difference).

    Gruneisen, compression: P = P_H(eta) + (gamma0 + a mu)(rho0 e - E_H(eta)) (see
    ``hugoniot``), with d eta / d rho = rho0 / rho^2 and d mu / d rho = 1 / rho0:
    dP/drho = (P_H' - (gamma0 + a mu) E_H') rho0 / rho^2 + a (rho0 e - E_H) / rho0.
    Gruneisen, expansion (eq 15, linear in mu): C^2 + a e. Tait: C^2 (rho/rho0)^(gamma - 1).
    Linear: C^2.
    """
    if p.name == "linear":
        return p.sound_speed**2
    if p.name == "tait":
        return p.sound_speed**2 * (rho / p.rho0) ** (p.tait_gamma - 1)
    if rho <= p.rho0:
        return p.sound_speed**2 + p.a * e
    eta = 1.0 - p.rho0 / rho
    mu = rho / p.rho0 - 1.0
    _, _, eh = hugoniot(eta, p)
    dph, deh = hugoniot_slopes(eta, p)
    gam = p.gamma0 + p.a * mu
    return (dph - gam * deh) * p.rho0 / rho**2 + p.a * (p.rho0 * e - eh) / p.rho0


@pytest.mark.parametrize("params", [GRU, GRU_S, TAIT, LINEAR])
@pytest.mark.parametrize("rho", [950.0, 999.0, 1000.5, 1020.0, 1150.0])
@pytest.mark.parametrize("e", [0.0, e0])
def test_sound_speed_is_sqrt_dp_drho(params, rho, e):
    """c = sqrt(dP/drho) against the analytic derivative.

    Tolerance 1e-7: the EOS differentiates by a central difference of +-1e-6 rho0, whose
    truncation error is ~(1e-6)^2 relative and whose rounding error eps P / (d dP/drho) is
    below 1e-10 at these densities.
    """
    c = float(sound_speed(np.array([rho]), np.array([e]), params)[0])
    assert c == pytest.approx(math.sqrt(analytic_sound_speed_sq(rho, e, params)), rel=1e-7)


def test_sound_speed_floor_in_strong_expansion():
    # dP/drho of eq 15 is C^2 + a e; with a very negative energy it drops below (0.1 C)^2
    c = sound_speed(np.array([900.0]), np.array([-(C**2) / 3.0]), GRU)
    assert c[0] == pytest.approx(0.1 * C)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"name": "stiffened-gas"}, r"eos = 'stiffened-gas' is not one of gruneisen, tait, linear"),
        ({"rho0": 0.0}, r"rho0 = 0.0 must be > 0 kg/m\^3"),
        ({"rho0": -1000.0}, r"rho0 = -1000.0 must be > 0"),
        ({"rho0": float("nan")}, r"rho0 = nan must be > 0"),
        ({"sound_speed": 0.0}, r"sound_speed = 0.0 must be > 0 m/s"),
        ({"sound_speed": -5.0}, r"sound_speed = -5.0 must be > 0"),
        ({"name": "tait", "tait_gamma": 0.5}, r"tait_gamma = 0.5 must be >= 1"),
        ({"fixed_energy": float("inf")}, r"fixed_energy = inf must be finite J/kg or None"),
        ({"name": "tait", "fixed_energy": 307.2}, r"fixed_energy = 307.2 applies to eos = 'gr"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EOSParams(**kwargs)


@pytest.mark.parametrize(
    "params",
    [GRU, GRU_S, EOSParams(fixed_energy=e0), EOSParams(name="tait", sound_speed=17.2,
     background=50.0), EOSParams(name="linear", sound_speed=17.2, background=50.0)],
    ids=["gruneisen", "gruneisen-s", "gruneisen-fixed-e", "tait", "linear"],
)  # fmt: skip
def test_each_laws_loop_is_the_scalar_law_bit_for_bit(params):
    """pressure_and_sound_speed runs Gruneisen through a branch-free loop of its own, and
    Tait and linear through another (each law's loop compiles on its first use only); they
    must give exactly pressure_one and sound_speed_one (the solver's results, and the
    figures measured with them, depend on those bits: see the default dam break in the
    README)."""
    from fluid_sph.eos import pressure_and_sound_speed, pressure_one, sound_speed_one

    rng = np.random.default_rng(3)
    rho = np.concatenate([rng.uniform(500.0, 2000.0, 500), [1000.0, 1000.0 + 1e-9, 999.9995]])
    e = rng.uniform(-300.0, 1200.0, rho.size)
    par = params.array()
    p = np.empty_like(rho)
    c = np.empty_like(rho)
    pressure_and_sound_speed(rho, e, par, p, c)
    p_ref = np.array([pressure_one(r, x, par) for r, x in zip(rho, e, strict=True)])
    c_ref = np.array([sound_speed_one(r, x, par) for r, x in zip(rho, e, strict=True)])
    np.testing.assert_array_equal(p, p_ref)
    np.testing.assert_array_equal(c, c_ref)


def test_each_law_has_its_own_loop():
    from fluid_sph.eos import eos_kernel

    for name in EOS_NAMES:
        assert eos_kernel(name) is eos_kernel(EOS_NAMES.index(name))
    assert eos_kernel("tait") is eos_kernel("linear")
    assert eos_kernel("tait") is not eos_kernel("gruneisen")
    with pytest.raises(ValueError, match="eos = 'stiff' is not one of gruneisen, tait, linear"):
        eos_kernel("stiff")


@pytest.mark.parametrize("c0", [C, 17.2])  # water, and the A1-A3 dam break's reduced C
def test_fixed_energy_takes_e0_whatever_e_is(c0):
    """fixed_energy = e0: eqs 14-15 with E = rho0 e0 for every particle, in compression and
    expansion, pressure and sound speed; the same as the evolving law at e = e0, and not at
    another e (so a run that ignored the option would fail here)."""
    evolving = EOSParams(sound_speed=c0)
    fixed = EOSParams(sound_speed=c0, fixed_energy=e0)
    rho = np.array([900.0, 990.0, 999.0, 1000.0, 1001.0, 1010.0, 1100.0])
    for e in (-500.0, 0.0, e0, 2000.0):
        ee = np.full(rho.size, e)
        np.testing.assert_array_equal(
            pressure(rho, ee, fixed), pressure(rho, np.full(rho.size, e0), evolving)
        )
        np.testing.assert_array_equal(
            sound_speed(rho, ee, fixed), sound_speed(rho, np.full(rho.size, e0), evolving)
        )
    # at e0 - 800 J/kg (the A2 run's drift, README) the evolving law is gamma0 rho0 800 Pa =
    # 88 kPa lower at rest density, whatever C: the tension the option removes
    drop = p1(RHO0, e0, evolving) - p1(RHO0, e0 - 800.0, evolving)
    assert drop == pytest.approx(0.11 * RHO0 * 800.0)  # gamma0 rho0 de at mu = 0 (eq 15)
    assert p1(RHO0, e0 - 800.0, fixed) == p1(RHO0, e0, fixed)


def test_fixed_energy_inverts_to_the_same_initial_state():
    # the initial hydrostatic state (setup inverts the EOS at e0) does not depend on the option
    depth = np.linspace(0.0, 0.3, 7)
    pt = RHO0 * 9.81 * depth
    a = invert(pt, np.full(pt.size, e0), EOSParams(sound_speed=17.2))
    b = invert(pt, np.full(pt.size, -100.0), EOSParams(sound_speed=17.2, fixed_energy=e0))
    np.testing.assert_array_equal(a, b)
