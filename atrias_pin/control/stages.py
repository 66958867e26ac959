"""The running controller's stages and its leg-angle target alpha*(t) (paper III-D; ``[control.start]``,
``[control.hop]``).

Stages of mode ``run`` from rest: ``hop`` (hopping in place, paper IV-B), ``accelerate`` (the
desired speed ramps up at ``start.acceleration``) and ``run`` (the policy); mode ``hop`` stays in
``hop``, a flying start (``start = "running"``) is in ``run`` from the first tick. The switches
happen at the primary leg's take-off (:func:`advance_stage`).

alpha*(t) (:func:`policy_angle`): while running the policy's angle, rate and acceleration at the
time since the apex, in closed form for a :class:`~atrias_pin.smm.PolynomialPolicy` (the
polynomial's first and second derivatives); while hopping Raibert's placement
(:func:`hop_placement_angle`), with zero rate and acceleration.

These are the Python reference's; the compiled tick (``RunningControllerCore``,
src/plant_core/running_core.cpp) ports them.
"""

from __future__ import annotations

import math

import numpy as np

#: The stages, in the order of their code in the signals (``stage``) and in the compiled tick.
STAGES = ("stand", "hop", "accelerate", "run")


def desired_speed(stage: str, mode: str, params, t: float, accelerate_from: float) -> float:
    """The hopping's desired forward speed (m/s) at time ``t``: ``hop.desired_speed`` while hopping,
    then a ramp of ``start.acceleration`` from ``accelerate_from`` up to ``start.running_speed``."""
    if stage == "hop" or mode == "hop":
        return params.hop.desired_speed
    st = params.start
    return min(st.running_speed, st.acceleration * max(t - accelerate_from, 0.0))


def stage_energy(stage: str, mode: str, params, mass: float, gravity: float, t: float,
                 accelerate_from: float) -> float:
    """The energy target (J) while starting: m (g y + v^2/2) from the hop's apex at rest to the
    policy's apex and speed (y and v in proportion to the desired speed), then E_sys
    (``energy.target_energy``) once running or with ``start.energy = "system"``."""
    if stage == "run" or params.start.energy == "system":
        return params.energy.target_energy
    st = params.start
    v = desired_speed(stage, mode, params, t, accelerate_from)
    share = v / st.running_speed if st.running_speed > 0 else 1.0
    y = params.hop.apex_height + share * (st.running_apex_height - params.hop.apex_height)
    return mass * (gravity * y + 0.5 * v * v)


def advance_stage(stage: str, mode: str, params, t: float, start_time: float, accelerate_from: float,
                  strides_at_speed: int, speed: float, last_takeoff_speed: float):
    """At the primary's take-off: hop -> accelerate after ``start.hop_time``; accelerate -> run
    after ``start.switch_strides`` strides near the running speed (the mean of the last two
    take-off speeds: the two legs push differently on the boom, their levers). Returns (stage,
    accelerate_from, strides_at_speed)."""
    st = params.start
    if stage == "hop" and mode == "run" and t - start_time >= st.hop_time:
        return "accelerate", t, strides_at_speed
    if stage == "accelerate":
        mean = 0.5 * (speed + last_takeoff_speed)
        at_speed = (desired_speed(stage, mode, params, t, accelerate_from) >= st.running_speed
                    and abs(mean - st.running_speed) <= st.speed_tolerance)
        strides_at_speed = strides_at_speed + 1 if at_speed else 0
        if strides_at_speed >= st.switch_strides:
            stage = "run"
    return stage, accelerate_from, strides_at_speed


def stance_duration_estimate(durations, n: int) -> float:
    """T_s of Raibert's neutral point v T_s / 2: the mean of the last ``n`` stance durations (s) of
    ``durations`` (oldest first; all of them when fewer)."""
    last = list(durations)[-n:]
    return sum(last) / len(last)


def placement_gain(params, last_stance_duration: float = 0.2, last_stride_duration: float | None = None,
                   gravity: float = 9.81) -> float:
    """Raibert's placement gain k (s): ``hop.placement_gain``; with ``hop.deadbeat_share`` beta > 0
    and a measured stride T_c (s) the gain that removes the share beta of the speed error in one
    stance of the linearised spring-mass stance: the leg's force averaged over the stance T_s
    carries the stride's weight impulse m g T_c, so a COM a distance e behind the foot accelerates
    as e'' = omega^2 e with omega^2 = g T_c / (T_s l0); a foot delta ahead of the neutral point
    changes the forward speed by dv = -delta omega sinh(omega T_s), hence
    k = beta / (omega sinh(omega T_s)) (-> beta l0 / (g T_c) for a short stance). Without a
    measured stride the fixed gain."""
    hop = params.hop
    beta = hop.deadbeat_share
    if beta > 0.0 and last_stride_duration is not None and last_stride_duration > 0.0 \
            and last_stance_duration > 0.0:
        omega = math.sqrt(gravity * last_stride_duration / (last_stance_duration * params.stance.rest_length))
        return beta / (omega * math.sinh(omega * last_stance_duration))
    return hop.placement_gain


def hop_placement_angle(speed: float, last_stance_duration: float, desired: float, params,
                        last_stride_duration: float | None = None, gravity: float = 9.81) -> float:
    """Raibert's foot placement while hopping (rad): the foot x_f = v T_s / 2 + k (v - v*) ahead of
    the COM, alpha = acos(x_f / l0) with x_f / l0 clamped to +-0.9; k from :func:`placement_gain`
    (the fixed ``hop.placement_gain`` unless ``hop.deadbeat_share`` is set)."""
    k = placement_gain(params, last_stance_duration, last_stride_duration, gravity)
    x_foot = speed * last_stance_duration / 2.0 + k * (speed - desired)
    return math.acos(min(max(x_foot / params.stance.rest_length, -0.9), 0.9))


def member_speed(family, apex_height: float) -> float:
    """The apex speed (m/s) a policy family's member for ``apex_height`` (m above the take-off
    ground, clamped to the members' range) is made for: v = sqrt(2 (E_sys / m - g y)) with the
    family's own E_sys, m and g (the "ground" reference: every member starts at E_sys)."""
    ys = family.member_apex
    y = min(max(float(apex_height), float(ys[0])), float(ys[-1]))
    return family.params.apex_speed_for_energy(family.system_energy, y)  # members stay below E_sys / (m g)


def stride_policy(policy, apex_height: float, apex_speed: float, swing_params):
    """The policy of the stride from an apex ``apex_height`` m above the take-off ground at
    ``apex_speed`` m/s: a family's member for that height (:func:`~atrias_pin.smm.policy_for_apex`),
    any other policy as it is.

    ``swing.speed_correction`` k (rad per m/s; 0: off, the paper) turns a family's member by
    d = -k (v - v_m), clamped to +-``speed_correction_limit`` rad, where v_m is the speed the
    member is made for (:func:`member_speed`): a member assumes the apex holds E_sys, so an apex
    slower than that (energy short, or spent on height) gets a steeper leg, one that brakes less,
    and a faster one a flatter leg (Raibert's speed term, as an angle)."""
    from ..smm.policies import ShiftedPolicy, is_family, policy_for_apex

    member = policy_for_apex(policy, apex_height, apex_speed)
    k = swing_params.speed_correction
    if k == 0.0 or not is_family(policy):
        return member
    lim = swing_params.speed_correction_limit
    d = min(max(-k * (float(apex_speed) - member_speed(policy, apex_height)), -lim), lim)
    return ShiftedPolicy(member, d)


def polynomial_coefficients(policy):
    """(p, p', p'') of a :class:`~atrias_pin.smm.PolynomialPolicy` as lists of floats, lowest power
    first, or None for any other policy."""
    from ..smm.policies import PolynomialPolicy

    if not isinstance(policy, PolynomialPolicy):
        return None
    c = np.asarray(policy.coefficients, dtype=float)[::-1]  # lowest power first
    p = np.polynomial.Polynomial(c)
    dp = p.deriv()
    return p.coef.tolist(), dp.coef.tolist(), dp.deriv().coef.tolist()


def _horner(c: list, x: float) -> float:
    y = c[-1]
    for a in reversed(c[:-1]):
        y = a + y * x
    return y


def policy_angle(policy, t: float, coefficients=None):
    """(alpha*, its rate, its acceleration) of ``policy`` at ``t`` s after the apex (``t`` < 0 is
    held at 0). A :class:`~atrias_pin.smm.PolynomialPolicy` (``coefficients``: its
    :func:`polynomial_coefficients`, computed when None) in closed form: p, p', p'' before its
    ``switch_time``, then the final angle with zero rate and acceleration. Any other policy: its
    ``rate`` and ``acceleration`` methods when it has them; without ``acceleration`` the central
    difference of ``rate`` (step 1e-4 s), without ``rate`` the difference of the angle and a zero
    acceleration (such policies run in the Python tick only)."""
    t = max(float(t), 0.0)
    if coefficients is None:
        coefficients = polynomial_coefficients(policy)
    if coefficients is not None:
        if t < policy.switch_time:
            p, dp, ddp = coefficients
            return _horner(p, t), _horner(dp, t), _horner(ddp, t)
        return float(policy.final_angle), 0.0, 0.0
    a = float(policy(t))
    h = 1e-4
    rate = getattr(policy, "rate", None)
    if rate is None:
        return a, (float(policy(t + h)) - float(policy(max(t - h, 0.0)))) / (h + min(h, t)), 0.0
    acceleration = getattr(policy, "acceleration", None)
    if acceleration is not None:
        return a, float(rate(t)), float(acceleration(t))
    return a, float(rate(t)), (float(rate(t + h)) - float(rate(max(t - h, 0.0)))) / (h + min(h, t))


__all__ = ["STAGES", "desired_speed", "stage_energy", "advance_stage", "stance_duration_estimate", "placement_gain",
           "hop_placement_angle", "member_speed", "stride_policy", "polynomial_coefficients", "policy_angle"]
