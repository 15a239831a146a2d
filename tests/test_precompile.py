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
from fluid_sph.precompile import FROM_CACHE, step_kernels
from fsi import precompile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _missing(entries):
    """Names of the entries whose argument types no call has used in this process."""
    return [(name, [str(t) for t in argtypes]) for name, disp, argtypes, _ in entries
            if argtypes not in disp.overloads]  # fmt: skip


@pytest.mark.parametrize(
    "dim, kernel, law",
    [(2, "cubic", "gruneisen"), (3, "cubic", "gruneisen"), (2, "quartic", "tait"),
     (3, "wendland", "linear")],
)  # fmt: skip
def test_fluid_signatures_are_those_of_a_real_run(tmp_path, dim, kernel, law):
    # a few steps of a dam break (sort, EOS, rates, leap-frog, the particle set-up's EOS
    # inversion, the probes' kernel): a signature that no call used would compile again
    fsi.run("dam-break", out=tmp_path, progress=False, dim=dim, dp=0.05, t_end=0.004,
            field_interval=0, snapshot_times="none", kernel=kernel, eos=law)  # fmt: skip
    listed = step_kernels(dim, kernel, law)
    assert _missing(listed) == []
    # the pair loop is the scene's kernel's own (a first run compiles no other kernel's)
    loops = rates.RATES_PAIRS if dim == 3 else rates.RATES_GATHER
    assert [name for name, *_ in listed if "_rates_" in name] == [
        f"fluid_sph.rates.{loops[kernel_id(kernel)].__name__}"
    ]
    # and so is the EOS loop: the law's own
    own = "gruneisen" if law == "gruneisen" else "other"
    assert [name for name, *_ in listed if "_pressure_and_sound_speed" in name] == [
        f"fluid_sph.eos._pressure_and_sound_speed_{own}"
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


def test_groups_keep_a_function_together_pinned_first_then_the_helpers_then_the_largest():
    costs = [13.0, 7.5, 3.4, 1.7, 1.5, 1.4, 1.0, 0.5, 0.5, 0.5]
    keys = ["a", "b", "c", "d", "e", "f", "g", "t", "t", "t"]  # 't': three signatures
    order, n_pinned, n_helper = precompile.groups(costs, keys, pinned=[5, 8], helper_only=[2])
    assert sorted(i for g in order for i in g) == list(range(len(costs)))
    # the pinned signatures first, with their function's other signatures
    assert n_pinned == 2 and [sorted(g) for g in order[:2]] == [[5], [7, 8, 9]]
    assert n_helper == 1 and order[2] == [2]  # the helper's only
    # then the largest first: the processes end on the small ones
    assert order[3:] == [[0], [1], [3], [4], [6]]


def test_this_process_leaves_the_helpers_groups_and_claims_the_rest(tmp_path):
    compiled = []

    class Fake:  # a dispatcher stand-in: records what is compiled
        def __init__(self, name):
            self.name = name

        def compile(self, argtypes):
            compiled.append(self.name)

    ks = [(f"k{i}", Fake(f"k{i}"), (), 1.0) for i in range(5)]
    order = [[0], [1], [2, 3], [4]]
    assert precompile.claim(str(tmp_path), 3)  # the helper has taken group 3 already
    taken = []
    # groups 0-1 are the helper's only (first = 2): this process takes 2 and leaves 3
    precompile._compile_groups(ks, order, str(tmp_path), taken, first=2)
    assert compiled == ["k2", "k3"] and taken == [2, 3]
    # the pair loops a scene's first step calls are among the helper's only
    loops = [k[0] for k in precompile.kernels(3, True) + precompile.kernels(2, False)
             if "_rates_" in k[0]]  # fmt: skip
    assert loops and set(loops) <= set(FROM_CACHE)


def test_a_claim_goes_to_one_process_only(tmp_path):
    # two processes racing for the same 40 groups: each group claimed exactly once
    code = (
        "import json, sys; from fsi.precompile import claim; "
        f"print(json.dumps([g for g in range(40) if claim({str(tmp_path)!r}, g)]))"
    )
    env = dict(os.environ, PYTHONPATH=ROOT)
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                              text=True, cwd=ROOT) for _ in range(2)]  # fmt: skip
    got = [json.loads(p.communicate(timeout=120)[0]) for p in procs]
    assert sorted(got[0] + got[1]) == list(range(40))
    assert not precompile.claim(str(tmp_path), 7)  # taken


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

    listed = {k[0] for k in precompile.kernels(2, True)}  # SETUP names each EOS law's loop
    assert _python(probe, env) == sorted(name for name in SETUP if name in listed)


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
    # the second kernel's group claimed already (by "this process"): the helper leaves it
    folder = tmp_path / "claims"
    folder.mkdir()
    assert precompile.claim(str(folder), 1)
    spec = ";".join(str(i) for i in pick)
    helper = [sys.executable, "-m", "fsi.precompile", "3", "0", "cubic", "gruneisen",
              str(folder), spec]  # fmt: skip
    subprocess.run(helper, env=env, check=True, timeout=300, cwd=ROOT)
    assert _python(probe, env) == [True, False]
    (folder / "1.claim").unlink()
    (folder / "0.claim").unlink()
    assert precompile.claim(str(folder), 0)  # now the first is taken, the second free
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
        return precompile.Precompile([], [], None, proc)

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
        precompile, "for_scene", lambda m, v: precompile.Precompile([], [], None, fast)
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
def test_cold_run_with_the_helper_equals_later_runs(tmp_path):
    # `fsi run` of the 2D dam break from an empty Numba cache with the helper, then again
    # on the cache it filled: the same history bit for bit (the pair loop, whose fastmath
    # code from the cache differs in the last bits from code compiled in the running
    # process, is the helper's: fluid_sph.precompile.FROM_CACHE). From another empty cache
    # with FSI_PRECOMPILE=0 (everything compiled in the running process): no helper, no
    # note, the same history to round-off (1e-9 relative over these 0.05 s; measured
    # 1e-13 or less)
    def run(tag, cache, flag):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / cache), PYTHONPATH=ROOT,
                   FSI_PRECOMPILE=flag, NUMBA_NUM_THREADS="2")  # fmt: skip
        out = tmp_path / tag
        cmd = [sys.executable, "-m", "fsi", "run", "dam-break", "--no-progress", "--out",
               str(out), "--t-end", "0.05", "--set", "snapshot_times=none"]  # fmt: skip
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        split = "compiling" in res.stderr and "Numba kernels in 2 processes" in res.stderr
        notes = json.loads((out / "summary.json").read_text())["notes"]
        noted = any(n.startswith("cold start:") for n in notes)
        return (out / "history.csv").read_text(), split, noted

    cold, split, noted = run("cold", "cache", "1")
    assert split and noted
    warm, split, noted = run("warm", "cache", "1")
    assert not split and not noted  # nothing left to compile
    assert cold == warm
    serial, split, noted = run("serial", "cache_serial", "0")
    assert not split and not noted

    def table(text):
        return np.array([[float(v) for v in ln.split(",")] for ln in text.split()[1:]])

    a, b = table(cold), table(serial)
    assert a.shape == b.shape
    columns = cold.split("\n", 1)[0].split(",")
    scale = np.abs(a).max(axis=0)
    # the energy drift is e_total - e_total(0): its round-off is that of e_total (measured
    # 4e-16 of it; the other columns 1e-12 of their largest value or less)
    scale[columns.index("energy_drift_J")] = scale[columns.index("e_total_J")]
    assert np.all(np.abs(a - b) <= 1e-9 * scale)
