"""Optimal force-torque distribution under the motor torque limits (paper III-B1).

The two segment torques of a leg are written tau_f = x1 + x2, tau_b = x1 - x2 with
x1 = tau_H / 2 (half the hip torque) and x2 = F_l l_s sin(rho/2) (the leg force's share). Given the
unconstrained targets (x1*, x2*) and the torque limit s, the paper maximises

    f(x1, x2) = -lambda1 (x1 - x1*)^2 - lambda2 (x2 - x2*)^2   s.t.  |x1 + x2| <= s, |x1 - x2| <= s

(lambda1 = 10 weighs the hip torque, lambda2 = 1 the leg force: CTRL-0315). Two solvers:

* :func:`distribute_torques`: the paper's closed form. The first-order and complementary-slackness
  conditions give nine candidates: the interior point (x1*, x2*), the minimiser on each of the four
  edges x1 + sigma x2 = c (sigma = +-1, c = +-s) of the feasible square, and its four vertices
  (+-s, 0), (0, +-s). The best feasible candidate is the optimum (the problem is strictly convex, so
  its unique optimum is one of them).
* :class:`StanceQP`: the constrained stance inverse dynamics as *one* quadratic program (ProxSuite's
  dense ProxQP), unknowns zeta = [ydd (5), tau (2), F (2)]:

      minimise   lambda1 (x1(tau) - x1*)^2 + lambda2 (x2(tau) - x2*)^2
      subject to M ydd - S tau - J^T F = h,   J ydd = -Jdot ydot      (the 7 rows of eq. (4))
                 -s <= tau_f <= s,  -s <= tau_b <= s                  (the run's torque limits)

  with (x1*, x2*) from the unconstrained solve of eq. (4) at the desired GRF F*. Why F is an
  unknown: with F fixed, the 7 equations determine z = (ydd, tau) uniquely (the 7x7 matrix of eq. (4)
  is invertible away from the straight-leg singularity), so there would be nothing left to trade off
  and a saturated torque would make the problem infeasible. Freeing F (2 unknowns) leaves exactly a
  2-dimensional family: every torque pair tau is reached by one GRF F(tau) (the map is affine and
  invertible), so the QP is the closed form's problem in disguise: its tau is the same optimum, and
  its F is the GRF those torques will produce with the foot held. The QP object is kept between ticks
  and warm-started with the previous result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.stance import stance_kkt

try:  # LAPACK's dgesv without numpy.linalg's per-call checks (a 7 x 7 solve: ~1 us against ~4)
    from scipy.linalg.lapack import dgesv as _dgesv
except ImportError:  # pragma: no cover - scipy is a dependency
    _dgesv = None


def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``numpy.linalg.solve(A, b)`` for a small square float system (the same LAPACK routine,
    dgesv, and the same LinAlgError for a singular A)."""
    if _dgesv is not None:
        _, _, x, info = _dgesv(A, b)
        if info == 0:
            return x
    return np.linalg.solve(A, b)


#: Names of the nine candidates of the closed form.
CANDIDATES = ("interior", "edge f+", "edge f-", "edge b+", "edge b-",
              "vertex x1+", "vertex x1-", "vertex x2+", "vertex x2-")


@dataclass(frozen=True)
class Distribution:
    """Result of the distribution: (x1, x2), the segment torques tau_f = x1 + x2 and tau_b = x1 - x2
    (N m), the objective f (<= 0), the candidate ``case`` that won, and ``saturated``."""

    x1: float
    x2: float
    tau_front: float
    tau_back: float
    objective: float
    case: str

    @property
    def saturated(self) -> bool:
        return self.case != "interior"


def distribute_torques(x1_target: float, x2_target: float, limit: float, hip_weight: float = 10.0,
                       leg_force_weight: float = 1.0) -> Distribution:
    """The paper's nine-case closed form (III-B1). ``x1_target`` = tau_H*/2 and ``x2_target`` =
    F_l* l_s sin(rho/2) (N m), ``limit`` s (N m, > 0; ``inf`` for ideal sources without a limit: then
    the targets themselves), ``hip_weight`` lambda1 and ``leg_force_weight`` lambda2 (> 0). See the
    module docstring."""
    x1, x2, objective, case = _distribute(x1_target, x2_target, limit, hip_weight, leg_force_weight)
    return Distribution(x1, x2, x1 + x2, x1 - x2, objective, case)


_EDGES = (("edge f+", 1.0, 1.0), ("edge f-", 1.0, -1.0), ("edge b+", -1.0, 1.0), ("edge b-", -1.0, -1.0))


def _distribute(x1_target, x2_target, limit, hip_weight=10.0, leg_force_weight=1.0):
    """:func:`distribute_torques` as (x1, x2, objective, case) (the controller's per-tick call)."""
    a, b, s = float(x1_target), float(x2_target), float(limit)
    l1, l2 = float(hip_weight), float(leg_force_weight)
    isfinite = math.isfinite
    if (not (s > 0 and l1 > 0 and l2 > 0) or math.isnan(s)
            or not (isfinite(a) and isfinite(b) and isfinite(l1) and isfinite(l2))):
        raise ValueError(f"distribute_torques: limit = {limit!r} must be > 0 (inf: no limit), "
                         f"hip_weight = {hip_weight!r} and leg_force_weight = {leg_force_weight!r} "
                         f"finite and > 0; targets ({x1_target!r}, {x2_target!r}) finite")
    if math.isinf(s):
        return a, b, 0.0, "interior"
    tol = 1e-12 * s
    st = s + tol
    # feasible(x1, x2): |x1 + x2| <= s + tol and |x1 - x2| <= s + tol; cost: l1 (x1 - a)^2 + l2 (x2 - b)^2
    if abs(a + b) <= st and abs(a - b) <= st:  # the interior candidate wins whenever it is feasible
        return a, b, 0.0, "interior"
    best = None
    inv = 1.0 / l1 + 1.0 / l2
    # edges x1 + sigma x2 = c: "f" edges bound tau_f = x1 + x2, "b" edges tau_b = x1 - x2
    for name, sigma, sc in _EDGES:
        c = sc * s
        mu = (c - a - sigma * b) / inv
        x1, x2 = a + mu / l1, b + sigma * mu / l2
        if abs(x1 + x2) <= st and abs(x1 - x2) <= st:
            cost = l1 * (x1 - a) ** 2 + l2 * (x2 - b) ** 2
            if best is None or cost < best[0]:
                best = (cost, name, x1, x2)
    for name, x1, x2 in (("vertex x1+", s, 0.0), ("vertex x1-", -s, 0.0), ("vertex x2+", 0.0, s),
                         ("vertex x2-", 0.0, -s)):
        cost = l1 * (x1 - a) ** 2 + l2 * (x2 - b) ** 2
        if best is None or cost < best[0]:
            best = (cost, name, x1, x2)
    c, name, x1, x2 = best
    # snap to the active constraint(s) exactly (round-off of the edge formula)
    if name.startswith("edge f"):
        x2 = math.copysign(s, x1 + x2) - x1
    elif name.startswith("edge b"):
        x2 = x1 - math.copysign(s, x1 - x2)
    return x1, x2, -(l1 * (x1 - a) ** 2 + l2 * (x2 - b) ** 2), name


def distribute_segment_torques(tau_front: float, tau_back: float, limit: float, hip_weight: float = 10.0,
                               leg_force_weight: float = 1.0) -> Distribution:
    """:func:`distribute_torques` from desired segment torques (N m): x1* = (tau_f + tau_b)/2,
    x2* = (tau_f - tau_b)/2."""
    return distribute_torques(0.5 * (tau_front + tau_back), 0.5 * (tau_front - tau_back), limit,
                              hip_weight, leg_force_weight)


@dataclass(frozen=True)
class QPSolution:
    """Result of :class:`StanceQP`: accelerations ``ydd`` (5), segment torques ``tau`` (2, N m), the
    GRF ``force`` (2, N) they produce, the unconstrained targets ``tau_target`` and
    ``force_target``, the solver ``status`` (name), ``iterations`` and the 7-equation residual."""

    ydd: np.ndarray
    tau: np.ndarray
    force: np.ndarray
    tau_target: np.ndarray
    force_target: np.ndarray
    status: str
    iterations: int
    residual: float

    @property
    def x1(self) -> float:
        return 0.5 * float(self.tau[0] + self.tau[1])

    @property
    def x2(self) -> float:
        return 0.5 * float(self.tau[0] - self.tau[1])


class StanceQP:
    """The torque-limited stance inverse dynamics as one ProxSuite QP (see the module docstring).

    ``hip_weight`` lambda1, ``leg_force_weight`` lambda2; ``eps_abs`` the solver's absolute
    tolerance on the residuals. One ``proxsuite.proxqp.dense.QP`` (9 unknowns, 7 equalities, 2
    inequalities) lives in the object: the first :meth:`solve` initialises it, later ones update
    its matrices and warm-start from the previous result.
    """

    def __init__(self, hip_weight: float = 10.0, leg_force_weight: float = 1.0, eps_abs: float = 1e-11,
                 update_preconditioner: bool = False):
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self.hip_weight, self.leg_force_weight = float(hip_weight), float(leg_force_weight)
        if not (self.hip_weight > 0 and self.leg_force_weight > 0):
            raise ValueError(f"hip_weight = {hip_weight!r}, leg_force_weight = {leg_force_weight!r}: "
                             "must be > 0")
        self.qp = proxsuite.proxqp.dense.QP(9, 7, 2)
        self.qp.settings.eps_abs = eps_abs
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.max_iter = 1000
        self.qp.settings.verbose = False
        self.initialized = False
        self.update_preconditioner = bool(update_preconditioner)
        # constant parts: objective Hessian on tau, selection of tau in the inequalities
        e1, e2 = np.array([0.5, 0.5]), np.array([0.5, -0.5])
        self._e1, self._e2 = e1, e2
        H = np.zeros((9, 9))
        H[5:7, 5:7] = 2.0 * (self.hip_weight * np.outer(e1, e1) + self.leg_force_weight * np.outer(e2, e2))
        self.H = H
        self.C = np.zeros((2, 9))
        self.C[0, 5] = self.C[1, 6] = 1.0
        self.A = np.zeros((7, 9))
        self.b = np.zeros(7)
        self.g = np.zeros(9)
        self._bounds = None  # (limit, lower, upper) of the inequalities

    def solve(self, terms, force_target, limit: float) -> QPSolution:
        """Solve for the stance ``terms`` (:class:`~atrias_pin.model.StanceTerms` or anything with
        M, h, J, Jdot_v, S), the desired GRF ``force_target`` [F_x*, F_y*] (N) and the torque limit
        ``limit`` s (N m)."""
        F = np.asarray(force_target, dtype=float).reshape(2)
        s = float(limit)
        K, rhs0, B = stance_kkt(terms)
        z = solve(K, rhs0 + B @ F)
        tau_t = z[5:]
        x1t, x2t = float(self._e1 @ tau_t), float(self._e2 @ tau_t)
        A, b, g = self.A, self.b, self.g
        A[:5, :5] = terms.M
        A[:5, 5:7] = -terms.S
        A[:5, 7:9] = -terms.J.T
        A[5:, :5] = terms.J
        b[:5] = terms.h
        b[5:] = -terms.Jdot_v
        g[5:7] = -2.0 * (self.hip_weight * x1t * self._e1 + self.leg_force_weight * x2t * self._e2)
        if self._bounds is None or self._bounds[0] != s:
            self._bounds = (s, np.array([-s, -s]), np.array([s, s]))
        _, lo, up = self._bounds
        qp = self.qp
        if not self.initialized:
            # the first solve starts from the equality-constrained guess: ProxSuite 0.8 crashes
            # (segfault) when asked to warm start before any result exists
            qp.init(self.H, g, A, b, self.C, lo, up)
            qp.solve()
            qp.settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self.initialized = True
        else:
            qp.update(g=g, A=A, b=b, l=lo, u=up, update_preconditioner=self.update_preconditioner)
            qp.solve()
        x = qp.results.x.copy()
        res = float(np.abs(A @ x - b).max())
        info = qp.results.info
        out = object.__new__(QPSolution)  # the frozen dataclass's __init__ costs microseconds
        out.__dict__.update(ydd=x[:5], tau=x[5:7], force=x[7:9], tau_target=tau_t.copy(), force_target=F.copy(),
                            status=info.status.name, iterations=int(info.iter), residual=res)
        return out


__all__ = ["Distribution", "distribute_torques", "distribute_segment_torques", "QPSolution", "StanceQP",
           "CANDIDATES"]
