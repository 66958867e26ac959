"""The plant/controller boundary: what the robot senses and what it commands.

A controller sees only a :class:`Measurement` (encoder angles with noise, sampled at the control rate)
and returns a :class:`Command` (a torque per actuator). It never sees the simulator's true state, so
the same controller could drive the hardware or another simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from .errors import AtriasValueError

#: Encoder channels, in order: the 13 channels of the paper's simulator (boom yaw, roll and pitch
#: encoders, the two abduction angles, the four segment (leg) encoders and the four motor encoders
#: on the motor side of each leaf spring). Angles in rad, named after the URDF joints.
ENCODER_CHANNELS: tuple[str, ...] = (
    "boom_yaw", "boom_roll", "torso_pitch",
    "left_hip_abduction", "left_thigh_front", "left_thigh_back",
    "right_hip_abduction", "right_thigh_front", "right_thigh_back",
    "left_motor_front", "left_motor_back", "right_motor_front", "right_motor_back",
)

#: Actuators, in order: four sagittal (SEA) motors and two abduction motors. Torques in N m at the
#: joint (after the gearbox).
ACTUATORS: tuple[str, ...] = (
    "left_front", "left_back", "right_front", "right_back", "left_abduction", "right_abduction",
)


class CommandError(AtriasValueError):
    """A :class:`Command` built from the wrong number of torques or an unknown actuator name."""


@dataclass(frozen=True)
class Measurement:
    """One sample of the robot's sensors.

    ``time`` (s) of the sample; ``positions`` (rad) in :data:`ENCODER_CHANNELS` order. Index by
    channel name: ``m["left_thigh_front"]``.
    """

    time: float
    positions: np.ndarray

    def __getitem__(self, channel: str) -> float:
        return float(self.positions[_CHANNEL_INDEX[channel]])

    def as_dict(self) -> dict[str, float]:
        """Channel name -> value."""
        return {n: float(v) for n, v in zip(ENCODER_CHANNELS, self.positions)}


@dataclass(frozen=True)
class Command:
    """Torque per actuator (N m at the joint), in :data:`ACTUATORS` order."""

    torques: np.ndarray = field(default_factory=lambda: np.zeros(len(ACTUATORS)))

    def __post_init__(self) -> None:
        t = self.torques
        if type(t) is np.ndarray and t.dtype == _FLOAT and t.shape == _COMMAND_SHAPE:
            return  # already what the check would make of it (a controller's own output, each tick)
        try:
            t = np.asarray(self.torques, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            t = None
        if t is None or t.shape != (len(ACTUATORS),):
            from ._validate import short_repr

            got = f"shape {np.shape(self.torques)}" if t is not None else type(self.torques).__name__
            raise CommandError(f"Command.torques = {short_repr(self.torques)} ({got}): "
                               f"must be {len(ACTUATORS)} torques (N m) in ACTUATORS order "
                               f"({', '.join(ACTUATORS)})")
        object.__setattr__(self, "torques", t)

    @classmethod
    def from_dict(cls, torques: dict[str, float]) -> "Command":
        """Build from actuator name -> torque (missing actuators get 0)."""
        unknown = set(torques) - set(ACTUATORS)
        if unknown:
            raise CommandError(f"Command.from_dict: unknown actuator(s) {sorted(unknown)}; allowed: "
                               f"{list(ACTUATORS)}")
        return cls(np.array([float(torques.get(a, 0.0)) for a in ACTUATORS]))

    def __getitem__(self, actuator: str) -> float:
        return float(self.torques[_ACTUATOR_INDEX[actuator]])


@runtime_checkable
class Controller(Protocol):
    """What the simulator (or the hardware) drives.

    ``reset(measurement)`` is called once with the first sample; ``step(measurement)`` once per control
    period and returns the command held until the next period (zero-order hold). ``signals()`` may
    return a dict of named floats to log (as ``ctrl.<name>`` columns).
    """

    name: str

    def reset(self, measurement: Measurement) -> None: ...

    def step(self, measurement: Measurement) -> Command: ...

    def signals(self) -> dict[str, float]: ...


_CHANNEL_INDEX = {n: i for i, n in enumerate(ENCODER_CHANNELS)}
_FLOAT = np.dtype(float)
_COMMAND_SHAPE = (len(ACTUATORS),)
_ACTUATOR_INDEX = {n: i for i, n in enumerate(ACTUATORS)}
