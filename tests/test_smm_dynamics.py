"""The exact stride: conservation, a second independent integration, events and outcomes."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from atrias_pin.smm import (
    PAPER_PARAMS,
    PAPER_POLICY,
    ConstantAnglePolicy,
    RetractionPolicy,
    SMMParameterError,
    SMMParams,
    as_policy,
    stride,
    stride_batch,
)
from atrias_pin.smm.dynamics import stance_energy

P = PAPER_PARAMS
Y0, V0 = 1.057112, 1.5


# ---------------------------------------------------------------- an independent reference integrator
def polar_stride(params, y0, v0, h, alpha_td, t_td, energy_reference="conserved", e_sys=None):
    """Apex of one stride, written independently of the package: stance in polar coordinates
    (leg length r, angle phi of the COM seen from the foot, from +x), Lagrange's equations
        r'' = r phi'^2 - g sin(phi) + (k/m) (l0 - r),   phi'' = (-2 r' phi' - g cos(phi)) / r,
    integrated with Radau (implicit, a different method and coordinates than the package's DOP853 in
    Cartesian).  Touchdown state from the given time and angle.  For "ground": stiffness step at
    maximum compression, k1 = k0 + 2 (E_sys - E_rel) / (l0 - r_min)^2."""
    m, k, l0, g = params.mass, params.stiffness, params.rest_length, params.gravity
    vy = -g * t_td
    phi = math.pi - alpha_td
    s0 = [l0, phi, v0 * math.cos(phi) + vy * math.sin(phi), (-v0 * math.sin(phi) + vy * math.cos(phi)) / l0]

    def rhs(kk):
        def f(_t, s):
            r, ph, rd, phd = s
            return [rd, phd, r * phd**2 - g * math.sin(ph) + kk / m * (l0 - r), (-2 * rd * phd - g * math.cos(ph)) / r]

        return f

    def bottom(_t, s):
        return s[2]

    bottom.terminal, bottom.direction = True, 1

    def lift(_t, s):
        return s[0] - l0

    lift.terminal, lift.direction = True, 1
    opts = dict(method="Radau", rtol=1e-12, atol=1e-13, max_step=0.005)
    a = solve_ivp(rhs(k), (0, 2), s0, events=bottom, **opts)
    sb = a.y_events[0][0]
    k1 = k
    if energy_reference == "ground":
        r, ph, rd, phd = sb
        vv = rd**2 + (r * phd) ** 2
        e_rel = 0.5 * m * vv + m * g * r * math.sin(ph) + 0.5 * k * (l0 - r) ** 2
        k1 = k + 2 * (e_sys - e_rel) / (l0 - r) ** 2
    b = solve_ivp(rhs(k1), (a.t_events[0][0], 3), sb, events=lift, **opts)
    r, ph, rd, phd = b.y_events[0][0]
    vx = rd * math.cos(ph) - r * phd * math.sin(ph)
    vy = rd * math.sin(ph) + r * phd * math.cos(ph)
    return h + r * math.sin(ph) + vy**2 / (2 * g), vx


# ---------------------------------------------------------------- tests
def test_touchdown_matches_closed_form_for_constant_angle():
    # Analytic: y0 - g t^2/2 - l0 sin(a) = h  =>  t = sqrt(2 (y0 - h - l0 sin a) / g).  The search stops
    # within 1e-12 m of the ground; with a vertical speed >= 0.1 m/s that is <= 1e-11 s.
    for a, h in [(1.30, 0.0), (1.35, -0.1), (1.2, 0.05)]:
        r = stride(P, Y0, V0, h, ConstantAnglePolicy(a))
        t_exact = math.sqrt(2 * (Y0 - h - P.rest_length * math.sin(a)) / P.gravity)
        assert r.touchdown_time == pytest.approx(t_exact, abs=1e-10)
        assert r.touchdown_angle == a


def test_energy_is_conserved_through_a_stance():
    # Conservation law: E = m v^2/2 + m g y + k (l0 - l)^2/2 stays the apex energy.  The issue asks 1e-9
    # relative; DOP853 at rtol 1e-12 reaches ~1e-12, the touchdown's 1e-12 m foot tolerance adds less.
    for pol, h in [(PAPER_POLICY, 0.0), (PAPER_POLICY, -0.08), (ConstantAnglePolicy(1.3), 0.03)]:
        r = stride(P, Y0, V0, h, pol, return_trajectory=True)
        assert r.ok
        tr = r.trajectory
        st = tr.phase == 1
        state = (tr.x[st] - tr.foot_x, tr.y[st] - h, tr.vx[st], tr.vy[st])
        e = stance_energy(P, state, h)
        e0 = P.apex_energy(Y0, V0)
        assert np.max(np.abs(e - e0)) / e0 < 1e-9
        # and at the next apex
        assert P.apex_energy(r.apex_height, r.apex_speed) == pytest.approx(e0, rel=1e-9)


@pytest.mark.parametrize(
    "a, h", [(1.30, 0.0), (1.36, 0.0), (1.40, 0.0), (1.30, -0.1), (1.36, -0.1), (1.40, -0.1), (1.25, 0.04), (1.31, 0.04)]
)
def test_stride_agrees_with_independent_polar_integration(a, h):
    # Second method: Radau in polar coordinates (above).  1e-8 m is the bound; both solvers are
    # at ~1e-11 m, so the bound has margin.
    r = stride(P, Y0, V0, h, ConstantAnglePolicy(a))
    assert r.ok
    t_td = math.sqrt(2 * (Y0 - h - P.rest_length * math.sin(a)) / P.gravity)
    y_ref, vx_ref = polar_stride(P, Y0, V0, h, a, t_td)
    assert r.apex_height == pytest.approx(y_ref, abs=1e-8)
    assert r.apex_speed == pytest.approx(vx_ref, abs=1e-8)


def test_ground_reference_agrees_with_independent_integration():
    # Same second method, with the stiffness step at maximum compression written independently.
    e_sys = P.apex_energy(Y0, V0)
    for h in (-0.06, 0.03):
        r = stride(P, Y0, V0, h, PAPER_POLICY, "ground")
        assert r.ok
        y_ref, _ = polar_stride(P, Y0, V0, h, r.touchdown_angle, r.touchdown_time, "ground", e_sys)
        assert r.apex_height == pytest.approx(y_ref, abs=1e-8)


def test_policy_touchdown_agrees_with_brute_force_root():
    # Independent touchdown for the paper's polynomial: first sign change of the foot height on a 0.1 ms
    # grid, refined by brentq (xtol 1e-14 s).  Agreement to 1e-10 s (foot tolerance 1e-12 m / speed).
    for h in (0.05, 0.0, -0.1):
        ts = np.arange(0.0, 0.4, 1e-4)
        f = Y0 - 0.5 * P.gravity * ts**2 - P.rest_length * np.sin(PAPER_POLICY(ts)) - h
        i = int(np.flatnonzero(f <= 0)[0])
        fun = lambda t: Y0 - 0.5 * P.gravity * t * t - P.rest_length * math.sin(PAPER_POLICY(t)) - h  # noqa: E731
        t_ref = brentq(fun, ts[i - 1], ts[i], xtol=1e-14)
        r = stride(P, Y0, V0, h, PAPER_POLICY)
        assert r.touchdown_time == pytest.approx(t_ref, abs=1e-10)


@settings(max_examples=30, deadline=None)
@given(
    a0=st.floats(math.radians(55), math.radians(80)),
    rate=st.floats(math.radians(-50), math.radians(200)),
    h=st.floats(-0.15, 0.05),
)
def test_touchdown_of_retraction_policies_matches_brute_force(a0, rate, h):
    # Property: for a retraction alpha = a0 + w t the search returns the first root of the foot height,
    # found independently by a 0.1 ms scan plus brentq.  Agreement 1e-9 s.  Outcomes must match too.
    pol = RetractionPolicy(a0, rate)
    if Y0 - h <= P.rest_length * math.sin(a0):
        return  # foot in the ground at apex: an input error, tested elsewhere
    ts = np.arange(0.0, 1.0, 1e-4)
    f = Y0 - 0.5 * P.gravity * ts**2 - P.rest_length * np.sin(pol(ts)) - h
    past = pol(ts) >= math.pi / 2
    i_f = int(np.flatnonzero(f <= 0)[0])
    i_v = int(np.flatnonzero(past)[0]) if past.any() else ts.size
    r = stride(P, Y0, V0, h, pol)
    if i_v < i_f - 1:
        assert r.outcome == "fell" and "vertical" in r.reason
    elif i_f < i_v - 1:
        fun = lambda t: Y0 - 0.5 * P.gravity * t * t - P.rest_length * math.sin(pol(t)) - h  # noqa: E731
        t_ref = brentq(fun, ts[i_f - 1], ts[i_f], xtol=1e-14)
        assert r.touchdown_time == pytest.approx(t_ref, abs=1e-9)


def test_touchdown_search_does_not_skip_a_brief_crossing():
    # A policy that swings the foot down for ~4 ms only (a narrow dip): the foot crosses the ground and
    # comes back.  A fixed 10 ms grid would step over the dip; the certified search must find it.
    base, amp, tc, w = 1.20, 0.25, 0.105, 0.002

    def alpha(t):
        return base + amp * np.exp(-(((np.asarray(t) - tc) / w) ** 2))

    max_rate = amp * math.sqrt(2 / math.e) / w  # exact max |alpha'| of a Gaussian bump
    pol = as_policy(alpha, max_rate=max_rate)
    h = Y0 - 0.5 * P.gravity * tc**2 - P.rest_length * math.sin(base + 0.6 * amp)  # crossed inside the dip
    ts = np.arange(0.0, 0.5, 1e-2)
    coarse = Y0 - 0.5 * P.gravity * ts**2 - P.rest_length * np.sin(alpha(ts)) - h
    fine_t = np.arange(0.0, 0.5, 1e-6)
    fine = Y0 - 0.5 * P.gravity * fine_t**2 - P.rest_length * np.sin(alpha(fine_t)) - h
    t_first = fine_t[np.flatnonzero(fine <= 0)[0]]
    t_coarse = ts[np.flatnonzero(coarse <= 0)[0]]
    assert t_coarse > tc + 0.05  # the coarse grid indeed misses the dip (the test can fail)
    r = stride(P, Y0, V0, h, pol)
    assert abs(r.touchdown_time - t_first) <= 1e-6  # the fine-grid resolution


def test_paper_policy_fixed_point_on_flat_ground():
    # Sheet: the conservative SMM running the polynomial on flat ground returns to the same apex.
    # The bound is 1 mm; the polynomial's rounded coefficients leave ~0.04 mm.
    r = stride(P, Y0, V0, 0.0, PAPER_POLICY)
    assert r.ok
    assert abs(r.apex_height - Y0) < 1e-3
    assert abs(r.apex_speed - V0) < 1e-3


def test_ground_reference_restores_system_energy_relative_to_landing_ground():
    # After the stiffness step the apex energy relative to the landing ground is E_sys (to the solver
    # precision, 1e-9 relative); in the conserved model it differs by m g h.
    e_sys = P.apex_energy(Y0, V0)
    for h in (-0.05, -0.02, 0.03):
        rg = stride(P, Y0, V0, h, PAPER_POLICY, "ground")
        assert rg.ok
        assert P.apex_energy(rg.apex_height, rg.apex_speed, h) == pytest.approx(e_sys, rel=1e-9)
        assert rg.energy_change == pytest.approx(P.mass * P.gravity * h, rel=1e-9)
        rc = stride(P, Y0, V0, h, PAPER_POLICY, "conserved")
        assert P.apex_energy(rc.apex_height, rc.apex_speed, h) == pytest.approx(e_sys - P.mass * P.gravity * h, rel=1e-9)


def test_references_coincide_on_flat_ground():
    # With ground 0 the energy error is zero, the stiffness step is zero: the same stride (1e-12 m).
    a = stride(P, Y0, V0, 0.0, PAPER_POLICY, "conserved")
    b = stride(P, Y0, V0, 0.0, PAPER_POLICY, "ground")
    assert b.stiffness_extension == pytest.approx(P.stiffness, rel=1e-9)
    assert a.apex_height == pytest.approx(b.apex_height, abs=1e-12)


def test_outcomes_are_named():
    # fell: the paper's leg passes vertical at 0.2254 s, before touchdown on ground 0.3 m below
    r = stride(P, Y0, V0, -0.3, PAPER_POLICY)
    assert r.outcome == "fell" and "vertical" in r.reason
    # fell: a flat leg at 40 deg brakes the model to a stop before it passes over the foot
    r = stride(P, Y0, V0, 0.0, ConstantAnglePolicy(math.radians(40)))
    assert r.outcome == "fell" and "fell back" in r.reason
    # no_touchdown: a policy window that ends before the foot reaches the ground
    r = stride(P, Y0, V0, 0.0, RetractionPolicy(1.2, 0.0, t_end=0.05))
    assert r.outcome == "no_touchdown"
    # no_flight: a steep leg (86 deg) at this low speed lifts off with downward velocity
    r = stride(P, Y0, V0, 0.0, ConstantAnglePolicy(math.radians(86)))
    assert r.outcome == "no_flight" and r.takeoff_state.vy <= 0
    # fell in "ground": more energy to remove than the spring holds at maximum compression (a huge
    # drop with a high E_sys target is not needed: a small target energy is enough)
    r = stride(P, Y0, V0, -0.1, ConstantAnglePolicy(1.35), "ground", system_energy=100.0)
    assert r.outcome == "fell" and "energy" in r.reason
    # apex: success
    assert stride(P, Y0, V0, 0.0, PAPER_POLICY).outcome == "apex"


def test_com_reaching_the_ground_is_a_fall():
    # A very soft spring cannot hold the weight: the COM reaches the ground in stance.
    soft = SMMParams(60.0, 300.0, 1.0, 9.81)
    r = stride(soft, 1.1, 2.0, 0.0, ConstantAnglePolicy(1.3))
    assert r.outcome == "fell" and "ground" in r.reason


def test_bad_energy_reference():
    with pytest.raises(SMMParameterError, match="energy_reference"):
        stride(P, Y0, V0, 0.0, PAPER_POLICY, "world")
    with pytest.raises(SMMParameterError, match="system_energy"):
        stride(P, Y0, V0, 0.0, PAPER_POLICY, "conserved", system_energy=400.0)


def test_world_frame_of_the_result():
    # The returned apex is in the frame where the start ground is 0: a stride onto ground h in that
    # frame equals a stride from apex (y0 - h) onto ground 0, shifted by h (translation invariance).
    h = -0.05
    a = stride(P, Y0, V0, h, PAPER_POLICY)
    b = stride(P, Y0 - h, V0, 0.0, PAPER_POLICY)
    assert a.apex_height == pytest.approx(b.apex_height + h, abs=1e-12)
    assert a.takeoff_state.y == pytest.approx(b.takeoff_state.y + h, abs=1e-12)


def test_batch_agrees_with_exact_stride():
    # The vectorised RK4 engine against the tight solver (another integrator): 1e-8 m, the bound
    # for a second integration (measured ~3e-11 m at 300 steps per half period).
    rng = np.random.default_rng(7)
    n = 12
    hs = rng.uniform(-0.1, 0.04, n)
    for ref in ("conserved", "ground"):
        b = stride_batch(P, Y0, V0, hs, PAPER_POLICY, energy_reference=ref)
        for i, h in enumerate(hs):
            r = stride(P, Y0, V0, h, PAPER_POLICY, ref)
            assert b.outcome_names[i] == r.outcome
            if r.ok:
                assert b.apex_height[i] == pytest.approx(r.apex_height, abs=1e-8)
                assert b.apex_speed[i] == pytest.approx(r.apex_speed, abs=1e-8)
                assert b.touchdown_time[i] == pytest.approx(r.touchdown_time, abs=1e-12)
    angles = rng.uniform(1.2, 1.45, n)
    b = stride_batch(P, Y0, V0, 0.0, touchdown_angle=angles)
    for i, a in enumerate(angles):
        r = stride(P, Y0, V0, 0.0, ConstantAnglePolicy(a))
        assert b.outcome_names[i] == r.outcome
        if r.ok:
            assert b.apex_height[i] == pytest.approx(r.apex_height, abs=1e-8)
