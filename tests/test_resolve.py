"""The resolver of names (atrias_pin.resolve): names -> the same objects as built by hand; options
that do not apply and unknown names are named errors; simulate() takes the names."""

import numpy as np
import pandas as pd
import pytest

from atrias_pin import resolve
from atrias_pin.errors import AtriasError, AtriasTypeError, AtriasValueError
from atrias_pin.resolve import (NotApplicableError, UnknownNameError, normalise_run_options,
                                register_controller, resolve_actuators, resolve_controller,
                                resolve_terrain)


@pytest.fixture
def registry():
    """Restore the registries after a test that registers entries."""
    controllers, policies = dict(resolve.CONTROLLERS), dict(resolve.POLICIES)
    options = dict(resolve._CONTROLLER_OPTIONS)
    yield
    for d, saved in ((resolve.CONTROLLERS, controllers), (resolve.POLICIES, policies),
                     (resolve._CONTROLLER_OPTIONS, options)):
        d.clear()
        d.update(saved)


def test_terrain_names_build_the_documented_terrains(robot, tmp_path):
    from atrias_pin.sim import FlatTerrain, PiecewiseTerrain, random_tiles, symmetric_tiles, terrain_from_csv
    from atrias_pin.sim.terrain import PAPER_REST_LENGTH, PAPER_TILE_LEG_LENGTH

    assert resolve_terrain("flat", robot) == FlatTerrain()
    tiles = resolve_terrain("tiles", robot, amplitude=0.15, seed=4)
    ref = random_tiles(robot.travel_radius, amplitude=0.15, seed=4)
    assert tiles.x_starts == ref.x_starts and tiles.heights == ref.heights and tiles.period == ref.period
    default = resolve_terrain("tiles", robot, seed=4)  # amplitude 0.2 of the 0.96 m leg by default
    assert max(default.heights) == 0.2 * PAPER_TILE_LEG_LENGTH and min(default.heights) >= 0.0
    assert default.heights != tiles.heights
    old = resolve_terrain("symmetric-tiles", robot, amplitude=0.15, seed=4)
    ref = symmetric_tiles(robot.travel_radius, PAPER_REST_LENGTH, amplitude=0.15, seed=4)
    assert old.x_starts == ref.x_starts and old.heights == ref.heights and old.period == ref.period
    csv = tmp_path / "t.csv"
    csv.write_text("x_start,height\n0,0\n1.5,0.1\n")
    assert resolve_terrain(str(csv)).heights == terrain_from_csv(csv).heights
    assert resolve_terrain(csv).heights == (0.0, 0.1)  # a Path works too
    obj = PiecewiseTerrain((0.0, 1.0), (0.0, 0.05))
    assert resolve_terrain(obj) is obj


def test_options_that_do_not_apply_are_errors(robot, tmp_path):
    from atrias_pin.sim import FlatTerrain, make_actuators

    csv = tmp_path / "t.csv"
    csv.write_text("x_start,height\n0,0\n")
    for terrain in ("flat", str(csv), FlatTerrain()):
        with pytest.raises(NotApplicableError, match=r"amplitude = 0\.1 does not apply"):
            resolve_terrain(terrain, robot, amplitude=0.1)
    with pytest.raises(NotApplicableError, match="torque_limit = 'upgrade-700' does not apply to actuators 'ideal'"):
        resolve_actuators("ideal", robot, torque_limit="upgrade-700")
    with pytest.raises(NotApplicableError, match="torque_limit"):
        resolve_actuators(make_actuators(robot, "sea"), robot, torque_limit="paper-300")
    with pytest.raises(NotApplicableError, match="policy = 'paper' does not apply to controller 'stand'"):
        normalise_run_options({"policy": "paper", "controller": "stand"})
    with pytest.raises(NotApplicableError, match="start = 'running' does not apply to controller 'hop'"):
        normalise_run_options({"start": "running", "controller": "hop"})
    with pytest.raises(NotApplicableError, match=r"controller_options \['gain'\] do not apply"):
        normalise_run_options({"controller_options": {"gain": 1.0}})
    # ... and they are library errors and ValueErrors
    assert issubclass(NotApplicableError, AtriasValueError) and issubclass(NotApplicableError, ValueError)
    # with inapplicable="drop" they are reported, not silently lost
    inputs, dropped = normalise_run_options({"terrain": "flat", "amplitude": 0.1, "actuators": "ideal",
                                             "torque_limit": "upgrade-700"}, inapplicable="drop")
    assert sorted(dropped) == ["amplitude", "torque_limit"]
    assert inputs["amplitude"] is None and inputs["torque_limit"] is None


@pytest.mark.parametrize("options,match", [
    ({"terrain": "mars"}, r"terrain = 'mars': unknown; available: 'flat', 'tiles'"),
    ({"actuators": "hydraulic"}, r"actuators = 'hydraulic': unknown; available: 'ideal', 'sea'"),
    ({"torque_limit": "paper-301"}, r"torque_limit = 'paper-301': unknown; available: .*'paper-300'.*'upgrade-700'"),
    ({"controller": "sprint"}, r"controller = 'sprint': unknown; available: 'hop', 'run', 'stand'"),
    ({"policy": "sprint", "controller": "run"}, r"policy = 'sprint': unknown; available: 'deadbeat', 'paper'"),
    ({"start": "flying"}, r"start = 'flying': unknown; available: 'standing', 'drop', 'running'"),
    ({"preset": "nope"}, r"preset = 'nope': unknown"),
    ({"seed": -1}, r"seed = -1: must be a whole number >= 0"),
    ({"seed": 1.5}, r"seed = 1\.5: must be a whole number >= 0"),
    ({"duration": -1}, r"duration = -1: must be a finite number of seconds > 0"),
    ({"amplitude": 1.5, "terrain": "tiles"}, r"amplitude = 1\.5: must be a fraction of the leg length in \[0, 1\)"),
    ({"dt": 3e-4}, r"sim\.dt = 0\.0003: must divide sim\.control_dt"),
    ({"wind": 3}, r"unknown run option\(s\) \['wind'\]; allowed: \['controller'"),
    ({"terrain": "missing.csv"}, r"missing\.csv'?: no such file"),
])
def test_bad_names_and_values_are_named(options, match):
    with pytest.raises(AtriasError, match=match):
        normalise_run_options(options)


def test_normalised_inputs_are_complete_and_canonical():
    inputs, dropped = normalise_run_options({"terrain": "flat", "duration": 1, "dt": 1e-3})
    assert dropped == [] and list(inputs) == list(resolve.RUN_OPTIONS)
    assert inputs == {"controller": "run", "controller_options": {}, "policy": None, "terrain": "flat",
                      "amplitude": None, "duration": 1.0, "actuators": "sea", "torque_limit": "paper-300",
                      "dt": 0.001, "preset": "paper", "seed": 0, "start": "running", "gait": None,
                      "control": {}}
    stand, _ = normalise_run_options({"controller": "stand"})
    assert stand["start"] == "standing" and stand["policy"] is None
    assert normalise_run_options({"controller": "hop"})[0]["start"] == "drop"
    assert isinstance(inputs["duration"], float)
    tiles, _ = normalise_run_options({"actuators": "ideal", "terrain": "tiles"})
    assert tiles["amplitude"] == 0.2 and tiles["torque_limit"] is None and tiles["dt"] == 5e-4


def test_sea_torque_limit_preset_reaches_the_actuators(robot):
    from atrias_pin.sim import IdealSources, SeaActuators, load_actuator_params

    sea = resolve_actuators("sea", robot, torque_limit="upgrade-700")
    assert isinstance(sea, SeaActuators)
    expected = load_actuator_params("paper", "upgrade-700").sagittal_torque_limit
    assert sea.params.sagittal_torque_limit == pytest.approx(expected)
    assert expected != pytest.approx(load_actuator_params("paper", "paper-300").sagittal_torque_limit)
    assert isinstance(resolve_actuators("ideal", robot), IdealSources)


def test_registering_a_controller_and_a_policy(robot, registry):
    from atrias_pin.sim import load_sim_params
    from atrias_pin.smm import PAPER_POLICY

    params = load_sim_params("paper")
    seen = {}

    def factory(robot, sim_params, actuators, policy=None, gain=1.0):
        seen.update(policy=policy, gain=gain, control_dt=sim_params.step.control_dt)
        return resolve.CONTROLLERS["stand"](robot, sim_params, actuators)

    register_controller("test-hop", factory)
    assert "test-hop" in resolve.available_controllers()
    assert resolve.controller_options("test-hop") == ("policy", "gain")
    resolve_controller("test-hop", robot, params, None, policy="paper", options={"gain": 2.0})
    assert seen == {"policy": PAPER_POLICY, "gain": 2.0, "control_dt": params.step.control_dt}
    with pytest.raises(NotApplicableError, match=r"controller_options \['kp'\] do not apply to controller "
                                                 r"'test-hop'; its options: \['gain'\]"):
        resolve_controller("test-hop", robot, params, None, options={"kp": 1})
    with pytest.raises(resolve.ResolveError, match="already registered"):
        register_controller("test-hop", lambda r, p, a: None)
    with pytest.raises(UnknownNameError, match=r"available: 'hop', 'run', 'stand', 'test-hop'"):
        resolve_controller("skip", robot, params, None)
    resolve.register_policy("test-policy", lambda robot, sim_params: PAPER_POLICY)
    assert normalise_run_options({"controller": "test-hop", "policy": "test-policy"})[0]["policy"] == "test-policy"
    with pytest.raises(AtriasTypeError):
        register_controller("", factory)


def test_simulate_takes_names_and_gives_the_same_run_as_objects(robot, tmp_path):
    from atrias_pin.control import StandingController
    from atrias_pin.sim import load_sim_params, make_actuators, random_tiles, simulate

    params = load_sim_params("paper").with_step(dt=1e-3)
    by_name = simulate(robot, "stand", "tiles", duration=0.1, seed=2, out_dir=tmp_path / "names",
                       params=params, actuators="sea", amplitude=0.1, torque_limit="upgrade-700")
    by_object = simulate(robot, StandingController(control_dt=params.step.control_dt),
                         random_tiles(robot.travel_radius, amplitude=0.1, seed=2),
                         duration=0.1, seed=2, out_dir=tmp_path / "objects", params=params,
                         actuators=make_actuators(robot, "sea", torque_limit="upgrade-700"))
    a = pd.read_parquet(by_name.path / "log.parquet")
    b = pd.read_parquet(by_object.path / "log.parquet")
    pd.testing.assert_frame_equal(a, b)
    ideal = simulate(robot, "stand", duration=0.1, seed=2, params=params, actuators="ideal",
                     out_dir=tmp_path / "ideal")
    c = pd.read_parquet(ideal.path / "log.parquet")
    assert not np.allclose(a["com_z"], c["com_z"])  # flat + ideal is a different run


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_simulate_names_a_bad_seed(robot, seed):
    from atrias_pin.sim import SimulationInputError, simulate

    with pytest.raises(SimulationInputError, match=r"seed = .*: must be a whole number >= 0"):
        simulate(robot, "stand", duration=0.01, seed=seed)


def test_simulate_refuses_options_that_do_not_apply(robot):
    from atrias_pin.sim import simulate

    with pytest.raises(NotApplicableError, match="amplitude"):
        simulate(robot, "stand", "flat", duration=0.01, amplitude=0.1)
    with pytest.raises(NotApplicableError, match="torque_limit"):
        simulate(robot, "stand", duration=0.01, actuators="ideal", torque_limit="paper-300")
    with pytest.raises(UnknownNameError, match="controller = 'walk'"):
        simulate(robot, "walk", duration=0.01)


def test_gait_option_sets_the_controllers_targets_and_policy():
    """``gait`` (atrias run --gait): the run controller's E_sys, mass, gravity, l0, k0, running apex and
    speed and its policy follow the gait, the flying start is at the gait's apex and speed; a bad name,
    a gait with another controller and a gait with a policy are named errors."""
    from atrias_pin.resolve import NotApplicableError, ResolveError, build_run, normalise_run_options
    from atrias_pin.smm import DeadbeatFamily, gait

    inputs, _ = normalise_run_options({"gait": "fig10", "duration": 0.01})
    setup = build_run(inputs, normalised=True)
    g = gait("fig10")
    p = setup.controller.params
    assert p.energy.target_energy == pytest.approx(g.system_energy) and p.energy.height_reference == "takeoff_foot"
    assert (p.stance.stiffness, p.stance.rest_length) == (8820.0, g.params.rest_length)
    assert (p.start.running_apex_height, p.start.running_speed) == (1.146, 2.467)
    assert isinstance(setup.controller.policy, DeadbeatFamily)
    from atrias_pin.model import running_start

    # the flying start at the gait's apex and speed, the leg at its member's alpha*(0)
    q_fig10 = running_start(setup.robot, apex_height=1.146, speed=2.467,
                            alpha=float(setup.controller.policy.for_apex(1.146)(0.0)))
    assert np.allclose(setup.initial_configuration, q_fig10.q) and np.allclose(setup.initial_velocity, q_fig10.v)
    assert not np.allclose(setup.initial_configuration, running_start(setup.robot).q)
    with pytest.raises(ResolveError, match="gait = 'fig12': unknown"):
        normalise_run_options({"gait": "fig12"})
    with pytest.raises(NotApplicableError, match="does not apply to controller 'stand'"):
        normalise_run_options({"gait": "fig10", "controller": "stand"})
    with pytest.raises(NotApplicableError, match="the gait sets the policy"):
        normalise_run_options({"gait": "fig10", "policy": "paper"})


def test_a_custom_preset_sets_the_running_controllers_parameters(tmp_path):
    """build_run: the run's preset gives the run / hop controllers their [control.*] tables (a copy
    of the paper preset with [control.hop] desired_speed = 0.444 and control.swing.kp = 2500), and a
    gait sets its entries on top of them."""
    from importlib.resources import files

    from atrias_pin.resolve import build_run

    text = (files("atrias_pin") / "presets" / "paper.toml").read_text()
    assert "desired_speed = 0.0 " in text and "kp = 3000.0 " in text
    mine = tmp_path / "mine.toml"
    mine.write_text(text.replace("desired_speed = 0.0 ", "desired_speed = 0.444 ")
                    .replace("kp = 3000.0 ", "kp = 2500.0 "))
    setup = build_run({"controller": "hop", "preset": str(mine), "duration": 1.0})
    assert setup.controller.params.hop.desired_speed == 0.444
    setup = build_run({"controller": "run", "preset": str(mine), "duration": 1.0, "gait": "fig10"})
    assert setup.controller.params.swing.kp == 2500.0
    assert setup.controller.params.stance.stiffness == 8820.0  # the gait's k0 on top
    assert build_run({"controller": "run", "duration": 1.0}).controller.params.swing.kp == 3000.0


def test_the_control_option_sets_controller_entries_and_names_bad_ones():
    """The ``control`` run option: [control.*] entries on top of the preset and the gait; a bad
    table, key or value raises naming it; a controller without [control.*] parameters refuses it."""
    from atrias_pin.resolve import NotApplicableError, ResolveError, build_run

    setup = build_run({"controller": "hop", "duration": 1.0, "control": {"hop": {"desired_speed": 0.444}}})
    assert setup.controller.params.hop.desired_speed == 0.444
    setup = build_run({"controller": "run", "duration": 1.0, "gait": "fig10",
                       "control": {"stance": {"stiffness": 9000.0}}})
    assert setup.controller.params.stance.stiffness == 9000.0  # over the gait's 8820
    for bad, match in (({"hopp": {}}, "control.hopp: unknown table"),
                       ({"hop": {"nope": 1}}, r"control.hop: unknown keys \['nope'\]"),
                       ({"hop": {"desired_speed": "x"}}, "control.hop.desired_speed = 'x'")):
        with pytest.raises(ResolveError, match=match):
            normalise_run_options({"controller": "hop", "control": bad})
    with pytest.raises(NotApplicableError, match="does not apply to controller 'stand'"):
        normalise_run_options({"controller": "stand", "control": {"hop": {"desired_speed": 0.4}}})
