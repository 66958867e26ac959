"""`atrias view` and `atrias plot`: outputs, one-line errors with exit code 2, help."""

import socket

import pytest
from click.testing import CliRunner

from atrias_pin.viz.cli import plot_command, view_command
from atrias_pin.viz.synthetic import write_synthetic_run


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, robot):
    return write_synthetic_run(tmp_path_factory.mktemp("viz_cli") / "run", robot, duration=1.0,
                               rate=200.0)


def _invoke(command, args):
    return CliRunner().invoke(command, [str(a) for a in args])


def _assert_one_line_error(result, *fragments):
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("atrias: error: "), result.output
    assert "Traceback" not in result.output
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def test_view_writes_animation_html_in_the_run_by_default(run_dir):
    result = _invoke(view_command, [run_dir, "--fps", 10])
    assert result.exit_code == 0, result.output
    path = run_dir / "animation.html"
    assert result.output.splitlines()[0] == str(path)
    assert "new MeshCat.Viewer" in path.read_text()


def test_view_html_option_and_playback_options(run_dir, tmp_path):
    out = tmp_path / "slow.html"
    result = _invoke(view_command, [run_dir, "--html", out, "--speed", 0.5, "--fps", 12,
                                    "--camera", "fixed"])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert '"speed": 0.5' in text and '"fps": 12.0' in text and '"camera": "fixed"' in text
    assert '"n_frames": 25' in text  # 1 s of run at half speed, 12 fps


def test_plot_writes_summary_png(run_dir, tmp_path):
    result = _invoke(plot_command, [run_dir])
    assert result.exit_code == 0, result.output
    assert result.output.strip() == str(run_dir / "summary.png")
    assert (run_dir / "summary.png").read_bytes()[:4] == b"\x89PNG"
    result = _invoke(plot_command, [run_dir, "--out", tmp_path / "f.png", "--dpi", 40])
    assert result.exit_code == 0 and (tmp_path / "f.png").stat().st_size > 1000


@pytest.mark.parametrize("command", [view_command, plot_command])
def test_missing_and_non_run_directories(command, tmp_path):
    _assert_one_line_error(_invoke(command, [tmp_path / "nope"]), "does not exist",
                           str(tmp_path / "nope"))
    _assert_one_line_error(_invoke(command, [tmp_path]), "is not a run directory",
                           "metadata.json")
    (tmp_path / "metadata.json").write_text("{not json")
    _assert_one_line_error(_invoke(command, [tmp_path]), "metadata.json")


def test_unwritable_outputs(run_dir, tmp_path):
    blocker = tmp_path / "regular_file"
    blocker.write_text("x")
    _assert_one_line_error(_invoke(view_command, [run_dir, "--html", blocker / "a.html"]),
                           "--html", "is a file, not a directory")
    _assert_one_line_error(_invoke(plot_command, [run_dir, "--out", blocker / "a.png"]),
                           "--out", "is a file, not a directory")


def test_bad_values(run_dir):
    _assert_one_line_error(_invoke(view_command, [run_dir, "--fps", 240]), "fps = 240", "60")
    _assert_one_line_error(_invoke(view_command, [run_dir, "--speed", -1]), "speed = -1")
    _assert_one_line_error(_invoke(view_command, [run_dir, "--port", 7001]), "--port",
                           "only with --serve")


def test_serve_on_a_port_in_use(run_dir):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        result = _invoke(view_command, [run_dir, "--serve", "--port", port, "--fps", 5])
    _assert_one_line_error(result, f"port {port}", "already in use")


@pytest.mark.parametrize("command", [view_command, plot_command])
def test_help_has_an_example(command):
    result = _invoke(command, ["--help"])
    assert result.exit_code == 0
    assert "Examples:" in result.output and "atrias " + command.name + " runs/" in result.output
