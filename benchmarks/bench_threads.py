"""One thread against all for small fluids: where the solver's default switches.

``FluidSolver`` runs one Numba thread below ``solver.SERIAL_BELOW`` particles and all of
them from there on (tiny problems lose more to the threads' synchronisation than the second
core gives). This script measures where that pays on this machine: the dam break of ``fsi``
(``fsi.api.build_scene("dam-break", dim=..., dp=...)``) at a few spacings in 2D and 3D,
its fluid stepped with 1 and with all threads in turn, ``--rounds`` blocks of ``--steps``
steps each (the order swapped every round), after a warm-up.

It prints the CPU model and, for each size, the particle count, the median time per step
with each, the per-round ratio one thread / all (median, p25-p75: above 1, the threads pay)
and the solver's default thread count for that size.

Usage::

    .venv/bin/python benchmarks/bench_threads.py [--cases 2:0.015,2:0.01,3:0.075,3:0.05]
                                                 [--rounds 6] [--steps 200]
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

DEFAULT_CASES = "2:0.015,2:0.0125,2:0.01,2:0.007,3:0.075,3:0.06,3:0.04"


def _cases(text: str) -> list[tuple[int, float]]:
    out = []
    for item in text.split(","):
        try:
            dim, dp = item.split(":")
            case = (int(dim), float(dp))
        except ValueError:
            raise SystemExit(f"--cases: {item!r} is not DIM:DP (e.g. 2:0.01)") from None
        if case[0] not in (2, 3) or case[1] <= 0.0:
            raise SystemExit(f"--cases: {item!r}: DIM must be 2 or 3 and DP > 0")
        out.append(case)
    return out


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", default=DEFAULT_CASES, help="DIM:DP,... (dam-break spacings, m)")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--steps", type=int, default=200, help="steps per block (3D: a quarter)")
    a = ap.parse_args(argv)
    if a.rounds < 3 or a.steps < 1:
        ap.error(f"--rounds = {a.rounds} (>= 3), --steps = {a.steps} (>= 1)")
    return a


def main(argv=None) -> None:
    a = _parse(argv)
    import numba
    from bench_rates import cpu_model

    import fsi.api as api
    from fluid_sph.solver import default_threads

    every = numba.config.NUMBA_NUM_THREADS
    print(f"CPU: {cpu_model()}; 1 thread against {every}")
    if every < 2:
        raise SystemExit("one thread only (NUMBA_NUM_THREADS or the CPU count): nothing to compare")
    for dim, dp in _cases(a.cases):
        fluid = api.build_scene("dam-break", dim=dim, dp=dp).fluid
        steps = a.steps if dim == 2 else max(a.steps // 4, 1)
        for _ in range(20):  # compile or load, first sort
            fluid.step()
        times = {1: [], every: []}
        for r in range(a.rounds):
            for threads in (1, every) if r % 2 == 0 else (every, 1):
                fluid._threads = threads
                t0 = time.perf_counter()
                for _ in range(steps):
                    fluid.step()
                times[threads].append((time.perf_counter() - t0) / steps)
        ratio = [t1 / tn for t1, tn in zip(times[1], times[every], strict=True)]
        q = statistics.quantiles(ratio, n=4)
        n = fluid.state.n
        print(
            f"{dim}D dam break, dp {dp} m, {n} particles: 1 thread "
            f"{statistics.median(times[1]) * 1e3:.3f} ms a step, {every} threads "
            f"{statistics.median(times[every]) * 1e3:.3f} ms; ratio 1 / {every} median "
            f"{q[1]:.2f} (p25 {q[0]:.2f}, p75 {q[2]:.2f}); default {default_threads(n)} thread(s)"
        )


if __name__ == "__main__":
    main()
