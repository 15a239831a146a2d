"""benchmarks/bench_dry_walls.py: it runs, its two fluids end in the same state, and it refuses
bad input (the timings themselves are the script's to print, not asserted here)."""

import re
import subprocess
import sys

from _mpi import ROOT

SCRIPT = ROOT / "benchmarks" / "bench_dry_walls.py"


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)  # fmt: skip


def test_a_coarse_run_leaves_dry_walls_out_and_changes_no_state():
    r = _run("--dim", "2", "--dp", "0.05", "--steps", "5", "--threads", "1")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    walls = int(re.search(r"([\d,]+) walls", r.stdout).group(1).replace(",", ""))
    dry = int(re.search(r"([\d,]+) dry walls", r.stdout).group(1).replace(",", ""))
    assert 0 < dry < walls
    assert "states bit for bit the same: True" in r.stdout


def test_bad_input_is_refused():
    for args, msg in ((["--dim", "1"], "--dim = 1"), (["--dp", "0"], "--dp = 0.0"),
                      (["--steps", "2"], "--steps = 2"), (["--threads", "0"], "--threads"),
                      (["--set", "dry_walls=false"], "--set 'dry_walls=false'"),
                      (["--t-start", "-1"], "--t-start = -1.0")):  # fmt: skip
        r = _run(*args)
        assert r.returncode == 2 and msg in r.stderr, r.stderr
