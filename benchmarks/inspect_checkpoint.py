"""Counts read from a 3D run's checkpoint.h5 that tell a broken particle state: fluid
particles near a symmetry plane y = 0, in tension, stacked at one point, and with a low
specific internal energy.

    .venv/bin/python benchmarks/inspect_checkpoint.py results/dbc_A2_3s --dp 0.0075

The README's "A2 over 3 s: why it stops" quotes its output for the Gruneisen and the Tait
A2 runs.
"""

from __future__ import annotations

import argparse
import pathlib

import h5py
import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=pathlib.Path)
    ap.add_argument("--dp", type=float, required=True, help="the run's particle spacing, m")
    ap.add_argument("--tension-pa", type=float, default=-1e4, help="count p below this, Pa")
    ap.add_argument("--e-below", type=float, default=290.0, help="count e below this, J/kg")
    a = ap.parse_args()
    if a.dp <= 0:
        ap.error(f"--dp = {a.dp} must be > 0 m")
    with h5py.File(a.run_dir / "checkpoint.h5", "r") as f:
        g = f["fluid"]
        x, kind = g["state.x"][()], g["state.kind"][()]
        p, rho, e = g["state.p"][()], g["state.rho"][()], g["state.e"][()]
        t = float(g["time"][()])
    fl = kind == 0
    y = x[fl, 1]
    _, stack = np.unique(np.round(x[fl] / 1e-5).astype(np.int64), axis=0, return_counts=True)
    print(f"{a.run_dir}: t = {t:.4g} s, {fl.sum()} fluid particles")
    for frac in (0.05, 0.1, 0.3):
        print(f"  within {frac:g} dp of y = 0: {(y < frac * a.dp).sum()}")
    print(f"  p < {a.tension_pa:g} Pa: {(p[fl] < a.tension_pa).sum()}")
    print(f"  points holding > 1 fluid particle (to 10 um): {(stack > 1).sum()}")
    print(
        f"  e < {a.e_below:g} J/kg: {(e[fl] < a.e_below).sum()} (median {np.median(e[fl]):.1f},"
        f" min {e[fl].min():.1f})"
    )
    print(f"  rho/rho0 min (rho0 = 1000): {rho[fl].min() / 1000:.3f}")


if __name__ == "__main__":
    main()
