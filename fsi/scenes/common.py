"""Parameters shared by the fluid scenes and the pieces that turn them into solver objects."""

from __future__ import annotations

import math

import numpy as np

from fluid_sph.eos import EOSParams
from fluid_sph.solver import FluidConfig

from ..params import Param, ParameterError

#: Gruneisen defaults, Table 1 (E0 read as energy per unit volume, see fluid_sph.eos)
GRUNEISEN_E0 = 3.072e5
#: the balance checks of an MPI run: fluid_sph.distributed's defaults (REBALANCE_*; not
#: imported from there, which would cost every scene's import that module's 20 ms;
#: tests/test_distributed.py holds the two equal)
REBALANCE_THRESHOLD = 0.1
REBALANCE_INTERVAL = 20


def fluid_params(
    *, dp: float, t_end: float, field_interval: float, dim: int = 2, sound_speed: float = 0.0
) -> list[Param]:
    """Parameters of every fluid scene (the CLI flags --dim, --dp, ... map to these names)."""
    return [
        Param("dim", dim, "-", "space dimension", choices=(2, 3)),
        Param("dp", dp, "m", "initial particle spacing", low=0.0, low_open=True, high=1.0),
        Param(
            "h_factor",
            1.2,
            "-",
            "smoothing-length factor lambda, h = lambda dp (eq 34)",
            low=1.0,
            high=3.0,
        ),
        Param(
            "dt_scale",
            0.9,
            "-",
            "time-step scale factor beta (eq 35)",
            low=0.0,
            low_open=True,
            high=1.0,
        ),  # fmt: skip
        Param(
            "kernel",
            "cubic",
            "-",
            "smoothing kernel (eqs 3-5)",
            choices=("cubic", "quartic", "wendland"),
        ),  # fmt: skip
        Param(
            "eos",
            "gruneisen",
            "-",
            "equation of state (eqs 14-15, Tait, linear)",
            choices=("gruneisen", "tait", "linear"),
        ),  # fmt: skip
        Param(
            "sound_speed",
            sound_speed,
            "m/s",
            "C of the EOS; 0 = auto: speed_factor x largest expected flow speed; 1484 = water",
            low=0.0,
            high=5000.0,
        ),
        Param(
            "speed_factor",
            10.0,
            "-",
            "auto sound speed = this x largest expected flow speed",
            low=3.0,
            high=1000.0,
        ),  # fmt: skip
        Param(
            "viscosity",
            0.0015,
            "Pa s",
            "dynamic viscosity mu (eq 13); water 0.0015",
            low=0.0,
            high=1e3,
        ),  # fmt: skip
        Param("alpha", 0.02, "-", "Monaghan artificial viscosity (0 = off)", low=0.0, high=5.0),
        Param(
            "delta",
            0.1,
            "-",
            "density diffusion, Fourtakas et al. 2019 (0 = off)",
            low=0.0,
            high=1.0,
        ),  # fmt: skip
        Param(
            "wall_pressure",
            "continuity",
            "-",
            "wall particles' pressure: continuity (their own density, as the paper) or "
            "extrapolated from the fluid around them (Adami et al. 2012; one MPI rank only)",
            choices=("continuity", "extrapolated"),
        ),
        Param(
            "dry_walls",
            True,
            "-",
            "leave the fixed walls no fluid particle reaches out of the rates (the same "
            "results bit for bit, faster; fluid_sph.drywalls)",
        ),
        Param(
            "dry_wall_skin",
            0.5,
            "-",
            "the dry walls' skin, fraction of the kernel support: the set is found again "
            "once the fluid may have moved this far",
            low=0.0,
            low_open=True,
            high=10.0,
        ),  # fmt: skip
        Param(
            "rebalance_threshold",
            REBALANCE_THRESHOLD,
            "-",
            "MPI runs: move the slab cuts when the ranks' balance weights differ by more "
            "than this, max / mean - 1 (fluid_sph.distributed; one process: unused)",
            low=0.0,
            low_open=True,
            high=10.0,
        ),  # fmt: skip
        Param(
            "rebalance_interval",
            REBALANCE_INTERVAL,
            "steps",
            "MPI runs: steps between two checks of the ranks' balance",
            low=1,
            high=10**9,
        ),  # fmt: skip
        Param("rho0", 1000.0, "kg/m^3", "reference density", low=1.0, high=2e4),
        Param("gravity", 9.81, "m/s^2", "gravitational acceleration", low=0.0, high=100.0),
        Param(
            "gruneisen_e0",
            GRUNEISEN_E0,
            "J/m^3",
            "Gruneisen initial internal energy per unit volume E (Table 1)",
            low=0.0,
            high=1e9,
        ),  # fmt: skip
        Param(
            "gruneisen_energy",
            "evolving",
            "-",
            "E of eqs 14-15: evolving (each particle's e, as LS-DYNA) or initial (held at "
            "gruneisen_e0, as the paper words it; no tension from drifting e)",
            choices=("evolving", "initial"),
        ),
        Param("gruneisen_s1", 1.979, "-", "Gruneisen S1 (Table 1)", low=0.0, high=10.0),
        Param("gruneisen_gamma0", 0.11, "-", "Gruneisen gamma0 (Table 1)", low=0.0, high=10.0),
        Param("gruneisen_a", 3.0, "-", "Gruneisen a (Table 1)", low=0.0, high=10.0),
        Param("tait_gamma", 7.0, "-", "Tait exponent", low=1.0, high=15.0),
        Param("density_min", 0.5, "-", "guard: smallest allowed rho/rho0", low=0.01, high=0.999),
        Param("density_max", 2.0, "-", "guard: largest allowed rho/rho0", low=1.001, high=100.0),
        Param(
            "energy_growth",
            0.05,
            "-",
            "guard: allowed growth of total energy, fraction of available energy",
            low=1e-6,
            high=100.0,
        ),  # fmt: skip
        Param("t_end", t_end, "s", "end time", low=0.0, low_open=True, high=1e4),
        Param(
            "field_interval",
            field_interval,
            "s",
            "time between particle outputs (0 = first and last only)",
            low=0.0,
            high=1e4,
        ),  # fmt: skip
        Param(
            "snapshot_times",
            "",
            "s",
            "times of the snapshot PNGs, comma separated ('' = 4 over the run, 'none' = off)",
            kind="str",
        ),
        Param(
            "history_interval",
            0.0,
            "s",
            "time between history rows (0 = every step)",
            low=0.0,
            high=1e4,
        ),  # fmt: skip
    ]


def sound_speed(values: dict, expected_speed: float) -> float:
    """C from the parameters: explicit, or speed_factor x the scene's expected flow speed."""
    c = values["sound_speed"]
    if c == 0.0:
        return values["speed_factor"] * expected_speed
    if c < 1.0:
        raise ParameterError(
            f"parameter 'sound_speed' = {c} is outside the allowed range: 0 (auto) or [1, 5000] m/s"
        )
    return c


def eos_params(values: dict, c: float) -> EOSParams:
    return EOSParams(
        name=values["eos"],
        rho0=values["rho0"],
        sound_speed=c,
        tait_gamma=values["tait_gamma"],
        s1=values["gruneisen_s1"],
        gamma0=values["gruneisen_gamma0"],
        a=values["gruneisen_a"],
        fixed_energy=(
            initial_energy(values)
            if values["eos"] == "gruneisen" and values.get("gruneisen_energy") == "initial"
            else None
        ),
    )


def initial_energy(values: dict) -> float:
    """Specific internal energy e0 (J/kg) of eq 11: E0 / rho0 for Gruneisen, else 0."""
    if values["eos"] == "gruneisen":
        return values["gruneisen_e0"] / values["rho0"]
    return 0.0


def fluid_config(values: dict, eos: EOSParams, lo, hi, symmetry=(), wall_velocity=None):
    return FluidConfig(
        dim=values["dim"],
        dp=values["dp"],
        h_factor=values["h_factor"],
        kernel=values["kernel"],
        eos=eos,
        viscosity=values["viscosity"],
        alpha=values["alpha"],
        delta=values["delta"],
        gravity=values["gravity"],
        dt_scale=values["dt_scale"],
        domain_lo=np.asarray(lo, dtype=float),
        domain_hi=np.asarray(hi, dtype=float),
        density_range=(values["density_min"], values["density_max"]),
        energy_growth=values["energy_growth"],
        symmetry=tuple(symmetry),
        wall_velocity=wall_velocity,
        wall_tension=values.get("wall_tension", True),
        wall_pressure=values.get("wall_pressure", "continuity"),
        dry_walls=bool(values.get("dry_walls", True)),
        dry_wall_skin=float(values.get("dry_wall_skin", 0.5)),
    )


def background_pressure(values: dict) -> float:
    """Pressure of the EOS at rho = rho0 and e = e0 (Pa): gamma0 E0 for Gruneisen."""
    if values["eos"] == "gruneisen":
        return values["gruneisen_gamma0"] * values["gruneisen_e0"]
    return 0.0


def check_fits(name: str, inner_lo, inner_hi, outer_lo, outer_hi) -> None:
    """ParameterError if the box [inner_lo, inner_hi] is not inside [outer_lo, outer_hi]."""
    inner_lo, inner_hi = np.asarray(inner_lo), np.asarray(inner_hi)
    outer_lo, outer_hi = np.asarray(outer_lo), np.asarray(outer_hi)
    if np.any(inner_lo < outer_lo - 1e-12) or np.any(inner_hi > outer_hi + 1e-12):
        raise ParameterError(
            f"{name} [{inner_lo.tolist()}, {inner_hi.tolist()}] m lies outside the tank "
            f"[{outer_lo.tolist()}, {outer_hi.tolist()}] m"
        )


def resolution_check(values: dict, *lengths: tuple[str, float]) -> None:
    """ParameterError if a length is resolved by fewer than 4 particles (or more than 5e6 total)."""
    dp = values["dp"]
    for name, length in lengths:
        if length < 4 * dp - 1e-12:
            raise ParameterError(
                f"parameter 'dp' = {dp} m is too coarse for {name} = {length} m: "
                f"allowed dp <= {length / 4:g} m (at least 4 particles across)"
            )


def _sum_here(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64)


def _max_here(a):
    return float(a) if np.ndim(a) == 0 else np.asarray(a, dtype=np.float64)


def partial(fluid):
    """(particles, sum, maximum) for a gauge that reduces over the particles.

    For a fluid divided over MPI ranks (the runner's view of a
    :class:`fluid_sph.distributed.DistributedFluid`) the particles are this rank's and
    ``sum(array)`` / ``maximum(number or array, element-wise)`` combine every rank's parts (collective: every rank
    samples the gauges); otherwise the particles are all of them and both return their
    argument. Reading ``fluid.state`` instead would gather every particle every sample.
    """
    if hasattr(fluid, "local_state"):
        return fluid.local_state, fluid.allreduce_sum, fluid.allreduce_max
    return fluid.state, _sum_here, _max_here


def shepard_pressure(fluid, point: np.ndarray) -> float:
    """Kernel-weighted (Shepard) pressure of the fluid particles at ``point`` (dim,), Pa."""
    s, total, _ = partial(fluid)
    cfg = fluid.cfg
    fl = s.kind == 0
    d = s.x[fl] - point
    r = np.sqrt((d * d).sum(axis=1))
    sel = r < cfg.support
    from fluid_sph.kernels import w

    wk = w(r[sel], cfg.h, cfg.kernel, cfg.dim) * s.m[fl][sel] / s.rho[fl][sel]
    wp, ws, n = total([(wk * s.p[fl][sel]).sum(), wk.sum(), np.count_nonzero(sel)])
    return math.nan if n == 0 else float(wp / ws)


def clamped_plate(
    *, dim, length, thickness, hx, hy, width, youngs_modulus, poisson_ratio, density, gravity,
    damping, formulation,
):  # fmt: skip
    """The paper's plate: an ElasticSolid clamped at both ends, wetted on top (DOLFINx).

    In 3D the slice of ``width`` m has roller sides (no y displacement), so that it
    reproduces plane strain. Self weight along -axis dim-1 with ``gravity`` m/s^2.
    """
    import solid_dolfinx as sd

    if dim == 2:
        tm = sd.plate_mesh(length, thickness, hx, hy)
        rollers = None
    else:
        tm = sd.plate_mesh(length, thickness, hx, hy, width=width, element_size_w=min(hx, width))
        rollers = {"front": 1, "back": 1}
    g = np.zeros(dim)
    g[-1] = -gravity
    return sd.ElasticSolid(
        tm,
        youngs_modulus=youngs_modulus,
        poisson_ratio=poisson_ratio,
        density=density,
        wetted="top",
        clamped=["left", "right"],
        rollers=rollers,
        gravity=g,
        damping=damping,
        formulation=formulation,
        name="plate",
    )


def snapshot_times(values: dict) -> list[float]:
    """The snapshot times (s) of a scene's ``snapshot_times`` parameter; ParameterError if bad."""
    from ..snapshots import snapshot_times as parse

    spec = values.get("snapshot_times", "")
    spec = spec.strip() if isinstance(spec, str) else spec
    try:
        return parse(values["t_end"], spec)
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
