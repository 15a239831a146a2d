"""Compile time of each kernel of a scene's first step, and a hash of a stepped state.

``--compile`` (default): in a fresh Numba cache (a temporary folder), this one process
compiles the kernels ``fsi.precompile.kernels(dim, contact)`` lists, one after the other in
their listed order, and prints the CPU seconds of each next to its cost hint (the hints
order the groups the cold start's two processes take; callees shared with an earlier
kernel are compiled once, so a later kernel can read lower than it costs alone).

``--alone PATTERN[,PATTERN]``: only the listed kernels whose name contains a pattern, in
a fresh cache, after Numba has compiled a small function of this script's own (so that its
one-off set-up is not counted): a kernel's compile time alone, callees included. For A/B,
run it a few times for each tree, in turn (the VM's speed drifts within minutes).

``--hash STEPS``: the sha1 of the positions and densities of ``fsi``'s dam break in
``--dim`` (``--dp``; 0.03 m in 3D, 0.01 m in 2D by default) after STEPS steps, and its
time. For A/B of round-off: two trees that give the same hash step the same bits; run
twice on a fresh clone, it shows whether code compiled in this process and code loaded
from the cache agree (``fluid_sph.precompile.FROM_CACHE``).

``--contact-hash CALLS``: the contact's projection (``PenaltyContact.project``) of a lattice
of 99,846 points round a 246-quad column (slightly warped), its sha1 (segments, contact
points, gaps, normals) and its median and best time over CALLS calls.

Usage::

    .venv/bin/python benchmarks/bench_compile.py [--dim 3] [--contact] [--alone PATTERN]
    NUMBA_NUM_THREADS=1 .venv/bin/python benchmarks/bench_compile.py --hash 150 [--dim 2]
    .venv/bin/python benchmarks/bench_compile.py --contact-hash 60

Run it with the tree to measure on the import path (``PYTHONPATH=<clone>``).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time


def _warm_up() -> None:
    """Compile a small parallel function of this script's own (Numba's one-off set-up)."""
    import numpy as np
    from numba import njit, prange

    @njit(parallel=True)
    def gather(a, order):
        out = np.empty(order.shape[0], dtype=a.dtype)
        for i in prange(order.shape[0]):
            out[i] = max(a[order[i]], 0.0) + np.sqrt(abs(a[i]))
        return out

    gather(np.zeros(3), np.zeros(3, dtype=np.int64))


def compile_times(dim: int, contact: bool, alone: str | None = None) -> None:
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench_compile_")
    from fsi.dryrun import cpu_model
    from fsi.precompile import kernels

    print(f"CPU: {cpu_model()}; fresh Numba cache {os.environ['NUMBA_CACHE_DIR']}")
    patterns = alone.split(",") if alone else None
    if patterns:
        _warm_up()
    total = 0.0
    for name, disp, argtypes, hint in kernels(dim, contact):
        if patterns and not any(p in name for p in patterns):
            continue
        c0 = time.process_time()
        disp.compile(argtypes)
        cpu = time.process_time() - c0
        total += cpu
        print(f"  {name:48s} hint {hint:5.1f} s   compiled in {cpu:6.2f} s CPU")
    which = f", kernels matching {alone}" if alone else ""
    print(f"total {total:.2f} s CPU ({dim}D, contact {contact}{which})")


def state_hash(steps: int, dp: float, dim: int = 3) -> None:
    import numpy as np

    import fsi.api as api

    fluid = api.build_scene("dam-break", dim=dim, dp=dp, t_end=10.0).fluid
    for _ in range(steps):
        fluid.step()
    s = fluid.state
    digest = hashlib.sha1(np.ascontiguousarray(s.x).tobytes() + s.rho.tobytes()).hexdigest()
    print(f"{dim}D dam break, dp {dp} m, {s.n} particles, {steps} steps: sha1 {digest[:16]}, "
          f"t = {fluid.time!r} s")  # fmt: skip


def contact_hash(calls: int) -> None:
    import numpy as np

    from coupling.contact import ContactSettings, PenaltyContact
    from coupling.protocols import SurfaceTopology
    from coupling.rigid import box_surface
    from fsi.dryrun import cpu_model

    dp = 0.0075
    x, seg = box_surface([0.9, -0.06, 0.0], [1.02, 0.06, 0.75], [3, 3, 19])
    rng = np.random.default_rng(1)
    x = x + 1e-4 * rng.standard_normal(x.shape)  # warped quads: Newton iterations
    topo = SurfaceTopology(seg, np.full(seg.shape[0], 0.1), x.shape[0], "column")
    contact = PenaltyContact(topo, ContactSettings.from_spacing(dp, 1e-5))
    axes = [np.arange(lo, hi, dp) for lo, hi in ((0.8, 1.12), (-0.16, 0.16), (0.0, 0.4))]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    pts = pts + 1e-3 * rng.standard_normal((1, 3))
    p = contact.project(pts, x)
    fields = (p.segment, p.xi, p.gap, p.normal)
    digest = hashlib.sha1(b"".join(np.nan_to_num(a).tobytes() for a in fields)).hexdigest()
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        contact.project(pts, x)
        times.append(time.perf_counter() - t0)
    print(f"CPU: {cpu_model()}; projection of {pts.shape[0]} points on {seg.shape[0]} quads: "
          f"sha1 {digest[:16]}, {int((p.segment >= 0).sum())} within range; median "
          f"{1e3 * np.median(times):.2f} ms, best {1e3 * min(times):.2f} ms of {calls} calls")  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dim", type=int, default=3, choices=(2, 3))
    ap.add_argument("--contact", action="store_true", help="with the contact's kernels")
    ap.add_argument("--alone", metavar="PATTERN[,PATTERN]",
                    help="only the kernels whose name contains a pattern, after a warm-up")  # fmt: skip
    ap.add_argument("--hash", type=int, default=None, metavar="STEPS",
                    help="instead: the state's sha1 after STEPS steps of the dam break")  # fmt: skip
    ap.add_argument("--dp", type=float, default=None,
                    help="--hash: particle spacing, m (default 0.03 in 3D, 0.01 in 2D)")  # fmt: skip
    ap.add_argument("--contact-hash", type=int, default=None, metavar="CALLS",
                    help="instead: the contact projection's sha1 and time over CALLS calls")  # fmt: skip
    a = ap.parse_args(argv)
    if a.hash is not None and a.hash < 1:
        ap.error(f"--hash = {a.hash} is outside the allowed range: >= 1 step")
    if a.contact_hash is not None and a.contact_hash < 1:
        ap.error(f"--contact-hash = {a.contact_hash} is outside the allowed range: >= 1 call")
    dp = a.dp if a.dp is not None else (0.03 if a.dim == 3 else 0.01)
    if not 0.0 < dp <= 0.1:
        ap.error(f"--dp = {dp} m is outside the allowed range (0, 0.1]")
    if a.alone is not None and not a.alone.strip(","):
        ap.error(f"--alone = {a.alone!r} names no pattern")
    sys.path.insert(0, os.getcwd())
    if a.hash is not None:
        state_hash(a.hash, dp, a.dim)
    elif a.contact_hash is not None:
        contact_hash(a.contact_hash)
    else:
        compile_times(a.dim, a.contact, a.alone)
    return 0


if __name__ == "__main__":
    sys.exit(main())
