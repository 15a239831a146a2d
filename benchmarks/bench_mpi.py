"""Strong scaling of the distributed fluid (fluid_sph.distributed) from 1 to 2 ranks.

The 3D dam break of ``fsi`` (scene ``dam-break``, ``--dim 3``) at ``--dp`` (default 0.01 m:
about 210,000 particles, fluid and boundary) is stepped ``--steps`` times after
``--warmup`` steps (Numba compilation, first sort) in four configurations, each a fresh
``mpiexec`` launch of this script in worker mode:

* 1 rank x 1 thread: the plain :class:`fluid_sph.solver.FluidSolver` (the serial path);
* 2 ranks x 1 thread: :class:`fluid_sph.distributed.DistributedFluid`;
* 1 rank x 2 threads and 2 ranks x 1 thread again: the same total threads.

It prints the CPU model, the time per step of each, the speed-ups (goal: >= 1.8 from 1 to
2 ranks at one thread each), the communication share of a step (halo exchange, migration,
the reductions; the slowest rank's), the halo volume per rank and the messages per step,
and a weak-scaling estimate for 8-64 ranks on paper (stated as such) from those measured
figures and an assumed network (latency and bandwidth printed with it).

Usage::

    .venv/bin/python benchmarks/bench_mpi.py [--dp 0.01] [--steps 40] [--warmup 5] [--repeat 3]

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
            fluid, comm, threads=args.threads, boundary_weight=args.boundary_weight
        )
    # the plain solver runs NUMBA_NUM_THREADS threads, which launch() sets to args.threads
    for _ in range(args.warmup):
        fluid.step()
    comm.Barrier()
    c0 = getattr(fluid, "comm_time", 0.0)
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
        busy = tm["search"] + tm["rates"] + tm["advance"] - busy0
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


def launch(ranks: int, threads: int, mode: str, a) -> dict:
    exe = pathlib.Path(sys.executable).with_name("mpiexec")
    cmd = [str(exe), "-n", str(ranks), sys.executable, __file__, "--worker", "--mode", mode,
           "--threads", str(threads), "--dp", str(a.dp), "--steps", str(a.steps),
           "--warmup", str(a.warmup), "--boundary-weight", str(a.boundary_weight)]  # fmt: skip
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    for line in r.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"{cmd} failed:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dp", type=float, default=0.01)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=3, help="launches of each configuration")
    ap.add_argument("--boundary-weight", type=float, default=None,
                    help="balance weight of a boundary particle (default the module's)")  # fmt: skip
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--mode", default="serial", help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.boundary_weight is None:
        from fluid_sph.distributed import BOUNDARY_WEIGHT

        a.boundary_weight = BOUNDARY_WEIGHT
    if a.worker:
        worker(a)
        return
    from fsi.dryrun import cpu_model

    print(f"CPU: {cpu_model()}, {os.cpu_count()} logical CPUs; load average {os.getloadavg()}")
    print(f"3D dam break, dp {a.dp} m, {a.steps} timed steps after {a.warmup} warm-up steps")
    # the configurations interleaved, --repeat times: this machine's speed drifts from
    # minute to minute, so each figure is the median of its repeats
    runs = {"s1": [], "d2": [], "s1t2": []}
    for _ in range(a.repeat):
        runs["s1"].append(launch(1, 1, "serial", a))
        runs["d2"].append(launch(2, 1, "distributed", a))
        runs["s1t2"].append(launch(1, 2, "serial", a))
    for key, rs in runs.items():
        print(f"  {key}: " + ", ".join(f"{r['ms_per_step']:.1f}" for r in rs) + " ms/step")
    s1, d2, s1t2 = (sorted(runs[k], key=lambda r: r["ms_per_step"])[a.repeat // 2]
                    for k in ("s1", "d2", "s1t2"))  # fmt: skip
    print(f"particles: {s1['particles']:,}")
    rows = [("1 rank x 1 thread (serial solver)", s1), ("2 ranks x 1 thread", d2),
            ("1 rank x 2 threads (serial solver)", s1t2)]  # fmt: skip
    for name, r in rows:
        print(f"  {name:38s} {r['ms_per_step']:8.1f} ms/step (median)")
    sp = s1["ms_per_step"] / d2["ms_per_step"]
    print(f"speed-up 1 -> 2 ranks at 1 thread each: {sp:.2f} (goal >= 1.8)")
    print(
        f"2 ranks x 1 thread against 1 rank x 2 threads: {s1t2['ms_per_step'] / d2['ms_per_step']:.2f}"
    )
    print(f"communication share of a step (slowest rank, waiting included): "
          f"{100 * d2['comm_share']:.1f} %")  # fmt: skip
    print("compute per rank (search + rates + leap-frog): "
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
          f"{bandwidth / 1e9:.0f} GB/s; the halo and the migration as exchanges with the two "
          "neighbours (today they use alltoall, R - 1 messages a rank, fine at 2 ranks, to "
          "be replaced by neighbour sends before 8+)")  # fmt: skip
    for r in (8, 16, 32, 64):
        # 2 neighbours x (halo + migration) messages, and 3 reductions (dt, guards, energies)
        # of 2 log2(R) latency hops each (recursive doubling)
        msgs = 2 * 2 + 3 * 2 * int(np.ceil(np.log2(r)))
        bytes_ = 2 * halo * d2["record_bytes"]
        t_comm = msgs * latency + bytes_ / bandwidth
        eff = t_comp / (t_comp * (1 + halo / own) + t_comm)  # one more face of pair work
        print(f"  {r:3d} ranks: {msgs} message latencies/step, {bytes_ / 1e6:.2f} MB/step/rank, "
              f"comm {1e3 * t_comm:.2f} ms, efficiency ~{100 * eff:.0f} %")  # fmt: skip


if __name__ == "__main__":
    main()
