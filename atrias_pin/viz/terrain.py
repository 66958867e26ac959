"""Terrain descriptions of a run (``metadata["terrain"]``) as height segments along the travel x.

Travel x is arc length (m) at the boom's travel radius (see :mod:`atrias_pin.model.wholebody`).
A description is a dict; these forms are read:

* ``{"kind": "flat", "height": h}``: level ground at h (m, default 0);
* piecewise (what :mod:`atrias_pin.sim.terrain` records, any ``kind`` such as "tiles",
  "piecewise", "csv"): ``x_starts`` (m, increasing) and ``heights`` (m): ``heights[i]`` on
  ``[x_starts[i], x_starts[i+1])``, ``heights[0]`` before the first start and ``heights[-1]`` after
  the last; with ``period`` (m) the profile instead repeats every ``period`` from ``x_starts[0]``;
* ``{"kind": "tiles", "tile_length": L, "heights": [...], "x0": x0}``: tile ``i`` covers
  ``[x0 + i L, x0 + (i + 1) L)`` (m); level ground at 0 elsewhere;
* ``{"kind": "csv", "path": file}`` without ``x_starts``: the CSV file (absolute, or relative to the
  run directory) with columns ``x_start`` (or ``x``) and ``height``, read as a piecewise profile.

Profiles that extend without end (first and last piece) or repeat are cut to a travel window with
:meth:`TerrainSegments.within` before drawing.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import VizError

__all__ = ["TerrainSegments", "terrain_segments"]


@dataclass(frozen=True)
class TerrainSegments:
    """Piecewise-constant terrain: segment ``i`` spans travel x in ``[starts[i], ends[i])`` (m,
    possibly infinite at the ends) at height ``heights[i]`` (m, world z of the surface);
    ``base_height`` (m) is the level outside the segments; with ``period`` (m) the segments repeat
    every period; ``kind`` is the description's kind."""

    kind: str
    starts: np.ndarray
    ends: np.ndarray
    heights: np.ndarray
    base_height: float = 0.0
    period: float | None = None

    @property
    def is_flat(self) -> bool:
        """True when there is no segment (level ground at ``base_height``)."""
        return len(self.heights) == 0

    @property
    def is_finite(self) -> bool:
        """True when every segment is bounded and the profile does not repeat."""
        return self.period is None and bool(np.all(np.isfinite(self.starts))
                                            and np.all(np.isfinite(self.ends)))

    def height_at(self, x: np.ndarray | float) -> np.ndarray:
        """Terrain height (m) at travel x (m)."""
        x = np.asarray(x, dtype=float)
        if self.period is not None and len(self.starts):
            x = self.starts[0] + np.mod(x - self.starts[0], self.period)
        out = np.full(x.shape, self.base_height)
        if len(self.starts):
            i = np.searchsorted(self.starts, x, side="right") - 1
            inside = (i >= 0) & (x < self.ends[np.clip(i, 0, None)])
            out[inside] = self.heights[i[inside]]
        return out

    def within(self, x_min: float, x_max: float) -> "TerrainSegments":
        """The segments overlapping ``[x_min, x_max]`` (m), repeated over it if periodic and cut
        to it: a finite, non-periodic profile."""
        starts, ends, heights = self.starts, self.ends, self.heights
        if self.period is not None and len(starts):
            k0 = math.floor((x_min - starts[0]) / self.period) - 1
            k1 = math.ceil((x_max - starts[0]) / self.period) + 1
            shifts = self.period * np.arange(k0, k1 + 1)
            starts = (starts[None, :] + shifts[:, None]).ravel()
            ends = (ends[None, :] + shifts[:, None]).ravel()
            heights = np.tile(heights, len(shifts))
        keep = (ends > x_min) & (starts < x_max)
        return TerrainSegments(self.kind, np.maximum(starts[keep], x_min),
                               np.minimum(ends[keep], x_max), heights[keep], self.base_height, None)


def _number(terrain: Mapping, key: str, default: float | None = None) -> float:
    value = terrain.get(key, default)
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number):
        raise VizError(f"terrain[{key!r}] = {value!r}: must be a finite number (m)")
    return number


def _values(values: Any, key: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise VizError(f"terrain[{key!r}] must be a list of numbers (m), got {values!r:.80}") from None
    if not np.all(np.isfinite(arr)):
        raise VizError(f"terrain[{key!r}] holds non-finite values; they must be finite (m)")
    return arr


def _piecewise(kind: str, x_starts: np.ndarray, heights: np.ndarray, period) -> TerrainSegments:
    if len(x_starts) != len(heights) or len(x_starts) == 0:
        raise VizError(f"terrain {kind!r}: {len(x_starts)} x_starts but {len(heights)} heights; "
                       "they must be non-empty and of the same length")
    if np.any(np.diff(x_starts) <= 0):
        raise VizError(f"terrain {kind!r}: x_starts must increase strictly (m)")
    if period is not None:
        period = float(period)
        if not (math.isfinite(period) and period > x_starts[-1] - x_starts[0]):
            raise VizError(f"terrain['period'] = {period!r}: must exceed the profile length "
                           f"{x_starts[-1] - x_starts[0]:g} m")
        ends = np.append(x_starts[1:], x_starts[0] + period)
        return TerrainSegments(kind, x_starts, ends, heights, 0.0, period)
    starts = np.concatenate([[-math.inf], x_starts])
    ends = np.concatenate([x_starts, [math.inf]])
    return TerrainSegments(kind, starts, ends, np.concatenate([heights[:1], heights]), 0.0, None)


def terrain_segments(terrain: Mapping | None, run_dir: str | os.PathLike | None = None) -> TerrainSegments:
    """Segments of a run's terrain description (see the module docstring for the forms).

    ``None`` or an empty dict is flat ground at 0. Raises :class:`VizError` naming the key and the
    value for a description it cannot use.
    """
    if not terrain:
        return TerrainSegments("flat", np.zeros(0), np.zeros(0), np.zeros(0), 0.0)
    if not isinstance(terrain, Mapping):
        raise VizError(f"terrain must be a dict (kind 'flat', 'tiles', 'csv', or x_starts and "
                       f"heights), got {terrain!r:.80}")
    kind = str(terrain.get("kind", "piecewise" if "x_starts" in terrain else "flat"))
    if kind == "flat":
        return TerrainSegments("flat", np.zeros(0), np.zeros(0), np.zeros(0),
                               _number(terrain, "height", 0.0))
    if "x_starts" in terrain:
        return _piecewise(kind, _values(terrain["x_starts"], "x_starts"),
                          _values(terrain.get("heights", []), "heights"), terrain.get("period"))
    if kind == "tiles":
        length = _number(terrain, "tile_length")
        if length <= 0:
            raise VizError(f"terrain['tile_length'] = {length!r}: must be > 0 (m)")
        heights = _values(terrain.get("heights", []), "heights")
        x0 = _number(terrain, "x0", 0.0)
        starts = x0 + length * np.arange(len(heights))
        return TerrainSegments("tiles", starts, starts + length, heights, 0.0)
    if kind == "csv":
        x_starts, heights = _read_csv(terrain, run_dir)
        return _piecewise("csv", x_starts, heights, terrain.get("period"))
    raise VizError(f"terrain['kind'] = {kind!r} without x_starts: must be 'flat', 'tiles' (with "
                   "tile_length and heights) or 'csv' (with path)")


def _read_csv(terrain: Mapping, run_dir) -> tuple[np.ndarray, np.ndarray]:
    import pandas as pd

    raw = terrain.get("path") or terrain.get("source")
    if not raw:
        raise VizError("terrain 'csv' needs 'path' (a CSV file with columns x_start, height) or "
                       "the lists 'x_starts' and 'heights'")
    path = Path(str(raw)).expanduser()
    if not path.is_absolute() and run_dir is not None:
        path = Path(run_dir) / path
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise VizError(f"terrain['path'] = {str(raw)!r}: cannot read {str(path)!r}: {exc}") from None
    table.columns = [str(c).strip() for c in table.columns]
    x_col = next((c for c in ("x_start", "x") if c in table.columns), None)
    if x_col is None or "height" not in table.columns:
        raise VizError(f"terrain CSV {str(path)!r} has columns {list(table.columns)}; "
                       "expected 'x_start' and 'height'")
    return _values(table[x_col], x_col), _values(table["height"], "height")
