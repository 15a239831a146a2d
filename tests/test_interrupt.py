"""A run stopped by SIGTERM (a cluster's time limit, Ctrl-C) keeps what it computed."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_sigterm_writes_the_summary_of_what_was_computed(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    p = subprocess.Popen(
        [sys.executable, "-m", "fsi", "run", "hydrostatic-tank", "--dp", "0.05", "--t-end", "1000",
         "--out", str(out), "--no-progress"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    hist = out / "history.csv"
    deadline = time.monotonic() + 120
    # wait until the run is stepping (a few history rows flushed), then stop it
    while time.monotonic() < deadline:
        if hist.exists() and len(hist.read_text().splitlines()) > 20:
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stdout + stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted"
    assert 0 < s["t_reached_s"] < 1000
    rows = hist.read_text().splitlines()
    assert len(rows) > 20  # nothing computed was lost
