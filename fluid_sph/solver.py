"""The WCSPH fluid solver: holds the particle state, calls the kernels.

Verbs (what a coupler uses)::

    fluid.compute_rates()      # neighbour search, halo images, EOS, rates at level k
    fluid.add_forces(f, idx)   # extra forces (c, dim) in N on local particles idx (contact)
    dt = fluid.stable_dt()     # eq 35 candidates (no beta applied)
    fluid.advance(dt)          # leap-frog to level k+1, then the guards

``step()`` does the four for a fluid on its own, with dt = beta * stable_dt().
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numba
import numpy as np

from . import boundaries, drywalls, integrator, neighbours, rates
from .eos import EOSParams, invert, pressure_and_sound_speed, sound_speed_one
from .kernels import SUPPORT, kernel_id, sigma
from .state import FLUID, ParticleState

#: below this many particles (fluid and boundary) a solver runs one Numba thread by default:
#: tiny problems lose more to the threads' synchronisation than a second core gives.
#: ``benchmarks/bench_threads.py``, two runs (AMD EPYC, 2 cores; one thread's time over two
#: threads', per-round medians): 2D dam break, 1,179 particles 0.89 / 1.12, 1,530 1.08 /
#: 1.21, 2,148 1.09 / 1.52, 3,798 1.32 / 1.25; 3D, 3,394 particles 1.16 / 1.37, 11,052 1.40 /
#: 1.47. It was 20,000 before the step's passes were fused and made parallel (the README's
#: speed section), which left every scene below that, the default one included, on one core.
SERIAL_BELOW = 1_500


def default_threads(n: int) -> int:
    """Numba threads a solver of ``n`` particles takes when its config names none: 1 below
    ``SERIAL_BELOW``, else all (``numba.config.NUMBA_NUM_THREADS``, which follows the
    CPUs, or the environment's NUMBA_NUM_THREADS)."""
    return numba.config.NUMBA_NUM_THREADS if n >= SERIAL_BELOW else 1


class SimulationUnstable(RuntimeError):
    """A guard stopped the run. Attributes name what, where and when, and what to try.

    ``guard`` names the threshold that was passed, when it is one a user sets:
    ``"density_min"`` / ``"density_max"`` (the ends of ``FluidConfig.density_range``) or
    ``"energy_growth"``; None for the guards that have no threshold to relax (non-finite
    values, a particle out of the domain, time-step collapse).
    """

    def __init__(self, step, time, quantity, value, particle, position, suggestion, guard=None):
        self.step = step
        self.time = time
        self.quantity = quantity
        self.value = value
        self.particle = particle
        self.position = position
        self.suggestion = suggestion
        self.guard = guard
        where = "" if particle is None else f", particle id {particle} at x = {position}"
        super().__init__(
            f"run stopped at step {step}, t = {time:.6g} s: {quantity} = {value}{where}. "
            f"Suggestion: {suggestion}"
        )


@dataclass
class FluidConfig:
    """Fluid parameters (SI units), validated on construction.

    Attributes:
        dim: 2 or 3. dp: initial particle spacing, m (> 0).
        h_factor: lambda of eq 34, h = lambda dp, in [1, 3].
        kernel: "cubic" (eq 3), "quartic" (eq 4) or "wendland" (eq 5).
        eos: EOSParams (its sound_speed is C).
        viscosity: dynamic viscosity mu, Pa s (water 0.0015).
        alpha: Monaghan artificial viscosity coefficient (0 = off).
        delta: density-diffusion coefficient (0 = off).
        gravity: magnitude g, m/s^2, acting along -axis dim-1 (y in 2D, z in 3D).
        dt_scale: beta of eq 35, in (0, 1].
        domain_lo, domain_hi: (dim,) box a fluid particle must stay in, m.
        density_range: allowed rho/rho0 interval.
        energy_growth: allowed growth of total energy (minus external work), as a fraction of
            the initial available mechanical energy.
        dt_collapse: stop when dt < dt_collapse * initial dt.
        symmetry: symmetry planes.
        wall_velocity: v(t) -> (dim,) m/s of the moving-wall particles (kind 2).
        reach: neighbour cells per support radius (1 or 2).
        threads: Numba threads for the kernels (None: :func:`default_threads`, all of them
            from ``SERIAL_BELOW`` particles on, else 1).
        wall_tension: False floors the wall particles' pressure at 0 (a dynamic boundary
            particle then pushes but never pulls: water leaves a floor that a body sweeps
            it off, as the tension-free wall of DualSPHysics' dynamic boundaries, which
            floor the wall density at rho0); True: the walls' EOS pressure as it is.
        wall_pressure: "continuity": a wall particle's pressure is the EOS of its own
            density, which follows the continuity equation (dynamic boundaries, Crespo et
            al. 2007, as the paper); "extrapolated": it is the Shepard average of the fluid
            pressure around it plus the hydrostatic difference (Adami et al. 2012, without
            the wall's acceleration; 0 with no fluid near), and its density follows from
            the EOS (:func:`fluid_sph.boundaries.extrapolate_wall_pressure`).
        sort_interval: put the particles in cell order every this many rates evaluations
            (memory locality only; 0 = never; the rates find neighbours through a fresh
            cell list every evaluation either way).
        dry_walls: leave the fixed walls that no fluid particle reaches out of the rates
            (:mod:`fluid_sph.drywalls`; the rates are the same bit for bit, only faster).
            Used with ``wall_pressure="continuity"``.
        dry_wall_skin: the dry walls' skin, as a fraction of the support radius, in
            (0, 10]: the set is found again once the fluid may have moved this far.
    """

    dim: int
    dp: float
    h_factor: float = 1.2
    kernel: str = "cubic"
    eos: EOSParams = field(default_factory=EOSParams)
    viscosity: float = 0.0015
    alpha: float = 0.02
    delta: float = 0.1
    gravity: float = 9.81
    dt_scale: float = 0.9
    domain_lo: np.ndarray | None = None
    domain_hi: np.ndarray | None = None
    density_range: tuple[float, float] = (0.5, 2.0)
    energy_growth: float = 0.05
    dt_collapse: float = 1e-3
    symmetry: tuple = ()
    wall_velocity: Callable[[float], np.ndarray] | None = None
    reach: int = 2
    threads: int | None = None
    sort_interval: int = 10
    wall_tension: bool = True
    wall_pressure: str = "continuity"
    dry_walls: bool = True
    dry_wall_skin: float = 0.5

    def __post_init__(self):
        check_range("dim", self.dim, (2, 3))
        if not (math.isfinite(self.dp) and self.dp > 0):
            raise ValueError(f"dp = {self.dp} m is outside the allowed range (0, inf)")
        if not (1.0 <= self.h_factor <= 3.0):
            raise ValueError(
                f"h_factor (lambda) = {self.h_factor} is outside the allowed range [1, 3] "
                "(eq 34: lambda cannot be smaller than 1)"
            )
        if not (0.0 < self.dt_scale <= 1.0):
            raise ValueError(
                f"dt_scale (beta) = {self.dt_scale} is outside the allowed range (0, 1] (eq 35)"
            )
        kernel_id(self.kernel)
        for name in ("viscosity", "alpha", "delta", "gravity"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"{name} = {val} is outside the allowed range [0, inf)")
        lo, hi = self.density_range
        if not (0 < lo < 1 < hi):
            raise ValueError(f"density_range = {self.density_range} must satisfy 0 < lo < 1 < hi")
        check_range("reach", self.reach, (1, 2))
        check_range("wall_pressure", self.wall_pressure, ("continuity", "extrapolated"))
        if not isinstance(self.wall_tension, bool | np.bool_):
            raise ValueError(f"wall_tension = {self.wall_tension!r} must be True or False")
        if not isinstance(self.dry_walls, bool | np.bool_):
            raise ValueError(f"dry_walls = {self.dry_walls!r} must be True or False")
        if not (math.isfinite(self.dry_wall_skin) and 0.0 < self.dry_wall_skin <= 10.0):
            raise ValueError(
                f"dry_wall_skin = {self.dry_wall_skin} is outside the allowed range (0, 10] "
                "(a fraction of the support radius)"
            )
        if not (isinstance(self.sort_interval, int | np.integer) and self.sort_interval >= 0):
            raise ValueError(
                f"sort_interval = {self.sort_interval!r} is outside the allowed range: an "
                "integer >= 0 (0 = never)"
            )

    @property
    def h(self) -> float:
        """Smoothing length h = lambda dp, eq 34 (m)."""
        return self.h_factor * self.dp

    @property
    def support(self) -> float:
        """Kernel support radius, m."""
        return float(SUPPORT[kernel_id(self.kernel)]) * self.h

    @property
    def gvec(self) -> np.ndarray:
        g = np.zeros(3)
        g[self.dim - 1] = -self.gravity
        return g


def check_range(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"{name} = {value!r} is not one of {allowed}")


def wall_layers(h_factor: float, kernel: str) -> int:
    """Layers of wall particles that fill the kernel support (at least two, as the paper)."""
    return max(2, math.ceil(float(SUPPORT[kernel_id(kernel)]) * h_factor - 1e-9))


class FluidSolver:
    """Weakly-compressible SPH fluid with dynamic boundary particles and symmetry planes."""

    def __init__(self, config: FluidConfig, state: ParticleState):
        if state.dim != config.dim:
            raise ValueError(f"state has dim {state.dim} but config.dim = {config.dim}")
        self.cfg = config
        self.state = state
        self.time = 0.0
        self.step_count = 0
        self._dt_prev = 0.0  # dt_{k-1/2}; 0 before the first step (eq 16)
        self._dt0 = None
        self._eos = config.eos.array()
        self._kernel = kernel_id(config.kernel)
        self._wfac = sigma(self._kernel, config.dim) / config.h ** (config.dim + 1)
        self._v_pred = np.zeros_like(state.x)
        #: (max c + |v|, max |a|) of the fluid from the last rates evaluation; None once the
        #: accelerations or velocities may have changed (stable_dt then takes a pass of its own)
        self._limits = None
        self._pack = rates.PackBuffers()  # the rates' packed arrays, reused from step to step
        #: the fixed walls that no fluid reaches, left out of the rates (None: every wall in;
        #: the extrapolated wall pressure writes walls from the cell list, so all stay in)
        self._dry = (
            drywalls.DryWalls(config.support, config.dry_wall_skin * config.support)
            if config.dry_walls and config.wall_pressure == "continuity"
            else None
        )
        self._rates_ready = False
        self._ext_power = 0.0
        self._ghost_provider = None  # set_ghost_provider: extra halo particles per evaluation
        self._halo_provider = None  # set_halo_provider: other ranks' particles (distributed)
        self._cover_provider = None  # set_cover_provider: walls inside a solid, left out
        #: number of wall particles the cover provider left out of the last evaluation
        self.covered_walls = 0
        self._suspects = 0  # particles the last leap-frog flagged for the guards
        self.step_vmax = 0.0  # the largest fluid speed of the last step, m/s
        self._ghost_power = 0.0
        #: (G, dim) force of the fluid on the provider's images of the last evaluation, N
        self.ghost_forces = np.zeros((0, config.dim))
        self.external_work = 0.0  # J, work of moving walls and added forces on the fluid
        self.energy_error_estimate = 0.0  # J, accumulated dt^2/2 sum m|a|^2
        fl0 = state.kind == FLUID
        ke0 = 0.5 * float(np.sum(state.m[fl0, None] * state.v[fl0] ** 2))
        pe0 = -float(np.sum(state.m[fl0] * (state.x[fl0] @ config.gvec[: config.dim])))
        #: (kinetic, potential, internal) energy at the last completed level, J
        self.energy = (ke0, pe0, float(np.sum(state.m * state.e)))
        self.energy0 = None
        self.energy_scale = None
        self.timings = {"search": 0.0, "rates": 0.0, "advance": 0.0}
        self.rate_evaluations = 0
        lo = config.domain_lo
        hi = config.domain_hi
        if lo is None or hi is None:
            span = state.x.max(axis=0) - state.x.min(axis=0)
            lo = state.x.min(axis=0) - span
            hi = state.x.max(axis=0) + span
        self.domain_lo = np.asarray(lo, dtype=np.float64)
        self.domain_hi = np.asarray(hi, dtype=np.float64)
        rho0 = config.eos.rho0
        self._rho_lo = config.density_range[0] * rho0
        self._rho_hi = config.density_range[1] * rho0
        fl = state.kind == FLUID
        outside = np.any((state.x[fl] < self.domain_lo) | (state.x[fl] > self.domain_hi), axis=1)
        if outside.any():
            k = int(np.nonzero(fl)[0][np.argmax(outside)])
            raise ValueError(
                f"fluid particle {k} at {state.x[k]} lies outside the domain "
                f"[{self.domain_lo}, {self.domain_hi}]"
            )
        if config.threads is not None:
            self._threads = max(1, min(int(config.threads), numba.config.NUMBA_NUM_THREADS))
        else:
            self._threads = default_threads(state.n)
        numba.set_num_threads(self._threads)
        self.update_eos()
        # reference sound speed sqrt(dP/drho) at rho0 and the fluid's initial energy: with the
        # Gruneisen a*E term it exceeds C (dP/dmu = rho0 C^2 + a E); the density diffusion's
        # hydrostatic correction needs the true one
        e_ref = float(np.median(state.e[fl])) if fl.any() else 0.0
        self.c_ref = float(sound_speed_one(rho0, e_ref, self._eos))

    # -- helpers -----------------------------------------------------------------------
    @property
    def n_fluid(self) -> int:
        return int(np.count_nonzero(self.state.kind == FLUID))

    def update_eos(self):
        s = self.state
        pressure_and_sound_speed(s.rho, s.e, self._eos, s.p, s.c)
        if not self.cfg.wall_tension:
            np.maximum(s.p, 0.0, out=s.p, where=s.kind != FLUID)

    def _sort(self):
        """Put the local particles in cell order (counting sort, O(N)), every
        ``sort_interval`` rates evaluations.

        The rates gather the particles into cell order through an index on every
        evaluation (``rates.compute_rates``), so this order is only for memory
        locality: particles move a fraction of dp per step, and an order a few steps old
        reads almost as fast as a fresh one (``benchmarks/bench_rates.py`` measures it).
        """
        every = self.cfg.sort_interval
        if every == 0 or self.rate_evaluations % every:
            return
        s = self.state
        grid = neighbours.make_grid(s.x, self.cfg.support, self.cfg.reach)
        keys = np.empty(s.n, dtype=np.int64)
        neighbours.cell_index(s.x, grid.origin, grid.cell, grid.counts, keys)
        order, _ = neighbours.counting_sort(keys, grid.n_cells)
        s.permute(order)  # _v_pred is rewritten from v and acc before every evaluation

    # -- verbs ---------------------------------------------------------------------------
    def compute_rates(self) -> None:
        """Rates at level k into state.acc, state.drho, state.de.

        The velocity in the rates is the forward estimate of the half-step velocity,
        v~ = v^{k-1/2} + dt_{k-1/2} a^{k-1} (see fluid_sph.integrator).
        """
        cfg = self.cfg
        s = self.state
        t0 = _time.perf_counter()
        numba.set_num_threads(self._threads)
        self._sort()
        integrator.predict_velocity(s.v, s.acc, s.kind, self._dt_prev, self._v_pred)
        self.update_eos()
        n = s.n
        covered = self._covered(s) if self._cover_provider is not None else None
        m_own = s.m
        if covered is not None:
            # walls inside a solid enter no sum: zero mass in the rates' copy (state.m keeps
            # theirs, so the energy books do not jump)
            m_own = s.m.copy()
            m_own[covered] = 0.0
            self._hold_at_rest(s, covered)
        ghosts = self._ghosts(s) if self._ghost_provider is not None else None
        if ghosts is not None:
            # the provider's images (walls, active: the kernel returns the force of the fluid
            # on each) then the symmetry images of particles and provider images alike
            ng = ghosts.n
            gkind = np.int8(boundaries.GHOST_KIND)
            xl = np.concatenate([s.x, ghosts.x])
            vl = np.concatenate([self._v_pred, ghosts.v])
            m_t = np.concatenate([m_own, ghosts.m])
            rho_t = np.concatenate([s.rho, ghosts.rho])
            p_t = np.concatenate([s.p, ghosts.p])
            c_t = np.concatenate([s.c, ghosts.c])
            kind_t = np.concatenate([s.kind, np.full(ng, gkind)])
        else:
            ng = 0
            if self._ghost_provider is not None:
                self.ghost_forces = np.zeros((0, cfg.dim))
            xl, vl = s.x, self._v_pred
            m_t, rho_t, p_t, c_t, kind_t = m_own, s.rho, s.p, s.c, s.kind
        n_own = n + ng  # entries whose rates are written
        halo = None
        if self._halo_provider is not None:
            # another rank's particles within one support of this rank's region: they enter
            # the sums with their own kinds, their rates are not written (index >= n_own)
            # (the local particles and their surface images: another rank's particles near
            # the surface need them too)
            halo = self._halo_provider(xl, vl, rho_t, p_t, c_t, m_t, kind_t)
            if halo is not None and halo.n == 0:
                halo = None
        # the halo as a second source of the rates' packing, read in place: copying the
        # local arrays onto it every step took the two ranks of a 3D dam break 3.2 ms more
        # than the serial solver in this function, 1.3-1.6 ms now (``bench_mpi.py --alone
        # --profile``). Copied on where symmetry images or the extrapolated wall pressure
        # need every particle in one array.
        halo_apart = halo is not None and not cfg.symmetry and cfg.wall_pressure != "extrapolated"
        if halo is not None and not halo_apart:
            xl = np.concatenate([xl, halo.x])
            vl = np.concatenate([vl, halo.v])
            m_t = np.concatenate([m_t, halo.m])
            rho_t = np.concatenate([rho_t, halo.rho])
            p_t = np.concatenate([p_t, halo.p])
            c_t = np.concatenate([c_t, halo.c])
            kind_t = np.concatenate([kind_t, halo.kind])
        if cfg.symmetry:
            src, xg, vg = boundaries.mirror_ghosts(xl, vl, cfg.symmetry, cfg.support)
        else:
            src = np.zeros(0, dtype=np.int64)
        if src.size:
            x = np.concatenate([xl, xg])
            v = np.concatenate([vl, vg])
            idx = np.concatenate([np.arange(xl.shape[0]), src])
        else:
            x, v, idx = xl, vl, None
        if halo_apart:
            hx = np.ascontiguousarray(halo.x)
            halo_src = (
                hx, np.ascontiguousarray(halo.v), np.ascontiguousarray(halo.m),
                np.ascontiguousarray(halo.rho), np.ascontiguousarray(halo.p),
                np.ascontiguousarray(halo.c), np.ascontiguousarray(halo.kind, dtype=np.int8),
            )  # fmt: skip
            grid, order, start = self._cell_order(x, kind_t, idx, hx, halo_src[6])
        else:
            halo_src = None
            grid, order, start = self._cell_order(x, kind_t, idx)
        val_src = order if idx is None else neighbours.take(idx, order)
        if cfg.wall_pressure == "extrapolated":
            # writes the local walls' rows of p_t, rho_t (the state's arrays themselves when
            # there are no ghosts or halo; copied back below otherwise)
            boundaries.extrapolate_wall_pressure(
                x, order, val_src, start, grid.origin, grid.cell, grid.counts, grid.reach,
                kind_t, p_t, rho_t, s.e, n, cfg.support, cfg.h, self._kernel, cfg.gvec,
                self._eos,
            )  # fmt: skip
            if not cfg.wall_tension:
                walls = kind_t[:n] != FLUID
                np.maximum(p_t[:n], 0.0, out=p_t[:n], where=walls)
            if rho_t is not s.rho:
                walls = s.kind != FLUID
                s.rho[walls] = rho_t[:n][walls]
                s.p[walls] = p_t[:n][walls]
        if ghosts is None:
            acc, drho, de = s.acc, s.drho, s.de  # written in place, at the particles' indices
        else:
            # zeros: the rates leave the dry walls' rows as they are
            acc = np.zeros((n_own, cfg.dim))
            drho = np.zeros(n_own)
            de = np.zeros(n_own)
        t1 = _time.perf_counter()
        self._limits = rates.compute_rates(
            x, v, m_t, rho_t, p_t, c_t, kind_t, order, val_src, n_own, start, grid.origin,
            grid.cell, grid.counts, grid.reach, self._kernel, cfg.h, cfg.support, self._wfac,
            cfg.viscosity, cfg.alpha, cfg.delta, cfg.gvec, cfg.eos.rho0, self.c_ref,
            acc, drho, de, self._pack, halo_src,
        )  # fmt: skip
        if ghosts is not None:
            s.acc[:] = acc[:n]
            s.drho[:] = drho[:n]
            s.de[:] = de[:n]
            fg = acc[n:] * ghosts.m[:, None]
            self.ghost_forces = fg
            # work of the images on the fluid, booked with the surface's velocity
            self._ghost_power = -float(np.sum(fg * ghosts.surface_velocity))
        if covered is not None:
            # a covered wall stays at the EOS rest state (P = 0) until the solid uncovers it
            s.acc[covered] = 0.0
            s.drho[covered] = 0.0
            s.de[covered] = 0.0
        t2 = _time.perf_counter()
        self.timings["search"] += t1 - t0
        self.timings["rates"] += t2 - t1
        self.rate_evaluations += 1
        self._ext_power = self._ghost_power if ghosts is not None else 0.0
        self._rates_ready = True

    def dry_walls_summary(self) -> dict | None:
        """The dry walls (:mod:`fluid_sph.drywalls`): how many the last search left out of
        the rates, how many searches ran, the skin (m); None where every wall stays in."""
        d = self._dry
        if d is None:
            return None
        return {"left_out": d.count, "searches": d.searches, "skin_m": d.skin}

    def _cell_order(self, x, kind_t, idx, hx=None, hkind=None):
        """The rates' grid, the entries in cell order and the cells' starts, without the dry
        walls (:mod:`fluid_sph.drywalls`; found again here when the fluid may have moved a
        skin since they were).

        Args:
            x: (M, dim) the entries' positions, m: the state's rows first, then surface
                images, a halo copied on, symmetry images.
            kind_t: the kinds of the entries' value sources; idx: (M,) the value source of
                each entry (None: the entry itself).
            hx: (H, dim) positions of a halo read apart (its entries follow x's, index M + j),
                m; hkind: (H,) their kinds.

        Returns:
            (grid, order, start): the grid of every entry (the dry walls' box included, so
            that the cells are those of the full set), the indices of the entries that enter
            in cell order (K,) int64, and the cells' starts in ``order`` (n_cells + 1,).
        """
        cfg = self.cfg
        n = self.state.n
        nx = x.shape[0]
        nh = 0 if hx is None else hx.shape[0]
        dry = self._dry
        lo, hi = neighbours.bounds(x)
        if nh:
            hlo, hhi = neighbours.bounds(hx)
            lo, hi = np.minimum(lo, hlo), np.maximum(hi, hhi)
        grid = neighbours.grid_for_box(lo, hi, nx + nh, cfg.support, cfg.reach)
        if dry is not None and dry.stale:
            # the float32 search's margin for coordinates up to the box's and a skin beyond
            # (no fluid moves farther before the next search)
            big = float(np.abs(np.concatenate([lo, hi])).max()) + dry.skin
            s2 = cfg.support**2
            s2f = rates._search_s2.py_func(np.array([big, 0.0, 0.0]), 0.0, np.zeros(3), s2)
            kinds = kind_t if idx is None else kind_t[idx]
            fluid_x = [x[kinds == FLUID]] + ([] if hx is None else [hx[hkind == FLUID]])
            s = self.state
            out = dry.search(s.x, s.kind, s.pid, np.concatenate(fluid_x), float(s2f) / s2 - 1.0)
            # the zero rates of a wall without pairs (those of its last pairs otherwise)
            s.acc[out] = 0.0
            s.drho[out] = 0.0
            s.de[out] = 0.0
        sel = None
        keys = np.empty(nx + nh, dtype=np.int64)
        neighbours.cell_index(x, grid.origin, grid.cell, grid.counts, keys[:nx])
        if dry is not None and dry.count:
            sel = np.empty(nx + nh, dtype=np.int64)
            k = drywalls.select_keys(self.state.pid, dry.table, n, keys[:nx], sel)
            keys = keys[: k + nh]
        if nh:
            neighbours.cell_index(
                hx, grid.origin, grid.cell, grid.counts, keys[keys.shape[0] - nh :]
            )
        order, start = neighbours.counting_sort(keys, grid.n_cells)
        if sel is not None:
            sel[k : k + nh] = np.arange(nx, nx + nh)
            order = neighbours.take(sel[: k + nh], order)
        return grid, order, start

    def set_ghost_provider(self, provider: Callable | None) -> None:
        """Extra halo particles for every rates evaluation from now on (None: none).

        ``provider(x, v, rho, p, c, m, fluid)`` is called in :meth:`compute_rates` after the
        neighbour sort and the EOS, with the local particles' positions (N, dim) in m,
        velocities (the rates' velocity) in m/s, density kg/m^3, pressure Pa, sound speed
        m/s, mass kg and the (N,) bool fluid mask; it returns an object with ``n`` and the
        arrays ``x``, ``v`` (G, dim), ``rho``, ``p``, ``c``, ``m`` (G,) and
        ``surface_velocity`` (G, dim), e.g. :class:`coupling.surface_ghosts.GhostBatch`.
        The images enter the sums as dynamic boundary particles (kind
        ``boundaries.GHOST_KIND``: no density diffusion with them, not integrated), get
        symmetry-plane images like the particles, and after the evaluation
        ``ghost_forces`` (G, dim) holds the force of the fluid on each image, N (N/m in
        2D), in the provider's order; their work on the fluid, booked with
        ``surface_velocity``, counts as external work. Without a provider (the default)
        nothing changes.
        """
        self._ghost_provider = provider
        self.ghost_forces = np.zeros((0, self.cfg.dim))

    def set_halo_provider(self, provider: Callable | None) -> None:
        """Halo particles of other ranks for every rates evaluation (None: none).

        ``provider(x, v, rho, p, c, m, kind)`` is called in :meth:`compute_rates` after the
        EOS with the local particles' arrays (the rates' velocity), followed by the ghost
        provider's images of them (kind ``boundaries.GHOST_KIND``) if there is one, and
        returns None or an object with ``n`` and ``x``, ``v`` (H, dim), ``rho``, ``p``,
        ``c``, ``m``, ``kind`` (H,): the other ranks' particles (and images) near this
        rank's particles (:class:`fluid_sph.distributed.DistributedFluid` provides it).
        They enter the sums with their kinds, get symmetry images, and their rates are not
        written.
        """
        self._halo_provider = provider

    def set_cover_provider(self, provider: Callable | None) -> None:
        """Wall particles that a solid covers, left out of every evaluation (None: none).

        ``provider(x, kind)`` gets the local particles' positions (N, dim) m and kinds (N,)
        and returns the indices (or an (N,) bool mask) of the wall particles that lie inside
        a solid, e.g. the floor's particles under a column standing in the tank or moving
        over it. They are inside the body, not under the water: they take part in no sum
        (zero mass in the rates' copy; their mass and energy stay) and, while covered,
        their density is held at the EOS rest state (P = 0 at their energy), so a floor
        that a moving column uncovers again starts as a dry floor. Without the cover, the
        floor under a moving column loses its fluid neighbours, its continuity density
        falls (-0.3 MPa under the moving cylinder at C = 24 m/s, -2.2 MPa at 96 m/s) and its
        tension pulls the water at the column's foot into the faces. With the density
        frozen instead (the first version), the floor that the column had pressed at its
        leading face (up to 13-19 kPa under the front stagnation point) came out behind
        the rear face still pressed, and pushed the water there onto the rear face.
        """
        self._cover_provider = provider
        self.covered_walls = 0

    def _hold_at_rest(self, s, covered):
        """Density of the covered walls at P = 0 (eq 14 inverted at their energy)."""
        e = np.ascontiguousarray(s.e[covered])
        rho = invert(np.zeros(covered.size), e, self.cfg.eos)
        s.rho[covered] = rho
        p = np.empty(covered.size)
        c = np.empty(covered.size)
        pressure_and_sound_speed(rho, e, self._eos, p, c)
        s.p[covered] = p
        s.c[covered] = c

    def _covered(self, s):
        sel = np.asarray(self._cover_provider(s.x, s.kind))
        if sel.dtype == np.bool_:
            sel = np.flatnonzero(sel)
        sel = sel.astype(np.int64, copy=False)
        if sel.size and np.any(s.kind[sel] == FLUID):
            raise ValueError(
                "the cover provider returned fluid particles; only walls may be covered"
            )
        self.covered_walls = int(sel.size)
        return sel if sel.size else None

    def _ghosts(self, s):
        g = self._ghost_provider(s.x, self._v_pred, s.rho, s.p, s.c, s.m, s.kind == FLUID)
        return g if g is not None and g.n > 0 else None

    @property
    def velocity_k(self) -> np.ndarray:
        """Velocity (N, dim) at which the last rates were evaluated, m/s."""
        return self._v_pred

    def add_forces(self, forces: np.ndarray, index: np.ndarray | None = None) -> None:
        """Add forces in N to the fluid particles' accelerations (a += f / m).

        Args:
            forces: (N, dim) on every particle, or with ``index`` (c, dim) on particles
                ``index`` (c,) only (a contact's few hundred: the dense form's masked
                passes over all N particles cost 14 ms a step at 170,000 particles; a
                particle listed twice gets both).
            index: None, or the particles the rows of ``forces`` act on.

        Walls get no force (they are not integrated).
        """
        s = self.state
        if index is None:
            fl = s.kind == FLUID
            s.acc[fl] += forces[fl] / s.m[fl, None]
            self._ext_power += float(np.sum(forces[fl] * self._v_pred[fl]))
        else:
            index = np.asarray(index, dtype=np.int64).ravel()
            forces = np.asarray(forces, dtype=np.float64)
            if forces.shape != (index.shape[0], s.x.shape[1]):
                raise ValueError(
                    f"forces must have shape ({index.shape[0]}, {s.x.shape[1]}) for "
                    f"{index.shape[0]} indices, got {forces.shape}"
                )
            keep = s.kind[index] == FLUID
            i, f = index[keep], forces[keep]
            np.add.at(s.acc, i, f / s.m[i, None])
            self._ext_power += float(np.sum(f * self._v_pred[i]))
        self._limits = None

    def stable_dt(self) -> float:
        """min of the eq 35 candidates at level k (no beta), s.

        Acoustic 0.25 h / max(c + |v|), viscous 0.125 h^2 rho0 / mu, body force
        0.25 sqrt(h / max|a|) (Morris et al. 1997). Right after :meth:`compute_rates` the
        maxima come from the rates kernel's last pass; otherwise (forces added since, a
        restored state) from a pass over the particles.
        """
        cfg = self.cfg
        s = self.state
        if self._limits is not None:
            cmax, amax = self._limits
        else:
            cmax, amax = integrator.step_limits(self._v_pred, s.acc, s.c, s.kind)
        h = cfg.h
        dt = 0.25 * h / max(cmax, 1e-30)
        if cfg.viscosity > 0:
            dt = min(dt, 0.125 * h * h * cfg.eos.rho0 / cfg.viscosity)
        if amax > 0:
            dt = min(dt, 0.25 * math.sqrt(h / amax))
        return dt

    def advance(self, dt: float, guard: bool = True) -> None:
        """Leap-frog from level k to k+1 (eqs 16-20) with step dt (s), then the guards and
        the dry walls' travel (``guard=False``: neither; a distributed fluid runs the guards
        across its ranks and books a travel bound over every rank's fluid)."""
        if not self._rates_ready:
            raise RuntimeError("advance() called before compute_rates()")
        cfg = self.cfg
        s = self.state
        t0 = _time.perf_counter()
        numba.set_num_threads(self._threads)
        wall_v = np.zeros(cfg.dim)
        if cfg.wall_velocity is not None:
            wall_v = np.asarray(cfg.wall_velocity(self.time + 0.5 * dt), dtype=np.float64)
        if self._dt0 is None:
            self._dt0 = dt
        ke, pe, ue, pw, ma2, suspects, vmax = integrator.leapfrog(
            s.x, s.v, s.rho, s.e, s.m, s.acc, s.drho, s.de, s.kind,
            self._dt_prev, dt, wall_v, cfg.gvec, self._rho_lo, self._rho_hi,
            self.domain_lo, self.domain_hi,
        )  # fmt: skip
        # energy at level k, external work up to level k
        self.energy = (ke, pe, ue)
        if self.energy0 is None:
            self.energy0 = self.energy
            fl = s.kind == FLUID
            zmin = self.domain_lo[cfg.dim - 1]
            avail = ke + float(np.sum(s.m[fl] * cfg.gravity * (s.x[fl, cfg.dim - 1] - zmin)))
            self.energy_scale = max(avail, 1e-12)
        self.external_work += 0.5 * (self._dt_prev + dt) * (pw + self._ext_power)
        # first-order energy mismatch of the scheme: the rates see a velocity ~dt/2 a ahead of
        # v^k, so each step books about dt^2/2 sum m |a|^2 of energy error
        self.energy_error_estimate += 0.5 * dt * dt * ma2
        if cfg.symmetry:
            boundaries.reflect(s.x, s.v, cfg.symmetry)
        self._dt_prev = dt
        self.time += dt
        self.step_count += 1
        self._rates_ready = False
        self._limits = None
        self.timings["advance"] += _time.perf_counter() - t0
        self._suspects = int(suspects)
        #: the largest fluid speed of the step, m/s (dt vmax bounds each fluid particle's move)
        self.step_vmax = float(vmax)
        if guard:
            if self._dry is not None:
                self._dry.book(dt * self.step_vmax)
            self._guard(dt, suspects)

    def step(self) -> float:
        """One step of the fluid on its own; returns the dt taken (s)."""
        self.compute_rates()
        dt = self.cfg.dt_scale * self.stable_dt()
        self.advance(dt)
        return dt

    # -- checkpoint ----------------------------------------------------------------------
    #: the counters and sums of the time stepping that :meth:`checkpoint_state` keeps
    _CHECKPOINT_SCALARS = (
        ("time", float),
        ("step_count", int),
        ("_dt_prev", float),
        ("_ext_power", float),
        ("_ghost_power", float),
        ("external_work", float),
        ("energy_error_estimate", float),
        ("rate_evaluations", int),
        ("c_ref", float),
    )

    def checkpoint_state(self) -> dict[str, np.ndarray | float | int]:
        """The whole time-stepping state between two steps (copies), for a restart.

        Keys: ``state.<field>`` every :class:`~fluid_sph.state.ParticleState` array in the
        particles' current (cell-sorted) order: x, v (N, dim) m, m/s (v at the half step
        k-1/2), m (N,) kg, rho (N,) kg/m^3, e (N,) J/kg, p (N,) Pa, c (N,) m/s, kind (N,)
        int8, pid (N,) int64, acc (N, dim) m/s^2, drho (N,) kg/m^3/s, de (N,) J/kg/s; the
        rates' velocity ``v_pred`` (N, dim) m/s and the images' forces ``ghost_forces``
        (G, dim) N; ``time`` s, ``step_count``, ``dt_prev`` (dt_{k-1/2}, s; 0 before the
        first step), ``dt0`` (the first step, s; NaN before it), ``rate_evaluations`` (the
        sort schedule counts them), ``ext_power``, ``ghost_power`` W, ``external_work``,
        ``energy_error_estimate`` J, ``c_ref`` m/s, ``energy`` (3,) J (kinetic, potential,
        internal), ``energy0`` (3,) J and ``energy_scale`` J (absent before the first step)
        and ``timings.<part>`` s.
        """
        d: dict = {}
        for f in fields(self.state):
            d[f"state.{f.name}"] = np.array(getattr(self.state, f.name))
        d["v_pred"] = np.array(self._v_pred)
        d["ghost_forces"] = np.array(self.ghost_forces, dtype=np.float64)
        for name, kind in self._CHECKPOINT_SCALARS:
            d[name.lstrip("_")] = kind(getattr(self, name))
        d["dt0"] = math.nan if self._dt0 is None else float(self._dt0)
        d["energy"] = np.array(self.energy, dtype=np.float64)
        if self.energy0 is not None:
            d["energy0"] = np.array(self.energy0, dtype=np.float64)
            d["energy_scale"] = float(self.energy_scale)
        for k, val in self.timings.items():
            d[f"timings.{k}"] = float(val)
        return d

    def restore_state(self, d: dict) -> None:
        """Take back a :meth:`checkpoint_state` (of a fluid built from the same parameters).

        Raises:
            ValueError: an entry missing, or arrays whose shapes differ from this fluid's
                (another particle count or dimension: the scene was built differently).
        """
        s = self.state
        need = [f"state.{f.name}" for f in fields(s)] + ["v_pred", "energy"]
        need += [name.lstrip("_") for name, _kind in self._CHECKPOINT_SCALARS]
        missing = [k for k in need if k not in d]
        if missing:
            raise ValueError(f"the fluid's checkpoint state lacks {', '.join(missing)}")
        arrays = {f.name: np.asarray(d[f"state.{f.name}"]) for f in fields(s)}
        v_pred = np.asarray(d["v_pred"])
        energy = np.asarray(d["energy"], dtype=np.float64)
        for name, a in arrays.items():
            want = getattr(s, name)
            if a.shape != want.shape:
                raise ValueError(
                    f"the fluid's checkpoint has state.{name} of shape {a.shape}, this fluid "
                    f"{want.shape} (another particle count or dimension: the scene was built "
                    "with other parameters)"
                )
        for name, a in arrays.items():
            setattr(s, name, np.ascontiguousarray(a, dtype=getattr(s, name).dtype).copy())
        self._v_pred = np.ascontiguousarray(v_pred, dtype=np.float64).copy()
        gf = np.asarray(d.get("ghost_forces", np.zeros((0, self.cfg.dim))), dtype=np.float64)
        self.ghost_forces = gf.reshape(-1, self.cfg.dim).copy()
        for name, kind in self._CHECKPOINT_SCALARS:
            setattr(self, name, kind(d[name.lstrip("_")]))
        dt0 = float(d.get("dt0", math.nan))
        self._dt0 = None if math.isnan(dt0) else dt0
        self.energy = tuple(float(x) for x in energy)
        if "energy0" in d:
            self.energy0 = tuple(float(x) for x in np.asarray(d["energy0"]))
            self.energy_scale = float(d["energy_scale"])
        else:
            self.energy0 = None
            self.energy_scale = None
        for k in self.timings:
            self.timings[k] = float(d.get(f"timings.{k}", 0.0))
        self._rates_ready = False
        self._limits = None
        if self._dry is not None:
            self._dry.invalidate()

    # -- guards --------------------------------------------------------------------------
    def total_energy(self) -> float:
        ke, pe, ue = self.energy
        return ke + pe + ue

    def _guard(self, dt: float, suspects: int = 1) -> None:
        self._guard_particles(suspects)
        self._guard_step(dt)
        self._guard_energy(self.energy, self.energy0, self.external_work, self.energy_scale)

    def _guard_particles(self, suspects: int = 1) -> None:
        """Non-finite values, density out of range, a particle out of the domain: raises
        :class:`SimulationUnstable` naming the particle."""
        s = self.state
        i, code = -1, 0
        if suspects:  # the leap-frog pass flagged a particle that may break a guard
            i, code = integrator.check(
                s.x, s.v, s.rho, s.kind, self._rho_lo, self._rho_hi, self.domain_lo,
                self.domain_hi,
            )  # fmt: skip
        if code:
            pid = int(s.pid[i])
            pos = np.array2string(s.x[i], precision=4)
            if code == 1:
                raise SimulationUnstable(
                    self.step_count, self.time, "non-finite position/velocity/density",
                    f"rho={s.rho[i]:.6g}", pid, pos,
                    "reduce dt_scale (beta) or raise sound_speed; check for overlapping "
                    "particles in the initial state",
                )  # fmt: skip
            if code == 2:
                rr = s.rho[i] / self.cfg.eos.rho0
                lo, hi = self.cfg.density_range
                hint = (
                    "raise sound_speed (the flow is too compressible), enable density "
                    "diffusion (delta) or reduce dt_scale"
                )
                eos = self.cfg.eos
                if s.rho[i] < self._rho_lo and eos.name == "gruneisen" and eos.fixed_energy is None:
                    # the A2 dam-break column: e drifted, the energy term of eqs 14-15 pulled
                    hint += (
                        f"; with the Gruneisen EOS the pressure follows e too (this particle: "
                        f"e = {s.e[i]:.4g} J/kg, p = {s.p[i]:.4g} Pa): holding E at E0 "
                        "(EOSParams.fixed_energy; fsi: gruneisen_energy=initial) removes the "
                        "tension a drifting e gives"
                    )
                raise SimulationUnstable(
                    self.step_count, self.time, "density ratio rho/rho0",
                    f"{rr:.4f} (allowed [{lo}, {hi}])", pid, pos, hint,
                    "density_min" if s.rho[i] < self._rho_lo else "density_max",
                )  # fmt: skip
            raise SimulationUnstable(
                self.step_count, self.time, "particle left the domain",
                f"domain [{self.domain_lo}, {self.domain_hi}]", pid, pos,
                "check walls/symmetry planes for leaks (enough wall layers for the kernel "
                "support?), or enlarge the domain",
            )  # fmt: skip

    def _guard_step(self, dt: float) -> None:
        """Time-step collapse against the first step."""
        if self._dt0 is not None and dt < self.cfg.dt_collapse * self._dt0:
            raise SimulationUnstable(
                self.step_count, self.time, "time step", f"{dt:.3e} s (initial {self._dt0:.3e} s)",
                None, None,
                "a particle is being accelerated violently: look for particle clumping at "
                "walls; raise alpha or reduce dt_scale",
            )  # fmt: skip

    def _guard_energy(self, energy, energy0, external_work, energy_scale) -> None:
        """Total energy growth beyond the external work (the sums given: this fluid's, or
        all ranks' for a distributed fluid)."""
        if energy is not None and energy0 is not None:
            growth = sum(energy) - sum(energy0) - external_work
            if growth > self.cfg.energy_growth * energy_scale:
                raise SimulationUnstable(
                    self.step_count, self.time, "total energy growth (minus external work)",
                    f"{growth:.4g} J (> {self.cfg.energy_growth} x {energy_scale:.4g} J)",
                    None, None,
                    "the time integration is unstable: reduce dt_scale (beta) or raise alpha",
                    "energy_growth",
                )  # fmt: skip
