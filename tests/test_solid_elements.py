"""Element kernels: agreement with UFL, patch test, rigid modes, time-step bound."""

import dolfinx_solver  # noqa: F401

# isort: split

import numpy as np
import pytest
import ufl
from dolfinx import fem, la
from mpi4py import MPI

from solid_dolfinx import ElasticSolid, box_mesh
from solid_dolfinx import elements as el

E, NU, RHO = 67.5e9, 0.34, 2700.0


def _distorted_box(dim, n=3, amp=0.15, seed=1):
    lower, upper = [0.0] * dim, [1.0] * dim
    tm = box_mesh(lower, upper, [n] * dim, MPI.COMM_SELF)
    x = tm.mesh.geometry.x
    rng = np.random.default_rng(seed)
    interior = np.all((x[:, :dim] > 1e-9) & (x[:, :dim] < 1 - 1e-9), axis=1)
    x[interior, :dim] += amp / n * rng.uniform(-1, 1, size=(interior.sum(), dim))
    return tm


@pytest.mark.parametrize("dim", [2, 3])
def test_full_matches_ufl(dim):
    """The numpy 'full' element assembled into the CSR matrix equals the UFL bilinear form."""
    tm = _distorted_box(dim)
    s = ElasticSolid(
        tm,
        youngs_modulus=E,
        poisson_ratio=NU,
        density=RHO,
        wetted="xmax",
        clamped="xmin",
        formulation="full",
    )
    lam = E * NU / ((1 + NU) * (1 - 2 * NU))
    mu = E / (2 * (1 + NU))
    u, v = ufl.TrialFunction(s.V), ufl.TestFunction(s.V)

    def eps(w):
        return ufl.sym(ufl.grad(w))

    # 2-point Gauss per direction, as the numpy kernel (UFL would pick more on distorted cells)
    dx = ufl.dx(metadata={"quadrature_degree": 3})
    sig = lam * ufl.tr(eps(u)) * ufl.Identity(dim) + 2 * mu * eps(u)
    a = fem.form(ufl.inner(sig, eps(v)) * dx)
    A = fem.assemble_matrix(a, block_mode=la.BlockMode.expanded)
    A.scatter_reverse()
    assert np.allclose(s.K.to_dense(), A.to_dense(), rtol=0, atol=1e-10 * np.abs(A.data).max())


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("formulation", el.FORMULATIONS)
def test_patch_test_linear_field(dim, formulation):
    """A linear displacement gives zero interior nodal forces on a distorted mesh."""
    tm = _distorted_box(dim)
    s = ElasticSolid(
        tm,
        youngs_modulus=E,
        poisson_ratio=NU,
        density=RHO,
        wetted="xmax",
        formulation=formulation,
    )
    G = np.arange(1, dim * dim + 1, dtype=float).reshape(dim, dim) * 1e-3
    s.set_state(displacement=lambda x: G @ x[:dim])
    f = s._internal_force().reshape(-1, dim)
    X = s.X0[: s.n_own]
    interior = np.all((X > 1e-9) & (X < 1 - 1e-9), axis=1)
    assert interior.sum() > 0
    scale = np.abs(f).max()
    assert np.abs(f[interior]).max() < 1e-9 * scale


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("formulation", el.FORMULATIONS)
def test_single_element_has_only_rigid_zero_modes(dim, formulation):
    rng = np.random.default_rng(0)
    X = el._reference_nodes(dim) * np.array([0.3, 0.2, 0.1][:dim])
    X = X + 0.02 * rng.uniform(-1, 1, X.shape)
    K = el.element_stiffness(X[None], el.elasticity_matrix(E, NU, dim), formulation)[0]
    w = np.linalg.eigvalsh(K)
    nrigid = 3 if dim == 2 else 6
    assert np.all(w > -1e-9 * w.max())
    assert np.sum(w < 1e-9 * w.max()) == nrigid


@pytest.mark.parametrize("nu", [0.0, 0.34, 0.49])
@pytest.mark.parametrize("dims", [(0.025, 0.0125), (0.01, 0.01), (0.025, 0.025, 0.0125)])
def test_geometric_length_within_eigenvalue_bound(nu, dims):
    """For rectangles/boxes the geometric length never exceeds 2 c_d / omega_max."""
    dim = len(dims)
    X = (el._reference_nodes(dim) * np.array(dims))[None]
    cd = el.dilatational_wave_speed(E, nu, RHO)
    for form in el.FORMULATIONS:
        K = el.element_stiffness(X, el.elasticity_matrix(E, nu, dim), form)
        w = el.max_element_frequency(K, el.element_lumped_mass(X, RHO), dim)[0]
        assert el.characteristic_length(X)[0] <= 2 * cd / w * (1 + 1e-12)


def test_incompatible_modes_exact_in_pure_bending():
    """One rectangle in pure bending (nu = 0): the incompatible element has no shear lock."""
    a, b = 0.025, 0.0125
    X = (el._reference_nodes(2) * np.array([a, b]))[None]
    C = el.elasticity_matrix(E, 0.0, 2)
    # u = kappa x (y - b/2), v = -kappa x^2 / 2 : nodal values, strain energy exact = E I k^2 a / 2
    kappa = 1e-3
    xn, yn = X[0, :, 0], X[0, :, 1]
    d = np.stack([kappa * xn * (yn - b / 2), -kappa * xn**2 / 2], axis=1).ravel()
    exact = 0.5 * E * b**3 / 12 * kappa**2 * a
    for form, ratio in (("incompatible", 1.0), ("full", None)):
        K = el.element_stiffness(X, C, form)[0]
        U = 0.5 * d @ K @ d
        if ratio:
            assert U == pytest.approx(exact, rel=1e-10)
        else:
            assert U > 1.2 * exact  # shear locking: spurious shear energy
