"""Small argument checks for the public entry points, one line per argument.

Each function returns the converted value or raises ``error`` (a class of :mod:`atrias_pin.errors`,
:class:`~atrias_pin.errors.AtriasValueError` by default) with a message that names the parameter,
the value received and what is allowed, e.g.::

    q = as_vector("q", q, robot.model.nq, error=ModelInputError)
    h = finite_number("height_m", height_m, unit="m", error=TerrainError)
    side = one_of("side", side, ("left", "right"), error=ModelInputError)

They are meant for the public boundary only (a few microseconds each); per-step internals take the
already-checked values. ``as_vector`` has a fast path for an exact float64 vector of the right length.
This module imports only the standard library and numpy (the spring-mass layer uses it).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .errors import AtriasTypeError, AtriasValueError

__all__ = ["short_repr", "finite_number", "as_vector", "finite_array", "one_of", "instance_of",
           "integer"]

_REPR_LIMIT = 80
_FLOAT64 = np.dtype(np.float64)


def short_repr(value: Any, limit: int = _REPR_LIMIT) -> str:
    """``repr(value)`` cut to ``limit`` characters (arrays printed compactly with their shape)."""
    if isinstance(value, np.ndarray):
        text = np.array2string(value, threshold=8, edgeitems=3, precision=6, separator=", ")
        text = f"array({text}) (shape {value.shape})" if value.ndim != 1 or value.size > 8 else \
            f"array({text})"
    else:
        try:
            text = repr(value)
        except Exception:  # noqa: BLE001 - a broken __repr__ must not hide the real error
            text = f"<{type(value).__name__}>"
    text = " ".join(text.split())  # one line
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _bounds_text(minimum, maximum, min_inclusive, max_inclusive) -> str:
    parts = []
    if minimum is not None:
        parts.append(f"{'>=' if min_inclusive else '>'} {minimum:g}")
    if maximum is not None:
        parts.append(f"{'<=' if max_inclusive else '<'} {maximum:g}")
    return " and ".join(parts)


def finite_number(name: str, value: Any, *, minimum: float | None = None,
                  maximum: float | None = None, min_inclusive: bool = True,
                  max_inclusive: bool = True, unit: str = "",
                  error: type[Exception] = AtriasValueError) -> float:
    """``value`` as a finite float, optionally inside [minimum, maximum] (bounds exclusive with
    ``min_inclusive=False`` / ``max_inclusive=False``).

    Accepted: Python and numpy real numbers and 0-d numeric arrays. Refused: bool, str (even
    ``"1.5"``), None, NaN, +-inf, anything else.
    """
    if isinstance(value, float) and not isinstance(value, bool):
        x = value  # fast path (float and np.float64)
    elif isinstance(value, (numbers.Real, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        x = float(value)
    elif isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "fiu":
        x = float(value)
    else:
        x = None
    bounds = _bounds_text(minimum, maximum, min_inclusive, max_inclusive)
    allowed = "a finite number" + (f" {bounds}" if bounds else "") + (f" ({unit})" if unit else "")
    if x is None:
        raise error(f"{name} = {short_repr(value)} ({type(value).__name__}): must be {allowed}")
    if not math.isfinite(x):
        raise error(f"{name} = {short_repr(value)}: must be {allowed}")
    if minimum is not None and (x < minimum or (x == minimum and not min_inclusive)):
        raise error(f"{name} = {short_repr(value)}: must be {allowed}")
    if maximum is not None and (x > maximum or (x == maximum and not max_inclusive)):
        raise error(f"{name} = {short_repr(value)}: must be {allowed}")
    return x


def integer(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None,
            error: type[Exception] = AtriasValueError) -> int:
    """``value`` as an int (Python or numpy integer, not bool; a float only if it is whole)."""
    if isinstance(value, (bool, np.bool_)):
        ok = False
    elif isinstance(value, (numbers.Integral, np.integer)):
        ok = True
    elif isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        ok = True
    else:
        ok = False
    bounds = _bounds_text(minimum, maximum, True, True)
    allowed = "a whole number" + (f" {bounds}" if bounds else "")
    if not ok:
        raise error(f"{name} = {short_repr(value)} ({type(value).__name__}): must be {allowed}")
    n = int(value)
    if (minimum is not None and n < minimum) or (maximum is not None and n > maximum):
        raise error(f"{name} = {short_repr(value)}: must be {allowed}")
    return n


def _as_float_array(name: str, value: Any, what: str, error) -> np.ndarray:
    if isinstance(value, (str, bytes)) or value is None or isinstance(value, dict):
        raise error(f"{name} = {short_repr(value)} ({type(value).__name__}): must be {what}")
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "fiuO":  # str, bytes, bool, complex, datetime entries
            raise TypeError
        arr = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError):
        raise error(f"{name} = {short_repr(value)} ({type(value).__name__}): must be {what}") from None
    return arr


def _first_bad(arr: np.ndarray) -> tuple[int, float]:
    flat = arr.reshape(-1)
    i = int(np.flatnonzero(~np.isfinite(flat))[0])
    return i, float(flat[i])


def as_vector(name: str, value: Any, length: int, *, labels: Sequence[str] | None = None,
              hint: str = "", error: type[Exception] = AtriasValueError) -> np.ndarray:
    """``value`` (any array-like: list, tuple, numpy array) as a 1-D float64 array of exactly
    ``length`` finite numbers. ``labels`` (one per entry) name a non-finite entry in the message;
    ``hint`` is appended to the message of a wrong length or type.

    Fast path: a float64 numpy vector of the right length is returned as is (no copy).
    """
    if type(value) is np.ndarray and value.dtype is _FLOAT64 and value.shape == (length,):
        arr = value
    else:
        what = f"{length} finite numbers (a 1-D array-like of length {length}){hint}"
        arr = _as_float_array(name, value, what, error)
        if arr.ndim != 1 or arr.shape[0] != length:
            got = f"shape {arr.shape}" if arr.ndim != 1 else f"length {arr.shape[0]}"
            raise error(f"{name} = {short_repr(value)}: has {got}; must be {what}")
    if not np.isfinite(arr).all():
        i, bad = _first_bad(arr)
        label = f" ({labels[i]})" if labels is not None and i < len(labels) else ""
        raise error(f"{name} = {short_repr(arr)}: entry {i}{label} is {bad}; must be {length} "
                    "finite numbers (no NaN or inf)")
    return arr


def finite_array(name: str, value: Any, *, unit: str = "",
                 error: type[Exception] = AtriasValueError) -> np.ndarray | float:
    """A number or array-like of numbers, all finite: a Python float stays a float (fast path),
    anything else becomes a float64 array of its shape."""
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        arr = np.asarray(value)
    else:
        what = "a finite number or an array of finite numbers" + (f" ({unit})" if unit else "")
        if isinstance(value, (bool, np.bool_)):
            raise error(f"{name} = {value!r} (bool): must be {what}")
        arr = _as_float_array(name, value, what, error)
        if np.isfinite(arr).all():
            return arr
    if arr.ndim == 0:
        raise error(f"{name} = {short_repr(value)}: must be finite (no NaN or inf)"
                    + (f" ({unit})" if unit else ""))
    i, bad = _first_bad(arr)
    raise error(f"{name} = {short_repr(arr)}: entry {i} is {bad}; must be finite (no NaN or inf)"
                + (f" ({unit})" if unit else ""))


def one_of(name: str, value: Any, allowed: Iterable[Any], *,
           error: type[Exception] = AtriasValueError) -> Any:
    """``value`` if it is one of ``allowed`` (compared with ==; unhashable values are refused)."""
    allowed = tuple(allowed)
    try:
        ok = value in allowed
    except TypeError:
        ok = False
    if not ok:
        raise error(f"{name} = {short_repr(value)}: must be one of {', '.join(map(repr, allowed))}")
    return value


def instance_of(name: str, value: Any, types: type | tuple[type, ...], what: str, *,
                error: type[Exception] = AtriasTypeError) -> Any:
    """``value`` if ``isinstance(value, types)``, else ``error`` saying it must be ``what``."""
    if not isinstance(value, types):
        raise error(f"{name} = {short_repr(value)} ({type(value).__name__}): must be {what}")
    return value
