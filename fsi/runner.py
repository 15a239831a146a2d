"""Run a scene: the time loop for its parts, observers that write the outputs.

Under ``mpiexec -n N`` the fluid is divided over the ranks (:func:`_distribute`,
:mod:`fluid_sph.distributed`; a fluid that is not a FluidSolver stays whole on every rank).
Gauges see every rank's particles (gathered field by field); rank 0 writes.

Outputs of a run in ``out_dir`` (rank 0 writes):

* ``summary.json``: scene, every parameter, particle counts, steps, wall time, particle
  updates per second, status (and the guard's diagnosis if one stopped the run), key results.
* ``history.csv``: the scene's gauges, one row per sample, flushed as written.
* ``particles.xdmf`` + ``particles.h5``: fluid particles every ``field_interval``.
* ``solid.xdmf``: solid fields, when the solid can write them.
* ``history.png``: the main history against its references.
* ``run.log``: what happened, with timestamps.
* ``checkpoint.h5``: the whole state at the last checkpoint (``checkpoint_interval`` s of
  simulated time, a clean stop by Ctrl-C / SIGTERM, ``stop_at``); ``run(..., restart=)``
  continues from it bit for bit (:mod:`fsi.checkpoint`).

Cold-start marker (off by default): with ``FSI_FIRST_STEP_MARK=1`` in the environment the run
prints ``[fsi-mark] NAME EPOCH_S`` lines to stderr (``time.time()``): ``scene-imported`` (``fsi
run``, the scene's module imported), ``run-start`` (the scene built, :func:`run` entered) and
``first-step`` (the first time step done). ``benchmarks/bench_cold.py`` reads them.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
import pathlib
import platform
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from . import checkpoint as ckpt
from . import output
from .scene import Probe, Scene

#: FSI_FIRST_STEP_MARK set (not "" or "0"): print the cold-start markers (see the docstring)
MARKS = os.environ.get("FSI_FIRST_STEP_MARK", "") not in ("", "0")


def mark(name: str) -> None:
    """Print the marker ``[fsi-mark] NAME EPOCH_S`` to stderr when FSI_FIRST_STEP_MARK is set."""
    if MARKS:
        print(f"[fsi-mark] {name} {time.time():.6f}", file=sys.stderr, flush=True)


#: environment variables by which launchers (mpich's hydra, Open MPI, Slurm's PMI) give the
#: number of processes: launched with more than one, the run imports mpi4py even when its
#: scene needs no MPI otherwise (a fluid-only scene), so that the ranks divide the fluid and
#: only rank 0 writes
_LAUNCHER_SIZE = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS")


def _launched_in_parallel() -> bool:
    for name in _LAUNCHER_SIZE:
        try:
            if int(os.environ.get(name, "1")) > 1:
                return True
        except ValueError:
            continue
    return False


def _world():
    """mpi4py's COMM_WORLD when MPI is in use (imported, or launched by mpiexec), else None."""
    if "mpi4py" in sys.modules or _launched_in_parallel():
        from mpi4py import MPI

        return MPI.COMM_WORLD
    return None


def _rank() -> int:
    w = _world()
    return 0 if w is None else w.rank


def _size() -> int:
    w = _world()
    return 1 if w is None else w.size


def _distribute(scene: Scene) -> str:
    """Divide the scene's fluid over the MPI ranks (more than one): scene.fluid becomes a
    :class:`fluid_sph.distributed.DistributedFluid`. Returns what was done, for the summary:
    'serial', 'distributed', or why the fluid stays whole on every rank (replicated)."""
    from fluid_sph.solver import FluidSolver

    if _size() < 2 or scene.fluid is None:
        return "serial"
    if not isinstance(scene.fluid, FluidSolver):
        return "replicated: the fluid is not a fluid_sph FluidSolver"
    from fluid_sph.distributed import DistributedFluid

    # the balance's settings are scene parameters (common.fluid_params), so that a restart
    # takes the checkpoint's and continues bit for bit; a scene without them, the defaults
    balance = {k: scene.params[k] for k in ("rebalance_threshold", "rebalance_interval")
               if k in scene.params}  # fmt: skip
    scene.fluid = DistributedFluid(scene.fluid, _world(), **balance)
    return "distributed"


#: set by :func:`request_stop` (a signal handler); the recorder stops the run at the next step
_STOP = {"requested": False}


def request_stop(signum=None, frame=None) -> None:
    """Signal handler (SIGTERM, SIGINT): stop the run after the current step, keeping it.

    Raising from the handler itself could land inside a compiled (Numba) kernel, which turns
    the KeyboardInterrupt into a SystemError; so the first signal only sets a flag that the
    recorder checks between steps (it then writes the step's history row and a checkpoint,
    and stops). A second one interrupts at once.
    """
    if _STOP["requested"]:
        raise KeyboardInterrupt
    _STOP["requested"] = True


def _stop_requested(size: int) -> bool:
    """The stop flag, agreed by every rank (a signal may reach one rank a step early).
    size: the number of ranks, found once per run by the caller (``_size()`` every step cost
    more than the rest of a small scene's step's bookkeeping)."""
    flag = _STOP["requested"]
    if size > 1:
        from mpi4py import MPI

        flag = bool(MPI.COMM_WORLD.allreduce(int(flag), op=MPI.MAX))
    return flag


class _Paused(Exception):
    """The run reached ``stop_at``: a checkpoint is written, the run stops there."""


@dataclass
class SoloLoop:
    """The state of the fluid-only and solid-only loops between two steps (the coupled
    loop's is :class:`coupling.coupler.LoopState`).

    Attributes:
        started: the initial sample (step 0) is done. step: steps done (the solid loop's;
            the fluid counts its own). dt_min: the smallest step so far, s.
    """

    started: bool = False
    step: int = 0
    dt_min: float = math.inf

    def to_dict(self) -> dict:
        return {"started": int(self.started), "step": int(self.step), "dt_min": self.dt_min}

    @classmethod
    def from_dict(cls, d: dict) -> SoloLoop:
        return cls(bool(d["started"]), int(d["step"]), float(d["dt_min"]))


@dataclass
class RunResult:
    """What a run returns: its summary (as written to summary.json) and history columns."""

    summary: dict
    history: dict = field(default_factory=dict)
    out_dir: pathlib.Path | None = None

    @property
    def ok(self) -> bool:
        return self.summary.get("status") == "completed"

    @property
    def results(self) -> dict:
        return self.summary.get("results", {})


class _Recorder:
    """Observer: samples gauges, writes history/fields/progress and checkpoints. No physics.

    Args:
        scene, out_dir, progress: as :func:`run`.
        resume: a restart's :class:`fsi.checkpoint.Checkpoint` (its history rows already
            kept by :func:`_restore`, passed as ``rows``): the files are continued, the
            schedules (history, fields, snapshots, checkpoints) go on where they were.
        rows: the history rows up to the checkpoint (restart).
        checkpoint_interval: s of simulated time between checkpoints (0: only at stops).
        stop_at: stop with a checkpoint after the first step reaching this time, s.
        checkpoints: whether this run can write checkpoints (an output folder, solvers with
            the checkpoint verbs).
    """

    def __init__(
        self,
        scene: Scene,
        out_dir: pathlib.Path | None,
        progress: bool | None,
        *,
        resume: ckpt.Checkpoint | None = None,
        rows: list[list[float]] | None = None,
        checkpoint_interval: float = 0.0,
        stop_at: float | None = None,
        checkpoints: bool = False,
    ):
        self.scene = scene
        self.root = _rank() == 0 and out_dir is not None
        self.ranks = _size()
        self.out_dir = out_dir
        self.columns = ["t", "step"] + [c for g in scene.gauges for c in g.columns]
        self.rows: list[list[float]] = []
        self.next_hist = 0.0
        self.next_field = 0.0
        self.hist = None
        self.particles = None
        self.log = None
        rec = resume.recorder if resume is not None else {}
        if resume is not None:
            self.rows = [list(r) for r in rows]
            self.next_hist = float(rec["next_hist"])
            self.next_field = float(rec["next_field"])
        if self.root:
            out_dir.mkdir(parents=True, exist_ok=True)
            self.hist = output.HistoryWriter(
                out_dir / "history.csv", self.columns, append=resume is not None
            )
            self.log = output.RunLog(out_dir / "run.log")
            if scene.fluid is not None:
                keep = int(rec["particle_frames"]) if resume is not None else None
                self.particles = output.ParticleWriter(
                    out_dir, "particles", scene.fluid.cfg.dim, keep_frames=keep
                )
        so = scene.solid
        if out_dir is not None and so is not None and hasattr(so, "set_output"):
            path = out_dir / "solid.xdmf"
            if resume is not None and "append" in inspect.signature(so.set_output).parameters:
                so.set_output(path, append=True)  # collective: every rank calls it
            else:
                so.set_output(path)
        # every rank follows the snapshot times: an elastic solid's surface stress is collective
        self.snap_times = sorted(scene.snapshot_times) if out_dir is not None else []
        self.snap_paths: list[str] = []
        self.timings = {"gauges": 0.0, "fields": 0.0, "snapshots": 0.0}
        # checkpoints: the schedule, the loop whose state they hold (set by the loop's
        # driver) and what was written
        self.checkpoints = checkpoints
        self.checkpoint_interval = float(checkpoint_interval)
        self.next_checkpoint = self._next_multiple(0.0)
        self.stop_at = stop_at
        self.loop = None
        self.loop_kind = None
        self.gauge_states = ckpt.gauge_states(scene.gauges)
        self.checkpoint_info: dict = {"written": 0, "write_time_total_s": 0.0}
        self._last_checkpoint: tuple | None = None
        self.wall_before = 0.0  # wall and CPU time of the segments before a restart
        self.cpu_before = 0.0
        self.restarts = 0
        self.t_start = time.perf_counter()
        self.cpu_start = time.process_time()
        if resume is not None:
            t_ck = resume.time
            self.snap_times = [t for t in self.snap_times if t > t_ck + 1e-12]
            self.snap_paths = [str(out_dir / n) for n in resume.recorder_attrs.get("snapshots", [])]
            for k in self.timings:
                self.timings[k] = float(rec.get(f"timings.{k}", 0.0))
            self.next_checkpoint = self._next_multiple(t_ck)
            self.checkpoint_info["written"] = int(rec.get("checkpoints", 0))
            self.wall_before = float(rec.get("wall_time_s", 0.0))
            self.cpu_before = float(rec.get("cpu_time_s", 0.0))
            self.restarts = int(rec.get("restarts", 0)) + 1
        self.mark_first_step = MARKS
        self.progress = output.Progress(
            scene.t_end, enabled=(progress if _rank() == 0 else False), desc=scene.name
        )

    def _next_multiple(self, t: float) -> float:
        """The first multiple of the checkpoint interval after t, s (inf: no interval)."""
        dt = self.checkpoint_interval
        if dt <= 0.0:
            return math.inf
        return dt * (math.floor(t / dt + 1e-9) + 1)

    @property
    def fluid_view(self):
        """The fluid as gauges and writers see it: a divided fluid's every rank's particles
        (gathered field by field, collective) through :class:`fluid_sph.distributed.GlobalView`."""
        fl = self.scene.fluid
        if fl is None or not hasattr(fl, "gather_to_root"):  # not divided over ranks
            return fl
        if getattr(self, "_view", None) is None or self._view._fluid is not fl:
            from fluid_sph.distributed import GlobalView

            self._view = GlobalView(fl)
        return self._view

    def sample(self, probe: Probe, force: bool = False) -> None:
        if probe.fluid is not None and probe.fluid is self.scene.fluid:
            view = self.fluid_view
            if view is not probe.fluid:  # a divided fluid: the gauges see every rank's
                probe = dataclasses.replace(probe, fluid=view)
        if self.mark_first_step and probe.step > 0:
            self.mark_first_step = False
            mark("first-step")
        sc = self.scene
        t0 = time.perf_counter()
        if force or probe.t >= self.next_hist - 1e-12:
            row = [probe.t, probe.step]
            for g in sc.gauges:
                vals = list(g.sample(probe))
                if len(vals) != len(g.columns):
                    raise RuntimeError(f"gauge {g.columns} returned {len(vals)} values")
                row += [float(v) for v in vals]
            self.rows.append(row)
            if self.hist is not None:
                self.hist.write(row)
            self.next_hist = probe.t + sc.history_interval
        t1 = time.perf_counter()
        if force or (sc.field_interval > 0 and probe.t >= self.next_field - 1e-12):
            self.write_fields(probe)
            self.next_field = probe.t + sc.field_interval
        t2 = time.perf_counter()
        while self.snap_times and probe.t >= self.snap_times[0] - 1e-12:
            self.snap_times.pop(0)
            self.snapshot(probe)
        t3 = time.perf_counter()
        self.timings["gauges"] += t1 - t0
        self.timings["fields"] += t2 - t1
        self.timings["snapshots"] += t3 - t2
        self.progress.update(probe.t, probe.step)
        # between steps, with this step's row written: a checkpoint, a stop
        stop = _stop_requested(self.ranks)
        pause = self.stop_at is not None and probe.t >= self.stop_at - 1e-12
        due = probe.step > 0 and probe.t >= self.next_checkpoint - 1e-12
        if due or stop or pause:
            reason = "stop" if stop else "stop_at" if pause else "interval"
            self.write_checkpoint(probe.t, probe.step, reason)
        if stop:
            raise KeyboardInterrupt  # everything so far is consistent and kept
        if pause:
            raise _Paused

    def write_checkpoint(self, t: float, step: int, reason: str) -> None:
        """The whole state at this step boundary into checkpoint.h5 (collective; rank 0
        writes). Does nothing when this run cannot write checkpoints."""
        if not self.checkpoints:
            return
        if self._last_checkpoint == (step, t):  # already written at this step (the end)
            return
        self._last_checkpoint = (step, t)  # on every rank: the solid's state is collective
        sc = self.scene
        if t >= self.next_checkpoint - 1e-12:
            self.next_checkpoint = self._next_multiple(t)
        self.checkpoint_info["written"] += 1
        groups = {
            "fluid": sc.fluid.checkpoint_state() if sc.fluid is not None else None,
            "solid": sc.solid.checkpoint_state() if sc.solid is not None else None,
            "loop": self.loop.to_dict(),
            "recorder": self.state(),
        }
        gauges = ckpt.snapshot_gauges(self.gauge_states)
        if not self.root:
            self._checkpoint_barrier()
            return
        try:
            size, secs = ckpt.write(
                self.out_dir, scene=sc.name, params=sc.params, loop_kind=self.loop_kind,
                time_s=t, step=step, t_end=sc.t_end, reason=reason,
                checkpoint_interval=self.checkpoint_interval, mpi_ranks=_size(),
                groups=groups, solid_kind=type(sc.solid).__name__ if sc.solid else None,
                gauges=gauges,
                recorder_attrs={
                    "snapshots": [pathlib.Path(q).name for q in self.snap_paths],
                    "columns": self.columns,
                },
            )  # fmt: skip
        except Exception as exc:  # a failed checkpoint must not stop the run
            self._checkpoint_barrier()
            self.checkpoint_info["written"] -= 1
            self.checkpoint_info["error"] = f"t = {t:.6g} s: {exc}"
            if self.log:
                self.log.error(f"checkpoint at t = {t:.6g} s failed: {exc}")
            return
        self._checkpoint_barrier()
        info = self.checkpoint_info
        info.update(last_t_s=t, last_step=step, last_reason=reason, size_bytes=size,
                    write_time_s=secs)  # fmt: skip
        info["write_time_total_s"] += secs
        if self.log:
            self.log.info(
                f"checkpoint at t = {t:.6g} s, step {step} ({reason}): {size / 1e6:.3g} MB "
                f"in {secs:.3g} s"
            )

    @staticmethod
    def _checkpoint_barrier() -> None:
        """Under MPI the other ranks wait for rank 0's write: the file is complete when
        any rank goes on (and may read it)."""
        if _size() > 1:
            from mpi4py import MPI

            MPI.COMM_WORLD.Barrier()

    def state(self) -> dict:
        """The recorder's position for a checkpoint (see :mod:`fsi.checkpoint`)."""
        last = self.rows[-1] if self.rows else [math.nan, -1]
        d = {
            "history_rows": len(self.rows),
            "last_t": float(last[0]),
            "last_step": int(last[1]),
            "next_hist": float(self.next_hist),
            "next_field": float(self.next_field),
            "next_checkpoint": float(self.next_checkpoint),
            "particle_frames": self.particles.n_frames if self.particles is not None else 0,
            "wall_time_s": self.wall_before + time.perf_counter() - self.t_start,
            "cpu_time_s": self.cpu_before + time.process_time() - self.cpu_start,
            "checkpoints": int(self.checkpoint_info["written"]),
            "restarts": int(self.restarts),
        }
        for k, val in self.timings.items():
            d[f"timings.{k}"] = float(val)
        return d

    def snapshot(self, probe: Probe) -> None:
        """A PNG of the particles (speed) with the structure drawn in, at probe.t."""
        fl = self.fluid_view
        if fl is None or self.out_dir is None:
            return
        from . import snapshots

        s = fl.state
        sx, sv, skind = s.x, s.v, s.kind  # a divided fluid gathers these on every rank
        surface = None
        stress = None
        so = self.scene.solid
        if so is not None:
            try:
                xs, _ = so.surface_state()
                surface = (np.asarray(xs), np.asarray(so.surface().segments))
            except Exception:  # a user's solid without a drawable surface
                surface = None
            if surface is not None and hasattr(so, "surface_von_mises"):
                stress = np.asarray(so.surface_von_mises())  # collective
        if not self.root:
            return
        speed = np.sqrt(np.einsum("ij,ij->i", sv, sv))
        path = self.out_dir / f"snapshot_{probe.t:07.3f}s.png"
        try:
            snapshots.write_snapshot(
                path, sx, speed, dim=fl.cfg.dim, kind=skind, quantity="speed", unit="m/s",
                t=probe.t, surface=surface, surface_values=stress, title=self.scene.name,
                spacing=fl.cfg.dp,
                **self.scene.snapshot_view,
            )  # fmt: skip
            self.snap_paths.append(str(path))
        except Exception as exc:  # a picture must never stop a run
            if self.log:
                self.log.error(f"snapshot at t = {probe.t:.4g} s failed: {exc}")

    def write_fields(self, probe: Probe) -> None:
        fl = self.scene.fluid
        divided = fl is not None and hasattr(fl, "gather_to_root")
        if fl is not None and (self.particles is not None or divided):
            if divided:  # gathered to rank 0 (this h5py has no MPI-IO driver), collective
                g = fl.gather_to_root(("x", "v", "p", "rho", "kind", "pid"))
                x, v, p, rho, kind, pid = (None,) * 6 if g is None else (
                    g["x"], g["v"], g["p"], g["rho"], g["kind"], g["pid"])  # fmt: skip
            else:
                s = fl.state
                x, v, p, rho, kind, pid = s.x, s.v, s.p, s.rho, s.kind, s.pid
            if self.particles is not None:
                self.particles.write(
                    probe.t,
                    x,
                    {
                        "velocity": v,
                        "pressure": p,
                        "density": rho,
                        "kind": kind.astype(np.int32),
                        "id": pid,
                    },
                )
        so = self.scene.solid
        if so is not None and hasattr(so, "write_fields"):
            so.write_fields(probe.t)

    def history(self) -> dict:
        arr = np.array(self.rows, dtype=float).reshape(-1, len(self.columns))
        return {c: arr[:, i] for i, c in enumerate(self.columns)}

    def close(self):
        self.progress.close()
        for w in (self.hist, self.particles):
            if w is not None:
                w.close()
        so = self.scene.solid
        if so is not None and hasattr(so, "close"):
            so.close()


def _fluid_only(scene: Scene, rec: _Recorder, loop: SoloLoop | None):
    fluid = scene.fluid
    loop = SoloLoop() if loop is None else loop  # the fluid keeps its own clock and count
    rec.loop = loop
    if not loop.started:
        loop.started = True
        rec.sample(Probe(fluid.time, 0, fluid=fluid), force=True)
    while fluid.time < scene.t_end - 1e-12:
        fluid.step()
        loop.step = fluid.step_count
        rec.sample(Probe(fluid.time, fluid.step_count, fluid=fluid))
    return {"steps": fluid.step_count}


def _solid_only(scene: Scene, rec: _Recorder, loop: SoloLoop | None):
    solid = scene.solid
    loop = SoloLoop() if loop is None else loop
    rec.loop = loop
    if not loop.started:
        loop.started = True
        rec.sample(Probe(solid.time, 0, solid=solid), force=True)
    while solid.time < scene.t_end - 1e-12:
        dt = scene.dt_scale * solid.stable_dt()
        if scene.external_forces is not None:
            solid.apply_surface_forces(scene.external_forces(solid.time))
        solid.advance(dt)
        loop.dt_min = min(loop.dt_min, dt)
        loop.step += 1
        rec.sample(Probe(solid.time, loop.step, solid=solid))
    return {"steps": loop.step, "dt_min_s": loop.dt_min if loop.step else math.nan}


def _coupled(scene: Scene, rec: _Recorder, loop):
    from coupling.coupler import LoopState, run_staggered

    loop = LoopState() if loop is None else loop
    rec.loop = loop
    return run_staggered(
        scene.fluid,
        scene.solid,
        scene.coupling,
        t_end=scene.t_end,
        dt_scale=scene.dt_scale,
        observer=lambda p: rec.sample(p, force=p.step == 0),
        loop=loop,
    )


def _loop_kind(scene: Scene) -> str:
    if scene.fluid is not None and scene.solid is not None:
        return "coupled"
    if scene.fluid is not None:
        return "fluid"
    if scene.solid is not None:
        return "solid"
    raise ValueError(f"scene {scene.name} has neither a fluid nor a solid")


def _missing_verbs(scene: Scene) -> list[str]:
    """'the solid MyColumn has no checkpoint_state()' for each solver lacking a verb."""
    from coupling.protocols import missing_checkpoint_verbs

    out = []
    for what, obj in (("fluid", scene.fluid), ("solid", scene.solid)):
        if obj is not None:
            out += [f"the {what} {type(obj).__name__} has no {m}()"
                    for m in missing_checkpoint_verbs(obj)]  # fmt: skip
    return out


def _check_checkpointing(scene, out_dir, interval, stop_at, restart) -> float:
    """The checkpoint interval as a float; CheckpointError for a request that cannot be met."""
    try:
        dt = float(interval)
    except (TypeError, ValueError):
        dt = math.nan
    if not (math.isfinite(dt) and dt >= 0.0) or isinstance(interval, bool):
        raise ckpt.CheckpointError(
            f"checkpoint_interval = {interval!r} is outside the allowed range [0, inf) s "
            "(simulated time between checkpoints; 0 = only at a stop)"
        )
    if stop_at is not None:
        try:
            ok = math.isfinite(float(stop_at)) and float(stop_at) > 0.0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ckpt.CheckpointError(
                f"stop_at = {stop_at!r} is outside the allowed range (0, inf) s"
            )
    asked = [n for n, on in (("checkpoint_interval", dt > 0), ("stop_at", stop_at is not None),
                             ("restart", restart is not None)) if on]  # fmt: skip
    if asked and out_dir is None:
        raise ckpt.CheckpointError(f"{', '.join(asked)} needs an output folder (out)")
    missing = _missing_verbs(scene)
    if asked and missing:
        raise ckpt.CheckpointError(
            f"{', '.join(asked)} cannot be honoured: {'; '.join(missing)} (the optional verbs "
            "checkpoint_state() and restore_state() of coupling.protocols.Checkpointable)"
        )
    return dt


def _restore(scene: Scene, ck: ckpt.Checkpoint, out_dir: pathlib.Path, kind: str):
    """Put the scene's solvers and gauges in the checkpoint's state and keep the history up
    to it; returns (the loop state, the kept history rows). Raises CheckpointError when the
    checkpoint does not fit the scene (nothing is written then)."""
    from coupling.coupler import LoopState

    bad = f"the checkpoint {ck.path} does not fit the scene {scene.name!r} built from it"
    if ck.scene != scene.name:
        raise ckpt.CheckpointError(f"the checkpoint {ck.path} is of scene {ck.scene!r}")
    if ck.loop_kind != kind:
        raise ckpt.CheckpointError(f"{bad}: it holds a {ck.loop_kind} run, the scene a {kind}")
    if not scene.t_end > ck.time:
        raise ckpt.CheckpointError(
            f"parameter 't_end' = {scene.t_end!r} s is not after the checkpoint's time "
            f"{ck.time!r} s: allowed t_end > {ck.time:.6g} s"
        )
    columns = ["t", "step"] + [c for g in scene.gauges for c in g.columns]
    if ck.recorder_attrs.get("columns", columns) != columns:
        raise ckpt.CheckpointError(f"{bad}: its history has other columns")
    so = scene.solid
    if so is not None and ck.solid_kind and type(so).__name__ != ck.solid_kind:
        raise ckpt.CheckpointError(
            f"{bad}: its solid is a {ck.solid_kind}, the scene's a {type(so).__name__}"
        )
    try:
        if scene.fluid is not None:
            scene.fluid.restore_state(ck.fluid)
        if so is not None:
            so.restore_state(ck.solid)
        loop = LoopState.from_dict(ck.loop) if kind == "coupled" else SoloLoop.from_dict(ck.loop)
    except (ValueError, KeyError, TypeError) as exc:
        raise ckpt.CheckpointError(f"{bad}: {exc}") from None
    ckpt.restore_gauges(ckpt.gauge_states(scene.gauges), ck.gauges,
                        [g.columns for g in scene.gauges])  # fmt: skip
    # history.csv: rank 0 keeps the rows up to the checkpoint, every rank gets them
    rows, err = None, None
    if _rank() == 0:
        rec = ck.recorder
        try:
            rows = output.truncate_history(
                out_dir / "history.csv", int(rec["history_rows"]), columns,
                expect_last=(rec["last_t"], rec["last_step"]),
            )  # fmt: skip
        except (OSError, ValueError) as exc:
            err = f"{out_dir / 'history.csv'} does not match the checkpoint: {exc}"
    if _size() > 1:
        from mpi4py import MPI

        rows, err = MPI.COMM_WORLD.bcast((rows, err), root=0)
    if err is not None:
        raise ckpt.CheckpointError(err)
    return loop, rows


def run(
    scene: Scene,
    out_dir=None,
    progress: bool | None = None,
    *,
    checkpoint_interval: float | None = None,
    stop_at: float | None = None,
    restart: ckpt.Checkpoint | None = None,
) -> RunResult:
    """Run a built scene to its end time (or until a guard stops it).

    Args:
        scene: a built Scene. out_dir: output directory (None: write nothing).
        progress: progress bar/lines (None: a bar on a terminal, lines otherwise).
        checkpoint_interval: simulated time between checkpoints in ``out_dir/checkpoint.h5``,
            s (at the first step reaching each multiple, and at the end); 0: none, except
            at a clean stop by Ctrl-C / SIGTERM, which always writes one when the solvers
            have the checkpoint verbs; None: 0, or the checkpoint's on a restart.
        stop_at: stop after the first step at or past this time, s, with a checkpoint
            (``status == "stopped"``), to be continued by a restart; None: run to t_end.
        restart: a checkpoint (:func:`fsi.checkpoint.load`) of this scene's run in
            ``out_dir``, the scene built from its parameters: restore it, keep
            history.csv's rows up to it and go on to the scene's t_end.

    Returns:
        RunResult. A guard's stop is not raised: ``summary["status"] == "unstable"`` and
        ``summary["diagnosis"]`` says what happened; everything written so far stays.

    Raises:
        fsi.checkpoint.CheckpointError: a checkpoint request that cannot be met (no output
            folder, a solver without the checkpoint verbs, a checkpoint that does not fit),
            before any work.
    """
    mark("run-start")
    out_dir = None if out_dir is None else pathlib.Path(out_dir)
    kind = _loop_kind(scene)
    fluid_over_ranks = _distribute(scene)
    if checkpoint_interval is None:
        checkpoint_interval = restart.checkpoint_interval if restart is not None else 0.0
    interval = _check_checkpointing(scene, out_dir, checkpoint_interval, stop_at, restart)
    loop, rows = (None, None)
    if restart is not None:
        loop, rows = _restore(scene, restart, out_dir, kind)
    _STOP["requested"] = False
    rec = _Recorder(
        scene, out_dir, progress, resume=restart, rows=rows, checkpoint_interval=interval,
        stop_at=stop_at, checkpoints=out_dir is not None and not _missing_verbs(scene),
    )  # fmt: skip
    rec.loop_kind = kind
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    status = "completed"
    diagnosis = None
    loop_info: dict = {}
    changed = _restart_changes(scene, restart) if restart is not None else {}
    if rec.log:
        if restart is not None:
            rec.log.info(
                f"scene {scene.name} restarted from {restart.path} at t = {restart.time:.6g} s, "
                f"step {restart.step}, to t_end = {scene.t_end:g} s"
                + "".join(f"; {k} {c['checkpoint']} -> {c['now']}" for k, c in changed.items())
            )
        else:
            rec.log.info(f"scene {scene.name} started; parameters {scene.params}")
    try:
        if kind == "coupled":
            loop_info = _coupled(scene, rec, loop)
        elif kind == "fluid":
            loop_info = _fluid_only(scene, rec, loop)
        else:
            loop_info = _solid_only(scene, rec, loop)
        if interval > 0:  # the end: a checkpoint to extend the run from
            t_end_reached = scene.fluid.time if scene.fluid is not None else scene.solid.time
            rec.write_checkpoint(t_end_reached, rec.loop.step, "end")
    except KeyboardInterrupt:
        # Ctrl-C or SIGTERM: keep everything computed so far, and say so
        status = "interrupted"
        diagnosis = {"message": "interrupted (Ctrl-C / SIGTERM) before t_end" + _resume_hint(rec)}
        if rec.log:
            rec.log.error("interrupted before t_end")
        print("[fsi] interrupted: writing the summary of what was computed", file=sys.stderr)
    except _Paused:
        status = "stopped"
        diagnosis = {"message": f"stopped at stop_at = {stop_at:g} s" + _resume_hint(rec)}
        if rec.log:
            rec.log.info(diagnosis["message"])
    except Exception as exc:
        from fluid_sph.solver import SimulationUnstable

        if not isinstance(exc, SimulationUnstable) and not hasattr(exc, "diagnosis"):
            rec.close()
            raise
        status = "unstable"
        diagnosis = {k: _plain(v) for k, v in vars(exc).items() if not k.startswith("_")}
        diagnosis["message"] = str(exc) + _guard_hint(rec, getattr(exc, "guard", None))
        if rec.log:
            rec.log.error(str(exc))
        print(f"[fsi] {exc}", file=sys.stderr)
    wall_this = time.perf_counter() - t0
    wall = rec.wall_before + wall_this  # all the segments of a restarted run
    cpu = rec.cpu_before + time.process_time() - cpu0
    # last frame (also the state at which a guard stopped the run)
    t_last = scene.fluid.time if scene.fluid is not None else scene.solid.time
    try:
        rec.write_fields(Probe(t_last, -1, fluid=scene.fluid, solid=scene.solid))
    except Exception as exc:  # the diagnosis matters more than a last frame
        if rec.log:
            rec.log.error(f"could not write the last frame: {exc}")
    history = rec.history()
    rec.close()
    summary = _summary(scene, history, wall, status, diagnosis, loop_info)
    summary["parameters"]["checkpoint_interval"] = interval
    summary["fluid_over_ranks"] = fluid_over_ranks
    if fluid_over_ranks == "distributed":
        summary["distributed"] = scene.fluid.summary()  # collective
    if rec.checkpoint_info["written"] or interval > 0:
        summary["checkpoint"] = {"file": ckpt.FILENAME, "interval_s": interval,
                                 **rec.checkpoint_info}  # fmt: skip
    if restart is not None:
        summary["restarted"] = {
            "from_t_s": restart.time,
            "from_step": restart.step,
            "restarts": rec.restarts,
            "wall_time_this_run_s": wall_this,
            "changed_parameters": changed,
        }
    summary["output_timings_s"] = dict(rec.timings)
    summary["wall_time_shares"] = _shares(summary, wall)
    # CPUs kept busy over the time loop: process CPU time (all threads) over wall time;
    # with T Numba threads on T free cores the goal is close to T
    summary["cpu_time_s"] = cpu
    summary["cpus_busy"] = cpu / wall if wall > 0 else 0.0
    if scene.fluid is not None:
        summary["numba_threads"] = int(scene.fluid._threads)
    if rec.snap_paths:
        summary["snapshots"] = [pathlib.Path(p).name for p in rec.snap_paths]
    if rec.root and scene.plots is not None and len(history.get("t", [])) > 3:
        try:
            figs = scene.plots(history, summary.get("results", {}), out_dir)
            summary["figures"] = [pathlib.Path(p).name for p in figs]
        except Exception as exc:  # figures must not lose the summary
            summary["figures_error"] = str(exc)
    if rec.root:
        output.write_summary(out_dir / "summary.json", summary)
        if scene.plot_columns and len(history.get("t", [])) > 1:
            output.plot_history(
                history, scene.plot_columns, scene.references, out_dir / "history.png",
                title=f"{scene.name} ({status})",
            )  # fmt: skip
        if rec.log:
            rec.log.info(f"finished: {status}, wall time {wall:.1f} s")
            rec.log.close()
    return RunResult(summary=summary, history=history, out_dir=out_dir)


def _resume_hint(rec: _Recorder) -> str:
    """'; checkpoint at t = ... s: continue with ...' when the stop wrote one."""
    info = rec.checkpoint_info
    if "last_t_s" not in info:  # none written (rank 0 knows; the others do not write)
        return ""
    where = f"t = {info['last_t_s']:.6g} s, step {info['last_step']}"
    return f"; checkpoint at {where}: continue with `fsi run --restart {rec.out_dir}`"


def _guard_hint(rec: _Recorder, guard: str | None) -> str:
    """For a guard with a threshold: how to continue past it from the last checkpoint."""
    info = rec.checkpoint_info
    if guard is None or "last_t_s" not in info:
        return ""
    return (
        f" The checkpoint at t = {info['last_t_s']:.6g} s (step {info['last_step']}) holds "
        f"the state before this; if the threshold, not the flow, is at fault, continue with "
        f"`fsi run --restart {rec.out_dir} --set {guard}=...`"
    )


def _restart_changes(scene, restart: ckpt.Checkpoint) -> dict:
    """{name: {"checkpoint": old, "now": new}} of the parameters a restart changed."""
    out = {}
    for k in ckpt.RESTART_PARAMS:
        old, new = restart.params.get(k), scene.params.get(k)
        if old is not None and new is not None and old != new:
            out[k] = {"checkpoint": _plain(old), "now": _plain(new)}
    return out


def _shares(summary: dict, wall: float) -> dict:
    """Fractions of the wall time in fluid, contact, solid, gauges + output, and the rest.

    From the coupler's timings (coupled scenes) or the fluid's own (fluid-only scenes); the
    observer's time is split by the recorder into gauges, fields and snapshots.
    """
    if wall <= 0:
        return {}
    ct = summary.get("coupler_timings_s")
    ot = summary.get("output_timings_s", {})
    out_t = sum(ot.values())
    if ct:
        parts = {"fluid": ct["fluid"], "contact": ct["contact"], "solid": ct["solid"]}
    else:
        ft = summary.get("fluid_timings_s", {})
        parts = {"fluid": sum(ft.values())} if ft else {}
    parts["gauges_and_output"] = out_t
    parts["other"] = max(0.0, wall - sum(parts.values()))
    return {k: val / wall for k, val in parts.items()}


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def _summary(scene, history, wall, status, diagnosis, loop_info) -> dict:
    s: dict = {
        "scene": scene.name,
        "status": status,
        "parameters": dict(scene.params),
        "t_end_s": scene.t_end,
        "wall_time_s": wall,
        "mpi_ranks": _size(),
        "python": platform.python_version(),
        "command": " ".join(sys.argv),
        "notes": list(scene.notes),
        "force_scale": scene.force_scale,
    }
    s.update({k: _plain(v) for k, v in loop_info.items()})
    fl = scene.fluid
    if fl is not None:
        n = sum(fl.particle_counts()) if hasattr(fl, "particle_counts") else fl.state.n
        s["particles"] = {"total": n, "fluid": fl.n_fluid, "boundary": n - fl.n_fluid}
        s["fluid_steps"] = fl.step_count
        s["t_reached_s"] = fl.time
        s["smoothing_length_m"] = fl.cfg.h
        s["sound_speed_m_s"] = fl.cfg.eos.sound_speed
        s["sound_speed_at_rest_m_s"] = fl.c_ref
        tr = fl.timings["rates"]
        ts = fl.timings["search"]
        s["fluid_timings_s"] = dict(fl.timings)
        if hasattr(fl, "dry_walls_summary"):
            s["dry_walls"] = fl.dry_walls_summary()
        if tr > 0:
            s["particle_updates_per_s"] = n * fl.rate_evaluations / tr
            s["particle_updates_per_s_with_search"] = n * fl.rate_evaluations / (tr + ts)
        if wall > 0:
            s["particle_steps_per_s_overall"] = n * fl.step_count / wall
        if fl.energy is not None:
            ke, pe, ue = fl.energy
            s["energy_J"] = {
                "kinetic": ke,
                "potential": pe,
                "internal": ue,
                "external_work": fl.external_work,
                "integration_error_estimate": fl.energy_error_estimate,
                "initial_total": sum(fl.energy0),
            }
    so = scene.solid
    if so is not None:
        s["solid_time_s"] = so.time
        if hasattr(so, "summary"):
            s["solid"] = so.summary()
    if diagnosis is not None:
        s["diagnosis"] = diagnosis
    if scene.results is not None and len(history.get("t", [])) > 0:
        try:
            s["results"] = scene.results(history, scene)
        except Exception as exc:  # a failed run may not have enough history
            s["results"] = {"error": f"could not compute results: {exc}"}
    return s
