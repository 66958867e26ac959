"""The paper's running controller (sections II-III) composed from the blocks of
:mod:`atrias_pin.control`: estimation, the contact state machine per leg, leg roles, stance control
(eqs. 1-4 and the torque distribution), swing control (eqs. 6-8, cubics, mirroring), the SEA torque
loop (eq. 5) and the abduction PD.

Roles (Fig. 1): the *primary* leg tracks the spring-mass model, the *secondary* leg is only in
swing. The roles switch when the primary leaves stance (its take-off event). At that event the
take-off energy E and the apex time are sampled (III-D2, III-D3) and the new primary plans a cubic
from its state to the apex configuration alpha*(0), arriving at the predicted apex; after the apex
it follows alpha*(t - t_apex). The secondary mirrors the primary (retracted) while both are in
swing, and moves to the apex configuration's leg angle (at ``prepare_length``, and while running at
least the stance leg's length minus ``prepare_clearance``, up to ``prepare_max_length``) while the
primary is in stance. A secondary that is loaded while the primary is in swing (it landed first) becomes the
primary: the paper does not say; this keeps the roles consistent with the contacts.

Modes: ``"run"`` (the paper's policy, E_sys target), ``"hop"`` (virtual-spring hopping, paper IV-B:
energy target m g y_hop at zero speed, Raibert placement, ``[control.hop]``), ``"stand"`` (the
:class:`~atrias_pin.control.StandingController`'s torques through the SEA loop).

Before the first take-off there is no take-off energy: E is the instantaneous estimate, so that the
energy regulation of eq. (2) can pump the robot from standing into its first flight.

Lateral (abduction) control: a PD to ``flight_angle_deg`` with CTRL-0315's gains, clamped to
``max_torque`` (its gravity compensation and stance feed-forward, whose sign convention we could not
map to ours, are left out).

Compiled tick: with the compiled core built, the whole of :meth:`RunningController.step` (and
:meth:`~RunningController.reset`) runs in its ``RunningControllerCore`` (a line-by-line port on the
other compiled kernels) for the supported configuration (modes ``run`` and ``hop``, SEA actuators,
the ``kkt`` distribution, the full model's eq. (4), a :class:`~atrias_pin.smm.PolynomialPolicy`);
:attr:`RunningController.backend` is then ``"compiled"``. The attributes read after a tick
(``primary``, ``stage``, ``apex_time``, ``energy``, ``energy_offset``, ``target_energy``,
``events``, ``last_stance``, ``contacts[side].phase`` / ``in_stance``) then read the core; the
estimator's :class:`~atrias_pin.control.estimation.Estimate` object is not updated. The Python tick
stays the reference (``compiled_tick=False``; tests/test_control_running.py holds the two to 1e-9 N
m on recorded closed-loop runs).

Actuators: with ``actuators="sea"`` (default) stance torques go through the SEA loop and swing
targets through the position PD, both as motor torques; with ``"ideal"`` the stance torques are the
command (torque sources on the segments) and the swing PD's output too.
"""

from __future__ import annotations

import math

import numpy as np

from ..interface import ACTUATORS, ENCODER_CHANNELS, Command, Measurement
from ..model.robot import SEA_ACTUATORS
from ..model.urdf import SIDES
from ..model.wholebody import effective_point_mass
from ..smm.policies import PAPER_POLICY
from ._compiled import ControlInputError
from .contact import PHASE_CODES, ContactEvent, ContactPhase, ContactPhaseQueries, ContactStateMachine
from .estimation import LoadObserver, StateEstimator, TakeoffEnergy
from .filters import LowPass
from .params import SEA_ACTUATOR_NAMES, ControlParams, load_control_params
from .sea import SeaTorqueLoop
from .stance import StanceController, StanceOutput
from .standing import StandingController
from .swing import (CubicTrajectory, SwingPD, alpha_joint_targets, alpha_leg_rates, apply_leg_limits,
                    mirror_leg_angle, secondary_leg_length, segment_trajectory)

MODES = ("stand", "hop", "run")
_CH = {n: i for i, n in enumerate(ENCODER_CHANNELS)}
_SEA = {"left": (0, 1), "right": (2, 3)}  # (front, back) indices in ACTUATORS


_STAGES = ("stand", "hop", "accelerate", "run")
_EVENT_KINDS = tuple(p.value for p in ContactPhase) + ("scuff",)
_PHASES = tuple(ContactPhase)
#: The compiled tick's signals, in the order of its output (and of RunningController.step's dict).
_SIGNAL_NAMES = (("time", "energy", "energy_error", "energy_offset", "target_energy", "stage", "apex_time",
                  "alpha_star", "alpha", "primary", "stiffness", "pitch_acceleration_target", "rotation",
                  "saturated", "grf_target.x", "grf_target.y")
                 + tuple(f"{s}.{k}" for s in SIDES for k in ("phase", "role", "grf_est.x", "grf_est.y",
                                                             "leg_length"))
                 + tuple(f"{a}.{k}" for a in ACTUATORS[:4] for k in ("tau_star", "tau_meas")))
_CORE_OUT = 6 + len(_SIGNAL_NAMES)
#: RunningController attributes the compiled tick keeps in its core, and their index in its state().
_STATE_INDEX = {"apex_time": 2, "energy_offset": 3, "target_energy": 4, "start_time": 11,
                "accelerate_from": 12, "last_stance_duration": 14}
_CORE_ATTRIBUTES = frozenset({"primary", "stage", "energy", "events", "last_stance", "strides_at_speed",
                              *_STATE_INDEX})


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


_ATAN2_LOOP = None


def _numpy_atan2_loop() -> tuple[int, int]:
    """(address, data) of numpy's float64 arctan2 inner loop (the ufunc's ``dd->d`` entry, read from
    its PyUFuncObject: PyObject_HEAD, four ints, then the ``functions`` and ``data`` arrays), or
    (0, 0) (the core then uses libm's atan2) when the layout is not the one expected or the loop
    called here does not give numpy.arctan2's results on a sample."""
    global _ATAN2_LOOP
    if _ATAN2_LOOP is not None:
        return _ATAN2_LOOP
    import ctypes

    _ATAN2_LOOP = (0, 0)
    try:
        uf = np.arctan2
        i = uf.types.index("dd->d")
        base = id(uf) + 2 * ctypes.sizeof(ctypes.c_void_p)  # after PyObject_HEAD
        nin, nout, nargs = (ctypes.c_int * 3).from_address(base)
        off = base + 4 * ctypes.sizeof(ctypes.c_int)
        functions, data = (ctypes.c_void_p * 2).from_address(off)
        ntypes = ctypes.c_int.from_address(off + 2 * ctypes.sizeof(ctypes.c_void_p)).value
        if (nin, nout, nargs, ntypes) != (2, 1, 3, uf.ntypes) or not functions:
            return _ATAN2_LOOP
        fn = ctypes.c_void_p.from_address(functions + i * ctypes.sizeof(ctypes.c_void_p)).value
        dat = ctypes.c_void_p.from_address(data + i * ctypes.sizeof(ctypes.c_void_p)).value if data else None
        loop = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)(fn)
        rng = np.random.default_rng(1)
        x, y = rng.uniform(-3.0, 3.0, 4096), rng.uniform(-3.0, 3.0, 4096)
        out = np.empty_like(x)
        args = (ctypes.c_void_p * 3)(x.ctypes.data, y.ctypes.data, out.ctypes.data)
        dims, steps = (ctypes.c_ssize_t * 1)(x.size), (ctypes.c_ssize_t * 3)(8, 8, 8)
        loop(args, dims, steps, dat)
        if np.array_equal(out, np.arctan2(x, y)):
            _ATAN2_LOOP = (int(fn), int(dat or 0))
    except (AttributeError, ValueError, TypeError, OSError):
        pass
    return _ATAN2_LOOP


class _CoreContact(ContactPhaseQueries):
    """A leg's :class:`~atrias_pin.control.contact.ContactStateMachine` as the compiled tick keeps it
    (read-only: phase, in_stance, posture_active, entered, events, last touchdown / take-off)."""

    def __init__(self, core, index: int, params, side: str):
        self._core, self._index, self.params, self.side = core, index, params, side
        self.f_touchdown, self.f_loaded = params.touchdown_force, params.loaded_force

    @property
    def phase(self) -> ContactPhase:
        return _PHASES[self._core.phase(self._index)]

    @property
    def entered(self) -> float:
        return self._core.contact(self._index)[1]

    @property
    def events(self) -> list:
        _, entered, code, _, _ = self._core.contact(self._index)
        return [] if code < 0 else [ContactEvent(_EVENT_KINDS[code], entered, self.side)]

    @property
    def last_touchdown_time(self) -> float:
        return self._core.contact(self._index)[3]

    @property
    def last_takeoff_time(self) -> float:
        return self._core.contact(self._index)[4]


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


class RunningController:
    """The paper's controller behind the :class:`~atrias_pin.interface.Controller` protocol.

    ``robot``: the model; ``params``: :class:`ControlParams` (default: the ``paper`` preset);
    ``mode``: ``"run"``, ``"hop"`` or ``"stand"``; ``policy``: alpha*(t) (default the paper's
    polynomial, :data:`atrias_pin.smm.PAPER_POLICY`; callable with a ``rate`` method or not);
    ``torque_limit`` (N m): the run's sagittal limit; ``actuators``: ``"sea"`` or ``"ideal"``;
    ``primary``: the side that starts as primary; ``start``: ``"rest"`` (standing or dropped: in
    mode ``run`` it hops, speeds up and then follows the policy, ``[control.start]``) or
    ``"running"`` (already running at the policy's apex: the policy from the first flight);
    ``compiled_tick``: run the whole tick in the compiled core's ``RunningControllerCore`` when the
    core has it, the backend allows it (``$ATRIAS_CONTROL_BACKEND``) and the configuration is
    supported (see :meth:`compiled_tick_support`); False keeps the tick in Python (its compiled
    kernels still used), the executable reference.
    """

    name = "running"

    def __init__(self, robot, params: ControlParams | None = None, mode: str = "run", policy=None,
                 torque_limit: float | None = None, actuators: str = "sea", primary: str = "left",
                 start: str = "rest", compiled_tick: bool = True):
        if mode not in MODES:
            raise ValueError(f"mode = {mode!r}: must be one of {list(MODES)}")
        if actuators not in ("sea", "ideal"):
            raise ValueError(f"actuators = {actuators!r}: must be 'sea' or 'ideal'")
        if primary not in SIDES:
            raise ValueError(f"primary = {primary!r}: must be one of {SIDES}")
        if start not in ("rest", "running"):
            raise ValueError(f"start = {start!r}: must be 'rest' (standing or dropped: hop, speed up, "
                             "then the policy) or 'running' (the policy from the first flight)")
        self.start = start
        self.robot = robot
        self.params = params if params is not None else load_control_params()
        p = self.params
        self.mode, self.actuators, self.first_primary = mode, actuators, primary
        self.policy = policy if policy is not None else PAPER_POLICY
        self.torque_limit = float(torque_limit if torque_limit is not None else p.distribution.torque_limit)
        self.dt = p.timing.control_dt
        self.ls = float(robot.params.geometry.segment_length)
        self.foot_radius = float(robot.params.geometry.foot_radius)
        self.estimator = StateEstimator(robot, p)
        if actuators == "ideal":  # no springs: the segments' load from the commanded torques
            self.estimator.applied_torques = np.zeros(4)
            rows = [robot.independent_joints.index(SEA_ACTUATORS[a][1]) for a in SEA_ACTUATOR_NAMES]
            self.estimator.load_observer = LoadObserver(robot, rows, self.dt, p.filters.load_observer_gain)
        self.contacts = {s: ContactStateMachine(p.contact, s) for s in SIDES}
        if p.energy.point_mass == "model":
            pm = effective_point_mass(robot)
            mass, gravity = pm.mass, pm.gravity
        else:
            mass, gravity = p.energy.mass, p.energy.gravity
        self.energy = TakeoffEnergy(mass, gravity)
        self._energy_mass, self._energy_gravity = mass, gravity
        self.hop_energy = mass * gravity * p.hop.apex_height
        self.target_energy = p.energy.target_energy if mode == "run" else self.hop_energy
        self.stance = StanceController(robot, p, self.torque_limit)
        self.sea = SeaTorqueLoop(p, self.torque_limit)
        # ideal torque sources drive the bare segments (the rotors are not geared to them)
        self.swing_pd = SwingPD(p, self.torque_limit,
                                load_inertia=p.swing.segment_inertia if actuators == "ideal" else None)
        self.standing = StandingController(control_dt=self.dt) if mode == "stand" else None
        self.primary_filter = LowPass(p.filters.primary_angle_cutoff_hz, self.dt)
        self._signals: dict[str, float] = {}
        self.events: list = []
        self.last_stance = None
        # per-tick constants: the signals' names, the abduction PD's target and channels
        self._side_keys = tuple((s, f"{s}.phase", f"{s}.role", f"{s}.grf_est.x", f"{s}.grf_est.y",
                                 f"{s}.leg_length") for s in SIDES)
        self._actuator_keys = tuple((f"{a}.tau_star", f"{a}.tau_meas") for a in ACTUATORS[:4])
        lat = p.lateral
        lo, hi = (math.radians(x) for x in lat.target_limits_deg)
        self._lateral_target = min(max(math.radians(lat.flight_angle_deg), lo), hi)
        self._lateral_ch = tuple((k, _CH[f"{s}_hip_abduction"]) for k, s in ((4, "left"), (5, "right")))
        # the whole tick in the compiled core (None: the tick in Python)
        self._core = self._compiled_tick() if compiled_tick else None
        self._core_out = None  # the core's last output (commands, signals)

    # ------------------------------------------------------------------------------ protocol
    @property
    def backend(self) -> str:
        """Where the controller runs (recorded in a run's metadata): ``"compiled"`` when the whole
        tick runs in the compiled core (``RunningControllerCore``); else the backend of its
        compiled kernels (eq. (4)'s stance terms, the estimator, the SEA torque loop, the swing PD):
        ``"kernels"`` when all of them run in the compiled core (the rest of the tick in Python),
        ``"python"`` when all run from Python, else ``"mixed"`` (``$ATRIAS_CONTROL_BACKEND``)."""
        if self._core is not None:
            return "compiled"
        kinds = {self.estimator.backend, self.sea.backend, self.swing_pd.backend}
        if self.stance._kernels is not None:
            kinds |= {k.backend for k in self.stance._kernels.values()}
        kind = kinds.pop() if len(kinds) == 1 else "mixed"
        return "kernels" if kind == "compiled" else kind

    def compiled_tick_support(self) -> str | None:
        """Why this configuration cannot run its whole tick in the compiled core (None: it can):
        the core supports modes ``run`` and ``hop``, SEA actuators, the ``kkt`` distribution, eq. (4)
        from the full model and a :class:`~atrias_pin.smm.PolynomialPolicy`, with every compiled
        kernel in use and numpy's arctan2 loop found (see :func:`_numpy_atan2_loop`)."""
        from ..smm.policies import PolynomialPolicy

        p = self.params
        if self.mode not in ("run", "hop"):
            return f"mode {self.mode!r}"
        if self.actuators != "sea":
            return f"actuators {self.actuators!r}"
        if p.distribution.solver != "kkt":
            return f"distribution solver {p.distribution.solver!r}"
        if p.stance.dynamics != "full" or self.stance._kernels is None:
            return f"stance dynamics {p.stance.dynamics!r}"
        if type(self.policy) is not PolynomialPolicy or self.policy._scalar_coefficients() is None:
            return f"policy {type(self.policy).__name__}"
        if any(k._core is None for k in self.stance._kernels.values()):
            return "stance kernels in Python"
        if self.estimator._step_core is None or self.estimator.load_observer is not None:
            return "estimator tick in Python"
        if self.sea._core is None or self.swing_pd._core is None:
            return "SEA loop or swing PD in Python"
        if _numpy_atan2_loop() == (0, 0):
            # libm's atan2 would part from the reference by round-off amplified to ~1e-4 N m
            return "numpy's arctan2 loop not found (the core would not match the Python tick)"
        return None

    def _compiled_tick(self):
        """The compiled core's RunningControllerCore for this controller, or None."""
        from ._compiled import compiled_control_class

        if self.compiled_tick_support() is not None:
            return None
        cls = compiled_control_class("RunningControllerCore")
        if cls is None:
            return None
        p, robot = self.params, self.robot
        st, sp, sw, en, hop, lat = p.start, p.stance, p.swing, p.energy, p.hop, p.lateral
        alo, ahi, flo, fhi, blo, bhi = (math.radians(x) for x in (*sw.leg_angle_deg, *sw.front_deg,
                                                                   *sw.back_deg))
        pc, dpc = self.policy._scalar_coefficients()
        est = self.estimator
        config = dict(
            mode_run=self.mode == "run", start_running=self.start == "running",
            first_primary=SIDES.index(self.first_primary),
            running_velocity_boom=st.running_speed / robot.travel_radius, boom_yaw_ch=_CH["boom_yaw"],
            motor_ch=[int(i) for i in est.motor_ch], segment_ch=[int(i) for i in est.segment_ch],
            f_touchdown=self.contacts["left"].f_touchdown, f_loaded=self.contacts["left"].f_loaded,
            max_leg_length=p.contact.max_leg_length, escape_time=p.contact.escape_time,
            min_stance_time=p.contact.min_stance_time,
            mass=self.energy.mass, gravity=self.energy.gravity, target_energy=en.target_energy,
            hop_energy=self.hop_energy, integral_gain=en.integral_gain, integral_limit=en.integral_limit,
            height_takeoff_foot=en.height_reference == "takeoff_foot",
            running_speed=st.running_speed, acceleration=st.acceleration, hop_time=st.hop_time,
            speed_tolerance=st.speed_tolerance, running_apex_height=st.running_apex_height,
            switch_strides=int(st.switch_strides), start_energy_system=st.energy == "system",
            hop_apex_height=hop.apex_height, hop_desired_speed=hop.desired_speed,
            placement_gain=hop.placement_gain,
            k0=sp.stiffness, k_lo=sp.stiffness_bounds[0], k_hi=sp.stiffness_bounds[1],
            energy_gain=sp.energy_gain, energy_sign=1.0 if sp.energy_sign == "adds" else -1.0,
            rest_length=sp.rest_length, trunk_kp=sp.trunk_kp, trunk_target=sp.trunk_target,
            trunk_kd=sp.trunk_kd, trunk_inertia=sp.trunk_inertia,
            rotation_limit=self.stance._rotation_limit, friction_angle=sp.friction_angle,
            boom_compensation=bool(sp.boom_compensation), impact_rest_length=sp.impact_rest_length,
            hip_weight=p.distribution.hip_weight,
            leg_force_weight=p.distribution.leg_force_weight, torque_limit=self.torque_limit,
            feedforward_desired=p.sea.stance_feedforward == "desired",
            L_lo=sw.leg_length_limits[0], L_hi=sw.leg_length_limits[1], phi_lo=alo, phi_hi=ahi,
            f_lo=flo, f_hi=fhi, b_lo=blo, b_hi=bhi, mirror=("trunk", "vertical", "code").index(sw.mirror),
            retraction_paper=sw.retraction == "paper", retracted_length=sw.retracted_length,
            retraction_lo=sw.retraction_limits[0], retraction_hi=sw.retraction_limits[1],
            retraction_delta=sw.retraction_delta, prepare_length=sw.prepare_length,
            prepare_time=sw.prepare_time, min_time_to_apex=sw.min_time_to_apex,
            prepare_follow=sw.prepare_follow == "stance_leg", prepare_clearance=sw.prepare_clearance,
            prepare_max_length=sw.prepare_max_length,
            feedback_segment=sw.feedback == "segment", primary_filter=self.primary_filter._coef,
            lat_kp=lat.kp, lat_kd=lat.kd, lat_max=lat.max_torque, lat_target=self._lateral_target,
            lateral_ch=[ch for _, ch in self._lateral_ch], ls=self.ls, foot_radius=self.foot_radius,
            policy_p=list(pc), policy_dp=list(dpc), switch_time=self.policy.switch_time,
            final_angle=self.policy.final_angle)
        config["atan2_loop"], config["atan2_data"] = _numpy_atan2_loop()
        k = self.stance._kernels
        return cls(config, est._step_core, k["left"]._core, k["right"]._core, self.sea._core,
                   self.swing_pd._core)

    # ------------------------------------------------------------------------------ compiled tick
    def _reset_compiled(self, measurement: Measurement) -> None:
        core = self._core
        core.reset(float(measurement.time), _positions(measurement))
        for name in _CORE_ATTRIBUTES:  # read from the core from here on (__getattr__)
            self.__dict__.pop(name, None)
        self.contacts = {s: _CoreContact(core, n, self.params.contact, s) for n, s in enumerate(SIDES)}

    def _step_compiled(self, measurement: Measurement) -> Command:
        out = np.empty(_CORE_OUT)
        self._core.step(float(measurement.time), _positions(measurement), out)
        self._core_out = out
        return Command(out[:6])

    def __getattr__(self, name: str):
        # the attributes the compiled tick keeps in its core (only reached when not in __dict__)
        core = self.__dict__.get("_core")
        if core is None or name not in _CORE_ATTRIBUTES or not core.started:
            raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")
        if name == "events":
            codes = core.events()
            if codes == (-1, -1):
                return []
            t = float(self._core_out[6]) if self._core_out is not None else float("nan")
            return [ContactEvent(_EVENT_KINDS[c], t, s) for c, s in zip(codes, SIDES) if c >= 0]
        if name == "last_stance":
            v = core.last_stance()
            if v is None:
                return None
            a = np.array(v)
            return StanceOutput(a[0:2], v[2], a[3:5], v[5], v[6], v[7], v[8], a[9:11], a[11:13], a[13:15],
                                bool(v[15]), a[16:18])
        if name == "primary":
            return SIDES[core.primary]
        st = core.state()
        if name == "energy":
            e = TakeoffEnergy(self.__dict__["_energy_mass"], self.__dict__["_energy_gravity"])
            e.energy, e.takeoff_time, e.apex_time = st[5], st[6], st[7]
            e.takeoff_velocity, e.takeoff_height = (st[8], st[9]), st[10]
            return e
        if name == "stage":
            return _STAGES[int(st[1])]
        if name in ("strides_at_speed",):
            return int(st[13])
        return st[_STATE_INDEX[name]]

    def reset(self, measurement: Measurement) -> None:
        if self._core is not None:
            return self._reset_compiled(measurement)
        t = measurement.time
        if self.start == "running":
            # told: at the policy's apex, moving at its speed (the boom turning, the rest still)
            vel = np.zeros(len(ENCODER_CHANNELS))
            vel[_CH["boom_yaw"]] = self.params.start.running_speed / self.robot.travel_radius
            e = self.estimator.reset(measurement, vel)
        else:
            e = self.estimator.reset(measurement)
        self.primary = self.first_primary
        for s in SIDES:
            fy = e.legs[s].grf_filtered[1]
            c = self.contacts[s]
            phase = (ContactPhase.LOCKED if fy > c.f_loaded else
                     ContactPhase.TOUCHDOWN if fy > c.f_touchdown else ContactPhase.FLIGHT)
            c.reset(phase, t)
        self.energy = TakeoffEnergy(self.energy.mass, self.energy.gravity)
        # "run" from standing starts hopping (stage "hop"), speeds up ("accelerate") and hands over to
        # the policy ("run"); from a flying start it runs at once
        self.stage = ("hop" if self.start == "rest" else "run") if self.mode == "run" else self.mode
        self.start_time = float(t)
        self.accelerate_from = float("nan")
        self.strides_at_speed = 0
        self._last_takeoff_speed = 0.0
        self.target_energy = self._stage_energy(t) if self.mode == "run" else self.hop_energy
        self.apex_time = float("nan")
        self.energy_offset = 0.0
        self._stance_ticks = self._stiffness_saturated = 0
        self._rebounds = 0
        self.rest_length = self.params.stance.rest_length  # eq. (1)'s l0 this stance (_impact_rest_length)
        self.last_stance_duration = 0.2
        self.plans: dict[str, CubicTrajectory | None] = {s: None for s in SIDES}
        self.prepare_plan: CubicTrajectory | None = None
        self.primary_filter.reset(e.legs[self.primary].leg_angle)
        self.sea.reset(e.spring_torques, e.spring_torques)
        self.swing_pd.reset()
        self.events = []
        if self.standing is not None:
            self.standing.reset(measurement)
        if self.start == "running":
            self.energy.sample(t, float(e.com_velocity[0]), 0.0, float(e.com[1]))
            self.apex_time = float(t)
            return
        for s in SIDES:  # a leg starting in the air plans its way to the apex configuration
            if not self.contacts[s].in_stance:
                self._plan_to_apex(s, e, t)

    def step(self, measurement: Measurement) -> Command:
        if self._core is not None:
            return self._step_compiled(measurement)
        e = self.estimator.update(measurement)
        t = measurement.time
        sig = self._signals
        if self.mode == "stand":
            c = self.standing.step(measurement)
            tau = self._sea_command(c.torques[:4].copy(), e, np.ones(4, dtype=bool))
            return Command(np.concatenate([tau, c.torques[4:]]))
        self.events = []
        for s in SIDES:
            leg = e.legs[s]
            self.contacts[s].update(t, leg.grf_filtered[1], leg.leg_length, leg.leg_length_rate)
            self.events += self.contacts[s].events
        prim, sec = self.primary, _other(self.primary)
        cp = self.contacts[prim]
        for ev in cp.events:
            if ev.kind == "touchdown":
                self._touchdown_time = t
                self._stance_ticks = self._stiffness_saturated = 0
                self._rebounds = 0
                self.rest_length = self.params.stance.rest_length
            if ev.kind == "rebound":
                # a second rebound without a take-off: the leg bobs on the ground, short of the
                # energy to leave it; keep integrating the energy offset (no take-off will)
                self._rebounds += 1
                if self._rebounds > 1 and math.isfinite(self.energy.energy):
                    self._integrate_energy_offset()
            if ev.kind == "takeoff" and t - getattr(self, "_touchdown_time", -1e9) \
                    < self.params.contact.min_stance_time:
                continue  # too short to be a stance (ringing springs): no switch, no energy sample
            if ev.kind == "takeoff":  # the primary leaves stance: sample E, predict apex, switch roles
                vx, vy = e.com_velocity_average
                ground = e.legs[prim].foot_contact[1] if self.params.energy.height_reference == "takeoff_foot" else 0.0
                self.energy.sample(t, float(vx), float(vy), float(e.com[1] - ground))
                self._integrate_energy_offset()
                self.apex_time = self.energy.apex_time
                td = getattr(self, "_touchdown_time", None)
                if td is not None:
                    self.last_stance_duration = max(t - td, 0.05)
                self._advance_stage(t, float(vx))
                self.primary = prim = sec
                sec = _other(prim)
                self._plan_to_apex(prim, e, t)
                self.primary_filter.reset(e.legs[prim].leg_angle)
        if not self.contacts[prim].in_stance and self.contacts[sec].in_stance \
                and self.contacts[sec].phase is not ContactPhase.TOUCHDOWN:
            self.primary = prim = sec  # the secondary carries the robot: it is the stance leg
            sec = _other(prim)
        if self.mode == "run" and self.stage != "run":
            self.target_energy = self._stage_energy(t)
        # --- energy error: take-off energy (or, before the first take-off, the current one)
        E = self.energy.energy
        if not math.isfinite(E):
            E = self.energy.energy_of(float(e.com_velocity_average[0]), float(e.com_velocity_average[1]),
                                      float(e.com[1]))
        dE = self.target_energy - E + self.energy_offset
        tau = [0.0, 0.0, 0.0, 0.0]
        stance_mask = [False, False, False, False]
        swing_targets = [[0.0] * 4, [0.0] * 4, [0.0] * 4]
        swing_mask = [False, False, False, False]
        alpha_star = float("nan")
        out = None
        load_acc = None  # the stance SEAs' load accelerations (Fig. 5 feed-forward)
        # --- primary leg
        prim_stance = self.contacts[prim].in_stance
        if prim_stance:
            out = self.stance.step(e, prim, dE, self._impact_rest_length(e, prim))
            self.last_stance = out
            sp = self.params.stance
            lo, hi = sp.stiffness_bounds
            k0 = sp.stiffness
            self._stance_ticks += 1
            self._stiffness_saturated += out.stiffness <= lo * k0 * (1 + 1e-9) or out.stiffness >= hi * k0 * (1 - 1e-9)
            i, j = _SEA[prim]
            tau[i], tau[j] = out.tau.tolist()
            stance_mask[i] = stance_mask[j] = True
            if self.params.sea.stance_feedforward == "desired":  # Fig. 5: the rotors follow their segments
                load_acc = [0.0, 0.0, 0.0, 0.0]
                load_acc[i], load_acc[j] = out.segment_accelerations.tolist()
            self.prepare_plan = self.prepare_plan or self._plan_prepare(sec, e, t)
        else:
            self.prepare_plan = None
            L, phi, alpha_star = self._primary_swing_targets(prim, e, t)
            self._set_targets(swing_targets, swing_mask, prim, L, phi)
        # --- secondary leg
        if prim_stance and self.prepare_plan is not None:
            (L, phi), (Ld, phid), (Ldd, phidd) = self.prepare_plan.floats(t)
            sw = self.params.swing
            if sw.prepare_follow == "stance_leg" and self.stage == "run":
                # at least the stance leg's length minus the clearance (up to the maximum)
                pl = e.legs[prim]
                follow = min(pl.leg_length - sw.prepare_clearance, sw.prepare_max_length)
                if follow > L:
                    L, Ld, Ldd = follow, (pl.leg_length_rate if follow < sw.prepare_max_length else 0.0), 0.0
            self._set_targets(swing_targets, swing_mask, sec, (L, Ld, Ldd), (phi, phid, phidd))
        else:
            pl = e.legs[prim]
            sw = self.params.swing
            phi_p = self.primary_filter(pl.leg_angle)
            phi_s = mirror_leg_angle(phi_p, e.torso_pitch, sw.mirror)
            Ls = secondary_leg_length(pl.leg_length, sw)
            rate = -pl.leg_angle_rate if sw.mirror == "trunk" else 0.0
            self._set_targets(swing_targets, swing_mask, sec, (Ls, 0.0, 0.0), (phi_s, rate, 0.0))
        # --- actuators
        pos, vel = e.positions, e.velocities
        # ideal torque sources drive the segments: no motor encoders to follow
        fb = self.estimator.segment_ch if (self.params.swing.feedback == "segment" or self.actuators == "ideal") \
            else self.estimator.motor_ch
        st = np.array(swing_targets)
        u_swing = self.swing_pd.step(st[0], st[1], st[2], pos[fb], vel[fb], np.array(swing_mask))
        tau_a = np.array(tau)
        u_stance = self._sea_command(tau_a, e, np.array(stance_mask), load_acc)
        us, uw = u_stance.tolist(), u_swing.tolist()
        cmd4 = [us[n] if stance_mask[n] else uw[n] for n in range(4)]
        lat = self.params.lateral
        target = self._lateral_target
        pos_l, vel_l = pos.tolist(), vel.tolist()
        cmd_l = cmd4 + [0.0, 0.0]
        for k, ch in self._lateral_ch:
            u = lat.kp * (target - pos_l[ch]) - lat.kd * vel_l[ch]
            cmd_l[k] = min(max(u, -lat.max_torque), lat.max_torque)
        cmd = np.array(cmd_l)
        if self.estimator.applied_torques is not None:
            self.estimator.applied_torques[:] = cmd[:4]
        # --- signals
        sig["time"] = t
        sig["energy"] = E
        sig["energy_error"] = dE
        sig["energy_offset"] = self.energy_offset
        sig["target_energy"] = self.target_energy
        sig["stage"] = float(("stand", "hop", "accelerate", "run").index(self.stage))
        sig["apex_time"] = self.apex_time
        sig["alpha_star"] = alpha_star
        pl = e.legs[prim]
        com, foot = e.com.tolist(), pl.foot_contact.tolist()
        sig["alpha"] = math.atan2(com[1] - foot[1], -(com[0] - foot[0]))
        sig["primary"] = 0.0 if prim == "left" else 1.0
        if out is not None:
            sig["stiffness"] = out.stiffness
            sig["pitch_acceleration_target"] = out.pitch_acceleration
            sig["rotation"] = out.rotation
            sig["saturated"] = float(out.saturated)
            sig["grf_target.x"], sig["grf_target.y"] = out.grf_target.tolist()
        else:
            sig["stiffness"] = sig["pitch_acceleration_target"] = sig["rotation"] = float("nan")
            sig["saturated"] = 0.0
            sig["grf_target.x"] = sig["grf_target.y"] = 0.0
        for s, k_phase, k_role, k_gx, k_gy, k_len in self._side_keys:
            leg = e.legs[s]
            sig[k_phase] = float(PHASE_CODES[self.contacts[s].phase])
            sig[k_role] = 1.0 if s == prim else 0.0
            sig[k_gx], sig[k_gy] = leg.grf_filtered.tolist()
            sig[k_len] = leg.leg_length
        meas = e.spring_torques.tolist()
        for n, (k_star, k_meas) in enumerate(self._actuator_keys):
            sig[k_star] = tau[n] if stance_mask[n] else float("nan")
            sig[k_meas] = meas[n]
        return Command(cmd)

    def signals(self) -> dict[str, float]:
        if self._core is not None:
            out = self._core_out
            return {} if out is None else dict(zip(_SIGNAL_NAMES, out[6:].tolist()))
        return dict(self._signals)

    # ------------------------------------------------------------------------------ helpers
    def _impact_rest_length(self, e, prim: str) -> float:
        """Eq. (1)'s rest length this tick (``control.stance.impact_rest_length``): while running
        (stage ``run``; the hop keeps eq. (1) as printed), raised from the touchdown to the rebound
        so that the virtual spring asks at least the estimated leg force, l_v + |F_est| / k0, at
        most l0 + impact_rest_length; held to the next touchdown."""
        sp = self.params.stance
        cap = sp.impact_rest_length
        if cap > 0.0 and self.stage == "run" and self.contacts[prim].phase in (ContactPhase.TOUCHDOWN,
                                                                              ContactPhase.LOCKED):
            leg = e.legs[prim]
            com, foot = e.com.tolist(), leg.foot_contact.tolist()
            gx, gy = leg.grf_filtered.tolist()
            want = math.hypot(com[0] - foot[0], com[1] - foot[1]) + math.hypot(gx, gy) / sp.stiffness
            self.rest_length = min(max(self.rest_length, want), sp.rest_length + cap)
        return self.rest_length

    def _sea_command(self, desired, e, mask, load_acceleration=None) -> np.ndarray:
        if self.actuators == "ideal":
            return np.clip(desired, -self.torque_limit, self.torque_limit)
        des = np.where(mask, desired, e.spring_torques)
        return self.sea.step(des, e.spring_torques, e.velocities[self.estimator.motor_ch],
                             load_acceleration=load_acceleration)

    def _set_targets(self, targets, mask, side, L, phi):
        """Write the side's segment targets (rows: angle, rate, acceleration) into ``targets`` (a
        3 x 4 array or three lists of 4) and set its entries of ``mask``."""
        (Lv, Ld, Ldd), (pv, pd, pdd) = L, phi
        Lv, pv = float(Lv), float(pv)
        Lc, pc, _, _ = apply_leg_limits(Lv, pv, self.params.swing, self.ls)
        if Lc != Lv:  # held at a limit: no rate or acceleration into it
            Ld = Ldd = 0.0
        if pc != pv:
            pd = pdd = 0.0
        (tf, tfd, tfdd), (tb, tbd, tbdd) = segment_trajectory(Lc, float(Ld), float(Ldd), pc, float(pd),
                                                              float(pdd), self.ls)
        i, j = _SEA[side]
        targets[0][i], targets[1][i], targets[2][i] = tf, tfd, tfdd
        targets[0][j], targets[1][j], targets[2][j] = tb, tbd, tbdd
        mask[i] = mask[j] = True

    def _alpha(self, t_policy: float):
        """alpha*, its rate and acceleration at ``t_policy`` s after apex (hop: Raibert placement)."""
        if self.stage != "run":
            e = self.estimator.estimate
            hop = self.params.hop
            v = float(e.com_velocity_average[0])
            x_foot = v * self.last_stance_duration / 2.0 + hop.placement_gain * (v - self._desired_speed(
                float(e.time)))
            l0 = self.params.stance.rest_length
            return math.acos(min(max(x_foot / l0, -0.9), 0.9)), 0.0, 0.0
        t = max(t_policy, 0.0)
        a = float(self.policy(t))
        rate = getattr(self.policy, "rate", None)
        if rate is None:
            h = 1e-4
            ad = (float(self.policy(t + h)) - float(self.policy(max(t - h, 0.0)))) / (h + min(h, t))
            return a, ad, 0.0
        ad = float(rate(t))
        h = 1e-4
        add = (float(rate(t + h)) - float(rate(max(t - h, 0.0)))) / (h + min(h, t))
        return a, ad, add

    def _integrate_energy_offset(self) -> None:
        """E_ff += gain x (E_sys - E) with the last take-off energy E, weighted by the share of the
        stance in which eq. (2)'s stiffness was not at its bounds (anti-windup), within +-limit."""
        ep = self.params.energy
        free = 1.0 - self._stiffness_saturated / max(self._stance_ticks, 1)
        self.energy_offset = min(max(self.energy_offset + ep.integral_gain * free
                                     * (self.target_energy - self.energy.energy),
                                     -ep.integral_limit), ep.integral_limit)

    # ------------------------------------------------------------------------------ stages of "run"
    def _desired_speed(self, t: float) -> float:
        """The hopping's desired forward speed (m/s): 0 while hopping in place, then a ramp."""
        if self.stage == "hop" or self.mode == "hop":
            return self.params.hop.desired_speed
        st = self.params.start
        return min(st.running_speed, st.acceleration * max(t - self.accelerate_from, 0.0))

    def _stage_energy(self, t: float) -> float:
        """The energy target (J) while starting: m (g y + v^2/2) from the hop's apex at rest to the
        policy's apex and speed, then E_sys."""
        if self.stage == "run" or self.params.start.energy == "system":
            return self.params.energy.target_energy
        st, m, g = self.params.start, self.energy.mass, self.energy.gravity
        v = self._desired_speed(t)
        share = v / st.running_speed if st.running_speed > 0 else 1.0
        y = self.params.hop.apex_height + share * (st.running_apex_height - self.params.hop.apex_height)
        return m * (g * y + 0.5 * v * v)

    def _advance_stage(self, t: float, speed: float) -> None:
        """At the primary's take-off: hop -> accelerate after ``hop_time``; accelerate -> run after
        ``switch_strides`` strides near the running speed (the mean of two take-off speeds)."""
        st = self.params.start
        if self.stage == "hop" and self.mode == "run" and t - self.start_time >= st.hop_time:
            self.stage, self.accelerate_from = "accelerate", t
        elif self.stage == "accelerate":
            # the two legs push differently on the boom (their levers): judge the mean of the last
            # two strides' take-off speeds
            mean = 0.5 * (speed + self._last_takeoff_speed)
            at_speed = (self._desired_speed(t) >= st.running_speed
                        and abs(mean - st.running_speed) <= st.speed_tolerance)
            self.strides_at_speed = self.strides_at_speed + 1 if at_speed else 0
            if self.strides_at_speed >= st.switch_strides:
                self.stage = "run"
        self._last_takeoff_speed = speed

    def _leg_rates(self, side, e, a, ad, add):
        """(L*, phi*) with rates for alpha* on ``side``: the contact point on the virtual leg from
        the model's COM (its measured offset from the hip), see swing.virtual_leg_targets."""
        return alpha_leg_rates(a, ad, add, e.torso_pitch, self.params.swing, self.params.stance.rest_length,
                               com_offset=e.legs[side].com_offset, foot_radius=self.foot_radius,
                               lever=e.legs[side].lever if self.params.stance.boom_compensation else 1.0)

    def _apex_target(self, side, e):
        a, ad, add = self._alpha(0.0)
        (L, Ld, _), (phi, phid, _) = self._leg_rates(side, e, a, ad, add)
        return a, L, Ld, phi, phid

    def _plan_to_apex(self, side, e, t):
        leg = e.legs[side]
        _, L, Ld, phi, phid = self._apex_target(side, e)
        ta = self.apex_time - t if math.isfinite(self.apex_time) else 0.2
        ta = max(ta, self.params.swing.min_time_to_apex)
        self.plans[side] = CubicTrajectory(t, ta, [leg.leg_length, leg.leg_angle],
                                           [leg.leg_length_rate, leg.leg_angle_rate], [L, phi], [Ld, phid])

    def _plan_prepare(self, side, e, t):
        leg = e.legs[side]
        _, _, _, phi, _ = self._apex_target(side, e)
        return CubicTrajectory(t, self.params.swing.prepare_time, [leg.leg_length, leg.leg_angle],
                               [leg.leg_length_rate, leg.leg_angle_rate],
                               [self._prepare_length(), phi], [0.0, 0.0])

    def _prepare_length(self) -> float:
        """The secondary's length while the primary is in stance: ``prepare_length`` when running;
        the retracted length while hopping (the legs near vertical: at 0.8 m its foot would reach
        the ground as the stance leg compresses)."""
        sw = self.params.swing
        return sw.prepare_length if self.stage == "run" else min(sw.prepare_length, sw.retracted_length)

    def _primary_swing_targets(self, side, e, t):
        """((L, Ld, Ldd), (phi, phid, phidd), alpha*) for the primary leg in swing."""
        plan = self.plans.get(side)
        before_apex = (not math.isfinite(self.apex_time)) or t < self.apex_time
        if before_apex and plan is not None and t < plan.start + plan.duration:
            (L, phi), (Ld, phid), (Ldd, phidd) = plan.floats(t)
            return (L, Ld, Ldd), (phi, phid, phidd), self._alpha(0.0)[0]
        tp = t - self.apex_time if math.isfinite(self.apex_time) else 0.0
        a, ad, add = self._alpha(tp)
        (L, Ld, Ldd), (phi, phid, phidd) = self._leg_rates(side, e, a, ad, add)
        return (L, Ld, Ldd), (phi, phid, phidd), a


__all__ = ["RunningController", "MODES"]
