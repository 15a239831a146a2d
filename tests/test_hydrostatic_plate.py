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
    preload = sc.params["preload"]
    assert first == pytest.approx(t + th, abs=dp / 10 if preload else 1e-12)
    assert first <= t + th + 1e-12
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


@pytest.mark.parametrize("preload", [False, True])
def test_coupled_rigid_plate_carries_the_weight(preload):
    """A coarse column on a RigidFixed plate: the contact force settles on the water's weight.

    Without preload the first layer starts unsupported (contact force 0) and the column rings
    on the penalty springs; with it the springs carry the weight from the start.
    """
    sc = api.build_scene("hydrostatic-plate", t_end=0.3, preload=preload, **COARSE)
    res = runner.run(sc, None, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    r, h = res.results, res.history
    assert res.summary["policy"] == "subcycle"
    assert res.summary["steps"] > 100 and res.summary["solid_steps"] == res.summary["steps"]
    w = h["weight_N"][0]
    if preload:
        assert h["fz_contact_N"][0] == pytest.approx(w, rel=1e-3)
        assert r["force_over_weight"] == pytest.approx(1.0, abs=0.005)
        assert r["fz_contact_spread_N"] < 0.01 * w
    else:
        assert h["fz_contact_N"][0] == pytest.approx(0.0, abs=1e-6 * w)
        assert r["force_over_weight"] == pytest.approx(1.0, abs=0.03)
    # the contact pressure at the centre is the model's water weight over the plate (a few %)
    assert r["p_center_Pa"] == pytest.approx(w / 0.2, rel=0.05)
    assert res.summary["contacts_max"] >= 10  # the whole first layer
    assert 0 < res.summary["penetration_max_m"] < 0.01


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
    # preloaded: the springs carry the water from the first step
    h = res.history
    assert h["fz_contact_N"][1] == pytest.approx(h["weight_N"][1], rel=0.01)
    assert (tmp_path / "summary.json").exists() and (tmp_path / "history.csv").exists()


@pytest.mark.slow
def test_default_elastic_acceptance(tmp_path):
    """Section 4.1 at the defaults: deflection within 5 %, pressure 2 %, force 1 %."""
    sc = api.build_scene("hydrostatic-plate")
    res = runner.run(sc, tmp_path, progress=False)
    assert res.ok, res.summary.get("diagnosis")
    r = res.results
    assert abs(r["deflection_mid_m"] / -6.85e-5 - 1.0) < 0.05
    assert abs(r["p_center_Pa"] / 19620.0 - 1.0) < 0.02
    assert abs(r["force_over_weight"] - 1.0) < 0.01
    # settled: the plate and the water at rest over the averaging window
    assert r["deflection_spread_m"] < 0.2 * 6.85e-5
    assert r["vmax_late_m_s"] < 0.05
