"""Penalty node-to-surface contact between SPH particles and a solid's wetted surface.

The method of section 3 of the paper (LS-DYNA's node-to-surface penalty contact): fluid
particles are slave nodes, the solid's wetted facets (``SurfaceTopology.segments``) are
master segments, 2-node lines in 2D and 4-node bilinear quadrilaterals in 3D. The contact
is friction-free: only a normal force is exchanged.

Rules (SI units; ``thickness``, ``band_below`` from :class:`ContactSettings`):

* **Search.** The segments' bounding boxes, inflated by the search radius
  ``R = search_factor * max(thickness, 2 * band_below)``, are bucketed in a uniform grid
  (counting sort); each particle visits only its own bucket, so a particle far from the
  surface costs one look-up and the work grows with the number of particles near it.
* **Master segment (eqs 21-25).** Each particle gets one master segment: the nearest
  (closest-point distance, only distances ``<= max(thickness, 2 * band_below)`` count).
  On a segment the closest point comes from the closed form in 2D and, in 3D, from three
  least-squares iterations then Newton-Raphson (eqs 26-30) clamped to [-1, 1]^2, with the
  closed-form closest points on the 4 straight edges kept when closer: a node that projects
  outside every segment (eqs 23-24 fail) falls back on the closest edge or vertex. Ties
  (a node over a shared edge or vertex) go to the segment whose normal is most aligned
  with ``g = t - r`` (the max rule of eq 25), then to the lower segment id.
* **Gap and normal.** If the node projects inside its segment, gap = ``n . (t - r)``
  (eq 31) with n the segment's outward unit normal at the contact point. If the closest
  point is on an edge or a vertex and the node is on the fluid side (``n . g >= 0``),
  gap = ``|g|`` and the contact normal is ``g / |g|``: the contact shell is rounded around
  convex edges and open boundaries, and the force derives from a potential there too. If
  it is on an edge or vertex and the node is behind the segment, the node counts (gap =
  ``n . g``, normal n) only when ``-n . g >= |g| / 2`` (within 60 degrees of the inward
  normal); a node beside and behind an open edge is left alone.
* **Contact (eq 31 with a thickness).** A particle is in contact when
  ``-band_below < gap < thickness``; its penetration is ``l = gap - thickness < 0``. The
  particle's centre is thus kept about one contact thickness (default half the particle
  spacing) from the surface. A particle deeper than ``band_below`` behind the surface
  (e.g. on the dry side of a thin plate) is ignored, never pulled through.
* **Force (eqs 32-33).** ``f = -l k n`` on the particle with
  ``k = 0.5 SLSFAC SFS SFM (m1 m2 / (m1 + m2)) / dt_c^2``: m1 the particle mass, m2 the
  segment mass. The paper's "SFS or SFM" is taken as the product SFS * SFM (both default
  to 1, which gives the paper's stiffness). The reaction ``-f`` goes to the segment's nodes
  through the shape functions at the contact point, so that action equals reaction.
* **Time step.** Each contact is a spring k between masses m1 and m2, stable for the
  central-difference / leap-frog step while ``dt < 2 sqrt(m_eff / k) =
  2 dt_c / sqrt(0.5 SLSFAC SFS SFM)`` (about 8.9 dt_c with the defaults); see
  :meth:`PenaltyContact.stable_dt`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property

import numba
import numpy as np

from coupling import contact_kernels as ck
from coupling.protocols import SurfaceTopology

__all__ = [
    "ContactSettings",
    "ContactResult",
    "Projection",
    "PenaltyContact",
    "check_initial_overlap",
]

KIND_NAMES = {
    ck.KIND_NONE: "none",
    ck.KIND_FACE: "face",
    ck.KIND_EDGE_FRONT: "edge-front",
    ck.KIND_EDGE_BEHIND: "edge-behind",
    ck.KIND_EDGE_EXCLUDED: "edge-excluded",
}

_MAX_CELLS = 1 << 24

# The nearest-segment search runs on all Numba threads from this many particles on; below,
# one thread is faster (no thread start and barrier).
PARALLEL_MIN_PARTICLES = 8192


def _check_range(name, value, unit, low, high, low_open, high_open, meaning):
    """Raise ValueError naming the parameter, its value and the allowed range."""
    lb = "(" if low_open else "["
    hb = ")" if high_open else "]"
    rng = f"{lb}{low:g}, {high:g}{hb}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"ContactSettings.{name} = {value!r} is not a number; allowed range {rng} {unit} "
            f"({meaning})"
        ) from None
    bad = (
        not math.isfinite(v)
        or v < low
        or (low_open and v == low)
        or v > high
        or (high_open and v == high)
    )
    if bad:
        raise ValueError(
            f"ContactSettings.{name} = {value!r} is outside the allowed range {rng} {unit} "
            f"({meaning})"
        )
    return v


@dataclass(frozen=True)
class ContactSettings:
    """Parameters of the penalty contact, validated on construction.

    Attributes:
        thickness: contact thickness, m, > 0. A particle is in contact when its signed
            distance to the surface along the outward normal is below it; half the initial
            particle spacing is the usual choice (:meth:`from_spacing`).
        dt_c: the time step of eq 33, s, > 0: the initial solution time step.
        slsfac: SLSFAC, scale factor of the sliding-interface penalty (eq 33), > 0.
        sfs: SFS, slave penalty scale factor, > 0.
        sfm: SFM, master penalty scale factor, > 0 (the stiffness uses SFS * SFM).
        band_below: depth of the band behind the surface in which particles still count, m,
            > 0; None means ``thickness``.
        search_factor: the segments' boxes are inflated by
            ``search_factor * max(thickness, 2 band_below)``, >= 1.
        ls_iterations: least-squares iterations before Newton (3D quads), >= 0.
        newton_tol: Newton tolerance on the parametric step, in (0, 0.1].
        newton_max_iter: Newton iteration cap, >= 1.
    """

    thickness: float
    dt_c: float
    slsfac: float = 0.1
    sfs: float = 1.0
    sfm: float = 1.0
    band_below: float | None = None
    search_factor: float = 1.5
    ls_iterations: int = 3
    newton_tol: float = 1e-12
    newton_max_iter: int = 25

    def __post_init__(self):
        inf = math.inf
        spec = [
            ("thickness", "m", 0.0, inf, True, True, "contact thickness"),
            ("dt_c", "s", 0.0, inf, True, True, "time step of the penalty stiffness, eq 33"),
            ("slsfac", "-", 0.0, inf, True, True, "sliding interface penalty scale, eq 33"),
            ("sfs", "-", 0.0, inf, True, True, "slave penalty scale factor, eq 33"),
            ("sfm", "-", 0.0, inf, True, True, "master penalty scale factor, eq 33"),
            ("search_factor", "-", 1.0, inf, False, True, "search radius / contact range"),
            ("newton_tol", "-", 0.0, 0.1, True, False, "Newton parametric tolerance"),
        ]
        for name, unit, lo, hi, lo_open, hi_open, meaning in spec:
            v = _check_range(name, getattr(self, name), unit, lo, hi, lo_open, hi_open, meaning)
            object.__setattr__(self, name, v)
        if self.band_below is None:
            object.__setattr__(self, "band_below", self.thickness)
        else:
            meaning = "depth of the contact band behind the surface"
            v = _check_range("band_below", self.band_below, "m", 0.0, inf, True, True, meaning)
            object.__setattr__(self, "band_below", v)
        for name, lo, meaning in (
            ("ls_iterations", 0, "least-squares iterations before Newton"),
            ("newton_max_iter", 1, "Newton iteration cap"),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise ValueError(
                    f"ContactSettings.{name} = {v!r} is outside the allowed range: an integer "
                    f">= {lo} ({meaning})"
                )
            object.__setattr__(self, name, int(v))

    @classmethod
    def from_spacing(cls, dx: float, dt_c: float, **kwargs) -> ContactSettings:
        """Settings with the default thickness, half the initial particle spacing dx (m)."""
        try:
            ok = math.isfinite(float(dx)) and float(dx) > 0.0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(
                f"particle spacing dx = {dx!r} m is outside the allowed range (0, inf) "
                f"(the default contact thickness is dx / 2)"
            )
        return cls(thickness=0.5 * float(dx), dt_c=dt_c, **kwargs)

    @property
    def contact_range(self) -> float:
        """Largest closest-point distance that can give a contact, m."""
        return max(self.thickness, 2.0 * self.band_below)

    @property
    def search_radius(self) -> float:
        """Inflation of the segments' bounding boxes, m."""
        return self.search_factor * self.contact_range

    @property
    def k_factor(self) -> float:
        """0.5 SLSFAC SFS SFM / dt_c^2 in 1/s^2: k = k_factor * m1 m2 / (m1 + m2) (eq 33)."""
        return 0.5 * self.slsfac * self.sfs * self.sfm / self.dt_c**2


@dataclass
class Projection:
    """Nearest master segment of every particle (before the contact test).

    Attributes:
        segment: (N,) int64, the nearest segment within the contact range, or -1.
        kind: (N,) int8, where its closest point lies (``contact_kernels.KIND_*``).
        xi: (N, dim - 1) parametric coordinates of the closest point.
        gap: (N,) signed gap, m (see the module docstring; > 0 on the fluid side).
        distance: (N,) closest-point distance, m.
        normal: (N, dim) unit contact normal, out of the solid.
    """

    segment: np.ndarray
    kind: np.ndarray
    xi: np.ndarray
    gap: np.ndarray
    distance: np.ndarray
    normal: np.ndarray


@dataclass
class ContactResult:
    """The contact forces of one evaluation.

    Per-contact arrays have one row per particle in contact (c rows), in increasing
    particle index.

    Attributes:
        n_particles: N, the number of particles passed in.
        particle_index: (c,) int64, the particles in contact.
        force: (c, dim) force on those particles, N (eq 32).
        node_forces: (n, dim) reaction on the surface nodes, N (sums to -force.sum(0)).
        segment: (c,) int64 master segment of each contact.
        xi: (c, dim - 1) parametric contact point on it (xi in 2D, (xi, eta) in 3D).
        penetration: (c,) l = gap - thickness < 0, m (eq 31).
        normal: (c, dim) unit contact normal (out of the solid).
        stiffness: (c,) penalty stiffness k, N/m (eq 33).
        kind: (c,) int8 ``contact_kernels.KIND_*`` of each contact.
        potential_energy: sum of k l^2 / 2 over the contacts, J.
        contacts_all, max_penetration_all: with the fluid divided over MPI ranks, the
            count and the deepest penetration over every rank (-1 / NaN: this result's own;
            the coupler sets them, node_forces then holding every rank's share too).
    """

    n_particles: int
    particle_index: np.ndarray
    force: np.ndarray
    node_forces: np.ndarray
    segment: np.ndarray
    xi: np.ndarray
    penetration: np.ndarray
    normal: np.ndarray
    stiffness: np.ndarray
    kind: np.ndarray
    potential_energy: float = 0.0
    contacts_all: int = -1
    max_penetration_all: float = math.nan
    _dense: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def n_contacts(self) -> int:
        """Number of particles in contact (over every rank when ``contacts_all`` is set)."""
        if self.contacts_all >= 0:
            return self.contacts_all
        return int(self.particle_index.shape[0])

    @property
    def max_penetration(self) -> float:
        """Largest penetration depth -l over the contacts, m (0 without contact)."""
        if not math.isnan(self.max_penetration_all):
            return self.max_penetration_all
        return float(-self.penetration.min()) if self.penetration.size else 0.0

    @cached_property
    def total_force(self) -> np.ndarray:
        """(dim,) force of the fluid on the solid, N: the sum of the node forces."""
        return self.node_forces.sum(axis=0)

    @property
    def particle_forces(self) -> np.ndarray:
        """(N, dim) contact force on every particle, N (zero where not in contact)."""
        if self._dense is None:
            dense = np.zeros((self.n_particles, self.node_forces.shape[1]))
            dense[self.particle_index] = self.force
            self._dense = dense
        return self._dense


def _as_points(x, name, dim=None):
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3) or (dim is not None and a.shape[1] != dim):
        want = f"(*, {dim})" if dim is not None else "(*, 2) or (*, 3)"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.argwhere(~np.isfinite(a))[0, 0])
        raise ValueError(f"{name} has a non-finite coordinate (row {bad}: {a[bad]})")
    return a


def _active_mask(fluid, n):
    """(n,) bool from None (all), a bool mask or an index array."""
    if fluid is None:
        return np.ones(n, dtype=np.bool_)
    f = np.asarray(fluid)
    if f.size == 0 and f.ndim == 1:
        return np.zeros(n, dtype=np.bool_)
    if f.dtype == np.bool_:
        if f.shape != (n,):
            raise ValueError(f"fluid mask must have shape ({n},), got {f.shape}")
        return np.ascontiguousarray(f)
    if not np.issubdtype(f.dtype, np.integer) or f.ndim != 1:
        raise ValueError(
            f"fluid must be a bool mask ({n},) or a 1-D integer index array, got dtype "
            f"{f.dtype} shape {f.shape}"
        )
    if f.size and (f.min() < 0 or f.max() >= n):
        raise ValueError(f"fluid indices must lie in [0, {n - 1}], got [{f.min()}, {f.max()}]")
    mask = np.zeros(n, dtype=np.bool_)
    mask[f] = True
    return mask


class PenaltyContact:
    """Penalty node-to-surface contact of particles on one solid's wetted surface.

    Args:
        topology: the solid's wetted segments and segment masses (fixed for the run).
        settings: the contact parameters.

    Attributes:
        topology, settings, dim (2 for line segments, 3 for quads).
    """

    def __init__(self, topology: SurfaceTopology, settings: ContactSettings):
        if not isinstance(topology, SurfaceTopology):
            # a look-alike (e.g. solid_dolfinx's WettedSurface): convert and validate
            try:
                topology = SurfaceTopology(
                    topology.segments,
                    topology.segment_mass,
                    int(topology.n_nodes),
                    getattr(topology, "name", "solid"),
                )
            except AttributeError:
                raise ValueError(
                    "topology must have segments, segment_mass and n_nodes "
                    f"(a SurfaceTopology), got {type(topology).__name__}"
                ) from None
        if not isinstance(settings, ContactSettings):
            raise ValueError(f"settings must be ContactSettings, got {type(settings).__name__}")
        self.topology = topology
        self.settings = settings
        self.dim = 2 if topology.segments.shape[1] == 2 else 3

    # ----------------------------------------------------------------------------------
    def update_dt_c(self, dt_c: float) -> None:
        """Replace dt_c of eq 33 (s), e.g. when the solution time step is updated."""
        self.settings = dataclasses.replace(self.settings, dt_c=dt_c)

    def stable_dt(self) -> float:
        """Largest stable explicit step of the penalty springs, s (no safety factor).

        A contact is a spring k = 0.5 SLSFAC SFS SFM m_eff / dt_c^2 between the particle and
        the segment, m_eff = m1 m2 / (m1 + m2); leap-frog is stable for
        dt < 2 / omega = 2 sqrt(m_eff / k) = 2 dt_c / sqrt(0.5 SLSFAC SFS SFM), whatever the
        masses (about 8.94 dt_c with the defaults, so the contact rarely limits the step).
        This is per contact pair: a segment pressed by many particles carries the sum of
        their springs on its mass m2, which stays stable at dt = dt_c while the particles
        on it weigh less than 8 / (0.5 SLSFAC SFS SFM) = 80 times m2 (defaults).
        """
        s = self.settings
        return 2.0 * s.dt_c / math.sqrt(0.5 * s.slsfac * s.sfs * s.sfm)

    def stiffness(self, m_particle, segment) -> np.ndarray:
        """Penalty stiffness k of eq 33 in N/m for particle masses (kg) and segment ids."""
        m1 = np.asarray(m_particle, dtype=np.float64)
        m2 = self.topology.segment_mass[np.asarray(segment)]
        return self.settings.k_factor * m1 * m2 / (m1 + m2)

    # ----------------------------------------------------------------------------------
    def _nodes(self, x_nodes):
        xn = _as_points(x_nodes, "x_nodes", self.dim)
        if xn.shape[0] != self.topology.n_nodes:
            raise ValueError(
                f"x_nodes must have shape ({self.topology.n_nodes}, {self.dim}) for surface "
                f"'{self.topology.name}', got {xn.shape}"
            )
        return xn

    def _grid(self, xn):
        """Inflated boxes and the bucket grid of the segments at the current positions."""
        seg = self.topology.segments
        lo, hi = ck.segment_boxes(xn, seg, self.settings.search_radius)
        m = seg.shape[0]
        gmin = lo.min(axis=0)
        extent = hi.max(axis=0) - gmin
        cell = float(np.mean((hi - lo).max(axis=1)))
        cap = min(16 * m + 4096, _MAX_CELLS)
        while True:
            n = np.floor(extent / cell).astype(np.int64) + 1
            total = int(np.prod(n))
            if total <= cap:
                break
            cell *= (total / cap) ** (1.0 / self.dim) * 1.01
        origin = np.zeros(3)
        origin[: self.dim] = gmin
        ncell = np.ones(3, dtype=np.int64)
        ncell[: self.dim] = n
        start, items = ck.build_bucket_grid(lo, hi, origin, cell, ncell)
        return lo, hi, origin, cell, ncell, start, items

    def _particles(self, x_particles, fluid):
        xp = _as_points(x_particles, "x_particles", self.dim)
        return xp, _active_mask(fluid, xp.shape[0])

    def candidates(self, x_particles, x_nodes, fluid=None) -> tuple[np.ndarray, np.ndarray]:
        """Candidate segments of each particle from the bucket search.

        Args:
            x_particles: (N, dim) positions, m. x_nodes: (n, dim) surface nodes, m.
            fluid: None (all), (N,) bool mask or index array of the particles to consider.

        Returns:
            (offsets (N + 1,), cand): particle i's candidates, cand[offsets[i]:offsets[i+1]],
            are the segments whose bounding box inflated by ``settings.search_radius``
            contains it, in increasing id.
        """
        xn = self._nodes(x_nodes)
        xp, active = self._particles(x_particles, fluid)
        lo, hi, origin, cell, ncell, start, items = self._grid(xn)
        return ck.grid_candidates(xp, active, lo, hi, origin, cell, ncell, start, items)

    def project(self, x_particles, x_nodes, fluid=None, brute_force=False) -> Projection:
        """Nearest master segment, contact point, gap and normal of every particle.

        Args:
            x_particles: (N, dim) positions, m. x_nodes: (n, dim) surface nodes, m.
            fluid: None (all), (N,) bool mask or index array of the particles to consider.
            brute_force: test every particle against every segment (reference, O(N m)).

        Returns:
            A :class:`Projection`; particles with no segment within
            ``settings.contact_range`` (or not in ``fluid``) have segment -1.
        """
        xn = self._nodes(x_nodes)
        xp, active = self._particles(x_particles, fluid)
        p = self._project(xp, active, xn, brute_force)[0]
        none = p.segment < 0
        for a in (p.xi, p.gap, p.distance, p.normal):
            a[none] = np.nan
        return p

    def _project(self, xp, active, xn, brute_force):
        s = self.settings
        npart = xp.shape[0]
        lo, hi, origin, cell, ncell, start, items = self._grid(xn)
        seg = np.empty(npart, dtype=np.int64)
        kind = np.empty(npart, dtype=np.int8)
        xi = np.empty((npart, 2))
        gap = np.empty(npart)
        dist = np.empty(npart)
        normal = np.empty((npart, self.dim))
        threads = numba.get_num_threads()
        if npart < PARALLEL_MIN_PARTICLES:
            numba.set_num_threads(1)
        try:
            ck.nearest_segments(
                xp, active, xn, self.topology.segments, lo, hi, origin, cell, ncell, start,
                items, not brute_force, s.contact_range, s.search_radius,
                1e-10 * s.contact_range, s.ls_iterations, s.newton_tol, s.newton_max_iter,
                seg, kind, xi, gap, dist, normal,
            )  # fmt: skip
        finally:
            numba.set_num_threads(threads)
        return Projection(seg, kind, xi[:, : self.dim - 1], gap, dist, normal), xi

    def compute(
        self, x_particles, m_particles, x_nodes, fluid=None, brute_force=False
    ) -> ContactResult:
        """Contact forces on the particles and their reaction on the surface nodes.

        Args:
            x_particles: (N, dim) particle positions, m.
            m_particles: (N,) particle masses m1, kg (or a scalar for all), > 0.
            x_nodes: (n, dim) current positions of the surface nodes, m.
            fluid: None (all particles), an (N,) bool mask or an index array of the fluid
                particles (the slave nodes); the others get no force.
            brute_force: all-pairs search instead of the bucket grid (reference).

        Returns:
            A :class:`ContactResult` (forces in N).
        """
        xn = self._nodes(x_nodes)
        xp, active = self._particles(x_particles, fluid)
        npart = xp.shape[0]
        m1 = np.asarray(m_particles, dtype=np.float64)
        if m1.ndim == 0:
            m1 = np.full(npart, float(m1))
        if m1.shape != (npart,):
            raise ValueError(f"m_particles must have shape ({npart},), got {m1.shape}")
        ok = (m1 > 0.0) & (m1 < np.inf)
        if not np.all(ok | ~active):
            bad = int(np.flatnonzero(active & ~ok)[0])
            raise ValueError(f"m_particles must be > 0 kg, got {m1[bad]!r} at index {bad}")
        m1 = np.ascontiguousarray(m1)
        p, xi2 = self._project(xp, active, xn, brute_force)
        s = self.settings
        out = ck.assemble_contacts(
            m1, self.topology.segment_mass, self.topology.segments, self.topology.n_nodes,
            p.segment, p.kind, xi2, p.gap, p.normal,
            s.thickness, s.band_below, s.k_factor,
        )  # fmt: skip
        index, force, cseg, cxi, pen, cnormal, stiff, ckind, node_forces, energy = out
        return ContactResult(
            n_particles=npart,
            particle_index=index,
            force=force,
            node_forces=node_forces,
            segment=cseg,
            xi=cxi[:, : self.dim - 1],
            penetration=pen,
            normal=cnormal,
            stiffness=stiff,
            kind=ckind,
            potential_energy=float(energy),
        )


def check_initial_overlap(
    x_particles,
    x_nodes,
    topology: SurfaceTopology,
    thickness: float,
    *,
    fluid=None,
    depth: float | None = None,
    tolerance: float | None = None,
) -> None:
    """Refuse a start where the structure overlaps the initial fluid.

    A particle overlaps when it would be in contact at the start, i.e. its gap (signed
    distance along the outward normal, module docstring) is below
    ``thickness - tolerance``: inside the solid, or closer to its surface than the contact
    thickness (the penalty would kick it at the first step). Particles are looked for down
    to ``depth`` behind the surface; a lattice that overlaps a solid always has particles
    within a spacing of its surface, so deeper ones need not be searched.

    Args:
        x_particles: (N, dim) particle positions, m. x_nodes: (n, dim) surface nodes, m.
        topology: the solid's wetted surface. thickness: contact thickness, m, > 0.
        fluid: None (all), (N,) bool mask or index array of the fluid particles.
        depth: search depth behind the surface, m (default 4 * thickness).
        tolerance: allowed shortfall of the gap below the thickness, m
            (default 1e-3 * thickness; a lattice placed at half a spacing from the wall,
            with the default thickness, has gap == thickness and passes).

    Raises:
        ValueError: naming the number of overlapping particles and the worst one
            (index, position, penetration l = gap - thickness, segment).
    """
    if depth is None:
        depth = 4.0 * float(thickness)
    settings = ContactSettings(thickness=thickness, dt_c=1.0, band_below=depth)
    if tolerance is None:
        tolerance = 1e-3 * settings.thickness
    contact = PenaltyContact(topology, settings)
    xn = contact._nodes(x_nodes)
    xp, active = contact._particles(x_particles, fluid)
    p = contact._project(xp, active, xn, False)[0]
    hit = (
        (p.segment >= 0)
        & (p.kind != ck.KIND_EDGE_EXCLUDED)
        & (p.gap < settings.thickness - tolerance)
        & (p.gap > -settings.band_below)
    )
    count = int(hit.sum())
    if count:
        idx = np.flatnonzero(hit)
        worst = int(idx[np.argmin(p.gap[idx])])
        pos = ", ".join(f"{v:.6g}" for v in xp[worst])
        raise ValueError(
            f"the structure '{topology.name}' overlaps the initial fluid: {count} particle(s) "
            f"lie inside it or closer than the contact thickness {settings.thickness:g} m to "
            f"its surface; worst: particle {worst} at ({pos}) m, penetration "
            f"l = {p.gap[worst] - settings.thickness:.6g} m (signed distance "
            f"{p.gap[worst]:.6g} m to segment {int(p.segment[worst])}). Move the fluid or the "
            f"solid apart, or reduce the contact thickness."
        )
