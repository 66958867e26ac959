"""Run plant and controller at their rates and write the run directory (streaming).

:func:`simulate` is the control loop of a :class:`~atrias_pin.sim.simulator.Simulator` (which owns
the plant, the sensor noise, the stop conditions and the run directory) with a controller, progress
reports and SIGTERM handling around it.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..interface import Controller
from ..interrupts import Terminated, install_sigterm_handler
from ..names import resolver
from ..model.robot import Robot
from .params import SimParams
from .plant import PlantError
from .simulator import (DIVERGED, FELL, SimulationInputError, SimulationTypeError, Simulator,
                        _check_duration)
from .terrain import Terrain

__all__ = ["RunResult", "SimulationInputError", "SimulationTypeError", "simulate"]


@dataclass(frozen=True)
class RunResult:
    """Outcome of :func:`simulate`: run directory, status (completed / failing / fell / diverged /
    interrupted / terminated / error), reason, simulated and wall time (s), control ticks."""

    path: Path | None
    status: str
    reason: str
    sim_time: float
    wall_time: float
    n_ticks: int


def simulate(robot: Robot, controller: Controller | str, terrain: Terrain | str | Path | None = "flat",
             duration: float = 10.0, seed: int = 0, out_dir: str | Path | None = None,
             params: SimParams | None = None, initial_configuration: np.ndarray | None = None,
             actuators="sea", progress: Callable[[float, float], None] | None = None,
             metadata: dict | None = None, overwrite: bool = False, *,
             amplitude: float | None = None, torque_limit: str | None = None,
             initial_velocity: np.ndarray | None = None, start: str | None = None) -> RunResult:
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
    simulator tables. ``initial_configuration`` / ``initial_velocity``: the start (default standing
    at rest; :func:`atrias_pin.model.running_start` gives a flying start), or ``start`` instead:
    ``"standing"``, ``"drop"`` or ``"running"`` (:data:`atrias_pin.resolve.STARTS`). A controller
    given by name with none of the three starts as ``atrias run`` does (``stand`` standing, ``hop``
    dropped, ``run`` in flight, and the ``run`` controller is told which).
    ``progress(sim_time, wall_time)`` is called
    about every 0.1 s of simulated time.
    """
    names = resolver()  # atrias_pin.resolve, installed in atrias_pin.names
    duration = _check_duration(duration)
    if progress is not None and not callable(progress):
        raise SimulationTypeError(f"progress = {progress!r}: must be None or a callable "
                                  "progress(sim_time, wall_time)")
    options = {}
    if isinstance(controller, str):
        if start is None and initial_configuration is None and initial_velocity is None:
            start = names.default_start(controller)
        options = names.start_options(controller, start)
    sim = Simulator(robot, terrain, actuators=actuators, params=params,
                    initial_configuration=initial_configuration, initial_velocity=initial_velocity,
                    start=start, seed=seed, duration=duration,
                    amplitude=amplitude, torque_limit=torque_limit, metadata=metadata)
    controller = names.resolve_controller(controller, sim.robot, sim.params, sim.actuators, options=options)
    if out_dir is not None:
        meta = dict(metadata or {})
        meta["controller"] = getattr(controller, "name", type(controller).__name__)
        if getattr(controller, "backend", None) is not None:  # its model kernels' backend
            meta["controller_backend"] = controller.backend
        if isinstance(getattr(controller, "mode", None), str):  # run / hop / stand: the gait judged
            meta["controller_mode"] = controller.mode
        sim.record(out_dir, overwrite=overwrite, metadata=meta)
    status, reason = "completed", ""
    wall0 = _time.perf_counter()
    tick = 0
    next_progress = 0.0
    signals = controller.signals if hasattr(controller, "signals") else None
    restore_sigterm = install_sigterm_handler()  # SIGTERM -> Terminated while the run is in progress
    try:
        controller.reset(sim.measurement())
        while not sim.done:
            tick += 1
            result = sim.step(controller.step(sim.measurement()), signals)
            if result.status in (FELL, DIVERGED):
                status, reason = result.status, result.reason
                break
            if progress is not None and result.time >= next_progress:
                progress(result.time, _time.perf_counter() - wall0)
                next_progress += 0.1
    except PlantError as exc:
        status, reason = "diverged", str(exc)
    except Terminated:
        status, reason = "terminated", f"terminated (SIGTERM) at t = {sim.time:.3f} s"
    except KeyboardInterrupt:
        status, reason = "interrupted", f"interrupted (Ctrl-C) at t = {sim.time:.3f} s"
    except Exception as exc:  # noqa: BLE001 - recorded in the log, then re-raised
        sim.close("error", f"{type(exc).__name__}: {exc}")
        raise
    finally:
        wall = _time.perf_counter() - wall0
        restore_sigterm()  # the previous handler is back (closing the writer is crash-safe anyway)
    path = sim.close(status, reason)  # first: a progress callback that raises leaves a closed run
    if path is not None and status == "completed":  # the writer may have judged it failing
        from ..logs import read_run  # (its gait criterion, atrias_pin.logs.gait)

        final = read_run(path)
        status, reason = final.status, final.status_reason
    if progress is not None:
        progress(sim.time, wall)
    return RunResult(path, status, reason, sim.time, wall, tick)
