"""Errors raised by :mod:`atrias_pin.logs`."""

from __future__ import annotations

__all__ = ["RunDirectoryError", "LogSchemaError"]


class RunDirectoryError(ValueError):
    """A run directory cannot be created, written or read.

    The message always names the path and says why (for example "is not writable",
    "exists and is not empty", "contains a previous run", "has no metadata.json").
    """


class LogSchemaError(ValueError):
    """A logged row, column block or event does not fit the run's columns.

    The message names the column (or event field), the offending value and what is allowed.
    """
