"""The controller's compiled kernels: which backend a block runs on.

Each block with a compiled kernel (the stance terms, the estimator, the SEA loop, the swing PD)
keeps its Python implementation as the executable reference and asks here for the core's class:
``$ATRIAS_CONTROL_BACKEND`` = ``auto`` (default: the compiled kernel when the core is built and has
it, else Python), ``compiled`` (raise :class:`~atrias_pin.compiled_core.CompiledCoreUnavailable`
without it) or ``python`` (the reference).
"""

from __future__ import annotations

import numpy as np

from ..errors import AtriasValueError


class ControlInputError(AtriasValueError):
    """An input of a controller block of the wrong shape (e.g. not four SEAs)."""


def compiled_control_class(name: str):
    """The compiled core's class ``name`` (e.g. ``"SeaLoopCore"``), or None: no core, a core built
    before it had that class, or ``$ATRIAS_CONTROL_BACKEND = python``."""
    from ..model.stance import control_backend

    requested = control_backend(None)
    if requested == "python":
        return None
    from .. import compiled_core

    module = compiled_core.load()
    if module is None or not hasattr(module, name):
        if requested == "compiled":
            raise compiled_core.CompiledCoreUnavailable(
                f"$ATRIAS_CONTROL_BACKEND = 'compiled': the compiled core has no {name} "
                f"({compiled_core.unavailable_reason() or 'built before it had one: reinstall atrias-pin'})")
        return None
    return getattr(module, name)


def four(x, name: str) -> np.ndarray:
    """``x`` as a contiguous float64 array of 4 (one per SEA), or :class:`ControlInputError`."""
    a = np.ascontiguousarray(x, dtype=float)
    if a.shape != (4,):
        raise ControlInputError(f"{name}: {a.shape} numbers; expected 4 (one per SEA, SEA order)")
    return a


__all__ = ["ControlInputError", "compiled_control_class", "four"]
