"""Named errors of the spring-mass-model layer.

Every error says which argument was wrong, the value it had and what is allowed.  They derive from
:class:`atrias_pin.errors.AtriasError` and from ``ValueError`` (bad input) or ``RuntimeError``
(synthesis failed), so callers that only know the standard library can still catch them.
"""

from __future__ import annotations

from ..errors import AtriasError, AtriasRuntimeError, AtriasValueError

__all__ = [
    "SMMError",
    "SMMParameterError",
    "SMMStateError",
    "SMMPolicyError",
    "SMMGroundRangeError",
    "SMMSynthesisError",
]


class SMMError(AtriasError):
    """Base class of all errors raised by :mod:`atrias_pin.smm`."""


class SMMParameterError(SMMError, AtriasValueError):
    """A model parameter is non-physical (non-positive, not finite, wrong type)."""


class SMMStateError(SMMError, AtriasValueError):
    """An initial state cannot start a stride (apex below the leg's touchdown height, negative speed, ...)."""


class SMMPolicyError(SMMError, AtriasValueError):
    """A swing-leg policy is malformed or returned a non-finite angle (NaN, inf)."""


class SMMGroundRangeError(SMMError, AtriasValueError):
    """A ground-height range is empty, inverted or not finite."""


class SMMSynthesisError(SMMError, AtriasRuntimeError):
    """Deadbeat synthesis found no touchdown angle for any ground height of the requested range."""
