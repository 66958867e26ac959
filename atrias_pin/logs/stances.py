"""Each stance of a run against the spring-mass model's stance from the same touchdown state.

The paper's controller embeds the SMM (layer 1) in the robot (layers 2 and 3): in stance the robot
should move as the point mass on its virtual leg spring does. :func:`stance_table` takes a run's
log and events, finds every stance (a ``touchdown`` event and the next ``takeoff`` of the same
side), and for each gives the robot's state at touchdown and at take-off next to the take-off
that :func:`atrias_pin.smm.stance_from_touchdown` returns from the same touchdown state: the COM
relative to the foot's contact point, and the COM velocity. The differences say where the robot
leaves the SMM: ``d_vx`` and ``d_vz`` (m/s) and ``energy_change`` (J, the robot's take-off energy
minus the SMM's, which equals its touchdown energy), in the SMM's own energy m (v^2/2 + g y) + k
(l0 - l)^2 / 2 with y the COM over the foot.

The states come from the plant: the events' COM state (``com_x``, ``com_z``, ``com_vx``,
``com_vz``, written at the plant step where the foot's contact mode changed) and the foot's
position from the log's joint columns at the first log row at or after the event (the model's
forward kinematics; the contact point is the foot sphere's lowest point). Horizontal distances are
along the COM's travel circle (the boom's sagittal frame, as ``com_x``): each foot swings in its
own plane at about 0.91 (left) and 1.09 (right) of the COM's radius, which this frame leaves as it
is. A stance without its take-off (the run ended in it) is left out.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .errors import LogArgumentError, LogTypeError

#: Columns of :func:`stance_table` (one row per stance).
STANCE_COLUMNS: tuple[str, ...] = (
    "side", "touchdown_time", "takeoff_time", "duration", "ground_z",
    "td_x", "td_y", "td_alpha", "td_length", "td_vx", "td_vz",
    "to_x", "to_y", "to_vx", "to_vz",
    "smm_outcome", "smm_duration", "smm_to_x", "smm_to_y", "smm_to_vx", "smm_to_vz",
    "smm_max_compression", "smm_peak_force",
    "d_vx", "d_vz", "energy_touchdown", "energy_change",
)


def smm_energy(params, x: float, y: float, vx: float, vy: float) -> float:
    """The SMM's energy (J) of a COM state relative to its foot: m (v^2/2 + g y) + k (l0 - l)^2/2
    while the leg is shorter than l0 (the spring is slack beyond it)."""
    length = math.hypot(x, y)
    spring = 0.5 * params.stiffness * (params.rest_length - length) ** 2 if length < params.rest_length else 0.0
    return params.mass * (0.5 * (vx * vx + vy * vy) + params.gravity * y) + spring


def compare_stances(params, touchdown, takeoff) -> pd.DataFrame:
    """The SMM's stance from each touchdown state against the given take-off states.

    ``touchdown``, ``takeoff``: arrays (n x 4) of COM states relative to the foot, (x, y, vx, vy)
    in m and m/s. Returns a DataFrame with the ``td_*``, ``to_*``, ``smm_*`` columns of
    :data:`STANCE_COLUMNS` and the differences.
    """
    from atrias_pin.smm import stance_from_touchdown
    from atrias_pin.smm.params import check_params

    check_params(params)
    td = np.asarray(touchdown, dtype=float).reshape(-1, 4)
    to = np.asarray(takeoff, dtype=float).reshape(-1, 4)
    if len(td) != len(to):
        raise LogArgumentError(f"touchdown has {len(td)} states and takeoff {len(to)}: they must pair up")
    rows = []
    for (x, y, vx, vy), (tx, ty, tvx, tvy) in zip(td, to):
        s = stance_from_touchdown(params, (x, y), (vx, vy))
        e_td = smm_energy(params, x, y, vx, vy)
        e_to = smm_energy(params, tx, ty, tvx, tvy)
        rows.append({
            "td_x": x, "td_y": y, "td_alpha": math.atan2(y, -x), "td_length": math.hypot(x, y),
            "td_vx": vx, "td_vz": vy, "to_x": tx, "to_y": ty, "to_vx": tvx, "to_vz": tvy,
            "smm_outcome": s.outcome, "smm_duration": s.duration,
            "smm_to_x": s.takeoff_position[0], "smm_to_y": s.takeoff_position[1],
            "smm_to_vx": s.takeoff_velocity[0], "smm_to_vz": s.takeoff_velocity[1],
            "smm_max_compression": s.max_compression, "smm_peak_force": s.peak_force,
            "d_vx": tvx - s.takeoff_velocity[0], "d_vz": tvy - s.takeoff_velocity[1],
            "energy_touchdown": e_td,
            # the SMM conserves its energy: its take-off energy is its touchdown energy
            "energy_change": e_to - e_td if s.ok else math.nan,
        })
    return pd.DataFrame(rows)


def _foot_point(robot, q: np.ndarray, side: str) -> tuple[float, float]:
    from atrias_pin.model.wholebody import frame_sagittal

    pos, _ = frame_sagittal(robot, q, np.zeros(robot.model.nv), f"{side}_foot")
    return float(pos[0]), float(pos[1]) - float(robot.params.geometry.foot_radius)


def stance_table(log: pd.DataFrame, events: pd.DataFrame, robot, params=None) -> pd.DataFrame:
    """One row per stance of a run (columns :data:`STANCE_COLUMNS`): the robot's touchdown and
    take-off states relative to its foot, and the SMM's stance from the same touchdown.

    ``log``, ``events``: the run's DataFrames (``run.log``, ``run.events``; the log needs ``time``,
    the ``q.<joint>`` columns and ``terrain_height.<side>``); ``robot``: the model the run used
    (:func:`atrias_pin.model.load_robot`); ``params``: the SMM (default
    :data:`atrias_pin.smm.PAPER_PARAMS`, the SMM the paper's policy was made for).
    """
    from atrias_pin.smm import PAPER_PARAMS
    from .configurations import log_configurations

    for name, frame in (("log", log), ("events", events)):
        if not isinstance(frame, pd.DataFrame):
            raise LogTypeError(f"{name} = {type(frame).__name__}: not allowed; it must be a pandas DataFrame "
                               f"(run.{name} of atrias_pin.logs.read_run)")
    needed = ("time", "event", "side", "com_x", "com_z", "com_vx", "com_vz")
    missing = [c for c in needed if c not in events.columns]
    if missing:
        raise LogArgumentError(f"events lacks the columns {missing}; stance_table needs {list(needed)} "
                               "(the simulator's events table)")
    params = PAPER_PARAMS if params is None else params
    times, q = log_configurations(log, robot)
    period = 2.0 * math.pi * robot.travel_radius
    ev = events[events["event"].isin(("touchdown", "takeoff"))].sort_values("time", kind="stable")
    pairs, open_td = [], {}
    for row in ev.itertuples(index=False):
        if row.event == "touchdown":
            open_td[row.side] = row
        elif row.side in open_td:
            pairs.append((open_td.pop(row.side), row))

    def state(event, foot):
        dx = math.remainder(float(event.com_x) - foot[0], period)
        return dx, float(event.com_z) - foot[1], float(event.com_vx), float(event.com_vz)

    meta, td_states, to_states = [], [], []
    for td, to in pairs:
        i = min(int(np.searchsorted(times, float(td.time) - 1e-9)), len(times) - 1)
        j = max(min(int(np.searchsorted(times, float(to.time) + 1e-9)) - 1, len(times) - 1), 0)
        foot_td, foot_to = _foot_point(robot, q[i], td.side), _foot_point(robot, q[j], td.side)
        column = f"terrain_height.{td.side}"
        ground = float(log[column].iloc[i]) if column in log.columns else math.nan
        meta.append({"side": td.side, "touchdown_time": float(td.time), "takeoff_time": float(to.time),
                     "duration": float(to.time) - float(td.time), "ground_z": ground})
        td_states.append(state(td, foot_td))
        to_states.append(state(to, foot_to))
    if not pairs:
        return pd.DataFrame(columns=list(STANCE_COLUMNS))
    table = pd.concat([pd.DataFrame(meta), compare_stances(params, td_states, to_states)], axis=1)
    return table[list(STANCE_COLUMNS)]


__all__ = ["STANCE_COLUMNS", "compare_stances", "smm_energy", "stance_table"]
