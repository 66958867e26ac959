"""The atrias command line: happy paths and one-line errors with exit code 2."""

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
    ]
    for args in cases:
        r = CliRunner().invoke(main, args)
        assert r.exit_code == 2, (args, r.output)
        assert "Traceback" not in r.output
        assert r.output.strip(), args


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
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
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
