"""Simulator parameters (ground, hard stops, sensors, stepping) as frozen validated dataclasses.

They come from the same preset TOML as the robot (tables ``[ground]``, ``[hard_stops]``,
``[sensors]``, ``[sim]``) and are recorded in every run's metadata.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Mapping

from ..model.params import (ParameterError, ValidatedSection, _check_finite, _check_positive, _nonneg,
                            _pos, load_preset_dict)


class _Section(ValidatedSection):
    """A simulator table: ``_table`` is its name in the preset (and in error messages)."""

    _table = ""

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if "_table" in cls.__dict__:
            cls._prefix = f"{cls._table}."

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], table: str | None = None):
        return super().from_mapping(data, table if table is not None else cls._table)


@dataclass(frozen=True)
class GroundParams(_Section):
    """Compliant ground (sheet section 5). Stiffness N/m, speeds m/s."""

    normal_stiffness: float = _pos()
    normal_vmax: float = _pos()
    tangential_stiffness: float = _pos()
    tangential_vmax: float = _pos()
    mu_stick: float = _pos()
    mu_slide: float = _pos()
    v_limit: float = _pos()
    _table = "ground"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.mu_slide > self.mu_stick:
            raise ParameterError(f"ground.mu_slide = {self.mu_slide}: must be <= ground.mu_stick = "
                                 f"{self.mu_stick}")


@dataclass(frozen=True)
class HardStopParams(_Section):
    """Joint hard stops: the ground's law in joint space (N m/rad, rad/s, deg)."""

    stiffness: float = _pos()
    vmax: float = _pos()
    max_penetration_deg: float = _pos()
    _table = "hard_stops"


@dataclass(frozen=True)
class SensorParams(_Section):
    """Encoder noise: standard deviation (rad) of the Gaussian noise on every channel."""

    noise_std: float = _nonneg()
    _table = "sensors"


#: Time-stepping schemes of the plant (:mod:`atrias_pin.sim.plant`): ``midpoint`` (second order,
#: the default) and ``euler`` (linearly implicit Euler, first order, the first simulator's scheme).
INTEGRATORS: tuple[str, ...] = ("midpoint", "euler")
#: Rotor models: ``geared`` (the rotor turns N times its output: exact gear kinematics) and
#: ``armature`` (reflected inertia on the output joint only, as the robot model).
ROTOR_MODELS: tuple[str, ...] = ("geared", "armature")


@dataclass(frozen=True)
class StepParams(_Section):
    """Stepping: plant step ``dt`` and controller period ``control_dt`` (s), logging decimation,
    stop conditions, the time-stepping scheme ``integrator`` (:data:`INTEGRATORS`) and the
    ``rotor_model`` (:data:`ROTOR_MODELS`)."""

    dt: float = _pos()
    control_dt: float = _pos()
    fall_height: float = _pos()
    max_pitch_deg: float = _pos()
    max_speed: float = _pos()
    log_every: int = 1
    integrator: str = "midpoint"
    rotor_model: str = "geared"
    _table = "sim"

    def __post_init__(self) -> None:
        super().__post_init__()
        ratio = self.control_dt / self.dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ParameterError(
                f"sim.dt = {self.dt}: must divide sim.control_dt = {self.control_dt} into a whole "
                f"number of plant steps (e.g. {self.control_dt / 2:g} or {self.control_dt:g})")
        if isinstance(self.log_every, bool) or not isinstance(self.log_every, int) or self.log_every < 1:
            raise ParameterError(f"sim.log_every = {self.log_every!r}: must be a whole number >= 1")
        if self.integrator not in INTEGRATORS:
            raise ParameterError(f"sim.integrator = {self.integrator!r}: unknown scheme; allowed: "
                                 f"{list(INTEGRATORS)}")
        if self.rotor_model not in ROTOR_MODELS:
            raise ParameterError(f"sim.rotor_model = {self.rotor_model!r}: unknown rotor model; "
                                 f"allowed: {list(ROTOR_MODELS)}")

    @property
    def substeps(self) -> int:
        """Plant steps per control period."""
        return int(round(self.control_dt / self.dt))


@dataclass(frozen=True)
class SimParams:
    """All simulator parameters of a preset."""

    ground: GroundParams
    hard_stops: HardStopParams
    sensors: SensorParams
    step: StepParams

    def to_dict(self) -> dict:
        """Plain dict (for run metadata)."""
        return {"ground": asdict(self.ground), "hard_stops": asdict(self.hard_stops),
                "sensors": asdict(self.sensors), "sim": asdict(self.step)}

    def with_step(self, **changes) -> "SimParams":
        """A copy with some ``[sim]`` values changed (validated)."""
        return replace(self, step=StepParams(**{**asdict(self.step), **changes}))


def sim_params_from_dict(preset: Mapping[str, Any]) -> SimParams:
    """Build and validate :class:`SimParams` from a parsed preset."""
    tables = {"ground": GroundParams, "hard_stops": HardStopParams, "sensors": SensorParams,
              "sim": StepParams}
    out = {}
    for key, cls in tables.items():
        if key not in preset:
            raise ParameterError(f"preset has no [{key}] table")
        out[key] = cls.from_mapping(preset[key])
    return SimParams(out["ground"], out["hard_stops"], out["sensors"], out["sim"])


def load_sim_params(preset: str | Path = "paper") -> SimParams:
    """Simulator parameters of a preset (name or TOML path)."""
    return sim_params_from_dict(load_preset_dict(preset))


__all__ = ["INTEGRATORS", "ROTOR_MODELS", "GroundParams", "HardStopParams", "SensorParams", "StepParams", "SimParams",
           "sim_params_from_dict", "load_sim_params", "_check_finite"]
