"""The dry walls left out of the rates (``fluid_sph.drywalls``): the step with and without.

A fixed wall that no fluid particle reaches has no pair and no rate. ``FluidConfig.dry_walls``
(the scenes' ``dry_walls`` parameter, on by default) leaves such walls out of the rates'
cell list and finds them again once the fluid may have moved a skin (``dry_wall_skin``, a
fraction of the support). This script builds a scene twice (``--scene``, default the 3D dam
break at ``--dp`` 0.01 m; ``--set NAME=VALUE`` for any other parameter), with
``dry_walls`` on and off, optionally takes both to the state at ``--t-start`` (the serial
fluid's checkpoint that ``benchmarks/bench_mpi.py --t-start`` writes under
``results/bench_mpi/``, made here if missing; 3D dam break only), and steps the two fluids in turn ``--steps``
times at each of ``--threads`` (the VM's drift hits both alike). It prints the CPU, the
walls, the dry walls at the last search for them, the searches, the median ms a step of each, the
median of the per-step ratios, and whether the two states are the same bit for bit (they
must be: the dry walls change no sum).

Usage::

    .venv/bin/python benchmarks/bench_dry_walls.py [--scene dam-break] [--dim 3] [--dp 0.01] [--t-start 0.2] [--steps 40] [--threads 1,2] [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: the state fields compared between the two fluids
FIELDS = ("x", "v", "rho", "e", "p", "c", "acc", "drho", "de")


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="dam-break")
    ap.add_argument("--dim", type=int, default=3)
    ap.add_argument("--dp", type=float, default=0.01)
    ap.add_argument("--t-start", type=float, default=0.0, help="s; 0: the scene's start")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--threads", default="1,2", help="comma-separated Numba thread counts")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    a = ap.parse_args(argv)
    if a.dim not in (2, 3):
        ap.error(f"--dim = {a.dim} must be 2 or 3")
    if not (np.isfinite(a.dp) and 0.002 <= a.dp <= 0.1):
        ap.error(f"--dp = {a.dp} is outside [0.002, 0.1] m")
    if a.steps < 3:
        ap.error(f"--steps = {a.steps}: at least 3 are needed for a median")
    if not (np.isfinite(a.t_start) and a.t_start >= 0):
        ap.error(f"--t-start = {a.t_start} s must be >= 0")
    try:
        a.threads = [int(t) for t in a.threads.split(",")]
    except ValueError:
        ap.error(f"--threads = {a.threads!r}: comma-separated integers")
    if any(t < 1 for t in a.threads):
        ap.error(f"--threads = {a.threads}: each count must be >= 1")
    a.overrides = {}
    for item in a.set:
        name, eq, value = item.partition("=")
        if not eq or name in ("dry_walls", "dim", "dp"):
            ap.error(f"--set {item!r}: NAME=VALUE, any scene parameter but dry_walls, dim, dp")
        a.overrides[name] = value
    return a


def _fluid(a, on: bool, threads: int):
    import fsi.api as api

    params = dict(a.overrides, dim=a.dim, dp=a.dp, dry_walls=on)
    fluid = api.build_scene(a.scene, **params).fluid
    fluid._threads = threads
    if a.t_start > 0:
        if a.scene != "dam-break" or a.dim != 3:
            raise SystemExit("bench_dry_walls: --t-start needs --scene dam-break --dim 3")
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from bench_mpi import start_state  # the serial fluid's state there, made once

        with np.load(start_state(a)) as z:
            fluid.restore_state({k: z[k] for k in z.files})
    return fluid


def main(argv=None) -> None:
    a = _parse(argv)
    from fsi.dryrun import cpu_model

    for th in a.threads:
        on, off = _fluid(a, True, th), _fluid(a, False, th)
        s = on.state
        walls = int(np.count_nonzero(s.kind != 0))
        if th == a.threads[0]:
            print(f"CPU: {cpu_model()}; {a.scene}, {a.dim}D, dp {a.dp} m, t = {on.time:.3g} s: "
                  f"{s.n:,} particles, {s.n - walls:,} fluid, {walls:,} walls")  # fmt: skip
        for f in (on, off):  # compiles, and the first rebuild
            f.step()
        ms_on, ms_off = [], []
        for _ in range(a.steps):
            t0 = time.perf_counter()
            on.step()
            t1 = time.perf_counter()
            off.step()
            t2 = time.perf_counter()
            ms_on.append(1e3 * (t1 - t0))
            ms_off.append(1e3 * (t2 - t1))
        same = all(np.array_equal(getattr(on.state, k), getattr(off.state, k)) for k in FIELDS)
        same = same and on.energy == off.energy
        dry = on._dry
        ratio = np.median(np.array(ms_off) / np.array(ms_on))
        print(f"  {th} thread(s), {a.steps} steps to t = {on.time:.4g} s: {dry.count:,} dry walls "
              f"at the last of {dry.searches} searches; a step {np.median(ms_on):.2f} ms with "
              f"dry walls left out, {np.median(ms_off):.2f} ms with every wall: per-step "
              f"ratio {ratio:.3f}; states bit for bit the same: {same}")  # fmt: skip


if __name__ == "__main__":
    main()
