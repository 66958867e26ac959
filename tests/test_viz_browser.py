"""The replay in a real browser (headless Chromium): the robot is drawn and the animation plays.

Needs Debian's ``chromium`` (``apt-get install -y chromium``); skipped without /usr/bin/chromium.
"""

import os

import numpy as np
import pytest

from atrias_pin.viz.browser import CHROMIUM, capture_replay
from atrias_pin.viz.html import export_html
from atrias_pin.viz.server import start_server
from atrias_pin.viz.synthetic import write_synthetic_run

pytestmark = pytest.mark.skipif(not os.access(CHROMIUM, os.X_OK),
                                reason=f"{CHROMIUM} not installed (apt-get install -y chromium)")

TILES = {"kind": "tiles", "tile_length": 0.5, "heights": [0.0, 0.05, -0.04, 0.03] * 10, "x0": 0.5}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, robot):
    return write_synthetic_run(tmp_path_factory.mktemp("viz_browser") / "run", robot,
                               duration=6.0, rate=200.0, terrain=TILES)


def _check(capture):
    assert capture.replay["loaded"] and capture.console == [], capture.console
    # the animation plays by itself, and about a second of it passed between the shots
    assert capture.playing == (True, True)
    assert 0.7 < capture.times[1] - capture.times[0] < 3.0, capture.times
    # the robot is drawn: hiding it changes many pixels (not a blank canvas)
    robot = capture.robot_mask()
    assert robot.sum() > 2000, robot.sum()
    assert capture.still.std() > 10  # not one flat colour
    # it moves: within the robot's region (its bounding box, padded) the two shots differ
    rows, cols = np.nonzero(robot)
    r0, r1 = max(rows.min() - 20, 0), rows.max() + 20
    c0, c1 = max(cols.min() - 20, 0), cols.max() + 20
    moved = capture.moved_mask()[r0:r1, c0:c1]
    assert moved.sum() > 500, moved.sum()
    # no network from the page: its Content-Security-Policy refuses a fetch
    result, messages = capture.network_probe
    assert result.startswith("refused"), result
    assert any("Content Security Policy" in m for m in messages), messages


def test_exported_html_plays_in_chromium(run_dir, tmp_path):
    page = export_html(run_dir, tmp_path / "replay.html", fps=30, speed=1.0)
    capture = capture_replay(page.resolve().as_uri(), interval_s=1.0)
    _check(capture)
    assert capture.replay["n_frames"] == 181


def test_served_replay_plays_in_chromium(run_dir):
    with start_server(run_dir, "127.0.0.1", 0, fps=30, speed=0.5) as server:
        capture = capture_replay(server.url, interval_s=1.0)
    _check(capture)
    assert capture.replay["speed"] == 0.5
