"""Analyses: return maps, Seyfarth 2003, terrain robustness, and the paper's policy examined."""

import math

import numpy as np
import pytest

from atrias_pin.smm import (
    PAPER_PARAMS,
    PAPER_POLICY,
    SEYFARTH_2003_PARAMS,
    ConstantAnglePolicy,
    RetractionPolicy,
    apex_error_over_ground,
    apex_sequence,
    SMMParameterError,
    SMMStateError,
    deadbeat_policy,
    profile_run,
    return_map,
    stride,
    strides_to_converge,
    terrain_run,
    tolerated_amplitude,
    tolerated_step,
)

P = PAPER_PARAMS
Y0, V0 = 1.057112, 1.5
E_SYS = P.apex_energy(Y0, V0)


def test_return_map_matches_exact_strides():
    # Batched grid against the tight solver (another integrator): 1e-8 m.
    ys = np.array([1.0, 1.05, 1.1])
    hs = np.array([-0.05, 0.0, 0.02])
    rm = return_map(P, PAPER_POLICY, ys, hs, system_energy=E_SYS)
    for i, y in enumerate(ys):
        v = P.apex_speed_for_energy(E_SYS, y)
        for j, h in enumerate(hs):
            r = stride(P, y, v, h, PAPER_POLICY)
            if r.ok:
                assert rm.next_apex_height[i, j] == pytest.approx(r.apex_height, abs=1e-8)
            else:
                assert np.isnan(rm.next_apex_height[i, j])


# ------------------------------------------------------------------ Seyfarth, Geyer & Herr 2003, Fig. 2
S = SEYFARTH_2003_PARAMS
E_S = S.apex_energy(1.0, 5.0)  # "system energy corresponds to 5 m/s at an apex height of 1 m"


def test_seyfarth_retraction_converges_in_two_strides():
    # Their Fig. 2C: from y0 = 1.25 m, retraction from 60 deg at 50 deg/s reaches steady state after two
    # steps.  Criterion: every later apex within 1 cm of the steady state (the figure's resolution).
    ys = apex_sequence(S, RetractionPolicy(math.radians(60), math.radians(50)), 1.25, 15, system_energy=E_S)
    assert strides_to_converge(ys, 0.01) <= 2
    assert abs(ys[-1] - ys[-2]) < 1e-6  # a true fixed point


def test_seyfarth_fixed_angle_needs_about_eight_strides():
    # Their Fig. 2B: without retraction about 8 steps.  The fixed angle is not given; the retraction's
    # own steady landing angle (66.45 deg here) has an *unstable* fixed point at this energy (the model
    # falls), so their run must use a nearby stable angle.  Between 67.6 and 67.8 deg we get 7-8 strides
    # (6 at 68 deg, 11 at 67.4 deg).  Criterion as above (1 cm).
    pol = RetractionPolicy(math.radians(60), math.radians(50))
    v = S.apex_speed_for_energy(E_S, 1.25)
    r = stride(S, 1.25, v, 0.0, pol)
    ys = apex_sequence(S, pol, 1.25, 12, system_energy=E_S)
    steady = stride(S, ys[-1], S.apex_speed_for_energy(E_S, ys[-1]), 0.0, pol).touchdown_angle
    assert math.degrees(steady) == pytest.approx(66.45, abs=0.05) and r.ok
    unstable = apex_sequence(S, ConstantAnglePolicy(steady), 1.25, 12, system_energy=E_S)
    assert np.any(np.isnan(unstable))  # the fixed angle at the same landing angle falls
    ys = apex_sequence(S, ConstantAnglePolicy(math.radians(67.7)), 1.25, 30, system_energy=E_S)
    n = strides_to_converge(ys, 0.01)
    assert 6 <= n <= 9


# ------------------------------------------------------------------ terrain robustness
def test_terrain_run_is_reproducible_with_a_seed():
    a = terrain_run(P, PAPER_POLICY, Y0, V0, 0.02, n_strides=8, seed=11, n_sequences=2)
    b = terrain_run(P, PAPER_POLICY, Y0, V0, 0.02, n_strides=8, seed=11, n_sequences=2)
    c = terrain_run(P, PAPER_POLICY, Y0, V0, 0.02, n_strides=8, seed=12, n_sequences=2)
    np.testing.assert_array_equal(a.grounds, b.grounds)
    np.testing.assert_array_equal(a.apex_heights, b.apex_heights)
    assert not np.array_equal(a.grounds, c.grounds)
    assert np.max(np.abs(a.grounds)) <= 0.02 * P.rest_length


def test_terrain_run_matches_chained_exact_strides():
    # Chaining strides by hand (frame shifts, E_sys kept) with the exact solver: same apexes to 1e-8 m.
    run = terrain_run(P, PAPER_POLICY, Y0, V0, 0.02, n_strides=5, seed=5, energy_reference="ground")
    y, v, cur = Y0, V0, 0.0
    for i, h in enumerate(run.grounds[0]):
        r = stride(P, y - cur, v, h - cur, PAPER_POLICY, "ground", system_energy=E_SYS)
        assert r.ok
        y, v, cur = r.apex_height + cur, r.apex_speed, h
        assert run.apex_heights[0, i + 1] == pytest.approx(y, abs=1e-8)


def test_tolerated_amplitude_brackets_the_threshold():
    lo, hi = tolerated_amplitude(
        P, PAPER_POLICY, Y0, V0, "ground", n_strides=15, n_sequences=2, seed=1, bracket=(0.0, 0.2),
        tol=0.005, return_bracket=True,
    )
    assert 0.0 < lo < hi <= lo + 0.005 + 1e-12
    assert terrain_run(P, PAPER_POLICY, Y0, V0, lo, 15, 1, "ground", 2).survived.all()
    assert not terrain_run(P, PAPER_POLICY, Y0, V0, hi, 15, 1, "ground", 2).survived.all()


def test_tolerated_step_down_of_the_paper_policy():
    # The paper's leg passes vertical at 0.2254 s: a step down deeper than
    # y0 - g t^2/2 - l0 sin(pi/2) = 1.057112 - 5.900428 * 0.2254^2 / 2 - 1.037112 = -0.130 m can never be
    # touched before the leg sweeps past vertical.  The tolerated step must be shallower (analytic bound).
    bound = (Y0 - 0.5 * P.gravity * 0.2254**2 - P.rest_length) / P.rest_length
    s = tolerated_step(P, PAPER_POLICY, Y0, V0, "conserved", direction=-1, n_after=3, tol=0.005)
    assert 0.0 < s <= -bound


# ------------------------------------------------------------------ the paper's policy examined
def test_paper_policy_is_not_ground_deadbeat():
    # Numbers reported in docs/smm.md: one stride onto ground -0.05 m misses the deadbeat target by
    # about 8.5 cm in both references; a synthesized policy misses it by < 1 mm.
    for ref in ("conserved", "ground"):
        err, _, _ = apex_error_over_ground(P, PAPER_POLICY, Y0, V0, [-0.05], ref)
        assert abs(err[0]) > 0.05
        db = deadbeat_policy(P, Y0, V0, (-0.1, 0.03), ref, n_ground=12)
        err_db, _, _ = apex_error_over_ground(P, db, Y0, V0, [-0.05], ref)
        assert abs(err_db[0]) < 1e-3


def _slope(policy):
    """d y_{i+1} / d y_i of the flat-ground apex return map at E_sys, central difference of +-1 mm
    with the exact solver (truncation ~1e-6, far below the differences tested)."""
    ys = []
    for dy in (-1e-3, 1e-3):
        y = Y0 + dy
        ys.append(stride(P, y, P.apex_speed_for_energy(E_SYS, y), 0.0, policy).apex_height)
    return (ys[1] - ys[0]) / 2e-3


def test_apex_return_map_slopes():
    # The paper's policy flattens the flat-ground return map (deadbeat for apex disturbances); the
    # ground-deadbeat policy is unstable for them (slope > 1), which is why its terrain runs fail from
    # round-off growth (docs/smm.md).  The fixed angle at the fixed point is unstable too.
    assert abs(_slope(PAPER_POLICY)) < 0.1
    db = deadbeat_policy(P, Y0, V0, (-0.1, 0.03), "conserved", n_ground=12)
    assert _slope(db) > 1.2
    fixed = ConstantAnglePolicy(stride(P, Y0, V0, 0.0, PAPER_POLICY).touchdown_angle)
    assert _slope(fixed) > 1.2


# ------------------------------------------------------------------ the policy at another energy
def test_paper_policy_stalls_below_its_energy_and_an_angle_offset_restores_the_apex():
    """The paper's polynomial is deadbeat at E_sys (444.8 J) only: at 415 J from its own apex the
    apex rises every stride (measured 1.057 -> 1.144 m in 10 strides, the speed 1.12 -> 0.49 m/s;
    the robot's tile falls do the same, docs/control.md). energy_angle_shift finds the constant
    offset that makes the apex a fixed point again: ~0 at E_sys (|d| < 1e-3 rad; measured 3.6e-4,
    E_SYS being the sheet's rounded energy), +0.065 rad at 415 J. Checked by the batched RK4 return
    map (another integrator than the stride's ODE solver the search used): the shifted policy returns
    to the apex within 1e-5 m, and it is stable (the slope of the return map has |slope| < 1)."""
    from atrias_pin.smm import ShiftedPolicy, energy_angle_shift

    low = 415.0
    h = apex_sequence(P, PAPER_POLICY, Y0, 10, apex_speed=P.apex_speed_for_energy(low, Y0))
    assert h[-1] - Y0 > 0.05
    d = energy_angle_shift(P, PAPER_POLICY, Y0, [low, E_SYS], bracket=(-0.05, 0.15))
    assert abs(d[1]) < 1e-3 and 0.05 < d[0] < 0.08
    shifted = ShiftedPolicy(PAPER_POLICY, d[0])
    ys = Y0 + np.array([-0.005, 0.0, 0.005])
    rm = return_map(P, shifted, ys, 0.0, system_energy=low)
    nxt = rm.next_apex_height[:, 0]
    assert abs(nxt[1] - Y0) < 1e-5
    assert abs((nxt[2] - nxt[0]) / 0.01) < 1.0
    # no offset for an energy that cannot reach the apex at all
    assert np.isnan(energy_angle_shift(P, PAPER_POLICY, Y0, [P.mass * P.gravity * Y0 - 1.0])[0])


def test_shifted_policy_adds_a_constant():
    from atrias_pin.smm import ShiftedPolicy, SMMPolicyError

    s = ShiftedPolicy(PAPER_POLICY, 0.1)
    t = np.linspace(0.0, 0.4, 9)
    np.testing.assert_allclose(s(t), PAPER_POLICY(t) + 0.1, atol=1e-15)
    np.testing.assert_allclose(s.rate(t), PAPER_POLICY.rate(t), atol=1e-15)
    assert s.time_window == PAPER_POLICY.time_window
    with pytest.raises(SMMPolicyError, match="offset"):
        ShiftedPolicy(PAPER_POLICY, float("nan"))


class _Steps:
    """A piecewise-constant ground: ``heights[i]`` from ``starts[i]`` on (0 before the first)."""

    def __init__(self, starts, heights):
        self.starts, self.heights = np.asarray(starts, float), np.asarray(heights, float)

    def height(self, x):
        i = np.searchsorted(self.starts, np.asarray(x, float), side="right") - 1
        out = np.where(i >= 0, self.heights[np.clip(i, 0, None)], 0.0)
        return out if np.ndim(x) else float(out)


def test_profile_run_on_flat_ground_holds_the_fixed_point_and_the_energy():
    """30 s on level ground from the paper's apex: every apex within 1e-6 m of the exact model's
    fixed point (1.057147 m; the polynomial's own, not the nominal 1.057112), the energy m (g y +
    v^2 / 2) constant to 1e-9 (the "conserved" reference), equal apex-to-apex advances (a fixed
    point), and as many strides as 30 s holds."""
    r = profile_run(PAPER_PARAMS, PAPER_POLICY, _Steps([0.0], [0.0]), 1.057112, 1.5, 30.0)
    assert r.completed and r.reason == "" and not r.risers.any()
    one = stride(PAPER_PARAMS, 1.057112, 1.5, 0.0, PAPER_POLICY)
    assert np.all(np.abs(r.apex_heights - one.apex_height) < 1e-6)
    m, g = PAPER_PARAMS.mass, PAPER_PARAMS.gravity
    e = m * (g * r.apex_heights + r.apex_speeds ** 2 / 2)
    assert np.ptp(e) / e[0] < 1e-9
    assert np.ptp(np.diff(r.apex_x)) < 1e-6
    assert len(r.apex_x) == math.ceil(30.0 / one.apex_time) and r.time >= 30.0


def test_profile_run_lands_where_the_foot_is():
    """A 2 cm step up at x = 3 m and down by 3 cm at 6 m: each stride landed on the height under its
    touchdown point, the first stride onto the step is the exact stride onto 2 cm from the apex
    before it (1e-12), and the apexes are those of :func:`stride` chained over the landed grounds."""
    terrain = _Steps([3.0, 6.0], [0.02, -0.03])
    r = profile_run(PAPER_PARAMS, PAPER_POLICY, terrain, 1.057112, 1.5, 10.0)
    assert r.completed
    np.testing.assert_array_equal(r.grounds, terrain.height(r.foot_x))
    assert set(np.round(r.grounds, 6)) == {0.0, 0.02, -0.03}
    y, v = 1.057112, 1.5
    for k in range(len(r.grounds)):
        s = stride(PAPER_PARAMS, y, v, float(r.grounds[k]), PAPER_POLICY)
        assert s.apex_height == pytest.approx(r.apex_heights[k], abs=1e-12)
        y, v = s.apex_height, s.apex_speed


def test_profile_run_flags_a_foot_that_crosses_a_riser():
    """The retracting foot moves backwards as it descends. A 5 cm block behind the point where the
    first stride's foot lands on level ground (its riser 2 mm ahead of that point): the foot
    reaches the riser below the block's top, so the stride lands on the level ground it was
    falling to, at the same point, and is flagged; on level ground nothing is flagged."""
    one = stride(PAPER_PARAMS, 1.057112, 1.5, 0.0, PAPER_POLICY)
    xf = one.touchdown_state[0] + PAPER_PARAMS.rest_length * math.cos(one.touchdown_angle)
    block = _Steps([-100.0, xf + 0.002], [0.05, 0.0])
    r = profile_run(PAPER_PARAMS, PAPER_POLICY, block, 1.057112, 1.5, 0.5)
    assert r.risers[0] and r.grounds[0] == 0.0
    assert r.foot_x[0] == pytest.approx(xf, abs=1e-12)
    flat = profile_run(PAPER_PARAMS, PAPER_POLICY, _Steps([0.0], [0.0]), 1.057112, 1.5, 0.5)
    assert not flat.risers.any()


def test_profile_run_reports_the_failing_stride():
    """Onto a 25 % l0 drop the paper's polynomial fails (its tolerated single step down is far
    smaller): the run says which outcome ended it, with a reason, and keeps the strides before."""
    r = profile_run(PAPER_PARAMS, PAPER_POLICY, _Steps([2.0], [-0.26]), 1.057112, 1.5, 10.0)
    assert not r.completed and r.status in ("fell", "no_flight", "no_touchdown") and r.reason
    assert len(r.apex_x) >= 2 and r.time < 10.0


def test_profile_run_ground_reference_restores_the_starting_energy():
    """In "ground" each stride restores E_sys over the ground it lands on: over a 3 cm step up at
    2 m, the strides are the exact strides with E_sys = the starting apex's energy over ground 0
    (1e-12), and the apexes above the step sit 3 cm higher in energy terms: m g (y - h) + m v^2 / 2
    equals E_sys at every apex (1e-9 relative)."""
    terrain = _Steps([2.0], [0.03])
    r = profile_run(PAPER_PARAMS, PAPER_POLICY, terrain, 1.057112, 1.5, 6.0, energy_reference="ground")
    e_sys = PAPER_PARAMS.apex_energy(1.057112, 1.5)
    y, v = 1.057112, 1.5
    for k in range(len(r.grounds)):
        s = stride(PAPER_PARAMS, y, v, float(r.grounds[k]), PAPER_POLICY, "ground", system_energy=e_sys)
        assert s.apex_height == pytest.approx(r.apex_heights[k], abs=1e-12)
        y, v = s.apex_height, s.apex_speed
    m, g = PAPER_PARAMS.mass, PAPER_PARAMS.gravity
    e = m * g * (r.apex_heights - r.grounds) + m * r.apex_speeds ** 2 / 2
    assert r.completed and 0.03 in r.grounds
    np.testing.assert_allclose(e, e_sys, rtol=1e-9)


def test_profile_run_bad_input():
    with pytest.raises(SMMParameterError, match="duration"):
        profile_run(PAPER_PARAMS, PAPER_POLICY, _Steps([0.0], [0.0]), 1.057112, 1.5, 0.0)
    with pytest.raises(SMMParameterError, match="terrain = 3.*height"):
        profile_run(PAPER_PARAMS, PAPER_POLICY, 3, 1.057112, 1.5, 1.0)
    with pytest.raises(SMMStateError, match="apex_speed"):
        profile_run(PAPER_PARAMS, PAPER_POLICY, _Steps([0.0], [0.0]), 1.057112, -1.0, 1.0)
