"""What the rates' pass over dry walls leaves (``fluid_sph.rates._dry``), on fsi's dam break.

A wall particle pairs only with fluid particles, so a wall farther than one kernel support
from every fluid particle (a dry wall) adds nothing to any sum. This script builds the dam
break (``--dim 3``, ``--dp 0.01`` m by default), counts its wall particles and the wet ones
among them (within one support of a fluid particle, found over a cell list of one support),
and times ``FluidSolver.compute_rates`` on two solvers, called in turn ``--calls`` times at
each of ``--threads``: the whole particle set, and the same set without its dry walls. The
fluid particles' rates of the two must agree to round-off (the order of the terms in a sum
differs, the pairs do not): it prints the largest difference over the largest value. The
gap between the two timings is what the dry walls still cost (their packing and sort, the
fluid's candidates in their cells).

Usage::

    .venv/bin/python benchmarks/bench_dry_walls.py [--dim 3] [--dp 0.01] [--calls 15] [--threads 1,2]
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time

import numpy as np
from numba import njit

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))


@njit(cache=True)
def wet_walls(x, fluid, s):
    """(n,) bool: True for fluid particles and for walls within s (m) of a fluid particle."""
    n, dim = x.shape
    lo = np.empty(dim)
    nc = np.empty(3, dtype=np.int64)
    nc[:] = 1
    for d in range(dim):
        lo[d] = x[:, d].min()
        nc[d] = int((x[:, d].max() - lo[d]) / s) + 1
    cell = np.zeros((n, 3), dtype=np.int64)
    key = np.empty(n, dtype=np.int64)
    for i in range(n):
        for d in range(dim):
            cell[i, d] = int((x[i, d] - lo[d]) / s)
        key[i] = cell[i, 0] + nc[0] * (cell[i, 1] + nc[1] * cell[i, 2])
    order = np.argsort(key)
    start = np.zeros(nc[0] * nc[1] * nc[2] + 1, dtype=np.int64)
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(start.shape[0] - 1):
        start[c + 1] += start[c]
    rz = 1 if dim == 3 else 0
    out = fluid.copy()
    for i in range(n):
        if fluid[i]:
            continue
        for dz in range(-rz, rz + 1):
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    cx, cy, cz = cell[i, 0] + dx, cell[i, 1] + dy, cell[i, 2] + dz
                    if min(cx, cy, cz) < 0 or cx >= nc[0] or cy >= nc[1] or cz >= nc[2]:
                        continue
                    k = cx + nc[0] * (cy + nc[1] * cz)
                    for q in range(start[k], start[k + 1]):
                        j = order[q]
                        if fluid[j] and np.sum((x[i] - x[j]) ** 2) < s * s:
                            out[i] = True
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dim", type=int, default=3)
    ap.add_argument("--dp", type=float, default=0.01)
    ap.add_argument("--calls", type=int, default=15)
    ap.add_argument("--threads", default="1,2", help="comma-separated Numba thread counts")
    a = ap.parse_args()
    if a.dim not in (2, 3):
        ap.error(f"--dim = {a.dim} must be 2 or 3")
    if not (np.isfinite(a.dp) and 0.002 <= a.dp <= 0.1):
        ap.error(f"--dp = {a.dp} is outside [0.002, 0.1] m")
    if a.calls < 3:
        ap.error(f"--calls = {a.calls}: at least 3 are needed for a median")
    threads = [int(t) for t in a.threads.split(",")]
    if any(t < 1 for t in threads):
        ap.error(f"--threads = {a.threads!r}: each count must be >= 1")

    import fsi.api as api
    from fluid_sph.distributed import _subset
    from fluid_sph.solver import FluidSolver
    from fsi.dryrun import cpu_model

    built = api.build_scene("dam-break", dim=a.dim, dp=a.dp, t_end=10.0).fluid
    s = built.state
    fl = s.kind == 0
    keep = wet_walls(s.x, fl, built.cfg.support)
    print(f"CPU: {cpu_model()}; dam break, {a.dim}D, dp {a.dp} m: {s.n:,} particles, "
          f"{int(fl.sum()):,} fluid, {int((~fl).sum()):,} walls, {int((keep & ~fl).sum()):,} "
          "of them within a support of the water")  # fmt: skip
    for th in threads:
        cfg = dataclasses.replace(built.cfg, domain_lo=tuple(built.domain_lo),
                                  domain_hi=tuple(built.domain_hi), threads=th)  # fmt: skip
        solvers = {}
        for name, idx in (("all", np.arange(s.n)), ("no dry walls", np.flatnonzero(keep))):
            sv = FluidSolver(cfg, _subset(s, idx))
            sv.c_ref = built.c_ref
            sv.compute_rates()
            solvers[name] = sv
        ms = {k: [] for k in solvers}
        for _ in range(a.calls):  # in turn: the VM's drift hits both alike
            for k, sv in solvers.items():
                t0 = time.perf_counter()
                sv.compute_rates()
                ms[k].append(1e3 * (time.perf_counter() - t0))
        med = {k: float(np.median(v)) for k, v in ms.items()}
        p, q = solvers["all"].state, solvers["no dry walls"].state
        ip, iq = np.argsort(p.pid), np.argsort(q.pid)
        fp, fq = p.kind[ip] == 0, q.kind[iq] == 0
        dev = np.abs(p.acc[ip][fp] - q.acc[iq][fq]).max() / np.abs(p.acc[ip][fp]).max()
        print(f"  {th} thread(s): compute_rates median {med['all']:.1f} ms with every wall, "
              f"{med['no dry walls']:.1f} ms without the dry walls "
              f"(ratio {med['all'] / med['no dry walls']:.2f}); fluid acc deviation "
              f"{dev:.1e} of the largest")  # fmt: skip


if __name__ == "__main__":
    main()
