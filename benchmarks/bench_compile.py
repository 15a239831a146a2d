"""Compile time of each kernel of a scene's first step, and a hash of a stepped state.

``--compile`` (default): in a fresh Numba cache (a temporary folder), this one process
compiles the kernels ``fsi.precompile.kernels(dim, contact)`` lists, one after the other in
their listed order, and prints the CPU seconds of each next to its cost hint (the hints
order the groups the cold start's two processes take; callees shared with an earlier
kernel are compiled once, so a later kernel can read lower than it costs alone).

``--hash STEPS``: the sha1 of the positions and densities of ``fsi``'s 3D dam break
(``--dp``) after STEPS steps, and its time. For A/B of round-off: two trees that give the
same hash step the same bits; run twice on a fresh clone, it shows whether code compiled
in this process and code loaded from the cache agree (``fluid_sph.precompile.FROM_CACHE``).

Usage::

    .venv/bin/python benchmarks/bench_compile.py [--dim 3] [--contact]
    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_compile.py --hash 150 [--dp 0.03]

Run it with the tree to measure on the import path (``PYTHONPATH=<clone>``).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time


def compile_times(dim: int, contact: bool) -> None:
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench_compile_")
    from fsi.dryrun import cpu_model
    from fsi.precompile import kernels

    print(f"CPU: {cpu_model()}; fresh Numba cache {os.environ['NUMBA_CACHE_DIR']}")
    total = 0.0
    for name, disp, argtypes, hint in kernels(dim, contact):
        c0 = time.process_time()
        disp.compile(argtypes)
        cpu = time.process_time() - c0
        total += cpu
        print(f"  {name:48s} hint {hint:5.1f} s   compiled in {cpu:6.2f} s CPU")
    print(f"total {total:.1f} s CPU ({dim}D, contact {contact})")


def state_hash(steps: int, dp: float) -> None:
    import numpy as np

    import fsi.api as api

    fluid = api.build_scene("dam-break", dim=3, dp=dp, t_end=10.0).fluid
    for _ in range(steps):
        fluid.step()
    s = fluid.state
    digest = hashlib.sha1(np.ascontiguousarray(s.x).tobytes() + s.rho.tobytes()).hexdigest()
    print(f"3D dam break, dp {dp} m, {s.n} particles, {steps} steps: sha1 {digest[:16]}, "
          f"t = {fluid.time!r} s")  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dim", type=int, default=3, choices=(2, 3))
    ap.add_argument("--contact", action="store_true", help="with the contact's kernels")
    ap.add_argument("--hash", type=int, default=None, metavar="STEPS",
                    help="instead: the state's sha1 after STEPS steps of the 3D dam break")  # fmt: skip
    ap.add_argument("--dp", type=float, default=0.03, help="--hash: particle spacing, m")
    a = ap.parse_args(argv)
    if a.hash is not None and a.hash < 1:
        ap.error(f"--hash = {a.hash} is outside the allowed range: >= 1 step")
    if not 0.0 < a.dp <= 0.1:
        ap.error(f"--dp = {a.dp} m is outside the allowed range (0, 0.1]")
    sys.path.insert(0, os.getcwd())
    if a.hash is not None:
        state_hash(a.hash, a.dp)
    else:
        compile_times(a.dim, a.contact)
    return 0


if __name__ == "__main__":
    sys.exit(main())
