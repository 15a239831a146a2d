"""A/B of the rates kernel against another checkout, in one process, the two called in turn.

This VM's speed drifts by 20-50 % from minute to minute, so two benchmark runs one after the
other (one per tree) compare the machine as much as the code. This script loads
``fluid_sph/rates.py`` of another checkout (``--against DIR``, e.g. a ``git worktree`` of
an older commit) as a second package beside this tree's, builds the block of
``bench_rates.py`` once (3D: ``--n``^3 particles, 2D: ``--n2d``^2), checks that both give the
same rates (the largest deviation over the largest value, per output), and then times
``compute_rates`` of the two in turn for ``--rounds`` rounds, the order swapped every round,
so that the drift falls on both alike.

Both trees compile into a fresh Numba cache of this process (a temporary folder, removed at
the end): the same way for both, and without writing the other checkout's own cache under
the second package's name (which that checkout could not load afterwards).

It prints the CPU model, each tree's median and p25 (ms), and the ratio other / this of
the per-round times (median, and the p25-p75 range): above 1, this tree is faster.

``--scene NAME [--set NAME=VALUE ...]`` times a scene's rates instead of the block: the
scene is built with this tree's ``fsi`` (``fsi.api.build_scene``) and stepped
``--warm-steps`` times, and the arguments of its solver's last ``rates.compute_rates`` call
(walls, symmetry images and all) are what both trees then get. The block is all fluid in a
cube; a scene's walls, images and free surface may weigh differently (README).

``--rank R`` times the rates of rank R (0 or 1) of the 3D dam break split over 2 ranks as
``bench_mpi.py --alone`` splits it (``--dp``, ``--t-start``: the same start states), with
its halo frozen at the cut, after ``--warm-steps`` steps of that rank's solver: an A/B of a
change to the rates where another rank's halo enters them.

Usage::

    git worktree add /tmp/old <rev>   # or git clone . /tmp/old && git -C /tmp/old checkout <rev>
    .venv/bin/python benchmarks/bench_ab.py --against /tmp/old [--dim 3] [--threads 2]
                                            [--rounds 20] [--n 54] [--n2d 400]
    .venv/bin/python benchmarks/bench_ab.py --against /tmp/old --scene dam-break-column
                                            --set dp=0.01 [--warm-steps 3]
    .venv/bin/python benchmarks/bench_ab.py --against /tmp/old --rank 1 [--dp 0.01]
                                            [--t-start 0.2] [--threads 1]
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import importlib.util
import inspect
import math
import os
import pathlib
import shutil
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

ALIAS = "fluid_sph_ab"


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", required=True, help="the other checkout (its root folder)")
    ap.add_argument("--dim", type=int, default=3, choices=(2, 3))
    ap.add_argument("--threads", type=int, default=None, help="Numba threads (default: all)")
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--n", type=int, default=54, help="3D block edge (particles)")
    ap.add_argument("--n2d", type=int, default=400, help="2D block edge (particles)")
    ap.add_argument("--scene", default=None, help="time this scene's rates, not the block")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="--scene: a scene parameter (repeatable)")  # fmt: skip
    ap.add_argument("--warm-steps", type=int, default=3,
                    help="--scene, --rank: steps before timing")  # fmt: skip
    ap.add_argument("--rank", type=int, default=None, choices=(0, 1),
                    help="time this rank's rates of the 3D dam break on 2 ranks, its halo in")  # fmt: skip
    ap.add_argument("--dp", type=float, default=0.01, help="--rank: particle spacing, m")
    ap.add_argument("--t-start", type=float, default=0.0,
                    help="--rank: cut the serial fluid at this time, s (bench_mpi.py's)")  # fmt: skip
    a = ap.parse_args(argv)
    if a.rounds < 3:
        ap.error(f"--rounds = {a.rounds}: at least 3 are needed for a median and quartiles")
    if a.n < 4 or a.n2d < 4:
        ap.error(f"--n = {a.n}, --n2d = {a.n2d}: a block edge must be at least 4 particles")
    if a.threads is not None and a.threads < 1:
        ap.error(f"--threads = {a.threads} is outside the allowed range [1, the CPUs]")
    if a.warm_steps < 1:
        ap.error(f"--warm-steps = {a.warm_steps} is outside the allowed range: >= 1 step")
    if a.set and a.scene is None:
        ap.error("--set is a scene parameter: give --scene too")
    if a.rank is not None and a.scene is not None:
        ap.error(f"--rank = {a.rank} and --scene = {a.scene!r}: give one")
    if not (math.isfinite(a.dp) and 0.004 <= a.dp <= 0.1):
        ap.error(f"--dp = {a.dp} is outside the allowed range [0.004, 0.1] m")
    if not (math.isfinite(a.t_start) and 0.0 <= a.t_start <= 3.0):
        ap.error(f"--t-start = {a.t_start} is outside the allowed range [0, 3] s")
    if a.rank is None and (a.dp != 0.01 or a.t_start != 0.0):
        ap.error("--dp and --t-start choose the split of --rank: give --rank too")
    return a


def scene_rates_args(name: str, sets: list[str], steps: int):
    """(description, the arguments of rates.compute_rates before ``buffers``, the halo) of
    the last of ``steps`` steps of scene ``name`` built with this tree's fsi; arrays copied."""
    from fsi.api import build_scene
    from fsi.cli import _parse_sets

    fluid = build_scene(name, **_parse_sets(sets), snapshot_times="none").fluid
    entries, args, halo = _last_rates_call(fluid, steps, f"--scene {name}")
    desc = f"scene {name} {' '.join(sets)}: {entries}, {fluid.n_fluid} fluid particles"
    return desc, args, halo


def _last_rates_call(fluid, steps: int, what: str):
    """("N entries", the arguments of rates.compute_rates before ``buffers`` (arrays
    copied), the halo) of the last call in ``steps`` steps of the solver ``fluid``."""
    import numpy as np

    from fluid_sph import rates

    seen = {}
    compute_rates = rates.compute_rates

    params = list(inspect.signature(compute_rates).parameters)
    before = params[: params.index("buffers")]

    def keep(*args, **kwargs):  # the solver looks compute_rates up in the module
        given = inspect.signature(compute_rates).bind(*args, **kwargs).arguments
        seen["args"] = [given[k].copy() if isinstance(given[k], np.ndarray) else given[k]
                        for k in before]  # fmt: skip
        seen["halo"] = given.get("halo")
        return compute_rates(*args, **kwargs)

    rates.compute_rates = keep
    try:
        for _ in range(steps):
            fluid.step()
    finally:
        rates.compute_rates = compute_rates
    if "args" not in seen:
        raise SystemExit(f"{what}: its fluid solver made no rates.compute_rates call")
    args = seen["args"]  # x ... de: the buffers and the halo are given in main
    n = args[before.index("pos_src")].shape[0]
    return f"{n} entries", args, seen["halo"]


def rank_rates_args(rank: int, dp: float, t_start: float, steps: int, threads: int):
    """As scene_rates_args, for rank ``rank`` of the 3D dam break split over 2 ranks in one
    process (``bench_mpi.split_in_one_process``, from its start state at ``t_start``)."""
    import types

    import bench_mpi

    from fluid_sph.distributed import BOUNDARY_WEIGHT

    start = bench_mpi.start_state(types.SimpleNamespace(dp=dp, t_start=t_start))
    full, cut, ranks = bench_mpi.split_in_one_process(dp, start, BOUNDARY_WEIGHT, threads=threads)
    local, mine, near, _ = ranks[rank]
    desc, args, halo = _last_rates_call(local, steps, f"--rank {rank}")
    in_rates = 0 if halo is None else halo[0].shape[0]  # the halo rows the rates read
    desc = (f"rank {rank} of 2 of the 3D dam break, dp {dp:g} m, cut at t = {full.time:.4f} s "
            f"and x = {cut:.4f} m: {mine.size:,} particles, {near.size:,} halo "
            f"({in_rates:,} read by the rates), {desc}")  # fmt: skip
    return desc, args, halo


def load_other(root: pathlib.Path):
    """The other checkout's ``fluid_sph.rates``, imported as ``fluid_sph_ab.rates``."""
    pkg = root / "fluid_sph"
    if not (pkg / "rates.py").is_file():
        raise SystemExit(f"--against {root}: no fluid_sph/rates.py there (not a checkout?)")
    if pkg.resolve() == (ROOT / "fluid_sph").resolve():
        raise SystemExit(f"--against {root}: that is this checkout; give another one")
    spec = importlib.util.spec_from_file_location(
        ALIAS, pkg / "__init__.py", submodule_search_locations=[str(pkg)]
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[ALIAS] = mod
    spec.loader.exec_module(mod)
    return importlib.import_module(f"{ALIAS}.rates")


def _quartiles(values):
    q = statistics.quantiles(values, n=4)
    return q[0], statistics.median(values), q[2]


def main(argv=None) -> None:
    a = _parse(argv)
    cache = tempfile.mkdtemp(prefix="bench_ab_numba_")
    atexit.register(shutil.rmtree, cache, ignore_errors=True)
    os.environ["NUMBA_CACHE_DIR"] = cache  # read when numba is first imported, below
    if "numba" in sys.modules:
        raise SystemExit("bench_ab: numba was imported before its cache folder was set")
    import bench_rates as br
    import numba
    import numpy as np

    from fluid_sph import rates as this
    from fluid_sph.eos import pressure_and_sound_speed

    other = load_other(pathlib.Path(a.against))
    threads = a.threads or numba.config.NUMBA_NUM_THREADS
    if threads > numba.config.NUMBA_NUM_THREADS:
        raise SystemExit(
            f"--threads = {threads} is outside the allowed range "
            f"[1, {numba.config.NUMBA_NUM_THREADS}] (NUMBA_NUM_THREADS)"
        )
    numba.set_num_threads(threads)
    if a.scene is not None or a.rank is not None:
        if a.scene is not None:
            what, sargs, halo = scene_rates_args(a.scene, a.set, a.warm_steps)
        else:
            what, sargs, halo = rank_rates_args(a.rank, a.dp, a.t_start, a.warm_steps, threads)
        numba.set_num_threads(threads)  # the solver sets its own
        out = tuple(sargs[-3:])
        extra = () if halo is None else (halo,)  # another rank's halo: none in a serial run
        calls = {
            "this": (this.compute_rates, (*sargs, this.PackBuffers(), *extra)),
            "other": (other.compute_rates, (*sargs, other.PackBuffers(), *extra)),
        }
    else:
        n = a.n if a.dim == 3 else a.n2d
        state, cfg = br.make_state(n, a.dim, threads)
        pressure_and_sound_speed(state.rho, state.e, cfg.eos.array(), state.p, state.c)
        args, _plain, _grid, out = br.prepare(state, cfg)
        what = f"{a.dim}D block, {state.n} particles"
        calls = {
            "this": (this.compute_rates, args[:-1] + (this.PackBuffers(),)),
            "other": (other.compute_rates, args[:-1] + (other.PackBuffers(),)),
        }
    # the arguments passed (up to the pack buffers) must mean the same in both trees; a
    # later tree may add optional ones after them
    names = [list(inspect.signature(fn).parameters)[: len(fa)] for fn, fa in calls.values()]
    if names[0] != names[1]:
        raise SystemExit(
            "--against: its rates.compute_rates takes other arguments than this tree's; "
            "this script compares two versions of the same entry point"
        )
    results = {}
    for name, (fn, fargs) in calls.items():  # compile or load, and keep each one's rates
        fn(*fargs)
        results[name] = [o.copy() for o in out]
    dev = [
        float(np.abs(p - q).max() / np.abs(p).max())
        for p, q in zip(results["this"], results["other"], strict=True)
    ]
    times = {name: [] for name in calls}
    for r in range(a.rounds):
        order = ("this", "other") if r % 2 == 0 else ("other", "this")
        for name in order:
            fn, fargs = calls[name]
            t0 = time.perf_counter()
            fn(*fargs)
            times[name].append(time.perf_counter() - t0)
    print(f"CPU: {br.cpu_model()}")
    print(
        f"{what}, {threads} thread(s), {a.rounds} rounds; this "
        f"tree {ROOT}, other {pathlib.Path(a.against).resolve()}"
    )
    print(f"  max deviation / max value (acc, drho, de): {dev[0]:.1e} {dev[1]:.1e} {dev[2]:.1e}")
    for name in calls:
        q1, med, _q3 = _quartiles(times[name])
        print(f"  {name:5s}: median {med * 1e3:.2f} ms, p25 {q1 * 1e3:.2f} ms")
    ratio = [o / t for o, t in zip(times["other"], times["this"], strict=True)]
    q1, med, q3 = _quartiles(ratio)
    print(f"  ratio other / this (per round): median {med:.3f} (p25 {q1:.3f}, p75 {q3:.3f})")


if __name__ == "__main__":
    main()
