"""The composed running controller: its interface, and hopping in closed loop on the SEA plant
with the contact detection checked against the plant's true contacts."""

import numpy as np
import pandas as pd
import pytest

from atrias_pin.control.running import RunningController
from atrias_pin.interface import ACTUATORS, Command, Controller, Measurement
from atrias_pin.model import independent_coordinates, standing_configuration
from atrias_pin.sim import FlatTerrain, make_actuators, simulate


def _single_leg_start(robot):
    """Standing on the left leg under the COM (L = 0.9 m), the right leg retracted to 0.7 m."""
    return standing_configuration(robot, leg_length=0.9, swing_leg_length=0.7,
                                  leg_angles={"left": np.pi + 0.02, "right": np.pi})


def test_protocol_and_signals(robot):
    """It is a Controller; one tick gives a finite command and the signals the brief lists: per leg
    phase, role and estimated GRF; E, dE, k, alpha, alpha*, GRF*, tau* and tau_meas per SEA."""
    c = RunningController(robot, mode="hop")
    assert isinstance(c, Controller)
    qi = independent_coordinates(robot, _single_leg_start(robot))
    ind = robot.independent_joints
    qi[ind.index("left_motor_front")] += 0.03  # springs deflected: ~130 N m each, F_l ~ 600 N
    qi[ind.index("left_motor_back")] -= 0.03
    c.reset(Measurement(0.0, qi))
    cmd = c.step(Measurement(0.001, qi))
    assert isinstance(cmd, Command) and np.all(np.isfinite(cmd.torques))
    s = c.signals()
    for key in ["energy", "energy_error", "stiffness", "alpha", "alpha_star", "grf_target.x",
                "grf_target.y", "left.phase", "left.role", "left.grf_est.y", "right.phase",
                "right.role"] + [f"{a}.{k}" for a in ACTUATORS[:4] for k in ("tau_star", "tau_meas")]:
        assert key in s, key
    assert s["left.role"] == 1.0 and s["right.role"] == 0.0 and s["left.phase"] == 2.0  # locked
    with pytest.raises(ValueError, match="mode"):
        RunningController(robot, mode="fly")


@pytest.fixture(scope="module")
def hop_run(robot, tmp_path_factory):
    """2.5 s of ``hop`` on the SEA plant with the paper's 300 N m limit, from single-leg standing."""
    out = tmp_path_factory.mktemp("hop") / "run"
    ctrl = RunningController(robot, mode="hop", actuators="sea", torque_limit=300.0)
    r = simulate(robot, ctrl, FlatTerrain(), duration=2.5, actuators=make_actuators(robot, "sea", "paper-300"),
                 out_dir=out, initial_configuration=_single_leg_start(robot))
    return r, pd.read_parquet(out / "log.parquet"), pd.read_parquet(out / "events.parquet")


def test_hops_on_the_sea_plant(hop_run):
    """From standing, the energy regulation of eq. (2) pumps the robot into hopping: the run does not
    fall, there are at least three flight apexes above 1.03 m (the hop target is 1.091 m; we see
    ~1.07), the legs alternate (both are primary at some time) and the trunk stays within 10 deg.
    Measured over 10 s (not asserted here): 15 apexes, 1.069 +- 0.010 m, speed -0.01 +- 0.09 m/s,
    |pitch| < 2.6 deg."""
    r, log, events = hop_run
    assert r.status == "completed", r.reason
    apex = events[events.event == "apex"]
    assert (apex.com_z > 1.03).sum() >= 3, apex
    assert set(log["ctrl.primary"].unique()) == {0.0, 1.0}
    assert np.degrees(log.torso_pitch.abs().max()) < 10.0


def test_contact_detection_against_the_plant(hop_run):
    """Every touchdown the controller detects (flight -> touchdown) follows a true touchdown of that
    foot by 0-40 ms (the 95 Hz GRF filter and the 0.2 W threshold; measured 5-12 ms after the first),
    and every take-off it detects precedes a true take-off by 0-40 ms (it fires when the estimated
    load drops below 0.2 W = 118 N: measured 17-22 ms early)."""
    r, log, events = hop_run
    t = log.time.values
    n_checked = 0
    for side in ("left", "right"):
        ph = log[f"ctrl.{side}.phase"].values
        td = t[1:][(ph[:-1] == 0) & (ph[1:] == 1)]
        to = t[1:][(ph[:-1] != 5) & (ph[1:] == 5)]
        true_td = events[(events.side == side) & (events.event == "touchdown")].time.values
        true_to = events[(events.side == side) & (events.event == "takeoff")].time.values
        for x in td[td > 0.1]:
            before = true_td[true_td <= x + 1e-9]
            assert len(before) and 0.0 <= x - before.max() <= 0.040, (side, x)
            n_checked += 1
        for x in to:
            after = true_to[true_to >= x - 1e-9]
            assert len(after) and 0.0 <= after.min() - x <= 0.040, (side, x)
            n_checked += 1
    assert n_checked >= 6
