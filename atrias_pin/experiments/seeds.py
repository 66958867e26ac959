"""The evaluation protocol: which seeds tune, which judge, what counts as a robust run, and the
interval of a count.

* **Seeds.** A run's ``seed`` draws its terrain (:func:`atrias_pin.sim.random_tiles` and
  :func:`~atrias_pin.sim.symmetric_tiles`: ``numpy.random.default_rng((seed, 1))``) and its sensor
  noise (``numpy.random.default_rng(seed)``) from separate streams. :data:`TUNING_SEEDS` (0-999)
  are the seeds on which parameters are tuned and mechanisms explored; :data:`EVALUATION_SEEDS`
  (10000 up) are the seeds the reported counts come from, and no tuning looks at them. The two
  ranges are disjoint (tested). Every experiment of :data:`atrias_pin.experiments.paper.EXPERIMENTS`
  runs on evaluation seeds (:func:`evaluation_seeds`), its quick version on the first of them.
* **Robust.** A run counts as robust (:func:`robust`) only if it reached its end time without a fall
  (status ``completed`` or ``failing``) *and* its last :data:`ROBUST_WINDOW` s still hold a gait: the gait
  criterion of :mod:`atrias_pin.logs.gait` over that window (:func:`robust_criterion`: apexes at
  least 0.85 m above the ground they land on, trunk pitch within 20 deg, a flight phase every 1.25 s
  at least and, running, 0.3 m/s of forward progress on average).
* **Intervals.** A count k of n is reported with its exact (Clopper-Pearson) 95 % binomial interval
  (:func:`binomial_interval`, :func:`count_text`).
"""

from __future__ import annotations

import dataclasses
import math
import os

from ..errors import AtriasValueError

__all__ = ["TUNING_SEEDS", "EVALUATION_SEEDS", "ROBUST_WINDOW", "evaluation_seeds", "tuning_seeds",
           "is_evaluation_seed", "binomial_interval", "count_text", "robust_criterion", "robust",
           "SeedError"]


class SeedError(AtriasValueError):
    """A bad seed count or seed set of the evaluation protocol."""


#: Seeds on which parameters are tuned and mechanisms explored (never reported as a result).
TUNING_SEEDS = range(0, 1000)
#: Seeds the reported counts come from (10000 up; no tuning looks at them).
EVALUATION_SEEDS = range(10000, 1_000_000)
#: The last seconds of a completed run that must still hold a gait for it to count as robust (s).
ROBUST_WINDOW = 5.0


def _count(name: str, n) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise SeedError(f"{name} = {n!r}: must be a whole number >= 0")
    return n


def evaluation_seeds(n: int, start: int = 0) -> tuple[int, ...]:
    """The ``n`` evaluation seeds from the ``start``-th on: 10000 + start, ..."""
    n, start = _count("n", n), _count("start", start)
    first = EVALUATION_SEEDS.start + start
    if first + n > EVALUATION_SEEDS.stop:
        raise SeedError(f"start + n = {start + n}: beyond the {len(EVALUATION_SEEDS)} evaluation seeds")
    return tuple(range(first, first + n))


def tuning_seeds(n: int, start: int = 0) -> tuple[int, ...]:
    """The ``n`` tuning seeds from ``start`` on (0-999)."""
    n, start = _count("n", n), _count("start", start)
    if start + n > TUNING_SEEDS.stop:
        raise SeedError(f"start + n = {start + n}: beyond the {len(TUNING_SEEDS)} tuning seeds (0-999)")
    return tuple(range(start, start + n))


def is_evaluation_seed(seed: int) -> bool:
    """True for a seed of :data:`EVALUATION_SEEDS`."""
    return isinstance(seed, int) and not isinstance(seed, bool) and seed in EVALUATION_SEEDS


def binomial_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) two-sided ``confidence`` interval of a success probability after
    ``k`` successes in ``n`` trials: the beta quantiles B(a/2; k, n-k+1) and B(1-a/2; k+1, n-k),
    with 0 and 1 at the ends (k = 0, k = n). It covers the true probability at least ``confidence``
    of the time for every p (conservative)."""
    from scipy.stats import beta

    k, n = _count("k", k), _count("n", n)
    if n == 0 or k > n:
        raise SeedError(f"k = {k}, n = {n}: need 0 <= k <= n and n >= 1")
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not 0 < confidence < 1:
        raise SeedError(f"confidence = {confidence!r}: must be a number in (0, 1)")
    a = 1.0 - float(confidence)
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def count_text(k: int, n: int, confidence: float = 0.95) -> str:
    """``"k of n (95 % interval lo-hi %)"``, the way counts are reported."""
    lo, hi = binomial_interval(k, n, confidence)
    return f"{k} of {n} ({confidence * 100:.0f} % interval {lo * 100:.0f}-{hi * 100:.0f} %)"


def robust_criterion(controller: str = "run", window: float = ROBUST_WINDOW):
    """The gait criterion of a robust run over the last ``window`` s: the controller's criterion of
    :data:`atrias_pin.logs.GAIT_CRITERIA` with its window, its flight-phase count and its forward
    progress scaled to ``window`` (a flight phase every 1.25 s at least, 0.3 m/s on average)."""
    from ..logs.gait import GAIT_CRITERIA, RUNNING_CRITERION

    base = GAIT_CRITERIA.get(controller, RUNNING_CRITERION)
    scale = window / base.window
    progress = None if base.min_progress is None else base.min_progress * scale
    return dataclasses.replace(base, window=float(window), min_apexes=max(1, int(math.floor(window / 1.25))),
                               min_progress=progress)


def robust(run_dir: str | os.PathLike, window: float = ROBUST_WINDOW) -> tuple[bool, str]:
    """(robust, why not) of a run directory: it reached its end time (status ``completed``, or
    ``failing`` by the writer's 1.5 s criterion) and its last ``window`` s pass
    :func:`robust_criterion` for the run's controller. The longer window judges the flight phases
    over several strides, so a slow gait (0.8 s strides) is not failed by one stride's timing at the
    end, while a fall, a stumble or a pitch excursion in the last 5 s fails it."""
    from ..logs import read_run
    from ..logs.gait import gait_check

    run = read_run(run_dir)
    if run.status not in ("completed", "failing"):  # it did not reach its end time
        return False, f"status {run.status}"
    options = run.metadata.get("sweep_inputs") or run.metadata.get("run_options") or {}
    mode = run.metadata.get("controller_mode") or options.get("controller") or "run"
    verdict = gait_check(run.log, run.events, robust_criterion(str(mode), window))
    return verdict.passed, verdict.reason
