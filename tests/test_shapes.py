"""Rigid column surfaces (coupling.shapes): outlines, outward normals, closed prisms, errors.

Pure numpy; no DOLFINx. Tolerances are round-off: every quantity is a sum of at most a few
hundred terms of the size of the total, so 1e-12 relative is ~1e4 ulps of margin.
"""

import math

import numpy as np
import pytest

from coupling.rigid import segment_areas, segment_normals
from coupling.shapes import (
    column_surface,
    layer_count,
    prism_surface,
    section_polygon,
    section_properties,
)

RTOL = 1e-12  # round-off, see module docstring
CENTER = (1.3, -0.4)


def _signed_area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def _perimeter(p):
    return np.sum(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1))


def test_layer_counts_of_the_paper():
    # 0.4 / 0.03 = 13.3 -> 13 layers (12 x 13 = 156 cylinder elements); 0.75 / 0.04 = 18.75 -> 19
    assert layer_count(0.4, 0.03) == 13
    assert layer_count(0.75, 0.04) == 19
    assert layer_count(0.12, 0.04) == 3  # 0.12 / 0.04 is 2.9999999999999996 in floating point
    assert layer_count(0.01, 0.04) == 1  # never zero
    assert layer_count(0.5, 0.2) == 3  # half rounds up (2.5 -> 3), unlike Python's round()


@pytest.mark.parametrize("section", ["square", "diamond"])
def test_square_outlines(section):
    s, h = 0.12, 0.04
    p = section_polygon(section, CENTER, s, element_size=h)
    assert p.shape == (12, 2)  # 3 points per side, every 0.04 m
    d = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    np.testing.assert_allclose(d, s / 3, rtol=RTOL)
    np.testing.assert_allclose(_signed_area(p), s * s, rtol=RTOL)  # > 0: counter-clockwise
    np.testing.assert_allclose(p.mean(axis=0), CENTER, rtol=0, atol=RTOL * s)
    if section == "square":  # faces normal to x and y
        np.testing.assert_allclose(p.min(axis=0), np.subtract(CENTER, s / 2), rtol=RTOL)
        np.testing.assert_allclose(p.max(axis=0), np.add(CENTER, s / 2), rtol=RTOL)
    else:  # a vertex on -x (toward the flow), the diagonal s sqrt(2) along x
        i = int(np.argmin(p[:, 0]))
        np.testing.assert_allclose(p[i], [CENTER[0] - s / math.sqrt(2), CENTER[1]], rtol=RTOL)
        np.testing.assert_allclose(np.ptp(p[:, 0]), s * math.sqrt(2), rtol=RTOL)
        np.testing.assert_allclose(np.ptp(p[:, 1]), s * math.sqrt(2), rtol=RTOL)


def test_cylinder_outline():
    p = section_polygon("hollow-cylinder", CENTER, 0.12, inner_diameter=0.06, n_around=12)
    assert p.shape == (12, 2)
    np.testing.assert_allclose(np.linalg.norm(p - CENTER, axis=1), 0.06, rtol=RTOL)
    # inscribed 12-gon: area 3 R^2 (0.955 of the circle), perimeter 24 R sin(pi/12)
    np.testing.assert_allclose(_signed_area(p), 3 * 0.06**2, rtol=RTOL)
    props = section_properties("hollow-cylinder", 0.12, inner_diameter=0.06, n_around=12)
    np.testing.assert_allclose(_signed_area(p), props["polygon_area_m2"], rtol=RTOL)
    np.testing.assert_allclose(_perimeter(p), props["polygon_perimeter_m"], rtol=RTOL)
    np.testing.assert_allclose(np.ptp(p[:, 1]), props["polygon_projected_width_m"], rtol=RTOL)


def test_section_properties():
    s = 0.12
    sq = section_properties("square", s)
    di = section_properties("diamond", s)
    cy = section_properties("hollow-cylinder", s, inner_diameter=0.06)
    assert sq["projected_width_m"] == s and sq["area_m2"] == pytest.approx(s * s, rel=RTOL)
    assert di["projected_width_m"] == pytest.approx(s * math.sqrt(2), rel=RTOL)
    assert di["area_m2"] == pytest.approx(s * s, rel=RTOL)
    assert cy["projected_width_m"] == s
    assert cy["area_m2"] == pytest.approx(math.pi * s * s / 4, rel=RTOL)
    assert cy["wall_area_m2"] == pytest.approx(math.pi * (s * s - 0.06**2) / 4, rel=RTOL)
    assert cy["perimeter_m"] == pytest.approx(math.pi * s, rel=RTOL)
    assert sq["perimeter_m"] == di["perimeter_m"] == pytest.approx(4 * s, rel=RTOL)


def _sections():
    return [
        section_polygon("square", CENTER, 0.12, element_size=0.04),
        section_polygon("diamond", CENTER, 0.12, element_size=0.03),
        section_polygon("hollow-cylinder", CENTER, 0.12, n_around=12),
        section_polygon("hollow-cylinder", CENTER, 0.12, n_around=14),
    ]


@pytest.mark.parametrize("k", range(4))
def test_prism_sides_point_outward(k):
    p = _sections()[k]
    z0, z1, nz = 0.1, 0.5, 7
    x, seg = prism_surface(p, z0, z1, nz)
    assert seg.shape == (p.shape[0] * nz, 4) and x.shape == (p.shape[0] * (nz + 1), 3)
    n = segment_normals(x, seg)
    a = segment_areas(x, seg)
    mid = x[seg].mean(axis=1)
    radial = mid[:, :2] - np.asarray(CENTER)
    # every side normal is horizontal and points away from the axis
    np.testing.assert_allclose(n[:, 2], 0.0, atol=RTOL)
    assert np.all(np.einsum("ij,ij->i", n[:, :2], radial) > 0)
    np.testing.assert_allclose(a.sum(), _perimeter(p) * (z1 - z0), rtol=RTOL)


@pytest.mark.parametrize("k", range(4))
def test_closed_prism(k):
    p = _sections()[k]
    z0, z1, nz = 0.1, 0.5, 7
    x, seg = prism_surface(p, z0, z1, nz, include_top=True, include_bottom=True)
    n = segment_normals(x, seg)
    a = segment_areas(x, seg)
    total = a.sum()
    # closed surface: sum of n dA vanishes (every face is planar, so n is exact on it)
    np.testing.assert_allclose((n * a[:, None]).sum(axis=0), 0.0, atol=RTOL * total)
    # divergence theorem: volume = 1/3 sum (x . n) dA = polygon area x height
    mid = x[seg].mean(axis=1)
    vol = np.sum(np.einsum("ij,ij->i", mid, n) * a) / 3.0
    np.testing.assert_allclose(vol, _signed_area(p) * (z1 - z0), rtol=RTOL)
    # caps: normals +z on top, -z at the bottom, each the polygon's area
    top = np.isclose(mid[:, 2], z1)
    bot = np.isclose(mid[:, 2], z0)
    np.testing.assert_allclose(n[top], [[0, 0, 1]] * top.sum(), atol=RTOL)
    np.testing.assert_allclose(n[bot], [[0, 0, -1]] * bot.sum(), atol=RTOL)
    np.testing.assert_allclose(a[top].sum(), _signed_area(p), rtol=RTOL)
    # watertight: every edge is shared by exactly two quads, walked in opposite directions
    edges = np.concatenate([seg[:, [i, (i + 1) % 4]] for i in range(4)])
    fwd = {tuple(e) for e in edges}
    assert len(fwd) == edges.shape[0]  # no directed edge twice (consistent orientation)
    assert all((b, a_) in fwd for a_, b in fwd)
    assert np.unique(seg).size == x.shape[0]  # no unused node


def test_square_cap_is_the_grid():
    # the square outline's cap is the 3 x 3 grid of the elastic mesh's top face
    p = section_polygon("square", (0.0, 0.0), 0.12, element_size=0.04)
    x, seg = prism_surface(p, 0.0, 1.0, 2, include_top=True)
    top = seg[np.isclose(x[seg][:, :, 2], 1.0).all(axis=1)]
    assert top.shape[0] == 9
    np.testing.assert_allclose(segment_areas(x, top), 0.04**2, rtol=RTOL)


def test_column_surface_layers():
    x, seg = column_surface(
        "hollow-cylinder", center=CENTER, size=0.12, height=0.4, element_size=0.03
    )
    assert seg.shape == (156, 4)  # 12 around x 13 layers: the paper's 156 elements
    np.testing.assert_allclose(np.unique(x[:, 2]), np.linspace(0.0, 0.4, 14), rtol=RTOL)


def test_errors_name_the_parameter():
    with pytest.raises(ValueError, match="section = 'circle'"):
        section_polygon("circle", CENTER, 0.1)
    with pytest.raises(ValueError, match=r"size = -0.1 .*\(0, inf\)"):
        section_polygon("square", CENTER, -0.1, element_size=0.04)
    with pytest.raises(ValueError, match="element_size = 0"):
        section_polygon("square", CENTER, 0.1, element_size=0)
    with pytest.raises(ValueError, match="element_size is required"):
        section_polygon("diamond", CENTER, 0.1)
    with pytest.raises(ValueError, match=r"inner_diameter = 0.12 .*\(0, 0.12\)"):
        section_polygon("hollow-cylinder", CENTER, 0.12, inner_diameter=0.12)
    with pytest.raises(ValueError, match="n_around = 2"):
        section_polygon("hollow-cylinder", CENTER, 0.12, n_around=2)
    with pytest.raises(ValueError, match="center"):
        section_polygon("square", (0.0,), 0.12, element_size=0.04)
    with pytest.raises(ValueError, match="section = 'hex'"):
        section_properties("hex", 0.1)
    with pytest.raises(ValueError, match="size = nan"):
        section_properties("square", float("nan"))
    with pytest.raises(ValueError, match="inner_diameter = 0.2"):
        section_properties("hollow-cylinder", 0.1, inner_diameter=0.2)
    p = section_polygon("square", CENTER, 0.12, element_size=0.04)
    with pytest.raises(ValueError, match="counter-clockwise"):
        prism_surface(p[::-1], 0.0, 1.0, 2)
    with pytest.raises(ValueError, match="z1 = 0.0 must exceed z0 = 1.0"):
        prism_surface(p, 1.0, 0.0, 2)
    with pytest.raises(ValueError, match="nz = 0"):
        prism_surface(p, 0.0, 1.0, 0)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    prism_surface(tri, 0.0, 1.0, 1)  # sides of an odd polygon are fine
    with pytest.raises(ValueError, match="k = 3 .*even"):
        prism_surface(tri, 0.0, 1.0, 1, include_top=True)
    star = np.array([[1, 0], [0.1, 0.1], [0, 1], [-0.1, 0.1], [-1, 0], [-0.1, -0.1]])
    with pytest.raises(ValueError, match="cap folds"):
        prism_surface(star, 0.0, 1.0, 1, include_top=True)
    with pytest.raises(ValueError, match="height = 0"):
        column_surface("square", height=0, element_size=0.04)
