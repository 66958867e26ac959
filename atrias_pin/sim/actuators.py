"""Actuator models of the plant: ATRIAS's series-elastic leg actuators with DC-motor electrics,
amplifiers, gearbox friction and current (torque) limits, and the abduction motors.

Two modes share the plant's actuator interface (``initial_state``, ``forces``, ``advance``,
``signals``; see :class:`atrias_pin.sim.plant.IdealActuators`):

* ``ideal`` (:class:`IdealSources`): torque sources on the segments, no limits (the paper's layer 2);
* ``sea`` (:class:`SeaActuators`): the ATRIAS plant (this module), the default.

In both the command is the torque per actuator at the joint (N m). For ``sea`` it is the motor-side
torque command the amplifier turns into a current command; the segments only feel the leaf springs.

Equations (``docs/model.md``, "Actuators"; numbers from ``[actuators]`` of the preset):

* spring, per sagittal actuator:  tau_s = k (theta_m - theta_l) + b (dtheta_m - dtheta_l) acts
  +tau_s on the segment joint and -tau_s on the rotor joint (both relative to the hip shaft). K and D
  are constant and returned to the plant, which treats them implicitly.
* motor: L di/dt = V - R i - Kb N omega (omega: the rotor joint's speed, output side, relative to
  the housing); output torque Kt N eta i on the rotor joint (reacts on the hip shaft). The
  abduction motors drive the abduction joints the same way (no spring).
* amplifier (``mode = "current"``): i_cmd = clip(tau_cmd / (Kt N eta), +-I_max);
  V = clip(R i + Kb N omega + L w_c (i_cmd - i), +-V_bus): a first-order current loop of bandwidth
  w_c with back-EMF compensation, saturated by the bus. ``mode = "voltage"``: V = clip(R i_cmd,
  +-V_bus) with i_cmd = tau_cmd / (Kt N eta) unclipped (a PWM drive with a current limiter). The
  current never exceeds I_max (the amplifier's current limiting).
  The current is integrated *exactly* over each plant step with omega and the command frozen: the
  solution is piecewise exponential (loop / bus-saturated / current-limited), with the switching
  times solved in closed form, so neither L/R = 2 ms nor 1/w_c = 80 us limits the plant step.
  The motor torque applied over the step is Kt N eta times the step-average current; its derivative
  with respect to omega (the back-EMF under bus saturation) is returned in D.
* friction, on each sagittal rotor (joint-side units, regularised Stribeck law):
  tau_f = -[(tau_C + (tau_brk - tau_C) exp(-|w| / w_s)) tanh(w / w_lin) + b_v w], with
  d tau_f / d w in D (implicit).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import AtriasValueError
from ..interface import ACTUATORS, Command
from ..model.robot import SEA_ACTUATORS, Robot
from .actuator_params import (DEFAULT_TORQUE_LIMIT, SEA_NAMES, ActuatorParameterError, ActuatorParams,
                              load_actuator_params)
from .plant import IdealActuators, PlantError


class ActuatorModeError(AtriasValueError):
    """An unknown actuator mode (allowed: ``ideal``, ``sea``)."""


#: Actuator modes selectable per run.
ACTUATOR_MODES: tuple[str, ...] = ("ideal", "sea")

_UNSAT, _SATP, _SATN, _CLAMP, _OPEN = 0, 1, -1, 2, 3


def _drive_one(i, i_cmd, emf, dt, R, L, wc, vbus, imax, current_mode):
    """Scalar worker of :func:`drive_current` (plain floats: faster than numpy for six motors)."""
    lwc = L * wc
    lam_rl = R / L
    v_open = min(max(R * i_cmd, -vbus), vbus)
    if current_mode:
        vd = R * i + emf + lwc * (i_cmd - i)
        if -vbus <= vd <= vbus:
            vf = R * i_cmd + emf
            if -vbus <= vf <= vbus:  # the common case: the loop stays in range for the whole step
                e = math.exp(-wc * dt)
                avg = i_cmd + (i - i_cmd) * (1.0 - e) / (wc * dt)
                return (i_cmd + (i - i_cmd) * e, avg, (R - lwc) * avg + emf + lwc * i_cmd, 0.0)
            regime = _UNSAT
        else:
            regime = _SATP if vd > vbus else _SATN
    else:
        regime = _OPEN
    if regime != _UNSAT and abs(i) >= imax:
        vs = vbus if regime == _SATP else (-vbus if regime == _SATN else v_open)
        if (vs - emf - R * i) * i > 0:  # pushed outward: the limiter holds it
            regime = _CLAMP
            i = math.copysign(imax, i)
    t_left = float(dt)
    int_i = int_v = dint = 0.0
    c = 0.0
    for it in range(6):
        if t_left <= 0.0:
            break
        if regime == _CLAMP:
            int_i += i * t_left
            int_v += min(max(R * i + emf, -vbus), vbus) * t_left
            break
        t_exit = math.inf
        nxt = regime
        if regime == _UNSAT:
            lam, i_inf, vs = wc, i_cmd, 0.0
            vf = R * i_cmd + emf
            if vf > vbus or vf < -vbus:  # the voltage demand will reach the bus
                s = vbus if vf > 0 else -vbus
                va = R * i + emf + lwc * (i_cmd - i)
                r = (va - vf) / (s - vf)
                t_exit = math.log(r) / wc if r > 1.0 else 0.0
                nxt = _SATP if vf > 0 else _SATN
        else:
            vs = vbus if regime == _SATP else (-vbus if regime == _SATN else v_open)
            lam, i_inf = lam_rl, (vs - emf) / R
            den = i - i_inf
            if regime != _OPEN and den != 0.0:  # back into the loop's range?
                i_b = (vs - emf - lwc * i_cmd) / (R - lwc)
                r = (i_b - i_inf) / den
                if 0.0 < r < 1.0:  # strictly: a phase entered at the boundary moves away from it
                    t_exit, nxt = -math.log(r) / lam, _UNSAT
            if abs(i_inf) > imax and den != 0.0:  # running into the current limit?
                c = math.copysign(imax, i_inf)
                r = (c - i_inf) / den
                if 0.0 < r <= 1.0:
                    t = -math.log(r) / lam
                    if t < t_exit:
                        t_exit, nxt = t, _CLAMP
        if it == 5:  # safety against round-off ping-pong: finish in the present regime
            t_exit = math.inf
        h = t_exit if t_exit < t_left else t_left
        e = math.exp(-lam * h)
        seg = i_inf * h + (i - i_inf) * (1.0 - e) / lam
        int_i += seg
        if regime == _UNSAT:
            int_v += (R - lwc) * seg + (emf + lwc * i_cmd) * h
        else:
            int_v += vs * h
            dint -= (h - (1.0 - e) / lam) / R
        i = i_inf + (i - i_inf) * e
        if t_exit <= t_left:
            regime = nxt
            t_left -= h
            if nxt == _CLAMP:
                i = c
        else:
            t_left = 0.0
    i = min(max(i, -imax), imax)
    avg = min(max(int_i / dt, -imax), imax)
    return i, avg, int_v / dt, dint / dt


def drive_current(i0, i_cmd, emf, dt, resistance, inductance, bandwidth, bus_voltage, current_limit,
                  current_mode: bool = True):
    """Integrate the motor current exactly over ``dt`` (s) with the command and the speed frozen.

    L di/dt = V - R i - emf, with the amplifier law of the module docstring (``current_mode``: the
    current loop of bandwidth ``bandwidth`` (rad/s) with back-EMF compensation, saturated at
    +-``bus_voltage``; else the open-loop voltage V = clip(R i_cmd, +-bus)), and |i| <=
    ``current_limit`` (the limiter holds the current at the limit when the bus voltage and the
    back-EMF push it beyond). The solution is piecewise exponential; the switching times between
    the regimes (loop, bus-saturated, current-limited) are solved in closed form. Inputs are arrays
    (one entry per motor) or floats: ``i0`` current (A), ``i_cmd`` current command (A; within the
    limit in current mode, the unclipped demand in voltage mode), ``emf`` back-EMF Kb N omega (V);
    ``resistance`` (ohm), ``inductance`` (H), ``current_limit`` (A) per motor or scalars.

    Returns arrays (i_end, i_avg, v_avg, di_avg_demf): current at the end of the step (A), its
    average over the step (A), the average voltage (V), and d i_avg / d emf (A/V; from the
    bus-saturated phases, holding the switching times: the back-EMF's damping for the implicit step).
    """
    i0, i_cmd, emf, R, L, wc, vbus, imax = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (i0, i_cmd, emf, resistance, inductance, bandwidth,
                                                bus_voltage, current_limit)))
    shape = i0.shape
    out = np.empty((4,) + (int(np.prod(shape)),))
    for n, args in enumerate(zip(i0.ravel().tolist(), i_cmd.ravel().tolist(), emf.ravel().tolist(),
                                 R.ravel().tolist(), L.ravel().tolist(), wc.ravel().tolist(),
                                 vbus.ravel().tolist(), imax.ravel().tolist())):
        i, ic, em, r, ll, w, vb, im = args
        out[:, n] = _drive_one(i, ic, em, dt, r, ll, w, vb, im, current_mode)
    return tuple(o.reshape(shape) if shape else o[0] for o in out)


class SeaActuators:
    """The ATRIAS actuators: four series-elastic leg actuators and two abduction motors, with motor
    electrics, amplifiers (current loop, bus voltage, current limit) and gearbox friction.

    ``robot``: from :func:`atrias_pin.model.load_robot`; ``params``: :class:`ActuatorParams`
    (default: ``load_actuator_params("paper", torque_limit)``); ``torque_limit``: a torque-limit
    preset name, used when ``params`` is None.

    Actuator state (``PlantState.actuator``): ``current`` (A), ``voltage`` (V, the average over the
    last plant step), ``current_command`` (A) and ``motor_torque`` (N m at the joint), per actuator
    in ACTUATORS order.
    """

    compiled_kind = "sea"  # the compiled backend runs this exact class in C++

    name = "sea"

    def __init__(self, robot: Robot, params: ActuatorParams | None = None,
                 torque_limit: str = DEFAULT_TORQUE_LIMIT):
        self.robot = robot
        self.params = params if params is not None else load_actuator_params("paper", torque_limit)
        p = self.params
        nv = robot.model.nv
        self.nv = nv
        rot = [SEA_ACTUATORS[a][0] for a in SEA_NAMES]
        seg = [SEA_ACTUATORS[a][1] for a in SEA_NAMES]
        abd = [f"{a.split('_')[0]}_hip_abduction" for a in ACTUATORS[4:]]
        gears = [(j, p.sagittal_gear_ratio) for j in rot] + [(j, p.abduction_gear_ratio) for j in abd]
        for joint, gear in gears:
            tr = robot.transmissions.get(joint)
            if tr is None or abs(tr.reduction - gear) > 1e-9 * gear:
                raise ActuatorParameterError(
                    f"gear ratio of {joint}: the robot's URDF says "
                    f"{None if tr is None else tr.reduction}, the actuator parameters {gear}: they "
                    "must agree")
        self.rotor_v = np.array([robot.v_index[j] for j in rot])
        self.rotor_q = np.array([robot.q_index[j] for j in rot])
        self.segment_v = np.array([robot.v_index[j] for j in seg])
        self.segment_q = np.array([robot.q_index[j] for j in seg])
        self.out_v = np.concatenate([self.rotor_v, [robot.v_index[j] for j in abd]])
        self.out_q = np.concatenate([self.rotor_q, [robot.q_index[j] for j in abd]])
        sm, am = p.sagittal_motor, p.abduction_motor

        def per(a, b):
            return np.array([a] * 4 + [b] * 2, dtype=float)

        self.R = per(sm.resistance, am.resistance)
        self.L = per(sm.inductance, am.inductance)
        self.torque_per_amp = per(p.sagittal_torque_per_amp, p.abduction_torque_per_amp)
        self.emf_per_speed = per(sm.back_emf_constant * p.sagittal_gear_ratio,
                                 am.back_emf_constant * p.abduction_gear_ratio)
        self.current_limit = per(p.limit.sagittal_current, p.limit.abduction_current)
        self._R, self._L, self._imax = self.R.tolist(), self.L.tolist(), self.current_limit.tolist()
        f = p.friction
        self._friction = (f.breakaway_torque, f.coulomb_torque, f.viscous, f.stribeck_speed, f.linear_speed)
        self.bandwidth = 2 * math.pi * p.amplifier.current_bandwidth_hz
        self.bus = p.amplifier.bus_voltage
        self.current_mode = p.amplifier.mode == "current"
        self.k = p.sea.vector()
        self.b = p.sea.damping
        K = np.zeros((nv, nv))
        D = np.zeros((nv, nv))
        for r, s, k in zip(self.rotor_v, self.segment_v, self.k):
            for M, c in ((K, k), (D, self.b)):
                M[s, s] -= c
                M[s, r] += c
                M[r, r] -= c
                M[r, s] += c
        self.K = K
        self.D0 = D
        self._pending = None

    # ------------------------------------------------------------------ plant interface
    def initial_state(self, q_full: np.ndarray) -> dict:
        """Zero currents and voltages (the springs' deflection is in q: the motor coordinates)."""
        z = np.zeros(len(ACTUATORS))
        return {"current": z.copy(), "voltage": z.copy(), "current_command": z.copy(),
                "motor_torque": z.copy()}

    def current_command(self, command: Command) -> np.ndarray:
        """Amplifier current commands (A): clip(tau_cmd / (Kt N eta), +-I_max)."""
        return np.clip(command.torques / self.torque_per_amp, -self.current_limit, self.current_limit)

    def _drive(self, state: dict, command: Command, v: np.ndarray, dt: float):
        i_cmd = self.current_command(command)
        # voltage mode: the static inverse model turns the (unclipped) demand into a voltage; the
        # current limiter then clamps the current
        demand = i_cmd if self.current_mode else command.torques / self.torque_per_amp
        emf = (self.emf_per_speed * v[self.out_v]).tolist()
        cm, wc, bus = self.current_mode, self.bandwidth, self.bus
        res = [_drive_one(i, ic, e, dt, r, ll, wc, bus, im, cm) for i, ic, e, r, ll, im in
               zip(state["current"].tolist(), demand.tolist(), emf, self._R, self._L, self._imax)]
        i_end, i_avg, v_avg, di = (np.array(x) for x in zip(*res))
        return i_cmd, i_end, i_avg, v_avg, di

    def spring_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Leaf-spring torques k (theta_m - theta_l) + b (rates) (N m), SEA_NAMES order."""
        return (self.k * (q[self.rotor_q] - q[self.segment_q])
                + self.b * (v[self.rotor_v] - v[self.segment_v]))

    def spring_energy(self, q: np.ndarray) -> float:
        """Elastic energy stored in the four leaf springs, sum k (theta_m - theta_l)^2 / 2 (J); the
        plant's ``energy`` is the multibody energy only."""
        d = q[self.rotor_q] - q[self.segment_q]
        return float(0.5 * np.sum(self.k * d * d))

    def forces(self, state: dict, command: Command, q: np.ndarray, v: np.ndarray, dt: float):
        """Joint torques (nv), K = d tau / d q (nv x nv, the springs) and D = d tau / d v (springs,
        friction, back-EMF under bus saturation). A non-finite command raises :class:`PlantError`
        (the runner records the run as diverged)."""
        if not np.all(np.isfinite(command.torques)):
            bad = [a for a, t in zip(ACTUATORS, command.torques) if not math.isfinite(t)]
            raise PlantError(f"actuator command not finite for {', '.join(bad)}: the amplifiers cannot "
                             f"follow it")
        i_cmd, i_end, i_avg, v_avg, di = self._drive(state, command, v, dt)
        self._pending = (id(state), i_cmd, i_end, i_avg, v_avg)
        tau = np.zeros(self.nv)
        ts = self.spring_torques(q, v)
        tau[self.segment_v] += ts
        tau[self.rotor_v] -= ts
        tau[self.out_v] += self.torque_per_amp * i_avg
        tf, dtf = self._friction_torques(v[self.rotor_v].tolist())
        tau[self.rotor_v] += tf
        D = self.D0.copy()
        D[self.rotor_v, self.rotor_v] += dtf
        D[self.out_v, self.out_v] += self.torque_per_amp * di * self.emf_per_speed
        return tau, self.K.copy(), D

    def _friction_torques(self, speeds):
        """:meth:`FrictionParams.torque` on plain floats (the four rotors)."""
        brk, cou, visc, ws, wl = self._friction
        tau, dtau = [], []
        for w in speeds:
            e = math.exp(-abs(w) / ws)
            level = cou + (brk - cou) * e
            th = math.tanh(w / wl)
            dlevel = -(brk - cou) * e * (1.0 if w > 0 else -1.0 if w < 0 else 0.0) / ws
            tau.append(-(level * th + visc * w))
            dtau.append(-(dlevel * th + level * (1.0 - th * th) / wl + visc))
        return np.array(tau), np.array(dtau)

    def advance(self, state: dict, command: Command, q: np.ndarray, v: np.ndarray, dt: float) -> None:
        """Commit the step's end current (the same exact solution ``forces`` used)."""
        pend = self._pending
        if pend is not None and pend[0] == id(state):
            _, i_cmd, i_end, i_avg, v_avg = pend
        else:
            i_cmd, i_end, i_avg, v_avg, _ = self._drive(state, command, v, dt)
        self._pending = None
        state["current"][:] = i_end
        state["voltage"][:] = v_avg
        state["current_command"][:] = i_cmd
        state["motor_torque"][:] = self.torque_per_amp * i_avg

    def signals(self, state: dict, command: Command, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Log columns per actuator: ``tau`` (commanded, N m), ``current`` (A), ``voltage`` (V),
        ``motor_torque`` (Kt N eta i, N m), ``spring_torque`` (N m; NaN for abduction),
        ``motor_angle`` (rad) and ``motor_speed`` (rad/s) at the gear output."""
        ts = self.spring_torques(q, v)
        out = {}
        cur, volt = state["current"], state["voltage"]
        ang, spd = q[self.out_q], v[self.out_v]
        for n, a in enumerate(ACTUATORS):
            out[f"tau.{a}"] = float(command.torques[n])
            out[f"current.{a}"] = float(cur[n])
            out[f"voltage.{a}"] = float(volt[n])
            out[f"motor_torque.{a}"] = float(self.torque_per_amp[n] * cur[n])
            out[f"spring_torque.{a}"] = float(ts[n]) if n < 4 else float("nan")
            out[f"motor_angle.{a}"] = float(ang[n])
            out[f"motor_speed.{a}"] = float(spd[n])
        return out

    def to_dict(self) -> dict:
        """The parameters (for run metadata)."""
        return {"mode": self.name, **self.params.to_dict()}


class IdealSources(IdealActuators):
    """Ideal torque sources on the segments and abduction joints (the paper's layer 2), logging the
    same columns as :class:`SeaActuators`: ``spring_torque`` is the source torque on the segment,
    ``motor_angle`` / ``motor_speed`` the driven joint's, ``current`` and ``voltage`` what a motor
    rigidly geared to that joint would need (tau / (Kt N eta) and R i + Kb N omega; no limits), and
    ``motor_torque`` the applied torque."""

    compiled_kind = "ideal"  # the compiled backend runs this exact class in C++

    name = "ideal"

    def __init__(self, robot: Robot, params: ActuatorParams | None = None):
        super().__init__(robot)
        self.params = params if params is not None else load_actuator_params("paper")
        p = self.params
        seg = [SEA_ACTUATORS[a][1] for a in SEA_NAMES] + \
              [f"{a.split('_')[0]}_hip_abduction" for a in ACTUATORS[4:]]
        self.joint_q = np.array([robot.q_index[j] for j in seg])
        self.joint_v = np.array([robot.v_index[j] for j in seg])
        sm, am = p.sagittal_motor, p.abduction_motor
        self.torque_per_amp = np.array([p.sagittal_torque_per_amp] * 4 + [p.abduction_torque_per_amp] * 2)
        self.R = np.array([sm.resistance] * 4 + [am.resistance] * 2)
        self.emf_per_speed = np.array([sm.back_emf_constant * p.sagittal_gear_ratio] * 4
                                      + [am.back_emf_constant * p.abduction_gear_ratio] * 2)

    def signals(self, state: dict, command: Command, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        tau = command.torques
        cur = tau / self.torque_per_amp
        volt = self.R * cur + self.emf_per_speed * v[self.joint_v]
        out = {}
        for n, a in enumerate(ACTUATORS):
            out[f"tau.{a}"] = float(tau[n])
            out[f"current.{a}"] = float(cur[n])
            out[f"voltage.{a}"] = float(volt[n])
            out[f"motor_torque.{a}"] = float(tau[n])
            out[f"spring_torque.{a}"] = float(tau[n]) if n < 4 else float("nan")
            out[f"motor_angle.{a}"] = float(q[self.joint_q[n]])
            out[f"motor_speed.{a}"] = float(v[self.joint_v[n]])
        return out

    def to_dict(self) -> dict:
        return {"mode": self.name}


def make_actuators(robot: Robot, mode: str = "sea", torque_limit: str = DEFAULT_TORQUE_LIMIT,
                   preset: str = "paper", params: ActuatorParams | None = None):
    """The actuator model of a run: ``mode`` ``"sea"`` (:class:`SeaActuators` with the
    ``torque_limit`` preset) or ``"ideal"`` (:class:`IdealSources`, no limits); parameters from the
    ``[actuators]`` tables of ``preset`` unless ``params`` is given."""
    if mode not in ACTUATOR_MODES:
        raise ActuatorModeError(f"actuators = {mode!r}: unknown mode; allowed: {list(ACTUATOR_MODES)}")
    if params is None:
        params = load_actuator_params(preset, torque_limit)
    return SeaActuators(robot, params) if mode == "sea" else IdealSources(robot, params)


__all__ = ["ACTUATOR_MODES", "ActuatorModeError", "SeaActuators", "IdealSources", "make_actuators",
           "drive_current"]
