"""The paper's claims as named, seeded experiments (``atrias reproduce NAME``).

Each experiment is a set of runs on the sweep engine (:func:`~atrias_pin.experiments.run_sweep`, so
it resumes after a stop and runs on Dask or a process pool), an analysis of their logs, a table of
claims (the paper's number beside ours) and figures, written to ``OUT/``:

* ``OUT/sweep/``: the sweep directory (points, runs, ``results.parquet``);
* ``OUT/claims.csv`` and ``OUT/claims.md``: one row per claim: ``claim``, ``paper``, ``ours``,
  ``n`` (strides or runs behind our number), ``note``;
* ``OUT/*.png``: the figures.

``quick=True`` runs a small version (one or two seeds, short runs) that finishes in minutes; its
numbers show that the pipeline works, not the claim. The experiments (:data:`EXPERIMENTS`):

* ``fig9-flat-300``: running on flat ground, SEA at ``paper-300``; apex height and forward speed
  over the steady part (strides after ``steady_after`` s), pooled over seeds;
* ``terrain-4pct-300``: the paper's tiles (:func:`atrias_pin.sim.random_tiles`, SIM-2015's
  definition: heights in [0, A x 0.96 m]) at A = 0.04, ``paper-300``: the fraction of robust runs
  (:mod:`~atrias_pin.experiments.seeds`: completed, the last 5 s a gait);
* ``fig10-tiles-20pct-700``: the paper's tiles at A = 0.20, ``upgrade-700``, the controller on the
  ``fig10`` gait (``--gait fig10``): speed, apex height above the ground, fall rate;
* ``terrain-4pct-300-symmetric``, ``fig10-tiles-20pct-700-symmetric``: the same on this project's
  earlier tiles (``symmetric-tiles``: heights in [-A, +A] x l0), kept so their rows stay reproducible;
* ``fig11-hopping``: the hopping stage on flat ground (dropped from the authors' start), Raibert
  placement to 0 m/s (``[control.hop] desired_speed``); ``fig11-hopping-forward`` the same to the
  hardware's 0.444 m/s (the run option ``control``);
* ``ideal-flat``, ``ideal-tiles-4pct``: the same controller on ideal torque sources (layer 2), flat
  and on tiles +-4 % of l0;
* ``fig4-stiffness-clearance``: the reduced model of vertical hopping (:func:`peak_torque_map`);
* every experiment on tiles also runs the spring-mass model alone with the experiment's gait
  (:func:`atrias_pin.smm.gait`: ``fig9``, the paper's polynomial, or ``fig10``, our reconstruction
  of the Fig. 10 gait with its deadbeat family) on the same seeds' tiles
  (:func:`atrias_pin.smm.profile_run`), a claims row of its own;
* ``layers``: the tolerated amplitude of the paper's tiles (:data:`LAYER_SYSTEMS`): the
  spring-mass model alone (:func:`atrias_pin.smm.profile_run`, the fig9 polynomial and the fig10
  family), the ideal-actuator biped (fig9 gait) and ATRIAS with SEAs at 300 N m (fig9 gait) and
  700 N m (fig9 and fig10 gaits), on a grid of amplitudes x evaluation seeds; per amplitude the
  robust runs (:func:`~atrias_pin.experiments.seeds.robust`; for the SMM, runs without a fall) with
  their interval, the tolerated amplitude (:func:`tolerated_on_grid`, bracketed by
  :func:`first_failing`) and the paper's "within 80 %" (:func:`within_fraction`,
  :data:`LAYER_COMPARISONS`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import AtriasValueError
from .seeds import count_text, evaluation_seeds, robust

__all__ = ["EXPERIMENTS", "Experiment", "ExperimentResult", "ExperimentError", "run_experiment",
           "peak_torque_map", "best_clearance", "steady_strides", "tolerated_on_grid", "first_failing",
           "within_fraction", "LAYER_AMPLITUDES", "LAYER_SYSTEMS", "LayerSystem"]


class ExperimentError(AtriasValueError):
    """An unknown experiment name or a bad experiment option."""


@dataclass(frozen=True)
class Experiment:
    """A named experiment: ``base`` run options (those of ``atrias run``), the seeds and run length
    of the full and the quick version, the time after which strides count as steady (s), and the
    paper's numbers (``paper``: claim -> text)."""

    name: str
    description: str
    base: dict = field(default_factory=dict)
    seeds: tuple = evaluation_seeds(1)
    duration: float = 30.0
    steady_after: float = 10.0
    quick_seeds: tuple = evaluation_seeds(1)
    quick_duration: float = 6.0
    quick_steady_after: float = 2.0
    paper: dict = field(default_factory=dict)
    kind: str = "runs"  # "runs", "fig4" or "layers"
    gait: str = "fig9"  # the gait of the experiment's spring-mass-model row (atrias_pin.smm.gait)


EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
    Experiment("fig9-flat-300", "running on flat ground, SEA, paper-300 (Fig. 9)",
               {"controller": "run", "terrain": "flat", "actuators": "sea", "torque_limit": "paper-300"},
               seeds=evaluation_seeds(5), duration=30.0, steady_after=10.0,
               paper={"apex height (m)": "1.061 +- 0.005", "forward speed (m/s)": "2.091 +- 0.017",
                      "robust runs": "(one 30 s run shown)"}),
    Experiment("terrain-4pct-300", "the paper's tiles at 4 % (heights in [0, 0.04 x 0.96 m]), SEA, paper-300 "
               "(the terrain claim at 300 N m)",
               {"controller": "run", "terrain": "tiles", "amplitude": 0.04, "actuators": "sea",
                "torque_limit": "paper-300"},
               seeds=evaluation_seeds(16), duration=30.0, steady_after=10.0, quick_seeds=evaluation_seeds(2),
               paper={"robust runs": "robust to +-4 % (all runs)",
                      "apex height (m)": "-", "forward speed (m/s)": "-"}),
    Experiment("fig10-tiles-20pct-700", "the paper's tiles at 20 % (heights in [0, 0.192 m]), SEA, "
               "upgrade-700, the fig10 gait (Fig. 10)",
               {"controller": "run", "terrain": "tiles", "amplitude": 0.2, "actuators": "sea",
                "torque_limit": "upgrade-700", "gait": "fig10"},
               seeds=evaluation_seeds(8), duration=30.0, steady_after=5.0, gait="fig10",
               paper={"forward speed (m/s)": "2.467 +- 0.145",
                      "apex height above ground (m)": "1.146 +- 0.102",
                      "robust runs": "(one run shown, no fall)"}),
    Experiment("terrain-4pct-300-symmetric", "symmetric tiles +-4 % of l0 (ours before the paper's "
               "definition), SEA, paper-300",
               {"controller": "run", "terrain": "symmetric-tiles", "amplitude": 0.04, "actuators": "sea",
                "torque_limit": "paper-300"},
               seeds=evaluation_seeds(16), duration=30.0, steady_after=10.0, quick_seeds=evaluation_seeds(2),
               paper={"robust runs": "-", "apex height (m)": "-", "forward speed (m/s)": "-"}),
    Experiment("fig10-tiles-20pct-700-symmetric", "symmetric tiles +-20 % of l0 (ours before the paper's "
               "definition), SEA, upgrade-700",
               {"controller": "run", "terrain": "symmetric-tiles", "amplitude": 0.2, "actuators": "sea",
                "torque_limit": "upgrade-700"},
               seeds=evaluation_seeds(5), duration=30.0, steady_after=5.0, gait="fig10",
               paper={"forward speed (m/s)": "-", "apex height above ground (m)": "-",
                      "robust runs": "-"}),
    Experiment("fig11-hopping", "the hopping stage on flat ground, SEA, paper-300 (Fig. 11)",
               {"controller": "hop", "terrain": "flat", "actuators": "sea", "torque_limit": "paper-300",
                "start": "drop"},
               seeds=evaluation_seeds(3), duration=15.0, steady_after=3.0, quick_duration=5.0,
               quick_steady_after=2.0,
               paper={"apex height (m)": "1.091 +- 0.009 (hardware)",
                      "forward speed (m/s)": "0.444 +- 0.088 (hardware)",
                      "robust runs": "-"}),
    Experiment("fig11-hopping-forward", "the hopping stage on flat ground with Raibert placement to "
               "0.444 m/s forward (the hardware's speed; the code's target speed is not known), T_s the "
               "mean of the last two stances (hop.stance_average, ours), SEA, paper-300 (Fig. 11)",
               {"controller": "hop", "terrain": "flat", "actuators": "sea", "torque_limit": "paper-300",
                "start": "drop", "control": {"hop": {"desired_speed": 0.444, "stance_average": 2}}},
               seeds=evaluation_seeds(3), duration=15.0, steady_after=3.0, quick_duration=5.0,
               quick_steady_after=2.0,
               paper={"apex height (m)": "1.091 +- 0.009 (hardware)",
                      "forward speed (m/s)": "0.444 +- 0.088 (hardware)",
                      "robust runs": "-"}),
    Experiment("ideal-flat", "running on flat ground on ideal torque sources (the paper's layer 2)",
               {"controller": "run", "terrain": "flat", "actuators": "ideal"},
               seeds=evaluation_seeds(10), duration=30.0, steady_after=10.0,
               paper={"apex height (m)": "-", "forward speed (m/s)": "-", "robust runs": "-"}),
    Experiment("ideal-tiles-4pct", "the paper's tiles at 4 % on ideal torque sources (layer 2 on the terrain claim)",
               {"controller": "run", "terrain": "tiles", "amplitude": 0.04, "actuators": "ideal"},
               seeds=evaluation_seeds(16), duration=30.0, steady_after=10.0, quick_seeds=evaluation_seeds(2),
               paper={"robust runs": "-", "apex height (m)": "-", "forward speed (m/s)": "-"}),
    Experiment("fig4-stiffness-clearance", "peak motor torque of vertical hopping over virtual "
               "stiffness and ground clearance (Fig. 4; reduced model)", kind="fig4",
               paper={"k0 maximising clearance on the 80 % line (N/m)": "8820",
                      "clearance there (m)": "0.047"}),
    Experiment("layers", "the tolerated tile amplitude (the paper's tiles) of the SMM alone, the ideal "
               "biped and ATRIAS at 300 and 700 N m, and the paper's 'within 80 %'",
               {"controller": "run", "terrain": "tiles"}, kind="layers", seeds=evaluation_seeds(8),
               duration=20.0, quick_seeds=evaluation_seeds(1), quick_duration=6.0,
               paper={"ATRIAS within 80 % of the SMM and the ideal biped": "yes"}),
)}


@dataclass
class ExperimentResult:
    """``claims``: the table of claims (also ``OUT/claims.csv``); ``runs``: the sweep's results
    table (None for the reduced model); ``figures``: PNG paths; ``path``: ``OUT``."""

    name: str
    claims: pd.DataFrame
    runs: pd.DataFrame | None
    figures: list
    path: Path


def _experiment(name: Any) -> Experiment:
    if not isinstance(name, str) or name not in EXPERIMENTS:
        raise ExperimentError(f"experiment = {name!r}: unknown; available: "
                              + ", ".join(repr(n) for n in EXPERIMENTS) + " (or 'all')")
    return EXPERIMENTS[name]


# ------------------------------------------------------------------------------- analysis
def _pm(values, digits: int = 3) -> str:
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return "-"
    if values.size == 1:
        return f"{values[0]:.{digits}f}"
    return f"{values.mean():.{digits}f} +- {values.std(ddof=1):.{digits}f}"


def steady_strides(run_dir: str | os.PathLike, steady_after: float, drop_before_fall: float = 1.0
                   ) -> pd.DataFrame:
    """The apex table (:func:`atrias_pin.logs.apex_table`) of a run directory, strides whose apex
    comes at or after ``steady_after`` s; for a run that fell, strides in the last
    ``drop_before_fall`` s before the fall are left out, and for a run that is ``failing`` (it
    reached its end time but its last seconds fail the gait criterion, :mod:`atrias_pin.logs.gait`)
    those in the last ``drop_before_fall`` s, or the criterion's window if longer. Adds ``above_ground`` (apex COM height
    minus the height of the ground that flight lands on, m)."""
    from ..logs import apex_table, read_run

    run = read_run(run_dir)
    if len(run.log) == 0:
        return pd.DataFrame(columns=["time", "com_z", "com_vx", "above_ground"])
    table = apex_table(run.log, run.events)
    end = float(run.log["time"].iloc[-1])
    keep = table["time"] >= steady_after
    if run.status == "fell":
        keep &= table["time"] < end - drop_before_fall
    elif run.status == "failing":
        window = (run.metadata.get("gait_check") or {}).get("criterion", {}).get("window", 0.0)
        keep &= table["time"] < end - max(drop_before_fall, float(window or 0.0))
    out = table[keep].copy()
    ground = out["ground_z"] if "ground_z" in out else 0.0
    out["above_ground"] = out["com_z"] - ground
    return out.reset_index(drop=True)


def _run_path(sweep_dir: Path, key: str) -> Path | None:
    """The kept run directory of a sweep point (``runs/<hash>``), None if it was not kept."""
    path = sweep_dir / "runs" / str(key)
    return path if (path / "metadata.json").exists() else None


def _claims_from_runs(exp: Experiment, sweep_dir: Path, table: pd.DataFrame, steady_after: float
                      ) -> pd.DataFrame:
    strides = []
    for row in table.itertuples():
        path = _run_path(sweep_dir, row.hash)
        if row.status in ("completed", "failing", "fell") and path is not None:
            strides.append(steady_strides(path, steady_after))
    pooled = pd.concat(strides, ignore_index=True) if strides else pd.DataFrame(
        columns=["com_z", "com_vx", "above_ground"])
    n_runs = len(table)
    robust_runs, not_robust = 0, []
    for row in table.itertuples():  # the protocol's rule (experiments.seeds.robust)
        path = _run_path(sweep_dir, row.hash)
        ok, why = robust(path) if path is not None else (row.status == "completed", f"status {row.status}")
        robust_runs += ok
        if not ok and row.status == "completed":
            not_robust.append(f"seed {row.seed}: {why}")
    falls = table.loc[table["status"] == "fell", "fall_time"].to_numpy(dtype=float)
    fall_note = ("falls at " + ", ".join(f"{t:.1f}" for t in np.sort(falls)) + " s") if falls.size else "no fall"
    failing = int((table["status"] == "failing").sum())
    if failing:  # reached the end time, but not running (the gait criterion): not counted
        fall_note += f"; {failing} failing at the end (gait criterion), not counted"
    if not_robust:
        fall_note += "; completed but not robust (the last 5 s): " + "; ".join(not_robust)
    seeds = sorted(int(x) for x in table["seed"]) if "seed" in table else []
    if seeds:
        fall_note += f"; seeds {seeds[0]}-{seeds[-1]}"
    ours = {
        "apex height (m)": (_pm(pooled["com_z"]), len(pooled)),
        "apex height above ground (m)": (_pm(pooled["above_ground"]), len(pooled)),
        "forward speed (m/s)": (_pm(pooled["com_vx"]), len(pooled)),
        "robust runs": (count_text(robust_runs, n_runs) if n_runs else "-", n_runs),
    }
    rows = []
    for claim, (value, n) in ours.items():
        if claim not in exp.paper:
            continue
        note = (f"strides with apex after {steady_after:g} s, pooled over {n_runs} runs (mean +- sd)"
                if claim != "robust runs" else fall_note)
        rows.append({"claim": claim, "paper": exp.paper[claim], "ours": value, "n": n, "note": note})
    return pd.DataFrame(rows, columns=["claim", "paper", "ours", "n", "note"])


def _smm_on_tiles(exp: Experiment, seeds, duration: float) -> pd.DataFrame:
    """The claims row of the spring-mass model alone on the experiment's own tiles (the same seeds):
    the experiment's gait (:func:`atrias_pin.smm.gait`) from its apex, :func:`atrias_pin.smm.profile_run`."""
    from ..model import load_robot
    from ..resolve import resolve_terrain
    from ..smm import gait, profile_run

    robot = load_robot()
    g = gait(exp.gait)
    runs = [profile_run(g.params, g.policy,
                        resolve_terrain(exp.base["terrain"], robot, amplitude=exp.base["amplitude"], seed=int(s)),
                        g.apex_height, g.apex_speed, duration, energy_reference=g.energy_reference)
            for s in seeds]
    done = sum(r.completed for r in runs)
    fails = sorted(r.time for r in runs if not r.completed)
    risers = sum(int(r.risers.sum()) for r in runs)
    strides = sum(len(r.apex_x) for r in runs)
    note = (f"atrias_pin.smm.profile_run: gait {g.name!r} from its apex ({g.apex_height:g} m, "
            f"{g.apex_speed:g} m/s), energy reference {g.energy_reference!r}, {duration:g} s on the same seeds' tiles ({risers} of "
            f"{strides} strides met a riser below its top); "
            + ("fails at " + ", ".join(f"{t:.1f}" for t in fails) + " s" if fails else "no fall"))
    return pd.DataFrame([{"claim": "the SMM alone on the same tiles: runs without a fall",
                          "paper": "-", "ours": count_text(done, len(runs)), "n": len(runs),
                          "note": note}])


def _stride_figure(exp: Experiment, sweep_dir: Path, table: pd.DataFrame, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    from ..logs import apex_table, read_run

    fig = Figure(figsize=(8, 5.5))
    ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2, sharex=None)
    for row in table.itertuples():
        run_path = _run_path(sweep_dir, row.hash)
        if run_path is None:
            continue
        run = read_run(run_path)
        if len(run.log) == 0:
            continue
        apex = apex_table(run.log, run.events)
        label = f"seed {row.seed} ({row.status})"
        ax1.plot(apex["time"], apex["com_z"], ".-", ms=3, lw=0.8, label=label)
        ax2.plot(apex["time"], apex["com_vx"], ".-", ms=3, lw=0.8)
    ax1.set_ylabel("apex COM height (m)")
    ax2.set_ylabel("forward speed at apex (m/s)")
    ax2.set_xlabel("time (s)")
    ax1.legend(fontsize=7, ncol=3)
    ax1.set_title(f"{exp.name}: every stride of every run")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


# ------------------------------------------------------------------------- fig. 4 (reduced)
def peak_torque_map(stiffness, clearance, *, mass: float = 60.412, gravity: float = 5.900428,
                    rest_length: float = 1.037112, com_hip_distance: float = 0.1,
                    segment_length: float = 0.5) -> np.ndarray:
    """Peak sagittal motor torque (N m at the joint) of vertical hopping of the spring-mass model
    with virtual stiffness ``stiffness`` (N/m) and ground clearance ``clearance`` (m: apex height
    minus l0), on a grid (broadcast). Reduced model: the point mass lands at sqrt(2 g h), the
    virtual spring compresses to delta = (m g + sqrt((m g)^2 + k m v^2)) / k, and at that peak the
    leg force F = k delta is held by the four-bar (hip-foot length L = l0 - d - delta, d the COM's
    distance above the hip) with the motor torque F l_s sin(rho / 2), L = 2 l_s cos(rho / 2), the
    hip torque zero (vertical hopping). Defaults: the paper's SMM (mass and the boom's reduced
    gravity, :data:`atrias_pin.smm.PAPER_PARAMS`), d and l_s of the robot."""
    k = np.asarray(stiffness, dtype=float)
    h = np.asarray(clearance, dtype=float)
    m, g = float(mass), float(gravity)
    v2 = 2.0 * g * np.maximum(h, 0.0)
    delta = (m * g + np.sqrt((m * g) ** 2 + k * m * v2)) / k
    L = rest_length - com_hip_distance - delta
    half_cos = np.clip(L / (2.0 * segment_length), -1.0, 1.0)
    return k * delta * segment_length * np.sqrt(1.0 - half_cos ** 2)


def best_clearance(fraction: float, limit: float, stiffness, **model) -> tuple[float, float]:
    """On the contour ``peak_torque_map = fraction * limit``: the stiffness (N/m) among
    ``stiffness`` that allows the largest clearance, and that clearance (m), by bisection in the
    clearance for each stiffness."""
    from scipy.optimize import brentq

    target = float(fraction) * float(limit)
    best = (math.nan, -math.inf)
    for k in np.asarray(stiffness, dtype=float):
        f = lambda h: float(peak_torque_map(k, h, **model)) - target  # noqa: E731
        if f(0.0) >= 0.0:
            continue
        hi = 0.05
        while f(hi) < 0.0 and hi < 5.0:
            hi *= 2.0
        if f(hi) < 0.0:
            continue
        h = brentq(f, 0.0, hi, xtol=1e-12, rtol=1e-12)
        if h > best[1]:
            best = (float(k), float(h))
    return best


def _fig4(exp: Experiment, out: Path, quick: bool) -> ExperimentResult:
    from matplotlib.figure import Figure

    from ..sim import load_actuator_params

    limit = float(load_actuator_params("paper", "paper-300").sagittal_torque_limit)
    ks = np.linspace(3000.0, 30000.0, 61 if quick else 541)
    hs = np.linspace(0.0, 0.06, 61 if quick else 241)
    K, H = np.meshgrid(ks, hs)
    tau = peak_torque_map(K, H)
    fig = Figure(figsize=(7, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    fractions = (0.75, 0.8, 0.85, 0.9)
    cs = ax.contour(K, H * 100.0, tau / limit * 100.0, levels=[f * 100 for f in fractions])
    ax.clabel(cs, fmt="%.0f %%")
    k80, h80 = best_clearance(0.8, limit, ks)
    ax.plot([k80], [h80 * 100.0], "k*", ms=10, label=f"ours: k0 = {k80:.0f} N/m, {h80 * 100:.1f} cm")
    ax.plot([8820.0], [4.7], "rs", ms=6, label="paper: k0 = 8820 N/m, 4.7 cm")
    ax.set_xlabel("virtual stiffness k0 (N/m)")
    ax.set_ylabel("ground clearance (cm)")
    ax.set_title(f"peak motor torque, % of {limit:.0f} N m (reduced model: SMM + four-bar statics)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    png = out / "fig4.png"
    fig.savefig(png, dpi=100)
    at_paper = float(peak_torque_map(8820.0, 0.047))
    rows = [
        {"claim": "k0 maximising clearance on the 80 % line (N/m)", "paper": "8820", "ours": f"{k80:.0f}",
         "n": len(ks), "note": f"80 % of the paper-300 limit {limit:.0f} N m; reduced model"},
        {"claim": "clearance there (m)", "paper": "0.047", "ours": f"{h80:.4f}", "n": len(ks),
         "note": f"the paper's point (8820 N/m, 4.7 cm) needs {at_paper:.0f} N m "
                 f"({at_paper / limit * 100:.0f} % of the limit) in this model"},
    ]
    implied = at_paper / 0.8  # the peak torque whose 80 % line passes through the paper's point
    k_i, h_i = best_clearance(0.8, implied, ks)
    rows.append({"claim": "peak torque whose 80 % line passes through the paper's point (N m)", "paper": "-",
                 "ours": f"{implied:.0f}", "n": len(ks),
                 "note": f"on that line the best point is k0 = {k_i:.0f} N/m, {h_i * 100:.2f} cm: the "
                         "paper's point, so its map behaves like ours with a peak torque of that size"})
    for f in fractions:
        kf, hf = best_clearance(f, limit, ks)
        rows.append({"claim": f"best (k0, clearance) at {f * 100:.0f} %", "paper": "-",
                     "ours": f"{kf:.0f} N/m, {hf:.4f} m", "n": len(ks), "note": ""})
    return ExperimentResult(exp.name, pd.DataFrame(rows), None, [png], out)


# ------------------------------------------------------------------------------ layers
@dataclass(frozen=True)
class LayerSystem:
    """A system of ``layers``: ``kind`` ``"smm"`` (the spring-mass model alone,
    :func:`atrias_pin.smm.profile_run` with the gait ``gait``) or ``"robot"`` (the sweep's runs with
    the run options ``options`` on top of the experiment's ``base``, the gait ``gait``);
    ``amplitudes``: its grid of tile amplitudes (fractions of l0; :data:`LAYER_AMPLITUDES` unless
    given); every system runs the experiment's seeds."""

    label: str
    kind: str
    gait: str = "fig9"
    options: dict = field(default_factory=dict)
    amplitudes: tuple | None = None


#: The tile amplitudes (fractions of l0, the paper's tiles: heights in [0, A x 0.96 m]) of
#: ``layers``, and those of --quick.
LAYER_AMPLITUDES = (0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.16, 0.20)
LAYER_AMPLITUDES_QUICK = (0.02, 0.04)
#: The systems of ``layers``: layer 1 (the SMM alone, both gaits), layer 2 (the ideal biped) and the
#: robot (ATRIAS with SEAs) at 300 and 700 N m; the robot's grids are coarser than the SMM's
#: (compute: a 20 s run costs 15-60 s of one core), and a robot's grid stops after the first
#: amplitude at which no seed is robust (the tolerated amplitude does not depend on the rest).
_COARSE = (0.04, 0.08, 0.10, 0.12, 0.16, 0.20)
LAYER_SYSTEMS = (
    LayerSystem("SMM alone, fig9 polynomial", "smm", "fig9"),
    LayerSystem("SMM alone, fig10 family", "smm", "fig10",
                amplitudes=(0.02, 0.04, 0.06, 0.08, 0.12, 0.16, 0.20, 0.25, 0.30, 0.35, 0.40, 0.50)),
    LayerSystem("ATRIAS SEA 300 N m, fig9 gait", "robot", "fig9",
                {"actuators": "sea", "torque_limit": "paper-300"}, amplitudes=(0.02, 0.04, 0.06, 0.08, 0.10, 0.12)),
    LayerSystem("ATRIAS SEA 700 N m, fig9 gait", "robot", "fig9",
                {"actuators": "sea", "torque_limit": "upgrade-700"}, amplitudes=_COARSE),
    LayerSystem("ideal biped, fig9 gait", "robot", "fig9", {"actuators": "ideal"}, amplitudes=_COARSE),
    LayerSystem("ATRIAS SEA 700 N m, fig10 gait", "robot", "fig10",
                {"actuators": "sea", "torque_limit": "upgrade-700", "gait": "fig10"},
                amplitudes=(0.04, 0.08, 0.12, 0.16, 0.20, 0.25, 0.30)),
    LayerSystem("ideal biped, fig10 gait", "robot", "fig10", {"actuators": "ideal", "gait": "fig10"},
                amplitudes=(0.04, 0.08, 0.12, 0.16, 0.20, 0.25, 0.30)),
)
#: The paper's "within 80 %" (Section V: the 700 N m robot's Fig. 10 performance "is within 80 %
#: of the performance observed for the theoretical spring mass model and for the control mapping
#: applied to an ideal biped model"): (the robot, the reference) pairs of LAYER_SYSTEMS labels.
LAYER_COMPARISONS = (
    ("ATRIAS SEA 700 N m, fig10 gait", "SMM alone, fig10 family"),
    ("ATRIAS SEA 700 N m, fig10 gait", "ideal biped, fig10 gait"),
    ("ATRIAS SEA 700 N m, fig10 gait", "ideal biped, fig9 gait"),
    ("ATRIAS SEA 700 N m, fig9 gait", "SMM alone, fig9 polynomial"),
    ("ATRIAS SEA 700 N m, fig9 gait", "ideal biped, fig9 gait"),
    ("ATRIAS SEA 300 N m, fig9 gait", "SMM alone, fig9 polynomial"),
    ("ATRIAS SEA 300 N m, fig9 gait", "ideal biped, fig9 gait"),
)

#: The paper's statements on the systems of ``layers`` (Section V), by label or (label, amplitude).
LAYER_PAPER = {
    "ATRIAS SEA 300 N m, fig9 gait": ">= 0.04 (\"tolerates ... up to +-4 % of leg length\")",
    ("ATRIAS SEA 300 N m, fig9 gait", 0.04): "robust",
    "ATRIAS SEA 700 N m, fig10 gait": ">= 0.20 (\"robust running over rough terrain up to 20 %\")",
    ("ATRIAS SEA 700 N m, fig10 gait", 0.2): "robust (one run shown)",
}


def tolerated_on_grid(table: pd.DataFrame, amplitudes) -> float:
    """The largest grid amplitude a such that every run at every grid amplitude <= a is robust
    (column ``robust``; 0 if a run at the smallest is not, or an amplitude has no runs). Robustness
    is not monotonic in the amplitude on our tiles (a seed can fall at 2 % and run at 5 %), so a
    bisection would report whatever interval it happens to keep; this is the conservative reading
    of the whole grid: the grid amplitude just below :func:`first_failing`."""
    fail = first_failing(table, amplitudes)
    return max((float(a) for a in amplitudes if a < fail), default=0.0)


def first_failing(table: pd.DataFrame, amplitudes) -> float:
    """The smallest grid amplitude with a run that is not robust (or without runs); inf if every
    amplitude of the grid is robust throughout. With :func:`tolerated_on_grid` it brackets the
    tolerated amplitude on the grid: [tolerated, first failing)."""
    for a in sorted(amplitudes):
        runs = table[np.isclose(table["amplitude"], a)]
        if len(runs) == 0 or not bool(runs["robust"].astype(bool).all()):
            return float(a)
    return math.inf


def within_fraction(robot: tuple[float, float], reference: tuple[float, float], fraction: float = 0.8
                    ) -> tuple[str, float, float]:
    """Whether a tolerated amplitude is at least ``fraction`` of a reference's, from their grid
    brackets ``(tolerated, first failing)`` (:func:`tolerated_on_grid`, :func:`first_failing`): the
    ratio robot / reference lies in [robot tolerated / reference first failing, robot first failing
    / reference tolerated]; ``"yes"`` if that whole range is >= ``fraction``, ``"no"`` if it is all
    below, else ``"undecided on this grid"``; and the range's ends."""
    (a_lo, a_hi), (b_lo, b_hi) = robot, reference
    lo = a_lo / b_hi if b_hi > 0 else math.inf
    hi = a_hi / b_lo if b_lo > 0 else math.inf
    if math.isnan(lo):
        lo = 0.0
    verdict = "yes" if lo >= fraction else ("no" if hi < fraction else "undecided on this grid")
    return verdict, lo, hi


def _bracket_text(bracket: tuple[float, float]) -> str:
    lo, hi = bracket
    return f"[{lo:g}, {hi:g})" if math.isfinite(hi) else f"[{lo:g}, beyond the grid)"


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in label.lower()).strip("-")


def _layer_smm(system: LayerSystem, amplitudes, seeds, duration: float, cache_dir: Path | None = None
               ) -> pd.DataFrame:
    """The SMM's runs of a grid; with ``cache_dir``, kept in ``cache_dir/<system>.csv`` beside the
    grid they were made for, and read from there when the grid, seeds, gait and duration match (a
    resumed ``layers`` does not run them again)."""
    from ..model import load_robot
    from ..resolve import resolve_terrain
    from ..smm import gait, profile_run

    key = {"gait": system.gait, "amplitudes": [float(a) for a in amplitudes], "seeds": [int(s) for s in seeds],
           "duration": float(duration)}
    cache = meta = None
    if cache_dir is not None:
        cache, meta = cache_dir / f"{_slug(system.label)}.csv", cache_dir / f"{_slug(system.label)}.json"
        if cache.is_file() and meta.is_file():
            try:
                if json.loads(meta.read_text()) == key:
                    table = pd.read_csv(cache, keep_default_na=False)
                    table["robust"] = table["robust"].astype(str) == "True"
                    return table
            except (OSError, ValueError):
                pass
    robot = load_robot()
    g = gait(system.gait)
    rows = []
    for a in amplitudes:
        for s in seeds:
            r = profile_run(g.params, g.policy, resolve_terrain("tiles", robot, amplitude=float(a), seed=int(s)),
                            g.apex_height, g.apex_speed, duration, energy_reference=g.energy_reference)
            rows.append({"amplitude": float(a), "seed": int(s), "status": r.status, "robust": r.completed,
                         "time": float(r.time) if not r.completed else float(duration), "why": r.reason})
    table = pd.DataFrame(rows, columns=["amplitude", "seed", "status", "robust", "time", "why"])
    if cache is not None:
        cache_dir.mkdir(parents=True, exist_ok=True)
        table.to_csv(cache, index=False)
        meta.write_text(json.dumps(key))
    return table


def _layer_robot(exp: Experiment, system: LayerSystem, amplitudes, seeds, duration: float, sweep_root: Path,
                 workers, scheduler, progress) -> pd.DataFrame:
    from .spec import sweep_spec_from_dict
    from .sweep import run_sweep

    slug = _slug(system.label)
    rows = []
    for a in amplitudes:
        sweep_dir = sweep_root / slug / f"A{a:g}"
        spec = sweep_spec_from_dict({
            "description": f"layers: {system.label}, A = {a:g}", "keep_runs": True,
            "base": {**exp.base, **system.options, "amplitude": float(a), "duration": duration},
            "grid": {"seed": list(seeds)}})
        table = run_sweep(spec, sweep_dir, workers=workers, scheduler=scheduler, progress=progress)
        for row in table.itertuples():
            path = _run_path(sweep_dir, row.hash)
            ok, why = robust(path) if path is not None else (False, f"status {row.status}")
            fall = getattr(row, "fall_time", math.nan)
            rows.append({"amplitude": float(a), "seed": int(row.seed), "status": row.status, "robust": bool(ok),
                         "time": float(fall) if row.status == "fell" else float(duration),
                         "why": "" if ok else str(why)})
        if not any(r["robust"] for r in rows if r["amplitude"] == float(a)):
            break  # no seed robust here: the larger amplitudes are not run (compute)
    return pd.DataFrame(rows, columns=["amplitude", "seed", "status", "robust", "time", "why"])


def _layer_note(runs: pd.DataFrame, kind: str) -> str:
    fell = runs[~runs["robust"]]
    if fell.empty:
        return "all robust"
    parts = []
    for r in fell.sort_values("seed").itertuples():
        if kind == "smm":
            parts.append(f"seed {r.seed}: {r.status} at {r.time:.1f} s")
        elif r.status == "fell":
            parts.append(f"seed {r.seed}: fell at {r.time:.1f} s")
        else:
            parts.append(f"seed {r.seed}: {r.status}, {r.why}")
    return "; ".join(parts)


def _layers_figure(results: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    from .seeds import binomial_interval

    fig = Figure(figsize=(8, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    for i, (label, (system, table, amps)) in enumerate(results.items()):
        xs, ys, lo, hi = [], [], [], []
        for a in amps:
            runs = table[np.isclose(table["amplitude"], a)] if len(table) else table
            if len(runs) == 0:
                continue
            k, n = int(runs["robust"].sum()), len(runs)
            b = binomial_interval(k, n)
            xs.append(a + (i - 2.5) * 0.001)
            ys.append(k / n)
            lo.append(k / n - b[0])
            hi.append(b[1] - k / n)
        ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o-" if system.kind == "robot" else "s--", ms=4, lw=1,
                    capsize=2, label=label)
    ax.set_xlabel("tile amplitude A (heights in [0, A x 0.96 m])")
    ax.set_ylabel("robust runs (95 % interval)")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7)
    ax.set_title("layers: robust runs per tile amplitude")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def _layers(exp: Experiment, out: Path, quick: bool, workers, scheduler, progress) -> ExperimentResult:
    duration = exp.quick_duration if quick else exp.duration
    results, rows, brackets, n_seeds = {}, [], {}, {}
    for system in LAYER_SYSTEMS:
        amps = LAYER_AMPLITUDES_QUICK if quick else (system.amplitudes or LAYER_AMPLITUDES)
        seeds = exp.quick_seeds if quick else exp.seeds
        if system.kind == "smm":
            table = _layer_smm(system, amps, seeds, duration, out / "smm")
        else:
            table = _layer_robot(exp, system, amps, seeds, duration, out / "sweep", workers, scheduler, progress)
        results[system.label] = (system, table, amps)
        ran = [a for a in amps if (np.isclose(table["amplitude"], a).any() if len(table) else False)]
        for a in ran:
            runs = table[np.isclose(table["amplitude"], a)]
            k = int(runs["robust"].sum())
            rows.append({"claim": f"robust runs, {system.label}, A = {a:g}",
                         "paper": LAYER_PAPER.get((system.label, float(a)), "-"),
                         "ours": count_text(k, len(runs)), "n": len(runs),
                         "note": f"seeds {min(seeds)}-{max(seeds)}, {duration:g} s; " + _layer_note(runs, system.kind)})
        tol, nxt = tolerated_on_grid(table, amps), first_failing(table, amps)
        brackets[system.label] = (tol, nxt)
        n_seeds[system.label] = len(seeds)
        skipped = [a for a in amps if a not in ran]
        how = ("smm.profile_run on the paper's tiles, runs without a fall" if system.kind == "smm" else
               "experiments.seeds.robust: no fall and the last 5 s a gait")
        rows.append({"claim": f"tolerated amplitude, {system.label}", "paper": LAYER_PAPER.get(system.label, "-"),
                     "ours": f"{tol:g}" + (f" (first failing {nxt:g})" if math.isfinite(nxt) else
                                           " (the whole grid robust)"),
                     "n": len(seeds),
                     "note": f"the largest grid amplitude up to which all {len(seeds)} seeds are robust ({how}); "
                             f"grid {', '.join(f'{a:g}' for a in amps)}"
                             + (f"; not run (no seed robust at {max(ran):g}): {', '.join(f'{a:g}' for a in skipped)}"
                                if skipped else "")})
    for robot_label, ref_label in LAYER_COMPARISONS:
        verdict, lo, hi = within_fraction(brackets[robot_label], brackets[ref_label])
        hi_text = "inf" if math.isinf(hi) else f"{hi * 100:.0f} %"
        paper = "yes" if robot_label == "ATRIAS SEA 700 N m, fig10 gait" else "-"
        rows.append({"claim": f"{robot_label} within 80 % of {ref_label}", "paper": paper, "ours": verdict,
                     "n": min(n_seeds[robot_label], n_seeds[ref_label]),
                     "note": f"the ratio of the tolerated amplitudes lies in [{lo * 100:.0f} %, {hi_text}]: "
                             f"the robot's in {_bracket_text(brackets[robot_label])}, the reference's in "
                             f"{_bracket_text(brackets[ref_label])} (grid brackets [tolerated, first failing))"})
    runs = pd.concat([t.assign(system=label) for label, (_, t, _) in results.items()], ignore_index=True)
    figures = [_layers_figure(results, out / "layers.png")]
    return ExperimentResult(exp.name, pd.DataFrame(rows), runs, figures, out)


# --------------------------------------------------------------------------------- driver
def run_experiment(name: str, out_dir: str | os.PathLike, *, quick: bool = False,
                   workers: int | None = None, scheduler: str | None = None,
                   progress: bool = True) -> ExperimentResult:
    """Run experiment ``name`` (a key of :data:`EXPERIMENTS`) into ``out_dir`` (created; the same
    directory resumes its sweep) and write its claims table and figures. ``quick``: the small
    version. ``workers`` / ``scheduler``: as :func:`~atrias_pin.experiments.run_sweep`."""
    from .spec import sweep_spec_from_dict
    from .sweep import run_sweep

    exp = _experiment(name)
    if not isinstance(quick, bool):
        raise ExperimentError(f"quick = {quick!r}: must be True or False")
    if not isinstance(out_dir, (str, os.PathLike)) or not os.fspath(out_dir):
        raise ExperimentError(f"out_dir = {out_dir!r}: must be a directory path")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if exp.kind == "fig4":
        result = _fig4(exp, out, quick)
    elif exp.kind == "layers":
        result = _layers(exp, out, quick, workers, scheduler, progress)
    else:
        seeds = exp.quick_seeds if quick else exp.seeds
        duration = exp.quick_duration if quick else exp.duration
        steady = exp.quick_steady_after if quick else exp.steady_after
        spec = sweep_spec_from_dict({"description": f"{exp.name}: {exp.description}", "keep_runs": True,
                                     "base": {**exp.base, "duration": duration},
                                     "grid": {"seed": list(seeds)}})
        table = run_sweep(spec, out / "sweep", workers=workers, scheduler=scheduler, progress=progress)
        claims = _claims_from_runs(exp, out / "sweep", table, steady)
        if exp.base.get("terrain") in ("tiles", "symmetric-tiles"):
            claims = pd.concat([claims, _smm_on_tiles(exp, seeds, duration)], ignore_index=True)
        figures = [_stride_figure(exp, out / "sweep", table, out / "strides.png")]
        first = _run_path(out / "sweep", table.sort_values("seed").iloc[0]["hash"]) if len(table) else None
        if first is not None:
            from ..viz.plots import save_summary

            figures.append(save_summary(first, out / "summary_first_seed.png"))
        result = ExperimentResult(exp.name, claims, table, figures, out)
    _write_claims(result, exp, quick)
    return result


def _write_claims(result: ExperimentResult, exp: Experiment, quick: bool) -> None:
    out = result.path
    result.claims.to_csv(out / "claims.csv", index=False)
    lines = [f"# {exp.name}{' (quick)' if quick else ''}", "", exp.description, "",
             "| claim | paper | ours | n | note |", "|---|---|---|---|---|"]
    # a quick table is a smoke test of the pipeline: its numbers are not comparable to the paper's
    # (a seed or two, runs of a few seconds), and the table itself says so, row by row
    caveat = "quick version, not comparable to the paper's number; " if quick else ""
    if quick:
        lines[3:3] = ["**Quick version**: a few seeds and short runs, to check that the pipeline "
                      "works; the numbers below are not a reproduction (run without --quick for "
                      "that).", ""]
    for r in result.claims.itertuples():
        cells = [str(c).replace("|", "\\|") for c in (r.claim, r.paper, r.ours, r.n, f"{caveat}{r.note}")]
        lines.append("| " + " | ".join(cells) + " |")  # a "|" in a cell (|trunk pitch|) escaped
    lines += ["", "figures: " + ", ".join(Path(f).name for f in result.figures)]
    (out / "claims.md").write_text("\n".join(lines) + "\n")
    (out / "experiment.json").write_text(json.dumps({"name": exp.name, "quick": quick,
                                                     "claims": result.claims.to_dict("records")},
                                                    indent=1, default=str))
