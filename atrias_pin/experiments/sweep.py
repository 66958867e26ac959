"""The sweep engine: run the points of a :class:`~atrias_pin.experiments.SweepSpec` in parallel
(a ``concurrent.futures.ProcessPoolExecutor`` of spawned processes by default, which opens no port;
a Dask ``LocalCluster`` with ``scheduler="local"``, or an existing Dask cluster by its scheduler
address), write each
finished point at once, and tabulate them. See docs/sweeps.md.

Sweep directory::

    DIR/sweep.json          the spec and the package version of the last start
    DIR/points/<hash>.json  one record per finished point (inputs, status, reason, metrics)
    DIR/runs/<hash>/        the point's run directory (keep_runs, default true)
    DIR/results.parquet     one row per finished point of the spec, rebuilt from DIR/points/

A point's hash is the SHA-256 (first 20 hex digits) of the canonical JSON (sorted keys, no
spaces) of its resolved inputs, the SHA-256 of the files they name (CSV terrain, TOML preset) and
the atrias-pin version. Records and the results table are written to a temporary name and moved
into place with ``os.replace``, so a stop at any moment (Ctrl-C, SIGTERM, kill -9, a lost worker)
leaves only complete records, and starting the same sweep again runs only the points without one.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import hashlib
import importlib.metadata
import json
import logging
import math
import multiprocessing
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import AtriasValueError
from ..interrupts import Terminated, install_sigterm_handler
from ..resolve import RUN_OPTIONS, normalise_run_options
from .metrics import INTEGER_METRICS, METRIC_COLUMNS, empty_metrics, run_metrics
from .spec import SweepSpec, load_sweep_spec

__all__ = ["run_sweep", "run_point", "point_hash", "hash_material", "SweepError", "FINISHED_STATUSES",
           "RESULT_COLUMNS", "read_results", "results_table"]

#: Statuses of a finished point (it has a record and is not run again). A point stopped by Ctrl-C
#: or SIGTERM inside its worker (``interrupted`` / ``terminated``) is unfinished: it runs again.
FINISHED_STATUSES = ("completed", "failing", "fell", "diverged", "error")
#: ``scheduler`` value that starts a Dask LocalCluster on this machine (ports on 127.0.0.1).
LOCAL_DASK = "local"
#: The file the sweep creates in DIR when it is stopped: workers poll it, end their point's run
#: (status interrupted / terminated) and start no other point. Removed when the sweep returns.
STOP_FILE = ".stop"
#: After a stop, how long the sweep waits for the points in progress to close their runs (s).
_STOP_GRACE_S = 1.2
_CONNECT_TIMEOUT_S = 5.0  # connecting to a --scheduler address
#: Columns of results.parquet, in order.
RESULT_COLUMNS = ("hash", *RUN_OPTIONS, "status", "reason", *METRIC_COLUMNS, "wall_time")

POINT_FORMAT = "atrias-pin-sweep-point"
SWEEP_FORMAT = "atrias-pin-sweep"
FORMAT_VERSION = 1
_HASH_FORMAT = "atrias-pin-sweep-point/1"
_RESULTS = "results.parquet"
_RESULTS_EVERY_S = 2.0  # rewrite results.parquet at most this often while points finish
_POLL_S = 0.1  # the driver waits for points in steps this long (signals are handled between them)

_INPUT_TYPES = {"amplitude": pa.float64(), "duration": pa.float64(), "dt": pa.float64(), "seed": pa.int64()}
_SCHEMA = pa.schema(
    [("hash", pa.string())]
    + [(k, _INPUT_TYPES.get(k, pa.string())) for k in RUN_OPTIONS]
    + [("status", pa.string()), ("reason", pa.string())]
    + [(k, pa.int64() if k in INTEGER_METRICS else pa.float64()) for k in METRIC_COLUMNS]
    + [("wall_time", pa.float64())])


class SweepError(AtriasValueError):
    """A sweep that cannot start: bad ``workers`` / ``scheduler``, a directory that is not a sweep
    directory, Dask missing for ``scheduler`` (the message says what is allowed)."""


# --------------------------------------------------------------------------- hashing

@functools.lru_cache(maxsize=1)
def package_version() -> str:
    """The installed atrias-pin version (part of every point's hash)."""
    try:
        return importlib.metadata.version("atrias-pin")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - running from a checkout
        from .. import __version__

        return __version__


def _file_sha256(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def hash_material(inputs: Mapping[str, Any], *, _digests: dict | None = None) -> dict:
    """What a point's hash is computed from: the format, the atrias-pin version, the inputs and
    the SHA-256 of the files they name (a CSV terrain, a TOML preset)."""
    files = {}
    for key, suffix in (("terrain", ".csv"), ("preset", ".toml")):
        value = inputs.get(key)
        if isinstance(value, str) and value.lower().endswith(suffix):
            if _digests is not None and value in _digests:
                files[key] = _digests[value]
            else:
                files[key] = _file_sha256(value)
                if _digests is not None:
                    _digests[value] = files[key]
    return {"format": _HASH_FORMAT, "atrias_pin": package_version(), "inputs": dict(inputs), "files": files}


def point_hash(inputs: Mapping[str, Any], *, _digests: dict | None = None) -> str:
    """The point's key: first 20 hex digits of the SHA-256 of the canonical JSON (sorted keys, no
    spaces, ASCII) of :func:`hash_material`. ``inputs`` are resolved inputs
    (:meth:`SweepSpec.points`)."""
    text = json.dumps(hash_material(inputs, _digests=_digests), sort_keys=True, separators=(",", ":"),
                      ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()[:20]


# --------------------------------------------------------------------------- one point

def _stop_signal(stop_file: str | None) -> str | None:
    """The signal name written in the sweep's stop file ("SIGINT" / "SIGTERM"), None if absent."""
    if stop_file is None:
        return None
    try:
        with open(stop_file, encoding="ascii") as fh:
            return fh.read().strip() or "SIGINT"
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return "SIGINT"


def _raise_stop(name: str) -> None:
    if name == "SIGTERM":
        raise Terminated(int(signal.SIGTERM))
    raise KeyboardInterrupt("the sweep was stopped (Ctrl-C)")


def run_point(inputs: Mapping[str, Any], run_dir: str | os.PathLike | None = None, *,
              stop_file: str | os.PathLike | None = None) -> dict[str, Any]:
    """Run one point: resolve the names, :func:`~atrias_pin.sim.simulate`, read the metrics.

    ``inputs``: run options (:data:`atrias_pin.resolve.RUN_OPTIONS`; missing ones take their
    defaults). ``run_dir``: where the run directory goes (replaced if it holds a previous run);
    None: a temporary directory, removed afterwards. Returns a dict with ``status`` (the run's:
    completed / fell / diverged / interrupted / terminated, or ``error`` if anything raised),
    ``reason`` (the run's reason, or the exception as ``Type: text``), the metrics of
    :data:`~atrias_pin.experiments.metrics.METRIC_COLUMNS` (unknown ones NaN / None),
    ``wall_time`` (s, the whole call) and ``traceback`` (text, or None). Never raises an
    ``Exception``; Ctrl-C and SIGTERM during the simulation give status interrupted / terminated.
    ``stop_file``: a path polled during the simulation (about every 0.1 s of simulated time); once
    it exists the run stops as after Ctrl-C (``interrupted``), or SIGTERM (``terminated``) if the
    file says ``SIGTERM`` -- how a sweep stops points running in other processes.
    """
    from ..resolve import build_run
    from ..sim import simulate

    t0 = time.perf_counter()
    out: dict[str, Any] = {"status": "error", "reason": "", **empty_metrics(), "wall_time": math.nan,
                           "traceback": None}
    tmp = None
    stop_path = None if stop_file is None else os.fspath(stop_file)

    stopped: list[str] = []

    def check_stop(sim_t=None, wall_t=None):  # noqa: ARG001 - simulate's progress(sim_t, wall_t)
        if stopped:  # once: simulate() calls progress once more after closing the run
            return
        name = _stop_signal(stop_path)
        if name is not None:
            stopped.append(name)
            _raise_stop(name)

    try:
        options, _ = normalise_run_options(inputs)
        setup = build_run(options, normalised=True)
        if run_dir is None:
            tmp = tempfile.mkdtemp(prefix="atrias-point-")
            target = Path(tmp) / "run"
        else:
            target = Path(run_dir)
        if _stop_signal(stop_path) is not None:  # stopped while resolving: do not start the run
            out.update(status=_NOT_STARTED, reason="the sweep was stopped before this point started",
                       wall_time=time.perf_counter() - t0)
            return out
        result = simulate(setup.robot, setup.controller, setup.terrain, duration=setup.duration,
                          seed=setup.seed, out_dir=target, params=setup.sim_params,
                          actuators=setup.actuators, overwrite=True,
                          initial_configuration=setup.initial_configuration,
                          initial_velocity=setup.initial_velocity,
                          progress=None if stop_path is None else check_stop,
                          metadata={"scenario": "sweep point", "sweep_inputs": options})
        if result.status in FINISHED_STATUSES:  # a stopped point is run again: no metrics needed
            out.update(run_metrics(result.path))
        out["status"], out["reason"] = result.status, result.reason
    except KeyboardInterrupt as exc:
        if not stopped:  # a real Ctrl-C / SIGTERM outside the simulation: the caller's
            raise
        # the stop came in simulate()'s last progress call, after the run was closed: the point
        # is stopped all the same (not finished: it runs again)
        out["status"] = "terminated" if isinstance(exc, Terminated) else "interrupted"
        out["reason"] = f"the sweep was stopped ({stopped[0]})"
    except Exception as exc:  # noqa: BLE001 - a point that raises is a result, not a crash
        out.update(empty_metrics())
        out["status"], out["reason"] = "error", f"{type(exc).__name__}: {exc}"
        out["traceback"] = traceback.format_exc()
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    out["wall_time"] = time.perf_counter() - t0
    return out


def _registrations(points: Iterable[Mapping[str, Any]]) -> list[tuple]:
    """The registry entries the points use, shipped to the workers (so a controller or policy
    registered at run time is seen there)."""
    from .. import resolve

    regs = []
    for name in sorted({p["controller"] for p in points if p["controller"] in resolve.CONTROLLERS}):
        regs.append(("controller", name, resolve.CONTROLLERS[name], resolve._CONTROLLER_OPTIONS.get(name)))
    for name in sorted({p["policy"] for p in points if p.get("policy") in resolve.POLICIES}):
        regs.append(("policy", name, resolve.POLICIES[name], None))
    return regs


#: Status of a point a worker did not start because the sweep had been stopped.
_NOT_STARTED = "not started"


def _point_task(inputs: dict, run_dir: str | None, registrations: list[tuple],
                stop_file: str | None = None) -> dict:
    """What a worker runs: apply the shipped registry entries, then :func:`run_point`; nothing
    (status "not started") once the sweep's stop file exists."""
    from .. import resolve

    if _stop_signal(stop_file) is not None:
        return {"status": _NOT_STARTED, "reason": "the sweep was stopped before this point started",
                **empty_metrics(), "wall_time": 0.0, "traceback": None}
    try:
        for kind, name, factory, options in registrations:
            if kind == "controller" and resolve.CONTROLLERS.get(name) is not factory:
                resolve.register_controller(name, factory, options=options, replace=True)
            elif kind == "policy" and resolve.POLICIES.get(name) is not factory:
                resolve.register_policy(name, factory, replace=True)
    except Exception as exc:  # noqa: BLE001
        return {"status": "error", "reason": f"{type(exc).__name__}: {exc}", **empty_metrics(),
                "wall_time": 0.0, "traceback": traceback.format_exc()}
    result = run_point(inputs, run_dir, stop_file=stop_file)
    result["worker"] = {"host": socket.gethostname(), "pid": os.getpid()}
    return result


# --------------------------------------------------------------------------- files

def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # NaN (unknown) -> null; records hold finite numbers or null
    if isinstance(value, dict):
        return {k: _json_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    return value


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
    os.replace(tmp, path)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _remove_stale_temporaries(directory: Path) -> None:
    """Temporary files of writers that are gone (a kill between write and rename)."""
    if not directory.is_dir():
        return
    for entry in directory.iterdir():
        name = entry.name
        if name.startswith(".") and ".tmp-" in name:
            pid = name.rsplit(".tmp-", 1)[1]
            if pid.isdigit() and (int(pid) == os.getpid() or not _pid_alive(int(pid))):
                with contextlib.suppress(OSError):
                    entry.unlink()


def _prepare_directory(out: Path, spec: SweepSpec) -> None:
    if out.exists() and not out.is_dir():
        raise SweepError(f"out_dir = {str(out)!r}: exists and is not a directory; choose a new or "
                         "empty directory, or an existing sweep directory")
    if out.is_dir() and any(out.iterdir()) and not (out / "sweep.json").is_file():
        shown = ", ".join(sorted(p.name for p in out.iterdir())[:3])
        raise SweepError(f"out_dir = {str(out)!r}: not empty ({shown}, ...) and not a sweep directory "
                         "(no sweep.json); refusing to write into it: choose a new or empty directory")
    (out / "points").mkdir(parents=True, exist_ok=True)
    if spec.keep_runs:
        (out / "runs").mkdir(exist_ok=True)
    _remove_stale_temporaries(out)
    _remove_stale_temporaries(out / "points")
    info = {"format": SWEEP_FORMAT, "format_version": FORMAT_VERSION, "atrias_pin": package_version(),
            "spec": spec.to_dict(), "spec_source": spec.source, "n_points": len(spec),
            "started_utc": _utc_now(), "hostname": socket.gethostname(), "pid": os.getpid()}
    _atomic_write(out / "sweep.json", (json.dumps(_json_value(info), indent=2) + "\n").encode())


def _load_record(path: Path, key: str) -> dict | None:
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if (not isinstance(record, dict) or record.get("format") != POINT_FORMAT or record.get("hash") != key
            or record.get("status") not in FINISHED_STATUSES):
        return None
    return record


def _load_records(out: Path, keys: Iterable[str]) -> dict[str, dict]:
    records = {}
    for key in keys:
        path = out / "points" / f"{key}.json"
        if path.is_file():
            record = _load_record(path, key)
            if record is not None:
                records[key] = record
    return records


def _make_record(key: str, inputs: dict, result: dict, run_dir: str | None) -> dict:
    return {
        "format": POINT_FORMAT, "format_version": FORMAT_VERSION, "hash": key,
        "atrias_pin": package_version(), "inputs": inputs, "status": result["status"],
        "reason": result["reason"], "metrics": {k: result.get(k) for k in METRIC_COLUMNS},
        "wall_time": result.get("wall_time"), "run_dir": run_dir, "finished_utc": _utc_now(),
        "worker": result.get("worker"), "traceback": result.get("traceback"),
    }


def _write_record(out: Path, record: dict) -> None:
    text = json.dumps(_json_value(record), indent=1, sort_keys=False, allow_nan=False)
    _atomic_write(out / "points" / f"{record['hash']}.json", text.encode("utf-8") + b"\n")


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def results_table(records: Iterable[Mapping[str, Any]]) -> pa.Table:
    """The results table (Arrow, columns :data:`RESULT_COLUMNS`) of point records, in the given
    order; ``controller_options`` and ``control`` as canonical JSON text."""
    rows = []
    for r in records:
        row = {"hash": r["hash"]}
        for k in RUN_OPTIONS:
            v = r["inputs"].get(k)
            row[k] = _canonical(v) if k in ("controller_options", "control") else v
        row["status"], row["reason"] = r["status"], r.get("reason") or ""
        metrics = r.get("metrics") or {}
        for k in METRIC_COLUMNS:
            v = metrics.get(k)
            row[k] = (None if v is None else int(v)) if k in INTEGER_METRICS else \
                (math.nan if v is None else float(v))
        row["wall_time"] = math.nan if r.get("wall_time") is None else float(r["wall_time"])
        rows.append(row)
    return pa.Table.from_pylist(rows, schema=_SCHEMA)


def _to_pandas(table: pa.Table) -> pd.DataFrame:
    return table.to_pandas(types_mapper={pa.int64(): pd.Int64Dtype()}.get)


def _write_results(out: Path, records: list[dict]) -> pa.Table:
    table = results_table(records)
    tmp = out / f".{_RESULTS}.tmp-{os.getpid()}"
    pq.write_table(table, tmp)
    os.replace(tmp, out / _RESULTS)
    return table


def read_results(out_dir: str | os.PathLike) -> pd.DataFrame:
    """``DIR/results.parquet`` as a DataFrame (counts as nullable integers)."""
    return _to_pandas(pq.read_table(Path(out_dir) / _RESULTS))


# --------------------------------------------------------------------------- executors

def _import_distributed():
    try:
        import distributed
    except ImportError:
        return None
    return distributed


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def _single_threaded_numerics():
    """Worker processes started inside get one BLAS/OpenMP thread each (as Dask's nanny does)."""
    names = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
    saved = {n: os.environ.get(n) for n in names}
    for n in names:
        os.environ.setdefault(n, "1")
    try:
        yield
    finally:
        for n, v in saved.items():
            if v is None:
                os.environ.pop(n, None)
            else:
                os.environ[n] = v


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_blocked():
    """Block SIGINT and SIGTERM in this thread while worker processes are started: the children
    inherit the mask, so a Ctrl-C (sent to the whole process group) or a SIGTERM cannot hit them
    half-started (a traceback); in the parent the signal stays pending and arrives on exit."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextlib.contextmanager
def _signals_ignored():
    """Ignore SIGINT and SIGTERM in this process while the block runs (main thread only; the
    handlers are put back after): child processes started meanwhile inherit the ignoring."""
    previous = _ignore_stop_signals()
    try:
        yield
    finally:
        _restore_signals(previous)


def _worker_init(parent_pid: int) -> None:
    """Pool workers: ignore SIGINT and SIGTERM (the sweep process stops them through its stop
    file, so a Ctrl-C to the process group cannot kill an idle worker with a traceback; a SIGTERM
    during a simulation still ends it, simulate() installs its own handler), and exit at once
    when the sweep process is gone (e.g. kill -9)."""
    for signum in _STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # pending ones are dropped
    _watch_parent(parent_pid)


def _watch_parent(parent_pid: int) -> None:
    """Pool workers: exit at once when the sweep process is gone (e.g. kill -9), as Dask's do."""
    def watch():
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="atrias-parent-watch", daemon=True).start()


class _DaskBackend:
    def __init__(self, distributed, workers: int | None, scheduler: str | None):
        self.distributed = distributed
        self.cluster = None
        if scheduler is not None:
            try:
                self.client = distributed.Client(scheduler, set_as_default=False,
                                                 timeout=f"{_CONNECT_TIMEOUT_S:g}s")
            except (OSError, TimeoutError, ValueError) as exc:  # ValueError: not an address
                raise SweepError(f"scheduler = {scheduler!r}: cannot connect: {exc}") from None
            n = len(self.client.scheduler_info().get("workers", {}))
            self.description = f"Dask cluster at {scheduler} ({n} workers now)"
        else:
            # The scheduler always starts an HTTP server (health and metrics routes), on
            # dashboard_address or else on 8787 -- so dashboard_address=None still took 8787 and
            # two sweeps printed "Port 8787 is already in use". A free port of 127.0.0.1, with
            # the dashboard itself off (dashboard=False), is the closest Dask allows to none.
            # Its worker processes start with SIGINT and SIGTERM ignored (an ignored signal stays
            # ignored across exec, and Python and asyncio then install no handler): a Ctrl-C to
            # the process group cannot kill them with a traceback; the stop file stops them.
            # While the cluster starts (a few seconds), a Ctrl-C or SIGTERM to this process is
            # ignored too: press it again once the points run.
            with _signals_ignored():
                self.cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False},
                    host="127.0.0.1", silence_logs=logging.CRITICAL)
                self.client = distributed.Client(self.cluster, set_as_default=False)
            self.description = f"Dask LocalCluster on 127.0.0.1, {workers} worker processes x 1 thread"
        self.futures: list = []

    def run(self, tasks: list[tuple]) -> Iterator[tuple[str, dict | None, BaseException | None]]:
        keys = {}
        for key, inputs, run_dir, regs, stop in tasks:
            fut = self.client.submit(_point_task, inputs, run_dir, regs, stop, key=f"atrias-point-{key}",
                                     pure=False)
            keys[fut.key] = key
            self.futures.append(fut)
        done = self.distributed.as_completed(self.futures, loop=self.client.loop)
        while not done.is_empty():
            batch = done.next_batch(block=False)
            if not batch:  # poll: a blocked main thread would not run the SIGINT / SIGTERM handlers
                time.sleep(_POLL_S)
            for fut in batch:
                try:
                    yield keys[fut.key], fut.result(), None
                except (Exception, self.distributed.CancelledError) as exc:  # lost worker, cancelled...
                    yield keys[fut.key], None, exc

    def close(self, stopped: bool = False) -> None:
        if stopped:  # the stop file is there: the points in progress close their runs and return
            deadline = time.monotonic() + _STOP_GRACE_S
            while time.monotonic() < deadline and any(f.status == "pending" for f in self.futures):
                time.sleep(0.02)
        with contextlib.suppress(Exception):
            self.client.cancel(self.futures, force=True)
        timeout = 2 if stopped else 10
        with contextlib.suppress(Exception):
            self.client.close(timeout=timeout)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=timeout)


class _PoolBackend:
    def __init__(self, workers: int, why: str = ""):
        from concurrent.futures import ProcessPoolExecutor

        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                        initializer=_worker_init, initargs=(os.getpid(),))
        self.description = f"process pool{why}, {workers} worker processes"
        self.futures: list = []

    def run(self, tasks: list[tuple]) -> Iterator[tuple[str, dict | None, BaseException | None]]:
        from concurrent.futures import FIRST_COMPLETED, wait

        keys = {}
        # the processes start with the first submissions, with SIGINT / SIGTERM blocked
        with _single_threaded_numerics(), _signals_blocked():
            for key, inputs, run_dir, regs, stop in tasks:
                fut = self.pool.submit(_point_task, inputs, run_dir, regs, stop)
                keys[fut] = key
                self.futures.append(fut)
        pending = set(self.futures)
        while pending:
            # a timeout, so the main thread runs the SIGINT / SIGTERM handlers while it waits
            finished, pending = wait(pending, timeout=_POLL_S, return_when=FIRST_COMPLETED)
            for fut in finished:
                try:
                    yield keys[fut], fut.result(), None
                except Exception as exc:  # noqa: BLE001 - a worker died (BrokenProcessPool), cancelled...
                    yield keys[fut], None, exc

    def close(self, stopped: bool = False) -> None:
        # the worker processes, before shutdown() forgets them (a private attribute: guarded)
        processes = list((getattr(self.pool, "_processes", None) or {}).values())
        self.pool.shutdown(wait=False, cancel_futures=True)
        if stopped:
            # The stop file is there: a point in progress ends its run (interrupted / terminated)
            # at its next progress check, and a queued one returns at once. Once none is running
            # (or after the grace time), the workers hold nothing worth waiting for: their
            # interpreter teardown alone takes about a second, so they are killed.
            from concurrent.futures import wait

            running = [f for f in self.futures if f.running()]
            wait(running, timeout=_STOP_GRACE_S)
            for proc in processes:
                with contextlib.suppress(Exception):
                    if proc.is_alive():
                        proc.kill()
        for proc in processes:
            with contextlib.suppress(Exception):
                proc.join(timeout=10)


def _check_workers(workers: Any, scheduler: Any) -> int | None:
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise SweepError(f"scheduler = {scheduler!r}: must be a Dask scheduler address "
                             f"(e.g. 'tcp://10.0.0.5:8786') or {LOCAL_DASK!r} (a Dask LocalCluster "
                             "on this machine)")
        if workers is not None and scheduler != LOCAL_DASK:
            raise SweepError(f"workers = {workers!r} does not apply with scheduler = {scheduler!r}: the "
                             "cluster's own workers run the points; give one or the other")
        if workers is None:
            return None
    elif workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SweepError(f"workers = {workers!r}: must be a whole number >= 1 (worker processes)")
    return workers


def _make_backend(workers: int | None, scheduler: str | None, n_tasks: int):
    """A process pool on this machine (default: no port, no server), a Dask LocalCluster for
    ``scheduler="local"``, or the Dask cluster at the address ``scheduler``."""
    n = max(1, min(workers or _default_workers(), n_tasks))
    if scheduler is None:
        return _PoolBackend(n)
    distributed = _import_distributed()
    if distributed is None:
        raise SweepError(f"scheduler = {scheduler!r}: needs Dask distributed, which is not installed; "
                         "pip install \"atrias-pin[dask]\" (without it, sweeps run on a local "
                         "process pool: give --workers only)")
    if scheduler == LOCAL_DASK:
        return _DaskBackend(distributed, n, None)
    return _DaskBackend(distributed, None, scheduler)


# --------------------------------------------------------------------------- the sweep

def _ignore_stop_signals() -> dict | None:
    """Ignore SIGINT and SIGTERM while the stopped sweep cleans up (main thread only); returns the
    handlers to put back."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = {}
    for signum in _STOP_SIGNALS:
        handler = signal.getsignal(signum)
        if handler is not None:
            previous[signum] = handler
            signal.signal(signum, signal.SIG_IGN)
    return previous


def _restore_signals(previous: dict | None) -> None:
    for signum, handler in (previous or {}).items():
        signal.signal(signum, handler)


class _Progress:
    def __init__(self, total: int, done: int, failed: int, show: bool):
        self.total, self.done, self.failed = total, done, failed
        self.bar = None
        if show and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="point", file=sys.stderr, dynamic_ncols=True)
            self._postfix()

    def _postfix(self, refresh: bool = True) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed {self.failed}, remaining {self.total - self.done}",
                                     refresh=refresh)

    def finished(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        if self.bar is not None:
            self._postfix(refresh=False)
            self.bar.update(1)

    def lost(self) -> None:
        self.failed += 1
        self._postfix()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_sweep(spec: SweepSpec | str | os.PathLike, out_dir: str | os.PathLike, workers: int | None = None,
              scheduler: str | None = None, progress: bool = True) -> pd.DataFrame:
    """Run the points of ``spec`` (a :class:`SweepSpec` or a spec file path) that ``out_dir`` has
    no record of, in parallel, and return the results table (one row per finished point, columns
    :data:`RESULT_COLUMNS`, also written to ``out_dir/results.parquet``).

    ``workers``: worker processes on this machine (default: its cores), a process pool (spawned
    processes; no port, no server). ``scheduler``: ``"local"`` for a Dask ``LocalCluster`` of
    ``workers`` processes x 1 thread instead (it listens on ports of 127.0.0.1; no dashboard), or
    the address of an existing Dask cluster (then ``workers`` does not apply; the workers write
    ``out_dir/runs/`` and poll ``out_dir/.stop``, so ``out_dir`` must be on a file system they
    share). ``progress``: a tqdm bar on stderr when it is a terminal.

    A point that raises is recorded with status ``error`` and the exception text and the sweep
    goes on. A point lost with its worker (or stopped by Ctrl-C / SIGTERM in its worker) gets no
    record and runs again next time; the table's ``attrs["unfinished"]`` maps their hashes to why.
    Ctrl-C or SIGTERM (in the main thread; to this process alone or to its process group) stops
    the sweep: it writes ``out_dir/.stop`` (:data:`STOP_FILE`), which the workers poll, so the
    points in progress end their runs with status ``interrupted`` / ``terminated`` within about a
    control period and no point starts after the signal; finished points are kept, the table is
    written, the stop file removed, and the KeyboardInterrupt
    (:class:`~atrias_pin.interrupts.Terminated` for SIGTERM) propagates.
    """
    if not isinstance(spec, SweepSpec):
        spec = load_sweep_spec(spec)
    workers = _check_workers(workers, scheduler)
    if scheduler is not None and _import_distributed() is None:
        _make_backend(workers, scheduler, 0)  # raises the error saying to install Dask
    if not isinstance(out_dir, (str, os.PathLike)) or not os.fspath(out_dir):
        raise SweepError(f"out_dir = {out_dir!r}: must be a directory path")
    out = Path(out_dir).resolve()
    remote = None
    if scheduler is not None and scheduler != LOCAL_DASK:
        # connect before writing anything: a wrong address leaves no sweep directory behind
        remote = _make_backend(workers, scheduler, 1)
    try:
        _prepare_directory(out, spec)
    except BaseException:
        if remote is not None:
            remote.close()
        raise
    stop_file = out / STOP_FILE
    with contextlib.suppress(FileNotFoundError):
        stop_file.unlink()  # of a sweep that was killed while stopping
    points = spec.points()
    digests: dict = {}
    keys = [point_hash(p, _digests=digests) for p in points]
    records = _load_records(out, keys)
    todo = [(k, p) for k, p in zip(keys, points) if k not in records]
    bar = _Progress(len(points), len(records), sum(r["status"] == "error" for r in records.values()), progress)
    unfinished: dict[str, str] = {}
    interrupted: BaseException | None = None
    if todo:
        restore = install_sigterm_handler()
        backend = remote
        try:
            if backend is None:
                backend = _make_backend(workers, scheduler, len(todo))
            regs = _registrations(points)
            inputs_of = dict(todo)
            tasks = [(k, p, str(out / "runs" / k) if spec.keep_runs else None, regs, str(stop_file))
                     for k, p in todo]
            last_write = time.monotonic()
            for key, result, exc in backend.run(tasks):
                if exc is None and result["status"] == _NOT_STARTED:
                    continue  # counted below as not run
                if exc is not None or result["status"] not in FINISHED_STATUSES:
                    unfinished[key] = (f"{type(exc).__name__}: {exc}" if exc is not None
                                       else f"{result['status']}: {result['reason']}")
                    bar.lost()
                    continue
                run_dir = f"runs/{key}" if spec.keep_runs else None
                record = _make_record(key, inputs_of[key], result, run_dir)
                _write_record(out, record)
                records[key] = record
                unfinished.pop(key, None)
                bar.finished(result["status"] == "error")
                if time.monotonic() - last_write > _RESULTS_EVERY_S:
                    _write_results(out, [records[k] for k in keys if k in records])
                    last_write = time.monotonic()
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (Terminated)
            interrupted = exc
            # tell the workers first: the points in progress end their runs, no other one starts
            name = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
            with contextlib.suppress(OSError):
                _atomic_write(stop_file, name.encode("ascii"))
        finally:
            restore()
            bar.close()
            if backend is not None:
                # a second Ctrl-C does not cut the clean-up short
                previous_int = _ignore_stop_signals() if interrupted is not None else None
                try:
                    backend.close(stopped=interrupted is not None)
                finally:
                    _restore_signals(previous_int)
            with contextlib.suppress(OSError):
                stop_file.unlink()
    else:
        bar.close()
        if remote is not None:
            remote.close()
    for k, _ in todo:
        if k not in records and k not in unfinished:
            unfinished[k] = "not run (the sweep was stopped)"
    final = _load_records(out, keys)  # the table is rebuilt from DIR/points/
    table = _to_pandas(_write_results(out, [final[k] for k in keys if k in final]))
    table.attrs["unfinished"] = unfinished
    if interrupted is not None:
        raise interrupted
    return table
