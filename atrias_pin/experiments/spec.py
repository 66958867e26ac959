"""Sweep specifications: a ``[base]`` table of run options and a ``[grid]`` of lists whose Cartesian
product gives the points (see docs/sweeps.md). Everything is checked when the spec is loaded,
before anything runs."""

from __future__ import annotations

import itertools
import json
import math
import os
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import AtriasValueError
from ..resolve import RUN_OPTIONS, normalise_run_options

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["SweepSpec", "SweepSpecError", "load_sweep_spec", "sweep_spec_from_dict", "SPEC_KEYS"]

#: Top-level keys of a spec file.
SPEC_KEYS = ("description", "keep_runs", "base", "grid")
_APPLIES = {"amplitude": "amplitude applies to the tile terrains ('tiles', 'symmetric-tiles') only",
            "gait": "gait applies to controller 'run' only",
            "torque_limit": "torque_limit applies to actuators 'sea' only",
            "policy": "policy applies only to controllers that take a swing-leg policy"}


class SweepSpecError(AtriasValueError):
    """A sweep spec that cannot run: unknown key, empty grid or list, bad value (the message names
    the file, the key, the value and what is allowed)."""


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True, default=str)


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep: ``base`` options, ``grid`` lists, ``keep_runs`` (keep each point's run
    directory under ``DIR/runs/<hash>/``, default True), ``description``. Relative file paths
    (CSV terrain, TOML preset) are taken from ``base_dir`` (the spec file's directory).

    Construction checks everything (:class:`SweepSpecError`) and computes the points;
    :meth:`points` returns them."""

    base: Mapping[str, Any] = field(default_factory=dict)
    grid: Mapping[str, Any] = field(default_factory=dict)
    keep_runs: bool = True
    description: str = ""
    base_dir: str | None = None
    source: str | None = None
    _points: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        where = self.source or "sweep spec"
        if not isinstance(self.keep_runs, bool):
            raise SweepSpecError(f"{where}: keep_runs = {self.keep_runs!r}: must be true or false")
        if not isinstance(self.description, str):
            raise SweepSpecError(f"{where}: description = {self.description!r}: must be a string")
        base = _table(where, "base", self.base, allow_empty=True)
        grid = _table(where, "grid", self.grid, allow_empty=False)
        for key in base:
            if key not in RUN_OPTIONS:
                raise SweepSpecError(f"{where}: base.{key}: unknown key; allowed: {list(RUN_OPTIONS)}")
        for key, values in grid.items():
            if key not in RUN_OPTIONS:
                raise SweepSpecError(f"{where}: grid.{key}: unknown key; allowed: {list(RUN_OPTIONS)}")
            if key in base:
                raise SweepSpecError(f"{where}: grid.{key}: also given in [base]; give it in one place")
            if not isinstance(values, (list, tuple)):
                raise SweepSpecError(f"{where}: grid.{key} = {values!r}: must be a list of values "
                                     f"(e.g. {key} = [{_canonical(values)}])")
            if len(values) == 0:
                raise SweepSpecError(f"{where}: grid.{key} = []: empty list; give at least one value")
            seen: dict[str, int] = {}
            for i, v in enumerate(values):
                c = _canonical(v)
                if c in seen:
                    raise SweepSpecError(f"{where}: grid.{key}[{i}] = {v!r}: repeats grid.{key}[{seen[c]}]")
                seen[c] = i
        object.__setattr__(self, "base", dict(base))
        object.__setattr__(self, "grid", {k: tuple(v) for k, v in grid.items()})
        object.__setattr__(self, "_points", tuple(self._expand(where)))

    def _check(self, where: str, what: str, options: dict) -> tuple[dict, list[str]]:
        try:
            return normalise_run_options(options, base_dir=self.base_dir, inapplicable="drop")
        except (ValueError, TypeError) as exc:
            raise SweepSpecError(f"{where}: {what}: {exc}") from None

    def _expand(self, where: str) -> list[dict]:
        base = dict(self.base)
        keys = list(self.grid)
        points: list[dict] = []
        index: dict[str, int] = {}
        dropped_count: dict[str, int] = {}
        merged = 0
        combos = list(itertools.product(*(self.grid[k] for k in keys)))
        for number, combo in enumerate(combos, 1):
            options = {**base, **dict(zip(keys, combo))}
            what = (f"point {number} of {len(combos)} ("
                    + ", ".join(f"{k}={v!r}" for k, v in zip(keys, combo)) + ")")
            inputs, dropped = self._check(where, what, options)
            for k in dropped:
                dropped_count[k] = dropped_count.get(k, 0) + 1
            c = _canonical(inputs)
            if c in index:
                merged += 1
                continue
            index[c] = len(points)
            points.append(inputs)
        n = len(combos)
        for key, count in dropped_count.items():
            value = base[key] if key in base else list(self.grid[key])
            if count == n:
                raise SweepSpecError(f"{where}: {key} = {value!r} applies to none of the {n} points "
                                     f"({_APPLIES[key]})")
            warnings.warn(f"{where}: {key} = {value!r} does not apply to {count} of the {n} points "
                          f"({_APPLIES[key]}); it is left out (None) for those points", stacklevel=5)
        if merged:
            warnings.warn(f"{where}: {merged} of the {n} grid combinations give the same inputs as "
                          "another one (an option left out where it does not apply); each distinct "
                          "point runs once", stacklevel=5)
        return points

    def points(self) -> list[dict]:
        """The points: one dict per distinct grid combination, with every run option resolved
        (see :func:`atrias_pin.resolve.normalise_run_options`), in grid order."""
        return [json.loads(json.dumps(p)) for p in self._points]

    def __len__(self) -> int:
        return len(self._points)

    def to_dict(self) -> dict:
        """The spec as plain data (TOML tables as dicts)."""
        return {"description": self.description, "keep_runs": self.keep_runs, "base": dict(self.base),
                "grid": {k: list(v) for k, v in self.grid.items()}}


def _table(where: str, name: str, value: Any, allow_empty: bool) -> dict:
    if not isinstance(value, Mapping):
        raise SweepSpecError(f"{where}: [{name}] = {value!r}: must be a table")
    if not value and not allow_empty:
        raise SweepSpecError(f"{where}: [{name}] is empty; give at least one key with a list of "
                             "values (a single point: seed = [0])")
    bad = [k for k in value if not isinstance(k, str)]
    if bad:
        raise SweepSpecError(f"{where}: [{name}]: keys must be strings, got {bad!r}")
    for k, v in value.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise SweepSpecError(f"{where}: {name}.{k} = {v!r}: must be finite")
    return dict(value)


def sweep_spec_from_dict(data: Mapping[str, Any], *, base_dir: str | os.PathLike | None = None,
                         source: str | None = None) -> SweepSpec:
    """A :class:`SweepSpec` from parsed TOML (top-level keys :data:`SPEC_KEYS`; ``[grid]``
    required)."""
    where = source or "sweep spec"
    if not isinstance(data, Mapping):
        raise SweepSpecError(f"{where}: must be a table with [base] and [grid], got {data!r}")
    unknown = [k for k in data if k not in SPEC_KEYS]
    if unknown:
        raise SweepSpecError(f"{where}: unknown key(s) {unknown}; allowed top-level keys: "
                             f"{list(SPEC_KEYS)} (run options go in [base] or [grid])")
    if "grid" not in data:
        raise SweepSpecError(f"{where}: no [grid] table; give at least one key with a list of values "
                             "(a single point: seed = [0])")
    return SweepSpec(base=data.get("base", {}), grid=data["grid"], keep_runs=data.get("keep_runs", True),
                     description=data.get("description", ""),
                     base_dir=None if base_dir is None else str(Path(base_dir).resolve()), source=source)


def load_sweep_spec(path: str | os.PathLike) -> SweepSpec:
    """Load and check a sweep spec TOML file (relative paths inside it are relative to its
    directory). Raises :class:`SweepSpecError` naming the file, the key and the value."""
    p = Path(path)
    if p.is_dir():
        raise SweepSpecError(f"sweep spec {str(p)!r}: is a directory; give a TOML file ([base], [grid])")
    if not p.is_file():
        raise SweepSpecError(f"sweep spec {str(p)!r}: no such file")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SweepSpecError(f"sweep spec {str(p)!r}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepSpecError(f"sweep spec {str(p)!r}: cannot be read: {exc}") from None
    return sweep_spec_from_dict(data, base_dir=p.parent, source=str(p))
