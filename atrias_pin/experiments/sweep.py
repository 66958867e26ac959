"""The sweep engine: run the points of a :class:`~atrias_pin.experiments.SweepSpec` in parallel on
Dask ``distributed`` (a ``LocalCluster`` by default, or an existing cluster by its scheduler
address; a ``concurrent.futures.ProcessPoolExecutor`` when Dask is not installed), write each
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
from ..interrupts import install_sigterm_handler
from ..resolve import RUN_OPTIONS, normalise_run_options
from .metrics import INTEGER_METRICS, METRIC_COLUMNS, empty_metrics, run_metrics
from .spec import SweepSpec, load_sweep_spec

__all__ = ["run_sweep", "run_point", "point_hash", "hash_material", "SweepError", "FINISHED_STATUSES",
           "RESULT_COLUMNS", "read_results", "results_table"]

#: Statuses of a finished point (it has a record and is not run again). A point stopped by Ctrl-C
#: or SIGTERM inside its worker (``interrupted`` / ``terminated``) is unfinished: it runs again.
FINISHED_STATUSES = ("completed", "fell", "diverged", "error")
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

def run_point(inputs: Mapping[str, Any], run_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Run one point: resolve the names, :func:`~atrias_pin.sim.simulate`, read the metrics.

    ``inputs``: run options (:data:`atrias_pin.resolve.RUN_OPTIONS`; missing ones take their
    defaults). ``run_dir``: where the run directory goes (replaced if it holds a previous run);
    None: a temporary directory, removed afterwards. Returns a dict with ``status`` (the run's:
    completed / fell / diverged / interrupted / terminated, or ``error`` if anything raised),
    ``reason`` (the run's reason, or the exception as ``Type: text``), the metrics of
    :data:`~atrias_pin.experiments.metrics.METRIC_COLUMNS` (unknown ones NaN / None),
    ``wall_time`` (s, the whole call) and ``traceback`` (text, or None). Never raises an
    ``Exception``; Ctrl-C and SIGTERM during the simulation give status interrupted / terminated.
    """
    from ..resolve import build_run
    from ..sim import simulate

    t0 = time.perf_counter()
    out: dict[str, Any] = {"status": "error", "reason": "", **empty_metrics(), "wall_time": math.nan,
                           "traceback": None}
    tmp = None
    try:
        options, _ = normalise_run_options(inputs)
        setup = build_run(options, normalised=True)
        if run_dir is None:
            tmp = tempfile.mkdtemp(prefix="atrias-point-")
            target = Path(tmp) / "run"
        else:
            target = Path(run_dir)
        result = simulate(setup.robot, setup.controller, setup.terrain, duration=setup.duration,
                          seed=setup.seed, out_dir=target, params=setup.sim_params,
                          actuators=setup.actuators, overwrite=True,
                          metadata={"scenario": "sweep point", "sweep_inputs": options})
        out.update(run_metrics(result.path))
        out["status"], out["reason"] = result.status, result.reason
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


def _point_task(inputs: dict, run_dir: str | None, registrations: list[tuple]) -> dict:
    """What a worker runs: apply the shipped registry entries, then :func:`run_point`."""
    from .. import resolve

    try:
        for kind, name, factory, options in registrations:
            if kind == "controller" and resolve.CONTROLLERS.get(name) is not factory:
                resolve.register_controller(name, factory, options=options, replace=True)
            elif kind == "policy" and resolve.POLICIES.get(name) is not factory:
                resolve.register_policy(name, factory, replace=True)
    except Exception as exc:  # noqa: BLE001
        return {"status": "error", "reason": f"{type(exc).__name__}: {exc}", **empty_metrics(),
                "wall_time": 0.0, "traceback": traceback.format_exc()}
    result = run_point(inputs, run_dir)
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
    order; ``controller_options`` as canonical JSON text."""
    rows = []
    for r in records:
        row = {"hash": r["hash"]}
        for k in RUN_OPTIONS:
            v = r["inputs"].get(k)
            row[k] = _canonical(v) if k == "controller_options" else v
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
                self.client = distributed.Client(scheduler, set_as_default=False, timeout="20s")
            except (OSError, TimeoutError, ValueError) as exc:  # ValueError: not an address
                raise SweepError(f"scheduler = {scheduler!r}: cannot connect: {exc}") from None
            n = len(self.client.scheduler_info().get("workers", {}))
            self.description = f"Dask cluster at {scheduler} ({n} workers now)"
        else:
            self.cluster = distributed.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                host="127.0.0.1", silence_logs=logging.ERROR)
            self.client = distributed.Client(self.cluster, set_as_default=False)
            self.description = f"Dask LocalCluster, {workers} worker processes x 1 thread"
        self.futures: list = []

    def run(self, tasks: list[tuple]) -> Iterator[tuple[str, dict | None, BaseException | None]]:
        keys = {}
        for key, inputs, run_dir, regs in tasks:
            fut = self.client.submit(_point_task, inputs, run_dir, regs, key=f"atrias-point-{key}", pure=False)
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
        with contextlib.suppress(Exception):
            self.client.cancel(self.futures, force=True)
        with contextlib.suppress(Exception):
            self.client.close(timeout=10)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=10)


class _PoolBackend:
    def __init__(self, workers: int):
        from concurrent.futures import ProcessPoolExecutor

        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                        initializer=_watch_parent, initargs=(os.getpid(),))
        self.description = f"process pool (Dask not installed), {workers} worker processes"
        self.futures: list = []

    def run(self, tasks: list[tuple]) -> Iterator[tuple[str, dict | None, BaseException | None]]:
        from concurrent.futures import FIRST_COMPLETED, wait

        keys = {}
        with _single_threaded_numerics():  # the processes start with the first submissions
            for key, inputs, run_dir, regs in tasks:
                fut = self.pool.submit(_point_task, inputs, run_dir, regs)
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
        if stopped:  # points still running: ask their workers to stop (a SIGTERM ends simulate())
            for proc in processes:
                with contextlib.suppress(Exception):
                    if proc.is_alive():
                        proc.terminate()
        for proc in processes:
            with contextlib.suppress(Exception):
                proc.join(timeout=10)


def _check_workers(workers: Any, scheduler: Any) -> int | None:
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise SweepError(f"scheduler = {scheduler!r}: must be a Dask scheduler address "
                             "(e.g. 'tcp://10.0.0.5:8786')")
        if workers is not None:
            raise SweepError(f"workers = {workers!r} does not apply with scheduler = {scheduler!r}: the "
                             "cluster's own workers run the points; give one or the other")
        return None
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SweepError(f"workers = {workers!r}: must be a whole number >= 1 (worker processes)")
    return workers


def _make_backend(workers: int | None, scheduler: str | None, n_tasks: int):
    distributed = _import_distributed()
    if scheduler is not None:
        if distributed is None:
            raise SweepError(f"scheduler = {scheduler!r}: needs Dask distributed, which is not installed; "
                             "pip install \"atrias-pin[dask]\" (without it, sweeps run on a local "
                             "process pool: give --workers only)")
        return _DaskBackend(distributed, None, scheduler)
    n = max(1, min(workers or _default_workers(), n_tasks))
    if distributed is not None:
        return _DaskBackend(distributed, n, None)
    return _PoolBackend(n)


# --------------------------------------------------------------------------- the sweep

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

    ``workers``: worker processes on this machine (default: its cores; a Dask ``LocalCluster``
    of ``workers`` processes x 1 thread, or a process pool without Dask). ``scheduler``: the
    address of an existing Dask cluster instead (then ``workers`` does not apply; with
    ``keep_runs`` the workers write ``out_dir/runs/`` so it must be on a file system they share).
    ``progress``: a tqdm bar on stderr when it is a terminal.

    A point that raises is recorded with status ``error`` and the exception text and the sweep
    goes on. A point lost with its worker (or stopped by Ctrl-C / SIGTERM in its worker) gets no
    record and runs again next time; the table's ``attrs["unfinished"]`` maps their hashes to why.
    Ctrl-C or SIGTERM (in the main thread) stops the sweep: finished points are kept, the table
    is written, and the KeyboardInterrupt (:class:`~atrias_pin.interrupts.Terminated` for
    SIGTERM) propagates.
    """
    if not isinstance(spec, SweepSpec):
        spec = load_sweep_spec(spec)
    workers = _check_workers(workers, scheduler)
    if scheduler is not None and _import_distributed() is None:
        _make_backend(workers, scheduler, 0)  # raises the error saying to install Dask
    if not isinstance(out_dir, (str, os.PathLike)) or not os.fspath(out_dir):
        raise SweepError(f"out_dir = {out_dir!r}: must be a directory path")
    out = Path(out_dir).resolve()
    _prepare_directory(out, spec)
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
        backend = None
        try:
            backend = _make_backend(workers, scheduler, len(todo))
            regs = _registrations(points)
            inputs_of = dict(todo)
            tasks = [(k, p, str(out / "runs" / k) if spec.keep_runs else None, regs) for k, p in todo]
            last_write = time.monotonic()
            for key, result, exc in backend.run(tasks):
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
        finally:
            restore()
            bar.close()
            if backend is not None:
                backend.close(stopped=interrupted is not None)
    else:
        bar.close()
    for k, _ in todo:
        if k not in records and k not in unfinished:
            unfinished[k] = "not run (the sweep was stopped)"
    final = _load_records(out, keys)  # the table is rebuilt from DIR/points/
    table = _to_pandas(_write_results(out, [final[k] for k in keys if k in final]))
    table.attrs["unfinished"] = unfinished
    if interrupted is not None:
        raise interrupted
    return table
