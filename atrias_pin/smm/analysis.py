"""Analyses of the spring-mass model: return maps, robustness over unobserved terrain, policy comparison.

All analyses run on the batched integrator (:func:`atrias_pin.smm.batch.stride_batch`), so a grid or a
set of terrain sequences costs one numpy loop per stride.  Heights are world-frame [m] with the ground
of the first stride at 0; ground amplitudes are fractions of the leg rest length l0.

Terrain model (:func:`terrain_run`): stride i lands on ground of height h_i = A l0 u_i with u_i drawn
independently and uniformly from [-1, 1] by ``numpy.random.default_rng(seed)``; the model does not know
h_i in advance (unobserved terrain).  Consecutive grounds can therefore differ by up to 2 A l0.  A run
survives when every stride reaches its next apex.  The same seed gives the same normalised sequence u,
scaled by A, so survival as a function of A is evaluated on one fixed terrain shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import finite_array, finite_number, integer
from .batch import APEX, stride_batch
from .dynamics import check_energy_reference, stride
from .errors import SMMParameterError, SMMStateError
from .params import SMMParams, check_params
from .policies import ShiftedPolicy, as_policy, is_family, policy_for_apex

__all__ = [
    "energy_angle_shift",
    "ReturnMap",
    "return_map",
    "apex_sequence",
    "TerrainRun",
    "ProfileRun",
    "profile_run",
    "terrain_sequence",
    "terrain_run",
    "tolerated_amplitude",
    "tolerated_profile_amplitude",
    "tolerated_step",
    "apex_error_over_ground",
    "strides_to_converge",
]


@dataclass(frozen=True)
class ReturnMap:
    """Apex return map on a grid: next apex [m] (NaN where the stride fails) and outcome codes.

    Arrays have shape (len(apex_heights), len(ground_heights)).
    """

    apex_heights: np.ndarray
    ground_heights: np.ndarray
    apex_speeds: np.ndarray
    next_apex_height: np.ndarray
    next_apex_speed: np.ndarray
    outcome: np.ndarray


def return_map(
    params: SMMParams,
    policy,
    apex_heights,
    ground_heights=0.0,
    *,
    apex_speed=None,
    system_energy: float | None = None,
    energy_reference: str = "conserved",
) -> ReturnMap:
    """Apex return map y_{i+1}(y_i, h) over a grid of apex heights and ground heights (batched).

    Give either ``apex_speed`` [m/s] (same for every apex) or ``system_energy`` [J]: then each apex has the
    speed of that energy, v = sqrt(2 (E/m - g y)) (the classic 1-D SMM return map at fixed energy).
    For ``"ground"`` the same energy is the E_sys the stance restores.

    Returns:
        :class:`ReturnMap`.
    """
    check_params(params)
    check_energy_reference(energy_reference)
    ys = np.atleast_1d(np.asarray(finite_array("apex_heights", apex_heights, unit="m", error=SMMStateError),
                                  dtype=float)).ravel()
    hs = np.atleast_1d(np.asarray(finite_array("ground_heights", ground_heights, unit="m",
                                               error=SMMStateError), dtype=float)).ravel()
    if (apex_speed is None) == (system_energy is None):
        raise SMMParameterError("give exactly one of apex_speed= or system_energy= to return_map")
    if apex_speed is not None:
        apex_speed = finite_number("apex_speed", apex_speed, minimum=0.0, unit="m/s", error=SMMStateError)
    else:
        system_energy = finite_number("system_energy", system_energy, unit="J", error=SMMStateError)
    Y, H = np.meshgrid(ys, hs, indexing="ij")
    if system_energy is not None:
        kin = system_energy / params.mass - params.gravity * Y
        V = np.sqrt(np.where(kin >= 0, 2.0 * kin, np.nan))
    else:
        V = np.full_like(Y, float(apex_speed))
    valid = np.isfinite(V)
    out_h = np.full(Y.shape, np.nan)
    out_v = np.full(Y.shape, np.nan)
    code = np.full(Y.shape, 1, dtype=np.int8)
    if np.any(valid):
        kw = {}
        if energy_reference == "ground" and system_energy is not None:
            kw["system_energy"] = system_energy
        r = stride_batch(
            params, Y[valid], V[valid], H[valid], policy if is_family(policy) else as_policy(policy),
            energy_reference=energy_reference, **kw
        )
        out_h[valid], out_v[valid], code[valid] = r.apex_height, r.apex_speed, r.outcome
    return ReturnMap(ys, hs, V, out_h, out_v, code)


def apex_sequence(
    params: SMMParams,
    policy,
    apex_height: float,
    n_strides: int,
    *,
    apex_speed: float | None = None,
    system_energy: float | None = None,
    grounds=None,
    energy_reference: str = "conserved",
) -> np.ndarray:
    """Apex heights [m] of consecutive strides (world frame), NaN after a failure.

    ``grounds``: landing ground height of each stride [m] (default flat, 0).  The first apex has
    ``apex_speed`` or, with ``system_energy`` [J] in the conserved model, the speed of that energy.
    """
    check_params(params)
    n_strides = integer("n_strides", n_strides, minimum=1, error=SMMParameterError)
    apex_height = finite_number("apex_height", apex_height, unit="m", error=SMMStateError)
    if grounds is None:
        grounds = np.zeros(n_strides)
    grounds = np.asarray(finite_array("grounds", grounds, unit="m", error=SMMStateError), dtype=float)
    if grounds.shape != (n_strides,):
        raise SMMStateError(f"grounds has shape {grounds.shape}; it must hold one ground height [m] per "
                            f"stride, shape ({n_strides},) for n_strides={n_strides}")
    if apex_speed is None:
        if system_energy is None:
            raise SMMParameterError("give apex_speed= or system_energy=")
        system_energy = finite_number("system_energy", system_energy, unit="J", error=SMMStateError)
        apex_speed = params.apex_speed_for_energy(system_energy, apex_height)
    else:
        apex_speed = finite_number("apex_speed", apex_speed, minimum=0.0, unit="m/s", error=SMMStateError)
    run = _terrain_batch(params, policy, apex_height, apex_speed, grounds[None, :], energy_reference)
    return run[0][0]


def _terrain_batch(params, policy, apex_height, apex_speed, grounds, energy_reference):
    """Run rows of ground sequences (M, n) in lockstep.  Returns (apex heights (M, n+1), speeds, n_ok)."""
    check_params(params)
    check_energy_reference(energy_reference)
    apex_height = finite_number("apex_height", apex_height, unit="m", error=SMMStateError)
    apex_speed = finite_number("apex_speed", apex_speed, minimum=0.0, unit="m/s", error=SMMStateError)
    policy = policy if is_family(policy) else as_policy(policy)  # a family picks its member per stride
    grounds = np.asarray(grounds, dtype=float)
    M, n = grounds.shape
    ys = np.full((M, n + 1), np.nan)
    vs = np.full((M, n + 1), np.nan)
    ys[:, 0] = apex_height
    vs[:, 0] = apex_speed
    alive = np.ones(M, dtype=bool)
    n_ok = np.zeros(M, dtype=int)
    current = np.zeros(M)  # ground the model stands on / took off from
    e_sys = params.apex_energy(apex_height, apex_speed, 0.0)
    if is_family(policy):
        return _terrain_rows_exact(params, policy, grounds, ys, vs, energy_reference, e_sys)
    for i in range(n):
        rows = np.flatnonzero(alive)
        if rows.size == 0:
            break
        kw = {"system_energy": e_sys} if energy_reference == "ground" else {}
        r = stride_batch(
            params,
            ys[rows, i] - current[rows],
            vs[rows, i],
            grounds[rows, i] - current[rows],
            policy,
            energy_reference=energy_reference,
            **kw,
        )
        ok = r.outcome == APEX
        good = rows[ok]
        ys[good, i + 1] = r.apex_height[ok] + current[good]
        vs[good, i + 1] = r.apex_speed[ok]
        n_ok[good] += 1
        current[good] = grounds[good, i]
        alive[rows[~ok]] = False
    return ys, vs, n_ok


def _terrain_rows_exact(params, family, grounds, ys, vs, energy_reference, e_sys):
    """:func:`_terrain_batch` for a policy family: each row stride by stride with the exact
    :func:`stride` and the member of each apex (one stride at a time is faster exact than batched)."""
    M, n = grounds.shape
    n_ok = np.zeros(M, dtype=int)
    kw = {"system_energy": e_sys} if energy_reference == "ground" else {}
    for row in range(M):
        current = 0.0
        for i in range(n):
            try:
                r = stride(params, ys[row, i] - current, vs[row, i], grounds[row, i] - current, family,
                           energy_reference, **kw)
            except SMMStateError:  # the apex is below the leg's touchdown height: it trips
                break
            if not r.ok:
                break
            ys[row, i + 1] = r.apex_height + current
            vs[row, i + 1] = r.apex_speed
            n_ok[row] += 1
            current = grounds[row, i]
    return ys, vs, n_ok


def terrain_sequence(amplitude: float, n_strides: int, seed: int, rest_length: float, n_sequences: int = 1):
    """Ground heights [m], shape (n_sequences, n_strides): A l0 u with u ~ U(-1, 1) from ``default_rng(seed)``."""
    amplitude = finite_number("amplitude", amplitude, minimum=0.0, unit="fraction of l0",
                              error=SMMParameterError)
    n_strides = integer("n_strides", n_strides, minimum=1, error=SMMParameterError)
    n_sequences = integer("n_sequences", n_sequences, minimum=1, error=SMMParameterError)
    seed = integer("seed", seed, minimum=0, error=SMMParameterError)
    rest_length = finite_number("rest_length", rest_length, minimum=0.0, min_inclusive=False, unit="m",
                                error=SMMParameterError)
    u = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n_sequences, n_strides))
    return amplitude * rest_length * u


@dataclass(frozen=True)
class TerrainRun:
    """Strides over random terrain.  Arrays per sequence (rows); heights world frame [m]."""

    amplitude: float
    seed: int
    grounds: np.ndarray
    apex_heights: np.ndarray
    apex_speeds: np.ndarray
    strides_survived: np.ndarray

    @property
    def survived(self) -> np.ndarray:
        """Per sequence: all strides reached their apex."""
        return self.strides_survived == self.grounds.shape[1]

    @property
    def survival_rate(self) -> float:
        """Fraction of sequences that survived every stride."""
        return float(np.mean(self.survived))


def terrain_run(
    params: SMMParams,
    policy,
    apex_height: float,
    apex_speed: float,
    amplitude: float,
    n_strides: int = 100,
    seed: int = 0,
    energy_reference: str = "conserved",
    n_sequences: int = 1,
) -> TerrainRun:
    """Run ``n_strides`` strides over seeded random ground of amplitude A (fraction of l0), see module doc.

    The model starts at the apex (``apex_height`` [m], ``apex_speed`` [m/s]) over ground 0; in ``"ground"``
    the restored E_sys is that apex's energy.

    Returns:
        :class:`TerrainRun` with the survival per sequence.
    """
    check_params(params)
    grounds = terrain_sequence(amplitude, n_strides, seed, params.rest_length, n_sequences)
    ys, vs, n_ok = _terrain_batch(params, policy, apex_height, apex_speed, grounds, energy_reference)
    return TerrainRun(float(amplitude), int(seed), grounds, ys, vs, n_ok)


@dataclass(frozen=True)
class ProfileRun:
    """The model running over a terrain profile (:func:`profile_run`); arrays per stride.

    ``status``: ``"completed"`` or the failing stride's outcome (:data:`~atrias_pin.smm.OUTCOMES`);
    ``time`` [s]: the duration run (to the last apex, or to the failing stride's touchdown);
    ``reason``: why the failing stride failed (empty when completed). Per stride that reached its
    apex: ``apex_x``, ``apex_heights`` [m], ``apex_speeds`` [m/s] (the apex it ends at), ``grounds``
    [m] (the ground it landed on), ``foot_x`` [m] (the touchdown point), ``risers`` (True where the
    foot's path met the ground under it higher than where it landed: the foot crossed a riser below
    that step's top, see :func:`profile_run`).
    """

    status: str
    time: float
    reason: str
    apex_x: np.ndarray
    apex_heights: np.ndarray
    apex_speeds: np.ndarray
    grounds: np.ndarray
    foot_x: np.ndarray
    risers: np.ndarray

    @property
    def completed(self) -> bool:
        return self.status == "completed"


def profile_run(
    params: SMMParams,
    policy,
    terrain,
    apex_height: float,
    apex_speed: float,
    duration: float,
    *,
    x0: float = 0.0,
    energy_reference: str = "conserved",
    resolution: float = 0.005,
) -> ProfileRun:
    """Run the model over a terrain profile from an apex for ``duration`` s (unobserved terrain).

    ``terrain``: any object whose ``height(x)`` gives the ground height [m] at travel ``x`` [m] for an
    array of x (e.g. :class:`atrias_pin.sim.terrain.PiecewiseTerrain`, the robot's tiles); heights in
    the same world frame as ``apex_height``. The model starts at the apex (``apex_height`` [m],
    ``apex_speed`` [m/s]) at travel ``x0`` [m]. ``energy_reference`` as for
    :func:`~atrias_pin.smm.stride`; in ``"ground"`` the restored E_sys is the starting apex's energy
    over the ground under it.

    Each stride lands where the plant's height lookup puts the foot: of the ground heights under the
    stride's reach (sampled every ``resolution`` m over [x - l0 / 2, x + l0 + v]), the one whose
    touchdown (the exact :func:`~atrias_pin.smm.stride` onto that height) comes first with the foot
    over ground at least that high. A foot that reaches a higher tile through its riser, below the
    tile's top, lands at the lower height it was falling to, and the stride is flagged in
    ``risers``: the plant's height lookup would meet that tile there too, deep in it (see
    :mod:`atrias_pin.sim.ground`), which the model cannot represent.

    Returns:
        :class:`ProfileRun`.

    Raises:
        SMMParameterError: a non-positive ``duration`` or ``resolution``, or a terrain without
            ``height``; SMMStateError: bad apex values.
    """
    check_params(params)
    family = policy if is_family(policy) else None
    policy = family if family is not None else as_policy(policy)
    apex_height = finite_number("apex_height", apex_height, unit="m", error=SMMStateError)
    apex_speed = finite_number("apex_speed", apex_speed, minimum=0.0, unit="m/s", error=SMMStateError)
    duration = finite_number("duration", duration, minimum=0.0, min_inclusive=False, unit="s",
                             error=SMMParameterError)
    resolution = finite_number("resolution", resolution, minimum=0.0, min_inclusive=False, unit="m",
                               error=SMMParameterError)
    x0 = finite_number("x0", x0, unit="m", error=SMMParameterError)
    check_energy_reference(energy_reference)
    if not callable(getattr(terrain, "height", None)):
        raise SMMParameterError(f"terrain = {terrain!r}: needs a height(x) method (ground height in m "
                                "at travel x in m), e.g. atrias_pin.sim.terrain.PiecewiseTerrain")
    l0 = params.rest_length
    x, y, v, t = x0, apex_height, apex_speed, 0.0
    extra = {}
    if energy_reference == "ground":  # E_sys: the starting apex's energy over the ground under it
        extra["system_energy"] = params.apex_energy(apex_height, apex_speed, float(terrain.height(x0)))
    rows: list[tuple] = []
    status, reason = "completed", ""
    takeoff_ground = float(terrain.height(x0))
    while t < duration:
        grid = np.arange(x - 0.5 * l0, x + l0 + v + resolution, resolution)
        first = missed = None
        # a family: the member of this apex's height above the ground it took off from
        stride_policy = as_policy(policy_for_apex(policy, y - takeoff_ground, v))
        for h in np.unique(np.asarray(terrain.height(grid), dtype=float)):
            h = float(h)
            try:
                r = stride(params, y, v, h, stride_policy, energy_reference, **extra)
            except SMMStateError:
                continue  # the apex is not above this ground's touchdown height
            if r.touchdown_state is None:
                missed = r  # no touchdown on this ground (e.g. the policy's window ends first)
                continue
            xf = x + r.touchdown_state[0] + l0 * math.cos(r.touchdown_angle)
            under = float(terrain.height(xf))
            if under >= h and (first is None or r.touchdown_time < first[0].touchdown_time):
                first = (r, h, xf, under > h)
        if first is None:
            status = "no_touchdown" if missed is None else missed.outcome
            reason = (f"no ground within reach of the apex at x = {x:.3f} m" if missed is None else
                      f"apex at x = {x:.3f} m: {missed.reason}")
            break
        r, h, xf, riser = first
        if not r.ok:
            status, reason = r.outcome, r.reason
            t += r.touchdown_time if math.isfinite(r.touchdown_time) else 0.0
            break
        ts = r.takeoff_state
        x = x + ts.x + ts.vx * (r.apex_time - ts.time)
        y, v = r.apex_height, r.apex_speed
        t += r.apex_time
        takeoff_ground = h
        rows.append((x, y, v, h, xf, riser))
    cols = list(zip(*rows)) if rows else [[]] * 6
    arr = [np.asarray(c, dtype=float) for c in cols[:5]]
    return ProfileRun(status, float(t), reason, *arr, np.asarray(cols[5], dtype=bool))


def _check_search(bracket, tol, points_per_round):
    """Validated (low, high, tol, points_per_round) of a tolerated-disturbance search."""
    try:
        lo, hi = (finite_number(f"bracket[{i}]", b, minimum=0.0, unit="fraction of l0",
                                error=SMMParameterError) for i, b in enumerate(bracket))
    except (TypeError, ValueError) as exc:
        if isinstance(exc, SMMParameterError):
            raise
        raise SMMParameterError(f"bracket={bracket!r} is not a pair (low, high) of fractions of l0") from None
    if not lo < hi:
        raise SMMParameterError(f"bracket={bracket!r} is empty or inverted; it must be (low, high) with "
                                "0 <= low < high (fractions of l0)")
    tol = finite_number("tol", tol, minimum=0.0, min_inclusive=False, unit="fraction of l0",
                        error=SMMParameterError)
    points = integer("points_per_round", points_per_round, minimum=1, error=SMMParameterError)
    return lo, hi, tol, points


def _ksection(survives, lo, hi, tol, points):
    """(lo, hi): survives(lo) (or lo is the bracket start) and not survives(hi), hi - lo <= tol.

    Assumes one threshold in [lo, hi]; ``survives`` takes an array of values.  If the bracket's top
    survives, returns (hi, nan)."""
    top = survives(np.array([hi]))[0]
    if top:
        return hi, math.nan
    while hi - lo > tol:
        xs = lo + (hi - lo) * np.arange(1, points + 1) / (points + 1)
        ok = survives(xs)
        fails = np.flatnonzero(~ok)
        if fails.size == 0:
            lo = xs[-1]
        else:
            k = fails[0]
            hi = xs[k]
            lo = xs[k - 1] if k > 0 else lo
    return lo, hi


def tolerated_amplitude(
    params: SMMParams,
    policy,
    apex_height: float,
    apex_speed: float,
    energy_reference: str = "conserved",
    *,
    n_strides: int = 100,
    n_sequences: int = 4,
    seed: int = 0,
    bracket: tuple[float, float] = (0.0, 0.5),
    tol: float = 0.0025,
    points_per_round: int = 7,
    return_bracket: bool = False,
):
    """Largest terrain amplitude A (fraction of l0) survived by all ``n_sequences`` seeded sequences.

    Bisection generalised to ``points_per_round`` amplitudes per round (one batch each): each round keeps
    the interval between the largest amplitude that survived and the first that failed, until it is
    narrower than ``tol``.  Returns the lower end (a tolerated amplitude); ``bracket[1]`` if even that
    survives.  With ``return_bracket=True`` returns (tolerated, first failing amplitude found) (the
    second is NaN if the bracket's top survives).
    """
    check_params(params)
    lo0, hi0, tol, points_per_round = _check_search(bracket, tol, points_per_round)
    base = terrain_sequence(1.0, n_strides, seed, params.rest_length, n_sequences)
    apex_height = finite_number("apex_height", apex_height, unit="m", error=SMMStateError)
    apex_speed = finite_number("apex_speed", apex_speed, minimum=0.0, unit="m/s", error=SMMStateError)
    check_energy_reference(energy_reference)

    def survives(amps):
        grounds = (amps[:, None, None] * base[None, :, :]).reshape(-1, n_strides)
        _, _, n_ok = _terrain_batch(params, policy, apex_height, apex_speed, grounds, energy_reference)
        return np.all(n_ok.reshape(amps.size, n_sequences) == n_strides, axis=1)

    lo, hi = _ksection(survives, lo0, hi0, tol, points_per_round)
    return (float(lo), float(hi)) if return_bracket else float(lo)


def tolerated_profile_amplitude(
    params: SMMParams,
    policy,
    apex_height: float,
    apex_speed: float,
    terrain_for,
    amplitudes,
    seeds,
    *,
    duration: float = 30.0,
    energy_reference: str = "conserved",
) -> tuple[float, dict]:
    """Largest terrain amplitude that every seeded profile survives for ``duration`` s (:func:`profile_run`).

    The robustness figure of the paper's terrain: ``terrain_for(amplitude, seed)`` builds the profile
    (an object with ``height(x)``, e.g. ``lambda a, s: random_tiles(radius, amplitude=a, seed=s)``, the
    authors' tiles; the amplitude's unit is the factory's), and the model runs each from its apex.
    Read conservatively over the whole grid, like the robot's layers: the result is the largest
    ``amplitudes`` entry a such that every seed completes at every grid amplitude <= a (0.0 if one
    fails at the smallest), because survival need not be monotonic in the amplitude.

    Returns:
        (tolerated amplitude, {amplitude: number of seeds completed}).
    """
    amps = np.sort(np.atleast_1d(np.asarray(finite_array("amplitudes", amplitudes, error=SMMParameterError),
                                            dtype=float)))
    seeds = [integer("seed", s, minimum=0, error=SMMParameterError) for s in seeds]
    if not seeds or amps.size == 0:
        raise SMMParameterError("amplitudes and seeds must each hold at least one value")
    if not callable(terrain_for):
        raise SMMParameterError(f"terrain_for = {terrain_for!r}: must be a callable (amplitude, seed) -> terrain")
    completed: dict[float, int] = {}
    best = 0.0
    failed = False
    for a in amps:
        n = sum(profile_run(params, policy, terrain_for(float(a), s), apex_height, apex_speed, duration,
                            energy_reference=energy_reference).completed for s in seeds)
        completed[float(a)] = int(n)
        if not failed and n == len(seeds):
            best = float(a)
        else:
            failed = True
    return best, completed


def tolerated_step(
    params: SMMParams,
    policy,
    apex_height: float,
    apex_speed: float,
    energy_reference: str = "conserved",
    *,
    direction: int = -1,
    n_after: int = 10,
    bracket: tuple[float, float] = (0.0, 0.5),
    tol: float = 0.0025,
    points_per_round: int = 7,
    return_bracket: bool = False,
):
    """Largest single step (fraction of l0) down (``direction=-1``) or up (+1) the model survives.

    From the apex over ground 0 the model lands on ground ``direction * s * l0`` and keeps running on it
    for ``n_after`` more strides; s is found as in :func:`tolerated_amplitude` (``return_bracket`` too).
    """
    check_params(params)
    if isinstance(direction, bool) or direction not in (-1, 1):
        raise SMMParameterError(f"direction={direction!r} must be -1 (down) or +1 (up)")
    n_after = integer("n_after", n_after, minimum=0, error=SMMParameterError)
    lo0, hi0, tol, points_per_round = _check_search(bracket, tol, points_per_round)
    apex_height = finite_number("apex_height", apex_height, unit="m", error=SMMStateError)
    apex_speed = finite_number("apex_speed", apex_speed, minimum=0.0, unit="m/s", error=SMMStateError)
    check_energy_reference(energy_reference)
    l0 = params.rest_length

    def survives(steps):
        grounds = np.repeat((direction * steps * l0)[:, None], n_after + 1, axis=1)
        _, _, n_ok = _terrain_batch(params, policy, apex_height, apex_speed, grounds, energy_reference)
        return n_ok == n_after + 1

    lo, hi = _ksection(survives, lo0, hi0, tol, points_per_round)
    return (float(lo), float(hi)) if return_bracket else float(lo)


def apex_error_over_ground(
    params: SMMParams,
    policy,
    apex_height: float,
    apex_speed: float,
    ground_heights,
    energy_reference: str = "conserved",
):
    """Apex-height error [m] after one stride onto each ground height, against the deadbeat target.

    Target: the starting apex height (absolute) for ``"conserved"``; the starting apex height above the
    landing ground for ``"ground"``.  NaN where the stride fails.

    Returns:
        (error [m], next apex height [m], outcome codes) arrays.
    """
    check_params(params)
    hs = np.atleast_1d(np.asarray(finite_array("ground_heights", ground_heights, unit="m",
                                               error=SMMStateError), dtype=float))
    apex_height = finite_number("apex_height", apex_height, unit="m", error=SMMStateError)
    r = stride_batch(params, apex_height, apex_speed, hs, as_policy(policy), energy_reference=energy_reference)
    target = apex_height + (hs if energy_reference == "ground" else 0.0)
    return r.apex_height - target, r.apex_height, r.outcome


def strides_to_converge(apex_heights, tolerance: float) -> int | None:
    """Index of the first apex from which all later apexes stay within ``tolerance`` [m] of the last one.

    ``None`` if the sequence failed (contains NaN).
    """
    tolerance = finite_number("tolerance", tolerance, minimum=0.0, min_inclusive=False, unit="m",
                              error=SMMParameterError)
    try:
        ys = np.asarray(apex_heights, dtype=float)
    except (TypeError, ValueError):
        raise SMMStateError(f"apex_heights={apex_heights!r:.80} is not an array of heights [m]") from None
    if ys.ndim != 1 or ys.size == 0:
        raise SMMStateError(f"apex_heights has shape {ys.shape}; it must be a non-empty 1-D sequence of "
                            "apex heights [m]")
    if not np.all(np.isfinite(ys)):
        return None
    dev = np.abs(ys - ys[-1]) < tolerance
    # first index i with dev[i:] all True
    bad = np.flatnonzero(~dev)
    return int(bad[-1] + 1) if bad.size else 0


def energy_angle_shift(params: SMMParams, policy, apex_height: float, energies, *,
                       bracket: tuple[float, float] = (-0.3, 0.3), tol: float = 1e-7) -> np.ndarray:
    """The constant leg-angle offset d [rad] that makes ``apex_height`` [m] the flat-ground fixed
    point of ``policy`` + d at each system energy E [J] of ``energies`` (conserved energy).

    A time-based policy is deadbeat for the energy it was made for; at another energy its fixed
    point moves (the paper's polynomial, made for 444.8 J, stalls below about 415 J: the apex rises
    and the speed drains to zero). One stride from (``apex_height``, v(E)) with
    v = sqrt(2 (E / m - g y)) returns to ``apex_height`` for d found by Brent's method in
    ``bracket`` [rad], to ``tol`` [rad]. NaN where no offset in the bracket does (an energy too low
    for the apex, or no root). Whether the fixed point is stable is the caller's to check
    (:func:`apex_sequence` with :class:`ShiftedPolicy`).
    """
    from scipy.optimize import brentq

    check_params(params)
    y = finite_number("apex_height", apex_height, minimum=0.0, unit="m", error=SMMStateError)
    es = np.atleast_1d(np.asarray(finite_array("energies", energies, unit="J", error=SMMStateError),
                                  dtype=float)).ravel()
    lo, hi = (float(b) for b in bracket)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise SMMParameterError(f"bracket={bracket!r} rad must be finite with low < high")
    policy = as_policy(policy)
    out = np.full(es.shape, np.nan)
    for i, E in enumerate(es):
        kin = E / params.mass - params.gravity * y
        if kin <= 0.0:
            continue
        v = math.sqrt(2.0 * kin)

        def miss(d, v=v):
            h = apex_sequence(params, ShiftedPolicy(policy, d), y, 1, apex_speed=v)[1]
            return h - y if math.isfinite(h) else math.nan

        a, b = miss(lo), miss(hi)
        if not (math.isfinite(a) and math.isfinite(b)) or a * b > 0.0:
            # scan for a sign change among the finite values (a stride can fail at one end)
            ds = np.linspace(lo, hi, 25)
            ms = np.array([miss(d) for d in ds])
            ok = np.flatnonzero(np.isfinite(ms[:-1]) & np.isfinite(ms[1:]) & (ms[:-1] * ms[1:] <= 0.0))
            if not len(ok):
                continue
            lo_i, hi_i = ds[ok[0]], ds[ok[0] + 1]
        else:
            lo_i, hi_i = lo, hi
        out[i] = brentq(miss, lo_i, hi_i, xtol=tol)
    return out
