"""Tests of fsi.output: history CSV, particle XDMF/HDF5, summary JSON, plots, progress, log."""

from __future__ import annotations

import io
import json
import math
import sys
import xml.etree.ElementTree as ET
from types import SimpleNamespace

import h5py
import meshio
import numpy as np
import pytest

from fsi import output
from fsi.output import (
    HistoryWriter,
    ParticleWriter,
    Progress,
    RunLog,
    axis_label,
    plot_history,
    read_history,
    to_jsonable,
    write_summary,
)

# ------------------------------------------------------------------------------------------
# history
# ------------------------------------------------------------------------------------------


def test_history_flushes_every_row_and_round_trips(tmp_path):
    cols = ["t", "step", "tip_disp_m", "force_N"]
    w = HistoryWriter(tmp_path, cols)
    assert w.path == tmp_path / "history.csv"
    # header is on disk before any row
    assert (tmp_path / "history.csv").read_text() == "t,step,tip_disp_m,force_N\n"
    rows = [
        [0.0, 0, 0.0, 0.1],
        [1e-5, np.int64(1), np.float64(1 / 3), float("nan")],
        [2e-5, 2, -math.pi * 1e-7, np.float32(2.5)],
    ]
    for k, r in enumerate(rows):
        w.write(r)
        # read back while the writer is still open: everything written so far is there
        h = read_history(tmp_path)
        assert list(h) == cols
        assert len(h["t"]) == k + 1
    assert not w.closed
    h = read_history(tmp_path / "history.csv")
    assert h["step"].dtype == np.int64
    np.testing.assert_array_equal(h["step"], [0, 1, 2])
    # repr-exact: bit-for-bit round trip
    assert h["tip_disp_m"][1] == 1 / 3
    assert h["tip_disp_m"][2] == -math.pi * 1e-7
    assert math.isnan(h["force_N"][1])
    assert h["force_N"][2] == 2.5
    w.write({"t": 3e-5, "step": 3, "tip_disp_m": 1.0, "force_N": math.inf})
    w.close()
    w.close()  # idempotent
    h = read_history(tmp_path)
    assert h["force_N"][3] == math.inf
    with pytest.raises(RuntimeError):
        w.write([0, 0, 0, 0])


def test_history_errors_and_format(tmp_path):
    with pytest.raises(ValueError):
        HistoryWriter(tmp_path / "h.csv", ["a", "a"])
    with pytest.raises(ValueError):
        HistoryWriter(tmp_path / "h.csv", ["a,b"])
    with HistoryWriter(tmp_path / "sub" / "h.csv", ["t", "x"], float_format="%.10g") as w:
        with pytest.raises(ValueError):
            w.write([1.0])
        with pytest.raises(ValueError):
            w.write({"t": 1.0})
        w.write([1 / 3, 2.0])
    assert (tmp_path / "sub" / "h.csv").read_text().splitlines()[1] == "0.3333333333,2"


def test_read_history_ignores_truncated_last_line(tmp_path):
    p = tmp_path / "history.csv"
    p.write_text("t,x\n0.0,1.0\n1.0,2.0\n2.0,3.")  # crash in the middle of a row
    h = read_history(p)
    np.testing.assert_array_equal(h["t"], [0.0, 1.0])
    p.write_text("t,x\n")
    assert read_history(p)["x"].shape == (0,)


# ------------------------------------------------------------------------------------------
# particles
# ------------------------------------------------------------------------------------------


def _frames(dim, rng):
    out = []
    for k, n in enumerate([5, 8, 3]):
        x = rng.random((n, dim))
        fields = {
            "rho": 1000.0 + rng.random(n),
            "velocity": rng.standard_normal((n, dim)),
            "id": np.arange(n, dtype=np.int32) + 10 * k,
            "free_surface": rng.random(n) > 0.5,
        }
        out.append((0.1 * k, x, fields))
    return out


def _read_all_frames_with_meshio(xdmf):
    """meshio reads only the first grid's mesh; point it at each grid in turn."""
    frames = []
    with meshio.xdmf.TimeSeriesReader(xdmf) as reader:
        for k in range(reader.num_steps):
            reader.mesh_grid = reader.collection[k]
            points, cells = reader.read_points_cells()
            t, point_data, _ = reader.read_data(k)
            frames.append((t, points, cells, point_data))
    return frames


@pytest.mark.parametrize("dim", [2, 3])
def test_particles_round_trip(tmp_path, dim):
    rng = np.random.default_rng(dim)
    frames = _frames(dim, rng)
    w = ParticleWriter(tmp_path, dim=dim)
    for k, (t, x, f) in enumerate(frames):
        w.write(t, x, f)
        # readable after every frame, while the writer is still open
        with meshio.xdmf.TimeSeriesReader(tmp_path / "particles.xdmf") as r:
            assert r.num_steps == k + 1
    w.close()
    assert not list(tmp_path.glob("*.tmp"))

    got = _read_all_frames_with_meshio(tmp_path / "particles.xdmf")
    assert len(got) == len(frames)
    for (t, x, f), (tr, pts, cells, pd) in zip(frames, got, strict=True):
        n = len(x)
        assert tr == t
        assert pts.shape == (n, 3)
        np.testing.assert_array_equal(pts[:, :dim], x)
        if dim == 2:
            np.testing.assert_array_equal(pts[:, 2], 0.0)
        assert cells[0].type == "vertex"
        np.testing.assert_array_equal(cells[0].data.ravel(), np.arange(n))
        np.testing.assert_array_equal(pd["rho"], f["rho"])
        assert pd["velocity"].shape == (n, 3)
        np.testing.assert_array_equal(pd["velocity"][:, :dim], f["velocity"])
        if dim == 2:
            np.testing.assert_array_equal(pd["velocity"][:, 2], 0.0)
        np.testing.assert_array_equal(pd["id"], f["id"])
        assert pd["id"].dtype == np.int32
        np.testing.assert_array_equal(pd["free_surface"], f["free_surface"].astype(np.uint8))

    # the XDMF text itself: temporal collection, Polyvertex, XYZ, attribute types
    root = ET.parse(tmp_path / "particles.xdmf").getroot()
    coll = root.find("Domain/Grid")
    assert coll.get("CollectionType") == "Temporal"
    grids = coll.findall("Grid")
    assert [float(g.find("Time").get("Value")) for g in grids] == [f[0] for f in frames]
    for g, (_, x, _) in zip(grids, frames, strict=True):
        topo = g.find("Topology")
        assert topo.get("TopologyType") == "Polyvertex"
        assert topo.get("NumberOfElements") == str(len(x))
        assert g.find("Geometry").get("GeometryType") == "XYZ"
        kinds = {a.get("Name"): a.get("AttributeType") for a in g.findall("Attribute")}
        assert kinds == {
            "rho": "Scalar",
            "velocity": "Vector",
            "id": "Scalar",
            "free_surface": "Scalar",
        }

    # and with h5py directly
    with h5py.File(tmp_path / "particles.h5", "r") as h:
        for k, (t, x, f) in enumerate(frames):
            assert h[f"Step{k}"].attrs["time"] == t
            np.testing.assert_array_equal(h[f"Step{k}/points"][:, :dim], x)
            np.testing.assert_array_equal(h[f"Step{k}/fields/velocity"][:, :dim], f["velocity"])
        assert sorted(h["connectivity"]) == ["N3", "N5", "N8"]


def test_particles_tensor_matrix_and_errors(tmp_path):
    w = ParticleWriter(tmp_path, name="cloud")  # dim from the first frame
    n = 4
    stress = np.arange(n * 4, dtype=float).reshape(n, 2, 2)
    w.write(0.0, np.zeros((n, 2)), {"stress": stress, "extra": np.ones((n, 5))})
    assert w.dim == 2
    with pytest.raises(ValueError):
        w.write(0.1, np.zeros((n, 3)))
    with pytest.raises(ValueError):
        w.write(0.1, np.zeros((n, 2)), {"rho": np.zeros(n + 1)})
    with pytest.raises(ValueError):
        w.write(0.1, np.zeros((n, 2)), {"a/b": np.zeros(n)})
    w.write(0.2, np.zeros((0, 2)), {"rho": np.zeros(0)})  # an empty cloud is fine
    w.close()
    with pytest.raises(RuntimeError):
        w.write(0.3, np.zeros((n, 2)))
    root = ET.parse(tmp_path / "cloud.xdmf").getroot()
    attrs = root.find("Domain/Grid/Grid").findall("Attribute")
    assert {a.get("Name"): a.get("AttributeType") for a in attrs} == {
        "stress": "Tensor",
        "extra": "Matrix",
    }
    with h5py.File(tmp_path / "cloud.h5", "r") as h:
        s = h["Step0/fields/stress"][()].reshape(n, 3, 3)
        np.testing.assert_array_equal(s[:, :2, :2], stress)
        np.testing.assert_array_equal(s[:, 2, :], 0.0)
        assert h["Step1/points"].shape == (0, 3)


# ------------------------------------------------------------------------------------------
# summary
# ------------------------------------------------------------------------------------------


def test_summary_numpy_types_and_nan(tmp_path):
    summary = {
        "scene": "dam_break",
        "params": {"h": np.float64(0.01), "n": np.int32(7), "flag": np.bool_(True)},
        "max_disp_m": np.float32(0.5),
        "series": np.array([1.0, np.nan, np.inf, -np.inf]),
        "grid": np.arange(4).reshape(2, 2),
        "nan": float("nan"),
        "tuple": (1, 2.5),
        "path": tmp_path,
        3: "int key",
    }
    p = write_summary(tmp_path, summary)
    assert p == tmp_path / "summary.json"
    text = p.read_text()
    assert "NaN" not in text and "Infinity" not in text
    d = json.loads(text)
    assert d["params"] == {"h": 0.01, "n": 7, "flag": True}
    assert d["max_disp_m"] == 0.5
    assert d["series"] == [1.0, "nan", "inf", "-inf"]
    assert d["grid"] == [[0, 1], [2, 3]]
    assert d["nan"] == "nan"
    assert d["tuple"] == [1, 2.5]
    assert d["path"] == str(tmp_path)
    assert d["3"] == "int key"
    assert not list(tmp_path.glob("*.tmp"))
    # overwrite in place
    write_summary(tmp_path / "summary.json", {"a": 1})
    assert json.loads(p.read_text()) == {"a": 1}
    assert to_jsonable(np.complex128(1 + 2j)) == [1.0, 2.0]


# ------------------------------------------------------------------------------------------
# plot
# ------------------------------------------------------------------------------------------


def test_axis_label():
    assert axis_label("tip_disp_x_m") == "tip disp x [m]"
    assert axis_label("p_gauge_Pa") == "p gauge [Pa]"
    assert axis_label("fx_N") == "fx [N]"
    assert axis_label("u_m_s") == "u [m/s]"
    assert axis_label("energy") == "energy"


def test_plot_history_png(tmp_path):
    t = np.linspace(0.0, 1.0, 50)
    history = {
        "t": t,
        "step": np.arange(50),
        "tip_disp_m": 0.01 * np.sin(t),
        "force_N": 3.0 * t,
    }
    refs = [
        SimpleNamespace(column="tip_disp_m", label="paper", values=0.01 * t, t=t),
        SimpleNamespace(column="force_N", label="static", values=2.0, t=None),
        SimpleNamespace(column="other", label="ignored", values=1.0, t=None),
    ]
    p = plot_history(
        history,
        ["tip_disp_m", "force_N", "missing_Pa"],
        refs,
        tmp_path / "plots" / "h.png",
        "test run",
    )
    assert p.exists()
    data = p.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 5000
    # no pyplot state left behind
    assert (
        "matplotlib.pyplot" not in sys.modules
        or not __import__("matplotlib.pyplot").pyplot.get_fignums()
    )
    # default columns: everything but t and step
    p2 = plot_history(history, None, [], tmp_path / "all.png", "")
    assert p2.stat().st_size > 0


def test_plot_with_scene_reference(tmp_path):
    from fsi.scene import Reference

    t = np.linspace(0, 1, 5)
    p = plot_history(
        {"t": t, "x_m": t},
        ["x_m"],
        [Reference("x_m", "ref", np.float64(0.5))],
        tmp_path / "r.png",
        "r",
    )
    assert p.stat().st_size > 0


# ------------------------------------------------------------------------------------------
# progress
# ------------------------------------------------------------------------------------------


def test_progress_plain_lines():
    s = io.StringIO()  # not a TTY -> plain lines
    p = Progress(1.0, desc="scene", interval_s=3600.0, stream=s)
    assert p.mode == "lines"
    for k in range(1, 1001):
        p.update(k * 5e-4, k, {"dt": 5e-4})
    first = s.getvalue().splitlines()
    assert len(first) == 1  # one at the start, then throttled by interval_s
    p.close()
    p.close()
    lines = s.getvalue().splitlines()
    assert len(lines) == 2
    last = lines[-1]
    assert "ETA" in last and "[scene]" in last and "steps/s" in last
    assert "t=0.5/1 s (50.0%)" in last
    assert "step 1000" in last and "dt=0.0005" in last and last.endswith("done")


def test_progress_interval_and_off():
    s = io.StringIO()
    p = Progress(2.0, stream=s, interval_s=0.0)
    for k in range(1, 4):
        p.update(0.1 * k, k)
    assert "ETA" in s.getvalue()
    s2 = io.StringIO()
    q = Progress(2.0, enabled=False, stream=s2)
    q.update(1.0, 1)
    q.close()
    assert s2.getvalue() == ""


class FakeClock:
    """A ``time.monotonic`` stand-in: advances by ``tick`` s per read and when told; counts
    its reads."""

    def __init__(self, tick=1e-6):
        self.now = 1000.0
        self.tick = tick
        self.reads = 0

    def __call__(self):
        self.reads += 1
        self.now += self.tick
        return self.now


def test_progress_keeps_printing_when_first_steps_are_fast(monkeypatch):
    """A few very fast steps must not make the clock-read period so long that the slow
    steps after them are never reported (the period grows at most twofold per read)."""
    clock = FakeClock()
    monkeypatch.setattr(output.time, "monotonic", clock)
    s = io.StringIO()
    p = Progress(1.0, stream=s, interval_s=0.01)
    for k in range(1, 21):  # very fast steps: no simulated wall time passes
        p.update(k * 1e-3, k)
    for k in range(21, 101):  # then 3 ms of wall time per step
        clock.now += 0.003
        p.update(k * 1e-3, k)
    # 80 steps x 3 ms = 0.24 s at one line per 0.01 s: at least 3 lines however k adapted
    assert len(s.getvalue().splitlines()) >= 3


def test_progress_tqdm_bar():
    s = io.StringIO()
    p = Progress(1.0, enabled=True, desc="bar", stream=s)
    assert p.mode == "bar"
    for k in range(1, 101):
        p.update(0.01 * k, k)
    p.close()
    assert "100%" in s.getvalue()


def test_progress_update_reads_the_clock_rarely(monkeypatch):
    """update() only stores its arguments on most calls: the clock is read on about one call
    in k, k adapted to the step rate up to 1000 (what keeps it cheap; the time per call is
    measured by benchmarks/bench_output.py, not here). With no wall time passing between
    1 us of wall time per clock read (a very fast loop), k doubles per read up to 1000:
    200,000 calls read the clock about 200 + 10 times."""
    clock = FakeClock()
    monkeypatch.setattr(output.time, "monotonic", clock)
    p = Progress(1e9, stream=io.StringIO(), interval_s=3600.0)
    reads0 = clock.reads
    n = 200_000
    for k in range(n):
        p.update(float(k), k)
    reads = clock.reads - reads0
    assert p._every == Progress._MAX_EVERY
    assert reads <= n / Progress._MAX_EVERY + 20  # the doubling phase: log2(1000) = 10 reads
    assert reads >= n / Progress._MAX_EVERY


# ------------------------------------------------------------------------------------------
# run log
# ------------------------------------------------------------------------------------------


def test_runlog(tmp_path):
    echo = io.StringIO()
    log = RunLog(tmp_path, echo=echo)
    log.log("start")
    # flushed per line: visible before close
    assert "INFO start" in (tmp_path / "run.log").read_text()
    log.warning("guard: particle left domain\nat x=1.0")
    log.close()
    text = (tmp_path / "run.log").read_text().splitlines()
    assert len(text) == 3
    assert " WARN guard: particle left domain" in text[1]
    assert text[2] == "    at x=1.0"
    assert echo.getvalue().count("\n") == 3
    with RunLog(tmp_path / "run.log") as log2:  # appends
        log2.error("boom")
    assert len((tmp_path / "run.log").read_text().splitlines()) == 4
