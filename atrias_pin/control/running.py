"""The paper's running controller (sections II-III): the Python tick, composed from the blocks of
:mod:`atrias_pin.control` (estimation, the contact state machine per leg, leg roles, stance control
(eqs. 1-4 and the torque distribution), swing control (eqs. 6-8, cubics, mirroring), the SEA torque
loop (eq. 5) and the abduction PD). This tick is the reference; the compiled tick
(:mod:`~atrias_pin.control.compiled_tick`) ports it and is tested equal to it.

Roles (Fig. 1): the *primary* leg tracks the spring-mass model, the *secondary* leg is only in
swing. The roles switch when the primary leaves stance (its take-off event). At that event the
take-off energy E and the apex time are sampled (III-D2, III-D3) and the new primary plans a cubic
from its state to the apex configuration alpha*(0), arriving at the predicted apex; after the apex
it follows alpha*(t - t_apex). The secondary mirrors the primary (retracted) while both are in
swing, and moves to the apex configuration's leg angle (at ``prepare_length``, and while running at
least the stance leg's length minus ``prepare_clearance``, up to ``prepare_max_length``) while the
primary is in stance. A secondary that is loaded while the primary is in swing (it landed first)
becomes the primary: the paper does not say; this keeps the roles consistent with the contacts.

Modes: ``"run"`` (the paper's policy, E_sys target), ``"hop"`` (virtual-spring hopping, paper IV-B:
energy target m g y_hop at zero speed, Raibert placement, ``[control.hop]``), ``"stand"`` (the
:class:`~atrias_pin.control.StandingController`'s torques through the SEA loop). The stages of
``run`` from rest (hop, accelerate, run) and alpha*(t): :mod:`~atrias_pin.control.stages`.

Before the first take-off there is no take-off energy: E is the instantaneous estimate, so that the
energy regulation of eq. (2) can pump the robot from standing into its first flight.

Lateral (abduction) control: a PD to ``flight_angle_deg`` with CTRL-0315's gains, clamped to
``max_torque`` (its gravity compensation and stance feed-forward, whose sign convention we could not
map to ours, are left out).

Which tick runs (:attr:`RunningController.backend`): ``"compiled"`` when the configuration is
supported and the core built (then the state is read-only, see
:mod:`~atrias_pin.control.compiled_tick`); else the Python tick, with its compiled kernels
(``"kernels"``) or without them (``"python"``, ``$ATRIAS_CONTROL_BACKEND = python``).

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
from . import compiled_tick as _ct
from .contact import PHASE_CODES, ContactPhase, ContactStateMachine
from .estimation import LoadObserver, StateEstimator, TakeoffEnergy, flight_velocity, velocity_lag
from .filters import LowPass, MovingAverage
from .params import SEA_ACTUATOR_NAMES, ControlParams, ControllerConfigError, load_control_params
from .sea import SeaTorqueLoop
from .stages import (STAGES, advance_stage, desired_speed, hop_placement_angle, policy_angle,
                     polynomial_coefficients, stage_energy, stance_duration_estimate, stride_policy)
from .stance import StanceController
from .standing import StandingController
from .swing import (CubicTrajectory, SwingPD, alpha_leg_rates, apply_leg_limits, clearance_length, mirror_leg_angle,
                    secondary_leg_length, segment_trajectory, touchdown_match_offset)

MODES = ("stand", "hop", "run")
_CH = {n: i for i, n in enumerate(ENCODER_CHANNELS)}
_SEA = {"left": (0, 1), "right": (2, 3)}  # (front, back) indices in ACTUATORS
#: The configuration a RunningController fixes at construction (its blocks and the compiled tick
#: copy it), and its blocks (the compiled tick runs their kernels).
_FIXED = ("robot", "params", "mode", "actuators", "start", "first_primary", "torque_limit", "dt", "ls",
          "foot_radius", "hop_energy", "estimator", "stance", "sea", "swing_pd", "standing", "primary_filter")


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


def _fixed(name: str) -> property:
    def get(self):
        return self.__dict__["_" + name]

    def set_(self, value):
        if "_" + name in self.__dict__:
            raise ControllerConfigError(
                f"{name} = {value!r}: fixed at construction (the estimator, stance, SEA and swing "
                f"blocks and the compiled tick copied it); build a new RunningController(..., "
                f"{name}=...)")
        self.__dict__["_" + name] = value

    return property(get, set_, doc=f"``{name}`` (fixed at construction).")


class RunningController:
    """The paper's controller behind the :class:`~atrias_pin.interface.Controller` protocol.

    ``robot``: the model; ``params``: :class:`ControlParams` (default: the ``paper`` preset);
    ``mode``: ``"run"``, ``"hop"`` or ``"stand"``; ``policy``: alpha*(t) (default the paper's
    polynomial, :data:`atrias_pin.smm.PAPER_POLICY`; a callable, with ``rate`` and
    ``acceleration`` methods or not; it may be replaced between ticks); ``torque_limit`` (N m): the
    run's sagittal limit; ``actuators``: ``"sea"`` or ``"ideal"``; ``primary``: the side that starts
    as primary; ``start``: ``"rest"`` (standing or dropped: in mode ``run`` it hops, speeds up and
    then follows the policy, ``[control.start]``) or ``"running"`` (already running at the policy's
    apex: the policy from the first flight); ``compiled_tick``: run the whole tick in the compiled
    core when the core has it, the backend allows it (``$ATRIAS_CONTROL_BACKEND``) and the
    configuration is supported (else one :class:`~atrias_pin.control.compiled_tick.CompiledTickWarning`
    says what is not); False runs the Python tick (its compiled kernels still used), the
    executable reference. The configuration other than ``policy`` is fixed at construction.
    """

    name = "running"
    (robot, params, mode, actuators, start, first_primary, torque_limit, dt, ls, foot_radius, hop_energy,
     estimator, stance, sea, swing_pd, standing, primary_filter) = (_fixed(n) for n in _FIXED)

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
        lat = p.lateral
        lo, hi = (math.radians(x) for x in lat.target_limits_deg)
        self._lateral_target = min(max(math.radians(lat.flight_angle_deg), lo), hi)
        self._lateral_ch = tuple((k, _CH[f"{s}_hip_abduction"]) for k, s in ((4, "left"), (5, "right")))
        self._tick = None
        if compiled_tick:
            self._start_compiled_tick()

    def _start_compiled_tick(self) -> None:
        """Hand the tick to the compiled core when it can run this configuration (else warn once
        and keep the Python tick; silent when the kernels were asked to run in Python)."""
        if self.kernels_backend() == "python":
            return  # $ATRIAS_CONTROL_BACKEND = python: the Python tick was asked for
        reason = _ct.unsupported_reason(self) or _ct.kernels_missing(self)
        if reason is not None:
            _ct.warn_unsupported(reason)
            return
        tick = _ct.CompiledTick(self)
        for name in _ct.CORE_ATTRIBUTES:  # read from the core from here on
            self.__dict__.pop(name, None)
        self.__dict__["_tick"] = tick
        self.__class__ = _CompiledRunningController

    # ------------------------------------------------------------------------------ protocol
    @property
    def policy(self):
        """alpha*(t): replaceable between ticks (the compiled tick takes a PolynomialPolicy's
        coefficients; any other policy raises there)."""
        return self._policy

    @policy.setter
    def policy(self, policy) -> None:
        if not callable(policy):
            raise ControllerConfigError(f"policy = {policy!r}: must be callable (alpha*(t), rad)")
        tick = self.__dict__.get("_tick")
        if tick is not None:
            if polynomial_coefficients(policy) is None:
                raise _ct.CompiledTickStateError(
                    f"policy = {type(policy).__name__}: the compiled tick runs a PolynomialPolicy; build "
                    "RunningController(..., policy=..., compiled_tick=False) for this one")
            tick.set_policy(policy)
        self._policy = policy
        self._policy_coefficients = polynomial_coefficients(policy)
        # the alpha*(t) of this flight: the policy itself, or for a policy family
        # (atrias_pin.smm.DeadbeatFamily) the member of the apex predicted at the last take-off
        self._stride_policy = policy

    @property
    def backend(self) -> str:
        """Where the controller runs (recorded in a run's metadata): ``"compiled"`` when the whole
        tick runs in the compiled core (``RunningControllerCore``); else the backend of its
        compiled kernels (:meth:`kernels_backend`)."""
        if self.__dict__.get("_tick") is not None:
            return "compiled"
        return self.kernels_backend()

    def kernels_backend(self) -> str:
        """The backend of the controller's kernels (eq. (4)'s stance terms, the estimator, the SEA
        torque loop, the swing PD): ``"kernels"`` when all of them run in the compiled core,
        ``"python"`` when all run from Python, else ``"mixed"`` (``$ATRIAS_CONTROL_BACKEND``)."""
        kinds = {self.estimator.backend, self.sea.backend, self.swing_pd.backend}
        if self.stance._kernels is not None:
            kinds |= {k.backend for k in self.stance._kernels.values()}
        kind = kinds.pop() if len(kinds) == 1 else "mixed"
        return "kernels" if kind == "compiled" else kind

    def compiled_tick_support(self) -> str | None:
        """Why this configuration cannot run its whole tick in the compiled core (None: it can);
        see :mod:`~atrias_pin.control.compiled_tick`."""
        return _ct.unsupported_reason(self) or _ct.kernels_missing(self)

    # ------------------------------------------------------------------------------ the Python tick
    def reset(self, measurement: Measurement) -> None:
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
        self.energy_offset = self.params.energy.initial_offset
        self._flight_sample_at = None  # energy.takeoff_sample "flight": when to re-take the take-off state
        self._pending_free = 1.0
        self._landing_ground = None  # energy.landing_reference: the stance foot's ground (None: off)
        self._energy_ground = 0.0
        self._stance_ticks = self._stiffness_saturated = 0
        self._rebounds = 0
        self.rest_length = self.params.stance.rest_length  # eq. (1)'s l0 this stance (_impact_rest_length)
        self.last_stance_duration = 0.2
        self._stance_durations = [0.2]  # the last hop.stance_average stances
        self._neutral_stance_time = 0.2  # their mean: T_s of the hop's neutral point
        self.last_stride_duration = None  # the primary's last take-off to take-off (hop.deadbeat_share)
        self._last_takeoff_time = None
        self.plans: dict[str, CubicTrajectory | None] = {s: None for s in SIDES}
        self.prepare_plan: CubicTrajectory | None = None
        self.primary_filter.reset(e.legs[self.primary].leg_angle)
        self.sea.reset(e.spring_torques, e.spring_torques)
        self._stance_entry = {s: None for s in SIDES}  # stance_entry_ramp: when each leg entered stance
        self._height_average = None  # energy.height_sample "average": the COM height's moving average
        if self.params.energy.height_sample == "average":
            f = self.params.filters
            self._height_average = MovingAverage(max(1, int(round(f.com_average_s / self.params.timing.control_dt))))
            self._height_average.reset(float(e.com[1]))
            self._height_now = float(e.com[1])
        self.swing_pd.reset()
        self.events = []
        if self.standing is not None:
            self.standing.reset(measurement)
        self._stride_policy = self.policy
        # the ground of the last take-off (clearance_rule "ground"): before one, the lower foot's
        self._takeoff_ground = min(float(e.legs[s].foot_contact[1]) for s in SIDES)
        self._takeoff_seen = False  # swing.touchdown_rate_match acts after the first take-off
        self._td_offset = (0.0, 0.0)  # swing.touchdown_rate_match's offset and rate (signals)
        if self.start == "running":
            self.energy.sample(t, float(e.com_velocity[0]), 0.0, float(e.com[1]))
            self.apex_time = float(t)
            self._stride_policy = stride_policy(self.policy, float(e.com[1]), float(e.com_velocity[0]),
                                               self.params.swing)
            return
        for s in SIDES:  # a leg starting in the air plans its way to the apex configuration
            if not self.contacts[s].in_stance:
                self._plan_to_apex(s, e, t)

    def step(self, measurement: Measurement) -> Command:
        e = self.estimator.update(measurement)
        t = measurement.time
        if self.mode == "stand":
            c = self.standing.step(measurement)
            tau = self._sea_command(c.torques[:4].copy(), e, np.ones(4, dtype=bool))
            return Command(np.concatenate([tau, c.torques[4:]]))
        if self._height_average is not None:
            self._height_now = float(self._height_average(float(e.com[1])))
        prim, sec = self._update_contacts_and_roles(e, t)
        if self._flight_sample_at is not None:
            c = self.contacts[prim]
            if c.in_stance and c.phase is not ContactPhase.TOUCHDOWN:  # loaded before the flight sample:
                self._flight_sample_at = None                          # keep the event's
                self._integrate_energy_offset(self._pending_free)
            elif t >= self._flight_sample_at - 1e-9:
                self._sample_in_flight(e, t, prim)
        if self.mode == "run" and self.stage != "run":
            self.target_energy = self._stage_energy(t)
        # --- energy error: take-off energy (or, before the first take-off, the current one)
        E = self.energy.energy
        if not math.isfinite(E):
            E = self.energy.energy_of(float(e.com_velocity_average[0]), float(e.com_velocity_average[1]),
                                      float(e.com[1]))
        if self._landing_ground is not None:  # energy.landing_reference: E over the landing ground
            E = E + self.energy.mass * self.energy.gravity * (self._energy_ground - self._landing_ground)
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
        self._secondary_targets(e, t, prim, sec, prim_stance, swing_targets, swing_mask)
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
        self._record_signals(e, t, prim, E, dE, alpha_star, out, tau, stance_mask)
        return Command(cmd)

    def signals(self) -> dict[str, float]:
        return dict(self._signals)

    # ------------------------------------------------------------------------------ roles (Fig. 1)
    def _update_contacts_and_roles(self, e, t: float):
        """The contact machines (Fig. 8) of both legs at this tick, then the primary's events: a
        touchdown restarts the stance's counters and eq. (1)'s rest length; a second rebound without
        a take-off integrates the energy offset; a take-off (not sooner than
        ``contact.min_stance_time`` after the touchdown) samples the take-off energy and apex time,
        advances the stage and hands the primary role to the other leg, which plans its swing to the
        apex. A loaded secondary under a primary in swing becomes the primary. Returns
        (primary, secondary)."""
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
                if self.params.energy.landing_reference and self.stage == "run":
                    self._landing_ground = float(e.legs[prim].foot_contact[1])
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
                self._takeoff_ground = float(e.legs[prim].foot_contact[1])
                self._takeoff_seen = True
                ground = e.legs[prim].foot_contact[1] if self.params.energy.height_reference == "takeoff_foot" else 0.0
                self._energy_ground = float(ground)
                self._landing_ground = None
                y = self._height_now if self._height_average is not None else float(e.com[1])
                self.energy.sample(t, float(vx), float(vy), float(y - ground))
                if self.params.energy.takeoff_sample == "flight":  # re-taken in the flight, then integrated
                    self._flight_sample_at = t + self.params.energy.flight_sample_delay
                    self._pending_free = self._free_share()
                else:
                    self._integrate_energy_offset()
                self.apex_time = self.energy.apex_time
                # a policy family: the member of the predicted apex above the take-off foot's ground
                apex = float(e.com[1] - e.legs[prim].foot_contact[1]) + max(float(vy), 0.0) ** 2 / (
                    2.0 * self.energy.gravity)
                self._stride_policy = stride_policy(self.policy, apex, float(vx), self.params.swing)
                td = getattr(self, "_touchdown_time", None)
                if td is not None:
                    self.last_stance_duration = max(t - td, 0.05)
                    n = self.params.hop.stance_average
                    self._stance_durations = (self._stance_durations + [self.last_stance_duration])[-n:]
                    self._neutral_stance_time = stance_duration_estimate(self._stance_durations, n)
                if self._last_takeoff_time is not None:
                    self.last_stride_duration = t - self._last_takeoff_time
                self._last_takeoff_time = t
                self._advance_stage(t, float(vx))
                self.primary = prim = sec
                sec = _other(prim)
                self._plan_to_apex(prim, e, t)
                self.primary_filter.reset(e.legs[prim].leg_angle)
        if not self.contacts[prim].in_stance and self.contacts[sec].in_stance \
                and self.contacts[sec].phase is not ContactPhase.TOUCHDOWN:
            self.primary = prim = sec  # the secondary carries the robot: it is the stance leg
            sec = _other(prim)
        return prim, sec

    def _secondary_targets(self, e, t: float, prim: str, sec: str, prim_stance: bool, targets, mask) -> None:
        """The secondary's swing targets: while the primary is in stance the prepare plan towards the
        apex configuration's angle (while running at least the stance leg's length minus the
        clearance, up to the maximum); else the mirror of the primary, retracted."""
        if prim_stance and self.prepare_plan is not None:
            (L, phi), (Ld, phid), (Ldd, phidd) = (x.tolist() for x in self.prepare_plan(t))
            sw = self.params.swing
            if sw.prepare_follow == "stance_leg" and self.stage == "run":
                # at least the stance leg's length minus the clearance (up to the maximum)
                pl = e.legs[prim]
                follow = min(pl.leg_length - sw.prepare_clearance, sw.prepare_max_length)
                if follow > L:
                    L, Ld, Ldd = follow, (pl.leg_length_rate if follow < sw.prepare_max_length else 0.0), 0.0
            L, Ld, Ldd = self._clearance_cap(e, sec, e.legs[prim].foot_contact[1], (L, Ld, Ldd), phi, phid)
            self._set_targets(targets, mask, sec, (L, Ld, Ldd), (phi, phid, phidd))
        else:
            pl = e.legs[prim]
            sw = self.params.swing
            phi_p = self.primary_filter(pl.leg_angle)
            phi_s = mirror_leg_angle(phi_p, e.torso_pitch, sw.mirror)
            Ls = secondary_leg_length(pl.leg_length, sw)
            rate = -pl.leg_angle_rate if sw.mirror == "trunk" else 0.0
            Ls3 = self._clearance_cap(e, sec, self._takeoff_ground, (Ls, 0.0, 0.0), phi_s, rate)
            self._set_targets(targets, mask, sec, Ls3, (phi_s, rate, 0.0))

    def _clearance_cap(self, e, side: str, ground: float, L3, phi: float, phid: float):
        """``clearance_rule = "ground"``: (L, Ld, Ldd) of ``side`` capped so that its foot at the
        target angle phi (relative to the trunk) stays ``foot_clearance`` above ``ground`` (m, world
        height; :func:`~atrias_pin.control.swing.clearance_length`); unchanged with ``"none"``."""
        sw = self.params.swing
        if sw.clearance_rule == "none":
            return L3
        hip = float(e.com[1]) - float(e.legs[side].com_offset[1])
        cap, cap_rate = clearance_length(hip - float(ground), phi + e.torso_pitch, sw.foot_clearance,
                                         float(e.com_velocity[1]), phid + e.torso_pitch_rate)
        return (cap, cap_rate, 0.0) if cap < L3[0] else L3

    def _record_signals(self, e, t: float, prim: str, E: float, dE: float, alpha_star: float, out,
                        tau, stance_mask) -> None:
        """This tick's signals (:meth:`signals`; the compiled tick's ``signal_names``, in order)."""
        sig = self._signals
        sig["time"] = t
        sig["energy"] = E
        sig["energy_error"] = dE
        sig["energy_offset"] = self.energy_offset
        sig["target_energy"] = self.target_energy
        sig["stage"] = float(STAGES.index(self.stage))
        sig["apex_time"] = self.apex_time
        sig["alpha_star"] = alpha_star
        if self.params.swing.touchdown_rate_match > 0.0:  # the rule's length offset and its rate
            sig["touchdown_offset"], sig["touchdown_offset_rate"] = self._td_offset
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
        for s in SIDES:
            leg = e.legs[s]
            sig[f"{s}.phase"] = float(PHASE_CODES[self.contacts[s].phase])
            sig[f"{s}.role"] = 1.0 if s == prim else 0.0
            sig[f"{s}.grf_est.x"], sig[f"{s}.grf_est.y"] = leg.grf_filtered.tolist()
            sig[f"{s}.leg_length"] = leg.leg_length
        meas = e.spring_torques.tolist()
        for n, a in enumerate(ACTUATORS[:4]):
            sig[f"{a}.tau_star"] = tau[n] if stance_mask[n] else float("nan")
            sig[f"{a}.tau_meas"] = meas[n]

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
        ramp = self.params.sea.stance_entry_ramp
        if ramp > 0.0:  # a leg entering stance control: from the measured torque to tau* over the ramp
            t = float(e.time)
            for side, (i, j) in _SEA.items():
                if not mask[i]:
                    self._stance_entry[side] = None
                    continue
                if self._stance_entry.get(side) is None:
                    self._stance_entry[side] = t
                w = min((t - self._stance_entry[side]) / ramp, 1.0)
                if w < 1.0:
                    for n in (i, j):
                        des[n] = e.spring_torques[n] + w * (des[n] - e.spring_torques[n])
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
        """alpha*, its rate and acceleration at ``t_policy`` s after apex (stages.policy_angle; while
        hopping Raibert's placement, stages.hop_placement_angle)."""
        if self.stage != "run":
            e = self.estimator.estimate
            v = float(e.com_velocity_average[0])
            return hop_placement_angle(v, self._neutral_stance_time, self._desired_speed(float(e.time)),
                                       self.params, self.last_stride_duration, self.energy.gravity), 0.0, 0.0
        if self._stride_policy is not self.policy:  # a family's member (a spline): its own derivatives
            return policy_angle(self._stride_policy, t_policy)
        return policy_angle(self.policy, t_policy, self._policy_coefficients)

    def _sample_in_flight(self, e, t: float, prim: str) -> None:
        """``energy.takeoff_sample = "flight"``: ``flight_sample_delay`` after the take-off event the
        100 ms average holds flight only; with its lag removed by the ballistic flight
        (:func:`~atrias_pin.control.estimation.flight_velocity`) the take-off energy, the apex time,
        the family's member and the primary's plan to the apex are re-taken, and eq. (2)'s integral
        is updated with this energy."""
        self._flight_sample_at = None
        f = self.params.filters
        lag = velocity_lag(self.estimator.com_average.samples, self.dt, f.velocity_cutoff_hz, f.velocity_zeta)
        vx, vy = flight_velocity(e.com_velocity_average, lag, self.energy.gravity)
        y = float(e.com[1])
        self.energy.sample(t, vx, vy, y - self._energy_ground)
        self._integrate_energy_offset(self._pending_free)
        self.apex_time = self.energy.apex_time
        if self.stage != "run":
            return
        apex = y - self._takeoff_ground + max(vy, 0.0) ** 2 / (2.0 * self.energy.gravity)
        self._stride_policy = stride_policy(self.policy, apex, vx, self.params.swing)
        plan = self.plans.get(prim)
        follow = plan is not None and (t < plan.start + plan.duration if self.params.swing.plan_end == "policy"
                                       else t < self.apex_time)
        if follow:  # re-plan from where the plan is now
            p0, v0, _ = plan(t)
            ta, L, Ld, phi, phid = self._plan_end(prim, e, t)
            self.plans[prim] = CubicTrajectory(t, ta, p0, v0, [L, phi], [Ld, phid])

    def _free_share(self) -> float:
        """The share of this stance's ticks in which eq. (2)'s stiffness was not at its bounds."""
        return 1.0 - self._stiffness_saturated / max(self._stance_ticks, 1)

    def _integrate_energy_offset(self, free: float | None = None) -> None:
        """E_ff += gain x (E_sys - E) with the last take-off energy E, weighted by the share of the
        stance in which eq. (2)'s stiffness was not at its bounds (anti-windup; ``free``: that share
        kept from the take-off, default this stance's), within +-limit."""
        ep = self.params.energy
        free = self._free_share() if free is None else free
        self.energy_offset = min(max(self.energy_offset + ep.integral_gain * free
                                     * (self.target_energy - self.energy.energy),
                                     -ep.integral_limit), ep.integral_limit)

    # ------------------------------------------------------------------------------ stages of "run"
    def _desired_speed(self, t: float) -> float:
        return desired_speed(self.stage, self.mode, self.params, t, self.accelerate_from)

    def _stage_energy(self, t: float) -> float:
        return stage_energy(self.stage, self.mode, self.params, self.energy.mass, self.energy.gravity, t,
                            self.accelerate_from)

    def _advance_stage(self, t: float, speed: float) -> None:
        self.stage, self.accelerate_from, self.strides_at_speed = advance_stage(
            self.stage, self.mode, self.params, t, self.start_time, self.accelerate_from,
            self.strides_at_speed, speed, self._last_takeoff_speed)
        self._last_takeoff_speed = speed

    def _leg_rates(self, side, e, a, ad, add):
        """(L*, phi*) with rates for alpha* on ``side``: the contact point on the virtual leg from
        the model's COM (its measured offset from the hip), see swing.virtual_leg_targets."""
        sw = self.params.swing
        (L, phi) = alpha_leg_rates(a, ad, add, e.torso_pitch, sw, self.params.stance.rest_length,
                                   com_offset=e.legs[side].com_offset, foot_radius=self.foot_radius,
                                   lever=e.legs[side].lever if self.params.stance.boom_compensation else 1.0)
        if sw.target_pitch_rate == "measured":  # phi* = gamma* - theta: its rate has -thetadot too
            phi = (phi[0], phi[1] - float(e.torso_pitch_rate), phi[2])
        return L, phi

    def _apex_target(self, side, e):
        a, ad, add = self._alpha(0.0)
        (L, Ld, _), (phi, phid, _) = self._leg_rates(side, e, a, ad, add)
        return a, L, Ld, phi, phid

    def _plan_end(self, side, e, t):
        """(duration, L, Ld, phi, phid): where the primary's cubic from take-off ends. ``swing.plan_end``
        "apex" (the paper): the apex configuration alpha*(0) with its rates, at the predicted apex
        but not sooner than ``min_time_to_apex``; "policy" (ours): the same time, on alpha*(t) itself
        at that time after the apex (its angle and rates), so that a plan ending after the apex
        joins the policy where it is instead of the policy's target jumping to it at the apex."""
        sw = self.params.swing
        ta = self.apex_time - t if math.isfinite(self.apex_time) else 0.2
        ta = max(ta, sw.min_time_to_apex)
        if sw.plan_end == "policy" and math.isfinite(self.apex_time):
            a, ad, add = self._alpha(max(t + ta - self.apex_time, 0.0))
            (L, Ld, _), (phi, phid, _) = self._leg_rates(side, e, a, ad, add)
            return ta, L, Ld, phi, phid
        _, L, Ld, phi, phid = self._apex_target(side, e)
        return ta, L, Ld, phi, phid

    def _plan_to_apex(self, side, e, t):
        leg = e.legs[side]
        ta, L, Ld, phi, phid = self._plan_end(side, e, t)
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
        """((L, Ld, Ldd), (phi, phid, phidd), alpha*) for the primary leg in swing, with
        ``swing.touchdown_rate_match``'s length offset (swing.touchdown_match_offset) when set."""
        L, phi, a = self._primary_swing_targets_base(side, e, t)
        sw = self.params.swing
        self._td_offset = (0.0, 0.0)
        if sw.touchdown_rate_match > 0.0 and self.stage == "run" and self._takeoff_seen:
            leg = e.legs[side]
            rel = np.asarray(e.com, dtype=float) - np.asarray(leg.foot_contact, dtype=float)
            n = float(np.hypot(rel[0], rel[1]))
            vel = np.asarray(e.com_velocity, dtype=float)
            ldot = float(vel[0] * rel[0] + vel[1] * rel[1]) / n if n > 0 else 0.0
            off, offd, offdd = touchdown_match_offset(float(leg.foot_contact[1]) - self._takeoff_ground,
                                                      float(vel[1]), ldot, sw.touchdown_rate_match,
                                                      sw.touchdown_match_time, self.energy.gravity,
                                                      floor=sw.touchdown_match_floor)
            self._td_offset = (off, offd)
            if off != 0.0 or offd != 0.0:  # on the limited length (the offset is never > 0)
                hi = sw.leg_length_limits[1]
                L0, L1, L2 = (float(x) for x in L)
                if L0 > hi:
                    L0, L1, L2 = hi, 0.0, 0.0
                L = (L0 + off, L1 + offd, L2 + offdd)
        return L, phi, a

    def _primary_swing_targets_base(self, side, e, t):
        """((L, Ld, Ldd), (phi, phid, phidd), alpha*) for the primary leg in swing."""
        plan = self.plans.get(side)
        before_apex = (not math.isfinite(self.apex_time)) or t < self.apex_time
        if self.params.swing.plan_end == "policy":
            before_apex = True  # the plan ends on the policy: followed to its end
        if before_apex and plan is not None and t < plan.start + plan.duration:
            (L, phi), (Ld, phid), (Ldd, phidd) = (x.tolist() for x in plan(t))
            return (L, Ld, Ldd), (phi, phid, phidd), self._alpha(0.0)[0]
        tp = t - self.apex_time if math.isfinite(self.apex_time) else 0.0
        a, ad, add = self._alpha(tp)
        (L, Ld, Ldd), (phi, phid, phidd) = self._leg_rates(side, e, a, ad, add)
        return (L, Ld, Ldd), (phi, phid, phidd), a


class _CompiledRunningController(RunningController):
    """A RunningController whose tick runs in the compiled core (the class a RunningController
    takes when its configuration is supported): its state is read from the core and read-only."""

    def __getattr__(self, name: str):
        # the attributes the compiled tick keeps in its core (only reached when not in __dict__)
        if name in _ct.CORE_ATTRIBUTES:
            tick = self.__dict__["_tick"]
            if name == "contacts" or tick.core.started:
                return tick.read(name)
        raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")

    def __setattr__(self, name: str, value) -> None:
        if name in _ct.CORE_ATTRIBUTES:
            raise _ct.CompiledTickStateError(_ct._how_to_change(name))
        super().__setattr__(name, value)

    def reset(self, measurement: Measurement) -> None:
        self._tick.reset(measurement)

    def step(self, measurement: Measurement) -> Command:
        return self._tick.step(measurement)

    def signals(self) -> dict[str, float]:
        return self._tick.signals()


__all__ = ["RunningController", "MODES"]
