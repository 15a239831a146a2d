"""The cold-start markers of the runner (FSI_FIRST_STEP_MARK) and benchmarks/bench_cold.py's
phase split. One short 2D dam-break run with the markers on, one with them off (about 15 s
on an empty Numba cache, 2 s on a warm one)."""

from __future__ import annotations

import importlib.util
import os
import pathlib
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
CMD = [
    sys.executable, "-m", "fsi", "run", "dam-break", "--dp", "0.04", "--t-end", "0.002",
    "--set", "snapshot_times=none", "--set", "field_interval=0", "--no-progress",
]  # fmt: skip


def _bench():
    spec = importlib.util.spec_from_file_location("bench_cold", ROOT / "benchmarks/bench_cold.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(tmp_path, name, mark):
    env = dict(os.environ)
    env.pop("FSI_FIRST_STEP_MARK", None)
    if mark:
        env["FSI_FIRST_STEP_MARK"] = "1"
    t0 = time.time()
    res = subprocess.run(
        [*CMD, "--out", str(tmp_path / name)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    return t0, time.time(), res.stderr


def test_first_step_marker(tmp_path):
    t0, t1, err = _run(tmp_path, "marked", mark=True)
    marks = {}
    for line in err.splitlines():
        if line.startswith("[fsi-mark] "):
            name, stamp = line.split()[1:]
            marks[name] = float(stamp)
    assert list(marks) == ["scene-imported", "run-start", "first-step"]
    assert t0 <= marks["scene-imported"] <= marks["run-start"] <= marks["first-step"] <= t1
    _, _, err = _run(tmp_path, "plain", mark=False)
    assert "[fsi-mark]" not in err


def test_phase_split():
    b = _bench()
    run = {
        "t_launch": 100.0,
        "marks": {"scene-imported": 0.5, "run-start": 1.5, "first-step": 4.0},
        "log": [
            {"kind": "compile", "t0": 100.8, "self": 0.25},
            {"kind": "load", "t0": 101.0, "self": 0.125},
            {"kind": "compile", "t0": 102.0, "self": 2.0},
            {"kind": "save", "t0": 103.0, "self": 0.5},
            {"kind": "compile", "t0": 105.0, "self": 9.0},  # after the first step: left out
        ],
    }
    ph = b.phases(run)
    assert [round(ph[p]["wall"], 9) for p in b.PHASES] == [0.5, 1.0, 2.5]
    assert (ph["build"]["compile"], ph["build"]["load"], ph["build"]["loads"]) == (0.25, 0.125, 1)
    assert (ph["first step"]["compile"], ph["first step"]["save"]) == (2.0, 0.5)
    assert ph["imports"]["compile"] == 0.0
    lines = [
        "import time: self [us] | cumulative | imported package",
        "import time:      2000 |       2000 |   numba.core",
        "import time:      1000 |       3000 | numba",
        "import time:       500 |        500 | fsi.runner",
    ]
    assert b.import_split(lines) == pytest.approx({"numba": 0.003, "fsi": 0.0005})
