"""The counting sort of the neighbour search on fsi's dam break: serial against chunked.

``fluid_sph.neighbours.counting_sort`` puts the particles' cell keys in order at every rates
evaluation (and, every ``sort_interval`` evaluations, the particles themselves). It takes one
chunk per thread (``counting_sort_chunked``) only where the cells are fewer than half the
keys, and the serial sort (``counting_sort_serial``) otherwise. Before, it took the chunks
whenever there were 20,000 keys or more.

This script builds the dam break (``--dim 3``, ``--dp 0.01`` m by default), steps it
``--warm`` steps, and at each of ``--threads`` prints:

* the sort of the scene's keys alone: chunked, serial, and what ``counting_sort`` picks
  (medians of ``--calls`` calls in turn);
* the whole step of two copies of the solver, stepped in turn ``--steps`` times: one with
  the chunked sort at 20,000 keys or more (the rule before), one with ``counting_sort`` as it
  is. Their states must stay the same bit for bit (the two sorts give the same order): it
  prints the largest difference of x, v and rho.

Usage::

    .venv/bin/python benchmarks/bench_sort.py [--dim 3] [--dp 0.01] [--warm 20] [--steps 30] [--calls 30] [--threads 1,2]
"""

from __future__ import annotations

import argparse
import copy
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=3)
    ap.add_argument("--dp", type=float, default=0.01)
    ap.add_argument("--warm", type=int, default=20, help="steps before timing")
    ap.add_argument("--steps", type=int, default=30, help="steps timed, each solver in turn")
    ap.add_argument("--calls", type=int, default=30, help="calls of the sort alone")
    ap.add_argument("--threads", default="1,2", help="comma-separated Numba thread counts")
    a = ap.parse_args(argv)
    if a.dim not in (2, 3):
        ap.error(f"--dim = {a.dim} is not 2 or 3")
    if not 0.004 <= a.dp <= 0.1:
        ap.error(f"--dp = {a.dp} m is outside [0.004, 0.1]")
    for name in ("warm", "steps", "calls"):
        if getattr(a, name) < 1:
            ap.error(f"--{name} = {getattr(a, name)} must be >= 1")
    try:
        a.threads = [int(t) for t in a.threads.split(",")]
    except ValueError:
        ap.error(f"--threads = {a.threads!r} is not a comma-separated list of integers")
    if not a.threads or min(a.threads) < 1:
        ap.error(f"--threads = {a.threads} must each be >= 1")
    return a


def _old_rule(neighbours):
    """counting_sort as it was: one chunk per thread from PARALLEL_SORT_MIN keys on."""
    import numba

    def sort(keys, n_cells):
        many = keys.shape[0] >= neighbours.PARALLEL_SORT_MIN
        chunks = numba.get_num_threads() if many else 1
        return neighbours.counting_sort_chunked(keys, n_cells, chunks)

    return sort


def main(argv=None) -> None:
    a = _parse(argv)
    import numba

    import fsi.api as api
    from fluid_sph import neighbours

    try:
        cpu = next(
            line.split(":", 1)[1].strip()
            for line in open("/proc/cpuinfo")
            if line.startswith("model name")
        )
    except (OSError, StopIteration):
        cpu = "unknown"
    print(f"CPU: {cpu}, {numba.config.NUMBA_NUM_THREADS} Numba threads at most")
    fluid = api.build_scene("dam-break", dim=a.dim, dp=a.dp, t_end=10.0).fluid
    for _ in range(a.warm):
        fluid.step()
    s = fluid.state
    grid = neighbours.make_grid(s.x, fluid.cfg.support, fluid.cfg.reach)
    keys = np.empty(s.n, dtype=np.int64)
    neighbours.cell_index(s.x, grid.origin, grid.cell, grid.counts, keys)
    print(
        f"{a.dim}D dam break, dp {a.dp:g} m: {s.n:,} particles, {grid.n_cells:,} cells of "
        f"the sort's grid, after {a.warm} steps"
    )
    new_sort = neighbours.counting_sort
    old_sort = _old_rule(neighbours)
    for threads in a.threads:
        if threads > numba.config.NUMBA_NUM_THREADS:
            print(f"  {threads} threads: more than Numba has, skipped")
            continue
        numba.set_num_threads(threads)
        picked = "chunked" if threads > 1 and 2 * grid.n_cells < s.n else "serial"
        variants = {
            f"chunked ({threads})": lambda t=threads: neighbours.counting_sort_chunked(
                keys, grid.n_cells, t
            ),
            "serial": lambda: neighbours.counting_sort_serial(keys, grid.n_cells),
        }
        times = {k: [] for k in variants}
        for f in variants.values():
            f()
        for _ in range(a.calls):
            for k, f in variants.items():
                t0 = time.perf_counter()
                f()
                times[k].append(time.perf_counter() - t0)
        alone = ", ".join(f"{k} {1e3 * np.median(v):.3f} ms" for k, v in times.items())
        print(f"  {threads} thread(s): the sort alone {alone}; counting_sort takes {picked}")
        # the whole step, two copies stepped in turn
        solvers = {"before": copy.deepcopy(fluid), "now": copy.deepcopy(fluid)}
        for sv in solvers.values():
            sv._threads = threads
        rules = {"before": old_sort, "now": new_sort}
        steps = {k: [] for k in solvers}
        try:
            for _ in range(a.steps):
                for k, sv in solvers.items():
                    neighbours.counting_sort = rules[k]
                    t0 = time.perf_counter()
                    sv.step()
                    steps[k].append(time.perf_counter() - t0)
        finally:
            neighbours.counting_sort = new_sort
        sb, sn = solvers["before"].state, solvers["now"].state
        dev = max(float(np.max(np.abs(getattr(sb, f) - getattr(sn, f)))) for f in ("x", "v", "rho"))
        mb, mn = (np.median(steps[k]) for k in ("before", "now"))
        ratio = np.median(np.array(steps["before"]) / np.array(steps["now"]))
        print(
            f"  {threads} thread(s): step {1e3 * mb:.2f} ms before, {1e3 * mn:.2f} ms now "
            f"(medians of {a.steps} in turn); before / now per step {ratio:.3f}; "
            f"state deviation {dev:.3g}"
        )


if __name__ == "__main__":
    main()
