"""Four-bar kinematics (eqs. 6-8) against independent geometry and finite differences."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atrias_pin.model import (force_moment_arm, foot_in_hip_frame, leg_force_and_hip_torque,
                              leg_length_and_angle, leg_length_rate, segment_angles,
                              segment_torques, swing_leg_targets, virtual_leg)

angles = st.floats(np.pi - 0.8, np.pi + 0.8)
lengths = st.floats(0.2, 0.97)


@given(lengths, angles)
@settings(max_examples=200, deadline=None)
def test_segment_angles_round_trip(L, phi):
    tf, tb = segment_angles(L, phi)
    L2, phi2 = leg_length_and_angle(tf, tb)
    assert L2 == pytest.approx(L, abs=1e-12) and phi2 == pytest.approx(phi, abs=1e-12)
    assert tf < tb  # front segment ahead of the back one


@given(lengths, angles)
@settings(max_examples=100, deadline=None)
def test_leg_length_is_the_hip_foot_distance(L, phi):
    # Independent geometry: the foot from the two segment vectors.
    tf, tb = segment_angles(L, phi)
    x, z = foot_in_hip_frame(tf, tb)
    assert np.hypot(x, z) == pytest.approx(L, abs=1e-12)
    assert np.arctan2(x, z) % (2 * np.pi) == pytest.approx(phi % (2 * np.pi), abs=1e-9)


def test_vectorised():
    L = np.linspace(0.3, 0.95, 7)
    tf, tb = segment_angles(L, np.pi)
    assert tf.shape == (7,)
    np.testing.assert_allclose(leg_length_and_angle(tf, tb)[0], L, atol=1e-12)


def test_leg_length_rate_matches_finite_difference(rng):
    for _ in range(20):
        tf, tb = np.pi - rng.uniform(0.2, 1.2), np.pi + rng.uniform(0.2, 1.2)
        dtf, dtb = rng.normal(size=2)
        h = 1e-6
        fd = (leg_length_and_angle(tf + h * dtf, tb + h * dtb)[0]
              - leg_length_and_angle(tf - h * dtf, tb - h * dtb)[0]) / (2 * h)
        # central difference: error O(h^2) ~ 1e-12, plus roundoff ~1e-10
        assert leg_length_rate(tf, tb, dtf, dtb) == pytest.approx(fd, abs=1e-8)


def test_leg_force_by_virtual_work(rng):
    # Segment torques (tau_f, tau_b) and (F_l, tau_H) must do the same work on any motion:
    # tau_f dtf + tau_b dtb = F_l dL + tau_H dphi.
    for _ in range(20):
        tf, tb = np.pi - rng.uniform(0.2, 1.2), np.pi + rng.uniform(0.2, 1.2)
        F, tH = rng.normal(scale=500), rng.normal(scale=50)
        tau_f, tau_b = segment_torques(F, tH, tf, tb)
        dtf, dtb = rng.normal(size=2)
        dL = leg_length_rate(tf, tb, dtf, dtb)
        dphi = 0.5 * (dtf + dtb)
        assert tau_f * dtf + tau_b * dtb == pytest.approx(F * dL + tH * dphi, rel=1e-12, abs=1e-9)
        F2, tH2 = leg_force_and_hip_torque(tau_f, tau_b, tf, tb)
        assert (F2, tH2) == pytest.approx((F, tH), rel=1e-12, abs=1e-9)
        assert force_moment_arm(tf, tb) == pytest.approx(2 * 0.5 * np.sin((tb - tf) / 2))


@given(st.floats(0.9, 1.5), st.floats(-0.4, 0.4), st.floats(0.0, 0.2), st.floats(0.9, 1.1))
@settings(max_examples=200, deadline=None)
def test_swing_targets_place_the_foot_on_the_virtual_leg(alpha, theta, d, l0):
    # Eqs. (7)-(8) against the inverse geometry: the virtual leg of the resulting leg.
    phi, L = swing_leg_targets(alpha, l0, theta, d)
    a2, l2 = virtual_leg(L, phi, theta, d)
    assert a2 == pytest.approx(alpha, abs=1e-10) and l2 == pytest.approx(l0, abs=1e-10)


def test_swing_targets_match_the_papers_atan_form():
    # Eq. (7) as printed, phi* = (pi/2 - theta) + atan(dy/dx), where dx > 0.
    alpha, l0, theta, d = 1.1389, 1.037112, 0.05, 0.1
    dx = l0 * np.cos(alpha) + d * np.sin(theta)
    dy = l0 * np.sin(alpha) - d * np.cos(theta)
    phi, L = swing_leg_targets(alpha, l0, theta, d)
    assert phi == pytest.approx(np.pi / 2 - theta + np.arctan(dy / dx), abs=1e-12)
    assert L == pytest.approx(np.hypot(dx, dy), abs=1e-12)


def test_bad_leg_length():
    with pytest.raises(ValueError, match=r"leg_length = 1\.2: must lie in \[0, 2 segment_length\]"):
        segment_angles(1.2, np.pi)
    with pytest.raises(ValueError, match="segment_length"):
        segment_angles(0.5, np.pi, segment_length=0.0)
