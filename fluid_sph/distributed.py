"""The fluid over MPI ranks: slabs along one axis balanced by particle count, halos, migration.

Decomposition. The particles (fluid and boundary alike) are split into R slabs along one
axis, the longest side of the particles' bounding box (for the dam break and the column
scenes: x, the flow direction). Slabs, not a recursive bisection: each rank has at most
two neighbours, the halo is two planes of one kernel support each, and the cuts follow
the flow with one number per rank; the price is a halo that does not shrink with the
slab's cross-section, so past about 8-16 ranks on a tank of these proportions
(slab width near 2 supports) a bisection would exchange less (``benchmarks/bench_mpi.py``
estimates it from the measured halo volume). The cuts are quantiles of a global histogram
of the axis coordinate weighted by each particle's cost (``bins`` bins, one allreduce): a
fluid particle 1, a boundary particle ``boundary_weight`` (wall-wall pairs are skipped, so
a wall particle costs its fluid neighbours only), so each slab holds 1 / R of the work to
within a bin; every ``rebalance_interval`` steps the imbalance max(w_r) / mean(w_r) - 1
of the ranks' weights is measured (one allgather) and, above ``rebalance_threshold``, the
cuts are recomputed and the particles migrate to their new owners.

Per step:

1. rates: each rank sends to each partner its particles within one kernel support of
   that partner's slab, and takes the ones it receives as halo entries: they enter the
   sums (with their symmetry-plane images), their rates are not written. Without surface
   images or covered walls the rows go out first, as they stand (positions, velocity,
   acceleration, density, energy, mass, kind), and the receiver takes their predicted
   velocity and EOS itself, so that no rank waits for another's sort and EOS; with them,
   inside :meth:`FluidSolver.compute_rates` after the EOS and the images (positions, the
   rates' velocities, density, pressure, sound speed, mass, kind). Since every particle lies in
   its owner's slab when the rates are taken, the halo holds every neighbour within the
   support of every local particle: the local sums equal the serial ones but for the
   order of the terms (round-off).
2. dt: the minimum of the ranks' candidates (one allreduce).
3. advance: the local leap-frog; then the guards on every rank, their verdict shared
   with the energies' global sums (one allreduce; the diagnoses follow in one allgather
   only when some rank failed): a rank that finds a non-finite value, a density out of
   range or a particle outside the domain makes every rank raise the same
   :class:`~fluid_sph.solver.SimulationUnstable`, which names the rank; the energy guard
   uses the global sums. The same reduction carries the ranks' largest fluid speeds, whose
   bound every rank books as the fluid's travel for its dry walls
   (:mod:`fluid_sph.drywalls`: a rank keeps the walls near its slab's faces in).
4. migration: particles that left their slab go to the rank that owns their new position,
   with their ids and all their state (point-to-point with the partners; one alltoall
   after a rebalance, or when a particle jumped beyond the partners: that allreduce
   carries the flag); none is lost or duplicated.

Partners: the ranks whose slabs lie less than the halo's reach apart (``_partner_mask``,
from the cuts alone, so every rank computes the same relation): the two neighbours at
most while every slab is at least one reach wide, so a step sends 2 halo and 2 migration
messages a rank whatever R (no alltoall of R - 1 mostly empty messages). An entry beyond
its partners' bands when the rates are taken (which the slabs exclude: every particle
lies in its owner's slab after the migration, a surface image within two supports of its
particle) would lose pairs, so it stops every rank at the step's shared verdict.

Threads: each rank runs ``threads`` Numba threads; by default the cores this process may
use divided by the ranks on its node (``default_threads``), so ranks x threads never
exceeds the cores.

Everything here takes and returns numpy arrays; the module depends on numpy, mpi4py and
:mod:`fluid_sph` only.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, fields

import numba
import numpy as np

from .solver import FluidSolver, SimulationUnstable
from .state import ParticleState, room

#: a boundary particle's cost in the balance against a fluid particle's (measured with
#: ``benchmarks/bench_mpi.py --boundary-weight``: see the README's distributed runs). 0.45
#: until the 3D pair loop inlined its pair terms, then 0.35 (AMD EPYC, the 3D dam break at
#: dp 0.01 m, compute of rank 0 / rank 1 in ms a step: 0.45 47.0 / 43.1, 0.35 45.4 / 45.1).
#: Since the rates pass over dry walls (``rates._dry``), a wall far from the water
#: costs almost nothing: from t = 0.2 s (``--t-start 0.2 --repeat 1``) 0.35 gave 38.0 /
#: 27.5, 0.2 40.2 / 32.9, 0.1 35.1 / 35.4. Since the dry walls leave the rates
#: (``fluid_sph.drywalls``), 0.05: ``bench_mpi_phases.py --t-start 0.2`` put the rates at
#: 29.1 / 25.0 ms with 0.1 (rank 1, with most walls, waiting 3.2 ms a step for the dt) and
#: 27.0 / 25.5 with 0.05; ``bench_mpi.py --interleaved --against /work/main
#: --boundary-weight 0.05 --against-weight 0.1`` read 1.025 per round, 0.03 against 0.05 0.997
BOUNDARY_WEIGHT = 0.05
#: the defaults of the balance checks (DistributedFluid; fsi's scene parameters of the same names)
REBALANCE_THRESHOLD = 0.1
REBALANCE_INTERVAL = 20

__all__ = [
    "HaloBatch",
    "SlabDecomposition",
    "DistributedFluid",
    "GlobalView",
    "GatheredState",
    "default_threads",
    "balanced_cuts",
]


def default_threads(comm) -> int:
    """Numba threads per rank: the cores this process may use over the ranks on its node.

    Args:
        comm: an mpi4py communicator.
    """
    from mpi4py import MPI

    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    ranks_here = node.size
    node.Free()
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores // max(ranks_here, 1), numba.config.NUMBA_NUM_THREADS))


@dataclass
class HaloBatch:
    """Other ranks' particles for one rates evaluation (H rows).

    Attributes:
        x, v: (H, dim) positions (m) and the rates' velocities (m/s).
        rho: (H,) kg/m^3. p: (H,) Pa. c: (H,) m/s. m: (H,) kg. kind: (H,) int8.
    """

    x: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    c: np.ndarray
    m: np.ndarray
    kind: np.ndarray

    @property
    def n(self) -> int:
        return int(self.x.shape[0])


def balanced_cuts(
    comm, coord: np.ndarray, bins: int = 8192, weight=None, ranks: int | None = None
) -> np.ndarray:
    """Interior cuts (R - 1,) along an axis that split the particles into R equal slabs.

    Quantiles of a global histogram of ``coord`` over [global min, global max] (one
    allreduce of ``bins`` sums and two of the bounds): slab r holds the particles with
    cuts[r - 1] <= coord < cuts[r], 1 / R of the total weight to within one bin.

    Args:
        comm: mpi4py communicator (R ranks), or None: ``coord`` holds every particle (one
            process, no reductions) and ``ranks`` gives R (the cuts R ranks would take,
            e.g. for ``benchmarks/bench_mpi.py --alone``).
        coord: (n,) this rank's coordinates, m.
        bins: histogram bins (> 0). weight: (n,) each particle's cost (None: 1 each).
        ranks: R when comm is None (>= 1).
    """
    if comm is None:
        if ranks is None or int(ranks) < 1:
            raise ValueError(f"balanced_cuts: ranks = {ranks!r} must be >= 1 without a comm")
        size = int(ranks)
        lo = float(coord.min()) if coord.size else np.inf
        hi = float(coord.max()) if coord.size else -np.inf
    else:
        from mpi4py import MPI

        size = comm.size
        lo = comm.allreduce(float(coord.min()) if coord.size else np.inf, op=MPI.MIN)
        hi = comm.allreduce(float(coord.max()) if coord.size else -np.inf, op=MPI.MAX)
    if size == 1 or not np.isfinite(lo):
        return np.zeros(0)
    hi = hi + 1e-9 * max(1.0, abs(hi))
    counts = np.histogram(coord, bins=bins, range=(lo, hi), weights=weight)[0]
    counts = np.ascontiguousarray(counts, dtype=np.float64)
    if comm is None:
        total = counts
    else:
        total = np.empty_like(counts)
        comm.Allreduce(counts, total, op=MPI.SUM)
    cum = np.cumsum(total)
    edges = np.linspace(lo, hi, bins + 1)
    n = cum[-1]
    targets = n * np.arange(1, size) / size
    k = np.searchsorted(cum, targets, side="left")  # first bin whose cumulative count reaches it
    return edges[np.minimum(k + 1, bins)]


@dataclass
class SlabDecomposition:
    """R slabs along ``axis``: rank r owns lo_r <= x[axis] < hi_r.

    Attributes:
        axis: 0, 1 or 2. cuts: (R - 1,) interior cut positions, m, non-decreasing.
    """

    axis: int
    cuts: np.ndarray

    @property
    def size(self) -> int:
        return int(self.cuts.shape[0]) + 1

    def owner(self, x: np.ndarray) -> np.ndarray:
        """(n,) owning rank of positions x (n, dim)."""
        return np.searchsorted(self.cuts, x[:, self.axis], side="right").astype(np.int64)

    def bounds(self, rank: int) -> tuple[float, float]:
        """(lo, hi) of a rank's slab, m (-inf / inf at the ends)."""
        lo = -np.inf if rank == 0 else float(self.cuts[rank - 1])
        hi = np.inf if rank == self.size - 1 else float(self.cuts[rank])
        return lo, hi


#: SimulationUnstable's constructor arguments, in order
_UNSTABLE_FIELDS = (
    "step", "time", "quantity", "value", "particle", "position", "suggestion", "guard",
)  # fmt: skip


def _diagnosis(exc: BaseException, rank: int) -> dict:
    """A picklable record of a guard's (or any) failure on one rank."""
    if isinstance(exc, SimulationUnstable):
        d = {k: getattr(exc, k, None) for k in _UNSTABLE_FIELDS}
        d["kind"] = "unstable"
    else:
        d = {"kind": "error", "message": f"{type(exc).__name__}: {exc}"}
    d["rank"] = rank
    return d


class DistributedFluid:
    """A :class:`FluidSolver` whose particles are divided over the ranks of ``comm``.

    It offers the fluid verbs the coupler and the runner use (``compute_rates``,
    ``stable_dt``, ``add_forces``, ``advance``, ``step``) with the same meaning; ``state``
    is this rank's particles (:class:`GlobalView` shows gauges every rank's,
    :meth:`gather_to_root` gives a writer them).
    Energies (``energy``, ``energy0``, ``external_work``, ``energy_error_estimate``) are
    global sums.

    Args:
        solver: a fresh FluidSolver (time 0) holding the whole particle set, as every rank
            builds it today; this rank keeps its slab of it.
        comm: mpi4py communicator.
        axis: slab axis (None: the longest side of the particles' bounding box).
        rebalance_threshold: recompute the cuts when max(w_r) / mean(w_r) - 1 of the ranks'
            balance weights (:meth:`loads`) exceeds it (> 0).
        rebalance_interval: steps between imbalance checks (>= 1).
        threads: Numba threads per rank (None: ``default_threads``).
        cuts: (R - 1,) interior cut positions along the axis, m, increasing (None: balanced
            by cost, see ``boundary_weight``); the first rebalance above the threshold
            replaces them.
        boundary_weight: the cost of a boundary particle against a fluid particle's in the
            balance, in [0, 1] (module constant ``BOUNDARY_WEIGHT``: wall-wall pairs are
            skipped, so a wall particle costs its fluid neighbours only).

    Raises:
        ValueError: a bad threshold, interval or weight, or more ranks than the particles'
            extent allows (every slab must be at least one kernel support wide).
    """

    def __init__(
        self,
        solver: FluidSolver,
        comm,
        axis: int | None = None,
        rebalance_threshold: float = REBALANCE_THRESHOLD,
        rebalance_interval: int = REBALANCE_INTERVAL,
        threads: int | None = None,
        cuts=None,
        boundary_weight: float = BOUNDARY_WEIGHT,
    ):
        if not (np.isfinite(rebalance_threshold) and rebalance_threshold > 0):
            raise ValueError(
                f"DistributedFluid.rebalance_threshold = {rebalance_threshold!r} is outside (0, inf)"
            )
        if int(rebalance_interval) < 1:
            raise ValueError(
                f"DistributedFluid.rebalance_interval = {rebalance_interval!r} must be >= 1 step"
            )
        if not (np.isfinite(boundary_weight) and 0.0 <= boundary_weight <= 1.0):
            raise ValueError(
                f"DistributedFluid.boundary_weight = {boundary_weight!r} is outside [0, 1]"
            )
        self.boundary_weight = float(boundary_weight)
        if solver.cfg.wall_pressure != "continuity":
            raise ValueError(
                f"FluidConfig.wall_pressure = {solver.cfg.wall_pressure!r} is not supported "
                "over MPI ranks yet (the halo's walls would lag one evaluation); allowed: "
                "'continuity', or run on one rank"
            )
        if solver.step_count or solver.time:
            raise ValueError("DistributedFluid needs a fresh solver (time 0, no step taken)")
        self.comm = comm
        self.rank = comm.rank
        self.size = comm.size
        self.cfg = solver.cfg
        self.rebalance_threshold = float(rebalance_threshold)
        self.rebalance_interval = int(rebalance_interval)
        full = solver.state
        span = full.x.max(axis=0) - full.x.min(axis=0)
        self.axis = int(np.argmax(span)) if axis is None else int(axis)
        if not 0 <= self.axis < full.dim:
            raise ValueError(f"DistributedFluid.axis = {axis!r} is outside [0, {full.dim - 1}]")
        support = self.cfg.support
        # the halo is right for any width (every rank checks every other's band), but a
        # slab narrower than one support is all halo: more work than it saves
        most = max(1, int(span[self.axis] // support))
        if self.size > most:
            raise ValueError(
                f"{self.size} MPI ranks are more than this scene can split sensibly: slabs "
                f"along axis {self.axis} of a {span[self.axis]:.4g} m extent must each be at "
                f"least one kernel support ({support:.4g} m) wide, so at most {most} ranks"
            )
        # every rank holds the same full state: each contributes a disjoint share of it
        if cuts is None:
            share = slice(self.rank, None, self.size)
            cuts = balanced_cuts(
                comm, full.x[share, self.axis], weight=self._cost(full.kind[share])
            )
        else:
            cuts = np.asarray(cuts, dtype=np.float64).ravel()
            if cuts.shape != (self.size - 1,) or np.any(np.diff(cuts) <= 0):
                raise ValueError(
                    f"DistributedFluid.cuts = {cuts.tolist()} must be {self.size - 1} "
                    "increasing positions, m"
                )
        self.decomp = SlabDecomposition(self.axis, cuts)
        mine = self.decomp.owner(full.x) == self.rank
        local_state = _subset(full, np.flatnonzero(mine))
        self._threads = int(threads) if threads is not None else default_threads(comm)
        cfg = dataclasses.replace(
            solver.cfg,
            domain_lo=tuple(solver.domain_lo),
            domain_hi=tuple(solver.domain_hi),
            threads=self._threads,
        )
        self.local = FluidSolver(cfg, local_state)
        self.local.c_ref = solver.c_ref  # the same reference on every rank (from the whole set)
        self._set_decomp(cuts)
        self.local.set_halo_provider(self._halo)
        if solver._cover_provider is not None:
            self.local.set_cover_provider(solver._cover_provider)
        self.energy = solver.energy
        self.energy0 = None
        self.energy_scale = None
        self.external_work = 0.0
        self.energy_error_estimate = 0.0
        self.rebalances = 0
        # halo particles received: in the last rates evaluation, and in all of them
        self.halo_last = 0
        self.halo_received = 0
        self.halo_evaluations = 0
        self.comm_time = 0.0  # s in halo exchange, migration and reductions
        # s of comm_time spent in the halo exchange, which runs inside compute_rates (inside
        # the local solver's "search" timing, waiting for the other ranks included)
        self.halo_time = 0.0
        self.migrate_time = 0.0  # s of comm_time in the migration (the rows replaced included)
        self._partners_key = None  # the cuts and reach _partner_mask was computed for
        self._partners = None
        # a message from _halo when an entry lay beyond the partners' bands (raised at the
        # step's shared verdict)
        self._halo_escape = None
        self._posted = None  # the halo posted at the start of compute_rates (_post_halo)
        # the halo's sends in flight (completed once every partner took them: _finish_sends)
        # and the message buffers kept from step to step, by partner (fresh ones each step
        # cost their page faults, on the receiver about as much as the message's transfer)
        self._sending = []
        self._send_bufs = {}
        self._recv_bufs = {}
        counts = self.particle_counts()
        self.counts_max, self.counts_min = max(counts), min(counts)

    def _set_decomp(self, cuts) -> None:
        """The slabs from ``cuts``; the local solver's dry walls take this rank's faces (a
        wall near one stays in the rates, and the set is found again)."""
        self.decomp = SlabDecomposition(self.axis, cuts)
        if self.local._dry is not None:
            self.local._dry.set_faces(self.axis, *self.decomp.bounds(self.rank))

    def _cost(self, kind: np.ndarray) -> np.ndarray:
        """(n,) balance weight of particles of these kinds: 1 fluid, boundary_weight others."""
        return np.where(kind == 0, 1.0, self.boundary_weight)

    def loads(self) -> np.ndarray:
        """(R,) each rank's balance weight (collective)."""
        return np.array(self.comm.allgather(float(self._cost(self.local.state.kind).sum())))

    # -- the fluid's view --------------------------------------------------------------
    @property
    def state(self) -> ParticleState:
        return self.local.state

    @property
    def time(self) -> float:
        return self.local.time

    @property
    def step_count(self) -> int:
        return self.local.step_count

    @property
    def timings(self) -> dict:
        return self.local.timings

    @property
    def rate_evaluations(self) -> int:
        return self.local.rate_evaluations

    @property
    def domain_lo(self):
        return self.local.domain_lo

    @property
    def domain_hi(self):
        return self.local.domain_hi

    @property
    def c_ref(self) -> float:
        return self.local.c_ref

    @property
    def velocity_k(self) -> np.ndarray:
        return self.local.velocity_k

    @property
    def ghost_forces(self) -> np.ndarray:
        return self.local.ghost_forces

    @property
    def n_fluid(self) -> int:
        return int(self.comm.allreduce(self.local.n_fluid))

    @property
    def n_local(self) -> int:
        return self.local.state.n

    def total_energy(self) -> float:
        return sum(self.energy)

    def set_ghost_provider(self, provider) -> None:
        """Surface images for this rank's particles (see :meth:`FluidSolver.set_ghost_provider`).

        Each rank mirrors its own particles; the images travel in the halo like particles.
        An image lies up to two supports from its particle (across the surface), so with a
        provider the halo is three supports wide: every fluid neighbour of this rank's
        images is then present, and the force on them (``ghost_forces``) is complete.
        """
        self.local.set_ghost_provider(provider)

    def set_cover_provider(self, provider) -> None:
        """Walls inside a solid (see :meth:`FluidSolver.set_cover_provider`).

        Each rank leaves out its own covered walls; they travel in the halo with zero mass,
        so no rank's sums see them.
        """
        self.local.set_cover_provider(provider)

    # -- verbs -------------------------------------------------------------------------
    def compute_rates(self) -> None:
        """Rates of this rank's particles at level k (the halo is exchanged inside).

        Without surface images or covered walls, the halo leaves before the local solver's
        first passes (sort, predicted velocities, EOS): each partner's rows go out as they
        stand (x, v, a, rho, e, m, kind), and the receiver takes their predicted velocity
        and EOS itself, the same functions on the same values as the sender's. A rank then
        waits for its partners' posts only, not for the end of their first passes.
        """
        self._posted = self._post_halo() if self._sends_early() else None
        self.local.compute_rates()

    def stable_dt(self) -> float:
        """The smallest of every rank's eq 35 candidates (no beta), s."""
        from mpi4py import MPI

        return float(self.comm.allreduce(self.local.stable_dt(), op=MPI.MIN))

    def add_forces(self, forces: np.ndarray, index: np.ndarray | None = None) -> None:
        """Forces in N on this rank's particles: (n_local, dim), or (c, dim) on the local
        particles ``index`` (c,) (see FluidSolver.add_forces)."""
        self.local.add_forces(forces, index)

    def advance(self, dt: float) -> None:
        """Leap-frog of every rank's particles to k+1, the guards across ranks, migration."""
        local = self.local
        failure = None
        owned = None
        self._finish_sends()  # every partner took its halo in the rates: nothing to wait for
        try:
            local.advance(dt, guard=False)
            local._guard_particles(local._suspects)
            if self._halo_escape is not None:
                raise RuntimeError(self._halo_escape)
            # the rows that leave, their owners, and whether one jumped past the partners,
            # in one pass (numpy's searchsorted, != and the mask took 1 ms a step on a
            # rank of 128,532 particles)
            owned = _owners(local.state.x, self.axis, self.decomp.cuts, self.rank,
                            self._partner_mask())  # fmt: skip
        except Exception as exc:  # noqa: BLE001 - shared with every rank, then raised
            failure = _diagnosis(exc, self.rank)
        # a particle that moved to a rank beyond the partners (a jump of more than the
        # halo's reach in one step) takes the general exchange, on every rank
        far = owned is not None and bool(owned[2])
        # the energies and both flags in one reduction (also when a guard tripped: the
        # summary reports the energies); the diagnoses only when some rank failed
        failed, far_ranks, vmax = self._sum_energies(failure is not None, far)
        if failed:
            self._raise_if_any(failure)
        if local._dry is not None:
            local._dry.book(dt * vmax)  # another rank's fluid may near this rank's walls
        self._migrate(owned[:2] if owned is not None else None, general=far_ranks > 0)
        local._guard_step(dt)  # dt and dt0 are the same on every rank
        local._guard_energy(self.energy, self.energy0, self.external_work, self.energy_scale)
        if local.step_count % self.rebalance_interval == 0:
            self.rebalance()

    def step(self) -> float:
        """One step of the fluid on its own; returns the dt taken (s)."""
        self.compute_rates()
        dt = self.cfg.dt_scale * self.stable_dt()
        self.advance(dt)
        return dt

    def allreduce_sum(self, a: np.ndarray) -> np.ndarray:
        """Element-wise sum of ``a`` over the ranks (collective; e.g. the contact's node
        forces, each rank holding its own particles' share)."""
        from mpi4py import MPI

        a = np.ascontiguousarray(a, dtype=np.float64)
        out = np.empty_like(a)
        self.comm.Allreduce(a, out, op=MPI.SUM)
        return out

    def allreduce_max(self, value):
        """The largest of a number over the ranks, or element by element of an array in one
        Allreduce (collective): a float, or an array of value's shape."""
        from mpi4py import MPI

        if np.ndim(value) == 0:
            return float(self.comm.allreduce(float(value), op=MPI.MAX))
        a = np.ascontiguousarray(value, dtype=np.float64)
        out = np.empty_like(a)
        self.comm.Allreduce(a, out, op=MPI.MAX)
        return out

    # -- checkpoint --------------------------------------------------------------------
    #: the local solver's running sums: each rank's share, kept per rank in a checkpoint
    _LOCAL_SUMS = ("external_work", "energy_error_estimate", "ext_power", "ghost_power")

    def checkpoint_state(self) -> dict:
        """The whole state for a restart, as :meth:`FluidSolver.checkpoint_state` (collective).

        The particle arrays are every rank's, concatenated in rank order (each rank's own
        order), so that a serial fluid can take them back; the energies and running sums
        at the top level are the global ones. ``dist.rank_counts`` (R,), ``dist.cuts``
        (R - 1,) m, ``dist.axis`` and ``dist.local.<sum>`` (R,) or (R, 3) (each rank's share
        of the running sums and energies) let the same number of ranks resume bit for bit.
        """
        mine = self.local.checkpoint_state()
        parts = self.comm.allgather(mine)
        d = dict(mine)
        for k in mine:
            if k.startswith("state.") or k == "v_pred":
                d[k] = np.concatenate([q[k] for q in parts])
        d["ghost_forces"] = np.zeros((0, self.cfg.dim))
        for k in self._LOCAL_SUMS + ("energy_scale",):
            if k in mine:
                d[f"dist.local.{k}"] = np.array([float(q[k]) for q in parts])
        for k in ("energy", "energy0"):
            if k in mine:
                d[f"dist.local.{k}"] = np.stack([np.asarray(q[k]) for q in parts])
        d["dist.rank_counts"] = np.array([q["state.pid"].shape[0] for q in parts], dtype=np.int64)
        d["dist.cuts"] = np.array(self.decomp.cuts, dtype=np.float64)
        d["dist.axis"] = int(self.axis)
        d["external_work"] = float(self.external_work)
        d["energy_error_estimate"] = float(self.energy_error_estimate)
        d["energy"] = np.array(self.energy, dtype=np.float64)
        if self.energy0 is not None:
            d["energy0"] = np.array(self.energy0, dtype=np.float64)
            d["energy_scale"] = float(self.energy_scale)
        return d

    def restore_state(self, d: dict) -> None:
        """Take back a checkpoint of this fluid (collective): from the same number of ranks
        each rank takes its own rows and sums back (the run continues bit for bit); from a
        serial run or another number of ranks the particles are split anew (balanced) and
        rank 0 carries the running sums (the same totals; the sums' order differs)."""
        counts = d.get("dist.rank_counts")
        same = counts is not None and len(counts) == self.size
        n_all = int(np.asarray(d["state.pid"]).shape[0])
        if same:
            off = int(np.sum(counts[: self.rank]))
            idx = np.arange(off, off + int(counts[self.rank]))
            cuts = np.asarray(d["dist.cuts"], dtype=np.float64)
        else:
            x = np.asarray(d["state.x"])
            share = slice(self.rank, None, self.size)
            kind = np.asarray(d["state.kind"])[share]
            cuts = balanced_cuts(self.comm, x[share, self.axis], weight=self._cost(kind))
            idx = np.flatnonzero(SlabDecomposition(self.axis, cuts).owner(x) == self.rank)
        local = {}
        for k, v in d.items():
            if k.startswith("dist."):
                continue
            if (k.startswith("state.") or k == "v_pred") and np.asarray(v).shape[:1] == (n_all,):
                local[k] = np.asarray(v)[idx]
            else:
                local[k] = v
        for k in self._LOCAL_SUMS + ("energy_scale", "energy", "energy0"):
            if k not in d:
                continue
            if same and f"dist.local.{k}" in d:
                local[k] = np.asarray(d[f"dist.local.{k}"])[self.rank]
            else:  # rank 0 carries the totals, the others nothing
                tot = np.asarray(d[k], dtype=np.float64)
                local[k] = tot if self.rank == 0 else np.zeros_like(tot)
            if np.ndim(local[k]) == 0:
                local[k] = float(local[k])
        shaped = {f.name: np.array(local[f"state.{f.name}"]) for f in fields(ParticleState)}
        self._set_local_state(ParticleState(**shaped))  # this rank's count, for the shape checks
        self.local.restore_state(local)
        self._set_decomp(cuts)
        self.external_work = float(d["external_work"])
        self.energy_error_estimate = float(d["energy_error_estimate"])
        self.energy = tuple(float(e) for e in np.asarray(d["energy"]))
        if "energy0" in d:
            self.energy0 = tuple(float(e) for e in np.asarray(d["energy0"]))
            self.energy_scale = float(d["energy_scale"])
        else:
            self.energy0 = self.energy_scale = None

    # -- communication -----------------------------------------------------------------
    def _raise_if_any(self, failure: dict | None) -> None:
        import time as _time

        t0 = _time.perf_counter()
        verdicts = self.comm.allgather(failure)
        self.comm_time += _time.perf_counter() - t0
        first = next((d for d in verdicts if d is not None), None)
        if first is None:
            return
        if first["kind"] == "unstable":
            exc = SimulationUnstable(*(first[k] for k in _UNSTABLE_FIELDS))
            exc.rank = first["rank"]
            raise exc
        raise RuntimeError(f"rank {first['rank']} failed: {first['message']}")

    def _reach(self) -> tuple[float, float]:
        """(w, e) m: the halo's width beyond a slab (one support; three with surface
        images, since an image lies up to two supports from its particle and the fluid
        within one support of it must be here), and how far beyond its slab a rank's
        entries may lie when the rates are taken (0: every particle lies in its owner's
        slab after the migration; two supports with surface images)."""
        s = self.cfg.support
        if self.local._ghost_provider is not None:
            return 3.0 * s, 2.0 * s
        return s, 0.0

    def _partner_mask(self) -> np.ndarray:
        """(R,) bool: the ranks this one exchanges with (itself included), from the cuts
        alone, so every rank computes the same symmetric relation: slabs less than w + e
        apart (``_reach``), i.e. the ranks whose halo bands this rank's entries may reach,
        which are also the ones whose entries may reach its band. Adjacent slabs always."""
        w, e = self._reach()
        key = (self.decomp.cuts.tobytes(), w, e)
        if self._partners_key != key:
            r = self.rank
            lo = np.array([self.decomp.bounds(q)[0] for q in range(self.size)])
            hi = np.array([self.decomp.bounds(q)[1] for q in range(self.size)])
            # the gap between slab q and this one (<= 0 for this slab and the adjacent
            # ones; the ends' infinities never meet as inf - inf)
            gap = np.maximum(lo - hi[r], lo[r] - hi)
            self._partners = gap < w + e
            self._partners[r] = True
            self._partners_key = key
        return self._partners

    def _peers(self) -> list:
        """The partners other than this rank, in rank order."""
        mask = self._partner_mask()
        return [q for q in range(self.size) if mask[q] and q != self.rank]

    def _exchange(self, send: dict, tag: int) -> list:
        """Point-to-point: ``send`` {partner rank: object} to every partner (None where a
        partner gets nothing), and what every partner sent here, in rank order."""
        from mpi4py import MPI

        peers = self._peers()
        reqs = [self.comm.isend(send.get(q), dest=q, tag=tag) for q in peers]
        recv = [self.comm.recv(source=q, tag=tag) for q in peers]
        MPI.Request.waitall(reqs)
        return recv

    def _sends_early(self) -> bool:
        """Whether the halo goes out before the local passes (no surface images or covered
        walls, which the rates' evaluation itself makes: then it goes out with them)."""
        return self.local._ghost_provider is None and self.local._cover_provider is None

    def _bands(self) -> tuple[list, np.ndarray, np.ndarray]:
        """(partners, lo (P,), hi (P,)): the partners and their halo bands (m)."""
        w, _ = self._reach()
        peers = self._peers()
        bands = np.array([self.decomp.bounds(q) for q in peers]).reshape(-1, 2)
        return peers, bands[:, 0] - w, bands[:, 1] + w

    @staticmethod
    def _room_for(store: dict, q: int, size: int) -> np.ndarray:
        """The first ``size`` entries of partner q's buffer in ``store`` (float64), grown
        to a quarter more where it is shorter."""
        b = store.get(q)
        if b is None or b.shape[0] < size:
            b = store[q] = np.empty(int(1.25 * size) + 1024)
        return b[:size]

    def _send(
        self, peers: list, rows: np.ndarray, counts: np.ndarray, width: int, pack, fields_in
    ) -> None:
        """Pack each partner's rows (``pack``, ``width`` float64 a row) into its send buffer
        and send it (raw float64, no pickling); the sends complete in
        :meth:`_finish_sends`, once the partners have taken them."""
        self._finish_sends()
        for b, q in enumerate(peers):
            k = int(counts[b])
            out = self._room_for(self._send_bufs, q, k * width)
            pack(rows[b, :k], *fields_in, out)
            self._sending.append(self.comm.Isend(out, dest=q, tag=_HALO_TAG))

    def _finish_sends(self) -> None:
        """Complete the halo's sends (each partner takes its message in the same rates
        evaluation, so after it, and at the next exchange, this waits for nothing)."""
        if self._sending:
            from mpi4py import MPI

            MPI.Request.Waitall(self._sending)
            self._sending = []

    def _receive(self, peers: list) -> list:
        """Every partner's message, its size taken by a probe (empty ones left out), in
        that partner's receive buffer (valid until the next exchange)."""
        from mpi4py import MPI

        got = []
        status = MPI.Status()
        for q in peers:
            self.comm.Probe(source=q, tag=_HALO_TAG, status=status)
            buf = self._room_for(self._recv_bufs, q, status.Get_count(MPI.DOUBLE))
            self.comm.Recv(buf, source=q, tag=_HALO_TAG)
            if buf.size:
                got.append(buf)
        return got

    def _check_slab(self, x, a_range: tuple) -> None:
        """Note an entry beyond its slab's band (raised at the step's shared verdict);
        ``a_range``: the entries' (min, max) along the axis (``_halo_select``'s)."""
        _, e = self._reach()
        lo_me, hi_me = self.decomp.bounds(self.rank)
        a_min, a_max = a_range
        if x.shape[0] and (a_min < lo_me - e or a_max >= hi_me + e) and self._halo_escape is None:
            # an entry beyond the partners' bands: its pairs with non-partners are lost.
            # Stopped on every rank at this step's shared verdict (advance), not here
            self._halo_escape = (
                f"an entry of rank {self.rank} lies at {self.axis}-coordinate "
                f"{a_min if a_min < lo_me - e else a_max:.6g} m, beyond its slab "
                f"[{lo_me:.6g}, {hi_me:.6g}) m by more than {e:.4g} m: the halo exchange "
                "with the neighbouring slabs would miss its pairs"
            )

    def _post_halo(self) -> tuple:
        """Send each partner the rows of its band as they stand before the rates' passes
        (x, v, a, rho, e, m, kind): (the partners, whose messages the provider takes, and
        the entries' (min, max) along the axis, which the passes before the rates do not
        move: they only reorder the particles)."""
        import time as _time

        t0 = _time.perf_counter()
        s = self.local.state
        peers, lo, hi = self._bands()
        a_min, a_max, counts, rows = _halo_select(s.x, self.axis, lo, hi)
        fields_in = (s.x, s.v, s.acc, s.rho, s.e, s.m, s.kind)
        self._send(peers, rows, counts, 3 * s.dim + 4, _halo_pack_state, fields_in)
        spent = _time.perf_counter() - t0
        self.comm_time += spent
        self.halo_time += spent
        return peers, (a_min, a_max)

    def _halo(self, x, v, rho, p, c, m, kind) -> HaloBatch | None:
        """The halo provider: send my particles near the partners' slabs, take theirs
        (the ones posted at the start of compute_rates, where it posted them)."""
        import time as _time

        t0 = _time.perf_counter()
        dim = x.shape[1]
        x = np.ascontiguousarray(x)
        if self._posted is not None:
            peers, a_range = self._posted
            self._posted = None
            self._check_slab(x, a_range)
            got = [self._rates_fields(buf, dim) for buf in self._receive(peers)]
        else:
            peers, lo, hi = self._bands()
            # the entries' range and every partner's rows in one pass over x
            a_min, a_max, counts, rows = _halo_select(x, self.axis, lo, hi)
            self._check_slab(x, (a_min, a_max))
            fields_in = (
                x, np.ascontiguousarray(v), np.ascontiguousarray(rho), np.ascontiguousarray(p),
                np.ascontiguousarray(c), np.ascontiguousarray(m),
                np.ascontiguousarray(kind, dtype=np.int8),
            )  # fmt: skip
            self._send(peers, rows, counts, 2 * dim + 5, _halo_pack, fields_in)
            got = [_halo_fields(buf, dim) for buf in self._receive(peers)]
        spent = _time.perf_counter() - t0
        self.comm_time += spent
        self.halo_time += spent
        self.halo_last = sum(g[0].shape[0] for g in got)
        self.halo_received += self.halo_last
        self.halo_evaluations += 1
        if not got:
            return None
        if len(got) == 1:
            parts = got[0]
        else:
            parts = [np.concatenate([g[j] for g in got]) for j in range(7)]
        return HaloBatch(*parts)

    def _rates_fields(self, buf: np.ndarray, dim: int) -> tuple:
        """The rates' fields of one message of :meth:`_post_halo`: x, the predicted
        velocity, rho, p, c, m, kind, with the predicted velocity and the EOS of the local
        solver's own functions (``predict_velocity``, ``update_eos``: the same values as
        the sender's)."""
        from .eos import pressure_and_sound_speed
        from .integrator import predict_velocity

        x, v, a, rho, e, m, kind = _halo_fields_state(buf, dim)
        local = self.local
        v_pred = np.empty_like(v)
        predict_velocity(v, a, kind, local._dt_prev, v_pred)
        p = np.empty_like(rho)
        c = np.empty_like(rho)
        pressure_and_sound_speed(rho, e, local._eos, p, c)
        if not local.cfg.wall_tension:
            np.maximum(p, 0.0, out=p, where=kind != 0)
        return x, v_pred, rho, p, c, m, kind

    def _migrate(self, owned: tuple | None = None, general: bool = True) -> None:
        """Send the particles that left this rank's slab to their new owners (collective).

        Args:
            owned: (leaving (k,), to (k,)) from ``_owners``: the sorted rows that leave
                under the current cuts and their owners (None: computed).
            general: every rank to every rank (one alltoall: after the cuts moved, or when
                some particle jumped beyond the partners); otherwise point-to-point with the
                partners only (``_partner_mask``), the same choice on every rank.
        """
        import time as _time

        t0 = _time.perf_counter()
        s = self.local.state
        if owned is None:
            owned = _owners(s.x, self.axis, self.decomp.cuts, self.rank, self._partner_mask())
        leaving, to = owned[0], owned[1]
        send = {}
        if leaving.size:
            for q in np.unique(to):
                send[int(q)] = _subset(s, leaving[to == q])
        if general:
            recv = self.comm.alltoall([send.get(q) for q in range(self.size)])
        else:
            recv = self._exchange(send, _MIGRATE_TAG)
        got = [r for r in recv if r is not None]
        if leaving.size or got:
            self._replace_rows(leaving, _concat(got) if got else None)
        spent = _time.perf_counter() - t0
        self.comm_time += spent
        self.migrate_time += spent

    def _replace_rows(self, leaving: np.ndarray, arrived: ParticleState | None) -> None:
        """Take the ``leaving`` rows (sorted indices) out of the local state and put the
        ``arrived`` particles in, touching those rows only: arrivals fill the lowest holes,
        further arrivals go after the last row, and holes left over are filled from the
        last rows. Building the state anew instead (every field of every particle copied)
        cost 10 ms a step on a rank of 128,532 particles of the 3D dam break at dp 0.01 m,
        where the flow moves particles across a cut almost every step.

        The fields are views of the first rows of buffers with spare capacity
        (``_row_buffers``), so that arrivals need no new arrays; ``_v_pred`` moves with
        them (zero for arrivals: it is rewritten before every evaluation).
        """
        s = self.local.state
        n, n_out = s.n, leaving.size
        n_in = 0 if arrived is None else arrived.n
        n_new = n - n_out + n_in
        bufs = self._row_buffers(max(n, n_new))
        k = min(n_out, n_in)
        fill = leaving[:k]
        if n_out > n_in:
            holes = leaving[n_in:]
            low = holes[holes < n_new]  # holes to fill from the rows [n_new, n)
            tail = np.ones(n - n_new, dtype=bool)
            tail[holes[holes >= n_new] - n_new] = False
            src = n_new + np.flatnonzero(tail)  # the rows past the new end that stay
            assert src.size == low.size
        for name, b in bufs.items():
            if k:
                b[fill] = (
                    0.0 if arrived is None or name == "_v_pred" else getattr(arrived, name)[:k]
                )
            if n_in > n_out:
                b[n:n_new] = 0.0 if name == "_v_pred" else getattr(arrived, name)[n_out:]
            elif n_out > n_in:
                b[low] = b[src]
        for name, b in bufs.items():
            if name != "_v_pred":
                setattr(s, name, b[:n_new])
        self.local._v_pred = bufs["_v_pred"][:n_new]

    def _row_buffers(self, rows: int) -> dict:
        """Buffers (name -> (capacity, ...)) whose first rows are the local state's fields
        and ``_v_pred``, with at least ``rows`` rows. Where every field already is the first
        rows of a buffer of its own with that room (after an earlier call, and after the
        solver's sort, which reorders each field into a new buffer of its old buffer's rows:
        ``ParticleState.permute``), those buffers; otherwise (after a restore, or short of
        room) new ones of 1.1 ``rows`` + 256 rows, the fields copied in. Copying every field
        back after each sort instead cost 0.22 / 0.37 ms a step on the two ranks of the 3D
        dam break at dp 0.01 m, 0.08 / 0.09 now (``benchmarks/bench_mpi_phases.py --t-start
        0.2``, its ``row buffers``, AMD EPYC)."""
        s = self.local.state
        arrays = {f.name: getattr(s, f.name) for f in fields(s)}
        arrays["_v_pred"] = self.local._v_pred
        bases = {k: room(a) for k, a in arrays.items()}
        if all(b is not None and b.shape[0] >= rows for b in bases.values()):
            return bases
        cap = int(1.1 * rows) + 256
        bufs = {k: np.empty((cap,) + a.shape[1:], dtype=a.dtype) for k, a in arrays.items()}
        for k, a in arrays.items():
            bufs[k][: s.n] = a
        return bufs

    def _set_local_state(self, state: ParticleState) -> None:
        self.local.state = state
        self.local._v_pred = np.zeros_like(state.x)  # rewritten before every evaluation

    def _sum_energies(self, failed: bool = False, far: bool = False) -> tuple[int, int, float]:
        """The global energies and running sums (one Allreduce), with two flags and the
        fluid's speeds summed in the same reduction: returns (ranks whose guards or code
        failed, ranks with a particle bound beyond the partners, a bound on the largest
        fluid speed of the step over every rank, m/s: (sum_r vmax_r^4)^(1/4), at least the
        largest and at most R^(1/4) times it)."""
        import time as _time

        from mpi4py import MPI

        t0 = _time.perf_counter()
        local = self.local
        first = self.energy0 is None and local.energy0 is not None
        vals = np.array(
            [float(failed), float(far), *local.energy, local.external_work,
             local.energy_error_estimate, local.step_vmax**4]
            + ([*local.energy0, local.energy_scale] if first else []),
            dtype=np.float64,
        )  # fmt: skip
        tot = np.empty_like(vals)
        self.comm.Allreduce(vals, tot, op=MPI.SUM)
        self.energy = (float(tot[2]), float(tot[3]), float(tot[4]))
        self.external_work = float(tot[5])
        self.energy_error_estimate = float(tot[6])
        if first:
            self.energy0 = (float(tot[8]), float(tot[9]), float(tot[10]))
            self.energy_scale = float(tot[11])
        self.comm_time += _time.perf_counter() - t0
        return int(round(tot[0])), int(round(tot[1])), float(tot[7]) ** 0.25

    def dry_walls_summary(self) -> dict | None:
        """:meth:`FluidSolver.dry_walls_summary` over the ranks (collective): the walls
        left out summed, the searches of the rank that ran most."""
        mine = self.local.dry_walls_summary()
        parts = self.comm.allgather(mine)
        if mine is None:
            return None
        return {
            "left_out": int(sum(p["left_out"] for p in parts)),
            "searches": int(max(p["searches"] for p in parts)),
            "skin_m": mine["skin_m"],
        }

    def particle_counts(self) -> list[int]:
        """Particles on each rank, (R,) (collective)."""
        return [int(n) for n in self.comm.allgather(self.local.state.n)]

    def rebalance(self) -> bool:
        """Recompute the cuts when the imbalance exceeds the threshold (collective).

        Returns:
            True when the cuts were moved.
        """
        counts = np.array(self.particle_counts())
        self.counts_max = max(self.counts_max, int(counts.max()))
        self.counts_min = min(self.counts_min, int(counts.min()))
        load = self.loads()
        mean = load.mean()
        if mean == 0 or load.max() / mean - 1.0 <= self.rebalance_threshold:
            return False
        st = self.local.state
        cuts = balanced_cuts(self.comm, st.x[:, self.axis], weight=self._cost(st.kind))
        self._set_decomp(cuts)
        self._migrate()
        self.rebalances += 1
        return True

    def gather_to_root(self, names, root: int = 0) -> dict | None:
        """The named :class:`ParticleState` fields of every rank, in particle-id order, on
        ``root`` only (None on the others; collective): what a writer needs, without
        sending every field to every rank. One gather per field."""
        import time as _time

        t0 = _time.perf_counter()
        s = self.local.state
        pid = self.comm.gather(s.pid, root=root)
        out = None
        if self.rank == root:
            pid = np.concatenate(pid)
            order = np.argsort(pid, kind="stable")
            out = {"pid": pid[order]}
        for name in names:
            if name == "pid":
                continue
            parts = self.comm.gather(getattr(s, name), root=root)
            if out is not None:
                out[name] = np.ascontiguousarray(np.concatenate(parts)[order])
        self.comm_time += _time.perf_counter() - t0
        return out

    def summary(self) -> dict:
        """What the decomposition did (collective)."""
        counts = self.particle_counts()
        halo = self.halo_received / max(self.halo_evaluations, 1)
        halo_mean = self.comm.allreduce(halo) / self.size
        comm_max = self.allreduce_max(self.comm_time)
        return {
            "ranks": self.size,
            "threads_per_rank": self._threads,
            "decomposition": f"slabs along axis {self.axis}, balanced by cost (fluid particle 1, "
            f"boundary particle {self.boundary_weight:g})",
            "cuts_m": [float(c) for c in self.decomp.cuts],
            "particles_per_rank": counts,
            "particles_per_rank_min_max_over_run": [int(self.counts_min), int(self.counts_max)],
            "rebalances": int(self.rebalances),
            "rebalance_threshold": self.rebalance_threshold,
            "rebalance_interval": self.rebalance_interval,
            "halo_particles_mean_per_rank": halo_mean,
            "communication_time_s_max_rank": comm_max,
            # of which (each the slowest rank's): the halo exchange and the migration
            "halo_time_s_max_rank": self.allreduce_max(self.halo_time),
            "migration_time_s_max_rank": self.allreduce_max(self.migrate_time),
        }


class GatheredState:
    """Every rank's particles, ordered by particle id, field by field on demand.

    Reading a field (``x``, ``v``, ``rho``, ... as :class:`ParticleState`) gathers it from
    every rank (one allgather, collective: every rank must read the same fields in the
    same order, as gauges that run on every rank do) and keeps it until the fluid takes its
    next step, so a gauge that reads ``kind`` and ``x`` moves those two arrays only.
    """

    _FIELDS = frozenset(f.name for f in fields(ParticleState))

    def __init__(self, fluid: DistributedFluid):
        self._fluid = fluid
        self._key = None
        self._cache: dict = {}

    def _fresh(self) -> dict:
        f = self._fluid
        key = (f.local.step_count, f.local.rate_evaluations, id(f.local.state))
        if key != self._key:
            self._key = key
            self._cache = {}
        return self._cache

    def _gather(self, name: str) -> np.ndarray:
        import time as _time

        cache = self._fresh()
        if name not in cache:
            f = self._fluid
            t0 = _time.perf_counter()
            if "_order" not in cache:
                pid = np.concatenate(f.comm.allgather(f.local.state.pid))
                cache["_order"] = np.argsort(pid, kind="stable")
                cache["pid"] = pid[cache["_order"]]
            if name != "pid":
                parts = f.comm.allgather(getattr(f.local.state, name))
                cache[name] = np.ascontiguousarray(np.concatenate(parts)[cache["_order"]])
            f.comm_time += _time.perf_counter() - t0
        return cache[name]

    def __getattr__(self, name):
        if name in GatheredState._FIELDS:
            return self._gather(name)
        raise AttributeError(name)

    @property
    def n(self) -> int:
        return int(self._gather("pid").shape[0])

    @property
    def dim(self) -> int:
        return self._fluid.local.state.dim

    @property
    def fluid(self) -> np.ndarray:
        return self._gather("kind") == 0


class GlobalView:
    """The fluid as gauges and writers see it under MPI: ``state`` is every rank's
    particles (:class:`GatheredState`, gathered field by field), everything else is the
    distributed fluid's (energies are global sums already)."""

    def __init__(self, fluid: DistributedFluid):
        self._fluid = fluid
        self._state = GatheredState(fluid)

    @property
    def state(self) -> GatheredState:
        return self._state

    @property
    def local_state(self) -> ParticleState:
        """This rank's particles: a gauge that reduces (sums, maxima) reads these and
        combines the ranks' parts with ``allreduce_sum`` / ``allreduce_max``, instead of
        gathering every particle every sample."""
        return self._fluid.local.state

    def __getattr__(self, name):
        return getattr(self._fluid, name)


def _subset(s: ParticleState, idx: np.ndarray) -> ParticleState:
    return ParticleState(
        **{f.name: np.ascontiguousarray(getattr(s, f.name)[idx]) for f in fields(s)}
    )


def _concat(parts: list[ParticleState]) -> ParticleState:
    if len(parts) == 1:
        return parts[0]
    return ParticleState(
        **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(parts[0])}
    )


#: message tags of the point-to-point exchanges
_HALO_TAG = 71
_MIGRATE_TAG = 72


@numba.njit(cache=True)
def _halo_select(x, axis, lo, hi):
    """The entries' range along the axis and every partner's band: (a_min, a_max, counts
    (B,), rows (B, n)): the range of x[:, axis] (inf, -inf for no rows), and for each band
    b the ``counts[b]`` entries with lo[b] <= x[:, axis] < hi[b] (m) in
    ``rows[b, :counts[b]]``, in index order (the rest of ``rows`` is not written).

    One strided pass over x copies the axis coordinate out and takes its range; each band
    then scans that copy without branches (every index is written, the count moves on
    only inside the band), which is faster than a count pass and a copy pass per band with
    a separate range pass."""
    n = x.shape[0]
    nb = lo.shape[0]
    rows = np.empty((nb, n), dtype=np.int64)
    counts = np.zeros(nb, dtype=np.int64)
    col = np.empty(n)
    a_min = np.inf
    a_max = -np.inf
    for i in range(n):
        a = x[i, axis]
        col[i] = a
        a_min = min(a_min, a)
        a_max = max(a_max, a)
    for b in range(nb):
        lo_b = lo[b]
        hi_b = hi[b]
        out = rows[b]
        k = 0
        for i in range(n):
            a = col[i]
            out[k] = i
            k += (a >= lo_b) & (a < hi_b)
        counts[b] = k
    return a_min, a_max, counts, rows


@numba.njit(cache=True)
def _halo_pack(rows, x, v, rho, p, c, m, kind, out):
    """One message ``out`` (k (2 dim + 5),) float64 of the entries ``rows`` (k,), field
    after field: x (k, dim) and v (k, dim) row-major, then rho, p, c, m and kind (k,)
    each, so that the receiver's fields are views of it (:func:`_halo_fields`)."""
    k = rows.shape[0]
    dim = x.shape[1]
    o_v = k * dim
    o_s = 2 * k * dim
    for r in range(k):
        i = rows[r]
        for d in range(dim):
            out[r * dim + d] = x[i, d]
            out[o_v + r * dim + d] = v[i, d]
        out[o_s + r] = rho[i]
        out[o_s + k + r] = p[i]
        out[o_s + 2 * k + r] = c[i]
        out[o_s + 3 * k + r] = m[i]
        out[o_s + 4 * k + r] = kind[i]


def _halo_fields(buf: np.ndarray, dim: int) -> tuple:
    """The fields of one halo message (:func:`_halo_pack`): x, v (k, dim), rho, p, c, m
    (k,) as views, kind (k,) int8."""
    k = buf.size // (2 * dim + 5)
    o = 2 * k * dim
    x = buf[: k * dim].reshape(k, dim)
    v = buf[k * dim : o].reshape(k, dim)
    rho, p, c, m, kind = (buf[o + j * k : o + (j + 1) * k] for j in range(5))
    return x, v, rho, p, c, m, kind.astype(np.int8)


@numba.njit(cache=True)
def _halo_pack_state(rows, x, v, a, rho, e, m, kind, out):
    """One early message ``out`` (k (3 dim + 4),) float64 of the entries ``rows`` (k,) as
    they stand: x, v, a (k, dim) row-major, then rho, e, m and kind (k,) each
    (:func:`_halo_fields_state`)."""
    k = rows.shape[0]
    dim = x.shape[1]
    o_s = 3 * k * dim
    for r in range(k):
        i = rows[r]
        for d in range(dim):
            out[r * dim + d] = x[i, d]
            out[k * dim + r * dim + d] = v[i, d]
            out[2 * k * dim + r * dim + d] = a[i, d]
        out[o_s + r] = rho[i]
        out[o_s + k + r] = e[i]
        out[o_s + 2 * k + r] = m[i]
        out[o_s + 3 * k + r] = kind[i]


def _halo_fields_state(buf: np.ndarray, dim: int) -> tuple:
    """The fields of one early message (:func:`_halo_pack_state`): x, v, a (k, dim), rho,
    e, m (k,) as views, kind (k,) int8."""
    k = buf.size // (3 * dim + 4)
    o = 3 * k * dim
    x, v, a = (buf[j * k * dim : (j + 1) * k * dim].reshape(k, dim) for j in range(3))
    rho, e, m, kind = (buf[o + j * k : o + (j + 1) * k] for j in range(4))
    return x, v, a, rho, e, m, kind.astype(np.int8)


@numba.njit(cache=True)
def _owners(x, axis, cuts, rank, partners):
    """The rows that leave this rank under the cuts, their owners, and whether one goes
    to a rank that is no partner, in one pass: (leaving (k,) int64 in increasing order,
    to (k,) int64, far bool). The owner of coordinate a is the number of cuts <= a, as
    :meth:`SlabDecomposition.owner` (searchsorted, side "right"); a row inside this
    rank's slab is known by two comparisons, the others search the cuts."""
    n = x.shape[0]
    nc = cuts.shape[0]
    lo_me = cuts[rank - 1] if rank > 0 else -np.inf
    hi_me = cuts[rank] if rank < nc else np.inf
    leaving = np.empty(n, dtype=np.int64)
    to = np.empty(n, dtype=np.int64)
    k = 0
    far = False
    for i in range(n):
        a = x[i, axis]
        if a >= lo_me and a < hi_me:
            continue
        lo = 0
        hi = nc
        while lo < hi:
            mid = (lo + hi) // 2
            if cuts[mid] <= a:
                lo = mid + 1
            else:
                hi = mid
        if lo != rank:  # (a NaN coordinate lands on rank 0, as searchsorted puts it)
            leaving[k] = i
            to[k] = lo
            k += 1
            if not partners[lo]:
                far = True
    return leaving[:k].copy(), to[:k].copy(), far
