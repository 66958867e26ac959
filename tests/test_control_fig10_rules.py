"""The controller rules the fig10 gait sets (docs/control.md, "The fig10 gait"): each alone against
something independent, their defaults (the paper's), the compiled tick's refusal, and a short closed
loop."""

from __future__ import annotations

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
    assert (q.stance.energy_gain, q.stance.stiffness_bounds, q.stance.trunk_kd) == (22.9, (0.4, 1.6), 80.0)
    assert (q.swing.clearance_rule, q.swing.foot_clearance) == ("ground", 0.202)
    assert q.sea == p.sea and q.contact == p.contact and q.distribution == p.distribution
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
                                ("energy", {"initial_offset": 75.0}, "initial_offset")):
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
