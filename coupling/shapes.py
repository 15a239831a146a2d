"""Rigid (or prescribed-motion) column surfaces in pure numpy: the coupler's side of a column.

The paper's columns (Lee & Hong 2019, section 5) have three cross-sections, all extruded along z
(z up):

* ``"square"``: side ``size``, faces normal to x and y.
* ``"diamond"``: the square rotated 45 degrees about z, one vertex pointing in -x (toward the
  incoming flow / against the direction of motion), its diagonal along x.
* ``"hollow-cylinder"``: outer diameter ``size``, inner diameter ``inner_diameter``; the outline
  is the regular ``n_around``-gon inscribed in the outer circle (vertices on the circle, flat
  faces between them), a vertex at angle 0 (on +x).

:func:`section_polygon` gives the outer outline with the node spacing of the elastic mesh's
outer surface (:func:`solid_dolfinx.column_mesh`), and :func:`prism_surface` extrudes it into
quads with outward normals (:mod:`coupling.protocols`: normal along ``(x1 - x0) x (x3 - x0)``),
so a rigid run and an elastic run of the same column see the same surface nodes.
:func:`column_surface` does both with the layer count of the elastic mesh.
:func:`section_properties` gives the numbers the Morison equation needs.

Nothing here imports DOLFINx. The node-count rule (:func:`layer_count`) is the one
``solid_dolfinx.meshes`` uses; tests/test_column_meshes.py checks that they agree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

SECTIONS = ("square", "diamond", "hollow-cylinder")


def _positive(name: str, value, unit: str = "m") -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} = {value!r} is not a number; allowed range (0, inf) {unit}"
        ) from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} = {value!r} is outside the allowed range (0, inf) {unit}")
    return v


def _check_section(section) -> str:
    if section not in SECTIONS:
        raise ValueError(f"section = {section!r} is not one of {', '.join(map(repr, SECTIONS))}")
    return section


def _check_n_around(n_around) -> int:
    if isinstance(n_around, bool) or not isinstance(n_around, int | np.integer) or n_around < 3:
        raise ValueError(f"n_around = {n_around!r} must be an integer >= 3")
    return int(n_around)


def _check_inner(inner_diameter, size: float) -> float:
    d = _positive("inner_diameter", inner_diameter)
    if d >= size:
        raise ValueError(
            f"inner_diameter = {inner_diameter!r} must be smaller than the outer diameter "
            f"size = {size!r}; allowed range (0, {size!r}) m"
        )
    return d


def layer_count(length: float, element_size: float) -> int:
    """Elements along a length: ``max(1, floor(length / element_size + 1/2))`` (half rounds up).

    The paper's hollow cylinder (0.4 m at 0.03 m) gets 13 layers of 0.0308 m; the dam-break
    column (0.75 m at 0.04 m) 19 of 0.0395 m; a 0.12 m side at 0.04 m 3 elements.

    Args:
        length: m (> 0). element_size: target element size, m (> 0).
    """
    L = _positive("length", length)
    h = _positive("element_size", element_size)
    return max(1, int(math.floor(L / h + 0.5)))


def _rotation(section: str) -> tuple[float, float]:
    """(cos, sin) of the section's rotation about z: 0 for the square, 45 degrees for the diamond."""
    if section == "diamond":
        a = 0.25 * math.pi
        return math.cos(a), math.sin(a)
    return 1.0, 0.0


def section_polygon(
    section: str,
    center: Sequence[float] = (0.0, 0.0),
    size: float = 0.12,
    inner_diameter: float = 0.06,
    n_around: int = 12,
    element_size: float | None = None,
) -> np.ndarray:
    """The outer outline of a column section, counter-clockwise, (k, 2) m.

    Square / diamond: ``n = layer_count(size, element_size)`` points per side (every
    ``size / n``), starting at the corner that is (-size/2, -size/2) before the rotation (the
    vertex on -y for the diamond), k = 4 n. Hollow cylinder: the ``n_around`` vertices
    ``center + size/2 (cos t_j, sin t_j)``, ``t_j = 2 pi j / n_around``, k = n_around
    (``inner_diameter`` is only checked: the inner surface is not part of the outline).

    Args:
        section: "square", "diamond" or "hollow-cylinder".
        center: (2,) axis position (x, y), m.
        size: side (square, diamond) or outer diameter (cylinder), m (> 0).
        inner_diameter: cylinder inner diameter, m, in (0, size).
        n_around: cylinder vertices (>= 3; the paper: 12).
        element_size: node spacing along the square's sides, m (> 0); required for the square
            and the diamond.

    Returns:
        (k, 2) float64 vertices, counter-clockwise seen from +z.

    Raises:
        ValueError: unknown section, non-positive size or element_size, inner >= outer, bad
            n_around or center.
    """
    section = _check_section(section)
    s = _positive("size", size)
    c = np.asarray(center, dtype=np.float64).ravel()
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f"center = {center!r} must be a finite (x, y) pair, m")
    if section == "hollow-cylinder":
        _check_inner(inner_diameter, s)
        n = _check_n_around(n_around)
        t = 2.0 * np.pi * np.arange(n) / n
        r = 0.5 * s
        return np.stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)], axis=1)
    if element_size is None:
        raise ValueError(
            f"element_size is required for section {section!r} (node spacing along the sides, m)"
        )
    n = layer_count(s, element_size)
    u = np.linspace(-0.5 * s, 0.5 * s, n + 1)
    h = np.full(n, 0.5 * s)
    lu = np.concatenate([u[:-1], h, u[::-1][:-1], -h])
    lv = np.concatenate([-h, u[:-1], h, u[::-1][:-1]])
    co, si = _rotation(section)
    return np.stack([c[0] + lu * co - lv * si, c[1] + lu * si + lv * co], axis=1)


def section_properties(
    section: str,
    size: float,
    inner_diameter: float | None = None,
    n_around: int | None = None,
) -> dict:
    """Morison-equation numbers of a column section (per unit length of column).

    The Morison force per unit length on a column in a flow u(t) along x is
    ``f = rho C_M A du/dt + 1/2 rho C_D D |u| u``:

    * ``projected_width_m`` (D, drag): the width of the section's silhouette seen along x,
      i.e. its extent normal to x: the diameter for the cylinder, ``size`` for the square,
      ``size * sqrt(2)`` (the diagonal) for the diamond.
    * ``area_m2`` (A, inertia): the area enclosed by the outer outline, the water the column
      displaces: ``pi D^2 / 4`` for the cylinder (hollow or not: the outer surface is what the
      outside pressure field acts on), ``size^2`` for the square and the diamond.

    Also: ``perimeter_m`` (``pi D`` or ``4 size``) and, when ``inner_diameter`` is given for
    the cylinder, ``wall_area_m2`` (the solid annulus, ``pi (D^2 - d^2) / 4``, for the mass;
    equal to ``area_m2`` for the square and the diamond). With ``n_around`` the cylinder's
    inscribed-polygon values (what the meshes have) are added: ``polygon_area_m2``
    (``n/2 R^2 sin(2 pi/n)``; 3 R^2 = 0.955 pi R^2 at n = 12), ``polygon_perimeter_m``
    (``2 n R sin(pi/n)``), ``polygon_projected_width_m`` (extent normal to x of the vertices at
    ``2 pi j/n``) and, with ``inner_diameter``, ``polygon_wall_area_m2``.

    Args:
        section: "square", "diamond" or "hollow-cylinder".
        size: side or outer diameter, m (> 0).
        inner_diameter: cylinder inner diameter, m, in (0, size) (optional).
        n_around: cylinder polygon vertices, >= 3 (optional).

    Returns:
        dict of floats (keys above, plus "section").
    """
    section = _check_section(section)
    s = _positive("size", size)
    out: dict = {"section": section}
    if section == "hollow-cylinder":
        r = 0.5 * s
        out.update(projected_width_m=s, area_m2=math.pi * r * r, perimeter_m=math.pi * s)
        ri = None
        if inner_diameter is not None:
            ri = 0.5 * _check_inner(inner_diameter, s)
            out["wall_area_m2"] = math.pi * (r * r - ri * ri)
        if n_around is not None:
            n = _check_n_around(n_around)
            k = 0.5 * n * math.sin(2.0 * math.pi / n)
            t = 2.0 * np.pi * np.arange(n) / n
            out.update(
                polygon_area_m2=k * r * r,
                polygon_perimeter_m=2.0 * n * r * math.sin(math.pi / n),
                polygon_projected_width_m=float(r * (np.max(np.sin(t)) - np.min(np.sin(t)))),
            )
            if ri is not None:
                out["polygon_wall_area_m2"] = k * (r * r - ri * ri)
        return out
    width = s * math.sqrt(2.0) if section == "diamond" else s
    out.update(projected_width_m=width, area_m2=s * s, perimeter_m=4.0 * s, wall_area_m2=s * s)
    return out


def _signed_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _cap(poly: np.ndarray, ring: np.ndarray, first: int) -> tuple[np.ndarray, np.ndarray]:
    """Quads covering a polygon: a transfinite (Coons) patch on its boundary nodes.

    The k = 2 (n + m) boundary nodes are split into four sides of n, m, n, m edges
    (n = k // 4) starting at node 0; the interior nodes are the discrete Coons interpolation.
    Returns the interior node coordinates (2D) and the quads (indices: ``ring[i]`` for boundary
    node i, ``first + j`` for interior node j), counter-clockwise seen from +z.
    """
    k = poly.shape[0]
    n = k // 4
    m = k // 2 - n
    grid = np.full((n + 1, m + 1), -1, dtype=np.int64)
    bnd = {}
    for i in range(n + 1):
        bnd[(i, 0)] = i  # B: p_0 .. p_n
        bnd[(i, m)] = 2 * n + m - i  # T: p_{2n+m} .. p_{n+m}
    for j in range(m + 1):
        bnd[(n, j)] = n + j  # R: p_n .. p_{n+m}
        bnd[(0, j)] = (k - j) % k  # L: p_0, p_{k-1} .. p_{2n+m}
    for (i, j), b in bnd.items():
        grid[i, j] = ring[b]
    p00, p10, p11, p01 = poly[0], poly[n], poly[n + m], poly[2 * n + m]
    pts = []
    for j in range(1, m):
        for i in range(1, n):
            s, t = i / n, j / m
            x = (
                (1 - t) * poly[bnd[(i, 0)]]
                + t * poly[bnd[(i, m)]]
                + (1 - s) * poly[bnd[(0, j)]]
                + s * poly[bnd[(n, j)]]
                - ((1 - s) * (1 - t) * p00 + s * (1 - t) * p10 + (1 - s) * t * p01 + s * t * p11)
            )
            grid[i, j] = first + len(pts)
            pts.append(x)
    q = np.stack([grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]], axis=-1).reshape(
        -1, 4
    )
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2), q


def prism_surface(
    polygon: np.ndarray,
    z0: float,
    z1: float,
    nz: int,
    include_top: bool = False,
    include_bottom: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Extrude a closed polygon along z into quads with outward normals.

    Side quads: for each polygon edge i -> i+1 and layer j, ``(p_i, z_j), (p_i+1, z_j),
    (p_i+1, z_j+1), (p_i, z_j+1)`` with ``z_j`` evenly spaced from z0 to z1; their normal
    ``(x1 - x0) x (x3 - x0)`` is ``(t_y, -t_x, 0) dz``, outward for a counter-clockwise polygon.
    Caps (optional, normal +z on top, -z at the bottom): a transfinite patch of quads on the
    polygon's boundary nodes (shared with the sides), its k = 2 (n + m) nodes split into four
    sides of n = k // 4, m, n, m edges; for the square outline this is the square grid of the
    elastic mesh's top face. A quad mesh of a polygon needs an even number of boundary edges, so
    caps need an even k, and a patch that folds (a strongly non-convex polygon) is refused.

    Args:
        polygon: (k, 2) vertices, counter-clockwise seen from +z (k >= 3), m.
        z0, z1: bottom and top, m (z1 > z0). nz: layers (>= 1).
        include_top, include_bottom: add the cap at z1 / z0.

    Returns:
        x (k (nz + 1) + cap nodes, 3) m, node ``j k + i`` is polygon vertex i at ``z_j``
        (cap interior nodes after them, top first); segments (k nz + cap quads, 4) int64.

    Raises:
        ValueError: bad polygon shape, clockwise polygon, z1 <= z0, nz < 1, odd k with caps,
            a cap that cannot be meshed.
    """
    p = np.ascontiguousarray(polygon, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"polygon must be a finite (k >= 3, 2) array, got shape {p.shape}")
    area = _signed_area(p)
    if not area > 0.0:
        raise ValueError(
            f"polygon has signed area {area:.6g} m^2: its vertices must run counter-clockwise "
            "seen from +z (reverse them)"
        )
    z0, z1 = float(z0), float(z1)
    if not (math.isfinite(z0) and math.isfinite(z1) and z1 > z0):
        raise ValueError(f"z1 = {z1!r} must exceed z0 = {z0!r} (m)")
    if isinstance(nz, bool) or not isinstance(nz, int | np.integer) or nz < 1:
        raise ValueError(f"nz = {nz!r} must be an integer >= 1")
    k, nz = p.shape[0], int(nz)
    if (include_top or include_bottom) and k % 2:
        raise ValueError(
            f"the polygon has k = {k} vertices; caps (include_top/include_bottom) need an even k "
            "(a quad mesh of a polygon has an even number of boundary edges)"
        )
    z = np.linspace(z0, z1, nz + 1)
    x = np.empty(((nz + 1) * k, 3))
    x[:, :2] = np.tile(p, (nz + 1, 1))
    x[:, 2] = np.repeat(z, k)
    i = np.arange(k)
    j = np.arange(nz)[:, None]
    a = j * k + i
    b = j * k + (i + 1) % k
    seg = np.stack([a, b, b + k, a + k], axis=-1).reshape(-1, 4)
    xs, segs = [x], [seg]
    nxt = x.shape[0]
    for on, zc, ring0, flip in ((include_top, z1, nz * k, False), (include_bottom, z0, 0, True)):
        if not on:
            continue
        pts, q = _cap(p, ring0 + i, nxt)
        if q.size:
            xq = np.concatenate([p, pts])[
                np.where(q >= nxt, q - nxt + k, q - ring0)
            ]  # (c, 4, 2) corners in the cap's own numbering
            e1 = np.roll(xq, -1, axis=1) - xq
            e0 = np.roll(xq, 1, axis=1) - xq
            cross = e1[..., 0] * e0[..., 1] - e1[..., 1] * e0[..., 0]
            if np.any(cross <= 1e-12 * area):
                raise ValueError(
                    "the polygon's cap folds (a corner of a cap quad has a non-positive angle "
                    "sine): the polygon is too far from convex for include_top/include_bottom"
                )
        if flip:
            q = q[:, [0, 3, 2, 1]]
        xc = np.empty((pts.shape[0], 3))
        xc[:, :2] = pts
        xc[:, 2] = zc
        xs.append(xc)
        segs.append(q)
        nxt += pts.shape[0]
    return np.concatenate(xs), np.concatenate(segs).astype(np.int64)


def column_surface(
    section: str,
    *,
    center: Sequence[float] = (0.0, 0.0),
    size: float = 0.12,
    inner_diameter: float = 0.06,
    height: float,
    element_size: float,
    n_around: int = 12,
    z0: float = 0.0,
    include_top: bool = False,
    include_bottom: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The outer surface of a rigid column, with the nodes of ``solid_dolfinx.column_mesh``.

    ``prism_surface(section_polygon(...), z0, z0 + height, layer_count(height, element_size))``
    with the same arguments as the elastic mesh: its side quads are the mesh's "outer" facets.

    Returns:
        x (n, 3) m, segments (m, 4) int64 (outward normals).
    """
    poly = section_polygon(
        section,
        center,
        size,
        inner_diameter=inner_diameter,
        n_around=n_around,
        element_size=element_size,
    )
    h = _positive("height", height)
    nz = layer_count(h, element_size)
    return prism_surface(poly, z0, float(z0) + h, nz, include_top, include_bottom)
