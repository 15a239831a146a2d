"""benchmarks/bench_ab.py: the rates of another checkout beside this tree's, in one process.

A copy of this tree's ``fluid_sph`` is the other checkout: the two must give the same rates
to rounding, and both must be timed. Not bit for bit: the copy compiles in the process, this
tree's kernels may load from Numba's cache, and the fastmath pair loops differ between the
two in the last bits (``fluid_sph.precompile.FROM_CACHE``; measured 2e-16 of the largest
acceleration, 8e-13 of the largest drho/dt, whose values cancel). About 10 s: the copy's 2D
kernels compile into its own Numba cache.
"""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "bench_ab.py"


def _run(*args):
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], cwd=ROOT, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip


def test_a_copy_of_this_tree_gives_the_same_rates_and_both_are_timed(tmp_path):
    shutil.copytree(
        ROOT / "fluid_sph", tmp_path / "fluid_sph", ignore=shutil.ignore_patterns("__pycache__")
    )
    res = _run("--against", str(tmp_path), "--dim", "2", "--n2d", "40", "--rounds", "3")
    assert res.returncode == 0, res.stderr[-2000:]
    out = res.stdout
    assert "2D block, 1600 particles" in out
    line = next(t for t in out.splitlines() if "max deviation / max value" in t)
    devs = [float(w) for w in line.split(":")[-1].split()]
    assert len(devs) == 3 and max(devs) <= 1e-9, line  # the rates tests' tolerance
    assert "this : median" in out and "other: median" in out
    assert "ratio other / this (per round): median" in out


def test_bad_checkouts_are_refused_with_a_message(tmp_path):
    res = _run("--against", str(tmp_path))
    assert res.returncode != 0
    assert "no fluid_sph/rates.py there" in res.stderr
    res = _run("--against", str(ROOT))
    assert res.returncode != 0
    assert "that is this checkout" in res.stderr
    res = _run("--against", str(tmp_path), "--rounds", "2")
    assert res.returncode != 0
    assert "--rounds = 2" in res.stderr
