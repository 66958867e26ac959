"""The SMM's stance from a given touchdown state (smm.stance_from_touchdown), against the stride
integrator, the vertical bounce in closed form and energy conservation."""

import math

import numpy as np
import pytest

from atrias_pin.smm import PAPER_PARAMS, PAPER_POLICY, SMMParameterError, SMMStateError, stance_from_touchdown, stride
from atrias_pin.smm.dynamics import stance_energy

P = PAPER_PARAMS
L0 = P.rest_length


@pytest.mark.parametrize("apex, speed, ground", [(1.057112, 1.5, 0.0), (1.10, 1.3, 0.03), (1.02, 1.7, -0.04)])
def test_equals_the_stride_take_off(apex, speed, ground):
    """From stride()'s touchdown state, the take-off equals stride()'s (a second integration: stride
    splits the stance at maximum compression and starts from its own touchdown search) to 1e-9,
    and the stance lasts as long."""
    r = stride(P, apex, speed, ground, PAPER_POLICY)
    assert r.ok, r.reason
    x, y, vx, vy = r.touchdown_state
    a = r.touchdown_angle
    s = stance_from_touchdown(P, (-L0 * math.cos(a), y - ground), (vx, vy))
    assert s.ok and s.contact_time == 0.0
    to = r.takeoff_state
    np.testing.assert_allclose(s.takeoff_velocity, (to.vx, to.vy), atol=1e-9)
    assert s.takeoff_position[1] == pytest.approx(to.y - ground, abs=1e-9)
    assert s.duration == pytest.approx(to.time - r.touchdown_time, abs=1e-9)
    assert s.max_compression == pytest.approx(r.max_compression, abs=1e-9)


def test_vertical_bounce_in_closed_form():
    """Dropped straight down on the leg: harmonic about y_e = l0 - m g / k at omega = sqrt(k/m);
    the stance lasts (2 pi - 2 phi) / omega with tan phi = -v0 / (omega s), s = m g / k, and
    returns the touchdown speed upwards (1e-9)."""
    v0 = -1.1
    s = stance_from_touchdown(P, (0.0, L0), (0.0, v0))
    w = math.sqrt(P.stiffness / P.mass)
    sg = P.mass * P.gravity / P.stiffness
    phi = math.atan2(-v0 / w, sg)
    assert s.ok
    assert s.duration == pytest.approx((2 * math.pi - 2 * phi) / w, abs=1e-9)
    np.testing.assert_allclose(s.takeoff_velocity, (0.0, -v0), atol=1e-9)
    amplitude = math.hypot(sg, v0 / w)
    assert s.max_compression == pytest.approx(sg + amplitude, abs=1e-9)
    assert s.peak_force == pytest.approx(P.stiffness * (sg + amplitude), rel=1e-9)


def test_flight_before_the_spring_engages():
    """A leg longer than l0 and shortening: the COM flies until the leg is l0 (the ballistic time
    in closed form), then the stance is the one from that state."""
    y0, v0 = L0 + 0.02, -0.8
    t_c = (v0 + math.sqrt(v0 * v0 + 2 * P.gravity * (y0 - L0))) / P.gravity
    s = stance_from_touchdown(P, (0.0, y0), (0.0, v0))
    assert s.contact_time == pytest.approx(t_c, abs=1e-10)
    later = stance_from_touchdown(P, (0.0, L0), (0.0, v0 - P.gravity * t_c))
    assert s.duration == pytest.approx(t_c + later.duration, abs=1e-9)
    np.testing.assert_allclose(s.takeoff_velocity, later.takeoff_velocity, atol=1e-9)
    away = stance_from_touchdown(P, (0.3, 1.0), (1.5, 0.4))  # |p| > l0 and extending
    assert away.outcome == "no_contact" and math.isnan(away.duration)


def test_conserves_energy_and_falls_when_it_must():
    """The take-off energy equals the touchdown energy (rel 1e-10); too slow to pass over the foot
    falls back."""
    a, vx, vy = 1.3, 1.4, -0.7
    p = (-L0 * math.cos(a), L0 * math.sin(a))
    s = stance_from_touchdown(P, p, (vx, vy))
    e0 = stance_energy(P, (*p, vx, vy), 0.0)
    e1 = stance_energy(P, (*s.takeoff_position, *s.takeoff_velocity), 0.0)
    assert e1 == pytest.approx(e0, rel=1e-10)
    back = stance_from_touchdown(P, p, (0.1, -0.7))
    assert back.outcome == "fell" and "fell back" in back.reason


@pytest.mark.parametrize("kw, err, text", [
    (dict(position=(0.1, -0.2), velocity=(1.0, -0.5)), SMMStateError, "above the foot"),
    (dict(position=(0.1, float("nan")), velocity=(1.0, -0.5)), SMMStateError, "position[1]"),
    (dict(position=(0.1,), velocity=(1.0, -0.5)), SMMStateError, "position="),
    (dict(position=(0.1, 1.0), velocity="fast"), SMMStateError, "velocity="),
    (dict(position=(0.1, 1.0), velocity=(1.0, -0.5), stiffness=-1.0), SMMParameterError, "stiffness"),
    (dict(position=(0.1, 1.0), velocity=(1.0, -0.5), max_time=0.0), SMMParameterError, "max_time"),
])
def test_bad_input_is_named(kw, err, text):
    with pytest.raises(err, match=__import__("re").escape(text)):
        stance_from_touchdown(P, **kw)
