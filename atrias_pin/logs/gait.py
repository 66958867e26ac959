"""The gait criterion: does a run that reached its end time still run?

The simulator's stop rule (:mod:`atrias_pin.sim`) ends a run early only when the robot has fallen
(hip below ``fall_height`` above the ground, or trunk pitch beyond ``max_pitch_deg``) or the state
diverged. A run that reaches its end time is therefore not necessarily a running robot: it may be
stumbling, pitched far forward, or moving backwards when the clock runs out. :func:`gait_check`
judges the last ``window`` seconds of the log against :class:`GaitCriterion`:

1. **flight phases**: at least ``min_apexes`` apexes (flight phases, :func:`apex_table`) in
   the window, so the robot still leaves the ground;
2. **apex height**: every apex in the window at least ``min_apex_above_ground`` above the ground
   the flight lands on (``apex_height_above_ground``; ``com_z`` itself without terrain columns);
3. **trunk pitch**: ``|torso_pitch|`` at most ``max_abs_pitch`` over the window;
4. **forward progress**: the COM travels at least ``min_progress`` forward over the window, the
   integral of ``com_vx`` (``com_x`` is the arc length on the boom circle, which wraps around
   from +pi R to -pi R once per lap; None: not judged, e.g. hopping in place).

A run directory whose writer closes it ``completed`` while the criterion fails is closed
``failing`` instead (if its log spans at least the window), with the failed checks as its reason (:meth:`RunWriter.close
<atrias_pin.logs.RunWriter.close>`); this is done for the running controller's modes of
:data:`GAIT_CRITERIA` (``run``, ``hop``; see :func:`criterion_for`) or when the metadata's
``gait_criterion`` gives the thresholds. The experiments
count a run as robust only when its status is ``completed``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import pandas as pd

from . import schema
from .errors import LogArgumentError, LogTypeError
from .metrics import apex_table

__all__ = ["GaitCriterion", "GaitVerdict", "gait_check", "GAIT_CRITERIA", "RUNNING_CRITERION",
           "HOPPING_CRITERION", "criterion_for", "GAIT_COLUMNS"]

#: The log columns the criterion reads (``terrain_height.*`` and ``contact.*`` too when present).
GAIT_COLUMNS = (schema.TIME, schema.COM_Z, schema.COM_VX, schema.TORSO_PITCH)


@dataclass(frozen=True)
class GaitCriterion:
    """Thresholds of :func:`gait_check` (SI units: s, m, rad).

    Defaults (ours, not the paper's, which judges a run by eye from its plots): the last 1.5 s
    (the running gait's strides take 0.5-0.67 s, so two to three apexes); at least 2 apexes in it;
    apexes at least 0.85 m above the ground they land on (the healthy gait's sit at 0.97-1.09 m;
    the legs' rest length is 1.037 m); trunk pitch within 0.35 rad (20 deg; healthy runs stay
    within 0.23 rad on +-8 % tiles; the fall rule is 60 deg); at least 0.45 m of forward travel (0.3
    m/s; the gait runs at about 1.5 m/s). docs/run_directory.md ("Statuses") gives the runs they
    were chosen on.
    """

    window: float = 1.5
    min_apexes: int = 2
    min_apex_above_ground: float = 0.85
    max_abs_pitch: float = 0.35
    min_progress: float | None = 0.45

    def __post_init__(self) -> None:
        for name in ("window", "min_apex_above_ground", "max_abs_pitch"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value <= 0:
                raise LogArgumentError(f"GaitCriterion: {name} = {value!r}: must be a finite number > 0")
        if isinstance(self.min_apexes, bool) or not isinstance(self.min_apexes, int) or self.min_apexes < 0:
            raise LogArgumentError(f"GaitCriterion: min_apexes = {self.min_apexes!r}: must be a whole "
                                   "number >= 0")
        if self.min_progress is not None and (
                isinstance(self.min_progress, bool) or not isinstance(self.min_progress, (int, float))
                or not math.isfinite(self.min_progress)):
            raise LogArgumentError(f"GaitCriterion: min_progress = {self.min_progress!r}: must be None "
                                   "or a finite number (m)")

    def to_dict(self) -> dict[str, Any]:
        """The thresholds as a JSON-able dict (as stored in metadata.json)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "GaitCriterion":
        """A criterion from :meth:`to_dict`'s dict (missing keys take the defaults)."""
        if not isinstance(values, Mapping):
            raise LogTypeError(f"gait_criterion = {values!r}: must be a dict of GaitCriterion fields")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise LogArgumentError(f"gait_criterion: unknown keys {unknown}; allowed: {sorted(known)}")
        return cls(**dict(values))


#: The running gait (controller ``run``).
RUNNING_CRITERION = GaitCriterion()
#: Hopping in place (controller ``hop``): no forward progress asked.
HOPPING_CRITERION = GaitCriterion(min_progress=None)
#: Controller name (metadata ``controller``) -> the criterion its completed runs must pass.
GAIT_CRITERIA: dict[str, GaitCriterion] = {"run": RUNNING_CRITERION, "hop": HOPPING_CRITERION}


def criterion_for(metadata: Mapping[str, Any]) -> GaitCriterion | None:
    """The criterion a run's metadata asks for: its ``gait_criterion`` (a dict of thresholds, or
    False / None for none), else the one of :data:`GAIT_CRITERIA` for its ``controller_mode``
    (written by :func:`atrias_pin.sim.simulate` for the running controller: ``run``, ``hop`` or
    ``stand``), else for the controller name of its ``run_options`` / ``sweep_inputs`` (``atrias
    run``, sweeps), else None (standing, or a writer used outside the simulator: no gait judged)."""
    if "gait_criterion" in metadata:
        given = metadata["gait_criterion"]
        if given is None or given is False:
            return None
        if isinstance(given, GaitCriterion):
            return given
        return GaitCriterion.from_dict(given)
    mode = metadata.get("controller_mode")
    if isinstance(mode, str):
        return GAIT_CRITERIA.get(mode)
    for key in ("run_options", "sweep_inputs"):
        options = metadata.get(key)
        name = options.get("controller") if isinstance(options, Mapping) else None
        if isinstance(name, str):
            return GAIT_CRITERIA.get(name)
    return None


@dataclass(frozen=True)
class GaitVerdict:
    """What :func:`gait_check` found over the window ``[start, end]`` (s): ``passed``, the failed
    checks as text (``reason``, "" when it passed) and the numbers judged: ``n_apexes``,
    ``min_apex_above_ground`` (m, NaN without apexes), ``max_abs_pitch`` (rad), ``progress`` (m)."""

    passed: bool
    reason: str
    start: float
    end: float
    n_apexes: int
    min_apex_above_ground: float
    max_abs_pitch: float
    progress: float

    def __bool__(self) -> bool:
        return self.passed


def gait_check(log: pd.DataFrame, events: pd.DataFrame | None = None,
               criterion: GaitCriterion | None = None) -> GaitVerdict:
    """Judge the last ``criterion.window`` seconds of a gait log (module docstring).

    ``log``: the per-tick log with at least ``time``, ``com_z``, ``com_vx`` and ``torso_pitch``; ``events``: the events table (flight phases from its take-off / touchdown
    events; None: from the contact columns or the COM maxima, see :func:`apex_table`);
    ``criterion``: default :data:`RUNNING_CRITERION`. A log shorter than the window is judged over
    all of it.
    """
    if not isinstance(log, pd.DataFrame):
        raise LogTypeError(f"log = {log!r:.60} ({type(log).__name__}): must be a pandas DataFrame")
    criterion = RUNNING_CRITERION if criterion is None else criterion
    if not isinstance(criterion, GaitCriterion):
        raise LogTypeError(f"criterion = {criterion!r:.60}: must be a GaitCriterion or None")
    missing = [c for c in GAIT_COLUMNS if c not in log.columns]
    if missing:
        raise LogArgumentError(f"gait_check: the log has no columns {missing}; it needs {list(GAIT_COLUMNS)}")
    time = log[schema.TIME].to_numpy(dtype=float)
    if len(time) == 0:
        return GaitVerdict(False, "the log is empty", math.nan, math.nan, 0, math.nan, math.nan, math.nan)
    end = float(time[-1])
    start = max(float(time[0]), end - criterion.window)
    in_window = time >= start
    failed = []

    apexes = apex_table(log, events)
    apexes = apexes[apexes["time"] >= start]
    heights = apexes["apex_height_above_ground"].to_numpy(dtype=float)
    if not np.isfinite(heights).any():  # no terrain columns: the world height (flat ground at 0)
        heights = apexes["com_z"].to_numpy(dtype=float)
    n_apexes = len(apexes)
    lowest = float(np.nanmin(heights)) if np.isfinite(heights).any() else math.nan
    if n_apexes < criterion.min_apexes:
        failed.append(f"{n_apexes} flight phases in the last {end - start:.2f} s "
                      f"(< {criterion.min_apexes})")
    if math.isfinite(lowest) and lowest < criterion.min_apex_above_ground:
        failed.append(f"apex {lowest:.2f} m above the ground (< {criterion.min_apex_above_ground:g} m)")

    pitch = np.abs(log[schema.TORSO_PITCH].to_numpy(dtype=float)[in_window])
    worst_pitch = float(np.nanmax(pitch)) if np.isfinite(pitch).any() else math.nan
    if not math.isfinite(worst_pitch) or worst_pitch > criterion.max_abs_pitch:
        failed.append(f"|trunk pitch| up to {worst_pitch:.2f} rad (> {criterion.max_abs_pitch:g} rad)")

    # forward travel: the integral of com_vx (com_x wraps around once per lap of the boom circle)
    vx = log[schema.COM_VX].to_numpy(dtype=float)[in_window]
    t_window = time[in_window]
    progress = float(np.sum(0.5 * (vx[1:] + vx[:-1]) * np.diff(t_window))) if len(vx) > 1 else 0.0
    if criterion.min_progress is not None and not (progress >= criterion.min_progress):
        failed.append(f"forward travel {progress:+.2f} m (< {criterion.min_progress:g} m)")

    reason = ""
    if failed:
        reason = (f"gait criterion failed over t = {start:.2f} - {end:.2f} s: " + "; ".join(failed))
    return GaitVerdict(not failed, reason, start, end, n_apexes, lowest, worst_pitch, progress)
