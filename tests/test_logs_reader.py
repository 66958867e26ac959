"""read_run / is_run_directory / find_runs on good and bad paths, schema names, JSON."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from atrias_pin.logs import (RunDirectoryError, RunWriter, find_runs, is_run_directory,
                             read_run, schema, to_jsonable)


def test_missing_path_file_and_plain_directory_are_refused(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(RunDirectoryError, match=f"{re.escape(str(missing))}.*does not exist"):
        read_run(missing)
    a_file = tmp_path / "log.csv"
    a_file.write_text("t\n")
    with pytest.raises(RunDirectoryError, match="is a file, not a directory"):
        read_run(a_file)
    with pytest.raises(RunDirectoryError, match="not a run directory: it has no metadata.json"):
        read_run(tmp_path)
    (tmp_path / "metadata.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(RunDirectoryError, match="format 'something-else', expected 'atrias-pin-run'"):
        read_run(tmp_path)
    (tmp_path / "metadata.json").write_text("{not json")
    with pytest.raises(RunDirectoryError, match="cannot be read as JSON"):
        read_run(tmp_path)
    assert not is_run_directory(tmp_path) and not is_run_directory(missing)


def test_find_runs_and_is_run_directory(tmp_path):
    for name in ("sweep/a", "sweep/b", "single"):
        with RunWriter(tmp_path / name, metadata={"name": name}) as writer:
            writer.append({"time": 0.0})
    (tmp_path / "sweep" / "notes").mkdir()
    found = find_runs(tmp_path)
    assert found == sorted([tmp_path / "single", tmp_path / "sweep/a", tmp_path / "sweep/b"])
    assert all(is_run_directory(p) for p in found)
    assert find_runs(tmp_path / "single") == [tmp_path / "single"]
    assert not is_run_directory(tmp_path / "sweep")


def test_a_run_without_rows_yet_reads_as_empty(tmp_path):
    run_dir = tmp_path / "run"
    writer = RunWriter(run_dir, metadata={}, columns={"time": "float64", "contact.left": "string"})
    run = read_run(run_dir)
    assert run.status == "running" and run.log_source is None
    assert list(run.log.columns) == ["time", "contact.left"] and len(run.log) == 0
    assert list(run.events.columns) == ["time", "event", "side"] and len(run.events) == 0
    assert list(run.read_log(columns=["time"]).columns) == ["time"]
    with pytest.raises(RunDirectoryError, match=r"no columns \['com_z'\]"):
        run.read_log(columns=["com_z"])
    writer.close()


def test_read_log_subset_of_columns(tmp_path):
    with RunWriter(tmp_path / "run", metadata={}) as writer:
        writer.append_many({"time": np.arange(5.0), "com_z": np.ones(5), "com_x": np.zeros(5)})
    run = read_run(tmp_path / "run")
    assert list(run.read_log(columns=["com_z"]).columns) == ["com_z"]
    assert run.columns == ["time", "com_z", "com_x"]


# --------------------------------------------------------------------------- schema

def test_column_name_helpers_follow_the_convention():
    assert schema.q("left_thigh_front") == "q.left_thigh_front"
    assert schema.v("boom_yaw") == "v.boom_yaw"
    assert schema.tau("right_motor_back") == "tau.right_motor_back"
    assert schema.grf("left", "z") == "grf.left.z"
    assert schema.contact("right") == "contact.right"
    assert schema.terrain_height("left") == "terrain_height.left"
    assert schema.ctrl("stance.force_z") == "ctrl.stance.force_z"
    with pytest.raises(ValueError, match=r"side must be one of \('left', 'right'\), got 'middle'"):
        schema.grf("middle", "z")
    with pytest.raises(ValueError, match="axis must be one of"):
        schema.grf("left", "y")
    with pytest.raises(ValueError, match="joint must be a non-empty name"):
        schema.q("left thigh")


def test_parse_units_and_dtypes():
    assert schema.parse_column("grf.left.z") == ("grf", ("left", "z"))
    assert schema.parse_column("ctrl.stance.force_z") == ("ctrl", ("stance.force_z",))
    assert schema.parse_column("com_vx") == ("com_vx", ())
    assert schema.parse_column("whatever") == ("other", ("whatever",))
    assert [schema.unit_of(c) for c in ("time", "com_z", "com_vz", "torso_pitch", "q.a", "v.a",
                                        "tau.a", "grf.left.x", "terrain_height.right",
                                        "contact.left", "ctrl.x")] == \
        ["s", "m", "m/s", "rad", "rad", "rad/s", "N*m", "N", "m", "", None]
    assert schema.default_dtype("contact.left") == "string"
    assert schema.default_dtype("q.left_hip") == "float64"
    assert schema.part_index(schema.part_file_name(42)) == 42
    assert schema.part_index(".part-00000001.parquet.tmp") is None


def test_to_jsonable_rejects_unknown_objects_with_their_location():
    class Opaque:
        pass

    with pytest.raises(TypeError, match=r"metadata\['parameters'\]\['gains'\]\[1\].*Opaque"):
        to_jsonable({"parameters": {"gains": [1.0, Opaque()]}}, "metadata")

    @dataclasses.dataclass
    class Inner:
        value: np.float32

    assert to_jsonable({"inner": Inner(np.float32(0.5)), "c": 1 + 2j, "p": Path("a/b"),
                        "nan": np.float64(math.nan), "arr": np.array([1, 2], dtype=np.int8)}) == \
        {"inner": {"value": 0.5}, "c": [1.0, 2.0], "p": "a/b", "nan": "nan", "arr": [1, 2]}


def _closed_run(path, n=200):
    with RunWriter(path, metadata={}, flush_every=50) as writer:
        for i in range(n):
            writer.append({"time": i * 1e-3, "com_z": 1.0})
        writer.event(0.01, "apex", com_z=1.0)
    return path


def test_a_closed_run_without_its_log_is_a_named_error(tmp_path):
    from atrias_pin.logs import CorruptRunError

    run_dir = _closed_run(tmp_path / "run")
    (run_dir / "log.parquet").unlink()
    run = read_run(run_dir)  # the metadata still reads: status, parameters
    assert run.status == "completed"
    with pytest.raises(CorruptRunError, match=r"corrupted: it has no log.parquet.*status 'completed' "
                                              r"with 200 ticks"):
        run.log
    assert issubclass(CorruptRunError, RunDirectoryError)


def test_a_log_shorter_than_its_metadata_is_a_named_error(tmp_path):
    from atrias_pin.logs import CorruptRunError

    run_dir = _closed_run(tmp_path / "run")
    short = _closed_run(tmp_path / "short", n=20)
    (short / "log.parquet").replace(run_dir / "log.parquet")
    with pytest.raises(CorruptRunError, match="log.parquet holds 20 rows but metadata.json says 200"):
        read_run(run_dir).log
    # a killed run whose part file was removed: fewer rows than the metadata counted
    writer = RunWriter(tmp_path / "killed", metadata={}, flush_every=10)
    for i in range(30):
        writer.append({"time": i * 1e-3})
    parts = sorted((tmp_path / "killed" / "log.parquet.parts").glob("part-*.parquet"))
    assert len(parts) == 3
    parts[1].unlink()
    with pytest.raises(CorruptRunError, match=r"log.parquet.parts/ holds 20 rows.*30 ticks"):
        read_run(tmp_path / "killed").log
    writer.close()


def test_a_run_without_its_events_file_is_a_named_error(tmp_path):
    from atrias_pin.logs import CorruptRunError

    run_dir = _closed_run(tmp_path / "run")
    (run_dir / "events.parquet").unlink()
    with pytest.raises(CorruptRunError, match=r"no events.parquet \(status 'completed', 1 events"):
        read_run(run_dir).events


def test_save_summary_of_a_run_without_its_log_says_so(tmp_path):
    from atrias_pin.viz.errors import VizError
    from atrias_pin.viz.plots import save_summary

    run_dir = _closed_run(tmp_path / "run")
    (run_dir / "log.parquet").unlink()
    with pytest.raises(VizError, match="corrupted: it has no log.parquet"):
        save_summary(run_dir, tmp_path / "s.png")
    assert not (tmp_path / "s.png").exists()
