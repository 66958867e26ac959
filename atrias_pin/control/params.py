"""Parameters of the paper's running controller as frozen, validated dataclasses.

They come from the ``[control.*]`` tables of a preset TOML (``atrias_pin/presets/paper.toml``), where
each value names its source: the paper (section / equation) or the parameters sheet's keys CTRL-0315 /
COMMON-0315 (``shared/reference/atrias-parameters.md``). Where the paper and the authors' code disagree,
the paper's value is the default and the code's value is a documented option (a second key or a
string choice), e.g. ``sea.torque_threshold`` 80 N m (paper eq. 5) versus 65 N m (COMMON-0315).

Every numeric field has an allowed range; a value outside it (a negative gain, a damping ratio of 0,
a threshold fraction above 1, NaN) raises :class:`ControlParameterError`, whose message names the key
(dotted path in the preset), the value and the allowed range.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

from ..interface import ACTUATORS
from ..model.params import ParameterError, load_preset_dict
from ..errors import AtriasValueError

#: The four series-elastic (sagittal) actuators, in ACTUATORS order.
SEA_ACTUATOR_NAMES: tuple[str, ...] = ACTUATORS[:4]


class ControllerConfigError(AtriasValueError):
    """A controller's configuration changed after construction (it is fixed there: its blocks and
    the compiled tick copied it), or set to a value it does not take."""


class ControlParameterError(ParameterError):
    """A control parameter is missing, unknown, non-finite or outside its allowed range.

    The message names the key (``control.<table>.<name>``), the value and the allowed range.
    """


# --------------------------------------------------------------------------------- field rules
def _fmt(x: float) -> str:
    return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:g}"


def _number(name: str, value) -> float:
    if isinstance(value, bool):
        raise ControlParameterError(f"{name} = {value!r}: must be a real number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ControlParameterError(f"{name} = {value!r}: must be a real number") from None
    if not math.isfinite(x):
        raise ControlParameterError(f"{name} = {value!r}: must be finite (not NaN or inf)")
    return x


def _range_rule(lo: float, hi: float, lo_open: bool, hi_open: bool):
    lb, rb = ("(" if lo_open else "["), (")" if hi_open else "]")
    text = f"{lb}{_fmt(lo)}, {_fmt(hi)}{rb}"

    def rule(name: str, value) -> float:
        x = _number(name, value)
        bad = (x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi))
        if bad:
            raise ControlParameterError(f"{name} = {value!r}: outside the allowed range {text}")
        return x

    rule.allowed = text  # type: ignore[attr-defined]
    return rule


def _in(lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False, hi_open: bool = False,
        **kw):
    """A numeric field allowed in [lo, hi] (ends open if asked)."""
    return field(metadata={"rule": _range_rule(lo, hi, lo_open, hi_open)}, **kw)


def _pos(**kw):
    """A numeric field > 0."""
    return _in(0.0, math.inf, lo_open=True, hi_open=True, **kw)


def _nonneg(**kw):
    return _in(0.0, math.inf, hi_open=True, **kw)


def _fraction(**kw):
    """A fraction in (0, 1)."""
    return _in(0.0, 1.0, lo_open=True, hi_open=True, **kw)


def _choice(*allowed: str, **kw):
    def rule(name: str, value) -> str:
        if value not in allowed:
            raise ControlParameterError(f"{name} = {value!r}: must be one of {list(allowed)}")
        return value

    return field(metadata={"rule": rule}, **kw)


def _interval(lo: float = -math.inf, hi: float = math.inf, **kw):
    """[lower, upper] with lo <= lower < upper <= hi."""

    def rule(name: str, value) -> tuple[float, float]:
        try:
            items = list(value)
        except TypeError:
            raise ControlParameterError(f"{name} = {value!r}: must be [lower, upper]") from None
        if len(items) != 2:
            raise ControlParameterError(f"{name} = {value!r}: must be [lower, upper] (2 numbers)")
        a, b = (_number(f"{name}[{i}]", v) for i, v in enumerate(items))
        if not (lo <= a < b <= hi):
            raise ControlParameterError(f"{name} = {items!r}: must be [lower, upper] with "
                                        f"{_fmt(lo)} <= lower < upper <= {_fmt(hi)}")
        return a, b

    return field(metadata={"rule": rule}, **kw)


def _per_sea(lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False, **kw):
    """A table {left_front = ..., left_back = ..., right_front = ..., right_back = ...}."""
    inner = _range_rule(lo, hi, lo_open, False)

    def rule(name: str, value) -> dict[str, float]:
        if not isinstance(value, Mapping):
            raise ControlParameterError(
                f"{name} = {value!r}: must be a table {{{', '.join(n + ' = ...' for n in SEA_ACTUATOR_NAMES)}}}")
        if set(value) != set(SEA_ACTUATOR_NAMES):
            raise ControlParameterError(f"{name}: keys {sorted(value)}; expected exactly "
                                        f"{list(SEA_ACTUATOR_NAMES)}")
        return {n: inner(f"{name}.{n}", value[n]) for n in SEA_ACTUATOR_NAMES}

    return field(metadata={"rule": rule}, **kw)


class _Table:
    """A validated ``[control.<table>]``: every field's rule runs on construction; unknown and
    missing keys are refused by :meth:`from_mapping`."""

    _table = "control"

    def __post_init__(self) -> None:
        for f in fields(self):
            rule = f.metadata.get("rule")
            if rule is not None:
                object.__setattr__(self, f.name, rule(f"{self._table}.{f.name}", getattr(self, f.name)))
        self._check()

    def _check(self) -> None:
        """Cross-field checks (override)."""

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]):
        if not isinstance(data, Mapping):
            raise ControlParameterError(f"{cls._table}: must be a table, got {data!r}")
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ControlParameterError(f"{cls._table}: unknown key(s) {sorted(unknown)}; "
                                        f"allowed: {sorted(names)}")
        required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
        missing = required - set(data)
        if missing:
            raise ControlParameterError(f"{cls._table}: missing key(s) {sorted(missing)}")
        return cls(**data)


# --------------------------------------------------------------------------------- the tables
@dataclass(frozen=True, kw_only=True)
class TimingParams(_Table):
    """Control period ``control_dt`` (s): 1 kHz (COMMON-0315 sample_time)."""

    control_dt: float = _in(0.0, 0.1, lo_open=True)
    _table = "control.timing"


@dataclass(frozen=True, kw_only=True)
class FilterParams(_Table):
    """Filters of the estimator and the actuator loops (sheet section 6).

    ``velocity_cutoff_hz``/``velocity_zeta``: two-pole low-pass of the encoders' backward
    differences; ``grf_cutoff_rad_s``/``grf_zeta``: two-pole low-pass of the GRF estimate used by
    the contact state machine; ``com_average_s``: moving-average window of the COM velocities (s);
    ``notch_hz``/``notch_zeta``: the leaf-spring notch; ``torque_rate_cutoff_hz``: low-pass of the
    torque derivatives of eq. (5) (60 Hz: the 2015-03 20 Hz leaves the loaded loop under-damped on
    our plant, see ``docs/control.md``); ``primary_angle_cutoff_hz``: the primary leg angle the
    secondary leg mirrors; ``load_observer_gain`` (rad/s): bandwidth of the segments' load observer
    that stands for the leaf springs with ideal torque sources (``LoadObserver``).
    """

    velocity_cutoff_hz: float = _pos()
    velocity_zeta: float = _pos()
    grf_cutoff_rad_s: float = _pos()
    grf_zeta: float = _pos()
    com_average_s: float = _pos()
    notch_hz: float = _pos()
    notch_zeta: float = _pos()
    torque_rate_cutoff_hz: float = _pos()
    primary_angle_cutoff_hz: float = _pos()
    load_observer_gain: float = _pos()
    _table = "control.filters"


@dataclass(frozen=True, kw_only=True)
class ContactParams(_Table):
    """The contact state machine of Fig. 8 (sheet table 7b).

    ``body_weight`` (N): the force the thresholds are fractions of; ``touchdown_fraction`` F_th1,
    ``loaded_fraction`` F_th2 (fractions of the body weight); ``max_leg_length`` l_max (m): take-off
    when the leg extends beyond it; ``escape_time`` (s): the TakeOff state lasts this long;
    ``min_stance_time`` (s): a stance shorter than this (touchdown to take-off) does not switch the
    leg roles nor sample the take-off energy (ours: the springs of a leg swung hard ring, and their
    torques can read as a short false stance; 0 = every take-off counts, as Fig. 8).
    ``takeoff_rule``: ``"code"`` (CTRL-0315's chart, the default: the 50 % drop in rebound enters
    unloading, take-off follows below 20 % or beyond ``max_leg_length``) or ``"paper"`` (the paper's
    text, III-D1: "a drop of GRF_y below the 50 % threshold triggers take-off", so rebound goes to
    take-off at once; the length rule is kept).
    """

    body_weight: float = _pos()
    touchdown_fraction: float = _fraction()
    loaded_fraction: float = _fraction()
    max_leg_length: float = _in(0.0, 1.0, lo_open=True)
    escape_time: float = _nonneg()
    min_stance_time: float = 0.0
    takeoff_rule: str = _choice("code", "paper", default="code")
    _table = "control.contact"

    def _check(self) -> None:
        if not self.touchdown_fraction < self.loaded_fraction:
            raise ControlParameterError(
                f"control.contact.touchdown_fraction = {self.touchdown_fraction}: must be < "
                f"control.contact.loaded_fraction = {self.loaded_fraction}")

    @property
    def touchdown_force(self) -> float:
        """F_th1 (N)."""
        return self.touchdown_fraction * self.body_weight

    @property
    def loaded_force(self) -> float:
        """F_th2 (N)."""
        return self.loaded_fraction * self.body_weight


@dataclass(frozen=True, kw_only=True)
class EnergyParams(_Table):
    """System energy (paper III-D2): the target ``target_energy`` E_sys (J) and the point mass
    ``mass`` (kg) and gravity ``gravity`` (m/s^2) of the take-off energy estimate
    E = m (v^2/2 + g y). ``point_mass`` = ``"preset"`` uses these two numbers (the authors' 60.412 kg
    and g_red = 5.900428 m/s^2, with which E_sys was computed); ``"model"`` uses the robot model's
    effective point mass on the boom (:func:`atrias_pin.model.effective_point_mass`).

    ``integral_gain`` (-) and ``integral_limit`` (J): an energy offset E_ff added to the error of
    eq. (2), dE = E_sys - E + E_ff, updated at every take-off by E_ff += gain (E_sys - E) and held
    within +-limit. Not in the paper (CTRL-0315 has a constant E_ff = 0): eq. (2) alone is a
    proportional law that settles with a steady error equal to the losses per stance (on our plant
    about 15 J: gearbox friction, the rotors' impact at touchdown); 0 is eq. (2) as printed.

    ``height_reference``: the zero of y in E. ``"world"``: the floor's level (the boom's own
    height measure); ``"takeoff_foot"``: the contact point of the foot that takes off, measured by
    the leg kinematics at the take-off event (the terrain stays unobserved: only the ground the
    robot stood on is used), so that E_sys holds the apex relative to the ground of the last
    stance, as the paper reports its rough-terrain apex (IV-A).

    ``height_sample``: the take-off height y in E. ``"takeoff"`` (the default): the COM height at
    the take-off tick; ``"average"``: its moving average over ``filters.com_average_s`` (100 ms), as
    the paper says of all three of x_dot, y_dot and y ("estimated ... at the take off event ... using
    100ms moving average filters"); the velocities are averaged either way. The average lags the
    rising COM, so E reads lower and the controller injects more (docs/results.md, Fig. 9's speed).

    ``takeoff_sample``: when the take-off state (energy, apex time, predicted apex height) is
    taken. ``"event"`` (the paper): at the take-off event, with the 100 ms moving average of the
    COM velocity as it is, which lags the push-off (its vertical velocity by ~0.3-0.5 m/s at the
    fig10 gait: E then reads 16-80 J low, the apex time 30-90 ms early). ``"flight"`` (ours):
    again ``flight_sample_delay`` s after the take-off event, when the average holds flight only,
    with its lag removed by the ballistic flight (vy = avg(vy) - g (N - 1) dt / 2, vx = avg(vx)):
    the energy, the apex time, the family member and the swing plan to the apex are re-taken then,
    and eq. (2)'s integral waits for that sample (docs/control.md).

    ``landing_reference`` (ours; False = the paper): from the primary's touchdown to its take-off,
    eq. (2)'s error uses the take-off energy re-referenced to the landing foot's ground,
    E + m g (h_takeoff - h_landing), with both grounds measured by the leg kinematics (the foot's
    contact point at the take-off event and at the touchdown event): the "ground" SMM's stance, which
    restores E_sys over the ground it lands on (docs/smm.md section 2), so that a step up asks for
    m g h more in the same stance instead of one stride later.

    ``initial_offset`` (J; ours, 0 = the paper): E_ff at the start (reset), a feed-forward of the
    stance's passive loss that the integral would otherwise learn over the first strides (the flying
    start at exactly E_sys loses 53-59 J in its first stance at the fig10 gait)."""

    target_energy: float = _pos()
    mass: float = _pos()
    gravity: float = _pos()
    point_mass: str = _choice("preset", "model")
    integral_gain: float = _in(0.0, 1.0)
    integral_limit: float = _nonneg()
    height_reference: str = _choice("world", "takeoff_foot")
    height_sample: str = _choice("takeoff", "average", default="takeoff")
    takeoff_sample: str = _choice("event", "flight")
    landing_reference: bool = False
    initial_offset: float = _in()
    flight_sample_delay: float = _in(0.0, 1.0)
    _table = "control.energy"


@dataclass(frozen=True, kw_only=True)
class StanceParams(_Table):
    """Stance control (eqs. 1-4, sheet 7d).

    Virtual spring: ``rest_length`` l0 (m), ``stiffness`` k0 (N/m), ``energy_gain`` c
    (N/m per J m/s), ``stiffness_bounds`` [lower, upper] as fractions of k0, ``energy_sign``:
    ``"adds"`` (k = k0 + c dE l_v_dot: adds energy when E < E_sys; paper eq. 2, CTRL-0515) or
    ``"code-0315"`` (k = k0 - c dE l_v_dot, as CTRL-0315 is wired: removes energy when E < E_sys).
    Trunk: ``trunk_kp`` (1/s^2), ``trunk_kd`` (1/s), ``trunk_target`` (rad), ``trunk_inertia`` I_t
    (kg m^2) of eq. (3), ``max_rotation_deg`` (deg), ``friction_coefficient`` mu and
    ``friction_margin`` (beta = atan2(1, margin mu)). ``dynamics``: ``"full"`` (eq. (4) from the
    full model, :func:`atrias_pin.model.stance_terms`) or ``"lumped"`` (the authors' diagonal
    model, ``[control.lumped]``). ``boom_compensation``: scale each leg's GRF* by 1 / its lever on the
    boom and its swing placement by the lever (see :class:`~atrias_pin.control.estimation.LegEstimate`;
    not in the paper, whose planar model has both legs at the COM's distance from the post).
    ``impact_rest_length`` (m, ours; 0: eq. (1) as printed): while running (stage ``run``), from the
    primary's touchdown to its rebound, eq. (1)'s rest length rises to l_v + |F_est| / k0 when the estimated leg force exceeds
    the virtual spring's, by at most this much over l0, and stays there to the next touchdown (the
    spring asks for what the touchdown's impact loaded the leaf springs with instead of the SEA
    loops unloading them; docs/control.md).
    """

    rest_length: float = _pos()
    stiffness: float = _pos()
    energy_gain: float = _nonneg()
    stiffness_bounds: tuple[float, float] = _interval(0.0, math.inf)
    energy_sign: str = _choice("adds", "code-0315")
    trunk_kp: float = _nonneg()
    trunk_kd: float = _nonneg()
    trunk_target: float = _in(-math.pi / 2, math.pi / 2)
    trunk_inertia: float = _pos()
    max_rotation_deg: float = _in(0.0, 90.0, hi_open=True)
    friction_coefficient: float = _pos()
    friction_margin: float = _in(0.0, 1.0, lo_open=True)
    dynamics: str = _choice("full", "lumped")
    boom_compensation: bool = False
    impact_rest_length: float = _nonneg()
    _table = "control.stance"

    def _check(self) -> None:
        lo, hi = self.stiffness_bounds
        if not lo <= 1.0 <= hi:
            raise ControlParameterError(f"control.stance.stiffness_bounds = {[lo, hi]}: must contain 1 "
                                        "(the nominal stiffness k0)")

    @property
    def friction_angle(self) -> float:
        """beta = atan2(1, margin mu) (rad): the GRF's angle from the ground is kept in [beta, pi - beta]."""
        return math.atan2(1.0, self.friction_margin * self.friction_coefficient)


@dataclass(frozen=True, kw_only=True)
class LumpedModelParams(_Table):
    """The authors' lumped planar model of eq. (4) (sheet 7a, COMMON-0315): M = diag(m, m, m_leg,
    I_l, I_t), COM ``com_hip_distance`` d above the hip, gravity ``gravity`` on y, and the
    spring-torque reaction on the trunk scaled by (N - 1)/N with N = -``gear_ratio``."""

    mass: float = _pos()
    leg_mass: float = _pos()
    leg_inertia: float = _pos()
    pitch_inertia: float = _pos()
    com_hip_distance: float = _nonneg()
    gravity: float = _pos()
    gear_ratio: float = _pos()
    _table = "control.lumped"


@dataclass(frozen=True, kw_only=True)
class DistributionParams(_Table):
    """Torque distribution (paper III-B1): weights ``hip_weight`` lambda1 (hip torque) and
    ``leg_force_weight`` lambda2 (leg force), ``solver`` ``"kkt"`` (nine-case closed form) or
    ``"qp"`` (one ProxSuite QP over eq. (4)), and ``torque_limit`` s (N m), the run's sagittal limit."""

    hip_weight: float = _pos()
    leg_force_weight: float = _pos()
    solver: str = _choice("kkt", "qp")
    torque_limit: float = _pos()
    _table = "control.distribution"


@dataclass(frozen=True, kw_only=True)
class SeaControlParams(_Table):
    """SEA torque loop (eq. 5, Fig. 5, sheet 7g and section 3).

    ``kp_max`` (-), ``kd_max`` (s), ``torque_threshold`` tau_th (N m, paper 80; the code's 65 is an
    option), ``schedule``: ``"logistic"`` (eq. 5) or ``"table"`` (COMMON-0315's linear lookup over
    ``table_torques`` (N m) with ``table_kp`` / ``table_kd``); ``feedforward_gain`` K_ff and
    ``motor_inertia`` I_m (kg m^2, reflected) of the feed-forward K_ff I_m thetadd_load with the
    *desired* load acceleration (see :mod:`atrias_pin.control.sea`); friction compensation a tanh(k theta_dot_motor) with
    ``friction_coulomb`` a (N m) and ``friction_sensitivity`` k (s/rad) per actuator, and the
    offsets ``friction_offset`` b (N m) used by the swing position loop; ``notch_when_unloaded``;
    ``kd_min`` (s): a floor of the scheduled kd (0: eq. 5 as printed); ``schedule_on``: the torque
    the gains are scheduled on, ``"measured"`` |tau_m| (eq. 5) or ``"desired"`` |tau*| (ours: the
    touchdown impact then does not switch the high gains on); ``stance_feedforward``: the load
    acceleration of the stance SEAs' feed-forward, ``"desired"`` (Fig. 5: eq. (4)'s segment
    accelerations, :func:`atrias_pin.control.stance.segment_accelerations`) or ``"none"`` (CTRL-0315's
    active loop, which has no such term).
    ``stance_entry_ramp`` (s): when a leg enters stance control its SEAs' desired torque goes from
    the measured spring torque to tau* linearly over this time instead of in one tick (ours; 0, the
    default, is the step of Fig. 5 as printed, whose filtered difference kicks the loop's derivative
    term: a 40 N m step reads as about 300 N m for 8 ticks; docs/control.md).
    """

    kp_max: float = _nonneg()
    kd_max: float = _nonneg()
    kd_min: float = 0.0
    torque_threshold: float = _pos()
    schedule: str = _choice("logistic", "table")
    table_torques: tuple[float, ...] = (0.0, 65.0, 350.0, 700.0)
    table_kp: tuple[float, ...] = (0.3, 0.3, 6.0, 6.0)
    table_kd: tuple[float, ...] = (0.0025, 0.0025, 0.1, 0.1)
    feedforward_gain: float = _nonneg()
    motor_inertia: float = _nonneg()
    friction_coulomb: Mapping[str, float] = _per_sea(0.0, math.inf)
    friction_sensitivity: Mapping[str, float] = _per_sea(0.0, math.inf, lo_open=True)
    friction_offset: Mapping[str, float] = _per_sea()
    notch_when_unloaded: bool = True
    schedule_on: str = _choice("measured", "desired")
    stance_feedforward: str = _choice("desired", "none")
    stance_entry_ramp: float = _nonneg(default=0.0)
    _table = "control.sea"

    def _check(self) -> None:
        kd_min = _number("control.sea.kd_min", self.kd_min)
        if not 0.0 <= kd_min <= self.kd_max:
            raise ControlParameterError(f"control.sea.kd_min = {self.kd_min!r}: must be in [0, kd_max = "
                                        f"{self.kd_max}] s")
        object.__setattr__(self, "kd_min", kd_min)
        n = len(self.table_torques)
        for key in ("table_torques", "table_kp", "table_kd"):
            vals = tuple(_number(f"control.sea.{key}[{i}]", v) for i, v in enumerate(getattr(self, key)))
            if len(vals) != n or n < 2:
                raise ControlParameterError(f"control.sea.{key} = {list(vals)}: the three tables must "
                                            f"have the same length >= 2")
            if any(v < 0 for v in vals):
                raise ControlParameterError(f"control.sea.{key} = {list(vals)}: entries must be >= 0")
            object.__setattr__(self, key, vals)
        if any(b <= a for a, b in zip(self.table_torques, self.table_torques[1:])):
            raise ControlParameterError(f"control.sea.table_torques = {list(self.table_torques)}: "
                                        "must be strictly increasing")


@dataclass(frozen=True, kw_only=True)
class SwingParams(_Table):
    """Swing control (eqs. 6-8, Fig. 6, sheet 7e/7f).

    Position PD per segment: ``kp`` (N m/rad), ``kd`` (N m s/rad), feed-forward ``reflected_inertia``
    I_r (kg m^2); ``feedback``: the measured angle of the PD, ``"segment"`` (the joint targets of
    eq. 6 on the segment encoders) or ``"motor"`` (the motor encoders). Limits: ``leg_length_limits``
    (m), ``front_deg`` / ``back_deg`` (segment command limits, deg), ``leg_angle_deg`` (deg).
    ``com_hip_distance`` d (m) of eqs. (7)-(8) as printed: read only by the swing functions' paper
    form (``com_offset=None``); the running controller puts the foot from the estimator's COM
    offset instead. Secondary leg: ``retraction`` ``"paper"`` (constant
    ``retracted_length``, 0.7 m) or ``"code"`` (L_p - ``retraction_delta`` clamped to
    ``retraction_limits``); ``mirror``: ``"trunk"`` (paper: phi_s = 2 pi - phi_p, a mirror about the
    trunk centreline), ``"vertical"`` (gamma_s = 2 pi - gamma_p, a mirror about the vertical) or
    ``"code"`` (phi_s = 2 pi - (theta + phi_p), as CTRL-0315 wires it). ``min_time_to_apex`` (s):
    the shortest cubic the swing plans. While the primary leg is in stance the secondary moves to
    the apex configuration's leg angle over ``prepare_time`` (s) at the length ``prepare_length``
    (m) (CTRL-0315's "move to apex target": 0.35 s, 0.8 m, which keeps the foot off the ground).
    ``prepare_follow``: ``"stance_leg"`` (ours): while running (stage ``run``) the secondary is then
    at least as long as the stance leg minus ``prepare_clearance`` (m), up to ``prepare_max_length``
    (m), so that it lengthens as the stance leg extends in rebound and starts its swing nearer its
    apex length; ``"none"``: ``prepare_length`` throughout (CTRL-0315).
    ``foot_clearance`` (m) and ``clearance_rule``: ``"none"`` (the paper: the lengths above only);
    ``"ground"`` (ours): the secondary's length is capped so that its foot, at its target angle,
    stays at least ``foot_clearance`` above the ground of the reference foot -- the stance foot while
    the primary is in stance, the last take-off foot in flight -- the highest rise the gait is built
    for (the robot does not see the ground ahead; :func:`~atrias_pin.control.swing.clearance_length`).
    ``target_pitch_rate`` (ours): the rate of the primary's hip-angle target phi* = gamma* - theta
    after the apex, ``"fixed"`` (gamma*'s rate alone, the trunk's pitch held: our reading of the
    paper) or ``"measured"`` (minus the measured pitch rate: the PD's derivative term and
    feed-forward then follow the target as it moves with the trunk instead of braking against it;
    with the trunk pitching at 0.3-0.8 rad/s in flight the legs landed 1-4 deg off alpha*,
    docs/control.md).
    ``plan_end`` (ours): where the primary's cubic from take-off ends, ``"apex"`` (the paper: the
    apex configuration alpha*(0), at the predicted apex or ``min_time_to_apex`` from now, whichever
    is later, then alpha*(t - t_apex) from the apex on, a jump when the plan ends after the apex) or
    ``"policy"``: at that same time on alpha*(t) itself (angle and rates), followed to its end.
    ``touchdown_rate_match`` m (ours; 0: off, the paper), ``touchdown_match_time`` T (s) and
    ``touchdown_match_floor`` -d (m, <= 0): touchdown velocity matching. In the last T before the
    primary's foot would reach the take-off ground (tau, from its measured height above it and the
    COM's vertical rate, ballistic) its length target retracts from rest at constant deceleration
    to the rate m ldot_v at tau = 0, ldot_v = v_COM . (COM - foot) / |COM - foot| the rate at which
    the virtual leg compresses once the foot is held (the stance's first rate), so that the leg and
    the rotors already move at m times it when the springs load (offset -m |ldot_v| T / 2 there);
    below the take-off ground (a lower tile) the rate decays exponentially while the offset goes on
    by at most d (:func:`~atrias_pin.control.swing.touchdown_match_offset`).
    ``speed_correction`` k (rad per m/s; ours, 0: off, the paper) and ``speed_correction_limit``
    (rad): a policy family's member is turned by -k (v - v_m), clamped to the limit, v the
    predicted apex speed and v_m the speed the member is made for (E_sys at its apex height;
    :func:`~atrias_pin.control.stages.stride_policy`): off-design apexes (energy short or spent on
    height) get a steeper leg when slow and a flatter one when fast (docs/control.md).
    ``segment_inertia`` (kg m^2): a segment's own inertia at the hip (sheet: j_segments 0.145-0.155),
    the feed-forward inertia of ideal torque sources on the segments, whose PD uses ``ideal_kp``
    (N m/rad) and ``ideal_kd`` (N m s/rad) instead of ``kp`` / ``kd``.
    """

    kp: float = _nonneg()
    kd: float = _nonneg()
    reflected_inertia: float = _nonneg()
    feedback: str = _choice("segment", "motor")
    leg_length_limits: tuple[float, float] = _interval(0.0, 1.0)
    front_deg: tuple[float, float] = _interval(0.0, 360.0)
    back_deg: tuple[float, float] = _interval(0.0, 360.0)
    leg_angle_deg: tuple[float, float] = _interval(0.0, 360.0)
    com_hip_distance: float = _nonneg()
    retraction: str = _choice("paper", "code")
    retracted_length: float = _in(0.0, 1.0, lo_open=True)
    retraction_delta: float = _nonneg()
    retraction_limits: tuple[float, float] = _interval(0.0, 1.0)
    mirror: str = _choice("trunk", "vertical", "code")
    min_time_to_apex: float = _pos()
    prepare_time: float = _pos()
    prepare_length: float = _in(0.0, 1.0, lo_open=True)
    prepare_follow: str = _choice("stance_leg", "none")
    prepare_clearance: float = _nonneg()
    prepare_max_length: float = _in(0.0, 1.0, lo_open=True)
    clearance_rule: str = _choice("none", "ground", default="none")
    foot_clearance: float = _nonneg(default=0.0)
    target_pitch_rate: str = _choice("fixed", "measured", default="fixed")
    plan_end: str = _choice("apex", "policy", default="apex")
    touchdown_rate_match: float = _in(0.0, 1.0, default=0.0)
    touchdown_match_time: float = _pos(default=0.08)
    touchdown_match_floor: float = _in(-math.inf, 0.0, default=-0.03)
    speed_correction: float = _nonneg(default=0.0)
    speed_correction_limit: float = _in(0.0, math.pi / 2, default=0.35)
    segment_inertia: float = _pos()
    ideal_kp: float = _nonneg()
    ideal_kd: float = _nonneg()
    _table = "control.swing"


@dataclass(frozen=True, kw_only=True)
class LateralParams(_Table):
    """Abduction (frontal-plane) control (sheet section 4, CTRL-0315 "Lateral Control"): PD with
    ``kp`` (N m/rad), ``kd`` (N m s/rad) to +-``flight_angle_deg`` (right +, left -), targets clamped
    to ``target_limits_deg``, output clamped to +-``max_torque`` (N m). CTRL-0315's gravity
    compensation (m_leg_motor g lateral_offset = 35.3 N m) is left out: its sign convention could not
    be mapped to ours (docs/control.md)."""

    kp: float = _nonneg()
    kd: float = _nonneg()
    flight_angle_deg: float = _in(-30.0, 30.0)
    target_limits_deg: tuple[float, float] = _interval(-90.0, 90.0)
    max_torque: float = _pos()
    _table = "control.lateral"


@dataclass(frozen=True, kw_only=True)
class HopParams(_Table):
    """The ``hop`` mode of the running controller (paper IV-B: virtual-spring hopping "with a
    basic leg placement strategy"): the target apex height ``apex_height`` (m; the hardware's
    1.091 m) sets the energy target m g y (no forward speed); the foot is placed by Raibert's rule
    x_foot - x_com = v T_s / 2 + k (v - ``desired_speed``) with T_s the last stance duration
    (CTRL-0315's Raibert hopping, k = ``placement_gain``, k_placement 0.2). ``deadbeat_share``
    beta > 0 (ours; 0, the default, keeps the fixed gain): k = beta / (omega sinh(omega T_s)),
    omega^2 = g T_c / (T_s l0), T_c the last stride (the primary's last two take-offs), g
    ``energy.gravity``: the gain that removes the share beta of the speed error in one stance of
    the linearised spring-mass stance (:func:`~atrias_pin.control.stages.placement_gain`); the fixed
    gain until a stride has been measured. ``stance_average`` n (ours; 1, the default, is
    CTRL-0315's last stance): T_s the mean of the last n stance durations (the two legs' stances
    alternate, and a foot placed ahead lengthens the stance that follows: with n = 1 a positive
    feedback through v T_s / 2, halved by n = 2; docs/control.md)."""

    apex_height: float = _pos()
    placement_gain: float = _nonneg()
    desired_speed: float = _in(-5.0, 5.0)
    deadbeat_share: float = _in(0.0, 2.0, default=0.0)
    stance_average: int = 1
    _table = "control.hop"

    def _check(self) -> None:
        n = self.stance_average
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ControlParameterError(f"control.hop.stance_average = {n!r}: must be a whole number >= 1")


@dataclass(frozen=True, kw_only=True)
class StartParams(_Table):
    """How ``run`` starts from standing (the paper does not say; CTRL-0315 starts in Raibert hopping
    and switches to the SMM controller on a flag): hop in place for ``hop_time`` (s), then raise the
    hopping's desired speed at ``acceleration`` (m/s^2) up to the policy's apex speed
    ``running_speed`` (m/s) with the energy target m (g y + v^2 / 2) moving from the hop's apex to the
    policy's ``running_apex_height`` (m); switch to the policy at the first take-off after
    ``switch_strides`` consecutive strides within ``speed_tolerance`` (m/s) of ``running_speed``.
    ``energy``: the energy target meanwhile, ``"system"`` (E_sys throughout: the robot hops high
    in place and the speed ramp turns height into speed) or ``"ramp"`` (m (g y + v^2 / 2) from the
    hop's apex at rest to the policy's apex and speed)."""

    hop_time: float = _nonneg()
    acceleration: float = _pos()
    running_speed: float = _in(0.0, 5.0)
    running_apex_height: float = _pos()
    speed_tolerance: float = _pos()
    switch_strides: int = 2
    energy: str = _choice("system", "ramp")
    _table = "control.start"

    def _check(self) -> None:
        n = self.switch_strides
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ControlParameterError(f"control.start.switch_strides = {n!r}: must be a whole number >= 1")


_TABLES: dict[str, type] = {
    "timing": TimingParams, "filters": FilterParams, "contact": ContactParams, "energy": EnergyParams,
    "stance": StanceParams, "lumped": LumpedModelParams, "distribution": DistributionParams,
    "sea": SeaControlParams, "swing": SwingParams, "lateral": LateralParams, "hop": HopParams,
    "start": StartParams,
}


@dataclass(frozen=True)
class ControlParams:
    """All parameters of the running controller (one preset's ``[control.*]`` tables)."""

    timing: TimingParams
    filters: FilterParams
    contact: ContactParams
    energy: EnergyParams
    stance: StanceParams
    lumped: LumpedModelParams
    distribution: DistributionParams
    sea: SeaControlParams
    swing: SwingParams
    lateral: LateralParams
    hop: HopParams
    start: StartParams

    def __post_init__(self) -> None:
        nyquist = 0.5 / self.timing.control_dt
        f = self.filters
        for key in ("velocity_cutoff_hz", "com_average_s", "notch_hz", "torque_rate_cutoff_hz",
                    "primary_angle_cutoff_hz"):
            if key == "com_average_s":
                if f.com_average_s < self.timing.control_dt:
                    raise ControlParameterError(
                        f"control.filters.com_average_s = {f.com_average_s}: must be >= one control "
                        f"period ({self.timing.control_dt} s)")
                continue
            if getattr(f, key) >= nyquist:
                raise ControlParameterError(f"control.filters.{key} = {getattr(f, key)}: must be below "
                                            f"the Nyquist frequency {nyquist:g} Hz")
        if f.grf_cutoff_rad_s / (2 * math.pi) >= nyquist:
            raise ControlParameterError(f"control.filters.grf_cutoff_rad_s = {f.grf_cutoff_rad_s}: must "
                                        f"be below the Nyquist frequency ({2 * math.pi * nyquist:g} rad/s)")

    def with_(self, **changes) -> "ControlParams":
        """A validated copy with tables replaced by instances or by dicts of changed fields, e.g.
        ``with_(sea={"torque_threshold": 65.0})``."""
        out = {}
        for k, v in changes.items():
            if k not in _TABLES:
                raise ControlParameterError(f"control: unknown table {k!r}; allowed: {sorted(_TABLES)}")
            cur = getattr(self, k)
            if isinstance(v, Mapping):
                v = replace(cur, **v)
            out[k] = v
        return replace(self, **out)

    def to_dict(self) -> dict:
        """Plain nested dict (for run metadata)."""
        return {k: {n: (dict(x) if isinstance(x, Mapping) else x) for n, x in asdict(getattr(self, k)).items()}
                for k in _TABLES}


def control_params_from_dict(preset: Mapping[str, Any]) -> ControlParams:
    """Build and validate :class:`ControlParams` from a parsed preset (its ``[control]`` table)."""
    tables = preset.get("control") if isinstance(preset, Mapping) else None
    if not isinstance(tables, Mapping):
        raise ControlParameterError("preset has no [control] table (see atrias_pin/presets/paper.toml)")
    unknown = set(tables) - set(_TABLES)
    if unknown:
        raise ControlParameterError(f"control: unknown table(s) {sorted(unknown)}; allowed: {sorted(_TABLES)}")
    out = {}
    for key, cls in _TABLES.items():
        if key not in tables:
            raise ControlParameterError(f"control.{key}: missing table")
        out[key] = cls.from_mapping(tables[key])
    return ControlParams(**out)


def load_control_params(preset: str | Path = "paper", torque_limit: float | None = None) -> ControlParams:
    """Control parameters of a preset (shipped name or TOML path). ``torque_limit`` (N m), if given,
    replaces ``control.distribution.torque_limit`` (the run's sagittal limit, e.g. 700 N m for
    ``upgrade-700``)."""
    params = control_params_from_dict(load_preset_dict(preset))
    if torque_limit is not None:
        params = params.with_(distribution={"torque_limit": torque_limit})
    return params


__all__ = ["ControlParameterError", "ControllerConfigError", "ControlParams", "TimingParams", "FilterParams", "ContactParams",
           "EnergyParams", "StanceParams", "LumpedModelParams", "DistributionParams",
           "SeaControlParams", "SwingParams", "LateralParams", "HopParams", "control_params_from_dict",
           "load_control_params", "SEA_ACTUATOR_NAMES"]
