"""Undamped energy balance: kinetic + strain - external work stays constant."""

import numpy as np
import pytest

from coupling.rigid import pressure_forces
from solid_dolfinx import ElasticSolid, plate_mesh


@pytest.mark.parametrize("formulation", ["incompatible", "full"])
def test_energy_drift_10000_steps(formulation):
    tm = plate_mesh(1.0, 0.05, 0.025, 0.0125)
    s = ElasticSolid(
        tm,
        youngs_modulus=67.5e9,
        poisson_ratio=0.34,
        density=2700.0,
        wetted="top",
        clamped=["left", "right"],
        gravity=[0.0, -9.81],
        formulation=formulation,
    )
    x, _ = s.surface_state()
    s.apply_surface_forces(pressure_forces(x, s.surface().segments, 19620.0))
    dt = 0.9 * s.stable_dt()
    total, scale = [], []
    for i in range(10_000):
        s.advance(dt)
        if i % 20 == 19:
            e = s.energies()
            total.append(e["total"])
            scale.append(e["kinetic"] + e["strain"])
    drift = np.max(np.abs(np.asarray(total) - 0.0)) / np.max(scale)
    print(f"{formulation}: max |K + U - W| / max(K + U) over 10000 steps = {drift:.2e}")
    assert drift < 1e-3
    assert s.external_work() > 0
