"""The meshcat scene of ATRIAS on its boom, built from the URDF's visual geometry.

One :class:`RobotScene` serves the live view (commands sent to a ``meshcat.Visualizer``) and the
recorded views (commands recorded by a :class:`CommandRecorder`, then animated and embedded in a
static HTML file). The scene tree, under meshcat's ``/meshcat`` root::

    world                         the whole scene; moved in "follow" camera mode (see below)
    world/robot/<joint>           one node per Pinocchio joint, placed at oMi (world pose)
    world/robot/<joint>/<geom>    the URDF's visual boxes, cylinders and spheres, fixed to their joint
    world/terrain/...             ground disc, and tiles (boxes) or travel marks on flat ground
    world/grf/<side>              ground reaction force arrow: a cylinder along F, length |F| * grf_scale
    world/virtual_leg/<side>      the spring-mass model's virtual leg: foot point to robot COM
    world/com                     the robot COM (small sphere)

Conventions (see :mod:`atrias_pin.model.urdf`): world z up, the boom post is the z axis, at boom yaw 0
the robot is at -y and runs towards +x. The travel x of a world point is ``R atan2(P_x, -P_y)`` with R
the travel radius (``robot.travel_radius``, m); the terrain's height at travel x is the world z of
its surface. A tile covering ``[x_a, x_b)`` is drawn as boxes (``world/terrain/tile_<i>/piece_<j>``)
centred on the circle of radius R, each at most ``TILE_PIECE`` (0.25 m) of arc long along the circle
(at its outer edge), ``tile_width`` wide, their tops at the tile's height.

Camera modes: ``"follow"`` turns and shifts ``world`` so that the robot stays at the origin, facing
+x, with the camera beside it (the terrain moves past; the meshcat grid is hidden); ``"fixed"``
leaves the world in place and looks at the whole boom circle from outside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
from meshcat.commands import Delete, SetAnimation, SetObject, SetProperty, SetTransform
from meshcat.path import Path as MeshcatPath

from .errors import VizError
from .terrain import TerrainSegments, terrain_segments

__all__ = ["CommandRecorder", "RobotScene", "NodePose", "ScenePose", "CAMERA_MODES",
           "geometry_to_meshcat", "rgba_to_hex"]

SIDES = ("left", "right")
CAMERA_MODES = ("follow", "fixed")

#: meshcat paths (relative to /meshcat) of the scene's parts
WORLD = "world"
ROBOT = "world/robot"
TERRAIN = "world/terrain"
GRF = "world/grf"
VIRTUAL_LEG = "world/virtual_leg"
COM = "world/com"

_SIDE_COLOURS = {"left": 0x1f77b4, "right": 0xd62728}  # matplotlib C0 / C3, also used in the plots
_GRF_COLOUR = 0x2ca02c
_GROUND_COLOUR = 0x8a8f78
_MARK_COLOUR = 0x3a3d33
_MIN_SCALE = 1e-4  # a zero scale makes a singular matrix in three.js
#: Longest straight piece (m of arc at the travel radius) of a terrain tile drawn along the circle.
TILE_PIECE = 0.25


def rgba_to_hex(rgba: Iterable[float]) -> tuple[int, float]:
    """``(0xRRGGBB, alpha)`` of an RGBA colour with components in [0, 1]."""
    r, g, b, a = (float(np.clip(c, 0.0, 1.0)) for c in list(rgba)[:4])
    return (int(round(r * 255)) << 16) | (int(round(g * 255)) << 8) | int(round(b * 255)), a


def _material(colour: int, opacity: float = 1.0) -> mg.MeshLambertMaterial:
    return mg.MeshLambertMaterial(color=colour, opacity=opacity, transparent=opacity < 1.0)


_CYLINDER_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # Rx(pi/2)


def geometry_to_meshcat(geometry_object) -> tuple[mg.Geometry, np.ndarray]:
    """meshcat geometry of a Pinocchio visual :class:`pinocchio.GeometryObject` (box, cylinder or
    sphere) and its 4x4 placement in the parent joint's frame (m).

    meshcat cylinders lie along their y axis and URDF/coal ones along z, so a cylinder's placement
    includes a quarter turn about x. Meshes and other shapes raise :class:`VizError`.
    """
    shape = geometry_object.geometry
    kind = type(shape).__name__
    placement = np.array(geometry_object.placement.homogeneous)
    scale = np.asarray(getattr(geometry_object, "meshScale", np.ones(3)), dtype=float)
    if kind == "Box":
        return mg.Box(list(2.0 * np.asarray(shape.halfSide) * scale)), placement
    if kind == "Cylinder":
        return (mg.Cylinder(float(2.0 * shape.halfLength * scale[2]), float(shape.radius * scale[0])),
                placement @ _CYLINDER_TO_Z)
    if kind == "Sphere":
        return mg.Sphere(float(shape.radius * scale[0])), placement
    raise VizError(f"visual geometry {geometry_object.name!r} is a {kind}; the viewer draws boxes, "
                   "cylinders and spheres only (the URDF uses primitive geometry)")


class CommandRecorder:
    """A stand-in for :class:`meshcat.Visualizer` that records the commands instead of sending them.

    It has the part of the Visualizer interface the scene uses (``vis["path"]``, ``set_object``,
    ``set_transform``, ``set_property``, ``set_animation``, ``delete``); ``commands`` is the shared
    list of meshcat command objects, in order (``cmd.lower()`` gives the message meshcat's viewer
    decodes).
    """

    def __init__(self, path: MeshcatPath | None = None, commands: list | None = None):
        self.path = path if path is not None else MeshcatPath(("meshcat",))
        self.commands: list = commands if commands is not None else []

    def __getitem__(self, path: str) -> "CommandRecorder":
        return CommandRecorder(self.path.append(path), self.commands)

    def set_object(self, geometry, material=None):
        self.commands.append(SetObject(geometry, material, self.path))

    def set_transform(self, matrix=np.eye(4)):
        self.commands.append(SetTransform(np.asarray(matrix, dtype=float), self.path))

    def set_property(self, key, value):
        self.commands.append(SetProperty(key, value, self.path))

    def set_animation(self, animation, play=True, repetitions=1):
        self.commands.append(SetAnimation(animation, play=play, repetitions=repetitions))

    def delete(self):
        self.commands.append(Delete(self.path))

    def lowered(self) -> list[dict]:
        """The commands as meshcat messages (dicts, before msgpack encoding)."""
        return [c.lower() for c in self.commands]


@dataclass(frozen=True)
class NodePose:
    """Pose of a scene node relative to its parent: ``position`` (m), ``quaternion`` (x, y, z, w),
    ``scale`` (per axis, or None for 1)."""

    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    scale: tuple[float, float, float] | None = None

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix (scale included)."""
        x, y, z, w = self.quaternion
        rot = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
        out = np.eye(4)
        out[:3, :3] = rot * (np.asarray(self.scale) if self.scale is not None else 1.0)
        out[:3, 3] = self.position
        return out


def _pose_from_matrix(m: np.ndarray, scale=None) -> NodePose:
    q = pin.Quaternion(np.asarray(m[:3, :3])).coeffs()  # x, y, z, w
    return NodePose(tuple(float(v) for v in m[:3, 3]), tuple(float(v) for v in q),
                    None if scale is None else tuple(float(s) for s in scale))


def _segment_pose(start: np.ndarray, end: np.ndarray, length_scale: float = 1.0) -> NodePose:
    """Pose of a unit cylinder along local z (from 0 to 1) that reaches from ``start`` towards
    ``end``, with its length ``length_scale * |end - start|``."""
    d = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        q = (0.0, 0.0, 0.0, 1.0)
    else:
        rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), d / length)
        q = tuple(float(v) for v in rot.coeffs())
    return NodePose(tuple(float(v) for v in start), q, (1.0, 1.0, max(length * length_scale, _MIN_SCALE)))


@dataclass
class ScenePose:
    """Poses of the animated nodes (path relative to /meshcat -> :class:`NodePose`) and the
    visibility of the terrain tiles that toggle (path -> bool)."""

    nodes: dict[str, NodePose] = field(default_factory=dict)
    visible: dict[str, bool] = field(default_factory=dict)


def _yaw_quaternion(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(angle / 2.0), math.cos(angle / 2.0))


class RobotScene:
    """The viewer's scene of one robot model (see the module docstring for the tree).

    Parameters
    ----------
    robot:
        A :class:`atrias_pin.model.Robot` (``load_robot()``): its ``visual_model`` is drawn.
    terrain:
        A run's terrain description (dict, see :mod:`atrias_pin.viz.terrain`), or
        :class:`TerrainSegments`, or None for flat ground at 0.
    travel_range:
        ``(x_min, x_max)`` (m) of travel x the view covers: only tiles within one half boom circle of
        it are drawn. None: all tiles (one boom circle around x = 0 of an unbounded or repeating
        profile).
    grf, virtual_leg, com:
        Draw the ground-reaction-force arrows, the virtual legs (foot to COM), the COM marker.
    grf_scale:
        Arrow length per force (m/N); default 0.5 m per 1000 N.
    camera:
        ``"follow"`` or ``"fixed"`` (module docstring).
    tile_width:
        Radial width of terrain tiles and ground marks (m).
    """

    def __init__(self, robot, terrain: Mapping | TerrainSegments | None = None, *,
                 travel_range: tuple[float, float] | None = None, grf: bool = True,
                 virtual_leg: bool = True, com: bool = True, grf_scale: float = 5e-4,
                 camera: str = "follow", tile_width: float = 0.8, follow_height: float = 0.7):
        if camera not in CAMERA_MODES:
            raise VizError(f"camera = {camera!r}: must be one of {CAMERA_MODES}")
        if not (isinstance(grf_scale, (int, float)) and math.isfinite(grf_scale) and grf_scale > 0):
            raise VizError(f"grf_scale = {grf_scale!r}: must be a finite number > 0 (m/N)")
        if not (isinstance(tile_width, (int, float)) and 0 < tile_width < robot.travel_radius):
            raise VizError(f"tile_width = {tile_width!r}: must be in (0, {robot.travel_radius:.3f}) m "
                           "(the travel radius)")
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.radius = float(robot.travel_radius)
        self.circumference = 2.0 * math.pi * self.radius
        self.terrain = terrain if isinstance(terrain, TerrainSegments) else terrain_segments(terrain)
        self.travel_range = travel_range
        self.show_grf = bool(grf)
        self.show_virtual_leg = bool(virtual_leg)
        self.show_com = bool(com)
        self.grf_scale = float(grf_scale)
        self.camera = camera
        self.tile_width = float(tile_width)
        self.follow_height = float(follow_height)
        self.joint_names = [robot.model.names[j] for j in range(robot.model.njoints)]
        self.foot_frames = {s: robot.frame_id[f"{s}_foot"] for s in SIDES}
        self.foot_radius = float(robot.params.geometry.foot_radius)
        self.root_joint = robot.model.getJointId("torso_pitch")
        self._tiles = self._select_tiles()
        self._live_visible: dict[str, bool] = {}

    # ------------------------------------------------------------------ terrain
    def _select_tiles(self) -> TerrainSegments:
        segs = self.terrain
        if segs.is_flat:
            return segs
        if segs.period is not None and abs(segs.period - self.circumference) < 1e-6 * segs.period:
            # the profile repeats every lap: the tiles of all laps coincide, draw one lap
            return segs.within(float(segs.starts[0]), float(segs.starts[0]) + segs.period)
        if self.travel_range is not None:
            lo, hi = self.travel_range
        elif not segs.is_finite:  # unbounded or repeating profile: one boom circle around x = 0
            lo = hi = 0.0
        else:
            return segs
        return segs.within(lo - self.circumference / 2, hi + self.circumference / 2)

    @property
    def tiles(self) -> TerrainSegments:
        """The terrain segments drawn (those near the travel range)."""
        return self._tiles

    @property
    def tiles_toggle(self) -> bool:
        """True when the drawn tiles span more than one boom circle: each is then shown only while
        the robot is within half a circle of it (tiles of different laps share the same floor)."""
        t = self._tiles
        return (not t.is_flat) and float(t.ends.max() - t.starts.min()) > self.circumference * (1 + 1e-9)

    def tile_path(self, i: int) -> str:
        """meshcat path (relative to /meshcat) of drawn tile ``i``."""
        return f"{TERRAIN}/tile_{i:04d}"

    def _circle_point(self, x: float, radius: float | None = None, z: float = 0.0) -> np.ndarray:
        r = self.radius if radius is None else radius
        a = x / self.radius
        return np.array([r * math.sin(a), -r * math.cos(a), z])

    def _build_terrain(self, vis) -> None:
        t = self._tiles
        base = t.base_height
        low = min([base] + list(t.heights)) if not t.is_flat else base
        disc_top = low - (0.002 if not t.is_flat else 0.0)
        thickness = 0.02
        disc = vis[f"{TERRAIN}/ground"]
        disc.set_object(mg.Cylinder(thickness, self.radius + 6.0), _material(_GROUND_COLOUR))
        m = np.eye(4)
        m[:3, :3] = _CYLINDER_TO_Z[:3, :3]
        m[2, 3] = disc_top - thickness / 2
        disc.set_transform(m)
        if t.is_flat:
            # travel marks every metre of arc, so that motion along the circle is visible
            n = int(math.floor(self.circumference))
            for k in range(n):
                x = k * self.circumference / n
                p = self._circle_point(x, z=base + 0.001)
                node = vis[f"{TERRAIN}/mark_{k:03d}"]
                node.set_object(mg.Box([0.04, self.tile_width, 0.002]), _material(_MARK_COLOUR))
                node.set_transform(self._tangent_frame(x, p))
            return
        bottom = disc_top
        span = max(float(np.ptp(t.heights)), 1e-6) if len(t.heights) > 1 else 1.0
        outer = (self.radius + self.tile_width / 2) / self.radius  # outer arc / arc at R
        for i, (xa, xb, h) in enumerate(zip(t.starts, t.ends, t.heights)):
            height = max(float(h) - bottom, 0.002)
            shade = 0.55 + 0.35 * (float(h) - float(t.heights.min())) / span
            shade *= 1.0 if i % 2 == 0 else 0.85
            colour = rgba_to_hex((0.55 * shade, 0.45 * shade, 0.30 * shade, 1.0))[0]
            # a tile follows the circle as straight pieces of at most TILE_PIECE of arc
            n = max(1, int(math.ceil((xb - xa) / TILE_PIECE - 1e-9)))
            piece = (xb - xa) / n
            for j in range(n):
                xc = xa + (j + 0.5) * piece
                node = vis[f"{self.tile_path(i)}/piece_{j:02d}"]
                node.set_object(mg.Box([float(piece * outer), self.tile_width, height]),
                                _material(colour))
                node.set_transform(self._tangent_frame(xc, self._circle_point(xc, z=bottom + height / 2)))

    def _tangent_frame(self, x: float, p: np.ndarray) -> np.ndarray:
        a = x / self.radius
        m = np.eye(4)
        m[:3, :3] = pin.utils.rotate("z", a)
        m[:3, 3] = p
        return m

    def tile_visibility(self, robot_x: float) -> dict[str, bool]:
        """Visibility of each drawn tile (path -> bool) with the robot at travel x ``robot_x`` (m)."""
        if not self.tiles_toggle:
            return {}
        centres = 0.5 * (self._tiles.starts + self._tiles.ends)
        near = np.abs(centres - robot_x) < self.circumference / 2
        return {self.tile_path(i): bool(v) for i, v in enumerate(near)}

    # ------------------------------------------------------------------ build
    def build(self, vis) -> None:
        """Send the static scene (objects, fixed placements, camera) to ``vis`` (a
        ``meshcat.Visualizer`` or :class:`CommandRecorder`), at the standing configuration."""
        for gobj in self.robot.visual_model.geometryObjects:
            geometry, placement = geometry_to_meshcat(gobj)
            colour, alpha = rgba_to_hex(gobj.meshColor)
            node = vis[f"{ROBOT}/{self.joint_names[gobj.parentJoint]}/{gobj.name}"]
            node.set_object(geometry, _material(colour, alpha))
            node.set_transform(placement)
        self._build_terrain(vis)
        if self.show_grf:
            for side in SIDES:
                self._unit_cylinder(vis[f"{GRF}/{side}"], 0.018, _GRF_COLOUR)
        if self.show_virtual_leg:
            for side in SIDES:
                self._unit_cylinder(vis[f"{VIRTUAL_LEG}/{side}"], 0.006, _SIDE_COLOURS[side], 0.8)
        if self.show_com:
            vis[f"{COM}/marker"].set_object(mg.Sphere(0.035), _material(0xffd700))
        self._build_camera(vis)
        from atrias_pin.model import standing_configuration

        self.display(vis, standing_configuration(self.robot))

    def _unit_cylinder(self, node, radius: float, colour: int, opacity: float = 1.0) -> None:
        shaft = node["shaft"]
        shaft.set_object(mg.Cylinder(1.0, radius), _material(colour, opacity))
        m = _CYLINDER_TO_Z.copy()
        m[2, 3] = 0.5
        shaft.set_transform(m)

    def _build_camera(self, vis) -> None:
        if self.camera == "follow":
            eye = np.array([1.0, -2.3, 0.6])  # beside the robot (at the origin), outside the circle
        else:
            eye = np.array([0.0, -(self.radius + 3.2), 2.6])  # outside the circle, above it
        # the ground disc replaces meshcat's grid (which would not move with the world)
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        # the camera lives in meshcat's y-up "rotated" frame: world (x, y, z) -> (x, z, -y)
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(eye[0]), float(eye[2]), float(-eye[1])])

    # ------------------------------------------------------------------ poses
    def pose(self, q: np.ndarray, grf: Mapping[str, tuple[float, float]] | None = None,
             contact: Mapping[str, str] | None = None) -> ScenePose:
        """Poses of the animated nodes at configuration ``q`` (nq).

        ``grf``: side -> (F_x along the travel direction, F_z up) in N, world sagittal frame;
        ``contact``: side -> "stick" / "slip" / "none" (an arrow is drawn only in contact, or
        always when ``contact`` is None).
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise VizError(f"q has shape {q.shape}; the model has nq = {self.model.nq}")
        from atrias_pin.model.wholebody import robot_com_world

        com, _, _ = robot_com_world(self.robot, q)  # runs forward kinematics on robot.data
        data = self.robot.data
        pin.updateFramePlacements(self.model, data)
        out = ScenePose()
        for j in range(1, self.model.njoints):
            out.nodes[f"{ROBOT}/{self.joint_names[j]}"] = _pose_from_matrix(data.oMi[j].homogeneous)
        feet = {s: np.array(data.oMf[fid].translation) for s, fid in self.foot_frames.items()}
        if self.show_virtual_leg:
            for side in SIDES:
                out.nodes[f"{VIRTUAL_LEG}/{side}"] = _segment_pose(feet[side], com)
        if self.show_com:
            out.nodes[COM] = NodePose(tuple(float(v) for v in com), (0.0, 0.0, 0.0, 1.0))
        if self.show_grf:
            for side in SIDES:
                base = feet[side] - np.array([0.0, 0.0, self.foot_radius])
                force = None if grf is None else grf.get(side)
                active = contact is None or str(contact.get(side, "none")) != "none"
                if force is None or not active or not np.all(np.isfinite(force)):
                    out.nodes[f"{GRF}/{side}"] = NodePose(tuple(float(v) for v in base),
                                                          (0.0, 0.0, 0.0, 1.0),
                                                          (1.0, 1.0, _MIN_SCALE))
                    continue
                angle = math.atan2(base[0], -base[1])
                tangent = np.array([math.cos(angle), math.sin(angle), 0.0])
                f_world = float(force[0]) * tangent + np.array([0.0, 0.0, float(force[1])])
                out.nodes[f"{GRF}/{side}"] = _segment_pose(base, base + f_world, self.grf_scale)
        yaw = float(q[self.robot.q_index["boom_yaw"]])
        if self.camera == "follow":
            # world = Trans(0, R, -h) Rz(-yaw): the robot (at yaw on the circle) comes to the origin
            out.nodes[WORLD] = NodePose((0.0, self.radius, -self.follow_height), _yaw_quaternion(-yaw))
        out.visible.update(self.tile_visibility(yaw * self.radius))
        return out

    def display(self, vis, q: np.ndarray, grf=None, contact=None) -> ScenePose:
        """Show configuration ``q`` (and forces) in a live ``vis``; returns the poses sent."""
        pose = self.pose(q, grf, contact)
        for path, node_pose in pose.nodes.items():
            vis[path].set_transform(node_pose.matrix())
        for path, visible in pose.visible.items():
            if self._live_visible.get(path) != visible:
                vis[path].set_property("visible", visible)
                self._live_visible[path] = visible
        return pose

    # ------------------------------------------------------------------ animation
    def animation(self, frames: "Any", fps: float):
        """A :class:`meshcat.animation.Animation` of ``frames`` (:class:`~atrias_pin.viz.replay.RunFrames`):
        frame ``k`` is key ``k`` of clips at ``fps`` frames per second of playback."""
        from meshcat.animation import Animation

        anim = Animation(default_framerate=fps)
        root = CommandRecorder()
        last_visible: dict[str, bool] = {}
        for k in range(frames.n_frames):
            pose = self.pose(frames.q[k], frames.grf_at(k), frames.contact_at(k))
            with anim.at_frame(root, k) as frame:
                for path, node_pose in pose.nodes.items():
                    node = frame[path]
                    node.set_property("position", "vector3", list(node_pose.position))
                    node.set_property("quaternion", "quaternion", list(node_pose.quaternion))
                    if node_pose.scale is not None:
                        node.set_property("scale", "vector3", list(node_pose.scale))
                for path, visible in pose.visible.items():
                    if last_visible.get(path) != visible or k == frames.n_frames - 1:
                        frame[path].set_property("visible", "boolean", bool(visible))
                        last_visible[path] = visible
        for clip in anim.clips.values():
            clip.fps = fps
        return anim
