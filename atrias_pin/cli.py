"""The ``atrias`` command line: a thin shell over the library.

Errors are one clear line on stderr and exit code 2 (``--debug`` shows the traceback).
"""

from __future__ import annotations

import datetime as _dt
import sys
from pathlib import Path

import click

from .errors import AtriasTypeError

_DEBUG = False


class _Group(click.Group):
    """Turns bad-input errors (ValueError and friends, including the library's AtriasValueError and
    AtriasTypeError) into one-line usage errors, exit code 2."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (click.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise
        except (AtriasTypeError, ValueError, FileNotFoundError, PermissionError, OSError) as exc:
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
      atrias sweep sweep.toml --out sweeps/demo   # a grid of runs in parallel
      atrias reproduce fig9-flat-300 --quick      # a paper claim, ours beside the paper's
      atrias view runs/<run> --html out.html
      atrias stances runs/<run>    # each stance beside the spring-mass model's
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
@click.option("--seed", default=0, show_default=True, type=int, help="Noise and terrain seed (>= 0).")
@click.option("--terrain", "terrain_spec", default="flat", show_default=True,
              help="flat, tiles (the paper's tiles: 12 a lap, heights in [0, A x 0.96 m]), "
                   "symmetric-tiles (ours before: heights in [-A, +A] x l0) or a CSV file with x_start,height.")
@click.option("--amplitude", default=None, type=float,
              help="Tile amplitude A as a fraction of the leg length: of the robot's maximum leg length "
                   "0.96 m for tiles (0.2 = the paper's +-20 %), of l0 = 1.037 m for symmetric-tiles "
                   "(tiles only; default 0.2).")
@click.option("--controller", default=None,
              help="run (the paper's running controller, default), hop (its hopping stage) or stand.")
@click.option("--policy", default=None,
              help="Swing-leg policy of run: paper (the paper's polynomial, default) or deadbeat (the "
                   "deadbeat family of the paper's target, +-6 % of l0).")
@click.option("--gait", default=None, metavar="NAME|FILE.toml",
              help="Spring-mass gait of run: fig9 (the paper's target and polynomial) or fig10 (our Fig. 10 "
                   "gait: 1.146 m, 2.467 m/s, its deadbeat family) or a gait TOML file; the controller's "
                   "E_sys, k0, l0, policy and flying start follow it (docs/smm.md).")
@click.option("--start", default=None, metavar="NAME",
              help="standing, drop (the authors' simulator start: released 1.187 m up) or running (in "
                   "flight at the policy's apex, 1.5 m/s); default: run running, hop drop, stand standing.")
@click.option("--out", "out_dir", default=None, type=click.Path(path_type=Path),
              help="Run directory (default runs/<timestamp>/).")
@click.option("--overwrite", is_flag=True, help="Replace a previous run in the --out directory.")
@click.option("--dt", default=None, type=float, help="Plant step (s); must divide the 1 ms control period.")
@click.option("--preset", default="paper", show_default=True, help="Parameter preset.")
@click.option("--no-html", is_flag=True, help="Do not write animation.html.")
@click.option("--no-plot", is_flag=True, help="Do not write summary.png.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--actuators", "actuator_mode", default="sea", show_default=True,
              type=click.Choice(["ideal", "sea"]),
              help="sea: series-elastic actuators with motor electrics, friction and limits (ATRIAS); "
                   "ideal: torque sources on the segments, no limits.")
@click.option("--torque-limit", "torque_limit", default=None,
              help="Torque-limit preset of the sea actuators: paper-300 (default), upgrade-700 (or "
                   "code-60A, code-140A, sim-200A); sea only.")
@click.option("--control", "control_entries", multiple=True, metavar="TABLE.KEY=VALUE",
              help="Set a [control.*] entry of the run / hop controller on top of the preset and the gait "
                   "(repeatable; VALUE in TOML syntax), e.g. --control hop.desired_speed=0.444.")
def run_command(duration, seed, terrain_spec, amplitude, controller, policy, gait, start, out_dir, overwrite, dt,
                preset, no_html, no_plot, quiet, actuator_mode, torque_limit, control_entries):
    """Simulate ATRIAS under the paper's running controller (or its hopping or standing modes) and
    write a run.

    Exits 130 after Ctrl-C and 143 after SIGTERM (the run directory then holds the run so far,
    status interrupted / terminated).

    \b
    Examples:
      atrias run                              # running on flat ground, paper-300, 10 s
      atrias run --duration 30 --out runs/flat30
      atrias run --terrain tiles --amplitude 0.04 --seed 3
      atrias run --terrain tiles --amplitude 0.2 --torque-limit upgrade-700 --gait fig10
      atrias run --controller hop             # hopping from the authors' drop start
      atrias run --controller run --start drop   # drop, hop, speed up, then the policy
      atrias run --controller hop --control hop.desired_speed=0.444   # hop forward
    """
    from .interrupts import EXIT_SIGINT, EXIT_SIGTERM
    from .logs import RunDirectoryError
    from .resolve import build_run, normalise_run_options
    from .sim import simulate

    inputs, _ = normalise_run_options({
        "controller": controller, "policy": policy, "terrain": terrain_spec, "amplitude": amplitude,
        "duration": duration, "actuators": actuator_mode, "torque_limit": torque_limit, "dt": dt,
        "preset": preset, "seed": seed, "start": start, "gait": gait,
        "control": _control_entries(control_entries)})
    setup = build_run(inputs, normalised=True)
    if out_dir is None:
        out_dir = _new_run_directory(Path("runs"))
    bar = None
    if not quiet and sys.stderr.isatty():  # a bar only on a terminal; logs stay clean
        from tqdm import tqdm

        bar = tqdm(total=round(setup.duration, 3), unit="sim s", bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} "
                   "sim s [{elapsed} wall{postfix}]", file=sys.stderr)
        bar.set_postfix_str("RTF -")

    def progress(sim_t, wall_t):
        if bar is not None:
            bar.n = min(round(sim_t, 3), bar.total)
            bar.set_postfix_str(f"RTF {sim_t / max(wall_t, 1e-9):.2f}")
            bar.refresh()

    actuators = setup.actuators
    try:
        result = simulate(setup.robot, setup.controller, setup.terrain, duration=setup.duration,
                          seed=setup.seed, out_dir=out_dir, params=setup.sim_params, progress=progress,
                          actuators=actuators, overwrite=overwrite,
                          initial_configuration=setup.initial_configuration,
                          initial_velocity=setup.initial_velocity,
                          metadata={"scenario": f"{inputs['controller']} on {inputs['terrain']}", "command": sys.argv,
                                    "run_options": inputs, "torque_limit": inputs["torque_limit"],
                                    "actuator_parameters": actuators.to_dict()})
    except RunDirectoryError as exc:  # the writer speaks Python (overwrite=True); say the flag
        raise RunDirectoryError(_cli_wording(str(exc))) from None
    if bar is not None:
        bar.close()
    click.echo(_status_line(result.status, result.reason))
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
    if result.status == "terminated":  # asked to stop: do not spend time on the extras
        no_html = no_plot = True
        click.echo("  (no animation or summary plot after SIGTERM: `atrias view` / `atrias plot` make them)")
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
        sys.exit(EXIT_SIGINT)
    if result.status == "terminated":
        sys.exit(EXIT_SIGTERM)


@main.command("sweep")
@click.argument("spec_path", metavar="SPEC.toml", type=click.Path(path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(path_type=Path),
              help="Sweep directory (points/, runs/, results.parquet); the same one resumes.")
@click.option("--workers", default=None, type=int,
              help="Worker processes on this machine (default: its cores).")
@click.option("--scheduler", default=None,
              help="Address of an existing Dask cluster's scheduler (e.g. tcp://10.0.0.5:8786), or "
                   "'local' for a Dask LocalCluster on this machine (default: a process pool, no "
                   "port opened).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def sweep_command(spec_path, out_dir, workers, scheduler, quiet):
    """Run the grid of SPEC.toml in parallel and tabulate the points in results.parquet.

    Each finished point is written at once under DIR/points/, keyed by a hash of its inputs, so the
    same command started again after a stop (Ctrl-C, SIGTERM, kill -9, a lost worker) runs only
    the unfinished points. Exit code 0 when every point finished without error, 1 if some raised or
    did not finish, 2 for a bad spec or option, 130 / 143 after Ctrl-C / SIGTERM. See docs/sweeps.md.

    \b
    Example SPEC.toml:
      [base]
      terrain = "flat"
      duration = 2.0
      [grid]
      seed = [0, 1, 2]
      actuators = ["sea", "ideal"]
    \b
    Examples:
      atrias sweep sweep.toml --out sweeps/demo --workers 2
      atrias sweep sweep.toml --out sweeps/demo --scheduler tcp://10.0.0.5:8786
    """
    import warnings

    from .experiments import load_sweep_spec, run_sweep
    from .interrupts import EXIT_SIGINT, EXIT_SIGTERM, Terminated

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        spec = load_sweep_spec(spec_path)
    for w in caught:
        click.echo(f"atrias: warning: {w.message}", err=True)
    click.echo(f"sweep: {len(spec)} points from {spec_path} -> {out_dir}")
    try:
        table = run_sweep(spec, out_dir, workers=workers, scheduler=scheduler, progress=not quiet)
    except KeyboardInterrupt as exc:
        from .experiments import read_results

        try:
            done = len(read_results(out_dir))
        except (OSError, ValueError):
            done = 0
        what = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted (Ctrl-C)"
        click.echo(f"{what}: {done} of {len(spec)} points finished; the same command resumes", err=True)
        _exit_at_once(EXIT_SIGTERM if isinstance(exc, Terminated) else EXIT_SIGINT)
    counts = table["status"].value_counts().to_dict() if len(table) else {}
    click.echo("points: " + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) if counts else "points: none")
    unfinished = table.attrs.get("unfinished", {})
    for key, why in list(unfinished.items())[:5]:
        click.echo(f"  not finished: {key}: {why}", err=True)
    if unfinished:
        click.echo(f"{len(unfinished)} points did not finish; run the same command again to retry them", err=True)
    for row in table[table["status"] == "error"].head(5).itertuples():
        click.echo(f"  error: {row.hash}: {row.reason}", err=True)
    click.echo(f"results: {Path(out_dir) / 'results.parquet'}")
    if unfinished or counts.get("error", 0):
        sys.exit(1)


@main.command("reproduce")
@click.argument("name", metavar="NAME|all")
@click.option("--quick", is_flag=True, help="The small version (a few seeds, short runs; minutes).")
@click.option("--out", "out_dir", default=None, type=click.Path(path_type=Path),
              help="Output directory (default reproduce/<NAME>[-quick]/; the same one resumes).")
@click.option("--workers", default=None, type=int, help="Worker processes (default: the cores).")
@click.option("--scheduler", default=None, help="Address of an existing Dask cluster's scheduler.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def reproduce_command(name, quick, out_dir, workers, scheduler, quiet):
    """Run one of the paper's experiments (or all) and write its table (paper vs ours) and figures.

    \b
    Experiments: fig9-flat-300, terrain-4pct-300, fig10-tiles-20pct-700, fig11-hopping,
    ideal-flat, ideal-tiles-4pct, fig4-stiffness-clearance, layers. Each writes OUT/claims.md, OUT/claims.csv, its figures and
    (but the reduced-model fig4) OUT/sweep/, a sweep directory that resumes. See docs/results.md.
    \b
    Examples:
      atrias reproduce fig9-flat-300 --quick
      atrias reproduce all --out reproduce/ --workers 2
    """
    from .experiments.paper import EXPERIMENTS, ExperimentError, run_experiment
    from .interrupts import EXIT_SIGINT, EXIT_SIGTERM, Terminated

    if name != "all" and name not in EXPERIMENTS:
        raise ExperimentError(f"NAME = {name!r}: unknown; available: "
                              + ", ".join(repr(n) for n in EXPERIMENTS) + " or 'all'")
    names = list(EXPERIMENTS) if name == "all" else [name]
    suffix = "-quick" if quick else ""
    for n in names:
        if out_dir is None:
            target = Path("reproduce") / f"{n}{suffix}"
        else:
            target = Path(out_dir) / n if name == "all" else Path(out_dir)
        click.echo(f"reproduce: {n}{' (quick)' if quick else ''} -> {target}")
        try:
            result = run_experiment(n, target, quick=quick, workers=workers, scheduler=scheduler,
                                    progress=not quiet)
        except KeyboardInterrupt as exc:
            click.echo(f"stopped: {n}; the same command resumes", err=True)
            sys.exit(EXIT_SIGTERM if isinstance(exc, Terminated) else EXIT_SIGINT)
        click.echo((target / "claims.md").read_text())


@main.command("stances")
@click.argument("run", metavar="RUN", type=click.Path(path_type=Path))
@click.option("--preset", default="paper", show_default=True,
              help="Parameter preset of the model the run used (to find the feet).")
@click.option("--csv", "csv_path", default=None, type=click.Path(path_type=Path),
              help="Also write the whole table (every column) to this CSV file.")
def stances_command(run: Path, preset: str, csv_path: Path | None) -> None:
    """Each stance of a run next to the spring-mass model's stance from the same touchdown.

    The robot's COM velocity at take-off against the SMM's (the paper's: 60.412 kg, 8820 N/m,
    l0 1.037 m, g_red 5.9 m/s^2) from the same touchdown state relative to the foot, the
    difference, the energy the robot's stance changed in the SMM's terms and the stance times
    (atrias_pin.logs.stance_table; docs/run_directory.md).

    \b
    Examples:
      atrias stances runs/<run>
      atrias stances runs/<run> --csv stances.csv
    """
    import math

    from .logs import read_run
    from .logs.stances import stance_table
    from .model import load_robot

    data = read_run(run)
    table = stance_table(data.log, data.events, load_robot(preset))
    if csv_path is not None:
        table.to_csv(csv_path, index=False)
    click.echo(f"{len(table)} stances in {run} ({_status_line(data.status, data.status_reason)})")
    if len(table) == 0:
        return
    click.echo(f"{'side':>5} {'td':>7} {'ground':>7} {'alpha':>6} {'td vx':>6} {'td vz':>6} | "
               f"{'to vx':>6} {'to vz':>6} | {'SMM vx':>6} {'SMM vz':>6} | {'d vx':>6} {'d vz':>6} "
               f"{'dE':>7} | {'T':>6} {'SMM T':>6}")
    click.echo(f"{'':>5} {'(s)':>7} {'(m)':>7} {'(rad)':>6} {'(m/s)':>6} {'(m/s)':>6} | "
               f"{'(m/s)':>6} {'(m/s)':>6} | {'(m/s)':>6} {'(m/s)':>6} | {'(m/s)':>6} {'(m/s)':>6} "
               f"{'(J)':>7} | {'(s)':>6} {'(s)':>6}")
    for r in table.itertuples(index=False):
        ground = f"{r.ground_z:+7.3f}" if math.isfinite(r.ground_z) else f"{'-':>7}"
        click.echo(f"{r.side:>5} {r.touchdown_time:7.3f} {ground} {r.td_alpha:6.3f} {r.td_vx:+6.2f} "
                   f"{r.td_vz:+6.2f} | {r.to_vx:+6.2f} {r.to_vz:+6.2f} | {r.smm_to_vx:+6.2f} "
                   f"{r.smm_to_vz:+6.2f} | {r.d_vx:+6.2f} {r.d_vz:+6.2f} {r.energy_change:+7.1f} | "
                   f"{r.duration:6.3f} {r.smm_duration:6.3f}")
    ok = table[table.smm_outcome == "takeoff"]
    if len(ok) > 1:
        click.echo(f"mean +- sd over the {len(ok)} stances the SMM completes: d vx {ok.d_vx.mean():+.3f} "
                   f"+- {ok.d_vx.std():.3f} m/s, d vz {ok.d_vz.mean():+.3f} +- {ok.d_vz.std():.3f} m/s, "
                   f"dE {ok.energy_change.mean():+.1f} +- {ok.energy_change.std():.1f} J, stance "
                   f"{ok.duration.mean():.3f} s (SMM {ok.smm_duration.mean():.3f} s)")


def _control_entries(entries) -> dict:
    """``--control TABLE.KEY=VALUE`` options as the ``control`` run option {table: {key: value}}
    (VALUE parsed as a TOML value; a bad entry is a click.BadParameter naming it)."""
    import tomllib

    out: dict = {}
    for text in entries:
        name, sep, value = text.partition("=")
        table, dot, key = name.strip().partition(".")
        if not sep or not dot or not table or not key:
            raise click.BadParameter(f"{text!r}: must be TABLE.KEY=VALUE, e.g. hop.desired_speed=0.444",
                                     param_hint="--control")
        try:
            parsed = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            raise click.BadParameter(f"{text!r}: the value {value.strip()!r} is not a TOML value "
                                     "(a number, true/false, a \"string\" or a [list])",
                                     param_hint="--control") from None
        out.setdefault(table, {})[key.strip()] = parsed
    return out


def _exit_at_once(code: int) -> None:
    """Exit with ``code`` now, after a stopped sweep has written everything (records, results
    table, run directories closed by their workers): flush the output and skip the interpreter's
    teardown of pandas, scipy, Pinocchio..., which alone takes 0.3-0.8 s on a busy two-core
    machine, so that the command is gone within 2 s of the signal. With stdout / stderr
    redirected inside the process (click's CliRunner) it raises SystemExit instead."""
    import os

    sys.stdout.flush()
    sys.stderr.flush()
    if sys.stdout is sys.__stdout__ and sys.stderr is sys.__stderr__:  # not redirected in-process
        os._exit(code)
    sys.exit(code)


def _status_line(status: str, reason: str) -> str:
    """``status: fell (hip 0.41 m ...)``; a reason that starts with the status word is not
    repeated (``status: terminated (SIGTERM) at t = 3.100 s``)."""
    if not reason:
        return f"status: {status}"
    if reason.startswith(status):
        return f"status: {reason}"
    return f"status: {status} ({reason})"


def _new_run_directory(root: Path) -> Path:
    """A new, empty ``root/<YYYYmmdd-HHMMSS>`` (``-2``, ``-3``, ... when that name is taken, e.g. by
    a second ``atrias run`` started in the same second): created with ``mkdir``, which only one
    process can win."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    root.mkdir(parents=True, exist_ok=True)
    for n in range(1, 1000):
        path = root / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise FileExistsError(f"{str(root)!r}: no free run directory name {stamp}-N (N < 1000); give --out")


def _cli_wording(message: str) -> str:
    """A library message for the command line: the Python argument overwrite=True is --overwrite."""
    return message.replace("pass overwrite=True", "use --overwrite").replace("overwrite=True", "--overwrite")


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
