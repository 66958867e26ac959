"""Estimation from the encoders: against the model's own kinematics, the plant's true GRF in a
standing simulation, and the true spring-mass energy in a drop."""

import math

import numpy as np
import pytest

from atrias_pin.control import StandingController
from atrias_pin.control.estimation import StateEstimator, TakeoffEnergy, leg_line_grf, statics_grf
from atrias_pin.control.filters import MovingAverage
from atrias_pin.interface import Measurement
from atrias_pin.model import (com_state, effective_point_mass, frame_sagittal, full_velocity,
                              generalized_gravity, independent_coordinates, random_configuration,
                              smm_energy, standing_configuration)
from atrias_pin.model.wholebody import _angle_derivatives
from atrias_pin.sim import FlatTerrain, Plant, load_sim_params, make_actuators

NOISE = 2e-4  # rad, the preset's sensor noise (SIM-2015)


def test_com_and_feet_equal_the_model_functions(robot, rng):
    """The estimator's one-pass COM/feet kinematics against com_state (COM Jacobian times v, a
    different Pinocchio algorithm) and frame_sagittal, at random states: to round-off (1e-12)."""
    est = StateEstimator(robot)
    for _ in range(5):
        q = random_configuration(robot, rng)
        vi = rng.normal(size=13)
        qi = independent_coordinates(robot, q)
        est.reset(Measurement(0.0, qi))
        e = est._compute(0.0, qi, vi)
        c = com_state(robot, q, full_velocity(robot, vi))
        np.testing.assert_allclose(e.com, [c.x, c.z], atol=1e-12)
        np.testing.assert_allclose(e.com_velocity, [c.vx, c.vz], atol=1e-12)
        for side in ("left", "right"):
            pos, vel = frame_sagittal(robot, q, full_velocity(robot, vi), f"{side}_foot")
            np.testing.assert_allclose(e.legs[side].foot, pos, atol=1e-12)
            np.testing.assert_allclose(e.legs[side].foot_velocity, vel, atol=1e-12)


def test_statics_grf_axial_part_is_the_leg_line_and_normal_part_the_hip_torque(rng):
    """Massless-leg statics F = -J^-T tau: for a pure axial load (tau_f = -tau_b = F w / 2) it is the
    leg-line estimate; the normal component of a general load is tau_H / L (virtual work)."""
    for _ in range(20):
        tf = rng.uniform(2.3, 3.0)
        tb = tf + rng.uniform(0.5, 2.5)
        th = rng.uniform(-0.3, 0.3)
        F, tH = rng.uniform(-500, 1500), rng.uniform(-100, 100)
        w = math.sin((tb - tf) / 2)  # 2 l_s sin(rho/2) with l_s = 0.5
        gamma = th + (tf + tb) / 2
        L = math.cos((tb - tf) / 2)
        np.testing.assert_allclose(statics_grf(F * w / 2, -F * w / 2, tf, tb, th, 0.5),
                                   leg_line_grf(F, gamma), atol=1e-9)
        fx, fy = statics_grf(tH / 2 + F * w / 2, tH / 2 - F * w / 2, tf, tb, th, 0.5)
        normal = np.array([math.cos(gamma), -math.sin(gamma)])  # perpendicular to the leg
        axial = -np.array([math.sin(gamma), math.cos(gamma)])
        assert abs(np.dot([fx, fy], axial) - F) < 1e-9
        assert abs(abs(np.dot([fx, fy], normal)) - abs(tH) / L) < 1e-9


def _true_sagittal_grf(plant, side):
    cf, h, p, _ = plant.last["feet"][side]
    _, grad, _ = _angle_derivatives(p)
    tangent = grad / np.linalg.norm(grad)
    return np.array([cf.force[:2] @ tangent, cf.force[2]])


@pytest.fixture(scope="module")
def standing_run(robot):
    """2.5 s of the standing controller on the SEA plant with the preset's encoder noise; per tick
    the estimator's legs and the plant's true sagittal GRF."""
    plant = Plant(robot, load_sim_params(), FlatTerrain(), make_actuators(robot, "sea"))
    state = plant.initial_state(standing_configuration(robot))
    rng = np.random.default_rng(7)
    ctrl, est = StandingController(), StateEstimator(robot)

    def measure():
        return Measurement(state.time, plant.encoders(state) + rng.normal(0, NOISE, 13))

    m = measure()
    ctrl.reset(m)
    est.reset(m)
    rows = {s: [] for s in ("left", "right")}
    for _ in range(2500):
        m = measure()
        cmd = ctrl.step(m)
        e = est.update(m)
        for _ in range(2):
            plant.step(state, cmd)
        for s in rows:
            leg = e.legs[s]
            rows[s].append(np.concatenate([[state.time], _true_sagittal_grf(plant, s), leg.grf,
                                           leg.grf_filtered, leg.grf_statics]))
    return plant, state, {s: np.array(r) for s, r in rows.items()}


def test_grf_estimate_against_the_plant_in_standing(robot, standing_run):
    """Estimated vs true GRF while standing (after 0.5 s of settling).

    * Mean: the spring torques do not see the leg links' own weight, which the ground carries too.
      Statically, g_seg = tau + J^T F on the segment coordinates, so F_true - (-J^-T tau) = J^-T g_seg,
      with g_seg the model's generalised gravity of the segments: about 7.5 N up per leg here. The
      mean error of the statics estimate must equal that to within 2 N (measured: 0.01 N vertical,
      1.4 N horizontal; what is left: the planar J ignores the boom's tilt of the leg plane and the
      abduction angles, plus spring damping and noise averaged over 2000 samples); the leg-line
      estimate, which drops the hip torque's small tangential part, within 2 N of it vertically and
      4 N horizontally (measured 2.9 N since the plant applies the GRF at the foot sphere's lowest
      point, 2 cm below the four-bar's foot point: a lever arm the planar leg line does not have).
    * Every tick: the 95 Hz-filtered vertical estimate within 20 N of the truth: 7.5 N of leg weight
      plus the noise (encoder noise 2e-4 rad -> spring torque noise k sqrt 2 2e-4 = 1.2 N m -> about
      4 N raw on F_l at w = 0.44 m; after the filter about 2 N std; 20 N is the bias plus 6 sigma).
    """
    plant, state, rows = standing_run
    q, _ = plant.full(state)
    G = robot.independent_matrix.T @ generalized_gravity(robot, q)
    ind = robot.independent_joints
    th = q[robot.q_index["torso_pitch"]]
    for side, a in rows.items():
        late = a[a[:, 0] > 0.5]
        true, line, filt, stat = late[:, 1:3], late[:, 3:5], late[:, 5:7], late[:, 7:9]
        tf, tb = q[robot.q_index[f"{side}_thigh_front"]], q[robot.q_index[f"{side}_thigh_back"]]
        g_seg = np.array([G[ind.index(f"{side}_thigh_front")], G[ind.index(f"{side}_thigh_back")]])
        J = 0.5 * np.array([[math.cos(th + tf), math.cos(th + tb)], [-math.sin(th + tf), -math.sin(th + tb)]])
        leg_weight = np.linalg.solve(J.T, g_seg)
        assert 5.0 < leg_weight[1] < 10.0  # the links' weight share (2.34 kg of links per leg)
        np.testing.assert_allclose((true - stat).mean(axis=0), leg_weight, atol=2.0)
        np.testing.assert_allclose((true - line).mean(axis=0)[1], leg_weight[1], atol=2.0)
        np.testing.assert_allclose((true - line).mean(axis=0)[0], leg_weight[0], atol=4.0)
        assert np.max(np.abs(filt[:, 1] - true[:, 1])) < 20.0, side
        assert true[:, 1].mean() > 100.0  # both legs loaded (a third of the boomed weight or more)


def test_drop_energy_against_the_true_smm_energy(robot):
    """Drop from 10 cm (feet above the ground, legs held by the standing controller, ideal sources):
    before touchdown E = m (v^2/2 + g y) with the model's effective point mass and gravity.

    * The true SMM energy (smm_energy of the plant state) is nearly conserved in this flight (< 1 J).
    * The estimate uses the 100 ms moving averages of the COM velocities, which lag: for a velocity
      linear in time the average is the velocity ~50 ms ago, so E_est - E_true ~ -m v g_eff 0.05 s,
      up to about -17 J here. The lag is explained by the same moving average applied to the plant's
      *true* COM velocity: E_est must equal that reference within 3 J (the 100 Hz velocity filter
      and the backward difference add about 2.75 ms: m v a 2.75 ms = 1 J at v = 1 m/s; the encoder
      noise about 1 J more).
    """
    pm = effective_point_mass(robot)
    plant = Plant(robot, load_sim_params(), FlatTerrain(), make_actuators(robot, "ideal"))
    state = plant.initial_state(standing_configuration(robot, ground_height=0.10))
    rng = np.random.default_rng(3)
    ctrl, est = StandingController(), StateEstimator(robot)
    energy = TakeoffEnergy(pm.mass, pm.gravity)
    true_average = MovingAverage(100)

    def measure():
        return Measurement(state.time, plant.encoders(state) + rng.normal(0, NOISE, 13))

    m = measure()
    ctrl.reset(m)
    est.reset(m)
    q, v = plant.full(state)
    c = com_state(robot, q, v)
    true_average.reset(np.array([c.vx, c.vz]))
    rows = []
    while not any(plant.in_contact(state, s) for s in ("left", "right")):
        m = measure()
        cmd = ctrl.step(m)
        e = est.update(m)
        q, v = plant.full(state)
        c = com_state(robot, q, v)
        avg = true_average(np.array([c.vx, c.vz]))
        rows.append((smm_energy(robot, q, v, pm), energy.energy_of(*e.com_velocity_average, e.com[1]),
                     energy.energy_of(*avg, c.z), c.vz))
        for _ in range(2):
            plant.step(state, cmd)
    a = np.array(rows)
    assert len(a) > 150  # about 0.19 s of flight
    e_true, e_est, e_ref = a[:, 0], a[:, 1], a[:, 2]
    assert np.ptp(e_true) < 1.0
    assert np.max(np.abs(e_est - e_ref)) < 3.0
    lag = e_true - e_ref
    assert 10.0 < lag.max() < 25.0  # what the window's lag costs at the end of the fall


def test_takeoff_energy_and_apex_time():
    """E and the apex prediction by hand: m = 60.412, g = 5.900428 (the authors'), take-off at
    t = 1.2 s with (1.5, 0.6) m/s at 1.0 m: E = 60.412 (1.305 + 5.900428) and t_apex = 1.2 + 0.6/g;
    a falling take-off (ydot < 0) predicts the apex at the take-off time."""
    te = TakeoffEnergy(60.412, 5.900428)
    assert math.isnan(te.energy)
    e = te.sample(1.2, 1.5, 0.6, 1.0)
    assert e == pytest.approx(60.412 * (0.5 * (1.5**2 + 0.6**2) + 5.900428 * 1.0), rel=1e-15)
    assert te.apex_time == pytest.approx(1.2 + 0.6 / 5.900428, rel=1e-15)
    te.sample(2.0, 1.5, -0.2, 1.0)
    assert te.apex_time == 2.0
    with pytest.raises(ValueError, match="mass"):
        TakeoffEnergy(0.0, 9.8)


def test_load_observer_against_the_plants_contact_forces(robot):
    """The segments' load observer (ideal torque sources) against the plant's own contact forces.

    A 3 cm drop onto flat ground of the ideal-source plant under the standing controller (true
    encoders: this checks the observer, not the velocity filter). The truth is J_c^T f per foot at
    the plant's contact point, mapped to the independent segment coordinates, averaged over the two
    plant steps of a tick. Bounds: in the air (86 ticks, the legs moving under the PD) the residual
    is the observer's own discretisation (backward difference of M: measured 0.003 N m; 0.05 N m
    asserted); standing after 0.5 s it equals the truth within 3 N m of ~58 N m (measured 1.5); over
    the whole run, impact included, it equals the truth through the observer's first-order lag K /
    (s + K) within 8 N m (measured 3.7 N m, at the impact's peak)."""
    import pinocchio as pin
    from scipy.optimize import brentq

    from atrias_pin.control.estimation import LoadObserver
    from atrias_pin.control.params import SEA_ACTUATOR_NAMES
    from atrias_pin.model.robot import SEA_ACTUATORS

    plant = Plant(robot, load_sim_params(), FlatTerrain(), make_actuators(robot, "ideal"))
    q0 = standing_configuration(robot)
    ri = robot.q_index["boom_roll"]
    z0 = com_state(robot, q0).z

    def lifted(x):
        q = q0.copy()
        q[ri] = x
        return q

    state = plant.initial_state(lifted(brentq(lambda x: com_state(robot, lifted(x)).z - z0 - 0.03,
                                              q0[ri] - 0.2, q0[ri] + 0.2)))
    rows = [robot.independent_joints.index(SEA_ACTUATORS[a][1]) for a in SEA_ACTUATOR_NAMES]
    vrows = [robot.v_index[j] for j in robot.independent_joints]
    K, dt = 150.0, 1e-3
    obs = LoadObserver(robot, rows, dt, K)
    Ar = robot.independent_matrix[:, rows].T
    model, data = robot.model, robot.model.createData()

    def true_load():
        q, _ = plant.full(state)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        tau = np.zeros(model.nv)
        for s in ("left", "right"):
            cf, _, p, _ = plant.last["feet"][s]
            fid = robot.frame_id[f"{s}_foot"]
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            Jp = J[:3] - pin.skew(np.asarray(p) - data.oMf[fid].translation) @ J[3:]
            tau += Jp.T @ np.asarray(cf.force)
        return Ar @ tau

    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(state)))
    q, v = plant.full(state)
    obs.reset(q, v[vrows])
    lag = np.zeros(4)
    rows_out = []
    for _ in range(1500):
        cmd = ctrl.step(Measurement(state.time, plant.encoders(state)))
        truth = np.zeros(4)
        for _ in range(2):
            plant.step(state, cmd)
            truth += 0.5 * true_load()
        q, v = plant.full(state)
        r = obs.update(q, v[vrows], cmd.torques[:4]).copy()
        lag += dt * K * (truth - lag) / (1 + dt * K)
        load = sum(plant.last["feet"][s][0].force[2] for s in ("left", "right"))
        rows_out.append(np.concatenate([[state.time, load], r, truth, lag]))
    o = np.array(rows_out)
    air, late = o[o[:, 1] == 0], o[o[:, 0] > 0.5]
    assert len(air) > 50 and np.abs(late[:, 6:10]).max() > 30.0  # a flight, then a real load
    assert np.abs(air[:, 2:6]).max() < 0.05
    assert np.abs(late[:, 2:6] - late[:, 6:10]).max() < 3.0
    assert np.abs(o[:, 2:6] - o[:, 10:14]).max() < 8.0


def test_load_observer_rejects_a_bad_gain(robot):
    from atrias_pin.control.estimation import LoadObserver
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="gain"):
            LoadObserver(robot, [4, 5], 1e-3, bad)


def test_compiled_kinematics_match_python(robot, rng, monkeypatch):
    """The estimator's COM and feet kinematics in the compiled core (EstimatorCore) against the
    Pinocchio-from-Python reference ($ATRIAS_CONTROL_BACKEND = python), at random states: 1e-10."""
    from conftest import require_compiled_core

    require_compiled_core()
    compiled_est = StateEstimator(robot)
    assert compiled_est._kinematics_core is not None
    monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", "python")
    python_est = StateEstimator(robot)
    assert python_est._kinematics_core is None
    for _ in range(20):
        q = random_configuration(robot, rng)
        v = full_velocity(robot, rng.normal(size=13))
        a, b = np.array(compiled_est._kinematics(q, v)), np.array(python_est._kinematics(q, v))
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)


def _estimates_differ(a, b) -> float:
    """The largest difference between two Estimates' numbers (every field, both legs)."""
    worst = 0.0
    for k in ("velocities", "q", "v", "spring_torques", "torso_pitch", "torso_pitch_rate", "com", "com_velocity",
              "com_velocity_average"):
        worst = max(worst, float(np.max(np.abs(np.asarray(getattr(a, k)) - np.asarray(getattr(b, k))))))
    for side in a.legs:
        for k in a.legs[side].__dataclass_fields__:
            worst = max(worst, float(np.max(np.abs(np.asarray(getattr(a.legs[side], k), dtype=float)
                                                   - np.asarray(getattr(b.legs[side], k), dtype=float)))))
    return worst


@pytest.mark.parametrize("torques", ["springs", "commanded"])
def test_compiled_estimator_tick_equals_the_python_reference(robot, rng, monkeypatch, torques):
    """The estimator's whole tick in the compiled core (StateEstimatorCore: velocity filter,
    configuration, spring torques, four-bar quantities, leg-line and statics GRFs, COM and feet in
    the sagittal frame, the GRF low-passes and the COM velocity's moving average) against the
    Python reference ($ATRIAS_CONTROL_BACKEND = python, Pinocchio from Python) over 2.5 s of
    encoder readings: a random walk of all 13 channels with noise, the boom turning past the
    atan2 cut at +-pi (the unwrapping), a reset with velocities in the middle, and more than two
    windows of the moving average. Springs (k_sea (motor - segment)) or commanded torques
    (``applied_torques``, as with ideal sources). Every field of the Estimate to 1e-10: the same
    operations in double precision, only round-off differs (libm's atan2 and hypot in the core,
    numpy's and CPython's in the reference, a few ulps of angles and lengths of order 1; the
    kinematics through Pinocchio's C++ against its Python bindings), and no step divides by a small
    difference (the velocity filter's backward difference, 1/dt = 1e3, of angles known to ~1e-16
    rad: ~1e-13 rad/s)."""
    from conftest import require_compiled_core
    from atrias_pin.interface import ENCODER_CHANNELS

    require_compiled_core()
    comp = StateEstimator(robot)
    assert comp._step_core is not None and comp.backend == "compiled"
    monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", "python")
    ref = StateEstimator(robot)
    assert ref._step_core is None and ref.backend == "python"
    if torques == "commanded":
        comp.applied_torques, ref.applied_torques = np.zeros(4), np.zeros(4)
    ch = {n: i for i, n in enumerate(ENCODER_CHANNELS)}
    q0 = random_configuration(robot, rng)
    pos = independent_coordinates(robot, q0)  # ENCODER_CHANNELS order (estimator.perm is the identity)
    assert list(comp.perm) == list(range(13))
    pos[ch["boom_yaw"]] = 3.0  # near the cut
    worst, crossed = 0.0, False
    for k in range(2500):
        pos = pos + rng.normal(0.0, 2e-3, 13)
        pos[ch["boom_yaw"]] += 2e-3  # 2 rad/s: past pi after ~70 ticks
        crossed |= pos[ch["boom_yaw"]] > math.pi
        m = Measurement(k * 1e-3, pos.copy())
        if torques == "commanded":
            t = rng.normal(0.0, 100.0, 4)
            comp.applied_torques[:] = t
            ref.applied_torques[:] = t
        if k == 0 or k == 1300:
            vel = rng.normal(0.0, 1.0, 13)
            a, b = comp.reset(m, vel), ref.reset(m, vel)
        else:
            a, b = comp.update(m), ref.update(m)
        worst = max(worst, _estimates_differ(a, b))
    assert crossed
    assert worst <= 1e-10, worst
