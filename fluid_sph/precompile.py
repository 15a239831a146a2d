"""The Numba kernels of one :class:`~fluid_sph.solver.FluidSolver` step, as signatures that
can be compiled before the first step (in another process, to fill Numba's cache).

Every ``cache=True`` kernel compiles on its first call with the argument types of that
call: on a fresh clone the first step of a 3D scene spends 20-30 s in Numba, one kernel
after the other. :func:`step_kernels` lists the kernels with the argument types the solver
passes them (numpy arrays of the solver's dtypes and layouts, Python floats and ints), so
that a caller can compile part of them in a second process while the first compiles the
rest (``fsi.precompile``). Compiling by signature runs nothing, so no valid particle data
is needed.

The types must be those of the real calls, or the real call compiles again (a lost gain,
not a wrong result): ``tests/test_precompile.py`` runs the solver's steps and checks that
every signature listed here is one the calls used.
"""

from __future__ import annotations

import numba
import numpy as np

from . import drywalls, eos, integrator, neighbours, rates
from .kernels import kernel_id

#: the kernels a scene's build calls, before its first step: the particle set-up's EOS
#: inversion for the initial densities (``fluid_sph.setup``) and the solver's construction
#: (the reference sound speed, the first pressures: ``FluidSolver.__init__``)
SETUP = (
    "fluid_sph.eos._invert",
    "fluid_sph.eos._pressure_and_sound_speed_gruneisen",
    "fluid_sph.eos._pressure_and_sound_speed_other",
    "fluid_sph.eos.sound_speed_one",
)


#: the kernels whose machine code, loaded from Numba's cache, differs in the last bits of
#: its results from the code compiled in the process that runs it: the pair loops, whose
#: pair terms are compiled with fastmath flags (a 3D dam break after 150 steps: positions
#: and densities not bit for bit the same; without the flags they are). A helper compiles
#: them, so that a first run loads the same code as every later run and its results are
#: theirs (``tests/test_precompile.py``)
FROM_CACHE = tuple(
    f"fluid_sph.rates.{f.__name__}" for f in (*rates.RATES_PAIRS, *rates.RATES_GATHER)
)


def _types(*args) -> tuple:
    return tuple(numba.typeof(a) for a in args)


def _entry(name: str, dispatcher, argtypes: tuple, cost_s: float) -> tuple:
    """One kernel and the argument types of one of its calls, as the tuple
    ``(name, dispatcher, argtypes, cost_s)``: ``module.function``, the Numba dispatcher, the
    key of its overloads (a tuple of Numba types), and a rough compile time in s (2-core AMD
    EPYC, ``benchmarks/bench_cold.py``) by which a caller splits the kernels over
    processes (only the balance depends on it)."""
    return (name, dispatcher, argtypes, cost_s)


def step_kernels(dim: int, kernel: str = "cubic", eos_law: str = "gruneisen") -> list[tuple]:
    """The kernels of a fluid step (search, EOS, rates, leap-frog) in ``dim`` = 2 or 3, with
    the pair loop of the smoothing kernel ``kernel`` ("cubic", "quartic", "wendland") and
    the EOS loop of ``eos_law`` (one of ``eos.EOS_NAMES``).

    Returns:
        A list of ``(name, dispatcher, argtypes, cost_s)`` (see :func:`_entry`), with the argument types of ``FluidSolver``'s calls
        (``compute_rates``, ``_sort``, ``update_eos``, ``advance``) and of the particle
        set-up (``eos.invert``).
    """
    if dim not in (2, 3):
        raise ValueError(f"dim = {dim!r} is not one of (2, 3)")
    k = kernel_id(kernel)
    law = eos.eos_kernel(eos_law)  # a clear error for an unknown law
    n = 4
    x = np.zeros((n, dim))  # positions, velocities, accelerations: (N, dim) float64, C order
    f = np.zeros(n)  # per-particle float64 fields: m, rho, e, p, c, drho, de
    f_ro = np.zeros(n)
    f_ro.flags.writeable = False  # eos.invert's energy: a broadcast view, read-only
    kind = np.zeros(n, dtype=np.int8)
    idx = np.zeros(n, dtype=np.int64)  # keys, the counting sort's order, image sources
    par = eos.EOSParams().array()  # the EOS parameter array
    v3 = np.zeros(3)  # grid origin, gravity vector
    counts = np.ones(3, dtype=np.int64)
    pack_src = (x, x, f, f, f, f, kind)  # the particles, and the halo (a second source)
    buf = rates.PackBuffers()
    X, Y, Z, FL, R, A, active = buf.views(n)
    pc = rates._pair_constants(dim, 0.01, 1.0, 1e-3, 0.02, 0.1, v3, 1000.0, 20.0)
    wall_v = np.zeros(dim)
    lo = np.zeros(dim)  # the solver's domain box
    ks = [
        # EOS: the particle set-up's inversion, then every step (eqs 14-15)
        _entry("fluid_sph.eos._invert", eos._invert, _types(f, f_ro, par, f), 1.0),
        _entry(f"fluid_sph.eos.{law.__name__}", law, _types(f, f, par, f, f), 1.1),
        _entry("fluid_sph.eos.sound_speed_one", eos.sound_speed_one, _types(1.0, 1.0, par), 0.2),
        # neighbour search (make_grid, cell_index, counting_sort, take)
        _entry("fluid_sph.neighbours.bounds", neighbours.bounds, _types(x), 0.8),
        _entry(
            "fluid_sph.neighbours.cell_index",
            neighbours.cell_index,
            _types(x, v3, 1.0, counts, idx),
            0.8,
        ),  # fmt: skip
        # the serial counting sort (a tank's cells outnumber half its particles; the
        # chunked one, for a block of fluid of 20,000 particles or more, compiles at its
        # first call)
        _entry(
            "fluid_sph.neighbours.counting_sort_serial",
            neighbours.counting_sort_serial,
            _types(idx, 1),
            0.4,
        ),  # fmt: skip
        # take: the image sources (int64), and the state's permutation (every field)
        _entry("fluid_sph.neighbours._take1", neighbours._take1, _types(idx, idx, idx), 0.5),
        _entry("fluid_sph.neighbours._take2", neighbours._take2, _types(x, idx, x), 0.5),
        # the dry walls: their search (the first evaluation), the entries that enter
        _entry(
            "fluid_sph.drywalls._mark_dry",
            drywalls._mark_dry,
            _types(x, kind, x, idx, v3, 1.0, counts, 1.0, 1, 1.0, 1.0, np.zeros(n, dtype=np.bool_)),
            0.5,
        ),  # fmt: skip
        _entry(
            "fluid_sph.drywalls.select_keys",
            drywalls.select_keys,
            _types(idx, np.zeros(n, dtype=np.uint8), 1, idx, idx),
            0.2,
        ),  # fmt: skip
        _entry(
            "fluid_sph.integrator.predict_velocity",
            integrator.predict_velocity,
            _types(x, x, kind, 1.0, x),
            0.7,
        ),  # fmt: skip
        # rates: pack into cell order, the pair sums, the rates written back
        _entry(
            "fluid_sph.rates._pack",
            rates._pack,
            _types(*pack_src, *pack_src, idx, idx, 1, X, Y, Z, FL, R, A, active),
            1.0,
        ),  # fmt: skip
        _entry(
            "fluid_sph.rates._finish",
            rates._finish,
            _types(A, FL, active, idx, R, 1.0, 1.0, 1.0, x, f, f),
            1.4,
        ),  # fmt: skip
        _entry(
            "fluid_sph.integrator.leapfrog",
            integrator.leapfrog,
            _types(x, x, f, f, f, x, f, f, kind, 1.0, 1.0, wall_v, v3, 1.0, 1.0, lo, lo),
            2.2,
        ),  # fmt: skip
    ]
    grid = (X, Y, Z, FL, R, A, active, dim, idx, v3, 1.0, counts, 1, 1.0, pc)
    if dim == 3:
        loop = rates.RATES_PAIRS[k]
        ks.append(_entry(f"fluid_sph.rates._rates_pairs_{k}", loop, _types(*grid, 1), 7.0))
    else:
        loop = rates.RATES_GATHER[k]
        ks.append(_entry(f"fluid_sph.rates._rates_gather_{k}", loop, _types(*grid), 3.5))
    return ks
