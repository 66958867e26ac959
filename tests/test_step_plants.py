"""Several plants stepped at once across threads (atrias_pin.sim.step_plants): each plant's result is
bit for bit the one of stepping it alone with ``plant.step_n``, whatever the number of threads,
and bad arguments are refused before anything is stepped, with messages that name them."""

import threading

import numpy as np
import pytest

from conftest import require_compiled_core
from atrias_pin.control import StandingController
from atrias_pin.errors import AtriasTypeError, AtriasValueError
from atrias_pin.interface import Command, Measurement
from atrias_pin.model import standing_configuration
from atrias_pin.sim import (Plant, PlantError, PlantInputError, PlantTypeError, load_sim_params,
                            make_actuators, step_plants)

PARAMS = load_sim_params()


@pytest.fixture(autouse=True)
def _core():
    require_compiled_core()


def _standing(robot, actuators="sea", ticks=200, drop=0.0, params=PARAMS):
    """(plant, state, the last command) after ``ticks`` control ticks of the standing controller,
    the robot set down from ``drop`` m (its feet in stick, currents flowing)."""
    plant = Plant(robot, params, actuators=make_actuators(robot, actuators), backend="compiled")
    st = plant.initial_state(standing_configuration(robot, ground_height=drop))
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    cmd = Command()
    for _ in range(ticks):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        plant.step_n(st, cmd, params.step.substeps)
    return plant, st, cmd


def _same(a, b) -> bool:
    """Two plant states equal bit for bit (arrays, time, contact modes and anchors)."""
    if not (np.array_equal(a.q, b.q) and np.array_equal(a.v, b.v)
            and np.array_equal(a.a_prev, b.a_prev) and a.time == b.time):
        return False
    for side, ca in a.contacts.items():
        cb = b.contacts[side]
        if ca.mode != cb.mode or (ca.anchor is None) != (cb.anchor is None):
            return False
        if ca.anchor is not None and not np.array_equal(ca.anchor, cb.anchor):
            return False
    return all(np.array_equal(v, b.actuator[k]) for k, v in a.actuator.items())


@pytest.fixture(scope="module")
def cases(robot):
    """Four plants in different situations: standing on SEAs, falling onto the ground from 2 cm
    (the touchdown splits steps into substeps), ideal sources, and SEAs at dt = 1 ms."""
    return [_standing(robot), _standing(robot, ticks=15, drop=0.02), _standing(robot, "ideal"),
            _standing(robot, ticks=100, params=PARAMS.with_step(dt=1e-3))]


@pytest.mark.parametrize("threads", [1, 2, 7])
def test_each_plant_as_if_stepped_alone(cases, threads):
    """step_plants over 4 plants for 120 steps: every state, and each plant's ``last``, equal bit
    for bit to stepping that plant alone with step_n (the same operations on the plant's own core
    and Pinocchio data, whichever thread runs them)."""
    alone = []
    for plant, st, cmd in cases:
        s = st.copy()
        plant.step_n(s, cmd, 120)
        alone.append((s, plant.last["feet"]["left"][0].force.copy()))
    states = [st.copy() for _, st, _ in cases]
    out = step_plants([p for p, _, _ in cases], states, [c for _, _, c in cases], 120,
                      threads=threads)
    assert out is not states and out == states  # the same state objects, updated in place
    for (plant, _, _), st, (ref, force) in zip(cases, states, alone):
        assert _same(st, ref)
        assert np.array_equal(plant.last["feet"]["left"][0].force, force)
    assert any(s.contacts["left"].mode != "none" for s in states)
    # the falling plant touched down in these steps: its substeps ran inside the batch too
    assert cases[1][1].contacts["left"].mode == "none" != states[1].contacts["left"].mode


def test_one_command_for_all_and_zero_steps(cases):
    plants = [p for p, _, _ in cases[:2]]
    states = [st.copy() for _, st, _ in cases[:2]]
    before = [s.copy() for s in states]
    step_plants(plants, states, Command(), 0)
    assert all(_same(a, b) for a, b in zip(states, before))
    step_plants(plants, states, Command(), 3, threads=2)
    for plant, s, b in zip(plants, states, before):
        plant.step_n(b, Command(), 3)
        assert _same(s, b)
    assert step_plants([], [], [], 5) == []


def test_a_command_of_another_layout(cases):
    """A Command whose torques are a strided view (not contiguous): stepped as step_n steps it."""
    (p0, s0, _), (p1, s1, _) = cases[0], cases[2]
    big = np.zeros(12)
    big[::2] = [40.0, -30.0, 35.0, -25.0, 5.0, -5.0]
    strided = Command(big[::2])
    assert not strided.torques.flags.c_contiguous
    states = [s0.copy(), s1.copy()]
    refs = [s0.copy(), s1.copy()]
    step_plants([p0, p1], states, [Command(), strided], 20)
    p0.step_n(refs[0], Command(), 20)
    p1.step_n(refs[1], strided, 20)
    assert all(_same(a, b) for a, b in zip(states, refs))


def test_a_failing_plant_is_named_and_the_others_are_stepped(cases):
    """A non-finite command on the second plant: PlantError naming plants[1] (its state unchanged,
    as with step_n), the first plant stepped to the end."""
    plants = [p for p, _, _ in cases[:2]]
    states = [st.copy() for _, st, _ in cases[:2]]
    ref = states[0].copy()
    plants[0].step_n(ref, cases[0][2], 10)
    bad = Command(np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))
    before = states[1].copy()
    with pytest.raises(PlantError, match=r"plants\[1\]: actuator command not finite for left_back"):
        step_plants(plants, states, [cases[0][2], bad], 10, threads=2)
    assert _same(states[0], ref) and _same(states[1], before)


def _bad_calls(robot, cases):
    (p0, s0, c0), (p1, s1, c1) = cases[0], cases[1]
    py = Plant(robot, PARAMS, actuators=make_actuators(robot, "sea"), backend="python")

    class Custom:  # an actuator model of the user's: called from Python at each step
        name = "custom"

        def initial_state(self, q):
            return {}

        def forces(self, state, command, q, v, dt):
            return np.zeros(robot.model.nv), None, None

        def advance(self, *args):
            pass

        def signals(self, *args):
            return {}

    custom = Plant(robot, PARAMS, actuators=Custom(), backend="compiled")
    s32 = s1.copy()
    s32.q = s32.q.astype(np.float32)
    frozen = s1.copy()
    frozen.v.flags.writeable = False
    return [
        ("threads-0", lambda: step_plants([p0], [s0.copy()], c0, 1, threads=0),
         PlantInputError, AtriasValueError, ["threads = 0", ">= 1"]),
        ("threads-float", lambda: step_plants([p0], [s0.copy()], c0, 1, threads=1.5),
         PlantInputError, AtriasValueError, ["threads = 1.5", "whole number"]),
        ("n-negative", lambda: step_plants([p0], [s0.copy()], c0, -2),
         PlantInputError, AtriasValueError, ["n = -2", ">= 0"]),
        ("dt-zero", lambda: step_plants([p0], [s0.copy()], c0, 1, dt=0.0),
         PlantInputError, AtriasValueError, ["dt = 0.0", "> 0"]),
        ("same-plant", lambda: step_plants([p0, p1, p0], [s0.copy(), s1.copy(), s0.copy()], c0, 1),
         PlantInputError, AtriasValueError, ["plants[2] is plants[0]", "at most once"]),
        ("same-state", lambda: step_plants([p0, p1], [s1, s1], c0, 1),
         PlantInputError, AtriasValueError, ["states[1] is states[0]"]),
        ("python-plant", lambda: step_plants([p0, py], [s0.copy(), s1.copy()], c0, 1),
         PlantInputError, AtriasValueError, ["plants[1]", "backend 'python'", "step_n"]),
        ("custom-actuators", lambda: step_plants([custom], [custom.initial_state(
            standing_configuration(robot))], Command(), 1),
         PlantInputError, AtriasValueError, ["plants[0]", "Custom", "runs in Python"]),
        ("states-count", lambda: step_plants([p0, p1], [s0.copy()], c0, 1),
         PlantInputError, AtriasValueError, ["states: 1 states for 2 plants"]),
        ("commands-count", lambda: step_plants([p0, p1], [s0.copy(), s1.copy()], [c0], 1),
         PlantInputError, AtriasValueError, ["commands: 1 commands for 2 plants"]),
        ("float32-state", lambda: step_plants([p1], [s32], c1, 1),
         PlantInputError, AtriasValueError, ["states[0].q", "float32", "float64"]),
        ("read-only-state", lambda: step_plants([p1], [frozen], c1, 1),
         PlantInputError, AtriasValueError, ["states[0].v", "read-only"]),
        ("one-plant", lambda: step_plants(p0, [s0.copy()], c0, 1),
         PlantTypeError, AtriasTypeError, ["plants: Plant", "list of Plant"]),
        ("not-a-plant", lambda: step_plants(["plant"], [s0.copy()], c0, 1),
         PlantTypeError, AtriasTypeError, ["plants[0]: str", "a Plant expected"]),
        ("not-a-state", lambda: step_plants([p0], [s0.q], c0, 1),
         PlantTypeError, AtriasTypeError, ["states[0]: ndarray", "a PlantState expected"]),
        ("not-a-command", lambda: step_plants([p0], [s0.copy()], [np.zeros(6)], 1),
         PlantTypeError, AtriasTypeError, ["commands[0]: ndarray", "a Command expected"]),
    ]


def test_bad_arguments_are_refused_before_anything_is_stepped(robot, cases):
    for name, call, cls, base, fragments in _bad_calls(robot, cases):
        before = [st.copy() for _, st, _ in cases]
        with pytest.raises(cls) as err:
            call()
        assert isinstance(err.value, base), name
        for f in fragments:
            assert f in str(err.value), (name, f, str(err.value))
        assert all(_same(st, b) for (_, st, _), b in zip(cases, before)), name


def test_two_python_threads_calling_at_once(cases):
    """Two Python threads, each calling step_plants on its own two plants 30 times (the worker pool
    serves one call at a time, the other waits): each plant still ends as if stepped alone."""
    groups = [cases[:2], cases[2:]]
    states = [[st.copy() for _, st, _ in g] for g in groups]
    refs = []
    for g in groups:
        refs.append([])
        for plant, st, cmd in g:
            r = st.copy()
            for _ in range(30):
                plant.step_n(r, cmd, 20)
            refs[-1].append(r)
    errors = []

    def run(k):
        try:
            for _ in range(30):
                step_plants([p for p, _, _ in groups[k]], states[k], [c for _, _, c in groups[k]],
                            20, threads=2)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    workers = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert not errors, errors
    assert all(_same(a, b) for g, r in zip(states, refs) for a, b in zip(g, r))


def test_a_plant_being_stepped_by_another_thread_is_refused(cases):
    """While a thread is inside a long step_n of a plant, step_plants (and step_n) on the same plant
    from another thread raise PlantInputError instead of sharing its core and Pinocchio data;
    the long call's result is untouched."""
    plant, st, cmd = cases[0]
    long_state, ref = st.copy(), st.copy()
    plant.step_n(ref, cmd, 20000)
    worker = threading.Thread(target=plant.step_n, args=(long_state, cmd, 20000))
    refused = {"step_plants": 0, "step_n": 0}
    worker.start()
    while worker.is_alive():
        other = st.copy()
        for name, call in (("step_plants", lambda: step_plants([plant], [other], cmd, 1)),
                           ("step_n", lambda: plant.step_n(other, cmd, 1))):
            try:
                call()
            except PlantInputError as exc:
                assert "being stepped by another thread" in str(exc)
                refused[name] += 1
    worker.join()
    assert refused["step_plants"] > 0 and refused["step_n"] > 0, refused
    assert _same(long_state, ref)
