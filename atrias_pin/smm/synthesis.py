"""Deadbeat swing-leg policies alpha*(t) of the spring-mass model (paper section II, refs. [9], [14]).

Idea.  From a target apex (y0, v0) the model falls ballistically; where it lands (the ground height h)
fixes when it lands.  For every h of a range, find the touchdown angle alpha_h that brings the model back
to the target apex in one stride.  Touching down at alpha_h needs the foot at height h,
y0 - g t^2/2 - l0 sin(alpha_h) = h, so the touchdown time is

    t_h = sqrt(2 (y0 - h - l0 sin(alpha_h)) / g).

The pairs (t_h, alpha_h) are a time-based policy: a leg that holds alpha*(t_h) = alpha_h at every t_h
lands at the deadbeat angle of whatever ground it meets, without observing the ground (the policy is
valid if t_h is monotonic in h, which is checked).

Targets per energy reference (see :mod:`atrias_pin.smm.dynamics` for the dynamics of each):

- ``"conserved"``: energy E = m (v0^2/2 + g y0) is constant in the world frame; the target is the same
  absolute apex height y0 (and then, by energy conservation, the same speed v0);
- ``"ground"``: stance restores the energy relative to the landing ground to E_sys = m (v0^2/2 + g y0);
  the target is the apex y0 *above the landing ground*, absolute h + y0 (and then speed v0).

Branches.  Where more than one touchdown angle returns the target (a steep and a flat branch of the
apex map), the synthesis follows one branch continuously in h, starting from the ground height closest
to 0: ``branch="flat"`` (default) starts on the smallest angle, ``"steep"`` on the largest.  The paper's
policy lives on the flat branch: at PAPER_PARAMS, flat ground and the paper's apex the only, and so the
flattest, angle that returns the apex is 77.61 deg, which is where the paper's polynomial touches down
(77.61 deg at t = 0.1223 s; its fixed point).  At the paper's parameters the apex map is monotonic in the
angle over the whole feasible range, so the two branches coincide.

Numerics.  For each h a batched scan over angles brackets the roots of apex(alpha) - target, then a
vectorised Illinois (regula falsi) iteration refines all brackets at once with the batched RK4 strides
(:func:`atrias_pin.smm.batch.stride_batch`, 200 RK4 steps per spring half period) to 1e-10 m.  The nodes are interpolated by a C2 cubic spline
alpha*(t).  The deadbeat angle is also solved at the midpoints between nodes (not used by the spline) to
report the interpolation residual in angle, and the spline policy is run at those midpoints to report
the apex error it gives there.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import finite_array, finite_number, integer
from .batch import APEX, stride_batch
from .dynamics import check_energy_reference
from .errors import SMMGroundRangeError, SMMParameterError, SMMStateError, SMMSynthesisError
from .params import SMMParams, check_params
from .policies import SplinePolicy

__all__ = ["DeadbeatPolicy", "deadbeat_policy", "apex_deadbeat_policy", "deadbeat_angles", "check_ground_range"]


class DeadbeatPolicy(SplinePolicy):
    """A synthesized deadbeat policy: a :class:`~atrias_pin.smm.policies.SplinePolicy` plus its design.

    Attributes (SI):
        disturbance: ``"ground"`` (from :func:`deadbeat_policy`) or ``"apex"`` (from
            :func:`apex_deadbeat_policy`).
        time_window: (t_start, t_end) [s] covered by the nodes; the stride holds alpha(t_start) before.
        ground_range: the requested ground range [m].
        ground_range_covered: (h_min, h_max) [m], the ground heights actually covered (a deadbeat angle
            exists and t_h is monotonic).
        node_ground, node_times, node_angles: the synthesized nodes (h [m], t_h [s], alpha_h [rad]),
            ordered by time.
        fit_residual: max |spline - deadbeat angle| [rad] at the midpoints between nodes.
        midpoint_apex_error: max |apex - target| [m] the spline policy gives at those midpoints.
        apex_height, apex_speed, energy_reference, system_energy [J], branch: the design inputs.
    """

    def __init__(self, times, angles, **design):
        super().__init__(times, angles)
        for key, value in design.items():
            setattr(self, key, value)

    def target_apex(self, ground_height):
        """The apex height [m] this policy aims at after landing on ``ground_height`` [m]."""
        h = np.asarray(ground_height, dtype=float)
        return self.apex_height + (h if self.energy_reference == "ground" else 0.0 * h)

    def polynomial_fit(self, degree: int = 3):
        """Least-squares polynomial alpha(t) through the nodes, like the paper's cubic.

        Returns:
            (coefficients highest power first [rad/s^k], max residual at the nodes [rad]).
        """
        c = np.polyfit(self.node_times, self.node_angles, degree)
        res = float(np.max(np.abs(np.polyval(c, self.node_times) - self.node_angles)))
        return c, res

    def __repr__(self) -> str:
        if getattr(self, "disturbance", "ground") == "apex":
            lo, hi = self.apex_range_covered
            what = f"apex heights covered [{lo:.4f}, {hi:.4f}] m at E_sys {self.system_energy:.2f} J"
        else:
            lo, hi = self.ground_range_covered
            what = f"energy_reference={self.energy_reference!r}, ground covered [{lo:.4f}, {hi:.4f}] m"
        return (
            f"DeadbeatPolicy({getattr(self, 'disturbance', 'ground')}: target apex ({self.apex_height} m, "
            f"{self.apex_speed} m/s), {what}, t in [{self.time_window[0]:.4f}, {self.time_window[1]:.4f}] s, "
            f"{self.node_times.size} nodes, fit residual {self.fit_residual:.2e} rad)"
        )


def check_ground_range(ground_range) -> tuple[float, float]:
    """Validate a ground range (low, high) [m]: two finite numbers with low < high."""
    try:
        lo, hi = (float(v) for v in ground_range)
    except (TypeError, ValueError):
        raise SMMGroundRangeError(
            f"ground_range={ground_range!r} is not a pair (low, high) of heights in m"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise SMMGroundRangeError(f"ground_range={ground_range!r} must hold finite heights [m]")
    if not lo < hi:
        raise SMMGroundRangeError(
            f"ground_range={ground_range!r} is empty or inverted; it must be (low, high) with low < high [m]"
        )
    return lo, hi


def _targets(apex_height, ground, energy_reference):
    ground = np.asarray(ground, dtype=float)
    return apex_height + (ground if energy_reference == "ground" else 0.0 * ground)


def _solve_angles(params, y0s, v0s, hs, targets, coord, coord_ref, energy_reference, branch, n_angles, steps, tol):
    """Touchdown angles returning each stride (y0s, v0s onto hs) to its target apex; arrays (n,).

    ``coord`` orders the strides for the branch tracking (ground height or apex height); tracking
    starts at the entry closest to ``coord_ref``.
    """
    l0, g = params.rest_length, params.gravity
    nh = hs.size
    # --- scan: angles from 10 deg to just below the apex-touchdown limit (or vertical).  Half the angles
    # uniform in alpha, half uniform in touchdown time (dense near the top, where the touchdown happens
    # right after the apex and the apex map changes fast).
    a_top = np.minimum(np.arcsin(np.clip((y0s - hs) / l0, 0.0, 1.0)), 0.5 * math.pi) - 1e-6
    a_low = math.radians(10.0)
    n_a = n_angles // 2
    n_t = n_angles - n_a
    grid_a = a_low + np.outer(np.maximum(a_top - a_low, 0.0), np.linspace(0.0, 1.0, n_a))
    drop_low = np.maximum(y0s - hs - l0 * math.sin(a_low), 0.0)
    t_low = np.sqrt(2.0 * drop_low / g)
    t_grid = np.outer(t_low, np.linspace(0.0, 1.0, n_t + 2)[1:-1])
    sin_t = np.clip((y0s - hs)[:, None] - 0.5 * g * t_grid**2, 0.0, l0) / l0
    grid_t = np.minimum(np.arcsin(sin_t), a_top[:, None])
    grid = np.sort(np.concatenate([grid_a, grid_t], axis=1), axis=1)  # (nh, n_angles)
    rep = lambda a: np.repeat(a, n_angles)  # noqa: E731
    res = stride_batch(
        params,
        rep(y0s),
        rep(v0s),
        rep(hs),
        touchdown_angle=grid.ravel(),
        energy_reference=energy_reference,
        steps_per_half_period=steps,
    )
    F = (res.apex_height - rep(targets)).reshape(nh, n_angles)
    F[res.outcome.reshape(nh, n_angles) != APEX] = np.nan
    sign_change = np.isfinite(F[:, :-1]) & np.isfinite(F[:, 1:]) & (np.sign(F[:, :-1]) * np.sign(F[:, 1:]) <= 0)
    sign_change &= ~((F[:, :-1] == 0) & (F[:, 1:] == 0))
    # --- branch choice: follow one branch from the entry nearest the reference coordinate
    order = np.argsort(np.abs(coord - coord_ref), kind="stable")
    chosen = np.full(nh, -1)
    ref_angle = np.full(nh, np.nan)
    for i in order:
        cand = np.flatnonzero(sign_change[i])
        if cand.size == 0:
            continue
        mids = 0.5 * (grid[i, cand] + grid[i, cand + 1])
        done = np.flatnonzero(chosen >= 0)
        if done.size:  # continue the branch of the nearest entry already solved
            nb = done[np.argmin(np.abs(coord[done] - coord[i]))]
            pick = int(np.argmin(np.abs(mids - ref_angle[nb])))
        else:
            pick = 0 if branch == "flat" else cand.size - 1
        chosen[i] = cand[pick]
        ref_angle[i] = mids[pick]
    rows = np.flatnonzero(chosen >= 0)
    alpha = np.full(nh, np.nan)
    resid = np.full(nh, np.nan)
    if rows.size:
        a = grid[rows, chosen[rows]].copy()
        b = grid[rows, chosen[rows] + 1].copy()
        fa = F[rows, chosen[rows]].copy()
        fb = F[rows, chosen[rows] + 1].copy()
        yr, vr, hr, tr = y0s[rows], v0s[rows], hs[rows], targets[rows]
        first = np.abs(fa) < np.abs(fb)
        best = np.where(first, a, b)
        fbest = np.where(first, fa, fb)
        live = np.abs(fbest) > tol
        side = np.zeros(rows.size, dtype=int)  # Illinois bookkeeping: 1 if b kept its side last time
        for _ in range(60):
            j = np.flatnonzero(live)
            if j.size == 0:
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                c = b[j] - fb[j] * (b[j] - a[j]) / (fb[j] - fa[j])
            bad = ~np.isfinite(c) | (c <= np.minimum(a[j], b[j])) | (c >= np.maximum(a[j], b[j]))
            c = np.where(bad, 0.5 * (a[j] + b[j]), c)
            r = stride_batch(
                params, yr[j], vr[j], hr[j], touchdown_angle=c, energy_reference=energy_reference,
                steps_per_half_period=steps,
            )
            fc = np.where(r.outcome == APEX, r.apex_height - tr[j], np.nan)
            nanc = ~np.isfinite(fc)
            if np.any(nanc):  # a failed stride inside a bracket: give the entry up
                live[j[nanc]] = False
                best[j[nanc]] = np.nan
            j, c, fc = j[~nanc], c[~nanc], fc[~nanc]
            better = np.abs(fc) < np.abs(fbest[j])
            best[j[better]] = c[better]
            fbest[j[better]] = fc[better]
            same = np.sign(fc) == np.sign(fb[j])
            fa_j = np.where(same & (side[j] == 1), 0.5 * fa[j], fa[j])  # Illinois step
            side[j] = np.where(same, 1, 0)
            a[j] = np.where(same, a[j], b[j])
            fa[j] = np.where(same, fa_j, fb[j])
            b[j], fb[j] = c, fc
            live[j] = (np.abs(fc) > tol) & (np.abs(b[j] - a[j]) > 1e-14)
        alpha[rows] = best
        resid[rows] = fbest
    drop = y0s - hs - l0 * np.sin(alpha)
    t_td = np.sqrt(np.where(drop > 0, 2.0 * drop / g, np.nan))
    return alpha, t_td, resid


def _check_branch(branch):
    if branch not in ("flat", "steep"):
        raise SMMParameterError(f"branch={branch!r} is not known; allowed: 'flat', 'steep'")


def deadbeat_angles(
    params: SMMParams,
    apex_height: float,
    apex_speed: float,
    ground_heights,
    energy_reference: str = "conserved",
    branch: str = "flat",
    n_angles: int = 48,
    steps_per_half_period: int = 200,
    reference_ground: float | None = None,
    apex_tolerance: float = 1e-10,
):
    """Deadbeat touchdown angles alpha_h [rad] for ground heights h [m] (NaN where none exists).

    The angle at which a model falling from the apex (``apex_height`` [m], ``apex_speed`` [m/s]) onto
    ground h returns to the target apex (see the module docstring for the targets and the branch rule),
    solved until |apex - target| <= ``apex_tolerance`` [m] (default 1e-10 m, the order of the batched
    RK4 error at 200 steps per half period).

    Returns:
        (alpha [rad], touchdown time [s], apex residual [m]) arrays, NaN where no angle exists.
    """
    check_params(params)
    check_energy_reference(energy_reference)
    _check_branch(branch)
    hs = np.atleast_1d(np.asarray(finite_array("ground_heights", ground_heights, unit="m",
                                               error=SMMStateError), dtype=float)).ravel()
    apex_height = finite_number("apex_height", apex_height, unit="m", error=SMMStateError)
    apex_speed = finite_number("apex_speed", apex_speed, minimum=0.0, unit="m/s", error=SMMStateError)
    n_angles = integer("n_angles", n_angles, minimum=4, error=SMMParameterError)
    steps_per_half_period = integer("steps_per_half_period", steps_per_half_period, minimum=1,
                                    error=SMMParameterError)
    apex_tolerance = finite_number("apex_tolerance", apex_tolerance, minimum=0.0, min_inclusive=False,
                                   unit="m", error=SMMParameterError)
    y0s = np.full(hs.shape, apex_height)
    v0s = np.full(hs.shape, apex_speed)
    targets = _targets(apex_height, hs, energy_reference)
    ref = 0.0 if reference_ground is None else finite_number("reference_ground", reference_ground,
                                                             unit="m", error=SMMStateError)
    return _solve_angles(
        params, y0s, v0s, hs, targets, hs, ref, energy_reference, branch, n_angles, steps_per_half_period,
        apex_tolerance,
    )


def _covered_run(ok, t, ref_i, decreasing):
    """(i0, i1): the longest run of solved nodes with t strictly monotonic, preferring one holding ref_i."""
    n = ok.size
    runs = []
    start = None
    for i in range(n):
        mono = start is not None and i > start and ((t[i] < t[i - 1]) if decreasing else (t[i] > t[i - 1]))
        if not ok[i]:
            if start is not None:
                runs.append((start, i))
            start = None
        elif start is None:
            start = i
        elif not mono:
            runs.append((start, i))
            start = i
    if start is not None:
        runs.append((start, n))
    if not runs:
        return None
    runs.sort(key=lambda r: (not (r[0] <= ref_i < r[1]), -(r[1] - r[0])))
    return runs[0]


def _check_apex_target(apex_height, apex_speed):
    y0 = finite_number("apex_height", apex_height, unit="m", error=SMMStateError)
    v0 = finite_number("apex_speed", apex_speed, unit="m/s", error=SMMStateError)
    if not (math.isfinite(y0) and math.isfinite(v0)):  # pragma: no cover - finite_number refused them
        raise SMMStateError(f"apex_height={apex_height!r} m and apex_speed={apex_speed!r} m/s must be finite")
    if v0 <= 0.0:
        raise SMMStateError(f"apex_speed={v0!r} m/s is not allowed; a running apex needs apex_speed > 0 m/s")
    return y0, v0


def deadbeat_policy(
    params: SMMParams,
    apex_height: float,
    apex_speed: float,
    ground_range,
    energy_reference: str = "conserved",
    *,
    n_ground: int = 41,
    branch: str = "flat",
    n_angles: int = 48,
) -> DeadbeatPolicy:
    """Synthesize the deadbeat time-based swing-leg policy alpha*(t) for ground changes (section II).

    For each ground height h of ``ground_range`` the touchdown angle that returns the model from the
    target apex to the target apex (module docstring: absolute for "conserved", relative to the landing
    ground for "ground"), turned into the time since apex at which the foot meets that ground.

    Args:
        params: model parameters.
        apex_height: target apex height y_des [m] (absolute for "conserved", above the landing ground for
            "ground"); the stride starts from this apex over ground 0.
        apex_speed: target apex speed [m/s], > 0.  E_sys = m (v^2/2 + g y_des).
        ground_range: (low, high) landing ground heights [m] to cover, low < high.
        energy_reference: ``"conserved"`` or ``"ground"`` (module docstring).
        n_ground: number of ground heights (nodes), >= 4.
        branch: ``"flat"`` (default; the paper's branch) or ``"steep"``.
        n_angles: angles per ground height in the bracketing scan.

    Returns:
        :class:`DeadbeatPolicy`: callable alpha*(t) [rad] with ``time_window``, ``ground_range_covered``,
        ``fit_residual`` [rad] and ``midpoint_apex_error`` [m].

    Raises:
        SMMGroundRangeError: empty, inverted or non-finite ground range.
        SMMStateError: apex not above the highest ground, or non-positive / non-finite apex speed.
        SMMSynthesisError: no deadbeat angle for fewer than 2 ground heights.
    """
    check_params(params)
    check_energy_reference(energy_reference)
    _check_branch(branch)
    lo, hi = check_ground_range(ground_range)
    y0, v0 = _check_apex_target(apex_height, apex_speed)
    if y0 <= hi:
        raise SMMStateError(
            f"apex_height={y0!r} m is below the leg's touchdown height over the highest ground "
            f"(ground_range high={hi!r} m): the model cannot fly onto that ground; apex_height must exceed it"
        )
    n_ground = integer("n_ground", n_ground, error=SMMParameterError)
    if n_ground < 4:
        raise SMMParameterError(f"n_ground={n_ground!r} is too small; use at least 4 ground heights")
    nodes = np.linspace(lo, hi, n_ground)
    mids = 0.5 * (nodes[:-1] + nodes[1:])
    h_all = np.concatenate([nodes, mids])
    ref_ground = float(np.clip(0.0, lo, hi))
    alpha, t_td, _ = deadbeat_angles(
        params, y0, v0, h_all, energy_reference, branch=branch, n_angles=n_angles, reference_ground=ref_ground
    )
    a_n, t_n = alpha[:n_ground], t_td[:n_ground]
    a_m, t_m = alpha[n_ground:], t_td[n_ground:]
    ok = np.isfinite(a_n) & np.isfinite(t_n)
    run = _covered_run(ok, t_n, int(np.argmin(np.abs(nodes - ref_ground))), decreasing=True)
    if run is None or run[1] - run[0] < 2:
        raise SMMSynthesisError(
            f"deadbeat angles exist for fewer than 2 ground heights in {ground_range!r} m "
            f"(apex {y0} m, {v0} m/s, energy_reference={energy_reference!r}); cannot build a policy"
        )
    i0, i1 = run
    sel = np.arange(i0, i1)
    order = np.argsort(t_n[sel])
    msel = np.arange(i0, i1 - 1)
    m_ok = np.isfinite(a_m[msel]) & np.isfinite(t_m[msel])
    mg = mids[msel][m_ok]
    policy = DeadbeatPolicy(
        t_n[sel][order],
        a_n[sel][order],
        disturbance="ground",
        ground_range=(lo, hi),
        ground_range_covered=(float(nodes[i0]), float(nodes[i1 - 1])),
        node_ground=nodes[sel][order],
        apex_height=y0,
        apex_speed=v0,
        energy_reference=energy_reference,
        system_energy=params.apex_energy(y0, v0),
        branch=branch,
        fit_residual=float("nan"),
        midpoint_apex_error=float("nan"),
        midpoint_ground=mg,
    )
    if mg.size:
        policy.fit_residual = float(np.max(np.abs(policy(t_m[msel][m_ok]) - a_m[msel][m_ok])))
        r = stride_batch(params, y0, v0, mg, policy, energy_reference=energy_reference)
        err = np.where(r.outcome == APEX, r.apex_height - _targets(y0, mg, energy_reference), np.inf)
        policy.midpoint_apex_error = float(np.max(np.abs(err)))
    return policy


def apex_deadbeat_policy(
    params: SMMParams,
    apex_height: float,
    apex_speed: float,
    apex_range,
    *,
    n_nodes: int = 41,
    branch: str = "flat",
    n_angles: int = 48,
) -> DeadbeatPolicy:
    """Synthesize the policy that is deadbeat for apex-height disturbances on flat ground (return map).

    The classic apex-return-map construction (Seyfarth et al. 2003, Fig. 6; the paper's ref. [9]): at
    the fixed system energy E_sys = m (v^2/2 + g y_des) of the target apex (``apex_height`` y_des [m],
    ``apex_speed`` [m/s]), every starting apex height y_i of ``apex_range`` [m] (speed
    sqrt(2 (E_sys/m - g y_i))) must reach y_des after one stride on flat ground: y_{i+1}(y_i) = y_des.
    The angle alpha_i is turned into the touchdown time t_i = sqrt(2 (y_i - l0 sin alpha_i)/g).  On flat
    ground both energy references give the same stride (E is already E_sys).

    This is the construction the paper's polynomial matches (see docs/smm.md).  It is not the same as
    :func:`deadbeat_policy`: a ground change at the *same speed* is a different disturbance from an apex
    change at the *same energy*.

    Returns:
        :class:`DeadbeatPolicy` with ``disturbance="apex"``, ``apex_range_covered`` [m], ``node_apex`` [m],
        ``fit_residual`` [rad] and ``midpoint_apex_error`` [m].

    Raises:
        SMMGroundRangeError: empty, inverted or non-finite ``apex_range`` (a range of heights).
        SMMStateError: bad target; SMMSynthesisError: fewer than 2 solvable apex heights.
    """
    check_params(params)
    _check_branch(branch)
    y_des, v_des = _check_apex_target(apex_height, apex_speed)
    lo, hi = check_ground_range(apex_range)
    if lo <= 0.0:
        raise SMMStateError(f"apex_range={apex_range!r} m must hold apex heights above the ground (> 0 m)")
    e_sys = params.apex_energy(y_des, v_des)
    y_max = e_sys / (params.mass * params.gravity)
    if hi >= y_max:
        raise SMMStateError(
            f"apex_range high={hi!r} m reaches the height {y_max:.6g} m where the energy E_sys = {e_sys:.6g} J "
            "leaves no forward speed; the range must stay below it"
        )
    n_angles = integer("n_angles", n_angles, minimum=4, error=SMMParameterError)
    n_nodes = integer("n_nodes", n_nodes, error=SMMParameterError)
    if n_nodes < 4:
        raise SMMParameterError(f"n_nodes={n_nodes!r} is too small; use at least 4 apex heights")
    nodes = np.linspace(lo, hi, n_nodes)
    mids = 0.5 * (nodes[:-1] + nodes[1:])
    ys = np.concatenate([nodes, mids])
    vs = np.sqrt(2.0 * (e_sys / params.mass - params.gravity * ys))
    hs = np.zeros_like(ys)
    targets = np.full_like(ys, y_des)
    alpha, t_td, _ = _solve_angles(
        params, ys, vs, hs, targets, ys, y_des, "conserved", branch, n_angles, 200, 1e-10
    )
    a_n, t_n = alpha[:n_nodes], t_td[:n_nodes]
    a_m, t_m = alpha[n_nodes:], t_td[n_nodes:]
    ok = np.isfinite(a_n) & np.isfinite(t_n)
    run = _covered_run(ok, t_n, int(np.argmin(np.abs(nodes - y_des))), decreasing=False)
    if run is None or run[1] - run[0] < 2:
        raise SMMSynthesisError(
            f"apex-deadbeat angles exist for fewer than 2 apex heights in {apex_range!r} m; cannot build a policy"
        )
    i0, i1 = run
    sel = np.arange(i0, i1)
    msel = np.arange(i0, i1 - 1)
    m_ok = np.isfinite(a_m[msel]) & np.isfinite(t_m[msel])
    my = mids[msel][m_ok]
    policy = DeadbeatPolicy(
        t_n[sel],
        a_n[sel],
        disturbance="apex",
        apex_range=(lo, hi),
        apex_range_covered=(float(nodes[i0]), float(nodes[i1 - 1])),
        node_apex=nodes[sel],
        ground_range=(0.0, 0.0),
        ground_range_covered=(0.0, 0.0),
        node_ground=np.zeros(sel.size),
        apex_height=y_des,
        apex_speed=v_des,
        energy_reference="conserved",
        system_energy=e_sys,
        branch=branch,
        fit_residual=float("nan"),
        midpoint_apex_error=float("nan"),
        midpoint_apex=my,
    )
    if my.size:
        policy.fit_residual = float(np.max(np.abs(policy(t_m[msel][m_ok]) - a_m[msel][m_ok])))
        v_m = np.sqrt(2.0 * (e_sys / params.mass - params.gravity * my))
        r = stride_batch(params, my, v_m, 0.0, policy)
        err = np.where(r.outcome == APEX, r.apex_height - y_des, np.inf)
        policy.midpoint_apex_error = float(np.max(np.abs(err)))
    return policy
