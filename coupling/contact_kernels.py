"""Numba kernels of the penalty node-to-surface contact (paper section 3, eqs 21-33).

Everything here works on bare arrays so that it can be compiled once (``cache=True``) and
called from :mod:`coupling.contact`, which holds the Python API, the checks and the rules
in prose. Slave nodes are fluid particles, master segments are the solid's wetted facets:
2-node lines in 2D, 4-node bilinear quadrilaterals in 3D. One compiled version serves both
dimensions: 2D points and nodes are handled as 3D ones with z = 0.

Orientation (``coupling.protocols``): the outward normal of segment (a, b) is
``(t_y, -t_x)``, ``t = (x_b - x_a)/|x_b - x_a|``; the outward normal of quad
(n0, n1, n2, n3) is along ``(x1 - x0) x (x3 - x0)``. The quad's parametric coordinates are
those of the bilinear element: n0 = (-1, -1), n1 = (1, -1), n2 = (1, 1), n3 = (-1, 1), so
``r_xi x r_eta`` at n0 is ``(x1 - x0) x (x3 - x0) / 4``, the protocol's orientation.

Kinds of closest feature (``KIND_*``), see :func:`nearest_segments`.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

KIND_NONE = 0  # no segment within the search radius (or not a fluid particle)
KIND_FACE = 1  # the node projects inside the segment (eqs 23-24 hold): eq 31 applies as is
KIND_EDGE_FRONT = 2  # closest point on an edge/vertex, node on the fluid side: rounded shell
KIND_EDGE_BEHIND = 3  # closest point on an edge/vertex, node behind, within 60 deg of -n
KIND_EDGE_EXCLUDED = 4  # closest point on an edge/vertex, node behind and beside: ignored

# A node behind the surface whose closest point is on an edge or a vertex counts only if
# -n.g >= EDGE_BEHIND_COS * |g| (within 60 degrees of the inward normal), see the module
# docstring of coupling.contact.
EDGE_BEHIND_COS = 0.5

_TINY = 1e-300


# --------------------------------------------------------------------------------------
# Small vector helpers on 3-tuples (no allocation in the particle loops).
# --------------------------------------------------------------------------------------


@njit(cache=True)
def _node(xn, j, dim):
    if dim == 3:
        return (xn[j, 0], xn[j, 1], xn[j, 2])
    return (xn[j, 0], xn[j, 1], 0.0)


@njit(cache=True)
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def _axpy(alpha, x, y):
    """alpha * x + y."""
    return (alpha * x[0] + y[0], alpha * x[1] + y[1], alpha * x[2] + y[2])


@njit(cache=True)
def _clamp1(v):
    if v < -1.0:
        return -1.0
    if v > 1.0:
        return 1.0
    return v


# --------------------------------------------------------------------------------------
# Closest point on one master segment (eqs 21-30).
# --------------------------------------------------------------------------------------


@njit(cache=True)
def _closest_line(p, a, b):
    """Closest point to p on the 2-node segment a -> b, closed form.

    Returns (d, s, xi, eta, r, n, inside): distance |p - r|, signed distance n.(p - r)
    (eq 31 before the thickness), parametric coordinate xi in [-1, 1] (eta = 0), the
    point r, the outward unit normal n = (t_y, -t_x) and whether the orthogonal projection
    falls strictly inside the segment (the 2D form of eqs 23-24).
    """
    e = _sub(b, a)
    ll = _dot(e, e)
    if ll <= _TINY:
        return (np.inf, 0.0, 0.0, 0.0, a, (0.0, 0.0, 0.0), False)
    inv_len = 1.0 / np.sqrt(ll)
    n = (e[1] * inv_len, -e[0] * inv_len, 0.0)
    # r(xi) = a (1 - xi)/2 + b (1 + xi)/2; dr/dxi . (p - r) = 0 (eq 26) in closed form.
    xi = 2.0 * _dot(_sub(p, a), e) / ll - 1.0
    inside = xi > -1.0 and xi < 1.0
    xi = _clamp1(xi)
    r = _axpy(0.5 * (1.0 + xi), e, a)
    g = _sub(p, r)
    return (np.sqrt(_dot(g, g)), _dot(n, g), xi, 0.0, r, n, inside)


@njit(cache=True)
def _quad_eval(c0, c1, c2, c3, xi, eta):
    """r(xi, eta), r_xi, r_eta of the bilinear quad r = c0 + xi c1 + eta c2 + xi eta c3."""
    r = _axpy(xi * eta, c3, _axpy(eta, c2, _axpy(xi, c1, c0)))
    r_xi = _axpy(eta, c3, c1)
    r_eta = _axpy(xi, c3, c2)
    return r, r_xi, r_eta


@njit(cache=True)
def _edge_point(p, a, b):
    """Parameter u in [0, 1] and squared distance of the closest point to p on a -> b."""
    e = _sub(b, a)
    ll = _dot(e, e)
    u = 0.0
    if ll > _TINY:
        u = _dot(_sub(p, a), e) / ll
        if u < 0.0:
            u = 0.0
        elif u > 1.0:
            u = 1.0
    g = _sub(p, _axpy(u, e, a))
    return u, _dot(g, g)


@njit(cache=True)
def _closest_quad(p, x0, x1, x2, x3, ls_iter, tol, max_iter):
    """Closest point to p on the bilinear quad (x0, x1, x2, x3).

    Eqs 26-27 (the gradient of |t - r|^2 / 2 vanishes) are solved by ``ls_iter``
    least-squares (Gauss-Newton, linearized H = J^T J) iterations from the centre, then
    Newton-Raphson with the full H of eq 29 (eqs 28-30) until the step is below ``tol`` or
    after ``max_iter`` steps, every iterate clamped to [-1, 1]^2. Edges of a bilinear quad
    are straight, so the closest points on the 4 edges are found in closed form and kept
    whenever they are closer (the node projects outside the segment, or the iteration
    stopped on the boundary): the edge/vertex fall-back of eq 25.

    Returns (d, s, xi, eta, r, n, inside) as :func:`_closest_line`; n is the unit normal
    r_xi x r_eta / |r_xi x r_eta| at (xi, eta) (eq 21) and inside says whether the Newton
    point is strictly inside the parametric square and is the closest point (eqs 23-24).
    """
    # r = sum_a N_a x_a, N_a = (1 + xi xi_a)(1 + eta eta_a) / 4.
    c0 = (
        0.25 * (x0[0] + x1[0] + x2[0] + x3[0]),
        0.25 * (x0[1] + x1[1] + x2[1] + x3[1]),
        0.25 * (x0[2] + x1[2] + x2[2] + x3[2]),
    )
    c1 = (
        0.25 * (-x0[0] + x1[0] + x2[0] - x3[0]),
        0.25 * (-x0[1] + x1[1] + x2[1] - x3[1]),
        0.25 * (-x0[2] + x1[2] + x2[2] - x3[2]),
    )
    c2 = (
        0.25 * (-x0[0] - x1[0] + x2[0] + x3[0]),
        0.25 * (-x0[1] - x1[1] + x2[1] + x3[1]),
        0.25 * (-x0[2] - x1[2] + x2[2] + x3[2]),
    )
    c3 = (
        0.25 * (x0[0] - x1[0] + x2[0] - x3[0]),
        0.25 * (x0[1] - x1[1] + x2[1] - x3[1]),
        0.25 * (x0[2] - x1[2] + x2[2] - x3[2]),
    )
    xi = 0.0
    eta = 0.0
    # Least-squares (linearized) iterations: the initial guess of section 3.1.
    for _ in range(ls_iter):
        r, a, b = _quad_eval(c0, c1, c2, c3, xi, eta)
        e = _sub(r, p)
        g1 = _dot(a, e)
        g2 = _dot(b, e)
        h11 = _dot(a, a)
        h12 = _dot(a, b)
        h22 = _dot(b, b)
        det = h11 * h22 - h12 * h12
        if det <= 1e-14 * h11 * h22 or det <= _TINY:
            break
        xi = _clamp1(xi - (h22 * g1 - h12 * g2) / det)
        eta = _clamp1(eta - (h11 * g2 - h12 * g1) / det)
    # Newton-Raphson, eqs 28-30 (the off-diagonal term of eq 29 is (r - t) . r_xi_eta).
    converged = False
    for _ in range(max_iter):
        r, a, b = _quad_eval(c0, c1, c2, c3, xi, eta)
        e = _sub(r, p)
        g1 = _dot(a, e)
        g2 = _dot(b, e)
        h11 = _dot(a, a)
        h22 = _dot(b, b)
        h12 = _dot(a, b) + _dot(c3, e)
        det = h11 * h22 - h12 * h12
        if det <= 1e-14 * h11 * h22 or det <= _TINY:
            # Not a descent direction (far from a warped quad): Gauss-Newton step instead.
            h12 = _dot(a, b)
            det = h11 * h22 - h12 * h12
            if det <= _TINY:
                break
        xi_new = _clamp1(xi - (h22 * g1 - h12 * g2) / det)
        eta_new = _clamp1(eta - (h11 * g2 - h12 * g1) / det)
        step = max(abs(xi_new - xi), abs(eta_new - eta))
        xi = xi_new
        eta = eta_new
        if step < tol:
            converged = True
            break
    inside = converged and abs(xi) < 1.0 and abs(eta) < 1.0
    if inside:
        r, a, b = _quad_eval(c0, c1, c2, c3, xi, eta)
        g = _sub(p, r)
        d2 = _dot(g, g)
    else:
        d2 = np.inf
    # Edges (straight lines between consecutive nodes): n0->n1 (eta = -1), n1->n2
    # (xi = 1), n2->n3 (eta = 1), n3->n0 (xi = -1).
    u, q = _edge_point(p, x0, x1)
    if q < d2:
        d2, xi, eta, inside = q, 2.0 * u - 1.0, -1.0, False
    u, q = _edge_point(p, x1, x2)
    if q < d2:
        d2, xi, eta, inside = q, 1.0, 2.0 * u - 1.0, False
    u, q = _edge_point(p, x2, x3)
    if q < d2:
        d2, xi, eta, inside = q, 1.0 - 2.0 * u, 1.0, False
    u, q = _edge_point(p, x3, x0)
    if q < d2:
        d2, xi, eta, inside = q, -1.0, 1.0 - 2.0 * u, False
    r, a, b = _quad_eval(c0, c1, c2, c3, xi, eta)
    m = _cross(a, b)
    mm = np.sqrt(_dot(m, m))
    if mm <= _TINY:
        # Degenerate corner (collapsed edge): the protocol's node-0 normal.
        m = _cross(_sub(x1, x0), _sub(x3, x0))
        mm = np.sqrt(_dot(m, m))
        if mm <= _TINY:
            return (np.inf, 0.0, xi, eta, r, (0.0, 0.0, 0.0), False)
    n = (m[0] / mm, m[1] / mm, m[2] / mm)
    g = _sub(p, r)
    return (np.sqrt(_dot(g, g)), _dot(n, g), xi, eta, r, n, inside)


@njit(cache=True)
def _closest_on_segment(p, xn, segments, k, dim, ls_iter, tol, max_iter):
    """Dispatch to the 2D line or the 3D quad of segment k."""
    if segments.shape[1] == 2:
        return _closest_line(p, _node(xn, segments[k, 0], dim), _node(xn, segments[k, 1], dim))
    return _closest_quad(
        p,
        _node(xn, segments[k, 0], dim),
        _node(xn, segments[k, 1], dim),
        _node(xn, segments[k, 2], dim),
        _node(xn, segments[k, 3], dim),
        ls_iter,
        tol,
        max_iter,
    )


@njit(cache=True)
def closest_points(points, seg_ids, xn, segments, ls_iter, tol, max_iter):
    """Closest point of each point on a given segment (for tests and diagnostics).

    Args:
        points: (P, dim) float64, m. seg_ids: (P,) int64, the segment of each point.
        xn: (n, dim) float64 node coordinates, m. segments: (m, 2) or (m, 4) int64.
        ls_iter, tol, max_iter: least-squares iterations, Newton tolerance (parametric) and
            iteration cap (3D only).

    Returns:
        (dist (P,), signed (P,), xi (P, 2), r (P, dim), normal (P, dim), inside (P,) bool).
    """
    npnt = points.shape[0]
    dim = points.shape[1]
    dist = np.empty(npnt)
    signed = np.empty(npnt)
    xi = np.zeros((npnt, 2))
    r = np.empty((npnt, dim))
    normal = np.empty((npnt, dim))
    inside = np.zeros(npnt, dtype=np.bool_)
    for i in range(npnt):
        p = _node(points, i, dim)
        d, s, x, y, rr, nn, ins = _closest_on_segment(
            p, xn, segments, seg_ids[i], dim, ls_iter, tol, max_iter
        )
        dist[i] = d
        signed[i] = s
        xi[i, 0] = x
        xi[i, 1] = y
        inside[i] = ins
        for c in range(dim):
            r[i, c] = rr[c]
            normal[i, c] = nn[c]
    return dist, signed, xi, r, normal, inside


# --------------------------------------------------------------------------------------
# Bucket grid over the segments (counting sort) and the candidate search.
# --------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _cell_range(lo, hi, origin, cell, n):
    a = int(np.floor((lo - origin) / cell))
    b = int(np.floor((hi - origin) / cell))
    if a < 0:
        a = 0
    if b > n - 1:
        b = n - 1
    return a, b


@njit(cache=True)
def segment_boxes(xn, segments, pad):
    """Bounding boxes of the segments inflated by pad.

    Args:
        xn: (n, dim) node positions, m. segments: (m, 2) or (m, 4) int64. pad: inflation, m.

    Returns:
        (lo, hi): (m, dim) lower and upper corners, m.
    """
    m = segments.shape[0]
    dim = xn.shape[1]
    lo = np.empty((m, dim))
    hi = np.empty((m, dim))
    for k in range(m):
        for c in range(dim):
            a = xn[segments[k, 0], c]
            b = a
            for q in range(1, segments.shape[1]):
                v = xn[segments[k, q], c]
                if v < a:
                    a = v
                if v > b:
                    b = v
            lo[k, c] = a - pad
            hi[k, c] = b + pad
    return lo, hi


@njit(cache=True)
def build_bucket_grid(lo, hi, origin, cell, ncell):
    """Bucket the segments' inflated bounding boxes into a uniform grid (counting sort).

    Args:
        lo, hi: (m, dim) float64, the corners of each segment's bounding box inflated by the
            search radius, m. origin: (3,) float64 lower corner of the grid, m (z = 0 in 2D).
        cell: bucket edge length, m. ncell: (3,) int64 buckets per axis (ncell[2] = 1 in 2D).

    Returns:
        (start, items): start (nx*ny*nz + 1,) int64 offsets, items int64 segment ids; the
        segments whose box overlaps bucket c are items[start[c]:start[c + 1]]. Bucket
        (ix, iy, iz) is c = (iz * ny + iy) * nx + ix.
    """
    m = lo.shape[0]
    dim = lo.shape[1]
    nx = ncell[0]
    ny = ncell[1]
    nz = ncell[2]
    rng = np.zeros((m, 6), dtype=np.int64)
    start = np.zeros(nx * ny * nz + 1, dtype=np.int64)
    for k in range(m):
        for d in range(dim):
            a, b = _cell_range(lo[k, d], hi[k, d], origin[d], cell, ncell[d])
            rng[k, 2 * d] = a
            rng[k, 2 * d + 1] = b
        for iz in range(rng[k, 4], rng[k, 5] + 1):
            for iy in range(rng[k, 2], rng[k, 3] + 1):
                for ix in range(rng[k, 0], rng[k, 1] + 1):
                    start[(iz * ny + iy) * nx + ix + 1] += 1
    for c in range(nx * ny * nz):
        start[c + 1] += start[c]
    cursor = start[:-1].copy()
    items = np.empty(start[-1], dtype=np.int64)
    for k in range(m):
        for iz in range(rng[k, 4], rng[k, 5] + 1):
            for iy in range(rng[k, 2], rng[k, 3] + 1):
                for ix in range(rng[k, 0], rng[k, 1] + 1):
                    c = (iz * ny + iy) * nx + ix
                    items[cursor[c]] = k
                    cursor[c] += 1
    return start, items


@njit(cache=True, inline="always")
def _cell_of(xp, i, dim, origin, cell, ncell):
    """Bucket of particle i, or -1 when it lies outside the grid (near no segment)."""
    # A loop over the axes: much faster in Numba than three branches on dim.
    c = 0
    stride = 1
    for d in range(dim):
        f = (xp[i, d] - origin[d]) / cell
        if not (f >= 0.0 and f < ncell[d]):
            return -1
        c += int(f) * stride
        stride *= ncell[d]
    return c


@njit(cache=True, inline="always")
def _in_box(xp, i, dim, lo, hi, k):
    for d in range(dim):
        if xp[i, d] < lo[k, d] or xp[i, d] > hi[k, d]:
            return False
    return True


@njit(cache=True, parallel=True)
def grid_candidates(xp, active, lo, hi, origin, cell, ncell, start, items):
    """Candidate segments of each particle: those whose inflated box contains it.

    Loops over particles and visits only the particle's own bucket (every segment is
    listed in every bucket its inflated box overlaps), so a particle far from the surface
    costs one bucket look-up.

    Args:
        xp: (N, dim) particle positions, m. active: (N,) bool, particles to consider.
        lo, hi, origin, cell, ncell, start, items: the grid of :func:`build_bucket_grid`.

    Returns:
        (offsets (N + 1,), cand): the candidates of particle i are
        cand[offsets[i]:offsets[i + 1]], in increasing segment id.
    """
    npart = xp.shape[0]
    dim = xp.shape[1]
    counts = np.zeros(npart + 1, dtype=np.int64)
    for i in prange(npart):
        if active[i]:
            c = _cell_of(xp, i, dim, origin, cell, ncell)
            if c >= 0:
                cnt = 0
                for j in range(start[c], start[c + 1]):
                    if _in_box(xp, i, dim, lo, hi, items[j]):
                        cnt += 1
                counts[i + 1] = cnt
    for i in range(npart):
        counts[i + 1] += counts[i]
    cand = np.empty(counts[npart], dtype=np.int64)
    for i in prange(npart):
        if active[i] and counts[i + 1] > counts[i]:
            c = _cell_of(xp, i, dim, origin, cell, ncell)
            w = counts[i]
            for j in range(start[c], start[c + 1]):
                if _in_box(xp, i, dim, lo, hi, items[j]):
                    cand[w] = items[j]
                    w += 1
    return counts, cand


# --------------------------------------------------------------------------------------
# Nearest segment per particle (eqs 21-31) and the penalty forces (eqs 31-33).
# --------------------------------------------------------------------------------------


@njit(cache=True)
def _nearest_one(
    i,
    j0,
    j1,
    xp,
    xn,
    segments,
    lo,
    hi,
    items,
    use_grid,
    r_max,
    pad,
    tie_tol,
    ls_iter,
    tol,
    max_iter,
    out_seg,
    out_kind,
    out_xi,
    out_gap,
    out_dist,
    out_normal,
):
    """Particle i of :func:`nearest_segments`; candidates items[j0:j1] (grid) or j0..j1-1."""
    dim = xp.shape[1]
    p = _node(xp, i, dim)
    best_k = -1
    best_d = np.inf
    best_al = -2.0
    best_s = 0.0
    best_xi = 0.0
    best_eta = 0.0
    best_r = (0.0, 0.0, 0.0)
    best_n = (0.0, 0.0, 0.0)
    best_in = False
    for j in range(j0, j1):
        if use_grid:
            k = items[j]
            if not _in_box(xp, i, dim, lo, hi, k):
                continue
        else:
            k = j
        # Lower bound of the distance: to the segment's own (not inflated) bounding box,
        # which holds the segment (a bilinear quad lies in the hull of its nodes).
        db2 = 0.0
        for c in range(dim):
            e = lo[k, c] + pad - xp[i, c]
            if e < 0.0:
                e = xp[i, c] - (hi[k, c] - pad)
            if e > 0.0:
                db2 += e * e
        db = np.sqrt(db2)
        if db > r_max or db > best_d + tie_tol:
            continue
        d, s, xi, eta, r, n, ins = _closest_on_segment(
            p, xn, segments, k, dim, ls_iter, tol, max_iter
        )
        if d > r_max:
            continue
        al = s / d if d > 0.0 else 1.0
        better = False
        if d < best_d - tie_tol:
            better = True
        elif d <= best_d + tie_tol:
            if al > best_al + 1e-12:
                better = True
            elif al >= best_al - 1e-12 and k < best_k:
                better = True
        if better:
            best_k = k
            best_d = d
            best_al = al
            best_s = s
            best_xi = xi
            best_eta = eta
            best_r = r
            best_n = n
            best_in = ins
    if best_k >= 0:
        out_seg[i] = best_k
        out_xi[i, 0] = best_xi
        out_xi[i, 1] = best_eta
        out_dist[i] = best_d
        nrm = best_n
        if best_in:
            out_kind[i] = KIND_FACE
            out_gap[i] = best_s
        elif best_s >= 0.0:
            out_kind[i] = KIND_EDGE_FRONT
            out_gap[i] = best_d
            if best_d > 0.0:
                g = _sub(p, best_r)
                nrm = (g[0] / best_d, g[1] / best_d, g[2] / best_d)
        elif -best_s >= EDGE_BEHIND_COS * best_d:
            out_kind[i] = KIND_EDGE_BEHIND
            out_gap[i] = best_s
        else:
            out_kind[i] = KIND_EDGE_EXCLUDED
            out_gap[i] = best_s
        for c in range(dim):
            out_normal[i, c] = nrm[c]


@njit(cache=True, parallel=True)
def nearest_segments(
    xp,
    active,
    xn,
    segments,
    lo,
    hi,
    origin,
    cell,
    ncell,
    start,
    items,
    use_grid,
    r_max,
    pad,
    tie_tol,
    ls_iter,
    tol,
    max_iter,
    out_seg,
    out_kind,
    out_xi,
    out_gap,
    out_dist,
    out_normal,
):
    """The master segment of each particle, its contact point, gap and contact normal.

    For every active particle, every candidate segment (``use_grid``: those listed in the
    particle's bucket whose inflated box contains it; otherwise all segments, the all-pairs
    reference) gets its closest point (eqs 26-30, edges/vertices when the node projects
    outside, eq 25). Only segments with distance d <= r_max count. The nearest wins; ties
    (|d1 - d2| <= tie_tol, a node over a shared edge or vertex) go to the segment whose
    normal is best aligned with g = t - r (largest n.g/|g|: the max rule of eq 25), then
    to the lower segment id, so the choice does not depend on the visiting order.

    The gap and the contact normal of the winner depend on where its closest point lies:

    * KIND_FACE (the node projects inside the segment, eqs 23-24): gap = n.(t - r) (eq 31,
      before the thickness), normal = the segment normal n at the contact point (eq 21).
    * KIND_EDGE_FRONT (closest point on an edge or vertex, n.g >= 0): gap = |g|,
      normal = g/|g| (a rounded contact shell around convex edges and open boundaries).
    * KIND_EDGE_BEHIND (edge or vertex, n.g < 0 and -n.g >= EDGE_BEHIND_COS |g|):
      gap = n.g, normal = n.
    * KIND_EDGE_EXCLUDED (edge or vertex, behind and beside the segment): gap = n.g but
      the caller makes no contact of it.

    Args:
        xp: (N, dim) particle positions, m. active: (N,) bool.
        xn: (n, dim) node positions, m. segments: (m, 2) or (m, 4) int64.
        lo, hi, origin, cell, ncell, start, items: the grid (:func:`build_bucket_grid`).
        use_grid: False for the all-pairs reference search.
        r_max: largest distance that counts, m (<= the box inflation).
        pad: the inflation of lo, hi, m (segments farther than r_max or than the best so far
            from their own box are skipped).
        tie_tol: distance tolerance of a tie, m.
        ls_iter, tol, max_iter: see :func:`_closest_quad`.
        out_seg: (N,) int64, the segment or -1. out_kind: (N,) int8, KIND_*.
        out_xi: (N, 2) parametric contact point (xi, eta); eta = 0 in 2D.
        out_gap: (N,) gap, m. out_dist: (N,) distance |t - r|, m.
        out_normal: (N, dim) unit contact normal (out of the solid).
    """
    m = segments.shape[0]
    for i in prange(xp.shape[0]):
        out_seg[i] = -1
        out_kind[i] = KIND_NONE
        j0 = 0
        j1 = 0
        if active[i]:
            if use_grid:
                c = _cell_of(xp, i, xp.shape[1], origin, cell, ncell)
                if c >= 0:
                    j0 = start[c]
                    j1 = start[c + 1]
            else:
                j1 = m
        if j1 == j0:
            continue
        _nearest_one(
            np.int64(i),  # int64 when typed, uint64 in the parallel body: one compilation
            j0,
            j1,
            xp,
            xn,
            segments,
            lo,
            hi,
            items,
            use_grid,
            r_max,
            pad,
            tie_tol,
            ls_iter,
            tol,
            max_iter,
            out_seg,
            out_kind,
            out_xi,
            out_gap,
            out_dist,
            out_normal,
        )


@njit(cache=True)
def assemble_contacts(
    m_particles,
    seg_mass,
    segments,
    n_nodes,
    seg,
    kind,
    xi,
    gap,
    normal,
    thickness,
    band_below,
    k_factor,
):
    """Penalty forces on the particles in contact and the reaction on the segment nodes.

    A particle is in contact when its nearest segment is of kind FACE, EDGE_FRONT or
    EDGE_BEHIND and -band_below < gap < thickness. Its penetration is
    l = gap - thickness < 0 (eq 31 measured against the contact thickness), the stiffness
    k = k_factor * m1 m2 / (m1 + m2) with k_factor = 0.5 SLSFAC SFS SFM / dt_c^2 (eq 33),
    and the force on the particle f = -l k n (eq 32). The reaction -f goes to the segment's
    nodes through the shape functions at the contact point: (1 -+ xi)/2 in 2D,
    (1 + xi xi_a)(1 + eta eta_a)/4 in 3D; they sum to one, so action equals reaction.

    Args:
        m_particles: (N,) particle masses m1, kg. seg_mass: (m,) segment masses m2, kg.
        segments: (m, 2) or (m, 4) int64. n_nodes: number of surface nodes.
        seg, kind, xi, gap, normal: the output of :func:`nearest_segments`.
        thickness: contact thickness, m. band_below: depth of the band behind the surface, m.
        k_factor: 0.5 SLSFAC SFS SFM / dt_c^2, 1/s^2.

    Returns:
        (index (c,), force (c, dim) N, segment (c,), xi (c, 2), penetration l (c,) m,
        normal (c, dim), stiffness (c,) N/m, kind (c,), node_forces (n_nodes, dim) N,
        potential energy sum k l^2 / 2 in J).
    """
    npart = seg.shape[0]
    dim = normal.shape[1]
    nv = segments.shape[1]
    count = 0
    for i in range(npart):
        if (
            seg[i] >= 0
            and kind[i] != KIND_EDGE_EXCLUDED
            and gap[i] < thickness
            and gap[i] > -band_below
        ):
            count += 1
    index = np.empty(count, dtype=np.int64)
    force = np.empty((count, dim))
    cseg = np.empty(count, dtype=np.int64)
    cxi = np.empty((count, 2))
    pen = np.empty(count)
    cnormal = np.empty((count, dim))
    stiff = np.empty(count)
    ckind = np.empty(count, dtype=np.int8)
    node_forces = np.zeros((n_nodes, dim))
    energy = 0.0
    w = 0
    for i in range(npart):
        if not (
            seg[i] >= 0
            and kind[i] != KIND_EDGE_EXCLUDED
            and gap[i] < thickness
            and gap[i] > -band_below
        ):
            continue
        k = seg[i]
        l = gap[i] - thickness  # eq 31 against the contact thickness, < 0
        m1 = m_particles[i]
        m2 = seg_mass[k]
        kc = k_factor * (m1 * m2 / (m1 + m2))  # eq 33
        index[w] = i
        cseg[w] = k
        cxi[w, 0] = xi[i, 0]
        cxi[w, 1] = xi[i, 1]
        pen[w] = l
        stiff[w] = kc
        ckind[w] = kind[i]
        energy += 0.5 * kc * l * l
        for c in range(dim):
            f = -l * kc * normal[i, c]  # eq 32
            force[w, c] = f
            cnormal[w, c] = normal[i, c]
        a = xi[i, 0]
        b = xi[i, 1]
        for q in range(nv):
            if nv == 2:
                sf = 0.5 * (1.0 - a) if q == 0 else 0.5 * (1.0 + a)
            else:
                sa = -1.0 if (q == 0 or q == 3) else 1.0
                sb = -1.0 if q < 2 else 1.0
                sf = 0.25 * (1.0 + a * sa) * (1.0 + b * sb)
            node = segments[k, q]
            for c in range(dim):
                node_forces[node, c] -= sf * force[w, c]
        w += 1
    return index, force, cseg, cxi, pen, cnormal, stiff, ckind, node_forces, energy
