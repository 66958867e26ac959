"""Run plant and controller at their rates and write the run directory (streaming)."""

from __future__ import annotations

import dataclasses
import math
import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pinocchio as pin

from ..errors import AtriasValueError
from ..interface import ACTUATORS, Command, Controller, Measurement
from ..interrupts import Terminated, install_sigterm_handler
from ..logs import RunWriter
from ..model.robot import Robot
from ..model.urdf import SIDES
from ..model.wholebody import (_angle_derivatives, com_state, robot_effective_point_mass,
                               standing_configuration)
from .params import SimParams, load_sim_params
from .plant import Plant, PlantError
from .terrain import Terrain


class SimulationInputError(AtriasValueError):
    """A bad argument to :func:`simulate` (the message names it, its value and what is allowed)."""


@dataclass(frozen=True)
class RunResult:
    """Outcome of :func:`simulate`: run directory, status (completed / fell / diverged /
    interrupted / terminated / error), reason, simulated and wall time (s), control ticks."""

    path: Path | None
    status: str
    reason: str
    sim_time: float
    wall_time: float
    n_ticks: int


def _check_duration(duration) -> float:
    try:
        d = float(duration)
    except (TypeError, ValueError):
        raise SimulationInputError(f"duration = {duration!r}: must be a number of seconds > 0") from None
    if not (math.isfinite(d) and d > 0):
        raise SimulationInputError(f"duration = {duration!r}: must be finite and > 0 s")
    return d


class _Recorder:
    """Builds log rows and events from the plant (truth side of the simulator)."""

    def __init__(self, plant: Plant, controller: Controller):
        self.plant = plant
        self.robot = plant.robot
        self.controller = controller
        self.joints = [self.robot.model.names[j] for j in range(1, self.robot.model.njoints)]
        self.hip_joint = self.robot.model.getJointId("left_hip_abduction")
        self.prev_modes = {s: "none" for s in SIDES}
        self.prev_vz = None

    def row(self, state, command: Command) -> dict:
        plant, robot = self.plant, self.robot
        q, v = plant.full(state)
        c = com_state(robot, q, v)
        row = {"time": state.time, "com_x": c.x, "com_z": c.z, "com_vx": c.vx, "com_vz": c.vz,
               "torso_pitch": float(q[robot.q_index["torso_pitch"]])}
        for j in self.joints:
            row[f"q.{j}"] = float(q[robot.q_index[j]])
        for j in self.joints:
            row[f"v.{j}"] = float(v[robot.v_index[j]])
        row.update(plant.actuators.signals(state.actuator, command, q, v))
        feet = plant.last.get("feet", {})
        for side in SIDES:
            if side in feet:
                cf, h, p, _ = feet[side]
                _, grad, _ = _angle_derivatives(p)
                tangent = np.array([grad[0], grad[1]]) / np.linalg.norm(grad)
                row[f"grf.{side}.x"] = float(cf.force[:2] @ tangent)
                row[f"grf.{side}.z"] = float(cf.force[2])
                row[f"terrain_height.{side}"] = h
            else:
                row[f"grf.{side}.x"] = row[f"grf.{side}.z"] = 0.0
                row[f"terrain_height.{side}"] = float("nan")
            row[f"contact.{side}"] = state.contacts[side].mode
        row["energy.mechanical"] = plant.energy(state)
        for k, val in self.controller.signals().items():
            row[f"ctrl.{k}"] = float(val)
        return row

    def events(self, state, writer: RunWriter) -> None:
        q, v = self.plant.full(state)
        c = None
        for side in SIDES:
            mode = state.contacts[side].mode
            was = self.prev_modes[side]
            if (was == "none") != (mode == "none"):
                c = c or com_state(self.robot, q, v)
                writer.event(state.time, "touchdown" if was == "none" else "takeoff", side,
                             com_x=c.x, com_z=c.z, com_vx=c.vx, com_vz=c.vz)
            self.prev_modes[side] = mode
        if all(m == "none" for m in self.prev_modes.values()):
            c = c or com_state(self.robot, q, v)
            if self.prev_vz is not None and self.prev_vz > 0 >= c.vz:
                writer.event(state.time, "apex", "", com_x=c.x, com_z=c.z, com_vx=c.vx, com_vz=c.vz)
            self.prev_vz = c.vz
        else:
            self.prev_vz = None

    def hip_height(self, state) -> float:
        q = self.plant.Ap @ state.q  # the plant's own model (rotor spin angles when geared)
        pin.forwardKinematics(self.plant.model, self.plant.data, q)
        p = self.plant.data.oMi[self.hip_joint].translation
        x, _, _ = _angle_derivatives(p)
        return float(p[2] - self.plant.terrain.height(self.robot.travel_radius * x))


def simulate(robot: Robot, controller: Controller | str, terrain: Terrain | str | Path | None = "flat",
             duration: float = 10.0, seed: int = 0, out_dir: str | Path | None = None,
             params: SimParams | None = None, initial_configuration: np.ndarray | None = None,
             actuators="sea", progress: Callable[[float, float], None] | None = None,
             metadata: dict | None = None, overwrite: bool = False, *,
             amplitude: float | None = None, torque_limit: str | None = None) -> RunResult:
    """Simulate ``controller`` on ATRIAS for ``duration`` s and write a run directory.

    ``controller``, ``terrain`` and ``actuators`` are objects or names resolved by
    :mod:`atrias_pin.resolve`: a controller name (``"stand"``, ...; built with ``params``), terrain
    ``"flat"`` (default; None means flat too), ``"tiles"`` (``amplitude`` a fraction of l0, default
    0.2, tiles drawn from ``seed``) or a ``.csv`` path, actuators ``"sea"`` (default; None means sea
    too; ``torque_limit`` preset, default ``paper-300``) or ``"ideal"``, with the ``paper`` preset's
    actuator tables (build other ones with :func:`atrias_pin.resolve.resolve_actuators`). An option
    that does not apply (``amplitude`` with a flat terrain, ``torque_limit`` with ideal actuators or
    an actuator object) raises :class:`atrias_pin.resolve.NotApplicableError`.

    The controller runs every ``params.step.control_dt`` with zero-order hold over
    ``params.step.substeps`` plant steps; it gets encoder angles with Gaussian noise
    (``params.sensors.noise_std``, drawn from ``numpy.random.default_rng(seed)``). The run stops early
    if the robot falls (hip below ``fall_height`` above the ground under it, or trunk pitch beyond
    ``max_pitch_deg``) or diverges (non-finite state, a joint speed above ``max_speed``, a hard stop
    penetrated too far), on Ctrl-C (status ``interrupted``) or on SIGTERM (status ``terminated``;
    the SIGTERM handler is installed only while the run is in progress and only in the main thread,
    and the previous one is restored, see :mod:`atrias_pin.interrupts`); every stop leaves a valid
    run directory with its status. ``seed`` is a whole number >= 0.
    ``out_dir`` None runs without writing anything. ``params`` default: the ``paper`` preset's
    simulator tables. ``progress(sim_time, wall_time)`` is called
    about every 0.1 s of simulated time.
    """
    from ..resolve import resolve_actuators, resolve_controller, resolve_terrain

    duration = _check_duration(duration)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SimulationInputError(f"seed = {seed!r}: must be a whole number >= 0")
    params = params if params is not None else load_sim_params("paper")
    terrain = resolve_terrain("flat" if terrain is None else terrain, robot, amplitude=amplitude, seed=seed)
    actuators = resolve_actuators("sea" if actuators is None else actuators, robot, torque_limit=torque_limit)
    controller = resolve_controller(controller, robot, params, actuators)
    plant = Plant(robot, params, terrain, actuators)
    q0 = initial_configuration if initial_configuration is not None else \
        standing_configuration(robot, ground_height=float(terrain.height(0.0)))
    state = plant.initial_state(q0)
    rng = np.random.default_rng(int(seed))
    step = params.step
    n_ticks = int(round(duration / step.control_dt))
    noise = params.sensors.noise_std
    point_mass = robot_effective_point_mass(robot)
    meta = {
        "scenario": (metadata or {}).get("scenario", "custom"),
        "controller": getattr(controller, "name", type(controller).__name__),
        "actuators": getattr(actuators, "name", type(actuators).__name__),
        "actuator_parameters": actuators.to_dict() if hasattr(actuators, "to_dict") else {},
        "seed": int(seed),
        "duration_s": duration,
        "integrator": params.step.integrator,
        "rotor_model": params.step.rotor_model,
        "terrain": terrain.describe(),
        "parameters": {"robot": dataclasses.asdict(robot.params), **params.to_dict(),
                       "smm": {"mass": point_mass.mass, "gravity": point_mass.gravity,
                               "note": "effective point mass and gravity of the robot on the boom "
                                       "(atrias_pin.model.effective_point_mass), for E"}},
        "travel_radius": robot.travel_radius,
    }
    for k, val in (metadata or {}).items():
        meta.setdefault(k, val)
    writer = RunWriter(out_dir, metadata=meta, overwrite=overwrite) if out_dir is not None else None
    recorder = _Recorder(plant, controller)
    status, reason = "completed", ""
    wall0 = _time.perf_counter()
    tick = 0
    max_pitch = math.radians(step.max_pitch_deg)
    pitch_index = robot.independent_joints.index("torso_pitch")
    next_progress = 0.0

    def measure():
        enc = plant.encoders(state)
        if noise > 0:
            enc = enc + rng.normal(0.0, noise, size=enc.shape)
        return Measurement(state.time, enc)

    restore_sigterm = install_sigterm_handler()  # SIGTERM -> Terminated while the run is in progress
    try:
        controller.reset(measure())
        command = Command(np.zeros(len(ACTUATORS)))
        for tick in range(1, n_ticks + 1):
            command = controller.step(measure())
            for _ in range(step.substeps):
                plant.step(state, command)
            if writer is not None:
                recorder.events(state, writer)
                if tick % step.log_every == 0:
                    writer.append(recorder.row(state, command))
            if abs(state.q[pitch_index]) > max_pitch:
                status, reason = "fell", (f"trunk pitch {math.degrees(state.q[pitch_index]):.1f} deg beyond "
                                          f"+-{step.max_pitch_deg} deg at t = {state.time:.3f} s")
                break
            if tick % 10 == 0:
                hip = recorder.hip_height(state)
                if hip < step.fall_height:
                    status, reason = "fell", (f"hip {hip:.3f} m above the ground (< {step.fall_height} m) "
                                              f"at t = {state.time:.3f} s")
                    break
                if np.max(np.abs(state.v)) > step.max_speed:
                    k = int(np.argmax(np.abs(state.v)))
                    status, reason = "diverged", (f"{robot.independent_joints[k]} speed {state.v[k]:.1f} "
                                                  f"rad/s beyond {step.max_speed} at t = {state.time:.3f} s")
                    break
            if progress is not None and state.time >= next_progress:
                progress(state.time, _time.perf_counter() - wall0)
                next_progress += 0.1
    except PlantError as exc:
        status, reason = "diverged", str(exc)
    except Terminated:
        status, reason = "terminated", f"terminated (SIGTERM) at t = {state.time:.3f} s"
    except KeyboardInterrupt:
        status, reason = "interrupted", f"interrupted (Ctrl-C) at t = {state.time:.3f} s"
    except Exception as exc:  # noqa: BLE001 - recorded in the log, then re-raised
        if writer is not None:
            writer.close("error", f"{type(exc).__name__}: {exc}")
        raise
    finally:
        wall = _time.perf_counter() - wall0
        restore_sigterm()  # the previous handler is back (closing the writer is crash-safe anyway)
    if progress is not None:
        progress(state.time, wall)
    if writer is not None:
        writer.close(status, reason)
    return RunResult(None if writer is None else writer.path, status, reason, state.time, wall, tick)
