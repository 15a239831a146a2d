"""The CLI: bad input by class (issue 13) and ``fsi run --dry-run`` (issue 10).

Run in-process through ``fsi.cli.main(argv)``: every bad input returns 2 with a message naming
the parameter, its value and the allowed range, and leaves the --out folder unwritten.
"""

from __future__ import annotations

import json

import pytest

from fsi import api, cli, dryrun, runner, scenes

TANK = ["run", "hydrostatic-tank", "--dim", "2", "--dp", "0.05", "--t-end", "0.02"]


def test_list_names_every_registered_scene(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    for name in scenes.available():
        assert name in out
    assert len(out.strip().splitlines()) == len(scenes.available())


def test_every_scene_declares_each_parameter_once():
    """A name declared twice (e.g. a shared list extended by hand) would be listed twice by
    `fsi show` and set only once; resolve refuses it, and no registered scene has one."""
    from fsi.params import Param, resolve

    for name in scenes.available():
        names = [p.name for p in scenes.get(name).PARAMS]
        assert len(names) == len(set(names)), name
    twice = [Param("dp", 0.01, "m", "spacing"), Param("dp", 0.02, "m", "spacing")]
    with pytest.raises(ValueError, match="'dp' declared twice"):
        resolve(twice, {})


@pytest.mark.parametrize(
    "argv, words",
    [
        # malformed numbers
        (["run", "hydrostatic-tank", "--dp", "abc"], ["'dp' = 'abc' is not a valid float"]),
        (TANK + ["--set", "dim=2.5"], ["'dim' = '2.5' is not a valid int", "{2, 3}"]),
        (TANK + ["--dim", "4"], ["'dim' = '4' is outside the allowed range {2, 3}"]),
        (["run", "hydrostatic-plate", "--set", "preload=maybe"],
         ["'preload' = 'maybe' is not a valid bool", "{true, false}"]),
        # NaN and inf through --set, for bounded and unbounded-above parameters
        (TANK + ["--set", "t_end=nan"], ["'t_end' = 'nan' is outside the allowed range"]),
        (TANK + ["--set", "viscosity=NaN"], ["'viscosity' = 'NaN'"]),
        (TANK + ["--set", "dp=inf"], ["'dp' = 'inf' is outside the allowed range (0, 1]"]),
        (TANK + ["--set", "gravity=-inf"], ["'gravity' = '-inf'", "[0, 100]"]),
        # malformed --set
        (TANK + ["--set", "dp"], ["--set expects NAME=VALUE, got 'dp'"]),
        (TANK + ["--set", "=0.1"], ["unknown parameter(s) ''", "known:"]),
        (TANK + ["--set", "bogus=1"], ["unknown parameter(s) 'bogus'", "known:", "h_factor"]),
        # values each in range that the scene refuses together (its build checks them)
        (TANK + ["--set", "probe_height=0.6"], ["'probe_height' = 0.6 m", "water_depth"]),
        # an unknown scene, an unknown flag
        (["run", "no-such-scene"], ["unknown scene 'no-such-scene'", "hydrostatic-tank"]),
        (["show", "no-such-scene"], ["unknown scene 'no-such-scene'"]),
        (TANK + ["--bogus"], ["unrecognized arguments: --bogus"]),
        # malformed --vary / --grid (the sweep's own cases are in tests/test_sweep.py)
        (["sweep", "hydrostatic-tank", "--vary", "h_factor"], ["--grid expects NAME="]),
        (["sweep", "hydrostatic-tank", "--vary", "h_factor=1.1;1.2"], ["'h_factor' = '1.1;1.2'"]),
        (["sweep", "hydrostatic-tank", "--grid", "=1,2"], ["axis ''", "not a parameter"]),
        (["sweep", "hydrostatic-tank", "--grid", "dp=0.05", "--jobs", "x"], ["--jobs"]),
    ],
)  # fmt: skip
def test_bad_input_exits_2_with_a_clear_message_and_writes_nothing(tmp_path, capsys, argv, words):
    out = tmp_path / "out"
    with_out = [] if argv[0] == "show" else ["--out", str(out)]  # show has no --out
    assert cli.main([*argv, *with_out]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, (argv, err)
    assert not out.exists()


def test_dry_run_builds_only_and_its_estimate_matches_a_real_run(tmp_path, monkeypatch, capsys):
    """The estimate against the run it describes.

    Steps: the tank stays at rest, so |v| << c and dt = beta 0.25 h / (c + |v|) stays at its
    first value; measured 2,088 estimated vs 2,089 taken. 2 % allows a 2 % drift of c + |v|.
    Wall time: within a factor 3. The throughput model is fitted on this machine minutes
    before; what it leaves out is (a) load from other jobs that changes between the
    measurement and the run: on this 2-core machine one other job halves every figure (README,
    Speed), a factor 2; (b) the run's history.csv rows and particle frames, which the
    measurement does not write (about 10 % here). 2 x 1.1 = 2.2 < 3. Both runs leave out the
    snapshot PNGs (snapshot_times=none): the estimate models the time steps, and four
    matplotlib figures (about 0.3 s each) are a fixed cost that, since the step got twice as
    fast, alone took the ratio past 3.
    """
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    settings = dict(dim=2, dp=0.02, t_end=0.3, snapshot_times="none")
    out = tmp_path / "dry"
    argv = ["run", "hydrostatic-tank", "--dim", "2", "--dp", "0.02", "--t-end", "0.3",
            "--set", "snapshot_times=none"]  # fmt: skip
    assert cli.main([*argv, "--dry-run", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert not out.exists()  # nothing written
    cache = tmp_path / "cache" / "sph-fem-fsi" / "throughput.json"
    assert "measuring this machine's throughput" in cap.err and str(cache) in cap.err
    scene = api.build_scene("hydrostatic-tank", **settings)
    nf, n = scene.fluid.n_fluid, scene.fluid.state.n
    assert f"{nf:,} fluid + {n - nf:,} boundary = {n:,}" in cap.out
    assert f"cache: {cache}" in cap.out and "estimated wall time" in cap.out
    entry = json.loads(cache.read_text())
    key = f"{dryrun.cpu_model()} | dim=2 | threads={scene.fluid._threads}"
    assert set(entry) == {key}
    assert entry[key]["particle_steps_per_s"] > 0 and entry[key]["overhead_s_per_step"] >= 0

    est = dryrun.estimate(scene)  # the second time from the cache
    assert not est.measured_now and est.entry == entry[key]
    assert est.steps > 0 and est.wall_s > 0
    res = runner.run(scene, tmp_path / "real", progress=False)
    assert res.ok
    steps = res.summary["fluid_steps"]
    assert abs(steps / est.steps - 1.0) < 0.02, (steps, est.steps)
    ratio = res.summary["wall_time_s"] / est.wall_s
    assert 1 / 3 < ratio < 3, (res.summary["wall_time_s"], est.wall_s)


def test_dry_run_of_a_solid_only_scene_counts_elements_without_a_throughput(tmp_path, capsys):
    out = tmp_path / "dry"
    assert cli.main(["run", "plate-pressure", "--dry-run", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "solid: ElasticSolid" in text and "elements" in text
    assert "the solid's stable dt" in text and "estimated wall time: n/a" in text
    assert "particles" not in text and "contact segments" not in text
    assert not out.exists()
