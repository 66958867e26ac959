"""The gait criterion (atrias_pin.logs.gait): `completed` means the robot still runs at the end.

The two cases of issue 24, where the old status said "completed" because the clock ran out:

* a run on +-8 % tiles at 700 N m (seed 1, 20 s) that stumbles in its last second (trunk pitch to
  0.46 rad, one flight phase in the last 1.5 s, virtual leg angle 2.13 rad): the last 2 s of its log
  and its events are stored in tests/data/ (written by the simulator at the commit that added this
  file; `test_the_stored_tiles_case_is_what_the_simulator_writes` re-runs it, marked slow);
* a run onto a 0.5 m step whose clock runs out (2.63 s) as the robot, thrown back by the riser,
  pitches -0.83 rad and moves backwards (simulated here, about 6 s of wall time).

A healthy excerpt (the last 2 s of the main job, flat ground at 300 N m) passes, and edits of it
that break one check each fail on that check.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from atrias_pin.logs import GaitCriterion, LogArgumentError, RunWriter, gait_check, read_run
from atrias_pin.logs.gait import GAIT_CRITERIA, HOPPING_CRITERION, RUNNING_CRITERION, criterion_for

DATA = Path(__file__).parent / "data"


def _stored(name: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    return (pd.read_parquet(DATA / f"{name}.parquet"), pd.read_parquet(DATA / f"{name}.events.parquet"))


@pytest.fixture(scope="module")
def healthy():
    return _stored("gait_flat_300_last2s")


def test_the_healthy_gait_passes(healthy):
    log, events = healthy
    verdict = gait_check(log, events)
    assert verdict.passed and verdict.reason == "", verdict
    assert verdict.n_apexes >= 2
    assert 1.0 < verdict.min_apex_above_ground < 1.1  # m: the main job's apexes sit at 1.05-1.07 m
    assert verdict.max_abs_pitch < 0.1  # rad
    # progress: the integral of com_vx over the window, against com_x (no lap wraps in 1.5 s)
    window = log[log["time"] >= verdict.start]
    assert verdict.progress == pytest.approx(window["com_x"].iloc[-1] - window["com_x"].iloc[0], rel=0.02)
    assert verdict.end == log["time"].iloc[-1] and verdict.end - verdict.start == pytest.approx(1.5)


def test_the_tiles_run_at_700_that_stumbles_at_the_end_fails(healthy):
    log, events = _stored("gait_tiles8pct_700_seed1_last2s")
    assert log["ctrl.alpha"].iloc[-600:].max() > 2.1  # the leg angle of the case (rad)
    verdict = gait_check(log, events)
    assert not verdict.passed
    assert verdict.max_abs_pitch == pytest.approx(0.458, abs=0.01)
    assert "|trunk pitch| up to 0.46 rad (> 0.35 rad)" in verdict.reason
    assert "1 flight phases in the last 1.50 s (< 2)" in verdict.reason


def test_a_run_whose_clock_runs_out_as_it_pitches_back_off_a_step_is_failing(tmp_path, robot):
    """The 0.5 m step: the riser throws the robot back; at 3.15 s its trunk pitches -0.91 rad and
    it moves backwards at 1.4 m/s (the fall rule, 60 deg or hip < 0.5 m, fires at 3.24 s; measured
    with the current midpoint step. With the step before it the fall came at 3.43 s and the run
    lasted 3.2 s, with the contact before that at 2.63 s)."""
    from atrias_pin.sim import simulate

    step = tmp_path / "step.csv"
    step.write_text("x_start,height\n0,0\n2.5,0.5\n")
    result = simulate(robot, "run", str(step), duration=3.15, out_dir=tmp_path / "run")
    run = read_run(result.path)
    assert result.sim_time == pytest.approx(3.15)  # the clock ran out: no fall, no divergence
    assert result.status == run.status == "failing", (result.status, result.reason)
    assert run.status_reason == result.reason
    assert "|trunk pitch| up to 0.9" in result.reason and "(> 0.35 rad)" in result.reason
    assert run.log["torso_pitch"].iloc[-1] < -0.8 and run.log["com_vx"].iloc[-1] < -0.5  # rad, m/s
    check = run.metadata["gait_check"]
    assert check["judged"] and not check["passed"] and check["criterion"] == RUNNING_CRITERION.to_dict()
    assert check["max_abs_pitch_rad"] > 0.8


@pytest.mark.parametrize("edit, fragment", [
    (lambda log: log.assign(torso_pitch=log["torso_pitch"] + 0.5), "trunk pitch"),
    (lambda log: log.assign(com_z=log["com_z"] - 0.3), "apex 0.7"),
    (lambda log: log.assign(com_vx=-log["com_vx"]), "forward travel -"),
    (lambda log: log.assign(com_vx=0.1 * log["com_vx"]), "forward travel +0.2"),
])
def test_each_check_fails_on_its_own(healthy, edit, fragment):
    log, events = healthy
    verdict = gait_check(edit(log), events)
    assert not verdict.passed and fragment in verdict.reason, verdict.reason
    assert verdict.reason.count(";") == 0  # only the broken check is named


def test_no_flight_phase_fails(healthy):
    log, _ = healthy
    grounded = log.assign(**{"contact.left": "stick", "contact.right": "stick"})
    verdict = gait_check(grounded, None)
    assert not verdict.passed and "0 flight phases" in verdict.reason


def test_hopping_needs_no_forward_travel(healthy):
    log, events = healthy
    in_place = log.assign(com_vx=0.0 * log["com_vx"])
    assert "forward travel" in gait_check(in_place, events).reason
    assert gait_check(in_place, events, HOPPING_CRITERION).passed
    assert GAIT_CRITERIA == {"run": RUNNING_CRITERION, "hop": HOPPING_CRITERION}


def test_which_runs_are_judged():
    assert criterion_for({"controller": "running", "controller_mode": "run"}) is RUNNING_CRITERION
    assert criterion_for({"controller_mode": "hop"}) is HOPPING_CRITERION
    assert criterion_for({"controller_mode": "stand"}) is None
    assert criterion_for({"run_options": {"controller": "run"}}) is RUNNING_CRITERION
    assert criterion_for({"sweep_inputs": {"controller": "stand"}}) is None
    assert criterion_for({"controller": "external"}) is None  # a writer outside the simulator
    assert criterion_for({"controller_mode": "run", "gait_criterion": False}) is None
    custom = criterion_for({"gait_criterion": {"window": 3.0, "min_progress": None}})
    assert custom == GaitCriterion(window=3.0, min_progress=None)
    with pytest.raises(LogArgumentError, match=r"unknown keys \['widow'\]"):
        criterion_for({"gait_criterion": {"widow": 3.0}})
    for bad in ({"window": 0.0}, {"max_abs_pitch": float("nan")}, {"min_apexes": 1.5},
                {"min_progress": "far"}):
        with pytest.raises(LogArgumentError, match=list(bad)[0]):
            GaitCriterion(**bad)


def test_the_writer_closes_a_failing_gait_failing_and_records_the_verdict(tmp_path, healthy):
    log, events = healthy
    for name, pitch_offset, status in (("good", 0.0, "completed"), ("bad", 0.5, "failing")):
        with RunWriter(tmp_path / name, metadata={"controller_mode": "run"}) as writer:
            frame = log.assign(torso_pitch=log["torso_pitch"] + pitch_offset)
            writer.append_many({c: frame[c].to_numpy() for c in frame.columns})
            for e in events.itertuples(index=False):
                writer.event(e.time, e.event, e.side, com_x=e.com_x, com_z=e.com_z, com_vx=e.com_vx,
                             com_vz=e.com_vz)
        assert writer.status == status
        run = read_run(tmp_path / name)
        assert run.status == status and run.metadata["gait_check"]["passed"] == (status == "completed")
        json.dumps(run.metadata["gait_check"], allow_nan=False)  # strict JSON
    assert read_run(tmp_path / "bad").status_reason.startswith("gait criterion failed over t = ")
    # a log shorter than the window is not judged
    with RunWriter(tmp_path / "short", metadata={"controller_mode": "run"}) as writer:
        writer.append({"time": 0.0, "com_z": 1.0, "com_vx": 0.0, "torso_pitch": 2.0})
        writer.append({"time": 0.2, "com_z": 1.0, "com_vx": 0.0, "torso_pitch": 2.0})
    short = read_run(tmp_path / "short")
    assert short.status == "completed" and not short.metadata["gait_check"]["judged"]
    assert "spans 0.200 s, less than the criterion's window (1.5 s)" in short.metadata["gait_check"]["why"]
    # a writer without a gait to judge (no controller mode) keeps "completed"
    with RunWriter(tmp_path / "plain", metadata={}) as writer:
        writer.append({"time": 0.0, "torso_pitch": 2.0})
    assert read_run(tmp_path / "plain").status == "completed"


@pytest.mark.slow
def test_the_stored_tiles_case_is_what_the_simulator_writes(tmp_path, robot):
    """Re-run the stored case (46 s of wall time): the status and the stored excerpt agree with
    the simulator of this checkout, or the excerpt must be regenerated (the terrain or the
    controller changed)."""
    from atrias_pin.resolve import build_run, normalise_run_options
    from atrias_pin.sim import simulate

    options, _ = normalise_run_options({"controller": "run", "terrain": "tiles", "amplitude": 0.08,
                                        "torque_limit": "upgrade-700", "duration": 20.0, "seed": 1})
    setup = build_run(options, normalised=True)
    result = simulate(setup.robot, setup.controller, setup.terrain, duration=setup.duration,
                      seed=setup.seed, out_dir=tmp_path / "run", params=setup.sim_params,
                      actuators=setup.actuators, initial_configuration=setup.initial_configuration,
                      initial_velocity=setup.initial_velocity)
    stored, _ = _stored("gait_tiles8pct_700_seed1_last2s")
    log = read_run(result.path).log
    tail = log[log["time"] >= stored["time"].iloc[0] - 1e-9].reset_index(drop=True)
    np.testing.assert_allclose(tail["torso_pitch"].to_numpy(), stored["torso_pitch"].to_numpy(), atol=1e-6)
    assert result.status == "failing"
