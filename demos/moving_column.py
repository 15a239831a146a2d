"""A column driven through still water (paper section 5): contact force against Morison.

The three cross-sections of the paper (hollow cylinder, square, diamond) are driven at
1.4 m/s through 0.1 m of water; the script prints, for each, the mean contact force over the
constant-speed phase against the Morison force of eq 39 with the elevation eta measured at
the column and with eta = 0, and the wall time, so the model's accuracy and cost are on one
screen.

Run: ``python demos/moving_column.py`` or ``mpiexec -n 2 python demos/moving_column.py``
(the fluid is
divided over the ranks, fluid_sph.distributed; rank 0 writes).
``FSI_DEMO_QUICK=1`` runs a coarse, short version (a faster ramp, 0.3 s).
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

sections = ["hollow-cylinder"] if QUICK else ["hollow-cylinder", "square", "diamond"]
quick = dict(dp=0.025, t_end=0.3, rest_time=0.05, ramp_end=0.15) if QUICK else {}

say(f"{'section':>16} {'F mean [N]':>11} {'Morison eta':>12} {'eta = 0':>9} {'error':>7} "
    f"{'wall [s]':>9}")  # fmt: skip
for section in sections:
    res = fsi.run(
        "moving-column",
        out=f"results/demo-moving-column/{section}",
        progress=False,
        section=section,
        snapshot_times="none",
        field_interval=0.0,
        **quick,
    )
    r = res.results
    say(
        f"{section:>16} {r['force_mean_N']:11.2f} {r['morison_with_eta_mean_N']:12.2f} "
        f"{r['morison_without_eta_mean_N']:9.2f} "
        f"{100 * r['force_vs_morison_eta_relative_error']:+6.1f}% "
        f"{res.summary['wall_time_s']:9.1f}"
    )
if "distributed" in res.summary:  # under mpiexec -n N: how the fluid was divided
    say(f"particles per rank: {res.summary['distributed']['particles_per_rank']}")
say("outputs in results/demo-moving-column/ (forces.png, eta.png, summary.json)")
