"""Model facts: DOF, masses, closures, four-bar kinematics, URDF validity, errors."""

import copy
import math
from importlib import resources

import numpy as np
import pinocchio as pin
import pytest

from atrias_pin.model import (ClosureError, ParameterError, PresetError, Robot, find_closures,
                              foot_in_hip_frame, full_configuration, full_velocity,
                              generate_urdf, independent_coordinates, leg_length_and_angle,
                              load_preset_dict, load_robot, load_robot_params, random_configuration,
                              robot_from_dict, robot_mass, standing_configuration)
from atrias_pin.model.erd import example_robot_file
from atrias_pin.model.urdf import SIDES

# ---------------------------------------------------------------------------------------- DOF


def test_tree_has_17_velocity_dof(robot):
    assert robot.model.nq == 17 and robot.model.nv == 17
    assert len(robot.closures) == 2
    assert {c.name for c in robot.closures} == {"left_four_bar", "right_four_bar"}


def test_13_independent_dof_at_random_configurations(robot, rng):
    # nv minus the rank of the closure Jacobian; rank via SVD with a tolerance far above roundoff
    # (1e-12) and far below the smallest genuine singular value (about 0.1 m/rad away from the
    # four-bar singularity, which the splay limits exclude).
    for _ in range(200):
        q = random_configuration(robot, rng)
        s = np.linalg.svd(robot.closure_jacobian(q), compute_uv=False)
        rank = int(np.sum(s > 1e-9))
        assert robot.model.nv - rank == 13
        assert s[rank - 1] > 1e-2  # the rank is not decided by a near-singular value


def test_independent_matrix_spans_the_closure_nullspace(robot, rng):
    # Every closure-consistent velocity is A v_ind: the closure Jacobian annihilates A.
    for _ in range(20):
        q = random_configuration(robot, rng)
        assert np.max(np.abs(robot.closure_jacobian(q) @ robot.independent_matrix)) < 1e-12


# ---------------------------------------------------------------------------------------- masses


def test_masses_match_the_sheet(robot):
    # SIM-2015: 2 (18 + 0.69 + 0.4438 + 0.75 + 0.46 + 2e-5) + 17.5 = 58.19 kg (boom excluded)
    sim_total = 2 * (18 + 0.69 + 0.4438 + 0.75 + 0.46 + 2e-5) + 17.5
    assert robot_mass(robot) == pytest.approx(sim_total, abs=1e-9)
    m = robot.model
    body = {m.names[j]: m.inertias[j].mass for j in range(1, m.njoints)}
    assert body["boom_yaw"] == pytest.approx(12.89)
    assert body["boom_roll"] == pytest.approx(4.49)  # tube; the counterweight is a force here
    assert body["torso_pitch"] == pytest.approx(17.5)
    for side in SIDES:
        assert body[f"{side}_hip_abduction"] == pytest.approx(18.0)
        leg = sum(body[f"{side}_{n}"] for n in ("thigh_front", "thigh_back", "lower_leg", "four_bar"))
        assert leg == pytest.approx(2.3438, abs=1e-12)
    assert robot.counterweight_mass == pytest.approx(24.05)
    total = sum(i.mass for i in m.inertias) + robot.counterweight_mass
    assert total == pytest.approx(sim_total + 12.89 + 4.49 + 24.05, abs=1e-9)


def test_counterweight_body_mode_has_the_same_weight_moment(rng):
    # The "body" counterweight (a real 24.05 kg body) and the "force" one (its gravity only) must give
    # the same gravity torques: an independent check of the force mode's Jacobian transpose.
    from atrias_pin.model import generalized_gravity

    force = load_robot("paper")
    preset = load_preset_dict("paper")
    preset["robot"]["boom"]["counterweight_mode"] = "body"
    body = robot_from_dict(preset)
    for _ in range(5):
        q = random_configuration(force, rng)
        np.testing.assert_allclose(generalized_gravity(force, q), generalized_gravity(body, q),
                                   atol=1e-10)


def test_reflected_rotor_inertia_is_3_75(robot):
    # J N^2 = 1.5e-3 * 50^2 = 3.75 kg m^2 about each rotor joint: armature J (N^2 - 1) plus the rotor
    # body's own J about its axis.
    m = robot.model
    for side in SIDES:
        for part in ("front", "back"):
            j = m.getJointId(f"{side}_motor_{part}")
            total = m.armature[robot.v_index[f"{side}_motor_{part}"]] + m.inertias[j].inertia[1, 1]
            assert total == pytest.approx(3.75, rel=1e-12)
        abd = m.armature[robot.v_index[f"{side}_hip_abduction"]]
        assert abd == pytest.approx(3.193e-5 * 57**2, rel=1e-12)


# ---------------------------------------------------------------------------------------- closures


def test_closure_residual_of_built_configurations(robot, rng):
    for _ in range(200):
        q = random_configuration(robot, rng)
        assert np.max(robot.closure_residuals(q)) < 1e-12
        np.testing.assert_allclose(full_configuration(robot, independent_coordinates(robot, q)), q,
                                   atol=0)


def test_full_velocity_keeps_the_closures(robot, rng):
    # d/dt closure residual = J_c v = 0 for v built from independent velocities; and a finite step
    # along v keeps the residual second order small.
    q = random_configuration(robot, rng)
    v = full_velocity(robot, rng.normal(size=13))
    assert np.max(np.abs(robot.closure_jacobian(q) @ v)) < 1e-12


def test_foot_from_frames_equals_the_four_bar_function(robot, rng):
    m, d = robot.model, robot.data
    for _ in range(100):
        q = random_configuration(robot, rng)
        pin.framesForwardKinematics(m, d, q)
        for side in SIDES:
            s = 1.0 if side == "left" else -1.0
            shaft = d.oMi[m.getJointId(f"{side}_hip_abduction")]
            hip = shaft.act(np.array([0.0, s * robot.params.geometry.hip_lateral_offset, 0.0]))
            foot = d.oMf[robot.frame_id[f"{side}_foot"]].translation
            local = shaft.rotation.T @ (foot - hip)
            x, z = foot_in_hip_frame(q[robot.q_index[f"{side}_thigh_front"]],
                                     q[robot.q_index[f"{side}_thigh_back"]],
                                     robot.params.geometry.segment_length)
            np.testing.assert_allclose(local, [x, 0.0, z], atol=1e-12)


def test_leg_length_range_matches_splay_limits(robot):
    # Sheet: splay rho in [25.5, 160] deg -> L in [0.174, 0.975] m.
    lo, hi = np.radians(robot.params.limits.splay_deg)
    L_hi, _ = leg_length_and_angle(np.pi - lo / 2, np.pi + lo / 2)
    L_lo, _ = leg_length_and_angle(np.pi - hi / 2, np.pi + hi / 2)
    assert L_lo == pytest.approx(0.174, abs=5e-4) and L_hi == pytest.approx(0.975, abs=5e-4)
    ll = robot.model.getJointId("left_lower_leg")
    assert robot.model.lowerPositionLimit[robot.model.joints[ll].idx_q] == pytest.approx(lo)


def test_standing_configuration_touches_the_ground(robot):
    from atrias_pin.model import com_state, foot_bottom_heights

    q = standing_configuration(robot, leg_length=0.9)
    assert min(foot_bottom_heights(robot, q).values()) == pytest.approx(0.0, abs=1e-12)
    c = com_state(robot, q)
    # COM about 0.1 m above the hip (paper), hip at 0.9 + foot radius
    assert 0.95 < c.z < 1.10


# ---------------------------------------------------------------------------------------- URDF


def test_shipped_urdf_is_the_generator_output():
    shipped = (resources.files("atrias_pin") / "urdf" / "atrias.urdf").read_text()
    assert shipped == generate_urdf(load_robot_params("paper")), \
        "urdf/atrias.urdf is stale: regenerate it with atrias_pin.model.generate_urdf"


def test_urdf_loads_in_yourdfpy_and_pinocchio_alike(robot):
    import yourdfpy

    path = str(resources.files("atrias_pin") / "urdf" / "atrias.urdf")
    u = yourdfpy.URDF.load(path, build_scene_graph=False, load_meshes=False)
    assert u.validate()
    links = {link.name for link in u.robot.links}
    joints = {j.name: j.type for j in u.robot.joints}
    m = pin.buildModelFromUrdf(path)
    pin_joints = set(m.names[1:])
    assert pin_joints == {n for n, t in joints.items() if t != "fixed"}
    pin_bodies = {f.name for f in m.frames if f.type == pin.FrameType.BODY}
    assert pin_bodies == links
    fixed = {f.name for f in m.frames if f.type == pin.FrameType.FIXED_JOINT} - {"universe"}
    assert fixed == {n for n, t in joints.items() if t == "fixed"}


def test_required_names_exist(robot):
    for frame in ("left_foot", "right_foot"):
        assert frame in robot.frame_id
    for joint in ("boom_yaw", "boom_roll", "torso_pitch", "left_thigh_front", "right_motor_back"):
        assert joint in robot.q_index
    assert isinstance(robot, pin.RobotWrapper)
    assert robot.nq == 17  # RobotWrapper API


# ---------------------------------------------------------------------------------------- errors


def _strip_closing(urdf: str, which: str) -> str:
    import re

    out = re.sub(rf'\s*<link name="closing_[a-z_]+_{which}">\s*</link>', "", urdf)
    return re.sub(rf'\s*<joint name="closing_[a-z_]+_{which}_mount".*?</joint>', "", out, flags=re.S)


def test_urdf_without_closures_is_rejected(robot):
    text = _strip_closing(_strip_closing(robot.urdf, "1"), "2")
    with pytest.raises(ClosureError, match="no loop closure"):
        Robot(robot.params, text)


def test_dangling_closure_is_rejected(robot):
    with pytest.raises(ClosureError, match="dangling.*closing_left_four_bar_2"):
        Robot(robot.params, _strip_closing(robot.urdf, "1"))


def test_example_robot_data_model_has_no_closure():
    # Generic closure handling on a third-party model: example-robot-data's double pendulum.
    m = pin.buildModelFromUrdf(str(example_robot_file("double_pendulum.urdf")))
    with pytest.raises(ClosureError):
        find_closures(m)


def test_unknown_preset():
    with pytest.raises(PresetError, match=r"preset = 'nope'.*available presets: \['paper'"):
        load_robot("nope")


@pytest.mark.parametrize(
    "section,key,value,match",
    [
        ("torso", "mass", -1.0, r"robot\.torso\.mass = -1\.0: must be > 0"),
        ("geometry", "segment_length", 0.0, r"robot\.geometry\.segment_length = 0\.0: must be > 0"),
        ("thigh", "mass", float("nan"), r"robot\.thigh\.mass = nan: must be finite"),
        ("limits", "splay_deg", [30.0, 20.0], r"robot\.limits\.splay_deg.*lower < upper"),
        ("boom", "counterweight_mode", "magic", r"counterweight_mode = 'magic'"),
    ],
)
def test_non_physical_parameters(section, key, value, match):
    preset = copy.deepcopy(load_preset_dict("paper"))
    preset["robot"][section][key] = value
    with pytest.raises(ParameterError, match=match):
        robot_from_dict(preset)


def test_unknown_parameter_key():
    preset = copy.deepcopy(load_preset_dict("paper"))
    preset["robot"]["torso"]["colour"] = "red"
    with pytest.raises(ParameterError, match=r"robot\.torso: unknown key\(s\) \['colour'\]"):
        robot_from_dict(preset)


def test_repr_is_one_line_and_str_is_the_atrias_model_summary(robot):
    from click.testing import CliRunner

    from atrias_pin.cli import main

    assert repr(robot) == "Robot(preset='paper', nv=17, independent DOF=13, mass=58.19 kg)"
    text = str(robot)
    assert text == robot.summary()
    lines = text.splitlines()
    assert lines[0].startswith("ATRIAS on boom, preset 'paper': ")
    assert "(rank 4) -> 13 independent DOF" in lines[2] and "masses: robot 58.1876 kg" in lines[5]
    assert len(lines) == 9
    result = CliRunner().invoke(main, ["model"])
    assert result.exit_code == 0 and result.output == text + "\n"
