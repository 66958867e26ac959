"""Bad inputs at the public entry points of model, smm, logs, viz and sim.terrain: each raises a named
error of the atrias_pin.errors hierarchy that is also the matching built-in, and the message names the
parameter (and, where it has one, the value).

The `atrias run` / `atrias sweep` cases live in test_cli.py and test_sweep.py, the simulate() and
Simulator cases in test_simulator.py (and test_sim.py, test_resolve.py).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from atrias_pin import errors, logs, smm
from atrias_pin._validate import as_vector
from atrias_pin.cli import main
from atrias_pin.logs import (LogArgumentError, LogSchemaError, LogTypeError, RunClosedError,
                             RunDirectoryError, RunWriter, read_run)
from atrias_pin.model import (ModelInputError, PresetError, com_state, fourbar, frame_sagittal,
                              full_configuration, full_velocity, generalized_gravity,
                              independent_coordinates, leg_configuration, load_robot,
                              mechanical_energy, random_configuration, solve_stance_inverse_dynamics,
                              stance_terms, standing_configuration)
from atrias_pin.model.reference import integrate_passive
from atrias_pin.sim.terrain import FlatTerrain, PiecewiseTerrain, TerrainError, random_tiles, terrain_from_csv
from atrias_pin.viz import export_html, plot_run, save_summary
from atrias_pin.viz.errors import NotARunError, OutputPathError, RunNotFoundError, VizError, VizTypeError
from atrias_pin.viz.synthetic import write_synthetic_run

V = errors.AtriasValueError
T = errors.AtriasTypeError
R = errors.AtriasRuntimeError


@pytest.fixture(scope="module")
def env(robot, tmp_path_factory):
    """What the cases need: the robot, a standing q, a synthetic run directory, a scratch dir."""
    root = tmp_path_factory.mktemp("bad_inputs")
    run = write_synthetic_run(root / "run", robot, duration=0.5, rate=100.0)
    (root / "not_a_run").mkdir()
    (root / "not_a_run" / "notes.txt").write_text("keep")
    (root / "file").write_text("a regular file")
    q = standing_configuration(robot)
    return {"robot": robot, "q": q, "v": np.zeros(robot.model.nv), "run": run, "root": root,
            "log": read_run(run).log}


def _q_with(q, index, value):
    q = np.array(q, dtype=float)
    q[index] = value
    return q


def _closed_writer(root):
    writer = RunWriter(root / "closed", metadata={}, overwrite=True)
    writer.close()
    return writer


def _open_writer(root, name):
    return RunWriter(root / name, metadata={}, overwrite=True)


# Each case: id, call(env), error class, atrias_pin.errors base, built-in, fragments of the message
# (the parameter's name first).
CASES = [
    # ---- model: stance_terms (per-tick in controllers: a length check and isfinite only)
    ("stance_terms-v13", lambda e: stance_terms(e["robot"], e["q"], np.zeros(13), "left"),
     ModelInputError, V, ValueError, ["v = ", "length 13", "17"]),
    ("stance_terms-v16", lambda e: stance_terms(e["robot"], e["q"], np.zeros(16), "left"),
     ModelInputError, V, ValueError, ["v = ", "length 16"]),
    ("stance_terms-v18", lambda e: stance_terms(e["robot"], e["q"], np.zeros(18), "left"),
     ModelInputError, V, ValueError, ["v = ", "length 18"]),
    ("stance_terms-v30", lambda e: stance_terms(e["robot"], e["q"], np.zeros(30), "left"),
     ModelInputError, V, ValueError, ["v = ", "length 30"]),
    ("stance_terms-q-nan", lambda e: stance_terms(e["robot"], _q_with(e["q"], 1, math.nan), e["v"], "left"),
     ModelInputError, V, ValueError, ["q = ", "entry 1 (boom_roll) is nan"]),
    ("stance_terms-q-inf", lambda e: stance_terms(e["robot"], _q_with(e["q"], 0, math.inf), e["v"], "left"),
     ModelInputError, V, ValueError, ["q = ", "inf"]),
    ("stance_terms-q-short", lambda e: stance_terms(e["robot"], e["q"][:16], e["v"], "left"),
     ModelInputError, V, ValueError, ["q = ", "length 16"]),
    ("stance_terms-q-str", lambda e: stance_terms(e["robot"], "standing", e["v"], "left"),
     ModelInputError, V, ValueError, ["q = 'standing'", "17 finite numbers"]),
    ("stance_terms-q-list-of-str", lambda e: stance_terms(e["robot"], ["0"] * 17, e["v"], "left"),
     ModelInputError, V, ValueError, ["q = ", "17 finite numbers"]),
    ("stance_terms-q-column", lambda e: stance_terms(e["robot"], e["q"].reshape(17, 1), e["v"], "left"),
     ModelInputError, V, ValueError, ["q = ", "shape (17, 1)"]),
    ("stance_terms-v-nan", lambda e: stance_terms(e["robot"], e["q"], _q_with(e["v"], 2, math.nan), "left"),
     ModelInputError, V, ValueError, ["v = ", "entry 2 (torso_pitch) is nan"]),
    ("stance_terms-side", lambda e: stance_terms(e["robot"], e["q"], e["v"], "middle"),
     ModelInputError, V, ValueError, ["side = 'middle'", "'left', 'right'"]),
    ("stance_terms-side-none", lambda e: stance_terms(e["robot"], e["q"], e["v"], None),
     ModelInputError, V, ValueError, ["side = None"]),
    ("stance_terms-robot", lambda e: stance_terms("atrias", e["q"], e["v"], "left"),
     errors.AtriasTypeError, T, TypeError, ["robot = 'atrias'", "load_robot"]),
    ("solve-force-nan", lambda e: solve_stance_inverse_dynamics(
        stance_terms(e["robot"], e["q"], e["v"], "left"), [0.0, math.nan]),
     ModelInputError, V, ValueError, ["force = ", "F_z"]),
    ("solve-force-3", lambda e: solve_stance_inverse_dynamics(
        stance_terms(e["robot"], e["q"], e["v"], "left"), [0.0, 600.0, 1.0]),
     ModelInputError, V, ValueError, ["force = ", "length 3"]),
    ("solve-terms", lambda e: solve_stance_inverse_dynamics({"M": None}, [0.0, 600.0]),
     errors.AtriasTypeError, T, TypeError, ["terms = ", "StanceTerms"]),
    # ---- model: whole-body functions
    ("full_configuration-12", lambda e: full_configuration(e["robot"], np.zeros(12)),
     ModelInputError, V, ValueError, ["independent = ", "length 12", "13"]),
    ("full_configuration-unknown-joint", lambda e: full_configuration(e["robot"], {"knee": 0.1}),
     ModelInputError, V, ValueError, ["independent", "'knee'"]),
    ("full_configuration-nan-value", lambda e: full_configuration(e["robot"], {"boom_yaw": math.nan}),
     ModelInputError, V, ValueError, ["independent['boom_yaw'] = nan"]),
    ("full_velocity-nan", lambda e: full_velocity(e["robot"], [math.nan] + [0.0] * 12),
     ModelInputError, V, ValueError, ["independent_velocity = ", "entry 0 (boom_yaw)"]),
    ("independent_coordinates-nan", lambda e: independent_coordinates(e["robot"], _q_with(e["q"], 5, math.nan)),
     ModelInputError, V, ValueError, ["q = ", "entry 5"]),
    ("com_state-q-nan", lambda e: com_state(e["robot"], _q_with(e["q"], 3, math.nan)),
     ModelInputError, V, ValueError, ["q = ", "nan"]),
    ("com_state-v-short", lambda e: com_state(e["robot"], e["q"], np.zeros(13)),
     ModelInputError, V, ValueError, ["v = ", "length 13"]),
    ("generalized_gravity-list-16", lambda e: generalized_gravity(e["robot"], [0.0] * 16),
     ModelInputError, V, ValueError, ["q = ", "length 16"]),
    ("mechanical_energy-v-nan", lambda e: mechanical_energy(e["robot"], e["q"], _q_with(e["v"], 0, math.nan)),
     ModelInputError, V, ValueError, ["v = ", "nan"]),
    ("frame_sagittal-frame", lambda e: frame_sagittal(e["robot"], e["q"], e["v"], "nose"),
     ModelInputError, V, ValueError, ["frame = 'nose'", "left_foot"]),
    ("standing-ground-nan", lambda e: standing_configuration(e["robot"], ground_height=math.nan),
     ModelInputError, V, ValueError, ["ground_height = nan", "finite"]),
    ("standing-ground-str", lambda e: standing_configuration(e["robot"], ground_height="0.1"),
     ModelInputError, V, ValueError, ["ground_height = '0.1'"]),
    ("standing-leg-length", lambda e: standing_configuration(e["robot"], leg_length=1.5),
     ModelInputError, V, ValueError, ["leg_length = 1.5", "<= 1"]),
    ("standing-swing-side", lambda e: standing_configuration(e["robot"], swing_side="up"),
     ModelInputError, V, ValueError, ["swing_side = 'up'"]),
    ("standing-leg-angles", lambda e: standing_configuration(e["robot"], leg_angles={"middle": 3.0}),
     ModelInputError, V, ValueError, ["leg_angles key = 'middle'"]),
    ("standing-unreachable", lambda e: standing_configuration(e["robot"], ground_height=5.0),
     ModelInputError, V, ValueError, ["ground_height = 5.0", "cannot bring the foot"]),
    ("leg_configuration-side", lambda e: leg_configuration(e["robot"], "top", 0.9),
     ModelInputError, V, ValueError, ["side = 'top'"]),
    ("random_configuration-rng", lambda e: random_configuration(e["robot"], 42),
     errors.AtriasTypeError, T, TypeError, ["rng = 42", "Generator"]),
    ("joint_q-joint", lambda e: e["robot"].joint_q(e["q"], "knee"),
     ModelInputError, V, ValueError, ["joint = 'knee'", "boom_yaw"]),
    ("closure_residuals-q", lambda e: e["robot"].closure_residuals(np.zeros(13)),
     ModelInputError, V, ValueError, ["q = ", "length 13"]),
    ("integrate_passive-duration", lambda e: integrate_passive(e["robot"], e["q"], e["v"], math.nan),
     ModelInputError, V, ValueError, ["duration = nan", "> 0"]),
    ("integrate_passive-q0", lambda e: integrate_passive(e["robot"], e["q"][:13], e["v"], 0.1),
     ModelInputError, V, ValueError, ["q0 = ", "length 13"]),
    ("integrate_passive-held", lambda e: integrate_passive(e["robot"], e["q"], e["v"], 0.1, held=("knee",)),
     ModelInputError, V, ValueError, ["held = ('knee',)", "boom_yaw"]),
    ("load_robot-preset", lambda e: load_robot("nope"),
     PresetError, V, ValueError, ["preset = 'nope'", "paper"]),
    # ---- model: four-bar functions (scalars or arrays)
    ("leg_length_and_angle-nan", lambda e: fourbar.leg_length_and_angle(math.nan, 3.4),
     ModelInputError, V, ValueError, ["theta_front = nan"]),
    ("leg_length_and_angle-array-nan", lambda e: fourbar.leg_length_and_angle([2.9, 2.9], [3.4, math.nan]),
     ModelInputError, V, ValueError, ["theta_back = ", "entry 1 is nan"]),
    ("segment_torques-force-nan", lambda e: fourbar.segment_torques(math.nan, 0.0, 2.9, 3.4),
     ModelInputError, V, ValueError, ["leg_force = nan", "N"]),
    ("leg_force_and_hip_torque-inf", lambda e: fourbar.leg_force_and_hip_torque(1.0, math.inf, 2.9, 3.4),
     ModelInputError, V, ValueError, ["tau_back = inf"]),
    ("segment_angles-angle-nan", lambda e: fourbar.segment_angles(0.9, math.nan),
     ModelInputError, V, ValueError, ["leg_angle = nan"]),
    ("segment_angles-length", lambda e: fourbar.segment_angles(1.2, math.pi),
     ModelInputError, V, ValueError, ["leg_length = 1.2", "[0, 1.0] m"]),
    ("swing_leg_targets-alpha-inf", lambda e: fourbar.swing_leg_targets(math.inf, 1.0, 0.0, 0.1),
     ModelInputError, V, ValueError, ["alpha = inf"]),
    ("virtual_leg-length-nan", lambda e: fourbar.virtual_leg(math.nan, math.pi, 0.0, 0.1),
     ModelInputError, V, ValueError, ["leg_length = nan"]),
    ("force_moment_arm-segment-length", lambda e: fourbar.force_moment_arm(2.9, 3.4, segment_length=-0.5),
     ModelInputError, V, ValueError, ["segment_length = -0.5", "> 0"]),
    ("foot_in_hip_frame-str", lambda e: fourbar.foot_in_hip_frame("a", 3.4),
     ModelInputError, V, ValueError, ["theta_front = 'a'"]),
    ("leg_length_rate-nan", lambda e: fourbar.leg_length_rate(2.9, 3.4, math.nan, 0.0),
     ModelInputError, V, ValueError, ["dtheta_front = nan", "rad/s"]),
    # ---- sim.terrain
    ("FlatTerrain-nan", lambda e: FlatTerrain(math.nan),
     TerrainError, V, ValueError, ["height_m = nan", "finite"]),
    ("FlatTerrain-str", lambda e: FlatTerrain("a"),
     TerrainError, V, ValueError, ["height_m = 'a'"]),
    ("FlatTerrain-none", lambda e: FlatTerrain(None),
     TerrainError, V, ValueError, ["height_m = None"]),
    ("PiecewiseTerrain-heights-nan", lambda e: PiecewiseTerrain((0.0, 1.0), (0.0, math.nan)),
     TerrainError, V, ValueError, ["heights[1] = nan"]),
    ("PiecewiseTerrain-x-str", lambda e: PiecewiseTerrain((0.0, "a"), (0.0, 1.0)),
     TerrainError, V, ValueError, ["x_starts = "]),
    ("PiecewiseTerrain-period-nan", lambda e: PiecewiseTerrain((0.0, 1.0), (0.0, 0.1), period=math.nan),
     TerrainError, V, ValueError, ["period = nan"]),
    ("random_tiles-amplitude", lambda e: random_tiles(2.0, 1.0, amplitude=math.nan),
     TerrainError, V, ValueError, ["amplitude = nan", "< 1"]),
    ("random_tiles-seed", lambda e: random_tiles(2.0, 1.0, seed=-1),
     TerrainError, V, ValueError, ["seed = -1", ">= 0"]),
    ("random_tiles-laps", lambda e: random_tiles(2.0, 1.0, laps=1.5),
     TerrainError, V, ValueError, ["laps = 1.5", "whole number"]),
    ("terrain_from_csv-type", lambda e: terrain_from_csv(5),
     TerrainError, V, ValueError, ["path = 5", "CSV"]),
    # ---- logs: writer
    ("RunWriter-run_dir-int", lambda e: RunWriter(5, metadata={}),
     LogTypeError, T, TypeError, ["run_dir", "5"]),
    ("RunWriter-run_dir-empty", lambda e: RunWriter("", metadata={}),
     RunDirectoryError, V, ValueError, ["run_dir", "non-empty"]),
    ("RunWriter-below-a-file", lambda e: RunWriter(e["root"] / "file" / "run", metadata={}),
     RunDirectoryError, V, ValueError, ["run directory", "file", "not a directory"]),
    ("RunWriter-not-a-run", lambda e: RunWriter(e["root"] / "not_a_run", metadata={}, overwrite=True),
     RunDirectoryError, V, ValueError, ["run directory", "not a run directory"]),
    ("RunWriter-columns-int", lambda e: RunWriter(e["root"] / "c1", metadata={}, columns=5),
     LogTypeError, T, TypeError, ["columns", "5"]),
    ("RunWriter-columns-dtype", lambda e: RunWriter(e["root"] / "c2", metadata={}, columns={"time": "int8"}),
     LogSchemaError, V, ValueError, ["columns", "'int8'", "'time'"]),
    ("RunWriter-flush_every", lambda e: RunWriter(e["root"] / "c3", metadata={}, flush_every=0),
     LogArgumentError, V, ValueError, ["flush_every", "got 0"]),
    ("RunWriter-flush_interval", lambda e: RunWriter(e["root"] / "c4", metadata={}, flush_interval_s=math.nan),
     LogArgumentError, V, ValueError, ["flush_interval_s", "nan"]),
    ("RunWriter-metadata-list", lambda e: RunWriter(e["root"] / "c5", metadata=[("seed", 1)]),
     LogTypeError, T, TypeError, ["metadata", "list"]),
    ("RunWriter-metadata-object", lambda e: RunWriter(e["root"] / "c6", metadata={"controller": object()}),
     LogTypeError, T, TypeError, ["metadata['controller']", "object"]),
    ("RunWriter-compression", lambda e: RunWriter(e["root"] / "c7", metadata={}, compression="lz99"),
     LogArgumentError, V, ValueError, ["compression", "'lz99'"]),
    ("append-list", lambda e: _open_writer(e["root"], "a1").append([0.0, 1.0]),
     LogSchemaError, V, ValueError, ["row", "list"]),
    ("append_many-str", lambda e: _open_writer(e["root"], "a2").append_many("time"),
     LogSchemaError, V, ValueError, ["columns", "str"]),
    ("event-time-nan", lambda e: _open_writer(e["root"], "a3").event(math.nan, "apex"),
     LogSchemaError, V, ValueError, ["time", "nan"]),
    ("close-status", lambda e: _open_writer(e["root"], "a4").close("done"),
     LogArgumentError, V, ValueError, ["status", "'done'", "'completed'"]),
    ("append-after-close", lambda e: _closed_writer(e["root"]).append({"time": 0.0}),
     RunClosedError, R, RuntimeError, ["append", "already closed"]),
    # ---- logs: readers and metrics
    ("read_run-not-a-run", lambda e: read_run(e["root"] / "not_a_run"),
     RunDirectoryError, V, ValueError, ["not_a_run", "metadata.json"]),
    ("read_run-missing", lambda e: read_run(e["root"] / "missing"),
     RunDirectoryError, V, ValueError, ["missing", "does not exist"]),
    ("read_run-int", lambda e: read_run(5),
     LogTypeError, T, TypeError, ["path = 5", "str or pathlib.Path"]),
    ("read_log-columns-str", lambda e: read_run(e["run"]).read_log("time"),
     LogTypeError, T, TypeError, ["columns = 'time'", "list of column names"]),
    ("apex_table-method", lambda e: logs.apex_table(e["log"], method="peaks"),
     LogArgumentError, V, ValueError, ["method", "'peaks'"]),
    ("apex_table-log-type", lambda e: logs.apex_table({"time": [0.0]}),
     LogTypeError, T, TypeError, ["log", "DataFrame"]),
    ("summary_stats-skip", lambda e: logs.summary_stats(e["log"], skip_steps=-1),
     LogArgumentError, V, ValueError, ["skip_steps", "-1"]),
    # ---- smm
    ("smm-stride-params", lambda e: smm.stride("paper", 1.05, 1.5, 0.0, smm.PAPER_POLICY),
     smm.SMMParameterError, V, ValueError, ["params='paper'", "SMMParams"]),
    ("smm-stride-height-str", lambda e: smm.stride(smm.PAPER_PARAMS, "high", 1.5, 0.0, smm.PAPER_POLICY),
     smm.SMMStateError, V, ValueError, ["apex_height='high'"]),
    ("smm-stride_batch-broadcast", lambda e: smm.stride_batch(smm.PAPER_PARAMS, [1.05, 1.06], [1.5] * 3, 0.0,
                                                              smm.PAPER_POLICY),
     smm.SMMStateError, V, ValueError, ["apex_height (2,)", "apex_speed (3,)"]),
    ("smm-stride_batch-energy-nan", lambda e: smm.stride_batch(smm.PAPER_PARAMS, 1.05, 1.5, 0.0, smm.PAPER_POLICY,
                                                               energy_reference="ground", system_energy=math.nan),
     smm.SMMStateError, V, ValueError, ["system_energy = nan"]),
    ("smm-return_map-speed", lambda e: smm.return_map(smm.PAPER_PARAMS, smm.PAPER_POLICY, [1.05], apex_speed="fast"),
     smm.SMMStateError, V, ValueError, ["apex_speed = 'fast'"]),
    ("smm-apex_sequence-grounds", lambda e: smm.apex_sequence(smm.PAPER_PARAMS, smm.PAPER_POLICY, 1.05, 3,
                                                              apex_speed=1.5, grounds=[0.0, 0.0]),
     smm.SMMStateError, V, ValueError, ["grounds", "(3,)"]),
    ("smm-terrain_sequence-seed", lambda e: smm.terrain_sequence(0.1, 10, -1, 1.0),
     smm.SMMParameterError, V, ValueError, ["seed = -1"]),
    ("smm-tolerated_amplitude-tol", lambda e: smm.tolerated_amplitude(smm.PAPER_PARAMS, smm.PAPER_POLICY, 1.05, 1.5,
                                                                      tol=0.0),
     smm.SMMParameterError, V, ValueError, ["tol = 0.0", "> 0"]),
    ("smm-tolerated_step-points", lambda e: smm.tolerated_step(smm.PAPER_PARAMS, smm.PAPER_POLICY, 1.05, 1.5,
                                                               points_per_round=0),
     smm.SMMParameterError, V, ValueError, ["points_per_round = 0"]),
    ("smm-strides_to_converge-tol", lambda e: smm.strides_to_converge([1.0, 1.0], math.nan),
     smm.SMMParameterError, V, ValueError, ["tolerance = nan"]),
    ("smm-deadbeat-n_ground", lambda e: smm.deadbeat_policy(smm.PAPER_PARAMS, 1.057, 1.5, (-0.1, 0.04), n_ground="41"),
     smm.SMMParameterError, V, ValueError, ["n_ground = '41'"]),
    ("smm-params-mass", lambda e: smm.SMMParams(math.nan, 8820.0, 1.0, 9.81),
     smm.SMMParameterError, V, ValueError, ["mass=nan", "> 0"]),
    # ---- viz
    ("export_html-run-int", lambda e: export_html(5),
     VizTypeError, T, TypeError, ["run_dir = 5"]),
    ("export_html-missing", lambda e: export_html(e["root"] / "missing"),
     RunNotFoundError, V, FileNotFoundError, ["run directory", "missing", "does not exist"]),
    ("export_html-not-a-run", lambda e: export_html(e["root"] / "not_a_run"),
     NotARunError, V, ValueError, ["not_a_run", "is not a run directory"]),
    ("export_html-fps-nan", lambda e: export_html(e["run"], e["root"] / "a.html", fps=math.nan),
     VizError, V, ValueError, ["fps = nan", "60"]),
    ("export_html-loop", lambda e: export_html(e["run"], e["root"] / "a.html", loop="yes"),
     VizError, V, ValueError, ["loop = 'yes'"]),
    ("export_html-option", lambda e: export_html(e["run"], e["root"] / "a.html", ground=True),
     VizError, V, ValueError, ["ground", "unknown scene option", "grf"]),
    ("export_html-robot", lambda e: export_html(e["run"], e["root"] / "a.html", robot="atrias"),
     VizTypeError, T, TypeError, ["robot = 'atrias'"]),
    ("export_html-html_path-dir", lambda e: export_html(e["run"], e["root"]),
     OutputPathError, V, OSError, ["html_path", "is a directory"]),
    ("save_summary-dpi", lambda e: save_summary(e["run"], e["root"] / "a.png", dpi=0),
     VizError, V, ValueError, ["dpi = 0", "[10, 1200]"]),
    ("plot_run-log", lambda e: plot_run("log.parquet"),
     VizTypeError, T, TypeError, ["log = 'log.parquet'", "DataFrame"]),
    ("plot_run-metadata", lambda e: plot_run(e["log"], None, ["status"]),
     VizTypeError, T, TypeError, ["metadata = ", "dict"]),
    ("plot_run-no-time", lambda e: plot_run(pd.DataFrame({"com_z": [1.0]})),
     VizError, V, ValueError, ["'time'"]),
]


@pytest.mark.parametrize("name, call, error, base, builtin, fragments", CASES, ids=[c[0] for c in CASES])
def test_bad_input_raises_a_named_error(env, name, call, error, base, builtin, fragments):
    with pytest.raises(error) as info:
        call(env)
    exc = info.value
    assert isinstance(exc, errors.AtriasError) and isinstance(exc, base) and isinstance(exc, builtin)
    message = str(exc)
    assert "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_there_are_enough_cases():
    assert len(CASES) >= 45


# --------------------------------------------------------------------------- the hierarchy

HIERARCHY = [
    ("atrias_pin.model.params", "ParameterError", V, ValueError),
    ("atrias_pin.model.params", "PresetError", V, ValueError),
    ("atrias_pin.model.robot", "ClosureError", V, ValueError),
    ("atrias_pin.model.mjcf", "MjcfExportError", V, ValueError),
    ("atrias_pin.model.errors", "ModelInputError", V, ValueError),
    ("atrias_pin.model.reference", "ReferenceIntegrationError", R, RuntimeError),
    ("atrias_pin.sim.terrain", "TerrainError", V, ValueError),
    ("atrias_pin.sim.actuator_params", "ActuatorParameterError", V, ValueError),
    ("atrias_pin.sim.actuator_params", "CurrentLimitError", V, ValueError),
    ("atrias_pin.sim.actuator_params", "TorqueLimitPresetError", V, ValueError),
    ("atrias_pin.sim.actuators", "ActuatorModeError", V, ValueError),
    ("atrias_pin.sim.plant", "PlantError", R, RuntimeError),
    ("atrias_pin.sim.plant", "PlantInputError", V, ValueError),
    ("atrias_pin.sim.plant_errors", "PlantTypeError", T, TypeError),
    ("atrias_pin.sim.simulator", "SimulationInputError", V, ValueError),
    ("atrias_pin.sim.simulator", "SimulationTypeError", T, TypeError),
    ("atrias_pin.sim.simulator", "SimulatorStateError", R, RuntimeError),
    ("atrias_pin.sim.simulator", "SimulationFinishedError", R, RuntimeError),
    ("atrias_pin.interface", "CommandError", V, ValueError),
    ("atrias_pin.logs.errors", "RunDirectoryError", V, ValueError),
    ("atrias_pin.logs.errors", "LogSchemaError", V, ValueError),
    ("atrias_pin.logs.errors", "LogArgumentError", V, ValueError),
    ("atrias_pin.logs.errors", "LogTypeError", T, TypeError),
    ("atrias_pin.logs.errors", "RunClosedError", R, RuntimeError),
    ("atrias_pin.smm.errors", "SMMError", errors.AtriasError, Exception),
    ("atrias_pin.smm.errors", "SMMParameterError", V, ValueError),
    ("atrias_pin.smm.errors", "SMMStateError", V, ValueError),
    ("atrias_pin.smm.errors", "SMMPolicyError", V, ValueError),
    ("atrias_pin.smm.errors", "SMMGroundRangeError", V, ValueError),
    ("atrias_pin.smm.errors", "SMMSynthesisError", R, RuntimeError),
    ("atrias_pin.viz.errors", "VizError", V, ValueError),
    ("atrias_pin.viz.errors", "VizTypeError", T, TypeError),
    ("atrias_pin.viz.errors", "RunNotFoundError", V, FileNotFoundError),
    ("atrias_pin.viz.errors", "NotARunError", V, ValueError),
    ("atrias_pin.viz.errors", "LogContentError", V, ValueError),
    ("atrias_pin.viz.errors", "OutputPathError", V, OSError),
    ("atrias_pin.viz.errors", "PortInUseError", V, OSError),
    ("atrias_pin.viz.browser", "BrowserError", R, RuntimeError),
]


@pytest.mark.parametrize("module, name, base, builtin", HIERARCHY, ids=[h[1] for h in HIERARCHY])
def test_error_classes_subclass_the_base_and_the_builtin(module, name, base, builtin):
    import importlib

    cls = getattr(importlib.import_module(module), name)
    assert issubclass(cls, errors.AtriasError) and issubclass(cls, base) and issubclass(cls, builtin)


# --------------------------------------------------------------------------- good inputs still work

def test_array_likes_of_the_right_length_are_accepted(env):
    robot, q, v = env["robot"], env["q"], env["v"]
    reference = stance_terms(robot, q, v, "left")
    for q_like, v_like in ((list(q), list(v)), (tuple(q), tuple(v)), (q.astype(np.float32), v.astype(int))):
        terms = stance_terms(robot, q_like, v_like, "left")
        np.testing.assert_allclose(terms.M, reference.M, rtol=1e-6, atol=1e-6)
    c = com_state(robot, list(q), list(v))
    assert math.isfinite(c.x) and c.vx == 0.0
    assert np.allclose(full_configuration(robot, list(independent_coordinates(robot, list(q)))), q)


def test_exact_float_vectors_take_the_fast_path():
    x = np.linspace(0.0, 1.0, 17)
    assert as_vector("q", x, 17) is x  # no copy for the per-tick callers
    assert as_vector("q", [0, 1, 2], 3).dtype == np.float64


def test_fourbar_keeps_its_scalar_and_array_results():
    L, phi = fourbar.leg_length_and_angle(2.9, 3.4)
    assert np.ndim(L) == 0 and math.isfinite(float(L))
    L, phi = fourbar.leg_length_and_angle(np.array([2.9, 2.8]), np.array([3.4, 3.5]))
    assert L.shape == (2,)


# --------------------------------------------------------------------------- command line

@pytest.mark.parametrize("args, fragments", [
    (["plot", "{root}/missing"], ["does not exist"]),
    (["plot", "{root}/file"], ["is not a run directory"]),
    (["plot", "{root}/not_a_run"], ["is not a run directory", "metadata.json"]),
    (["plot", "{run}", "--out", "{root}"], ["--out", "is a directory"]),
    (["plot", "{run}", "--out", "{root}/file/summary.png"], ["--out", "is a file, not a directory"]),
    (["plot", "{run}", "--dpi", "5"], ["--dpi"]),
    (["view", "{run}", "--fps", "nan"], ["fps = nan"]),
    (["view", "{run}", "--start", "nan"], ["start = nan"]),
    (["view", "{run}", "--start", "0.4", "--end", "0.1"], ["start <= end"]),
    (["view", "{run}", "--html", "{root}"], ["--html", "is a directory"]),
    (["model", "--preset", "{root}/file"], ["preset", "unknown"]),
], ids=["plot-missing", "plot-file", "plot-not-a-run", "plot-out-dir", "plot-out-below-file",
        "plot-dpi", "view-fps-nan", "view-start-nan", "view-start-after-end", "view-html-dir",
        "model-preset-file"])
def test_command_line_bad_inputs_exit_2_with_one_line(env, args, fragments):
    args = [a.format(root=env["root"], run=env["run"]) for a in args]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    text = result.output.strip()
    for fragment in fragments:
        assert fragment in text, (fragment, text)


def test_plot_survives_malformed_actuator_metadata(env, tmp_path):
    """A run whose actuator metadata is garbage still plots (default limit lines), exit 0."""
    import json
    import shutil

    run = tmp_path / "run"
    shutil.copytree(env["run"], run)
    meta = json.loads((run / "metadata.json").read_text())
    meta["actuator_parameters"] = {"mode": "sea", "derived": {"sagittal_torque_limit": "lots"}}
    meta["torque_limit"] = "no-such-preset"
    (run / "metadata.json").write_text(json.dumps(meta))
    result = CliRunner().invoke(main, ["plot", str(run), "--out", str(tmp_path / "s.png"), "--dpi", "30"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"
