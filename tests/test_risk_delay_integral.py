"""The delay integral f against an independent quadrature, closed-form limits and its derivative."""

import math

import numpy as np
import pytest
from reference_quadrature import reference_f, reference_f_mp

import risk_core as rc

# Points across S: interior and within 1e-5 (relative) of the stability boundary.
POINTS = [(frac, s2) for s2 in (1 / 300, 0.05, 0.3, 0.7, 0.95) for frac in (0.05, 0.5, 0.97, 1 - 1e-3, 1 - 1e-5)]


@pytest.mark.parametrize(("frac", "s2"), POINTS)
def test_f_matches_independent_quadrature(frac, s2):
    s1 = frac * rc.stability_limit_s1(s2)
    got = rc.delay_integral(s1, s2)
    ref = reference_f(s1, s2)
    assert got == pytest.approx(ref, rel=1e-9, abs=0)


@pytest.mark.slow
@pytest.mark.parametrize(("dist", "s2"), [(1e-5, 0.99), (1e-5, 0.999), (1e-5, 1e-3)])
def test_f_near_the_boundary_against_40_digit_quadrature(dist, s2):
    """Ill-conditioned corner (s2 -> 1): float64 quadrature cannot serve as reference there."""
    s1 = (1 - dist) * rc.stability_limit_s1(s2)
    assert rc.delay_integral(s1, s2) == pytest.approx(reference_f_mp(s1, s2), rel=1e-9, abs=0)


def test_plain_quad_is_wrong_near_the_boundary_but_we_are_not():
    """The motivation for the exact method: scipy quad on [0, inf) silently fails near the boundary."""
    from scipy.integrate import quad

    s2 = 1 / 300
    s1 = (1 - 1e-5) * rc.stability_limit_s1(s2)
    integrand = lambda r: 1 / ((s1 * s2 - r * r * math.cos(r)) ** 2 + r * r * (s1 - r * math.sin(r)) ** 2)  # noqa: E731
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        naive = 2 * quad(integrand, 0, np.inf, limit=200)[0]
    ref = reference_f(s1, s2)
    assert abs(naive - ref) / ref > 1e-3  # quad is off
    assert rc.delay_integral(s1, s2) == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("s2", [1e-3, 1e-2, 0.2])
def test_small_s1_limit(s2):
    # For small s1 the mode is slow compared with the delay: z'' = -s1 z' - s1 s2 z(t-1)
    # ~ -(s1 - s1 s2) z' - s1 s2 z, whose variance is 1 / (2 s1^2 s2 (1 - s2)); f = 2 pi Var.
    s1 = 1e-5
    approx = math.pi / (s1 * s1 * s2 * (1 - s2))
    assert rc.delay_integral(s1, s2) == pytest.approx(approx, rel=1e-3)


def test_outside_the_region_is_infinite():
    s2 = 0.3
    limit = rc.stability_limit_s1(s2)
    got = rc.delay_integral(np.array([-0.1, 0.0, limit * (1 + 1e-12), 2.0, 0.5]), np.array([s2, s2, s2, s2, 1.0]))
    assert np.all(np.isinf(got)) and np.all(got > 0)


def test_vectorised_shapes_and_broadcasting():
    s1 = np.array([[0.1, 0.2], [0.3, 0.4]])
    got = rc.delay_integral(s1, 0.1)
    assert got.shape == (2, 2)
    assert got[1, 0] == pytest.approx(rc.delay_integral(0.3, 0.1), rel=1e-14)
    assert isinstance(rc.delay_integral(0.1, 0.1), float)
    assert rc.delay_integral(np.zeros(0), 0.1).shape == (0,)


def test_rejects_nan():
    with pytest.raises(rc.InvalidParameterError, match="s1"):
        rc.delay_integral(float("nan"), 0.1)


@pytest.mark.parametrize(("s1", "s2"), [(0.5, 1 / 300), (1.2, 0.1), (0.3, 0.6)])
def test_derivative_against_finite_differences_of_the_reference(s1, s2):
    h = 1e-4
    fd = (reference_f(s1 + h, s2) - reference_f(s1 - h, s2)) / (2 * h)
    assert rc.delay_integral_derivative(s1, s2) == pytest.approx(fd, rel=1e-6)


def test_monotone_ceiling_is_the_minimum_of_f():
    s2 = 1 / 300
    s1_star, f_min = rc.monotone_ceiling_s1(s2)
    assert 1.50 < s1_star < 1.52 < rc.stability_limit_s1(s2)  # PAPER-NOTES: minimum near 1.51, boundary ~1.569
    assert f_min == pytest.approx(reference_f(s1_star, s2), rel=1e-9)
    for h in (1e-3, 1e-2):
        assert reference_f(s1_star - h, s2) > f_min
        assert reference_f(s1_star + h, s2) > f_min
    # f decreases before s1* and increases after
    grid = np.linspace(0.05, rc.stability_limit_s1(s2) * (1 - 1e-6), 400)
    f = rc.delay_integral(grid, s2)
    before = grid < s1_star
    assert np.all(np.diff(f[before]) < 0) and np.all(np.diff(f[~before]) > 0)
    assert rc.monotone_ceiling(1 / 3, 0.01) == pytest.approx(s1_star / 0.01, rel=1e-12)
    assert rc.monotone_ceiling_s1(1.5) == (0.0, math.inf)


def test_chunked_equals_unchunked():
    """Chunks of 7 points against one batch of 500: the same values."""
    from risk_core.delay_integral import _prepare, _variance

    rng = np.random.default_rng(11)
    s2 = rng.uniform(1e-3, 0.99, 500)
    s1 = rng.uniform(1e-9, 1.0, 500) * rc.stability_limit_s1_array(s2)
    s1[:20] = rc.stability_limit_s1_array(s2[:20]) * (1 - 1e-7)  # long-double points near the boundary
    flat1, flat2, _, ok, precise = _prepare(s1, s2)
    whole = _variance(flat1[ok], flat2[ok], precise[ok], chunk_size=10**6)
    chunked = _variance(flat1[ok], flat2[ok], precise[ok], chunk_size=7)
    np.testing.assert_array_equal(chunked, whole)  # bit for bit: each point is scaled on its own
    assert np.array_equal(rc.delay_integral(s1, s2)[ok], 2 * np.pi * _variance(flat1[ok], flat2[ok], precise[ok]))


@pytest.mark.slow
def test_memory_stays_flat_on_many_points():
    """2e5 points in one call: the peak of traced allocations stays far below the ~4 KB/point of one batch."""
    import tracemalloc

    s1 = np.linspace(1e-3, 1.5, 200_000)
    tracemalloc.start()
    out = rc.delay_integral(s1, 1 / 300)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert np.all(np.isfinite(out)) and peak < 150e6  # unchunked: about 800 MB


def test_complex_step_derivative_at_tiny_s1():
    """The complex step was a fixed h = 1e-20, larger than s1 = 1e-22: f came out negative (-9.5e42 for
    9.5e46), so designs at budgets of 1e-20 crashed. Now f matches delay_integral and df/ds1 central
    differences from 1e-60 to 1."""
    from risk_core.delay_integral import delay_integral_and_derivative

    x = np.array([1e-60, 1e-22, 1e-18, 1e-12, 1e-6, 1e-2, 1.0])
    f, df = delay_integral_and_derivative(x, 1 / 300)
    np.testing.assert_allclose(f, rc.delay_integral(x, 1 / 300), rtol=1e-14)
    h = 1e-6 * x
    central = (rc.delay_integral(x + h, 1 / 300) - rc.delay_integral(x - h, 1 / 300)) / (2 * h)
    np.testing.assert_allclose(df, central, rtol=1e-8)
