"""Command line pieces of the viewer: ``atrias view`` and ``atrias plot``.

``view_command`` and ``plot_command`` are click commands, registered in the ``atrias`` group by
:mod:`atrias_pin.cli`. Errors (missing run directory, a directory that is not a run, an unwritable
output, a port in use, bad values) print one ``atrias: error: ...`` line and exit with code 2.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .errors import VizError

__all__ = ["view_command", "plot_command", "ViewerCommandError"]


class ViewerCommandError(click.ClickException):
    """A one-line error of the viewer commands; exit code 2. Printed as ``atrias: error: ...``,
    as the other commands print theirs."""

    exit_code = 2

    def show(self, file=None) -> None:
        click.echo(f"atrias: error: {self.format_message()}", err=True, file=file)


_OPTION_NAMES = (("html_path ", "--html "), ("png_path ", "--out "))


def _run(action):
    try:
        return action()
    except VizError as exc:
        message = str(exc)
        for parameter, option in _OPTION_NAMES:  # name the command line option, not the argument
            if message.startswith(parameter):
                message = option + message[len(parameter):]
        raise ViewerCommandError(message) from None


def _size(path: Path) -> str:
    n = path.stat().st_size
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.0f} kB"


@click.command("view", epilog="""\b
Examples:
  atrias view runs/flat                      # writes runs/flat/animation.html
  atrias view runs/flat --html /tmp/a.html --speed 0.25 --fps 30
  atrias view runs/flat --serve --port 7000  # then, on your laptop:
      ssh -N -L 7000:127.0.0.1:7000 user@workstation
      and open http://127.0.0.1:7000/
""")
@click.argument("run", type=click.Path(path_type=Path))
@click.option("--html", "html_path", type=click.Path(path_type=Path), default=None,
              help="Write the self-contained replay to this file (default: RUN/animation.html "
                   "when --serve is not given).")
@click.option("--serve", is_flag=True, help="Serve the replay over HTTP until Ctrl-C.")
@click.option("--host", default=None,
              help="Address the server listens on (default 127.0.0.1: this machine only; use an "
                   "SSH tunnel from elsewhere).")
@click.option("--port", type=int, default=None, help="Server port (default 7000).")
@click.option("--fps", type=float, default=30.0, show_default=True,
              help="Animation frames per second of playback (at most 60).")
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Playback speed: simulation seconds per second (0.25 = four times slower).")
@click.option("--start", type=float, default=None, help="First simulation time shown (s).")
@click.option("--end", type=float, default=None, help="Last simulation time shown (s).")
@click.option("--camera", type=click.Choice(["follow", "fixed"]), default="follow",
              show_default=True, help="Follow the robot, or look at the whole boom circle.")
def view_command(run: Path, html_path: Path | None, serve: bool, host: str | None,
                 port: int | None, fps: float, speed: float, start: float | None,
                 end: float | None, camera: str) -> None:
    """Replay run directory RUN in 3-D (meshcat): a self-contained HTML file that any browser
    opens with no server and no network, or a small viewer server (--serve)."""
    from .html import export_html
    from .runs import open_run
    from .server import serve as serve_run

    if not serve and (host is not None or port is not None):
        raise ViewerCommandError("--host and --port apply only with --serve")
    options = dict(fps=fps, speed=speed, start=start, end=end, camera=camera)
    _run(lambda: open_run(run))  # a missing or non-run directory fails before any work
    if html_path is not None or not serve:
        written = _run(lambda: export_html(run, html_path, **options))
        click.echo(str(written))
        click.echo(f"  {_size(written)}; open it in any browser (no server needed)", err=True)
    if serve:
        _run(lambda: serve_run(run, host or "127.0.0.1", 7000 if port is None else port, **options))


@click.command("plot", epilog="""\b
Examples:
  atrias plot runs/flat                      # writes runs/flat/summary.png
  atrias plot runs/rough --out figures/rough.png
""")
@click.argument("run", type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="PNG file to write (default: RUN/summary.png).")
@click.option("--dpi", type=click.IntRange(30, 600), default=100, show_default=True,
              help="Resolution of the PNG (dots per inch; the figure is 12 x 12 in).")
def plot_command(run: Path, out: Path | None, dpi: int) -> None:
    """Plot run directory RUN like the paper's Figs. 9-11: apex height and speed per step (mean
    +- std), terrain, leg angle vs the swing-leg policy, vertical GRF, motor torques against their
    limits, energy and its target."""
    from .plots import save_summary

    written = _run(lambda: save_summary(run, out, dpi=dpi))
    click.echo(str(written))


def main(argv=None) -> None:  # pragma: no cover - convenience for `python -m atrias_pin.viz.cli`
    group = click.Group("atrias-viz", commands={"view": view_command, "plot": plot_command})
    group.main(args=argv, prog_name="atrias", standalone_mode=True)


if __name__ == "__main__":  # pragma: no cover
    main(sys.argv[1:])
