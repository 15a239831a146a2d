"""Every demo runs (quick mode, FSI_DEMO_QUICK=1) under ``mpiexec -n 2`` and prints the same
results as on one rank."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from _mpi import mpiexec

ROOT = Path(__file__).resolve().parents[1]
DEMOS = sorted((ROOT / "demos").glob("*.py"))

#: a line each demo must print (once: rank 0 only)
EXPECT = {
    "dam_break.py": "MM error",
    "solid_swap.py": "net force recorded +0.00, -19620.00 N/m",
    "spring_column.py": "spring column: largest sway",
    "moving_column.py": "Morison eta",
}


#: demos whose printed results are compared with a serial run (see ``_results``)
COMPARED = ("dam_break.py", "solid_swap.py")

_NUM = re.compile(r"[-+]?\d+\.\d+(?:e[-+]?\d+)?")


def _results(name: str, stdout: str) -> list[str]:
    """The result figures a demo prints (wall times left out), as printed."""
    vals: list[str] = []
    for line in stdout.splitlines():
        if name == "dam_break.py":
            cols = line.split()
            if len(cols) == 5 and cols[0][0].isdigit():  # dp, particles, wall, front, MM error
                vals += [cols[0], cols[1], cols[3], cols[4]]
        elif any(k in line for k in ("deflection", "reaction", "net force", "impulse")):
            vals += _NUM.findall(line)
    return vals


def _run(cmd, tmp_path, env):
    return subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("demo", DEMOS, ids=lambda p: p.name)
def test_demo_runs_on_two_ranks(demo, tmp_path):
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    env = dict(os.environ, FSI_DEMO_QUICK="1", PYTHONPATH=str(ROOT))
    r = subprocess.run(
        [mpiexec(), "-n", "2", sys.executable, str(demo)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    key = EXPECT.get(demo.name)
    if key:
        assert r.stdout.count(key) == 1, r.stdout
    if demo.name not in COMPARED:
        return  # a demo that prints no result figure this test knows how to read
    # the same figures as a serial run: the fluid is computed whole on every rank (bitwise
    # the same), the solid agrees with its serial run to 1e-10 (test_solid_mpi), so the
    # printed figures (3-5 significant digits) agree to their last printed digit: a printed
    # figure could differ only if the value sat within 1e-10 of a rounding boundary
    (tmp_path / "serial").mkdir()
    serial = _run([sys.executable, str(demo)], tmp_path / "serial", env)
    assert serial.returncode == 0, serial.stdout + serial.stderr
    par_vals = _results(demo.name, r.stdout)
    ser_vals = _results(demo.name, serial.stdout)
    assert par_vals and par_vals == ser_vals, (r.stdout, serial.stdout)
