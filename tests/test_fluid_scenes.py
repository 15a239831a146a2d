"""Fluid scenes end to end: hydrostatics, mass, energy budget, extremes, bad input, validation."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import fsi
from fsi.output import read_history
from fsi.params import ParameterError

G = 9.81


def _tank(**kw):
    base = dict(dp=0.025, water_depth=0.5, tank_width=0.5, t_end=1.5, field_interval=0.0,
                probe_height=0.025)  # fmt: skip
    base.update(kw)
    return base


def _tank_run(**kw):
    """Run the tank; also return the column's weight per bed area (Pa) and mean density."""
    from fsi.runner import run

    scene = fsi.build_scene("hydrostatic-tank", **kw)
    v = scene.params
    s = scene.fluid.state
    area = v["tank_width"] ** (v["dim"] - 1)
    mass = float(s.m[s.kind == 0].sum())
    res = run(scene, progress=False)
    return res, mass * v["gravity"] / area, mass / (area * v["water_depth"])


@pytest.mark.parametrize("eos", ["gruneisen", "tait"])
def test_hydrostatic_tank_2d_settles_to_rho_g_h(eos):
    """The settled column's pressure against its own weight.

    The references: the bed carries the column's weight, p_bed = M g / A, and the pressure at
    depth d is rho_bar g d with rho_bar = M / (A H) the column's mean density. Against
    rho0 g H the Gruneisen column reads low by the mass it lacks: with Table 1's E0 the EOS has
    a background gamma0 E0 = 33.8 kPa, the initial state inverts it for P = 0 at the surface,
    so the water starts at rho ~ 976-978 kg/m^3 (rho_bar / rho0 - 1 = -2.2 %: that is the
    bed's -2.37 % and the probe's -1.86 % error against rho0 g H). Tait has no
    background (rho_bar = 1005: compressed by up to rho0 g H / (rho0 C^2) = 1 % at the bed).

    Tolerances from two resolutions (dp = 0.05 and 0.025 m, both EOS): against the weight
    the bed is within -0.19 .. +0.39 % and the probe (1 dp above the bed) within
    -0.17 .. +0.45 %, and going from dp = 0.05 to 0.025 moves them by at most 0.42 % (bed)
    and 0.53 % (probe): a first-order discretisation error estimate. Bed 0.5 %, probe 1 %.
    """
    res, p_weight, rho_bar = _tank_run(eos=eos, **_tank())
    assert res.ok, res.summary.get("diagnosis")
    r = res.results
    assert r["p_bed_Pa"] == pytest.approx(p_weight, rel=0.005), r
    assert r["p_probe_Pa"] == pytest.approx(rho_bar * G * (0.5 - 0.025), rel=0.01), r
    # the error against rho0 g H is the column's missing (or extra) mass, within the same 0.5 %
    assert r["p_bed_relative_error"] == pytest.approx(rho_bar / 1000.0 - 1.0, abs=0.005), r
    if eos == "gruneisen":
        # the initial state's mean density from the EOS: mu_surface = -gamma0 E0 /
        # (rho0 C^2 + a E0) at the tank's C = 10 sqrt(g H) = 22.1 m/s (Table 1: gamma0 0.11,
        # a 3, E0 3.072e5), plus the mean hydrostatic compression rho0 g H / 2 over the same
        c = 10.0 * math.sqrt(G * 0.5)
        stiff = 1000.0 * c**2 + 3.0 * 3.072e5
        mu_bar = (-0.11 * 3.072e5 + 1000.0 * G * 0.25) / stiff
        assert rho_bar / 1000.0 - 1.0 == pytest.approx(mu_bar, abs=2e-4)
    # at rest: the largest particle speed (noise) below 2 % of the wave speed sqrt(g H)
    # (measured 0.006 and 0.026 m/s of 2.2 m/s: 0.3 % and 1.2 %)
    assert r["vmax_late_m_s"] < 0.02 * math.sqrt(G * 0.5), r
    # ... and where it started (within half a particle spacing; measured 0.4 mm)
    assert abs(r["surface_m"] - r["surface_initial_m"]) < 0.5 * 0.025


@pytest.mark.parametrize("eos", ["tait", "gruneisen"])
def test_hydrostatic_tank_3d(eos):
    """A coarse 3D tank (8 particles deep), both EOS, against the column's weight.

    The Gruneisen column reads 4.5-5 % low at 1-2 dp above the bed against rho0 g (H - z):
    2.6 % of it is the column's missing mass (rho_bar = 974 kg/m^3 at C = 17.7 m/s, see the
    2D test), the rest is the probe's discretisation error at this depth: against the weight
    the probe 1 dp above the bed measures -0.2 (Tait) / -2.7 % (Gruneisen) at dp = 0.04 m and
    -1.7 / -1.1 % at dp = 0.032 m (10 deep), so at 8-10 particles deep it carries up to 2.7 %
    whatever the EOS; we allow 3 %. The bed, a sum over the whole bed, measures -0.7 ..
    +0.6 % over the same four runs: 1 %.
    """
    kw = _tank(dp=0.04, water_depth=0.32, tank_width=0.32, tank_height=0.4, t_end=1.0,
               probe_height=0.04)  # fmt: skip
    res, p_weight, rho_bar = _tank_run(dim=3, eos=eos, **kw)
    assert res.ok, res.summary.get("diagnosis")
    r = res.results
    assert r["p_bed_Pa"] == pytest.approx(p_weight, rel=0.01), r
    assert r["p_probe_Pa"] == pytest.approx(rho_bar * G * (0.32 - 0.04), rel=0.03), r
    # at rest: kinetic energy below 0.1 % of the column's potential energy (measured 2-4e-4
    # at 1 s: the column still rings), surface in place
    assert r["ke_late_over_pe"] < 1e-3, r
    assert abs(r["surface_m"] - r["surface_initial_m"]) < 0.5 * 0.04


def test_mass_is_conserved_exactly():
    scene = fsi.build_scene("dam-break", dp=0.02, t_end=0.1, field_interval=0.0)
    s = scene.fluid.state
    m0 = np.sort(s.m[s.kind == 0]).copy()
    ids0 = np.sort(s.pid[s.kind == 0]).copy()
    from fsi.runner import run

    res = run(scene)
    assert res.ok
    s = scene.fluid.state
    # no particle created or lost, every mass unchanged bit for bit
    assert np.array_equal(np.sort(s.pid[s.kind == 0]), ids0)
    assert np.array_equal(np.sort(s.m[s.kind == 0]), m0)


def _inviscid_break(dt_scale):
    return fsi.run(
        "dam-break", dp=0.02, t_end=0.5, viscosity=0.0, dt_scale=dt_scale, field_interval=0.0
    )


def test_energy_budget_closes_in_inviscid_dam_break():
    """KE + PE + internal energy is conserved by the semi-discrete equations (the rates are
    pairwise antisymmetric, eq 11 books the work of eq 10), so the measured drift is the time
    integration's. The leap-frog books the rates at v~ ~ v^{k+1/2}, dt/2 a ahead of the v^k
    that carries the kinetic energy (fluid_sph/integrator.py): the work booked per step
    exceeds the kinetic energy gained by about dt^2/2 sum m |a|^2, so the scheme *loses*
    energy, at first order in dt. Asserted:

    * sign: the drift is negative at both beta (a gain would be an instability);
    * order: drift(0.9) / drift(0.45) = 2 for a first-order error. A fit
      D = A beta + B beta^2 to beta = 0.9, 0.45, 0.225 (drifts -0.2603, -0.1307, -0.0657 J)
      puts the second-order part at |B beta / A| < 2.5 % at beta = 0.9, which moves the ratio
      by < 1.3 %; measured 1.992. Bound [1.9, 2.1];
    * size: the drift is the leading-order term the solver accumulates
      (``energy_error_estimate_J``): measured -drift / estimate = 0.982-0.984 at the four
      beta 1, 0.9, 0.45, 0.225; the terms the estimate leaves out are of the next order, so
      0.9 .. 1.05;
    * and it is small against the released potential energy (0.27 % measured): < 1 %.
    """
    a = _inviscid_break(0.9)
    b = _inviscid_break(0.45)
    for res in (a, b):
        assert res.ok, res.summary.get("diagnosis")
        r = res.results
        assert r["energy_drift_J"] < 0.0, r
        assert 0.9 <= -r["energy_drift_J"] / r["energy_error_estimate_J"] <= 1.05, r
        assert -r["energy_drift_J"] < 0.01 * r["potential_energy_released_J"], r
    ratio = a.results["energy_drift_J"] / b.results["energy_drift_J"]
    assert 1.9 < ratio < 2.1, ratio


#: (parameters, expected outcome): measured on the 2D dam break at dp = 0.02 m, 0.3 s
EXTREMES = [
    (dict(h_factor=1.0), "completed"),
    (dict(h_factor=1.5), "completed"),
    (dict(dt_scale=0.5), "completed"),
    (dict(dt_scale=1.0), "completed"),  # beta = 1 is stable with the v~ rates (integrator.py)
    (dict(sound_speed=1484.0, t_end=0.004), "completed"),
    # far too soft (C = 3 m/s against a flow speed 2 sqrt(g H) = 2.4 m/s): the density guard
    # stops it (rho/rho0 = 0.498 at step 81), not NaN
    (dict(sound_speed=3.0, eos="linear"), "unstable"),
    (dict(dp=0.05), "completed"),
]


@pytest.mark.parametrize(
    "extra, outcome",
    EXTREMES,
    ids=[",".join(f"{k}={v}" for k, v in d.items()) for d, _ in EXTREMES],
)
def test_extremes_stay_bounded_or_stop_with_diagnosis(extra, outcome, tmp_path):
    params = dict(dp=0.02, t_end=0.3, field_interval=0.0)
    params.update(extra)
    res = fsi.run("dam-break", out=tmp_path, **params)
    hist = read_history(tmp_path / "history.csv")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == outcome, summary.get("diagnosis")
    if outcome == "completed":
        for col in ("front_m", "e_total_J"):
            assert np.all(np.isfinite(hist[col])), col
        # the energy drift is the scheme's first-order loss (see the energy-budget test):
        # negative, and no larger than the accumulated estimate (-drift / estimate measured
        # 0.35 .. 0.97 over these cases; 10 % margin above)
        drift = res.results["energy_drift_J"]
        assert drift <= 0.0, drift
        assert -drift <= 1.1 * res.results["energy_error_estimate_J"]
        assert hist["front_m"].max() <= params.get("tank_length", 1.6)
    else:
        d = summary["diagnosis"]
        for key in ("step", "time", "quantity", "suggestion", "message"):
            assert key in d
        assert d["quantity"] == "density ratio rho/rho0", d
        assert float(d["value"].split()[0]) < 0.5, d  # below the allowed [0.5, 2.0]
        # what was written before the stop stays readable, and holds no NaN
        assert len(hist["t"]) >= 1
        assert np.all(np.isfinite(hist["front_m"]))


@pytest.mark.parametrize(("mode", "hinted"), [("evolving", True), ("initial", False)])
def test_gruneisen_density_stop_names_the_energy_term(mode, hinted, tmp_path):
    """A Gruneisen run stopped by density_min says that its pressure follows e as well, and
    how to hold E fixed (the cause of the A2 dam-break column's stop, README); a run that
    already holds it is not told so. gruneisen_e0 = 0 and C = 3 m/s make the flow too soft,
    as the linear case above."""
    res = fsi.run("dam-break", out=tmp_path, dp=0.02, t_end=0.3, sound_speed=3.0,
                  gruneisen_e0=0.0, gruneisen_energy=mode, field_interval=0.0)  # fmt: skip
    assert not res.ok
    d = res.summary["diagnosis"]
    assert d["guard"] == "density_min", d
    assert ("gruneisen_energy=initial" in d["suggestion"]) == hinted, d["suggestion"]
    assert ("J/kg" in d["suggestion"]) == hinted


def test_soft_sound_speed_stops_with_density_diagnosis(tmp_path):
    """C = 3 m/s: the flow (2.4 m/s) is nearly sonic, the column expands; the density guard
    fires first (rho/rho0 below 0.5, measured 0.498 at step 81, t = 0.099 s), before the
    energy guard, naming a fluid particle and its position."""
    res = fsi.run("dam-break", out=tmp_path, dp=0.02, t_end=0.3, sound_speed=3.0, eos="linear",
                  field_interval=0.0)  # fmt: skip
    assert not res.ok
    d = res.summary["diagnosis"]
    assert d["quantity"] == "density ratio rho/rho0", d
    lo, hi = 0.5, 2.0  # FluidConfig.density_range default
    ratio = float(d["value"].split()[0])
    assert ratio < lo or ratio > hi, d
    assert d["step"] > 0 and d["time"] > 0
    assert isinstance(d["particle"], int) and d["position"]
    assert (tmp_path / "particles.xdmf").exists()


@pytest.mark.parametrize(
    "overrides, names",
    [
        (dict(dp=0.0), "dp"),
        (dict(dp=-0.01), "dp"),
        (dict(h_factor=0.9), "h_factor"),
        (dict(dt_scale=0.0), "dt_scale"),
        (dict(dt_scale=1.2), "dt_scale"),
        (dict(kernel="gaussian"), "kernel"),
        (dict(eos="stiffened"), "eos"),
        (dict(no_such_parameter=1), "no_such_parameter"),
        (dict(column_width=2.0), "water column"),
        (dict(column_height=1.0), "water column"),
        (dict(dp=0.2), "dp"),
    ],
)
def test_bad_input_is_refused_before_any_work(overrides, names):
    with pytest.raises(ParameterError) as exc:
        fsi.build_scene("dam-break", **overrides)
    assert names in str(exc.value)


def test_cli_run_writes_every_output(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "fsi", "run", "dam-break", "--dp", "0.02", "--t-end", "0.05",
           "--set", "field_interval=0.025", "--out", str(out), "--no-progress"]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    for f in ("summary.json", "history.csv", "history.png", "particles.xdmf", "particles.h5"):
        assert (out / f).stat().st_size > 0, f
    s = json.loads((out / "summary.json").read_text())
    for key in ("parameters", "particles", "fluid_steps", "wall_time_s", "particle_updates_per_s"):
        assert key in s
    assert s["parameters"]["dp"] == 0.02
    import meshio

    with meshio.xdmf.TimeSeriesReader(str(out / "particles.xdmf")) as r:
        points, _ = r.read_points_cells()
        assert points.shape[0] == s["particles"]["total"]


def test_cli_errors_name_the_parameter():
    p = subprocess.run([sys.executable, "-m", "fsi", "run", "dam-break", "--dt-scale", "1.5"],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 2
    assert "dt_scale" in p.stderr and "(0, 1]" in p.stderr
    p = subprocess.run([sys.executable, "-m", "fsi", "show", "dam-break"], capture_output=True,
                       text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("h_factor")]
    assert lines and "default=1.2" in lines[0] and "[1, 3]" in lines[0]


def _martin_moyce_run(dp):
    a = 0.1
    return fsi.run("dam-break", dp=dp, t_end=0.3, column_width=a, column_height=2 * a,
                   tank_length=0.8, tank_height=0.3, field_interval=0.0)  # fmt: skip


def test_dam_break_front_against_martin_moyce_coarse():
    """Surge front of a column of width a and height 2a against Martin & Moyce (1952), Fig 3.

    The SPH front converges from behind the measurement to ahead of it: mean |error| 14.8 %
    at dp = a/5, 2.0 % (max 4.6 %) at a/10, 8.0 % ahead (max 11 %) at a/20 (README, the
    slow test), WCSPH's known bias (the experiment's gate takes time to lift, the model has
    no bed friction). A run between the two finer resolutions must lie within the bias of
    the finer one: mean 10 % (8.0 % + 2 %), max 12 %. And refining from a/5 to a/10 must move
    the front forward at every measured time (the monotone convergence the bound rests on).
    """
    res = _martin_moyce_run(0.01)
    coarse = _martin_moyce_run(0.02)
    assert res.ok and coarse.ok
    r = res.results
    assert len(r["martin_moyce_T"]) >= 4
    assert r["martin_moyce_mean_abs_rel_error"] < 0.10, r
    assert r["martin_moyce_max_abs_rel_error"] < 0.12, r
    a = 0.1
    times = np.asarray(r["martin_moyce_T"]) / math.sqrt(2 * G / a)
    f10 = np.interp(times, res.history["t"], res.history["front_m"])
    f5 = np.interp(times, coarse.history["t"], coarse.history["front_m"])
    assert np.all(f10 > f5), (f5, f10)


@pytest.mark.slow
def test_dam_break_front_against_martin_moyce_fine():
    res = _martin_moyce_run(0.005)
    r = res.results
    assert r["martin_moyce_mean_abs_rel_error"] < 0.10, r
    assert r["martin_moyce_max_abs_rel_error"] < 0.15, r


def test_dam_break_3d_full_width_column_matches_2d():
    """A column spanning the whole tank width is a 2D flow: the 3D front follows the 2D one
    (same dp, lambda, beta) within the discretisation error at that dp. The error estimate
    is the change of the 2D front from dp = 0.04 to 0.02 m at each time (measured 12-20 %);
    the 3D front measures +6.5 .. +8.7 % from the 2D one."""
    common = dict(dp=0.04, t_end=0.25, tank_length=1.0, tank_height=0.4, tank_width=0.2,
                  column_width=0.2, column_height=0.3, field_interval=0.0)  # fmt: skip
    r2 = fsi.run("dam-break", dim=2, **common)
    r3 = fsi.run("dam-break", dim=3, **common)
    fine = fsi.run("dam-break", dim=2, **(common | dict(dp=0.02)))
    assert r2.ok and r3.ok and fine.ok
    for t in (0.1, 0.15, 0.2, 0.25):
        a2 = np.interp(t, r2.history["t"], r2.history["front_m"])
        a3 = np.interp(t, r3.history["t"], r3.history["front_m"])
        af = np.interp(t, fine.history["t"], fine.history["front_m"])
        assert abs(a3 / a2 - 1.0) < abs(af / a2 - 1.0), (t, a2, a3, af)


def test_symmetry_planes_hold_a_column_like_walls(monkeypatch):
    """Side walls replaced by symmetry planes: the same hydrostatic pressure, no particle
    crosses a plane, and the bed carries the whole weight (no side-wall support).

    The crossing is watched where it would be repaired: ``boundaries.reflect`` runs after
    every step and mirrors back any particle behind a plane; a spy records, before it acts,
    how many fluid particles are behind a plane and how close any comes to one. The mirror
    images' pressure holds the first layer at its lattice distance dp/2 (measured: exactly
    dp/2 over 3,377 steps, no crossing), so: no crossing, and none closer than dp/4.
    """
    from fluid_sph import boundaries

    orig = boundaries.reflect
    scene = fsi.build_scene("hydrostatic-tank", eos="tait", sides="symmetry", **_tank(t_end=1.0))
    fluid = scene.fluid
    seen = []

    def spy(x, v, planes):
        fl = fluid.state.kind == 0
        dist = min(float((pl.side * (x[fl, pl.axis] - pl.position)).min()) for pl in planes)
        behind = sum(int(np.count_nonzero(pl.side * (x[fl, pl.axis] - pl.position) < 0))
                     for pl in planes)  # fmt: skip
        seen.append((behind, dist))
        return orig(x, v, planes)

    monkeypatch.setattr(boundaries, "reflect", spy)
    from fsi.runner import run

    res = run(scene, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    seen = np.array(seen)
    assert len(seen) == res.summary["fluid_steps"]
    assert seen[:, 0].sum() == 0
    assert seen[:, 1].min() > 0.25 * 0.025
    r = res.results
    # tolerances of the 2D tank test (Tait: rho_bar g H is +0.49 % from rho0 g H, within 2 %)
    assert abs(r["p_probe_relative_error"]) < 0.02, r
    assert abs(r["p_bed_relative_error"]) < 0.02, r
    assert res.summary["particles"]["fluid"] == 400


def test_cli_sweep_runs_every_case_and_tabulates(tmp_path):
    cmd = [sys.executable, "-m", "fsi", "sweep", "dam-break", "--dp", "0.04", "--t-end", "0.02",
           "--vary", "h_factor=1.1,1.3", "--out", str(tmp_path)]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    rows = json.loads((tmp_path / "sweep.json").read_text())["rows"]
    assert [r["case"] for r in rows] == ["h_factor=1.1", "h_factor=1.3"]
    assert all(r["status"] == "completed" and r["wall_time_s"] > 0 for r in rows)
    for r in rows:
        s = json.loads((tmp_path / r["dir"] / "summary.json").read_text())
        assert s["parameters"]["h_factor"] == float(r["case"].split("=")[1])
    # a bad value in any case is refused before the first case runs
    bad = cmd[:-4] + ["--vary", "h_factor=1.1,0.5", "--out", str(tmp_path / "bad")]
    p = subprocess.run(bad, capture_output=True, text=True, timeout=600)
    assert p.returncode == 2 and "h_factor" in p.stderr
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize(
    ("overrides", "fixed"),
    [
        ({}, None),  # default: LS-DYNA's evolving E
        ({"gruneisen_energy": "initial"}, 3.072e5 / 1000.0),  # E0 / rho0, J/kg
        ({"gruneisen_energy": "initial", "gruneisen_e0": 1e5}, 100.0),
        ({"gruneisen_energy": "initial", "eos": "tait"}, None),  # Gruneisen only
    ],
)
def test_gruneisen_energy_reaches_the_solver(overrides, fixed):
    # the scene parameter picks which E eqs 14-15 take (fluid_sph.eos: fixed_energy)
    scene = fsi.build_scene("dam-break", dp=0.05, t_end=0.01, field_interval=0.0, **overrides)
    got = scene.fluid.cfg.eos.fixed_energy
    assert got == (None if fixed is None else pytest.approx(fixed))


def test_unknown_gruneisen_energy_is_refused_before_work():
    with pytest.raises(fsi.ParameterError, match="gruneisen_energy"):
        fsi.build_scene("dam-break", gruneisen_energy="final")
