"""Physical parameters of ATRIAS as frozen, validated dataclasses loaded from TOML presets.

The presets live in ``atrias_pin/presets/<name>.toml``. The URDF is generated from these parameters
(:mod:`atrias_pin.model.urdf`), so the parameter set is the one source of truth for masses and
lengths; everything else (the controller's model, the simulator's plant, the viewer) loads the URDF.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

from ..errors import AtriasValueError


class ParameterError(AtriasValueError):
    """A parameter is missing, non-finite or outside its physical range.

    The message names the parameter (dotted path in the preset), the value and what is allowed.
    """


class PresetError(AtriasValueError):
    """An unknown preset name or an unreadable preset file."""


def _check_finite(name: str, value: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: must be a real number") from None
    if not math.isfinite(x):
        raise ParameterError(f"{name} = {value!r}: must be finite (not NaN or inf)")
    return x


def _check_positive(name: str, value: float, allow_zero: bool = False) -> float:
    x = _check_finite(name, value)
    if x < 0 or (x == 0 and not allow_zero):
        allowed = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name} = {value!r}: must be {allowed}")
    return x


def _check_vector(name: str, value, n: int, positive: bool = False) -> tuple[float, ...]:
    try:
        items = list(value)
    except TypeError:
        raise ParameterError(f"{name} = {value!r}: must be a list of {n} numbers") from None
    if len(items) != n:
        raise ParameterError(f"{name} = {value!r}: must have exactly {n} entries, got {len(items)}")
    check = _check_positive if positive else _check_finite
    return tuple(check(f"{name}[{i}]", v) for i, v in enumerate(items))


def _check_range(name: str, value) -> tuple[float, float]:
    lo, hi = _check_vector(name, value, 2)
    if not lo < hi:
        raise ParameterError(f"{name} = {list(value)!r}: must be [lower, upper] with lower < upper")
    return lo, hi


class ValidatedSection:
    """Base of the parameter dataclasses: per-field rules (field metadata ``rule``) run after
    construction, and :meth:`from_mapping` builds a section from a preset table, refusing unknown and
    missing keys. ``_prefix`` is the dotted table name used in error messages."""

    _prefix = ""

    def __post_init__(self) -> None:  # noqa: D105
        for f in fields(self):
            rule = f.metadata.get("rule")
            if rule is None:
                continue
            value = getattr(self, f.name)
            checked = rule(f"{self._prefix}{f.name}", value)
            object.__setattr__(self, f.name, checked)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], table: str | None = None):
        """Validated instance from a preset table ``data``; ``table`` names it in errors."""
        table = table if table is not None else cls._prefix.rstrip(".")
        if not isinstance(data, Mapping):
            raise ParameterError(f"{table}: must be a table, got {data!r}")
        expected = {f.name for f in fields(cls)}
        unknown = set(data) - expected
        if unknown:
            raise ParameterError(f"{table}: unknown key(s) {sorted(unknown)}; allowed: {sorted(expected)}")
        required = {f.name for f in fields(cls)
                    if f.default is MISSING and f.default_factory is MISSING}
        missing = required - set(data)
        if missing:
            raise ParameterError(f"{table}: missing key(s) {sorted(missing)}")
        obj = cls.__new__(cls)
        object.__setattr__(obj, "_prefix", f"{table}.")  # one class can serve several tables
        for f in fields(cls):
            value = data[f.name] if f.name in data else (
                f.default if f.default is not MISSING else f.default_factory())
            object.__setattr__(obj, f.name, value)
        obj.__post_init__()
        return obj


_Validated = ValidatedSection


def _pos(**kw):
    return field(metadata={"rule": _check_positive}, **kw)


def _nonneg(**kw):
    return field(metadata={"rule": lambda n, v: _check_positive(n, v, allow_zero=True)}, **kw)


def _fin(**kw):
    return field(metadata={"rule": _check_finite}, **kw)


def _vec(n: int, positive: bool = False, **kw):
    return field(metadata={"rule": lambda name, v: _check_vector(name, v, n, positive)}, **kw)


def _rng(**kw):
    return field(metadata={"rule": _check_range}, **kw)


@dataclass(frozen=True)
class Geometry(_Validated):
    """Lengths of the four-bar legs and the boom (m), the mount slant (deg)."""

    segment_length: float = _pos()
    shin_length: float = _pos()
    lower_leg_joint: float = _pos()
    hip_lateral_offset: float = _pos()
    mount_to_hip_vertical: float = _pos()
    mount_to_centreline: float = _fin()
    mount_slant_deg: float = _fin()
    boom_length: float = _pos()
    boom_roll_axis_height: float = _pos()
    foot_radius: float = _pos()
    _prefix = "robot.geometry."

    def __post_init__(self) -> None:
        super().__post_init__()
        if abs(self.shin_length - self.lower_leg_joint) > 1e-12:
            raise ParameterError(
                f"robot.geometry.shin_length = {self.shin_length} and robot.geometry.lower_leg_joint = "
                f"{self.lower_leg_joint}: must be equal (the four-bar is a parallelogram)"
            )
        if self.lower_leg_joint >= self.segment_length:
            raise ParameterError(
                f"robot.geometry.lower_leg_joint = {self.lower_leg_joint}: must be < segment_length = "
                f"{self.segment_length} (the four-bar joint lies between knee and foot)"
            )


@dataclass(frozen=True)
class Torso(_Validated):
    """Torso mass (kg), COM in the boom-mount frame (m), principal inertia (kg m^2)."""

    mass: float = _pos()
    com: tuple[float, float, float] = _vec(3)
    inertia: tuple[float, float, float] = _vec(3, positive=True)
    _prefix = "robot.torso."


@dataclass(frozen=True)
class HipShaft(_Validated):
    """Per-side hip shaft (motors and housing): mass, COM offsets (m), inertia (kg m^2)."""

    mass: float = _pos()
    com_lateral: float = _fin()
    com_up: float = _fin()
    inertia: tuple[float, float, float] = _vec(3, positive=True)
    inertia_lateral_up_product: float = _fin()
    _prefix = "robot.hip_shaft."


@dataclass(frozen=True)
class Segment(_Validated):
    """A four-bar link: mass (kg), COM along and normal to the link (m), inertia (kg m^2).

    ``inertia`` = (about the in-plane normal, about the hinge axis); the moment about the link's own
    axis is negligible for thin tubes and set to 1 % of the others.
    """

    mass: float = _pos()
    com_along: float = _fin()
    com_normal: float = _fin()
    inertia: tuple[float, float] = _vec(2, positive=True)
    _prefix = "robot.segment."


@dataclass(frozen=True)
class Boom(_Validated):
    """Boom tube, yaw shaft and counterweight."""

    tube_mass: float = _pos()
    tube_com: float = _pos()
    tube_inertia: tuple[float, float] = _vec(2, positive=True)
    yaw_shaft_mass: float = _pos()
    yaw_shaft_inertia: tuple[float, float, float] = _vec(3, positive=True)
    counterweight_mass: float = _nonneg()
    counterweight_mode: str = "force"
    _prefix = "robot.boom."

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.counterweight_mode not in ("force", "body"):
            raise ParameterError(
                f"robot.boom.counterweight_mode = {self.counterweight_mode!r}: must be 'force' or 'body'"
            )


@dataclass(frozen=True)
class Transmission(_Validated):
    """Gear ratios (output/motor speed ratio, > 0) and rotor inertias (kg m^2, motor side)."""

    sagittal_gear_ratio: float = _pos()
    sagittal_rotor_inertia: float = _pos()
    rotor_mass: float = _pos()
    abduction_gear_ratio: float = _pos()
    abduction_rotor_inertia: float = _pos()
    _prefix = "robot.transmission."

    @property
    def sagittal_reflected_inertia(self) -> float:
        """Rotor inertia seen at the joint, J N^2 (kg m^2): 3.75 for ATRIAS."""
        return self.sagittal_rotor_inertia * self.sagittal_gear_ratio**2

    @property
    def abduction_reflected_inertia(self) -> float:
        """Abduction rotor inertia seen at the joint, J N^2 (kg m^2)."""
        return self.abduction_rotor_inertia * self.abduction_gear_ratio**2


@dataclass(frozen=True)
class Limits(_Validated):
    """Joint ranges (deg) and peak joint torques (N m)."""

    thigh_deg: tuple[float, float] = _rng()
    shin_deg: tuple[float, float] = _rng()
    splay_deg: tuple[float, float] = _rng()
    abduction_deg: tuple[float, float] = _rng()
    sagittal_torque: float = _pos()
    abduction_torque: float = _pos()
    _prefix = "robot.limits."

    def __post_init__(self) -> None:
        super().__post_init__()
        lo, hi = self.splay_deg
        if not (0.0 < lo and hi < 180.0):
            raise ParameterError(f"robot.limits.splay_deg = {list(self.splay_deg)}: must lie in (0, 180)")


@dataclass(frozen=True)
class Lumped(_Validated):
    """The authors' lumped values, kept for comparison with what the full model gives."""

    total_mass_measured: float = _pos()
    reduced_gravity: float = _pos()
    com_above_hip: float = _fin()
    _prefix = "robot.lumped."


@dataclass(frozen=True)
class RobotParams(_Validated):
    """All physical parameters of ATRIAS on its boom (one preset)."""

    name: str
    description: str
    gravity: float = _pos()
    geometry: Geometry = None  # type: ignore[assignment]
    torso: Torso = None  # type: ignore[assignment]
    hip_shaft: HipShaft = None  # type: ignore[assignment]
    thigh: Segment = None  # type: ignore[assignment]
    shin: Segment = None  # type: ignore[assignment]
    lower_leg: Segment = None  # type: ignore[assignment]
    four_bar_link: Segment = None  # type: ignore[assignment]
    boom: Boom = None  # type: ignore[assignment]
    transmission: Transmission = None  # type: ignore[assignment]
    limits: Limits = None  # type: ignore[assignment]
    lumped: Lumped = None  # type: ignore[assignment]
    _prefix = "robot."

    @property
    def leg_mass(self) -> float:
        """Mass of the four links of one leg (kg)."""
        return self.thigh.mass + self.shin.mass + self.lower_leg.mass + self.four_bar_link.mass

    @property
    def robot_mass(self) -> float:
        """Mass of the robot without the boom (kg): torso, two hip shafts, two legs, four rotors."""
        return (
            self.torso.mass
            + 2 * (self.hip_shaft.mass + self.leg_mass)
            + 4 * self.transmission.rotor_mass
        )


_SECTIONS: dict[str, type] = {
    "geometry": Geometry,
    "torso": Torso,
    "hip_shaft": HipShaft,
    "thigh": Segment,
    "shin": Segment,
    "lower_leg": Segment,
    "four_bar_link": Segment,
    "boom": Boom,
    "transmission": Transmission,
    "limits": Limits,
    "lumped": Lumped,
}


def _build_section(name: str, cls: type, data: Mapping[str, Any]):
    return cls.from_mapping(data, f"robot.{name}")


def robot_params_from_dict(preset: Mapping[str, Any]) -> RobotParams:
    """Build and validate :class:`RobotParams` from a parsed preset (the TOML's top-level mapping)."""
    if "robot" not in preset:
        raise ParameterError("preset has no [robot] table")
    robot = dict(preset["robot"])
    kwargs: dict[str, Any] = {
        "name": str(preset.get("name", "custom")),
        "description": str(preset.get("description", "")),
    }
    if "gravity" not in robot:
        raise ParameterError("robot.gravity: missing")
    kwargs["gravity"] = robot.pop("gravity")
    for name, cls in _SECTIONS.items():
        if name not in robot:
            raise ParameterError(f"robot.{name}: missing table")
        kwargs[name] = _build_section(name, cls, robot.pop(name))
    if robot:
        raise ParameterError(
            f"robot: unknown key(s) {sorted(robot)}; allowed: gravity, {', '.join(_SECTIONS)}"
        )
    return RobotParams(**kwargs)


def available_presets() -> list[str]:
    """Names of the presets shipped in the package."""
    root = resources.files("atrias_pin") / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def load_preset_dict(preset: str | Path) -> dict[str, Any]:
    """Parse a preset: a shipped name (see :func:`available_presets`) or a path to a TOML file."""
    path = Path(str(preset))
    if path.suffix == ".toml" and path.exists():
        text = path.read_text()
    else:
        names = available_presets()
        if str(preset) not in names:
            raise PresetError(f"preset = {str(preset)!r}: unknown; available presets: {names} "
                              "(or a path to a .toml file)")
        text = (resources.files("atrias_pin") / "presets" / f"{preset}.toml").read_text()
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PresetError(f"preset {str(preset)!r}: not valid TOML: {exc}") from None


def load_robot_params(preset: str | Path = "paper") -> RobotParams:
    """Load and validate the robot parameters of a preset."""
    return robot_params_from_dict(load_preset_dict(preset))
