"""Hexahedral column meshes (solid_dolfinx.column_mesh) of the paper's three sections.

Checks element counts, volumes and tagged areas against the exact geometry, that every boundary
facet is tagged, that the elastic solid's wetted surface is the rigid surface of
coupling.shapes node for node, and that the clamped column under self weight carries its
weight at the bottom. ``test_ranks_agree`` (marked mpi) repeats the geometry and surface checks
on COMM_WORLD against COMM_SELF; ``test_two_ranks`` runs it under ``mpiexec -n 2``.

Tolerances: geometry is exact for these meshes (planar faces, trilinear maps of prisms with
trapezoidal or square sections), so volumes, areas and node positions agree to round-off:
sums of a few hundred terms, 1e-12 relative leaves ~1e4 ulps of margin.
"""

import math

import dolfinx_solver  # noqa: F401

# isort: split

import numpy as np
import pytest
import ufl
from _mpi import run_marked_mpi
from dolfinx import fem
from dolfinx import mesh as dmesh
from mpi4py import MPI

from coupling.rigid import segment_normals
from coupling.shapes import column_surface, layer_count, section_properties
from solid_dolfinx import COLUMN_TAGS, ElasticSolid, MeshError, column_mesh

RTOL = 1e-12  # round-off, see module docstring
CENTER = (1.3, -0.4)
MAT = dict(youngs_modulus=67.5e9, poisson_ratio=0.34, density=2700.0)

# the paper's columns: dam-break column 0.12 x 0.12 x 0.75 m at 40 mm elements, the hollow
# cylinder D = 0.12 m (d = 0.06 m here), 0.4 m high at 0.03 m, 12 elements around
CASES = {
    "square": dict(size=0.12, height=0.75, element_size=0.04),
    "diamond": dict(size=0.12, height=0.75, element_size=0.04),
    "hollow-cylinder": dict(size=0.12, inner_diameter=0.06, height=0.4, element_size=0.03),
}


def _exact(section):
    """Exact area of the section (polygonal for the cylinder), outer / inner perimeters, m."""
    kw = CASES[section]
    s = kw["size"]
    if section == "hollow-cylinder":
        n = 12
        ro, ri = s / 2, kw["inner_diameter"] / 2
        k = 0.5 * n * math.sin(2 * math.pi / n)
        return (
            k * (ro**2 - ri**2),
            2 * n * ro * math.sin(math.pi / n),
            2 * n * ri * math.sin(math.pi / n),
        )
    return s * s, 4 * s, 0.0


def _integral(tm, measure):
    msh = tm.mesh
    local = fem.assemble_scalar(fem.form(fem.Constant(msh, 1.0) * measure))
    return msh.comm.allreduce(local, op=MPI.SUM)


def _geometry(tm):
    """Global cell count, volume, {name: tagged area}, tagged / exterior facet counts."""
    msh = tm.mesh
    comm = msh.comm
    cells = comm.allreduce(msh.topology.index_map(3).size_local, op=MPI.SUM)
    vol = _integral(tm, ufl.dx(domain=msh))
    ds = ufl.Measure("ds", msh, subdomain_data=tm.facet_tags)
    areas = {name: _integral(tm, ds(v)) for name, v in tm.names.items()}
    n_own = msh.topology.index_map(2).size_local
    tagged = comm.allreduce(int(np.sum(tm.facet_tags.indices < n_own)), op=MPI.SUM)
    exterior = comm.allreduce(dmesh.exterior_facet_indices(msh.topology).size, op=MPI.SUM)
    return cells, vol, areas, tagged, exterior


def _solid(tm, wetted="outer", **kw):
    return ElasticSolid(tm, wetted=wetted, clamped="bottom", **MAT, **kw)


def _sorted_rows(a):
    return a[np.lexsort(np.round(a, 12).T[::-1])]


def _same_surface(solid, x, seg):
    """The solid's wetted surface and (x, seg) have the same nodes and the same quads."""
    xs = solid.surface_reference
    segs = solid.surface().segments
    assert xs.shape == x.shape and segs.shape == seg.shape
    np.testing.assert_allclose(_sorted_rows(xs), _sorted_rows(x), rtol=0, atol=1e-12)
    # quads: same centroids with the same outward normals
    a = np.hstack([xs[segs].mean(axis=1), segment_normals(xs, segs)])
    b = np.hstack([x[seg].mean(axis=1), segment_normals(x, seg)])
    np.testing.assert_allclose(_sorted_rows(a), _sorted_rows(b), rtol=0, atol=1e-12)


@pytest.mark.parametrize("section", list(CASES))
def test_counts_volume_and_tags(section):
    kw = CASES[section]
    tm = column_mesh(section, center=CENTER, z0=0.2, **kw)
    cells, vol, areas, tagged, exterior = _geometry(tm)
    if section == "hollow-cylinder":
        assert layer_count(0.4, 0.03) == 13  # 0.4 / 0.03 = 13.3 -> 13 layers of 0.0308 m
        assert cells == 12 * 13 == 156  # the paper's 156 elements
        assert tm.names == COLUMN_TAGS
    else:
        assert cells == 3 * 3 * 19 == 171  # 0.12 / 0.04 = 3 across, 0.75 / 0.04 = 18.75 -> 19
        assert set(tm.names) == {"bottom", "top", "outer"}
    area, p_out, p_in = _exact(section)
    h = kw["height"]
    np.testing.assert_allclose(vol, area * h, rtol=RTOL)
    np.testing.assert_allclose(areas["bottom"], area, rtol=RTOL)
    np.testing.assert_allclose(areas["top"], area, rtol=RTOL)
    np.testing.assert_allclose(areas["outer"], p_out * h, rtol=RTOL)
    if section == "hollow-cylinder":
        np.testing.assert_allclose(areas["inner"], p_in * h, rtol=RTOL)
        props = section_properties(section, 0.12, inner_diameter=0.06, n_around=12)
        np.testing.assert_allclose(area, props["polygon_wall_area_m2"], rtol=RTOL)
        # the polygonal section is 3/pi = 0.955 of the circular annulus (reported in the doc)
        np.testing.assert_allclose(area / props["wall_area_m2"], 3 / math.pi, rtol=RTOL)
    assert tagged == exterior  # every boundary facet carries exactly one tag
    x = tm.mesh.geometry.x
    np.testing.assert_allclose([x[:, 2].min(), x[:, 2].max()], [0.2, 0.2 + h], rtol=RTOL)


@pytest.mark.parametrize("section", list(CASES))
def test_wetted_surface_is_the_rigid_surface(section):
    kw = CASES[section]
    tm = column_mesh(section, center=CENTER, **kw)
    s = _solid(tm)
    # rigid and elastic runs of the same column see the same surface
    _same_surface(s, *column_surface(section, center=CENTER, **kw))
    if section != "hollow-cylinder":  # the rigid cap is the mesh's top face, quad for quad
        s2 = _solid(tm, wetted=["outer", "top"])
        _same_surface(s2, *column_surface(section, center=CENTER, include_top=True, **kw))


@pytest.mark.parametrize("section", list(CASES))
def test_self_weight_reaction(section):
    """The clamped column under gravity carries its weight rho V g at the bottom.

    Mass-proportional damping alpha = 2 omega_1 damps the first axial mode (omega_1 =
    pi c_0 / (2 H), c_0 = sqrt(E / rho)) critically; every faster mode decays at least as fast
    (rate alpha / 2), and the symmetric load excites no bending. After omega_1 t = 40 the
    transient is below (1 + 40) e^-40 = 2e-16 of the weight, so the reaction equals the weight
    to round-off (measured 4e-14 relative at omega_1 t = 35).
    """
    kw = CASES[section]
    tm = column_mesh(section, center=CENTER, **kw)
    g = 9.81
    c0 = math.sqrt(MAT["youngs_modulus"] / MAT["density"])
    w1 = math.pi * c0 / (2 * kw["height"])
    s = _solid(tm, gravity=[0.0, 0.0, -g], damping=2 * w1)
    area, _, _ = _exact(section)
    weight = MAT["density"] * area * kw["height"] * g
    np.testing.assert_allclose(s.total_mass() * g, weight, rtol=RTOL)  # lumped mass sums to rho V
    dt = 0.9 * s.stable_dt()
    steps = math.ceil(40.0 / (w1 * dt))
    for _ in range(steps):
        s.advance(dt)
    r = s.reaction("bottom")
    np.testing.assert_allclose(r[2], weight, rtol=1e-12)
    np.testing.assert_allclose(r[:2], 0.0, atol=1e-12 * weight)  # symmetric section and load


def test_bad_input_names_the_parameter():
    with pytest.raises(MeshError, match="section = 'circle'"):
        column_mesh("circle", height=1.0, element_size=0.1)
    with pytest.raises(MeshError, match=r"size = 0 .*\(0, inf\)"):
        column_mesh("square", size=0, height=1.0, element_size=0.1)
    with pytest.raises(MeshError, match="height = -1"):
        column_mesh("diamond", height=-1, element_size=0.1)
    with pytest.raises(MeshError, match="element_size = nan"):
        column_mesh("square", height=1.0, element_size=float("nan"))
    with pytest.raises(MeshError, match=r"inner_diameter = 0.12 .*\(0, 0.12\)"):
        column_mesh("hollow-cylinder", inner_diameter=0.12, height=1.0, element_size=0.1)
    with pytest.raises(MeshError, match="n_around = 2"):
        column_mesh("hollow-cylinder", n_around=2, height=1.0, element_size=0.1)
    with pytest.raises(MeshError, match="center"):
        column_mesh("square", center=(0.0, 1.0, 2.0), height=1.0, element_size=0.1)


@pytest.mark.mpi
def test_dynamics_agree_across_ranks():
    """200 explicit steps of the clamped square column under a uniform side load: the same
    displacement on 2 ranks as on one (the operators are the same sums in another order:
    round-off, 1e-9).

    Regression test: the stiffness mat-vec used to multiply the displacement vector of the P1
    space, whose ghosts are fewer than the columns of the assembled CSR matrix in parallel
    (owned rows also couple to nodes of cells that touch them only at a vertex or an edge,
    on the other rank); ``MatrixCSR.mult`` then read past the end of the array, and the
    column diverged (NaN or 1e249 within 200 steps) or drifted, depending on the memory.
    """
    world = MPI.COMM_WORLD
    if world.size == 1:
        pytest.skip("compares 2 ranks with one: runs under mpiexec -n 2 (test_two_ranks)")
    kw = CASES["square"]
    out = []
    for comm in (world, MPI.COMM_SELF):
        s = _solid(column_mesh("square", center=CENTER, comm=comm, **kw))
        x0, _ = s.surface_state()
        f = np.zeros_like(x0)
        f[:, 0] = 1.0  # N per surface node
        dt = 0.9 * s.stable_dt()
        for _ in range(200):
            s.apply_surface_forces(f)
            s.advance(dt)
        out.append(s.surface_state()[0] - x0)
    assert np.all(np.isfinite(out[0]))
    assert np.max(np.abs(out[0])) > 0.0
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-9 * np.max(np.abs(out[1])))


@pytest.mark.mpi
@pytest.mark.parametrize("section", list(CASES))
def test_ranks_agree(section):
    kw = CASES[section]
    world = MPI.COMM_WORLD
    par = column_mesh(section, center=CENTER, comm=world, **kw)
    ser = column_mesh(section, center=CENTER, comm=MPI.COMM_SELF, **kw)
    gp, gs = _geometry(par), _geometry(ser)
    assert gp[0] == gs[0] and gp[3] == gs[3] == gp[4] == gs[4]
    np.testing.assert_allclose(gp[1], gs[1], rtol=RTOL)
    for name in gs[2]:
        np.testing.assert_allclose(gp[2][name], gs[2][name], rtol=RTOL)
    if world.size > 1:  # create_mesh distributed rank 0's cells
        own = world.allgather(par.mesh.topology.index_map(3).size_local)
        assert min(own) > 0, own
    sp, ss = _solid(par), _solid(ser)
    assert np.array_equal(sp.surface().segments, ss.surface().segments)
    np.testing.assert_allclose(sp.surface_reference, ss.surface_reference, rtol=0, atol=1e-15)
    allx = world.allgather(sp.surface_reference)
    assert all(np.array_equal(allx[0], a) for a in allx)  # the same arrays on every rank


def test_two_ranks():
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    r = run_marked_mpi(__file__)
    assert "4 passed" in r.stdout


def test_surface_von_mises_of_a_uniform_axial_strain():
    """u_z = eps z on a free column: sigma_xx = sigma_yy = lambda eps, sigma_zz = (lambda +
    2 mu) eps, so von Mises = |sigma_zz - sigma_xx| = 2 mu eps at every surface node (a linear
    field: every cell's centre value is exact, so the nodal mean is too, to round-off)."""
    import solid_dolfinx as sd

    E, nu, eps = 3.1e9, 0.35, 1e-6
    tm = sd.column_mesh("square", center=(0.0, 0.0), size=0.12, height=0.3, element_size=0.04)
    solid = sd.ElasticSolid(
        tm, youngs_modulus=E, poisson_ratio=nu, density=1190.0, wetted=["outer"]
    )
    solid.set_state(displacement=lambda x: np.stack([0 * x[0], 0 * x[0], eps * x[2]]))
    vm = solid.surface_von_mises()
    mu = E / (2 * (1 + nu))
    assert vm.shape == (solid.surface().n_nodes,)
    assert np.allclose(vm, 2 * mu * eps, rtol=1e-9)
