"""Parameter studies: ``fsi sweep`` grids, parallel runs, tables, plots, Pareto front, advisor.

A sweep runs one scene over a grid of parameter values (the full product of its axes, or the
axes paired with ``zip``), each run as its own ``python -m fsi run`` process in its own folder
``DIR/run_XXX`` with its own ``summary.json``. Everything is validated before the first run.

Outputs in the sweep folder (rewritten after every finished run, so an interrupted sweep keeps
a usable table):

* ``sweep.json``: the study (scene, axes, fixed settings, reference run, error columns) and one
  row per grid point; ``fsi advise DIR`` reads it.
* ``sweep.csv`` / ``sweep.md``: parameters varied, status, the scene's error figures (every
  numeric key of ``summary["results"]`` whose name contains ``error`` or ``rms``), the
  normalised errors ER/ER_ref (|error| over |error| of the reference run, as the paper's
  Tables 5 and 7), wall time, particles, steps, and the guard's diagnosis quantity.
* PNGs (written at the end, and on an interrupt): ``sweep_<axis>.png`` each error column
  against each axis, ``sweep_wall_time_dp.png`` wall time against dp when dp is an axis (the
  paper's Fig 12), ``sweep_pareto.png`` error against wall time with the Pareto front, and with
  a stability map ``sweep_map.png``.

Resuming: a folder whose ``summary.json`` has status ``completed`` or ``unstable`` and the same
parameter values as a grid point is that grid point's result; it is not run again. Folders of
crashed or interrupted runs (no summary) are run again.

The advisor's tolerance rule (:func:`advise`): on a column whose name contains
``relative_error`` the values are fractions, so ``5%`` means ``|value| <= 0.05``; on any other
column the tolerance is relative to the best (smallest ``|value|``) completed run:
``|value| <= (1 + 0.05) * |best|``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import IO, Any

from . import scenes
from .params import Param, ParameterError, resolve

__all__ = [
    "Advice",
    "Axis",
    "SweepOutcome",
    "SweepPlan",
    "advise",
    "build_grid",
    "error_columns",
    "format_value",
    "load_study",
    "parse_axis",
    "parse_range",
    "parse_tolerance",
    "pareto_front",
    "plan_sweep",
    "run_sweep",
    "worker_layout",
    "write_plots",
    "write_tables",
]

#: most values a LO:HI:STEP range may expand to (a typo such as a step of 1e-6 stops here)
MAX_RANGE_VALUES = 1000
#: statuses of a finished run (its folder is skipped on a rerun)
FINISHED = ("completed", "unstable")


# --------------------------------------------------------------------------------------------
# grid parsing and validation
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept parameter.

    Attributes:
        name: the scene parameter's name.
        values: its values, converted to the parameter's type and range-checked, in order.
    """

    name: str
    values: tuple


def format_value(value: Any) -> str:
    """The text ``--set`` takes for a value: exact for floats, ``true``/``false`` for bools."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _number(text: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ParameterError(f"{what} = {text!r} is not a number") from None
    if not math.isfinite(x):
        raise ParameterError(f"{what} = {text!r} is not a finite number")
    return x


def parse_range(name: str, spec: str, param: Param, option: str = "--grid") -> list[float | int]:
    """Expand ``LO:HI:STEP`` (HI included when it lies on the step) for a numeric parameter.

    Args:
        name: the parameter's name (for messages). spec: ``"LO:HI:STEP"``, e.g. ``"1.05:1.3:0.05"``.
        param: the parameter (its type must be float or int). option: the flag, for messages.

    Returns:
        The values LO, LO + STEP, ... up to HI, each rounded to 12 significant digits so that
        ``1.05:1.3:0.05`` gives 1.1, not 1.1000000000000003.

    Raises:
        ParameterError: not three numbers, a zero step, a step pointing away from HI, a
            non-numeric parameter, an int parameter with a fractional bound or step, or more than
            MAX_RANGE_VALUES values.
    """
    parts = spec.split(":")
    if len(parts) != 3:
        raise ParameterError(
            f"{option} {name}={spec!r} is a malformed range: expected LO:HI:STEP (three numbers)"
        )
    if param.type_name not in ("float", "int") or param.choices is not None:
        raise ParameterError(
            f"{option} {name}={spec!r}: a LO:HI:STEP range needs a numeric parameter; "
            f"'{name}' takes {param.range_text()}: list the values as {name}=V1,V2,..."
        )
    lo, hi, step = (_number(p.strip(), f"{option} {name} range {w}") for p, w in
                    zip(parts, ("LO", "HI", "STEP"), strict=True))  # fmt: skip
    if step == 0.0:
        raise ParameterError(f"{option} {name}={spec!r}: STEP = 0; allowed: a non-zero step")
    if (hi - lo) * step < 0.0:
        raise ParameterError(
            f"{option} {name}={spec!r}: STEP = {step:g} points away from HI = {hi:g} "
            f"(LO = {lo:g}); use a {'negative' if hi < lo else 'positive'} step"
        )
    n = math.floor((hi - lo) / step + 1e-9) + 1
    if n > MAX_RANGE_VALUES:
        raise ParameterError(
            f"{option} {name}={spec!r} expands to {n} values; allowed: at most {MAX_RANGE_VALUES}"
        )
    if param.type_name == "int":
        if not all(float(x).is_integer() for x in (lo, hi, step)):
            raise ParameterError(
                f"{option} {name}={spec!r}: '{name}' is an integer; LO, HI and STEP must be whole"
            )
        return [int(lo) + i * int(step) for i in range(n)]
    return [float(f"{lo + i * step:.12g}") for i in range(n)]


def parse_axis(
    text: str, params: Sequence[Param], option: str = "--grid", allow_repeats: bool = False
) -> Axis:
    """Parse ``NAME=V1,V2,...`` or ``NAME=LO:HI:STEP`` and check every value.

    Args:
        text: the option's argument. params: the scene's parameters. option: for messages.
        allow_repeats: a value may appear more than once (paired axes, ``--zip``).

    Raises:
        ParameterError: no ``=``, an unknown name (listing the known ones), no values (an empty
            grid), an empty value, a malformed range, a value of the wrong type or out of
            range (naming the parameter, value and allowed range), or a value given twice.
    """
    if "=" not in text:
        raise ParameterError(f"{option} expects NAME=V1,V2,... or NAME=LO:HI:STEP, got {text!r}")
    name, spec = text.split("=", 1)
    name = name.strip().replace("-", "_")
    spec = spec.strip()
    by_name = {p.name: p for p in params}
    if name not in by_name:
        raise ParameterError(
            f"{option} axis {name!r} is not a parameter of this scene; "
            f"known: {', '.join(sorted(by_name))}"
        )
    p = by_name[name]
    if not spec:
        raise ParameterError(
            f"{option} {name}= lists no values (an empty grid); give {name}=V1,V2,... or "
            f"{name}=LO:HI:STEP with values in {p.range_text()} {p.unit}"
        )
    if ":" in spec:
        raw: list = parse_range(name, spec, p, option)
    else:
        raw = [s.strip() for s in spec.split(",")]
        if any(s == "" for s in raw):
            raise ParameterError(
                f"{option} {name}={spec!r} has an empty value; expected {name}=V1,V2,..."
            )
    values = [p.validate(r) for r in raw]
    seen = set()
    for r, v in zip(raw, values, strict=True):
        if v in seen and not allow_repeats:
            raise ParameterError(f"{option} {name}={spec!r} lists the value {r!r} twice")
        seen.add(v)
    return Axis(name, tuple(values))


def build_grid(axes: Sequence[Axis], zip_axes: bool = False) -> list[dict[str, Any]]:
    """The grid points: the product of the axes (last axis fastest), or the axes paired.

    Raises:
        ParameterError: no axes, ``zip_axes`` with axes of different lengths, or a grid point
            that appears twice.
    """
    if not axes:
        raise ParameterError("a sweep needs at least one axis: --grid NAME=V1,V2,...")
    names = [a.name for a in axes]
    if zip_axes:
        lengths = {a.name: len(a.values) for a in axes}
        if len(set(lengths.values())) != 1:
            raise ParameterError(
                "--zip pairs axes of equal length; got "
                + ", ".join(f"{k}: {n} values" for k, n in lengths.items())
            )
        combos = zip(*[a.values for a in axes], strict=True)
    else:
        combos = itertools.product(*[a.values for a in axes])
    points = [dict(zip(names, c, strict=True)) for c in combos]
    seen = set()
    for pt in points:
        key = tuple(pt.values())
        if key in seen:
            raise ParameterError(
                "grid point "
                + ", ".join(f"{k}={format_value(v)}" for k, v in pt.items())
                + " appears twice; give each point once"
            )
        seen.add(key)
    return points


def parse_tolerance(text: str | float, option: str = "--advise") -> float:
    """A tolerance as a fraction: ``"5%"`` -> 0.05, ``"0.05"`` -> 0.05.

    Raises:
        ParameterError: not a number, not finite, or negative.
    """
    s = str(text).strip()
    pct = s.endswith("%")
    body = s[:-1].strip() if pct else s
    try:
        x = float(body)
    except ValueError:
        raise ParameterError(
            f"{option} = {text!r} is not a number; give a percentage such as 5% or a fraction "
            "such as 0.05"
        ) from None
    if not math.isfinite(x) or x < 0.0:
        raise ParameterError(
            f"{option} = {text!r} is outside the allowed range: a finite tolerance >= 0 "
            "(5% or 0.05)"
        )
    return x / 100.0 if pct else x


@dataclasses.dataclass
class SweepPlan:
    """A validated sweep, ready to run.

    Attributes:
        scene: scene name. axes: the swept parameters. fixed: the other overrides (raw, as
            given with the scene flags and ``--set``). zip_axes: axes paired, not crossed.
        points: one dict axis name -> value per grid point, in run order.
        values: every parameter's resolved value per grid point (what summary.json records).
        ref_index: the grid point whose errors normalise ER/ER_ref.
        map_axes: the axes of the stability map (x, y), or None for no map.
    """

    scene: str
    axes: list[Axis]
    fixed: dict[str, Any]
    zip_axes: bool
    points: list[dict[str, Any]]
    values: list[dict[str, Any]]
    ref_index: int = 0
    map_axes: tuple[str, ...] | None = None

    @property
    def axis_names(self) -> list[str]:
        return [a.name for a in self.axes]

    def case(self, i: int) -> str:
        """A readable tag of grid point ``i``: ``dp=0.02_h_factor=1.2``."""
        return "_".join(f"{k}={format_value(v)}" for k, v in self.points[i].items())

    def meta(self) -> dict:
        """The study as written at the top of sweep.json."""
        return {
            "scene": self.scene,
            "axes": {a.name: list(a.values) for a in self.axes},
            "fixed": {k: _plain(v) for k, v in self.fixed.items()},
            "zip": self.zip_axes,
            "ref_index": self.ref_index,
            "map_axes": list(self.map_axes) if self.map_axes else None,
        }


def _plain(v):
    return v if isinstance(v, (bool, int, float, str)) or v is None else str(v)


def plan_sweep(
    scene: str,
    grid: Sequence[str],
    fixed: dict[str, Any] | None = None,
    *,
    zip_axes: bool = False,
    ref: str | None = None,
    map_axes: str | None = None,
) -> SweepPlan:
    """Parse and validate a whole sweep; nothing runs and nothing is written.

    Args:
        scene: a registered scene name. grid: the ``--grid``/``--vary`` arguments.
        fixed: the other overrides (flags and ``--set``), name -> raw value.
        zip_axes: pair the axes instead of crossing them.
        ref: the reference run for ER/ER_ref, ``"NAME=VALUE,NAME=VALUE"`` over axes (None: the
            first grid point).
        map_axes: ``""`` (the first two axes) or ``"X,Y"`` / ``"X"``: draw a stability map;
            None: no map.

    Raises:
        ValueError: an unknown scene. ParameterError: any bad axis, value, combination of
            parameter values, reference or map axis (see :func:`parse_axis`).
    """
    mod = scenes.get(scene)
    params = mod.PARAMS
    fixed = dict(fixed or {})
    resolve(params, fixed)  # the fixed settings alone: clear errors first
    axes = [parse_axis(g, params, allow_repeats=zip_axes) for g in grid]
    names = [a.name for a in axes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ParameterError(f"--grid axis {dup[0]!r} is given more than once; give it once")
    both = [n for n in names if n in fixed]
    if both:
        raise ParameterError(
            f"parameter {both[0]!r} is both an axis (--grid) and fixed (a flag or --set); "
            "give it once"
        )
    points = build_grid(axes, zip_axes)
    values = [resolve(params, {**fixed, **pt}) for pt in points]
    plan = SweepPlan(scene, axes, fixed, zip_axes, points, values)
    if ref:
        plan.ref_index = _find_ref(plan, ref, params)
    if map_axes is not None:
        plan.map_axes = _parse_map_axes(plan, map_axes)
    return plan


def _find_ref(plan: SweepPlan, ref: str, params: Sequence[Param]) -> int:
    by_name = {p.name: p for p in params}
    want = {}
    for item in ref.split(","):
        if "=" not in item:
            raise ParameterError(f"--ref expects NAME=VALUE,NAME=VALUE over the axes, got {ref!r}")
        k, v = item.split("=", 1)
        k = k.strip().replace("-", "_")
        if k not in plan.axis_names:
            raise ParameterError(
                f"--ref names {k!r}, which is not an axis; axes: {', '.join(plan.axis_names)}"
            )
        want[k] = by_name[k].validate(v.strip())
    for i, pt in enumerate(plan.points):
        if all(pt[k] == v for k, v in want.items()):
            return i
    raise ParameterError(
        f"--ref {ref!r} matches no grid point; the axes take "
        + "; ".join(f"{a.name} in {[format_value(x) for x in a.values]}" for a in plan.axes)
    )


def _parse_map_axes(plan: SweepPlan, text: str) -> tuple[str, ...]:
    names = [s.strip().replace("-", "_") for s in text.split(",") if s.strip()]
    if not names:
        names = plan.axis_names[:2]
    if len(names) > 2 or len(set(names)) != len(names):
        raise ParameterError(f"--map takes one or two distinct axes X,Y, got {text!r}")
    for n in names:
        if n not in plan.axis_names:
            raise ParameterError(
                f"--map axis {n!r} is not a swept axis; axes: {', '.join(plan.axis_names)}"
            )
    return tuple(names)


def worker_layout(
    n_runs: int, jobs: int | None, threads: int | None, cores: int | None = None
) -> tuple[int, int]:
    """(parallel runs, threads per run) with runs x threads <= cores.

    Defaults: as many runs as cores (at most ``n_runs``), and the cores shared out among them.

    Raises:
        ParameterError: jobs or threads < 1, or jobs x threads above the core count.
    """
    cores = cores or os.cpu_count() or 1
    if jobs is not None and jobs < 1:
        raise ParameterError(f"--jobs = {jobs} is outside the allowed range [1, {cores}]")
    if threads is not None and threads < 1:
        raise ParameterError(f"--threads = {threads} is outside the allowed range [1, {cores}]")
    if jobs is None:
        jobs = max(1, min(cores // (threads or 1), max(n_runs, 1)))
    if threads is None:
        threads = max(1, cores // jobs)
    if jobs * threads > cores:
        raise ParameterError(
            f"--jobs {jobs} x --threads {threads} = {jobs * threads} exceeds the {cores} cores; "
            f"allowed: jobs x threads <= {cores}"
        )
    return jobs, threads


# --------------------------------------------------------------------------------------------
# run folders, records
# --------------------------------------------------------------------------------------------


def _read_json(path: pathlib.Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    return a == b


def _matches(summary: dict, scene: str, values: dict) -> bool:
    if summary.get("scene") != scene or summary.get("status") not in FINISHED:
        return False
    got = summary.get("parameters", {})
    return all(k in got and _same(got[k], v) for k, v in values.items())


def assign_folders(plan: SweepPlan, out: pathlib.Path) -> tuple[list[pathlib.Path], list[bool]]:
    """A folder per grid point and whether it already holds that point's finished run.

    Existing ``run_*`` folders with a finished summary whose parameters equal a grid point's are
    that point's; other finished folders are left alone; new runs get free ``run_XXX`` names
    (``XXX`` the grid index when free).
    """
    finished: dict[pathlib.Path, dict] = {}
    if out.is_dir():
        for d in sorted(out.glob("run_*")):
            s = _read_json(d / "summary.json") if d.is_dir() else None
            if s is not None and s.get("status") in FINISHED:
                finished[d] = s
    n = len(plan.points)
    width = max(3, len(str(n - 1)))
    folders: list[pathlib.Path | None] = [None] * n
    done = [False] * n
    used: set[pathlib.Path] = set(finished)
    for i, vals in enumerate(plan.values):
        for d, s in finished.items():
            if d not in {f for f in folders if f is not None} and _matches(s, plan.scene, vals):
                folders[i] = d
                done[i] = True
                break
    k = 0
    for i in range(n):
        if folders[i] is not None:
            continue
        cand = out / f"run_{i:0{width}d}"
        while cand in used:
            cand = out / f"run_{n + k:0{width}d}"
            k += 1
        folders[i] = cand
        used.add(cand)
    return [f for f in folders if f is not None], done


def error_columns(summary: dict) -> list[str]:
    """Numeric keys of ``summary["results"]`` whose name contains ``error`` or ``rms``.

    A scene names its main figure of merit in ``results["primary_error_metric"]``; that
    column comes first (the advisor's default metric).
    """
    res = summary.get("results") or {}
    out = []
    for k, v in res.items():
        if ("error" in k or "rms" in k) and _as_float(v) is not None:
            out.append(k)
    primary = res.get("primary_error_metric")
    if isinstance(primary, str) and primary in out:
        out.remove(primary)
        out.insert(0, primary)
    return out


def _as_float(v) -> float | None:
    if isinstance(v, bool) or v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str) and v in ("nan", "inf", "-inf"):
        return float(v)
    return None


def record_from_folder(folder: pathlib.Path, rc: int | None = None, log_tail: str = "") -> dict:
    """A row's run part from a run folder: status, errors, wall time, particles, steps, diagnosis.

    A folder without a finished summary is a failed run; its diagnosis is the last line the
    process wrote (``log_tail``) and its exit code.
    """
    s = _read_json(folder / "summary.json")
    if s is None or s.get("status") not in FINISHED:
        why = log_tail.strip().splitlines()[-1] if log_tail.strip() else "no summary.json"
        return {
            "status": "failed",
            "errors": {},
            "wall_time_s": None,
            "particles": None,
            "steps": None,
            "diagnosis_quantity": "bad input" if rc == 2 else "crash",
            "diagnosis": f"exit code {rc}: {why}" if rc is not None else why,
        }
    res = s.get("results") or {}
    diag = s.get("diagnosis") or {}
    parts = s.get("particles") or {}
    steps = s.get("steps", s.get("fluid_steps"))
    return {
        "status": s["status"],
        "errors": {k: _as_float(res[k]) for k in error_columns(s)},
        "wall_time_s": _as_float(s.get("wall_time_s")),
        "particles": parts.get("total"),
        "steps": steps,
        "diagnosis_quantity": diag.get("quantity") if diag else None,
        "diagnosis": diag.get("message") if diag else None,
    }


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes:
        rows: one row per grid point (see :func:`make_row`). ran: runs started now.
        skipped: grid points whose finished run was found. interrupted: stopped by SIGINT or
            SIGTERM (the rows of runs not finished have status "interrupted" or "not run").
        wall_s: the sweep's wall time, s.
    """

    rows: list[dict]
    ran: int = 0
    skipped: int = 0
    interrupted: bool = False
    wall_s: float = 0.0


def make_row(plan: SweepPlan, i: int, folder: pathlib.Path, record: dict, resumed: bool) -> dict:
    """A sweep row: run folder, case tag, the axis values, then the run's record."""
    row = {"run": folder.name, "case": plan.case(i), "dir": folder.name}
    row.update({k: _plain(v) for k, v in plan.points[i].items()})
    row.update(record)
    row["resumed"] = resumed
    return row


def _pending_row(plan, i, folder, status):
    return make_row(
        plan, i, folder,
        {"status": status, "errors": {}, "wall_time_s": None, "particles": None, "steps": None,
         "diagnosis_quantity": None, "diagnosis": None},
        False,
    )  # fmt: skip


def run_fraction(folder: pathlib.Path, t_end: float) -> float | None:
    """How far a running run has got: the last ``t`` of its ``history.csv`` over ``t_end``.

    The history is flushed row by row as the run writes it, so the last complete line is the
    run's simulated time now. None while there is no row yet (the run is building or
    compiling) or the file cannot be read.
    """
    text = _tail(folder / "history.csv", 2000)
    lines = text.splitlines()
    if text and not text.endswith("\n"):
        lines = lines[:-1]  # a line being written
    for line in reversed(lines):
        try:
            t = float(line.split(",", 1)[0])
        except ValueError:
            return None  # the header: no row yet
        return min(max(t / t_end, 0.0), 1.0) if t_end > 0 else None
    return None


def sweep_eta(
    running: Sequence[tuple[float, float | None]],
    queued: int,
    jobs: int,
    finished_walls: Sequence[float],
) -> float | None:
    """Seconds until the sweep ends, from the runs' own progress.

    A running run that has got a fraction f of its simulated time in e seconds needs about
    e (1 - f) / f more (the dam break's steps are not all equal, so this is an estimate). A
    queued run costs the mean wall time of the runs this sweep finished, or, before any has,
    the mean projected total of the running ones. The remaining work is spread over ``jobs``
    slots, and the sweep cannot end before its longest running run does.

    Args:
        running: (elapsed s, fraction done or None) of each running run.
        queued: runs not started yet. jobs: runs at a time.
        finished_walls: wall times (s) of the runs finished in this sweep.

    Returns:
        The estimate in s, or None when nothing has measured a cost yet.
    """
    projected = [e / f for e, f in running if f is not None and f >= 0.01]
    if finished_walls:
        mean = sum(finished_walls) / len(finished_walls)
    elif projected:
        mean = sum(projected) / len(projected)
    else:
        return None if (running or queued) else 0.0
    left = []
    for e, f in running:
        if f is not None and f >= 0.01:
            left.append(e * (1.0 - f) / f)
        else:
            left.append(max(mean - e, 0.0))
    total = sum(left) + queued * mean
    return max(max(left, default=0.0), total / max(jobs, 1))


def _hms(s: float) -> str:
    s = max(0, int(round(s)))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class _Progress:
    """The sweep's one progress line on stderr (rewritten in place on a terminal)."""

    def __init__(self, total: int, stream: IO[str] | None, interval_s: float = 30.0):
        self.total = total
        self.stream = stream
        self.t0 = time.monotonic()
        self.last = -math.inf
        self.interval_s = interval_s
        try:
            self.tty = bool(stream is not None and stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False

    def due(self, force: bool) -> bool:
        """Whether a line is due now (cheap: the caller estimates the ETA only then)."""
        if self.stream is None:
            return False
        now = time.monotonic()
        if not (force or self.tty or now - self.last >= self.interval_s):
            return False
        return not (self.tty and not force and now - self.last < 0.5)

    def show(self, rows, running: int, eta_s: float | None, force: bool) -> None:
        if not self.due(force):
            return
        now = time.monotonic()
        self.last = now
        st = [r["status"] for r in rows]
        done = sum(s in ("completed", "unstable", "failed") for s in st)
        el = now - self.t0
        eta = "?" if eta_s is None else _hms(eta_s)
        line = (
            f"[sweep] {done}/{self.total} done ({st.count('completed')} completed, "
            f"{st.count('unstable')} unstable, {st.count('failed')} failed), {running} running, "
            f"elapsed {_hms(el)}, ETA {eta}"
        )
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self):
        if self.stream is not None and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _child_env(threads: int) -> dict:
    env = dict(os.environ)
    for k in ("NUMBA_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[k] = str(threads)
    return env


def _command(plan: SweepPlan, i: int, folder: pathlib.Path) -> list[str]:
    cmd = [sys.executable, "-m", "fsi", "run", plan.scene, "--out", str(folder), "--no-progress"]
    for k, v in {**plan.fixed, **plan.points[i]}.items():
        cmd += ["--set", f"{k}={format_value(v)}"]
    return cmd


def _tail(path: pathlib.Path, n: int = 4000) -> str:
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - n))
            return f.read().decode("utf-8", errors="replace")
    except OSError:
        return ""


class _Interrupt(Exception):
    pass


def run_sweep(
    plan: SweepPlan,
    out: str | os.PathLike,
    *,
    jobs: int = 1,
    threads: int = 1,
    progress: IO[str] | None = sys.stderr,
    after_each: Callable[[list[dict]], None] | None = None,
    poll_s: float = 0.1,
) -> SweepOutcome:
    """Run every grid point not yet finished, ``jobs`` at a time, each in its own process.

    Each child is ``python -m fsi run SCENE --out DIR/run_XXX --set ...`` with
    NUMBA_NUM_THREADS, OPENBLAS_NUM_THREADS, OMP_NUM_THREADS and MKL_NUM_THREADS set to
    ``threads``; its stdout and stderr go to ``run_XXX/sweep_child.log``. A run that a guard
    stops (exit 3, status "unstable") or that crashes is recorded and the sweep goes on.
    The children run in their own session, so a terminal's Ctrl-C reaches only the sweep:
    SIGINT or SIGTERM makes it terminate the children and return with ``interrupted``; the
    finished runs stay usable and a rerun resumes. Any other exception kills the children.

    Args:
        plan: from :func:`plan_sweep`. out: the sweep folder.
        jobs: runs at a time (>= 1). threads: threads per run (>= 1).
        progress: stream for the progress line (None: silent).
        after_each: called with the rows after every finished run (to rewrite the tables).
        poll_s: how often the children are polled, s.
    """
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    folders, done = assign_folders(plan, out)
    rows = []
    for i, f in enumerate(folders):
        if done[i]:
            rows.append(make_row(plan, i, f, record_from_folder(f), True))
        else:
            rows.append(_pending_row(plan, i, f, "not run"))
    todo = [i for i in range(len(folders)) if not done[i]]
    outcome = SweepOutcome(rows=rows, skipped=len(folders) - len(todo))
    prog = _Progress(len(folders), progress)
    running: dict[int, tuple[subprocess.Popen, Any]] = {}
    started: dict[int, float] = {}  # when each running run started (monotonic s)
    walls: list[float] = []  # wall times of the runs finished in this sweep
    t0 = time.monotonic()

    def on_term(signum, frame):
        raise _Interrupt()

    old = None
    try:
        old = signal.signal(signal.SIGTERM, on_term)
    except ValueError:  # not the main thread
        old = None
    try:
        if after_each is not None:
            after_each(rows)
        prog.show(rows, 0, None, True)
        queue = list(todo)
        while queue or running:
            while queue and len(running) < jobs:
                i = queue.pop(0)
                f = folders[i]
                f.mkdir(parents=True, exist_ok=True)
                (f / "summary.json").unlink(missing_ok=True)  # a stale one never counts
                log = open(f / "sweep_child.log", "w")  # noqa: SIM115 (closed when it ends)
                p = subprocess.Popen(
                    _command(plan, i, f), stdout=log, stderr=subprocess.STDOUT,
                    env=_child_env(threads), stdin=subprocess.DEVNULL,
                    start_new_session=True,  # Ctrl-C reaches the sweep, which ends them
                )  # fmt: skip
                running[i] = (p, log)
                started[i] = time.monotonic()
                rows[i] = _pending_row(plan, i, f, "running")
                outcome.ran += 1
            time.sleep(poll_s)
            ended = [i for i, (p, _) in running.items() if p.poll() is not None]
            for i in ended:
                p, log = running.pop(i)
                log.close()
                rec = record_from_folder(
                    folders[i], p.returncode, _tail(folders[i] / "sweep_child.log")
                )
                rows[i] = make_row(plan, i, folders[i], rec, False)
                walls.append(time.monotonic() - started.pop(i))
            if ended and after_each is not None:
                after_each(rows)
            if prog.due(bool(ended)):
                now = time.monotonic()
                progress_now = [
                    (now - started[i], run_fraction(folders[i], plan.values[i].get("t_end", 0.0)))
                    for i in running
                ]
                eta = sweep_eta(progress_now, len(queue), jobs, walls)
                prog.show(rows, len(running), eta, bool(ended))
    except (KeyboardInterrupt, _Interrupt):
        outcome.interrupted = True
        for p, _ in running.values():
            if p.poll() is None:
                p.terminate()
        for i, (p, log) in running.items():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            log.close()
            rec = record_from_folder(folders[i], p.returncode)
            if rec["status"] in FINISHED:  # it finished just before the signal
                rows[i] = make_row(plan, i, folders[i], rec, False)
            else:
                rows[i] = _pending_row(plan, i, folders[i], "interrupted")
        running.clear()
        if after_each is not None:
            after_each(rows)
    finally:
        for p, log in running.values():  # any other exception: no child outlives the sweep
            if p.poll() is None:
                p.kill()
                p.wait()
            log.close()
        prog.close()
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    outcome.wall_s = time.monotonic() - t0
    return outcome


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------


def study_error_columns(rows: Sequence[dict]) -> list[str]:
    """Error columns over all rows, in order of first appearance."""
    cols: list[str] = []
    for r in rows:
        for k in r.get("errors", {}):
            if k not in cols:
                cols.append(k)
    return cols


def normalised_errors(rows: Sequence[dict], ref_index: int) -> list[dict[str, float | None]]:
    """ER/ER_ref per row and error column: |error| / |error of the reference row|.

    None where either value is missing; nan where the reference's error is 0.
    """
    cols = study_error_columns(rows)
    ref = rows[ref_index].get("errors", {}) if rows else {}
    out = []
    for r in rows:
        d: dict[str, float | None] = {}
        for c in cols:
            v, v0 = r.get("errors", {}).get(c), ref.get(c)
            if v is None or v0 is None or not math.isfinite(v) or not math.isfinite(v0):
                d[c] = None
            else:
                d[c] = abs(v) / abs(v0) if v0 != 0 else math.nan
        out.append(d)
    return out


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _atomic_write(path: pathlib.Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def _columns(meta: dict, rows: Sequence[dict]):
    axes = list(meta["axes"])
    errs = study_error_columns(rows)
    return axes, errs


def write_tables(
    out: str | os.PathLike, meta: dict, rows: Sequence[dict], notes: Sequence[str] = ()
) -> None:
    """Rewrite sweep.json, sweep.csv and sweep.md (atomically) from the rows.

    Args:
        out: sweep folder. meta: :meth:`SweepPlan.meta` (plus anything to record).
        rows: one per grid point. notes: extra markdown paragraphs (advisor output, ...).
    """
    out = pathlib.Path(out)
    axes, errs = _columns(meta, rows)
    ref_index = int(meta.get("ref_index", 0))
    er = normalised_errors(rows, ref_index) if rows else []
    study = dict(meta)
    study["error_columns"] = errs
    study["ref_run"] = rows[ref_index]["run"] if rows else None
    study["rows"] = [{**r, "er_over_ref": e} for r, e in zip(rows, er, strict=True)]
    from .output import to_jsonable

    _atomic_write(out / "sweep.json", json.dumps(to_jsonable(study), indent=2) + "\n")

    header = (["run", *axes, "status", *errs, *[f"ER/ER_ref {c}" for c in errs],
               "wall_time_s", "particles", "steps", "diagnosis_quantity", "diagnosis"])  # fmt: skip
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r, e in zip(rows, er, strict=True):
        w.writerow(
            [r["run"], *[format_value(r[a]) for a in axes], r["status"],
             *[_fmt(r["errors"].get(c), 12) for c in errs], *[_fmt(e[c], 12) for c in errs],
             _fmt(r["wall_time_s"], 12), _fmt(r["particles"]), _fmt(r["steps"]),
             _fmt(r["diagnosis_quantity"]), _fmt(r["diagnosis"])]
        )  # fmt: skip
    _atomic_write(out / "sweep.csv", buf.getvalue())
    _atomic_write(out / "sweep.md", _markdown(meta, rows, er, axes, errs, notes))


def _values_text(values) -> str:
    return ", ".join(format_value(x) for x in values)


def _md_row(cells) -> str:
    return "| " + " | ".join(str(c).replace("|", "/") for c in cells) + " |"


def _markdown(meta, rows, er, axes, errs, notes) -> str:
    ref_index = int(meta.get("ref_index", 0))
    st = [r["status"] for r in rows]
    lines = [
        f"# Sweep of `{meta['scene']}`",
        "",
        "Axes: "
        + "; ".join(f"`{a}` = {_values_text(v)}" for a, v in meta["axes"].items())
        + (" (paired, --zip)" if meta.get("zip") else " (full grid)"),
        "",
        "Fixed: "
        + (
            ", ".join(f"`{k}={format_value(v)}`" for k, v in meta["fixed"].items())
            or "scene defaults"
        ),  # fmt: skip
        "",
        f"Runs: {len(rows)}; {st.count('completed')} completed, {st.count('unstable')} stopped by "
        f"a guard, {st.count('failed')} failed, "
        f"{len(rows) - sum(s in ('completed', 'unstable', 'failed') for s in st)} not finished."
        + (
            f" {meta['jobs']} at a time, {meta['threads']} thread(s) each."
            if "jobs" in meta
            else ""
        ),
        "",
    ]
    if rows:
        lines += [
            f"ER/ER_ref: |error| over |error| of the reference run `{rows[ref_index]['run']}` "
            f"({rows[ref_index]['case']}), as the paper's Tables 5 and 7.",
            "",
        ]
    head = ["run", *axes, "status", *errs, *[f"ER/ER_ref {c}" for c in errs], "wall [s]",
            "particles", "steps", "diagnosis"]  # fmt: skip
    lines += [_md_row(head), _md_row(["---"] * len(head))]
    for r, e in zip(rows, er, strict=True):
        lines.append(
            _md_row([r["run"], *[format_value(r[a]) for a in axes], r["status"],
                     *[_fmt(r["errors"].get(c)) for c in errs], *[_fmt(e[c], 3) for c in errs],
                     _fmt(r["wall_time_s"], 3), _fmt(r["particles"]), _fmt(r["steps"]),
                     _fmt(r["diagnosis_quantity"])])
        )  # fmt: skip
    diag = [r for r in rows if r.get("diagnosis")]
    if diag:
        lines += ["", "Diagnoses:", ""]
        lines += [f"- `{r['run']}` ({r['case']}): {r['diagnosis']}" for r in diag]
    if meta.get("map_axes"):
        lines += ["", *stability_summary(meta, rows)]
    for n in notes:
        lines += ["", n]
    return "\n".join(lines) + "\n"


def stability_summary(meta: dict, rows: Sequence[dict]) -> list[str]:
    """Markdown lines: bounded vs stopped runs, by diagnosis quantity, over the map axes."""
    x_ax, *rest = meta["map_axes"]
    y_ax = rest[0] if rest else None
    st = [r["status"] for r in rows]
    qty: dict[str, int] = {}
    for r in rows:
        if r["status"] in ("unstable", "failed"):
            q = r.get("diagnosis_quantity") or r["status"]
            qty[q] = qty.get(q, 0) + 1
    lines = [
        "## Stability map",
        "",
        f"{st.count('completed')} of {len(rows)} runs stayed bounded (completed); "
        f"{st.count('unstable')} were stopped by a guard, {st.count('failed')} failed"
        + (": " + ", ".join(f"{k} {n}" for k, n in qty.items()) if qty else "")
        + ". Map: `sweep_map.png`.",
        "",
    ]
    xs = meta["axes"][x_ax]
    ys = meta["axes"][y_ax] if y_ax else [None]
    head = [f"{y_ax} \\ {x_ax}" if y_ax else x_ax, *[format_value(x) for x in xs]]
    lines += [_md_row(head), _md_row(["---"] * len(head))]
    for y in ys:
        cells = []
        for x in xs:
            sel = [r for r in rows if r[x_ax] == x and (y_ax is None or r[y_ax] == y)]
            cells.append(", ".join(_cell(r) for r in sel) or "")
        lines.append(_md_row([format_value(y) if y_ax else "", *cells]))
    return lines


def _cell(r: dict) -> str:
    if r["status"] == "completed":
        return "ok"
    if r["status"] in ("unstable", "failed"):
        return f"stop: {r.get('diagnosis_quantity') or r['status']}"
    return r["status"]


def load_study(out: str | os.PathLike) -> tuple[dict, list[dict]]:
    """(meta, rows) of a sweep folder's sweep.json.

    Raises:
        ParameterError: the folder holds no readable sweep.json.
    """
    p = pathlib.Path(out) / "sweep.json"
    d = _read_json(p)
    if not isinstance(d, dict) or "rows" not in d:
        raise ParameterError(f"{p} is missing or not a sweep's sweep.json; run `fsi sweep` first")
    rows = d.pop("rows")
    for r in rows:
        r["errors"] = {k: _as_float(v) for k, v in r.get("errors", {}).items()}
        if isinstance(r.get("wall_time_s"), str):
            r["wall_time_s"] = _as_float(r["wall_time_s"])
    return d, rows


# --------------------------------------------------------------------------------------------
# Pareto front and advisor
# --------------------------------------------------------------------------------------------


def pareto_front(errors: Sequence[float], walls: Sequence[float]) -> list[bool]:
    """Non-dominated points: no other point has error <= and wall <= with one strictly lower.

    Args:
        errors: (n,) |error| per run. walls: (n,) wall time per run, s. Points with a
            non-finite value are never on the front.

    Returns:
        (n,) True for the runs on the Pareto front.
    """
    n = len(errors)
    if len(walls) != n:
        raise ValueError(f"errors ({n}) and walls ({len(walls)}) differ in length")
    ok = [math.isfinite(e) and math.isfinite(w) for e, w in zip(errors, walls, strict=True)]
    front = []
    for i in range(n):
        if not ok[i]:
            front.append(False)
            continue
        dominated = any(
            ok[j] and errors[j] <= errors[i] and walls[j] <= walls[i]
            and (errors[j] < errors[i] or walls[j] < walls[i])
            for j in range(n) if j != i
        )  # fmt: skip
        front.append(not dominated)
    return front


@dataclasses.dataclass
class Advice:
    """The advisor's answer.

    Attributes:
        metric: the error column. tolerance: as a fraction. relative: the column is a relative
            error (fractions), so the threshold is the tolerance itself; otherwise the threshold
            is (1 + tolerance) x the best run's |value|.
        threshold: the largest |value| accepted. candidates: completed runs with a finite value.
        within: those within the threshold, cheapest first.
        cheapest: the cheapest within (None if none). closest: the smallest |value| (the
            answer when none is within). best: the run of the smallest |value|.
    """

    metric: str
    tolerance: float
    relative: bool
    threshold: float
    candidates: list[dict]
    within: list[dict]
    cheapest: dict | None
    closest: dict | None

    def text(self, axes: Sequence[str]) -> str:
        """Lines for a terminal and sweep.md."""
        pct = f"{self.tolerance * 100:g}%"
        rule = (
            f"|{self.metric}| <= {self.threshold:.4g} (a fraction)"
            if self.relative
            else f"|{self.metric}| <= (1 + {self.tolerance:g}) x best = {self.threshold:.4g}"
        )
        lines = [f"[advise] metric {self.metric}, tolerance {pct}: {rule}"]
        if not self.candidates:
            lines.append(f"[advise] no completed run reports {self.metric}")
            return "\n".join(lines)

        def desc(r):
            sets = ", ".join(f"{a}={format_value(r[a])}" for a in axes)
            return (
                f"{r['run']} ({sets}): |{self.metric}| = {abs(r['errors'][self.metric]):.4g}, "
                f"wall {r['wall_time_s']:.3g} s, {_fmt(r.get('particles'))} particles, "
                f"{_fmt(r.get('steps'))} steps"
            )

        if self.cheapest is not None:
            lines.append(f"[advise] cheapest within {pct}: {desc(self.cheapest)}")
            n_in, n_all = len(self.within), len(self.candidates)
            lines.append(f"[advise] {n_in} of {n_all} completed runs are within {pct}")
            if self.closest is not None and self.closest is not self.cheapest:
                lines.append(f"[advise] most accurate: {desc(self.closest)}")
        else:
            lines.append(
                f"[advise] none of the {len(self.candidates)} completed runs is within {pct}; "
                f"closest: {desc(self.closest)}"
            )
        return "\n".join(lines)


def advise(rows: Sequence[dict], tolerance: float, metric: str | None = None) -> Advice:
    """The cheapest completed settings whose ``metric`` is within ``tolerance``.

    Rule: a column whose name contains ``relative_error`` holds fractions, so a run is within
    when ``|value| <= tolerance``; any other column is judged relative to the best completed run,
    within when ``|value| <= (1 + tolerance) |best|``. Among the runs within, the lowest wall
    time wins (ties: the lower error).

    Args:
        rows: sweep rows (status, errors, wall_time_s). tolerance: a fraction (0.05 for 5%).
        metric: an error column (default: the first error column).

    Raises:
        ParameterError: no error columns, or an unknown metric (listing the columns).
    """
    cols = study_error_columns(rows)
    if not cols:
        raise ParameterError("the sweep's runs report no error columns (names with error/rms)")
    if metric is None:
        metric = cols[0]
    if metric not in cols:
        raise ParameterError(
            f"--metric {metric!r} is not an error column; columns: {', '.join(cols)}"
        )
    cand = [
        r for r in rows
        if r["status"] == "completed" and r["errors"].get(metric) is not None
        and math.isfinite(r["errors"][metric]) and r.get("wall_time_s") is not None
        and math.isfinite(r["wall_time_s"])
    ]  # fmt: skip
    relative = "relative_error" in metric
    if not cand:
        return Advice(metric, tolerance, relative, math.nan, [], [], None, None)
    best = min(cand, key=lambda r: (abs(r["errors"][metric]), r["wall_time_s"]))
    thr = tolerance if relative else (1.0 + tolerance) * abs(best["errors"][metric])
    within = sorted(
        (r for r in cand if abs(r["errors"][metric]) <= thr * (1 + 1e-12)),
        key=lambda r: (r["wall_time_s"], abs(r["errors"][metric])),
    )
    return Advice(metric, tolerance, relative, thr, cand, within, within[0] if within else None,
                  best)  # fmt: skip


# --------------------------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------------------------


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _is_numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _groups(rows, axes, x_ax, limit: int = 8) -> dict[str, list[dict]]:
    others = [a for a in axes if a != x_ax]
    g: dict[str, list[dict]] = {}
    for r in rows:
        key = ", ".join(f"{a}={format_value(r[a])}" for a in others) or "runs"
        g.setdefault(key, []).append(r)
    return g if len(g) <= limit else {"all runs": list(rows)}


def _scale(ax, which: str, vals) -> None:
    v = [x for x in vals if x is not None and math.isfinite(x)]
    if v and min(v) > 0 and max(v) / min(v) > 20:
        (ax.set_xscale if which == "x" else ax.set_yscale)("log")


def _finite(v) -> bool:
    """A measured error: not missing (None) and not NaN (a region the run did not reach)."""
    return v is not None and math.isfinite(v)


def write_plots(out: str | os.PathLike, meta: dict, rows: Sequence[dict]) -> list[pathlib.Path]:
    """Write the sweep's PNGs; returns their paths.

    * ``sweep_<axis>.png``: |error| of each error column (one panel each) against the axis,
      one line per combination of the other axes (completed runs).
    * ``sweep_wall_time_dp.png``: wall time against dp (when dp is an axis; the paper's Fig 12).
    * ``sweep_pareto.png``: |error| against wall time per error column, Pareto front marked.
    * ``sweep_map.png``: with ``meta["map_axes"]``, every run over the two axes: a circle for a
      completed (bounded) run, a cross for one a guard stopped, a square for a crash, coloured
      by the diagnosis quantity.
    """
    from .output import axis_label

    out = pathlib.Path(out)
    axes = list(meta["axes"])
    done = [r for r in rows if r["status"] == "completed"]
    axis_text = parameter_labels(meta["scene"], axes)
    # a column that no completed run measured (e.g. region III of a run shorter than 2 s)
    # gets no panel of its own
    errs = [c for c in study_error_columns(rows) if any(_finite(r["errors"].get(c)) for r in done)]
    written = []
    for a in axes:
        if not errs or not done:
            break
        values = meta["axes"][a]
        numeric = _is_numeric(values)
        fig = _figure(6.5, 1.2 + 2.6 * len(errs))
        panels = fig.subplots(len(errs), 1, squeeze=False)[:, 0]
        for ax, c in zip(panels, errs, strict=True):
            allv = []
            for label, grp in _groups(done, axes, a).items():
                pts = [(r[a], abs(r["errors"][c])) for r in grp if _finite(r["errors"].get(c))]
                if not pts:
                    continue
                if numeric:
                    pts.sort()
                    xs = [p[0] for p in pts]
                else:
                    xs = [values.index(p[0]) for p in pts]
                ys = [p[1] for p in pts]
                allv += ys
                ax.plot(xs, ys, "o-", label=label)
            if not numeric:
                ax.set_xticks(range(len(values)), [format_value(v) for v in values])
            elif values:
                _scale(ax, "x", values)
            _scale(ax, "y", allv)
            ax.set_xlabel(axis_text[a])
            ax.set_ylabel(f"|{c}|")
            ax.grid(True, alpha=0.3)
            if len(ax.get_legend_handles_labels()[0]) > 1:
                ax.legend(fontsize=7)
        fig.suptitle(f"{meta['scene']}: errors against {a}")
        p = out / f"sweep_{a}.png"
        fig.savefig(p, dpi=110)
        written.append(p)
    if "dp" in axes and done:
        fig = _figure(6.5, 4.5)
        ax = fig.subplots()
        for label, grp in _groups(done, axes, "dp").items():
            pts = sorted((r["dp"], r["wall_time_s"]) for r in grp if r["wall_time_s"] is not None)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(axis_label("dp_m"))
        ax.set_ylabel(axis_label("wall_time_s"))
        ax.grid(True, which="both", alpha=0.3)
        if len(ax.get_legend_handles_labels()[0]) > 1:
            ax.legend(fontsize=7)
        ax.set_title(f"{meta['scene']}: wall time against dp (cf. Fig 12)")
        p = out / "sweep_wall_time_dp.png"
        fig.savefig(p, dpi=110)
        written.append(p)
    if errs and done:
        fig = _figure(6.5, 1.2 + 3.0 * len(errs))
        panels = fig.subplots(len(errs), 1, squeeze=False)[:, 0]
        for ax, c in zip(panels, errs, strict=True):
            sel = [r for r in done if _finite(r["errors"].get(c)) and r["wall_time_s"]]
            e = [abs(r["errors"][c]) for r in sel]
            w = [r["wall_time_s"] for r in sel]
            front = pareto_front(e, w)
            ax.plot(w, e, "o", color="0.6", label="runs")
            fr = sorted((wi, ei, r["run"]) for wi, ei, r, f in zip(w, e, sel, front, strict=True)
                        if f)  # fmt: skip
            ax.plot(
                [f[0] for f in fr], [f[1] for f in fr], "o-", color="C3", mfc="none", ms=10,
                drawstyle="steps-post", label="Pareto front (non-dominated)",
            )  # fmt: skip
            for wi, ei, name in fr:
                ax.annotate(name, (wi, ei), fontsize=7, xytext=(4, 4), textcoords="offset points")
            _scale(ax, "x", w)
            _scale(ax, "y", e)
            ax.set_xlabel(axis_label("wall_time_s"))
            ax.set_ylabel(f"|{c}|")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"{meta['scene']}: error against wall time")
        p = out / "sweep_pareto.png"
        fig.savefig(p, dpi=110)
        written.append(p)
    if meta.get("map_axes"):
        written.append(_plot_map(out, meta, rows, axis_text))
    return written


#: colours of stopped runs, one per diagnosis quantity (C2, green, is kept for bounded runs)
_STOP_COLOURS = ("C3", "C1", "C0", "C4", "C5", "C6", "C7", "C8", "C9")


def parameter_labels(scene: str, names: Sequence[str]) -> dict[str, str]:
    """Axis labels for sweep axes: the parameter's name and its unit from the scene's table.

    Example: ``parameter_labels("hydrostatic-tank", ["sound_speed", "eos"])`` gives
    ``{"sound_speed": "sound_speed [m/s]", "eos": "eos"}`` (no unit for a dimensionless or
    categorical parameter, or for a scene that is not installed).
    """
    try:
        units = {p.name: p.unit for p in scenes.get(scene).PARAMS}
    except (ValueError, ImportError):
        units = {}
    return {n: f"{n} [{units[n]}]" if units.get(n, "-") not in ("-", "") else n for n in names}


def _plot_map(
    out: pathlib.Path, meta: dict, rows: Sequence[dict], axis_text: dict[str, str]
) -> pathlib.Path:
    x_ax, *rest = meta["map_axes"]
    y_ax = rest[0] if rest else None
    xs = meta["axes"][x_ax]
    ys = meta["axes"][y_ax] if y_ax else [None]
    fig = _figure(7.0, 5.0)
    ax = fig.subplots()
    kinds: dict[str, int] = {}
    # runs that share (x, y) (other axes) are spread sideways so that each shows
    cell: dict[tuple, list[dict]] = {}
    for r in rows:
        cell.setdefault((r[x_ax], r[y_ax] if y_ax else None), []).append(r)
    seen = set()
    for (x, y), grp in cell.items():
        for k, r in enumerate(grp):
            off = 0.0 if len(grp) == 1 else 0.3 * (k / (len(grp) - 1) - 0.5)
            px = xs.index(x) + off
            py = ys.index(y) if y_ax else 0
            st = r["status"]
            if st == "completed":
                label, marker = "bounded (completed)", "o"
            elif st == "unstable":
                label, marker = f"stopped: {r.get('diagnosis_quantity') or '?'}", "X"
            elif st == "failed":
                label, marker = f"failed: {r.get('diagnosis_quantity') or '?'}", "s"
            else:
                label, marker = st, "."
            if st != "completed" and label not in kinds:
                kinds[label] = len(kinds)
            color = "C2" if st == "completed" else _STOP_COLOURS[kinds[label] % len(_STOP_COLOURS)]
            ax.scatter([px], [py], marker=marker, s=120, color=color,
                       label=None if label in seen else label)  # fmt: skip
            seen.add(label)
    ax.set_xticks(range(len(xs)), [format_value(v) for v in xs])
    ax.set_xlabel(axis_text.get(x_ax, x_ax))
    if y_ax:
        ax.set_yticks(range(len(ys)), [format_value(v) for v in ys])
        ax.set_ylabel(axis_text.get(y_ax, y_ax))
    else:
        ax.set_yticks([])
    ax.margins(0.15)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{meta['scene']}: stability map")
    p = out / "sweep_map.png"
    fig.savefig(p, dpi=110)
    return p
