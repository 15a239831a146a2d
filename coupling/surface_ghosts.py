"""Mirror (ghost) particles across a solid's wetted surface, for the fluid's SPH sums.

Why: the penalty contact alone leaves the fluid particles next to a contact surface with no
neighbours below them (no wall particles, only the springs). Their kernel sums are
truncated: the pressure term ``P_i / rho_i^2 sum_j m_j grad W_ij`` is not balanced from
the solid's side, so each particle of the first layer is pushed onto the surface and away
from its neighbours by a force of the order of the full pressure over one particle
spacing. On the frictionless contact nothing holds such a layer in place sideways; a
resting column at the fluid's default artificial viscosity (alpha = 0.02) turns disordered
at the bottom within 0.1-0.3 s (the second layer sinks between the first-layer particles,
which slide apart). Completing the kernel support from the solid's side removes the cause.

What: before each rates evaluation every fluid particle i on the fluid side of the surface
and within one kernel support of it (closest-point gap ``0 < d < support`` on its nearest
segment, :meth:`coupling.contact.PenaltyContact.project`) gets one image g, its mirror
across the tangent plane at its closest point x_c (outward unit normal n):

* position ``x_g = x_i - 2 d n``;
* velocity, free slip (the contact is frictionless) and no penetration relative to the
  surface velocity u at x_c (the segment nodes' velocities through the shape functions):
  ``v_g = v_i - 2 ((v_i - u) . n) n``;
* pressure extrapolated hydrostatically from the particle (Adami et al. 2012, without the
  wall acceleration term): ``P_g = P_i + rho_i g . (x_g - x_i)``, density from the linear
  EOS at the particle, ``rho_g = rho_i + (P_g - P_i) / c_i^2``, sound speed and mass copied.

The images are dynamic-boundary (wall-kind) halo particles of the fluid for that one
evaluation: they enter the fluid's momentum, continuity and energy sums like wall
particles (no density diffusion with them), they are not integrated, and the fluid
reports the force each image received from the fluid (its ``acc`` times its mass). That
force is the fluid's pressure (and viscous/artificial-viscosity) load on the surface; it
is spread to the segment's nodes through the shape functions at x_c
(:meth:`SurfaceGhosts.node_forces`), so action equals reaction and the solid feels the
same load that the images exert on the fluid. The penalty springs stay as they are and
keep the particles out of the solid; with the images carrying the pressure they are
barely compressed at rest.

Limits: a mirror is exact for a flat surface; at a convex edge or vertex (particles
whose closest point is on an edge, kind ``EDGE_FRONT``) the image is taken across the
rounded contact normal, and near concave corners the images of two faces may overlap.
The wall's own acceleration is left out of P_g (the plate and the columns accelerate
little compared with g).

This module depends on numpy and :mod:`coupling` only; the fluid calls the object as its
ghost provider (:meth:`fluid_sph.solver.FluidSolver.set_ghost_provider`) with bare arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coupling import contact_kernels as ck
from coupling.contact import ContactSettings, PenaltyContact
from coupling.protocols import SurfaceTopology

__all__ = ["GhostBatch", "SurfaceGhosts", "shape_functions"]


def shape_functions(xi: np.ndarray, nv: int) -> np.ndarray:
    """Shape-function values (c, nv) at parametric points xi (c, dim - 1).

    Lines (nv = 2): (1 - xi) / 2, (1 + xi) / 2; bilinear quads (nv = 4): nodes at
    (-1, -1), (1, -1), (1, 1), (-1, 1) (as :mod:`coupling.contact_kernels`).
    """
    a = xi[:, 0]
    if nv == 2:
        return np.stack([0.5 * (1.0 - a), 0.5 * (1.0 + a)], axis=1)
    b = xi[:, 1]
    sa = np.array([-1.0, 1.0, 1.0, -1.0])
    sb = np.array([-1.0, -1.0, 1.0, 1.0])
    return 0.25 * (1.0 + a[:, None] * sa) * (1.0 + b[:, None] * sb)


@dataclass
class GhostBatch:
    """The images of one rates evaluation (G rows), as the fluid takes them.

    Attributes:
        source: (G,) int64 index of the fluid particle each image mirrors.
        x, v: (G, dim) position (m) and velocity (m/s).
        rho: (G,) density, kg/m^3. p: (G,) pressure, Pa. c: (G,) sound speed, m/s.
        m: (G,) mass, kg.
        surface_velocity: (G, dim) velocity of the surface at the image's foot point, m/s
            (the fluid books the work of the image forces with it).
    """

    source: np.ndarray
    x: np.ndarray
    v: np.ndarray
    rho: np.ndarray
    p: np.ndarray
    c: np.ndarray
    m: np.ndarray
    surface_velocity: np.ndarray

    @property
    def n(self) -> int:
        return int(self.source.shape[0])


class SurfaceGhosts:
    """Mirror images of the fluid particles across a solid's wetted surface (module doc).

    Args:
        topology: the solid's wetted segments (fixed for the run).
        support: kernel support radius of the fluid, m (> 0): particles closer than this to
            the surface get an image.
        gravity: (dim,) gravity vector, m/s^2, for the hydrostatic pressure of the images.
        contact_settings: optional, only its Newton/least-squares controls are used for the
            closest-point search on 3D quads.

    Use: ``set_surface(x_nodes, v_nodes)`` before each rates evaluation, the fluid calls the
    object (``__call__``), then ``node_forces(forces)`` turns the forces the fluid reports
    on the images into surface nodal forces.
    """

    def __init__(
        self,
        topology: SurfaceTopology,
        support: float,
        gravity,
        contact_settings: ContactSettings | None = None,
    ):
        support = float(support)
        if not (np.isfinite(support) and support > 0.0):
            raise ValueError(f"SurfaceGhosts.support = {support!r} is outside (0, inf) m")
        self.topology = topology
        self.support = support
        self.dim = 2 if topology.segments.shape[1] == 2 else 3
        g = np.asarray(gravity, dtype=np.float64).ravel()[: self.dim]
        if g.shape != (self.dim,) or not np.all(np.isfinite(g)):
            raise ValueError(f"SurfaceGhosts.gravity must be {self.dim} finite numbers, got {g}")
        self.gravity = g
        extra = {}
        if contact_settings is not None:
            extra = dict(
                ls_iterations=contact_settings.ls_iterations,
                newton_tol=contact_settings.newton_tol,
                newton_max_iter=contact_settings.newton_max_iter,
            )
        # contact_range = max(thickness, 2 band_below) = support: the nearest segment of
        # every particle within one support of the surface
        settings = ContactSettings(thickness=support, dt_c=1.0, band_below=0.25 * support, **extra)
        self._finder = PenaltyContact(topology, settings)
        self._x_nodes = None
        self._v_nodes = None
        self.last: GhostBatch | None = None
        self._segment = np.zeros(0, dtype=np.int64)
        self._xi = np.zeros((0, self.dim - 1))

    def set_surface(self, x_nodes: np.ndarray, v_nodes: np.ndarray | None = None) -> None:
        """The surface nodes' positions (n, dim) in m and velocities in m/s for the next call."""
        self._x_nodes = np.ascontiguousarray(x_nodes, dtype=np.float64)
        self._v_nodes = (
            np.zeros_like(self._x_nodes)
            if v_nodes is None
            else np.ascontiguousarray(v_nodes, dtype=np.float64)
        )

    def __call__(self, x, v, rho, p, c, m, fluid) -> GhostBatch:
        """Images of the particles ``fluid`` (bool mask) near the surface set last.

        Args:
            x, v: (N, dim) positions (m) and velocities (m/s) at which the rates are taken.
            rho, p, c, m: (N,) density kg/m^3, pressure Pa, sound speed m/s, mass kg.
            fluid: (N,) bool, the particles that may get an image.

        Returns:
            A :class:`GhostBatch` (kept as ``self.last`` for :meth:`node_forces`).
        """
        if self._x_nodes is None:
            raise RuntimeError("SurfaceGhosts: set_surface() must be called before use")
        proj = self._finder.project(x, self._x_nodes, fluid=fluid)
        gap = proj.gap
        ok = (proj.segment >= 0) & ((proj.kind == ck.KIND_FACE) | (proj.kind == ck.KIND_EDGE_FRONT))
        ok[ok] = (gap[ok] > 0.0) & (gap[ok] < self.support)
        src = np.flatnonzero(ok)
        n = proj.normal[src]
        d = gap[src]
        seg = proj.segment[src]
        xi = np.ascontiguousarray(proj.xi[src])
        segs = self.topology.segments[seg]  # (G, nv)
        sf = shape_functions(xi, segs.shape[1])
        u = np.einsum("gq,gqd->gd", sf, self._v_nodes[segs])
        xs = x[src]
        vs = v[src]
        xg = xs - 2.0 * d[:, None] * n
        vn = np.einsum("gd,gd->g", vs - u, n)
        vg = vs - 2.0 * vn[:, None] * n
        rs = rho[src]
        dp_h = rs * ((xg - xs) @ self.gravity)  # hydrostatic P_g - P_i
        cs = c[src]
        batch = GhostBatch(
            source=src,
            x=np.ascontiguousarray(xg),
            v=np.ascontiguousarray(vg),
            rho=rs + dp_h / (cs * cs),
            p=p[src] + dp_h,
            c=cs.copy(),
            m=m[src].copy(),
            surface_velocity=np.ascontiguousarray(u),
        )
        self.last = batch
        self._segment = seg
        self._xi = xi
        return batch

    def node_forces(self, forces: np.ndarray) -> np.ndarray:
        """Nodal forces (n_nodes, dim), N, from the forces (G, dim) of the fluid on the last
        images: each image's force goes to its segment's nodes by the shape functions at its
        foot point (they sum to one: the total is kept)."""
        out = np.zeros((self.topology.n_nodes, self.dim))
        f = np.asarray(forces, dtype=np.float64)
        if f.shape[0] == 0:
            return out
        segs = self.topology.segments[self._segment]
        sf = shape_functions(self._xi, segs.shape[1])
        for q in range(segs.shape[1]):
            np.add.at(out, segs[:, q], sf[:, q, None] * f)
        return out
