"""Errors raised by :mod:`atrias_pin.viz`.

Every message names the parameter or path, the value and what is allowed, in one line.
"""

from __future__ import annotations

from ..errors import AtriasTypeError, AtriasValueError
from ..logs.errors import LogContentError as _LogContentError

__all__ = ["VizError", "VizTypeError", "RunNotFoundError", "NotARunError", "OutputPathError",
           "PortInUseError", "LogContentError", "check_path", "check_robot"]


class VizError(AtriasValueError):
    """Base class of the viewer's errors."""


class VizTypeError(VizError, AtriasTypeError):
    """An argument of the wrong type (a run path that is not a str or path, a log that is not a
    DataFrame, a robot that is not an ATRIAS Robot); a ``TypeError`` (and a ``ValueError``, as
    every :class:`VizError`)."""


class RunNotFoundError(VizError, FileNotFoundError):
    """The run directory does not exist."""


class NotARunError(VizError):
    """The path exists but is not a run directory (no valid metadata.json), or cannot be read."""


class LogContentError(VizError, _LogContentError):
    """The run's log lacks the columns a view needs, or holds values it cannot use."""


class OutputPathError(VizError, OSError):
    """An output file (HTML, PNG) cannot be written at the given path."""


class PortInUseError(VizError, OSError):
    """The viewer server cannot listen on the requested host and port (already in use)."""


def check_path(name: str, path):
    """``path`` if it is a non-empty str or os.PathLike, else :class:`VizTypeError` naming ``name``."""
    import os

    if not isinstance(path, (str, os.PathLike)) or not isinstance(os.fspath(path), str) \
            or not os.fspath(path):
        raise VizTypeError(f"{name} = {path!r} ({type(path).__name__}): must be a non-empty path "
                           "(str or pathlib.Path)")
    return path


def check_robot(robot):
    """``robot`` if it looks like an ATRIAS Robot (model, geometry, closures), else
    :class:`VizTypeError`."""
    if not all(hasattr(robot, a) for a in ("model", "visual_model", "q_index", "travel_radius")):
        raise VizTypeError(f"robot = {robot!r:.60} ({type(robot).__name__}): must be an ATRIAS Robot "
                           "(atrias_pin.load_robot()) or None")
    return robot
