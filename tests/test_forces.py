"""fsi.forces on synthetic histories: filter, arrival offset, region errors, Morison (eq 39)."""

import math

import numpy as np
import pytest

from fsi import forces


def _t(n=6001, t_end=3.0):
    # uneven steps, as a run with a varying dt writes them
    s = np.linspace(0.0, 1.0, n)
    return t_end * (s + 0.02 * np.sin(2 * np.pi * s) / (2 * np.pi))


def test_butterworth_passes_low_and_stops_high_frequencies():
    """Second order run forward and backward: |H| = 1 / (1 + (f/fc)^4) (bilinear, prewarped).

    At f = fc/10 the gain is 1 - 1e-4; at 10 fc it is 1e-4 (plus the prewarping, which only
    lowers it further); the tolerances are those values with a margin for the linear
    resampling of the uneven history.
    """
    t = _t()
    fc = 20.0
    low = np.sin(2 * np.pi * 2.0 * t)
    high = np.sin(2 * np.pi * 200.0 * t)
    yl = forces.lowpass(t, low, fc)
    yh = forces.lowpass(t, high, fc)
    core = (t > 0.5) & (t < 2.5)  # away from the ends
    assert np.max(np.abs(yl - low)[core]) < 5e-3
    assert np.max(np.abs(yh[core])) < 5e-3
    # at the cutoff the forward-backward pair halves the amplitude (-6 dB)
    yc = forces.lowpass(t, np.sin(2 * np.pi * fc * t), fc)
    assert np.max(np.abs(yc[core])) == pytest.approx(0.5, abs=0.03)
    # a constant passes unchanged (unit DC gain, steady-state start)
    assert np.allclose(forces.lowpass(t, np.full_like(t, 7.0), fc), 7.0, atol=1e-9)


def test_moving_average_and_none():
    t = np.linspace(0, 1, 1001)
    y = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)  # Nyquist: averages out
    assert np.max(np.abs(forces.lowpass(t, y, 50.0, "moving-average")[100:-100])) < 0.05
    assert np.array_equal(forces.lowpass(t, y, 50.0, "none"), y)
    with pytest.raises(ValueError, match="filter"):
        forces.lowpass(t, y, 50.0, "kalman")
    with pytest.raises(ValueError, match="cutoff_hz"):
        forces.lowpass(t, y, -1.0)


def test_arrival_offset_recovers_a_known_shift():
    """A measured pulse and the same pulse 0.123 s earlier: the rule returns +0.123 s."""
    t_ref = np.linspace(-0.1, 3.0, 400)
    pulse = lambda t: 30.0 * np.exp(-(((t - 0.4) / 0.05) ** 2))  # noqa: E731
    f_ref = pulse(t_ref)
    t_sim = _t()
    f_sim = pulse(t_sim + 0.123)
    off = forces.arrival_offset(t_sim, f_sim, t_ref, f_ref, fraction=0.1)
    # linear interpolation of the crossing on the 7.8 ms measured grid: error << grid step
    assert off["offset_s"] == pytest.approx(0.123, abs=2e-3)
    assert off["threshold_N"] == pytest.approx(0.1 * f_ref.max())
    never = forces.arrival_offset(t_sim, 0.0 * f_sim, t_ref, f_ref)
    assert math.isnan(never["offset_s"])


def test_region_rms_on_synthetic_histories():
    t_ref = np.linspace(0.0, 2.999, 300)
    f_ref = np.sin(3 * t_ref)
    t_sim = _t()
    # a constant error of 1 N in region II only
    f_sim = np.sin(3 * t_sim) + np.where((t_sim >= 1.0) & (t_sim < 2.0), 1.0, 0.0)
    r = forces.region_rms(t_sim, f_sim, t_ref, f_ref)
    assert r["I"] < 1e-3 and r["III"] < 1e-3  # interpolation error of sin on the sim grid
    assert r["II"] == pytest.approx(1.0, abs=0.02)  # samples at the step edges
    # I+II has half its samples with error 1: RMS sqrt(1/2)
    assert r["I+II"] == pytest.approx(math.sqrt(0.5), abs=0.02)
    assert r["I+II+III"] == pytest.approx(math.sqrt(1 / 3), abs=0.02)
    # a region outside the simulated span is NaN, not 0
    short = forces.region_rms(t_sim[t_sim < 0.9], f_sim[t_sim < 0.9], t_ref, f_ref)
    assert math.isnan(short["II"])


def test_region_coverage_says_which_regions_a_history_completes():
    """A history that ends inside region II completes region I only; the samples before a
    positive alignment shift (still water) do not make region I incomplete; a run to 3 s
    with a negative shift still completes region III (its own time reached 3 s)."""
    t_ref = np.linspace(0.0, 2.999, 300)  # the measured samples, 0.01 s apart
    t_sim = _t(t_end=1.333)
    c = forces.region_coverage(t_sim + 0.068, t_ref)
    assert c["I"]["complete"] and not c["II"]["complete"] and not c["I+II+III"]["complete"]
    assert c["III"] == {"covered_s": None, "complete": False}
    # region II is covered from its first sample to the last one before 1.333 + 0.068 s
    assert c["II"]["covered_s"][0] == pytest.approx(1.0, abs=0.011)
    assert c["II"]["covered_s"][1] == pytest.approx(1.401, abs=0.011)
    assert c["I"]["covered_s"][0] == pytest.approx(0.068, abs=0.011)  # shifted start
    full = forces.region_coverage(_t() - 0.02, t_ref, t_reached=3.0)
    assert all(v["complete"] for v in full.values())
    # without the run's own end time the shifted history stops at 2.98 s, before 2.999 s
    assert not forces.region_coverage(_t() - 0.02, t_ref)["III"]["complete"]


def test_dam_break_column_flat_region_errors_are_nan_where_the_history_stops_short():
    """The flat region errors (what a sweep compares) are the region's whole RMS or NaN;
    the nested ones stay partial, with the coverage beside them, and the record's RMS
    becomes the primary metric of a short run."""
    from fsi.scenes import dam_break_column as dbc

    t_exp = np.linspace(0.0, 2.999, 300)
    f_exp = np.where(t_exp > 0.3, 10.0, 0.0) + np.sin(5 * t_exp)
    v = dict(force_cutoff_hz=20.0, force_filter="butterworth", arrival_fraction=0.3)
    t = _t(t_end=3.0)
    f_sim = np.where(t > 0.3, 10.0, 0.0) + np.sin(5 * t) + 0.5  # 0.5 N off everywhere
    hist = {"t": t, "fx_N": f_sim}
    full = dbc.analyse(hist, v, t_exp, f_exp, t_exp, f_exp)
    assert full["primary_error_metric"] == "rms_error_I_II_III_N"
    assert full["rms_error_III_N"] == pytest.approx(0.5, abs=0.05)
    short = t < 1.333
    part = dbc.analyse({"t": t[short], "fx_N": f_sim[short]}, v, t_exp, f_exp, t_exp, f_exp)
    # the same region I, but for the zero-phase filter's end effect: the cut history is
    # filtered with its own end at 1.333 s (3e-5 relative measured; 1e-3 is that with margin,
    # far below the 0.5 N offset the test is about)
    assert part["rms_error_I_N"] == pytest.approx(full["rms_error_I_N"], rel=1e-3)
    for k in ("rms_error_II_N", "rms_error_III_N", "rms_error_I_II_N", "rms_error_I_II_III_N"):
        assert math.isnan(part[k]), k
    assert part["rms_error_N"]["II"] == pytest.approx(0.5, abs=0.05)  # partial, kept
    assert not part["rms_region_coverage"]["II"]["complete"]
    assert part["primary_error_metric"] == "rms_error_record_N"
    # the record here is the covered part of I+II: the same measured samples
    assert part["rms_error_record_N"] == pytest.approx(part["rms_error_N"]["I+II"], rel=1e-12)
    # the last measured sample covered, 0.01 s apart; no shift here (arrivals equal)
    assert part["rms_record_span_s"][1] == pytest.approx(1.333, abs=0.011)


def test_morison_against_hand_values():
    """Eq 39 in still water, by hand.

    Cylinder D = 0.12 m, A = pi D^2/4 = 0.0113097 m^2, h = 0.1 m, C_D = 1.2, C_M = 2.0:
    at u = 1.4 m/s, a = 0: drag per metre 1/2 1000 1.2 0.12 1.96 = 141.12 N/m, times
    (h + eta) = 0.1 m -> -14.112 N; with eta = 0.05 m -> -21.168 N.
    At u = 0, a = 10 m/s^2: added mass 1000 0.0113097 (2 - 1) 10 = 113.097 N/m -> -11.3097 N.
    """
    A = math.pi * 0.12**2 / 4
    kw = dict(depth=0.1, width=0.12, area=A, c_d=1.2, c_m=2.0)
    f = forces.morison_force(
        [1.4, 1.4, 0.0, -1.0], [0.0, 0.0, 10.0, 0.0], [0.0, 0.05, 0.0, 0.0], **kw
    )
    assert f[0] == pytest.approx(-14.112, rel=1e-12)
    assert f[1] == pytest.approx(-21.168, rel=1e-12)
    assert f[2] == pytest.approx(-11.30973, rel=1e-6)
    assert f[3] == pytest.approx(+0.5 * 1000 * 1.2 * 0.12 * 0.1, rel=1e-12)  # backwards: +
    # a dry column (eta = -h) feels nothing
    assert forces.morison_force([1.4], [0.0], [-0.1], **kw)[0] == 0.0
