"""What a scene is: the parts to run, what to record, what to report.

A scene module (``fsi/scenes/<name>.py``) defines ``PARAMS: list[Param]`` and
``build(values: dict) -> Scene``. ``build`` receives validated values, may raise
``ParameterError`` for inconsistent combinations, and must not start any time stepping.
A scene without an elastic solid must not import DOLFINx (import ``solid_dolfinx`` inside
``build`` only when the scene needs it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from coupling.protocols import Probe

__all__ = ["Gauge", "Probe", "Reference", "Scene"]


@dataclass
class Gauge:
    """A group of history columns sampled together.

    Attributes:
        columns: the history columns. sample: probe -> one value per column.
        state: the dict a gauge keeps its own state in between samples (a start value, the
            time of its last sampling), name -> number or numpy array, or None (no state).
            A checkpoint saves it and a restart refills the same dict in place, so that the
            gauge's ``sample`` (which closes over it) goes on as if never stopped.
    """

    columns: list[str]
    sample: Callable[[Probe], Sequence[float]]
    state: dict | None = None


@dataclass
class Reference:
    """A reference curve or value drawn on the main plot.

    Attributes:
        column: history column it compares with.
        label: legend text.
        t, values: a curve (arrays), or t=None and values a scalar (a horizontal line).
    """

    column: str
    label: str
    values: Any
    t: np.ndarray | None = None


@dataclass
class Scene:
    """Everything a run needs, built and validated before any work starts.

    Attributes:
        name: scene name. params: every parameter value (recorded in summary.json).
        t_end: end time, s. dt_scale: beta (eq 35), in (0, 1].
        fluid: a fluid solver (fluid_sph.FluidSolver) or None.
        solid: any SolidSolver or None.
        external_forces: for solid-only scenes, f(t) -> nodal forces (n, dim) in N applied to
            the solid's surface nodes each step.
        coupling: coupler settings (coupling.CouplerSettings) when fluid and solid interact.
        gauges: history columns (``t`` and ``step`` are always written first).
        results: f(history: dict[str, np.ndarray], scene) -> dict of key results.
        plot_columns: history columns on the main PNG.
        references: reference curves/values drawn on the main PNG.
        field_interval: time between particle/solid field outputs, s (<= 0: first and last only).
        history_interval: time between history samples, s (0: every step).
        notes: free text lines recorded in summary.json.
        plots: f(history, results, out_dir) -> list of PNG paths, the scene's own figures
            (force against the experiment, ...), drawn after the run on rank 0.
        snapshot_times: times (s) of the snapshot PNGs of the particles (empty: none).
        snapshot_view: keyword arguments for fsi.snapshots.write_snapshot (view, slice...).
        force_scale: factor on the contact force a gauge reports (2 when a symmetry plane
            halves the tank through the structure), recorded in summary.json.
    """

    name: str
    params: dict
    t_end: float
    dt_scale: float = 0.9
    fluid: Any = None
    solid: Any = None
    external_forces: Callable[[float], np.ndarray] | None = None
    coupling: Any = None
    gauges: list[Gauge] = field(default_factory=list)
    results: Callable[[dict, Scene], dict] | None = None
    plot_columns: list[str] = field(default_factory=list)
    references: list[Reference] = field(default_factory=list)
    field_interval: float = 0.0
    history_interval: float = 0.0
    notes: list[str] = field(default_factory=list)
    plots: Callable[[dict, dict, Any], list] | None = None
    snapshot_times: list[float] = field(default_factory=list)
    snapshot_view: dict = field(default_factory=dict)
    force_scale: float = 1.0
