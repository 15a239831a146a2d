"""Tests of coupling.contact: penalty node-to-surface contact (paper section 3, eqs 21-33).

Geometry conventions (coupling.protocols): a 2D segment (a, b) has outward normal
(t_y, -t_x), so a flat plate wetted from above lists its top nodes right to left; a 3D quad
(n0, n1, n2, n3) has outward normal along (x1 - x0) x (x3 - x0), counter-clockwise seen
from the fluid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from coupling import contact as contact_mod
from coupling import contact_kernels as ck
from coupling.contact import (
    ContactResult,
    ContactSettings,
    PenaltyContact,
    check_initial_overlap,
)
from coupling.protocols import SurfaceTopology

DX = 0.02  # particle spacing, m
THICK = 0.5 * DX  # default contact thickness, m
DT = 1e-4  # dt_c, s
RHO_F = 1000.0  # kg/m^3
G = 9.81  # m/s^2


# ------------------------------------------------------------------------------------------
# geometry helpers
# ------------------------------------------------------------------------------------------


def plate_2d(n_seg=10, length=0.2, heights=None, m2=7.8):
    """Polyline y = heights(x) from x = 0 to length, wetted from above (segments right->left)."""
    xs = np.linspace(0.0, length, n_seg + 1)
    ys = np.zeros_like(xs) if heights is None else np.asarray(heights, dtype=float)
    xn = np.c_[xs, ys]
    seg = np.c_[np.arange(1, n_seg + 1), np.arange(0, n_seg)]
    return xn, SurfaceTopology(seg, np.full(n_seg, m2), n_seg + 1, name="plate")


def plate_3d(n=5, length=0.1, heights=None, m2=0.16):
    """Heightfield z = heights on an (n+1)^2 node grid, quads counter-clockwise from above."""
    xs = np.linspace(0.0, length, n + 1)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    gz = np.zeros_like(gx) if heights is None else np.asarray(heights, dtype=float)
    xn = np.c_[gx.ravel(), gy.ravel(), gz.ravel()]

    def nid(i, j):
        return i * (n + 1) + j

    seg = np.array(
        [
            [nid(i, j), nid(i + 1, j), nid(i + 1, j + 1), nid(i, j + 1)]
            for i in range(n)
            for j in range(n)
        ]
    )
    return xn, SurfaceTopology(seg, np.full(n * n, m2), (n + 1) ** 2, name="plate")


def bilinear(X, xi, eta):
    """r(xi, eta) of the quad X (4, 3) for arrays xi, eta of the same shape."""
    n = [
        0.25 * (1 - xi) * (1 - eta),
        0.25 * (1 + xi) * (1 - eta),
        0.25 * (1 + xi) * (1 + eta),
        0.25 * (1 - xi) * (1 + eta),
    ]
    return sum(n[a][..., None] * X[a] for a in range(4))


def random_warped_quad(rng, size=1.0, warp=0.25):
    """A non-planar, non-parallelogram quad with a consistent orientation."""
    while True:
        base = 0.5 * size * np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
        X = base + warp * size * rng.uniform(-1, 1, (4, 3))
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        X = X @ q.T + rng.uniform(-1, 1, 3)
        # reject folded quads: r_xi x r_eta must keep its direction over the square
        ok = True
        s = np.linspace(-1, 1, 5)
        n_ref = None
        for a in s:
            for b in s:
                rx = 0.25 * ((X[1] - X[0]) * (1 - b) + (X[2] - X[3]) * (1 + b))
                ry = 0.25 * ((X[3] - X[0]) * (1 - a) + (X[2] - X[1]) * (1 + a))
                m = np.cross(rx, ry)
                n_ref = m if n_ref is None else n_ref
                ok &= float(m @ n_ref) > 0.2 * float(n_ref @ n_ref)
        if ok:
            return X


def brute_quad(p, X, levels=5, n=61):
    """Closest point to p on quad X by nested dense sampling of the parametric square.

    Each level samples an n x n grid and zooms on +-2 cells around the best sample; after 5
    levels the parametric resolution is about 2 * (4/60)^4 / 60 ~ 7e-7.
    """
    lo = np.array([-1.0, -1.0])
    hi = np.array([1.0, 1.0])
    best = None
    for _ in range(levels):
        a = np.linspace(lo[0], hi[0], n)
        b = np.linspace(lo[1], hi[1], n)
        A, B = np.meshgrid(a, b, indexing="ij")
        d = np.linalg.norm(bilinear(X, A, B) - p, axis=-1)
        k = np.unravel_index(np.argmin(d), d.shape)
        best = (float(d[k]), float(A[k]), float(B[k]))
        h = (hi - lo) / (n - 1)
        c = np.array([best[1], best[2]])
        lo = np.maximum(c - 2 * h, -1.0)
        hi = np.minimum(c + 2 * h, 1.0)
    return best


# ------------------------------------------------------------------------------------------
# settings
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw,name",
    [
        ({"thickness": 0.0}, "thickness"),
        ({"thickness": -0.01}, "thickness"),
        ({"thickness": float("nan")}, "thickness"),
        ({"dt_c": 0.0}, "dt_c"),
        ({"dt_c": -1e-4}, "dt_c"),
        ({"slsfac": 0.0}, "slsfac"),
        ({"slsfac": -0.1}, "slsfac"),
        ({"sfs": 0.0}, "sfs"),
        ({"sfm": -1.0}, "sfm"),
        ({"band_below": 0.0}, "band_below"),
        ({"search_factor": 0.5}, "search_factor"),
        ({"newton_tol": 0.0}, "newton_tol"),
        ({"newton_max_iter": 0}, "newton_max_iter"),
        ({"ls_iterations": -1}, "ls_iterations"),
        ({"thickness": "thick"}, "thickness"),
    ],
)
def test_settings_reject_bad_values(kw, name):
    args = {"thickness": THICK, "dt_c": DT} | kw
    with pytest.raises(ValueError) as err:
        ContactSettings(**args)
    msg = str(err.value)
    assert f"ContactSettings.{name}" in msg
    assert repr(kw[name]) in msg
    assert "range" in msg


def test_settings_defaults_and_stiffness():
    s = ContactSettings.from_spacing(DX, DT)
    assert s.thickness == pytest.approx(0.5 * DX)
    assert s.band_below == s.thickness
    assert (s.slsfac, s.sfs, s.sfm, s.ls_iterations) == (0.1, 1.0, 1.0, 3)
    assert s.k_factor == pytest.approx(0.5 * 0.1 / DT**2)
    xn, topo = plate_2d(m2=3.0)
    c = PenaltyContact(topo, s)
    m1 = 0.4
    # eq 33: k = 0.5 SLSFAC SF m1 m2 / (m1 + m2) / dt_c^2
    assert c.stiffness(m1, 0) == pytest.approx(0.5 * 0.1 * (m1 * 3.0 / (m1 + 3.0)) / DT**2)
    # penalty spring time scale: 2 sqrt(m_eff / k) = 2 dt_c / sqrt(0.05)
    assert c.stable_dt() == pytest.approx(2.0 * DT / math.sqrt(0.05))
    c.update_dt_c(2 * DT)
    assert c.settings.dt_c == 2 * DT
    assert c.stable_dt() == pytest.approx(4.0 * DT / math.sqrt(0.05))
    with pytest.raises(ValueError, match="dt_c"):
        c.update_dt_c(-1.0)


# ------------------------------------------------------------------------------------------
# projection (eqs 21-30) against brute force
# ------------------------------------------------------------------------------------------


def brute_line(p, a, b, levels=4, n=2001):
    """Closest point to p on segment a -> b by nested dense sampling of xi in [-1, 1]."""
    lo, hi = -1.0, 1.0
    for _ in range(levels):
        t = np.linspace(lo, hi, n)
        dd = np.linalg.norm(0.5 * (1 - t)[:, None] * a + 0.5 * (1 + t)[:, None] * b - p, axis=1)
        j = int(np.argmin(dd))
        best = (float(dd[j]), float(t[j]))
        h = (hi - lo) / (n - 1)
        lo, hi = max(t[j] - 2 * h, -1.0), min(t[j] + 2 * h, 1.0)
    return best


def test_segment_projection_matches_brute_force():
    """2D closed form vs nested dense sampling of random segments: |d - d_bf| <= 1e-9."""
    rng = np.random.default_rng(1)
    m = 60
    xn = rng.uniform(-1, 1, (2 * m, 2))
    seg = np.arange(2 * m).reshape(m, 2)
    pts = np.empty((m, 2))
    for k in range(m):
        a, b = xn[seg[k]]
        u = rng.uniform(-0.6, 1.6)  # some project outside the segment
        pts[k] = a + u * (b - a) + rng.uniform(-0.5, 0.5, 2)
    d, s, xi, r, n, inside = ck.closest_points(pts, np.arange(m), xn, seg, 3, 1e-12, 25)
    for k in range(m):
        a, b = xn[seg[k]]
        dbf, tbf = brute_line(pts[k], a, b)
        assert d[k] <= dbf + 1e-12
        assert dbf - d[k] <= 1e-9
        assert abs(xi[k, 0] - tbf) <= 1e-6
        # normal convention: (t_y, -t_x)
        tt = (b - a) / np.linalg.norm(b - a)
        np.testing.assert_allclose(n[k], [tt[1], -tt[0]], atol=1e-14)
        assert s[k] == pytest.approx(float(n[k] @ (pts[k] - r[k])), abs=1e-14)
        assert inside[k] == (-1 < xi[k, 0] < 1)


def test_quad_projection_matches_brute_force():
    """Newton (3 LS + NR, clamped, edge fall-back) vs nested dense sampling on warped quads.

    Tolerances (quad size 1): distance within 1e-9 and never worse than the best sample
    (+1e-12); contact point within 1e-4 in parametric coordinates.
    """
    rng = np.random.default_rng(7)
    m = 150
    quads = [random_warped_quad(rng) for _ in range(m)]
    xn = np.concatenate(quads)
    seg = np.arange(4 * m).reshape(m, 4)
    pts = np.empty((m, 3))
    for k, X in enumerate(quads):
        a, b = rng.uniform(-1.4, 1.4, 2)  # about a third project outside the quad
        r0 = bilinear(X, np.array(a), np.array(b))
        nrm = np.cross(X[1] - X[0], X[3] - X[0])
        nrm /= np.linalg.norm(nrm)
        pts[k] = r0 + rng.uniform(-0.3, 0.3) * nrm + 0.05 * rng.normal(size=3)
    d, s, xi, r, n, inside = ck.closest_points(pts, np.arange(m), xn, seg, 3, 1e-12, 25)
    n_inside = 0
    for k, X in enumerate(quads):
        dbf, abf, bbf = brute_quad(pts[k], X)
        assert d[k] <= dbf + 1e-12, k
        assert dbf - d[k] <= 1e-9, k
        assert abs(xi[k, 0] - abf) <= 1e-4 and abs(xi[k, 1] - bbf) <= 1e-4, k
        np.testing.assert_allclose(r[k], bilinear(X, xi[k, 0], xi[k, 1]), atol=1e-12)
        if inside[k]:
            n_inside += 1
            # eqs 26-27 hold at an interior contact point, and g is along the normal
            rx = 0.25 * ((X[1] - X[0]) * (1 - xi[k, 1]) + (X[2] - X[3]) * (1 + xi[k, 1]))
            ry = 0.25 * ((X[3] - X[0]) * (1 - xi[k, 0]) + (X[2] - X[1]) * (1 + xi[k, 0]))
            g = pts[k] - r[k]
            assert abs(rx @ g) <= 1e-10 and abs(ry @ g) <= 1e-10
            assert abs(abs(s[k]) - d[k]) <= 1e-10
            m_ = np.cross(rx, ry)
            np.testing.assert_allclose(n[k], m_ / np.linalg.norm(m_), atol=1e-12)
    assert 30 < n_inside < m - 30  # both interior and edge/vertex cases were exercised


def test_quad_normal_orientation():
    X = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    pts = np.array([[0.3, 0.6, 0.2], [0.3, 0.6, -0.2]])
    d, s, xi, r, n, inside = ck.closest_points(
        pts, np.zeros(2, np.int64), X, np.arange(4)[None], 3, 1e-12, 25
    )
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(s, [0.2, -0.2], atol=1e-15)
    np.testing.assert_allclose(xi, [[-0.4, 0.2], [-0.4, 0.2]], atol=1e-12)
    assert inside.all()


# ------------------------------------------------------------------------------------------
# force direction and magnitude (eqs 31-33), reaction through the shape functions
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("depth", [0.002, 0.012])  # in front of / behind the surface
def test_force_direction_and_magnitude_2d(depth):
    ang = 0.4
    tang = np.array([math.cos(ang), math.sin(ang)])
    a = np.array([0.3, -0.1])
    b = a + 0.05 * tang
    n_out = np.array([tang[1], -tang[0]])
    xn = np.array([a, b])
    topo = SurfaceTopology([[0, 1]], [2.0], 2)
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    xi0 = 0.3
    r0 = 0.5 * (1 - xi0) * a + 0.5 * (1 + xi0) * b
    p = r0 + (THICK - depth) * n_out  # l = -depth
    m1 = 0.4
    res = c.compute(p[None], m1, xn)
    assert res.n_contacts == 1
    k = 0.05 * (m1 * 2.0 / (m1 + 2.0)) / DT**2
    f = res.particle_forces[0]
    np.testing.assert_allclose(f, depth * k * n_out, rtol=1e-10)  # f = -l k n
    assert res.penetration[0] == pytest.approx(-depth, abs=1e-14)
    assert res.max_penetration == pytest.approx(depth, abs=1e-14)
    assert res.xi[0, 0] == pytest.approx(xi0, abs=1e-12)
    assert res.segment[0] == 0 and res.stiffness[0] == pytest.approx(k)
    np.testing.assert_allclose(res.node_forces[0], -0.5 * (1 - xi0) * f, rtol=1e-12)
    np.testing.assert_allclose(res.node_forces[1], -0.5 * (1 + xi0) * f, rtol=1e-12)
    np.testing.assert_allclose(res.total_force, -f, rtol=1e-12)
    assert res.potential_energy == pytest.approx(0.5 * k * depth**2)


@pytest.mark.parametrize("depth", [0.002, 0.015])
def test_force_direction_and_magnitude_3d(depth):
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    X = 0.04 * np.array([[0, 0, 0], [1, 0, 0], [1.2, 1, 0], [0.1, 0.9, 0]], float) @ q.T
    n_out = np.cross(X[1] - X[0], X[3] - X[0])
    n_out /= np.linalg.norm(n_out)
    topo = SurfaceTopology([[0, 1, 2, 3]], [1.5], 4)
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    xi0, eta0 = 0.25, -0.4
    p = bilinear(X, np.array(xi0), np.array(eta0)) + (THICK - depth) * n_out
    m1 = 0.008
    res = c.compute(p[None], m1, X)
    assert res.n_contacts == 1
    k = 0.05 * (m1 * 1.5 / (m1 + 1.5)) / DT**2
    f = res.force[0]
    np.testing.assert_allclose(f, depth * k * n_out, rtol=1e-10)
    np.testing.assert_allclose(res.xi[0], [xi0, eta0], atol=1e-10)
    shape = 0.25 * np.array(
        [
            (1 - xi0) * (1 - eta0),
            (1 + xi0) * (1 - eta0),
            (1 + xi0) * (1 + eta0),
            (1 - xi0) * (1 + eta0),
        ]
    )
    np.testing.assert_allclose(res.node_forces, -shape[:, None] * f[None, :], rtol=1e-9, atol=1e-9)


def test_no_force_outside_thickness_and_far_particles():
    for xn, topo, dim in (plate_2d() + (2,), plate_3d() + (3,)):
        c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
        p = np.full((3, dim), 0.05)
        p[0, -1] = THICK * 1.0001  # just outside the contact thickness
        p[1, -1] = 5.0  # far away: outside the bucket grid
        p[2, -1] = -0.5  # far behind
        res = c.compute(p, 0.4, xn)
        assert res.n_contacts == 0 and res.max_penetration == 0.0
        assert np.all(res.particle_forces == 0.0) and np.all(res.node_forces == 0.0)
        offsets, _ = c.candidates(p, xn)
        assert offsets[2] - offsets[1] == 0  # the far particle visits no segment


def test_convex_corner_rounded_2d():
    """A node beyond a convex corner is pushed along g/|g| (rounded contact shell)."""
    sq = np.array([[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]], float)  # counter-clockwise
    topo = SurfaceTopology([[0, 1], [1, 2], [2, 3], [3, 0]], np.ones(4), 4, name="box")
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    d = 0.6 * THICK
    p = sq[2] + d * np.array([1.0, 1.0]) / math.sqrt(2.0)
    res = c.compute(p[None], 0.4, sq)
    assert res.n_contacts == 1 and res.kind[0] == ck.KIND_EDGE_FRONT
    k = 0.5 * 0.1 * (0.4 * 1.0 / (0.4 + 1.0)) / DT**2  # eq 33 by hand: m1 = 0.4, m2 = 1
    np.testing.assert_allclose(
        res.force[0], (THICK - d) * k * np.array([1, 1]) / math.sqrt(2), rtol=1e-12
    )
    # inside the box near a face: pushed out through the nearest face
    res = c.compute(np.array([[0.05, 0.097]]), 0.4, sq)
    assert res.n_contacts == 1 and res.kind[0] == ck.KIND_FACE
    np.testing.assert_allclose(res.normal[0], [0.0, 1.0], atol=1e-15)


# ------------------------------------------------------------------------------------------
# band rule: no pulling through a thin plate
# ------------------------------------------------------------------------------------------


def test_band_rule_thin_plate_2d():
    xn, topo = plate_2d()  # only the top face is wetted
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    p = np.array(
        [
            [0.05, -0.5 * THICK],  # slightly behind: pushed back up
            [0.05, -1.5 * THICK],  # deeper than band_below (= thickness): ignored
            [0.07, -0.05],  # the dry side of a 0.05 m plate: ignored
            [0.2 + THICK, -0.5 * THICK],  # beside and below the open edge: ignored
        ]
    )
    res = c.compute(p, 0.4, xn)
    assert list(res.particle_index) == [0]
    assert res.force[0, 1] > 0.0 and res.penetration[0] == pytest.approx(-1.5 * THICK)
    proj = c.project(p, xn)
    assert proj.kind[3] == ck.KIND_EDGE_EXCLUDED


def test_band_rule_two_sided_plate_3d():
    """A plate wetted on both faces: each particle is pushed out of the face it is nearest."""
    xn_top, topo_top = plate_3d(n=3, length=0.06)
    h = 0.05
    xn_bot = xn_top - np.array([0, 0, h])
    seg_bot = topo_top.segments[:, ::-1] + xn_top.shape[0]  # reversed: normal points down
    xn = np.vstack([xn_top, xn_bot])
    topo = SurfaceTopology(
        np.vstack([topo_top.segments, seg_bot]), np.full(18, 0.1), xn.shape[0], name="slab"
    )
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    p = np.array([[0.03, 0.03, 0.004], [0.03, 0.03, -h - 0.004], [0.03, 0.03, -0.5 * h]])
    res = c.compute(p, 0.008, xn)
    assert list(res.particle_index) == [0, 1]
    assert res.force[0, 2] > 0 and res.force[1, 2] < 0
    np.testing.assert_allclose(res.force[:, :2], 0.0, atol=1e-9)


# ------------------------------------------------------------------------------------------
# conservation and the bucket search on random configurations
# ------------------------------------------------------------------------------------------


def random_config(dim, rng, n_particles=3000):
    if dim == 2:
        n_seg = 40
        xs = np.linspace(0, 0.4, n_seg + 1)
        xn, topo = plate_2d(n_seg, 0.4, 0.01 * np.sin(20 * xs) + 0.003 * rng.normal(size=xs.size))
        topo = SurfaceTopology(topo.segments, rng.uniform(0.5, 5.0, n_seg), topo.n_nodes)
        lo, hi = np.array([-0.02, -0.03]), np.array([0.42, 0.03])
    else:
        n = 10
        xs = np.linspace(0, 0.2, n + 1)
        gx, gy = np.meshgrid(xs, xs, indexing="ij")
        hz = 0.01 * np.sin(25 * gx) * np.cos(18 * gy) + 0.003 * rng.normal(size=gx.shape)
        xn, topo = plate_3d(n, 0.2, hz)  # warped quads
        topo = SurfaceTopology(topo.segments, rng.uniform(0.05, 0.5, n * n), topo.n_nodes)
        lo, hi = np.array([-0.02, -0.02, -0.03]), np.array([0.22, 0.22, 0.03])
    xp = rng.uniform(lo, hi, (n_particles, dim))
    m1 = rng.uniform(0.5, 2.0, n_particles) * RHO_F * DX**dim
    return xp, m1, xn, topo


@pytest.mark.parametrize("dim", [2, 3])
def test_action_equals_reaction(dim):
    rng = np.random.default_rng(11 + dim)
    xp, m1, xn, topo = random_config(dim, rng)
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    res = c.compute(xp, m1, xn)
    assert res.n_contacts > 200
    fp = res.particle_forces.sum(axis=0)
    fn = res.node_forces.sum(axis=0)
    scale = np.abs(res.force).sum()
    assert np.all(np.abs(fp + fn) <= 1e-12 * scale)
    np.testing.assert_allclose(res.total_force, fn)
    assert np.all(res.penetration < 0) and np.all(res.penetration > -2 * THICK)
    assert np.all(np.isin(res.kind, [ck.KIND_FACE, ck.KIND_EDGE_FRONT, ck.KIND_EDGE_BEHIND]))
    # each force against one built by hand: k from eq 33 with the particle's and the segment's
    # masses, the gap from a brute-force closest point (nested sampling, independent of the
    # contact code), f = (thickness - gap) k along (particle - closest point)
    front = np.flatnonzero(res.kind == ck.KIND_FACE)[:25]
    assert front.size == 25
    for c_i in front:
        i, sgm = int(res.particle_index[c_i]), int(res.segment[c_i])
        m2 = float(topo.segment_mass[sgm])
        k = 0.5 * 0.1 * m1[i] * m2 / (m1[i] + m2) / DT**2
        p = xp[i]
        if dim == 2:
            # the nearest segment of the whole polyline, found by brute force
            best = min(
                (brute_line(p, xn[a], xn[b])[0], j, brute_line(p, xn[a], xn[b])[1])
                for j, (a, b) in enumerate(topo.segments)
            )
            dist, j, t = best
            assert j == sgm or abs(dist - abs(res.penetration[c_i] + THICK)) < 1e-9
            a, b = xn[topo.segments[j]]
            foot = 0.5 * (1 - t) * a + 0.5 * (1 + t) * b
        else:
            dist, xi, eta = brute_quad(p, xn[topo.segments[sgm]])
            foot = bilinear(xn[topo.segments[sgm]], np.array(xi), np.array(eta))
        side = np.sign(p[-1] - foot[-1])  # a heightfield wetted from above
        gap = side * dist
        # brute force resolves the gap to ~1e-9 m (2D) / ~1e-8 m (3D) of a 1e-2 m thickness
        tol = 1e-9 if dim == 2 else 2e-7
        np.testing.assert_allclose(
            np.linalg.norm(res.force[c_i]), k * (THICK - gap), rtol=0, atol=tol * k
        )
        if dist > 1e-4:  # direction: along the segment normal through the closest point
            u = side * (p - foot) / dist
            np.testing.assert_allclose(res.force[c_i] / np.linalg.norm(res.force[c_i]), u,
                                       atol=1e-4)  # fmt: skip


@pytest.mark.parametrize("dim", [2, 3])
def test_bucket_search_matches_all_pairs(dim):
    rng = np.random.default_rng(21 + dim)
    xp, m1, xn, topo = random_config(dim, rng)
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT, search_factor=1.2))
    # candidates = every segment whose inflated box holds the particle (numpy brute force)
    offsets, cand = c.candidates(xp, xn)
    corners = xn[topo.segments]
    R = c.settings.search_radius
    lo = corners.min(axis=1) - R
    hi = corners.max(axis=1) + R
    inbox = np.all((xp[:, None, :] >= lo[None]) & (xp[:, None, :] <= hi[None]), axis=2)
    for i in range(xp.shape[0]):
        assert list(cand[offsets[i] : offsets[i + 1]]) == list(np.flatnonzero(inbox[i])), i
    # the contacts themselves: bucket grid vs all particles x all segments
    grid = c.compute(xp, m1, xn)
    ref = c.compute(xp, m1, xn, brute_force=True)
    assert grid.n_contacts > 200
    np.testing.assert_array_equal(grid.particle_index, ref.particle_index)
    np.testing.assert_array_equal(grid.segment, ref.segment)
    np.testing.assert_array_equal(grid.force, ref.force)
    np.testing.assert_array_equal(grid.node_forces, ref.node_forces)
    pg = c.project(xp, xn)
    pr = c.project(xp, xn, brute_force=True)
    np.testing.assert_array_equal(pg.segment, pr.segment)
    np.testing.assert_array_equal(pg.kind, pr.kind)


@pytest.mark.parametrize("dim", [2, 3])
def test_parallel_kernel_matches_serial(dim, monkeypatch):
    rng = np.random.default_rng(31 + dim)
    xp, m1, xn, topo = random_config(dim, rng, 2000)
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    serial = c.compute(xp, m1, xn)
    monkeypatch.setattr(contact_mod, "PARALLEL_MIN_PARTICLES", 0)
    par = c.compute(xp, m1, xn)
    assert serial.n_contacts > 100
    np.testing.assert_array_equal(par.particle_index, serial.particle_index)
    np.testing.assert_array_equal(par.force, serial.force)
    np.testing.assert_array_equal(par.node_forces, serial.node_forces)


@pytest.mark.parametrize("dim", [2, 3])
def test_fluid_mask_and_index_array(dim):
    rng = np.random.default_rng(5)
    xp, m1, xn, topo = random_config(dim, rng, 500)
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    full = c.compute(xp, m1, xn)
    idx = np.arange(0, 500, 2)
    mask = np.zeros(500, bool)
    mask[idx] = True
    a = c.compute(xp, m1, xn, fluid=mask)
    b = c.compute(xp, m1, xn, fluid=idx)
    np.testing.assert_array_equal(a.particle_forces, b.particle_forces)
    assert np.all(a.particle_forces[~mask] == 0.0)
    np.testing.assert_array_equal(a.particle_forces[mask], full.particle_forces[mask])


# ------------------------------------------------------------------------------------------
# a particle dropped on a rigid plate (leap-frog, dt = dt_c)
# ------------------------------------------------------------------------------------------


def drop(contact, xn, x0, m1, steps, dt=DT):
    """Kick-drift-kick leap-frog with gravity and the penalty force; plate nodes fixed."""
    dim = x0.size
    gvec = np.zeros(dim)
    gvec[-1] = -G
    x = x0[None].astype(float).copy()
    v = np.zeros_like(x)

    def accel(x):
        res = contact.compute(x, m1, xn)
        return res.particle_forces[0] / m1 + gvec, res

    def energy(x, v, res):
        return 0.5 * m1 * float(v[0] @ v[0]) + m1 * G * x[0, -1] + res.potential_energy

    a, res = accel(x)
    e0 = energy(x, v, res)
    pen_max = 0.0
    e_max = e0
    for _ in range(steps):
        v += 0.5 * dt * a
        x += dt * v
        a, res = accel(x)
        v += 0.5 * dt * a
        pen_max = max(pen_max, res.max_penetration)
        e_max = max(e_max, energy(x, v, res))
    return pen_max, e0, energy(x, v, res), e_max, x[0]


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("where", ["face", "node"])
def test_drop_on_rigid_plate(dim, where):
    """Penetration bound and energy of a bouncing particle.

    Stiffness k from eq 33 with m_eff = m1 m2 / (m1 + m2); the particle (mass m1) on a rigid
    plate is a spring-mass system of frequency omega = sqrt(k / m1) (omega dt ~ 0.22). It
    reaches the contact shell at v = sqrt(2 g h0); the largest compression of the spring
    under gravity is a + sqrt(a^2 + b^2) <= 2a + b with a = m1 g / k (static) and
    b = v sqrt(m1 / k) (impact). We assert pen_max <= 1.1 (2a + b) and pen_max >= 0.8 b.
    Energy E = m1 |v|^2 / 2 + m1 g z + k l^2 / 2: after the bounce no gain beyond 1e-3 of
    the drop energy E_d = m1 g h0 (and no loss beyond 2 %); during the contact leap-frog's
    energy of a spring oscillates by at most (omega dt)^2 / 4 of the spring energy (~E_d).
    """
    h0 = 0.05
    if dim == 2:
        xn, topo = plate_2d(10, 0.2, m2=7800 * 0.05 * 0.02)
        xy = [0.09] if where == "face" else [0.1]
    else:
        xn, topo = plate_3d(5, 0.1, m2=7800 * 0.05 * 0.02**2)
        xy = [0.05, 0.05] if where == "face" else [0.04, 0.06]
    m1 = RHO_F * DX**dim
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    k = float(c.stiffness(m1, 0))
    x0 = np.array(xy + [THICK + h0])
    steps = int(2 * math.sqrt(2 * h0 / G) / DT)  # down and back up
    pen_max, e0, e_end, e_max, x_end = drop(c, xn, x0, m1, steps)
    a = m1 * G / k
    b = math.sqrt(2 * G * h0) * math.sqrt(m1 / k)
    assert 0.8 * b <= pen_max <= 1.1 * (2 * a + b)
    e_drop = m1 * G * h0
    assert e_end <= e0 + 1e-3 * e_drop
    omega_dt = math.sqrt(k / m1) * DT
    assert e_max <= e0 + 0.25 * omega_dt**2 * e_drop
    assert e_end >= e0 - 0.02 * e_drop
    assert x_end[-1] > THICK + 0.8 * h0  # it bounced back up
    np.testing.assert_allclose(x_end[:-1], xy, atol=1e-12)  # and straight


@pytest.mark.parametrize("dim", [2, 3])
def test_resting_particle_static_penetration(dim):
    """Released at rest on the shell: it oscillates between l = 0 and l = -2 m1 g / k."""
    if dim == 2:
        xn, topo = plate_2d(10, 0.2, m2=7.8)
        x0 = np.array([0.05, THICK])
    else:
        xn, topo = plate_3d(5, 0.1, m2=0.156)
        x0 = np.array([0.03, 0.05, THICK])
    m1 = RHO_F * DX**dim
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    static = m1 * G / float(c.stiffness(m1, 0))
    pen_max, e0, e_end, _, _ = drop(c, xn, x0, m1, 200)
    assert 1.9 * static <= pen_max <= 2.1 * static
    assert abs(e_end - e0) <= 1e-3 * m1 * G * static


# ------------------------------------------------------------------------------------------
# initial overlap and bad input
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_check_initial_overlap(dim):
    if dim == 2:
        xn, topo = plate_2d(10, 0.2)
        gx = np.arange(DX / 2, 0.2, DX)
        lat = np.array([[x, y] for x in gx for y in np.arange(DX / 2, 0.1, DX)])
    else:
        xn, topo = plate_3d(5, 0.1)
        g = np.arange(DX / 2, 0.1, DX)
        lat = np.array([[x, y, z] for x in g for y in g for z in np.arange(DX / 2, 0.06, DX)])
    check_initial_overlap(lat, xn, topo, THICK)  # a lattice at dx/2 from the wall is fine
    bad = lat.copy()
    bad[:, -1] -= 0.015  # the first layer now lies 5 mm inside the plate
    n_layer = int(np.sum(np.isclose(lat[:, -1], DX / 2)))
    with pytest.raises(ValueError) as err:
        check_initial_overlap(bad, xn, topo, THICK)
    msg = str(err.value)
    assert "overlaps the initial fluid" in msg and "'plate'" in msg
    # the first layer is 5 mm inside (l = -15 mm); the second, 15 mm above the wall, is clear
    assert f"{n_layer} particle(s)" in msg
    assert "penetration l = -0.015 m" in msg
    worst = int(msg.split("worst: particle ")[1].split()[0])
    assert np.isclose(bad[worst, -1], DX / 2 - 0.015)
    # particles that are not fluid are not checked
    ok = ~np.isclose(bad[:, -1], DX / 2 - 0.015)
    check_initial_overlap(bad, xn, topo, THICK, fluid=ok)
    with pytest.raises(ValueError, match="thickness"):
        check_initial_overlap(lat, xn, topo, 0.0)


def test_bad_input():
    xn, topo = plate_2d()
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    xp = np.array([[0.05, 0.005]])
    with pytest.raises(ValueError, match="x_particles must have shape"):
        c.compute(np.zeros((1, 3)), 0.4, xn)  # 3D particles on a 2D surface
    with pytest.raises(ValueError, match="x_particles must have shape"):
        c.compute(np.zeros(4), 0.4, xn)
    with pytest.raises(ValueError, match="x_nodes must have shape"):
        c.compute(xp, 0.4, xn[:-1])
    with pytest.raises(ValueError, match="x_nodes must have shape"):
        c.compute(xp, 0.4, np.zeros((xn.shape[0], 3)))
    with pytest.raises(ValueError, match="non-finite"):
        c.compute(np.array([[np.nan, 0.0]]), 0.4, xn)
    with pytest.raises(ValueError, match="m_particles must have shape"):
        c.compute(xp, np.ones(2), xn)
    with pytest.raises(ValueError, match="m_particles must be > 0"):
        c.compute(xp, 0.0, xn)
    with pytest.raises(ValueError, match="fluid mask must have shape"):
        c.compute(xp, 0.4, xn, fluid=np.ones(3, bool))
    with pytest.raises(ValueError, match="fluid indices"):
        c.compute(xp, 0.4, xn, fluid=np.array([1]))
    with pytest.raises(ValueError, match="fluid must be"):
        c.compute(xp, 0.4, xn, fluid=np.array([0.5]))
    with pytest.raises(ValueError, match="topology must have"):
        PenaltyContact(object(), c.settings)
    with pytest.raises(ValueError, match="settings must be"):
        PenaltyContact(topo, {"thickness": THICK})
    xn3, topo3 = plate_3d()
    c3 = PenaltyContact(topo3, ContactSettings.from_spacing(DX, DT))
    with pytest.raises(ValueError, match="x_particles must have shape"):
        c3.compute(xp, 0.4, xn3)
    # a non-fluid particle with a bad mass is not checked
    r = c.compute(np.array([[0.05, 0.005], [0.1, 0.005]]), np.array([0.4, -1.0]), xn, fluid=[0])
    assert isinstance(r, ContactResult) and r.n_contacts == 1


@pytest.mark.parametrize("dim", [2, 3])
def test_empty_inputs(dim):
    xn, topo = plate_2d() if dim == 2 else plate_3d()
    c = PenaltyContact(topo, ContactSettings.from_spacing(DX, DT))
    res = c.compute(np.zeros((0, dim)), np.zeros(0), xn)
    assert res.n_contacts == 0 and res.particle_forces.shape == (0, dim)
    np.testing.assert_array_equal(res.total_force, np.zeros(dim))
    p = np.full((2, dim), 0.05)
    p[:, -1] = 0.5 * THICK
    res = c.compute(p, 0.4, xn, fluid=[])
    assert res.n_contacts == 0
    assert c.compute(p, 0.4, xn).n_contacts == 2
