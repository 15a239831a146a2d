"""Initial states: lattice blocks of fluid at hydrostatic rest, wall particles around them."""

from __future__ import annotations

import numpy as np

from .boundaries import lattice
from .eos import EOSParams, invert
from .state import FLUID, ParticleState


def hydrostatic_pressure(x: np.ndarray, blocks, rho0: float, gravity: float) -> np.ndarray:
    """Hydrostatic pressure (Pa) at points x (n, dim) below the fluid blocks.

    A point whose horizontal coordinates lie within a block's horizontal extent gets
    rho0 g (top - z) (>= 0) with ``top`` the block's upper surface; other points get 0.

    Args:
        blocks: sequence of (lo, hi) pairs, each (dim,), m.
    """
    dim = x.shape[1]
    up = dim - 1
    p = np.zeros(x.shape[0])
    for lo, hi in blocks:
        lo = np.asarray(lo)
        hi = np.asarray(hi)
        inside = np.ones(x.shape[0], dtype=bool)
        for d in range(up):
            inside &= (x[:, d] >= lo[d]) & (x[:, d] <= hi[d])
        p = np.where(inside, np.maximum(p, rho0 * gravity * (hi[up] - x[:, up])), p)
    return np.maximum(p, 0.0)


def at_rest(
    fluid_x: np.ndarray,
    wall_x: np.ndarray,
    wall_kind,
    dp: float,
    eos: EOSParams,
    gravity: float,
    e0: float,
    blocks,
    wall_pressure_blocks=None,
) -> ParticleState:
    """A state at hydrostatic rest.

    Densities invert the EOS for the hydrostatic pressure (so a free surface starts at
    P = 0 whatever background the EOS has); masses are rho dp^dim, so every particle's volume
    is dp^dim on the lattice.

    Args:
        fluid_x: (nf, dim) fluid positions. wall_x: (nw, dim) wall positions.
        wall_kind: (nw,) or scalar kind of the wall particles (1 fixed, 2 moving).
        dp: spacing, m. eos: EOSParams. gravity: m/s^2. e0: initial specific energy J/kg.
        blocks: fluid blocks (lo, hi) that set the hydrostatic pressure.
        wall_pressure_blocks: blocks used for the wall particles (default: ``blocks``).
    """
    dim = fluid_x.shape[1]
    wall_x = np.asarray(wall_x, dtype=np.float64).reshape(-1, dim)
    x = np.concatenate([fluid_x, wall_x])
    kind = np.concatenate(
        [np.full(fluid_x.shape[0], FLUID, np.int8), np.broadcast_to(wall_kind, (wall_x.shape[0],))]
    ).astype(np.int8)
    pf = hydrostatic_pressure(fluid_x, blocks, eos.rho0, gravity)
    pw = hydrostatic_pressure(
        wall_x, blocks if wall_pressure_blocks is None else wall_pressure_blocks, eos.rho0, gravity
    )
    p = np.concatenate([pf, pw])
    e = np.full(x.shape[0], e0)
    rho = invert(p, e, eos)
    m = rho * dp**dim
    return ParticleState.create(x, m, rho, e, kind)


def block(lo, hi, dp: float) -> np.ndarray:
    """Fluid particles on the lattice filling the box [lo, hi], (n, dim)."""
    return lattice(lo, hi, dp)
