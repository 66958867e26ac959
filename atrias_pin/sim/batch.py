"""Several plants stepped at once across threads from one call: :func:`step_plants`, for sweeps
and batches of roll-outs (each plant its own compiled core and Pinocchio data; the threads are the
compiled core's worker pool, with the GIL released)."""

from __future__ import annotations

import math
import os

import numpy as np

from ..interface import ACTUATORS, Command
from ..model.urdf import SIDES
from .compiled import _MODE_CODE, _SEA_STATE, _load
from .ground import NONE
from .plant import Plant, PlantState
from .plant_errors import PlantError, PlantInputError, PlantTypeError


def _in_place(name: str, a, size: int) -> None:
    """``a`` must be an array the core updates in place: float64, C-contiguous, writable, ``size``."""
    if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous
            and a.flags.writeable and a.shape == (size,)):
        got = (f"{a.dtype}, shape {a.shape}{'' if a.flags.c_contiguous else ', not contiguous'}"
               f"{'' if a.flags.writeable else ', read-only'}" if isinstance(a, np.ndarray)
               else type(a).__name__)
        raise PlantInputError(f"{name}: {got}; step_plants updates the state in place and needs a "
                              f"writable, C-contiguous float64 array of {size} (plant.step_n takes "
                              "any)")


def _check_arrays(i: int, plant, state) -> None:
    """Name the array of ``states[i]`` that the core cannot update in place (PlantInputError)."""
    size = plant.n
    _in_place(f"states[{i}].q", state.q, size)
    _in_place(f"states[{i}].v", state.v, size)
    _in_place(f"states[{i}].a_prev", state.a_prev, size)
    for side in SIDES:
        contact = state.contacts[side]
        if contact.mode != NONE:
            _in_place(f"states[{i}].contacts[{side!r}].anchor", contact.anchor, 2)
    if plant._core.sea:
        for key in _SEA_STATE:
            _in_place(f"states[{i}].actuator[{key!r}]", state.actuator[key], len(ACTUATORS))


def step_plants(plants, states, commands, n: int, *, threads: int | None = None,
                dt: float | None = None) -> list:
    """Advance several plants at once, each its own state by ``n`` steps under its held command,
    the plants shared out over ``threads`` threads from one call (the GIL released throughout):
    for sweeps and batches of roll-outs. Each plant's result is that of
    ``plants[i].step_n(states[i], commands[i], n, dt)`` (each plant has its own compiled core and
    Pinocchio data; a plant is stepped by one thread), and ``plants[i].last`` describes its last
    step as after ``step_n``.

    ``plants``: compiled-backend :class:`~atrias_pin.sim.plant.Plant` objects, each at most once,
    whose actuator model runs in the core (ideal sources or ``SeaActuators``); ``states``: one
    :class:`~atrias_pin.sim.plant.PlantState` per plant (distinct objects; their arrays float64,
    contiguous and writable: they are updated in place); ``commands``: one
    :class:`~atrias_pin.interface.Command` for all or one per plant; ``n``: steps (a whole number
    >= 0); ``threads``: a whole number >= 1 (default: the number of plants, at most the number of
    CPUs); ``dt`` (s): the step, default each plant's ``params.step.dt``. Returns ``states``.

    Raises :class:`PlantTypeError` / :class:`PlantInputError` for bad arguments (before anything
    is stepped) and :class:`PlantError` naming the first plant (by index) whose state became
    invalid; the other plants are stepped to the end, the failing one's state is the one after
    its failing step, as with ``step_n``.
    """
    if isinstance(plants, Plant) or not hasattr(plants, "__len__"):
        raise PlantTypeError(f"plants: {type(plants).__name__}; a list of Plant objects expected")
    plants = list(plants)
    if isinstance(states, PlantState) or not hasattr(states, "__len__"):
        raise PlantTypeError(f"states: {type(states).__name__}; a list of PlantState objects "
                             "expected (one per plant)")
    states = list(states)
    if len(states) != len(plants):
        raise PlantInputError(f"states: {len(states)} states for {len(plants)} plants; one state "
                              "per plant")
    if isinstance(commands, Command):
        commands = [commands] * len(plants)
    elif not hasattr(commands, "__len__"):
        raise PlantTypeError(f"commands: {type(commands).__name__}; a Command or a list of them "
                             "(one per plant) expected")
    else:
        commands = list(commands)
        if len(commands) != len(plants):
            raise PlantInputError(f"commands: {len(commands)} commands for {len(plants)} plants; "
                                  "one Command for all or one per plant")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise PlantInputError(f"n = {n!r}: the number of steps must be a whole number >= 0")
    if threads is None:
        threads = max(1, min(len(plants), os.cpu_count() or 1))
    elif isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise PlantInputError(f"threads = {threads!r}: must be a whole number >= 1 (the threads "
                              "stepping the plants at once)")
    if dt is not None and not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt)
                               and dt > 0):
        raise PlantInputError(f"dt = {dt!r}: must be a finite number of seconds > 0 (or None: "
                              "each plant's params.step.dt)")
    seen_plants, seen_states = {}, {}
    for i, (plant, state, command) in enumerate(zip(plants, states, commands)):
        if not isinstance(plant, Plant):
            raise PlantTypeError(f"plants[{i}]: {type(plant).__name__}; a Plant expected")
        if id(plant) in seen_plants:
            raise PlantInputError(f"plants[{i}] is plants[{seen_plants[id(plant)]}]: each plant "
                                  "at most once (a plant's core steps one state at a time; give "
                                  "each roll-out its own Plant)")
        seen_plants[id(plant)] = i
        if plant._core is None:
            raise PlantInputError(f"plants[{i}]: backend {plant.backend!r}; step_plants steps "
                                  "compiled plants (Plant(..., backend='compiled')); step this one "
                                  "with plant.step_n")
        plant._core.ready(plant)
        if plant._core.external:
            raise PlantInputError(f"plants[{i}]: actuator model {plant._core.kind} runs in Python "
                                  "(no compiled kind); step_plants runs the compiled ones (ideal "
                                  "sources, SeaActuators); step this plant with plant.step_n")
        if not isinstance(state, PlantState):
            raise PlantTypeError(f"states[{i}]: {type(state).__name__}; a PlantState expected")
        if id(state) in seen_states:
            raise PlantInputError(f"states[{i}] is states[{seen_states[id(state)]}]: each state at "
                                  "most once")
        seen_states[id(state)] = i
        if not isinstance(command, Command):
            raise PlantTypeError(f"commands[{i}]: {type(command).__name__}; a Command expected")
        if state.a_prev is None:
            state.a_prev = np.zeros(plant.n)
        for side, contact in state.contacts.items():
            if contact.mode not in _MODE_CODE:
                raise PlantInputError(f"states[{i}].contacts[{side!r}].mode = {contact.mode!r}: "
                                      f"must be one of {list(_MODE_CODE)}")
    if not plants:
        return states
    dts = [plant.params.step.dt if dt is None else float(dt) for plant in plants]
    cores = [p._core.core for p in plants]
    while True:
        try:
            bad, codes = _load().step_cores(cores, states, commands, int(n), dts, int(threads))
        except ValueError as exc:  # a plant busy in another thread (nothing was stepped)
            raise PlantInputError(f"step_plants: {exc}") from None
        if bad < 0:
            break
        # the core could not view an array of plant `bad` in place (nothing was stepped): say
        # which, or (a command of another layout) step with a contiguous copy of it
        _check_arrays(bad, plants[bad], states[bad])
        commands[bad] = Command(np.ascontiguousarray(commands[bad].torques, dtype=np.float64))
    for i, code in enumerate(codes):
        if code:
            plant = plants[i]
            try:
                plant._core._raise(plant, states[i], commands[i], *plant._core.core.last_result)
            except PlantError as exc:
                raise PlantError(f"plants[{i}]: {exc}") from exc
    return states

__all__ = ["step_plants"]
