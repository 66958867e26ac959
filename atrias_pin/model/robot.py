"""Load ATRIAS into Pinocchio: model, geometry, loop-closure constraints and named indices."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import AtriasValueError
from .errors import ModelInputError
from .params import RobotParams, load_robot_params, robot_params_from_dict
from .urdf import SIDES, generate_urdf

#: The 13 independent coordinates, in this order (the paper's 13 DOF: 2 boom, 1 trunk pitch,
#: 2 frontal-plane, 4 four-bar, 4 SEA motors).
INDEPENDENT_JOINTS: tuple[str, ...] = (
    "boom_yaw", "boom_roll", "torso_pitch",
    "left_hip_abduction", "left_thigh_front", "left_thigh_back",
    "right_hip_abduction", "right_thigh_front", "right_thigh_back",
    "left_motor_front", "left_motor_back", "right_motor_front", "right_motor_back",
)

#: Sagittal actuators (SEA motors) and the segment joint each drives through its leaf spring.
SEA_ACTUATORS: dict[str, tuple[str, str]] = {
    f"{side}_{part}": (f"{side}_motor_{part}", f"{side}_thigh_{part}")
    for side in SIDES for part in ("front", "back")
}


class ClosureError(AtriasValueError):
    """The URDF's loop-closure frames are missing, unpaired or attached to the same body."""


@dataclass(frozen=True)
class Closure:
    """One declared loop closure: the two frames (names and ids) whose origins must coincide."""

    name: str
    frame1: str
    frame2: str
    frame1_id: int
    frame2_id: int


@dataclass(frozen=True)
class Transmission:
    """A motor's transmission as declared in the URDF."""

    actuator: str
    joint: str
    reduction: float
    rotor_inertia: float

    @property
    def reflected_inertia(self) -> float:
        """Rotor inertia seen at the joint, J N^2 (kg m^2)."""
        return self.rotor_inertia * self.reduction**2


def _urdf_transmissions(urdf_text: str) -> dict[str, Transmission]:
    root = ET.fromstring(urdf_text)
    out: dict[str, Transmission] = {}
    for tr in root.findall("transmission"):
        joint = tr.find("joint")
        act = tr.find("actuator")
        if joint is None or act is None:
            continue
        red = act.findtext("mechanicalReduction", "1")
        rot = act.findtext("rotorInertia", "0")
        out[joint.get("name")] = Transmission(act.get("name"), joint.get("name"), float(red),
                                              float(rot))
    return out


def find_closures(model: pin.Model) -> list[Closure]:
    """Find the loop closures declared by frames ``closing_<name>_1`` / ``closing_<name>_2``.

    Raises :class:`ClosureError` if there are none, if a frame has no partner, or if both frames of
    a pair hang from the same joint (the constraint would be void).
    """
    names = [f.name for f in model.frames]
    pairs: dict[str, dict[str, int]] = {}
    for fid, n in enumerate(names):
        if n.startswith("closing_") and (n.endswith("_1") or n.endswith("_2")):
            if model.frames[fid].type != pin.FrameType.BODY:
                continue
            pairs.setdefault(n[len("closing_"):-2], {})[n[-1]] = fid
    if not pairs:
        raise ClosureError(
            "the URDF declares no loop closure: expected pairs of links named "
            "closing_<name>_1 and closing_<name>_2 (fixed to the two bodies that close each loop)"
        )
    out = []
    for name, ends in sorted(pairs.items()):
        if set(ends) != {"1", "2"}:
            have = next(iter(ends))
            missing = "2" if have == "1" else "1"
            raise ClosureError(
                f"closure {name!r} is dangling: frame closing_{name}_{have} exists but "
                f"closing_{name}_{missing} does not; each closure needs both frames"
            )
        f1, f2 = model.frames[ends["1"]], model.frames[ends["2"]]
        if f1.parentJoint == f2.parentJoint:
            raise ClosureError(
                f"closure {name!r}: closing_{name}_1 and closing_{name}_2 are on the same body "
                f"(joint {model.names[f1.parentJoint]}), so they cannot close a loop"
            )
        out.append(Closure(name, f1.name, f2.name, ends["1"], ends["2"]))
    return out


def closure_constraint_models(model: pin.Model, closures: list[Closure]):
    """Pinocchio 4 constraint models for the closures (3-D point constraints, LOCAL frame).

    In the planar four-bar a 3-D point constraint has rank 2, so solvers need a proximal
    regularisation (mu > 0) or a rank-revealing solve.
    """
    cms = pin.StdVec_RigidConstraintModel()
    for c in closures:
        f1, f2 = model.frames[c.frame1_id], model.frames[c.frame2_id]
        cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, f1.parentJoint,
                                      f1.placement, f2.parentJoint, f2.placement,
                                      pin.ReferenceFrame.LOCAL)
        cm.name = c.name
        cms.append(cm)
    return cms


class Robot(pin.RobotWrapper):
    """ATRIAS on its boom: a :class:`pinocchio.RobotWrapper` with closures, indices and parameters.

    Attributes beyond RobotWrapper's (``model``, ``data``, ``visual_model``, ``collision_model``...):

    * ``params``: :class:`~atrias_pin.model.params.RobotParams` of the preset;
    * ``urdf``: the URDF text the model was built from; ``urdf_path`` if it came from a file;
    * ``closures``: the declared :class:`Closure` list; ``constraint_models`` / ``constraint_datas``:
      Pinocchio constraint models of those closures;
    * ``q_index`` / ``v_index``: joint name -> index in q / v; ``frame_id``: frame name -> id;
    * ``transmissions``: joint name -> :class:`Transmission` (gear ratio and rotor inertia);
    * ``independent_joints``: the 13 independent coordinates; ``independent_matrix`` (17 x 13) maps
      them to the full q (and v) exactly: q = A q_ind;
    * ``counterweight_mass`` / ``counterweight_frame`` / ``counterweight_mode``.

    ``str(robot)`` is :meth:`summary` (what ``atrias model`` prints); ``repr(robot)`` one line,
    e.g. ``Robot(preset='paper', nv=17, independent DOF=13, mass=58.19 kg)``.
    """

    def __init__(self, params: RobotParams, urdf_text: str, urdf_path: Path | None = None):
        model = pin.buildModelFromXML(urdf_text)
        model.gravity.linear = np.array([0.0, 0.0, -params.gravity])
        visual = pin.buildGeomFromUrdfString(model, urdf_text, pin.GeometryType.VISUAL)
        collision = pin.buildGeomFromUrdfString(model, urdf_text, pin.GeometryType.COLLISION)
        self.params = params
        self.urdf = urdf_text
        self.urdf_path = urdf_path
        self.closures = find_closures(model)
        self.transmissions = _urdf_transmissions(urdf_text)
        self.q_index = {model.names[j]: model.joints[j].idx_q for j in range(1, model.njoints)}
        self.v_index = {model.names[j]: model.joints[j].idx_v for j in range(1, model.njoints)}
        self.frame_id = {f.name: i for i, f in enumerate(model.frames)}
        # armature: reflected rotor inertia. A sagittal rotor body already carries J about its axis
        # (it turns with the hip shaft), so its joint gets J (N^2 - 1); abduction rotors are not
        # bodies, so the abduction joint gets J N^2.
        for joint, t in self.transmissions.items():
            body_share = t.rotor_inertia if joint.split("_")[1] == "motor" else 0.0
            model.armature[self.v_index[joint]] = t.reflected_inertia - body_share
        constraint_models = closure_constraint_models(model, self.closures)
        super().__init__(model, collision, visual, constraint_models=constraint_models)
        self.constraint_datas = pin.StdVec_RigidConstraintData()
        for cm in self.constraint_models:
            self.constraint_datas.append(cm.createData())
        self.counterweight_mode = params.boom.counterweight_mode
        self.counterweight_mass = params.boom.counterweight_mass
        self.counterweight_frame = self.frame_id["boom_counterweight"]
        self.independent_joints = INDEPENDENT_JOINTS
        self.independent_matrix = self._independent_matrix()
        self.gravity = params.gravity
        from .wholebody import travel_radius  # late import: wholebody needs a Robot

        self.travel_radius = travel_radius(self)

    # ------------------------------------------------------------------ indices
    def _independent_matrix(self) -> np.ndarray:
        a = np.zeros((self.model.nv, len(INDEPENDENT_JOINTS)))
        col = {n: i for i, n in enumerate(INDEPENDENT_JOINTS)}
        for n, i in col.items():
            a[self.v_index[n], i] = 1.0
        for side in SIDES:
            f, b = col[f"{side}_thigh_front"], col[f"{side}_thigh_back"]
            # parallelogram: lower leg parallel to the back segment, four-bar link to the front one
            a[self.v_index[f"{side}_lower_leg"], [f, b]] = (-1.0, 1.0)
            a[self.v_index[f"{side}_four_bar"], [f, b]] = (1.0, -1.0)
        return a

    @property
    def nv_independent(self) -> int:
        """Number of independent degrees of freedom (13)."""
        return len(self.independent_joints)

    def joint_q(self, q: np.ndarray, joint: str) -> float:
        """Value of one joint's coordinate in q (rad)."""
        from .wholebody import check_q

        q = check_q(self, q)
        if not isinstance(joint, str) or joint not in self.q_index:
            raise ModelInputError(f"joint = {joint!r}: not a joint of the model; allowed: "
                                  f"{', '.join(self.q_index)}")
        return float(q[self.q_index[joint]])

    def closure_residuals(self, q: np.ndarray) -> np.ndarray:
        """Distances (m) between the two frames of each closure at configuration q."""
        from .wholebody import check_q

        q = check_q(self, q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([
            np.linalg.norm(self.data.oMf[c.frame1_id].translation
                           - self.data.oMf[c.frame2_id].translation)
            for c in self.closures
        ])

    def closure_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Stacked 3-D closure Jacobians (3 per closure x nv), world-aligned frame differences."""
        from .wholebody import check_q

        q = check_q(self, q)
        rows = []
        pin.computeJointJacobians(self.model, self.data, q)
        pin.framesForwardKinematics(self.model, self.data, q)
        for c in self.closures:
            j1 = pin.getFrameJacobian(self.model, self.data, c.frame1_id,
                                      pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
            j2 = pin.getFrameJacobian(self.model, self.data, c.frame2_id,
                                      pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
            rows.append(j1 - j2)
        return np.vstack(rows)

    # ------------------------------------------------------------------ description
    def _robot_mass(self) -> float:
        """Mass (kg) of the torso subtree, from the model's inertias (no data touched)."""
        root = self.model.getJointId("torso_pitch")
        return float(sum(self.model.inertias[i].mass for i in self.model.subtrees[root]))

    def __repr__(self) -> str:
        return (f"Robot(preset={self.params.name!r}, nv={self.model.nv}, independent DOF="
                f"{self.nv_independent}, mass={self._robot_mass():.2f} kg)")

    def __str__(self) -> str:
        return self.summary()

    def summary(self) -> str:
        """The model described in a few lines: DOF and closures, independent coordinates, masses,
        reflected rotor inertia, the effective point mass on the boom, parameter sources (the text
        ``atrias model`` prints). Uses ``self.data`` for the kinematics."""
        from .wholebody import effective_point_mass, robot_mass, standing_configuration

        p = self.params
        m = self.model
        s = np.linalg.svd(self.closure_jacobian(standing_configuration(self)), compute_uv=False)
        rank = int(np.sum(s > 1e-9))
        pm = effective_point_mass(self)
        return "\n".join([
            f"ATRIAS on boom, preset '{p.name}': {p.description}",
            f"URDF: {self.urdf_path or '(generated from the preset)'}",
            f"DOF: tree nq = {m.nq}, nv = {m.nv}; {len(self.closures)} loop closures "
            f"(rank {rank}) -> {m.nv - rank} independent DOF",
            "closures: " + ", ".join(f"{c.name} ({c.frame1} = {c.frame2})" for c in self.closures),
            "independent coordinates: " + ", ".join(self.independent_joints),
            f"masses: robot {robot_mass(self):.4f} kg (torso {p.torso.mass}, hip shafts 2 x "
            f"{p.hip_shaft.mass}, legs 2 x {p.leg_mass:.4f}); boom tube {p.boom.tube_mass}, yaw shaft "
            f"{p.boom.yaw_shaft_mass}, counterweight {p.boom.counterweight_mass} kg "
            f"({p.boom.counterweight_mode})",
            f"reflected rotor inertia: sagittal {p.transmission.sagittal_reflected_inertia:.4f} kg m^2 "
            f"(gear {p.transmission.sagittal_gear_ratio:g}:1), abduction "
            f"{p.transmission.abduction_reflected_inertia:.4f} kg m^2",
            f"on the boom, standing: effective mass {pm.mass:.3f} kg, effective gravity "
            f"{pm.gravity:.4f} m/s^2 (authors' lumped values: {p.lumped.total_mass_measured} kg, "
            f"{p.lumped.reduced_gravity} m/s^2); travel radius {self.travel_radius:.4f} m",
            f"parameter sources: see the comments of atrias_pin/presets/{p.name}.toml and docs/model.md",
        ])


@lru_cache(maxsize=None)
def _shipped_urdf_text() -> str:
    return (resources.files("atrias_pin") / "urdf" / "atrias.urdf").read_text()


def load_robot(preset: str | Path = "paper", urdf: str | Path | None = None) -> Robot:
    """Load ATRIAS on its boom (one call, in the spirit of example-robot-data).

    Parameters
    ----------
    preset:
        A shipped parameter preset name (``atrias_pin.model.available_presets()``) or a path to a
        preset TOML file.
    urdf:
        Optional URDF file to load instead of the one generated from the preset (the file must follow
        the conventions of :mod:`atrias_pin.model.urdf`, including the closure frames).

    The ``paper`` preset loads the shipped ``urdf/atrias.urdf``; other presets generate their URDF.
    """
    params = load_robot_params(preset)
    if urdf is not None:
        path = Path(urdf)
        if not path.exists():
            raise FileNotFoundError(f"urdf = {str(path)!r}: no such file")
        return Robot(params, path.read_text(), path)
    text = generate_urdf(params)
    if preset == "paper":
        shipped = _shipped_urdf_text()
        path = Path(str(resources.files("atrias_pin") / "urdf" / "atrias.urdf"))
        if shipped == text:
            return Robot(params, shipped, path)
    return Robot(params, text)


def robot_from_dict(preset: dict) -> Robot:
    """Build a Robot from an already-parsed preset mapping (e.g. a modified copy of a preset)."""
    params = robot_params_from_dict(preset)
    return Robot(params, generate_urdf(params))
