"""The step-by-step Simulator: it reproduces simulate() exactly, its state vector determines the
future exactly, reset and recording behave, and bad inputs raise named errors.

Tolerance: exact equality everywhere (assert_frame_equal with check_exact=True, since pandas' default
compares floats to rtol 1e-5; np.array_equal for states). Both sides run the same float operations
in the same order in the same process, so any difference, even one ulp, is a real change of the
trajectory (a missed state entry, an extra noise draw, a different tick schedule), not round-off.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from atrias_pin import errors
from atrias_pin.interface import ACTUATORS, ENCODER_CHANNELS, Command, CommandError
from atrias_pin.model import full_configuration, independent_coordinates, standing_configuration
from atrias_pin.resolve import UnknownNameError, resolve_controller
from atrias_pin.sim import (CONTACT_MODE_CODES, SimulationFinishedError, SimulationInputError,
                            SimulationTypeError, Simulator, SimulatorStateError, StepResult,
                            load_sim_params, simulate)

PARAMS = load_sim_params()
#: metadata.json keys that hold wall-clock or process facts (they differ between two runs)
WALL_KEYS = {"created_utc", "finished_utc", "last_flush_utc", "wall_time_s", "pid"}


class Zero:
    name = "zero"

    def reset(self, m):
        pass

    def step(self, m):
        return Command()

    def signals(self):
        return {}


class NaNAfter:
    """Standing, then a non-finite command at 0.05 s: the plant diverges."""

    name = "nan-after"

    def __init__(self, robot, params, actuators):
        self.inner = resolve_controller("stand", robot, params, actuators)

    def reset(self, m):
        self.inner.reset(m)

    def step(self, m):
        return Command(np.full(len(ACTUATORS), np.nan)) if m.time >= 0.05 else self.inner.step(m)

    def signals(self):
        return self.inner.signals()


def _hand_loop(robot, make_controller, out_dir, **options):
    """What a user writes: a Simulator, their own loop, a run directory."""
    metadata = options.pop("metadata", {})
    sim = Simulator(robot, options.pop("terrain"), **options)
    controller = make_controller(sim)
    energies = {}
    with sim:
        meta = {**metadata, "controller": controller.name}
        if getattr(controller, "backend", None) is not None:  # as simulate() records it
            meta["controller_backend"] = controller.backend
        if isinstance(getattr(controller, "mode", None), str):  # as simulate() records it
            meta["controller_mode"] = controller.mode
        sim.record(out_dir, metadata=meta)
        controller.reset(sim.measurement())
        while not sim.done:
            result = sim.step(controller.step(sim.measurement()), signals=controller.signals)
            assert isinstance(result, StepResult) and result.time == sim.time and result.tick == sim.tick
            energies[sim.time] = sim.energy()
    return sim, energies


def _controller(name):
    if name == "nan":
        return lambda sim: NaNAfter(sim.robot, sim.params, sim.actuators)
    return lambda sim: resolve_controller(name, sim.robot, sim.params, sim.actuators)


CASES = {
    # hopping on flat ground: flight phases, touchdowns, take-offs, apexes, controller signals
    "hop-flat-sea": dict(controller="hop", terrain="flat", duration=1.0, seed=1, start="drop"),
    # standing on random tiles with ideal sources (the other actuator model, tiles from the seed)
    "stand-tiles-ideal": dict(controller="stand", terrain="tiles", duration=0.3, seed=7,
                              actuators="ideal", amplitude=0.1),
    # a fall: the hip check at tick 10
    "fell": dict(controller="stand", terrain="flat", duration=1.0, seed=0,
                 params=PARAMS.with_step(fall_height=0.95)),
    # a non-finite command: diverged, the tick's row not written
    "diverged": dict(controller="nan", terrain="flat", duration=0.3, seed=2),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_hand_loop_reproduces_simulate_exactly(robot, tmp_path, case):
    opts = dict(CASES[case])
    name = opts.pop("controller")
    ctrl = _controller(name)
    if name == "nan":
        sim0 = Simulator(robot, "flat")
        controller = NaNAfter(robot, sim0.params, sim0.actuators)
    else:
        controller = name
    res = simulate(robot, controller, out_dir=tmp_path / "simulate", metadata={"scenario": case}, **opts)
    sim, energies = _hand_loop(robot, ctrl, tmp_path / "hand", metadata={"scenario": case}, **opts)
    assert (sim.status, sim.reason, sim.time) == (res.status, res.reason, res.sim_time)
    a, b = tmp_path / "simulate", tmp_path / "hand"
    la, lb = pd.read_parquet(a / "log.parquet"), pd.read_parquet(b / "log.parquet")
    assert len(la) > 5 and "energy.mechanical" in la and "q.left_thigh_front" in la
    pd.testing.assert_frame_equal(la, lb, check_exact=True)
    pd.testing.assert_frame_equal(pd.read_parquet(a / "events.parquet"), pd.read_parquet(b / "events.parquet"),
                                  check_exact=True)
    ma, mb = (json.loads((d / "metadata.json").read_text()) for d in (a, b))
    assert [k for k in ma if k not in WALL_KEYS] == [k for k in mb if k not in WALL_KEYS]
    assert {k: v for k, v in ma.items() if k not in WALL_KEYS} == {k: v for k, v in mb.items() if k not in WALL_KEYS}
    assert ma["status"] == res.status and ma["controller"] == mb["controller"] != "external"
    # the API's energy() is the log's energy column
    logged = dict(zip(lb["time"], lb["energy.mechanical"]))
    assert all(energies[t] == e for t, e in logged.items())
    if case == "hop-flat-sea":
        assert {c for c in la if c.startswith("ctrl.")} and res.status == "completed"
        assert {"touchdown", "takeoff", "apex"} <= set(pd.read_parquet(a / "events.parquet")["event"])
    if case == "diverged":
        assert res.status == "diverged" and "not finite" in res.reason
    if case == "fell":
        assert res.status == "fell" and "hip" in res.reason


def test_the_comparison_sees_the_noise(robot, tmp_path):
    """The same loop with another seed gives another log: the exact comparison above is sensitive
    to the sensor noise draws (and so to an extra or missing draw)."""
    opts = dict(terrain="flat", duration=0.1)
    _hand_loop(robot, _controller("stand"), tmp_path / "a", seed=1, **opts)
    _hand_loop(robot, _controller("stand"), tmp_path / "b", seed=2, **opts)
    la, lb = (pd.read_parquet(tmp_path / d / "log.parquet") for d in ("a", "b"))
    assert not la.equals(lb)
    assert la["tau.left_front"].ne(lb["tau.left_front"]).any()


# --------------------------------------------------------------------------- state

def test_state_layout(robot):
    for actuators, n in (("sea", 70), ("ideal", 46)):
        sim = Simulator(robot, actuators=actuators)
        names, units, x = sim.state_names, sim.state_units, sim.state
        assert len(names) == len(units) == len(x) == n and len(set(names)) == n
        assert names[0] == "time" and units[0] == "s"
        joints = robot.independent_joints
        assert names[1:14] == tuple(f"q.{j}" for j in joints) and set(units[1:14]) == {"rad"}
        assert names[14:27] == tuple(f"v.{j}" for j in joints) and set(units[14:27]) == {"rad/s"}
        assert names[27:40] == tuple(f"a_prev.{j}" for j in joints) and set(units[27:40]) == {"rad/s^2"}
        assert names[40:46] == ("contact.left.mode", "contact.left.anchor_x", "contact.left.anchor_y",
                                "contact.right.mode", "contact.right.anchor_x", "contact.right.anchor_y")
        assert set(units) <= {"s", "rad", "rad/s", "rad/s^2", "code", "m", "A", "V", "N m"}
        q0 = standing_configuration(robot)
        np.testing.assert_array_equal(x[1:14], independent_coordinates(robot, q0))
        assert x[0] == 0.0 and np.all(x[14:40] == 0.0)  # at rest, and no step taken yet
        assert x[40] == CONTACT_MODE_CODES["none"] and math.isnan(x[41])
        x[1] = 99.0  # a copy: changing it changes nothing
        assert sim.state[1] != 99.0
    assert sim.state_names[-1] == "contact.right.anchor_y"  # ideal sources: no actuator state
    sea = Simulator(robot)
    assert "actuator.current.left_front" in sea.state_names
    assert sea.state_units[sea.state_names.index("actuator.current.left_front")] == "A"
    assert sea.state_units[sea.state_names.index("actuator.voltage.right_abduction")] == "V"


def _drive(sim, commands):
    """Step through ``commands``; the states after each tick and the measurements before it."""
    states, meas = [], []
    for c in commands:
        meas.append(sim.measurement().positions)
        sim.step(c)
        states.append(sim.state)
    return np.array(states), np.array(meas)


@pytest.fixture(scope="module")
def hop_run(robot):
    """A hopping simulator at 0.35 s (a foot in stick, currents flowing), its state and noise
    state, and the commands its controller gives over the next 0.25 s with those states."""
    sim = Simulator(robot, "flat", seed=4)
    ctrl = resolve_controller("hop", robot, sim.params, sim.actuators)
    ctrl.reset(sim.measurement())
    for _ in range(350):
        sim.step(ctrl.step(sim.measurement()))
    saved, rng_state = sim.state, sim.rng.bit_generator.state
    commands, states, meas = [], [], []
    for _ in range(250):
        m = sim.measurement()
        commands.append(ctrl.step(m))
        meas.append(m.positions)
        sim.step(commands[-1])
        states.append(sim.state)
    assert sim.status == "running"
    return sim, saved, rng_state, commands, np.array(states), np.array(meas)


def test_the_saved_state_exercises_contacts_and_actuators(hop_run):
    sim, saved, _, _, states, _ = hop_run
    names = sim.state_names
    modes = {n: saved[names.index(f"contact.{n}.mode")] for n in ("left", "right")}
    assert CONTACT_MODE_CODES["stick"] in modes.values()  # an anchor to restore
    currents = saved[[i for i, n in enumerate(names) if n.startswith("actuator.current.")]]
    assert np.abs(currents).max() > 0.1  # the currents matter (motor inductance)
    # the continuation goes through a contact change (take-off or touchdown)
    mode_cols = [names.index("contact.left.mode"), names.index("contact.right.mode")]
    assert len({tuple(r) for r in states[:, mode_cols]}) > 1


def test_set_state_in_a_new_simulator_gives_the_identical_continuation(robot, hop_run):
    sim, saved, rng_state, commands, states, meas = hop_run
    fresh = Simulator(robot, "flat", seed=99)  # nothing shared with the first one
    fresh.set_state(saved)
    fresh.rng.bit_generator.state = rng_state
    assert fresh.tick == 350 and fresh.time == saved[0] and fresh.status == "running"
    np.testing.assert_array_equal(fresh.state, saved)
    got_states, got_meas = _drive(fresh, commands)
    np.testing.assert_array_equal(got_states, states)  # NaN anchors compare equal
    np.testing.assert_array_equal(got_meas, meas)
    # rewinding the first simulator works the same way
    sim2 = Simulator(robot, "flat", seed=4)
    sim2.set_state(states[-1])
    sim2.set_state(saved)
    np.testing.assert_array_equal(_drive(sim2, commands)[0], states)


@pytest.mark.parametrize("entry", ["actuator.current.left_front", "actuator.current.right_abduction",
                                   "stance.anchor_x", "stance.anchor_y", "v.boom_yaw", "q.left_motor_back",
                                   "a_prev.left_thigh_front"])
def test_every_part_of_the_state_matters(robot, hop_run, entry):
    """Restoring a state with one entry changed by 1e-3 (its unit) gives another continuation: the
    identity above would catch a layout that dropped the currents, the stance foot's stiction
    anchor, the velocities, the motor angles or the midpoint scheme's predictor (the last step's
    acceleration, which sets the Coriolis forces' velocity of the next step)."""
    sim, saved, _, commands, states, _ = hop_run
    x = saved.copy()
    if entry.startswith("stance."):
        stance = [s for s in ("left", "right")
                  if x[sim.state_names.index(f"contact.{s}.mode")] == CONTACT_MODE_CODES["stick"]][0]
        entry = entry.replace("stance", f"contact.{stance}")
    i = sim.state_names.index(entry)
    assert math.isfinite(x[i])
    x[i] += 1e-3
    other = Simulator(robot, "flat")
    other.set_state(x)
    got, _ = _drive(other, commands[:100])
    assert not np.array_equal(got, states[:100])


def test_reset_replays_the_noise_and_a_new_seed_changes_it(robot):
    sim = Simulator(robot, "flat", seed=5)
    x0 = sim.state
    first = [sim.measurement().positions for _ in range(3)]
    for _ in range(20):
        sim.step(Command())
    assert sim.tick == 20 and sim.time == pytest.approx(0.02)
    sim.reset()
    np.testing.assert_array_equal(sim.state, x0)
    assert sim.tick == 0 and sim.status == "running" and sim.seed == 5
    np.testing.assert_array_equal([sim.measurement().positions for _ in range(3)], first)
    sim.reset(seed=6)
    assert sim.seed == 6
    assert not np.array_equal(sim.measurement().positions, first[0])
    noise = sim.measurement().positions - sim.state[1:14][[robot.independent_joints.index(c)
                                                            for c in ENCODER_CHANNELS]]
    assert 0 < np.abs(noise).max() < 10 * PARAMS.sensors.noise_std


def test_duration_done_and_close_status(robot, tmp_path):
    sim = Simulator(robot, duration=0.005)
    results = [sim.step(Command()) for _ in range(5)]
    assert [r.status for r in results] == ["running"] * 4 + ["completed"] and results[-1].done
    assert sim.done and sim.status == "completed"
    with pytest.raises(SimulationFinishedError, match=r"step\(\): the simulation is over \(status 'completed'"):
        sim.step(Command())
    sim.reset()
    assert not sim.done
    # no duration: the user stops; close() then records "completed"
    free = Simulator(robot, out_dir=tmp_path / "free")
    for _ in range(12):
        free.step([0.0] * 6)  # a plain list of 6 torques is a command too
    assert free.recording and free.close() == tmp_path / "free" and not free.recording
    assert free.close() == tmp_path / "free"  # twice: nothing
    meta = json.loads((tmp_path / "free" / "metadata.json").read_text())
    assert meta["status"] == "completed" and meta["duration_s"] is None and meta["controller"] == "external"
    assert len(pd.read_parquet(tmp_path / "free" / "log.parquet")) == 12
    free.step(Command())  # the simulator goes on after its recorder is closed


def test_an_interrupt_inside_step_is_recorded(robot, tmp_path):
    sim = Simulator(robot, out_dir=tmp_path / "run")
    real, calls = sim.plant.step, []

    def step(state, command):
        calls.append(1)
        if len(calls) == 31:  # mid-tick (2 plant steps per tick)
            raise KeyboardInterrupt
        return real(state, command)

    sim.plant.step = step
    with pytest.raises(KeyboardInterrupt):
        with sim:
            while True:
                sim.step(Command())
    assert sim.status == "interrupted" and "Ctrl-C" in sim.reason and sim.tick == 16
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["status"] == "interrupted" and "t = 0.015 s" in meta["status_reason"]
    with pytest.raises(SimulationFinishedError):
        sim.step(Command())


def test_an_error_in_the_loop_closes_the_run_with_error(robot, tmp_path):
    with pytest.raises(ZeroDivisionError):
        with Simulator(robot, out_dir=tmp_path / "run") as sim:
            sim.step(Command())
            1 / 0
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["status"] == "error" and "ZeroDivisionError" in meta["status_reason"]
    assert sim.status == "running"  # the simulator itself was fine


def test_fall_and_divergence_are_statuses_not_exceptions(robot):
    sim = Simulator(robot, params=PARAMS.with_step(fall_height=0.95))
    results = [sim.step(Command()) for _ in range(10)]
    assert results[-1].status == "fell" and "hip" in results[-1].reason and sim.done
    sim = Simulator(robot)
    r = sim.step(Command(np.full(6, np.nan)))
    assert r.status == "diverged" and "not finite" in r.reason and r.tick == 1


# --------------------------------------------------------------------------- bad inputs

V, T, R = errors.AtriasValueError, errors.AtriasTypeError, errors.AtriasRuntimeError


def _q_nan(robot):
    q = standing_configuration(robot)
    q[3] = math.nan
    return q


def _finished(robot):
    sim = Simulator(robot, duration=0.001)
    sim.step(Command())
    return sim


def _recording(robot, tmp_path):
    return Simulator(robot, out_dir=tmp_path / "rec")


def _with_state(robot, change):
    sim = Simulator(robot)
    x = sim.state
    change(sim, x)
    return sim, x


def _set(name, value):
    def change(sim, x):
        x[sim.state_names.index(name)] = value
    return change


# id, call(robot, tmp_path), error class, base, built-in, fragments of the message (parameter first)
BAD = [
    ("step-command-5", lambda r, p: Simulator(r).step(np.zeros(5)),
     SimulationInputError, V, ValueError, ["command = ", "shape (5,)", "6 torques (N m)", "left_front"]),
    ("step-command-7-list", lambda r, p: Simulator(r).step([0.0] * 7),
     SimulationInputError, V, ValueError, ["command = ", "shape (7,)"]),
    ("step-command-str", lambda r, p: Simulator(r).step("zero"),
     SimulationInputError, V, ValueError, ["command = 'zero'", "a Command or 6 torques"]),
    ("step-command-none", lambda r, p: Simulator(r).step(None),
     SimulationInputError, V, ValueError, ["command = None"]),
    ("step-command-2d", lambda r, p: Simulator(r).step(np.zeros((2, 3))),
     SimulationInputError, V, ValueError, ["command = ", "shape (2, 3)"]),
    ("Command-5", lambda r, p: Command(np.zeros(5)),
     CommandError, V, ValueError, ["Command.torques = ", "shape (5,)", "6 torques"]),
    ("Command-from-dict", lambda r, p: Command.from_dict({"knee": 1.0}),
     CommandError, V, ValueError, ["Command.from_dict", "'knee'", "left_front"]),
    ("step-finished", lambda r, p: _finished(r).step(Command()),
     SimulationFinishedError, R, RuntimeError, ["step()", "status 'completed'", "reset() or set_state()"]),
    ("seed-float", lambda r, p: Simulator(r, seed=1.5),
     SimulationInputError, V, ValueError, ["seed = 1.5", "whole number >= 0"]),
    ("seed-whole-float", lambda r, p: Simulator(r, seed=2.0),
     SimulationInputError, V, ValueError, ["seed = 2.0", "an int"]),
    ("seed-negative", lambda r, p: Simulator(r, seed=-1),
     SimulationInputError, V, ValueError, ["seed = -1", ">= 0"]),
    ("seed-bool", lambda r, p: Simulator(r, seed=True),
     SimulationInputError, V, ValueError, ["seed = True"]),
    ("seed-str", lambda r, p: Simulator(r, seed="3"),
     SimulationInputError, V, ValueError, ["seed = '3'"]),
    ("reset-seed-float", lambda r, p: Simulator(r).reset(seed=0.5),
     SimulationInputError, V, ValueError, ["seed = 0.5"]),
    ("duration-str", lambda r, p: Simulator(r, duration="1"),
     SimulationInputError, V, ValueError, ["duration = '1'", "finite number > 0 (s)"]),
    ("duration-zero", lambda r, p: Simulator(r, duration=0.0),
     SimulationInputError, V, ValueError, ["duration = 0.0", "> 0"]),
    ("duration-nan", lambda r, p: Simulator(r, duration=math.nan),
     SimulationInputError, V, ValueError, ["duration = nan"]),
    ("duration-bool", lambda r, p: Simulator(r, duration=True),
     SimulationInputError, V, ValueError, ["duration = True"]),
    ("initial-5", lambda r, p: Simulator(r, initial_configuration=np.zeros(5)),
     SimulationInputError, V, ValueError, ["initial_configuration = ", "length 5", "17 finite numbers"]),
    ("initial-nan", lambda r, p: Simulator(r, initial_configuration=_q_nan(r)),
     SimulationInputError, V, ValueError, ["initial_configuration = ", "entry 3 (left_hip_abduction) is nan"]),
    ("initial-str", lambda r, p: Simulator(r, initial_configuration="standing"),
     SimulationInputError, V, ValueError, ["initial_configuration = 'standing'"]),
    ("initial-open-closure", lambda r, p: Simulator(r, initial_configuration=standing_configuration(r) + 0.1),
     SimulationInputError, V, ValueError, ["initial_configuration = ", "loop closures", "full_configuration"]),
    ("params-str", lambda r, p: Simulator(r, params="paper"),
     SimulationTypeError, T, TypeError, ["params = 'paper'", "SimParams"]),
    ("metadata-list", lambda r, p: Simulator(r, metadata=[1]),
     SimulationTypeError, T, TypeError, ["metadata = [1]", "dict"]),
    ("robot-str", lambda r, p: Simulator("atrias"),
     errors.AtriasTypeError, T, TypeError, ["robot = 'atrias'", "load_robot"]),
    ("terrain-unknown", lambda r, p: Simulator(r, "mars"),
     UnknownNameError, V, ValueError, ["terrain = 'mars'", "'flat'"]),
    ("set_state-short", lambda r, p: Simulator(r).set_state(np.zeros(10)),
     SimulationInputError, V, ValueError, ["state = ", "shape (10,)", "70 numbers"]),
    ("set_state-str", lambda r, p: Simulator(r).set_state("x"),
     SimulationInputError, V, ValueError, ["state = 'x'"]),
    ("set_state-nan-q", lambda r, p: Simulator(r).set_state(_with_state(r, _set("q.torso_pitch", math.nan))[1]),
     SimulationInputError, V, ValueError, ["state[3] (q.torso_pitch) = nan", "finite (rad)"]),
    ("set_state-inf-current", lambda r, p: Simulator(r).set_state(
        _with_state(r, _set("actuator.current.left_back", math.inf))[1]),
     SimulationInputError, V, ValueError, ["(actuator.current.left_back) = inf", "(A)"]),
    ("set_state-mode", lambda r, p: Simulator(r).set_state(_with_state(r, _set("contact.left.mode", 3))[1]),
     SimulationInputError, V, ValueError, ["(contact.left.mode) = 3.0", "0 (none), 1 (stick), 2 (slip)"]),
    ("set_state-stick-without-anchor", lambda r, p: Simulator(r).set_state(
        _with_state(r, _set("contact.right.mode", 1))[1]),
     SimulationInputError, V, ValueError, ["contact.right.anchor_x", "finite anchor"]),
    ("set_state-negative-time", lambda r, p: Simulator(r).set_state(_with_state(r, _set("time", -1.0))[1]),
     SimulationInputError, V, ValueError, ["state[0] (time) = -1.0", ">= 0 s"]),
    ("reset-while-recording", lambda r, p: _recording(r, p).reset(),
     SimulatorStateError, R, RuntimeError, ["reset() while recording", "close() it first"]),
    ("set_state-while-recording", lambda r, p: _recording(r, p).set_state(np.zeros(70)),
     SimulatorStateError, R, RuntimeError, ["set_state() while recording"]),
    ("record-twice", lambda r, p: _recording(r, p).record(p / "again"),
     SimulatorStateError, R, RuntimeError, ["record(): already recording"]),
    # simulate() goes through the same checks
    ("simulate-initial-5", lambda r, p: simulate(r, Zero(), initial_configuration=np.zeros(5)),
     SimulationInputError, V, ValueError, ["initial_configuration = ", "length 5"]),
    ("simulate-initial-nan", lambda r, p: simulate(r, Zero(), initial_configuration=_q_nan(r)),
     SimulationInputError, V, ValueError, ["initial_configuration = ", "is nan"]),
    ("simulate-duration-str", lambda r, p: simulate(r, Zero(), duration="1"),
     SimulationInputError, V, ValueError, ["duration = '1'"]),
    ("simulate-seed-float", lambda r, p: simulate(r, Zero(), duration=0.01, seed=0.5),
     SimulationInputError, V, ValueError, ["seed = 0.5"]),
    ("simulate-params-str", lambda r, p: simulate(r, Zero(), duration=0.01, params="paper"),
     SimulationTypeError, T, TypeError, ["params = 'paper'"]),
    ("simulate-metadata-list", lambda r, p: simulate(r, Zero(), duration=0.01, metadata=[1]),
     SimulationTypeError, T, TypeError, ["metadata = [1]"]),
    ("simulate-progress-int", lambda r, p: simulate(r, Zero(), duration=0.01, progress=3),
     SimulationTypeError, T, TypeError, ["progress = 3", "callable"]),
]


@pytest.mark.parametrize("name, call, error, base, builtin, fragments", BAD, ids=[b[0] for b in BAD])
def test_bad_input_raises_a_named_error(robot, tmp_path, name, call, error, base, builtin, fragments):
    with pytest.raises(error) as info:
        call(robot, tmp_path)
    exc = info.value
    assert isinstance(exc, errors.AtriasError) and isinstance(exc, base) and isinstance(exc, builtin)
    message = str(exc)
    assert "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_a_refused_run_writes_nothing(robot, tmp_path):
    """Every argument is checked before the run directory is created."""
    for kwargs in ({"initial_configuration": np.zeros(5)}, {"duration": "1"}, {"seed": 0.5},
                   {"terrain": "mars"}, {"controller": "nope"}):
        controller = kwargs.pop("controller", Zero())
        with pytest.raises(errors.AtriasError):
            simulate(robot, controller, out_dir=tmp_path / "run", **kwargs)
        assert not (tmp_path / "run").exists(), kwargs


def test_array_like_inputs_are_accepted(robot):
    q = standing_configuration(robot)
    sim = Simulator(robot, initial_configuration=list(q), seed=np.int64(3), duration=1)
    assert sim.seed == 3 and sim.duration == 1.0
    np.testing.assert_array_equal(sim.state, Simulator(robot, initial_configuration=q).state)
    q2 = full_configuration(robot, independent_coordinates(robot, q))
    q2_before = q2.copy()
    sim = Simulator(robot, initial_configuration=q2)
    q2[0] = 1.0  # the simulator took a copy
    sim.reset()
    np.testing.assert_array_equal(sim.state[1:14], independent_coordinates(robot, q2_before))


def test_the_readme_example_runs(tmp_path, monkeypatch):
    """The README's Simulator example, as written (it keeps the README true)."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    blocks = [b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "Simulator(" in b]
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102 - our own README
    sim, run = namespace["sim"], namespace["run"]
    assert sim.status == "completed" and run.status == "completed" and len(run.log) == 1000
    assert len(namespace["x"]) == len(sim.state_names) == 46  # ideal sources: no actuator state
    assert (tmp_path / "runs" / "mine" / "events.parquet").exists()


def test_sigterm_in_a_hand_loop_closes_the_run_as_terminated(robot, tmp_path):
    """The documented recipe: a Simulator loop inside sigterm_as_interrupt(); a real SIGTERM to
    this process ends it with status terminated on disk."""
    import os
    import signal

    from atrias_pin.interrupts import Terminated, sigterm_as_interrupt

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated):
        with sigterm_as_interrupt(), Simulator(robot, out_dir=tmp_path / "run") as sim:
            while True:
                sim.step(Command())
                if sim.tick == 20:
                    os.kill(os.getpid(), signal.SIGTERM)
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["status"] == "terminated" and "SIGTERM" in meta["status_reason"]
    assert signal.getsignal(signal.SIGTERM) is before  # the previous handler is back
