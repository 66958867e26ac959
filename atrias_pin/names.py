"""The hook through which the simulator turns the command line's names (``"run"``, ``"tiles"``,
``"sea"``, ``"running"``, ...) into objects without importing the layers above it.

:mod:`atrias_pin.sim` (``simulate``, ``Simulator``) asks :func:`resolver` for the resolver and
calls its ``resolve_controller``, ``resolve_terrain``, ``resolve_actuators``, ``start_state``,
``default_start``, ``start_options``, ``STARTS`` and ``UnknownNameError``. The resolver is
:mod:`atrias_pin.resolve`, which sits above the simulator and the controllers (it builds them) and
installs itself here when it is imported; the package imports it (``atrias_pin/__init__.py``), so
it is in place before any of the simulator's code runs. This module imports nothing of the package.
"""

from __future__ import annotations

_resolver = None


def install(resolver) -> None:
    """Make ``resolver`` (a module or object with the names above) the one the simulator uses."""
    global _resolver
    _resolver = resolver


def resolver():
    """The installed resolver (:mod:`atrias_pin.resolve` unless replaced)."""
    if _resolver is None:
        from .errors import AtriasRuntimeError

        raise AtriasRuntimeError("no name resolver is installed: import atrias_pin.resolve (atrias_pin's "
                                 "__init__ does) before the simulator resolves names")
    return _resolver


__all__ = ["install", "resolver"]
