"""Dry walls: the fixed wall particles that no fluid particle reaches, left out of the rates.

A wall particle pairs only with fluid entries (the rates skip wall-wall pairs), so a fixed
wall farther than one kernel support from every fluid entry has no pair: its sums are zero,
so are its rates (a, drho, de), and its density, energy, pressure and sound speed do not
change. In a tank most walls are dry (the 3D dam break at dp 0.01 m, t = 0.2 s: the search
leaves 106,885 of its 135,516 walls out, ``benchmarks/bench_dry_walls.py --t-start 0.2``).
Left out of the rates' cell list, they cost only their cell key (one vectorised pass over
every entry, then :func:`select_keys` compacts the keys), and no place in the sort, no
packing, no cell in the pair loop's tiles and no written rate. No sum changes: the other
entries keep their cells (the grid is the one of every entry, the dry walls' bounding box
included, and :func:`fluid_sph.neighbours.grid_for_box` is given every entry's count) and
their order within a cell (the counting sort is stable), so the rates are the same bit for
bit (``tests/test_drywalls.py``).

Which walls. At a search, the fixed walls (kind 1) with no fluid entry (the particles,
their symmetry images, another rank's halo) within ``radius = support (1 + m) + skin``. The
float32 neighbour search keeps every pair within the support by testing against s^2 (1 +
delta) (``rates._search_s2``: delta from the coordinates' magnitude, 5.7e-5 in the 1.6 m
tank at s = 0.024 m), so it may take in a candidate a little beyond the support; m = max(1e-3,
2 delta) keeps every left-out wall beyond what it can take in (a candidate with a zero
kernel would still change how a particle's candidates fall into the vector lanes, and so the
order of its sums). Their rates are set to zero there (the rates of an
evaluation that held them; a wall the water has left keeps those of its last pairs
otherwise). Between searches no fluid particle moves farther than ``travel``, the sum over
the steps of dt max |v^{k+1/2}| (eq 20: x^{k+1} = x^k + dt v^{k+1/2}; the leap-frog returns
the largest fluid speed, a symmetry plane's reflection only shortens a move), so while
``travel < skin`` every fluid entry stays farther than one support from every dry wall. At
``travel >= skin`` the next evaluation searches again. A larger skin searches less often
and leaves more walls in.

Over ranks (``fluid_sph.distributed``): a rank tests its own fluid entries, and keeps in every
wall within ``radius`` of a face of its slab (the fluid beyond a face is another rank's, and
so at least that far from the walls left out); ``travel`` books a bound of the largest speed
over every rank (the ranks' speeds reduced with the step's energies), so that another rank's
fluid is covered too.

Moving walls (kind 2) always stay in. The module depends on numpy, numba and
:mod:`fluid_sph.neighbours` (whose grid, cell keys and counting sort the search uses).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import neighbours

FLUID = 0
WALL = 1
#: the least relative margin on the support (see the module docstring)
SEARCH_MARGIN = 1e-3


@njit(inline="always")
def _cells_around(xi, lo, cell, n):
    """The cells [c - 1, c + 1] around coordinate xi's cell c, clipped to [0, n - 1]
    (first > last: none)."""
    c = math.floor((xi - lo) / cell)
    return max(c - 1, 0), min(c + 1, n - 1)


@njit(cache=True)
def _mark_dry(x, kind, fx, start, origin, cell, counts, radius, axis, face_lo, face_hi, dry):
    """dry[i] for every particle of x (see :func:`find_dry`); fx: the fluid entries in cell
    order on a grid of cells of at least radius (origin, cell, counts), start their cells'
    starts. Serial: it runs once every few tens of steps (``benchmarks/bench_dry_walls.py``
    counts the searches), and compiles in 0.5 s of CPU (``benchmarks/bench_compile.py
    --alone drywalls``); a parallel form of the search compiled in twice the time of the
    serial one and was no faster in a throwaway timing."""
    n, dim = x.shape
    r2 = radius * radius
    for i in range(n):
        if kind[i] != WALL:
            dry[i] = False
            continue
        if axis >= 0 and (x[i, axis] - face_lo <= radius or face_hi - x[i, axis] <= radius):
            dry[i] = False  # near a face of the slab: another rank's fluid may be that near
            continue
        # the 3^dim cells around the wall's cell, which hold every fluid entry within
        # radius of it, clipped to the grid (none: the wall lies a cell beyond the fluid)
        x0, x1 = _cells_around(x[i, 0], origin[0], cell, counts[0])
        y0, y1 = _cells_around(x[i, 1], origin[1], cell, counts[1])
        z0, z1 = 0, 0
        if dim == 3:
            z0, z1 = _cells_around(x[i, 2], origin[2], cell, counts[2])
        wet = False
        if x0 > x1:
            z1 = z0 - 1  # no cell
        for cz in range(z0, z1 + 1):
            for cy in range(y0, y1 + 1):
                k0 = counts[0] * (cy + counts[1] * cz)
                for j in range(start[k0 + x0], start[k0 + x1 + 1]):  # a row of cells
                    r = 0.0
                    for d in range(dim):
                        t = fx[j, d] - x[i, d]
                        r += t * t
                    if r < r2:
                        wet = True
                        break
                if wet:
                    break
            if wet:
                break
        dry[i] = not wet


def find_dry(x, kind, fx, radius, axis=-1, face_lo=0.0, face_hi=0.0) -> np.ndarray:
    """(N,) bool: True for the fixed walls (kind 1) of x farther than ``radius`` from every
    position of fx and, when axis >= 0, farther than radius from the faces x[:, axis] =
    face_lo and = face_hi (an infinite face: none); False for every other particle.

    Args:
        x: (N, dim) positions of the particles, m. kind: (N,) int8.
        fx: (F, dim) positions of the fluid entries, m.
        radius: m (> 0). axis: -1 (no faces) or the slab's axis; face_lo, face_hi: m.
    """
    dim = x.shape[1]
    fx = np.ascontiguousarray(fx, dtype=np.float64).reshape(-1, dim)
    if fx.shape[0]:
        lo, hi = neighbours.bounds(fx)
    else:  # no fluid: one empty cell
        lo = hi = np.zeros(dim)
    # cells of at least radius (reach 1), the neighbour search's grid and counting sort
    # (the serial one, which every scene's first step has compiled: the search is rare)
    grid = neighbours.grid_for_box(lo, hi, fx.shape[0], radius, reach=1)
    keys = np.empty(fx.shape[0], dtype=np.int64)
    neighbours.cell_index(fx, grid.origin, grid.cell, grid.counts, keys)
    order, start = neighbours.counting_sort_serial(keys, grid.n_cells)
    dry = np.empty(x.shape[0], dtype=np.bool_)
    _mark_dry(x, kind, fx[order], start, grid.origin, grid.cell, grid.counts, float(radius),
              int(axis), float(face_lo), float(face_hi), dry)  # fmt: skip
    return dry


@njit(cache=True)
def select_keys(pid, table, n_state, keys, sel):
    """The entries that enter the rates, in their order, with their cell keys: ``keys``
    compacted in place.

    Args:
        pid: (n_state,) int64 ids of the state's rows. table: (P,) uint8, 1 for the ids of
            the dry walls (ids >= P: none is dry). n_state: the entries [0, n_state) are the
            state's rows; the ones past it (images, a halo) always enter.
        keys: (M,) int64, the linear cell index of every entry
            (``neighbours.cell_index``); out: keys[:k] those of the entries that enter.
        sel: (>= M,) int64, out: sel[:k] the indices of the entries that enter.

    Returns:
        k, the number of entries that enter.

    Serial, and without a branch on the table (a row is written at k, and k moves on when
    the row enters). The keys come from the parallel ``cell_index`` before: computed in
    this serial loop (``neighbours.cell_key`` reading the grid's arrays while writing the
    int64 output), they cost about 30 ns an entry, some 20x the vectorised key of
    ``cell_index`` (a throwaway timing); the A1 column's coupled step fell from 17.6 to
    16.0-16.6 ms (``benchmarks/bench_coupled_step.py --dp 0.01 --t-end 0.02``, this form
    against the one before, in turn).
    """
    p_max = table.shape[0]
    k = 0
    for i in range(keys.shape[0]):
        enters = True
        if i < n_state:
            p = pid[i]
            enters = p >= p_max or table[p] == 0
        sel[k] = i
        keys[k] = keys[i]
        k += enters
    return k


class DryWalls:
    """The dry walls of one fluid (see the module docstring): their ids and the fluid's
    travel since they were found.

    Args:
        support: the kernel support radius, m. skin: m (> 0), see the module docstring.
    """

    def __init__(self, support: float, skin: float):
        if not (math.isfinite(skin) and skin > 0):
            raise ValueError(f"dry-wall skin = {skin} m is outside the allowed range (0, inf)")
        self.skin = float(skin)
        self.support = float(support)
        self.radius = self.support * (1.0 + SEARCH_MARGIN) + self.skin  # m, of the last search
        #: (P,) uint8 by particle id, 1 for a dry wall; None: search at the next evaluation
        self.table = None
        self.count = 0  # dry walls in the table
        self.travel = 0.0  # m: bound on any fluid particle's move since the search
        #: (axis, lo, hi) of a distributed rank's slab (m), or None
        self.faces = None
        self.searches = 0

    def invalidate(self) -> None:
        """Search again at the next evaluation (a restored state, moved slab faces)."""
        self.table = None

    def set_faces(self, axis: int, lo: float, hi: float) -> None:
        """The faces of this rank's slab along ``axis`` (m; an infinite one: no face)."""
        self.faces = (int(axis), float(lo), float(hi))
        self.invalidate()

    def book(self, distance: float) -> None:
        """Add a bound on the fluid's move over one step, m."""
        self.travel += float(distance)

    @property
    def stale(self) -> bool:
        # not (<): a NaN travel searches again too
        return self.table is None or not (self.travel < self.skin)

    def search(self, x, kind, pid, fluid_x, delta: float = 0.0) -> np.ndarray:
        """Find the dry walls among the state's rows (x (N, dim) m, kind (N,), pid (N,))
        against the fluid entries ``fluid_x`` (F, dim) m, with the float32 search's relative
        margin on s^2 ``delta`` until the next search; returns dry (N,) bool."""
        self.radius = self.support * (1.0 + max(SEARCH_MARGIN, 2.0 * float(delta))) + self.skin
        axis, flo, fhi = (-1, 0.0, 0.0) if self.faces is None else self.faces
        dry = find_dry(x, kind, fluid_x, self.radius, axis, flo, fhi)
        size = int(pid.max()) + 1 if pid.size else 0
        self.table = np.zeros(size, dtype=np.uint8)
        self.table[pid[dry]] = 1
        self.count = int(np.count_nonzero(dry))
        self.travel = 0.0
        self.searches += 1
        return dry
