"""Torque control of the series-elastic actuators (paper III-C1, eq. (5), Fig. 5; sheet 7g, 3).

Per SEA (the four sagittal actuators, ACTUATORS order), with the measured spring torque
tau_m = k_sea (theta_motor - theta_segment) from the encoders:

    u = tau* + kp(|tau|) (tau* - tau_m) + kd(|tau|) (dtau* - dtau_m)
        + K_ff I_m thetadd_load + a tanh(k thetadot_motor)

* gains scheduled on |tau|, the desired torque tau* (``schedule_on = "desired"``, the preset's: the
  touchdown impact does not switch them on) or the measured tau_m (``"measured"``, eq. (5) as
  printed): kp = kp_max / (1 + exp(tau_th - |tau|)), kd = kd_min + (kd_max - kd_min) times the same
  logistic (``schedule = "logistic"``, tau_th = 80 N m); or COMMON-0315's linear lookup over |tau|
  (``"table"``: nodes [0, 65, 350, 700] N m, kp [0.3, 0.3, 6, 6], kd [0.0025, 0.0025, 0.1, 0.1] s);
* dtau_m: backward difference of tau_m, low-passed at ``torque_rate_cutoff_hz`` (the preset's 60 Hz,
  actuator_control_params after 2015-06; 20 Hz in the 2015-03 code); dtau*: the caller's, or the
  same filtered difference of tau*;
* feed-forward K_ff I_m thetadd_load: the motor's reflected inertia (3.75 kg m^2) times the
  *desired* load (segment) acceleration given by the caller (eq. (4)'s accelerations in stance, the
  trajectory's in swing): the motor has to follow the load. Fig. 5 does not say whether the load
  acceleration is measured or desired; fed back from the encoders it is a positive feedback of gain
  I_m / J_segment ~ 25 on the spring torque (the segment's acceleration is the spring torque over
  its ~0.15 kg m^2), and it drove the loop on the standing robot to its torque limit in our tests
  even without sensor noise. The CTRL-0315 loop has no such term at all (its k_ff = 1 multiplies
  tau_des), which is the same as passing no acceleration;
* Coulomb friction compensation a tanh(k thetadot_motor) (COMMON-0315's active loop; the offset b
  of the sheet belongs to the swing position loop);
* the 27 Hz notch on the command while unloaded (|tau_m| < tau_th; COMMON-0315 switches at 65 N m):
  the notch runs every tick so that its state is ready when the leg unloads;
* saturation at the run's torque limit.

The output is the joint-side motor torque of the :class:`~atrias_pin.interface.Command` (the SEA
plant's amplifiers turn it into a current).

Backends (``$ATRIAS_CONTROL_BACKEND``, as the other controller kernels): with the compiled core
built, :meth:`SeaTorqueLoop.step` runs in its ``SeaLoopCore`` (a line-by-line port of
:meth:`SeaTorqueLoop._step_python`, which stays the reference; the two agree to round-off,
tests/test_control_sea.py); ``python`` runs the reference.
"""

from __future__ import annotations

import math

import numpy as np

from ._compiled import compiled_control_class, four
from .filters import LowPass, Notch
from .params import SEA_ACTUATOR_NAMES, ControlParams, load_control_params


class SeaTorqueLoop:
    """Eq. (5) for the four SEAs. ``params``: :class:`ControlParams` (tables ``sea``, ``filters``,
    ``timing``); ``torque_limit`` (N m): the output saturation (default
    ``control.distribution.torque_limit``).

    :meth:`step` once per tick with the desired spring torques (N m), the measured spring torques
    and the motor velocities (rad/s), and optionally the desired load accelerations (rad/s^2), all
    in SEA order (left_front, left_back, right_front, right_back); returns the motor torque commands
    (N m). Per-tick signals in ``last``.

    With the compiled kernel (:attr:`backend` ``"compiled"``) the loop's state (the previous
    torques, the rate filters, the notch) lives in the core; ``previous``, ``rate_measured``,
    ``rate_desired`` and ``notch`` are then those of the Python reference, unused.
    """

    def __init__(self, params: ControlParams | None = None, torque_limit: float | None = None):
        self.params = params if params is not None else load_control_params()
        p = self.params
        self.sp = p.sea
        dt = p.timing.control_dt
        self.dt = dt
        self.torque_limit = float(torque_limit if torque_limit is not None else p.distribution.torque_limit)
        sp = self.sp
        self.a = np.array([sp.friction_coulomb[n] for n in SEA_ACTUATOR_NAMES])
        self.k = np.array([sp.friction_sensitivity[n] for n in SEA_ACTUATOR_NAMES])
        f = p.filters
        self.rate_measured = LowPass(f.torque_rate_cutoff_hz, dt)
        self.rate_desired = LowPass(f.torque_rate_cutoff_hz, dt)
        self.notch = Notch(f.notch_hz, dt, f.notch_zeta)
        self._nodes = np.array(sp.table_torques)
        self._kp_table, self._kd_table = np.array(sp.table_kp), np.array(sp.table_kd)
        self.previous = None
        self._last: dict[str, np.ndarray] = {}
        self._last_raw: np.ndarray | None = None  # the compiled kernel's last output, unpacked on demand
        cls = compiled_control_class("SeaLoopCore")
        nt = self.notch
        self._core = None if cls is None else cls(
            dt=dt, torque_limit=self.torque_limit, logistic=sp.schedule == "logistic",
            schedule_measured=sp.schedule_on == "measured", torque_threshold=sp.torque_threshold,
            kp_max=sp.kp_max, kd_min=sp.kd_min, kd_max=sp.kd_max, nodes=list(sp.table_torques),
            table_kp=list(sp.table_kp), table_kd=list(sp.table_kd),
            feedforward=sp.feedforward_gain * sp.motor_inertia, friction_a=self.a.tolist(),
            friction_k=self.k.tolist(), notch_when_unloaded=bool(sp.notch_when_unloaded),
            rate=self.rate_measured._coef, notch=(*nt.b, nt.a[1], nt.a[2]))
        if self._core is not None:
            self._layout, self._out_size = tuple(cls.layout), cls.out_size
            offset = {name: o for name, o, _ in self._layout}["command"]
            self._command = slice(offset, offset + 4)

    @property
    def backend(self) -> str:
        """``"compiled"`` (the core's SeaLoopCore) or ``"python"`` (the reference)."""
        return "compiled" if self._core is not None else "python"

    @property
    def last(self) -> dict[str, np.ndarray]:
        """The last tick's signals: ``kp``, ``kd`` (s), ``rate_measured``, ``rate_desired`` (N m/s),
        ``load_acceleration`` (rad/s^2) and ``command`` (N m), arrays of 4 (SEA order)."""
        raw = self._last_raw
        if raw is not None:  # the compiled kernel's output, by the names of its layout
            self._last = {name: raw[offset:offset + math.prod(shape)] for name, offset, shape in self._layout}
            self._last_raw = None
        return self._last

    def gains(self, measured_torque) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd (s)) scheduled on |tau_m| (N m): eq. (5) or the code's table."""
        m = np.abs(np.asarray(measured_torque, dtype=float))
        sp = self.sp
        if sp.schedule == "logistic":
            # 1 / (1 + exp(tau_th - |tau_m|)); the exponent capped to avoid overflow (e^-700 ~ 0)
            s = 1.0 / (1.0 + np.exp(np.minimum(sp.torque_threshold - m, 700.0)))
            return sp.kp_max * s, sp.kd_min + (sp.kd_max - sp.kd_min) * s
        return (np.interp(m, self._nodes, self._kp_table),
                np.maximum(np.interp(m, self._nodes, self._kd_table), sp.kd_min))

    def reset(self, desired=None, measured=None) -> None:
        """Start with zero rates (filters at rest) and the notch at the first command."""
        z = np.zeros(4)
        des = z if desired is None else four(desired, "desired")
        mea = z if measured is None else four(measured, "measured")
        if self._core is not None:
            self._core.reset(des, mea)
            return
        self.previous = (des.copy(), mea.copy())
        self.rate_measured.reset(z)
        self.rate_desired.reset(z)
        self.notch.reset(des.copy())

    def step(self, desired, measured, motor_velocity, load_acceleration=None,
             desired_rate=None) -> np.ndarray:
        """Motor torque commands (N m) for desired spring torques ``desired`` (N m), measured
        spring torques ``measured`` (N m) and motor velocities (rad/s, for the friction
        compensation); ``load_acceleration``: desired segment accelerations (rad/s^2; None: 0);
        ``desired_rate`` dtau*/dt (N m/s) if known, else estimated. All in SEA order (4 each)."""
        core = self._core
        if core is None:
            return self._step_python(desired, measured, motor_velocity, load_acceleration, desired_rate)
        out = np.empty(self._out_size)
        try:
            core.step(desired, measured, motor_velocity,
                      None if load_acceleration is None else np.asarray(load_acceleration, dtype=float),
                      None if desired_rate is None else np.asarray(desired_rate, dtype=float), out)
        except (TypeError, ValueError):
            # not contiguous float arrays of 4: convert (or say which input is wrong) and retry
            core.step(four(desired, "desired"), four(measured, "measured"),
                      four(motor_velocity, "motor_velocity"),
                      None if load_acceleration is None else four(load_acceleration, "load_acceleration"),
                      None if desired_rate is None else four(desired_rate, "desired_rate"), out)
        self._last_raw = out
        return out[self._command]

    def _step_python(self, desired, measured, motor_velocity, load_acceleration=None,
                     desired_rate=None) -> np.ndarray:
        """:meth:`step` in Python: the reference of the compiled kernel."""
        if self.previous is None:
            self.reset(np.array(desired, dtype=float), np.array(measured, dtype=float))
        des, mea = four(desired, "desired"), four(measured, "measured")
        motor_velocity = four(motor_velocity, "motor_velocity")
        d_prev, m_prev = self.previous
        inv = 1.0 / self.dt
        rate_m = self.rate_measured((mea - m_prev) * inv)
        if desired_rate is None:
            rate_d = self.rate_desired((des - d_prev) * inv)
        else:
            rate_d = four(desired_rate, "desired_rate")
        self.previous = (des.copy(), mea.copy())
        sp = self.sp
        kp, kd = self.gains(mea if sp.schedule_on == "measured" else des)
        u = des + kp * (des - mea) + kd * (rate_d - rate_m) + self.a * np.tanh(self.k * motor_velocity)
        if load_acceleration is None:
            load_acc = np.zeros(4)
        else:
            load_acc = four(load_acceleration, "load_acceleration")
            u = u + sp.feedforward_gain * sp.motor_inertia * load_acc
        notched = self.notch(u)
        out = np.where(np.abs(mea) < sp.torque_threshold, notched, u) if sp.notch_when_unloaded else notched
        out = np.clip(out, -self.torque_limit, self.torque_limit)
        self._last = {"kp": kp, "kd": kd, "rate_measured": rate_m, "rate_desired": rate_d,
                      "load_acceleration": load_acc, "command": out}
        return out


__all__ = ["SeaTorqueLoop"]
