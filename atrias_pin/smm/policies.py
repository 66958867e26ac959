"""Time-based swing-leg policies alpha(t) of the spring-mass model (paper section II).

A policy gives the leg angle alpha [rad] the swing leg holds at time t [s] after the apex of the flight
phase.  alpha is measured at the foot from the ground *ahead* to the leg (eq. (1)): alpha = pi/2 is a
vertical leg, alpha < pi/2 puts the foot ahead of the centre of mass (COM).

The protocol (:class:`SwingLegPolicy`) is small:

- ``policy(t)`` accepts a float or a numpy array of times [s] and returns alpha [rad] of the same shape;
- ``policy.time_window = (t_start, t_end)`` [s] is where alpha(t) is specified.  The stride holds the leg
  at alpha(t_start) for 0 <= t < t_start (the leg waits in its first configuration; the paper's swing
  control reaches alpha*(0) before the apex) and reports ``no_touchdown`` when the foot has not reached
  the ground by t_end (``inf`` for policies defined for all times).

Two optional members make the touchdown search exact and fast (all built-in policies have them; any
callable can be wrapped with :func:`as_policy`):

- ``policy.rate_bound(t0, t1)``: an upper bound of |d alpha/dt| [rad/s] on [t0, t1] (arrays allowed);
- ``policy.breakpoints``: times [s] where alpha may jump.

Built-ins: :class:`ConstantAnglePolicy` (fixed angle of attack), :class:`RetractionPolicy`
(swing-leg retraction at constant angular rate, Seyfarth, Geyer & Herr 2003), :class:`PolynomialPolicy`
(a polynomial held at a final angle after a switch time) with the preset :data:`PAPER_POLICY`, and
:class:`SplinePolicy` (returned by the deadbeat synthesis).
"""

from __future__ import annotations

import math
from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np
from scipy.interpolate import CubicSpline

from .errors import SMMPolicyError

__all__ = [
    "SwingLegPolicy",
    "ConstantAnglePolicy",
    "RetractionPolicy",
    "PolynomialPolicy",
    "SplinePolicy",
    "CallablePolicy",
    "ShiftedPolicy",
    "PAPER_POLICY",
    "PAPER_POLICY_COEFFICIENTS",
    "PAPER_POLICY_SWITCH_TIME",
    "PAPER_POLICY_FINAL_ANGLE",
    "as_policy",
    "is_family",
    "policy_for_apex",
]


@runtime_checkable
class SwingLegPolicy(Protocol):
    """What the stride needs from a swing-leg policy: ``alpha(t)`` [rad] for t [s] since apex."""

    time_window: tuple[float, float]

    def __call__(self, t: float | np.ndarray) -> float | np.ndarray:  # pragma: no cover - protocol
        ...


def _check_window(t_start: float, t_end: float) -> tuple[float, float]:
    t_start = float(t_start)
    t_end = float(t_end)
    if not math.isfinite(t_start) or t_start < 0.0:
        raise SMMPolicyError(f"time_window start={t_start!r} s is not allowed; it must be finite and >= 0 s")
    if math.isnan(t_end) or t_end <= t_start:
        raise SMMPolicyError(
            f"time_window=({t_start!r}, {t_end!r}) s is empty or inverted; the end must be > the start (inf allowed)"
        )
    return t_start, t_end


class _BasePolicy:
    """Shared helpers: scalar in, scalar out; arrays in, arrays out."""

    time_window: tuple[float, float] = (0.0, math.inf)
    breakpoints: tuple[float, ...] = ()

    def _evaluate(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, t):
        arr = np.asarray(t, dtype=float)
        out = self._evaluate(arr)
        if arr.ndim == 0:
            return float(out)
        return out

    def rate(self, t):
        """d alpha/dt [rad/s] at t [s] (analytic)."""
        raise NotImplementedError


class ConstantAnglePolicy(_BasePolicy):
    """A fixed angle of attack: alpha(t) = angle [rad] for all t >= 0 (the classic SMM, Seyfarth et al. 2002).

    Args:
        angle: leg angle from the ground ahead [rad], in (0, pi).
    """

    def __init__(self, angle: float):
        angle = float(angle)
        if not (0.0 < angle < math.pi):
            raise SMMPolicyError(f"angle={angle!r} rad is not allowed; a leg angle must be in (0, pi) rad")
        self.angle = angle
        self.time_window = (0.0, math.inf)

    def _evaluate(self, t):
        return np.full(np.shape(t), self.angle)

    def rate(self, t):
        return np.zeros(np.shape(t)) if np.ndim(t) else 0.0

    def rate_bound(self, t0, t1):
        return np.zeros(np.broadcast(np.asarray(t0), np.asarray(t1)).shape)

    def __repr__(self) -> str:
        return f"ConstantAnglePolicy(angle={self.angle!r})"


class RetractionPolicy(_BasePolicy):
    """Swing-leg retraction at a constant angular rate (Seyfarth, Geyer & Herr 2003, their Fig. 1).

    alpha(t) = initial_angle + rate * t [rad], t [s] since apex.  A positive rate rotates the leg
    backward (toward vertical), which is retraction.

    Args:
        initial_angle: alpha at the apex, their retraction angle alpha_R [rad], in (0, pi).
        rate: retraction speed omega_R [rad/s] (finite).
        t_end: end of the time window [s] (default: unbounded).
    """

    def __init__(self, initial_angle: float, rate: float, t_end: float = math.inf):
        initial_angle = float(initial_angle)
        rate = float(rate)
        if not (0.0 < initial_angle < math.pi):
            raise SMMPolicyError(
                f"initial_angle={initial_angle!r} rad is not allowed; a leg angle must be in (0, pi) rad"
            )
        if not math.isfinite(rate):
            raise SMMPolicyError(f"rate={rate!r} rad/s is not allowed; the retraction rate must be finite")
        self.initial_angle = initial_angle
        self.retraction_rate = rate
        self.time_window = _check_window(0.0, t_end)

    def _evaluate(self, t):
        return self.initial_angle + self.retraction_rate * t

    def rate(self, t):
        return np.full(np.shape(t), self.retraction_rate) if np.ndim(t) else self.retraction_rate

    def rate_bound(self, t0, t1):
        return np.full(np.broadcast(np.asarray(t0), np.asarray(t1)).shape, abs(self.retraction_rate))

    def __repr__(self) -> str:
        return f"RetractionPolicy(initial_angle={self.initial_angle!r}, rate={self.retraction_rate!r})"


class ShiftedPolicy(_BasePolicy):
    """``policy`` turned by a constant ``offset`` [rad]: alpha(t) = policy(t) + offset, with the same
    time window, breakpoints, rate and rate bound (see :func:`atrias_pin.smm.energy_angle_shift`).
    The wrapped policy must be a built-in one or come from :func:`as_policy`."""

    def __init__(self, policy, offset: float):
        offset = float(offset)
        if not math.isfinite(offset):
            raise SMMPolicyError(f"offset={offset!r} rad is not allowed; it must be finite")
        policy = as_policy(policy)
        self.policy, self.offset = policy, offset
        self.time_window = policy.time_window
        self.breakpoints = tuple(getattr(policy, "breakpoints", ()))
        if hasattr(policy, "acceleration"):  # alpha'' where the wrapped policy has it: the offset is constant
            self.acceleration = policy.acceleration

    def _evaluate(self, t):
        return np.asarray(self.policy(t), dtype=float) + self.offset

    def rate(self, t):
        return self.policy.rate(t)

    def rate_bound(self, t0, t1):
        return self.policy.rate_bound(t0, t1)

    def __repr__(self) -> str:
        return f"ShiftedPolicy({self.policy!r}, offset={self.offset!r})"


def _horner(c, x: float) -> float:
    """numpy.polynomial.polynomial.polyval(x, c) for a float x (the same operations)."""
    c0 = c[-1] + x * 0
    for i in range(2, len(c) + 1):
        c0 = c[-i] + c0 * x
    return c0


class PolynomialPolicy(_BasePolicy):
    """alpha(t) = p(t) for t < switch_time, then a constant final angle [rad].

    Args:
        coefficients: polynomial coefficients, highest power first (``numpy.polyval`` order), so that
            alpha(t) = c[0] t^n + ... + c[n] [rad] with t in s.
        switch_time: time [s] after which the leg is held at ``final_angle`` (``inf``: never).
        final_angle: the held angle [rad]; default: p(switch_time) (continuous).
        t_end: end of the time window [s] (default unbounded).
    """

    def __init__(
        self,
        coefficients: Sequence[float],
        switch_time: float = math.inf,
        final_angle: float | None = None,
        t_end: float = math.inf,
    ):
        c = np.asarray(coefficients, dtype=float).ravel()
        if c.size == 0 or not np.all(np.isfinite(c)):
            raise SMMPolicyError(f"coefficients={coefficients!r} must be a non-empty sequence of finite numbers")
        switch_time = float(switch_time)
        if math.isnan(switch_time) or switch_time <= 0.0:
            raise SMMPolicyError(f"switch_time={switch_time!r} s is not allowed; it must be > 0 s (inf allowed)")
        self.coefficients = c
        self._p = np.polynomial.Polynomial(c[::-1])
        self._dp = self._p.deriv()
        self._ddp = self._dp.deriv()
        # critical points of p' (where |p'| can peak inside an interval)
        if self._ddp.degree() >= 1 and np.any(self._ddp.coef != 0):
            r = self._ddp.roots()
            self._crit = np.real(r[np.abs(np.imag(r)) < 1e-12])
        else:
            self._crit = np.zeros(0)
        self.switch_time = switch_time
        if final_angle is None:
            final_angle = float(self._p(switch_time)) if math.isfinite(switch_time) else float("nan")
        self.final_angle = float(final_angle)
        self.time_window = _check_window(0.0, t_end)
        self.breakpoints = (switch_time,) if math.isfinite(switch_time) else ()

    def _evaluate(self, t):
        return np.where(t < self.switch_time, self._p(t), self.final_angle)

    def _scalar_coefficients(self):
        """(p, p') coefficients (lowest power first) for the float evaluation of a scalar time, or
        None where numpy's evaluation maps the argument (a domain other than the window)."""
        sc = getattr(self, "_scalar_coef", False)
        if sc is False:
            identity = all(tuple(map(float, q.mapparms())) == (0.0, 1.0) for q in (self._p, self._dp))
            sc = self._scalar_coef = ((self._p.coef.tolist(), self._dp.coef.tolist()) if identity else None)
        return sc

    def __call__(self, t):
        if type(t) is float:  # numpy's Horner scheme (polyval), in floats
            sc = self._scalar_coefficients()
            if sc is not None:
                return _horner(sc[0], t) if t < self.switch_time else self.final_angle
        return super().__call__(t)

    def rate(self, t):
        if type(t) is float:
            sc = self._scalar_coefficients()
            if sc is not None:
                return _horner(sc[1], t) if t < self.switch_time else 0.0
        arr = np.asarray(t, dtype=float)
        out = np.where(arr < self.switch_time, self._dp(arr), 0.0)
        return float(out) if arr.ndim == 0 else out

    def rate_bound(self, t0, t1):
        """Exact max of |p'| on [t0, t1] clipped to the polynomial part [rad/s] (0 after the switch)."""
        t0 = np.asarray(t0, dtype=float)
        t1 = np.asarray(t1, dtype=float)
        a = np.minimum(t0, self.switch_time)
        b = np.minimum(t1, self.switch_time)
        best = np.maximum(np.abs(self._dp(a)), np.abs(self._dp(b)))
        for tc in self._crit:
            inside = (tc > a) & (tc < b)
            best = np.where(inside, np.maximum(best, abs(self._dp(tc))), best)
        return np.where(t0 >= self.switch_time, 0.0, best)

    def __repr__(self) -> str:
        return (
            f"PolynomialPolicy(coefficients={self.coefficients.tolist()!r}, switch_time={self.switch_time!r}, "
            f"final_angle={self.final_angle!r})"
        )


class SplinePolicy(_BasePolicy):
    """A C2 cubic spline alpha(t) through nodes (t_i, alpha_i), defined on [t_0, t_n].

    Used by :func:`atrias_pin.smm.synthesis.deadbeat_policy`.  Before t_0 the stride holds alpha(t_0)
    (see the module docstring); after t_n the policy is undefined (``no_touchdown``).

    Args:
        times: strictly increasing node times [s], >= 0, at least 2.
        angles: node angles [rad] (finite).
    """

    def __init__(self, times: Sequence[float], angles: Sequence[float]):
        t = np.asarray(times, dtype=float)
        a = np.asarray(angles, dtype=float)
        if t.ndim != 1 or t.size < 2 or t.shape != a.shape:
            raise SMMPolicyError(f"times and angles must be 1-D arrays of the same length >= 2, got {t.shape}, {a.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a))):
            raise SMMPolicyError("times and angles must be finite")
        if np.any(np.diff(t) <= 0.0) or t[0] < 0.0:
            raise SMMPolicyError(f"times must be >= 0 s and strictly increasing, got {t!r}")
        self.node_times = t
        self.node_angles = a
        self._spline = CubicSpline(t, a, bc_type="not-a-knot")
        self._dspline = self._spline.derivative()
        self._ddspline = self._spline.derivative(2)
        self.time_window = (float(t[0]), float(t[-1]))
        # exact max |alpha'| per piece: alpha' is quadratic on each piece
        c = self._spline.c  # shape (4, n-1), alpha = sum c[k] (t - t_i)^(3-k)
        h = np.diff(t)
        d0 = np.abs(c[2])  # alpha' at the left end
        d1 = np.abs(3 * c[0] * h**2 + 2 * c[1] * h + c[2])  # at the right end
        with np.errstate(divide="ignore", invalid="ignore"):
            tv = np.where(c[0] != 0, -c[1] / (3 * c[0]), -1.0)  # vertex of alpha'
        inside = (tv > 0) & (tv < h)
        dv = np.where(inside, np.abs(3 * c[0] * tv**2 + 2 * c[1] * tv + c[2]), 0.0)
        self._piece_max = np.maximum(np.maximum(d0, d1), dv)
        self._global_max = float(self._piece_max.max())

    def _evaluate(self, t):
        tc = np.clip(t, self.time_window[0], self.time_window[1])
        return self._spline(tc)

    def rate(self, t):
        arr = np.asarray(t, dtype=float)
        inside = (arr >= self.time_window[0]) & (arr <= self.time_window[1])
        out = np.where(inside, self._dspline(np.clip(arr, *self.time_window)), 0.0)
        return float(out) if arr.ndim == 0 else out

    def acceleration(self, t):
        """alpha'' [rad/s^2] of the spline inside its window (0 outside, where the angle is held)."""
        arr = np.asarray(t, dtype=float)
        inside = (arr >= self.time_window[0]) & (arr <= self.time_window[1])
        out = np.where(inside, self._ddspline(np.clip(arr, *self.time_window)), 0.0)
        return float(out) if arr.ndim == 0 else out

    def rate_bound(self, t0, t1):
        """Upper bound of |alpha'| on [t0, t1] [rad/s]: exact per-piece maxima, global max across >2 pieces."""
        t0 = np.asarray(t0, dtype=float)
        t1 = np.asarray(t1, dtype=float)
        n = self._piece_max.size
        i0 = np.clip(np.searchsorted(self.node_times, t0, side="right") - 1, 0, n - 1)
        i1 = np.clip(np.searchsorted(self.node_times, t1, side="right") - 1, 0, n - 1)
        near = np.maximum(self._piece_max[i0], self._piece_max[i1])
        return np.where(i1 - i0 <= 1, near, self._global_max)

    def __repr__(self) -> str:
        return f"SplinePolicy(<{self.node_times.size} nodes on [{self.time_window[0]:.4f}, {self.time_window[1]:.4f}] s>)"


class CallablePolicy(_BasePolicy):
    """Wraps a user callable alpha(t) [rad] as a policy (see :func:`as_policy`)."""

    def __init__(
        self,
        func: Callable,
        time_window: tuple[float, float] = (0.0, math.inf),
        max_rate: float | None = None,
        breakpoints: Sequence[float] = (),
        estimate_horizon: float = 5.0,
    ):
        self._func = func
        self.time_window = _check_window(*time_window)
        self.breakpoints = tuple(float(b) for b in breakpoints)
        if max_rate is None:
            t0, t1 = self.time_window
            t1 = min(t1, t0 + estimate_horizon)
            ts = np.linspace(t0, t1, 20001)
            vals = np.array([float(func(tt)) for tt in ts])
            if not np.all(np.isfinite(vals)):
                bad = int(np.flatnonzero(~np.isfinite(vals))[0])
                raise SMMPolicyError(f"the policy returned alpha={vals[bad]!r} at t={ts[bad]!r} s; alpha must be finite")
            slopes = np.abs(np.diff(vals)) / np.diff(ts)
            # Safety factor 2 plus a floor: the estimate stands in for an analytic bound.
            max_rate = 2.0 * float(slopes.max()) + 1e-3
            self.rate_estimated = True
        else:
            max_rate = float(max_rate)
            if not math.isfinite(max_rate) or max_rate < 0:
                raise SMMPolicyError(f"max_rate={max_rate!r} rad/s is not allowed; it must be finite and >= 0")
            self.rate_estimated = False
        self.max_rate = max_rate

    def _evaluate(self, t):
        if t.ndim == 0:
            return np.asarray(float(self._func(float(t))))
        try:
            out = np.asarray(self._func(t), dtype=float)
            if out.shape == t.shape:
                return out
        except Exception:  # noqa: BLE001 - fall back to scalar calls for scalar-only callables
            pass
        return np.array([float(self._func(float(tt))) for tt in t.ravel()]).reshape(t.shape)

    def rate_bound(self, t0, t1):
        return np.full(np.broadcast(np.asarray(t0), np.asarray(t1)).shape, self.max_rate)

    def __repr__(self) -> str:
        return f"CallablePolicy({self._func!r}, time_window={self.time_window!r}, max_rate={self.max_rate!r})"


def as_policy(policy, time_window: tuple[float, float] | None = None, max_rate: float | None = None):
    """Return ``policy`` as an object with ``time_window``, ``rate_bound`` and ``breakpoints``.

    A built-in policy is returned unchanged.  A plain callable alpha(t) [rad] (t in s since apex) is
    wrapped in :class:`CallablePolicy`; give ``max_rate`` (a bound of |d alpha/dt| in rad/s) when you know
    it: without it the bound is estimated from 20001 samples (x2 safety), and the touchdown search's
    guarantee not to skip a crossing then rests on that estimate.

    Raises:
        SMMPolicyError: if ``policy`` is not callable or its window is empty/inverted.
    """
    if isinstance(policy, _BasePolicy) and time_window is None and max_rate is None:
        return policy
    if not callable(policy):
        raise SMMPolicyError(f"policy={policy!r} is not callable; a policy is a callable alpha(t) [rad]")
    if time_window is None:
        time_window = tuple(getattr(policy, "time_window", (0.0, math.inf)))
    if max_rate is None and hasattr(policy, "rate_bound"):
        wrapped = CallablePolicy(policy, time_window, max_rate=0.0, breakpoints=getattr(policy, "breakpoints", ()))
        wrapped.rate_bound = policy.rate_bound  # type: ignore[method-assign]
        return wrapped
    return CallablePolicy(policy, time_window, max_rate=max_rate, breakpoints=getattr(policy, "breakpoints", ()))


def is_family(policy) -> bool:
    """True for a policy family (an object with ``for_apex``) rather than one alpha(t)."""
    return callable(getattr(policy, "for_apex", None))


def policy_for_apex(policy, apex_height, apex_speed=None):
    """The alpha(t) to use from an apex ``apex_height`` [m] above the take-off ground.

    A family gives its member for that apex; any other policy is returned as it is.
    """
    return policy.for_apex(apex_height, apex_speed) if is_family(policy) else policy



PAPER_POLICY_COEFFICIENTS = (12.835, -2.9736, 1.9343, 1.1389)
"""alpha*(t) = 12.835 t^3 - 2.9736 t^2 + 1.9343 t + 1.1389 [rad], t [s] after apex (paper section III-B-2)."""

PAPER_POLICY_SWITCH_TIME = 0.33124891
"""[s] The authors' controller holds 110 deg from this time on (parameters sheet section 7e); the
polynomial reaches 110 deg there (continuous to 7e-9 rad)."""

PAPER_POLICY_FINAL_ANGLE = math.radians(110.0)

PAPER_POLICY = PolynomialPolicy(
    PAPER_POLICY_COEFFICIENTS, switch_time=PAPER_POLICY_SWITCH_TIME, final_angle=PAPER_POLICY_FINAL_ANGLE
)
"""The paper's swing-leg policy alpha*(t) = 12.835 t^3 - 2.9736 t^2 + 1.9343 t + 1.1389 [rad] for
t < 0.33124891 s after apex, then 110 deg, as the authors' controller does (atrias-controller @ b06622a,
parameters sheet section 7e).  It crosses the vertical (pi/2) at t = 0.22540 s."""
