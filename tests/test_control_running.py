"""The composed running controller: its interface, and hopping in closed loop on the SEA plant
with the contact detection checked against the plant's true contacts."""

import numpy as np
import pandas as pd
import pytest

from atrias_pin.control.params import load_control_params
from atrias_pin.control.running import RunningController
from atrias_pin.interface import ACTUATORS, Command, Controller, Measurement
from atrias_pin.model import independent_coordinates, standing_configuration
from atrias_pin.sim import FlatTerrain, make_actuators, simulate


def _single_leg_start(robot):
    """Standing on the left leg under the COM (L = 0.9 m), the right leg retracted to 0.7 m."""
    return standing_configuration(robot, leg_length=0.9, swing_leg_length=0.7,
                                  leg_angles={"left": np.pi + 0.02, "right": np.pi})


def test_protocol_and_signals(robot):
    """It is a Controller; one tick gives a finite command and the signals the brief lists: per leg
    phase, role and estimated GRF; E, dE, k, alpha, alpha*, GRF*, tau* and tau_meas per SEA."""
    c = RunningController(robot, mode="hop")
    assert isinstance(c, Controller)
    qi = independent_coordinates(robot, _single_leg_start(robot))
    ind = robot.independent_joints
    qi[ind.index("left_motor_front")] += 0.03  # springs deflected: ~130 N m each, F_l ~ 600 N
    qi[ind.index("left_motor_back")] -= 0.03
    c.reset(Measurement(0.0, qi))
    cmd = c.step(Measurement(0.001, qi))
    assert isinstance(cmd, Command) and np.all(np.isfinite(cmd.torques))
    s = c.signals()
    for key in ["energy", "energy_error", "stiffness", "alpha", "alpha_star", "grf_target.x",
                "grf_target.y", "left.phase", "left.role", "left.grf_est.y", "right.phase",
                "right.role"] + [f"{a}.{k}" for a in ACTUATORS[:4] for k in ("tau_star", "tau_meas")]:
        assert key in s, key
    assert s["left.role"] == 1.0 and s["right.role"] == 0.0 and s["left.phase"] == 2.0  # locked
    with pytest.raises(ValueError, match="mode"):
        RunningController(robot, mode="fly")


@pytest.fixture(scope="module")
def hop_run(robot, tmp_path_factory):
    """4 s of ``hop`` on the SEA plant with the paper's 300 N m limit, from the authors' drop start
    (released at rest with the COM 1.187 m up)."""
    from atrias_pin.model import drop_configuration

    out = tmp_path_factory.mktemp("hop") / "run"
    ctrl = RunningController(robot, mode="hop", actuators="sea", torque_limit=300.0)
    r = simulate(robot, ctrl, FlatTerrain(), duration=4.0, actuators=make_actuators(robot, "sea", "paper-300"),
                 out_dir=out, initial_configuration=drop_configuration(robot))
    return r, pd.read_parquet(out / "log.parquet"), pd.read_parquet(out / "events.parquet")


def test_hops_on_the_sea_plant(hop_run):
    """Dropped, the robot hops in place on alternating legs: the run does not fall, at least four
    flight apexes above 1.03 m (the hop target is the hardware's 1.091 m; 15 s measured 1.073 +- 0.017
    m), the legs alternate (both are primary at some time), the forward speed stays within 0.3 m/s of
    zero and the trunk within 10 deg."""
    r, log, events = hop_run
    assert r.status == "completed", r.reason
    apex = events[events.event == "apex"]
    assert (apex.com_z > 1.03).sum() >= 4, apex
    assert set(log["ctrl.primary"].unique()) == {0.0, 1.0}
    assert apex.com_vx.abs().max() < 0.3
    assert np.degrees(log.torso_pitch.abs().max()) < 10.0


@pytest.fixture(scope="module")
def flat_run(robot, tmp_path_factory):
    """6 s of running on flat ground from the flying start (the policy's apex, 1.5 m/s), SEA
    actuators at the paper's 300 N m, sensor noise on, 1 kHz."""
    from atrias_pin.model import running_start

    out = tmp_path_factory.mktemp("run") / "run"
    start = running_start(robot)
    ctrl = RunningController(robot, mode="run", actuators="sea", torque_limit=300.0, start="running")
    r = simulate(robot, ctrl, FlatTerrain(), duration=6.0, actuators=make_actuators(robot, "sea", "paper-300"),
                 out_dir=out, initial_configuration=start.q, initial_velocity=start.v)
    return r, pd.read_parquet(out / "log.parquet"), pd.read_parquet(out / "events.parquet")


def test_runs_on_flat_ground_at_300_nm(flat_run):
    """The paper's running controller on the SEA plant at 300 N m: no fall in 6 s, at least nine
    apexes, both legs take turns, apex heights within [0.98, 1.12] m and speeds within [0.9, 2.1] m/s
    (the policy's fixed point: 1.057 m, 1.5 m/s; 30 s runs, in docs/control.md, average 1.04-1.05 m
    and 1.4-1.6 m/s), the trunk within 20 deg, the sagittal motor torque never beyond the limit."""
    import json

    r, log, events = flat_run
    assert r.status == "completed", r.reason
    meta = json.loads((r.path / "metadata.json").read_text())
    assert meta["controller"] == "running" and meta["controller_backend"] in ("compiled", "python")
    apex = events[events.event == "apex"]
    assert len(apex) >= 9, apex
    assert apex.com_z.between(0.98, 1.12).all() and apex.com_vx.between(0.9, 2.1).all(), apex
    assert set(log["ctrl.primary"].unique()) == {0.0, 1.0}
    assert np.degrees(log.torso_pitch.abs().max()) < 20.0
    for a in ACTUATORS[:4]:
        assert log[f"motor_torque.{a}"].abs().max() <= 300.0 * (1 + 1e-9)


def test_contact_detection_against_the_plant(hop_run):
    """Every touchdown the controller detects (flight -> touchdown) comes 0-40 ms after the foot's
    true GRF rose through the same 0.2 W threshold (118 N; the 95 Hz GRF filter: measured 5-12 ms
    after the first contact), with the foot on the ground; and every take-off it detects precedes a
    true take-off by 0-40 ms (it fires when the estimated load drops below 0.2 W: measured 17-22 ms
    early). A touchdown whose load falls back under 0.2 W before reaching 0.5 W returns to swing
    (Fig. 8's scuffing branch) while the foot may stay down, so the truth compared against is the
    threshold crossing, not the first contact."""
    r, log, events = hop_run
    t = log.time.values
    threshold = 0.2 * load_control_params().contact.body_weight
    n_checked = 0
    for side in ("left", "right"):
        ph = log[f"ctrl.{side}.phase"].values
        fz = log[f"grf.{side}.z"].values
        td = t[1:][(ph[:-1] == 0) & (ph[1:] == 1)]
        to = t[1:][(ph[:-1] != 5) & (ph[1:] == 5)]
        rises = t[1:][(fz[:-1] < threshold) & (fz[1:] >= threshold)]
        true_to = events[(events.side == side) & (events.event == "takeoff")].time.values
        for x in td[td > 0.1]:
            before = rises[rises <= x + 1e-9]
            assert len(before) and 0.0 <= x - before.max() <= 0.040, (side, x)
            assert fz[np.searchsorted(t, x)] > 0.0, (side, x)
            n_checked += 1
        for x in to:
            after = true_to[true_to >= x - 1e-9]
            assert len(after) and 0.0 <= after.min() - x <= 0.040, (side, x)
            n_checked += 1
    assert n_checked >= 6


def test_runs_on_ideal_sources(robot, tmp_path):
    """The paper's layer 2: the same controller on ideal torque sources (no springs, no limits), the
    contact estimate from the segments' load observer. 6 s from the flying start without a fall, at
    least nine apexes within [0.95, 1.15] m and [0.9, 2.1] m/s, both legs take turns. (Before the
    load observer, the commanded torques stood for the spring torques: every swing looked like a
    load, and the robot fell at 2.2 s at 300 N m; 30 s runs are in docs/results.md.)"""
    from atrias_pin.model import running_start

    out = tmp_path / "run"
    start = running_start(robot)
    ctrl = RunningController(robot, mode="run", actuators="ideal", torque_limit=float("inf"), start="running")
    r = simulate(robot, ctrl, FlatTerrain(), duration=6.0, actuators=make_actuators(robot, "ideal"),
                 out_dir=out, initial_configuration=start.q, initial_velocity=start.v)
    assert r.status == "completed", r.reason
    log, events = pd.read_parquet(out / "log.parquet"), pd.read_parquet(out / "events.parquet")
    apex = events[events.event == "apex"]
    assert len(apex) >= 9, apex
    assert apex.com_z.between(0.95, 1.15).all() and apex.com_vx.between(0.9, 2.1).all(), apex
    assert set(log["ctrl.primary"].unique()) == {0.0, 1.0}


class _Recorder:
    """A controller that passes through to ``inner`` and keeps every measurement and command."""

    def __init__(self, inner):
        self.inner, self.name = inner, inner.name
        self.measurements, self.commands = [], []

    def reset(self, measurement):
        self.measurements.append(measurement)
        self.inner.reset(measurement)

    def step(self, measurement):
        self.measurements.append(measurement)
        cmd = self.inner.step(measurement)
        self.commands.append(np.array(cmd.torques))
        return cmd

    def signals(self):
        return self.inner.signals()


def test_compiled_controller_kernels_give_the_python_commands(robot, monkeypatch):
    """The controller with its compiled kernels (the stance terms of eq. (4), the estimator's tick,
    the SEA loop and the swing PD in the compiled core, the default when built) against the same controller on the
    Python reference ($ATRIAS_CONTROL_BACKEND = python), fed the same measurements: 2 s of running
    from the flying start on the SEA plant (touchdowns, stances, swings, saturated torques). The
    kernels agree to ~1e-14 relative and the rest is the same code, so the commands differ by
    round-off carried through eq. (4)'s solve and the SEA loop (the bound of
    test_compiled_tick_gives_the_python_tick, ~3e-10 N m): 1e-9 N m asserted, far under any
    difference of law (a gain or threshold changed by 1 % moves the commands by N m)."""
    from conftest import require_compiled_core
    from atrias_pin.model import running_start

    require_compiled_core()
    start = running_start(robot)
    rec = _Recorder(RunningController(robot, mode="run", actuators="sea", torque_limit=300.0,
                                      start="running", compiled_tick=False))
    assert rec.inner.stance._kernels["left"].backend == "compiled" and rec.inner.backend == "kernels"
    r = simulate(robot, rec, FlatTerrain(), duration=2.0, actuators=make_actuators(robot, "sea", "paper-300"),
                 initial_configuration=start.q, initial_velocity=start.v)
    assert r.status == "completed", r.reason
    monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", "python")
    py = RunningController(robot, mode="run", actuators="sea", torque_limit=300.0, start="running")
    assert py.stance._kernels["left"].backend == "python" and py.estimator._kinematics_core is None
    assert py.estimator._step_core is None and py.sea.backend == py.swing_pd.backend == "python"
    assert py.backend == "python"
    py.reset(rec.measurements[0])
    got = np.array([py.step(m).torques for m in rec.measurements[1:]])
    want = np.array(rec.commands)
    assert np.abs(want[:, :4]).max() > 250.0  # stances were run, near or at the limit
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


class _SignalRecorder(_Recorder):
    """A :class:`_Recorder` that also keeps the signals, the events and a few attributes per tick."""

    def __init__(self, inner):
        super().__init__(inner)
        self.ticks = []

    def step(self, measurement):
        cmd = super().step(measurement)
        self.ticks.append(_tick_record(self.inner))
        return cmd


def _tick_record(c):
    """What other code reads from a RunningController after a tick."""
    return (c.signals(), [(e.kind, e.time, e.side) for e in c.events], c.primary, c.stage, c.apex_time,
            c.energy.energy, c.energy_offset, c.target_energy,
            tuple(c.contacts[s].phase for s in ("left", "right")),
            tuple(c.contacts[s].in_stance for s in ("left", "right")))


def _replay(c, measurements):
    c.reset(measurements[0])
    cmds, ticks = [], []
    for m in measurements[1:]:
        cmds.append(np.array(c.step(m).torques))
        ticks.append(_tick_record(c))
    return np.array(cmds), ticks


def _compare_ticks(got, want, atol):
    """Signals within ``atol`` (NaN where the reference has NaN), the events, roles, stages and
    phases identical, the apex time, energy and offset within ``atol``. Returns the largest
    signal difference."""
    worst = 0.0
    for n, (g, w) in enumerate(zip(got, want)):
        gs, ws = g[0], w[0]
        assert list(gs) == list(ws), n
        a, b = np.array(list(gs.values())), np.array(list(ws.values()))
        assert np.array_equal(np.isnan(a), np.isnan(b)), (n, [k for k, x, y in zip(gs, a, b)
                                                               if np.isnan(x) != np.isnan(y)])
        ok = ~np.isnan(b)
        worst = max(worst, float(np.abs(a[ok] - b[ok]).max()))
        assert g[1] == w[1] and g[2] == w[2] and g[3] == w[3] and g[8] == w[8] and g[9] == w[9], n
        for x, y in zip(g[4:8], w[4:8]):
            assert (np.isnan(x) and np.isnan(y)) or abs(x - y) <= atol, (n, g[4:8], w[4:8])
    assert worst <= atol, worst
    return worst


@pytest.fixture(scope="module")
def compiled_tick_recordings(robot):
    """Measurements of four closed-loop runs with the compiled tick (the default when built) on
    the SEA plant at 300 N m: 4 s of running from the flying start, 3 s of ``hop`` dropped from
    rest, ``run`` from rest (hop, speed up) on flat ground until its fall (about 9.1 s since the
    plant's contact converges in dt; 6.3 s before), and
    running from the flying start on random tiles (+-20 % of l0, seed 3) until its fall (about
    2.5 s), each with the compiled controller's commands and per-tick records."""
    from conftest import frozen_symmetric_tiles, require_compiled_core
    from atrias_pin.model import drop_configuration, running_start

    require_compiled_core()
    start = running_start(robot)
    act = make_actuators(robot, "sea", "paper-300")
    cases = {"running start": (dict(mode="run", start="running"), 4.0,
                               dict(initial_configuration=start.q, initial_velocity=start.v)),
             "hop from a drop": (dict(mode="hop"), 3.0, dict(initial_configuration=drop_configuration(robot))),
             # falls at 11.8 s (at 9.1 s with the midpoint step before its predicted Coriolis velocity)
             "run from rest, falls": (dict(mode="run"), 14.0,
                                      dict(initial_configuration=drop_configuration(robot))),
             "tiles, falls": (dict(mode="run", start="running"), 4.0,
                              dict(initial_configuration=start.q, initial_velocity=start.v))}
    tiles = frozen_symmetric_tiles(robot.travel_radius, 0.9, amplitude=0.2, seed=3)  # falls at 2.5 s
    out = {}
    for name, (kw, duration, init) in cases.items():
        rec = _SignalRecorder(RunningController(robot, actuators="sea", torque_limit=300.0, **kw))
        assert rec.inner.backend == "compiled", rec.inner.compiled_tick_support()
        terrain = tiles if name.startswith("tiles") else FlatTerrain()
        r = simulate(robot, rec, terrain, duration=duration, actuators=act, **init)
        out[name] = (kw, r, rec)
    return out


@pytest.mark.parametrize("reference", ["kernels", "python"])
def test_compiled_tick_gives_the_python_tick(robot, monkeypatch, compiled_tick_recordings, reference):
    """The whole tick in the compiled core (RunningControllerCore) against the Python tick (the
    reference: with its compiled kernels, and all in Python, $ATRIAS_CONTROL_BACKEND = python), fed
    the same measurements of four closed-loop runs (running from the flying start; hop from a
    drop; run from rest through the stages hop and accelerate, then a fall; running on tiles to a
    fall): the commands agree
    tick by tick within 1e-9 N m, every signal within 1e-9 (NaN where the reference's is NaN),
    and the events, roles, stages and contact phases are identical.

    Why 1e-9: the ticks differ by round-off only (the 7 x 7 solve of eq. (4), Eigen's LU against
    LAPACK's; libm's atan2, hypot, sin, cos against numpy's and CPython's; the order of a few sums).
    Nothing is differentiated numerically (the swing targets' and the policy's derivatives are in
    closed form), eq. (4)'s KKT matrix has a condition number of ~80 in stance, and the SEA loop
    multiplies a torque difference by at most 1 + k_p + k_d / dt ~ 1e2: a bound of ~3e-10 N m
    (docs/control.md). Measured <= 1.9e-11 N m in the commands and 9e-12 in the signals."""
    if reference == "python":
        monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", "python")
    for name, (kw, r, rec) in compiled_tick_recordings.items():
        py = RunningController(robot, actuators="sea", torque_limit=300.0, compiled_tick=False, **kw)
        assert py.backend == reference
        got, ticks = _replay(py, rec.measurements)
        want = np.array(rec.commands)
        assert np.abs(want[:, :4]).max() > 250.0, name  # stances near or at the limit
        np.testing.assert_allclose(want, got, rtol=0, atol=1e-9, err_msg=name)
        _compare_ticks(rec.ticks, ticks, 1e-9)
        kinds = {e[0] for t in ticks for e in t[1]}
        assert {"touchdown", "locked", "rebound", "takeoff", "flight"} <= kinds, (name, kinds)
        if name == "run from rest, falls":
            assert r.status != "completed" and {"hop", "accelerate"} <= {t[3] for t in ticks}
        if name == "tiles, falls":
            assert r.status != "completed" and {t[3] for t in ticks} == {"run"}
        if name == "running start":
            assert {t[3] for t in ticks} == {"run"} and {t[2] for t in ticks} == {"left", "right"}


@pytest.mark.parametrize("variant", [
    dict(swing={"mirror": "code", "retraction": "code", "feedback": "segment", "prepare_follow": "none"},
         sea={"stance_feedforward": "none"}),
    dict(swing={"mirror": "vertical"}, energy={"height_reference": "takeoff_foot"},
         stance={"energy_sign": "code-0315", "boom_compensation": True}),
    dict(start={"energy": "ramp"}, energy={"point_mass": "model"}),
], ids=["mirror-code-segment-no-ff-no-follow", "mirror-vertical-takeoff-foot-0315-boom", "ramp-model-mass"])
def test_compiled_tick_with_other_parameters(robot, variant):
    """The compiled tick's other branches (the mirror and retraction variants, segment feedback, no
    stance feed-forward, the take-off foot's height reference, CTRL-0315's energy sign, the boom
    compensation, the ramped start energy, the model's point mass) against the Python tick on 2 s
    from the flying start and 2 s from rest, fed the same measurements: 1e-9 N m (measured <= 1e-11)."""
    from conftest import require_compiled_core
    from atrias_pin.model import drop_configuration, running_start

    require_compiled_core()
    params = load_control_params().with_(**variant)
    start = running_start(robot)
    for kw, init in ((dict(mode="run", start="running"),
                      dict(initial_configuration=start.q, initial_velocity=start.v)),
                     (dict(mode="run"), dict(initial_configuration=drop_configuration(robot)))):
        rec = _SignalRecorder(RunningController(robot, params, actuators="sea", torque_limit=300.0, **kw))
        assert rec.inner.backend == "compiled"
        simulate(robot, rec, FlatTerrain(), duration=2.0, actuators=make_actuators(robot, "sea", "paper-300"),
                 **init)
        py = RunningController(robot, params, actuators="sea", torque_limit=300.0, compiled_tick=False, **kw)
        got, ticks = _replay(py, rec.measurements)
        np.testing.assert_allclose(np.array(rec.commands), got, rtol=0, atol=1e-9, err_msg=str(kw))
        _compare_ticks(rec.ticks, ticks, 1e-9)


def test_compiled_tick_only_where_supported(robot, monkeypatch):
    """The compiled tick runs only in its supported configuration (modes run and hop, SEA
    actuators, the kkt distribution, the full model's eq. (4), a PolynomialPolicy); anything else
    keeps the Python tick, and so does $ATRIAS_CONTROL_BACKEND = python. A bad measurement is a
    named error."""
    from conftest import require_compiled_core
    from atrias_pin.control._compiled import ControlInputError
    from atrias_pin.smm import ConstantAnglePolicy

    require_compiled_core()
    p = load_control_params()
    assert RunningController(robot, mode="hop").backend == "compiled"
    assert RunningController(robot, mode="run", start="running").backend == "compiled"
    for kw, why in ((dict(mode="stand"), "mode"), (dict(actuators="ideal"), "actuators"),
                    (dict(params=p.with_(distribution={"solver": "qp"})), "solver"),
                    (dict(params=p.with_(stance={"dynamics": "lumped"})), "dynamics"),
                    (dict(policy=ConstantAnglePolicy(1.9)), "policy")):
        c = RunningController(robot, **kw)
        assert c.backend in ("kernels", "mixed") and why in c.compiled_tick_support(), kw
    assert RunningController(robot, compiled_tick=False).backend == "kernels"
    c = RunningController(robot, mode="hop")
    qi = independent_coordinates(robot, _single_leg_start(robot))
    c.reset(Measurement(0.0, qi))
    with pytest.raises(ControlInputError, match="13"):
        c.step(Measurement(0.001, qi[:5]))
    monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", "python")
    assert RunningController(robot, mode="hop").backend == "python"


def test_stance_table_against_the_plant_and_the_controller(flat_run, robot):
    """logs.stance_table on the 6 s flat run: one row per touchdown with its take-off; the foot's
    contact point from the model's kinematics lies on the plant's ground at touchdown (within 3
    mm: the ground's compliance is 5 mm at body weight, the force is far below it at touchdown;
    measured <= 1.3 mm), and the touchdown angle agrees with the controller's own alpha from the
    encoders (within 0.01 rad: noise, filters and the 1 ms between the event and the log row;
    measured <= 0.003)."""
    from atrias_pin.logs.stances import STANCE_COLUMNS, stance_table

    _, log, events = flat_run
    t = stance_table(log, events, robot)
    assert list(t.columns) == list(STANCE_COLUMNS)
    ev = events[events.event.isin(("touchdown", "takeoff"))]
    n = 0
    for side in ("left", "right"):
        kinds = ev[ev.side == side].event.tolist()
        n += sum(1 for a, b in zip(kinds, kinds[1:]) if a == "touchdown" and b == "takeoff")
    assert len(t) == n >= 9
    tds = events[events.event == "touchdown"].set_index("time")
    for _, row in t.iterrows():
        com_z = tds.loc[row.touchdown_time, "com_z"]
        com_z = float(com_z.iloc[0]) if hasattr(com_z, "iloc") else float(com_z)
        assert abs(com_z - row.td_y - row.ground_z) < 3e-3, row
        i = int(np.searchsorted(log.time.to_numpy(), row.touchdown_time - 1e-9))
        assert abs(row.td_alpha - log["ctrl.alpha"].iloc[i]) < 0.01, row
    assert (t.smm_outcome == "takeoff").all()
    assert t.duration.between(0.2, 0.5).all() and t.smm_duration.between(0.2, 0.5).all()


def test_compare_stances_on_the_smm_itself():
    """compare_stances fed the SMM's own touchdown and take-off (from smm.stride) finds no
    difference (1e-9 m/s, 1e-7 J) and the energy of eq. (1) at touchdown."""
    import math

    from atrias_pin.logs.stances import compare_stances, smm_energy
    from atrias_pin.smm import PAPER_PARAMS as P, PAPER_POLICY, stride

    td, to = [], []
    for apex, speed in ((1.057112, 1.5), (1.09, 1.3)):
        r = stride(P, apex, speed, 0.0, PAPER_POLICY)
        x, y, vx, vy = r.touchdown_state
        foot = x + P.rest_length * math.cos(r.touchdown_angle)
        td.append((x - foot, y, vx, vy))
        to.append((r.takeoff_state.x - foot, r.takeoff_state.y, r.takeoff_state.vx, r.takeoff_state.vy))
    t = compare_stances(P, td, to)
    assert np.abs(t.d_vx).max() < 1e-9 and np.abs(t.d_vz).max() < 1e-9
    assert np.abs(t.energy_change).max() < 1e-7
    x, y, vx, vy = td[0]
    assert t.energy_touchdown[0] == pytest.approx(P.mass * (0.5 * (vx * vx + vy * vy) + P.gravity * y), rel=1e-12)
    assert smm_energy(P, 0.0, 0.9, 0.0, 0.0) == pytest.approx(P.mass * P.gravity * 0.9
                                                             + 0.5 * P.stiffness * (P.rest_length - 0.9) ** 2)


def test_stance_table_bad_input(robot):
    from atrias_pin.logs import LogArgumentError, LogTypeError
    from atrias_pin.logs.stances import compare_stances, stance_table
    from atrias_pin.smm import PAPER_PARAMS

    with pytest.raises(LogTypeError, match="log = dict"):
        stance_table({}, pd.DataFrame(), robot)
    with pytest.raises(LogArgumentError, match="events lacks the columns"):
        stance_table(pd.DataFrame({"time": [0.0]}), pd.DataFrame({"time": [0.0]}), robot)
    with pytest.raises(LogArgumentError, match="must pair up"):
        compare_stances(PAPER_PARAMS, np.zeros((2, 4)), np.zeros((1, 4)))


@pytest.mark.parametrize("follow", ["stance_leg", "none"])
def test_secondary_follows_the_stance_leg_while_running(robot, follow):
    """swing.prepare_follow: while the primary is in stance (stage run) the secondary's commanded
    length is max(the prepare plan's, min(L_stance - prepare_clearance, prepare_max_length)),
    recomputed here from the estimate at each tick (1e-12); it binds in late stance (the stance leg
    extends past 0.85 m + clearance); with "none" the plan's length is commanded throughout."""
    from atrias_pin.model import running_start

    params = load_control_params().with_(swing={"prepare_follow": follow})
    sw = params.swing
    start = running_start(robot)
    # the Python tick (the reference; the compiled tick's equivalence: test_compiled_tick_*)
    ctrl = RunningController(robot, params, mode="run", actuators="sea", torque_limit=300.0, start="running",
                             compiled_tick=False)
    seen = []
    set_targets = ctrl._set_targets

    def spy(targets, mask, side, L, phi):
        if side != ctrl.primary and ctrl.contacts[ctrl.primary].in_stance and ctrl.prepare_plan is not None:
            e = ctrl.estimator.estimate
            plan_L = float(ctrl.prepare_plan(e.time)[0][0])
            seen.append((L[0], plan_L, e.legs[ctrl.primary].leg_length))
        return set_targets(targets, mask, side, L, phi)

    ctrl._set_targets = spy
    r = simulate(robot, ctrl, FlatTerrain(), duration=2.0, actuators=make_actuators(robot, "sea", "paper-300"),
                 initial_configuration=start.q, initial_velocity=start.v)
    assert r.status == "completed" and len(seen) > 300
    got, plan, stance = (np.array(x) for x in zip(*seen))
    if follow == "none":
        np.testing.assert_array_equal(got, plan)
        return
    want = np.maximum(plan, np.minimum(stance - sw.prepare_clearance, sw.prepare_max_length))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    bound = got > plan + 1e-9
    assert bound.sum() > 50 and np.isclose(got.max(), sw.prepare_max_length)


def _role_switches_after_short_stances(log, min_time):
    """Role switches at a take-off (the old primary's phase leaves stance at the switch) that
    came less than ``min_time`` after that leg's last touchdown (its phase leaving flight)."""
    t = log.time.to_numpy()
    prim = log["ctrl.primary"].to_numpy()
    phase = {0: log["ctrl.left.phase"].to_numpy(), 1: log["ctrl.right.phase"].to_numpy()}
    short = []
    for i in np.flatnonzero(prim[1:] != prim[:-1]) + 1:
        old = int(prim[i - 1])
        ph = phase[old]
        if ph[i] not in (0.0, 5.0):  # not at a take-off: the secondary took over a stance
            continue
        down = np.flatnonzero((ph[1:i] != 0.0) & (ph[:i - 1] == 0.0))
        if down.size and t[i] - t[down[-1] + 1] < min_time - 1.5e-3:
            short.append(round(float(t[i]), 3))
    return short


@pytest.mark.parametrize("min_time, impact", [(0.12, 0.0), (0.0, 0.0), (0.0, None)])
def test_short_stances_switch_no_roles(robot, tmp_path, min_time, impact):
    """``contact.min_stance_time`` (0.12 s in the preset), with eq. (1)'s rest length as printed
    (``stance.impact_rest_length`` 0): on +-4 % tiles (seed 4, 4.8 s, the SEA robot at 300 N m) the
    feet bounce off the ground after some touchdowns, and no role switch comes sooner than 0.12 s
    after the leg's touchdown (within the 1 ms tick); with 0 (Fig. 8 as printed) the same run
    switches roles after such a bounce (measured: at 4.26 and 4.62 s; it then falls at 4.65 s). With
    the preset's impact rest length (0.02 m) the springs keep the load of the touchdown and the same
    run has no bounce to switch on, even with 0.

    4.8 s: past the bounces and the fall of the Fig. 8 run. The closed loop on tiles is chaotic, and
    later in these runs the other two variants lose the gait as well with the current midpoint step
    (the first falls at 5.5 s; the third pitches up to 0.96 rad from 4.5 s and then switches after
    short stances from 5.4 s), where the step before it (the Coriolis Jacobian from the RNEA
    derivatives) completed 6 s; the step's accuracy while running did not change (the joint errors
    against 1/16 ms after 0.3 s of running: 1.1e-4, 4.0e-5, 1.0e-5 rad at 1, 0.5, 0.25 ms with
    either), and with this controller variant 14 and 15 of 16 tile seeds completed 6 s."""
    from conftest import frozen_symmetric_tiles
    from atrias_pin.model import running_start
    from atrias_pin.sim.terrain import PAPER_REST_LENGTH

    changes = {"contact": {"min_stance_time": min_time}}
    if impact is not None:
        changes["stance"] = {"impact_rest_length": impact}
    params = load_control_params().with_(**changes)
    start = running_start(robot)
    ctrl = RunningController(robot, params=params, mode="run", actuators="sea", torque_limit=300.0,
                             start="running")
    tiles = frozen_symmetric_tiles(robot.travel_radius, PAPER_REST_LENGTH, amplitude=0.04, seed=4)
    r = simulate(robot, ctrl, tiles, duration=4.8, seed=4, out_dir=tmp_path / "run",
                 actuators=make_actuators(robot, "sea", "paper-300"), initial_configuration=start.q,
                 initial_velocity=start.v)
    log = pd.read_parquet(tmp_path / "run" / "log.parquet")
    short = _role_switches_after_short_stances(log, 0.12)
    if min_time == 0.0 and impact == 0.0:
        assert len(short) >= 1 and r.status == "fell", (short, r.status)
    else:
        assert short == [] and r.status == "completed", (short, r.status)


def test_impact_rest_length_rule():
    """``RunningController._impact_rest_length`` against the rule written out: from the touchdown
    to the rebound l0' = min(max(l0', l_v + |F_est| / k0), l0 + cap), held in rebound and flight,
    l0 itself when the leg force is below the virtual spring's, l0 throughout with cap 0, and l0
    in the hop (stage ``hop``)."""
    from types import SimpleNamespace

    from atrias_pin.control.contact import ContactPhase
    from atrias_pin.model import load_robot

    robot = load_robot()
    for cap in (0.02, 0.0):
        c = RunningController(robot, params=load_control_params().with_(stance={"impact_rest_length": cap}),
                              mode="run", compiled_tick=False, start="running")
        c.stage = "run"  # what reset() sets for a flying start
        sp = c.params.stance
        l0, k0 = sp.rest_length, sp.stiffness
        c.rest_length = l0
        want = l0
        for phase, lv, force in [("touchdown", 1.03, 20.0), ("locked", 1.02, 300.0),
                                 ("locked", 0.99, 400.0), ("locked", 0.96, 1000.0),
                                 ("rebound", 0.93, 2000.0), ("flight", 1.0, 0.0)]:
            c.contacts["left"].phase = ContactPhase(phase)
            leg = SimpleNamespace(foot_contact=np.array([0.3, 0.0]),
                                  grf_filtered=np.array([0.6 * force, 0.8 * force]))
            e = SimpleNamespace(com=np.array([0.3 - 0.6 * lv, 0.8 * lv]), legs={"left": leg})
            if cap and phase in ("touchdown", "locked"):
                want = min(max(want, lv + force / k0), l0 + cap)
            got = c._impact_rest_length(e, "left")
            assert got == pytest.approx(want, abs=1e-12), (cap, phase)
        if cap:
            assert want == l0 + cap  # the cap was reached (0.96 m + 1000 N / k0 > l0 + 2 cm)
            c.stage, c.rest_length = "hop", l0
            c.contacts["left"].phase = ContactPhase("locked")
            assert c._impact_rest_length(e, "left") == l0
        else:
            assert got == l0


def test_a_policy_family_picks_the_member_of_each_predicted_apex(tmp_path):
    """With a deadbeat family (the fig10 gait) the controller asks the family, at the flying start and
    at every primary take-off, for the member of the apex it predicts above the take-off foot's ground
    (y + vy^2 / (2 g) from the take-off state), and flies that member's alpha*(t): the apexes asked
    for stay near the gait's 1.146 m (within 0.25 m: a running gait, not a fall)."""
    import warnings

    from atrias_pin.resolve import build_run, normalise_run_options
    from atrias_pin.smm import ShiftedPolicy, SplinePolicy

    inputs, _ = normalise_run_options({"gait": "fig10", "duration": 3.0, "torque_limit": "upgrade-700"})
    setup = build_run(inputs, normalised=True)
    ctrl, fam = setup.controller, setup.controller.policy
    asked = []
    original = fam.for_apex
    fam.for_apex = lambda y, v=None: (asked.append(y), original(y, v))[1]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the compiled tick runs polynomials: the Python tick here
            simulate(setup.robot, ctrl, setup.terrain, duration=setup.duration, seed=0, out_dir=tmp_path / "r",
                     params=setup.sim_params, actuators=setup.actuators,
                     initial_configuration=setup.initial_configuration, initial_velocity=setup.initial_velocity)
    finally:
        del fam.for_apex
    assert len(asked) >= 4  # the flying start and three take-offs in 3 s (strides of about 0.7 s)
    assert asked[0] == pytest.approx(1.146, abs=0.02)
    assert all(abs(y - 1.146) < 0.25 for y in asked)
    # the member itself, or (the gait's swing.speed_correction) the member turned by a constant
    stride = ctrl._stride_policy
    member = stride.policy if isinstance(stride, ShiftedPolicy) else stride
    assert isinstance(member, SplinePolicy) and stride is not fam


def test_stance_entry_ramp_takes_the_desired_torque_from_the_measured_one_to_tau_star(robot):
    """``sea.stance_entry_ramp``: the torques the SEA loop is asked for, per tick after a leg enters
    stance, are tau_m + w (tau* - tau_m) with w = elapsed / ramp (1 ms ticks, ramp 10 ms: 0, 0.1,
    ..., then tau* from 10 ms on), the other leg's swing channels keep tau_m, and a leg that leaves
    stance and enters again starts a new ramp; with 0 (the preset) tau* at once."""
    from types import SimpleNamespace

    asked = []
    for ramp in (0.01, 0.0):
        params = load_control_params().with_(sea={"stance_entry_ramp": ramp})
        ctrl = RunningController(robot, params=params, mode="run", actuators="sea", compiled_tick=False)
        ctrl._stance_entry = {"left": None, "right": None}
        ctrl.sea.step = lambda des, *a, **k: asked.append(np.array(des)) or np.zeros(4)
        meas = np.array([10.0, -20.0, 5.0, 7.0])
        star = np.array([110.0, 80.0, 0.0, 0.0])
        mask = np.array([True, True, False, False])  # left in stance
        asked.clear()
        times = [0.1 + 1e-3 * k for k in range(14)] + [0.2, 0.3, 0.301]
        masks = [mask] * 14 + [np.zeros(4, dtype=bool), mask, mask]
        for t, m in zip(times, masks):
            e = SimpleNamespace(time=t, spring_torques=meas, velocities=np.zeros(13))
            ctrl._sea_command(star, e, m)
        got = np.array(asked)
        if ramp > 0:
            w = np.minimum(np.arange(14) * 1e-3 / ramp, 1.0)
            assert np.allclose(got[:14, :2], meas[:2] + w[:, None] * (star[:2] - meas[:2]), atol=1e-9)
            assert np.allclose(got[15, :2], meas[:2]) and np.allclose(got[16, :2], meas[:2] + 0.1 * (star[:2] - meas[:2]))
        else:
            assert np.allclose(got[:14, :2], star[:2])
        assert np.allclose(got[:, 2:], meas[2:])


def test_height_sample_average_takes_the_100_ms_mean_of_the_com_height(robot):
    """``energy.height_sample = "average"``: the take-off energy's y is the moving average of the COM
    height over ``filters.com_average_s`` (100 ticks), fed every tick: a COM rising at 1 m/s reads
    50 ms (half the window, less half a tick) below its take-off height, against the take-off tick's
    own height with ``"takeoff"``."""
    from types import SimpleNamespace

    params = load_control_params().with_(energy={"height_sample": "average"})
    ctrl = RunningController(robot, params=params, mode="run", actuators="sea", compiled_tick=False)
    assert ctrl.compiled_tick_support() is not None  # the compiled tick reports it unsupported
    from atrias_pin.control.filters import MovingAverage

    ctrl._height_average = MovingAverage(100)
    ctrl._height_average.reset(1.0)
    for k in range(200):  # y = 1 + 0.001 k (1 m/s at 1 kHz)
        ctrl._height_now = float(ctrl._height_average(1.0 + 0.001 * k))
    assert abs(ctrl._height_now - (1.0 + 0.001 * (199 - 49.5))) < 1e-12
