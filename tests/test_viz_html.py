"""Self-contained HTML export: one file, meshcat's JS inside, no network, an autoplaying animation."""

import base64
import json
import re

import numpy as np
import pytest
import umsgpack

from atrias_pin.viz.errors import NotARunError, OutputPathError, RunNotFoundError
from atrias_pin.viz.html import export_html, viewer_javascript
from atrias_pin.viz.runs import open_run
from atrias_pin.viz.synthetic import write_synthetic_run

TILES = {"kind": "tiles", "tile_length": 0.5, "heights": [0.0, 0.04, -0.03, 0.06] * 20, "x0": 0.5}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, robot):
    return write_synthetic_run(tmp_path_factory.mktemp("viz_html") / "run", robot, duration=2.0,
                               rate=250.0, terrain=TILES)


def _messages(text):
    block = re.search(r"var messages = (\[.*?\]);", text, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(m)) for m in json.loads(block)]


def _replay_info(text):
    return json.loads(re.search(r"var atriasReplay = (\{.*?\});", text).group(1))


def test_export_writes_one_offline_file_with_the_viewer_inside(run_dir, tmp_path):
    path = export_html(run_dir, tmp_path / "replay.html", fps=30, speed=1.0)
    assert path == tmp_path / "replay.html" and sorted(p.name for p in tmp_path.iterdir()) == ["replay.html"]
    text = path.read_text(encoding="utf-8")
    assert viewer_javascript()[:2000] in text and viewer_javascript()[-2000:] in text
    # nothing is loaded from elsewhere: no script/link/img sources, no URL but XML namespaces
    assert not re.search(r"<(script|link|img|iframe)[^>]*\s(src|href)\s*=", text, re.I)
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", text))
    assert urls <= {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg"}, urls
    assert "connect-src 'none'" in text  # the page's CSP forbids any connection
    assert "fetch(" not in text[text.index("var viewer = new MeshCat.Viewer"):]


def test_the_page_holds_the_scene_and_an_autoplaying_animation(run_dir, robot, tmp_path):
    text = export_html(run_dir, tmp_path / "a.html", fps=20, speed=0.5).read_text()
    messages = _messages(text)
    objects = {m["path"] for m in messages if m["type"] == "set_object"}
    for g in robot.visual_model.geometryObjects:
        assert f"/meshcat/world/robot/{robot.model.names[g.parentJoint]}/{g.name}" in objects
    # the tiles within half a boom circle of the travelled arc (0 .. 4 m here) are drawn
    yaw = open_run(run_dir).log["q.boom_yaw"]
    reach = (yaw.max() * robot.travel_radius + np.pi * robot.travel_radius,
             yaw.min() * robot.travel_radius - np.pi * robot.travel_radius)
    starts = TILES["x0"] + TILES["tile_length"] * np.arange(len(TILES["heights"]))
    near = np.sum((starts < reach[0]) & (starts + TILES["tile_length"] > reach[1]))
    assert 0 < near < len(TILES["heights"])
    tiles = {p.split("/")[4] for p in objects if p.startswith("/meshcat/world/terrain/tile_")}
    assert len(tiles) == near
    animation = [m for m in messages if m["type"] == "set_animation"]
    assert len(animation) == 1 and messages[-1]["type"] == "set_animation"  # after the objects
    assert animation[0]["options"]["play"] is True
    assert animation[0]["options"]["repetitions"] > 1000  # loops
    info = _replay_info(text)
    assert info["n_frames"] == 81 and info["speed"] == 0.5 and info["duration_s"] == pytest.approx(4.0)
    clips = {a["path"]: a["clip"] for a in animation[0]["animations"]}
    torso = clips["/meshcat/world/robot/torso_pitch"]
    assert torso["fps"] == 20
    track = next(t for t in torso["tracks"] if t["name"] == ".position")
    assert track["times"] == list(range(81)) and len(track["values"]) == 3 * 81


def test_size_of_a_30_s_run(robot, tmp_path):
    run = write_synthetic_run(tmp_path / "long", robot, duration=30.0, rate=200.0, terrain=TILES)
    path = export_html(run, fps=30)
    assert path == run / "animation.html"
    size = path.stat().st_size
    assert _replay_info(path.read_text())["n_frames"] == 901
    assert len(viewer_javascript()) < size < 3.5e6, f"{size / 1e6:.2f} MB"
    slower = export_html(run, tmp_path / "15fps.html", fps=15).stat().st_size
    assert slower < size - 0.3e6  # fewer frames, smaller file


def test_export_errors_name_the_path(run_dir, tmp_path):
    with pytest.raises(RunNotFoundError, match="does not exist"):
        export_html(tmp_path / "nope", tmp_path / "x.html")
    with pytest.raises(NotARunError, match="no metadata.json"):
        export_html(tmp_path, tmp_path / "x.html")
    blocker = tmp_path / "file"
    blocker.write_text("a regular file")
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        export_html(run_dir, blocker / "x.html")
    with pytest.raises(OutputPathError, match="does not exist"):
        export_html(run_dir, tmp_path / "no" / "dir" / "x.html")
