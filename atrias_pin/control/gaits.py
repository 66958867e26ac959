"""A spring-mass gait (layer 1, :func:`atrias_pin.smm.gait`) as the running controller's targets.

:func:`gait_control_params` sets what the paper's controller takes from its SMM (section III-B-2): the
system energy E_sys and the point mass and gravity of its take-off estimate (III-D-2), the virtual
spring's rest length l0 and stiffness k0 (eqs. 1-2), the apex and speed a run from rest speeds up to,
and where the energy's height is measured from: the floor for a ``"conserved"`` gait (a world-frame
target, as the authors' controller measures it), the take-off foot's ground for a ``"ground"`` gait
(the target above the ground of the last stance). The gait's policy is passed to the controller as
its ``policy``; a policy family picks its member at each take-off (:class:`RunningController`). A gait
file's optional ``[control]`` table (``[control.<table>]`` of the controller's parameters) is applied
last: the fig10 gait sets its controller rules there (docs/control.md, "The fig10 gait").
"""

from __future__ import annotations

import math

import numpy as np

from .params import ControlParams

__all__ = ["gait_control_params", "stance_energy_integral"]


def gait_control_params(params: ControlParams, gait) -> ControlParams:
    """``params`` with the gait's E_sys (J), mass (kg), gravity (m/s^2), l0 (m), k0 (N/m), running
    apex (m) and speed (m/s), and the energy height reference of its energy reference."""
    p = gait.params
    out = params.with_(
        energy={"target_energy": float(gait.system_energy), "mass": float(p.mass), "gravity": float(p.gravity),
                "height_reference": "world" if gait.energy_reference == "conserved" else "takeoff_foot"},
        stance={"rest_length": float(p.rest_length), "stiffness": float(p.stiffness)},
        start={"running_speed": float(gait.apex_speed), "running_apex_height": float(gait.apex_height)},
    )
    control = getattr(gait, "control", None) or {}
    return out.with_(**control) if control else out


def stance_energy_integral(gait, steps: int = 4001) -> float:
    """I = int (l0 - l) ldot^2 dt (m^3/s) over the gait's own SMM stance: from its target apex, the
    policy's touchdown on flat ground, then the conserved spring-mass stance to l = l0.

    Eq. (2), k = k0 + c dE ldot, changes a stance's energy by c dE I to first order (the extra spring
    power is c dE (l0 - l) ldot^2), so c = 1 / I makes eq. (2)'s loop gain per stance one: the stance
    returns the error it is given (at the fig10 gait I = 0.0436, c = 22.9; at fig9 I = 0.0108, where
    the preset's c = 150 is a gain of 1.6). A policy family's member at the target apex is used."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    P = gait.params
    m, k, l0, g = P.mass, P.stiffness, P.rest_length, P.gravity
    y0, v0, policy = gait.apex_height, gait.apex_speed, gait.policy

    def height_over_ground(t):  # foot height at alpha*(t) while the body falls from the apex
        return y0 - 0.5 * g * t * t - l0 * math.sin(float(policy(t)))

    ts = np.linspace(0.0, math.sqrt(2.0 * y0 / g), 2001)
    i = next(j for j, t in enumerate(ts) if height_over_ground(t) <= 0.0)
    t_td = brentq(height_over_ground, ts[i - 1], ts[i])
    a = float(policy(t_td))

    def rhs(_, s):
        x, y, vx, vy = s
        length = math.hypot(x, y)
        f = k * (l0 - length) / (m * length)
        return [vx, vy, f * x, f * y - g]

    def lift_off(_, s):
        return math.hypot(s[0], s[1]) - l0 - 1e-9

    lift_off.terminal, lift_off.direction = True, 1
    sol = solve_ivp(rhs, (0.0, 2.0), [-l0 * math.cos(a), l0 * math.sin(a), v0, -g * t_td], events=lift_off,
                    max_step=1e-4, rtol=1e-10, atol=1e-12, dense_output=True)
    t = np.linspace(0.0, sol.t[-1], steps)
    x, y, vx, vy = sol.sol(t)
    length = np.hypot(x, y)
    rate = (x * vx + y * vy) / length
    f = (l0 - length) * rate ** 2
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))
