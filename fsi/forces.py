"""Post-processing of force histories: low-pass filter, arrival offset, region errors, Morison.

Free functions on numpy arrays (SI units), used by the flow-force scenes and tested on
synthetic histories.

* :func:`lowpass`: zero-phase Butterworth low-pass (second order, run forward and backward,
  so the magnitude response is that of a fourth-order filter and the phase is zero) on a
  uniform resampling of a history with variable time steps. A load cell and its mounting act
  as such a filter on the measured force; the SPH contact force carries particle-scale
  spikes that the measurement never saw.
* :func:`arrival_time` / :func:`arrival_offset`: the first time a signal rises through a
  threshold (a fraction of the measured peak), and the shift that aligns the simulated
  arrival with the measured one (the same rule for every run).
* :func:`region_rms`: RMS difference between a simulated and a measured history over time
  windows (the paper's regions I, II, III of Table 5), on the measured time axis.
* :func:`morison_force`: eq 39 of the paper for a column moving through still water.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

FILTERS = ("butterworth", "moving-average", "none")

#: Table 5's regions of the dam-break force history, s (on the experiment's time axis)
REGIONS = {
    "I": [(0.0, 1.0)],
    "II": [(1.0, 2.0)],
    "III": [(2.0, 3.0)],
    "I+II": [(0.0, 2.0)],
    "I+II+III": [(0.0, 3.0)],
}


def _check_history(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if t.shape != y.shape:
        raise ValueError(f"t and y must have the same length, got {t.size} and {y.size}")
    return t, y


def resample_uniform(t, y, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of y(t) (strictly increasing t, s) onto a uniform grid of step dt."""
    t, y = _check_history(t, y)
    if t.size < 2:
        return t.copy(), y.copy()
    n = max(2, int(math.floor((t[-1] - t[0]) / dt)) + 1)
    tu = t[0] + dt * np.arange(n)
    return tu, np.interp(tu, t, y)


def _biquad_lowpass(fc: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Second-order Butterworth low-pass by the bilinear transform (prewarped), (b, a)."""
    k = math.tan(math.pi * fc / fs)
    q = 1.0 / math.sqrt(2.0)
    norm = 1.0 / (1.0 + k / q + k * k)
    b0 = k * k * norm
    b = np.array([b0, 2.0 * b0, b0])
    a = np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm])
    return b, a


def _biquad(b, a, x: np.ndarray) -> np.ndarray:
    """Direct-form II transposed biquad, started from the steady state of x[0]."""
    y = np.empty_like(x)
    # steady state for a constant input x0: y = x0 (unit DC gain)
    x0 = x[0]
    z1 = x0 * (b[1] + b[2] - a[1] - a[2])
    z2 = x0 * (b[2] - a[2])
    # (z1, z2 chosen so that a constant x0 gives y = x0 from the first sample)
    for i in range(x.size):
        xi = x[i]
        yi = b[0] * xi + z1
        z1 = b[1] * xi - a[1] * yi + z2
        z2 = b[2] * xi - a[2] * yi
        y[i] = yi
    return y


def lowpass(t, y, cutoff_hz: float, kind: str = "butterworth") -> np.ndarray:
    """Zero-phase low-pass of y(t), returned at the original times t.

    Args:
        t: (n,) increasing times, s (steps may vary). y: (n,) signal.
        cutoff_hz: cutoff frequency, Hz (> 0); for "moving-average" the window is 1 / cutoff.
        kind: "butterworth" (second order, forward and backward: -6 dB at the cutoff),
            "moving-average" (centred boxcar of width 1 / cutoff_hz) or "none".

    Returns:
        (n,) filtered signal at t.
    """
    t, y = _check_history(t, y)
    if kind not in FILTERS:
        raise ValueError(f"force filter {kind!r} is not one of {FILTERS}")
    if kind == "none" or t.size < 4:
        return y.copy()
    if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
        raise ValueError(f"cutoff_hz = {cutoff_hz!r} is outside the allowed range (0, inf) Hz")
    dts = np.diff(t)
    dt = float(np.median(dts[dts > 0])) if np.any(dts > 0) else 1.0
    # at least 20 samples per cutoff period, and no coarser than the data
    dt = min(dt, 0.05 / cutoff_hz)
    tu, yu = resample_uniform(t, np.nan_to_num(y), dt)
    fs = 1.0 / dt
    if kind == "moving-average":
        w = max(1, int(round(fs / cutoff_hz)))
        pad = np.concatenate([np.full(w, yu[0]), yu, np.full(w, yu[-1])])
        c = np.cumsum(np.concatenate([[0.0], pad]))
        half = w // 2
        idx = np.arange(yu.size) + w
        yf = (c[idx + w - half] - c[idx - half]) / w
    else:
        if cutoff_hz >= 0.5 * fs:
            return y.copy()
        b, a = _biquad_lowpass(cutoff_hz, fs)
        yf = _biquad(b, a, yu)
        yf = _biquad(b, a, yf[::-1])[::-1]
    return np.interp(t, tu, yf)


def arrival_time(t, y, threshold: float) -> float:
    """First time y rises through ``threshold`` (linear interpolation), s; NaN if never."""
    t, y = _check_history(t, y)
    above = y >= threshold
    if not above.any():
        return math.nan
    k = int(np.argmax(above))
    if k == 0:
        return float(t[0])
    t0, t1, y0, y1 = t[k - 1], t[k], y[k - 1], y[k]
    return float(t0 + (threshold - y0) * (t1 - t0) / (y1 - y0)) if y1 != y0 else float(t1)


def arrival_offset(t_sim, f_sim, t_ref, f_ref, fraction: float = 0.1) -> dict:
    """Shift that aligns the simulated arrival with the measured one.

    Rule (the same for every run): the arrival is the first time the force rises through
    ``fraction`` of the measured peak; offset = t_arrival(measured) - t_arrival(simulated),
    to be added to the simulated times.

    Returns:
        dict with threshold_N, arrival_measured_s, arrival_simulated_s, offset_s (NaN when
        the simulated force never reaches the threshold).
    """
    thr = fraction * float(np.max(f_ref))
    ta_ref = arrival_time(t_ref, f_ref, thr)
    ta_sim = arrival_time(t_sim, f_sim, thr)
    return {
        "threshold_N": thr,
        "arrival_measured_s": ta_ref,
        "arrival_simulated_s": ta_sim,
        "offset_s": ta_ref - ta_sim,
    }


def region_rms(
    t_sim, f_sim, t_ref, f_ref, regions: dict[str, Sequence[tuple[float, float]]] = REGIONS
) -> dict[str, float]:
    """RMS of (simulated - measured) over each region, on the measured samples.

    The simulated history (already shifted to the measured time axis) is interpolated at the
    measured times; a region's measured samples outside the simulated span are left out
    (a region with none gives NaN).

    Returns:
        {region name: RMS error (units of f)}.
    """
    t_sim, f_sim = _check_history(t_sim, f_sim)
    t_ref, f_ref = _check_history(t_ref, f_ref)
    out = {}
    inside = (t_ref >= t_sim[0]) & (t_ref <= t_sim[-1])
    fs = np.interp(t_ref, t_sim, f_sim)
    for name, spans in regions.items():
        sel = np.zeros(t_ref.shape, dtype=bool)
        for a, b in spans:
            sel |= (t_ref >= a) & (t_ref < b)
        sel &= inside
        out[name] = float(np.sqrt(np.mean((fs[sel] - f_ref[sel]) ** 2))) if sel.any() else math.nan
    return out


def region_coverage(
    t_sim,
    t_ref,
    regions: dict[str, Sequence[tuple[float, float]]] = REGIONS,
    t_reached: float | None = None,
) -> dict[str, dict]:
    """How much of each region a simulated history (on the measured time axis) covers.

    A region is ``complete`` when the history reaches its last measured sample, on the
    measured axis or in the run's own time (``t_reached``, s: the simulated end before the
    alignment shift; a run to 3 s completes region III whatever the sign of the shift). What
    the alignment leaves uncovered at the start (measured samples before the shifted t = 0,
    the still water before the wave arrives) does not make a region incomplete; a history
    that ends inside a region (a short run, a run a guard stopped) does.

    Returns:
        {region name: {"covered_s": [first, last] measured time covered, s (None: none),
        "complete": bool}}.
    """
    t_sim = np.asarray(t_sim, dtype=float)
    t_ref = np.asarray(t_ref, dtype=float)
    lo, hi = float(t_sim[0]), float(t_sim[-1])
    reach = hi if t_reached is None else max(hi, float(t_reached))
    out = {}
    for name, spans in regions.items():
        sel = np.zeros(t_ref.shape, dtype=bool)
        for a, b in spans:
            sel |= (t_ref >= a) & (t_ref < b)
        inside = sel & (t_ref >= lo) & (t_ref <= hi)
        covered = [float(t_ref[inside].min()), float(t_ref[inside].max())] if inside.any() else None
        out[name] = {
            "covered_s": covered,
            "complete": bool(sel.any() and reach >= t_ref[sel].max()),
        }
    return out


def morison_force(
    u_s,
    du_s,
    eta,
    *,
    depth: float,
    width: float,
    area: float,
    c_d: float,
    c_m: float,
    rho: float = 1000.0,
) -> np.ndarray:
    """Eq 39 for a column moving with u_s(t) through still water (u = du/dt = 0), N.

    F = int_{-h}^{eta} [ 1/2 rho C_D D (0 - u_s)|0 - u_s| + rho A (C_M - 1)(0 - du_s) ] dz
      = -(h + eta) [ 1/2 rho C_D D u_s |u_s| + rho A (C_M - 1) du_s ]

    The Froude-Krylov term of eq 39 (rho A du/dt of the fluid) vanishes in still water, so
    the inertia term keeps the hydrodynamic (added) mass coefficient C_m = C_M - 1 of eq 38
    (a body accelerating in still fluid feels its added mass only).

    Args:
        u_s, du_s: (n,) column velocity, m/s, and acceleration, m/s^2, along x.
        eta: (n,) free-surface elevation at the column, m (0 for the form without eta).
        depth: still-water depth h, m. width: D, the width normal to the motion, m.
        area: A, the cross-section area of the displaced water per unit height, m^2.
        c_d, c_m: drag and inertia coefficients (C_D, C_M of Tables 8-9).
        rho: water density, kg/m^3.

    Returns:
        (n,) force of the water on the column along x, N (opposes the motion: negative while
        the column moves and accelerates along +x).
    """
    u = np.asarray(u_s, dtype=np.float64)
    a = np.asarray(du_s, dtype=np.float64)
    wet = depth + np.asarray(eta, dtype=np.float64)
    per_height = 0.5 * rho * c_d * width * u * np.abs(u) + rho * area * (c_m - 1.0) * a
    return -np.maximum(wet, 0.0) * per_height
