"""The staggered coupling loop (coupling.coupler) driven by fake fluids and solids."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from coupling.contact import ContactSettings
from coupling.coupler import CouplerSettings, run_staggered
from coupling.protocols import SolidSolver, SurfaceTopology
from coupling.rigid import RigidFixed, RigidPrescribed, line_surface, rectangle_patch

DP = 0.02
TH = 0.5 * DP


class FakeFluid:
    """The FluidSolver verbs on a few particles; logs every call.

    ``fall`` (m/s) moves every particle down at that speed in ``advance``;
    ``shuffle`` reverses the particle order in ``compute_rates`` (as the real fluid's sort
    may reorder), so the coupler must use the state as it is after that call.
    """

    def __init__(self, x, log, dt=1e-3, fall=0.0, shuffle=False):
        x = np.asarray(x, dtype=float)
        n, dim = x.shape
        self.cfg = SimpleNamespace(dim=dim, dp=DP)
        self.state = SimpleNamespace(
            x=x.copy(), m=np.full(n, 0.4), kind=np.zeros(n, dtype=np.int8), pid=np.arange(n)
        )
        self.log = log
        self.dt = dt
        self.fall = fall
        self.shuffle = shuffle
        self.time = 0.0
        self.step_count = 0
        self.forces = []

    def compute_rates(self):
        self.log.append("fluid.compute_rates")
        if self.shuffle:
            s = self.state
            order = np.arange(s.x.shape[0])[::-1]
            s.x, s.m, s.kind, s.pid = s.x[order], s.m[order], s.kind[order], s.pid[order]

    def add_forces(self, f, index=None):
        # the coupler passes the particles in contact only; kept here per particle
        self.log.append("fluid.add_forces")
        dense = np.array(f, copy=True) if index is None else np.zeros_like(self.state.x)
        if index is not None:
            np.add.at(dense, np.asarray(index), np.asarray(f))
        self.forces.append((self.state.pid.copy(), dense))

    def stable_dt(self):
        self.log.append("fluid.stable_dt")
        return self.dt

    def advance(self, dt):
        self.log.append("fluid.advance")
        self.state.x[:, -1] -= self.fall * dt
        self.time += dt
        self.step_count += 1


class FakeSolid:
    """A fixed flat surface at height 0 (2-node lines in 2D, quads in 3D); logs every call."""

    def __init__(self, dim, log, dt=math.inf, segment_mass=0.5):
        if dim == 2:
            x, seg = line_surface((1.0, 0.0), (0.0, 0.0), 4)
        else:
            x, seg = rectangle_patch((0, 0, 0), (1, 0, 0), (0, 1, 0), 4, 4)
        self.dim = dim
        self.x = x
        self.topo = SurfaceTopology(seg, np.full(seg.shape[0], segment_mass), x.shape[0], "fake")
        self.log = log
        self.dt = dt
        self.time = 0.0
        self.applied = []
        self.advances = []

    def surface(self):
        return self.topo

    def surface_state(self):
        self.log.append("solid.surface_state")
        return self.x.copy(), np.zeros_like(self.x)

    def apply_surface_forces(self, f):
        self.log.append("solid.apply_surface_forces")
        self.applied.append(np.array(f, copy=True))

    def advance(self, dt):
        self.log.append("solid.advance")
        self.advances.append(dt)
        self.time += dt

    def stable_dt(self):
        self.log.append("solid.stable_dt")
        return self.dt


def _particles(dim, heights):
    """One particle per height at the surface centre (x = y = 0.5)."""
    x = np.zeros((len(heights), dim))
    x[:, :-1] = 0.5
    x[:, 0] += 0.1 * np.arange(len(heights))
    x[:, -1] = heights
    return x


KEY = (
    "fluid.compute_rates",
    "solid.surface_state",
    "fluid.add_forces",
    "solid.apply_surface_forces",
    "fluid.advance",
    "solid.advance",
    "observer",
)


@pytest.mark.parametrize("dim", [2, 3])
def test_order_of_calls(dim):
    log = []
    fluid = FakeFluid(_particles(dim, [TH, 3 * TH]), log, dt=1e-3, fall=1.0)
    solid = FakeSolid(dim, log)
    assert isinstance(solid, SolidSolver)
    probes = []

    def observer(probe):
        log.append("observer")
        probes.append(probe)

    settings = CouplerSettings.from_spacing(DP)
    info = run_staggered(fluid, solid, settings, t_end=3e-3, dt_scale=1.0, observer=observer)
    assert info["steps"] == 3 and info["policy"] == "global"
    key = [e for e in log if e in KEY]
    # the initial sample, then per step exactly this sequence
    start = key.index("fluid.compute_rates")
    assert key[:start] == ["solid.surface_state", "observer"]
    assert key[start:] == list(KEY) * 3
    # both dt candidates are asked for after the rates and before the forces, every step
    steps = " ".join(log).split("fluid.compute_rates")[1:]
    assert len(steps) == 3
    for seg in steps:
        calls = seg.split()
        assert calls.index("fluid.stable_dt") < calls.index("fluid.add_forces")
        assert calls.index("solid.stable_dt") < calls.index("fluid.add_forces")
    assert [p.step for p in probes] == [0, 1, 2, 3]
    assert np.allclose([p.t for p in probes], [0.0, 1e-3, 2e-3, 3e-3])
    assert all(p.fluid is fluid and p.solid is solid for p in probes)
    assert all(p.contact_force.shape == (dim,) for p in probes)


@pytest.mark.parametrize("dim", [2, 3])
def test_forces_passed_through(dim):
    """What the fluid and the solid get is the contact of x^k on the surface at level k."""
    log = []
    # start at the contact thickness, fall 0.3 thickness per step: contact from step 2 on
    x0 = _particles(dim, [TH, 1.2 * TH, 5 * TH])
    fluid = FakeFluid(x0, log, dt=1e-3, fall=0.3 * TH / 0.9e-3, shuffle=True)
    solid = FakeSolid(dim, log)
    probes = []
    settings = CouplerSettings.from_spacing(DP, slsfac=0.1)
    info = run_staggered(fluid, solid, settings, 4e-3, 0.9, observer=probes.append)
    dt = 0.9e-3
    assert info["dt_c_s"] == pytest.approx(dt)  # eq 33: the first coupled step's dt
    assert info["steps"] == 5 and info["solid_steps"] == 5
    # the expected forces built by hand (no PenaltyContact): the surface is the plane y = 0
    # (z = 0 in 3D) with outward normal +e_up; a particle at height z < TH has penetration
    # l = z - TH and gets f = -l k e_up with k from eq 33, k = 0.5 SLSFAC m1 m2 / (m1 + m2) /
    # dt_c^2 (m1 = 0.4 kg, m2 = 0.5 kg, dt_c the first step); the reaction -f goes to the
    # nodes by the linear (2D) or bilinear (3D) hat functions of the 0.25 m node grid.
    k_hand = 0.5 * 0.1 * (0.4 * 0.5 / 0.9) / dt**2
    hat = np.prod(
        np.clip(1.0 - np.abs(solid.x[None, :, :-1] - x0[:, None, :-1]) / 0.25, 0, 1), axis=2
    )  # fmt: skip  (particle, node) shape-function values at the feet
    for k in range(info["steps"]):
        pid, f_fluid = fluid.forces[k]
        z = x0[pid, -1] - 0.3 * TH * k
        pen = np.where((z < TH) & (z > -TH), z - TH, 0.0)
        expect = np.zeros((pid.size, dim))
        expect[:, -1] = -pen * k_hand
        np.testing.assert_allclose(f_fluid, expect, rtol=1e-12, atol=1e-12 * k_hand * TH)
        node_expect = -(hat[pid].T @ expect)
        np.testing.assert_allclose(solid.applied[k], node_expect, rtol=1e-12,
                                   atol=1e-12 * k_hand * TH)  # fmt: skip
        # action = reaction; the probe reports the force of the fluid on the solid
        assert np.allclose(solid.applied[k].sum(0), -f_fluid.sum(0), atol=1e-9)
        assert np.allclose(probes[k + 1].contact_force, solid.applied[k].sum(0))
        assert probes[k + 1].contact is not None
    assert fluid.forces[0][1].any() == False  # noqa: E712  (no contact at the start)
    assert fluid.forces[-1][1][:, -1].max() > 0.0  # pushed up, out of the solid
    assert info["contacts_max"] == 2
    assert info["penetration_max_m"] == pytest.approx(0.3 * TH * 4, rel=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_subcycling_counts(dim):
    """Sub-steps cover the solid's span, half a fluid step behind; both clocks end together."""
    log = []
    fluid = FakeFluid(_particles(dim, [2 * TH]), log, dt=1e-3)
    solid = FakeSolid(dim, log, dt=1.5e-4)
    solid_times = []
    settings = CouplerSettings.from_spacing(DP, policy="subcycle")
    info = run_staggered(
        fluid, solid, settings, t_end=5e-3, dt_scale=0.9,
        observer=lambda p: solid_times.append((p.t, solid.time)),
    )  # fmt: skip
    dt = 0.9e-3
    n = math.ceil(dt / (0.9 * 1.5e-4))  # 7 sub-steps per fluid step
    assert n == 7
    assert info["policy"] == "subcycle"
    assert info["steps"] == 6  # 6 x 0.9 ms reach 5 ms
    # first span dt/2 (4 sub-steps), then dt (7), the last dt/2 + dt (10)
    spans = [4, 7, 7, 7, 7, 10]
    assert info["solid_steps"] == sum(spans) == 7 * info["steps"]
    assert info["substeps_max"] == 10
    sub = np.array(solid.advances)
    expect = np.concatenate(
        [np.full(k, dt * w / k) for k, w in zip(spans, [0.5] + [1] * 4 + [1.5], strict=True)]
    )
    assert np.allclose(sub, expect, rtol=1e-12)
    # the solid's clock is dt/2 behind the fluid's after every step but the last
    lags = [tf - ts for tf, ts in solid_times]
    assert np.allclose(lags[1:-1], dt / 2) and lags[0] == 0.0 and abs(lags[-1]) < 1e-15
    assert solid.time == pytest.approx(fluid.time, rel=1e-12)
    assert info["dt_min_s"] == pytest.approx(dt) and info["dt_max_s"] == pytest.approx(dt)
    assert info["dt_c_s"] == pytest.approx(dt) and info["dt_first_s"] == pytest.approx(dt)
    assert info["dt_limit_counts"] == {"fluid": 6, "solid": 0, "contact": 0}
    # one apply per fluid step: the forces are held through the sub-steps
    assert log.count("solid.apply_surface_forces") == info["steps"]
    seq = [e for e in log if e in ("solid.apply_surface_forces", "solid.advance")]
    want = []
    for k in spans:
        want += ["solid.apply_surface_forces"] + ["solid.advance"] * k
    assert seq == want


def test_subcycling_predicts_the_surface():
    """The contact at t^k sees the lagging solid's surface moved on by lag * velocity."""
    x, seg = line_surface((1.0, 0.0), (0.0, 0.0), 4)
    body = RigidPrescribed(x, seg, 0.5, velocity=lambda t: np.array([0.0, 2.0]))
    log = []
    # a particle that the rising surface reaches during step 3
    fluid = FakeFluid(_particles(2, [TH + 2.0 * 2.2e-3]), log, dt=1e-3)
    seen = []
    info = run_staggered(
        fluid, body, CouplerSettings.from_spacing(DP, policy="subcycle"), 4e-3, 1.0,
        observer=lambda p: seen.append(p.contact.penetration.copy()),
    )  # fmt: skip
    assert info["steps"] == 4
    # at t = 3 ms the predicted surface is at y = 6 mm (the solid itself is at 2.5 ms, 5 mm)
    # seen[0] is the start; seen[k + 1] the contact of step k, made at t^k = k ms
    assert seen[3].shape == (0,)  # t = 2 ms: surface at 4 mm, gap 10.4 mm > thickness
    pen = seen[4]
    assert pen.shape == (1,)
    assert pen[0] == pytest.approx((TH + 4.4e-3 - 6e-3) - TH, abs=1e-12)  # not 5 mm
    assert body.time == pytest.approx(fluid.time)


def test_global_policy_uses_the_solid_step():
    log = []
    fluid = FakeFluid(_particles(2, [2 * TH]), log, dt=1e-3)
    solid = FakeSolid(2, log, dt=1.5e-4)
    info = run_staggered(fluid, solid, CouplerSettings.from_spacing(DP), 1e-3, 0.9)
    dt = 0.9 * 1.5e-4
    assert info["policy"] == "global"
    assert info["steps"] == math.ceil(1e-3 / dt - 1e-9) == info["solid_steps"]
    assert np.allclose(solid.advances, dt)
    assert info["dt_c_s"] == pytest.approx(dt)
    assert info["dt_limit_counts"]["solid"] == info["steps"]


def test_contact_limit_and_fixed_dt_c():
    """A stiff penalty (large SLSFAC) limits the step; a fixed dt_c is kept."""
    log = []
    fluid = FakeFluid(_particles(2, [2 * TH]), log, dt=1e-3)
    solid = FakeSolid(2, log)
    settings = CouplerSettings.from_spacing(DP, slsfac=50.0, dt_c=2e-4)
    info = run_staggered(fluid, solid, settings, 2e-3, 0.9)
    dt_k = 2 * 2e-4 / math.sqrt(0.5 * 50.0)
    assert info["dt_c_s"] == 2e-4
    assert info["dt_max_s"] == pytest.approx(0.9 * dt_k)
    assert info["dt_limit_counts"]["contact"] == info["steps"]
    # dt_c = "contact": the ContactSettings value as given
    cs = ContactSettings(thickness=TH, dt_c=3e-4)
    info = run_staggered(
        FakeFluid(_particles(2, [2 * TH]), log), FakeSolid(2, log),
        CouplerSettings(contact=cs, dt_c="contact"), 1e-3, 0.9,
    )  # fmt: skip
    assert info["dt_c_s"] == 3e-4


@pytest.mark.parametrize("dim", [2, 3])
def test_rigid_solids(dim):
    """RigidFixed and RigidPrescribed go through the same loop (stable_dt = inf)."""
    if dim == 2:
        x, seg = line_surface((1.0, 0.0), (0.0, 0.0), 4)
    else:
        x, seg = rectangle_patch((0, 0, 0), (1, 0, 0), (0, 1, 0), 4, 4)
    for body in (
        RigidFixed(x, seg, 0.5),
        RigidPrescribed(x, seg, 0.5, velocity=lambda t: np.r_[np.zeros(dim - 1), 3.0]),
    ):
        log = []
        fluid = FakeFluid(_particles(dim, [2 * TH]), log, dt=1e-3)
        info = run_staggered(
            fluid, body, CouplerSettings.from_spacing(DP, policy="subcycle"), 6e-3, 0.9
        )
        assert info["solid_steps"] == info["steps"] == 7
        assert body.time == pytest.approx(fluid.time)
    # the prescribed body rose into the particle: it pushed it (force on the solid is down)
    assert info["contacts_max"] == 1
    t, f = body.history()
    assert f[-1, -1] < 0.0


# ------------------------------------------------------------------------------ bad input


def test_settings_validation():
    cs = ContactSettings(thickness=TH, dt_c=1e-4)
    with pytest.raises(ValueError, match=r"policy = 'both' is not one of \('global', 'subcycle'"):
        CouplerSettings(contact=cs, policy="both")
    with pytest.raises(ValueError, match=r"contact must be a coupling.contact.ContactSettings"):
        CouplerSettings(contact={"thickness": TH})
    with pytest.raises(ValueError, match=r"dt_c = -1.0 is outside the allowed range \(0, inf\)"):
        CouplerSettings(contact=cs, dt_c=-1.0)
    with pytest.raises(ValueError, match=r"dt_c = 'initial' must be 'first_step', 'contact'"):
        CouplerSettings(contact=cs, dt_c="initial")
    with pytest.raises(ValueError, match=r"max_substeps = 0 is outside the allowed range"):
        CouplerSettings(contact=cs, max_substeps=0)
    with pytest.raises(ValueError, match=r"thickness = 0.0 is outside the allowed range \(0, inf"):
        CouplerSettings.from_spacing(DP, thickness=0.0)
    with pytest.raises(ValueError, match=r"thickness = -0.01 is outside the allowed range"):
        ContactSettings(thickness=-0.01, dt_c=1e-4)
    with pytest.raises(ValueError, match=r"slsfac = 0.0 is outside the allowed range \(0, inf\)"):
        CouplerSettings.from_spacing(DP, slsfac=0.0)
    with pytest.raises(ValueError, match=r"slsfac = -0.1 is outside the allowed range"):
        ContactSettings(thickness=TH, dt_c=1e-4, slsfac=-0.1)


def test_run_input_validation():
    log = []
    settings = CouplerSettings.from_spacing(DP)
    fluid = FakeFluid(_particles(2, [2 * TH]), log)
    with pytest.raises(ValueError, match=r"dt_scale \(beta\) = 1.5 is outside the allowed range"):
        run_staggered(fluid, FakeSolid(2, log), settings, 1e-3, 1.5)
    with pytest.raises(ValueError, match=r"t_end = 0.0 is outside the allowed range"):
        run_staggered(fluid, FakeSolid(2, log), settings, 0.0, 0.9)
    with pytest.raises(ValueError, match="the solid has dim 3 but the fluid has dim 2"):
        run_staggered(fluid, FakeSolid(3, log), settings, 1e-3, 0.9)
    with pytest.raises(ValueError, match="settings must be a coupling.coupler.CouplerSettings"):
        run_staggered(fluid, FakeSolid(2, log), settings.contact, 1e-3, 0.9)
    too_stiff = FakeSolid(2, log, dt=1e-9)
    sub = CouplerSettings.from_spacing(DP, policy="subcycle", max_substeps=100)
    with pytest.raises(
        ValueError, match=r"needs 500000 sub-steps over 0.00045 s .*max_substeps = 100"
    ):
        run_staggered(fluid, too_stiff, sub, 1e-3, 0.9)
    assert fluid.time == 0.0  # refused before any advance


def test_solid_without_wetted_segments():
    log = []
    solid = FakeSolid(2, log)
    solid.topo = SimpleNamespace(
        segments=np.zeros((0, 2), dtype=np.int64), segment_mass=np.zeros(0), n_nodes=5
    )
    fluid = FakeFluid(_particles(2, [2 * TH]), log)
    with pytest.raises(ValueError, match="the solid has no wetted segments"):
        run_staggered(fluid, solid, CouplerSettings.from_spacing(DP), 1e-3, 0.9)
    solid.topo = "top"
    with pytest.raises(ValueError, match="expected a coupling.protocols.SurfaceTopology"):
        run_staggered(fluid, solid, CouplerSettings.from_spacing(DP), 1e-3, 0.9)
    with pytest.raises(ValueError, match="no wetted segments"):
        RigidFixed(np.zeros((3, 2)), np.zeros((0, 2), dtype=np.int64), 1.0)
    assert fluid.time == 0.0


@pytest.mark.parametrize("dim", [2, 3])
def test_structure_overlapping_the_fluid(dim):
    log = []
    # two particles inside the contact thickness, one behind the surface (the worst)
    fluid = FakeFluid(_particles(dim, [3 * TH, 0.5 * TH, -0.5 * TH, 0.9 * TH]), log)
    solid = FakeSolid(dim, log)
    with pytest.raises(ValueError, match=r"overlaps the initial fluid: 3 particle\(s\)") as e:
        run_staggered(fluid, solid, CouplerSettings.from_spacing(DP), 1e-3, 0.9)
    assert "worst: particle 2" in str(e.value)
    assert "fluid.advance" not in log and "solid.advance" not in log
    # the check can be switched off (a deliberate pre-stressed start)
    info = run_staggered(
        fluid, solid, CouplerSettings.from_spacing(DP, check_overlap=False), 1e-3, 0.9
    )
    assert info["contacts_max"] == 3
