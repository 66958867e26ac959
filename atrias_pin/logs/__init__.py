"""Run directories: the gait-log schema, a crash-safe streaming writer, readers, gait metrics.

A run directory holds ``metadata.json`` (parameters, seed, versions, status), ``log.parquet``
(one row per tick, one column per signal; ``log.parquet.parts/`` while the run is open or
after a kill) and ``events.parquet`` (touchdown / takeoff / apex with state). Every file is
readable with pandas or pyarrow alone; see docs/run_directory.md.

Typical use::

    from atrias_pin import logs

    with logs.RunWriter("runs/demo", metadata={"parameters": params, "seed": 1}) as run:
        for tick in simulation:
            run.append({"time": t, "com_x": x, ..., "contact.left": "stick"})
            run.event(t, "touchdown", "left", com_x=x, com_z=z, com_vx=vx, com_vz=vz)
        run.set_status("fell", "torso pitch 1.2 rad > 1.0 rad")  # else "completed"

    verdict = logs.gait_check(run.log, run.events)  # the last 1 s: still running?

    run = logs.read_run("runs/demo")
    stats = logs.summary_stats(run.log, run.events, skip_steps=3)

This package does not depend on the simulator (or on Pinocchio, apart from recording its
version when it is importable), except :func:`stances.stance_table`, which takes the robot model
to find the feet and imports it when called.
"""

from . import gait, metrics, schema, stances
from .errors import CorruptRunError, LogArgumentError, LogSchemaError, LogTypeError, RunClosedError, RunDirectoryError
from .jsonable import to_jsonable
from .gait import GaitCriterion, GaitVerdict, gait_check
from .metrics import apex_table, flight_phases, summary_stats
from .stances import compare_stances, stance_table
from .reader import RunDirectory, find_runs, is_run_directory, read_run
from .writer import RESERVED_METADATA_KEYS, RunWriter, package_versions, platform_info

__all__ = [
    "RunWriter", "RunDirectory", "read_run", "is_run_directory", "find_runs",
    "RunDirectoryError", "CorruptRunError", "LogSchemaError", "LogArgumentError", "LogTypeError", "RunClosedError",
    "RESERVED_METADATA_KEYS",
    "apex_table", "flight_phases", "summary_stats", "to_jsonable", "stance_table", "compare_stances",
    "package_versions", "platform_info", "schema", "metrics", "stances",
    "gait", "gait_check", "GaitCriterion", "GaitVerdict",
]
