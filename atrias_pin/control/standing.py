"""A standing controller in leg coordinates (leg force, hip torque), from the encoders only."""

from __future__ import annotations

import numpy as np

from ..interface import ACTUATORS, ENCODER_CHANNELS, Command, Measurement
from ..model.fourbar import leg_length_and_angle, segment_torques
from .filters import VelocityEstimator

_IDX = {n: i for i, n in enumerate(ENCODER_CHANNELS)}


class StandingController:
    """Stand on both legs: hold the hip over the planted feet and the trunk upright.

    With point feet and the boom, the feet and the hip form a triangle: the two leg *lengths* fix
    the hip's position, and the sum of the two hip torques is what holds the trunk pitch. So, per leg:

    * axial force F = kp_leg (L* - L) - kd_leg Ldot + weight share (``leg_length`` L* in m);
    * hip torque tau_H = (kp_pitch theta + kd_pitch thetadot) / 2 (it reacts on the torso) plus a
      PD on the difference of the two leg angles towards ``leg_angles`` (keeps the stance split);
    * abduction: PD to 0 (gains of the authors' lateral controller, 1000 / 56.6);
    * with series-elastic actuators, ``spring_damping`` (N m s/rad) > 0 adds -c (dtheta_motor -
      dtheta_segment) to each sagittal command, damping the rotor's ring against its leaf spring
      (5.4 Hz, damping ratio 0.003 on its own); 0 (the default) for ideal torque sources, whose
      motor encoders read free rotors.

    The segment torques follow from tau_f/b = tau_H/2 +- F l_s sin(rho/2) (paper III-B1). Velocities
    come from the encoders (backward difference, 100 Hz two-pole filter). The command is a joint
    torque, so the controller drives ideal and SEA actuators alike.
    """

    name = "standing"

    def __init__(self, control_dt: float = 1e-3, leg_length: float = 0.9,
                 leg_angles: dict | None = None, kp_leg: float = 2.0e4, kd_leg: float = 300.0,
                 weight: float = 360.0, kp_pitch: float = 1500.0, kd_pitch: float = 150.0,
                 kp_split: float = 200.0, kd_split: float = 40.0, kp_abduction: float = 1000.0,
                 kd_abduction: float = 56.6, segment_length: float = 0.5,
                 spring_damping: float = 0.0):
        for n, v in (("control_dt", control_dt), ("leg_length", leg_length), ("kp_leg", kp_leg),
                     ("kd_leg", kd_leg), ("kp_pitch", kp_pitch), ("kd_pitch", kd_pitch),
                     ("kp_split", kp_split), ("kd_split", kd_split), ("kp_abduction", kp_abduction),
                     ("kd_abduction", kd_abduction), ("segment_length", segment_length)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{n} = {v!r}: must be finite and > 0")
        if not (np.isfinite(spring_damping) and spring_damping >= 0):
            raise ValueError(f"spring_damping = {spring_damping!r}: must be finite and >= 0 (N m s/rad)")
        if not (np.isfinite(weight) and weight >= 0):
            raise ValueError(f"weight = {weight!r}: must be finite and >= 0 (N)")
        from ..model.wholebody import STANDING_LEG_ANGLES

        angles = STANDING_LEG_ANGLES if leg_angles is None else leg_angles
        self.leg_length = leg_length
        self.split = float(angles["left"] - angles["right"])
        self.weight = weight
        self.gains = dict(kp_leg=kp_leg, kd_leg=kd_leg, kp_pitch=kp_pitch, kd_pitch=kd_pitch,
                          kp_split=kp_split, kd_split=kd_split, kp_abduction=kp_abduction,
                          kd_abduction=kd_abduction)
        self.ls = segment_length
        self.spring_damping = spring_damping
        self.dt = control_dt
        self._vel = VelocityEstimator(control_dt)
        self._signals: dict[str, float] = {}

    def reset(self, measurement: Measurement) -> None:
        self._vel.reset(measurement.positions)

    def step(self, measurement: Measurement) -> Command:
        g = self.gains
        pos = measurement.positions
        vel = self._vel(pos)
        legs = {}
        for side in ("left", "right"):
            tf, tb = pos[_IDX[f"{side}_thigh_front"]], pos[_IDX[f"{side}_thigh_back"]]
            dtf, dtb = vel[_IDX[f"{side}_thigh_front"]], vel[_IDX[f"{side}_thigh_back"]]
            L, phi = leg_length_and_angle(tf, tb, self.ls)
            Ldot = -self.ls * np.sin((tb - tf) / 2) * (dtb - dtf)
            legs[side] = (tf, tb, float(L), float(phi), float(Ldot), 0.5 * (dtf + dtb))
        theta, dtheta = pos[_IDX["torso_pitch"]], vel[_IDX["torso_pitch"]]
        pitch_torque = g["kp_pitch"] * theta + g["kd_pitch"] * dtheta
        split_err = (legs["left"][3] - legs["right"][3]) - self.split
        split_rate = legs["left"][5] - legs["right"][5]
        squeeze = g["kp_split"] * split_err + g["kd_split"] * split_rate
        torques = {}
        for side, sgn in (("left", -1.0), ("right", 1.0)):
            tf, tb, L, phi, Ldot, _ = legs[side]
            force = g["kp_leg"] * (self.leg_length - L) - g["kd_leg"] * Ldot + 0.5 * self.weight
            hip = 0.5 * pitch_torque + 0.5 * sgn * squeeze
            t_front, t_back = segment_torques(force, hip, tf, tb, self.ls)
            if self.spring_damping:  # damp the rotor against its leaf spring (SEA actuators)
                for part in ("front", "back"):
                    rate = vel[_IDX[f"{side}_motor_{part}"]] - vel[_IDX[f"{side}_thigh_{part}"]]
                    if part == "front":
                        t_front -= self.spring_damping * rate
                    else:
                        t_back -= self.spring_damping * rate
            torques[f"{side}_front"], torques[f"{side}_back"] = float(t_front), float(t_back)
            self._signals[f"{side}.leg_force"] = float(force)
            self._signals[f"{side}.leg_length"] = L
        for side in ("left", "right"):
            a = _IDX[f"{side}_hip_abduction"]
            torques[f"{side}_abduction"] = -g["kp_abduction"] * pos[a] - g["kd_abduction"] * vel[a]
        return Command(np.array([torques[a] for a in ACTUATORS]))

    def signals(self) -> dict[str, float]:
        return dict(self._signals)
