"""Run figures: the paper's panels, each with the log's data in it."""

import copy

import numpy as np
import pandas as pd
import pytest

from atrias_pin.logs import apex_table
from atrias_pin.viz.errors import NotARunError, OutputPathError
from atrias_pin.viz.plots import PANELS, plot_run, save_summary
from atrias_pin.viz.runs import open_run
from atrias_pin.viz.synthetic import write_synthetic_run

TILES = {"kind": "tiles", "tile_length": 0.5, "heights": [0.0, 0.05, -0.04, 0.03] * 10, "x0": 0.5}


@pytest.fixture(scope="module")
def run(tmp_path_factory, robot):
    path = write_synthetic_run(tmp_path_factory.mktemp("viz_plots") / "run", robot, duration=2.5,
                               rate=400.0, terrain=TILES)
    return open_run(path)


def _axes(fig):
    return {ax.get_label(): ax for ax in fig.axes}


def _line(ax, gid):
    lines = [ln for ln in ax.get_lines() if ln.get_gid() == gid]
    assert len(lines) == 1, (gid, [ln.get_gid() for ln in ax.get_lines()])
    return lines[0]


def _texts(ax):
    return " ".join(t.get_text() for t in ax.texts) + " " + ax.get_title()


def test_the_figure_has_the_paper_panels(run):
    fig = plot_run(run.log, run.events, run.metadata)
    assert list(_axes(fig)) == list(PANELS)
    assert fig.canvas.get_default_filetype() == "png"
    assert type(fig.canvas).__name__ == "FigureCanvasAgg"


def test_per_step_panels_show_the_apex_table_with_mean_and_std(run):
    axes = _axes(plot_run(run.log, run.events, run.metadata))
    apex = apex_table(run.log, run.events)
    assert len(apex) >= 5
    for panel, column, gid, unit in (("apex_height", "com_z", "apex.com_z", "m"),
                                     ("forward_speed", "com_vx", "apex.com_vx", "m/s")):
        line = _line(axes[panel], gid)
        np.testing.assert_array_equal(line.get_xdata(), apex["step"])
        np.testing.assert_allclose(line.get_ydata(), apex[column])
        mean = _line(axes[panel], f"{gid}.mean").get_ydata()[0]
        assert mean == pytest.approx(apex[column].mean())
        std = apex[column].std(ddof=1)
        assert f"{apex[column].mean():.3f} ± {std:.3f} {unit}" in axes[panel].get_title()


def test_time_panels_hold_the_log_columns(run):
    log = run.log
    axes = _axes(plot_run(log, run.events, run.metadata))
    t = log["time"].to_numpy()
    for panel, columns in (("terrain", ["terrain_height.left", "terrain_height.right"]),
                           ("grf_z", ["grf.left.z", "grf.right.z"]),
                           ("motor_torque", [c for c in log.columns if c.startswith("tau.")])):
        assert len(columns) >= 2
        for c in columns:
            line = _line(axes[panel], c)
            np.testing.assert_array_equal(line.get_xdata(), t)
            np.testing.assert_array_equal(line.get_ydata(), log[c].to_numpy())
    # leg angle: the policy and the virtual leg, in flight only
    flight = (log["contact.left"] == "none") & (log["contact.right"] == "none")
    for c in ("ctrl.alpha", "ctrl.alpha_desired"):
        y = _line(axes["leg_angle"], c).get_ydata()
        np.testing.assert_array_equal(y[flight], log[c][flight])
        assert np.all(np.isnan(y[~flight]))
    energy = _line(axes["energy"], "energy").get_ydata()
    np.testing.assert_array_equal(energy, log["ctrl.energy"])
    np.testing.assert_array_equal(_line(axes["energy"], "ctrl.energy_target").get_ydata(),
                                  log["ctrl.energy_target"])


def test_torque_limits_come_from_the_metadata(run):
    axes = _axes(plot_run(run.log, run.events, run.metadata))
    assert _line(axes["motor_torque"], "limit").get_ydata()[0] == 300.0
    assert _line(axes["motor_torque"], "-limit").get_ydata()[0] == -300.0
    upgraded = copy.deepcopy(run.metadata)
    upgraded["parameters"]["robot"]["limits"]["sagittal_torque"] = 700.0
    axes = _axes(plot_run(run.log, run.events, upgraded))
    assert _line(axes["motor_torque"], "limit").get_ydata()[0] == 700.0
    axes = _axes(plot_run(run.log, run.events, {}))  # nothing said: the paper's 300 N m
    assert _line(axes["motor_torque"], "limit").get_ydata()[0] == 300.0


def test_missing_signals_are_said_not_drawn(run):
    log = run.log.drop(columns=["ctrl.alpha", "ctrl.alpha_desired", "ctrl.energy",
                                "ctrl.energy_target", "grf.left.z", "grf.right.z"])
    metadata = {"parameters": {"smm": {"mass": 61.0, "gravity": 9.0, "energy": 500.0}}}
    axes = _axes(plot_run(log, run.events, metadata))
    assert "no swing-leg policy in this run" in _texts(axes["leg_angle"])
    assert not axes["leg_angle"].get_lines()
    assert "no grf.<side>.z columns" in _texts(axes["grf_z"])
    # energy computed from the COM with the metadata's m and g_eff, and the metadata's target
    expected = 0.5 * 61.0 * (log["com_vx"] ** 2 + log["com_vz"] ** 2) + 61.0 * 9.0 * log["com_z"]
    np.testing.assert_allclose(_line(axes["energy"], "energy").get_ydata(), expected)
    assert _line(axes["energy"], "energy_target").get_ydata()[0] == 500.0
    # without metadata: the paper's SMM m = 60 kg, g = 9.81, said in the legend
    axes = _axes(plot_run(log, run.events, None))
    expected = 0.5 * 60 * (log["com_vx"] ** 2 + log["com_vz"] ** 2) + 60 * 9.81 * log["com_z"]
    np.testing.assert_allclose(_line(axes["energy"], "energy").get_ydata(), expected)
    assert "default" in _line(axes["energy"], "energy").get_label()


def test_no_flight_no_apex(run):
    standing = pd.DataFrame({"time": np.linspace(0, 1, 50), "com_z": np.full(50, 1.0),
                             "com_vx": np.zeros(50)})
    axes = _axes(plot_run(standing, None, {}))
    assert "no flight phase" in _texts(axes["apex_height"])
    assert "no swing-leg policy" in _texts(axes["leg_angle"])


def test_save_summary_writes_a_png(run, tmp_path):
    path = save_summary(run.path, tmp_path / "s.png", dpi=50)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == (600, 600)  # 12 x 12 in at 50 dpi
    with pytest.raises(NotARunError):
        save_summary(tmp_path, tmp_path / "t.png")
    with pytest.raises(OutputPathError, match="is a file, not a directory"):
        save_summary(run.path, path / "t.png")


# --------------------------------------------------------------------------- limits of real runs

@pytest.fixture(scope="module")
def simulated_runs(tmp_path_factory, robot):
    """Three short simulator runs: SEA actuators with the paper-300 and upgrade-700 torque-limit
    presets, and ideal torque sources (metadata as `atrias run` writes it)."""
    from atrias_pin.control import StandingController
    from atrias_pin.sim import FlatTerrain, simulate
    from atrias_pin.sim.actuators import make_actuators

    root = tmp_path_factory.mktemp("viz_limits")
    runs = {}
    for name, mode, preset in (("paper-300", "sea", "paper-300"), ("upgrade-700", "sea", "upgrade-700"),
                               ("ideal", "ideal", "paper-300")):
        acts = make_actuators(robot, mode, torque_limit=preset)
        simulate(robot, StandingController(), FlatTerrain(), duration=0.02, out_dir=root / name,
                 actuators=acts, metadata={"torque_limit": preset if mode == "sea" else None,
                                           "actuator_parameters": acts.to_dict()})
        runs[name] = open_run(root / name)
    return runs


@pytest.mark.parametrize("preset, sagittal, abduction", [("paper-300", 300.0, 60 * 0.184 * 57 * 0.9),
                                                         ("upgrade-700", 700.0, 566.352)])
def test_limit_lines_are_the_run_actuator_preset(simulated_runs, preset, sagittal, abduction):
    run = simulated_runs[preset]
    ax = _axes(plot_run(run.log, run.events, run.metadata))["motor_torque"]
    assert _line(ax, "limit").get_ydata()[0] == pytest.approx(sagittal)
    assert _line(ax, "-limit").get_ydata()[0] == pytest.approx(-sagittal)
    assert _line(ax, "abduction_limit").get_ydata()[0] == pytest.approx(abduction)
    assert _line(ax, "-abduction_limit").get_ydata()[0] == pytest.approx(-abduction)
    # not the model's robot.limits (300 / 86 N m), which the metadata also holds
    assert run.metadata["parameters"]["robot"]["limits"]["abduction_torque"] == 86.0
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert f"limit ±{sagittal:.4g} N·m ({preset})" in labels
    assert not [ln for ln in ax.get_lines() if ln.get_gid() == "no_limit"]


def test_ideal_actuators_have_no_limit_lines(simulated_runs):
    run = simulated_runs["ideal"]
    fig = plot_run(run.log, run.events, run.metadata)
    ax = _axes(fig)["motor_torque"]
    gids = [ln.get_gid() for ln in ax.get_lines()]
    assert not {"limit", "-limit", "abduction_limit", "-abduction_limit"} & set(gids)
    assert "no limit (ideal actuators)" in [t.get_text() for t in ax.get_legend().get_texts()]
    assert "no limit" in _texts(_axes(fig)["summary"])


def test_torque_limit_sources():
    from atrias_pin.viz.plots import torque_limit, torque_limits

    assert torque_limits({"actuators": "ideal"}).limited is False
    assert torque_limit({"actuator_parameters": {"mode": "ideal"}}) is None
    named = torque_limits({"torque_limit": "upgrade-700", "actuator_parameters": {"mode": "sea"}})
    assert (named.sagittal, named.source) == (pytest.approx(700.0), "upgrade-700")
    assert named.abduction == pytest.approx(566.352)
    legacy = {"parameters": {"robot": {"limits": {"sagittal_torque": 300.0, "abduction_torque": 86.0}}}}
    assert torque_limits(legacy) == torque_limits(legacy).__class__(300.0, 86.0, "robot.limits")
    assert torque_limits({}).sagittal == 300.0 and torque_limits({}).abduction is None


def test_the_energy_panel_draws_the_running_controllers_target(tmp_path, robot):
    """The running controller logs its energy target as ctrl.target_energy; the panel draws that
    column (it once looked only for ctrl.energy_target / ctrl.energy_desired and drew none)."""
    from atrias_pin.sim import simulate

    result = simulate(robot, "run", "flat", duration=0.3, out_dir=tmp_path / "run")
    run = open_run(result.path)
    assert "ctrl.target_energy" in run.log.columns
    axes = _axes(plot_run(run.log, run.events, run.metadata))
    line = _line(axes["energy"], "ctrl.target_energy")
    np.testing.assert_array_equal(line.get_ydata(), run.log["ctrl.target_energy"].to_numpy())
    assert np.isfinite(line.get_ydata()).all() and line.get_ydata().min() > 0  # J
    assert "target (ctrl.target_energy)" in [t.get_text() for t in axes["energy"].get_legend().get_texts()]
    summary = _texts(axes["summary"])
    for text in ("controller: run", "actuators: sea", "torque limit 300 N·m", "terrain: flat"):
        assert text in summary, (text, summary)


def test_step_axes_have_whole_number_ticks_and_legends_off_the_points(run):
    axes = _axes(plot_run(run.log, run.events, run.metadata))
    for panel in ("apex_height", "forward_speed"):
        ticks = axes[panel].get_xticks()
        assert np.all(ticks == np.round(ticks)), ticks
        legend = axes[panel].get_legend()
        assert legend.get_bbox_to_anchor().y0 >= axes[panel].bbox.y1  # above the axes
