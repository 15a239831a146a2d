"""Rigid solids for the coupler, and numpy helpers on wetted-surface arrays.

Plain numpy: no DOLFINx, no fluid. Both bodies satisfy :class:`coupling.protocols.SolidSolver`
(``stable_dt()`` is ``inf``: a rigid body never limits the time step).

* :class:`RigidFixed`: a body that does not move; it records the forces applied to it
  (``net_force``, ``net_moment``, a history per advance, the impulse).
* :class:`RigidPrescribed`: a body whose nodes all move with a prescribed velocity v(t); the
  positions integrate with the leap-frog half-step convention of the elastic solid,
  ``x^(n+1) = x^n + dt v(t^n + dt/2)`` (exact for piecewise linear v), and ``surface_state``
  reports the half-step velocity ``v(t^n - dt/2)`` of the last advance (v(0) before the first).

Shape helpers return ``(x, segments)`` with the orientation of :mod:`coupling.protocols`
(outward normal: ``(t_y, -t_x)`` in 2D, the solid on the left of a -> b;
``(x1 - x0) x (x3 - x0)`` in 3D): :func:`line_surface`, :func:`polyline_surface`,
:func:`rectangle_outline` (2D) and :func:`rectangle_patch`, :func:`box_surface` (3D).

In 2D every extensive quantity is per metre of out-of-plane depth (N/m, kg/m).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from coupling.protocols import SurfaceTopology

# --------------------------------------------------------------------------- geometry


def _check_surface(x: np.ndarray, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.ascontiguousarray(x, dtype=np.float64)
    seg = np.ascontiguousarray(segments, dtype=np.int64)
    if x.ndim != 2 or x.shape[1] not in (2, 3):
        raise ValueError(f"x must have shape (n, 2) or (n, 3), got {x.shape}")
    want = 2 if x.shape[1] == 2 else 4
    if seg.ndim != 2 or seg.shape[1] != want:
        raise ValueError(
            f"segments must have shape (m, {want}) for dim {x.shape[1]}, got {seg.shape}"
        )
    if seg.size and (seg.min() < 0 or seg.max() >= x.shape[0]):
        raise ValueError(f"segment node indices must lie in [0, {x.shape[0] - 1}]")
    return x, seg


_GP = 0.5 + np.array([-0.5, 0.5]) / math.sqrt(3.0)  # 2-point Gauss on [0, 1], weights 1/2


def _quad_gauss(xq: np.ndarray):
    """Bilinear quad (m, 4, 3) in cyclic order: yields (N (4,), x_s x x_t (m, 3), w)."""
    for s in _GP:
        for t in _GP:
            N = np.array([(1 - s) * (1 - t), s * (1 - t), s * t, (1 - s) * t])
            dNs = np.array([-(1 - t), 1 - t, t, -t])
            dNt = np.array([-(1 - s), -s, s, 1 - s])
            xs = np.einsum("a,mai->mi", dNs, xq)
            xt = np.einsum("a,mai->mi", dNt, xq)
            yield N, np.cross(xs, xt), 0.25


def segment_normals(x: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Unit outward normals of the segments, (m, dim).

    2D: (t_y, -t_x) of the unit tangent a -> b. 3D: along (x1 - x0) x (x3 - x0) (the corner
    normal at node 0; for a flat parallelogram this is the normal everywhere).
    """
    x, seg = _check_surface(x, segments)
    if x.shape[1] == 2:
        t = x[seg[:, 1]] - x[seg[:, 0]]
        n = np.stack([t[:, 1], -t[:, 0]], axis=1)
    else:
        n = np.cross(x[seg[:, 1]] - x[seg[:, 0]], x[seg[:, 3]] - x[seg[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def segment_areas(x: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Lengths (2D, m) or areas (3D, m^2, exact for bilinear quads) of the segments, (m,)."""
    x, seg = _check_surface(x, segments)
    if x.shape[1] == 2:
        return np.linalg.norm(x[seg[:, 1]] - x[seg[:, 0]], axis=1)
    xq = x[seg]
    area = np.zeros(seg.shape[0])
    for _N, n, w in _quad_gauss(xq):
        area += w * np.linalg.norm(n, axis=1)
    return area


def pressure_forces(x: np.ndarray, segments: np.ndarray, pressure) -> np.ndarray:
    """Consistent nodal forces of a pressure on the segments, (n, dim) N (N/m in 2D).

    The traction is ``-p n`` (positive p pushes into the solid). 2D: each node of a line gets
    ``-p L / 2 n``. 3D: ``f_a = -p * integral of N_a (x_s x x_t) ds dt`` with 2x2 Gauss on the
    bilinear quad (exact for flat and warped bilinear quads).

    Args:
        x: (n, dim) node coordinates, m. segments: (m, 2) or (m, 4).
        pressure: Pa, scalar or (m,) per segment.
    """
    x, seg = _check_surface(x, segments)
    p = np.broadcast_to(np.asarray(pressure, dtype=np.float64), (seg.shape[0],))
    dim = x.shape[1]
    f = np.zeros_like(x)
    if dim == 2:
        t = x[seg[:, 1]] - x[seg[:, 0]]
        nl = np.stack([t[:, 1], -t[:, 0]], axis=1)  # |nl| = segment length
        fe = -0.5 * p[:, None] * nl
        np.add.at(f, seg[:, 0], fe)
        np.add.at(f, seg[:, 1], fe)
        return f
    xq = x[seg]
    for N, n, w in _quad_gauss(xq):
        for a in range(4):
            np.add.at(f, seg[:, a], -(w * N[a]) * p[:, None] * n)
    return f


def net_moment(x: np.ndarray, forces: np.ndarray, about: Sequence[float]) -> np.ndarray:
    """Moment of nodal forces about a point: scalar z-moment in 2D (shape ()), (3,) in 3D, N m."""
    r = np.asarray(x, dtype=np.float64) - np.asarray(about, dtype=np.float64)
    f = np.asarray(forces, dtype=np.float64)
    if r.shape[1] == 2:
        return np.asarray(np.sum(r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]))
    return np.sum(np.cross(r, f), axis=0)


# --------------------------------------------------------------------------- shapes


def polyline_surface(points: np.ndarray, closed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """2D segments along a polyline; the solid lies on the left of the walking direction.

    Args:
        points: (k, 2) vertices, m. closed: join the last vertex to the first.

    Returns:
        x (k, 2), segments (k - 1, 2) (or (k, 2) when closed).
    """
    x = np.ascontiguousarray(points, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 2 or x.shape[0] < 2:
        raise ValueError(f"points must have shape (k >= 2, 2), got {x.shape}")
    k = x.shape[0]
    a = np.arange(k if closed else k - 1)
    seg = np.stack([a, (a + 1) % k], axis=1)
    return x, seg


def line_surface(
    start: Sequence[float], end: Sequence[float], n_segments: int
) -> tuple[np.ndarray, np.ndarray]:
    """A straight 2D line of equal segments from start to end; the solid lies on its left.

    For the top face of a plate under fluid (solid below, normal +y) walk from right to left:
    ``line_surface((L, y), (0, y), n)``.
    """
    n = int(n_segments)
    if n < 1:
        raise ValueError(f"n_segments = {n_segments!r} must be >= 1")
    s = np.linspace(0.0, 1.0, n + 1)[:, None]
    pts = (1 - s) * np.asarray(start, dtype=np.float64) + s * np.asarray(end, dtype=np.float64)
    return polyline_surface(pts)


def rectangle_outline(
    lower: Sequence[float], upper: Sequence[float], nx: int, ny: int
) -> tuple[np.ndarray, np.ndarray]:
    """Closed outline of a 2D rectangle, counter-clockwise (outward normals), nx by ny segments.

    Returns:
        x (2 (nx + ny), 2), segments (2 (nx + ny), 2).
    """
    (x0, y0), (x1, y1) = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if not (x1 > x0 and y1 > y0) or nx < 1 or ny < 1:
        raise ValueError("rectangle_outline needs upper > lower and nx, ny >= 1")
    sx = np.linspace(x0, x1, nx + 1)
    sy = np.linspace(y0, y1, ny + 1)
    pts = np.concatenate(
        [
            np.stack([sx[:-1], np.full(nx, y0)], 1),  # bottom, left -> right
            np.stack([np.full(ny, x1), sy[:-1]], 1),  # right, bottom -> top
            np.stack([sx[::-1][:-1], np.full(nx, y1)], 1),  # top, right -> left
            np.stack([np.full(ny, x0), sy[::-1][:-1]], 1),  # left, top -> bottom
        ]
    )
    return polyline_surface(pts, closed=True)


def rectangle_patch(
    origin: Sequence[float],
    edge_u: Sequence[float],
    edge_v: Sequence[float],
    nu: int,
    nv: int,
) -> tuple[np.ndarray, np.ndarray]:
    """A flat 3D rectangle (parallelogram) of nu x nv quads, normal along edge_u x edge_v.

    Args:
        origin: (3,) corner, m. edge_u, edge_v: (3,) edge vectors, m. nu, nv: quads per edge.

    Returns:
        x ((nu + 1) (nv + 1), 3), segments (nu nv, 4).
    """
    o, eu, ev = (np.asarray(a, dtype=np.float64) for a in (origin, edge_u, edge_v))
    if np.linalg.norm(np.cross(eu, ev)) == 0 or nu < 1 or nv < 1:
        raise ValueError("rectangle_patch needs non-parallel edges and nu, nv >= 1")
    s = np.linspace(0, 1, nu + 1)
    t = np.linspace(0, 1, nv + 1)
    S, T = np.meshgrid(s, t, indexing="ij")
    x = o + S.reshape(-1, 1) * eu + T.reshape(-1, 1) * ev
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    seg = np.stack(
        [idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()],
        axis=1,
    )
    return x, seg


def box_surface(
    lower: Sequence[float], upper: Sequence[float], n: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """The six faces of a 3D box as quads with outward normals, nodes shared between faces.

    Args:
        lower, upper: (3,) corners, m. n: (3,) quads along x, y, z.

    Returns:
        x (k, 3) surface nodes, segments (m, 4) with m = 2 (nx ny + ny nz + nx nz).
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    nn = [int(v) for v in n]
    if lo.shape != (3,) or hi.shape != (3,) or len(nn) != 3 or np.any(hi <= lo) or min(nn) < 1:
        raise ValueError("box_surface needs 3D corners with upper > lower and n >= 1")
    axes = [np.linspace(lo[d], hi[d], nn[d] + 1) for d in range(3)]
    shape = tuple(k + 1 for k in nn)
    gid = np.arange(np.prod(shape)).reshape(shape)
    segs = []
    centre = 0.5 * (lo + hi)
    for d in range(3):
        a, b = [e for e in range(3) if e != d]
        for side in (0, nn[d]):
            sl = [slice(None)] * 3
            sl[d] = side
            face = gid[tuple(sl)]  # indexed [i_a, i_b]
            q = np.stack(
                [face[:-1, :-1], face[1:, :-1], face[1:, 1:], face[:-1, 1:]], axis=-1
            ).reshape(-1, 4)
            segs.append(q)
    seg = np.concatenate(segs)
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    used, inv = np.unique(seg, return_inverse=True)
    seg = inv.reshape(seg.shape)
    x = X[used]
    nrm = np.cross(x[seg[:, 1]] - x[seg[:, 0]], x[seg[:, 3]] - x[seg[:, 0]])
    inward = np.einsum("ij,ij->i", nrm, x[seg].mean(axis=1) - centre) < 0
    seg[inward] = seg[inward][:, [0, 3, 2, 1]]
    return x, seg


def segment_mass_from_total(x: np.ndarray, segments: np.ndarray, mass: float) -> np.ndarray:
    """Share a body mass (kg, or kg/m in 2D) among the segments in proportion to their area."""
    a = segment_areas(x, segments)
    return float(mass) * a / np.sum(a)


# --------------------------------------------------------------------------- bodies


class RigidFixed:
    """A rigid body that does not move; it records the forces applied to it.

    Args:
        x: (n, dim) surface node coordinates, m.
        segments: (m, 2) in 2D or (m, 4) in 3D, oriented as in :mod:`coupling.protocols`.
        segment_mass: kg (kg/m in 2D) per segment: a scalar (same for all) or (m,).
        name: label of the surface.
        record: keep a history (time, net force) sampled at every advance.

    Attributes:
        forces: (n, dim) the nodal forces held now, N.
        history_t: list of times t^n at which the held forces acted (one per advance).
        history_force: list of (dim,) net forces, N.
        impulse: (dim,) time integral of the net force over the advances, N s.
    """

    def __init__(
        self,
        x: np.ndarray,
        segments: np.ndarray,
        segment_mass,
        name: str = "rigid",
        record: bool = True,
    ):
        x, seg = _check_surface(x, segments)
        self.dim = x.shape[1]
        sm = np.broadcast_to(np.asarray(segment_mass, dtype=np.float64), (seg.shape[0],)).copy()
        self._topology = SurfaceTopology(seg, sm, x.shape[0], name)
        self.x = x.copy()
        self.x0 = x.copy()
        self.v = np.zeros_like(x)
        self.forces = np.zeros_like(x)
        self._t = 0.0
        self.steps = 0
        self.record = bool(record)
        self.history_t: list[float] = []
        self.history_force: list[np.ndarray] = []
        self.impulse = np.zeros(self.dim)

    @property
    def time(self) -> float:
        """Current time, s."""
        return self._t

    @property
    def net_force(self) -> np.ndarray:
        """(dim,) sum of the held nodal forces, N (N/m in 2D)."""
        return self.forces.sum(axis=0)

    def net_moment(self, about: Sequence[float]) -> np.ndarray:
        """Moment of the held forces about a point, N m (z-moment scalar in 2D)."""
        return net_moment(self.x, self.forces, about)

    def history(self) -> tuple[np.ndarray, np.ndarray]:
        """(k,) times, s, and (k, dim) net forces, N, one row per advance."""
        t = np.asarray(self.history_t, dtype=np.float64)
        f = np.asarray(self.history_force, dtype=np.float64).reshape(-1, self.dim)
        return t, f

    def surface(self) -> SurfaceTopology:
        return self._topology

    def summary(self) -> dict:
        """JSON-friendly facts: kind, time, steps, net force (N), impulse (N s)."""
        return {
            "kind": type(self).__name__,
            "dim": self.dim,
            "surface_nodes": int(self.x.shape[0]),
            "surface_segments": int(self._topology.segments.shape[0]),
            "time_s": self._t,
            "steps": self.steps,
            "net_force_N": self.net_force.tolist(),
            "impulse_N_s": self.impulse.tolist(),
            "displacement_m": (self.x[0] - self.x0[0]).tolist(),
            "per_unit_depth": self.dim == 2,
        }

    def surface_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the node coordinates (n, dim), m, and velocities (n, dim), m/s."""
        return self.x.copy(), self.v.copy()

    def apply_surface_forces(self, forces: np.ndarray) -> None:
        """Hold nodal forces (n, dim), N, until the next call."""
        f = np.asarray(forces, dtype=np.float64)
        if f.shape != self.x.shape:
            raise ValueError(f"forces must have shape {self.x.shape}, got {f.shape}")
        if not np.all(np.isfinite(f)):
            raise ValueError("forces contain NaN or inf")
        self.forces = f.copy()

    def _record(self, dt: float) -> None:
        nf = self.net_force
        self.impulse = self.impulse + dt * nf
        if self.record:
            self.history_t.append(self._t)
            self.history_force.append(nf)

    def advance(self, dt: float) -> None:
        """Advance the clock by dt seconds (the body stays put); records the held force."""
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt = {dt!r} must be a finite positive time step (s)")
        self._record(dt)
        self._t += dt
        self.steps += 1

    def stable_dt(self) -> float:
        """inf: a rigid body never limits the step."""
        return math.inf

    def checkpoint_state(self) -> dict[str, np.ndarray | float | int]:
        """The body's state for a restart (:class:`coupling.protocols.Checkpointable`).

        Keys: ``x`` (n, dim) node coordinates m, ``v`` (n, dim) m/s, ``forces`` (n, dim)
        the held forces N, ``time`` s, ``steps``, ``impulse`` (dim,) N s, and the history
        ``history_t`` (k,) s and ``history_force`` (k, dim) N.
        """
        t, f = self.history()
        return {
            "x": self.x.copy(),
            "v": self.v.copy(),
            "forces": self.forces.copy(),
            "time": float(self._t),
            "steps": int(self.steps),
            "impulse": np.array(self.impulse, dtype=np.float64),
            "history_t": t,
            "history_force": f,
        }

    def restore_state(self, d: dict) -> None:
        """Take back a :meth:`checkpoint_state`; ValueError if it lacks an entry or its
        node arrays do not have this body's shape (n, dim)."""
        missing = [k for k in ("x", "v", "forces", "time", "steps", "impulse") if k not in d]
        if missing:
            raise ValueError(f"the rigid body's checkpoint state lacks {', '.join(missing)}")
        for k in ("x", "v", "forces"):
            if np.shape(d[k]) != self.x.shape:
                raise ValueError(
                    f"the rigid body's checkpoint has {k} of shape {np.shape(d[k])}, this body "
                    f"{self.x.shape} (another surface: the scene was built differently)"
                )
        self.x = np.array(d["x"], dtype=np.float64)
        self.v = np.array(d["v"], dtype=np.float64)
        self.forces = np.array(d["forces"], dtype=np.float64)
        self._t = float(d["time"])
        self.steps = int(d["steps"])
        self.impulse = np.array(d["impulse"], dtype=np.float64).reshape(self.dim)
        t = np.asarray(d.get("history_t", np.zeros(0)), dtype=np.float64)
        f = np.asarray(d.get("history_force", np.zeros((0, self.dim))), dtype=np.float64)
        self.history_t = [float(x) for x in t]
        self.history_force = [row.copy() for row in f.reshape(-1, self.dim)]


class RigidPrescribed(RigidFixed):
    """A rigid body translating with a prescribed velocity v(t) -> (dim,) m/s.

    Positions: ``x^(n+1) = x^n + dt v(t^n + dt/2)``; reported velocity: the last half-step
    velocity (``v(0)`` before the first advance). Forces are recorded as in RigidFixed.

    Args:
        x, segments, segment_mass, name, record: as :class:`RigidFixed`.
        velocity: v(t), s -> (dim,) m/s.
    """

    def __init__(
        self,
        x: np.ndarray,
        segments: np.ndarray,
        segment_mass,
        velocity: Callable[[float], Sequence[float]],
        name: str = "rigid",
        record: bool = True,
    ):
        super().__init__(x, segments, segment_mass, name=name, record=record)
        if not callable(velocity):
            raise ValueError("velocity must be a callable v(t) -> (dim,) m/s")
        self.velocity = velocity
        v0 = self._vel(0.0)
        self.v[:] = v0

    def _vel(self, t: float) -> np.ndarray:
        v = np.asarray(self.velocity(t), dtype=np.float64)
        if v.shape != (self.dim,) or not np.all(np.isfinite(v)):
            raise ValueError(f"velocity({t!r}) returned {v!r}; expected a finite ({self.dim},)")
        return v

    @property
    def displacement(self) -> np.ndarray:
        """(dim,) translation since t = 0, m."""
        return self.x[0] - self.x0[0]

    def advance(self, dt: float) -> None:
        """Move the nodes by dt v(t + dt/2) and record the held force."""
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt = {dt!r} must be a finite positive time step (s)")
        self._record(dt)
        vh = self._vel(self._t + 0.5 * dt)
        self.x += dt * vh
        self.v[:] = vh
        self._t += dt
        self.steps += 1
