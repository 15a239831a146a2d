"""The small protocols through which the coupler meets the solvers.

Nothing here imports a solver: any object with these attributes and methods will do
(structural typing), so a user can pass the DOLFINx elastic solid, a rigid body, a
prescribed-motion body or their own solver.

Conventions (SI units throughout):

* ``dim`` is 2 or 3.
* The wetted surface is a set of *master segments*: 2-node lines in 2D, 4-node bilinear
  quadrilaterals in 3D. ``segments[k]`` lists indices into the surface node arrays.
* Orientation: the segment normal points *out of the solid* (into the fluid).
  In 2D the outward normal of segment (a, b) is ``(t_y, -t_x)`` with ``t = (x_b - x_a)/|x_b - x_a|``
  (the solid lies on the left of a -> b). In 3D the outward normal of quad (n0, n1, n2, n3)
  is along ``(x1 - x0) x (x3 - x0)`` (nodes counter-clockwise seen from the fluid).
* Every array the coupler sees is the same on every MPI rank.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class SurfaceTopology:
    """The wetted surface of a solid, fixed for the run.

    Attributes:
        segments: (m, 2) int64 in 2D or (m, 4) int64 in 3D, indices into the surface nodes.
        segment_mass: (m,) float64, kg. The solid mass attributed to each segment (m2 in eq 33).
        n_nodes: number of surface nodes.
        name: label used in histories ("plate", "column", ...).
    """

    segments: np.ndarray
    segment_mass: np.ndarray
    n_nodes: int
    name: str = "solid"

    def __post_init__(self):
        seg = np.ascontiguousarray(self.segments, dtype=np.int64)
        mass = np.ascontiguousarray(self.segment_mass, dtype=np.float64)
        object.__setattr__(self, "segments", seg)
        object.__setattr__(self, "segment_mass", mass)
        if seg.ndim != 2 or seg.shape[1] not in (2, 4):
            raise ValueError(
                f"segments must have shape (m, 2) in 2D or (m, 4) in 3D, got {seg.shape}"
            )
        if seg.shape[0] == 0:
            raise ValueError("the solid has no wetted segments (segments has 0 rows)")
        if mass.shape != (seg.shape[0],):
            raise ValueError(f"segment_mass must have shape ({seg.shape[0]},), got {mass.shape}")
        if np.any(mass <= 0.0):
            raise ValueError("segment_mass must be > 0 kg for every segment")
        if seg.min() < 0 or seg.max() >= self.n_nodes:
            raise ValueError(
                f"segment node indices must lie in [0, {self.n_nodes - 1}], "
                f"got [{seg.min()}, {seg.max()}]"
            )


@runtime_checkable
class SolidSolver(Protocol):
    """What the coupler needs of any solid.

    The coupler calls, per coupling step: ``surface_state()`` (read), then
    ``apply_surface_forces(f)`` (the contact reaction, held during the next advance),
    then ``advance(dt)`` once or several times (sub-cycling), and ``stable_dt()``.
    """

    dim: int
    time: float

    def surface(self) -> SurfaceTopology:
        """The wetted segments, fixed for the run."""
        ...

    def surface_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Current coordinates (n, dim) in m and velocities (n, dim) in m/s of the surface nodes."""
        ...

    def apply_surface_forces(self, forces: np.ndarray) -> None:
        """Nodal forces (n, dim) in N on the surface nodes, held until the next call."""
        ...

    def advance(self, dt: float) -> None:
        """Advance the solid by dt seconds under the held forces."""
        ...

    def stable_dt(self) -> float:
        """The largest stable explicit time step in s (no safety factor applied)."""
        ...


#: the optional verbs of :class:`Checkpointable`, in the order a checkpoint uses them
CHECKPOINT_VERBS = ("checkpoint_state", "restore_state")


@runtime_checkable
class Checkpointable(Protocol):
    """Optional verbs of a solver (fluid or solid) whose run can be checkpointed and restarted.

    Not part of :class:`SolidSolver`: a solid without them runs as before, but
    ``fsi run --checkpoint-interval`` and ``--restart`` refuse it, naming the missing method
    (:func:`missing_checkpoint_verbs`).

    The state is taken between two steps (never inside one) and must hold everything the
    next step depends on, so that ``restore_state(checkpoint_state())`` on a freshly built
    solver of the same configuration continues bit for bit as the original would have.
    Values are numpy arrays or Python/numpy scalars (float, int, bool); keys are plain names
    (letters, digits, ``_ . -``), stored as datasets of an HDF5 group by ``fsi.checkpoint``.
    Under MPI both verbs are collective and the dict is the same on every rank.
    """

    def checkpoint_state(self) -> dict[str, np.ndarray | float | int]:
        """The solver's whole time-stepping state (copies), SI units."""
        ...

    def restore_state(self, state: dict[str, np.ndarray | float | int]) -> None:
        """Take back a state from :meth:`checkpoint_state`; ValueError if it does not fit."""
        ...


def missing_checkpoint_verbs(obj: Any) -> list[str]:
    """The :data:`CHECKPOINT_VERBS` that ``obj`` lacks (empty: it can be checkpointed)."""
    return [name for name in CHECKPOINT_VERBS if not callable(getattr(obj, name, None))]


@dataclass
class Probe:
    """What an observer (a gauge) sees at a sample time; the coupler hands one per step.

    Attributes:
        t: time, s. step: step count.
        fluid: the fluid solver or None. solid: the solid solver or None.
        contact_force: total force (dim,) in N exerted by the fluid on the solid through
            contact (None without coupling).
        contact: the coupler's last contact result (coupling.contact.ContactResult) or None.
    """

    t: float
    step: int
    fluid: Any = None
    solid: Any = None
    contact_force: np.ndarray | None = None
    contact: Any = None
