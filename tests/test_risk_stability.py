"""Stability region S and ceilings, against the characteristic equation and time-domain runs."""

import cmath
import math

import numpy as np
import pytest

import risk_core as rc


@pytest.mark.parametrize("s2", [1e-4, 1 / 300, 0.1, 0.5, 0.9, 0.999])
def test_boundary_is_a_root_on_the_imaginary_axis(s2):
    a = rc.boundary_frequency(s2)
    s1 = rc.stability_limit_s1(s2)
    assert 0 < a < math.pi / 2
    assert abs(a * math.cos(a) - s2 * math.sin(a)) < 1e-15  # a / tan a = s2
    # s = i a solves s^2 + s1 (s + s2) exp(-s) = 0 on the boundary
    s = 1j * a
    residual = s * s + s1 * (s + s2) * cmath.exp(-s)
    assert abs(residual) < 1e-13


def test_limits_of_the_region():
    assert rc.stability_limit_s1(1e-9) == pytest.approx(math.pi / 2, rel=1e-8)
    assert rc.stability_limit_s1(1 - 1e-9) < 1e-4
    assert rc.stability_limit_s1(1.0) == 0.0
    assert rc.stability_limit_s1(0.0) == 0.0
    assert rc.stability_ceiling(1.0, 1.0) == 0.0  # beta tau >= 1: nothing is stable


def test_array_version_agrees_with_scalar():
    s2 = np.linspace(1e-4, 0.9999, 301)
    # near s2 -> 1 the root a ~ sqrt(3 (1 - s2)) inherits the conditioning of 1 - s2 (~1e-12 relative)
    np.testing.assert_allclose(rc.stability_limit_s1_array(s2), [rc.stability_limit_s1(v) for v in s2], rtol=1e-11, atol=0)
    assert rc.stability_limit_s1_array(np.array([-1.0, 1.5]))[0] == 0.0


def _simulate_mode(s1, s2, t_end=150.0, dt=1e-3):
    """Method of steps for z'' = -s1 z'(t-1) - s1 s2 z(t-1), z = 1 on [-1, 0]: max |z| over the last unit."""
    lag = int(round(1 / dt))
    steps = int(t_end / dt)
    z = np.ones(steps + lag + 1)
    v = np.zeros(steps + lag + 1)
    for k in range(lag, steps + lag):
        acc = -s1 * v[k - lag] - s1 * s2 * z[k - lag]
        v[k + 1] = v[k] + dt * acc
        z[k + 1] = z[k] + dt * v[k + 1]
    return np.abs(z[-lag:]).max()


@pytest.mark.parametrize("s2", [0.2, 0.6])
def test_time_domain_confirms_the_boundary(s2):
    limit = rc.stability_limit_s1(s2)
    assert _simulate_mode(0.9 * limit, s2) < 0.5  # decays inside S
    assert _simulate_mode(1.1 * limit, s2) > 2.0  # grows outside S


def test_in_stability_region_vectorised():
    s2 = 0.3
    limit = rc.stability_limit_s1(s2)
    got = rc.in_stability_region([0.0, 0.5 * limit, limit * (1 + 1e-12), 1.01 * limit, -1.0], s2)
    assert got.tolist() == [False, True, False, False, False]
    assert rc.in_stability_region(0.1, 1.2) is False


def test_check_spectrum_names_first_unstable_eigenvalue():
    ceiling = rc.stability_ceiling(1 / 3, 0.01)
    rep = rc.check_spectrum([0.0, 1.0, 0.5 * ceiling, 1.5 * ceiling, 2 * ceiling], beta=1 / 3, tau=0.01)
    assert not rep.stable
    assert rep.first_unstable_index == 4
    assert rep.first_unstable_value == pytest.approx(1.5 * ceiling)
    assert "lambda_4" in rep.message and "ceiling" in rep.message
    ok = rc.check_spectrum([0.0, 1.0, 2.0], beta=1 / 3, tau=0.01)
    assert ok.stable and ok.first_unstable_index is None
    nope = rc.check_spectrum([0.0, 1.0], beta=200, tau=0.01)
    assert not nope.stable and ">= 1" in nope.message
    disc = rc.check_spectrum([0.0, 0.0, 1.0], beta=1 / 3, tau=0.01)
    assert not disc.stable and "disconnected" in disc.message


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "x", True])
def test_ceiling_rejects_bad_parameters(bad):
    with pytest.raises(rc.InvalidParameterError, match="beta"):
        rc.stability_ceiling(bad, 0.01)
