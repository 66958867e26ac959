"""Actuator parameters (SEA springs, DC motors, amplifier, gearbox friction, torque limits) as frozen
validated dataclasses, loaded from the ``[actuators]`` tables of a preset TOML.

Numbers and sources: parameters sheet sections 3 and 4 (``shared/reference/atrias-parameters.md``);
``docs/model.md`` ("Actuators") gives the equations and the choices made.

Torque-limit presets (``[actuators.torque_limits.<name>]``) set the amplifiers' current limits; a
sagittal limit may be given as a peak joint torque (``sagittal_torque``, N m, converted through
Kt N eta) or directly as a current (``sagittal_current``, A).
"""

from __future__ import annotations

import math
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..interface import ACTUATORS
from ..model.params import ParameterError, PresetError, _check_positive, load_preset_dict

#: The four series-elastic (sagittal) actuators and the two abduction actuators, in ACTUATORS order.
SEA_NAMES: tuple[str, ...] = ACTUATORS[:4]
ABDUCTION_NAMES: tuple[str, ...] = ACTUATORS[4:]
#: Default torque-limit preset (the paper's current hardware).
DEFAULT_TORQUE_LIMIT = "paper-300"


class ActuatorParameterError(ParameterError):
    """An actuator parameter is missing, non-finite or outside its physical range (the message names
    the key, the value and what is allowed)."""


class CurrentLimitError(ActuatorParameterError):
    """A current limit the amplifier's bus cannot drive (above the stall current V_bus / R)."""


class TorqueLimitPresetError(PresetError):
    """An unknown torque-limit preset name."""


def _pos(**kw):
    return field(metadata={"rule": _check_positive}, **kw)


def _nonneg(**kw):
    return field(metadata={"rule": lambda n, v: _check_positive(n, v, allow_zero=True)}, **kw)


def _wrap(rule):
    def checked(name, value):
        try:
            return rule(name, value)
        except ActuatorParameterError:
            raise
        except ParameterError as exc:
            raise ActuatorParameterError(str(exc)) from None
    return checked


class _Table:
    """Validated section of ``[actuators.*]``: every field with a rule is checked on construction."""

    _table = "actuators"

    def __post_init__(self) -> None:
        for f in fields(self):
            rule = f.metadata.get("rule")
            if rule is not None:
                object.__setattr__(self, f.name, _wrap(rule)(f"{self._table}.{f.name}",
                                                              getattr(self, f.name)))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], table: str | None = None):
        table = table or cls._table
        if not isinstance(data, Mapping):
            raise ActuatorParameterError(f"{table}: must be a table, got {data!r}")
        names = {f.name for f in fields(cls) if not f.name.startswith("_")}
        unknown = set(data) - names
        if unknown:
            raise ActuatorParameterError(f"{table}: unknown key(s) {sorted(unknown)}; "
                                         f"allowed: {sorted(names)}")
        required = {f.name for f in fields(cls)
                    if f.default is MISSING and f.default_factory is MISSING}
        missing = required - set(data)
        if missing:
            raise ActuatorParameterError(f"{table}: missing key(s) {sorted(missing)}")
        if "_table" in {f.name for f in fields(cls)}:
            return cls(**data, _table=table)
        return cls(**data)


@dataclass(frozen=True)
class MotorParams(_Table):
    """A brushed DC motor (motor side): torque constant Kt (N m/A), back-EMF constant Kb (V s/rad),
    winding resistance R (ohm) and inductance L (H), gearbox efficiency eta in (0, 1].

    The output torque of the gearbox is Kt i N eta (N m); the back-EMF is Kb N omega_out (V)."""

    torque_constant: float = _pos()
    back_emf_constant: float = _pos()
    resistance: float = _pos()
    inductance: float = _pos()
    efficiency: float = _pos()
    _table: str = field(default="actuators.sagittal_motor", repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.efficiency > 1.0:
            raise ActuatorParameterError(f"{self._table}.efficiency = {self.efficiency!r}: "
                                         "must be in (0, 1]")

    @property
    def electrical_time_constant(self) -> float:
        """L / R (s)."""
        return self.inductance / self.resistance

    def stall_current(self, voltage: float) -> float:
        """Current at zero speed under ``voltage`` (A): V / R."""
        return voltage / self.resistance


@dataclass(frozen=True)
class AmplifierParams(_Table):
    """The motor amplifiers: DC bus voltage (V), closed current-loop bandwidth (Hz), and ``mode``:

    * ``"current"``: current (torque) control, first-order closed loop of bandwidth
      ``current_bandwidth_hz`` with back-EMF compensation, voltage clipped at +-bus;
    * ``"voltage"``: open loop, V = clip(R tau_cmd / (Kt N eta), +-bus) with the current limiter
      clamping |i| <= I_max (a plain PWM drive; for tests and studies).
    """

    bus_voltage: float = _pos()
    current_bandwidth_hz: float = _pos()
    mode: str = "current"
    _table = "actuators.amplifier"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.mode not in ("current", "voltage"):
            raise ActuatorParameterError(f"actuators.amplifier.mode = {self.mode!r}: "
                                         "must be 'current' or 'voltage'")


@dataclass(frozen=True)
class SeaParams(_Table):
    """Leaf springs: stiffness per sagittal actuator (N m/rad, ``{left_front = ..., ...}``) and a
    damping (N m s/rad, the same for all four)."""

    stiffness: Mapping[str, float]
    damping: float = _nonneg()
    _table = "actuators.sea"

    def __post_init__(self) -> None:
        super().__post_init__()
        k = self.stiffness
        if not isinstance(k, Mapping):
            raise ActuatorParameterError(f"actuators.sea.stiffness = {k!r}: must be a table "
                                         f"{{{', '.join(n + ' = ...' for n in SEA_NAMES)}}} (N m/rad)")
        if set(k) != set(SEA_NAMES):
            raise ActuatorParameterError(f"actuators.sea.stiffness: keys {sorted(k)}; expected exactly "
                                         f"{list(SEA_NAMES)}")
        checked = {n: _wrap(_check_positive)(f"actuators.sea.stiffness.{n}", k[n]) for n in SEA_NAMES}
        object.__setattr__(self, "stiffness", checked)

    def vector(self) -> np.ndarray:
        """Stiffnesses in SEA_NAMES order (N m/rad)."""
        return np.array([self.stiffness[n] for n in SEA_NAMES])


@dataclass(frozen=True)
class FrictionParams(_Table):
    """Gearbox friction at the motor, in joint-side units (N m, N m s/rad, rad/s at the gear output):

    tau_f(w) = -[(tau_C + (tau_brk - tau_C) exp(-|w| / w_s)) tanh(w / w_lin) + b w]

    ``breakaway_torque`` tau_brk, ``coulomb_torque`` tau_C (<= tau_brk), ``viscous`` b,
    ``stribeck_speed`` w_s, ``linear_speed`` w_lin (the width of the regularised zero crossing).
    All zero torques give no friction."""

    breakaway_torque: float = _nonneg()
    coulomb_torque: float = _nonneg()
    viscous: float = _nonneg()
    stribeck_speed: float = _pos()
    linear_speed: float = _pos()
    _table = "actuators.friction"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.coulomb_torque > self.breakaway_torque:
            raise ActuatorParameterError(
                f"actuators.friction.coulomb_torque = {self.coulomb_torque}: must be <= breakaway_torque "
                f"= {self.breakaway_torque}")

    def torque(self, w):
        """Friction torque (N m) on the rotor at output-side speed ``w`` (rad/s) and its derivative
        d tau / d w (N m s/rad); arrays or floats."""
        w = np.asarray(w, dtype=float)
        e = np.exp(-np.abs(w) / self.stribeck_speed)
        level = self.coulomb_torque + (self.breakaway_torque - self.coulomb_torque) * e
        th = np.tanh(w / self.linear_speed)
        tau = -(level * th + self.viscous * w)
        dlevel = -(self.breakaway_torque - self.coulomb_torque) * e * np.sign(w) / self.stribeck_speed
        dtau = -(dlevel * th + level * (1.0 - th * th) / self.linear_speed + self.viscous)
        return tau, dtau

    @property
    def peak_torque(self) -> float:
        """Largest friction torque the regularised law develops at any speed (N m): the load it can
        hold (below tau_brk because the regularisation and the Stribeck decay overlap)."""
        w = np.geomspace(1e-4 * self.linear_speed, 50 * max(self.linear_speed, self.stribeck_speed), 4000)
        return float(np.max(-self.torque(w)[0]))


@dataclass(frozen=True)
class TorqueLimit:
    """A torque-limit preset: amplifier current limits (A) of the sagittal and abduction motors."""

    name: str
    description: str
    sagittal_current: float
    abduction_current: float

    def __post_init__(self) -> None:
        for n in ("sagittal_current", "abduction_current"):
            object.__setattr__(self, n, _wrap(_check_positive)(
                f"actuators.torque_limits.{self.name}.{n}", getattr(self, n)))


@dataclass(frozen=True)
class ActuatorParams:
    """Everything the actuator models need. Gear ratios come from the preset's
    ``[robot.transmission]`` (the URDF is generated from it; :class:`SeaActuators` checks they agree).
    """

    sea: SeaParams
    sagittal_motor: MotorParams
    abduction_motor: MotorParams
    amplifier: AmplifierParams
    friction: FrictionParams
    limit: TorqueLimit
    sagittal_gear_ratio: float
    abduction_gear_ratio: float

    def __post_init__(self) -> None:
        for n in ("sagittal_gear_ratio", "abduction_gear_ratio"):
            object.__setattr__(self, n, _wrap(_check_positive)(f"robot.transmission.{n}", getattr(self, n)))
        for kind, motor, current in (("sagittal", self.sagittal_motor, self.limit.sagittal_current),
                                     ("abduction", self.abduction_motor, self.limit.abduction_current)):
            stall = motor.stall_current(self.amplifier.bus_voltage)
            if current > stall:
                raise CurrentLimitError(
                    f"actuators.torque_limits.{self.limit.name}.{kind}_current = {current:g} A: above "
                    f"what the {self.amplifier.bus_voltage:g} V bus can drive through the {kind} motor "
                    f"(stall current V_bus / R = {stall:.1f} A)")
            wc = 2 * math.pi * self.amplifier.current_bandwidth_hz
            if wc <= motor.resistance / motor.inductance:
                raise ActuatorParameterError(
                    f"actuators.amplifier.current_bandwidth_hz = "
                    f"{self.amplifier.current_bandwidth_hz:g}: must be above the {kind} motor's "
                    f"open-loop corner R / (2 pi L) = "
                    f"{motor.resistance / motor.inductance / (2 * math.pi):.1f} Hz")

    # ------------------------------------------------------------------ derived
    @property
    def sagittal_torque_per_amp(self) -> float:
        """Joint torque per ampere of the sagittal motors, Kt N eta (N m/A)."""
        m = self.sagittal_motor
        return m.torque_constant * self.sagittal_gear_ratio * m.efficiency

    @property
    def abduction_torque_per_amp(self) -> float:
        """Joint torque per ampere of the abduction motors, Kt N_h eta_h (N m/A)."""
        m = self.abduction_motor
        return m.torque_constant * self.abduction_gear_ratio * m.efficiency

    @property
    def sagittal_torque_limit(self) -> float:
        """Peak joint torque of a sagittal motor, I_max Kt N eta (N m)."""
        return self.limit.sagittal_current * self.sagittal_torque_per_amp

    @property
    def abduction_torque_limit(self) -> float:
        """Peak joint torque of an abduction motor, I_max Kt N_h eta_h (N m)."""
        return self.limit.abduction_current * self.abduction_torque_per_amp

    @property
    def sagittal_no_load_speed(self) -> float:
        """No-load joint speed of a sagittal motor at the bus voltage, V / (Kb N) (rad/s)."""
        kb = self.sagittal_motor.back_emf_constant
        return self.amplifier.bus_voltage / (kb * self.sagittal_gear_ratio)

    def torque_limits(self) -> np.ndarray:
        """Peak joint torque per actuator in ACTUATORS order (N m)."""
        return np.array([self.sagittal_torque_limit] * 4 + [self.abduction_torque_limit] * 2)

    def with_(self, **changes) -> "ActuatorParams":
        """A validated copy with some sections replaced, e.g. ``with_(amplifier=AmplifierParams(...))``
        or a section's fields as a dict: ``with_(amplifier={"mode": "voltage"})``."""
        out = {}
        for k, v in changes.items():
            cur = getattr(self, k)
            if isinstance(v, Mapping) and hasattr(cur, "__dataclass_fields__"):
                base = {f.name: getattr(cur, f.name) for f in fields(cur)}
                v = type(cur)(**{**base, **v})
            out[k] = v
        return ActuatorParams(**{**{f.name: getattr(self, f.name) for f in fields(self)}, **out})

    def to_dict(self) -> dict:
        """Plain dict (for run metadata), with the derived limits."""
        d = {}
        for f in fields(self):
            val = getattr(self, f.name)
            if hasattr(val, "__dataclass_fields__"):
                d[f.name] = {k: (dict(x) if isinstance(x, Mapping) else x) for k, x in asdict(val).items()
                             if not k.startswith("_")}
            else:
                d[f.name] = val
        d["derived"] = {"sagittal_torque_limit": self.sagittal_torque_limit,
                        "abduction_torque_limit": self.abduction_torque_limit,
                        "sagittal_torque_per_amp": self.sagittal_torque_per_amp,
                        "sagittal_no_load_speed": self.sagittal_no_load_speed,
                        "friction_peak_torque": self.friction.peak_torque}
        return d


# ------------------------------------------------------------------------------------- loading
def _actuator_tables(preset: Mapping[str, Any]) -> Mapping[str, Any]:
    if "actuators" not in preset or not isinstance(preset["actuators"], Mapping):
        raise ActuatorParameterError("preset has no [actuators] table (see atrias_pin/presets/paper.toml)")
    return preset["actuators"]


def available_torque_limits(preset: str | Path | Mapping[str, Any] = "paper") -> list[str]:
    """Names of the torque-limit presets of a preset (``[actuators.torque_limits.*]``)."""
    data = preset if isinstance(preset, Mapping) else load_preset_dict(preset)
    return sorted(_actuator_tables(data).get("torque_limits", {}))


def _torque_limit(tables, name: str, motor: MotorParams, gear: float) -> TorqueLimit:
    limits = tables.get("torque_limits", {})
    if not isinstance(name, str) or name not in limits:
        raise TorqueLimitPresetError(f"torque_limit = {name!r}: unknown; available: {sorted(limits)}")
    t = limits[name]
    table = f"actuators.torque_limits.{name}"
    allowed = {"description", "sagittal_torque", "sagittal_current", "abduction_current"}
    unknown = set(t) - allowed
    if unknown:
        raise ActuatorParameterError(f"{table}: unknown key(s) {sorted(unknown)}; "
                                     f"allowed: {sorted(allowed)}")
    if ("sagittal_torque" in t) == ("sagittal_current" in t):
        raise ActuatorParameterError(f"{table}: give exactly one of sagittal_torque (N m) or "
                                     "sagittal_current (A)")
    if "abduction_current" not in t:
        raise ActuatorParameterError(f"{table}: missing key abduction_current (A)")
    if "sagittal_torque" in t:
        torque = _wrap(_check_positive)(f"{table}.sagittal_torque", t["sagittal_torque"])
        current = torque / (motor.torque_constant * gear * motor.efficiency)
    else:
        current = t["sagittal_current"]
    return TorqueLimit(name, str(t.get("description", "")), current, t["abduction_current"])


def actuator_params_from_dict(preset: Mapping[str, Any], torque_limit: str = DEFAULT_TORQUE_LIMIT
                              ) -> ActuatorParams:
    """Build and validate :class:`ActuatorParams` from a parsed preset and a torque-limit name."""
    tables = _actuator_tables(preset)
    for key in ("sea", "sagittal_motor", "abduction_motor", "amplifier", "friction"):
        if key not in tables:
            raise ActuatorParameterError(f"preset has no [actuators.{key}] table")
    try:
        tr = preset["robot"]["transmission"]
        n_sag, n_abd = tr["sagittal_gear_ratio"], tr["abduction_gear_ratio"]
    except (KeyError, TypeError):
        raise ActuatorParameterError("preset has no robot.transmission.sagittal_gear_ratio / "
                                     "abduction_gear_ratio (the gear ratios of the motors)") from None
    n_sag = _wrap(_check_positive)("robot.transmission.sagittal_gear_ratio", n_sag)
    n_abd = _wrap(_check_positive)("robot.transmission.abduction_gear_ratio", n_abd)
    sag = MotorParams.from_mapping(tables["sagittal_motor"], "actuators.sagittal_motor")
    abd = MotorParams.from_mapping(tables["abduction_motor"], "actuators.abduction_motor")
    sea = SeaParams.from_mapping(tables["sea"])
    amp = AmplifierParams.from_mapping(tables["amplifier"])
    fric = FrictionParams.from_mapping(tables["friction"])
    limit = _torque_limit(tables, torque_limit, sag, n_sag)
    return ActuatorParams(sea, sag, abd, amp, fric, limit, n_sag, n_abd)


def load_actuator_params(preset: str | Path = "paper", torque_limit: str = DEFAULT_TORQUE_LIMIT
                         ) -> ActuatorParams:
    """Actuator parameters of a preset (shipped name or TOML path) with a torque-limit preset
    (``paper-300``, ``upgrade-700``, ...; see :func:`available_torque_limits`)."""
    return actuator_params_from_dict(load_preset_dict(preset), torque_limit)


__all__ = ["ActuatorParameterError", "CurrentLimitError", "TorqueLimitPresetError", "MotorParams",
           "AmplifierParams", "SeaParams", "FrictionParams", "TorqueLimit", "ActuatorParams",
           "available_torque_limits", "actuator_params_from_dict", "load_actuator_params",
           "SEA_NAMES", "ABDUCTION_NAMES", "DEFAULT_TORQUE_LIMIT"]

