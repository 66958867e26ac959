"""Small things a new user meets (issue 24): run directory names that do not collide, status lines
that do not repeat themselves, errors that name the file or the mistake, a wrong scheduler that
leaves nothing behind, a tidy sim_time_s."""

from __future__ import annotations

import json
import re
import time

import pytest
from click.testing import CliRunner

from atrias_pin.cli import _new_run_directory, _status_line, main


def test_two_runs_in_the_same_second_get_two_directories(tmp_path):
    paths = [_new_run_directory(tmp_path / "runs") for _ in range(3)]
    assert len(set(paths)) == 3 and all(p.is_dir() and not any(p.iterdir()) for p in paths)
    stamp = paths[0].name
    assert re.fullmatch(r"\d{8}-\d{6}", stamp)
    if paths[1].name.startswith(stamp):  # the same second (almost always)
        assert [p.name for p in paths[1:]] == [f"{stamp}-2", f"{stamp}-3"]


def test_status_lines_say_the_status_once():
    assert _status_line("completed", "") == "status: completed"
    assert _status_line("terminated", "terminated (SIGTERM) at t = 3.100 s") == \
        "status: terminated (SIGTERM) at t = 3.100 s"
    assert _status_line("fell", "hip 0.45 m above the ground (< 0.5 m)") == \
        "status: fell (hip 0.45 m above the ground (< 0.5 m))"


def test_a_preset_without_a_table_is_named_in_the_error(tmp_path):
    from atrias_pin import resolve

    text = (resolve.Path(resolve.__file__).parent / "presets" / "paper.toml").read_text()
    bad = tmp_path / "mine.toml"
    bad.write_text(re.sub(r"^\[ground\]", "[grounds]", text, flags=re.M))
    r = CliRunner().invoke(main, ["run", "--preset", str(bad), "--duration", "0.1", "--out",
                                  str(tmp_path / "run")])
    assert r.exit_code == 2
    assert r.output.strip() == f"atrias: error: preset {str(bad)!r}: has no [ground] table"


def test_view_with_a_reversed_window_says_so(tmp_path, robot):
    from atrias_pin.viz.synthetic import write_synthetic_run

    run = write_synthetic_run(tmp_path / "run", robot, duration=1.0, rate=200.0)
    r = CliRunner().invoke(main, ["view", str(run), "--start", "0.8", "--end", "0.2", "--html",
                                  str(tmp_path / "a.html")])
    assert r.exit_code == 2
    assert "start = 0.8, end = 0.2: need start <= end" in r.output
    assert r.output.startswith("atrias: error: ")


def test_an_unreachable_scheduler_fails_fast_and_writes_nothing(tmp_path):
    from atrias_pin.experiments import SweepError, run_sweep, sweep_spec_from_dict

    spec = sweep_spec_from_dict({"base": {"duration": 0.1}, "grid": {"seed": [0]}})
    out = tmp_path / "out"
    t0 = time.monotonic()
    with pytest.raises(SweepError, match="scheduler = 'tcp://127.0.0.1:9': cannot connect"):
        run_sweep(spec, out, scheduler="tcp://127.0.0.1:9", progress=False)
    assert time.monotonic() - t0 < 15.0  # 5 s connect timeout (and Dask's own retries)
    assert not out.exists()


def test_sim_time_is_stored_rounded(tmp_path):
    from atrias_pin.logs import RunWriter

    with RunWriter(tmp_path / "run", metadata={}) as writer:
        t = 0.0
        for _ in range(20000):  # the sum of 1 ms steps drifts: 19.998999999998738
            writer.append({"time": t})
            t += 1e-3
    meta = json.loads((tmp_path / "run" / "metadata.json").read_text())
    assert meta["sim_time_s"] == 19.999
