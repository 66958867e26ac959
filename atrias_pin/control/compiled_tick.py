"""The running controller's whole tick in the compiled core: which configurations it supports, its
configuration (one named dict, checked field by field by the core), and the read-only view of its
state that :class:`~atrias_pin.control.running.RunningController` gives while it runs.

The compiled tick (``RunningControllerCore``, src/plant_core/running_core.cpp) ports
:meth:`RunningController.step <atrias_pin.control.running.RunningController.step>` and ``reset``
(the Python tick, the reference) for modes ``run`` and ``hop``, SEA actuators, the ``kkt``
distribution, eq. (4) from the full model and a :class:`~atrias_pin.smm.PolynomialPolicy`, on the
other compiled kernels (estimator, stance terms, SEA loop, swing PD). Its state lives in the core:

* reading ``primary``, ``stage``, ``apex_time``, ``energy``, ``energy_offset``, ``target_energy``,
  ``events``, ``last_stance``, ``start_time``, ``accelerate_from``, ``strides_at_speed``,
  ``last_stance_duration``, ``rest_length`` or ``contacts[side].phase`` reads the core (by name:
  ``state()``, ``contact()`` and ``last_stance()`` return dicts);
* writing any of them raises :class:`CompiledTickStateError` (the core would keep running its
  own): change the state through ``reset``, a new controller, or ``compiled_tick=False``;
* a new ``policy`` reaches the core (its coefficients are sent) when it is a
  :class:`~atrias_pin.smm.PolynomialPolicy`, else raises; the rest of the configuration is fixed at
  construction in either tick (:class:`~atrias_pin.control.params.ControllerConfigError`).

An unsupported configuration runs the Python tick after one :class:`CompiledTickWarning` per
reason naming what is unsupported (``compiled_tick=False`` or ``$ATRIAS_CONTROL_BACKEND = python``
ask for the Python tick and do not warn).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..errors import AtriasRuntimeError
from ..interface import ACTUATORS, ENCODER_CHANNELS, Command, Measurement
from ..model.urdf import SIDES
from ._compiled import ControlInputError, compiled_control_class
from .contact import ContactEvent, ContactPhase, ContactPhaseQueries
from .estimation import TakeoffEnergy
from .stages import STAGES, polynomial_coefficients
from .stance import StanceOutput

_CH = {n: i for i, n in enumerate(ENCODER_CHANNELS)}
_EVENT_KINDS = tuple(p.value for p in ContactPhase) + ("scuff",)
_PHASES = tuple(ContactPhase)

#: RunningController attributes the compiled tick keeps in its core (read-only while it runs).
CORE_ATTRIBUTES = frozenset({"primary", "stage", "energy", "events", "last_stance", "strides_at_speed",
                             "apex_time", "energy_offset", "target_energy", "start_time", "accelerate_from",
                             "last_stance_duration", "rest_length", "contacts", "plans", "prepare_plan"})


class CompiledTickStateError(AtriasRuntimeError, AttributeError):
    """A write to a state attribute that the compiled tick keeps in its core."""


class CompiledTickWarning(RuntimeWarning):
    """The configuration is not supported by the compiled tick: the Python tick runs."""


_warned: set[str] = set()


def warn_unsupported(reason: str) -> None:
    """One :class:`CompiledTickWarning` per ``reason`` per process."""
    if reason in _warned:
        return
    _warned.add(reason)
    warnings.warn(f"atrias_pin: the compiled tick does not support {reason}; running the Python tick "
                  "(the same laws, about 10 times slower; compiled_tick=False asks for it without "
                  "this warning)", CompiledTickWarning, stacklevel=4)


#: The ``[control.*]`` options the compiled tick runs at one value only: (table, key, that value).
#: Any other value runs the Python tick (``unsupported_reason`` names the option).
CORE_FIXED_OPTIONS: tuple[tuple[str, str, object], ...] = (
    ("distribution", "solver", "kkt"),
    ("stance", "dynamics", "full"),
    ("energy", "height_sample", "takeoff"),
    ("contact", "takeoff_rule", "code"),
    ("sea", "stance_entry_ramp", 0.0),
    ("swing", "plan_end", "apex"),
    ("swing", "target_pitch_rate", "fixed"),
    ("swing", "touchdown_rate_match", 0.0),
    ("swing", "speed_correction", 0.0),
    ("swing", "clearance_rule", "none"),
    ("energy", "initial_offset", 0.0),
    ("energy", "landing_reference", False),
    ("energy", "takeoff_sample", "event"),
    ("hop", "deadbeat_share", 0.0),
    ("hop", "stance_average", 1),
)


def unsupported_reason(ctrl) -> str | None:
    """Why ``ctrl``'s configuration cannot run in the compiled tick (None: it can)."""
    p = ctrl.params
    if ctrl.mode not in ("run", "hop"):
        return f"mode {ctrl.mode!r} (it runs 'run' and 'hop')"
    if ctrl.actuators != "sea":
        return f"actuators {ctrl.actuators!r} (it runs 'sea')"
    for table, key, runs in CORE_FIXED_OPTIONS:
        value = getattr(getattr(p, table), key)
        if value != runs:
            return f"{table} {key} {value!r} (it runs {runs!r})"
    if polynomial_coefficients(ctrl.policy) is None:
        return f"policy {type(ctrl.policy).__name__} (it runs PolynomialPolicy)"
    return None


def kernels_missing(ctrl) -> str | None:
    """Which compiled kernel the compiled tick would need and ``ctrl`` runs in Python (None: all
    compiled), e.g. with ``$ATRIAS_CONTROL_BACKEND = python`` or a core built without them."""
    k = ctrl.stance._kernels
    if k is None or any(x._core is None for x in k.values()):
        return "stance kernels in Python"
    if ctrl.estimator._step_core is None or ctrl.estimator.load_observer is not None:
        return "estimator tick in Python"
    if ctrl.sea._core is None or ctrl.swing_pd._core is None:
        return "SEA loop or swing PD in Python"
    if compiled_control_class("RunningControllerCore") is None:
        return "a compiled core without RunningControllerCore"
    return None


def _policy_config(policy) -> dict:
    p, dp, ddp = polynomial_coefficients(policy)
    return dict(policy_p=p, policy_dp=dp, policy_ddp=ddp, switch_time=float(policy.switch_time),
                final_angle=float(policy.final_angle))


def core_config(ctrl) -> dict:
    """The compiled tick's configuration from a RunningController, by name (the core's
    ``RunningConfig``: a missing field is a KeyError naming it)."""
    p, robot = ctrl.params, ctrl.robot
    st, sp, sw, en, hop, lat = p.start, p.stance, p.swing, p.energy, p.hop, p.lateral
    alo, ahi, flo, fhi, blo, bhi = (math.radians(x) for x in (*sw.leg_angle_deg, *sw.front_deg, *sw.back_deg))
    est = ctrl.estimator
    c = ctrl.contacts["left"]
    return dict(
        mode_run=ctrl.mode == "run", start_running=ctrl.start == "running",
        first_primary=SIDES.index(ctrl.first_primary),
        running_velocity_boom=st.running_speed / robot.travel_radius, boom_yaw_ch=_CH["boom_yaw"],
        motor_ch=[int(i) for i in est.motor_ch], segment_ch=[int(i) for i in est.segment_ch],
        f_touchdown=c.f_touchdown, f_loaded=c.f_loaded, max_leg_length=p.contact.max_leg_length,
        escape_time=p.contact.escape_time, min_stance_time=p.contact.min_stance_time,
        mass=ctrl.energy.mass, gravity=ctrl.energy.gravity, target_energy=en.target_energy,
        hop_energy=ctrl.hop_energy, integral_gain=en.integral_gain, integral_limit=en.integral_limit,
        height_takeoff_foot=en.height_reference == "takeoff_foot",
        running_speed=st.running_speed, acceleration=st.acceleration, hop_time=st.hop_time,
        speed_tolerance=st.speed_tolerance, running_apex_height=st.running_apex_height,
        switch_strides=int(st.switch_strides), start_energy_system=st.energy == "system",
        hop_apex_height=hop.apex_height, hop_desired_speed=hop.desired_speed, placement_gain=hop.placement_gain,
        k0=sp.stiffness, k_lo=sp.stiffness_bounds[0], k_hi=sp.stiffness_bounds[1],
        energy_gain=sp.energy_gain, energy_sign=1.0 if sp.energy_sign == "adds" else -1.0,
        rest_length=sp.rest_length, trunk_kp=sp.trunk_kp, trunk_target=sp.trunk_target,
        trunk_kd=sp.trunk_kd, trunk_inertia=sp.trunk_inertia,
        rotation_limit=math.sin(math.radians(sp.max_rotation_deg)), friction_angle=sp.friction_angle,
        boom_compensation=bool(sp.boom_compensation), impact_rest_length=sp.impact_rest_length,
        hip_weight=p.distribution.hip_weight, leg_force_weight=p.distribution.leg_force_weight,
        torque_limit=ctrl.torque_limit, feedforward_desired=p.sea.stance_feedforward == "desired",
        L_lo=sw.leg_length_limits[0], L_hi=sw.leg_length_limits[1], phi_lo=alo, phi_hi=ahi,
        f_lo=flo, f_hi=fhi, b_lo=blo, b_hi=bhi, mirror=("trunk", "vertical", "code").index(sw.mirror),
        retraction_paper=sw.retraction == "paper", retracted_length=sw.retracted_length,
        retraction_lo=sw.retraction_limits[0], retraction_hi=sw.retraction_limits[1],
        retraction_delta=sw.retraction_delta, prepare_length=sw.prepare_length,
        prepare_time=sw.prepare_time, min_time_to_apex=sw.min_time_to_apex,
        prepare_follow=sw.prepare_follow == "stance_leg", prepare_clearance=sw.prepare_clearance,
        prepare_max_length=sw.prepare_max_length,
        feedback_segment=sw.feedback == "segment", primary_filter=ctrl.primary_filter._coef,
        lat_kp=lat.kp, lat_kd=lat.kd, lat_max=lat.max_torque, lat_target=ctrl._lateral_target,
        lateral_ch=[ch for _, ch in ctrl._lateral_ch], ls=ctrl.ls, foot_radius=ctrl.foot_radius,
        **_policy_config(ctrl.policy))


def _positions(measurement: Measurement) -> np.ndarray:
    """The measurement's 13 encoder positions as a contiguous float64 array (or a named error)."""
    pos = measurement.positions
    if type(pos) is np.ndarray and pos.dtype == np.float64 and pos.shape == (len(ENCODER_CHANNELS),) \
            and pos.flags.c_contiguous:
        return pos
    pos = np.ascontiguousarray(pos, dtype=float)
    if pos.shape != (len(ENCODER_CHANNELS),):
        raise ControlInputError(f"positions {pos.shape}: expected {len(ENCODER_CHANNELS)} "
                                "(ENCODER_CHANNELS order)")
    return pos


def _how_to_change(name: str) -> str:
    return (f"{name} is kept by the compiled tick (RunningControllerCore), which would keep running "
            f"its own: change the state through reset(measurement), a new RunningController, or "
            f"RunningController(..., compiled_tick=False) (the Python tick, whose state is writable)")


class CoreContact(ContactPhaseQueries):
    """A leg's :class:`~atrias_pin.control.contact.ContactStateMachine` as the compiled tick keeps it
    (read-only: phase, in_stance, posture_active, entered, events, last touchdown / take-off)."""

    __slots__ = ("_core", "_index", "params", "side", "f_touchdown", "f_loaded")

    def __init__(self, core, index: int, params, side: str):
        s = object.__setattr__
        s(self, "_core", core)
        s(self, "_index", index)
        s(self, "params", params)
        s(self, "side", side)
        s(self, "f_touchdown", params.touchdown_force)
        s(self, "f_loaded", params.loaded_force)

    def __setattr__(self, name, value):
        raise CompiledTickStateError(_how_to_change(f"contacts[{self.side!r}].{name}"))

    def _c(self) -> dict:
        return self._core.contact(self._index)

    @property
    def phase(self) -> ContactPhase:
        return _PHASES[self._core.phase(self._index)]

    @property
    def entered(self) -> float:
        return self._c()["entered"]

    @property
    def events(self) -> list:
        c = self._c()
        return [] if c["event"] < 0 else [ContactEvent(_EVENT_KINDS[c["event"]], c["entered"], self.side)]

    @property
    def last_touchdown_time(self) -> float:
        return self._c()["last_touchdown"]

    @property
    def last_takeoff_time(self) -> float:
        return self._c()["last_takeoff"]


class CompiledTick:
    """The compiled core of one RunningController: its tick, its reset and its state by name."""

    def __init__(self, ctrl):
        cls = compiled_control_class("RunningControllerCore")
        k = ctrl.stance._kernels
        self.core = cls(core_config(ctrl), ctrl.estimator._step_core, k["left"]._core, k["right"]._core,
                        ctrl.sea._core, ctrl.swing_pd._core)
        self.names = tuple(self.core.signal_names)
        self._n_commands = len(ACTUATORS)  # out: the commands (ACTUATORS order), then the signals
        self._time = self._n_commands + self.names.index("time")
        self.out = None  # the last tick's output (commands, signals)
        self._out_size = int(self.core.out_size)
        self._core_step = self.core.step
        self._mass, self._gravity = ctrl.energy.mass, ctrl.energy.gravity
        self.contacts = {s: CoreContact(self.core, n, ctrl.params.contact, s) for n, s in enumerate(SIDES)}

    def set_policy(self, policy) -> None:
        """Send a PolynomialPolicy's coefficients to the core (from the next tick on)."""
        self.core.set_policy(_policy_config(policy))

    def reset(self, measurement: Measurement) -> None:
        self.core.reset(float(measurement.time), _positions(measurement))
        self.out = None

    def step(self, measurement: Measurement) -> Command:
        out = np.empty(self._out_size)
        self._core_step(float(measurement.time), _positions(measurement), out)
        self.out = out
        return Command(out[:self._n_commands])

    def signals(self) -> dict[str, float]:
        out = self.out
        return {} if out is None else dict(zip(self.names, out[self._n_commands:].tolist()))

    def read(self, name: str):
        """The state attribute ``name`` (one of :data:`CORE_ATTRIBUTES`) from the core."""
        core = self.core
        if name == "contacts":
            return self.contacts
        if name in ("plans", "prepare_plan"):
            raise AttributeError(f"{name}: the compiled tick's cubic plans are not exposed (use "
                                 "compiled_tick=False to read them)")
        if name == "events":
            codes = core.events()
            t = float(self.out[self._time]) if self.out is not None else float("nan")
            return [ContactEvent(_EVENT_KINDS[c], t, s) for c, s in zip(codes, SIDES) if c >= 0]
        if name == "last_stance":
            v = core.last_stance()
            if v is None:
                return None
            a = {n: (np.array(x) if isinstance(x, (list, tuple)) else x) for n, x in v.items()}
            return StanceOutput(a["grf_spring"], a["stiffness"], a["grf_target"], a["pitch_acceleration"],
                                a["rotation"], a["virtual_length"], a["virtual_length_rate"],
                                a["tau_unconstrained"], a["tau"], a["grf_achieved"], bool(a["saturated"]),
                                a["segment_accelerations"])
        if name == "primary":
            return SIDES[core.primary]
        st = core.state()
        if name == "energy":
            e = TakeoffEnergy(self._mass, self._gravity)
            e.energy, e.takeoff_time, e.apex_time = st["energy"], st["takeoff_time"], st["energy_apex_time"]
            e.takeoff_velocity, e.takeoff_height = (st["takeoff_vx"], st["takeoff_vy"]), st["takeoff_height"]
            return e
        if name == "stage":
            return STAGES[int(st["stage"])]
        if name == "strides_at_speed":
            return int(st[name])
        return st[name]


__all__ = ["CompiledTick", "CompiledTickStateError", "CompiledTickWarning", "CORE_ATTRIBUTES",
           "unsupported_reason", "kernels_missing", "core_config", "warn_unsupported"]
