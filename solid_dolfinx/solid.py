"""Explicit linear elastodynamics on DOLFINx: the elastic solid the coupler sees.

Model: small-strain isotropic linear elasticity (E, nu, rho), vector P1 on quadrilaterals (2D,
plane strain; every extensive quantity is per metre of out-of-plane depth: kg/m, N/m, J/m) or
hexahedra (3D). Stiffness: see :mod:`solid_dolfinx.elements` (default: incompatible modes,
``formulation="full"`` for the plain isoparametric element).

Time integration: central difference with lumped (row-sum) mass, laid out like the SPH
leap-frog: displacements at whole steps, velocities at half steps,

    a^n       = M^-1 (f_surface^n + M g - K u^n)
    v^(n+1/2) = v^(n-1/2) + (dt^(n-1/2) + dt^(n+1/2)) / 2 * a^n
    u^(n+1)   = u^n + dt^(n+1/2) v^(n+1/2)

The first step starts from v^0 with a half step (dt^(-1/2) = 0). With mass-proportional damping
(alpha, 1/s) the damping force uses the centred velocity (v^(n-1/2) + v^(n+1/2)) / 2, which keeps
the update explicit because M is diagonal. Clamped / roller dofs keep v = 0; driven dofs take
v^(n+1/2) = v_p(t^n + dt/2).

The internal force K u is one sparse mat-vec per step: K is assembled once into a
``dolfinx.la.MatrixCSR`` (owned rows complete after ``scatter_reverse``) from the element
matrices, and ``MatrixCSR.mult`` is called on the displacement vector, whose ghosts are
refreshed (``scatter_forward``) after every update. In parallel the matrix's column map has
more ghosts than the displacement space (owned rows gather columns of cells on other ranks that
touch the row's node through a vertex or an edge only), so the mat-vec reads a copy of u on
the column map, refreshed before each product. This was measured to be about 14 times
faster than assembling the action of the stiffness form with ``dolfinx.fem.assemble_vector``
(12 us vs 170 us on the 410-dof plate, 335 us vs 4.4 ms on 5.5k dofs) and 1.5-3 times faster
than an element-by-element numpy product; there is no linear solve. Each rank updates only its
owned dofs, so the result does not depend on the number of ranks (up to round-off in sums).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import dolfinx_solver  # noqa: F401  (orders MPI ahead of the DOLFINx bindings)

# isort: split

import dolfinx
import numpy as np
import ufl
from dolfinx import fem, la
from dolfinx import mesh as dmesh
from mpi4py import MPI

from . import elements as el
from .meshes import MeshError, TaggedMesh, check_cell_type

log = logging.getLogger("solid_dolfinx")


class WettedSurface(NamedTuple):
    """The wetted surface as the coupler sees it (a look-alike of coupling's SurfaceTopology;
    solid_dolfinx does not import coupling).

    Attributes:
        segments: (m, 2) or (m, 4) int64 surface-node indices. segment_mass: (m,) kg.
        n_nodes: number of surface nodes. name: label.
    """

    segments: np.ndarray
    segment_mass: np.ndarray
    n_nodes: int
    name: str


class SolidParameterError(ValueError):
    """A solid parameter is outside its allowed range."""


def validate_material(youngs_modulus: float, poisson_ratio: float, density: float) -> None:
    """Raise SolidParameterError naming the parameter, value and allowed range.

    Args:
        youngs_modulus: E, Pa, allowed (0, inf). poisson_ratio: nu, allowed (-1, 0.5).
        density: rho, kg/m^3, allowed (0, inf).
    """
    checks = (
        ("youngs_modulus", youngs_modulus, "Pa", lambda x: x > 0.0, "(0, inf)"),
        ("poisson_ratio", poisson_ratio, "-", lambda x: -1.0 < x < 0.5, "(-1, 0.5)"),
        ("density", density, "kg/m^3", lambda x: x > 0.0, "(0, inf)"),
    )
    for name, value, unit, ok, rng in checks:
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise SolidParameterError(
                f"{name} = {value!r} is not a number; allowed range {rng} {unit}"
            ) from None
        if not (math.isfinite(v) and ok(v)):
            raise SolidParameterError(
                f"{name} = {value!r} is outside the allowed range {rng} {unit}"
            )


def _as_tag_list(tags) -> list:
    if tags is None:
        return []
    if isinstance(tags, str | int | np.integer):
        return [tags]
    return list(tags)


def _check_wetted_on_boundary(domain: TaggedMesh, wet_values: Sequence[int]) -> None:
    """Raise MeshError if a wetted facet is shared by two cells (collective)."""
    msh = domain.mesh
    fdim = msh.topology.dim - 1
    msh.topology.create_connectivity(fdim, msh.topology.dim)
    f2c = msh.topology.connectivity(fdim, msh.topology.dim)
    n_own = msh.topology.index_map(fdim).size_local
    facets = np.concatenate([domain.facet_tags.find(v) for v in wet_values])
    facets = np.unique(facets[facets < n_own])
    counts = np.diff(f2c.offsets)[facets] if facets.size else np.zeros(0, dtype=np.int64)
    bad = int(msh.comm.allreduce(int(np.sum(counts != 1)), op=MPI.SUM))
    if bad:
        raise MeshError(
            f"{bad} wetted facet(s) of mesh {domain.source} are interior (shared by two "
            "cells); the wetted surface must lie on the boundary"
        )


class ElasticSolid:
    """A linear-elastic solid advanced by explicit central differences.

    Satisfies :class:`coupling.protocols.SolidSolver`. Every array returned by ``surface()``,
    ``surface_state()``, the probes and the energies is the same on every MPI rank.

    Args:
        domain: a :class:`~solid_dolfinx.meshes.TaggedMesh` (or ``(mesh, facet_tags)``).
        youngs_modulus: E, Pa (> 0). poisson_ratio: nu, in (-1, 0.5). density: rho, kg/m^3 (> 0).
        wetted: tag(s) (int or name) of the wetted surface: the master segments the coupler sees.
        clamped: tag(s) whose nodes are fixed in every component.
        rollers: {tag: axis or axes}: nodes whose displacement along those coordinate axes is
            fixed (symmetry planes / rollers normal to an axis).
        prescribed: {tag: v(t)} with v(t) -> (dim,) m/s: nodes driven at that velocity.
        gravity: body acceleration (dim,), m/s^2 (self weight), default zero.
        damping: mass-proportional damping coefficient alpha >= 0, 1/s (damping force
            -alpha M v); 0 (default) is off. Modal damping ratio is alpha / (2 omega).
        formulation: "incompatible" (default) or "full", see :mod:`solid_dolfinx.elements`.
        output: XDMF file for :meth:`write_fields` (rank 0's value is used), or None.
        name: label of the wetted surface.

    Raises:
        SolidParameterError: bad E, nu, rho, damping, gravity, formulation or rollers axis.
        MeshError: a tag that marks no facet, a mesh with the wrong cells, an interior wetted
            facet. All checks run before any assembly.
    """

    def __init__(
        self,
        domain: TaggedMesh | tuple,
        *,
        youngs_modulus: float,
        poisson_ratio: float,
        density: float,
        wetted: int | str | Sequence[int | str],
        clamped: int | str | Sequence[int | str] | None = None,
        rollers: Mapping[int | str, int | Sequence[int]] | None = None,
        prescribed: Mapping[int | str, Callable[[float], np.ndarray]] | None = None,
        gravity: Sequence[float] | None = None,
        damping: float = 0.0,
        formulation: str = "incompatible",
        output: str | Path | None = None,
        name: str = "solid",
    ):
        # ---------------------------------------------------------------- validation
        validate_material(youngs_modulus, poisson_ratio, density)
        if not isinstance(domain, TaggedMesh):
            if not isinstance(domain, tuple) or len(domain) not in (2, 3):
                raise MeshError("domain must be a TaggedMesh or a (mesh, facet_tags) tuple")
            domain = TaggedMesh(domain[0], domain[1], dict(domain[2]) if len(domain) > 2 else {})
        check_cell_type(domain.mesh, domain.source)
        dim = domain.mesh.topology.dim
        try:
            alpha = float(damping)
        except (TypeError, ValueError):
            alpha = float("nan")
        if not (math.isfinite(alpha) and alpha >= 0.0):
            raise SolidParameterError(
                f"damping = {damping!r} is outside the allowed range [0, inf) 1/s"
            )
        g = np.zeros(dim) if gravity is None else np.asarray(gravity, dtype=np.float64).ravel()
        if g.shape != (dim,) or not np.all(np.isfinite(g)):
            raise SolidParameterError(
                f"gravity = {gravity!r} must be a finite vector of length {dim} (m/s^2)"
            )
        if formulation not in el.FORMULATIONS:
            raise SolidParameterError(
                f"formulation = {formulation!r}; allowed: {', '.join(el.FORMULATIONS)}"
            )
        wet_tags = _as_tag_list(wetted)
        if not wet_tags:
            raise MeshError("wetted must name at least one boundary tag")
        wet_values = [domain.resolve(t, "wetted") for t in wet_tags]
        clamp_values = [domain.resolve(t, "clamped") for t in _as_tag_list(clamped)]
        roller_values = []
        for t, axes in (rollers or {}).items():
            ax = [axes] if isinstance(axes, int | np.integer) else list(axes)
            if not ax or any(not (0 <= int(a) < dim) for a in ax):
                raise SolidParameterError(
                    f"rollers[{t!r}] = {axes!r}: axes must lie in [0, {dim - 1}]"
                )
            roller_values.append((domain.resolve(t, "roller"), [int(a) for a in ax]))
        driven = []
        for t, fn in (prescribed or {}).items():
            if not callable(fn):
                raise SolidParameterError(f"prescribed[{t!r}] must be a callable v(t) -> ({dim},)")
            v0 = np.asarray(fn(0.0), dtype=np.float64)
            if v0.shape != (dim,) or not np.all(np.isfinite(v0)):
                raise SolidParameterError(
                    f"prescribed[{t!r}](0.0) returned {v0!r}; expected a finite ({dim},) m/s"
                )
            driven.append((domain.resolve(t, "prescribed"), fn))
        _check_wetted_on_boundary(domain, wet_values)

        self.domain = domain
        self.mesh = domain.mesh
        self.comm = self.mesh.comm
        self.dim = dim
        self.E = float(youngs_modulus)
        self.nu = float(poisson_ratio)
        self.rho = float(density)
        self.gravity = g
        self.damping = alpha
        self.formulation = formulation
        self.name = name
        self.wave_speed = el.dilatational_wave_speed(self.E, self.nu, self.rho)
        self._t = 0.0
        self._dt_prev = 0.0
        self.steps = 0
        self.notes: list[str] = []
        self._output = None
        self._xdmf = None
        self._append = False  # the next opening of the XDMF file appends (set_output)
        if output is not None:
            self.set_output(output)

        self._build_space()
        self._build_operators()
        self._build_constraints(clamp_values, roller_values, driven)
        self._build_surface(wet_values)
        self._build_stable_dt()
        self._probe_cache: dict = {}
        self._work_local = 0.0
        if alpha > 0.0:
            msg = (
                f"{name}: mass-proportional damping ON, alpha = {alpha:g} 1/s "
                f"(damping force -alpha M v; modal damping ratio alpha/(2 omega))"
            )
            self.notes.append(msg)
            if self.comm.rank == 0:
                log.warning(msg)

    # ------------------------------------------------------------------ construction
    def _build_space(self) -> None:
        msh, dim = self.mesh, self.dim
        tdim = msh.topology.dim
        self.V = fem.functionspace(msh, ("Lagrange", 1, (dim,)))
        imap = self.V.dofmap.index_map
        self.n_own = imap.size_local
        self.n_loc = imap.size_local + imap.num_ghosts
        self.n_cells = msh.topology.index_map(tdim).size_local
        cd = self.V.dofmap.list
        gd = msh.geometry.dofmaps[0]
        x = msh.geometry.x[:, :dim]
        self.X0 = np.zeros((self.n_loc, dim))
        self.X0[cd.ravel()] = x[gd.ravel()]
        self.node_key = np.zeros(self.n_loc, dtype=np.int64)
        self.node_key[cd.ravel()] = np.asarray(msh.geometry.input_global_indices)[gd.ravel()]
        self._cell_nodes = np.ascontiguousarray(cd[: self.n_cells])
        self._cell_coords = x[gd[: self.n_cells]]
        el.check_cells(self._cell_coords)
        nv = self._cell_nodes.shape[1]
        self._cell_dofs = (dim * self._cell_nodes[:, :, None] + np.arange(dim)).reshape(
            self.n_cells, nv * dim
        )
        self.u = fem.Function(self.V, name="displacement")
        self.v = fem.Function(self.V, name="velocity")
        self._fint = fem.Function(self.V)
        nd = self.n_own * dim
        # numpy views of the owned parts (the arrays live as long as the Functions)
        self._ua = self.u.x.array
        self._va = self.v.x.array
        self._fa = self._fint.x.array
        self._u_own, self._v_own, self._f_own = self._ua[:nd], self._va[:nd], self._fa[:nd]
        self.W0 = fem.functionspace(msh, ("DG", 0))
        self.von_mises = fem.Function(self.W0, name="von_mises")
        #: the held surface forces (contact reaction or pressure), N (N/m in 2D), for output
        self.surface_force = fem.Function(self.V, name="surface_force")

    def _build_operators(self, chunk: int = 8192) -> None:
        dim = self.dim
        C = el.elasticity_matrix(self.E, self.nu, dim)
        self._C = C
        # stiffness: CSR with the P1 sparsity, filled from the element matrices
        ut, vt = ufl.TrialFunction(self.V), ufl.TestFunction(self.V)
        K = fem.create_matrix(
            fem.form(ufl.inner(ut, vt) * ufl.dx), block_mode=la.BlockMode.expanded
        )
        nrows = len(K.indptr) - 1
        ncols = max(self.n_loc * dim, int(K.indices.max(initial=0)) + 1)  # key multiplier
        rows = np.repeat(np.arange(nrows, dtype=np.int64), np.diff(K.indptr))
        keys = rows * ncols + K.indices.astype(np.int64)
        order = np.argsort(keys, kind="stable")
        skeys = keys[order]
        data = np.zeros(len(K.data))
        mass = np.zeros(self.n_loc)
        self._omega_e = np.zeros(self.n_cells)  # highest free-element frequency, rad/s
        for c0 in range(0, self.n_cells, chunk):  # bounded memory on large meshes
            sl = slice(c0, min(c0 + chunk, self.n_cells))
            xc = self._cell_coords[sl]
            Ke = el.element_stiffness(xc, C, self.formulation)
            me = el.element_lumped_mass(xc, self.rho)
            self._omega_e[sl] = el.max_element_frequency(Ke, me, dim)
            ed = self._cell_dofs[sl].astype(np.int64)
            ekeys = (ed[:, :, None] * ncols + ed[:, None, :]).ravel()
            pos = order[np.searchsorted(skeys, ekeys)]
            if not np.array_equal(keys[pos], ekeys):  # pragma: no cover - sparsity mismatch
                raise RuntimeError("element dofs missing from the CSR sparsity pattern")
            data += np.bincount(pos, weights=Ke.ravel(), minlength=len(data))
            mass += np.bincount(
                self._cell_nodes[sl].ravel(), weights=me.ravel(), minlength=self.n_loc
            )
        K.data[:] = data
        K.scatter_reverse()
        # The column map of K is wider than V's index map in parallel: scatter_reverse brings
        # the rows of owned dofs assembled on other ranks, whose columns include dofs this rank
        # does not hold (cells that touch an owned node through a vertex or an edge only, not
        # ghosted in shared_facet mode). V's ghosts come first in the column map, in V's order,
        # the extra ones after them; MatrixCSR.mult indexes x by column, so it needs a vector
        # on the column map (on V's vector it would read past the end of the array).
        cmap = K.index_map(1)
        vghosts = self.V.dofmap.index_map.ghosts
        vghosts = (dim * np.asarray(vghosts, dtype=np.int64)[:, None] + np.arange(dim)).ravel()
        if cmap.size_local != self.n_own * dim or not np.array_equal(
            np.asarray(cmap.ghosts[: vghosts.size], dtype=np.int64), vghosts
        ):  # pragma: no cover - DOLFINx keeps the row-space ghosts first
            raise RuntimeError("the stiffness column map does not extend the dof index map")
        if cmap.num_ghosts == vghosts.size:
            self._ucol = None  # serial, or no extra columns: multiply u.x directly
        else:
            self._ucol = la.vector(cmap, 1)
        # lumped mass: cell contributions summed, ghost parts sent to owners, ghosts refreshed
        mv = la.vector(self.V.dofmap.index_map, 1)
        mv.array[:] = mass
        mv.scatter_reverse(la.InsertMode.add)
        mv.scatter_forward()
        self.nodal_mass = mv.array.copy()  # (n_loc,) kg (kg/m in 2D)
        self._mdof = np.repeat(self.nodal_mass[: self.n_own], dim)
        self.K = K
        self._g_own = np.tile(self.gravity, self.n_own) * self._mdof
        self._f_surf = np.zeros(self.n_own * dim)
        # centre strain operator for stresses (incompatible modes vanish at the centre)
        Xc = np.full((1, dim), 0.5)
        _, dNc = el.shape_functions(Xc, dim)
        J0 = np.einsum("cai,qaj->cqij", self._cell_coords, dNc)[:, 0]
        dNdx = np.einsum("aj,cji->cai", dNc[0], np.linalg.inv(J0))
        self._Bc = el.strain_operator(dNdx)  # (c, s, nv*dim)
        self._dg0_dofs = self.W0.dofmap.list[: self.n_cells, 0]

    def _nodes_of(self, value: int) -> np.ndarray:
        fdim = self.dim - 1
        facets = self.domain.facet_tags.find(value)
        return fem.locate_dofs_topological(self.V, fdim, facets)  # block (node) indices

    def _build_constraints(self, clamp_values, roller_values, driven) -> None:
        dim = self.dim
        fixed = np.zeros(self.n_own * dim, dtype=bool)
        self._tag_nodes: dict[int, np.ndarray] = {}
        for val in clamp_values:
            nodes = self._nodes_of(val)
            nodes = nodes[nodes < self.n_own]
            self._tag_nodes[val] = nodes
            for k in range(dim):
                fixed[dim * nodes + k] = True
        for val, axes in roller_values:
            nodes = self._nodes_of(val)
            nodes = nodes[nodes < self.n_own]
            self._tag_nodes[val] = nodes
            for k in axes:
                fixed[dim * nodes + k] = True
        self._driven = []
        drive_mask = np.zeros(self.n_own * dim, dtype=bool)
        for val, fn in driven:
            nodes = self._nodes_of(val)
            nodes = nodes[nodes < self.n_own]
            self._tag_nodes[val] = nodes
            dofs = (dim * nodes[:, None] + np.arange(dim)).ravel()
            dofs = dofs[~fixed[dofs]]  # clamping wins over driving
            self._driven.append((dofs, dofs % dim, fn))
            drive_mask[dofs] = True
        self._fixed = np.flatnonzero(fixed)
        self._constrained = fixed | drive_mask

    def _build_surface(self, wet_values) -> None:
        msh, dim, comm = self.mesh, self.dim, self.comm
        fdim = dim - 1
        msh.topology.create_connectivity(fdim, dim)
        f2c = msh.topology.connectivity(fdim, dim)
        n_f_own = msh.topology.index_map(fdim).size_local
        facets = np.unique(
            np.concatenate([self.domain.facet_tags.find(v) for v in wet_values])
        ).astype(np.int32)
        facets = facets[facets < n_f_own]
        gx = msh.geometry.x[:, :dim]
        gd = msh.geometry.dofmaps[0]
        inp = np.asarray(msh.geometry.input_global_indices, dtype=np.int64)
        if facets.size:
            geo = dmesh.entities_to_geometry(msh, fdim, facets)
            cells = f2c.array[f2c.offsets[facets]].astype(np.int64)
            centroid = gx[gd[cells]].mean(axis=1)
            if dim == 2:
                cyc = geo[:, [0, 1]]
                xa, xb = gx[cyc[:, 0]], gx[cyc[:, 1]]
                t = xb - xa
                n = np.stack([t[:, 1], -t[:, 0]], axis=1)
                mid = 0.5 * (xa + xb)
                flip = np.einsum("ij,ij->i", n, mid - centroid) < 0
                cyc[flip] = cyc[flip][:, ::-1]
            else:
                cyc = geo[:, [0, 1, 3, 2]]
                x0, x1, x3 = gx[cyc[:, 0]], gx[cyc[:, 1]], gx[cyc[:, 3]]
                n = np.cross(x1 - x0, x3 - x0)
                mid = gx[cyc].mean(axis=1)
                flip = np.einsum("ij,ij->i", n, mid - centroid) < 0
                cyc[flip] = cyc[flip][:, [0, 3, 2, 1]]
            keys = inp[cyc]
        else:
            keys = np.zeros((0, 2 if dim == 2 else 4), dtype=np.int64)
        all_keys = np.concatenate(comm.allgather(keys), axis=0)
        if all_keys.shape[0] == 0:
            raise MeshError(f"the wetted tags {wet_values} mark no boundary facet")
        srt = np.sort(all_keys, axis=1)
        order = np.lexsort(srt.T[::-1])
        all_keys = all_keys[order]
        surf_keys = np.unique(all_keys)
        self._segments = np.searchsorted(surf_keys, all_keys).astype(np.int64)
        self.n_surface = surf_keys.size
        own_keys = self.node_key[: self.n_own]
        loc = np.flatnonzero(np.isin(own_keys, surf_keys))
        self._surf_nodes = loc  # local owned node indices
        self._surf_pos = np.searchsorted(surf_keys, own_keys[loc])
        counts = np.array(comm.allgather(loc.size), dtype=np.int64)
        self._surf_counts = counts
        self._surf_perm = np.concatenate(comm.allgather(self._surf_pos))
        if self._surf_perm.size != self.n_surface:  # pragma: no cover - ownership bug
            raise RuntimeError("surface nodes are not owned exactly once")
        mass = self._gather(self.nodal_mass[loc][:, None])[:, 0]
        nseg = np.bincount(self._segments.ravel(), minlength=self.n_surface)
        self.surface_node_mass = mass
        seg_mass = np.sum(mass[self._segments] / nseg[self._segments], axis=1)
        self._topology = WettedSurface(self._segments, seg_mass, int(self.n_surface), self.name)
        self.surface_reference = self._gather(self.X0[loc])

    def _build_stable_dt(self) -> None:
        lg = el.characteristic_length(self._cell_coords)
        we = self._omega_e
        with np.errstate(divide="ignore"):
            leig = np.where(we > 0, 2.0 * self.wave_speed / we, np.inf)
        L = np.minimum(lg, leig)
        lmin = float(np.min(L)) if L.size else math.inf
        self.characteristic_length = self.comm.allreduce(lmin, op=MPI.MIN)
        self._stable_dt = self.characteristic_length / self.wave_speed

    # ------------------------------------------------------------------ helpers
    def _gather(self, local: np.ndarray) -> np.ndarray:
        """Global (n_surface, k) array from each rank's owned surface-node rows."""
        k = local.shape[1]
        send = np.ascontiguousarray(local, dtype=np.float64).ravel()
        recv = np.empty(int(self._surf_counts.sum()) * k)
        self.comm.Allgatherv(send, [recv, self._surf_counts * k])
        out = np.empty((self.n_surface, k))
        out[self._surf_perm] = recv.reshape(-1, k)
        return out

    def _internal_force(self) -> np.ndarray:
        """K u on the owned dofs, (n_own * dim,) N (a view, overwritten by the next call)."""
        self._fa[:] = 0.0
        x = self._ucol
        if x is None:
            x = self.u.x
        else:  # the column-map copy of u: owned values, then every ghost column refreshed
            x.array[: self._u_own.size] = self._u_own
            x.scatter_forward()
        self.K.mult(x, self._fint.x)
        return self._f_own

    def _sum(self, x: float) -> float:
        return float(self.comm.allreduce(float(x), op=MPI.SUM))

    # ------------------------------------------------------------------ protocol
    @property
    def time(self) -> float:
        """Current time t^n, s."""
        return self._t

    def surface(self) -> WettedSurface:
        """The wetted segments (same on every rank).

        Segments are 2-node lines (2D) or 4-node quads (3D), oriented as in
        :mod:`coupling.protocols` (outward normal). Surface nodes are numbered by their input
        (file / generator) index, so the numbering does not depend on the number of ranks.
        ``segment_mass[k] = sum over nodes a of segment k of m_a / n_a``, with m_a the lumped
        nodal mass and n_a the number of wetted segments sharing node a: the masses of the
        surface nodes shared out among their segments (the sum over segments equals the mass
        of the surface nodes). Units kg (kg/m in 2D).
        """
        return self._topology

    def surface_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Current coordinates x^n (n, dim), m, and velocities v^(n-1/2) (n, dim), m/s.

        Velocities are the leap-frog half-step velocities of the last advance (the initial
        velocity before the first advance).
        """
        nodes = self._surf_nodes
        u = self._ua.reshape(-1, self.dim)[nodes]
        v = self._va.reshape(-1, self.dim)[nodes]
        out = self._gather(np.hstack([self.X0[nodes] + u, v]))
        return out[:, : self.dim].copy(), out[:, self.dim :].copy()

    def apply_surface_forces(self, forces: np.ndarray) -> None:
        """Hold nodal forces (n_surface, dim), N (N/m in 2D), until the next call.

        ``forces`` must be the same on every rank; each rank adds the rows of the surface
        nodes it owns, so a node shared by several ranks is counted once.
        """
        f = np.asarray(forces, dtype=np.float64)
        if f.shape != (self.n_surface, self.dim):
            raise ValueError(
                f"forces must have shape ({self.n_surface}, {self.dim}), got {f.shape}"
            )
        if not np.all(np.isfinite(f)):
            raise ValueError("forces contain NaN or inf")
        self._f_surf[:] = 0.0
        fs = self._f_surf.reshape(-1, self.dim)
        fs[self._surf_nodes] = f[self._surf_pos]

    def advance(self, dt: float) -> None:
        """One central-difference step of dt seconds under the held forces (see module doc)."""
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt = {dt!r} must be a finite positive time step (s)")
        fext = self._f_surf + self._g_own
        a = (fext - self._internal_force()) / self._mdof
        h = 0.5 * (self._dt_prev + dt)
        v = self._v_own
        if self.damping > 0.0:
            c = 0.5 * self.damping * h
            vn = ((1.0 - c) * v + h * a) / (1.0 + c)
        else:
            vn = v + h * a
        vn[self._fixed] = 0.0
        tm = self._t + 0.5 * dt
        for dofs, comp, fn in self._driven:
            vn[dofs] = np.asarray(fn(tm), dtype=np.float64)[comp]
        du = dt * vn
        self._work_local += float(np.einsum("i,i->", fext, du))
        v[:] = vn
        self._u_own += du
        self.u.x.scatter_forward()
        self.v.x.scatter_forward()
        self._t += dt
        self._dt_prev = dt
        self.steps += 1

    def stable_dt(self) -> float:
        """min over cells of L_e / c_d, s (no safety factor).

        L_e is the smaller of the geometric length (area / longest diagonal in 2D; volume /
        sqrt(sum of the squared largest face areas of the three face pairs) in 3D, i.e.
        1/sqrt(sum 1/h_i^2) for a rectangle or box) and 2 c_d / omega_e, omega_e the highest
        frequency of the free element with its lumped mass. The second bounds the global
        highest frequency, so beta <= 1 is stable; for undistorted cells the first is the
        smaller (measured for nu in [0, 0.49]).
        """
        return self._stable_dt

    # ------------------------------------------------------------------ extras
    def set_state(self, displacement=None, velocity=None) -> None:
        """Set the initial displacement u^0 (m) and/or velocity v^0 (m/s) (collective).

        Args:
            displacement, velocity: a (dim,) constant vector, or a callable in DOLFINx
                ``interpolate`` style, ``f(x) -> (dim, k)`` for points ``x`` of shape (3, k).
                Constrained dofs are then reset (fixed to 0 velocity; clamped displacement is
                whatever you set, normally 0).
        """
        for fn, value in ((self.u, displacement), (self.v, velocity)):
            if value is None:
                continue
            if callable(value):
                fn.interpolate(value)
            else:
                c = np.asarray(value, dtype=np.float64).ravel()
                if c.shape != (self.dim,):
                    raise ValueError(
                        f"expected a ({self.dim},) vector or a callable, got {c.shape}"
                    )
                fn.x.array.reshape(-1, self.dim)[:] = c
            fn.x.scatter_forward()
        self._v_own[self._fixed] = 0.0
        self.v.x.scatter_forward()

    def checkpoint_state(self) -> dict[str, np.ndarray | float | int]:
        """The central-difference state for a restart, the same on every rank (collective).

        Node arrays are in the order of the nodes' input (mesh file / generator) indices,
        so they do not depend on the partition or the number of ranks.

        Returns:
            ``node_key`` (n,) int64 the nodes' input indices, sorted; ``u`` (n, dim) the
            displacement u^n, m; ``v`` (n, dim) the half-step velocity v^(n-1/2), m/s;
            ``f_surf`` (n, dim) the held surface forces, N (N/m in 2D); ``time`` t^n, s;
            ``dt_prev`` dt^(n-1/2), s (0 before the first step); ``steps``; ``work_ranks``
            (ranks,) each rank's share of the external work, J.
        """
        dim = self.dim
        own = self.node_key[: self.n_own]
        local = np.hstack([a.reshape(-1, dim) for a in (self._u_own, self._v_own, self._f_surf)])
        keys = np.concatenate(self.comm.allgather(own))
        data = np.concatenate(self.comm.allgather(local), axis=0)
        order = np.argsort(keys, kind="stable")
        data = data[order]
        return {
            "node_key": keys[order].astype(np.int64),
            "u": data[:, :dim].copy(),
            "v": data[:, dim : 2 * dim].copy(),
            "f_surf": data[:, 2 * dim :].copy(),
            "time": float(self._t),
            "dt_prev": float(self._dt_prev),
            "steps": int(self.steps),
            "work_ranks": np.array(self.comm.allgather(float(self._work_local))),
        }

    def restore_state(self, d: dict) -> None:
        """Take back a :meth:`checkpoint_state`, on any number of ranks (collective).

        The external work goes back rank by rank when the number of ranks is the same,
        else all of it to rank 0 (its sum is what is reported).

        Raises:
            ValueError: an entry missing, or nodes that differ from this mesh's (another
                mesh: the scene was built with other parameters).
        """
        need = ("node_key", "u", "v", "f_surf", "time", "dt_prev", "steps", "work_ranks")
        missing = [k for k in need if k not in d]
        if missing:
            raise ValueError(f"the elastic solid's checkpoint state lacks {', '.join(missing)}")
        dim = self.dim
        keys = np.asarray(d["node_key"], dtype=np.int64)
        n_global = int(self.V.dofmap.index_map.size_global)
        arrays = {k: np.asarray(d[k], dtype=np.float64) for k in ("u", "v", "f_surf")}
        if keys.shape != (n_global,) or any(a.shape != (n_global, dim) for a in arrays.values()):
            raise ValueError(
                f"the elastic solid's checkpoint holds {keys.size} nodes of dim "
                f"{arrays['u'].shape[1:]}, this mesh {n_global} nodes of dim {dim} (another "
                "mesh: the scene was built with other parameters)"
            )
        own = self.node_key[: self.n_own]
        pos = np.minimum(np.searchsorted(keys, own), n_global - 1)
        if not np.array_equal(keys[pos], own):
            raise ValueError("the elastic solid's checkpoint nodes do not match this mesh's")
        self._u_own[:] = arrays["u"][pos].ravel()
        self._v_own[:] = arrays["v"][pos].ravel()
        self._f_surf[:] = arrays["f_surf"][pos].ravel()
        self.u.x.scatter_forward()
        self.v.x.scatter_forward()
        self._t = float(d["time"])
        self._dt_prev = float(d["dt_prev"])
        self.steps = int(d["steps"])
        work = np.asarray(d["work_ranks"], dtype=np.float64).ravel()
        if work.size == self.comm.size:
            self._work_local = float(work[self.comm.rank])
        else:
            self._work_local = float(work.sum()) if self.comm.rank == 0 else 0.0

    def set_output(self, path: str | Path, append: bool = False) -> None:
        """Set the XDMF file written by :meth:`write_fields` (rank 0's path; collective).

        ``append``: add the next frames to an existing file of this mesh (a restarted run)
        instead of starting it afresh; a missing file is started afresh.
        """
        p = Path(self.comm.bcast(str(path), root=0))
        if p.suffix.lower() != ".xdmf":
            p = p.with_suffix(".xdmf")
        if self.comm.rank == 0:
            p.parent.mkdir(parents=True, exist_ok=True)
        self.comm.Barrier()
        self.close()
        self._output = p
        found = p.exists() and p.with_suffix(".h5").exists()
        self._append = bool(self.comm.bcast(bool(append) and found, root=0))

    @property
    def output(self) -> Path | None:
        return self._output

    def compute_von_mises(self) -> np.ndarray:
        """Cell-centre von Mises stress (owned cells), Pa; also stored in ``self.von_mises``.

        Plane strain in 2D: sigma_zz = nu (sigma_xx + sigma_yy).
        """
        ue = self._ua[self._cell_dofs]
        eps = np.einsum("csj,cj->cs", self._Bc, ue)
        sig = eps @ self._C.T
        if self.dim == 2:
            sxx, syy, sxy = sig[:, 0], sig[:, 1], sig[:, 2]
            szz = self.nu * (sxx + syy)
            vm = np.sqrt(
                0.5 * ((sxx - syy) ** 2 + (syy - szz) ** 2 + (szz - sxx) ** 2) + 3.0 * sxy**2
            )
        else:
            sxx, syy, szz, syz, sxz, sxy = sig.T
            vm = np.sqrt(
                0.5 * ((sxx - syy) ** 2 + (syy - szz) ** 2 + (szz - sxx) ** 2)
                + 3.0 * (syz**2 + sxz**2 + sxy**2)
            )
        self.von_mises.x.array[self._dg0_dofs] = vm
        self.von_mises.x.scatter_forward()
        return vm

    def surface_von_mises(self) -> np.ndarray:
        """Von Mises stress at the wetted surface nodes, (n_surface,) Pa, the same on every rank.

        Each node gets the mean of its cells' centre values (owned cells of its rank: a node on
        a partition boundary sees only its rank's cells), for pictures of the stress on the
        surface (:mod:`fsi.snapshots`); the field output has the cell values.
        """
        vm = self.compute_von_mises()
        total = np.zeros(self.n_loc)
        count = np.zeros(self.n_loc)
        np.add.at(total, self._cell_nodes.ravel(), np.repeat(vm, self._cell_nodes.shape[1]))
        np.add.at(count, self._cell_nodes.ravel(), 1.0)
        nodal = total / np.maximum(count, 1.0)
        return self._gather(nodal[self._surf_nodes][:, None])[:, 0]

    def write_fields(self, t: float | None = None) -> Path | None:
        """Append displacement, velocity (half step), von Mises stress and the held nodal
        surface forces (the fluid's contact forces in a coupled run) at time t.

        Writes the XDMF (+ .h5) file set at construction or by :meth:`set_output`; readable
        by ParaView. Collective. Returns the file path (None if no output is set).
        """
        if self._output is None:
            return None
        from dolfinx.io import XDMFFile

        t = self._t if t is None else float(t)
        if self._xdmf is None:
            if self._append:  # the file has the mesh and earlier frames
                self._xdmf = XDMFFile(self.comm, str(self._output), "a")
            else:
                self._xdmf = XDMFFile(self.comm, str(self._output), "w")
                self._xdmf.write_mesh(self.mesh)
            self._append = True  # reopened after close(): keep what is there
        self.compute_von_mises()
        self._xdmf.write_function(self.u, t)
        self._xdmf.write_function(self.v, t)
        self._xdmf.write_function(self.von_mises, t)
        n = self._f_surf.size  # owned dofs come first in the local array
        self.surface_force.x.array[:n] = self._f_surf
        self.surface_force.x.scatter_forward()
        self._xdmf.write_function(self.surface_force, t)
        return self._output

    def close(self) -> None:
        """Close the XDMF file (collective)."""
        if self._xdmf is not None:
            self._xdmf.close()
            self._xdmf = None

    def probe(self, points: np.ndarray) -> np.ndarray:
        """Displacements at points, (k, dim) m, the same on every rank (collective).

        The first call for a point finds its cell and reference coordinates (Newton on the
        multilinear map) on one rank; later calls are a dot product and a broadcast.

        Args:
            points: (k, dim) or (dim,) coordinates in the reference configuration, m.

        Raises:
            ValueError: a point lies outside the mesh.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if pts.shape[1] != self.dim:
            raise ValueError(f"points must have {self.dim} coordinates, got shape {pts.shape}")
        out = np.empty((pts.shape[0], self.dim))
        u = self._ua.reshape(-1, self.dim)
        for i, p in enumerate(pts):
            key = tuple(p)
            hit = self._probe_cache.get(key)
            if hit is None:
                hit = self._locate(p)
                self._probe_cache[key] = hit
            owner, nodes, w = hit
            val = w @ u[nodes] if nodes is not None else np.zeros(self.dim)
            out[i] = self.comm.bcast(val, root=owner) if self.comm.size > 1 else val
        return out

    def _locate(self, p: np.ndarray):
        if not hasattr(self, "_bb"):
            self._bb = dolfinx.geometry.bb_tree(self.mesh, self.dim)
        p3 = np.zeros((1, 3))
        p3[0, : self.dim] = p
        coll = dolfinx.geometry.compute_collisions_points(self._bb, p3)
        cells = dolfinx.geometry.compute_colliding_cells(self.mesh, coll, p3).links(0)
        found = self.comm.allgather(len(cells) > 0)
        if not any(found):
            raise ValueError(f"point {p.tolist()} lies outside the solid mesh")
        owner = found.index(True)
        if self.comm.rank != owner:
            return owner, None, None
        cell = int(cells[0])
        gd = self.mesh.geometry.dofmaps[0]
        xc = self.mesh.geometry.x[gd[cell], : self.dim]
        X = np.full((1, self.dim), 0.5)
        for _ in range(50):  # Newton on x(X) = p
            N, dN = el.shape_functions(X, self.dim)
            r = N[0] @ xc - p
            J = xc.T @ dN[0]
            dX = np.linalg.solve(J, r)
            X = X - dX
            if np.max(np.abs(dX)) < 1e-14:
                break
        N, _ = el.shape_functions(X, self.dim)
        return owner, self.V.dofmap.list[cell].copy(), N[0]

    def displacement_at(self, point: Sequence[float]) -> np.ndarray:
        """Displacement (dim,) in m at a reference point (same on every rank)."""
        return self.probe(np.asarray(point, dtype=np.float64).reshape(1, -1))[0]

    def deflection_at(self, point: Sequence[float]) -> float:
        """Vertical displacement (last component: y in 2D, z in 3D) at a point, m."""
        return float(self.displacement_at(point)[-1])

    def whole_step_velocity(self) -> np.ndarray:
        """Owned-dof velocity estimate at t^n, (n_own * dim,) m/s.

        v^n = v^(n-1/2) + (dt^(n-1/2) / 2) a^n with a^n from the held forces (damped form when
        damping is on); driven dofs take v_p(t^n), fixed dofs 0.
        """
        fext = self._f_surf + self._g_own
        a = (fext - self._internal_force()) / self._mdof
        h = 0.5 * self._dt_prev
        v = self._v_own
        vn = (v + h * a) / (1.0 + 0.5 * self.damping * h)
        vn[self._fixed] = 0.0
        for dofs, comp, fn in self._driven:
            vn[dofs] = np.asarray(fn(self._t), dtype=np.float64)[comp]
        return vn

    def kinetic_energy(self) -> float:
        """1/2 v^n . M v^n at t^n with the whole-step velocity, J (J/m in 2D)."""
        v = self.whole_step_velocity()
        return self._sum(0.5 * np.einsum("i,i,i->", self._mdof, v, v))

    def strain_energy(self) -> float:
        """1/2 u^n . K u^n, J (J/m in 2D)."""
        return self._sum(0.5 * np.einsum("i,i->", self._u_own, self._internal_force()))

    def external_work(self) -> float:
        """Work of the held surface forces and gravity, sum of f^n . (u^(n+1) - u^n), J."""
        return self._sum(self._work_local)

    def energies(self) -> dict[str, float]:
        """kinetic, strain, external_work and total = kinetic + strain - external_work, J."""
        k, s, w = self.kinetic_energy(), self.strain_energy(), self.external_work()
        return {"kinetic": k, "strain": s, "external_work": w, "total": k + s - w}

    def total_mass(self) -> float:
        """Sum of the lumped nodal masses, kg (kg/m in 2D)."""
        return self._sum(np.sum(self.nodal_mass[: self.n_own]))

    def reaction(self, tag: int | str | None = None) -> np.ndarray:
        """Force (dim,) in N that the constraints exert on the solid (same on every rank).

        Sum over the constrained dofs (all, or those of one tag) of K u - f_surface - M g:
        exact for clamped and roller dofs, which do not accelerate.
        """
        r = (self._internal_force() - self._f_surf - self._g_own).reshape(-1, self.dim)
        mask = self._constrained.reshape(-1, self.dim).copy()
        if tag is not None:
            val = self.domain.resolve(tag, "reaction")
            sel = np.zeros(self.n_own, dtype=bool)
            sel[self._tag_nodes.get(val, np.zeros(0, dtype=np.int64))] = True
            mask &= sel[:, None]
        local = np.sum(np.where(mask, r, 0.0), axis=0)
        return np.asarray(self.comm.allreduce(local, op=MPI.SUM))

    def summary(self) -> dict:
        """JSON-friendly facts about the solid and its current state (collective)."""
        e = self.energies()
        return {
            "kind": "ElasticSolid",
            "dim": self.dim,
            "cells": int(self._sum(self.n_cells)),
            "nodes": int(self.V.dofmap.index_map.size_global),
            "youngs_modulus_Pa": self.E,
            "poisson_ratio": self.nu,
            "density_kg_m3": self.rho,
            "formulation": self.formulation,
            "damping_1_s": self.damping,
            "gravity_m_s2": self.gravity.tolist(),
            "wave_speed_m_s": self.wave_speed,
            "characteristic_length_m": self.characteristic_length,
            "stable_dt_s": self._stable_dt,
            "steps": self.steps,
            "time_s": self._t,
            "total_mass_kg": self.total_mass(),
            "surface_nodes": int(self.n_surface),
            "surface_segments": int(self._segments.shape[0]),
            "reaction_N": self.reaction().tolist(),
            "energy_J": e,
            "per_unit_depth": self.dim == 2,
        }

    def describe(self) -> str:
        """One line: mesh size, material, formulation, damping, stable dt."""
        ncell = self._sum(self.n_cells)
        return (
            f"ElasticSolid {self.dim}D: {int(ncell)} cells, E={self.E:g} Pa, nu={self.nu:g}, "
            f"rho={self.rho:g} kg/m^3, formulation={self.formulation}, "
            f"damping={'off' if self.damping == 0 else f'{self.damping:g} 1/s'}, "
            f"c_d={self.wave_speed:.1f} m/s, stable_dt={self._stable_dt:.3e} s"
        )
