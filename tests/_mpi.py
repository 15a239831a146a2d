"""Launching tests and scripts under ``mpiexec -n 2`` (the mpich the DOLFINx wheel brings)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def mpiexec() -> str:
    """The mpiexec beside this Python (the venv's MPI), or on PATH; fails the test if none."""
    exe = shutil.which("mpiexec") or str(Path(sys.executable).with_name("mpiexec"))
    if not Path(exe).exists() and shutil.which(exe) is None:
        pytest.fail("mpiexec not found (it ships with the venv's MPI)")
    return exe


def run_marked_mpi(
    test_file: str, timeout: float = 600, ranks: int = 2, marker: str = "mpi"
) -> subprocess.CompletedProcess:
    """Run the ``marker``-marked tests of ``test_file`` on ``ranks`` ranks (more ranks than
    cores oversubscribe them: slower, the same results); returns the process."""
    cmd = [mpiexec(), "-n", str(ranks), sys.executable, "-m", "pytest", "-q", "-s", "-m",
           marker, "-p", "no:cacheprovider", str(Path(test_file))]  # fmt: skip
    r = subprocess.run(
        cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=dict(os.environ)
    )
    print(r.stdout[-3000:])
    assert r.returncode == 0, r.stdout[-5000:] + r.stderr[-5000:]
    return r
