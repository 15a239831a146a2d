"""benchmarks/bench_sort.py: it runs, its two solvers (the chunked sort before, the
dispatch now) stay the same bit for bit, and it refuses bad input (the timings themselves
are the script's to print, not asserted here)."""

import re
import subprocess
import sys

from _mpi import ROOT

SCRIPT = ROOT / "benchmarks" / "bench_sort.py"


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)  # fmt: skip


def test_a_coarse_run_keeps_the_two_sorts_states_the_same():
    r = _run("--dim", "2", "--dp", "0.05", "--warm", "3", "--steps", "5", "--calls", "3",
             "--threads", "1")  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    # the same stable order from both sorts: the same state, bit for bit
    devs = [float(d) for d in re.findall(r"state deviation ([0-9.e+-]+)", r.stdout)]
    assert devs == [0.0]
    assert "counting_sort takes serial" in r.stdout  # one thread: always the serial sort


def test_bad_input_is_refused():
    for args, msg in ((["--dim", "1"], "--dim = 1"), (["--dp", "0"], "--dp = 0.0"),
                      (["--steps", "0"], "--steps = 0"), (["--threads", "0"], "--threads")):  # fmt: skip
        r = _run(*args)
        assert r.returncode == 2 and msg in r.stderr, r.stderr
