"""Viewing runs: meshcat scenes from the URDF, replays, self-contained HTML, a viewer server, plots.

Main entry points (imported lazily, so ``import atrias_pin.viz`` is cheap)::

    from atrias_pin import viz

    viz.export_html("runs/flat", "runs/flat/animation.html", fps=30, speed=1.0)  # one file, offline
    viz.serve("runs/flat", host="127.0.0.1", port=7000)      # browse via an SSH tunnel; Ctrl-C stops
    fig = viz.plot_run(log, events, metadata)                 # the paper's Figs. 9-11 panels
    viz.save_summary("runs/flat", "runs/flat/summary.png")
    live = viz.LiveViewer(robot)                              # live meshcat view (meshcat server)
    live.display(q)

Modules: :mod:`~atrias_pin.viz.scene` (scene builder), :mod:`~atrias_pin.viz.replay` (log ->
animation frames), :mod:`~atrias_pin.viz.html` (export), :mod:`~atrias_pin.viz.server`,
:mod:`~atrias_pin.viz.plots`, :mod:`~atrias_pin.viz.cli` (``atrias view`` / ``atrias plot``),
:mod:`~atrias_pin.viz.terrain`, :mod:`~atrias_pin.viz.synthetic` (a fake run for trying the
viewer), :mod:`~atrias_pin.viz.browser` (headless Chromium captures). See docs/viewing.md.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "RobotScene": "scene", "CommandRecorder": "scene", "CAMERA_MODES": "scene",
    "LiveViewer": "live",
    "RunFrames": "replay", "sample_frames": "replay", "build_animation": "replay",
    "replay": "replay", "RecordedAnimation": "replay",
    "export_html": "html", "render_html": "html",
    "serve": "server", "start_server": "server", "ViewerServer": "server",
    "access_instructions": "server",
    "plot_run": "plots", "save_summary": "plots", "PANELS": "plots",
    "open_run": "runs", "ViewedRun": "runs",
    "terrain_segments": "terrain", "TerrainSegments": "terrain",
    "write_synthetic_run": "synthetic",
    "VizError": "errors", "VizTypeError": "errors", "RunNotFoundError": "errors", "NotARunError": "errors",
    "OutputPathError": "errors", "PortInUseError": "errors", "LogContentError": "errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'atrias_pin.viz' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
