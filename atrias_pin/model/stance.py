"""The terms of the paper's eq. (4), computed from the full Pinocchio model with its loop closures.

Reduction (documented in docs/model.md): in stance the paper's coordinates are

    y = [x, z, L, gamma, theta]: COM travel and height (sagittal frame), stance-leg length (hip to
        foot), global stance-leg angle gamma = theta + phi, torso pitch theta.

They are a smooth change of coordinates of five independent joints of the full model,

    p = [boom_yaw, boom_roll, torso_pitch, <side>_thigh_front, <side>_thigh_back],

and every other DOF is *held*: the swing leg and both abduction joints keep their current angle with
zero velocity and acceleration, and the four rotors are held, so that each spring torque reacts on the
hip shaft (the rotor in equilibrium: motor torque = spring torque). The four-bar's dependent joints
follow p exactly (parallelogram: q = A p with a constant A). Then, on the full model,

    M_p = A^T M A,   h_p = -A^T (C(q, A pdot) A pdot + g(q))   (Pinocchio CRBA / RNEA, counterweight
    included),  S_p = A^T [e_front e_back],  J_p = J_foot A,

and with T = dy/dp and (Tdot pdot) the drift of y, the paper's terms are

    M = T^-T M_p T^-1,  h = T^-T (h_p + M_p T^-1 Tdot pdot),  S = T^-T S_p,  J = J_p T^-1,
    Jdot ydot = Jdot_p pdot - J Tdot pdot.

Signs follow eq. (4) as printed: M ydd = h + S tau + J^T F, J ydd = -Jdot ydot, with F the ground
reaction force on the foot (sagittal x, z) and tau = (tau_front, tau_back) the spring torques on the
segments. So ``h`` is minus Pinocchio's nonlinear effects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._validate import as_vector
from ..errors import AtriasTypeError
from .errors import ModelInputError
from .wholebody import (LWA, _sagittal_point, check_q, check_robot, check_side, check_v,
                        counterweight_force, robot_com_world, robot_root_joint, sagittal_jacobian)

STANCE_COORDINATES = ("com_x", "com_z", "leg_length", "leg_angle_global", "torso_pitch")


@dataclass(frozen=True)
class StanceTerms:
    """Terms of eq. (4) in the coordinates y = [x, z, L, gamma, theta] (``STANCE_COORDINATES``).

    ``M`` (5x5, kg and kg m^2), ``h`` (5), ``J`` (2x5), ``Jdot_v`` (2: Jdot ydot), ``S`` (5x2),
    the current ``y`` and ``ydot``, the change of coordinates ``T`` = dy/dp and its drift ``Tdot_v``,
    and the reduced joint-space terms ``M_p``, ``h_p``, ``S_p``, ``J_p``, ``Jdot_p_v`` with the joint
    names ``p_joints``.
    """

    side: str
    M: np.ndarray
    h: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    S: np.ndarray
    y: np.ndarray
    ydot: np.ndarray
    T: np.ndarray
    Tdot_v: np.ndarray
    M_p: np.ndarray
    h_p: np.ndarray
    S_p: np.ndarray
    J_p: np.ndarray
    Jdot_p_v: np.ndarray
    p_joints: tuple[str, ...]


def stance_joints(side: str) -> tuple[str, ...]:
    """The five joints p of the stance reduction for ``side``."""
    check_side(side)
    return ("boom_yaw", "boom_roll", "torso_pitch", f"{side}_thigh_front", f"{side}_thigh_back")


def reduction_matrix(robot, side: str) -> np.ndarray:
    """A (nv x 5): full joint velocities produced by the five stance coordinates p."""
    cols = [robot.independent_joints.index(n) for n in stance_joints(side)]
    return robot.independent_matrix[:, cols]


def _coordinate_map(J_com, ls: float, c_half: float, s_half: float, rho_dot: float, com_acc_x: float,
                    com_acc_z: float):
    """T = dy/dp of eq. (4)'s coordinates y = [x, y, L, gamma, theta] over the five stance
    coordinates p, and the drift Tdot pdot, from the COM's sagittal Jacobian and acceleration and
    the four-bar's half splay (cos, sin) and splay rate."""
    dL = ls * s_half
    T = np.zeros((5, 5))
    T[0:2] = J_com
    T[2, 3], T[2, 4] = dL, -dL
    T[3, 2], T[3, 3], T[3, 4] = 1.0, 0.5, 0.5
    T[4, 2] = 1.0
    Tdot_v = np.array([com_acc_x, com_acc_z, -0.5 * ls * c_half * rho_dot**2, 0.0, 0.0])
    return T, Tdot_v


def stance_terms(robot, q, v, side: str) -> StanceTerms:
    """M, h, J, Jdot*v and S of eq. (4) for the ``side`` leg in stance, from the full model.

    ``q``, ``v``: full configuration and velocity (closure-consistent): any array-like of nq = nv =
    17 finite numbers (lists are converted). The held DOF (swing leg, abduction, rotors) are taken
    at their configuration in ``q`` with zero velocity; the velocities of the five stance joints are
    read from ``v``. See the module docstring for the reduction.

    Raises :class:`~atrias_pin.model.errors.ModelInputError` (a ``ValueError``) for a ``q`` or ``v``
    of another length or with NaN / inf, or a ``side`` other than "left" / "right".
    """
    check_robot(robot)
    q, v = check_q(robot, q), check_v(robot, v)
    model, data = robot.model, robot.data
    joints = stance_joints(side)
    A = reduction_matrix(robot, side)
    pdot = np.array([v[robot.v_index[n]] for n in joints])
    v_red = A @ pdot
    ls = robot.params.geometry.segment_length

    # joint-space terms of the reduced system
    m_full = pin.crba(model, data, q)
    m_full = np.triu(m_full) + np.triu(m_full, 1).T
    M_p = A.T @ m_full @ A
    nle = pin.nonLinearEffects(model, data, q, v_red) - counterweight_force(robot, q)
    h_p = -A.T @ nle
    S_p = A.T[:, [robot.v_index[f"{side}_thigh_front"], robot.v_index[f"{side}_thigh_back"]]]

    # foot Jacobian and drift (kinematics with zero joint acceleration)
    fid = robot.frame_id[f"{side}_foot"]
    pin.forwardKinematics(model, data, q, v_red, np.zeros(model.nv))
    pin.updateFramePlacement(model, data, fid)
    foot = data.oMf[fid].translation.copy()
    foot_v = pin.getFrameVelocity(model, data, fid, LWA).linear
    foot_a = pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear
    pin.computeJointJacobians(model, data, q)
    jac_foot = pin.getFrameJacobian(model, data, fid, LWA)[:3]
    J_p = sagittal_jacobian(robot, foot, jac_foot) @ A
    _, _, foot_acc = _sagittal_point(robot, foot, foot_v, foot_a)
    Jdot_p_v = foot_acc

    # change of coordinates y(p), T = dy/dp, drift Tdot pdot
    root = robot_root_joint(robot)
    com, vcom, acom = robot_com_world(robot, q, v_red, np.zeros(model.nv))
    jac_com = pin.jacobianSubtreeCenterOfMass(model, data, q, root)
    com_pos, com_vel, com_acc = _sagittal_point(robot, com, vcom, acom)
    J_com = sagittal_jacobian(robot, com, jac_com) @ A

    tf, tb = q[robot.q_index[joints[3]]], q[robot.q_index[joints[4]]]
    dtf, dtb = pdot[3], pdot[4]
    rho, rho_dot = tb - tf, dtb - dtf
    theta = q[robot.q_index["torso_pitch"]]
    c_half = np.cos(rho / 2.0)
    L = 2.0 * ls * c_half
    gamma = theta + 0.5 * (tf + tb)
    T, Tdot_v = _coordinate_map(J_com, ls, c_half, np.sin(rho / 2.0), rho_dot, com_acc[0], com_acc[1])
    y = np.array([com_pos[0], com_pos[1], L, gamma, theta])
    ydot = T @ pdot

    # paper coordinates
    T_inv = np.linalg.inv(T)
    M = T_inv.T @ M_p @ T_inv
    M = 0.5 * (M + M.T)
    h = T_inv.T @ (h_p + M_p @ (T_inv @ Tdot_v))
    S = T_inv.T @ S_p
    J = J_p @ T_inv
    Jdot_v = Jdot_p_v - J @ Tdot_v
    return StanceTerms(side, M, h, J, Jdot_v, S, y, ydot, T, Tdot_v, M_p, h_p, S_p, J_p, Jdot_p_v,
                       joints)


#: Backends of :class:`StanceKernel`: ``auto`` (compiled when the core is built), ``compiled``,
#: ``python`` (the reference).
STANCE_BACKENDS = ("auto", "compiled", "python")
#: Environment variable with the default backend of the controller's compiled kernels
#: (``StanceKernel(backend=None)`` and the state estimator's kinematics): one of STANCE_BACKENDS.
STANCE_BACKEND_ENV = "ATRIAS_CONTROL_BACKEND"


class StanceKernel:
    """:func:`stance_terms` for one ``side`` in a control loop: the compiled port (the core's
    ``StanceCore``, the reduction's constants built once, its own Pinocchio data; the same terms as
    :func:`stance_terms` to ~1e-14, 17 us a call) or :func:`stance_terms` itself (the reference,
    ~0.2 ms a call). :meth:`terms` takes a full ``q`` and ``v`` (float64 arrays of nv, not checked
    on the compiled path) and returns the :class:`StanceTerms`.

    ``backend``: ``"python"`` (:func:`stance_terms`), ``"compiled"`` or ``"auto"`` (compiled when
    the core is built, else Python); None: ``$ATRIAS_CONTROL_BACKEND`` or ``auto``.
    ``self.backend`` is the one in use.
    """

    def __init__(self, robot, side: str, backend: str | None = None):
        check_robot(robot)
        check_side(side)
        requested = control_backend(backend)
        self.side = side
        self.model = model = robot.model
        self.joints = joints = stance_joints(side)
        self.A = reduction_matrix(robot, side)
        self.p_index = np.array([robot.v_index[n] for n in joints])
        self.fid = robot.frame_id[f"{side}_foot"]
        self.root = robot_root_joint(robot)
        self.R = float(robot.travel_radius)
        self.ls = float(robot.params.geometry.segment_length)
        self.i_front, self.i_back = robot.q_index[joints[3]], robot.q_index[joints[4]]
        self.i_pitch = robot.q_index["torso_pitch"]
        # counterweight_force: jac^T (0, 0, -m g) = -m g (the z row of the frame's Jacobian)
        self.cw = robot.counterweight_mode == "force" and robot.counterweight_mass != 0.0
        self.cw_fid = robot.counterweight_frame
        self.cw_weight = -robot.counterweight_mass * robot.gravity
        self.robot = robot
        self._core = None
        if requested != "python":
            self._core = _compiled_stance_core(self, robot, side)
            if self._core is None and requested == "compiled":
                from ..compiled_core import CompiledCoreUnavailable, unavailable_reason

                raise CompiledCoreUnavailable(
                    f"backend = 'compiled': the compiled core has no StanceCore "
                    f"({unavailable_reason() or 'built before it had one: reinstall atrias-pin'})")
        self.backend = "compiled" if self._core is not None else "python"
        if self._core is not None:  # the named fields of the core's output
            self._layout, self._out_size = tuple(self._core.layout), self._core.out_size

    def terms(self, q, v) -> StanceTerms:
        """The :class:`StanceTerms` at full ``q`` and ``v`` (float64 arrays of nv, not checked)."""
        core = self._core
        if core is None:
            return stance_terms(self.robot, q, v, self.side)
        out = np.empty(self._out_size)
        core.compute(q, v, out)
        t = _new_terms()
        d = t.__dict__
        for name, offset, shape in self._layout:  # the core's named layout of out
            d[name] = out[offset:offset + math.prod(shape)].reshape(shape)
        d["side"], d["p_joints"] = self.side, self.joints
        return t


def control_backend(backend: str | None) -> str:
    """The requested backend of a controller kernel: ``backend``, or ``$ATRIAS_CONTROL_BACKEND``
    (default ``auto``), checked against :data:`STANCE_BACKENDS`."""
    import os

    requested = backend if backend is not None else os.environ.get(STANCE_BACKEND_ENV, "auto")
    if requested not in STANCE_BACKENDS:
        raise ModelInputError(f"backend = {requested!r}: unknown stance backend; allowed: "
                              f"{list(STANCE_BACKENDS)}")
    return requested


def _compiled_stance_core(kernel: StanceKernel, robot, side: str):
    """The compiled core's StanceCore for ``kernel``, or None without the core (or one built
    before it had a StanceCore)."""
    from .. import compiled_core

    module = compiled_core.load()
    if module is None or not hasattr(module, "StanceCore"):
        return None
    v_index = robot.v_index
    return module.StanceCore(
        robot.model.saveToString(), np.ascontiguousarray(kernel.A, dtype=float),
        [int(i) for i in kernel.p_index], [v_index[f"{side}_thigh_front"], v_index[f"{side}_thigh_back"]],
        int(kernel.fid), int(kernel.root), bool(kernel.cw), int(kernel.cw_fid), float(kernel.cw_weight),
        kernel.R, kernel.ls, int(kernel.i_front), int(kernel.i_back), int(kernel.i_pitch))


def _new_terms() -> StanceTerms:
    """An empty :class:`StanceTerms` to fill (the frozen dataclass's __init__ costs microseconds)."""
    return object.__new__(StanceTerms)


@dataclass(frozen=True)
class StanceSolution:
    """Solution z of eq. (4): accelerations ``ydd`` = [xdd, zdd, Ldd, gammadd, thetadd] and the
    segment torques ``tau`` = [tau_front, tau_back] (N m), with the 7-equation residual."""

    ydd: np.ndarray
    tau: np.ndarray
    residual: float

    @property
    def z(self) -> np.ndarray:
        """The paper's z = [xdd, ydd, Ldd, gammadd, thetadd, tau_f, tau_b]."""
        return np.concatenate([self.ydd, self.tau])


def stance_kkt(terms: StanceTerms):
    """The 7x7 matrix and right-hand side of eq. (4) without the force term: (K, rhs0, B).

    K z = rhs0 + B F with K = [[M, -S], [J, 0]], rhs0 = [h; -Jdot ydot], B = [J^T; 0].
    """
    K = np.zeros((7, 7))
    K[:5, :5] = terms.M
    K[:5, 5:] = -terms.S
    K[5:, :5] = terms.J
    rhs0 = np.concatenate([terms.h, -terms.Jdot_v])
    B = np.vstack([terms.J.T, np.zeros((2, 2))])
    return K, rhs0, B


_TERM_SHAPES = {"M": (5, 5), "h": (5,), "J": (2, 5), "Jdot_v": (2,), "S": (5, 2)}


def _check_terms(terms) -> None:
    """``terms`` must carry eq. (4)'s arrays with their shapes (duck-typed)."""
    missing = [n for n in _TERM_SHAPES if not hasattr(terms, n)]
    if missing:
        raise AtriasTypeError(f"terms = {type(terms).__name__}: has no {', '.join(missing)}; must be "
                              "the StanceTerms of stance_terms(robot, q, v, side) or an object with "
                              "M (5x5), h (5), J (2x5), Jdot_v (2) and S (5x2)")
    for name, shape in _TERM_SHAPES.items():
        if np.shape(getattr(terms, name)) != shape:
            raise ModelInputError(f"terms.{name}: shape {np.shape(getattr(terms, name))}; must be {shape}")


def solve_stance_inverse_dynamics(terms: StanceTerms, force) -> StanceSolution:
    """Solve eq. (4) as written for the GRF ``force`` = [F_x, F_z] (N, sagittal frame, on the foot).

    Returns the accelerations and the two segment (spring) torques that produce that GRF with the foot
    held still. Raises :class:`~atrias_pin.model.errors.ModelInputError` (a ``ValueError``) for a
    force that is not two finite numbers or a singular system (the leg straight: splay 0 makes the
    leg force's moment arm vanish), and :class:`~atrias_pin.errors.AtriasTypeError` if ``terms`` is
    lacks eq. (4)'s terms (any object with ``M`` 5x5, ``h`` 5, ``J`` 2x5, ``Jdot_v`` 2 and ``S`` 5x2
    does: a :class:`StanceTerms`, or the controller's lumped model).
    """
    _check_terms(terms)
    F = as_vector("force", force, 2, labels=("F_x", "F_z"), error=ModelInputError,
                  hint=" [F_x, F_z] in N")
    K, rhs0, B = stance_kkt(terms)
    rhs = rhs0 + B @ F
    cond = np.linalg.cond(K)
    if not np.isfinite(cond) or cond > 1e12:
        raise ModelInputError(f"terms: eq. (4) is singular here (condition number {cond:.3g}): the stance leg is "
                         "at a four-bar singularity")
    z = np.linalg.solve(K, rhs)
    res = float(np.max(np.abs(K @ z - rhs)))
    return StanceSolution(z[:5], z[5:], res)
