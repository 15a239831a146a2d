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


@pytest.mark.parametrize("eos", ["gruneisen", "tait"])
def test_hydrostatic_tank_2d_settles_to_rho_g_h(eos):
    res = fsi.run("hydrostatic-tank", eos=eos, **_tank())
    assert res.ok, res.summary.get("diagnosis")
    r = res.results
    # pressure near the bottom within 2 % of rho0 g (H - z_probe)
    assert abs(r["p_probe_relative_error"]) < 0.02, r
    # at rest: the largest particle speed (noise) below 2 % of the wave speed sqrt(g H)
    assert r["vmax_late_m_s"] < 0.02 * math.sqrt(G * 0.5), r
    # ... and where it started (within half a particle spacing)
    assert abs(r["surface_m"] - r["surface_initial_m"]) < 0.5 * 0.025


def test_hydrostatic_tank_3d():
    """A coarse 3D tank (8 particles deep). Gruneisen at this resolution is 4.5 % low at
    2 dp above the bed (see README); Tait meets 2 %."""
    res = fsi.run(
        "hydrostatic-tank", dim=3, eos="tait", **_tank(dp=0.04, water_depth=0.32,
                                                       tank_width=0.32, tank_height=0.4,
                                                       t_end=1.0, probe_height=0.04),
    )  # fmt: skip
    assert res.ok, res.summary.get("diagnosis")
    r = res.results
    assert abs(r["p_probe_relative_error"]) < 0.02, r
    # at rest: kinetic energy below 0.1 % of the column's potential energy, surface in place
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
    pairwise antisymmetric, eq 11 books the work of eq 10). The leap-frog books the rates at a
    velocity dt/2 a ahead of v^k, so its energy error per step is about dt^2/2 sum m |a|^2:
    first order in dt. The solver accumulates that estimate; the budget must close within it
    (10 % margin), the estimate must be small against the released potential energy, and it
    must halve when beta halves."""
    a = _inviscid_break(0.9)
    b = _inviscid_break(0.45)
    for res in (a, b):
        assert res.ok, res.summary.get("diagnosis")
        r = res.results
        assert abs(r["energy_drift_J"]) <= 1.1 * r["energy_error_estimate_J"], r
        assert r["energy_error_estimate_J"] < 0.03 * r["potential_energy_released_J"], r
    ratio = a.results["energy_error_estimate_J"] / b.results["energy_error_estimate_J"]
    assert 1.6 < ratio < 2.5, ratio


EXTREMES = [
    dict(h_factor=1.0),
    dict(h_factor=1.5),
    dict(dt_scale=0.5),
    dict(dt_scale=1.0),
    dict(sound_speed=1484.0, t_end=0.004),
    dict(sound_speed=3.0, eos="linear"),  # far too soft: must stop with a diagnosis, not NaN
    dict(dp=0.05),
]


@pytest.mark.parametrize(
    "extra", EXTREMES, ids=lambda d: ",".join(f"{k}={v}" for k, v in d.items())
)
def test_extremes_stay_bounded_or_stop_with_diagnosis(extra, tmp_path):
    params = dict(dp=0.02, t_end=0.3, field_interval=0.0)
    params.update(extra)
    res = fsi.run("dam-break", out=tmp_path, **params)
    hist = read_history(tmp_path / "history.csv")
    summary = json.loads((tmp_path / "summary.json").read_text())
    if res.ok:
        assert summary["status"] == "completed"
        for col in ("front_m", "e_total_J"):
            assert np.all(np.isfinite(hist[col])), col
        e = hist["e_total_J"]
        released = res.results["potential_energy_released_J"]
        assert (
            abs(e[-1] - e[0])
            < 0.05 * max(released, 1e-9) + 1.1 * res.results["energy_error_estimate_J"]
        )
        assert hist["front_m"].max() <= params.get("tank_length", 1.6)
    else:
        d = summary["diagnosis"]
        assert summary["status"] == "unstable"
        for key in ("step", "time", "quantity", "suggestion", "message"):
            assert key in d
        # what was written before the stop stays readable, and holds no NaN
        assert len(hist["t"]) >= 1
        assert np.all(np.isfinite(hist["front_m"]))


def test_soft_sound_speed_stops_with_density_diagnosis(tmp_path):
    res = fsi.run("dam-break", out=tmp_path, dp=0.02, t_end=0.3, sound_speed=3.0, eos="linear",
                  field_interval=0.0)  # fmt: skip
    assert not res.ok
    d = res.summary["diagnosis"]
    assert "density" in d["quantity"] or "energy" in d["quantity"]
    assert d["step"] > 0 and d["time"] > 0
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
    WCSPH runs ahead of the measured front (the experiment's gate takes time to lift, the
    model has no bed friction): 5-11 % at dp = a/20. At dp = a/10 we ask for 15 % on average."""
    res = _martin_moyce_run(0.01)
    assert res.ok
    r = res.results
    assert len(r["martin_moyce_T"]) >= 4
    assert r["martin_moyce_mean_abs_rel_error"] < 0.15, r


@pytest.mark.slow
def test_dam_break_front_against_martin_moyce_fine():
    res = _martin_moyce_run(0.005)
    r = res.results
    assert r["martin_moyce_mean_abs_rel_error"] < 0.10, r
    assert r["martin_moyce_max_abs_rel_error"] < 0.15, r


def test_dam_break_3d_full_width_column_matches_2d():
    """A column spanning the whole tank width is a 2D flow: the 3D front follows the 2D one
    (same dp, lambda, beta). Side walls add drag in 3D, so allow 10 %."""
    common = dict(dp=0.04, t_end=0.25, tank_length=1.0, tank_height=0.4, tank_width=0.2,
                  column_width=0.2, column_height=0.3, field_interval=0.0)  # fmt: skip
    r2 = fsi.run("dam-break", dim=2, **common)
    r3 = fsi.run("dam-break", dim=3, **common)
    assert r2.ok and r3.ok
    f2 = r2.history["front_m"]
    f3 = r3.history["front_m"]
    t2, t3 = r2.history["t"], r3.history["t"]
    for t in (0.1, 0.15, 0.2, 0.25):
        a2 = np.interp(t, t2, f2)
        a3 = np.interp(t, t3, f3)
        assert abs(a3 / a2 - 1.0) < 0.10, (t, a2, a3)


def test_symmetry_planes_hold_a_column_like_walls():
    """Side walls replaced by symmetry planes: the same hydrostatic pressure, no particle
    crosses a plane, and the bed carries the whole weight (no side-wall support)."""
    res = fsi.run("hydrostatic-tank", eos="tait", sides="symmetry", **_tank(t_end=1.0))
    assert res.ok, res.summary.get("diagnosis")
    r = res.results
    assert abs(r["p_probe_relative_error"]) < 0.02, r
    assert abs(r["p_bed_relative_error"]) < 0.02, r
    s = res.summary
    assert s["particles"]["fluid"] == 400


def test_cli_sweep_runs_every_case_and_tabulates(tmp_path):
    cmd = [sys.executable, "-m", "fsi", "sweep", "dam-break", "--dp", "0.04", "--t-end", "0.02",
           "--vary", "h_factor=1.1,1.3", "--out", str(tmp_path)]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    rows = json.loads((tmp_path / "sweep.json").read_text())
    assert [r["case"] for r in rows] == ["h_factor=1.1", "h_factor=1.3"]
    assert all(r["status"] == "completed" and r["wall_time_s"] > 0 for r in rows)
    for r in rows:
        s = json.loads((tmp_path / r["case"] / "summary.json").read_text())
        assert s["parameters"]["h_factor"] == float(r["case"].split("=")[1])
    # a bad value in any case is refused before the first case runs
    bad = cmd[:-4] + ["--vary", "h_factor=1.1,0.5", "--out", str(tmp_path / "bad")]
    p = subprocess.run(bad, capture_output=True, text=True, timeout=600)
    assert p.returncode == 2 and "h_factor" in p.stderr
    assert not (tmp_path / "bad").exists()
