"""One stride of the spring-mass model, apex to apex, with exact events (paper section II, eq. (1)).

Phases and events of :func:`stride`:

1. **Flight** from the apex (t = 0, x = 0, y = ``apex_height``, vx = ``apex_speed``, vy = 0), ballistic
   in closed form.  The swing leg follows the policy alpha(t).
2. **Touchdown**: the first time the foot of the leg, held at alpha(t) with rest length l0, reaches the
   landing ground, y - l0 sin(alpha(t)) = ``ground_height`` (certified bracketing search that cannot skip
   a crossing, :mod:`.flight`).  The foot is then fixed on the ground.
3. **Stance**: the point mass under gravity and the leg spring of eq. (1),
   F = k (l0 - l) [-cos alpha, sin alpha], where alpha is the current angle of the foot-to-COM line from
   the ground ahead and l its length.  Integrated with DOP853 at rtol = atol = 1e-12 in Cartesian
   coordinates relative to the foot; events are located on the dense output by root finding.
   Stance is split at **maximum compression** (dl/dt = 0).  In the ``"ground"`` energy reference this is
   where the energy is restored (see below).
4. **Take-off** at full extension, l = l0 with dl/dt > 0.
5. **Apex** of the next flight in closed form: t = vy/g after take-off, y = y_to + vy^2/(2 g).

Outcomes (``StrideResult.outcome``):

- ``"apex"``: success, the next apex exists;
- ``"fell"``: the COM reaches the ground in stance, the COM stops before passing over the foot
  (vx reaches 0 in stance: the model falls back), the leg sweeps past vertical backwards before touchdown
  (alpha(t) reaches pi/2 in flight: the foot would land behind the COM), the energy to remove in the
  ``"ground"`` reference exceeds the spring energy at maximum compression, or the stance does not end;
  ``StrideResult.reason`` says which;
- ``"no_touchdown"``: the policy's time window ended before the foot reached the ground;
- ``"no_flight"``: lift-off with downward (or zero) vertical velocity, so there is no next apex.

Energy references (argument ``energy_reference``):

- ``"conserved"``: the classic SMM.  No energy enters or leaves; the total energy in the world frame,
  E = m (vx^2 + vy^2)/2 + m g y + k (l0 - l)^2 / 2, is constant through the whole stride.  A target apex
  height is absolute (world frame).
- ``"ground"``: the system energy relative to the ground the model lands on,
  E_rel = m (vx^2 + vy^2)/2 + m g (y - ground_height) + k (l0 - l)^2 / 2, is restored to E_sys during
  stance, as the robot's stance energy control does (paper eq. (2), section III-D-2).  It is restored
  **at the instant of maximum compression by a step of the leg stiffness**: compression runs with k0; at
  dl/dt = 0 the stiffness becomes k1 = k0 + 2 (E_sys - E_rel) / (l0 - l_min)^2 for the extension.  At that
  instant the spring stores k (l0 - l_min)^2/2 and nothing else changes, so the step changes the energy by
  exactly E_sys - E_rel; positions, velocities and the take-off condition l = l0 are untouched.  Why:
  eq. (2), k = k0 + c dE dl/dt, makes the leg softer in compression and stiffer in extension when energy
  is missing (dE > 0) and the reverse when there is too much; the step at maximum compression is the
  limit of that modulation that hits E_sys exactly in one stride, needs no gain, and keeps the leg force
  of eq. (1).  If the energy to remove exceeds the spring energy at maximum compression (k1 <= 0) the
  model cannot restore it and the outcome is ``fell``.  E_sys defaults to the apex energy relative to the
  ground the stride starts from, m (v0^2/2 + g y0); a target apex is relative to the landing ground.

World frame: the ground the stride starts from is at height 0; ``ground_height`` is the landing ground
and every returned height is in this frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from .errors import SMMParameterError, SMMStateError
from .flight import TD_NO_TOUCHDOWN, TD_OK, TD_PAST_VERTICAL, TD_TRIPPED, _eval_policy, touchdown_search
from .params import SMMParams, check_params
from .policies import as_policy, policy_for_apex

__all__ = [
    "OUTCOMES",
    "ENERGY_REFERENCES",
    "TakeoffState",
    "Trajectory",
    "StrideResult",
    "stride",
    "stance_energy",
    "StanceResult",
    "STANCE_OUTCOMES",
    "stance_from_touchdown",
    "check_energy_reference",
    "check_apex_state",
]

OUTCOMES = ("apex", "fell", "no_touchdown", "no_flight")
ENERGY_REFERENCES = ("conserved", "ground")

STANCE_RTOL = 1e-12
STANCE_ATOL = 1e-12


@dataclass(frozen=True)
class TakeoffState:
    """COM state at take-off, world frame: time [s] since apex, x, y [m], vx, vy [m/s], leg angle [rad]."""

    time: float
    x: float
    y: float
    vx: float
    vy: float
    angle: float


@dataclass(frozen=True)
class Trajectory:
    """Sampled COM path of a stride (world frame) for plotting.

    ``phase`` is 0 in flight before touchdown, 1 in stance, 2 in flight after take-off.  ``foot_x`` is
    the foot position [m] (fixed in stance).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    phase: np.ndarray
    foot_x: float


@dataclass(frozen=True)
class StrideResult:
    """Result of one stride (see :func:`stride`).  Heights in the stride's world frame [m]."""

    outcome: str
    apex_height: float
    apex_speed: float
    touchdown_time: float
    touchdown_angle: float
    takeoff_state: TakeoffState | None
    reason: str = ""
    apex_time: float = math.nan
    touchdown_state: tuple[float, float, float, float] | None = None
    max_compression: float = math.nan
    stiffness_extension: float = math.nan
    energy_change: float = 0.0
    trajectory: Trajectory | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        """True if the stride reached the next apex."""
        return self.outcome == "apex"


def check_energy_reference(energy_reference: str) -> str:
    """Validate ``energy_reference`` ("conserved" or "ground")."""
    if energy_reference not in ENERGY_REFERENCES:
        raise SMMParameterError(
            f"energy_reference={energy_reference!r} is not known; allowed: {', '.join(map(repr, ENERGY_REFERENCES))}"
        )
    return energy_reference


def _finite(name: str, value, unit: str) -> float:
    if isinstance(value, (str, bytes, bool)) or value is None:
        raise SMMStateError(f"{name}={value!r} is not a number [{unit}]; it must be a finite number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SMMStateError(f"{name}={value!r} is not a number [{unit}]; it must be a finite number") from None
    if not math.isfinite(v):
        raise SMMStateError(f"{name}={value!r} {unit} is not allowed; it must be finite")
    return v


def check_apex_state(params: SMMParams, apex_height, apex_speed, ground_height, first_angle: float) -> None:
    """Raise :class:`SMMStateError` unless the apex can start a stride onto ``ground_height``.

    The apex must lie above the leg's touchdown height: apex_height - ground_height > l0 sin(alpha(0)),
    otherwise the foot, held at the policy's first angle, is already at or below the landing ground.
    The apex speed must be >= 0 m/s (the model runs forward).
    """
    y0 = _finite("apex_height", apex_height, "m")
    v0 = _finite("apex_speed", apex_speed, "m/s")
    h = _finite("ground_height", ground_height, "m")
    if v0 < 0.0:
        raise SMMStateError(f"apex_speed={v0!r} m/s is not allowed; the model runs forward, apex_speed >= 0 m/s")
    touch = h + params.rest_length * math.sin(first_angle)
    if y0 <= touch:
        raise SMMStateError(
            f"apex_height={y0!r} m is below the leg's touchdown height ground_height + l0 sin(alpha(0)) = "
            f"{touch:.9g} m (ground_height={h!r} m, alpha(0)={first_angle:.6g} rad): the foot would start inside "
            "the ground; apex_height must be above it"
        )


def stance_energy(params: SMMParams, state, ground_height: float, stiffness: float | None = None):
    """Energy [J] of a stance state (px, py, vx, vy) relative to the foot, in the world frame.

    E = m (vx^2 + vy^2)/2 + m g (py + ground_height) + k (l0 - l)^2/2 with l = |(px, py)| (eq. (1) spring).
    """
    px, py, vx, vy = state
    k = params.stiffness if stiffness is None else stiffness
    l = np.hypot(px, py)
    return (
        0.5 * params.mass * (vx * vx + vy * vy)
        + params.mass * params.gravity * (py + ground_height)
        + 0.5 * k * (params.rest_length - l) ** 2
    )


def _stance_rhs(k_over_m: float, l0: float, g: float):
    def rhs(_t, s):
        px, py, vx, vy = s
        l = math.hypot(px, py)
        c = k_over_m * (l0 / l - 1.0)  # eq. (1): F = k (l0 - l) * (p / l), divided by m
        return (vx, vy, c * px, c * py - g)

    return rhs


def _ev_compression(_t, s):
    return s[0] * s[2] + s[1] * s[3]  # p . v = l dl/dt


_ev_compression.terminal = True
_ev_compression.direction = 1.0


def _ev_ground(_t, s):
    return s[1]  # COM height above the landing ground


_ev_ground.terminal = True
_ev_ground.direction = -1.0


def _ev_back(_t, s):
    return s[2]  # forward speed


_ev_back.terminal = True
_ev_back.direction = -1.0


def _make_ev_takeoff(l0: float):
    def ev(_t, s):
        return math.hypot(s[0], s[1]) - l0

    ev.terminal = True
    ev.direction = 1.0
    return ev


def _integrate(rhs, t0, s0, t_max, events, max_step, dense):
    return solve_ivp(
        rhs,
        (t0, t_max),
        s0,
        method="DOP853",
        rtol=STANCE_RTOL,
        atol=STANCE_ATOL,
        events=events,
        max_step=max_step,
        dense_output=dense,
    )


def _fell_reason_from(sol) -> str | None:
    """events order: [main, ground, back]."""
    if len(sol.t_events) > 1 and sol.t_events[1].size:
        return "the COM reached the ground in stance"
    if len(sol.t_events) > 2 and sol.t_events[2].size:
        return "the COM stopped before passing over the foot (fell back)"
    return None


def stride(
    params: SMMParams,
    apex_height: float,
    apex_speed: float,
    ground_height: float,
    policy,
    energy_reference: str = "conserved",
    *,
    system_energy: float | None = None,
    return_trajectory: bool = False,
    samples: int = 200,
) -> StrideResult:
    """Run one stride of the SMM from an apex to the next apex (paper section II, eq. (1)).

    Args:
        params: model parameters.
        apex_height: COM height at the starting apex [m], world frame in which the ground the stride starts
            from is at 0.
        apex_speed: forward speed at the apex [m/s], >= 0.
        ground_height: height of the ground where the model lands [m], same frame.
        policy: swing-leg policy alpha(t) [rad], t [s] since apex (see :mod:`.policies`; plain callables
            are wrapped with :func:`~atrias_pin.smm.policies.as_policy`).
        energy_reference: ``"conserved"`` or ``"ground"`` (see the module docstring for the exact
            definitions and where/how the energy is restored).
        system_energy: E_sys [J] for ``"ground"``: the energy relative to the landing ground after the
            restoration.  Default: m (v0^2/2 + g y0), the apex energy relative to the starting ground.
        return_trajectory: also return a sampled :class:`Trajectory` (for plots).
        samples: trajectory samples per phase.

    Returns:
        :class:`StrideResult` with ``outcome``, ``apex_height`` [m] (world frame), ``apex_speed`` [m/s],
        ``touchdown_time`` [s since apex], ``touchdown_angle`` [rad], ``takeoff_state`` and ``reason``.
        Values that do not exist for the outcome are NaN / None.

    Raises:
        SMMStateError: if the apex is at or below the leg's touchdown height over the landing ground, a
            value is not finite, or the apex speed is negative.
        SMMPolicyError: if the policy returns a non-finite angle or an angle outside (0, pi).
        SMMParameterError: unknown ``energy_reference`` or a ``system_energy`` given with "conserved".
    """
    check_params(params)
    check_energy_reference(energy_reference)
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 2:
        raise SMMParameterError(f"samples={samples!r} is not allowed; it must be a whole number >= 2 "
                                "(trajectory samples per phase)")
    m, k0, l0, g = params.mass, params.stiffness, params.rest_length, params.gravity
    y0 = _finite("apex_height", apex_height, "m")
    policy = as_policy(policy_for_apex(policy, y0))  # a family: the member of this apex
    v0 = _finite("apex_speed", apex_speed, "m/s")
    h = _finite("ground_height", ground_height, "m")
    t_start = policy.time_window[0]
    first_angle = float(_eval_policy(policy, np.zeros(1), t_start)[0])
    check_apex_state(params, y0, v0, h, first_angle)
    if energy_reference == "conserved":
        if system_energy is not None:
            raise SMMParameterError(
                "system_energy is only used with energy_reference='ground'; got "
                f"system_energy={system_energy!r} J with 'conserved'"
            )
        e_sys = math.nan
    else:
        e_sys = params.apex_energy(y0, v0, 0.0) if system_energy is None else _finite("system_energy", system_energy, "J")

    status, t_td, a_td = touchdown_search(params, y0, v0, h, policy)
    status, t_td, a_td = int(status[0]), float(t_td[0]), float(a_td[0])
    nan = math.nan

    def failed(outcome, reason, td_time=nan, td_angle=nan, **kw):
        return StrideResult(outcome, nan, nan, td_time, td_angle, None, reason=reason, **kw)

    if status == TD_TRIPPED:  # pragma: no cover - excluded by check_apex_state
        return failed("fell", "the foot is in the ground at the apex")
    if status == TD_PAST_VERTICAL:
        return failed("fell", "the leg swept past vertical before touchdown", t_td, a_td)
    if status == TD_NO_TOUCHDOWN:
        return failed("no_touchdown", "the policy window ended before touchdown", t_td, a_td)
    assert status == TD_OK

    x_td, y_td = v0 * t_td, y0 - 0.5 * g * t_td * t_td
    vy_td = -g * t_td
    foot_x = x_td + l0 * math.cos(a_td)
    s0 = np.array([x_td - foot_x, y_td - h, v0, vy_td])
    td_state = (x_td, y_td, v0, vy_td)

    omega = math.sqrt(k0 / m)
    t_scale = math.pi / omega
    max_step = t_scale / 40.0
    t_max = t_td + 20.0 * t_scale
    ev_to = _make_ev_takeoff(l0)
    dense = return_trajectory

    # Phase A: compression with k0, until dl/dt = 0 (or a fall).
    sol_a = _integrate(_stance_rhs(k0 / m, l0, g), t_td, s0, t_max, [_ev_compression, _ev_ground, _ev_back], max_step, dense)
    reason = _fell_reason_from(sol_a)
    if reason is not None:
        return failed("fell", reason, t_td, a_td, touchdown_state=td_state)
    if sol_a.t_events[0].size == 0:
        return failed("fell", "the stance did not reach maximum compression", t_td, a_td, touchdown_state=td_state)
    t_mc = float(sol_a.t_events[0][0])
    s_mc = np.array(sol_a.y_events[0][0], dtype=float)
    l_min = math.hypot(s_mc[0], s_mc[1])
    compression = l0 - l_min

    k1 = k0
    d_energy = 0.0
    if energy_reference == "ground":
        e_rel = float(stance_energy(params, s_mc, 0.0))  # relative to the landing ground: set ground to 0
        d_energy = e_sys - e_rel
        k1 = k0 + 2.0 * d_energy / (compression * compression)
        if not k1 > 0.0:
            return failed(
                "fell",
                f"the energy to remove ({-d_energy:.6g} J) exceeds the spring energy at maximum compression",
                t_td,
                a_td,
                touchdown_state=td_state,
                max_compression=compression,
                energy_change=d_energy,
            )

    # Phase B: extension with k1, until take-off at l = l0 (or a fall).
    sol_b = _integrate(_stance_rhs(k1 / m, l0, g), t_mc, s_mc, t_max, [ev_to, _ev_ground, _ev_back], max_step, dense)
    common = dict(touchdown_state=td_state, max_compression=compression, stiffness_extension=k1, energy_change=d_energy)
    reason = _fell_reason_from(sol_b)
    if reason is not None:
        return failed("fell", reason, t_td, a_td, **common)
    if sol_b.t_events[0].size == 0:
        return failed("fell", "the stance did not end (no take-off)", t_td, a_td, **common)
    t_to = float(sol_b.t_events[0][0])
    px, py, vx, vy = (float(v) for v in sol_b.y_events[0][0])
    to = TakeoffState(t_to, foot_x + px, h + py, vx, vy, math.atan2(py, -px))
    if vy <= 0.0:
        return StrideResult("no_flight", nan, nan, t_td, a_td, to, reason="lift-off with downward velocity", **common)
    t_up = vy / g
    apex_y = to.y + 0.5 * vy * vy / g
    traj = None
    if return_trajectory:
        traj = _sample_trajectory(params, y0, v0, t_td, foot_x, h, sol_a, sol_b, t_mc, to, t_up, samples)
    return StrideResult(
        "apex", apex_y, vx, t_td, a_td, to, reason="", apex_time=t_to + t_up, trajectory=traj, **common
    )


def _sample_trajectory(params, y0, v0, t_td, foot_x, h, sol_a, sol_b, t_mc, to, t_up, n):
    g = params.gravity
    t1 = np.linspace(0.0, t_td, n)
    ta = np.linspace(t_td, t_mc, n)
    tb = np.linspace(t_mc, to.time, n)
    t3 = np.linspace(to.time, to.time + t_up, n)
    sa = sol_a.sol(ta)
    sb = sol_b.sol(tb)
    dt3 = t3 - to.time
    t = np.concatenate([t1, ta, tb, t3])
    x = np.concatenate([v0 * t1, foot_x + sa[0], foot_x + sb[0], to.x + to.vx * dt3])
    y = np.concatenate([y0 - 0.5 * g * t1**2, h + sa[1], h + sb[1], to.y + to.vy * dt3 - 0.5 * g * dt3**2])
    vx = np.concatenate([np.full(n, v0), sa[2], sb[2], np.full(n, to.vx)])
    vy = np.concatenate([-g * t1, sa[3], sb[3], to.vy - g * dt3])
    phase = np.concatenate([np.zeros(n, int), np.ones(2 * n, int), np.full(n, 2)])
    return Trajectory(t, x, y, vx, vy, phase, foot_x)


# ----------------------------------------------------------------------------------- one stance
STANCE_OUTCOMES = ("takeoff", "fell", "no_contact")


@dataclass(frozen=True)
class StanceResult:
    """One stance of the SMM from a given touchdown state (see :func:`stance_from_touchdown`).

    Positions are of the COM relative to the foot [m] (x forward, y up), velocities of the COM
    [m/s], times [s] from the given state. ``outcome``: ``"takeoff"`` (the leg reached l0 again,
    extending), ``"fell"`` (the COM reached the ground, or stopped before passing over the foot,
    or the stance did not end: ``reason`` says which; the speed check only for a COM moving
    forward at touchdown) or ``"no_contact"`` (the leg was longer
    than l0 and extending: the spring never engaged). Values that do not exist for the outcome
    are NaN.
    """

    outcome: str
    reason: str
    duration: float
    takeoff_position: tuple[float, float]
    takeoff_velocity: tuple[float, float]
    contact_time: float
    max_compression: float
    peak_force: float

    @property
    def ok(self) -> bool:
        """True if the stance ended in a take-off."""
        return self.outcome == "takeoff"


def _pair(name: str, value, unit: str) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise SMMStateError(f"{name}={value!r} is not allowed; it must be two finite numbers (x, y) [{unit}]")
    return _finite(f"{name}[0]", value[0], unit), _finite(f"{name}[1]", value[1], unit)


def _ev_spring_engages(l0: float):
    def ev(_t, s):
        return math.hypot(s[0], s[1]) - l0

    ev.terminal = True
    ev.direction = -1.0
    return ev


def stance_from_touchdown(params: SMMParams, position, velocity, *, stiffness: float | None = None,
                          max_time: float | None = None) -> StanceResult:
    """The SMM's stance (eq. (1), energy conserved) from a touchdown state: the foot fixed at the
    origin, the COM at ``position`` (x, y) [m] relative to it (y > 0) moving at ``velocity`` [m/s].

    This is the SMM a robot's stance embeds: give it the robot's COM state relative to its foot at
    touchdown and compare the take-off it returns with the robot's (``atrias_pin.logs.stances``).
    If the leg is longer than l0 at the start, the COM first flies (ballistic) until the leg is
    compressed to l0, where the spring engages (``contact_time``); a leg longer than l0 and
    extending never engages (``"no_contact"``). ``stiffness``: the leg stiffness [N/m] (default
    ``params.stiffness``); ``max_time`` [s]: give up after it (default 20 half-periods of the
    spring, pi sqrt(m/k)). Integrated with DOP853 at rtol = atol = 1e-12, events by root finding
    on the dense output, as :func:`stride`.

    Raises:
        SMMStateError: ``position`` or ``velocity`` not two finite numbers, or the COM at or below
            the foot (y <= 0).
        SMMParameterError: ``stiffness`` or ``max_time`` not a finite number > 0.
    """
    check_params(params)
    px, py = _pair("position", position, "m")
    vx, vy = _pair("velocity", velocity, "m/s")
    if py <= 0.0:
        raise SMMStateError(f"position={(px, py)!r} m is not allowed: the COM must be above the foot (y > 0)")
    m, l0, g = params.mass, params.rest_length, params.gravity
    k = params.stiffness
    if stiffness is not None:
        if isinstance(stiffness, bool) or not isinstance(stiffness, (int, float, np.floating, np.integer)) \
                or not math.isfinite(float(stiffness)) or float(stiffness) <= 0.0:
            raise SMMParameterError(f"stiffness={stiffness!r} N/m is not allowed; it must be a finite number > 0")
        k = float(stiffness)
    t_scale = math.pi * math.sqrt(m / k)
    if max_time is None:
        t_max = 20.0 * t_scale
    else:
        if isinstance(max_time, bool) or not isinstance(max_time, (int, float, np.floating, np.integer)) \
                or not math.isfinite(float(max_time)) or float(max_time) <= 0.0:
            raise SMMParameterError(f"max_time={max_time!r} s is not allowed; it must be a finite number > 0")
        t_max = float(max_time)
    nan = math.nan

    def result(outcome, reason, duration=nan, pos=(nan, nan), vel=(nan, nan), t_c=nan, comp=nan):
        return StanceResult(outcome, reason, duration, pos, vel, t_c, comp, k * comp if comp == comp else nan)

    s0 = np.array([px, py, vx, vy], dtype=float)
    t0 = 0.0
    if math.hypot(px, py) > l0 * (1.0 + 1e-12):  # flight until the leg is compressed to l0
        if px * vx + py * vy >= 0.0:
            return result("no_contact", "the leg is longer than l0 and extending: the spring never engages")
        # the COM is ballistic: y(t) = y0 + vy t - g t^2 / 2 reaches the ground for sure
        t_ground = (vy + math.sqrt(vy * vy + 2.0 * g * py)) / g
        sol = solve_ivp(lambda _t, s: (s[2], s[3], 0.0, -g), (0.0, t_ground), s0, method="DOP853",
                        rtol=STANCE_RTOL, atol=STANCE_ATOL, events=[_ev_spring_engages(l0)],
                        max_step=t_scale / 40.0)
        if sol.t_events[0].size == 0:
            return result("no_contact", "the leg did not come down to l0 before the COM reached the ground")
        t0 = float(sol.t_events[0][0])
        s0 = np.array(sol.y_events[0][0], dtype=float)
    rhs = _stance_rhs(k / m, l0, g)
    ev_to = _make_ev_takeoff(l0)
    # "fell back" (the forward speed reaching 0 before take-off) only for a COM moving forward
    events = [ev_to, _ev_ground] + ([_ev_back] if vx > 0.0 else [])
    sol = _integrate(rhs, t0, s0, t0 + t_max, events, t_scale / 40.0, True)
    ts = np.linspace(t0, float(sol.t[-1]), 400)
    lengths = np.hypot(*sol.sol(ts)[:2])
    comp = float(max(l0 - lengths.min(), 0.0))
    # refine the deepest sample: where p . v = 0 between its neighbours
    i = int(np.argmin(lengths))
    lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, len(ts) - 1)]
    f = lambda t: float(np.dot(sol.sol(t)[:2], sol.sol(t)[2:]))  # noqa: E731
    if lo < hi and f(lo) < 0.0 < f(hi):
        from scipy.optimize import brentq
        tm = brentq(f, lo, hi, xtol=1e-14)
        comp = float(l0 - np.hypot(*sol.sol(tm)[:2]))
    reason = _fell_reason_from(sol)
    if reason is not None:
        return result("fell", reason, t_c=t0, comp=comp)
    if sol.t_events[0].size == 0:
        return result("fell", "the stance did not end (no take-off)", t_c=t0, comp=comp)
    t_to = float(sol.t_events[0][0])
    qx, qy, ux, uy = (float(v) for v in sol.y_events[0][0])
    return result("takeoff", "", t_to, (qx, qy), (ux, uy), t0, comp)
