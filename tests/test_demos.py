"""Every demo runs (quick mode, FSI_DEMO_QUICK=1) under ``mpiexec -n 2``."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DEMOS = sorted((ROOT / "demos").glob("*.py"))

#: a line each demo must print (once: rank 0 only)
EXPECT = {
    "dam_break.py": "MM error",
    "solid_swap.py": "net force recorded +0.00, -19620.00 N/m",
}


@pytest.mark.parametrize("demo", DEMOS, ids=lambda p: p.name)
def test_demo_runs_on_two_ranks(demo, tmp_path):
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    mpiexec = shutil.which("mpiexec") or str(Path(sys.executable).with_name("mpiexec"))
    env = dict(os.environ, FSI_DEMO_QUICK="1", PYTHONPATH=str(ROOT))
    r = subprocess.run(
        [mpiexec, "-n", "2", sys.executable, str(demo)],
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
