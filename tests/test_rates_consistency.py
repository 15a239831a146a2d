"""The optimised rates kernel (fluid_sph.rates.compute_rates) against a plain reference.

The reference below is an all-pairs numpy transcription of the equations in the docstring
of fluid_sph.rates (eqs 9-13 with density diffusion, Morris viscosity and Monaghan's
artificial viscosity), with the kernel gradient of fluid_sph.kernels.grad_w. The optimised
kernel (cell list, vectorised pair loop, fastmath on the pair arithmetic) must agree to
1e-9 relative, measured against the sum of the magnitudes of the pair terms of each
particle (the scale of the rounding of any summation order), and to 1e-9 of the largest
value of each rate.
"""

from __future__ import annotations

import numpy as np
import pytest

from fluid_sph import neighbours, rates
from fluid_sph.boundaries import box_walls, lattice
from fluid_sph.eos import EOSParams, pressure, sound_speed
from fluid_sph.kernels import SUPPORT, grad_w, kernel_id, sigma
from fluid_sph.rates import compute_rates

RHO0 = 1000.0
C0 = 60.0  # a low sound speed keeps the pressure terms comparable with the others


def scene(dim: int, seed: int):
    """Jittered fluid block in a box of wall particles (fixed and moving), random state."""
    rng = np.random.default_rng(seed)
    dp = 0.01
    hi = np.array([0.2, 0.15]) if dim == 2 else np.array([0.08, 0.07, 0.06])
    lo = np.zeros(dim)
    fluid = lattice(lo, hi, dp)
    fluid = fluid + rng.uniform(-0.15, 0.15, fluid.shape) * dp
    walls = box_walls(lo, hi, dp, 3, open_sides=("y+",) if dim == 2 else ("z+",))
    x = np.concatenate([fluid, walls])
    n = x.shape[0]
    kind = np.concatenate([np.zeros(fluid.shape[0], np.int8), np.ones(walls.shape[0], np.int8)])
    kind[fluid.shape[0] :][rng.random(walls.shape[0]) < 0.3] = 2  # some moving walls
    v = rng.normal(0.0, 0.3, (n, dim))
    v[kind == 1] = 0.0
    rho = RHO0 * (1.0 + rng.uniform(-0.01, 0.02, n))  # noisy: diffusion matters
    eos = EOSParams(name="tait", rho0=RHO0, sound_speed=C0, background=500.0)
    p = pressure(rho, np.zeros(n), eos)
    c = sound_speed(rho, np.zeros(n), eos)
    m = rho * dp**dim * rng.uniform(0.9, 1.1, n)
    active = rng.random(n) > 0.1  # the rest play halo particles (read only)
    return dict(x=x, v=v, m=m, rho=rho, p=p, c=c, kind=kind, active=active, dp=dp)


def reference(s, kernel, h, mu, alpha, delta, gvec):
    """All-pairs rates of the active particles (NaN for the others) and the term scales."""
    x, v, m, rho, p, c, kind = (s[k] for k in ("x", "v", "m", "rho", "p", "c", "kind"))
    n, dim = x.shape
    support = SUPPORT[kernel_id(kernel)] * h
    eta2 = 0.01 * h * h
    g = gvec[:dim]
    fluid = kind == 0
    pr2 = p / rho**2
    acc = np.full((n, dim), np.nan)
    drho = np.full(n, np.nan)
    de = np.full(n, np.nan)
    sc_acc = np.zeros(n)
    sc_drho = np.zeros(n)
    sc_de = np.zeros(n)
    idx = np.arange(n)
    for i in np.nonzero(s["active"])[0]:
        dx = x[i] - x
        r2 = np.sum(dx * dx, axis=1)
        sel = (r2 < support**2) & (idx != i) & (fluid[i] | fluid)
        j = idx[sel]
        dxj = dx[j]
        r2j = r2[j]
        grad = grad_w(dxj, h, kernel)  # grad_i W_ij
        vij = v[i] - v[j]
        vdotg = np.sum(vij * grad, axis=1)
        xdotg = np.sum(dxj * grad, axis=1)
        # eq 9 + diffusion (fluid-fluid pairs)
        cont = m[j] * vdotg
        diff = np.zeros(j.size)
        if delta > 0 and fluid[i]:
            psi = rho[j] - rho[i] - RHO0 * ((-dxj) @ g) / C0**2
            diff = 2 * delta * h * C0 * psi * (-xdotg) / (r2j + eta2) * m[j] / rho[j]
            diff[~fluid[j]] = 0.0
        drho[i] = np.sum(cont) + np.sum(diff)
        sc_drho[i] = np.sum(np.abs(cont)) + np.sum(np.abs(diff))
        # eqs 10, 12, 13
        vx = np.sum(vij * dxj, axis=1)
        mu_ij = h * vx / (r2j + eta2)
        pi = -alpha * 0.5 * (c[i] + c[j]) * mu_ij / (0.5 * (rho[i] + rho[j]))
        pi[vx >= 0] = 0.0
        a_ij = pr2[i] + pr2[j] + pi
        b_ij = 2 * mu * xdotg / (rho[i] * rho[j] * (r2j + eta2))
        terms = -(m[j] * a_ij)[:, None] * grad + (m[j] * b_ij)[:, None] * vij
        acc[i] = np.sum(terms, axis=0) + (g if fluid[i] else 0.0)
        sc_acc[i] = np.sum(np.abs(terms)) + (np.abs(g).sum() if fluid[i] else 0.0)
        # eq 11 + viscous dissipation
        e_terms = 0.5 * m[j] * (a_ij * vdotg - b_ij * np.sum(vij * vij, axis=1))
        de[i] = np.sum(e_terms)
        sc_de[i] = np.sum(np.abs(e_terms))
    return (acc, drho, de), (sc_acc, sc_drho, sc_de)


def optimised(s, kernel, h, mu, alpha, delta, gvec, reach):
    """compute_rates on the scene as the solver calls it: unsorted arrays, the counting sort's
    index, rates written for the first n_own entries (here the active particles, put first)
    at their own indices; NaN for the inactive (halo) ones."""
    active = s["active"]
    perm = np.concatenate([np.flatnonzero(active), np.flatnonzero(~active)])
    x, v, m, rho, p, c, kind = (s[k][perm] for k in ("x", "v", "m", "rho", "p", "c", "kind"))
    n, dim = x.shape
    n_own = int(active.sum())
    kid = kernel_id(kernel)
    support = SUPPORT[kid] * h
    grid, order, start, _ = neighbours.build(x, support, reach)
    acc = np.empty((n_own, dim))
    drho = np.empty(n_own)
    de = np.empty(n_own)
    compute_rates(
        x, v, m, rho, p, c, kind, order, order, n_own, start, grid.origin, grid.cell,
        grid.counts, grid.reach, kid, h, support, sigma(kid, dim) / h ** (dim + 1), mu, alpha,
        delta, gvec, RHO0, C0, acc, drho, de,
    )  # fmt: skip
    out_acc = np.full((n, dim), np.nan)
    out_drho = np.full(n, np.nan)
    out_de = np.full(n, np.nan)
    own = perm[:n_own]
    out_acc[own] = acc
    out_drho[own] = drho
    out_de[own] = de
    return out_acc, out_drho, out_de


def check(got, ref, scales):
    act = ~np.isnan(ref[1])
    for name, g_, r_, sc in zip(("acc", "drho", "de"), got, ref, scales, strict=True):
        # inactive (halo) entries untouched
        assert np.all(np.isnan(g_[~act])), name
        g_, r_ = g_[act], r_[act]
        sc = sc[act] if r_.ndim == 1 else sc[act][:, None]
        assert np.all(np.isfinite(g_)), name
        err = np.abs(g_ - r_)
        assert np.all(err <= 1e-9 * sc + 1e-300), (name, float(np.max(err / (sc + 1e-300))))
        np.testing.assert_allclose(g_, r_, rtol=1e-9, atol=1e-9 * np.abs(r_).max(), err_msg=name)


CASES = [
    # dim, kernel, reach, mu, alpha, delta
    (2, "cubic", 2, 0.0015, 0.02, 0.1),
    (2, "quartic", 2, 0.0015, 0.05, 0.1),
    (2, "wendland", 1, 0.01, 0.02, 0.1),
    (3, "cubic", 2, 0.0015, 0.02, 0.1),
    (3, "cubic", 1, 0.0015, 0.02, 0.1),
    (3, "quartic", 2, 0.01, 0.1, 0.1),
    (3, "wendland", 2, 0.0015, 0.02, 0.1),
    (3, "cubic", 2, 0.0, 0.0, 0.0),  # every optional term off
]


@pytest.mark.parametrize(("dim", "kernel", "reach", "mu", "alpha", "delta"), CASES)
def test_optimised_matches_reference(dim, kernel, reach, mu, alpha, delta):
    s = scene(dim, seed=dim + reach)
    h = 1.3 * s["dp"]
    gvec = np.zeros(3)
    gvec[dim - 1] = -9.81
    ref, scales = reference(s, kernel, h, mu, alpha, delta, gvec)
    got = optimised(s, kernel, h, mu, alpha, delta, gvec, reach)
    check(got, ref, scales)


@pytest.mark.parametrize("dim", [2, 3])
def test_general_gravity_direction(dim):
    # gravity with components along every axis (diffusion's hydrostatic term uses all of them)
    s = scene(dim, seed=11)
    h = 1.2 * s["dp"]
    gvec = np.array([1.5, -9.0, -3.0]) if dim == 3 else np.array([2.0, -9.0, 0.0])
    ref, scales = reference(s, "cubic", h, 0.0015, 0.02, 0.1, gvec)
    got = optimised(s, "cubic", h, 0.0015, 0.02, 0.1, gvec, 2)
    check(got, ref, scales)


def test_terms_are_significant():
    # the comparison would not notice a broken term if it were negligible: each optional
    # term changes the rates by far more than the 1e-9 tolerance
    s = scene(3, seed=4)
    h = 1.3 * s["dp"]
    gvec = np.array([0.0, 0.0, -9.81])
    base, _ = reference(s, "cubic", h, 0.0015, 0.02, 0.1, gvec)
    for kw in ({"mu": 0.0}, {"alpha": 0.0}, {"delta": 0.0}):
        args = {"mu": 0.0015, "alpha": 0.02, "delta": 0.1, **kw}
        other, _ = reference(s, "cubic", h, args["mu"], args["alpha"], args["delta"], gvec)
        changed = [
            np.nanmax(np.abs(a - b)) / np.nanmax(np.abs(a))
            for a, b in zip(base, other, strict=True)
        ]
        assert max(changed) > 1e-6, (kw, changed)


@pytest.mark.parametrize("dim", [2, 3])
def test_rates_do_not_depend_on_the_thread_count(dim):
    # 3D: the colouring fixes the order of every sum; 2D: each particle sums its own list
    import numba

    s = scene(dim, seed=21)
    h = 1.3 * s["dp"]
    gvec = np.zeros(3)
    gvec[dim - 1] = -9.81
    saved = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = optimised(s, "cubic", h, 0.0015, 0.02, 0.1, gvec, 2)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = optimised(s, "cubic", h, 0.0015, 0.02, 0.1, gvec, 2)
    finally:
        numba.set_num_threads(saved)
    for a, b in zip(one, many, strict=True):
        np.testing.assert_array_equal(a, b)


def test_dense_cluster_grows_the_per_pair_buffers():
    # the scene squeezed to 0.35 of its size: the particles at the low-z end have nearly
    # all their neighbours in the half shell ahead, far more than the initial capacity
    s = scene(3, seed=5)
    s["x"] = 0.35 * s["x"]
    h = 1.3 * s["dp"]
    gvec = np.array([0.0, 0.0, -9.81])
    support = SUPPORT[kernel_id("cubic")] * h
    grid, order, start, _ = neighbours.build(s["x"], support, 2)
    xs = np.ascontiguousarray(s["x"][order])
    nb = neighbours.count_neighbours(
        xs, start, grid.origin, grid.cell, grid.counts, grid.reach, support
    )
    assert nb.max() > 2 * rates._CAP0
    ref, scales = reference(s, "cubic", h, 0.0015, 0.02, 0.1, gvec)
    got = optimised(s, "cubic", h, 0.0015, 0.02, 0.1, gvec, 2)
    check(got, ref, scales)


def _cubic_pars(s, dim):
    """(h, gravity (3,), kernel id, support) of the image tests: cubic kernel, h = 1.3 dp."""
    h = 1.3 * s["dp"]
    gvec = np.zeros(3)
    gvec[dim - 1] = -9.81
    kid = kernel_id("cubic")
    return h, gvec, kid, SUPPORT[kid] * h


def _with_images(s, count, speed=1.0):
    """Positions and velocities extended with symmetry images of the first ``count``
    particles mirrored in x = -0.001 (velocities mirrored and scaled by ``speed``), and the
    index of the particle each entry takes its values from."""
    src = np.arange(count)
    xg = s["x"][src].copy()
    xg[:, 0] = -0.002 - xg[:, 0]
    vg = speed * s["v"][src]
    vg[:, 0] *= -1.0
    n = s["x"].shape[0]
    return (
        np.concatenate([s["x"], xg]),
        np.concatenate([s["v"], vg]),
        np.concatenate([np.arange(n), src]),
    )


@pytest.mark.parametrize("dim", [2, 3])
def test_images_take_their_values_from_the_particles_they_copy(dim):
    # symmetry images: positions and velocities from the extended x, v; mass, density,
    # pressure, sound speed and kind through val_src from the particle each copies. Against
    # the all-pairs reference on the scene with the images written out in full
    s = scene(dim, seed=31)
    n = s["x"].shape[0]
    h, gvec, kid, support = _cubic_pars(s, dim)
    n_own = int(0.9 * n)  # the last tenth plays halo entries: read, never written
    x, v, idx = _with_images(s, 50)
    full = {k: s[k][idx] for k in ("m", "rho", "p", "c", "kind")}
    full.update(x=x, v=v, active=np.arange(x.shape[0]) < n_own)
    ref, scales = reference(full, "cubic", h, 0.0015, 0.02, 0.1, gvec)
    grid, order, start, _ = neighbours.build(x, support, 2)
    acc = np.empty((n_own, dim))
    drho = np.empty(n_own)
    de = np.empty(n_own)
    compute_rates(
        x, v, s["m"], s["rho"], s["p"], s["c"], s["kind"], order, idx[order], n_own, start,
        grid.origin, grid.cell, grid.counts, grid.reach, kid, h, support,
        sigma(kid, dim) / h ** (dim + 1), 0.0015, 0.02, 0.1, gvec, RHO0, C0, acc, drho, de,
    )  # fmt: skip
    got = [np.full(r.shape, np.nan) for r in ref]
    for g, a in zip(got, (acc, drho, de), strict=True):
        g[:n_own] = a
    check(got, ref, scales)


def test_pack_buffers_reused_across_sizes_give_the_same_rates():
    # the solver keeps one PackBuffers for the run; the entry count changes from step to step
    # (symmetry images): a larger call grows the buffers, a smaller one takes views of them,
    # and the rates must be those of fresh arrays, bit for bit
    s = scene(3, seed=41)
    h = 1.3 * s["dp"]
    gvec = np.array([0.0, 0.0, -9.81])
    kid = kernel_id("cubic")
    support = SUPPORT[kid] * h
    pars = (kid, h, support, sigma(kid, 3) / h**4, 0.0015, 0.02, 0.1, gvec, RHO0, C0)
    buffers = rates.PackBuffers()
    n = s["x"].shape[0]
    for count in (n // 3, n, n // 2):  # grow, grow, shrink
        x = np.ascontiguousarray(s["x"][:count])
        grid, order, start, _ = neighbours.build(x, support, 2)
        out = []
        for buf in (None, buffers):
            acc = np.empty((count, 3))
            drho = np.empty(count)
            de = np.empty(count)
            compute_rates(
                x, s["v"][:count], s["m"], s["rho"], s["p"], s["c"], s["kind"], order, order,
                count, start, grid.origin, grid.cell, grid.counts, grid.reach, *pars, acc,
                drho, de, buf,
            )  # fmt: skip
            out.append((acc, drho, de))
        for a, b in zip(*out, strict=True):
            np.testing.assert_array_equal(a, b)
    assert buffers.capacity >= n


def _scan_float32(x, xi, s2f):
    """The indices that rates._scan8 keeps of the candidates x (n, 3) around xi (3,)."""
    n = x.shape[0]
    XYZ = [np.zeros(n + 8, dtype=np.float32) for _ in range(3)]
    for d in range(3):
        XYZ[d][:n] = x[:, d]  # rounded as _pack rounds them
    ones = np.ones(n + 8, dtype=np.bool_)
    buf = np.zeros(n + 8, dtype=np.uint64)
    xf = [np.float32(v) for v in xi]
    m = rates._scan8(
        *XYZ, ones, False, ones, False, np.uint64(0), np.uint64(n), rates._NO_SELF, *xf,
        np.float32(s2f), buf, np.uint64(0),
    )  # fmt: skip
    return set(buf[:m].tolist())


def test_the_float32_search_keeps_every_float64_neighbour():
    # the search tests float32 copies of the positions against a radius widened by
    # _search_s2's bound. Far from the origin (|x| ~ 80 m, where float32 steps are 4-8 um)
    # candidates within a few of those steps of the support, on both sides: every one inside
    # by the float64 test must be kept, and any extra must lie within the margin (where the
    # kernels vanish). Without the margin some inside ones are lost, so the test can fail.
    rng = np.random.default_rng(11)
    s = 0.024
    s2 = s * s
    xi = np.array([60.0, -45.0, 30.0])
    dirs = rng.normal(size=(20_000, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    x = xi + (s + rng.uniform(-2e-5, 2e-5, dirs.shape[0]))[:, None] * dirs
    d = xi - x
    r2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]  # the plain loop's float64 test
    inside = set(np.flatnonzero(r2 < s2).tolist())
    cell = s / 2
    origin = xi - 1.0
    counts = np.full(3, int(2.0 / cell), dtype=np.int64)
    s2f = float(rates._search_s2(origin, cell, counts, s2))
    delta = s2f / s2 - 1.0
    assert 1e-3 < delta < 3e-3  # the bound for |x| <= 61 m at s = 0.024 m: 2.1e-3
    kept = _scan_float32(x, xi, s2f)
    assert inside <= kept
    extra = np.array(sorted(kept - inside), dtype=np.int64)
    assert extra.size > 0 and np.all(r2[extra] < s2 * (1.0 + 1.01 * delta))
    assert inside - _scan_float32(x, xi, np.float32(s2))  # no margin: some are lost


@pytest.mark.parametrize("kernel", ["cubic", "quartic", "wendland"])
def test_the_dummy_record_that_pads_the_3d_pair_blocks_adds_exactly_nothing(kernel):
    # the 3D pair loop pads each particle's neighbours to a multiple of 4 with the record
    # that _pack writes after the last entry, and evaluates the padded pairs with the rest:
    # their terms must be exactly zero (not merely small) and finite for any particle of a
    # scene, so that no sum changes; the record must also be massless, which zeroes i's sums
    # even if a term were not
    s = scene(3, seed=5)
    n = s["x"].shape[0]
    buffers = rates.PackBuffers()
    X, Y, Z, FL, R, A, active = buffers.views(n)
    idx = np.arange(n)
    rates._pack(
        s["x"], s["v"], s["m"], s["rho"], s["p"], s["c"], s["kind"], *rates._no_halo(3), idx,
        idx, n, X, Y, Z, FL, R, A, active,
    )  # fmt: skip
    dummy = R[rates._NR * n : rates._NR * (n + 1)]
    assert dummy[rates._M] == 0.0
    h = 1.3 * s["dp"]
    kid = kernel_id(kernel)
    assert np.all(np.abs(dummy[:3] - s["x"].max()) > 1e6 * SUPPORT[kid] * h)
    pc = rates._pair_constants(3, h, 1.0, 0.0015, 0.02, 0.1, np.array([0, 0, -9.81]), RHO0, C0)
    invh, wfac, eta2, _dd, ghc, gx, gy, gz, two_mu, ah = pc
    for i in range(0, n, 7):
        b = rates._NR * i
        terms = rates._pair(
            *(R[b : b + 3] - dummy[:3]), *(R[b + 3 : b + 6] - dummy[3:6]), R[b + rates._RHO],
            dummy[rates._RHO], R[b + rates._PR2] + dummy[rates._PR2],
            R[b + rates._C] + dummy[rates._C], dummy[rates._IRS], two_mu * abs(R[b + rates._IRS]),
            kid, invh, wfac, eta2, ghc, gx, gy, gz, ah,
        )  # fmt: skip
        cont, fpsi, _irf, ep, tx, ty, tz = terms  # _irf: the dummy's 1/rho, not a term
        assert (cont, fpsi, ep, tx, ty, tz) == (0.0,) * 6, (i, terms)
        assert np.all(np.isfinite(terms)), (i, terms)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_halo_read_in_place_gives_the_rates_of_the_halo_copied_on(dim):
    # another rank's halo follows the local entries: read in place from its own arrays (the
    # solver's path without symmetry images) the rates of the local entries must be those
    # of the arrays concatenated, bit for bit (the packed arrays are the same)
    s = scene(dim, seed=23)
    n = s["x"].shape[0]
    k = (2 * n) // 3  # the first k entries are local, the rest play the halo
    h = 1.3 * s["dp"]
    gvec = np.array([0.0, -9.81, 0.0]) if dim == 2 else np.array([0.0, 0.0, -9.81])
    kid = kernel_id("quartic")
    support = SUPPORT[kid] * h
    pars = (kid, h, support, sigma(kid, dim) / h ** (dim + 1), 0.0015, 0.02, 0.1, gvec, RHO0, C0)
    grid, order, start, _ = neighbours.build(s["x"], support, 2)
    fields = ("m", "rho", "p", "c", "kind")
    out = []
    for apart in (False, True):
        acc = np.empty((k, dim))
        drho = np.empty(k)
        de = np.empty(k)
        if apart:
            src = (s["x"][:k], s["v"][:k], *(s[f][:k] for f in fields))
            halo = (s["x"][k:], s["v"][k:], *(s[f][k:] for f in fields))
            halo = tuple(np.ascontiguousarray(a) for a in halo)
            src = tuple(np.ascontiguousarray(a) for a in src)
        else:
            src = (s["x"], s["v"], *(s[f] for f in fields))
            halo = None
        compute_rates(
            *src, order, order, k, start, grid.origin, grid.cell, grid.counts, grid.reach,
            *pars, acc, drho, de, None, halo,
        )  # fmt: skip
        out.append((acc, drho, de))
    for a, b in zip(*out, strict=True):
        np.testing.assert_array_equal(a, b)
    assert np.abs(out[0][0]).max() > 0.0


@pytest.mark.parametrize("dim", [2, 3])
def test_returned_step_limits_are_those_of_the_written_fluid_rates(dim):
    # compute_rates returns max(c + |v|) and max|a| of the fluid entries it writes, for the
    # solver's time step: they must be integrator.step_limits over those entries bit for bit
    # (walls, halo entries and symmetry images excluded: here the moving walls and the
    # images are faster than the fluid, so counting them would change the maxima)
    from fluid_sph.integrator import step_limits

    s = scene(dim, seed=53)
    s["v"][s["kind"] == 2] = 2.0  # moving walls faster than the fluid
    n = s["x"].shape[0]
    h, gvec, kid, support = _cubic_pars(s, dim)
    n_own = int(0.9 * n)
    x, v, idx = _with_images(s, 40, speed=10.0)  # images faster than any particle
    grid, order, start, _ = neighbours.build(x, support, 2)
    acc = np.empty((n_own, dim))
    drho = np.empty(n_own)
    de = np.empty(n_own)
    got = compute_rates(
        x, v, s["m"], s["rho"], s["p"], s["c"], s["kind"], order, idx[order], n_own, start,
        grid.origin, grid.cell, grid.counts, grid.reach, kid, h, support,
        sigma(kid, dim) / h ** (dim + 1), 0.0015, 0.02, 0.1, gvec, RHO0, C0, acc, drho, de,
    )  # fmt: skip
    want = step_limits(np.ascontiguousarray(v[:n_own]), acc, s["c"][:n_own], s["kind"][:n_own])
    assert got == want
    # counting the walls too (a filter dropped) would have changed the maxima
    every = np.zeros(n_own, dtype=np.int8)
    assert step_limits(np.ascontiguousarray(v[:n_own]), acc, s["c"][:n_own], every) != want


def test_split_by_load_shares_the_work_not_the_task_count():
    """The 3D pair loop's tiles go to the threads by load (rates.split_by_load). Each part's
    load is within one task's load of the mean (the rule puts a task where the middle of its
    load falls); an equal count of tasks gives the tank above the water to one thread."""
    from fluid_sph.rates import split_by_load

    rng = np.random.default_rng(5)
    # a dam break's tiles: the first third full of water, the rest walls only
    load = np.concatenate([rng.uniform(800, 1200, 40), rng.uniform(0, 60, 80)])
    for parts in (1, 2, 3, 7):
        b = split_by_load(load, parts)
        assert b[0] == 0 and b[-1] == load.size and np.all(np.diff(b) >= 0)
        share = np.array([load[b[k] : b[k + 1]].sum() for k in range(parts)])
        assert np.all(np.abs(share - load.sum() / parts) <= load.max()), (parts, share)
    by_count = np.array([load[:60].sum(), load[60:].sum()])
    assert by_count.max() / (load.sum() / 2) > 1.5  # what the equal count gave
    # more parts than tasks, and no load at all: every task in exactly one part
    b = split_by_load(np.ones(3), 5)
    assert b[0] == 0 and b[-1] == 3 and np.all(np.diff(b) >= 0)
    b = split_by_load(np.zeros(4), 2)
    assert b[0] == 0 and b[-1] == 4
