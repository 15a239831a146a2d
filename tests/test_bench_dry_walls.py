"""benchmarks/bench_dry_walls.py: it runs, its two solvers agree, and it refuses bad input
(the timings themselves are the script's to print, not asserted here)."""

import re
import subprocess
import sys

from _mpi import ROOT

SCRIPT = ROOT / "benchmarks" / "bench_dry_walls.py"


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)  # fmt: skip


def test_a_coarse_run_counts_the_wet_walls_and_the_fluid_rates_agree():
    r = _run("--dim", "2", "--dp", "0.05", "--calls", "3", "--threads", "1")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    walls, wet = (int(v.replace(",", "")) for v in
                  re.search(r"([\d,]+) walls, ([\d,]+) of them", r.stdout).groups())  # fmt: skip
    assert 0 < wet < walls
    # the pairs are the same with and without the dry walls; only the order of the terms
    # differs, a few ulps of the largest acceleration
    dev = float(re.search(r"fluid acc deviation ([0-9.e+-]+)", r.stdout).group(1))
    assert dev <= 1e-12


def test_bad_input_is_refused():
    for args, msg in ((["--dim", "1"], "--dim = 1"), (["--dp", "0"], "--dp = 0.0"),
                      (["--calls", "2"], "--calls = 2"), (["--threads", "0"], "--threads")):  # fmt: skip
        r = _run(*args)
        assert r.returncode == 2 and msg in r.stderr, r.stderr
