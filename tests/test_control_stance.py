"""Stance control: eqs. (1)-(3) against the SMM and physics, eq. (4) and the distribution against
a constrained forward-dynamics solve of the full model."""

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from atrias_pin.control.estimation import StateEstimator
from atrias_pin.control.params import load_control_params
from atrias_pin.control.stance import (LumpedStanceTerms, StanceController, friction_cone,
                                       modulated_stiffness, rotate, rotation_sine, segment_accelerations,
                                       trunk_acceleration, virtual_leg_rate, virtual_spring_grf)
from atrias_pin.interface import Measurement
from atrias_pin.model import (full_velocity, independent_coordinates, random_configuration,
                              solve_stance_inverse_dynamics, stance_terms, standing_configuration,
                              virtual_leg)
from atrias_pin.model.stance import reduction_matrix, stance_joints
from atrias_pin.model.wholebody import LWA, nonlinear_effects, sagittal_jacobian

P = load_control_params()
SP = P.stance


def test_virtual_spring_is_eq1(rng):
    """GRF = k0 (l0 - l) [-cos alpha, sin alpha] (eq. 1) with alpha and l of the virtual leg from
    the four-bar function virtual_leg (foot -> COM for a leg at (L, phi) under pitch theta), to
    1e-9; zero force (no pull) once l > l0."""
    d = 0.1
    for _ in range(50):
        L, phi, th = rng.uniform(0.5, 0.97), rng.uniform(np.pi - 0.5, np.pi + 0.5), rng.uniform(-0.3, 0.3)
        com = np.array([rng.normal(), 1.0])
        foot = com + np.array([L * math.sin(th + phi) - d * math.sin(th), L * math.cos(th + phi) - d * math.cos(th)])
        grf, lv = virtual_spring_grf(com, foot, 8820.0, 1.037112)
        alpha, length = virtual_leg(L, phi, th, d)
        assert lv == pytest.approx(float(length), abs=1e-12)
        expected = max(8820.0 * (1.037112 - length), 0.0) * np.array([-math.cos(alpha), math.sin(alpha)])
        np.testing.assert_allclose(grf, expected, atol=1e-9)
    grf, lv = virtual_spring_grf([0.0, 1.2], [0.0, 0.0], 8820.0, 1.037112)
    assert lv > 1.037112 and np.all(grf == 0.0)


def test_virtual_leg_rate_by_finite_difference(rng):
    """l_v_dot against a central difference of |COM(t) - foot(t)| with step 1e-6 (error ~1e-10)."""
    for _ in range(10):
        com, foot, vc, vf = rng.normal(size=(4, 2))
        h = 1e-6
        fd = (np.linalg.norm(com + h * vc - foot - h * vf) - np.linalg.norm(com - h * vc - foot + h * vf)) / (2 * h)
        assert virtual_leg_rate(com, foot, vc, vf) == pytest.approx(fd, abs=1e-8)


def _bounce(energy_error, sign, m=60.412, g=5.900428, l0=1.037112, v0=-1.0):
    """A vertical spring-mass stance (COM height l above the foot, l0 at touchdown, speed v0) under
    eq. (2)'s stiffness; integrates the spring's work on the mass as an extra state. Returns the
    energy change E_TO - E_TD and the analytic prediction c dE int (l0 - l) ldot^2 dt (unsaturated)."""
    sp = SP if sign == "adds" else P.with_(stance={"energy_sign": sign}).stance

    def rhs(t, x):
        l, ld, _, _ = x
        k = modulated_stiffness(energy_error, ld, sp)
        return [ld, k * (l0 - l) / m - g, k * (l0 - l) * ld, (l0 - l) * ld * ld]

    def takeoff(t, x):
        return x[0] - l0
    takeoff.terminal, takeoff.direction = True, 1
    sol = solve_ivp(rhs, (0, 2.0), [l0, v0, 0.0, 0.0], events=takeoff, rtol=1e-11, atol=1e-12,
                    max_step=1e-3)
    l, ld, work, integral = sol.y[:, -1]
    e_td = 0.5 * m * v0**2 + m * g * l0
    e_to = 0.5 * m * ld**2 + m * g * l
    return e_to - e_td, sp.energy_gain * energy_error * integral, work


def test_energy_modulation_adds_energy_when_short_of_it():
    """A vertical bounce on the virtual spring with k = k0 + c dE l_v_dot (eq. 2): with dE = +5 J
    (energy missing) the take-off energy exceeds the touchdown energy by c dE int (l0 - l) ldot^2 dt
    (the spring's extra work, analytic for the unsaturated law; to 1e-6 J); dE = 0 conserves it;
    the CTRL-0315 sign removes energy instead."""
    gained, predicted, work = _bounce(5.0, "adds")
    assert gained > 1.0 and gained == pytest.approx(predicted, abs=1e-6)
    assert gained == pytest.approx(work, abs=1e-6)
    assert abs(_bounce(0.0, "adds")[0]) < 1e-6
    lost, predicted_0315, _ = _bounce(5.0, "code-0315")
    assert lost < -1.0 and lost == pytest.approx(-predicted_0315, abs=1e-6)
    # and an excess of energy (dE < 0) is removed with the paper's sign
    assert _bounce(-5.0, "adds")[0] < -1.0


def test_stiffness_saturation():
    k0 = SP.stiffness
    assert modulated_stiffness(1e4, 1.0, SP) == pytest.approx(1.3 * k0)
    assert modulated_stiffness(1e4, -1.0, SP) == pytest.approx(0.7 * k0)
    assert modulated_stiffness(float("nan"), 1.0, SP) == k0
    wide = P.with_(stance={"stiffness_bounds": [0.6, 1.4]}).stance  # the code's bounds (option)
    assert modulated_stiffness(1e4, 1.0, wide) == pytest.approx(1.4 * k0)


@pytest.fixture(scope="module")
def single_stance(robot):
    """The estimator at rest in single stance on the left leg (L = 0.9 m, right leg retracted)."""
    q = standing_configuration(robot, leg_length=0.9, swing_leg_length=0.7,
                               leg_angles={"left": np.pi - 0.1, "right": np.pi + 0.3})
    est = StateEstimator(robot)
    return est.reset(Measurement(0.0, independent_coordinates(robot, q)))


def test_rotation_pitches_the_trunk_as_asked(robot, single_stance):
    """Eq. (3) on the full model: rotating a 700 N GRF by theta_rot (counter-clockwise) changes the
    trunk pitch acceleration of eq. (4) by l_v |F| sin(theta_rot) / I_t within 10 % (I_t = 4.0 is the
    authors' lumped inertia; the model's own pitch dynamics differ a little), with the sign of
    thetadd*: the rotation stabilises the trunk, it does not destabilise it."""
    e = single_stance
    t = stance_terms(robot, e.q, e.v, "left")
    F = np.array([0.0, 700.0])
    base = solve_stance_inverse_dynamics(t, F).ydd[4]
    lv = np.linalg.norm(e.com - e.legs["left"].foot)
    for pitch_error in (0.05, -0.05):
        thdd = trunk_acceleration(-pitch_error, 0.0, SP)  # theta below target -> thdd* > 0
        assert np.sign(thdd) == np.sign(pitch_error)
        s = rotation_sine(thdd, lv, 700.0, SP)
        change = solve_stance_inverse_dynamics(t, rotate(F, s)).ydd[4] - base
        assert np.sign(change) == np.sign(thdd)
        assert change == pytest.approx(lv * 700.0 * s / SP.trunk_inertia, rel=0.10)


def test_rotation_clip_and_friction_cone():
    assert rotation_sine(1e6, 1.0, 100.0, SP) == pytest.approx(math.sin(math.radians(20)))
    beta = SP.friction_angle
    for ang in np.linspace(-0.4, math.pi + 0.4, 61):
        F = 500.0 * np.array([math.cos(ang), math.sin(ang)])
        G = friction_cone(F, beta)
        assert np.linalg.norm(G) == pytest.approx(500.0)
        assert abs(G[0]) <= 0.95 * 0.85 * G[1] * (1 + 1e-12)
        if beta <= ang <= math.pi - beta:
            np.testing.assert_allclose(G, F, atol=1e-12)


# ------------------------------------------------------------------- the full model, constrained
def _foot_constraint_force(robot, q, v, side, tau_segments, accelerations=False):
    """Independent check of eq. (4): the full 17-DOF model with the segment torques applied as
    ideal joint torques, the loop closures, the held joints (everything but the five stance joints,
    as eq. (4) assumes) and the foot's sagittal position as constraints; a KKT solve gives the
    accelerations and the constraint forces. Returns the foot's constraint force in the sagittal
    frame (N), i.e. the GRF those torques produce (and, with ``accelerations``, the full joint
    accelerations too). Constraint drifts by central differences of C(q) v along v (step 1e-6)."""
    names = stance_joints(side)
    held = [robot.v_index[n] for n in robot.independent_joints if n not in names]
    fid = robot.frame_id[f"{side}_foot"]

    def rows(qq):
        pin.computeJointJacobians(robot.model, robot.data, qq)
        pin.framesForwardKinematics(robot.model, robot.data, qq)
        jf = pin.getFrameJacobian(robot.model, robot.data, fid, LWA)[:3]
        other = np.vstack([robot.closure_jacobian(qq), np.eye(robot.model.nv)[held]])
        return other, sagittal_jacobian(robot, robot.data.oMf[fid].translation.copy(), jf)

    other, Jf = rows(q)
    _, sv, vt = np.linalg.svd(other)
    basis = vt[: int(np.sum(sv > 1e-9))]  # independent rows spanning the closure + held constraints
    proj = basis @ np.linalg.pinv(other)
    eps = 1e-6

    def cv(qq):
        o, j = rows(qq)
        return np.concatenate([proj @ (o @ v), j @ v])

    drift = (cv(q + eps * v) - cv(q - eps * v)) / (2 * eps)
    C = np.vstack([basis, Jf])
    nc = C.shape[0]
    m = pin.crba(robot.model, robot.data, q)
    m = np.triu(m) + np.triu(m, 1).T
    tau = np.zeros(robot.model.nv)
    tau[robot.v_index[f"{side}_thigh_front"]] = tau_segments[0]
    tau[robot.v_index[f"{side}_thigh_back"]] = tau_segments[1]
    kkt = np.block([[m, C.T], [C, np.zeros((nc, nc))]])
    sol = np.linalg.solve(kkt, np.concatenate([tau - nonlinear_effects(robot, q, v), -drift]))
    # M qdd + nle = tau - C^T lambda: the force on the foot is -lambda
    return (-sol[-2:], sol[:robot.model.nv]) if accelerations else -sol[-2:]


@pytest.mark.parametrize("solver", ["kkt", "qp"])
def test_stance_torques_produce_the_grf_on_the_full_model(robot, rng, solver):
    """The stance controller's torques, applied to the full model with the foot held, produce the
    GRF it asked for: GRF* when the torques are within the limit, and otherwise the GRF its
    distribution reports (eq. (4) solved for F at the limited torques), and the segment
    accelerations it reports (``segment_accelerations``: eq. (4)'s ydd mapped to the two segment
    joints, the load accelerations of the SEAs' feed-forward). All are direct linear solves; the
    drift's central differences leave ~1e-9: tolerance 1e-6 N on forces of ~1000 N and 1e-5 rad/s^2
    on accelerations of 1-100 rad/s^2. Random closure-consistent states with the five stance joints
    moving."""
    sc = StanceController(robot, P.with_(distribution={"solver": solver}), torque_limit=250.0)
    seen = set()
    for i in range(8):
        side = "left" if i % 2 else "right"
        q = random_configuration(robot, rng, max_spring_deflection=0.0)
        v = full_velocity(robot, rng.normal(scale=0.5, size=13))
        v = reduction_matrix(robot, side) @ np.array([v[robot.v_index[n]] for n in stance_joints(side)])
        t = stance_terms(robot, q, v, side)
        F = np.array([rng.normal(scale=80), rng.uniform(200, 1400)])
        tau_star, tau, achieved, sat, ydd = sc.torques(t, F)
        seen.add(sat)
        force, qdd = _foot_constraint_force(robot, q, v, side, tau, accelerations=True)
        np.testing.assert_allclose(force, achieved, atol=1e-6)
        seg = [qdd[robot.v_index[f"{side}_thigh_{part}"]] for part in ("front", "back")]
        np.testing.assert_allclose(segment_accelerations(t, ydd), seg, atol=1e-5)
        assert np.max(np.abs(seg)) > 1.0  # the check is not on a leg at rest
        if not sat:
            np.testing.assert_allclose(force, F, atol=1e-6)
        else:
            assert np.max(np.abs(tau)) == pytest.approx(250.0, rel=1e-9)
    assert seen == {True, False}


def test_segment_accelerations_of_the_lumped_coordinates_by_finite_differences(rng):
    """Lumped model, y = [x, y, L, gamma, theta]: the segment angles theta_f,b = (gamma - theta) -+
    acos(L / 2 l_s) along y(t) = y + ydot t + ydd t^2 / 2, second central difference with step 1e-4
    (truncation ~1e-7, round-off ~1e-8 on angles of ~3 rad): tolerance 1e-5 rad/s^2."""
    ls = 0.5

    def angles(y):
        half = math.acos(y[2] / (2 * ls))
        phi = y[3] - y[4]
        return np.array([phi - half, phi + half])

    for _ in range(20):
        y = np.array([0.0, 1.0, rng.uniform(0.6, 0.95), rng.uniform(1.2, 1.9), rng.uniform(-0.3, 0.3)])
        yd, ydd = rng.normal(scale=[1, 1, 0.8, 2, 1]), rng.normal(scale=[5, 5, 20, 40, 20])
        terms = LumpedStanceTerms(np.eye(5), np.zeros(5), np.zeros((2, 5)), np.zeros(2), np.zeros((5, 2)), y, yd)
        h = 1e-4
        at = lambda t: angles(y + yd * t + 0.5 * ydd * t * t)  # noqa: E731
        fd = (at(h) - 2 * at(0.0) + at(-h)) / h**2
        np.testing.assert_allclose(segment_accelerations(terms, ydd, ls), fd, atol=1e-5)


def test_lumped_model_close_to_the_full_model(robot, single_stance):
    """The authors' lumped eq. (4) (M = diag(60.412, 60.412, 2.3, 0.294, 4.0), their S and J with
    d = 0.1 m) against the full model at single stance for a vertical 700 N GRF: the segment torques
    agree within 5 % (measured 3 %: the boom's inertia and the COM offset d = 0.1 vs 0.11 m), the
    vertical COM accelerations within 1.5 m/s^2 (the boom's mass and g_red vs the model's)."""
    e = single_stance
    full = StanceController(robot, P)
    lumped = StanceController(robot, P.with_(stance={"dynamics": "lumped"}))
    F = np.array([0.0, 700.0])
    a = solve_stance_inverse_dynamics(full.terms(e, "left"), F)
    b = solve_stance_inverse_dynamics(lumped.terms(e, "left"), F)
    np.testing.assert_allclose(b.tau, a.tau, rtol=0.05)
    assert abs(a.ydd[1] - b.ydd[1]) < 1.5


def test_stance_step_signals(robot, single_stance):
    """One step from an estimate: the target is the rotated spring GRF inside the friction cone,
    the stiffness is k0 for dE = 0, and the torques push the leg (tau_f > 0 > tau_b: extension)."""
    out = StanceController(robot, P).step(single_stance, "left", 0.0)
    assert out.stiffness == SP.stiffness
    assert np.linalg.norm(out.grf_target) == pytest.approx(np.linalg.norm(out.grf_spring), rel=1e-12)
    assert out.virtual_length < SP.rest_length and out.grf_target[1] > 0
    assert out.tau[0] > 0 > out.tau[1]
