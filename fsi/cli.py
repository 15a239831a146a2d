"""Command line: ``fsi run SCENE``, ``fsi show SCENE``, ``fsi list``, ``fsi sweep SCENE``."""

from __future__ import annotations

import argparse
import itertools
import json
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


def _add_scene_flags(p):
    p.add_argument(
        "scene",
        nargs="?",
        default=scenes.DEFAULT_SCENE,
        help=f"scene name (default {scenes.DEFAULT_SCENE}); see `fsi list`",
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


def cmd_run(args) -> int:
    from . import runner

    mod = scenes.get(args.scene)
    values = resolve(mod.PARAMS, _overrides(args))
    scene = mod.build(values)
    out = pathlib.Path(args.out) if args.out else pathlib.Path("results") / args.scene
    res = runner.run(scene, out, progress=False if args.no_progress else None)
    if runner._rank() == 0:
        _print_summary(res.summary, sys.stdout)
        print(f"[fsi] outputs in {out}/ (summary.json, history.csv, history.png, particles.xdmf)")
    return 0 if res.ok else 3


def cmd_show(args) -> int:
    mod = scenes.get(args.scene)
    print(f"scene {args.scene}: {(mod.__doc__ or '').strip().splitlines()[0]}")
    print("parameters (--set NAME=VALUE):")
    print(describe(mod.PARAMS))
    return 0


def cmd_list(args) -> int:
    for name in scenes.available():
        mod = scenes.get(name)
        print(f"{name:<20} {(mod.__doc__ or '').strip().splitlines()[0]}")
    return 0


def cmd_sweep(args) -> int:
    """Run the scene over the product of --vary lists; print results and wall time."""
    from . import runner

    mod = scenes.get(args.scene)
    base = _overrides(args)
    axes = []
    for it in args.vary:
        if "=" not in it:
            raise ParameterError(f"--vary expects NAME=V1,V2,..., got {it!r}")
        k, vals = it.split("=", 1)
        axes.append((k.strip().replace("-", "_"), [s for s in vals.split(",") if s]))
    rows = []
    root = pathlib.Path(args.out) if args.out else pathlib.Path("results") / f"sweep-{args.scene}"
    combos = list(itertools.product(*[vals for _, vals in axes]))
    # validate every combination before running any
    for combo in combos:
        resolve(mod.PARAMS, {**base, **{k: v for (k, _), v in zip(axes, combo, strict=True)}})
    for combo in combos:
        ov = {**base, **{k: v for (k, _), v in zip(axes, combo, strict=True)}}
        tag = "_".join(f"{k}={v}" for (k, _), v in zip(axes, combo, strict=True)) or "base"
        scene = mod.build(resolve(mod.PARAMS, ov))
        res = runner.run(scene, root / tag, progress=False)
        row = {
            "case": tag,
            "status": res.summary["status"],
            "wall_time_s": res.summary["wall_time_s"],
        }
        row.update({k: v for k, v in res.results.items() if not isinstance(v, list)})
        rows.append(row)
        print(json.dumps(row), flush=True)
    if runner._rank() == 0:
        root.mkdir(parents=True, exist_ok=True)
        (root / "sweep.json").write_text(json.dumps(rows, indent=2))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="fsi", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("run", help="run a scene")
    _add_scene_flags(p)
    p.add_argument("--out", help="output directory (default results/SCENE)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar/lines")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("show", help="list a scene's parameters")
    p.add_argument("scene")
    p.set_defaults(func=cmd_show)
    p = sub.add_parser("list", help="list the scenes")
    p.set_defaults(func=cmd_list)
    p = sub.add_parser("sweep", help="run a scene over parameter lists")
    _add_scene_flags(p)
    p.add_argument("--vary", action="append", default=[], metavar="NAME=V1,V2,...")
    p.add_argument("--out")
    p.set_defaults(func=cmd_sweep)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except ParameterError as exc:
        print(f"fsi: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"fsi: error: {exc}", file=sys.stderr)
        return 2
