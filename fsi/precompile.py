"""Cold start: the scene's Numba kernels compiled in two processes before its first step.

On a fresh clone (an empty Numba cache) every ``cache=True`` kernel compiles on its first
call, one after the other: 25-40 s before the first step of a 3D column scene on this
project's 2-core machine, 95 % of it Numba. Before the scene is built, :func:`start` lists
the kernels the scene's first step will call (``fluid_sph.precompile``, and
``coupling.precompile`` for a scene with contact), keeps those that are not yet in Numba's
cache, and splits them in two by their rough compile times: one share goes to a helper
process (``python -m fsi.precompile``), which compiles it and writes it to the cache; the
other is compiled here by :meth:`Precompile.finish` while the helper works, after the
scene is built. ``finish`` then waits for the helper, and the first step loads its share
from the cache. The kernels and the results are the same; only the order of compilation
changes. If the helper fails or a signature does not match a real call, that kernel
compiles on its first call as before.

It runs only where it can gain: one process (not under ``mpiexec``, whose ranks compile
anyway), at least two cores and two Numba threads, a kernel missing from the cache, and
``FSI_PRECOMPILE`` not set to ``0``.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import time

#: the environment variable that turns the split off ("0")
ENV = "FSI_PRECOMPILE"
#: the helper's start (interpreter, numpy, numba, the kernels' modules), s
HELPER_START_S = 1.5
#: below this much compilation (s, by the kernels' cost hints) a helper does not pay
MIN_COLD_S = 3.0
#: the packages' root, for the helper's import path
_ROOT = pathlib.Path(__file__).resolve().parent.parent


def kernels(dim: int, contact: bool, kernel: str = "cubic") -> list[tuple]:
    """The first step's kernels, ``(name, dispatcher, argtypes, cost_s)`` each: the fluid's
    in ``dim`` (2 or 3) with the smoothing kernel ``kernel``, and the contact's when
    ``contact``."""
    from fluid_sph.precompile import step_kernels

    ks = step_kernels(dim, kernel)
    if contact:
        from coupling.precompile import contact_kernels

        ks += contact_kernels(dim)
    return ks


def cached(dispatcher, argtypes) -> bool:
    """Whether a call with ``argtypes`` would not compile: the overload is loaded, or
    Numba's cache holds it for this source (True too when it cannot tell: then no helper
    starts for it)."""
    try:
        if argtypes in dispatcher.overloads:
            return True
        cache = dispatcher._cache
        key = cache._index_key(argtypes, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # no cache (NUMBA_DISABLE_JIT, cache=False) or another Numba layout
        return True


def split(costs: list[float], groups: list | None = None,
          helper_start: float = HELPER_START_S, pinned=()) -> tuple[list, list]:  # fmt: skip
    """Indices of the kernels for this process and for the helper.

    Entries with the same ``groups`` key (one dispatcher's signatures) stay together: two
    processes writing different signatures of one function to Numba's cache at once could
    leave its index naming the other's data file. The ``pinned`` indices (and their groups)
    stay here: the scene's build calls them, here, before a helper would have them cached,
    so given to the helper they would compile twice. Then the largest group first, each to
    the process that is free sooner (the helper starts ``helper_start`` s late).
    """
    keys = list(range(len(costs))) if groups is None else groups
    members: dict = {}
    for i, k in enumerate(keys):
        members.setdefault(k, []).append(i)
    here, there = [], []
    t_here, t_there = 0.0, helper_start
    pinned_keys = {keys[i] for i in pinned}
    for k in pinned_keys:
        here += members[k]
        t_here += sum(costs[i] for i in members[k])
    rest = [m for k, m in members.items() if k not in pinned_keys]
    for idx in sorted(rest, key=lambda m: -sum(costs[i] for i in m)):
        cost = sum(costs[i] for i in idx)
        if t_there < t_here:
            there += idx
            t_there += cost
        else:
            here += idx
            t_here += cost
    return sorted(here), sorted(there)


class Precompile:
    """A helper process compiling its share of the kernels; :meth:`finish` compiles the
    rest here and waits for it.

    Attributes:
        here, helper: the kernels' names compiled in this process and by the helper.
        seconds: wall time from the helper's start to the end of :meth:`finish`, s (None
            before).
        helper_rc: the helper's exit status (None before :meth:`finish`).
    """

    def __init__(self, ks: list[tuple], here: list[int], there: list[int], proc):
        self._ks = ks
        self._here = here
        self._proc = proc
        self.here = [ks[i][0] for i in here]
        self.helper = [ks[i][0] for i in there]
        self.seconds = None
        self.helper_rc = None
        self._t0 = time.perf_counter()

    def finish(self, timeout: float = 900.0) -> None:
        """Compile this process's share, then wait for the helper (at most ``timeout`` s;
        a helper still running then is killed, and its kernels compile on first call)."""
        t0 = time.perf_counter()
        for i in self._here:
            _, disp, argtypes, _ = self._ks[i]
            try:
                disp.compile(argtypes)
            except Exception:  # the real call compiles it, and reports a real error there
                pass
        try:
            self.helper_rc = self._proc.wait(timeout=max(timeout - (time.perf_counter() - t0), 1))
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self.helper_rc = self._proc.wait()
        self.seconds = time.perf_counter() - self._t0

    def cancel(self) -> None:
        """Stop the helper (the scene could not be built; harmless once it has ended)."""
        self._proc.kill()
        self.helper_rc = self._proc.wait()

    def note(self) -> str:
        """One line for the run's summary (``notes``): what was compiled where, how long."""
        rc = "" if self.helper_rc == 0 else f"; the helper exited with {self.helper_rc}"
        return (
            f"cold start: {len(self.here) + len(self.helper)} Numba kernels compiled in 2 "
            f"processes ({len(self.helper)} by the helper) in {self.seconds:.1f} s with the "
            f"scene's build (fsi.precompile{rc})"
        )


def _enabled() -> bool:
    if os.environ.get(ENV, "1").strip() == "0":
        return False
    from . import runner

    if runner._launched_in_parallel() or runner._size() > 1:
        return False
    import numba

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return cores >= 2 and numba.config.NUMBA_NUM_THREADS >= 2


def start(dim: int, contact: bool, kernel: str = "cubic") -> Precompile | None:
    """Start the helper on its share of the cold kernels of a scene in ``dim`` with or
    without contact, with the smoothing kernel ``kernel``; None where the split is off or
    would not gain (see the module)."""
    if not _enabled():
        return None
    ks = kernels(dim, contact, kernel)
    cold = [i for i, k in enumerate(ks) if not cached(k[1], k[2])]
    if sum(ks[i][3] for i in cold) < MIN_COLD_S:
        return None
    from fluid_sph.precompile import SETUP

    pinned = [j for j, i in enumerate(cold) if ks[i][0] in SETUP]
    here, there = split([ks[i][3] for i in cold], [id(ks[i][1]) for i in cold], pinned=pinned)
    here, there = [cold[i] for i in here], [cold[i] for i in there]
    if not there:
        return None
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    )
    cmd = [sys.executable, "-m", "fsi.precompile", str(dim), "1" if contact else "0", kernel]
    cmd += [",".join(map(str, there))]
    proc = subprocess.Popen(
        cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    return Precompile(ks, here, there, proc)


def for_scene(module, values: dict) -> Precompile | None:
    """:func:`start` for a scene module whose ``PRECOMPILE`` names its solvers' kernels
    (``"fluid"``, ``"contact"``), in ``values["dim"]``; None for a scene without it."""
    parts = getattr(module, "PRECOMPILE", ())
    if "fluid" not in parts:
        return None
    return start(int(values.get("dim", 3)), "contact" in parts, values.get("kernel", "cubic"))


def build(module, values: dict, build_fn, log=sys.stderr):
    """``build_fn()`` (the scene's build) with the cold kernels compiled in two processes
    meanwhile (:func:`for_scene`); returns what ``build_fn`` returns. A build that raises
    stops the helper."""
    pre = for_scene(module, values)
    if pre is None:
        return build_fn()
    n = len(pre.here) + len(pre.helper)
    print(f"[fsi] compiling {n} Numba kernels in 2 processes (first run of this code here; "
          "cached for later runs) ...", file=log, flush=True)  # fmt: skip
    try:
        scene = build_fn()
        pre.finish()
    except BaseException:  # a bad scene or Ctrl-C: no helper left running
        pre.cancel()
        raise
    ok = "" if pre.helper_rc == 0 else f" (the helper exited with {pre.helper_rc})"
    print(f"[fsi] ... built and compiled in {pre.seconds:.1f} s{ok}", file=log, flush=True)
    notes = getattr(scene, "notes", None)
    if isinstance(notes, list):
        notes.append(pre.note())
    return scene


def main(argv: list[str]) -> int:
    """The helper: ``python -m fsi.precompile DIM CONTACT(0|1) KERNEL I,J,...`` compiles
    kernels I, J, ... of :func:`kernels` (Numba writes them to its cache)."""
    dim, contact, kernel, which = int(argv[0]), argv[1] == "1", argv[2], argv[3]
    ks = kernels(dim, contact, kernel)
    for i in map(int, which.split(",")):
        _, disp, argtypes, _ = ks[i]
        disp.compile(argtypes)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
