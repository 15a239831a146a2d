"""``fsi run SCENE --dry-run``: what a run would build and how long it would take, without stepping.

The estimate:

* first time step dt: the fluid's rates evaluated on a copy of the built state, then
  ``beta * stable_dt`` (eq 35), the way ``hydrostatic-plate`` finds the coupler's first step
  (with ``policy="global"`` the solid's stable step also bounds it); for a solid-only scene
  ``beta * solid.stable_dt()``. Steps = t_end / dt.
* wall time of a fluid run: ``steps * (overhead + N / rate)``, N particles (fluid + boundary),
  ``rate`` in particle-steps per second and ``overhead`` in seconds per step, both measured once
  on this machine (about 2 s of ``hydrostatic-tank`` runs at two sizes, gauges sampled as a real
  run does) and cached in ``$XDG_CACHE_HOME/sph-fem-fsi/throughput.json`` (default
  ``~/.cache/...``) keyed by CPU model, dim and threads. The solid's own cost is not included.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
import pathlib
import platform
import time
from typing import Any

__all__ = ["DryRun", "cache_path", "cpu_model", "estimate", "first_step_dt", "throughput"]

#: hydrostatic-tank spacings (small, large) of the throughput measurement, per dim; the large
#: one with more than one thread reaches the solver's 20,000-particle threading threshold
_SIZES = {2: (0.05, 0.01), 3: (0.1, 0.05)}
_SIZES_THREADED = {2: (0.01, 0.0035), 3: (0.05, 0.02)}


def cache_path() -> pathlib.Path:
    """``$XDG_CACHE_HOME/sph-fem-fsi/throughput.json`` (``~/.cache`` when unset)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "sph-fem-fsi" / "throughput.json"


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo on Linux, else platform.processor())."""
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _key(dim: int, threads: int) -> str:
    return f"{cpu_model()} | dim={dim} | threads={threads}"


def _load() -> dict:
    try:
        d = json.loads(cache_path().read_text())
        return d if isinstance(d, dict) else {}
    except (OSError, ValueError):
        return {}


def _save(d: dict) -> None:
    p = cache_path()
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(d, indent=2) + "\n")
    os.replace(tmp, p)


def _time_steps(dim: int, dp: float, threads: int, seconds: float) -> tuple[int, int, float]:
    """(particles, steps, wall s) of stepping a hydrostatic tank for about ``seconds``."""
    from fluid_sph.solver import FluidSolver

    from . import api, runner
    from .scene import Probe

    scene = api.build_scene("hydrostatic-tank", dim=dim, dp=dp, t_end=1e3)
    fl = scene.fluid
    fl = FluidSolver(dataclasses.replace(fl.cfg, threads=threads), fl.state)
    scene.fluid = fl
    rec = runner._Recorder(scene, None, False)
    for _ in range(3):  # JIT load, first sort
        fl.step()
        rec.sample(Probe(fl.time, fl.step_count, fluid=fl))
    k = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fl.step()
        rec.sample(Probe(fl.time, fl.step_count, fluid=fl))
        k += 1
    return fl.state.n, k, time.perf_counter() - t0


def measure_throughput(dim: int, threads: int, seconds: float = 2.0) -> dict:
    """Measure the per-step overhead (s) and the particle-steps per second at two tank sizes.

    The model ``wall per step = overhead + N / rate`` goes through both measurements
    (overhead clipped at >= 0).
    """
    sizes = (_SIZES_THREADED if threads > 1 else _SIZES)[dim]
    pts = [_time_steps(dim, dp, threads, seconds / 2) for dp in sizes]
    (n1, k1, w1), (n2, k2, w2) = pts
    t1, t2 = w1 / k1, w2 / k2
    slope = (t2 - t1) / (n2 - n1)
    if slope <= 0:  # noisy machine: fall back to the large size's throughput, no overhead
        rate, overhead = n2 / t2, 0.0
    else:
        rate = 1.0 / slope
        overhead = max(0.0, t1 - n1 * slope)
    return {
        "particle_steps_per_s": rate,
        "overhead_s_per_step": overhead,
        "measured": datetime.datetime.now().isoformat(timespec="seconds"),
        "how": (
            f"hydrostatic-tank dim {dim}, {threads} thread(s), dp {sizes[0]} and {sizes[1]} m "
            f"({n1} and {n2} particles: {t1 * 1e3:.3g} and {t2 * 1e3:.3g} ms per step)"
        ),
    }


def throughput(dim: int, threads: int, measure: bool = True, log=None) -> tuple[dict | None, bool]:
    """The cached throughput entry for (this CPU, dim, threads), measured now if missing.

    Args:
        dim: 2 or 3. threads: the fluid's threads. measure: measure when missing.
        log: a stream told when a measurement starts (None: silent).

    Returns:
        (entry or None when missing and ``measure`` is False, whether it was measured now).
    """
    d = _load()
    k = _key(dim, threads)
    if k in d:
        return d[k], False
    if not measure:
        return None, False
    if log is not None:
        print(
            f"[fsi] measuring this machine's throughput (dim {dim}, {threads} thread(s), about "
            f"2 s; once: cached in {cache_path()})",
            file=log,
            flush=True,
        )
    entry = measure_throughput(dim, threads)
    d = _load()
    d[k] = entry
    _save(d)
    return entry, True


def first_step_dt(scene) -> tuple[float, str]:
    """The first time step (s) and how it was found, without touching the scene's state."""
    fluid, solid = scene.fluid, scene.solid
    beta = scene.dt_scale
    if fluid is not None:
        from fluid_sph.solver import FluidSolver
        from fluid_sph.state import ParticleState

        s = fluid.state
        copy = ParticleState(**{f.name: getattr(s, f.name).copy() for f in dataclasses.fields(s)})
        probe = FluidSolver(fluid.cfg, copy)
        probe.compute_rates()
        dt = probe.stable_dt()
        how = f"beta {beta:g} x the fluid's stable dt after the first rates"
        policy = getattr(scene.coupling, "policy", None)
        if solid is not None and policy == "global":
            dt = min(dt, solid.stable_dt())
            how += " and the solid's (global policy)"
        return beta * dt, how
    if solid is not None:
        return beta * solid.stable_dt(), f"beta {beta:g} x the solid's stable dt"
    raise ValueError(f"scene {scene.name} has neither a fluid nor a solid")


@dataclasses.dataclass
class DryRun:
    """What a run would build and its estimated cost.

    Attributes:
        scene: name. fluid, boundary: particles by kind. solid: the solid's summary() (or a
        kind name) or None. contact_segments: master segments of the solid's surface when a
        fluid is in contact with it, else None.
        dt_s, dt_how: the first step, s, and how it was found. t_end_s: end time, s.
        steps: estimated steps. threads: the fluid's threads. entry: the throughput entry used
        (None: no fluid). measured_now: the throughput was measured by this call.
        wall_s: estimated wall time, s (None without a fluid). cache: the cache file.
    """

    scene: str
    fluid: int
    boundary: int
    solid: dict | None
    contact_segments: int | None
    dt_s: float
    dt_how: str
    t_end_s: float
    steps: int
    dim: int | None
    threads: int | None
    entry: dict | None
    measured_now: bool
    wall_s: float | None
    cache: pathlib.Path

    def text(self) -> str:
        lines = [f"[fsi] dry run of {self.scene}: built, nothing stepped or written"]
        if self.fluid or self.boundary:
            lines.append(
                f"[fsi] particles: {self.fluid:,} fluid + {self.boundary:,} boundary = "
                f"{self.fluid + self.boundary:,}"
            )
        if self.solid is not None:
            s = self.solid
            parts = [str(s.get("kind", "solid"))]
            if "cells" in s:
                parts.append(f"{s['cells']:,} elements, {s.get('nodes', 0):,} nodes")
            lines.append("[fsi] solid: " + ", ".join(parts))
        if self.contact_segments is not None:
            lines.append(f"[fsi] contact segments: {self.contact_segments:,}")
        lines.append(
            f"[fsi] first time step {self.dt_s:.4g} s ({self.dt_how}); t_end {self.t_end_s:g} s "
            f"=> about {self.steps:,} steps"
        )
        if self.entry is None:
            lines.append(
                "[fsi] estimated wall time: n/a (no fluid; the cached throughput is the SPH "
                "fluid's)"
            )
        else:
            e = self.entry
            lines.append(
                f"[fsi] throughput: {e['particle_steps_per_s']:.3g} particle-steps/s + "
                f"{e['overhead_s_per_step'] * 1e3:.3g} ms per step (dim {self.dim}, "
                f"{self.threads} thread(s); {'measured now' if self.measured_now else 'cached'}, "
                f"{e['measured']}: {e['how']}); cache: {self.cache}"
            )
            extra = (
                " (the SPH fluid only: the solid and contact not included)" if self.solid else ""
            )
            lines.append(
                f"[fsi] estimated wall time: {_hms(self.wall_s)}{extra}; the time steps only: "
                "snapshot PNGs (about 0.3 s each) and output frames come on top"
            )
        return "\n".join(lines)


def _hms(s: float) -> str:
    if s < 60:
        return f"{s:.3g} s"
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d} ({s:,} s)"


def estimate(scene, measure: bool = True, log=None) -> DryRun:
    """Describe a built scene and estimate its steps and wall time (no stepping).

    Args:
        scene: a built fsi.scene.Scene. measure: measure the throughput when not cached.
        log: a stream told when a throughput measurement starts (None: silent).
    """
    fl, so = scene.fluid, scene.solid
    nf = nb = 0
    dim = threads = None
    if fl is not None:
        nf = int(fl.n_fluid)
        nb = int(fl.state.n) - nf
        dim = int(fl.cfg.dim)
        threads = int(getattr(fl, "_threads", 1))
    solid: dict[str, Any] | None = None
    segs = None
    if so is not None:
        solid = so.summary() if hasattr(so, "summary") else {"kind": type(so).__name__}
        if fl is not None and hasattr(so, "surface"):  # contact only where a fluid touches it
            segs = int(so.surface().segments.shape[0])
    dt, how = first_step_dt(scene)
    steps = int(math.ceil(scene.t_end / dt - 1e-9)) if dt > 0 else 0
    entry = None
    now = False
    wall = None
    if fl is not None:
        entry, now = throughput(dim, threads, measure, log)
        if entry is not None:
            n = nf + nb
            wall = steps * (entry["overhead_s_per_step"] + n / entry["particle_steps_per_s"])
    return DryRun(scene.name, nf, nb, solid, segs, dt, how, scene.t_end, steps, dim, threads,
                  entry, now, wall, cache_path())  # fmt: skip
