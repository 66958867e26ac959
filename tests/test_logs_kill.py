"""Hard stops: a writer process killed with SIGKILL, or exiting without closing its writer."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from atrias_pin.logs import RunWriter, read_run
from atrias_pin.logs import schema

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL (POSIX)")


def start_writer(script: str) -> subprocess.Popen:
    """Run ``script`` in a fresh Python that imports this checkout's atrias_pin."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(script)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(proc: subprocess.Popen, word: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.strip() == word:
            return
        if not line and proc.poll() is not None:
            raise AssertionError(f"writer process exited early: {proc.stderr.read()}")
    raise AssertionError(f"writer process did not print {word!r} in {timeout} s")


def kill(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)  # reap it, so its pid is really gone
    assert proc.returncode == -signal.SIGKILL


def test_sigkill_after_flush_keeps_the_flushed_rows(tmp_path):
    run_dir = tmp_path / "run"
    proc = start_writer(f"""
        import time
        from atrias_pin.logs import RunWriter
        writer = RunWriter({str(run_dir)!r}, metadata={{"seed": 3}}, flush_every=100,
                           flush_interval_s=None)
        for i in range(250):
            writer.append({{"time": i * 1e-3, "com_z": 1.0 + i, "contact.left": "stick"}})
        writer.event(0.1, "touchdown", "left", com_z=1.1)
        writer.flush()
        for i in range(250, 300):  # buffered only: lost by the kill
            writer.append({{"time": i * 1e-3, "com_z": 1.0 + i, "contact.left": "none"}})
        print("ready", flush=True)
        time.sleep(120)
    """)
    try:
        wait_for(proc, "ready")
    finally:
        kill(proc)

    assert not (run_dir / schema.LOG_FILE).exists()
    run = read_run(run_dir)
    assert run.status == "running" and not run.complete
    assert run.log_source == schema.LOG_PARTS_DIR
    np.testing.assert_array_equal(run.log["time"].to_numpy(), np.arange(250) * 1e-3)
    np.testing.assert_array_equal(run.log["com_z"].to_numpy(), 1.0 + np.arange(250))
    assert set(run.log["contact.left"]) == {"stick"}
    assert run.events["event"].tolist() == ["touchdown"]
    assert run.metadata["n_ticks"] == 250 and run.metadata["seed"] == 3
    # Without atrias_pin: pyarrow reads the parts directory as one dataset, in order.
    plain = pd.read_parquet(run_dir / schema.LOG_PARTS_DIR)
    np.testing.assert_array_equal(plain["time"].to_numpy(), np.arange(250) * 1e-3)
    # The dead run is a "previous run": refused by default, replaced with overwrite=True.
    with pytest.raises(Exception, match="contains a previous run .*'running'"):
        RunWriter(run_dir, metadata={})
    with RunWriter(run_dir, metadata={}, overwrite=True) as writer:
        writer.append({"time": 0.0})
    assert read_run(run_dir).complete and not (run_dir / schema.LOG_PARTS_DIR).exists()


@pytest.mark.parametrize("delay_s", [0.25])
def test_sigkill_at_a_random_moment_leaves_a_readable_prefix(tmp_path, delay_s):
    """Killed while it keeps flushing tiny parts: every part on disk is complete, so the
    reader gets rows 0..n-1 with n a multiple of the flush size."""
    run_dir = tmp_path / "run"
    proc = start_writer(f"""
        from atrias_pin.logs import RunWriter
        writer = RunWriter({str(run_dir)!r}, metadata={{}}, flush_every=7, flush_interval_s=None)
        print("ready", flush=True)
        i = 0
        while True:
            writer.append({{"time": float(i), "value": float(i) * 2.0, "contact.right": "slip"}})
            if i % 50 == 0:
                writer.event(float(i), "apex", com_z=float(i))
            i += 1
    """)
    try:
        wait_for(proc, "ready")
        time.sleep(delay_s)
    finally:
        kill(proc)
    run = read_run(run_dir)
    n = len(run.log)
    assert n > 0 and n % 7 == 0
    np.testing.assert_array_equal(run.log["time"].to_numpy(), np.arange(n, dtype=float))
    np.testing.assert_array_equal(run.log["value"].to_numpy(), 2.0 * np.arange(n))
    assert len(pd.read_parquet(run_dir / schema.LOG_PARTS_DIR)) == n
    assert run.events["time"].tolist() == [50.0 * k for k in range(len(run.events))]


@pytest.mark.parametrize("kill_point", ["during_merge", "before_final_metadata",
                                        "before_parts_removed"])
def test_sigkill_while_closing_never_loses_flushed_rows(tmp_path, kill_point):
    """The writer kills itself at a chosen point of close(): in the middle of merging the
    parts (log.parquet not renamed yet, a footer-less temp file left), after the merge but
    before the final metadata, or before the parts directory is removed. The reader returns
    every row in each case."""
    run_dir = tmp_path / "run"
    proc = start_writer(f"""
        import os, signal
        import numpy as np
        from atrias_pin.logs import RunWriter, writer as writer_module

        def die(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGKILL)

        point = {kill_point!r}
        if point == "during_merge":
            class DyingParquetWriter(writer_module.pq.ParquetWriter):
                def write_table(self, *args, **kwargs):
                    super().write_table(*args, **kwargs)
                    die()
            writer_module.pq.ParquetWriter = DyingParquetWriter
            writer_module._MERGE_ROW_GROUP = 300  # several row groups: die after the first
        elif point == "before_final_metadata":
            writer_module.RunWriter._finish_metadata = die
        else:
            writer_module.shutil.rmtree = die
        writer = RunWriter({str(run_dir)!r}, metadata={{}}, flush_every=100, flush_interval_s=None)
        for lo in range(0, 2000, 100):
            t = np.arange(lo, lo + 100, dtype=float)
            writer.append_many({{"time": t, "c": 2.0 * t}})
        writer.close()
        print("not killed", flush=True)
    """)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, (out, err)
    run = read_run(run_dir)
    np.testing.assert_array_equal(run.log["time"].to_numpy(), np.arange(2000, dtype=float))
    np.testing.assert_array_equal(run.log["c"].to_numpy(), 2.0 * np.arange(2000))
    if kill_point == "during_merge":
        assert (run_dir / ".log.parquet.tmp").exists() and not (run_dir / schema.LOG_FILE).exists()
        assert run.log_source == schema.LOG_PARTS_DIR and not run.complete
    elif kill_point == "before_final_metadata":
        assert run.log_source == schema.LOG_FILE and not run.complete
    else:
        assert (run_dir / schema.LOG_PARTS_DIR).exists()
        assert run.log_source == schema.LOG_FILE and run.status == "completed"
    assert len(pd.read_parquet(run_dir / schema.LOG_PARTS_DIR)) == 2000


def test_uncaught_keyboard_interrupt_without_with_block_is_recorded(tmp_path):
    """A script that never closes its writer and dies of Ctrl-C: closed at interpreter exit
    with status "interrupted", and its buffered rows are kept."""
    run_dir = tmp_path / "run"
    proc = start_writer(f"""
        from atrias_pin.logs import RunWriter
        writer = RunWriter({str(run_dir)!r}, metadata={{}}, flush_every=1000)
        for i in range(10):
            writer.append({{"time": float(i)}})
        raise KeyboardInterrupt
    """)
    proc.communicate(timeout=60)
    assert proc.returncode != 0
    run = read_run(run_dir)
    assert run.status == "interrupted" and "KeyboardInterrupt" in run.status_reason
    assert run.log["time"].tolist() == [float(i) for i in range(10)]
    assert run.log_source == schema.LOG_FILE
