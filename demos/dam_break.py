"""Dam break over a dry bed: the surge front against Martin & Moyce (1952), and what dp costs.

A water column of width a = 0.1 m and height 2a collapses in a 2D tank. The script runs it at
two particle spacings, prints the front error against the measured front and the wall time,
so the accuracy/speed trade is on one screen.

Run: ``python demos/dam_break.py`` or ``mpiexec -n 2 python demos/dam_break.py`` (the fluid is
divided over the ranks, fluid_sph.distributed; rank 0 writes).
``FSI_DEMO_QUICK=1`` runs one coarse spacing for a short time.
"""

import os

import fsi

QUICK = os.environ.get("FSI_DEMO_QUICK", "") == "1"
try:
    from mpi4py import MPI

    RANK = MPI.COMM_WORLD.rank
except ImportError:  # pragma: no cover
    RANK = 0
say = print if RANK == 0 else (lambda *a, **k: None)

a = 0.1  # column width, m
spacings = [0.02] if QUICK else [0.01, 0.005]
t_end = 0.1 if QUICK else 0.3

say(f"{'dp [m]':>8} {'particles':>10} {'wall [s]':>9} {'front [m]':>10} {'MM error':>9}")
for dp in spacings:
    res = fsi.run(
        "dam-break",
        out=f"results/demo-dam-break/dp{dp}",
        progress=False,
        dp=dp,
        t_end=t_end,
        column_width=a,
        column_height=2 * a,
        tank_length=0.8,
        tank_height=0.3,
        field_interval=0.02,
    )
    r = res.results
    err = r.get("martin_moyce_mean_abs_rel_error", float("nan"))
    n = res.summary["particles"]["total"]
    say(
        f"{dp:8.4f} {n:10d} {res.summary['wall_time_s']:9.1f} {r['front_final_m']:10.4f} {err:9.3f}"
    )
if "distributed" in res.summary:  # under mpiexec -n N: how the last run divided the fluid
    dist = res.summary["distributed"]
    say(f"particles per rank: {dist['particles_per_rank']} ({dist['decomposition']})")
say("outputs in results/demo-dam-break/ (open particles.xdmf in ParaView)")
