"""Replay of a run directory as a meshcat animation (real-time or slowed/accelerated playback).

The log (one row per simulation tick) is resampled at the animation's frame times: frame ``k`` shows
simulation time ``t_start + k * speed / fps``, and plays at ``fps`` frames per second of wall time, so
``speed = 1`` is real time, ``speed = 0.25`` four times slower. Joint positions and forces are
interpolated linearly between ticks, contact states take the last tick's value.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..logs.configurations import log_configurations as _log_configurations
from ..logs.errors import LogContentError as _LogContent
from .errors import LogContentError, VizError, check_robot
from .runs import ViewedRun, open_run
from .scene import SIDES, RobotScene

__all__ = ["RunFrames", "sample_frames", "check_playback", "frame_times", "log_configurations",
           "RecordedAnimation", "build_animation", "replay", "MAX_FPS", "DEFAULT_MAX_FRAMES"]

#: Highest animation frame rate (frames per second of playback).
MAX_FPS = 60.0
#: Keyword options of :class:`~atrias_pin.viz.scene.RobotScene` that replays pass through.
SCENE_OPTIONS = ("grf", "virtual_leg", "com", "grf_scale", "camera", "tile_width", "follow_height")

#: Default cap on the number of frames (10 minutes of playback at 15 fps, 5 at 30 fps).
DEFAULT_MAX_FRAMES = 9000


def check_playback(fps: Any, speed: Any) -> tuple[float, float]:
    """Validate ``fps`` (frames per second of playback, 0 < fps <= 60) and ``speed`` (simulation
    seconds per second of playback, 0 < speed <= 100); returns them as floats."""
    try:
        fps_f = float(fps)
    except (TypeError, ValueError):
        fps_f = math.nan
    if isinstance(fps, bool) or not (0 < fps_f <= MAX_FPS):
        raise VizError(f"fps = {fps!r}: must be a number in (0, {MAX_FPS:g}] (frames per second)")
    try:
        speed_f = float(speed)
    except (TypeError, ValueError):
        speed_f = math.nan
    if isinstance(speed, bool) or not (0 < speed_f <= 100):
        raise VizError(f"speed = {speed!r}: must be a number in (0, 100] (1 = real time, "
                       "0.5 = half speed)")
    return fps_f, speed_f


def frame_times(t_start: float, t_end: float, fps: float, speed: float) -> np.ndarray:
    """Simulation times (s) of the frames from ``t_start`` to ``t_end`` (included when it falls on
    a frame) for playback at ``fps`` and ``speed``."""
    step = speed / fps
    n = int(math.floor((t_end - t_start) / step + 1e-9)) + 1
    return t_start + step * np.arange(max(n, 1))


def log_configurations(log: pd.DataFrame, robot) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and full configurations q of a log (:func:`atrias_pin.logs.configurations.log_configurations`),
    with the viewer's :class:`LogContentError`."""
    try:
        return _log_configurations(log, robot)
    except _LogContent as exc:
        raise LogContentError(str(exc)) from None


@dataclass
class RunFrames:
    """A run resampled at animation frames: ``time`` (s, simulation time of each frame), ``q``
    (frames x nq), ``grf`` (side -> frames x 2: force along the travel direction and up, N; None
    without grf columns), ``contact`` (side -> frame states "stick"/"slip"/"none"; None without
    contact columns), ``fps`` and ``speed`` of the playback."""

    time: np.ndarray
    q: np.ndarray
    grf: dict[str, np.ndarray] | None
    contact: dict[str, np.ndarray] | None
    fps: float
    speed: float

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.time)

    @property
    def duration(self) -> float:
        """Playback duration (s of wall time)."""
        return (self.n_frames - 1) / self.fps if self.n_frames else 0.0

    def grf_at(self, k: int) -> dict[str, tuple[float, float]] | None:
        """Forces of frame ``k`` (side -> (F_x, F_z), N) or None."""
        if self.grf is None:
            return None
        return {s: (float(v[k, 0]), float(v[k, 1])) for s, v in self.grf.items()}

    def contact_at(self, k: int) -> dict[str, str] | None:
        """Contact states of frame ``k`` or None."""
        if self.contact is None:
            return None
        return {s: str(v[k]) for s, v in self.contact.items()}


def sample_frames(log: pd.DataFrame, robot, fps: float = 30.0, speed: float = 1.0,
                  start: float | None = None, end: float | None = None,
                  max_frames: int = DEFAULT_MAX_FRAMES) -> RunFrames:
    """Resample ``log`` at the frames of a playback at ``fps`` (<= 60) and ``speed``.

    ``start`` / ``end`` (s, simulation time) restrict the replay to part of the run. More than
    ``max_frames`` frames raise :class:`VizError` saying how to fit (lower fps, higher speed, a
    shorter window).
    """
    fps, speed = check_playback(fps, speed)
    if isinstance(max_frames, bool) or not isinstance(max_frames, (int, np.integer)) or max_frames < 1:
        raise VizError(f"max_frames = {max_frames!r}: must be a whole number >= 1 (frames)")
    time, q = log_configurations(log, robot)
    t0 = float(time[0]) if start is None else float(start)
    t1 = float(time[-1]) if end is None else float(end)
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise VizError(f"start = {start!r}, end = {end!r}: must be finite (s, simulation time)")
    if start is not None and end is not None and t1 < t0:  # a reversed window is the mistake to name
        raise VizError(f"start = {start!r}, end = {end!r}: need start <= end (s, simulation time)")
    if t1 < time[0] or t0 > time[-1]:
        raise VizError(f"start = {start!r}, end = {end!r}: outside the log's time span "
                       f"[{time[0]:g}, {time[-1]:g}] s")
    if t1 < t0:
        raise VizError(f"start = {start!r}, end = {end!r}: need start <= end (s, simulation time)")
    t0, t1 = max(t0, float(time[0])), min(t1, float(time[-1]))
    n = int(math.floor((t1 - t0) * fps / speed + 1e-9)) + 1
    if n > max_frames:
        raise VizError(
            f"{t1 - t0:.1f} s of run at fps = {fps:g}, speed = {speed:g} needs {n} frames, more "
            f"than max_frames = {max_frames}: lower fps, raise speed, or view a shorter window "
            "(start/end)")
    times = frame_times(t0, t1, fps, speed)
    q_frames = np.column_stack([np.interp(times, time, q[:, i]) for i in range(q.shape[1])])
    log_time = log["time"].to_numpy(dtype=float)
    grf = None
    if all(f"grf.{s}.{a}" in log.columns for s in SIDES for a in ("x", "z")):
        grf = {}
        for s in SIDES:
            cols = []
            for a in ("x", "z"):
                values = log[f"grf.{s}.{a}"].to_numpy(dtype=float)
                ok = np.isfinite(values) & np.isfinite(log_time)
                cols.append(np.interp(times, log_time[ok], values[ok]) if ok.any()
                            else np.full(len(times), np.nan))
            grf[s] = np.column_stack(cols)
    contact = None
    if all(f"contact.{s}" in log.columns for s in SIDES):
        index = np.clip(np.searchsorted(log_time, times, side="right") - 1, 0, len(log) - 1)
        contact = {s: log[f"contact.{s}"].astype(object).to_numpy()[index].astype(str) for s in SIDES}
    return RunFrames(times, q_frames, grf, contact, fps, speed)


@dataclass
class RecordedAnimation:
    """A run prepared for replay: the ``run``, its ``frames``, the ``scene`` and the meshcat
    ``animation``."""

    run: ViewedRun
    frames: RunFrames
    scene: RobotScene
    animation: Any


def build_animation(run: str | os.PathLike | ViewedRun, robot=None, *, fps: float = 30.0,
                    speed: float = 1.0, start: float | None = None, end: float | None = None,
                    max_frames: int = DEFAULT_MAX_FRAMES, **scene_options) -> RecordedAnimation:
    """Scene and :class:`meshcat.animation.Animation` of a run directory.

    ``robot`` defaults to ``load_robot(metadata preset or "paper")``; ``scene_options`` go to
    :class:`~atrias_pin.viz.scene.RobotScene` (``grf``, ``virtual_leg``, ``camera``, ...). The
    terrain comes from ``metadata["terrain"]``.
    """
    unknown = sorted(set(scene_options) - set(SCENE_OPTIONS))
    if unknown:
        raise VizError(f"{', '.join(unknown)}: unknown scene option(s); allowed: "
                       f"{', '.join(SCENE_OPTIONS)}")
    if not isinstance(run, ViewedRun):
        run = open_run(run)
    if robot is None:
        robot = robot_for_run(run)
    check_robot(robot)
    frames = sample_frames(run.log, robot, fps=fps, speed=speed, start=start, end=end,
                           max_frames=max_frames)
    yaw = frames.q[:, robot.q_index["boom_yaw"]]
    travel = (float(yaw.min() * robot.travel_radius), float(yaw.max() * robot.travel_radius))
    from .terrain import terrain_segments

    terrain = terrain_segments(run.metadata.get("terrain"), run.path)
    scene = RobotScene(robot, terrain, travel_range=travel, **scene_options)
    return RecordedAnimation(run, frames, scene, scene.animation(frames, frames.fps))


def robot_for_run(run: ViewedRun):
    """The robot model of a run: the preset named in its metadata (``preset``, ``robot_preset``
    or ``parameters.preset``) if it is a shipped one, else the ``paper`` preset."""
    from atrias_pin.model import available_presets, load_robot

    from .runs import find_in_metadata

    name = find_in_metadata(run.metadata, "preset", "robot_preset", "parameters.preset")
    if isinstance(name, str) and name in available_presets():
        return load_robot(name)
    return load_robot("paper")


def replay(run: str | os.PathLike | ViewedRun, vis=None, *, fps: float = 30.0, speed: float = 1.0,
           loop: bool = True, **options):
    """Play a recorded run in a live meshcat viewer.

    ``vis``: a ``meshcat.Visualizer`` (None starts one; note that meshcat-python's own server
    listens on all network interfaces). Returns the :class:`RecordedAnimation`.
    """
    recorded = build_animation(run, fps=fps, speed=speed, **options)
    if vis is None:
        import warnings

        import meshcat

        warnings.warn("meshcat's server listens on all network interfaces (0.0.0.0), not only "
                      "on the 127.0.0.1 it prints", stacklevel=2)
        vis = meshcat.Visualizer()
    recorded.scene.build(vis)
    vis.set_animation(recorded.animation, play=True, repetitions=1_000_000 if loop else 1)
    return recorded
