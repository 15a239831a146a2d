"""Counts read from a 3D run's checkpoint.h5 that tell a broken particle state: fluid
particles near a symmetry plane y = 0, in tension, stacked at one point, and with a low
specific internal energy.

    .venv/bin/python benchmarks/inspect_checkpoint.py results/dbc_A2_3s --dp 0.0075

The README's "A2 over 3 s: why it stops" quotes its output for the Gruneisen and the Tait
A2 runs. ``--energy-split`` adds, for up to 400 fluid particles with low e and 400 others,
the part of eq 11's de/dt that the symmetric form takes from the neighbours' pressure,

    de_sym - de_own = 1/2 sum_j m_j (P_j/rho_j^2 - P_i/rho_i^2) v_ij . grad_i W_ij,

next to the particle's own pressure work P_i/rho_i^2 sum_j m_j v_ij . grad_i W_ij (all
pairs in numpy, the symmetry plane's images included, tension-free walls, the cubic kernel;
contact forces do not enter eq 11).
"""

from __future__ import annotations

import argparse
import pathlib

import h5py
import numpy as np

from fluid_sph.kernels import SUPPORT, grad_w, kernel_id


def energy_split(x, v, m, rho, p, kind, e, h, kernel, e_below, n_max=400, seed=0):
    """(name, de_sym - de_own (k,), own pressure work (k,)) for the low-e fluid particles and
    a random sample of the others, J/kg/s (see the module docstring)."""
    sup = SUPPORT[kernel_id(kernel)] * h
    p = np.where(kind != 0, np.maximum(p, 0.0), p)  # tension-free walls, as the scenes
    near = x[:, 1] < sup  # mirror images at y = 0
    img_x = x[near] * np.array([1.0, -1.0, 1.0])
    img_v = v[near] * np.array([1.0, -1.0, 1.0])
    xx = np.concatenate([x, img_x])
    vv = np.concatenate([v, img_v])
    src = np.concatenate([np.arange(len(x)), np.flatnonzero(near)])
    pr2 = p / rho**2
    fl = kind == 0
    rng = np.random.default_rng(seed)
    low = np.flatnonzero(fl & (e < e_below))[:n_max]
    rest = np.flatnonzero(fl & (e >= e_below))
    rest = rng.choice(rest, min(n_max, rest.size), replace=False)
    out = []
    for name, sel in (("low e", low), ("others", rest)):
        split, own = np.empty(sel.size), np.empty(sel.size)
        for n, i in enumerate(sel):
            dx = x[i] - xx
            r2 = np.einsum("ij,ij->i", dx, dx)
            k = np.flatnonzero((r2 < sup * sup) & (r2 > 0.0))
            if not fl[i]:
                k = k[fl[src[k]]]
            j = src[k]
            vg = np.einsum("ij,ij->i", v[i] - vv[k], grad_w(dx[k], h, kernel))
            split[n] = 0.5 * np.sum(m[j] * (pr2[j] - pr2[i]) * vg)
            own[n] = pr2[i] * np.sum(m[j] * vg)
        out.append((name, split, own))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=pathlib.Path)
    ap.add_argument("--dp", type=float, required=True, help="the run's particle spacing, m")
    ap.add_argument("--tension-pa", type=float, default=-1e4, help="count p below this, Pa")
    ap.add_argument("--e-below", type=float, default=290.0, help="count e below this, J/kg")
    ap.add_argument("--energy-split", action="store_true", help="eq 11's neighbour share")
    ap.add_argument("--h-factor", type=float, default=1.2, help="the run's lambda")
    ap.add_argument("--kernel", default="cubic", help="the run's kernel")
    a = ap.parse_args()
    if a.dp <= 0:
        ap.error(f"--dp = {a.dp} must be > 0 m")
    if not 1.0 <= a.h_factor <= 3.0:
        ap.error(f"--h-factor = {a.h_factor} is outside the allowed range [1, 3]")
    with h5py.File(a.run_dir / "checkpoint.h5", "r") as f:
        g = f["fluid"]
        x, kind = g["state.x"][()], g["state.kind"][()]
        p, rho, e = g["state.p"][()], g["state.rho"][()], g["state.e"][()]
        v_pred, m = g["v_pred"][()], g["state.m"][()]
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
    if a.energy_split:
        h = a.h_factor * a.dp
        for name, split, own in energy_split(x, v_pred, m, rho, p, kind, e, h, a.kernel,
                                             a.e_below):  # fmt: skip
            if split.size == 0:
                print(f"  {name}: none")
                continue
            q = np.percentile(split, [5, 50, 95])
            print(
                f"  {name} ({split.size}): de/dt from the neighbours' pressure (symmetric eq 11"
                f" minus own work) 5/50/95 % {q[0]:.3g} / {q[1]:.3g} / {q[2]:.3g} J/kg/s;"
                f" own pressure work, median |.| {np.median(np.abs(own)):.3g} J/kg/s"
            )


if __name__ == "__main__":
    main()
