"""The memory order of the particles is an implementation detail the physics must not see.

The solver puts its particles in cell order only every ``sort_interval`` rates evaluations
(for memory locality) and gathers them into cell order through an index on every
evaluation. A small 3D dam break (a 6 x 4 x 8 block collapsing in a box of wall particles,
with a symmetry plane, so that images go through the indexed path too) is run for 40 steps
with the order refreshed every step, every 7 steps and never: the particles, found by id,
end where they end in the every-step run to round-off.

Tolerance: the runs differ only in the order of each particle's pair sums, i.e. by a few
ulps of the accelerations per step (1e-16 relative), amplified by the flow over 40 steps; a
wrong index (rates written to another particle, an image taking another particle's values)
moves particles by a fraction of dp at once. 1e-9 dp in position and 1e-9 of the largest
speed in velocity sit between the two by orders of magnitude.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from fluid_sph import setup
from fluid_sph.boundaries import SymmetryPlane, box_walls
from fluid_sph.eos import EOSParams
from fluid_sph.solver import FluidConfig, FluidSolver

DP = 0.02


def _run(sort_interval: int, steps: int = 40):
    eos = EOSParams(name="tait", rho0=1000.0, sound_speed=20.0)
    lo, hi = np.zeros(3), np.array([0.4, 0.12, 0.3])
    fluid = setup.block(lo, [6 * DP, 4 * DP, 8 * DP], DP)
    walls = box_walls(lo, hi, DP, 3, open_sides=("z+", "y-"))
    blocks = [(lo, np.array([6 * DP, 4 * DP, 8 * DP]))]
    state = setup.at_rest(fluid, walls, 1, DP, eos, 9.81, 0.0, blocks)
    cfg = FluidConfig(
        dim=3, dp=DP, eos=eos, gravity=9.81, symmetry=(SymmetryPlane(1, 0.0, 1),),
        domain_lo=lo - 0.1, domain_hi=hi + 0.1, sort_interval=sort_interval,
    )  # fmt: skip
    solver = FluidSolver(cfg, state)
    for _ in range(steps):
        solver.step()
    s = solver.state
    back = np.argsort(s.pid)
    return s.x[back], s.v[back]


def test_results_do_not_depend_on_the_sort_interval():
    x1, v1 = _run(1)
    vmax = np.abs(v1).max()
    assert vmax > 0.05  # the block is collapsing: the comparison sees a moving flow
    for every in (7, 0):
        x, v = _run(every)
        np.testing.assert_allclose(x, x1, rtol=0, atol=1e-9 * DP, err_msg=f"every {every}")
        np.testing.assert_allclose(v, v1, rtol=0, atol=1e-9 * vmax, err_msg=f"every {every}")


@pytest.mark.parametrize("bad", [-1, 2.5, "3"])
def test_sort_interval_must_be_a_non_negative_integer(bad):
    with pytest.raises(ValueError, match="sort_interval"):
        FluidConfig(dim=3, dp=DP, sort_interval=bad)


def test_stable_dt_from_the_rates_pass_equals_a_pass_of_its_own():
    # the solver takes max(c + |v|) and max|a| from the rates kernel's last pass instead of a
    # pass of its own: over a collapsing block with walls and symmetry images the time step
    # must be the one integrator.step_limits gives, bit for bit, and added forces (which
    # change the accelerations) must be seen
    from fluid_sph.integrator import step_limits

    eos = EOSParams(name="tait", rho0=1000.0, sound_speed=20.0)
    lo, hi = np.zeros(3), np.array([0.4, 0.12, 0.3])
    fluid = setup.block(lo, [6 * DP, 4 * DP, 8 * DP], DP)
    walls = box_walls(lo, hi, DP, 3, open_sides=("z+", "y-"))
    state = setup.at_rest(fluid, walls, 1, DP, eos, 9.81, 0.0, [(lo, np.array([6, 4, 8]) * DP)])
    cfg = FluidConfig(
        dim=3, dp=DP, eos=eos, gravity=9.81, symmetry=(SymmetryPlane(1, 0.0, 1),),
        domain_lo=lo - 0.1, domain_hi=hi + 0.1,
    )  # fmt: skip
    solver = FluidSolver(cfg, state)
    s = solver.state
    for k in range(12):
        solver.compute_rates()
        got = solver.stable_dt()
        solver._limits = None  # the pass of its own
        assert got == solver.stable_dt(), f"step {k}"
        solver.advance(cfg.dt_scale * got)
    solver.compute_rates()
    before = solver.stable_dt()
    push = np.zeros_like(s.x)
    push[s.kind == 0, 0] = 1e5 * s.m[s.kind == 0]  # enough to make |a| limit the step
    solver.add_forces(push)
    cmax, amax = step_limits(solver.velocity_k, s.acc, s.c, s.kind)
    assert solver.stable_dt() == min(
        0.25 * cfg.h / cmax, 0.25 * np.sqrt(cfg.h / amax), 0.125 * cfg.h**2 * 1000.0 / cfg.viscosity
    )
    assert solver.stable_dt() != before


def test_forces_on_a_few_particles_equal_the_dense_form():
    # the coupler passes the contact forces of the particles in contact only: the
    # accelerations must be those of the dense (N, dim) form bit for bit, walls get
    # nothing, the external power the same to rounding, and a particle listed twice gets both
    eos = EOSParams(name="tait", rho0=1000.0, sound_speed=20.0)
    lo, hi = np.zeros(3), np.array([0.4, 0.12, 0.3])
    fluid = setup.block(lo, [6 * DP, 4 * DP, 8 * DP], DP)
    walls = box_walls(lo, hi, DP, 3, open_sides=("z+",))
    cfg = FluidConfig(dim=3, dp=DP, eos=eos, gravity=9.81, domain_lo=lo - 0.1, domain_hi=hi + 0.1)
    solvers = []
    for _ in range(2):
        state = setup.at_rest(fluid, walls, 1, DP, eos, 9.81, 0.0, [(lo, np.array([6, 4, 8]) * DP)])
        solver = FluidSolver(cfg, state)
        solver.step()
        solver.compute_rates()
        solvers.append(solver)
    dense_s, sparse_s = solvers
    s = dense_s.state
    rng = np.random.default_rng(3)
    wall = int(np.flatnonzero(s.kind != 0)[0])
    idx = np.concatenate([rng.choice(np.flatnonzero(s.kind == 0), 20, replace=False), [wall]])
    f = rng.normal(size=(idx.size, 3)) * 1e-3
    dense = np.zeros_like(s.x)
    dense[idx] = f
    acc0 = s.acc.copy()
    dense_s.add_forces(dense)
    sparse_s.add_forces(f, idx)
    assert np.array_equal(dense_s.state.acc, sparse_s.state.acc)
    assert np.array_equal(sparse_s.state.acc[wall], acc0[wall])
    assert sparse_s._ext_power == pytest.approx(dense_s._ext_power, rel=1e-12, abs=1e-300)
    assert sparse_s._ext_power != 0.0
    k = idx[0]
    sparse_s.add_forces(np.vstack([f[:1], f[:1]]), np.array([k, k]))
    step = f[0] / sparse_s.state.m[k]
    assert np.allclose(sparse_s.state.acc[k] - dense_s.state.acc[k], 2 * step, rtol=1e-12)
    with pytest.raises(ValueError, match=r"forces must have shape \(2, 3\)"):
        sparse_s.add_forces(f[:3], idx[:2])


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two Numba threads")
def test_the_leapfrog_sums_do_not_depend_on_the_threads():
    """integrator.leapfrog sums its energies over fixed chunks in a fixed order: the same
    bits on one thread as on two (the state update is per particle either way), and the
    sums are those of all the particles (a chunk bound that dropped or repeated one would
    move them by far more than the round-off of 5,000 terms, the rel=1e-12 below)."""
    from fluid_sph import integrator

    rng = np.random.default_rng(6)
    n, dim = 5003, 3
    base = dict(x=rng.uniform(0, 1, (n, dim)), v=rng.standard_normal((n, dim)),
                rho=rng.uniform(990, 1010, n), e=rng.uniform(0, 300, n), m=np.full(n, 1e-3),
                acc=rng.standard_normal((n, dim)), drho=rng.standard_normal(n),
                de=rng.standard_normal(n), kind=rng.integers(0, 3, n).astype(np.int8))  # fmt: skip
    base["rho"][[17, 2600, 4999]] = 3000.0  # three suspects, in three chunks
    dt_prev, dt = 1e-4, 1.1e-4
    wall_v, g = np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, -9.81])
    out = []
    threads = numba.get_num_threads()
    try:
        for t in (1, 2):
            numba.set_num_threads(t)
            s = {k: v.copy() for k, v in base.items()}
            sums = integrator.leapfrog(
                s["x"], s["v"], s["rho"], s["e"], s["m"], s["acc"], s["drho"], s["de"],
                s["kind"], dt_prev, dt, wall_v, g, 500.0, 2000.0, np.full(dim, -1.0),
                np.full(dim, 2.0),
            )  # fmt: skip
            out.append((sums, s))
    finally:
        numba.set_num_threads(threads)
    assert out[0][0] == out[1][0]
    for k in base:
        np.testing.assert_array_equal(out[0][1][k], out[1][1][k])
    ke, pe, ue, pw, ma2, suspects, vmax = out[0][0]
    fl = base["kind"] == 0
    mw = base["kind"] == 2
    m = base["m"]
    vk = base["v"] + 0.5 * (0.5 * (dt_prev + dt)) * base["acc"]  # level k: (v^-1/2 + v^+1/2)/2
    assert ke == pytest.approx(0.5 * np.sum(m[fl, None] * vk[fl] ** 2), rel=1e-12)
    assert pe == pytest.approx(-np.sum(m[fl] * (base["x"][fl] @ g)), rel=1e-12)
    assert ue == pytest.approx(np.sum(m * base["e"]), rel=1e-12)
    assert pw == pytest.approx(-np.sum(m[mw] * (base["acc"][mw] @ wall_v)), rel=1e-12)
    assert ma2 == pytest.approx(np.sum(m[fl, None] * base["acc"][fl] ** 2), rel=1e-12)
    assert suspects == 3
    # the largest fluid speed of the new half-step velocity (drywalls' travel bound)
    v_new = base["v"] + 0.5 * (dt_prev + dt) * base["acc"]
    assert vmax == np.sqrt((v_new[fl] ** 2).sum(axis=1).max())
