"""The staggered fluid-solid coupling loop: one time step of the SPH fluid and the solid.

One loop, :func:`run_staggered`, drives any fluid with the verbs of
:class:`fluid_sph.solver.FluidSolver` (``compute_rates``, ``add_forces``, ``stable_dt``,
``advance``, ``state``, ``time``) and any :class:`coupling.protocols.SolidSolver` (the DOLFINx
elastic solid, :class:`coupling.rigid.RigidFixed`, :class:`coupling.rigid.RigidPrescribed`, or
a user's own), through the penalty node-to-surface contact of :mod:`coupling.contact`. It
does no I/O: an observer callback sees every step.

Time step (eq 35, ``beta`` = ``dt_scale``):

* ``policy="global"``: one step for everything, ``dt = beta * min(dt_fluid, dt_solid,
  dt_contact)``, as the paper (LS-DYNA) does; the solid advances once per step.
* ``policy="subcycle"``: the fluid step ``dt = beta * min(dt_fluid, dt_contact)``; the solid
  takes ``n = ceil(span / (beta * dt_solid))`` equal sub-steps over its span under the contact
  forces of the step (held constant). For a stiff solid (aluminium: c_d ~ 6 km/s) under a slow
  weakly compressible fluid this saves the fluid ~ dt / dt_solid rate evaluations per step; a
  rigid solid (``stable_dt() = inf``) takes one sub-step per span.

  The solid's clock runs half a fluid step behind the fluid's, so that the force made from
  the positions at t^k acts on the solid over ``[t^k - dt_{k-1}/2, t^k + dt_k/2]``, centred on
  t^k (a serial staggered scheme with the structure shifted by half a step; the surface used
  for the contact at t^k is predicted over the lag from the solid's velocity). Holding f^k
  over ``[t^k, t^k + dt]`` instead would delay the reaction on the solid by dt / 2, a negative
  damping that makes plate modes with ``omega dt`` near 1 grow (measured on the
  hydrostatic-plate scene: its 1.4 kHz mode, e-folding in ~0.1 s). The first step spans
  dt / 2, the last ``dt / 2 + dt``, so both clocks start and end together. With
  ``policy="global"`` the two clocks stay equal and each solid step is one fluid step: the
  plain leap-frog of the coupled system.

``dt_contact`` is :meth:`coupling.contact.PenaltyContact.stable_dt`, ``2 dt_c / sqrt(0.5
SLSFAC SFS SFM)``. The ``dt_c`` of eq 33 is, by default, the first coupled step's dt (the
paper's "initial solution time step"); it then stays fixed, and the contact limit keeps the
later steps below ``beta * 2 dt_c / sqrt(0.5 SLSFAC SFS SFM)`` (8.9 dt_c with the defaults),
so the penalty springs stay stable whatever the fluid does.

Checkpoint and restart: everything the loop carries from one step to the next (the solid's
lag, dt_c, the images' last surface position, the step count and running figures) lives in
a :class:`LoopState` that the loop updates in place before the observer sees each step; a
caller exports it at a step boundary and hands it back, with the solvers restored through
their optional ``checkpoint_state`` / ``restore_state`` verbs, to resume bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coupling.contact import ContactSettings, PenaltyContact, check_initial_overlap
from coupling.protocols import Probe, SurfaceTopology
from coupling.surface_ghosts import SurfaceGhosts

__all__ = ["GHOST_VELOCITIES", "POLICIES", "CouplerSettings", "LoopState", "run_staggered"]

#: time-step policies of :class:`CouplerSettings`
POLICIES = ("global", "subcycle")
#: surface velocities of the images (:attr:`CouplerSettings.ghost_velocity`)
GHOST_VELOCITIES = ("solid", "zero")

FLUID_KIND = 0  # fluid_sph.state.FLUID (not imported: the coupler does not need the fluid)


def _positive(owner: str, name: str, value, unit: str, meaning: str) -> float:
    """value as a float in (0, inf), or ValueError naming the parameter, value and range."""
    try:
        v = float(value)
        ok = math.isfinite(v) and v > 0.0
    except (TypeError, ValueError):
        ok = False
    if not ok or isinstance(value, bool):
        raise ValueError(
            f"{owner}.{name} = {value!r} is outside the allowed range (0, inf) {unit} ({meaning})"
        )
    return v


@dataclass(frozen=True)
class CouplerSettings:
    """How the fluid and the solid are coupled, validated on construction.

    Attributes:
        contact: the penalty contact parameters (thickness, SLSFAC, SFS, SFM, ...). Its
            ``dt_c`` is used only when ``dt_c == "contact"``.
        policy: "global" (one dt = beta min(fluid, solid, contact), eq 35) or "subcycle"
            (fluid dt = beta min(fluid, contact); the solid, half a fluid step behind, takes
            ceil(dt / (beta dt_solid)) sub-steps per fluid step; see the module docstring).
        dt_c: the time step of eq 33: "first_step" (default: the first coupled step's dt,
            the paper's initial solution time step), "contact" (``contact.dt_c`` as given)
            or a number of seconds > 0.
        max_substeps: the most solid sub-steps allowed in one fluid step (policy
            "subcycle"), >= 1; more means the solid is far stiffer than expected (check its
            stable_dt) and the run stops with a ValueError rather than crawl.
        check_overlap: refuse a start where the structure overlaps the initial fluid
            (:func:`coupling.contact.check_initial_overlap`).
        overlap_tolerance: allowed shortfall of a particle's initial gap below the contact
            thickness, m, >= 0; None: 1e-3 thickness. A scene that starts its first layer
            pre-compressed by the static penetration of the penalty springs allows that much.
        surface_ghosts: complete the fluid's kernel support at the wetted surface with
            mirror images of the particles within one support of it
            (:mod:`coupling.surface_ghosts`; the fluid needs ``set_ghost_provider``). The
            force of the fluid on the images is added to the contact reaction on the
            surface nodes. False (default): the penalty springs alone, as the paper.
        ghost_velocity: the surface velocity u of the images (no penetration relative to
            it): "solid" (default) the solid's mean surface velocity over its last span
            (displacement / time; with policy "global" its half-step velocity), for bodies
            whose motion matters to the fluid (prescribed motion, rigid-body drift); "zero"
            images of a surface at rest, for a structure whose surface moves little (an
            elastic plate or column: its motion still reaches the fluid through the images'
            positions and the springs). With policy "subcycle" "solid" lags the fluid's
            velocity by about one fluid step, which makes plate modes near omega dt ~ 1 grow
            through the images' continuity term (measured on the hydrostatic plate: its
            1.4 kHz mode, ~40 1/s); "zero" has no such lag.
    """

    contact: ContactSettings
    policy: str = "global"
    dt_c: float | str = "first_step"
    max_substeps: int = 100_000
    check_overlap: bool = True
    overlap_tolerance: float | None = None
    surface_ghosts: bool = False
    ghost_velocity: str = "solid"

    def __post_init__(self):
        if not isinstance(self.contact, ContactSettings):
            raise ValueError(
                f"CouplerSettings.contact must be a coupling.contact.ContactSettings, got "
                f"{type(self.contact).__name__}"
            )
        if self.policy not in POLICIES:
            raise ValueError(
                f"CouplerSettings.policy = {self.policy!r} is not one of {POLICIES} "
                "(global: one dt for fluid and solid, eq 35; subcycle: solid sub-steps)"
            )
        if isinstance(self.dt_c, str):
            if self.dt_c not in ("first_step", "contact"):
                raise ValueError(
                    f"CouplerSettings.dt_c = {self.dt_c!r} must be 'first_step', 'contact' or "
                    "a time step in (0, inf) s (eq 33)"
                )
        else:
            v = _positive("CouplerSettings", "dt_c", self.dt_c, "s", "time step of eq 33")
            object.__setattr__(self, "dt_c", v)
        m = self.max_substeps
        if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1:
            raise ValueError(
                f"CouplerSettings.max_substeps = {m!r} is outside the allowed range: an "
                "integer >= 1 (solid sub-steps per fluid step)"
            )
        object.__setattr__(self, "max_substeps", int(m))
        tol = self.overlap_tolerance
        if tol is not None:
            try:
                ok = math.isfinite(float(tol)) and float(tol) >= 0.0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ValueError(
                    f"CouplerSettings.overlap_tolerance = {tol!r} is outside the allowed range "
                    "[0, inf) m (None: 1e-3 contact thickness)"
                )
            object.__setattr__(self, "overlap_tolerance", float(tol))
        if not isinstance(self.surface_ghosts, bool | np.bool_):
            raise ValueError(
                f"CouplerSettings.surface_ghosts = {self.surface_ghosts!r} must be True or False"
            )
        object.__setattr__(self, "surface_ghosts", bool(self.surface_ghosts))
        if self.ghost_velocity not in GHOST_VELOCITIES:
            raise ValueError(
                f"CouplerSettings.ghost_velocity = {self.ghost_velocity!r} is not one of "
                f"{GHOST_VELOCITIES} (solid: the solid's surface velocity; zero: at rest)"
            )

    @classmethod
    def from_spacing(
        cls,
        dp: float,
        *,
        policy: str = "global",
        thickness: float | None = None,
        dt_c: float | str = "first_step",
        max_substeps: int = 100_000,
        check_overlap: bool = True,
        overlap_tolerance: float | None = None,
        surface_ghosts: bool = False,
        ghost_velocity: str = "solid",
        **contact_kwargs,
    ) -> CouplerSettings:
        """Settings for particles of spacing dp (m): thickness dp / 2 unless given.

        ``contact_kwargs`` go to :class:`ContactSettings` (slsfac, sfs, sfm, band_below, ...).
        With ``dt_c="first_step"`` the contact's own dt_c is a placeholder (1 s), replaced on
        the first step.
        """
        dp = _positive("CouplerSettings.from_spacing", "dp", dp, "m", "particle spacing")
        th = 0.5 * dp if thickness is None else thickness
        dtc0 = dt_c if not isinstance(dt_c, str) else 1.0
        contact = ContactSettings(thickness=th, dt_c=dtc0, **contact_kwargs)
        return cls(
            contact=contact,
            policy=policy,
            dt_c=dt_c,
            max_substeps=max_substeps,
            check_overlap=check_overlap,
            overlap_tolerance=overlap_tolerance,
            surface_ghosts=surface_ghosts,
            ghost_velocity=ghost_velocity,
        )


@dataclass
class LoopState:
    """Where :func:`run_staggered` stands between two steps: what its next step depends on
    besides the fluid and the solid themselves.

    :func:`run_staggered` updates the object it is given in place after every step, before
    the observer sees the step, so an observer can export it (:meth:`to_dict`) at any step
    boundary; handing an imported one back (:meth:`from_dict`) resumes the loop at that
    boundary: no initial overlap check, no initial observer call, the contact's dt_c as it
    was. Together with the solvers' ``restore_state`` the resumed loop repeats the
    uninterrupted one bit for bit.

    Attributes:
        started: the initial observer call (step 0) is done; a loop given a started state
            resumes.
        step: coupled steps done.
        lag: how far the solid's clock is behind the fluid's, s (policy "subcycle": half
            the last fluid step; 0 with "global" and after the last step).
        dt_c: the contact's dt_c of eq 33, s (NaN until the loop sets it).
        dt_c_pending: dt_c is still to be set from the first step (``dt_c="first_step"``).
        ghost_x: (n, dim) the solid's surface nodes at the last image update, m, or None
            (the images' surface velocity is the displacement since then over the time,
            ``ghost_velocity="solid"``). ghost_t: the solid's clock then, s.
        info: the loop's running figures (solid_steps, substeps_max, dt_first,
            dt_min, dt_max, contacts_max, penetration_max, stiffness_max).
        timings: wall time in fluid, contact, solid, observer, s.
        limits: how often each candidate (fluid, solid, contact) set the step.
    """

    started: bool = False
    step: int = 0
    lag: float = 0.0
    dt_c: float = math.nan
    dt_c_pending: bool = True
    ghost_x: np.ndarray | None = None
    ghost_t: float = 0.0
    info: dict = field(
        default_factory=lambda: {
            "solid_steps": 0,
            "substeps_max": 0,
            "dt_first": math.nan,
            "dt_min": math.inf,
            "dt_max": 0.0,
            "contacts_max": 0,
            "penetration_max": 0.0,
            "stiffness_max": 0.0,
        }
    )
    timings: dict = field(
        default_factory=lambda: {"fluid": 0.0, "contact": 0.0, "solid": 0.0, "observer": 0.0}
    )
    limits: dict = field(default_factory=lambda: {"fluid": 0, "solid": 0, "contact": 0})

    def to_dict(self) -> dict[str, np.ndarray | float | int]:
        """Flat name -> number/array copy (``info.*``, ``timings.*``, ``limits.*``)."""
        d: dict = {
            "started": int(self.started),
            "step": int(self.step),
            "lag": float(self.lag),
            "dt_c": float(self.dt_c),
            "dt_c_pending": int(self.dt_c_pending),
            "ghost_t": float(self.ghost_t),
        }
        if self.ghost_x is not None:
            d["ghost_x"] = np.array(self.ghost_x, dtype=np.float64)
        for group in ("info", "timings", "limits"):
            for k, val in getattr(self, group).items():
                d[f"{group}.{k}"] = val
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LoopState:
        """The state :meth:`to_dict` exported; ValueError naming a missing entry."""
        loop = cls()
        try:
            loop.started = bool(d["started"])
            loop.step = int(d["step"])
            loop.lag = float(d["lag"])
            loop.dt_c = float(d["dt_c"])
            loop.dt_c_pending = bool(d["dt_c_pending"])
            loop.ghost_t = float(d["ghost_t"])
            for group in ("info", "timings", "limits"):
                target = getattr(loop, group)
                for k, val in target.items():
                    target[k] = type(val)(d[f"{group}.{k}"])
        except KeyError as exc:
            raise ValueError(f"coupler loop state lacks {exc.args[0]!r}") from None
        gx = d.get("ghost_x")
        loop.ghost_x = None if gx is None else np.array(gx, dtype=np.float64)
        return loop


def _topology(solid) -> SurfaceTopology:
    """The solid's wetted surface as a SurfaceTopology (a look-alike is converted/validated)."""
    topo = solid.surface()
    if isinstance(topo, SurfaceTopology):
        return topo
    try:
        seg, mass, n = topo.segments, topo.segment_mass, topo.n_nodes
    except AttributeError:
        raise ValueError(
            f"solid.surface() of {type(solid).__name__} returned a {type(topo).__name__}; "
            "expected a coupling.protocols.SurfaceTopology"
        ) from None
    return SurfaceTopology(seg, mass, int(n), getattr(topo, "name", "solid"))


def _check_inputs(fluid, solid, settings, t_end, dt_scale):
    if not isinstance(settings, CouplerSettings):
        raise ValueError(
            f"settings must be a coupling.coupler.CouplerSettings, got {type(settings).__name__}"
        )
    t_end = _positive("run_staggered", "t_end", t_end, "s", "end time")
    try:
        beta = float(dt_scale)
    except (TypeError, ValueError):
        beta = math.nan
    if not (math.isfinite(beta) and 0.0 < beta <= 1.0):
        raise ValueError(
            f"run_staggered.dt_scale (beta) = {dt_scale!r} is outside the allowed range (0, 1] "
            "(eq 35)"
        )
    dim = int(fluid.cfg.dim)
    if int(solid.dim) != dim:
        raise ValueError(f"the solid has dim {solid.dim} but the fluid has dim {dim}")
    topo = _topology(solid)
    seg_dim = 2 if topo.segments.shape[1] == 2 else 3
    if seg_dim != dim:
        raise ValueError(
            f"the solid's wetted segments have {topo.segments.shape[1]} nodes (dim {seg_dim}) "
            f"but the fluid has dim {dim}: use 2-node lines in 2D, 4-node quads in 3D"
        )
    return t_end, beta, topo


def run_staggered(
    fluid,
    solid,
    settings: CouplerSettings,
    t_end: float,
    dt_scale: float,
    observer: Callable[[Any], None] | None = None,
    loop: LoopState | None = None,
) -> dict:
    """Advance a fluid and a solid together to ``t_end`` by the sequential staggered scheme.

    Exchange, per step k (fluid and solid both at time t^k):

    1. ``fluid.compute_rates()``: neighbour search and SPH rates at level k (the fluid
       reorders its particles here, so everything below uses the new order).
    2. ``solid.surface_state()``: the wetted surface nodes x^k (policy "subcycle": the
       solid is half a step behind, and x^k = x + (dt_{k-1} / 2) v is predicted from its
       positions and half-step velocities).
    3. ``dt``: ``beta * min(fluid.stable_dt(), contact.stable_dt()[, solid.stable_dt()])``
       by the policy, from the fluid's rates before the contact forces are added (the
       contact springs are limited by their own candidate). On the first step, with
       ``dt_c="first_step"``, the contact's dt_c of eq 33 is set to this dt.
    4. contact forces from the particle positions x^k against the surface at level k
       (:meth:`coupling.contact.PenaltyContact.compute`, fluid particles only).
    5. ``fluid.add_forces(force, particle_index)``: the contact forces (on the particles in
       contact) join the level-k rates.
    6. ``solid.apply_surface_forces(node_forces)``: the reaction, held during the advance.
    7. ``fluid.advance(dt)``: leap-frog to k+1 (then the fluid's guards).
    8. ``solid.advance(dt)`` (policy "global"), or (policy "subcycle") n sub-steps
       ``solid.advance(span / n)``, ``n = ceil(span / (beta solid.stable_dt()))``, over the
       span from ``t^k - dt_{k-1}/2`` to ``t^k + dt_k/2`` (the first step: dt / 2; the last:
       up to t^{k+1}).
    9. ``observer(Probe(t^{k+1}, k+1, fluid=, solid=, contact_force=))`` with
       ``contact_force`` the total force of the fluid on the solid during the step (N; N/m
       in 2D); the probe also carries the step's :class:`~coupling.contact.ContactResult`
       as the attribute ``contact`` (node forces, contacts, penetrations). With policy
       "subcycle" the solid's clock is then at ``t^{k+1} - dt_k / 2`` (equal at the end).

    Before the first step the observer sees the initial state (step 0, with the contact
    force of the initial positions), and the initial overlap is checked; a resumed loop
    (``loop.started``) does neither and goes on with step ``loop.step + 1``.

    Args:
        fluid: a :class:`fluid_sph.solver.FluidSolver` (or an object with its verbs).
        solid: any :class:`coupling.protocols.SolidSolver`.
        settings: :class:`CouplerSettings`.
        t_end: end time, s (> 0); the loop stops at the first step reaching it.
        dt_scale: beta of eq 35, in (0, 1].
        observer: called with a :class:`coupling.protocols.Probe` at the start and after every step.
        loop: the loop's state, updated in place after every step (before the observer
            sees it): pass a fresh :class:`LoopState` to export it at a step boundary (a
            checkpoint), or one from :meth:`LoopState.from_dict` with ``started`` set to
            resume there (the fluid and the solid restored to the same boundary); None: a
            fresh one, not kept.

    Returns:
        Loop info: ``policy``, ``steps`` (coupled steps), ``solid_steps`` (solid advances),
        ``substeps_max``, ``dt_first_s``, ``dt_min_s``, ``dt_max_s``, ``dt_c_s`` (eq 33),
        ``contacts_max`` (most particles in contact at once), ``penetration_max_m`` (deepest
        -l, eq 31), ``contact_stiffness_max_N_m``, ``dt_limit_counts`` (how often each
        candidate set the step) and ``coupler_timings_s`` (wall time in fluid, contact,
        solid, observer).

    Raises:
        ValueError: bad settings, t_end or dt_scale; fluid and solid of different dims; a
            solid without wetted segments; a structure overlapping the initial fluid (the
            count and the worst particle are named); more sub-steps than
            ``settings.max_substeps``.
        fluid_sph.solver.SimulationUnstable: from the fluid's guards.
    """
    t_end, beta, topo = _check_inputs(fluid, solid, settings, t_end, dt_scale)
    loop = LoopState() if loop is None else loop
    resume = loop.started

    cs = settings.contact
    if not isinstance(settings.dt_c, str):
        cs = dataclasses.replace(cs, dt_c=settings.dt_c)
    contact = PenaltyContact(topo, cs)
    if resume:
        if not loop.dt_c_pending:
            contact.update_dt_c(loop.dt_c)
    else:
        loop.dt_c_pending = settings.dt_c == "first_step"
        loop.dt_c = math.nan if loop.dt_c_pending else cs.dt_c
    state = fluid.state
    x_nodes, _ = solid.surface_state()
    if settings.check_overlap and not resume:
        fl = state.kind == FLUID_KIND
        tol = settings.overlap_tolerance
        check_initial_overlap(state.x, x_nodes, topo, cs.thickness, fluid=fl, tolerance=tol)

    ghosts = None
    if settings.surface_ghosts:
        if not hasattr(fluid, "set_ghost_provider"):
            raise ValueError(
                "CouplerSettings.surface_ghosts needs a fluid with set_ghost_provider() "
                f"(fluid_sph.solver.FluidSolver); {type(fluid).__name__} has none"
            )
        dim = int(fluid.cfg.dim)
        ghosts = SurfaceGhosts(topo, fluid.cfg.support, np.asarray(fluid.cfg.gvec)[:dim], cs)
        fluid.set_ghost_provider(ghosts)

    over_ranks = getattr(fluid, "allreduce_sum", None)  # a fluid divided over MPI ranks

    def summed(res):
        """res with every rank's share: each rank's contact holds its own particles, the
        solid (on every rank) must feel them all (one allreduce of the node forces)."""
        if over_ranks is None:
            return res
        n_nodes = res.node_forces.size
        packed = np.concatenate([res.node_forces.ravel(), [res.n_contacts, res.potential_energy]])
        tot = over_ranks(packed)
        return dataclasses.replace(
            res,
            node_forces=tot[:n_nodes].reshape(res.node_forces.shape),
            potential_energy=float(tot[n_nodes + 1]),
            contacts_all=int(round(tot[n_nodes])),
            max_penetration_all=fluid.allreduce_max(res.max_penetration),
        )

    def with_ghosts(res):
        """res with the images' load added to its node forces."""
        gnf = ghosts.node_forces(fluid.ghost_forces)
        return dataclasses.replace(res, node_forces=res.node_forces + gnf)

    zero_u = settings.ghost_velocity == "zero"

    def ghost_velocity(x_solid, v_nodes):
        """The images' surface velocity: the solid's mean velocity over its last span (its
        displacement over that span), see the module docstring."""
        if zero_u:
            return None
        t_s = fluid.time - loop.lag  # the solid's clock
        u = v_nodes
        if loop.ghost_x is not None and t_s > loop.ghost_t:
            u = (x_solid - loop.ghost_x) / (t_s - loop.ghost_t)
        loop.ghost_x = x_solid
        loop.ghost_t = t_s
        return u

    timings, limits, info = loop.timings, loop.limits, loop.info  # updated in place

    def notify(res, step):
        if observer is None:
            return
        t0 = _time.perf_counter()
        probe = Probe(
            fluid.time,
            step,
            fluid=fluid,
            solid=solid,
            contact_force=res.total_force.copy(),
            contact=res,
        )
        observer(probe)
        timings["observer"] += _time.perf_counter() - t0

    if not resume:
        loop.started = True
        if observer is not None:
            if ghosts is not None:  # the images' load at the start needs the rates
                ghosts.set_surface(x_nodes, None if zero_u else solid.surface_state()[1])
                fluid.compute_rates()
                state = fluid.state
            res0 = contact.compute(state.x, state.m, x_nodes, fluid=state.kind == FLUID_KIND)
            if ghosts is not None:
                res0 = with_ghosts(res0)
            res0 = summed(res0)
            notify(res0, 0)

    eps = 1e-12 * max(1.0, t_end)
    subcycle = settings.policy == "subcycle"
    while fluid.time < t_end - eps:
        step = loop.step
        lag = loop.lag  # how far the solid's clock is behind the fluid's, s (subcycle: dt / 2)
        t0 = _time.perf_counter()
        if ghosts is not None:  # 2. first: the images need the surface at level k
            x_nodes, v_nodes = solid.surface_state()
            u_ghost = ghost_velocity(x_nodes, v_nodes)
            if lag > 0.0:
                x_nodes = x_nodes + lag * v_nodes
            ghosts.set_surface(x_nodes, u_ghost)
        # 1. fluid rates at level k (the fluid may reorder its particles)
        fluid.compute_rates()
        t1 = _time.perf_counter()
        if ghosts is None:
            # 2. the wetted surface at level k (subcycle: predicted over the solid's lag)
            x_nodes, v_nodes = solid.surface_state()
            if lag > 0.0:
                x_nodes = x_nodes + lag * v_nodes
        # 3. the step
        dt_f = float(fluid.stable_dt())
        dt_s = float(solid.stable_dt())
        if loop.dt_c_pending:
            first = dt_f if subcycle else min(dt_f, dt_s)
            loop.dt_c = beta * first
            contact.update_dt_c(loop.dt_c)
            loop.dt_c_pending = False
        dt_k = contact.stable_dt()
        cands = {"fluid": dt_f, "contact": dt_k}
        if not subcycle:
            cands["solid"] = dt_s
        who = min(cands, key=cands.get)
        dt = beta * cands[who]
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(
                f"step {step}: no finite positive time step (candidates {cands} s); a rigid "
                "solid needs a fluid that limits the step"
            )
        limits[who] += 1
        # the solid's span this step: global dt; subcycle from t^k - lag to t^k + dt / 2
        # (to t^k + dt on the last step, which brings both clocks to the end together)
        last = fluid.time + dt >= t_end - eps
        span = dt if not subcycle else lag + (dt if last else 0.5 * dt)
        n_sub = 1
        if subcycle and math.isfinite(dt_s):
            n_sub = max(1, math.ceil(span / (beta * dt_s) - 1e-9))
            if n_sub > settings.max_substeps:
                raise ValueError(
                    f"step {step}: the solid needs {n_sub} sub-steps over {span:.4g} s "
                    f"(solid stable dt {dt_s:.4g} s), more than CouplerSettings.max_substeps "
                    f"= {settings.max_substeps}; use policy 'global' or raise max_substeps"
                )
        # 4. contact forces: particles x^k against the surface at level k
        state = fluid.state
        res = contact.compute(state.x, state.m, x_nodes, fluid=state.kind == FLUID_KIND)
        if ghosts is not None:
            res = with_ghosts(res)
        res = summed(res)  # every rank's share (a fluid divided over MPI ranks)
        t2 = _time.perf_counter()
        # 5.-6. the forces both ways
        fluid.add_forces(res.force, res.particle_index)  # the particles in contact only
        solid.apply_surface_forces(res.node_forces)
        # 7. fluid to level k+1
        t3 = _time.perf_counter()
        fluid.advance(dt)
        t4 = _time.perf_counter()
        # 8. the solid over its span, in one step or n_sub sub-steps
        h = span / n_sub
        for _ in range(n_sub):
            solid.advance(h)
        t5 = _time.perf_counter()
        # the loop's state at level k+1 (what a checkpoint taken by the observer holds)
        loop.lag = 0.5 * dt if subcycle and not last else 0.0
        loop.step = step = step + 1
        timings["fluid"] += (t1 - t0) + (t4 - t3)
        timings["contact"] += t2 - t1
        timings["solid"] += t5 - t4
        info["solid_steps"] += n_sub
        info["substeps_max"] = max(info["substeps_max"], n_sub)
        if step == 1:
            info["dt_first"] = dt
        info["dt_min"] = min(info["dt_min"], dt)
        info["dt_max"] = max(info["dt_max"], dt)
        info["contacts_max"] = max(info["contacts_max"], res.n_contacts)
        info["penetration_max"] = max(info["penetration_max"], res.max_penetration)
        if res.stiffness.size:  # this rank's contacts
            info["stiffness_max"] = max(info["stiffness_max"], float(res.stiffness.max()))
        # 9. what happened
        notify(res, step)

    return {
        "policy": settings.policy,
        "steps": loop.step,
        "solid_steps": info["solid_steps"],
        "substeps_max": info["substeps_max"],
        "dt_min_s": info["dt_min"] if loop.step else math.nan,
        "dt_max_s": info["dt_max"] if loop.step else math.nan,
        "dt_first_s": info["dt_first"],
        "dt_c_s": contact.settings.dt_c,
        "contacts_max": info["contacts_max"],
        "penetration_max_m": info["penetration_max"],
        "contact_stiffness_max_N_m": info["stiffness_max"],
        "dt_limit_counts": dict(limits),
        "coupler_timings_s": dict(timings),
    }
