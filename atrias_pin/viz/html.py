"""Self-contained HTML replay of a run: one file, no server, no network.

The file embeds meshcat's viewer (``main.min.js`` shipped in the meshcat Python package) and the
scene and animation as meshcat messages (msgpack, base64), decoded in order when the page loads; the
animation starts playing at once and loops. It does not use meshcat's ``Visualizer.static_html()``,
which needs meshcat's server process (listening on all interfaces) and loads the messages with
asynchronous ``fetch`` calls whose order is not guaranteed.

Size: 0.86 MB of viewer code, the scene (0.1-0.4 MB, most of it terrain tiles) and ~1.35 kB per
frame (single-precision floats, three.js's flat track arrays): 30 s at 30 fps is 2.1-2.5 MB.
"""

from __future__ import annotations

import base64
import html as _html
import json
import os
from functools import lru_cache
from pathlib import Path

import umsgpack

from .errors import VizError
from .files import check_output_path, write_atomic
from .replay import DEFAULT_MAX_FRAMES, RecordedAnimation, build_animation
from .runs import open_run
from .scene import CommandRecorder

__all__ = ["export_html", "render_html", "viewer_javascript", "PAGE_CONTENT_SECURITY_POLICY"]

_LOOP_REPETITIONS = 1_000_000

#: The page's own Content-Security-Policy: inline scripts and styles, data:/blob: images, and no
#: network connection of any kind (a replay must not fetch anything).
PAGE_CONTENT_SECURITY_POLICY = ("default-src 'none'; script-src 'unsafe-inline'; "
                                "style-src 'unsafe-inline'; img-src data: blob:; connect-src 'none'")


@lru_cache(maxsize=1)
def viewer_javascript() -> str:
    """meshcat's bundled viewer (``viewer/dist/main.min.js`` of the meshcat package)."""
    import meshcat

    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    text = path.read_text(encoding="utf-8")
    if "</script" in text.lower():  # cannot be inlined in a <script> element as is
        text = text.replace("</script", "<\\/script").replace("</SCRIPT", "<\\/SCRIPT")
    return text


def _compact_tracks(message: dict) -> dict:
    """Rewrite a lowered ``set_animation`` message's tracks from meshcat's per-key form
    (``keys: [{time, value}, ...]``) to three.js's flat form (``times: [...]``, ``values: [...]``),
    which ``THREE.AnimationClip.parse`` reads directly: about 40 % fewer bytes."""
    for animation in message.get("animations", []):
        for track in animation["clip"]["tracks"]:
            keys = track.pop("keys", None)
            if keys is None:
                continue
            track["times"] = [k["time"] for k in keys]
            values = []
            for k in keys:
                v = k["value"]
                values.extend(v if isinstance(v, (list, tuple)) else [v])
            track["values"] = values
    return message


def _encode(command) -> str:
    message = command.lower()
    if message.get("type") == "set_animation":
        message = _compact_tracks(message)
    packed = umsgpack.packb(message, force_float_precision="single")
    return base64.b64encode(packed).decode("ascii")


_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta http-equiv="Content-Security-Policy" content="{csp}">
<title>{title}</title>
<style>
body {{ margin: 0; overflow: hidden; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#atrias-info {{ position: absolute; left: 8px; top: 8px; padding: 4px 8px; color: #fff;
  background: rgba(0, 0, 0, 0.45); font-size: 13px; border-radius: 4px; pointer-events: none;
  white-space: pre; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="atrias-info">{info}</div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var atriasReplay = {replay_json};
(function () {{
  var messages = {messages};
  for (var m = 0; m < messages.length; m++) {{
    var text = atob(messages[m]);
    var bytes = new Uint8Array(text.length);
    for (var i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
    viewer.handle_command_bytearray(bytes);
  }}
  atriasReplay.loaded = true;
  var info = document.getElementById("atrias-info");
  var head = info.textContent;
  function tick() {{
    var a = viewer.animator;
    var t = atriasReplay.t_start + a.time * atriasReplay.speed;
    info.textContent = head + "\\nt = " + t.toFixed(2) + " s" + (a.playing ? "" : " (paused)");
    window.requestAnimationFrame(tick);
  }}
  window.requestAnimationFrame(tick);
}})();
</script>
</body>
</html>
"""


def render_html(recorded: RecordedAnimation, loop: bool = True, title: str | None = None) -> str:
    """The self-contained HTML text of a :class:`~atrias_pin.viz.replay.RecordedAnimation`.

    ``window.atriasReplay`` in the page holds ``t_start`` (s), ``speed``, ``fps``, ``n_frames``,
    ``duration_s`` (playback) and ``loaded``; ``viewer.animator.time`` is the playback time (s).
    """
    recorder = CommandRecorder()
    recorded.scene.build(recorder)
    recorder.set_animation(recorded.animation, play=True,
                           repetitions=_LOOP_REPETITIONS if loop else 1)
    messages = "[" + ",\n".join(json.dumps(_encode(c)) for c in recorder.commands) + "]"
    frames = recorded.frames
    run = recorded.run
    name = title or run.path.name
    speed_text = "real time" if frames.speed == 1 else f"{frames.speed:g}x"
    info = (f"{name}  [{run.status or 'unknown status'}]  "
            f"{frames.time[0]:.2f}-{frames.time[-1]:.2f} s, {speed_text}")
    replay = {"t_start": float(frames.time[0]), "t_end": float(frames.time[-1]),
              "speed": frames.speed, "fps": frames.fps, "n_frames": frames.n_frames,
              "duration_s": frames.duration, "camera": recorded.scene.camera, "loaded": False}
    return _TEMPLATE.format(csp=PAGE_CONTENT_SECURITY_POLICY, title=_html.escape(f"ATRIAS replay: {name}"), info=_html.escape(info),
                            viewer_js=viewer_javascript(), replay_json=json.dumps(replay),
                            messages=messages)


def export_html(run_dir: str | os.PathLike, html_path: str | os.PathLike | None = None,
                fps: float = 30.0, speed: float = 1.0, *, start: float | None = None,
                end: float | None = None, loop: bool = True, camera: str = "follow",
                max_frames: int = DEFAULT_MAX_FRAMES, robot=None, **scene_options) -> Path:
    """Write a self-contained HTML replay of a run directory; returns its path.

    Parameters
    ----------
    run_dir:
        The run directory (``metadata.json``, ``log.parquet``, ``events.parquet``).
    html_path:
        The file to write (default ``<run_dir>/animation.html``).
    fps:
        Frames per second of playback, <= 60; the log is resampled at these frames.
    speed:
        Simulation seconds per playback second (1 real time, 0.25 four times slower).
    start, end:
        Simulation time window (s) to replay (default: the whole run).
    loop:
        Replay in a loop (else stop at the end).
    camera:
        ``"follow"`` (the view travels with the robot) or ``"fixed"`` (whole boom circle).
    scene_options:
        ``grf``, ``virtual_leg``, ``com`` (bools), ``grf_scale`` (m/N): see
        :class:`~atrias_pin.viz.scene.RobotScene`.

    The page needs no server and no network; it autoplays.
    """
    if not isinstance(loop, bool):
        raise VizError(f"loop = {loop!r}: must be True (replay in a loop) or False")
    run = open_run(run_dir)
    out = check_output_path(html_path if html_path is not None else run.path / "animation.html",
                            "html_path")
    recorded = build_animation(run, robot, fps=fps, speed=speed, start=start, end=end,
                               max_frames=max_frames, camera=camera, **scene_options)
    text = render_html(recorded, loop=loop)
    return write_atomic(out, text.encode("utf-8"), "html_path")
