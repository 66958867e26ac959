"""The contact state machine of Fig. 8 (sheet table 7b) on synthetic GRF / leg-length traces."""

import math
from dataclasses import replace

import numpy as np
import pytest

from atrias_pin.control.contact import ContactPhase as P
from atrias_pin.control.contact import ContactStateMachine
from atrias_pin.control.params import load_control_params

W = load_control_params().contact.body_weight  # 592.2 N
DT = 1e-3


def _run(machine, times, fy, L, Ld):
    phases, events, stance = [], [], []
    for t, f, l, ld in zip(times, fy, L, Ld):
        phases.append(machine.update(t, f, l, ld))
        events += machine.events
        stance.append(machine.in_stance)
    return phases, events, np.array(stance)


def _visited(phases):
    out = [phases[0]]
    for p in phases[1:]:
        if p != out[-1]:
            out.append(p)
    return out


def _spring_stance(k=20000.0, depth=0.08, duration=0.25, rest=0.95, before=0.05, after=0.1):
    """Flight, then a sinusoidal spring stance: compression d = depth sin(pi t/T), Fy = k d,
    L = rest - d, Ldot = -depth pi/T cos(pi t/T); then flight with the leg at rest length."""
    t = np.arange(0.0, before + duration + after, DT)
    s = t - before
    on = (s >= 0) & (s <= duration)
    d = np.where(on, depth * np.sin(np.pi * np.clip(s, 0, duration) / duration), 0.0)
    Ld = np.where(on, -depth * np.pi / duration * np.cos(np.pi * np.clip(s, 0, duration) / duration), 0.0)
    return t, k * d, rest - d, Ld


def test_full_stance_goes_through_every_state_in_order():
    """Peak 1600 N (2.7 W): flight -> touchdown -> locked -> rebound (at maximum compression, where
    Ldot turns >= 0) -> unloading (Fy < 0.5 W) -> takeoff (Fy < 0.2 W) -> flight 25 ms later."""
    t, fy, L, Ld = _spring_stance()
    m = ContactStateMachine(side="left")
    phases, events, stance = _run(m, t, fy, L, Ld)
    assert _visited(phases) == [P.FLIGHT, P.TOUCHDOWN, P.LOCKED, P.REBOUND, P.UNLOADING, P.TAKEOFF, P.FLIGHT]
    kinds = [e.kind for e in events]
    assert kinds == ["touchdown", "locked", "rebound", "unloading", "takeoff", "flight"]
    ev = {e.kind: e.time for e in events}
    # touchdown on the first tick above 0.2 W; rebound on the first tick with Ldot >= 0 (mid-stance,
    # 0.05 + 0.125 s); take-off on the first tick below 0.2 W in the second half; flight 25 ms later
    first_above = t[np.argmax(fy > 0.2 * W)]
    assert ev["touchdown"] == first_above
    assert ev["rebound"] == pytest.approx(t[np.argmax((Ld >= 0) & (t > 0.06))], abs=1e-12)
    second_half = (t > 0.175) & (fy < 0.2 * W)
    assert ev["takeoff"] == t[np.argmax(second_half)]
    assert ev["flight"] == pytest.approx(ev["takeoff"] + 0.025, abs=1e-9)
    assert m.last_takeoff_time == ev["takeoff"] and all(e.side == "left" for e in events)
    # stance control exactly from touchdown to take-off
    assert np.array_equal(stance, (t >= ev["touchdown"]) & (t < ev["takeoff"]))


def test_scuff_returns_to_flight_without_takeoff():
    """A scuff: Fy rises to 0.35 W (above F_th1, below F_th2) for 20 ms and falls. The leg enters
    touchdown (stance control for those ticks), returns to flight when Fy < 0.2 W, is never locked,
    and no take-off event fires (no energy sample, no role switch): swing control overall."""
    t = np.arange(0.0, 0.1, DT)
    fy = np.where((t > 0.03) & (t < 0.05), 0.35 * W * np.sin(np.pi * (t - 0.03) / 0.02), 0.0)
    L = np.full_like(t, 0.9)
    Ld = np.full_like(t, -0.2)
    m = ContactStateMachine()
    phases, events, stance = _run(m, t, fy, L, Ld)
    assert _visited(phases) == [P.FLIGHT, P.TOUCHDOWN, P.FLIGHT]
    assert [e.kind for e in events] == ["touchdown", "scuff"]
    assert not any(p in (P.LOCKED, P.TAKEOFF) for p in phases)
    assert math.isnan(m.last_takeoff_time)
    assert stance.sum() == np.sum((fy > 0.2 * W)) and not stance[-1]


def test_takeoff_by_leg_length_from_rebound():
    """Still loaded (Fy = 0.8 W) but the leg extends past l_max = 0.96 m: rebound -> takeoff
    directly on the first tick with L > 0.96."""
    t = np.arange(0.0, 0.2, DT)
    fy = np.full_like(t, 0.8 * W)
    L = 0.90 + np.where(t < 0.05, -0.5 * t, -0.025 + 0.6 * (t - 0.05))  # compress, then extend
    Ld = np.where(t < 0.05, -0.5, 0.6)
    m = ContactStateMachine()
    m.reset(P.LOCKED)
    phases, events, _ = _run(m, t, fy, L, Ld)
    assert _visited(phases)[:3] == [P.LOCKED, P.REBOUND, P.TAKEOFF]
    ev = {e.kind: e.time for e in events}
    assert ev["takeoff"] == t[np.argmax(L > 0.96)]
    assert P.UNLOADING not in phases


def test_escape_time_ignores_loads_for_25_ms():
    """In takeoff the leg ignores the GRF for 25 ms (a bounce of Fy = 0.6 W right after take-off
    does not re-trigger touchdown); on the next tick after the escape a loaded leg touches down."""
    t = np.arange(0.0, 0.06, DT)
    fy = np.full_like(t, 0.6 * W)
    m = ContactStateMachine()
    m.reset(P.TAKEOFF, time=0.0)
    phases, events, _ = _run(m, t, fy, np.full_like(t, 0.9), np.zeros_like(t))
    assert all(p is P.TAKEOFF for p, tt in zip(phases, t) if tt < 0.025 - 1e-9)
    assert [e.kind for e in events][:2] == ["flight", "touchdown"]
    assert events[0].time == pytest.approx(0.025, abs=1e-9)
    assert events[1].time == pytest.approx(0.026, abs=1e-9)


def test_unloading_back_to_locked_on_reloading():
    """Rebound -> unloading (Fy < 0.5 W) -> locked when the load comes back (Fy > 0.5 W) while the
    leg compresses again (Ldot < 0); not while it still extends."""
    m = ContactStateMachine()
    m.reset(P.REBOUND)
    assert m.update(0.000, 0.4 * W, 0.85, 0.3) is P.UNLOADING
    assert m.update(0.001, 0.6 * W, 0.85, 0.1) is P.UNLOADING  # reloaded but extending
    assert m.update(0.002, 0.6 * W, 0.85, -0.1) is P.LOCKED
    assert m.events[0].kind == "locked"


def test_thresholds_are_strict():
    m = ContactStateMachine()
    assert m.update(0.0, 0.2 * W, 0.9, 0.0) is P.FLIGHT  # not above 0.2 W
    assert m.update(0.001, 0.2 * W + 1e-6, 0.9, 0.0) is P.TOUCHDOWN
    assert m.update(0.002, 0.2 * W, 0.9, 0.0) is P.TOUCHDOWN  # not below 0.2 W either


def test_paper_takeoff_rule_takes_off_at_the_50_percent_drop():
    """``takeoff_rule = "paper"``: the same spring stance goes rebound -> take-off on the first tick
    below 0.5 W (no unloading), earlier than the chart's take-off below 0.2 W; the sinusoid puts
    the two crossings at the times computed here from Fy = k d directly."""
    t, fy, L, Ld = _spring_stance()
    params = load_control_params().contact
    paper = ContactStateMachine(replace(params, takeoff_rule="paper"), side="left")
    phases, events, _ = _run(paper, t, fy, L, Ld)
    assert _visited(phases) == [P.FLIGHT, P.TOUCHDOWN, P.LOCKED, P.REBOUND, P.TAKEOFF, P.FLIGHT]
    ev = {e.kind: e.time for e in events}
    assert ev["takeoff"] == t[np.argmax((t > 0.175) & (fy < 0.5 * W))]
    code = ContactStateMachine(params, side="left")
    _, events, _ = _run(code, t, fy, L, Ld)
    assert {e.kind: e.time for e in events}["takeoff"] == t[np.argmax((t > 0.175) & (fy < 0.2 * W))]
    with pytest.raises(Exception, match="takeoff_rule"):
        replace(params, takeoff_rule="early")
