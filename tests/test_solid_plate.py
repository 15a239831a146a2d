"""plate-pressure scene: the clamped plate settles to plate theory (2D and 3D slice)."""

import math

import numpy as np
import pytest

from coupling.protocols import SolidSolver, SurfaceTopology
from coupling.rigid import segment_normals
from fsi.params import ParameterError, resolve
from fsi.scene import Probe
from fsi.scenes import plate_pressure


def run_solid_only(scene):
    """The runner's solid-only loop: dt, forces, advance, sample."""
    solid = scene.solid
    hist = {"t": [], "step": []}
    for g in scene.gauges:
        for c in g.columns:
            hist[c] = []
    step = 0
    while solid.time < scene.t_end * (1 - 1e-12):
        dt = scene.dt_scale * solid.stable_dt()
        solid.apply_surface_forces(scene.external_forces(solid.time))
        solid.advance(dt)
        step += 1
        probe = Probe(t=solid.time, step=step, solid=solid)
        hist["t"].append(solid.time)
        hist["step"].append(step)
        for g in scene.gauges:
            for c, val in zip(g.columns, g.sample(probe), strict=True):
                hist[c].append(val)
    hist = {k: np.asarray(v) for k, v in hist.items()}
    return hist, scene.results(hist, scene)


def build(**over):
    return plate_pressure.build(resolve(plate_pressure.PARAMS, over))


def test_theory_value_matches_data_readme():
    w = plate_pressure.plate_theory_deflection(1.0, 0.05, 67.5e9, 0.34, 2700, 19620, 9.81)
    assert w == pytest.approx(-6.85e-5, rel=2e-3)


@pytest.mark.parametrize("dim", [2, 3])
def test_plate_settles_to_plate_theory(dim):
    scene = build(dim=dim)
    hist, res = run_solid_only(scene)
    print(
        f"dim={dim}: settled {res['deflection_mid']:.5e} m, theory {res['theory_deflection']:.5e}"
        f" m, relative error {res['relative_error']:+.4f}, steps {hist['step'][-1]}"
    )
    assert abs(res["relative_error"]) < 0.02
    # settled, not still ringing
    assert res["deflection_mid_spread_last20"] < 1e-3 * abs(res["theory_deflection"])
    # the static load is carried by the clamps: q L (x width in 3D)
    q = 19620 + 2700 * 9.81 * 0.05
    area = 1.0 if dim == 2 else 0.025
    R = scene.solid.reaction()
    assert R[-1] == pytest.approx(q * area, rel=1e-6)


def test_full_integration_locks():
    """The plain Q1 element is ~8 % too stiff at these element sizes (shear locking)."""
    scene = build(dim=2, formulation="full")
    _, res = run_solid_only(scene)
    assert -0.10 < res["relative_error"] < -0.05


def test_refined_plate_approaches_elasticity_with_shear():
    """Halving the cells moves the result toward plane-strain elasticity (Timoshenko)."""
    scene = build(dim=2, element_size_x=0.0125, element_size_y=0.00625)
    _, res = run_solid_only(scene)
    assert abs(res["relative_error_with_shear"]) < 0.015
    assert res["relative_error"] > 0.017  # moves away from Euler-Bernoulli, toward elasticity


def test_scene_is_protocol_and_surface_oriented():
    scene = build(dim=3)
    solid = scene.solid
    assert isinstance(solid, SolidSolver)
    # a look-alike that coupling's SurfaceTopology validates and accepts
    topo = SurfaceTopology(*solid.surface())
    assert topo.segments.shape == (40, 4)
    x, v = solid.surface_state()
    assert x.shape == (topo.n_nodes, 3) and v.shape == x.shape
    n = segment_normals(x, topo.segments)
    assert np.allclose(n, [0, 0, 1])
    # segment masses share out the surface nodes' masses
    assert topo.segment_mass.sum() == pytest.approx(solid.surface_node_mass.sum())
    f = scene.external_forces(0.0)
    assert f.sum(axis=0) == pytest.approx([0, 0, -19620 * 0.025])
    with pytest.raises(ValueError, match="shape"):
        solid.apply_surface_forces(np.zeros((3, 3)))


def test_2d_surface_orientation_and_mass():
    scene = build(dim=2)
    solid = scene.solid
    topo = solid.surface()
    x, _ = solid.surface_state()
    assert topo.segments.shape == (40, 2)
    assert np.allclose(segment_normals(x, topo.segments), [0, 1])
    assert solid.stable_dt() == pytest.approx(
        0.025 * 0.0125 / math.hypot(0.025, 0.0125) / solid.wave_speed
    )


def test_scene_parameter_errors():
    with pytest.raises(ParameterError, match="poisson_ratio"):
        resolve(plate_pressure.PARAMS, {"poisson_ratio": 0.5})
    with pytest.raises(ParameterError, match="dim"):
        resolve(plate_pressure.PARAMS, {"dim": 1})
    with pytest.raises(ParameterError, match="element_size_y"):
        build(element_size_y=0.1)
