"""benchmarks/bench_ab.py: the rates of another checkout beside this tree's, in one process.

A copy of this tree's ``fluid_sph`` is the other checkout. Both compile into the script's
own fresh Numba cache, so the same code gives the same machine code and the same rates bit
for bit (loaded from a cache, the fastmath pair loops may differ in the last bits from code
compiled in the process: ``fluid_sph.precompile.FROM_CACHE``); both must be timed, and the
copy's folder must stay without a Numba cache of the script's second package. About 20 s.
"""

from __future__ import annotations

import pathlib
import re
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
    assert "(acc, drho, de): 0.0e+00 0.0e+00 0.0e+00" in out, out
    assert not list((tmp_path / "fluid_sph").rglob("*.nb[ic]"))  # no Numba index or data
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
    res = _run("--against", str(tmp_path), "--n", "2")
    assert res.returncode != 0
    assert "--n = 2" in res.stderr
    res = _run("--against", str(tmp_path), "--threads", "0")
    assert res.returncode != 0
    assert "--threads = 0 is outside the allowed range" in res.stderr
    res = _run("--against", str(tmp_path), "--scene", "dam-break", "--warm-steps", "0")
    assert res.returncode != 0
    assert "--warm-steps = 0 is outside the allowed range" in res.stderr
    res = _run("--against", str(tmp_path), "--set", "dp=0.02")
    assert res.returncode != 0
    assert "--set is a scene parameter: give --scene too" in res.stderr
    res = _run("--against", str(tmp_path), "--rank", "1", "--scene", "dam-break")
    assert res.returncode != 0 and "give one" in res.stderr
    res = _run("--against", str(tmp_path), "--dp", "0.05")
    assert res.returncode != 0 and "give --rank too" in res.stderr
    res = _run("--against", str(tmp_path), "--rank", "0", "--t-start", "-1")
    assert res.returncode != 0 and "--t-start = -1.0 is outside the allowed range" in res.stderr
    res = _run("--against", str(tmp_path), "--rank", "0", "--dp", "1")
    assert res.returncode != 0 and "--dp = 1.0 is outside the allowed range" in res.stderr


def test_a_scene_s_own_rates_arguments_are_timed(tmp_path):
    # --scene: the arguments of the scene solver's last compute_rates call (its walls
    # included), the same rates bit for bit from a copy of this tree
    shutil.copytree(
        ROOT / "fluid_sph", tmp_path / "fluid_sph", ignore=shutil.ignore_patterns("__pycache__")
    )
    res = _run(
        "--against", str(tmp_path), "--scene", "dam-break", "--set", "dp=0.02", "--rounds", "3",
        "--warm-steps", "2",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    out = res.stdout
    assert "scene dam-break dp=0.02:" in out and "fluid particles" in out, out
    assert "(acc, drho, de): 0.0e+00 0.0e+00 0.0e+00" in out, out
    assert "ratio other / this (per round): median" in out


def test_a_rank_s_rates_with_its_halo_are_timed(tmp_path):
    # --rank: rank 1 of the 3D dam break split as bench_mpi.py --alone splits it, its
    # halo in the rates; the same rates bit for bit from a copy of this tree
    shutil.copytree(
        ROOT / "fluid_sph", tmp_path / "fluid_sph", ignore=shutil.ignore_patterns("__pycache__")
    )
    res = _run(
        "--against", str(tmp_path), "--rank", "1", "--dp", "0.05", "--rounds", "3",
        "--warm-steps", "2", "--threads", "1",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    out = res.stdout
    assert "rank 1 of 2 of the 3D dam break, dp 0.05 m" in out, out
    halo = re.search(r"([0-9,]+) halo \(([0-9,]+) read by the rates\)", out)
    assert halo and halo.group(1) == halo.group(2) != "0", out  # the whole halo enters
    assert "(acc, drho, de): 0.0e+00 0.0e+00 0.0e+00" in out, out
    assert "ratio other / this (per round): median" in out
