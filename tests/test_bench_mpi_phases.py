"""benchmarks/bench_mpi_phases.py: under mpiexec -n 2 it prints every rank's phases (their
sum close to the wall time of a step: nothing of the step is left out), and it refuses
bad input (the figures themselves are the script's to print, not asserted here)."""

import re
import subprocess
import sys

from _mpi import ROOT, mpiexec

SCRIPT = ROOT / "benchmarks" / "bench_mpi_phases.py"


def test_two_ranks_print_their_phases():
    r = subprocess.run([str(mpiexec()), "-n", "2", sys.executable, str(SCRIPT), "--dp", "0.05",
                        "--steps", "20"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    wall = float(re.search(r"wall ([0-9.]+) ms a step", r.stdout).group(1))
    rows = {}
    for name in ("before halo", "halo", "rates", "dt wait", "advance", "energies wait",
                 "migration"):  # fmt: skip
        m = re.search(rf"^{name}\s+([0-9.]+)\s+([0-9.]+)$", r.stdout, re.M)
        assert m, (name, r.stdout)
        rows[name] = [float(g) for g in m.groups()]
    # the stretches between the synchronisations tile the step (the rest is Python between
    # them, the step's guards after the migration); a stretch left out would show here
    for rank in (0, 1):
        total = sum(v[rank] for v in rows.values())
        assert 0.6 * wall <= total <= 1.05 * wall, (rank, total, wall, r.stdout)


def test_bad_input_is_refused():
    for args, msg in ((["--dp", "0"], "--dp = 0.0"), (["--steps", "0"], "--steps = 0"),
                      (["--t-start", "-1"], "--t-start = -1.0")):  # fmt: skip
        r = subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True,
                           text=True, timeout=120)  # fmt: skip
        assert r.returncode == 2 and msg in r.stderr, r.stderr
    r = subprocess.run([sys.executable, str(SCRIPT), "--steps", "1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode != 0 and "mpiexec -n 2" in r.stderr
