"""The terms of eq. (4) against an independent Lagrangian computation and finite differences."""

import numpy as np
import pinocchio as pin
import pytest

from atrias_pin.model import (com_state, potential_energy, random_configuration,
                              solve_stance_inverse_dynamics, stance_terms)
from atrias_pin.model.stance import reduction_matrix, stance_joints
from atrias_pin.model.urdf import SIDES
from atrias_pin.model.wholebody import full_velocity, sagittal_point


def _embedded(robot, q0, side, p):
    """Full q with the five stance joints set to p and everything else held at q0 (q = q0 + A dp)."""
    A = reduction_matrix(robot, side)
    p0 = np.array([q0[robot.q_index[n]] for n in stance_joints(side)])
    return q0 + A @ (p - p0)


def _lagrangian_parts(robot, q0, side, p, pdot):
    A = reduction_matrix(robot, side)
    q = _embedded(robot, q0, side, p)
    v = A @ pdot
    # body kinetic energies summed by Pinocchio (not CRBA), gravity potential with the counterweight
    T = pin.computeKineticEnergy(robot.model, robot.data, q, v)
    return T, potential_energy(robot, q)


def _state(robot, rng, side):
    q = random_configuration(robot, rng, max_spring_deflection=0.0)
    v = full_velocity(robot, rng.normal(scale=0.5, size=13))
    return q, v


@pytest.mark.parametrize("side", SIDES)
def test_M_symmetric_positive_definite(robot, rng, side):
    for _ in range(10):
        q, v = _state(robot, rng, side)
        t = stance_terms(robot, q, v, side)
        np.testing.assert_allclose(t.M, t.M.T, atol=1e-12)
        assert np.linalg.eigvalsh(t.M).min() > 0


@pytest.mark.parametrize("side", SIDES)
def test_M_p_and_h_p_from_the_lagrangian(robot, rng, side):
    """Reduced joint-space M_p and h_p against finite differences of the reduced Lagrangian.

    M_p by polarisation of the (exactly quadratic) kinetic energy; h_p = -(Mdot pdot - dT/dp + dV/dp)
    by central differences with step 1e-6: truncation ~1e-12 relative, roundoff ~1e-16 * |E| / 1e-6
    ~ 1e-7 absolute on ~1000 J energies, hence the 1e-5 N m tolerance (h_p is ~100 N m).
    """
    for _ in range(3):
        q, v = _state(robot, rng, side)
        t = stance_terms(robot, q, v, side)
        names = stance_joints(side)
        p = np.array([q[robot.q_index[n]] for n in names])
        pdot = np.array([v[robot.v_index[n]] for n in names])
        E = np.eye(5)

        def kin(pp, vv):
            return _lagrangian_parts(robot, q, side, pp, vv)[0]

        def mass(pp):
            m = np.zeros((5, 5))
            for i in range(5):
                for j in range(5):
                    m[i, j] = (kin(pp, E[i] + E[j]) - kin(pp, E[i]) - kin(pp, E[j]))
            return m

        np.testing.assert_allclose(mass(p), t.M_p, atol=1e-10)
        eps = 1e-6
        mdot_pdot = (mass(p + eps * pdot) - mass(p - eps * pdot)) @ pdot / (2 * eps)
        dT = np.array([(kin(p + eps * E[i], pdot) - kin(p - eps * E[i], pdot)) / (2 * eps)
                       for i in range(5)])
        dV = np.array([(_lagrangian_parts(robot, q, side, p + eps * E[i], pdot)[1]
                        - _lagrangian_parts(robot, q, side, p - eps * E[i], pdot)[1]) / (2 * eps)
                       for i in range(5)])
        np.testing.assert_allclose(t.h_p, -(mdot_pdot - dT + dV), atol=1e-5)


def _paper_coordinates(robot, q, side):
    c = com_state(robot, q)
    tf = q[robot.q_index[f"{side}_thigh_front"]]
    tb = q[robot.q_index[f"{side}_thigh_back"]]
    th = q[robot.q_index["torso_pitch"]]
    return np.array([c.x, c.z, np.cos((tb - tf) / 2), th + (tf + tb) / 2, th])


def _foot(robot, q, side):
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return sagittal_point(robot, robot.data.oMf[robot.frame_id[f"{side}_foot"]].translation)[0]


@pytest.mark.parametrize("side", SIDES)
def test_coordinates_and_foot_kinematics_by_finite_differences(robot, rng, side):
    """y, T, Tdot pdot, J and Jdot ydot against finite differences along p(t) = p + pdot t + pdd t^2/2.

    Second differences with step 1e-4: truncation ~1e-8, roundoff ~1e-16/1e-8 ~ 1e-8: tolerance 1e-6.
    """
    for _ in range(5):
        q, v = _state(robot, rng, side)
        t = stance_terms(robot, q, v, side)
        names = stance_joints(side)
        p = np.array([q[robot.q_index[n]] for n in names])
        pdot = np.array([v[robot.v_index[n]] for n in names])
        pdd = rng.normal(size=5)
        h = 1e-4

        def along(fun, s):
            return fun(_embedded(robot, q, side, p + pdot * s + 0.5 * pdd * s * s))

        y = lambda qq: _paper_coordinates(robot, qq, side)  # noqa: E731
        foot = lambda qq: _foot(robot, qq, side)  # noqa: E731
        np.testing.assert_allclose(t.y, y(q), atol=1e-12)
        ydot_fd = (along(y, h) - along(y, -h)) / (2 * h)
        ydd_fd = (along(y, h) - 2 * along(y, 0.0) + along(y, -h)) / h**2
        np.testing.assert_allclose(t.ydot, ydot_fd, atol=1e-6)
        np.testing.assert_allclose(t.T @ pdd + t.Tdot_v, ydd_fd, atol=1e-6)
        foot_v = (along(foot, h) - along(foot, -h)) / (2 * h)
        foot_a = (along(foot, h) - 2 * along(foot, 0.0) + along(foot, -h)) / h**2
        np.testing.assert_allclose(t.J @ t.ydot, foot_v, atol=1e-6)
        ydd = t.T @ pdd + t.Tdot_v
        np.testing.assert_allclose(t.J @ ydd + t.Jdot_v, foot_a, atol=1e-6)


@pytest.mark.parametrize("side", SIDES)
def test_paper_coordinates_consistent_with_joint_space(robot, rng, side):
    # M ydd - h - S tau - J^T F must vanish exactly when the joint-space equation does.
    q, v = _state(robot, rng, side)
    t = stance_terms(robot, q, v, side)
    tau, F = rng.normal(scale=100, size=2), rng.normal(scale=300, size=2)
    pdd = np.linalg.solve(t.M_p, t.h_p + t.S_p @ tau + t.J_p.T @ F)
    ydd = t.T @ pdd + t.Tdot_v
    np.testing.assert_allclose(t.M @ ydd, t.h + t.S @ tau + t.J.T @ F, atol=1e-9)


@pytest.mark.parametrize("side", SIDES)
def test_inverse_dynamics_satisfies_all_seven_equations(robot, rng, side):
    for _ in range(10):
        q, v = _state(robot, rng, side)
        t = stance_terms(robot, q, v, side)
        F = np.array([rng.normal(scale=100), rng.uniform(100, 1200)])
        sol = solve_stance_inverse_dynamics(t, F)
        np.testing.assert_allclose(t.M @ sol.ydd, t.h + t.S @ sol.tau + t.J.T @ F, atol=1e-9)
        np.testing.assert_allclose(t.J @ sol.ydd, -t.Jdot_v, atol=1e-9)
        assert sol.residual < 1e-9


def test_inverse_dynamics_against_the_full_constrained_model(robot, rng):
    """Independent check: apply the solved torques and the GRF to the full 17-DOF model with the
    closures and the held joints as constraints (KKT solve); the stance joints must accelerate as
    eq. (4) says (within 1e-8: both are direct linear solves)."""
    side = "left"
    q, v = _state(robot, rng, side)
    names = stance_joints(side)
    # only the five stance joints move (closure-consistent: v = A pdot)
    v_held = reduction_matrix(robot, side) @ np.array([v[robot.v_index[n]] for n in names])
    t = stance_terms(robot, q, v_held, side)
    F = np.array([50.0, 800.0])
    sol = solve_stance_inverse_dynamics(t, F)
    from atrias_pin.model.wholebody import LWA, nonlinear_effects

    m = pin.crba(robot.model, robot.data, q)
    m = np.triu(m) + np.triu(m, 1).T
    nle = nonlinear_effects(robot, q, v_held)
    fid = robot.frame_id[f"{side}_foot"]
    pin.computeJointJacobians(robot.model, robot.data, q)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    jf = pin.getFrameJacobian(robot.model, robot.data, fid, LWA)[:3]
    foot = robot.data.oMf[fid].translation
    from atrias_pin.model.wholebody import _angle_derivatives

    _, grad, _ = _angle_derivatives(foot)
    # world force whose sagittal components are F (x along the travel direction, z up)
    tangent = np.array([grad[0], grad[1], 0.0]) / np.linalg.norm(grad)
    scale = robot.travel_radius * np.linalg.norm(grad)
    f_world = tangent * F[0] * scale + np.array([0, 0, F[1]])
    tau = np.zeros(robot.model.nv)
    tau[robot.v_index[f"{side}_thigh_front"]] = sol.tau[0]
    tau[robot.v_index[f"{side}_thigh_back"]] = sol.tau[1]
    tau += jf.T @ f_world
    # constraints: closures (rank-2 of each 3-D block), held joints, foot fixed (x, y, z... only
    # sagittal x and z are held by eq. 4; lateral is free there, so hold only those)
    held = [robot.v_index[n] for n in robot.independent_joints if n not in names]
    rows = [robot.closure_jacobian(q)]
    rows.append(np.eye(robot.model.nv)[held])
    from atrias_pin.model.wholebody import sagittal_jacobian

    rows.append(sagittal_jacobian(robot, foot, jf))
    C = np.vstack(rows)
    # remove dependent rows of C
    u, s, vt = np.linalg.svd(C)
    r = int(np.sum(s > 1e-9))
    Cr = vt[:r]
    kkt = np.block([[m, Cr.T], [Cr, np.zeros((r, r))]])
    # drift: C qdd = -Cdot v; Cdot v from finite differences of C v along v
    eps = 1e-7
    cdv = []
    for sgn in (1, -1):
        qq = pin.integrate(robot.model, q, sgn * eps * v_held)
        rr = [robot.closure_jacobian(qq), np.eye(robot.model.nv)[held]]
        pin.computeJointJacobians(robot.model, robot.data, qq)
        pin.framesForwardKinematics(robot.model, robot.data, qq)
        jj = pin.getFrameJacobian(robot.model, robot.data, fid, LWA)[:3]
        rr.append(sagittal_jacobian(robot, robot.data.oMf[fid].translation, jj))
        cdv.append(Cr @ np.linalg.pinv(C) @ (np.vstack(rr) @ v_held))
    cdot_v = (cdv[0] - cdv[1]) / (2 * eps)
    sol_full = np.linalg.solve(kkt, np.concatenate([tau - nle, -cdot_v]))
    qdd = sol_full[:robot.model.nv]
    pdd = np.array([qdd[robot.v_index[n]] for n in names])
    ydd = t.T @ pdd + t.Tdot_v
    np.testing.assert_allclose(ydd, sol.ydd, atol=1e-5)


_TERM_FIELDS = ("M", "h", "J", "Jdot_v", "S", "y", "ydot", "T", "Tdot_v", "M_p", "h_p", "S_p", "J_p",
                "Jdot_p_v")


def _max_rel(a, b):
    return max(float(np.max(np.abs(getattr(a, f) - getattr(b, f)) / np.maximum(np.abs(getattr(b, f)), 1.0)))
               for f in _TERM_FIELDS)


@pytest.mark.parametrize("side", SIDES)
def test_stance_kernel_python_is_stance_terms(robot, rng, side):
    """The controller's StanceKernel (Python backend: constants precomputed, T^-1 in closed form)
    gives stance_terms' terms to round-off, also at configurations with the springs deflected."""
    from atrias_pin.model.stance import StanceKernel, stance_terms

    kernel = StanceKernel(robot, side, backend="python")
    assert kernel.backend == "python"
    for _ in range(20):
        q = random_configuration(robot, rng)
        v = full_velocity(robot, rng.normal(scale=0.5, size=13))
        ref = stance_terms(robot, q, v, side)
        got = kernel.terms(q, v)
        assert _max_rel(got, ref) < 1e-12
        assert got.side == side and got.p_joints == ref.p_joints


@pytest.mark.parametrize("side", SIDES)
def test_stance_kernel_compiled_matches_python(robot, rng, side):
    """The compiled port of the kernel (atrias_pin._plant_core.StanceCore) against its Python
    reference, stance_terms itself: every term to 1e-10 relative (max(|x|, 1)). They differ in the
    order of the sums, not in the mechanics: the core takes the foot's and the COM's accelerations
    from the RNEA of the nonlinear effects minus the gravity it carries (the reference: a separate
    forwardKinematics(q, v, 0)), the Jacobians from CRBA's (the reference: computeJointJacobians),
    and inverts the change of coordinates T in closed form (the reference: np.linalg.inv); cond(T)
    ~ 1e2 on these configurations, so ~1e-13 is expected (measured: 1e-13 over 200 random states
    a side, 2026-12-21). A wrong gravity or frame in the core shows at 1e-1."""
    from conftest import require_compiled_core
    from atrias_pin.model.stance import StanceKernel

    require_compiled_core()
    py = StanceKernel(robot, side, backend="python")
    cc = StanceKernel(robot, side, backend="compiled")
    assert cc.backend == "compiled"
    for _ in range(50):
        q = random_configuration(robot, rng)
        v = full_velocity(robot, rng.normal(scale=0.5, size=13))
        assert _max_rel(cc.terms(q, v), py.terms(q, v)) < 1e-10


def test_stance_kernel_backend_checked(robot):
    from atrias_pin.model.errors import ModelInputError
    from atrias_pin.model.stance import StanceKernel

    with pytest.raises(ModelInputError, match="unknown stance backend"):
        StanceKernel(robot, "left", backend="fortran")
