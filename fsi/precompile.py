"""Cold start: the scene's Numba kernels compiled in two processes before its first step.

On a fresh clone (an empty Numba cache) every ``cache=True`` kernel compiles on its first
call, one after the other: 25-40 s before the first step of a 3D column scene on this
project's 2-core machine, 95 % of it Numba. Before the scene is built, :func:`start` lists
the kernels the scene's first step will call (``fluid_sph.precompile``, and
``coupling.precompile`` for a scene with contact), keeps those that are not yet in Numba's
cache, and groups them by function (one dispatcher's signatures together), the largest
first by their rough compile times. A helper process (``python -m fsi.precompile``) and
this one, once the scene is built (:meth:`Precompile.finish`), take the groups in that
order, each the next one the other has not taken (a claim file created exclusively in a
shared folder), so both stay busy until the list is done however far the rough times are
off; the groups the scene's build itself calls (``fluid_sph.precompile.SETUP``) are this
process's from the start, and the pair loops (``fluid_sph.precompile.FROM_CACHE``) are the
helper's only. ``finish`` then waits for the helper, and the first step loads its share
from the cache. The kernels are the same, and so are the results: those of every later
run, which loads them all from the cache (``tests/test_precompile.py``). If the helper fails or a signature does not match a real call, that kernel
compiles on its first call as before.

It runs only where it can gain: one process (not under ``mpiexec``, whose ranks compile
anyway), at least two cores and two Numba threads, a kernel missing from the cache, and
``FSI_PRECOMPILE`` not set to ``0``.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

#: the environment variable that turns the split off ("0")
ENV = "FSI_PRECOMPILE"
#: below this much compilation (s, by the kernels' cost hints) a helper does not pay
MIN_COLD_S = 3.0
#: the packages' root, for the helper's import path
_ROOT = pathlib.Path(__file__).resolve().parent.parent


def kernels(dim: int, contact: bool, kernel: str = "cubic", eos: str = "gruneisen") -> list[tuple]:
    """The first step's kernels, ``(name, dispatcher, argtypes, cost_s)`` each: the fluid's
    in ``dim`` (2 or 3) with the smoothing kernel ``kernel`` and the EOS ``eos``, and the
    contact's when ``contact``."""
    from fluid_sph.precompile import step_kernels

    ks = step_kernels(dim, kernel, eos)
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


def groups(costs: list[float], keys: list, pinned=(), helper_only=()) -> tuple[list, int, int]:
    """The kernels in groups, in the order the two processes take them.

    Entries with the same ``keys`` (one dispatcher's signatures) form one group: two
    processes writing different signatures of one function to Numba's cache at once could
    leave its index naming the other's data file. The groups of the ``pinned`` indices come
    first and are this process's: the scene's build calls them here, before a helper could
    have them cached (taken by the helper, they would compile twice). Then the groups of
    the ``helper_only`` indices, which only the helper takes (this process loads them from
    the cache, as every later run does: see ``fluid_sph.precompile.FROM_CACHE``). The others
    follow, the largest first, so the last ones taken are the small ones.

    Returns:
        (order, n_pinned, n_helper): a list of lists of indices; the leading ``n_pinned``
        groups are pinned here, the next ``n_helper`` the helper's only.
    """
    members: dict = {}
    for i, k in enumerate(keys):
        members.setdefault(k, []).append(i)
    pinned_keys = list(dict.fromkeys(keys[i] for i in pinned))
    helper_keys = [k for k in dict.fromkeys(keys[i] for i in helper_only) if k not in pinned_keys]
    rest = [m for k, m in members.items() if k not in pinned_keys and k not in helper_keys]
    rest.sort(key=lambda m: -sum(costs[i] for i in m))
    head = [members[k] for k in pinned_keys] + [members[k] for k in helper_keys]
    return head + rest, len(pinned_keys), len(helper_keys)


def claim(folder: str, group: int) -> bool:
    """Take group ``group`` of a shared list (True), unless a process took it already
    (False): the claim file is created exclusively, so exactly one process gets it."""
    try:
        fd = os.open(os.path.join(folder, f"{group}.claim"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    os.close(fd)
    return True


def _compile(ks, idx) -> None:
    """Compile kernels ``idx`` of ``ks`` (those already compiled return at once); a kernel
    that fails to compile here compiles on its first call and reports a real error there."""
    for i in idx:
        _, disp, argtypes, _ = ks[i]
        try:
            disp.compile(argtypes)
        except Exception:  # noqa: BLE001 - see the docstring
            pass


def _compile_groups(ks, order, folder, taken: list, first: int = 0) -> None:
    """Compile every group of ``order`` from ``first`` on that this process can claim, in
    order (their indices appended to ``taken``)."""
    for g, idx in enumerate(order):
        if g < first or not claim(folder, g):
            continue
        taken += idx
        _compile(ks, idx)


class Precompile:
    """A helper process compiling the kernels it claims; :meth:`finish` compiles here the
    ones it has not claimed and waits for it.

    Attributes:
        here, helper: the kernels' names compiled in this process and by the helper (set
            by :meth:`finish` or :meth:`cancel`).
        n: the kernels to compile.
        seconds: wall time from the helper's start to the end of :meth:`finish`, s (None
            before).
        helper_rc: the helper's exit status (None before :meth:`finish`).
    """

    def __init__(self, ks: list[tuple], order: list[list[int]], folder: str | None, proc,
                 n_pinned: int = 0, n_helper: int = 0):  # fmt: skip
        self._ks = ks
        self._order = order
        self._n_pinned = n_pinned
        self._n_helper = n_helper
        self._folder = folder
        self._proc = proc
        self.n = sum(len(g) for g in order)
        self._taken: list[int] = [i for g in order[:n_pinned] for i in g]
        self.here: list[str] = []
        self.helper: list[str] = []
        self.seconds = None
        self.helper_rc = None
        self._t0 = time.perf_counter()

    def finish(self, timeout: float = 900.0) -> None:
        """Compile the groups the helper has not claimed, then wait for it (at most
        ``timeout`` s; a helper still running then is killed, and its kernels compile on
        first call)."""
        t0 = time.perf_counter()
        # the pinned groups: mostly compiled by the build's calls by now
        _compile(self._ks, [i for g in self._order[: self._n_pinned] for i in g])
        if self._folder is not None:
            first = self._n_pinned + self._n_helper  # the helper's own groups left to it
            _compile_groups(self._ks, self._order, self._folder, self._taken, first)
        try:
            self.helper_rc = self._proc.wait(timeout=max(timeout - (time.perf_counter() - t0), 1))
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self.helper_rc = self._proc.wait()
        self.seconds = time.perf_counter() - self._t0
        self._record()

    def cancel(self) -> None:
        """Stop the helper (the scene could not be built; harmless once it has ended)."""
        self._proc.kill()
        self.helper_rc = self._proc.wait()
        self._record()

    def _record(self) -> None:
        mine = set(self._taken)
        every = [i for g in self._order for i in g]
        self.here = [self._ks[i][0] for i in every if i in mine]
        self.helper = [self._ks[i][0] for i in every if i not in mine]
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)
            self._folder = None

    def note(self) -> str:
        """One line for the run's summary (``notes``): what was compiled where, how long."""
        rc = "" if self.helper_rc == 0 else f"; the helper exited with {self.helper_rc}"
        return (
            f"cold start: {self.n} Numba kernels compiled in 2 processes ({len(self.helper)} "
            f"by the helper) in {self.seconds:.1f} s with the scene's build "
            f"(fsi.precompile{rc})"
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


def start(
    dim: int, contact: bool, kernel: str = "cubic", eos: str = "gruneisen"
) -> Precompile | None:
    """Start the helper on its share of the cold kernels of a scene in ``dim`` with or
    without contact, with the smoothing kernel ``kernel`` and the EOS ``eos``; None where
    the split is off or would not gain (see the module)."""
    if not _enabled():
        return None
    ks = kernels(dim, contact, kernel, eos)
    cold = [i for i, k in enumerate(ks) if not cached(k[1], k[2])]
    if sum(ks[i][3] for i in cold) < MIN_COLD_S:
        return None
    from fluid_sph.precompile import FROM_CACHE, SETUP

    pinned = [j for j, i in enumerate(cold) if ks[i][0] in SETUP]
    helper_only = [j for j, i in enumerate(cold) if ks[i][0] in FROM_CACHE]
    costs, keys = [ks[i][3] for i in cold], [id(ks[i][1]) for i in cold]
    order, n_pinned, n_helper = groups(costs, keys, pinned, helper_only)
    order = [[cold[j] for j in g] for g in order]
    if len(order) <= n_pinned:
        return None  # nothing a helper could take
    folder = tempfile.mkdtemp(prefix="fsi-precompile-")
    for g in range(n_pinned):  # the build's own: this process's before the helper starts
        claim(folder, g)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    )
    cmd = [sys.executable, "-m", "fsi.precompile", str(dim), "1" if contact else "0", kernel, eos]
    cmd += [folder, ";".join(",".join(map(str, g)) for g in order)]
    proc = subprocess.Popen(
        cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    return Precompile(ks, order, folder, proc, n_pinned, n_helper)


def for_scene(module, values: dict) -> Precompile | None:
    """:func:`start` for a scene module whose ``PRECOMPILE`` names its solvers' kernels
    (``"fluid"``, ``"contact"``), in ``values["dim"]``; None for a scene without it."""
    parts = getattr(module, "PRECOMPILE", ())
    if "fluid" not in parts:
        return None
    dim, contact = int(values.get("dim", 3)), "contact" in parts
    return start(dim, contact, values.get("kernel", "cubic"), values.get("eos", "gruneisen"))


def build(module, values: dict, build_fn, log=sys.stderr):
    """``build_fn()`` (the scene's build) with the cold kernels compiled in two processes
    meanwhile (:func:`for_scene`); returns what ``build_fn`` returns. A build that raises
    stops the helper."""
    pre = for_scene(module, values)
    if pre is None:
        return build_fn()
    n = pre.n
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
    """The helper: ``python -m fsi.precompile DIM CONTACT(0|1) KERNEL EOS FOLDER I,J;K;...``
    compiles, in order, each group (``;``-separated lists of indices into :func:`kernels`)
    it can claim in FOLDER (Numba writes them to its cache)."""
    dim, contact, kernel, eos = int(argv[0]), argv[1] == "1", argv[2], argv[3]
    folder, spec = argv[4], argv[5]
    ks = kernels(dim, contact, kernel, eos)
    order = [[int(i) for i in g.split(",")] for g in spec.split(";") if g]
    _compile_groups(ks, order, folder, [])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
