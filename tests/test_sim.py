"""Simulator core: physics against analytic results and conservation laws, runs, stops, bad input.

Tests with the ``backend`` fixture (conftest.py) run on both plant backends (the Python reference
and the compiled core)."""

import json
import math

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest

from atrias_pin.control import StandingController
from atrias_pin.interface import ACTUATORS, Command
from atrias_pin.model import full_configuration, leg_configuration, standing_configuration
from atrias_pin.model.params import ParameterError
from atrias_pin.sim import (FlatTerrain, FootContact, Plant, TerrainError, evaluate_contact,
                            load_sim_params, random_tiles, simulate, terrain_from_csv)
from atrias_pin.sim.runner import SimulationInputError

PARAMS = load_sim_params()
QUIET = PARAMS.__class__(PARAMS.ground, PARAMS.hard_stops, PARAMS.sensors.__class__(noise_std=0.0),
                         PARAMS.step)


class ZeroController:
    name = "zero"

    def reset(self, m):
        pass

    def step(self, m):
        return Command()

    def signals(self):
        return {}


def _held_high(robot):
    """Robot lifted about 0.9 m with bent legs, far from every hard stop."""
    c = {"boom_roll": 0.6, "torso_pitch": 0.1}
    c.update(leg_configuration(robot, "left", 0.75, np.pi - 0.3, 0.05))
    c.update(leg_configuration(robot, "right", 0.8, np.pi + 0.25, 0.03))
    return full_configuration(robot, c)


def _energy_drift(robot, dt, duration=0.4, integrator="midpoint"):
    plant = Plant(robot, QUIET.with_step(dt=dt, integrator=integrator))
    # no hard stops: the free legs would fold into them (a dissipative, stiff event)
    plant.stop_rows = np.zeros((0, 13))
    plant.stop_lower = plant.stop_upper = np.zeros(0)
    st = plant.initial_state(_held_high(robot))
    st.v[:] = 0.0
    e0 = plant.energy(st)
    worst = 0.0
    for _ in range(int(round(duration / dt))):
        plant.step(st, Command())
        worst = max(worst, abs(plant.energy(st) - e0))
    assert all(c.mode == "none" for c in st.contacts.values())
    return worst, e0


@pytest.mark.parametrize("integrator, order_range, bound", [("midpoint", (1.8, 2.3), 1e-6),
                                                            ("euler", (0.8, 1.3), 2e-3)])
def test_passive_fall_energy_error_order(robot, backend, integrator, order_range, bound):
    """No contact, no damping, no torque: the boom falls and the legs swing. Max |E - E0| over 0.4 s
    of fall (before the feet reach the ground) at 1 ms and 0.5 ms; order = log2 of their ratio:
    midpoint 2 (measured 3.6e-5 and 8.9e-6 J of |E0| = 1227 J: order 2.00), euler 1 (0.53 and 0.27 J);
    and below ``bound`` of |E0| at 0.5 ms."""
    e1, e0 = _energy_drift(robot, 1e-3, integrator=integrator)
    e2, _ = _energy_drift(robot, 5e-4, integrator=integrator)
    order = math.log2(e1 / e2)
    assert order_range[0] < order < order_range[1], (e1, e2, order)
    assert e2 < bound * abs(e0)


def test_ground_law_normal_force_and_never_pulls():
    g = PARAMS.ground
    st = FootContact()
    p = np.array([0.0, 0.0, -0.004])  # the contact point (lowest point of the sphere) 4 mm deep
    cf = evaluate_contact(g, st, p, np.zeros(3), 0.0)
    assert cf.force[2] == pytest.approx(g.normal_stiffness * 0.004, rel=1e-12)
    # moving up fast: the damping term would pull: clipped at zero
    cf = evaluate_contact(g, st, p, np.array([0, 0, 0.1]), 0.0)
    assert cf.force[2] == 0.0
    # derivative check of the normal law against finite differences
    st = FootContact()
    v = np.array([0, 0, -0.01])
    cf = evaluate_contact(g, st, p, v, 0.0)
    h = 1e-8
    fp = evaluate_contact(g, FootContact("stick", p[:2].copy()), p + [0, 0, h], v, 0.0).force[2]
    fm = evaluate_contact(g, FootContact("stick", p[:2].copy()), p - [0, 0, h], v, 0.0).force[2]
    assert cf.dF_dp[2, 2] == pytest.approx((fp - fm) / (2 * h), rel=1e-6)


def test_ground_stick_then_slide():
    """A foot pressed with a fixed normal force and dragged slowly: it sticks while |F_t| < mu_stick
    F_n (a spring anchored at touchdown), then slides with |F_t| = mu_slide F_n (both to 1e-9)."""
    g = PARAMS.ground
    st = FootContact()
    z = -0.005
    fn = g.normal_stiffness * 0.005
    speed = 0.05  # above v_limit, so that a slipping foot keeps slipping
    modes, forces = [], []
    for k in range(2000):
        x = speed * k * 1e-4  # dragged at constant speed, sampled every 0.1 ms
        cf = evaluate_contact(g, st, np.array([x, 0.0, z]), np.array([speed, 0.0, 0.0]), 0.0)
        modes.append(st.mode)
        forces.append(cf.force.copy())
    forces = np.array(forces)
    assert np.allclose(forces[:, 2], fn)
    stick = [i for i, m in enumerate(modes) if m == "stick"]
    slip = [i for i, m in enumerate(modes) if m == "slip"]
    assert stick and slip and max(stick) < min(slip)
    assert np.all(np.abs(forces[stick, 0]) <= g.mu_stick * fn + 1e-9)
    assert np.abs(forces[max(stick), 0]) > 0.95 * g.mu_stick * fn
    np.testing.assert_allclose(np.abs(forces[slip, 0]), g.mu_slide * fn, rtol=1e-9)
    assert np.all(forces[slip, 0] < 0)  # against the sliding direction
    # slowing below v_limit sticks again with the anchor at the current point
    cf = evaluate_contact(g, st, np.array([1.0, 0.0, z]), np.array([0.001, 0, 0]), 0.0)
    assert st.mode == "stick" and np.allclose(st.anchor, [1.0, 0.0])


def test_standing_statics(robot, backend):
    """Standing on flat ground: over the last 2 s of a 4 s stand, each foot's mean penetration is its
    mean normal force / k_n within 1 % (the damping term k d ddot / v_max averages out for a bounded
    motion), and the GRFs carry the weight on the boom: the mean of sum_i (J_i^T F_i) on boom_roll
    equals the mean gravity load g(q) on boom_roll within 1 %. The robot sways slowly (a few mm), so
    means over the window stand for the static values."""
    from atrias_pin.interface import Measurement
    from atrias_pin.model import generalized_gravity

    plant = Plant(robot, QUIET)
    st = plant.initial_state(standing_configuration(robot))
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    roll = robot.v_index["boom_roll"]
    pen = {s: [] for s in ("left", "right")}
    fz = {s: [] for s in ("left", "right")}
    grf, grav = [], []
    for k in range(4000):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        for _ in range(2):
            plant.step(st, cmd)
        if k >= 2000:
            q, _ = plant.full(st)
            pin.computeJointJacobians(robot.model, robot.data, q)
            total = 0.0
            for side, (cf, h, p, pv) in plant.last["feet"].items():
                pen[side].append(cf.penetration)
                fz[side].append(cf.force[2])
                J = pin.getFrameJacobian(robot.model, robot.data, robot.frame_id[f"{side}_foot"],
                                         pin.LOCAL_WORLD_ALIGNED)[:3]
                total += (J.T @ cf.force)[roll]
            grf.append(total)
            grav.append(generalized_gravity(robot, q)[roll])
    for side in pen:
        assert np.mean(pen[side]) == pytest.approx(np.mean(fz[side]) / PARAMS.ground.normal_stiffness,
                                                   rel=0.01)
    assert np.mean(grf) == pytest.approx(np.mean(grav), rel=0.01)


def test_drop_from_5cm_gains_no_energy(robot, backend):
    """Dropped from 5 cm with the standing controller: the ground and the hard stops only
    dissipate, so E(t) - E(0) never exceeds the work the actuators did. Tolerance 1e-3 J: the
    second-order scheme's energy error (9e-6 J over 0.4 s of passive fall at dt = 0.5 ms) and the
    work sum with the step's average velocity, which is exact for the trapezoidal position update
    (measured: max of E - E0 - W is 4.1e-5 J, reached in the first 10 ms while the controller
    swings the legs in the air: the scheme's O(dt^2) energy error, half of it from the predicted
    mid-step velocity of the Coriolis forces (1.8e-5 J with that velocity iterated to the step's
    own); -2.4e-7 J with the linearised midpoint before, -4e-4 J with the first-order scheme); an
    energy *gain* from the ground would be the impact energy, about 30 J."""
    params = QUIET
    plant = Plant(robot, params)
    q0 = standing_configuration(robot, ground_height=0.05)
    st = plant.initial_state(q0)
    from atrias_pin.interface import Measurement

    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, plant.encoders(st)))
    e0 = plant.energy(st)
    work = 0.0
    touched = False
    act = plant.actuators.map
    for _ in range(1500):
        cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
        for _ in range(2):
            v_before = plant.A @ st.v
            plant.step(st, cmd)
            v_after = plant.A @ st.v
            work += float((act @ cmd.torques) @ (0.5 * (v_before + v_after))) * params.step.dt
            touched |= any(c.mode != "none" for c in st.contacts.values())
            assert plant.energy(st) - e0 <= work + 1e-3
    assert touched
    q, v = plant.full(st)
    assert np.max(np.abs(v)) < 0.1  # settled


def test_euler_converges_on_the_torso_height(robot, backend):
    """The first-order scheme (``integrator = "euler"``, kept selectable): torso (COM) height at
    t = 1 s at dt = 1, 0.5, 0.25 ms against dt = 1/16 ms, for the robot set down on the ground (feet
    just touching) and settling under the standing controller: every error <= 5e-6 m (measured
    8.4e-8, 9.4e-7, 1.7e-6 m; with the contact decided at the step's start instead of within it the
    errors were 1.1e-4, 1.6e-5, 8.4e-6 m). The errors no longer halve with dt: below 2 um what is
    left is the contact's (a slip at touchdown resolved at the contact's own scale, the same at every
    dt), not the scheme's. The second-order scheme's convergence is in tests/test_sim_numerics.py."""
    from atrias_pin.interface import Measurement
    from atrias_pin.model import com_state

    def height(dt):
        plant = Plant(robot, QUIET.with_step(dt=dt, integrator="euler"))
        st = plant.initial_state(standing_configuration(robot, ground_height=0.0))
        ctrl = StandingController()
        ctrl.reset(Measurement(0.0, plant.encoders(st)))
        n = int(round(1e-3 / dt))
        for _ in range(1000):
            cmd = ctrl.step(Measurement(st.time, plant.encoders(st)))
            for _ in range(n):
                plant.step(st, cmd)
        q, v = plant.full(st)
        return com_state(robot, q).z

    ref = height(1e-3 / 16)
    errs = [abs(height(dt) - ref) for dt in (1e-3, 5e-4, 2.5e-4)]
    assert max(errs) <= 5e-6, errs


# ---------------------------------------------------------------------------------- runs


def test_standing_30s_on_tiles(robot, backend, tmp_path):
    terr = random_tiles(robot.travel_radius, 1.037112, 0.2, seed=3)
    res = simulate(robot, StandingController(), terr, duration=30.0, seed=3, out_dir=tmp_path / "run")
    assert res.status == "completed", res.reason
    log = pd.read_parquet(tmp_path / "run" / "log.parquet")  # pandas alone
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["status"] == "completed" and meta["seed"] == 3 and meta["terrain"]["kind"] == "tiles"
    assert meta["plant_backend"] == backend
    assert len(log) == 30000 and log["time"].iloc[-1] == pytest.approx(30.0)
    for col in ("com_x", "com_z", "com_vx", "com_vz", "torso_pitch", "q.left_thigh_front",
                "v.boom_roll", "tau.left_front", "grf.left.z", "contact.right", "terrain_height.left"):
        assert col in log.columns
    # closure residual of the logged configurations, every 300th row
    qcols = [f"q.{robot.model.names[j]}" for j in range(1, robot.model.njoints)]
    res_max = 0.0
    for _, row in log.iloc[::300].iterrows():
        q = np.array([row[c] for c in qcols])
        res_max = max(res_max, robot.closure_residuals(q).max())
    assert res_max < 1e-9
    assert set(log["contact.left"].unique()) <= {"stick", "slip", "none"}


class _Raises:
    name = "raises"

    def __init__(self, exc, at=0.05):
        self.exc, self.at = exc, at
        self.inner = StandingController()

    def reset(self, m):
        self.inner.reset(m)

    def step(self, m):
        if m.time >= self.at:
            raise self.exc
        return self.inner.step(m)

    def signals(self):
        return {}


class _NaN(_Raises):
    def step(self, m):
        if m.time >= self.at:
            return Command(np.full(len(ACTUATORS), np.nan))
        return self.inner.step(m)


def _read(path):
    from atrias_pin.logs import read_run

    return read_run(path)


def test_stops_leave_valid_logs(robot, backend, tmp_path):
    r = simulate(robot, _Raises(KeyboardInterrupt()), duration=1.0, out_dir=tmp_path / "ctrlc")
    assert r.status == "interrupted" and _read(tmp_path / "ctrlc").status == "interrupted"
    assert len(_read(tmp_path / "ctrlc").log) > 10
    r = simulate(robot, _NaN(None), duration=1.0, out_dir=tmp_path / "nan")
    assert r.status == "diverged" and _read(tmp_path / "nan").status == "diverged"
    fall_params = PARAMS.with_step(fall_height=0.95)
    r = simulate(robot, ZeroController(), duration=2.0, out_dir=tmp_path / "fall", params=fall_params)
    assert r.status == "fell" and _read(tmp_path / "fall").status == "fell"
    with pytest.raises(RuntimeError):
        simulate(robot, _Raises(RuntimeError("boom")), duration=1.0, out_dir=tmp_path / "err")
    run = _read(tmp_path / "err")
    assert run.status == "error" and "boom" in run.status_reason


def test_same_seed_same_log(robot, backend, tmp_path):
    terr = random_tiles(robot.travel_radius, 1.037112, 0.2, seed=5)
    a = simulate(robot, StandingController(), terr, duration=0.3, seed=7, out_dir=tmp_path / "a")
    b = simulate(robot, StandingController(), terr, duration=0.3, seed=7, out_dir=tmp_path / "b")
    c = simulate(robot, StandingController(), terr, duration=0.3, seed=8, out_dir=tmp_path / "c")
    la, lb, lc = (pd.read_parquet(p.path / "log.parquet") for p in (a, b, c))
    pd.testing.assert_frame_equal(la, lb)
    assert not la.equals(lc)


# ---------------------------------------------------------------------------------- bad input


def test_dt_must_divide_the_control_period():
    with pytest.raises(ParameterError, match=r"sim\.dt = 0\.0003: must divide sim\.control_dt"):
        PARAMS.with_step(dt=3e-4)


def test_bad_duration(robot):
    for bad in (0.0, -1.0, float("nan"), float("inf"), "x"):
        with pytest.raises(SimulationInputError, match="duration"):
            simulate(robot, ZeroController(), duration=bad)


def test_non_finite_parameter():
    from atrias_pin.sim.params import GroundParams

    with pytest.raises(ParameterError, match=r"ground\.mu_stick = nan: must be finite"):
        GroundParams(1e5, 0.03, 5e4, 0.03, float("nan"), 0.8, 0.01)


@pytest.mark.parametrize("text,match", [
    ("x,height\n0,0\n", r"line 1: header must be 'x_start,height'"),
    ("x_start,height\n0,0\n1,abc\n", r"line 3: height = 'abc' is not a number"),
    ("x_start,height\n0,0\n2,0.1\n1,0.2\n", r"line 4: unsorted x_start = 1\.0"),
    ("x_start,height\n0,0\n0,0.1\n", r"line 3: duplicate x_start = 0\.0"),
    ("x_start,height\n0,inf\n", r"line 2: height = 'inf' must be finite"),
])
def test_terrain_csv_errors(tmp_path, text, match):
    f = tmp_path / "t.csv"
    f.write_text(text)
    with pytest.raises(TerrainError, match=match):
        terrain_from_csv(f)


def test_terrain_csv_and_tiles(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("x_start,height\n0,0\n1.5,0.1\n3,-0.05\n")
    t = terrain_from_csv(f)
    assert t.height(-1.0) == 0.0 and t.height(1.5) == 0.1 and t.height(2.9) == 0.1
    assert t.height(10.0) == -0.05
    tiles = random_tiles(2.0, 1.0, 0.2, seed=1)
    x = np.linspace(2.0, 2 * np.pi * 2.0 - 1.0, 2000, endpoint=False)
    h = tiles.height(x)
    assert np.all(np.abs(h) <= 0.2) and len(np.unique(h)) > 8
    assert tiles.height(0.5) == 0.0 and tiles.height(-0.3) == 0.0  # level start, both sides of 0
    assert FlatTerrain().height(3.0) == 0.0


def test_unwritable_out_dir_is_refused_before_the_run(robot, tmp_path):
    from atrias_pin.logs import RunDirectoryError

    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(RunDirectoryError):
        simulate(robot, ZeroController(), duration=1.0, out_dir=blocker / "run")


def test_hard_stop_law_and_its_jacobians(robot):
    """The joint stops use the ground's law, tau = k d (1 + ddot / v_max) pushing out of the stop,
    zero inside the range; their Jacobians (used implicitly) match finite differences (1e-6 rel)."""
    plant = Plant(robot, PARAMS)
    hs = PARAMS.hard_stops
    q = plant.initial_state(standing_configuration(robot)).q.copy()
    v = np.zeros_like(q)
    tau, kd, dd, pen = plant._stops(q, v)
    assert np.all(tau == 0) and np.all(pen == 0)
    # push the left splay 0.02 rad below its lower limit (thigh_back - thigh_front = rho)
    k = plant.stop_names.index("left_splay")
    row = plant.stop_rows[k]
    q2 = q + row / (row @ row) * (plant.stop_lower[k] - 0.02 - row @ q)
    v2 = row / (row @ row) * (-0.005)  # still closing at 5 mrad/s
    tau, kd, dd, pen = plant._stops(q2, v2)
    assert pen[k] == pytest.approx(0.02, rel=1e-9)
    assert tau[k] == pytest.approx(hs.stiffness * 0.02 * (1 + 0.005 / hs.vmax), rel=1e-9)
    assert tau[k] > 0  # pushes the splay back up
    h = 1e-7
    t_p = plant._stops(q2 + h * row / (row @ row), v2)[0][k]
    t_m = plant._stops(q2 - h * row / (row @ row), v2)[0][k]
    assert kd[k] == pytest.approx((t_p - t_m) / (2 * h), rel=1e-6)
    t_p = plant._stops(q2, v2 + h * row / (row @ row))[0][k]
    t_m = plant._stops(q2, v2 - h * row / (row @ row))[0][k]
    assert dd[k] == pytest.approx((t_p - t_m) / (2 * h), rel=1e-6)


def test_terrain_beyond_half_a_lap(robot, backend, tmp_path):
    """The ground is looked up at the feet's travel R x with x unwrapped about the boom's yaw, so a
    terrain longer than half a lap (a CSV profile, ``random_tiles(..., laps > 1)``) is met where it
    is: standing at boom yaw 4 rad (travel 8.09 m, past the atan2 wrap at pi R = 6.36 m) on ground
    raised 5 cm from 7 m on, both feet report that ground (to the bit: a table lookup) and the robot
    stands 1 s on it, its COM within 1 cm of where it started (the same check on flat ground at
    yaw 0 is test_standing_statics). Before the fix the lookup read the ground at 8.09 - 2 pi R =
    -4.6 m (level), the feet hung 5 cm above it and the robot dropped."""
    from atrias_pin.sim.terrain import PiecewiseTerrain

    terrain = PiecewiseTerrain((0.0, 7.0), (0.0, 0.05))
    q0 = standing_configuration(robot, ground_height=0.05, boom_yaw=4.0)
    res = simulate(robot, StandingController(), terrain, duration=1.0, out_dir=tmp_path / "run",
                   initial_configuration=q0)
    assert res.status == "completed", res.reason
    log = pd.read_parquet(tmp_path / "run" / "log.parquet")
    assert 4.0 * robot.travel_radius > math.pi * robot.travel_radius + 1.0
    for side in ("left", "right"):
        assert (log[f"terrain_height.{side}"] == 0.05).all()
    assert (log.com_z - log.com_z.iloc[0]).abs().max() < 0.01
