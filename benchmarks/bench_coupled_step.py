"""Wall time of a coupled scene's steps through the runner, and where it goes.

Builds a scene (default: the dam-break column at A2, dp = 0.0075 m, 169,526 particles),
runs it for ``--t-end`` s with ``fsi.runner.run`` (no field output, no snapshots) and prints
the CPU, ms a step and the summary's ``wall_time_shares`` (fluid, contact, solid, gauges
and output, other). The first step's Numba compilation is outside the clock only on a warm
cache: run it once first. ``--profile N`` also prints cProfile's top N functions by self
time (the profiler slows the Python parts, so the ms a step are then not comparable).

An A/B of two trees: run it from a clone of each, in turn, a few times each::

    cd /tmp/before && PYTHONPATH=/tmp/before /work/main/.venv/bin/python \\
        /tmp/before/benchmarks/bench_coupled_step.py
    cd /work/main && .venv/bin/python benchmarks/bench_coupled_step.py
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
import time

from fsi.api import build_scene
from fsi.cli import _parse_sets
from fsi.dryrun import cpu_model
from fsi.runner import run


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="dam-break-column")
    ap.add_argument("--dp", type=float, default=0.0075, help="particle spacing, m")
    ap.add_argument("--t-end", type=float, default=0.004, help="simulated time, s")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--profile", type=int, default=0, metavar="N", help="cProfile's top N")
    a = ap.parse_args(argv)
    if a.dp <= 0 or a.t_end <= 0 or a.profile < 0:
        ap.error(f"--dp {a.dp} and --t-end {a.t_end} must be > 0, --profile {a.profile} >= 0")
    scene = build_scene(a.scene, dp=a.dp, t_end=a.t_end, field_interval=0.0,
                        snapshot_times="none", **_parse_sets(a.set))  # fmt: skip
    prof = cProfile.Profile() if a.profile else None
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        if prof:
            prof.enable()
        res = run(scene, out, progress=False)
        if prof:
            prof.disable()
        wall = time.perf_counter() - t0
    s = res.summary
    shares = ", ".join(f"{k} {100 * v:.1f} %" for k, v in s["wall_time_shares"].items())
    print(f"CPU: {cpu_model()}; {a.scene} dp {a.dp:g} m, {s['steps']} steps, "
          f"{s.get('numba_threads')} threads: {wall:.2f} s, "
          f"{1e3 * wall / max(s['steps'], 1):.1f} ms a step; {shares}")  # fmt: skip
    if prof:
        pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(a.profile)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
