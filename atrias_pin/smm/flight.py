"""Ballistic flight in closed form and the exact touchdown search (paper section II).

Frame: x forward, y up (the paper's symbols), the apex at x = 0, t = 0.  During flight the COM moves on

    x(t) = v0 t,    y(t) = y0 - g t^2 / 2.

The swing leg, held at the policy's angle alpha(t) with its rest length l0, has its foot at
(x + l0 cos alpha, y - l0 sin alpha).  Touchdown is the first time the foot reaches the ground under it,

    f(t) = y(t) - l0 sin(alpha(t)) - ground_height = 0.

The search cannot skip a crossing: on an interval [t, t + dt] it bounds |f'| by

    L = g (t + dt) + l0 max|cos alpha| max|alpha'|,

using the policy's ``rate_bound`` (an upper bound of |alpha'|) and the range of alpha that rate allows,
and steps by at most f(t)/L.  f cannot reach zero inside such a step, so every step keeps f > 0 and
the iterates increase monotonically to the *first* root (a Lipschitz-certified bracketing: the left end
of the bracket is always certified root-free).  The iteration stops when f <= 1e-12 m, so the foot is
within 1e-12 m of the ground at the returned touchdown.  The same certified stepping watches
pi/2 - alpha: a leg that sweeps past vertical (the foot would land behind the COM) before touching the
ground ends the stride as ``fell``.  The search also stops at the policy's window end (``no_touchdown``)
and at the policy's breakpoints (where alpha may jump).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SMMPolicyError

__all__ = ["flight_state", "touchdown_search", "TD_OK", "TD_PAST_VERTICAL", "TD_NO_TOUCHDOWN", "TD_TRIPPED"]

TD_OK = 0
TD_PAST_VERTICAL = 1  # alpha reached pi/2 before the foot reached the ground: fell
TD_NO_TOUCHDOWN = 2  # the policy window ended first
TD_TRIPPED = 3  # the foot is at or below the landing ground already at the apex

FOOT_TOLERANCE = 1e-12  # m: foot height above ground accepted as touchdown
ANGLE_TOLERANCE = 1e-12  # rad: pi/2 - alpha accepted as "vertical"


def flight_state(t, apex_height, apex_speed, gravity):
    """COM state (x, y, vx, vy) [m, m, m/s, m/s] at time t [s] after an apex at x = 0 (closed form)."""
    t = np.asarray(t, dtype=float)
    return (apex_speed * t, apex_height - 0.5 * gravity * t * t, apex_speed + 0.0 * t, -gravity * t)


def _eval_policy(policy, t, t_start):
    alpha = np.asarray(policy(np.maximum(t, t_start)), dtype=float)
    if alpha.shape != np.shape(t):
        alpha = np.broadcast_to(alpha, np.shape(t)).astype(float)
    if not np.all(np.isfinite(alpha)):
        bad = int(np.flatnonzero(~np.isfinite(alpha))[0])
        raise SMMPolicyError(
            f"the policy returned alpha={alpha.ravel()[bad]!r} at t={np.ravel(t)[bad]!r} s; alpha must be a finite "
            "angle in (0, pi) rad"
        )
    if np.any(alpha <= 0.0):
        bad = int(np.flatnonzero(alpha <= 0.0)[0])
        raise SMMPolicyError(
            f"the policy returned alpha={alpha.ravel()[bad]!r} rad at t={np.ravel(t)[bad]!r} s; alpha must be in "
            "(0, pi) rad (measured from the ground ahead)"
        )
    return alpha


def _rate_bound(policy, t0, t1, t_start):
    if not hasattr(policy, "rate_bound"):
        raise SMMPolicyError("the policy has no rate_bound(t0, t1); wrap it with atrias_pin.smm.as_policy")
    a = np.maximum(t0, t_start)
    b = np.maximum(t1, t_start)
    r = np.asarray(policy.rate_bound(a, b), dtype=float)
    r = np.broadcast_to(r, np.shape(t0))
    return np.where(t1 <= t_start, 0.0, np.abs(r))


def _max_abs_cos(lo, hi):
    """max |cos| on [lo, hi] (lo <= hi); 1 if the interval holds 0 or pi."""
    m = np.maximum(np.abs(np.cos(lo)), np.abs(np.cos(hi)))
    holds_extreme = (lo <= 0.0) | (hi >= math.pi)
    return np.where(holds_extreme, 1.0, m)


def touchdown_search(params, apex_height, apex_speed, ground_height, policy, max_iter: int = 4000):
    """Find the first touchdown after the apex for arrays of strides (vectorised).

    Args:
        params: :class:`~atrias_pin.smm.params.SMMParams`.
        apex_height: COM apex height(s) y0 [m] (world frame, start ground at 0).
        apex_speed: forward speed(s) at apex [m/s].
        ground_height: landing ground height(s) [m] (same frame).
        policy: swing-leg policy with ``time_window``, ``rate_bound`` (see :mod:`.policies`).

    Returns:
        (status, t_td, alpha_td): arrays; status is one of ``TD_OK``, ``TD_PAST_VERTICAL``,
        ``TD_NO_TOUCHDOWN``, ``TD_TRIPPED``; t_td [s] and alpha_td [rad] are the touchdown time and angle
        for ``TD_OK`` (the time and angle at which the search stopped otherwise).

    Raises:
        SMMPolicyError: if the policy returns a non-finite or non-positive angle.
    """
    g = params.gravity
    l0 = params.rest_length
    y0, v0, h = np.broadcast_arrays(
        np.atleast_1d(np.asarray(apex_height, dtype=float)),
        np.atleast_1d(np.asarray(apex_speed, dtype=float)),
        np.atleast_1d(np.asarray(ground_height, dtype=float)),
    )
    y0 = y0.astype(float).ravel()
    h = h.astype(float).ravel()
    n = y0.size
    t_start, t_end = (float(v) for v in policy.time_window)
    bps = np.array(sorted(float(b) for b in getattr(policy, "breakpoints", ()) if b > 0.0))

    t = np.zeros(n)
    alpha = _eval_policy(policy, t, t_start)
    f = y0 - l0 * np.sin(alpha) - h
    status = np.full(n, -1, dtype=np.int8)
    status[f <= 0.0] = TD_TRIPPED
    status[(status < 0) & (alpha >= 0.5 * math.pi - ANGLE_TOLERANCE)] = TD_PAST_VERTICAL
    # By t_fall the COM itself is at the ground, so f <= 0 there for any alpha in (0, pi): a cap.
    t_cap = np.minimum(t_end, np.sqrt(np.maximum(2.0 * (y0 - h) / g, 0.0)) + 1e-9)
    trial = np.full(n, 0.05)
    for _ in range(max_iter):
        act = np.flatnonzero(status < 0)
        if act.size == 0:
            break
        ta, aa, fa, dtc = t[act], alpha[act], f[act], trial[act]
        dtc = np.minimum(dtc, np.maximum(t_cap[act] - ta, 0.0))
        r = _rate_bound(policy, ta, ta + dtc, t_start)
        cmax = _max_abs_cos(aa - r * dtc, aa + r * dtc)
        lip = g * (ta + dtc) + l0 * cmax * r
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # tiny r: step inf
            step_foot = np.where(lip > 0, fa / lip, np.inf)
            step_vert = np.where(r > 0, (0.5 * math.pi - aa) / r, np.inf)
        step = np.minimum(np.minimum(step_foot, step_vert), dtc)
        if bps.size:
            k = np.searchsorted(bps, ta, side="right")
            nxt = np.where(k < bps.size, bps[np.minimum(k, bps.size - 1)], np.inf)
            step = np.minimum(step, nxt - ta)
        tn = ta + step
        hit_end = tn >= t_cap[act]
        tn = np.minimum(tn, t_cap[act])
        an = _eval_policy(policy, tn, t_start)
        yn = y0[act] - 0.5 * g * tn * tn
        fn = yn - l0 * np.sin(an) - h[act]
        # a jump at a breakpoint can put the foot below ground: touch down on the sweep itself
        jumped = fn < -FOOT_TOLERANCE
        if np.any(jumped):
            s = np.clip((yn[jumped] - h[act][jumped]) / l0, 0.0, 1.0)
            an = an.copy()
            an[jumped] = np.arcsin(s)
            fn = fn.copy()
            fn[jumped] = 0.0
        t[act], alpha[act], f[act] = tn, an, fn
        # grow the trial interval when the step was not limited by the bound
        trial[act] = np.where(step >= dtc, 2.0 * np.maximum(dtc, 1e-6), np.maximum(4.0 * step, 1e-12))
        new_status = np.full(act.size, -1, dtype=np.int8)
        new_status[an >= 0.5 * math.pi - ANGLE_TOLERANCE] = TD_PAST_VERTICAL
        new_status[(new_status < 0) & (fn <= FOOT_TOLERANCE)] = TD_OK
        done_window = (new_status < 0) & hit_end & (tn >= t_end)
        new_status[done_window] = TD_NO_TOUCHDOWN
        status[act] = new_status
    else:
        act = np.flatnonzero(status < 0)
        # grazing contacts converge slowly; a foot within 1e-9 m counts as touchdown
        ok = f[act] <= 1e-9
        status[act[ok]] = TD_OK
        if np.any(~ok):  # pragma: no cover - defensive
            raise RuntimeError(f"touchdown search did not converge for {np.count_nonzero(~ok)} strides")
    return status, t, alpha
