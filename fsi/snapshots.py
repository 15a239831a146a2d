"""Snapshot PNGs of the particles and the structure that a person can look at without ParaView.

Everything here takes bare numpy arrays (positions, values, kinds, surface nodes and segments)
and knows nothing about the solvers. Figures use matplotlib's object API with the Agg canvas
(no pyplot, no display, no global backend change).

* 2D: one panel, a scatter of the particles coloured by a value (speed, pressure, ...), the
  structure's segments drawn as lines.
* 3D: ``view="slice"``: the particles in a thin slab around a plane ``x[axis] = at``, projected
  on it, with the structure's outline cut by that plane; ``view="top"``: every particle
  projected on the horizontal plane (x, y), the highest drawn on top, the structure's quads
  projected as filled polygons; ``view="auto"``: both panels, the side slice above the top view.

Boundary particles (``kind != 0``) are drawn small in light grey, fluid particles coloured by
the value, NaN values in mid grey. Markers are sized from the particle spacing and the panel's
scale so that the water looks continuous. Scatters are rasterized; a frame of 1e6 particles
takes under 5 s and about 0.3 MB (see :func:`write_snapshot`).
"""

from __future__ import annotations

import math
import os
import pathlib
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from .params import ParameterError

PathLike = str | os.PathLike

__all__ = [
    "median_spacing",
    "slice_mask",
    "slice_surface",
    "snapshot_times",
    "write_snapshot",
]

_AXIS_NAMES = ("x", "y", "z")
_NAN_COLOR = "0.6"
_BOUNDARY_COLOR = "0.82"
_STRUCTURE_COLOR = "0.2"
_DPI = 130
_FIG_WIDTH_IN = 9.0
#: marker diameter / particle spacing: > sqrt(2) so that a square lattice looks continuous.
_MARKER_FACTOR = 1.5


# --------------------------------------------------------------------------------------------
# times
# --------------------------------------------------------------------------------------------


def snapshot_times(t_end: float, spec: str | float | Sequence[float] | None = "") -> list[float]:
    """The times at which to write snapshot PNGs.

    Args:
        t_end: end time of the run, s (> 0).
        spec: comma-separated times in s, e.g. ``"0.2,0.4,1.1"``, each within [0, t_end];
            or a number or a sequence of numbers; ``""``, ``None`` or ``"default"``: 4
            evenly spaced times over (0, t_end], i.e. t_end/4, t_end/2, 3 t_end/4, t_end;
            ``"none"``: no snapshots.

    Returns:
        The times, s, sorted ascending, duplicates removed.

    Raises:
        ParameterError (a ValueError): naming the parameter ``snapshot_times`` (or ``t_end``),
            the bad value and the allowed form and range.
    """
    try:
        te = float(t_end)
    except (TypeError, ValueError):
        te = math.nan
    if not (math.isfinite(te) and te > 0.0):
        raise ParameterError(f"t_end = {t_end!r}: snapshot times need a finite t_end > 0 s")
    form = (
        f"comma-separated times in s within [0, {te:g}] (t_end), e.g. '0.2,0.4,1.1'; "
        "'' for 4 evenly spaced times; 'none' for no snapshots"
    )
    if spec is None:
        items: list[Any] = []
    elif isinstance(spec, str):
        s = spec.strip()
        if s.lower() in ("", "default", "auto"):
            items = []
        elif s.lower() in ("none", "off"):
            return []
        else:
            items = [p.strip() for p in re.split(r"[,;\s]+", s.strip("[]() ")) if p.strip()]
            if not items:
                raise ParameterError(f"snapshot_times = {spec!r} is not valid: expected {form}")
    elif isinstance(spec, int | float | np.integer | np.floating):
        items = [spec]
    else:
        try:
            items = list(spec)
        except TypeError:
            raise ParameterError(
                f"snapshot_times = {spec!r} is not valid: expected {form}"
            ) from None
    if not items:
        return [te * k / 4.0 for k in range(1, 5)]
    out = []
    for it in items:
        try:
            v = float(it)
        except (TypeError, ValueError):
            raise ParameterError(
                f"snapshot_times: {it!r} (in {spec!r}) is not a number: expected {form}"
            ) from None
        if not math.isfinite(v) or v < 0.0 or v > te * (1.0 + 1e-12):
            raise ParameterError(
                f"snapshot_times: {it!r} (in {spec!r}) is outside [0, {te:g}] s: expected {form}"
            )
        out.append(min(v, te))
    return sorted(set(out))


# --------------------------------------------------------------------------------------------
# geometry helpers
# --------------------------------------------------------------------------------------------


def slice_mask(x: np.ndarray, axis: int, at: float, width: float) -> np.ndarray:
    """The particles in the slab of thickness ``width`` centred on the plane ``x[axis] = at``.

    Args:
        x: (N, dim) positions, m.
        axis: the plane's normal axis (0, 1 or 2 for x, y, z).
        at: the plane's position along that axis, m.
        width: the slab's full thickness, m (> 0): a particle is in if
            ``|x[:, axis] - at| <= width / 2``.

    Returns:
        (N,) bool array.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or not 0 <= int(axis) < x.shape[1]:
        raise ValueError(f"slice_mask: axis {axis!r} is not an axis of positions {x.shape}")
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"slice_mask: width {width!r} must be a finite number > 0 m")
    # a small tolerance so that lattice particles exactly at +-width/2 count in, whatever rounding
    tol = 1e-12 * max(1.0, abs(float(at)), float(width))
    return np.abs(x[:, int(axis)] - float(at)) <= 0.5 * float(width) + tol


def median_spacing(x: np.ndarray, sample: int = 2000, seed: int = 0) -> float:
    """Median distance from a particle to its nearest neighbour (numpy only, no scipy).

    A random sample of up to ``sample`` particles is searched against all of them on a cell
    grid, so the cost is O(N) in memory and time.

    Args:
        x: (N, dim) positions, m.
        sample: number of particles whose nearest neighbour is searched.
        seed: seed of the sample's random choice (the result is deterministic).

    Returns:
        The median nearest-neighbour distance, m; NaN for fewer than 2 distinct finite points.
    """
    x = np.asarray(x, dtype=float)
    x = x[np.all(np.isfinite(x), axis=1)] if x.ndim == 2 else np.zeros((0, 1))
    n, dim = x.shape
    if n < 2:
        return math.nan
    lo, hi = x.min(axis=0), x.max(axis=0)
    ext = hi - lo
    pos = ext[ext > 0]
    if pos.size == 0:
        return math.nan
    # a first cell size from the bounding box, shrunk while cells hold too many points
    cell = float(np.prod(pos)) ** (1.0 / pos.size) / n ** (1.0 / pos.size)
    cell = max(cell, float(pos.max()) * 1e-9)
    rng = np.random.default_rng(seed)
    idx = rng.choice(n, size=min(n, int(sample)), replace=False) if n > sample else np.arange(n)
    offsets = np.stack(np.meshgrid(*[np.arange(-1, 2)] * dim, indexing="ij"), axis=-1).reshape(
        -1, dim
    )
    for _ in range(40):
        ijk = np.floor((x - lo) / cell).astype(np.int64)
        dims = ijk.max(axis=0) + 3
        if float(np.prod(dims.astype(float))) > 2.0**62:
            cell *= 2.0
            continue
        strides = np.cumprod(np.concatenate([[1], dims[:-1]]))
        key = (ijk + 1) @ strides
        order = np.argsort(key, kind="stable")
        skey = key[order]
        qk = (ijk[idx] + 1) @ strides
        nk = qk[:, None] + offsets @ strides  # (s, 3^dim)
        start = np.searchsorted(skey, nk, side="left")
        stop = np.searchsorted(skey, nk, side="right")
        cnt = (stop - start).sum(axis=1)
        if np.median(cnt) > 400 and cell > float(pos.max()) * 1e-6:
            cell *= 0.5
            continue
        total = int(cnt.sum())
        if total > 5_000_000:
            cell *= 0.5
            continue
        # gather every candidate of every query
        lens = (stop - start).ravel()
        q_of = np.repeat(np.repeat(np.arange(len(idx)), offsets.shape[0]), lens)
        first = np.repeat(start.ravel(), lens)
        within = np.arange(total) - np.repeat(np.cumsum(lens) - lens, lens)
        cand = order[first + within]
        d2 = np.sum((x[cand] - x[idx[q_of]]) ** 2, axis=1)
        d2[(cand == idx[q_of]) | (d2 == 0.0)] = np.inf
        best = np.full(len(idx), np.inf)
        np.minimum.at(best, q_of, d2)
        best = np.sqrt(best)
        # a nearest neighbour beyond one cell may not be the nearest: only trust <= cell
        ok = best <= cell
        if ok.mean() >= 0.5:
            return float(np.median(best))
        cell *= 2.0
    return math.nan


def slice_surface(
    nodes: np.ndarray,
    quads: np.ndarray,
    axis: int,
    at: float,
    node_values: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Cut a 3D quad surface by the plane ``x[axis] = at``.

    Nodes exactly on the plane count as on its positive side, so that an edge lying in the
    plane is returned once (by the quads on the negative side).

    Args:
        nodes: (n, 3) node positions, m.
        quads: (m, 4) node indices of each quad, in order around it.
        axis: the plane's normal axis (0, 1, 2).
        at: the plane's position, m.
        node_values: optional (n,) values at the nodes, interpolated to the cut points.

    Returns:
        lines (k, 2, 3) end points of the cut segments, m; owner (k,) the quad each came from;
        line_values (k,) the mean of the interpolated node values at the two ends (None
        without ``node_values``).
    """
    nodes = np.asarray(nodes, dtype=float)
    quads = np.asarray(quads, dtype=np.int64)
    p = nodes[quads]  # (m, 4, 3)
    d = p[:, :, axis] - float(at)
    side = d >= 0.0
    p1 = np.roll(p, -1, axis=1)
    d1 = np.roll(d, -1, axis=1)
    cross = side != np.roll(side, -1, axis=1)  # edge j: node j -> node j+1
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, d / (d - d1), 0.0)
    pts = p + t[:, :, None] * (p1 - p)
    q, e = np.nonzero(cross)  # sorted by quad then edge; each quad has 0, 2 or 4 crossings
    if q.size == 0:
        return (
            np.zeros((0, 2, 3)),
            np.zeros(0, dtype=np.int64),
            (None if node_values is None else np.zeros(0)),
        )
    cp = pts[q, e]
    lines = cp.reshape(-1, 2, 3)
    owner = q[0::2]
    vals = None
    if node_values is not None:
        nv = np.asarray(node_values, dtype=float)[quads]  # (m, 4)
        nv1 = np.roll(nv, -1, axis=1)
        vp = (nv + t * (nv1 - nv))[q, e]
        vals = vp.reshape(-1, 2).mean(axis=1)
    return lines, owner, vals


# --------------------------------------------------------------------------------------------
# figure
# --------------------------------------------------------------------------------------------


def _norm_limits(values: np.ndarray, vmin: float | None, vmax: float | None) -> tuple[float, float]:
    fin = values[np.isfinite(values)]
    lo = float(vmin) if vmin is not None else (float(fin.min()) if fin.size else 0.0)
    hi = float(vmax) if vmax is not None else (float(fin.max()) if fin.size else 1.0)
    if not hi > lo:
        pad = max(abs(lo) * 1e-3, 1e-12)
        lo, hi = lo - pad, hi + pad
    return lo, hi


def _padded(lo: float, hi: float, pad: float = 0.03) -> tuple[float, float]:
    span = hi - lo
    if not span > 0:  # one point, or none: a 1 m window around it
        return lo - 0.5, hi + 0.5
    return lo - pad * span, hi + pad * span


def _fmt_t(t: float | None) -> str:
    if t is None:
        return ""
    return f"t = {t:.3f} s" if abs(t) >= 1e-3 or t == 0 else f"t = {t:.3e} s"


class _Panel:
    """One panel's content: 2D points (projected), their values, which are fluid, the draw order."""

    def __init__(self, ax, xy, values, fluid, order, ha: int, va: int, label: str, empty_msg: str):
        self.ax = ax
        self.xy = xy
        self.values = values
        self.fluid = fluid
        self.order = order
        self.ha, self.va = ha, va
        self.label = label
        self.empty_msg = empty_msg


def write_snapshot(
    path: PathLike,
    x: np.ndarray,
    values: np.ndarray,
    *,
    dim: int,
    kind: np.ndarray | None = None,
    quantity: str = "speed",
    unit: str = "m/s",
    t: float | None = None,
    surface: tuple[np.ndarray, np.ndarray] | None = None,
    surface_values: np.ndarray | None = None,
    surface_label: str = "von Mises (Pa)",
    view: str = "auto",
    slice_axis: int | None = None,
    slice_at: float | None = None,
    slice_width: float | None = None,
    bounds: Any = None,
    title: str | None = None,
    vmin: float | None = None,
    vmax: float | None = None,
    spacing: float | None = None,
    cmap: str = "viridis",
    surface_cmap: str = "plasma",
) -> pathlib.Path:
    """Write a PNG of the particles coloured by a value, with the structure drawn in.

    Measured on this project's 2-core machine (``tests/test_snapshots.py`` times a 2e5 case):
    1e6 particles in 3D, ``view="auto"``: 4.7 s and 0.31 MB (uniformly random positions, the
    worst case for PNG compression; 0.88e6 on a jittered lattice: 4.9 s, 0.37 MB), ``"top"``
    4.1 s, ``"slice"`` 0.9 s; 1e6 in 2D: 3.8 s and 0.22-0.27 MB. Markers are at least 2 pixels
    across, so a dense cloud stays a smooth field instead of sub-pixel noise (that noise made a
    2 MB file). Call it on one process (MPI rank 0) with the gathered arrays.

    Args:
        path: the PNG to write (parent folders are created).
        x: (N, dim) particle positions, m.
        values: (N,) the value to colour by (e.g. speed in m/s or pressure in Pa), or
            (N, dim) vectors (their magnitude is used). NaN values are drawn in grey.
        dim: 2 or 3.
        kind: (N,) int, 0 = fluid, other = boundary; None: all fluid. Only fluid particles
            are coloured; boundary particles are drawn small, in light grey, under the fluid.
        quantity: name of the value, for the colour bar (e.g. "speed", "pressure").
        unit: its unit, for the colour bar (e.g. "m/s", "Pa").
        t: simulation time, s, shown in the title.
        surface: the structure, (nodes (n, dim) m, segments (m, 2) lines in 2D or (m, 4)
            quads in 3D); None: no structure.
        surface_values: (m,) per segment or (n,) per node (m first when m == n), e.g. von
            Mises stress in Pa, drawn with its own colour bar; None: the structure in dark grey.
        surface_label: the label of the structure's colour bar.
        view: 3D only: "slice" (the particles near the plane ``x[slice_axis] = slice_at``,
            projected on it), "top" (projection on (x, y), highest particle on top) or
            "auto" (both panels). Ignored in 2D.
        slice_axis: normal of the slice plane, 0, 1 or 2 (default 1: the vertical plane
            y = slice_at, drawn with axes x and z).
        slice_at: position of the slice plane, m (default: the middle of ``bounds`` or of the
            particles' extent along ``slice_axis``).
        slice_width: full thickness of the slab of particles shown in the slice, m (default
            1.5 times the particle spacing); see :func:`slice_mask`.
        bounds: (dim, 2) axis limits [[xmin, xmax], [ymin, ymax](, [zmin, zmax])], m;
            default: the extent of the particles and the structure, with a small margin.
        title: text before the time in the title (default: the quantity).
        vmin, vmax: colour range of the value (default: its finite range over the fluid).
        spacing: particle spacing, m, for marker sizes and the default slice width
            (default: :func:`median_spacing` of the fluid particles).
        cmap: colour map of the value.
        surface_cmap: colour map of the structure's value.

    Returns:
        The path of the PNG written.

    Raises:
        ValueError: on shapes that do not match ``dim`` or an unknown view.
    """
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    dim = int(dim)
    if dim not in (2, 3):
        raise ValueError(f"write_snapshot: dim = {dim!r}, expected 2 or 3")
    x = np.asarray(x, dtype=float).reshape(-1, dim) if np.size(x) else np.zeros((0, dim))
    n = x.shape[0]
    vals = np.asarray(values, dtype=float)
    if vals.ndim == 2 and vals.shape == (n, dim):
        vals = np.linalg.norm(vals, axis=1)
    vals = vals.reshape(-1)
    if vals.shape != (n,):
        raise ValueError(f"write_snapshot: values {np.shape(values)} do not match x {x.shape}")
    if kind is None:
        fluid = np.ones(n, dtype=bool)
    else:
        kind = np.asarray(kind).reshape(-1)
        if kind.shape != (n,):
            raise ValueError(f"write_snapshot: kind {kind.shape} does not match x {x.shape}")
        fluid = kind == 0
    if view not in ("auto", "slice", "top"):
        raise ValueError(f"write_snapshot: view = {view!r}, expected 'auto', 'slice' or 'top'")
    finite_x = np.all(np.isfinite(x), axis=1)

    # structure
    s_nodes = s_segs = s_seg_vals = s_node_vals = None
    if surface is not None:
        s_nodes = np.asarray(surface[0], dtype=float).reshape(-1, dim)
        s_segs = np.asarray(surface[1], dtype=np.int64)
        want = 2 if dim == 2 else 4
        if s_segs.ndim != 2 or s_segs.shape[1] != want:
            raise ValueError(
                f"write_snapshot: surface segments {s_segs.shape}, expected (m, {want}) in {dim}D"
            )
        if surface_values is not None:
            sv = np.asarray(surface_values, dtype=float).reshape(-1)
            if sv.shape[0] == s_segs.shape[0]:
                s_seg_vals = sv
            elif sv.shape[0] == s_nodes.shape[0]:
                s_node_vals = sv
                s_seg_vals = sv[s_segs].mean(axis=1)
            else:
                raise ValueError(
                    f"write_snapshot: surface_values {sv.shape} match neither the "
                    f"{s_segs.shape[0]} segments nor the {s_nodes.shape[0]} nodes"
                )
    has_svals = s_seg_vals is not None

    # limits
    if bounds is not None:
        lim = np.asarray(bounds, dtype=float).reshape(dim, 2)
    else:
        pts = [x[finite_x]]
        if s_nodes is not None:
            pts.append(s_nodes[np.all(np.isfinite(s_nodes), axis=1)])
        allp = np.concatenate(pts) if sum(len(p) for p in pts) else np.zeros((1, dim))
        lim = np.array([_padded(allp[:, d].min(), allp[:, d].max()) for d in range(dim)])

    if spacing is None:
        src = x[fluid & finite_x] if np.count_nonzero(fluid & finite_x) >= 2 else x[finite_x]
        spacing = median_spacing(src)
    h = float(spacing) if spacing is not None and math.isfinite(spacing) and spacing > 0 else None
    if h is None:  # a fallback from the extent
        span = float(np.max(lim[:, 1] - lim[:, 0]))
        h = span / max(n, 1) ** (1.0 / dim)

    cm = colormaps[cmap].with_extremes(bad=_NAN_COLOR)
    lo, hi = _norm_limits(vals[fluid], vmin, vmax)
    norm = Normalize(lo, hi)
    scm = colormaps[surface_cmap].with_extremes(bad=_NAN_COLOR)
    if has_svals:
        slo, shi = _norm_limits(s_seg_vals if s_node_vals is None else s_node_vals, None, None)
        snorm = Normalize(slo, shi)

    # panels: (horizontal axis, vertical axis, the points' order, label)
    panels_spec = []
    if dim == 2:
        panels_spec.append(("all", 0, 1))
    else:
        ax_n = 1 if slice_axis is None else int(slice_axis)
        if ax_n not in (0, 1, 2):
            raise ValueError(f"write_snapshot: slice_axis = {slice_axis!r}, expected 0, 1 or 2")
        if view in ("auto", "slice"):
            ha, va = [d for d in range(3) if d != ax_n]
            panels_spec.append(("slice", ha, va))
        if view in ("auto", "top"):
            panels_spec.append(("top", 0, 1))

    # figure size from the panels' aspect ratios
    ratios = []
    for _, ha, va in panels_spec:
        w = lim[ha, 1] - lim[ha, 0]
        hh = lim[va, 1] - lim[va, 0]
        ratios.append(float(np.clip(hh / w if w > 0 else 1.0, 0.08, 3.0)))
    plot_w = _FIG_WIDTH_IN - 2.2 - (1.0 if has_svals else 0.0)
    fig_h = sum(plot_w * r for r in ratios) + 0.9 + 0.5 * len(ratios)
    fig_h = float(np.clip(fig_h, 2.8, 11.0))
    fig = Figure(figsize=(_FIG_WIDTH_IN, fig_h), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(panels_spec), 1, squeeze=False, height_ratios=ratios)[:, 0]

    panels: list[_Panel] = []
    for ax, (what, ha, va) in zip(axes, panels_spec, strict=True):
        ax.set_xlim(*lim[ha])
        ax.set_ylim(*lim[va])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"{_AXIS_NAMES[ha]} (m)")
        ax.set_ylabel(f"{_AXIS_NAMES[va]} (m)")
        sel = finite_x.copy()
        empty_msg = "no particles"
        if what == "slice":
            at = (
                float(slice_at)
                if slice_at is not None
                else (
                    0.5 * float(lim[ax_n].sum())
                    if bounds is not None or not finite_x.any()
                    else 0.5 * float(x[finite_x, ax_n].min() + x[finite_x, ax_n].max())
                )
            )
            width = float(slice_width) if slice_width is not None else 1.5 * h
            if n:
                sel &= slice_mask(x, ax_n, at, width)
            empty_msg = "no particles in the slice"
            span_n = float(lim[ax_n, 1] - lim[ax_n, 0])
            at_shown = 0.0 if abs(at) <= 1e-9 * max(span_n, 1e-300) else at
            label = (
                f"slice {_AXIS_NAMES[ax_n]} = {at_shown:.4g} m "
                f"(particles within \u00b1{0.5 * width:.3g} m)"
            )
            idx = np.nonzero(sel)[0]
            # nearest the plane drawn last (on top)
            order = idx[np.argsort(-np.abs(x[idx, ax_n] - at), kind="stable")]
        elif what == "top":
            label = "top view: projection on x-y, the highest particle on top"
            idx = np.nonzero(sel)[0]
            order = idx[np.argsort(x[idx, 2], kind="stable")]
        else:
            label = ""
            order = np.nonzero(sel)[0]
        if label:
            ax.set_title(label, fontsize="medium")
        panels.append(_Panel(ax, x[:, [ha, va]], vals, fluid, order, ha, va, label, empty_msg))

        # structure (cheap: drawn before the layout is frozen)
        if s_nodes is not None and s_segs.shape[0]:
            if dim == 2:
                segs = s_nodes[s_segs]  # (m, 2, 2)
                lc = LineCollection(segs, linewidths=2.5, zorder=4, capstyle="round")
                if has_svals:
                    lc.set_array(s_seg_vals)
                    lc.set_cmap(scm)
                    lc.set_norm(snorm)
                else:
                    lc.set_color(_STRUCTURE_COLOR)
                ax.add_collection(lc)
            elif what == "slice":
                lines, owner, lv = slice_surface(s_nodes, s_segs, ax_n, at, s_node_vals)
                if len(lines):
                    lc = LineCollection(
                        lines[:, :, [ha, va]], linewidths=2.5, zorder=4, capstyle="round"
                    )
                    if has_svals:
                        lc.set_array(lv if lv is not None else s_seg_vals[owner])
                        lc.set_cmap(scm)
                        lc.set_norm(snorm)
                    else:
                        lc.set_color(_STRUCTURE_COLOR)
                    ax.add_collection(lc)
            else:  # top: filled projected quads, the highest on top
                zc = s_nodes[s_segs][:, :, 2].mean(axis=1)
                so = np.argsort(zc, kind="stable")
                polys = s_nodes[s_segs[so]][:, :, [ha, va]]
                pc = PolyCollection(polys, zorder=4)
                if has_svals:
                    pc.set_array(s_seg_vals[so])
                    pc.set_cmap(scm)
                    pc.set_norm(snorm)
                    pc.set_edgecolor("face")
                    pc.set_linewidth(0.8)
                else:
                    pc.set_facecolor("0.35")
                    pc.set_edgecolor(_STRUCTURE_COLOR)
                    pc.set_linewidth(0.6)
                ax.add_collection(pc)

    sm = ScalarMappable(norm=norm, cmap=cm)
    cb = fig.colorbar(sm, ax=list(axes), location="right", shrink=0.9, pad=0.02)
    cb.set_label(f"{quantity} ({unit})" if unit else quantity)
    if has_svals:
        cb2 = fig.colorbar(
            ScalarMappable(norm=snorm, cmap=scm),
            ax=list(axes),
            location="right",
            shrink=0.9,
            pad=0.02,
        )
        cb2.set_label(surface_label)
    head = title if title is not None else quantity
    tt = _fmt_t(t)
    fig.suptitle(f"{head}   {tt}" if tt else head)

    # freeze the layout (cheap, no particles yet), then size the markers from the panel scale
    fig.canvas.draw()
    fig.set_layout_engine("none")
    fig_w_pt = fig.get_figwidth() * 72.0
    for p in panels:
        pos = p.ax.get_position()
        xr = p.ax.get_xlim()
        pt_per_m = pos.width * fig_w_pt / (xr[1] - xr[0])
        # at least 2 pixels across, so that dense clouds do not turn into sub-pixel noise
        d_pt = float(np.clip(_MARKER_FACTOR * h * pt_per_m, 2.0 * 72.0 / _DPI, 40.0))
        o = p.order
        if o.size == 0:
            p.ax.text(
                0.5,
                0.5,
                p.empty_msg,
                transform=p.ax.transAxes,
                ha="center",
                va="center",
                color="0.35",
            )
            continue
        ob = o[~p.fluid[o]]
        of = o[p.fluid[o]]
        common = dict(marker="o", linewidths=0, edgecolors="none", rasterized=True)
        if ob.size:
            p.ax.scatter(
                p.xy[ob, 0],
                p.xy[ob, 1],
                s=(0.6 * d_pt) ** 2,
                c=_BOUNDARY_COLOR,
                zorder=1,
                **common,
            )
        if of.size:
            p.ax.scatter(
                p.xy[of, 0],
                p.xy[of, 1],
                s=d_pt**2,
                c=p.values[of],
                cmap=cm,
                norm=norm,
                plotnonfinite=True,
                zorder=2,
                **common,
            )
    out = pathlib.Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=_DPI)
    return out
