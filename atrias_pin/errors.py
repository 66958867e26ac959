"""The error hierarchy of atrias-pin: every error the library raises on purpose derives from
:class:`AtriasError`, and each also subclasses the matching built-in (``ValueError``, ``TypeError``,
``RuntimeError``), so ``except ValueError`` keeps working for callers who do not know this package.

Messages name the parameter, the value received and what is allowed, e.g.
``duration = -1.0: must be a finite number of seconds > 0``.

This module imports nothing but the standard library (the spring-mass layer uses it and must not
import Pinocchio).
"""

from __future__ import annotations


class AtriasError(Exception):
    """Base class of the errors raised by atrias-pin."""


class AtriasValueError(AtriasError, ValueError):
    """A parameter has a value outside what is allowed (range, shape, finiteness, unknown name)."""


class AtriasTypeError(AtriasError, TypeError):
    """A parameter has the wrong type (e.g. a string where a number of seconds is expected)."""


class AtriasRuntimeError(AtriasError, RuntimeError):
    """Something failed while running (a diverged plant, a failed synthesis)."""


__all__ = ["AtriasError", "AtriasValueError", "AtriasTypeError", "AtriasRuntimeError"]
