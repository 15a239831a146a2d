"""Element kernels for bilinear quadrilaterals (Q4) and trilinear hexahedra (H8), in numpy.

These are free functions on numpy arrays, vectorised over cells. Nodes are in the basix/DOLFINx
reference ordering (tensor-product: node ``i`` sits at reference coordinate ``X_d = (i >> d) & 1``
on ``[0, 1]^dim``), and element dofs are node-major, component-minor (dof ``dim * a + k`` is
component ``k`` of node ``a``), the layout of a blocked DOLFINx vector P1 space.

Two stiffness formulations:

* ``"full"``: the standard isoparametric element, 2x2 (2x2x2) Gauss quadrature. It equals
  what UFL assembles for the same form with 2 Gauss points per direction, but it *locks in
  bending*: a Q4 cannot represent the shear-free bending field of a beam, so a spurious shear
  strain stiffens it (the clamped plate of the hydrostatic benchmark comes out 7.8 % too stiff at
  0.025 x 0.0125 m cells).
* ``"incompatible"`` (default): the P1 element enriched with the internal incompatible modes
  ``4 X_d (1 - X_d)`` of Wilson et al. (1973) in the form of Taylor, Beresford and Wilson (1976)
  (QM6 in 2D, the 9-mode hexahedron in 3D; the elements Abaqus calls CPE4I / C3D8I). The mode
  gradients use the centre Jacobian scaled by ``det J0 / det J`` so that the element passes the
  patch test on any convex shape; the modes carry no mass and are condensed out statically, so
  the global unknowns are still the nodal P1 displacements. The element is exact in pure bending
  on rectangles (no shear locking; tested) and less prone to Poisson locking.

Stiffness matrices are in N/m (3D) or N/m per unit depth (2D plane strain); masses in kg (3D)
or kg/m (2D).
"""

from __future__ import annotations

import numpy as np

FORMULATIONS = ("incompatible", "full")


def _check_dim(dim: int) -> None:
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim}")


def elasticity_matrix(E: float, nu: float, dim: int) -> np.ndarray:
    """Isotropic linear-elastic matrix in Voigt form (engineering shear strains).

    Args:
        E: Young's modulus, Pa. nu: Poisson ratio.
        dim: 2 (plane strain) or 3.

    Returns:
        (3, 3) in 2D for (e_xx, e_yy, g_xy), (6, 6) in 3D for
        (e_xx, e_yy, e_zz, g_yz, g_xz, g_xy); Pa.
    """
    _check_dim(dim)
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    n = 3 if dim == 2 else 6
    C = np.zeros((n, n))
    C[:dim, :dim] = lam
    C[np.arange(dim), np.arange(dim)] = lam + 2.0 * mu
    C[np.arange(dim, n), np.arange(dim, n)] = mu
    return C


def dilatational_wave_speed(E: float, nu: float, rho: float) -> float:
    """c_d = sqrt(E (1 - nu) / (rho (1 + nu) (1 - 2 nu))) in m/s (P-wave; plane strain in 2D)."""
    return float(np.sqrt(E * (1.0 - nu) / (rho * (1.0 + nu) * (1.0 - 2.0 * nu))))


def _reference_nodes(dim: int) -> np.ndarray:
    """(2**dim, dim) reference node coordinates on [0, 1]^dim, basix ordering."""
    i = np.arange(2**dim)
    return np.stack([(i >> d) & 1 for d in range(dim)], axis=1).astype(np.float64)


def shape_functions(X: np.ndarray, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Multilinear shape functions and their reference gradients.

    Args:
        X: (q, dim) reference points on [0, 1]^dim.

    Returns:
        N: (q, n) values; dN: (q, n, dim) gradients d N / d X, with n = 2**dim.
    """
    Xn = _reference_nodes(dim)  # (n, dim)
    # factor f[q, a, d] = X_d if node a has X_d = 1 else 1 - X_d
    f = np.where(Xn[None, :, :] > 0.5, X[:, None, :], 1.0 - X[:, None, :])
    df = np.where(Xn[None, :, :] > 0.5, 1.0, -1.0) * np.ones_like(f)
    N = np.prod(f, axis=2)
    dN = np.empty(f.shape)
    for d in range(dim):
        others = np.prod(np.delete(f, d, axis=2), axis=2) if dim > 1 else 1.0
        dN[:, :, d] = df[:, :, d] * others
    return N, dN


def gauss_points(dim: int, order: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Tensor Gauss-Legendre rule on [0, 1]^dim.

    Returns:
        X: (q, dim) points; w: (q,) weights (they sum to 1).
    """
    if order == 1:
        p1, w1 = np.array([0.5]), np.array([1.0])
    elif order == 2:
        a = 0.5 / np.sqrt(3.0)
        p1, w1 = np.array([0.5 - a, 0.5 + a]), np.array([0.5, 0.5])
    else:
        raise ValueError(f"order must be 1 or 2, got {order}")
    grids = np.meshgrid(*([p1] * dim), indexing="ij")
    wg = np.meshgrid(*([w1] * dim), indexing="ij")
    # basix-like ordering: first coordinate fastest
    X = np.stack([g.ravel(order="F") for g in grids], axis=1)
    w = np.prod(np.stack([g.ravel(order="F") for g in wg], axis=1), axis=1)
    return X, w


def _jacobians(coords: np.ndarray, dN: np.ndarray) -> np.ndarray:
    """J[c, q, i, j] = d x_i / d X_j for coords (c, n, dim) and dN (q, n, dim)."""
    return np.einsum("cai,qaj->cqij", coords, dN)


def strain_operator(dNdx: np.ndarray) -> np.ndarray:
    """Voigt strain-displacement matrices B.

    Args:
        dNdx: (..., n, dim) physical gradients of n scalar functions.

    Returns:
        (..., s, n * dim) with s = 3 (2D) or 6 (3D); columns node-major, component-minor.
    """
    dim = dNdx.shape[-1]
    n = dNdx.shape[-2]
    lead = dNdx.shape[:-2]
    s = 3 if dim == 2 else 6
    B = np.zeros((*lead, s, n, dim))
    g = dNdx
    for k in range(dim):
        B[..., k, :, k] = g[..., :, k]
    if dim == 2:
        B[..., 2, :, 0] = g[..., :, 1]
        B[..., 2, :, 1] = g[..., :, 0]
    else:
        # g_yz, g_xz, g_xy
        B[..., 3, :, 1] = g[..., :, 2]
        B[..., 3, :, 2] = g[..., :, 1]
        B[..., 4, :, 0] = g[..., :, 2]
        B[..., 4, :, 2] = g[..., :, 0]
        B[..., 5, :, 0] = g[..., :, 1]
        B[..., 5, :, 1] = g[..., :, 0]
    return B.reshape(*lead, s, n * dim)


def check_cells(coords: np.ndarray) -> np.ndarray:
    """Jacobian determinants at the cell corners; raises if a cell is degenerate or tangled.

    A cell may be mirrored (DOLFINx's built-in meshes have det J < 0), but det J must keep
    one sign over the cell and stay away from zero.

    Args:
        coords: (c, n, dim) cell node coordinates, m.

    Returns:
        (c, n) det J at the corners.
    """
    dim = coords.shape[2]
    _, dN = shape_functions(_reference_nodes(dim), dim)
    detJ = np.linalg.det(_jacobians(coords, dN))
    if detJ.size:
        scale = np.max(np.abs(detJ), axis=1, keepdims=True)
        s = np.sign(detJ[:, :1])
        bad = np.any(s * detJ <= 1e-12 * scale, axis=1)
        if np.any(bad):
            c = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"cell {c} is degenerate or tangled (corner det J = {detJ[c].tolist()}); "
                "check the mesh"
            )
    return detJ


def element_stiffness(
    coords: np.ndarray, C: np.ndarray, formulation: str = "incompatible"
) -> np.ndarray:
    """Element stiffness matrices.

    Args:
        coords: (c, n, dim) node coordinates, m (n = 4 quads, 8 hexahedra; basix ordering).
        C: Voigt elasticity matrix from :func:`elasticity_matrix`, Pa.
        formulation: "incompatible" (Q4/H8 with condensed incompatible modes) or "full".

    Returns:
        (c, n * dim, n * dim) symmetric matrices, N/m (per unit depth in 2D).
    """
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation = {formulation!r}; allowed: {', '.join(FORMULATIONS)}")
    nc, n, dim = coords.shape
    X, w = gauss_points(dim)
    _, dN = shape_functions(X, dim)
    J = _jacobians(coords, dN)  # (c, q, dim, dim)
    detJ = np.linalg.det(J)
    Jinv = np.linalg.inv(J)
    wdet = np.abs(detJ) * w[None, :]
    dNdx = np.einsum("qaj,cqji->cqai", dN, Jinv)
    B = strain_operator(dNdx)  # (c, q, s, n*dim)
    Kuu = _weighted_gram(B, C @ B, wdet)
    if formulation == "full":
        return 0.5 * (Kuu + Kuu.transpose(0, 2, 1))
    # incompatible modes P_d = 4 X_d (1 - X_d), d P_d / d X_d = 4 (1 - 2 X_d)
    dP = np.zeros((X.shape[0], dim, dim))
    for d in range(dim):
        dP[:, d, d] = 4.0 * (1.0 - 2.0 * X[:, d])
    Xc = np.full((1, dim), 0.5)
    _, dNc = shape_functions(Xc, dim)
    J0 = _jacobians(coords, dNc)[:, 0]  # (c, dim, dim)
    det0 = np.linalg.det(J0)
    J0inv = np.linalg.inv(J0)
    dPdx = np.einsum("qaj,cji->cqai", dP, J0inv) * (det0[:, None] / detJ)[:, :, None, None]
    G = strain_operator(dPdx)  # (c, q, s, dim*dim)
    CG = C @ G
    Kua = _weighted_gram(B, CG, wdet)
    Kaa = _weighted_gram(G, CG, wdet)
    K = Kuu - Kua @ np.linalg.solve(Kaa, Kua.transpose(0, 2, 1))
    return 0.5 * (K + K.transpose(0, 2, 1))


def _weighted_gram(A: np.ndarray, B: np.ndarray, w: np.ndarray) -> np.ndarray:
    """sum_q w[c, q] A[c, q]^T B[c, q] for A (c, q, s, i), B (c, q, s, j) -> (c, i, j)."""
    c, q, s, i = A.shape
    Aw = (A * w[:, :, None, None]).reshape(c, q * s, i)
    return Aw.transpose(0, 2, 1) @ B.reshape(c, q * s, B.shape[-1])


def element_lumped_mass(coords: np.ndarray, rho: float) -> np.ndarray:
    """Row-sum lumped mass: m_a = integral of rho N_a over the cell.

    Args:
        coords: (c, n, dim) node coordinates, m. rho: density, kg/m^3.

    Returns:
        (c, n) nodal masses, kg (kg/m in 2D). Exact for multilinear cells (2-point Gauss).
    """
    dim = coords.shape[2]
    X, w = gauss_points(dim)
    N, dN = shape_functions(X, dim)
    detJ = np.abs(np.linalg.det(_jacobians(coords, dN)))
    return rho * np.einsum("cq,q,qa->ca", detJ, w, N)


def cell_volumes(coords: np.ndarray) -> np.ndarray:
    """(c,) cell areas (2D, m^2) or volumes (3D, m^3)."""
    dim = coords.shape[2]
    X, w = gauss_points(dim)
    _, dN = shape_functions(X, dim)
    return np.einsum("cq,q->c", np.abs(np.linalg.det(_jacobians(coords, dN))), w)


def _faces(dim: int) -> list[list[int]]:
    """Cyclic node lists of the cell's facets (edges in 2D, faces in 3D), basix numbering."""
    if dim == 2:
        return [[0, 1], [1, 3], [3, 2], [2, 0]]
    return [
        [0, 1, 3, 2],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 3, 7, 5],
    ]


def characteristic_length(coords: np.ndarray) -> np.ndarray:
    """Geometric characteristic length of each cell, m.

    2D: area / longest diagonal. 3D: volume / sqrt(sum over the three pairs of opposite faces
    of the larger face area squared). For a rectangle or box with sides h_i both equal
    ``1 / sqrt(sum 1 / h_i^2)``, which is never larger than the element eigenvalue length
    ``2 c_d / omega_max`` of either formulation (checked for nu in [0, 0.49] by the tests).

    Args:
        coords: (c, n, dim) node coordinates, m.

    Returns:
        (c,) lengths, m.
    """
    dim = coords.shape[2]
    vol = cell_volumes(coords)
    if dim == 2:
        d1 = np.linalg.norm(coords[:, 3] - coords[:, 0], axis=1)
        d2 = np.linalg.norm(coords[:, 2] - coords[:, 1], axis=1)
        return vol / np.maximum(d1, d2)
    # 3D: volume / sqrt(sum of squared face areas of the three face pairs), which equals
    # 1/sqrt(1/a^2+1/b^2+1/c^2) for a box.
    fa = []
    for f in _faces(3):
        x = coords[:, f]
        fa.append(0.5 * np.linalg.norm(np.cross(x[:, 2] - x[:, 0], x[:, 3] - x[:, 1]), axis=1))
    fa = np.stack(fa, axis=1)  # (c, 6)
    pairs = np.maximum(fa[:, 0::2], fa[:, 1::2])  # largest of each opposite pair
    return vol / np.sqrt(np.sum(pairs**2, axis=1))


def max_element_frequency(K: np.ndarray, m: np.ndarray, dim: int) -> np.ndarray:
    """Highest natural frequency of each free element with its lumped mass.

    The global highest frequency of the assembled lumped system never exceeds the largest of
    these (Irons' element eigenvalue inequality), so ``2 / max(omega)`` is a safe bound for the
    central difference step.

    Args:
        K: (c, n*dim, n*dim) element stiffness. m: (c, n) element lumped nodal masses.

    Returns:
        (c,) omega_max, rad/s.
    """
    minv = 1.0 / np.sqrt(np.repeat(m, dim, axis=1))
    A = K * minv[:, :, None] * minv[:, None, :]
    return np.sqrt(np.maximum(np.linalg.eigvalsh(A)[:, -1], 0.0))
