"""Named errors of the spring-mass-model layer.

Every error says which argument was wrong, the value it had and what is allowed.  They derive from
``ValueError`` (bad input) so callers that only know the standard library can still catch them.
"""

from __future__ import annotations

__all__ = [
    "SMMError",
    "SMMParameterError",
    "SMMStateError",
    "SMMPolicyError",
    "SMMGroundRangeError",
    "SMMSynthesisError",
]


class SMMError(Exception):
    """Base class of all errors raised by :mod:`atrias_pin.smm`."""


class SMMParameterError(SMMError, ValueError):
    """A model parameter is non-physical (non-positive, not finite, wrong type)."""


class SMMStateError(SMMError, ValueError):
    """An initial state cannot start a stride (apex below the leg's touchdown height, negative speed, ...)."""


class SMMPolicyError(SMMError, ValueError):
    """A swing-leg policy is malformed or returned a non-finite angle (NaN, inf)."""


class SMMGroundRangeError(SMMError, ValueError):
    """A ground-height range is empty, inverted or not finite."""


class SMMSynthesisError(SMMError, RuntimeError):
    """Deadbeat synthesis found no touchdown angle for any ground height of the requested range."""
