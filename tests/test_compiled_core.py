"""The compiled plant core against the Python reference (atrias_pin/sim/compiled.py).

The core is a line-by-line C++ port of ``Plant.step_python``; the two differ only by the order of
floating-point sums, so a scripted second that touches down, sticks, slips, hits a hard stop and
saturates a motor stays within 1e-10 (rad, rad/s) of the reference, with the same contact modes at
every step. The laws are also compared on their own (ground, motor current, terrain), and the
backend switch, the errors and the reconfiguration are tested. The physics tests of
test_sim.py, test_sim_numerics.py and test_actuators.py run on both backends (the ``backend``
fixture of conftest.py).
"""

import dataclasses
import math

import numpy as np
import pytest

from conftest import require_compiled_core
from atrias_pin.control import StandingController
from atrias_pin.interface import ACTUATORS, Command, Measurement
from atrias_pin.model import full_configuration, leg_configuration, standing_configuration
from atrias_pin.sim import (FlatTerrain, FootContact, IdealActuators, PiecewiseTerrain, Plant,
                            PlantError, load_actuator_params, load_sim_params,
                            make_actuators, random_tiles)
from atrias_pin.sim import compiled
from atrias_pin.sim.actuators import _drive_one
from atrias_pin.sim.ground import contact_force, step_depth
from atrias_pin.sim.plant import PlantInputError
from atrias_pin.sim.terrain import Terrain

PARAMS = load_sim_params()
QUIET = dataclasses.replace(PARAMS, sensors=dataclasses.replace(PARAMS.sensors, noise_std=0.0))
ACT = {a: i for i, a in enumerate(ACTUATORS)}


@pytest.fixture(autouse=True)
def _core():
    require_compiled_core()


def _pair(robot, params, actuators, terrain=None):
    """(reference, compiled) plants on the same parameters; each its own actuator object."""
    return (Plant(robot, params, terrain, make_actuators(robot, actuators), backend="python"),
            Plant(robot, params, terrain, make_actuators(robot, actuators), backend="compiled"))


def _differences(a, b) -> dict[str, float]:
    """Largest differences between two plant states and their plants' last-step reports."""
    (pa, sa), (pb, sb) = a, b
    out = {"q": np.max(np.abs(sa.q - sb.q)), "v": np.max(np.abs(sa.v - sb.v)),
           "time": abs(sa.time - sb.time), "anchor": 0.0, "force": 0.0, "actuator": 0.0}
    for side in sa.contacts:
        ca, cb = sa.contacts[side], sb.contacts[side]
        assert ca.mode == cb.mode, (side, sa.time, ca.mode, cb.mode)
        assert (ca.anchor is None) == (cb.anchor is None)
        if ca.anchor is not None:
            out["anchor"] = max(out["anchor"], np.max(np.abs(ca.anchor - cb.anchor)))
        fa, fb = pa.last["feet"][side], pb.last["feet"][side]
        out["force"] = max(out["force"], np.max(np.abs(fa[0].force - fb[0].force)))
        assert fa[1] == fb[1]  # the terrain height under the contact point
    for key, value in sa.actuator.items():  # relative: currents of 100 A, voltages of 50 V
        out["actuator"] = max(out["actuator"],
                              np.max(np.abs(value - sb.actuator[key]) / (1.0 + np.abs(value))))
    return out


#: the scripted second per actuator model: (left_front saturation pulse at 0.30-0.34 s (N m),
#: right leg extension into its splay stop at 0.55-0.75 s (N m on front and back))
SCRIPT = {"sea": (2000.0, 450.0), "ideal": (300.0, 300.0)}


def _scripted_second(robot, integrator, actuators, rotor_model="geared"):
    """Drop from 4 cm under the standing controller (truth encoders) at 1 kHz with 2 plant steps
    per tick, plus a torque pulse that saturates the left front motor and a right-leg extension
    into its splay stop; the reference's commands drive both plants (open loop for the compiled
    one, so that only the plants differ). Returns the largest differences and the events seen."""
    params = QUIET.with_step(integrator=integrator, rotor_model=rotor_model)
    ref, cmp_ = _pair(robot, params, actuators)
    q0 = standing_configuration(robot, ground_height=0.04)
    sr, sc = ref.initial_state(q0), cmp_.initial_state(q0)
    ctrl = StandingController()
    ctrl.reset(Measurement(0.0, ref.encoders(sr)))
    saturate, extend = SCRIPT[actuators]
    worst: dict[str, float] = {}
    events = {"modes": set(), "stop": 0.0, "saturated": 0}
    for _ in range(1000):
        t = sr.time
        torques = ctrl.step(Measurement(t, ref.encoders(sr))).torques.copy()
        if 0.30 <= t < 0.34:
            torques[ACT["left_front"]] += saturate
        if 0.55 <= t < 0.75:
            torques[ACT["right_front"]] += extend
            torques[ACT["right_back"]] -= extend
        cmd = Command(torques)
        ref.step_n(sr, cmd, 2)
        cmp_.step_n(sc, cmd, 2)
        for key, value in _differences((ref, sr), (cmp_, sc)).items():
            worst[key] = max(worst.get(key, 0.0), value)
        events["modes"] |= {c.mode for c in sr.contacts.values()}
        pen = ref.last["stop_penetration"]
        if pen is not None:
            events["stop"] = max(events["stop"], float(pen.max()))
        if actuators == "sea":
            lim = ref.actuators.current_limit
            events["saturated"] += int(np.any(np.abs(sr.actuator["current"]) >= lim * (1 - 1e-12)))
    return worst, events


@pytest.mark.parametrize("integrator, actuators, rotor_model", [
    ("midpoint", "sea", "geared"), ("euler", "sea", "geared"), ("midpoint", "ideal", "geared"),
    ("euler", "ideal", "geared"), ("midpoint", "sea", "armature")])
def test_scripted_second_matches_the_reference(robot, integrator, actuators, rotor_model):
    """1 s with touchdown, stick, slip, a hard stop (0.5-1.0 deg into right_splay) and, on the SEA
    plant, a current-limited motor (measured: about 330 saturated ticks): the compiled state stays
    within 1e-10 rad and rad/s of the reference at every tick (measured: q 1e-13 to 1e-12, v 1e-12
    to 2e-11), with the same contact modes, anchors within 1e-10 m, actuator state within 1e-10
    (relative) and the applied contact forces within 1e-6 N.

    The bound is close to the problem's own conditioning: while the right foot slips with its leg
    pressed into the splay stop, the reference itself moves by up to 8e-11 rad/s when its initial
    state changes by one ulp (midpoint, SEA; 3.5e-10 with a 600 N m extension, where the compiled
    core differs by 1.2e-10). A failure here that stays within the reference's own one-ulp spread
    is round-off, not a law that differs."""
    worst, events = _scripted_second(robot, integrator, actuators, rotor_model)
    assert {"none", "stick", "slip"} <= events["modes"], events
    assert events["stop"] > math.radians(0.1), events
    if actuators == "sea":
        assert events["saturated"] > 50, events
    assert worst["q"] < 1e-10 and worst["v"] < 1e-10, worst
    assert worst["anchor"] < 1e-10 and worst["actuator"] < 1e-10, worst
    assert worst["force"] < 1e-6 and worst["time"] == 0.0, worst


def test_step_n_is_n_steps(robot):
    """One call of n steps and n calls of one step give the same state, bit for bit."""
    params = QUIET
    a = Plant(robot, params, actuators=make_actuators(robot, "sea"), backend="compiled")
    b = Plant(robot, params, actuators=make_actuators(robot, "sea"), backend="compiled")
    q0 = standing_configuration(robot, ground_height=0.02)
    sa, sb = a.initial_state(q0), b.initial_state(q0)
    cmd = Command(np.array([80.0, -60.0, 70.0, -50.0, 10.0, -10.0]))
    for _ in range(20):
        a.step_n(sa, cmd, 10)
        for _ in range(10):
            b.step(sb, cmd)
    assert np.array_equal(sa.q, sb.q) and np.array_equal(sa.v, sb.v) and sa.time == sb.time
    assert all(np.array_equal(sa.actuator[k], sb.actuator[k]) for k in sa.actuator)
    assert {s: c.mode for s, c in sa.contacts.items()} == {s: c.mode for s, c in sb.contacts.items()}
    assert np.array_equal(a.last["feet"]["left"][0].force, b.last["feet"]["left"][0].force)


def test_state_arrays_of_other_layouts_are_updated_in_place(robot):
    """A PlantState whose q and v are strided views (not contiguous): the compiled step updates the
    arrays the state holds, in place, as the reference does, with the same result as contiguous
    ones."""
    plant = Plant(robot, QUIET, actuators=make_actuators(robot, "sea"), backend="compiled")
    q0 = standing_configuration(robot, ground_height=0.02)
    plain, strided = plant.initial_state(q0), plant.initial_state(q0)
    qbig, vbig = np.zeros(26), np.zeros(26)
    qbig[::2], vbig[::2] = strided.q, strided.v
    strided.q, strided.v = qbig[::2], vbig[::2]
    cmd = Command(np.array([60.0, -40.0, 50.0, -30.0, 0.0, 0.0]))
    for _ in range(50):
        plant.step_n(plain, cmd, 2)
        plant.step_n(strided, cmd, 2)
    assert np.array_equal(qbig[::2], plain.q) and np.array_equal(vbig[::2], plain.v)
    assert strided.time == plain.time and strided.contacts == plain.contacts


def test_last_has_the_reference_layout(robot):
    """plant.last after a compiled step: the keys, per-foot tuples, arrays and types of the
    reference (the recorder's GRF columns read it)."""
    ref, cmp_ = _pair(robot, QUIET, "sea")
    q0 = standing_configuration(robot)
    sr, sc = ref.initial_state(q0), cmp_.initial_state(q0)
    for p, s in ((ref, sr), (cmp_, sc)):
        p.step_n(s, Command(), 3)
    assert set(cmp_.last) == set(ref.last) == {"feet", "stop_penetration", "command"}
    assert cmp_.last.get("feet").keys() == ref.last["feet"].keys()
    for side in ("left", "right"):
        (cf, h, point, vel), (cf2, h2, point2, vel2) = ref.last["feet"][side], cmp_.last["feet"][side]
        assert cf2.force.shape == (3,) and cf2.dF_dp.shape == (3, 3) and cf2.dF_dv.shape == (3, 3)
        assert isinstance(cf2.penetration, float) and isinstance(h2, float)
        np.testing.assert_allclose(cf2.dF_dp, cf.dF_dp, atol=1e-6)
        np.testing.assert_allclose(point2, point, atol=1e-12)
        np.testing.assert_allclose(vel2, vel, atol=1e-10)
    assert cmp_.last["stop_penetration"] is None and ref.last["stop_penetration"] is None
    assert cmp_.last["command"] is not None


def test_last_is_the_last_step_when_read(robot):
    """plant.last of the compiled core is built when read: it describes the step before the read,
    a dict read earlier keeps what it had (as the reference's dict of an earlier step does), a
    second read without a step gives the same object, and a value set (the simulator's reset
    sets {}) holds until the next step."""
    plant = Plant(robot, QUIET, actuators=make_actuators(robot, "sea"), backend="compiled")
    st = plant.initial_state(standing_configuration(robot, ground_height=0.01))
    assert plant.last == {}
    plant.step_n(st, Command(), 20)
    first = plant.last
    kept = first["feet"]["left"][3].copy()  # the contact point's velocity: the robot is falling
    assert plant.last is first
    cmd = Command(np.full(6, 5.0))
    plant.step(st, cmd)
    assert plant.last is not first and plant.last["command"] is cmd
    assert np.array_equal(first["feet"]["left"][3], kept)
    assert not np.array_equal(plant.last["feet"]["left"][3], kept)
    plant.last = {}
    assert plant.last == {}
    plant.step(st, cmd)
    assert set(plant.last) == {"feet", "stop_penetration", "command"}


def _overload(plant, state):
    """Drive the right leg's extension far into its splay stop until the plant raises."""
    torques = np.zeros(len(ACTUATORS))
    torques[ACT["right_front"]], torques[ACT["right_back"]] = 2000.0, -2000.0
    for _ in range(4000):
        plant.step(state, Command(torques))


def test_errors_match_the_reference(robot):
    """A hard stop penetrated beyond max_penetration_deg: the same PlantError message after the
    same steps, with the same state (the failing step applied). A non-finite command on SEA
    actuators: the same message, nothing changed."""
    ref, cmp_ = _pair(robot, QUIET, "ideal")
    q0 = standing_configuration(robot)
    sr, sc = ref.initial_state(q0), cmp_.initial_state(q0)
    messages = []
    for p, s in ((ref, sr), (cmp_, sc)):
        with pytest.raises(PlantError, match="hard stop right_splay penetrated") as err:
            _overload(p, s)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert np.max(np.abs(sr.q - sc.q)) < 1e-10 and sr.time == sc.time
    ref, cmp_ = _pair(robot, QUIET, "sea")
    sr, sc = ref.initial_state(q0), cmp_.initial_state(q0)
    bad = Command(np.array([0.0, np.nan, 0.0, 0.0, np.inf, 0.0]))
    for p, s in ((ref, sr), (cmp_, sc)):
        q = s.q.copy()
        with pytest.raises(PlantError, match="not finite for left_back, left_abduction"):
            p.step_n(s, bad, 2)
        assert np.array_equal(s.q, q) and s.time == 0.0


class _JointSprings:
    """A custom actuator model (linear springs on two joints, with their stiffness Jacobian): the
    compiled core calls it from Python once per step."""

    name = "springs"

    def __init__(self, robot, q0):
        self.q0, nv = q0.copy(), robot.model.nv
        self.K = np.zeros((nv, nv))
        for joint, k in (("torso_pitch", -800.0), ("left_thigh_front", -300.0)):
            i = robot.v_index[joint]
            self.K[i, i] = k
        self.calls = 0

    def initial_state(self, q):
        return {"work": np.zeros(1)}

    def forces(self, state, command, q, v, dt):
        self.calls += 1
        return self.K @ (q - self.q0), self.K, None

    def advance(self, state, command, q, v, dt):
        state["work"] += dt

    def signals(self, *args):
        return {}


def test_custom_actuator_model_runs_from_python(robot):
    """A custom actuator model on the compiled backend: forces and advance called as by the
    reference (once per step; a step split into substeps at the impact calls forces once more
    before it is split), the state within 1e-10 of the reference over 0.5 s of a drop onto the
    ground."""
    q0 = standing_configuration(robot, ground_height=0.03)
    plants = [Plant(robot, QUIET, None, _JointSprings(robot, q0), backend=b)
              for b in ("python", "compiled")]
    states = [p.initial_state(q0) for p in plants]
    for _ in range(500):
        for p, s in zip(plants, states):
            p.step_n(s, Command(), 2)
    (pr, pc), (sr, sc) = plants, states
    assert pc._core.external and pc.actuators.calls == pr.actuators.calls > 1000
    assert np.max(np.abs(sr.q - sc.q)) < 1e-10 and np.max(np.abs(sr.v - sc.v)) < 1e-10
    assert sc.actuator["work"][0] == pytest.approx(0.5)
    assert {c.mode for c in sr.contacts.values()} == {c.mode for c in sc.contacts.values()} != {"none"}


def test_replaced_attributes_reconfigure_the_core(robot):
    """The attributes the reference reads at every step are re-read by the core when replaced: the
    hard stops removed (as the energy tests do), new terrain, new actuators."""
    c = {"boom_roll": 0.6, "torso_pitch": 0.1}
    c.update(leg_configuration(robot, "left", 0.75, np.pi - 0.3, 0.05))
    c.update(leg_configuration(robot, "right", 0.8, np.pi + 0.25, 0.03))
    q0 = full_configuration(robot, c)
    ref, cmp_ = _pair(robot, QUIET, "ideal")
    states = [p.initial_state(q0) for p in (ref, cmp_)]
    for p in (ref, cmp_):
        p.stop_rows = np.zeros((0, 13))
        p.stop_lower = p.stop_upper = np.zeros(0)
        p.terrain = FlatTerrain(-0.5)
        p.actuators = IdealActuators(robot)
    for _ in range(800):  # the free legs fold past their stops
        for p, s in zip((ref, cmp_), states):
            p.step(s, Command())
    assert np.max(np.abs(states[0].q - states[1].q)) < 1e-10
    assert cmp_.last["stop_penetration"] is None and ref.last["stop_penetration"] is None
    assert np.all(np.asarray(cmp_.stop_rows).shape == (0, 13))


# ------------------------------------------------------------------------------ the laws alone
def test_ground_law_matches(rng):
    """ground.contact_force and ground.step_depth and their ports on random contacts in both modes,
    with and without the step's depth, share and the low-speed branch (forces, Jacobians, the
    stick -> slip flag): equal to 1e-12 (they are the same operations)."""
    g = PARAMS.ground
    gp = (g.normal_stiffness, g.normal_vmax, g.tangential_stiffness, g.tangential_vmax, g.mu_stick,
          g.mu_slide, g.v_limit)
    core = compiled._load()
    seen = set()
    for _ in range(3000):
        mode = ["stick", "slip"][rng.integers(2)]
        anchor = rng.normal(0.0, 0.003, 2)
        point = np.array([*rng.normal(0.0, 0.004, 2), rng.uniform(-0.012, 0.004)])
        vel = rng.normal(0.0, 0.03, 3) * (10.0 if rng.uniform() < 0.3 else 1.0)
        band = bool(rng.uniform() < 0.2)
        depth = None if rng.uniform() < 0.5 else float(rng.uniform(-0.002, 0.012))
        slope, share = float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.2, 1.0))
        cf, excess = contact_force(g, mode, anchor, point, vel, 0.0, band, depth, slope, share)
        force, dfp, dfv, pen, exc = core.contact_force(gp, 1 if mode == "stick" else 2, anchor,
                                                       point, vel, 0.0, band, depth, slope, share)
        seen.add((mode, bool(cf.force[2] > 0), excess))
        np.testing.assert_allclose(force, cf.force, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(dfp, cf.dF_dp, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(dfv, cf.dF_dv, rtol=1e-12, atol=1e-9)
        assert pen == cf.penetration and exc == excess
        d0, d1 = rng.uniform(-0.003, 0.003, 2)
        assert core.step_depth(d0, d1) == pytest.approx(step_depth(d0, d1), rel=1e-14, abs=1e-18)
    # both modes, in and out of the ground, a stick beyond mu_stick F_n
    assert {("stick", True, False), ("stick", True, True), ("slip", True, False),
            ("stick", False, False), ("slip", False, False)} <= seen, seen


@pytest.mark.parametrize("current_mode", [True, False])
def test_motor_current_matches(rng, current_mode):
    """actuators._drive_one and its port on random currents, commands, back-EMFs (beyond the bus)
    and steps, through every regime (loop, bus-saturated, current-limited): equal to 1e-12."""
    p = load_actuator_params("paper", "paper-300")
    R, L = p.sagittal_motor.resistance, p.sagittal_motor.inductance
    wc = 2 * math.pi * p.amplifier.current_bandwidth_hz
    vbus, imax = p.amplifier.bus_voltage, p.limit.sagittal_current
    core = compiled._load()
    for _ in range(3000):
        i0 = rng.uniform(-1, 1) * imax
        cmd = rng.uniform(-3, 3) * imax
        i_cmd = min(max(cmd, -imax), imax) if current_mode else cmd
        emf = rng.uniform(-120, 120)
        dt = float(rng.choice([5e-4, 1e-3, 3e-5, rng.uniform(1e-5, 2e-3)]))
        want = _drive_one(i0, i_cmd, emf, dt, R, L, wc, vbus, imax, current_mode)
        got = core.drive_current(i0, i_cmd, emf, dt, R, L, wc, vbus, imax, current_mode)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_friction_and_hard_stop_laws_match(robot, rng):
    """The gearbox friction (regularised Stribeck) and the hard stops (Plant._stops, with their
    Jacobians) of the core: equal to 1e-12 on random speeds and states, inside and beyond the
    stops."""
    acts = make_actuators(robot, "sea")
    core = compiled._load()
    speeds = np.concatenate([rng.normal(0, 0.01, 200), rng.normal(0, 3, 200), [0.0, 1e-9, -1e-9]])
    tau, dtau = acts._friction_torques(speeds.tolist())
    got = np.array([core.friction_torque(float(w), list(acts._friction)) for w in speeds])
    np.testing.assert_allclose(got[:, 0], tau, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got[:, 1], dtau, rtol=1e-12, atol=1e-15)
    plant = Plant(robot, PARAMS, backend="compiled")
    q0 = plant.initial_state(standing_configuration(robot)).q
    beyond = 0
    for _ in range(300):
        q = q0 + rng.normal(0, 0.8, q0.size)
        v = rng.normal(0, 0.05, q0.size)
        want = plant._stops(q, v)
        beyond += int(np.any(want[3] > 0))
        for a, b in zip(plant._core.core.stops(q, v), want):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert beyond > 100


def test_terrain_heights_match(robot):
    """Terrain heights of the core: flat, tiles (periodic, both sides of 0 and many laps out) and a
    CSV-like profile, at the breakpoints and between them: equal."""
    radius = 2.0
    tiles = random_tiles(radius, 1.037112, 0.2, seed=3)
    steps = PiecewiseTerrain((0.0, 1.5, 3.0), (0.0, 0.1, -0.05))
    x = np.concatenate([np.linspace(-40.0, 40.0, 4001), np.asarray(tiles.x_starts),
                        np.asarray(tiles.x_starts) + 2 * np.pi * radius, [1.5, 3.0, -1e-12]])
    for terrain in (FlatTerrain(0.07), tiles, steps):
        core = Plant(robot, QUIET, terrain, backend="compiled")._core.core
        got = np.array([core.terrain_height(float(v)) for v in x])
        np.testing.assert_array_equal(got, terrain.height(x))


# ------------------------------------------------------------------------------ the switch
class _Ramp(Terrain):
    """A terrain the compiled core does not know."""

    def height(self, x):
        return 0.01 * np.asarray(x) if np.ndim(x) else 0.01 * x

    def describe(self):
        return {"kind": "ramp"}


def test_backend_selection(robot, monkeypatch):
    """auto picks compiled when built; python and compiled on request; an unknown terrain makes
    auto fall back to python (with the reason) and compiled refuse; $ATRIAS_PLANT_BACKEND sets the
    default; unknown names are refused."""
    monkeypatch.delenv(compiled.BACKEND_ENV, raising=False)
    assert Plant(robot, QUIET).backend == "compiled"
    assert Plant(robot, QUIET, backend="python").backend == "python"
    ramp = Plant(robot, QUIET, _Ramp())
    assert ramp.backend == "python" and "_Ramp" in ramp.backend_reason
    with pytest.raises(compiled.CompiledCoreUnavailable, match="terrain _Ramp"):
        Plant(robot, QUIET, _Ramp(), backend="compiled")
    monkeypatch.setenv(compiled.BACKEND_ENV, "python")
    assert Plant(robot, QUIET).backend == "python"
    assert Plant(robot, QUIET, backend="compiled").backend == "compiled"
    monkeypatch.setenv(compiled.BACKEND_ENV, "fortran")
    with pytest.raises(PlantInputError, match=r"\$ATRIAS_PLANT_BACKEND = 'fortran'"):
        Plant(robot, QUIET)
    with pytest.raises(PlantInputError, match=r"backend = 'gpu': unknown plant backend"):
        Plant(robot, QUIET, backend="gpu")


def test_without_the_core_auto_warns_and_compiled_says_what_to_install(robot, monkeypatch):
    """When the core cannot be imported: auto uses the Python plant with one warning naming the
    compiler to install; compiled raises with the same hint."""
    from atrias_pin import compiled_core

    monkeypatch.setattr(compiled_core, "_module", None)
    monkeypatch.setattr(compiled_core, "_import_error", "ImportError: no module named _plant_core")
    monkeypatch.setattr(compiled, "_warned", False)
    monkeypatch.delenv(compiled.BACKEND_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match=r"not available .*apt-get install g\+\+"):
        plant = Plant(robot, QUIET)
    assert plant.backend == "python" and "not available" in plant.backend_reason
    with pytest.raises(compiled.CompiledCoreUnavailable, match=r"apt-get install g\+\+"):
        Plant(robot, QUIET, backend="compiled")
