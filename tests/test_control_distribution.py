"""Torque distribution: the paper's nine-case closed form against brute force, the ProxSuite QP
against the closed form and eq. (4), and the QP's torques on the full model."""

import numpy as np
import pytest

from atrias_pin.control.distribution import (CANDIDATES, StanceQP, distribute_segment_torques,
                                             distribute_torques)
from atrias_pin.model import full_velocity, random_configuration, solve_stance_inverse_dynamics, stance_terms


def _grid_best(a, b, s, l1, l2, n=801):
    """Brute force: the objective on an n x n grid of the square |x1| + |x2| <= s (the feasible set
    |x1 +- x2| <= s), spacing h = 2 s / (n - 1)."""
    x = np.linspace(-s, s, n)
    X1, X2 = np.meshgrid(x, x, indexing="ij")
    f = -l1 * (X1 - a) ** 2 - l2 * (X2 - b) ** 2
    f[np.abs(X1) + np.abs(X2) > s * (1 + 1e-12)] = -np.inf
    k = np.unravel_index(np.argmax(f), f.shape)
    return f[k], X1[k], X2[k], x[1] - x[0]


def test_closed_form_is_feasible_and_optimal_against_a_grid(rng):
    """Random targets, limits and weights (saturated and not): the closed form's point is feasible,
    no grid point beats it (to 1e-9 relative: round-off), and it is within the grid's resolution of
    the best grid point: the objective gap is at most what one grid step costs,
    |grad f| h sqrt 2 + max(lambda) h^2, and the points within 2 h (+ 2 % of s where the optimum
    is flat along an edge; it is unique, so they must approach each other as h -> 0)."""
    cases = set()
    for _ in range(300):
        s = rng.uniform(50, 700)
        a, b = rng.normal(scale=s, size=2)
        l1, l2 = rng.choice([10.0, 1.0, rng.uniform(0.1, 20)]), rng.choice([1.0, rng.uniform(0.1, 20)])
        d = distribute_torques(a, b, s, l1, l2)
        cases.add(d.case)
        assert abs(d.x1 + d.x2) <= s * (1 + 1e-12) and abs(d.x1 - d.x2) <= s * (1 + 1e-12)
        assert d.tau_front == pytest.approx(d.x1 + d.x2) and d.tau_back == pytest.approx(d.x1 - d.x2)
        fg, g1, g2, h = _grid_best(a, b, s, l1, l2)
        scale = max(1.0, abs(fg))
        assert d.objective >= fg - 1e-9 * scale
        grad = 2 * max(l1, l2) * (abs(g1 - a) + abs(g2 - b))
        assert d.objective - fg <= grad * h * np.sqrt(2) + max(l1, l2) * h * h + 1e-9 * scale
        assert np.hypot(d.x1 - g1, d.x2 - g2) < 2 * h + 0.02 * s
    # the random inputs reached the interior, all four edges and vertices
    assert {"interior", "edge f+", "edge f-", "edge b+", "edge b-"} <= cases
    assert any(c.startswith("vertex") for c in cases) and cases <= set(CANDIDATES)


def test_closed_form_simple_cases():
    """By hand: inside the limits nothing changes; pure leg force beyond the limit is cut to the
    edge; with lambda1 >> lambda2 the hip torque share is kept and the leg force gives way."""
    d = distribute_torques(50.0, 100.0, 300.0)
    assert (d.x1, d.x2, d.case) == (50.0, 100.0, "interior")
    d = distribute_torques(0.0, 400.0, 300.0)  # tau_f = 400, tau_b = -400: vertex (0, s)
    assert (d.x1, d.x2, d.case) == (0.0, 300.0, "vertex x2+")
    d = distribute_torques(100.0, 300.0, 300.0, hip_weight=1e6, leg_force_weight=1.0)
    assert d.x1 == pytest.approx(100.0, abs=1e-3) and d.x2 == pytest.approx(200.0, abs=1e-3)
    d = distribute_segment_torques(350.0, -50.0, 300.0, 10.0, 1.0)  # tau_f over the limit
    assert d.tau_front == pytest.approx(300.0, abs=1e-12) and d.case == "edge f+"
    with pytest.raises(ValueError, match="limit"):
        distribute_torques(0.0, 0.0, 0.0)


def _terms(robot, rng, side):
    q = random_configuration(robot, rng, max_spring_deflection=0.0)
    v = full_velocity(robot, rng.normal(scale=0.5, size=13))
    return stance_terms(robot, q, v, side)


def test_qp_equals_the_closed_form(robot, rng):
    """One warm-started QP object over 60 random stance states, GRF targets and limits from 0.3 to
    1.5 times the unconstrained peak torque: its torques equal the closed form's to 1e-8 N m
    (measured: 1e-10; eps_abs = 1e-11 on the residuals), it solves, and its 7 equations of eq. (4)
    hold to 1e-9."""
    qp = StanceQP(10.0, 1.0)
    saturated = 0
    for i in range(60):
        t = _terms(robot, rng, "left" if i % 2 else "right")
        F = np.array([rng.normal(scale=150), rng.uniform(100, 1500)])
        tau_star = solve_stance_inverse_dynamics(t, F).tau
        s = rng.uniform(0.3, 1.5) * np.max(np.abs(tau_star))
        d = distribute_segment_torques(*tau_star, s, 10.0, 1.0)
        r = qp.solve(t, F, s)
        assert r.status == "PROXQP_SOLVED"
        np.testing.assert_allclose(r.tau, [d.tau_front, d.tau_back], atol=1e-8)
        assert r.residual < 1e-9
        saturated += d.saturated
        if not d.saturated:  # unconstrained: the GRF is the requested one
            np.testing.assert_allclose(r.force, F, atol=1e-7)
    assert 10 < saturated < 55


def test_qp_unconstrained_reproduces_eq4(robot, rng):
    """With a limit far above the torques the QP is eq. (4): accelerations, torques and the GRF of
    solve_stance_inverse_dynamics to 1e-8 (direct solve vs the solver's tolerance)."""
    qp = StanceQP()
    for i in range(10):
        t = _terms(robot, rng, "left")
        F = np.array([rng.normal(scale=100), rng.uniform(200, 1200)])
        sol = solve_stance_inverse_dynamics(t, F)
        r = qp.solve(t, F, 1e5)
        np.testing.assert_allclose(r.tau, sol.tau, atol=1e-8)
        np.testing.assert_allclose(r.ydd, sol.ydd, atol=1e-8)
        np.testing.assert_allclose(r.force, F, atol=1e-8)


def test_qp_force_reproduces_its_torques_through_eq4(robot, rng):
    """Saturated: the QP's GRF F is the one its torques produce: eq. (4) solved at that F gives the
    QP's torques back (1e-8), and F differs from the request."""
    qp = StanceQP()
    t = _terms(robot, rng, "right")
    F = np.array([80.0, 1400.0])
    tau_star = solve_stance_inverse_dynamics(t, F).tau
    r = qp.solve(t, F, 0.5 * np.max(np.abs(tau_star)))
    np.testing.assert_allclose(solve_stance_inverse_dynamics(t, r.force).tau, r.tau, atol=1e-8)
    assert np.linalg.norm(r.force - F) > 50.0
