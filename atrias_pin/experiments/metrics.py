"""The metrics of one run, as the sweeps tabulate them (one function the experiments reuse).

Built on :func:`atrias_pin.logs.summary_stats` (apexes of the flight phases, see
:mod:`atrias_pin.logs.metrics`); without flight phases (e.g. standing) the apex metrics are NaN
and ``n_strides`` is 0.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from ..logs import RunDirectory, read_run, summary_stats

__all__ = ["METRIC_COLUMNS", "run_metrics", "empty_metrics", "travelled_distance"]

#: Metric names (and units), in table order:
#:
#: * ``apex_height_mean``, ``apex_height_std``: COM height at the apexes of the flight phases (m,
#:   world frame; sample standard deviation, NaN with fewer than two strides);
#: * ``apex_height_above_ground_mean``, ``_std``: the same above the ground the stride lands on (m);
#: * ``forward_speed_mean``, ``forward_speed_std``: forward COM speed at the apexes (m/s);
#: * ``n_strides``: flight phases found (int);
#: * ``fall_time``: time of the last log row of a run that fell (s), NaN if it did not fall;
#: * ``sim_time``: time of the last log row (s): the simulated time reached;
#: * ``distance``: forward COM travel from the first to the last row (m, arc length on the boom
#:   circle, laps included: :func:`travelled_distance`);
#: * ``com_height_mean``: mean COM height over the log (m);
#: * ``n_touchdowns``: touchdown events (int).
METRIC_COLUMNS = (
    "apex_height_mean", "apex_height_std", "apex_height_above_ground_mean",
    "apex_height_above_ground_std", "forward_speed_mean", "forward_speed_std", "n_strides",
    "fall_time", "sim_time", "distance", "com_height_mean", "n_touchdowns",
)
#: Integer-valued metrics (None in a record where unknown).
INTEGER_METRICS = ("n_strides", "n_touchdowns")


def travelled_distance(log, travel_radius: Any = None) -> float:
    """Forward COM travel from the first to the last row (m, arc length on the boom circle).

    ``com_x`` is the arc length in [-pi R, pi R): it jumps by -2 pi R each lap, so the laps are
    added back with the run's ``travel_radius`` R (metadata.json). Without R, a jump (a step of
    more than 1 m between two rows, which no robot makes in one tick) is replaced by the travel
    ``com_vx`` dt over that step."""
    if "com_x" not in log or len(log) == 0:
        return math.nan
    x = log["com_x"].to_numpy(dtype=float)
    steps = np.diff(x)
    radius = travel_radius if isinstance(travel_radius, (int, float)) and not isinstance(travel_radius, bool) \
        and math.isfinite(travel_radius) and travel_radius > 0 else None
    if radius is not None:
        lap = 2.0 * math.pi * float(radius)
        steps = steps - lap * np.round(steps / lap)
    else:
        jumps = np.abs(steps) > 1.0
        if jumps.any() and "com_vx" in log:
            vx, t = log["com_vx"].to_numpy(dtype=float), log["time"].to_numpy(dtype=float)
            steps[jumps] = (0.5 * (vx[1:] + vx[:-1]) * np.diff(t))[jumps]
    return float(np.sum(steps))


def empty_metrics() -> dict[str, Any]:
    """Every metric unknown: NaN, None for the counts (a point that raised)."""
    return {k: (None if k in INTEGER_METRICS else math.nan) for k in METRIC_COLUMNS}


def run_metrics(run: RunDirectory | str | os.PathLike, *, skip_steps: int = 0) -> dict[str, Any]:
    """Metrics of a run directory (or a :class:`~atrias_pin.logs.RunDirectory`): a dict with the
    keys of :data:`METRIC_COLUMNS` (see there for meanings and units). ``skip_steps`` leaves the
    first strides out of the apex means (start-up transient); ``n_strides`` counts all."""
    if not isinstance(run, RunDirectory):
        run = read_run(run)
    log, events = run.log, run.events
    out = empty_metrics()
    n_touchdowns = int((events["event"] == "touchdown").sum()) if len(events) and "event" in events else 0
    out["n_touchdowns"] = n_touchdowns
    out["n_strides"] = 0
    if len(log) == 0:
        out["sim_time"] = 0.0
        return out
    stats = summary_stats(log, events, skip_steps=skip_steps)
    for key in ("apex_height_mean", "apex_height_std", "apex_height_above_ground_mean",
                "apex_height_above_ground_std", "forward_speed_mean", "forward_speed_std"):
        out[key] = float(stats[key])
    out["n_strides"] = int(stats["n_steps"])
    time = log["time"].to_numpy(dtype=float)
    out["sim_time"] = round(float(time[-1]), 9)  # to 1 ns, as metadata.json's sim_time_s (summed steps)
    out["fall_time"] = float(time[-1]) if run.status == "fell" else math.nan
    out["distance"] = travelled_distance(log, run.metadata.get("travel_radius"))
    out["com_height_mean"] = float(np.mean(log["com_z"].to_numpy(dtype=float)))
    return out
