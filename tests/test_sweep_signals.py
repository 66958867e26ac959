"""Stopping `atrias sweep` with Ctrl-C (SIGINT) or SIGTERM, sent to the command alone or to its
whole process group (as a terminal's Ctrl-C is): every point's run directory ends with a final
status, no point starts after the signal, no traceback, the command exits within 2 s with
130 / 143. And no port is opened by a local sweep unless asked (Dask's dashboard really off)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from atrias_pin.logs import read_run

# Long points (20 s simulated each, several seconds of wall time), more of them than workers: when
# the signal comes, two are in progress and the others are waiting.
SPEC = """\
[base]
controller = "run"
terrain = "flat"
duration = 20.0
[grid]
seed = [0, 1, 2, 3, 4, 5]
"""
EXIT_WITHIN_S = 2.0  # the bound: the command is gone this long after the signal


def _start(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen, Path]:
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "atrias_pin.cli", "sweep", str(spec), "--out", str(out),
                             "--workers", "2", "--quiet", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # its own process group, as in a terminal
    return proc, out


def _metadata(run_dir: Path) -> dict | None:
    try:
        return json.loads((run_dir / "metadata.json").read_text())
    except (OSError, ValueError):
        return None


def _wait_for_two_runs_in_progress(proc: subprocess.Popen, out: Path, timeout: float = 120.0) -> set[str]:
    runs = out / "runs"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        if runs.is_dir():
            live = {p.name for p in runs.iterdir()
                    if (m := _metadata(p)) is not None and m.get("status") == "running"}
            if len(live) >= 2:
                return live
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the sweep did not start two points in time")


@pytest.mark.parametrize("signum, target", [(signal.SIGINT, "group"), (signal.SIGTERM, "group"),
                                            (signal.SIGINT, "parent"), (signal.SIGTERM, "parent")])
def test_a_stopped_sweep_closes_its_runs_starts_nothing_and_exits_fast(tmp_path, signum, target):
    proc, out = _start(tmp_path)
    try:
        in_progress = _wait_for_two_runs_in_progress(proc, out)
        t0 = time.monotonic()
        if target == "group":
            os.killpg(proc.pid, signum)
        else:
            os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    expected = {signal.SIGINT: 130, signal.SIGTERM: 143}[signum]
    assert proc.returncode == expected, err
    assert elapsed < EXIT_WITHIN_S, f"exited {elapsed:.2f} s after the signal"
    assert "Traceback" not in err and "Error" not in err, err
    assert "the same command resumes" in err
    runs = sorted((out / "runs").iterdir())
    assert {p.name for p in runs} == in_progress  # no point started after the signal
    status = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}[signum]
    for run_dir in runs:
        run = read_run(run_dir)
        assert run.complete and run.status == status, (run.status, run.status_reason)
        assert run.metadata["finished_utc"] is not None
        assert len(run.log) == run.metadata["n_ticks"]  # a readable log, every row written
    assert not (out / ".stop").exists()
    assert not list((out / "points").glob("*.json"))  # stopped points are not finished: they rerun


def _listening_ports(pids: set[int]) -> set[int]:
    """TCP ports in LISTEN state owned by the processes ``pids`` (from /proc)."""
    return {port for _, port in _listening(pids)}


def _listening_addresses(pids: set[int]) -> set[str]:
    """Dotted IPv4 addresses (or "ipv6") the processes ``pids`` listen on."""
    return {address for address, _ in _listening(pids)}


def _listening(pids: set[int]) -> set[tuple[str, int]]:
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A: LISTEN
                hex_address, hex_port = fields[1].rsplit(":", 1)
                if table.endswith("6"):
                    address = "ipv6"
                else:  # little-endian hex
                    address = ".".join(str(int(hex_address[i:i + 2], 16)) for i in (6, 4, 2, 0))
                found.add((address, int(hex_port, 16)))
    return found


def _tree(pid: int) -> set[int]:
    pids, frontier = {pid}, [pid]
    while frontier:
        parent = frontier.pop()
        try:
            children = Path(f"/proc/{parent}/task/{parent}/children").read_text().split()
        except OSError:
            continue
        for child in map(int, children):
            if child not in pids:
                pids.add(child)
                frontier.append(child)
    return pids


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")
def test_a_local_sweep_opens_no_port(tmp_path):
    proc, out = _start(tmp_path)
    try:
        _wait_for_two_runs_in_progress(proc, out)
        ports = _listening_ports(_tree(proc.pid))
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert ports == set()


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")
def test_a_dask_local_sweep_has_no_dashboard_and_stops_cleanly(tmp_path):
    pytest.importorskip("distributed")
    proc, out = _start(tmp_path, "--scheduler", "local")
    try:
        in_progress = _wait_for_two_runs_in_progress(proc, out)
        ports = _listening_ports(_tree(proc.pid))
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert 8787 not in ports and ports, ports  # the scheduler's and workers' ports, no dashboard
    assert all(addr.startswith("127.") for addr in _listening_addresses(_tree(proc.pid))), "not loopback"
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    # Dask's own shutdown of its nannies and workers takes about 2 s here (measured 2.9-3.0 s from
    # the signal to the exit on the 2-core dev VM, the points' runs closed within 0.9 s): the 2 s
    # bound holds for the default process pool (the test above), not for --scheduler local
    assert elapsed < 5.0, f"exited {elapsed:.2f} s after the signal"
    runs = sorted((out / "runs").iterdir())
    assert {p.name for p in runs} == in_progress
    for run_dir in runs:
        assert read_run(run_dir).status == "interrupted"
