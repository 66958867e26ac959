"""The compiled plant core: the whole plant step of :class:`atrias_pin.sim.plant.Plant` in C++.

``Plant(..., backend="compiled")`` (the default when the core is built) hands its steps to
``atrias_pin._plant_core`` (loaded by :mod:`atrias_pin.compiled_core`), a C++ port of :meth:`Plant.step_python` (kinematics and dynamics
through Pinocchio's C++ API, ground contact with stick/slip, hard stops, the series-elastic
actuators with their motor electrics and gearbox friction, both integrators, the closure map),
built by scikit-build-core at ``pip install`` against the ``libpinocchio`` wheel (sources:
``src/plant_core/``). The Python plant stays the executable reference: every law is ported line by
line, and ``tests/test_compiled_core.py`` checks that the two agree to 1e-10 over a second of
touchdown, stick, slip, a hard stop and a saturated motor.

What runs where:

* ``n`` substeps under a held command run in one call, without Python between them and with the
  GIL released, so threads can step several plants at once (:meth:`Plant.step_n`;
  :func:`atrias_pin.sim.step_plants` does it from one call on the core's worker pool). One plant
  is stepped by one thread at a time (a second one gets an error).
* Actuators: :class:`~atrias_pin.sim.plant.IdealActuators`, ``IdealSources`` and
  ``SeaActuators`` (their exact classes) run in C++ with the parameters they hold when the core is
  configured. Any other actuator model is called from Python once per step (its ``forces`` before,
  its ``advance`` after the compiled step), so it still works, one step per call.
* Terrain: :class:`FlatTerrain` and :class:`PiecewiseTerrain` (tiles, CSV). Any other terrain
  needs ``backend="python"`` (``"auto"`` picks it by itself).
* The state stays in the :class:`PlantState` (its arrays are updated in place, through the
  buffer protocol: no conversion or copy per call) and ``plant.last`` has the reference's
  contents for the last substep, so logs, energy and the recorder's GRF columns are unchanged
  (the core keeps the last step's report; ``plant.last`` unpacks it when read).
* The core copies the plant's Pinocchio model (``pinocchio.Model.saveToString``) when the plant
  is built; the plant attributes the reference reads at each step (``params``, ``terrain``,
  ``actuators``, ``stop_rows`` / ``stop_lower`` / ``stop_upper``, ``integrator``) are re-read
  whenever one of them is replaced.

Without the core (no C++ compiler at install time: see CMakeLists.txt) ``backend="auto"`` falls
back to the Python plant with a warning that says what to install; ``backend="compiled"`` raises
:class:`CompiledCoreUnavailable`.
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from .. import compiled_core
from ..compiled_core import INSTALL_HINT, CompiledCoreUnavailable, available, unavailable_reason
from ..interface import ACTUATORS
from ..model.urdf import SIDES
from .ground import _NEWTON_ITERATIONS, _NEWTON_TOL, NONE, REFINE_LENGTH, REFINE_MAX, SLIP, STICK, ContactForce
from .plant_errors import PlantError, PlantInputError
from .terrain import FlatTerrain, PiecewiseTerrain

#: Plant backends: ``auto`` (compiled when built and supported, else python), ``compiled``,
#: ``python`` (the reference).
BACKENDS: tuple[str, ...] = ("auto", "compiled", "python")
#: Environment variable with the default backend of ``Plant(backend=None)`` (tests use it to run
#: the physics tests on both backends; ``simulate`` and the sweeps build their plants with it).
BACKEND_ENV = "ATRIAS_PLANT_BACKEND"

_MODE_CODE = {NONE: 0, STICK: 1, SLIP: 2}
_MODE_NAME = (NONE, STICK, SLIP)
_FOOT = 29  # numbers per foot in a step report (see _LastStep)
_SEA_STATE = ("current", "voltage", "current_command", "motor_torque")  # SeaActuators' state
_warned = False


def _load():
    """The compiled core's module, or None (:func:`atrias_pin.compiled_core.load`)."""
    return compiled_core.load()


def unsupported_reason(plant) -> str | None:
    """Why the compiled core cannot run this plant (None when it can): its terrain."""
    if type(plant.terrain) not in (FlatTerrain, PiecewiseTerrain):
        return (f"terrain {type(plant.terrain).__name__}: the compiled core knows FlatTerrain and "
                "PiecewiseTerrain (tiles, CSV) only")
    return None


def select_backend(plant, backend: str | None) -> tuple[str, str | None]:
    """(backend, reason): the backend a plant uses for ``backend`` (None: ``$ATRIAS_PLANT_BACKEND``
    or ``auto``), with the reason when ``auto`` chose the Python plant."""
    global _warned
    requested = backend if backend is not None else os.environ.get(BACKEND_ENV, "auto")
    if requested not in BACKENDS:
        source = "backend" if backend is not None else f"${BACKEND_ENV}"
        raise PlantInputError(f"{source} = {requested!r}: unknown plant backend; allowed: "
                              f"{list(BACKENDS)}")
    if requested == "python":
        return "python", None
    if not available():
        reason = f"the compiled plant core is not available ({unavailable_reason()})"
        if requested == "compiled":
            raise CompiledCoreUnavailable(f"backend = 'compiled': {reason}; {INSTALL_HINT}, or use "
                                          "backend='python'")
        if not _warned:
            warnings.warn(f"atrias_pin: {reason}; using the Python plant (the same laws, 10-20 "
                          f"times slower). To build the core: {INSTALL_HINT}.", RuntimeWarning,
                          stacklevel=3)
            _warned = True
        return "python", reason
    reason = unsupported_reason(plant)
    if reason is not None:
        if requested == "compiled":
            raise CompiledCoreUnavailable(f"backend = 'compiled': {reason}; use backend='python'")
        return "python", reason
    return "compiled", None


class _LastStep(dict):
    """``plant.last`` of a compiled step: the reference's dict (``feet``: side -> (ContactForce as
    applied, terrain height, contact point, contact-point velocity); ``stop_penetration``: array or
    None; ``command``), unpacked on first use from the report that the core gives when
    ``plant.last`` is read (the step itself makes no Python object for it)."""

    __slots__ = ("_report", "_command")

    def __init__(self, report: np.ndarray, command):
        super().__init__()
        self._report, self._command = report, command

    def _fill(self):
        r, self._report = self._report, None
        feet = {}
        for k, side in enumerate(SIDES):
            f = r[k * _FOOT:(k + 1) * _FOOT]
            cf = ContactForce(f[0:3], f[3:12].reshape(3, 3), f[12:21].reshape(3, 3), float(f[21]))
            feet[side] = (cf, float(f[22]), f[23:26], f[26:29])
        pen = r[2 * _FOOT + 1:] if r[2 * _FOOT] else None
        dict.update(self, {"feet": feet, "stop_penetration": pen, "command": self._command})

    def _ready(self):
        if self._report is not None:
            self._fill()

    def __getitem__(self, key):
        self._ready()
        return dict.__getitem__(self, key)

    def get(self, key, default=None):
        self._ready()
        return dict.get(self, key, default)

    def __contains__(self, key):
        self._ready()
        return dict.__contains__(self, key)

    def __iter__(self):
        self._ready()
        return dict.__iter__(self)

    def __len__(self):
        self._ready()
        return dict.__len__(self)

    def keys(self):
        self._ready()
        return dict.keys(self)

    def values(self):
        self._ready()
        return dict.values(self)

    def items(self):
        self._ready()
        return dict.items(self)

    def __repr__(self):
        self._ready()
        return dict.__repr__(self)


class CompiledCore:
    """The C++ core of one :class:`Plant` (built by the plant; use ``plant.step`` /
    ``plant.step_n``). One core steps one plant at a time: step different plants from different
    threads, not one plant from two (the core refuses a second caller while stepping)."""

    def __init__(self, plant):
        mod = _load()
        if mod is None:
            raise CompiledCoreUnavailable(f"the compiled plant core is not available "
                                          f"({unavailable_reason()}); {INSTALL_HINT}")
        self.core = mod.PlantCore(plant.model.saveToString())
        self.core.set_names(list(_MODE_NAME), list(SIDES), list(_SEA_STATE))
        self._modes = np.zeros(2, dtype=np.int32)
        self._anchors = np.zeros((2, 2))
        self._key = None
        self.sync(plant)

    # ------------------------------------------------------------------ configuration
    @staticmethod
    def _sources(plant):
        return (plant.params, plant.terrain, plant.actuators, plant.stop_rows, plant.stop_lower,
                plant.stop_upper, plant.integrator)

    def sync(self, plant) -> None:
        """(Re)configure from the plant when one of the attributes it reads was replaced."""
        key = self._sources(plant)
        old = self._key
        if old is not None and all(a is b for a, b in zip(key, old)):
            return
        self._key = None
        reason = unsupported_reason(plant)
        if reason is not None:
            raise CompiledCoreUnavailable(f"backend = 'compiled': {reason}; use backend='python'")
        c = self.core
        c.configure_kinematics(
            plant.A, plant.Ap, plant._unscale, [int(plant.foot_ids[s]) for s in SIDES],
            float(plant.foot_radius), float(plant.robot.travel_radius),
            -1 if plant._cw_frame is None else int(plant._cw_frame), plant._cw_force,
            plant.integrator == "midpoint")
        g = plant.params.ground
        c.configure_ground(g.normal_stiffness, g.normal_vmax, g.tangential_stiffness,
                           g.tangential_vmax, g.mu_stick, g.mu_slide, g.v_limit)
        c.configure_contact_solve(REFINE_LENGTH, REFINE_MAX, _NEWTON_ITERATIONS, _NEWTON_TOL)
        hs = plant.params.hard_stops
        rows = np.asarray(plant.stop_rows, dtype=float).reshape(-1, plant.n)
        c.configure_stops(rows, np.asarray(plant.stop_lower, dtype=float),
                          np.asarray(plant.stop_upper, dtype=float), hs.stiffness, hs.vmax,
                          float(plant._max_pen))
        self._n_stops = rows.shape[0]
        t = plant.terrain
        if type(t) is FlatTerrain:
            c.configure_terrain(float(t.height_m), [], [], None)
        else:
            c.configure_terrain(None, [float(x) for x in t._xs], [float(h) for h in t._hs],
                                None if t.period is None else float(t.period))
        self._configure_actuators(plant.actuators)
        self._key = key

    def _configure_actuators(self, acts) -> None:
        c = self.core
        self.kind = type(acts).__name__
        self.sea = self.external = False
        # the exact classes that declare a compiled kind (IdealActuators, IdealSources: "ideal";
        # SeaActuators: "sea"); a subclass may change the laws, so it runs in Python
        kind = type(acts).__dict__.get("compiled_kind")
        if kind == "ideal":
            c.configure_ideal(np.asarray(acts.map, dtype=float))
        elif kind == "sea":
            brk, cou, visc, ws, wl = acts._friction
            c.configure_sea(
                [int(i) for i in acts.rotor_v], [int(i) for i in acts.rotor_q],
                [int(i) for i in acts.segment_v], [int(i) for i in acts.segment_q],
                [int(i) for i in acts.out_v], list(map(float, acts.R)), list(map(float, acts.L)),
                list(map(float, acts.torque_per_amp)), list(map(float, acts.emf_per_speed)),
                list(map(float, acts.current_limit)), list(map(float, acts.k)), float(acts.b),
                [float(brk), float(cou), float(visc), float(ws), float(wl)],
                float(acts.bandwidth), float(acts.bus), bool(acts.current_mode),
                np.asarray(acts.K, dtype=float), np.asarray(acts.D0, dtype=float))
            self.sea = True
        else:
            c.configure_external()
            self.external = True

    # ------------------------------------------------------------------ stepping
    def ready(self, plant) -> None:
        """:meth:`sync` when one of the plant attributes the core copied was replaced (cheap
        otherwise: it runs once per call)."""
        key = self._key
        if not (key is not None and plant.params is key[0] and plant.terrain is key[1]
                and plant.actuators is key[2] and plant.stop_rows is key[3]
                and plant.stop_lower is key[4] and plant.stop_upper is key[5]
                and plant.integrator is key[6]):
            self.sync(plant)

    def step(self, plant, state, command, n: int, dt: float | None):
        """Advance ``state`` in place by ``n`` plant steps of ``dt`` under ``command``."""
        key = self._key  # self.ready(plant), inlined: this runs once per control tick
        if not (key is not None and plant.params is key[0] and plant.terrain is key[1]
                and plant.actuators is key[2] and plant.stop_rows is key[3]
                and plant.stop_lower is key[4] and plant.stop_upper is key[5]
                and plant.integrator is key[6]):
            self.sync(plant)
        dt = plant.params.step.dt if dt is None else float(dt)
        if not self.external:
            # the fast path: the core reads and writes the PlantState itself (-1: it cannot)
            try:
                code = self.core.step_state(state, command, int(n), dt)
            except ValueError as exc:  # a bad contact mode, or the core busy in another thread
                raise PlantInputError(f"plant.step_n: {exc}") from None
            if code == 0:
                return state
            if code > 0:
                self._raise(plant, state, command, *self.core.last_result)
        return self._step_slow(plant, state, command, n, dt)

    def last_step(self) -> "_LastStep":
        """``plant.last`` of the core's last step (read when ``plant.last`` is, not per step)."""
        return _LastStep(self.core.last_report(), self.core.last_command)

    def _raise(self, plant, state, command, code, steps, stop, value):
        if code == 3:  # checked before the first step: nothing changed
            bad = [a for a, t in zip(ACTUATORS, command.torques) if not math.isfinite(t)]
            raise PlantError(f"actuator command not finite for {', '.join(bad)}: the amplifiers "
                             f"cannot follow it")
        if code == 1:
            raise PlantError(f"non-finite state at t = {state.time:.4f} s")
        raise PlantError(f"hard stop {plant.stop_names[stop]} penetrated {np.degrees(value):.2f} "
                         f"deg (> {plant.params.hard_stops.max_penetration_deg} deg) at t = "
                         f"{state.time:.4f} s")

    def _step_slow(self, plant, state, command, n, dt):
        """The general path: the state converted in Python (arrays of other types, custom
        actuator models called once per step)."""
        modes, anchors = self._modes, self._anchors
        contacts = [state.contacts[s] for s in SIDES]
        for k, contact in enumerate(contacts):
            modes[k] = _MODE_CODE[contact.mode]
            if contact.anchor is not None:
                anchors[k] = contact.anchor
        if state.a_prev is None:
            state.a_prev = np.zeros(len(state.v))
        q, v, a_prev = _buffer(state.q), _buffer(state.v), _buffer(state.a_prev)
        torques = command.torques
        if self.external:
            code = steps = stop = value = 0
            time = state.time
            for _ in range(int(n)):
                code, stop, value, time = self._step_external(plant, state, command, q, v, a_prev,
                                                              dt)
                if code == 4:  # a contact transient: the step as `value` substeps, as the reference
                    m = int(value)
                    self.core.refine = False
                    try:
                        for _ in range(m):
                            code, stop, value, time = self._step_external(
                                plant, state, command, q, v, a_prev, dt / m)
                            if code:
                                break
                    finally:
                        self.core.refine = True
                steps += 1
                if code:
                    break
        else:
            if self.sea:
                act = state.actuator
                own = [act[k] for k in _SEA_STATE]
                bufs = [_buffer(a) for a in own]
                code, steps, stop, value, time = self.core.step_n(
                    q, v, a_prev, state.time, modes, anchors, command, torques, int(n), dt, *bufs)
                for a, b in zip(own, bufs):
                    if a is not b:
                        a[:] = b
            else:
                code, steps, stop, value, time = self.core.step_n(
                    q, v, a_prev, state.time, modes, anchors, command, torques, int(n), dt)
        if q is not state.q:
            state.q[:] = q
        if v is not state.v:
            state.v[:] = v
        if a_prev is not state.a_prev:
            state.a_prev[:] = a_prev
        state.time = time
        for k, contact in enumerate(contacts):
            mode = _MODE_NAME[modes[k]]
            contact.mode = mode
            if mode == NONE:
                contact.anchor = None
            elif contact.anchor is None:
                contact.anchor = anchors[k].copy()
            else:
                contact.anchor[:] = anchors[k]
        if code:
            self._raise(plant, state, command, code, steps, stop, value)
        return state

    def _step_external(self, plant, state, command, q, v, a_prev, dt):
        """One step with the actuator model in Python (any model with the plant's interface)."""
        modes, anchors = self._modes, self._anchors
        qe = plant.evaluation_point(plant.integrator, q, v, dt)
        q_std, v_std = plant.A @ qe, plant.A @ v
        acts = plant.actuators
        tau, K, D = acts.forces(state.actuator, command, q_std, v_std, dt)
        code, _, stop, value, time = self.core.step_external(
            q, v, a_prev, state.time, modes, anchors, command, command.torques, dt,
            np.ascontiguousarray(tau, dtype=float),
            None if K is None else np.ascontiguousarray(K, dtype=float),
            None if D is None else np.ascontiguousarray(D, dtype=float))
        if code != 4:  # 4: nothing changed, the step is to be split (see _step_slow)
            acts.advance(state.actuator, command, q_std, v_std, dt)
            state.time = time
        return code, stop, value, time


def _buffer(a: np.ndarray) -> np.ndarray:
    """``a`` itself when the core can update it in place (float64, C-contiguous), else a copy
    (written back after the call)."""
    if a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.ascontiguousarray(a, dtype=np.float64).copy()

