"""Checkpoint and restart (issue 11): a run stopped at a step boundary and continued with
``--restart`` ends bit for bit where the uninterrupted run ends.

Each case runs a small scene straight to t_end, and again with ``stop_at`` (a checkpoint
after the first step at or past the stop time, then the run stops) continued by
``restart=``; the final particle arrays, the solid's state, history.csv (byte for byte),
the particle frames and the physical figures of summary.json must be equal. The SIGTERM
case stops a real ``fsi run`` process; the bad-input cases check that a restart that cannot
be honoured says why (exit 2) before touching the folder.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import fsi
from fsi import api, checkpoint, cli, runner

ROOT = Path(__file__).resolve().parents[1]

#: the 2D dam break at a coarse spacing: 300 particles, ~870 steps to 0.1 s
DAM = dict(dim=2, dp=0.02, t_end=0.1, snapshot_times="none", field_interval=0.02)
#: the hydrostatic plate, elastic (DOLFINx), policy subcycle, surface ghosts: 100 particles
PLATE = dict(dp=0.02, plate_length=0.2, water_depth=0.2, t_end=0.02, snapshot_times="none",
             field_interval=0.005)  # fmt: skip
#: the moving column (prescribed motion, 3D) with surface ghosts moving with the column
COLUMN = dict(dp=0.025, t_end=0.03, rest_time=0.0, ramp_end=0.05, snapshot_times="none",
              field_interval=0.01, surface_ghosts=True)  # fmt: skip

#: summary.json entries that measure the machine, not the run; and the dry walls' searches
#: (fluid_sph.drywalls), a cache that a restart finds anew: it changes no result
TIMING = {"wall_time_s", "cpu_time_s", "cpus_busy", "coupler_timings_s", "fluid_timings_s",
          "output_timings_s", "wall_time_shares", "particle_updates_per_s", "command",
          "particle_updates_per_s_with_search", "particle_steps_per_s_overall", "restarted",
          "checkpoint", "dry_walls"}  # fmt: skip


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _frames(run_dir: Path) -> list[tuple[float, dict]]:
    """Every particle frame of particles.h5: (time, {name: array})."""
    out = []
    with h5py.File(run_dir / "particles.h5", "r") as f:
        steps = sorted((k for k in f if k.startswith("Step")), key=lambda k: int(k[4:]))
        for k in steps:
            g = f[k]
            arrays = {n: g["fields"][n][()] for n in g["fields"]}
            arrays["points"] = g["points"][()]
            out.append((float(g.attrs["time"]), arrays))
    return out


def _straight_and_restarted(tmp_path, name, kw, stop_at):
    """(scene, folder) of the straight run and of the stopped + restarted one."""
    a_dir, b_dir = tmp_path / "straight", tmp_path / "split"
    sa = api.build_scene(name, **kw)
    ra = runner.run(sa, a_dir, progress=False)
    assert ra.ok, ra.summary.get("diagnosis")
    rb = fsi.run(name, out=b_dir, progress=False, stop_at=stop_at, **kw)
    assert rb.summary["status"] == "stopped", rb.summary.get("diagnosis")
    ck = checkpoint.load(b_dir)
    assert 0 < ck.time < kw["t_end"] and ck.reason == "stop_at"
    sb, ck = api.restart_scene(b_dir)
    rc = runner.run(sb, b_dir, progress=False, restart=ck)
    assert rc.ok, rc.summary.get("diagnosis")
    assert rc.summary["restarted"]["from_step"] == ck.step
    return (sa, a_dir), (sb, b_dir)


def _assert_identical(straight, restarted):
    (sa, a_dir), (sb, b_dir) = straight, restarted
    # the fluid: every particle array, the clock and counters
    fa, fb = sa.fluid.checkpoint_state(), sb.fluid.checkpoint_state()
    for k in fa:
        if not k.startswith("timings."):
            assert _same_bits(fa[k], fb[k]), k
    # the solid's whole state
    if sa.solid is not None:
        ka, kb = sa.solid.checkpoint_state(), sb.solid.checkpoint_state()
        assert ka.keys() == kb.keys()
        for k in ka:
            assert _same_bits(ka[k], kb[k]), k
    # history.csv byte for byte, the particle frames, the physics of summary.json
    assert (a_dir / "history.csv").read_bytes() == (b_dir / "history.csv").read_bytes()
    fr_a, fr_b = _frames(a_dir), _frames(b_dir)
    assert [t for t, _ in fr_a] == [t for t, _ in fr_b]
    for (_, xa), (_, xb) in zip(fr_a, fr_b, strict=True):
        assert xa.keys() == xb.keys() and all(_same_bits(xa[k], xb[k]) for k in xa)
    assert (a_dir / "particles.xdmf").read_text() == (b_dir / "particles.xdmf").read_text()
    ja = json.loads((a_dir / "summary.json").read_text())
    jb = json.loads((b_dir / "summary.json").read_text())
    for j in (ja, jb):  # how often checkpoints are written is not the run's physics
        j["parameters"].pop("checkpoint_interval")
    for k in set(ja) | set(jb):
        if k not in TIMING:
            assert ja.get(k) == jb.get(k), k


# ------------------------------------------------------------------ (a), (b) bit for bit


def test_run_stopped_by_a_guard_continues_past_it_with_a_relaxed_threshold(tmp_path):
    """A guard only decides when to stop: the dam break stopped by a tight density_max
    (particle 482 passes 1.01 rho0 at t = 0.168 s), restarted from its last checkpoint with
    the default 2.0, ends bit for bit where the run with 2.0 from the start ends. Without
    the new threshold the restart would stop at the same step again."""
    kw = dict(DAM, t_end=0.2)
    sa = api.build_scene("dam-break", **kw)
    assert runner.run(sa, tmp_path / "straight", progress=False).ok
    b_dir = tmp_path / "split"
    rb = fsi.run("dam-break", out=b_dir, progress=False, checkpoint_interval=0.02,
                 **dict(kw, density_max=1.01))  # fmt: skip
    diag = rb.summary["diagnosis"]
    assert rb.summary["status"] == "unstable" and diag["guard"] == "density_max"
    ck = checkpoint.load(b_dir)
    assert 0 < ck.time < diag["time"] and ck.params["density_max"] == 1.01
    assert f"--restart {b_dir} --set density_max=..." in diag["message"]
    sb, ck = api.restart_scene(b_dir, density_max=2.0)
    rc = runner.run(sb, b_dir, progress=False, restart=ck)
    assert rc.ok, rc.summary.get("diagnosis")
    assert rc.summary["restarted"]["changed_parameters"] == {
        "density_max": {"checkpoint": 1.01, "now": 2.0}
    }
    _assert_identical((sa, tmp_path / "straight"), (sb, b_dir))


def test_dam_break_stopped_and_restarted_is_bit_identical(tmp_path):
    straight, restarted = _straight_and_restarted(tmp_path, "dam-break", DAM, stop_at=0.045)
    _assert_identical(straight, restarted)
    # the gauge's start value (e_start of the energy drift) came back with the checkpoint
    ck = checkpoint.load(tmp_path / "split")
    assert set(ck.gauges[1]) == {"state"} and set(ck.gauges[1]["state"]) == {"total", "pe"}


def test_fluid_run_extended_from_its_end_checkpoint_is_bit_identical(tmp_path):
    """Run to t1 (a checkpoint at the end), restart with t_end = t2: the fluid loop never
    shortens its last step, so this equals the run straight to t2."""
    kw = dict(DAM, field_interval=0.0)
    sa = api.build_scene("dam-break", **kw)
    runner.run(sa, tmp_path / "straight", progress=False)
    r1 = fsi.run("dam-break", out=tmp_path / "split", progress=False, checkpoint_interval=1.0,
                 **dict(kw, t_end=0.04))  # fmt: skip
    assert r1.ok and checkpoint.load(tmp_path / "split").reason == "end"
    sb, ck = api.restart_scene(tmp_path / "split", "dam-break", t_end=0.1)
    rb = runner.run(sb, tmp_path / "split", progress=False, restart=ck)
    assert rb.ok and rb.summary["parameters"]["checkpoint_interval"] == 1.0
    _assert_identical((sa, tmp_path / "straight"), (sb, tmp_path / "split"))


def test_elastic_plate_stopped_and_restarted_is_bit_identical(tmp_path):
    """DOLFINx plate, solid sub-cycling half a step behind the fluid, surface ghosts: the
    loop's lag, dt_c and the solid's central-difference state all come back."""
    straight, restarted = _straight_and_restarted(
        tmp_path, "hydrostatic-plate", PLATE, stop_at=0.009
    )
    _assert_identical(straight, restarted)
    ck = checkpoint.load(tmp_path / "split")
    assert ck.solid_kind == "ElasticSolid" and ck.loop["lag"] > 0.0
    assert ck.loop["dt_c_pending"] == 0 and ck.loop["dt_c"] > 0.0


def test_moving_column_stopped_and_restarted_is_bit_identical(tmp_path):
    """RigidPrescribed column with images moving with it: the images' surface velocity
    comes from the loop's last surface position (LoopState.ghost_x), restored."""
    straight, restarted = _straight_and_restarted(tmp_path, "moving-column", COLUMN, 0.0135)
    _assert_identical(straight, restarted)
    ck = checkpoint.load(tmp_path / "split")
    assert ck.solid_kind == "RigidPrescribed" and ck.loop["ghost_x"].shape[1] == 3
    assert ck.solid["steps"] > 0 and ck.solid["x"].shape == ck.loop["ghost_x"].shape


def test_solid_only_scene_stopped_and_restarted_is_bit_identical(tmp_path):
    kw = dict(t_end=0.002)
    sa = api.build_scene("plate-pressure", **kw)
    runner.run(sa, tmp_path / "a", progress=False)
    rb = fsi.run("plate-pressure", out=tmp_path / "b", progress=False, stop_at=0.001, **kw)
    assert rb.summary["status"] == "stopped"
    sb, ck = api.restart_scene(tmp_path / "b")
    assert ck.loop_kind == "solid"
    runner.run(sb, tmp_path / "b", progress=False, restart=ck)
    for k, val in sa.solid.checkpoint_state().items():
        assert _same_bits(val, sb.solid.checkpoint_state()[k]), k
    assert (tmp_path / "a/history.csv").read_bytes() == (tmp_path / "b/history.csv").read_bytes()
    # a scene without a fluid has no guard thresholds to change at a restart
    with pytest.raises(checkpoint.CheckpointError, match="has no parameter 'density_min'"):
        api.restart_scene(tmp_path / "b", t_end=0.003, density_min=0.3)


# ------------------------------------------------------------------ (c) SIGTERM


def test_sigterm_leaves_a_checkpoint_that_restart_finishes_bit_identically(tmp_path):
    args = ["--dim", "2", "--dp", "0.03", "--t-end", "1.5", "--set", "snapshot_times=none",
            "--set", "field_interval=0.25", "--no-progress"]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    out = tmp_path / "run"
    p = subprocess.Popen(
        [sys.executable, "-m", "fsi", "run", "dam-break", *args, "--out", str(out),
         "--checkpoint-interval", "0.05"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    ck_file = out / checkpoint.FILENAME
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not ck_file.exists() and p.poll() is None:
        time.sleep(0.05)
    assert ck_file.exists(), p.communicate()
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stdout + stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["checkpoint"]["last_reason"] == "stop"
    assert "--restart" in s["diagnosis"]["message"]
    ck = checkpoint.load(out)
    assert ck.reason == "stop" and 0 < ck.time < 1.5
    assert not (out / (checkpoint.FILENAME + ".tmp")).exists()
    # the restart through the CLI, and the same run uninterrupted in this process
    assert cli.main(["run", "--restart", str(out), "--no-progress"]) == 0
    ref = tmp_path / "ref"
    assert cli.main(["run", "dam-break", *args, "--out", str(ref)]) == 0
    assert (out / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    (_, xa), (_, xb) = _frames(ref)[-1], _frames(out)[-1]
    assert all(_same_bits(xa[k], xb[k]) for k in xa)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "completed" and s["restarted"]["from_t_s"] == ck.time


# ------------------------------------------------------------------ (d) bad input


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory):
    """A dam break stopped at 0.02 s with its checkpoint (copied by each test)."""
    d = tmp_path_factory.mktemp("stopped") / "run"
    r = fsi.run("dam-break", out=d, progress=False, stop_at=0.02, **dict(DAM, t_end=0.05))
    assert r.summary["status"] == "stopped"
    return d


def _copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(src, dst)
    return dst


def _contents(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.is_file()}


#: the refusal of a restart that changes a parameter other than t_end and the guards'
ONLY = "only t_end, density_min, density_max, energy_growth may be changed"


@pytest.mark.parametrize(
    "mutate, extra, words",
    [
        (None, ["hydrostatic-tank"], ["of scene 'dam-break', not 'hydrostatic-tank'"]),
        (None, ["--t-end", "0.01"], ["'t_end' = 0.01 s is not after the checkpoint's time",
                                     "allowed t_end > 0.02"]),
        (None, ["--dp", "0.01"], [ONLY, "'dp'"]),
        (None, ["--set", "alpha=0.1"], [ONLY, "'alpha'"]),
        (None, ["--set", "density_min=1.2"], ["parameter 'density_min' = '1.2' is outside",
                                              "[0.01, 0.999]"]),
        ("garbage", [], ["is not a readable checkpoint (a corrupt or partial file"]),
        ("truncated", [], ["is not a readable checkpoint (a corrupt or partial file"]),
        ("incomplete", [], ["a corrupt or partial file: it was not completed"]),
        ("version", [], ["checkpoint format version 99; this program reads version 1"]),
        ("no_checkpoint", [], ["no checkpoint in", "checkpoint.h5 is missing",
                               "--checkpoint-interval"]),
        ("tmp_only", [], ["checkpoint.h5.tmp is there: the one checkpoint write was cut short"]),
        ("short_history", [], ["history.csv does not match the checkpoint", "complete rows"]),
        ("other_history", [], ["history.csv does not match the checkpoint", "starts with"]),
    ],
)  # fmt: skip
def test_bad_restart_exits_2_with_a_clear_message_and_changes_nothing(
    stopped_run, tmp_path, capsys, mutate, extra, words
):
    d = _copy(stopped_run, tmp_path)
    ck_file = d / checkpoint.FILENAME
    hist = d / "history.csv"
    if mutate == "garbage":
        ck_file.write_bytes(b"not an HDF5 file at all" * 100)
    elif mutate == "truncated":
        ck_file.write_bytes(ck_file.read_bytes()[: ck_file.stat().st_size // 2])
    elif mutate in ("incomplete", "version"):
        with h5py.File(ck_file, "a") as f:
            if mutate == "incomplete":
                del f.attrs["complete"]
            else:
                f.attrs["version"] = 99
    elif mutate == "no_checkpoint":
        ck_file.unlink()
    elif mutate == "tmp_only":
        ck_file.rename(d / (checkpoint.FILENAME + ".tmp"))
    elif mutate == "short_history":
        hist.write_text("\n".join(hist.read_text().split("\n")[:10]) + "\n")
    elif mutate == "other_history":  # a row repeated: the checkpoint's last row moves on
        lines = hist.read_text().split("\n")
        lines.insert(5, lines[5])
        hist.write_text("\n".join(lines))
    before = _contents(d)
    scene = extra[:1] if extra and not extra[0].startswith("--") else []
    argv = ["run", *scene, "--restart", str(d), *extra[len(scene) :], "--no-progress"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    assert _contents(d) == before  # nothing written, history.csv untouched


def test_restart_folder_that_does_not_exist(tmp_path, capsys):
    assert cli.main(["run", "--restart", str(tmp_path / "nowhere")]) == 2
    assert "restart folder" in capsys.readouterr().err
    with pytest.raises(checkpoint.CheckpointError, match="does not exist"):
        fsi.run(restart=tmp_path / "nowhere")


def test_restart_into_another_folder_is_refused(stopped_run, tmp_path):
    d = _copy(stopped_run, tmp_path)
    with pytest.raises(checkpoint.CheckpointError, match="continues in its own folder"):
        fsi.run(restart=d, out=tmp_path / "elsewhere")


class _PlainSolid:
    """A user's solid with the protocol's verbs but no checkpoint_state/restore_state."""

    def __init__(self, x, seg):
        from coupling.protocols import SurfaceTopology

        self.dim, self.time, self.x = 3, 0.0, x
        self._t = SurfaceTopology(seg, np.ones(seg.shape[0]), x.shape[0], "plain")

    def surface(self):
        return self._t

    def surface_state(self):
        return self.x.copy(), np.zeros_like(self.x)

    def apply_surface_forces(self, f):
        pass

    def advance(self, dt):
        self.time += dt

    def stable_dt(self):
        return np.inf


def test_a_solid_without_the_checkpoint_verbs_is_refused_by_name(tmp_path):
    from coupling.shapes import column_surface

    x, seg = column_surface("square", center=(0.96, 0.0), size=0.12, height=0.75,
                            element_size=0.04)  # fmt: skip
    out = tmp_path / "user"
    with pytest.raises(
        checkpoint.CheckpointError, match=r"_PlainSolid has no checkpoint_state\(\)"
    ):
        fsi.run("dam-break-column", solid=_PlainSolid(x, seg), out=out, progress=False,
                t_end=0.01, dp=0.03, snapshot_times="none", checkpoint_interval=0.005)  # fmt: skip
    assert not out.exists()
    # without a checkpoint request it runs as before, and a SIGTERM-like stop writes none
    r = fsi.run("dam-break-column", solid=_PlainSolid(x, seg), out=out, progress=False,
                t_end=0.004, dp=0.03, snapshot_times="none")  # fmt: skip
    assert r.ok and not (out / checkpoint.FILENAME).exists()


class _CheckpointedSolid(_PlainSolid):
    """The same with the optional verbs: its clock is its whole state."""

    def checkpoint_state(self):
        return {"time": self.time}

    def restore_state(self, d):
        self.time = float(d["time"])


def test_a_users_solid_with_the_verbs_restarts_when_passed_again(tmp_path):
    from coupling.shapes import column_surface

    x, seg = column_surface("square", center=(0.96, 0.0), size=0.12, height=0.75,
                            element_size=0.04)  # fmt: skip
    kw = dict(t_end=0.008, dp=0.03, snapshot_times="none", field_interval=0.0)
    fsi.run("dam-break-column", solid=_CheckpointedSolid(x, seg), out=tmp_path / "a",
            progress=False, **kw)  # fmt: skip
    r = fsi.run("dam-break-column", solid=_CheckpointedSolid(x, seg), out=tmp_path / "b",
                progress=False, stop_at=0.004, **kw)  # fmt: skip
    assert r.summary["status"] == "stopped"
    with pytest.raises(checkpoint.CheckpointError, match="pass the same solid object again"):
        fsi.run(restart=tmp_path / "b")
    again = _CheckpointedSolid(x, seg)
    assert fsi.run(restart=tmp_path / "b", solid=again, progress=False).ok
    assert again.time == pytest.approx(0.008, abs=1e-3)
    assert (tmp_path / "a/history.csv").read_bytes() == (tmp_path / "b/history.csv").read_bytes()


def test_bad_checkpoint_options(tmp_path, capsys):
    base = ["run", "dam-break", "--dp", "0.05", "--t-end", "0.01", "--out", str(tmp_path / "o")]
    assert cli.main([*base, "--checkpoint-interval", "-1"]) == 2
    assert "--checkpoint-interval = '-1' is outside the allowed range [0, inf) s" in (
        capsys.readouterr().err
    )
    assert cli.main([*base, "--stop-at", "0"]) == 2
    assert "--stop-at = '0' is outside the allowed range (0, inf) s" in capsys.readouterr().err
    with pytest.raises(checkpoint.CheckpointError, match="needs an output folder"):
        fsi.run("dam-break", dp=0.05, t_end=0.01, checkpoint_interval=0.005)
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ the file itself


def test_checkpoint_file_layout_and_atomic_replacement(tmp_path):
    """Interval checkpoints replace one another atomically; the file holds its layout."""
    out = tmp_path / "run"
    r = fsi.run("dam-break", out=out, progress=False, checkpoint_interval=0.01,
                **dict(DAM, t_end=0.035))  # fmt: skip
    assert r.ok
    info = r.summary["checkpoint"]
    assert info["written"] == 4 and info["last_reason"] == "end"  # 0.01, 0.02, 0.03, end
    assert r.summary["parameters"]["checkpoint_interval"] == 0.01
    assert [p.name for p in out.glob("checkpoint*")] == [checkpoint.FILENAME]
    with h5py.File(out / checkpoint.FILENAME, "r") as f:
        assert f.attrs["format"] == checkpoint.FORMAT and f.attrs["version"] == 1
        assert f.attrs["complete"] and f.attrs["scene"] == "dam-break"
        assert set(f) == {"fluid", "loop", "recorder", "gauges"}
        assert f["fluid/state.x"].dtype == np.float64 and f["fluid/state.kind"].dtype == np.int8
        assert json.loads(f.attrs["params"])["dp"] == 0.02
        assert f["recorder/history_rows"][()] == len(r.history["t"])
    assert info["size_bytes"] == (out / checkpoint.FILENAME).stat().st_size


# ------------------------------------------------------------------ MPI


@pytest.mark.mpi
def test_restart_on_two_ranks(tmp_path_factory):
    """Under ``mpiexec -n 2`` (launched by ``test_two_ranks``): rank 0 writes, both ranks
    read; the elastic plate is distributed, the fluid on every rank. The restarted run
    equals the straight one on the same two ranks, bit for bit."""
    from mpi4py import MPI

    world = MPI.COMM_WORLD
    if world.size == 1:
        pytest.skip("runs under mpiexec -n 2 (test_two_ranks)")
    root = world.bcast(str(tmp_path_factory.mktemp("ck2")) if world.rank == 0 else None)
    a, b = Path(root) / "a", Path(root) / "b"
    sa = api.build_scene("hydrostatic-plate", **PLATE)
    runner.run(sa, a, progress=False)
    r = fsi.run("hydrostatic-plate", out=b, progress=False, stop_at=0.009, **PLATE)
    assert r.summary["status"] == "stopped"
    sb, ck = api.restart_scene(b)
    assert ck.mpi_ranks == 2
    rc = runner.run(sb, b, progress=False, restart=ck)
    assert rc.ok
    for k, val in sa.solid.checkpoint_state().items():
        assert _same_bits(val, sb.solid.checkpoint_state()[k]), k
    for k, val in sa.fluid.checkpoint_state().items():
        if not k.startswith("timings."):
            assert _same_bits(val, sb.fluid.checkpoint_state()[k]), k
    world.Barrier()
    if world.rank == 0:
        assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes()


def test_two_ranks():
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    from _mpi import run_marked_mpi

    r = run_marked_mpi(__file__, timeout=300)
    assert "1 passed" in r.stdout
