"""Live view: the robot scene in a running meshcat viewer, updated configuration by configuration.

meshcat-python's server (started by ``meshcat.Visualizer()``) listens on all network interfaces
(0.0.0.0 and ::) even though it prints a 127.0.0.1 URL; on a shared network prefer the recorded
views (:func:`atrias_pin.viz.export_html`, :func:`atrias_pin.viz.serve`), or firewall the port.
"""

from __future__ import annotations

import os
import warnings
from typing import Mapping

import numpy as np

from .scene import RobotScene, ScenePose

__all__ = ["LiveViewer"]


class LiveViewer:
    """The :class:`~atrias_pin.viz.scene.RobotScene` of ``robot`` in a live meshcat viewer.

    ``vis``: a ``meshcat.Visualizer`` (or anything with its interface, e.g. a
    :class:`~atrias_pin.viz.scene.CommandRecorder`); None starts meshcat's server, with a warning
    that it listens on all interfaces. ``terrain`` and ``scene_options`` as for RobotScene.
    """

    def __init__(self, robot=None, vis=None, terrain: Mapping | None = None, **scene_options):
        if robot is None:
            from atrias_pin.model import load_robot

            robot = load_robot("paper")
        if vis is None:
            import meshcat

            warnings.warn("meshcat's server listens on all network interfaces (0.0.0.0), not only "
                          "on the 127.0.0.1 it prints; anyone on the network can connect",
                          stacklevel=2)
            vis = meshcat.Visualizer()
        self.robot = robot
        self.vis = vis
        self.scene = RobotScene(robot, terrain, **scene_options)
        self.scene.build(vis)

    def display(self, q: np.ndarray, grf: Mapping[str, tuple[float, float]] | None = None,
                contact: Mapping[str, str] | None = None) -> ScenePose:
        """Show configuration ``q`` (nq, rad/m) with optional forces (side -> (F_x, F_z), N) and
        contact states; returns the poses sent."""
        return self.scene.display(self.vis, q, grf, contact)

    def play(self, run_dir: str | os.PathLike, fps: float = 30.0, speed: float = 1.0, **options):
        """Replay a recorded run in this viewer (see :func:`atrias_pin.viz.replay.replay`)."""
        from .replay import build_animation

        recorded = build_animation(run_dir, self.robot, fps=fps, speed=speed, **options)
        recorded.scene.build(self.vis)
        self.vis.set_animation(recorded.animation, play=True, repetitions=1_000_000)
        return recorded

    def url(self) -> str | None:
        """The viewer's URL (None for a recorder)."""
        return self.vis.url() if hasattr(self.vis, "url") else None
