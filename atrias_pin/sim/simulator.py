"""Step-by-step simulation: :class:`Simulator`, for users who write their own control loop.

The loop of :func:`atrias_pin.sim.simulate`, one control period at a time, as MuJoCo's ``mj_step``
or Drake's ``Simulator.AdvanceTo`` users expect::

    sim = Simulator(robot, "tiles", seed=3, duration=5.0, out_dir="runs/mine")
    with sim:                                    # closes the run directory, whatever happens
        controller.reset(sim.measurement())
        while not sim.done:
            sim.step(controller.step(sim.measurement()), signals=controller.signals)

``simulate()`` is exactly this loop (plus progress reports and SIGTERM handling), so for the same
inputs and seed the two write the same log.

State: :attr:`Simulator.state` is a flat float64 vector that fully determines the plant's future
under given commands (layout: :attr:`Simulator.state_names` and :attr:`Simulator.state_units`):

======================================  =======  ===================================================
entry                                   unit     meaning
======================================  =======  ===================================================
``time``                                s        simulated time
``q.<joint>`` x 13                      rad      the independent coordinates, in
                                                 ``robot.independent_joints`` order (boom yaw, roll,
                                                 pitch, per side abduction, front and back segments,
                                                 then the four motors at the gear output)
``v.<joint>`` x 13                      rad/s    their velocities
``a_prev.<joint>`` x 13                 rad/s^2  the last plant step's mean acceleration dv / dt
                                                 (the ``midpoint`` scheme predicts the Coriolis
                                                 forces' mid-step velocity from it; 0 at the start)
``contact.<side>.mode`` (left, right)   code     ground contact: 0 none, 1 stick, 2 slip
                                                 (:data:`CONTACT_MODE_CODES`)
``contact.<side>.anchor_x`` / ``_y``    m        stiction anchor (world x, y); NaN when the foot has
                                                 none (always NaN in mode 0)
``actuator.<key>.<actuator>``           A, V,    the actuator model's own state, per entry of its
                                        N m      state dict and per actuator in ``ACTUATORS`` order;
                                                 series-elastic actuators (``sea``): ``current`` (A,
                                                 the motor current, a dynamic state), ``voltage``
                                                 (V, the last step's average), ``current_command``
                                                 (A) and ``motor_torque`` (N m); ideal sources have
                                                 none
======================================  =======  ===================================================

70 entries with ``sea`` actuators, 46 with ``ideal`` ones. :meth:`Simulator.set_state` restores
such a vector (the control tick is ``round(time / control_dt)``); the continuation under the same
commands is then identical to the float. The sensor noise comes from :attr:`Simulator.rng`
(``numpy.random.default_rng(seed)``), which is not part of the state: save and restore
``sim.rng.bit_generator.state`` too to replay the noise.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .._validate import as_vector, finite_number, short_repr
from ..errors import AtriasRuntimeError, AtriasTypeError, AtriasValueError
from ..interface import ACTUATORS, Command, Measurement
from ..interrupts import Terminated
from ..logs import RunWriter
from ..model.robot import Robot
from ..names import resolver
from ..model.urdf import SIDES
from ..model.wholebody import (_angle_derivatives, check_robot, com_state, robot_effective_point_mass,
                               standing_configuration, travel_angle)
from .ground import NONE, SLIP, STICK, FootContact
from .params import SimParams, load_sim_params
from .plant import Plant, PlantError, PlantState
from .terrain import Terrain

__all__ = ["Simulator", "StepResult", "SimulationInputError", "SimulationTypeError",
           "SimulatorStateError", "SimulationFinishedError", "CONTACT_MODE_CODES", "STEP_STATUSES"]


class SimulationInputError(AtriasValueError):
    """A bad argument to :func:`simulate` or :class:`Simulator` (the message names it, its value
    and what is allowed)."""


class SimulationTypeError(AtriasTypeError):
    """An argument of :func:`simulate` or :class:`Simulator` of the wrong type."""


class SimulatorStateError(AtriasRuntimeError):
    """An operation the simulator's current state does not allow (resetting while recording,
    recording twice)."""


class SimulationFinishedError(SimulatorStateError):
    """:meth:`Simulator.step` on a simulation that is over (completed, fell, diverged, ...)."""


RUNNING, COMPLETED, FELL, DIVERGED = "running", "completed", "fell", "diverged"
INTERRUPTED, TERMINATED, ERROR = "interrupted", "terminated", "error"
#: Statuses of a :class:`Simulator`: ``running``, then one of the others once it is done.
#: ``interrupted`` / ``terminated`` / ``error``: an exception (Ctrl-C, SIGTERM inside
#: :func:`atrias_pin.interrupts.sigterm_as_interrupt`, anything else) left a control tick half done.
STEP_STATUSES = (RUNNING, COMPLETED, FELL, DIVERGED, INTERRUPTED, TERMINATED, ERROR)
#: Contact mode -> its code in the state vector.
CONTACT_MODE_CODES = {NONE: 0, STICK: 1, SLIP: 2}
_CODE_MODE = {v: k for k, v in CONTACT_MODE_CODES.items()}
#: Units of the actuator state entries of the built-in actuator models.
_ACTUATOR_UNITS = {"current": "A", "voltage": "V", "current_command": "A", "motor_torque": "N m"}


@dataclass(frozen=True)
class StepResult:
    """What :meth:`Simulator.step` returns: ``time`` (s) and ``tick`` (control ticks since the
    start) after the step, ``status`` (``running`` or why it stopped) and its ``reason``."""

    time: float
    tick: int
    status: str
    reason: str = ""

    @property
    def done(self) -> bool:
        """True once the simulation is over (no further :meth:`Simulator.step`)."""
        return self.status != RUNNING


def _check_duration(duration: Any, parameter: str = "duration") -> float:
    """Simulated time (s): a finite number > 0 (a string such as ``"1"`` is refused)."""
    return finite_number(parameter, duration, minimum=0.0, min_inclusive=False, unit="s",
                         error=SimulationInputError)


def _check_seed(seed: Any, parameter: str = "seed") -> int:
    """A whole number >= 0 (a Python or numpy integer; bool and floats, even 1.0, are refused)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise SimulationInputError(f"{parameter} = {short_repr(seed)} ({type(seed).__name__}): must be "
                                   "a whole number >= 0 (an int)")
    if seed < 0:
        raise SimulationInputError(f"{parameter} = {seed!r}: must be a whole number >= 0")
    return int(seed)


def _numeric_vector(name: str, value: Any, size: int, what: str) -> np.ndarray:
    """``value`` as a float64 vector of ``size`` numbers (ints, floats), else a SimulationInputError
    naming ``name`` and saying it must be ``what``."""
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise SimulationInputError(f"{name} = {short_repr(value)} ({type(value).__name__}): must be {what}")
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "fiu":
            raise TypeError
        x = raw.astype(np.float64)
    except (TypeError, ValueError):
        raise SimulationInputError(f"{name} = {short_repr(value)} ({type(value).__name__}): "
                                   f"must be {what}") from None
    if x.shape != (size,):
        raise SimulationInputError(f"{name} = {short_repr(value)}: has shape {x.shape}; must be {what}")
    return x


def _check_closure_vector(robot: Robot, value: Any, name: str, size: int, unit: str,
                          index: str, builders: str) -> np.ndarray:
    """``size`` finite numbers (a copy) that satisfy the loop closures: q = A q_ind (or v = A v_ind)."""
    from ..model.wholebody import _joint_labels, independent_coordinates

    x = as_vector(name, value, size, labels=_joint_labels(robot),
                  hint=f"; a full vector in joint order (robot.{index}): build one with {builders}",
                  error=SimulationInputError).copy()
    residual = float(np.max(np.abs(robot.independent_matrix @ independent_coordinates(robot, x) - x)))
    if residual > 1e-9:
        raise SimulationInputError(f"{name} = {short_repr(x)}: does not satisfy the loop closures "
                                   f"(largest residual {residual:.3g} {unit} > 1e-9); build it with "
                                   f"{builders.split(' or ')[0]}")
    return x


def _check_configuration(robot: Robot, value: Any) -> np.ndarray:
    """A full configuration (nq finite numbers, a copy) that satisfies the loop closures."""
    return _check_closure_vector(robot, value, "initial_configuration", robot.model.nq, "rad", "q_index",
                                 "atrias_pin.model.full_configuration or standing_configuration")


def _check_velocity(robot: Robot, value: Any) -> np.ndarray:
    """A full velocity (nv finite numbers, a copy) that satisfies the loop closures."""
    return _check_closure_vector(robot, value, "initial_velocity", robot.model.nv, "rad/s", "v_index",
                                 "atrias_pin.model.full_velocity")


class _Recorder:
    """Writes log rows and events from the plant's true state into a :class:`RunWriter`."""

    def __init__(self, plant: Plant, writer: RunWriter, state: PlantState):
        self.plant = plant
        self.robot = plant.robot
        self.writer = writer
        self.joints = [self.robot.model.names[j] for j in range(1, self.robot.model.njoints)]
        self.prev_modes = {s: state.contacts[s].mode for s in SIDES}
        self.prev_vz = None

    def row(self, state: PlantState, command: Command, signals) -> dict:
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
        if signals is not None:
            for k, val in (signals() if callable(signals) else signals).items():
                row[f"ctrl.{k}"] = float(val)
        return row

    def events(self, state: PlantState) -> None:
        q, v = self.plant.full(state)
        c = None
        writer = self.writer
        for side in SIDES:
            mode = state.contacts[side].mode
            was = self.prev_modes[side]
            if (was == NONE) != (mode == NONE):
                c = c or com_state(self.robot, q, v)
                writer.event(state.time, "touchdown" if was == NONE else "takeoff", side,
                             com_x=c.x, com_z=c.z, com_vx=c.vx, com_vz=c.vz)
            self.prev_modes[side] = mode
        if all(m == NONE for m in self.prev_modes.values()):
            c = c or com_state(self.robot, q, v)
            if self.prev_vz is not None and self.prev_vz > 0 >= c.vz:
                writer.event(state.time, "apex", "", com_x=c.x, com_z=c.z, com_vx=c.vx, com_vz=c.vz)
            self.prev_vz = c.vz
        else:
            self.prev_vz = None


class Simulator:
    """ATRIAS on its boom, advanced one control period at a time by your own loop.

    The inputs are those of :func:`atrias_pin.sim.simulate` (names resolved by
    :mod:`atrias_pin.resolve` in the same way), without the controller:

    * ``robot``: from :func:`atrias_pin.load_robot`;
    * ``terrain``: ``"flat"`` (default; None too), ``"tiles"`` (``amplitude`` a fraction of l0,
      default 0.2, tiles drawn from ``seed``), a ``.csv`` path or a :class:`Terrain`;
    * ``actuators``: ``"sea"`` (default; None too; ``torque_limit`` preset, default
      ``paper-300``), ``"ideal"`` or an actuator object;
    * ``params``: :class:`SimParams` (default: the ``paper`` preset's simulator tables);
    * ``initial_configuration``: a full configuration satisfying the closures (default: standing
      on the ground under the start); ``initial_velocity``: its full velocity (rad/s, closure-
      consistent; default at rest), e.g. :func:`atrias_pin.model.running_start`'s; or ``start``
      instead of both: ``"standing"``, ``"drop"`` or ``"running"`` (:data:`atrias_pin.resolve.STARTS`,
      over the terrain's height at the start);
    * ``seed``: a whole number >= 0; it seeds the sensor noise (and draws the tiles);
    * ``duration``: simulated time (s) after which the run is ``completed`` (None: no limit, you
      stop when you like);
    * ``out_dir``: record a run directory from the start (see :meth:`record`, which takes
      ``overwrite`` and ``metadata``).

    Per control period: :meth:`measurement` (the 13 encoders with Gaussian noise,
    ``params.sensors.noise_std``, drawn from :attr:`rng`; each call is a new sensor read), then
    :meth:`step` (``params.step.substeps`` plant steps under the held command, then the stop
    conditions of ``simulate``: ``fell`` when the trunk pitch exceeds ``max_pitch_deg`` (every
    tick) or the hip is below ``fall_height`` above the ground under it, ``diverged`` on a
    non-finite state, a hard stop penetrated too far or a joint speed above ``max_speed``; the hip
    and speed checks every 10th tick). Once :attr:`done`, :meth:`step` raises
    :class:`SimulationFinishedError` until :meth:`reset` or :meth:`set_state`.

    The simulator installs no signal handler: wrap your loop in
    :func:`atrias_pin.interrupts.sigterm_as_interrupt` to turn SIGTERM into an exception. A
    Ctrl-C that lands inside :meth:`step` leaves the tick half done: the status becomes
    ``interrupted`` (``terminated`` for SIGTERM), and a ``with`` block closes the run directory
    with it.
    """

    def __init__(self, robot: Robot, terrain: Terrain | str | Path | None = "flat", *,
                 actuators="sea", params: SimParams | None = None,
                 initial_configuration: np.ndarray | None = None,
                 initial_velocity: np.ndarray | None = None, start: str | None = None, seed: int = 0,
                 duration: float | None = None, amplitude: float | None = None,
                 torque_limit: str | None = None, out_dir: str | Path | None = None,
                 overwrite: bool = False, metadata: Mapping[str, Any] | None = None):
        names = resolver()  # atrias_pin.resolve, installed in atrias_pin.names
        robot = check_robot(robot)
        self._duration = None if duration is None else _check_duration(duration)
        self._seed = _check_seed(seed)
        if params is None:
            params = load_sim_params("paper")
        elif not isinstance(params, SimParams):
            raise SimulationTypeError(f"params = {short_repr(params)} ({type(params).__name__}): must be "
                                      "None or a SimParams (atrias_pin.sim.load_sim_params)")
        if metadata is not None and not isinstance(metadata, Mapping):
            raise SimulationTypeError(f"metadata = {short_repr(metadata)} ({type(metadata).__name__}): "
                                      "must be None or a dict")
        terrain = names.resolve_terrain("flat" if terrain is None else terrain, robot, amplitude=amplitude,
                                        seed=self._seed)
        actuators = names.resolve_actuators("sea" if actuators is None else actuators, robot,
                                            torque_limit=torque_limit)
        self.robot, self.params = robot, params
        self.plant = Plant(robot, params, terrain, actuators)
        if start is not None:
            if not isinstance(start, str) or start not in names.STARTS:
                raise names.UnknownNameError("start", start, list(names.STARTS))
            if initial_configuration is not None or initial_velocity is not None:
                raise SimulationInputError(f"start = {start!r} together with initial_configuration or "
                                           "initial_velocity: give one or the other")
            initial_configuration, initial_velocity = names.start_state(robot, start,
                                                                        float(terrain.height(0.0)))
        #: how the run starts: a :data:`~atrias_pin.resolve.STARTS` name, or "custom" (a given
        #: initial configuration or velocity)
        self.start = start or ("standing" if initial_configuration is None and initial_velocity is None
                               else "custom")
        if initial_configuration is None:
            self._q0 = standing_configuration(robot, ground_height=float(terrain.height(0.0)))
        else:
            self._q0 = _check_configuration(robot, initial_configuration)
        self._v0 = None if initial_velocity is None else _check_velocity(robot, initial_velocity)
        step = params.step
        self._substeps = step.substeps
        self._log_every = step.log_every
        self._control_dt = step.control_dt
        self._n_ticks = None if self._duration is None else int(round(self._duration / step.control_dt))
        self._max_pitch = math.radians(step.max_pitch_deg)
        self._pitch_index = robot.independent_joints.index("torso_pitch")
        self._hip_joint = robot.model.getJointId("left_hip_abduction")
        self._noise = params.sensors.noise_std
        self._recorder: _Recorder | None = None  # while recording
        self._last_path: Path | None = None  # the run directory recorded last
        self._layout()
        self._reset(self._seed)
        if out_dir is not None:
            self.record(out_dir, overwrite=overwrite, metadata=metadata)

    # ------------------------------------------------------------------ state layout
    def _layout(self) -> None:
        joints = self.robot.independent_joints
        names = (["time"] + [f"q.{j}" for j in joints] + [f"v.{j}" for j in joints]
                 + [f"a_prev.{j}" for j in joints])
        units = ["s"] + ["rad"] * len(joints) + ["rad/s"] * len(joints) + ["rad/s^2"] * len(joints)
        for side in SIDES:
            names += [f"contact.{side}.mode", f"contact.{side}.anchor_x", f"contact.{side}.anchor_y"]
            units += ["code", "m", "m"]
        act = self.plant.actuators.initial_state(self._q0)
        self._act_layout = []
        for key, value in act.items():
            arr = np.asarray(value, dtype=float)
            self._act_layout.append((key, arr.shape, arr.size))
            labels = ACTUATORS if arr.size == len(ACTUATORS) else [str(i) for i in range(arr.size)]
            names += [f"actuator.{key}.{a}" for a in labels]
            units += [_ACTUATOR_UNITS.get(key, "")] * arr.size
        self._names, self._units = tuple(names), tuple(units)
        self._nj = len(joints)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Name of each entry of :attr:`state` (see the module docstring)."""
        return self._names

    @property
    def state_units(self) -> tuple[str, ...]:
        """Unit of each entry of :attr:`state`: ``s``, ``rad``, ``rad/s``, ``rad/s^2``, ``code`` (contact mode,
        :data:`CONTACT_MODE_CODES`), ``m``, ``A``, ``V``, ``N m``."""
        return self._units

    @property
    def state(self) -> np.ndarray:
        """The full simulator state as a new flat float64 vector (a copy: changing it changes
        nothing; :meth:`set_state` restores one). Layout: :attr:`state_names`, :attr:`state_units`."""
        st, n = self._state, self._nj
        out = np.empty(len(self._names))
        out[0] = st.time
        out[1:1 + n] = st.q
        out[1 + n:1 + 2 * n] = st.v
        out[1 + 2 * n:1 + 3 * n] = st.a_prev
        k = 1 + 3 * n
        for side in SIDES:
            c = st.contacts[side]
            out[k] = CONTACT_MODE_CODES[c.mode]
            out[k + 1:k + 3] = np.nan if c.anchor is None else c.anchor
            k += 3
        for key, shape, size in self._act_layout:
            out[k:k + size] = np.asarray(st.actuator[key], dtype=float).reshape(-1)
            k += size
        return out

    def set_state(self, state: Any) -> None:
        """Restore a vector of :attr:`state` (same layout): time, coordinates, velocities, contact
        modes and anchors, actuator state. The control tick becomes ``round(time / control_dt)``,
        the status ``running`` (``completed`` if ``duration`` is reached). The sensor noise
        generator is left as it is. Not allowed while recording (a run directory holds one
        trajectory; use a second Simulator for roll-outs)."""
        self._check_not_recording("set_state()")
        n_state = len(self._names)
        x = _numeric_vector("state", state, n_state, f"{n_state} numbers laid out as Simulator.state_names")
        n = self._nj
        contacts, k = {}, 1 + 3 * n
        for side in SIDES:
            code, anchor = x[k], x[k + 1:k + 3]
            if code not in _CODE_MODE:
                raise SimulationInputError(f"state[{k}] (contact.{side}.mode) = {float(code)}: must be one of "
                                           f"0 (none), 1 (stick), 2 (slip)")
            mode = _CODE_MODE[int(code)]
            finite = np.isfinite(anchor)
            if mode == STICK and not finite.all():
                raise SimulationInputError(f"state[{k + 1}:{k + 3}] (contact.{side}.anchor_x, _y) = "
                                           f"{anchor.tolist()}: a foot in stick needs a finite anchor (m)")
            if mode != NONE and finite.any() and not finite.all():
                raise SimulationInputError(f"state[{k + 1}:{k + 3}] (contact.{side}.anchor_x, _y) = "
                                           f"{anchor.tolist()}: both finite or both NaN")
            contacts[side] = FootContact(mode, anchor.copy() if mode != NONE and finite.all() else None)
            k += 3
        check = np.ones(n_state, dtype=bool)
        check[1 + 3 * n:1 + 3 * n + 3 * len(SIDES)] = False  # anchors may be NaN
        bad = np.flatnonzero(check & ~np.isfinite(x))
        if bad.size:
            i = int(bad[0])
            raise SimulationInputError(f"state[{i}] ({self._names[i]}) = {x[i]}: must be finite "
                                       f"({self._units[i]})")
        if x[0] < 0:
            raise SimulationInputError(f"state[0] (time) = {x[0]}: must be >= 0 s")
        st = self._state
        st.time = float(x[0])
        st.q[:] = x[1:1 + n]
        st.v[:] = x[1 + n:1 + 2 * n]
        st.a_prev = x[1 + 2 * n:1 + 3 * n].copy()
        st.contacts = contacts
        for key, shape, size in self._act_layout:
            st.actuator[key] = x[k:k + size].reshape(shape).copy()
            k += size
        self.plant.last = {}
        self._tick = int(round(st.time / self._control_dt))
        self._set_running()

    # ------------------------------------------------------------------ run control
    def reset(self, seed: int | None = None) -> None:
        """Back to the initial state (time 0, tick 0, status ``running``); ``seed`` (a whole number
        >= 0) re-seeds the sensor noise, None reuses the current seed (so the same noise again). The
        terrain stays as built. Not allowed while recording (close() first)."""
        self._check_not_recording("reset()")
        self._reset(self._seed if seed is None else _check_seed(seed))

    def _reset(self, seed: int) -> None:
        self._seed = seed
        self._state = self.plant.initial_state(self._q0, self._v0)
        self._rng = np.random.default_rng(seed)
        self._tick = 0
        self.plant.last = {}
        self._set_running()

    def _set_running(self) -> None:
        if self._n_ticks is not None and self._tick >= self._n_ticks:
            self._status, self._reason = COMPLETED, ""
        else:
            self._status, self._reason = RUNNING, ""

    def measurement(self) -> Measurement:
        """A sensor read now: the 13 encoder angles (rad, ``ENCODER_CHANNELS`` order) plus Gaussian
        noise (``params.sensors.noise_std``) from :attr:`rng`. Each call draws new noise."""
        st = self._state
        enc = self.plant.encoders(st)
        if self._noise > 0:
            enc = enc + self._rng.normal(0.0, self._noise, size=enc.shape)
        return Measurement(st.time, enc)

    def step(self, command: Command | Any, signals: Mapping[str, float] | Callable[[], Mapping[str, float]]
             | None = None) -> StepResult:
        """Advance one control period (``params.step.substeps`` plant steps) under ``command`` (a
        :class:`Command`, or 6 torques in N m in ``ACTUATORS`` order), then check the stop
        conditions. ``signals``: named floats for the ``ctrl.<name>`` log columns (a dict, or a
        callable returning one, called only on ticks that write a row); ignored when not recording.

        A diverged plant (non-finite state, a hard stop penetrated too far, a non-finite command)
        is a status (``diverged``), not an exception. Raises :class:`SimulationFinishedError` once
        the simulation is :attr:`done`.
        """
        if self._status != RUNNING:
            raise SimulationFinishedError(
                f"step(): the simulation is over (status {self._status!r}"
                + (f": {self._reason}" if self._reason else "") + f", t = {self._state.time:.3f} s); "
                "reset() or set_state() to go on")
        if not isinstance(command, Command):
            command = self._as_command(command)
        st, plant = self._state, self.plant
        self._tick = tick = self._tick + 1
        try:
            for _ in range(self._substeps):
                plant.step(st, command)
        except PlantError as exc:
            return self._stop(DIVERGED, str(exc))
        except Terminated:
            self._stop(TERMINATED, f"terminated (SIGTERM) at t = {st.time:.3f} s")
            raise
        except KeyboardInterrupt:
            self._stop(INTERRUPTED, f"interrupted (Ctrl-C) at t = {st.time:.3f} s")
            raise
        except BaseException as exc:
            self._stop(ERROR, f"{type(exc).__name__}: {exc}")
            raise
        rec = self._recorder
        if rec is not None:
            rec.events(st)
            if tick % self._log_every == 0:
                rec.writer.append(rec.row(st, command, signals))
        pitch = st.q[self._pitch_index]
        if abs(pitch) > self._max_pitch:
            return self._stop(FELL, f"trunk pitch {math.degrees(pitch):.1f} deg beyond "
                                    f"+-{self.params.step.max_pitch_deg} deg at t = {st.time:.3f} s")
        if tick % 10 == 0:
            step = self.params.step
            hip = self.hip_height()
            if hip < step.fall_height:
                return self._stop(FELL, f"hip {hip:.3f} m above the ground (< {step.fall_height} m) "
                                        f"at t = {st.time:.3f} s")
            if np.max(np.abs(st.v)) > step.max_speed:
                k = int(np.argmax(np.abs(st.v)))
                return self._stop(DIVERGED, f"{self.robot.independent_joints[k]} speed {st.v[k]:.1f} "
                                            f"rad/s beyond {step.max_speed} at t = {st.time:.3f} s")
        if self._n_ticks is not None and tick >= self._n_ticks:
            self._status = COMPLETED
        return StepResult(st.time, tick, self._status)

    def _stop(self, status: str, reason: str) -> StepResult:
        self._status, self._reason = status, reason
        return StepResult(self._state.time, self._tick, status, reason)

    @staticmethod
    def _as_command(command: Any) -> Command:
        what = (f"a Command or {len(ACTUATORS)} torques (N m) in ACTUATORS order "
                f"({', '.join(ACTUATORS)})")
        return Command(_numeric_vector("command", command, len(ACTUATORS), what))

    def hip_height(self) -> float:
        """Height (m) of the hip (the left abduction joint's origin) above the terrain under it, as
        the fall check measures it."""
        plant = self.plant
        q = plant.Ap @ self._state.q  # the plant's own model (rotor spin angles when geared)
        pin.forwardKinematics(plant.model, plant.data, q)
        p = plant.data.oMi[self._hip_joint].translation
        x = travel_angle(_angle_derivatives(p)[0], float(q[plant._yaw_q]))
        return float(p[2] - plant.terrain.height(self.robot.travel_radius * x))

    # ------------------------------------------------------------------ read-outs
    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self._state.time

    @property
    def tick(self) -> int:
        """Control ticks taken since the start (a tick left half done by an exception counts)."""
        return self._tick

    @property
    def status(self) -> str:
        """``running`` until the simulation stops, then one of :data:`STEP_STATUSES`."""
        return self._status

    @property
    def reason(self) -> str:
        """Why it stopped ("" while running or when completed)."""
        return self._reason

    @property
    def done(self) -> bool:
        """True once the simulation is over."""
        return self._status != RUNNING

    @property
    def seed(self) -> int:
        """The seed of the sensor noise (the constructor's, or the last :meth:`reset`'s)."""
        return self._seed

    @property
    def rng(self) -> np.random.Generator:
        """The sensor-noise generator (``numpy.random.default_rng(seed)`` at reset)."""
        return self._rng

    @property
    def duration(self) -> float | None:
        """The run's length (s), or None for no limit."""
        return self._duration

    @property
    def terrain(self) -> Terrain:
        return self.plant.terrain

    @property
    def actuators(self):
        return self.plant.actuators

    def energy(self) -> float:
        """Mechanical energy (J) of the plant: kinetic + gravity (counterweight included) + the
        actuators' springs (:meth:`Plant.energy`)."""
        return self.plant.energy(self._state)

    # ------------------------------------------------------------------ recording
    @property
    def recording(self) -> bool:
        """True while a run directory is open."""
        return self._recorder is not None

    @property
    def path(self) -> Path | None:
        """The run directory being (or last) recorded, or None."""
        return self._last_path

    def _check_not_recording(self, what: str) -> None:
        if self.recording:
            raise SimulatorStateError(f"{what} while recording to {str(self.path)!r}: a run directory "
                                      "holds one trajectory; close() it first (or use a second "
                                      "Simulator for roll-outs)")

    def _metadata(self, metadata: Mapping[str, Any] | None) -> dict:
        robot, params, actuators = self.robot, self.params, self.plant.actuators
        md = dict(metadata or {})
        point_mass = robot_effective_point_mass(robot)
        meta = {
            "scenario": md.get("scenario", "custom"),
            "controller": md.get("controller", "external"),
            "actuators": getattr(actuators, "name", type(actuators).__name__),
            "actuator_parameters": actuators.to_dict() if hasattr(actuators, "to_dict") else {},
            "seed": self._seed,
            "duration_s": self._duration,
            "start": self.start,
            "integrator": params.step.integrator,
            "rotor_model": params.step.rotor_model,
            "plant_backend": self.plant.backend,
            "terrain": self.plant.terrain.describe(),
            "parameters": {"robot": dataclasses.asdict(robot.params), **params.to_dict(),
                           "smm": {"mass": point_mass.mass, "gravity": point_mass.gravity,
                                   "note": "effective point mass and gravity of the robot on the boom "
                                           "(atrias_pin.model.effective_point_mass), for E"}},
            "travel_radius": robot.travel_radius,
        }
        for k, val in md.items():
            meta.setdefault(k, val)
        return meta

    def record(self, out_dir: str | Path, *, overwrite: bool = False,
               metadata: Mapping[str, Any] | None = None) -> Path:
        """Start writing a run directory (``log.parquet``, ``events.parquet``, ``metadata.json``:
        the columns, events and metadata of :func:`simulate`) from the current tick on; returns its
        path. ``metadata``: extra keys (``scenario``, ``controller`` name, ...; the simulator's own
        keys win). A row every ``params.step.log_every`` ticks. End with :meth:`close` (or a
        ``with`` block). :class:`~atrias_pin.logs.RunDirectoryError` for a bad ``out_dir``."""
        if self.recording:
            raise SimulatorStateError(f"record(): already recording to {str(self.path)!r}; close() first")
        if metadata is not None and not isinstance(metadata, Mapping):
            raise SimulationTypeError(f"metadata = {short_repr(metadata)} ({type(metadata).__name__}): "
                                      "must be None or a dict")
        writer = RunWriter(out_dir, metadata=self._metadata(metadata), overwrite=overwrite)
        self._recorder = _Recorder(self.plant, writer, self._state)
        self._last_path = writer.path
        return writer.path

    def close(self, status: str | None = None, reason: str | None = None) -> Path | None:
        """Close the run directory with ``status`` (default: the simulator's status, ``completed``
        while still running) and ``reason`` (default: the simulator's). Returns its path (None if
        nothing was recorded). Closing twice does nothing. The simulator itself can go on."""
        if self._recorder is None:
            return self._last_path
        writer = self._recorder.writer
        self._recorder = None
        if status is None:
            status = COMPLETED if self._status == RUNNING else self._status
            reason = self._reason if reason is None else reason
        writer.close(status, "" if reason is None else reason)
        return writer.path

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.close()
        elif issubclass(exc_type, Terminated):
            self.close(TERMINATED, f"terminated (SIGTERM) at t = {self.time:.3f} s")
        elif issubclass(exc_type, KeyboardInterrupt):
            self.close(INTERRUPTED, f"interrupted (Ctrl-C) at t = {self.time:.3f} s")
        else:
            self.close(ERROR, f"{exc_type.__name__}: {exc}")
        return False

    def __repr__(self) -> str:
        return (f"Simulator(t = {self.time:.3f} s, tick {self._tick}, status {self._status!r}, "
                f"terrain {self.plant.terrain.describe().get('kind', '?')!r}, actuators "
                f"{getattr(self.plant.actuators, 'name', '?')!r}"
                + (f", recording to {str(self.path)!r}" if self.recording else "") + ")")
