"""Terrain: ground height (m) versus travel x along the boom circle (arc length at the travel radius).

A foot touches the top surface of the tile under it (the tiles' side faces are not modelled).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import finite_number, integer, short_repr
from ..errors import AtriasValueError


#: The paper's spring-mass rest length l0 (m): terrain amplitudes are fractions of it (+-20 % of l0).
PAPER_REST_LENGTH = 1.037112


class TerrainError(AtriasValueError):
    """Bad terrain parameters or a malformed terrain CSV (the message names the line)."""


class Terrain:
    """Base class: ``height(x)`` (m) for travel ``x`` (m, scalar or array) and a JSON description."""

    def height(self, x):
        raise NotImplementedError

    def describe(self) -> dict:
        raise NotImplementedError


@dataclass(frozen=True)
class FlatTerrain(Terrain):
    """Level ground at ``height_m`` (m, a finite number; :class:`TerrainError` otherwise)."""

    height_m: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "height_m", finite_number("height_m", self.height_m, unit="m",
                                                           error=TerrainError))

    def height(self, x):
        return np.zeros_like(np.asarray(x, dtype=float)) + self.height_m if np.ndim(x) else self.height_m

    def describe(self) -> dict:
        return {"kind": "flat", "height": self.height_m}


@dataclass(frozen=True)
class PiecewiseTerrain(Terrain):
    """Piecewise-constant ground: ``heights[i]`` on ``[x_starts[i], x_starts[i+1])`` (m).

    Before the first start the height is ``heights[0]``; after the last start it stays at
    ``heights[-1]``, unless ``period`` is given, in which case the profile repeats every ``period``
    metres of travel (the boom circle closes on itself).
    """

    x_starts: tuple[float, ...]
    heights: tuple[float, ...]
    period: float | None = None
    kind: str = "piecewise"
    source: str = ""

    def __post_init__(self) -> None:
        arrays = []
        for name in ("x_starts", "heights"):
            value = getattr(self, name)
            try:
                if isinstance(value, (str, bytes)):
                    raise TypeError
                arrays.append(np.asarray(value, dtype=float))
            except (TypeError, ValueError):
                raise TerrainError(f"{name} = {short_repr(value)}: must be a list of finite numbers "
                                   "(m)") from None
        xs, hs = arrays
        if xs.ndim != 1 or xs.size == 0 or xs.shape != hs.shape:
            raise TerrainError(f"x_starts (shape {xs.shape}) and heights (shape {hs.shape}) must be "
                               "non-empty lists of equal length")
        for name, arr in (("x_starts", xs), ("heights", hs)):
            if not np.all(np.isfinite(arr)):
                i = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise TerrainError(f"{name}[{i}] = {arr[i]}: x_starts and heights must be finite (m)")
        if np.any(np.diff(xs) <= 0):
            i = int(np.argmax(np.diff(xs) <= 0))
            raise TerrainError(f"x_starts must increase strictly: x_starts[{i + 1}] = {xs[i + 1]} "
                               f"after {xs[i]}")
        if self.period is not None:
            period = finite_number("period", self.period, minimum=xs[-1] - xs[0], min_inclusive=False,
                                   unit="m", error=TerrainError)
            object.__setattr__(self, "period", period)
        object.__setattr__(self, "_xs", xs)
        object.__setattr__(self, "_hs", hs)

    def height(self, x):
        xa = np.asarray(x, dtype=float)
        if self.period is not None:
            xa = self._xs[0] + np.mod(xa - self._xs[0], self.period)
        idx = np.clip(np.searchsorted(self._xs, xa, side="right") - 1, 0, len(self._hs) - 1)
        out = self._hs[idx]
        return out if np.ndim(x) else float(out)

    def describe(self) -> dict:
        return {"kind": self.kind, "x_starts": list(map(float, self.x_starts)),
                "heights": list(map(float, self.heights)), "period": self.period,
                "source": self.source}


def _check_tiles(travel_radius, leg_length, amplitude, seed, tile_angle_deg, flat_start, laps):
    """The tile functions' inputs, validated (a :class:`TerrainError` names the bad one)."""
    return (finite_number("travel_radius", travel_radius, minimum=0.0, min_inclusive=False, unit="m",
                          error=TerrainError),
            finite_number("leg_length", leg_length, minimum=0.0, min_inclusive=False, unit="m",
                          error=TerrainError),
            finite_number("amplitude", amplitude, minimum=0.0, maximum=1.0, max_inclusive=False,
                          unit="fraction of the leg length", error=TerrainError),
            integer("seed", seed, minimum=0, error=TerrainError),
            finite_number("tile_angle_deg", tile_angle_deg, minimum=0.0, min_inclusive=False, maximum=360.0,
                          unit="deg", error=TerrainError),
            finite_number("flat_start", flat_start, minimum=0.0, unit="m", error=TerrainError),
            integer("laps", laps, minimum=1, error=TerrainError))


#: The second entropy word of the paper's tiles' random stream, ``default_rng((seed, TERRAIN_STREAM))``:
#: the tiles of a seed are independent of the sensor noise of the same seed (``default_rng(seed)``).
TERRAIN_STREAM = 1


#: The robot's maximum leg length (m) the authors' tile heights are a fraction of (SIM-2015,
#: ``max_floor_tile_height = 0.96 * 0.20``).
PAPER_TILE_LEG_LENGTH = 0.96


def random_tiles(travel_radius: float, leg_length: float = PAPER_TILE_LEG_LENGTH, amplitude: float = 0.2,
                 seed: int = 0, tile_angle_deg: float = 30.0, flat_start: float = 2.0,
                 laps: int = 24) -> PiecewiseTerrain:
    """The paper's rough terrain: the authors' random floor tiles (SimMechanics file SIM-2015).

    The authors draw 12 tile scales uniform in [0, 1] and rescale them so that the highest is exactly
    ``amplitude * leg_length``: heights in [0, A * 0.96 m], every tile at or above the floor, so the
    step between neighbouring tiles lies within +-A * 0.96 m; that is the paper's "ground changes
    +-20 % of leg length" at A = 0.2, the *leg length* being the robot's maximum leg length 0.96 m
    (``leg_length``, default :data:`PAPER_TILE_LEG_LENGTH`). One tile spans ``tile_angle_deg`` of boom
    yaw (30 deg: 12 tiles a lap) at ``travel_radius`` (m), and the same tiles come back every lap.
    The draw uses ``numpy.random.default_rng((seed, TERRAIN_STREAM))``, a stream of its own, so that
    a run's ``seed`` draws its tiles and its sensor noise (``default_rng(seed)``) independently (the
    authors' MATLAB ``rng(156)`` stream is not reproducible in numpy, so the tiles are ours, with
    their definition).

    Ours: the floor is level (height 0) from 1 m behind x = 0 to ``flat_start`` metres ahead, so a
    run starts on the floor with its feet on either side of x = 0; then the 12 tiles repeat for
    ``laps`` laps, after which the whole profile (level start included) repeats. The heights are
    non-negative, so the tiles are never below the level start.
    """
    travel_radius, leg_length, amplitude, seed, tile_angle_deg, flat_start, laps = _check_tiles(
        travel_radius, leg_length, amplitude, seed, tile_angle_deg, flat_start, laps)
    n_tiles = int(round(360.0 / tile_angle_deg))
    if not math.isclose(n_tiles * tile_angle_deg, 360.0, rel_tol=1e-9):
        raise TerrainError(f"tile_angle_deg = {tile_angle_deg}: the paper's tiles must divide the lap "
                           "(360 deg) into whole tiles, e.g. 30 (12 tiles)")
    scale = np.random.default_rng((seed, TERRAIN_STREAM)).uniform(0.0, 1.0, size=n_tiles)
    tiles = amplitude * leg_length * (scale / np.max(scale))  # the highest exactly A * leg_length
    tile = travel_radius * math.radians(tile_angle_deg)
    behind = 1.0  # level floor behind x = 0 (m), where a standing or starting robot's rear foot is
    starts = np.concatenate([[-behind], flat_start + tile * np.arange(laps * n_tiles)])
    heights = np.concatenate([[0.0], np.tile(tiles, laps)])
    lap = 2 * math.pi * travel_radius
    return PiecewiseTerrain(tuple(map(float, starts)), tuple(map(float, heights)),
                            period=behind + flat_start + laps * lap, kind="tiles",
                            source=f"random_tiles(amplitude={amplitude}, seed={seed}, leg_length={leg_length}, "
                                   f"tile_angle_deg={tile_angle_deg}; SIM-2015 definition)")


def symmetric_tiles(travel_radius: float, leg_length: float, amplitude: float = 0.2, seed: int = 0,
                 tile_angle_deg: float = 30.0, flat_start: float = 2.0, laps: int = 1) -> PiecewiseTerrain:
    """Symmetric random tiles along the boom circle (this project's tiles before the paper's).

    Not the authors' definition (:func:`random_tiles` is): heights uniform in [-amplitude,
    +amplitude] * ``leg_length``, so the range is 2 A l0 and neighbouring tiles differ by up to
    2 A l0, about twice the paper's "ground changes +-A". Kept so that results on these tiles stay
    reproducible (``--terrain symmetric-tiles``).

    ``tile_angle_deg`` of boom yaw per tile (30 deg: 12 tiles a lap) at ``travel_radius`` (m);
    the first ``flat_start`` metres and the last metre before the lap closes are level (height 0),
    so a run can start on flat ground with its feet on either side of x = 0. The profile repeats
    every lap (``laps`` laps of independent tiles). The heights are drawn from
    ``numpy.random.default_rng((seed, TERRAIN_STREAM))``, the terrain's own stream, as the paper's
    tiles are (before 2026-12-21 they shared ``default_rng(seed)`` with the sensor noise).
    """
    travel_radius, leg_length, amplitude, seed, tile_angle_deg, flat_start, laps = _check_tiles(
        travel_radius, leg_length, amplitude, seed, tile_angle_deg, flat_start, laps)
    rng = np.random.default_rng((seed, TERRAIN_STREAM))
    tile = travel_radius * math.radians(tile_angle_deg)
    lap = 2 * math.pi * travel_radius
    end = laps * lap - 1.0  # level run-out before the profile wraps to x = 0
    n = int(math.ceil((end - flat_start) / tile))
    starts = [0.0] + [flat_start + i * tile for i in range(n) if flat_start + i * tile < end]
    heights = [0.0] + list(rng.uniform(-amplitude, amplitude, size=len(starts) - 1) * leg_length)
    if flat_start == 0.0:
        starts, heights = starts[1:], heights[1:]
    starts.append(end)
    heights.append(0.0)
    terr = PiecewiseTerrain(tuple(starts), tuple(heights), period=laps * lap, kind="symmetric-tiles",
                            source=f"symmetric_tiles(amplitude={amplitude}, seed={seed}, "
                                   f"tile_angle_deg={tile_angle_deg})")
    return terr


def terrain_from_csv(path: str | Path) -> PiecewiseTerrain:
    """Piecewise-constant terrain from a CSV with header ``x_start,height`` (metres).

    Raises :class:`TerrainError` naming the file and line for a bad header, a non-numeric or
    non-finite cell, or an unsorted / duplicate ``x_start``.
    """
    if not isinstance(path, (str, Path)) and not hasattr(path, "__fspath__"):
        raise TerrainError(f"path = {short_repr(path)} ({type(path).__name__}): must be a path to a "
                           "CSV file (str or pathlib.Path)")
    p = Path(path)
    if not p.is_file():
        raise TerrainError(f"terrain file {str(p)!r}: no such file")
    xs: list[float] = []
    hs: list[float] = []
    with p.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None or [h.strip() for h in header] != ["x_start", "height"]:
            raise TerrainError(f"{p}: line 1: header must be 'x_start,height', got "
                               f"{','.join(header) if header else '(empty file)'!r}")
        for row in reader:
            line = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != 2:
                raise TerrainError(f"{p}: line {line}: expected 2 cells (x_start,height), got {len(row)}")
            vals = []
            for name, cell in zip(("x_start", "height"), row):
                try:
                    v = float(cell)
                except ValueError:
                    raise TerrainError(f"{p}: line {line}: {name} = {cell.strip()!r} is not a number") from None
                if not math.isfinite(v):
                    raise TerrainError(f"{p}: line {line}: {name} = {cell.strip()!r} must be finite")
                vals.append(v)
            if xs and vals[0] <= xs[-1]:
                what = "duplicate" if vals[0] == xs[-1] else "unsorted"
                raise TerrainError(f"{p}: line {line}: {what} x_start = {vals[0]} (previous {xs[-1]}); "
                                   "x_start must increase strictly")
            xs.append(vals[0])
            hs.append(vals[1])
    if not xs:
        raise TerrainError(f"{p}: no data rows after the header")
    return PiecewiseTerrain(tuple(xs), tuple(hs), kind="csv", source=str(p))
