"""A spring-mass gait (layer 1, :func:`atrias_pin.smm.gait`) as the running controller's targets.

:func:`gait_control_params` sets what the paper's controller takes from its SMM (section III-B-2): the
system energy E_sys and the point mass and gravity of its take-off estimate (III-D-2), the virtual
spring's rest length l0 and stiffness k0 (eqs. 1-2), the apex and speed a run from rest speeds up to,
and where the energy's height is measured from: the floor for a ``"conserved"`` gait (a world-frame
target, as the authors' controller measures it), the take-off foot's ground for a ``"ground"`` gait
(the target above the ground of the last stance). The gait's policy is passed to the controller as
its ``policy``; a policy family picks its member at each take-off (:class:`RunningController`).
"""

from __future__ import annotations

from .params import ControlParams

__all__ = ["gait_control_params"]


def gait_control_params(params: ControlParams, gait) -> ControlParams:
    """``params`` with the gait's E_sys (J), mass (kg), gravity (m/s^2), l0 (m), k0 (N/m), running
    apex (m) and speed (m/s), and the energy height reference of its energy reference."""
    p = gait.params
    return params.with_(
        energy={"target_energy": float(gait.system_energy), "mass": float(p.mass), "gravity": float(p.gravity),
                "height_reference": "world" if gait.energy_reference == "conserved" else "takeoff_foot"},
        stance={"rest_length": float(p.rest_length), "stiffness": float(p.stiffness)},
        start={"running_speed": float(gait.apex_speed), "running_apex_height": float(gait.apex_height)},
    )
