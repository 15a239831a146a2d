"""Meshes with tagged boundaries: built-in rectangles/boxes and mesh files.

A :class:`TaggedMesh` is a DOLFINx mesh (quadrilaterals in 2D, hexahedra in 3D, geometric
dimension equal to the topological one), its facet tags and a name -> tag map. The solid names
its clamped, wetted and driven parts by tag (an int) or by name (a str looked up in ``names``).

Sources:

* :func:`box_mesh` / :func:`plate_mesh`: DOLFINx ``create_rectangle`` / ``create_box``, every
  side tagged (``xmin`` = 1, ``xmax`` = 2, ``ymin`` = 3, ``ymax`` = 4, ``zmin`` = 5, ``zmax`` = 6).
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
    msh = dmesh.create_mesh(comm, cells, domain, pts)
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
