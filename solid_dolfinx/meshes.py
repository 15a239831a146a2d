"""Meshes with tagged boundaries: built-in rectangles/boxes and mesh files.

A :class:`TaggedMesh` is a DOLFINx mesh (quadrilaterals in 2D, hexahedra in 3D, geometric
dimension equal to the topological one), its facet tags and a name -> tag map. The solid names
its clamped, wetted and driven parts by tag (an int) or by name (a str looked up in ``names``).

Sources:

* :func:`box_mesh` / :func:`plate_mesh`: DOLFINx ``create_rectangle`` / ``create_box``, every
  side tagged (``xmin`` = 1, ``xmax`` = 2, ``ymin`` = 3, ``ymax`` = 4, ``zmin`` = 5, ``zmax`` = 6).
* :func:`column_mesh`: the paper's vertical columns (square, diamond, hollow cylinder) as
  hexahedra from node/cell arrays (``dolfinx.mesh.create_mesh``), tagged ``bottom`` = 1,
  ``top`` = 2, ``outer`` = 3, ``inner`` = 4 (:data:`COLUMN_TAGS`).
* :func:`read_mesh`: ``.msh`` (Gmsh, through ``dolfinx.io.gmsh``; physical groups become tags and
  their names), ``.xdmf`` (``dolfinx.io.XDMFFile``: a mesh and a facet meshtags grid, in the
  same file or in ``facet_path``), anything else meshio reads (read on rank 0; the first integer
  cell-data array of the line (2D) or quad (3D) cell blocks gives the facet tags).

Every check (file exists, linear quads/hexahedra only, tags present) raises ``MeshError`` with
the file name and what was found, before the solid does any work.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import dolfinx_solver  # noqa: F401  (orders MPI ahead of the DOLFINx bindings)

# isort: split

import dolfinx
import numpy as np
from dolfinx import mesh as dmesh
from mpi4py import MPI

SIDE_NAMES = ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")


class MeshError(ValueError):
    """A mesh file or tag is missing or unsuitable."""


@dataclass
class TaggedMesh:
    """A mesh with facet tags.

    Attributes:
        mesh: dolfinx.mesh.Mesh, quadrilateral (2D) or hexahedral (3D), gdim == tdim.
        facet_tags: dolfinx.mesh.MeshTags on facets (dimension tdim - 1).
        names: name -> tag value (e.g. {"xmin": 1, ...} or the Gmsh physical names).
        source: where it came from (file name or "box"), for messages.
    """

    mesh: object
    facet_tags: object
    names: dict[str, int] = field(default_factory=dict)
    source: str = "box"

    @property
    def dim(self) -> int:
        return self.mesh.topology.dim

    @property
    def comm(self):
        return self.mesh.comm

    def tag_values(self) -> list[int]:
        """Facet tag values present on any rank (sorted; collective)."""
        local = np.unique(self.facet_tags.values).astype(np.int64)
        allv = self.comm.allgather(local)
        return sorted(int(v) for v in np.unique(np.concatenate(allv)))

    def resolve(self, tag: int | str, role: str) -> int:
        """The tag value for ``tag`` (int or name); raises MeshError if absent (collective).

        Args:
            tag: a facet tag value or a name in ``names``.
            role: what the tag is for ("clamped", "wetted", ...), for the message.
        """
        present = self.tag_values()
        avail = ", ".join(
            f"{v}" + (f" ({n})" if n else "") for v, n in ((v, self._name_of(v)) for v in present)
        )
        if isinstance(tag, str):
            if tag not in self.names:
                raise MeshError(
                    f"{role} boundary tag name {tag!r} is not defined for mesh {self.source}; "
                    f"available tags: {avail or 'none'}"
                )
            value = int(self.names[tag])
        elif isinstance(tag, int | np.integer) and not isinstance(tag, bool):
            value = int(tag)
        else:
            raise MeshError(f"{role} boundary tag must be an int or a name, got {tag!r}")
        if value not in present:
            raise MeshError(
                f"{role} boundary tag {tag!r} (value {value}) marks no facet of mesh "
                f"{self.source}; available tags: {avail or 'none'}"
            )
        return value

    def _name_of(self, value: int) -> str:
        return ", ".join(n for n, v in self.names.items() if int(v) == value)


def check_cell_type(msh, source: str) -> None:
    """Raise MeshError unless msh is linear quads (2D) / hexahedra (3D) with gdim == tdim."""
    ct = msh.topology.cell_type
    tdim = msh.topology.dim
    ok = (tdim == 2 and ct == dmesh.CellType.quadrilateral) or (
        tdim == 3 and ct == dmesh.CellType.hexahedron
    )
    if not ok:
        raise MeshError(
            f"mesh {source} has {ct.name} cells; the solid needs quadrilaterals (2D) "
            "or hexahedra (3D)"
        )
    if msh.geometry.dim != tdim:
        raise MeshError(
            f"mesh {source} has geometric dimension {msh.geometry.dim} but topological "
            f"dimension {tdim}; store 2D meshes with (x, y) coordinates only"
        )
    if msh.geometry.cmaps[0].degree != 1:
        raise MeshError(
            f"mesh {source} has a degree-{msh.geometry.cmaps[0].degree} geometry; "
            "only linear (4-node / 8-node) cells are supported"
        )


def _partitioner(comm):
    """The cell partitioner of DOLFINx's built-in meshes: facet-sharing cells ghosted.

    ``dolfinx.mesh.create_mesh`` defaults to no ghost cells, ``create_box`` (whose meshes
    the solid reproduces on any number of ranks) ghosts the cells that share a facet; meshes
    built from arrays use the same mode.
    """
    if comm.size == 1:
        return None
    return dmesh.create_cell_partitioner(dmesh.GhostMode.shared_facet, 2)


def box_mesh(
    lower: Sequence[float],
    upper: Sequence[float],
    cells: Sequence[int],
    comm=MPI.COMM_WORLD,
) -> TaggedMesh:
    """A rectangle (2D, quadrilaterals) or box (3D, hexahedra) with every side tagged.

    Args:
        lower, upper: (dim,) opposite corners, m.
        cells: (dim,) number of cells along each axis.
        comm: MPI communicator.

    Returns:
        TaggedMesh with tags xmin=1, xmax=2, ymin=3, ymax=4 (zmin=5, zmax=6 in 3D). Facets on
        edges/corners get the tag of the first side in that order.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    dim = lower.size
    if dim not in (2, 3) or upper.size != dim or len(cells) != dim:
        raise MeshError(
            f"lower, upper and cells must all have length 2 or 3, got "
            f"{lower.size}, {upper.size}, {len(cells)}"
        )
    if np.any(upper <= lower):
        raise MeshError(f"upper corner {upper.tolist()} must exceed lower {lower.tolist()}")
    n = [int(c) for c in cells]
    if min(n) < 1:
        raise MeshError(f"cells must be >= 1 along every axis, got {n}")
    if dim == 2:
        msh = dmesh.create_rectangle(
            comm, [lower, upper], n, cell_type=dmesh.CellType.quadrilateral
        )
    else:
        msh = dmesh.create_box(comm, [lower, upper], n, cell_type=dmesh.CellType.hexahedron)
    fdim = dim - 1
    msh.topology.create_connectivity(fdim, dim)
    tol = 1e-9 * float(np.max(upper - lower))
    facets, values = [], []
    taken = np.zeros(0, dtype=np.int32)
    for k in range(2 * dim):
        axis, side = divmod(k, 2)
        x0 = upper[axis] if side else lower[axis]
        f = dmesh.locate_entities_boundary(
            msh, fdim, lambda x, a=axis, c=x0: np.abs(x[a] - c) < tol
        )
        f = np.setdiff1d(f, taken)
        taken = np.union1d(taken, f)
        facets.append(f)
        values.append(np.full(f.size, k + 1, dtype=np.int32))
    facets = np.concatenate(facets).astype(np.int32)
    values = np.concatenate(values)
    order = np.argsort(facets)
    tags = dmesh.meshtags(msh, fdim, facets[order], values[order])
    tags.name = "facet_tags"
    names = {SIDE_NAMES[k]: k + 1 for k in range(2 * dim)}
    return TaggedMesh(msh, tags, names, source="box")


def plate_mesh(
    length: float,
    thickness: float,
    element_size_x: float,
    element_size_y: float,
    width: float | None = None,
    element_size_w: float | None = None,
    comm=MPI.COMM_WORLD,
) -> TaggedMesh:
    """A plate along x of the given length and thickness, with named sides.

    2D (``width is None``): [0, length] x [0, thickness], x along the plate, y up.
    3D: [0, length] x [0, width] x [0, thickness], y across the width, z up.

    Args:
        length, thickness: m. element_size_x: cell size along the plate, m.
        element_size_y: cell size through the thickness, m (z in 3D).
        width: slice width, m (3D only). element_size_w: cell size across the width, m
            (default element_size_x).
        comm: MPI communicator.

    Returns:
        TaggedMesh with names left (x=0), right (x=length), bottom, top, and in 3D front (y=0)
        and back (y=width), besides the xmin.. names of :func:`box_mesh`. The cell counts are
        rounded to the nearest integer (at least 1).
    """
    for nm, v in (
        ("length", length),
        ("thickness", thickness),
        ("element_size_x", element_size_x),
        ("element_size_y", element_size_y),
    ):
        if not (np.isfinite(v) and v > 0):
            raise MeshError(f"{nm} = {v!r} must be > 0 m")
    nx = max(1, int(round(length / element_size_x)))
    nt = max(1, int(round(thickness / element_size_y)))
    if width is None:
        tm = box_mesh([0.0, 0.0], [length, thickness], [nx, nt], comm)
        tm.names.update(left=1, right=2, bottom=3, top=4)
    else:
        hw = element_size_x if element_size_w is None else element_size_w
        if not (np.isfinite(width) and width > 0 and hw > 0):
            raise MeshError(f"width = {width!r} and its element size must be > 0 m")
        nw = max(1, int(round(width / hw)))
        tm = box_mesh([0.0, 0.0, 0.0], [length, width, thickness], [nx, nw, nt], comm)
        tm.names.update(left=1, right=2, front=3, back=4, bottom=5, top=6)
    tm.source = "plate"
    return tm


def _read_msh(path: Path, comm) -> TaggedMesh:
    import dolfinx.io.gmsh as dgmsh

    try:
        import gmsh
    except ModuleNotFoundError as e:  # pragma: no cover - gmsh is a dev dependency
        raise MeshError(f"reading {path} needs the gmsh Python module (pip install gmsh)") from e
    err, dim = None, 0
    if comm.rank == 0:
        gmsh.initialize()
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("solid_mesh")
        try:
            gmsh.merge(str(path))
            dim = gmsh.model.getDimension()
            types = list(gmsh.model.mesh.getElementTypes(dim)) if dim > 0 else []
            names = {3: "4-node quadrilateral", 5: "8-node hexahedron"}
            want = 3 if dim == 2 else 5
            if dim not in (2, 3):
                err = f"mesh file {path} has no 2D or 3D cells (dimension {dim})"
            elif set(types) != {want}:
                found = ", ".join(gmsh.model.mesh.getElementProperties(t)[0] for t in types)
                err = (
                    f"mesh file {path} has {found or 'no'} cells of dimension {dim}; the solid "
                    f"needs {names[want]} cells only (recombine the mesh, first order)"
                )
            elif not gmsh.model.getPhysicalGroups(dim):
                err = (
                    f"mesh file {path} has no physical group of dimension {dim}; add one for "
                    "the domain and one per tagged boundary"
                )
        except Exception as e:  # gmsh raises plain Exception
            err = f"cannot read mesh file {path}: {e}"
    err, dim = comm.bcast((err, dim), root=0)
    if err:
        if comm.rank == 0:
            gmsh.finalize()
        raise MeshError(err)
    try:
        data = dgmsh.model_to_mesh(gmsh.model, comm, 0, gdim=dim)
    finally:
        if comm.rank == 0:
            gmsh.finalize()
    msh = data.mesh
    check_cell_type(msh, str(path))
    if data.facet_tags is None:
        raise MeshError(
            f"mesh file {path} has no tagged boundary (physical group of dim {dim - 1})"
        )
    names = {n: int(g.tag) for n, g in data.physical_groups.items() if g.dim == dim - 1}
    return TaggedMesh(msh, data.facet_tags, names, source=str(path))


def _read_xdmf(
    path: Path, comm, mesh_name: str, tags_name: str, facet_path: Path | None
) -> TaggedMesh:
    from dolfinx.io import XDMFFile

    try:
        with XDMFFile(comm, str(path), "r") as f:
            msh = f.read_mesh(name=mesh_name)
    except Exception as e:
        raise MeshError(
            f"cannot read a mesh named {mesh_name!r} from {path}: {e}; "
            "pass mesh_name= to choose the grid"
        ) from e
    check_cell_type(msh, str(path))
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    tpath = facet_path or path
    try:
        with XDMFFile(comm, str(tpath), "r") as f:
            tags = f.read_meshtags(msh, name=tags_name)
    except Exception as e:
        raise MeshError(
            f"cannot read facet tags named {tags_name!r} from {tpath}: {e}; "
            "pass tags_name= (and facet_path= for a separate file)"
        ) from e
    if tags.dim != tdim - 1:
        raise MeshError(f"tags {tags_name!r} in {tpath} are on dimension {tags.dim}, not facets")
    return TaggedMesh(msh, tags, {}, source=str(path))


def _read_meshio(path: Path, comm) -> TaggedMesh:
    import dolfinx.io.gmsh as dgmsh

    err, payload = None, None
    if comm.rank == 0:
        try:
            import meshio

            m = meshio.read(str(path))
            blocks = {b.type: i for i, b in enumerate(m.cells)}
            if "hexahedron" in blocks:
                dim, ctype, ftype = 3, "hexahedron", "quad"
            elif "quad" in blocks:
                dim, ctype, ftype = 2, "quad", "line"
            else:
                found = ", ".join(sorted(blocks)) or "no"
                raise MeshError(
                    f"mesh file {path} has {found} cells; the solid needs quad (2D) or "
                    "hexahedron (3D) cells"
                )
            pts = np.asarray(m.points, dtype=np.float64)
            if dim == 2 and pts.shape[1] == 3:
                if np.max(np.abs(pts[:, 2])) > 0:
                    raise MeshError(f"mesh file {path} has quads but non-zero z coordinates")
                pts = pts[:, :2]
            cells = np.concatenate([b.data for b in m.cells if b.type == ctype])
            facets, fvals = [], []
            for i, b in enumerate(m.cells):
                if b.type != ftype:
                    continue
                for _key, arrs in m.cell_data.items():
                    arr = np.asarray(arrs[i])
                    if np.issubdtype(arr.dtype, np.integer):
                        facets.append(b.data)
                        fvals.append(arr.ravel())
                        break
            if not facets:
                raise MeshError(
                    f"mesh file {path} has no tagged {ftype} cells (integer cell data) "
                    "for the boundaries"
                )
            payload = (dim, pts, cells, np.concatenate(facets), np.concatenate(fvals))
        except MeshError as e:
            err = str(e)
        except Exception as e:
            err = f"cannot read mesh file {path}: {e}"
    err = comm.bcast(err, root=0)
    if err:
        raise MeshError(err)
    dim = comm.bcast(payload[0] if comm.rank == 0 else None, root=0)
    nv = 4 if dim == 2 else 8
    if comm.rank == 0:
        _, pts, cells, facets, fvals = payload
    else:
        pts = np.zeros((0, dim))
        cells = np.zeros((0, nv), dtype=np.int64)
        facets = np.zeros((0, nv // 2), dtype=np.int64)
        fvals = np.zeros(0, dtype=np.int32)
    ct = dmesh.CellType.quadrilateral if dim == 2 else dmesh.CellType.hexahedron
    perm = dgmsh.cell_perm_array(ct, nv)
    cells = np.ascontiguousarray(cells[:, perm], dtype=np.int64)
    domain = dgmsh.ufl_mesh(3 if dim == 2 else 5, dim, np.float64)
    msh = dmesh.create_mesh(comm, cells, domain, pts, partitioner=_partitioner(comm))
    check_cell_type(msh, str(path))
    local_e, local_v = dolfinx.io.distribute_entity_data(
        msh, dim - 1, facets.astype(np.int64), fvals.astype(np.int32)
    )
    msh.topology.create_connectivity(dim - 1, dim)
    tags = dmesh.meshtags_from_entities(
        msh, dim - 1, dolfinx.graph.adjacencylist(local_e), local_v.astype(np.int32)
    )
    return TaggedMesh(msh, tags, {}, source=str(path))


def read_mesh(
    path: str | Path,
    comm=MPI.COMM_WORLD,
    *,
    mesh_name: str = "mesh",
    tags_name: str = "facet_tags",
    facet_path: str | Path | None = None,
) -> TaggedMesh:
    """Read a quadrilateral / hexahedral mesh with tagged boundaries.

    Args:
        path: ``.msh`` (Gmsh), ``.xdmf`` or any format meshio reads. Only rank 0's value is
            used (it is broadcast).
        comm: MPI communicator.
        mesh_name: XDMF grid name of the mesh (meshio writes "Grid").
        tags_name: XDMF grid name of the facet tags.
        facet_path: XDMF file with the facet tags if not ``path``.

    Returns:
        TaggedMesh (Gmsh physical names become ``names``).

    Raises:
        MeshError: the file does not exist, cannot be read, has no quadrilateral/hexahedral
            cells or no facet tags.
    """
    path = Path(comm.bcast(str(path), root=0))
    if facet_path is not None:
        facet_path = Path(comm.bcast(str(facet_path), root=0))
    exists = comm.bcast(path.is_file() if comm.rank == 0 else None, root=0)
    if not exists:
        raise MeshError(f"mesh file {path} does not exist")
    if facet_path is not None:
        if not comm.bcast(facet_path.is_file() if comm.rank == 0 else None, root=0):
            raise MeshError(f"facet tag file {facet_path} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".msh":
        return _read_msh(path, comm)
    if suffix == ".xdmf":
        return _read_xdmf(path, comm, mesh_name, tags_name, facet_path)
    return _read_meshio(path, comm)


# --------------------------------------------------------------------------- columns

COLUMN_SECTIONS = ("square", "diamond", "hollow-cylinder")
#: facet tag values of :func:`column_mesh` ("inner" only on the hollow cylinder)
COLUMN_TAGS = {"bottom": 1, "top": 2, "outer": 3, "inner": 4}


def _column_positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MeshError(f"{name} = {value!r} is not a number; allowed range (0, inf) m") from None
    if not (np.isfinite(v) and v > 0.0):
        raise MeshError(f"{name} = {value!r} is outside the allowed range (0, inf) m")
    return v


def _column_count(length: float, element_size: float) -> int:
    """max(1, floor(length / element_size + 1/2)): the rule of coupling.shapes.layer_count."""
    return max(1, int(np.floor(length / element_size + 0.5)))


def _column_arrays(section, center, size, inner_diameter, height, element_size, n_around, z0):
    """Nodes (n, 3) and hexahedra (c, 8) in DOLFINx's tensor-product vertex order."""
    nz = _column_count(height, element_size)
    z = np.linspace(z0, z0 + height, nz + 1)
    if section == "hollow-cylinder":
        n = n_around
        t = 2.0 * np.pi * np.arange(n) / n
        ring = []
        for r in (0.5 * inner_diameter, 0.5 * size):  # node (j, r): index 2 j + r
            ring.append(np.stack([center[0] + r * np.cos(t), center[1] + r * np.sin(t)], axis=1))
        layer = np.stack(ring, axis=1).reshape(-1, 2)
        npl = 2 * n
        j = np.arange(n)
        # X0 radial (inner -> outer), X1 around (counter-clockwise), X2 up: det J > 0
        base = np.stack([2 * j, 2 * j + 1, 2 * ((j + 1) % n), 2 * ((j + 1) % n) + 1], axis=1)
    else:
        m = _column_count(size, element_size)
        u = np.linspace(-0.5 * size, 0.5 * size, m + 1)
        lu, lv = np.meshgrid(u, u, indexing="xy")  # node (i, j): index j (m + 1) + i
        lu, lv = lu.ravel(), lv.ravel()
        if section == "diamond":
            a = 0.25 * np.pi
            co, si = float(np.cos(a)), float(np.sin(a))
        else:
            co, si = 1.0, 0.0
        layer = np.stack([center[0] + lu * co - lv * si, center[1] + lu * si + lv * co], axis=1)
        npl = (m + 1) ** 2
        i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="xy")
        c0 = (j * (m + 1) + i).ravel()
        base = np.stack([c0, c0 + 1, c0 + m + 1, c0 + m + 2], axis=1)
    x = np.empty(((nz + 1) * npl, 3))
    x[:, :2] = np.tile(layer, (nz + 1, 1))
    x[:, 2] = np.repeat(z, npl)
    k = np.arange(nz)[:, None, None] * npl
    cells = np.concatenate([base[None] + k, base[None] + k + npl], axis=2).reshape(-1, 8)
    return x, cells.astype(np.int64)


def column_mesh(
    section: str,
    *,
    center: Sequence[float] = (0.0, 0.0),
    size: float = 0.12,
    inner_diameter: float = 0.06,
    height: float,
    element_size: float,
    n_around: int = 12,
    z0: float = 0.0,
    comm=MPI.COMM_WORLD,
) -> TaggedMesh:
    """A vertical column of hexahedra (z up) with the cross-sections of Lee & Hong (2019).

    Sections:

    * ``"square"``: side ``size`` centred on ``center``, faces normal to x and y, an
      ``n x n`` grid per layer with ``n = max(1, floor(size / element_size + 1/2))`` (0.12 m at
      0.04 m: 3 x 3).
    * ``"diamond"``: the square rotated 45 degrees about z: vertices on +-x and +-y, one
      pointing in -x (toward the incoming flow), the diagonal ``size sqrt(2)`` along x.
    * ``"hollow-cylinder"``: ``n_around`` elements around (the paper: 12), one through the
      wall. The nodes lie on the outer circle (diameter ``size``) and the inner one
      (``inner_diameter``) at angles ``2 pi j / n_around`` (a vertex on +x); the faces between
      them are flat, so the section is the annulus between two inscribed regular polygons, of
      area ``n/2 sin(2 pi/n) (R^2 - r^2)``: at n = 12 that is ``3 (R^2 - r^2)``, 4.5 % less
      than the circular annulus ``pi (R^2 - r^2)`` (0.0081 vs 0.008482 m^2 for 0.12 / 0.06 m),
      and the outer perimeter is ``24 R sin(pi/12)``, 1.1 % less than ``pi D``.

    Layers: ``nz = max(1, floor(height / element_size + 1/2))`` of ``height / nz`` (the
    paper's 0.4 m cylinder at 0.03 m: 13 layers of 0.0308 m, 12 x 13 = 156 elements; the
    0.12 x 0.12 x 0.75 m dam-break column at 0.04 m: 19 layers, 171 elements).

    Facet tags (:data:`COLUMN_TAGS`): ``bottom`` = 1 (z = z0), ``top`` = 2 (z = z0 + height),
    ``outer`` = 3 (the side faces the water touches; the outer polygonal surface of the
    cylinder), ``inner`` = 4 (the cylinder's inner surface; absent for square and diamond).
    The outer nodes are those of ``coupling.shapes.column_surface`` with the same arguments.

    The mesh is built from rank 0's node and cell arrays by ``dolfinx.mesh.create_mesh``, which
    distributes it over ``comm``; input node indices are the generator's, so
    ``ElasticSolid`` numbers the surface nodes the same on any number of ranks.

    Args:
        section: "square", "diamond" or "hollow-cylinder".
        center: (2,) axis position (x, y), m.
        size: side (square, diamond) or outer diameter (cylinder), m (> 0).
        inner_diameter: cylinder inner diameter, m, in (0, size).
        height: m (> 0). element_size: target element size, m (> 0).
        n_around: elements around the cylinder (>= 3).
        z0: bottom, m.
        comm: MPI communicator.

    Returns:
        TaggedMesh (source "column-<section>") with names bottom, top, outer (and inner).

    Raises:
        MeshError: unknown section, non-positive size/height/element_size, inner_diameter
            outside (0, size), n_around < 3, bad center or z0.
    """
    if section not in COLUMN_SECTIONS:
        raise MeshError(
            f"section = {section!r} is not one of {', '.join(map(repr, COLUMN_SECTIONS))}"
        )
    size = _column_positive("size", size)
    height = _column_positive("height", height)
    element_size = _column_positive("element_size", element_size)
    try:
        c = np.asarray(center, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        c = np.full(1, np.nan)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise MeshError(f"center = {center!r} must be a finite (x, y) pair, m")
    try:
        z0 = float(z0)
    except (TypeError, ValueError):
        z0 = float("nan")
    if not np.isfinite(z0):
        raise MeshError("z0 must be a finite number, m")
    if section == "hollow-cylinder":
        inner_diameter = _column_positive("inner_diameter", inner_diameter)
        if inner_diameter >= size:
            raise MeshError(
                f"inner_diameter = {inner_diameter!r} must be smaller than the outer diameter "
                f"size = {size!r}; allowed range (0, {size!r}) m"
            )
        if isinstance(n_around, bool) or not isinstance(n_around, int | np.integer):
            raise MeshError(f"n_around = {n_around!r} must be an integer >= 3")
        if n_around < 3:
            raise MeshError(f"n_around = {n_around!r} must be an integer >= 3")
        n_around = int(n_around)
    import basix.ufl

    if comm.rank == 0:
        x, cells = _column_arrays(
            section, c, size, inner_diameter, height, element_size, n_around, z0
        )
    else:
        x, cells = np.zeros((0, 3)), np.zeros((0, 8), dtype=np.int64)
    element = basix.ufl.element("Lagrange", "hexahedron", 1, shape=(3,))
    msh = dmesh.create_mesh(comm, cells, element, x, partitioner=_partitioner(comm))
    check_cell_type(msh, f"column-{section}")
    fdim = 2
    msh.topology.create_connectivity(fdim, 3)
    tol = 1e-9 * max(size, height)
    z1 = z0 + height
    if section == "hollow-cylinder":
        ro, ri = 0.5 * size, 0.5 * inner_diameter

        def radius(p):
            return np.hypot(p[0] - c[0], p[1] - c[1])

        markers = [
            (COLUMN_TAGS["bottom"], lambda p: np.abs(p[2] - z0) < tol),
            (COLUMN_TAGS["top"], lambda p: np.abs(p[2] - z1) < tol),
            (COLUMN_TAGS["outer"], lambda p: np.abs(radius(p) - ro) < tol),
            (COLUMN_TAGS["inner"], lambda p: np.abs(radius(p) - ri) < tol),
        ]
    else:
        a = 0.25 * np.pi if section == "diamond" else 0.0
        co, si = float(np.cos(a)), float(np.sin(a))

        def on_side(p):
            du, dv = p[0] - c[0], p[1] - c[1]
            lu, lv = du * co + dv * si, -du * si + dv * co  # back to the square's axes
            return np.maximum(np.abs(lu), np.abs(lv)) > 0.5 * size - tol

        markers = [
            (COLUMN_TAGS["bottom"], lambda p: np.abs(p[2] - z0) < tol),
            (COLUMN_TAGS["top"], lambda p: np.abs(p[2] - z1) < tol),
            (COLUMN_TAGS["outer"], on_side),
        ]
    facets, values = [], []
    taken = np.zeros(0, dtype=np.int32)
    for value, marker in markers:  # bottom and top first: they win on a one-element section
        f = np.setdiff1d(dmesh.locate_entities_boundary(msh, fdim, marker), taken)
        taken = np.union1d(taken, f)
        facets.append(f)
        values.append(np.full(f.size, value, dtype=np.int32))
    facets = np.concatenate(facets).astype(np.int32)
    values = np.concatenate(values)
    order = np.argsort(facets)
    tags = dmesh.meshtags(msh, fdim, facets[order], values[order])
    tags.name = "facet_tags"
    names = {k: v for k, v in COLUMN_TAGS.items() if k != "inner" or section == "hollow-cylinder"}
    return TaggedMesh(msh, tags, names, source=f"column-{section}")
