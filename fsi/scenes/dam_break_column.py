"""Scene ``dam-break-column``: a dam-break wave on a square column (paper section 4.2).

The Yeh & Petroff experiment (SPHERIC Test 1; Figs 7-11, Tables 3-5 of the seed paper):
a tank 1.6 m long, 0.61 m wide and 0.75 m high; water 0.4 x 0.61 x 0.3 m at the left end
released at t = 0; a wet bed ``bed_depth`` (0.01 m) deep over the rest of the floor; a
0.12 x 0.12 x 0.75 m acrylic column (Table 3) fixed at its base with its centre at
(column_x, column_y) = (0.96, 0) m (x from the left wall, y from the tank's centre line, z up,
as ``/work/shared/data/README.md``). Tank walls: ``wall_layers`` layers (the paper's two) of
dynamic boundary particles; the column meets the water only through the penalty
node-to-surface contact on its side faces (no boundary particles in it), as the paper.

What the scene models and what it leaves out (``fsi show dam-break-column``):

* The column is **rigid by default**: the paper notes its top moves less than 1 um, so its
  deformation cannot change the force. ``--set solid=elastic`` makes it a DOLFINx body
  (8-node hexahedra of ``element_size`` = 40 mm, clamped at the base), which gives the von
  Mises field of Figs 9 and 13; both see the same wetted quads through the same contact.
* With the rigid column on the centre line, a **symmetry plane y = 0** replaces the half
  tank beyond it (half the particles; the contact force on the modelled half is doubled).
  The flow is symmetric about the plane until 3 s in the experiment's geometry (no
  shedding at Re of the impact phase is resolved at these spacings); ``--set symmetry=off``
  models the full tank (automatic with an elastic or a user's solid).
* The wet bed is modelled with round(bed_depth / dp) particle layers, at least one: at
  dp = 0.02 m the bed is one layer, 0.02 m deep (the summary records the modelled depth).

Gauges (history.csv), every step:
    fx_N: x force of the water on the column from the contact (x2 with the symmetry plane).
    fy_N, fz_N: the other components (fy is 0 by symmetry when the plane is on).
    u_probe_m_s: Shepard x velocity at the probe (0.814, 0, 0.026) m (NaN when dry).
    contacts: particles in contact; vm_max_Pa (elastic): largest von Mises stress.

Results (summary.json): peak raw and low-pass filtered force and their times, the arrival
offset (first rise of the filtered force through ``arrival_fraction`` = 0.3 of the measured
peak, 9.9 N: above the contact noise of the wet bed before the wave arrives (up to 5 N
filtered at dp = 0.02 m), and on the steep measured front, which rises from 3 to 25 N in
27 ms; offset = measured arrival - simulated arrival, added to the simulated times before
every comparison, the same rule for every run), the RMS error of the filtered and the raw force over the regions I
(0-1 s), II (1-2 s), III (2-3 s), I+II and I+II+III of Table 5 on the measured time axis,
and the probe velocity's RMS error over the measured span.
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

#: copies of /work/shared/data/yeh_petroff_*.csv (numbers only; see their headers)
DATA = pathlib.Path(__file__).resolve().parent.parent / "data"
FORCE_CSV = "yeh_petroff_force.csv"
VELOCITY_CSV = "yeh_petroff_velocity.csv"

_fluid = common.fluid_params(dp=0.02, t_end=3.0, field_interval=0.1, dim=3)
_fluid = columns.replace_param(_fluid, "dim", choices=(3,), help="space dimension (3D only)")
_solid = columns.solid_params(
    section="square", element_size=0.04,
    symmetry_help="half tank behind a symmetry plane y = column_y: auto (rigid centred "
    "column), on, off",
    # tension-free walls, as the moving column: with walls that pull, the peak moves away
    # from the measured 33.1 N as dp shrinks (-13.7 % at 0.02 m, -22.8 % at 0.01 m); without,
    # it comes down to it (+64 %, +37 %, +9.6 % at 0.0075 m), as the paper's runs do. The
    # floor under the fixed column stays in (it is never swept bare; cover_floor=true moved
    # the dp 0.02 m peak by 1 %); see README, "dam-break-column"
    cover_floor=False, wall_tension=False,
)  # fmt: skip
_solid = columns.replace_param(_solid, "section", choices=("square",))

#: the solvers whose Numba kernels fsi.precompile compiles before the first step
PRECOMPILE = ("fluid", "contact")
PARAMS = _fluid + _solid + [
    Param("tank_length", 1.6, "m", "tank length (x)", low=0.1, high=100.0),
    Param("tank_width", 0.61, "m", "tank width (y)", low=0.05, high=100.0),
    Param("tank_height", 0.75, "m", "tank wall height (z)", low=0.05, high=100.0),
    Param("water_length", 0.4, "m", "initial water column length (x, at the left wall)",
          low=0.0, low_open=True, high=100.0),
    Param("water_height", 0.3, "m", "initial water column height", low=0.0, low_open=True,
          high=100.0),
    Param("bed_depth", 0.01, "m", "wet bed depth over the rest of the floor (0 = dry)",
          low=0.0, high=10.0),
    Param("column_x", 0.96, "m", "column centre x (from the left wall)", low=0.0, high=100.0),
    Param("column_y", 0.0, "m", "column centre y (from the tank centre line)", low=-50.0,
          high=50.0),
    Param("column_height", 0.75, "m", "column height", low=0.0, low_open=True, high=100.0),
    Param("probe_x", 0.814, "m", "velocity probe x", low=0.0, high=100.0),
    Param("probe_y", 0.0, "m", "velocity probe y", low=-50.0, high=50.0),
    Param("probe_z", 0.026, "m", "velocity probe z", low=0.0, high=100.0),
    Param("force_filter", "butterworth", "-",
          "low-pass filter of the force (zero-phase 2nd-order Butterworth, or moving average)",
          choices=forces.FILTERS),
    Param("force_cutoff_hz", 20.0, "Hz", "cutoff of the force filter", low=0.0,
          low_open=True, high=1e5),
    Param("arrival_fraction", 0.3, "-",
          "arrival = first rise of the filtered force through this fraction of the measured "
          "peak (0.3: above the pre-arrival contact noise, on the steep front)",
          low=0.0, low_open=True, high=1.0, high_open=True),
    Param("vm_interval", 0.01, "s", "elastic column: time between von Mises samples",
          low=0.0, high=10.0),
]  # fmt: skip

LEAVES_OUT = [
    "the column's deformation (rigid by default; its top moves < 1 um in the paper): "
    "--set solid=elastic adds it",
    "the half of the tank beyond y = 0 when the rigid column is centred (symmetry plane; "
    "--set symmetry=off)",
    "the gate and its lifting (the water is released at t = 0)",
    "the load cell's dynamics (the force is low-pass filtered instead)",
    "tension at the tank's walls (their pressure is floored at 0: with walls that pull, the "
    "peak force moves away from the measurement as dp shrinks; --set wall_tension=true)",
]


def load_reference(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, value) of a shared reference CSV, sorted by time."""
    data = np.loadtxt(DATA / name, delimiter=",", comments="#")
    order = np.argsort(data[:, 0], kind="stable")
    return data[order, 0], data[order, 1]


def _check(v: dict) -> None:
    dp = v["dp"]
    common.resolution_check(
        v, ("water_height", v["water_height"]), ("column_size", v["column_size"])
    )
    L, W, H = v["tank_length"], v["tank_width"], v["tank_height"]
    if v["water_length"] >= L:
        raise ParameterError(
            f"parameter 'water_length' = {v['water_length']!r} m is outside the allowed range "
            f"(0, tank_length = {L:g}) m"
        )
    if v["water_height"] > H:
        raise ParameterError(
            f"parameter 'water_height' = {v['water_height']!r} m exceeds tank_height = {H:g} m"
        )
    half = 0.5 * v["column_size"]
    cx, cy = v["column_x"], v["column_y"]
    th = v["contact_thickness"] or 0.5 * dp
    if cx - half < 0 or cx + half > L or abs(cy) + half > 0.5 * W:
        raise ParameterError(
            f"column at (column_x, column_y) = ({cx:g}, {cy:g}) m with side "
            f"{v['column_size']:g} m lies outside the tank (x in [0, {L:g}], "
            f"y in [{-W / 2:g}, {W / 2:g}]) m"
        )
    if cx - half < v["water_length"] + th:
        raise ParameterError(
            f"column at column_x = {cx:g} m overlaps the initial water (x < water_length "
            f"= {v['water_length']:g} m + contact thickness): allowed column_x >= "
            f"{v['water_length'] + th + half:g} m"
        )
    if v["column_height"] > H + 1e-12:
        raise ParameterError(
            f"parameter 'column_height' = {v['column_height']!r} m exceeds tank_height = {H:g} m"
        )
    if not (0 <= v["probe_x"] <= L and abs(v["probe_y"]) <= W / 2 and v["probe_z"] <= H):
        raise ParameterError(
            f"velocity probe ({v['probe_x']:g}, {v['probe_y']:g}, {v['probe_z']:g}) m lies "
            "outside the tank"
        )
    if th > 2.0 * dp:
        raise ParameterError(
            f"parameter 'contact_thickness' = {v['contact_thickness']!r} m is outside the "
            f"allowed range [0, 2 dp = {2 * dp:g}] m (0 = dp / 2)"
        )


def build(values: dict, solid=None) -> Scene:
    v = dict(values)
    _check(v)
    columns.check_section(v)
    snap = common.snapshot_times(v)
    dp, g = v["dp"], v["gravity"]
    L, W, H = v["tank_length"], v["tank_width"], v["tank_height"]
    cx, cy = v["column_x"], v["column_y"]
    user_solid = solid is not None
    half = columns.use_symmetry(v, abs(cy) < 1e-12, user_solid)
    th = v["contact_thickness"] or 0.5 * dp

    # ---------------------------------------------------------------- fluid
    y_lo = 0.0 if half else -0.5 * W
    tank_lo = np.array([0.0, y_lo, 0.0])
    tank_hi = np.array([L, 0.5 * W, H])
    water_hi = np.array([v["water_length"], 0.5 * W, v["water_height"]])
    blocks = [(tank_lo, water_hi)]
    n_bed = max(1, round(v["bed_depth"] / dp)) if v["bed_depth"] > 0 else 0
    bed_model = n_bed * dp
    if n_bed:
        blocks.append((np.array([v["water_length"], y_lo, 0.0]), np.array([L, 0.5 * W, bed_model])))
    polygon = columns.outline(v, (cx, cy))
    fluid, layers, c = columns.tank_fluid(
        v, tank_lo, tank_hi, blocks, polygon, th, half, 0.0,
        2.0 * math.sqrt(g * v["water_height"]),  # front speed ~ 2 sqrt(g H)
    )  # fmt: skip
    state = fluid.state

    # ---------------------------------------------------------------- solid
    z1 = v["column_height"]
    # the column's faces reach down through the floor's boundary particles: with its bottom
    # edge at the floor's top, particles next to the base squeeze between the edge and the
    # floor (the contact loses them below its band) and leak into the column
    z0 = -layers * dp
    if user_solid:
        columns.check_user_solid(solid, (0.0, -0.5 * W, 0.0), tank_hi)
        v["solid"] = f"user:{type(solid).__name__}"
    elif v["solid"] == "elastic":
        solid = columns.elastic_column(v, (cx, cy), z0, z1, g)
    else:
        solid = columns.rigid_column(v, polygon, z0, z1)
    if v["cover_floor"] and not user_solid:
        # the floor's particles under the column are inside it (FluidSolver.set_cover_provider)
        fluid.set_cover_provider(columns.floor_cover(polygon, 0.0, solid))
    coupling = CouplerSettings.from_spacing(
        dp, policy=v["policy"], thickness=th, slsfac=v["slsfac"],
        surface_ghosts=bool(v["surface_ghosts"]),
        ghost_velocity="zero",  # a fixed column (an elastic one moves by micrometres)
    )  # fmt: skip
    scale = 2.0 if half else 1.0
    elastic = v["solid"] == "elastic"

    # ---------------------------------------------------------------- gauges
    probe = np.array([v["probe_x"], max(v["probe_y"], y_lo), v["probe_z"]])
    vm_state = {"t": -math.inf, "value": math.nan}

    def force(pr):
        f = pr.contact_force if pr.contact_force is not None else np.full(3, math.nan)
        res = getattr(pr, "contact", None)
        n = res.n_contacts if res is not None else 0
        return [scale * float(f[0]), (0.0 if half else float(f[1])), scale * float(f[2]), n]

    def velocity(pr):
        return [float(columns.shepard_velocity(pr.fluid, probe)[0])]

    def stress(pr):
        if pr.t - vm_state["t"] >= v["vm_interval"] - 1e-12:
            vm = pr.solid.compute_von_mises()
            local = float(vm.max()) if vm.size else 0.0
            comm = getattr(pr.solid, "comm", None)
            if comm is not None and comm.size > 1:
                from mpi4py import MPI

                local = comm.allreduce(local, op=MPI.MAX)
            vm_state.update(t=pr.t, value=local)
        return [vm_state["value"]]

    gauges = [
        Gauge(["fx_N", "fy_N", "fz_N", "contacts"], force),
        Gauge(["u_probe_m_s"], velocity),
    ]
    if elastic:
        gauges.append(Gauge(["vm_max_Pa"], stress, state=vm_state))  # kept in a checkpoint

    # ---------------------------------------------------------------- results
    t_exp, f_exp = load_reference(FORCE_CSV)
    t_vel, u_vel = load_reference(VELOCITY_CSV)

    def results(hist, scene):
        return analyse(hist, v, t_exp, f_exp, t_vel, u_vel)

    def plots(hist, res, out_dir):
        return plot_force_velocity(hist, res, v, t_exp, f_exp, t_vel, u_vel, out_dir)

    n_fl = int(np.count_nonzero(state.kind == 0))
    notes = [
        f"sound speed C = {c:.4g} m/s ({'auto: 2 sqrt(g H) x speed_factor' if v['sound_speed'] == 0 else 'set'}); "
        f"h = {v['h_factor'] * dp:.4g} m; {layers} wall layers",
        f"wet bed: {n_bed} layer(s), modelled depth {bed_model:.4g} m (asked {v['bed_depth']:g} m)",
        f"column: {v['solid']}, side faces {polygon.min(axis=0).round(4).tolist()} - "
        f"{polygon.max(axis=0).round(4).tolist()} m, from z = {z0:.4g} m (through the "
        f"floor's boundary layers) to {z1:g} m",
        "symmetry plane y = 0: half tank modelled, contact force x2 (fx_N, fz_N)"
        if half
        else "full tank (no symmetry plane)",
        f"particles: {n_fl} fluid, {state.n - n_fl} boundary "
        f"({'x2 for the full tank: ' + str(2 * state.n) if half else 'full tank'}; the paper's "
        "A1-A3 at 10, 7.5, 5 mm: 172,236 / 348,162 / 940,856)",
        f"force filter: {v['force_filter']} at {v['force_cutoff_hz']:g} Hz (zero phase); "
        f"arrival: first rise through {v['arrival_fraction']:g} x measured peak",
        f"contact thickness {th:g} m, SLSFAC {v['slsfac']:g}, policy {v['policy']}",
    ]
    return Scene(
        name="dam-break-column",
        params=v,
        t_end=v["t_end"],
        dt_scale=v["dt_scale"],
        fluid=fluid,
        solid=solid,
        coupling=coupling,
        gauges=gauges,
        results=results,
        plot_columns=["fx_N", "u_probe_m_s"] + (["vm_max_Pa"] if elastic else []),
        references=[
            Reference("fx_N", "Yeh & Petroff (measured, unshifted)", f_exp, t=t_exp),
            Reference("u_probe_m_s", "Yeh & Petroff (measured, unshifted)", u_vel, t=t_vel),
        ],
        field_interval=v["field_interval"],
        history_interval=v["history_interval"],
        notes=notes,
        plots=plots,
        snapshot_times=snap,
        snapshot_view={
            "view": "auto",
            "slice_axis": 1,
            "slice_at": max(cy, y_lo) + 0.5 * dp if half else cy,
        },  # fmt: skip
        force_scale=scale,
    )


def analyse(hist: dict, v: dict, t_exp, f_exp, t_vel, u_vel) -> dict:
    """Peak, arrival offset and region errors of a force history against the measurement."""
    t = hist["t"]
    fx = hist["fx_N"]
    ok = np.isfinite(fx)
    t, fx = t[ok], fx[ok]
    out: dict = {}
    if t.size < 4:
        return {"error": "too few samples"}
    ff = forces.lowpass(t, fx, v["force_cutoff_hz"], v["force_filter"])
    k_raw, k_f = int(np.argmax(fx)), int(np.argmax(ff))
    off = forces.arrival_offset(t, ff, t_exp, f_exp, v["arrival_fraction"])
    shift = off["offset_s"] if math.isfinite(off["offset_s"]) else 0.0
    k_exp = int(np.argmax(f_exp))
    out.update(
        peak_force_N=float(ff[k_f]),
        peak_time_s=float(t[k_f]),
        peak_time_aligned_s=float(t[k_f] + shift),
        peak_force_raw_N=float(fx[k_raw]),
        peak_time_raw_s=float(t[k_raw]),
        peak_measured_N=float(f_exp[k_exp]),
        peak_measured_time_s=float(t_exp[k_exp]),
        peak_relative_error=float(ff[k_f] / f_exp[k_exp] - 1.0),
        peak_time_error_s=float(t[k_f] + shift - t_exp[k_exp]),
        arrival=off,
        time_offset_s=shift,
        time_offset_rule=(
            f"offset = measured - simulated arrival, arrival = first rise of the "
            f"({v['force_filter']}-filtered) force through {v['arrival_fraction']:g} x the "
            "measured peak; simulated times + offset = measured time axis"
        ),
        filter=f"{v['force_filter']} {v['force_cutoff_hz']:g} Hz, zero phase",
    )
    rms_f = forces.region_rms(t + shift, ff, t_exp, f_exp)
    rms_r = forces.region_rms(t + shift, fx, t_exp, f_exp)
    cover = forces.region_coverage(t + shift, t_exp, t_reached=float(t[-1]))
    # the nested errors are over what each region's history covers (rms_region_coverage
    # says how much); the flat copies, one per region of Table 5 (a sweep tabulates them and
    # their ER/ER_ref), are NaN for a region the history ends inside, so that a short or
    # stopped run does not pass a part of a region for the whole of it
    out["rms_error_N"] = rms_f
    out["rms_error_raw_N"] = rms_r
    out["rms_region_coverage"] = cover
    for name, key in (("I+II+III", "I_II_III"), ("I", "I"), ("II", "II"), ("III", "III"),
                      ("I+II", "I_II")):  # fmt: skip
        out[f"rms_error_{key}_N"] = rms_f[name] if cover[name]["complete"] else math.nan
    # over every measured sample the history covers: the figure of a run shorter than 3 s
    record = {"record": [(-math.inf, math.inf)]}
    out["rms_error_record_N"] = forces.region_rms(t + shift, ff, t_exp, f_exp, record)["record"]
    out["rms_record_span_s"] = forces.region_coverage(t + shift, t_exp, record)["record"][
        "covered_s"
    ]
    # the sweep's and the advisor's default: the whole of Table 5's I+II+III when covered
    out["primary_error_metric"] = (
        "rms_error_I_II_III_N" if cover["I+II+III"]["complete"] else "rms_error_record_N"
    )
    u = hist.get("u_probe_m_s")
    if u is not None:
        # the measured velocity record has its own time origin (digitised from another figure:
        # it starts at 2.1 m/s, after the front passed the probe), so it gets its own offset by
        # the same rule: the first rise through arrival_fraction of its largest value
        uu = np.nan_to_num(u[ok])
        uf = forces.lowpass(t, uu, v["force_cutoff_hz"], v["force_filter"])
        off_u = forces.arrival_offset(t, uf, t_vel, u_vel, v["arrival_fraction"])
        shift_u = off_u["offset_s"] if math.isfinite(off_u["offset_s"]) else 0.0
        rms_u = forces.region_rms(
            t + shift_u, uu, t_vel, u_vel, {"measured span": [(t_vel[0], t_vel[-1] + 1e-9)]}
        )
        out["velocity_rms_error_m_s"] = rms_u["measured span"]
        out["velocity_time_offset_s"] = shift_u
        out["velocity_peak_m_s"] = float(np.max(uf))
        out["velocity_peak_measured_m_s"] = float(np.max(u_vel))
    if "vm_max_Pa" in hist:
        vm = hist["vm_max_Pa"][ok]
        good = np.isfinite(vm)
        if good.any():
            k = int(np.nanargmax(np.where(good, vm, -np.inf)))
            out["von_mises_max_Pa"] = float(vm[k])
            out["von_mises_max_time_s"] = float(t[k])
            near = np.abs(t - 0.5) <= 0.02
            if (near & good).any():
                out["von_mises_max_at_0_5s_Pa"] = float(np.nanmax(vm[near & good]))
    return out


def plot_force_velocity(hist, res, v, t_exp, f_exp, t_vel, u_vel, out_dir) -> list:
    """force.png (Fig 11: raw, filtered, measured, regions) and velocity.png (probe)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = pathlib.Path(out_dir)
    t = hist["t"]
    fx = hist["fx_N"]
    ok = np.isfinite(fx)
    shift = float(res.get("time_offset_s", 0.0)) if isinstance(res, dict) else 0.0
    ff = forces.lowpass(t[ok], fx[ok], v["force_cutoff_hz"], v["force_filter"])
    paths = []
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for (a, b), c in zip([(0, 1), (1, 2), (2, 3)], ["#f3f3f3", "#e8eef7", "#f3f3f3"], strict=True):
        ax.axvspan(a, b, color=c, zorder=0)
    for name, x0 in (("I", 0.5), ("II", 1.5), ("III", 2.5)):
        ax.text(x0, 0.95, name, transform=ax.get_xaxis_transform(), ha="center")
    ax.plot(t[ok] + shift, fx[ok], color="0.7", lw=0.5, label="SPH contact force (raw)")
    ax.plot(t[ok] + shift, ff, color="C0", lw=1.5,
            label=f"SPH, {v['force_filter']} {v['force_cutoff_hz']:g} Hz")  # fmt: skip
    ax.plot(t_exp, f_exp, "k.", ms=3, label="Yeh & Petroff (measured)")
    top = 1.5 * max(np.max(np.abs(ff)), np.max(f_exp))
    ax.set_ylim(-0.6 * top, top)  # the raw force's particle-scale spikes run off the axis
    ax.set_xlabel(f"time on the measured axis (s) = t + {shift:.3f} s")
    ax.set_ylabel("force on the column, x (N)")
    pk = res.get("peak_force_N", math.nan) if isinstance(res, dict) else math.nan
    rms = res.get("rms_error_N", {}) if isinstance(res, dict) else {}
    cover = res.get("rms_region_coverage", {}) if isinstance(res, dict) else {}
    if cover.get("I+II+III", {}).get("complete", True):
        rms_text = f"RMS I+II+III {rms.get('I+II+III', math.nan):.2f} N"
    else:  # a short or stopped run: the RMS over what it covers, and say so
        a, b = res.get("rms_record_span_s") or [math.nan, math.nan]
        rms_text = (
            f"RMS {res.get('rms_error_record_N', math.nan):.2f} N over {a:.2f}-{b:.2f} s only"
        )
    eos = v["eos"]
    if eos == "gruneisen" and v.get("gruneisen_energy") == "initial":
        eos += " (E held at E0)"
    ax.set_title(
        f"dam-break-column: dp = {v['dp']:g} m, lambda = {v['h_factor']:g}, "
        f"{eos}\npeak {pk:.1f} N (measured 33.1 N), {rms_text}"
    )
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p = out_dir / "force.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    if "u_probe_m_s" in hist:
        su = float(res.get("velocity_time_offset_s", 0.0)) if isinstance(res, dict) else 0.0
        fig, ax = plt.subplots(figsize=(9, 4))
        ax.plot(t + su, hist["u_probe_m_s"], color="C0", lw=1, label="SPH (Shepard)")
        ax.plot(t_vel, u_vel, "k.", ms=3, label="Yeh & Petroff (measured)")
        ax.set_xlabel(f"time on the measured velocity record's axis (s) = t + {su:.3f} s")
        ax.set_ylabel("u at (0.814, 0, 0.026) m (m/s)")
        ax.set_title("velocity probe (Fig 10)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        p = out_dir / "velocity.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    return paths
