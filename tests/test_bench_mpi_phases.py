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
                        "--steps", "20", "--window", "10"], cwd=ROOT, capture_output=True, text=True,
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
    # the stretch to the time step's reduction, step by step: its means are the three rows'
    # sums (to their printed rounding); the mean of each step's spread is at least the
    # spread of the means, and the slower rank costs at least half the latter over the mean
    # (E max(a, b) >= max(E a, E b))
    m = re.search(r"means ([0-9.]+) / ([0-9.]+); their spread ([0-9.]+), each step's spread "
                  r"([0-9.]+) on average; the slower rank over the ranks' mean ([0-9.]+)",
                  r.stdout)  # fmt: skip
    assert m, r.stdout
    means, spread, each, slower = [float(m[1]), float(m[2])], *(float(m[k]) for k in (3, 4, 5))
    for rank in (0, 1):
        assert (
            abs(means[rank] - sum(rows[k][rank] for k in ("before halo", "halo", "rates"))) < 0.03
        )
    assert each >= spread - 0.01 and slower >= 0.5 * spread - 0.01, r.stdout
    # the windows: each rank's rates over each 10 steps
    for w in ("steps 1-10: rates", "steps 11-20: rates"):
        assert w in r.stdout, r.stdout


def test_bad_input_is_refused():
    for args, msg in ((["--dp", "0"], "--dp = 0.0"), (["--steps", "0"], "--steps = 0"),
                      (["--t-start", "-1"], "--t-start = -1.0"),
                      (["--window", "-1"], "--window = -1")):  # fmt: skip
        r = subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True,
                           text=True, timeout=120)  # fmt: skip
        assert r.returncode == 2 and msg in r.stderr, r.stderr
    r = subprocess.run([sys.executable, str(SCRIPT), "--steps", "1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode != 0 and "mpiexec -n 2" in r.stderr
