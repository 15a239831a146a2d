"""benchmarks/bench_mpi.py: its interleaved A/B runs and refuses bad input (the figures
themselves are measured by the script, not asserted here)."""

import shutil
import subprocess
import sys

from _mpi import ROOT, mpiexec

from fluid_sph.distributed import BOUNDARY_WEIGHT, REBALANCE_THRESHOLD

SCRIPT = ROOT / "benchmarks" / "bench_mpi.py"


def _run(*args, timeout=600):
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip


def test_interleaved_against_a_copy_of_this_tree(tmp_path):
    mpiexec()  # fails the test if the venv's MPI is missing
    shutil.copytree(ROOT / "fluid_sph", tmp_path / "fluid_sph",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    r = _run("--interleaved", "--against", str(tmp_path), "--dp", "0.05", "--steps", "4",
             "--warmup", "1", "--against-weight", "0.2", "--against-threshold", "0.05")  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for line in ("serial solver, one rank alone", "2 ranks x 1 thread, this tree",
                 "speed-up 1 -> 2 ranks", "other / this per round", "the two vCPUs:",
                 f"(boundary weight 0.2 against {BOUNDARY_WEIGHT:g})",
                 f"(rebalance threshold 0.05 against {REBALANCE_THRESHOLD:g})", "the cuts moved"):  # fmt: skip
        assert line in r.stdout, r.stdout


def test_bad_input_is_refused(tmp_path):
    r = _run("--against", str(tmp_path))
    assert r.returncode == 2 and "--against" in r.stderr and "needs --interleaved" in r.stderr
    r = _run("--interleaved", "--against", str(tmp_path))
    assert r.returncode != 0 and "holds no fluid_sph/distributed.py" in r.stderr
    r = _run("--interleaved", "--alone")
    assert r.returncode == 2 and "two different measurements" in r.stderr
    r = _run("--steps", "0")
    assert r.returncode == 2 and "--steps = 0" in r.stderr
    r = _run("--boundary-weight", "1.5")
    assert r.returncode == 2 and "--boundary-weight = 1.5 is outside [0, 1]" in r.stderr
    r = _run("--against-weight", "0.2")
    assert r.returncode == 2 and "--against-weight = 0.2 needs --against" in r.stderr
    r = _run("--rebalance-threshold", "0")
    assert r.returncode == 2 and "--rebalance-threshold = 0.0 is outside (0, 10]" in r.stderr
    r = _run("--against-threshold", "0.05")
    assert r.returncode == 2 and "--against-threshold = 0.05 needs --against" in r.stderr
    r = _run("--t-start", "-1")
    assert r.returncode == 2 and "--t-start = -1.0 is outside [0, 3] s" in r.stderr
    r = _run("--halo-cost")
    assert r.returncode == 2 and "--halo-cost = True needs --alone" in r.stderr


def test_alone_from_a_developed_flow():
    """--alone --t-start cuts the serial fluid at that time (its start state made once
    under results/bench_mpi/), not the fresh start; --halo-cost adds each rank without its
    halo."""
    r = _run("--alone", "--dp", "0.05", "--steps", "2", "--warmup", "1", "--t-start", "0.02",
             "--halo-cost")  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "from t = 0.02" in r.stdout and "the ranks' work is" in r.stdout, r.stdout
    assert "without their halos: rank 0" in r.stdout and "the halos cost rank 0" in r.stdout
