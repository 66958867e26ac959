"""The compiled core's loader: the C++ extension ``atrias_pin._plant_core`` (sources:
src/plant_core/, built by scikit-build-core at ``pip install``), below the model, the simulator and
the controllers, which all use it (the plant core, the stance terms of eq. (4), the controller's
kernels and its whole tick).

:func:`load` imports it once (Pinocchio's Python package first, which loads the shared
libraries of the wheels it was built against) and checks that it was built against the installed
Pinocchio; :func:`available` and :func:`unavailable_reason` say whether and why not. Without the
core (no C++ compiler at install time, see CMakeLists.txt) everything runs its Python reference.
"""

from __future__ import annotations

from .errors import AtriasRuntimeError

INSTALL_HINT = ("install a C++17 compiler (Debian/Ubuntu: apt-get install g++) and reinstall "
                "atrias-pin (pip install -e .), which builds the core")

_module = None
_import_error: str | None = None


class CompiledCoreUnavailable(AtriasRuntimeError):
    """The compiled core was asked for (``backend="compiled"``, ``$ATRIAS_CONTROL_BACKEND =
    compiled``) but is not built, or cannot run what was asked."""


def load():
    """The compiled core's module, or None (see :func:`unavailable_reason`)."""
    global _module, _import_error
    if _module is None and _import_error is None:
        try:
            import pinocchio  # loads libpinocchio_default.so and Boost from the pin wheels first

            from . import _plant_core
        except ImportError as exc:
            _import_error = f"{type(exc).__name__}: {exc}"
        else:
            built = getattr(_plant_core, "PINOCCHIO_BUILT_AGAINST", "?")
            if built != pinocchio.__version__:
                _import_error = (f"the core was built against Pinocchio {built} but Pinocchio "
                                 f"{pinocchio.__version__} is installed; reinstall atrias-pin")
            else:
                _module = _plant_core
    return _module


def available() -> bool:
    """True when the compiled core is built and importable."""
    return load() is not None


def unavailable_reason() -> str | None:
    """Why the compiled core cannot be imported (None when it can)."""
    load()
    return _import_error


__all__ = ["CompiledCoreUnavailable", "INSTALL_HINT", "load", "available", "unavailable_reason"]
