"""Actuators: series-elastic leg actuators, DC-motor electrics and amplifiers, gearbox friction,
torque limits; against analytic results, an ODE solver, and in full-plant runs.

Full-plant tests (the ``backend`` fixture of conftest.py) and the current-integration tests
(``impl``) run on both the Python reference and the compiled core; the test-stand tests (``Bench``)
drive SeaActuators' Python laws, whose ports the compiled core's tests compare directly."""

import json
import math

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from conftest import require_compiled_core
from atrias_pin.control import StandingController
from atrias_pin.interface import ACTUATORS, Command
from atrias_pin.model import standing_configuration
from atrias_pin.model.params import load_preset_dict
from atrias_pin.model.robot import SEA_ACTUATORS
from atrias_pin.sim import (ActuatorModeError, ActuatorParameterError, CurrentLimitError, FlatTerrain,
                            IdealSources, Plant, PlantError, SeaActuators, TorqueLimitPresetError,
                            actuator_params_from_dict, available_torque_limits, drive_current,
                            load_actuator_params, load_sim_params, make_actuators, simulate)
from atrias_pin.sim.plant import (IdealActuators, evaluation_point, position_update,
                                   velocity_increment)

PARAMS = load_actuator_params("paper", "paper-300")
NO_FRICTION = PARAMS.with_(friction={"breakaway_torque": 0.0, "coulomb_torque": 0.0, "viscous": 0.0})


@pytest.fixture(scope="module")
def inertias(robot):
    """(J_m, J_l) of each SEA: the plant's reduced mass matrix at standing, everything else held."""
    q = standing_configuration(robot)
    A = robot.independent_matrix
    M = pin.crba(robot.model, robot.data, q)
    M = np.triu(M) + np.triu(M, 1).T
    Mr = A.T @ M @ A
    ind = robot.independent_joints
    return {a: (Mr[ind.index(m), ind.index(m)], Mr[ind.index(s), ind.index(s)])
            for a, (m, s) in SEA_ACTUATORS.items()}


class Bench:
    """One sagittal actuator on a test stand: its rotor (J_m) and segment (J_l) with either clamped,
    driven by :class:`SeaActuators` (forces, K, D, advance) through the plant's own time-stepping
    functions (``integrator``: the plant's schemes, default the plant default ``midpoint``)."""

    def __init__(self, robot, params, inertias, free=("rotor", "segment"), actuator="left_front",
                 dt=5e-4, integrator="midpoint"):
        self.acts = SeaActuators(robot, params)
        self.n = ACTUATORS.index(actuator)
        a = self.acts
        self.iv = {"rotor": a.rotor_v[self.n], "segment": a.segment_v[self.n]}
        self.iq = {"rotor": a.rotor_q[self.n], "segment": a.segment_q[self.n]}
        J = dict(zip(("rotor", "segment"), inertias[actuator]))
        self.J = J
        self.fv = np.array([self.iv[f] for f in free], dtype=int)
        self.fq = np.array([self.iq[f] for f in free], dtype=int)
        self.M = np.diag([J[f] for f in free])
        self.q = np.zeros(robot.model.nq)
        self.v = np.zeros(robot.model.nv)
        self.state = a.initial_state(self.q)
        self.dt = dt
        self.integrator = integrator
        self.t = 0.0

    def step(self, torque):
        c = np.zeros(len(ACTUATORS))
        c[self.n] = torque
        cmd = Command(c)
        dt, scheme = self.dt, self.integrator
        q0 = self.q.copy()
        if len(self.fv):
            self.q[self.fq] = evaluation_point(scheme, q0[self.fq], self.v[self.fv], dt)
        tau, K, D = self.acts.forces(self.state, cmd, self.q, self.v, dt)
        self.tau = tau
        if len(self.fv):
            Kf, Df = K[np.ix_(self.fv, self.fv)], D[np.ix_(self.fv, self.fv)]
            dv = velocity_increment(scheme, self.M, tau[self.fv], Kf, Df, self.v[self.fv], dt)
        self.acts.advance(self.state, cmd, self.q, self.v, dt)
        if len(self.fv):
            self.v[self.fv] += dv
            self.q[self.fq] = position_update(scheme, self.q[self.fq], self.v[self.fv], dt)
        self.t += dt

    def spring(self):
        return float(self.acts.spring_torques(self.q, self.v)[self.n])

    def speed(self, part="rotor"):
        return float(self.v[self.iv[part]])


def _frequency(t, x):
    """Mean frequency (Hz) from the interpolated zero crossings of x - mean(x)."""
    x = np.asarray(x) - np.mean(x)
    s = np.sign(x)
    k = np.where(s[:-1] * s[1:] < 0)[0]
    tc = t[k] - x[k] * (t[k + 1] - t[k]) / (x[k + 1] - x[k])
    return 1.0 / (2.0 * np.mean(np.diff(tc)))


# ------------------------------------------------------------------------------ spring resonances
@pytest.mark.parametrize("free, duration", [(("rotor",), 2.0), (("segment",), 0.3),
                                            (("rotor", "segment"), 0.3)])
def test_ring_frequencies_match_analytic(robot, inertias, free, duration):
    """Segment clamped: the rotor rings at sqrt(k / J_m) (5.40 Hz); rotor clamped: the segment at
    sqrt(k / J_l) (25.4 Hz for left_front); both free: sqrt(k (1/J_m + 1/J_l)). Within 1 % at the
    plant's dt = 0.5 ms with its default midpoint scheme (its frequency error is about (w dt)^2 / 12
    = 0.02 % at 25 Hz; measured 0.08 % at most: the crossing-time estimate's own error)."""
    b = Bench(robot, NO_FRICTION, inertias, free=free)
    b.q[b.fq[0]] = 0.01 if free[0] == "rotor" else -0.01
    t, x = [], []
    for _ in range(int(round(duration / b.dt))):
        b.step(0.0)
        t.append(b.t)
        x.append(b.spring())
    k = PARAMS.sea.stiffness["left_front"]
    Jm, Jl = b.J["rotor"], b.J["segment"]
    analytic = {("rotor",): math.sqrt(k / Jm), ("segment",): math.sqrt(k / Jl),
                ("rotor", "segment"): math.sqrt(k * (1 / Jm + 1 / Jl))}[free] / (2 * math.pi)
    measured = _frequency(np.array(t), x)
    assert measured == pytest.approx(analytic, rel=0.01), (measured, analytic)
    if free == ("rotor",):
        assert analytic == pytest.approx(5.40, abs=0.01)


def test_leaf_spring_resonance_near_the_measured_27_hz(inertias):
    """The sheet's 27 Hz notch is the leaf spring on the segment: J_l = k / (2 pi 27)^2 = 0.150;
    the authors' j_segments are 0.145 / 0.155. Our model's segments (with the parallelogram links
    they carry): front 0.170, back 0.131 kg m^2 -> 25.4 and 29.1 Hz, within 10 % of 27 Hz."""
    for act, (Jm, Jl) in inertias.items():
        f = math.sqrt(PARAMS.sea.stiffness[act] / Jl) / (2 * math.pi)
        assert 24.0 < f < 30.0, (act, Jl, f)
        assert Jm == pytest.approx(3.75, rel=1e-12)


def test_plant_spring_stiffness_through_the_minimal_coordinates(robot, inertias):
    """The constant K the plant treats implicitly: the reduced K_r = A^T K A with M_r gives the
    analytic frequencies for each actuator (clamping = keeping the other coordinates fixed)."""
    acts = SeaActuators(robot)
    A = robot.independent_matrix
    Kr = A.T @ acts.K @ A
    ind = robot.independent_joints
    for act, (mot, seg) in SEA_ACTUATORS.items():
        k = PARAMS.sea.stiffness[act]
        Jm, Jl = inertias[act]
        i, j = ind.index(mot), ind.index(seg)
        assert -Kr[i, i] == pytest.approx(k) and -Kr[j, j] == pytest.approx(k)
        assert Kr[i, j] == pytest.approx(k) and Kr[j, i] == pytest.approx(k)
        sub = np.array([[Kr[i, i], Kr[i, j]], [Kr[j, i], Kr[j, j]]])
        w2 = np.sort(np.linalg.eigvals(np.linalg.solve(np.diag([Jm, Jl]), -sub)).real)
        assert math.sqrt(w2[1]) == pytest.approx(math.sqrt(k * (1 / Jm + 1 / Jl)), rel=1e-9)
        assert abs(w2[0]) < 1e-9
    held = [ind.index(n) for n in ("boom_yaw", "boom_roll", "torso_pitch", "left_hip_abduction",
                                   "right_hip_abduction")]
    assert np.all(Kr[held] == 0) and np.all(Kr[:, held] == 0)  # the springs are internal to the legs


# ------------------------------------------------------------------------------ motor and amplifier
@pytest.mark.parametrize("limit", ["paper-300", "upgrade-700"])
def test_stall_torque_is_the_current_limit(robot, inertias, limit):
    """Rotor held (stall), command beyond the limit: the output torque is I_max Kt N eta (the bus
    could drive V/R = 962 A, so min(V/R, I_max) = I_max): 300 and 700 N m, within 0.5 %."""
    p = load_actuator_params("paper", limit)
    b = Bench(robot, p, inertias, free=("segment",))
    for _ in range(40):
        b.step(3.0 * p.sagittal_torque_limit)
    out = b.tau[b.iv["rotor"]] + b.spring()  # motor torque on the rotor (the spring's share removed)
    expected = min(p.amplifier.bus_voltage / p.sagittal_motor.resistance, p.limit.sagittal_current) \
        * p.sagittal_torque_per_amp
    assert out == pytest.approx(expected, rel=5e-3)
    assert expected == pytest.approx({"paper-300": 300.0, "upgrade-700": 700.0}[limit])


@pytest.mark.parametrize("volts", [1.5, 20.0])
def test_stall_torque_voltage_drive(robot, inertias, volts):
    """Open-loop voltage drive at stall: i = min(V/R, I_max). 1.5 V gives 28.8 A (voltage-limited);
    20 V would give 385 A and the limiter holds 58.3 A."""
    p = PARAMS.with_(amplifier={"mode": "voltage"})
    b = Bench(robot, p, inertias, free=("segment",))
    demand = volts / p.sagittal_motor.resistance * p.sagittal_torque_per_amp
    for _ in range(60):  # 30 ms = 15 L/R
        b.step(demand)
    out = b.tau[b.iv["rotor"]] + b.spring()
    expected = min(volts / p.sagittal_motor.resistance, p.limit.sagittal_current) * p.sagittal_torque_per_amp
    assert out == pytest.approx(expected, rel=5e-3)


@pytest.mark.parametrize("dt", [5e-4, 1e-3])
def test_no_load_speed(robot, inertias, dt):
    """Nothing holds the segment; full command: the back-EMF limits the speed at V / (Kb N) = 8.264
    rad/s at the joint (within 1 %; friction costs 0.4 %: its 3.9 A drop R i across the winding).
    At dt = 1 ms as well: the electrics do not shrink the stable step."""
    b = Bench(robot, PARAMS, inertias, free=("rotor", "segment"), dt=dt)
    for _ in range(int(round(0.4 / dt))):
        b.step(3.0 * PARAMS.sagittal_torque_limit)
    expected = PARAMS.amplifier.bus_voltage / (PARAMS.sagittal_motor.back_emf_constant
                                               * PARAMS.sagittal_gear_ratio)
    assert expected == pytest.approx(8.264, abs=1e-3)
    assert b.speed() == pytest.approx(expected, rel=0.01)
    assert b.speed() < expected
    assert b.state["voltage"][b.n] == pytest.approx(PARAMS.amplifier.bus_voltage)  # bus-saturated
    nf = Bench(robot, NO_FRICTION, inertias, free=("rotor", "segment"), dt=dt)
    for _ in range(int(round(0.4 / dt))):
        nf.step(3.0 * PARAMS.sagittal_torque_limit)
    assert nf.speed() == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("impl", ["python", "compiled"])
def test_back_emf_limits_the_torque_at_speed(impl):
    """Torque-speed curve: at output speed w the available current is min(I_max, (V_bus - Kb N w)/R)."""
    p = PARAMS
    R, L = p.sagittal_motor.resistance, p.sagittal_motor.inductance
    wc = 2 * math.pi * p.amplifier.current_bandwidth_hz
    imax, vbus = p.limit.sagittal_current, p.amplifier.bus_voltage
    for frac in (0.0, 0.5, 0.93, 0.98, 0.995):
        emf = frac * vbus
        i = 0.0
        for _ in range(100):  # 50 ms = 25 L/R
            i, avg, _, _ = _drive(impl)(i, imax, emf, 5e-4, R, L, wc, vbus, imax)
        assert float(i) == pytest.approx(min(imax, (vbus - emf) / R), rel=1e-9)
    assert min(imax, (vbus - 0.98 * vbus) / R) < 0.4 * imax  # the torque really drops at speed


def test_voltage_step_shows_the_electrical_time_constant(robot, inertias):
    """Voltage step on a held rotor: i(t) = V/R (1 - exp(-t R / L)); L/R = 1.96 ms is recovered from
    the samples (the integration is exact: to 1e-9)."""
    p = PARAMS.with_(amplifier={"mode": "voltage"})
    b = Bench(robot, p, inertias, free=("segment",), dt=1e-4)
    volts = 2.0
    demand = volts / p.sagittal_motor.resistance * p.sagittal_torque_per_amp
    t, i = [], []
    for _ in range(100):
        b.step(demand)
        t.append(b.t)
        i.append(b.state["current"][b.n])
    t, i = np.array(t), np.array(i)
    i_ss = volts / p.sagittal_motor.resistance
    tau_fit = -t / np.log(1.0 - i / i_ss)
    tau_e = p.sagittal_motor.inductance / p.sagittal_motor.resistance
    assert tau_e == pytest.approx(1.96e-3, rel=0.01)
    assert np.allclose(tau_fit[:60], tau_e, rtol=1e-9)
    assert np.interp(tau_e, t, i) / i_ss == pytest.approx(1 - math.exp(-1), abs=2e-3)


def test_current_loop_bandwidth(robot, inertias):
    """Current mode: a step of the command is followed with the loop's first-order lag
    i(t) = i_cmd (1 - exp(-w_c t)), w_c = 2 pi 2 kHz (80 us), far faster than L/R."""
    b = Bench(robot, PARAMS, inertias, free=("segment",), dt=1e-5)
    i_cmd = 20.0
    for _ in range(8):
        b.step(i_cmd * PARAMS.sagittal_torque_per_amp)
    wc = 2 * math.pi * PARAMS.amplifier.current_bandwidth_hz
    assert b.state["current"][b.n] == pytest.approx(i_cmd * (1 - math.exp(-wc * b.t)), rel=1e-9)


def _drive(impl):
    """The exact current integration: ``drive_current`` (Python) or the compiled core's port."""
    if impl == "python":
        return drive_current
    require_compiled_core()
    from atrias_pin.sim import compiled

    return compiled._load().drive_current


def _reference_current(i0, i_cmd, emf, dt, p, current_mode):
    """The amplifier and winding as an ODE (scipy, tight tolerances)."""
    R, L = p.sagittal_motor.resistance, p.sagittal_motor.inductance
    wc = 2 * math.pi * p.amplifier.current_bandwidth_hz
    vbus, imax = p.amplifier.bus_voltage, p.limit.sagittal_current

    def rhs(t, y):
        i = y[0]
        if current_mode:
            V = np.clip(R * i + emf + L * wc * (i_cmd - i), -vbus, vbus)
        else:
            V = np.clip(R * i_cmd, -vbus, vbus)
        di = (V - R * i - emf) / L
        if abs(i) >= imax and np.sign(di) == np.sign(i):
            di, V = 0.0, np.clip(R * i + emf, -vbus, vbus)
        return [di, i, V]

    s = solve_ivp(rhs, (0, dt), [i0, 0.0, 0.0], rtol=1e-10, atol=1e-10, max_step=dt / 500)
    return s.y[0, -1], s.y[1, -1] / dt, s.y[2, -1] / dt


@pytest.mark.parametrize("impl", ["python", "compiled"])
def test_exact_current_integration_against_an_ode_solver(impl):
    """Random states, commands and back-EMFs (up to beyond the bus), both amplifier modes: the
    closed-form piecewise solution (loop / bus-saturated / current-limited) matches the ODE."""
    p = PARAMS
    R, L = p.sagittal_motor.resistance, p.sagittal_motor.inductance
    wc = 2 * math.pi * p.amplifier.current_bandwidth_hz
    vbus, imax = p.amplifier.bus_voltage, p.limit.sagittal_current
    rng = np.random.default_rng(4)
    for n in range(40):
        i0, i_cmd = rng.uniform(-imax, imax, 2)
        emf = rng.uniform(-70, 70)
        dt = [5e-4, 1e-3, 3e-5][n % 3]
        mode = n % 4 != 0
        got = _drive(impl)(i0, i_cmd, emf, dt, R, L, wc, vbus, imax, mode)[:3]
        ref = _reference_current(i0, i_cmd, emf, dt, p, mode)
        assert np.allclose([float(x) for x in got], ref, rtol=1e-5, atol=1e-4), (i0, i_cmd, emf, dt, mode)


@pytest.mark.parametrize("impl", ["python", "compiled"])
@settings(max_examples=300, deadline=None)
@given(i0=st.floats(-1, 1), cmd=st.floats(-3, 3), emf=st.floats(-120, 120),
       dt=st.floats(1e-5, 2e-3), mode=st.booleans())
def test_current_never_exceeds_the_limit(impl, i0, cmd, emf, dt, mode):
    """Whatever the command and the speed (also back-driven beyond the no-load speed), the current
    and its step average stay within I_max and the voltage within the bus."""
    p = PARAMS
    imax, vbus = p.limit.sagittal_current, p.amplifier.bus_voltage
    i_cmd = np.clip(cmd * imax, -imax, imax) if mode else cmd * imax
    i, avg, v, _ = _drive(impl)(i0 * imax, i_cmd, emf, dt, p.sagittal_motor.resistance,
                                 p.sagittal_motor.inductance, 2 * math.pi * p.amplifier.current_bandwidth_hz,
                                 vbus, imax, mode)
    assert abs(float(i)) <= imax * (1 + 1e-12) and abs(float(avg)) <= imax * (1 + 1e-12)
    assert abs(float(v)) <= vbus * (1 + 1e-12)
    assert all(math.isfinite(float(x)) for x in (i, avg, v))


@pytest.mark.parametrize("limit", ["paper-300", "upgrade-700"])
def test_torque_limit_never_exceeded_in_a_run(robot, backend, limit):
    """Property test on the full plant: random commands up to 3x the limit (a new draw every 10 ms,
    on all six motors) on the standing robot; at every plant step |Kt N eta i| <= the preset's
    limit for the sagittal motors and the abduction limit (566 N m) for the abduction motors."""
    p = load_actuator_params("paper", limit)
    acts = SeaActuators(robot, p)
    plant = Plant(robot, load_sim_params(), FlatTerrain(), acts)
    state = plant.initial_state(standing_configuration(robot))
    lim = p.torque_limits()
    rng = np.random.default_rng(11)
    worst = np.zeros(len(ACTUATORS))
    saturated = 0
    try:
        for k in range(1000):
            if k % 20 == 0:
                cmd = Command(rng.uniform(-3, 3, len(ACTUATORS)) * lim)
            plant.step(state, cmd)
            torque = np.abs(state.actuator["motor_torque"])
            worst = np.maximum(worst, torque)
            saturated += int(np.any(torque > 0.999 * lim))
            assert np.all(torque <= lim * (1 + 1e-12))
            assert np.all(np.abs(state.actuator["current"]) * acts.torque_per_amp <= lim * (1 + 1e-12))
    except PlantError:
        pass  # a flailing robot may drive a joint into its hard stop: the steps so far count
    assert k > 200 and saturated > 50  # the limit was really hit, many times
    assert np.all(worst <= lim * (1 + 1e-12))


# ------------------------------------------------------------------------------ friction
@pytest.mark.parametrize("dt", [5e-4, 1e-3])
def test_friction_holds_below_breakaway_and_slips_above(robot, inertias, dt):
    """Regularised Stribeck law, implicit through D. Loads (motor torque, no spring load) of 0.5 and
    0.9 of the law's peak (23.7 N m): the rotor creeps below 2 w_lin = 1 deg/s and never speeds up;
    1.1 tau_brk = 27.5 N m: it slips and accelerates (at about (27.5 - 20) / J beyond the Stribeck
    zone). Stable at dt = 0.5 and 1 ms (no chatter)."""
    f = PARAMS.friction
    assert 22.0 < f.peak_torque < f.breakaway_torque
    for load, holds in ((0.5 * f.peak_torque, True), (0.9 * f.peak_torque, True),
                        (1.1 * f.breakaway_torque, False)):
        b = Bench(robot, PARAMS, inertias, free=("rotor", "segment"), dt=dt)
        w = []
        for _ in range(int(round(1.0 / dt))):
            b.step(load)
            w.append(b.speed())
        w = np.array(w)
        if holds:
            assert np.all(np.abs(w) < 2 * f.linear_speed), (load, np.abs(w).max())
            # steady creep: what is left of the start transient is the segment ringing against its
            # leaf spring (25 Hz, physical damping ratio 0.016: decays as exp(-2.5 t)), measured
            # 1.8e-5 rad/s peak to peak over the last half at 0.5 and 1 ms; chatter of the
            # regularised law would swing at the scale of its linear zone, 8.7e-3 rad/s
            late = w[len(w) // 2:]
            assert np.ptp(late) < 1e-2 * f.linear_speed
            assert np.ptp(late[len(late) // 2:]) < np.ptp(late[:len(late) // 2])  # and it decays
        else:
            assert w[-1] > 1.0 and np.all(np.diff(w[len(w) // 4:]) > 0)


def test_friction_stops_a_spinning_rotor_without_chatter(robot, inertias):
    """A rotor spinning at 2 rad/s coasts down under Coulomb friction (20 N m on 3.9 kg m^2 with the
    segment) in (J_m + J_l) 2 / 20 = 0.39 s and comes to rest without chatter, at dt = 1 ms."""
    b = Bench(robot, PARAMS, inertias, free=("rotor", "segment"), dt=1e-3)
    b.v[b.iv["rotor"]] = b.v[b.iv["segment"]] = 2.0
    w = []
    for _ in range(800):
        b.step(0.0)
        w.append(b.speed())
    w = np.array(w)
    stop = np.argmax(np.abs(w) < 0.05)
    t_stop = stop * b.dt
    coast = 2.0 * (b.J["rotor"] + b.J["segment"]) / 20.0
    assert t_stop == pytest.approx(coast, rel=0.15)
    # at rest: what is left is the rotor and segment ringing on the spring (physical damping only:
    # the plant's scheme does not damp it), measured 1.7e-4 rad/s; chatter of the regularised law
    # would oscillate at the scale of its linear zone (8.7e-3 rad/s)
    assert np.abs(w[-300:]).max() < 5e-2 * PARAMS.friction.linear_speed
    # and it dies out at the spring's physical rate: the segment ring (25 Hz, damping ratio 0.016)
    # decays by exp(-2.5 * 0.2) = 0.61 in 0.2 s (measured 0.53, friction adds a little)
    assert np.abs(w[-100:]).max() < 0.8 * np.abs(w[-300:-200]).max()


def test_friction_law_derivative():
    f = PARAMS.friction
    w = np.array([-1.0, -0.05, -0.004, -1e-4, 0.0, 2e-4, 0.003, 0.02, 0.3, 4.0])
    tau, dtau = f.torque(w)
    h = 1e-8
    fd = (f.torque(w + h)[0] - f.torque(w - h)[0]) / (2 * h)
    assert np.allclose(dtau, fd, rtol=1e-5, atol=1e-3)
    assert np.all(tau * w <= 0)  # always dissipative


# ------------------------------------------------------------------------------ runs
def test_standing_30s_on_sea_with_paper_300(robot, backend, tmp_path):
    """The standing controller stands 30 s on flat ground on the SEA plant (paper-300); the log has
    per actuator the commanded torque, current, voltage, spring torque, motor angle and speed."""
    acts = make_actuators(robot, "sea", torque_limit="paper-300")
    res = simulate(robot, StandingController(), FlatTerrain(), duration=30.0, seed=2,
                   out_dir=tmp_path / "run", actuators=acts,
                   metadata={"actuator_parameters": acts.to_dict()})
    assert res.status == "completed", res.reason
    log = pd.read_parquet(tmp_path / "run" / "log.parquet")
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["actuators"] == "sea"
    assert meta["actuator_parameters"]["limit"]["name"] == "paper-300"
    assert len(log) == 30000
    for a in ACTUATORS:
        for quantity in ("tau", "current", "voltage", "spring_torque", "motor_angle", "motor_speed",
                         "motor_torque"):
            assert f"{quantity}.{a}" in log.columns
    late = log[log["time"] > 10.0]
    for a in ACTUATORS[:4]:
        spring = late[f"spring_torque.{a}"]
        assert 20.0 < spring.abs().mean() < 150.0  # the springs carry the weight
        # the spring follows the command to within the gearbox friction
        assert abs(spring.mean() - late[f"tau.{a}"].mean()) < PARAMS.friction.breakaway_torque
        assert late[f"current.{a}"].abs().max() <= PARAMS.limit.sagittal_current
        assert late[f"motor_torque.{a}"].abs().max() <= 300.0 * (1 + 1e-12)
    assert log["spring_torque.left_abduction"].isna().all()
    assert late["com_z"].std() < 2e-3 and late["torso_pitch"].abs().max() < 0.05


@pytest.mark.parametrize("terrain", ["flat", "tiles"])
def test_sea_stands_30s_at_one_millisecond(robot, backend, tmp_path, terrain):
    """The springs, the electrics and the second-order scheme (which leaves the leaf springs their
    ringing) do not shrink the stable plant step: 30 s of standing on SEA actuators at dt = 1 ms (one
    plant step per control tick), on flat ground and on the paper's random tiles (+-20 % of l0; the
    robot stands on the level start tile), recorded with the scheme in the metadata."""
    from atrias_pin.sim import random_tiles

    params = load_sim_params().with_step(dt=1e-3)
    terr = FlatTerrain() if terrain == "flat" else random_tiles(robot.travel_radius, 1.037112, 0.2, seed=4)
    res = simulate(robot, StandingController(), terr, duration=30.0, seed=1, params=params,
                   actuators=SeaActuators(robot), out_dir=tmp_path / "run")
    assert res.status == "completed", res.reason
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["parameters"]["sim"]["integrator"] == "midpoint" and meta["integrator"] == "midpoint"
    assert meta["parameters"]["sim"]["rotor_model"] == "geared"
    late = pd.read_parquet(tmp_path / "run" / "log.parquet", columns=["time", "com_z", "torso_pitch"])
    late = late[late["time"] > 10.0]
    assert late["com_z"].std() < 2e-3 and late["torso_pitch"].abs().max() < 0.05


def test_ideal_mode_same_dynamics_and_same_log_columns(robot, backend, tmp_path):
    """``ideal`` (IdealSources) drives the plant exactly as the plant's IdealActuators and logs the
    same per-actuator columns as ``sea`` (rigid-motor equivalents, no limits)."""
    a = simulate(robot, StandingController(), FlatTerrain(), duration=0.2, seed=3,
                 out_dir=tmp_path / "a", actuators=IdealActuators(robot))
    b = simulate(robot, StandingController(), FlatTerrain(), duration=0.2, seed=3,
                 out_dir=tmp_path / "b", actuators=make_actuators(robot, "ideal"))
    c = simulate(robot, StandingController(), FlatTerrain(), duration=0.05, seed=3,
                 out_dir=tmp_path / "c", actuators=make_actuators(robot, "sea"))
    la, lb, lc = (pd.read_parquet(r.path / "log.parquet") for r in (a, b, c))
    qcols = [col for col in la.columns if col.startswith(("q.", "v.", "tau."))]
    pd.testing.assert_frame_equal(la[qcols], lb[qcols])
    assert set(lb.columns) == set(lc.columns)
    row = lb.iloc[-1]
    assert row["current.left_front"] == pytest.approx(row["tau.left_front"] / PARAMS.sagittal_torque_per_amp)
    assert row["spring_torque.left_front"] == row["tau.left_front"]
    assert isinstance(make_actuators(robot, "ideal"), IdealSources)


def test_abduction_holds_against_the_boom_roll_load(robot, backend):
    """The abduction motors (own transmission 57:1, Kt 0.184, 60 A, no spring) hold the hips near
    zero under the standing controller's lateral PD: peak |abduction| stays below 1 deg."""
    plant = Plant(robot, load_sim_params(), FlatTerrain(), SeaActuators(robot))
    state = plant.initial_state(standing_configuration(robot))
    ctrl = StandingController()
    from atrias_pin.interface import Measurement

    ctrl.reset(Measurement(0.0, plant.encoders(state)))
    idx = [robot.independent_joints.index(f"{s}_hip_abduction") for s in ("left", "right")]
    worst = 0.0
    for _ in range(1000):
        cmd = ctrl.step(Measurement(state.time, plant.encoders(state)))
        plant.step(state, cmd)
        plant.step(state, cmd)
        worst = max(worst, float(np.abs(state.q[idx]).max()))
    assert worst < math.radians(1.0)
    assert PARAMS.abduction_torque_limit == pytest.approx(60 * 0.184 * 57 * 0.9)


# ------------------------------------------------------------------------------ presets and bad input
def test_torque_limit_presets():
    names = {"paper-300", "upgrade-700", "code-60A", "code-140A", "sim-200A"}
    assert names <= set(available_torque_limits())
    p300, p700 = load_actuator_params("paper", "paper-300"), load_actuator_params("paper", "upgrade-700")
    assert p300.sagittal_torque_limit == pytest.approx(300.0)
    assert p700.sagittal_torque_limit == pytest.approx(700.0)
    assert p300.limit.sagittal_current == pytest.approx(300.0 / (0.121 * 50 * 0.85))
    assert load_actuator_params("paper", "code-140A").limit.sagittal_current == 140.0
    assert p300.sagittal_torque_per_amp == pytest.approx(0.121 * 50 * 0.85)


def test_bad_inputs_get_named_errors(robot):
    with pytest.raises(TorqueLimitPresetError, match="'paper-3000'.*available"):
        load_actuator_params("paper", "paper-3000")
    preset = load_preset_dict("paper")
    for key, value in (("resistance", 0.0), ("torque_constant", -0.1), ("inductance", float("nan")),
                       ("efficiency", 1.2)):
        bad = json.loads(json.dumps(preset))
        bad["actuators"]["sagittal_motor"][key] = value
        with pytest.raises(ActuatorParameterError, match=f"actuators.sagittal_motor.{key}"):
            actuator_params_from_dict(bad)
    bad = json.loads(json.dumps(preset))
    bad["actuators"]["torque_limits"]["paper-300"] = {"sagittal_current": 2000.0, "abduction_current": 60.0}
    with pytest.raises(CurrentLimitError, match="paper-300.sagittal_current = 2000 A.*961.5 A"):
        actuator_params_from_dict(bad)
    bad = json.loads(json.dumps(preset))
    bad["actuators"]["sea"]["stiffness"]["left_front"] = -1.0
    with pytest.raises(ActuatorParameterError, match="actuators.sea.stiffness.left_front"):
        actuator_params_from_dict(bad)
    bad = json.loads(json.dumps(preset))
    del bad["actuators"]
    with pytest.raises(ActuatorParameterError, match=r"no \[actuators\]"):
        actuator_params_from_dict(bad)
    bad = json.loads(json.dumps(preset))
    bad["actuators"]["friction"]["coulomb_torque"] = 30.0
    with pytest.raises(ActuatorParameterError, match="coulomb_torque"):
        actuator_params_from_dict(bad)
    with pytest.raises(ActuatorModeError, match="'magic'"):
        make_actuators(robot, "magic")


def test_cli_actuator_options(tmp_path):
    from atrias_pin.cli import main

    out = tmp_path / "run"
    r = CliRunner().invoke(main, ["run", "--duration", "0.1", "--terrain", "flat", "--out", str(out),
                                  "--quiet", "--no-html", "--no-plot", "--actuators", "sea",
                                  "--torque-limit", "upgrade-700"])
    assert r.exit_code == 0, r.output
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["actuators"] == "sea" and meta["torque_limit"] == "upgrade-700"
    assert meta["actuator_parameters"]["derived"]["sagittal_torque_limit"] == pytest.approx(700.0)
    for args in (["--torque-limit", "nope"], ["--actuators", "magic"]):
        r = CliRunner().invoke(main, ["run", "--duration", "0.1", "--quiet", "--out", str(tmp_path / "x"),
                                      *args])
        assert r.exit_code == 2, (args, r.output)
        assert "Traceback" not in r.output


class _NonFinite:
    name = "nonfinite"

    def reset(self, m):
        pass

    def step(self, m):
        return Command(np.full(len(ACTUATORS), np.nan if m.time > 0.01 else 0.0))

    def signals(self):
        return {}


def test_non_finite_command_is_a_diverged_run(robot, backend):
    res = simulate(robot, _NonFinite(), duration=0.05, actuators=SeaActuators(robot))
    assert res.status == "diverged" and "not finite" in res.reason
