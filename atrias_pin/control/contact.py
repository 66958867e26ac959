"""Contact detection per leg: the state machine of Fig. 8 (paper III-D1), as the sheet's table 7b.

Inputs per tick: the filtered vertical GRF estimate Fy (N, > 0 when loaded), the leg length L (m)
and its rate Ldot (m/s). Thresholds are fractions of the body weight W (``control.contact``):
F_th1 = 0.20 W (touchdown), F_th2 = 0.50 W (loaded).

=============  ==========================================================  ============
from           condition                                                   to
=============  ==========================================================  ============
flight         Fy > F_th1                                                  touchdown
touchdown      Fy > F_th2                                                  locked
touchdown      Fy < F_th1 (a scuff)                                        flight
locked         Ldot changes sign from negative (previous tick) to >= 0      rebound
rebound        L > l_max                                                   takeoff
rebound        Fy < F_th2                                                  unloading
unloading      L > l_max or Fy < F_th1                                     takeoff
unloading      Fy > F_th2 and Ldot < 0                                     locked
takeoff        ``escape_time`` (25 ms) after entering takeoff              flight
=============  ==========================================================  ============

At most one transition per tick (the Stateflow chart's semantics); where two leave the same state,
the order of the table is the priority (take-off by length before unloading).

The table is CTRL-0315's chart (``takeoff_rule = "code"``, the default). The paper's text says "a
drop of GRF_y below the 50 % threshold triggers take-off": with ``takeoff_rule = "paper"`` rebound
goes to take-off when Fy < F_th2 (no unloading state). Effects measured in docs/control.md.

Stance or swing control (``in_stance``): the paper says the leg "switches from swing to stance
control" when Fy exceeds F_th1 and "remains locked in stance control only if" F_th2 is passed. So
stance control is on in touchdown, locked, rebound and unloading, and off (swing control) in
flight and takeoff: a scuff (F_th1 crossed, F_th2 not) gives a few ticks of stance control and
returns to swing control without a take-off event. The CTRL-0315 chart also switches the trunk
(posture) control on only in locked and rebound: that is ``posture_active``, for information.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from .params import ContactParams, load_control_params


class ContactPhase(str, Enum):
    """The states of Fig. 8."""

    FLIGHT = "flight"
    TOUCHDOWN = "touchdown"
    LOCKED = "locked"
    REBOUND = "rebound"
    UNLOADING = "unloading"
    TAKEOFF = "takeoff"

    def __str__(self) -> str:
        return self.value


#: Phases under stance control (see the module docstring).
STANCE_PHASES = frozenset({ContactPhase.TOUCHDOWN, ContactPhase.LOCKED, ContactPhase.REBOUND,
                           ContactPhase.UNLOADING})
#: Phases with the trunk (posture) control on in CTRL-0315.
POSTURE_PHASES = frozenset({ContactPhase.LOCKED, ContactPhase.REBOUND})
#: A number per phase (for logs): flight 0, touchdown 1, locked 2, rebound 3, unloading 4, takeoff 5.
PHASE_CODES = {p: i for i, p in enumerate(ContactPhase)}


@dataclass(frozen=True)
class ContactEvent:
    """A transition: ``kind`` is the phase entered, or ``"scuff"`` for touchdown -> flight;
    ``time`` (s) of the tick that made it; ``side`` of the leg."""

    kind: str
    time: float
    side: str = ""


class ContactPhaseQueries:
    """What follows from a leg's ``phase`` (shared by :class:`ContactStateMachine` and the compiled
    tick's read-only view of it)."""

    phase: ContactPhase

    @property
    def in_stance(self) -> bool:
        """True under stance control (touchdown, locked, rebound, unloading)."""
        return self.phase in STANCE_PHASES

    @property
    def posture_active(self) -> bool:
        """True where CTRL-0315 runs the trunk control (locked, rebound)."""
        return self.phase in POSTURE_PHASES


class ContactStateMachine(ContactPhaseQueries):
    """Fig. 8 for one leg. ``params``: :class:`~atrias_pin.control.params.ContactParams` (default:
    the ``paper`` preset); ``side``: a name carried by the events.

    :meth:`update` once per control tick; then ``phase``, ``in_stance``, ``posture_active`` and
    ``events`` (the transitions of this tick: empty or one) describe the leg;
    ``last_touchdown_time`` / ``last_takeoff_time`` (s) are held.
    """

    def __init__(self, params: ContactParams | None = None, side: str = ""):
        self.params = params if params is not None else load_control_params().contact
        self.side = side
        self.f_touchdown = self.params.touchdown_force
        self.f_loaded = self.params.loaded_force
        self.reset()

    def reset(self, phase: ContactPhase | str = ContactPhase.FLIGHT, time: float = 0.0) -> None:
        """Start in ``phase`` (default flight) at ``time`` (s)."""
        self.phase = ContactPhase(phase)
        self.entered = float(time)
        self.previous_rate: float | None = None
        self.events: list[ContactEvent] = []
        self.last_touchdown_time = float("nan")
        self.last_takeoff_time = float("nan")

    def update(self, time: float, vertical_force: float, leg_length: float,
               leg_length_rate: float) -> ContactPhase:
        """One tick at ``time`` (s) with Fy (N), L (m) and Ldot (m/s); returns the new phase."""
        P = ContactPhase
        fy, L, Ld = float(vertical_force), float(leg_length), float(leg_length_rate)
        prev = self.previous_rate
        self.previous_rate = Ld
        self.events = []
        ph = self.phase
        new, kind = None, None
        if ph is P.FLIGHT:
            # a leg at its extension stop reads the stop's impact in its springs, not the ground
            # (ours: Fig. 8 has no length condition here)
            if fy > self.f_touchdown and L < self.params.max_leg_length:
                new = P.TOUCHDOWN
        elif ph is P.TOUCHDOWN:
            if fy > self.f_loaded:
                new = P.LOCKED
            elif fy < self.f_touchdown:
                new, kind = P.FLIGHT, "scuff"
        elif ph is P.LOCKED:
            if prev is not None and prev < 0.0 <= Ld:
                new = P.REBOUND
        elif ph is P.REBOUND:
            if L > self.params.max_leg_length:
                new = P.TAKEOFF
            elif fy < self.f_loaded:  # the paper's text: this drop is the take-off
                new = P.TAKEOFF if self.params.takeoff_rule == "paper" else P.UNLOADING
        elif ph is P.UNLOADING:
            if L > self.params.max_leg_length or fy < self.f_touchdown:
                new = P.TAKEOFF
            elif fy > self.f_loaded and Ld < 0.0:
                new = P.LOCKED
        elif ph is P.TAKEOFF:
            if time - self.entered >= self.params.escape_time - 1e-12:
                new = P.FLIGHT
        if new is not None:
            self.phase = new
            self.entered = float(time)
            self.events.append(ContactEvent(kind or new.value, float(time), self.side))
            if new is P.TOUCHDOWN:
                self.last_touchdown_time = float(time)
            elif new is P.TAKEOFF:
                self.last_takeoff_time = float(time)
        return self.phase


__all__ = ["ContactPhase", "ContactEvent", "ContactPhaseQueries", "ContactStateMachine", "STANCE_PHASES", "POSTURE_PHASES",
           "PHASE_CODES"]
