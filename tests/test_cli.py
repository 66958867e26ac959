"""The atrias command line: happy paths and one-line errors with exit code 2."""

import pytest
from click.testing import CliRunner

from atrias_pin.cli import main


def test_model_prints_dof_and_masses():
    r = CliRunner().invoke(main, ["model"])
    assert r.exit_code == 0, r.output
    assert "13 independent DOF" in r.output and "58.1876 kg" in r.output


def test_run_writes_a_run_directory(tmp_path):
    out = tmp_path / "run"
    r = CliRunner().invoke(main, ["run", "--duration", "0.2", "--terrain", "flat", "--out", str(out),
                                  "--quiet", "--no-html", "--no-plot"])
    assert r.exit_code == 0, r.output
    assert "status: completed" in r.output
    assert (out / "log.parquet").exists() and (out / "metadata.json").exists()


def test_bad_inputs_exit_2_without_traceback(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    bad_csv = tmp_path / "t.csv"
    bad_csv.write_text("x,height\n0,0\n")
    cases = [
        ["run", "--duration", "0"],
        ["run", "--dt", "0.0003"],
        ["run", "--terrain", "mars"],
        ["run", "--terrain", str(bad_csv), "--quiet"],
        ["run", "--out", str(blocker / "run"), "--quiet", "--duration", "0.1"],
        ["model", "--preset", "nope"],
        ["run", "--seed", "-5", "--quiet"],
        ["run", "--terrain", "flat", "--amplitude", "0.1"],
        ["run", "--actuators", "ideal", "--torque-limit", "upgrade-700"],
        ["run", "--controller", "nope"],
        ["run", "--controller", "stand", "--policy", "paper"],
        ["run", "--start", "flying"],
        ["run", "--controller", "hop", "--start", "running"],
    ]
    for args in cases:
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 2, (args, r.output)
        assert "Traceback" not in r.output
        assert r.output.strip(), args
        assert len(r.output.strip().splitlines()) == 1, (args, r.output)


def test_option_errors_name_the_parameter_and_the_value():
    for args, expected in [
        (["run", "--seed", "-5"], "seed = -5: must be a whole number >= 0"),
        (["run", "--terrain", "flat", "--amplitude", "0.1"], "amplitude = 0.1 does not apply to terrain 'flat'"),
        (["run", "--actuators", "ideal", "--torque-limit", "upgrade-700"],
         "torque_limit = 'upgrade-700' does not apply to actuators 'ideal'"),
        (["run", "--controller", "nope"], "controller = 'nope': unknown; available: 'hop', 'run', 'stand'"),
    ]:
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 2 and expected in r.output, (args, r.output)


def test_existing_run_directory_says_use_overwrite(tmp_path):
    out = tmp_path / "run"
    args = ["run", "--duration", "0.05", "--terrain", "flat", "--out", str(out), "--quiet", "--no-html",
            "--no-plot"]
    assert CliRunner().invoke(main, args).exit_code == 0
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and "use --overwrite" in r.output and "overwrite=True" not in r.output, r.output
    r = CliRunner().invoke(main, args + ["--overwrite"])
    assert r.exit_code == 0 and "status: completed" in r.output, r.output


def _default_sigint():
    """In the child, before exec: SIGINT back to its default, so that Python installs its Ctrl-C
    handler even when the tests run with SIGINT ignored (a shell's `cmd &` without job control,
    nohup), which the child would otherwise inherit."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_on_the_command_line_leaves_an_interrupted_run(tmp_path):
    """A real SIGINT to `atrias run`: exit code 130, and the run directory reads back with status
    'interrupted' and the rows simulated so far."""
    import json
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "atrias_pin.cli", "run", "--duration", "60",
                             "--terrain", "flat", "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    deadline = time.time() + 60
    while not (out / "metadata.json").exists() and time.time() < deadline:
        time.sleep(0.1)
    time.sleep(1.5)  # let it simulate a little
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["status"] == "interrupted"
    from atrias_pin.logs import read_run

    run = read_run(out)
    assert run.status == "interrupted" and len(run.log) > 10


def test_sigterm_on_the_command_line_leaves_a_terminated_run(tmp_path):
    """A real SIGTERM to `atrias run`: exit code 143, and the run directory reads back with status
    'terminated' (reason naming SIGTERM and the time) and the rows simulated so far."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "atrias_pin.cli", "run", "--duration", "60",
                             "--terrain", "flat", "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (out / "metadata.json").exists() and time.time() < deadline:
        time.sleep(0.1)
    time.sleep(1.5)  # let it simulate a little
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    from atrias_pin.logs import read_run

    run = read_run(out)
    assert run.status == "terminated" and run.complete and len(run.log) > 10
    assert "SIGTERM" in run.status_reason and "t = " in run.status_reason
    assert not (out / "animation.html").exists()  # asked to stop: no extras



@pytest.mark.parametrize("args, fragment", [
    (["run", "--duration", "abc"], "'abc' is not a valid float"),
    (["run", "--duration", "nan"], "duration = nan"),
    (["run", "--duration", "inf"], "duration = inf"),
    (["run", "--seed", "1.5"], "'1.5' is not a valid integer"),
    (["run", "--dt", "0"], "sim.dt = 0.0: must be > 0"),
    (["run", "--dt", "nan"], "sim.dt = nan"),
    (["run", "--dt", "1"], "must divide sim.control_dt"),
    (["run", "--amplitude", "nan"], "amplitude = nan"),
    (["run", "--amplitude", "2"], "amplitude = 2.0"),
    (["run", "--terrain", "{tmp}/missing.csv"], "no such file"),
    (["run", "--terrain", "{tmp}/nan.csv"], "height = 'nan' must be finite"),
    (["run", "--preset", "{tmp}/missing.toml"], "preset = "),
    (["run", "--preset", "{tmp}/broken.toml"], "not valid TOML"),
    (["run", "--controller", "run", "--policy", "nope"], "policy = 'nope': unknown"),
    (["run", "--torque-limit", "nope"], "torque_limit = 'nope': unknown"),
    (["run", "--actuators", "magic"], "'magic' is not one of"),
    (["run", "--control", "hopdesired=1"], "must be TABLE.KEY=VALUE"),
    (["run", "--control", "hop.desired_speed=fast"], "is not a TOML value"),
    (["run", "--control", "hop.nope=1"], "control.hop: unknown keys ['nope']"),
    (["run", "--controller", "stand", "--control", "hop.desired_speed=1"], "does not apply to controller 'stand'"),
    (["sweep", "{tmp}/missing.toml", "--out", "{tmp}/sweep"], "no such file"),
    (["sweep", "{tmp}/broken.toml", "--out", "{tmp}/sweep"], "not valid TOML"),
    (["model", "--preset", "{tmp}/broken.toml"], "not valid TOML"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_more_bad_inputs_exit_2_without_traceback(tmp_path, args, fragment):
    """Each bad value gives exit code 2 and a message without a traceback (--debug shows one)."""
    (tmp_path / "nan.csv").write_text("x_start,height\n0,nan\n")
    (tmp_path / "broken.toml").write_text("[grid\n")
    args = [a.format(tmp=tmp_path) for a in args]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, (args, r.output)
    assert "Traceback" not in r.output and (r.exception is None or isinstance(r.exception, SystemExit))
    assert fragment in r.output, (fragment, r.output)
    assert not (tmp_path / "sweep").exists()


def test_debug_shows_the_traceback():
    r = CliRunner().invoke(main, ["--debug", "run", "--duration", "nan"])
    assert r.exit_code != 0 and isinstance(r.exception, ValueError) and "duration = nan" in str(r.exception)


def test_stances_prints_each_stance_and_writes_csv(tmp_path):
    """atrias stances on a 1.2 s run from the flying start: one line per completed stance, the
    summary, and a CSV with every column of logs.stance_table; a missing run exits 2 in one line."""
    import pandas as pd

    from atrias_pin.logs.stances import STANCE_COLUMNS

    out = tmp_path / "run"
    r = CliRunner().invoke(main, ["run", "--duration", "1.2", "--out", str(out), "--no-html", "--no-plot",
                                  "--quiet"])
    assert r.exit_code == 0, r.output
    csv = tmp_path / "s.csv"
    r = CliRunner().invoke(main, ["stances", str(out), "--csv", str(csv)])
    assert r.exit_code == 0, r.output
    table = pd.read_csv(csv)
    assert list(table.columns) == list(STANCE_COLUMNS) and len(table) >= 2
    assert f"{len(table)} stances in" in r.output and "mean +- sd" in r.output
    assert len([line for line in r.output.splitlines() if line.strip().startswith(("left", "right"))]) == len(table)
    r = CliRunner().invoke(main, ["stances", str(tmp_path / "nothing")])
    assert r.exit_code == 2 and "does not exist" in r.output and "Traceback" not in r.output
