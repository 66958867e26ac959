"""Stance control: the virtual spring-mass leg with energy and trunk regulation, mapped to segment
torques by the inverse dynamics of eq. (4) and the torque distribution (paper II, III-B; sheet 7d).

Per tick for the stance leg (all in the sagittal frame, x forward, y up; the foot is the contact
point of the model's foot sphere, the COM the robot's):

1. Virtual spring (eq. 1): GRF_s = k (l0 - l_v) (COM - foot)/l_v, l_v = |COM - foot|. A spring leg
   cannot pull on the ground: the force is clamped at zero for l_v > l0 (the SMM takes off there).
2. Energy (eq. 2): k = k0 + c dE l_v_dot with dE = E_sys - E (E the take-off energy of the previous
   flight; dE = 0 before the first take-off), saturated to [0.7 k0, 1.3 k0]. With this sign the leg
   is softer while it compresses (l_v_dot < 0) and stiffer while it extends when E < E_sys, so it
   returns more energy than it stored: it *adds* energy (paper eq. 2, CTRL-0515). The CTRL-0315 code
   as wired uses k0 - c dE Ldot (it removes energy when E < E_sys): ``energy_sign = "code-0315"``.
3. Trunk (eq. 3): thetadd* = kp (theta* - theta) - kd thetadot, and the GRF is rotated about the foot
   counter-clockwise (x forward, y up) by theta_rot with
   sin theta_rot = I_t thetadd* / (l_v (|GRF_s| + 1 N)), clipped to +-sin 20 deg. Why this sign: a
   counter-clockwise turn of a GRF pointing from the foot to the COM moves its line of action
   behind the COM, and its moment l_v |F| theta_rot about the COM pitches the trunk forward
   (theta grows; theta > 0 leans forward).
4. Friction cone: the GRF's angle from the ground is kept in [beta, pi - beta],
   beta = atan2(1, 0.95 mu) (|F_x| <= 0.95 mu F_y), magnitude kept.
5. Inverse dynamics (eq. 4) for the GRF, from the full model (:func:`atrias_pin.model.stance_terms`
   at the configuration and velocity built from the encoders) or from the authors' lumped model
   (:func:`lumped_stance_terms`), then the torque distribution under the limit
   (:mod:`atrias_pin.control.distribution`: the nine-case closed form or one QP).
6. The segment accelerations of that solution (:func:`segment_accelerations`): eq. (4)'s ydd with
   the distributed torques, in the two segment joints (relative to the trunk, as the encoders
   measure them). They are the load accelerations of Fig. 5's feed-forward K_ff I_m thetadd_l: the
   SEA's rotor has to follow its segment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.stance import StanceKernel, stance_kkt, stance_terms
from .distribution import StanceQP, _distribute, distribute_segment_torques, solve
from .params import ControlParams, LumpedModelParams, StanceParams, load_control_params


# --------------------------------------------------------------------------------- eqs. (1)-(3)
def virtual_spring_grf(com, foot, stiffness: float, rest_length: float):
    """Eq. (1): the virtual leg spring's GRF (N, sagittal x and y) between ``foot`` and ``com`` (m),
    k (l0 - l_v) (COM - foot)/l_v, clamped at zero for l_v > l0. Returns (grf, l_v)."""
    rx, ry = float(com[0]) - float(foot[0]), float(com[1]) - float(foot[1])
    lv = math.hypot(rx, ry)
    magnitude = max(stiffness * (rest_length - lv), 0.0)
    return np.array([magnitude * rx / lv, magnitude * ry / lv]), lv


def virtual_leg_rate(com, foot, com_velocity, foot_velocity) -> float:
    """l_v_dot (m/s): the rate of |COM - foot|."""
    rx, ry = float(com[0]) - float(foot[0]), float(com[1]) - float(foot[1])
    vx = float(com_velocity[0]) - float(foot_velocity[0])
    vy = float(com_velocity[1]) - float(foot_velocity[1])
    return (rx * vx + ry * vy) / math.hypot(rx, ry)


def modulated_stiffness(energy_error: float, leg_rate: float, params: StanceParams) -> float:
    """Eq. (2): k = k0 + sign c dE l_v_dot (N/m), saturated to ``stiffness_bounds`` x k0;
    ``energy_error`` dE = E_sys - E (J; NaN counts as 0), ``leg_rate`` l_v_dot (m/s); sign +1 for
    ``energy_sign = "adds"``, -1 for ``"code-0315"``."""
    k0 = params.stiffness
    de = 0.0 if not math.isfinite(energy_error) else float(energy_error)
    sign = 1.0 if params.energy_sign == "adds" else -1.0
    k = k0 + sign * params.energy_gain * de * float(leg_rate)
    lo, hi = params.stiffness_bounds
    return min(max(k, lo * k0), hi * k0)


def trunk_acceleration(pitch: float, pitch_rate: float, params: StanceParams) -> float:
    """Desired trunk pitch acceleration thetadd* = kp (theta* - theta) - kd thetadot (rad/s^2)."""
    return params.trunk_kp * (params.trunk_target - pitch) - params.trunk_kd * pitch_rate


def rotation_sine(pitch_acceleration: float, leg_length: float, grf_norm: float,
                  params: StanceParams) -> float:
    """Eq. (3)'s angle: sin theta_rot = I_t thetadd* / (l_v (|GRF| + 1 N)), clipped to
    +-sin(max_rotation_deg)."""
    s = params.trunk_inertia * pitch_acceleration / (leg_length * (grf_norm + 1.0))
    lim = math.sin(math.radians(params.max_rotation_deg))
    return min(max(s, -lim), lim)


def rotate(grf, sine: float) -> np.ndarray:
    """Rotate a sagittal vector counter-clockwise (x forward, y up) by the angle whose sine is given
    (|angle| < 90 deg): eq. (3)'s R_theta_rot."""
    c = math.sqrt(max(0.0, 1.0 - sine * sine))
    x, y = float(grf[0]), float(grf[1])
    return np.array([c * x - sine * y, sine * x + c * y])


def friction_cone(grf, beta: float) -> np.ndarray:
    """Keep the GRF's angle from the ground ahead in [beta, pi - beta] (rad), magnitude kept."""
    x, y = float(grf[0]), float(grf[1])
    norm = math.hypot(x, y)
    if norm == 0.0:
        return np.zeros(2)
    ang = math.atan2(y, x)
    if ang < -0.5 * math.pi:
        ang += 2.0 * math.pi  # pointing down and back: measure it beyond pi
    clipped = min(max(ang, beta), math.pi - beta)
    if clipped == ang:
        return np.array([x, y])
    return np.array([norm * math.cos(clipped), norm * math.sin(clipped)])


# --------------------------------------------------------------------------------- eq. (4), lumped
@dataclass(frozen=True)
class LumpedStanceTerms:
    """The authors' planar eq. (4) (sheet 7a): y = [x, y, L, gamma, theta], M = diag(m, m, m_leg,
    I_l, I_t), h = [0, -m g, 0, 0, 0], S with rows L: [1/w, -1/w], gamma: [1, 1], theta:
    -(N-1)/N [1, 1] (N = -gear ratio), foot Jacobian J = [[1, 0, sin g, L cos g, -d cos th],
    [0, 1, cos g, -L sin g, d sin th]] and its drift Jdot ydot. Same attribute names as
    :class:`atrias_pin.model.StanceTerms`, so eq. (4)'s solvers take either."""

    M: np.ndarray
    h: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    S: np.ndarray
    y: np.ndarray
    ydot: np.ndarray


def lumped_stance_terms(params: LumpedModelParams, com, com_velocity, leg_length: float,
                        leg_length_rate: float, leg_angle_global: float, leg_angle_global_rate: float,
                        pitch: float, pitch_rate: float, splay: float,
                        segment_length: float = 0.5) -> LumpedStanceTerms:
    """Eq. (4)'s terms of the lumped model at the estimated state (m, rad and rates)."""
    p = params
    L, Ld, g, gd, th, thd = leg_length, leg_length_rate, leg_angle_global, leg_angle_global_rate, pitch, pitch_rate
    d = p.com_hip_distance
    w = 2.0 * segment_length * math.sin(0.5 * splay)
    M = np.diag([p.mass, p.mass, p.leg_mass, p.leg_inertia, p.pitch_inertia])
    h = np.array([0.0, -p.mass * p.gravity, 0.0, 0.0, 0.0])
    N = -p.gear_ratio
    react = -(N - 1.0) / N
    S = np.array([[0.0, 0.0], [0.0, 0.0], [1.0 / w, -1.0 / w], [1.0, 1.0], [react, react]])
    sg, cg, st, ct = math.sin(g), math.cos(g), math.sin(th), math.cos(th)
    J = np.array([[1.0, 0.0, sg, L * cg, -d * ct], [0.0, 1.0, cg, -L * sg, d * st]])
    Jdot_v = np.array([2.0 * Ld * gd * cg - L * gd * gd * sg + d * thd * thd * st,
                       -2.0 * Ld * gd * sg - L * gd * gd * cg + d * thd * thd * ct])
    y = np.array([com[0], com[1], L, g, th])
    ydot = np.array([com_velocity[0], com_velocity[1], Ld, gd, thd])
    return LumpedStanceTerms(M, h, J, Jdot_v, S, y, ydot)


def segment_accelerations(terms, ydd, segment_length: float = 0.5) -> np.ndarray:
    """The stance leg's segment accelerations (front, back; rad/s^2, the segment joints relative to
    the trunk) for eq. (4)'s accelerations ``ydd`` (5) in the coordinates of ``terms``.

    Full model (:class:`atrias_pin.model.StanceTerms`): y = T p + (drift), so
    pdd = T^-1 (ydd - Tdot pdot) and the segments are p[3], p[4] (``stance_joints``). Lumped model
    (:class:`LumpedStanceTerms`, y = [x, y, L, gamma, theta]): the hip angle phi = gamma - theta and
    the splay rho = 2 acos(L / 2 l_s) give theta_f,b = phi -+ rho / 2, with
    Ldd = -l_s sin(rho/2) rhodd - (l_s / 2) cos(rho/2) rhodot^2."""
    ydd = np.asarray(ydd, dtype=float)
    T = getattr(terms, "T", None)
    if T is not None:
        pdd = solve(T, ydd - terms.Tdot_v)
        return np.array([pdd[3], pdd[4]])
    L, Ld = float(terms.y[2]), float(terms.ydot[2])
    ls = float(segment_length)
    half = math.acos(min(max(L / (2.0 * ls), -1.0), 1.0))
    s_, c_ = math.sin(half), math.cos(half)
    rho_d = -Ld / (ls * s_)
    rho_dd = -(float(ydd[2]) + 0.5 * ls * c_ * rho_d * rho_d) / (ls * s_)
    phi_dd = float(ydd[3]) - float(ydd[4])
    return np.array([phi_dd - 0.5 * rho_dd, phi_dd + 0.5 * rho_dd])


# --------------------------------------------------------------------------------- the controller
@dataclass
class StanceOutput:
    """One tick of stance control for a leg (N, N/m, m, rad, N m): the spring's GRF ``grf_spring``,
    the stiffness ``stiffness``, the rotated and friction-limited target ``grf_target`` (GRF*),
    ``pitch_acceleration`` (thetadd*), ``rotation`` (theta_rot), ``virtual_length`` l_v and its rate,
    the unconstrained torques ``tau_unconstrained`` and the distributed ``tau`` (front, back),
    the GRF those torques give ``grf_achieved``, ``saturated``, and ``segment_accelerations``
    (front, back; rad/s^2): eq. (4)'s segment accelerations with the distributed torques and that
    GRF (:func:`segment_accelerations`)."""

    grf_spring: np.ndarray
    stiffness: float
    grf_target: np.ndarray
    pitch_acceleration: float
    rotation: float
    virtual_length: float
    virtual_length_rate: float
    tau_unconstrained: np.ndarray
    tau: np.ndarray
    grf_achieved: np.ndarray
    saturated: bool
    segment_accelerations: np.ndarray


class StanceController:
    """Stance control of one leg at a time (see the module docstring).

    ``robot``: the model (for eq. (4) from the full model); ``params``: :class:`ControlParams`;
    ``torque_limit`` (N m): the run's sagittal limit (default ``control.distribution.torque_limit``).
    One :class:`~atrias_pin.control.distribution.StanceQP` is kept for the ``"qp"`` solver.
    """

    def __init__(self, robot, params: ControlParams | None = None, torque_limit: float | None = None):
        self.robot = robot
        self.params = params if params is not None else load_control_params()
        self.torque_limit = float(torque_limit if torque_limit is not None
                                  else self.params.distribution.torque_limit)
        dist = self.params.distribution
        self.qp = StanceQP(dist.hip_weight, dist.leg_force_weight) if dist.solver == "qp" else None
        self.segment_length = float(robot.params.geometry.segment_length)
        # eq. (4) from the full model: stance_terms with its constants precomputed, one per side
        self._kernels = ({s: StanceKernel(robot, s) for s in ("left", "right")}
                         if self.params.stance.dynamics == "full" else None)

    def target_grf(self, com, foot, com_velocity, foot_velocity, pitch: float, pitch_rate: float,
                   energy_error: float, rest_length: float | None = None):
        """Steps 1-4: (GRF*, spring GRF, k, thetadd*, theta_rot, l_v, l_v_dot); ``rest_length`` as
        for :meth:`step`."""
        sp = self.params.stance
        lv_rate = virtual_leg_rate(com, foot, com_velocity, foot_velocity)
        k = modulated_stiffness(energy_error, lv_rate, sp)
        grf_s, lv = virtual_spring_grf(com, foot, k, sp.rest_length if rest_length is None else rest_length)
        thdd = trunk_acceleration(pitch, pitch_rate, sp)
        sine = rotation_sine(thdd, lv, float(np.hypot(*grf_s)), sp)
        grf = friction_cone(rotate(grf_s, sine), sp.friction_angle)
        return grf, grf_s, k, thdd, math.asin(sine), lv, lv_rate

    def terms(self, estimate, side: str):
        """Eq. (4)'s terms for ``side`` at the estimated state (full or lumped model)."""
        if self.params.stance.dynamics == "full":
            if self._kernels is not None and side in self._kernels:
                return self._kernels[side].terms(np.asarray(estimate.q, dtype=float),
                                                 np.asarray(estimate.v, dtype=float))
            return stance_terms(self.robot, estimate.q, estimate.v, side)
        leg = estimate.legs[side]
        return lumped_stance_terms(self.params.lumped, estimate.com, estimate.com_velocity, leg.leg_length,
                                   leg.leg_length_rate, leg.leg_angle_global,
                                   leg.leg_angle_rate + estimate.torso_pitch_rate, estimate.torso_pitch,
                                   estimate.torso_pitch_rate, leg.splay, self.segment_length)

    def torques(self, terms, grf):
        """Step 5: (unconstrained tau, distributed tau, achieved GRF, saturated, ydd) for GRF* ``grf``;
        ydd: eq. (4)'s accelerations (5) with the distributed torques and the achieved GRF."""
        if self.qp is not None:
            r = self.qp.solve(terms, grf, self.torque_limit)
            saturated = bool(np.abs(r.tau).max() >= self.torque_limit * (1 - 1e-9))
            return r.tau_target, r.tau, r.force, saturated, r.ydd
        # K z = rhs0 + B F (stance_kkt: K = [[M, -S], [J, 0]], rhs0 = [h; -Jdot ydot], B = [J^T; 0])
        K, rhs0, B = stance_kkt(terms)
        F = np.asarray(grf, dtype=float)
        J = terms.J
        rhs = rhs0 + B @ F
        # eq. (4) solved directly (solve_stance_inverse_dynamics also checks the condition number
        # with an SVD, ~50 us a tick; the leg-length limit keeps the stance leg off the straight-leg
        # singularity)
        z = solve(K, rhs)
        tau_star, ydd = z[5:], z[:5]
        dist = self.params.distribution
        tf, tb = tau_star.tolist()
        x1, x2, _, case = _distribute(0.5 * (tf + tb), 0.5 * (tf - tb), self.torque_limit,
                                      dist.hip_weight, dist.leg_force_weight)
        tau = np.array([x1 + x2, x1 - x2])
        achieved = F
        saturated = case != "interior"
        if saturated:  # the GRF the distributed torques produce (eq. (4) solved for F)
            # K z = rhs0 + B F with tau known: unknowns (ydd, F); 7 equations, 7 unknowns
            A = np.zeros((7, 7))
            A[:, :5] = K[:, :5]
            A[:5, 5:] = -J.T
            sol = solve(A, rhs0 - K[:, 5:] @ tau)
            achieved, ydd = sol[5:], sol[:5]
        return tau_star, tau, achieved, saturated, ydd

    def step(self, estimate, side: str, energy_error: float,
             rest_length: float | None = None) -> StanceOutput:
        """Stance control of the ``side`` leg from an :class:`~atrias_pin.control.estimation.Estimate`
        and the energy error dE = E_sys - E (J); ``rest_length``: eq. (1)'s l0 for this tick (m;
        None: ``control.stance.rest_length``)."""
        leg = estimate.legs[side]
        grf, grf_s, k, thdd, rot, lv, lvd = self.target_grf(
            estimate.com, leg.foot_contact, estimate.com_velocity, leg.foot_velocity, estimate.torso_pitch,
            estimate.torso_pitch_rate, energy_error, rest_length)
        if self.params.stance.boom_compensation:
            # the foot's lever on the boom: a GRF at the foot moves the COM lever times as much as
            # it would at the COM, so ask for GRF* / lever to give the COM the SMM's force
            grf = grf / leg.lever
        t = self.terms(estimate, side)
        tau_star, tau, achieved, sat, ydd = self.torques(t, grf)
        acc = segment_accelerations(t, ydd, self.segment_length)
        return StanceOutput(grf_s, k, grf, thdd, rot, lv, lvd, np.asarray(tau_star),
                            np.asarray(tau), np.asarray(achieved), sat, acc)


__all__ = ["virtual_spring_grf", "virtual_leg_rate", "modulated_stiffness", "trunk_acceleration",
           "rotation_sine", "rotate", "friction_cone", "LumpedStanceTerms", "lumped_stance_terms",
           "segment_accelerations",
           "StanceOutput", "StanceController"]
