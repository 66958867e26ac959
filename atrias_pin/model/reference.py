"""Reference integration of the robot's dynamics in minimal (independent) coordinates.

The four-bar closures of ATRIAS are parallelograms, so the full configuration is a *linear* function
of the independent coordinates: q = A q_ind and v = A v_ind exactly, A = ``robot.independent_matrix``
(17 x 13), constant. The closure constraints then hold identically and the equations of motion in the
independent coordinates are, without any constraint force or stabilisation,

    M_ind(q) a_ind = A^T (tau - h(q, v)),    M_ind = A^T M(q) A,

with M the joint-space inertia (armature included: Pinocchio 4's ``crba`` adds ``model.armature``)
and h = C(q, v) v + g(q) Pinocchio's nonlinear effects (counterweight weight included by default).
Held joints are removed from the independent set (their column of A is dropped), which welds them
at their initial angle exactly. Integrated with SciPy's ``solve_ivp`` (DOP853 by default): a second,
independent method next to a simulator's own integrator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.linalg import cho_factor, cho_solve

from .._validate import finite_number
from ..errors import AtriasRuntimeError
from .errors import ModelInputError
from .wholebody import check_q, check_robot, check_v, counterweight_force


class ReferenceIntegrationError(AtriasRuntimeError):
    """solve_ivp failed (message included)."""


def _symmetric(m: np.ndarray) -> np.ndarray:
    return np.triu(m) + np.triu(m, 1).T


def integrate_passive(robot, q0, v0, duration: float, held: Sequence[str] = (),
                      rtol: float = 1e-10, atol: float | None = None, *, t_eval=None,
                      method: str = "DOP853", counterweight: bool = True,
                      generalized_force: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
                      | None = None, consistency_tolerance: float = 1e-9,
                      max_step: float = np.inf):
    """Integrate M a + h = tau in the independent coordinates, with the ``held`` joints welded.

    Parameters
    ----------
    q0, v0:
        Initial full configuration (rad, nq = 17) and velocity (rad/s, nv = 17). Both must be of the
        form A x (closures satisfied) within ``consistency_tolerance`` (rad, rad/s), and the held
        joints must have zero velocity.
    duration:
        Integration time (s), > 0.
    held:
        Independent joints (names in ``robot.independent_joints``) kept at their initial angle.
    rtol, atol:
        solve_ivp tolerances; ``atol`` defaults to ``rtol * 1e-2`` (rad and rad/s).
    t_eval:
        Output times (s) in [0, duration]; default: the integrator's own steps.
    counterweight:
        Include the counterweight's weight in ``"force"`` mode (``wholebody.counterweight_force``).
    generalized_force:
        Optional ``tau(t, q, v)`` (N m per joint, nv) applied in addition (default: none, passive).

    Returns
    -------
    (times, q, v): times (n,) in s, q (n, nq) in rad, v (n, nv) in rad/s, full coordinates.
    """
    check_robot(robot)
    model = robot.model
    data = model.createData()
    names = list(robot.independent_joints)
    a_full = np.asarray(robot.independent_matrix, dtype=float)
    duration = finite_number("duration", duration, minimum=0.0, min_inclusive=False, unit="s",
                             error=ModelInputError)
    rtol = finite_number("rtol", rtol, minimum=0.0, min_inclusive=False, error=ModelInputError)
    atol = rtol * 1e-2 if atol is None else finite_number("atol", atol, minimum=0.0,
                                                          min_inclusive=False, error=ModelInputError)
    if isinstance(held, str):
        held = (held,)
    unknown = [h for h in held if h not in names]
    if unknown:
        raise ModelInputError(f"held = {tuple(held)}: {unknown} are not independent joints; "
                              f"allowed: {names}")
    q0 = check_q(robot, q0, "q0")
    v0 = check_v(robot, v0, "v0")
    x0 = np.array([q0[robot.q_index[n]] for n in names])
    xd0 = np.array([v0[robot.v_index[n]] for n in names])
    for label, full, x in (("q0", q0, x0), ("v0", v0, xd0)):
        gap = float(np.max(np.abs(a_full @ x - full)))
        if gap > consistency_tolerance:
            raise ModelInputError(f"{label} violates the closures: |A x - {label}| = {gap:.3g} "
                             f"(allowed <= {consistency_tolerance}); build it with full_configuration"
                             " / full_velocity")
    for h in held:
        if xd0[names.index(h)] != 0.0:
            raise ModelInputError(f"held joint {h!r} has velocity {xd0[names.index(h)]} rad/s in v0; "
                             "a held joint must start at rest (0)")
    free = [i for i, n in enumerate(names) if n not in held]
    a_free = a_full[:, free]
    q_held = a_full[:, [i for i in range(len(names)) if i not in free]] @ \
        x0[[i for i in range(len(names)) if i not in free]]
    nf = len(free)

    def rhs(t, y):
        q = a_free @ y[:nf] + q_held
        v = a_free @ y[nf:]
        mass = _symmetric(pin.crba(model, data, q))
        h = pin.nonLinearEffects(model, data, q, v)
        if counterweight:
            h = h - counterweight_force(robot, q)
        tau = np.zeros(model.nv) if generalized_force is None else \
            np.asarray(generalized_force(t, q, v), dtype=float)
        m_ind = a_free.T @ mass @ a_free
        acc = cho_solve(cho_factor(m_ind), a_free.T @ (tau - h))
        return np.concatenate([y[nf:], acc])

    y0 = np.concatenate([x0[free], xd0[free]])
    sol = solve_ivp(rhs, (0.0, float(duration)), y0, method=method, rtol=rtol, atol=atol,
                    t_eval=t_eval, max_step=max_step)
    if not sol.success:
        raise ReferenceIntegrationError(f"solve_ivp ({method}) failed: {sol.message}")
    q = (a_free @ sol.y[:nf]).T + q_held
    v = (a_free @ sol.y[nf:]).T
    return sol.t, q, v
