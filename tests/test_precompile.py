"""The cold-start split (fsi.precompile): the listed signatures are those of the real calls,
the split keeps one function's signatures in one process, and the helper process fills
the Numba cache that another process then loads without compiling."""

import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import fsi
from coupling.contact import ContactSettings, PenaltyContact
from coupling.precompile import contact_kernels
from coupling.protocols import SurfaceTopology
from fluid_sph import rates
from fluid_sph.kernels import kernel_id
from fluid_sph.precompile import step_kernels
from fsi import precompile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _missing(entries):
    """Names of the entries whose argument types no call has used in this process."""
    return [(name, [str(t) for t in argtypes]) for name, disp, argtypes, _ in entries
            if argtypes not in disp.overloads]  # fmt: skip


@pytest.mark.parametrize(
    "dim, kernel", [(2, "cubic"), (3, "cubic"), (2, "quartic"), (3, "wendland")]
)
def test_fluid_signatures_are_those_of_a_real_run(tmp_path, dim, kernel):
    # a few steps of a dam break (sort, EOS, rates, leap-frog, the particle set-up's EOS
    # inversion, the probes' kernel): a signature that no call used would compile again
    fsi.run("dam-break", out=tmp_path, progress=False, dim=dim, dp=0.05, t_end=0.004,
            field_interval=0, snapshot_times="none", kernel=kernel)  # fmt: skip
    assert _missing(step_kernels(dim, kernel)) == []
    # the pair loop is the scene's kernel's own (a first run compiles no other kernel's)
    loops = rates.RATES_PAIRS if dim == 3 else rates.RATES_GATHER
    assert [name for name, *_ in step_kernels(dim, kernel) if "_rates_" in name] == [
        f"fluid_sph.rates.{loops[kernel_id(kernel)].__name__}"
    ]


def test_contact_signatures_are_those_of_a_coupled_scene_and_of_2d_segments(tmp_path):
    fsi.run("dam-break-column", out=tmp_path, progress=False, dp=0.03, t_end=0.002,
            field_interval=0, snapshot_times="none")  # fmt: skip
    assert _missing(contact_kernels(3)) == []
    # 2D line segments: the contact's own entry point, as a 2D coupled scene calls it
    topo = SurfaceTopology(np.array([[0, 1]]), np.array([1.0]), 2)
    contact = PenaltyContact(topo, ContactSettings(thickness=0.01, dt_c=1e-4))
    xp = np.array([[0.5, 0.005], [0.2, 0.5]])
    res = contact.compute(xp, 0.1, np.array([[0.0, 0.0], [1.0, 0.0]]), fluid=np.array([0, 1]))
    assert res.particle_index.tolist() == [0]  # the one particle inside the thickness
    assert _missing(contact_kernels(2)) == []


def test_split_keeps_a_function_together_and_balances():
    costs = [13.0, 7.5, 3.4, 1.7, 1.5, 1.4, 1.0, 0.5, 0.5, 0.5]
    groups = ["a", "b", "c", "d", "e", "f", "g", "t", "t", "t"]  # 't': three signatures
    here, there = precompile.split(costs, groups, helper_start=1.5)
    assert sorted(here + there) == list(range(len(costs)))
    assert {7, 8, 9} <= set(here) or {7, 8, 9} <= set(there)
    t_here = sum(costs[i] for i in here)
    t_there = 1.5 + sum(costs[i] for i in there)
    # each group goes to the process that is behind, so after the last (smallest) group,
    # 1.0 s, the two end within that much of each other
    assert abs(t_here - t_there) <= 1.0
    # the largest kernel starts at once in this process, the helper takes the next
    assert 0 in here and 1 in there


def test_split_keeps_the_pinned_kernels_here_and_balances_the_rest():
    costs = [13.0, 7.5, 3.4, 1.7, 1.5, 1.4, 1.0, 0.5, 0.5, 0.5]
    groups = ["a", "b", "c", "d", "e", "f", "g", "t", "t", "t"]
    here, there = precompile.split(costs, groups, helper_start=1.5, pinned=[5, 8])
    assert sorted(here + there) == list(range(len(costs)))
    assert {5, 7, 8, 9} <= set(here)  # a pinned signature keeps its function's others here
    t_here = sum(costs[i] for i in here)
    t_there = 1.5 + sum(costs[i] for i in there)
    assert abs(t_here - t_there) <= 1.0  # the rest still balances (smallest group: 1.0 s)


def test_the_setup_kernels_are_those_a_scene_build_compiles(tmp_path):
    # in a fresh cache, without the split: the build (particle set-up, solver construction)
    # compiles exactly the listed kernels named in SETUP, which the split keeps in the
    # building process (given to the helper, the build would compile them a second time)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=ROOT,
               FSI_PRECOMPILE="0")  # fmt: skip
    probe = (
        "import json; import fsi.api as api; from fsi.precompile import kernels; "
        "ks = kernels(2, True); api.build_scene('dam-break', dim=2, dp=0.05); "
        "print(json.dumps(sorted({k[0] for k in ks if k[2] in k[1].overloads})))"
    )
    from fluid_sph.precompile import SETUP

    assert _python(probe, env) == sorted(SETUP)


def _python(code, env):
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300, cwd=ROOT)  # fmt: skip
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_helper_fills_the_cache_another_process_loads(tmp_path):
    # two small kernels, an empty cache: the helper compiles them, a fresh process then
    # finds them cached and loads them on the call instead of compiling
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=ROOT)
    ks = precompile.kernels(3, contact=False)
    pick = [i for i, k in enumerate(ks) if k[0] in ("fluid_sph.neighbours.bounds",
                                                     "fluid_sph.integrator.predict_velocity")]  # fmt: skip
    assert len(pick) == 2
    probe = (
        "import json; from fsi import precompile as p; ks = p.kernels(3, False); "
        f"print(json.dumps([p.cached(ks[i][1], ks[i][2]) for i in {pick}]))"
    )
    assert _python(probe, env) == [False, False]
    helper = [sys.executable, "-m", "fsi.precompile", "3", "0", "cubic", ",".join(map(str, pick))]
    subprocess.run(helper, env=env, check=True, timeout=300, cwd=ROOT)
    assert _python(probe, env) == [True, True]
    call = (
        "import json, numpy as np; from fluid_sph import neighbours as nb, integrator as it; "
        "x = np.random.default_rng(0).random((50, 3)); lo, hi = nb.bounds(x); "
        "o = np.empty_like(x); it.predict_velocity(x, x, np.zeros(50, np.int8), 0.5, o); "
        "print(json.dumps([bool(np.allclose(lo, x.min(0))), bool(np.allclose(o, 1.5 * x)), "
        "sum(nb.bounds.stats.cache_hits.values()), sum(nb.bounds.stats.cache_misses.values()),"
        " sum(it.predict_velocity.stats.cache_hits.values())]))"
    )
    assert _python(call, env) == [True, True, 1, 0, 1]


def test_a_build_that_fails_stops_the_helper_and_one_that_works_notes_it(monkeypatch):
    # a stand-in helper (a sleeping process) for a scene whose build raises: the error comes
    # through and no helper is left running; a build that works waits for it and notes it
    def fake(module, values):
        proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        return precompile.Precompile([], [], [], proc)

    monkeypatch.setattr(precompile, "for_scene", fake)
    started = []
    real_init = precompile.Precompile.__init__

    def spy(self, *a):
        real_init(self, *a)
        started.append(self)

    monkeypatch.setattr(precompile.Precompile, "__init__", spy)

    def bad():
        raise fsi.ParameterError("parameter 'dp' = -1 m is outside the allowed range")

    with pytest.raises(fsi.ParameterError, match="'dp' = -1"):
        precompile.build(None, {}, bad, log=io.StringIO())
    assert started[0]._proc.poll() is not None  # killed, not left sleeping
    fast = subprocess.Popen([sys.executable, "-c", "pass"])
    monkeypatch.setattr(
        precompile, "for_scene", lambda m, v: precompile.Precompile([], [], [], fast)
    )
    from types import SimpleNamespace

    scene = precompile.build(None, {}, lambda: SimpleNamespace(notes=[]), log=io.StringIO())
    assert scene.notes[0].startswith("cold start: 0 Numba kernels compiled in 2 processes")


def test_off_switch_and_scenes_without_a_fluid(monkeypatch):
    monkeypatch.setenv(precompile.ENV, "0")
    assert precompile.start(3, contact=True) is None
    monkeypatch.delenv(precompile.ENV)
    from fsi import scenes

    # a scene that declares no fluid (the plate under a given pressure) starts no helper
    assert precompile.for_scene(scenes.get("plate-pressure"), {"dim": 2}) is None


@pytest.mark.slow
def test_cold_run_with_the_helper_equals_one_without(tmp_path):
    # `fsi run` of the 2D dam break twice from an empty Numba cache each: with the helper
    # (the split) and with FSI_PRECOMPILE=0. Compiling by signature in another process
    # gives the same machine code, so the histories agree bit for bit.
    hist = {}
    for tag, flag in (("split", "1"), ("serial", "0")):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / f"cache_{tag}"), PYTHONPATH=ROOT,
                   FSI_PRECOMPILE=flag, NUMBA_NUM_THREADS="2")  # fmt: skip
        out = tmp_path / tag
        cmd = [sys.executable, "-m", "fsi", "run", "dam-break", "--no-progress", "--out",
               str(out), "--t-end", "0.05", "--set", "snapshot_times=none"]  # fmt: skip
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        assert ("compiling" in res.stderr and "Numba kernels in 2 processes" in res.stderr) == (
            flag == "1"
        )
        hist[tag] = (out / "history.csv").read_text()
        notes = json.loads((out / "summary.json").read_text())["notes"]
        assert any(n.startswith("cold start:") for n in notes) == (flag == "1"), notes
    assert hist["split"] == hist["serial"]
