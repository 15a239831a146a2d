"""Boundaries: dynamic boundary particles (lattices of wall particles) and symmetry planes.

Dynamic boundary particles (Crespo et al. 2007, as in the paper): wall particles carry
density and pressure from the continuity equation and the EOS, push the fluid through the
momentum equation, and are fixed or move with a prescribed velocity.

Symmetry (mirror) planes: before each rates evaluation, every local particle within one
support radius of a plane gets a mirror image (position and normal velocity reflected;
density, pressure, mass copied) appended as a halo particle; a particle that crosses the
plane is reflected back. Planes are applied one after the other, so that images of images
fill the corner where two planes meet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
    for pl in planes:
        dist = pl.side * (xa[:, pl.axis] - pl.position)
        sel = np.nonzero(dist < support)[0]
        xg = xa[sel].copy()
        vg = va[sel].copy()
        xg[:, pl.axis] = 2.0 * pl.position - xg[:, pl.axis]
        vg[:, pl.axis] = -vg[:, pl.axis]
        all_src.append(src[sel])
        all_x.append(xg)
        all_v.append(vg)
        # images of this plane are mirrored again by the next planes (corners)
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
