"""demos/solid_swap.py runs (quick mode) on two MPI ranks."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_solid_swap_demo_two_ranks():
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    mpiexec = shutil.which("mpiexec") or str(Path(sys.executable).with_name("mpiexec"))
    env = dict(os.environ, FSI_DEMO_QUICK="1")
    r = subprocess.run(
        [mpiexec, "-n", "2", sys.executable, str(ROOT / "demos" / "solid_swap.py")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count("elastic plate") == 1  # printed by rank 0 only
    assert "net force recorded +0.00, -19620.00 N/m" in r.stdout
