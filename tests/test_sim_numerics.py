"""The plant's time stepping, contact point and geared rotors, against conservation laws, analytic
results and converged references (the plant-numerics issue).

The two schemes are ``midpoint`` (second order, the default) and ``euler`` (linearly implicit Euler,
first order); see atrias_pin/sim/plant.py and docs/architecture.md. Tests with the ``backend``
fixture (conftest.py) run on both plant backends; the joint springs below are a custom actuator
model, which the compiled core calls from Python at every step.
"""

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from atrias_pin.control import StandingController
from atrias_pin.interface import Command, Measurement
from atrias_pin.model import com_state, full_configuration, leg_configuration, standing_configuration
from atrias_pin.model import load_robot
from atrias_pin.sim import (FlatTerrain, Plant, SeaActuators, load_actuator_params, load_sim_params,
                            make_actuators)

PARAMS = load_sim_params()
QUIET = dataclasses.replace(PARAMS, sensors=dataclasses.replace(PARAMS.sensors, noise_std=0.0))


def _params(dt, integrator="midpoint", **kw):
    return QUIET.with_step(dt=dt, integrator=integrator, **kw)


def _no_stops(plant):
    plant.stop_rows = np.zeros((0, plant.n))
    plant.stop_lower = plant.stop_upper = np.zeros(0)
    return plant


@pytest.fixture(scope="module")
def weightless():
    """The robot with gravity and the counterweight switched off (a separate model: the session's
    robot fixture stays untouched)."""
    r = load_robot("paper")
    r.model.gravity.linear[:] = 0.0
    r.counterweight_mass = 0.0
    return r


def _ringing_energy(robot, dt, integrator, seconds=0.3):
    """Leaf springs ringing: zero gravity, spring damping b = 0, no gearbox friction, zero command,
    the ground 10 m below; two rotors deflected 0.05 and 0.04 rad from their segments."""
    acts = load_actuator_params().with_(
        sea={"damping": 0.0}, friction={"breakaway_torque": 0.0, "coulomb_torque": 0.0, "viscous": 0.0})
    plant = Plant(robot, _params(dt, integrator), FlatTerrain(-10.0), SeaActuators(robot, acts))
    c = {"boom_roll": 0.3}
    for side, angle in (("left", np.pi - 0.2), ("right", np.pi + 0.2)):
        c.update(leg_configuration(robot, side, 0.8, angle))
    c["left_motor_front"] += 0.05
    c["right_motor_back"] -= 0.04
    st = plant.initial_state(full_configuration(robot, c))
    e0 = plant.energy(st)
    for _ in range(int(round(seconds / dt))):
        plant.step(st, Command())
    return plant.energy(st) / e0


@pytest.mark.parametrize("dt", [5e-4, 1e-3])
def test_undamped_leaf_springs_keep_their_energy(weightless, backend, dt):
    """An undamped linear spring keeps its energy under the trapezoidal velocity update: >= 99 % over
    0.3 s (a running stance) at 0.5 and 1 ms; measured 99.997 % and 99.989 %, the rest being the
    O(dt^2) error of the nonlinear multibody part. The first-order scheme keeps 1.3 % and 0.03 %
    (numerical damping ratio omega dt / 2 on the 25-29 Hz modes): the test tells them apart."""
    kept = _ringing_energy(weightless, dt, "midpoint")
    assert kept >= 0.99, kept
    assert abs(kept - 1.0) < 1e-3
    assert _ringing_energy(weightless, dt, "euler") < 0.05


class JointSprings:
    """Linear springs on the independent coordinates, handed to the plant as an actuator model with
    their stiffness Jacobian: tau = K (q - q0) in full coordinates with K = -P^T diag(k) P, P the
    left inverse of the closure map (q_ind = P q)."""

    name = "joint-springs"

    def __init__(self, robot, q0, k):
        P = np.linalg.pinv(robot.independent_matrix)
        self.K = -P.T @ np.diag(k) @ P
        self.q0 = q0.copy()

    def initial_state(self, q):
        return {}

    def forces(self, state, command, q, v, dt):
        return self.K @ (q - self.q0), self.K, None

    def advance(self, *args):
        pass

    def signals(self, *args):
        return {}

    def spring_energy(self, q):
        d = q - self.q0
        return float(-0.5 * d @ self.K @ d)


def _swing_plant(robot, dt, integrator):
    """A passive swing with gravity, held up by joint springs: boom roll 3000 N m/rad, every other
    joint but the free boom yaw 20 N m/rad; no contact (ground 10 m down), hard stops removed, the
    boom turning at 0.5 rad/s."""
    c = {"boom_roll": 0.5, "torso_pitch": 0.1}
    c.update(leg_configuration(robot, "left", 0.75, np.pi - 0.3, 0.05))
    c.update(leg_configuration(robot, "right", 0.8, np.pi + 0.25, 0.03))
    rest = dict(c, boom_roll=0.45, torso_pitch=0.0)
    for side in ("left", "right"):
        for j, dq in (("thigh_front", 0.1), ("thigh_back", -0.05), ("motor_front", 0.1),
                      ("motor_back", -0.05)):
            rest[f"{side}_{j}"] += dq
    names = robot.independent_joints
    k = np.array([0.0 if n == "boom_yaw" else 3000.0 if n == "boom_roll" else 20.0 for n in names])
    plant = _no_stops(Plant(robot, _params(dt, integrator), FlatTerrain(-10.0),
                            JointSprings(robot, full_configuration(robot, rest), k)))
    st = plant.initial_state(full_configuration(robot, c))
    st.v[names.index("boom_yaw")] = 0.5
    return plant, st


def test_passive_swing_on_joint_springs_conserves_energy(robot, backend):
    """5 s of a conservative swing at dt = 0.5 ms: energy drift (least-squares slope) <= 1e-6 of E
    per second and max deviation <= 2e-5 of E (measured 1.1e-7 /s and 7.0e-7); the first-order
    scheme drifts -1.2e-3 /s."""
    plant, st = _swing_plant(robot, 5e-4, "midpoint")
    e0 = plant.energy(st)
    energy = []
    for _ in range(10000):
        plant.step(st, Command())
        energy.append(plant.energy(st))
    assert all(c.mode == "none" for c in st.contacts.values())
    t = 5e-4 * np.arange(1, len(energy) + 1)
    drift = np.polyfit(t, np.array(energy) - e0, 1)[0] / abs(e0)
    deviation = np.max(np.abs(np.array(energy) - e0)) / abs(e0)
    assert abs(drift) <= 1e-6, drift
    assert deviation <= 2e-5, deviation


@pytest.mark.parametrize("integrator, order_range", [("midpoint", (1.8, 2.3)), ("euler", (0.8, 1.3))])
def test_passive_swing_convergence_order(robot, backend, integrator, order_range):
    """Independent coordinates after 0.5 s of the swing at dt = 1, 0.5, 0.25 ms against the same
    scheme at 1/16 ms: midpoint order 2 (measured 2.00 and 2.02 over 1 s), euler order 1."""
    def final(dt):
        plant, st = _swing_plant(robot, dt, integrator)
        for _ in range(int(round(0.5 / dt))):
            plant.step(st, Command())
        return st.q.copy()

    ref = final(1e-3 / 16)
    errs = [np.max(np.abs(final(dt) - ref)) for dt in (1e-3, 5e-4, 2.5e-4)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert all(order_range[0] <= o <= order_range[1] for o in orders), (errs, orders)


def _drop_and_stand_height(robot, dt, ground, seconds=1.0):
    """COM height (m) after ``seconds`` of a 3 cm drop onto flat ground with SEA actuators under the
    standing controller at 1 kHz (with rotor damping for the leaf springs), no sensor noise."""
    params = dataclasses.replace(_params(dt), ground=ground)
    plant = Plant(robot, params, actuators=make_actuators(robot, "sea"))
    st = plant.initial_state(standing_configuration(robot, ground_height=0.03))
    ctrl = StandingController(spring_damping=130.0)
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    n = int(round(1e-3 / dt))
    modes = set()
    for _ in range(int(round(seconds * 1000))):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        for _ in range(n):
            plant.step(st, cmd)
            modes |= {c.mode for c in st.contacts.values()}
    q, _ = plant.full(st)
    return com_state(robot, q).z, modes


def test_drop_and_stand_with_sea_converges_at_second_order(robot, backend):
    """COM height at 1 s of a drop-and-stand with SEA actuators against a 1/32 ms reference: the
    least-squares order over 0.5, 0.25, 0.125 ms is >= 1.8 (measured errors 1.2e-5, 2.0e-6, 3.9e-7 m:
    order 2.45). Friction is raised (mu 3) so that the feet never slip: a stick <-> slip switch is a
    jump of the friction law (the slide force replaces the stiction spring, the anchor is re-set where
    the foot re-sticks), which costs O(dt) per switch whatever the scheme; with the paper's mu the
    same drop slips at impact and its measured order is not a clean power (docs/architecture.md).
    Touchdown itself is only a kink of the normal law (F = 0 at zero penetration) and keeps order 2."""
    ground = dataclasses.replace(PARAMS.ground, mu_stick=3.0, mu_slide=2.7)
    ref, modes = _drop_and_stand_height(robot, 1e-3 / 32, ground)
    assert "slip" not in modes and "stick" in modes
    dts = np.array([5e-4, 2.5e-4, 1.25e-4])
    errs = np.array([abs(_drop_and_stand_height(robot, dt, ground)[0] - ref) for dt in dts])
    order = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert order >= 1.8, (errs, order)


# ------------------------------------------------------------------------------ contact point
class _Vault:
    """One-legged stance on the boom (truth-state PD, for plant tests): the left leg held at 0.9 m
    (F = 2e4 (0.9 - L) - 300 Ldot + 400 N) with the trunk upright through the hip torque (1500 theta
    + 150 thetadot), the right leg retracted to 0.6 m by a segment PD, abduction held at 0."""

    def __init__(self, robot):
        from atrias_pin.model import segment_angles

        self.ix = {n: i for i, n in enumerate(robot.independent_joints)}
        self.swing = dict(zip(("front", "back"), segment_angles(0.6, np.pi)))

    def __call__(self, st):
        from atrias_pin.interface import ACTUATORS
        from atrias_pin.model import segment_torques

        ix, q, v = self.ix, st.q, st.v
        tf, tb = q[ix["left_thigh_front"]], q[ix["left_thigh_back"]]
        L = np.cos((tb - tf) / 2)
        Ldot = -0.5 * np.sin((tb - tf) / 2) * (v[ix["left_thigh_back"]] - v[ix["left_thigh_front"]])
        hip = 1500 * q[ix["torso_pitch"]] + 150 * v[ix["torso_pitch"]]
        t = dict(zip(("left_front", "left_back"),
                     segment_torques(2e4 * (0.9 - L) - 300 * Ldot + 400, hip, tf, tb)))
        for part, target in self.swing.items():
            j = ix[f"right_thigh_{part}"]
            t[f"right_{part}"] = 300 * (target - q[j]) - 20 * v[j]
        for side in ("left", "right"):
            j = ix[f"{side}_hip_abduction"]
            t[f"{side}_abduction"] = -1000 * q[j] - 56.6 * v[j]
        return Command(np.array([float(t[a]) for a in ACTUATORS]))


def test_rolling_foot_sticks_and_its_anchor_follows_the_rolling(robot, backend):
    """The robot stands on its left foot, slightly ahead of it, and vaults forward over it for 1 s
    like a running stance: the foot sphere (r = 2 cm) turns by 0.18 rad and rolls 3.6 mm. The contact
    law acts at the sphere's lowest point with the *material* point's velocity, so the foot stays
    stuck and the stiction anchor moves with the rolling: by r times the foot's rotation about the
    horizontal axes (rolling without slip, analytic), within 1 % (measured 0.03 %: the O(dt^2) of the
    anchor's update). At the sphere's centre, the stiction spring would instead have been stretched by
    the 3.6 mm of rolling: 200 N of spurious tangential force (slip at the paper's friction when the
    leg is lightly loaded)."""
    plant = Plant(robot, _params(5e-4), actuators=make_actuators(robot, "ideal"))
    q0 = standing_configuration(robot, leg_length=0.9, swing_leg_length=0.6, swing_side="right",
                                leg_angles={"left": np.pi + 0.05, "right": np.pi})
    st = plant.initial_state(q0)
    control = _Vault(robot)

    def foot_rotation():
        pin.framesForwardKinematics(plant.model, plant.data, plant.Ap @ st.q)
        return plant.data.oMf[robot.frame_id["left_foot"]].rotation.copy()

    for _ in range(40):  # touch down and load the foot
        plant.step(st, control(st))
    anchor0, R0 = st.contacts["left"].anchor.copy(), foot_rotation()
    modes, slip_displacement = set(), 0.0
    for _ in range(1960):
        plant.step(st, control(st))
        contact = st.contacts["left"]
        modes.add(contact.mode)
        point = plant.last["feet"]["left"][2]
        if contact.mode == "stick":
            slip_displacement = max(slip_displacement, float(np.linalg.norm(point[:2] - contact.anchor)))
    assert modes == {"stick"} and st.contacts["right"].mode == "none"
    w = pin.log3(foot_rotation() @ R0.T)  # the foot's rotation since touchdown (world axes)
    expected = plant.foot_radius * np.array([w[1], -w[0]])
    assert np.linalg.norm(expected) > 3e-3, w  # it did roll
    shift = st.contacts["left"].anchor - anchor0
    assert np.linalg.norm(shift - expected) < 0.01 * np.linalg.norm(expected), (shift, expected)
    assert slip_displacement < 1.5e-3  # what the stiction spring carries: |F_t| / k_t < 85 N / k_t


# ------------------------------------------------------------------------------ geared rotors
def test_geared_rotor_couples_to_its_carrier_by_j_times_n(robot):
    """Kinetic energy of a rotor geared N:1 to an output that turns relative to its carrier:
    J (omega_c + N thetadot)^2 / 2. So the reduced mass matrix couples the torso pitch (the hip shaft
    turns with it, about the rotor's axis) and the motor coordinate by J N = 0.0015 x 50 = 0.075 kg m^2
    with ``geared`` rotors, by J = 0.0015 with ``armature`` (the robot model's approximation); the
    motor's own entry is J N^2 = 3.75 in both (to 1e-12: the same inertia, two parametrisations)."""
    q = standing_configuration(robot)
    names = robot.independent_joints
    for model_name, coupling in (("geared", 0.075), ("armature", 0.0015)):
        plant = Plant(robot, _params(5e-4, rotor_model=model_name))
        qp = plant.Ap @ plant.initial_state(q).q
        M = plant.Apt @ pin.crba(plant.model, plant.data, qp) @ plant.Ap
        for motor in ("left_motor_front", "right_motor_back"):
            m = names.index(motor)
            assert M[names.index("torso_pitch"), m] == pytest.approx(coupling, abs=1e-12)
            seg = names.index(motor.replace("motor", "thigh"))
            assert M[seg, m] == pytest.approx(0.0, abs=1e-12)  # rotor and segment: no inertial link
            assert M[m, m] == pytest.approx(3.75, abs=1e-12)

