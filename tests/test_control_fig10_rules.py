"""The controller rules the fig10 gait sets (docs/control.md, "The fig10 gait"): each alone against
something independent, their defaults (the paper's), the compiled tick's refusal, and a short closed
loop."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from atrias_pin.control import load_control_params
from atrias_pin.control.estimation import flight_velocity, velocity_lag
from atrias_pin.control.filters import MovingAverage, VelocityEstimator
from atrias_pin.control.gaits import gait_control_params, stance_energy_integral
from atrias_pin.smm import gait


@pytest.fixture(scope="module")
def fig10():
    return gait("fig10")


def test_flight_velocity_removes_the_moving_averages_lag():
    """A ballistic flight sampled at 1 kHz through the estimator's own filters (backward difference,
    100 Hz two-pole low-pass, 100-sample moving average): with the lag of ``velocity_lag`` removed
    the averaged velocity is the true one now within 3 mm/s; as it is (the paper's take-off sample)
    its vertical part lags by g x 52 ms, 0.31 m/s at g_red (measured values in the messages)."""
    p = load_control_params()
    dt, g = p.timing.control_dt, 5.900428
    vel = VelocityEstimator(dt, p.filters.velocity_cutoff_hz)  # as the StateEstimator builds it
    avg = MovingAverage(int(round(p.filters.com_average_s / dt)))
    vx0, vy0 = 2.3, 1.6
    out = None
    for n in range(260):
        t = n * dt
        out = avg(vel(np.array([vx0 * t, vy0 * t - 0.5 * g * t * t])))
    t_now = 259 * dt
    true = np.array([vx0, vy0 - g * t_now])
    lag = velocity_lag(avg.samples, dt, p.filters.velocity_cutoff_hz, p.filters.velocity_zeta)
    assert lag == pytest.approx(0.0495 + 0.0005 + 2 * 0.707 / (2 * math.pi * 100.0))
    fixed = np.array(flight_velocity(out, lag, g))
    assert np.max(np.abs(fixed - true)) < 3e-3, (fixed, true)
    assert out[1] - true[1] > 0.29, (out, true)  # the event's average: 0.31 m/s high in vy


def test_deadbeat_energy_gain_returns_the_error_in_one_stance(fig10):
    """Eq. (2) with c = 1 / I (``stance_energy_integral``) on the point-mass stance of the gait (an
    ODE with k = k0 + c dE ldot, independent of the integral): the stance gains dE within 10 % for
    dE = +-10 J; the preset's c = 150 gains 6.5 times the error (eq. (2)'s loop gain at fig10)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    P = fig10.params
    m, k0, l0, g = P.mass, P.stiffness, P.rest_length, P.gravity
    I = stance_energy_integral(fig10)
    assert 1.0 / I == pytest.approx(22.9, rel=0.01)
    y0, v0, pol = fig10.apex_height, fig10.apex_speed, fig10.policy
    f = lambda t: y0 - 0.5 * g * t * t - l0 * math.sin(float(pol(t)))  # noqa: E731
    t_td = brentq(f, 0.15, 0.4)
    a = float(pol(t_td))
    s0 = [-l0 * math.cos(a), l0 * math.sin(a), v0, -g * t_td]

    def energy(s):
        x, y, vx, vy = s
        return m * (0.5 * (vx * vx + vy * vy) + g * y) + 0.5 * k0 * max(l0 - math.hypot(x, y), 0.0) ** 2

    def gain(c, dE):
        def rhs(_, s):
            x, y, vx, vy = s
            L = math.hypot(x, y)
            k = k0 + c * dE * (x * vx + y * vy) / L
            return [vx, vy, k * (l0 - L) * x / (L * m), k * (l0 - L) * y / (L * m) - g]

        ev = lambda _, s: math.hypot(s[0], s[1]) - l0 - 1e-9  # noqa: E731
        ev.terminal, ev.direction = True, 1
        r = solve_ivp(rhs, (0, 2), s0, events=ev, rtol=1e-10, atol=1e-12, max_step=1e-4)
        return energy(r.y[:, -1]) - energy(s0)

    for dE in (10.0, -10.0):
        assert gain(1.0 / I, dE) == pytest.approx(dE, rel=0.1)
    assert gain(150.0, 2.0) / 2.0 == pytest.approx(150.0 * I, rel=0.15)


def test_paper_defaults_and_the_gaits_rules(fig10):
    """The paper preset keeps the paper (the rules off); fig10's [control] table switches them on and
    nothing else of the preset changes; fig9 sets no rule."""
    p = load_control_params()
    e, s = p.energy, p.stance
    assert (e.takeoff_sample, e.landing_reference, e.initial_offset) == ("event", False, 0.0)
    assert (s.energy_gain, s.stiffness_bounds, s.trunk_kd, s.impact_rest_length) == (150.0, (0.7, 1.3), 35.0, 0.02)
    q = gait_control_params(p, fig10)
    assert (q.energy.takeoff_sample, q.energy.landing_reference, q.energy.initial_offset) == ("flight", True, 75.0)
    assert (q.stance.energy_gain, q.stance.stiffness_bounds) == (22.9, (0.4, 1.6))
    assert (q.stance.trunk_kp, q.stance.trunk_kd, p.stance.trunk_kp) == (600.0, 60.0, 300.0)
    assert (q.swing.speed_correction, p.swing.speed_correction) == (0.2, 0.0)
    assert (q.swing.clearance_rule, q.swing.foot_clearance, q.swing.target_pitch_rate) == ("ground", 0.202, "measured")
    assert (q.contact.touchdown_fraction, q.energy.integral_limit) == (0.4, 150.0)
    assert (q.swing.plan_end, q.swing.min_time_to_apex) == ("policy", 0.15)
    assert (p.swing.target_pitch_rate, p.contact.touchdown_fraction, p.energy.integral_limit) == ("fixed", 0.2, 100.0)
    assert q.contact == dataclasses.replace(p.contact, touchdown_fraction=0.4)
    assert q.sea == p.sea and q.distribution == p.distribution
    assert gait("fig9").control == {}
    r = gait_control_params(p, gait("fig9"))
    assert r.energy.takeoff_sample == "event" and r.stance.energy_gain == 150.0


def test_compiled_tick_reports_the_rules_unsupported():
    from atrias_pin.control import compiled_tick as ct
    from atrias_pin.smm import PAPER_POLICY

    base = load_control_params()
    ctrl = SimpleNamespace(mode="run", actuators="sea", policy=PAPER_POLICY, params=base)
    assert ct.unsupported_reason(ctrl) is None
    for table, change, word in (("energy", {"takeoff_sample": "flight"}, "takeoff_sample"),
                                ("energy", {"landing_reference": True}, "landing_reference"),
                                ("energy", {"initial_offset": 75.0}, "initial_offset"),
                                ("swing", {"target_pitch_rate": "measured"}, "target_pitch_rate"),
                                ("swing", {"plan_end": "policy"}, "plan_end"),
                                ("swing", {"touchdown_rate_match": 0.5}, "touchdown_rate_match"),
                                ("swing", {"speed_correction": 0.2}, "speed_correction")):
        ctrl.params = base.with_(**{table: change})
        assert word in (ct.unsupported_reason(ctrl) or ""), change


def test_flight_sample_reads_the_true_take_off_energy(robot, tmp_path, fig10):
    """Closed loop (fig10 gait, flat, 700 N m, flying start, 2.6 s, SEA, sensor noise): at the
    take-off event the 100 ms average reads the energy 15-80 J under the plant's (the same point
    mass, m (v^2/2 + g_red y) over the take-off ground, the plant's COM); the flight sample of
    ``energy.takeoff_sample = "flight"`` within 5 J of it (measured values in the messages)."""
    import pandas as pd

    from atrias_pin.control import RunningController
    from atrias_pin.resolve import start_state
    from atrias_pin.sim import make_actuators, simulate

    # the landing reference off: the logged energy then changes at the two samples only
    params = gait_control_params(load_control_params(), fig10).with_(energy={"landing_reference": False})
    ctrl = RunningController(robot, params=params, policy=fig10.policy, mode="run", actuators="sea",
                             torque_limit=700.0, start="running", compiled_tick=False)
    q0, v0 = start_state(robot, "running", 0.0, fig10)
    simulate(robot, ctrl, "flat", duration=2.6, actuators=make_actuators(robot, "sea", "upgrade-700"),
             initial_configuration=q0, initial_velocity=v0, out_dir=tmp_path / "run")
    log = pd.read_parquet(tmp_path / "run" / "log.parquet")
    E = log["ctrl.energy"].to_numpy()
    changes = np.flatnonzero(np.diff(E) != 0) + 1
    m, g = params.energy.mass, params.energy.gravity
    true = m * (0.5 * (log.com_vx ** 2 + log.com_vz ** 2) + g * log.com_z).to_numpy()
    # the samples alternate: the event's (a take-off), then 130 ms later the flight's
    event = [(E[i], true[i]) for i in changes[0::2]]
    flight = [(E[i], true[i]) for i in changes[1::2]]
    assert len(event) >= 2 and len(flight) >= 2, changes
    assert all(15.0 < t - e < 80.0 for e, t in event), event
    assert all(abs(t - e) < 5.0 for e, t in flight), flight


def test_target_pitch_rate_is_the_derivative_of_the_relative_target():
    """``swing.target_pitch_rate = "measured"``: the hip-angle target phi* = gamma*(alpha(t)) - theta(t)
    of the primary after the apex, with alpha(t) and theta(t) both moving, has the rate
    d phi*/dt = gamma*' alphadot - thetadot; the rule's rate equals a central difference of phi*(t)
    (independent of the closed form) within 1e-6 rad/s. ``"fixed"`` (the paper default) leaves out
    -thetadot: there it is off by the pitch rate itself (0.6 rad/s here)."""
    from atrias_pin.control.running import RunningController
    from atrias_pin.control.swing import alpha_leg_rates

    base = load_control_params()
    a0, ad, add = 1.25, 0.8, -2.0          # alpha*(t), rad and its rates
    th0, thd = 0.12, 0.6                   # trunk pitch, rad and rad/s
    off = np.array([0.02, 0.105])          # COM relative to the hip (m)

    def estimate(theta):
        leg = SimpleNamespace(com_offset=off, lever=1.0)
        return SimpleNamespace(torso_pitch=theta, torso_pitch_rate=thd, legs={"left": leg})

    def phi_at(t, p):  # phi* at time t with alpha and theta both moving (angles unwrapped near pi)
        a = a0 + ad * t + 0.5 * add * t * t
        _, (phi, _, _) = alpha_leg_rates(a, 0.0, 0.0, th0 + thd * t, p.swing, p.stance.rest_length,
                                         com_offset=off, foot_radius=0.0)
        return phi

    h = 1e-5
    for mode, expected_offset in (("measured", 0.0), ("fixed", thd)):
        p = base.with_(swing={"target_pitch_rate": mode})
        fake = SimpleNamespace(params=p, foot_radius=0.0)
        _, (phi, phid, _) = RunningController._leg_rates(fake, "left", estimate(th0), a0, ad, add)
        numeric = (phi_at(h, p) - phi_at(-h, p)) / (2 * h)
        assert phi == pytest.approx(phi_at(0.0, p), abs=1e-12)
        assert phid - numeric == pytest.approx(expected_offset, abs=1e-6), (mode, phid, numeric)
    assert base.swing.target_pitch_rate == "fixed"


def test_touchdown_threshold_of_the_fig10_gait(fig10):
    """The fig10 gait's F_th1 = 0.4 W: the contact machine (Fig. 8) fed the in-flight false load of a
    swinging leg (its estimated GRF from the spring torques: p99 121-158 N, peaks to 540 N on the
    fig10 gait, flat, seed 0) stays in flight for 200 N, which the paper's 0.2 W (118.4 N =
    0.2 x 592.2 N, a hand computation) reads as a touchdown; a real touchdown (600-1100 N within
    a few ms) is taken by both."""
    from atrias_pin.control.contact import ContactPhase, ContactStateMachine

    p = load_control_params()
    q = gait_control_params(p, fig10)
    assert p.contact.touchdown_force == pytest.approx(0.2 * 592.2188)
    assert q.contact.touchdown_force == pytest.approx(0.4 * 592.2188)
    for params, false_load_taken in ((p.contact, True), (q.contact, False)):
        m = ContactStateMachine(params, "left")
        assert (m.update(0.0, 200.0, 0.9, 0.0) is ContactPhase.TOUCHDOWN) is false_load_taken
        m = ContactStateMachine(params, "left")
        assert m.update(0.0, 600.0, 0.9, -1.9) is ContactPhase.TOUCHDOWN


def test_plan_end_policy_joins_the_policy_where_it_is():
    """``swing.plan_end``: the primary's cubic from take-off, planned 0.05 s before the apex with
    ``min_time_to_apex`` = 0.15 s, lasts 0.15 s and so ends 0.10 s after the apex. With "policy"
    its end state is alpha*(0.10 s) and its rates (a hand-set alpha*(t) = a0 + ad t + add t^2 / 2:
    1.25 + 0.08 - 0.01 = 1.32 rad, rate 0.8 - 0.2 = 0.6 rad/s, through ``alpha_leg_rates``); with
    "apex" (the paper default) it is alpha*(0) = 1.25 rad and its rates, as before (to 1e-12)."""
    from atrias_pin.control.running import RunningController
    from atrias_pin.control.swing import alpha_leg_rates

    base = load_control_params()
    a0, ad, add = 1.25, 0.8, -2.0
    off = np.array([0.02, 0.105])
    leg = SimpleNamespace(com_offset=off, lever=1.0)
    e = SimpleNamespace(torso_pitch=0.05, torso_pitch_rate=0.0, legs={"left": leg})
    t, apex = 3.0, 3.05
    for mode, tp in (("policy", 0.10), ("apex", 0.0)):
        p = base.with_(swing={"plan_end": mode, "min_time_to_apex": 0.15})
        fake = SimpleNamespace(params=p, foot_radius=0.0, apex_time=apex,
                               _alpha=lambda s: (a0 + ad * s + 0.5 * add * s * s, ad + add * s, add))
        fake._leg_rates = lambda side, est, a, r, rr, f=fake: RunningController._leg_rates(f, side, est, a, r, rr)
        fake._apex_target = lambda side, est, f=fake: RunningController._apex_target(f, side, est)
        ta, L, Ld, phi, phid = RunningController._plan_end(fake, "left", e, t)
        assert ta == pytest.approx(0.15, abs=1e-12)
        a = a0 + ad * tp + 0.5 * add * tp * tp
        assert a == pytest.approx({"policy": 1.32, "apex": 1.25}[mode], abs=1e-12)
        (L2, Ld2, _), (phi2, phid2, _) = alpha_leg_rates(a, ad + add * tp, add, 0.05, p.swing,
                                                         p.stance.rest_length, com_offset=off)
        assert (L, Ld, phi, phid) == pytest.approx((L2, Ld2, phi2, phid2), abs=1e-12), mode
    assert base.swing.plan_end == "apex" and base.swing.min_time_to_apex == 0.1


def test_touchdown_match_offset_along_a_ballistic_fall():
    """``swing.touchdown_rate_match`` alone (swing.touchdown_match_offset). Along a ballistic fall
    h(t) = h0 + vy0 t - g t^2 / 2 the time to the take-off ground tau decreases at exactly 1 s/s, so
    the rate and acceleration the rule returns must be the central differences (step 1e-5 s) of its
    own offset along that fall (tolerances 1e-6 m/s and 1e-3 m/s^2: the differences' truncation
    and round-off); the offset against the closed form with tau from numpy's roots of h(t) = 0
    (1e-12 m); at tau = T zero with zero rate, at the take-off ground the rate m ldot (the stance's
    first rate times m); below it the exponential tail to -a T / 2 - d; never an extension; off
    (0) when rising, when the leg would extend, or with m = 0."""
    from atrias_pin.control.swing import touchdown_match_offset

    g, m, T, ldot, floor = 5.900428, 0.6, 0.1, -1.7, -0.03
    h0, vy0 = 0.12, -1.2
    a, d = m * -ldot, -floor

    def off(t):
        h, vy = h0 + vy0 * t - 0.5 * g * t * t, vy0 - g * t
        return touchdown_match_offset(h, vy, ldot, m, T, g, floor)

    t_td = max(np.roots([-0.5 * g, vy0, h0]).real)  # h(t_td) = 0, independently of the rule's formula
    dt = 1e-5
    for tau in (0.09, 0.06, 0.03, 0.01, -0.01, -0.03, -0.08):
        t = t_td - tau
        o, od, odd = off(t)
        closed = -a * (T - tau) ** 2 / (2 * T) if tau >= 0 else -a * T / 2 - d * (1 - math.exp(a * tau / d))
        assert o == pytest.approx(closed, abs=1e-12) and o <= 0.0
        assert od == pytest.approx((off(t + dt)[0] - off(t - dt)[0]) / (2 * dt), abs=1e-6)
        assert odd == pytest.approx((off(t + dt)[0] - 2 * o + off(t - dt)[0]) / dt**2, abs=1e-3)
    o, od, _ = off(t_td - T + 1e-9)
    assert abs(o) < 1e-9 and abs(od) < 1e-6  # enters smoothly at tau = T
    o, od, _ = off(t_td)
    assert o == pytest.approx(-a * T / 2, abs=1e-9) and od == pytest.approx(m * ldot, abs=1e-6)
    assert off(t_td - 0.2) == (0.0, 0.0, 0.0)  # tau > T
    assert off(t_td + 2.0)[0] == pytest.approx(-a * T / 2 - d, abs=1e-9)  # the tail's limit
    assert touchdown_match_offset(0.0, -1.0, ldot, m, T, g, 0.0)[1] == pytest.approx(m * ldot)
    assert touchdown_match_offset(-0.05, -1.0, ldot, m, T, g, 0.0) == (-a * T / 2, 0.0, 0.0)  # d = 0
    assert touchdown_match_offset(0.02, +0.3, ldot, m, T, g) == (0.0, 0.0, 0.0)  # rising
    assert touchdown_match_offset(0.02, -1.0, +0.4, m, T, g) == (0.0, 0.0, 0.0)  # the leg would extend
    assert touchdown_match_offset(0.02, -1.0, ldot, 0.0, T, g) == (0.0, 0.0, 0.0)  # off
    assert load_control_params().swing.touchdown_rate_match == 0.0  # the paper preset: off


def test_speed_correction_turns_the_member_by_the_speed_error(fig10):
    """``swing.speed_correction`` k: a family's member for an apex y m above the take-off ground at
    v m/s is turned by -k (v - v_m), v_m = sqrt(2 (E_sys / m - g y)) with the gait's own numbers
    (E_sys from its 1.146 m, 2.467 m/s target, computed here from m, g_red and those two numbers,
    not from the family), clamped to the limit; at the gait's own apex and speed the turn is zero,
    with k = 0 (the paper) it is the member itself, and a single policy is never turned. Angles to
    1e-12 rad (one subtraction and a square root apart)."""
    from atrias_pin.control.stages import member_speed, stride_policy
    from atrias_pin.smm import PAPER_POLICY, policy_for_apex

    fam = fig10.policy
    m, g = 60.412, 5.900428
    e_sys = m * (g * 1.146 + 0.5 * 2.467**2)
    assert math.isclose(member_speed(fam, 1.146), 2.467, abs_tol=1e-12)
    base = load_control_params().swing
    on = dataclasses.replace(base, speed_correction=0.2, speed_correction_limit=0.35)
    t = np.linspace(0.0, 0.3, 7)
    for y, v in ((1.10, 1.9), (1.20, 2.8), (1.146, 2.467), (1.30, 0.2)):
        member = policy_for_apex(fam, y, v)
        v_m = math.sqrt(2.0 * (e_sys / m - g * y))
        d = min(max(-0.2 * (v - v_m), -0.35), 0.35)
        got = stride_policy(fam, y, v, on)
        np.testing.assert_allclose(got(t) - member(t), d, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.rate(t), member.rate(t), rtol=0, atol=0)
        np.testing.assert_allclose(got.acceleration(t), member.acceleration(t), rtol=0, atol=0)
        np.testing.assert_allclose(stride_policy(fam, y, v, base)(t), member(t), rtol=0, atol=0)
    # (1.30, 0.2): v_m 2.07 m/s, -0.2 (0.2 - 2.07) = +0.37 rad: held at the 0.35 rad limit
    assert math.isclose(stride_policy(fam, 1.30, 0.2, on)(0.1) - policy_for_apex(fam, 1.30)(0.1), 0.35)
    # above the members' range the member (and its speed) is the highest one's
    top = float(fam.member_apex[-1])
    assert math.isclose(member_speed(fam, top + 0.2), math.sqrt(2.0 * (e_sys / m - g * top)), rel_tol=1e-12)
    assert stride_policy(PAPER_POLICY, 1.0, 0.5, on) is PAPER_POLICY
