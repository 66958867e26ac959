"""The evaluation protocol (atrias_pin.experiments.seeds): disjoint seed sets, the experiments on
evaluation seeds, the exact binomial interval, and the robust-run rule."""

import numpy as np
import pytest


def test_tuning_and_evaluation_seeds_are_disjoint_and_every_experiment_uses_evaluation_seeds():
    from atrias_pin.experiments.paper import EXPERIMENTS
    from atrias_pin.experiments.seeds import (EVALUATION_SEEDS, TUNING_SEEDS, evaluation_seeds,
                                              is_evaluation_seed, tuning_seeds)

    assert TUNING_SEEDS.stop <= EVALUATION_SEEDS.start
    assert set(tuning_seeds(1000)).isdisjoint(evaluation_seeds(1000))
    assert evaluation_seeds(3) == (10000, 10001, 10002) and evaluation_seeds(2, start=5) == (10005, 10006)
    for exp in EXPERIMENTS.values():
        for seeds in (exp.seeds, exp.quick_seeds):
            assert all(is_evaluation_seed(s) for s in seeds), (exp.name, seeds)


@pytest.mark.parametrize("k, n", [(0, 8), (1, 8), (7, 8), (8, 8), (16, 16), (10, 16), (0, 1), (37, 688)])
def test_binomial_interval_is_clopper_pearson(k, n):
    """Against scipy's exact binomial test interval (a second implementation), to 1e-9, and the
    defining property at the ends: P(X >= k | p_lo) = 0.025 and P(X <= k | p_hi) = 0.025."""
    from scipy.stats import binom, binomtest

    from atrias_pin.experiments.seeds import binomial_interval

    lo, hi = binomial_interval(k, n)
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert abs(lo - ref.low) < 1e-9 and abs(hi - ref.high) < 1e-9
    if k > 0:
        assert abs(binom.sf(k - 1, n, lo) - 0.025) < 1e-9
    if k < n:
        assert abs(binom.cdf(k, n, hi) - 0.025) < 1e-9


def test_binomial_interval_rejects_bad_counts():
    from atrias_pin.experiments.seeds import SeedError, binomial_interval, count_text, evaluation_seeds

    for k, n in ((3, 2), (-1, 4), (1, 0), (1.5, 4)):
        with pytest.raises(SeedError, match="k"):
            binomial_interval(k, n)
    with pytest.raises(SeedError, match="confidence"):
        binomial_interval(1, 2, confidence=1.5)
    with pytest.raises(SeedError, match="n = -1"):
        evaluation_seeds(-1)
    assert count_text(16, 16) == "16 of 16 (95 % interval 79-100 %)"


def test_robust_criterion_scales_the_gait_criterion_to_its_window():
    from atrias_pin.experiments.seeds import robust_criterion
    from atrias_pin.logs.gait import RUNNING_CRITERION

    c = robust_criterion("run")
    assert c.window == 5.0 and c.min_apexes == 4
    assert c.min_progress == pytest.approx(RUNNING_CRITERION.min_progress * 5.0 / RUNNING_CRITERION.window)
    assert c.min_apex_above_ground == RUNNING_CRITERION.min_apex_above_ground
    assert robust_criterion("hop").min_progress is None


def test_robust_needs_the_last_seconds_to_hold_a_gait(tmp_path):
    """A completed run whose last 5 s hold no flight phase is not robust, though its last 1.5 s
    (the writer's criterion window) are not judged that way: a standing log written as a run."""
    from atrias_pin.experiments.seeds import robust
    from atrias_pin.logs import RunWriter

    t = np.arange(0.0, 8.0, 0.001)
    w = RunWriter(tmp_path / "r", metadata={"gait_criterion": None, "controller_mode": "run"})
    w.append_many({"time": t, "com_z": 1.0 + 0 * t, "com_vx": 1.0 + 0 * t, "torso_pitch": 0 * t})
    w.close("completed")
    ok, why = robust(tmp_path / "r")
    assert not ok and "flight phases" in why


def test_robust_judges_a_slow_gait_over_the_whole_window(tmp_path):
    """A run closed ``failing`` (the writer's 1.5 s check: one apex in it, the strides take 0.8 s)
    whose last 5 s hold six apexes 1.1 m up at 2 m/s counts as robust; the same run with the trunk
    at 0.5 rad over its last second does not, and a run that fell never does."""
    from atrias_pin.experiments.seeds import robust
    from atrias_pin.logs import RunWriter

    t = np.arange(0.0, 8.0, 0.001)
    z = 1.0 + 0.1 * np.abs(np.sin(np.pi * (t + 0.4) / 0.8))  # maxima every 0.8 s
    for name, pitch, status in (("ok", 0 * t, "failing"), ("pitched", np.where(t > 7.0, 0.5, 0.0), "failing"),
                                ("fell", 0 * t, "fell")):
        w = RunWriter(tmp_path / name, metadata={"gait_criterion": None, "controller_mode": "run"})
        w.append_many({"time": t, "com_z": z, "com_vx": 2.0 + 0 * t, "torso_pitch": pitch})
        w.close(status, "test")
    assert robust(tmp_path / "ok") == (True, "")
    ok, why = robust(tmp_path / "pitched")
    assert not ok and "trunk pitch" in why
    assert robust(tmp_path / "fell") == (False, "status fell")
