"""Mesh files (Gmsh .msh, XDMF, meshio formats), lumped mass, wetted surface, XDMF output."""

import dolfinx_solver  # noqa: F401

# isort: split

import numpy as np
import pytest
import ufl
from dolfinx import fem
from mpi4py import MPI

from coupling.rigid import pressure_forces, segment_areas, segment_normals
from solid_dolfinx import ElasticSolid, box_mesh, plate_mesh, read_mesh

MAT = dict(youngs_modulus=1e9, poisson_ratio=0.3, density=1000.0)


def volume(tm):
    return tm.comm.allreduce(
        fem.assemble_scalar(fem.form(fem.Constant(tm.mesh, 1.0) * ufl.dx(domain=tm.mesh))),
        op=MPI.SUM,
    )


@pytest.fixture(scope="module")
def annulus_msh(tmp_path_factory):
    gmsh = pytest.importorskip("gmsh")
    p = tmp_path_factory.mktemp("msh") / "annulus.msh"
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("annulus")
    occ = gmsh.model.occ
    outer = occ.addDisk(0, 0, 0, 1.0, 1.0)
    inner = occ.addDisk(0, 0, 0, 0.5, 0.5)
    (surf,), _ = occ.cut([(2, outer)], [(2, inner)])
    occ.synchronize()
    curves = [c[1] for c in gmsh.model.getBoundary([surf], oriented=False)]
    big = [c for c in curves if gmsh.model.getBoundingBox(1, c)[3] > 0.75]
    small = [c for c in curves if c not in big]
    gmsh.model.addPhysicalGroup(2, [surf[1]], 1, name="domain")
    gmsh.model.addPhysicalGroup(1, big, 10, name="outer")
    gmsh.model.addPhysicalGroup(1, small, 11, name="inner")
    gmsh.option.setNumber("Mesh.MeshSizeMax", 0.15)
    gmsh.option.setNumber("Mesh.RecombineAll", 1)
    gmsh.option.setNumber("Mesh.Algorithm", 8)
    gmsh.option.setNumber("Mesh.RecombinationAlgorithm", 2)
    gmsh.option.setNumber("Mesh.SubdivisionAlgorithm", 1)
    gmsh.model.mesh.generate(2)
    gmsh.write(str(p))
    gmsh.finalize()
    return p


@pytest.fixture(scope="module")
def hex_msh(tmp_path_factory):
    gmsh = pytest.importorskip("gmsh")
    p = tmp_path_factory.mktemp("msh") / "slab.msh"
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("slab")
    occ = gmsh.model.occ
    r = occ.addRectangle(0, 0, 0, 1.0, 0.2)
    occ.synchronize()
    gmsh.model.mesh.setTransfiniteSurface(r)
    for c in gmsh.model.getBoundary([(2, r)]):
        gmsh.model.mesh.setTransfiniteCurve(abs(c[1]), 5)
    gmsh.model.mesh.setRecombine(2, r)
    ext = occ.extrude([(2, r)], 0, 0, 0.1, numElements=[2], recombine=True)
    occ.synchronize()
    vol = [e for e in ext if e[0] == 3][0][1]
    gmsh.model.addPhysicalGroup(3, [vol], 1, name="body")
    gmsh.model.addPhysicalGroup(2, [r], 2, name="bottom")
    gmsh.model.addPhysicalGroup(2, [ext[0][1]], 3, name="top")
    gmsh.model.mesh.generate(3)
    gmsh.write(str(p))
    gmsh.finalize()
    return p


@pytest.mark.parametrize("dim", [2, 3])
def test_lumped_mass_is_rho_volume_box(dim):
    if dim == 2:
        tm = box_mesh([0, 0], [2.0, 0.3], [7, 3])
    else:
        tm = box_mesh([0, 0, 0], [2.0, 0.3, 0.5], [5, 3, 2])
    s = ElasticSolid(tm, wetted="xmax", **MAT)
    assert s.total_mass() == pytest.approx(1000.0 * volume(tm), rel=1e-12)
    assert np.all(s.nodal_mass > 0)


def test_gmsh_quads_annulus(annulus_msh):
    tm = read_mesh(annulus_msh)
    assert tm.names == {"outer": 10, "inner": 11}
    s = ElasticSolid(tm, wetted="outer", clamped="inner", **MAT)
    # lumped mass sums to rho |Omega| on an unstructured (distorted) quad mesh
    assert s.total_mass() == pytest.approx(1000.0 * volume(tm), rel=1e-12)
    x, v = s.surface_state()
    seg = s.surface().segments
    mid = x[seg].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", segment_normals(x, seg), mid) > 0)  # outward
    assert segment_areas(x, seg).sum() == pytest.approx(2 * np.pi, rel=2e-3)
    # inflate by an internal... here an outer suction: a few steps stay finite and move outward
    f = pressure_forces(x, seg, -1e5)
    dt = 0.9 * s.stable_dt()
    for _ in range(20):
        s.apply_surface_forces(f)
        s.advance(dt)
    x1, _ = s.surface_state()
    assert np.all(np.isfinite(x1))
    assert np.mean(np.linalg.norm(x1, axis=1) - np.linalg.norm(x, axis=1)) > 0


def test_gmsh_hexahedra(hex_msh):
    tm = read_mesh(hex_msh)
    assert tm.dim == 3 and tm.names == {"bottom": 2, "top": 3}
    s = ElasticSolid(tm, wetted="top", clamped="bottom", **MAT)
    x, _ = s.surface_state()
    assert np.allclose(segment_normals(x, s.surface().segments), [0, 0, 1])
    assert s.total_mass() == pytest.approx(1000.0 * 0.02, rel=1e-12)


def test_xdmf_roundtrip(tmp_path):
    from dolfinx.io import XDMFFile

    tm = box_mesh([0, 0, 0], [1.0, 0.5, 0.25], [4, 2, 2])
    p = tm.comm.bcast(str(tmp_path / "box.xdmf"), root=0)
    with XDMFFile(tm.comm, p, "w") as f:
        f.write_mesh(tm.mesh)
        f.write_meshtags(tm.facet_tags, tm.mesh.geometry)
    back = read_mesh(p, tm.comm)
    assert back.tag_values() == [1, 2, 3, 4, 5, 6]
    s = ElasticSolid(back, wetted=6, clamped=[5], **MAT)
    assert s.total_mass() == pytest.approx(1000.0 * 0.125, rel=1e-12)
    assert s.surface().segments.shape == (8, 4)


def test_meshio_vtu(tmp_path):
    meshio = pytest.importorskip("meshio")
    # 2 x 1 quads, counter-clockwise (VTK) ordering, boundary lines tagged 1 (left), 2 (top)
    pts = np.array([[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]], dtype=float)
    quads = np.array([[0, 1, 4, 3], [1, 2, 5, 4]])
    lines = np.array([[0, 3], [3, 4], [4, 5]])
    m = meshio.Mesh(
        pts,
        [("quad", quads), ("line", lines)],
        cell_data={"tag": [np.zeros(2, dtype=np.int32), np.array([1, 2, 2], dtype=np.int32)]},
    )
    p = tmp_path / "two.vtu"
    if MPI.COMM_WORLD.rank == 0:
        meshio.write(p, m)
    p = MPI.COMM_WORLD.bcast(str(p), root=0)
    tm = read_mesh(p)
    assert tm.tag_values() == [1, 2]
    s = ElasticSolid(tm, wetted=2, clamped=1, **MAT)
    x, _ = s.surface_state()
    assert s.surface().segments.shape == (2, 2)
    assert np.allclose(segment_normals(x, s.surface().segments), [0, 1])
    assert s.total_mass() == pytest.approx(2000.0)


def test_write_fields_xdmf(tmp_path):
    h5py = pytest.importorskip("h5py")
    tm = plate_mesh(1.0, 0.05, 0.05, 0.0125)
    out = tm.comm.bcast(str(tmp_path / "fields" / "plate.xdmf"), root=0)
    s = ElasticSolid(
        tm, wetted="top", clamped=["left", "right"], gravity=[0, -9.81], output=out, **MAT
    )
    x, _ = s.surface_state()
    f = pressure_forces(x, s.surface().segments, 1e4)
    s.write_fields()
    for _ in range(50):
        s.apply_surface_forces(f)
        s.advance(0.9 * s.stable_dt())
    s.write_fields()
    s.close()
    vm = s.compute_von_mises()
    if tm.comm.rank == 0:
        text = open(out).read()
        for name in ("displacement", "velocity", "von_mises"):
            assert f'Attribute Name="{name}"' in text
        with h5py.File(out.replace(".xdmf", ".h5"), "r") as h:
            keys = sorted(h["Function/displacement"].keys())
            assert len(keys) == 2
            uz = np.asarray(h["Function/displacement"][keys[-1]])[:, 1]
            assert uz.min() < 0
            assert np.asarray(h["Function/von_mises"][keys[-1]]).max() > 0
    assert np.all(np.isfinite(vm))
