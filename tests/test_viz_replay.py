"""Replay: resampling the log at animation frames, and the meshcat animation built from them."""

import sys

import numpy as np
import pandas as pd
import pytest

from atrias_pin.viz.errors import LogContentError, VizError
from atrias_pin.viz.replay import build_animation, log_configurations, sample_frames
from atrias_pin.viz.runs import open_run
from atrias_pin.viz.synthetic import write_synthetic_run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, robot):
    return write_synthetic_run(tmp_path_factory.mktemp("viz_replay") / "run", robot,
                               duration=2.0, rate=500.0)


def _q_columns(robot):
    return [f"q.{robot.model.names[j]}" for j in range(1, robot.model.njoints)]


def test_frames_are_the_log_at_frame_times(robot, run_dir):
    log = open_run(run_dir).log
    frames = sample_frames(log, robot, fps=25, speed=1.0)  # 40 ms: every 20th tick
    assert frames.n_frames == 51
    np.testing.assert_allclose(np.diff(frames.time), 0.04)
    ticks = log.iloc[::20].reset_index(drop=True)
    for name, column in zip([c[2:] for c in _q_columns(robot)], _q_columns(robot)):
        np.testing.assert_allclose(frames.q[:, robot.q_index[name]], ticks[column], atol=1e-12)
    np.testing.assert_allclose(frames.grf["left"][:, 1], ticks["grf.left.z"], atol=1e-9)
    assert list(frames.contact["right"]) == list(ticks["contact.right"])
    assert frames.duration == pytest.approx(2.0)


def test_slowed_playback_has_more_frames_between_the_same_ticks(robot, run_dir):
    log = open_run(run_dir).log
    slow = sample_frames(log, robot, fps=30, speed=0.25)
    assert slow.n_frames == 241  # 2 s of run, 8 s of playback at 30 fps
    assert slow.duration == pytest.approx(8.0)
    np.testing.assert_allclose(np.diff(slow.time), 0.25 / 30)
    # in-between frames are linear interpolations of the neighbouring ticks
    t = log["time"].to_numpy()
    yaw = log["q.boom_yaw"].to_numpy()
    np.testing.assert_allclose(slow.q[:, robot.q_index["boom_yaw"]], np.interp(slow.time, t, yaw))
    window = sample_frames(log, robot, fps=10, speed=1.0, start=0.5, end=1.0)
    np.testing.assert_allclose(window.time, np.linspace(0.5, 1.0, 6))


def test_playback_arguments_are_checked(robot, run_dir):
    log = open_run(run_dir).log
    with pytest.raises(VizError, match=r"fps = 120.*\(0, 60\]"):
        sample_frames(log, robot, fps=120)
    with pytest.raises(VizError, match="speed = 0"):
        sample_frames(log, robot, speed=0)
    with pytest.raises(VizError, match="needs 601 frames, more than max_frames = 100"):
        sample_frames(log, robot, fps=30, speed=0.1, max_frames=100)
    with pytest.raises(VizError, match="outside the log's time span"):
        sample_frames(log, robot, start=5.0)


def test_independent_columns_are_enough(robot, run_dir):
    log = open_run(run_dir).log
    full_t, full_q = log_configurations(log, robot)
    reduced = log.drop(columns=["q.left_lower_leg", "q.right_four_bar"])
    t, q = log_configurations(reduced, robot)
    np.testing.assert_allclose(q, full_q, atol=1e-12)
    with pytest.raises(LogContentError, match=r"q\.torso_pitch"):
        log_configurations(reduced.drop(columns=["q.torso_pitch"]), robot)


def test_animation_clips_hold_one_key_per_frame(robot, run_dir):
    recorded = build_animation(run_dir, robot, fps=20, speed=0.5)
    frames = recorded.frames
    clips = {path.lower(): clip for path, clip in recorded.animation.clips.items()}
    torso = clips["/meshcat/world/robot/torso_pitch"]
    assert torso.fps == 20
    position = torso.tracks["position"]
    assert position.frames == list(range(frames.n_frames))
    k = frames.n_frames // 2
    expected = recorded.scene.pose(frames.q[k]).nodes["world/robot/torso_pitch"]
    np.testing.assert_allclose(position.values[k], expected.position)
    np.testing.assert_allclose(torso.tracks["quaternion"].values[k], expected.quaternion)
    # arrows and virtual legs change length: they carry a scale track
    assert len(clips["/meshcat/world/grf/left"].tracks["scale"].values) == frames.n_frames
    assert "/meshcat/world" in clips  # follow camera
    lengths = np.array(clips["/meshcat/world/grf/left"].tracks["scale"].values)[:, 2]
    stance = frames.contact["left"] != "none"
    assert stance.any() and (~stance).any()
    expected = np.maximum(5e-4 * np.hypot(*frames.grf["left"][stance].T), 1e-4)
    np.testing.assert_allclose(lengths[stance], expected, rtol=1e-9)
    assert np.all(lengths[~stance] < 1e-3)


def test_fallback_reader_reads_the_same_run(run_dir, monkeypatch):
    reference = open_run(run_dir)
    monkeypatch.setitem(sys.modules, "atrias_pin.logs", None)  # as if the logs layer were absent
    fallback = open_run(run_dir)
    pd.testing.assert_frame_equal(fallback.log, reference.log)
    pd.testing.assert_frame_equal(fallback.events.reset_index(drop=True),
                                  reference.events.reset_index(drop=True))
    assert fallback.metadata["status"] == reference.metadata["status"] == "completed"


def test_an_empty_log_is_a_named_error(robot):
    empty = pd.DataFrame({"time": pd.Series(dtype=float)}
                         | {f"q.{n}": pd.Series(dtype=float) for n in robot.model.names[1:]})
    with pytest.raises(LogContentError, match="no rows"):
        log_configurations(empty, robot)
