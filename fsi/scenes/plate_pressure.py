"""plate-pressure: an elastic plate clamped at both ends under a uniform pressure (no fluid).

The solid-only check behind the hydrostatic water column benchmark (section 4.1 of the seed
paper): a 1 m x 0.05 m aluminium plate, clamped at x = 0 and x = L, loaded on its top face by
the pressure a 2 m water column exerts (rho_f g H = 19.62 kPa) plus its own weight. The
mass-proportional damping lets it settle to the static state within ``t_end``.

Geometry: 2D plane strain, x along the plate and y up; 3D slice: x along the plate, y across
the slice (width), z up, with rollers (no normal displacement) on the faces y = 0 and
y = width so that the slice reproduces plane strain.

Reference (plate theory with self weight, clamped-clamped, cylindrical bending):
``w = -(1/384) q L^4 / D``, ``q = p + rho_s g t``, ``D = E t^3 / (12 (1 - nu^2))``
(-6.86e-5 m for the defaults). Euler-Bernoulli plate theory ignores transverse shear
deformation, which adds ``8 (t/L)^2 / (kappa (1 - nu))`` (Timoshenko, kappa = 5/6; +3.6 % for
the defaults); a converged plane-strain elasticity solution with fully clamped end faces lies
+3.0 % beyond plate theory, and the default incompatible-mode mesh at +1.7 %.
"""

from __future__ import annotations

import numpy as np

from fsi.params import Param, ParameterError
from fsi.scene import Gauge, Reference, Scene

from . import common

LEAVES_OUT = [
    "the fluid: a uniform pressure stands for the water column (no SPH particles, no "
    "contact), so the solid is checked alone against plate theory",
]


PARAMS: list[Param] = [
    Param("dim", 2, "-", "spatial dimension: 2 (plane strain) or 3 (slice)", choices=(2, 3)),
    Param("length", 1.0, "m", "span between the clamped ends", low=0.0, low_open=True),
    Param("thickness", 0.05, "m", "plate thickness", low=0.0, low_open=True),
    Param(
        "width",
        0.025,
        "m",
        "3D slice width (one element of element_size_x by default; ignored in 2D)",
        low=0.0,
        low_open=True,
    ),
    Param("youngs_modulus", 67.5e9, "Pa", "Young's modulus E", low=0.0, low_open=True),
    Param(
        "poisson_ratio",
        0.34,
        "-",
        "Poisson ratio nu",
        low=-1.0,
        high=0.5,
        low_open=True,
        high_open=True,
    ),
    Param("density", 2700.0, "kg/m^3", "solid density rho_s", low=0.0, low_open=True),
    Param("pressure", 19620.0, "Pa", "uniform pressure on the top face (pushes down)"),
    Param(
        "gravity", 9.81, "m/s^2", "gravity magnitude for the self weight (acts downward)", low=0.0
    ),
    Param("element_size_x", 0.025, "m", "element size along the plate", low=0.0, low_open=True),
    Param(
        "element_size_y",
        0.0125,
        "m",
        "element size through the thickness (the paper's y; z in 3D)",
        low=0.0,
        low_open=True,
    ),
    Param(
        "damping",
        3000.0,
        "1/s",
        "mass-proportional damping alpha (3000: about critical for the first mode)",
        low=0.0,
    ),
    Param(
        "formulation",
        "incompatible",
        "-",
        "element stiffness: incompatible modes (no bending lock) or full (plain Q1/H8)",
        choices=("incompatible", "full"),
    ),
    Param("t_end", 0.01, "s", "end time", low=0.0, low_open=True),
    Param("dt_scale", 0.9, "-", "beta: dt = beta * stable dt", low=0.0, high=1.0, low_open=True),
    Param("field_interval", 0.001, "s", "time between solid field outputs (<= 0: first/last)"),
]


def plate_theory_deflection(
    length: float,
    thickness: float,
    youngs_modulus: float,
    poisson_ratio: float,
    density: float,
    pressure: float,
    gravity: float,
) -> float:
    """Mid-span deflection of a clamped-clamped plate in cylindrical bending, m (negative down).

    ``w = -(1/384) q L^4 / D`` with ``q = p + rho g t`` (Pa) and ``D = E t^3 / (12 (1 - nu^2))``.
    """
    D = youngs_modulus * thickness**3 / (12.0 * (1.0 - poisson_ratio**2))
    q = pressure + density * gravity * thickness
    return -q * length**4 / (384.0 * D)


def shear_correction(length: float, thickness: float, poisson_ratio: float) -> float:
    """Timoshenko factor w_T / w_EB = 1 + 8 (t/L)^2 / (kappa (1 - nu)), kappa = 5/6 (clamped)."""
    return 1.0 + 8.0 * (thickness / length) ** 2 / ((5.0 / 6.0) * (1.0 - poisson_ratio))


def build(values: dict) -> Scene:
    """Build the plate-pressure scene from validated parameter values."""
    v = dict(values)
    dim = int(v["dim"])
    L, t, W = v["length"], v["thickness"], v["width"]
    hx, hy = v["element_size_x"], v["element_size_y"]
    if hx > L:
        raise ParameterError(
            f"parameter 'element_size_x' = {hx!r} exceeds 'length' = {L!r}; need <= length"
        )
    if hy > t:
        raise ParameterError(
            f"parameter 'element_size_y' = {hy!r} exceeds 'thickness' = {t!r}; need <= thickness"
        )
    import solid_dolfinx as sd
    from coupling.rigid import pressure_forces

    sd.validate_material(v["youngs_modulus"], v["poisson_ratio"], v["density"])
    if dim == 2:
        mid = np.array([0.5 * L, 0.5 * t])
    else:
        mid = np.array([0.5 * L, 0.5 * W, 0.5 * t])
    solid = common.clamped_plate(
        dim=dim, length=L, thickness=t, hx=hx, hy=hy, width=W,
        youngs_modulus=v["youngs_modulus"], poisson_ratio=v["poisson_ratio"],
        density=v["density"], gravity=v["gravity"], damping=v["damping"],
        formulation=v["formulation"],
    )  # fmt: skip
    x0, _ = solid.surface_state()
    f_top = pressure_forces(x0, solid.surface().segments, v["pressure"])
    f_top.setflags(write=False)

    def external_forces(_t: float) -> np.ndarray:
        return f_top

    def sample(probe) -> list[float]:
        return [probe.solid.deflection_at(mid)]

    w_theory = plate_theory_deflection(
        L, t, v["youngs_modulus"], v["poisson_ratio"], v["density"], v["pressure"], v["gravity"]
    )
    w_shear = w_theory * shear_correction(L, t, v["poisson_ratio"])
    t_end = v["t_end"]

    def results(history: dict, scene: Scene) -> dict:
        tt = np.asarray(history["t"], dtype=float)
        w = np.asarray(history["deflection_mid_m"], dtype=float)
        sel = tt >= tt[-1] - 0.2 * (tt[-1] - tt[0]) if tt.size else np.zeros(0, dtype=bool)
        settled = float(np.mean(w[sel])) if np.any(sel) else float("nan")
        spread = float(np.max(w[sel]) - np.min(w[sel])) if np.any(sel) else float("nan")
        return {
            "deflection_mid": settled,
            "deflection_mid_spread_last20": spread,
            "theory_deflection": w_theory,
            "relative_error": (settled - w_theory) / w_theory,
            "theory_deflection_with_shear": w_shear,
            "relative_error_with_shear": (settled - w_shear) / w_shear,
            "stable_dt": solid.stable_dt(),
            "formulation": v["formulation"],
        }

    notes = [
        solid.describe(),
        f"mid-span probe at {mid.tolist()} m (mid-plane); settled value = mean over the last "
        "20 % of the run",
        f"plate theory w = {w_theory:.4e} m; with Timoshenko shear correction {w_shear:.4e} m",
        *solid.notes,
    ]
    if dim == 3:
        notes.append("3D slice: rollers (u_y = 0) on y = 0 and y = width reproduce plane strain")
    return Scene(
        name="plate-pressure",
        params=v,
        t_end=t_end,
        dt_scale=v["dt_scale"],
        solid=solid,
        external_forces=external_forces,
        gauges=[Gauge(columns=["deflection_mid_m"], sample=sample)],
        results=results,
        plot_columns=["deflection_mid_m"],
        references=[
            Reference(column="deflection_mid_m", label="plate theory", values=w_theory),
            Reference(
                column="deflection_mid_m", label="plate theory + shear (Timoshenko)", values=w_shear
            ),
        ],
        field_interval=v["field_interval"],
        notes=notes,
    )
