"""Deadbeat synthesis: checked with the exact stride (another integrator) at ground heights not used."""

import math

import numpy as np
import pytest

from atrias_pin.smm import (
    PAPER_PARAMS,
    PAPER_POLICY,
    SMMGroundRangeError,
    SMMParameterError,
    SMMStateError,
    SMMSynthesisError,
    apex_deadbeat_policy,
    deadbeat_policy,
    stride,
)

P = PAPER_PARAMS
Y0, V0 = 1.057112, 1.5


@pytest.fixture(scope="module")
def conserved_policy():
    return deadbeat_policy(P, Y0, V0, (-0.2, 0.04), "conserved", n_ground=25)


@pytest.fixture(scope="module")
def ground_policy():
    return deadbeat_policy(P, Y0, V0, (-0.2, 0.04), "ground", n_ground=25)


def test_conserved_policy_is_deadbeat_between_its_nodes(conserved_policy):
    # Ground heights that are not nodes (midpoints and random), run with the exact DOP853 stride rather
    # than the RK4 engine used to synthesize: the bound is 1 mm.
    pol = conserved_policy
    lo, hi = pol.ground_range_covered
    assert lo == pytest.approx(-0.2) and hi >= 0.03
    nodes = set(np.round(pol.node_ground, 12))
    hs = list(0.5 * (pol.node_ground[1:] + pol.node_ground[:-1]))
    hs += list(np.random.default_rng(3).uniform(lo, hi, 6))
    worst = 0.0
    for h in hs:
        assert round(h, 12) not in nodes
        r = stride(P, Y0, V0, h, pol, "conserved")
        assert r.ok
        worst = max(worst, abs(r.apex_height - Y0))  # absolute target
    assert worst < 1e-3
    # the report of the synthesis agrees in order of magnitude (it uses the same midpoints)
    assert pol.midpoint_apex_error < 1e-3


def test_ground_policy_is_deadbeat_relative_to_the_landing_ground(ground_policy):
    pol = ground_policy
    lo, hi = pol.ground_range_covered
    for h in np.random.default_rng(4).uniform(lo, hi, 8):
        r = stride(P, Y0, V0, h, pol, "ground")
        assert r.ok
        assert abs(r.apex_height - (h + Y0)) < 1e-3  # target relative to the landing ground
        assert abs(r.apex_speed - V0) < 1e-3


def test_synthesized_policy_passes_through_the_papers_fixed_point(conserved_policy, ground_policy):
    # On flat ground both references share the deadbeat angle; the paper's polynomial touches down there
    # (its fixed point).  Independent data: the paper's polynomial.  Tolerance 0.05 deg: the polynomial's
    # fixed point is off by 0.04 mm in apex height.
    r = stride(P, Y0, V0, 0.0, PAPER_POLICY)
    for pol in (conserved_policy, ground_policy):
        assert pol(r.touchdown_time) == pytest.approx(r.touchdown_angle, abs=math.radians(0.05))


def test_policy_metadata(conserved_policy):
    pol = conserved_policy
    t0, t1 = pol.time_window
    assert 0 <= t0 < t1
    assert np.all(np.diff(pol.node_times) > 0)
    # lower ground is reached later: t decreases as the ground rises
    assert np.all(np.diff(pol.node_ground) < 0)
    assert pol.fit_residual < math.radians(0.01)
    assert pol.energy_reference == "conserved"
    assert pol.system_energy == pytest.approx(P.apex_energy(Y0, V0))
    c, res = pol.polynomial_fit(3)
    assert len(c) == 4 and res < math.radians(0.5)


def test_ground_heights_beyond_the_window_are_no_touchdown(conserved_policy):
    lo, _ = conserved_policy.ground_range_covered
    r = stride(P, Y0, V0, lo - 0.05, conserved_policy)
    assert r.outcome == "no_touchdown"


def test_apex_deadbeat_synthesis_reproduces_the_papers_polynomial():
    # The paper's polynomial is independent data (fitted by the authors).  The return-map construction
    # at E_sys = 444.78 J (flat ground, apex disturbances) must give the same alpha(t).  The paper's cubic
    # is a fit: a cubic fitted to our own nodes has a residual of 0.04 deg, so allow 0.05 deg on
    # [0.06, 0.22] s; toward the start of the window (touchdown within 0.06 s of the apex, the highest
    # grounds) the authors' fit departs more, allow 0.4 deg there (measured 0.32 deg at t = 0.019 s).
    pol = apex_deadbeat_policy(P, Y0, V0, (0.96, 1.18), n_nodes=23)
    t = np.linspace(0.06, 0.22, 33)
    assert np.max(np.abs(pol(t) - PAPER_POLICY(t))) < math.radians(0.05)
    t = np.linspace(pol.time_window[0], 0.06, 9)
    assert np.max(np.abs(pol(t) - PAPER_POLICY(t))) < math.radians(0.4)
    # and it is deadbeat for the disturbance it was built for (exact stride at midpoints, 1 mm)
    e = P.apex_energy(Y0, V0)
    for y in pol.midpoint_apex[::3]:
        r = stride(P, y, P.apex_speed_for_energy(e, y), 0.0, pol)
        assert abs(r.apex_height - Y0) < 1e-3


def test_bad_ground_range_is_a_named_error():
    for bad in [(0.1, 0.1), (0.1, -0.1), (math.nan, 0.0), (0.0,), "abc"]:
        with pytest.raises(SMMGroundRangeError):
            deadbeat_policy(P, Y0, V0, bad)


def test_bad_targets_are_named_errors():
    with pytest.raises(SMMStateError, match="apex_height"):
        deadbeat_policy(P, 0.5, V0, (-0.1, 0.6))
    with pytest.raises(SMMStateError, match="apex_speed"):
        deadbeat_policy(P, Y0, 0.0, (-0.1, 0.0))
    with pytest.raises(SMMParameterError, match="energy_reference"):
        deadbeat_policy(P, Y0, V0, (-0.1, 0.0), "relative")
    with pytest.raises(SMMParameterError, match="branch"):
        deadbeat_policy(P, Y0, V0, (-0.1, 0.0), branch="middle")


def test_no_solution_is_a_named_error():
    # Steps up of 8-9 cm: the apex is only 2 cm above l0, no angle returns to it
    with pytest.raises(SMMSynthesisError):
        deadbeat_policy(P, Y0, V0, (0.08, 0.09), n_ground=5)
