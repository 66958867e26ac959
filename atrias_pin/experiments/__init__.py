"""Experiments: sweeps of runs over a grid of options, in parallel (and the paper's scenarios).

Typical use::

    from atrias_pin.experiments import load_sweep_spec, run_sweep

    spec = load_sweep_spec("sweep.toml")          # checked before anything runs
    table = run_sweep(spec, "sweeps/demo", workers=2)

``run_point(inputs, run_dir)`` is the function a worker runs for one point and ``run_metrics(run)``
the metric extraction it uses. See docs/sweeps.md.
"""

from .metrics import METRIC_COLUMNS, run_metrics
from .spec import SweepSpec, SweepSpecError, load_sweep_spec, sweep_spec_from_dict
from .sweep import (FINISHED_STATUSES, RESULT_COLUMNS, SweepError, point_hash, read_results, run_point,
                    run_sweep)

__all__ = ["SweepSpec", "SweepSpecError", "SweepError", "load_sweep_spec", "sweep_spec_from_dict",
           "run_sweep", "run_point", "point_hash", "read_results", "run_metrics", "METRIC_COLUMNS",
           "RESULT_COLUMNS", "FINISHED_STATUSES"]
