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
