"""Swing control: eqs. (6)-(8) targets against the four-bar forward kinematics, the cubics'
boundary values, the mirrors' geometry, and the PD law."""

import math

import numpy as np
import pytest

from atrias_pin.control.params import load_control_params
from atrias_pin.control.swing import (CubicTrajectory, SwingPD, alpha_joint_targets, alpha_leg_rates,
                                      apply_leg_limits, mirror_leg_angle, secondary_leg_length,
                                      segment_trajectory, virtual_leg_targets)
from atrias_pin.model import foot_in_hip_frame, leg_length_and_angle, swing_leg_targets, virtual_leg
from atrias_pin.smm import PAPER_POLICY

P = load_control_params()
# The geometry tests draw whole virtual legs of length l0 (~0.94 m from the hip): the preset's tuned
# swing length limit (0.93 m) would clip every draw, so they use the hardware code's limits.
SW = P.with_(swing={"leg_length_limits": (0.4, 0.97)}).swing
L0 = P.stance.rest_length
D = SW.com_hip_distance


def _to_world(x, z, pitch):
    """A torso-frame sagittal vector (x forward, z along the trunk) in the world frame: the trunk
    is pitched by theta (positive forward), so an angle phi from the trunk axis is phi + theta from
    the vertical."""
    return x * math.cos(pitch) + z * math.sin(pitch), -x * math.sin(pitch) + z * math.cos(pitch)


def test_targets_place_the_foot_on_the_virtual_leg(rng):
    """alpha* -> (theta_f*, theta_b*) by eqs. (6)-(8); then the foot by the four-bar forward
    kinematics (foot_in_hip_frame), expressed relative to the COM (d above the hip along the trunk):
    the virtual leg from the COM to that foot has angle alpha* and length l0, to 1e-9 (both a
    direct computation and through virtual_leg). Random alpha in [1.0, 1.9] rad, pitch +-0.3 rad,
    only draws inside the limits (checked: the limits did not act)."""
    n = 0
    for _ in range(20000):
        if n == 200:
            break
        alpha, pitch = rng.uniform(1.0, 1.9), rng.uniform(-0.3, 0.3)
        L, phi, tf, tb = alpha_joint_targets(alpha, pitch, SW, L0)
        Lu, phiu = leg_length_and_angle(tf, tb)
        raw_phi, raw_L = swing_leg_targets(alpha, L0, pitch, D)
        if abs(float(raw_L) - L) > 0 or abs(float(raw_phi) % (2 * math.pi) - phi) > 0:
            continue  # a limit acted
        n += 1
        assert float(Lu) == pytest.approx(L, abs=1e-12) and float(phiu) == pytest.approx(phi, abs=1e-12)
        fx, fz = foot_in_hip_frame(tf, tb)
        wx, wz = _to_world(float(fx), float(fz), pitch)
        rx, rz = wx - D * math.sin(pitch), wz - D * math.cos(pitch)  # foot relative to the COM
        assert math.atan2(-rz, rx) == pytest.approx(alpha, abs=1e-9)
        assert math.hypot(rx, rz) == pytest.approx(L0, abs=1e-9)
        a2, l2 = virtual_leg(Lu, phiu, pitch, D)
        assert float(a2) == pytest.approx(alpha, abs=1e-9) and float(l2) == pytest.approx(L0, abs=1e-9)
    assert n == 200, f"only {n} of 200 draws were inside the limits"


def test_generalised_targets_reduce_to_eqs_7_8_and_place_the_contact_point(rng):
    """virtual_leg_targets with the paper's COM offset d (sin theta, cos theta) is
    swing_leg_targets (eqs. 7-8) to 1e-12; with a measured COM offset and a foot radius r, the leg
    end (four-bar forward kinematics) minus (0, r) lies on the virtual leg (alpha, l0) from the COM
    (1e-9)."""
    for _ in range(50):
        alpha, pitch = rng.uniform(1.0, 2.0), rng.uniform(-0.3, 0.3)
        phi, L = virtual_leg_targets(alpha, L0, pitch, None, D)
        phi_ref, L_ref = swing_leg_targets(alpha, L0, pitch, D)
        assert float(L) == pytest.approx(float(L_ref), abs=1e-12)
        assert float(phi) == pytest.approx(float(phi_ref) % (2 * math.pi), abs=1e-12)
        offset = (rng.uniform(-0.05, 0.05), rng.uniform(0.08, 0.14))
        r = 0.02
        phi, L = virtual_leg_targets(alpha, L0, pitch, offset, foot_radius=r)
        half = math.acos(float(L))
        fx, fz = foot_in_hip_frame(float(phi) - half, float(phi) + half)
        wx, wz = _to_world(float(fx), float(fz), pitch)
        cx, cz = wx - offset[0], wz - r - offset[1]  # contact point relative to the COM
        assert math.atan2(-cz, cx) == pytest.approx(alpha, abs=1e-9)
        assert math.hypot(cx, cz) == pytest.approx(L0, abs=1e-9)


def test_limits_bound_every_command(rng):
    for _ in range(500):
        L, phi, tf, tb = apply_leg_limits(rng.uniform(0.1, 1.0), rng.uniform(1.5, 5.0), SW)
        assert SW.leg_length_limits[0] - 1e-12 <= L <= SW.leg_length_limits[1] + 1e-12
        assert math.radians(SW.front_deg[0]) - 1e-12 <= tf <= math.radians(SW.front_deg[1]) + 1e-12
        assert math.radians(SW.back_deg[0]) - 1e-12 <= tb <= math.radians(SW.back_deg[1]) + 1e-12
        Lc, phic = leg_length_and_angle(tf, tb)  # (L, phi) consistent with the clipped segments
        assert float(Lc) == pytest.approx(L, abs=1e-12) and float(phic) == pytest.approx(phi, abs=1e-12)


def test_target_rates_along_the_paper_policy():
    """(L*, phi*) rates and accelerations for alpha*(t) (the paper's polynomial, analytic rate and
    a central-difference acceleration) against second-order central differences in time of the
    targets themselves (step 1e-4 s: error ~1e-7)."""
    pitch = 0.05
    h = 1e-4
    for t in (0.0 + 2 * h, 0.1, 0.25):
        a = float(PAPER_POLICY(t))
        ad = float(PAPER_POLICY.rate(t))
        add = (float(PAPER_POLICY.rate(t + h)) - float(PAPER_POLICY.rate(t - h))) / (2 * h)
        (L, Ld, Ldd), (phi, phid, phidd) = alpha_leg_rates(a, ad, add, pitch, SW, L0)
        series = [alpha_joint_targets(float(PAPER_POLICY(t + k * h)), pitch, SW, L0)[:2] for k in (-1, 0, 1)]
        Ls, phis = np.array(series).T
        assert Ld == pytest.approx((Ls[2] - Ls[0]) / (2 * h), abs=1e-6)
        assert phid == pytest.approx((phis[2] - phis[0]) / (2 * h), abs=1e-6)
        assert Ldd == pytest.approx((Ls[2] - 2 * Ls[1] + Ls[0]) / h**2, abs=1e-3)
        assert phidd == pytest.approx((phis[2] - 2 * phis[1] + phis[0]) / h**2, abs=1e-3)


def test_segment_trajectory_by_finite_differences():
    """Eq. (6)'s rates and accelerations for L(t) = 0.8 + 0.1 sin 3t, phi(t) = pi + 0.3 sin 2t
    against central differences (step 1e-5: ~1e-9 on rates, ~1e-5 on accelerations)."""
    def leg(t):
        return (0.8 + 0.1 * math.sin(3 * t), 0.3 * math.cos(3 * t), -0.9 * math.sin(3 * t),
                math.pi + 0.3 * math.sin(2 * t), 0.6 * math.cos(2 * t), -1.2 * math.sin(2 * t))

    h = 1e-5
    for t in (0.1, 0.7, 1.3):
        (tf, tfd, tfdd), (tb, tbd, tbdd) = segment_trajectory(*leg(t))
        ang = [segment_trajectory(*leg(t + k * h)) for k in (-1, 0, 1)]
        for i, (x, xd, xdd) in enumerate(((tf, tfd, tfdd), (tb, tbd, tbdd))):
            s = [a[i][0] for a in ang]
            assert xd == pytest.approx((s[2] - s[0]) / (2 * h), abs=1e-8)
            assert xdd == pytest.approx((s[2] - 2 * s[1] + s[0]) / h**2, abs=1e-4)


def test_cubic_boundary_values_exactly(rng):
    """Positions and velocities at both ends equal the requested ones to round-off (1e-12), the
    acceleration is the derivative of the velocity (central difference, 1e-6), and the cubic is
    the unique one: numpy's polyfit through four of its points gives its coefficients back."""
    for _ in range(50):
        T = rng.uniform(0.05, 0.5)
        p0, v0, p1, v1 = rng.normal(size=(4, 2))
        c = CubicTrajectory(10.0, T, p0, v0, p1, v1)
        x, v, _ = c(10.0)
        np.testing.assert_allclose(x, p0, atol=1e-12)
        np.testing.assert_allclose(v, v0, atol=1e-12)
        x, v, _ = c(10.0 + T * (1 - 1e-15))
        np.testing.assert_allclose(x, p1, atol=1e-12)
        np.testing.assert_allclose(v, v1, atol=1e-10)
        h = 1e-6
        tm = 10.0 + 0.4 * T
        np.testing.assert_allclose(c(tm)[2], (c(tm + h)[1] - c(tm - h)[1]) / (2 * h), atol=1e-5)
        ts = np.linspace(0, T, 4)
        coef = np.polyfit(ts, [c(10.0 + s)[0][0] for s in ts], 3)
        np.testing.assert_allclose(coef, [c.a[0], c.b[0], c.c[0], c.d[0]], rtol=1e-6, atol=1e-9)
    after = CubicTrajectory(0.0, 0.1, [1.0], [0.5], [2.0], [0.0])(0.5)
    assert after[0][0] == 2.0 and after[2][0] == 0.0
    with pytest.raises(ValueError):
        CubicTrajectory(0.0, 0.0, 0, 0, 1, 0)


def test_mirrors_are_mirrors(rng):
    """The paper's mirror (phi_s = 2 pi - phi_p) reflects the foot about the trunk's centreline
    (torso-frame x -> -x, same leg length); "vertical" reflects it about the vertical through the
    hip (world x -> -x); CTRL-0315's wiring equals the trunk mirror at zero pitch and is off by the
    pitch otherwise (global angle 2 pi - gamma_p + theta)."""
    for _ in range(50):
        L, phi, th = rng.uniform(0.5, 0.95), rng.uniform(np.pi - 0.5, np.pi + 0.5), rng.uniform(-0.3, 0.3)
        half = math.acos(L)
        fx, fz = (float(x) for x in foot_in_hip_frame(phi - half, phi + half))
        ps = mirror_leg_angle(phi, th, "trunk")
        mx, mz = (float(x) for x in foot_in_hip_frame(ps - half, ps + half))
        assert (mx, mz) == pytest.approx((-fx, fz), abs=1e-12)
        pv = mirror_leg_angle(phi, th, "vertical")
        wx, wz = _to_world(fx, fz, th)
        vx, vz = _to_world(*(float(x) for x in foot_in_hip_frame(pv - half, pv + half)), th)
        assert (vx, vz) == pytest.approx((-wx, wz), abs=1e-12)
        pc = mirror_leg_angle(phi, th, "code")
        assert pc + th == pytest.approx(2 * np.pi - (phi + th) + th, abs=1e-12)
    assert mirror_leg_angle(3.0, 0.0, "code") == mirror_leg_angle(3.0, 0.0, "trunk")


def test_secondary_length():
    assert secondary_leg_length(0.95, SW) == 0.7
    code = P.with_(swing={"retraction": "code"}).swing
    assert secondary_leg_length(0.90, code) == pytest.approx(0.75)
    assert secondary_leg_length(0.99, code) == pytest.approx(0.80)
    assert secondary_leg_length(0.70, code) == pytest.approx(0.65)


def test_pd_law_and_notch_restart():
    """The PD law by hand (kp 3000, kd 120, I_r 3.75, a sign(thetadot*) + b per actuator); a SEA
    that becomes active starts its notch at steady state: a constant law passes unchanged from the
    first tick; inactive SEAs get 0."""
    pd = SwingPD(P)
    tgt, rate, acc = np.full(4, 3.0), np.array([1.0, -1.0, 0.0, 2.0]), np.full(4, 10.0)
    ang, vel = np.full(4, 2.99), np.zeros(4)
    a = np.array([P.sea.friction_coulomb[n] for n in ("left_front", "left_back", "right_front", "right_back")])
    b = np.array([P.sea.friction_offset[n] for n in ("left_front", "left_back", "right_front", "right_back")])
    expected = 3000 * 0.01 + 120 * rate + 3.75 * 10.0 + a * np.sign(rate) + b
    np.testing.assert_allclose(pd.raw(tgt, rate, acc, ang, vel), expected, rtol=1e-12)
    out = pd.step(tgt, rate, acc, ang, vel, active=[True, True, False, False])
    np.testing.assert_allclose(out[:2], expected[:2], rtol=1e-12)
    assert out[2] == 0.0 and out[3] == 0.0
    for _ in range(3):
        np.testing.assert_allclose(pd.step(tgt, rate, acc, ang, vel)[:2], expected[:2], rtol=1e-9)


def test_ideal_sources_track_through_the_sea_legs_response():
    """Ideal torque sources: the PD (ideal_kp, ideal_kd, no friction compensation) follows a
    reference model with the SEA leg's swing response, I_r x'' + kd x' + kp x = kp theta*. Its step
    response from rest equals the analytic under-damped one (omega_n = sqrt(kp / I_r), zeta =
    kd / (2 sqrt(kp I_r))) within the semi-implicit Euler's first-order error at omega_n dt ~ 0.03
    (2 % of the step asserted; measured 1.1 %); the reference starts at the measured angle and rate
    when a segment becomes active (no jump in the law)."""
    J = P.swing.segment_inertia
    pd = SwingPD(P, load_inertia=J)
    kp, kd, ir, dt = P.swing.kp, P.swing.kd, P.swing.reflected_inertia, P.timing.control_dt
    wn, zeta = math.sqrt(kp / ir), kd / (2 * math.sqrt(kp * ir))
    wd = wn * math.sqrt(1 - zeta**2)
    ang, vel = np.full(4, 2.5), np.zeros(4)
    target = np.full(4, 2.6)
    zero = np.zeros(4)
    # first active tick: the reference starts at the measured state (one Euler step towards the target)
    u0 = pd.step(target, zero, zero, ang, vel)
    x1 = pd.reference[0].copy()
    np.testing.assert_allclose(x1, 2.5 + dt**2 * kp / ir * 0.1, rtol=1e-12)
    np.testing.assert_allclose(u0, P.swing.ideal_kp * (x1 - ang) + P.swing.ideal_kd * pd.reference[1]
                               + J * kp / ir * 0.1, rtol=1e-12)
    worst = 0.0
    for k in range(2, 400):
        pd.step(target, zero, zero, ang, vel)
        t = k * dt
        exact = 2.6 - 0.1 * math.exp(-zeta * wn * t) * (math.cos(wd * t) + zeta * wn / wd * math.sin(wd * t))
        worst = max(worst, abs(pd.reference[0][0] - exact))
    assert worst < 0.02 * 0.1
    assert pd.kp == P.swing.ideal_kp and pd.kd == P.swing.ideal_kd


def test_reset_restarts_the_reference_at_the_measured_state():
    """After reset() the ideal-source reference starts again at the measured angle (a controller
    reused for a second run does not inherit the first run's reference)."""
    pd = SwingPD(P, load_inertia=P.swing.segment_inertia)
    zero = np.zeros(4)
    for _ in range(50):
        pd.step(np.full(4, 2.6), zero, zero, np.full(4, 2.5), zero)
    assert pd.reference[0][0] > 2.55
    pd.reset()
    pd.step(np.full(4, 1.0), zero, zero, np.full(4, 1.0), zero)
    np.testing.assert_allclose(pd.reference[0], 1.0, atol=1e-12)


@pytest.mark.parametrize("ideal", [False, True])
def test_compiled_swing_pd_equals_the_python_reference(monkeypatch, rng, ideal):
    """The swing PD's compiled kernel (SwingPDCore) against the Python reference
    ($ATRIAS_CONTROL_BACKEND = python) over 3000 ticks of random targets and measurements, the SEAs
    switching between active and inactive (the notch, and for ideal sources the reference model,
    restarting), target rates exactly zero on some ticks (sign 0), commands past the 300 N m limit,
    and a reset: 1e-10 N m (and the ideal reference's state to 1e-10). The same operations in the
    same order in double precision, so only round-off could differ (the gains multiply it by at most
    kp = 3000 N m/rad: ~1e-12 N m)."""
    from conftest import require_compiled_core

    require_compiled_core()
    inertia = P.swing.segment_inertia if ideal else None
    comp = SwingPD(P, 300.0, load_inertia=inertia)
    assert comp.backend == "compiled"
    monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", "python")
    ref = SwingPD(P, 300.0, load_inertia=inertia)
    assert ref.backend == "python"
    active = np.ones(4, dtype=bool)
    worst = 0.0
    saturated = switches = zero_rates = 0
    for k in range(3000):
        if k % 37 == 0:
            new = rng.random(4) < 0.6
            switches += int(np.sum(new != active))
            active = new
        target = 3.0 + 0.3 * np.sin(k * 1e-2 + np.arange(4)) + rng.normal(0, 0.02, 4)
        rate = rng.normal(0, 2.0, 4)
        if k % 11 == 0:
            rate[rng.integers(4)] = 0.0
            zero_rates += 1
        acc = rng.normal(0, 50.0, 4)
        angle = target + rng.normal(0, 0.05 if k % 5 else 0.3, 4)
        speed = rng.normal(0, 3.0, 4)
        if k == 1500:
            comp.reset()
            ref.reset()
        mask = None if k % 101 == 0 else active.copy()
        a = comp.step(target, rate, acc, angle, speed, mask)
        b = ref.step(target, rate, acc, angle, speed, mask)
        worst = max(worst, float(np.max(np.abs(a - b))))
        if ideal:
            worst = max(worst, float(np.max(np.abs(comp.reference - ref.reference))))
        saturated += int(np.sum(np.abs(b) == 300.0))
    assert worst <= 1e-10, worst
    assert switches > 50 and zero_rates > 100 and (ideal or saturated > 50), (switches, zero_rates, saturated)


def test_swing_pd_rejects_inputs_that_are_not_four_seas(monkeypatch):
    """Both backends raise ControlInputError for inputs that are not one number per SEA."""
    from atrias_pin.control._compiled import ControlInputError

    z = np.zeros(4)
    for backend in ("auto", "python"):
        monkeypatch.setenv("ATRIAS_CONTROL_BACKEND", backend)
        pd = SwingPD(P)
        assert pd.step([3.0] * 4, z, z, z, z, [True, False, True, False]).shape == (4,)
        with pytest.raises(ControlInputError, match="expected 4"):
            pd.step(np.zeros(3), z, z, z, z)
        with pytest.raises(ControlInputError, match="expected 4"):
            pd.step(z, z, z, z, z, [True, True])


def test_clearance_length_puts_the_foot_at_the_clearance():
    """clearance_length: at the returned length the foot (hip + L (sin g, cos g)) is exactly the
    clearance above the ground (1e-12 m); its rate is the finite difference of the length along a
    moving hip and a turning leg (central difference, h = 1e-6 s: error O(h^2) ~ 1e-11, bound 1e-7);
    a leg at or above the horizontal is not capped."""
    import math

    from atrias_pin.control.swing import clearance_length

    for H, g, c in ((0.8, math.pi, 0.2), (0.95, math.pi - 0.4, 0.1), (0.7, math.pi + 0.6, 0.0)):
        L, _ = clearance_length(H, g, c)
        assert abs((H + L * math.cos(g)) - c) < 1e-12  # foot height above the ground
        Hd, gd, h = -1.3, 2.1, 1e-6

        def at(s):
            return clearance_length(H + Hd * s, g + gd * s, c)[0]

        _, rate = clearance_length(H, g, c, Hd, gd)
        assert abs(rate - (at(h) - at(-h)) / (2 * h)) < 1e-7
    assert clearance_length(0.8, math.pi / 2, 0.2) == (math.inf, 0.0)


def test_ground_clearance_rule_keeps_the_secondary_foot_off_the_ground(robot, tmp_path):
    """Closed loop, the fig10 gait on flat ground at 700 N m from its flying start (3 s, SEA): with
    ``clearance_rule = "none"`` the secondary's foot, swinging under the hip during the primary's
    deep stance, comes within 1 cm of the ground (it scuffs); with ``"ground"`` and a 0.15 m
    clearance it stays above 0.10 m while the primary is on the ground (the rule's 0.15 m less the
    swing PD's tracking lag; measured -0.003 m and 0.113 m)."""
    import pandas as pd

    from atrias_pin.control import RunningController
    from atrias_pin.control.gaits import gait_control_params
    from atrias_pin.logs.configurations import log_configurations
    from atrias_pin.model.wholebody import foot_bottom_heights
    from atrias_pin.resolve import start_state
    from atrias_pin.sim import make_actuators, simulate
    from atrias_pin.smm import gait as smm_gait

    g = smm_gait("fig10")
    low = {}
    for rule, c in (("none", 0.0), ("ground", 0.15)):
        params = gait_control_params(load_control_params(), g).with_(swing={"clearance_rule": rule,
                                                                            "foot_clearance": c})
        ctrl = RunningController(robot, params=params, policy=g.policy, mode="run", actuators="sea",
                                 torque_limit=700.0, start="running", compiled_tick=False)
        q0, v0 = start_state(robot, "running", 0.0, g)
        simulate(robot, ctrl, "flat", duration=3.0, actuators=make_actuators(robot, "sea", "upgrade-700"),
                 initial_configuration=q0, initial_velocity=v0, out_dir=tmp_path / rule)
        log = pd.read_parquet(tmp_path / rule / "log.parquet").iloc[::5]
        _, Q = log_configurations(log, robot)
        heights = []
        for q, (_, row) in zip(Q, log.iterrows()):
            prim = "left" if row["ctrl.primary"] == 0.0 else "right"
            sec = "right" if prim == "left" else "left"
            if row[f"contact.{prim}"] != "none" and row["time"] > 0.2:
                heights.append(foot_bottom_heights(robot, q)[sec])
        low[rule] = min(heights)
    assert low["none"] < 0.01, low  # measured -0.003 m (in the ground: it scuffs)
    assert low["ground"] > 0.10, low  # measured 0.113 m
