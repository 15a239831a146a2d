"""The fluid divided over MPI ranks (fluid_sph.distributed): halos, migration, guards.

The ``mpi``-marked tests run under ``mpiexec -n 2`` (launched by ``test_two_ranks``), the
``mpi3``-marked ones under ``mpiexec -n 3`` (``test_three_ranks``: the outer slabs are no
partners, so the point-to-point exchanges are tested where they differ from an alltoall); each
compares the two-rank fluid with the same fluid on one process (built on every rank from
the same scene, stepped with COMM_SELF semantics: a plain FluidSolver).

Tolerances: the two runs do the same arithmetic except for the order of the terms in each
particle's sums (a rank adds its halo neighbours after its own; the serial solver adds
them in cell order) and of the global energy sums. One evaluation differs by round-off,
a few 1e-16 of the terms' magnitudes; 1e-12 of the largest rate leaves four orders of
margin and fails for any missing neighbour (one neighbour is ~1e-2 of a sum). Over a few
hundred steps of a dam break, round-off grows but stays far below 1e-9 of the state's
magnitudes (measured: 0 to 6e-17 over 200 steps in 2D, 100 in 3D).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fsi.api as api
from fluid_sph.distributed import DistributedFluid, GlobalView, SlabDecomposition, balanced_cuts
from fluid_sph.solver import SimulationUnstable


def _world():
    from mpi4py import MPI

    w = MPI.COMM_WORLD
    if w.size == 1:
        pytest.skip("runs under mpiexec -n 2 (test_two_ranks)")
    return w


def _by_pid(pid, *arrays):
    order = np.argsort(pid, kind="stable")
    return [a[order] for a in arrays]


def _jittered(dim, dp):
    """A dam-break fluid with its water particles moved by up to 0.25 dp (the same on every
    rank): off the lattice, pairs occur at every distance up to the support, so a halo that
    misses any part of the band loses pairs."""
    fluid = api.build_scene("dam-break", dim=dim, dp=dp, t_end=0.1).fluid
    s = fluid.state
    fl = s.kind == 0
    rng = np.random.default_rng(7)
    s.x[fl] += rng.uniform(-0.25 * dp, 0.25 * dp, size=s.x[fl].shape)
    return fluid


@pytest.mark.mpi
@pytest.mark.parametrize("dim,dp", [(2, 0.02), (3, 0.04)])
def test_halo_sums_equal_serial_sums(dim, dp):
    """One rates evaluation of a jittered dam break: every particle's acc, drho and de on two
    ranks against the serial solver's on the whole set, the cut through the water
    (tolerance: module docstring), and the halo's membership (a halo 5 % narrower than the
    support fails there)."""
    world = _world()
    serial = _jittered(dim, dp)
    s = serial.state
    cut = float(np.median(s.x[s.kind == 0, 0]))  # through the water, not the bare floor
    dist = DistributedFluid(_jittered(dim, dp), world, cuts=[cut], threads=1)
    assert 0 < dist.n_local < serial.state.n
    serial.compute_rates()
    dist.compute_rates()
    # the halo is every other rank's particle within one support of this rank's slab
    lo, hi = dist.decomp.bounds(world.rank)
    a, w = s.x[:, 0], serial.cfg.support
    theirs = dist.decomp.owner(s.x) != world.rank
    expected = int(np.count_nonzero(theirs & (a >= lo - w) & (a < hi + w)))
    assert dist.halo_last == expected > 0 and dist.halo_evaluations == 1
    g = world.allgather(
        (dist.state.pid, dist.state.acc.copy(), dist.state.drho.copy(), dist.state.de.copy())
    )
    pid = np.concatenate([p[0] for p in g])
    acc, drho, de = (np.concatenate([p[k] for p in g]) for k in (1, 2, 3))
    assert np.array_equal(np.sort(pid), np.arange(serial.state.n))
    acc, drho, de = _by_pid(pid, acc, drho, de)
    s = serial.state
    ref_acc, ref_drho, ref_de = _by_pid(s.pid, s.acc, s.drho, s.de)
    for got, ref in ((acc, ref_acc), (drho, ref_drho), (de, ref_de)):
        scale = max(np.abs(ref).max(), 1e-30)
        assert np.abs(got - ref).max() <= 1e-12 * scale


@pytest.mark.mpi
def test_the_halo_posted_before_the_local_passes_is_the_one_sent_after_them():
    """After 31 steps of a 2D dam break (velocities, accelerations and the last dt
    nonzero), the halo that leaves before the sort and EOS, whose predicted velocity and
    EOS the receiver takes, holds the same entries with the same fields, bit for bit, as
    the one sent after them (as with surface images); and both take one message a
    partner."""
    world = _world()
    fluid = api.build_scene("dam-break", dim=2, dp=0.02, t_end=1.0).fluid
    fluid.cfg.wall_tension = False  # the walls' pressure floored at 0 (checked below)
    dist = DistributedFluid(fluid, world, threads=1)
    for _ in range(31):  # the two evaluations below, 32 and 33, reorder no particle
        dist.step()
    assert dist.local.rate_evaluations % dist.cfg.sort_interval not in (0, 9)
    batches = {}
    provider = dist._halo
    names = ("x", "v", "rho", "p", "c", "m", "kind")

    def keep(*args):
        b = provider(*args)  # views of the receive buffer, which the next exchange reuses
        batches[mode] = dataclasses.replace(b, **{f: getattr(b, f).copy() for f in names})
        return b

    dist.local.set_halo_provider(keep)
    spy = _SpyComm(world)
    dist.comm = spy
    mode = "early"
    assert dist._sends_early()
    acc = dist.state.acc.copy()  # the predicted velocity's: the evaluation rewrites it
    # walls expanded a little: their EOS pressure is negative, which the walls' clamp
    # (no wall tension) must take to 0 on the receiver as on the sender
    assert not dist.local.cfg.wall_tension
    dist.state.rho[dist.state.kind != 0] *= 0.995
    dist.compute_rates()
    mode = "late"
    dist._sends_early = lambda: False
    dist.state.acc[:] = acc
    dist.compute_rates()
    assert [d for t, d, _ in spy.sends] == [1 - world.rank] * 2
    early, late = batches["early"], batches["late"]
    assert early.n == late.n > 0
    assert np.any(early.v != 0) and dist.local._dt_prev > 0
    assert np.any((early.kind != 0) & (early.p == 0.0))
    oe, ol = (np.lexsort(b.x.T) for b in (early, late))
    for name in names:
        a, b = getattr(early, name)[oe], getattr(late, name)[ol]
        assert a.dtype == b.dtype and np.array_equal(a, b), name


@pytest.mark.mpi
@pytest.mark.parametrize("dim,dp,steps", [(2, 0.02, 200), (3, 0.04, 60)])
def test_steps_match_serial(dim, dp, steps):
    """A dam break stepped on two ranks ends where the serial one does (same dt every step,
    state to 1e-9 of its magnitudes: module docstring)."""
    world = _world()
    serial = api.build_scene("dam-break", dim=dim, dp=dp, t_end=1.0).fluid
    fluid = api.build_scene("dam-break", dim=dim, dp=dp, t_end=1.0).fluid
    dist = DistributedFluid(fluid, world, threads=1)  # the serial solver runs 1 thread here
    for _ in range(steps):
        dt_s = serial.step()
        dt_d = dist.step()
        assert dt_d == pytest.approx(dt_s, rel=1e-12)
    assert dist.time == pytest.approx(serial.time, rel=1e-12)
    # gauges see every rank's particles through GlobalView, field by field, in id order
    view = GlobalView(dist)
    g = view.state
    s = serial.state
    x, v, rho, kind = _by_pid(s.pid, s.x, s.v, s.rho, s.kind)
    assert g.n == s.n and view.n_fluid == serial.n_fluid and view.time == dist.time
    assert np.array_equal(g.pid, np.sort(s.pid)) and np.array_equal(g.kind, kind)
    for got, ref in ((g.x, x), (g.v, v), (g.rho, rho)):
        assert np.abs(got - ref).max() <= 1e-9 * max(np.abs(ref).max(), 1e-30)
    e_ser = sum(serial.energy)
    assert sum(dist.energy) == pytest.approx(e_ser, rel=1e-12)


@pytest.mark.mpi
def test_migration_loses_and_duplicates_nothing():
    """Over a 2D dam break whose front crosses the cut, with a low rebalance threshold (the
    cuts move often): after every step the ranks together hold each particle id exactly
    once, and particles did migrate and the cuts did move."""
    world = _world()
    fluid = api.build_scene("dam-break", dim=2, dp=0.03, t_end=1.0).fluid
    n = fluid.state.n
    dist = DistributedFluid(fluid, world, rebalance_threshold=0.01, rebalance_interval=5)
    start = world.allgather(np.sort(dist.state.pid))
    cuts0 = dist.decomp.cuts.copy()
    while dist.time < 0.3:  # the front runs ~0.5 m past the first cut
        dist.step()
        ids = np.concatenate(world.allgather(dist.state.pid))
        assert ids.size == n
        assert np.array_equal(np.sort(ids), np.arange(n))
        # every particle lies in its owner's slab after the migration
        assert np.all(dist.decomp.owner(dist.state.x) == world.rank)
    now = world.allgather(np.sort(dist.state.pid))
    moved = sum(np.setdiff1d(a, b).size for a, b in zip(now, start, strict=True))
    assert moved > 0
    assert dist.rebalances > 0
    assert not np.allclose(dist.decomp.cuts, cuts0)
    # the summary splits the communication time: the halo and the migration are parts of it
    summ = dist.summary()
    comm = summ["communication_time_s_max_rank"]
    assert 0 < summ["halo_time_s_max_rank"] <= comm
    assert 0 < summ["migration_time_s_max_rank"] <= comm


@pytest.mark.mpi
@pytest.mark.parametrize("dim,dp,steps,skin", [(2, 0.02, 400, 0.05), (3, 0.04, 250, 0.01)])
def test_dry_walls_left_out_on_two_ranks_change_nothing(dim, dp, steps, skin):
    """The dry walls (fluid_sph.drywalls) over ranks: each rank's set tested against its own
    fluid, the walls near its slab's faces kept, the travel bounded over every rank's
    fluid, and the cuts moving often (each move finds the set again). With a small skin the
    run is the same bit for bit as with every wall in (tolerance none: test_drywalls)."""
    world = _world()
    runs = []
    for on in (True, False):
        fluid = api.build_scene("dam-break", dim=dim, dp=dp, t_end=1.0, dry_walls=on,
                                dry_wall_skin=skin).fluid  # fmt: skip
        dist = DistributedFluid(fluid, world, threads=1, rebalance_threshold=0.01,
                                rebalance_interval=25)  # fmt: skip
        for _ in range(steps):
            dist.step()
        runs.append(dist)
    on, off = runs
    assert on.local._dry.count > 0 and off.local._dry is None
    assert on.rebalances == off.rebalances > 0
    searches = world.allgather(on.local._dry.searches)
    assert min(searches) > on.rebalances + 1  # by the travel too, not only the cuts
    for name in ("x", "v", "rho", "e", "acc"):
        a, b = (v.gather_to_root([name]) for v in runs)
        if world.rank == 0:
            assert np.array_equal(a[name], b[name]), name
    assert on.energy == off.energy


@pytest.mark.mpi
def test_an_entry_outside_its_slab_stops_every_rank():
    """A particle moved by hand into the other rank's slab, past the halo band, between two
    steps (nothing in a run does this: the migration puts every particle in its owner's
    slab): its pairs with that rank's particles beyond the band would be lost, so both ranks
    stop at the step's shared verdict, naming the rank and the coordinate (a hang would time
    the launcher out)."""
    world = _world()
    dist = DistributedFluid(
        api.build_scene("dam-break", dim=2, dp=0.03, t_end=1.0).fluid, world, threads=1
    )
    dist.step()
    w, _ = dist._reach()
    if world.rank == 0:
        i = int(np.flatnonzero(dist.state.kind == 0)[0])
        dist.state.x[i] = (dist.decomp.cuts[0] + 2.0 * w, 0.55)  # in the air
    with pytest.raises(RuntimeError, match=r"rank 0 failed: .*beyond its slab"):
        dist.step()


class _SpyComm:
    """A communicator that records the point-to-point destinations (tag, rank, whether
    something was sent; pickled objects and raw buffers alike) and counts the alltoall
    calls, passing everything on."""

    def __init__(self, comm):
        self._comm = comm
        self.sends = []
        self.alltoalls = 0

    def isend(self, obj, dest, tag):
        n = 0 if obj is None else obj.n if hasattr(obj, "n") else len(obj)
        self.sends.append((tag, dest, n > 0))
        return self._comm.isend(obj, dest=dest, tag=tag)

    def Isend(self, buf, dest, tag):
        self.sends.append((tag, dest, np.asarray(buf).size > 0))
        return self._comm.Isend(buf, dest=dest, tag=tag)

    def alltoall(self, objs):
        self.alltoalls += 1
        return self._comm.alltoall(objs)

    def __getattr__(self, name):
        return getattr(self._comm, name)


def _world3():
    w = _world()
    if w.size != 3:
        pytest.skip("runs under mpiexec -n 3 (test_three_ranks)")
    return w


@pytest.mark.mpi3
def test_three_slabs_exchange_with_their_neighbours_only_and_match_serial():
    """Three slabs along a 2D dam break: the outer ranks are no partners (the middle slab
    is wider than the halo's reach), every halo and migration message goes to a neighbour
    (no alltoall between rebalances), particles do migrate, and after 600 steps the state
    is the serial one (tolerance: module docstring)."""
    from fluid_sph.distributed import _HALO_TAG, _MIGRATE_TAG

    world = _world3()
    serial = api.build_scene("dam-break", dim=2, dp=0.03, t_end=1.0).fluid
    fluid = api.build_scene("dam-break", dim=2, dp=0.03, t_end=1.0).fluid
    dist = DistributedFluid(fluid, world, threads=1, rebalance_interval=10**6)
    w, e = dist._reach()
    assert np.diff(dist.decomp.cuts)[0] >= w + e
    expected = [[True, True, False], [True, True, True], [False, True, True]][world.rank]
    assert dist._partner_mask().tolist() == expected
    spy = _SpyComm(world)
    dist.comm = spy
    for _ in range(600):
        assert dist.step() == pytest.approx(serial.step(), rel=1e-12)
    assert spy.alltoalls == 0
    neighbours = {q for q in (world.rank - 1, world.rank + 1) if 0 <= q < 3}
    for tag in (_HALO_TAG, _MIGRATE_TAG):
        dests = [d for t, d, _ in spy.sends if t == tag]
        assert set(dests) == neighbours and len(dests) == 600 * len(neighbours)
    migrated = world.allreduce(sum(sent for t, _, sent in spy.sends if t == _MIGRATE_TAG))
    assert migrated > 0
    g = GlobalView(dist).state
    s = serial.state
    x, v, rho = _by_pid(s.pid, s.x, s.v, s.rho)
    assert np.array_equal(g.pid, np.arange(s.n))
    for got, ref in ((g.x, x), (g.v, v), (g.rho, rho)):
        assert np.abs(got - ref).max() <= 1e-9 * max(np.abs(ref).max(), 1e-30)


@pytest.mark.mpi3
def test_a_jump_beyond_the_partners_takes_the_general_exchange():
    """A particle of rank 0 placed in rank 2's slab (no partner of rank 0) just before the
    leap-frog: the flag in the energies' reduction sends every rank through one alltoall,
    the particle arrives on rank 2, nothing is lost or duplicated, and the run goes on."""
    world = _world3()
    fluid = api.build_scene("dam-break", dim=2, dp=0.03, t_end=1.0).fluid
    n = fluid.state.n
    dist = DistributedFluid(fluid, world, threads=1, rebalance_interval=10**6)
    assert not dist._partner_mask()[2 - world.rank] or world.rank == 1
    dist.step()
    spy = _SpyComm(world)
    dist.comm = spy
    dist.compute_rates()
    dt = dist.cfg.dt_scale * dist.stable_dt()
    pid = None
    if world.rank == 0:
        i = int(np.flatnonzero(dist.state.kind == 0)[0])
        pid = int(dist.state.pid[i])
        lo, hi = dist.decomp.bounds(2)
        dist.state.x[i] = (lo + 0.25, 0.55)  # in the air over the dry floor
        dist.state.v[i] = 0.0
    pid = world.bcast(pid, root=0)
    dist.advance(dt)
    assert spy.alltoalls == 1
    ids = np.concatenate(world.allgather(dist.state.pid))
    assert np.array_equal(np.sort(ids), np.arange(n))
    assert (pid in dist.state.pid) == (world.rank == 2)
    for _ in range(5):
        dist.step()
    assert np.all(dist.decomp.owner(dist.state.x) == world.rank)


@pytest.mark.mpi
def test_failure_on_one_rank_stops_both():
    """A NaN on rank 1 only: both ranks raise the same diagnosis, naming rank 1 (a hang
    would time the launcher out)."""
    world = _world()
    dist = DistributedFluid(api.build_scene("dam-break", dim=2, dp=0.02, t_end=1.0).fluid, world)
    dist.step()
    if world.rank == 1:
        dist.state.v[0, 0] = np.nan
    with pytest.raises(SimulationUnstable) as info:
        for _ in range(3):
            dist.step()
    assert info.value.rank == 1
    assert "non-finite" in info.value.quantity
    verdicts = world.allgather((info.value.step, info.value.particle))
    assert verdicts[0] == verdicts[1]


@pytest.mark.mpi
def test_threads_do_not_oversubscribe():
    import os

    world = _world()
    dist = DistributedFluid(api.build_scene("dam-break", dim=2, dp=0.02, t_end=1.0).fluid, world)
    cores = len(os.sched_getaffinity(0))
    assert dist._threads >= 1
    assert dist._threads * world.size <= max(cores, world.size)
    assert dist.summary()["threads_per_rank"] == dist._threads


@pytest.mark.mpi
@pytest.mark.parametrize("dim,dp", [(2, 0.02), (3, 0.04)])
def test_cuts_balance_the_cost(dim, dp):
    """The automatic cuts give each rank the same cost (fluid 1, boundary particle
    BOUNDARY_WEIGHT) to within one lattice plane of particles, the granularity of a cut
    through a lattice: the heaviest plane across the axis (in 3D at dp 0.04 m, 120 water
    particles: 14 % of a rank's share)."""
    world = _world()
    full = api.build_scene("dam-break", dim=dim, dp=dp, t_end=1.0).fluid
    s = full.state
    dist = DistributedFluid(api.build_scene("dam-break", dim=dim, dp=dp, t_end=1.0).fluid, world)
    weight = dist._cost(s.kind)
    _, plane = np.unique(np.round(s.x[:, dist.axis], 9), return_inverse=True)
    heaviest = np.bincount(plane, weights=weight).max()
    load = dist.loads()
    assert load.sum() == pytest.approx(weight.sum(), rel=1e-12)
    assert load.max() - load.mean() <= heaviest


@pytest.mark.mpi
def test_cuts_without_a_comm_are_those_of_the_ranks():
    # bench_mpi.py --alone splits the whole set in one process: balanced_cuts(None, all,
    # ranks=R) must give the cuts R ranks holding shares of it compute together
    world = _world()
    rng = np.random.default_rng(7)
    coord = rng.uniform(0.0, 1.6, 20_000)
    weight = np.where(rng.random(coord.size) < 0.4, 1.0, 0.45)
    share = slice(world.rank, None, world.size)
    got = balanced_cuts(world, coord[share], weight=weight[share])
    ref = balanced_cuts(None, coord, weight=weight, ranks=world.size)
    np.testing.assert_array_equal(got, ref)
    assert got.shape == (world.size - 1,)


def test_slab_owner_and_bounds():
    """On one rank the cuts are empty; the slab owner follows the cuts (serial check of the
    pieces the mpi tests rely on)."""
    from mpi4py import MPI

    assert balanced_cuts(MPI.COMM_SELF, np.linspace(0, 1, 100)).size == 0
    # without a comm: R given, and uniform weights cut at the median to within one bin
    c = balanced_cuts(None, np.linspace(0, 1, 10_001), bins=1000, ranks=2)
    assert c.shape == (1,) and abs(c[0] - 0.5) <= 1.0 / 1000
    with pytest.raises(ValueError, match="ranks"):
        balanced_cuts(None, np.linspace(0, 1, 100))
    d = SlabDecomposition(0, np.array([0.25, 0.5]))
    x = np.array([[0.0, 0.0], [0.25, 0.0], [0.49, 0.0], [0.7, 0.0]])
    assert d.owner(x).tolist() == [0, 1, 1, 2]
    assert d.bounds(0) == (-np.inf, 0.25) and d.bounds(2) == (0.5, np.inf)


@pytest.mark.parametrize("n_cuts,rank", [(0, 0), (1, 0), (1, 1), (3, 1), (5, 4)])
def test_owners_in_one_pass_are_the_slabs_owners(n_cuts, rank):
    """distributed._owners gives the rows that leave in increasing order, with
    SlabDecomposition.owner's ranks for them (coordinates on the cuts included), and the
    far flag exactly when one goes to a rank outside the partner mask."""
    from fluid_sph.distributed import _owners

    rng = np.random.default_rng(n_cuts + rank)
    cuts = np.sort(rng.uniform(0.1, 0.9, n_cuts))
    x = rng.uniform(0.0, 1.0, (2000, 3))
    x[:n_cuts, 1] = cuts  # on a cut: the slab above it
    dec = SlabDecomposition(1, cuts)
    ref = dec.owner(x)
    partners = np.abs(np.arange(n_cuts + 1) - rank) <= 1
    leaving, to, far = _owners(x, 1, cuts, rank, partners)
    assert np.array_equal(leaving, np.flatnonzero(ref != rank))
    assert np.array_equal(to, ref[leaving])
    assert far == bool(np.any(~partners[ref]))
    if n_cuts >= 3:
        assert far  # some rows lie two or more slabs away
    only_near = np.flatnonzero(partners[ref])
    assert not _owners(x[only_near], 1, cuts, rank, partners)[2]


@pytest.mark.parametrize("dim,bands", [(2, 0), (3, 1), (3, 2)])
def test_halo_rows_selected_in_one_pass_and_packed_field_by_field(dim, bands):
    """distributed._halo_select gives the entries' range along the axis and, for every
    band, exactly the entries inside it (lower bound included) in index order; the message
    of _halo_pack gives back, through _halo_fields, each field of those entries bit for
    bit."""
    from fluid_sph.distributed import _halo_fields, _halo_pack, _halo_select

    rng = np.random.default_rng(dim + bands)
    n = 3000
    x = rng.uniform(-1.0, 1.0, (n, dim))
    lo = np.array([-0.9, 0.3][:bands])
    hi = np.array([-0.5, 0.8][:bands])
    x[:bands, 0] = lo  # on a band's lower bound: inside
    x[bands : 2 * bands, 0] = hi  # on its upper bound: outside
    a_min, a_max, counts, rows = _halo_select(x, 0, lo, hi)
    assert (a_min, a_max) == (x[:, 0].min(), x[:, 0].max())
    assert counts.shape == (bands,)
    v = rng.normal(size=(n, dim))
    rho, p, c, m = (rng.uniform(1.0, 2.0, n) for _ in range(4))
    kind = rng.integers(0, 3, n).astype(np.int8)
    for b in range(bands):
        ref = np.flatnonzero((x[:, 0] >= lo[b]) & (x[:, 0] < hi[b]))
        assert ref.size > 100
        got = rows[b, : counts[b]]
        assert np.array_equal(got, ref)
        out = np.full(got.size * (2 * dim + 5), np.nan)
        _halo_pack(got, x, v, rho, p, c, m, kind, out)
        fields = _halo_fields(out, dim)
        for f, a in zip(fields, (x, v, rho, p, c, m, kind), strict=True):
            assert f.dtype == a.dtype and np.array_equal(f, a[ref])
    assert _halo_select(x[:0], 0, lo, hi)[:2] == (np.inf, -np.inf)


def _rows_by_pid(state):
    from dataclasses import fields

    return {
        int(pid): tuple(np.asarray(getattr(state, f.name)[i]).tobytes() for f in fields(state))
        for i, pid in enumerate(state.pid)
    }


@pytest.mark.parametrize("n_out,n_in", [(0, 5), (5, 0), (5, 5), (9, 3), (3, 9), (40, 0), (0, 400)])
def test_migration_rows_replaced_in_place_keep_every_particle_whole(n_out, n_in):
    """DistributedFluid._replace_rows (one process): the rows that leave go, the arrivals
    come in, and every particle keeps all its fields, whichever of the two is larger, with
    holes among the last rows, after the solver's sort replaced the arrays (with the room
    of the buffers they replace, taken as they are) and past the buffers' capacity (400
    arrivals on 252 particles)."""
    from mpi4py import MPI

    from fluid_sph.distributed import _subset

    fluid = api.build_scene("dam-break", dim=2, dp=0.05, t_end=1.0).fluid
    dist = DistributedFluid(fluid, MPI.COMM_SELF, threads=1)
    s = dist.state
    n = s.n
    rng = np.random.default_rng(n_out + 10 * n_in)
    other = api.build_scene("dam-break", dim=2, dp=0.05, t_end=1.0).fluid.state
    other.pid += 10_000
    other.x += rng.uniform(0, 1e-3, other.x.shape)  # every field differs from the locals'
    for round_ in range(2):
        expected = _rows_by_pid(s)
        leaving = np.sort(rng.choice(n, n_out, replace=False)) if n_out else np.zeros(0, int)
        if n_out:
            leaving[-1] = s.n - 1  # a hole in the last row
        for pid in s.pid[leaving]:
            del expected[int(pid)]
        arrived = None
        if n_in:
            take = rng.choice(other.n, n_in, replace=n_in > other.n)
            arrived = _subset(other, take)
            arrived.pid = np.arange(n_in) + 10_000 + 1000 * round_
            expected.update(_rows_by_pid(arrived))
        dist._replace_rows(leaving, arrived)
        s = dist.state
        assert s.n == n - n_out + n_in == dist.local._v_pred.shape[0]
        assert _rows_by_pid(s) == expected
        assert all(getattr(s, k).flags.c_contiguous for k in ("x", "v", "rho", "kind", "pid"))
        from fluid_sph.state import room as room_of

        # the replacement leaves every field the first rows of a buffer with room
        room = {k: room_of(getattr(s, k)).shape[0] for k in ("x", "rho", "kind", "pid")}
        assert all(r >= s.n for r in room.values())
        s.permute(rng.permutation(s.n))  # as the solver's sort: new arrays...
        n = s.n
        # ...with the room of the buffers they replace, which the next replacement takes
        # as they are (no copy back)
        before = {k: getattr(s, k).base for k in ("x", "rho", "kind", "pid")}
        assert all(b.shape[0] == room[k] for k, b in before.items())
        bufs = dist._row_buffers(n)
        assert all(bufs[k] is b for k, b in before.items())


class _FakeComm:
    rank = 0
    size = 1000


def test_more_ranks_than_the_scene_can_split_is_refused():
    fluid = api.build_scene("dam-break", dim=2, dp=0.02, t_end=1.0).fluid
    with pytest.raises(ValueError, match=r"1000 MPI ranks are more than this scene can split"):
        DistributedFluid(fluid, _FakeComm())


def test_bad_rebalance_settings_are_refused():
    fluid = api.build_scene("dam-break", dim=2, dp=0.02, t_end=1.0).fluid
    with pytest.raises(ValueError, match="rebalance_threshold"):
        DistributedFluid(fluid, _FakeComm(), rebalance_threshold=0.0)
    with pytest.raises(ValueError, match="rebalance_interval"):
        DistributedFluid(fluid, _FakeComm(), rebalance_interval=0)


def test_two_ranks():
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    from _mpi import run_marked_mpi

    r = run_marked_mpi(__file__, timeout=600)
    assert "14 passed" in r.stdout


def test_three_ranks():
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    from _mpi import run_marked_mpi

    r = run_marked_mpi(__file__, timeout=600, ranks=3, marker="mpi3")
    assert "2 passed" in r.stdout


# ----------------------------------------------------- fsi run under mpiexec -n 2 (the CLI)


def _history(path):
    return np.genfromtxt(path / "history.csv", delimiter=",", names=True)


def _fsi(args, out, ranks):
    import subprocess
    import sys

    from _mpi import ROOT, mpiexec

    cmd = [sys.executable, "-m", "fsi", *args, "--no-progress", "--out", str(out)]
    if ranks > 1:
        cmd = [mpiexec(), "-n", str(ranks), *cmd]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    import json

    return json.loads((out / "summary.json").read_text())


SCENES = {
    # name: (args, tolerance relative to each column's largest value)
    "dam-break-2d": (["run", "dam-break", "--dp", "0.02", "--t-end", "0.2"], 1e-9),
    "dam-break-3d": (["run", "dam-break", "--dim", "3", "--dp", "0.04", "--t-end", "0.08"], 1e-9),
    "hydrostatic-tank": (["run", "hydrostatic-tank", "--dp", "0.04", "--t-end", "0.1"], 1e-9),
    "dam-break-column": (["run", "dam-break-column", "--dp", "0.03", "--t-end", "0.12", "--set",
                          "column_x=0.5"], 1e-7),
    # the plate's DOLFINx solid is divided over the ranks too, and the penalty springs
    # amplify its round-off: with the fluid whole on every rank (only the solid divided)
    # 2 ranks already differ from 1 by 5e-10 (deflection) to 7e-7 (the largest
    # penetration, ke, vmax: small, noisy figures) of each column over 0.1 s; divided, 2e-9
    # to 2e-6. Tolerances: 1e-7 for the physics columns, 1e-4 for those three
    "hydrostatic-plate": (["run", "hydrostatic-plate", "--t-end", "0.1"],
                          {"": 1e-7, "penetration_max_m": 1e-4, "ke_J": 1e-4,
                           "vmax_m_s": 1e-4}),
    # surface images across the moving cylinder's curved face: images off their particle's
    # slab, the case the three-support halo is for
    "moving-column-ghosts": (["run", "moving-column", "--dp", "0.025", "--t-end", "0.25", "--set", "x_start=0.74",
                              "--set", "surface_ghosts=true"], 1e-7),
}  # fmt: skip


@pytest.mark.parametrize("name", list(SCENES))
def test_fsi_run_on_two_ranks_matches_one(tmp_path, name):
    """`fsi run` under `mpiexec -n 2` against one process, every history column at every
    sample, with the fluid divided (the plate's with its surface images, whose halo is
    three supports wide). Tolerance: 1e-9 of each column's largest value for the fluid
    figures (round-off of the sums' order, grown over a few hundred steps: measured up to
    6e-12 on the 2D dam break); 1e-7 for the raw contact force of the column, whose
    penalty springs turn the positions' round-off into force differences ~1e4 times
    larger (measured 1.6e-11)."""
    args, tol = SCENES[name]
    args = [*args, "--set", "snapshot_times=none"]
    one = _fsi(args, tmp_path / "one", 1)
    two = _fsi(args, tmp_path / "two", 2)
    assert two["mpi_ranks"] == 2
    assert two["fluid_over_ranks"] == "distributed"
    per_rank = two["distributed"]["particles_per_rank"]
    assert len(per_rank) == 2 and sum(per_rank) == one["particles"]["total"]
    assert min(per_rank) > 0.2 * one["particles"]["total"]
    assert two["particles"] == one["particles"]
    _assert_histories_agree(_history(tmp_path / "one"), _history(tmp_path / "two"), tol)
    # one particle series, written once (gathered to rank 0), the same frames and particles
    a, b = _frames(tmp_path / "one"), _frames(tmp_path / "two")
    assert len(a) == len(b) > 1
    (xa, ia), (xb, ib) = a[-1], b[-1]
    assert np.array_equal(np.sort(ia), np.sort(ib))
    xa, xb = xa[np.argsort(ia)], xb[np.argsort(ib)]
    assert np.abs(xa - xb).max() <= 1e-9 * np.abs(xa).max()


def _frames(run):
    import h5py

    with h5py.File(run / "particles.h5", "r") as f:
        steps = sorted((k for k in f if k.startswith("Step")), key=lambda k: int(k[4:]))
        return [(f[k]["points"][:], f[k]["fields"]["id"][:]) for k in steps]


def _assert_histories_agree(a, b, tol):
    """Every column within tol of its largest value; the energy drift (a difference of two
    ~1e5 J totals) within tol of the total energy, the size of its round-off; each force
    component within tol of the largest force (fz on the column is round-off only)."""
    assert a.shape == b.shape
    forces = [c for c in a.dtype.names if c.endswith("_N")]
    tols = tol if isinstance(tol, dict) else {"": tol}
    for col in a.dtype.names:
        ref = ["e_total_J"] if col == "energy_drift_J" else forces if col in forces else [col]
        scale = max(max(np.nanmax(np.abs(a[r])) for r in ref), 1e-30)
        atol = tols.get(col, tols[""]) * scale
        assert np.allclose(a[col], b[col], rtol=0, atol=atol, equal_nan=True), col


def test_restart_on_two_ranks_is_bit_identical_and_on_one_agrees(tmp_path):
    """A 2-rank run stopped at --stop-at and restarted on 2 ranks writes the same
    history.csv, byte for byte, as the run done in one go; restarted on 1 rank it agrees to
    round-off (the 2-rank checkpoint holds every rank's rows in rank order; the serial
    fluid sums them in another order: 1e-9 of each column, measured 6e-12)."""
    args = ["run", "dam-break", "--dp", "0.02", "--t-end", "0.2", "--set", "snapshot_times=none"]
    _fsi(args, tmp_path / "straight", 2)
    _fsi([*args, "--stop-at", "0.1"], tmp_path / "split", 2)
    _fsi(["run", "--restart", str(tmp_path / "split")], tmp_path / "split", 2)
    straight = (tmp_path / "straight" / "history.csv").read_bytes()
    assert (tmp_path / "split" / "history.csv").read_bytes() == straight
    _fsi([*args, "--stop-at", "0.1"], tmp_path / "to_one", 2)
    _fsi(["run", "--restart", str(tmp_path / "to_one")], tmp_path / "to_one", 1)
    _assert_histories_agree(_history(tmp_path / "straight"), _history(tmp_path / "to_one"), 1e-9)


def test_the_balance_settings_reach_the_ranks_and_a_restart_keeps_them(tmp_path):
    """`--set rebalance_threshold= / rebalance_interval=` (scene parameters) set the ranks'
    balance: with 1 % every 5 steps the cuts of a 2D dam break move more often than with the
    defaults (10 % every 20 steps), and a run stopped and restarted on 2
    ranks takes them from its checkpoint: the same history.csv byte for byte as the run in
    one go, though the cuts moved across the stop."""
    base = ["run", "dam-break", "--dp", "0.02", "--t-end", "0.2", "--set", "snapshot_times=none"]
    default = _fsi(base, tmp_path / "default", 2)
    assert default["distributed"]["rebalance_threshold"] == 0.1
    args = [*base, "--set", "rebalance_threshold=0.01", "--set", "rebalance_interval=5"]
    straight = _fsi(args, tmp_path / "straight", 2)
    d = straight["distributed"]
    assert d["rebalance_threshold"] == 0.01 and d["rebalance_interval"] == 5
    assert d["rebalances"] > default["distributed"]["rebalances"] + 1
    assert straight["parameters"]["rebalance_threshold"] == 0.01
    first = _fsi([*args, "--stop-at", "0.1"], tmp_path / "split", 2)
    assert 0 < first["distributed"]["rebalances"] < d["rebalances"]
    _fsi(["run", "--restart", str(tmp_path / "split")], tmp_path / "split", 2)
    ref = (tmp_path / "straight" / "history.csv").read_bytes()
    assert (tmp_path / "split" / "history.csv").read_bytes() == ref


def test_the_scenes_balance_defaults_are_the_fluids():
    from fluid_sph import distributed
    from fsi.scenes import common

    assert common.REBALANCE_THRESHOLD == distributed.REBALANCE_THRESHOLD
    assert common.REBALANCE_INTERVAL == distributed.REBALANCE_INTERVAL


def test_an_error_on_one_rank_ends_both(tmp_path):
    """A run whose guard trips on one rank only ends on both with the diagnosis (exit 3, a
    hang would time out): a 2D dam break allowed only 0.1 % density change stops on the
    rank that holds the first particle to pass it, and the other rank stops with it."""
    import subprocess
    import sys

    from _mpi import ROOT, mpiexec

    cmd = [mpiexec(), "-n", "2", sys.executable, "-m", "fsi", "run", "dam-break", "--dp",
           "0.02", "--t-end", "0.5", "--set", "density_min=0.999", "--no-progress", "--set",
           "snapshot_times=none", "--out", str(tmp_path / "bad")]  # fmt: skip
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 3, r.stdout[-2000:] + r.stderr[-2000:]
    import json

    s = json.loads((tmp_path / "bad" / "summary.json").read_text())
    assert s["status"] == "unstable" and "rank" in s["diagnosis"]
    # the threshold that tripped crosses the ranks with the rest of the diagnosis
    assert s["diagnosis"]["guard"] == "density_min"


def test_ranks_flag_relaunches_under_mpiexec(tmp_path):
    """`fsi run ... --ranks 2` runs the same command on 2 ranks with the fluid divided."""
    s = _fsi(["run", "dam-break", "--dp", "0.02", "--t-end", "0.02", "--ranks", "2"],
             tmp_path / "r", 1)  # fmt: skip
    assert s["mpi_ranks"] == 2 and s["fluid_over_ranks"] == "distributed"
    assert "--ranks" not in s["command"]


def test_ranks_flag_without_mpiexec_or_with_zero_ranks_is_a_clear_error(monkeypatch, capsys):
    from fsi import cli

    monkeypatch.setattr(cli, "_mpiexec", lambda: None)
    assert cli.main(["run", "dam-break", "--ranks", "2", "--no-progress"]) == 2
    assert "--ranks needs mpiexec" in capsys.readouterr().err
    assert cli.main(["run", "dam-break", "--ranks", "0"]) == 2
    assert "parameter '--ranks' = 0 is outside the allowed range" in capsys.readouterr().err
