"""Run a scene: the time loop for its parts, observers that write the outputs.

Outputs of a run in ``out_dir`` (rank 0 writes; every rank computes):

* ``summary.json``: scene, every parameter, particle counts, steps, wall time, particle
  updates per second, status (and the guard's diagnosis if one stopped the run), key results.
* ``history.csv``: the scene's gauges, one row per sample, flushed as written.
* ``particles.xdmf`` + ``particles.h5``: fluid particles every ``field_interval``.
* ``solid.xdmf``: solid fields, when the solid can write them.
* ``history.png``: the main history against its references.
* ``run.log``: what happened, with timestamps.

Cold-start marker (off by default): with ``FSI_FIRST_STEP_MARK=1`` in the environment the run
prints ``[fsi-mark] NAME EPOCH_S`` lines to stderr (``time.time()``): ``scene-imported`` (``fsi
run``, the scene's module imported), ``run-start`` (the scene built, :func:`run` entered) and
``first-step`` (the first time step done). ``benchmarks/bench_cold.py`` reads them.
"""

from __future__ import annotations

import math
import os
import pathlib
import platform
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from . import output
from .scene import Probe, Scene

#: FSI_FIRST_STEP_MARK set (not "" or "0"): print the cold-start markers (see the docstring)
MARKS = os.environ.get("FSI_FIRST_STEP_MARK", "") not in ("", "0")


def mark(name: str) -> None:
    """Print the marker ``[fsi-mark] NAME EPOCH_S`` to stderr when FSI_FIRST_STEP_MARK is set."""
    if MARKS:
        print(f"[fsi-mark] {name} {time.time():.6f}", file=sys.stderr, flush=True)


def _rank() -> int:
    if "mpi4py" in sys.modules:
        from mpi4py import MPI

        return MPI.COMM_WORLD.rank
    return 0


def _size() -> int:
    if "mpi4py" in sys.modules:
        from mpi4py import MPI

        return MPI.COMM_WORLD.size
    return 1


#: set by :func:`request_stop` (a signal handler); the recorder stops the run at the next step
_STOP = {"requested": False}


def request_stop(signum=None, frame=None) -> None:
    """Signal handler (SIGTERM, SIGINT): stop the run after the current step, keeping it.

    Raising from the handler itself could land inside a compiled (Numba) kernel, which turns
    the KeyboardInterrupt into a SystemError; so the first signal only sets a flag that the
    recorder checks between steps. A second one interrupts at once.
    """
    if _STOP["requested"]:
        raise KeyboardInterrupt
    _STOP["requested"] = True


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
    """Observer: samples gauges, writes history/fields/progress. No physics."""

    def __init__(self, scene: Scene, out_dir: pathlib.Path | None, progress: bool | None):
        self.scene = scene
        self.root = _rank() == 0 and out_dir is not None
        self.out_dir = out_dir
        self.columns = ["t", "step"] + [c for g in scene.gauges for c in g.columns]
        self.rows: list[list[float]] = []
        self.next_hist = 0.0
        self.next_field = 0.0
        self.hist = None
        self.particles = None
        self.log = None
        if self.root:
            out_dir.mkdir(parents=True, exist_ok=True)
            self.hist = output.HistoryWriter(out_dir / "history.csv", self.columns)
            self.log = output.RunLog(out_dir / "run.log")
            if scene.fluid is not None:
                self.particles = output.ParticleWriter(out_dir, "particles", scene.fluid.cfg.dim)
        so = scene.solid
        if out_dir is not None and so is not None and hasattr(so, "set_output"):
            so.set_output(out_dir / "solid.xdmf")  # collective: every rank calls it
        # every rank follows the snapshot times: an elastic solid's surface stress is collective
        self.snap_times = sorted(scene.snapshot_times) if out_dir is not None else []
        self.snap_paths: list[str] = []
        self.timings = {"gauges": 0.0, "fields": 0.0, "snapshots": 0.0}
        self.mark_first_step = MARKS
        self.progress = output.Progress(
            scene.t_end, enabled=(progress if _rank() == 0 else False), desc=scene.name
        )

    def sample(self, probe: Probe, force: bool = False) -> None:
        if _STOP["requested"]:
            raise KeyboardInterrupt  # between steps: everything so far is consistent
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

    def snapshot(self, probe: Probe) -> None:
        """A PNG of the particles (speed) with the structure drawn in, at probe.t."""
        fl = self.scene.fluid
        if fl is None or self.out_dir is None:
            return
        from . import snapshots

        s = fl.state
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
        speed = np.sqrt(np.einsum("ij,ij->i", s.v, s.v))
        path = self.out_dir / f"snapshot_{probe.t:07.3f}s.png"
        try:
            snapshots.write_snapshot(
                path, s.x, speed, dim=fl.cfg.dim, kind=s.kind, quantity="speed", unit="m/s",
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
        if fl is not None and self.particles is not None:
            s = fl.state
            self.particles.write(
                probe.t,
                s.x,
                {
                    "velocity": s.v,
                    "pressure": s.p,
                    "density": s.rho,
                    "kind": s.kind.astype(np.int32),
                    "id": s.pid,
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


def _fluid_only(scene: Scene, rec: _Recorder):
    fluid = scene.fluid
    rec.sample(Probe(fluid.time, 0, fluid=fluid), force=True)
    while fluid.time < scene.t_end - 1e-12:
        fluid.step()
        rec.sample(Probe(fluid.time, fluid.step_count, fluid=fluid))
    return {"steps": fluid.step_count}


def _solid_only(scene: Scene, rec: _Recorder):
    solid = scene.solid
    step = 0
    rec.sample(Probe(solid.time, 0, solid=solid), force=True)
    dts = []
    while solid.time < scene.t_end - 1e-12:
        dt = scene.dt_scale * solid.stable_dt()
        if scene.external_forces is not None:
            solid.apply_surface_forces(scene.external_forces(solid.time))
        solid.advance(dt)
        dts.append(dt)
        step += 1
        rec.sample(Probe(solid.time, step, solid=solid))
    return {"steps": step, "dt_min_s": min(dts, default=math.nan)}


def _coupled(scene: Scene, rec: _Recorder):
    from coupling.coupler import run_staggered

    return run_staggered(
        scene.fluid,
        scene.solid,
        scene.coupling,
        t_end=scene.t_end,
        dt_scale=scene.dt_scale,
        observer=lambda p: rec.sample(p, force=p.step == 0),
    )


def run(scene: Scene, out_dir=None, progress: bool | None = None) -> RunResult:
    """Run a built scene to its end time (or until a guard stops it).

    Args:
        scene: a built Scene. out_dir: output directory (None: write nothing).
        progress: progress bar/lines (None: a bar on a terminal, lines otherwise).

    Returns:
        RunResult. A guard's stop is not raised: ``summary["status"] == "unstable"`` and
        ``summary["diagnosis"]`` says what happened; everything written so far stays.
    """
    mark("run-start")
    out_dir = None if out_dir is None else pathlib.Path(out_dir)
    _STOP["requested"] = False
    rec = _Recorder(scene, out_dir, progress)
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    status = "completed"
    diagnosis = None
    loop_info: dict = {}
    if rec.log:
        rec.log.info(f"scene {scene.name} started; parameters {scene.params}")
    try:
        if scene.fluid is not None and scene.solid is not None:
            loop_info = _coupled(scene, rec)
        elif scene.fluid is not None:
            loop_info = _fluid_only(scene, rec)
        elif scene.solid is not None:
            loop_info = _solid_only(scene, rec)
        else:
            raise ValueError(f"scene {scene.name} has neither a fluid nor a solid")
    except KeyboardInterrupt:
        # Ctrl-C or SIGTERM: keep everything computed so far, and say so
        status = "interrupted"
        diagnosis = {"message": "interrupted (Ctrl-C / SIGTERM) before t_end"}
        if rec.log:
            rec.log.error("interrupted before t_end")
        print("[fsi] interrupted: writing the summary of what was computed", file=sys.stderr)
    except Exception as exc:
        from fluid_sph.solver import SimulationUnstable

        if not isinstance(exc, SimulationUnstable) and not hasattr(exc, "diagnosis"):
            rec.close()
            raise
        status = "unstable"
        diagnosis = {k: _plain(v) for k, v in vars(exc).items() if not k.startswith("_")}
        diagnosis["message"] = str(exc)
        if rec.log:
            rec.log.error(str(exc))
        print(f"[fsi] {exc}", file=sys.stderr)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0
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
        n = fl.state.n
        s["particles"] = {"total": n, "fluid": fl.n_fluid, "boundary": n - fl.n_fluid}
        s["fluid_steps"] = fl.step_count
        s["t_reached_s"] = fl.time
        s["smoothing_length_m"] = fl.cfg.h
        s["sound_speed_m_s"] = fl.cfg.eos.sound_speed
        s["sound_speed_at_rest_m_s"] = fl.c_ref
        tr = fl.timings["rates"]
        ts = fl.timings["search"]
        s["fluid_timings_s"] = dict(fl.timings)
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
