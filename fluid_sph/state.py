"""Particle state: struct-of-arrays numpy arrays, float64, C-contiguous."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

FLUID = 0
WALL = 1  #: fixed dynamic boundary particle
MOVING_WALL = 2  #: dynamic boundary particle moving with a prescribed velocity


def room(a: np.ndarray) -> np.ndarray | None:
    """The buffer whose first rows ``a`` is (owning its memory, C-contiguous, the same row
    shape and dtype), or None. A state's fields are only ever arrays of their own (made by
    ``create``, ``permute``, a restore's copies, ``fluid_sph.distributed``'s row buffers),
    so the rows past ``a``'s are free room."""
    b = a.base
    if (
        isinstance(b, np.ndarray)
        and b.base is None
        and b.flags.c_contiguous
        and b.shape[1:] == a.shape[1:]
        and b.dtype == a.dtype
        and b.ctypes.data == a.ctypes.data
    ):
        return b
    return None


@dataclass
class ParticleState:
    """Local particles of one domain.

    Attributes:
        x: (N, dim) positions, m. v: (N, dim) velocities at the half step v^{k-1/2}, m/s.
        m: (N,) mass, kg (constant). rho: (N,) density, kg/m^3. e: (N,) specific internal
        energy, J/kg. p: (N,) pressure, Pa. c: (N,) sound speed, m/s.
        kind: (N,) int8: 0 fluid, 1 fixed wall, 2 moving wall. pid: (N,) int64 particle id.
        acc: (N, dim) acceleration of the last rates evaluation, m/s^2.
        drho: (N,) kg/m^3/s, de: (N,) J/kg/s, rates of the last evaluation.
    """

    x: np.ndarray
    v: np.ndarray
    m: np.ndarray
    rho: np.ndarray
    e: np.ndarray
    p: np.ndarray
    c: np.ndarray
    kind: np.ndarray
    pid: np.ndarray
    acc: np.ndarray
    drho: np.ndarray
    de: np.ndarray

    @classmethod
    def create(cls, x, m, rho, e, kind, v=None) -> ParticleState:
        x = np.ascontiguousarray(x, dtype=np.float64)
        n, dim = x.shape
        v = np.zeros_like(x) if v is None else np.ascontiguousarray(v, dtype=np.float64)
        return cls(
            x=x,
            v=v,
            m=np.ascontiguousarray(np.broadcast_to(m, (n,)), dtype=np.float64).copy(),
            rho=np.ascontiguousarray(np.broadcast_to(rho, (n,)), dtype=np.float64).copy(),
            e=np.ascontiguousarray(np.broadcast_to(e, (n,)), dtype=np.float64).copy(),
            p=np.zeros(n),
            c=np.zeros(n),
            kind=np.ascontiguousarray(np.broadcast_to(kind, (n,)), dtype=np.int8).copy(),
            pid=np.arange(n, dtype=np.int64),
            acc=np.zeros((n, dim)),
            drho=np.zeros(n),
            de=np.zeros(n),
        )

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def dim(self) -> int:
        return self.x.shape[1]

    @property
    def fluid(self) -> np.ndarray:
        return self.kind == FLUID

    def permute(self, order: np.ndarray) -> None:
        """Reorder every array with index array ``order`` (by reassignment: new arrays).

        A field that is the first rows of a larger buffer (the room that
        ``fluid_sph.distributed`` keeps for arriving particles) gets a new buffer of the same
        rows, so that the room survives the reordering.
        """
        from .neighbours import take  # a parallel gather (numpy's fancy indexing is serial)

        for f in fields(self):
            a = np.ascontiguousarray(getattr(self, f.name))
            b = room(a)
            rows = a.shape[0] if b is None else max(a.shape[0], b.shape[0])
            buf = np.empty((rows,) + a.shape[1:], dtype=a.dtype)
            setattr(self, f.name, take(a, order, buf[: order.shape[0]]))
