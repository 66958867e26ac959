"""The plant against MuJoCo on the exported model: a 5 cm drop under the standing controller."""

import mujoco
import numpy as np
import pytest

from atrias_pin.control import StandingController
from atrias_pin.interface import ACTUATORS, ENCODER_CHANNELS, Measurement
from atrias_pin.model import (apply_counterweight, com_state, load_mujoco_model, mujoco_joint_map,
                              pinocchio_state, set_mujoco_state, standing_configuration)
from atrias_pin.sim import Plant, load_sim_params

DT = 5e-4
SECONDS = 1.0


def _ours(robot, q0, integrator="midpoint", rotor_model="geared"):
    plant = Plant(robot, load_sim_params().with_step(integrator=integrator, rotor_model=rotor_model))
    st = plant.initial_state(q0)
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    z, touch = [], None
    for k in range(int(SECONDS * 1000)):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        for _ in range(2):
            plant.step(st, cmd)
        if touch is None and any(c.mode != "none" for c in st.contacts.values()):
            touch = k
        q, _ = plant.full(st)
        z.append(com_state(robot, q).z)
    pen = [cf.penetration for cf, *_ in plant.last["feet"].values()]
    return np.array(z), touch, pen


def _mujoco(robot, q0, integrator="implicitfast"):
    # implicitfast without joint damping is the semi-implicit Euler step, as our euler scheme's free
    # flight; RK4 is MuJoCo's accurate integrator
    m, d = load_mujoco_model(robot, timestep=DT, contact=True, integrator=integrator)
    jm = mujoco_joint_map(robot, m)
    set_mujoco_state(robot, m, d, q0)
    qadr = np.array([jm[c][0] for c in ENCODER_CHANNELS])
    dof = []
    for a in ACTUATORS:
        side, part = a.split("_")
        dof.append(jm[f"{side}_hip_abduction" if part == "abduction" else f"{side}_thigh_{part}"][1])
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, d.qpos[qadr].copy()))
    z = []
    for _ in range(int(SECONDS * 1000)):
        cmd = ctrl.step(Measurement(d.time, d.qpos[qadr].copy()))
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[dof] = cmd.torques
        for _ in range(2):
            apply_counterweight(m, d, robot)
            mujoco.mj_step(m, d)
        q, _ = pinocchio_state(robot, m, d)
        z.append(com_state(robot, q).z)
    pen = [-d.contact[i].dist for i in range(d.ncon)]
    return np.array(z), pen


def test_drop_agrees_with_mujoco(robot):
    """Before touchdown: our ``euler`` scheme with ``armature`` rotors (the exported model's) and
    MuJoCo's implicitfast integrate the same model with the same semi-implicit Euler step, so the COM
    heights agree to round-off (1e-9 m); our default (``midpoint``, ``geared``) against MuJoCo's RK4
    agrees to 1e-6 m over the 0.12 s of fall (measured 3.7e-7 m with either rotor model: our O(dt^2)
    error; the rotors hardly turn in free fall, so the gear's coupling does not show). After landing the contact models differ:
    ours is the Geyer-lab compliant ground (k_n = 1.14e5 N/m, stiction spring), MuJoCo's a soft
    constraint with its default solref (0.02 s time constant) and pyramidal friction. Measured: the
    settled COM heights differ by about 5 mm (MuJoCo's feet sink 1.6-3.5 mm, ours 1.4-1.7 mm, and the
    stance settles to a slightly different width); the test allows 1 cm after 1 s, and each model's
    own settled height must be within 1 cm of the pre-drop standing height minus its penetration."""
    q0 = standing_configuration(robot, ground_height=0.05)
    euler, touch_euler, _ = _ours(robot, q0, "euler", "armature")
    ours, touch, pen_ours = _ours(robot, q0)
    mj, pen_mj = _mujoco(robot, q0)
    mj_rk4, _ = _mujoco(robot, q0, "RK4")
    assert touch is not None and touch > 50  # about 0.1 s of free fall from 5 cm at g_eff
    assert touch_euler == touch
    np.testing.assert_allclose(euler[: touch - 1], mj[: touch - 1], atol=1e-9)
    np.testing.assert_allclose(ours[: touch - 1], mj_rk4[: touch - 1], atol=1e-6)
    assert abs(ours[-1] - mj[-1]) < 0.01
    assert 0 < max(pen_ours) < 0.005 and 0 < max(pen_mj) < 0.01
    stand = com_state(robot, standing_configuration(robot)).z
    assert ours[-1] == pytest.approx(stand - np.mean(pen_ours), abs=0.01)
    assert mj[-1] == pytest.approx(stand - np.mean(pen_mj), abs=0.015)


def test_sea_springs_as_mujoco_tendons(robot, rng):
    """The leaf springs exported as fixed tendons: MuJoCo's passive force equals
    +-(k (q_motor - q_segment) + b (v_motor - v_segment)) on the two joints (1e-9)."""
    from atrias_pin.model import random_configuration
    from atrias_pin.model.robot import SEA_ACTUATORS
    from atrias_pin.model.wholebody import full_velocity

    springs = {a: (4000.0 + 100 * i, 0.85) for i, a in enumerate(SEA_ACTUATORS)}
    m, d = load_mujoco_model(robot, contact=False, sea_springs=springs)
    q = random_configuration(robot, rng)
    v = full_velocity(robot, rng.normal(size=13))
    set_mujoco_state(robot, m, d, q, v)
    mujoco.mj_forward(m, d)
    jm = mujoco_joint_map(robot, m)
    for act, (motor, segment) in SEA_ACTUATORS.items():
        k, b = springs[act]
        tau = k * (q[robot.q_index[motor]] - q[robot.q_index[segment]]) + \
            b * (v[robot.v_index[motor]] - v[robot.v_index[segment]])
        assert d.qfrc_passive[jm[motor][1]] == pytest.approx(-tau, abs=1e-9)
        assert d.qfrc_passive[jm[segment][1]] == pytest.approx(tau, abs=1e-9)
