"""Dilatational wave speed: the first mode of a bar in uniaxial strain.

A bar of length L, clamped at x = 0, free at x = L, with rollers on its sides (uniaxial strain)
starts from u_x = A sin(pi x / 2L). Its first frequency is omega = pi c_d / (2 L), so the
measured frequency gives the P-wave speed c = 2 L omega / pi. The discrete system (lumped
linear elements + central differences) has the exact frequency
omega_h = (2/dt) asin((c dt / h) sin(pi h / 4L)), second-order accurate in h.
"""

import dolfinx_solver  # noqa: F401

# isort: split

import numpy as np
import pytest
from mpi4py import MPI

from solid_dolfinx import ElasticSolid, box_mesh, dilatational_wave_speed

E, NU, RHO, L = 67.5e9, 0.34, 2700.0, 1.0
C_D = dilatational_wave_speed(E, NU, RHO)


def measured_frequency(n, dim, beta=0.9):
    h = L / n
    if dim == 2:
        tm = box_mesh([0, 0], [L, h], [n, 1], MPI.COMM_SELF)
        rollers = {"ymin": 1, "ymax": 1}
    else:
        tm = box_mesh([0, 0, 0], [L, h, h], [n, 1, 1], MPI.COMM_SELF)
        rollers = {"ymin": 1, "ymax": 1, "zmin": 2, "zmax": 2}
    s = ElasticSolid(
        tm,
        youngs_modulus=E,
        poisson_ratio=NU,
        density=RHO,
        wetted="xmax",
        clamped="xmin",
        rollers=rollers,
    )
    amp = 1e-6
    s.set_state(
        displacement=lambda x: np.stack(
            [amp * np.sin(np.pi * x[0] / (2 * L))] + [0 * x[0]] * (dim - 1)
        )
    )
    dt = beta * s.stable_dt()
    tip = [L] + [h / 2] * (dim - 1)
    u = [s.displacement_at(tip)[0]]
    while s.time < 2.2 * 4 * L / C_D:  # 2.2 periods
        s.advance(dt)
        u.append(s.displacement_at(tip)[0])
    u = np.asarray(u)
    # u^{n+1} + u^{n-1} = 2 cos(omega dt) u^n for one mode: least-squares estimate
    cos_phi = np.dot(u[2:] + u[:-2], u[1:-1]) / (2 * np.dot(u[1:-1], u[1:-1]))
    omega = np.arccos(cos_phi) / dt
    omega_h = 2 * C_D / h * np.sin(np.pi * h / (4 * L))
    omega_discrete = 2 / dt * np.arcsin(omega_h * dt / 2)
    # independent check: zero crossings
    sg = np.sign(u)
    i = np.flatnonzero(sg[:-1] * sg[1:] < 0)
    tc = (i + u[i] / (u[i] - u[i + 1])) * dt
    omega_zc = np.pi / np.mean(np.diff(tc))
    return omega, omega_discrete, omega_zc


@pytest.mark.parametrize("dim", [2, 3])
def test_wave_speed_and_convergence(dim):
    ns = np.array([4, 8, 16, 32])
    errs = []
    for n in ns:
        omega, omega_d, omega_zc = measured_frequency(n, dim)
        c = 2 * L * omega / np.pi
        err = abs(c / C_D - 1)
        errs.append(err)
        print(f"dim={dim} n={n}: c = {c:.3f} m/s (c_d = {C_D:.3f}), error {err:.3e}")
        assert omega == pytest.approx(omega_d, rel=1e-9)  # the scheme is exactly as designed
        assert omega_zc == pytest.approx(omega, rel=2e-3)
        assert err < 0.02
    slope = np.polyfit(np.log(1.0 / ns), np.log(errs), 1)[0]
    print(f"dim={dim}: convergence rate {slope:.3f}")
    assert 1.9 < slope < 2.1
