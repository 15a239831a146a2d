"""How evenly the 3D pair loop's tiles share out over the threads, and what a scene's step
gets from the second thread.

Two figures for one scene (the README quotes both for the 3D dam break at dp 0.012 m and
the dam-break column at A2, dp 0.0075 m):

* the model: each tile of a colour of ``fluid_sph.rates._pairs_loop`` weighed by its fluid
  entries + 0.45 x its wall entries (the decomposition's boundary weight), summed over the
  six colours, split over T threads (a) in equal counts of tiles, as numba's OpenMP layer
  splits a prange over the tiles, and (b) by load, as ``rates.split_by_load`` does now. It
  prints the speed-up bound T x ideal / makespan of each. No timing: the same on any CPU.
* the measurement: ``fluid.step()`` of the built scene timed with 2, 1, 2, 1 threads
  (``--steps`` steps each after one warm step), and the speed-up of 2 threads over 1.

Usage::

    .venv/bin/python benchmarks/bench_tile_balance.py dam-break --set dim=3 --set dp=0.012
    .venv/bin/python benchmarks/bench_tile_balance.py dam-break-column --set dp=0.0075
"""

from __future__ import annotations

import argparse
import platform
import time

import numba
import numpy as np

from fluid_sph import neighbours
from fluid_sph.rates import split_by_load
from fsi.api import build_scene
from fsi.cli import _parse_sets


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def tile_loads(fluid) -> tuple[list[np.ndarray], tuple]:
    """Each colour's tile loads (fluid entries + 0.45 x wall entries), in task order."""
    s, cfg = fluid.state, fluid.cfg
    g = neighbours.make_grid(s.x, cfg.support, cfg.reach)
    c = np.minimum(np.floor((s.x - g.origin[: s.x.shape[1]]) / g.cell).astype(int),
                   g.counts[: s.x.shape[1]] - 1)  # fmt: skip
    reach = g.reach
    ny, nz = int(g.counts[1]), int(g.counts[2])
    n_outer, n_inner = (nz + reach - 1) // reach, (ny + reach - 1) // reach
    load = np.zeros((n_outer, n_inner))
    np.add.at(load, (c[:, 2] // reach, c[:, 1] // reach), np.where(s.kind == 0, 1.0, 0.45))
    colours = []
    for colour in range(6):
        p_out, p_in = colour % 2, colour // 2
        no = (n_outer - p_out + 1) // 2
        ni = (n_inner - p_in + 2) // 3
        t = np.arange(no * ni)
        so, si = p_out + 2 * (t // ni), p_in + 3 * (t % ni)
        ok = (so < n_outer) & (si < n_inner)
        tl = np.zeros(t.size)
        tl[ok] = load[so[ok], si[ok]]
        colours.append(tl)
    return colours, (s.n, tuple(int(k) for k in g.counts), n_outer, n_inner)


def bounds_of_splits(colours, threads: int) -> tuple[float, float]:
    """Speed-up bounds (equal tile counts, split by load) over the six colours."""
    ideal = by_count = by_load = 0.0
    for tl in colours:
        n = tl.size
        eq = [(n * k) // threads for k in range(threads + 1)]
        by_count += max(tl[eq[k] : eq[k + 1]].sum() for k in range(threads))
        b = split_by_load(tl, threads)
        by_load += max(tl[b[k] : b[k + 1]].sum() for k in range(threads))
        ideal += tl.sum() / threads
    return threads * ideal / by_count, threads * ideal / by_load


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--steps", type=int, default=15, help="timed steps per figure")
    ap.add_argument("--threads", type=int, default=2, help="threads of the split and timing")
    a = ap.parse_args(argv)
    if a.steps < 1 or a.threads < 2:
        ap.error(f"--steps {a.steps} must be >= 1 and --threads {a.threads} >= 2")
    sc = build_scene(a.scene, **_parse_sets(a.set), snapshot_times="none",
                     field_interval=0.0)  # fmt: skip
    f = sc.fluid
    if f is None or f.cfg.dim != 3:
        ap.error(f"scene {a.scene!r} with these settings has no 3D fluid (the pair loop is 3D)")
    colours, (n, counts, no, ni) = tile_loads(f)
    eq, ld = bounds_of_splits(colours, a.threads)
    print(f"CPU: {_cpu()}; {a.scene} {a.set}: {n} particles, cells {counts}, tiles {no} x {ni}")
    print(f"model, {a.threads} threads: speed-up bound {eq:.2f} with equal tile counts, "
          f"{ld:.2f} split by load")  # fmt: skip
    out = []
    for threads in (a.threads, 1, a.threads, 1):
        f._threads = threads
        numba.set_num_threads(threads)
        f.step()
        t0 = time.perf_counter()
        for _ in range(a.steps):
            f.step()
        out.append((threads, (time.perf_counter() - t0) / a.steps * 1e3))
    print("measured, ms a step: " + ", ".join(f"{t} thread(s) {ms:.1f}" for t, ms in out))
    many = out[0][1] + out[2][1]
    print(f"measured: speed-up of {a.threads} threads over 1: {(out[1][1] + out[3][1]) / many:.2f}")


if __name__ == "__main__":
    main()
