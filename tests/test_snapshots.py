"""Snapshot PNGs (fsi.snapshots): files written, slice selection, surface cut, time parsing."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from coupling.rigid import box_surface, rectangle_outline
from fsi.params import ParameterError
from fsi.snapshots import (
    median_spacing,
    slice_mask,
    slice_surface,
    snapshot_times,
    write_snapshot,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _lattice(lo, hi, dp):
    axes = [np.arange(a + 0.5 * dp, b, dp) for a, b in zip(lo, hi, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(lo))


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    w, h = struct.unpack(">II", data[16:24])
    return w, h


def _check_png(path, min_bytes=10_000, max_bytes=2_000_000):
    assert path.exists()
    size = path.stat().st_size
    assert min_bytes < size < max_bytes, size
    w, h = _png_size(path)
    assert 600 < w < 2000 and 300 < h < 2000, (w, h)


def _tank_2d(dp=0.01):
    fluid = _lattice([0.0, 0.0], [0.4, 0.3], dp)
    walls = np.concatenate(
        [
            _lattice([-2 * dp, -2 * dp], [1.6 + 2 * dp, 0.0], dp),
            _lattice([-2 * dp, 0.0], [0.0, 0.75], dp),
            _lattice([1.6, 0.0], [1.6 + 2 * dp, 0.75], dp),
        ]
    )
    x = np.concatenate([fluid, walls])
    kind = np.r_[np.zeros(len(fluid), int), np.ones(len(walls), int)]
    return x, kind


def _tank_3d(dp=0.02):
    fluid = np.concatenate(
        [
            _lattice([0.0, -0.3, 0.0], [0.4, 0.3, 0.3], dp),
            _lattice([0.4, -0.3, 0.0], [1.6, 0.3, 0.02], dp),
        ]
    )
    walls = np.concatenate(
        [
            _lattice([-2 * dp, -0.3 - 2 * dp, -2 * dp], [1.6 + 2 * dp, 0.3 + 2 * dp, 0.0], dp),
            _lattice([-2 * dp, -0.3 - 2 * dp, 0.0], [0.0, 0.3 + 2 * dp, 0.75], dp),
        ]
    )
    x = np.concatenate([fluid, walls])
    kind = np.r_[np.zeros(len(fluid), int), np.ones(len(walls), int)]
    return x, kind


# ---------------------------------------------------------------------------------- PNGs


def test_snapshot_2d_with_column(tmp_path):
    x, kind = _tank_2d()
    speed = np.where(kind == 0, 2.0 * x[:, 0], 0.0)  # linear speed field, m/s
    speed[3] = np.nan  # drawn grey, no failure
    nodes, segs = rectangle_outline([0.9, 0.0], [1.02, 0.75], 3, 10)
    vm = 1e4 * (0.75 - nodes[segs].mean(axis=1)[:, 1])  # per segment, Pa
    p = write_snapshot(
        tmp_path / "sub" / "snap_2d.png",
        x,
        speed,
        dim=2,
        kind=kind,
        t=0.5,
        surface=(nodes, segs),
        surface_values=vm,
    )
    assert p == tmp_path / "sub" / "snap_2d.png"
    _check_png(p)
    # velocities (N, 2) are reduced to their magnitude; rigid structure in grey
    v = np.zeros((len(x), 2))
    v[:, 0] = speed
    p2 = write_snapshot(tmp_path / "v.png", x, v, dim=2, kind=kind, surface=(nodes, segs))
    _check_png(p2)


@pytest.mark.parametrize("view", ["auto", "slice", "top"])
def test_snapshot_3d_views(tmp_path, view):
    x, kind = _tank_3d()
    speed = np.where(kind == 0, 2.0 * x[:, 0], 0.0)
    nodes, segs = box_surface([0.9, -0.06, 0.0], [1.02, 0.06, 0.75], [3, 3, 15])
    vm_nodes = 1e4 * (0.75 - nodes[:, 2])  # per node, Pa
    p = write_snapshot(
        tmp_path / f"snap_{view}.png",
        x,
        speed,
        dim=3,
        kind=kind,
        t=0.25,
        surface=(nodes, segs),
        surface_values=vm_nodes,
        view=view,
        slice_axis=1,
        slice_at=0.0,
    )
    _check_png(p)


def test_snapshot_3d_empty_slice_and_rigid(tmp_path):
    x, kind = _tank_3d()
    p = write_snapshot(
        tmp_path / "empty.png",
        x,
        np.full(len(x), np.nan),  # every value NaN: grey, default colour range
        dim=3,
        kind=kind,
        surface=box_surface([0.9, -0.06, 0.0], [1.02, 0.06, 0.75], [3, 3, 15]),
        slice_at=5.0,  # outside the tank: "no particles in the slice"
        quantity="pressure",
        unit="Pa",
    )
    _check_png(p, min_bytes=5_000)
    # no particles at all
    p = write_snapshot(tmp_path / "none.png", np.zeros((0, 3)), np.zeros(0), dim=3)
    _check_png(p, min_bytes=5_000)


def test_snapshot_bad_input(tmp_path):
    x, kind = _tank_2d()
    with pytest.raises(ValueError, match="values"):
        write_snapshot(tmp_path / "a.png", x, np.zeros(3), dim=2)
    with pytest.raises(ValueError, match="view"):
        write_snapshot(tmp_path / "a.png", x, np.zeros(len(x)), dim=2, view="side")
    with pytest.raises(ValueError, match="segments"):
        nodes, segs = box_surface([0, 0, 0], [1, 1, 1], [1, 1, 1])
        write_snapshot(
            tmp_path / "a.png", np.zeros((4, 3)), np.zeros(4), dim=3, surface=(nodes, segs[:, :2])
        )


def test_snapshot_large_is_small(tmp_path):
    """2e5 particles in 3D: a PNG under the 2 MB budget (rasterised scatter; the time is
    measured by hand, see fsi/snapshots.py, not asserted here)."""
    rng = np.random.default_rng(0)
    dp = 0.008
    x = _lattice([0.0, -0.3, 0.0], [1.0, 0.3, 0.3], dp)
    x += rng.normal(0.0, 0.1 * dp, x.shape)
    assert len(x) > 150_000
    speed = 2.0 * x[:, 0] + x[:, 2]
    p = write_snapshot(tmp_path / "big.png", x, speed, dim=3, t=1.0)
    _check_png(p)


# ---------------------------------------------------------------------------------- slice


def test_slice_mask_picks_the_expected_layers():
    dp = 0.02
    x = _tank_3d(dp)[0]
    # lattice planes at y = +-0.01, +-0.03, ...: a slab 1.5 dp thick around y = 0 holds the
    # two planes y = +-dp/2, nothing else
    m = slice_mask(x, 1, 0.0, 1.5 * dp)
    ys = np.unique(np.round(x[m, 1], 9))
    np.testing.assert_allclose(ys, [-0.01, 0.01])
    expected = np.isclose(np.abs(x[:, 1]), 0.01)
    np.testing.assert_array_equal(m, expected)
    # a slab on a lattice plane with width dp holds that plane only (its edges at +-dp/2 are
    # between planes), with width 2 dp exactly three planes (the edges touch the outer ones)
    m1 = slice_mask(x, 1, 0.03, dp)
    np.testing.assert_array_equal(m1, np.isclose(x[:, 1], 0.03))
    m3 = slice_mask(x, 1, 0.03, 2 * dp)
    np.testing.assert_array_equal(
        m3, np.isclose(x[:, 1], 0.01) | np.isclose(x[:, 1], 0.03) | np.isclose(x[:, 1], 0.05)
    )
    # along x and z too; nothing outside the tank
    mz = slice_mask(x, 2, 0.15, 0.5 * dp)
    assert np.all(np.isclose(x[mz, 2], 0.15)) and mz.sum() > 0
    assert not slice_mask(x, 0, 5.0, dp).any()
    with pytest.raises(ValueError, match="width"):
        slice_mask(x, 1, 0.0, 0.0)
    with pytest.raises(ValueError, match="axis"):
        slice_mask(x, 3, 0.0, dp)


def test_slice_surface_cuts_the_box_outline():
    lo, hi = np.array([0.9, -0.06, 0.0]), np.array([1.02, 0.06, 0.75])
    nodes, segs = box_surface(lo, hi, [3, 3, 15])
    for at in (0.0, 0.013):  # node planes at y = +-0.02, +-0.06: both cut through quads
        lines, owner, vals = slice_surface(nodes, segs, 1, at, node_values=nodes[:, 2])
        assert np.allclose(lines[:, :, 1], at)
        # the cut is the rectangle outline x in [0.9, 1.02], z in [0, 0.75]: its perimeter
        length = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1).sum()
        assert length == pytest.approx(2 * (0.12 + 0.75), rel=1e-12)
        # interpolated node values (here z) are the mean z of each line
        np.testing.assert_allclose(vals, lines[:, :, 2].mean(axis=1), atol=1e-12)
        assert owner.shape == (len(lines),)
    # a plane through a node layer (n_y = 2: nodes at y = 0) is cut once, not twice
    nodes2, segs2 = box_surface(lo, hi, [3, 2, 15])
    lines, _, _ = slice_surface(nodes2, segs2, 1, 0.0)
    length = np.linalg.norm(lines[:, 1] - lines[:, 0], axis=1).sum()
    assert length == pytest.approx(2 * (0.12 + 0.75), rel=1e-12)
    # a plane that misses the box
    lines, owner, vals = slice_surface(nodes, segs, 1, 1.0)
    assert lines.shape == (0, 2, 3) and owner.size == 0 and vals is None


def test_median_spacing():
    x = _lattice([0.0, 0.0, 0.0], [0.4, 0.3, 0.2], 0.01)
    assert median_spacing(x) == pytest.approx(0.01, rel=1e-9)
    # a few far-away points do not spoil it
    x2 = np.concatenate([x, [[50.0, 50.0, 50.0], [-20.0, 3.0, 1.0]]])
    assert median_spacing(x2) == pytest.approx(0.01, rel=1e-9)
    x2d = _lattice([0.0, 0.0], [1.0, 0.5], 0.02)
    assert median_spacing(x2d) == pytest.approx(0.02, rel=1e-9)
    assert np.isnan(median_spacing(np.zeros((1, 3))))


# ---------------------------------------------------------------------------------- times


def test_snapshot_times_parsing():
    assert snapshot_times(2.0, "") == [0.5, 1.0, 1.5, 2.0]
    assert snapshot_times(2.0, None) == [0.5, 1.0, 1.5, 2.0]
    assert snapshot_times(3.0, "0.2,0.4,1.1") == [0.2, 0.4, 1.1]
    assert snapshot_times(3.0, " 1.1, 0.2 ,0.2 ") == [0.2, 1.1]
    assert snapshot_times(3.0, "0,3") == [0.0, 3.0]
    assert snapshot_times(3.0, [0.5, 1.5]) == [0.5, 1.5]
    assert snapshot_times(3.0, 0.5) == [0.5]
    assert snapshot_times(3.0, "none") == []


@pytest.mark.parametrize(
    "spec, match",
    [
        ("0.2,abc", "'abc'.*not a number"),
        ("0.2,5", r"'5'.*outside \[0, 3\]"),
        ("-0.1", "outside"),
        ("nan", "outside"),
        (",", "not valid"),
        ([0.1, "x"], "not a number"),
    ],
)
def test_snapshot_times_bad_input(spec, match):
    with pytest.raises(ParameterError, match="snapshot_times") as err:
        snapshot_times(3.0, spec)
    assert err.match(match)
    assert "comma-separated times" in str(err.value)
    assert isinstance(err.value, ValueError)


def test_snapshot_times_bad_t_end():
    with pytest.raises(ValueError, match="t_end"):
        snapshot_times(0.0, "")
