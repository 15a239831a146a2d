"""Tests of fluid_sph.neighbours: cell lists by counting sort against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from fluid_sph import neighbours as nb


def cloud(dim: int, n: int, seed: int, splash: bool = False) -> np.ndarray:
    """Random points in a unit box; with ``splash`` a few droplets very far away."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, (n, dim))
    if splash:
        far = rng.uniform(-1.0, 1.0, (6, dim)) * 1e3
        near_far = far[:2] + rng.uniform(0.0, 0.05, (2, dim))  # two droplets with a neighbour
        x = np.concatenate([x, far, near_far])
    return x


def assert_same_lists(a, b):
    assert len(a) == len(b)
    for i, (p, q) in enumerate(zip(a, b, strict=True)):
        np.testing.assert_array_equal(p, q, err_msg=f"particle {i}")


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("seed", [0, 1])
def test_lists_match_brute_force(dim, reach, seed):
    x = cloud(dim, 700 if dim == 2 else 900, seed)
    radius = 0.09 if dim == 2 else 0.16
    got = nb.neighbour_lists(x, radius, reach=reach)
    ref = nb.neighbour_lists_brute(x, radius)
    assert_same_lists(got, ref)
    assert sum(len(r) for r in ref) > 10 * x.shape[0]  # a meaningful number of pairs


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("reach", [1, 2])
def test_sparse_splash_grows_cells_and_still_finds_all(dim, reach):
    x = cloud(dim, 400, 5, splash=True)
    radius = 0.1
    grid = nb.make_grid(x, radius, reach)
    # the bounding box is ~2000 wide: cells of side radius/reach would need ~1e9-1e13 cells
    assert grid.cell > radius / reach
    assert grid.n_cells <= max(8 * x.shape[0], 1000)
    got = nb.neighbour_lists(x, radius, reach=reach)
    ref = nb.neighbour_lists_brute(x, radius)
    assert_same_lists(got, ref)
    assert len(ref[-1]) >= 1  # the far droplets found their neighbour


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("splash", [False, True])
def test_count_neighbours_consistent(dim, reach, splash):
    x = cloud(dim, 600, 9, splash=splash)
    radius = 0.12
    grid, order, start, keys = nb.build(x, radius, reach)
    xs = np.ascontiguousarray(x[order])
    counts = nb.count_neighbours(xs, start, grid.origin, grid.cell, grid.counts, reach, radius)
    ref = np.array([len(r) for r in nb.neighbour_lists_brute(x, radius)])
    np.testing.assert_array_equal(counts, ref[order])


def test_counting_sort_is_a_stable_permutation():
    rng = np.random.default_rng(2)
    n_cells = 37
    keys = rng.integers(0, n_cells, 5000).astype(np.int64)
    keys[:10] = 0  # empty and crowded cells
    keys[keys == 5] = 6
    order, start = nb.counting_sort(keys, n_cells)
    n = keys.size
    assert order.dtype == np.int64 and start.shape == (n_cells + 1,)
    np.testing.assert_array_equal(np.sort(order), np.arange(n))  # a permutation
    sk = keys[order]
    assert np.all(np.diff(sk) >= 0)  # sorted by cell
    # stable: within a cell, the original order
    same = np.diff(sk) == 0
    assert np.all(np.diff(order)[same] > 0)
    np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
    # cell_start consistent with the keys
    assert start[0] == 0 and start[-1] == n
    np.testing.assert_array_equal(np.diff(start), np.bincount(keys, minlength=n_cells))
    for c in range(n_cells):
        assert np.all(keys[order[start[c] : start[c + 1]]] == c)
    assert start[6] - start[5] == 0  # the emptied cell


@pytest.mark.parametrize("dim", [2, 3])
def test_build_cell_order_and_rows(dim):
    x = cloud(dim, 500, 4)
    radius = 0.1 if dim == 2 else 0.2
    grid, order, start, keys = nb.build(x, radius, reach=2)
    assert grid.cell == pytest.approx(radius / 2)
    # keys are the documented linear index ix + nx (iy + ny iz)
    idx = np.floor((x - grid.origin[:dim]) * (1.0 / grid.cell)).astype(np.int64)
    idx = np.minimum(idx, grid.counts[:dim] - 1)
    lin = idx[:, 0] + grid.counts[0] * idx[:, 1]
    if dim == 3:
        lin += grid.counts[0] * grid.counts[1] * idx[:, 2]
    np.testing.assert_array_equal(keys, lin)
    assert np.all(np.diff(keys[order]) >= 0)
    assert start[-1] == x.shape[0]


def test_cell_index_clamps_points_outside_the_grid():
    x = np.array([[-1.0, 0.5, 0.5], [5.0, 0.5, 0.5], [0.5, 0.5, 0.5]])
    origin = np.zeros(3)
    counts = np.array([4, 4, 4], dtype=np.int64)
    out = np.empty(3, dtype=np.int64)
    nb.cell_index(x, origin, 0.25, counts, out)
    assert out[0] == 0 + 4 * (2 + 4 * 2)
    assert out[1] == 3 + 4 * (2 + 4 * 2)
    assert out[2] == 2 + 4 * (2 + 4 * 2)


def test_identical_points_and_single_point():
    x = np.zeros((4, 3))
    x[3] = [1.0, 1.0, 1.0]
    got = nb.neighbour_lists(x, 0.5)
    assert_same_lists(got, nb.neighbour_lists_brute(x, 0.5))
    assert list(got[0]) == [1, 2] and len(got[3]) == 0
    one = nb.neighbour_lists(np.array([[0.3, 0.4]]), 0.1)
    assert len(one) == 1 and len(one[0]) == 0


@pytest.mark.parametrize("n_chunks", [0, 1, 2, 3, 7, 6000])
def test_chunked_counting_sort_equals_the_serial_one(n_chunks):
    """The parallel sort's chunks change nothing: the same stable order and cell starts
    as numpy's stable argsort, bit for bit, for any number of chunks (more chunks than
    keys included); n_chunks = 0 stands for the serial sort, which gives the same."""
    rng = np.random.default_rng(3)
    n_cells = 211
    keys = rng.integers(0, n_cells, 5003).astype(np.int64)
    keys[keys == 17] = 18  # an empty cell
    keys[keys == n_cells - 1] = 0  # the last cell empty
    if n_chunks:
        order, start = nb.counting_sort_chunked(keys, n_cells, n_chunks)
    else:
        order, start = nb.counting_sort_serial(keys, n_cells)
    np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
    np.testing.assert_array_equal(start, np.r_[0, np.cumsum(np.bincount(keys, minlength=n_cells))])
    assert start.shape == (n_cells + 1,) and start.flags.c_contiguous


@pytest.mark.parametrize("cells_per_key", [0.1, 2.4])
def test_counting_sort_takes_the_chunks_only_where_cells_are_fewer_than_half_the_keys(
    cells_per_key, monkeypatch
):
    """counting_sort: the chunked sort on a dense block (fewer cells than half the keys),
    the serial one in a mostly empty tank, with the same result (numpy's stable argsort)."""
    import numba

    rng = np.random.default_rng(5)
    n = nb.PARALLEL_SORT_MIN + 1000
    n_cells = int(cells_per_key * n)
    keys = rng.integers(0, n_cells, n).astype(np.int64)
    taken = []
    chunked, serial = nb.counting_sort_chunked, nb.counting_sort_serial
    monkeypatch.setattr(
        nb, "counting_sort_chunked", lambda *a: taken.append("chunked") or chunked(*a)
    )
    monkeypatch.setattr(nb, "counting_sort_serial", lambda *a: taken.append("serial") or serial(*a))
    keep = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        order, start = nb.counting_sort(keys, n_cells)
        threads = numba.get_num_threads()
    finally:
        numba.set_num_threads(keep)
    np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
    assert start[-1] == n
    dense = cells_per_key < 0.5
    assert taken == ["chunked" if dense and threads > 1 else "serial"]


@pytest.mark.parametrize("n_planes", [1, 2])
def test_mirror_ghosts_image_every_particle_within_a_support_and_the_corner(n_planes):
    # one plane: the images of the particles within one support of it; two planes: the
    # second mirrors the first's images too (the corner), built here particle by particle
    from fluid_sph.boundaries import SymmetryPlane, mirror_ghosts

    rng = np.random.default_rng(11)
    x = rng.uniform(0.0, 0.3, size=(400, 3))
    v = rng.normal(size=(400, 3))
    planes = (SymmetryPlane(1, 0.0, 1), SymmetryPlane(0, 0.0, 1))[:n_planes]
    support = 0.05
    src, xg, vg = mirror_ghosts(x, v, planes, support)
    pool = [(i, x[i], v[i]) for i in range(x.shape[0])]
    ref = []
    for pl in planes:
        new = []
        for i, p, u in pool:
            if pl.side * (p[pl.axis] - pl.position) < support:
                p, u = p.copy(), u.copy()
                p[pl.axis] = 2.0 * pl.position - p[pl.axis]
                u[pl.axis] = -u[pl.axis]
                new.append((i, p, u))
        ref += new
        pool += new
    assert src.tolist() == [i for i, _, _ in ref]
    assert np.array_equal(xg, np.array([p for _, p, _ in ref]))
    assert np.array_equal(vg, np.array([u for _, _, u in ref]))
    assert (n_planes == 2) == any(np.all(p[:2] < 0.0) for _, p, _ in ref)  # corner images


def test_take_is_numpys_gather_for_every_field_dtype():
    """take (float64 through its int64 view, int64, int8 through numpy, 2D rows) returns
    a[order] bit for bit, NaN payloads and signed zeros included, with a.dtype kept."""
    rng = np.random.default_rng(5)
    n = 1001
    order = rng.permutation(n).astype(np.int64)
    f = rng.standard_normal(n)
    f[[3, 7, 11]] = [np.nan, -0.0, np.inf]
    fields = [f, rng.integers(-(2**62), 2**62, n), rng.integers(0, 3, n).astype(np.int8),
              rng.standard_normal((n, 3))]  # fmt: skip
    for a in fields:
        got = nb.take(a, order)
        assert got.dtype == a.dtype and got.shape == a.shape
        np.testing.assert_array_equal(got.view(np.uint8), a[order].view(np.uint8))
