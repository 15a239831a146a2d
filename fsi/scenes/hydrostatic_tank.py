"""Scene ``hydrostatic-tank``: a water column at rest in a tank; bed pressure against rho g H.

Gauges (history.csv):
    p_probe_Pa: Shepard-interpolated fluid pressure at the probe, (W/2, probe_height) in 2D,
        the tank centre in 3D; its reference is rho0 g (H - probe_height).
    p_bed_Pa: mean pressure on the bed, the vertical force of the fluid on the wall particles
        below the bed (corners included) over the bed area; its reference is rho0 g H.
    surface_m: mean height of the top fluid layer; ke_J: kinetic energy;
    vmax_m_s: largest particle speed.
"""

from __future__ import annotations

import math

import numpy as np

from fluid_sph import boundaries, setup
from fluid_sph.solver import FluidSolver, wall_layers

from ..params import Param
from ..scene import Gauge, Reference, Scene
from . import common

LEAVES_OUT = [
    "any motion: the column starts at hydrostatic rest (densities from the EOS inverted "
    "for rho0 g (H - z)), so the run measures how well rest is kept",
    "the third dimension by default (--dim 3)",
]


#: the solvers whose Numba kernels fsi.precompile compiles before the first step
PRECOMPILE = ("fluid",)
PARAMS = common.fluid_params(dp=0.02, t_end=2.0, field_interval=0.1) + [
    Param("tank_width", 0.5, "m", "tank width in x (and y in 3D)", low=0.01, high=100.0),
    Param("water_depth", 0.5, "m", "water depth H", low=0.01, high=100.0),
    Param("tank_height", 0.75, "m", "tank wall height (>= water depth)", low=0.01, high=100.0),
    Param(
        "sides",
        "walls",
        "-",
        "side boundaries: wall particles or symmetry planes",
        choices=("walls", "symmetry"),
    ),  # fmt: skip
    Param(
        "probe_height", 0.02, "m", "height of the pressure probe above the bed", low=0.0, high=100.0
    ),  # fmt: skip
    Param(
        "settle_fraction",
        0.25,
        "-",
        "final fraction of the run averaged for the results",
        low=0.01,
        high=1.0,
    ),  # fmt: skip
]


def build(values: dict) -> Scene:
    v = values
    dim, dp = v["dim"], v["dp"]
    width, depth, height = v["tank_width"], v["water_depth"], v["tank_height"]
    common.resolution_check(v, ("tank_width", width), ("water_depth", depth))
    if height < depth:
        common.check_fits("water", [0.0], [depth], [0.0], [height])
    if v["probe_height"] >= depth:
        raise common.ParameterError(
            f"parameter 'probe_height' = {v['probe_height']} m is outside the allowed range "
            f"[0, water_depth = {depth}) m"
        )
    g = v["gravity"]
    c = common.sound_speed(v, math.sqrt(g * depth))
    eos = common.eos_params(v, c)
    lo = np.zeros(dim)
    hi = np.full(dim, width)
    hi[-1] = depth
    top = hi.copy()
    top[-1] = height
    layers = wall_layers(v["h_factor"], v["kernel"])
    up = "xyz"[dim - 1] + "+"
    fx = setup.block(lo, hi, dp)
    open_sides = [up]
    planes = []
    if v["sides"] == "symmetry":
        for d in range(dim - 1):
            open_sides += ["xyz"[d] + "-", "xyz"[d] + "+"]
            planes += [boundaries.SymmetryPlane(d, 0.0, 1), boundaries.SymmetryPlane(d, width, -1)]
    wx = boundaries.box_walls(lo, top, dp, layers, open_sides=tuple(open_sides))
    state = setup.at_rest(fx, wx, 1, dp, eos, g, common.initial_energy(v), [(lo, hi)])
    margin = (layers + 2) * dp
    dom_lo = lo - margin
    dom_hi = top + margin
    dom_hi[-1] = height + max(height, 10 * dp)
    fluid = FluidSolver(common.fluid_config(v, eos, dom_lo, dom_hi, symmetry=planes), state)

    area = width ** (dim - 1)
    bed = (state.kind != 0) & (state.x[:, -1] < 0.0)  # the whole bed, corners included
    is_bed = np.zeros(state.n, dtype=bool)  # indexed by particle id (the state is reordered)
    is_bed[state.pid[bed]] = True
    probe = np.full(dim, 0.5 * width)
    probe[-1] = v["probe_height"]
    rho0 = v["rho0"]

    def pressures(pr):
        fl = pr.fluid
        s, total, _ = common.partial(fl)  # this rank's particles, summed over the ranks
        sel = is_bed[s.pid]
        f_bed = float(total([-np.sum(s.m[sel] * s.acc[sel, -1])])[0])  # fluid pushes the bed
        return [common.shepard_pressure(fl, probe), f_bed / area]

    def motion(pr):
        s, total, largest = common.partial(pr.fluid)
        fl = s.kind == 0
        z = s.x[fl, -1]
        z_top = largest(float(z.max()) if z.size else -math.inf)
        top_layer = z > z_top - 0.5 * dp
        z_sum, n_top = total([z[top_layer].sum(), np.count_nonzero(top_layer)])
        speed = largest(float(np.sqrt((s.v[fl] ** 2).sum(axis=1)).max()) if z.size else 0.0)
        ke = 0.0 if pr.fluid.energy is None else pr.fluid.energy[0]
        return [float(z_sum / n_top), ke, float(speed)]

    p_probe_ref = rho0 * g * (depth - v["probe_height"])
    mass = float(state.m[state.kind == 0].sum())
    p_bed_ref = rho0 * g * depth

    def results(hist, scene):
        t = hist["t"]
        late = t >= t[-1] * (1.0 - v["settle_fraction"])
        pp = float(np.mean(hist["p_probe_Pa"][late]))
        pb = float(np.mean(hist["p_bed_Pa"][late]))
        return {
            "p_probe_Pa": pp,
            "p_probe_reference_Pa": p_probe_ref,
            "p_probe_relative_error": pp / p_probe_ref - 1.0,
            "p_bed_Pa": pb,
            "p_bed_reference_Pa": p_bed_ref,
            "p_bed_relative_error": pb / p_bed_ref - 1.0,
            "surface_m": float(np.mean(hist["surface_m"][late])),
            "surface_initial_m": float(hist["surface_m"][0]),
            "vmax_late_m_s": float(np.max(hist["vmax_m_s"][late])),
            # mean kinetic energy late in the run over the column's potential energy M g H / 2
            "ke_late_over_pe": float(np.mean(hist["ke_J"][late]) / (0.5 * mass * g * depth)),
            "eos_background_pressure_Pa": common.background_pressure(v),
            "surface_density_initial_kg_m3": float(
                state.rho[(state.kind == 0) & (state.x[:, -1] > depth - dp)].mean()
            ),
        }

    notes = [
        f"sound speed C = {c:.4g} m/s ({'auto' if v['sound_speed'] == 0 else 'set'})",
        f"wall layers = {layers}, h = {v['h_factor'] * dp:.4g} m",
        f"EOS background pressure at rho0: {common.background_pressure(v):.4g} Pa "
        "(the initial state is hydrostatic: P = 0 at the free surface)",
    ]
    return Scene(
        name="hydrostatic-tank",
        params=dict(v),
        t_end=v["t_end"],
        dt_scale=v["dt_scale"],
        fluid=fluid,
        gauges=[
            Gauge(["p_probe_Pa", "p_bed_Pa"], pressures),
            Gauge(["surface_m", "ke_J", "vmax_m_s"], motion),
        ],
        results=results,
        plot_columns=["p_probe_Pa", "p_bed_Pa", "surface_m", "ke_J"],
        references=[
            Reference("p_probe_Pa", "rho0 g (H - z_probe)", p_probe_ref),
            Reference("p_bed_Pa", "rho0 g H", p_bed_ref),
        ],
        field_interval=v["field_interval"],
        history_interval=v["history_interval"],
        notes=notes,
        snapshot_times=common.snapshot_times(v),
    )
