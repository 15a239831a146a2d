"""Checkpoint and restart of a run: ``checkpoint.h5`` in the run's output folder.

A checkpoint is taken between two steps, never inside one (no step is shortened to reach a
checkpoint time): every ``--checkpoint-interval S`` of simulated time (at the first step
reaching each multiple of S), at a clean stop by Ctrl-C / SIGTERM (always) or at
``stop_at``, and at the end of a run with an interval set. ``fsi run --restart DIR``
rebuilds the scene from the parameters stored here, restores every solver, the loop and the
recorder, truncates ``DIR/history.csv`` to the rows written up to the checkpoint and goes on
in DIR; the result is bit for bit the uninterrupted run's (same number of ranks and Numba
threads). Under MPI rank 0 writes and every rank reads. A fluid divided over the ranks
(:class:`fluid_sph.distributed.DistributedFluid`) stores every rank's particles in rank
order with the rank counts and the cuts, so the same number of ranks resumes bit for bit
and another number (or one process) splits them anew and continues from the same state
(to round-off: the sums' order changes).

Writing is atomic: the file is written as ``checkpoint.h5.tmp``, flushed to disk, then
renamed over ``checkpoint.h5`` (``os.replace``), so a process that dies mid-write leaves the
previous checkpoint readable. The root attribute ``complete`` is written last.

File layout (format version :data:`VERSION`)::

    checkpoint.h5
      attrs   format = "sph-fem-fsi checkpoint", version = 1, complete = True
              scene (name), params (JSON: the scene's parameters, as summary.json's),
              loop ("coupled" | "fluid" | "solid"), time (s), step, t_end (s, of the run
              that wrote it), reason ("interval" | "stop" | "stop_at" | "end"),
              checkpoint_interval (s), mpi_ranks, created (ISO 8601)
      /fluid/      FluidSolver.checkpoint_state(): state.x (N, dim) m, state.v (N, dim) m/s,
                   state.m, state.rho, state.e, state.p, state.c (N,), state.kind (N,) int8,
                   state.pid (N,) int64, state.acc (N, dim), state.drho, state.de (N,),
                   v_pred, ghost_forces, time, step_count, dt_prev, dt0,
                   rate_evaluations, energy (3,), energy0 (3,), ... (fluid scenes)
      /solid/      solid.checkpoint_state(); attrs kind = the solid's class name
                   (ElasticSolid: node_key, u, v, f_surf (n, dim), time, dt_prev, steps,
                   work_ranks; RigidFixed / RigidPrescribed: x, v, forces, time, steps,
                   impulse, history_t, history_force)
      /loop/       coupled: coupling.coupler.LoopState.to_dict() (started, step, lag, dt_c,
                   dt_c_pending, ghost_x, ghost_t, info.*, timings.*, limits.*);
                   fluid / solid only: started, step, dt_min
      /recorder/   history_rows, last_t, last_step (the last history row's t and step),
                   next_hist, next_field, next_checkpoint (s), particle_frames,
                   timings.* (s), wall_time_s, cpu_time_s (all segments so far),
                   checkpoints (written so far), restarts; attrs snapshots (JSON list of
                   the snapshot PNG names), columns (JSON list of the history columns)
      /gauges/g<i>/<name>/<key>   the state dicts of gauge i (``Gauge.state`` as
                   ``state``; else the dicts of plain numbers its sample function closes
                   over, by their variable names)

Every entry is a dataset (0-d for a scalar) of the value's own type: float64 bit for bit,
int64, bool, int8 for the particle kinds. Strings are attributes.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import pathlib
import re
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .params import ParameterError

#: the file in a run's output folder
FILENAME = "checkpoint.h5"
#: what the ``format`` attribute says
FORMAT = "sph-fem-fsi checkpoint"
#: the layout's version; a reader refuses other versions
VERSION = 1
#: the groups every checkpoint has
GROUPS = ("loop", "recorder", "gauges")

_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+\-]*")


class CheckpointError(ParameterError):
    """A restart or checkpoint request that cannot be honoured (bad input, before any work)."""


@dataclass
class Checkpoint:
    """A checkpoint read back (:func:`load`): attributes and every group as plain dicts.

    Attributes:
        path: the file. scene: scene name. params: the scene's parameters.
        loop_kind: "coupled", "fluid" or "solid". time: s. step: steps done.
        t_end: the end time of the run that wrote it, s. reason: why it was written.
        checkpoint_interval: s (0: only at stops). mpi_ranks: ranks of that run.
        fluid, solid, loop, recorder: name -> value (None: the group is absent).
        solid_kind: the solid's class name. gauges: per gauge, name -> state dict.
        recorder_attrs: the recorder group's string attributes (decoded JSON).
    """

    path: pathlib.Path
    scene: str
    params: dict
    loop_kind: str
    time: float
    step: int
    t_end: float
    reason: str
    checkpoint_interval: float
    mpi_ranks: int
    fluid: dict | None
    solid: dict | None
    loop: dict
    recorder: dict
    solid_kind: str | None = None
    gauges: list = field(default_factory=list)
    recorder_attrs: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------- writing


def _put(group, key: str, value: Any) -> None:
    if not isinstance(key, str) or not _NAME.fullmatch(key):
        raise ValueError(f"checkpoint entry name {key!r} (use letters, digits, _ . + -)")
    if isinstance(value, str):
        group.attrs[key] = value
        return
    if isinstance(value, bool | np.bool_):
        data = np.bool_(value)
    elif isinstance(value, int | np.integer):
        data = np.int64(value)
    elif isinstance(value, float | np.floating):
        data = np.float64(value)
    elif isinstance(value, np.ndarray):
        data = np.ascontiguousarray(value)
    else:
        raise ValueError(
            f"checkpoint entry {key!r} is a {type(value).__name__}; expected a numpy array, "
            "a number or a string"
        )
    group.create_dataset(key, data=data)


def _put_dict(group, d: dict) -> None:
    for k, val in d.items():
        if isinstance(val, dict):
            _put_dict(group.create_group(k), val)
        elif val is not None:
            _put(group, k, val)


def write(
    out_dir: pathlib.Path,
    *,
    scene: str,
    params: dict,
    loop_kind: str,
    time_s: float,
    step: int,
    t_end: float,
    reason: str,
    checkpoint_interval: float,
    mpi_ranks: int,
    groups: dict[str, dict],
    solid_kind: str | None,
    gauges: list[dict],
    recorder_attrs: dict,
) -> tuple[int, float]:
    """Write ``out_dir/checkpoint.h5`` atomically (temporary file, fsync, os.replace).

    Args:
        out_dir: the run's output folder. groups: "fluid", "solid", "loop", "recorder" ->
            name -> value. gauges: per gauge, name -> state dict. recorder_attrs: JSON-able
            values stored as JSON string attributes of /recorder. The other arguments are
            the root attributes (see the module docstring).

    Returns:
        (file size in bytes, seconds the write took).
    """
    import h5py

    from .output import to_jsonable

    t0 = time.perf_counter()
    final = pathlib.Path(out_dir) / FILENAME
    tmp = final.with_name(FILENAME + ".tmp")
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["version"] = VERSION
            f.attrs["scene"] = scene
            f.attrs["params"] = json.dumps(to_jsonable(params))
            f.attrs["loop"] = loop_kind
            f.attrs["time"] = float(time_s)
            f.attrs["step"] = int(step)
            f.attrs["t_end"] = float(t_end)
            f.attrs["reason"] = reason
            f.attrs["checkpoint_interval"] = float(checkpoint_interval)
            f.attrs["mpi_ranks"] = int(mpi_ranks)
            f.attrs["created"] = datetime.datetime.now().astimezone().isoformat()
            for name, d in groups.items():
                if d is not None:
                    _put_dict(f.create_group(name), d)
            if solid_kind is not None and "solid" in f:
                f["solid"].attrs["kind"] = solid_kind
            rg = f.require_group("recorder")
            for k, val in recorder_attrs.items():
                rg.attrs[k] = json.dumps(to_jsonable(val))
            gg = f.create_group("gauges")
            for i, states in enumerate(gauges):
                _put_dict(gg.create_group(f"g{i}"), states)
            f.attrs["complete"] = True
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, final)
    except BaseException:
        # the previous checkpoint stays; a half-written temporary file is of no use
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    return final.stat().st_size, time.perf_counter() - t0


# ------------------------------------------------------------------------------- reading


def _plain(value):
    """An HDF5 dataset's value: ndarray, or a Python float/int/bool for a 0-d one."""
    if isinstance(value, np.ndarray) and value.ndim > 0:
        return value
    return np.asarray(value).item()


def _get_dict(group) -> dict:
    import h5py

    out: dict = {}
    for k, item in group.items():
        out[k] = _get_dict(item) if isinstance(item, h5py.Group) else _plain(item[()])
    for k, val in group.attrs.items():
        if k != "kind" and isinstance(val, str):
            out.setdefault(k, val)
    return out


def _s(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def path_in(run_dir) -> pathlib.Path:
    """``run_dir/checkpoint.h5``."""
    return pathlib.Path(run_dir) / FILENAME


def load(run_dir) -> Checkpoint:
    """Read and check the checkpoint of a run folder.

    Raises:
        CheckpointError: the folder does not exist or holds no checkpoint; the file is
            not a complete checkpoint of this format and version (a corrupt or partial
            file).
    """
    import h5py

    d = pathlib.Path(run_dir)
    if not d.is_dir():
        raise CheckpointError(f"restart folder '{d}' does not exist")
    p = d / FILENAME
    if not p.is_file():
        tmp = p.with_name(FILENAME + ".tmp")
        cut = (
            f" ({tmp.name} is there: the one checkpoint write was cut short)"
            if tmp.exists()
            else ""
        )
        raise CheckpointError(
            f"no checkpoint in '{d}': {FILENAME} is missing{cut}; a run writes one every "
            "--checkpoint-interval S of simulated time and when Ctrl-C or SIGTERM stops it"
        )
    bad = f"'{p}' is not a readable checkpoint (a corrupt or partial file"
    try:
        with h5py.File(p, "r") as f:
            a = f.attrs
            if _s(a.get("format", "")) != FORMAT:
                raise CheckpointError(f"{bad}: no '{FORMAT}' format attribute)")
            version = int(a.get("version", -1))
            if version != VERSION:
                raise CheckpointError(
                    f"'{p}' has checkpoint format version {version}; this program reads "
                    f"version {VERSION}"
                )
            if not bool(a.get("complete", False)):
                raise CheckpointError(f"{bad}: it was not completed)")
            missing = [g for g in GROUPS if g not in f]
            if missing:
                raise CheckpointError(f"{bad}: the group(s) {', '.join(missing)} are missing)")
            rg = f["recorder"]
            rec_attrs = {k: json.loads(_s(v)) for k, v in rg.attrs.items()}
            gauges = [_get_dict(f["gauges"][f"g{i}"]) for i in range(len(f["gauges"]))]
            ck = Checkpoint(
                path=p,
                scene=_s(a["scene"]),
                params=json.loads(_s(a["params"])),
                loop_kind=_s(a["loop"]),
                time=float(a["time"]),
                step=int(a["step"]),
                t_end=float(a["t_end"]),
                reason=_s(a["reason"]),
                checkpoint_interval=float(a["checkpoint_interval"]),
                mpi_ranks=int(a["mpi_ranks"]),
                fluid=_get_dict(f["fluid"]) if "fluid" in f else None,
                solid=_get_dict(f["solid"]) if "solid" in f else None,
                solid_kind=_s(f["solid"].attrs.get("kind", "")) if "solid" in f else None,
                loop=_get_dict(f["loop"]),
                recorder={k: v for k, v in _get_dict(rg).items() if k not in rec_attrs},
                gauges=gauges,
                recorder_attrs=rec_attrs,
            )
    except CheckpointError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise CheckpointError(f"{bad}: {type(exc).__name__}: {exc})") from None
    if not math.isfinite(ck.time) or ck.time < 0.0:
        raise CheckpointError(f"{bad}: time = {ck.time!r})")
    return ck


# ------------------------------------------------------------------------------- gauges


def gauge_states(gauges) -> list[dict[str, dict]]:
    """The dicts each gauge keeps its state in, name -> dict (the live objects).

    A gauge's :attr:`fsi.scene.Gauge.state` (name ``state``) when it declares one, else
    nothing: a gauge that keeps state between samples must declare it to survive a restart.
    """
    return [{"state": g.state} if getattr(g, "state", None) is not None else {} for g in gauges]


def snapshot_gauges(states: list[dict[str, dict]]) -> list[dict[str, dict]]:
    """Copies of :func:`gauge_states` for writing (arrays copied)."""
    return [
        {name: {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in d.items()}
         for name, d in gs.items()}
        for gs in states
    ]  # fmt: skip


def restore_gauges(states: list[dict[str, dict]], saved: list[dict], columns: list) -> None:
    """Refill the live gauge dicts in place from a checkpoint's gauge groups.

    Raises:
        CheckpointError: another number of gauges, or a saved dict the gauge does not have.
    """
    if len(saved) != len(states):
        raise CheckpointError(
            f"the checkpoint has {len(saved)} gauges, the scene {len(states)}: the scene was "
            "built differently"
        )
    for i, (live, old) in enumerate(zip(states, saved, strict=True)):
        for name, values in old.items():
            if name not in live:
                raise CheckpointError(
                    f"gauge {i} ({', '.join(columns[i])}) keeps no state dict {name!r} that "
                    "the checkpoint has: the scene's gauges changed"
                )
            live[name].clear()
            live[name].update(values)


# ------------------------------------------------------------------------------- restart


#: the parameters a restart may change: the end time and the guards' thresholds. None of
#: them enters the state's evolution (a guard only decides when to stop), so a restart that
#: changes them continues the same trajectory, bit for bit, as a run that had them from the
#: start; a run stopped by a guard can so be continued past it from its last checkpoint.
RESTART_PARAMS = ("t_end", "density_min", "density_max", "energy_growth")


def check_restart(ck: Checkpoint, scene: str | None, overrides: dict, t_end=None) -> None:
    """Refuse a restart request that does not fit its checkpoint, before any work.

    Args:
        ck: the checkpoint. scene: the scene name asked for, or None.
        overrides: the parameters asked for (only those of :data:`RESTART_PARAMS`).
        t_end: the end time asked for (s, validated), or None for the checkpoint's.

    Raises:
        CheckpointError: another scene; an override outside RESTART_PARAMS; t_end not
            after the checkpoint's time.
    """
    if scene is not None and scene != ck.scene:
        raise CheckpointError(
            f"the checkpoint in '{ck.path.parent}' is of scene {ck.scene!r}, not {scene!r}"
        )
    other = sorted(k for k in overrides if k not in RESTART_PARAMS)
    if other:
        raise CheckpointError(
            "a restart continues the checkpoint's run with its own parameters; only "
            f"{', '.join(RESTART_PARAMS)} may be changed, got {', '.join(repr(k) for k in other)}"
        )
    end = ck.t_end if t_end is None else float(t_end)
    if not end > ck.time:
        raise CheckpointError(
            f"parameter 't_end' = {end!r} s is not after the checkpoint's time {ck.time!r} s "
            f"(step {ck.step}): allowed t_end > {ck.time:.6g} s"
        )
