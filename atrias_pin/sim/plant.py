"""The multibody plant: ATRIAS on its boom with exact loop closures, ground contact and hard stops.

Closures: the four-bar is a parallelogram, so the full configuration is a *linear* function of the
13 independent coordinates, q = A q_ind (and v = A v_ind) with a constant A
(:attr:`atrias_pin.model.Robot.independent_matrix`). The plant integrates the minimal-coordinate
dynamics

    (A^T M(q) A) a_ind = A^T (tau - C(q, v) v - g(q) + sum_feet J_c^T F_c + tau_stops)

so the closures hold exactly by construction: there is no constraint drift to correct.

Geared rotors (``SimParams.step.rotor_model = "geared"``, the default): a sagittal rotor turns N = 50
times its output angle relative to the hip shaft that carries it, so its kinetic energy
J (omega_carrier + N thetadot)^2 / 2 couples the rotor to the carrier by J N (0.075 kg m^2), not J.
The plant's own Pinocchio model turns the rotor body by N theta (the rows of A for the rotor joints
are scaled by N, the rotor joints carry no armature); everything outside the plant (actuators,
encoders, logs) keeps the output-side angle theta. ``"armature"`` is the approximation of
:func:`atrias_pin.model.load_robot` (rotor body turning at theta plus the armature J (N^2 - 1)).

Contact at the contact point: the ground acts at the lowest point of each foot sphere, with the
penetration, its rate and the tangential (slip) velocity of that material point (rotation included),
so a foot rolling on the ground does not read as slip: the stiction anchor follows the rolling.

Integrators (``SimParams.step.integrator``; docs/architecture.md gives the evidence):

* ``"midpoint"`` (default), second order: a half drift q_m = q + dt/2 v, the forces f evaluated
  once at q_m, then the trapezoidal velocity update with the stiff forces' Jacobians K = df/dq,
  D = df/dv (ground, hard stops, leaf springs, friction, back-EMF; analytic)

      (M_r - dt/2 D_r - dt^2/4 K_r) dv = dt f(q_m, v, v_pred),   v+ = v + dv,   q+ = q_m + dt/2 v+.

  The multibody forces -(C v + g) come from one RNEA pass and M from CRBA, without their
  Jacobians: gravity and the Coriolis forces' position dependence at q_m instead of the step's mean
  position change the force by O(dt^2) (second order kept), and the Coriolis forces are evaluated
  at the predicted mid-step velocity v_pred = v + dt/2 a_prev, with a_prev = the last step's mean
  acceleration dv / dt (:attr:`PlantState.a_prev`), off the true (v + v+) / 2 by O(dt^2). So the
  step depends on the previous one through ``a_prev``: a new state (:meth:`initial_state`) has
  ``a_prev = 0``, whose first step takes the Coriolis forces at v (a first-order step, once: the
  global error stays second order), and a saved and restored state continues identically only
  with its ``a_prev`` (``Simulator.state`` carries it). On a linear spring-damper the update is
  exactly the trapezoidal rule: A-stable, and an undamped linear spring keeps its energy to
  round-off.
* ``"euler"``: linearly implicit Euler, the first-order scheme of the first simulator version,
  (M_r - dt D_r - dt^2 K_r) dv = dt (f(q, v) + dt K_r v), q+ = q + dt v+, with the stiff forces'
  Jacobians only. Unconditionally stable, but it damps a linear spring at a ratio of about
  omega dt / 2. (It keeps ``a_prev`` up to date without using it.)

The ground, in either scheme, is not part of that linear update: :meth:`Plant._solve_contacts`
solves the step's contact forces implicitly (the law at the step's average position -- its end for
``euler`` -- and end velocity, by Newton's method, the stick/slip transitions and the touchdown
instant decided within the step), and :func:`contact_substeps` splits a step during a contact
transient. Contact is first order; docs/architecture.md gives the measured convergence.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..interface import ACTUATORS, ENCODER_CHANNELS, Command
from ..model.robot import Robot
from ..model.urdf import SIDES
from ..model.robot import SEA_ACTUATORS
from ..model.wholebody import LWA, _angle_derivatives, independent_coordinates, travel_angle
from .ground import NONE, SLIP, STICK, ContactForce, FootContact, contact_force, step_depth
from .params import SimParams
from .plant_errors import PlantError, PlantInputError
from .terrain import FlatTerrain, Terrain


#: The rotor joints of the four series-elastic actuators.
SEA_JOINTS: tuple[str, ...] = tuple(j for j, _ in SEA_ACTUATORS.values())

# the contact solve's constants live with the ground law (sim.ground), which the compiled backend
# reads too: Newton iterations and tolerance, and the contact transients' substeps
from .ground import _NEWTON_ITERATIONS, _NEWTON_TOL, REFINE_LENGTH, REFINE_MAX  # noqa: E402


@dataclass
class PlantState:
    """Independent coordinates ``q`` (13, rad) and velocities ``v`` (13, rad/s), the time (s), the
    feet's contact states, any actuator state (``actuator``: a dict owned by the actuator model)
    and ``a_prev`` (13, rad/s^2): the last step's mean acceleration dv / dt, from which the
    ``midpoint`` scheme predicts the mid-step velocity of the Coriolis forces (zero in a new state,
    e.g. from :meth:`Plant.initial_state`; None is read as zero)."""

    time: float
    q: np.ndarray
    v: np.ndarray
    contacts: dict[str, FootContact]
    actuator: dict = field(default_factory=dict)
    a_prev: np.ndarray | None = None

    def __post_init__(self):
        if self.a_prev is None:
            self.a_prev = np.zeros(np.shape(self.v))

    def copy(self) -> "PlantState":
        return PlantState(self.time, self.q.copy(), self.v.copy(),
                          {s: FootContact(c.mode, None if c.anchor is None else c.anchor.copy())
                           for s, c in self.contacts.items()},
                          {k: np.array(v, copy=True) for k, v in self.actuator.items()},
                          np.array(self.a_prev, dtype=float, copy=True))


class IdealActuators:
    """Torque sources on the joints: the sagittal command drives the segment directly (the paper's
    layer-2 comparison), the abduction command the abduction joint. No limits, no dynamics."""

    name = "ideal"
    compiled_kind = "ideal"  # the compiled backend runs this exact class in C++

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


def contact_substeps(feet, dt: float, midpoint: bool) -> int:
    """How many substeps a step of ``dt`` takes: 1, or during a contact transient enough that a
    foot on (or reaching) the ground moves at most :data:`REFINE_LENGTH` per substep (at most
    :data:`REFINE_MAX`). ``feet``: (terrain height, contact point, its velocity, ...) per foot at
    the step's evaluation point.

    An impact or a skid is over in a few milliseconds (a 3 cm drop: the feet touch down at 0.3 m/s
    sideways, stick for 1.9 ms, slip for 2.3 ms); a step of 1 ms cannot place a stick -> slip
    switch inside it, so such steps are resolved at the contact's own scale. A standing or rolling
    foot (mm/s) never triggers it.
    """
    worst = 0.0
    for h, point, vc, *_ in feet:
        back = 0.5 * dt if midpoint else 0.0
        if h - (point[2] - back * vc[2]) > 0.0 or h - (point[2] + (dt - back) * vc[2]) > 0.0:
            worst = max(worst, float(np.sqrt(vc @ vc)))
    return int(min(REFINE_MAX, max(1, np.ceil(dt * worst / REFINE_LENGTH))))


def evaluation_point(integrator: str, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """Configuration at which a step of ``integrator`` evaluates the forces: q + dt/2 v for
    ``midpoint``, q for ``euler``."""
    return q + (0.5 * dt) * v if integrator == "midpoint" else q


def step_weights(integrator: str, dt: float) -> tuple[float, float]:
    """(w_D, w_K): the weights of D = df/dv and K = df/dq in the step matrix M - w_D D - w_K K:
    (dt/2, dt^2/4) for ``midpoint`` (the trapezoidal rule), (dt, dt^2) for ``euler``."""
    return (0.5 * dt, 0.25 * dt * dt) if integrator == "midpoint" else (dt, dt * dt)


def velocity_increment(integrator: str, M: np.ndarray, f: np.ndarray, K: np.ndarray | None,
                       D: np.ndarray | None, v: np.ndarray, dt: float) -> np.ndarray:
    """Velocity change of one step from the forces ``f`` and their Jacobians K = df/dq, D = df/dv,
    all evaluated at :func:`evaluation_point` with the step's start velocity ``v``.

    ``midpoint``: (M - dt/2 D - dt^2/4 K) dv = dt f (the trapezoidal rule on the linearised
    forces); ``euler``: (M - dt D - dt^2 K) dv = dt (f + dt K v). Units: M in kg (m^2), f in N (m).
    """
    wd, wk = step_weights(integrator, dt)
    lhs = M.copy()
    rhs = dt * f
    if D is not None:
        lhs -= wd * D
    if K is not None:
        lhs -= wk * K
        if integrator != "midpoint":
            rhs = rhs + (dt * dt) * (K @ v)
    return np.linalg.solve(lhs, rhs)


def position_update(integrator: str, q_eval: np.ndarray, v_new: np.ndarray, dt: float) -> np.ndarray:
    """End-of-step configuration: q_m + dt/2 v+ (``midpoint``) or q + dt v+ (``euler``), from the
    evaluation point ``q_eval`` and the new velocity."""
    return q_eval + ((0.5 if integrator == "midpoint" else 1.0) * dt) * v_new


class Plant:
    """ATRIAS on its boom: multibody dynamics, ground, hard stops, actuators.

    ``robot``: from :func:`atrias_pin.model.load_robot`; ``params``: :class:`SimParams` (its
    ``step.integrator`` and ``step.rotor_model`` choose the scheme and the rotor model);
    ``terrain``: a :class:`Terrain`; ``actuators``: an actuator model (default
    :class:`IdealActuators`).

    ``backend``: who runs :meth:`step` and :meth:`step_n`: ``"python"`` (:meth:`step_python`, the
    reference, this file), ``"compiled"`` (the C++ port of it, :mod:`atrias_pin.sim.compiled`) or
    ``"auto"`` (compiled when it is built and supports the terrain, else python); None reads
    ``$ATRIAS_PLANT_BACKEND`` (default ``auto``). ``plant.backend`` is the one in use and
    ``plant.backend_reason`` why ``auto`` chose python (None otherwise).
    """

    #: the integrator's evaluation point (for the compiled backend's Python actuator models)
    evaluation_point = staticmethod(evaluation_point)

    def __init__(self, robot: Robot, params: SimParams, terrain: Terrain | None = None,
                 actuators=None, backend: str | None = None):
        self.robot = robot
        self.params = params
        self.terrain = terrain if terrain is not None else FlatTerrain()
        self.actuators = actuators if actuators is not None else IdealActuators(robot)
        self.integrator = params.step.integrator
        self.rotor_model = params.step.rotor_model
        # A: the standard full map (output-side rotor angles) used by actuators, encoders and logs;
        # Ap: the map into the plant's own Pinocchio model (rotor spin angles when geared)
        self.A = robot.independent_matrix
        self.model = pin.Model(robot.model)
        self.Ap = self.A.copy()
        # S^-1 with A = S^-1 A_p, per full coordinate: 1/N on geared rotor joints, 1 elsewhere
        self._unscale = np.ones(robot.model.nv)
        if self.rotor_model == "geared":
            for joint in SEA_JOINTS:
                reduction = robot.transmissions[joint].reduction
                self.Ap[robot.q_index[joint]] *= reduction
                self._unscale[robot.v_index[joint]] = 1.0 / reduction
                self.model.armature[robot.v_index[joint]] = 0.0  # the rotor's own J spins N x faster
        self.Apt = np.ascontiguousarray(self.Ap.T)
        self._unscale2 = np.outer(self._unscale, self._unscale)
        self.data = self.model.createData()
        self._edata = self.model.createData()
        self.n = self.A.shape[1]
        self._zero_nv = np.zeros(robot.model.nv)
        self._max_pen = np.radians(params.hard_stops.max_penetration_deg)
        self.foot_ids = {s: robot.frame_id[f"{s}_foot"] for s in SIDES}
        # the boom yaw's index in q: the terrain's travel is unwrapped about it
        self._yaw_q = self.model.joints[self.model.getJointId("boom_yaw")].idx_q
        self.foot_radius = robot.params.geometry.foot_radius
        self.stop_names, self.stop_rows, self.stop_lower, self.stop_upper = _hard_stop_rows(robot)
        self.channel_index = np.array([robot.independent_joints.index(c) for c in ENCODER_CHANNELS])
        cw = robot.counterweight_mode == "force" and robot.counterweight_mass != 0.0
        self._cw_frame = robot.counterweight_frame if cw else None
        self._cw_force = np.array([0.0, 0.0, -robot.counterweight_mass * robot.gravity])
        self._core = None
        self.last = {}
        from . import compiled

        self.backend, self.backend_reason = compiled.select_backend(self, backend)
        self._core = compiled.CompiledCore(self) if self.backend == "compiled" else None

    # ----------------------------------------------------------------------------- state
    @property
    def last(self) -> dict:
        """What the last step did: ``feet`` (side -> (the contact force applied, terrain height,
        contact point, its velocity)), ``stop_penetration`` (rad per stop, or None when no stop
        was touched) and ``command``; {} before the first step. After a compiled step it is read
        from the core when asked for (a new dict only after new steps)."""
        core = self._core
        if core is not None:
            generation = core.core.generation
            if generation != self._last_generation:
                self._last = core.last_step()
                self._last_generation = generation
        return self._last

    @last.setter
    def last(self, value: dict) -> None:
        self._last = value
        core = self._core
        self._last_generation = core.core.generation if core is not None else 0

    def initial_state(self, q_full: np.ndarray, v_full: np.ndarray | None = None,
                      time: float = 0.0) -> PlantState:
        """State from a full configuration (closure-consistent, e.g. ``standing_configuration``)."""
        qi = independent_coordinates(self.robot, q_full)
        if np.max(np.abs(self.A @ qi - q_full)) > 1e-9:
            raise PlantInputError(
                f"q_full: does not satisfy the loop closures (largest residual "
                f"{np.max(np.abs(self.A @ qi - q_full)):.3g} rad); build it with "
                "atrias_pin.model.full_configuration")
        vi = np.zeros(len(qi)) if v_full is None else independent_coordinates(self.robot, v_full)
        return PlantState(time, qi, vi, {s: FootContact() for s in SIDES},
                          self.actuators.initial_state(q_full))

    def full(self, state: PlantState):
        """Full (q, v) of a state, rotor joints at their output-side angles (the robot model's)."""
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

    def _rolling(self, Jw: np.ndarray, vp: np.ndarray) -> np.ndarray:
        """Horizontal rate (m/s) at which a rolling foot's contact point moves over the ground
        relative to the material point touching it: (p - r z) rate minus the material rate,
        r (omega_y, -omega_x); ``Jw`` the foot's angular Jacobian, ``vp`` the plant model's v."""
        w = Jw @ vp
        return self.foot_radius * np.array([w[1], -w[0]])

    def step(self, state: PlantState, command: Command, dt: float | None = None) -> PlantState:
        """Advance ``state`` in place by one plant step ``dt`` (s; default ``params.step.dt``)
        under ``command`` and return it (:meth:`step_python` or its compiled port)."""
        if self._core is not None:
            return self._core.step(self, state, command, 1, dt)
        return self.step_python(state, command, dt)

    def step_n(self, state: PlantState, command: Command, n: int,
               dt: float | None = None) -> PlantState:
        """Advance ``state`` in place by ``n`` plant steps under the held ``command`` (a control
        period's substeps) and return it. Compiled: one call, no Python between the steps and the
        GIL released. ``plant.last`` describes the last step. On a :class:`PlantError` the state
        is the one after the failing step, as with ``n`` calls of :meth:`step`."""
        if self._core is not None:
            return self._core.step(self, state, command, n, dt)
        for _ in range(n):
            self.step_python(state, command, dt)
        return state

    def step_python(self, state: PlantState, command: Command, dt: float | None = None,
                    refine: bool = True) -> PlantState:
        """The reference plant step: advance ``state`` in place by one plant step ``dt`` (s) under
        ``command`` and return it.

        Every force and Jacobian is summed in the plant model's full coordinates (17) and projected
        once onto the 13 independent ones: A_p^T (M - w_D D - w_K K) A_p.
        """
        dt = self.params.step.dt if dt is None else dt
        scheme = self.integrator
        midpoint = scheme == "midpoint"
        model, data, Ap, Apt = self.model, self.data, self.Ap, self.Apt
        qi, vi = state.q, state.v
        # evaluation point: the half drift (midpoint) or the start of the step (euler)
        share = 0.5 if midpoint else 0.0
        qe = evaluation_point(scheme, qi, vi, dt)
        qp, vp = Ap @ qe, Ap @ vi
        wd, wk = step_weights(scheme, dt)
        # the multibody forces -(C v + g) by RNEA and M by CRBA, at the evaluation point, without
        # their Jacobians (see the module docstring): midpoint evaluates the Coriolis forces at the
        # predicted mid-step velocity v + dt/2 a_prev, euler at v
        if state.a_prev is None:
            state.a_prev = np.zeros(len(vi))
        vp_f = Ap @ (vi + (0.5 * dt) * state.a_prev) if midpoint else vp
        pin.computeJointJacobians(model, data, qp)
        pin.updateFramePlacements(model, data)
        f = -pin.rnea(model, data, qp, vp_f, self._zero_nv)
        lhs = pin.crba(model, data, qp).copy()  # Pinocchio 4's crba: the full symmetric M
        Kf = None if midpoint else np.zeros_like(lhs)  # euler's right-hand side needs K v
        if self._cw_frame is not None:
            f += pin.getFrameJacobian(model, data, self._cw_frame, LWA)[:3].T @ self._cw_force
        # actuators work in the standard coordinates (output-side rotor angles): q = A q_ind with
        # A = S^-1 A_p, so their forces enter as S^-1 tau and S^-1 K S^-1 (S: the gear scaling)
        q, v = self.A @ qe, self.A @ vi
        tau, K, D = self.actuators.forces(state.actuator, command, q, v, dt)
        f += self._unscale * np.asarray(tau, dtype=float)
        if D is not None:
            lhs -= wd * (self._unscale2 * D)
        if K is not None:
            Ks = self._unscale2 * K
            lhs -= wk * Ks
            if Kf is not None:
                Kf += Ks
        lhs_r = Apt @ lhs @ Ap
        rhs = dt * (Apt @ f)
        if Kf is not None:
            rhs += (dt * dt) * (Apt @ (Kf @ vp))
        pen = self._apply_stops(qe, vi, rhs, lhs_r, dt, wd, wk, midpoint)
        # the feet: the contact point, its material Jacobian (reduced: Jr = Jc A_p), the terrain
        radius = self.robot.travel_radius
        r = self.foot_radius
        feet = {}
        for side, fid in self.foot_ids.items():
            centre = data.oMf[fid].translation
            J6 = pin.getFrameJacobian(model, data, fid, LWA)
            Jw = J6[3:]
            Jc = J6[:3].copy()  # the contact point's material Jacobian: v_c = v_p + omega x (-r z)
            Jc[0] -= r * Jw[1]
            Jc[1] += r * Jw[0]
            point = centre - np.array([0.0, 0.0, r])
            vc = Jc @ vp
            x = travel_angle(_angle_derivatives(point)[0], float(qp[self._yaw_q]))
            h = float(self.terrain.height(radius * x))
            feet[side] = (h, point, vc, Jw, Jc @ Ap)
        if refine:
            m = contact_substeps(feet.values(), dt, midpoint)
            if m > 1:  # a contact transient: the step as m substeps (nothing was changed yet)
                for _ in range(m):
                    self.step_python(state, command, dt / m, refine=False)
                return state
        self.actuators.advance(state.actuator, command, q, v, dt)
        dv, applied = self._solve_contacts(state, feet, lhs_r, rhs, vp, dt, share)
        vi += dv
        state.a_prev[:] = dv / dt  # the next step's predictor (midpoint)
        qi[:] = position_update(scheme, qe, vi, dt)
        dvp = Ap @ dv
        vp_new = vp + dvp
        for side, (h, point, vc, Jw, Jr) in feet.items():
            contact = state.contacts[side]
            if contact.mode == STICK:  # the anchor follows the rolling over the rest of the step
                contact.anchor += ((1.0 - share) * dt) * self._rolling(Jw, vp_new)
            feet[side] = (applied[side], h, point, vc)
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

    def _solve_contacts(self, state, feet, lhs_r, rhs, vp, dt, share):
        """The step's velocity change with the ground treated implicitly; updates the feet's
        contact states. Returns (dv, {side: ContactForce applied}).

        Each foot touching (or reaching the ground by the step's end) feels the law at the step's
        contact state: the position p_e + a_p J dv (midpoint: a_p = dt/4, the step's average
        position; euler: p + dt (v + dv), its end) and the end velocity v_c + J dv -- the contact
        damping backward-Euler, which damps the stiff normal and stiction dampers (k d / v_max up
        to 2e4 N s/m on a foot of about a kilogram) instead of flipping their sign at every step as
        the trapezoidal weight dt/2 does. The nonlinear system
            lhs_r dv = rhs + dt sum_feet Jr^T F(p(dv), v(dv))
        is solved by Newton's method on the law (semi-smooth: the clipping of F_n at zero, the
        stick/slip branches), each iterate re-using the step's matrix and only the feet's terms.
        The transitions are decided within the step: a foot whose converged stiction force exceeds
        mu_stick F_n slides from the start of the step (the solve continues with the slide force,
        the implicit Coulomb friction on the end velocity); a sliding foot that ends the step
        slower than v_limit re-sticks at the step's end point.
        """
        g = self.params.ground
        midpoint = self.integrator == "midpoint"
        a_p = 0.25 * dt if midpoint else dt
        active = {}
        for side, (h, point, vc, Jw, Jr) in feet.items():
            contact = state.contacts[side]
            if contact.mode == STICK and share:
                contact.anchor += (share * dt) * self._rolling(Jw, vp)  # the anchor at q_m
            offset = np.zeros(3) if midpoint else dt * vc
            # the penetration at the step's start and (with the start velocity) its end
            d_start = h - (point[2] - ((0.5 * dt) * vc[2] if midpoint else 0.0))
            d_end = h - (point[2] + ((0.5 if midpoint else 1.0) * dt) * vc[2])
            if d_start <= 0.0 and d_end <= 0.0:  # off the ground, and not reaching it
                contact.mode, contact.anchor = NONE, None
                continue
            start = point - ((0.5 * dt) * vc if midpoint else 0.0)
            theta = 0.0 if d_start >= 0.0 else -d_start / (d_end - d_start)  # touchdown instant
            if contact.mode == NONE:  # touchdown: anchored where the contact point meets the ground
                contact.mode, contact.anchor = STICK, (start + (theta * dt) * vc)[:2].copy()
            # a touchdown step (midpoint): the stiction spring acts from the touchdown instant on,
            # at its mean stretch over that part, (anchor + end) / 2 = the step's mean + theta dt vc / 2
            shift = np.zeros(3)
            if midpoint and theta > 0.0:
                shift[:2] = (0.5 * theta * dt) * vc[:2]
            active[side] = (point + offset, vc, Jr, h, d_start, shift, 1.0 - theta if midpoint else 1.0)
        dv = np.zeros(len(rhs))
        if not active:
            return np.linalg.solve(lhs_r, rhs), {
                s: ContactForce(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), h - point[2])
                for s, (h, point, vc, Jw, Jr) in feet.items()}

        def law(side, dv, band=False):
            p0, vc, Jr, h, d_start, shift, on = active[side]
            w = Jr @ dv
            c = state.contacts[side]
            p = p0 + a_p * w
            depth, slope = step_depth(d_start, h - p[2]) if midpoint else (h - p[2], 1.0)
            return contact_force(g, c.mode, c.anchor, p + shift, vc + w, h, band, depth, slope, on)

        laws = {s: law(s, dv)[0] for s in active}
        v_prev = {s: active[s][1][:2].copy() for s in active}
        for _ in range(_NEWTON_ITERATIONS):
            lhs = lhs_r.copy()
            b = rhs.copy()
            for side, cf in laws.items():
                Jr = active[side][2]
                W = a_p * cf.dF_dp + cf.dF_dv
                lhs -= dt * (Jr.T @ W @ Jr)
                b += dt * (Jr.T @ (cf.force - W @ (Jr @ dv)))
            dv_new = np.linalg.solve(lhs, b)
            done = True
            new = {}
            for side, cf in laws.items():
                Jr = active[side][2]
                W = a_p * cf.dF_dp + cf.dF_dv
                predicted = cf.force + W @ (Jr @ (dv_new - dv))
                c = state.contacts[side]
                vt = active[side][1][:2] + (Jr @ dv_new)[:2]
                reversed_ = c.mode == SLIP and float(vt @ v_prev[side]) < 0.0
                nxt, excess = law(side, dv_new, band=reversed_)
                if np.max(np.abs(nxt.force - predicted)) > _NEWTON_TOL * max(1.0, np.max(np.abs(nxt.force))):
                    done = False
                new[side] = (nxt, excess, predicted)
                v_prev[side] = vt
            if done and not any(e for _, e, _ in new.values()):
                dv = dv_new
                applied = {s: ContactForce(pr, cf.dF_dp, cf.dF_dv, cf.penetration)
                           for s, (cf, _, pr) in new.items()}
                break
            for side, (nxt, excess, _) in new.items():
                if done and excess:  # converged sticking beyond mu_stick F_n: the foot slides
                    state.contacts[side].mode = SLIP
                    nxt = law(side, dv_new)[0]
                laws[side] = nxt
            dv = dv_new
        else:  # not converged in the iterations allowed: the last linearisation is the step's law
            applied = {}
            for side, (nxt, _, pr) in new.items():
                applied[side] = ContactForce(pr, nxt.dF_dp, nxt.dF_dv, nxt.penetration)
        # slip -> stick: a foot ending the step slower than v_limit sticks at its end point
        end = 0.5 * dt if midpoint else dt
        for side, (p0, vc, Jr, h, *_) in active.items():
            c = state.contacts[side]
            w = Jr @ dv
            if c.mode == SLIP and np.hypot(*(vc + w)[:2]) < g.v_limit:
                p_end = feet[side][1] + end * (vc + w)
                c.mode, c.anchor = STICK, p_end[:2].copy()
        for side, (h, point, vc, Jw, Jr) in feet.items():
            if side not in applied:
                applied[side] = ContactForce(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), h - point[2])
        return dv, applied

    def _apply_stops(self, qi, vi, rhs, lhs, dt, wd, wk, midpoint):
        """Add the hard stops (in place) to the step's right-hand side and matrix, in independent
        coordinates; return the penetrations (or None when no stop is touched)."""
        c = self.stop_rows @ qi
        if not ((c < self.stop_lower).any() or (c > self.stop_upper).any()):
            return None
        tau, kd, dd, pen = self._stops(qi, vi)
        C = self.stop_rows
        Ks = C.T @ (kd[:, None] * C)
        rhs += dt * (C.T @ tau)
        if not midpoint:
            rhs += (dt * dt) * (Ks @ vi)
        lhs -= wk * Ks + wd * (C.T @ (dd[:, None] * C))
        return pen

    # ----------------------------------------------------------------------------- outputs
    def energy(self, state: PlantState) -> float:
        """Mechanical energy (J) of the plant's own model: kinetic (geared rotors or armature) +
        gravity (counterweight included) + the actuators' springs."""
        model, data = self.model, self._edata
        qp, vp = self.Ap @ state.q, self.Ap @ state.v
        # v^T M v from CRBA (armature included): Pinocchio 4.1's computeKineticEnergy leaves out the
        # armature of one joint (right_hip_abduction), so it is not used here
        kinetic = 0.5 * float(vp @ pin.crba(model, data, qp) @ vp)
        e = kinetic + pin.computePotentialEnergy(model, data, qp)
        if self._cw_frame is not None:
            pin.updateFramePlacement(model, data, self._cw_frame)
            e -= float(self._cw_force @ data.oMf[self._cw_frame].translation)
        spring = getattr(self.actuators, "spring_energy", None)
        if spring is not None:
            e += spring(self.A @ state.q)
        return float(e)

    def contact_modes(self, state: PlantState) -> dict[str, str]:
        return {s: c.mode for s, c in state.contacts.items()}

    def in_contact(self, state: PlantState, side: str) -> bool:
        return state.contacts[side].mode != NONE
