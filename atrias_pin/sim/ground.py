"""Compliant ground with stick-slip friction at a point foot (Geyer-lab form, sheet section 5).

The law acts at the contact point: the lowest point of the foot sphere, with the velocity of the
foot's material point there (rotation included).

Normal force for penetration d >= 0 (rate ddot):  F_n = k_n d (1 + ddot / v_max), clipped at 0
(the ground never pulls). Tangential (horizontal, world x and y):

* stick: a spring anchored where the foot touched down (or re-stuck), per axis
  F_t = -k_t D (1 + sgn(D) Ddot / v_max_t), D the displacement from the anchor;
* stick -> slip when |F_t| > mu_stick F_n (F_n > 0); slip: F_t = -mu_slide F_n v_t / |v_t|;
* slip -> stick when |v_t| < v_limit, the anchor re-set at the current point.

While the normal force is clipped at zero (the foot rising faster than v_max inside the ground, or
not touching) no tangential force acts and the stick/slip state is kept: a zero normal force does
not count as "the stiction force exceeds mu_stick F_n" (with F_n > 0 the law is the sheet's).

:func:`contact_force` is the law at one state (no transitions; the plant's step decides them
consistently within the step, see atrias_pin/sim/plant.py); :func:`evaluate_contact` applies it
with the transitions of the continuous-time law, for a foot driven along a given path. Each
evaluation also returns the force's derivatives with respect to the foot position and velocity,
which the integrator uses to treat the ground implicitly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import GroundParams


#: Newton iterations of the plant's contact solve at most, and its tolerance (relative change of a
#: foot's force between the linearised prediction and the law at the new iterate); used by the
#: Python plant (:mod:`atrias_pin.sim.plant`) and sent to its compiled port
_NEWTON_ITERATIONS = 12
_NEWTON_TOL = 1e-6

#: Contact transients: a step is split so that a foot on the ground moves at most REFINE_LENGTH (m)
#: per substep, into at most REFINE_MAX substeps (:func:`atrias_pin.sim.plant.contact_substeps`)
REFINE_LENGTH = 2e-5
REFINE_MAX = 64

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


def contact_force(params: GroundParams, mode: str, anchor, point: np.ndarray, velocity: np.ndarray,
                  ground_height: float, band: bool = False, depth: float | None = None,
                  depth_slope: float = 1.0, share: float = 1.0) -> tuple[ContactForce, bool]:
    """The law at one state, without transitions: (force and its Jacobians, ``excess``).

    ``mode``: "stick" (the spring anchored at ``anchor``, x y) or "slip" (anything else gives no
    tangential force); ``point``, ``velocity``: the contact point and its material velocity (m,
    m/s, world); ``ground_height``: the terrain height (m). ``excess`` is True when, sticking, the
    stiction force exceeds mu_stick F_n (the foot slips: the caller switches the mode).

    Slip: the direction v_t / max(|v_t|, v_limit / 2), the sheet's v_t / (|v_t| + eps) with a
    regularisation below the slip -> stick speed. ``band`` evaluates the slide force as its
    low-speed (viscous) branch whatever the speed: F_t = -mu_slide F_n v_t / (v_limit / 2), the
    branch a step uses when its Newton iterate reversed the slip direction.

    ``depth`` (m) replaces the penetration ground_height - point_z in the normal law (the plant's
    step passes its average over the step, see :func:`step_depth`), ``depth_slope`` its derivative
    with respect to the penetration at ``point`` (for the Jacobians). ``share``: the part of the
    step the foot spends on the ground (a touchdown step: from the touchdown instant on), which
    scales the stiction force (an average over the step, as the normal force through ``depth``).
    """
    p, v = point, velocity
    d = ground_height - p[2] if depth is None else depth
    dF_dp = np.zeros((3, 3))
    dF_dv = np.zeros((3, 3))
    if d <= 0.0:
        return ContactForce(np.zeros(3), dF_dp, dF_dv, float(d)), False
    kn, vmax = params.normal_stiffness, params.normal_vmax
    ddot = -v[2]
    fn = kn * d * (1.0 + ddot / vmax)
    if fn <= 0.0:  # clipped: no force at all, the tangential state kept
        return ContactForce(np.zeros(3), dF_dp, dF_dv, float(d)), False
    dfn_dpz = -kn * (1.0 + ddot / vmax) * depth_slope
    dfn_dvz = -kn * d / vmax
    force = np.array([0.0, 0.0, fn])
    dF_dp[2, 2] = dfn_dpz
    dF_dv[2, 2] = dfn_dvz
    vt = v[:2]
    if mode == STICK:
        kt, vt_max = params.tangential_stiffness, params.tangential_vmax
        disp = p[:2] - anchor
        ks = kt * share
        ft = -ks * disp - ks * np.abs(disp) * vt / vt_max
        force[:2] = ft
        dF_dp[0, 0] = -ks - ks * np.sign(disp[0]) * vt[0] / vt_max
        dF_dp[1, 1] = -ks - ks * np.sign(disp[1]) * vt[1] / vt_max
        dF_dv[0, 0] = -ks * abs(disp[0]) / vt_max
        dF_dv[1, 1] = -ks * abs(disp[1]) / vt_max
        return ContactForce(force, dF_dp, dF_dv, float(d)), bool(np.hypot(ft[0], ft[1]) > params.mu_stick * fn)
    speed = np.hypot(vt[0], vt[1])
    reg = 0.5 * params.v_limit
    mu = params.mu_slide
    if band or speed < reg:  # the viscous branch: F_t = -mu F_n v_t / reg, linear in v_t
        direction = vt / reg
        dF_dv[:2, :2] = -mu * fn * np.eye(2) / reg
    else:
        direction = vt / speed
        dF_dv[:2, :2] = -mu * fn * (np.eye(2) - np.outer(direction, direction)) / speed
    force[:2] = -mu * fn * direction
    dF_dv[:2, 2] = -mu * direction * dfn_dvz
    dF_dp[:2, 2] = -mu * direction * dfn_dpz
    return ContactForce(force, dF_dp, dF_dv, float(d)), False


def step_depth(d_start: float, d_avg: float) -> tuple[float, float]:
    """The penetration averaged over a step in which it varies linearly, counting only its
    positive part: (mean of max(d, 0), its derivative with respect to ``d_avg``), from the
    penetration at the step's start ``d_start`` and its mean ``d_avg`` (the end is
    2 d_avg - d_start). Inside the ground throughout it is d_avg; in a touchdown step (d_start < 0
    < d_end) it is d_end^2 / (2 (d_end - d_start)), the share of the step after the touchdown
    instant (located within the step); in a lift-off step d_start^2 / (2 (d_start - d_end)).
    """
    d_end = 2.0 * d_avg - d_start
    if d_start >= 0.0 and d_end >= 0.0:
        return d_avg, 1.0
    if d_start <= 0.0 and d_end <= 0.0:
        return min(d_avg, 0.0), 0.0
    span = d_end - d_start
    if d_end > 0.0:  # touchdown within the step
        return d_end * d_end / (2.0 * span), d_end * (d_end - 2.0 * d_start) / (span * span)
    return d_start * d_start / (-2.0 * span), d_start * d_start / (span * span)  # lift-off


def evaluate_contact(params: GroundParams, state: FootContact, point: np.ndarray,
                     velocity: np.ndarray, ground_height: float) -> ContactForce:
    """The law with the transitions of the continuous-time law, at one sample of a foot's path;
    updates ``state`` (mode, anchor): touchdown sticks at the touching point, a slipping foot
    slower than v_limit re-sticks at the current point, a sticking foot whose stiction force
    exceeds mu_stick F_n slides. (For a foot moved along a prescribed path, as the law's tests do;
    the plant decides the transitions within its step.)
    """
    p = point
    d = ground_height - p[2]
    if d <= 0.0:
        state.mode, state.anchor = NONE, None
        return ContactForce(_ZERO3, _ZERO33, _ZERO33, float(d))
    if state.mode == NONE:
        state.mode, state.anchor = STICK, p[:2].copy()
    elif state.mode == SLIP and np.hypot(velocity[0], velocity[1]) < params.v_limit:
        state.mode, state.anchor = STICK, p[:2].copy()
    cf, excess = contact_force(params, state.mode, state.anchor, point, velocity, ground_height)
    if excess:
        state.mode = SLIP
        cf, _ = contact_force(params, SLIP, None, point, velocity, ground_height)
    return cf
