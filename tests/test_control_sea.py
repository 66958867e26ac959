"""The SEA torque loop of eq. (5) on the simulator's SEA actuator model."""

import math

import numpy as np
import pinocchio as pin
import pytest

from atrias_pin.control import StandingController
from atrias_pin.control.estimation import StateEstimator
from atrias_pin.control.params import load_control_params
from atrias_pin.control.sea import SeaTorqueLoop
from atrias_pin.interface import ACTUATORS, Command, Measurement
from atrias_pin.model import standing_configuration
from atrias_pin.sim import FlatTerrain, Plant, SeaActuators, load_sim_params, make_actuators

P = load_control_params()
NOISE = 2e-4  # rad, the preset's encoder noise


def test_gain_schedule_is_eq5_and_the_code_table():
    """With no kd floor (kd_min = 0) the schedule is the paper's eq. (5) and the code's table to
    1e-12; the preset's floor (ours) lifts kd to kd_min + (kd_max - kd_min) s."""
    paper = P.with_(sea={"kd_min": 0.0})
    loop = SeaTorqueLoop(paper)
    m = np.array([0.0, 40.0, 80.0, 120.0, 400.0])
    kp, kd = loop.gains(m)
    logistic = 1.0 / (1.0 + np.exp(80.0 - m))
    np.testing.assert_allclose(kp, 6.0 * logistic, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(kd, 0.1 * logistic, rtol=1e-12, atol=1e-300)
    assert kp[2] == pytest.approx(3.0) and kp[-1] == pytest.approx(6.0)
    table = SeaTorqueLoop(paper.with_(sea={"schedule": "table"}))
    kp, kd = table.gains(np.array([0.0, 65.0, 207.5, 350.0, 900.0]))
    np.testing.assert_allclose(kp, [0.3, 0.3, 3.15, 6.0, 6.0])
    np.testing.assert_allclose(kd, [0.0025, 0.0025, 0.05125, 0.1, 0.1])
    floor = P.sea.kd_min
    assert floor > 0.0
    kp_f, kd_f = SeaTorqueLoop(P).gains(m)
    np.testing.assert_allclose(kp_f, 6.0 * logistic, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(kd_f, floor + (0.1 - floor) * logistic, rtol=1e-12)


def _amplitude(t, y, f):
    B = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(B, y, rcond=None)
    return complex(c[0], c[1]), c[2]


def test_notch_only_while_unloaded_and_saturation():
    """A 27 Hz component of the command is removed (< -20 dB) while |tau_m| < tau_th and passes
    (within 1 %) when loaded; the output never exceeds the torque limit."""
    t = np.arange(0, 2.0, 1e-3)
    for measured, expect_pass in ((0.0, False), (200.0, True)):
        loop = SeaTorqueLoop(P.with_(sea={"kp_max": 0.0, "kd_max": 0.0, "kd_min": 0.0,
                                          "friction_coulomb": {n: 0.0 for n in ACTUATORS[:4]}}))
        out = np.array([loop.step(np.full(4, 10 * math.sin(2 * np.pi * 27 * tt)), np.full(4, measured),
                                  np.zeros(4))[0] for tt in t])
        amp = abs(_amplitude(t[t > 1.0], out[t > 1.0], 27.0)[0])
        assert (amp == pytest.approx(10.0, rel=0.01)) if expect_pass else (amp < 1.0), amp
    loop = SeaTorqueLoop(P, torque_limit=300.0)
    u = loop.step(np.array([1e4, -1e4, 0.0, 0.0]), np.array([100.0, -100.0, 0.0, 0.0]), np.zeros(4))
    assert np.max(np.abs(u)) <= 300.0 and u[0] == 300.0 and u[1] == -300.0


class ClampedSegment:
    """One SEA of the simulator (:class:`atrias_pin.sim.SeaActuators`: leaf spring, DC motor with
    its current loop, bus and current limit, gearbox friction) driving a segment clamped in place:
    a leg pressed against a rigid hard stop. The rotor (reflected inertia of the full model,
    3.75 kg m^2 plus its share of the links) is integrated with the plant's linearly implicit
    Euler step (M - dt D - dt^2 K) dv = dt (f + dt K v) at dt = 0.5 ms."""

    def __init__(self, robot, actuator="left_front", dt=5e-4):
        self.acts = SeaActuators(robot)
        self.n = ACTUATORS.index(actuator)
        a = self.acts
        self.rv, self.rq = a.rotor_v[self.n], a.rotor_q[self.n]
        self.sq = a.segment_q[self.n]
        q = standing_configuration(robot)
        M = pin.crba(robot.model, robot.data, q)
        Mr = robot.independent_matrix.T @ M @ robot.independent_matrix
        self.J = Mr[robot.independent_joints.index(f"left_motor_front"), robot.independent_joints.index("left_motor_front")]
        self.q = np.zeros(robot.model.nq)
        self.v = np.zeros(robot.model.nv)
        self.state = a.initial_state(self.q)
        self.dt = dt

    def spring_torque(self):
        return float(self.acts.k[self.n] * (self.q[self.rq] - self.q[self.sq]))

    def step(self, torque):
        c = np.zeros(len(ACTUATORS))
        c[self.n] = torque
        cmd = Command(c)
        tau, K, D = self.acts.forces(self.state, cmd, self.q, self.v, self.dt)
        k, d = K[self.rv, self.rv], D[self.rv, self.rv]
        dv = self.dt * (tau[self.rv] + self.dt * k * self.v[self.rv]) / (self.J - self.dt * d - self.dt**2 * k)
        self.acts.advance(self.state, cmd, self.q, self.v, self.dt)
        self.v[self.rv] += dv
        self.q[self.rq] += self.dt * self.v[self.rv]


def _track(robot, f, closed_loop, seed=0, offset=150.0, amp=40.0, duration=3.0):
    rig = ClampedSegment(robot)
    loop = SeaTorqueLoop(P)
    rng = np.random.default_rng(seed)
    prev = None
    rows = []
    for tick in range(int(duration * 1000)):
        t = tick * 1e-3
        desired = offset + amp * math.sin(2 * np.pi * f * t)
        th_m = rig.q[rig.rq] + rng.normal(0, NOISE)
        th_l = rig.q[rig.sq] + rng.normal(0, NOISE)
        measured = rig.acts.k[rig.n] * (th_m - th_l)
        speed = 0.0 if prev is None else (th_m - prev) / 1e-3  # unfiltered backward difference
        prev = th_m
        if closed_loop:
            u = loop.step(np.array([desired, 0, 0, 0]), np.array([measured, 0, 0, 0]),
                          np.array([speed, 0, 0, 0]))[0]
        else:
            u = desired
        for _ in range(2):
            rig.step(u)
        rows.append((t, desired, rig.spring_torque()))
    a = np.array(rows)
    sel = a[:, 0] > 1.0
    hd, _ = _amplitude(a[sel, 0], a[sel, 1], f)
    hm, mean = _amplitude(a[sel, 0], a[sel, 2], f)
    ratio = hm / hd
    rms = float(np.sqrt(np.mean((a[sel, 2] - a[sel, 1]) ** 2)))
    return abs(ratio), math.degrees(math.atan2(ratio.imag, ratio.real)), mean, rms


def test_loaded_loop_tracks_a_torque_sine_against_a_hard_stop(robot):
    """A 2 Hz sine of 40 N m about 150 N m (loaded: kp ~ 6) on a SEA pressing its segment against a
    rigid stop, with the preset's encoder noise. Measured (seed 0): gain 1.00, phase -2.7 deg,
    rms error 1.8 N m (5 Hz: 1.11, -1.4 deg, 3.4 N m; 10 Hz: 1.36, -10 deg, 11.6 N m, near the
    loaded loop's 14 Hz mode sqrt((1 + kp) k / J)). Asserted: gain within 5 % of 1, phase within 5 deg, mean within 2 N m,
    rms error below 4 N m; the open loop (command = tau*) is much worse there (the rotor on the leaf
    spring is a 5.4 Hz oscillator with 20-25 N m of gearbox friction): rms error above 10 N m."""
    gain, phase, mean, rms = _track(robot, 2.0, True)
    assert abs(gain - 1.0) < 0.05 and abs(phase) < 5.0, (gain, phase)
    assert abs(mean - 150.0) < 2.0 and rms < 4.0, (mean, rms)
    gain_ol, phase_ol, mean_ol, rms_ol = _track(robot, 2.0, False)
    assert rms_ol > 10.0 and rms_ol > 3 * rms, (gain_ol, phase_ol, rms_ol)


def test_loop_on_the_standing_robot_is_stable(robot):
    """On the full plant: the standing controller's segment torques as tau* through the loop for
    2 s (SEA actuators, paper-300, encoder noise). The legs are unloaded (|tau| ~ 40 N m < tau_th:
    kp ~ 0, the notch on), so the loop is feed-forward plus friction compensation; it must keep the
    robot standing (trunk within 5 deg, leg lengths within 3 cm of 0.9 m) and the spring torques
    within 15 N m of tau* on average (the friction band of the rotors)."""
    plant = Plant(robot, load_sim_params(), FlatTerrain(), make_actuators(robot, "sea"))
    state = plant.initial_state(standing_configuration(robot))
    rng = np.random.default_rng(1)
    ctrl, est, loop = StandingController(), StateEstimator(robot), SeaTorqueLoop(P)

    def measure():
        return Measurement(state.time, plant.encoders(state) + rng.normal(0, NOISE, 13))

    m = measure()
    ctrl.reset(m)
    est.reset(m)
    errs = []
    for _ in range(2000):
        m = measure()
        c = ctrl.step(m)
        e = est.update(m)
        u = loop.step(c.torques[:4], e.spring_torques, e.velocities[est.motor_ch])
        cmd = Command(np.concatenate([u, c.torques[4:]]))
        for _ in range(2):
            plant.step(state, cmd)
        q, v = plant.full(state)
        errs.append(plant.actuators.spring_torques(q, v) - c.torques[:4])
    assert abs(math.degrees(e.torso_pitch)) < 5.0
    for side in ("left", "right"):
        assert abs(e.legs[side].leg_length - 0.9) < 0.03
    assert np.max(np.abs(np.mean(errs[500:], axis=0))) < 15.0


def _sea_inputs(rng, n=4000):
    """A recorded-like random sequence for the loop: desired torques wandering over [-450, 450] N m
    (loaded and unloaded, past every node of the table and past the 300 N m limit), measured ones
    near them, motor velocities (+-25 rad/s), desired load accelerations (None on some ticks) and a
    known desired rate on some ticks."""
    t = np.arange(n) * 1e-3
    base = np.stack([450.0 * np.sin(2 * np.pi * f * t + ph) for f, ph in ((0.7, 0.0), (1.1, 1.0), (1.9, 2.0),
                                                                         (0.3, 3.0))], axis=1)
    rows = []
    for k in range(n):
        desired = base[k] + rng.normal(0, 20.0, 4)
        if k % 97 < 5:
            desired[rng.integers(4)] = rng.choice([1e4, -1e4])  # far past the limit
        if k % 211 < 7:
            desired[rng.integers(4)] = 0.0  # exactly zero
        measured = desired + rng.normal(0, 15.0, 4)
        speed = rng.normal(0, 25.0, 4)
        acc = None if k % 3 == 0 else rng.normal(0, 200.0, 4)
        rate = rng.normal(0, 500.0, 4) if k % 50 == 7 else None
        rows.append((desired, measured, speed, acc, rate))
    return rows


@pytest.mark.parametrize("sea", [{}, {"schedule": "table"}, {"schedule_on": "measured"},
                                 {"notch_when_unloaded": False, "kd_min": 0.0},
                                 {"schedule": "table", "schedule_on": "measured", "torque_threshold": 65.0}])
def test_compiled_sea_loop_equals_the_python_reference(monkeypatch, rng, sea):
    """The SEA loop's compiled kernel (SeaLoopCore) against the Python reference
    ($ATRIAS_CONTROL_BACKEND = python) over 4 s of random inputs (_sea_inputs: loaded and unloaded,
    so that the notch switch and both halves of the schedule act; with and without the load
    acceleration and a given desired rate; saturated), each schedule and switch, with a reset in
    the middle: the commands and every signal of ``last`` agree to 1e-10 (relative to 1 N m).
    The reference works on numpy arrays, the kernel per SEA on doubles (the same coefficient
    doubles, exp and tanh from numpy and libm): only round-off differs, a few ulps of the ~1e3 N m
    terms carried through the rate filters' poles (|p| < 1: not amplified), so 1e-10 holds with
    three orders of margin."""
    from conftest import require_compiled_core

    require_compiled_core()
    params = P.with_(sea=sea)
    comp = SeaTorqueLoop(params, torque_limit=300.0)
    assert comp.backend == "compiled"
    monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", "python")
    ref = SeaTorqueLoop(params, torque_limit=300.0)
    assert ref.backend == "python"
    rows = _sea_inputs(rng)
    worst = 0.0
    saturated = notched = loaded = 0
    for k, (desired, measured, speed, acc, rate) in enumerate(rows):
        if k == 2000:
            for loop in (comp, ref):
                loop.reset(desired, measured)
        a = comp.step(desired, measured, speed, load_acceleration=acc, desired_rate=rate)
        b = ref.step(desired, measured, speed, load_acceleration=acc, desired_rate=rate)
        assert set(comp.last) == set(ref.last)
        for key in ref.last:
            worst = max(worst, float(np.max(np.abs(comp.last[key] - ref.last[key]))))
        worst = max(worst, float(np.max(np.abs(a - b))))
        saturated += int(np.sum(np.abs(b) == 300.0))
        loaded += int(np.sum(np.abs(measured) >= params.sea.torque_threshold))
        notched += int(np.sum(np.abs(measured) < params.sea.torque_threshold))
    assert worst <= 1e-10, worst
    assert saturated > 100 and loaded > 1000 and notched > 1000, (saturated, loaded, notched)


def test_sea_loop_rejects_inputs_that_are_not_four_seas(monkeypatch):
    """Both backends raise ControlInputError (a ValueError) for inputs that are not one number per
    SEA, and accept lists."""
    from atrias_pin.control._compiled import ControlInputError

    for backend in ("auto", "python"):
        monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", backend)
        loop = SeaTorqueLoop(P)
        u = loop.step([10.0, 20.0, 30.0, 40.0], [0.0] * 4, [0.0] * 4, load_acceleration=[1.0] * 4)
        assert u.shape == (4,)
        for bad in ((np.zeros(3), np.zeros(4), np.zeros(4), None), (np.zeros(4), np.zeros(4), np.zeros(5), None),
                    (np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(2))):
            with pytest.raises(ControlInputError, match="expected 4"):
                loop.step(*bad[:3], load_acceleration=bad[3])
        with pytest.raises(ValueError):
            loop.reset(np.zeros(2), np.zeros(4))
