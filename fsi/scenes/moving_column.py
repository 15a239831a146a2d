"""Scene ``moving-column``: a column driven along x through still water (paper section 5).

Figs 16-23, Tables 8-9 of the seed paper: a tank 1.5 x 0.3 m in plan with water 0.1 m deep;
a column 0.4 m high standing on the floor with its centre at (x_start, tank centre line),
driven along +x: at rest for ``rest_time`` (0.2 s), a smooth ramp (half cosine, zero
acceleration at both ends) to ``top_speed`` (1.4 m/s) ending at ``ramp_end`` (0.35 s, Fig 18),
then the constant speed to ``t_end``, which must leave the column's leading face at least
``wall_clearance`` from the far wall. Sections (``section``): a hollow cylinder (outer D 0.12
m, inner 0.06 m, 12 elements around, 0.03 m layers: the paper's 156 elements), a square and a
diamond (side 0.12 m, the diamond's diagonal along x, elements 0.03 m). The column meets the
water only through the penalty contact on its outer faces; the hollow cylinder's bore is kept
dry (the paper sums the forces on the outer surfaces).

What the scene models and what it leaves out (``fsi show moving-column``):

* Prescribed motion of a rigid column by default (the paper drives the column;
  ``--set solid=elastic`` makes it acrylic hexahedra driven at the top face).
* A symmetry plane on the tank's centre line instead of the half tank beyond it (the
  column moves along the line; the contact force on the half is doubled).

Gauges (history.csv), every step:
    fx_N: x force of the water on the column from the contact (negative: it resists).
    eta_m: free-surface elevation at the column's leading face (half a spacing above the
        highest fluid particle within 1.5 dp of the point one contact thickness plus dp/2
        ahead of the face, on the centre line), minus the still depth.
    eta_around_m: the mean of the same elevation at points about dp apart round the
        column's outline, one contact thickness plus dp/2 out (-h where a face is dry):
        the mean wetted height of the section, minus h.
    eta_rear_m: the same at the trailing face's centre line.
    u_column_m_s, a_column_m_s2: the prescribed velocity and acceleration (analytic).
    x_column_m: the column's centre x.

Reference: the Morison force of eq 39 for still water with the column's motion,
``F = -(h + eta) [1/2 rho C_D D u_s|u_s| + rho A (C_M - 1) du_s/dt]`` (fsi.forces.
morison_force), with the framework's own eta history and with eta = 0 (and, as a second
reference, with the waterline's mean round the column, eta_around_m). D is the width normal
to x (the cylinder's D, the square's side, the diamond's diagonal size sqrt 2), A the area
inside the outer outline (pi D^2/4, size^2 for the square and the diamond). C_D and C_M from
Tables 8-9 by section (cylinder 1.2 / 2.0, square 1.6 / 2.186, diamond 1.5 / 2.194) unless set.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from coupling.coupler import CouplerSettings

from .. import forces
from ..params import Param, ParameterError
from ..scene import Gauge, Reference, Scene
from . import columns, common

#: Tables 8-9 (C_D, C_M)
COEFFICIENTS = {"hollow-cylinder": (1.2, 2.0), "square": (1.6, 2.186), "diamond": (1.5, 2.194)}

_fluid = common.fluid_params(dp=0.015, t_end=0.75, field_interval=0.05, dim=3)
_fluid = columns.replace_param(_fluid, "dim", choices=(3,), help="space dimension (3D only)")
# t_end 0.75 s: 0.4 s (4.7 diameters) at constant speed. With walls that pull (wall_tension
# = true), a particle that follows the column's rear face near the floor expanded without
# bound at dp = 0.015 m (rho 0.45 -> 0.25 rho0 within 0.001 s at 0.88 s, lambda 1.1; 0.78 s
# for the square) and the density guard stopped the run: the floor swept bare by the column
# pulled it; with the default tension-free, covered floor every lambda 1.1 / 1.2 run of the
# three sections completes 0.75 s
_solid = columns.solid_params(
    section="hollow-cylinder", element_size=0.03,
    symmetry_help="half tank behind a symmetry plane on the centre line: auto (rigid "
    "column), on, off",
    # the floor under the driven column is inside it, and the tank's walls do not pull: with
    # tension the floor that the column sweeps loses its water, its continuity density falls
    # (-0.3 MPa at C = 24 m/s, -2.2 MPa at 96 m/s under the cylinder) and pulls the water at
    # the column's foot into the faces, so the force grew with the sound speed (dp 0.02 m:
    # -31 N at C = 24 m/s, -83 N at 96 m/s; without: -21.5 / -24.6 N); see README
    cover_floor=True, wall_tension=False,
)  # fmt: skip
#: the solvers whose Numba kernels fsi.precompile compiles before the first step
PRECOMPILE = ("fluid", "contact")
PARAMS = _fluid + _solid + [
    Param("tank_length", 1.5, "m", "tank length (x)", low=0.1, high=100.0),
    Param("tank_width", 0.3, "m", "tank width (y)", low=0.05, high=100.0),
    Param("tank_height", 0.25, "m", "tank wall height (z)", low=0.02, high=100.0),
    Param("water_depth", 0.1, "m", "still water depth h", low=0.0, low_open=True, high=100.0),
    Param("column_height", 0.4, "m", "column height", low=0.0, low_open=True, high=100.0),
    Param("x_start", 0.2, "m", "column centre x at rest", low=0.0, high=100.0),
    Param("rest_time", 0.2, "s", "time at rest before the ramp", low=0.0, high=100.0),
    Param("ramp_end", 0.35, "s", "end of the acceleration ramp", low=0.0, low_open=True,
          high=100.0),
    Param("top_speed", 1.4, "m/s", "constant speed after the ramp", low=0.0, low_open=True,
          high=100.0),
    Param("wall_clearance", 0.1, "m", "least gap from the leading face to the far wall at "
          "t_end", low=0.0, high=100.0),
    Param("drag_coefficient", 0.0, "-", "C_D of eq 39 (0 = Table 8-9 value of the section)",
          low=0.0, high=100.0),
    Param("inertia_coefficient", 0.0, "-",
          "C_M of eq 39 (0 = Table 8-9 value of the section)", low=0.0, high=100.0),
    Param("phase_end", 0.0, "s", "end of the window of the constant-speed means (0 = t_end)",
          low=0.0, high=100.0),
    Param("eta_smoothing", 0.02, "s", "moving-average window of eta in the Morison force",
          low=0.0, high=10.0),
    Param("force_cutoff_hz", 20.0, "Hz", "cutoff of the zero-phase Butterworth force filter",
          low=0.0, low_open=True, high=1e5),
]  # fmt: skip

LEAVES_OUT = [
    "the column's deformation (prescribed rigid motion by default; --set solid=elastic)",
    "the half of the tank beyond the centre line (symmetry plane; --set symmetry=off)",
    "water in the hollow cylinder's bore (kept dry; only the outer faces are wetted)",
    "the floor's boundary particles under the column (inside it: in no sum; "
    "--set cover_floor=false keeps them)",
    "tension at the tank's walls (their pressure is floored at 0, so a floor the column "
    "sweeps bare does not pull the water; --set wall_tension=true)",
]


def velocity_profile(t, rest: float, ramp_end: float, speed: float):
    """Column velocity (m/s), acceleration (m/s^2) and travel (m) at times t (s).

    0 until ``rest``; a half-cosine ramp u = U (1 - cos(pi tau)) / 2, tau = (t - rest) /
    (ramp_end - rest), to ``ramp_end``; U after.
    """
    t = np.asarray(t, dtype=np.float64)
    T = ramp_end - rest
    tau = np.clip((t - rest) / T, 0.0, 1.0)
    u = speed * 0.5 * (1.0 - np.cos(np.pi * tau))
    a = np.where((t > rest) & (t < ramp_end), speed * np.pi / (2.0 * T) * np.sin(np.pi * tau), 0.0)
    ramp = speed * (0.5 * tau * T - T / (2.0 * np.pi) * np.sin(np.pi * tau))
    x = ramp + speed * np.maximum(t - ramp_end, 0.0)
    return u, a, x


def _check(v: dict) -> dict:
    if not v["ramp_end"] > v["rest_time"]:
        raise ParameterError(
            f"parameter 'ramp_end' = {v['ramp_end']!r} s must come after rest_time = "
            f"{v['rest_time']!r} s: allowed ramp_end in ({v['rest_time']:g}, inf) s"
        )
    common.resolution_check(v, ("water_depth", v["water_depth"]))
    L, W = v["tank_length"], v["tank_width"]
    props = _section(v)
    half = props["half_extent_m"]
    if half > 0.5 * W - v["dp"] or v["x_start"] - half < v["dp"]:
        raise ParameterError(
            f"column (x_start = {v['x_start']:g} m, section {v['section']} of size "
            f"{v['column_size']:g} m) lies outside the tank [0, {L:g}] x [0, {W:g}] m"
        )
    if v["water_depth"] > v["tank_height"] or v["water_depth"] > v["column_height"]:
        raise ParameterError(
            f"parameter 'water_depth' = {v['water_depth']!r} m exceeds tank_height "
            f"({v['tank_height']:g} m) or column_height ({v['column_height']:g} m)"
        )
    pe = v["phase_end"]
    if pe and not (v["ramp_end"] < pe <= v["t_end"]):
        raise ParameterError(
            f"parameter 'phase_end' = {pe!r} s is outside the allowed range: 0 (= t_end) or "
            f"(ramp_end, t_end] = ({v['ramp_end']:g}, {v['t_end']:g}] s"
        )
    _, _, travel = velocity_profile(v["t_end"], v["rest_time"], v["ramp_end"], v["top_speed"])
    lead = v["x_start"] + half + float(travel)
    limit = L - v["wall_clearance"]
    if lead > limit:
        u = v["top_speed"]
        t_max = v["ramp_end"] + (limit - v["x_start"] - half - 0.5 * u * (
            v["ramp_end"] - v["rest_time"])) / u  # fmt: skip
        raise ParameterError(
            f"parameter 't_end' = {v['t_end']!r} s brings the column's leading face to "
            f"x = {lead:.3f} m, past tank_length - wall_clearance = {limit:g} m: allowed "
            f"t_end <= {t_max:.3f} s"
        )
    return props


def _section(v: dict) -> dict:
    from coupling.shapes import section_properties

    props = section_properties(v["section"], v["column_size"], v["inner_diameter"])
    s = v["column_size"]
    # the sections are symmetric under a quarter turn: the same half extent along x and y
    half = {"hollow-cylinder": 0.5 * s, "square": 0.5 * s, "diamond": s / math.sqrt(2.0)}
    props["half_extent_m"] = half[v["section"]]
    return props


def build(values: dict, solid=None) -> Scene:
    v = dict(values)
    columns.check_section(v)
    props = _check(v)
    snap = common.snapshot_times(v)
    dp, g = v["dp"], v["gravity"]
    L, W, H, h = v["tank_length"], v["tank_width"], v["tank_height"], v["water_depth"]
    yc = 0.5 * W
    user_solid = solid is not None
    half = columns.use_symmetry(v, True, user_solid)
    th = v["contact_thickness"] or 0.5 * dp
    rest, ramp_end, speed = v["rest_time"], v["ramp_end"], v["top_speed"]

    # ---------------------------------------------------------------- fluid
    y_lo = yc if half else 0.0
    tank_lo = np.array([0.0, y_lo, 0.0])
    tank_hi = np.array([L, W, H])
    water_hi = np.array([L, W, h])
    polygon = columns.outline(v, (v["x_start"], yc))
    fluid, layers, c = columns.tank_fluid(
        v, tank_lo, tank_hi, [(tank_lo, water_hi)], polygon, th, half, yc,
        speed + math.sqrt(g * h),  # column speed + long-wave speed
    )  # fmt: skip
    state = fluid.state

    # ---------------------------------------------------------------- solid
    def vel(t):
        u, _, _ = velocity_profile(t, rest, ramp_end, speed)
        return np.array([float(u), 0.0, 0.0])

    z1 = v["column_height"]
    z0 = -layers * dp  # faces through the floor's boundary layers (dam_break_column.py)
    if user_solid:
        columns.check_user_solid(solid, (0.0, 0.0, 0.0), tank_hi)
        v["solid"] = f"user:{type(solid).__name__}"
    elif v["solid"] == "elastic":
        solid = columns.elastic_column(v, (v["x_start"], yc), z0, z1, g, prescribed=vel)
    else:
        solid = columns.rigid_column(v, polygon, z0, z1, velocity=vel)
    if v["cover_floor"] and not user_solid:
        # the floor's particles under the column are inside it (FluidSolver.set_cover_provider)
        fluid.set_cover_provider(columns.floor_cover(polygon, 0.0, solid))
    coupling = CouplerSettings.from_spacing(
        dp, policy=v["policy"], thickness=th, slsfac=v["slsfac"],
        surface_ghosts=bool(v["surface_ghosts"]),
        ghost_velocity="solid",  # the images move with the driven column
    )  # fmt: skip
    scale = 2.0 if half else 1.0
    c_d = v["drag_coefficient"] or COEFFICIENTS[v["section"]][0]
    c_m = v["inertia_coefficient"] or COEFFICIENTS[v["section"]][1]
    width, area = props["projected_width_m"], props["area_m2"]
    half_x = props["half_extent_m"]

    # ---------------------------------------------------------------- gauges
    def force(pr):
        f = pr.contact_force if pr.contact_force is not None else np.full(3, math.nan)
        res = getattr(pr, "contact", None)
        return [scale * float(f[0]), res.n_contacts if res is not None else 0]

    # the waterline round the column: n points (even, about dp apart) one contact thickness
    # plus dp/2 out from the faces; point 0 leads, point n/2 trails; in the half tank only
    # 0..n/2 hold water, and the mean counts 0 and n/2 once and the rest twice
    perimeter = float(np.sum(np.linalg.norm(polygon - np.roll(polygon, -1, axis=0), axis=1)))
    n_line = 2 * max(8, int(round(0.5 * perimeter / dp)))
    line0 = columns.waterline_points(polygon, th + 0.5 * dp, n_line)
    line_w = np.full(n_line, 1.0 / n_line)
    if half:
        line0 = line0[: n_line // 2 + 1]
        line_w = np.full(line0.shape[0], 2.0 / n_line)
        line_w[[0, -1]] = 1.0 / n_line
        line0[:, 1] = np.maximum(line0[:, 1], yc + 0.5 * dp)  # the water is at y > yc

    def motion(pr):
        u, a, x = velocity_profile(pr.t, rest, ramp_end, speed)
        lead = v["x_start"] + float(x) + half_x
        s, _, top_of = common.partial(pr.fluid)  # this rank's particles, max over ranks
        eta = columns.surface_elevation(
            s.x, s.kind, (lead + th + 0.5 * dp, yc + (0.5 * dp if half else 0.0)),
            1.5 * dp, dp, h, maximum=top_of,
        )  # fmt: skip
        line = line0 + np.array([float(x), 0.0])
        around = columns.surface_elevation_around(
            s.x, s.kind, line, 1.5 * dp, dp, h, maximum=top_of
        )
        return [eta, float(np.dot(line_w, around)), float(around[n_line // 2]), float(u), float(a),
                v["x_start"] + float(x)]  # fmt: skip

    gauges = [
        Gauge(["fx_N", "contacts"], force),
        Gauge(
            ["eta_m", "eta_around_m", "eta_rear_m", "u_column_m_s", "a_column_m_s2", "x_column_m"],
            motion,
        ),  # fmt: skip
    ]

    def results(hist, scene):
        return analyse(hist, v, c_d, c_m, width, area)

    def plots(hist, res, out_dir):
        return plot_forces(hist, res, v, c_d, c_m, width, area, out_dir)

    # eq 39 with eta = 0 needs only the prescribed motion: drawn on history.png's force panel
    # (forces.png adds the curves with the measured eta)
    t_m = np.linspace(0.0, v["t_end"], 1001)
    u_m, a_m, _ = velocity_profile(t_m, rest, ramp_end, speed)
    m_0 = forces.morison_force(
        u_m, a_m, np.zeros_like(t_m), depth=h, width=width, area=area, c_d=c_d, c_m=c_m,
        rho=v["rho0"],
    )  # fmt: skip

    n_fl = int(np.count_nonzero(state.kind == 0))
    notes = [
        f"sound speed C = {c:.4g} m/s ({'auto: (U + sqrt(g h)) x speed_factor' if v['sound_speed'] == 0 else 'set'}); "
        f"h = {v['h_factor'] * dp:.4g} m (smoothing); {layers} wall layers",
        f"section {v['section']}: D = {width:.4g} m (width normal to x), A = {area:.4g} m^2 "
        f"(inside the outer outline); C_D = {c_d:g}, C_M = {c_m:g} (eq 39 uses C_M - 1 in "
        "still water)",
        f"motion: rest to {rest:g} s, half-cosine ramp to {speed:g} m/s at {ramp_end:g} s",
        "symmetry plane on the centre line: half tank modelled, contact force x2"
        if half
        else "full tank (no symmetry plane)",
        f"particles: {n_fl} fluid, {state.n - n_fl} boundary; column {v['solid']}",
    ]
    return Scene(
        name="moving-column",
        params=v,
        t_end=v["t_end"],
        dt_scale=v["dt_scale"],
        fluid=fluid,
        solid=solid,
        coupling=coupling,
        gauges=gauges,
        results=results,
        plot_columns=["fx_N", "eta_m", "u_column_m_s"],
        references=[
            Reference("fx_N", "Morison eq 39, eta = 0 (the prescribed motion)", m_0, t=t_m),
            Reference("u_column_m_s", "top speed", speed),
        ],
        field_interval=v["field_interval"],
        history_interval=v["history_interval"],
        notes=notes,
        plots=plots,
        snapshot_times=snap,
        snapshot_view={
            "view": "auto",
            "slice_axis": 1,
            "slice_at": yc + (0.5 * dp if half else 0.0),
        },  # fmt: skip
        force_scale=scale,
    )


def _morison(hist, v, c_d, c_m, width, area, column="eta_m"):
    """Eq 39 with the eta history ``column`` (smoothed) and with eta = 0, N."""
    t = hist["t"]
    u, a, _ = velocity_profile(t, v["rest_time"], v["ramp_end"], v["top_speed"])
    eta = np.nan_to_num(hist[column]) if column in hist else np.zeros_like(t)
    if v["eta_smoothing"] > 0 and t.size > 4:
        eta = forces.lowpass(t, eta, 1.0 / v["eta_smoothing"], "moving-average")
    kw = dict(depth=v["water_depth"], width=width, area=area, c_d=c_d, c_m=c_m, rho=v["rho0"])
    return forces.morison_force(u, a, eta, **kw), forces.morison_force(u, a, 0.0 * eta, **kw)


def analyse(hist: dict, v: dict, c_d, c_m, width, area) -> dict:
    """Mean force over the constant-speed phase against eq 39 with and without eta."""
    t = hist["t"]
    fx = np.nan_to_num(hist["fx_N"])
    if t.size < 4:
        return {"error": "too few samples"}
    ff = forces.lowpass(t, fx, v["force_cutoff_hz"], "butterworth")
    m_eta, m_0 = _morison(hist, v, c_d, c_m, width, area)
    end = v["phase_end"] or v["t_end"]
    phase = (t >= v["ramp_end"]) & (t <= end + 1e-12)
    out: dict = {"constant_speed_phase_s": [v["ramp_end"], float(min(t[-1], end))]}
    if phase.sum() >= 2:
        f_mean = float(np.mean(fx[phase]))
        me, m0 = float(np.mean(m_eta[phase])), float(np.mean(m_0[phase]))
        if "eta_around_m" in hist:
            # the same with the waterline's mean round the column (the wetted height of the
            # whole section, not of its leading face): a second reference, not the goal's
            m_ar = _morison(hist, v, c_d, c_m, width, area, "eta_around_m")[0]
            ma = float(np.mean(m_ar[phase]))
            out.update(
                morison_with_eta_around_mean_N=ma,
                force_vs_morison_eta_around_relative_error=f_mean / ma - 1.0
                if ma != 0 else math.nan,
                eta_around_mean_m=float(np.mean(np.nan_to_num(hist["eta_around_m"])[phase])),
                eta_front_mean_m=float(np.mean(np.nan_to_num(hist["eta_m"])[phase])),
                eta_rear_mean_m=float(np.mean(np.nan_to_num(hist["eta_rear_m"])[phase])),
            )  # fmt: skip
        out.update(
            force_mean_N=f_mean,
            morison_with_eta_mean_N=me,
            morison_without_eta_mean_N=m0,
            force_vs_morison_eta_relative_error=f_mean / me - 1.0 if me != 0 else math.nan,
            force_vs_morison_0_relative_error=f_mean / m0 - 1.0 if m0 != 0 else math.nan,
            rms_force_minus_morison_eta_N=float(np.sqrt(np.mean((ff - m_eta)[phase] ** 2))),
            rms_force_minus_morison_0_N=float(np.sqrt(np.mean((ff - m_0)[phase] ** 2))),
        )
    eta = hist["eta_m"]
    if np.isfinite(eta).any():
        k = int(np.nanargmax(eta))
        out.update(eta_peak_m=float(eta[k]), eta_peak_time_s=float(t[k]))
    out.update(drag_coefficient=c_d, inertia_coefficient=c_m, width_D_m=width, area_A_m2=area)
    out["primary_error_metric"] = "force_vs_morison_eta_relative_error"
    return out


def plot_forces(hist, res, v, c_d, c_m, width, area, out_dir) -> list:
    """forces.png (Figs 20b/23: contact force vs Morison with and without eta) and eta.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = pathlib.Path(out_dir)
    t = hist["t"]
    fx = np.nan_to_num(hist["fx_N"])
    ff = forces.lowpass(t, fx, v["force_cutoff_hz"], "butterworth")
    m_eta, m_0 = _morison(hist, v, c_d, c_m, width, area)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(t, -fx, color="0.75", lw=0.5, label="SPH contact force (raw)")
    ax.plot(t, -ff, color="C0", lw=1.5, label=f"SPH, Butterworth {v['force_cutoff_hz']:g} Hz")
    ax.plot(t, -m_eta, "C3-", lw=1.2, label="Morison eq 39 with eta")
    ax.plot(t, -m_0, "C3--", lw=1.0, label="Morison eq 39, eta = 0")
    if "eta_around_m" in hist:
        m_ar = _morison(hist, v, c_d, c_m, width, area, "eta_around_m")[0]
        ax.plot(t, -m_ar, "C2-.", lw=1.0, label="Morison eq 39, eta averaged round the column")
    ax.axvline(v["ramp_end"], color="k", lw=0.5, ls=":")
    top = 1.6 * max(np.max(np.abs(ff)), np.max(np.abs(m_eta)), 1e-9)
    ax.set_ylim(-0.4 * top, top)  # the raw force's particle-scale spikes run off the axis
    ax.set_xlabel("time (s)")
    ax.set_ylabel("resistance -F_x on the column (N)")
    err = res.get("force_vs_morison_eta_relative_error", math.nan) if res else math.nan
    ax.set_title(
        f"moving-column ({v['section']}, dp = {v['dp']:g} m, lambda = {v['h_factor']:g})\n"
        f"constant-speed mean vs Morison with eta {100 * err:+.1f} %"
    )
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p1 = out_dir / "forces.png"
    fig.savefig(p1, dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(t, hist["eta_m"], "C0", lw=1, label="leading face (centre line)")
    if "eta_around_m" in hist:
        ax.plot(t, hist["eta_around_m"], "C2", lw=1, label="mean round the column")
        ax.plot(t, hist["eta_rear_m"], "C1", lw=1, label="trailing face (centre line)")
        ax.legend(fontsize=8, loc="upper left")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("eta (m)")
    ax.set_title(
        f"free-surface elevation at the column (peak at {res.get('eta_peak_time_s', math.nan):.3f} s)"
    )
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p2 = out_dir / "eta.png"
    fig.savefig(p2, dpi=120)
    plt.close(fig)
    return [p1, p2]
