"""The flow-force scenes (paper sections 4.2 and 5): built right, bad input refused, short runs.

Geometry checks are exact (lattice counts, the column's position and faces); the short runs
check that every output is written and the gauges see the physics they name.
"""

import json
import math

import numpy as np
import pytest

import fsi
from fsi.params import ParameterError
from fsi.scenes import columns
from fsi.scenes.moving_column import velocity_profile

COARSE = dict(dp=0.025, snapshot_times="none", field_interval=0.0)


def _lattice_count(lo, hi, dp):
    return int(np.prod(np.maximum(np.round((np.asarray(hi) - np.asarray(lo)) / dp), 0)))


# ------------------------------------------------------------------ dam-break-column


def test_dam_break_column_is_built_as_the_experiment():
    """Counts, volumes, masses and the column's faces at dp = 0.02 m (half tank)."""
    dp = 0.02
    sc = fsi.api.build_scene("dam-break-column", dp=dp, snapshot_times="none")
    s = sc.fluid.state
    fl = s.kind == 0
    # half tank (symmetry plane y = 0): water 20 x 15 x 15 = 4500 particles, bed one layer
    # (0.01 m asked, round(0.5) -> at least 1) of 60 x 15 less the column's footprint with
    # its contact thickness: x in (0.89, 1.03) -> 7 columns x 4 rows (y < 0.07) = 28
    water = _lattice_count([0, 0, 0], [0.4, 0.305, 0.3], dp)
    bed = _lattice_count([0.4, 0, 0], [1.6, 0.305, dp], dp)
    xs = 0.4 + (np.arange(60) + 0.5) * dp
    ys = (np.arange(15) + 0.5) * dp
    blocked = np.sum((xs > 0.9 - dp / 2) & (xs < 1.02 + dp / 2)) * np.sum(ys < 0.06 + dp / 2)
    assert fl.sum() == water + bed - blocked
    # every fluid particle at least a contact thickness outside the column
    x = s.x[fl]
    gap = np.maximum.reduce([0.9 - x[:, 0], x[:, 0] - 1.02, np.abs(x[:, 1]) - 0.06])
    assert gap.min() >= 0.5 * dp - 1e-12
    # hydrostatic rest, solved by hand: every particle is in the expansion branch of the
    # Gruneisen EOS (eq 15, linear in mu = rho/rho0 - 1): rho0 C^2 mu + (gamma0 + a mu) E0 = P
    # with P = rho0 g (top - z) (top 0.3 m in the column, dp on the bed), so
    # mu = (P - gamma0 E0) / (rho0 C^2 + a E0) (Table 1: gamma0 0.11, a 3, E0 3.072e5 J/m^3);
    # the solver inverts the EOS by Newton (to ~1e-12): 1e-9 leaves room for round-off only
    c = sc.fluid.cfg.eos.sound_speed
    top = np.where(x[:, 0] < 0.4, 0.3, dp)
    mu = (1000.0 * 9.81 * (top - x[:, 2]) - 0.11 * 3.072e5) / (1000.0 * c * c + 3.0 * 3.072e5)
    assert np.max(mu) < 0.0  # the whole column is in the expansion branch
    np.testing.assert_allclose(s.rho[fl], 1000.0 * (1.0 + mu), rtol=1e-9)
    np.testing.assert_allclose(s.m[fl], s.rho[fl] * dp**3, rtol=1e-12)  # volume dp^3
    # the column's wetted faces: 4 sides of 3 x 19 quads spanning the 0.12 x 0.12 x 0.75 box
    xn, _ = sc.solid.surface_state()
    seg = sc.solid.surface().segments
    assert seg.shape == (4 * 3 * 20, 4)  # 0.79 m in layers of 0.04 m
    # (its faces reach down through the two floor layers, so the base edge is below the water)
    assert np.allclose(xn.min(axis=0), [0.90, -0.06, -2 * dp]) and np.allclose(
        xn.max(axis=0), [1.02, 0.06, 0.75]
    )
    assert sc.force_scale == 2.0
    # no wall particle inside the tank: two layers outside each wetted side, none at y < 0
    w = s.x[~fl]
    assert w[:, 1].min() > 0.0 and w[:, 0].min() == pytest.approx(-1.5 * dp)


def test_full_tank_has_twice_the_particles_of_the_half():
    half = fsi.api.build_scene("dam-break-column", dp=0.02, snapshot_times="none")
    full = fsi.api.build_scene("dam-break-column", dp=0.02, snapshot_times="none", symmetry="off")
    assert full.force_scale == 1.0
    # 0.61 / 0.02 -> 30 lattice rows across the full tank, 15 in the half: the counts differ
    # only where the full lattice (not symmetric about y = 0 then) meets the column's
    # footprint, at most the 28 bed particles cleared from one half
    nf_half, nf_full = half.fluid.n_fluid, full.fluid.n_fluid
    assert abs(nf_full - 2 * nf_half) <= 28


@pytest.mark.parametrize(
    "over, name",
    [
        (dict(column_x=1.58), "column"),  # sticks out of the far wall
        (dict(column_y=0.3), "column"),  # out of the side wall
        (dict(column_x=0.45), "column_x"),  # overlaps the initial water
        (dict(water_length=2.0), "water_length"),
        (dict(water_height=0.9), "water_height"),
        (dict(section="circle"), "section"),
        (dict(dp=-0.01), "dp"),
        (dict(bed_depth=-0.01), "bed_depth"),
        (dict(symmetry="on", column_y=0.1), "symmetry"),
        (dict(symmetry="on", solid="elastic"), "symmetry"),
        (dict(snapshot_times="soon"), "snapshot_times"),
    ],
)
def test_dam_break_column_bad_input(over, name):
    with pytest.raises(ParameterError, match=name):
        fsi.api.build_scene("dam-break-column", **over)


# ------------------------------------------------------------------ moving-column


def test_velocity_profile_is_smooth_and_reaches_the_top_speed():
    """Rest, half-cosine ramp, constant speed: u, du/dt and the travel agree with each other.

    The travel is checked against a trapezoidal integral of u on 20,001 points (error
    ~ U T^2 / n^2 ~ 1e-10 m) and du/dt against a central difference of u (error ~ 1e-7).
    """
    rest, end, U = 0.2, 0.35, 1.4
    t = np.linspace(0.0, 1.0, 20001)
    u, a, x = velocity_profile(t, rest, end, U)
    assert np.all(u[t <= rest] == 0.0) and np.allclose(u[t >= end], U)
    mid = velocity_profile(0.5 * (rest + end), rest, end, U)
    assert float(mid[0]) == pytest.approx(0.5 * U)
    assert float(mid[1]) == pytest.approx(U * np.pi / (2 * (end - rest)))  # peak accel
    trap = np.concatenate([[0.0], np.cumsum(0.5 * (u[1:] + u[:-1]) * np.diff(t))])
    assert np.max(np.abs(trap - x)) < 1e-8
    du = np.gradient(u, t)
    inner = (t > rest + 1e-3) & (t < end - 1e-3)
    assert np.max(np.abs(du - a)[inner]) < 1e-3 * U / (end - rest)
    # the travel over the ramp is U T / 2
    assert float(velocity_profile(end, rest, end, U)[2]) == pytest.approx(0.5 * U * (end - rest))


def test_prescribed_column_follows_the_profile():
    sc = fsi.api.build_scene("moving-column", **COARSE)
    col = sc.solid
    x0 = col.surface_state()[0].copy()
    dt = 1e-3
    for _ in range(500):
        col.advance(dt)
    travel = float(velocity_profile(0.5, 0.2, 0.35, 1.4)[2])
    # midpoint rule on a smooth u: error ~ dt^2 max|u''| t / 24 ~ 1e-6 m
    assert col.surface_state()[0][:, 0] - x0[:, 0] == pytest.approx(
        np.full(x0.shape[0], travel), abs=1e-5
    )


def test_surface_elevation_on_a_known_free_surface():
    """A lattice block h deep has its surface at h (eta = 0); a raised patch reads its rise."""
    dp, h = 0.01, 0.1
    ax = (np.arange(20) + 0.5) * dp
    az = (np.arange(10) + 0.5) * dp
    X, Y, Z = np.meshgrid(ax, ax, az, indexing="ij")
    x = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    kind = np.zeros(x.shape[0], dtype=np.int8)
    assert columns.surface_elevation(x, kind, (0.1, 0.1), 1.5 * dp, dp, h) == pytest.approx(0.0)
    # three more layers in a 4 x 4 patch around (0.1, 0.1): eta = 0.03 there, 0 far away
    patch = (np.abs(x[:, 0] - 0.1) < 0.02) & (np.abs(x[:, 1] - 0.1) < 0.02) & (x[:, 2] > 0.09)
    extra = np.concatenate([x[patch] + [0, 0, k * dp] for k in (1, 2, 3)])
    x2 = np.concatenate([x, extra])
    k2 = np.zeros(x2.shape[0], dtype=np.int8)
    assert columns.surface_elevation(x2, k2, (0.1, 0.1), 1.5 * dp, dp, h) == pytest.approx(0.03)
    assert columns.surface_elevation(x2, k2, (0.02, 0.02), 1.5 * dp, dp, h) == pytest.approx(0.0)
    assert math.isnan(columns.surface_elevation(x, kind, (5.0, 5.0), 1.5 * dp, dp, h))


@pytest.mark.parametrize("section", ["hollow-cylinder", "square", "diamond"])
def test_waterline_points_ring_the_outline(section):
    """Equally spaced in arc length, offset out from every face, first ahead, n/2 behind."""
    v = dict(section=section, column_size=0.12, inner_diameter=0.06, n_around=12,
             element_size=0.03)  # fmt: skip
    poly = columns.outline(v, (0.3, 0.15))
    pts = columns.waterline_points(poly, 0.015, 24)
    np.testing.assert_allclose(columns.outside_distance(pts, poly), 0.015, atol=1e-12)
    # point 0 leads on the centre line (up to the offset along a vertex's edge normal)
    assert pts[0, 0] > poly[:, 0].max() and abs(pts[0, 1] - 0.15) < 0.012
    assert pts[12, 0] < poly[:, 0].min() and abs(pts[12, 1] - 0.15) < 0.012
    # counter-clockwise: point 6 on the +y side
    assert pts[6, 1] > poly[:, 1].max()


def test_waterline_round_a_column_on_a_known_tilted_surface():
    """Water whose surface rises linearly along x: each point reads the surface above it,
    the mean round a symmetric ring reads the level at the centre, a dry side reads -h.

    Tolerance: the top particle of a lattice column lies within dp/2 of the surface, and
    the highest particle within the search radius r = 1.5 dp of a point stands at most
    slope * r higher (dp/2 + 1.5 dp * slope)."""
    dp, h, slope, xc, yc = 0.01, 0.1, 0.25, 0.3, 0.3
    v = dict(section="square", column_size=0.12, inner_diameter=0.06, n_around=12,
             element_size=0.03)  # fmt: skip
    poly = columns.outline(v, (xc, yc))
    ax = (np.arange(60) + 0.5) * dp
    X, Y, Z = np.meshgrid(ax, ax, (np.arange(25) + 0.5) * dp, indexing="ij")
    x = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    surface = h + slope * (x[:, 0] - xc)
    x = x[(x[:, 2] < surface) & (columns.outside_distance(x[:, :2], poly) > 0.5 * dp)]
    kind = np.zeros(x.shape[0], dtype=np.int8)
    pts = columns.waterline_points(poly, dp, 32)
    eta = columns.surface_elevation_around(x, kind, pts, 1.5 * dp, dp, h)
    tol = 0.5 * dp + 1.5 * dp * slope
    np.testing.assert_allclose(eta, slope * (pts[:, 0] - xc), atol=tol)
    assert abs(eta.mean()) < tol
    # the same ring with the water only ahead of the column: the back is dry (-h)
    ahead = x[:, 0] > xc
    eta2 = columns.surface_elevation_around(x[ahead], kind[ahead], pts, 1.5 * dp, dp, h)
    behind = pts[:, 0] < xc - 0.06
    assert np.all(eta2[behind] == -h)
    np.testing.assert_allclose(eta2[pts[:, 0] > xc + 0.03], eta[pts[:, 0] > xc + 0.03])


@pytest.mark.parametrize(
    "section, D, A", [("hollow-cylinder", 0.12, math.pi * 0.0036), ("square", 0.12, 0.0144),
                      ("diamond", 0.12 * math.sqrt(2), 0.0144)],
)  # fmt: skip
def test_moving_column_sections(section, D, A):
    sc = fsi.api.build_scene("moving-column", section=section, **COARSE)
    xn, _ = sc.solid.surface_state()
    # the column stands through the floor's two boundary layers, 0.4 m high, centred at
    # (0.2, 0.15)
    assert xn[:, 2].min() == pytest.approx(-2 * COARSE["dp"]) and xn[:, 2].max() == pytest.approx(
        0.4
    )
    assert 0.5 * (xn[:, 1].min() + xn[:, 1].max()) == pytest.approx(0.15)
    assert 0.5 * (xn[:, 0].min() + xn[:, 0].max()) == pytest.approx(0.2)
    note = next(n for n in sc.notes if n.startswith("section"))
    assert f"D = {D:.4g} m" in note and f"A = {A:.4g} m^2" in note
    # history.png's force panel carries eq 39 with eta = 0 from the prescribed motion: at the
    # top speed (a = 0) by hand -h 1/2 rho C_D D U^2, C_D of Tables 8-9
    ref = next(r for r in sc.references if r.column == "fx_N")
    c_d = {"hollow-cylinder": 1.2, "square": 1.6, "diamond": 1.5}[section]
    v = sc.params
    steady = ref.t > v["ramp_end"] + 1e-9
    hand = -v["water_depth"] * 0.5 * 1000.0 * c_d * D * v["top_speed"] ** 2
    np.testing.assert_allclose(ref.values[steady], hand, rtol=1e-9)
    assert np.all(ref.values[ref.t < v["rest_time"]] == 0.0)


@pytest.mark.parametrize(
    "over, name",
    [
        (dict(ramp_end=0.1), "ramp_end"),  # ends before it starts (rest 0.2 s)
        (dict(top_speed=-1.0), "top_speed"),
        (dict(water_depth=-0.1), "water_depth"),
        (dict(section="hexagon"), "section"),
        (dict(t_end=3.0), "t_end"),  # runs into the far wall
        (dict(x_start=0.01), "column"),  # sticks out of the near wall
        (dict(inner_diameter=0.2), "inner_diameter"),
        (dict(phase_end=0.3), "phase_end"),  # before the ramp ends
        (dict(phase_end=0.9), "phase_end"),  # after t_end (0.75 s)
    ],
)
def test_moving_column_bad_input(over, name):
    with pytest.raises(ParameterError, match=name):
        fsi.api.build_scene("moving-column", **over)


# ------------------------------------------------------------------ runs and the solid swap


def test_dam_break_column_short_run_writes_everything(tmp_path):
    res = fsi.run(
        "dam-break-column", out=tmp_path, progress=False, t_end=0.03, dp=0.03,
        snapshot_times="0.03",
    )  # fmt: skip
    assert res.ok
    for name in ("summary.json", "history.csv", "force.png", "velocity.png", "particles.xdmf"):
        assert (tmp_path / name).exists(), name
    assert list(tmp_path.glob("snapshot_*.png"))
    s = json.loads((tmp_path / "summary.json").read_text())
    shares = s["wall_time_shares"]
    assert set(shares) >= {"fluid", "contact", "solid", "gauges_and_output"}
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-6)
    r = s["results"]
    assert set(r["rms_error_N"]) == {"I", "II", "III", "I+II", "I+II+III"}
    # the wave has not reached the column at 0.03 s: the force stays a bed-layer pressure
    # (1 layer of 0.03 m at rho g 0.03 ~ 300 Pa on 0.12 x 0.03 m faces: ~1 N per face)
    assert abs(r["peak_force_raw_N"]) < 5.0
    # the results recomputed from history.csv with another filter: same raw peak, and the
    # filtered peak of a 5 Hz filter below the 20 Hz one's (a lower cutoff smooths more)
    from fsi.cli import main

    assert main(["reanalyse", str(tmp_path), "--set", "force_cutoff_hz=5"]) == 0
    s2 = json.loads((tmp_path / "summary.json").read_text())
    assert s2["reanalysed"]["overrides"] == {"force_cutoff_hz": "5"}
    assert s2["results"]["peak_force_raw_N"] == r["peak_force_raw_N"]
    assert s2["results"]["filter"].startswith("butterworth 5 Hz")
    assert abs(s2["results"]["peak_force_N"]) <= abs(r["peak_force_N"]) + 1e-9


class _Fake:
    """A minimal user solid for the swap tests: a fixed column face."""

    def __init__(self, x, seg, dim=3):
        from coupling.protocols import SurfaceTopology

        self.dim = dim
        self.time = 0.0
        self.x = x
        self._t = SurfaceTopology(seg, np.ones(seg.shape[0]), x.shape[0], "fake")
        self.f = np.zeros_like(x)

    def surface(self):
        return self._t

    def surface_state(self):
        return self.x.copy(), np.zeros_like(self.x)

    def apply_surface_forces(self, f):
        self.f = f

    def advance(self, dt):
        self.time += dt

    def stable_dt(self):
        return math.inf


def _fake_column(center=(0.96, 0.0)):
    from coupling.shapes import column_surface

    x, seg = column_surface("square", center=center, size=0.12, height=0.75, element_size=0.04)
    return _Fake(x, seg)


def test_user_solid_is_coupled_through_the_protocol(tmp_path):
    fake = _fake_column()
    res = fsi.run("dam-break-column", solid=fake, out=tmp_path, progress=False, t_end=0.01,
                  dp=0.03, snapshot_times="none")  # fmt: skip
    assert res.ok
    assert res.summary["parameters"]["solid"] == "user:_Fake"
    assert res.summary["force_scale"] == 1.0  # a user's solid gets the full tank
    # the scene's force gauge is what the protocol received: the nodal forces held
    assert res.history["fx_N"][-1] == pytest.approx(float(fake.f[:, 0].sum()), abs=1e-9)


def test_user_solid_that_does_not_fit_is_refused():
    fake = _fake_column(center=(1.7, 0.0))  # outside the tank
    with pytest.raises(ParameterError, match="outside the tank"):
        fsi.api.build_scene("dam-break-column", solid=fake)
    from coupling.rigid import line_surface

    x2, s2 = line_surface((1.0, 0.1), (0.9, 0.1), 2)
    with pytest.raises(ParameterError, match="dim"):
        fsi.api.build_scene("dam-break-column", solid=_Fake(x2, s2, dim=2))
    with pytest.raises(ParameterError, match="SolidSolver"):
        fsi.api.build_scene("moving-column", solid=object())
    with pytest.raises(ParameterError, match="no solid object"):
        fsi.api.build_scene("dam-break", solid=_fake_column())


def test_moving_column_short_run(tmp_path):
    res = fsi.run(
        "moving-column", out=tmp_path, progress=False, t_end=0.06, rest_time=0.0,
        ramp_end=0.05, **COARSE,
    )  # fmt: skip
    assert res.ok
    h = res.history
    # the column accelerates into the water: the water pushes back (negative x force) and
    # piles up at the leading face
    assert np.mean(h["fx_N"][-20:]) < 0.0
    assert np.nanmax(h["eta_m"]) > 0.0
    # at rest before the push the waterline round the column is the still level (the front
    # gauge's reading there, the lattice's top within dp/2), and the column's own push
    # raises the front above the mean and the mean above the rear
    assert abs(h["eta_around_m"][0] - h["eta_m"][0]) < 0.5 * COARSE["dp"]
    assert h["eta_m"][-1] > h["eta_around_m"][-1] > h["eta_rear_m"][-1]
    for name in ("forces.png", "eta.png", "summary.json"):
        assert (tmp_path / name).exists()
    r = res.results
    assert "morison_with_eta_mean_N" in r and r["morison_with_eta_mean_N"] < 0.0
    assert r["morison_with_eta_around_mean_N"] < 0.0


@pytest.mark.parametrize("column_x", [0.955, 0.962, 0.97])
def test_no_particle_starts_within_the_contact_thickness(column_x):
    """Off-lattice column positions: particles 0.005 m (< th = dp/2) from a face are cleared."""
    dp = 0.02
    sc = fsi.api.build_scene("dam-break-column", dp=dp, column_x=column_x, snapshot_times="none")
    s = sc.fluid.state
    x = s.x[s.kind == 0]
    lo, hi = column_x - 0.06, column_x + 0.06
    gap = np.maximum.reduce([lo - x[:, 0], x[:, 0] - hi, np.abs(x[:, 1]) - 0.06])
    assert gap.min() >= 0.5 * dp * (1 - 1e-6)


@pytest.mark.mpi
def test_elastic_snapshots_on_every_rank(tmp_path_factory):
    """Under 2 ranks an elastic solid's surface stress for a snapshot is collective: every
    rank must take part (rank 0 alone would wait forever in the gather); launched by
    ``test_two_ranks``. The elastic plate (a DOLFINx box mesh) stands in for the columns
    (whose two-rank dynamics test_elastic_column_on_two_ranks_matches_serial checks)."""
    from mpi4py import MPI

    world = MPI.COMM_WORLD
    if world.size == 1:
        pytest.skip("runs under mpiexec -n 2 (test_two_ranks)")
    out = world.bcast(str(tmp_path_factory.mktemp("el")) if world.rank == 0 else None)
    res = fsi.run(
        "hydrostatic-plate", out=out, progress=False, dp=0.05, water_depth=0.5, t_end=0.004,
        snapshot_times="0.002,0.004", field_interval=0.0,
    )  # fmt: skip
    assert res.ok
    if world.rank == 0:
        assert res.summary["mpi_ranks"] == 2
        assert len(res.summary["snapshots"]) == 2


def test_two_ranks():
    from mpi4py import MPI

    if MPI.COMM_WORLD.size > 1:
        pytest.skip("already running under MPI")
    from _mpi import run_marked_mpi

    r = run_marked_mpi(__file__, timeout=300)
    assert "1 passed" in r.stdout


def test_elastic_column_on_two_ranks_matches_serial(tmp_path):
    """The DOLFINx column hit by the wave (dp 0.03 m, the column moved to x = 0.5 m so that the
    wave reaches it within 0.12 s): the contact force and the von Mises stress on two ranks
    (mesh distributed, the fluid on every rank) against one, every step.

    Tolerance 1e-9 of each history's largest value: the two runs do the same arithmetic but
    for the order of the solid's sums across ranks (round-off, ~1e-16 relative per step),
    grown over ~700 coupled steps; measured 6e-14 (fx) and 5e-14 (von Mises). Before the
    stiffness mat-vec read u on the matrix's column map the two-rank column diverged.
    """
    import subprocess
    import sys

    from _mpi import ROOT, mpiexec

    args = ["run", "dam-break-column", "--dp", "0.03", "--t-end", "0.12", "--set",
            "solid=elastic", "--set", "column_x=0.5", "--set", "snapshot_times=none",
            "--no-progress"]  # fmt: skip
    r = subprocess.run(
        [mpiexec(), "-n", "2", sys.executable, "-m", "fsi", *args, "--out", str(tmp_path / "two")],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    one = fsi.run("dam-break-column", out=tmp_path / "one", progress=False, dp=0.03,
                  t_end=0.12, solid="elastic", column_x=0.5, snapshot_times="none")  # fmt: skip
    assert one.ok
    two = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert two["mpi_ranks"] == 2
    h1 = np.genfromtxt(tmp_path / "one" / "history.csv", delimiter=",", names=True)
    h2 = np.genfromtxt(tmp_path / "two" / "history.csv", delimiter=",", names=True)
    assert h1.size == h2.size
    for k in ("fx_N", "vm_max_Pa"):
        scale = np.abs(h1[k]).max()
        assert scale > (10.0 if k == "fx_N" else 1e3)  # the wave has hit the column
        np.testing.assert_allclose(h2[k], h1[k], rtol=0, atol=1e-9 * scale, err_msg=k)


@pytest.mark.parametrize("dp", [0.02, 0.0175])
def test_moving_column_water_keeps_off_the_walls_at_any_spacing(dp):
    """A tank side that is not a whole number of spacings (the half width 0.15 m is 7.5
    spacings at dp 0.02 m) must not round the water up onto the wall's first layer: every
    fluid particle stays at least one spacing from every wall particle (before the fix a
    fluid and a wall particle coincided at y = 0.30 m and the first step gave NaN)."""
    sc = fsi.api.build_scene("moving-column", dp=dp, t_end=0.01)
    s = sc.fluid.state
    fl, wall = s.x[s.kind == 0], s.x[s.kind != 0]
    near = wall[
        np.any(wall > fl.max(axis=0) - dp, axis=1) | np.any(wall < fl.min(axis=0) + dp, axis=1)
    ]
    d = np.sqrt(((fl[:, None, :] - near[None, :, :]) ** 2).sum(axis=2)).min()
    assert d >= dp * (1 - 1e-6)
    sc.fluid.step()  # finite
    assert np.all(np.isfinite(sc.fluid.state.x))


def test_moving_column_gauges_on_two_ranks_match_serial(tmp_path):
    """The fluid divided over two ranks (the default under mpiexec): the waterline gauges
    (front, round the column, rear) combine the ranks' highest particles in one reduction,
    and the contact force sums the ranks' shares; both match one rank step by step.

    Tolerance 1e-9 of each history's largest value, as the elastic column's two-rank test:
    the runs differ only in the order of the sums across ranks (round-off ~1e-16 per step,
    grown over ~360 steps); measured 1e-12 (eta) and 4e-12 (fx). The column stands where
    the ranks' slabs meet; without the reduction each rank reads only its own particles
    and eta_around_m differs by 0.07 m.
    """
    import subprocess
    import sys

    from _mpi import ROOT, mpiexec

    # the column in the middle of the tank, where the cut between the ranks' slabs runs
    opts = dict(dp=0.025, t_end=0.06, rest_time=0.0, ramp_end=0.05, x_start=0.75,
                snapshot_times="none", field_interval=0.0)  # fmt: skip
    args = ["run", "moving-column", "--no-progress"]
    for k, v in opts.items():
        args += ["--set", f"{k}={v}"]
    r = subprocess.run(
        [mpiexec(), "-n", "2", sys.executable, "-m", "fsi", *args, "--out", str(tmp_path / "two")],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    one = fsi.run("moving-column", out=tmp_path / "one", progress=False, **opts)
    assert one.ok
    two = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert two["mpi_ranks"] == 2 and two["fluid_over_ranks"] == "distributed"
    h1 = np.genfromtxt(tmp_path / "one" / "history.csv", delimiter=",", names=True)
    h2 = np.genfromtxt(tmp_path / "two" / "history.csv", delimiter=",", names=True)
    assert h1.size == h2.size
    for k in ("eta_m", "eta_around_m", "eta_rear_m", "fx_N"):
        scale = np.abs(h1[k]).max()
        assert scale > 0.0
        np.testing.assert_allclose(h2[k], h1[k], rtol=0, atol=1e-9 * scale, err_msg=k)


def test_velocity_probe_is_the_shepard_mean_of_the_fluid_in_reach():
    # a jittered lattice with v_x = a x round the probe, wall particles (kind 1) racing past
    # it: the gauge must be the kernel-weighted mean over the fluid particles within the
    # support (computed here over every pair, to rounding), close to a x_probe (a linear
    # field), and NaN where no fluid is in reach
    from types import SimpleNamespace

    from fluid_sph.kernels import SUPPORT, kernel_id, w

    dp, h = 0.01, 0.012
    g = np.arange(-6, 7) * dp
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) + [0.8, 0.0, 0.03]
    n = x.shape[0]
    x += np.random.default_rng(5).uniform(-0.4 * dp, 0.4 * dp, size=x.shape)  # every distance
    kind = np.zeros(n, dtype=np.int8)
    kind[::7] = 1
    v = np.zeros((n, 3))
    v[:, 0] = 2.0 * x[:, 0]
    v[kind == 1] = 50.0
    rho = 1000.0 + np.arange(n) % 5
    m = np.full(n, 1000.0 * dp**3)
    support = float(SUPPORT[kernel_id("cubic")]) * h
    fluid = SimpleNamespace(
        state=SimpleNamespace(x=x, v=v, m=m, rho=rho, kind=kind),
        cfg=SimpleNamespace(support=support, h=h, kernel="cubic", dim=3),
    )
    point = x[n // 2].copy()
    got = columns.shepard_velocity(fluid, point)
    r = np.linalg.norm(x - point, axis=1)
    sel = (r < support) & (kind == 0)
    wk = w(r[sel], h, "cubic", 3) * m[sel] / rho[sel]
    ref = (wk[:, None] * v[sel]).sum(axis=0) / wk.sum()
    assert np.allclose(got, ref, rtol=1e-13, atol=1e-15)
    # Shepard's mean of a linear field is a times the weighted mean position: within the
    # jitter (0.4 dp) of the probe
    assert abs(got[0] - 2.0 * point[0]) < 2.0 * 0.4 * dp
    assert np.all(np.isnan(columns.shepard_velocity(fluid, point + [1.0, 0.0, 0.0])))
