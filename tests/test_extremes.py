"""Stability at the extremes (issue 10): the 2D dam break alone and the coupled hydrostatic plate.

Each case sits at an edge of the stability map (``docs/studies.md``): the smallest and largest
smoothing-length factor with the largest time-step factor, the physical and a far too low sound
speed, a stiff (steel) and a soft (rubber) plate, SLSFAC 0.01 and 1.0, beta = 1. Each either
stays bounded with physically sensible results, against the bound written beside it, or stops
with the guard's diagnosis, whose quantity is asserted. Never a silent NaN, never a hang (every
run is short: at most a few seconds of wall time on a 2-core machine).

The outcomes were measured first (the figures beside each case), then asserted.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fsi import api, runner
from fsi.scenes.hydrostatic_plate import plate_theory_deflection, shear_factor

G = 9.81

# ------------------------------------------------------------------------------ dam break

#: the 2D dam break of the stability map: the default column (a = 0.4 m, H = 0.3 m) at dp 0.02
BREAK = dict(dim=2, dp=0.02, t_end=0.3, field_interval=0.0)
A, H = 0.4, 0.3


def _break(**kw):
    sc = api.build_scene("dam-break", **{**BREAK, **kw})
    return runner.run(sc, None, progress=False)


def _ritter_front(t: float) -> float:
    """Front of the dry-bed dam break by shallow-water theory (Ritter 1892), m from the wall.

    The front moves at 2 sqrt(g H) from the column's toe: an upper bound for a real front
    (or an SPH one), which is slowed by the vertical acceleration shallow water leaves out.
    """
    return A + 2.0 * math.sqrt(G * H) * t


def _assert_bounded_break(res, t_end):
    """What every completed dam break must show: finite, energy lost not gained, front sane."""
    assert res.ok, res.summary.get("diagnosis")
    h, r = res.history, res.results
    for col in ("front_m", "e_total_J", "ke_J"):
        assert np.all(np.isfinite(h[col])), col
    # the leap-frog's first-order energy error is a loss, no larger than the scheme's own
    # accumulated estimate (-drift / estimate measured 0.31 at C = 1484, 0.92 .. 0.97 on the
    # others: 10 % margin)
    drift = r["energy_drift_J"]
    assert drift <= 0.0, drift
    assert -drift <= 1.1 * r["energy_error_estimate_J"], r
    # the front: ahead of the column's toe and behind Ritter's shallow-water front
    front = h["front_m"][-1]
    assert A < front < _ritter_front(t_end), front
    return front


@pytest.mark.parametrize(
    "h_factor, front_measured",
    [(1.0, 0.9338), (1.5, 0.8746)],
    ids=["lambda=1.0", "lambda=1.5"],
)
def test_dam_break_map_corners_beta_1_stay_bounded(h_factor, front_measured):
    """lambda at both ends of [1.0, 1.5] with beta = 1 (the largest allowed time step).

    Measured (dp 0.02, 0.3 s): both complete; drift -0.42 % (lambda 1.0) and -0.24 % (1.5) of
    the released potential energy; front 0.934 and 0.875 m. The front over the whole 9-run
    map (lambda 1.0, 1.25, 1.5 x beta 0.1, 0.5, 1.0) lies within 0.5 mm of its lambda's value
    at every beta, so beta = 1 costs no front accuracy: within 2 mm (a tenth of dp) of the
    beta = 0.1 run's (0.9343 and 0.8744 m).
    """
    res = _break(h_factor=h_factor, dt_scale=1.0)
    front = _assert_bounded_break(res, 0.3)
    assert front == pytest.approx(front_measured, abs=0.002)
    # below 1 % of the released potential energy (measured 0.42 % at most)
    assert -res.results["energy_drift_relative_to_released"] < 0.01


def test_dam_break_physical_sound_speed_stays_bounded():
    """C = 1484 m/s (water) at beta = 1: 44 times more steps than C = 34, stable and accurate.

    Measured (dp 0.02, 0.05 s, 12,372 steps): completes, drift -2e-5 of the released energy
    (0.31 of the scheme's estimate), front 0.405 m. The time step is acoustic: dt = beta 0.25 h / (c + |v|) (eq 35), so the steps are
    t_end c / (0.25 h) within the 1 % that |v| adds over 0.05 s.
    """
    res = _break(sound_speed=1484.0, dt_scale=1.0, t_end=0.05)
    _assert_bounded_break(res, 0.05)
    s = res.summary
    # at C = 1484 the Gruneisen a E0 term adds sqrt(C^2 + a E0 / rho0) - C = 0.31 m/s
    assert s["sound_speed_at_rest_m_s"] == pytest.approx(math.hypot(1484.0, 30.36), rel=1e-3)
    c = s["sound_speed_at_rest_m_s"]
    steps_acoustic = 0.05 * c / (0.25 * 1.2 * 0.02)
    assert steps_acoustic <= s["steps"] <= 1.02 * steps_acoustic, s["steps"]


def test_dam_break_gruneisen_is_never_softer_than_its_a_e0_term():
    """C = 3.5 m/s (the flow speed 2 sqrt(g H) = 3.4 m/s) with Gruneisen: still bounded.

    dP/dmu = rho0 C^2 + a E0 (README), so the sound speed at rest is sqrt(C^2 + a E0 / rho0)
    = sqrt(3.5^2 + 3 x 307.2) = 30.6 m/s whatever C below it: nine times the flow speed.
    Measured: completes, drift -0.38 % of the released energy, front 0.923 m.
    """
    res = _break(sound_speed=3.5, dt_scale=1.0)
    _assert_bounded_break(res, 0.3)
    assert res.summary["sound_speed_at_rest_m_s"] == pytest.approx(
        math.sqrt(3.5**2 + 3.0 * 307200.0 / 1000.0), rel=1e-3
    )


def test_dam_break_sonic_tait_stops_with_density_diagnosis():
    """C = 3.5 m/s with Tait (no background term: the fluid really is that soft) stops.

    The flow is sonic (Mach ~ 1): the column expands until the density guard fires
    (measured: rho/rho0 = 0.482 at step 289, t = 0.24 s, below the allowed 0.5), a diagnosis,
    not a NaN; everything written before it is finite.
    """
    res = _break(sound_speed=3.5, eos="tait", dt_scale=1.0)
    assert res.summary["status"] == "unstable"
    d = res.summary["diagnosis"]
    assert d["quantity"] == "density ratio rho/rho0", d
    assert float(d["value"].split()[0]) < 0.5, d
    assert 0.0 < d["time"] < 0.3 and d["step"] > 0
    h = res.history
    assert len(h["t"]) >= 1 and np.all(np.isfinite(h["front_m"]))


# ------------------------------------------------------------------------ hydrostatic plate

#: the coupled plate, coarse: 200 particles on the 1 m aluminium plate (40 x 4 elements)
PLATE = dict(dim=2, dp=0.05, water_depth=0.5, t_end=0.3, field_interval=0.0)

STEEL = dict(youngs_modulus=210e9, poisson_ratio=0.3, solid_density=7850.0)
RUBBER = dict(youngs_modulus=10e6, poisson_ratio=0.45, solid_density=1100.0)


def _plate(**kw):
    sc = api.build_scene("hydrostatic-plate", **{**PLATE, **kw})
    res = runner.run(sc, None, progress=False)
    return res, sc.params


def _momentum_balance(h):
    """The column's vertical momentum balance: (|int (F - W) dt|, its bound), N s.

    The only vertical forces on the fluid are gravity W and the plate's F (springs and mirror
    images; the symmetry planes push along x), so int (F - W) dt = P(t_end) - P(0), the
    change of the column's vertical momentum, and |P| <= sqrt(2 M KE) (Cauchy-Schwarz,
    sum m v <= sqrt(sum m sum m v^2)).
    """
    t, f, w, ke = h["t"], h["fz_contact_N"], h["weight_N"], h["ke_J"]
    impulse = abs(float(np.sum((f[:-1] - w[:-1]) * np.diff(t))))
    mass = w[0] / G
    bound = math.sqrt(2.0 * mass * ke[0]) + math.sqrt(2.0 * mass * ke[-1])
    return impulse, bound


def _slack(h) -> float:
    """Slack of the momentum balance, N s: 1e-4 of the weight's impulse W t_end.

    The history's sum takes each step's force at its start, the leap-frog centres it; on the
    aluminium plate (0.3 s) the balance closed to 0.068 N s against a bound of 0.13 N s and
    W t_end = 1440 N s, so a 0.01 % error in the force the plate receives would show.
    """
    return 1e-4 * float(h["weight_N"][0]) * float(h["t"][-1])


def _assert_bounded_plate(res, params, ring=2.2, up=0.05, mean_tol=0.1):
    """What every bounded coupled run must show; returns (run-mean deflection / theory).

    Args:
        res: the run's result.
        params: the scene's parameters.
        ring: the largest downward deflection allowed, in units of the static one.
        up: the largest upward deflection allowed, in units of |static|.
        mean_tol: allowed relative error of the run-mean deflection against plate theory.
    """
    assert res.ok, res.summary.get("diagnosis")
    h = res.history
    for col in ("fz_contact_N", "deflection_mid_m", "p_center_Pa", "vmax_m_s", "ke_J"):
        assert np.all(np.isfinite(h[col])), col
    # momentum: the plate carries the water's weight on average (see _momentum_balance)
    impulse, bound = _momentum_balance(h)
    assert impulse <= bound + _slack(h), (impulse, bound)
    # the deflection: the plate starts flat, the load is applied at once, so an undamped
    # linear plate swings between 0 and 2 w_static (dynamic amplification 2; `ring` x |w|
    # allows for the coarse fluid's pulses), and its run mean is w_static. Theory: the
    # clamped-clamped plate with self weight and Timoshenko shear.
    w_th = plate_theory_deflection(params) * shear_factor(params)
    d = h["deflection_mid_m"]
    assert np.all(d <= up * abs(w_th)), d.max()  # a single mode never goes above 0
    assert np.all(d >= ring * w_th), (d.min(), w_th)
    ratio = float(np.mean(d)) / w_th
    # measured 0.962 .. 0.983 over the cases below (0.3 s runs, a part-cycle in the mean and
    # dp = 0.05; rubber 0.930): within 10 %
    assert ratio == pytest.approx(1.0, abs=mean_tol), ratio
    # no particle through the plate: the deepest penetration below the contact thickness
    assert np.max(h["penetration_max_m"]) < 0.5 * params["dp"]
    return ratio


@pytest.mark.parametrize(
    "case",
    [
        pytest.param(STEEL, id="steel"),
        pytest.param(dict(slsfac=0.01), id="slsfac=0.01"),
        pytest.param(dict(slsfac=1.0), id="slsfac=1.0"),
        pytest.param(dict(slsfac=0.01, surface_ghosts=False), id="slsfac=0.01,no-ghosts"),
        pytest.param(dict(dt_scale=1.0), id="beta=1"),
    ],
)
def test_plate_extremes_stay_bounded(case):
    """Steel, SLSFAC 0.01 / 1.0 (with and without the mirror images), beta = 1: bounded.

    Measured (dp 0.05, H 0.5 m, 0.3 s): all complete; run-mean deflection 0.962 .. 0.974 of
    plate theory (steel: -9.5e-6 m, aluminium -2.0e-5 m); the largest deflection 1.95 .. 1.98
    times the static one (the sudden load's overshoot); the contact force's run mean within
    0.01 % of the weight.
    """
    res, params = _plate(**case)
    _assert_bounded_plate(res, params)


def test_plate_slsfac_1_without_images_rings_but_stays_bounded():
    """SLSFAC 1.0 with the penalty springs alone: bounded, but the plate rings.

    Measured (0.3 s): completes; the contact force swings 0.70 .. 1.27 of the weight and the
    mid-span deflection between -5.7 and +3.7 times the static one (0.6 s: -11 .. +9, still
    growing slowly: the stiff springs feed the plate's high modes), while the run means stay
    right (deflection 0.964 of theory, force within 0.01 %). The bound here: 8 |w| and the
    run mean within 10 %.
    """
    res, params = _plate(slsfac=1.0, surface_ghosts=False)
    w_th = plate_theory_deflection(params) * shear_factor(params)
    assert res.ok, res.summary.get("diagnosis")
    d = res.history["deflection_mid_m"]
    assert np.all(np.abs(d) <= 8.0 * abs(w_th)), (d.min(), d.max(), w_th)
    assert float(np.mean(d)) / w_th == pytest.approx(1.0, abs=0.1)
    impulse, bound = _momentum_balance(res.history)
    assert impulse <= bound + _slack(res.history), (impulse, bound)


def test_plate_physical_sound_speed_stays_bounded():
    """C = 1484 m/s on the coupled plate (0.05 s, 5,498 fluid steps of 5-9 solid sub-steps).

    Measured: completes; run-mean deflection 0.983 of theory, largest 1.99 times the static
    one; contact force 0.86 .. 1.30 of the weight (the acoustic start-up, a round trip of
    4 H / c = 1.3 ms), its run mean within 0.01 %.
    """
    res, params = _plate(sound_speed=1484.0, t_end=0.05)
    _assert_bounded_plate(res, params)
    assert res.summary["substeps_max"] < 20  # the fluid's step is now close to the plate's


def test_soft_rubber_plate_stops_when_it_sags_out_of_the_domain():
    """Rubber (E = 10 MPa, nu 0.45, rho 1100) 0.05 m thick: the plate sags below the domain.

    Plate theory gives w = -0.113 m (with shear), more than twice the plate's thickness, and
    the scene's fluid domain ends one plate thickness below the plate's top face (y = 0).
    Measured: the water follows the sagging plate down and the guard stops the run at
    t = 0.105 s (step 299) with "particle left the domain", a particle at mid-span below y = 0,
    when the mid-span deflection is -0.112 m (0.99 of theory): a diagnosis, not a NaN.
    """
    res, params = _plate(**RUBBER)
    w_th = plate_theory_deflection(params) * shear_factor(params)
    assert res.summary["status"] == "unstable"
    d = res.summary["diagnosis"]
    assert d["quantity"] == "particle left the domain", d
    y = float(d["position"].strip("[]").split()[-1])
    assert y < 0.0, d  # below the domain's floor, under the plate's undeformed bottom face
    h = res.history
    assert np.all(np.isfinite(h["deflection_mid_m"]))
    # the plate had sagged by more than its thickness, and no more than the sudden load's
    # overshoot allows (2 |w|)
    assert -2.0 * abs(w_th) <= h["deflection_mid_m"].min() <= -params["plate_thickness"]


def test_soft_rubber_thick_plate_stays_bounded():
    """Rubber 0.1 m thick (w = -17.5 mm with shear, within the domain): bounded, but rough.

    The rubber plate's fundamental period (~0.2 s with the water's added mass) is a few of the
    column's acoustic round trips (4 H / c = 0.053 s), so the plate and the column exchange
    energy and the single-mode bounds loosen. Measured (0.6 s): completes; deflection between
    -1.79 and +0.16 times the static one, run mean 0.930 of theory (the last 30 %: 0.944);
    contact force -2.2 .. +3.0 times the weight (the images pull when the plate springs back),
    vmax 1.4 m/s. Bounds: 2.2 |w| down, 0.25 |w| up, run mean within 10 %.
    """
    res, params = _plate(**RUBBER, plate_thickness=0.1, element_size_y=0.025, t_end=0.6)
    _assert_bounded_plate(res, params, up=0.25)
