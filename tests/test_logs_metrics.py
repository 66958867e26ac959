"""Gait metrics on a synthetic hopping trajectory with analytic (ballistic) apexes.

Tolerance: in flight the centre of mass follows an exact parabola, so the parabola through
the highest sample and its two neighbours gives the apex exactly; what is left is floating
point rounding, about 1e-16 * z / (curvature * dt**2) ~ 1e-12 m at dt = 2 ms. We allow
1e-9 m (and 1e-9 s, 1e-9 m/s). The raw highest sample is up to g/8 * dt**2 = 4.9e-6 m too low
at dt = 2 ms, so a metric that skipped the refinement fails these tests (checked below).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from atrias_pin.logs import apex_table, flight_phases, summary_stats
from atrias_pin.logs.metrics import _hysteresis_peaks

G = 9.81
TOUCHDOWN_Z = 0.90  # m, centre-of-mass height at take-off and touchdown
STANCE_S = 0.15  # s
DT = 2e-3  # s, coarse on purpose
TOL = 1e-9

APEX_HEIGHTS = 1.00 + 0.03 * np.sin(np.arange(8))  # m, apex of flight k
SPEEDS = 1.2 + 0.1 * np.cos(np.arange(8))  # m/s, forward speed in flight k
GROUND = np.array([0.0, 0.02, -0.01, 0.03, 0.0, 0.015, -0.02, 0.01])  # m, terrain at landing k


def hopping(ripple: float = 0.0, terrain_in_air: float | None = None):
    """Log and events of 8 hops: stance, flight 0, stance, flight 1, ..., stance.

    Stance k precedes flight k; the stance leg alternates left/right; flight k lands on the
    other leg. ``ripple`` (m) adds a fast oscillation to com_z in stance only.
    terrain_height.<side> is GROUND[k-1] below the stance foot of stance k (it landed there)
    and ``terrain_in_air`` (NaN by default, as the simulator logs it) for a foot in the air.
    Returns (log, events, truth) where truth has the analytic apex time, x, z, vx, ground.
    """
    segments = []  # (start time, end time, kind, k)
    t = 0.0
    for k, height in enumerate(APEX_HEIGHTS):
        segments.append((t, t + STANCE_S, "stance", k))
        t += STANCE_S
        half = math.sqrt(2.0 * (height - TOUCHDOWN_Z) / G)
        segments.append((t, t + 2.0 * half, "flight", k))
        t += 2.0 * half
    segments.append((t, t + STANCE_S, "stance", len(APEX_HEIGHTS)))
    end = t + STANCE_S
    time = np.arange(0.0137, end, DT)  # offset so no sample hits an apex exactly
    z = np.empty_like(time)
    vz = np.empty_like(time)
    vx = np.empty_like(time)
    x = np.empty_like(time)
    contact = {"left": np.empty(len(time), dtype=object), "right": np.empty(len(time), dtype=object)}
    in_air = math.nan if terrain_in_air is None else terrain_in_air
    terrain = {"left": np.full_like(time, in_air), "right": np.full_like(time, in_air)}
    truth = []
    x_start = 0.0
    for start, stop, kind, k in segments:
        mask = (time >= start) & (time < stop)
        s = time[mask] - start
        if kind == "stance":
            speed_in = SPEEDS[k - 1] if k > 0 else SPEEDS[0]
            speed_out = SPEEDS[k] if k < len(SPEEDS) else SPEEDS[-1]
            z[mask] = TOUCHDOWN_Z - 0.05 * np.sin(np.pi * s / STANCE_S) + ripple * np.sin(2 * np.pi * s / 0.01)
            vz[mask] = -0.05 * np.pi / STANCE_S * np.cos(np.pi * s / STANCE_S)
            vx[mask] = speed_in + (speed_out - speed_in) * s / STANCE_S
            x[mask] = x_start + speed_in * s + 0.5 * (speed_out - speed_in) * s**2 / STANCE_S
            stance_side = ("left", "right")[k % 2]
            contact[stance_side][mask] = "stick"
            terrain[stance_side][mask] = GROUND[k - 1] if k > 0 else 0.0
            contact[("right", "left")[k % 2]][mask] = "none"
            x_start += 0.5 * (speed_in + speed_out) * STANCE_S
        else:
            half = (stop - start) / 2.0
            z[mask] = APEX_HEIGHTS[k] - 0.5 * G * (s - half) ** 2
            vz[mask] = -G * (s - half)
            vx[mask] = SPEEDS[k]
            x[mask] = x_start + SPEEDS[k] * s
            contact["left"][mask] = "none"
            contact["right"][mask] = "none"
            landing = ("right", "left")[k % 2]
            truth.append({"time": start + half, "com_x": x_start + SPEEDS[k] * half,
                          "com_z": APEX_HEIGHTS[k], "com_vx": SPEEDS[k], "ground": GROUND[k],
                          "takeoff": start, "touchdown": stop, "landing": landing})
            x_start += SPEEDS[k] * (stop - start)
    log = pd.DataFrame({"time": time, "com_x": x, "com_z": z, "com_vx": vx, "com_vz": vz,
                        "contact.left": contact["left"].astype(str),
                        "contact.right": contact["right"].astype(str),
                        "terrain_height.left": terrain["left"], "terrain_height.right": terrain["right"]})
    rows = []
    for item in truth:
        takeoff_side = "left" if item["landing"] == "right" else "right"
        rows.append({"time": item["takeoff"], "event": "takeoff", "side": takeoff_side})
        rows.append({"time": item["time"], "event": "apex", "side": ""})
        rows.append({"time": item["touchdown"], "event": "touchdown", "side": item["landing"]})
    events = pd.DataFrame(rows)
    return log, events, pd.DataFrame(truth)


@pytest.mark.parametrize("terrain_in_air", [None, -0.5])
@pytest.mark.parametrize("method", ["events", "contact", "maxima"])
def test_apex_heights_and_speeds_are_the_analytic_ones(method, terrain_in_air):
    log, events, truth = hopping(terrain_in_air=terrain_in_air)
    if method == "maxima":
        log = log[["time", "com_x", "com_z", "com_vx", "com_vz"]]
    apex = apex_table(log, events if method == "events" else None, method=method)
    assert len(apex) == len(APEX_HEIGHTS)
    assert apex["step"].tolist() == list(range(len(APEX_HEIGHTS)))
    np.testing.assert_allclose(apex["com_z"], truth["com_z"], rtol=0, atol=TOL)
    np.testing.assert_allclose(apex["time"], truth["time"], rtol=0, atol=TOL)
    np.testing.assert_allclose(apex["com_vx"], truth["com_vx"], rtol=0, atol=TOL)
    np.testing.assert_allclose(apex["com_x"], truth["com_x"], rtol=0, atol=TOL)  # x, vz: linear in
    np.testing.assert_allclose(apex["com_vz"], 0.0, rtol=0, atol=TOL)  # flight, so interpolation is exact
    if method == "events":
        np.testing.assert_allclose(apex["takeoff_time"], truth["takeoff"], atol=TOL)
        np.testing.assert_allclose(apex["touchdown_time"], truth["touchdown"], atol=TOL)
    if method != "maxima":
        assert apex["landing_side"].tolist() == truth["landing"].tolist()
        np.testing.assert_allclose(apex["apex_height_above_ground"], truth["com_z"] - truth["ground"],
                                   rtol=0, atol=TOL)
    else:
        assert apex["apex_height_above_ground"].isna().all()


def test_the_raw_samples_alone_would_miss_the_tolerance():
    """Guards the claim in the module docstring: without the parabola fit, errors exceed TOL."""
    log, events, truth = hopping()
    sampled = []
    for flight in flight_phases(events).itertuples():
        inside = log[(log["time"] >= flight.takeoff_time) & (log["time"] <= flight.touchdown_time)]
        sampled.append(inside["com_z"].max())
    error = np.abs(np.array(sampled) - truth["com_z"].to_numpy())
    assert error.max() > 100 * TOL
    assert error.max() <= G / 8 * DT**2 + 1e-12


def test_summary_stats_skip_transient_steps():
    log, events, truth = hopping()
    stats = summary_stats(log, events, skip_steps=2)
    used = truth.iloc[2:]
    assert stats["n_steps"] == 8 and stats["n_steps_used"] == 6 and stats["skip_steps"] == 2
    assert stats["n_touchdowns"] == 8
    assert stats["apex_height_mean"] == pytest.approx(used["com_z"].mean(), abs=TOL)
    assert stats["apex_height_std"] == pytest.approx(used["com_z"].std(ddof=1), abs=TOL)
    assert stats["forward_speed_mean"] == pytest.approx(used["com_vx"].mean(), abs=TOL)
    assert stats["forward_speed_std"] == pytest.approx(used["com_vx"].std(ddof=1), abs=TOL)
    assert stats["apex_height_above_ground_mean"] == pytest.approx(
        (used["com_z"] - used["ground"]).mean(), abs=TOL)
    expected_speed = (used["com_x"].iloc[-1] - used["com_x"].iloc[0]) / (
        used["time"].iloc[-1] - used["time"].iloc[0])
    assert stats["average_speed"] == pytest.approx(expected_speed, abs=TOL)
    assert stats["duration_s"] == pytest.approx(log["time"].iloc[-1] - log["time"].iloc[0])
    # skipping everything gives NaN statistics, not an error
    none_left = summary_stats(log, events, skip_steps=8)
    assert none_left["n_steps_used"] == 0 and math.isnan(none_left["apex_height_mean"])
    with pytest.raises(ValueError, match="skip_steps must be an int >= 0, got -1"):
        summary_stats(log, events, skip_steps=-1)


def test_auto_method_prefers_events_then_contact_then_maxima():
    log, events, truth = hopping()
    by_events = apex_table(log, events)
    assert by_events["takeoff_time"].notna().all()
    by_contact = apex_table(log)
    assert by_contact["landing_side"].tolist() == truth["landing"].tolist()
    bare = apex_table(log[["time", "com_z", "com_vx"]])
    assert bare["takeoff_time"].isna().all() and len(bare) == 8
    no_contact_events = events[events["event"] == "apex"]
    assert len(apex_table(log, no_contact_events)) == 8  # falls back to the contact columns


def test_maxima_ignore_ripple_smaller_than_the_prominence():
    log, _, truth = hopping(ripple=0.001)
    bare = log[["time", "com_z", "com_vx"]]
    apex = apex_table(bare, method="maxima", min_prominence=0.005)
    np.testing.assert_allclose(apex["com_z"], truth["com_z"], atol=TOL)
    assert len(apex_table(bare, method="maxima", min_prominence=1e-4)) > 8


def test_flight_phases_track_contact_per_side():
    def table(rows):
        return pd.DataFrame(rows, columns=["time", "event", "side"])

    # walking-like: the other foot is down at every take-off, so there is no flight
    walking = table([(0.0, "touchdown", "right"), (0.1, "takeoff", "left"),
                     (0.5, "touchdown", "left"), (0.6, "takeoff", "right")])
    assert flight_phases(walking).empty
    # running: take-off left, touchdown right; the starting flight (no take-off) is left out
    running = table([(0.2, "touchdown", "left"), (0.5, "takeoff", "left"),
                     (0.7, "touchdown", "right"), (1.0, "takeoff", "right"),
                     (1.2, "touchdown", "left"), (1.5, "takeoff", "left")])
    phases = flight_phases(running)
    assert phases[["takeoff_time", "touchdown_time"]].values.tolist() == [[0.5, 0.7], [1.0, 1.2]]
    assert phases["landing_side"].tolist() == ["right", "left"]
    # a single leg with side "" (spring-mass model)
    smm = table([(0.0, "takeoff", ""), (0.3, "touchdown", ""), (0.5, "takeoff", "")])
    assert flight_phases(smm)[["takeoff_time", "touchdown_time"]].values.tolist() == [[0.0, 0.3]]


def test_hysteresis_peaks():
    z = np.array([0.0, 1.0, 0.5, 0.52, 0.0, 2.0, 1.0, 3.0])
    assert _hysteresis_peaks(z, 0.1) == [1, 5]  # 3.0 at the end has no drop after it
    assert _hysteresis_peaks(z, 0.01) == [1, 3, 5]


def test_bad_inputs_are_named():
    log, events, _ = hopping()
    with pytest.raises(ValueError, match=r"missing columns \['com_vx'\]"):
        apex_table(log.drop(columns="com_vx"))
    with pytest.raises(ValueError, match="method must be one of"):
        apex_table(log, method="peaks")
    with pytest.raises(ValueError, match="non-decreasing"):
        apex_table(log.iloc[::-1])
    with pytest.raises(ValueError, match="needs contact"):
        apex_table(log[["time", "com_z", "com_vx"]], method="contact")
