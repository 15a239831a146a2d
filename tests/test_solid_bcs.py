"""Boundary conditions, damping report, variable time steps."""

import numpy as np
import pytest

from coupling.rigid import pressure_forces
from solid_dolfinx import ElasticSolid, box_mesh, plate_mesh

MAT = dict(youngs_modulus=67.5e9, poisson_ratio=0.34, density=2700.0)


def test_prescribed_velocity_moves_tagged_nodes_exactly():
    tm = box_mesh([0, 0], [1.0, 0.1], [10, 2])
    v0 = np.array([2e-3, -1e-3])
    s = ElasticSolid(tm, wetted="xmax", clamped="xmin", prescribed={"xmax": lambda t: v0}, **MAT)
    dt = 0.9 * s.stable_dt()
    for _ in range(300):
        s.advance(dt)
    x, v = s.surface_state()
    X = s.surface_reference
    assert np.allclose(x - X, v0 * s.time, rtol=0, atol=1e-15)
    assert np.allclose(v, v0)
    # clamped nodes never move; the clamp pulls back on the bar
    u = s.u.x.array.reshape(-1, 2)[: s.n_own]
    left = np.isclose(s.X0[: s.n_own, 0], 0.0)
    assert np.all(u[left] == 0.0)
    assert s.reaction("xmin")[0] < 0


def test_rollers_fix_only_their_axis():
    tm = plate_mesh(1.0, 0.05, 0.1, 0.025, width=0.1)
    s = ElasticSolid(
        tm,
        wetted="top",
        clamped="left",
        rollers={"front": 1, "back": 1},
        gravity=[0.0, 0.0, -9.81],
        **MAT,
    )
    dt = 0.9 * s.stable_dt()
    for _ in range(200):
        s.advance(dt)
    u = s.u.x.array.reshape(-1, 3)[: s.n_own]
    X = s.X0[: s.n_own]
    side = np.isclose(X[:, 1], 0.0) | np.isclose(X[:, 1], 0.1)
    free = ~np.isclose(X[:, 0], 0.0)
    assert np.all(u[side, 1] == 0.0)
    assert np.abs(u[side & free, 2]).max() > 0  # the sides still sag


def test_damping_reported_only_when_on(caplog):
    tm = box_mesh([0, 0], [1.0, 0.1], [4, 1])
    off = ElasticSolid(tm, wetted="ymax", clamped="xmin", **MAT)
    assert off.notes == [] and "damping=off" in off.describe()
    on = ElasticSolid(tm, wetted="ymax", clamped="xmin", damping=500.0, **MAT)
    assert any("damping ON" in n and "500" in n for n in on.notes)
    assert "damping=500 1/s" in on.describe()
    assert on.summary()["damping_1_s"] == 500.0


def test_variable_time_step_settles_to_same_state():
    """A smoothly varying step (as a coupler's CFL step varies) is stable and consistent.

    Note: central differences with step sizes that jump from step to step near the limit
    (random, or a periodic pattern such as n full steps and one short remainder) can be
    parametrically unstable; sub-cycle with equal sub-steps.
    """
    tm = plate_mesh(1.0, 0.05, 0.05, 0.0125)

    def settle(vary):
        s = ElasticSolid(
            tm, wetted="top", clamped=["left", "right"], gravity=[0, -9.81], damping=3000.0, **MAT
        )
        x, _ = s.surface_state()
        f = pressure_forces(x, s.surface().segments, 19620.0)
        k = 0
        while s.time < 0.01:
            s.apply_surface_forces(f)
            beta = 0.6 + 0.3 * np.sin(2 * np.pi * k / 200) if vary else 0.9
            s.advance(beta * s.stable_dt())
            k += 1
        return s.deflection_at([0.5, 0.025])

    w_const = settle(False)
    w_var = settle(True)
    assert w_var == pytest.approx(w_const, rel=1e-4)
