"""Tests of fluid_sph.solver.FluidConfig validation: bad input names the parameter and range."""

from __future__ import annotations

import math

import pytest

from fluid_sph.solver import FluidConfig


def make(**kw):
    args = {"dim": 3, "dp": 0.01}
    args.update(kw)
    return FluidConfig(**args)


@pytest.mark.parametrize("dp", [0.0, -0.01, -1e-12, float("nan"), float("inf")])
def test_bad_dp(dp):
    with pytest.raises(ValueError, match=r"dp = .* m is outside the allowed range \(0, inf\)"):
        make(dp=dp)


@pytest.mark.parametrize("h_factor", [0.999, 0.5, 0.0, -1.2, 3.01, float("nan")])
def test_bad_h_factor(h_factor):
    with pytest.raises(
        ValueError, match=r"h_factor \(lambda\) = .* outside the allowed range \[1, 3\]"
    ):
        make(h_factor=h_factor)


@pytest.mark.parametrize("dt_scale", [0.0, -0.1, 1.01, float("nan")])
def test_bad_dt_scale(dt_scale):
    with pytest.raises(
        ValueError, match=r"dt_scale \(beta\) = .* is outside the allowed range \(0, 1\]"
    ):
        make(dt_scale=dt_scale)


def test_dt_scale_one_and_bounds_accepted():
    assert make(dt_scale=1.0).dt_scale == 1.0
    assert make(dt_scale=1e-6).dt_scale == 1e-6
    assert make(h_factor=1.0).h_factor == 1.0
    assert make(h_factor=3.0).h_factor == 3.0


@pytest.mark.parametrize("kernel", ["gauss", "Cubic", ""])
def test_unknown_kernel(kernel):
    with pytest.raises(ValueError, match=r"kernel = .* is not one of cubic, quartic, wendland"):
        make(kernel=kernel)


@pytest.mark.parametrize("name", ["viscosity", "alpha", "delta", "gravity"])
@pytest.mark.parametrize("value", [-1e-9, -0.0015, float("nan"), float("inf")])
def test_negative_or_non_finite_coefficients(name, value):
    with pytest.raises(ValueError, match=rf"{name} = .* is outside the allowed range \[0, inf\)"):
        make(**{name: value})


def test_zero_coefficients_accepted():
    cfg = make(viscosity=0.0, alpha=0.0, delta=0.0, gravity=0.0)
    assert (cfg.viscosity, cfg.alpha, cfg.delta, cfg.gravity) == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"dim": 1}, r"dim = 1 is not one of \(2, 3\)"),
        ({"reach": 3}, r"reach = 3 is not one of \(1, 2\)"),
        (
            {"density_range": (1.1, 2.0)},
            r"density_range = \(1.1, 2.0\) must satisfy 0 < lo < 1 < hi",
        ),
    ],
)
def test_other_bad_values(kw, match):
    with pytest.raises(ValueError, match=match):
        make(**kw)


@pytest.mark.parametrize(("kernel", "kappa"), [("cubic", 2.0), ("quartic", 2.5), ("wendland", 2.0)])
def test_derived_lengths(kernel, kappa):
    cfg = make(dim=2, dp=0.02, h_factor=1.3, kernel=kernel)
    assert cfg.h == pytest.approx(0.026)
    assert cfg.support == pytest.approx(kappa * 0.026)
    assert list(cfg.gvec) == [0.0, -9.81, 0.0]
    assert math.isclose(make().gvec[2], -9.81)


def test_default_threads_one_below_the_threshold_all_from_it():
    # small fluids run one Numba thread (threads' synchronisation costs more than a second
    # core gives), from SERIAL_BELOW particles on all of them (benchmarks/bench_threads.py)
    import numba

    from fluid_sph.solver import SERIAL_BELOW, default_threads

    assert 1_000 <= SERIAL_BELOW <= 5_000  # the measured crossover, not the old 20,000
    assert default_threads(SERIAL_BELOW - 1) == 1
    assert default_threads(SERIAL_BELOW) == numba.config.NUMBA_NUM_THREADS
    assert default_threads(10**6) == numba.config.NUMBA_NUM_THREADS
