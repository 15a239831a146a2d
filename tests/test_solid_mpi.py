"""The elastic solid gives the same answer on 1 and 2 MPI ranks.

``test_ranks_agree`` (marked mpi) runs the plate on COMM_WORLD and the same plate on
COMM_SELF on each rank, and compares deflection histories, surface arrays, reactions and
energies; it skips itself on one rank, where the two communicators coincide.
``test_two_ranks`` launches it under ``mpiexec -n 2`` so that the default pytest run covers
the parallel path (and checks that both cases ran there, not skipped).
"""

from pathlib import Path

import dolfinx_solver  # noqa: F401

# isort: split

import numpy as np
import pytest
from _mpi import run_marked_mpi
from mpi4py import MPI


def _run(comm, dim, steps, output=None):
    from coupling.rigid import pressure_forces
    from solid_dolfinx import ElasticSolid, plate_mesh

    width = None if dim == 2 else 0.05
    tm = plate_mesh(1.0, 0.05, 0.025, 0.0125, width=width, comm=comm)
    s = ElasticSolid(
        tm,
        youngs_modulus=67.5e9,
        poisson_ratio=0.34,
        density=2700.0,
        wetted="top",
        clamped=["left", "right"],
        rollers=None if dim == 2 else {"front": 1, "back": 1},
        gravity=[0.0, -9.81] if dim == 2 else [0.0, 0.0, -9.81],
        damping=3000.0,
        output=output,
    )
    topo = s.surface()
    x0, _ = s.surface_state()
    f = pressure_forces(x0, topo.segments, 19620.0)
    mid = [0.5, 0.025] if dim == 2 else [0.5, 0.025, 0.025]
    dt = 0.9 * s.stable_dt()
    hist = []
    for i in range(steps):
        s.apply_surface_forces(f)
        s.advance(dt)
        hist.append(s.deflection_at(mid))
        if output is not None and i in (0, steps - 1):
            s.write_fields()
    s.close()
    x, v = s.surface_state()
    return {
        "hist": np.asarray(hist),
        "segments": topo.segments,
        "segment_mass": topo.segment_mass,
        "x": x,
        "v": v,
        "reaction": s.reaction(),
        "energies": np.array(list(s.energies().values())),
        "stable_dt": s.stable_dt(),
        "mass": s.total_mass(),
    }


@pytest.mark.mpi
@pytest.mark.parametrize("dim", [2, 3])
def test_ranks_agree(dim, tmp_path):
    """Runs only under ``mpiexec -n 2`` (``test_two_ranks`` launches it): with one rank,
    COMM_WORLD and COMM_SELF are the same communicator and the comparison could not fail."""
    world = MPI.COMM_WORLD
    if world.size < 2:
        pytest.skip("compares COMM_WORLD with COMM_SELF: needs >= 2 ranks (see test_two_ranks)")
    out = tmp_path / "plate.xdmf"
    par = _run(world, dim, 800, output=out)
    ser = _run(MPI.COMM_SELF, dim, 800)
    assert np.array_equal(par["segments"], ser["segments"])
    for key in ("segment_mass", "x", "stable_dt", "mass"):
        np.testing.assert_allclose(par[key], ser[key], rtol=1e-12)
    scale = np.abs(ser["hist"]).max()
    np.testing.assert_allclose(par["hist"], ser["hist"], rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(par["v"], ser["v"], rtol=0, atol=1e-9 * np.abs(ser["v"]).max())
    np.testing.assert_allclose(par["reaction"], ser["reaction"], rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(par["energies"], ser["energies"], rtol=1e-9, atol=1e-15)
    # every rank sees the same arrays
    for key in ("hist", "x", "v", "segment_mass"):
        allv = world.allgather(par[key])
        assert all(np.array_equal(allv[0], a) for a in allv)
    out0 = Path(world.bcast(str(out), root=0))
    if world.rank == 0:
        assert out0.is_file() and out0.with_suffix(".h5").is_file()
    if world.rank == 0:
        print(
            f"ranks={world.size} dim={dim}: deflection {par['hist'][-1]:.12e} "
            f"serial {ser['hist'][-1]:.12e}"
        )


def test_two_ranks():
    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    r = run_marked_mpi(__file__)
    assert "2 passed" in r.stdout and "skipped" not in r.stdout
    assert r.stdout.count("ranks=2 dim=") == 2  # rank 0 printed both comparisons
