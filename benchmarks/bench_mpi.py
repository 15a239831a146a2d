"""Strong scaling of the distributed fluid (fluid_sph.distributed) from 1 to 2 ranks.

The 3D dam break of ``fsi`` (scene ``dam-break``, ``--dim 3``) at ``--dp`` (default 0.01 m:
about 210,000 particles, fluid and boundary) is stepped ``--steps`` times after
``--warmup`` steps (Numba compilation, first sort) in four configurations, each a fresh
``mpiexec`` launch of this script in worker mode:

* 1 rank x 1 thread: the plain :class:`fluid_sph.solver.FluidSolver` (the serial path);
* 2 ranks x 1 thread: :class:`fluid_sph.distributed.DistributedFluid`;
* 1 rank x 2 threads: the same total threads as 2 ranks x 1 thread;
* two serial 1-thread runs of the whole problem at the same time: what this machine gives
  two busy cores against one (shared caches and memory bandwidth, a VM's neighbours), the
  ceiling of any 2-rank speed-up here.

It prints the CPU model, the time per step of each, the speed-ups (goal: >= 1.8 from 1 to
2 ranks at one thread each) and the same against the two-runs ceiling, the communication
share of a step (halo exchange, migration, the reductions; the slowest rank's), each rank's
compute without the waits in the halo exchange, the halo volume per rank and the messages per step,
and a weak-scaling estimate for 8-64 ranks on paper (stated as such) from those measured
figures and an assumed network (latency and bandwidth printed with it).

With ``--alone`` it instead splits the same particles at the cut the ranks would take, in
this one process (no MPI), and prints the pairs the 3D rates evaluate (serial, each rank with
its halo, the halo-halo pairs among them) and each rank's solver timed alone against a
fixed halo, step by step interleaved with the serial solver: the ranks' extra work without
the second busy core. With ``--t-start`` it cuts the serial fluid at that time (below).
``--halo-cost`` also steps each rank's solver with no halo at all (its rates then lack the
pairs across the cut: a cost measure, not a solution) in the same rounds, and prints what
each halo costs against the serial's step.

With ``--interleaved`` it measures the same speed-up and ceiling in one ``mpiexec -n 2``
launch, step by step interleaved, so that this VM's drift from launch to launch (up to 30 %)
hits every configuration alike: each round steps a serial solver of the whole problem on one
rank while the other sleeps (alternating ranks), then on both ranks at once (the ceiling),
then the distributed fluid; with ``--against DIR`` also the distributed fluid of another
tree's ``fluid_sph/distributed.py`` (run with this tree's solver, so only the decomposition's
code differs), which gives an A/B of that module.

With ``--t-start T`` every configuration starts from the serial fluid at time T (a
checkpoint made once under ``results/bench_mpi/`` and reused, named by dp and T only:
delete it after a change to the scene or the fluid): in a developed flow, particles cross
the cuts every step, which a fresh start's first steps do not show.

Usage::

    .venv/bin/python benchmarks/bench_mpi.py [--dp 0.01] [--steps 40] [--warmup 5] [--repeat 3] [--t-start 0.2]
    .venv/bin/python benchmarks/bench_mpi.py --interleaved [--against DIR] [--dp 0.01] [--steps 60] [--t-start 0.2]
    .venv/bin/python benchmarks/bench_mpi.py --alone [--dp 0.01] [--steps 60] [--profile] [--t-start 0.2] [--halo-cost]

Run it on an otherwise idle machine: the figures are ratios measured in one run.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

import numpy as np
from numba import njit

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def worker(args) -> None:
    from mpi4py import MPI

    import fsi.api as api
    from fluid_sph.distributed import DistributedFluid

    comm = MPI.COMM_WORLD
    fluid = api.build_scene("dam-break", dim=3, dp=args.dp, t_end=10.0).fluid
    n_total = fluid.state.n
    if args.mode == "distributed":
        fluid = DistributedFluid(
            fluid, comm, threads=args.threads, boundary_weight=args.boundary_weight,
            rebalance_threshold=args.rebalance_threshold,
        )  # fmt: skip
    if args.start:
        fluid.restore_state(_load_start(args.start))
    # the plain solver runs NUMBA_NUM_THREADS threads, which launch() sets to args.threads
    for _ in range(args.warmup):
        fluid.step()
    comm.Barrier()
    c0 = getattr(fluid, "comm_time", 0.0)
    w0 = getattr(fluid, "halo_time", 0.0)
    tm = fluid.timings
    busy0 = tm["search"] + tm["rates"] + tm["advance"]
    h0 = (getattr(fluid, "halo_received", 0), getattr(fluid, "halo_evaluations", 0))
    t0 = time.perf_counter()
    for _ in range(args.steps):
        fluid.step()
    comm.Barrier()
    wall = time.perf_counter() - t0
    out = {
        "mode": args.mode,
        "ranks": comm.size,
        "threads": args.threads,
        "particles": n_total,
        "ms_per_step": 1e3 * wall / args.steps,
    }
    if args.mode == "distributed":
        comm_s = comm.allreduce(fluid.comm_time - c0, op=MPI.MAX)
        # the halo exchange runs inside compute_rates ("search"): its time, waits included,
        # is communication, not compute
        busy = tm["search"] + tm["rates"] + tm["advance"] - busy0 - (fluid.halo_time - w0)
        out["compute_ms_per_rank"] = [1e3 * b / args.steps for b in comm.allgather(busy)]
        out["fluid_particles_per_rank"] = comm.allgather(
            int(np.count_nonzero(fluid.state.kind == 0))
        )
        halo_n = fluid.halo_received - h0[0]
        halo_k = max(fluid.halo_evaluations - h0[1], 1)
        out.update(
            comm_share=comm_s / wall,
            halo_per_rank=comm.allreduce(halo_n / halo_k) / comm.size,
            particles_per_rank=fluid.particle_counts(),
            rebalances=fluid.rebalances,
            record_bytes=8 * (2 * 3 + 5),
        )
    if comm.rank == 0:
        print("RESULT " + json.dumps(out), flush=True)


def _other_distributed(tree: str):
    """``fluid_sph/distributed.py`` of another tree as a module of this tree's package (its
    relative imports take this tree's solver and state)."""
    import importlib.util
    import shutil
    import tempfile

    path = _other_file(tree)
    # a copy, so that Numba caches its functions beside the copy: entries cached under this
    # module name beside the other tree's file would break that tree's own imports
    copy = pathlib.Path(tempfile.mkdtemp(prefix="bench_mpi_other_")) / "distributed_other.py"
    shutil.copyfile(path, copy)
    name = "fluid_sph._distributed_other"
    spec = importlib.util.spec_from_file_location(name, copy)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _other_file(tree: str) -> pathlib.Path:
    """The other tree's fluid_sph/distributed.py, or a stop with a message."""
    path = pathlib.Path(tree).resolve() / "fluid_sph" / "distributed.py"
    if not path.is_file():
        raise SystemExit(f"bench_mpi: --against {tree!r} holds no fluid_sph/distributed.py")
    return path


def _load_start(path: str) -> dict:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def start_state(a) -> str | None:
    """The checkpoint of the serial fluid at --t-start (made once, then reused): the path
    the workers restore (None for --t-start 0, a fresh start)."""
    if a.t_start <= 0:
        return None
    path = ROOT / "results" / "bench_mpi" / f"start_dp{a.dp:g}_t{a.t_start:g}.npz"
    if path.is_file():
        print(f"start state: {path.relative_to(ROOT)} (t = {a.t_start:g} s, made before)")
        return str(path)
    import fsi.api as api

    fluid = api.build_scene("dam-break", dim=3, dp=a.dp, t_end=10.0).fluid
    t0 = time.perf_counter()
    while fluid.time < a.t_start:
        fluid.step()
        if fluid.step_count % 500 == 0:
            print(f"  start state: t = {fluid.time:.4f} of {a.t_start:g} s, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **fluid.checkpoint_state())
    print(f"start state: {path.relative_to(ROOT)}, the serial fluid stepped to t = "
          f"{fluid.time:.4f} s ({fluid.step_count} steps, {time.perf_counter() - t0:.0f} s)")  # fmt: skip
    return str(path)


def _sleep_until(req) -> None:
    """Wait for a non-blocking collective without spinning a core."""
    while not req.Test():
        time.sleep(2e-4)


def interleaved_worker(args) -> None:
    """The configurations of one round, step by step (see the module docstring)."""
    import dataclasses

    from mpi4py import MPI

    import fsi.api as api
    from fluid_sph.distributed import DistributedFluid
    from fluid_sph.solver import FluidSolver

    comm = MPI.COMM_WORLD
    if comm.size != 2:
        raise SystemExit("bench_mpi --interleaved runs on 2 ranks")

    def build():
        return api.build_scene("dam-break", dim=3, dp=args.dp, t_end=10.0).fluid

    built = build()
    cfg1 = dataclasses.replace(built.cfg, domain_lo=tuple(built.domain_lo),
                               domain_hi=tuple(built.domain_hi), threads=1)  # fmt: skip
    serial = FluidSolver(cfg1, built.state)
    serial.c_ref = built.c_ref
    fluids = {"this": DistributedFluid(build(), comm, threads=1,
                                       boundary_weight=args.boundary_weight,
                                       rebalance_threshold=args.rebalance_threshold)}  # fmt: skip
    if args.against:
        other = _other_distributed(args.against)
        w_other = args.boundary_weight if args.against_weight is None else args.against_weight
        t_other = (args.rebalance_threshold if args.against_threshold is None
                   else args.against_threshold)  # fmt: skip
        fluids["other"] = other.DistributedFluid(build(), comm, threads=1,
                                                 boundary_weight=w_other,
                                                 rebalance_threshold=t_other)  # fmt: skip
    if args.start:
        d = _load_start(args.start)
        serial.restore_state(d)
        for f in fluids.values():
            f.restore_state(d)
    for _ in range(args.warmup):
        serial.step()
        for f in fluids.values():
            f.step()
    ms = {"alone": [], "pair": [], **{k: [] for k in fluids}}
    comm_s = {k: 0.0 for k in fluids}
    # the halo exchange and the migration (where the tree's fluid times them), slowest rank
    part_s = {k: {"halo": 0.0, "migration": 0.0} for k in fluids}
    for k in range(args.steps):
        # one rank alone (the ranks take turns), the other asleep
        comm.Barrier()
        t0 = time.perf_counter()
        if comm.rank == k % 2:
            serial.step()
            dt_alone = time.perf_counter() - t0
            comm.Ibarrier().Wait()
        else:
            _sleep_until(comm.Ibarrier())
            dt_alone = 0.0
        ms["alone"].append(1e3 * comm.allreduce(dt_alone, op=MPI.MAX))
        # both ranks at once: the slower one
        comm.Barrier()
        t0 = time.perf_counter()
        serial.step()
        ms["pair"].append(1e3 * comm.allreduce(time.perf_counter() - t0, op=MPI.MAX))
        order = list(fluids) if k % 2 == 0 else list(fluids)[::-1]
        for name in order:
            f = fluids[name]
            c0 = f.comm_time
            p0 = {
                q: getattr(f, f"{a}_time", 0.0)
                for q, a in (("halo", "halo"), ("migration", "migrate"))
            }
            comm.Barrier()
            t0 = time.perf_counter()
            f.step()
            comm.Barrier()
            ms[name].append(1e3 * (time.perf_counter() - t0))
            comm_s[name] += comm.allreduce(f.comm_time - c0, op=MPI.MAX)
            for q, a in (("halo", "halo"), ("migration", "migrate")):
                spent = getattr(f, f"{a}_time", None)
                if spent is None:
                    part_s[name][q] = None
                elif part_s[name][q] is not None:
                    part_s[name][q] += comm.allreduce(spent - p0[q], op=MPI.MAX)
    rebalances = {k: int(getattr(f, "rebalances", -1)) for k, f in fluids.items()}
    if comm.rank == 0:
        out = {"ms": ms, "comm_s": comm_s, "part_s": part_s, "particles": serial.state.n,
               "t_end": fluids["this"].time, "rebalances": rebalances}  # fmt: skip
        print("RESULT " + json.dumps(out), flush=True)


def interleaved(a) -> None:
    from fsi.dryrun import cpu_model

    print(f"CPU: {cpu_model()}, {os.cpu_count()} logical CPUs; load average {os.getloadavg()}")
    cmd, env = _command(2, 1, "interleaved", a)
    if a.against:
        cmd += ["--against", str(_other_file(a.against).parents[1])]
        if a.against_weight is not None:
            cmd += ["--against-weight", str(a.against_weight)]
        if a.against_threshold is not None:
            cmd += ["--against-threshold", str(a.against_threshold)]
    r = _result(cmd, *_run(cmd, env))
    ms = {k: np.array(v) for k, v in r["ms"].items()}
    n = a.steps
    print(f"3D dam break, dp {a.dp} m ({r['particles']:,} particles), {n} rounds after "
          f"{a.warmup} warm-up steps (to t = {r['t_end']:.3f} s), one mpiexec -n 2 launch, "
          "one thread a rank")  # fmt: skip
    names = {"alone": "serial solver, one rank alone (the other asleep)",
             "pair": "serial solver on both ranks at once (the slower)",
             "this": "2 ranks x 1 thread, this tree",
             "other": f"2 ranks x 1 thread, {a.against}"
                      + ("" if a.against_weight is None else
                         f" (boundary weight {a.against_weight:g} against {a.boundary_weight:g})")
                      + ("" if a.against_threshold is None else
                         f" (rebalance threshold {a.against_threshold:g} against "
                         f"{a.rebalance_threshold:g})")}  # fmt: skip
    for k, v in ms.items():
        p25, p50, p75 = np.percentile(v, [25, 50, 75])
        print(f"  {names[k]:52s} {p50:7.1f} ms/step (p25-p75 {p25:.1f}-{p75:.1f})")
    alone, pair, this = (np.median(ms[k]) for k in ("alone", "pair", "this"))
    sp = alone / this
    ceiling = 2.0 * alone / pair
    per_round = np.median(ms["alone"] / ms["this"])
    print(f"speed-up 1 -> 2 ranks at 1 thread each: {sp:.2f} (medians; per round "
          f"{per_round:.2f}; goal >= 1.8)")  # fmt: skip
    print(f"this machine's ceiling (2 x alone / both at once): {ceiling:.2f}; the 2-rank "
          f"speed-up is {100 * sp / ceiling:.0f} % of it")  # fmt: skip
    # the ranks take turns alone (rank 0 in even rounds): consecutive rounds compare the two
    # vCPUs on almost the same state. A 2-rank step waits for the slower of them, whose
    # lead moves in spells of seconds that no balance of the work can follow
    m = ms["alone"].size // 2
    if m:
        vcpu = ms["alone"][1 : 2 * m : 2] / ms["alone"][0 : 2 * m : 2]
        win = [np.median(vcpu[i : i + 25]) for i in range(0, m - 24, 25)]
        print(f"the two vCPUs: rank 1's serial step over rank 0's, consecutive rounds: median "
              f"{np.median(vcpu):.3f} (p25-p75 {np.percentile(vcpu, 25):.3f}-"
              f"{np.percentile(vcpu, 75):.3f})"
              + (f"; medians of 25-pair windows {min(win):.3f}-{max(win):.3f}" if win else ""))  # fmt: skip
    for k in [q for q in ("this", "other") if q in ms]:
        share = r["comm_s"][k] / (1e-3 * ms[k].sum())
        parts = "; ".join(
            f"{q} {1e3 * v / n:.2f} ms a step" for q, v in r["part_s"][k].items() if v is not None
        )
        print(f"communication share of a step ({k}; slowest rank, waiting included): "
              f"{100 * share:.1f} %" + (f" ({parts})" if parts else "")
              + f"; the cuts moved {r['rebalances'][k]} times")  # fmt: skip
    if "other" in ms:
        ratio = ms["other"] / ms["this"]
        p25, p50, p75 = np.percentile(ratio, [25, 50, 75])
        print(f"other / this per round: {p50:.3f} (p25-p75 {p25:.3f}-{p75:.3f}); over all "
              f"rounds (what a run pays): {ms['other'].sum() / ms['this'].sum():.3f}")  # fmt: skip


@njit(cache=True)
def _pairs_in_cells(x, kind, n_own, s2, cell, counts, order, start):
    """(pairs, halo-halo pairs) of x (N, 3) closer than sqrt(s2), wall-wall left out, over
    a cell list of side sqrt(s2) (cell (N, 3) int, counts (3,), order, start)."""
    tot = 0
    hh = 0
    for i in range(x.shape[0]):
        for dz in range(-1, 2):
            z = cell[i, 2] + dz
            if z < 0 or z >= counts[2]:
                continue
            for dy in range(-1, 2):
                y = cell[i, 1] + dy
                if y < 0 or y >= counts[1]:
                    continue
                for dx in range(-1, 2):
                    xx = cell[i, 0] + dx
                    if xx < 0 or xx >= counts[0]:
                        continue
                    k = xx + counts[0] * (y + counts[1] * z)
                    for q in range(start[k], start[k + 1]):
                        j = order[q]
                        if j <= i or (kind[i] != 0 and kind[j] != 0):
                            continue
                        d = x[i] - x[j]
                        if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < s2:
                            tot += 1
                            if i >= n_own and j >= n_own:
                                hh += 1
    return tot, hh


def _count_pairs(x, kind, n_own, support):
    """(pairs, halo-halo pairs) within ``support`` of positions x (N, 3), wall-wall pairs
    left out as the rates do; entries >= n_own are halo. A plain cell-list loop, independent
    of the rates' search."""
    cell = ((x - x.min(axis=0)) / support).astype(np.int64)
    counts = cell.max(axis=0) + 1
    key = cell[:, 0] + counts[0] * (cell[:, 1] + counts[1] * cell[:, 2])
    order = np.argsort(key, kind="stable")
    start = np.searchsorted(key[order], np.arange(counts.prod() + 1))
    return _pairs_in_cells(x, kind, n_own, support * support, cell, counts, order, start)


def _profile(solvers, steps: int, names) -> None:
    """Self time per function (cProfile), ms a step, of each solver stepped in turn."""
    import cProfile
    import pstats

    profs = [cProfile.Profile() for _ in solvers]
    for _ in range(steps):
        for p, f in zip(profs, solvers, strict=True):
            p.enable()
            f.step()
            p.disable()
    tabs = []
    for p in profs:
        tab = {}
        for (fn, line, name), (_, _, tt, _, _) in pstats.Stats(p).stats.items():
            tab[f"{pathlib.Path(fn).name}:{line}({name})"] = 1e3 * tt / steps
        tabs.append(tab)
    keys = sorted(set().union(*tabs), key=lambda k: -sum(t.get(k, 0.0) for t in tabs))[:10]
    print(f"  cProfile self time, ms a step ({steps} steps each, interleaved):")
    print(
        f"    {'function':48s} "
        + " ".join(f"{n:>8s}" for n in names)
        + "  ranks - serial (ranks 0 and 1)"
    )
    for k in keys:
        v = [t.get(k, 0.0) for t in tabs]
        print(
            f"    {k[:48]:48s} "
            + " ".join(f"{x:8.2f}" for x in v)
            + f"  {sum(v[1:3]) - v[0]:+8.2f}"
        )


def split_in_one_process(dp: float, start: str | None, boundary_weight: float,
                         threads: int = 1, bare: bool = False):  # fmt: skip
    """The 3D dam break at ``dp`` (m) split as 2 ranks would split it, in this process:
    (the serial solver, the cut (m), [(rank's solver, its rows (n_r,), its halo's rows
    (h_r,), the same rank with no halo or None), ...] for ranks 0 and 1).

    ``start``: a checkpoint of the serial fluid (``start_state``) to cut instead of the
    fresh start. Each rank's solver takes a halo frozen at the cut's time, as
    DistributedFluid would send it (every other particle within one support of its slab);
    ``bare``: also each rank with no halo at all, whose rates lack the pairs across the cut
    (a cost measure). Every solver runs ``threads`` Numba threads (default one: the serial
    solver takes every core for this size)."""
    import dataclasses

    import fsi.api as api
    from fluid_sph.distributed import HaloBatch, _subset, balanced_cuts
    from fluid_sph.solver import FluidSolver

    built = api.build_scene("dam-break", dim=3, dp=dp, t_end=10.0).fluid
    cfg1 = dataclasses.replace(built.cfg, domain_lo=tuple(built.domain_lo),
                               domain_hi=tuple(built.domain_hi), threads=threads)  # fmt: skip
    full = FluidSolver(cfg1, built.state)
    full.c_ref = built.c_ref
    if start:  # the serial fluid at --t-start, cut where the ranks would cut it there
        full.restore_state(_load_start(start))
    full.update_eos()
    s, support = full.state, full.cfg.support
    # the cut DistributedFluid takes on 2 ranks (the same histogram, without the reductions)
    w = np.where(s.kind == 0, 1.0, boundary_weight)
    (cut,) = balanced_cuts(None, s.x[:, 0], weight=w, ranks=2)
    ax = s.x[:, 0]

    def rank_solver(mine, lo, hi, halo):
        local = FluidSolver(cfg1, _subset(s, mine))
        local.c_ref = full.c_ref
        if local._dry is not None:  # as DistributedFluid: the walls near a face stay in
            local._dry.set_faces(0, lo, hi)
        if halo is not None:
            local.set_halo_provider(lambda *_: halo)
        return local

    ranks = []
    for lo, hi in ((-np.inf, cut), (cut, np.inf)):
        mine = np.flatnonzero((ax >= lo) & (ax < hi))
        near = np.flatnonzero(
            ((ax >= lo - support) & (ax < lo)) | ((ax >= hi) & (ax < hi + support))
        )
        halo = HaloBatch(x=s.x[near].copy(), v=s.v[near].copy(), rho=s.rho[near].copy(),
                         p=s.p[near].copy(), c=s.c[near].copy(), m=s.m[near].copy(),
                         kind=s.kind[near].copy())  # fmt: skip
        ranks.append((rank_solver(mine, lo, hi, halo), mine, near,
                      rank_solver(mine, lo, hi, None) if bare else None))  # fmt: skip
    return full, cut, ranks


def alone(a) -> None:
    """The ranks' work without MPI and without a second busy core (see the docstring)."""
    from fsi.dryrun import cpu_model

    print(f"CPU: {cpu_model()}; one process, one thread; 3D dam break, dp {a.dp} m")
    full, cut, ranks = split_in_one_process(a.dp, a.start, a.boundary_weight, bare=a.halo_cost)
    if a.start:
        print(f"from t = {full.time:.4f} s")
    s, support = full.state, full.cfg.support
    serial_pairs, _ = _count_pairs(s.x, s.kind, s.n, support)
    print(f"cut at x = {cut:.4f} m (boundary weight {a.boundary_weight})")
    print(f"pairs the 3D rates evaluate (wall-wall left out): serial {serial_pairs:,}")
    tot = 0
    for r, (_, mine, near, _) in enumerate(ranks):
        x = np.concatenate([s.x[mine], s.x[near]])
        kind = np.concatenate([s.kind[mine], s.kind[near]])
        pairs, hh = _count_pairs(x, kind, mine.size, support)
        tot += pairs - hh  # the rates skip the pairs of two halo entries
        print(f"  rank {r}: {mine.size:,} particles + {near.size:,} halo: {pairs:,} pairs, "
              f"{hh:,} of them halo-halo (skipped)")  # fmt: skip
    print(f"  both ranks: {tot:,} pairs evaluated, {100 * (tot / serial_pairs - 1):+.1f} % "
          "against serial (the pairs across the cut are evaluated on both ranks)")  # fmt: skip
    solvers = [full] + [r[0] for r in ranks] + [r[3] for r in ranks if r[3] is not None]
    for f in solvers:
        for _ in range(a.warmup):
            f.step()
    ms = [[] for _ in solvers]
    for _ in range(a.steps):  # step by step, interleaved: the machine's drift hits all alike
        for k, f in enumerate(solvers):
            t0 = time.perf_counter()
            f.step()
            ms[k].append(1e3 * (time.perf_counter() - t0))
    for q in (25, 50):
        se, r0, r1 = (np.percentile(m, q) for m in ms[:3])
        print(f"  p{q} of {a.steps} steps: serial {se:.1f} ms, rank 0 alone {r0:.1f} ms, rank 1 "
              f"alone {r1:.1f} ms: the ranks' work is {(r0 + r1) / se:.3f} x the serial's")  # fmt: skip
        if a.halo_cost:
            b0, b1 = (np.percentile(m, q) for m in ms[3:])
            print(f"    without their halos: rank 0 {b0:.1f} ms, rank 1 {b1:.1f} ms, "
                  f"{(b0 + b1) / se:.3f} x the serial's; the halos cost "
                  + ", ".join(f"rank {r} {h - b:+.1f} ms ({100 * (h - b) / se:+.1f} % of the "
                              f"serial's step, {ranks[r][2].size:,} entries)"
                              for r, (h, b) in enumerate(((r0, b0), (r1, b1)))))  # fmt: skip
    if a.profile:
        names = ("serial", "rank 0", "rank 1", "r0 bare", "r1 bare")[: len(solvers)]
        _profile(solvers, a.steps, names)


def _command(ranks: int, threads: int, mode: str, a) -> tuple[list[str], dict]:
    """The mpiexec command line of one worker launch and its environment."""
    exe = pathlib.Path(sys.executable).with_name("mpiexec")
    cmd = [str(exe), "-n", str(ranks), sys.executable, __file__, "--worker", "--mode", mode,
           "--threads", str(threads), "--dp", str(a.dp), "--steps", str(a.steps),
           "--warmup", str(a.warmup), "--boundary-weight", str(a.boundary_weight),
           "--rebalance-threshold", str(a.rebalance_threshold)]  # fmt: skip
    if a.start:
        cmd += ["--start", a.start]
    return cmd, dict(os.environ, NUMBA_NUM_THREADS=str(threads))


def _run(cmd, env) -> tuple[str, str]:
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    return r.stdout, r.stderr


def launch(ranks: int, threads: int, mode: str, a) -> dict:
    cmd, env = _command(ranks, threads, mode, a)
    return _result(cmd, *_run(cmd, env))


def _result(cmd, stdout: str, stderr: str) -> dict:
    for line in stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"{cmd} failed:\n{stdout[-2000:]}\n{stderr[-3000:]}")


def launch_pair(a) -> list[dict]:
    """Two serial 1-thread runs of the whole problem at the same time (the ceiling)."""
    cmd, env = _command(1, 1, "serial", a)
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env, cwd=ROOT) for _ in range(2)]  # fmt: skip
    return [_result(cmd, *p.communicate()) for p in procs]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dp", type=float, default=0.01)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=3, help="launches of each configuration")
    ap.add_argument("--boundary-weight", type=float, default=None,
                    help="balance weight of a boundary particle (default the module's)")  # fmt: skip
    ap.add_argument("--alone", action="store_true",
                    help="the ranks' work in one process: pair counts, each rank timed alone")  # fmt: skip
    ap.add_argument("--profile", action="store_true",
                    help="with --alone: cProfile self times of the serial and each rank's step")  # fmt: skip
    ap.add_argument("--halo-cost", action="store_true",
                    help="with --alone: also each rank without its halo, in the same rounds")  # fmt: skip
    ap.add_argument("--interleaved", action="store_true",
                    help="serial, both-at-once and 2-rank steps interleaved in one launch")  # fmt: skip
    ap.add_argument("--against", default=None, metavar="DIR",
                    help="with --interleaved: also another tree's distributed fluid (A/B)")  # fmt: skip
    ap.add_argument("--against-weight", type=float, default=None, metavar="W",
                    help="with --against: that tree's boundary weight (default --boundary-weight; "
                    "--against this very tree then compares two weights)")  # fmt: skip
    ap.add_argument("--rebalance-threshold", type=float, default=None, metavar="T",
                    help="the distributed fluid's rebalance threshold (default the module's)")  # fmt: skip
    ap.add_argument("--against-threshold", type=float, default=None, metavar="T",
                    help="with --against: that tree's rebalance threshold (default "
                    "--rebalance-threshold; --against this very tree then compares two)")  # fmt: skip
    ap.add_argument("--t-start", type=float, default=0.0,
                    help="start every configuration from the serial fluid at this time, s "
                    "(made once into results/bench_mpi/, then reused): a developed flow, "
                    "where particles cross the cuts every step")  # fmt: skip
    ap.add_argument("--start", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--mode", default="serial", help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.boundary_weight is None:
        from fluid_sph.distributed import BOUNDARY_WEIGHT

        a.boundary_weight = BOUNDARY_WEIGHT
    if a.rebalance_threshold is None:
        from fluid_sph.distributed import REBALANCE_THRESHOLD

        a.rebalance_threshold = REBALANCE_THRESHOLD
    for name in ("rebalance_threshold", "against_threshold"):
        t = getattr(a, name)
        if t is not None and not (np.isfinite(t) and 0.0 < t <= 10.0):
            ap.error(f"--{name.replace('_', '-')} = {t} is outside (0, 10]")
    if a.against_threshold is not None and a.against is None:
        ap.error(f"--against-threshold = {a.against_threshold} needs --against")
    if a.profile and not a.alone:
        ap.error("--profile = True needs --alone (it profiles the ranks' solvers in one process)")
    if a.halo_cost and not a.alone:
        ap.error("--halo-cost = True needs --alone (it times the ranks' solvers in one process)")
    if a.against is not None and not (a.interleaved or a.worker):
        ap.error(f"--against = {a.against!r} needs --interleaved")
    for name in ("boundary_weight", "against_weight"):
        w = getattr(a, name)
        if w is not None and not (np.isfinite(w) and 0.0 <= w <= 1.0):
            ap.error(f"--{name.replace('_', '-')} = {w} is outside [0, 1]")
    if a.against_weight is not None and a.against is None:
        ap.error(f"--against-weight = {a.against_weight} needs --against")
    if a.interleaved and a.alone:
        ap.error("--interleaved and --alone are two different measurements: give one")
    if a.steps < 1 or a.warmup < 1:
        ap.error(f"--steps = {a.steps}, --warmup = {a.warmup}: both must be >= 1")
    if not (np.isfinite(a.t_start) and 0.0 <= a.t_start <= 3.0):
        ap.error(f"--t-start = {a.t_start} is outside [0, 3] s")
    if a.worker:
        if a.mode == "interleaved":
            interleaved_worker(a)
        else:
            worker(a)
        return
    a.start = start_state(a)
    if a.alone:
        alone(a)
        return
    if a.interleaved:
        interleaved(a)
        return
    from fsi.dryrun import cpu_model

    print(f"CPU: {cpu_model()}, {os.cpu_count()} logical CPUs; load average {os.getloadavg()}")
    print(f"3D dam break, dp {a.dp} m, {a.steps} timed steps after {a.warmup} warm-up steps"
          + (f" from t = {a.t_start:g} s" if a.t_start else ""))  # fmt: skip
    # the configurations interleaved, --repeat times: this machine's speed drifts from
    # minute to minute, so each figure is the median of its repeats
    runs = {"s1": [], "d2": [], "s1t2": [], "pair": []}
    for _ in range(a.repeat):
        runs["s1"].append(launch(1, 1, "serial", a))
        runs["d2"].append(launch(2, 1, "distributed", a))
        runs["s1t2"].append(launch(1, 2, "serial", a))
        two = launch_pair(a)  # the slower of the two: a 2-rank step waits for its slower rank
        runs["pair"].append(max(two, key=lambda r: r["ms_per_step"]))
    for key, rs in runs.items():
        print(f"  {key}: " + ", ".join(f"{r['ms_per_step']:.1f}" for r in rs) + " ms/step")
    s1, d2, s1t2, pair = (sorted(runs[k], key=lambda r: r["ms_per_step"])[a.repeat // 2]
                          for k in ("s1", "d2", "s1t2", "pair"))  # fmt: skip
    print(f"particles: {s1['particles']:,}")
    rows = [("1 rank x 1 thread (serial solver)", s1), ("2 ranks x 1 thread", d2),
            ("1 rank x 2 threads (serial solver)", s1t2),
            ("two serial runs at once (the slower)", pair)]  # fmt: skip
    for name, r in rows:
        print(f"  {name:38s} {r['ms_per_step']:8.1f} ms/step (median)")
    sp = s1["ms_per_step"] / d2["ms_per_step"]
    print(f"speed-up 1 -> 2 ranks at 1 thread each: {sp:.2f} (goal >= 1.8)")
    # each round's own ratio (its two launches a few seconds apart), which the drift over
    # the rounds moves less than the ratio of the medians
    per_round = sorted(
        r1["ms_per_step"] / r2["ms_per_step"] for r1, r2 in zip(runs["s1"], runs["d2"], strict=True)
    )
    print(
        "  per round (the serial launch and the 2-rank launch after it): median "
        f"{np.median(per_round):.2f}, rounds " + ", ".join(f"{q:.2f}" for q in per_round)
    )
    ceiling = 2.0 * s1["ms_per_step"] / pair["ms_per_step"]
    print(f"this machine's ceiling (2 x serial / the slower of two serial runs at once): "
          f"{ceiling:.2f}; the 2-rank speed-up is {100 * sp / ceiling:.0f} % of it")  # fmt: skip
    print(
        f"2 ranks x 1 thread against 1 rank x 2 threads: {s1t2['ms_per_step'] / d2['ms_per_step']:.2f}"
    )
    print(f"communication share of a step (slowest rank, waiting included): "
          f"{100 * d2['comm_share']:.1f} %")  # fmt: skip
    print("compute per rank (search + rates + leap-frog, the halo exchange's waits left out): "
          + ", ".join(f"{c:.1f}" for c in d2["compute_ms_per_rank"])
          + f" ms/step; fluid particles per rank {d2['fluid_particles_per_rank']} "
          f"(boundary weight {a.boundary_weight})")  # fmt: skip
    halo = d2["halo_per_rank"]
    print(f"particles per rank: {d2['particles_per_rank']}; halo received per rank and "
          f"evaluation: {halo:,.0f} ({100 * halo / (s1['particles'] / 2):.1f} % of its own), "
          f"{halo * d2['record_bytes'] / 1e6:.2f} MB; rebalances: {d2['rebalances']}")  # fmt: skip
    # weak scaling on paper: every rank keeps N/2 particles in a slab with two neighbours, so
    # it receives two faces of the halo the 2-rank run measured on its one face
    latency, bandwidth = 5e-6, 5e9  # s, B/s: an assumed cluster interconnect
    t_comp = d2["ms_per_step"] * (1 - d2["comm_share"]) * 1e-3
    own = s1["particles"] / 2
    print("weak scaling ON PAPER (not measured): N/2 particles per rank, slabs along the tank,")
    print(f"  from the measured halo ({halo:,.0f} particles a face) and compute time per step "
          f"({1e3 * t_comp:.1f} ms); assumed network: latency {latency * 1e6:.0f} us, bandwidth "
          f"{bandwidth / 1e9:.0f} GB/s; the halo and the migration go point to point to the "
          "partners (the two neighbouring slabs while each slab is wider than the halo's "
          "reach), the guards' verdict rides on the energies' reduction")  # fmt: skip
    for r in (8, 16, 32, 64):
        # 2 neighbours x (halo + migration) messages, and 2 reductions (dt; the energies with
        # the guards' and the migration's flags) of 2 log2(R) latency hops each (recursive
        # doubling)
        msgs = 2 * 2 + 2 * 2 * int(np.ceil(np.log2(r)))
        bytes_ = 2 * halo * d2["record_bytes"]
        t_comm = msgs * latency + bytes_ / bandwidth
        eff = t_comp / (t_comp * (1 + halo / own) + t_comm)  # one more face of pair work
        print(f"  {r:3d} ranks: {msgs} message latencies/step, {bytes_ / 1e6:.2f} MB/step/rank, "
              f"comm {1e3 * t_comm:.2f} ms, efficiency ~{100 * eff:.0f} %")  # fmt: skip


if __name__ == "__main__":
    main()
