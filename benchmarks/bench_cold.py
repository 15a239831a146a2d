"""Cold start of ``fsi run SCENE``: wall time from the launch to the first time step.

For every scene of :mod:`fsi.scenes` (or those of ``--scenes a,b``) it launches
``python -m fsi run SCENE --no-progress --out TMP`` three times, each in a fresh process:

1. **cold**: ``NUMBA_CACHE_DIR`` points at a fresh, empty folder (a fresh clone: every
   ``cache=True`` kernel compiles on its first call);
2. **warm**: the same folder again, now filled by the cold run;
3. **imports** (not timed in the table): warm again under ``python -X importtime``, to split
   the import time by package (numba, numpy, dolfinx, matplotlib, ...).

The runner prints timestamped markers when ``FSI_FIRST_STEP_MARK=1`` (see
:mod:`fsi.runner`): ``scene-imported``, ``run-start`` (the scene built) and ``first-step``.
The time to the first step is ``first-step`` minus the launch time (both ``time.time()``); the
process is killed right after that marker (nothing after the first step is measured, so each
scene runs at its default settings: the same particles, mesh and forms a user's
``fsi run SCENE`` builds).

The cold and warm runs also get a ``sitecustomize`` (through ``PYTHONPATH``, in a temporary
folder) that records, from Numba's event API, every compilation (``numba:compile``, with the
time spent in the function itself, its callees' compilations taken out) and every cache load
and save, with timestamps, so that the cold time is split into

* ``imports``: launch to ``scene-imported`` (the interpreter, numba, numpy, the fsi packages
  and the scene's module; Numba compiles nothing there);
* ``build``: ``scene-imported`` to ``run-start`` (particles, meshes, DOLFINx forms, and the
  Numba kernels the build calls);
* ``first step``: ``run-start`` to ``first-step`` (output writers, the initial gauges and the
  first step with its kernels);

and each phase's Numba compile and cache save (cold) or cache load (warm) seconds. The
warm run should compile nothing: a compilation there is a kernel the cache does not keep.

The table also gives each launch's CPU time (user + system, from ``os.wait4``) and the
load average, to tell a slow figure from a busy machine.

Goal (the throughput issue): cold <= 20 s and warm <= 3 s for every scene.

Usage::

    .venv/bin/python benchmarks/bench_cold.py [--cold] [--scenes dam-break,hydrostatic-plate]
        [--top 25] [--fresh-user-caches] [--no-imports] [--no-precompile] [--in-place]
        [--json PATH] [--keep]

``--cold`` is the default behaviour (cold and warm are always both printed). Each scene runs
from its own copy of the packages' sources as git lists them (tracked and untracked files,
not ignored ones), taken once at the start: like a fresh clone it has no ``__pycache__`` and
no Numba cache, and edits made to the working tree while the benchmark runs do not reach
it (``--in-place`` runs the working tree itself and warns if its sources changed).
``--fresh-user-caches`` also gives the cold run empty ``XDG_CACHE_HOME`` (the DOLFINx/FFCx
form JIT cache) and ``MPLCONFIGDIR`` (matplotlib's font cache), as on a new machine; by
default those per-user caches are kept.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import pathlib
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
GOAL_COLD_S = 20.0
GOAL_WARM_S = 3.0
MARK = "[fsi-mark] "

#: installed in the child through PYTHONPATH: logs Numba compilations and cache loads/saves
SITECUSTOMIZE = r"""
import json as _json
import os as _os
import time as _time

_path = _os.environ.get("FSI_BENCH_NUMBA_LOG")
if _path:
    from numba.core import caching as _caching
    from numba.core import event as _event

    _log = open(_path, "a", buffering=1)
    _stack = []  # [t0, seconds of nested compilations/loads]

    def _name(disp):
        f = getattr(disp, "py_func", None)
        return f"{f.__module__}.{f.__qualname__}" if f is not None else repr(disp)

    def _write(kind, name, sig, t0, t1, nested, **extra):
        rec = {"kind": kind, "name": name, "sig": sig, "t0": t0, "t1": t1,
               "self": t1 - t0 - nested, "pid": _os.getpid(), **extra}
        _log.write(_json.dumps(rec) + "\n")

    class _Compiles(_event.Listener):
        def on_start(self, ev):
            _stack.append([_time.time(), 0.0])

        def on_end(self, ev):
            t0, nested = _stack.pop()
            t1 = _time.time()
            if _stack:
                _stack[-1][1] += t1 - t0
            d = ev.data
            _write("compile", _name(d["dispatcher"]), str(d.get("args")), t0, t1, nested)

    _event.register("numba:compile", _Compiles())

    def _timed(kind, orig):
        def wrapper(self, sig, *args):
            _stack.append([_time.time(), 0.0])
            try:
                res = orig(self, sig, *args)
            finally:
                t0, nested = _stack.pop()
                t1 = _time.time()
                if _stack:
                    _stack[-1][1] += t1 - t0
            hit = res is not None if kind == "load" else True
            _write(kind, getattr(self, "_name", "?"), str(sig), t0, t1, nested, hit=hit)
            return res

        return wrapper

    _caching.Cache.load_overload = _timed("load", _caching.Cache.load_overload)
    _caching.Cache.save_overload = _timed("save", _caching.Cache.save_overload)
"""


def cpu_model() -> str:
    """The CPU's model name (fsi.dryrun's reading of /proc/cpuinfo)."""
    from fsi.dryrun import cpu_model as model

    return model()


def scene_names() -> list[str]:
    sys.path.insert(0, str(ROOT))
    from fsi import scenes

    return scenes.available()


def launch(
    scene: str, work: pathlib.Path, env: dict, timeout: float, cwd: pathlib.Path,
    importtime: bool = False,
):  # fmt: skip
    """Run ``python -m fsi run SCENE`` until its first-step marker, then kill it.

    Returns a dict: ``t_launch`` (epoch s), ``marks`` (name -> s since the launch), ``rc``
    (None when killed at the marker), ``tail`` (last stderr lines), ``importtime`` (lines).
    """
    cmd = [sys.executable, *(["-X", "importtime"] if importtime else [])]
    cmd += ["-m", "fsi", "run", scene, "--no-progress", "--out", str(work / "out")]
    marks: dict[str, float] = {}
    tail: collections.deque[str] = collections.deque(maxlen=30)
    lines: list[str] = []
    killed = False
    with open(work / "stdout.txt", "w") as stdout:
        t_launch = time.time()
        proc = subprocess.Popen(
            cmd, cwd=cwd, env=env, stdout=stdout, stderr=subprocess.PIPE, text=True, bufsize=1
        )
        timer = threading.Timer(timeout, proc.kill)
        timer.start()
        try:
            for line in proc.stderr:
                if line.startswith(MARK):
                    name, stamp = line[len(MARK) :].split()
                    marks[name] = float(stamp) - t_launch
                    if name == "first-step":
                        proc.kill()  # nothing after the first step is measured
                        killed = True
                        break
                elif line.startswith("import time:"):
                    lines.append(line)
                else:
                    tail.append(line.rstrip())
        finally:
            timer.cancel()
            if killed:
                proc.kill()
            _, status, usage = os.wait4(proc.pid, 0)  # the child's CPU time, too
            proc.returncode = os.waitstatus_to_exitcode(status)
            proc.stderr.close()
    rc = None if killed else proc.returncode
    cpu = usage.ru_utime + usage.ru_stime
    return {"t_launch": t_launch, "pid": proc.pid, "marks": marks, "rc": rc, "cpu_s": cpu,
            "tail": "\n".join(tail), "importtime": lines}  # fmt: skip


def read_log(path: pathlib.Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(s) for s in path.read_text().splitlines() if s.strip()]


PHASES = ("imports", "build", "first step")
PHASE_END = {"imports": "scene-imported", "build": "run-start", "first step": "first-step"}


def phase_of(t_rel: float, marks: dict) -> str | None:
    """The phase an event starting t_rel s after the launch falls in (None: after the step)."""
    for ph in PHASES:
        if t_rel < marks.get(PHASE_END[ph], float("inf")):
            return ph
    return None


def phases(run: dict) -> dict:
    """Per phase: wall s, and Numba compile / cache load / cache save s (self times) of the
    run's own process; ``helper``: the compile s of its helper processes (fsi.precompile)."""
    marks = run["marks"]
    out = {}
    lo = 0.0
    for ph in PHASES:
        hi = marks.get(PHASE_END[ph])
        out[ph] = {"wall": hi - lo if hi is not None and lo is not None else float("nan")}
        out[ph].update(compile=0.0, load=0.0, save=0.0, compiles=0, loads=0, helper=0.0)
        lo = hi
    for r in run["log"]:
        ph = phase_of(r["t0"] - run["t_launch"], marks)
        if ph is None:
            continue
        if r.get("pid", run.get("pid")) != run.get("pid"):
            if r["kind"] == "compile":
                out[ph]["helper"] += r["self"]
            continue
        out[ph][r["kind"]] += r["self"]
        if r["kind"] in ("compile", "load"):
            out[ph][r["kind"] + "s"] += 1
    return out


def import_split(lines: list[str]) -> dict[str, float]:
    """Seconds in module bodies per top-level package, from ``-X importtime`` lines."""
    out: dict[str, float] = collections.defaultdict(float)
    for line in lines:
        m = re.match(r"import time:\s+(\d+)\s+\|\s+(\d+)\s+\|\s+(\S.*)$", line.rstrip())
        if m:
            out[m.group(3).strip().split(".")[0]] += int(m.group(1)) * 1e-6
    return dict(out)


PACKAGES = ("fsi", "fluid_sph", "coupling", "solid_dolfinx")


def snapshot_sources(dest: pathlib.Path) -> str:
    """Copy the packages' files as a clone would hold them (git's tracked and untracked,
    not ignored: no __pycache__, no Numba cache) to dest; returns how it was done."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-co", "--exclude-standard", "--", *PACKAGES],
            cwd=ROOT, capture_output=True, text=True, check=True,
        ).stdout.split("\n")  # fmt: skip
        files = [f for f in out if f and (ROOT / f).is_file()]
        how = f"a copy of the working tree's {len(files)} git files (tracked + untracked)"
    except (OSError, subprocess.CalledProcessError):
        files = [
            str(f.relative_to(ROOT)) for pkg in PACKAGES for f in (ROOT / pkg).rglob("*")
            if f.is_file() and "__pycache__" not in f.parts and f.suffix not in (".nbi", ".nbc")
        ]  # fmt: skip
        how = f"a copy of {len(files)} package files (no git)"
    for f in files:
        (dest / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dest / f)
    return how


def measure(scene: str, args, base_env: dict, snapshot: pathlib.Path | None) -> dict:
    """Cold, warm and import-time runs of one scene, each in a fresh process."""
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f"bench_cold_{scene}_"))
    site = tmp / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
    if snapshot is not None:  # a fresh clone per scene: its own copy of the same sources
        src = tmp / "src"
        shutil.copytree(snapshot, src)
    else:
        src = ROOT
    pypath = [str(src)] + ([base_env["PYTHONPATH"]] if base_env.get("PYTHONPATH") else [])
    env = dict(base_env, NUMBA_CACHE_DIR=str(tmp / "numba_cache"), FSI_FIRST_STEP_MARK="1")
    if args.fresh_user_caches:
        env.update(XDG_CACHE_HOME=str(tmp / "xdg_cache"), MPLCONFIGDIR=str(tmp / "mpl"))
    res: dict = {"scene": scene}
    try:
        for kind in ("cold", "warm"):
            work = tmp / kind
            work.mkdir()
            run_env = dict(
                env,
                FSI_BENCH_NUMBA_LOG=str(work / "numba.jsonl"),
                PYTHONPATH=os.pathsep.join([str(site), *pypath]),
            )
            run = launch(scene, work, run_env, args.timeout, src)
            run["log"] = read_log(work / "numba.jsonl")
            res[kind] = run
            if "first-step" not in run["marks"]:
                res["error"] = f"{kind} run: no first-step marker (exit code {run['rc']})"
                return res
        if not args.no_imports:
            work = tmp / "imports"
            work.mkdir()
            run_env = dict(env, PYTHONPATH=os.pathsep.join(pypath))
            res["imports"] = launch(scene, work, run_env, args.timeout, src, importtime=True)
    finally:
        if args.keep:
            res["tmp"] = str(tmp)
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return res


def _stamp() -> list:
    """(path, mtime, size) of the packages' Python files: edits during an in-place run."""
    return sorted(
        (str(f), f.stat().st_mtime_ns, f.stat().st_size)
        for pkg in PACKAGES
        for f in (ROOT / pkg).rglob("*.py")
    )


def _load() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def _fmt(v: float, w: int = 6) -> str:
    return f"{v:{w}.2f}" if v == v else " " * (w - 1) + "-"


def report(results: list[dict], args) -> None:
    import numba

    print(
        f"cold start of `python -m fsi run SCENE` to the first step; CPU: {cpu_model()}, "
        f"{os.cpu_count()} CPUs; Python {platform.python_version()}, Numba {numba.__version__}"
        + ("; fresh XDG_CACHE_HOME and MPLCONFIGDIR" if args.fresh_user_caches else "")
    )
    env = ", ".join(
        f"{k}={os.environ[k]}"
        for k in ("NUMBA_NUM_THREADS", "PYTHONDONTWRITEBYTECODE", "NUMBA_OPT", "FSI_PRECOMPILE")
        if k in os.environ
    )
    print(f"sources: {args.sources}" + (f"; environment: {env}" if env else ""))
    print(f"load average (1 min) before / after: {args.load[0]:.2f} / {_load():.2f}")
    print(f"goal: cold <= {GOAL_COLD_S:g} s (empty Numba cache), warm <= {GOAL_WARM_S:g} s\n")
    print(
        f"{'scene':<20} {'cold s':>7} {'warm s':>7}  goal {GOAL_COLD_S:g} s / {GOAL_WARM_S:g} s"
        f"   {'cold cpu s':>10} {'warm cpu s':>10}"
    )
    for r in results:
        if "error" in r and "warm" not in r:
            print(f"{r['scene']:<20} {'error':>7}")
            continue
        c = r["cold"]["marks"].get("first-step", float("nan"))
        w = r.get("warm", {}).get("marks", {}).get("first-step", float("nan"))
        ok_c = "ok" if c <= GOAL_COLD_S else "MISSED"
        ok_w = "ok" if w <= GOAL_WARM_S else "MISSED"
        cc = r["cold"].get("cpu_s", float("nan"))
        wc = r.get("warm", {}).get("cpu_s", float("nan"))
        print(
            f"{r['scene']:<20} {_fmt(c, 7)} {_fmt(w, 7)}  {ok_c:<6} / {ok_w:<6}       "
            f"{_fmt(cc, 10)} {_fmt(wc, 10)}"
        )
    print(
        "(s: wall time from the launch to the end of the first step; cpu s: the process's "
        "user + system time, its helper's included, until it was killed there, just after; "
        "cpu well below wall: it waited for a core; above: the helper compiled meanwhile)"
    )
    for r in results:
        if "error" in r:
            run = r.get("warm") or r.get("cold")
            print(f"\n{r['scene']}: {r['error']}\n{run['tail'] if run else ''}")

    print("\nwhere the time goes, s (phase wall time; Numba self times within it):")
    print(
        f"{'scene':<20} {'run':<5} {'phase':<11} {'wall':>6} {'compile':>8} {'(n)':>5} "
        f"{'c.save':>7} {'c.load':>7} {'(n)':>5} {'other':>6} {'helper':>7}"
    )
    for r in results:
        for kind in ("cold", "warm"):
            if kind not in r:
                continue
            for ph, d in phases(r[kind]).items():
                other = d["wall"] - d["compile"] - d["save"] - d["load"]
                print(
                    f"{r['scene']:<20} {kind:<5} {ph:<11} {_fmt(d['wall'])} "
                    f"{_fmt(d['compile'], 8)} {d['compiles']:>5} {_fmt(d['save'], 7)} "
                    f"{_fmt(d['load'], 7)} {d['loads']:>5} {_fmt(other)} {_fmt(d['helper'], 7)}"
                )
    print(
        "(compile: Numba compilations, n of them; c.save / c.load: writing / looking up the "
        "Numba cache, n look-ups, the first one also sets up Numba's typing context; other: "
        "the interpreter, imports, scene set-up, DOLFINx, the step's own work, the wait for "
        "the helper; helper: the compile s of the helper process fsi.precompile starts, "
        "meanwhile, on the other core)"
    )

    warm_compiles = [(r["scene"], e) for r in results for e in r.get("warm", {}).get("log", [])
                     if e["kind"] == "compile"]  # fmt: skip
    if warm_compiles:
        print("\ncompiled again on a warm cache (not kept by the Numba cache):")
        agg = collections.defaultdict(lambda: [0.0, 0, set()])
        for sc, e in warm_compiles:
            a = agg[e["name"]]
            a[0] += e["self"]
            a[1] += 1
            a[2].add(sc)
        for name, (sec, n, scs) in sorted(agg.items(), key=lambda kv: -kv[1][0]):
            print(f"  {sec:7.2f} s  {n:3d} x  {name}  ({', '.join(sorted(scs))})")

    imp = [(r["scene"], import_split(r["imports"]["importtime"])) for r in results
           if "imports" in r]  # fmt: skip
    if imp:
        pk = collections.defaultdict(float)
        for _, d in imp:
            for k, v in d.items():
                pk[k] += v
        top = [k for k, _ in sorted(pk.items(), key=lambda kv: -kv[1])][:9]
        print("\nimport time by package (module bodies, s; a warm run under -X importtime):")
        print(f"{'scene':<20} {'total':>6} " + " ".join(f"{k[:10]:>10}" for k in top))
        for sc, d in imp:
            print(
                f"{sc:<20} {sum(d.values()):6.2f} "
                + " ".join(f"{d.get(k, 0.0):10.2f}" for k in top)
            )

    agg = collections.defaultdict(lambda: [0.0, 0, set()])
    total = 0.0
    for r in results:
        for e in r.get("cold", {}).get("log", []):
            if e["kind"] != "compile":
                continue
            if phase_of(e["t0"] - r["cold"]["t_launch"], r["cold"]["marks"]) is None:
                continue
            a = agg[e["name"]]
            a[0] += e["self"]
            a[1] += 1
            a[2].add(r["scene"])
            total += e["self"]
    if agg and args.top > 0:
        print(
            f"\nNumba compilations before the first step, summed over the scenes "
            f"({total:.1f} s; self time: callees' compilations taken out); top {args.top}:"
        )
        print(f"{'seconds':>8} {'sigs':>5}  function  (scenes)")
        for name, (sec, n, scs) in sorted(agg.items(), key=lambda kv: -kv[1][0])[: args.top]:
            print(f"{sec:8.2f} {n:5d}  {name}  ({', '.join(sorted(scs))})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cold", action="store_true", help="(default) cold and warm, both printed")
    ap.add_argument("--scenes", help="comma-separated scene names (default: all)")
    ap.add_argument("--top", type=int, default=25, help="compile-time functions listed")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per launch")
    ap.add_argument(
        "--fresh-user-caches",
        action="store_true",
        help="cold run with empty XDG_CACHE_HOME (FFCx forms) and MPLCONFIGDIR too",
    )
    ap.add_argument("--no-imports", action="store_true", help="skip the -X importtime run")
    ap.add_argument(
        "--no-precompile",
        action="store_true",
        help="FSI_PRECOMPILE=0: no helper process (fsi.precompile), every kernel compiles on "
        "its first call, one after the other",
    )
    ap.add_argument("--json", help="write the raw measurements to this file")
    ap.add_argument("--keep", action="store_true", help="keep the temporary folders")
    ap.add_argument(
        "--in-place",
        action="store_true",
        help="run the working tree itself (default: a copy of its sources per scene, taken "
        "once at the start, so that edits during the benchmark do not reach it)",
    )
    args = ap.parse_args(argv)
    known = scene_names()
    names = known if not args.scenes else [s.strip() for s in args.scenes.split(",") if s]
    bad = [s for s in names if s not in known]
    if bad:
        ap.error(f"unknown scene(s) {', '.join(bad)}; known: {', '.join(known)}")
    if args.no_precompile:
        os.environ["FSI_PRECOMPILE"] = "0"  # the launches inherit it; the report prints it
    base_env = {k: v for k, v in os.environ.items() if not k.startswith("FSI_BENCH")}
    args.load = (_load(),)
    snap_root = None
    if args.in_place:
        args.sources = f"the working tree {ROOT} in place"
        stamp0 = _stamp()
    else:
        snap_root = pathlib.Path(tempfile.mkdtemp(prefix="bench_cold_src_"))
        args.sources = snapshot_sources(snap_root)
    results = []
    try:
        for sc in names:
            print(f"[bench_cold] {sc} ...", file=sys.stderr, flush=True)
            results.append(measure(sc, args, base_env, snap_root))
    finally:
        if snap_root is not None:
            shutil.rmtree(snap_root, ignore_errors=True)
    if args.in_place and _stamp() != stamp0:
        args.sources += " (WARNING: its sources changed during the benchmark)"
    report(results, args)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(results, indent=1, default=str))
    return 1 if any("error" in r for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
