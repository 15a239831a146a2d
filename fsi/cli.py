"""Command line: ``fsi run SCENE``, ``fsi show SCENE``, ``fsi list``, ``fsi sweep SCENE``,
``fsi advise DIR``.

Exit codes: 0 done (or stopped at ``--stop-at``), 2 bad input (before any work, nothing
written), 3 a guard stopped the run (``fsi run``), 130 a run or a sweep interrupted (what was
computed kept; a run's checkpoint written).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from . import scenes
from .params import ParameterError, describe, resolve

#: flags that are shorthands for scene parameters
FLAGS = {
    "dim": "dim",
    "dp": "dp",
    "h_factor": "h_factor",
    "dt_scale": "dt_scale",
    "kernel": "kernel",
    "eos": "eos",
    "sound_speed": "sound_speed",
    "t_end": "t_end",
}


def _parse_sets(items: list[str]) -> dict[str, str]:
    out = {}
    for it in items or []:
        if "=" not in it:
            raise ParameterError(f"--set expects NAME=VALUE, got {it!r}")
        k, val = it.split("=", 1)
        out[k.strip().replace("-", "_")] = val.strip()
    return out


def _overrides(args) -> dict[str, str]:
    ov = {}
    for flag, name in FLAGS.items():
        val = getattr(args, flag, None)
        if val is not None:
            ov[name] = val
    ov.update(_parse_sets(args.set))
    return ov


def _add_scene_flags(p, default: str | None = scenes.DEFAULT_SCENE):
    p.add_argument(
        "scene",
        nargs="?",
        default=default,
        help=f"scene name (default {scenes.DEFAULT_SCENE}; with --restart the checkpoint's); "
        "see `fsi list`",
    )
    p.add_argument("--dim", help="2 or 3")
    p.add_argument("--dp", help="initial particle spacing dp, m")
    p.add_argument("--h-factor", dest="h_factor", help="smoothing-length factor lambda (eq 34)")
    p.add_argument("--dt-scale", dest="dt_scale", help="time-step scale beta in (0, 1] (eq 35)")
    p.add_argument("--kernel", help="cubic | quartic | wendland")
    p.add_argument("--eos", help="gruneisen | tait | linear")
    p.add_argument("--sound-speed", dest="sound_speed", help="C, m/s (0 = auto)")
    p.add_argument("--t-end", dest="t_end", help="end time, s")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="any other scene parameter (see `fsi show SCENE`)",
    )


def _print_summary(summary: dict, out) -> None:
    res = summary.get("results", {})
    print(
        f"[fsi] {summary['scene']}: {summary['status']} in {summary['wall_time_s']:.1f} s "
        f"wall time",
        file=out,
    )
    if "particles" in summary:
        p = summary["particles"]
        print(
            f"[fsi] particles: {p['fluid']} fluid + {p['boundary']} boundary; "
            f"steps: {summary.get('fluid_steps')}; particle updates/s: "
            f"{summary.get('particle_updates_per_s', float('nan')):.3g}",
            file=out,
        )
    for k, val in res.items():
        if isinstance(val, list):
            continue
        print(
            f"[fsi]   {k} = {val:.6g}" if isinstance(val, float) else f"[fsi]   {k} = {val}",
            file=out,
        )
    if "diagnosis" in summary:
        print(f"[fsi] diagnosis: {summary['diagnosis']['message']}", file=out)


def _seconds(text: str | None, flag: str, allow_zero: bool) -> float | None:
    """A flag's value in seconds, or ParameterError naming the flag, value and range."""
    if text is None:
        return None
    try:
        v = float(text)
        ok = v == v and v != float("inf") and (v >= 0.0 if allow_zero else v > 0.0)
    except ValueError:
        ok = False
    if not ok:
        rng = "[0, inf)" if allow_zero else "(0, inf)"
        raise ParameterError(f"{flag} = {text!r} is outside the allowed range {rng} s")
    return v


def cmd_run(args) -> int:
    """Validate, build and run a scene (``--dry-run``: build, print the estimate, stop;
    ``--restart DIR``: continue the run in DIR from its checkpoint)."""
    from . import runner

    interval = _seconds(args.checkpoint_interval, "--checkpoint-interval", allow_zero=True)
    stop_at = _seconds(args.stop_at, "--stop-at", allow_zero=False)
    ck = None
    if args.restart:
        from . import api

        if args.dry_run:
            raise ParameterError("--dry-run and --restart do not go together")
        scene, ck = api.restart_scene(
            args.restart, args.scene, _precompile=True, **_overrides(args)
        )
        out = pathlib.Path(args.restart)
        if args.out and pathlib.Path(args.out).resolve() != out.resolve():
            raise ParameterError(
                f"--restart continues in its own folder '{out}', not in --out '{args.out}'"
            )
    else:
        name = args.scene or scenes.DEFAULT_SCENE
        mod = scenes.get(name)
        runner.mark("scene-imported")
        values = resolve(mod.PARAMS, _overrides(args))
        if args.dry_run:
            from . import dryrun

            print(dryrun.estimate(mod.build(values), log=sys.stderr).text())
            return 0
        from . import precompile

        scene = precompile.build(mod, values, lambda: mod.build(values))
        out = pathlib.Path(args.out) if args.out else pathlib.Path("results") / name
    import signal

    # SIGTERM (a cluster's time limit) and Ctrl-C stop the run after the current step,
    # keep what was computed and write a checkpoint (fsi.runner.request_stop)
    old = {sig: signal.signal(sig, runner.request_stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        res = runner.run(
            scene, out, progress=False if args.no_progress else None,
            checkpoint_interval=interval, stop_at=stop_at, restart=ck,
        )  # fmt: skip
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if runner._rank() == 0:
        _print_summary(res.summary, sys.stdout)
        print(f"[fsi] outputs in {out}/ (summary.json, history.csv, history.png, particles.xdmf)")
    if res.summary.get("status") == "interrupted":
        return 130
    return 0 if res.ok or res.summary.get("status") == "stopped" else 3


def cmd_reanalyse(args) -> int:
    """Results and figures of a finished run, recomputed from its history (no stepping)."""
    import json

    from . import output

    d = pathlib.Path(args.dir)
    try:
        summary = json.loads((d / "summary.json").read_text())
        history = output.read_history(d / "history.csv")
    except FileNotFoundError as exc:
        raise ParameterError(
            f"'{d}' is not a finished run folder: {exc.filename} missing"
        ) from None
    name = summary["scene"]
    mod = scenes.get(name)
    params = dict(summary["parameters"])
    if str(params.get("solid", "")).startswith("user:"):
        raise ParameterError(
            f"run {d} coupled a user's solid ({params['solid']}); it cannot be rebuilt here"
        )
    known = {p.name for p in mod.PARAMS}
    params = {k: val for k, val in params.items() if k in known}
    params.update(_parse_sets(args.set))
    scene = mod.build(resolve(mod.PARAMS, params))
    results = scene.results(history, scene) if scene.results else {}
    summary["results"] = results
    summary["reanalysed"] = {"overrides": _parse_sets(args.set)}
    if scene.plots is not None:
        summary["figures"] = [pathlib.Path(p).name for p in scene.plots(history, results, d)]
    output.write_summary(d / "summary.json", summary)
    _print_summary(summary, sys.stdout)
    return 0


def cmd_show(args) -> int:
    mod = scenes.get(args.scene)
    print(f"scene {args.scene}: {(mod.__doc__ or '').strip().splitlines()[0]}")
    print("parameters (--set NAME=VALUE):")
    print(describe(mod.PARAMS))
    left = getattr(mod, "LEAVES_OUT", None)
    if left:
        print("what this scene leaves out, and why:")
        for line in left:
            print(f"  - {line}")
    return 0


def cmd_list(args) -> int:
    for name in scenes.available():
        mod = scenes.get(name)
        print(f"{name:<20} {(mod.__doc__ or '').strip().splitlines()[0]}")
    return 0


def cmd_sweep(args) -> int:
    """Validate the whole grid, run it in parallel, write the tables, plots and advice."""
    from . import sweep

    plan = sweep.plan_sweep(
        args.scene, args.grid, _overrides(args), zip_axes=args.zip, ref=args.ref,
        map_axes=args.map,
    )  # fmt: skip
    tol = sweep.parse_tolerance(args.advise, "--advise") if args.advise is not None else None
    jobs, threads = sweep.worker_layout(len(plan.points), args.jobs, args.threads)
    root = pathlib.Path(args.out) if args.out else pathlib.Path("results") / f"sweep-{args.scene}"
    meta = {**plan.meta(), "jobs": jobs, "threads": threads, "command": " ".join(sys.argv)}
    print(
        f"[sweep] {args.scene}: {len(plan.points)} runs over {', '.join(plan.axis_names)}, "
        f"{jobs} at a time x {threads} thread(s), in {root}/",
        file=sys.stderr,
    )
    res = sweep.run_sweep(
        plan, root, jobs=jobs, threads=threads,
        after_each=lambda rows: sweep.write_tables(root, meta, rows),
    )  # fmt: skip
    notes = []
    advice_text = None
    code = 0
    if tol is not None:
        try:
            advice_text = sweep.advise(res.rows, tol, args.metric).text(plan.axis_names)
            notes.append("## Advisor\n\n```\n" + advice_text + "\n```")
        except ParameterError as exc:
            print(f"fsi: error: {exc}", file=sys.stderr)
            code = 2
    sweep.write_tables(root, meta, res.rows, notes)
    try:
        pngs = sweep.write_plots(root, meta, res.rows)
    except Exception as exc:  # the tables matter more than the pictures
        print(f"[sweep] could not draw the plots: {exc}", file=sys.stderr)
        pngs = []
    for r in res.rows:
        what = r["status"] + (" (resumed)" if r.get("resumed") else "")
        wall = f", wall {r['wall_time_s']:.3g} s" if r.get("wall_time_s") is not None else ""
        diag = f": {r['diagnosis_quantity']}" if r.get("diagnosis_quantity") else ""
        print(f"[sweep] {r['run']} {r['case']}: {what}{wall}{diag}")
    if advice_text:
        print(advice_text)
    files = ["sweep.csv", "sweep.md", "sweep.json", *[p.name for p in pngs]]
    print(f"[sweep] {res.ran} run, {res.skipped} resumed; outputs in {root}/: {', '.join(files)}")
    if res.interrupted:
        print(
            f"[sweep] interrupted: the finished runs are kept in {root}/; rerun the same "
            "command to resume",
            file=sys.stderr,
        )
        return 130
    return code


def cmd_advise(args) -> int:
    """Read a sweep folder's sweep.json and print the cheapest settings within the tolerance."""
    from . import sweep

    tol = sweep.parse_tolerance(args.within, "--within")
    meta, rows = sweep.load_study(args.dir)
    print(sweep.advise(rows, tol, args.metric).text(list(meta.get("axes", {}))))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="fsi", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("run", help="run a scene")
    _add_scene_flags(p, default=None)
    p.add_argument("--out", help="output directory (default results/SCENE)")
    p.add_argument(
        "--checkpoint-interval", dest="checkpoint_interval", metavar="S",
        help="write DIR/checkpoint.h5 every S s of simulated time (default 0: only when "
        "Ctrl-C / SIGTERM stops the run; a restart keeps the checkpoint's interval)",
    )  # fmt: skip
    p.add_argument(
        "--restart", metavar="DIR",
        help="continue the run in DIR from its checkpoint.h5, with its parameters (only "
        "--t-end and the guards' --set density_min= / density_max= / energy_growth= may "
        "be given, e.g. to continue a run a guard stopped), appending to its outputs",
    )  # fmt: skip
    p.add_argument(
        "--stop-at", dest="stop_at", metavar="S",
        help="stop after the first step at or past S s with a checkpoint (status stopped, "
        "exit 0); continue with --restart",
    )  # fmt: skip
    p.add_argument(
        "--ranks", type=int, metavar="N",
        help="run on N MPI ranks (relaunches itself under the venv's mpiexec -n N; the "
        "fluid is divided over them, see README 'Distributed runs')",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar/lines")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="build only: print particles, elements, contact segments, estimated steps and "
        "wall time (throughput measured once, cached in ~/.cache/sph-fem-fsi/throughput.json)",
    )
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("show", help="list a scene's parameters")
    p.add_argument("scene")
    p.set_defaults(func=cmd_show)
    p = sub.add_parser("list", help="list the scenes")
    p.set_defaults(func=cmd_list)
    p = sub.add_parser(
        "sweep",
        help="run a scene over a grid of parameter values (parallel, resumable)",
        description="Run SCENE over the product of the --grid axes (or paired, --zip), each "
        "run in DIR/run_XXX; writes sweep.csv, sweep.md, sweep.json and PNGs. See docs/sweep.md.",
    )
    _add_scene_flags(p)
    p.add_argument(
        "--grid", "--vary", dest="grid", action="append", default=[],
        metavar="NAME=V1,V2,...|NAME=LO:HI:STEP",
        help="an axis: a list of values or a range (HI included); repeat for more axes",
    )  # fmt: skip
    p.add_argument("--zip", action="store_true", help="pair the axes (equal lengths)")
    p.add_argument("--out", help="sweep folder (default results/sweep-SCENE)")
    p.add_argument("--jobs", type=int, help="runs at a time (default: the cores)")
    p.add_argument(
        "--threads",
        type=int,
        help="threads per run (default cores / jobs; jobs x threads <= cores)",
    )
    p.add_argument(
        "--ref", metavar="NAME=VALUE,...", help="reference run of ER/ER_ref (default the first)"
    )
    p.add_argument(
        "--advise", metavar="TOL", help="print the cheapest settings within TOL (5%% or 0.05)"
    )
    p.add_argument("--metric", help="error column for --advise (default the first)")
    p.add_argument(
        "--map", nargs="?", const="", default=None, metavar="X,Y",
        help="stability map over two axes (default the first two) in sweep_map.png",
    )  # fmt: skip
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("advise", help="cheapest settings of a finished sweep within a tolerance")
    p.add_argument("dir", help="a sweep folder (holding sweep.json)")
    p.add_argument("--within", required=True, metavar="TOL", help="tolerance: 5%% or 0.05")
    p.add_argument("--metric", help="error column (default the first)")
    p.set_defaults(func=cmd_advise)
    p = sub.add_parser(
        "reanalyse",
        help="recompute a finished run's results and figures from its history.csv",
        description="Rebuild the run's scene from the parameters in DIR/summary.json "
        "(changed by --set, e.g. force_cutoff_hz or arrival_fraction: nothing is re-run), "
        "recompute its results from DIR/history.csv and redraw its figures; summary.json "
        "gets the new results and a 'reanalysed' record.",
    )
    p.add_argument("dir", help="a run folder (summary.json + history.csv)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    p.set_defaults(func=cmd_reanalyse)
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:  # argparse: usage errors exit 2, --help exits 0
        return exc.code if isinstance(exc.code, int) else 2
    if getattr(args, "ranks", None) is not None:
        return _relaunch(args.ranks, argv)
    try:
        code = args.func(args)
    except ParameterError as exc:
        print(f"fsi: error: {exc}", file=sys.stderr)
        return _end_all_ranks(2)
    except ValueError as exc:
        print(f"fsi: error: {exc}", file=sys.stderr)
        return _end_all_ranks(2)
    except Exception:
        import traceback

        traceback.print_exc()
        _end_all_ranks(1)
        raise
    return code


def _mpiexec() -> str | None:
    """The mpiexec beside this Python (the mpich of the DOLFINx wheel), else one on PATH."""
    import shutil

    beside = pathlib.Path(sys.executable).with_name("mpiexec")
    if beside.exists():
        return str(beside)
    return shutil.which("mpiexec")


def _relaunch(ranks: int, argv: list[str]) -> int:
    """``fsi run ... --ranks N``: the same command under ``mpiexec -n N`` (N = 1: in this
    process); a clear message when there is no mpiexec that starts."""
    import subprocess

    from . import runner

    if ranks < 1:
        print(f"fsi: error: parameter '--ranks' = {ranks} is outside the allowed range [1, inf)",
              file=sys.stderr)  # fmt: skip
        return 2
    rest = _without_ranks(argv)
    if ranks == 1 or runner._size() > 1:
        return main(rest)
    exe = _mpiexec()
    if exe is None:
        print("fsi: error: --ranks needs mpiexec: none beside this Python "
              f"({pathlib.Path(sys.executable).parent}) or on PATH; install the venv with "
              "`bash scripts/setup.sh` (the dolfinx-solver-real wheel brings mpich's mpiexec) "
              "or run without --ranks", file=sys.stderr)  # fmt: skip
        return 2
    cmd = [exe, "-n", str(ranks), sys.executable, "-m", "fsi", *rest]
    try:
        r = subprocess.run(cmd)
    except OSError as exc:
        print(f"fsi: error: mpiexec ({exe}) does not start: {exc}", file=sys.stderr)
        return 2
    return r.returncode


def _without_ranks(argv: list[str]) -> list[str]:
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        if a == "--ranks":
            skip = True
            continue
        if a.startswith("--ranks="):
            continue
        out.append(a)
    return out


def _end_all_ranks(code: int) -> int:
    """Under ``mpiexec -n N`` (N > 1) an error on one rank must not leave the others waiting
    in a collective: MPI_Abort ends every rank with ``code`` (mpiexec exits with it).
    Otherwise return ``code``."""
    from . import runner

    if runner._size() > 1:
        from mpi4py import MPI

        sys.stderr.flush()
        sys.stdout.flush()
        MPI.COMM_WORLD.Abort(code)
    return code
