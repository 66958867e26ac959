"""Gait metrics computed from a run's DataFrames (no simulator, no files).

Inputs are the per-tick log (columns ``time`` [s], ``com_z`` [m], ``com_vx`` [m/s], and
optionally ``com_x`` [m], ``com_vz`` [m/s], ``contact.<side>``, ``terrain_height.<side>`` [m])
and, optionally, the events table (``time``, ``event``, ``side``).

A *step* here is one flight phase, and its *apex* is the highest centre of mass in that
flight. The sampled maximum is refined by fitting a parabola through it and its two
neighbours: in flight the centre of mass is ballistic, so the fit is exact up to rounding,
whereas the raw sample can miss the apex by up to g/8 * dt**2 (1.2e-6 m at dt = 1 ms).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from . import schema
from .errors import LogArgumentError, LogTypeError

__all__ = ["flight_phases", "apex_table", "summary_stats", "APEX_COLUMNS"]

#: Columns of :func:`apex_table`'s result.
APEX_COLUMNS = (
    "step", "time", "com_x", "com_z", "com_vx", "com_vz", "takeoff_time", "touchdown_time",
    "landing_side", "ground_z", "apex_height_above_ground",
)
_METHODS = ("auto", "events", "contact", "maxima")


def _require(frame: pd.DataFrame, columns: tuple[str, ...], what: str) -> None:
    if not isinstance(frame, pd.DataFrame):
        raise LogTypeError(f"{what} must be a pandas DataFrame, got {type(frame).__name__}")
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        shown = list(frame.columns[:12]) + (["..."] if len(frame.columns) > 12 else [])
        raise LogArgumentError(f"{what} is missing columns {missing} (needed for gait metrics); "
                               f"it has {shown}")


def flight_phases(events: pd.DataFrame) -> pd.DataFrame:
    """Flight phases from the events table: intervals from a ``takeoff`` after which no foot
    is in contact to the next ``touchdown``.

    Contact is tracked per ``side``; before its first event a side is assumed to be in the
    opposite state of that event (first event a takeoff: it was in contact). Flights that
    start at the beginning of the run (no take-off) or never end (no touchdown) are left out,
    and so are zero-length ones (simultaneous take-off and touchdown).

    Returns a DataFrame with ``takeoff_time``, ``touchdown_time`` (s), ``takeoff_side`` and
    ``landing_side``, one row per flight, in time order.
    """
    _require(events, (schema.EVENT_TIME, schema.EVENT_NAME, schema.EVENT_SIDE), "events")
    contact_events = events[events[schema.EVENT_NAME].isin((schema.TAKEOFF, schema.TOUCHDOWN))]
    contact_events = contact_events.sort_values(schema.EVENT_TIME, kind="stable")
    times = contact_events[schema.EVENT_TIME].to_numpy(dtype=float)
    names = contact_events[schema.EVENT_NAME].astype(str).tolist()
    sides = contact_events[schema.EVENT_SIDE].fillna("").astype(str).tolist()
    in_contact: dict[str, bool] = {}
    for name, side in zip(names, sides):
        in_contact.setdefault(side, name == schema.TAKEOFF)
    rows = []
    flight_start: tuple[float, str] | None = None
    for time, name, side in zip(times, names, sides):
        if name == schema.TAKEOFF:
            in_contact[side] = False
            if flight_start is None and not any(in_contact.values()):
                flight_start = (float(time), side)
        else:
            in_contact[side] = True
            if flight_start is not None:
                if time > flight_start[0]:
                    rows.append((flight_start[0], float(time), flight_start[1], side))
                flight_start = None
    return pd.DataFrame(rows, columns=["takeoff_time", "touchdown_time", "takeoff_side",
                                       "landing_side"]).astype(
        {"takeoff_time": float, "touchdown_time": float})


def _contact_flights(log: pd.DataFrame, time: np.ndarray) -> list[tuple[int, int, str]]:
    """(first, last) sample indices of flights seen in the contact.* columns, with the side
    that lands next ("" if unknown)."""
    contact_cols = [c for c in log.columns if str(c).startswith(schema.CONTACT_PREFIX)]
    airborne = np.ones(len(log), dtype=bool)
    for column in contact_cols:
        airborne &= log[column].astype(object).to_numpy() == schema.CONTACT_NONE
    flights = []
    change = np.flatnonzero(np.diff(airborne.astype(np.int8)))
    starts = change[airborne[change + 1]] + 1  # first airborne sample after contact
    ends = change[~airborne[change + 1]] + 1  # first sample back in contact
    for start in starts:
        k = int(np.searchsorted(ends, start, side="right"))
        if k >= len(ends):
            break  # the run ends in flight
        end = int(ends[k])
        landing = ""
        for column in contact_cols:
            if log[column].iat[end] != schema.CONTACT_NONE:
                landing = str(column)[len(schema.CONTACT_PREFIX):]
                break
        flights.append((int(start), end - 1, landing))
    return flights


def _hysteresis_peaks(values: np.ndarray, min_prominence: float) -> list[int]:
    """Indices of local maxima that rise at least ``min_prominence`` above the preceding
    minimum and are followed by a drop of at least ``min_prominence`` (NaN samples ignored).
    A maximum at the very start (no rise seen) or the end (no drop seen) is not reported."""
    peaks: list[int] = []
    data = values.tolist()
    if not data:
        return peaks
    seeking_rise = True
    low = math.inf
    high, high_index = -math.inf, -1
    for i, value in enumerate(data):
        if seeking_rise:
            if value < low:
                low = value
            elif value >= low + min_prominence:
                seeking_rise, high, high_index = False, value, i
        else:
            if value > high:
                high, high_index = value, i
            elif value <= high - min_prominence:
                peaks.append(high_index)
                seeking_rise, low = True, value
    return peaks


def _refine(time: np.ndarray, z: np.ndarray, i: int, lo: int, hi: int) -> tuple[float, float]:
    """Apex (time, height) of the parabola through samples i-1, i, i+1, if both neighbours
    lie in [lo, hi] and the parabola opens downward; else the sample itself."""
    if i - 1 < lo or i + 1 > hi:
        return float(time[i]), float(z[i])
    h0, h2 = time[i - 1] - time[i], time[i + 1] - time[i]
    if not (h0 < 0 < h2):
        return float(time[i]), float(z[i])
    d0 = (z[i - 1] - z[i]) / h0
    d2 = (z[i + 1] - z[i]) / h2
    curvature = (d2 - d0) / (h2 - h0)
    if not curvature < 0:
        return float(time[i]), float(z[i])
    slope = d0 - curvature * h0
    offset = -slope / (2.0 * curvature)
    offset = min(max(offset, h0), h2)
    return float(time[i] + offset), float(z[i] + slope * offset + curvature * offset**2)


def apex_table(
    log: pd.DataFrame,
    events: pd.DataFrame | None = None,
    *,
    method: str = "auto",
    min_prominence: float = 0.005,
) -> pd.DataFrame:
    """One row per step with the apex of its flight phase.

    ``method`` says how flight phases are found:

    * "events": between take-off and touchdown events (see :func:`flight_phases`); the apex
      is the highest ``com_z`` sample in that interval, refined by a parabola fit;
    * "contact": where every ``contact.<side>`` column of the log is "none";
    * "maxima": local maxima of ``com_z`` that rise and then fall by at least
      ``min_prominence`` (m) - for logs without events or contact columns;
    * "auto" (default): "events" if ``events`` has take-off/touchdown events, else "contact"
      if the log has contact columns, else "maxima".

    Returns a DataFrame with columns ``step`` (0, 1, ...), ``time`` (s), ``com_x`` (m),
    ``com_z`` (apex height, m, world frame), ``com_vx`` (forward speed at apex, m/s),
    ``com_vz`` (m/s, ~0), ``takeoff_time`` and ``touchdown_time`` (s, NaN for "maxima"),
    ``landing_side``, ``ground_z`` (m: the ground this flight lands on, i.e.
    ``terrain_height.<landing side>`` at the first sample from touchdown on where it is not
    NaN; without a landing side, the mean over the terrain_height columns from the apex on;
    NaN without terrain_height columns) and ``apex_height_above_ground`` (``com_z -
    ground_z``, m). ``com_x``, ``com_vx``, ``com_vz`` are interpolated linearly at the
    refined apex time.
    """
    _require(log, (schema.TIME, schema.COM_Z, schema.COM_VX), "log")
    if method not in _METHODS:
        raise LogArgumentError(f"method must be one of {_METHODS}, got {method!r}")
    if not (isinstance(min_prominence, (int, float)) and min_prominence > 0):
        raise LogArgumentError(f"min_prominence must be a number > 0 (m), got {min_prominence!r}")
    time = log[schema.TIME].to_numpy(dtype=float)
    if len(time) > 1 and not np.all(np.diff(time) >= 0):
        first = int(np.flatnonzero(np.diff(time) < 0)[0])
        raise LogArgumentError(f"log column 'time' must be non-decreasing; it goes from "
                               f"{time[first]!r} to {time[first + 1]!r} s at row {first}")
    z = log[schema.COM_Z].to_numpy(dtype=float)

    has_contact_events = (
        events is not None and len(events) > 0 and schema.EVENT_NAME in events.columns
        and events[schema.EVENT_NAME].isin((schema.TAKEOFF, schema.TOUCHDOWN)).any())
    has_contact_columns = any(str(c).startswith(schema.CONTACT_PREFIX) for c in log.columns)
    if method == "auto":
        method = "events" if has_contact_events else ("contact" if has_contact_columns else "maxima")
    if method == "events" and events is None:
        raise LogArgumentError("method='events' needs the events table (events=None given)")
    if method == "contact" and not has_contact_columns:
        raise LogArgumentError("method='contact' needs contact.<side> columns in the log; it has none")

    # (apex sample index, window lo, window hi, takeoff time, touchdown time, landing side)
    candidates: list[tuple[int, int, int, float, float, str]] = []
    if method == "events":
        for flight in flight_phases(events).itertuples(index=False):
            lo = int(np.searchsorted(time, flight.takeoff_time, side="left"))
            hi = int(np.searchsorted(time, flight.touchdown_time, side="right")) - 1
            if hi < lo:
                continue  # no sample in this flight
            i = lo + int(np.nanargmax(z[lo:hi + 1])) if np.isfinite(z[lo:hi + 1]).any() else None
            if i is not None:
                candidates.append((i, lo, hi, flight.takeoff_time, flight.touchdown_time,
                                   str(flight.landing_side)))
    elif method == "contact":
        for lo, hi, landing in _contact_flights(log, time):
            window = z[lo:hi + 1]
            if not np.isfinite(window).any():
                continue
            i = lo + int(np.nanargmax(window))
            takeoff = float(time[lo])
            touchdown = float(time[hi + 1]) if hi + 1 < len(time) else math.nan
            candidates.append((i, lo, hi, takeoff, touchdown, landing))
    else:
        for i in _hysteresis_peaks(z, float(min_prominence)):
            candidates.append((i, 0, len(z) - 1, math.nan, math.nan, ""))

    terrain_cols = {str(c)[len(schema.TERRAIN_HEIGHT_PREFIX):]: c for c in log.columns
                    if str(c).startswith(schema.TERRAIN_HEIGHT_PREFIX)}

    def at(column: str, t: float) -> float:
        if column not in log.columns:
            return math.nan
        return float(np.interp(t, time, log[column].to_numpy(dtype=float)))

    terrain_values = {side: log[c].to_numpy(dtype=float) for side, c in terrain_cols.items()}

    def first_finite(values: np.ndarray, start: int) -> float:
        finite = np.flatnonzero(np.isfinite(values[start:]))
        return float(values[start + finite[0]]) if len(finite) else math.nan

    def ground_at(apex_index: int, touchdown: float, landing: str) -> float:
        # The ground the step lands on: terrain_height.<landing side> at the first sample at
        # or after touchdown where it is defined (a simulator may log NaN for a foot in the
        # air). Else the terrain below the feet at the apex (mean over sides, NaN skipped).
        if landing in terrain_values and math.isfinite(touchdown):
            start = int(np.searchsorted(time, touchdown, side="left"))
            value = first_finite(terrain_values[landing], start)
            if math.isfinite(value):
                return value
        values = [first_finite(v, apex_index) for v in terrain_values.values()]
        values = [v for v in values if math.isfinite(v)]
        return float(np.mean(values)) if values else math.nan

    rows = []
    for step, (i, lo, hi, takeoff, touchdown, landing) in enumerate(candidates):
        apex_time, apex_z = _refine(time, z, i, lo, hi)
        ground = ground_at(i, touchdown, landing)
        rows.append((step, apex_time, at(schema.COM_X, apex_time), apex_z,
                     at(schema.COM_VX, apex_time), at(schema.COM_VZ, apex_time),
                     takeoff, touchdown, landing, ground, apex_z - ground))
    table = pd.DataFrame(rows, columns=list(APEX_COLUMNS))
    return table.astype({c: float for c in APEX_COLUMNS if c not in ("step", "landing_side")}
                        | {"step": int})


def _mean_std(values: np.ndarray) -> tuple[float, float]:
    values = values[np.isfinite(values)]
    mean = float(np.mean(values)) if len(values) else math.nan
    std = float(np.std(values, ddof=1)) if len(values) >= 2 else math.nan
    return mean, std


def summary_stats(
    log: pd.DataFrame,
    events: pd.DataFrame | None = None,
    *,
    skip_steps: int = 0,
    method: str = "auto",
    min_prominence: float = 0.005,
    apex: pd.DataFrame | None = None,
) -> dict[str, Any]:
    """Mean and standard deviation of apex height and forward speed over the steps.

    The first ``skip_steps`` steps (start-up transient) are left out of the means.
    ``apex`` is a precomputed :func:`apex_table` (else it is computed with ``method`` and
    ``min_prominence``, see there). Standard deviations are sample ones (ddof=1), NaN with
    fewer than two steps.

    Returns a dict: ``n_steps`` (flights found), ``n_steps_used``, ``skip_steps``,
    ``duration_s`` (time span of the log, s), ``apex_height_mean``/``_std`` (m),
    ``forward_speed_mean``/``_std`` (com_vx at apex, m/s),
    ``apex_height_above_ground_mean``/``_std`` (m, NaN without terrain_height columns),
    ``average_speed`` (com_x travelled between the first and last used apex over the time
    between them, m/s; NaN with fewer than two) and ``n_touchdowns`` (touchdown events,
    None without events).
    """
    if isinstance(skip_steps, bool) or not isinstance(skip_steps, (int, np.integer)) or skip_steps < 0:
        raise LogArgumentError(f"skip_steps must be an int >= 0, got {skip_steps!r}")
    if apex is None:
        apex = apex_table(log, events, method=method, min_prominence=min_prominence)
    else:
        _require(apex, ("time", "com_x", "com_z", "com_vx", "apex_height_above_ground"), "apex")
    _require(log, (schema.TIME,), "log")
    time = log[schema.TIME].to_numpy(dtype=float)
    used = apex.iloc[int(skip_steps):]
    height_mean, height_std = _mean_std(used["com_z"].to_numpy(dtype=float))
    speed_mean, speed_std = _mean_std(used["com_vx"].to_numpy(dtype=float))
    ground_mean, ground_std = _mean_std(used["apex_height_above_ground"].to_numpy(dtype=float))
    if len(used) >= 2:
        dt = float(used["time"].iloc[-1] - used["time"].iloc[0])
        average_speed = float(used["com_x"].iloc[-1] - used["com_x"].iloc[0]) / dt if dt > 0 else math.nan
    else:
        average_speed = math.nan
    n_touchdowns = None
    if events is not None and schema.EVENT_NAME in events.columns:
        n_touchdowns = int((events[schema.EVENT_NAME] == schema.TOUCHDOWN).sum())
    return {
        "n_steps": int(len(apex)),
        "n_steps_used": int(len(used)),
        "skip_steps": int(skip_steps),
        "duration_s": float(time[-1] - time[0]) if len(time) else 0.0,
        "apex_height_mean": height_mean,
        "apex_height_std": height_std,
        "forward_speed_mean": speed_mean,
        "forward_speed_std": speed_std,
        "apex_height_above_ground_mean": ground_mean,
        "apex_height_above_ground_std": ground_std,
        "average_speed": average_speed,
        "n_touchdowns": n_touchdowns,
    }
