"""The plant's errors (raised by the Python plant, :mod:`atrias_pin.sim.plant`, and its compiled
backend, :mod:`atrias_pin.sim.compiled`, which imports nothing of the plant)."""

from __future__ import annotations

from ..errors import AtriasRuntimeError, AtriasTypeError, AtriasValueError


class PlantError(AtriasRuntimeError):
    """The plant's state became invalid (non-finite, or a hard stop penetrated too far)."""


class PlantInputError(AtriasValueError):
    """A bad argument to the plant (the message names it, its value and what is allowed)."""


class PlantTypeError(AtriasTypeError):
    """An argument of the wrong type for the plant (the message names it and what is expected)."""


__all__ = ["PlantError", "PlantInputError", "PlantTypeError"]
