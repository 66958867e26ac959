"""The sweep engine (atrias_pin.experiments): spec checks before anything runs, a sweep killed with
SIGKILL and started again gives the same table as an uninterrupted one, a raising point is
recorded, the process-pool fallback gives the same rows as Dask.

Points are short standing runs (0.4 s simulated, dt 1 ms, flat ground) so each sweep takes seconds.
"""

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from atrias_pin.experiments import (RESULT_COLUMNS, SweepSpecError, load_sweep_spec, point_hash,
                                    read_results, run_point, run_sweep, sweep_spec_from_dict)
from atrias_pin.experiments import sweep as sweep_module

pytest.importorskip("distributed")

SPEC = """\
description = "standing, two actuator models, five seeds"
[base]
controller = "stand"
terrain = "flat"
duration = 0.4
dt = 0.001
[grid]
seed = [0, 1, 2, 3, 4]
actuators = ["sea", "ideal"]
"""
N_POINTS = 10
_METRICS = [c for c in RESULT_COLUMNS if c != "wall_time"]  # wall time differs run to run


def _write_spec(directory: Path, text: str = SPEC) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "spec.toml"
    path.write_text(text)
    return path


def _sorted(table: pd.DataFrame) -> pd.DataFrame:
    return table.sort_values("hash").reset_index(drop=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted sweep on the process pool with 2 workers, through the Python API."""
    root = tmp_path_factory.mktemp("reference")
    spec = load_sweep_spec(_write_spec(root))
    table = run_sweep(spec, root / "out", workers=2, progress=False)
    return spec, root / "out", table


def test_uninterrupted_sweep_tabulates_every_point_with_its_metrics(reference):
    spec, out, table = reference
    assert len(spec) == N_POINTS and len(table) == N_POINTS and table["hash"].is_unique
    assert list(table.columns) == list(RESULT_COLUMNS)
    assert set(table["hash"]) == {point_hash(p) for p in spec.points()}
    assert (table["status"] == "completed").all() and table.attrs["unfinished"] == {}
    assert sorted(zip(table["seed"], table["actuators"])) == sorted(
        (s, a) for s in range(5) for a in ("sea", "ideal"))
    assert table.loc[table["actuators"] == "ideal", "torque_limit"].isna().all()
    assert (table.loc[table["actuators"] == "sea", "torque_limit"] == "paper-300").all()
    # standing: no flight phase, so no apex metrics, no strides, no fall
    assert (table["n_strides"] == 0).all() and table["apex_height_mean"].isna().all()
    assert table["fall_time"].isna().all()
    # the metrics are those of the run directories, computed here from the logs directly
    for row in table.itertuples():
        from atrias_pin.logs import read_run

        run = read_run(out / "runs" / row.hash)
        assert run.status == "completed"
        assert row.com_height_mean == pytest.approx(run.log["com_z"].mean(), rel=1e-12)
        assert row.distance == pytest.approx(run.log["com_x"].iloc[-1] - run.log["com_x"].iloc[0], rel=1e-12)
        assert row.sim_time == pytest.approx(0.4, abs=1.5e-3)
        assert row.n_touchdowns == int((run.events["event"] == "touchdown").sum())
        assert run.metadata["seed"] == row.seed and run.metadata["actuators"] == row.actuators
    # ... and they tell the points apart, so the comparisons below can fail
    assert table["com_height_mean"].nunique() == N_POINTS
    # results.parquet is plain Parquet, readable without atrias_pin
    plain = pd.read_parquet(out / "results.parquet")
    assert len(plain) == N_POINTS and list(plain.columns) == list(RESULT_COLUMNS)


def test_sigkill_midway_then_the_same_command_gives_the_same_table(reference, tmp_path):
    psutil = pytest.importorskip("psutil")
    _, _, expected = reference
    spec_path = _write_spec(tmp_path)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "atrias_pin.cli", "sweep", str(spec_path), "--out", str(out),
               "--workers", "2", "--quiet"]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    points = out / "points"
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None:
        if points.is_dir() and len(list(points.glob("*.json"))) >= 2:
            break
        time.sleep(0.02)
    workers = psutil.Process(proc.pid).children(recursive=True)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    before = {p.name: json.loads(p.read_text()) for p in points.glob("*.json")}
    assert 2 <= len(before) < N_POINTS, f"the kill did not land midway ({len(before)} points done)"
    assert len(workers) >= 2  # the pool's worker processes ...
    _, alive = psutil.wait_procs(workers, timeout=30)
    assert alive == []  # ... die with the sweep
    assert not list(points.glob(".*"))  # no temporary file left half-written under points/

    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{N_POINTS} completed" in again.stdout
    after = {p.name: json.loads(p.read_text()) for p in points.glob("*.json")}
    assert len(after) == N_POINTS
    for name, record in before.items():  # the points finished before the kill did not run again
        assert after[name]["finished_utc"] == record["finished_utc"]
    table = read_results(out)
    assert table["hash"].is_unique and len(table) == N_POINTS
    pd.testing.assert_frame_equal(_sorted(table)[_METRICS], _sorted(expected)[_METRICS])
    from atrias_pin.logs import read_run

    assert all(read_run(out / "runs" / h).status == "completed" for h in table["hash"])


def test_process_pool_without_dask_gives_the_same_rows(reference, tmp_path, monkeypatch):
    spec, _, expected = reference
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` now fails
    assert sweep_module._import_distributed() is None
    used = []
    original = sweep_module._PoolBackend.__init__

    def spy(self, workers):
        used.append(workers)
        original(self, workers)

    monkeypatch.setattr(sweep_module._PoolBackend, "__init__", spy)
    table = run_sweep(spec, tmp_path / "pool", workers=2, progress=False)
    assert used == [2]
    pd.testing.assert_frame_equal(_sorted(table)[_METRICS], _sorted(expected)[_METRICS])
    with pytest.raises(sweep_module.SweepError, match=r"scheduler = 'tcp://127\.0\.0\.1:1': needs Dask"):
        run_sweep(spec, tmp_path / "pool2", scheduler="tcp://127.0.0.1:1")
    assert not (tmp_path / "pool2").exists()  # refused before anything was written


class _RaisesAfter:
    """Stands, then raises (a controller bug) once the run passes 0.1 s."""

    name = "raises"

    def __init__(self, control_dt):
        from atrias_pin.control import StandingController

        self.inner = StandingController(control_dt=control_dt)

    def reset(self, m):
        self.inner.reset(m)

    def step(self, m):
        if m.time > 0.1:
            raise RuntimeError(f"deliberate controller failure at t = {m.time:.3f} s")
        return self.inner.step(m)

    def signals(self):
        return {}


def _raising_factory(robot, sim_params, actuators):
    return _RaisesAfter(sim_params.step.control_dt)


def test_a_raising_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    """A controller that raises inside simulate() on the worker is what a sweep must survive (a bug
    in a controller under study); spec validation cannot see it, as the names are all valid. The
    test-only controller is registered here, in the driver: the sweep ships the registry entries it
    uses to its Dask workers."""
    from atrias_pin import resolve

    resolve.register_controller("test-raises", _raising_factory, replace=True)
    try:
        spec = sweep_spec_from_dict({"base": {"terrain": "flat", "duration": 0.3, "dt": 0.001},
                                     "grid": {"controller": ["stand", "test-raises"], "seed": [0, 1]}})
        table = run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    finally:
        resolve.CONTROLLERS.pop("test-raises", None)
        resolve._CONTROLLER_OPTIONS.pop("test-raises", None)
    assert len(table) == 4 and table.attrs["unfinished"] == {}
    bad = table[table["controller"] == "test-raises"]
    good = table[table["controller"] == "stand"]
    assert (good["status"] == "completed").all()
    assert (bad["status"] == "error").all()
    assert bad["reason"].str.contains("RuntimeError: deliberate controller failure at t = 0.10").all()
    assert bad["com_height_mean"].isna().all() and bad["n_strides"].isna().all()
    from atrias_pin.logs import read_run

    for h in bad["hash"]:
        record = json.loads((tmp_path / "out" / "points" / f"{h}.json").read_text())
        assert "Traceback" in record["traceback"] and "_RaisesAfter" not in record["reason"]
        assert read_run(tmp_path / "out" / "runs" / h).status == "error"  # the run says so too
    # started again: nothing reruns, the errors stay recorded
    again = run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    pd.testing.assert_frame_equal(_sorted(again), _sorted(table))


def test_run_point_returns_an_error_record_instead_of_raising():
    result = run_point({"controller": "nope", "duration": 0.1})
    assert result["status"] == "error" and "controller = 'nope': unknown" in result["reason"]
    assert math.isnan(result["com_height_mean"]) and result["wall_time"] >= 0


# ------------------------------------------------------------------------------------ bad specs

@pytest.mark.parametrize("text,match", [
    ("colour = 1\n[grid]\nseed = [0]\n", r"unknown key\(s\) \['colour'\]; allowed top-level keys"),
    ("[base]\nwind = 3\n[grid]\nseed = [0]\n", r"base\.wind: unknown key; allowed: \['controller'"),
    ("[grid]\nspeed = [1, 2]\n", r"grid\.speed: unknown key"),
    ("[base]\nterrain = 'flat'\n", r"no \[grid\] table"),
    ("[grid]\n", r"\[grid\] is empty"),
    ("[grid]\nseed = []\n", r"grid\.seed = \[\]: empty list"),
    ("[grid]\nseed = 3\n", r"grid\.seed = 3: must be a list of values"),
    ("[grid]\nseed = [1, 1]\n", r"grid\.seed\[1\] = 1: repeats grid\.seed\[0\]"),
    ("[grid]\nduration = [1.0, -1]\n", r"point 2 of 2 \(duration=-1\): duration = -1: must be a finite "
                                       r"number of seconds > 0"),
    ("[base]\nduration = -1\n[grid]\nseed = [0]\n", r"duration = -1: must be a finite number"),
    ("[grid]\nterrain = ['flat', 'mars']\n", r"terrain = 'mars': unknown; available: 'flat', 'tiles'"),
    ("[grid]\ncontroller = ['stand', 'sprint']\n", r"controller = 'sprint': unknown; available: 'hop', 'run', 'stand'"),
    ("[base]\nseed = 0\n[grid]\nseed = [1]\n", r"grid\.seed: also given in \[base\]"),
    ("[base]\nterrain = 'flat'\namplitude = 0.1\n[grid]\nseed = [0, 1]\n",
     r"amplitude = 0\.1 applies to none of the 2 points \(amplitude applies to the tile terrains \('tiles', 'symmetric-tiles'\) only\)"),
    ("[grid]\nterrain = ['missing.csv']\n", r"missing\.csv'?: no such file"),
    ("keep_runs = 'yes'\n[grid]\nseed = [0]\n", r"keep_runs = 'yes': must be true or false"),
    ("[grid\nseed = [0]\n", r"not valid TOML"),
])
def test_bad_specs_are_named_errors_before_anything_runs(tmp_path, text, match):
    from click.testing import CliRunner

    from atrias_pin.cli import main

    path = _write_spec(tmp_path, text)
    with pytest.raises(SweepSpecError, match=match):
        load_sweep_spec(path)
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["sweep", str(path), "--out", str(out), "--workers", "1"])
    assert r.exit_code == 2, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("atrias: error: ") and "Traceback" not in r.output
    assert str(path) in lines[0]  # names the file
    assert not out.exists()  # nothing ran


def test_bad_sweep_options_exit_2(tmp_path):
    from click.testing import CliRunner

    from atrias_pin.cli import main

    path = _write_spec(tmp_path, "[grid]\nseed = [0]\n")
    for args, match in [(["--workers", "0"], "workers = 0: must be a whole number >= 1"),
                        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "workers = 2 does not apply"),
                        (["--scheduler", "garbage"], "scheduler = 'garbage': cannot connect")]:
        r = CliRunner().invoke(main, ["sweep", str(path), "--out", str(tmp_path / "o")] + args)
        assert r.exit_code == 2 and match in r.output, r.output
    blocker = tmp_path / "not-a-sweep"
    blocker.mkdir()
    (blocker / "notes.txt").write_text("mine")
    r = CliRunner().invoke(main, ["sweep", str(path), "--out", str(blocker), "--workers", "1"])
    assert r.exit_code == 2 and "not a sweep directory" in r.output, r.output
    r = CliRunner().invoke(main, ["sweep", str(tmp_path), "--out", str(tmp_path / "o2")])
    assert r.exit_code == 2 and "is a directory; give a TOML file" in r.output, r.output
    assert (blocker / "notes.txt").read_text() == "mine" and not (blocker / "points").exists()


def test_options_that_apply_to_some_points_are_left_out_with_a_warning(tmp_path):
    spec_text = "[base]\namplitude = 0.1\nduration = 0.2\n[grid]\nterrain = ['flat', 'tiles']\n"
    with pytest.warns(UserWarning, match=r"amplitude = 0\.1 does not apply to 1 of the 2 points"):
        spec = load_sweep_spec(_write_spec(tmp_path, spec_text))
    flat, tiles = spec.points()
    assert flat["amplitude"] is None and tiles["amplitude"] == 0.1
    with pytest.warns(UserWarning) as caught:
        merged = sweep_spec_from_dict({"grid": {"terrain": ["flat", "tiles"], "amplitude": [0.1, 0.2]}})
    messages = [str(w.message) for w in caught]
    assert any("amplitude = [0.1, 0.2] does not apply to 2 of the 4 points" in m for m in messages)
    assert any("1 of the 4 grid combinations give the same inputs" in m for m in messages)
    assert len(merged) == 3  # flat once, tiles twice


def test_point_hash_covers_inputs_files_and_version(tmp_path, monkeypatch):
    csv = tmp_path / "t.csv"
    csv.write_text("x_start,height\n0,0\n2,0.05\n")
    spec = sweep_spec_from_dict({"base": {"terrain": "t.csv"}, "grid": {"seed": [0, 1]}}, base_dir=tmp_path)
    a, b = spec.points()
    assert a["terrain"] == str(csv.resolve())  # relative to the spec's directory
    assert point_hash(a) != point_hash(b)
    assert point_hash(dict(reversed(list(a.items())))) == point_hash(a)  # key order does not matter
    h = point_hash(a)
    csv.write_text("x_start,height\n0,0\n2,0.06\n")
    assert point_hash(a) != h  # the file's content is part of the point
    csv.write_text("x_start,height\n0,0\n2,0.05\n")
    assert point_hash(a) == h
    monkeypatch.setattr(sweep_module, "package_version", lambda: "99.0")
    assert point_hash(a) != h


def test_sigterm_stops_the_sweep_keeps_its_points_and_exits_143(tmp_path):
    spec_path = _write_spec(tmp_path)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "atrias_pin.cli", "sweep", str(spec_path), "--out",
                             str(out), "--workers", "2", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    points = out / "points"
    deadline = time.time() + 180
    while time.time() < deadline and proc.poll() is None:
        if points.is_dir() and len(list(points.glob("*.json"))) >= 1:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "terminated (SIGTERM)" in err and "the same command resumes" in err
    done = sorted(p.stem for p in points.glob("*.json"))
    assert 1 <= len(done) < N_POINTS
    assert sorted(read_results(out)["hash"]) == done  # the table was written on the way out
