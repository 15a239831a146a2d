"""fsi sweep: grid and range parsing, validation before any run, resumption after a killed
sweep, failed-run recording, tables, the Pareto front and the advisor (issue 10).

Most tests work on synthetic summary.json folders; one starts real (tiny) runs as processes.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest

from fsi import cli, sweep
from fsi.params import ParameterError
from fsi.scenes import hydrostatic_tank

PARAMS = hydrostatic_tank.PARAMS


# ------------------------------------------------------------------------------ parsing


def test_list_axis_converts_and_keeps_order():
    a = sweep.parse_axis("eos=tait,gruneisen", PARAMS)
    assert a == sweep.Axis("eos", ("tait", "gruneisen"))
    a = sweep.parse_axis("dim=3,2", PARAMS)
    assert a.values == (3, 2) and all(type(v) is int for v in a.values)
    a = sweep.parse_axis("h-factor=1.05, 1.2", PARAMS)  # dashes and spaces are tolerated
    assert a == sweep.Axis("h_factor", (1.05, 1.2))


@pytest.mark.parametrize(
    "spec, expected",
    [
        # HI included; rounded to 12 digits so 1.05 + 2 * 0.05 is 1.15, not 1.1500000000000001
        ("h_factor=1.05:1.3:0.05", [1.05, 1.1, 1.15, 1.2, 1.25, 1.3]),
        ("dp=0.02:0.01:-0.005", [0.02, 0.015, 0.01]),  # a negative step counts down
        ("dt_scale=0.1:1.0:0.3", [0.1, 0.4, 0.7, 1.0]),
        ("dt_scale=0.1:0.95:0.3", [0.1, 0.4, 0.7]),  # HI off the step: stops below it
        ("sound_speed=0:0:1", [0.0]),  # LO == HI: one value
    ],
)
def test_range_expands_exactly(spec, expected):
    assert list(sweep.parse_axis(spec, PARAMS).values) == expected


@pytest.mark.parametrize(
    "spec, words",
    [
        ("h_factor", ["expects NAME="]),  # no '='
        ("bogus=1,2", ["'bogus'", "not a parameter", "known:"]),  # unknown axis
        ("h_factor=", ["no values", "empty grid", "[1, 3]"]),  # empty grid
        ("h_factor=1.1,,1.2", ["empty value"]),
        ("h_factor=1.1,0.5", ["'h_factor'", "0.5", "[1, 3]"]),  # out of range: name, value, range
        ("h_factor=1.1,abc", ["'h_factor'", "abc", "not a valid float"]),
        ("h_factor=1.1,nan", ["'h_factor'", "nan"]),
        ("dp=0.02,inf", ["'dp'", "inf"]),
        ("h_factor=1.1,1.10", ["twice"]),
        ("h_factor=1:2", ["malformed range", "LO:HI:STEP"]),
        ("h_factor=1:2:0", ["STEP = 0"]),
        ("h_factor=1.3:1.0:0.1", ["points away"]),
        ("h_factor=1:x:0.1", ["HI", "not a number"]),
        ("h_factor=1:2:nan", ["STEP", "not a finite number"]),
        ("h_factor=1:3:1e-6", ["at most 1000"]),
        ("h_factor=1:3.5:0.5", ["'h_factor'", "3.5", "[1, 3]"]),  # a range value out of range
        ("eos=a:b:c", ["numeric parameter"]),
        ("dim=2:3:1", ["numeric parameter"]),  # dim has choices: list them
    ],
)
def test_bad_axis_is_a_clear_error(spec, words):
    with pytest.raises(ParameterError) as e:
        sweep.parse_axis(spec, PARAMS)
    for w in words:
        assert w in str(e.value), (spec, str(e.value))


def test_int_range_needs_whole_numbers():
    from fsi.params import Param

    n = Param("n", 3, "-", "a count", low=1, high=100)
    assert sweep.parse_range("n", "1:7:3", n) == [1, 4, 7]
    with pytest.raises(ParameterError, match="whole"):
        sweep.parse_range("n", "1:7:1.5", n)


def test_grid_is_the_product_last_axis_fastest_or_the_zip():
    a = sweep.Axis("dp", (0.02, 0.01))
    b = sweep.Axis("eos", ("gruneisen", "tait", "linear"))
    g = sweep.build_grid([a, b])
    assert len(g) == 6
    assert g[:3] == [{"dp": 0.02, "eos": e} for e in ("gruneisen", "tait", "linear")]
    c = sweep.Axis("h_factor", (1.1, 1.2))
    assert sweep.build_grid([a, c], zip_axes=True) == [
        {"dp": 0.02, "h_factor": 1.1},
        {"dp": 0.01, "h_factor": 1.2},
    ]
    with pytest.raises(ParameterError, match="dp: 2 values, eos: 3 values"):
        sweep.build_grid([a, b], zip_axes=True)
    with pytest.raises(ParameterError, match="at least one axis"):
        sweep.build_grid([])
    # paired axes may repeat a value, not a point
    d = sweep.Axis("eos", ("tait", "tait"))
    assert len(sweep.build_grid([a, d], zip_axes=True)) == 2
    with pytest.raises(ParameterError, match="dp=0.02, eos=tait appears twice"):
        sweep.build_grid([sweep.Axis("dp", (0.02, 0.02)), d], zip_axes=True)
    assert sweep.parse_axis("eos=tait,tait", PARAMS, allow_repeats=True).values == d.values


@pytest.mark.parametrize(
    "text, value",
    [("5%", 0.05), ("0.05", 0.05), (" 12.5 % ", 0.125), ("0", 0.0), ("1e-3", 1e-3)],
)
def test_tolerance_parses_percent_and_fraction(text, value):
    assert sweep.parse_tolerance(text) == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("text", ["abc", "5%%", "", "nan", "inf%", "-1%"])
def test_tolerance_not_a_number_is_refused(text):
    with pytest.raises(ParameterError, match="--advise"):
        sweep.parse_tolerance(text)


def test_plan_validates_everything_and_picks_the_reference():
    plan = sweep.plan_sweep(
        "hydrostatic-tank",
        ["dp=0.05,0.025", "eos=gruneisen,tait"],
        {"dim": "2", "t_end": "0.02"},
        ref="dp=0.025,eos=tait",
        map_axes="",
    )
    assert plan.ref_index == 3 and plan.points[3] == {"dp": 0.025, "eos": "tait"}
    assert plan.map_axes == ("dp", "eos")
    assert plan.case(1) == "dp=0.05_eos=tait"
    # every grid point resolved: the scene's defaults plus fixed settings plus the point
    assert plan.values[1]["t_end"] == 0.02 and plan.values[1]["tank_width"] == 0.5
    bad = [
        (dict(grid=["dp=0.05"], fixed={"dp": "0.02"}), "both an axis"),
        (dict(grid=["dp=0.05", "dp=0.02"]), "more than once"),
        (dict(grid=["dp=0.05"], fixed={"t_end": "-1"}), "'t_end'"),
        (dict(grid=["dp=0.05"], ref="dp=0.02"), "matches no grid point"),
        (dict(grid=["dp=0.05"], ref="eos=tait"), "not an axis"),
        (dict(grid=["dp=0.05"], ref="dp"), "NAME=VALUE"),
        (dict(grid=["dp=0.05"], map_axes="eos"), "not a swept axis"),
        (dict(grid=["dp=0.05"], map_axes="dp,dp"), "distinct"),
    ]
    for kw, words in bad:
        with pytest.raises(ParameterError, match=words):
            sweep.plan_sweep("hydrostatic-tank", kw.pop("grid"), kw.pop("fixed", {}), **kw)
    with pytest.raises(ValueError, match="unknown scene"):
        sweep.plan_sweep("no-such-scene", ["dp=0.05"])


def test_worker_layout_never_oversubscribes():
    assert sweep.worker_layout(10, None, None, cores=8) == (8, 1)
    assert sweep.worker_layout(3, None, None, cores=8) == (3, 2)  # 3 runs share 8 cores
    assert sweep.worker_layout(10, 2, None, cores=8) == (2, 4)
    assert sweep.worker_layout(10, None, 4, cores=8) == (2, 4)
    for jobs, threads, words in [(4, 4, "exceeds the 8 cores"), (0, None, "--jobs"),
                                 (None, 0, "--threads"), (9, None, "exceeds")]:  # fmt: skip
        with pytest.raises(ParameterError, match=words):
            sweep.worker_layout(10, jobs, threads, cores=8)


# ------------------------------------------------------------------- synthetic results


def _summary(values, status="completed", err=0.01, wall=1.0, n=100, steps=50, diag=None):
    s = {
        "scene": "hydrostatic-tank",
        "status": status,
        "parameters": values,
        "wall_time_s": wall,
        "particles": {"total": n, "fluid": n // 2, "boundary": n - n // 2},
        "fluid_steps": steps,
        "results": {
            "p_probe_relative_error": err,
            "p_bed_rms_Pa": 100 * abs(err),
            "p_probe_Pa": 4000.0,  # neither 'error' nor 'rms': not an error column
            "error": "text is not numeric",  # skipped: not a number
        },
    }
    if diag:
        s["diagnosis"] = {"quantity": diag, "message": f"run stopped: {diag}"}
    return s


def _write(folder, summary):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "summary.json").write_text(json.dumps(summary))


def test_finished_runs_are_found_and_others_rerun(tmp_path):
    plan = sweep.plan_sweep(
        "hydrostatic-tank", ["dp=0.05,0.025,0.02"], {"dim": "2", "t_end": "0.02"}
    )
    _write(tmp_path / "run_000", _summary(plan.values[0]))  # point 0, finished
    other = dict(plan.values[1], h_factor=1.3)  # a finished run of other parameters
    _write(tmp_path / "run_001", _summary(other))
    _write(tmp_path / "run_007", _summary(plan.values[2], status="unstable", diag="energy"))
    (tmp_path / "run_009").mkdir()  # a crashed run: no summary.json
    folders, done = sweep.assign_folders(plan, tmp_path)
    names = [f.name for f in folders]
    # point 0 in its folder; point 1 not run (run_001 holds other parameters, left alone:
    # it gets a fresh folder); point 2 found in run_007 (unstable counts as finished)
    assert done == [True, False, True]
    assert names[0] == "run_000" and names[2] == "run_007"
    assert names[1] not in ("run_000", "run_001", "run_007")
    rec = sweep.record_from_folder(tmp_path / "run_007")
    assert rec["status"] == "unstable" and rec["diagnosis_quantity"] == "energy"
    assert set(rec["errors"]) == {"p_probe_relative_error", "p_bed_rms_Pa"}
    rec = sweep.record_from_folder(tmp_path / "run_009", rc=1, log_tail="Traceback\nBoom: x\n")
    assert rec["status"] == "failed" and rec["diagnosis"] == "exit code 1: Boom: x"
    assert rec["diagnosis_quantity"] == "crash"


def _rows(specs):
    """Rows as run_sweep makes them: (dp, status, error, wall)."""
    plan = sweep.plan_sweep("hydrostatic-tank", [f"dp={','.join(str(s[0]) for s in specs)}"])
    rows = []
    for i, (dp, status, err, wall) in enumerate(specs):
        if status == "failed":
            rec = sweep.record_from_folder(_nowhere(), rc=1, log_tail="crash")
        else:
            rec = {
                "status": status,
                "errors": {"p_probe_relative_error": err, "p_bed_rms_Pa": 100 * abs(err)},
                "wall_time_s": wall,
                "particles": int(1 / dp**2),
                "steps": 100,
                "diagnosis_quantity": "energy" if status == "unstable" else None,
                "diagnosis": "run stopped: energy" if status == "unstable" else None,
            }
        rows.append(sweep.make_row(plan, i, _nowhere() / f"run_{i:03d}", rec, False))
    return plan, rows


def _nowhere():
    import pathlib

    return pathlib.Path("/nonexistent-sweep-dir")


def test_pareto_front_on_synthetic_points():
    # (error, wall): a dominates b (both lower); c trades error for time; d ties a's error but
    # is slower (dominated); e is not finite (never on the front)
    err = [0.10, 0.20, 0.02, 0.10, math.nan, 0.30]
    wall = [1.0, 2.0, 5.0, 3.0, 0.1, 0.5]
    assert sweep.pareto_front(err, wall) == [True, False, True, False, False, True]
    # identical points do not dominate each other
    assert sweep.pareto_front([0.1, 0.1], [1.0, 1.0]) == [True, True]
    with pytest.raises(ValueError, match="length"):
        sweep.pareto_front([0.1], [1.0, 2.0])


def test_advisor_relative_error_column_reads_fractions():
    plan, rows = _rows([
        (0.04, "completed", 0.12, 1.0),
        (0.03, "completed", -0.045, 2.0),  # within 5% (|-0.045| <= 0.05), cheapest within
        (0.02, "completed", 0.01, 8.0),  # within, most accurate, dearer
        (0.015, "unstable", 0.0, 0.5),  # a stopped run never counts, even with a small error
        (0.01, "failed", None, None),
    ])  # fmt: skip
    a = sweep.advise(rows, 0.05)
    assert a.metric == "p_probe_relative_error" and a.relative and a.threshold == 0.05
    assert a.cheapest["run"] == "run_001" and [r["run"] for r in a.within] == ["run_001", "run_002"]
    assert a.closest["run"] == "run_002"
    text = a.text(plan.axis_names)
    assert "cheapest within 5%: run_001 (dp=0.03)" in text
    assert "2 of 3 completed runs are within 5%" in text
    # tighter than any run: says so and names the closest
    a = sweep.advise(rows, 0.005)
    assert a.cheapest is None and a.closest["run"] == "run_002"
    assert "none of the 3 completed runs is within 0.5%; closest: run_002" in a.text(["dp"])


def test_advisor_other_columns_are_relative_to_the_best_run():
    _, rows = _rows([
        (0.04, "completed", 0.12, 1.0),  # rms 12
        (0.03, "completed", 0.0104, 2.0),  # rms 1.04: within 5% of the best (1.0)
        (0.02, "completed", 0.01, 8.0),  # rms 1.0: the best
    ])  # fmt: skip
    a = sweep.advise(rows, 0.05, metric="p_bed_rms_Pa")
    assert not a.relative and a.threshold == pytest.approx(1.05, rel=1e-12)
    assert a.cheapest["run"] == "run_001"
    assert sweep.advise(rows, 0.03, metric="p_bed_rms_Pa").cheapest["run"] == "run_002"
    with pytest.raises(ParameterError, match="not an error column; columns: p_probe"):
        sweep.advise(rows, 0.05, metric="p_probe_Pa")


def test_tables_csv_md_json_and_plots(tmp_path):
    plan, rows = _rows([
        (0.04, "completed", 0.12, 1.0),
        (0.02, "completed", -0.03, 4.0),
        (0.01, "unstable", 0.5, 0.2),
    ])  # fmt: skip
    plan.ref_index = 1
    plan.map_axes = ("dp",)
    meta = plan.meta()
    sweep.write_tables(tmp_path, meta, rows, notes=["## Advisor\n\ntext"])
    with open(tmp_path / "sweep.csv") as f:
        table = list(csv.DictReader(f))
    assert [r["status"] for r in table] == ["completed", "completed", "unstable"]
    assert [r["dp"] for r in table] == ["0.04", "0.02", "0.01"]
    # ER/ER_ref = |error| / |error of the reference| (run_001: |-0.03|), as Tables 5 and 7
    er = [float(r["ER/ER_ref p_probe_relative_error"]) for r in table]
    assert er == pytest.approx([4.0, 1.0, 0.5 / 0.03], rel=1e-9)
    assert table[2]["diagnosis_quantity"] == "energy"
    md = (tmp_path / "sweep.md").read_text()
    assert "reference run `run_001` (dp=0.02)" in md and "## Stability map" in md
    assert "| run_002 | 0.01 | unstable |" in md and "stop: energy" in md and "## Advisor" in md
    meta2, rows2 = sweep.load_study(tmp_path)
    assert meta2["ref_run"] == "run_001" and rows2[1]["errors"]["p_probe_relative_error"] == -0.03
    pngs = sweep.write_plots(tmp_path, meta, rows)
    names = sorted(p.name for p in pngs)
    assert names == ["sweep_dp.png", "sweep_map.png", "sweep_pareto.png", "sweep_wall_time_dp.png"]
    assert all(p.stat().st_size > 5000 for p in pngs)  # a drawn figure, not an empty file


def test_plot_axes_name_the_parameters_units():
    """The sweep's plots label an axis with the scene's unit for it (none for a dimensionless
    or categorical parameter), so a map over sound speed and dp reads at a glance."""
    labels = sweep.parameter_labels("hydrostatic-tank", ["sound_speed", "dp", "eos", "h_factor"])
    assert labels == {
        "sound_speed": "sound_speed [m/s]",
        "dp": "dp [m]",
        "eos": "eos",
        "h_factor": "h_factor",
    }


def test_cli_advise_reads_a_sweep_folder(tmp_path, capsys):
    plan, rows = _rows([(0.04, "completed", 0.12, 1.0), (0.02, "completed", 0.03, 4.0)])
    sweep.write_tables(tmp_path, plan.meta(), rows)
    assert cli.main(["advise", str(tmp_path), "--within", "5%"]) == 0
    out = capsys.readouterr().out
    assert "cheapest within 5%: run_001 (dp=0.02)" in out
    assert cli.main(["advise", str(tmp_path), "--within", "five"]) == 2
    assert "--within = 'five' is not a number" in capsys.readouterr().err
    assert cli.main(["advise", str(tmp_path), "--within", "5%", "--metric", "x"]) == 2
    assert cli.main(["advise", str(tmp_path / "none"), "--within", "5%"]) == 2
    assert "sweep.json" in capsys.readouterr().err


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--grid", "bogus=1,2"], "'bogus'"),
        (["--grid", "h_factor=1.1,9"], "'h_factor' = '9' is outside the allowed range [1, 3]"),
        (["--grid", "h_factor="], "empty grid"),
        (["--grid", "h_factor=1:2"], "malformed range"),
        (["--vary", "h_factor"], "expects NAME="),  # --vary is an alias of --grid
        (["--grid", "h_factor=1.1,1.2", "--grid", "dp=0.05", "--zip"], "equal length"),
        (["--grid", "h_factor=1.1", "--advise", "abc"], "not a number"),
        (["--grid", "h_factor=1.1", "--ref", "h_factor=1.2"], "matches no grid point"),
        (["--grid", "h_factor=1.1", "--jobs", "64"], "exceeds"),
        (["--grid", "h_factor=1.1", "--set", "t_end=nan"], "'t_end'"),
        ([], "at least one axis"),
    ],
)
def test_cli_sweep_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, extra, words):
    out = tmp_path / "sw"
    argv = ["sweep", "hydrostatic-tank", "--dim", "2", "--out", str(out), *extra]
    assert cli.main(argv) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()


# --------------------------------------------------------------- real runs as processes


def _sweep_cmd(out):
    # three points, paired: completes; refused by the scene's build (probe above the water:
    # exit 2, recorded as failed); stopped by the density guard at step 1 (exit 3: the
    # Gruneisen surface starts at rho = 970 kg/m^3, below density_min = 0.99 rho0)
    return [
        sys.executable, "-m", "fsi", "sweep", "hydrostatic-tank", "--dim", "2", "--dp", "0.05",
        "--t-end", "0.02", "--set", "water_depth=0.2", "--zip",
        "--grid", "probe_height=0.02,0.3,0.04", "--grid", "density_min=0.5,0.5,0.99",
        "--out", str(out), "--jobs", "1", "--advise", "10%",
    ]  # fmt: skip


def _finished(out):
    try:
        rows = json.loads((out / "sweep.json").read_text())["rows"]
    except (OSError, ValueError, KeyError):
        return []
    return [r for r in rows if r["status"] in ("completed", "unstable", "failed")]


def test_killed_sweep_resumes_and_records_failed_runs(tmp_path):
    out = tmp_path / "sw"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(_sweep_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)  # fmt: skip
    t0 = time.monotonic()
    while not _finished(out) and p.poll() is None and time.monotonic() - t0 < 300:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)  # Ctrl-C right after the first run finished
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted" in err
    first = _finished(out)
    assert [r["run"] for r in first] == ["run_000"] and first[0]["status"] == "completed"
    summary0 = out / "run_000" / "summary.json"
    stamp = summary0.stat().st_mtime_ns
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert rows[1]["status"] in ("interrupted", "not run")  # killed or never started
    assert not (out / "run_001" / "summary.json").exists()
    with open(out / "sweep.csv") as f:  # the table of the killed sweep is readable
        assert [r["status"] for r in csv.DictReader(f)][0] == "completed"

    q = subprocess.run(_sweep_cmd(out), capture_output=True, text=True, timeout=300)
    assert q.returncode == 0, q.stderr
    assert summary0.stat().st_mtime_ns == stamp  # the finished run was not run again
    assert "run_000 probe_height=0.02_density_min=0.5: completed (resumed)" in q.stdout
    assert "2 run, 1 resumed" in q.stdout
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert [r["status"] for r in rows] == ["completed", "failed", "unstable"]
    assert rows[1]["diagnosis_quantity"] == "bad input" and "probe_height" in rows[1]["diagnosis"]
    assert rows[2]["diagnosis_quantity"] == "density ratio rho/rho0"
    assert "run stopped at step 1" in rows[2]["diagnosis"]
    # the advisor only considers the completed run
    assert "cheapest within 10%: run_000" in q.stdout or "closest: run_000" in q.stdout
    md = (out / "sweep.md").read_text()
    assert "density ratio" in md and "1 completed, 1 stopped by a guard, 1 failed" in md


def test_scene_named_primary_error_comes_first():
    """The advisor's default metric is the scene's figure of merit, not the first key."""
    from fsi.sweep import error_columns

    s = {"results": {"energy_error_estimate_J": 1.0, "front_rms_m": 0.1,
                     "primary_error_metric": "front_rms_m", "label": "x"}}  # fmt: skip
    assert error_columns(s) == ["front_rms_m", "energy_error_estimate_J"]
    s["results"]["primary_error_metric"] = "missing"
    assert error_columns(s) == ["energy_error_estimate_J", "front_rms_m"]


def _png_height(path) -> int:
    """Height in pixels from a PNG's IHDR chunk (bytes 20-24, big-endian)."""
    with open(path, "rb") as f:
        head = f.read(24)
    return int.from_bytes(head[20:24], "big")


def test_an_error_no_run_measured_gets_no_panel(tmp_path):
    # a column that is NaN in every completed run (region III of runs shorter than 2 s) must
    # not add an empty panel: the figures are those of the rows without that column
    plan, rows = _rows([(0.04, "completed", 0.12, 1.0), (0.02, "completed", -0.03, 4.0)])
    meta = plan.meta()
    (tmp_path / "plain").mkdir()
    (tmp_path / "nan").mkdir()
    plain = sweep.write_plots(tmp_path / "plain", meta, rows)
    for r in rows:
        r["errors"]["rms_error_III_N"] = math.nan
    with_nan = sweep.write_plots(tmp_path / "nan", meta, rows)
    assert [p.name for p in with_nan] == [p.name for p in plain]
    for a, b in zip(plain, with_nan, strict=True):
        assert _png_height(b) == _png_height(a), b.name


def test_eta_counts_the_running_runs_progress_not_the_mean_of_the_finished():
    """The sweep's ETA: a running run at fraction f after e s needs e (1 - f) / f more; a
    queued run costs the mean of the finished ones. The case that the old rule (elapsed /
    finished x left) got wrong: eleven 10 s runs done, the last one (water's sound speed,
    30-70 times the steps) 10 % through after 100 s: 900 s left, not about 9 s."""
    assert sweep.sweep_eta([(100.0, 0.1)], 0, 2, [10.0] * 11) == pytest.approx(900.0)
    assert sweep.sweep_eta([(10.0, 0.25)], 0, 1, []) == pytest.approx(30.0)
    # a run with no row yet is charged the mean less what it has spent; the rest is shared
    # over the jobs, and the sweep cannot end before its longest running run
    eta = sweep.sweep_eta([(5.0, None)], 3, 2, [10.0, 20.0])
    assert eta == pytest.approx((10.0 + 3 * 15.0) / 2)
    assert sweep.sweep_eta([(5.0, None)], 2, 1, []) is None  # nothing measured yet
    assert sweep.sweep_eta([], 0, 1, [3.0]) == 0.0


def test_run_fraction_reads_the_last_complete_history_row(tmp_path):
    assert sweep.run_fraction(tmp_path, 2.0) is None  # no history yet
    h = tmp_path / "history.csv"
    h.write_text("t,step,fx_N\n")
    assert sweep.run_fraction(tmp_path, 2.0) is None  # header only
    h.write_text("t,step,fx_N\n0.0,0,0.0\n0.5,10,1.0\n0.52,1")  # the last line half written
    assert sweep.run_fraction(tmp_path, 2.0) == pytest.approx(0.25)
