"""The hop stage's Raibert placement (control.stages): the fixed gain, and ``hop.deadbeat_share``'s
gain from the linearised spring-mass stance, checked against the SMM's own stride map."""

import math

import pytest
from scipy.optimize import brentq

from atrias_pin.control.params import ControlParameterError, load_control_params
from atrias_pin.control.stages import hop_placement_angle, placement_gain, stance_duration_estimate
from atrias_pin.smm import ConstantAnglePolicy
from atrias_pin.smm.dynamics import stride
from atrias_pin.smm.params import SMMParams


def test_fixed_gain_by_default():
    """deadbeat_share = 0 (the preset): k = placement_gain whatever the stride, and the angle is
    acos((v T_s / 2 + k (v - v*)) / l0) by hand."""
    p = load_control_params()
    assert p.hop.deadbeat_share == 0.0
    for stride_time in (None, 0.3, 0.67, 1.2):
        assert placement_gain(p, 0.4, stride_time, 5.9) == p.hop.placement_gain
    v, ts, vd, l0 = 0.6, 0.4, 0.444, p.stance.rest_length
    expected = math.acos((v * ts / 2 + 0.2 * (v - vd)) / l0)
    assert hop_placement_angle(v, ts, vd, p) == pytest.approx(expected, abs=1e-15)
    assert hop_placement_angle(v, ts, vd, p, 0.67, 5.9) == pytest.approx(expected, abs=1e-15)


def test_deadbeat_share_gain_by_hand():
    """k = beta / (w sinh(w T_s)), w^2 = g T_c / (T_s l0); the fixed gain without a stride; the
    short-stance limit beta l0 / (g T_c); beta outside [0, 2] refused."""
    p = load_control_params().with_(hop={"deadbeat_share": 0.5})
    g, ts, tc, l0 = 5.900428, 0.4, 0.67, p.stance.rest_length
    w = math.sqrt(g * tc / (ts * l0))
    assert placement_gain(p, ts, tc, g) == pytest.approx(0.5 / (w * math.sinh(w * ts)), rel=1e-14)
    assert placement_gain(p, ts, None, g) == p.hop.placement_gain
    assert placement_gain(p, 1e-6, tc, g) == pytest.approx(0.5 * l0 / (g * tc), rel=1e-5)
    x = 0.6 * ts / 2 + placement_gain(p, ts, tc, g) * (0.6 - 0.444)
    assert hop_placement_angle(0.6, ts, 0.444, p, tc, g) == pytest.approx(math.acos(x / l0), abs=1e-15)
    with pytest.raises(ControlParameterError, match="deadbeat_share"):
        load_control_params().with_(hop={"deadbeat_share": -0.1})


@pytest.mark.parametrize("apex", [1.09, 1.06])
def test_gain_is_the_smm_deadbeat_gain(apex):
    """On the SMM (the robot's m, k0, l0 and g_red; numerical stride map, not the linearisation):
    at the neutral angle of a 0.44 m/s hop, the rule's gain with beta = 1 is 1 / (dv / dx_foot)
    within 10 %, and Raibert's placement with it removes at least 80 % of a 0.1 m/s speed error
    in one stride (beta = 0.5: half of it, within 0.1)."""
    pc = load_control_params()
    g, l0 = pc.energy.gravity, pc.stance.rest_length
    smm = SMMParams(mass=pc.energy.mass, stiffness=pc.stance.stiffness, rest_length=l0, gravity=g)
    v = 0.44

    def run(speed, angle):
        return stride(smm, apex, speed, 0.0, ConstantAnglePolicy(angle))

    neutral = brentq(lambda a: run(v, a).apex_speed - v, 1.45, 1.55, xtol=1e-12)
    r = run(v, neutral)
    assert r.ok
    tc = r.apex_time  # apex to apex: the stride (a periodic hop)
    flight = math.sqrt(2.0 * (apex - l0 * math.sin(neutral)) / g)
    ts = tc - 2.0 * flight
    xn = l0 * math.cos(neutral)
    d = 1e-3
    dvdx = (run(v, math.acos((xn + d) / l0)).apex_speed - run(v, math.acos((xn - d) / l0)).apex_speed) / (2 * d)
    p1 = pc.with_(hop={"deadbeat_share": 1.0})
    k1 = placement_gain(p1, ts, tc, g)
    assert k1 * -dvdx == pytest.approx(1.0, abs=0.1)
    # the stride map: v = v* + 0.1, the foot at the neutral point (of this speed) + k (v - v*)
    for beta, left in ((1.0, 0.0), (0.5, 0.5)):
        p = pc.with_(hop={"deadbeat_share": beta})
        k = placement_gain(p, ts, tc, g)
        v0 = v + 0.1
        n0 = brentq(lambda a: run(v0, a).apex_speed - v0, 1.40, 1.55, xtol=1e-12)
        angle = math.acos(min(max((l0 * math.cos(n0) + k * (v0 - v)) / l0, -0.9), 0.9))
        err = run(v0, angle).apex_speed - v
        assert err / 0.1 == pytest.approx(left, abs=0.2 if beta == 1.0 else 0.1), (beta, err)


def test_deadbeat_share_runs_the_python_tick(robot):
    """The compiled tick has the fixed gain only: deadbeat_share > 0 reports itself unsupported
    (the Python tick runs it); 0 stays compiled."""
    from conftest import require_compiled_core
    from atrias_pin.control.running import RunningController

    require_compiled_core()
    p = load_control_params()
    assert RunningController(robot, mode="hop", params=p).backend == "compiled"
    c = RunningController(robot, mode="hop", params=p.with_(hop={"deadbeat_share": 0.5}))
    assert c.backend in ("kernels", "mixed") and "deadbeat_share" in c.compiled_tick_support()


def test_stance_average():
    """T_s the mean of the last n stances (n = 1, the preset: the last one); n a whole number >= 1."""
    assert load_control_params().hop.stance_average == 1
    d = [0.2, 0.43, 0.36, 0.45]
    assert stance_duration_estimate(d, 1) == 0.45
    assert stance_duration_estimate(d, 2) == pytest.approx(0.405, abs=1e-15)
    assert stance_duration_estimate(d, 3) == pytest.approx((0.43 + 0.36 + 0.45) / 3, abs=1e-15)
    assert stance_duration_estimate([0.2], 2) == 0.2
    for bad in (0, 1.5, True):
        with pytest.raises(ControlParameterError, match="stance_average"):
            load_control_params().with_(hop={"stance_average": bad})


def test_stance_average_runs_the_python_tick(robot):
    """stance_average > 1 is not in the compiled tick: it reports itself unsupported."""
    from conftest import require_compiled_core
    from atrias_pin.control.running import RunningController

    require_compiled_core()
    c = RunningController(robot, mode="hop", params=load_control_params().with_(hop={"stance_average": 2}))
    assert c.backend in ("kernels", "mixed") and "stance_average" in c.compiled_tick_support()
