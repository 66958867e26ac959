"""RunWriter and read_run: round trips, statuses, metadata, directory checks, schema errors."""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from atrias_pin import logs
from atrias_pin.logs import LogSchemaError, RunDirectoryError, RunWriter, read_run
from atrias_pin.logs import schema


def tick(i: int) -> dict:
    """A deterministic row with float and string columns."""
    t = i * 1e-3
    return {
        "time": t,
        "com_x": 0.5 * t,
        "com_z": 1.0 + 0.01 * math.sin(i),
        "com_vx": 0.5,
        "q.left_thigh_front": 0.1 * i,
        "contact.left": ("stick", "slip", "none")[i % 3],
        "ctrl.phase": "flight" if i % 2 else "stance",
    }


def expected_frame(n: int) -> pd.DataFrame:
    return pd.DataFrame([tick(i) for i in range(n)])


def assert_log_equal(log: pd.DataFrame, expected: pd.DataFrame) -> None:
    assert list(log.columns) == list(expected.columns)
    assert len(log) == len(expected)
    for column in expected.columns:
        if expected[column].dtype.kind == "f":
            assert log[column].dtype == np.float64, column
            np.testing.assert_array_equal(log[column].to_numpy(), expected[column].to_numpy())
        else:
            assert log[column].astype(object).tolist() == expected[column].astype(object).tolist()


# --------------------------------------------------------------------------- round trips

def test_round_trip_rows_events_metadata(tmp_path):
    run_dir = tmp_path / "run"
    with RunWriter(run_dir, metadata={"seed": 7, "controller": "smm"}, flush_every=16) as writer:
        for i in range(100):
            writer.append(tick(i))
        writer.event(0.010, "touchdown", "left", com_x=0.005, com_z=0.95, com_vx=0.5, com_vz=-0.3)
        writer.event(0.050, "apex", com_z=1.02)
        writer.event(0.080, "stride-marker")  # free event names are allowed
    run = read_run(run_dir)
    assert run.status == "completed" and run.complete and run.status_reason == ""
    assert run.log_source == "log.parquet"
    assert not (run_dir / schema.LOG_PARTS_DIR).exists()
    assert_log_equal(run.log, expected_frame(100))
    events = run.events
    assert list(events.columns[:3]) == ["time", "event", "side"]
    assert events["event"].tolist() == ["touchdown", "apex", "stride-marker"]
    assert events["side"].tolist() == ["left", "", ""]
    assert events["com_z"].tolist()[:2] == [0.95, 1.02]
    assert math.isnan(events["com_z"].iloc[2]) and math.isnan(events["com_vx"].iloc[1])
    assert (events.dtypes.drop(["event", "side"]) == np.float64).all()
    meta = run.metadata
    assert meta["seed"] == 7 and meta["controller"] == "smm"
    assert meta["n_ticks"] == 100 and meta["n_events"] == 3
    assert meta["sim_time_s"] == pytest.approx(0.099)
    assert meta["wall_time_s"] > 0
    assert meta["columns"]["contact.left"] == {"dtype": "string", "unit": ""}
    assert meta["columns"]["com_vx"] == {"dtype": "float64", "unit": "m/s"}
    for package in ("python", "numpy", "pyarrow", "pinocchio", "atrias_pin"):
        assert package in meta["versions"]
    assert meta["platform"]["system"]


def test_plain_pandas_reads_every_file(tmp_path):
    """The run is readable without atrias_pin: pandas / json only."""
    run_dir = tmp_path / "run"
    with RunWriter(run_dir, metadata={}, flush_every=10) as writer:
        for i in range(35):
            writer.append(tick(i))
        writer.event(0.01, "takeoff", "right", com_z=1.0)
    assert_log_equal(pd.read_parquet(run_dir / "log.parquet"), expected_frame(35))
    assert pd.read_parquet(run_dir / "events.parquet")["event"].tolist() == ["takeoff"]
    assert json.loads((run_dir / "metadata.json").read_text())["status"] == "completed"


def test_parts_are_readable_while_running(tmp_path):
    """Before close, the flushed rows are in part files that pandas reads as one dataset,
    in order, ignoring the writer's temporary files."""
    run_dir = tmp_path / "run"
    writer = RunWriter(run_dir, metadata={}, flush_every=10, flush_interval_s=None)
    for i in range(125):
        writer.append(tick(i))
    (run_dir / schema.LOG_PARTS_DIR / ".part-99999999.parquet.tmp").write_bytes(b"half a file")
    parts = sorted(p.name for p in (run_dir / schema.LOG_PARTS_DIR).glob("part-*"))
    assert parts == [schema.part_file_name(i) for i in range(12)]
    assert_log_equal(pd.read_parquet(run_dir / schema.LOG_PARTS_DIR), expected_frame(120))
    live = read_run(run_dir)
    assert live.status == "running" and not live.complete
    assert live.log_source == schema.LOG_PARTS_DIR
    assert len(live.log) == 120 and live.metadata["n_ticks"] == 120
    writer.close()
    assert_log_equal(read_run(run_dir).log, expected_frame(125))


def test_append_many_matches_append(tmp_path):
    frame = expected_frame(50)
    with RunWriter(tmp_path / "a", metadata={}, flush_every=7) as writer:
        for _, row in frame.iterrows():
            writer.append(row.to_dict())
    with RunWriter(tmp_path / "b", metadata={}, flush_every=7) as writer:
        writer.append_many({c: frame[c].to_numpy()[:20] for c in frame.columns})
        writer.append(tick(20))
        writer.append_many(frame.iloc[21:])  # a DataFrame is accepted too
    assert_log_equal(read_run(tmp_path / "a").log, frame)
    assert_log_equal(read_run(tmp_path / "b").log, frame)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(chunks=st.lists(st.integers(min_value=0, max_value=23), max_size=8),
       flush_every=st.integers(min_value=1, max_value=30))
def test_any_mix_of_appends_and_flushes_keeps_order(tmp_path_factory, chunks, flush_every):
    """Any sequence of row appends, column blocks (empty ones included: ``{}`` and columns of
    length 0 are documented no-ops) and flushes gives the rows in order."""
    run_dir = tmp_path_factory.mktemp("prop") / "run"
    n = 0
    columns = {name: "string" if isinstance(value, str) else "float64" for name, value in tick(0).items()}
    with RunWriter(run_dir, metadata={}, flush_every=flush_every, columns=columns) as writer:
        for k, size in enumerate(chunks):
            if k % 2:
                block = {c: [tick(i)[c] for i in range(n, n + size)] for c in columns}
                if size == 0 and k % 4 == 3:
                    block = {}  # an empty mapping: no rows at all
                writer.append_many(block)
            else:
                for i in range(n, n + size):
                    writer.append(tick(i))
            n += size
            if k % 3 == 2:
                writer.flush()
    run = read_run(run_dir)
    assert run.metadata["n_ticks"] == n
    assert_log_equal(run.log, expected_frame(n) if n else run.log.iloc[:0])


def test_empty_blocks_append_nothing(tmp_path):
    """append_many of zero rows is a no-op: ``{}`` always, zero-length columns once the columns
    are fixed (names still checked) and, before that, without fixing them."""
    run_dir = tmp_path / "run"
    with RunWriter(run_dir, metadata={}) as writer:
        writer.append_many({})
        writer.append_many(pd.DataFrame())
        writer.append_many({"time": [], "ctrl.phase": []})  # zero rows: the columns stay open
        assert writer.columns is None and writer.n_ticks == 0
        writer.append({"time": 0.0, "ctrl.phase": "stance"})  # so a string column is still possible
        writer.append_many({})
        writer.append_many({"time": np.zeros(0), "ctrl.phase": []})
        assert writer.n_ticks == 1
        with pytest.raises(LogSchemaError, match=r"unknown columns \['com_z'\]"):
            writer.append_many({"time": [], "com_z": []})
        with pytest.raises(LogSchemaError, match="append_many: columns must be a dict"):
            writer.append_many([("time", [0.0])])
        with pytest.raises(LogSchemaError, match="row must be a non-empty dict"):
            RunWriter(tmp_path / "other", metadata={}).append({})  # a row is one tick: never empty
    run = read_run(run_dir)
    assert run.metadata["n_ticks"] == 1 and run.log["ctrl.phase"].tolist() == ["stance"]


def test_columns_given_up_front_and_empty_run(tmp_path):
    columns = {"time": "float64", "com_z": "float64", "contact.right": "string"}
    with RunWriter(tmp_path / "empty", metadata={}, columns=columns):
        pass
    run = read_run(tmp_path / "empty")
    assert run.status == "completed" and list(run.log.columns) == list(columns) and len(run.log) == 0
    assert run.log["contact.right"].dtype != np.float64
    assert len(run.events) == 0 and list(run.events.columns) == ["time", "event", "side"]
    with RunWriter(tmp_path / "nothing", metadata={}):
        pass
    assert read_run(tmp_path / "nothing").log.shape == (0, 0)
    assert pd.read_parquet(tmp_path / "nothing" / "log.parquet").shape == (0, 0)


def test_float_storage_and_special_values(tmp_path):
    with RunWriter(tmp_path / "run", metadata={}) as writer:
        writer.append({"time": 0.0, "x": np.float32(1.5), "k": np.int64(3), "flag": True})
        writer.append({"time": 1e-3, "x": None, "k": math.inf, "flag": np.bool_(False)})
        writer.append({"time": 2e-3, "x": np.array(2.5), "k": -0.0, "flag": 0})
    log = read_run(tmp_path / "run").log
    assert (log.dtypes == np.float64).all()
    assert log["x"].iloc[0] == 1.5 and math.isnan(log["x"].iloc[1]) and log["x"].iloc[2] == 2.5
    assert log["k"].tolist() == [3.0, math.inf, 0.0]
    assert log["flag"].tolist() == [1.0, 0.0, 0.0]


# --------------------------------------------------------------------------- statuses

def test_exception_in_with_block_gives_error_status_and_readable_log(tmp_path):
    run_dir = tmp_path / "run"
    with pytest.raises(ZeroDivisionError):
        with RunWriter(run_dir, metadata={}, flush_every=8) as writer:
            for i in range(30):
                writer.append(tick(i))
            1 / 0
    run = read_run(run_dir)
    assert run.status == "error" and run.complete
    assert "ZeroDivisionError" in run.status_reason and "division by zero" in run.status_reason
    assert_log_equal(run.log, expected_frame(30))  # buffered rows were written on close


def test_keyboard_interrupt_gives_interrupted(tmp_path):
    run_dir = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        with RunWriter(run_dir, metadata={}) as writer:
            for i in range(5):
                writer.append(tick(i))
            raise KeyboardInterrupt
    run = read_run(run_dir)
    assert run.status == "interrupted" and "KeyboardInterrupt" in run.status_reason
    assert len(run.log) == 5


def test_set_status_is_kept_by_clean_exit_but_not_by_exception(tmp_path):
    with RunWriter(tmp_path / "fell", metadata={}) as writer:
        writer.append(tick(0))
        writer.set_status("fell", "torso pitch 1.2 rad > 1.0 rad")
    run = read_run(tmp_path / "fell")
    assert (run.status, run.status_reason) == ("fell", "torso pitch 1.2 rad > 1.0 rad")
    with pytest.raises(RuntimeError):
        with RunWriter(tmp_path / "err", metadata={}) as writer:
            writer.set_status("diverged", "energy grew")
            raise RuntimeError("boom")
    assert read_run(tmp_path / "err").status == "error"


def test_explicit_close_status_validation_and_idempotence(tmp_path):
    writer = RunWriter(tmp_path / "run", metadata={})
    writer.append(tick(0))
    with pytest.raises(ValueError, match="status must be one of .*'completed'.*got 'running'"):
        writer.close("running")
    with pytest.raises(ValueError, match="got 'done'"):
        writer.set_status("done")
    writer.close("diverged", "|v| > 100 m/s")
    writer.close("completed")  # second close does nothing
    assert writer.closed and writer.status == "diverged"
    assert read_run(tmp_path / "run").status == "diverged"
    with pytest.raises(RuntimeError, match="already closed"):
        writer.append(tick(1))


# --------------------------------------------------------------------------- metadata

class Terrain(enum.Enum):
    FLAT = "flat"
    STEPS = "steps"


@dataclasses.dataclass(frozen=True)
class Params:
    stiffness: np.float64
    gains: np.ndarray
    limits: tuple
    preset: Path
    terrain: Terrain


def test_metadata_with_numpy_dataclasses_paths_is_strict_json(tmp_path):
    params = Params(np.float64(16000.0), np.array([[1.0, 2.0], [3.0, 4.0]]), (np.int32(1), 2.5),
                    Path("/presets/300Nm.toml"), Terrain.STEPS)
    metadata = {
        "parameters": params,
        "seed": np.int64(42),
        "flags": {np.bool_(True), False},
        "limits": {"torque": math.inf, "unknown": math.nan},
        "per_leg": {1: np.float32(0.25)},
        "terrain": {"kind": "steps", "heights": np.linspace(0.0, 0.02, 3)},
    }
    with RunWriter(tmp_path / "run", metadata=metadata):
        pass
    text = (tmp_path / "run" / "metadata.json").read_text()

    def no_constants(name):
        raise AssertionError(f"non-standard JSON constant {name} in metadata.json")

    meta = json.loads(text, parse_constant=no_constants)
    assert meta["parameters"] == {
        "stiffness": 16000.0, "gains": [[1.0, 2.0], [3.0, 4.0]], "limits": [1, 2.5],
        "preset": "/presets/300Nm.toml", "terrain": "steps"}
    assert meta["seed"] == 42 and type(meta["seed"]) is int
    assert meta["flags"] == [False, True]
    assert meta["limits"] == {"torque": "inf", "unknown": "nan"}
    assert meta["per_leg"] == {"1": 0.25}
    assert meta["terrain"]["heights"] == [0.0, 0.01, 0.02]
    assert read_run(tmp_path / "run").metadata["seed"] == 42


def test_metadata_errors_happen_before_anything_is_created(tmp_path):
    run_dir = tmp_path / "run"
    with pytest.raises(TypeError, match=r"metadata\['controller'\].*object"):
        RunWriter(run_dir, metadata={"controller": object()})
    with pytest.raises(ValueError, match="reserved"):
        RunWriter(run_dir, metadata={"status": "fine"})
    with pytest.raises(ValueError, match="flush_every must be an int >= 1"):
        RunWriter(run_dir, metadata={}, flush_every=0)
    with pytest.raises(LogSchemaError, match="dtype 'int8'"):
        RunWriter(run_dir, metadata={}, columns={"time": "int8"})
    assert not run_dir.exists()


# --------------------------------------------------------------------------- directory checks

def test_path_below_a_regular_file_is_refused(tmp_path):
    blocker = tmp_path / "somefile"
    blocker.write_text("not a directory")
    target = blocker / "run"
    with pytest.raises(RunDirectoryError) as info:
        RunWriter(target, metadata={})
    assert str(target) in str(info.value) and "not a directory" in str(info.value)
    assert isinstance(info.value, ValueError)
    with pytest.raises(RunDirectoryError, match="exists and is not a directory"):
        RunWriter(blocker, metadata={})
    assert blocker.read_text() == "not a directory"


def test_unwritable_location_is_refused():
    target = Path("/proc/atrias_pin_test_run/run")
    with pytest.raises(RunDirectoryError) as info:
        RunWriter(target, metadata={})
    assert str(target) in str(info.value) and "cannot be created" in str(info.value)


def test_non_empty_directory_is_never_touched(tmp_path):
    (tmp_path / "notes.txt").write_text("keep me")
    for overwrite in (False, True):
        with pytest.raises(RunDirectoryError, match="is not empty .*not a run directory"):
            RunWriter(tmp_path, metadata={}, overwrite=overwrite)
    assert (tmp_path / "notes.txt").read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_previous_run_needs_overwrite(tmp_path):
    run_dir = tmp_path / "run"
    with RunWriter(run_dir, metadata={"seed": 1}) as writer:
        writer.append(tick(0))
    (run_dir / "animation.html").write_text("<html></html>")
    with pytest.raises(RunDirectoryError, match="contains a previous run .*overwrite=True"):
        RunWriter(run_dir, metadata={"seed": 2})
    assert read_run(run_dir).metadata["seed"] == 1
    with RunWriter(run_dir, metadata={"seed": 2}, overwrite=True) as writer:
        writer.append(tick(5))
    run = read_run(run_dir)
    assert run.metadata["seed"] == 2 and run.log["time"].tolist() == [0.005]
    assert not (run_dir / "animation.html").exists()


def test_empty_existing_directory_is_used(tmp_path):
    with RunWriter(tmp_path, metadata={}) as writer:
        writer.append(tick(0))
    assert read_run(tmp_path).complete


def test_live_run_is_not_overwritten(tmp_path):
    run_dir = tmp_path / "run"
    RunWriter(run_dir, metadata={})  # left open: status "running", pid = this process
    meta_path = run_dir / "metadata.json"
    meta = json.loads(meta_path.read_text())
    meta["pid"] = 1  # pretend another live process (pid 1 always exists) is writing it
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(RunDirectoryError, match="still being written by process 1"):
        RunWriter(run_dir, metadata={}, overwrite=True)


# --------------------------------------------------------------------------- schema errors

def test_row_keys_must_match_the_columns(tmp_path):
    with RunWriter(tmp_path / "run", metadata={}) as writer:
        writer.append({"time": 0.0, "com_z": 1.0})
        with pytest.raises(LogSchemaError, match=r"missing columns \['com_z'\].*unknown columns \['com_x'\]"):
            writer.append({"time": 0.0, "com_x": 1.0})
        with pytest.raises(LogSchemaError, match=r"unknown columns \['extra'\]"):
            writer.append({"time": 0.0, "com_z": 1.0, "extra": 2.0})
        with pytest.raises(LogSchemaError, match="missing columns"):
            writer.append_many({"time": [0.1]})
        with pytest.raises(LogSchemaError, match="same length"):
            writer.append_many({"time": [0.1, 0.2], "com_z": [1.0]})
    assert len(read_run(tmp_path / "run").log) == 1


def test_bad_values_name_column_tick_and_value_and_only_they_are_dropped(tmp_path):
    run_dir = tmp_path / "run"
    writer = RunWriter(run_dir, metadata={}, flush_every=4, flush_interval_s=None)

    def row(t, com_z=1.0, contact="stick"):
        return {"time": t, "com_z": com_z, "contact.left": contact}

    writer.append(row(0.0))
    writer.append(row(1.0, com_z="1.5"))  # a numeric string is still not a number
    writer.append(row(2.0, contact="none"))
    with pytest.raises(LogSchemaError, match=r"column 'com_z' \(float64\) got '1.5' .* at tick 1"):
        writer.append(row(3.0, contact="slip"))  # 4 rows buffered: the flush finds the bad one
    with pytest.raises(LogSchemaError, match=r"'contact.left' \(string\) got 'flying'.*'stick', 'slip', 'none'"):
        writer.append(row(4.0, contact="flying"))
    writer.append(row(5.0))
    assert read_run(run_dir).log["time"].tolist() == [0.0, 2.0, 3.0, 5.0]
    writer.append(row(6.0, com_z=[1.0]))
    with pytest.raises(LogSchemaError, match=r"'com_z' \(float64\) got \[1.0\] of type list"):
        writer.close()
    run = read_run(run_dir)
    assert run.log["time"].tolist() == [0.0, 2.0, 3.0, 5.0]
    assert run.complete and "rows dropped" in run.status_reason
    with pytest.raises(LogSchemaError, match="state 'com_z'"):
        RunWriter(tmp_path / "b", metadata={}).event(0.0, "apex", com_z="high")
    with pytest.raises(LogSchemaError, match=r"side must be one of \('left', 'right', ''\)"):
        RunWriter(tmp_path / "c", metadata={}).event(0.0, "touchdown", "middle")
    with pytest.raises(LogSchemaError, match="finite number"):
        RunWriter(tmp_path / "d", metadata={}).event(math.nan, "apex")


def test_time_based_flush(tmp_path, monkeypatch):
    from atrias_pin.logs import writer as writer_module

    clock = [100.0]
    monkeypatch.setattr(writer_module._time, "monotonic", lambda: clock[0])
    writer = RunWriter(tmp_path / "run", metadata={}, flush_every=10_000, flush_interval_s=5.0)
    writer.append(tick(0))
    writer.append(tick(1))
    assert read_run(tmp_path / "run").log_source is None
    clock[0] += 5.0
    writer.append(tick(2))
    assert len(read_run(tmp_path / "run").log) == 3
    writer.close()


def test_parquet_columns_carry_units(tmp_path):
    with RunWriter(tmp_path / "run", metadata={}) as writer:
        writer.append({"time": 0.0, "grf.left.z": 800.0, "ctrl.gain": 2.0})
    fields = pq.read_schema(tmp_path / "run" / "log.parquet")
    assert fields.field("time").metadata == {b"unit": b"s"}
    assert fields.field("grf.left.z").metadata == {b"unit": b"N"}
    assert fields.field("ctrl.gain").metadata is None


def test_package_exports():
    for name in ("RunWriter", "read_run", "RunDirectory", "is_run_directory", "apex_table",
                 "summary_stats", "RunDirectoryError", "schema"):
        assert hasattr(logs, name), name
