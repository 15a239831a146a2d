"""Tests of fluid_sph.kernels: normalisation (eqs 3-5 in 2D and 3D), gradients, shapes."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from fluid_sph.kernels import (
    KERNELS,
    SUPPORT,
    dshape,
    grad_w,
    kernel_id,
    shape,
    sigma,
    w,
)

#: the pieces of each kernel shape (polynomial between consecutive breakpoints), in units of h
BREAKS = {"cubic": (0.0, 1.0, 2.0), "quartic": (0.0, 0.5, 1.5, 2.5), "wendland": (0.0, 2.0)}

CASES = [(k, d) for k in KERNELS for d in (2, 3)]


def radial_integral(kernel: str, dim: int, h: float) -> float:
    """int W(r, h) d^dim r over the support, exact for the piecewise polynomial shapes.

    Gauss-Legendre with 10 nodes per polynomial piece integrates f(r/h) r^(dim-1) (degree
    <= 7) exactly; the nodes never sit on a breakpoint.
    """
    nodes, weights = np.polynomial.legendre.leggauss(10)
    area = (
        2.0 * math.pi if dim == 2 else 4.0 * math.pi
    )  # circumference / surface of the unit sphere
    total = 0.0
    br = BREAKS[kernel]
    for a, b in zip(br[:-1], br[1:], strict=True):
        r = h * (0.5 * (b - a) * nodes + 0.5 * (a + b))
        total += 0.5 * h * (b - a) * np.sum(weights * w(r, h, kernel, dim) * area * r ** (dim - 1))
    return float(total)


@pytest.mark.parametrize(("kernel", "dim"), CASES)
@pytest.mark.parametrize("h", [1.0, 0.013, 2.7])
def test_normalisation_exact_quadrature(kernel, dim, h):
    assert radial_integral(kernel, dim, h) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize(("kernel", "dim"), CASES)
def test_normalisation_trapezoid_fine_grid(kernel, dim):
    # independent check of the constants with a plain fine-grid trapezoid rule
    h = 0.02
    k = kernel_id(kernel)
    r = np.linspace(0.0, SUPPORT[k] * h, 20_001)
    area = 2.0 * math.pi if dim == 2 else 4.0 * math.pi
    f = np.array([shape(k, xi) for xi in r / h])
    integrand = sigma(k, dim) / h**dim * f * area * r ** (dim - 1)
    assert np.trapezoid(integrand, r) == pytest.approx(1.0, abs=1e-6)


def fourier_transform(kernel: str, dim: int, h: float, ks: np.ndarray) -> np.ndarray:
    """W^(k) = int W(r) exp(-i k.x) d^dim x for wave numbers ks (1/m), by radial quadrature.

    2D: int W(r) J0(k r) 2 pi r dr, with J0(x) = (1/pi) int_0^pi cos(x sin t) dt by the
    midpoint rule (exponentially accurate for this periodic integrand while 256 > x / 2).
    3D: int W(r) sin(k r)/(k r) 4 pi r^2 dr. Gauss-Legendre, 120 nodes per polynomial piece.
    """
    nodes, weights = np.polynomial.legendre.leggauss(120)
    br = BREAKS[kernel]
    pieces = list(zip(br[:-1], br[1:], strict=False))
    r = np.concatenate([h * (0.5 * (b - a) * nodes + 0.5 * (a + b)) for a, b in pieces])
    wq = np.concatenate([0.5 * h * (b - a) * weights for a, b in pieces])
    wr = w(r, h, kernel, dim) * wq
    kr = np.multiply.outer(ks, r)
    if dim == 2:
        t = (np.arange(256) + 0.5) * math.pi / 256
        j0 = np.cos(kr[..., None] * np.sin(t)).mean(axis=-1)
        return (j0 * 2.0 * math.pi * r * wr).sum(axis=-1)
    return (np.sinc(kr / math.pi) * 4.0 * math.pi * r**2 * wr).sum(axis=-1)


@pytest.mark.parametrize(("kernel", "dim"), CASES)
def test_lattice_sum_against_poisson_summation(kernel, dim):
    """sum_j W(x_j - x0) dp^dim over a regular lattice at h = 1.3 dp.

    By the Poisson summation formula the lattice sum is sum_G W^(G) cos(G.x0) over the
    reciprocal lattice G = (2 pi / dp) n, n in Z^dim; the G = 0 term is the normalisation
    (1), so the sum's departure from 1 is predicted by the kernel's Fourier transform at
    G != 0 (computed here independently of the lattice, see ``fourier_transform``). We keep
    |n_i| <= 4 (2D) or 3 (3D); going one shell further moves the prediction by < 6e-5 for
    every kernel, so the sum must match the prediction within 2e-4. A normalisation constant
    off by 1 % moves the sum by 1e-2: 50 times this tolerance.
    """
    dp = 0.01
    h = 1.3 * dp
    n = int(math.ceil(SUPPORT[kernel_id(kernel)] * 1.3)) + 1
    g = np.arange(-n, n + 1) * dp
    pts = np.array(list(itertools.product(g, repeat=dim)))
    nmax = 4 if dim == 2 else 3
    nvec = np.array([v for v in itertools.product(range(-nmax, nmax + 1), repeat=dim) if any(v)])
    big_g = 2.0 * math.pi / dp * nvec
    norms, inv = np.unique(np.round(np.linalg.norm(big_g, axis=1), 6), return_inverse=True)
    w_hat = fourier_transform(kernel, dim, h, norms)[inv]
    for off in (np.zeros(dim), np.full(dim, 0.3 * dp)):  # a lattice point and an off-lattice one
        r = np.linalg.norm(pts - off, axis=1)
        total = float(np.sum(w(r, h, kernel, dim)) * dp**dim)
        predicted = 1.0 + float(np.sum(w_hat * np.cos(big_g @ off)))
        assert total == pytest.approx(predicted, abs=2e-4), (kernel, dim, off, total)
        # and the bound the aliasing terms set on the error: |sum - 1| <= sum_G |W^(G)|
        assert abs(total - 1.0) <= float(np.sum(np.abs(w_hat))) + 2e-4


def test_documented_constants():
    assert sigma(0, 3) == pytest.approx(1.0 / math.pi)
    assert sigma(0, 2) == pytest.approx(10.0 / (7.0 * math.pi))
    assert sigma(2, 3) == pytest.approx(21.0 / (256.0 * math.pi))
    assert sigma(2, 3) == pytest.approx(7.0 / (85.336 * math.pi), rel=1e-4)  # eq 5 as printed
    assert list(SUPPORT) == [2.0, 2.5, 2.0]


@pytest.mark.parametrize(("kernel", "dim"), CASES)
def test_gradient_antisymmetric(kernel, dim):
    rng = np.random.default_rng(7)
    h = 0.013
    xi = rng.uniform(0.0, 0.05, (200, dim))
    xj = xi + rng.uniform(-2.6 * h, 2.6 * h, (200, dim))
    gi = grad_w(xi - xj, h, kernel)  # grad_i W_ij
    gj = grad_w(xj - xi, h, kernel)  # grad_j W_ji
    np.testing.assert_array_equal(gi, -gj)
    assert np.any(gi != 0.0)


@pytest.mark.parametrize(("kernel", "dim"), CASES)
def test_gradient_matches_finite_difference_of_w(kernel, dim):
    rng = np.random.default_rng(11)
    h = 0.013
    kappa = SUPPORT[kernel_id(kernel)]
    # random separations inside the support, away from the breakpoints and from r = 0
    dirs = rng.normal(size=(300, dim))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    q = rng.uniform(0.05, kappa - 0.02, 300)
    br = np.array(BREAKS[kernel])
    q = q[np.min(np.abs(q[:, None] - br[None, :]), axis=1) > 0.01]
    dx = dirs[: q.size] * (q * h)[:, None]
    g = grad_w(dx, h, kernel)
    eps = 1e-6 * h
    fd = np.empty_like(dx)
    for d in range(dim):
        e = np.zeros(dim)
        e[d] = eps
        wp = w(np.linalg.norm(dx + e, axis=1), h, kernel, dim)
        wm = w(np.linalg.norm(dx - e, axis=1), h, kernel, dim)
        fd[:, d] = (wp - wm) / (2 * eps)
    scale = np.abs(g).max()
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7 * scale)


@pytest.mark.parametrize(("kernel", "dim"), CASES)
def test_gradient_zero_outside_support_and_at_origin(kernel, dim):
    h = 0.013
    kappa = SUPPORT[kernel_id(kernel)]
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(50, dim))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    r = h * np.concatenate([[kappa], rng.uniform(kappa, 5 * kappa, 49)])
    out = grad_w(dirs * r[:, None], h, kernel)
    np.testing.assert_array_equal(out, 0.0)
    assert np.all(w(r, h, kernel, dim) == 0.0)
    np.testing.assert_array_equal(grad_w(np.zeros((1, dim)), h, kernel), 0.0)
    # just inside the support the gradient points from j to i's side: grad_i W . x_ij < 0
    inside = grad_w(dirs[:5] * 0.9 * kappa * h, h, kernel)
    assert np.all(np.sum(inside * dirs[:5], axis=1) < 0.0)


@pytest.mark.parametrize("kernel", KERNELS)
def test_dshape_is_derivative_of_shape(kernel):
    k = kernel_id(kernel)
    kappa = SUPPORT[k]
    br = np.array(BREAKS[kernel])
    xi = np.linspace(0.001, kappa + 0.5, 3001)
    xi = xi[np.min(np.abs(xi[:, None] - br[None, :]), axis=1) > 1e-3]
    eps = 1e-6
    fd = np.array([(shape(k, x + eps) - shape(k, x - eps)) / (2 * eps) for x in xi])
    d = np.array([dshape(k, x) for x in xi])
    np.testing.assert_allclose(d, fd, rtol=1e-6, atol=1e-8)
    assert np.all(d <= 1e-15)  # monotone decreasing shapes
    assert dshape(k, kappa + 0.1) == 0.0 and shape(k, kappa + 0.1) == 0.0


@pytest.mark.parametrize("kernel", KERNELS)
def test_shape_and_derivative_continuous_at_breakpoints(kernel):
    k = kernel_id(kernel)
    for b in BREAKS[kernel][1:]:
        lo, hi = b - 1e-9, b + 1e-9
        assert shape(k, lo) == pytest.approx(shape(k, hi), abs=1e-7)
        assert dshape(k, lo) == pytest.approx(dshape(k, hi), abs=1e-7)
    assert shape(k, SUPPORT[k]) == pytest.approx(0.0, abs=1e-15)
    assert dshape(k, 0.0) == 0.0  # smooth maximum at the origin


def test_bad_kernel_and_dim():
    with pytest.raises(
        ValueError, match=r"kernel = 'gauss' is not one of cubic, quartic, wendland"
    ):
        kernel_id("gauss")
    with pytest.raises(ValueError, match="dim = 4"):
        sigma(0, 4)
    with pytest.raises(ValueError, match="kernel"):
        w(np.array([0.1]), 1.0, kernel="spline")
