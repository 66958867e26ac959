"""Terrain descriptions of a run (``metadata["terrain"]``) as height segments along the travel x.

Travel x is arc length (m) at the boom's travel radius (see :mod:`atrias_pin.model.wholebody`).
A description is a dict with ``kind``:

* ``"flat"``: level ground at ``height`` (m, default 0);
* ``"tiles"``: tile ``i`` covers ``[x0 + i L, x0 + (i + 1) L)`` with height ``heights[i]``
  (``tile_length`` L in m, ``heights`` in m, ``x0`` in m, default 0); level ground at 0 elsewhere;
* ``"csv"``: piecewise-constant heights read from a CSV file (``path``, absolute or relative to the
  run directory) with columns ``x`` (start of each segment, m) and ``height`` (m); the last segment
  ends at ``x_end`` if given, else one median segment length after its start. Embedded lists ``x``
  and ``heights`` are used instead of the file when present.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import VizError

__all__ = ["TerrainSegments", "terrain_segments", "TERRAIN_KINDS"]

TERRAIN_KINDS = ("flat", "tiles", "csv")


@dataclass(frozen=True)
class TerrainSegments:
    """Piecewise-constant terrain: segment ``i`` spans travel x in ``[starts[i], ends[i])`` (m) at
    height ``heights[i]`` (m, world z of the surface). ``base_height`` (m) is the level outside the
    segments; ``kind`` the description's kind."""

    kind: str
    starts: np.ndarray
    ends: np.ndarray
    heights: np.ndarray
    base_height: float = 0.0

    @property
    def is_flat(self) -> bool:
        """True when there is no segment (level ground at ``base_height``)."""
        return len(self.heights) == 0

    def height_at(self, x: np.ndarray | float) -> np.ndarray:
        """Terrain height (m) at travel x (m)."""
        x = np.asarray(x, dtype=float)
        out = np.full(x.shape, self.base_height)
        if len(self.starts):
            i = np.searchsorted(self.starts, x, side="right") - 1
            inside = (i >= 0) & (x < self.ends[np.clip(i, 0, None)])
            out[inside] = self.heights[i[inside]]
        return out

    def within(self, x_min: float, x_max: float) -> "TerrainSegments":
        """Only the segments that overlap ``[x_min, x_max]`` (m)."""
        keep = (self.ends > x_min) & (self.starts < x_max)
        return TerrainSegments(self.kind, self.starts[keep], self.ends[keep], self.heights[keep],
                               self.base_height)


def _number(terrain: Mapping, key: str, default: float | None = None) -> float:
    value = terrain.get(key, default)
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number):
        raise VizError(f"terrain[{key!r}] = {value!r}: must be a finite number (m)")
    return number


def _heights(values: Any, key: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise VizError(f"terrain[{key!r}] must be a list of numbers (m), got {values!r:.80}") from None
    if not np.all(np.isfinite(arr)):
        raise VizError(f"terrain[{key!r}] holds non-finite values; heights must be finite (m)")
    return arr


def terrain_segments(terrain: Mapping | None, run_dir: str | os.PathLike | None = None) -> TerrainSegments:
    """Segments of a run's terrain description (see the module docstring for the kinds).

    ``None`` or an empty dict is flat ground at 0. Raises :class:`VizError` naming the key and the
    value for a description it cannot use.
    """
    if not terrain:
        return TerrainSegments("flat", np.zeros(0), np.zeros(0), np.zeros(0), 0.0)
    if not isinstance(terrain, Mapping):
        raise VizError(f"terrain must be a dict with 'kind' in {TERRAIN_KINDS}, got {terrain!r:.80}")
    kind = terrain.get("kind", "flat")
    if kind == "flat":
        return TerrainSegments("flat", np.zeros(0), np.zeros(0), np.zeros(0),
                               _number(terrain, "height", 0.0))
    if kind == "tiles":
        length = _number(terrain, "tile_length")
        if length <= 0:
            raise VizError(f"terrain['tile_length'] = {length!r}: must be > 0 (m)")
        heights = _heights(terrain.get("heights", []), "heights")
        x0 = _number(terrain, "x0", 0.0)
        starts = x0 + length * np.arange(len(heights))
        return TerrainSegments("tiles", starts, starts + length, heights, 0.0)
    if kind == "csv":
        if "x" in terrain and "heights" in terrain:
            starts = _heights(terrain["x"], "x")
            heights = _heights(terrain["heights"], "heights")
        else:
            starts, heights = _read_csv(terrain, run_dir)
        if len(starts) != len(heights):
            raise VizError(f"terrain 'csv': {len(starts)} x values but {len(heights)} heights; "
                           "they must have the same length")
        if len(starts) > 1 and not np.all(np.diff(starts) > 0):
            raise VizError("terrain 'csv': x must be strictly increasing (m)")
        if len(starts) == 0:
            return TerrainSegments("csv", starts, starts, heights, 0.0)
        step = float(np.median(np.diff(starts))) if len(starts) > 1 else 1.0
        last = _number(terrain, "x_end", float(starts[-1] + step))
        ends = np.append(starts[1:], last)
        return TerrainSegments("csv", starts, ends, heights, 0.0)
    raise VizError(f"terrain['kind'] = {kind!r}: must be one of {TERRAIN_KINDS}")


def _read_csv(terrain: Mapping, run_dir) -> tuple[np.ndarray, np.ndarray]:
    import pandas as pd

    raw = terrain.get("path") or terrain.get("file")
    if not raw:
        raise VizError("terrain 'csv' needs 'path' (a CSV file with columns x, height) "
                       "or embedded lists 'x' and 'heights'")
    path = Path(str(raw)).expanduser()
    if not path.is_absolute() and run_dir is not None:
        path = Path(run_dir) / path
    try:
        table = pd.read_csv(path)
    except (OSError, ValueError) as exc:
        raise VizError(f"terrain['path'] = {str(raw)!r}: cannot read {str(path)!r}: {exc}") from None
    height_col = next((c for c in ("height", "heights", "z") if c in table.columns), None)
    if "x" not in table.columns or height_col is None:
        raise VizError(f"terrain CSV {str(path)!r} has columns {list(table.columns)}; "
                       "expected 'x' and 'height'")
    return _heights(table["x"], "x"), _heights(table[height_col], height_col)
