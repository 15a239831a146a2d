"""Pieces shared by the column scenes (``dam-break-column``, ``moving-column``).

A rectangular tank of dynamic boundary particles (open at the top; optionally cut in half by
a symmetry plane y = y_c through the column's centre), a column given by its cross-section
(square, diamond, hollow cylinder) as a rigid body (plain numpy: RigidFixed or
RigidPrescribed) or as an elastic DOLFINx body (imported only then), and the gauges: the
Shepard velocity at a point and the free-surface elevation next to a point.
"""

from __future__ import annotations

import math

import numpy as np

from fluid_sph.kernels import w as kernel_w

from ..params import Param, ParameterError
from . import common

SECTIONS = ("square", "diamond", "hollow-cylinder")


def solid_params(
    *, section: str, element_size: float, symmetry_help: str, cover_floor: bool,
    wall_tension: bool,
) -> list[Param]:  # fmt: skip
    """Parameters of the column (material from Table 3: acrylic) and the contact; the
    scene sets the defaults of the floor under the column (``cover_floor``) and of the
    walls' tension (``wall_tension``)."""
    return [
        Param("section", section, "-", "column cross-section", choices=SECTIONS),
        Param("column_size", 0.12, "m", "square/diamond side, or the cylinder's outer D",
              low=0.0, low_open=True, high=10.0),
        Param("inner_diameter", 0.06, "m", "hollow cylinder's inner diameter", low=0.0,
              low_open=True, high=10.0),
        Param("n_around", 12, "-", "hollow cylinder: elements around", low=6, high=256),
        Param("element_size", element_size, "m", "column element / segment size", low=0.0,
              low_open=True, high=10.0),
        Param("solid", "rigid", "-",
              "rigid (numpy, no DOLFINx) or elastic (DOLFINx hexahedra, acrylic)",
              choices=("rigid", "elastic")),
        Param("youngs_modulus", 3.1e9, "Pa", "column Young's modulus (Table 3, acrylic)",
              low=0.0, low_open=True),
        Param("poisson_ratio", 0.35, "-", "column Poisson ratio (Table 3)", low=-1.0,
              high=0.5, low_open=True, high_open=True),
        Param("solid_density", 1190.0, "kg/m^3", "column density (Table 3)", low=0.0,
              low_open=True),
        Param("column_gravity", False, "-",
              "elastic column: its own weight (off: the stress is the water's alone, as Figs "
              "9 and 13; on: + rho_s g (H - z) compression, applied at t = 0, undamped)"),
        Param("wall_layers", 2, "-", "layers of tank wall particles (paper: 2; 0 = fill the "
              "kernel support)", low=0, high=8),
        Param("symmetry", "auto", "-", symmetry_help, choices=("auto", "on", "off")),
        Param("surface_ghosts", False, "-",
              "mirror images of the fluid across the column's faces complete the kernel "
              "support there (coupling.surface_ghosts); false: the penalty springs alone, as "
              "the paper"),
        Param("cover_floor", cover_floor, "-",
              "leave the floor's boundary particles under the column's footprint out of the "
              "fluid's sums (they lie inside the solid; held at P = 0 while covered; "
              "fluid_sph FluidSolver.set_cover_provider); false: they stay, and under a "
              "moving column their density falls and pulls the water at its foot into the "
              "faces"),
        Param("wall_tension", wall_tension, "-",
              "the tank's boundary particles may pull the water (their EOS pressure as it "
              "is); false: their pressure is floored at 0 (FluidConfig.wall_tension)"),
        Param("slsfac", 0.1, "-", "SLSFAC, penalty scale factor of eq 33", low=0.0,
              low_open=True, high=100.0),
        Param("contact_thickness", 0.0, "m", "contact thickness (0 = dp / 2)", low=0.0,
              high=1.0),
        Param("policy", "subcycle", "-",
              "time step: global (one dt, eq 35) or subcycle (solid sub-steps per fluid step)",
              choices=("global", "subcycle")),
    ]  # fmt: skip


def replace_param(params: list[Param], name: str, **changes) -> list[Param]:
    import dataclasses

    return [dataclasses.replace(p, **changes) if p.name == name else p for p in params]


def use_symmetry(v: dict, centred: bool, user_solid: bool) -> bool:
    """Whether to model half the tank behind a symmetry plane through the column's centre.

    'auto': on for the built-in rigid column (its contact force is doubled), off for an
    elastic or a user's solid (their load would be one-sided) or an off-centre column.
    """
    s = v["symmetry"]
    if s == "off":
        return False
    if s == "on":
        if not centred:
            raise ParameterError(
                "parameter 'symmetry' = 'on' needs the column on the tank's centre line "
                "(column_y = tank centre); allowed: 'auto' or 'off' for an off-centre column"
            )
        if v["solid"] == "elastic" or user_solid:
            raise ParameterError(
                "parameter 'symmetry' = 'on' is allowed only with the built-in rigid column "
                "(an elastic or user solid would carry a one-sided load); use 'auto' or 'off'"
            )
        return True
    return centred and v["solid"] == "rigid" and not user_solid


def check_section(v: dict) -> None:
    if v["section"] == "hollow-cylinder" and v["inner_diameter"] >= v["column_size"]:
        raise ParameterError(
            f"parameter 'inner_diameter' = {v['inner_diameter']!r} m must be smaller than the "
            f"outer diameter column_size = {v['column_size']!r} m"
        )
    if v["element_size"] > v["column_size"]:
        raise ParameterError(
            f"parameter 'element_size' = {v['element_size']!r} m is outside the allowed range "
            f"(0, column_size = {v['column_size']:g}] m"
        )


def outline(v: dict, center) -> np.ndarray:
    """(k, 2) counter-clockwise outer outline of the column's cross-section, m."""
    from coupling.shapes import section_polygon

    return section_polygon(
        v["section"], center, v["column_size"], inner_diameter=v["inner_diameter"],
        n_around=v["n_around"], element_size=v["element_size"],
    )  # fmt: skip


def outside_distance(xy: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Lower bound of the distance (m) from points (n, 2) to a convex CCW polygon (k, 2).

    max over edges of the outward edge distance: exact next to a face, below the true
    distance near a vertex; negative inside. Used to clear particles from the column with a
    margin, so it errs on the side of removing a few more.
    """
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    t = b - a
    n = np.stack([t[:, 1], -t[:, 0]], axis=1) / np.linalg.norm(t, axis=1)[:, None]
    d = np.einsum("pkd,kd->pk", xy[:, None, :] - a[None, :, :], n)
    return d.max(axis=1)


def tank_walls(lo, hi, dp: float, layers: int, half: bool) -> np.ndarray:
    """Wall particles around the tank [lo, hi] (3D), open at the top and, if half, at y-."""
    from fluid_sph import boundaries

    open_sides = ("z+", "y-") if half else ("z+",)
    return boundaries.box_walls(lo, hi, dp, layers, open_sides=open_sides)


def tank_fluid(v: dict, tank_lo, tank_hi, blocks, polygon, thickness: float, half: bool,
               plane_y: float, expected_speed: float):  # fmt: skip
    """The water of a column scene: lattice blocks at hydrostatic rest in a walled tank.

    Args:
        v: the scene's parameter values. tank_lo, tank_hi: (3,) the tank's inside, m (its
            y- side is the symmetry plane when ``half``). blocks: [(lo, hi)] water blocks, m.
        polygon: (k, 2) the column's outline; particles closer than ``thickness`` (the
            contact thickness, m) to it, or inside it, are left out.
        half: a symmetry plane y = ``plane_y`` (m) replaces the tank's y- half.
        expected_speed: the largest flow speed expected, m/s (sets the auto sound speed).

    Returns:
        (FluidSolver, wall layers, sound speed C in m/s).
    """
    from fluid_sph import boundaries, setup
    from fluid_sph.solver import FluidSolver

    from . import common

    dp, g = v["dp"], v["gravity"]
    fx = np.concatenate([setup.block(lo, hi, dp) for lo, hi in blocks])
    keep = outside_distance(fx[:, :2], polygon) >= thickness * (1.0 - 1e-6)
    # a block side that is not a whole number of spacings rounds up to one layer more when
    # its fraction is >= 1/2, which puts that layer on the wall's first layer (e.g. the
    # moving column's half width 0.15 m at dp 0.02 m: 7.5 spacings): keep the water half a
    # spacing inside every walled side, as on a whole number of spacings
    tol = 0.5 * dp * (1.0 - 1e-6)
    lo, hi = np.asarray(tank_lo, dtype=float), np.asarray(tank_hi, dtype=float)
    keep &= (fx[:, 0] <= hi[0] - tol) & (fx[:, 1] <= hi[1] - tol)  # the top is open
    keep &= (fx[:, 0] >= lo[0] + tol) & (fx[:, 2] >= lo[2] + tol)
    keep &= half | (fx[:, 1] >= lo[1] + tol)  # y-: the symmetry plane when half
    fx = np.ascontiguousarray(fx[keep])
    layers = layers_for(v)
    wx = tank_walls(tank_lo, tank_hi, dp, layers, half)
    c = common.sound_speed(v, expected_speed)
    eos = common.eos_params(v, c)
    state = setup.at_rest(fx, wx, 1, dp, eos, g, common.initial_energy(v), blocks)
    margin = (layers + 2) * dp
    dom_lo = np.asarray(tank_lo, dtype=float) - margin
    dom_hi = np.asarray(tank_hi, dtype=float) + margin
    dom_hi[-1] = tank_hi[-1] + max(0.5, 10 * dp)  # splashes above the walls
    planes = [boundaries.SymmetryPlane(1, plane_y, 1)] if half else []
    cfg = common.fluid_config(v, eos, dom_lo, dom_hi, symmetry=planes)
    return FluidSolver(cfg, state), layers, c


def layers_for(v: dict) -> int:
    from fluid_sph.solver import wall_layers

    return v["wall_layers"] or wall_layers(v["h_factor"], v["kernel"])


def rigid_column(v: dict, polygon, z0: float, z1: float, velocity=None, name="column"):
    """The column's side faces as a rigid body: RigidFixed, or RigidPrescribed if velocity."""
    from coupling.rigid import RigidFixed, RigidPrescribed, segment_mass_from_total
    from coupling.shapes import layer_count, prism_surface, section_properties

    nz = layer_count(z1 - z0, v["element_size"])  # the elastic mesh's layers
    x, seg = prism_surface(polygon, z0, z1, nz)
    props = section_properties(v["section"], v["column_size"], v["inner_diameter"])
    mass = v["solid_density"] * props.get("wall_area_m2", props["area_m2"]) * (z1 - z0)
    sm = segment_mass_from_total(x, seg, mass)
    if velocity is None:
        return RigidFixed(x, seg, sm, name=name, record=False)
    return RigidPrescribed(x, seg, sm, velocity, name=name, record=False)


def elastic_column(v: dict, center, z0: float, z1: float, gravity: float, prescribed=None):
    """The column as a DOLFINx ElasticSolid (hexahedra), wetted on its outer faces.

    Clamped at the bottom when ``prescribed`` is None; otherwise its top face is driven with
    the prescribed velocity v(t) -> (3,) m/s (the paper drives the column).
    """
    import solid_dolfinx as sd

    sd.validate_material(v["youngs_modulus"], v["poisson_ratio"], v["solid_density"])
    tm = sd.column_mesh(
        v["section"], center=center, size=v["column_size"],
        inner_diameter=v["inner_diameter"], height=z1 - z0, element_size=v["element_size"],
        n_around=v["n_around"], z0=z0,
    )  # fmt: skip
    kw = {}
    if prescribed is None:
        kw["clamped"] = ["bottom"]
    else:
        kw["prescribed"] = {"top": prescribed}
    return sd.ElasticSolid(
        tm, youngs_modulus=v["youngs_modulus"], poisson_ratio=v["poisson_ratio"],
        density=v["solid_density"], wetted=["outer"],
        gravity=(0.0, 0.0, -gravity if v["column_gravity"] else 0.0),
        name="column", **kw,
    )  # fmt: skip


def floor_cover(polygon: np.ndarray, z_top: float, solid):
    """The cover provider of a column (:meth:`fluid_sph.solver.FluidSolver.set_cover_provider`).

    The wall particles below ``z_top`` (m) inside the column's outline ``polygon`` (k, 2),
    moved by the mean horizontal displacement of the solid's surface nodes
    (``surface_state``): the floor's particles under the column, fixed or driven.

    Returns:
        ``covered(x, kind) -> (c,) int64`` indices of those wall particles.
    """
    poly0 = np.asarray(polygon, dtype=np.float64)
    lo0, hi0 = poly0.min(axis=0), poly0.max(axis=0)

    def centre():
        xn = np.asarray(solid.surface_state()[0])
        return xn[:, :2].mean(axis=0) if xn.size else np.zeros(2)

    c0 = centre()

    def covered(x, kind):
        shift = centre() - c0
        lo, hi = lo0 + shift, hi0 + shift
        cand = np.flatnonzero(
            (kind != 0) & (x[:, 2] < z_top)
            & (x[:, 0] > lo[0]) & (x[:, 0] < hi[0]) & (x[:, 1] > lo[1]) & (x[:, 1] < hi[1])
        )  # fmt: skip
        if cand.size == 0:
            return cand
        return cand[outside_distance(x[cand, :2], poly0 + shift) < 0.0]

    return covered


def check_user_solid(solid, tank_lo, tank_hi) -> None:
    """A user's solid must be 3D, have wetted quads and lie inside the tank."""
    from coupling.protocols import SolidSolver

    if not isinstance(solid, SolidSolver):
        missing = [
            m for m in ("dim", "time", "surface", "surface_state", "apply_surface_forces",
                        "advance", "stable_dt") if not hasattr(solid, m)
        ]  # fmt: skip
        raise ParameterError(
            f"solid {type(solid).__name__} does not meet coupling.protocols.SolidSolver "
            f"(missing: {', '.join(missing)})"
        )
    if int(solid.dim) != 3:
        raise ParameterError(f"solid has dim {solid.dim}; this scene is 3D: allowed dim 3")
    try:
        topo = solid.surface()
        segs = np.asarray(topo.segments)
    except Exception as exc:
        raise ParameterError(f"solid.surface() failed: {exc}") from None
    if segs.ndim != 2 or segs.shape[0] == 0 or segs.shape[1] != 4:
        raise ParameterError(
            f"solid's wetted segments have shape {segs.shape}; allowed (m >= 1, 4) quads in 3D"
        )
    x, _ = solid.surface_state()
    x = np.asarray(x)
    lo, hi = np.asarray(tank_lo), np.asarray(tank_hi)
    if np.any(x.min(axis=0) < lo - 1e-9) or np.any(x[:, :2].max(axis=0) > hi[:2] + 1e-9):
        raise ParameterError(
            f"solid's surface spans [{x.min(axis=0).round(4).tolist()}, "
            f"{x.max(axis=0).round(4).tolist()}] m, outside the tank "
            f"[{lo.tolist()}, {hi.tolist()}] m"
        )


def shepard_velocity(fluid, point: np.ndarray) -> np.ndarray:
    """Kernel-weighted (Shepard) fluid velocity (dim,) at ``point``, m/s; NaN if no water."""
    s, total, _ = common.partial(fluid)  # this rank's particles, summed over the ranks
    cfg = fluid.cfg
    # the fluid particles in the slab |x - x_probe| < support first, then their distances:
    # a masked copy of every fluid particle's position cost 2-3 ms a step at 170,000
    # particles, the slab about 8x less (the same particles, the same sums)
    c = np.flatnonzero((np.abs(s.x[:, 0] - point[0]) < cfg.support) & (s.kind == 0))
    d = s.x[c] - point
    r2 = np.einsum("ij,ij->i", d, d)
    near = r2 < cfg.support**2
    idx, r2 = c[near], r2[near]
    wk = kernel_w(np.sqrt(r2), cfg.h, cfg.kernel, cfg.dim) * s.m[idx] / s.rho[idx]
    sums = total(np.concatenate([(wk[:, None] * s.v[idx]).sum(axis=0), [wk.sum()]]))
    if sums[-1] <= 0:
        return np.full(cfg.dim, math.nan)
    return sums[:-1] / sums[-1]


def _highest_fluid(x, kind, points_xy, radius: float, maximum) -> np.ndarray:
    """(n,) height (m) of the highest fluid particle within horizontal distance ``radius``
    of each of ``points_xy`` (n, 2) m, -inf where there is none; one pass over the fluid
    particles in the points' bounding box, combined over MPI ranks by ``maximum`` (an
    element-wise max of the array; None: this process holds every particle)."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    lo, hi = pts.min(axis=0) - radius, pts.max(axis=0) + radius
    c0, c1 = x[:, 0], x[:, 1]
    near = np.flatnonzero((c0 > lo[0]) & (c0 < hi[0]) & (c1 > lo[1]) & (c1 < hi[1]) & (kind == 0))
    top = np.full(pts.shape[0], -math.inf)
    if near.size:
        d = x[near, :2][:, None, :] - pts[None, :, :]
        inside = np.einsum("cnd,cnd->cn", d, d) < radius * radius
        top = np.where(inside, x[near, 2][:, None], -math.inf).max(axis=0)
    if maximum is not None:
        top = np.asarray(maximum(top), dtype=np.float64)
    return top


def waterline_points(polygon: np.ndarray, offset: float, n: int) -> np.ndarray:
    """``n`` points (n, 2) m equally spaced in arc length round a convex CCW outline
    ``polygon`` (k, 2), each pushed ``offset`` m out along its edge's outward normal,
    counter-clockwise from the point where the ray from the outline's centroid along +x
    leaves it (the leading face's centre line, for a column moving along +x)."""
    a = np.asarray(polygon, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    normal = np.stack([seg[:, 1], -seg[:, 0]], axis=1) / length[:, None]
    cy = a[:, 1].mean()
    cum = np.concatenate([[0.0], np.cumsum(length)])
    # the edge that the ray y = cy, x > centroid crosses (a CCW outline crosses it upwards)
    up = (a[:, 1] <= cy) & (b[:, 1] > cy)
    k0 = int(np.flatnonzero(up)[0])
    s0 = cum[k0] + length[k0] * (cy - a[k0, 1]) / (b[k0, 1] - a[k0, 1])
    s = (s0 + cum[-1] * np.arange(n) / n) % cum[-1]
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, a.shape[0] - 1)
    frac = (s - cum[k]) / length[k]
    return a[k] + frac[:, None] * seg[k] + offset * normal[k]


def surface_elevation_around(
    x, kind, points_xy, radius: float, dp: float, depth: float, maximum=None
) -> np.ndarray:
    """Free-surface elevation (m) above the still depth at several horizontal points.

    :func:`surface_elevation` at each of ``points_xy`` (n, 2), in one pass over the fluid
    particles near them and one reduction over the ranks; -depth (a dry face: wetted
    height 0) where no fluid particle is within ``radius``.

    Returns:
        (n,) eta, m.
    """
    top = _highest_fluid(x, kind, points_xy, radius, maximum)
    return np.where(np.isfinite(top), top + 0.5 * dp - depth, -depth)


def surface_elevation(
    x, kind, point_xy, radius: float, dp: float, depth: float, maximum=None
) -> float:
    """Free-surface elevation eta (m) above the still depth next to a horizontal point.

    The surface is taken half a spacing above the highest fluid particle whose horizontal
    distance to ``point_xy`` is below ``radius`` (a column of the lattice holds its top
    particle dp/2 below the surface). NaN when no fluid particle is that close.

    Args:
        x: (N, 3) positions, m. kind: (N,) 0 = fluid. point_xy: (2,) m.
        radius: horizontal search radius, m. dp: particle spacing, m. depth: still depth h, m.
        maximum: combines the highest particle over MPI ranks (``common.partial``'s third
            item) when x holds one rank's particles; None: x holds them all.
    """
    top = float(_highest_fluid(x, kind, point_xy, radius, maximum)[0])
    if top == -math.inf:
        return math.nan
    return float(top + 0.5 * dp - depth)
