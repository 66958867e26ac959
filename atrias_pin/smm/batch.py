"""Vectorised strides: many initial conditions at once (numpy only).

Same model, events, outcomes and energy references as :func:`atrias_pin.smm.dynamics.stride` (read its
module docstring), integrated differently so that thousands of strides cost one numpy loop:

- flight and touchdown: closed form for fixed touchdown angles, or the same certified touchdown search
  (:func:`atrias_pin.smm.flight.touchdown_search`) run on arrays for a policy;
- stance: classic fixed-step 4th-order Runge-Kutta in Cartesian coordinates relative to the foot, with
  ``steps_per_half_period`` steps per half period pi/sqrt(k0/m) of the leg spring (default 300).  Events
  (maximum compression, take-off) are detected by sign changes over a step and located by Newton
  iteration on the RK4 sub-step length from the step's start, so an event state is an RK4 state at the
  event time.  Falls (COM at the ground, forward speed reaching 0) are detected at step ends.

Against the tight DOP853 solver of :func:`~atrias_pin.smm.dynamics.stride` the default setting agrees to
about 1e-10 m in apex height (tested); speed is measured by ``benchmarks/bench_smm.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import finite_array, integer
from .dynamics import OUTCOMES, check_energy_reference
from .errors import SMMParameterError, SMMPolicyError, SMMStateError
from .flight import TD_NO_TOUCHDOWN, TD_PAST_VERTICAL, TD_TRIPPED, touchdown_search
from .params import SMMParams, check_params
from .policies import as_policy, is_family

__all__ = [
    "APEX",
    "FELL",
    "NO_TOUCHDOWN",
    "NO_FLIGHT",
    "REASONS",
    "BatchStrideResult",
    "stride_batch",
]

APEX, FELL, NO_TOUCHDOWN, NO_FLIGHT = 0, 1, 2, 3

# reason codes (BatchStrideResult.reason)
R_NONE = 0
R_TRIPPED = 1
R_PAST_VERTICAL = 2
R_WINDOW = 3
R_GROUND = 4
R_BACK = 5
R_ENERGY = 6
R_TIMEOUT = 7
R_DOWNWARD = 8
REASONS = (
    "",
    "the foot is at or below the landing ground at the apex (tripped)",
    "the leg swept past vertical before touchdown",
    "the policy window ended before touchdown",
    "the COM reached the ground in stance",
    "the COM stopped before passing over the foot (fell back)",
    "the energy to remove exceeds the spring energy at maximum compression",
    "the stance did not end (no take-off)",
    "lift-off with downward velocity",
)


@dataclass(frozen=True)
class BatchStrideResult:
    """Arrays (one entry per stride) of a batched stride; heights in each stride's world frame [m].

    ``outcome`` holds codes ``APEX`` (0), ``FELL`` (1), ``NO_TOUCHDOWN`` (2), ``NO_FLIGHT`` (3)
    (names in :data:`atrias_pin.smm.dynamics.OUTCOMES`); ``reason`` indexes :data:`REASONS`.  Values that
    do not exist for an outcome are NaN.
    """

    outcome: np.ndarray
    reason: np.ndarray
    apex_height: np.ndarray
    apex_speed: np.ndarray
    touchdown_time: np.ndarray
    touchdown_angle: np.ndarray
    takeoff_time: np.ndarray
    takeoff_x: np.ndarray
    takeoff_y: np.ndarray
    takeoff_vx: np.ndarray
    takeoff_vy: np.ndarray
    apex_time: np.ndarray
    max_compression: np.ndarray
    energy_change: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Boolean array: the stride reached the next apex."""
        return self.outcome == APEX

    @property
    def outcome_names(self) -> np.ndarray:
        """Outcome names ("apex", "fell", "no_touchdown", "no_flight") as a string array."""
        return np.asarray(OUTCOMES, dtype=object)[self.outcome]

    def __len__(self) -> int:
        return int(self.outcome.size)


def _acc(px, py, km, l0, g):
    l = np.sqrt(px * px + py * py)
    c = km * (l0 / l - 1.0)  # eq. (1) / m
    return c * px, c * py - g


def _rk4(px, py, vx, vy, km, dt, l0, g):
    a1x, a1y = _acc(px, py, km, l0, g)
    h = 0.5 * dt
    v2x, v2y = vx + h * a1x, vy + h * a1y
    a2x, a2y = _acc(px + h * vx, py + h * vy, km, l0, g)
    v3x, v3y = vx + h * a2x, vy + h * a2y
    a3x, a3y = _acc(px + h * v2x, py + h * v2y, km, l0, g)
    v4x, v4y = vx + dt * a3x, vy + dt * a3y
    a4x, a4y = _acc(px + dt * v3x, py + dt * v3y, km, l0, g)
    s = dt / 6.0
    return (
        px + s * (vx + 2.0 * (v2x + v3x) + v4x),
        py + s * (vy + 2.0 * (v2y + v3y) + v4y),
        vx + s * (a1x + 2.0 * (a2x + a3x) + a4x),
        vy + s * (a1y + 2.0 * (a2y + a3y) + a4y),
    )


def _locate(start, end, km, dt, l0, g, kind, iters=6):
    """Sub-step tau in (0, dt] where the event happens, and the RK4 state there.

    kind "compression": p.v = 0; kind "takeoff": |p| - l0 = 0.  Newton on tau from a linear guess.
    """
    px, py, vx, vy = start

    def ev(s):
        if kind == "compression":
            ax, ay = _acc(s[0], s[1], km, l0, g)
            val = s[0] * s[2] + s[1] * s[3]
            der = s[2] * s[2] + s[3] * s[3] + s[0] * ax + s[1] * ay
        else:
            l = np.sqrt(s[0] * s[0] + s[1] * s[1])
            val = l - l0
            der = (s[0] * s[2] + s[1] * s[3]) / l
        return val, der

    e0, _ = ev(start)
    e1, _ = ev(end)
    denom = e1 - e0
    frac = np.where(denom != 0.0, -e0 / np.where(denom != 0.0, denom, 1.0), 0.5)
    tau = np.clip(frac, 0.0, 1.0) * dt
    state = _rk4(px, py, vx, vy, km, tau, l0, g)
    for _ in range(iters):
        val, der = ev(state)
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(der != 0.0, val / der, 0.0)
        tau = np.clip(tau - delta, 0.0, dt)
        state = _rk4(px, py, vx, vy, km, tau, l0, g)
        if np.all(np.abs(delta) < 1e-15):
            break
    return tau, state


def stride_batch(
    params: SMMParams,
    apex_height,
    apex_speed,
    ground_height,
    policy=None,
    *,
    touchdown_angle=None,
    energy_reference: str = "conserved",
    system_energy=None,
    steps_per_half_period: int = 300,
) -> BatchStrideResult:
    """Run many strides at once (vectorised); inputs broadcast to a common 1-D shape.

    Args:
        params: model parameters.
        apex_height: starting apex height(s) [m], world frame with the starting ground at 0.
        apex_speed: apex forward speed(s) [m/s], >= 0.
        ground_height: landing ground height(s) [m].
        policy: a swing-leg policy alpha(t) [rad] shared by all strides, or None with ``touchdown_angle``.
        touchdown_angle: fixed touchdown angle(s) [rad] (a constant-angle policy per stride), instead of
            ``policy``; touchdown is then in closed form, t = sqrt(2 (y0 - h - l0 sin a)/g).
        energy_reference: ``"conserved"`` or ``"ground"`` (as in :func:`~atrias_pin.smm.dynamics.stride`).
        system_energy: E_sys [J] per stride for ``"ground"``; default m (v0^2/2 + g y0).
        steps_per_half_period: RK4 steps per pi/sqrt(k0/m) of stance.

    Returns:
        :class:`BatchStrideResult`.  Unlike :func:`stride`, an apex at or below the leg's touchdown height
        is not an error here but outcome ``FELL`` with reason "tripped" (grids and terrain runs produce
        such points on purpose).

    Raises:
        SMMParameterError: bad ``energy_reference``, both or neither of policy/touchdown_angle.
        SMMStateError: non-finite heights or speeds, a negative speed.
        SMMPolicyError: the policy returns a non-finite angle.
    """
    check_params(params)
    check_energy_reference(energy_reference)
    if (policy is None) == (touchdown_angle is None):
        raise SMMParameterError("give exactly one of policy= or touchdown_angle= to stride_batch")
    steps_per_half_period = integer("steps_per_half_period", steps_per_half_period, minimum=1,
                                    error=SMMParameterError)
    m, k0, l0, g = params.mass, params.stiffness, params.rest_length, params.gravity
    named = [("apex_height", apex_height, SMMStateError), ("apex_speed", apex_speed, SMMStateError),
             ("ground_height", ground_height, SMMStateError)]
    if touchdown_angle is not None:
        named.append(("touchdown_angle", touchdown_angle, SMMPolicyError))
    if system_energy is not None:
        if energy_reference != "ground":
            raise SMMParameterError("system_energy is only used with energy_reference='ground'")
        named.append(("system_energy", system_energy, SMMStateError))
    arrays = [np.atleast_1d(np.asarray(finite_array(name, a, error=err), dtype=float))
              for name, a, err in named]
    try:
        arrays = [a.ravel() for a in np.broadcast_arrays(*arrays)]
    except ValueError:
        shapes = ", ".join(f"{name} {a.shape}" for (name, _, _), a in zip(named, arrays))
        raise SMMStateError(f"the inputs do not broadcast to one shape ({shapes}); give numbers or "
                            "arrays of one common length") from None
    y0, v0, h = arrays[0], arrays[1], arrays[2]
    if policy is not None and is_family(policy):
        # a policy family (atrias_pin.smm.family): each stride uses the member of its own apex
        return _stride_batch_family(params, y0, v0, h, policy, energy_reference,
                                    arrays[-1] if system_energy is not None else None, steps_per_half_period)
    if np.any(v0 < 0):
        raise SMMStateError(f"apex_speed={float(v0.min())!r} m/s is not allowed; it must be >= 0 m/s")
    n = y0.size
    if energy_reference == "ground":
        e_sys = arrays[-1] if system_energy is not None else m * (0.5 * v0 * v0 + g * y0)
    outcome = np.full(n, -1, dtype=np.int8)
    reason = np.zeros(n, dtype=np.int8)
    nan = np.full(n, np.nan)

    # --- flight and touchdown
    if touchdown_angle is not None:
        a_td = arrays[3].copy()
        drop = y0 - h - l0 * np.sin(a_td)
        tripped = drop <= 0.0
        past = (~tripped) & (a_td >= 0.5 * math.pi)
        t_td = np.sqrt(np.maximum(2.0 * drop / g, 0.0))
        outcome[tripped | past] = FELL
        reason[tripped] = R_TRIPPED
        reason[past] = R_PAST_VERTICAL
    else:
        policy = as_policy(policy)
        status, t_td, a_td = touchdown_search(params, y0, v0, h, policy)
        outcome[status == TD_TRIPPED] = FELL
        reason[status == TD_TRIPPED] = R_TRIPPED
        outcome[status == TD_PAST_VERTICAL] = FELL
        reason[status == TD_PAST_VERTICAL] = R_PAST_VERTICAL
        outcome[status == TD_NO_TOUCHDOWN] = NO_TOUCHDOWN
        reason[status == TD_NO_TOUCHDOWN] = R_WINDOW

    stance = np.flatnonzero(outcome < 0)
    x_td = v0 * t_td
    y_td = y0 - 0.5 * g * t_td * t_td
    foot_x = x_td + l0 * np.cos(a_td)
    px = x_td - foot_x
    py = y_td - h
    vx = v0.copy()
    vy = -g * t_td
    km = np.full(n, k0 / m)
    switched = np.zeros(n, dtype=bool) if energy_reference == "ground" else np.ones(n, dtype=bool)
    t_st = np.zeros(n)  # stance time
    max_comp = np.full(n, np.nan)
    d_energy = np.zeros(n)
    to_t, to_px, to_py, to_vx, to_vy = (np.full(n, np.nan) for _ in range(5))

    omega = math.sqrt(k0 / m)
    dt = (math.pi / omega) / int(steps_per_half_period)
    max_steps = 20 * int(steps_per_half_period)
    active = np.zeros(n, dtype=bool)
    active[stance] = True
    idx = stance
    for _step in range(max_steps):
        if idx.size == 0:
            break
        s0 = (px[idx], py[idx], vx[idx], vy[idx])
        kmi = km[idx]
        s1 = list(_rk4(*s0, kmi, dt, l0, g))
        t_new = t_st[idx] + dt
        just = np.zeros(idx.size, dtype=bool)
        if energy_reference == "ground":
            pv1 = s1[0] * s1[2] + s1[1] * s1[3]
            sel = (~switched[idx]) & (pv1 >= 0.0)
            if np.any(sel):
                j = np.flatnonzero(sel)
                st = tuple(c[j] for c in s0)
                tau, se = _locate(st, tuple(c[j] for c in s1), kmi[j], dt, l0, g, "compression")
                lmin = np.sqrt(se[0] ** 2 + se[1] ** 2)
                comp = l0 - lmin
                e_rel = 0.5 * m * (se[2] ** 2 + se[3] ** 2) + m * g * se[1] + 0.5 * m * kmi[j] * comp * comp
                de = e_sys[idx[j]] - e_rel
                k1 = m * kmi[j] + 2.0 * de / (comp * comp)
                gi = idx[j]
                max_comp[gi] = comp
                d_energy[gi] = de
                bad = ~(k1 > 0.0)
                if np.any(bad):
                    outcome[gi[bad]] = FELL
                    reason[gi[bad]] = R_ENERGY
                k1 = np.where(bad, m * kmi[j], k1)
                km[gi] = k1 / m
                kmi[j] = k1 / m
                rest = _rk4(*se, kmi[j], dt - tau, l0, g)
                for c in range(4):
                    s1[c][j] = rest[c]
                switched[gi] = True
                just[j] = True
        l1 = np.sqrt(s1[0] ** 2 + s1[1] ** 2)
        pv1 = s1[0] * s1[2] + s1[1] * s1[3]
        fell_g = s1[1] <= 0.0
        fell_b = (~fell_g) & (s1[2] <= 0.0)
        pending = outcome[idx] < 0
        fg = pending & fell_g
        fb = pending & fell_b
        outcome[idx[fg]] = FELL
        reason[idx[fg]] = R_GROUND
        outcome[idx[fb]] = FELL
        reason[idx[fb]] = R_BACK
        took = pending & ~fell_g & ~fell_b & (l1 >= l0) & (pv1 > 0.0) & switched[idx] & ~just
        if np.any(took):
            j = np.flatnonzero(took)
            tau, se = _locate(
                tuple(c[j] for c in s0), tuple(c[j] for c in s1), kmi[j], dt, l0, g, "takeoff"
            )
            gi = idx[j]
            to_t[gi] = t_st[gi] + tau
            to_px[gi], to_py[gi], to_vx[gi], to_vy[gi] = se
            outcome[gi] = APEX  # provisional; no_flight checked below
        px[idx], py[idx], vx[idx], vy[idx] = s1
        t_st[idx] = t_new
        done = outcome[idx] >= 0
        if np.any(done):
            active[idx[done]] = False
            idx = idx[~done]
    if idx.size:
        outcome[idx] = FELL
        reason[idx] = R_TIMEOUT

    # --- take-off to apex (closed form)
    took = np.isfinite(to_t) & (outcome == APEX)
    down = took & (to_vy <= 0.0)
    outcome[down] = NO_FLIGHT
    reason[down] = R_DOWNWARD
    ok = took & ~down
    takeoff_time = np.where(took, t_td + to_t, np.nan)
    takeoff_x = np.where(took, foot_x + to_px, np.nan)
    takeoff_y = np.where(took, h + to_py, np.nan)
    apex_h = np.where(ok, takeoff_y + 0.5 * to_vy * to_vy / g, np.nan)
    apex_v = np.where(ok, to_vx, np.nan)
    apex_t = np.where(ok, takeoff_time + to_vy / g, np.nan)
    reached_td = (reason != R_TRIPPED)
    return BatchStrideResult(
        outcome=outcome,
        reason=reason,
        apex_height=apex_h,
        apex_speed=apex_v,
        touchdown_time=np.where(reached_td, t_td, np.nan),
        touchdown_angle=np.where(reached_td, a_td, np.nan),
        takeoff_time=takeoff_time,
        takeoff_x=takeoff_x,
        takeoff_y=takeoff_y,
        takeoff_vx=np.where(took, to_vx, np.nan),
        takeoff_vy=np.where(took, to_vy, np.nan),
        apex_time=apex_t,
        max_compression=max_comp if energy_reference == "ground" else nan,
        energy_change=d_energy,
    )


def _stride_batch_family(params, y0, v0, h, family, energy_reference, system_energy, steps):
    """:func:`stride_batch` for a policy family: one batch per distinct starting apex height."""
    results = []
    index = []
    for y in np.unique(y0):
        rows = np.flatnonzero(y0 == y)
        kw = {} if system_energy is None else {"system_energy": system_energy[rows]}
        results.append(stride_batch(params, y0[rows], v0[rows], h[rows], family.for_apex(float(y)),
                                    energy_reference=energy_reference, steps_per_half_period=steps, **kw))
        index.append(rows)
    rows = np.concatenate(index)
    fields = {}
    for name in BatchStrideResult.__dataclass_fields__:
        first = getattr(results[0], name)
        out = np.empty(rows.size, dtype=first.dtype)
        out[rows] = np.concatenate([getattr(r, name) for r in results])
        fields[name] = out
    return BatchStrideResult(**fields)
