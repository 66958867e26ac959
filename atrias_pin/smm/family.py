"""Deadbeat policy families: time-based policies that are deadbeat for ground changes *and* stable.

Why a family.  A time-based policy alpha(t) fixes one angle per touchdown time.  The touchdown time
depends only on the fall height, while the stride's outcome also depends on the apex speed.  So one
alpha(t) can be deadbeat for one family of disturbances only: the ground-deadbeat policy of
:func:`~atrias_pin.smm.synthesis.deadbeat_policy` returns every ground change from the *target* apex
in one stride, but an apex-height error at the same energy (a different speed) comes back multiplied by
the gait's own factor, lambda = d y_next / d y (1.3-1.5 at the gaits we ship, measured in
docs/smm.md): round-off grows by that factor per stride and the model falls on flat ground.  That
factor belongs to the gait, not to the policy: every ground-deadbeat alpha(t) of a gait shares it.

The family removes the second disturbance instead of trading it: in the ``"ground"`` energy
reference every stance restores the energy over the landing ground to E_sys, so every apex the model
reaches lies on the one-parameter set {apex height y above the take-off ground, speed
sqrt(2 (E_sys/m - g y))}.  For each *starting* apex height y_i of a grid the family holds the
ground-deadbeat policy from that apex (every ground change h returns to the target apex above the
landing ground).  At each apex the policy of the apex the model is at is used (``for_apex``: linear
interpolation between the two nearest members, at the same time since apex).  The robot knows that
apex height at take-off (the controller already predicts the apex time from the take-off state), and
the ground stays unobserved: each stride is still a time-based policy.  The result is deadbeat for
ground changes and for apex errors together; the flat-ground return-map multiplier is the
interpolation's residual slope (:meth:`DeadbeatFamily.multiplier`).

Clearance.  Where no deadbeat angle exists (steps up beyond the covered range, whose limit depends on
the apex height), the members can be extended (``clearance``): from the apex, where the foot is at
``clearance`` above the take-off ground, the leg steepens (a quadratic in time that meets the first
deadbeat node, the highest covered ground, with its slope) while the body falls.  A step up to ``clearance`` then lands on the tile's top, off target,
and the next stride corrects it.  Without it the policy holds its first angle there, with the foot
lower at the apex.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import finite_number, integer
from .batch import APEX, stride_batch
from .errors import SMMParameterError, SMMStateError, SMMSynthesisError
from .params import SMMParams, check_params
from .policies import SplinePolicy, is_family, policy_for_apex  # noqa: F401 (re-exported)
from .synthesis import _check_apex_target, _check_branch, _covered_run, _solve_angles, check_ground_range

__all__ = ["DeadbeatFamily", "deadbeat_family", "policy_for_apex", "is_family"]

#: Times per interpolated member policy (resampled on the intersection of the two members' windows).
_RESAMPLE = 96


class DeadbeatFamily:
    """Ground-deadbeat policies indexed by the starting apex height ("ground" energy reference).

    Attributes (SI):
        params: the :class:`~atrias_pin.smm.SMMParams` it was synthesized for.
        apex_height, apex_speed: the target apex [m above the landing ground, m/s].
        system_energy: E_sys [J] = m (v^2/2 + g y) of the target apex, restored in every stance.
        energy_reference: ``"ground"``.
        member_apex: the starting apex heights [m above the take-off ground] of the members.
        members: one :class:`~atrias_pin.smm.policies.SplinePolicy` per member.
        member_ground_covered: (n, 2) ground heights [m] each member returns deadbeat.
        ground_range, clearance: the design inputs.

    Calling the family, ``family(t)``, evaluates the member at the target apex, so it can stand in for
    a single policy where the apex is the target; analyses and the controller call
    :meth:`for_apex` at each apex.
    """

    energy_reference = "ground"

    def __init__(self, params: SMMParams, apex_height: float, apex_speed: float, member_apex,
                 member_times, member_angles, *, ground_range=(math.nan, math.nan),
                 member_ground_covered=None, clearance: float | None = None, source: str = "",
                 design: dict | None = None):
        self.params = check_params(params)
        self.apex_height = float(apex_height)
        self.apex_speed = float(apex_speed)
        self.system_energy = params.apex_energy(self.apex_height, self.apex_speed)
        ys = np.asarray(member_apex, dtype=float)
        if ys.ndim != 1 or ys.size < 2 or np.any(np.diff(ys) <= 0):
            raise SMMParameterError(f"member_apex must hold >= 2 strictly increasing apex heights [m], got {ys!r}")
        if not (len(member_times) == len(member_angles) == ys.size):
            raise SMMParameterError("member_apex, member_times and member_angles must have one entry per member")
        self.member_apex = ys
        self.members = [SplinePolicy(t, a) for t, a in zip(member_times, member_angles)]
        self.ground_range = tuple(float(v) for v in ground_range)
        self.member_ground_covered = (np.full((ys.size, 2), np.nan) if member_ground_covered is None
                                      else np.asarray(member_ground_covered, dtype=float))
        self.clearance = None if clearance is None else float(clearance)
        self.source = source
        #: the synthesis inputs (apex_range, apex_step, n_ground, ...), for checking a stored family
        self.design = dict(design or {})
        if not ys[0] <= self.apex_height <= ys[-1]:
            raise SMMParameterError(f"the target apex {self.apex_height} m lies outside the members' apex heights "
                                    f"[{ys[0]}, {ys[-1]}] m")
        self._target = self.for_apex(self.apex_height)
        self.time_window = self._target.time_window
        self.breakpoints = ()

    # ---------------------------------------------------------------- evaluation
    def for_apex(self, apex_height, apex_speed=None) -> SplinePolicy:
        """The policy alpha(t) [rad] from an apex ``apex_height`` [m] above the take-off ground.

        Linear interpolation, at the same time since apex, between the two members nearest in apex
        height (clamped to the members' range). ``apex_speed`` is accepted for the protocol and not
        used: in the "ground" reference the speed follows from the height and E_sys.
        """
        y = float(apex_height)
        if not math.isfinite(y):
            raise SMMStateError(f"apex_height={apex_height!r} m must be finite")
        ys = self.member_apex
        if y <= ys[0]:
            return self.members[0]
        if y >= ys[-1]:
            return self.members[-1]
        j = int(np.searchsorted(ys, y, side="right") - 1)
        w = (y - ys[j]) / (ys[j + 1] - ys[j])
        # within 1e-6 of a member's apex (relative to the spacing) that member is used as it is: the
        # interpolated angles would differ from it by 1e-6 of the members' difference (~1e-9 rad)
        if w <= 1e-6:
            return self.members[j]
        if w >= 1.0 - 1e-6:
            return self.members[j + 1]
        a, b = self.members[j], self.members[j + 1]
        t0 = max(a.time_window[0], b.time_window[0])
        t1 = min(a.time_window[1], b.time_window[1])
        t = np.linspace(t0, t1, _RESAMPLE)
        return SplinePolicy(t, (1.0 - w) * a(t) + w * b(t))

    def __call__(self, t):
        return self._target(t)

    def rate_bound(self, t0, t1):
        return self._target.rate_bound(t0, t1)

    def rate(self, t):
        return self._target.rate(t)

    def acceleration(self, t):
        return self._target.acceleration(t)

    # ---------------------------------------------------------------- analysis
    def next_apex(self, apex_heights, ground_heights=0.0):
        """Next apex [m above the landing ground] from apexes ``apex_heights`` [m above the take-off
        ground, at E_sys] onto ``ground_heights`` [m], each with its own member (NaN where it fails)."""
        ys = np.atleast_1d(np.asarray(apex_heights, dtype=float))
        hs = np.broadcast_to(np.asarray(ground_heights, dtype=float), ys.shape)
        vs = np.sqrt(np.maximum(2.0 * (self.system_energy / self.params.mass - self.params.gravity * ys), 0.0))
        # stride_batch runs each apex with its own member (one batch per distinct apex height)
        r = stride_batch(self.params, ys, vs, hs, self, energy_reference="ground", system_energy=self.system_energy)
        return np.where(r.outcome == APEX, r.apex_height - hs, np.nan)

    def multiplier(self, step: float = 1e-3) -> float:
        """The flat-ground apex return map's slope d y_next / d y at the target (its eigenvalue).

        Central difference of :meth:`next_apex` over +-``step`` [m] at E_sys; a value below 1 in
        magnitude means apex errors shrink from stride to stride (0 would be deadbeat).
        """
        y = self.apex_height
        lo, hi = self.next_apex([y - step, y + step])
        return float((hi - lo) / (2.0 * step))

    # ---------------------------------------------------------------- data
    def to_arrays(self) -> dict:
        """The family as plain arrays (for ``numpy.savez``); :meth:`from_arrays` reads them back."""
        lengths = np.array([p.node_times.size for p in self.members])
        return {
            "params": np.array([self.params.mass, self.params.stiffness, self.params.rest_length,
                                self.params.gravity]),
            "target": np.array([self.apex_height, self.apex_speed]),
            "member_apex": self.member_apex,
            "lengths": lengths,
            "times": np.concatenate([p.node_times for p in self.members]),
            "angles": np.concatenate([p.node_angles for p in self.members]),
            "ground_range": np.array(self.ground_range),
            "member_ground_covered": self.member_ground_covered,
            "clearance": np.array([np.nan if self.clearance is None else self.clearance]),
            "design": np.array(self.source),
            "design_numbers": np.array([self.design.get("apex_step", np.nan), self.design.get("n_ground", np.nan),
                                        *self.design.get("apex_range", (np.nan, np.nan))], dtype=float),
        }

    @classmethod
    def from_arrays(cls, arrays, source: str | None = None) -> "DeadbeatFamily":
        """Rebuild a family written by :meth:`to_arrays` (``source``: default, its design string)."""
        m, k, l0, g = (float(v) for v in arrays["params"])
        y, v = (float(x) for x in arrays["target"])
        cuts = np.cumsum(arrays["lengths"])[:-1]
        clearance = float(arrays["clearance"][0])
        design = {}
        if "design_numbers" in arrays:
            step, n_ground, lo, hi = (float(v) for v in arrays["design_numbers"])
            design = {"apex_step": step, "n_ground": int(n_ground), "apex_range": (lo, hi)}
        return cls(SMMParams(m, k, l0, g), y, v, arrays["member_apex"],
                   np.split(np.asarray(arrays["times"]), cuts), np.split(np.asarray(arrays["angles"]), cuts),
                   ground_range=tuple(arrays["ground_range"]),
                   member_ground_covered=arrays["member_ground_covered"],
                   clearance=None if math.isnan(clearance) else clearance,
                   source=str(arrays["design"]) if source is None and "design" in arrays else (source or ""),
                   design=design)

    def __repr__(self) -> str:
        ys = self.member_apex
        return (f"DeadbeatFamily(target apex ({self.apex_height} m, {self.apex_speed} m/s), E_sys "
                f"{self.system_energy:.2f} J, {ys.size} members for apexes [{ys[0]:.3f}, {ys[-1]:.3f}] m, "
                f"ground range {self.ground_range}, clearance {self.clearance})")


def deadbeat_family(
    params: SMMParams,
    apex_height: float,
    apex_speed: float,
    ground_range,
    apex_range,
    *,
    apex_step: float = 0.02,
    n_ground: int = 41,
    clearance: float | None = None,
    branch: str = "flat",
    n_angles: int = 48,
) -> DeadbeatFamily:
    """Synthesize a :class:`DeadbeatFamily` (module docstring) in the "ground" energy reference.

    Args:
        params: model parameters.
        apex_height: target apex y_des [m above the landing ground].
        apex_speed: target apex speed [m/s]; E_sys = m (v^2/2 + g y_des).
        ground_range: (low, high) ground changes [m] each member covers where it can.
        apex_range: (low, high) starting apex heights [m above the take-off ground] of the members;
            it must contain ``apex_height`` and stay below E_sys / (m g).
        apex_step: spacing of the members [m], > 0.
        n_ground: ground heights per member, >= 4.
        clearance: optional foot clearance [m above the take-off ground] for steps up beyond the
            deadbeat range (module docstring); None holds the first angle there.
        branch, n_angles: as for :func:`~atrias_pin.smm.synthesis.deadbeat_policy`.

    Raises:
        SMMGroundRangeError: a bad ``ground_range`` or ``apex_range``; SMMStateError: a bad target;
        SMMParameterError: bad counts or steps; SMMSynthesisError: no member around the target.
    """
    check_params(params)
    _check_branch(branch)
    y_des, v_des = _check_apex_target(apex_height, apex_speed)
    g_lo, g_hi = check_ground_range(ground_range)
    a_lo, a_hi = check_ground_range(apex_range)
    apex_step = finite_number("apex_step", apex_step, minimum=0.0, min_inclusive=False, unit="m",
                              error=SMMParameterError)
    n_ground = integer("n_ground", n_ground, minimum=4, error=SMMParameterError)
    n_angles = integer("n_angles", n_angles, minimum=4, error=SMMParameterError)
    if clearance is not None:
        clearance = finite_number("clearance", clearance, unit="m", error=SMMParameterError)
    e_sys = params.apex_energy(y_des, v_des)
    m, g, l0 = params.mass, params.gravity, params.rest_length
    if not a_lo <= y_des <= a_hi:
        raise SMMStateError(f"apex_range={apex_range!r} m must contain the target apex_height={y_des!r} m")
    if a_hi >= e_sys / (m * g):
        raise SMMStateError(f"apex_range high={a_hi!r} m reaches the height {e_sys / (m * g):.6g} m where "
                            f"E_sys = {e_sys:.6g} J leaves no forward speed; the range must stay below it")
    n_members = int(math.floor((a_hi - a_lo) / apex_step + 1e-9)) + 1
    ys = a_lo + apex_step * np.arange(n_members)
    if not np.any(np.isclose(ys, y_des, atol=1e-12)):  # the target is always a member
        ys = np.sort(np.append(ys, y_des))
    hs = np.linspace(g_lo, g_hi, n_ground)
    Y = np.repeat(ys, hs.size)
    H = np.tile(hs, ys.size)
    V = np.sqrt(2.0 * (e_sys / m - g * Y))
    alpha, t_td, _ = _solve_angles(params, Y, V, H, y_des + H, H + 1e3 * (Y - y_des), 0.0, "ground", branch,
                                   n_angles, 200, 1e-10)
    alpha = alpha.reshape(ys.size, hs.size)
    t_td = t_td.reshape(ys.size, hs.size)
    keep_y, times, angles, covered = [], [], [], []
    ref_i = int(np.argmin(np.abs(hs)))
    for i, y in enumerate(ys):
        ok = np.isfinite(alpha[i]) & np.isfinite(t_td[i])
        run = _covered_run(ok, t_td[i], ref_i, decreasing=True)
        if run is None or run[1] - run[0] < 4:
            continue
        sel = np.arange(*run)
        h_n, t_n, a_n = hs[sel], t_td[i, sel], alpha[i, sel]
        h_max = float(h_n.max())
        if clearance is not None and clearance > h_max and y - clearance > 0.0:
            # from the apex (foot at ``clearance``) to the last deadbeat node, linearly in time: the
            # leg steepens while the body falls, so the ground met, y - g t^2/2 - l0 sin alpha(t),
            # falls monotonically from ``clearance`` to h_max
            i_last = int(np.argmax(h_n))
            t_last, a_last = float(t_n[i_last]), float(a_n[i_last])
            a_top = math.asin(min(1.0, (y - clearance) / l0))
            if a_top < a_last and t_last > 0.0:
                # alpha(t) = a_top + b t + c t^2 meets the first deadbeat node with its slope s (so the
                # spline through all nodes does not ring at the join); alpha' falls from b to s >= 0
                nxt = np.argsort(t_n)[:2]
                s_join = max(float(np.diff(a_n[nxt])[0] / np.diff(t_n[nxt])[0]), 0.0)
                span = a_last - a_top
                c = (s_join * t_last - span) / t_last**2
                b = 2.0 * span / t_last - s_join
                t_e = np.linspace(0.0, t_last, 9)[:-1]
                a_e = a_top + b * t_e + c * t_e**2
                t_n, a_n = np.concatenate([t_n, t_e]), np.concatenate([a_n, a_e])
        order = np.argsort(t_n)
        t_n, a_n = t_n[order], a_n[order]
        distinct = np.concatenate([[True], np.diff(t_n) > 1e-12])
        keep_y.append(float(y))
        times.append(t_n[distinct])
        angles.append(a_n[distinct])
        covered.append((float(h_n.min()), h_max))
    keep_y = np.array(keep_y)
    # the members must form one contiguous run of the grid around the target
    if keep_y.size < 2 or not np.any(np.isclose(keep_y, y_des, atol=1e-12)):
        raise SMMSynthesisError(
            f"no deadbeat member at the target apex {y_des} m ({v_des} m/s, E_sys {e_sys:.2f} J) over "
            f"ground {ground_range!r} m; the gait cannot be made deadbeat there")
    grid_index = {float(y): i for i, y in enumerate(ys)}
    idx = np.array([grid_index[float(y)] for y in keep_y])
    t_i = int(np.flatnonzero(np.isclose(keep_y, y_des, atol=1e-12))[0])
    lo_i = t_i
    while lo_i > 0 and idx[lo_i - 1] == idx[lo_i] - 1:
        lo_i -= 1
    hi_i = t_i
    while hi_i < idx.size - 1 and idx[hi_i + 1] == idx[hi_i] + 1:
        hi_i += 1
    s = slice(lo_i, hi_i + 1)
    if hi_i - lo_i < 1:
        raise SMMSynthesisError(f"fewer than 2 contiguous deadbeat members around the target apex {y_des} m")
    return DeadbeatFamily(params, y_des, v_des, keep_y[s], times[s], angles[s], ground_range=(g_lo, g_hi),
                          member_ground_covered=np.array(covered[s]), clearance=clearance,
                          source=f"deadbeat_family(apex_range={apex_range}, apex_step={apex_step}, "
                                 f"n_ground={n_ground}, clearance={clearance})",
                          design={"apex_range": (a_lo, a_hi), "apex_step": apex_step, "n_ground": n_ground})
