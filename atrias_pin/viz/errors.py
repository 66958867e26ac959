"""Errors raised by :mod:`atrias_pin.viz`.

Every message names the parameter or path, the value and what is allowed, in one line.
"""

from __future__ import annotations

from ..errors import AtriasValueError

__all__ = ["VizError", "RunNotFoundError", "NotARunError", "OutputPathError", "PortInUseError",
           "LogContentError"]


class VizError(AtriasValueError):
    """Base class of the viewer's errors."""


class RunNotFoundError(VizError, FileNotFoundError):
    """The run directory does not exist."""


class NotARunError(VizError):
    """The path exists but is not a run directory (no valid metadata.json), or cannot be read."""


class LogContentError(VizError):
    """The run's log lacks the columns a view needs, or holds values it cannot use."""


class OutputPathError(VizError, OSError):
    """An output file (HTML, PNG) cannot be written at the given path."""


class PortInUseError(VizError, OSError):
    """The viewer server cannot listen on the requested host and port (already in use)."""
