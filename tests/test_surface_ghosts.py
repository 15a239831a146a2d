"""Mirror images across a wetted surface (coupling.surface_ghosts) and the fluid's ghost hook.

The expected values are computed independently of the module: reflections by hand on a
tilted line, the shape functions as fractions along a segment, and the fluid's rates with
the images against the same rates with a symmetry plane (fluid_sph.boundaries), which
mirrors the same particles by another code path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from coupling.protocols import SurfaceTopology
from coupling.surface_ghosts import SurfaceGhosts
from fluid_sph import boundaries
from fluid_sph.eos import EOSParams
from fluid_sph.solver import FluidConfig, FluidSolver
from fluid_sph.state import ParticleState

G = np.array([0.0, -9.81])


def _tilted():
    """One line from a = (0, 0) to b = (1, 1): outward normal (t_y, -t_x) = (1, -1)/sqrt 2."""
    x_nodes = np.array([[0.0, 0.0], [1.0, 1.0]])
    topo = SurfaceTopology(np.array([[0, 1]]), np.array([1.0]), 2)
    return topo, x_nodes


def test_images_on_a_tilted_line():
    topo, x_nodes = _tilted()
    v_nodes = np.array([[0.1, 0.0], [0.3, 0.2]])
    n = np.array([1.0, -1.0]) / math.sqrt(2.0)
    s_along = 0.25  # foot point a quarter along a -> b
    foot = s_along * x_nodes[1]
    d = 0.03
    x = np.array([foot + d * n, foot + 0.2 * n, foot - 0.01 * n, foot + d * n])
    v = np.array([[0.3, -0.2], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    rho = np.array([1010.0, 1000.0, 1000.0, 1000.0])
    p = np.array([2.0e4, 0.0, 0.0, 0.0])
    c = np.array([40.0, 40.0, 40.0, 40.0])
    m = np.full(4, 0.4)
    fluid = np.array([True, True, True, False])  # the last one is a wall particle
    gh = SurfaceGhosts(topo, support=0.05, gravity=G)
    gh.set_surface(x_nodes, v_nodes)
    b = gh(x, v, rho, p, c, m, fluid)
    # only particle 0: 1 is beyond the support, 2 behind the surface, 3 not fluid
    assert b.source.tolist() == [0]
    # position: the reflection across the line through the foot point
    assert np.allclose(b.x[0], foot - d * n, atol=1e-12)
    # velocity: relative to the surface velocity at the foot (linear along the segment),
    # tangential part kept, normal part reversed
    u = (1 - s_along) * v_nodes[0] + s_along * v_nodes[1]
    t = np.array([1.0, 1.0]) / math.sqrt(2.0)
    w = v[0] - u
    want = u + np.dot(w, t) * t - np.dot(w, n) * n
    assert np.allclose(b.v[0], want, atol=1e-12)
    assert np.allclose(b.surface_velocity[0], u, atol=1e-12)
    # pressure: hydrostatic from the particle, rho g times the image's depth below it
    depth = x[0, 1] - b.x[0, 1]
    assert b.p[0] == pytest.approx(2.0e4 + 1010.0 * 9.81 * depth, rel=1e-12)
    assert b.rho[0] == pytest.approx(1010.0 + 1010.0 * 9.81 * depth / 40.0**2, rel=1e-12)
    assert b.m[0] == 0.4 and b.c[0] == 40.0


def test_node_forces_split_by_position_along_the_segment():
    """A force on an image whose foot lies a fraction s along a -> b: (1 - s) to a, s to b."""
    topo, x_nodes = _tilted()
    n = np.array([1.0, -1.0]) / math.sqrt(2.0)
    fracs = np.array([0.1, 0.5, 0.8])
    x = fracs[:, None] * x_nodes[1] + 0.02 * n
    gh = SurfaceGhosts(topo, support=0.05, gravity=G)
    gh.set_surface(x_nodes)
    ones = np.ones(3)
    b = gh(x, np.zeros_like(x), 1000.0 * ones, 0.0 * ones, 40.0 * ones, ones, ones > 0)
    assert b.n == 3
    f = np.array([[1.0, -2.0], [0.5, 0.0], [-1.0, 3.0]])
    nf = gh.node_forces(f)
    assert np.allclose(nf[0], ((1 - fracs)[:, None] * f).sum(0), atol=1e-12)
    assert np.allclose(nf[1], (fracs[:, None] * f).sum(0), atol=1e-12)


def _block(seed=0):
    """A perturbed 8 x 6 block just above y = 0 with random velocities and densities."""
    rng = np.random.default_rng(seed)
    dp = 0.02
    gx, gy = np.meshgrid((np.arange(8) + 0.5) * dp, (np.arange(6) + 0.5) * dp, indexing="ij")
    x = np.stack([gx.ravel(), gy.ravel()], axis=1)
    x += rng.uniform(-0.1, 0.1, x.shape) * dp
    v = rng.normal(0.0, 0.05, x.shape)
    rho = 1000.0 + rng.uniform(-2.0, 2.0, x.shape[0])
    return dp, x, v, rho


def _solver(dp, x, v, rho, symmetry=()):
    cfg = FluidConfig(
        dim=2, dp=dp, eos=EOSParams(name="tait", sound_speed=30.0), gravity=0.0, delta=0.0,
        alpha=0.5, symmetry=tuple(symmetry), domain_lo=np.array([-1.0, -1.0]),
        domain_hi=np.array([1.0, 1.0]),
    )  # fmt: skip
    st = ParticleState.create(x.copy(), 1000.0 * dp * dp, rho.copy(), 0.0, 0, v=v.copy())
    return FluidSolver(cfg, st)


def _by_id(fs, a):
    out = np.empty_like(a)
    out[fs.state.pid] = a
    return out


def test_hook_images_equal_a_symmetry_plane():
    """Images of a surface at rest along y = 0 give the rates of a symmetry plane y = 0.

    With no gravity (P_image = P) and no density diffusion (the images are wall-kind and
    take none) the two are the same mirror, built by different code: rates to rounding.
    The hook's reaction is Newton's third law: the force of the fluid on the images is
    minus the force the images add to the fluid.
    """
    dp, x, v, rho = _block()
    sym = _solver(dp, x, v, rho, [boundaries.SymmetryPlane(1, 0.0, 1)])
    sym.compute_rates()
    bare = _solver(dp, x, v, rho)
    bare.compute_rates()
    hooked = _solver(dp, x, v, rho)
    # the line from (1, 0) to (-1, 0): outward normal +y, the fluid above
    topo = SurfaceTopology(np.array([[0, 1]]), np.array([1.0]), 2)
    gh = SurfaceGhosts(topo, support=hooked.cfg.support, gravity=np.zeros(2))
    gh.set_surface(np.array([[1.0, 0.0], [-1.0, 0.0]]))
    hooked.set_ghost_provider(gh)
    hooked.compute_rates()
    near = np.count_nonzero(x[:, 1] < hooked.cfg.support)
    assert gh.last.n == near > 0
    for name in ("acc", "drho", "de"):
        a = _by_id(sym, getattr(sym.state, name))
        b = _by_id(hooked, getattr(hooked.state, name))
        scale = np.abs(a).max()
        assert np.allclose(a, b, rtol=0, atol=1e-11 * scale), name
    # the images changed the rates (they are not a no-op) ...
    acc_h = _by_id(hooked, hooked.state.acc)
    acc_b = _by_id(bare, bare.state.acc)
    m = hooked.state.m[0]
    added = m * (acc_h - acc_b).sum(axis=0)
    assert np.abs(added).max() > 1e-3 * np.abs(m * acc_b).max()
    # ... and what they add to the fluid is minus what the fluid puts on them
    assert np.allclose(
        added, -hooked.ghost_forces.sum(axis=0), rtol=0, atol=1e-10 * np.abs(added).max()
    )


def test_no_provider_and_empty_provider_change_nothing():
    dp, x, v, rho = _block(1)
    plain = _solver(dp, x, v, rho)
    plain.compute_rates()
    far = _solver(dp, x, v, rho)
    topo = SurfaceTopology(np.array([[0, 1]]), np.array([1.0]), 2)
    gh = SurfaceGhosts(topo, support=far.cfg.support, gravity=G)
    gh.set_surface(np.array([[1.0, -0.5], [-1.0, -0.5]]))  # 0.5 m below the block
    far.set_ghost_provider(gh)
    far.compute_rates()
    assert gh.last.n == 0 and far.ghost_forces.shape == (0, 2)
    assert np.array_equal(_by_id(plain, plain.state.acc), _by_id(far, far.state.acc))
    assert np.array_equal(_by_id(plain, plain.state.drho), _by_id(far, far.state.drho))


def test_bad_arguments():
    topo, _ = _tilted()
    with pytest.raises(ValueError, match="support"):
        SurfaceGhosts(topo, support=0.0, gravity=G)
    with pytest.raises(ValueError, match="gravity"):
        SurfaceGhosts(topo, support=0.05, gravity=[np.nan, 1.0])
    gh = SurfaceGhosts(topo, support=0.05, gravity=G)
    with pytest.raises(RuntimeError, match="set_surface"):
        z = np.zeros(1)
        gh(np.zeros((1, 2)), np.zeros((1, 2)), z + 1, z, z + 1, z + 1, z < 1)
