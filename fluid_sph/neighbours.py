"""Cell-linked lists built by counting sort, O(N).

Particles are binned into cubic cells of side ``cell = support / reach`` (``reach`` cells per
support radius). ``order`` lists particle indices cell by cell, ``cell_start[c]:cell_start[c+1]``
are the entries of cell c. Cells are numbered ``ix + nx * (iy + ny * iz)`` so that the
``2 reach + 1`` cells of a row in x are contiguous in ``order``: the gather loop visits
``(2 reach + 1)^(dim - 1)`` contiguous ranges per particle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange


@dataclass
class CellGrid:
    """Grid geometry: origin (3,) m, cell side m, counts (3,), reach (cells per support)."""

    origin: np.ndarray
    cell: float
    counts: np.ndarray
    reach: int

    @property
    def n_cells(self) -> int:
        return int(self.counts[0] * self.counts[1] * self.counts[2])


def make_grid(x: np.ndarray, support: float, reach: int = 2, max_cells_per_particle: int = 8):
    """A grid covering positions x (N, dim) with cells of side support/reach.

    The cell side grows if the bounding box would need more than
    ``max_cells_per_particle * N`` cells (sparse splashes), keeping memory O(N).
    """
    lo, hi = bounds(x)
    return grid_for_box(lo, hi, x.shape[0], support, reach, max_cells_per_particle)


def grid_for_box(
    lo: np.ndarray,
    hi: np.ndarray,
    n: int,
    support: float,
    reach: int = 2,
    max_cells_per_particle: int = 8,
) -> CellGrid:
    """The grid of :func:`make_grid` for n positions whose bounding box is [lo, hi] (dim,), m
    (positions held in more than one array)."""
    dim = lo.shape[0]
    cell = support / reach
    while True:
        counts = np.ones(3, dtype=np.int64)
        counts[:dim] = np.floor((hi - lo) / cell).astype(np.int64) + 1
        if counts.prod() <= max(max_cells_per_particle * n, 1000):
            break
        cell *= 1.5
    origin = np.zeros(3)
    origin[:dim] = lo
    # a larger cell than support/reach still finds all neighbours: reach is in cells of >= support/reach
    return CellGrid(origin=origin, cell=float(cell), counts=counts, reach=reach)


@njit(cache=True, parallel=True)
def bounds(x):
    """Bounding box of positions x (N, dim), N > 0: (lo (dim,), hi (dim,)), m. One pass per
    axis in parallel (numpy's min(axis=0) of an (N, 3) C array is ~20x slower)."""
    n, dim = x.shape
    lo = np.empty(dim)
    hi = np.empty(dim)
    for d in range(dim):
        a = np.inf
        b = -np.inf
        for i in prange(n):
            a = min(a, x[i, d])
            b = max(b, x[i, d])
        lo[d] = a
        hi[d] = b
    return lo, hi


@njit(inline="always")
def cell_key(x, i, origin, inv, counts):
    """Linear cell index of position x[i] (x (N, dim)) on the grid (origin (3,) m, inv =
    1 / cell 1/m, counts (3,)), clipped to the grid."""
    ix = min(max(int((x[i, 0] - origin[0]) * inv), 0), counts[0] - 1)
    iy = min(max(int((x[i, 1] - origin[1]) * inv), 0), counts[1] - 1)
    iz = 0
    if x.shape[1] == 3:
        iz = min(max(int((x[i, 2] - origin[2]) * inv), 0), counts[2] - 1)
    return ix + counts[0] * (iy + counts[1] * iz)


@njit(cache=True, parallel=True)
def cell_index(x, origin, cell, counts, out):
    """Linear cell index of every particle; x (N, dim)."""
    inv = 1.0 / cell
    for i in prange(x.shape[0]):
        out[i] = cell_key(x, i, origin, inv, counts)


@njit(cache=True, parallel=True)
def counting_sort_chunked(keys, n_cells, n_chunks):
    """Stable counting sort over ``n_chunks`` contiguous chunks of the keys in parallel:
    returns (order (N,), cell_start (n_cells + 1,)), the same arrays for any n_chunks >= 1.

    Each chunk counts its keys per cell; one serial pass over the cells turns the counts
    into each chunk's first slot in every cell (cell by cell, chunk by chunk, so the
    order within a cell stays the particles' own); each chunk then scatters its indices.
    """
    n = keys.shape[0]
    n_chunks = max(1, min(n_chunks, n))
    size = (n + n_chunks - 1) // n_chunks
    slot = np.zeros((n_chunks, n_cells), dtype=np.int64)
    for t in prange(n_chunks):
        for i in range(t * size, min(n, (t + 1) * size)):
            slot[t, keys[i]] += 1
    start = np.empty(n_cells + 1, dtype=np.int64)
    total = 0
    for c in range(n_cells):
        start[c] = total
        for t in range(n_chunks):
            k = slot[t, c]
            slot[t, c] = total
            total += k
    start[n_cells] = total
    order = np.empty(n, dtype=np.int64)
    for t in prange(n_chunks):
        for i in range(t * size, min(n, (t + 1) * size)):
            k = keys[i]
            order[slot[t, k]] = i
            slot[t, k] += 1
    return order, start


@njit(cache=True)
def counting_sort_serial(keys, n_cells):
    """Stable counting sort in one thread: returns (order (N,), cell_start (n_cells + 1,)),
    the arrays of :func:`counting_sort_chunked`.

    One array of counts serves as both the cell starts and the cursors: counted at
    ``key + 2``, summed in place (entry ``c + 2`` is then the end of cell c), and the keys
    scattered from the last one back, each taking the slot before its cell's cursor; at
    the end entry ``c + 2`` is the start of cell c. It passes once over the cells, where
    the chunked sort passes three times over arrays of one entry per cell and chunk: in a
    tank, where most cells are empty, that pass is most of the sort.
    """
    n = keys.shape[0]
    f = np.zeros(n_cells + 3, dtype=np.int64)
    for i in range(n):
        f[keys[i] + 2] += 1
    total = 0
    for j in range(n_cells + 2):
        total += f[j]
        f[j] = total
    f[n_cells + 2] = n
    order = np.empty(n, dtype=np.int64)
    for i in range(n - 1, -1, -1):
        k = keys[i] + 2
        s = f[k] - 1
        f[k] = s
        order[s] = i
    return order, f[2:]


PARALLEL_SORT_MIN = 20_000


def counting_sort(keys, n_cells):
    """Stable counting sort: returns (order (N,), cell_start (n_cells + 1,)).

    One chunk per Numba thread (:func:`counting_sort_chunked`) from ``PARALLEL_SORT_MIN``
    keys on where the cells are fewer than half the keys (a block of fluid); the serial
    sort (:func:`counting_sort_serial`) below, where the threads' start-up costs more than
    the sort, and where the cells outnumber half the keys (a tank mostly empty: the 3D dam
    break at dp 0.01 m has 502,320 cells for 208,716 particles), since there the chunked
    sort's passes over one entry per cell and chunk cost more than the threads save
    (``benchmarks/bench_sort.py`` times both on the dam break).
    """
    n = keys.shape[0]
    threads = numba.get_num_threads()
    if threads > 1 and n >= PARALLEL_SORT_MIN and 2 * n_cells < n:
        return counting_sort_chunked(keys, n_cells, threads)
    return counting_sort_serial(keys, n_cells)


@njit(cache=True, parallel=True)
def _take1(a, order, out):
    for i in prange(order.shape[0]):
        out[i] = a[order[i]]


@njit(cache=True, parallel=True)
def _take2(a, order, out):
    # element by element: a row assignment out[i] = a[k] compiles numba's shape checks and
    # their error formatting, ~2 s of cold-start compilation per scene
    m = a.shape[1]
    for i in prange(order.shape[0]):
        k = order[i]
        for d in range(m):
            out[i, d] = a[k, d]


def take(a: np.ndarray, order: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """a[order] for a 1D or 2D C-contiguous array, in parallel (numpy's fancy indexing is
    serial): into ``out`` ((len(order),) + a.shape[1:], a's dtype, C-contiguous, not
    sharing memory with ``a``) where given, else into a new array; returns it.

    1D arrays of 8-byte items go through one compiled gather of int64 (a float64 array as
    its int64 view: the same bits), so that a first run compiles one signature, not one
    per dtype; 1D arrays of smaller items (the int8 kinds) take numpy's gather, which moves
    an eighth of the bytes.
    """
    if out is None:
        out = np.empty((order.shape[0],) + a.shape[1:], dtype=a.dtype)
    if a.ndim != 1:
        _take2(a, order, out)
    elif a.dtype.itemsize == 8:
        _take1(a.view(np.int64), order, out.view(np.int64))
    else:
        np.take(a, order, out=out)
    return out


def build(x: np.ndarray, support: float, reach: int = 2):
    """Cell list of positions x (N, dim): returns (grid, order, cell_start, keys)."""
    grid = make_grid(x, support, reach)
    keys = np.empty(x.shape[0], dtype=np.int64)
    cell_index(x, grid.origin, grid.cell, grid.counts, keys)
    order, start = counting_sort(keys, grid.n_cells)
    return grid, order, start, keys


@njit(cache=True, inline="always")
def cell_window(xs, i, origin, inv, counts, reach):
    """The cells around position xs[i] (m) that hold its neighbours: (cy, cz, x0, x1), its
    cell's y and z indices and the first and last x index of each contiguous row of
    ``2 reach + 1`` cells (clamped to the grid; cz = 0 in 2D)."""
    cx = min(max(int((xs[i, 0] - origin[0]) * inv), 0), counts[0] - 1)
    cy = min(max(int((xs[i, 1] - origin[1]) * inv), 0), counts[1] - 1)
    cz = 0
    if xs.shape[1] == 3:
        cz = min(max(int((xs[i, 2] - origin[2]) * inv), 0), counts[2] - 1)
    return cy, cz, max(cx - reach, 0), min(cx + reach, counts[0] - 1)


@njit(cache=True, parallel=True)
def count_neighbours(xs, cell_start, origin, cell, counts, reach, radius):
    """Number of neighbours within ``radius`` (excluding self) of every particle.

    xs (N, dim) must already be in cell order (xs = x[order]).
    """
    n = xs.shape[0]
    dim = xs.shape[1]
    r2max = radius * radius
    inv = 1.0 / cell
    out = np.zeros(n, dtype=np.int64)
    nz_reach = reach if dim == 3 else 0
    for i in prange(n):
        cy, cz, x0, x1 = cell_window(xs, i, origin, inv, counts, reach)
        cnt = 0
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
                    if j == i:
                        continue
                    r2 = 0.0
                    for d in range(dim):
                        t = xs[i, d] - xs[j, d]
                        r2 += t * t
                    if r2 < r2max:
                        cnt += 1
        out[i] = cnt
    return out


def neighbour_lists_brute(x: np.ndarray, radius: float) -> list[np.ndarray]:
    """All-pairs reference: sorted neighbour indices within radius (excluding self)."""
    out = []
    for i in range(x.shape[0]):
        d2 = ((x - x[i]) ** 2).sum(axis=1)
        idx = np.nonzero(d2 < radius * radius)[0]
        out.append(idx[idx != i])
    return out


@njit(cache=True)
def _lists(xs, order, cell_start, origin, cell, counts, reach, radius):
    n = xs.shape[0]
    dim = xs.shape[1]
    r2max = radius * radius
    inv = 1.0 / cell
    nz_reach = reach if dim == 3 else 0
    ptr = np.zeros(n + 1, dtype=np.int64)
    buf = []
    for i in range(n):
        cy, cz, x0, x1 = cell_window(xs, i, origin, inv, counts, reach)
        cnt = 0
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
                    if j == i:
                        continue
                    r2 = 0.0
                    for d in range(dim):
                        t = xs[i, d] - xs[j, d]
                        r2 += t * t
                    if r2 < r2max:
                        buf.append(order[j])
                        cnt += 1
        ptr[i + 1] = ptr[i] + cnt
    return ptr, np.array(buf, dtype=np.int64)


def neighbour_lists(x: np.ndarray, radius: float, reach: int = 2) -> list[np.ndarray]:
    """Neighbour indices within radius of every particle via the cell list (for tests/tools)."""
    grid, order, start, _ = build(x, radius, reach)
    xs = np.ascontiguousarray(x[order])
    ptr, buf = _lists(xs, order, start, grid.origin, grid.cell, grid.counts, reach, radius)
    out = [None] * x.shape[0]
    for k in range(x.shape[0]):
        out[order[k]] = np.sort(buf[ptr[k] : ptr[k + 1]])
    return out
