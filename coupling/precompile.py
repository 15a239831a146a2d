"""The Numba kernels of one :meth:`PenaltyContact.compute <coupling.contact.PenaltyContact.compute>`
call, as signatures that can be compiled before the first step (in another process, to
fill Numba's cache; ``fsi.precompile`` splits them with the fluid's).

The types must be those of the real calls, or the real call compiles again (a lost gain,
not a wrong result): ``tests/test_precompile.py`` runs a coupled scene and checks that
every signature listed here is one the calls used.
"""

from __future__ import annotations

import numba
import numpy as np

from . import contact_kernels as ck


def _types(*args) -> tuple:
    return tuple(numba.typeof(a) for a in args)


def contact_kernels(dim: int) -> list[tuple]:
    """The contact's kernels (segment boxes, bucket grid, projection, penalty forces) for
    line segments (``dim`` = 2) or quads (3).

    Returns:
        A list of ``(name, dispatcher, argtypes, cost_s)``: ``module.function``, the Numba
        dispatcher, the key of its overloads (a tuple of Numba types) and a rough compile
        time in s (2-core AMD EPYC, ``benchmarks/bench_cold.py``; only the balance of a
        split over processes depends on it).
    """
    if dim not in (2, 3):
        raise ValueError(f"dim = {dim!r} is not one of (2, 3)")
    n = 4
    xp = np.zeros((n, dim))  # particle and node positions (_as_points: float64, C order)
    active = np.zeros(n, dtype=np.bool_)
    seg = np.zeros((1, 2 if dim == 2 else 4), dtype=np.int64)  # SurfaceTopology.segments
    f = np.zeros(n)  # masses, gaps, distances
    lo = np.zeros((1, dim))  # segment boxes
    v3 = np.zeros(3)  # bucket grid origin
    ncell = np.ones(3, dtype=np.int64)
    i8 = np.zeros(n, dtype=np.int64)  # bucket starts and items, nearest segment
    kind = np.zeros(n, dtype=np.int8)
    xi = np.zeros((n, 2))
    name = "coupling.contact_kernels."
    return [
        (name + "segment_boxes", ck.segment_boxes, _types(xp, seg, 1.0), 0.4),
        (name + "build_bucket_grid", ck.build_bucket_grid, _types(lo, lo, v3, 1.0, ncell), 1.0),
        (
            name + "nearest_segments",
            ck.nearest_segments,
            _types(
                xp,
                active,
                xp,
                seg,
                lo,
                lo,
                v3,
                1.0,
                ncell,
                i8,
                i8,
                True,
                1.0,
                1.0,
                1.0,
                3,
                1.0,
                25,
                i8,
                kind,
                xi,
                f,
                f,
                xp,
            ),
            5.0 if dim == 3 else 4.0,
        ),  # fmt: skip
        (
            name + "assemble_contacts",
            ck.assemble_contacts,
            _types(f, f[:1], seg, 4, i8, kind, xi, f, xp, 1.0, 1.0, 1.0),
            1.3,
        ),  # fmt: skip
    ]
