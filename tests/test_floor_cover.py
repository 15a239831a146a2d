"""Walls that a solid covers, and tension-free walls (FluidSolver.set_cover_provider,
FluidConfig.wall_tension).

The floor's boundary particles under a column are inside the solid: the cover provider
leaves them out of every sum. A covered wall must act exactly as if it were not there
(the sums are the same to round-off, 1e-12 of their scale: only the order of additions
differs), and while covered it is held at the EOS rest state (P = 0), so that it comes out
from under a moving solid as a dry floor. With ``wall_tension=False`` a wall
particle's pressure is floored at 0; a fluid particle's is not.
"""

import numpy as np
import pytest

import fsi
from fluid_sph import boundaries, setup
from fluid_sph.eos import EOSParams
from fluid_sph.solver import FluidConfig, FluidSolver
from fsi.scenes import columns

DP = 0.02


def _tank(dim, drop=None, **cfg):
    """Water 0.2 m deep on a floor of 2 layers, open top; ``drop``: a mask of walls to
    leave out of the state altogether."""
    lo = np.zeros(dim)
    hi = np.array([0.4, 0.2] if dim == 2 else [0.4, 0.16, 0.2])
    fx = setup.block(lo, hi, DP)
    wx = boundaries.box_walls(lo, hi, DP, 2, open_sides=("y+",) if dim == 2 else ("z+",))
    if drop is not None:
        wx = wx[~drop(wx)]
    eos = EOSParams(name="tait", sound_speed=20.0)
    state = setup.at_rest(fx, wx, 1, DP, eos, 9.81, 0.0, [(lo, hi)])
    rng = np.random.default_rng(3)
    fl = state.kind == 0
    state.x[fl] += rng.uniform(-0.2, 0.2, size=state.x[fl].shape) * DP  # not a lattice
    state.v[fl] = rng.uniform(-0.5, 0.5, size=state.v[fl].shape)
    box = (lo - 0.1, hi + 0.3)
    return FluidSolver(FluidConfig(dim=dim, dp=DP, eos=eos, domain_lo=box[0],
                                   domain_hi=box[1], threads=1, **cfg), state)  # fmt: skip


def _under_patch(x):
    """Floor walls under the patch 0.12 < x < 0.26 (the footprint of a 'column')."""
    up = x[:, -1] if x.shape[1] == 2 else x[:, 2]
    return (x[:, 0] > 0.12) & (x[:, 0] < 0.26) & (up < 0.0)


def _by_id(solver, field):
    s = solver.state
    order = np.argsort(s.pid, kind="stable")
    return getattr(s, field)[order], s.kind[order], s.x[order]


@pytest.mark.parametrize("dim", [2, 3])
def test_a_covered_wall_enters_no_sum(dim):
    """Rates with the patch's walls covered equal the rates with those walls removed."""
    covered = _tank(dim)
    covered.set_cover_provider(lambda x, kind: (kind != 0) & _under_patch(x))
    removed = _tank(dim, drop=_under_patch)
    covered.compute_rates()
    removed.compute_rates()
    assert covered.covered_walls > 0
    a_c, k_c, x_c = _by_id(covered, "acc")
    a_r, k_r, _ = _by_id(removed, "acc")
    # fluid particles come first in both states, with the same ids
    nf = int(np.count_nonzero(k_c == 0))
    assert nf == int(np.count_nonzero(k_r == 0))
    scale = np.abs(a_r[:nf]).max()
    np.testing.assert_allclose(a_c[:nf], a_r[:nf], rtol=0, atol=1e-12 * scale)
    for field in ("drho", "de"):
        f_c = _by_id(covered, field)[0][:nf]
        f_r = _by_id(removed, field)[0][:nf]
        np.testing.assert_allclose(f_c, f_r, rtol=0, atol=1e-12 * np.abs(f_r).max())
    # the covered walls' density does not evolve; the walls beside them do
    drho_c = _by_id(covered, "drho")[0]
    under = (k_c != 0) & _under_patch(x_c)
    assert np.all(drho_c[under] == 0.0)
    assert np.any(drho_c[(k_c != 0) & ~under] != 0.0)


def test_a_wall_uncovered_again_starts_at_rest():
    """A wall pressed when the solid reached it comes out from under it at P = 0.

    With its density frozen instead, the floor that a moving column had pressed at its
    leading face came out behind the rear face still pressed and pushed the water there
    onto the column (tolerance: Newton's 1e-13 rho0 in the EOS inversion, 4e-8 Pa here).
    """
    fluid = _tank(2, wall_tension=False)
    s = fluid.state
    rho0 = fluid.cfg.eos.rho0
    s.rho[(s.kind != 0) & _under_patch(s.x)] = 1.02 * rho0  # pressed by the leading face
    fluid.update_eos()
    assert s.p[(s.kind != 0) & _under_patch(s.x)].min() > 100.0
    on = {"cover": True}

    def provider(x, kind):
        return (kind != 0) & _under_patch(x) if on["cover"] else np.zeros(0, np.int64)

    fluid.set_cover_provider(provider)
    fluid.compute_rates()
    under = (s.kind != 0) & _under_patch(s.x)
    np.testing.assert_allclose(s.p[under], 0.0, atol=1e-6)
    np.testing.assert_allclose(s.rho[under], rho0, rtol=1e-12)
    on["cover"] = False  # the solid has passed
    fluid.compute_rates()
    under = (s.kind != 0) & _under_patch(s.x)
    assert fluid.covered_walls == 0
    np.testing.assert_allclose(s.p[under], 0.0, atol=1e-6)
    assert np.any(s.drho[under] != 0.0)  # back in the sums, from rest


def test_cover_provider_may_not_cover_fluid():
    fluid = _tank(2)
    fluid.set_cover_provider(lambda x, kind: np.flatnonzero(kind == 0)[:3])
    with pytest.raises(ValueError, match="fluid"):
        fluid.compute_rates()


def test_tension_free_walls_floor_the_wall_pressure_only():
    """wall_tension=False: expanded walls read p = 0; expanded fluid keeps p < 0."""
    fluid = _tank(2, wall_tension=False)
    s = fluid.state
    s.rho[:] = 0.99 * fluid.cfg.eos.rho0  # tension everywhere (Tait: p < 0 below rho0)
    fluid.update_eos()
    assert np.all(s.p[s.kind != 0] == 0.0)
    assert np.all(s.p[s.kind == 0] < 0.0)
    with_tension = _tank(2)
    with_tension.state.rho[:] = s.rho
    with_tension.update_eos()
    assert np.all(with_tension.state.p < 0.0)


def test_the_floor_cover_moves_with_the_column():
    """moving-column: the covered walls are the floor particles inside the outline at the
    column's current position, before and after it has moved."""
    sc = fsi.api.build_scene("moving-column", dp=0.025, snapshot_times="none")
    provider = sc.fluid._cover_provider
    assert provider is not None
    s = sc.fluid.state
    polygon = columns.outline(sc.params, (sc.params["x_start"], 0.15))

    def expected(shift):
        inside = columns.outside_distance(s.x[:, :2], polygon + [shift, 0.0]) < 0.0
        return np.flatnonzero((s.kind != 0) & inside & (s.x[:, 2] < 0.0))

    first = np.sort(provider(s.x, s.kind))
    np.testing.assert_array_equal(first, expected(0.0))
    assert first.size > 0
    x0 = sc.solid.surface_state()[0][:, 0].mean()
    t = 0.0
    while t < 0.4:  # past the ramp: about 0.19 m along x
        sc.solid.advance(1e-3)
        t += 1e-3
    shift = sc.solid.surface_state()[0][:, 0].mean() - x0
    assert shift > 0.1
    moved = np.sort(provider(s.x, s.kind))
    np.testing.assert_array_equal(moved, expected(shift))
    assert not np.array_equal(moved, first)


def test_column_scenes_switch_the_cover_off():
    sc = fsi.api.build_scene("dam-break-column", dp=0.03, snapshot_times="none",
                             cover_floor=True)  # fmt: skip
    assert sc.fluid._cover_provider is not None
    sc = fsi.api.build_scene("dam-break-column", dp=0.03, snapshot_times="none",
                             cover_floor=False)  # fmt: skip
    assert sc.fluid._cover_provider is None


def test_moving_column_force_does_not_grow_with_the_sound_speed(tmp_path):
    """The driven cylinder at Mach <= 0.06 must not feel the artificial sound speed.

    With walls that pull, the floor the column sweeps bare pulled the water at its foot
    into the faces and the mean force over the constant-speed phase grew with C (measured
    here: x1.70 from speed factor 5 to 20; x2.7 from C = 24 to 96 m/s at dp 0.02 m). With
    the scene's tension-free walls the measured change is 6-13 % (dp 0.015-0.025 m): the
    bound of 25 % is twice the largest of those.
    """
    force = {}
    for factor in (5, 20):
        res = fsi.run(
            "moving-column", out=tmp_path / f"c{factor}", progress=False, dp=0.025,
            t_end=0.5, speed_factor=factor, snapshot_times="none", field_interval=0.0,
        )  # fmt: skip
        assert res.ok
        h = res.history
        force[factor] = float(np.mean(h["fx_N"][h["t"] >= 0.35]))
    assert force[5] < -5.0  # the water resists the column
    assert abs(force[20] / force[5] - 1.0) < 0.25, force


# ------------------------------------------------------------ extrapolated wall pressure


def test_extrapolated_walls_carry_the_hydrostatic_pressure():
    """wall_pressure='extrapolated' at rest: every wet wall particle of the floor and the
    sides reads rho0 g (H - z_w), the hydrostatic pressure at its own depth (Adami et al.
    2012, eq 27). Tolerance 1 % of rho0 g H: the fluid's densities differ from rho0 by
    p / C^2 (1 % at the bed with C = 20 m/s); without the gravity term a floor particle
    would be short by rho0 g (z_f - z_w) ~ rho0 g dp, 10 % of rho0 g H here."""
    fluid = _tank(2, wall_pressure="extrapolated")
    s = fluid.state
    s.v[:] = 0.0
    s.x[s.kind == 0] = setup.block(np.zeros(2), np.array([0.4, 0.2]), DP)  # the lattice
    fluid.compute_rates()
    H, rho0, g = 0.2, fluid.cfg.eos.rho0, 9.81
    wall = np.flatnonzero(s.kind != 0)
    # wet walls: a fluid particle within one support
    fl = s.x[s.kind == 0]
    d2 = ((s.x[wall, None, :] - fl[None, :, :]) ** 2).sum(axis=2).min(axis=1)
    wet = wall[d2 < fluid.cfg.support**2]
    dry = wall[d2 >= fluid.cfg.support**2]
    assert wet.size > 50 and dry.size > 0
    expected = rho0 * g * (H - s.x[wet, 1])
    np.testing.assert_allclose(s.p[wet], expected, rtol=0, atol=0.01 * rho0 * g * H)
    assert np.all(s.p[dry] == 0.0)  # no fluid near: nothing to push


def test_extrapolated_walls_are_refused_over_ranks():
    from fluid_sph.distributed import DistributedFluid

    class OneRank:
        rank, size = 0, 2

    with pytest.raises(ValueError, match="wall_pressure"):
        DistributedFluid(_tank(2, wall_pressure="extrapolated"), OneRank())


@pytest.mark.parametrize("bad", [{"wall_tension": "no"}, {"wall_pressure": "adami"}])
def test_bad_wall_settings_are_refused(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        FluidConfig(dim=2, dp=DP, **bad)
