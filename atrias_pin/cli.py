"""The ``atrias`` command line: a thin shell over the library.

Errors are one clear line on stderr and exit code 2 (``--debug`` shows the traceback).
"""

from __future__ import annotations

import datetime as _dt
import sys
from pathlib import Path

import click

_DEBUG = False


class _Group(click.Group):
    """Turns library errors (ValueError and friends) into one-line usage errors, exit code 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (click.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise
        except (ValueError, FileNotFoundError, PermissionError, OSError) as exc:
            if _DEBUG:
                raise
            click.echo(f"atrias: error: {exc}", err=True)
            ctx.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")
@click.version_option(package_name="atrias-pin")
def main(debug: bool) -> None:
    """ATRIAS biped on its boom: model, simulator, viewer.

    \b
    Examples:
      atrias model                 # DOF, masses, closures, parameter sources
      atrias run --duration 10     # simulate, write runs/<timestamp>/
      atrias view runs/<run> --html out.html
    """
    global _DEBUG
    _DEBUG = debug


@main.command("model")
@click.option("--preset", default="paper", show_default=True, help="Parameter preset name or TOML path.")
def model_command(preset: str) -> None:
    """Print the model: DOF, masses, closures, effective point mass, parameter sources.

    \b
    Example:
      atrias model --preset paper
    """
    from .model import load_robot

    click.echo(load_robot(preset).summary())


@main.command("run")
@click.option("--duration", default=10.0, show_default=True, type=float, help="Simulated time (s).")
@click.option("--seed", default=0, show_default=True, type=int, help="Noise and terrain seed.")
@click.option("--terrain", "terrain_spec", default="tiles", show_default=True,
              help="flat, tiles (random tiles, +-20% of l0) or a CSV file with x_start,height.")
@click.option("--amplitude", default=0.2, show_default=True, type=float,
              help="Tile height amplitude as a fraction of the leg rest length (tiles only).")
@click.option("--out", "out_dir", default=None, type=click.Path(path_type=Path),
              help="Run directory (default runs/<timestamp>/).")
@click.option("--dt", default=None, type=float, help="Plant step (s); must divide the 1 ms control period.")
@click.option("--preset", default="paper", show_default=True, help="Parameter preset.")
@click.option("--no-html", is_flag=True, help="Do not write animation.html.")
@click.option("--no-plot", is_flag=True, help="Do not write summary.png.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--actuators", "actuator_mode", default="sea", show_default=True,
              type=click.Choice(["ideal", "sea"]),
              help="sea: series-elastic actuators with motor electrics, friction and limits (ATRIAS); "
                   "ideal: torque sources on the segments, no limits.")
@click.option("--torque-limit", "torque_limit", default="paper-300", show_default=True,
              help="Torque-limit preset of the sea actuators: paper-300, upgrade-700 (or code-60A, "
                   "code-140A, sim-200A).")
def run_command(duration, seed, terrain_spec, amplitude, out_dir, dt, preset, no_html, no_plot, quiet,
                actuator_mode, torque_limit):
    """Simulate ATRIAS with the best controller available (today: standing) and write a run.

    \b
    Examples:
      atrias run                              # paper's rough terrain, 10 s
      atrias run --terrain flat --duration 30 --out runs/flat30
      atrias run --terrain profile.csv --seed 3
      atrias run --actuators sea --torque-limit upgrade-700
    """
    from .control import StandingController
    from .model import load_robot
    from .sim import load_sim_params, random_tiles, simulate, terrain_from_csv
    from .sim.params import ParameterError
    from .sim.terrain import PAPER_REST_LENGTH, FlatTerrain

    if not (duration > 0 and duration < float("inf")):
        raise click.UsageError(f"--duration = {duration}: must be a finite number of seconds > 0")
    robot = load_robot(preset)
    params = load_sim_params(preset)
    if dt is not None:
        try:
            params = params.with_step(dt=dt)
        except ParameterError as exc:
            raise click.UsageError(f"--dt: {exc}")
    if terrain_spec == "flat":
        terrain = FlatTerrain()
    elif terrain_spec == "tiles":
        terrain = random_tiles(robot.travel_radius, PAPER_REST_LENGTH, amplitude=amplitude, seed=seed)
    elif terrain_spec.endswith(".csv"):
        terrain = terrain_from_csv(terrain_spec)
    else:
        raise click.UsageError(f"--terrain = {terrain_spec!r}: must be 'flat', 'tiles' or a .csv file")
    if out_dir is None:
        out_dir = Path("runs") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    bar = None
    if not quiet and sys.stderr.isatty():  # a bar only on a terminal; logs stay clean
        from tqdm import tqdm

        bar = tqdm(total=round(duration, 3), unit="sim s", bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} "
                   "sim s [{elapsed} wall{postfix}]", file=sys.stderr)
        bar.set_postfix_str("RTF -")

    def progress(sim_t, wall_t):
        if bar is not None:
            bar.n = min(round(sim_t, 3), bar.total)
            bar.set_postfix_str(f"RTF {sim_t / max(wall_t, 1e-9):.2f}")
            bar.refresh()

    controller = StandingController(control_dt=params.step.control_dt)
    from .sim.actuators import make_actuators

    actuators = make_actuators(robot, actuator_mode, torque_limit=torque_limit, preset=preset)
    result = simulate(robot, controller, terrain, duration=duration, seed=seed, out_dir=out_dir,
                      params=params, progress=progress, actuators=actuators,
                      metadata={"scenario": f"standing on {terrain_spec}", "command": sys.argv,
                                "torque_limit": torque_limit if actuator_mode == "sea" else None,
                                "actuator_parameters": actuators.to_dict()})
    if bar is not None:
        bar.close()
    click.echo(f"status: {result.status}" + (f" ({result.reason})" if result.reason else ""))
    click.echo(f"simulated {result.sim_time:.3f} s in {result.wall_time:.2f} s wall "
               f"(real-time factor {result.sim_time / max(result.wall_time, 1e-9):.2f})")
    from .logs import read_run

    run = read_run(result.path)
    log = run.log
    click.echo(f"COM height: mean {log['com_z'].mean():.4f} m, min {log['com_z'].min():.4f} m; "
               f"trunk pitch max |{abs(log['torso_pitch']).max():.4f}| rad; "
               f"events: {len(run.events)}")
    click.echo(f"run directory: {result.path}")
    for name in ("log.parquet", "events.parquet", "metadata.json"):
        click.echo(f"  {result.path / name}")
    if not no_html:
        try:
            from .viz import export_html

            html = export_html(result.path, result.path / "animation.html")
            click.echo(f"  {html}")
        except ImportError as exc:  # viewer not installed
            click.echo(f"  (no animation: {exc})")
    if not no_plot:
        try:
            from .viz import save_summary

            png = save_summary(result.path, result.path / "summary.png")
            click.echo(f"  {png}")
        except ImportError as exc:
            click.echo(f"  (no summary plot: {exc})")
    if result.status == "interrupted":
        sys.exit(130)


def _register_viz() -> None:
    try:
        from .viz.cli import plot_command, view_command
    except ImportError:
        return
    main.add_command(view_command, "view")
    main.add_command(plot_command, "plot")


_register_viz()

if __name__ == "__main__":  # pragma: no cover
    main()
