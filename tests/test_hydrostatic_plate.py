"""Scene hydrostatic-plate: build checks, bad input, coarse coupled runs; slow: acceptance."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fsi import api, runner
from fsi.params import ParameterError

ROOT = Path(__file__).resolve().parents[1]

#: a narrow, shallow column on a short rigid plate: ~100 particles, a few hundred steps
COARSE = dict(solid="rigid", plate_length=0.2, water_depth=0.2, dp=0.02)


def test_rigid_scene_does_not_import_dolfinx():
    code = (
        "import sys; from fsi import api; "
        "sc = api.build_scene('hydrostatic-plate', solid='rigid', water_depth=0.2); "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('dolfinx', 'solid_dolfinx')]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


@pytest.mark.parametrize("dim", [2, 3])
def test_geometry(dim):
    sc = api.build_scene("hydrostatic-plate", dim=dim, **COARSE)
    s = sc.fluid.state
    dp, t = 0.02, 0.05
    assert np.all(s.kind == 0)  # no wall particles: the plate carries the fluid by contact
    n_cols = 10 * (4 if dim == 3 else 1)
    assert s.n == n_cols * 10
    first = s.x[:, -1].min()
    th = 0.5 * dp
    # with the mirror images (default) the springs carry nothing at rest: nothing lowered
    assert sc.params["surface_ghosts"] and sc.coupling.surface_ghosts
    assert first == pytest.approx(t + th, abs=1e-12)
    # without them the preload lowers the water by the springs' static penetration (< dp/10)
    sc2 = api.build_scene("hydrostatic-plate", dim=dim, surface_ghosts=False, **COARSE)
    first2 = sc2.fluid.state.x[:, -1].min()
    assert t + th - dp / 10 < first2 < t + th
    axes = sorted((p.axis, p.position, p.side) for p in sc.fluid.cfg.symmetry)
    want = [(0, 0.0, 1), (0, 0.2, -1)] + ([(1, 0.0, 1), (1, 0.08, -1)] if dim == 3 else [])
    assert axes == sorted(want)
    topo = sc.solid.surface()
    assert topo.segments.shape == ((8, 2) if dim == 2 else (8 * 3, 4))
    assert np.allclose(
        topo.segment_mass, 0.5 * 2700 * 0.025 * 0.0125 * (0.08 / 3 if dim == 3 else 1)
    )
    assert sc.coupling.policy == "subcycle" and sc.coupling.contact.thickness == th


def test_bad_parameters():
    build = api.build_scene
    with pytest.raises(ParameterError, match=r"'contact_thickness' = -0.01 is outside the allowed"):
        build("hydrostatic-plate", contact_thickness=-0.01, **COARSE)
    with pytest.raises(
        ParameterError, match=r"'contact_thickness' = 0.05 m is outside the allowed range \[0, 2 dp"
    ):
        build("hydrostatic-plate", contact_thickness=0.05, **COARSE)
    with pytest.raises(ParameterError, match=r"'slsfac' = 0 is outside the allowed range \(0, "):
        build("hydrostatic-plate", slsfac=0, **COARSE)
    with pytest.raises(ParameterError, match=r"'slsfac' = -1 is outside the allowed range"):
        build("hydrostatic-plate", slsfac=-1, **COARSE)
    with pytest.raises(ParameterError, match=r"'policy' = 'both' is outside the allowed range"):
        build("hydrostatic-plate", policy="both", **COARSE)
    with pytest.raises(ParameterError, match=r"'element_size_y' = 0.1 m exceeds"):
        build("hydrostatic-plate", element_size_y=0.1, **COARSE)
    with pytest.raises(ParameterError, match=r"'slice_width' = 0.02 m is too narrow"):
        build("hydrostatic-plate", dim=3, slice_width=0.02, **COARSE)
    with pytest.raises(ParameterError, match=r"'solid' = 'foam' is outside the allowed range"):
        build("hydrostatic-plate", **{**COARSE, "solid": "foam"})
    with pytest.raises(ParameterError, match=r"'ghost_velocity' = 'fast' is outside the allowed"):
        build("hydrostatic-plate", ghost_velocity="fast", **COARSE)


def _k_eq33(m1, m2, dt_c, slsfac=0.1):
    """Penalty stiffness of eq 33 (SFS = SFM = 1), N/m, written out here."""
    return 0.5 * slsfac * (m1 * m2 / (m1 + m2)) / dt_c**2


def test_first_layer_stays_at_its_height():
    """A 1 m column at the fluid's default alpha (0.02) rests on the mirror images for 1 s.

    Without the images (``surface_ghosts=False``) this column disorders: measured at 1 s,
    two second-layer particles below the first layer's height + dp/2, the contact force
    swinging over 83 % of the weight, vmax 0.1 m/s; with them the first layer has not moved
    (|dy| < 1e-4 dp), no particle sinks into it, vmax 1.2e-3 m/s.
    """
    dp = 0.02
    sc = api.build_scene(
        "hydrostatic-plate", t_end=1.0, water_depth=1.0, element_size_x=dp, p_window=0.03,
        **{k: v for k, v in COARSE.items() if k != "water_depth"},
    )  # fmt: skip
    assert sc.params["alpha"] == 0.02  # the fluid's default, no longer 2 here
    s = sc.fluid.state
    y0 = s.x[:, -1].min()
    first_ids = s.pid[s.x[:, -1] < y0 + 1e-9]
    m1 = float(s.m[0])
    res = runner.run(sc, None, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    r, h = res.results, res.history
    s = sc.fluid.state
    y = s.x[:, -1]
    first = np.isin(s.pid, first_ids)
    w = h["weight_N"][0]
    # If the springs rather than the images carried the column, the first layer would sit
    # lower by their static penetration l_s = (w / N1) / k (eq 33): require less than half.
    seg_mass = sc.solid.surface().segment_mass[0]
    l_s = (w / first.sum()) / _k_eq33(m1, seg_mass, res.summary["dt_c_s"])
    assert np.abs(y[first] - y0).max() < 0.5 * l_s
    # no other particle has come down between the first-layer particles
    assert np.count_nonzero(~first & (y < y0 + 0.5 * dp)) == 0
    # at rest: an order of magnitude below the disordered column's 0.1 m/s (measured 1.2e-3)
    v_max = 0.01
    assert r["vmax_late_m_s"] < v_max
    # The plate carries the weight: over the averaging window T the mean force differs from
    # the weight by the column's momentum change over T, at most M 2 v_max / T.
    T = res.summary["t_reached_s"] * sc.params["settle_fraction"]
    assert r["force_over_weight"] == pytest.approx(1.0, abs=2 * v_max / (9.81 * T))
    # Centre pressure: 3 nodes of 11 (|x - L/2| <= 0.03 m). With elements of dp the particle
    # lattice sits at the element midpoints and each load splits half and half on the two
    # nodes, so the window's tributary length samples exactly 3 particles' loads: the gauge
    # reads the model's weight over the plate (weight / L, not rho0 g H: the EOS makes the
    # model's water 0.8 % lighter), within the same momentum bound (measured 1e-4).
    assert r["p_center_Pa"] == pytest.approx(w / 0.2, rel=2 * v_max / (9.81 * T))
    assert res.summary["contacts_max"] <= first.sum()  # springs touch the first layer only


@pytest.mark.parametrize("preload", [False, True])
def test_preload_removes_the_start_up_pulse(preload):
    """Springs alone (no images): the preload starts the column at rest on them.

    Without it the first layer starts unsupported and the column drops onto the springs:
    over the first acoustic round trip (4 H / c = 0.057 s) the contact force overshoots to
    1.6 times the weight (a suddenly loaded spring reaches 2x). With the preload computed
    right the springs start at the weight and only the column's own start-up remains
    (measured 2.5 %): a preload 5 % off would show as a 5 % pulse, hence the 5 % limit.
    """
    sc = api.build_scene(
        "hydrostatic-plate", t_end=0.06, preload=preload, surface_ghosts=False, **COARSE
    )
    res = runner.run(sc, None, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    h = res.history
    w = h["weight_N"][0]
    dev = np.abs(h["fz_contact_N"][1:] / w - 1.0).max()
    if preload:
        assert dev < 0.05
    else:
        assert dev > 0.3


def test_global_and_subcycled_policies_agree():
    """The same settled plate from one dt for all (eq 35) and from solid sub-steps.

    A short, soft elastic plate (E / 100 so that global needs only ~5x the fluid's steps).
    The two differ in how often the plate sees a new force (every solid step vs every fluid
    step) and in the fluid's step; the load varies by 3.6 % of the weight over the
    averaging window (its spread), so holding it over one of the ~150 fluid steps of the
    window moves the mean deflection by about 3.6 % / 150 = 2.4e-4; allowed 1e-3
    (measured 1.4e-4).
    """
    pytest.importorskip("dolfinx_solver")
    out = {}
    for policy in ("subcycle", "global"):
        sc = api.build_scene(
            "hydrostatic-plate", **{**COARSE, "solid": "elastic"}, t_end=0.05,
            element_size_x=0.05, element_size_y=0.025, youngs_modulus=0.675e9,
            policy=policy, settle_fraction=0.5,
        )  # fmt: skip
        res = runner.run(sc, None, progress=False)
        assert res.ok, res.summary.get("diagnosis")
        out[policy] = res
    sub, glob = out["subcycle"], out["global"]
    assert glob.summary["steps"] > 3 * sub.summary["steps"]  # global really is finer
    w_s = sub.results["deflection_mid_m"]
    w_g = glob.results["deflection_mid_m"]
    assert w_s < 0.0
    assert w_s == pytest.approx(w_g, rel=1e-3)
    assert sub.results["force_over_weight"] == pytest.approx(
        glob.results["force_over_weight"], abs=1e-3
    )


def test_coupled_rigid_plate_3d_runs():
    sc = api.build_scene("hydrostatic-plate", dim=3, t_end=0.02, **COARSE)
    res = runner.run(sc, None, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    h = res.history
    assert h["fz_contact_N"][-1] > 0.5 * h["weight_N"][-1]
    assert res.summary["contacts_max"] >= 40


@pytest.mark.parametrize("dim", [2, 3])
def test_elastic_plate_short_run(tmp_path, dim):
    """The DOLFINx plate in the same loop: a few coupled steps, sub-cycled."""
    pytest.importorskip("dolfinx_solver")  # MPI first, then DOLFINx
    sc = api.build_scene(
        "hydrostatic-plate", dim=dim, water_depth=0.2, slice_width=0.04, t_end=0.003,
        element_size_x=0.05, element_size_y=0.025,
    )  # fmt: skip
    res = runner.run(sc, tmp_path, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    assert res.summary["substeps_max"] > 10  # aluminium is much faster than the fluid
    assert res.summary["solid_steps"] >= 10 * res.summary["steps"]
    assert res.summary["solid_time_s"] == pytest.approx(res.summary["t_reached_s"], rel=1e-9)
    assert res.history["deflection_mid_m"][-1] < 0.0
    # the mirror images carry the water from the first step (no drop onto the springs: that
    # would start at 0); within the column's own SPH start-up on this coarse lattice
    # (measured on the rigid plate over the first round trip: 2.5 %; here +1.9 % at step 1)
    h = res.history
    assert h["fz_contact_N"][1] == pytest.approx(h["weight_N"][1], rel=0.05)
    assert (tmp_path / "summary.json").exists() and (tmp_path / "history.csv").exists()


@pytest.mark.slow
def test_default_elastic_acceptance(tmp_path):
    """Section 4.1 at the defaults (alpha 0.02) over 3 s, averaged over the last second.

    Issue 9's acceptance: mid deflection within 2 % of plate theory, its spread under 10 %
    of it, the contact force's spread under 5 % of the weight (measured: +0.9 %, 4.3 %,
    0.09 %); the centre pressure within 2 % of rho0 g H (measured -1.3 %: the model's water
    is 0.83 % lighter, and the 0.1 m window samples the particle lattice 0.44 % short).
    Same as ``fsi run hydrostatic-plate --set alpha=0.02 --t-end 3 --set
    settle_fraction=0.333`` (about 3 minutes on 2 cores).
    """
    sc = api.build_scene("hydrostatic-plate", t_end=3.0, settle_fraction=0.333)
    res = runner.run(sc, tmp_path, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    r = res.results
    w_ref = r["deflection_reference_m"]
    assert abs(r["deflection_mid_m"] / w_ref - 1.0) < 0.02
    assert r["deflection_spread_m"] < 0.1 * abs(r["deflection_mid_m"])
    assert r["fz_contact_spread_N"] < 0.05 * r["weight_N"]
    assert abs(r["p_center_Pa"] / 19620.0 - 1.0) < 0.02
    assert abs(r["force_over_weight"] - 1.0) < 0.01
    assert r["vmax_late_m_s"] < 0.01


@pytest.mark.parametrize("dim", [2, 3])
def test_side_walls_replace_the_end_planes(dim):
    # side_walls=true: wall particles beside the plate's ends instead of the planes x = 0, L
    # (to measure what the planes save); the fluid is the same, the walls fill the kernel
    # support (3 layers at lambda 1.2, cubic) from the first layer to 0.1 H above the top
    sc = api.build_scene("hydrostatic-plate", dim=dim, side_walls=True, **COARSE)
    ref = api.build_scene("hydrostatic-plate", dim=dim, **COARSE)
    s, s0 = sc.fluid.state, ref.fluid.state
    fl = s.kind == 0
    assert np.array_equal(s.x[fl], s0.x)
    walls = s.x[~fl]
    rows = 10 + 1  # the 10 fluid rows and a tenth of 0.2 m above them
    across = 4 if dim == 3 else 1
    assert walls.shape[0] == 2 * 3 * rows * across
    assert np.all((walls[:, 0] < 0.0) | (walls[:, 0] > 0.2))
    assert walls[:, -1].min() == pytest.approx(s0.x[:, -1].min(), abs=1e-12)
    axes = sorted(p.axis for p in sc.fluid.cfg.symmetry)
    assert axes == ([1, 1] if dim == 3 else [])


def test_side_walls_carry_no_weight_at_rest():
    # walls beside a column at rest take no vertical load (no motion, no shear): the plate
    # carries the weight as with the planes, within the column's momentum bound over the
    # averaging window T, M 2 v_max / T (see test_first_layer_stays_at_its_height), with the
    # run's own largest late speed v_max
    sc = api.build_scene("hydrostatic-plate", side_walls=True, t_end=0.3, **COARSE)
    res = runner.run(sc, None, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    r = res.results
    T = res.summary["t_reached_s"] * sc.params["settle_fraction"]
    v_max = r["vmax_late_m_s"]
    assert v_max < 0.05  # at rest: well below the disordered column's 0.1 m/s
    assert r["force_over_weight"] == pytest.approx(1.0, abs=2 * v_max / (9.81 * T))
