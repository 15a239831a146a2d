"""Your own solid in a coupled scene: a column on a linear spring, hit by the dam-break wave.

The solid is written here in plain numpy: a rigid square column (the dam-break column's
outer faces) whose base sits on a spring of stiffness K and a dashpot C along x, so it
sways as one body: ``M x'' = F_x - K x - C x'``. It meets
``coupling.protocols.SolidSolver`` (``dim``, ``time``, ``surface``, ``surface_state``,
``apply_surface_forces``, ``advance``, ``stable_dt``), so ``fsi.run("dam-break-column",
solid=...)`` couples it with the fluid through the same penalty contact as the built-in
rigid and elastic columns; the scene's gauges use only that protocol.

Run: ``python demos/spring_column.py`` or ``mpiexec -n 2 python demos/spring_column.py``
(the fluid is
divided over the ranks, fluid_sph.distributed; rank 0 writes).
``FSI_DEMO_QUICK=1`` runs a coarse, short wave (0.45 s: the first impact).
"""

import math
import os

import numpy as np

import fsi
from coupling.protocols import SurfaceTopology
from coupling.shapes import column_surface

QUICK = os.environ.get("FSI_DEMO_QUICK", "") == "1"
try:
    from mpi4py import MPI

    RANK = MPI.COMM_WORLD.rank
except ImportError:  # pragma: no cover
    RANK = 0
say = print if RANK == 0 else (lambda *a, **k: None)


class SpringColumn:
    """A rigid column on a spring and dashpot along x (plain numpy, SI units).

    Args:
        center: (x, y) of the column's axis at rest, m. size: side, m. height: m.
        mass: column mass M, kg. stiffness: K, N/m. damping: C, N s/m.
    """

    def __init__(self, center, size=0.12, height=0.75, mass=12.85, stiffness=2e5, damping=50.0):
        self.dim = 3
        x, seg = column_surface(
            "square", center=center, size=size, height=height, element_size=0.04
        )
        self.x0 = x
        self.mass, self.k, self.c = float(mass), float(stiffness), float(damping)
        seg_mass = np.full(seg.shape[0], self.mass / seg.shape[0])
        self._topology = SurfaceTopology(seg, seg_mass, x.shape[0], "spring column")
        self.time = 0.0
        self.u = 0.0  # displacement along x, m
        self.v = 0.0  # velocity at the half step, m/s
        self.force = np.zeros_like(x)
        self.u_max = 0.0

    def surface(self):
        return self._topology

    def surface_state(self):
        x = self.x0.copy()
        x[:, 0] += self.u
        v = np.zeros_like(x)
        v[:, 0] = self.v
        return x, v

    def apply_surface_forces(self, forces):
        self.force = np.asarray(forces, dtype=float)

    def advance(self, dt):
        # central difference: v^{n+1/2} = v^{n-1/2} + dt a^n, u^{n+1} = u^n + dt v^{n+1/2}
        a = (self.force[:, 0].sum() - self.k * self.u - self.c * self.v) / self.mass
        self.v += dt * a
        self.u += dt * self.v
        self.u_max = max(self.u_max, abs(self.u))
        self.time += dt

    def stable_dt(self):
        # central difference is stable for omega dt < 2; keep a factor 10 below
        return 0.2 / math.sqrt(self.k / self.mass)


column = SpringColumn(center=(0.96, 0.0))
t_end = 0.45 if QUICK else 1.0
res = fsi.run(
    "dam-break-column",
    out="results/demo-spring-column",
    progress=False,
    solid=column,
    dp=0.03 if QUICK else 0.02,
    t_end=t_end,
    field_interval=0.0,
    snapshot_times="none",
)
r = res.results
f_static = r["peak_force_N"]
say(f"solid: {res.summary['parameters']['solid']} (symmetry plane: off, full tank)")
say(f"peak force {r['peak_force_N']:.2f} N at t = {r['peak_time_s']:.3f} s (filtered)")
say(
    f"spring column: largest sway {1e3 * column.u_max:.3f} mm "
    f"(static sway under the peak force: {1e3 * f_static / column.k:.3f} mm)"
)
if "distributed" in res.summary:  # under mpiexec -n N: how the fluid was divided
    say(f"particles per rank: {res.summary['distributed']['particles_per_rank']}")
say("outputs in results/demo-spring-column/")
