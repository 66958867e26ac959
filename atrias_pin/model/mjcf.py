"""Export the robot's Pinocchio model to MuJoCo (MJCF), and move states between the two.

The MJCF is generated from ``robot.model`` (the Pinocchio model built from the URDF), not from a
second description, so both simulators see the same bodies:

* one MuJoCo body per Pinocchio joint, named after the URDF child link (``boom_tube``, ``torso``,
  ``left_lower_leg_link``...), placed at the joint placement in its parent body; fixed URDF links are
  already merged into their parent by Pinocchio, so each body's ``<inertial>`` is Pinocchio's merged
  inertia (mass in kg, COM in m, the full rotational inertia tensor about the COM with its products,
  ``fullinertia``, kg m^2);
* one hinge per revolute joint, with the same name, axis (in the body frame), limits (rad) and
  ``armature`` = ``robot.model.armature`` (kg m^2: the reflected rotor inertias); no damping, no
  friction loss;
* each closure ``closing_<name>_1/_2`` as ``<equality><connect body1 body2 anchor>``, the anchor
  (m) being the position of ``closing_<name>_1`` in body1; MuJoCo computes body2's anchor from the
  model configuration q = 0 (``qpos0``), where the parallelogram closes (checked here);
* every other URDF link frame (feet, closing frames, counterweight) as a ``<site>`` of that name;
* the feet as spheres of radius ``robot.params.geometry.foot_radius`` at ``left_foot``/``right_foot``;
  visual shapes (cylinders, boxes, spheres of the URDF visuals) as non-colliding geoms in group 1;
* ``gravity`` = ``robot.model.gravity`` (m/s^2).

Counterweight. In ``counterweight_mode == "force"`` the counterweight is the gravity of a massless
point at frame ``boom_counterweight``. MuJoCo cannot express a force without a mass, so by default
the MJCF carries nothing for it, and a user must apply ``robot.counterweight_mass * g`` (N, downward)
at that point at every step: :func:`apply_counterweight` writes it into ``mj_data.xfrc_applied`` of
the boom-tube body (call it before each ``mj_step``; it depends on the configuration). With
``counterweight_body=True`` the MJCF gets instead a body of mass ``robot.counterweight_mass`` and
negligible inertia at that point: the right gravity, plus the point's inertia (which the "force" mode
neglects). In ``"body"`` mode the counterweight is already part of the boom tube's inertia.

Mass matrix. Pinocchio 4's ``crba`` adds ``model.armature`` to the diagonal (tested), like MuJoCo's
``qM``; ``nonLinearEffects`` and ``qfrc_bias`` contain neither armature nor the counterweight.

Held joints. ``fixed_joints={"boom_yaw": 0.0, ...}`` removes those hinges and bakes their angle (rad)
into the body placement (the joint is welded exactly, not by a stiff constraint); the values are
stored in the model as ``<custom><numeric name="atrias_fixed:<joint>">`` so that
:func:`pinocchio_state` can rebuild the full Pinocchio q.

Loop-closure accuracy. MuJoCo's equality constraints are soft. The defaults make them as stiff as
MuJoCo allows: ``solimp`` dmin = dmax = 0.9999 (MuJoCo's maximum impedance), ``solref`` = (2 x
timestep s, damping ratio 1) (the smallest time constant MuJoCo accepts without ``refsafe``
clamping), Newton solver at tolerance 1e-12. ``noslip`` is not used: it only acts on friction
constraints. With RK4 a 1 s passive swing of both legs (boom and trunk welded) agrees with the
minimal-coordinate reference (:mod:`atrias_pin.model.reference`) to 0.7 um in foot position at
0.5 ms steps, 3 um at 1 ms, 5 um at 2 ms, 0.2 mm at 4 ms; the closures stay closed to 3e-9 m at
0.5 ms. The reference has no joint limits; pass ``joint_limits=False`` to compare free swings.
"""

from __future__ import annotations

from collections.abc import Mapping
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from ..errors import AtriasValueError
from .errors import ModelInputError
from .urdf import SIDES

#: Prefix of the custom numeric fields that record the angle (rad) of each welded joint.
FIXED_PREFIX = "atrias_fixed:"

#: Default loop-closure impedance (MuJoCo solimp: dmin, dmax, width m, midpoint, power): the stiffest
#: MuJoCo allows. The default solref is (2 x timestep s, 1), see :func:`to_mjcf`.
DEFAULT_EQUALITY_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)

#: Inertia (kg m^2, each principal value) given to the exported counterweight point body.
COUNTERWEIGHT_POINT_INERTIA = 1e-9


class MjcfExportError(AtriasValueError):
    """The Pinocchio model or an export option cannot be expressed in the requested MJCF."""


def _f(x: float) -> str:
    s = repr(float(x))
    return "0" if s in ("0.0", "-0.0") else s


def _v(values) -> str:
    return " ".join(_f(x) for x in values)


def _quat(rotation: np.ndarray) -> str:
    """MuJoCo quaternion (w x y z) of a rotation matrix."""
    quat = pin.Quaternion(np.asarray(rotation, dtype=float)).normalized()
    return _v((quat.w, quat.x, quat.y, quat.z))


def _is_identity(rotation: np.ndarray) -> bool:
    return bool(np.array_equal(rotation, np.eye(3)))


def _pose_attributes(placement: pin.SE3) -> str:
    out = f' pos="{_v(placement.translation)}"'
    if not _is_identity(placement.rotation):
        out += f' quat="{_quat(placement.rotation)}"'
    return out


def revolute_axis(model: pin.Model, joint_id: int) -> np.ndarray:
    """Unit rotation axis of a revolute joint, in the joint's frame.

    Raises :class:`MjcfExportError` if the joint is not a 1-DOF revolute joint about its origin
    (the only kind the ATRIAS URDF uses and this exporter writes as a MuJoCo hinge).
    """
    jmodel = model.joints[joint_id]
    name = model.names[joint_id]
    if jmodel.nq != 1 or jmodel.nv != 1:
        raise MjcfExportError(f"joint {name!r} ({jmodel.shortname()}): nq = {jmodel.nq}, "
                              f"nv = {jmodel.nv}; only 1-DOF revolute joints (nq = nv = 1) are exported")
    jdata = jmodel.createData()
    jmodel.calc(jdata, np.zeros(1))
    s = np.asarray(jdata.S).reshape(6)
    linear, angular = s[:3], s[3:]
    if np.linalg.norm(linear) > 1e-12 or abs(np.linalg.norm(angular) - 1.0) > 1e-12:
        raise MjcfExportError(f"joint {name!r} ({jmodel.shortname()}): motion subspace {s} is not "
                              "a unit rotation about the joint origin; only revolute joints are exported")
    return angular


def _body_names(model: pin.Model) -> dict[int, str]:
    """Joint id -> name of the URDF link that the joint moves (the BODY frame right after it)."""
    names = {0: "world"}
    for fid, frame in enumerate(model.frames):
        if frame.type != pin.FrameType.BODY or frame.parentJoint == 0:
            continue
        parent = model.frames[frame.parentFrame]
        if parent.type == pin.FrameType.JOINT and frame.parentJoint not in names:
            names[frame.parentJoint] = frame.name
    for j in range(1, model.njoints):
        names.setdefault(j, f"{model.names[j]}_body")
    return names


def _check_fixed_joints(robot, fixed_joints) -> dict[str, float]:
    if fixed_joints is None:
        return {}
    if not isinstance(fixed_joints, Mapping):
        raise MjcfExportError(f"fixed_joints = {fixed_joints!r}: must be a mapping joint name -> "
                              "angle (rad), e.g. {'boom_yaw': 0.0}")
    out = {}
    for name, value in fixed_joints.items():
        if name not in robot.v_index:
            raise MjcfExportError(f"fixed_joints: unknown joint {name!r}; allowed: "
                                  f"{sorted(robot.v_index)}")
        value = float(value)
        if not np.isfinite(value):
            raise MjcfExportError(f"fixed_joints[{name!r}] = {value}: must be a finite angle (rad)")
        out[name] = value
    return out


def _check_closures_at_model_configuration(robot, fixed: dict[str, float]) -> None:
    """MuJoCo's connect takes body2's anchor from the model configuration: the loop must close there."""
    q = pin.neutral(robot.model)
    for name, value in fixed.items():
        q[robot.q_index[name]] = value
    res = robot.closure_residuals(q)
    if np.max(res) > 1e-12:
        bad = {c.name: float(r) for c, r in zip(robot.closures, res)}
        raise MjcfExportError(
            f"the loop closures are open by {bad} m at the MJCF's model configuration (all joints 0, "
            f"welded joints {fixed}); MuJoCo's <connect> needs them closed there (<= 1e-12 m)")


def _geometry_xml(geom_obj, name: str, cls: str) -> str | None:
    """A MuJoCo geom for a Pinocchio (coal) visual shape; None for unsupported shapes."""
    shape = geom_obj.geometry
    kind = type(shape).__name__
    if kind == "Cylinder":
        size, mj = f"{_f(shape.radius)} {_f(shape.halfLength)}", "cylinder"
    elif kind == "Box":
        size, mj = _v(shape.halfSide), "box"
    elif kind == "Sphere":
        size, mj = _f(shape.radius), "sphere"
    elif kind == "Capsule":
        size, mj = f"{_f(shape.radius)} {_f(shape.halfLength)}", "capsule"
    else:
        return None
    rgba = _v(np.round(np.asarray(geom_obj.meshColor, dtype=float), 6))
    return (f'<geom name={quoteattr(name)} class="{cls}" type="{mj}" size="{size}"'
            f'{_pose_attributes(geom_obj.placement)} rgba="{rgba}"/>')


def to_mjcf(robot, *, ground: bool = True, timestep: float = 0.0005, contact: bool = False,
            counterweight_body: bool = False, fixed_joints: Mapping[str, float] | None = None,
            joint_limits: bool = True, visuals: bool = True, integrator: str = "RK4",
            equality_solref: tuple[float, float] | None = None,
            equality_solimp: tuple[float, ...] = DEFAULT_EQUALITY_SOLIMP,
            solver_tolerance: float = 1e-12, solver_iterations: int = 200,
            sea_springs: Mapping[str, tuple[float, float]] | None = None) -> str:
    """MuJoCo MJCF (XML text) of the robot's Pinocchio model (see the module docstring).

    Parameters
    ----------
    ground:
        Add a ground plane at z = 0 (geom ``ground``).
    timestep:
        MuJoCo time step (s), > 0.
    contact:
        ``False`` (default): every geom has contype = conaffinity = 0 and contacts are disabled.
        ``True``: the foot spheres collide with the ground (only), with MuJoCo's default contact
        model, which is not the project's ground model.
    counterweight_body:
        In ``"force"`` counterweight mode, export the counterweight as a body of mass
        ``robot.counterweight_mass`` (kg) and inertia ``COUNTERWEIGHT_POINT_INERTIA`` at frame
        ``boom_counterweight``. Default ``False``: nothing is exported, apply it with
        :func:`apply_counterweight`. Not allowed in ``"body"`` mode (it is already a body).
    fixed_joints:
        Joint name -> angle (rad) of joints welded at that angle (removed from the MJCF).
    joint_limits:
        Export the joint ranges (rad) as MuJoCo limits (``limited="true"``); ``False`` leaves every
        hinge unlimited.
    visuals:
        Add the URDF's visual shapes as non-colliding geoms (group 1).
    integrator:
        MuJoCo integrator (``"RK4"``, ``"Euler"``, ``"implicit"``, ``"implicitfast"``).
    equality_solref, equality_solimp:
        MuJoCo softness of the loop-closure constraints. ``solref = (timeconst s, dampratio)``,
        default ``(2 * timestep, 1)``; ``solimp`` default ``(0.9999, 0.9999, ...)``: MuJoCo's
        stiffest admissible impedance, so that the closures behave as nearly hard constraints.
    solver_tolerance, solver_iterations:
        MuJoCo constraint-solver tolerance (dimensionless) and iteration cap.
    sea_springs:
        SEA actuator name (``"left_front"``, ...) -> (stiffness N m/rad, damping N m s/rad): adds each
        leaf spring as a fixed tendon of length q_motor - q_segment (rest length 0), the MuJoCo
        equivalent of the simulator's ``sea`` actuators (motors and electrics not included).
    """
    model = robot.model
    if not (np.isfinite(timestep) and timestep > 0):
        raise MjcfExportError(f"timestep = {timestep}: must be a positive time step (s)")
    if integrator not in ("RK4", "Euler", "implicit", "implicitfast"):
        raise MjcfExportError(f"integrator = {integrator!r}: allowed 'RK4', 'Euler', 'implicit', "
                              "'implicitfast'")
    if counterweight_body and robot.counterweight_mode != "force":
        raise MjcfExportError(
            f"counterweight_body = True with counterweight_mode = {robot.counterweight_mode!r}: the "
            "counterweight is already a body of the model; the flag is only for 'force' mode")
    if equality_solref is None:
        equality_solref = (2.0 * timestep, 1.0)
    if len(equality_solref) != 2 or equality_solref[0] <= 0 or equality_solref[1] <= 0:
        raise MjcfExportError(f"equality_solref = {equality_solref}: expected (timeconst > 0 s, "
                              "dampratio > 0)")
    if len(equality_solimp) not in (3, 5) or not (0 < equality_solimp[0] < 1
                                                  and 0 < equality_solimp[1] < 1):
        raise MjcfExportError(f"equality_solimp = {equality_solimp}: expected (dmin, dmax, width"
                              "[, midpoint, power]) with 0 < dmin, dmax < 1")
    fixed = _check_fixed_joints(robot, fixed_joints)
    _check_closures_at_model_configuration(robot, fixed)

    body_name = _body_names(model)
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        children[model.parents[j]].append(j)
    sites: dict[int, list[str]] = {j: [] for j in range(model.njoints)}
    for frame in model.frames:
        if frame.type != pin.FrameType.BODY or body_name.get(frame.parentJoint) == frame.name:
            continue  # not a link, or the link that is the MuJoCo body itself (incl. "world")
        sites[frame.parentJoint].append(
            f'<site name={quoteattr(frame.name)} class="frame"{_pose_attributes(frame.placement)}/>')
    geoms: dict[int, list[str]] = {j: [] for j in range(model.njoints)}
    radius = robot.params.geometry.foot_radius
    for side in SIDES:
        frame = model.frames[robot.frame_id[f"{side}_foot"]]
        geoms[frame.parentJoint].append(
            f'<geom name="{side}_foot" class="foot" type="sphere" size="{_f(radius)}" '
            f'pos="{_v(frame.placement.translation)}"/>')
    if visuals:
        foot_frames = {robot.frame_id[f"{side}_foot"] for side in SIDES}
        for gobj in robot.visual_model.geometryObjects:
            if gobj.parentFrame in foot_frames:
                continue  # the feet are already there, as the foot spheres
            xml = _geometry_xml(gobj, f"visual_{gobj.name}", "visual")
            if xml is not None:
                geoms[gobj.parentJoint].append(xml)
    if counterweight_body:
        frame = model.frames[robot.counterweight_frame]
        i = COUNTERWEIGHT_POINT_INERTIA
        counterweight_xml = (
            f'<body name="boom_counterweight_mass"{_pose_attributes(frame.placement)}>'
            f'<inertial pos="0 0 0" mass="{_f(robot.counterweight_mass)}" '
            f'diaginertia="{_v((i, i, i))}"/></body>')
    else:
        counterweight_xml = None

    def body_xml(j: int, indent: str) -> list[str]:
        name = model.names[j]
        placement = model.jointPlacements[j]
        axis = revolute_axis(model, j)
        lines = []
        if name in fixed:
            welded = pin.SE3(placement.rotation @ pin.exp3(axis * fixed[name]), placement.translation)
            lines.append(f"{indent}<body name={quoteattr(body_name[j])}{_pose_attributes(welded)}>"
                         f"<!-- joint {name} welded at {_f(fixed[name])} rad -->")
        else:
            lines.append(f"{indent}<body name={quoteattr(body_name[j])}{_pose_attributes(placement)}>")
        inertia = model.inertias[j]
        rot = inertia.inertia
        lines.append(
            f'{indent}  <inertial pos="{_v(inertia.lever)}" mass="{_f(inertia.mass)}" '
            f'fullinertia="{_v((rot[0, 0], rot[1, 1], rot[2, 2], rot[0, 1], rot[0, 2], rot[1, 2]))}"/>')
        if name not in fixed:
            iv = model.joints[j].idx_v
            lim = ""
            if joint_limits:
                lo, hi = model.lowerPositionLimit[iv], model.upperPositionLimit[iv]
                lim = f' limited="true" range="{_f(lo)} {_f(hi)}"'
            else:
                lim = ' limited="false"'
            lines.append(f'{indent}  <joint name={quoteattr(name)} type="hinge" axis="{_v(axis)}"'
                         f'{lim} armature="{_f(model.armature[iv])}" damping="0" frictionloss="0"/>')
        lines += [f"{indent}  {x}" for x in geoms[j] + sites[j]]
        if counterweight_xml is not None and j == model.frames[robot.counterweight_frame].parentJoint:
            lines.append(f"{indent}  {counterweight_xml}")
        for k in children[j]:
            lines += body_xml(k, indent + "  ")
        lines.append(f"{indent}</body>")
        return lines

    contype = "1" if contact else "0"
    out = [
        '<mujoco model="atrias">',
        "  <!-- generated by atrias_pin.model.mjcf.to_mjcf from the Pinocchio model; do not edit -->",
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="false" boundmass="0" '
        'boundinertia="0" balanceinertia="false"/>',
        f'  <option timestep="{_f(timestep)}" gravity="{_v(model.gravity.linear)}" '
        f'integrator="{integrator}" solver="Newton" tolerance="{_f(solver_tolerance)}" '
        f'iterations="{int(solver_iterations)}" ls_tolerance="1e-12">',
        f'    <flag contact="{"enable" if contact else "disable"}" energy="enable"/>',
        "  </option>",
        "  <default>",
        '    <default class="visual"><geom contype="0" conaffinity="0" group="1" mass="0"/></default>',
        f'    <default class="foot"><geom contype="{"2" if contact else "0"}" conaffinity="{contype}"'
        ' group="0" rgba="0.1 0.1 0.1 1" mass="0"/></default>',
        '    <default class="frame"><site size="0.01" group="3" rgba="0 0.6 1 0.5"/></default>',
        "  </default>",
    ]
    if fixed:
        out.append("  <custom>")
        for name, value in fixed.items():
            out.append(f'    <numeric name={quoteattr(FIXED_PREFIX + name)} data="{_f(value)}"/>')
        out.append("  </custom>")
    out.append("  <worldbody>")
    out.append('    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>')
    if ground:
        out.append(f'    <geom name="ground" type="plane" size="0 0 0.5" contype="{"2" if contact else "0"}"'
                   f' conaffinity="{"2" if contact else "0"}" rgba="0.8 0.8 0.8 1"/>')
    out += [f"    {x}" for x in geoms[0] + sites[0]]
    for k in children[0]:
        out += body_xml(k, "    ")
    out.append("  </worldbody>")
    out.append("  <equality>")
    solref = _v(equality_solref)
    solimp = _v(equality_solimp)
    for c in robot.closures:
        f1, f2 = model.frames[c.frame1_id], model.frames[c.frame2_id]
        out.append(f'    <connect name={quoteattr(c.name)} body1={quoteattr(body_name[f1.parentJoint])} '
                   f'body2={quoteattr(body_name[f2.parentJoint])} anchor="{_v(f1.placement.translation)}" '
                   f'solref="{solref}" solimp="{solimp}"/>')
    out.append("  </equality>")
    if sea_springs:
        from .robot import SEA_ACTUATORS

        out.append("  <tendon>")
        for act, (k, b) in sea_springs.items():
            if act not in SEA_ACTUATORS:
                raise MjcfExportError(f"sea_springs: unknown actuator {act!r}; allowed: "
                                      f"{sorted(SEA_ACTUATORS)}")
            if not (np.isfinite(k) and k > 0 and np.isfinite(b) and b >= 0):
                raise MjcfExportError(f"sea_springs[{act!r}] = ({k}, {b}): need stiffness > 0, "
                                      "damping >= 0")
            motor, segment = SEA_ACTUATORS[act]
            out.append(f'    <fixed name="spring_{act}" stiffness="{_f(k)}" damping="{_f(b)}" '
                       f'springlength="0">')
            out.append(f'      <joint joint="{motor}" coef="1"/>')
            out.append(f'      <joint joint="{segment}" coef="-1"/>')
            out.append("    </fixed>")
        out.append("  </tendon>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def load_mujoco_model(robot, **to_mjcf_options):
    """Compile :func:`to_mjcf` (same keyword options) with MuJoCo; returns ``(mj_model, mj_data)``."""
    import mujoco

    mj_model = mujoco.MjModel.from_xml_string(to_mjcf(robot, **to_mjcf_options))
    return mj_model, mujoco.MjData(mj_model)


# ------------------------------------------------------------------------------------- state maps
def mujoco_joint_map(robot, mj_model) -> dict[str, tuple[int, int]]:
    """Joint name -> (qpos address, qvel address) in the MuJoCo model, for the robot's joints present
    in it (welded joints are absent). Raises if a MuJoCo hinge is not a robot joint."""
    import mujoco

    out = {}
    for jid in range(mj_model.njnt):
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, jid)
        if name not in robot.v_index:
            raise MjcfExportError(f"MuJoCo joint {name!r} (id {jid}) is not a joint of the robot; "
                                  "was the MuJoCo model made by to_mjcf for this robot?")
        out[name] = (int(mj_model.jnt_qposadr[jid]), int(mj_model.jnt_dofadr[jid]))
    return out


def fixed_joint_values(mj_model) -> dict[str, float]:
    """The welded joints of a model made by :func:`to_mjcf` and their angles (rad)."""
    import mujoco

    out = {}
    for i in range(mj_model.nnumeric):
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_NUMERIC, i)
        if name.startswith(FIXED_PREFIX):
            adr = mj_model.numeric_adr[i]
            out[name[len(FIXED_PREFIX):]] = float(mj_model.numeric_data[adr])
    return out


def set_mujoco_state(robot, mj_model, mj_data, q, v=None, *, check_fixed: bool = True,
                     fixed_tolerance: float = 1e-12) -> None:
    """Write a Pinocchio configuration q (rad) and velocity v (rad/s, default 0) into ``mj_data``.

    Welded joints must have their welded angle in q (within ``fixed_tolerance`` rad) and zero
    velocity, unless ``check_fixed`` is False. Only qpos/qvel are written; call ``mj_forward`` after.
    """
    from .wholebody import check_q, check_robot, check_v

    check_robot(robot)
    q = check_q(robot, q)
    v = np.zeros(robot.model.nv) if v is None else check_v(robot, v)
    if check_fixed:
        for name, value in fixed_joint_values(mj_model).items():
            qi, vi = robot.q_index[name], robot.v_index[name]
            if abs(q[qi] - value) > fixed_tolerance or abs(v[vi]) > fixed_tolerance:
                raise ModelInputError(
                    f"q: joint {name!r} is welded at {value} rad in the MuJoCo model, but q = {q[qi]} rad, "
                    f"v = {v[vi]} rad/s; allowed: within {fixed_tolerance} of the welded value, v = 0")
    for name, (qa, va) in mujoco_joint_map(robot, mj_model).items():
        mj_data.qpos[qa] = q[robot.q_index[name]]
        mj_data.qvel[va] = v[robot.v_index[name]]


def pinocchio_state(robot, mj_model, mj_data) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio (q rad, v rad/s) of a MuJoCo state; welded joints get their welded angle, v = 0."""
    q = pin.neutral(robot.model)
    v = np.zeros(robot.model.nv)
    for name, value in fixed_joint_values(mj_model).items():
        q[robot.q_index[name]] = value
    for name, (qa, va) in mujoco_joint_map(robot, mj_model).items():
        q[robot.q_index[name]] = mj_data.qpos[qa]
        v[robot.v_index[name]] = mj_data.qvel[va]
    return q, v


def pinocchio_to_mujoco_matrix(robot, mj_model) -> np.ndarray:
    """Selection matrix P (MuJoCo nv x Pinocchio nv) with v_mujoco = P v_pinocchio."""
    p = np.zeros((mj_model.nv, robot.model.nv))
    for name, (_, va) in mujoco_joint_map(robot, mj_model).items():
        p[va, robot.v_index[name]] = 1.0
    return p


# ------------------------------------------------------------------------------------- counterweight
def apply_counterweight(mj_model, mj_data, robot, *, update_kinematics: bool = True) -> np.ndarray:
    """Set the counterweight's weight on the boom-tube body's ``xfrc_applied`` (call before each step).

    In ``"force"`` mode: a force ``f = robot.counterweight_mass * gravity`` (N, gravity of the MuJoCo
    model) at the world position p of frame ``boom_counterweight``, written as MuJoCo wants it, at the
    body's COM c (``xipos``): force f and torque (p - c) x f (N m). The point depends on the boom's
    configuration, so call this before every ``mj_step``. With ``update_kinematics`` (default) it
    first runs ``mj_kinematics`` on the current qpos (after ``mj_step``, ``xpos`` is that of an
    intermediate state, not of the new qpos). MuJoCo holds ``xfrc_applied`` constant over a step
    (also across RK4's stages), so the counterweight is first-order in the time step: in the
    tests, 0.13 mm of foot-position error after 1 s of free fall at 0.5 ms steps.

    Overwrites only that body's row and returns the 6-vector written. In ``"body"`` mode, or if the
    model has the ``boom_counterweight_mass`` body (``counterweight_body=True``), writes zeros: the
    weight is already in the model.
    """
    import mujoco

    frame = robot.model.frames[robot.counterweight_frame]
    bname = _body_names(robot.model)[frame.parentJoint]
    bid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, bname)
    if bid < 0:
        raise MjcfExportError(f"body {bname!r} (carrying the counterweight frame) not in the MuJoCo model")
    wrench = np.zeros(6)
    has_body = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "boom_counterweight_mass") >= 0
    if robot.counterweight_mode == "force" and not has_body:
        if update_kinematics:
            mujoco.mj_kinematics(mj_model, mj_data)
        rot = mj_data.xmat[bid].reshape(3, 3)
        point = mj_data.xpos[bid] + rot @ frame.placement.translation
        force = robot.counterweight_mass * np.asarray(mj_model.opt.gravity, dtype=float)
        wrench[:3] = force
        wrench[3:] = np.cross(point - mj_data.xipos[bid], force)
    mj_data.xfrc_applied[bid] = wrench
    return wrench


# ------------------------------------------------------------------------------------- checks
def mujoco_mass_matrix(mj_model, mj_data) -> np.ndarray:
    """Dense MuJoCo joint-space inertia (nv x nv, armature included) of the last ``mj_forward``."""
    import mujoco

    m = np.zeros((mj_model.nv, mj_model.nv))
    try:
        mujoco.mj_fullM(mj_model, mj_data, m)       # MuJoCo >= 3.4 / 4: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(mj_model, m, mj_data.qM)    # older: (m, dst, M)
    return m
