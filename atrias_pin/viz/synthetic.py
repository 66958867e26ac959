"""A synthetic run directory: a plausible running gait for trying the viewer without the simulator.

The trajectory is kinematic, not simulated: the boom yaw advances at a constant travel speed, the
legs alternate stance (leg angle sweeping back, leg compressing like a spring) and swing (leg
shortened and brought forward), and the hip height follows the stance leg on the ground and a
ballistic arc in flight. Forces, torques, energies and the controller signals are simple functions
of that gait with the right shapes and magnitudes. The files follow the run directory format of
:mod:`atrias_pin.logs` (``metadata.json``, ``log.parquet``, ``events.parquet``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from .terrain import terrain_segments

__all__ = ["write_synthetic_run", "synthetic_log"]

SIDES = ("left", "right")
_FORMAT_NAME = "atrias-pin-run"


def _alpha_policy(t):
    """The paper's swing-leg policy alpha*(t) (rad), t in s after apex (section IV)."""
    return 12.835 * t**3 - 2.9736 * t**2 + 1.9343 * t + 1.1389


def synthetic_log(robot, duration: float = 3.0, rate: float = 500.0, speed: float = 2.0,
                  terrain: Mapping | None = None, step_period: float = 0.36,
                  stance_fraction: float = 0.5, seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Per-tick log, events table and parameters of a synthetic run.

    ``duration`` (s), ``rate`` (ticks per s), ``speed`` (travel speed, m/s), ``terrain`` (a
    description as in ``metadata["terrain"]``), ``step_period`` (s per step), ``stance_fraction``
    (part of a step in stance). ``seed`` drives small measurement-like noise on the controller's
    signals.
    """
    from atrias_pin.model import fourbar
    from atrias_pin.model.wholebody import (effective_point_mass, robot_com_world, sagittal_point,
                                            standing_configuration)

    rng = np.random.default_rng(seed)
    segments = terrain_segments(terrain)
    g = robot.params.geometry
    R = robot.travel_radius
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    stance_time = step_period * stance_fraction
    flight_time = step_period - stance_time
    sweep, rest_length, compression, swing_shortening = 0.3, 0.95, 0.07, 0.18
    x_hip = speed * t
    step = np.floor(t / step_period).astype(int)
    in_step = t - step * step_period
    stance_now = in_step < stance_time
    # stance side of each step alternates; per side: own stance, then swing through the next step
    phi = {}
    length = {}
    for k, side in enumerate(SIDES):
        own = (step % 2) == k
        stride_time = np.where(own, in_step, in_step + step_period)  # time since own touchdown
        s_stance = np.clip(stride_time / stance_time, 0, 1)
        swing_u = np.clip((stride_time - stance_time) / (2 * step_period - stance_time), 0, 1)
        stance = own & stance_now
        phi[side] = np.where(stance, math.pi - sweep + 2 * sweep * s_stance,
                             math.pi + sweep - 2 * sweep * (0.5 - 0.5 * np.cos(math.pi * swing_u)))
        length[side] = np.where(stance, rest_length - compression * np.sin(math.pi * s_stance),
                                rest_length - swing_shortening * np.sin(math.pi * swing_u))
    # ground under each touchdown: hip x plus the foot's lead at touchdown
    lead = rest_length * math.sin(sweep)
    n_steps = int(step.max()) + 2
    td_x = np.arange(n_steps) * step_period * speed + lead
    td_height = segments.height_at(td_x)
    stance_side = np.where(step % 2 == 0, "left", "right")
    stance_phi = np.where(stance_side == "left", phi["left"], phi["right"])
    stance_len = np.where(stance_side == "left", length["left"], length["right"])
    z_stance = td_height[step] + g.foot_radius + stance_len * np.cos(stance_phi - math.pi)
    z_takeoff = td_height[step] + g.foot_radius + rest_length * math.cos(sweep)
    z_touchdown = td_height[step + 1] + g.foot_radius + rest_length * math.cos(sweep)
    grav = robot.gravity
    tau_f = in_step - stance_time
    vz0 = (z_touchdown - z_takeoff + 0.5 * grav * flight_time**2) / flight_time
    z_flight = z_takeoff + vz0 * tau_f - 0.5 * grav * tau_f**2
    z_hip = np.where(stance_now, z_stance, z_flight)

    # boom roll from hip height: tabulated at the standing configuration
    q_stand = standing_configuration(robot)
    i_roll = robot.q_index["boom_roll"]
    import pinocchio as pin

    hip_joint = robot.model.getJointId("left_hip_abduction")
    rolls = np.linspace(-0.3, 0.6, 181)
    hip_z = []
    for roll in rolls:
        qq = q_stand.copy()
        qq[i_roll] = roll
        pin.forwardKinematics(robot.model, robot.data, qq)
        hip_z.append(robot.data.oMi[hip_joint].translation[2])
    roll = np.interp(z_hip, np.array(hip_z), rolls)
    pitch = 0.03 * np.sin(2 * math.pi * t / step_period)

    coords = {n_: np.zeros(n) for n_ in robot.independent_joints}
    coords["boom_yaw"] = x_hip / R
    coords["boom_roll"] = roll
    coords["torso_pitch"] = pitch
    for side in SIDES:
        tf, tb = fourbar.segment_angles(length[side], phi[side], g.segment_length)
        coords[f"{side}_thigh_front"] = tf
        coords[f"{side}_thigh_back"] = tb
        coords[f"{side}_motor_front"] = tf + 0.01 * np.sin(math.pi * np.clip(in_step / stance_time, 0, 1))
        coords[f"{side}_motor_back"] = tb
    q_ind = np.column_stack([coords[n_] for n_ in robot.independent_joints])
    q = q_ind @ robot.independent_matrix.T
    v = np.gradient(q, t, axis=0)
    names = [robot.model.names[j] for j in range(1, robot.model.njoints)]

    com = np.zeros((n, 2))
    feet = {s: np.zeros((n, 2)) for s in SIDES}
    fids = {s: robot.frame_id[f"{s}_foot"] for s in SIDES}
    for i in range(n):
        p, _, _ = robot_com_world(robot, q[i])
        com[i] = sagittal_point(robot, p)[0]
        pin.updateFramePlacements(robot.model, robot.data)
        for s in SIDES:
            feet[s][i] = sagittal_point(robot, robot.data.oMf[fids[s]].translation)[0]
    # travel x = R * angle: unwrap the angle past +-pi (the sagittal map is atan2-based)
    com[:, 0] = R * np.unwrap(com[:, 0] / R)
    for s in SIDES:
        feet[s][:, 0] = R * np.unwrap(feet[s][:, 0] / R)
    com_v = np.gradient(com, t, axis=0)

    point_mass = effective_point_mass(robot)
    mass, g_eff = point_mass.mass, point_mass.gravity
    log: dict[str, Any] = {"time": t, "com_x": com[:, 0], "com_z": com[:, 1],
                           "com_vx": com_v[:, 0], "com_vz": com_v[:, 1], "torso_pitch": pitch}
    for j, name in enumerate(names):
        log[f"q.{name}"] = q[:, robot.q_index[name]]
    for name in names:
        log[f"v.{name}"] = v[:, robot.v_index[name]]
    s_stance = np.clip(in_step / stance_time, 0, 1)
    peak_force = mass * grav * step_period / stance_time * math.pi / 2  # impulse balance
    for k, side in enumerate(SIDES):
        stance = stance_now & (stance_side == side)
        fz = np.where(stance, peak_force * np.sin(math.pi * s_stance), 0.0)
        fx = np.where(stance, -fz * np.tan(phi[side] - math.pi), 0.0)
        log[f"grf.{side}.x"] = fx
        log[f"grf.{side}.z"] = fz
        for part, sign in (("front", 1.0), ("back", -1.0)):
            log[f"tau.{side}_{part}_motor"] = np.where(
                stance, sign * 0.8 * robot.params.limits.sagittal_torque * np.sin(math.pi * s_stance),
                sign * 20.0 * np.sin(2 * math.pi * t / step_period))
        log[f"tau.{side}_abduction_motor"] = 5.0 * np.sin(2 * math.pi * t / step_period + k)
        log[f"contact.{side}"] = np.where(stance, "stick", "none")
        log[f"terrain_height.{side}"] = segments.height_at(feet[side][:, 0])
    energy = 0.5 * mass * (com_v[:, 0] ** 2 + com_v[:, 1] ** 2) + mass * g_eff * com[:, 1]
    flight = ~stance_now
    apex_offset = vz0 / grav
    since_apex = np.where(flight, tau_f - apex_offset, np.nan)
    alpha_desired = np.where(since_apex >= 0, _alpha_policy(np.maximum(since_apex, 0)),
                             _alpha_policy(0.0))
    alpha_desired = np.where(flight, alpha_desired, np.nan)
    primary = np.where(step % 2 == 0, "right", "left")  # the next stance leg
    leg_vec = np.where(primary[:, None] == "left", feet["left"], feet["right"]) - com
    alpha = np.arctan2(-leg_vec[:, 1], leg_vec[:, 0])
    log["ctrl.alpha"] = np.where(flight, alpha, np.nan)
    log["ctrl.alpha_desired"] = alpha_desired
    log["ctrl.energy"] = energy + rng.normal(0, 0.5, n)
    target = float(np.mean(energy))
    log["ctrl.energy_target"] = np.full(n, target)
    frame = pd.DataFrame(log)

    rows = []
    steps = np.arange(int(step.max()) + 1)
    z_to_step = td_height[steps] + g.foot_radius + rest_length * math.cos(sweep)
    z_td_step = td_height[steps + 1] + g.foot_radius + rest_length * math.cos(sweep)
    apex_delay = (z_td_step - z_to_step + 0.5 * grav * flight_time**2) / flight_time / grav
    for k_step in steps:
        side = SIDES[k_step % 2]
        takeoff = k_step * step_period + stance_time
        for name, time, ev_side in (("touchdown", k_step * step_period, side),
                                    ("takeoff", takeoff, side),
                                    ("apex", takeoff + apex_delay[k_step], "")):
            if time > t[-1] or (name == "touchdown" and k_step == 0):
                continue
            i = int(np.clip(np.searchsorted(t, time), 0, n - 1))
            rows.append({"time": float(time), "event": name, "side": ev_side,
                         "com_x": com[i, 0], "com_z": com[i, 1], "com_vx": com_v[i, 0],
                         "com_vz": com_v[i, 1]})
    events = pd.DataFrame(rows, columns=["time", "event", "side", "com_x", "com_z", "com_vx",
                                         "com_vz"]).sort_values("time", kind="stable",
                                                                ignore_index=True)
    parameters = {
        "preset": "paper",
        "robot": {"limits": {"sagittal_torque": robot.params.limits.sagittal_torque,
                             "abduction_torque": robot.params.limits.abduction_torque}},
        "smm": {"mass": mass, "gravity": g_eff, "energy": target},
        "synthetic": {"speed": speed, "step_period": step_period, "stance_fraction": stance_fraction,
                      "rate": rate},
    }
    return frame, events, parameters


def write_synthetic_run(path: str | os.PathLike, robot=None, *, duration: float = 3.0,
                        rate: float = 500.0, speed: float = 2.0, terrain: Mapping | None = None,
                        status: str = "completed", seed: int = 0, **gait) -> Path:
    """Write a synthetic run directory at ``path`` (created; must not hold files); returns it.

    See :func:`synthetic_log` for the arguments. ``terrain`` defaults to flat ground.
    """
    if robot is None:
        from atrias_pin.model import load_robot

        robot = load_robot("paper")
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    if any(path.iterdir()):
        raise FileExistsError(f"write_synthetic_run: {str(path)!r} is not empty")
    terrain = dict(terrain) if terrain else {"kind": "flat"}
    log, events, parameters = synthetic_log(robot, duration, rate, speed, terrain, seed=seed, **gait)
    pq.write_table(pa.Table.from_pandas(log, preserve_index=False), path / "log.parquet")
    pq.write_table(pa.Table.from_pandas(events, preserve_index=False), path / "events.parquet")
    try:
        from atrias_pin.logs.schema import FORMAT_NAME, FORMAT_VERSION
    except ImportError:
        FORMAT_NAME, FORMAT_VERSION = _FORMAT_NAME, 1
    metadata = {
        "format": FORMAT_NAME, "format_version": FORMAT_VERSION, "status": status,
        "status_reason": "synthetic trajectory (atrias_pin.viz.synthetic), not a simulation",
        "parameters": parameters, "seed": seed, "terrain": terrain,
        "sim_time_s": float(log["time"].iloc[-1]), "n_ticks": int(len(log)),
        "n_events": int(len(events)),
        "columns": {c: {"dtype": "string" if c.startswith("contact.") else "float64"}
                    for c in log.columns},
    }
    (path / "metadata.json").write_text(json.dumps(metadata, indent=2), encoding="utf-8")
    return path
