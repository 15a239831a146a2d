"""Each always-on guard of fluid_sph.solver triggered on purpose, its diagnosis checked.

The state is a 5 x 5 block of water at rest (Tait, no gravity: rho = rho0, P = 0, so the
rates vanish and the block stays exactly at rest); each test injects one fault into one
particle (or one step) between ``compute_rates`` and ``advance`` and checks what the guard
reports: the quantity, the step, the particle id. Each takes well under a second.
"""

from __future__ import annotations

import numpy as np
import pytest

from fluid_sph import setup
from fluid_sph.eos import EOSParams
from fluid_sph.solver import FluidConfig, FluidSolver, SimulationUnstable

DP = 0.02
RHO0 = 1000.0
LO = np.array([-0.5, -0.5])
HI = np.array([0.6, 0.6])


def _solver(x=None, **cfg):
    """A FluidSolver on a 5 x 5 block at rest in the box [LO, HI]."""
    eos = EOSParams(name="tait", rho0=RHO0, sound_speed=20.0)
    if x is None:
        x = setup.block([0.0, 0.0], [5 * DP, 5 * DP], DP)
    state = setup.at_rest(x, np.zeros((0, 2)), 1, DP, eos, 0.0, 0.0, [])
    config = FluidConfig(dim=2, dp=DP, eos=eos, gravity=0.0, domain_lo=LO, domain_hi=HI, **cfg)
    return FluidSolver(config, state)


def _steps(fluid, n):
    for _ in range(n):
        fluid.step()


def _fault_step(fluid, fault):
    """One step with ``fault(state, dt)`` applied between the rates and the advance."""
    fluid.compute_rates()
    dt = fluid.cfg.dt_scale * fluid.stable_dt()
    fault(fluid.state, dt)
    fluid.advance(dt)


def _index_of(state, pid):
    return int(np.flatnonzero(state.pid == pid)[0])


def test_block_at_rest_stays_at_rest():
    """The baseline the faults are injected into: no guard fires, nothing moves."""
    fluid = _solver()
    x0 = fluid.state.x[np.argsort(fluid.state.pid)].copy()
    _steps(fluid, 20)
    s = fluid.state
    np.testing.assert_array_equal(s.x[np.argsort(s.pid)], x0)
    assert np.all(s.rho == RHO0)


@pytest.mark.parametrize("what", ["acc", "drho"])
def test_non_finite_value(what):
    fluid = _solver()
    _steps(fluid, 3)
    target = 7

    def fault(s, dt):
        i = _index_of(s, target)
        if what == "acc":
            s.acc[i, 0] = np.nan  # -> v, x non-finite
        else:
            s.drho[i] = np.inf  # -> rho non-finite

    with pytest.raises(SimulationUnstable) as exc:
        _fault_step(fluid, fault)
    e = exc.value
    assert e.quantity == "non-finite position/velocity/density"
    assert e.step == 4 and e.particle == target
    assert e.time == pytest.approx(fluid.time)
    assert f"particle id {target}" in str(e) and "Suggestion" in str(e)


@pytest.mark.parametrize("ratio", [0.4, 2.5])
def test_density_out_of_range(ratio):
    """rho/rho0 pushed to 0.4 and 2.5, outside the default [0.5, 2.0]; the value printed is
    the particle's ratio."""
    fluid = _solver()
    _steps(fluid, 2)
    target = 12

    def fault(s, dt):
        i = _index_of(s, target)
        s.drho[i] = (ratio * RHO0 - s.rho[i]) / dt

    with pytest.raises(SimulationUnstable) as exc:
        _fault_step(fluid, fault)
    e = exc.value
    assert e.quantity == "density ratio rho/rho0"
    assert e.step == 3 and e.particle == target
    assert float(e.value.split()[0]) == pytest.approx(ratio, abs=1e-4)
    assert "allowed [0.5, 2.0]" in e.value


def test_density_range_is_the_configured_one():
    """With density_range (0.9, 1.1), rho/rho0 = 1.15 stops the run; 1.05 does not."""
    for ratio, stops in ((1.05, False), (1.15, True)):
        fluid = _solver(density_range=(0.9, 1.1))

        def fault(s, dt, ratio=ratio):
            i = _index_of(s, 3)
            s.drho[i] = (ratio * RHO0 - s.rho[i]) / dt

        if stops:
            with pytest.raises(SimulationUnstable, match="density ratio"):
                _fault_step(fluid, fault)
        else:
            _fault_step(fluid, fault)


def test_particle_leaving_the_domain():
    fluid = _solver()
    _steps(fluid, 1)
    target = 20

    def fault(s, dt):
        i = _index_of(s, target)
        s.v[i, 1] = 2.0 * (HI[1] - s.x[i, 1]) / dt  # beyond the top of the box in one step

    with pytest.raises(SimulationUnstable) as exc:
        _fault_step(fluid, fault)
    e = exc.value
    assert e.quantity == "particle left the domain"
    assert e.step == 2 and e.particle == target
    s = fluid.state
    assert s.x[_index_of(s, target), 1] > HI[1]
    assert "domain" in e.value


def test_time_step_collapse():
    """dt below dt_collapse (1e-3) times the first step stops the run; 2e-3 does not."""
    fluid = _solver()
    _steps(fluid, 1)
    dt0 = fluid._dt0
    fluid.compute_rates()
    fluid.advance(2e-3 * dt0)  # above the limit: passes
    fluid.compute_rates()
    with pytest.raises(SimulationUnstable) as exc:
        fluid.advance(5e-4 * dt0)
    e = exc.value
    assert e.quantity == "time step"
    assert e.step == 3 and e.particle is None
    assert f"{5e-4 * dt0:.3e} s" in e.value and f"initial {dt0:.3e} s" in e.value


def test_energy_growth():
    """Internal energy added to every particle beyond energy_growth (5 %) of the available
    energy stops the run; the growth reported is the energy injected.

    The block at rest has no potential energy to release, so the scale is the block's
    energy m g (z - z_min) with g = 0: the floor 1e-12 J; inject 1 J."""
    fluid = _solver()
    _steps(fluid, 2)
    s = fluid.state
    m_total = float(s.m.sum())
    e_inject = 1.0  # J

    def fault(s, dt):
        s.e += e_inject / m_total  # e^k: booked in this step's energy

    with pytest.raises(SimulationUnstable) as exc:
        _fault_step(fluid, fault)
    e = exc.value
    assert e.quantity == "total energy growth (minus external work)"
    assert e.step == 3 and e.particle is None
    assert float(e.value.split()[0]) == pytest.approx(e_inject, rel=1e-3)


def test_energy_growth_below_the_limit_passes():
    """energy_growth = 0.5 of a scale set by gravity: an injection of 0.4 x scale passes,
    0.6 x scale stops the run."""
    for frac, stops in ((0.4, False), (0.6, True)):
        fluid = _solver(energy_growth=0.5)
        fluid.cfg.gravity = 9.81  # a scale: m g (z - z_min); the block is at rest anyway
        _steps(fluid, 1)
        scale = fluid.energy_scale
        m_total = float(fluid.state.m.sum())

        def fault(s, dt, frac=frac, scale=scale, m_total=m_total):
            s.e += frac * scale / m_total

        if stops:
            with pytest.raises(SimulationUnstable, match="total energy growth"):
                _fault_step(fluid, fault)
        else:
            _fault_step(fluid, fault)


def test_initial_particle_outside_the_domain():
    x = setup.block([0.0, 0.0], [5 * DP, 5 * DP], DP)
    x[9] = [0.7, 0.01]  # beyond HI[0] = 0.6
    with pytest.raises(ValueError, match=r"fluid particle 9 at \[0\.7 +0\.01\] lies outside"):
        _solver(x=x)
