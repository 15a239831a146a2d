"""Bad input is refused with a clear message, before any assembly."""

import dolfinx_solver  # noqa: F401

# isort: split

import numpy as np
import pytest
from mpi4py import MPI

import solid_dolfinx
from solid_dolfinx import (
    ElasticSolid,
    MeshError,
    SolidParameterError,
    box_mesh,
    plate_mesh,
    read_mesh,
)

GOOD = dict(youngs_modulus=1e9, poisson_ratio=0.3, density=1000.0)


@pytest.fixture(scope="module")
def tm():
    return plate_mesh(1.0, 0.1, 0.25, 0.05, comm=MPI.COMM_SELF)


@pytest.fixture
def no_work(monkeypatch):
    """Fail if the solid starts assembling."""

    def boom(*a, **k):
        raise AssertionError("assembly started before validation")

    monkeypatch.setattr(solid_dolfinx.elements, "element_stiffness", boom)
    monkeypatch.setattr(solid_dolfinx.elements, "element_lumped_mass", boom)


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("poisson_ratio", 0.5, r"poisson_ratio = 0\.5 is outside the allowed range \(-1, 0\.5\)"),
        ("poisson_ratio", 0.7, r"poisson_ratio = 0\.7 .*\(-1, 0\.5\)"),
        ("poisson_ratio", -1.0, r"poisson_ratio = -1\.0 .*\(-1, 0\.5\)"),
        ("youngs_modulus", 0.0, r"youngs_modulus = 0\.0 .*\(0, inf\) Pa"),
        ("youngs_modulus", -5.0, r"youngs_modulus = -5\.0"),
        ("density", 0.0, r"density = 0\.0 .*\(0, inf\) kg/m\^3"),
        ("density", float("nan"), r"density = nan"),
        ("youngs_modulus", "abc", r"youngs_modulus = 'abc' is not a number"),
    ],
)
def test_bad_material(tm, no_work, key, value, match):
    kw = dict(GOOD, **{key: value})
    with pytest.raises(SolidParameterError, match=match):
        ElasticSolid(tm, wetted="top", clamped="left", **kw)


def test_bad_damping_gravity_formulation(tm, no_work):
    with pytest.raises(SolidParameterError, match=r"damping = -1\.0"):
        ElasticSolid(tm, wetted="top", damping=-1.0, **GOOD)
    with pytest.raises(SolidParameterError, match="gravity"):
        ElasticSolid(tm, wetted="top", gravity=[0, 0, -9.81], **GOOD)
    with pytest.raises(SolidParameterError, match="formulation"):
        ElasticSolid(tm, wetted="top", formulation="reduced", **GOOD)
    with pytest.raises(SolidParameterError, match=r"rollers\['left'\]"):
        ElasticSolid(tm, wetted="top", rollers={"left": 2}, **GOOD)
    with pytest.raises(SolidParameterError, match="prescribed"):
        ElasticSolid(tm, wetted="top", prescribed={"left": lambda t: [1.0]}, **GOOD)


def test_missing_tag(tm, no_work):
    with pytest.raises(MeshError, match=r"clamped boundary tag 7 \(value 7\) marks no facet"):
        ElasticSolid(tm, wetted="top", clamped=7, **GOOD)
    with pytest.raises(MeshError, match=r"wetted boundary tag name 'lid' is not defined.*top"):
        ElasticSolid(tm, wetted="lid", **GOOD)
    with pytest.raises(MeshError, match="prescribed boundary tag 99"):
        ElasticSolid(tm, wetted="top", prescribed={99: lambda t: np.zeros(2)}, **GOOD)


def test_missing_file(tmp_path):
    for name in ("nothere.msh", "nothere.xdmf", "nothere.vtu"):
        with pytest.raises(MeshError, match="does not exist"):
            read_mesh(tmp_path / name, MPI.COMM_SELF)


def test_triangles_refused(tmp_path):
    from dolfinx import mesh
    from dolfinx.io import XDMFFile

    m = mesh.create_unit_square(MPI.COMM_SELF, 2, 2)  # triangles
    p = tmp_path / "tri.xdmf"
    with XDMFFile(MPI.COMM_SELF, str(p), "w") as f:
        f.write_mesh(m)
    with pytest.raises(MeshError, match="triangle cells; the solid needs quadrilaterals"):
        read_mesh(p, MPI.COMM_SELF)


def test_gmsh_triangles_refused(tmp_path):
    gmsh = pytest.importorskip("gmsh")
    p = tmp_path / "tri.msh"
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("t")
    s = gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
    gmsh.model.occ.synchronize()
    gmsh.model.addPhysicalGroup(2, [s], 1)
    gmsh.model.mesh.generate(2)
    gmsh.write(str(p))
    gmsh.finalize()
    with pytest.raises(MeshError, match="Triangle 3 cells .* needs 4-node quadrilateral"):
        read_mesh(p, MPI.COMM_SELF)


def test_box_mesh_errors():
    with pytest.raises(MeshError, match="upper corner"):
        box_mesh([0, 0], [1, -1], [2, 2], MPI.COMM_SELF)
    with pytest.raises(MeshError, match="cells must be >= 1"):
        box_mesh([0, 0], [1, 1], [0, 2], MPI.COMM_SELF)


def test_advance_and_forces_checks(tm):
    s = ElasticSolid(tm, wetted="top", clamped="left", **GOOD)
    for bad in (0.0, -1e-6, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="dt"):
            s.advance(bad)
    with pytest.raises(ValueError, match="NaN"):
        s.apply_surface_forces(np.full((s.n_surface, 2), np.nan))
    with pytest.raises(ValueError, match="outside"):
        s.deflection_at([5.0, 5.0])


def test_interior_wetted_facet_refused(no_work):
    from dolfinx import mesh

    tm = box_mesh([0, 0], [1, 1], [2, 2], MPI.COMM_SELF)
    msh = tm.mesh
    inner = mesh.locate_entities(msh, 1, lambda x: np.isclose(x[0], 0.5))
    facets = np.concatenate([tm.facet_tags.indices, inner]).astype(np.int32)
    values = np.concatenate([tm.facet_tags.values, np.full(inner.size, 9, dtype=np.int32)])
    order = np.argsort(facets)
    tm.facet_tags = mesh.meshtags(msh, 1, facets[order], values[order])
    with pytest.raises(MeshError, match="2 wetted facet.* are interior"):
        ElasticSolid(tm, wetted=9, **GOOD)
