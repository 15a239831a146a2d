"""Where a step of the distributed fluid goes, rank by rank, between its synchronisations.

Run under ``mpiexec -n 2`` (or more). It builds fsi's 3D dam break (``--dp``, default 0.01 m),
divides it (``fluid_sph.distributed.DistributedFluid``, one thread a rank), optionally starts
from the serial fluid at ``--t-start`` (the checkpoint ``benchmarks/bench_mpi.py --t-start``
makes under ``results/bench_mpi/``), steps it ``--steps`` times after 5 warm-up steps, and
prints each rank's milliseconds a step in:

* ``before halo``: the start of the rates evaluation up to the halo provider (the post of an
  early halo, the sort, predicted velocities, EOS);
* ``halo``: the provider (receiving, and for a late halo sending; the waits for the partners
  included);
* ``rates``: from the halo to the time-step candidate (cell list, pair sums);
* ``dt wait``: the time step's allreduce (the waits for the slowest rank's rates);
* ``advance``: the leap-frog, the guards and the owners, up to the energies' reduction;
* ``energies wait``: that reduction; ``migration``: the point-to-point migration;
* ``sort`` (part of ``before halo``), ``halo select`` (part of the halo's post), ``row
  buffers`` (part of the migration: the fields' buffers, copied anew where the solver's
  sort left the fields without room).

A wait on one rank that the other does not have is the imbalance of the stretch before it.

Then, for the stretch from the start of a step to the time step's reduction (``before halo``
+ ``halo`` + ``rates``), step by step: the ranks' mean difference (an imbalance a balance of
the work could remove) against the mean of each step's difference (which also holds each
step's own jitter), and what the slower rank of each step costs over the ranks' mean (the
waits at that reduction, on 2 ranks).

With ``--window N`` it also prints, every N steps, each rank's rates and its passes
(``before halo`` + ``advance``) over those N steps, ms a step: how the balance moves within
one launch.

Usage::

    .venv/bin/mpiexec -n 2 .venv/bin/python benchmarks/bench_mpi_phases.py [--dp 0.01] [--steps 100] [--t-start 0.2] [--boundary-weight 0.1] [--window 50]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _parse(argv):
    from fluid_sph.distributed import BOUNDARY_WEIGHT

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dp", type=float, default=0.01)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--t-start", type=float, default=0.0, help="s; 0: a fresh start")
    ap.add_argument("--boundary-weight", type=float, default=BOUNDARY_WEIGHT)
    ap.add_argument("--window", type=int, default=0, help="steps a window (0: none)")
    a = ap.parse_args(argv)
    if not 0.004 <= a.dp <= 0.1:
        ap.error(f"--dp = {a.dp} m is outside [0.004, 0.1]")
    if a.steps < 1:
        ap.error(f"--steps = {a.steps} must be >= 1")
    if a.t_start < 0:
        ap.error(f"--t-start = {a.t_start} s must be >= 0")
    if a.window < 0:
        ap.error(f"--window = {a.window} must be >= 0 steps (0: no windows)")
    return a


def main(argv=None) -> None:
    a = _parse(argv)
    from mpi4py import MPI

    import fluid_sph.distributed as dist_mod
    import fsi.api as api
    from fluid_sph.distributed import DistributedFluid

    comm = MPI.COMM_WORLD
    if comm.size < 2:
        raise SystemExit("bench_mpi_phases: run it under mpiexec -n 2 (or more)")
    fluid = api.build_scene("dam-break", dim=3, dp=a.dp, t_end=10.0).fluid
    fluid = DistributedFluid(fluid, comm, threads=1, boundary_weight=a.boundary_weight)
    if a.t_start > 0:
        path = ROOT / "results" / "bench_mpi" / f"start_dp{a.dp:g}_t{a.t_start:g}.npz"
        if not path.is_file():
            raise SystemExit(
                f"bench_mpi_phases: no {path.relative_to(ROOT)}; make it with "
                f"benchmarks/bench_mpi.py --dp {a.dp:g} --t-start {a.t_start:g}"
            )
        with np.load(path) as z:
            fluid.restore_state({k: z[k] for k in z.files})
    spent: dict[str, float] = {}
    mark = [0.0]
    clock = time.perf_counter

    def add(key, dt):
        spent[key] = spent.get(key, 0.0) + dt

    def timed(obj, name, key, before=None, nested=False):
        """Time obj.name as ``key``; the time since the last mark as ``before`` (nothing
        where obj has no such function: another tree's module, run with --against-style
        copies of this script)."""
        f = getattr(obj, name, None)
        if f is None:
            return

        def g(*args, **kwargs):
            t0 = clock()
            if before:
                add(before, t0 - mark[0])
            r = f(*args, **kwargs)
            t1 = clock()
            add(key, t1 - t0)
            if not nested:
                mark[0] = t1
            return r

        setattr(obj, name, g)

    local = fluid.local
    timed(local, "_halo_provider", "halo", before="before halo")
    timed(fluid, "_sum_energies", "energies wait", before="advance")
    timed(fluid, "_migrate", "migration")
    timed(local, "_sort", "sort", nested=True)
    timed(dist_mod, "_halo_select", "halo select", nested=True)
    timed(fluid, "_row_buffers", "row buffers", nested=True)
    local_dt = local.stable_dt

    def stable_dt():
        t0 = clock()
        add("rates", t0 - mark[0])
        r = local_dt()
        mark[0] = clock()
        return r

    local.stable_dt = stable_dt

    def step():
        mark[0] = clock()
        fluid.compute_rates()
        dt = fluid.cfg.dt_scale * fluid.stable_dt()
        t1 = clock()
        add("dt wait", t1 - mark[0])
        mark[0] = t1
        fluid.advance(dt)

    for _ in range(5):
        step()
    spent.clear()
    comm.Barrier()
    t0 = clock()
    last = (0.0, 0.0)
    stretch = np.empty(a.steps)  # s, each step's start to its time step's reduction

    def to_dt():
        return spent.get("before halo", 0.0) + spent.get("halo", 0.0) + spent.get("rates", 0.0)

    for i in range(a.steps):
        s0 = to_dt()
        step()
        stretch[i] = to_dt() - s0
        if a.window and (i + 1) % a.window == 0:
            now = (
                spent.get("rates", 0.0),
                spent.get("before halo", 0.0) + spent.get("advance", 0.0),
            )
            ms = [1e3 * (q - p) / a.window for q, p in zip(now, last, strict=True)]
            last = now
            got = comm.gather(ms, root=0)
            if comm.rank == 0:
                print(f"steps {i + 2 - a.window}-{i + 1}: rates "
                      + " / ".join(f"{g[0]:.2f}" for g in got) + " ms, passes "
                      + " / ".join(f"{g[1]:.2f}" for g in got) + " ms (rank 0 / rank 1 ...)",
                      flush=True)  # fmt: skip
    comm.Barrier()
    wall = (clock() - t0) / a.steps
    rows = comm.gather({k: 1e3 * v / a.steps for k, v in spent.items()}, root=0)
    stretches = comm.gather(1e3 * stretch, root=0)
    counts = comm.gather((int(np.count_nonzero(fluid.state.kind == 0)), fluid.state.n), root=0)
    if comm.rank == 0:
        from fsi.dryrun import cpu_model

        print(f"CPU: {cpu_model()}; 3D dam break, dp {a.dp:g} m, {comm.size} ranks x 1 thread, "
              f"{a.steps} steps from t = {a.t_start:g} s (+5 warm-up)")  # fmt: skip
        print(f"wall {1e3 * wall:.2f} ms a step; (fluid, all) particles per rank {counts}")
        order = ("before halo", "sort", "halo", "halo select", "rates", "dt wait", "advance",
                 "energies wait", "migration", "row buffers")  # fmt: skip
        print(f"{'ms a step':16s}" + "".join(f"{'rank ' + str(r):>10s}" for r in range(comm.size)))
        for k in order:
            print(f"{k:16s}" + "".join(f"{r.get(k, 0.0):10.2f}" for r in rows))
        st = np.array(stretches)  # (ranks, steps), ms
        means = st.mean(axis=1)
        print("to the time step's reduction (before halo + halo + rates), ms a step: means "
              + " / ".join(f"{q:.2f}" for q in means)
              + f"; their spread {means.max() - means.min():.2f}, each step's spread "
              f"{np.mean(st.max(axis=0) - st.min(axis=0)):.2f} on average; the slower rank "
              f"over the ranks' mean {np.mean(st.max(axis=0)) - means.mean():.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
