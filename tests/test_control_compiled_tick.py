"""The compiled tick cannot silently diverge from the controller it stands for: its state is
read-only (a write raises a named error saying how to change it), a new policy reaches the core,
the rest of the configuration is fixed at construction, and an unsupported configuration warns once
naming what is unsupported. Also the closed-form rates of the swing targets against differences."""

import math
import warnings

import numpy as np
import pytest

from atrias_pin.control import compiled_tick
from atrias_pin.control.compiled_tick import CompiledTickStateError, CompiledTickWarning
from atrias_pin.control.params import ControllerConfigError, load_control_params
from atrias_pin.control.running import RunningController
from atrias_pin.control.swing import alpha_leg_rates, virtual_leg_targets
from atrias_pin.sim import FlatTerrain, make_actuators, simulate
from atrias_pin.smm import PAPER_POLICY, ConstantAnglePolicy, PolynomialPolicy


def _compiled(robot, **kw):
    from conftest import require_compiled_core

    require_compiled_core()
    c = RunningController(robot, start="running", torque_limit=300.0, **kw)
    assert c.backend == "compiled", c.compiled_tick_support()
    return c


def test_writing_the_compiled_state_raises_a_named_error(robot):
    """Each state attribute the core keeps (and a contact's phase) refuses a write with
    CompiledTickStateError (an AttributeError) that says how to change it; the value read is the
    core's, unchanged. The Python tick's state stays writable."""
    from atrias_pin.model import running_start
    from atrias_pin.interface import Measurement
    from atrias_pin.model import independent_coordinates

    c = _compiled(robot)
    start = running_start(robot)
    c.reset(Measurement(0.0, independent_coordinates(robot, start.q)))
    assert c.stage == "run"
    for name, value in (("stage", "hop"), ("primary", "right"), ("apex_time", 1.0), ("energy_offset", 3.0),
                        ("target_energy", 1.0), ("rest_length", 1.1), ("events", []), ("contacts", {})):
        with pytest.raises(CompiledTickStateError, match=r"reset\(measurement\).*compiled_tick=False") as err:
            setattr(c, name, value)
        assert name in str(err.value) and isinstance(err.value, AttributeError)
    assert c.stage == "run" and c.primary == "left"
    with pytest.raises(CompiledTickStateError, match="contacts\\['left'\\].phase"):
        c.contacts["left"].phase = "flight"
    py = RunningController(robot, start="running", compiled_tick=False)
    py.stage = "hop"
    assert py.stage == "hop"


def test_configuration_is_fixed_or_reaches_the_core(robot):
    """torque_limit, params, mode, ... and the blocks (sea, estimator, ...) raise
    ControllerConfigError after construction in either tick (the blocks and the core copied them); a
    new PolynomialPolicy reaches the compiled core; another policy class raises there (and is taken by
    the Python tick)."""
    c = _compiled(robot)
    for name, value in (("torque_limit", 200.0), ("mode", "hop"), ("params", load_control_params()),
                        ("actuators", "ideal"), ("start", "rest"), ("first_primary", "right"),
                        ("hop_energy", 600.0), ("sea", None), ("estimator", None)):
        with pytest.raises(ControllerConfigError, match=f"{name} = .*fixed at construction"):
            setattr(c, name, value)
    assert c.torque_limit == 300.0
    py = RunningController(robot, compiled_tick=False)
    with pytest.raises(ControllerConfigError, match="torque_limit"):
        py.torque_limit = 200.0
    with pytest.raises(CompiledTickStateError, match="PolynomialPolicy"):
        c.policy = ConstantAnglePolicy(1.9)
    py.policy = ConstantAnglePolicy(1.9)
    assert py.policy(0.1) == 1.9


class _SwitchPolicy:
    """Passes through to ``inner`` and gives it ``policy`` at tick ``at``."""

    def __init__(self, inner, policy, at):
        self.inner, self.name, self.policy, self.at, self.k = inner, inner.name, policy, at, 0
        self.measurements, self.commands = [], []

    def reset(self, m):
        self.measurements.append(m)
        self.inner.reset(m)

    def step(self, m):
        self.k += 1
        if self.k == self.at:
            self.inner.policy = self.policy
        self.measurements.append(m)
        cmd = self.inner.step(m)
        self.commands.append(np.array(cmd.torques))
        return cmd

    def signals(self):
        return self.inner.signals()


def test_a_new_policy_reaches_the_compiled_tick(robot):
    """The policy replaced mid-run (its angle + 0.05 rad, at 0.3 s): the compiled tick's commands
    equal the Python tick's given the same replacement and the same measurements (1e-9 N m, as the
    replay tests), and differ from a run that kept the old policy by newton-metres."""
    from atrias_pin.model import running_start

    c = PAPER_POLICY.coefficients.copy()
    c[-1] += 0.05
    new = PolynomialPolicy(c, switch_time=PAPER_POLICY.switch_time, final_angle=PAPER_POLICY.final_angle + 0.05)
    start = running_start(robot)
    rec = _SwitchPolicy(_compiled(robot), new, 300)
    simulate(robot, rec, FlatTerrain(), duration=0.8, actuators=make_actuators(robot, "sea", "paper-300"),
             initial_configuration=start.q, initial_velocity=start.v)
    want = np.array(rec.commands)

    def replay(ctrl):
        ctrl.reset(rec.measurements[0])
        out = []
        for k, m in enumerate(rec.measurements[1:], start=1):
            if k == 300 and ctrl is not None:
                ctrl.policy = new
            out.append(np.array(ctrl.step(m).torques))
        return np.array(out)

    got = replay(RunningController(robot, start="running", torque_limit=300.0, compiled_tick=False))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    kept = RunningController(robot, start="running", torque_limit=300.0, compiled_tick=False)
    kept.reset(rec.measurements[0])
    old = np.array([kept.step(m).torques for m in rec.measurements[1:]])
    assert np.abs(old - want).max() > 1.0


def test_an_unsupported_configuration_warns_once(robot, monkeypatch):
    """The first RunningController with the QP distribution warns (CompiledTickWarning naming the
    solver) and runs the Python tick; a second with the same configuration does not warn again; a
    Python tick asked for (compiled_tick=False) never warns."""
    from conftest import require_compiled_core

    require_compiled_core()
    monkeypatch.setattr(compiled_tick, "_warned", set())
    params = load_control_params().with_(distribution={"solver": "qp"})
    with pytest.warns(CompiledTickWarning, match="distribution solver 'qp'") as rec:
        c = RunningController(robot, params)
    assert len([w for w in rec if w.category is CompiledTickWarning]) == 1
    assert c.backend == "kernels"
    with warnings.catch_warnings():
        warnings.simplefilter("error", CompiledTickWarning)
        RunningController(robot, params)
        RunningController(robot, load_control_params().with_(stance={"dynamics": "lumped"}),
                          compiled_tick=False)


def test_target_rates_in_closed_form_against_differences():
    """alpha_leg_rates (closed form) against central differences of virtual_leg_targets along a
    cubic alpha(t), with a measured COM offset, a foot radius and a boom lever (the controller's
    case): rates to 1e-6, accelerations to 1e-3 (the differences' own error at h = 1e-4 s:
    truncation h^2 / 6 x the third derivative ~1e-7, round-off eps / h^2 ~ 2e-8)."""
    sw = load_control_params().swing
    l0, pitch, off, r, lever = 1.02, 0.07, (0.03, 0.11), 0.02, 1.04
    h = 1e-4

    def alpha(t):
        return 1.1 + 1.9 * t - 3.0 * t * t + 12.8 * t**3

    for t in (0.02, 0.12, 0.25, 0.32):
        a, ad, add = alpha(t), 1.9 - 6.0 * t + 38.4 * t * t, -6.0 + 76.8 * t
        (L, Ld, Ldd), (phi, phid, phidd) = alpha_leg_rates(a, ad, add, pitch, sw, l0, com_offset=off,
                                                           foot_radius=r, lever=lever)
        phis, Ls = virtual_leg_targets(np.array([alpha(t - h), a, alpha(t + h)]), l0, pitch, off,
                                       foot_radius=r, lever=lever)
        assert L == pytest.approx(Ls[1], abs=1e-15) and phi == pytest.approx(phis[1], abs=1e-15)
        assert Ld == pytest.approx((Ls[2] - Ls[0]) / (2 * h), abs=1e-6)
        assert phid == pytest.approx((phis[2] - phis[0]) / (2 * h), abs=1e-6)
        assert Ldd == pytest.approx((Ls[2] - 2 * Ls[1] + Ls[0]) / h**2, abs=1e-3)
        assert phidd == pytest.approx((phis[2] - 2 * phis[1] + phis[0]) / h**2, abs=1e-3)
        assert abs(Ldd) > 0.05 and abs(phidd) > 0.5  # the terms compared are not zero
    assert math.isfinite(L)
