"""Conversion of run metadata to plain JSON values.

``metadata.json`` must be strict JSON (readable by a browser's ``JSON.parse``), so it holds
only dicts with string keys, lists, strings, finite numbers, booleans and null.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import enum
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import LogTypeError

__all__ = ["to_jsonable"]


def _float(value: float) -> float | str:
    # Strict JSON has no NaN/Infinity: store them as strings float() reads back.
    if math.isfinite(value):
        return value
    return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")


def _key(key: Any, where: str) -> str:
    if isinstance(key, str):
        return key
    if isinstance(key, enum.Enum):
        key = key.value
    if isinstance(key, np.generic):
        key = key.item()
    if isinstance(key, str):
        return key
    if isinstance(key, os.PathLike):
        return os.fspath(key)
    if isinstance(key, (bool, int, float)):
        return str(key)
    raise LogTypeError(
        f"{where}: dict key {key!r} of type {type(key).__name__} cannot be a JSON key; "
        "allowed: str, int, float, bool, enum, path"
    )


def to_jsonable(value: Any, where: str = "metadata") -> Any:
    """Convert ``value`` to plain JSON types, recursively.

    Converted: numpy scalars (to Python numbers) and arrays (to nested lists), dataclass
    instances (to dicts of their fields), mappings (to dicts with string keys), tuples,
    lists, sets (sorted when possible) and frozensets (to lists), ``pathlib.Path`` and other
    path-likes (to strings), enums (to their value), dates/datetimes (ISO 8601 strings),
    complex numbers (to ``[real, imag]``) and bytes (decoded as UTF-8). Non-finite floats
    become the strings "nan", "inf", "-inf" (strict JSON has no NaN).

    ``where`` names the value in error messages (e.g. ``metadata['parameters']``).
    Raises TypeError naming the offending entry for anything else.
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):  # includes IntEnum, handled as an int
        return int(value)
    if isinstance(value, float):
        return _float(float(value))
    if isinstance(value, np.generic):
        if isinstance(value, np.bool_):
            return bool(value)
        if isinstance(value, np.integer):
            return int(value)
        if isinstance(value, np.floating):
            return _float(float(value))
        if isinstance(value, np.complexfloating):
            return [_float(float(value.real)), _float(float(value.imag))]
        if isinstance(value, (np.str_, np.bytes_)):
            return to_jsonable(value.item(), where)
        if isinstance(value, np.datetime64):
            return str(value)
        raise LogTypeError(f"{where}: numpy value {value!r} of type {type(value).__name__} "
                           "is not supported in metadata")
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biufcUSM":
            if value.dtype.kind == "O":
                return [to_jsonable(item, f"{where}[{i}]") for i, item in enumerate(value.tolist())]
            raise LogTypeError(f"{where}: numpy array of dtype {value.dtype} is not supported "
                               "in metadata; allowed: bool, int, float, complex, str arrays")
        return to_jsonable(value.tolist(), where)
    if isinstance(value, enum.Enum):
        return to_jsonable(value.value, where)
    if isinstance(value, complex):
        return [_float(value.real), _float(value.imag)]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            field.name: to_jsonable(getattr(value, field.name), f"{where}.{field.name}")
            for field in dataclasses.fields(value)
        }
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for key, item in value.items():
            skey = _key(key, where)
            if skey in out:
                raise LogTypeError(f"{where}: keys {key!r} and another key both become "
                                   f"the JSON key {skey!r}")
            out[skey] = to_jsonable(item, f"{where}[{skey!r}]")
        return out
    if isinstance(value, (list, tuple)):
        return [to_jsonable(item, f"{where}[{i}]") for i, item in enumerate(value)]
    if isinstance(value, (set, frozenset)):
        items = [to_jsonable(item, f"{where}{{...}}") for item in value]
        try:
            return sorted(items)
        except TypeError:
            return items
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, (_dt.datetime, _dt.date, _dt.time)):
        return value.isoformat()
    if isinstance(value, _dt.timedelta):
        return value.total_seconds()
    if isinstance(value, (bytes, bytearray)):
        try:
            return bytes(value).decode("utf-8")
        except UnicodeDecodeError:
            raise LogTypeError(f"{where}: bytes value is not UTF-8 text; store text or numbers") from None
    raise LogTypeError(
        f"{where}: value {value!r} of type {type(value).__name__} cannot be stored in "
        "metadata.json; allowed: None, bool, int, float, str, numpy scalars and arrays, "
        "dataclasses, dicts, lists, tuples, sets, paths, enums, dates"
    )
