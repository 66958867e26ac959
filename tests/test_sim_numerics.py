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
from conftest import require_compiled_core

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
    """An undamped linear spring keeps its energy under the trapezoidal velocity update: within
    1e-4 (99.99 %) over 0.3 s (a running stance) at 0.5 and 1 ms; measured +1.4e-5 and +5.3e-5
    (the O(dt^2) error of the nonlinear multibody part, evaluated at the half drift with the
    predicted mid-step velocity; the linearised-Coriolis version before lost 3e-5 and 1.1e-4). The
    first-order scheme keeps 1.3 % and 0.03 % (numerical damping ratio omega dt / 2 on the 25-29 Hz
    modes): the test tells them apart."""
    kept = _ringing_energy(weightless, dt, "midpoint")
    assert abs(kept - 1.0) <= 1e-4, kept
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
    per second and max deviation <= 2e-5 of E (measured -1.7e-8 /s and 9.0e-7); the first-order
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
    scheme at 1/16 ms: midpoint order 2 (measured errors 3.6e-6, 8.8e-7, 2.1e-7 rad: orders 2.02,
    2.07), euler order 1 (3.4e-3, 1.6e-3, 6.8e-4 rad: 1.08, 1.22)."""
    def final(dt):
        plant, st = _swing_plant(robot, dt, integrator)
        for _ in range(int(round(0.5 / dt))):
            plant.step(st, Command())
        return st.q.copy()

    ref = final(1e-3 / 16)
    errs = [np.max(np.abs(final(dt) - ref)) for dt in (1e-3, 5e-4, 2.5e-4)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert all(order_range[0] <= o <= order_range[1] for o in orders), (errs, orders)


def _drop(robot, dt, drop=0.03, speed=0.0, seconds=1.0, ground=None, friction=True, record=False,
          backend=None, air=False):
    """A drop of ``drop`` m onto flat ground (negative: the feet start inside it), moving forward at
    ``speed`` m/s (boom yaw), SEA actuators (gearbox friction on unless ``friction`` is False)
    under the standing controller at 1 kHz (rotor damping for the leaf springs), no sensor noise;
    ``air``: the ground 10 m down. Returns (plant, state, per-foot records when ``record``: contact
    point, slip speed |v_t|, normal force and mode after each plant step, the touchdown anchor)."""
    params = _params(dt)
    if ground is not None:
        params = dataclasses.replace(params, ground=ground)
    acts = load_actuator_params()
    if not friction:
        acts = acts.with_(friction={"breakaway_torque": 0.0, "coulomb_torque": 0.0, "viscous": 0.0})
    plant = Plant(robot, params, FlatTerrain(-10.0) if air else None, SeaActuators(robot, acts),
                  backend=backend)
    v0 = np.zeros(robot.model.nv)
    v0[robot.v_index["boom_yaw"]] = speed / robot.travel_radius
    st = plant.initial_state(standing_configuration(robot, ground_height=0.0 if air else drop), v0)
    ctrl = StandingController(spring_damping=130.0)
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    n = int(round(1e-3 / dt))
    rec = {s: {"p": [], "v": [], "fn": [], "mode": [], "anchor": None} for s in ("left", "right")}
    for _ in range(int(round(seconds * 1000))):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        if not record:
            plant.step_n(st, cmd, n)
            continue
        for _ in range(n):
            plant.step(st, cmd)
            for side, r in rec.items():
                cf, _, point, vc = plant.last["feet"][side]
                c = st.contacts[side]
                r["p"].append(point[:2].copy())
                r["v"].append(math.hypot(vc[0], vc[1]))
                r["fn"].append(float(cf.force[2]))
                r["mode"].append(c.mode)
                if r["anchor"] is None and c.mode != "none":
                    r["anchor"] = c.anchor.copy()
    return plant, st, rec


def _zigzag(x):
    """Step-to-step alternation of a sampled signal: at each interior sample where the signal turns
    (its two differences of opposite sign), the smaller of the two differences; else 0."""
    x = np.asarray(x)
    d1, d2 = x[1:-1] - x[:-2], x[2:] - x[1:-1]
    return np.where(d1 * d2 < 0, np.minimum(np.abs(d1), np.abs(d2)), 0.0)


def _slides(rec):
    """Each foot's slide: the distance from its touchdown anchor to its contact point at the end."""
    return {s: float(np.linalg.norm(r["p"][-1] - r["anchor"])) for s, r in rec.items()}


# the slides (mm) at 1, 0.5 ms and 1/16 ms, measured (left, right)
_SLIDES = {0.0: ((1.34, 0.79), (1.34, 0.78), (1.34, 0.78)),
           1.2: ((5.92, 15.82), (5.93, 15.94), (5.94, 16.09))}


@pytest.mark.parametrize("speed, seconds", [(0.0, 0.4), (1.2, 0.3)])
def test_stick_slip_slide_converges_in_dt(robot, speed, seconds):
    """The 3 cm drop under the standing controller (SEA, gearbox friction on), vertical and at
    1.2 m/s forward: each foot's slide (touchdown anchor to contact point, over the first stance:
    0.4 s; moving, 0.3 s, before the feet lift again) at dt = 1 and 0.5 ms is within 10 % of its
    value at 1/16 ms, and the slip speed never alternates from step to step by more than 10 % of
    its mean over the slipping steps. Measured (mm, left / right): vertical 1.34 / 0.79, 1.34 /
    0.78, 1.34 / 0.78 (the feet touch down moving 0.3 m/s sideways, stick 1.9 ms, slip 2.2 ms);
    moving 5.92 / 15.82, 5.93 / 15.94, 5.94 / 16.09; alternation <= 1.4 % of the mean. With the
    stick/slip decided at the step's start (the previous law's discretisation) the vertical drop
    slid 11.3 / 3.8 mm at 1 ms, 1.8 / 0.8 at 0.5 ms, with the slip speed alternating 2.4-2.7 times
    its mean. Compiled core (tested equal to the Python plant below)."""
    require_compiled_core()
    ref = _slides(_drop(robot, 1e-3 / 16, speed=speed, seconds=seconds, record=True,
                        backend="compiled")[2])
    assert min(ref.values()) > 5e-4, ref  # the feet did slide
    for dt in (1e-3, 5e-4):
        rec = _drop(robot, dt, speed=speed, seconds=seconds, record=True, backend="compiled")[2]
        got = _slides(rec)
        for side in ("left", "right"):
            assert abs(got[side] - ref[side]) <= 0.1 * ref[side], (dt, side, got, ref)
            r = rec[side]
            slip = np.array(r["mode"]) == "slip"
            assert slip.any()
            v = np.array(r["v"])
            inner = slip[1:-1] & slip[:-2] & slip[2:]
            alternation = _zigzag(v)[inner]
            assert alternation.max(initial=0.0) <= 0.1 * v[slip].mean(), (dt, side)


@pytest.mark.parametrize("dt", [1e-3, 5e-4])
def test_foot_started_inside_the_ground_settles_without_force_alternation(robot, dt):
    """The robot started with its feet 1 cm inside the ground (standing controller, SEA): after
    50 ms the normal force of each foot never alternates from step to step by more than 0.1 % of
    its mean, over 0.5 s, and the feet stick throughout (measured: at most 2.1e-4 of the mean, the
    turning points of the slow settling oscillation, which _zigzag also counts). The
    previous discretisation (the contact damping k_n d / v_max ~ 4e4 N s/m at the trapezoidal
    weight dt/2, whose amplification tends to -1) made it jump 0 <-> 410 N at every step for 2 s
    at 1 ms, and slipped 73-100 % of the steps."""
    require_compiled_core()
    _, st, rec = _drop(robot, dt, drop=-0.01, seconds=0.5, record=True, backend="compiled")
    late = int(round(0.05 / dt))
    for side, r in rec.items():
        fn = np.array(r["fn"][late:])
        assert fn.min() > 50.0  # loaded throughout
        assert _zigzag(fn).max() <= 1e-3 * fn.mean(), side
        assert set(r["mode"]) == {"stick"}, set(r["mode"])


@pytest.mark.parametrize("drop, speed", [(0.03, 0.0), (0.03, 1.2), (-0.01, 0.0)])
def test_contact_solve_compiled_equals_python(robot, drop, speed):
    """The implicit contact solve, the touchdown located within the step and the split transient
    steps: the compiled core and the Python plant over 0.15 s of each drop at 1 ms, to 1e-11 (rad,
    rad/s; measured 5e-14), the midpoint predictor a_prev = dv / dt to 1e-8 rad/s^2 (the velocity
    difference over a step of 1 ms or a substep; measured 3e-11), with the same contact modes and
    anchors."""
    require_compiled_core()
    (_, sa, _), (_, sb, _) = (_drop(robot, 1e-3, drop, speed, 0.15, backend=b)
                              for b in ("python", "compiled"))
    assert np.max(np.abs(sa.q - sb.q)) < 1e-11 and np.max(np.abs(sa.v - sb.v)) < 1e-11
    assert np.max(np.abs(sa.a_prev - sb.a_prev)) < 1e-8
    for side in ("left", "right"):
        a, b = sa.contacts[side], sb.contacts[side]
        assert a.mode == b.mode != "none"
        np.testing.assert_allclose(a.anchor, b.anchor, rtol=0, atol=1e-12)


def _errors(robot, case_kw, dts=(1e-3, 5e-4, 2.5e-4), seconds=1.0):
    """Max error of the independent coordinates and of the COM height at ``seconds`` for each dt,
    against 1/32 ms (compiled core)."""
    def final(dt):
        plant, st, _ = _drop(robot, dt, seconds=seconds, backend="compiled", **case_kw)
        q, _ = plant.full(st)
        return st.q.copy(), com_state(robot, q).z

    qr, zr = final(1e-3 / 32)
    out = [final(dt) for dt in dts]
    return (np.array([np.max(np.abs(q - qr)) for q, _ in out]),
            np.array([abs(z - zr) for _, z in out]))


def test_sea_in_the_air_with_gearbox_friction_converges_at_second_order(robot):
    """The SEA robot in the air (ground 10 m down) under the standing controller for 1 s, the
    gearbox friction on (its Stribeck curve is smooth: tanh-regularised): the independent
    coordinates converge at order >= 1.6 between 1, 0.5 and 0.25 ms against 1/32 ms (measured
    errors 2.2e-6, 6.7e-7, 1.8e-7 rad, orders 1.72, 1.86; with the friction off 1.9e-7, 5.5e-8,
    1.5e-8 rad, orders 1.80, 1.85, reaching 1.95 and 2.05 at 0.25 -> 0.125 -> 0.0625 ms against
    1/64 ms: second order, with a smaller constant than the friction's)."""
    require_compiled_core()
    eq, _ = _errors(robot, {"air": True})
    orders = np.log2(eq[:-1] / eq[1:])
    assert orders.min() >= 1.6, (eq, orders)


@pytest.mark.parametrize("kw, bound", [({"drop": 0.03}, 1e-5), ({"drop": 0.03, "speed": 1.2}, 5e-5)])
def test_contact_converges_at_first_order(robot, kw, bound):
    """With ground contact the scheme is first order: the contact damping is backward Euler (for
    the stiff normal and stiction dampers, see Plant._solve_contacts), the stick <-> slip switches
    are jumps of the law located at a step's (or substep's) end, and impacts are resolved at 20 um
    of foot travel per substep whatever dt. The COM height at the end of a 3 cm drop and stand (1 s)
    and of the same drop at 1.2 m/s (0.3 s; the feet skid at impact), paper friction, gearbox
    friction on, against 1/32 ms: the error at 1 ms is below ``bound`` and it shrinks with dt at a
    least-squares order >= 0.8 over 1, 0.5, 0.25 ms. Measured: 4.9e-6, 2.2e-6, 8.5e-7 m (order
    1.27) and 2.6e-5, 1.2e-5, 6.2e-6 m (order 1.05); the joint angles' errors there are 2.0e-5,
    8.3e-6, 4.7e-6 rad and 7.8e-5, 8.1e-5, 6.4e-5 rad (the skid's transitions, at substeps of a
    fixed length, dominate at these steps)."""
    require_compiled_core()
    seconds = 0.3 if kw.get("speed") else 1.0
    dts = np.array([1e-3, 5e-4, 2.5e-4])
    _, ez = _errors(robot, kw, tuple(dts), seconds)
    order = np.polyfit(np.log(dts), np.log(ez), 1)[0]
    assert ez[0] <= bound and order >= 0.8, (ez, order)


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

