"""Swap the solid: one solid-only loop, two solids behind the same protocol.

A uniform pressure (a 2 m water column, 19.62 kPa) acts on the top face of a 1 m x 0.05 m
aluminium plate. The same loop drives

1. the DOLFINx elastic plate (clamped ends, self weight, damped to its static state), and
2. a RigidFixed plate (the same top surface as plain numpy segments),

and prints the net reaction and the mid-span deflection of each. The loop only uses the
``coupling.protocols.SolidSolver`` methods, so any user solid drops in.

Run: ``python demos/solid_swap.py`` or ``mpiexec -n 2 python demos/solid_swap.py``.
``FSI_DEMO_QUICK=1`` runs a coarser mesh for a shorter time.
"""

import os

import dolfinx_solver  # noqa: F401  (MPI first, then DOLFINx)

# isort: split

import numpy as np
from mpi4py import MPI

import solid_dolfinx as sd
from coupling.protocols import SolidSolver
from coupling.rigid import RigidFixed, line_surface, pressure_forces, segment_mass_from_total

QUICK = os.environ.get("FSI_DEMO_QUICK", "") == "1"
comm = MPI.COMM_WORLD
say = print if comm.rank == 0 else (lambda *a, **k: None)

L, T = 1.0, 0.05  # span and thickness, m
E, NU, RHO = 67.5e9, 0.34, 2700.0  # aluminium
P, G = 19620.0, 9.81  # pressure on the top face, Pa; gravity, m/s^2
HX, HY = (0.05, 0.025) if QUICK else (0.025, 0.0125)
T_END = 0.004 if QUICK else 0.01  # s
BETA = 0.9
DT_CAP = 2e-6  # s, the step for solids with no limit of their own (a rigid body: inf)


def run(solid: SolidSolver, t_end: float) -> None:
    """The solid-only loop: pressure on the current surface, advance, repeat."""
    assert isinstance(solid, SolidSolver)
    seg = solid.surface().segments
    while solid.time < t_end:
        x, _ = solid.surface_state()
        solid.apply_surface_forces(pressure_forces(x, seg, P))
        solid.advance(BETA * min(solid.stable_dt(), DT_CAP))


# 1. the elastic plate --------------------------------------------------------------------
plate = sd.ElasticSolid(
    sd.plate_mesh(L, T, HX, HY, comm=comm),
    youngs_modulus=E,
    poisson_ratio=NU,
    density=RHO,
    wetted="top",
    clamped=["left", "right"],
    gravity=[0.0, -G],
    damping=3000.0,
)
say(plate.describe())
run(plate, T_END)
D = E * T**3 / (12 * (1 - NU**2))
w_theory = -(P + RHO * G * T) * L**4 / (384 * D)
w = plate.deflection_at([L / 2, T / 2])
R = plate.reaction()
say(
    f"elastic plate : t = {plate.time:.4f} s, mid-span deflection {w:+.4e} m "
    f"(plate theory {w_theory:+.4e} m, {100 * (w / w_theory - 1):+.2f} %)"
)
say(
    f"                reaction of the clamps {R[0]:+.2f}, {R[1]:+.2f} N/m "
    f"(load p L + rho g t L = {(P + RHO * G * T) * L:.2f} N/m)"
)

# 2. the same top surface as a rigid fixed body ---------------------------------------------
x, seg = line_surface((L, T), (0.0, T), round(L / HX))  # right to left: outward normal +y
rigid = RigidFixed(x, seg, segment_mass_from_total(x, seg, RHO * L * T), name="rigid plate")
run(rigid, T_END)
F = rigid.net_force
say(f"rigid plate   : t = {rigid.time:.4f} s, deflection 0 m by construction")
say(
    f"                net force recorded {F[0]:+.2f}, {F[1]:+.2f} N/m "
    f"(reaction {-F[0]:+.2f}, {-F[1]:+.2f} N/m; p L = {P * L:.2f} N/m, no self weight)"
)
t_hist, f_hist = rigid.history()
say(f"                {t_hist.size} steps recorded, impulse {rigid.impulse[1]:+.4f} N s/m")
assert np.allclose(F, [0.0, -P * L])
