"""Errors raised by :mod:`atrias_pin.logs`."""

from __future__ import annotations

from ..errors import AtriasRuntimeError, AtriasTypeError, AtriasValueError

__all__ = ["RunDirectoryError", "CorruptRunError", "LogSchemaError", "LogArgumentError", "LogTypeError",
           "RunClosedError", "LogContentError"]


class RunDirectoryError(AtriasValueError):
    """A run directory cannot be created, written or read.

    The message always names the path and says why (for example "is not writable",
    "exists and is not empty", "contains a previous run", "has no metadata.json").
    """


class CorruptRunError(RunDirectoryError):
    """A run directory whose files contradict its metadata.json: a closed run without its
    ``log.parquet`` (or with fewer rows than ``n_ticks`` says), or without ``events.parquet``
    (which the writer always writes). The message names the file and what the metadata says.
    """


class LogSchemaError(AtriasValueError):
    """A logged row, column block or event does not fit the run's columns.

    The message names the column (or event field), the offending value and what is allowed.
    """


class LogArgumentError(AtriasValueError):
    """A bad value of an argument of the writer, the readers or the metrics (``flush_every``,
    ``compression``, ``status``, reserved metadata keys, ``method``, ``skip_steps``, a log without
    the columns a metric needs, ...). The message names the argument, the value and what is allowed.
    """


class LogTypeError(AtriasTypeError):
    """An argument of the wrong type: a run directory that is not a str or path, metadata that is
    not a dict or holds a value JSON cannot store, a log that is not a pandas DataFrame."""


class RunClosedError(AtriasRuntimeError):
    """A RunWriter was used after it was closed."""


class LogContentError(AtriasValueError):
    """A run's log lacks the columns a reader needs (e.g. the ``q.<joint>`` columns of its
    configurations), or holds values it cannot use."""
