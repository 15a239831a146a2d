"""Boundaries: dynamic boundary particles (lattices of wall particles) and symmetry planes.

Dynamic boundary particles (Crespo et al. 2007, as in the paper): wall particles carry
density and pressure from the continuity equation and the EOS, push the fluid through the
momentum equation, and are fixed or move with a prescribed velocity. Two variants, set in
``FluidConfig``: ``wall_tension=False`` floors their pressure at 0 (a wall never pulls), and
``wall_pressure="extrapolated"`` takes it from the fluid around them instead of their own
density (:func:`extrapolate_wall_pressure`).

Symmetry (mirror) planes: before each rates evaluation, every local particle within one
support radius of a plane gets a mirror image (position and normal velocity reflected;
density, pressure, mass copied) appended as a halo particle; a particle that crosses the
plane is reflected back. Planes are applied one after the other, so that images of images
fill the corner where two planes meet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .eos import pressure_one, sound_speed_one
from .kernels import shape as _kernel_shape
from .neighbours import cell_window

#: kind of the extra halo particles a ghost provider gives the fluid (FluidSolver.
#: set_ghost_provider): a fixed dynamic boundary particle (state.WALL) for the rates
GHOST_KIND = 1


@dataclass(frozen=True)
class SymmetryPlane:
    """The plane x[axis] = position; the fluid lies on the side ``side`` (+1 or -1)."""

    axis: int
    position: float
    side: int = 1

    def __post_init__(self):
        if self.side not in (1, -1):
            raise ValueError(f"symmetry plane side = {self.side} must be +1 or -1")
        if self.axis not in (0, 1, 2):
            raise ValueError(f"symmetry plane axis = {self.axis} must be 0, 1 or 2")


def lattice(lo, hi, dp: float) -> np.ndarray:
    """Cell-centred lattice points of spacing dp filling the box [lo, hi] (dim,), shape (n, dim)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    counts = np.maximum(np.round((hi - lo) / dp).astype(np.int64), 0)
    axes = [lo[d] + (np.arange(counts[d]) + 0.5) * dp for d in range(lo.size)]
    grids = np.meshgrid(*axes, indexing="ij")
    return np.ascontiguousarray(np.stack([g.ravel() for g in grids], axis=1))


def box_walls(lo, hi, dp: float, layers: int, open_sides: tuple[str, ...] = ()) -> np.ndarray:
    """Wall particles around the box [lo, hi]: ``layers`` lattice layers outside each side.

    Sides are named "x-", "x+", "y-", "y+", "z-", "z+"; those in ``open_sides`` get no wall
    (an open top, or a symmetry plane). Corners and edges are filled.

    Returns:
        (n, dim) positions, m, on the lattice of the fluid filling [lo, hi].
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    dim = lo.size
    names = "xyz"
    ext_lo = lo.copy()
    ext_hi = hi.copy()
    for d in range(dim):
        if f"{names[d]}-" not in open_sides:
            ext_lo[d] -= layers * dp
        if f"{names[d]}+" not in open_sides:
            ext_hi[d] += layers * dp
    pts = lattice(ext_lo, ext_hi, dp)
    inside = np.all((pts > lo) & (pts < hi), axis=1)
    return np.ascontiguousarray(pts[~inside])


def mirror_ghosts(x, v, planes, support: float):
    """Indices and images for the symmetry planes.

    Args:
        x, v: (N, dim) positions and velocities of the local particles.
        planes: sequence of SymmetryPlane.
        support: kernel support radius, m.

    Returns:
        (src, xg, vg): src (G,) index of the local particle each image copies, and the images'
        positions and velocities (G, dim).
    """
    src = np.arange(x.shape[0])
    xa, va = x, v
    all_src, all_x, all_v = [], [], []
    for k, pl in enumerate(planes):
        dist = pl.side * (xa[:, pl.axis] - pl.position)
        sel = np.nonzero(dist < support)[0]
        xg = xa[sel].copy()
        vg = va[sel].copy()
        xg[:, pl.axis] = 2.0 * pl.position - xg[:, pl.axis]
        vg[:, pl.axis] = -vg[:, pl.axis]
        all_src.append(src[sel])
        all_x.append(xg)
        all_v.append(vg)
        if k + 1 < len(planes):
            # images of this plane are mirrored again by the next planes (corners); after
            # the last plane the copies of every particle would serve nothing (1-1.5 ms a
            # step at 170,000 particles)
            src = np.concatenate([src, src[sel]])
            xa = np.concatenate([xa, xg])
            va = np.concatenate([va, vg])
    if not all_src:
        dim = x.shape[1]
        return np.zeros(0, dtype=np.int64), np.zeros((0, dim)), np.zeros((0, dim))
    return np.concatenate(all_src), np.concatenate(all_x), np.concatenate(all_v)


def reflect(x, v, planes) -> int:
    """Reflect particles that crossed a symmetry plane back (in place); returns how many."""
    n = 0
    for pl in planes:
        dist = pl.side * (x[:, pl.axis] - pl.position)
        bad = np.nonzero(dist < 0.0)[0]
        if bad.size:
            x[bad, pl.axis] = 2.0 * pl.position - x[bad, pl.axis]
            v[bad, pl.axis] = -v[bad, pl.axis]
            n += bad.size
    return n


# --------------------------------------------------------------------------------------
# Wall pressure extrapolated from the fluid (FluidConfig.wall_pressure = "extrapolated").
# --------------------------------------------------------------------------------------


@njit(cache=True, parallel=True)
def extrapolate_wall_pressure(
    x, order, val_src, cell_start, origin, cell, counts, reach, kind, p, rho, e, n_walls_upto,
    support, h, kernel, gvec, par,
):  # fmt: skip
    """Pressure of every wall particle from the fluid around it (Adami et al. 2012, eq 27,
    without the wall's acceleration), and its density from the EOS.

    ``p_w = (sum_f p_f W_wf + sum_f rho_f g.(x_w - x_f) W_wf) / sum_f W_wf`` over the fluid
    particles f within one support of the wall particle w; 0 where there are none (a dry
    wall pushes nothing). The kernel's normalisation cancels in the ratio. The density is
    then rho_w with P(rho_w, e_w) = p_w (two Newton steps from the current rho_w; p_w
    moves little from one evaluation to the next).

    Args:
        x: (M, dim) positions of the entries (particles, then images), m.
        order, val_src: (M,) the cell order: entry k is position row order[k], with the
            values of row val_src[k] (an image takes its source's values).
        cell_start, origin, cell, counts, reach: the cell grid (fluid_sph.neighbours).
        kind, p, rho, e: (K,) the value rows; p and rho are written for the wall rows
            below ``n_walls_upto`` (the local particles; images, ghosts and halo rows are
            read only).
        support, h: m. kernel: kernel id. gvec: (3,) gravity, m/s^2. par: EOS parameters.
    """
    m = order.shape[0]
    dim = x.shape[1]
    inv = 1.0 / cell
    r2max = support * support
    nz_reach = reach if dim == 3 else 0
    for k in prange(m):
        iw = val_src[k]
        if kind[iw] == 0 or iw >= n_walls_upto or order[k] != iw:
            continue
        pos = order[k]
        cy, cz, x0, x1 = cell_window(x, pos, origin, inv, counts, reach)
        sw = 0.0
        sp = 0.0
        for dz in range(-nz_reach, nz_reach + 1):
            z = cz + dz
            if z < 0 or z >= counts[2]:
                continue
            for dy in range(-reach, reach + 1):
                y = cy + dy
                if y < 0 or y >= counts[1]:
                    continue
                base = counts[0] * (y + counts[1] * z)
                for j in range(cell_start[base + x0], cell_start[base + x1 + 1]):
                    jf = val_src[j]
                    if kind[jf] != 0:
                        continue
                    jp = order[j]
                    r2 = 0.0
                    gr = 0.0
                    for d in range(dim):
                        t = x[pos, d] - x[jp, d]
                        r2 += t * t
                        gr += gvec[d] * t
                    if r2 >= r2max:
                        continue
                    wk = _kernel_shape(kernel, np.sqrt(r2) / h)
                    sw += wk
                    sp += (p[jf] + rho[jf] * gr) * wk
        pw = sp / sw if sw > 0.0 else 0.0
        p[iw] = pw
        r = rho[iw]
        for _ in range(2):
            cs = sound_speed_one(r, e[iw], par)
            r -= (pressure_one(r, e[iw], par) - pw) / (cs * cs)
        rho[iw] = r
