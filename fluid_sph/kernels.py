"""Smoothing kernels W(r, h) of eqs 3-5, normalised to unit integral in 2D and 3D.

Each kernel is W(r, h) = sigma_d / h^d * f(xi), xi = r / h, with compact support
xi <= kappa (kappa = 2 for cubic and Wendland, 2.5 for the quartic).

The paper prints the 3D constants only, and for the quartic (eq 4) a constant 1/pi that
does not normalise it; the constants below make every kernel integrate to one
(``tests/test_kernels.py`` checks them by quadrature):

=========  ================  =================
kernel     sigma_2 (2D)      sigma_3 (3D)
=========  ================  =================
cubic      10 / (7 pi)       1 / pi            (eq 3 as printed)
quartic    96 / (1199 pi)    1 / (20 pi)       (M5 spline, eq 4)
wendland   7 / (64 pi)       21 / (256 pi)     (eq 5: 7/(85.336 pi) = 21/(256 pi))
=========  ================  =================

2D constants from sigma_2 = 1 / (2 pi int_0^kappa f(xi) xi dxi), 3D from
sigma_3 = 1 / (4 pi int_0^kappa f(xi) xi^2 dxi).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

KERNELS = ("cubic", "quartic", "wendland")
CUBIC, QUARTIC, WENDLAND = 0, 1, 2

#: support radius in units of h, indexed by kernel id
SUPPORT = np.array([2.0, 2.5, 2.0])

#: normalisation sigma_d, [kernel id, d - 2]
_SIGMA = np.array(
    [
        [10.0 / (7.0 * math.pi), 1.0 / math.pi],
        [96.0 / (1199.0 * math.pi), 1.0 / (20.0 * math.pi)],
        [7.0 / (64.0 * math.pi), 21.0 / (256.0 * math.pi)],
    ]
)


def kernel_id(name: str) -> int:
    """Kernel id from its name; ValueError naming the allowed values otherwise."""
    if name not in KERNELS:
        raise ValueError(f"kernel = {name!r} is not one of {', '.join(KERNELS)}")
    return KERNELS.index(name)


def sigma(kernel: int, dim: int) -> float:
    """Normalisation constant sigma_d of kernel id ``kernel`` in ``dim`` dimensions."""
    if dim not in (2, 3):
        raise ValueError(f"dim = {dim} is not 2 or 3")
    return float(_SIGMA[kernel, dim - 2])


@njit(cache=True)
def shape(kernel, xi):
    """Dimensionless kernel shape f(xi) of eqs 3-5 (before normalisation)."""
    if kernel == CUBIC:  # eq 3
        if xi <= 1.0:
            return 1.0 - 1.5 * xi * xi + 0.75 * xi * xi * xi
        if xi <= 2.0:
            t = 2.0 - xi
            return 0.25 * t * t * t
        return 0.0
    if kernel == QUARTIC:  # eq 4
        if xi > 2.5:
            return 0.0
        t = 2.5 - xi
        f = t * t * t * t
        if xi <= 1.5:
            t = 1.5 - xi
            f -= 5.0 * t * t * t * t
        if xi <= 0.5:
            t = 0.5 - xi
            f += 10.0 * t * t * t * t
        return f
    # Wendland C2, eq 5
    if xi >= 2.0:
        return 0.0
    t = 2.0 - xi
    return t * t * t * t * (1.0 + 2.0 * xi)


@njit(cache=True)
def dshape(kernel, xi):
    """Derivative df/dxi of the kernel shape (<= 0 on the support)."""
    if kernel == CUBIC:
        if xi <= 1.0:
            return -3.0 * xi + 2.25 * xi * xi
        if xi <= 2.0:
            t = 2.0 - xi
            return -0.75 * t * t
        return 0.0
    if kernel == QUARTIC:
        if xi > 2.5:
            return 0.0
        t = 2.5 - xi
        d = -4.0 * t * t * t
        if xi <= 1.5:
            t = 1.5 - xi
            d += 20.0 * t * t * t
        if xi <= 0.5:
            t = 0.5 - xi
            d -= 40.0 * t * t * t
        return d
    if xi >= 2.0:
        return 0.0
    t = 2.0 - xi
    return -10.0 * xi * t * t * t


def w(r: np.ndarray, h: float, kernel: str = "cubic", dim: int = 3) -> np.ndarray:
    """Kernel value W(r, h) in 1/m^dim for distances r (any shape, m)."""
    k = kernel_id(kernel)
    r = np.asarray(r, dtype=np.float64)
    out = np.array([shape(k, xi) for xi in (r / h).ravel()]).reshape(r.shape)
    return sigma(k, dim) / h**dim * out


def grad_w(dx: np.ndarray, h: float, kernel: str = "cubic") -> np.ndarray:
    """Gradient of W with respect to x_i for separations dx = x_i - x_j, shape (n, dim), in 1/m^(dim+1)."""
    k = kernel_id(kernel)
    dx = np.atleast_2d(np.asarray(dx, dtype=np.float64))
    dim = dx.shape[1]
    r = np.linalg.norm(dx, axis=1)
    d = np.array([dshape(k, xi) for xi in r / h])
    with np.errstate(invalid="ignore", divide="ignore"):
        fac = np.where(r > 0.0, d / np.where(r > 0, r, 1.0), 0.0)
    return (sigma(k, dim) / h ** (dim + 1) * fac)[:, None] * dx
