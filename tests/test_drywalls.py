"""The dry walls left out of the rates (fluid_sph.drywalls).

Tolerance: none. A dry wall has no pair, and the other entries keep their grid, their cells
and their order within a cell, so the rates, and every state after any number of steps, are
the same bit for bit with and without it (``np.array_equal``). That is also what makes the
test sensitive: one pair lost by a stale set changes a sum in its last bits at least, and
the chaos of a dam break spreads it (``test_a_set_that_is_never_found_again_changes_the_run``
shows a stale set caught).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import fsi.api as api
from fluid_sph import drywalls
from fluid_sph.neighbours import cell_index
from fluid_sph.solver import FluidConfig
from fsi.params import ParameterError

#: the state fields two runs must agree on
FIELDS = ("x", "v", "rho", "e", "p", "c", "acc", "drho", "de")


def _brute_dry(x, kind, fx, radius, axis=-1, lo=0.0, hi=0.0):
    d2 = ((x[:, None, :] - fx[None, :, :]) ** 2).sum(axis=2) if len(fx) else None
    wet = np.zeros(len(x), bool) if d2 is None else (d2 < radius * radius).any(axis=1)
    near_face = np.zeros(len(x), bool)
    if axis >= 0:
        near_face = (x[:, axis] - lo <= radius) | (hi - x[:, axis] <= radius)
    return (kind == 1) & ~wet & ~near_face


@pytest.mark.parametrize("dim", [2, 3])
def test_find_dry_is_the_brute_force_distance_test(dim):
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, (3000, dim))
    kind = rng.integers(0, 3, 3000).astype(np.int8)
    fx = rng.uniform(0.2, 0.6, (400, dim))  # walls inside, beside and far from the fluid's box
    for radius, face in ((0.05, None), (0.11, (0, 0.3, np.inf)), (0.07, (dim - 1, -np.inf, 0.8))):
        axis, lo, hi = (-1, 0.0, 0.0) if face is None else face
        dry = drywalls.find_dry(x, kind, fx, radius, axis, lo, hi)
        ref = _brute_dry(x, kind, fx, radius, axis, lo, hi)
        assert 0 < ref.sum() < (kind == 1).sum()
        assert np.array_equal(dry, ref)
    dry = drywalls.find_dry(x, kind, np.zeros((0, dim)), 0.05)  # no fluid
    assert np.array_equal(dry, kind == 1)


def test_select_keys_leaves_out_the_dry_ids_only():
    rng = np.random.default_rng(5)
    n_state, m = 900, 1000  # the rows past n_state (images, a halo) always enter
    x = rng.uniform(0, 1, (m, 3))
    pid = rng.permutation(2000)[:n_state].astype(np.int64)
    table = np.zeros(1500, np.uint8)  # ids >= 1500: never dry
    table[rng.integers(0, 1500, 700)] = 1
    origin, cell, counts = np.zeros(3), 0.1, np.array([10, 10, 10], dtype=np.int64)
    sel = np.empty(m, np.int64)
    ref = np.empty(m, np.int64)
    cell_index(x, origin, cell, counts, ref)
    keys = ref.copy()
    k = drywalls.select_keys(pid, table, n_state, keys, sel)
    dry_row = np.zeros(m, bool)
    inside = pid < 1500
    dry_row[:n_state][inside] = table[pid[inside]] == 1
    want = np.flatnonzero(~dry_row)
    assert 0 < dry_row.sum() and np.array_equal(sel[:k], want)
    assert np.array_equal(keys[:k], ref[want])


def _pair(scene, steps, skin, offset=0.0, **params):
    """Two fluids of ``scene``, dry walls left out and not, stepped ``steps`` times (the
    scene moved by ``offset`` m along x)."""
    fluids = []
    for on in (True, False):
        f = api.build_scene(scene, dry_walls=on, dry_wall_skin=skin, **params).fluid
        f.state.x[:, 0] += offset
        f.domain_lo[0] += offset
        f.domain_hi[0] += offset
        for _ in range(steps):
            f.step()
        fluids.append(f)
    return fluids


def _same(a, b):
    return all(np.array_equal(getattr(a.state, k), getattr(b.state, k)) for k in FIELDS)


@pytest.mark.parametrize(
    "scene,params,steps,skin,searches",
    [
        ("dam-break", dict(dim=2, dp=0.02, t_end=1.0), 600, 0.1, 10),
        ("dam-break", dict(dim=3, dp=0.04, t_end=1.0), 200, 0.02, 3),
        # symmetry planes: images of fluid wet the walls beside a plane (water at rest)
        ("hydrostatic-tank", dict(dim=3, dp=0.05, t_end=1.0), 60, 0.1, 1),
    ],
)
def test_the_run_is_the_same_bit_for_bit(scene, params, steps, skin, searches):
    """A small skin (a fiftieth to a tenth of the support) makes the set be found again
    many times as the front runs along the floor."""
    on, off = _pair(scene, steps, skin, **params)
    assert on._dry.count > 0 and on._dry.searches >= searches and off._dry is None
    assert _same(on, off) and on.energy == off.energy


def test_far_from_the_origin_the_margin_grows_with_the_float32_search():
    """300 m from the origin the float32 neighbour search tests against s^2 (1 + delta) with
    delta = 0.5 % (rates._search_s2, for the box and a skin beyond it): the search radius
    takes 2 delta instead of 1e-3, and the run is the same bit for bit. (What the margin
    guards, a fluid entry that moved almost a whole skin towards a left-out wall and lies
    just beyond the support, is too rare to provoke here: without the larger margin this
    run is the same too.)"""
    from fluid_sph.rates import _search_s2

    on, off = _pair("dam-break", 300, 0.1, offset=300.0, dim=2, dp=0.02, t_end=1.0)
    assert on._dry.count > 0 and _same(on, off)
    s = on.cfg.support
    big = 300.0 + 1.7  # the box's far end (the 1.6 m tank, walls included) and a skin
    delta = float(_search_s2.py_func(np.array([big, 0.0, 0.0]), 0.0, np.zeros(3), s * s)) / s**2 - 1
    assert 4e-3 < delta < 6e-3
    assert on._dry.radius == pytest.approx(s * (1 + 2 * delta) + on._dry.skin, rel=1e-4)


def test_a_set_that_is_never_found_again_changes_the_run(monkeypatch):
    """The deliberate error: the travel not booked, the first set stays while the front
    reaches walls it holds as dry; the run then differs from the one with every wall."""
    monkeypatch.setattr(drywalls.DryWalls, "book", lambda self, distance: None)
    on, off = _pair("dam-break", 600, 0.1, dim=2, dp=0.02, t_end=1.0)
    assert on._dry.searches == 1
    assert not _same(on, off)


def test_a_coupled_run_with_surface_images_and_covered_floor_is_the_same(tmp_path):
    """The column scene with both providers (surface images of the column, the floor under
    it covered): history.csv is the same byte for byte."""
    rows = []
    for on in (True, False):
        out = tmp_path / str(on)
        api.run("dam-break-column", out=out, progress=False, dp=0.03, t_end=0.12,
                surface_ghosts=True, cover_floor=True, dry_walls=on, dry_wall_skin=0.2,
                snapshot_times="none", field_interval=0.0)  # fmt: skip
        rows.append((out / "history.csv").read_bytes())
        summary = json.loads((out / "summary.json").read_text())
        assert summary["parameters"]["dry_walls"] is on
        assert (summary["dry_walls"]["left_out"] > 0) if on else summary["dry_walls"] is None
    assert rows[0] == rows[1]


def test_the_extrapolated_wall_pressure_keeps_every_wall():
    f = api.build_scene("dam-break", dim=2, dp=0.05, wall_pressure="extrapolated").fluid
    assert f._dry is None


@pytest.mark.parametrize("skin", [0.0, -0.5, 11.0, float("nan")])
def test_a_bad_skin_is_refused(skin):
    with pytest.raises(ValueError, match=r"dry_wall_skin = .* outside the allowed range \(0, 10\]"):
        FluidConfig(dim=2, dp=0.01, dry_wall_skin=skin)
    with pytest.raises(ParameterError, match="dry_wall_skin"):
        api.build_scene("dam-break", dim=2, dp=0.05, dry_wall_skin=skin)


def test_a_switch_that_is_no_bool_is_refused():
    with pytest.raises(ValueError, match="dry_walls = 'yes' must be True or False"):
        FluidConfig(dim=2, dp=0.01, dry_walls="yes")


def test_a_restored_state_finds_the_set_again():
    f = api.build_scene("dam-break", dim=2, dp=0.05, t_end=1.0).fluid
    f.step()
    assert not f._dry.stale
    f.restore_state(f.checkpoint_state())
    assert f._dry.stale


def test_moving_walls_always_stay_in():
    """The tank's far wall made a piston (kind 2) that runs at 4 m/s into the water's front:
    it starts far from the water, where a fixed wall would be left out, and meets the water
    before the end; the run is the same bit for bit."""
    runs = []
    for on in (True, False):
        f = api.build_scene("dam-break", dim=2, dp=0.02, t_end=1.0, dry_walls=on,
                            dry_wall_skin=0.1).fluid  # fmt: skip
        s = f.state
        piston = (s.kind != 0) & (s.x[:, 0] > s.x[:, 0].max() - 0.05) & (s.x[:, 1] > 0.005)
        s.kind[piston] = 2
        f.cfg.wall_velocity = lambda t: np.array([-4.0, 0.0])
        for _ in range(2000):
            f.step()
        runs.append((f, piston))
    (on, piston), (off, _) = runs
    assert on._dry.count > 0 and _same(on, off)
    assert np.any(on.state.drho[on.state.kind == 2] != 0)  # the piston met the water
    assert not np.any(on._dry.table[on.state.pid[on.state.kind == 2]])
