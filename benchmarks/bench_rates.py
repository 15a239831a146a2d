"""Throughput of the SPH rates kernel (fluid_sph.rates.compute_rates).

Builds a lattice block of fluid (3D: n^3 particles, default 54^3 = 157,464; 2D: a square of
about the same count, default 400 x 400), slightly jittered, with small random velocities
and hydrostatic densities (the EOS inverted for rho0 g depth), at lambda = h/dp = 1.2 with
the cubic kernel, and times one evaluation of the rates (one particle update per particle)
after a warm-up call. Timings use time.perf_counter; each figure is the median of
``--repeat`` calls (the best is printed alongside).

The headline lines read::

    3D: <value> particle updates/s/core (<k> neighbours)
    2D: <value> particle updates/s/core (<k> neighbours)

with per core = total / numba.get_num_threads() (all cores unless ``--threads``). They
exclude the neighbour search; the lines after them include it (cell list build + counting
sort + gathering the arrays in cell order), and time a full FluidSolver.step() (sort, EOS,
search, rates, leap-frog, guards). Each block also prints the CPU time the process used
per wall-clock second and thread while timing: well below 1, the threads did not get whole
cores (a loaded machine) and the per-core figure understates the kernel.

``--baseline`` also times the plain gather loop the optimised kernel replaced (kept below
as ``plain_rates``) on the same data and prints its deviation from the optimised one.
``--cold`` compiles into a fresh Numba cache, so the first call shows the compile time
rather than a cache load.

Each block ends with the ratios the throughput goals are stated in (measured in this one
run, so that machines of different speed compare): the full step over the rates alone
(goal >= 0.85), the rates over the plain gather loop (``--baseline``; goal >= 4 in 3D), and
the split of the step (search: order, EOS and cell list; rates; advance: leap-frog and
guards; dt: the stable step), and the step's ratio again with the step and the rates alone
called in turn (the repeated calls of the first figure keep the block's arrays in the caches
from call to call; a step's rates find them where the step's other passes left them); with
``--baseline`` the rates over the plain loop again, the two called in turn as well.
``--sort-ab`` times the step with the particles put in cell order every evaluation, every
10 (the default) and never; ``--chunks-ab`` the counting
sort in one chunk and one per thread (``neighbours.counting_sort_chunked``) and the serial
sort (``counting_sort_serial``) alone, and the whole step with the serial sort against
``counting_sort``'s own choice.

``--real-run`` runs the 3D dam break of ``fsi run dam-break --dim 3 --dp 0.012`` (144,447
particles) for 0.02 s through the runner, compiled beforehand, and prints its time per step
and the CPUs it kept busy (process CPU time over wall time; goal 1.8 of 2). Each block also
times the EOS (Gruneisen, the solver's vectorised loop) against the per-particle functions
it replaces.

``--curve`` times the full 3D step from about 20,000 to 1,000,000 particles (``--sizes``), the
sizes in turn over ``--curve-rounds`` rounds (the machine's drift falls on all alike), and
prints the time per particle per step (the p25 of each size's steps, against which the goal
is taken, and the median) against its mean (goal: within +-20 %), with a PNG
(``--png``). ``--coupled`` runs the coupled 3D scenes for a few steps (the hydrostatic plate's
3D slice and the dam-break column, ``fsi.run``) and prints the split of their wall time
(``wall_time_shares`` of the summary: fluid, contact, solid, gauges and output, other).

Usage::

    python benchmarks/bench_rates.py [--n 54] [--n2d 400] [--threads T] [--repeat 5]
                                     [--baseline] [--cold] [--skip-2d] [--skip-step]
                                     [--sort-ab] [--chunks-ab] [--curve [--sizes 20000,...] [--png F]]
                                     [--coupled]
"""

from __future__ import annotations

import argparse
import atexit
import os
import shutil
import statistics
import sys
import tempfile
import time

DP = 0.01
H_FACTOR = 1.2
KERNEL = "cubic"
E0 = 3.072e5 / 1000.0  # J/kg (Table 1's E0 per unit volume over rho0)


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=54, help="3D block edge in particles (n^3)")
    ap.add_argument("--n2d", type=int, default=400, help="2D block edge in particles (n^2)")
    ap.add_argument("--threads", type=int, default=None, help="Numba threads (default all)")
    ap.add_argument("--repeat", type=int, default=5, help="timed calls per figure (median)")
    ap.add_argument("--baseline", action="store_true", help="also time the plain gather loop")
    ap.add_argument("--cold", action="store_true", help="compile into a fresh Numba cache")
    ap.add_argument("--skip-2d", action="store_true", help="only the 3D block")
    ap.add_argument("--skip-step", action="store_true", help="no FluidSolver.step() timing")
    ap.add_argument("--sort-ab", action="store_true", help="step with sort_interval 1, 10, 0")
    ap.add_argument(
        "--chunks-ab",
        action="store_true",
        help="counting sort: chunked, serial, counting_sort's choice",
    )
    ap.add_argument("--curve", action="store_true", help="3D step time per particle vs N")
    ap.add_argument(
        "--sizes", default="20000,50000,100000,200000,500000,1000000",
        help="particle counts of --curve",
    )  # fmt: skip
    ap.add_argument("--png", default="step_cost_vs_n.png", help="figure of --curve")
    ap.add_argument(
        "--curve-rounds", type=int, default=5,
        help="--curve: rounds over the sizes, a block of steps of each per round",
    )  # fmt: skip
    ap.add_argument("--coupled", action="store_true", help="split of coupled 3D scene steps")
    ap.add_argument(
        "--real-run", action="store_true",
        help="a real run: fsi's 3D dam break at dp 0.012 (144,447 particles) for 0.02 s, "
        "its time per step and the CPUs it keeps busy",
    )  # fmt: skip
    a = ap.parse_args(argv)
    if a.curve_rounds < 1:
        ap.error(f"--curve-rounds = {a.curve_rounds} is outside the allowed range: >= 1")
    return a


def cpu_model() -> str:
    """The CPU's model name (the one fsi.dryrun records with its throughput)."""
    from fsi.dryrun import cpu_model as model

    return model()


def main(argv=None) -> None:
    a = _parse(argv)
    if a.cold:  # must precede the first numba import
        cache = tempfile.mkdtemp(prefix="bench_rates_cache_")
        os.environ["NUMBA_CACHE_DIR"] = cache
        atexit.register(shutil.rmtree, cache, ignore_errors=True)
    import numba

    if a.threads is not None:
        numba.set_num_threads(a.threads)
    threads = numba.get_num_threads()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"CPU: {cpu_model()}")
    print(
        f"numba {numba.__version__}, {threads} thread(s) of {numba.config.NUMBA_NUM_THREADS} "
        f"({os.cpu_count()} CPUs), load average {load:.2f}"
        + (f", fresh cache {os.environ['NUMBA_CACHE_DIR']}" if a.cold else "")
    )
    bench(a.n, 3, a, threads)
    if not a.skip_2d:
        bench(a.n2d, 2, a, threads)
    if a.curve:
        curve([int(v) for v in a.sizes.split(",")], a, threads)
    if a.coupled:
        coupled()
    if a.real_run:
        real_run()


# ------------------------------------------------------------------------------------------
# problem set-up
# ------------------------------------------------------------------------------------------


def make_state(n: int, dim: int, threads: int, seed: int = 1):
    """A jittered lattice block of n^dim fluid particles at hydrostatic densities."""
    import numpy as np

    from fluid_sph.eos import EOSParams, invert
    from fluid_sph.solver import FluidConfig
    from fluid_sph.state import ParticleState

    rng = np.random.default_rng(seed)
    axes = [(np.arange(n) + 0.5) * DP for _ in range(dim)]
    grids = np.meshgrid(*axes, indexing="ij")
    x = np.stack([g.ravel() for g in grids], axis=1)
    x += rng.uniform(-0.05, 0.05, x.shape) * DP
    v = rng.normal(0.0, 0.01, x.shape)
    eos = EOSParams()
    g = 9.81
    depth = n * DP - x[:, dim - 1]
    p = np.maximum(eos.rho0 * g * depth, 0.0)
    e = np.full(x.shape[0], E0)
    rho = invert(p, e, eos)
    m = eos.rho0 * DP**dim
    state = ParticleState.create(x, m, rho, e, 0, v=v)
    span = n * DP
    cfg = FluidConfig(
        dim=dim,
        dp=DP,
        h_factor=H_FACTOR,
        kernel=KERNEL,
        eos=eos,
        gravity=g,
        domain_lo=np.full(dim, -span),
        domain_hi=np.full(dim, 2 * span),
        threads=threads,
    )
    return state, cfg


def prepare(state, cfg):
    """Neighbour search + gathering into cell order.

    Returns (args, plain, grid, out): the compute_rates arguments on the cell-ordered copies
    (the index is then the identity: the state right after the solver's sort), the plain
    loop's arguments on the same copies, the grid, and compute_rates' outputs (acc, drho, de).
    """
    import numpy as np

    from fluid_sph import neighbours
    from fluid_sph.kernels import kernel_id
    from fluid_sph.kernels import sigma as ksigma
    from fluid_sph.rates import PackBuffers

    x = state.x
    n = x.shape[0]
    grid = neighbours.make_grid(x, cfg.support, cfg.reach)
    keys = np.empty(n, dtype=np.int64)
    neighbours.cell_index(x, grid.origin, grid.cell, grid.counts, keys)
    order, start = neighbours.counting_sort(keys, grid.n_cells)
    xs = np.ascontiguousarray(x[order])
    vs = np.ascontiguousarray(state.v[order])
    ms = state.m[order]
    rhos = state.rho[order]
    ps = state.p[order]
    cs = state.c[order]
    kinds = state.kind[order]
    k = kernel_id(cfg.kernel)
    wfac = ksigma(k, cfg.dim) / cfg.h ** (cfg.dim + 1)
    common = (
        start, grid.origin, grid.cell, grid.counts, grid.reach, k, cfg.h, cfg.support, wfac,
        cfg.viscosity, cfg.alpha, cfg.delta, cfg.gvec, cfg.eos.rho0, cfg.eos.sound_speed,
    )  # fmt: skip
    out = (np.empty_like(xs), np.empty(n), np.empty(n))
    ident = np.arange(n)
    args = (xs, vs, ms, rhos, ps, cs, kinds, ident, ident, n, *common, *out, PackBuffers())
    active = np.ones(n, dtype=np.bool_)
    plain = (xs, vs, ms, rhos, ps / (rhos * rhos), cs, kinds, active, *common)
    return args, plain, grid, out


# ------------------------------------------------------------------------------------------
# timing
# ------------------------------------------------------------------------------------------


def timed(fn, repeat: int):
    """(median, best, cpu) over ``repeat`` calls: wall seconds, and process CPU seconds per
    wall second summed over the calls."""
    walls = []
    cpu0 = time.process_time()
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    cpu = (time.process_time() - cpu0) / sum(walls)
    return statistics.median(walls), min(walls), cpu


def bench(n: int, dim: int, a, threads: int) -> None:
    import numpy as np

    from fluid_sph import neighbours
    from fluid_sph.eos import pressure_and_sound_speed
    from fluid_sph.rates import compute_rates
    from fluid_sph.solver import FluidSolver

    state, cfg = make_state(n, dim, threads)
    pressure_and_sound_speed(state.rho, state.e, cfg.eos.array(), state.p, state.c)
    npart = state.n
    args, plain, grid, out_opt = prepare(state, cfg)
    t0 = time.perf_counter()
    compute_rates(*args)
    t_first = time.perf_counter() - t0
    med, best, cpu = timed(lambda: compute_rates(*args), a.repeat)
    xs, start = plain[0], plain[8]
    nb = neighbours.count_neighbours(
        xs, start, grid.origin, grid.cell, grid.counts, grid.reach, cfg.support
    )
    mean_nb = float(nb.mean())
    print(
        f"{dim}D block: {npart} fluid particles (dp = {DP} m, lambda = {H_FACTOR}, {cfg.kernel} "
        f"kernel, support {cfg.support / DP:.2f} dp, reach {cfg.reach}, cells "
        f"{'x'.join(str(c) for c in grid.counts[:dim])}), {threads} thread(s)"
    )
    print(
        f"  compile: first compute_rates call {t_first:.3f} s, later calls {med:.3f} s: "
        f"compile/cache load {max(t_first - med, 0.0):.3f} s"
    )
    print(
        f"  compute_rates: median {med * 1e3:.2f} ms, best {best * 1e3:.2f} ms of {a.repeat} "
        f"calls; CPU time per wall second and thread {cpu / threads:.2f}"
    )
    print(f"  mean neighbour count {mean_nb:.2f} (min {nb.min()}, max {nb.max()})")
    print(f"{dim}D: {npart / med / threads:.4g} particle updates/s/core ({mean_nb:.1f} neighbours)")
    print(
        f"  best of {a.repeat}: {npart / best / threads:.4g} particle updates/s/core; "
        f"per CPU-second used: {npart / (med * cpu):.4g} particle updates/s"
    )

    if a.baseline:
        out = [np.empty_like(a_) for a_ in out_opt]
        bargs = plain + tuple(out)
        t0 = time.perf_counter()
        plain_rates(*bargs)
        t_pf = time.perf_counter() - t0
        med_p, best_p, cpu_p = timed(lambda: plain_rates(*bargs), a.repeat)
        dev = [
            float(np.abs(p - q).max() / np.abs(p).max()) for p, q in zip(out, out_opt, strict=True)
        ]
        print(
            f"  baseline (plain gather loop): {npart / med_p / threads:.4g} particle "
            f"updates/s/core (median {med_p * 1e3:.1f} ms, best {best_p * 1e3:.1f} ms, first "
            f"call {t_pf:.2f} s, CPU/wall/thread {cpu_p / threads:.2f}); speed-up "
            f"{med_p / med:.2f}x; max deviation / max value: acc {dev[0]:.1e}, "
            f"drho {dev[1]:.1e}, de {dev[2]:.1e}"
        )

    eos_t, eos_plain_t = eos_timing(state, cfg, a.repeat)
    print(
        f"  EOS (Gruneisen pressure and sound speed, {npart} particles): {eos_t * 1e3:.2f} ms, "
        f"per-particle functions {eos_plain_t * 1e3:.2f} ms ({eos_plain_t / eos_t:.1f}x)"
    )

    def search_and_rates():
        aa = prepare(state, cfg)[0]
        compute_rates(*aa)

    med_s, _, _ = timed(search_and_rates, a.repeat)
    print(
        f"{dim}D incl. neighbour search (cell list + counting sort + gather, median): "
        f"{npart / med_s / threads:.4g} particle updates/s/core ({med_s * 1e3:.1f} ms)"
    )
    if not a.skip_step:
        solver = FluidSolver(cfg, state)
        solver.step()  # warm-up (compiles the integrator kernels)
        med_f, split = step_timing(solver, max(a.repeat, 10))
        print(
            f"{dim}D full FluidSolver.step() (sort, EOS, search, rates, leap-frog, guards, "
            f"median): {npart / med_f / threads:.4g} particle updates/s/core "
            f"({med_f * 1e3:.1f} ms/step)"
        )
        print("  split of the step: " + ", ".join(f"{k} {v * 1e3:.2f} ms" for k, v in split))
        # the rates alone again, right after the step, so that both see the same machine
        med2, _, _ = timed(lambda: compute_rates(*args), a.repeat)
        rates_t = min(med, med2)
        print(
            f"{dim}D ratio full step / rates alone: {rates_t / med_f:.2f} (goal >= 0.85; rates "
            f"alone {rates_t * 1e3:.1f} ms, the better of the two timings)"
        )
        # the same ratio with the two interleaved call by call: each rates-alone call follows
        # a step, so both see the machine of that moment and caches the step has just used
        # (the repeated calls above keep the block's packed arrays hot between calls)
        calls = max(a.repeat, 10)
        ms, mr = interleaved(solver.step, lambda: compute_rates(*args), calls)
        print(
            f"{dim}D ratio full step / rates alone, interleaved: {mr / ms:.2f} (step "
            f"{ms * 1e3:.1f} ms, rates alone {mr * 1e3:.1f} ms, medians of {calls} "
            "alternating calls)"
        )
        if a.sort_ab:
            for every in (1, 10, 0):
                st2, cfg2 = make_state(n, dim, threads)
                cfg2.sort_interval = every
                sv = FluidSolver(cfg2, st2)
                sv.step()
                t_ab, _ = step_timing(sv, max(a.repeat, 10))
                print(
                    f"  sort every {every or 'never'}: {t_ab * 1e3:.1f} ms/step "
                    f"({npart / t_ab / threads:.4g} particle updates/s/core)"
                )
        if a.chunks_ab:
            # the counting sort alone (the block's keys), serial against one chunk per thread,
            # then the whole step with each
            keys = np.empty(state.n, dtype=np.int64)
            neighbours.cell_index(state.x, grid.origin, grid.cell, grid.counts, keys)
            for chunks in (1, threads):
                neighbours.counting_sort_chunked(keys, grid.n_cells, chunks)
                t_c, _, _ = timed(
                    lambda c=chunks: neighbours.counting_sort_chunked(keys, grid.n_cells, c),
                    max(a.repeat, 20),
                )
                print(f"  counting sort, {chunks} chunk(s): {t_c * 1e3:.3f} ms")
            t_c, _, _ = timed(
                lambda: neighbours.counting_sort_serial(keys, grid.n_cells), max(a.repeat, 20)
            )
            print(f"  counting sort, serial (counting_sort_serial): {t_c * 1e3:.3f} ms")
            keep = neighbours.PARALLEL_SORT_MIN
            # counting_sort's own choice: the chunks where the cells are fewer than half the
            # keys (the block), the serial sort otherwise
            for label, least in (("serial", 1 << 62), ("dispatched", keep)):
                neighbours.PARALLEL_SORT_MIN = least
                t_ab, _ = step_timing(solver, max(a.repeat, 10))
                print(f"  step with the {label} counting sort: {t_ab * 1e3:.2f} ms/step")
            neighbours.PARALLEL_SORT_MIN = keep
    if a.baseline:
        print(
            f"{dim}D ratio rates / plain gather loop: {med_p / med:.2f}"
            + (" (goal >= 4)" if dim == 3 else "")
        )
        # the same ratio with the two interleaved call by call, so that both see the machine
        # of that moment (on a VM whose speed swings within a minute, the medians above,
        # taken a few seconds apart, gave 2.6 and 5.5 in two runs of the same tree)
        calls = max(a.repeat, 10)
        mp, mo = interleaved(lambda: plain_rates(*bargs), lambda: compute_rates(*args), calls)
        print(
            f"{dim}D ratio rates / plain gather loop, interleaved: {mp / mo:.2f}"
            + (" (goal >= 4)" if dim == 3 else "")
            + f" (plain {mp * 1e3:.1f} ms, rates {mo * 1e3:.1f} ms, medians of {calls} "
            "alternating calls)"
        )
    sys.stdout.flush()


def interleaved(first, second, calls: int) -> tuple[float, float]:
    """Median wall seconds of ``first()`` and of ``second()`` over ``calls`` pairs, the two
    called in turn, so that both see the machine of the same moment."""
    t_first, t_second = [], []
    for _ in range(calls):
        t0 = time.perf_counter()
        first()
        t1 = time.perf_counter()
        second()
        t_second.append(time.perf_counter() - t1)
        t_first.append(t1 - t0)
    return statistics.median(t_first), statistics.median(t_second)


def step_timing(solver, steps: int):
    """(median wall s per FluidSolver.step() over ``steps`` steps, [(part, mean s)]): the
    parts are the solver's own timings (search: order, EOS and cell list; rates; advance:
    leap-frog and guards) and the rest of the step (the stable dt)."""
    walls = []
    t0 = {k: v for k, v in solver.timings.items()}
    for _ in range(steps):
        t = time.perf_counter()
        solver.step()
        walls.append(time.perf_counter() - t)
    parts = [(k, (solver.timings[k] - t0[k]) / steps) for k in ("search", "rates", "advance")]
    parts.append(("dt and the rest", max(sum(walls) / steps - sum(v for _, v in parts), 0.0)))
    return statistics.median(walls), parts


def eos_timing(state, cfg, repeat: int):
    """(median s of eos.pressure_and_sound_speed, median s of a prange loop over the scalar
    pressure_one / sound_speed_one) on the block's densities and energies."""
    import numpy as np
    from numba import njit, prange

    from fluid_sph.eos import pressure_and_sound_speed, pressure_one, sound_speed_one

    @njit(parallel=True)
    def scalar_loop(rho, e, par, p, c):
        for i in prange(rho.shape[0]):
            p[i] = pressure_one(rho[i], e[i], par)
            c[i] = sound_speed_one(rho[i], e[i], par)

    par = cfg.eos.array()
    p = np.empty(state.n)
    c = np.empty(state.n)
    pressure_and_sound_speed(state.rho, state.e, par, p, c)
    scalar_loop(state.rho, state.e, par, p, c)
    t_vec, _, _ = timed(lambda: pressure_and_sound_speed(state.rho, state.e, par, p, c), repeat)
    t_sc, _, _ = timed(lambda: scalar_loop(state.rho, state.e, par, p, c), repeat)
    return t_vec, t_sc


def real_run() -> None:
    """fsi's 3D dam break at dp 0.012 m for 0.02 s through the runner (compiled first), with
    all threads and then with one: the time per step, the CPUs kept busy and the speed-up.

    CPUs busy alone overstates the use of the cores: OpenMP threads that wait at the end of a
    parallel loop spin, and spinning counts as busy. The speed-up over one thread is the
    figure that says how much of the second core the step gets (this VM's ceiling, two
    serial processes side by side, is about 1.84: benchmarks/bench_mpi.py).
    """
    import numba

    from fsi import runner
    from fsi.api import build_scene

    times = {}
    for threads in dict.fromkeys((numba.config.NUMBA_NUM_THREADS, 1)):  # once if only 1
        numba.set_num_threads(threads)
        sc = build_scene("dam-break", dim=3, dp=0.012, t_end=0.02, snapshot_times="none",
                         field_interval=0.0)  # fmt: skip
        sc.fluid._threads = threads
        sc.fluid.step()  # compiles the kernels outside the timing
        t0 = time.perf_counter()
        c0 = time.process_time()
        runner.run(sc, None, progress=False)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        steps = sc.fluid.step_count - 1
        times[threads] = wall / steps
        print(
            f"real run (fsi dam-break, 3D, dp 0.012 m, {sc.fluid.state.n} particles, {steps} "
            f"steps): {wall / steps * 1e3:.1f} ms/step, {cpu / wall:.2f} CPUs busy (goal >= 1.8 "
            f"of 2), {threads} Numba thread(s)"
        )
    n = max(times)
    if n > 1:
        print(f"real run: speed-up of {n} threads over 1: {times[1] / times[n]:.2f}")


def curve(sizes, a, threads: int) -> None:
    """Full 3D step time per particle against the particle count, and its PNG.

    The sizes are timed in turn, ``--curve-rounds`` rounds of a block of consecutive steps
    each (the block's first step is not timed: it brings the size's arrays back into the
    caches, as in a run of that size alone), so that the machine's drift from minute to
    minute falls on every size alike; per size, the median of its timed steps."""
    from fluid_sph.solver import FluidSolver

    solvers = []
    for target in sizes:
        n = max(4, round(target ** (1.0 / 3.0)))
        state, cfg = make_state(n, 3, threads)
        solver = FluidSolver(cfg, state)
        solver.step()
        solvers.append(solver)
    walls = [[] for _ in solvers]
    block = [max(3, min(10, int(2e6 // s.state.n))) for s in solvers]
    for _ in range(a.curve_rounds):
        for k, solver in enumerate(solvers):
            solver.step()  # untimed: the caches
            for _ in range(block[k]):
                t = time.perf_counter()
                solver.step()
                walls[k].append(time.perf_counter() - t)
    rows = []  # (N, p25 s, median s) per size
    for solver, w in zip(solvers, walls, strict=True):
        n = solver.state.n
        q1, med, q3 = statistics.quantiles(w, n=4)
        rows.append((n, q1, med))
        print(
            f"  3D N = {n}: p25 {q1 * 1e3:.1f} / median {med * 1e3:.1f} / p75 {q3 * 1e3:.1f} "
            f"ms/step, {q1 / n * 1e9:.0f} / {med / n * 1e9:.0f} ns per particle per step "
            f"(p25 / median; {len(w)} steps in {a.curve_rounds} rounds)"
        )
        sys.stdout.flush()
    # the goal on the p25 (the machine's noise only adds time: a VM's slow phases fill the
    # upper quartiles), the median beside it
    stats = {}
    for col, label in ((1, "p25"), (2, "median")):
        per = [r[col] / r[0] for r in rows]
        mean = statistics.fmean(per)
        stats[label] = (per, mean)
        print(
            f"3D step cost per particle ({label}) from {rows[0][0]} to {rows[-1][0]} particles: "
            f"mean {mean * 1e9:.0f} ns, deviations {100 * (min(per) / mean - 1):+.1f} / "
            f"{100 * (max(per) / mean - 1):+.1f} % (goal within +-20 %)"
        )
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        per, mean = stats["p25"]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ns = [r[0] for r in rows]
        ax.semilogx(ns, [p * 1e9 for p in per], "o-", label="full step, p25")
        ax.semilogx(ns, [p * 1e9 for p in stats["median"][0]], "s--", color="0.5", ms=4,
                    label="full step, median")  # fmt: skip
        ax.axhline(mean * 1e9, color="k", lw=0.8)
        ax.axhspan(0.8 * mean * 1e9, 1.2 * mean * 1e9, color="0.9", label="p25 mean +-20 %")
        ax.set_xlabel("particles (3D block)")
        ax.set_ylabel("wall time per particle per step (ns)")
        ax.set_ylim(0, 1.5 * max(stats["median"][0]) * 1e9)
        ax.set_title(f"FluidSolver.step(), {threads} thread(s), {cpu_model()}", fontsize=8)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(a.png, dpi=120)
        plt.close(fig)
        print(f"  figure: {a.png}")
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        pass


def coupled() -> None:
    """Split of the wall time of a few steps of the coupled 3D scenes (fsi.run)."""
    import tempfile as _tf

    import fsi

    cases = [
        ("hydrostatic-plate", dict(dim=3, t_end=0.05, snapshot_times="none")),
        ("dam-break-column", dict(t_end=0.05, snapshot_times="none")),
    ]
    for name, kw in cases:
        with _tf.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = fsi.run(name, out=d, progress=False, **kw)
            wall = time.perf_counter() - t0
        sm = res.summary
        shares = sm.get("wall_time_shares", {})
        print(
            f"coupled {name} ({sm.get('particles', {}).get('total', '?')} particles, "
            f"{sm.get('fluid_steps', '?')} steps, {wall:.1f} s with start-up): "
            + ", ".join(f"{k} {100 * v:.1f} %" for k, v in shares.items())
        )
        ot = sm.get("output_timings_s", {})
        w = sm.get("wall_time_s", 0.0) or 1.0
        print(
            "  gauges and output: "
            + ", ".join(f"{k} {v:.2f} s ({100 * v / w:.1f} %)" for k, v in ot.items())
            + " (fields: the XDMF frames, at t = 0, every field_interval and at the end)"
        )
        sys.stdout.flush()


# ------------------------------------------------------------------------------------------
# the plain gather loop the optimised kernel replaced (fluid_sph/rates.py before the
# optimisation, verbatim), for --baseline
# ------------------------------------------------------------------------------------------


def _plain_kernel():
    import numpy as np
    from numba import njit, prange

    from fluid_sph.kernels import dshape

    @njit(cache=True, parallel=True)
    def plain(
        xs, vs, ms, rhos, pr2s, cs, kinds, active, cell_start, origin, cell, counts, reach,
        kernel, h, support, wfac, mu, alpha, delta, gvec, rho0, c0, acc, drho, de,
    ):  # fmt: skip
        n = xs.shape[0]
        dim = xs.shape[1]
        inv = 1.0 / cell
        s2 = support * support
        eta2 = 0.01 * h * h
        nz_reach = reach if dim == 3 else 0
        dd = 2.0 * delta * h * c0
        ghc = rho0 / (c0 * c0)
        gx = gvec[0]
        gy = gvec[1]
        gz = gvec[2]
        two_mu = 2.0 * mu
        for i in prange(n):
            if not active[i]:
                continue
            xi = xs[i, 0]
            yi = xs[i, 1]
            zi = 0.0
            vxi = vs[i, 0]
            vyi = vs[i, 1]
            vzi = 0.0
            if dim == 3:
                zi = xs[i, 2]
                vzi = vs[i, 2]
            rhoi = rhos[i]
            pri = pr2s[i]
            ci = cs[i]
            fluid_i = kinds[i] == 0
            cx = min(max(int((xi - origin[0]) * inv), 0), counts[0] - 1)
            cy = min(max(int((yi - origin[1]) * inv), 0), counts[1] - 1)
            cz = 0
            if dim == 3:
                cz = min(max(int((zi - origin[2]) * inv), 0), counts[2] - 1)
            x0 = max(cx - reach, 0)
            x1 = min(cx + reach, counts[0] - 1)
            ax = 0.0
            ay = 0.0
            az = 0.0
            dr = 0.0
            den = 0.0
            for dz in range(-nz_reach, nz_reach + 1):
                z = cz + dz
                if z < 0 or z >= counts[2]:
                    continue
                for dy in range(-reach, reach + 1):
                    y = cy + dy
                    if y < 0 or y >= counts[1]:
                        continue
                    base = counts[0] * (y + counts[1] * z)
                    for j in range(cell_start[base + x0], cell_start[base + x1 + 1]):
                        dxx = xi - xs[j, 0]
                        dyy = yi - xs[j, 1]
                        dzz = 0.0
                        if dim == 3:
                            dzz = zi - xs[j, 2]
                        r2 = dxx * dxx + dyy * dyy + dzz * dzz
                        if r2 >= s2 or j == i:
                            continue
                        fluid_j = kinds[j] == 0
                        if not (fluid_i or fluid_j):
                            continue
                        r = np.sqrt(r2)
                        fr = wfac * dshape(kernel, r / h) / r
                        mj = ms[j]
                        vxij = vxi - vs[j, 0]
                        vyij = vyi - vs[j, 1]
                        vzij = 0.0
                        if dim == 3:
                            vzij = vzi - vs[j, 2]
                        vdotx = vxij * dxx + vyij * dyy + vzij * dzz
                        vdotg = fr * vdotx
                        dr += mj * vdotg
                        rhoj = rhos[j]
                        xdotg = fr * r2
                        if delta > 0.0 and fluid_i and fluid_j:
                            gdotxji = -(gx * dxx + gy * dyy + gz * dzz)
                            psi = rhoj - rhoi - ghc * gdotxji
                            dr += dd * psi * (-xdotg) / (r2 + eta2) * mj / rhoj
                        a_ij = pri + pr2s[j]
                        if alpha > 0.0 and vdotx < 0.0:
                            muij = h * vdotx / (r2 + eta2)
                            a_ij -= alpha * 0.5 * (ci + cs[j]) * muij / (0.5 * (rhoi + rhoj))
                        b_ij = 0.0
                        if mu > 0.0:
                            b_ij = two_mu * xdotg / (rhoi * rhoj * (r2 + eta2))
                        v2 = vxij * vxij + vyij * vyij + vzij * vzij
                        den += 0.5 * mj * (a_ij * vdotg - b_ij * v2)
                        s = mj * a_ij * fr
                        bv = mj * b_ij
                        ax += -s * dxx + bv * vxij
                        ay += -s * dyy + bv * vyij
                        az += -s * dzz + bv * vzij
            drho[i] = dr
            de[i] = den
            if not fluid_i:
                gx0, gy0, gz0 = 0.0, 0.0, 0.0
            else:
                gx0, gy0, gz0 = gx, gy, gz
            acc[i, 0] = ax + gx0
            acc[i, 1] = ay + gy0
            if dim == 3:
                acc[i, 2] = az + gz0

    return plain


_PLAIN = None


def plain_rates(*args):
    """The pre-optimisation compute_rates (compiled on first use)."""
    global _PLAIN
    if _PLAIN is None:
        _PLAIN = _plain_kernel()
    return _PLAIN(*args)


if __name__ == "__main__":
    main()
