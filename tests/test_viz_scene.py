"""The viewer's scene: URDF geometry, poses, terrain tiles, force arrows, virtual legs."""

import math

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import pytest
from meshcat.commands import SetObject, SetProperty, SetTransform

from atrias_pin.model import random_configuration, standing_configuration
from atrias_pin.model.wholebody import robot_com_world
from atrias_pin.viz.errors import VizError
from atrias_pin.viz.live import LiveViewer
from atrias_pin.viz.scene import CommandRecorder, NodePose, RobotScene
from atrias_pin.viz.terrain import terrain_segments


def _objects(recorder):
    return {c.path.lower(): c for c in recorder.commands if isinstance(c, SetObject)}


def _transforms(recorder):
    out = {}
    for c in recorder.commands:
        if isinstance(c, SetTransform):
            out[c.path.lower()] = c.matrix
    return out


def _rotation(pose: NodePose) -> np.ndarray:
    return pose.matrix()[:3, :3] / np.asarray(pose.scale if pose.scale else (1, 1, 1))


def test_every_visual_geometry_becomes_a_primitive_under_its_joint(robot):
    rec = CommandRecorder()
    RobotScene(robot).build(rec)
    objects = _objects(rec)
    transforms = _transforms(rec)
    geoms = robot.visual_model.geometryObjects
    assert len(geoms) > 20
    for g in geoms:
        path = f"/meshcat/world/robot/{robot.model.names[g.parentJoint]}/{g.name}"
        assert path in objects, path
        geometry = objects[path].object.geometry
        kind = type(g.geometry).__name__
        if kind == "Box":
            assert isinstance(geometry, mg.Box)
            np.testing.assert_allclose(geometry.lengths, 2 * np.asarray(g.geometry.halfSide))
            np.testing.assert_allclose(transforms[path], g.placement.homogeneous)
        elif kind == "Cylinder":
            assert isinstance(geometry, mg.Cylinder)
            assert geometry.height == pytest.approx(2 * g.geometry.halfLength)
            assert geometry.radiusTop == pytest.approx(g.geometry.radius)
            # meshcat cylinders lie along y: the placement turns local y onto the URDF's z axis
            np.testing.assert_allclose(transforms[path][:3, 1], g.placement.rotation[:, 2], atol=1e-12)
        else:
            assert kind == "Sphere" and isinstance(geometry, mg.Sphere)
            assert geometry.radius == pytest.approx(g.geometry.radius)
        colour = objects[path].object.material.color
        r, gg, b = (colour >> 16) & 255, (colour >> 8) & 255, colour & 255
        np.testing.assert_allclose(np.array([r, gg, b]) / 255, g.meshColor[:3], atol=1 / 255)


def test_joint_nodes_follow_forward_kinematics(robot, rng):
    scene = RobotScene(robot, camera="fixed")
    q = random_configuration(robot, rng)
    pose = scene.pose(q)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    for j in range(1, robot.model.njoints):
        node = pose.nodes[f"world/robot/{robot.model.names[j]}"]
        np.testing.assert_allclose(node.matrix(), data.oMi[j].homogeneous, atol=1e-9)
    assert "world" not in pose.nodes  # fixed camera: the world stays put


def test_virtual_leg_runs_from_foot_to_com(robot):
    scene = RobotScene(robot)
    q = standing_configuration(robot, swing_leg_length=0.7)
    pose = scene.pose(q)
    com, _, _ = robot_com_world(robot, q)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    for side in ("left", "right"):
        foot = robot.data.oMf[robot.frame_id[f"{side}_foot"]].translation
        leg = pose.nodes[f"world/virtual_leg/{side}"]
        np.testing.assert_allclose(leg.position, foot, atol=1e-12)
        assert leg.scale[2] == pytest.approx(np.linalg.norm(com - foot))
        direction = _rotation(leg)[:, 2]
        np.testing.assert_allclose(direction, (com - foot) / np.linalg.norm(com - foot), atol=1e-9)
    np.testing.assert_allclose(pose.nodes["world/com"].position, com, atol=1e-12)


def test_grf_arrow_is_scaled_with_the_force_and_points_along_it(robot):
    scene = RobotScene(robot, grf_scale=1e-3)
    yaw = 0.8
    q = standing_configuration(robot, boom_yaw=yaw)
    force = {"left": (150.0, 900.0), "right": (0.0, 0.0)}
    pose = scene.pose(q, force, {"left": "stick", "right": "none"})
    arrow = pose.nodes["world/grf/left"]
    assert arrow.scale[2] == pytest.approx(1e-3 * math.hypot(150.0, 900.0))
    pin.framesForwardKinematics(robot.model, robot.data, q)
    foot = robot.data.oMf[robot.frame_id["left_foot"]].translation
    np.testing.assert_allclose(arrow.position, foot - [0, 0, robot.params.geometry.foot_radius])
    angle = math.atan2(foot[0], -foot[1])
    expected = 150.0 * np.array([math.cos(angle), math.sin(angle), 0]) + [0, 0, 900.0]
    np.testing.assert_allclose(_rotation(arrow)[:, 2], expected / np.linalg.norm(expected), atol=1e-9)
    # the foot in the air gets no arrow (collapsed to a negligible length)
    assert pose.nodes["world/grf/right"].scale[2] < 1e-3


def test_follow_camera_brings_the_robot_to_the_origin(robot):
    scene = RobotScene(robot, camera="follow")
    for yaw in (0.0, 2.0, -4.0, 17.3):
        q = standing_configuration(robot, boom_yaw=yaw)
        pose = scene.pose(q)
        pelvis = pose.nodes["world/robot/left_hip_abduction"].matrix()[:3, 3]
        right = pose.nodes["world/robot/right_hip_abduction"].matrix()[:3, 3]
        centre = pose.nodes["world"].matrix() @ np.r_[(pelvis + right) / 2, 1]
        np.testing.assert_allclose(centre[:2], [0, 0], atol=0.02)
        assert centre[2] == pytest.approx((pelvis[2] + right[2]) / 2 - 0.7)


def test_tiles_are_boxes_on_the_boom_circle_with_their_top_at_the_height(robot):
    terrain = {"kind": "tiles", "tile_length": 0.5, "heights": [0.05, -0.03, 0.1], "x0": 1.0}
    rec = CommandRecorder()
    scene = RobotScene(robot, terrain)
    scene.build(rec)
    objects, transforms = _objects(rec), _transforms(rec)
    R = robot.travel_radius
    outer = (R + scene.tile_width / 2) / R
    for i, h in enumerate(terrain["heights"]):
        for j in range(2):  # 0.5 m of arc: two pieces of 0.25 m following the circle
            path = f"/meshcat/world/terrain/tile_{i:04d}/piece_{j:02d}"
            box = objects[path].object.geometry
            m = transforms[path]
            assert box.lengths[0] == pytest.approx(0.25 * outer)  # no gap at the outer edge
            assert box.lengths[1] == scene.tile_width
            assert m[2, 3] + box.lengths[2] / 2 == pytest.approx(h)  # top of the box at the height
            x_centre = 1.0 + 0.5 * i + 0.125 + 0.25 * j
            assert math.atan2(m[0, 3], -m[1, 3]) * R == pytest.approx(x_centre)
            assert math.hypot(m[0, 3], m[1, 3]) == pytest.approx(R)
            np.testing.assert_allclose(m[:3, 0], [math.cos(x_centre / R), math.sin(x_centre / R), 0],
                                       atol=1e-12)  # box length along the circle
        assert f"/meshcat/world/terrain/tile_{i:04d}/piece_02" not in objects
    assert not any(p.startswith("/meshcat/world/terrain/tile_0003") for p in objects)


def test_tiles_of_several_laps_toggle_with_the_robot(robot):
    R = robot.travel_radius
    lap = 2 * math.pi * R
    heights = list(np.linspace(-0.05, 0.05, 60))
    terrain = {"kind": "tiles", "tile_length": 0.5, "heights": heights, "x0": 0.0}  # 30 m: > 2 laps
    scene = RobotScene(robot, terrain, travel_range=(0.0, 10.0))
    # only tiles within half a lap of the travelled range are drawn; they span more than a lap
    assert 10.0 + lap / 2 <= scene.tiles.ends.max() <= 10.0 + lap / 2 + 0.5
    assert len(scene.tiles.heights) < len(heights)
    assert scene.tiles_toggle
    visible = scene.pose(standing_configuration(robot, boom_yaw=1.0 / R)).visible
    centres = 0.5 * (scene.tiles.starts + scene.tiles.ends)
    for i, c in enumerate(centres):
        assert visible[scene.tile_path(i)] == (abs(c - 1.0) < lap / 2)
    single = RobotScene(robot, {"kind": "tiles", "tile_length": 0.5, "heights": heights[:10]})
    assert not single.tiles_toggle and single.pose(standing_configuration(robot)).visible == {}


def test_terrain_descriptions_are_checked(tmp_path):
    assert terrain_segments(None).is_flat
    assert terrain_segments({"kind": "flat", "height": 0.1}).base_height == 0.1
    segs = terrain_segments({"kind": "tiles", "tile_length": 0.4, "heights": [0.1, 0.2], "x0": 1.0})
    np.testing.assert_allclose(segs.height_at([0.9, 1.0, 1.39, 1.41, 1.8]), [0, 0.1, 0.1, 0.2, 0])
    (tmp_path / "t.csv").write_text("x_start,height\n0,0.0\n1,0.05\n2,-0.02\n")
    csv = terrain_segments({"kind": "csv", "path": "t.csv"}, tmp_path)
    np.testing.assert_allclose(csv.height_at([-1.0, 0.5, 1.5, 2.5, 30.0]), [0.0, 0.0, 0.05, -0.02, -0.02])
    # the simulator's piecewise description (atrias_pin.sim.terrain), repeating every lap
    sim = {"kind": "tiles", "x_starts": [0.0, 2.0, 3.0, 11.0], "heights": [0.0, 0.1, -0.05, 0.0],
           "period": 12.0, "source": "random_tiles(...)"}
    segs = terrain_segments(sim)
    np.testing.assert_allclose(segs.height_at([1.0, 2.5, 3.5, 11.5, 14.5, 27.5]),
                               [0.0, 0.1, -0.05, 0.0, 0.1, -0.05])
    window = segs.within(10.0, 26.0)
    assert window.is_finite and window.starts[0] == 10.0 and window.ends[-1] == 26.0
    np.testing.assert_allclose(window.height_at([10.5, 14.5, 15.5, 26.5]), [-0.05, 0.1, -0.05, 0.0])
    unbounded = terrain_segments({"kind": "piecewise", "x_starts": [1.0, 2.0], "heights": [0.2, 0.3]})
    np.testing.assert_allclose(unbounded.height_at([-5.0, 1.5, 50.0]), [0.2, 0.2, 0.3])
    with pytest.raises(VizError, match="period"):
        terrain_segments({"x_starts": [0.0, 5.0], "heights": [0, 1], "period": 3.0})
    with pytest.raises(VizError, match=r"terrain\['kind'\] = 'hills' without x_starts.*flat"):
        terrain_segments({"kind": "hills"})
    with pytest.raises(VizError, match=r"tile_length.*> 0"):
        terrain_segments({"kind": "tiles", "tile_length": 0, "heights": [0.1]})
    with pytest.raises(VizError, match="heights"):
        terrain_segments({"kind": "tiles", "tile_length": 0.5, "heights": ["a"]})
    with pytest.raises(VizError, match="t2.csv"):
        terrain_segments({"kind": "csv", "path": "t2.csv"}, tmp_path)


def test_scene_options_are_checked(robot):
    with pytest.raises(VizError, match="camera = 'top'"):
        RobotScene(robot, camera="top")
    with pytest.raises(VizError, match="grf_scale"):
        RobotScene(robot, grf_scale=-1.0)
    with pytest.raises(VizError, match=r"q has shape \(3,\)"):
        RobotScene(robot).pose(np.zeros(3))


def test_live_viewer_sends_the_scene_then_one_transform_per_node(robot, rng):
    rec = CommandRecorder()
    live = LiveViewer(robot, vis=rec, camera="follow")
    assert any(isinstance(c, SetProperty) and c.path.lower() == "/Grid" for c in rec.commands)
    n_before = len(rec.commands)
    q = random_configuration(robot, rng)
    pose = live.display(q, {"left": (0.0, 500.0), "right": (0.0, 0.0)})
    sent = rec.commands[n_before:]
    assert {c.path.lower() for c in sent} == {f"/meshcat/{p}" for p in pose.nodes}
    assert len(sent) == len(pose.nodes)
    torso = next(c for c in sent if c.path.lower().endswith("/torso_pitch"))
    np.testing.assert_allclose(torso.matrix, pose.nodes["world/robot/torso_pitch"].matrix())


def test_a_profile_repeating_every_lap_is_drawn_once(robot):
    lap = 2 * math.pi * robot.travel_radius
    tile = lap / 12
    starts = [0.0] + [2.0 + i * tile for i in range(10)] + [lap - 1.0]
    heights = [0.0] + list(np.random.default_rng(2).uniform(-0.1, 0.1, 10)) + [0.0]
    # as atrias_pin.sim.terrain.random_tiles(...).describe() records it
    description = {"kind": "tiles", "x_starts": starts, "heights": heights, "period": lap,
                   "source": "random_tiles(amplitude=0.1, seed=2, tile_angle_deg=30.0)"}
    scene = RobotScene(robot, description, travel_range=(0.0, 60.0))  # ~5 laps of running
    assert not scene.tiles_toggle
    assert scene.tiles.ends.max() - scene.tiles.starts.min() == pytest.approx(lap)
    assert len(scene.tiles.heights) == len(description["heights"])
    np.testing.assert_allclose(scene.tiles.heights, description["heights"])
