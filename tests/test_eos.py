"""Tests of fluid_sph.eos: Gruneisen (eqs 14, 15), Tait and linear laws, inversion, sound speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fluid_sph.eos import EOSParams, invert, pressure, sound_speed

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


def gruneisen_compression(mu, e, p: EOSParams):
    """Eq 14 written out by hand."""
    big_e = p.rho0 * e
    num = p.rho0 * p.sound_speed**2 * mu * (1 + (1 - p.gamma0 / 2) * mu - p.a / 2 * mu**2)
    den = 1 - (p.s1 - 1) * mu - p.s2 * mu**2 / (mu + 1) - p.s3 * mu**3 / (mu + 1) ** 2
    return num / den**2 + (p.gamma0 + p.a * mu) * big_e


def gruneisen_expansion(mu, e, p: EOSParams):
    """Eq 15 written out by hand."""
    return p.rho0 * p.sound_speed**2 * mu + (p.gamma0 + p.a * mu) * p.rho0 * e


def test_defaults_are_table_1():
    assert (GRU.name, GRU.rho0, GRU.sound_speed) == ("gruneisen", 1000.0, 1484.0)
    assert (GRU.s1, GRU.s2, GRU.s3, GRU.gamma0, GRU.a) == (1.979, 0.0, 0.0, 0.11, 3.0)


@pytest.mark.parametrize("params", [GRU, GRU_S])
@pytest.mark.parametrize("mu", [1e-6, 1e-3, 0.01, 0.05, 0.1, 0.2])
@pytest.mark.parametrize("e", [0.0, e0, 5 * e0])
def test_gruneisen_compression_eq14(params, mu, e):
    rho = RHO0 * (1 + mu)
    mu = rho / RHO0 - 1.0  # the mu the EOS sees (rounding of rho)
    assert p1(rho, e, params) == pytest.approx(gruneisen_compression(mu, e, params), rel=1e-12)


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


@pytest.mark.parametrize("params", [GRU, GRU_S, TAIT, LINEAR])
@pytest.mark.parametrize("rho", [950.0, 999.0, 1000.5, 1020.0, 1150.0])
@pytest.mark.parametrize("e", [0.0, e0])
def test_sound_speed_is_sqrt_dp_drho(params, rho, e):
    d = 1e-4
    dpdr = (p1(rho + d, e, params) - p1(rho - d, e, params)) / (2 * d)
    c = float(sound_speed(np.array([rho]), np.array([e]), params)[0])
    assert c == pytest.approx(math.sqrt(dpdr), rel=1e-6)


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
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EOSParams(**kwargs)
