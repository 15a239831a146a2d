"""Scene ``dam-break``: a water column collapsing in a tank over a dry bed.

The column (width a in x, height H, the full tank width in y in 3D) stands against the left
wall at rest with hydrostatic pressure; at t = 0 the gate is gone. Defaults are the tank and
column of the paper's section 4.2 (SPHERIC Test 1 / Yeh & Petroff, without the structure):
tank 1.6 m long, 0.75 m high (0.61 m wide in 3D), column 0.4 m wide, 0.3 m high.

Gauges (history.csv):
    front_m: surge-front position on the bed: the largest x of the fluid particles lower
        than ``front_band`` above the bed, measured from the left wall.
    ke_J, pe_J, ie_J, e_total_J: kinetic, potential, internal energy, and their sum minus
        the work done on the fluid from outside (zero here), J.

When H = 2 a (n^2 = 2), results compare the front with Martin & Moyce (1952)'s measurement
(fsi/data/martin_moyce_1952_n2_2.csv) in their variables Z = front/a, T = t sqrt(2 g / a).
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

from fluid_sph import boundaries, setup
from fluid_sph.solver import FluidSolver, wall_layers

from ..params import Param
from ..scene import Gauge, Reference, Scene
from . import common

MARTIN_MOYCE = (
    pathlib.Path(__file__).resolve().parent.parent / "data" / "martin_moyce_1952_n2_2.csv"
)

LEAVES_OUT = [
    "the gate and its lifting (the column is released at t = 0; Martin & Moyce's front "
    "lags the model's by the gate's opening time)",
    "bed friction and surface tension (the bed is dynamic boundary particles, free slip "
    "at the particle scale)",
    "the third dimension by default (--dim 3 adds it; the front speed agrees within the "
    "figures in the README)",
]


#: the solvers whose Numba kernels fsi.precompile compiles before the first step
PRECOMPILE = ("fluid",)
PARAMS = common.fluid_params(dp=0.01, t_end=1.0, field_interval=0.02) + [
    Param("tank_length", 1.6, "m", "tank length in x", low=0.01, high=100.0),
    Param("tank_height", 0.75, "m", "tank wall height", low=0.01, high=100.0),
    Param("tank_width", 0.61, "m", "tank width in y (3D only)", low=0.01, high=100.0),
    Param("column_width", 0.4, "m", "water column width a (x)", low=0.01, high=100.0),
    Param("column_height", 0.3, "m", "water column height H", low=0.01, high=100.0),
    Param(
        "front_band",
        0.0,
        "m",
        "height above the bed within which the front is tracked (0 = max(3 dp, 0.05 H))",
        low=0.0,
        high=100.0,
    ),  # fmt: skip
]


def martin_moyce() -> tuple[np.ndarray, np.ndarray]:
    """Martin & Moyce (1952), n^2 = 2: T = t sqrt(2 g / a) and Z = front / a."""
    data = np.loadtxt(MARTIN_MOYCE, delimiter=",", comments="#")
    return data[:, 0], data[:, 1]


def build(values: dict) -> Scene:
    v = values
    dim, dp = v["dim"], v["dp"]
    length, height = v["tank_length"], v["tank_height"]
    a, col_h = v["column_width"], v["column_height"]
    common.resolution_check(v, ("column_width", a), ("column_height", col_h))
    tank_lo = np.zeros(dim)
    tank_hi = np.array([length, v["tank_width"], height][: dim - 1] + [height])
    col_hi = tank_hi.copy()
    col_hi[0] = a
    col_hi[-1] = col_h
    common.check_fits("water column", tank_lo, col_hi, tank_lo, tank_hi)
    g = v["gravity"]
    c = common.sound_speed(v, 2.0 * math.sqrt(g * col_h))  # front speed ~ 2 sqrt(g H)
    eos = common.eos_params(v, c)
    layers = wall_layers(v["h_factor"], v["kernel"])
    fx = setup.block(tank_lo, col_hi, dp)
    up = "xyz"[dim - 1] + "+"
    wx = boundaries.box_walls(tank_lo, tank_hi, dp, layers, open_sides=(up,))
    state = setup.at_rest(fx, wx, 1, dp, eos, g, common.initial_energy(v), [(tank_lo, col_hi)])
    margin = (layers + 2) * dp
    dom_lo = tank_lo - margin
    dom_hi = tank_hi + margin
    dom_hi[-1] = height + max(2.0 * col_h, 10 * dp)
    fluid = FluidSolver(common.fluid_config(v, eos, dom_lo, dom_hi), state)
    band = v["front_band"] or max(3.0 * dp, 0.05 * col_h)

    def front(pr):
        s, _, largest = common.partial(pr.fluid)  # this rank's particles, max over ranks
        sel = (s.kind == 0) & (s.x[:, -1] < band)
        x = largest(float(np.max(s.x[:, 0], where=sel, initial=-math.inf)))
        return [x if x > -math.inf else math.nan]

    e_start = {}

    def energy(pr):
        f = pr.fluid
        if f.energy is None:
            return [0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan]
        ke, pe, ie = f.energy
        total = ke + pe + ie - f.external_work
        e_start.setdefault("total", total)
        e_start.setdefault("pe", pe)
        # the drift against the released potential energy and the scheme's own first-order
        # error estimate (it loses about dt^2/2 sum m|a|^2 per step: drift ~ -estimate)
        return [ke, pe, ie, total, total - e_start["total"], -f.energy_error_estimate,
                e_start["pe"] - pe]  # fmt: skip

    mm_t, mm_z = martin_moyce()
    square = abs(col_h / a - 2.0) < 0.01
    scale_t = math.sqrt(2.0 * g / a)

    def results(hist, scene):
        t = hist["t"]
        e = hist["e_total_J"]
        ok = np.isfinite(e)
        released = float(hist["pe_J"][ok][0] - np.min(hist["pe_J"][ok]))
        out = {
            "front_final_m": float(hist["front_m"][-1]),
            "energy_drift_J": float(e[ok][-1] - e[ok][0]),
            "potential_energy_released_J": released,
            "energy_drift_relative_to_released": float((e[ok][-1] - e[ok][0]) / released)
            if released > 0
            else math.nan,
            "eos_background_pressure_Pa": common.background_pressure(v),
            "energy_error_estimate_J": scene.fluid.energy_error_estimate,
        }
        out["primary_error_metric"] = "energy_drift_relative_to_released"
        if square:
            # first arrival of the front at each measured time (front is monotone-ish)
            tt = t * scale_t
            zz = hist["front_m"] / a
            sel = (mm_t >= tt[0]) & (mm_t <= tt[-1]) & (mm_z * a < length - 2 * dp)
            if sel.any():
                z_sim = np.interp(mm_t[sel], tt, zz)
                rel = z_sim / mm_z[sel] - 1.0
                out["martin_moyce_T"] = mm_t[sel].tolist()
                out["martin_moyce_Z"] = mm_z[sel].tolist()
                out["simulated_Z"] = z_sim.tolist()
                out["martin_moyce_mean_abs_rel_error"] = float(np.mean(np.abs(rel)))
                out["martin_moyce_max_abs_rel_error"] = float(np.max(np.abs(rel)))
                out["primary_error_metric"] = "martin_moyce_mean_abs_rel_error"
        return out

    refs = [
        Reference("energy_drift_J", "- scheme's error estimate", "minus_error_estimate_J"),
        Reference("pe_released_J", "kinetic energy", "ke_J"),
    ]
    if square:
        refs.append(
            Reference("front_m", "Martin & Moyce 1952 (n^2 = 2)", mm_z * a, t=mm_t / scale_t)
        )
    notes = [
        f"sound speed C = {c:.4g} m/s ({'auto: 2 sqrt(gH) x speed_factor' if v['sound_speed'] == 0 else 'set'})",
        f"wall layers = {layers}, h = {v['h_factor'] * dp:.4g} m, front band = {band:.4g} m",
        f"EOS background pressure at rho0: {common.background_pressure(v):.4g} Pa",
    ]
    return Scene(
        name="dam-break",
        params=dict(v),
        t_end=v["t_end"],
        dt_scale=v["dt_scale"],
        fluid=fluid,
        gauges=[
            Gauge(["front_m"], front),
            Gauge(
                [
                    "ke_J",
                    "pe_J",
                    "ie_J",
                    "e_total_J",
                    "energy_drift_J",
                    "minus_error_estimate_J",
                    "pe_released_J",
                ],
                energy,
                state=e_start,  # kept in a checkpoint
            ),  # fmt: skip
        ],
        results=results,
        plot_columns=["front_m", "pe_released_J", "energy_drift_J"],
        references=refs,
        field_interval=v["field_interval"],
        history_interval=v["history_interval"],
        notes=notes,
        snapshot_times=common.snapshot_times(v),
    )
