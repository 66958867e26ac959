"""Compliant ground with stick-slip friction at a point foot (Geyer-lab form, sheet section 5).

The law acts at the contact point: the lowest point of the foot sphere, with the velocity of the
foot's material point there (rotation included).

Normal force for penetration d >= 0 (rate ddot):  F_n = k_n d (1 + ddot / v_max), clipped at 0
(the ground never pulls). Tangential (horizontal, world x and y):

* stick: a spring anchored where the foot touched down (or re-stuck), per axis
  F_t = -k_t D (1 + sgn(D) Ddot / v_max_t), D the displacement from the anchor;
* stick -> slip when |F_t| > mu_stick F_n; slip: F_t = -mu_slide F_n v_t / |v_t|;
* slip -> stick when |v_t| < v_limit, the anchor re-set at the current point.

Each evaluation also returns the force's derivatives with respect to the foot position and velocity,
which the integrator uses to treat the ground implicitly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import GroundParams

NONE, STICK, SLIP = "none", "stick", "slip"


@dataclass
class FootContact:
    """Contact state of one foot: ``mode`` (none/stick/slip) and the stiction ``anchor`` (x, y)."""

    mode: str = NONE
    anchor: np.ndarray | None = None


@dataclass(frozen=True)
class ContactForce:
    """Force on the foot (N, world), its Jacobians dF/dp and dF/dv (3x3), penetration (m)."""

    force: np.ndarray
    dF_dp: np.ndarray
    dF_dv: np.ndarray
    penetration: float


_ZERO3 = np.zeros(3)
_ZERO33 = np.zeros((3, 3))


def evaluate_contact(params: GroundParams, state: FootContact, point: np.ndarray,
                     velocity: np.ndarray, ground_height: float) -> ContactForce:
    """Contact force at a foot's contact point; updates ``state`` (mode transitions, anchor).

    ``point``: world position (m) of the contact point (the lowest point of the foot sphere);
    ``velocity``: the world velocity (m/s) of the foot's *material* point there (for a rolling
    sphere its tangential part is the slip velocity, not the centre's velocity);
    ``ground_height``: the terrain height under it (m). The stiction displacement is ``point``
    minus ``state.anchor``; the plant moves the anchor with the rolling between evaluations.
    """
    p, v = point, velocity
    d = ground_height - p[2]
    if d <= 0.0:
        state.mode, state.anchor = NONE, None
        return ContactForce(_ZERO3, _ZERO33, _ZERO33, float(d))
    kn, vmax = params.normal_stiffness, params.normal_vmax
    ddot = -v[2]
    fn = kn * d * (1.0 + ddot / vmax)
    dfn_dpz = dfn_dvz = 0.0
    if fn <= 0.0:
        fn = 0.0
    else:
        dfn_dpz = -kn * (1.0 + ddot / vmax)
        dfn_dvz = -kn * d / vmax
    force = np.array([0.0, 0.0, fn])
    dF_dp = np.zeros((3, 3))
    dF_dv = np.zeros((3, 3))
    dF_dp[2, 2] = dfn_dpz
    dF_dv[2, 2] = dfn_dvz
    vt = v[:2]
    if state.mode == NONE:
        state.mode, state.anchor = STICK, p[:2].copy()
    elif state.mode == SLIP and np.hypot(vt[0], vt[1]) < params.v_limit:
        state.mode, state.anchor = STICK, p[:2].copy()
    if state.mode == STICK:
        kt, vt_max = params.tangential_stiffness, params.tangential_vmax
        disp = p[:2] - state.anchor
        ft = -kt * disp - kt * np.abs(disp) * vt / vt_max
        if np.hypot(ft[0], ft[1]) > params.mu_stick * fn:
            state.mode = SLIP
        else:
            force[:2] = ft
            dF_dp[0, 0] = -kt - kt * np.sign(disp[0]) * vt[0] / vt_max
            dF_dp[1, 1] = -kt - kt * np.sign(disp[1]) * vt[1] / vt_max
            dF_dv[0, 0] = -kt * abs(disp[0]) / vt_max
            dF_dv[1, 1] = -kt * abs(disp[1]) / vt_max
    if state.mode == SLIP:
        speed = np.hypot(vt[0], vt[1])
        reg = max(speed, 0.5 * params.v_limit)  # regularised near zero (the slip->stick switch is at v_limit)
        direction = vt / reg
        mu = params.mu_slide
        force[:2] = -mu * fn * direction
        dF_dv[:2, :2] = -mu * fn * (np.eye(2) - np.outer(direction, direction)) / reg
        dF_dv[:2, 2] = -mu * direction * dfn_dvz
        dF_dp[:2, 2] = -mu * direction * dfn_dpz
    return ContactForce(force, dF_dp, dF_dv, float(d))
