"""Whole-body quantities in the sagittal (running) frame, configurations, gravity with the counterweight.

The sagittal frame unrolls the boom circle: a world point P has travel ``x = R atan2(P_x, -P_y)`` (arc
length at the travel radius R, the horizontal distance from the post to the pelvis centre when
standing) and height ``z = P_z``. At boom yaw 0 the robot is at -y and runs towards +x.

"Robot" quantities (COM, mass) are those of the subtree hanging from ``torso_pitch``: torso, hip
shafts, legs and rotors; the boom parts are not part of the robot's COM but are part of the dynamics.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import math

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from .._validate import as_vector, finite_number, instance_of, one_of, short_repr
from ..errors import AtriasTypeError
from .errors import ModelInputError
from .fourbar import segment_angles
from .urdf import SIDES

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


# ----------------------------------------------------------------------------------- argument checks
def check_robot(robot):
    """``robot`` if it is an ATRIAS :class:`~atrias_pin.model.robot.Robot` (``load_robot()``),
    else :class:`~atrias_pin.errors.AtriasTypeError`."""
    if not (isinstance(robot, pin.RobotWrapper) and hasattr(robot, "independent_matrix")):
        raise AtriasTypeError(f"robot = {short_repr(robot)} ({type(robot).__name__}): must be an "
                              "ATRIAS Robot (atrias_pin.load_robot())")
    return robot


def _joint_labels(robot) -> tuple[str, ...]:
    labels = getattr(robot, "_q_labels", None)
    if labels is None:
        labels = tuple(sorted(robot.q_index, key=robot.q_index.get))
        robot._q_labels = labels
    return labels


def check_q(robot, q, name: str = "q") -> np.ndarray:
    """Full configuration ``q`` (nq = 17 finite angles, rad; any array-like) as a float64 array,
    else :class:`~atrias_pin.model.errors.ModelInputError` naming ``name``."""
    return as_vector(name, q, robot.model.nq, labels=_joint_labels(robot), error=ModelInputError,
                     hint="; the full configuration in joint order (robot.q_index); build it from "
                          "the 13 independent coordinates with full_configuration")


def check_v(robot, v, name: str = "v") -> np.ndarray:
    """Full velocity ``v`` (nv = 17 finite rates, rad/s) as a float64 array, else
    :class:`~atrias_pin.model.errors.ModelInputError` naming ``name``."""
    return as_vector(name, v, robot.model.nv, labels=_joint_labels(robot), error=ModelInputError,
                     hint="; the full velocity in joint order (robot.v_index); build it from the "
                          "13 independent velocities with full_velocity")


def check_side(side, name: str = "side") -> str:
    """``side`` if it is "left" or "right", else :class:`ModelInputError`."""
    return one_of(name, side, SIDES, error=ModelInputError)


# ----------------------------------------------------------------------------------- sagittal map
def travel_angle(angle: float, yaw: float) -> float:
    """The travel angle (rad) of a point near the robot: ``angle`` (atan2's, in (-pi, pi]) moved by
    whole turns to within half a turn of the boom's unwrapped ``yaw`` (the ``boom_yaw`` joint), so
    that the travel R x keeps growing lap after lap (terrains longer than half a lap)."""
    return yaw + math.remainder(angle - yaw, 2.0 * math.pi)


def _angle_derivatives(p):
    """atan2(p_x, -p_y) with its gradient and Hessian w.r.t. (p_x, p_y)."""
    px, py = float(p[0]), float(p[1])
    r2 = px * px + py * py
    ang = np.arctan2(px, -py)
    grad = np.array([-py, px]) / r2
    hxx = 2.0 * px * py / r2**2
    hyy = -2.0 * px * py / r2**2
    hxy = (py * py - px * px) / r2**2
    return ang, grad, np.array([[hxx, hxy], [hxy, hyy]])


def sagittal_point(robot, p, dp=None, ddp=None):
    """Sagittal (x, z) of a world point, and optionally its rate and acceleration.

    ``p``, ``dp``, ``ddp``: world position (m), velocity (m/s), acceleration (m/s^2), 3 finite
    numbers each (``p`` not on the boom post's axis). Returns ``(pos, vel, acc)`` as 2-vectors
    (``vel``/``acc`` None if not given).
    """
    check_robot(robot)
    p = as_vector("p", p, 3, error=ModelInputError)
    if p[0] == 0.0 and p[1] == 0.0:
        raise ModelInputError(f"p = {short_repr(p)}: lies on the boom post's axis (x = y = 0), "
                              "where the travel angle is undefined")
    dp = None if dp is None else as_vector("dp", dp, 3, error=ModelInputError)
    ddp = None if ddp is None or dp is None else as_vector("ddp", ddp, 3, error=ModelInputError)
    return _sagittal_point(robot, p, dp, ddp)


def _sagittal_point(robot, p, dp=None, ddp=None):
    R = robot.travel_radius
    ang, grad, hess = _angle_derivatives(p)
    pos = np.array([R * ang, p[2]])
    vel = acc = None
    if dp is not None:
        vel = np.array([R * grad @ dp[:2], dp[2]])
        if ddp is not None:
            acc = np.array([R * (grad @ ddp[:2] + dp[:2] @ hess @ dp[:2]), ddp[2]])
    return pos, vel, acc


def sagittal_jacobian(robot, p, jac_world):
    """Map a 3 x n world linear Jacobian of point ``p`` to the 2 x n sagittal (x, z) Jacobian."""
    _, grad, _ = _angle_derivatives(p)
    return np.vstack([robot.travel_radius * grad @ jac_world[:2], jac_world[2]])


# ----------------------------------------------------------------------------------- COM, mass
def robot_root_joint(robot) -> int:
    """Pinocchio joint id of ``torso_pitch``: the robot's subtree root."""
    return robot.model.getJointId("torso_pitch")


def robot_mass(robot) -> float:
    """Mass of the robot without the boom (kg), from the model."""
    pin.computeSubtreeMasses(robot.model, robot.data)
    return float(robot.data.mass[robot_root_joint(robot)])


@dataclass(frozen=True)
class ComState:
    """Robot COM in the sagittal frame: position (m) and velocity (m/s)."""

    x: float
    z: float
    vx: float
    vz: float


def robot_com_world(robot, q, v=None, a=None):
    """World position, velocity and acceleration of the robot COM (torso subtree).

    Pinocchio's ``centerOfMass`` with subtree COMs (it runs the forward kinematics with (q, v, a) on
    ``robot.data``); the subtree's COM quantities are expressed in its root joint's frame and are
    rotated to the world here. ``v``/``a`` None gives None for the rate(s). With ``a = 0`` the
    acceleration is the drift (velocity-product) term.
    """
    model, data = robot.model, robot.data
    if v is None:
        pin.centerOfMass(model, data, q, True)
    elif a is None:
        pin.centerOfMass(model, data, q, v, True)
    else:
        pin.centerOfMass(model, data, q, v, a, True)
    root = robot_root_joint(robot)
    oMr = data.oMi[root]
    rot = oMr.rotation
    pos = oMr.act(data.com[root])
    vel = rot @ data.vcom[root] if v is not None else None
    acc = rot @ data.acom[root] if a is not None else None
    return pos, vel, acc


def com_state(robot, q, v=None) -> ComState:
    """COM of the robot (torso subtree) in the sagittal frame, with its velocity if ``v`` is given."""
    check_robot(robot)
    q = check_q(robot, q)
    v = None if v is None else check_v(robot, v)
    j = robot_root_joint(robot)
    jac = pin.jacobianSubtreeCenterOfMass(robot.model, robot.data, q, j)
    p = robot.data.com[j]
    pos, vel, _ = _sagittal_point(robot, p, None if v is None else jac @ v)
    if vel is None:
        return ComState(float(pos[0]), float(pos[1]), float("nan"), float("nan"))
    return ComState(float(pos[0]), float(pos[1]), float(vel[0]), float(vel[1]))


def com_jacobian(robot, q) -> np.ndarray:
    """2 x nv sagittal Jacobian of the robot COM."""
    q = check_q(check_robot(robot), q)
    j = robot_root_joint(robot)
    jac = pin.jacobianSubtreeCenterOfMass(robot.model, robot.data, q, j)
    return sagittal_jacobian(robot, robot.data.com[j], jac)


def frame_sagittal(robot, q, v, frame: str):
    """Sagittal position and velocity of a frame's origin (e.g. ``left_foot``)."""
    check_robot(robot)
    q, v = check_q(robot, q), check_v(robot, v)
    if not isinstance(frame, str) or frame not in robot.frame_id:
        raise ModelInputError(f"frame = {short_repr(frame)}: not a frame of the model; allowed: a name "
                              f"of robot.frame_id, e.g. 'left_foot', 'right_foot'")
    fid = robot.frame_id[frame]
    pin.forwardKinematics(robot.model, robot.data, q, v)
    pin.updateFramePlacement(robot.model, robot.data, fid)
    p = robot.data.oMf[fid].translation
    dp = pin.getFrameVelocity(robot.model, robot.data, fid, LWA).linear
    pos, vel, _ = _sagittal_point(robot, p, dp)
    return pos, vel


# ----------------------------------------------------------------------------------- gravity
def counterweight_force(robot, q, data=None, jacobians_computed: bool = False) -> np.ndarray:
    """Generalised force (nv) of the counterweight's gravity in ``force`` mode (zero in ``body``
    mode, where the counterweight is a body of the model). Enters as tau_ext in M a + nle = tau +
    tau_ext.

    ``data``: the Pinocchio data to use (default ``robot.data``); ``jacobians_computed``: True if
    ``computeJointJacobians`` and ``framesForwardKinematics`` were already run on ``data`` at ``q``
    (the plant's step does), which saves a kinematics pass.
    """
    if not jacobians_computed:  # the plant's per-step call (jacobians_computed=True) is not re-checked
        q = check_q(check_robot(robot), q)
    if robot.counterweight_mode != "force" or robot.counterweight_mass == 0.0:
        return np.zeros(robot.model.nv)
    data = robot.data if data is None else data
    fid = robot.counterweight_frame
    if jacobians_computed:
        jac = pin.getFrameJacobian(robot.model, data, fid, LWA)[:3]
    else:
        jac = pin.computeFrameJacobian(robot.model, data, q, fid, LWA)[:3]
    return jac.T @ np.array([0.0, 0.0, -robot.counterweight_mass * robot.gravity])


def generalized_gravity(robot, q) -> np.ndarray:
    """Gravity term g(q) (N m per joint) of M a + C v + g = tau, counterweight included."""
    q = check_q(check_robot(robot), q)
    return pin.computeGeneralizedGravity(robot.model, robot.data, q) - counterweight_force(robot, q)


def nonlinear_effects(robot, q, v) -> np.ndarray:
    """C(q, v) v + g(q), counterweight included."""
    q, v = check_q(check_robot(robot), q), check_v(robot, v)
    return pin.nonLinearEffects(robot.model, robot.data, q, v) - counterweight_force(robot, q)


def potential_energy(robot, q) -> float:
    """Gravitational potential energy (J) of the whole model (robot, boom, counterweight)."""
    q = check_q(check_robot(robot), q)
    e = pin.computePotentialEnergy(robot.model, robot.data, q)
    if robot.counterweight_mode == "force":
        pin.framesForwardKinematics(robot.model, robot.data, q)
        z = robot.data.oMf[robot.counterweight_frame].translation[2]
        e += robot.counterweight_mass * robot.gravity * z
    return float(e)


def mechanical_energy(robot, q, v) -> float:
    """Kinetic (rotor armature included) plus potential energy (J) of the whole model."""
    q, v = check_q(check_robot(robot), q), check_v(robot, v)
    m = pin.crba(robot.model, robot.data, q)
    m = np.triu(m) + np.triu(m, 1).T
    return 0.5 * float(v @ m @ v) + potential_energy(robot, q)


# ----------------------------------------------------------------------------------- configurations
def full_configuration(robot, independent) -> np.ndarray:
    """Full q (nq = 17) from the 13 independent coordinates, exactly (parallelogram closed form).

    ``independent``: an array in ``robot.independent_joints`` order, or a mapping joint -> value
    (missing joints are 0). The lower-leg and four-bar-link joints are +-(theta_back - theta_front).
    """
    return robot.independent_matrix @ _independent_vector(check_robot(robot), independent, "independent")


def full_velocity(robot, independent_velocity) -> np.ndarray:
    """Full v (nv = 17) from the 13 independent velocities (the map is linear: v = A v_ind)."""
    return robot.independent_matrix @ _independent_vector(check_robot(robot), independent_velocity,
                                                          "independent_velocity")


def independent_coordinates(robot, q) -> np.ndarray:
    """The 13 independent coordinates of a full configuration (inverse of full_configuration).

    Also maps a full velocity v to the 13 independent velocities (the map is the same)."""
    q = check_q(check_robot(robot), q)
    return np.array([q[robot.q_index[n]] for n in robot.independent_joints])


def _independent_vector(robot, x, name: str) -> np.ndarray:
    names = robot.independent_joints
    if isinstance(x, Mapping):
        unknown = sorted(map(str, set(x) - set(names)))
        if unknown:
            raise ModelInputError(f"{name}: unknown joint(s) {unknown}; allowed: {list(names)}")
        return np.array([finite_number(f"{name}[{n!r}]", x[n], unit="rad or rad/s",
                                       error=ModelInputError) if n in x else 0.0 for n in names])
    return as_vector(name, x, len(names), labels=names, error=ModelInputError,
                     hint=f" in the order of robot.independent_joints ({', '.join(names)}), or a "
                          "mapping joint -> value")


def leg_configuration(robot, side: str, leg_length: float, leg_angle: float = np.pi,
                      abduction: float = 0.0) -> dict[str, float]:
    """Independent coordinates of one leg (segments, and motors at zero spring deflection)."""
    check_side(side)
    abduction = finite_number("abduction", abduction, unit="rad", error=ModelInputError)
    tf, tb = segment_angles(leg_length, leg_angle, robot.params.geometry.segment_length)
    return {f"{side}_hip_abduction": abduction, f"{side}_thigh_front": float(tf),
            f"{side}_thigh_back": float(tb), f"{side}_motor_front": float(tf),
            f"{side}_motor_back": float(tb)}


def foot_bottom_heights(robot, q) -> dict[str, float]:
    """Height (m) of the lowest point of each foot sphere."""
    q = check_q(check_robot(robot), q)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    r = robot.params.geometry.foot_radius
    return {s: float(robot.data.oMf[robot.frame_id[f"{s}_foot"]].translation[2] - r) for s in SIDES}


#: Leg angles (rad, relative to the torso) of the default standing pose: the left foot slightly
#: ahead, the right behind (0.2 rad each). With point feet side by side the robot on its boom is an
#: inverted pendulum about the feet; splitting them makes hip and feet a rigid triangle.
STANDING_LEG_ANGLES = {"left": np.pi - 0.2, "right": np.pi + 0.2}


def standing_configuration(robot, leg_length: float = 0.9, ground_height: float = 0.0,
                           torso_pitch: float = 0.0, boom_yaw: float = 0.0,
                           swing_leg_length: float | None = None, swing_side: str = "right",
                           leg_angles: dict[str, float] | None = None):
    """A closure-consistent configuration with the lower foot touching ``ground_height``.

    Legs at ``leg_length`` (m; the ``swing_side`` leg at ``swing_leg_length`` if given) and at
    ``leg_angles`` (rad, relative to the torso; default :data:`STANDING_LEG_ANGLES`), motors at zero
    spring deflection; the boom roll is solved so the lowest foot point is at the ground.
    ``leg_angles`` may give one side only (the other keeps its default).

    Raises :class:`~atrias_pin.model.errors.ModelInputError` (a ``ValueError``) for a non-finite
    argument, a leg length outside [0, 2 l_s], an unknown side, or a ground the boom cannot reach.
    """
    check_robot(robot)
    check_side(swing_side, "swing_side")
    ls = robot.params.geometry.segment_length
    for name, value in (("leg_length", leg_length), ("swing_leg_length", swing_leg_length)):
        if value is not None:
            finite_number(name, value, minimum=0.0, maximum=2 * ls, unit="m", error=ModelInputError)
    ground_height = finite_number("ground_height", ground_height, unit="m", error=ModelInputError)
    torso_pitch = finite_number("torso_pitch", torso_pitch, unit="rad", error=ModelInputError)
    boom_yaw = finite_number("boom_yaw", boom_yaw, unit="rad", error=ModelInputError)
    angles = dict(STANDING_LEG_ANGLES)
    if leg_angles is not None:
        if not isinstance(leg_angles, Mapping):
            raise ModelInputError(f"leg_angles = {short_repr(leg_angles)}: must be a mapping side -> "
                                  f"leg angle (rad), sides {SIDES}")
        for side, angle in leg_angles.items():
            check_side(side, "leg_angles key")
            angles[side] = finite_number(f"leg_angles[{side!r}]", angle, unit="rad",
                                         error=ModelInputError)
    coords: dict[str, float] = {"boom_yaw": boom_yaw, "torso_pitch": torso_pitch}
    for side in SIDES:
        L = swing_leg_length if (side == swing_side and swing_leg_length is not None) else leg_length
        coords.update(leg_configuration(robot, side, L, angles[side]))

    def gap(roll):
        coords["boom_roll"] = roll
        return min(foot_bottom_heights(robot, full_configuration(robot, coords)).values()) - ground_height

    lo, hi = robot.model.lowerPositionLimit[robot.q_index["boom_roll"]], \
        robot.model.upperPositionLimit[robot.q_index["boom_roll"]]
    if gap(lo) > 0 or gap(hi) < 0:
        raise ModelInputError(f"ground_height = {ground_height} m with leg_length = {leg_length} m: "
                         "the boom cannot bring the foot to that height")
    coords["boom_roll"] = brentq(gap, lo, hi, xtol=1e-14)
    return full_configuration(robot, coords)


def drop_configuration(robot, com_height: float = 1.187112, leg_length: float = 0.96,
                       swing_leg_length: float = 0.7, swing_side: str = "right",
                       ground_height: float = 0.0) -> np.ndarray:
    """The authors' simulator start (SIM-2015 initial state): both legs straight down (phi = pi),
    the stance leg at ``leg_length`` (0.96 m), the other at ``swing_leg_length`` (0.7 m), trunk
    upright, the COM ``com_height`` (1.187112 m) above ``ground_height``: released at rest, the
    robot drops onto the longer leg. Motors at zero spring deflection."""
    check_robot(robot)
    check_side(swing_side, "swing_side")
    ls = robot.params.geometry.segment_length
    for name, value in (("leg_length", leg_length), ("swing_leg_length", swing_leg_length)):
        finite_number(name, value, minimum=0.0, maximum=2 * ls, unit="m", error=ModelInputError)
    com_height = finite_number("com_height", com_height, minimum=0.3, maximum=3.0, unit="m",
                               error=ModelInputError)
    ground_height = finite_number("ground_height", ground_height, unit="m", error=ModelInputError)
    other = "left" if swing_side == "right" else "right"

    def build(roll):
        c = {"boom_roll": roll, "torso_pitch": 0.0}
        c.update(leg_configuration(robot, other, leg_length, np.pi))
        c.update(leg_configuration(robot, swing_side, swing_leg_length, np.pi))
        return full_configuration(robot, c)

    lo, hi = robot.model.lowerPositionLimit[robot.q_index["boom_roll"]], \
        robot.model.upperPositionLimit[robot.q_index["boom_roll"]]

    def gap(roll):
        return com_state(robot, build(roll)).z - (ground_height + com_height)

    if gap(lo) > 0 or gap(hi) < 0:
        raise ModelInputError(f"com_height = {com_height} m: the boom cannot lift the COM there")
    q = build(brentq(gap, lo, hi, xtol=1e-13))
    if min(foot_bottom_heights(robot, q).values()) < ground_height:
        raise ModelInputError(f"com_height = {com_height} m: the feet would start below the ground")
    return q


@dataclass(frozen=True)
class RunningStart:
    """A flying start at a spring-mass apex (:func:`running_start`): full configuration ``q`` and
    velocity ``v`` (closure-consistent), the apex height (m) and forward speed (m/s) of the COM, the
    virtual-leg angle ``alpha`` (rad) of the leading leg ``primary``."""

    q: np.ndarray
    v: np.ndarray
    apex_height: float
    speed: float
    alpha: float
    primary: str


def running_start(robot, apex_height: float = 1.057112, speed: float = 1.5, alpha: float = 1.1389,
                  rest_length: float = 1.037112, retracted_length: float = 0.7,
                  primary: str = "left", ground_height: float = 0.0) -> RunningStart:
    """The robot in flight at the apex of a spring-mass stride: COM ``apex_height`` (m) above
    ``ground_height`` moving forward at ``speed`` (m/s, the boom turning, every other joint at rest),
    trunk upright, the ``primary`` leg placing its foot sphere's lowest point on the virtual leg of
    angle ``alpha`` (rad, from the ground ahead) and length ``rest_length`` (m) from the COM (eqs. 7-8
    with the model's own COM-to-hip offset and the leg's lever on the boom), the other leg retracted to
    ``retracted_length`` (m) and mirrored about the trunk (phi_s = 2 pi - phi_p), motors at zero
    spring deflection. Defaults: the fixed point of the paper's policy (sheet: 1.057112 m, 1.5 m/s,
    alpha*(0) = 1.1389 rad). An initial state for experiments that start running (a controller told
    so, e.g. ``RunningController(start="running")``).
    """
    check_robot(robot)
    check_side(primary, "primary")
    for name, value, lo, hi, unit in (("apex_height", apex_height, 0.3, 3.0, "m"),
                                      ("speed", speed, -5.0, 5.0, "m/s"),
                                      ("alpha", alpha, 0.1, np.pi - 0.1, "rad"),
                                      ("rest_length", rest_length, 0.3, 2.0, "m"),
                                      ("retracted_length", retracted_length, 0.2,
                                       2 * robot.params.geometry.segment_length, "m"),
                                      ("ground_height", ground_height, -5.0, 5.0, "m")):
        finite_number(name, value, minimum=lo, maximum=hi, unit=unit, error=ModelInputError)
    other = "right" if primary == "left" else "left"
    r = robot.params.geometry.foot_radius
    ls = robot.params.geometry.segment_length
    hip_joint = robot.model.getJointId(f"{primary}_thigh_front")

    def build(roll, offset, lever):
        ox, oy = offset
        fx = lever * (ox + rest_length * np.cos(alpha))  # foot end relative to the hip, leg plane
        fy = oy - rest_length * np.sin(alpha) + r
        length = float(np.hypot(fx, fy))
        if not 0.0 < length < 2 * ls:
            raise ModelInputError(f"alpha = {alpha}, rest_length = {rest_length}: the leg would need a "
                                  f"length of {length:.3f} m, beyond the four-bar's [0, {2 * ls}] m")
        phi = float(np.mod(np.arctan2(fx, fy), 2 * np.pi))
        c = {"boom_roll": roll, "torso_pitch": 0.0}
        c.update(leg_configuration(robot, primary, length, phi))
        c.update(leg_configuration(robot, other, retracted_length, 2 * np.pi - phi))
        return full_configuration(robot, c)

    offset, lever = (0.0, 0.1), 1.0
    lo, hi = robot.model.lowerPositionLimit[robot.q_index["boom_roll"]], \
        robot.model.upperPositionLimit[robot.q_index["boom_roll"]]
    target = ground_height + apex_height
    for _ in range(4):  # the COM offset and the lever depend (weakly) on the pose
        def gap(roll):
            return com_state(robot, build(roll, offset, lever)).z - target
        if gap(lo) > 0 or gap(hi) < 0:
            raise ModelInputError(f"apex_height = {apex_height} m: the boom cannot lift the COM there")
        roll = brentq(gap, lo, hi, xtol=1e-13)
        q = build(roll, offset, lever)
        pin.forwardKinematics(robot.model, robot.data, q)
        hip = robot.data.oMi[hip_joint].translation
        hp, _, _ = _sagittal_point(robot, hip)
        c = com_state(robot, q)
        j = robot_root_joint(robot)
        offset = (c.x - hp[0], c.z - hp[1])
        pin.framesForwardKinematics(robot.model, robot.data, q)
        foot = robot.data.oMf[robot.frame_id[f"{primary}_foot"]].translation
        pin.centerOfMass(robot.model, robot.data, q)
        com_world = robot.data.oMi[j].act(robot.data.com[j])
        lever = float(np.hypot(foot[0], foot[1]) / np.hypot(com_world[0], com_world[1]))
    v = np.zeros(robot.model.nv)
    v[robot.v_index["boom_yaw"]] = 1.0
    rate = com_state(robot, q, v).vx
    v *= speed / rate
    return RunningStart(q, v, float(apex_height), float(speed), float(alpha), primary)


def travel_radius(robot) -> float:
    """Horizontal distance (m) from the boom post to the pelvis centre in the standing configuration.

    The sagittal travel x is arc length at this radius.
    """
    q = standing_configuration(robot)
    pin.forwardKinematics(robot.model, robot.data, q)
    p = robot.data.oMi[robot.model.getJointId("left_hip_abduction")].translation
    return float(np.hypot(p[0], p[1]))


# ----------------------------------------------------------------------------------- SMM equivalents
@dataclass(frozen=True)
class EffectivePointMass:
    """The boom-mounted robot seen as a point mass at its COM, for vertical motion (boom roll).

    ``mass`` (kg): generalised roll inertia over (dz_com/droll)^2 with every other joint held;
    ``weight`` (N): generalised roll gravity load over dz_com/droll (counterweight included);
    ``gravity`` (m/s^2) = weight / mass, the effective gravity of the spring-mass model on the boom.
    """

    mass: float
    weight: float
    gravity: float


def effective_point_mass(robot, q=None) -> EffectivePointMass:
    """Effective mass, weight and gravity of the robot on the boom (default: standing config)."""
    check_robot(robot)
    q = standing_configuration(robot) if q is None else check_q(robot, q)
    i = robot.v_index["boom_roll"]
    m = pin.crba(robot.model, robot.data, q)
    dz = com_jacobian(robot, q)[1, i]
    g = generalized_gravity(robot, q)[i]
    mass = float(m[i, i] / dz**2)
    weight = float(g / dz)
    return EffectivePointMass(mass, weight, weight / mass)


def smm_energy(robot, q, v, point_mass: EffectivePointMass | None = None,
               ground_height: float = 0.0) -> float:
    """Spring-mass-equivalent energy E = m (xdot^2 + zdot^2)/2 + m g_eff (z - ground) (J).

    m and g_eff are the robot's effective point mass on the boom (:func:`effective_point_mass`,
    standing configuration unless given); x, z are the COM's sagittal coordinates (paper III-D2).
    """
    if point_mass is not None:
        instance_of("point_mass", point_mass, EffectivePointMass, "an EffectivePointMass or None")
    ground_height = finite_number("ground_height", ground_height, unit="m", error=ModelInputError)
    pm = point_mass if point_mass is not None else robot_effective_point_mass(robot)
    c = com_state(robot, q, v)
    return 0.5 * pm.mass * (c.vx**2 + c.vz**2) + pm.mass * pm.gravity * (c.z - ground_height)


def robot_effective_point_mass(robot) -> EffectivePointMass:
    """Cached :func:`effective_point_mass` at the standing configuration."""
    pm = getattr(robot, "_point_mass", None)
    if pm is None:
        pm = effective_point_mass(robot)
        robot._point_mass = pm
    return pm


def random_configuration(robot, rng: np.random.Generator, max_pitch: float = 0.5,
                         max_spring_deflection: float = 0.05):
    """A random closure-consistent configuration inside the joint limits (for tests and studies).

    Leg angles phi within +-0.6 rad of straight down, splay inside its limits, both segments inside
    their ranges (rejection sampling), abduction inside its limits, motors within
    ``max_spring_deflection`` (rad) of their segment.
    """
    check_robot(robot)
    instance_of("rng", rng, np.random.Generator, "a numpy Generator (numpy.random.default_rng(seed))")
    max_pitch = finite_number("max_pitch", max_pitch, minimum=0.0, unit="rad", error=ModelInputError)
    max_spring_deflection = finite_number("max_spring_deflection", max_spring_deflection, minimum=0.0,
                                          unit="rad", error=ModelInputError)
    lim = robot.params.limits
    coords: dict[str, float] = {
        "boom_yaw": rng.uniform(-np.pi, np.pi),
        "boom_roll": rng.uniform(-0.2, 0.4),
        "torso_pitch": rng.uniform(-max_pitch, max_pitch),
    }
    for side in SIDES:
        while True:
            phi = rng.uniform(np.pi - 0.6, np.pi + 0.6)
            rho = np.radians(rng.uniform(*lim.splay_deg))
            tf, tb = phi - rho / 2, phi + rho / 2
            if (np.radians(lim.thigh_deg[0]) < tf < np.radians(lim.thigh_deg[1])
                    and np.radians(lim.shin_deg[0]) < tb < np.radians(lim.shin_deg[1])):
                break
        coords[f"{side}_hip_abduction"] = np.radians(rng.uniform(*lim.abduction_deg))
        coords[f"{side}_thigh_front"] = tf
        coords[f"{side}_thigh_back"] = tb
        coords[f"{side}_motor_front"] = tf + rng.uniform(-1, 1) * max_spring_deflection
        coords[f"{side}_motor_back"] = tb + rng.uniform(-1, 1) * max_spring_deflection
    return full_configuration(robot, coords)
