"""The multibody plant: ATRIAS on its boom with exact loop closures, ground contact and hard stops.

Closures: the four-bar is a parallelogram, so the full configuration is a *linear* function of the
13 independent coordinates, q = A q_ind (and v = A v_ind) with a constant A
(:attr:`atrias_pin.model.Robot.independent_matrix`). The plant integrates the minimal-coordinate
dynamics

    (A^T M(q) A) a_ind = A^T (tau - C(q, v) v - g(q) + sum_feet J_foot^T F_foot + tau_stops)

so the closures hold exactly by construction: there is no constraint drift to correct.

Integrator: linearly implicit (semi-implicit) Euler. The stiff forces (ground, hard stops, and the
actuators' springs) enter with their Jacobians K = df/dq and D = df/dv:

    (M_r - dt D_r - dt^2 K_r) dv = dt (f(q, v) + dt K_r v),   v+ = v + dv,   q+ = q + dt v+

which is unconditionally stable for the linear spring-dampers and first-order accurate; without
stiff forces it is the symplectic Euler method.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..interface import ACTUATORS, ENCODER_CHANNELS, Command
from ..model.robot import Robot
from ..model.urdf import SIDES
from ..model.wholebody import (LWA, _angle_derivatives, counterweight_force,
                               independent_coordinates, mechanical_energy)
from .ground import NONE, FootContact, evaluate_contact
from .params import SimParams
from .terrain import FlatTerrain, Terrain


class PlantError(RuntimeError):
    """The plant's state became invalid (non-finite, or a hard stop penetrated too far)."""


@dataclass
class PlantState:
    """Independent coordinates ``q`` (13, rad) and velocities ``v`` (13, rad/s), the time (s), the
    feet's contact states and any actuator state (``actuator``: a dict owned by the actuator model)."""

    time: float
    q: np.ndarray
    v: np.ndarray
    contacts: dict[str, FootContact]
    actuator: dict = field(default_factory=dict)

    def copy(self) -> "PlantState":
        return PlantState(self.time, self.q.copy(), self.v.copy(),
                          {s: FootContact(c.mode, None if c.anchor is None else c.anchor.copy())
                           for s, c in self.contacts.items()},
                          {k: np.array(v, copy=True) for k, v in self.actuator.items()})


class IdealActuators:
    """Torque sources on the joints: the sagittal command drives the segment directly (the paper's
    layer-2 comparison), the abduction command the abduction joint. No limits, no dynamics."""

    name = "ideal"

    def __init__(self, robot: Robot):
        nv = robot.model.nv
        self.map = np.zeros((nv, len(ACTUATORS)))  # command -> joint torque
        for k, act in enumerate(ACTUATORS):
            side, part = act.split("_")
            joint = f"{side}_hip_abduction" if part == "abduction" else f"{side}_thigh_{part}"
            self.map[robot.v_index[joint], k] = 1.0

    def initial_state(self, q_full: np.ndarray) -> dict:
        return {}

    def forces(self, state: dict, command: Command, q: np.ndarray, v: np.ndarray, dt: float):
        """Joint torques (nv), stiffness and damping Jacobians (nv x nv or None)."""
        return self.map @ command.torques, None, None

    def advance(self, state: dict, command: Command, q: np.ndarray, v: np.ndarray, dt: float) -> None:
        """Update the actuator's own state after a plant step (none for ideal actuators)."""

    def signals(self, state: dict, command: Command, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        return {f"tau.{a}": float(t) for a, t in zip(ACTUATORS, command.torques)}


def _hard_stop_rows(robot: Robot):
    """(names, rows C, lower, upper): coordinates c = C q_ind that have hard stops (rad)."""
    lim = robot.params.limits
    rows, lower, upper, names = [], [], [], []
    col = {n: i for i, n in enumerate(robot.independent_joints)}
    n = len(robot.independent_joints)
    for side in SIDES:
        for name, coeffs, rng in (
            (f"{side}_thigh_front", {f"{side}_thigh_front": 1.0}, lim.thigh_deg),
            (f"{side}_thigh_back", {f"{side}_thigh_back": 1.0}, lim.shin_deg),
            (f"{side}_splay", {f"{side}_thigh_back": 1.0, f"{side}_thigh_front": -1.0}, lim.splay_deg),
            (f"{side}_hip_abduction", {f"{side}_hip_abduction": 1.0}, lim.abduction_deg),
        ):
            row = np.zeros(n)
            for j, c in coeffs.items():
                row[col[j]] = c
            rows.append(row)
            lower.append(np.radians(rng[0]))
            upper.append(np.radians(rng[1]))
            names.append(name)
    return tuple(names), np.array(rows), np.array(lower), np.array(upper)


class Plant:
    """ATRIAS on its boom: multibody dynamics, ground, hard stops, actuators.

    ``robot``: from :func:`atrias_pin.model.load_robot`; ``params``: :class:`SimParams`;
    ``terrain``: a :class:`Terrain`; ``actuators``: an actuator model (default
    :class:`IdealActuators`).
    """

    def __init__(self, robot: Robot, params: SimParams, terrain: Terrain | None = None,
                 actuators=None):
        self.robot = robot
        self.params = params
        self.terrain = terrain if terrain is not None else FlatTerrain()
        self.actuators = actuators if actuators is not None else IdealActuators(robot)
        self.A = robot.independent_matrix
        self.At = np.ascontiguousarray(self.A.T)
        self.n = self.A.shape[1]
        self._zero_nv = np.zeros(robot.model.nv)
        self._max_pen = np.radians(params.hard_stops.max_penetration_deg)
        self.model = robot.model
        self.data = robot.model.createData()
        self.foot_ids = {s: robot.frame_id[f"{s}_foot"] for s in SIDES}
        self.foot_radius = robot.params.geometry.foot_radius
        self.stop_names, self.stop_rows, self.stop_lower, self.stop_upper = _hard_stop_rows(robot)
        self.channel_index = np.array([robot.independent_joints.index(c) for c in ENCODER_CHANNELS])
        self.last: dict = {}

    # ----------------------------------------------------------------------------- state
    def initial_state(self, q_full: np.ndarray, v_full: np.ndarray | None = None,
                      time: float = 0.0) -> PlantState:
        """State from a full configuration (closure-consistent, e.g. ``standing_configuration``)."""
        qi = independent_coordinates(self.robot, q_full)
        if np.max(np.abs(self.A @ qi - q_full)) > 1e-9:
            raise ValueError("q_full does not satisfy the loop closures (rebuild it with "
                             "atrias_pin.model.full_configuration)")
        vi = np.zeros(len(qi)) if v_full is None else independent_coordinates(self.robot, v_full)
        return PlantState(time, qi, vi, {s: FootContact() for s in SIDES},
                          self.actuators.initial_state(q_full))

    def full(self, state: PlantState):
        """Full (q, v) of a state."""
        return self.A @ state.q, self.A @ state.v

    def encoders(self, state: PlantState) -> np.ndarray:
        """True encoder angles (rad) in ENCODER_CHANNELS order (before noise)."""
        return state.q[self.channel_index]

    # ----------------------------------------------------------------------------- dynamics
    def _stops(self, qi: np.ndarray, vi: np.ndarray):
        hs = self.params.hard_stops
        c = self.stop_rows @ qi
        cd = self.stop_rows @ vi
        tau = np.zeros(len(c))
        kd = np.zeros(len(c))  # d tau / d c
        dd = np.zeros(len(c))  # d tau / d cdot
        pen = np.zeros(len(c))
        for sign, bound in ((1.0, self.stop_lower), (-1.0, self.stop_upper)):
            d = sign * (bound - c)  # penetration beyond the stop (rad), > 0 inside the stop
            active = d > 0
            if not np.any(active):
                continue
            ddot = -sign * cd
            t = hs.stiffness * d * (1.0 + ddot / hs.vmax)
            push = active & (t > 0)
            tau[push] += sign * t[push]
            kd[push] += -hs.stiffness * (1.0 + ddot[push] / hs.vmax)
            dd[push] += -hs.stiffness * d[push] / hs.vmax
            pen = np.maximum(pen, np.where(active, d, 0.0))
        return tau, kd, dd, pen

    def step(self, state: PlantState, command: Command, dt: float | None = None) -> PlantState:
        """Advance ``state`` in place by one plant step ``dt`` (s) under ``command`` and return it."""
        dt = self.params.step.dt if dt is None else dt
        model, data, A, At = self.model, self.data, self.A, self.At
        qi, vi = state.q, state.v
        q, v = A @ qi, A @ vi
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        tau, K, D = self.actuators.forces(state.actuator, command, q, v, dt)
        # reduced (independent-coordinate) generalised force and stiff-force Jacobians
        f = At @ (np.asarray(tau, dtype=float)
                  - pin.rnea(model, data, q, v, self._zero_nv)
                  + counterweight_force(self.robot, q, data, jacobians_computed=True))
        Kr = np.zeros((self.n, self.n)) if K is None else At @ K @ A
        Dr = np.zeros((self.n, self.n)) if D is None else At @ D @ A
        feet = {}
        radius = self.robot.travel_radius
        for side, fid in self.foot_ids.items():
            p = data.oMf[fid].translation
            Jr = pin.getFrameJacobian(model, data, fid, LWA)[:3] @ A
            pv = Jr @ vi
            x, _, _ = _angle_derivatives(p)
            h = float(self.terrain.height(radius * x))
            cf = evaluate_contact(self.params.ground, state.contacts[side], p, pv, h, self.foot_radius)
            if cf.penetration > 0:
                f += Jr.T @ cf.force
                Kr += Jr.T @ cf.dF_dp @ Jr
                Dr += Jr.T @ cf.dF_dv @ Jr
            feet[side] = (cf, h, p.copy(), pv)
        Mr = At @ pin.crba(model, data, q) @ A  # Pinocchio 4's crba returns the full symmetric M
        pen = self._apply_stops(qi, vi, f, Kr, Dr)
        lhs = Mr - dt * Dr - dt * dt * Kr
        dv = np.linalg.solve(lhs, dt * (f + dt * (Kr @ vi)))
        self.actuators.advance(state.actuator, command, q, v, dt)
        vi += dv
        qi += dt * vi
        state.time += dt
        self.last = {"feet": feet, "stop_penetration": pen, "command": command}
        if not (np.isfinite(qi).all() and np.isfinite(vi).all()):
            raise PlantError(f"non-finite state at t = {state.time:.4f} s")
        if pen is not None and pen.max() > self._max_pen:
            k = int(np.argmax(pen))
            raise PlantError(f"hard stop {self.stop_names[k]} penetrated {np.degrees(pen[k]):.2f} deg "
                             f"(> {self.params.hard_stops.max_penetration_deg} deg) at t = "
                             f"{state.time:.4f} s")
        return state

    def _apply_stops(self, qi, vi, f, Kr, Dr):
        """Add the hard-stop torques and Jacobians (in place); return the penetrations (or None)."""
        c = self.stop_rows @ qi
        if not ((c < self.stop_lower).any() or (c > self.stop_upper).any()):
            return None
        tau, kd, dd, pen = self._stops(qi, vi)
        C = self.stop_rows
        f += C.T @ tau
        Kr += C.T @ (kd[:, None] * C)
        Dr += C.T @ (dd[:, None] * C)
        return pen

    # ----------------------------------------------------------------------------- outputs
    def energy(self, state: PlantState) -> float:
        """Mechanical energy (J): kinetic + gravity (counterweight included) + the actuators' springs."""
        q, v = self.full(state)
        spring = getattr(self.actuators, "spring_energy", None)
        return mechanical_energy(self.robot, q, v) + (spring(q) if spring is not None else 0.0)

    def contact_modes(self, state: PlantState) -> dict[str, str]:
        return {s: c.mode for s, c in state.contacts.items()}

    def in_contact(self, state: PlantState, side: str) -> bool:
        return state.contacts[side].mode != NONE
