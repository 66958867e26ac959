"""Swing-leg policies: the paper's preset, rate bounds (what the touchdown search relies on), errors."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atrias_pin.smm import (
    PAPER_PARAMS,
    PAPER_POLICY,
    ConstantAnglePolicy,
    PolynomialPolicy,
    RetractionPolicy,
    SMMPolicyError,
    SMMStateError,
    SplinePolicy,
    as_policy,
    stride,
)


def test_paper_policy_polynomial_and_switch():
    # Paper section III-B-2 coefficients evaluated by hand (numpy.polyval is an independent evaluation).
    c = [12.835, -2.9736, 1.9343, 1.1389]
    for t in (0.0, 0.1, 0.2, 0.33):
        assert PAPER_POLICY(t) == pytest.approx(np.polyval(c, t), abs=1e-15)
    # after the switch the authors' controller holds 110 deg (sheet 7e)
    assert PAPER_POLICY(0.34) == pytest.approx(math.radians(110.0), abs=1e-15)
    assert PAPER_POLICY(1.0) == pytest.approx(math.radians(110.0), abs=1e-15)
    # the switch is continuous: the polynomial is at 110 deg there (to the 8 digits of the switch time)
    assert np.polyval(c, 0.33124891) == pytest.approx(math.radians(110.0), abs=1e-7)
    assert PAPER_POLICY.time_window == (0.0, math.inf)


def test_paper_policy_crosses_vertical_at_0_2254_s():
    # root of p(t) = pi/2 by numpy (companion matrix), independent of the policy class
    r = np.roots([12.835, -2.9736, 1.9343, 1.1389 - math.pi / 2])
    t_vert = float(np.real(r[np.abs(np.imag(r)) < 1e-9])[0])
    assert t_vert == pytest.approx(0.2254, abs=1e-4)
    assert PAPER_POLICY(t_vert - 1e-6) < math.pi / 2 < PAPER_POLICY(t_vert + 1e-6)


def test_array_in_array_out():
    t = np.linspace(0, 0.3, 7)
    for pol in (PAPER_POLICY, ConstantAnglePolicy(1.2), RetractionPolicy(1.0, 0.8)):
        a = pol(t)
        assert isinstance(a, np.ndarray) and a.shape == t.shape
        assert isinstance(pol(0.1), float)


def _true_max_rate(pol, t0, t1):
    ts = np.linspace(t0, t1, 2001)
    return float(np.max(np.abs(pol.rate(ts))))


@settings(max_examples=60, deadline=None)
@given(t0=st.floats(0.0, 0.4), dt=st.floats(1e-6, 0.3))
def test_polynomial_rate_bound_bounds_the_derivative(t0, dt):
    # The touchdown search's no-skip guarantee rests on rate_bound >= |alpha'| on the interval.  Check it
    # against a dense sample of the analytic derivative (tolerance: float round-off, 1e-12 rad/s).
    t1 = t0 + dt
    assert PAPER_POLICY.rate_bound(t0, t1) >= _true_max_rate(PAPER_POLICY, t0, t1) - 1e-12


@settings(max_examples=40, deadline=None)
@given(t0=st.floats(0.0, 0.5), dt=st.floats(1e-6, 0.5))
def test_spline_rate_bound_bounds_the_derivative(t0, dt):
    ts = np.linspace(0.02, 0.4, 9)
    pol = SplinePolicy(ts, 1.2 + 0.3 * np.sin(8 * ts))
    t1 = t0 + dt
    a, b = np.clip([t0, t1], *pol.time_window)
    if b > a:
        assert pol.rate_bound(t0, t1) >= _true_max_rate(pol, a, b) - 1e-12


def test_bad_policies_raise_named_errors():
    with pytest.raises(SMMPolicyError, match="angle"):
        ConstantAnglePolicy(-0.1)
    with pytest.raises(SMMPolicyError, match="rate"):
        RetractionPolicy(1.0, math.nan)
    with pytest.raises(SMMPolicyError, match="switch_time"):
        PolynomialPolicy([1.0, 1.0], switch_time=-1.0)
    with pytest.raises(SMMPolicyError, match="not callable"):
        as_policy(3.0)
    with pytest.raises(SMMPolicyError, match="empty or inverted"):
        as_policy(lambda t: 1.2, time_window=(0.3, 0.1), max_rate=0.0)


def test_policy_returning_nan_is_a_named_error():
    nan_policy = as_policy(lambda t: math.nan if t > 0.05 else 1.3, max_rate=0.0)
    with pytest.raises(SMMPolicyError, match="nan"):
        stride(PAPER_PARAMS, 1.057112, 1.5, 0.0, nan_policy)
    # NaN at the apex itself, with a rate estimated by sampling
    with pytest.raises(SMMPolicyError):
        stride(PAPER_PARAMS, 1.057112, 1.5, 0.0, lambda t: math.nan)


def test_apex_below_touchdown_height_is_a_named_error():
    # l0 sin(alpha(0)) = 1.037112 sin(1.1389) = 0.9420 m: an apex at 0.94 m over flat ground is below it
    with pytest.raises(SMMStateError, match="touchdown height"):
        stride(PAPER_PARAMS, 0.94, 1.5, 0.0, PAPER_POLICY)
    # and a step up of 0.2 m from the paper's apex puts the foot inside the new ground
    with pytest.raises(SMMStateError, match="apex_height"):
        stride(PAPER_PARAMS, 1.057112, 1.5, 0.2, PAPER_POLICY)
    with pytest.raises(SMMStateError, match="apex_speed"):
        stride(PAPER_PARAMS, 1.057112, -1.0, 0.0, PAPER_POLICY)


def test_plain_callable_is_wrapped_with_estimated_rate():
    pol = as_policy(lambda t: 1.1 + 0.5 * t)
    assert pol.rate_estimated and pol.max_rate >= 0.5
    r = stride(PAPER_PARAMS, 1.057112, 1.5, 0.0, pol)
    r_ref = stride(PAPER_PARAMS, 1.057112, 1.5, 0.0, RetractionPolicy(1.1, 0.5))
    # same policy, two wrappers: the same stride to the solver's precision (1e-9 m)
    assert r.apex_height == pytest.approx(r_ref.apex_height, abs=1e-9)
