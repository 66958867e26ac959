"""State estimation from the encoders only (paper III-C1, III-D; sheet sections 3, 6, 7a-7c).

Per tick, from a :class:`~atrias_pin.interface.Measurement` (13 noisy encoder angles):

* joint velocities: backward difference then a two-pole low-pass (``control.filters.velocity_*``,
  the existing :class:`~atrias_pin.control.filters.VelocityEstimator`);
* spring torques of the four SEAs, tau = k_sea (theta_motor - theta_segment) (paper III-C1; the motor
  encoders are channels of :data:`~atrias_pin.interface.ENCODER_CHANNELS`);
* per leg: length L = 2 l_s cos(rho/2), relative angle phi, global angle gamma = theta + phi, splay rho,
  Ldot; the axial leg force F_l = (tau_f - tau_b)/w, w = 2 l_s sin(rho/2), and the hip torque
  tau_H = tau_f + tau_b (:func:`atrias_pin.model.leg_force_and_hip_torque`);
* the GRF estimate along the leg (paper III-D1): the leg pushes the foot away from the hip with F_l,
  so the ground pushes back along foot -> hip: GRF = -F_l (sin gamma, cos gamma) in the sagittal
  frame (x forward, y up). Its vertical part GRF_y = -F_l cos gamma is > 0 for a loaded leg
  (gamma ~ pi); the paper writes F_l cos(phi + theta) with the opposite sign convention for F_l.
  Filtered two-pole at ``control.filters.grf_cutoff_rad_s`` (600 rad/s ~ 95 Hz, CTRL-0315). Also
  kept: ``grf_statics``, the massless-leg statics estimate F = -J^-T tau that adds the hip torque's
  tangential part tau_H / L (for comparison; not used by the contact detection);
* the COM from the boom kinematics: the full configuration from the 13 measured coordinates
  (:func:`atrias_pin.model.full_configuration`) and the model's own kinematics (the COM of the
  torso subtree in the sagittal frame, as :func:`atrias_pin.model.com_state`), its velocity from
  the filtered joint velocities, and the 100 ms moving averages of the COM velocities (paper III-D2).

:class:`TakeoffEnergy` samples E = m ((xdot^2 + ydot^2)/2 + g y) at the take-off event and predicts
the apex time t_TO + max(ydot_TO, 0)/g (paper III-D2, III-D3); the caller chooses m and g.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..interface import ENCODER_CHANNELS, Measurement
from ..model.urdf import SIDES
from ..model.wholebody import LWA, _angle_derivatives, robot_root_joint
from .filters import LowPass, MovingAverage, VelocityEstimator
from .params import SEA_ACTUATOR_NAMES, ControlParams, load_control_params

_CH = {n: i for i, n in enumerate(ENCODER_CHANNELS)}


@dataclass
class LegEstimate:
    """Estimated state of one leg (updated in place every tick).

    Angles in rad, lengths in m, rates per s, torques in N m, forces in N (sagittal frame: x forward,
    y up). ``spring_torque_front`` / ``_back``: tau = k_sea (theta_m - theta_l) of the two SEAs;
    ``grf`` / ``grf_filtered``: the leg-line GRF estimate (x, y) raw and low-passed;
    ``grf_statics``: -J^-T tau (massless leg, hip torque included); ``foot`` / ``foot_velocity``:
    the foot's sagittal position (m) and velocity (m/s) from the model's kinematics (the foot
    sphere's centre); ``foot_contact``: its lowest point, where it touches flat ground (the centre
    minus the foot radius, vertically); ``lever``: the foot's distance from the boom post over the
    COM's (a force at the foot moves the COM by lever times what it would at the COM; horizontal
    lengths in the leg's plane are lever times their sagittal span); ``com_offset``: the COM relative
    to the hip (m), with the
    hip at foot - L (sin gamma, cos gamma) (the leg in the sagittal plane).
    """

    theta_front: float = 0.0
    theta_back: float = 0.0
    leg_length: float = 0.0
    leg_angle: float = 0.0
    leg_angle_global: float = 0.0
    splay: float = 0.0
    leg_length_rate: float = 0.0
    leg_angle_rate: float = 0.0
    spring_torque_front: float = 0.0
    spring_torque_back: float = 0.0
    leg_force: float = 0.0
    hip_torque: float = 0.0
    grf: np.ndarray = field(default_factory=lambda: np.zeros(2))
    grf_filtered: np.ndarray = field(default_factory=lambda: np.zeros(2))
    grf_statics: np.ndarray = field(default_factory=lambda: np.zeros(2))
    foot: np.ndarray = field(default_factory=lambda: np.zeros(2))
    foot_velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    foot_contact: np.ndarray = field(default_factory=lambda: np.zeros(2))
    com_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    lever: float = 1.0


@dataclass
class Estimate:
    """Everything the estimator knows after a tick (updated in place).

    ``positions`` / ``velocities``: the 13 encoder channels and their filtered rates (ENCODER_CHANNELS
    order); ``q`` / ``v``: the full configuration and velocity of the model built from them;
    ``spring_torques``: the four SEAs in ACTUATORS order (N m); ``torso_pitch`` (rad) and
    ``torso_pitch_rate`` (rad/s); ``com`` (x, y) (m), ``com_velocity`` (m/s) and
    ``com_velocity_average`` (the 100 ms moving average); ``legs``: side -> :class:`LegEstimate`.
    """

    time: float = 0.0
    positions: np.ndarray = None  # type: ignore[assignment]
    velocities: np.ndarray = None  # type: ignore[assignment]
    q: np.ndarray = None  # type: ignore[assignment]
    v: np.ndarray = None  # type: ignore[assignment]
    spring_torques: np.ndarray = field(default_factory=lambda: np.zeros(4))
    torso_pitch: float = 0.0
    torso_pitch_rate: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(2))
    com_velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    com_velocity_average: np.ndarray = field(default_factory=lambda: np.zeros(2))
    legs: dict = field(default_factory=lambda: {s: LegEstimate() for s in SIDES})


def default_spring_stiffness(preset: str = "paper") -> dict[str, float]:
    """k_sea per SEA (N m/rad) from the preset's ``[actuators.sea]`` (COMMON-0315 hardware values)."""
    from ..sim.actuator_params import load_actuator_params

    return dict(load_actuator_params(preset).sea.stiffness)


def leg_line_grf(leg_force: float, leg_angle_global: float) -> tuple[float, float]:
    """GRF (N, sagittal x and y) of an axial leg force F_l (N, > 0 pushing the foot away from the
    hip) at global leg angle gamma (rad): -F_l (sin gamma, cos gamma) (paper III-D1)."""
    return -leg_force * math.sin(leg_angle_global), -leg_force * math.cos(leg_angle_global)


def statics_grf(tau_front: float, tau_back: float, theta_front: float, theta_back: float,
                torso_pitch: float, segment_length: float) -> tuple[float, float]:
    """GRF (N, sagittal) that balances the segment torques on a massless leg: F = -J^-T tau, with J
    the Jacobian of the foot (relative to the hip, world-aligned) with respect to the two segment
    angles at fixed torso pitch. Its component along the leg is the leg-line estimate; the normal
    component is tau_H / L."""
    a, b = torso_pitch + theta_front, torso_pitch + theta_back
    ls = segment_length
    # foot - hip = ls (sin a + sin b, cos a + cos b); J = ls [[cos a, cos b], [-sin a, -sin b]]
    j11, j12, j21, j22 = ls * math.cos(a), ls * math.cos(b), -ls * math.sin(a), -ls * math.sin(b)
    det = j11 * j22 - j12 * j21
    # solve J^T F = -tau
    fx = -(j22 * tau_front - j21 * tau_back) / det
    fy = -(-j12 * tau_front + j11 * tau_back) / det
    return fx, fy


class LoadObserver:
    """The external torques on chosen joints of the closed-loop model, from the encoders and the
    applied torques: a generalised-momentum observer (De Luca and Mattone 2003), row by row.

    In the 13 independent coordinates (q_full = A q, the closures being linear), with M = A^T M_full A,
    h = A^T nle(q_full, A v) and p = M v, the momentum obeys dp/dt = tau + C^T v - g + tau_ext =
    tau + Mdot v - h + tau_ext. The residual r = K (p - integral of (tau + Mdot v - h + r)) is tau_ext
    through a first-order low-pass of bandwidth K (rad/s), with no acceleration measured; Mdot v is a
    backward difference of M over one control period. ``rows``: independent coordinates observed
    (each row is independent of the others). Only what the model leaves out (friction, hard stops,
    the foot's force) appears in r. For a swinging leg of ideal torque sources r is ~0; a foot on the
    ground gives r = J^T F at its two segments. Cost: one CRBA and one RNEA per tick.
    """

    def __init__(self, robot, rows, dt: float, gain: float):
        if not (math.isfinite(gain) and gain > 0.0):
            raise ValueError(f"gain = {gain!r}: the observer's bandwidth must be finite and > 0 rad/s")
        self.model = robot.model
        self.data = robot.model.createData()
        self.A = robot.independent_matrix
        self.Ar = np.ascontiguousarray(self.A[:, list(rows)].T)  # rows of A^T
        self.dt, self.gain = float(dt), float(gain)
        self.residual = np.zeros(len(rows))
        self._integral = self._M = None
        self._lower = np.tril_indices(self.model.nv, -1)

    def _terms(self, q, v):
        m = pin.crba(self.model, self.data, q).copy()
        lower = self._lower
        m[lower] = m.T[lower]  # = np.triu(m) + np.triu(m, 1).T
        M = self.Ar @ m @ self.A
        h = self.Ar @ pin.nonLinearEffects(self.model, self.data, q, self.A @ v)
        return M, h

    def reset(self, q, v) -> None:
        """Start at (full q, independent v) with zero external torque."""
        M, _ = self._terms(q, v)
        self._M = M
        self._integral = M @ v
        self.residual[:] = 0.0

    def update(self, q, v, tau) -> np.ndarray:
        """One control period: full configuration ``q``, independent velocities ``v``, the applied
        torques on the observed rows ``tau`` (N m); returns the residual (N m, reused array)."""
        M, h = self._terms(q, v)
        if self._M is None:
            self._M, self._integral = M, M @ v
        mdot_v = (M - self._M) @ v / self.dt
        self._M = M
        self._integral += self.dt * (np.asarray(tau, dtype=float) + mdot_v - h + self.residual)
        self.residual[:] = self.gain * (M @ v - self._integral)
        return self.residual


class StateEstimator:
    """The controller's estimate of the robot's state, from :class:`Measurement` only.

    ``robot``: the model (URDF) for kinematics; ``params``: :class:`ControlParams` (default: the
    ``paper`` preset); ``spring_stiffness``: k_sea per SEA (N m/rad; default the preset's
    ``[actuators.sea]``). Call :meth:`reset` with the first measurement, then :meth:`update` every
    control tick; it returns the (reused) :class:`Estimate`.
    """

    def __init__(self, robot, params: ControlParams | None = None,
                 spring_stiffness: dict[str, float] | None = None):
        self.robot = robot
        self.params = params if params is not None else load_control_params()
        p = self.params
        dt = p.timing.control_dt
        self.dt = dt
        self.model = robot.model
        self.data = robot.model.createData()
        self.segment_length = float(robot.params.geometry.segment_length)
        self.foot_radius = float(robot.params.geometry.foot_radius)
        k = spring_stiffness if spring_stiffness is not None else default_spring_stiffness()
        self.k_sea = np.array([k[a] for a in SEA_ACTUATOR_NAMES])
        # channel indices
        self.perm = np.array([_CH[n] for n in robot.independent_joints])  # encoders -> q_ind
        self.motor_ch = np.array([_CH[f"{a.split('_')[0]}_motor_{a.split('_')[1]}"] for a in SEA_ACTUATOR_NAMES])
        self.segment_ch = np.array([_CH[f"{a.split('_')[0]}_thigh_{a.split('_')[1]}"] for a in SEA_ACTUATOR_NAMES])
        self.leg_ch = {s: (_CH[f"{s}_thigh_front"], _CH[f"{s}_thigh_back"]) for s in SIDES}
        self._leg_layout = tuple((s, self.leg_ch[s], SEA_ACTUATOR_NAMES.index(f"{s}_front")) for s in SIDES)
        self.pitch_ch = _CH["torso_pitch"]
        self.root = robot_root_joint(robot)
        self.foot_ids = {s: robot.frame_id[f"{s}_foot"] for s in SIDES}
        self.A = robot.independent_matrix
        f = p.filters
        self.velocity = VelocityEstimator(dt, f.velocity_cutoff_hz)
        self.velocity.filter = LowPass(f.velocity_cutoff_hz, dt, f.velocity_zeta)
        grf_hz = f.grf_cutoff_rad_s / (2 * math.pi)
        self.grf_filter = {s: LowPass(grf_hz, dt, f.grf_zeta) for s in SIDES}
        self.com_average = MovingAverage(max(1, int(round(f.com_average_s / dt))))
        self.estimate = Estimate()
        #: With ideal torque sources there are no leaf springs to read: the controller sets the four
        #: segment torques it last commanded (SEA order) here. Without a :attr:`load_observer` they
        #: stand for the spring torques; with one, the spring torques are the load the observer
        #: finds at the segments (-r: the torque that holds the foot's force, as a spring reads it
        #: in statics), so that the leg force and GRF leave out the torque that swings the leg.
        self.applied_torques: np.ndarray | None = None
        self.load_observer: LoadObserver | None = None
        self._com_angle: float | None = None  # the COM's unwrapped boom angle (rad)
        # the kinematics (COM, feet) in the compiled core when it is built ($ATRIAS_CONTROL_BACKEND
        # = python: Pinocchio from Python, the reference)
        self._kinematics_core = _compiled_estimator_core(robot, self.root, self.foot_ids)
        self._kinematics_out = np.empty(18)
        # the whole tick in the compiled core (StateEstimatorCore, a port of update / _compute)
        # when it is built, for the springs and for commanded torques; with a load observer (set
        # before reset) the ticks run here
        self._step_core = _compiled_step_core(self) if self._kinematics_core is not None else None
        self._stepping = False  # this run's ticks in the step core (decided at reset)

    # ------------------------------------------------------------------------------ per tick
    def reset(self, measurement: Measurement, velocities=None) -> Estimate:
        """Start from ``measurement`` with the filters at steady state: at rest, or moving with the
        encoder ``velocities`` (rad/s, ENCODER_CHANNELS order) the caller knows (a flying start)."""
        pos = np.asarray(measurement.positions, dtype=float)
        vel = np.zeros_like(pos) if velocities is None else np.asarray(velocities, dtype=float)
        core = self._step_core
        self._stepping = core is not None and self.load_observer is None
        if self._stepping:
            if pos.shape != (len(ENCODER_CHANNELS),) or vel.shape != pos.shape:
                raise ValueError(f"positions {pos.shape}, velocities {vel.shape}: expected "
                                 f"{len(ENCODER_CHANNELS)} each (ENCODER_CHANNELS order)")
            out = np.empty(self._step_size)
            core.reset(pos, vel, self._commanded(), out)
            return self._finish(measurement.time, pos, out)
        self._com_angle = None
        self.velocity.reset(pos)
        self.velocity.filter.reset(vel)
        e = self._compute(measurement.time, pos, vel)
        for s in SIDES:
            self.grf_filter[s].reset(e.legs[s].grf)
            e.legs[s].grf_filtered = e.legs[s].grf.copy()
        self.com_average.reset(e.com_velocity)
        e.com_velocity_average = e.com_velocity.copy()
        return e

    def update(self, measurement: Measurement) -> Estimate:
        """Estimate from one more measurement (s, rad); returns the updated :class:`Estimate`."""
        pos = np.asarray(measurement.positions, dtype=float)
        if self._stepping:
            out = np.empty(self._step_size)
            try:
                self._step_core.update(pos, self._commanded(), out)
            except (TypeError, ValueError):
                if pos.shape != (len(ENCODER_CHANNELS),):
                    raise ValueError(f"positions {pos.shape}: expected {len(ENCODER_CHANNELS)} "
                                     "(ENCODER_CHANNELS order)") from None
                self._step_core.update(np.ascontiguousarray(pos), self._commanded(), out)
            return self._finish(measurement.time, pos, out)
        if self.velocity.previous is None:
            return self.reset(measurement)
        vel = self.velocity(pos)
        e = self._compute(measurement.time, pos, vel, observe=True)
        for s in SIDES:
            leg = e.legs[s]
            leg.grf_filtered = self.grf_filter[s](leg.grf)
        e.com_velocity_average = self.com_average(e.com_velocity)
        return e

    def _commanded(self):
        """The commanded segment torques for the step core (None: the springs)."""
        t = self.applied_torques
        return None if t is None else np.ascontiguousarray(t, dtype=float)

    def _finish(self, time: float, pos: np.ndarray, out: np.ndarray) -> Estimate:
        """The step core's second part and the :class:`Estimate` filled from its ``out`` by the
        names of the core's layout (a new array each tick: the estimate's arrays are views of it,
        new every tick as the reference's)."""
        self._step_core.finish(out)
        e = self.estimate
        e.time = float(time)
        e.positions = pos
        values = out.tolist()
        for target, name, offset, size in self._step_fields:
            if size == 1:
                setattr(target, name, values[offset])
            else:
                setattr(target, name, out[offset:offset + size])
        return e

    def _compute(self, time: float, pos: np.ndarray, vel: np.ndarray, observe: bool = False) -> Estimate:
        e = self.estimate
        e.time = float(time)
        e.positions, e.velocities = pos, vel
        perm = self.perm
        q = self.A @ pos[perm]
        v = self.A @ vel[perm]
        e.q, e.v = q, v
        if self.applied_torques is None:
            e.spring_torques = self.k_sea * (pos[self.motor_ch] - pos[self.segment_ch])
        elif self.load_observer is None:  # torque sources: the torque on each segment, as commanded
            e.spring_torques = np.array(self.applied_torques, dtype=float)
        else:  # torque sources: the load on each segment, observed
            if observe:
                r = self.load_observer.update(q, vel[perm], self.applied_torques)
            else:
                self.load_observer.reset(q, vel[perm])
                r = self.load_observer.residual
            e.spring_torques = -r
        pos_l, vel_l = pos.tolist(), vel.tolist()
        th, dth = pos_l[self.pitch_ch], vel_l[self.pitch_ch]
        e.torso_pitch, e.torso_pitch_rate = th, dth
        # COM of the torso subtree and the feet, from the model's kinematics (one pass)
        kin = self._kinematics(q, v)
        cx, cy, cz, vcx, vcy, vcz = kin[:6]
        R = self.robot.travel_radius
        ang = float(np.arctan2(cx, -cy))  # numpy's atan2 (math.atan2 differs in the last bit)
        r2 = cx * cx + cy * cy
        # the boom angle atan2 wraps at +-pi (half a lap, 6.4 m): keep the COM's travel continuous
        # and measure every other point relative to it, wrapped to (-pi, pi]
        if self._com_angle is not None:
            ang += 2.0 * math.pi * round((self._com_angle - ang) / (2.0 * math.pi))
        self._com_angle = ang
        com_x = R * ang
        e.com = com = np.array([com_x, cz])
        e.com_velocity = np.array([R * ((-cy / r2) * vcx + (cx / r2) * vcy), vcz])
        c_norm = math.hypot(cx, cy)
        ls = self.segment_length
        taus = e.spring_torques.tolist()
        for n, (side, (i_f, i_b), k_front) in enumerate(self._leg_layout):
            leg = e.legs[side]
            tf, tb = pos_l[i_f], pos_l[i_b]
            dtf, dtb = vel_l[i_f], vel_l[i_b]
            rho = tb - tf
            half = 0.5 * rho
            s_half = math.sin(half)
            w = 2.0 * ls * s_half
            leg.theta_front, leg.theta_back = tf, tb
            leg.splay = rho
            L = leg.leg_length = 2.0 * ls * math.cos(half)
            leg.leg_angle = phi = 0.5 * (tf + tb)
            leg.leg_angle_global = g = th + phi
            leg.leg_length_rate = -ls * s_half * (dtb - dtf)
            leg.leg_angle_rate = 0.5 * (dtf + dtb)
            t_f, t_b = taus[k_front], taus[k_front + 1]
            leg.spring_torque_front, leg.spring_torque_back = t_f, t_b
            leg.leg_force = force = (t_f - t_b) / w
            leg.hip_torque = t_f + t_b
            sin_g, cos_g = math.sin(g), math.cos(g)
            leg.grf = np.array([-force * sin_g, -force * cos_g])
            leg.grf_statics = np.array(statics_grf(t_f, t_b, tf, tb, th, ls))
            px, py, pz, pvx, pvy, pvz = kin[6 + 6 * n:12 + 6 * n]
            a2 = float(np.arctan2(px, -py))
            p2 = px * px + py * py
            a2 = ang + math.remainder(a2 - ang, 2.0 * math.pi)
            foot_x = R * a2
            leg.foot = np.array([foot_x, pz])
            leg.foot_velocity = np.array([R * ((-py / p2) * pvx + (px / p2) * pvy), pvz])
            leg.foot_contact = np.array([foot_x, pz - self.foot_radius])
            # on the boom each leg swings in its own plane, at its own distance from the post: the
            # lever of its foot relative to the COM's (left ~0.91, right ~1.09 of the COM's radius);
            # a horizontal length l in the leg's plane spans l / lever in the sagittal frame
            lever = leg.lever = math.hypot(px, py) / c_norm
            leg.com_offset = np.array([com_x - (foot_x - L * (sin_g / lever)), cz - (pz - L * cos_g)])
        return e

    @property
    def backend(self) -> str:
        """Where the estimator runs: ``"compiled"`` (the core's EstimatorCore for the kinematics,
        and StateEstimatorCore for the whole tick unless a load observer is set) or ``"python"``
        (the reference: Pinocchio from Python)."""
        return "compiled" if self._kinematics_core is not None else "python"

    def _kinematics(self, q: np.ndarray, v: np.ndarray) -> list:
        """[COM (3), its velocity (3), per side its foot (3) and the foot's velocity (3)] in the
        world frame (floats): the torso subtree's COM (subtree COMs are expressed in their root
        joint's frame: rotated to the world) and the foot frames, LOCAL_WORLD_ALIGNED."""
        core = self._kinematics_core
        if core is not None:
            out = self._kinematics_out
            core.compute(q, v, out)
            return out.tolist()
        model, data = self.model, self.data
        pin.centerOfMass(model, data, q, v, True)
        oMr = data.oMi[self.root]
        kin = oMr.act(data.com[self.root]).tolist() + (oMr.rotation @ data.vcom[self.root]).tolist()
        for side in SIDES:
            fid = self.foot_ids[side]
            pin.updateFramePlacement(model, data, fid)
            kin += data.oMf[fid].translation.tolist()
            kin += pin.getFrameVelocity(model, data, fid, LWA).linear.tolist()
        return kin


def _compiled_estimator_core(robot, root: int, foot_ids: dict):
    """The compiled core's EstimatorCore, or None (no core, a core without it, or
    ``$ATRIAS_CONTROL_BACKEND = python``)."""
    from ..model.stance import control_backend

    requested = control_backend(None)
    if requested == "python":
        return None
    from .. import compiled_core

    module = compiled_core.load()
    if module is None or not hasattr(module, "EstimatorCore"):
        if requested == "compiled":
            raise compiled_core.CompiledCoreUnavailable(
                "$ATRIAS_CONTROL_BACKEND = 'compiled': the compiled core has no EstimatorCore "
                f"({compiled_core.unavailable_reason() or 'built before it had one: reinstall atrias-pin'})")
        return None
    return module.EstimatorCore(robot.model.saveToString(), int(root), int(foot_ids[SIDES[0]]),
                                int(foot_ids[SIDES[1]]))


def _compiled_step_core(est: "StateEstimator"):
    """The compiled core's StateEstimatorCore for ``est`` (None: a core built before it had one)."""
    from ._compiled import compiled_control_class

    cls = compiled_control_class("StateEstimatorCore")
    if cls is None:
        return None
    core = cls(est.robot.model.saveToString(), int(est.root), int(est.foot_ids[SIDES[0]]),
               int(est.foot_ids[SIDES[1]]), A=np.ascontiguousarray(est.A, dtype=float),
               perm=[int(i) for i in est.perm], motor_ch=[int(i) for i in est.motor_ch],
               segment_ch=[int(i) for i in est.segment_ch],
               leg_front=[int(est.leg_ch[s][0]) for s in SIDES], leg_back=[int(est.leg_ch[s][1]) for s in SIDES],
               leg_sea=[k for _, _, k in est._leg_layout], pitch_ch=int(est.pitch_ch),
               k_sea=est.k_sea.tolist(), R=float(est.robot.travel_radius), ls=est.segment_length,
               foot_radius=est.foot_radius, dt=est.dt, velocity=est.velocity.filter._coef,
               grf=est.grf_filter[SIDES[0]]._coef, samples=est.com_average.samples)
    est._step_nq, est._step_size = core.nq, core.out_size
    # (object, attribute, offset, size) for each named field of the core's output
    fields = []
    for name, offset, size in core.layout:
        side, _, attr = name.rpartition(".")
        fields.append((est.estimate.legs[side] if side else est.estimate, attr, int(offset), int(size)))
    est._step_fields = tuple(fields)
    return core


@dataclass
class TakeoffEnergy:
    """The system energy and apex time estimated at take-off (paper III-D2, III-D3).

    ``mass`` m (kg) and ``gravity`` g (m/s^2) of E = m ((xdot^2 + ydot^2)/2 + g y): the caller's
    choice, e.g. the robot model's effective point mass on the boom
    (:func:`atrias_pin.model.effective_point_mass`: 62.55 kg, 5.774 m/s^2) or the authors' lumped
    60.412 kg with g_red = 5.900428 m/s^2 (``control.energy``). :meth:`sample` at the take-off event
    (with the 100 ms averaged COM velocities and the COM height, m above the floor) stores
    ``energy`` (J), ``takeoff_time`` (s) and ``apex_time`` = t_TO + max(ydot_TO, 0)/g (s); they are
    held until the next take-off. ``energy`` is NaN before the first take-off.
    """

    mass: float
    gravity: float
    energy: float = float("nan")
    takeoff_time: float = float("nan")
    apex_time: float = float("nan")
    takeoff_velocity: tuple[float, float] = (float("nan"), float("nan"))
    takeoff_height: float = float("nan")

    def __post_init__(self) -> None:
        for n in ("mass", "gravity"):
            v = getattr(self, n)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{n} = {v!r}: must be finite and > 0")

    def energy_of(self, vx: float, vy: float, y: float) -> float:
        """E = m ((vx^2 + vy^2)/2 + g y) (J) for COM velocity (m/s) and height y (m)."""
        return self.mass * (0.5 * (vx * vx + vy * vy) + self.gravity * y)

    def sample(self, time: float, vx: float, vy: float, y: float) -> float:
        """Take-off event at ``time`` (s): store and return E; predict the apex time."""
        self.energy = self.energy_of(vx, vy, y)
        self.takeoff_time = float(time)
        self.takeoff_velocity = (float(vx), float(vy))
        self.takeoff_height = float(y)
        self.apex_time = float(time) + max(float(vy), 0.0) / self.gravity
        return self.energy


def velocity_lag(samples: int, dt: float, cutoff_hz: float, zeta: float) -> float:
    """The delay (s) of the estimator's averaged COM velocity behind the true one for a velocity
    changing at a constant rate (a ballistic flight): the ``samples``-sample moving average lags by
    (samples - 1) dt / 2, the backward difference by dt / 2 and the two-pole low-pass by its ramp
    delay 2 zeta / omega_c."""
    return (int(samples) - 1) * dt / 2.0 + dt / 2.0 + 2.0 * zeta / (2.0 * math.pi * cutoff_hz)


def flight_velocity(average, lag: float, gravity: float) -> tuple[float, float]:
    """The COM velocity now (m/s) in a ballistic flight from its delayed estimate ``average``
    (vx, vy; e.g. the 100 ms moving average, all of its window in the flight) and that estimate's
    delay ``lag`` (s, :func:`velocity_lag`): vx is constant, vy falls at ``gravity`` (m/s^2), so
    (vx, vy - g lag)."""
    vx, vy = (float(v) for v in average)
    return vx, vy - float(gravity) * float(lag)


__all__ = ["LegEstimate", "Estimate", "StateEstimator", "TakeoffEnergy", "leg_line_grf", "statics_grf",
           "default_spring_stiffness", "velocity_lag", "flight_velocity"]
