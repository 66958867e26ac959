"""MuJoCo export: the MJCF is the same model as Pinocchio's, checked with MuJoCo's own algorithms.

Independent checks: MuJoCo's compiler, kinematics, mass matrix (``mj_fullM``) and bias forces
(``qfrc_bias``, RNE) against Pinocchio's ``crba`` / ``nonLinearEffects``; Pinocchio's own MJCF parser
on the exported file; and a passive swing integrated by MuJoCo (maximal coordinates, soft loop
closures, RK4) against the minimal-coordinate reference (SciPy DOP853).

Tolerances on the static quantities: both sides are exact recursive algorithms in double precision
on the same numbers (entries of M up to about 300 kg m^2, of the bias up to about 300 N m), so they
agree to roundoff, about 1e-12; 1e-9 leaves room for the different operation orders while any real
modelling difference (a missing product of inertia, a wrong armature) is orders of magnitude above.
"""

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from atrias_pin.model import (counterweight_force, full_configuration, leg_configuration,
                              load_preset_dict, mechanical_energy, random_configuration,
                              robot_from_dict)
from atrias_pin.model.mjcf import (COUNTERWEIGHT_POINT_INERTIA, MjcfExportError,
                                   apply_counterweight, fixed_joint_values, load_mujoco_model,
                                   mujoco_joint_map, mujoco_mass_matrix, pinocchio_state,
                                   pinocchio_to_mujoco_matrix, set_mujoco_state, to_mjcf)
from atrias_pin.model.reference import integrate_passive
from atrias_pin.model.urdf import SIDES

STATIC_TOL = 1e-9  # see the module docstring
HELD = ("boom_yaw", "boom_roll", "torso_pitch")


def _sym(m):
    return np.triu(m) + np.triu(m, 1).T


def _random_state(robot, rng):
    q = random_configuration(robot, rng)
    v = robot.independent_matrix @ rng.normal(scale=2.0, size=robot.nv_independent)
    return q, v


def _body_id(mj_model, name):
    return mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name)


def _site_positions(mj_model, mj_data, names):
    return np.array([mj_data.site_xpos[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, n)]
                     for n in names])


# ---------------------------------------------------------------------------------------- structure
def test_mjcf_compiles_with_the_same_bodies_joints_and_closures(robot):
    mj_model, _ = load_mujoco_model(robot)
    model = robot.model
    assert (mj_model.nq, mj_model.nv, mj_model.njnt) == (17, 17, 17)
    assert mj_model.neq == 2
    np.testing.assert_array_equal(mj_model.opt.gravity, model.gravity.linear)
    jmap = mujoco_joint_map(robot, mj_model)
    assert set(jmap) == set(robot.v_index)
    total_pin = sum(model.inertias[j].mass for j in range(1, model.njoints))
    assert math.isclose(float(np.sum(mj_model.body_mass)), total_pin, rel_tol=1e-14)
    for j in range(1, model.njoints):
        name = model.names[j]
        jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)
        body = mj_model.jnt_bodyid[jid]
        assert mj_model.body_mass[body] == model.inertias[j].mass, name
        np.testing.assert_allclose(mj_model.body_ipos[body], model.inertias[j].lever, atol=1e-15)
        dof = mj_model.jnt_dofadr[jid]
        assert mj_model.dof_armature[dof] == model.armature[robot.v_index[name]], name
        assert mj_model.dof_damping[dof] == 0.0 and mj_model.dof_frictionloss[dof] == 0.0
        assert mj_model.jnt_limited[jid] == 1
        np.testing.assert_array_equal(mj_model.jnt_range[jid],
                                      [model.lowerPositionLimit[robot.v_index[name]],
                                       model.upperPositionLimit[robot.v_index[name]]])
    for side in SIDES:
        gid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, f"{side}_foot")
        assert mj_model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert mj_model.geom_size[gid][0] == robot.params.geometry.foot_radius


def test_joint_map_follows_pinocchio_order(robot):
    # the body tree is written in Pinocchio's depth-first joint order, so the addresses coincide
    mj_model, _ = load_mujoco_model(robot)
    for name, (qa, va) in mujoco_joint_map(robot, mj_model).items():
        assert (qa, va) == (robot.q_index[name], robot.v_index[name])
    np.testing.assert_array_equal(pinocchio_to_mujoco_matrix(robot, mj_model), np.eye(17))


def test_connect_anchors_are_the_closure_frames(robot):
    # MuJoCo derives body2's anchor from the model configuration q = 0: it must be closing_<name>_2
    mj_model, _ = load_mujoco_model(robot)
    for i, c in enumerate(robot.closures):
        f1, f2 = robot.model.frames[c.frame1_id], robot.model.frames[c.frame2_id]
        assert mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_EQUALITY, i) == c.name
        np.testing.assert_allclose(mj_model.eq_data[i, 0:3], f1.placement.translation, atol=1e-15)
        np.testing.assert_allclose(mj_model.eq_data[i, 3:6], f2.placement.translation, atol=1e-12)


def test_sites_follow_pinocchio_frames(robot, rng):
    mj_model, mj_data = load_mujoco_model(robot)
    frames = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(mj_model.nsite)]
    assert {"left_foot", "right_foot", "boom_counterweight", "closing_left_four_bar_1"} <= set(frames)
    for _ in range(5):
        q, v = _random_state(robot, rng)
        set_mujoco_state(robot, mj_model, mj_data, q, v)
        mujoco.mj_forward(mj_model, mj_data)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        expected = np.array([robot.data.oMf[robot.frame_id[n]].translation for n in frames])
        # positions up to 3 m through 5 joints: roundoff ~1e-15 m
        np.testing.assert_allclose(_site_positions(mj_model, mj_data, frames), expected, atol=1e-12)
        assert np.max(np.abs(mj_data.efc_pos[:mj_data.ne])) < 1e-12  # closures closed in MuJoCo too
        q2, v2 = pinocchio_state(robot, mj_model, mj_data)
        np.testing.assert_array_equal(q2, q)
        np.testing.assert_array_equal(v2, v)


def test_contact_flags(robot):
    off, _ = load_mujoco_model(robot, contact=False)
    assert np.all(off.geom_contype == 0) and np.all(off.geom_conaffinity == 0)
    assert off.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    on, _ = load_mujoco_model(robot, contact=True)
    ground = mujoco.mj_name2id(on, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    feet = [mujoco.mj_name2id(on, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_foot") for s in SIDES]

    def collide(a, b):
        return bool((on.geom_contype[a] & on.geom_conaffinity[b])
                    or (on.geom_contype[b] & on.geom_conaffinity[a]))

    assert all(collide(f, ground) for f in feet)
    assert not collide(*feet)
    others = [g for g in range(on.ngeom) if g not in feet + [ground]]
    assert all(on.geom_contype[g] == 0 and on.geom_conaffinity[g] == 0 for g in others)
    no_ground, _ = load_mujoco_model(robot, ground=False)
    assert mujoco.mj_name2id(no_ground, mujoco.mjtObj.mjOBJ_GEOM, "ground") == -1


# ---------------------------------------------------------------------------------------- dynamics
def test_pinocchio_crba_includes_the_armature(robot, rng):
    bare = robot.model.copy()
    bare.armature[:] = 0.0
    q = random_configuration(robot, rng)
    with_arm = _sym(pin.crba(robot.model, robot.data, q))
    without = _sym(pin.crba(bare, bare.createData(), q))
    np.testing.assert_allclose(with_arm - without, np.diag(robot.model.armature), atol=1e-12)
    assert np.max(robot.model.armature) > 1.0  # the sagittal rotors: J N^2 of several kg m^2


def test_mass_matrix_equals_crba(robot, rng):
    mj_model, mj_data = load_mujoco_model(robot)
    for _ in range(10):
        q, v = _random_state(robot, rng)
        set_mujoco_state(robot, mj_model, mj_data, q, v)
        mujoco.mj_forward(mj_model, mj_data)
        m_pin = _sym(pin.crba(robot.model, robot.data, q))  # armature included
        np.testing.assert_allclose(mujoco_mass_matrix(mj_model, mj_data), m_pin, rtol=0,
                                   atol=STATIC_TOL)


def test_bias_forces_equal_nonlinear_effects(robot, rng):
    # the MJCF carries no counterweight by default, so compare with Pinocchio's bare nle
    mj_model, mj_data = load_mujoco_model(robot)
    for _ in range(10):
        q, v = _random_state(robot, rng)
        set_mujoco_state(robot, mj_model, mj_data, q, v)
        mujoco.mj_forward(mj_model, mj_data)
        np.testing.assert_allclose(mj_data.qfrc_bias, pin.nonLinearEffects(robot.model, robot.data,
                                                                           q, v),
                                   rtol=0, atol=STATIC_TOL)


def test_welded_joints_give_the_sub_model(robot, rng):
    q = random_configuration(robot, rng)
    fixed = {n: float(q[robot.q_index[n]]) for n in HELD}
    mj_model, mj_data = load_mujoco_model(robot, fixed_joints=fixed)
    assert (mj_model.nq, mj_model.nv) == (14, 14)
    assert fixed_joint_values(mj_model) == fixed
    v = robot.independent_matrix @ rng.normal(size=13)
    for n in HELD:
        v[robot.v_index[n]] = 0.0
    set_mujoco_state(robot, mj_model, mj_data, q, v)
    mujoco.mj_forward(mj_model, mj_data)
    p = pinocchio_to_mujoco_matrix(robot, mj_model)
    m_pin = _sym(pin.crba(robot.model, robot.data, q))
    np.testing.assert_allclose(mujoco_mass_matrix(mj_model, mj_data), p @ m_pin @ p.T, atol=STATIC_TOL)
    np.testing.assert_allclose(mj_data.qfrc_bias, p @ pin.nonLinearEffects(robot.model, robot.data,
                                                                           q, v), atol=STATIC_TOL)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    feet = [f"{s}_foot" for s in SIDES]
    np.testing.assert_allclose(_site_positions(mj_model, mj_data, feet),
                               [robot.data.oMf[robot.frame_id[f]].translation for f in feet],
                               atol=1e-12)
    q_back, v_back = pinocchio_state(robot, mj_model, mj_data)
    np.testing.assert_allclose(q_back, q, atol=0)
    np.testing.assert_allclose(v_back, v, atol=0)
    bad = q.copy()
    bad[robot.q_index["boom_roll"]] += 0.1
    with pytest.raises(ValueError, match="boom_roll.*welded"):
        set_mujoco_state(robot, mj_model, mj_data, bad, v)


def test_apply_counterweight_gives_the_counterweight_generalised_force(robot, rng):
    assert robot.counterweight_mode == "force"
    mj_model, mj_data = load_mujoco_model(robot)
    for _ in range(5):
        q, v = _random_state(robot, rng)
        set_mujoco_state(robot, mj_model, mj_data, q, v)
        mj_data.xfrc_applied[:] = 0.0
        mujoco.mj_forward(mj_model, mj_data)
        without = mj_data.qfrc_smooth.copy()
        wrench = apply_counterweight(mj_model, mj_data, robot)
        assert np.isclose(wrench[2], -robot.counterweight_mass * robot.gravity, rtol=1e-15)
        mujoco.mj_forward(mj_model, mj_data)
        np.testing.assert_allclose(mj_data.qfrc_smooth - without, counterweight_force(robot, q),
                                   rtol=0, atol=STATIC_TOL)


def test_counterweight_body_is_a_point_mass_at_the_counterweight_frame(robot, rng):
    mj_model, mj_data = load_mujoco_model(robot, counterweight_body=True)
    # Pinocchio model with the same point body appended to the boom tube
    with_cw = robot.model.copy()
    frame = robot.model.frames[robot.counterweight_frame]
    i = COUNTERWEIGHT_POINT_INERTIA
    with_cw.appendBodyToJoint(frame.parentJoint, pin.Inertia(robot.counterweight_mass, np.zeros(3),
                                                             np.eye(3) * i), frame.placement)
    data = with_cw.createData()
    for _ in range(5):
        q, v = _random_state(robot, rng)
        set_mujoco_state(robot, mj_model, mj_data, q, v)
        mujoco.mj_forward(mj_model, mj_data)
        np.testing.assert_allclose(mujoco_mass_matrix(mj_model, mj_data),
                                   _sym(pin.crba(with_cw, data, q)), atol=STATIC_TOL)
        np.testing.assert_allclose(mj_data.qfrc_bias, pin.nonLinearEffects(with_cw, data, q, v),
                                   atol=STATIC_TOL)
        # its weight is the counterweight force of "force" mode
        set_mujoco_state(robot, mj_model, mj_data, q)  # v = 0: the bias is gravity only
        mujoco.mj_forward(mj_model, mj_data)
        np.testing.assert_allclose(
            mj_data.qfrc_bias, pin.computeGeneralizedGravity(robot.model, robot.data, q)
            - counterweight_force(robot, q), atol=STATIC_TOL)
    assert np.all(apply_counterweight(mj_model, mj_data, robot) == 0.0)  # already in the model


def test_body_counterweight_mode_is_exported_in_the_boom_tube():
    preset = load_preset_dict("paper")
    preset["robot"]["boom"]["counterweight_mode"] = "body"
    body_robot = robot_from_dict(preset)
    with pytest.raises(MjcfExportError, match="counterweight_body"):
        to_mjcf(body_robot, counterweight_body=True)
    mj_model, mj_data = load_mujoco_model(body_robot)
    q = random_configuration(body_robot, np.random.default_rng(3))
    set_mujoco_state(body_robot, mj_model, mj_data, q)
    mujoco.mj_forward(mj_model, mj_data)
    np.testing.assert_allclose(mujoco_mass_matrix(mj_model, mj_data),
                               _sym(pin.crba(body_robot.model, body_robot.data, q)), atol=STATIC_TOL)
    assert np.all(apply_counterweight(mj_model, mj_data, body_robot) == 0.0)


def test_export_errors_name_the_parameter(robot):
    with pytest.raises(MjcfExportError, match="timestep = -0.001"):
        to_mjcf(robot, timestep=-0.001)
    with pytest.raises(MjcfExportError, match="unknown joint 'boom_pitch'"):
        to_mjcf(robot, fixed_joints={"boom_pitch": 0.0})
    with pytest.raises(MjcfExportError, match="fixed_joints = "):
        to_mjcf(robot, fixed_joints=("boom_yaw",))
    with pytest.raises(MjcfExportError, match="integrator = 'RK45'"):
        to_mjcf(robot, integrator="RK45")
    with pytest.raises(MjcfExportError, match="loop closures are open"):
        to_mjcf(robot, fixed_joints={"left_thigh_front": 0.3})


# ---------------------------------------------------------------------------------------- round trip
def test_pinocchio_reads_the_mjcf_back(robot, rng, tmp_path):
    path = tmp_path / "atrias.xml"
    path.write_text(to_mjcf(robot))
    back, points, frames = pin.buildModelAndConstraintsFromMJCF(str(path))
    assert (back.nq, back.nv) == (robot.model.nq, robot.model.nv)
    assert list(back.names) == list(robot.model.names)
    for j in range(1, back.njoints):
        assert back.inertias[j].mass == robot.model.inertias[j].mass
        np.testing.assert_allclose(back.inertias[j].inertia, robot.model.inertias[j].inertia,
                                   atol=1e-15)
    np.testing.assert_array_equal(back.armature, robot.model.armature)
    # Pinocchio's MJCF parser does not read <option gravity> (it keeps its default 9.81 m/s^2)
    back.gravity = robot.model.gravity
    data = back.createData()
    for _ in range(5):
        q, v = _random_state(robot, rng)
        np.testing.assert_allclose(_sym(pin.crba(back, data, q)),
                                   _sym(pin.crba(robot.model, robot.data, q)), atol=STATIC_TOL)
        np.testing.assert_allclose(pin.nonLinearEffects(back, data, q, v),
                                   pin.nonLinearEffects(robot.model, robot.data, q, v),
                                   atol=STATIC_TOL)
    assert len(points) == 2 and len(frames) == 0
    for cm, c in zip(points, robot.closures):
        f1, f2 = robot.model.frames[c.frame1_id], robot.model.frames[c.frame2_id]
        assert (cm.joint1_id, cm.joint2_id) == (f1.parentJoint, f2.parentJoint)
        np.testing.assert_allclose(cm.joint1_placement.translation, f1.placement.translation,
                                   atol=1e-12)
        np.testing.assert_allclose(cm.joint2_placement.translation, f2.placement.translation,
                                   atol=1e-12)


# ---------------------------------------------------------------------------------------- swings
def _swing_start(robot):
    """Held boom and trunk, both legs bent and off-vertical, rotors spinning."""
    coords = {"boom_yaw": 0.1, "boom_roll": math.radians(robot.params.geometry.mount_slant_deg),
              "torso_pitch": 0.05}
    coords.update(leg_configuration(robot, "left", 0.7, math.pi - 0.35, 0.1))
    coords.update(leg_configuration(robot, "right", 0.8, math.pi + 0.3, -0.05))
    coords["left_motor_front"] += 0.3
    coords["right_motor_back"] -= 0.2
    q0 = full_configuration(robot, coords)
    v0 = np.zeros(robot.model.nv)
    for name, rate in (("left_motor_front", 1.0), ("left_motor_back", -2.0),
                       ("right_motor_front", 1.5), ("right_motor_back", 0.5)):
        v0[robot.v_index[name]] = rate
    return q0, v0, {n: coords[n] for n in HELD}


def _feet(robot, q):
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return np.array([robot.data.oMf[robot.frame_id[f"{s}_foot"]].translation for s in SIDES])


def _run_mujoco(robot, mj_model, mj_data, q0, v0, duration, sample_every, counterweight=False):
    """Step MuJoCo; return foot positions and Pinocchio states every ``sample_every`` steps."""
    mujoco.mj_resetData(mj_model, mj_data)  # clears xfrc_applied of a previous run
    set_mujoco_state(robot, mj_model, mj_data, q0, v0)
    mujoco.mj_forward(mj_model, mj_data)
    steps = int(round(duration / mj_model.opt.timestep))
    feet, states = [], []
    for k in range(steps + 1):
        if k % sample_every == 0:
            feet.append(_site_positions(mj_model, mj_data, [f"{s}_foot" for s in SIDES]))
            states.append(pinocchio_state(robot, mj_model, mj_data))
        if k < steps:
            if counterweight:
                apply_counterweight(mj_model, mj_data, robot)
            mujoco.mj_step(mj_model, mj_data)
    return np.array(feet), states


def test_reference_integrator_conserves_energy_and_closures(robot):
    q0, v0, _ = _swing_start(robot)
    times, q, v = integrate_passive(robot, q0, v0, 1.0, held=HELD, t_eval=np.linspace(0, 1, 21))
    energy = np.array([mechanical_energy(robot, qq, vv) for qq, vv in zip(q, v)])
    # DOP853 at rtol 1e-10 on ~700 J: drift of order 1e-8 J; 1e-6 J is far below any modelling error
    assert np.ptp(energy) < 1e-6
    assert max(np.max(robot.closure_residuals(qq)) for qq in q) < 1e-12  # closed by construction
    for n in HELD:
        assert np.all(q[:, robot.q_index[n]] == q0[robot.q_index[n]])
    # the swing is large: the legs move by more than a metre, the segments by radians
    assert np.max(np.ptp([_feet(robot, qq) for qq in q], axis=0)) > 1.0
    with pytest.raises(ValueError, match="held joint 'boom_yaw' has velocity"):
        bad = v0.copy()
        bad[robot.v_index["boom_yaw"]] = 0.1
        integrate_passive(robot, q0, bad, 0.1, held=HELD)
    with pytest.raises(ValueError, match="q0 violates the closures"):
        bad = q0.copy()
        bad[robot.q_index["left_lower_leg"]] += 0.01
        integrate_passive(robot, bad, v0, 0.1, held=HELD)
    with pytest.raises(ValueError, match="not independent joints"):
        integrate_passive(robot, q0, v0, 0.1, held=("left_lower_leg",))


#: MuJoCo settings of the swing cross-check: RK4 at 0.5 ms, loop closures with solref
#: (2 timestep, 1) and solimp dmax 0.9999 (the to_mjcf defaults), Newton solver at tolerance 1e-12.
SWING_TIMESTEP = 0.0005
#: Agreement required of the feet (m). Measured: 0.7 um at 0.5 ms (5 um at 2 ms, 0.2 mm at 4 ms).
#: 20 um is 30 times the measured error yet catches model mismatches: a 0.1 % error in the mass of
#: one lower-leg link alone moves the feet by 0.37 mm over this swing.
SWING_FOOT_TOL = 2e-5


def test_passive_swing_mujoco_matches_minimal_coordinates_reference(robot):
    q0, v0, held = _swing_start(robot)
    duration, sample = 1.0, 0.02
    times, q_ref, _ = integrate_passive(robot, q0, v0, duration, held=HELD,
                                        t_eval=np.arange(0, duration + 1e-12, sample))
    # joint limits off: the reference has none and this free swing leaves the ranges
    mj_model, mj_data = load_mujoco_model(robot, timestep=SWING_TIMESTEP, fixed_joints=held,
                                          joint_limits=False)
    assert mj_model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    feet, states = _run_mujoco(robot, mj_model, mj_data, q0, v0, duration,
                               int(round(sample / SWING_TIMESTEP)))
    assert len(feet) == len(times)
    feet_ref = np.array([_feet(robot, qq) for qq in q_ref])
    err = np.max(np.abs(feet - feet_ref))
    assert err < SWING_FOOT_TOL, f"foot positions differ by {err:.3g} m (allowed {SWING_FOOT_TOL})"
    # joint angles too (rotors included, whose motion the feet do not see): 1e-4 rad, the foot
    # tolerance over a 0.2 m lever
    q_err = np.max(np.abs(np.array([s[0] for s in states]) - q_ref))
    assert q_err < 1e-4, f"joint angles differ by {q_err:.3g} rad (allowed 1e-4)"
    # MuJoCo's soft closures stay closed to well below the foot tolerance
    assert max(np.max(robot.closure_residuals(s[0])) for s in states) < 1e-6


def test_joint_limits_are_inactive_inside_the_ranges(robot):
    # the swing starts inside every range and first leaves one (right abduction) at 0.095 s: until
    # then the limited model follows the reference as the unlimited one does; later it must not
    q0, v0, held = _swing_start(robot)
    sample = 0.02
    times, q_ref, _ = integrate_passive(robot, q0, v0, 0.3, held=HELD,
                                        t_eval=np.arange(0, 0.3 + 1e-12, sample))
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    inside = np.all((q_ref >= lo) & (q_ref <= hi), axis=1)
    assert inside[times <= 0.08].all() and not inside.all()
    feet_ref = np.array([_feet(robot, qq) for qq in q_ref])
    mj_model, mj_data = load_mujoco_model(robot, timestep=SWING_TIMESTEP, fixed_joints=held)
    feet, _ = _run_mujoco(robot, mj_model, mj_data, q0, v0, 0.3, int(round(sample / SWING_TIMESTEP)))
    err = np.max(np.abs(feet - feet_ref), axis=(1, 2))
    assert np.max(err[times <= 0.08]) < SWING_FOOT_TOL
    assert err[-1] > 1e-3  # the limits did act afterwards


#: Counterweight applied with xfrc_applied before each step: held over the step (also through RK4's
#: stages), so first-order in the time step. Measured 0.13 mm at 0.5 ms (0.26 mm at 1 ms);
#: required 1 mm (the brief's agreement), a missing counterweight is off by metres.
COUNTERWEIGHT_FOOT_TOL = 1e-3


def test_free_fall_with_applied_counterweight_matches_reference(robot):
    coords = {"boom_yaw": 0.1, "boom_roll": 0.3, "torso_pitch": 0.05}
    coords.update(leg_configuration(robot, "left", 0.7, math.pi - 0.35, 0.1))
    coords.update(leg_configuration(robot, "right", 0.8, math.pi + 0.3, -0.05))
    q0 = full_configuration(robot, coords)
    v0 = np.zeros(robot.model.nv)
    v0[robot.v_index["boom_yaw"]] = 0.5
    duration, sample = 1.0, 0.02
    _, q_ref, _ = integrate_passive(robot, q0, v0, duration,
                                    t_eval=np.arange(0, duration + 1e-12, sample))
    feet_ref = np.array([_feet(robot, qq) for qq in q_ref])
    mj_model, mj_data = load_mujoco_model(robot, timestep=SWING_TIMESTEP, joint_limits=False)
    feet, _ = _run_mujoco(robot, mj_model, mj_data, q0, v0, duration,
                          int(round(sample / SWING_TIMESTEP)), counterweight=True)
    err = np.max(np.abs(feet - feet_ref))
    assert err < COUNTERWEIGHT_FOOT_TOL, f"foot positions differ by {err:.3g} m"
    # without the counterweight MuJoCo and the reference part ways (sanity of the check itself)
    feet_none, _ = _run_mujoco(robot, mj_model, mj_data, q0, v0, 0.2,
                               int(round(sample / SWING_TIMESTEP)), counterweight=False)
    assert np.max(np.abs(feet_none - feet_ref[:len(feet_none)])) > 0.01
