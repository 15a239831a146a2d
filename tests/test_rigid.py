"""Rigid solids and the surface helpers (plain numpy)."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coupling.protocols import SolidSolver, SurfaceTopology
from coupling.rigid import (
    RigidFixed,
    RigidPrescribed,
    box_surface,
    line_surface,
    polyline_surface,
    pressure_forces,
    rectangle_outline,
    rectangle_patch,
    segment_areas,
    segment_mass_from_total,
    segment_normals,
)

ROOT = Path(__file__).resolve().parents[1]


def test_no_dolfinx_import():
    """coupling.rigid is plain numpy: importing it pulls in neither DOLFINx nor the fluid."""
    code = (
        "import sys, coupling.rigid; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('dolfinx', 'fluid_sph', 'petsc4py')]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_fixed_records_forces_and_protocol():
    x, seg = line_surface((1.0, 0.0), (0.0, 0.0), 4)
    body = RigidFixed(x, seg, 0.5, name="plate")
    assert isinstance(body, SolidSolver)
    assert body.dim == 2 and body.time == 0.0 and body.stable_dt() == math.inf
    topo = body.surface()
    assert isinstance(topo, SurfaceTopology) and topo.name == "plate"
    assert np.allclose(topo.segment_mass, 0.5)
    f = pressure_forces(x, seg, 1000.0)
    body.apply_surface_forces(f)
    assert np.allclose(body.net_force, [0.0, -1000.0])
    for _ in range(10):
        body.advance(1e-3)
    t, hist = body.history()
    assert t.shape == (10,) and np.allclose(hist, [0.0, -1000.0])
    assert np.allclose(body.impulse, [0.0, -10.0])
    assert body.time == pytest.approx(1e-2)
    xs, vs = body.surface_state()
    assert np.array_equal(xs, x) and np.all(vs == 0)
    # uniform pressure on a line about its middle: no moment
    assert body.net_moment([0.5, 0.0]) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="shape"):
        body.apply_surface_forces(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="dt"):
        body.advance(0.0)


def test_prescribed_constant_velocity_is_exact():
    x, seg = box_surface([0, 0, 0], [0.12, 0.12, 0.4], [2, 2, 4])
    vel = np.array([1.4, 0.0, -0.2])
    body = RigidPrescribed(x, seg, 1.0, velocity=lambda t: vel)
    assert isinstance(body, SolidSolver)
    rng = np.random.default_rng(3)
    for dt in rng.uniform(1e-5, 1e-3, 200):
        body.advance(dt)
    xs, vs = body.surface_state()
    assert np.allclose(xs, x + vel * body.time, rtol=0, atol=1e-14)
    assert np.allclose(vs, vel)
    assert np.allclose(body.displacement, vel * body.time, atol=1e-14)


def test_prescribed_ramp_midpoint_rule():
    """v(t) = a t: the half-step rule integrates it exactly, x = a t^2 / 2."""
    x, seg = polyline_surface(np.array([[0.0, 0.0], [0.0, 1.0]]))
    a = 2.0
    body = RigidPrescribed(x, seg, 1.0, velocity=lambda t: np.array([a * t, 0.0]))
    dt = 1e-3
    for _ in range(100):
        body.advance(dt)
    xs, vs = body.surface_state()
    T = body.time
    assert np.allclose(xs[:, 0], 0.5 * a * T**2, rtol=1e-12)
    assert vs[0, 0] == pytest.approx(a * (T - dt / 2))  # half-step velocity
    with pytest.raises(ValueError, match="velocity"):
        RigidPrescribed(x, seg, 1.0, velocity=lambda t: [1.0, 2.0, 3.0])


def test_box_surface_outward_and_closed():
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.0, 2.0, 0.5])
    x, seg = box_surface(lo, hi, [2, 3, 1])
    assert seg.shape == (2 * (2 * 3 + 3 * 1 + 2 * 1), 4)
    n = segment_normals(x, seg)
    mid = x[seg].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", n, mid - 0.5 * (lo + hi)) > 0)
    assert segment_areas(x, seg).sum() == pytest.approx(2 * (2 + 0.5 + 1))
    # uniform pressure on a closed surface: zero net force
    assert np.allclose(pressure_forces(x, seg, 1e4).sum(axis=0), 0, atol=1e-9)
    assert len(np.unique(seg)) == x.shape[0]  # every node used, shared between faces


def test_rectangle_outline_and_patch():
    x, seg = rectangle_outline([0, 0], [0.12, 0.4], 3, 5)
    assert seg.shape == (16, 2)
    n = segment_normals(x, seg)
    mid = x[seg].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", n, mid - [0.06, 0.2]) > 0)
    assert segment_areas(x, seg).sum() == pytest.approx(2 * (0.12 + 0.4))
    xp, sp = rectangle_patch([0, 0, 0], [1, 0, 0], [0, 0.5, 0], 4, 2)
    assert np.allclose(segment_normals(xp, sp), [0, 0, 1])
    f = pressure_forces(xp, sp, 100.0)
    assert np.allclose(f.sum(axis=0), [0, 0, -50.0])
    m = segment_mass_from_total(xp, sp, 8.0)
    assert m.sum() == pytest.approx(8.0) and np.allclose(m, 1.0)


def test_line_surface_orientation():
    # walking right to left, the solid (below) is on the left: normal +y
    x, seg = line_surface((1.0, 0.05), (0.0, 0.05), 40)
    assert np.allclose(segment_normals(x, seg), [0, 1])
    assert np.allclose(pressure_forces(x, seg, 19620.0).sum(axis=0), [0, -19620.0])
