"""The configurations of a run's log: its times and the robot's full configuration q at each row,
from the log's ``q.<joint>`` columns (used by the stance table and by the viewer)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .errors import LogContentError


def log_configurations(log: pd.DataFrame, robot) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and full configurations q (rows x nq) from a log's ``q.<joint>`` columns.

    Uses every joint's column when all are present; otherwise the 13 independent ones
    (``robot.independent_joints``), closing the four-bars exactly. Rows with a non-finite time or
    q are left out. Raises :class:`LogContentError` naming the missing columns.
    """
    if "time" not in log.columns:
        raise LogContentError("the log has no 'time' column")
    model = robot.model
    names = [model.names[j] for j in range(1, model.njoints)]
    columns = [f"q.{n}" for n in names]
    missing = [c for c in columns if c not in log.columns]
    time = log["time"].to_numpy(dtype=float)
    if not missing:
        q = np.zeros((len(log), model.nq))
        for n, c in zip(names, columns):
            q[:, robot.q_index[n]] = log[c].to_numpy(dtype=float)
    else:
        independent = [f"q.{n}" for n in robot.independent_joints]
        missing_ind = [c for c in independent if c not in log.columns]
        if missing_ind:
            raise LogContentError(
                f"the log lacks joint position columns {missing_ind}; the view needs q.<joint> for "
                f"every joint ({len(columns)} columns) or at least the 13 independent ones")
        q_ind = np.column_stack([log[c].to_numpy(dtype=float) for c in independent])
        q = q_ind @ robot.independent_matrix.T
    ok = np.isfinite(time) & np.all(np.isfinite(q), axis=1)
    if len(log) == 0:
        raise LogContentError("the log has no rows: nothing to show")
    if not ok.any():
        raise LogContentError("no row of the log has a finite time and finite joint positions")
    time, q = time[ok], q[ok]
    if len(time) > 1 and np.any(np.diff(time) < 0):
        order = np.argsort(time, kind="stable")
        time, q = time[order], q[order]
    return time, q


__all__ = ["log_configurations"]
