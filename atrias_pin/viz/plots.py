"""Figures of a run in the manner of the paper's Figs. 9-11 (matplotlib, Agg backend).

:func:`plot_run` draws one figure with these panels; each Axes carries a stable label
(``ax.get_label()``) and each data line the log column it shows (``line.get_gid()``):

=================  =========================================================================
``apex_height``    COM height at each step's apex (m) with the mean and a +-1 std band
``forward_speed``  forward speed at each apex (m/s) with the mean and a +-1 std band
``terrain``        terrain height under each foot, ``terrain_height.<side>`` (m)
``leg_angle``      virtual leg angle ``ctrl.alpha`` against the policy ``ctrl.alpha_star`` (or ``ctrl.alpha_desired``)
                   (alpha*(t), rad) in flight (samples with every ``contact.<side>`` "none")
``grf_z``          vertical ground reaction force per foot, ``grf.<side>.z`` (N)
``motor_torque``   motor torques ``tau.<actuator>`` (N m) and the +-limit lines
``energy``         system energy E (J): ``ctrl.energy``, or m (vx^2 + vz^2)/2 + m g_eff z from the COM
                   columns; and its target (``ctrl.target_energy``, the running controller's, or
                   ``ctrl.energy_target`` / ``ctrl.energy_desired``, or the metadata's)
``summary``        text: status, controller, actuators and torque limit, terrain, seed, duration,
                   steps, apex height and speed mean +- std
=================  =========================================================================

A panel whose data are absent says so in its middle (e.g. "no swing-leg policy in this run").
Apex values come from :func:`atrias_pin.logs.apex_table` (flight phases from the events, the contact
columns or the COM maxima), or, without the logs layer, from the events table's ``apex`` rows.

Metadata looked up (dotted paths from the top, bare names at any depth; first found wins):

* torque limits (N m), from the run's actuators (:func:`torque_limits`): ``actuator_parameters``
  written by the simulator: ``mode`` "ideal" (or ``actuators`` "ideal") means torque sources without
  limits (no limit lines; the legend says "no limit"); otherwise ``actuator_parameters.derived``
  ``sagittal_torque_limit`` / ``abduction_torque_limit`` (the current limit of the run's
  ``torque_limit`` preset, e.g. 700 / 566 N m for ``upgrade-700``), or, without them, the limits of
  the named ``torque_limit`` preset. Only for a log without actuator information: a numeric
  top-level ``torque_limit`` / ``sagittal_torque`` / ``motor_torque_limit``, then the model's
  ``parameters.robot.limits.sagittal_torque`` / ``abduction_torque``; default 300 N m (the paper's
  amplifiers) and no abduction line.
* SMM mass m (kg) and effective gravity g_eff (m/s^2) for E: ``parameters.smm.mass`` /
  ``smm.mass`` / ``effective_mass`` and ``parameters.smm.gravity`` / ``smm.gravity`` /
  ``effective_gravity`` / ``g_eff``; defaults 60 kg and 9.81 m/s^2 (the paper's SMM), said in the
  panel's legend.
* energy target (J): ``parameters.smm.energy``, ``energy_target``, ``target_energy``,
  ``system_energy``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .runs import find_in_metadata, metadata_number, open_run

__all__ = ["plot_run", "save_summary", "PANELS", "apex_steps", "energy_series", "torque_limit",
           "torque_limits", "TorqueLimits", "DEFAULT_TORQUE_LIMIT", "DEFAULT_SMM_MASS",
           "DEFAULT_SMM_GRAVITY"]

PANELS = ("apex_height", "forward_speed", "terrain", "leg_angle", "grf_z", "motor_torque",
          "energy", "summary")
SIDES = ("left", "right")
SIDE_COLOURS = {"left": "C0", "right": "C3"}
#: Motor torque limit (N m) used when the metadata gives none: the paper's 300 N m.
DEFAULT_TORQUE_LIMIT = 300.0
#: The paper's spring-mass model mass (kg) and gravity (m/s^2), when the metadata gives none.
DEFAULT_SMM_MASS = 60.0
DEFAULT_SMM_GRAVITY = 9.81

_NO_POLICY = "no swing-leg policy in this run"
#: The motor torque panel shows the last this many seconds of a longer run (s).
_TORQUE_WINDOW_S = 2.0


def _note(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=9,
            color="0.35", wrap=True)


def _column(log: pd.DataFrame, name: str) -> np.ndarray:
    return log[name].to_numpy(dtype=float)


def apex_steps(log: pd.DataFrame, events: pd.DataFrame | None) -> pd.DataFrame:
    """Per-step apex table with at least ``step``, ``time`` (s), ``com_z`` (m) and ``com_vx``
    (m/s): :func:`atrias_pin.logs.apex_table` when available, else the events' ``apex`` rows."""
    try:
        from atrias_pin.logs import apex_table

        return apex_table(log, events)
    except ImportError:
        pass
    except ValueError:
        if events is None or not len(events):
            raise
    if events is None or "event" not in events.columns:
        return pd.DataFrame(columns=["step", "time", "com_z", "com_vx"])
    apex = events[events["event"] == "apex"].sort_values("time").reset_index(drop=True)
    out = pd.DataFrame({"step": np.arange(len(apex)), "time": apex["time"].astype(float)})
    for c in ("com_x", "com_z", "com_vx", "com_vz"):
        out[c] = apex[c].astype(float) if c in apex.columns else np.nan
    return out


def _mean_std(values: np.ndarray) -> tuple[float, float]:
    values = values[np.isfinite(values)]
    if not len(values):
        return math.nan, math.nan
    return float(values.mean()), float(values.std(ddof=1)) if len(values) > 1 else math.nan


@dataclass(frozen=True)
class TorqueLimits:
    """The motor torque limits of a run (N m; None: no limit) and where they come from
    (``source``: e.g. "upgrade-700", "ideal actuators", "robot.limits", "default")."""

    sagittal: float | None
    abduction: float | None
    source: str

    @property
    def limited(self) -> bool:
        """False for ideal actuators (torque sources without limits)."""
        return self.sagittal is not None or self.abduction is not None


def _positive(value: Any) -> float | None:
    if isinstance(value, bool) or value is None:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) and x > 0 else None


def _preset_limits(name: str) -> tuple[float, float] | None:
    """Sagittal and abduction limits (N m) of a torque-limit preset of the paper preset, or None."""
    try:
        from atrias_pin.sim.actuator_params import load_actuator_params

        params = load_actuator_params("paper", name)
    except (ImportError, ValueError, OSError):
        return None
    return float(params.sagittal_torque_limit), float(params.abduction_torque_limit)


def torque_limits(metadata: Mapping | None) -> TorqueLimits:
    """The torque limits the run's actuators had, from its metadata (module docstring)."""
    metadata = metadata if isinstance(metadata, Mapping) else {}
    actuators = metadata.get("actuator_parameters")
    actuators = actuators if isinstance(actuators, Mapping) else {}
    mode = actuators.get("mode", metadata.get("actuators"))
    preset = metadata.get("torque_limit")
    limit = actuators.get("limit")
    name = limit.get("name") if isinstance(limit, Mapping) else None
    name = name if isinstance(name, str) else preset if isinstance(preset, str) else None
    if mode == "ideal":
        return TorqueLimits(None, None, "ideal actuators")
    derived = actuators.get("derived")
    if isinstance(derived, Mapping):
        sag = _positive(derived.get("sagittal_torque_limit"))
        abd = _positive(derived.get("abduction_torque_limit"))
        if sag is not None:
            return TorqueLimits(sag, abd, name or "actuator_parameters")
    if name is not None:
        found = _preset_limits(name)
        if found is not None:
            return TorqueLimits(found[0], found[1], name)
    if mode is None and not actuators:  # a log without actuator information
        sag = next((x for k in ("torque_limit", "sagittal_torque", "motor_torque_limit")
                    if (x := _positive(metadata.get(k))) is not None), None)
        source = "metadata"
        if sag is None:
            sag = metadata_number(metadata, "parameters.robot.limits.sagittal_torque",
                                  "parameters.limits.sagittal_torque")
            source = "robot.limits"
        abd = _positive(metadata.get("abduction_torque"))
        if abd is None:
            abd = metadata_number(metadata, "parameters.robot.limits.abduction_torque",
                                  "parameters.limits.abduction_torque")
        if sag is not None:
            return TorqueLimits(sag, abd, source)
    return TorqueLimits(DEFAULT_TORQUE_LIMIT, None, "default")


def torque_limit(metadata: Mapping, abduction: bool = False) -> float | None:
    """Torque limit (N m) of the sagittal motors or, with ``abduction``, of the abduction motors:
    None for ideal actuators (no limit) and for an unknown abduction limit; see
    :func:`torque_limits` and the module docstring."""
    limits = torque_limits(metadata)
    return limits.abduction if abduction else limits.sagittal


def energy_series(log: pd.DataFrame, metadata: Mapping) -> tuple[np.ndarray | None, str, str]:
    """System energy E (J) per tick, the column it came from ("ctrl.energy" or "computed") and a
    legend text. Computed as m (vx^2 + vz^2)/2 + m g_eff z from ``com_vx``, ``com_vz``, ``com_z``
    (None if they are missing)."""
    if "ctrl.energy" in log.columns:
        return _column(log, "ctrl.energy"), "ctrl.energy", "E (ctrl.energy)"
    if not all(c in log.columns for c in ("com_vx", "com_vz", "com_z")):
        return None, "", ""
    mass = metadata_number(metadata, "parameters.smm.mass", "smm.mass", "effective_mass")
    grav = metadata_number(metadata, "parameters.smm.gravity", "smm.gravity", "effective_gravity",
                           "g_eff")
    note = []
    if mass is None:
        mass = DEFAULT_SMM_MASS
        note.append(f"m = {mass:g} kg default")
    if grav is None:
        grav = DEFAULT_SMM_GRAVITY
        note.append(f"g = {grav:g} m/s² default")
    e = 0.5 * mass * (_column(log, "com_vx") ** 2 + _column(log, "com_vz") ** 2) \
        + mass * grav * _column(log, "com_z")
    label = "E from COM" + (f" ({', '.join(note)})" if note else "")
    return e, "computed", label


def _flight_mask(log: pd.DataFrame) -> np.ndarray:
    cols = [f"contact.{s}" for s in SIDES if f"contact.{s}" in log.columns]
    mask = np.ones(len(log), dtype=bool)
    for c in cols:
        mask &= log[c].astype(object).to_numpy() == "none"
    return mask


def _pm(mean_std: tuple[float, float], unit: str) -> str:
    mean, std = mean_std
    if not math.isfinite(mean):
        return "n/a"
    return f"{mean:.3f} ± {std:.3f} {unit}" if math.isfinite(std) else f"{mean:.3f} {unit}"


def _step_panel(ax, steps: pd.DataFrame, column: str, label: str, unit: str, gid: str) -> tuple:
    values = steps[column].to_numpy(dtype=float) if column in steps.columns else np.zeros(0)
    mean, std = _mean_std(values)
    if len(values):
        x = steps["step"].to_numpy(dtype=float)
        (line,) = ax.plot(x, values, "o-", color="k", ms=4, lw=1, label=label)
        line.set_gid(gid)
        if math.isfinite(mean):
            ax.axhline(mean, color="C1", lw=1.2, label="mean").set_gid(f"{gid}.mean")
            if math.isfinite(std):
                ax.axhspan(mean - std, mean + std, color="C1", alpha=0.2, lw=0, label="± 1 std")
        text = f"{mean:.3f} ± {std:.3f} {unit}" if math.isfinite(std) else f"{mean:.3f} {unit}"
        ax.set_title(f"{label}: {text}", fontsize=10)
        # the legend above the axes, where it covers no point
        ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.08), ncol=3, frameon=False,
                  borderaxespad=0.0)
    else:
        ax.set_title(label, fontsize=10)
        _note(ax, "no flight phase (apex) found in this run")
    ax.set_xlabel("step")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # steps are whole numbers
    ax.set_ylabel(f"{label} ({unit})")
    return mean, std


def plot_run(log: pd.DataFrame, events: pd.DataFrame | None = None,
             metadata: Mapping | None = None, *, title: str | None = None) -> Figure:
    """The run's figure (panels in the module docstring); returns a matplotlib Figure (Agg canvas).

    ``log``: per-tick DataFrame (``time`` in s, columns of the gait log); ``events``: events table
    (``time``, ``event``, ``side``...) or None; ``metadata``: the run's metadata dict or None.
    """
    from .errors import LogContentError, VizTypeError

    if not isinstance(log, pd.DataFrame):
        raise VizTypeError(f"log = {log!r:.60} ({type(log).__name__}): must be a pandas DataFrame "
                           "(the run's per-tick log, e.g. open_run(path).log)")
    if events is not None and not isinstance(events, pd.DataFrame):
        raise VizTypeError(f"events = {events!r:.60} ({type(events).__name__}): must be None or a "
                           "pandas DataFrame (the run's events table)")
    if metadata is not None and not isinstance(metadata, Mapping):
        raise VizTypeError(f"metadata = {metadata!r:.60} ({type(metadata).__name__}): must be None or "
                           "a dict (the run's metadata.json)")
    if title is not None and not isinstance(title, str):
        raise VizTypeError(f"title = {title!r:.60} ({type(title).__name__}): must be None or a str")
    metadata = dict(metadata or {})
    if "time" not in log.columns:
        raise LogContentError(f"log has no 'time' column (columns: {list(log.columns)[:10]})")
    fig = Figure(figsize=(12, 12), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(4, 2)
    panels = dict(zip(PANELS, axes.flat))
    for name, ax in panels.items():
        ax.set_label(name)
    t = _column(log, "time")

    try:
        steps = apex_steps(log, events)
    except (ValueError, KeyError):
        steps = pd.DataFrame(columns=["step", "time", "com_z", "com_vx"])
    height = _step_panel(panels["apex_height"], steps, "com_z", "apex height", "m", "apex.com_z")
    speed = _step_panel(panels["forward_speed"], steps, "com_vx", "forward speed", "m/s",
                        "apex.com_vx")

    ax = panels["terrain"]
    cols = [(s, f"terrain_height.{s}") for s in SIDES if f"terrain_height.{s}" in log.columns]
    for side, c in cols:
        (line,) = ax.plot(t, _column(log, c), color=SIDE_COLOURS[side], lw=1, label=f"{side} foot",
                          drawstyle="steps-post")
        line.set_gid(c)
    if cols:
        ax.legend(fontsize=7)
    else:
        _note(ax, "no terrain_height columns in this log")
    terrain_md = metadata.get("terrain")
    kind = (str(terrain_md.get("kind", "flat")) if isinstance(terrain_md, dict)
            else "flat" if terrain_md is None else "?")
    ax.set_title(f"terrain under the feet ({kind})", fontsize=10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("height (m)")

    ax = panels["leg_angle"]
    ax.set_title("virtual leg angle in flight vs α*(t)", fontsize=10)
    # the running controller logs alpha* as ctrl.alpha_star (ctrl.alpha_desired: older logs)
    desired = next((c for c in ("ctrl.alpha_star", "ctrl.alpha_desired") if c in log.columns), None)
    have = [c for c in ("ctrl.alpha", desired) if c is not None and c in log.columns]
    if have:
        flight = _flight_mask(log)
        styles = {"ctrl.alpha": dict(color="k", lw=1.2, label="α (virtual leg)"),
                  desired: dict(color="C2", lw=1.2, ls="--", label="α*(t) policy")}
        for c in have:
            y = np.where(flight, _column(log, c), np.nan)
            (line,) = ax.plot(t, y, **styles[c])
            line.set_gid(c)
        ax.legend(fontsize=7)
        if not np.any(flight & np.isfinite(np.column_stack([_column(log, c) for c in have])).any(1)):
            _note(ax, "no flight phase with leg angle samples")
    else:
        _note(ax, _NO_POLICY)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("α (rad)")

    ax = panels["grf_z"]
    cols = [(s, f"grf.{s}.z") for s in SIDES if f"grf.{s}.z" in log.columns]
    for side, c in cols:
        (line,) = ax.plot(t, _column(log, c), color=SIDE_COLOURS[side], lw=1, label=f"{side}")
        line.set_gid(c)
    if cols:
        ax.legend(fontsize=7)
    else:
        _note(ax, "no grf.<side>.z columns in this log")
    ax.set_title("vertical ground reaction force", fontsize=10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("F_z (N)")

    ax = panels["motor_torque"]
    cols = [c for c in log.columns if str(c).startswith("tau.")]
    limits = torque_limits(metadata)
    limit, abd_limit = limits.sagittal, limits.abduction
    peaks = []
    for i, c in enumerate(cols):
        abd = "abduction" in c
        (line,) = ax.plot(t, _column(log, c), lw=0.9 if not abd else 0.7,
                          alpha=1.0 if not abd else 0.6, label=c[len("tau."):], color=f"C{i % 10}")
        line.set_gid(c)
        values = np.abs(_column(log, c))
        if not abd and np.isfinite(values).any():
            peaks.append(float(np.nanmax(values)))
    peak = max(peaks) if peaks else math.nan
    source = f" ({limits.source})" if limits.source not in ("default", "metadata") else ""
    for sign in (1, -1):
        if limit is not None:
            ax.axhline(sign * limit, color="r", ls="--", lw=1.2,
                       label=f"limit ±{limit:.4g} N·m{source}" if sign > 0 else None).set_gid(
                "limit" if sign > 0 else "-limit")
        if abd_limit is not None and any("abduction" in c for c in cols):
            ax.axhline(sign * abd_limit, color="0.4", ls=":", lw=1,
                       label=f"abduction limit ±{abd_limit:.4g} N·m" if sign > 0 else None).set_gid(
                "abduction_limit" if sign > 0 else "-abduction_limit")
    if not limits.limited:
        ax.plot([], [], ls="none", label=f"no limit ({limits.source})")[0].set_gid("no_limit")
    torque_title = "motor torques against their limits"
    if cols:
        ax.legend(fontsize=6, ncol=3, loc="lower left", bbox_to_anchor=(0.0, 1.08), frameon=False,
                  borderaxespad=0.0)
        if len(t) and t[-1] - t[0] > 2 * _TORQUE_WINDOW_S:
            # 20 s of torques at the control rate are a solid band: show the last strides
            # (the lines hold the whole run; the summary gives its peak)
            ax.set_xlim(t[-1] - _TORQUE_WINDOW_S, t[-1])
            torque_title += f" (last {_TORQUE_WINDOW_S:g} s)"
    else:
        _note(ax, "no tau.<actuator> columns in this log")
    ax.set_title(torque_title, fontsize=10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("torque (N·m)")

    ax = panels["energy"]
    energy, source, label = energy_series(log, metadata)
    if energy is not None:
        (line,) = ax.plot(t, energy, color="k", lw=1, label=label)
        line.set_gid("energy")
        # the running controller logs ctrl.target_energy (the others: older or custom logs)
        target_col = next((c for c in ("ctrl.target_energy", "ctrl.energy_target",
                                       "ctrl.energy_desired") if c in log.columns), None)
        if target_col is not None:
            (line,) = ax.plot(t, _column(log, target_col), color="C1", ls="--", lw=1.2,
                              label=f"target ({target_col})")
            line.set_gid(target_col)
        else:
            target = metadata_number(metadata, "parameters.smm.energy", "energy_target",
                                     "target_energy", "system_energy")
            if target is not None:
                ax.axhline(target, color="C1", ls="--", lw=1.2,
                           label=f"target {target:.0f} J").set_gid("energy_target")
        ax.legend(fontsize=7)
    else:
        _note(ax, "no ctrl.energy and no COM columns to compute E")
    ax.set_title("system energy", fontsize=10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("E (J)")

    ax = panels["summary"]
    ax.axis("off")
    status = metadata.get("status", "?")
    reason = str(metadata.get("status_reason") or "")
    if len(reason) > 60:
        reason = reason[:59] + "…"
    amplitude = terrain_md.get("amplitude") if isinstance(terrain_md, dict) else None
    terrain_text = kind + (f", amplitude {float(amplitude):g} l0"
                           if isinstance(amplitude, (int, float)) and not isinstance(amplitude, bool)
                           else "")
    limit_text = (f"{limit:.4g} N·m ({limits.source})" if limit is not None
                  else f"no limit ({limits.source})")
    lines = [f"status: {status}"] + ([f"  {reason}"] if reason else []) + [
             f"controller: {metadata.get('controller', '?')}, start: {metadata.get('start', '?')}",
             f"actuators: {metadata.get('actuators', '?')}, torque limit {limit_text}",
             f"terrain: {terrain_text}, seed: {metadata.get('seed', '?')}",
             f"time: {t[0]:.2f} - {t[-1]:.2f} s, {len(log)} ticks" if len(t) else "empty log",
             f"steps (flight phases): {len(steps)}",
             f"apex height: {_pm(height, 'm')}",
             f"forward speed: {_pm(speed, 'm/s')}",
             f"peak sagittal torque: {'n/a' if math.isnan(peak) else f'{peak:.0f}'} / "
             + (f"{limit:.4g} N·m" if limit is not None else f"no limit ({limits.source})")]
    ax.text(0.02, 0.95, "\n".join(lines), transform=ax.transAxes, va="top", family="monospace",
            fontsize=9)
    if title:
        fig.suptitle(title)
    return fig


def save_summary(run_dir: str | os.PathLike, png_path: str | os.PathLike | None = None,
                 dpi: int = 100) -> Path:
    """Plot a run directory (:func:`plot_run`) into a PNG file (default ``<run_dir>/summary.png``);
    returns its path. Raises the viewer's errors for a missing or non-run directory and an
    unwritable path."""
    import io

    from .errors import VizError
    from .files import check_output_path, write_atomic

    if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)) or not 10 <= dpi <= 1200:
        raise VizError(f"dpi = {dpi!r}: must be a whole number in [10, 1200] (dots per inch)")
    run = open_run(run_dir)
    out = check_output_path(png_path if png_path is not None else run.path / "summary.png",
                            "png_path")
    fig = plot_run(run.log, run.events, run.metadata, title=f"run {run.path.name}")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return write_atomic(out, buf.getvalue(), "png_path")
