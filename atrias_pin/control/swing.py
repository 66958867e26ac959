"""Swing-leg control: joint targets of eqs. (6)-(8), cubic trajectories to the apex configuration,
the secondary leg's mirroring and retraction, and the position PD of Fig. 6 (paper III-C2; sheet
7e, 7f).

* Targets (eqs. 7-8, :func:`virtual_leg_targets`, which is :func:`atrias_pin.model.swing_leg_targets`
  for the paper's COM offset d (sin theta, cos theta), and takes a measured COM offset and the foot
  radius too): for a virtual-leg angle alpha* (rad, from the ground ahead), the rest length l0, the
  trunk pitch theta and the COM position relative to the hip, the hip angle phi* (relative to the
  trunk) and leg length l*; then eq. (6) (CMU sign):
  theta_f/b* = phi* -+ arccos(l*/2 l_s). Limits: l* in [0.4, 0.93] m (the preset's
  ``leg_length_limits``; CTRL-0315's 0.97 m let the extended leg overshoot into its stop), phi* in
  [130, 230] deg, theta_f* in [85, 216] deg, theta_b* in [146, 277] deg (applied in that order; a
  clipped segment angle changes l* and phi*, which are recomputed from the clipped pair).
* Cubics (:class:`CubicTrajectory`): l*(t) and phi*(t) on [0, t_a] matching the initial and final
  positions and velocities; t_a is the anticipated time to apex (at least ``min_time_to_apex``).
* Secondary leg (:func:`mirror_leg_angle`): the paper's phi_s* = 2 pi - phi_p* mirrors the leg about
  the trunk's centreline (Fig. 7A) -- the default, ``mirror = "trunk"``; ``"vertical"`` mirrors the
  global angle about the vertical, gamma_s = 2 pi - gamma_p (phi_s = 2 pi - 2 theta - phi_p);
  ``"code"`` is CTRL-0315's wiring, phi_s = 2 pi - (theta + phi_p), the global mirror sent as a
  relative angle, which is neither mirror unless theta = 0 (it puts the secondary's global angle at
  2 pi - gamma_p + theta). Length (:func:`secondary_leg_length`): the paper's constant 0.7 m, or
  the code's L_p - 0.15 m clamped to [0.65, 0.80] m. With ``clearance_rule = "ground"`` (ours) its
  length is then capped by :func:`clearance_length`, so that its foot stays ``foot_clearance`` above
  the stance foot's ground (while the primary is in stance) or the last take-off's (in flight): on
  ground that may rise by up to that much under a foot passing below the hip, and behind a down-step
  where the rear foot is still over the higher tile.
* Position PD per segment (:class:`SwingPD`): tau = kp (theta* - theta) + kd (thetadot* - thetadot)
  + I_r thetadd* + a sign(thetadot*) + b, then the 27 Hz notch and the torque limit; kp = 3000 N m/rad,
  kd = 120 N m s/rad, I_r = 3.75 kg m^2, a and b per actuator (COMMON-0315). With the compiled core
  built (``$ATRIAS_CONTROL_BACKEND``, as the other controller kernels) :meth:`SwingPD.step` runs in
  its ``SwingPDCore``, a line-by-line port of :meth:`SwingPD._step_python` (the reference).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._compiled import compiled_control_class, four
from .filters import Notch
from .params import SEA_ACTUATOR_NAMES, ControlParams, SwingParams, load_control_params


# --------------------------------------------------------------------------------- targets
def apply_leg_limits(leg_length: float, leg_angle: float, params: SwingParams,
                     segment_length: float = 0.5):
    """Leg length and angle limits, then the segment command limits (see the module docstring).
    Returns (L, phi, theta_front, theta_back) in m and rad."""
    lo, hi = params.leg_length_limits
    L = min(max(float(leg_length), lo), hi)
    alo, ahi, flo, fhi, blo, bhi = _limits_rad(params)
    phi = min(max(float(leg_angle), alo), ahi)
    half = math.acos(L / (2.0 * segment_length))
    tf, tb = phi - half, phi + half
    tf2, tb2 = min(max(tf, flo), fhi), min(max(tb, blo), bhi)
    if tf2 != tf or tb2 != tb:
        rho = tb2 - tf2
        L, phi = 2.0 * segment_length * math.cos(0.5 * rho), 0.5 * (tf2 + tb2)
    return L, phi, tf2, tb2


_LIMITS_RAD: dict = {}


def _limits_rad(params: SwingParams) -> tuple[float, ...]:
    """(phi lo, hi, theta_f lo, hi, theta_b lo, hi) in rad from the degrees of ``params``."""
    key = (tuple(params.leg_angle_deg), tuple(params.front_deg), tuple(params.back_deg))
    r = _LIMITS_RAD.get(key)
    if r is None:
        r = _LIMITS_RAD[key] = tuple(math.radians(x) for x in key[0] + key[1] + key[2])
    return r


def virtual_leg_targets(alpha, rest_length: float, pitch: float, com_offset=None,
                        com_hip_distance: float = 0.1, foot_radius: float = 0.0, lever: float = 1.0):
    """Eqs. (7)-(8), generalised: hip angle phi* (rad, relative to the trunk, in [0, 2 pi)) and leg
    length l* (m) that put the foot's contact point on the virtual leg of angle ``alpha`` (rad, from
    the ground ahead) and length ``rest_length`` from the COM.

    ``com_offset`` (x, y): the COM relative to the hip in the sagittal frame (m); None gives the
    paper's d (sin theta, cos theta) with d = ``com_hip_distance`` (then this is exactly
    :func:`atrias_pin.model.swing_leg_targets`). ``foot_radius`` r (m): the contact point lies r below
    the leg's end (the foot sphere's centre, which the four-bar places), so the end is put at
    contact + (0, r). ``lever``: the leg's distance from the boom post over the COM's (see
    :class:`~atrias_pin.control.estimation.LegEstimate`): the sagittal horizontal offset is lever
    times longer in the leg's own plane (1: the planar case). Vectorised over ``alpha``.
    """
    a = np.asarray(alpha, dtype=float)
    if com_offset is None:
        ox, oy = com_hip_distance * math.sin(pitch), com_hip_distance * math.cos(pitch)
    else:
        ox, oy = float(com_offset[0]), float(com_offset[1])
    fx = lever * (ox + rest_length * np.cos(a))  # leg end relative to the hip, in the leg's plane
    fy = oy - rest_length * np.sin(a) + foot_radius
    length = np.hypot(fx, fy)
    gamma = np.arctan2(fx, fy)  # foot - hip = L (sin gamma, cos gamma)
    phi = np.mod(gamma - pitch, 2.0 * math.pi)  # atan2's cut would be the leg straight down
    return phi, length


def alpha_joint_targets(alpha: float, pitch: float, params: SwingParams, rest_length: float,
                        segment_length: float = 0.5, com_offset=None, foot_radius: float = 0.0):
    """Eqs. (6)-(8) with the limits: (L*, phi*, theta_f*, theta_b*) for the virtual-leg angle
    ``alpha`` (rad) at trunk pitch ``pitch`` (rad) and rest length ``rest_length`` (m); the COM
    relative to the hip is ``com_offset`` or d (sin theta, cos theta) with d =
    ``params.com_hip_distance`` (see :func:`virtual_leg_targets`)."""
    phi, L = virtual_leg_targets(alpha, rest_length, pitch, com_offset, params.com_hip_distance,
                                 foot_radius)
    return apply_leg_limits(float(L), float(phi), params, segment_length)


def alpha_leg_rates(alpha: float, alpha_rate: float, alpha_acceleration: float, pitch: float,
                    params: SwingParams, rest_length: float, com_offset=None, foot_radius: float = 0.0,
                    lever: float = 1.0):
    """(L*, phi*) and their first and second time derivatives for alpha(t) at fixed trunk pitch and
    COM offset, in closed form: with the leg's end relative to the hip
    f(alpha) = (lever (o_x + l0 cos alpha), o_y - l0 sin alpha + r) (:func:`virtual_leg_targets`),
    f' = (-lever l0 sin alpha, -l0 cos alpha), f'' = (-lever l0 cos alpha, l0 sin alpha),
    L = |f|, L' = f.f' / L, L'' = (|f'|^2 + f.f'' - L'^2) / L, and gamma = atan2(f_x, f_y),
    gamma' = (f_y f_x' - f_x f_y') / L^2, gamma'' = (f_y f_x'' - f_x f_y'') / L^2 - 2 gamma' L' / L
    (phi = gamma - theta, so phi' = gamma'); then the chain rule, Ld = L' alphad,
    Ldd = L'' alphad^2 + L' alphadd (the same for phi). Every term is a product of quantities known
    to a few ulps: the rates carry the round-off of L and phi, not an amplification of it (a
    central difference's second derivative divides it by step^2). Returns ((L, Ld, Ldd),
    (phi, phid, phidd)), limits not applied."""
    if com_offset is None:
        d = params.com_hip_distance
        ox, oy = d * math.sin(pitch), d * math.cos(pitch)
    else:
        ox, oy = float(com_offset[0]), float(com_offset[1])
    l0, a = float(rest_length), float(alpha)
    sa, ca = math.sin(a), math.cos(a)
    fx = lever * (ox + l0 * ca)
    fy = oy - l0 * sa + foot_radius
    dfx, dfy = -lever * l0 * sa, -l0 * ca
    ddfx, ddfy = -lever * l0 * ca, l0 * sa
    L = math.hypot(fx, fy)
    dL = (fx * dfx + fy * dfy) / L
    ddL = (dfx * dfx + dfy * dfy + fx * ddfx + fy * ddfy - dL * dL) / L
    L2 = L * L
    dg = (fy * dfx - fx * dfy) / L2
    ddg = (fy * ddfx - fx * ddfy) / L2 - 2.0 * dg * dL / L
    phi = (math.atan2(fx, fy) - pitch) % (2.0 * math.pi)  # as virtual_leg_targets
    ad, add = float(alpha_rate), float(alpha_acceleration)
    return (L, dL * ad, ddL * ad * ad + dL * add), (phi, dg * ad, ddg * ad * ad + dg * add)


def segment_trajectory(L, Ld, Ldd, phi, phid, phidd, segment_length: float = 0.5):
    """Eq. (6) and its time derivatives: segment angles, rates and accelerations (rad, rad/s,
    rad/s^2) for a leg length L(t) (m) and angle phi(t) (rad). Returns ((tf, tfd, tfdd), (tb, tbd,
    tbdd)). With c = L / 2 l_s and h = arccos c: hd = -cd / sqrt(1 - c^2),
    hdd = -(cdd + c cd^2 / (1 - c^2)) / sqrt(1 - c^2)."""
    c = L / (2.0 * segment_length)
    cd, cdd = Ld / (2.0 * segment_length), Ldd / (2.0 * segment_length)
    s = math.sqrt(max(1.0 - c * c, 1e-12))
    h = math.acos(c)
    hd = -cd / s
    hdd = -(cdd + c * cd * cd / (s * s)) / s
    return (phi - h, phid - hd, phidd - hdd), (phi + h, phid + hd, phidd + hdd)


# --------------------------------------------------------------------------------- secondary leg
def mirror_leg_angle(primary_leg_angle: float, pitch: float, mode: str = "trunk") -> float:
    """The secondary leg's angle phi_s (rad, relative to the trunk) mirroring the primary's phi_p:
    ``"trunk"`` 2 pi - phi_p (paper); ``"vertical"`` 2 pi - 2 theta - phi_p; ``"code"``
    2 pi - (theta + phi_p) (CTRL-0315). See the module docstring."""
    if mode == "trunk":
        return 2.0 * math.pi - primary_leg_angle
    if mode == "vertical":
        return 2.0 * math.pi - 2.0 * pitch - primary_leg_angle
    if mode == "code":
        return 2.0 * math.pi - (pitch + primary_leg_angle)
    raise ValueError(f"mode = {mode!r}: must be 'trunk', 'vertical' or 'code'")


def secondary_leg_length(primary_leg_length: float, params: SwingParams) -> float:
    """Retracted length of the mirroring secondary leg (m): the paper's constant, or the code's
    L_p - delta clamped to ``retraction_limits``."""
    if params.retraction == "paper":
        return params.retracted_length
    lo, hi = params.retraction_limits
    return min(max(primary_leg_length - params.retraction_delta, lo), hi)


def clearance_length(hip_height: float, leg_angle_global: float, clearance: float,
                     hip_rate: float = 0.0, angle_rate: float = 0.0) -> tuple[float, float]:
    """The longest leg (m) whose foot, at global leg angle gamma (rad; pi: straight down; the foot at
    hip + L (sin gamma, cos gamma)), stays ``clearance`` (m) above a ground ``hip_height`` (m) below
    the hip: L = (H - c) / (-cos gamma), and its rate (m/s) for the hip's vertical rate and gamma's
    rate. A leg at or above the horizontal (-cos gamma <= 0.001) is not capped: (inf, 0). The
    secondary leg's cap of ``clearance_rule = "ground"`` (module docstring)."""
    down = -math.cos(leg_angle_global)
    if down <= 1e-3:
        return math.inf, 0.0
    h = float(hip_height) - float(clearance)
    return h / down, hip_rate / down - h * math.sin(leg_angle_global) * angle_rate / down**2


def touchdown_match_offset(height: float, com_vy: float, leg_rate: float, match: float, window: float,
                           gravity: float, floor: float = -0.03) -> tuple[float, float, float]:
    """``swing.touchdown_rate_match``: the offset (m), rate (m/s) and acceleration (m/s^2) added to
    the primary's length target in late flight. ``height`` h (m): its foot above the take-off
    ground; ``com_vy`` (m/s): the COM's vertical rate; ``leg_rate`` ldot_v (m/s): the rate at which
    the virtual leg would compress with the foot held (v_COM . (COM - foot) / |COM - foot|);
    ``match`` m, ``window`` T (s), ``gravity`` g (m/s^2), ``floor`` -d (m, <= 0). With
    tau = (vy + sqrt(vy^2 + 2 g h)) / g, the time to h = 0 in the ballistic flight, and
    a = m max(-ldot_v, 0): for 0 <= tau <= T the leg retracts with constant deceleration from rest,
    offset -a (T - tau)^2 / (2 T), rate -a (T - tau) / T (0 at tau = T, -a at the take-off ground:
    m times the stance's first rate), acceleration -a / T; below the take-off ground (tau < 0, a
    lower tile) the rate decays, -a exp(a tau / d), the offset going on to -a T / 2 - d
    (d = 0: it stops there). Never an extension. Rising (vy >= 0), no real tau or a = 0: (0, 0, 0)."""
    a = match * max(-float(leg_rate), 0.0)
    vy, g = float(com_vy), float(gravity)
    disc = vy * vy + 2.0 * g * float(height)
    if a <= 0.0 or vy >= 0.0 or disc < 0.0:
        return 0.0, 0.0, 0.0
    tau = (vy + math.sqrt(disc)) / g
    T = float(window)
    if tau > T:
        return 0.0, 0.0, 0.0
    if tau >= 0.0:
        return -a * (T - tau) ** 2 / (2.0 * T), -a * (T - tau) / T, -a / T
    d = -float(floor)
    if d <= 0.0:
        return -a * T / 2.0, 0.0, 0.0
    x = math.exp(a * tau / d)
    return -a * T / 2.0 - d * (1.0 - x), -a * x, a * a / d * x


# --------------------------------------------------------------------------------- cubics
class CubicTrajectory:
    """p(t) = a t^3 + b t^2 + c t + d on [0, T] with p(0) = p0, p'(0) = v0, p(T) = p1, p'(T) = v1
    (the paper's swing cubics). ``p0`` ... may be arrays (one cubic per entry). Outside [0, T] the
    time is clamped (before: the start; after: the end position, with the end velocity and zero
    acceleration). ``start`` (s) is the time of t = 0."""

    def __init__(self, start: float, duration: float, p0, v0, p1, v1):
        if not (duration > 0 and math.isfinite(duration)):
            raise ValueError(f"duration = {duration!r}: must be finite and > 0 s")
        T = float(duration)
        p0, v0, p1, v1 = (np.asarray(x, dtype=float) for x in (p0, v0, p1, v1))
        self.start, self.duration = float(start), T
        self.d, self.c = p0, v0
        self.b = (3.0 * (p1 - p0) - (2.0 * v0 + v1) * T) / T**2
        self.a = (2.0 * (p0 - p1) + (v0 + v1) * T) / T**3
        self.p1, self.v1 = p1, v1

    def __call__(self, time: float):
        """(position, velocity, acceleration) at absolute ``time`` (s)."""
        t = float(time) - self.start
        if t >= self.duration:
            return self.p1, self.v1, np.zeros_like(self.p1)
        t = max(t, 0.0)
        a, b, c, d = self.a, self.b, self.c, self.d
        return ((a * t + b) * t + c) * t + d, (3.0 * a * t + 2.0 * b) * t + c, 6.0 * a * t + 2.0 * b


# --------------------------------------------------------------------------------- the PD
class SwingPD:
    """Fig. 6 for the four segments (SEA order): position PD plus feed-forward I_r thetadd*,
    friction compensation a sign(thetadot*) + b, the 27 Hz notch and the torque limit.

    :meth:`step` with the targets (rad, rad/s, rad/s^2) and the measured angles and velocities (of
    the segments or the motors, ``control.swing.feedback``), all arrays of 4 in SEA order, and a
    mask ``active`` of the SEAs under position control. Returns motor torque commands (N m; zero
    where inactive). A SEA's notch restarts at steady state when it becomes active (no transient
    from the time it was off).

    With ``load_inertia`` (ideal torque sources on the bare segments) the PD is the
    ``ideal_kp`` / ``ideal_kd`` one, and it tracks the targets through a reference model with the
    SEA leg's own swing response: the motor PD on the reflected inertia,
    I_r x'' = I_r thetadd* + kp (theta* - x) + kd (thetadot* - x') (omega_n = sqrt(kp / I_r)
    ~ 28 rad/s, zeta = kd / (2 sqrt(kp I_r)) ~ 0.57 with the preset's values), started at the
    measured angle and rate when a segment becomes active. Without it a step in a target (the
    secondary's retraction at take-off) asks the PD for hundreds of N m at once.

    With the compiled kernel (:attr:`backend` ``"compiled"``) the notches' state and which SEAs
    were active live in the core (``notches`` and ``was_active`` are the reference's, unused);
    ``reference`` is updated in place by either.
    """

    def __init__(self, params: ControlParams | None = None, torque_limit: float | None = None,
                 load_inertia: float | None = None):
        self.params = params if params is not None else load_control_params()
        p = self.params
        self.sw = p.swing
        # kp, kd are for a segment driven through its rotor (reflected inertia I_r); a torque source
        # on the bare segment (``load_inertia`` J, ideal actuators) uses ``ideal_kp`` / ``ideal_kd``
        # (tuned on the closed loop, docs/control.md) and J as its feed-forward inertia
        ir = self.sw.reflected_inertia
        self.ideal = load_inertia is not None
        self.kp = self.sw.ideal_kp if self.ideal else self.sw.kp
        self.kd = self.sw.ideal_kd if self.ideal else self.sw.kd
        self.feedforward_inertia = ir if load_inertia is None else load_inertia
        self.reference = np.zeros((2, 4))  # ideal sources: the reference model's angle and rate
        self.a = np.array([p.sea.friction_coulomb[n] for n in SEA_ACTUATOR_NAMES])
        self.b = np.array([p.sea.friction_offset[n] for n in SEA_ACTUATOR_NAMES])
        self.notches = [Notch(p.filters.notch_hz, p.timing.control_dt, p.filters.notch_zeta) for _ in range(4)]
        self.was_active = [False] * 4
        self.torque_limit = float(torque_limit if torque_limit is not None else p.distribution.torque_limit)
        cls = compiled_control_class("SwingPDCore")
        nt = self.notches[0]
        self._core = None if cls is None else cls(
            ideal=self.ideal, kp=self.kp, kd=self.kd, feedforward_inertia=self.feedforward_inertia,
            friction_a=self.a.tolist(), friction_b=self.b.tolist(), torque_limit=self.torque_limit,
            notch=(*nt.b, nt.a[1], nt.a[2]), ref_kp=self.sw.kp, ref_kd=self.sw.kd,
            ref_inertia=self.sw.reflected_inertia, dt=p.timing.control_dt)

    @property
    def backend(self) -> str:
        """``"compiled"`` (the core's SwingPDCore) or ``"python"`` (the reference)."""
        return "compiled" if self._core is not None else "python"

    def reset(self) -> None:
        """Forget which SEAs were active: each restarts its notch (and, for ideal sources, its
        reference model) at the next tick it is active."""
        self.was_active = [False] * 4
        if self._core is not None:
            self._core.reset()

    def raw(self, target, target_rate, target_acceleration, angle, rate):
        """The PD law before the notch (N m)."""
        td = np.asarray(target_rate, dtype=float)
        friction = 0.0 if self.ideal else self.a * np.sign(td) + self.b  # no gearbox without a rotor
        return (self.kp * (np.asarray(target, dtype=float) - angle) + self.kd * (td - rate)
                + self.feedforward_inertia * np.asarray(target_acceleration, dtype=float) + friction)

    def step(self, target, target_rate, target_acceleration, angle, rate, active=None) -> np.ndarray:
        """Motor torque commands (N m, 4) for the targets (rad, rad/s, rad/s^2), the measured
        angles (rad) and rates (rad/s) and the flags ``active`` (None: all), SEA order."""
        core = self._core
        if core is None:
            return self._step_python(target, target_rate, target_acceleration, angle, rate, active)
        out = np.empty(4)
        ref = self.reference if self.ideal else None
        act = None if active is None else np.asarray(active, dtype=bool)
        try:
            core.step(target, target_rate, target_acceleration, angle, rate, act, ref, out)
        except (TypeError, ValueError):
            # not contiguous float arrays of 4: convert (or say which input is wrong) and retry
            if act is not None and act.shape != (4,):
                four(act, "active")
            if ref is not None:  # replaced by the caller: back to a 2 x 4 array of floats
                self.reference = ref = np.ascontiguousarray(ref, dtype=float).reshape(2, 4)
            core.step(four(target, "target"), four(target_rate, "target_rate"),
                      four(target_acceleration, "target_acceleration"), four(angle, "angle"),
                      four(rate, "rate"), None if act is None else np.ascontiguousarray(act), ref, out)
        return out

    def _step_python(self, target, target_rate, target_acceleration, angle, rate, active=None) -> np.ndarray:
        """:meth:`step` in Python: the reference of the compiled kernel."""
        angle, rate = np.asarray(angle, dtype=float), np.asarray(rate, dtype=float)
        if self.ideal:
            target, target_rate, target_acceleration = self._reference(
                np.asarray(target, dtype=float), np.asarray(target_rate, dtype=float),
                np.asarray(target_acceleration, dtype=float), angle, rate, active)
        u = self.raw(four(target, "target"), four(target_rate, "target_rate"),
                     four(target_acceleration, "target_acceleration"), four(angle, "angle"),
                     four(rate, "rate")).tolist()
        out = [0.0, 0.0, 0.0, 0.0]
        lim = self.torque_limit
        act = [True] * 4 if active is None else [bool(a) for a in four(active, "active")]
        was, notches = self.was_active, self.notches
        for i in range(4):
            if act[i]:
                x = u[i]
                if not was[i]:
                    notches[i].reset(x)
                out[i] = min(max(notches[i](x), -lim), lim)
            was[i] = act[i]
        return np.array(out)

    def _reference(self, target, target_rate, target_acceleration, angle, rate, active):
        """One control period of the reference model (semi-implicit Euler; omega_n dt ~ 0.03)."""
        sw, dt = self.sw, self.params.timing.control_dt
        x, xd = self.reference
        for i in range(4):
            if (active is None or bool(active[i])) and not self.was_active[i]:
                x[i], xd[i] = angle[i], rate[i]
        xdd = target_acceleration + (sw.kp * (target - x) + sw.kd * (target_rate - xd)) / sw.reflected_inertia
        xd += dt * xdd
        x += dt * xd
        return x.copy(), xd.copy(), xdd


__all__ = ["apply_leg_limits", "clearance_length", "touchdown_match_offset", "virtual_leg_targets", "alpha_joint_targets", "alpha_leg_rates", "segment_trajectory",
           "mirror_leg_angle", "secondary_leg_length", "CubicTrajectory", "SwingPD"]
