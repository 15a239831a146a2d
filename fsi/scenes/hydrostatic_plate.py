"""Scene ``hydrostatic-plate``: a 2 m water column at rest on a clamped aluminium plate.

Section 4.1 of the seed paper (Fig. 3, Table 2): water 1 m wide and 2 m deep on a plate 1 m
long and 0.05 m thick (E = 67.5 GPa, nu = 0.34, rho = 2700 kg/m^3) clamped at both ends. The
fluid's sides are symmetry planes (x = 0 and x = L; in 3D also y = 0 and y = width); its only
support is the plate (no wall particles under it), through the penalty node-to-surface
contact and, by default, the pressure of the fluid's mirror images across the plate's top
face (``surface_ghosts``, below): the first particle layer starts one contact thickness
(dp / 2 by default) above the plate's top face, at hydrostatic rest (less the preload,
below, without the images).

Geometry: 2D plane strain (x along the plate, y up; every force per metre of width) or a 3D
slice (``dim=3``: x along the plate, y across a slice of ``slice_width``, z up; the plate's
faces y = 0 and y = width on rollers, which reproduces plane strain). The plate occupies
[0, L] x [0, t] (x [0, width] in 3D) and the water [0, L] x [t + c - dp/2, t + c - dp/2 + H],
c the contact thickness.

Solid: ``solid=elastic`` is the DOLFINx plate (solid_dolfinx.ElasticSolid, element sizes
0.025 x 0.0125 m, incompatible modes by default), self weight included; ``solid=rigid`` is a
RigidFixed top face with the same segments and segment masses (no DOLFINx needed).

Gauges (history.csv):
    deflection_mid_m: vertical displacement of the plate at mid-span, mid-plane (0 if rigid).
    p_center_Pa: pressure on the plate at its centre, measured by the coupling: the downward
        force (springs and mirror images) on the surface nodes within ``p_window`` of the
        centre divided by their tributary area (length in 2D), i.e. what the plate feels.
    p_fluid_center_Pa: Shepard (kernel-weighted) pressure of the fluid particles at the
        plate's top face, mid-span (truncated kernel: it averages the lowest layers).
    fz_contact_N: total downward force of the fluid on the plate (springs and mirror
        images), N (N/m in 2D).
    weight_N: the water's weight, sum of m g over the fluid particles, N (N/m in 2D).
    contacts: particles in contact; penetration_max_m: deepest penetration (eq 31);
    ke_J: fluid kinetic energy (J, J/m in 2D); vmax_m_s: largest particle speed.

Reference (``/work/shared/data/README.md``): clamped-clamped plate theory with self weight,
``w_mid = -(1/384) g (rho_f H + rho_s t) L^4 / D``, ``D = E t^3 / (12 (1 - nu^2))``
(-6.86e-5 m computed from the parameters; the README rounds it to -6.85e-5), and the pressure
rho_f g H (19.62 kPa). Results are the means over the last ``settle_fraction`` of the run.

What the defaults are and why (measured on this scene, 2D, dp = 0.02 m, C auto = 44 m/s):

* ``policy=subcycle``: the aluminium's stable step (1.8e-6 s) is 60 times below the fluid's
  (1.1e-4 s); the global step of eq 35 would cost 60 times more rate evaluations.
* ``surface_ghosts=true`` (coupling.surface_ghosts): the particles next to the plate have no
  neighbours below them (no wall particles, only the penalty springs), so their kernel sums
  are truncated and the pressure term P_i / rho_i^2 sum_j m_j grad W_ij of the first layer
  is unbalanced: each first-layer particle is pushed onto the frictionless contact and away
  from its neighbours by about the full pressure over one spacing. With the fluid's default
  alpha (0.02) the second layer then sinks between first-layer particles, which slide
  apart (growth ~100 1/s, whatever C, lambda or kernel): the bottom of the column is
  disordered after 0.1-0.3 s, the contact force swings by 35 % of the weight and the
  deflection by 76 % (1.5 s run). Monaghan alpha = 2 only delayed it (beyond 1.3 s).
  Mirror images of the particles across the plate's top face (positions, free-slip
  velocities, pressures extrapolated hydrostatically) complete those sums for every rates
  evaluation; the force of the fluid on the images goes to the plate's nodes with the
  springs' (action = reaction), so the plate carries the same weight. At alpha = 0.02 the
  first layer then stays at its height and the column at rest (3 s, 2D: deflection
  +0.9 %, its spread over the last second 4 % of it, contact force spread 0.09 % of the
  weight). Measured alternatives: alpha = 2 without images (above); images whose velocity
  copies the particle's (no continuity with the wall) let the rigid-plate column drift
  (vmax 2e-4 -> 1.7e-2 m/s in 0.15 s).
* ``ghost_velocity=zero``: the images are those of a surface at rest. With the plate's
  velocity (``solid``) the sub-cycled plate lags the fluid by about one fluid step, and
  through the images' continuity term that lag feeds the plate's 1.4 kHz mode (growth
  ~40 1/s, 0.15 s runs); the plate's motion (tenths of a mm/s here) still reaches the
  fluid through the images' positions and the springs.
* ``preload=true`` applies only with ``surface_ghosts=false``: with the penalty springs
  alone the first layer, exactly one contact thickness above the plate, carries nothing at
  t = 0; the column drops by the static penetration (0.38 mm) and an acoustic pulse (+35 %
  of the weight on the plate) runs up and down the column for the whole run (a round trip
  4H / c ~ 0.15 s, ~18 % decay per trip). Lowering the water by that penetration (computed
  from eq 33 with the coupler's first step as dt_c) starts the springs at the weight; the
  pulse goes away. With the images the column rests on their pressure from the start
  (the springs carry nothing at rest), so nothing is lowered.
* Monaghan ``alpha`` is the fluid's default, 0.02 (it was 2 here before the images).
* ``solid_damping=0`` (as the paper): the plate settles by radiating into the water.
* The model's water weighs 0.83 % less than rho0 g H: the Gruneisen EOS has a 33.8 kPa
  background pressure, so P = 0 at the free surface means rho < rho0 (C = 44 m/s); the
  contact pressure follows the model's weight (``weight_over_rho0_g_H_area``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from coupling.contact import PenaltyContact
from coupling.coupler import CouplerSettings
from fluid_sph import boundaries, setup
from fluid_sph.solver import FluidSolver, wall_layers
from fluid_sph.state import ParticleState

from ..params import Param, ParameterError
from ..scene import Gauge, Reference, Scene
from . import common

LEAVES_OUT = [
    "the tank's side walls: symmetry planes x = 0 and x = L (and y = 0, y = width in 3D) hold "
    "the column, as the paper's Fig 3 (no wall particles, no wall friction; side_walls=true "
    "puts wall particles at x = 0 and x = L instead)",
    "the third dimension by default (2D plane strain; --dim 3 is a slice of slice_width "
    "with rollers on the plate's faces, which reproduces plane strain)",
    "plate damping (solid_damping = 0, as the paper: it settles by radiating into the water)",
]


#: the solvers whose Numba kernels fsi.precompile compiles before the first step
PRECOMPILE = ("fluid", "contact")
PARAMS = common.fluid_params(dp=0.02, t_end=1.0, field_interval=0.1) + [
    Param("plate_length", 1.0, "m", "plate span L between the clamped ends (= water width)",
          low=0.0, low_open=True, high=100.0),
    Param("plate_thickness", 0.05, "m", "plate thickness t", low=0.0, low_open=True, high=10.0),
    Param("water_depth", 2.0, "m", "water depth H above the plate", low=0.0, low_open=True,
          high=100.0),
    Param("slice_width", 0.08, "m", "width of the 3D slice (ignored in 2D)", low=0.0,
          low_open=True, high=10.0),
    Param("youngs_modulus", 67.5e9, "Pa", "plate Young's modulus E", low=0.0, low_open=True),
    Param("poisson_ratio", 0.34, "-", "plate Poisson ratio nu", low=-1.0, high=0.5,
          low_open=True, high_open=True),
    Param("solid_density", 2700.0, "kg/m^3", "plate density rho_s", low=0.0, low_open=True),
    Param("element_size_x", 0.025, "m", "plate element size along the span", low=0.0,
          low_open=True, high=10.0),
    Param("element_size_y", 0.0125, "m", "plate element size through the thickness", low=0.0,
          low_open=True, high=10.0),
    Param("formulation", "incompatible", "-",
          "plate element stiffness: incompatible modes or full (plain Q1/H8)",
          choices=("incompatible", "full")),
    Param("solid_damping", 0.0, "1/s",
          "mass-proportional damping alpha of the plate (0 = off, as the paper)", low=0.0,
          high=1e6),
    Param("solid", "elastic", "-", "elastic (DOLFINx plate) or rigid (RigidFixed top face)",
          choices=("elastic", "rigid")),
    Param("slsfac", 0.1, "-", "SLSFAC, penalty scale factor of eq 33", low=0.0, low_open=True,
          high=100.0),
    Param("contact_thickness", 0.0, "m", "contact thickness (0 = dp / 2)", low=0.0, high=1.0),
    Param("preload", True, "-",
          "start the water lowered by the static penetration of the penalty springs "
          "(false: first layer exactly one contact thickness above the plate); without "
          "surface_ghosts only: with them the springs carry nothing at rest"),
    Param("surface_ghosts", True, "-",
          "mirror images of the fluid across the plate's top face complete the kernel "
          "support there (coupling.surface_ghosts); false: the penalty springs alone"),
    Param("ghost_velocity", "zero", "-",
          "surface velocity of the mirror images: zero (a surface at rest) or solid (the "
          "plate's; with policy subcycle its lag makes the 1.4 kHz plate mode grow)",
          choices=("zero", "solid")),
    Param("policy", "subcycle", "-",
          "time step: global (one dt, eq 35) or subcycle (solid sub-steps per fluid step)",
          choices=("global", "subcycle")),
    Param("side_walls", False, "-",
          "wall particles (dynamic boundary, enough layers for the kernel support) beside "
          "the plate's ends instead of the symmetry planes x = 0 and x = L: what the "
          "planes save"),
    Param("settle_fraction", 0.3, "-", "final fraction of the run averaged for the results",
          low=0.01, high=1.0),
    Param("p_window", 0.1, "m", "half-width of the centre window of p_center_Pa", low=0.0,
          low_open=True, high=10.0),
]  # fmt: skip


def plate_theory_deflection(values: dict) -> float:
    """Clamped-clamped plate theory with self weight, mid-span deflection (m, negative down)."""
    v = values
    t = v["plate_thickness"]
    D = v["youngs_modulus"] * t**3 / (12.0 * (1.0 - v["poisson_ratio"] ** 2))
    q = v["gravity"] * (v["rho0"] * v["water_depth"] + v["solid_density"] * t)
    return -q * v["plate_length"] ** 4 / (384.0 * D)


def shear_factor(values: dict) -> float:
    """Timoshenko factor w_T / w_EB = 1 + 8 (t/L)^2 / (kappa (1 - nu)), kappa = 5/6."""
    r = values["plate_thickness"] / values["plate_length"]
    return 1.0 + 8.0 * r * r / ((5.0 / 6.0) * (1.0 - values["poisson_ratio"]))


def _check(v: dict) -> tuple[float, float]:
    """Consistency checks between parameters; returns (contact thickness, slice width)."""
    dp, L, t = v["dp"], v["plate_length"], v["plate_thickness"]
    common.resolution_check(v, ("plate_length", L), ("water_depth", v["water_depth"]))
    for name, size, limit, lname in (
        ("element_size_x", v["element_size_x"], L, "plate_length"),
        ("element_size_y", v["element_size_y"], t, "plate_thickness"),
    ):
        if size > limit + 1e-12:
            raise ParameterError(
                f"parameter '{name}' = {size!r} m exceeds '{lname}' = {limit!r} m; "
                f"allowed (0, {limit:g}] m"
            )
    th = v["contact_thickness"] or 0.5 * dp
    if th > 2.0 * dp:
        raise ParameterError(
            f"parameter 'contact_thickness' = {v['contact_thickness']!r} m is outside the "
            f"allowed range [0, 2 dp = {2 * dp:g}] m (0 = dp / 2)"
        )
    width = v["slice_width"]
    if v["dim"] == 3 and width < 2.0 * dp - 1e-12:
        raise ParameterError(
            f"parameter 'slice_width' = {width!r} m is too narrow for dp = {dp} m: allowed "
            f">= 2 dp = {2 * dp:g} m"
        )
    return th, width


def _elastic(v: dict, dim: int, width: float):
    import solid_dolfinx as sd

    L, t = v["plate_length"], v["plate_thickness"]
    hx, hy = v["element_size_x"], v["element_size_y"]
    sd.validate_material(v["youngs_modulus"], v["poisson_ratio"], v["solid_density"])
    return common.clamped_plate(
        dim=dim, length=L, thickness=t, hx=hx, hy=hy, width=width,
        youngs_modulus=v["youngs_modulus"], poisson_ratio=v["poisson_ratio"],
        density=v["solid_density"], gravity=v["gravity"], damping=v["solid_damping"],
        formulation=v["formulation"],
    )  # fmt: skip


def _rigid(v: dict, dim: int, width: float):
    """RigidFixed top face with the elastic plate's segments and segment masses."""
    from coupling.rigid import RigidFixed, line_surface, rectangle_patch

    L, t = v["plate_length"], v["plate_thickness"]
    nx = max(1, round(L / v["element_size_x"]))
    cell = v["solid_density"] * (L / nx) * v["element_size_y"]  # kg/m of one element (2D)
    if dim == 2:
        x, seg = line_surface((L, t), (0.0, t), nx)  # right to left: outward normal +y
    else:
        nw = max(1, round(width / min(v["element_size_x"], width)))
        x, seg = rectangle_patch((0.0, 0.0, t), (L, 0.0, 0.0), (0.0, width, 0.0), nx, nw)
        cell *= width / nw
    # the elastic plate's segment mass: half an element (its top node layer, lumped mass)
    return RigidFixed(x, seg, 0.5 * cell, name="plate")


def _first_step_dt(fluid, solid, policy: str, beta: float) -> float:
    """The coupler's first step, s: beta min(fluid[, solid]) after the first rates.

    The rates are evaluated on a copy of the state (the solver reorders its particles), so
    the scene's fluid is untouched. This is the dt_c of eq 33 the coupler would take.
    """
    s = fluid.state
    copy = ParticleState(**{f.name: getattr(s, f.name).copy() for f in dataclasses.fields(s)})
    probe = FluidSolver(fluid.cfg, copy)
    probe.compute_rates()
    dt = probe.stable_dt()
    if policy == "global":
        dt = min(dt, solid.stable_dt())
    return beta * dt


def _static_penetration(state, topo, x_surf, coupling: CouplerSettings, g: float) -> float:
    """Penetration l (m) at which the first layer's penalty springs carry the water's weight.

    Each first-layer particle carries weight / (number of first-layer particles); its spring
    is k = 0.5 SLSFAC SFS SFM m1 m2 / (m1 + m2) / dt_c^2 (eq 33) on its master segment.
    """
    fl = state.kind == 0
    y = state.x[:, -1]
    first = fl & (y < y[fl].min() + 1e-9)
    contact = PenaltyContact(topo, dataclasses.replace(coupling.contact, dt_c=coupling.dt_c))
    proj = contact.project(state.x, x_surf, fluid=first)
    k = contact.stiffness(state.m[first], proj.segment[first])
    load = float(np.sum(state.m[fl]) * g) / int(first.sum())
    return float(np.mean(load / k))


def _tributary_area(x: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Area (length in 2D) of the surface attributed to each node: its share of segments."""
    from coupling.rigid import segment_areas

    a = segment_areas(x, segments)
    share = np.zeros(x.shape[0])
    k = segments.shape[1]
    for j in range(k):
        np.add.at(share, segments[:, j], a / k)
    return share


def build(values: dict) -> Scene:
    v = dict(values)
    dim, dp = v["dim"], v["dp"]
    L, t, H = v["plate_length"], v["plate_thickness"], v["water_depth"]
    th, width = _check(v)
    g = v["gravity"]

    # ---------------------------------------------------------------- solid
    solid = _elastic(v, dim, width) if v["solid"] == "elastic" else _rigid(v, dim, width)
    topo = solid.surface()
    x_surf, _ = solid.surface_state()

    # ---------------------------------------------------------------- fluid
    c = common.sound_speed(v, math.sqrt(g * H))
    eos = common.eos_params(v, c)
    lo = np.zeros(dim)
    hi = np.full(dim, width)
    hi[0] = L
    lo[-1] = t + th - 0.5 * dp  # first layer at one contact thickness above the plate
    hi[-1] = lo[-1] + H
    fx = setup.block(lo, hi, dp)
    walls = np.zeros((0, dim))
    planes = []
    if v["side_walls"]:
        # the tank's walls beside the plate's ends, from the first layer up to a tenth of
        # the depth above the surface; open below (the plate) and, in 3D, across the slice
        top = hi.copy()
        top[-1] += 0.1 * H
        layers = wall_layers(v["h_factor"], v["kernel"])
        shut = ("y-", "y+") if dim == 2 else ("y-", "y+", "z-", "z+")
        walls = boundaries.box_walls(lo, top, dp, layers, open_sides=shut)
    else:
        planes = [boundaries.SymmetryPlane(0, 0.0, 1), boundaries.SymmetryPlane(0, L, -1)]
    state = setup.at_rest(fx, walls, 1, dp, eos, g, common.initial_energy(v), [(lo, hi)])
    if dim == 3:
        planes += [boundaries.SymmetryPlane(1, 0.0, 1), boundaries.SymmetryPlane(1, width, -1)]
    dom_lo = lo - 2.0 * dp
    dom_hi = hi + 2.0 * dp
    dom_lo[-1] = 0.0  # below the plate's top face by a plate thickness: a leak
    dom_hi[-1] = hi[-1] + H
    cfg = common.fluid_config(v, eos, dom_lo, dom_hi, symmetry=planes)
    fluid = FluidSolver(cfg, state)
    ghosts = bool(v["surface_ghosts"])
    coupling = CouplerSettings.from_spacing(
        dp, policy=v["policy"], thickness=th, slsfac=v["slsfac"], surface_ghosts=ghosts,
        ghost_velocity=v["ghost_velocity"],
    )  # fmt: skip
    preload = 0.0
    if v["preload"] and not ghosts:
        dt_c = _first_step_dt(fluid, solid, v["policy"], v["dt_scale"])
        coupling = dataclasses.replace(coupling, dt_c=dt_c)
        preload = _static_penetration(state, topo, x_surf, coupling, g)
        state.x[state.kind == 0, -1] -= preload
        fluid = FluidSolver(cfg, state)  # a fresh solver on the lowered state
        coupling = dataclasses.replace(coupling, overlap_tolerance=preload + 1e-3 * th)

    # ---------------------------------------------------------------- gauges
    fl_mask = state.kind == 0
    weight = float(np.sum(state.m[fl_mask]) * g)
    area_plate = L * (width if dim == 3 else 1.0)
    trib = _tributary_area(x_surf, topo.segments)
    window = np.abs(x_surf[:, 0] - 0.5 * L) <= v["p_window"] + 1e-9
    window_area = float(trib[window].sum())
    mid = np.array([0.5 * L, 0.5 * width, 0.5 * t] if dim == 3 else [0.5 * L, 0.5 * t])
    top_centre = mid.copy()
    top_centre[-1] = t
    elastic = v["solid"] == "elastic"

    def plate(pr):
        w = pr.solid.deflection_at(mid) if elastic else 0.0
        res = getattr(pr, "contact", None)
        if res is None:
            p_c = math.nan
        else:
            p_c = -float(res.node_forces[window, -1].sum()) / window_area
        fz = -float(pr.contact_force[-1]) if pr.contact_force is not None else math.nan
        return [w, p_c, common.shepard_pressure(pr.fluid, top_centre), fz, weight]

    def contact_stats(pr):
        res = getattr(pr, "contact", None)
        n = res.n_contacts if res is not None else 0
        pen = res.max_penetration if res is not None else 0.0
        s, total, largest = common.partial(pr.fluid)  # this rank's, over the ranks
        fl = s.kind == 0
        v2 = (s.v[fl] ** 2).sum(axis=1)
        ke = 0.5 * float(total([np.sum(s.m[fl] * v2)])[0])
        return [n, pen, ke, float(np.sqrt(largest(float(v2.max()) if v2.size else 0.0)))]

    # ---------------------------------------------------------------- results
    w_ref = plate_theory_deflection(v)
    w_shear = w_ref * shear_factor(v)
    p_ref = v["rho0"] * g * H
    # the same formula with the model's water weight (the EOS makes it differ from rho0 g H)
    w_weight = (
        w_ref
        * (weight / area_plate + v["solid_density"] * g * t)
        / (p_ref + v["solid_density"] * g * t)
    )

    def results(hist, scene):
        tt = hist["t"]
        late = tt >= tt[-1] * (1.0 - v["settle_fraction"]) - 1e-12
        if not late.any():
            late = np.ones_like(tt, dtype=bool)

        def mean(col):
            return float(np.mean(hist[col][late]))

        def spread(col):
            return float(np.max(hist[col][late]) - np.min(hist[col][late]))

        w, pc, pf, fz = (
            mean(c) for c in ("deflection_mid_m", "p_center_Pa", "p_fluid_center_Pa",
                              "fz_contact_N")
        )  # fmt: skip
        out = {
            "settled_from_s": float(tt[late][0]),
            "deflection_mid_m": w,
            "deflection_reference_m": w_ref,
            "deflection_relative_error": (w / w_ref - 1.0) if elastic else math.nan,
            "deflection_spread_m": spread("deflection_mid_m"),
            "deflection_reference_with_shear_m": w_shear,
            "deflection_relative_error_vs_shear": (w / w_shear - 1.0) if elastic else math.nan,
            "deflection_theory_actual_weight_m": w_weight,
            "deflection_relative_error_vs_actual_weight": (w / w_weight - 1.0)
            if elastic
            else math.nan,
            "p_center_Pa": pc,
            "p_reference_Pa": p_ref,
            "p_center_relative_error": pc / p_ref - 1.0,
            "p_center_spread_Pa": spread("p_center_Pa"),
            "p_fluid_center_Pa": pf,
            "p_fluid_center_relative_error": pf / p_ref - 1.0,
            "fz_contact_N": fz,
            "weight_N": weight,
            "force_over_weight": fz / weight,
            "fz_contact_spread_N": spread("fz_contact_N"),
            "weight_over_rho0_g_H_area": weight / (p_ref * area_plate),
            "vmax_late_m_s": float(np.max(hist["vmax_m_s"][late])),
            "penetration_late_m": mean("penetration_max_m"),
            "primary_error_metric": "deflection_relative_error"
            if elastic
            else "p_center_relative_error",
        }
        return out

    notes = [
        f"sound speed C = {c:.4g} m/s ({'auto' if v['sound_speed'] == 0 else 'set'}); "
        f"h = {v['h_factor'] * dp:.4g} m",
        f"contact thickness {th:g} m, SLSFAC {v['slsfac']:g}, policy {v['policy']}; "
        f"dt_c of eq 33 = the first coupled step's dt"
        + (f" = {coupling.dt_c:.4g} s (predicted by the scene for the preload)" if preload else ""),
        (
            f"surface ghosts: mirror images of the particles within {fluid.cfg.support:.4g} m "
            "(one kernel support) of the plate's top face complete their kernel sums; their "
            "pressure load goes to the plate with the springs' (coupling.surface_ghosts); "
            f"image surface velocity: {v['ghost_velocity']}; the springs carry nothing at "
            "rest, so there is no preload"
        )
        if ghosts
        else (
            f"preload: water lowered by {preload:.4g} m, the static penetration of the first "
            "layer's penalty springs under the water's weight (no start-up drop)"
            if preload
            else "no preload: the first layer starts at the contact thickness, unsupported; "
            "its drop to the static penetration launches an acoustic pulse in the column"
        ),
        f"Monaghan alpha = {v['alpha']:g}"
        + (
            ""
            if ghosts
            else " (without surface ghosts the second particle layer on the frictionless "
            "contact is unstable; alpha >= 1 slows it, see the module docstring)"
        ),
        f"fluid: {int(fl_mask.sum())} particles, first layer at y = {lo[-1] + 0.5 * dp:.4g} m "
        f"(plate top at {t:g} m); weight {weight:.6g} N{'/m' if dim == 2 else ''} vs "
        f"rho0 g H L = {p_ref * area_plate:.6g} (EOS background pressure "
        f"{common.background_pressure(v):.4g} Pa: the column starts at P = 0 on top)",
        "p_center_Pa = downward force (springs + images) on the surface nodes with |x - L/2| <= "
        f"{v['p_window']:g} m over their tributary area ({window_area:.4g} "
        f"m{'^2' if dim == 3 else ''}); p_fluid_center_Pa = Shepard pressure at the top face",
        f"plate theory w_mid = {w_ref:.4e} m (with Timoshenko shear {w_shear:.4e} m; with the "
        f"model's actual water weight {w_weight:.4e} m)",
        f"solid: {v['solid']}" + (f" ({solid.describe()})" if elastic else ""),
        (
            f"side walls: {int(np.count_nonzero(~fl_mask))} wall particles at x = 0 and x = L "
            "(instead of the symmetry planes there)"
        )
        if v["side_walls"]
        else "sides x = 0 and x = L: symmetry planes (no wall particles)",
    ]
    if dim == 3:
        notes.append(
            f"3D slice of width {width:g} m: symmetry planes y = 0 and y = width for the fluid, "
            "rollers (u_y = 0) on the plate's faces y = 0 and y = width"
        )
    return Scene(
        name="hydrostatic-plate",
        params=v,
        t_end=v["t_end"],
        dt_scale=v["dt_scale"],
        fluid=fluid,
        solid=solid,
        coupling=coupling,
        gauges=[
            Gauge(
                [
                    "deflection_mid_m",
                    "p_center_Pa",
                    "p_fluid_center_Pa",
                    "fz_contact_N",
                    "weight_N",
                ],
                plate,
            ),  # fmt: skip
            Gauge(["contacts", "penetration_max_m", "ke_J", "vmax_m_s"], contact_stats),
        ],
        results=results,
        plot_columns=["deflection_mid_m", "p_center_Pa", "fz_contact_N"],
        references=[
            Reference("deflection_mid_m", "plate theory (README)", w_ref),
            Reference("p_center_Pa", "rho_f g H", p_ref),
            Reference("fz_contact_N", "water weight", weight),
        ],
        field_interval=v["field_interval"],
        history_interval=v["history_interval"],
        notes=notes,
        snapshot_times=common.snapshot_times(v),
    )
