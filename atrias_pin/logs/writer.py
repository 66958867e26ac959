"""Streaming writer of a run directory (per-tick log, events, metadata).

Crash safety (see docs/run_directory.md, "What survives a stop"):

* Rows are buffered in memory. Every ``flush_every`` rows, or ``flush_interval_s`` of wall
  time, the buffer becomes one small, complete Parquet file ``log.parquet.parts/part-NNNNNNNN.parquet``.
  Each part is written under a temporary name that starts with "." and then renamed with
  ``os.replace``, so a part file either exists complete or not at all; pyarrow (and so
  ``pandas.read_parquet`` on the directory) ignores names starting with "." or "_".
* ``events.parquet`` and ``metadata.json`` are rewritten the same way (temp + ``os.replace``)
  at start, at every flush and at close.
* On close the parts are merged into ``log.parquet`` (temp + rename), then ``metadata.json``
  gets its final status, then the parts directory is removed.

So a SIGKILL at any moment loses at most the rows buffered since the last flush, and leaves
either ``log.parquet`` (complete) or the parts directory (readable as one dataset).
"""

from __future__ import annotations

import atexit
import copy
import datetime as _dt
import functools
import importlib.metadata
import json
import math
import operator
import os
import platform
import shutil
import socket
import subprocess
import sys
import time as _time
import traceback
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from . import schema
from .errors import LogArgumentError, LogSchemaError, LogTypeError, RunClosedError, RunDirectoryError
from .jsonable import to_jsonable

__all__ = ["RunWriter", "package_versions", "platform_info"]

_FLOAT = "float64"
_STRING = "string"
_DTYPE_ALIASES = {"float64": _FLOAT, "float": _FLOAT, "f8": _FLOAT, "double": _FLOAT,
                  "string": _STRING, "str": _STRING}
_ARROW_TYPES = {_FLOAT: pa.float64(), _STRING: pa.string()}
_CONTACT_ALLOWED = frozenset(schema.CONTACT_STATES) | {None}

#: Keys of metadata.json written by the writer; the caller's metadata may not use them.
RESERVED_METADATA_KEYS = (
    "format", "format_version", "status", "status_reason", "created_utc", "finished_utc",
    "last_flush_utc", "wall_time_s", "sim_time_s", "n_ticks", "n_events", "columns",
    "versions", "platform", "pid", "hostname", "files", "gait_check",
)

_MERGE_ROW_GROUP = 65_536  # rows per row group in the merged log.parquet
_PROBE_NAME = ".write-probe"  # written and removed to prove the directory is writable


# --------------------------------------------------------------------------- environment

def _git_info(directory: Path) -> dict[str, Any] | None:
    """Commit and dirty flag of the git work tree holding ``directory``, or None."""
    try:
        env = dict(os.environ, GIT_OPTIONAL_LOCKS="0")
        commit = subprocess.run(["git", "-C", str(directory), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=5, env=env)
        if commit.returncode != 0:
            return None
        status = subprocess.run(  # changes (including new files) inside the package only
            ["git", "--no-optional-locks", "-C", str(directory), "status", "--porcelain",
             "--untracked-files=normal", "--", "."],
            capture_output=True, text=True, timeout=5, env=env)
        dirty = bool(status.stdout.strip()) if status.returncode == 0 else None
        return {"commit": commit.stdout.strip(), "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return None


@functools.lru_cache(maxsize=1)
def package_versions() -> dict[str, Any]:
    """Versions of python, numpy, pandas, pyarrow, pinocchio (None if not importable) and
    atrias_pin ("unknown" if not installed), plus ``atrias_pin_git``: the commit and a dirty
    flag (changed or new files inside the package) when it runs from a git checkout, None
    otherwise. Computed once per process."""
    try:
        import pinocchio  # noqa: PLC0415 - optional, only for its version
        pinocchio_version = str(getattr(pinocchio, "__version__", "unknown"))
    except Exception:  # not installed or broken install: record that, do not fail the run
        pinocchio_version = None
    try:
        atrias_version = importlib.metadata.version("atrias-pin")
    except importlib.metadata.PackageNotFoundError:
        atrias_version = "unknown"
    try:
        import pandas  # noqa: PLC0415
        pandas_version = pandas.__version__
    except ImportError:
        pandas_version = None
    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pandas": pandas_version,
        "pyarrow": pa.__version__,
        "pinocchio": pinocchio_version,
        "atrias_pin": atrias_version,
        "atrias_pin_git": _git_info(Path(__file__).resolve().parent.parent),
    }


@functools.lru_cache(maxsize=1)
def platform_info() -> dict[str, str]:
    """Operating system, machine and Python implementation of this process."""
    return {
        "system": platform.system(),
        "release": platform.release(),
        "machine": platform.machine(),
        "platform": platform.platform(),
        "python_implementation": platform.python_implementation(),
    }


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as handle:
        handle.write(data)
    os.replace(tmp, path)


def _parquet_options(arrow_schema: pa.Schema, compression: str) -> dict[str, Any]:
    """Writer options: dictionary encoding only for string columns (it is slow and useless
    for float signals), BYTE_STREAM_SPLIT for floats (smaller with zstd; standard Parquet,
    read by pyarrow, pandas, DuckDB, polars, parquet-mr >= 1.12)."""
    strings = [f.name for f in arrow_schema if pa.types.is_string(f.type)]
    floats = {f.name: "BYTE_STREAM_SPLIT" for f in arrow_schema if pa.types.is_floating(f.type)}
    return {"compression": compression, "use_dictionary": strings or False,
            "column_encoding": floats or None}


def _atomic_write_table(path: Path, table: pa.Table, compression: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(table, tmp, **_parquet_options(table.schema, compression))
    os.replace(tmp, path)


def _pid_alive(pid: Any) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


# --------------------------------------------------------------------------- directory checks

def _prepare_directory(path: Path, overwrite: bool) -> None:
    """Check that ``path`` can hold a new run, create it, prove it is writable, and (with
    ``overwrite``) empty a previous run in it. Raises RunDirectoryError naming the path."""
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise RunDirectoryError(
                f"run directory {str(path)!r} exists and is not a directory; "
                "choose a new or empty directory path")
        try:
            entries = sorted(p.name for p in path.iterdir() if p.name != _PROBE_NAME)
        except OSError as exc:
            raise RunDirectoryError(
                f"run directory {str(path)!r} cannot be listed: {exc.strerror or exc}") from exc
        previous_run = False
        if entries:
            from .reader import _load_metadata  # noqa: PLC0415 - avoid an import cycle

            try:
                previous = _load_metadata(path)
            except RunDirectoryError:
                previous = None
            if previous is None:
                shown = ", ".join(repr(e) for e in entries[:3]) + (", ..." if len(entries) > 3 else "")
                raise RunDirectoryError(
                    f"run directory {str(path)!r} exists, is not empty ({len(entries)} entries: "
                    f"{shown}) and is not a run directory (no valid metadata.json); "
                    "refusing to write into it or delete it, even with overwrite=True; "
                    "choose a new or empty directory path")
            status = previous.get("status")
            if not overwrite:
                raise RunDirectoryError(
                    f"run directory {str(path)!r} contains a previous run (status {status!r}, "
                    f"created {previous.get('created_utc')!r}); pass overwrite=True to replace "
                    "it, or choose another path")
            if (status == schema.STATUS_RUNNING and previous.get("hostname") == socket.gethostname()
                    and previous.get("pid") != os.getpid() and _pid_alive(previous.get("pid"))):
                raise RunDirectoryError(
                    f"run directory {str(path)!r} holds a run that is still being written by "
                    f"process {previous.get('pid')} on this host; refusing to overwrite it "
                    "(if that process is not a run writer, delete the directory by hand)")
            previous_run = True
    else:
        ancestor = path.parent
        while not (ancestor.exists() or ancestor.is_symlink()) and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise RunDirectoryError(
                f"run directory {str(path)!r} cannot be created: {str(ancestor)!r} exists and "
                "is not a directory")
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunDirectoryError(
                f"run directory {str(path)!r} cannot be created: {exc.strerror or exc} "
                f"(nearest existing parent: {str(ancestor)!r})") from exc
        previous_run = False
    probe = path / _PROBE_NAME
    try:
        with open(probe, "wb") as handle:
            handle.write(b"probe")
        probe.unlink()
    except OSError as exc:
        raise RunDirectoryError(
            f"run directory {str(path)!r} is not writable: {exc.strerror or exc}") from exc
    if previous_run:
        for entry in path.iterdir():
            try:
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
            except OSError as exc:
                raise RunDirectoryError(
                    f"run directory {str(path)!r}: cannot remove {entry.name!r} of the previous "
                    f"run: {exc.strerror or exc}") from exc


# --------------------------------------------------------------------------- value conversion

def _scalar_ok_float(value: Any) -> bool:
    if value is None or isinstance(value, (float, int, np.floating, np.integer, np.bool_)):
        return True
    return isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "fiub"


def _bad_float_message(column: str, value: Any, where: str) -> str:
    return (f"column {column!r} (float64) got {value!r} of type {type(value).__name__} "
            f"{where}; allowed: a real number (Python or numpy, bool counts as 0/1) or None for NaN")


def _float_column(column: str, values: Sequence[Any]) -> tuple[np.ndarray, list[int]]:
    """Float64 array of ``values`` and the indices of values that are not numbers."""
    try:
        array = np.array(values)
        if array.ndim == 1 and array.dtype.kind in "fiub":
            return array.astype(np.float64, copy=False), []
    except (ValueError, TypeError):
        pass
    out = np.empty(len(values), dtype=np.float64)
    bad: list[int] = []
    for i, value in enumerate(values):
        if value is None:
            out[i] = math.nan
        elif _scalar_ok_float(value):
            out[i] = float(value)
        else:
            bad.append(i)
            out[i] = math.nan
    return out, bad


def _string_column(column: str, values: Sequence[Any]) -> tuple[pa.Array, list[int]]:
    """Arrow string array of ``values`` and the indices of values not allowed in ``column``."""
    contact = column.startswith(schema.CONTACT_PREFIX)
    try:
        array = pa.array(values, type=pa.string(), from_pandas=False)
        if not contact or set(values) <= _CONTACT_ALLOWED:
            return array, []
    except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError):
        pass
    bad = [i for i, v in enumerate(values)
           if not (v is None or isinstance(v, str)) or (contact and v not in _CONTACT_ALLOWED)]
    bad_set = set(bad)
    good = [None if i in bad_set else v for i, v in enumerate(values)]
    return pa.array(good, type=pa.string()), bad


def _bad_string_message(column: str, value: Any, where: str) -> str:
    if column.startswith(schema.CONTACT_PREFIX):
        allowed = f"one of {schema.CONTACT_STATES} or None"
    else:
        allowed = "a str or None"
    return f"column {column!r} (string) got {value!r} of type {type(value).__name__} {where}; allowed: {allowed}"


def _tuple_getter(names: Sequence[str]):
    """Function row -> tuple of row[name] for names (KeyError if one is missing)."""
    if not names:
        return lambda row: ()
    if len(names) == 1:
        only = names[0]
        return lambda row: (row[only],)
    return operator.itemgetter(*names)


def _infer_dtype(column: str, value: Any) -> str:
    if isinstance(value, (str, np.str_)):
        return _STRING
    if column.startswith(schema.CONTACT_PREFIX) and value is None:
        return _STRING
    return _FLOAT


def _normalise_columns(columns: Any) -> dict[str, str] | None:
    if columns is None:
        return None
    if isinstance(columns, Mapping):
        items = list(columns.items())
    elif isinstance(columns, (str, bytes)) or not hasattr(columns, "__iter__"):
        raise LogTypeError(f"columns must be None, a sequence of column names or a mapping "
                           f"name -> dtype, got {columns!r}")
    else:
        items = [(name, schema.default_dtype(name) if isinstance(name, str) else None)
                 for name in columns]
    out: dict[str, str] = {}
    for name, dtype in items:
        if not isinstance(name, str) or not name:
            raise LogSchemaError(f"columns: column name {name!r} must be a non-empty str")
        if name in out:
            raise LogSchemaError(f"columns: column {name!r} is given twice")
        canonical = _DTYPE_ALIASES.get(str(dtype)) if isinstance(dtype, str) else None
        if canonical is None:
            raise LogSchemaError(f"columns: dtype {dtype!r} of column {name!r} is not allowed; "
                                 f"allowed: {sorted(_DTYPE_ALIASES)}")
        out[name] = canonical
    if not out:
        raise LogSchemaError("columns: the column list is empty; give at least one column "
                             "(e.g. 'time') or None to take them from the first row")
    return out


# --------------------------------------------------------------------------- buffer

class _Buffer:
    """Rows not yet on disk. Replaced (one attribute store) after a part file is complete,
    so an interrupt during a flush never loses or duplicates rows: the next flush rewrites
    the same part index with the same rows."""

    __slots__ = ("part_index", "flushed_rows", "rows", "batches", "batch_rows")

    def __init__(self, part_index: int, flushed_rows: int) -> None:
        self.part_index = part_index
        self.flushed_rows = flushed_rows  # rows already in part files
        self.rows: list[tuple] = []  # tuples in column order, not validated yet
        self.batches: list[pa.RecordBatch] = []  # validated blocks, in order
        self.batch_rows = 0

    @property
    def n_rows(self) -> int:
        return len(self.rows) + self.batch_rows


# --------------------------------------------------------------------------- writer

_OPEN_WRITERS: dict[int, "RunWriter"] = {}
_ATEXIT_REGISTERED = False


def _close_open_writers_at_exit() -> None:
    """Close writers the program left open (uncaught exception, Ctrl-C, forgotten close)."""
    last = getattr(sys, "last_exc", None) or getattr(sys, "last_value", None)
    for writer in list(_OPEN_WRITERS.values()):
        if writer._owner_pid != os.getpid():
            continue
        if isinstance(last, KeyboardInterrupt):
            status, reason = schema.STATUS_INTERRUPTED, "KeyboardInterrupt (writer closed at interpreter exit)"
        elif isinstance(last, BaseException):
            status = schema.STATUS_ERROR
            reason = f"{type(last).__name__}: {last} (writer closed at interpreter exit)"
        elif writer._status is not None:
            status, reason = writer._status, writer._status_reason
        else:
            status = schema.STATUS_INTERRUPTED
            reason = "the Python interpreter exited before RunWriter.close() was called"
        try:
            writer._close(status, reason, raise_schema_errors=False)
        except Exception:  # noqa: BLE001 - at exit, leave the parts on disk rather than crash
            pass


class RunWriter:
    """Write one run directory: ``log.parquet``, ``events.parquet``, ``metadata.json``.

    Parameters
    ----------
    run_dir:
        Directory to create (parents included). It must not exist, or be empty, or (only with
        ``overwrite=True``) hold a previous run, which is then deleted. A non-empty directory
        that is not a run is never deleted. Checked before anything is written; problems raise
        :class:`RunDirectoryError` naming the path and the reason.
    metadata:
        The caller's description of the run, stored at the top level of ``metadata.json``:
        typically ``parameters`` (dict or dataclass), ``seed``, ``terrain``, ``controller``,
        ``scenario``. numpy values, dataclasses, paths, tuples, sets, enums are converted to
        JSON (see :func:`atrias_pin.logs.jsonable.to_jsonable`). Keys in
        ``RESERVED_METADATA_KEYS`` are the writer's and are refused.
    columns:
        None to take the columns (and their dtypes) from the first row or block; a sequence
        of names (dtypes from the naming convention: ``contact.*`` string, others float64); or
        a mapping name -> "float64" | "string". Fixed for the whole run.
    flush_every:
        Rows buffered before they are written as one Parquet part file (default 10 000).
    flush_interval_s:
        Also flush when this much wall time (s) passed since the last flush, checked on each
        append (default 10 s; None: only by row count). Bounds what a kill can lose.
    overwrite:
        Replace a previous run found in ``run_dir``.
    compression:
        Parquet compression codec ("zstd", "snappy", "none", ...).

    Use as a context manager: a clean exit closes with the status given to
    :meth:`set_status` (default "completed"); KeyboardInterrupt (or SystemExit) closes with
    "interrupted"; any other exception closes with "error" and the exception text as reason,
    and the exception propagates.
    """

    def __init__(
        self,
        run_dir: str | os.PathLike,
        *,
        metadata: Mapping[str, Any],
        columns: Sequence[str] | Mapping[str, str] | None = None,
        flush_every: int = 10_000,
        flush_interval_s: float | None = 10.0,
        overwrite: bool = False,
        compression: str = "zstd",
    ) -> None:
        # 1. pure argument checks (no side effects yet)
        if not isinstance(run_dir, (str, os.PathLike)) or not isinstance(os.fspath(run_dir), str):
            raise LogTypeError(f"run_dir must be a non-empty str or path, got {run_dir!r} "
                               f"({type(run_dir).__name__})")
        if not os.fspath(run_dir):
            raise RunDirectoryError(f"run_dir must be a non-empty str or path, got {run_dir!r}")
        if isinstance(flush_every, bool) or not isinstance(flush_every, (int, np.integer)) or flush_every < 1:
            raise LogArgumentError(f"flush_every must be an int >= 1 (rows), got {flush_every!r}")
        if flush_interval_s is not None and not (
                isinstance(flush_interval_s, (int, float)) and not isinstance(flush_interval_s, bool)
                and flush_interval_s > 0 and math.isfinite(flush_interval_s)):
            raise LogArgumentError(f"flush_interval_s must be None or a finite number > 0 (s), "
                                   f"got {flush_interval_s!r}")
        if not isinstance(metadata, Mapping):
            raise LogTypeError(f"metadata must be a dict (parameters, seed, terrain, controller, ...), "
                               f"got {type(metadata).__name__}")
        reserved = sorted(set(map(str, metadata)) & set(RESERVED_METADATA_KEYS))
        if reserved:
            raise LogArgumentError(f"metadata keys {reserved} are reserved for the writer; "
                                   f"reserved keys: {list(RESERVED_METADATA_KEYS)}")
        user_metadata = to_jsonable(metadata, "metadata")
        try:
            pa.Codec(compression) if compression not in (None, "none", "NONE") else None
        except (ValueError, pa.ArrowException, TypeError) as exc:
            raise LogArgumentError(f"compression {compression!r} is not a Parquet codec pyarrow "
                                   f"supports here ({exc}); try 'zstd', 'snappy' or 'none'") from None
        column_types = _normalise_columns(columns)

        self._path = Path(os.fspath(run_dir)).expanduser().absolute()
        self._flush_every = int(flush_every)
        self._flush_interval = None if flush_interval_s is None else float(flush_interval_s)
        self._compression = "none" if compression in (None, "NONE") else compression
        self._owner_pid = os.getpid()
        self._closed = False
        self._status: str | None = None
        self._status_reason = ""
        self._t0_wall = _time.monotonic()
        self._next_flush = (self._t0_wall + self._flush_interval) if self._flush_interval else math.inf
        self._first_time: float | None = None
        self._last_time: float | None = None
        self._events: list[tuple[float, str, str, dict[str, float]]] = []
        self._event_keys: dict[str, None] = {}
        self._events_dirty = False
        self._events_written = 0
        self._buffer = _Buffer(0, 0)
        self._names: tuple[str, ...] = ()
        self._dtypes: tuple[str, ...] = ()
        self._arrow_schema: pa.Schema | None = None
        self._getter = None
        if column_types is not None:
            self._set_columns(column_types)

        # 2. the directory: exists/empty/previous-run checks, create, write probe
        _prepare_directory(self._path, bool(overwrite))

        # 3. initial files
        self._metadata: dict[str, Any] = {
            "format": schema.FORMAT_NAME,
            "format_version": schema.FORMAT_VERSION,
            "status": schema.STATUS_RUNNING,
            "status_reason": "",
            "created_utc": _utc_now(),
            "finished_utc": None,
            "last_flush_utc": None,
            "wall_time_s": None,
            "sim_time_s": None,
            "n_ticks": 0,
            "n_events": 0,
            "columns": self._columns_metadata(),
            "files": {"log": schema.LOG_FILE, "log_parts": schema.LOG_PARTS_DIR,
                      "events": schema.EVENTS_FILE},
            "pid": os.getpid(),
            "hostname": socket.gethostname(),
            "versions": copy.deepcopy(package_versions()),
            "platform": dict(platform_info()),
        }
        self._metadata.update(user_metadata)
        try:
            (self._path / schema.LOG_PARTS_DIR).mkdir(exist_ok=True)
            self._write_events()  # before metadata.json, which makes the directory a run
            self._write_metadata()
        except OSError as exc:
            raise RunDirectoryError(
                f"run directory {str(self._path)!r}: cannot write the initial files: "
                f"{exc.strerror or exc}") from exc
        global _ATEXIT_REGISTERED
        if not _ATEXIT_REGISTERED:
            atexit.register(_close_open_writers_at_exit)
            _ATEXIT_REGISTERED = True
        _OPEN_WRITERS[id(self)] = self

    # ------------------------------------------------------------------ properties

    @property
    def path(self) -> Path:
        """The run directory (absolute)."""
        return self._path

    @property
    def columns(self) -> dict[str, str] | None:
        """Column name -> dtype ("float64"/"string"), or None before the first row."""
        return dict(zip(self._names, self._dtypes)) if self._names else None

    @property
    def n_ticks(self) -> int:
        """Rows appended so far (written or buffered)."""
        return self._buffer.flushed_rows + self._buffer.n_rows

    @property
    def n_events(self) -> int:
        """Events recorded so far."""
        return len(self._events)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has finished (or failed)."""
        return self._closed

    @property
    def status(self) -> str:
        """"running" until closed, then the final status."""
        return self._metadata["status"]

    @property
    def status_reason(self) -> str:
        """"" until closed, then the final status's reason."""
        return str(self._metadata.get("status_reason") or "")

    def __repr__(self) -> str:
        return (f"RunWriter({str(self._path)!r}, status={self.status!r}, n_ticks={self.n_ticks}, "
                f"n_events={self.n_events})")

    # ------------------------------------------------------------------ columns

    def _set_columns(self, column_types: Mapping[str, str]) -> None:
        self._names = tuple(column_types)
        self._dtypes = tuple(column_types.values())
        self._arrow_schema = pa.schema([
            pa.field(name, _ARROW_TYPES[dtype],
                     metadata={"unit": unit} if (unit := schema.unit_of(name)) else None)
            for name, dtype in column_types.items()])
        # A buffered row is the tuple of its float values, or (floats, strings) when the run
        # has string columns: floats then become one 2-D numpy conversion at flush.
        self._float_names = tuple(n for n, d in zip(self._names, self._dtypes) if d == _FLOAT)
        self._string_names = tuple(n for n, d in zip(self._names, self._dtypes) if d == _STRING)
        float_get = _tuple_getter(self._float_names)
        if self._string_names:
            string_get = _tuple_getter(self._string_names)
            self._getter = lambda row: (float_get(row), string_get(row))
        else:
            self._getter = float_get
        self._column_set = frozenset(self._names)
        self._time_index = self._names.index(schema.TIME) if schema.TIME in self._names else None

    def _columns_metadata(self) -> dict[str, Any] | None:
        if not self._names:
            return None
        return {name: {"dtype": dtype, "unit": schema.unit_of(name)}
                for name, dtype in zip(self._names, self._dtypes)}

    def _key_error(self, keys: Any) -> LogSchemaError:
        given = set(keys)
        missing = [c for c in self._names if c not in given]
        extra = sorted(str(k) for k in given - self._column_set)
        parts = []
        if missing:
            parts.append(f"missing columns {missing[:10]}{' ...' if len(missing) > 10 else ''}")
        if extra:
            parts.append(f"unknown columns {extra[:10]}{' ...' if len(extra) > 10 else ''}")
        return LogSchemaError(
            f"row {self.n_ticks} does not match the run's {len(self._names)} columns: "
            f"{'; '.join(parts)}; the columns are fixed by the first row or by columns=")

    def _check_open(self, what: str) -> None:
        if self._closed:
            raise RunClosedError(f"RunWriter.{what}: the run {str(self._path)!r} is already closed "
                                 f"(status {self.status!r})")

    # ------------------------------------------------------------------ appending

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one tick. ``row`` maps every column to a number (float64 columns; None =
        NaN) or a str (string columns, e.g. ``contact.left``: "stick"/"slip"/"none").

        The first row fixes the columns unless ``columns=`` was given. Values are checked
        when the buffer is flushed; a bad value raises :class:`LogSchemaError` naming the
        column, the tick and the value, and only the bad rows are dropped.
        """
        getter = self._getter
        if getter is None:
            self._check_open("append")
            if not isinstance(row, Mapping) or not row:
                raise LogSchemaError(f"append: row must be a non-empty dict column -> value, got "
                                     f"{row!r:.80} ({type(row).__name__})")
            self._set_columns(_normalise_columns(
                {name: _infer_dtype(name, value) for name, value in row.items()}))
            self._after_columns_fixed()
            getter = self._getter
        elif self._closed:
            self._check_open("append")
        if len(row) != len(self._names):
            if not isinstance(row, Mapping):
                raise LogSchemaError(f"append: row must be a dict column -> value, got "
                                     f"{type(row).__name__}")
            raise self._key_error(row.keys())
        try:
            values = getter(row)
        except KeyError:
            raise self._key_error(row.keys()) from None
        except TypeError:
            raise LogSchemaError(f"append: row must be a dict column -> value, got {type(row).__name__}") from None
        buffer = self._buffer
        buffer.rows.append(values)
        if len(buffer.rows) + buffer.batch_rows >= self._flush_every or _time.monotonic() >= self._next_flush:
            self.flush()

    def append_many(self, columns: Mapping[str, Any]) -> None:
        """Append a block of ticks given column-wise: ``columns`` (a dict or a pandas
        DataFrame) maps every column to a 1-D array-like (all the same length) of numbers
        (float64 columns) or str/None (string columns). Faster than :meth:`append` for data
        already in arrays.

        The first block with rows fixes the columns unless ``columns=`` was given to the writer.
        The block is validated at once; on error nothing of it is kept.

        A block of zero rows appends nothing (a streaming producer may have nothing new):

        * an empty mapping ``{}`` (or a DataFrame without columns) is a no-op, whether or not the
          columns are fixed;
        * columns that are all of length 0 are checked against the run's columns when those are
          fixed (wrong names still raise :class:`LogSchemaError`) and then append nothing; before
          the columns are fixed they do not fix them (there is no value to take a dtype from).
        """
        self._check_open("append_many")
        if not isinstance(columns, Mapping) and hasattr(columns, "columns") and hasattr(columns, "items"):
            columns = dict(columns.items())  # a pandas DataFrame
        if not isinstance(columns, Mapping):
            raise LogSchemaError(f"append_many: columns must be a dict name -> array (or a pandas "
                                 f"DataFrame), got {type(columns).__name__} {columns!r}")
        if not columns:
            return  # zero rows: nothing to append (documented no-op)
        if self._getter is None:
            if all(hasattr(v, "__len__") and not isinstance(v, (str, bytes)) and len(v) == 0
                   for v in columns.values()):
                return  # zero rows and no columns yet: nothing to infer the dtypes from
            inferred = {}
            for name, values in columns.items():
                first = next(iter(values), None) if hasattr(values, "__iter__") else None
                inferred[name] = _infer_dtype(str(name), first)
            self._set_columns(_normalise_columns(inferred))
            self._after_columns_fixed()
        if len(columns) != len(self._names) or set(columns) != self._column_set:
            raise self._key_error(columns.keys())
        length = None
        arrays = []
        for name, dtype in zip(self._names, self._dtypes):
            values = columns[name]
            if dtype == _FLOAT:
                try:
                    array = np.asarray(values)
                except (ValueError, TypeError):
                    array = np.asarray(values, dtype=object)
                if array.ndim != 1:
                    raise LogSchemaError(f"append_many: column {name!r} must be 1-D, got shape {array.shape}")
                if array.dtype.kind in "fiub":
                    array = array.astype(np.float64, copy=False)
                else:
                    listed = list(array)
                    array, bad = _float_column(name, listed)
                    if bad:
                        raise LogSchemaError(_bad_float_message(
                            name, listed[bad[0]], f"at index {bad[0]} of the block"))
                arrow = pa.array(array, type=pa.float64())
            else:
                listed = values.tolist() if isinstance(values, np.ndarray) else list(values)
                listed = [None if (isinstance(v, float) and math.isnan(v)) else v for v in listed] \
                    if any(isinstance(v, float) for v in listed) else listed
                arrow, bad = _string_column(name, listed)
                if bad:
                    raise LogSchemaError(_bad_string_message(
                        name, listed[bad[0]], f"at index {bad[0]} of the block"))
            if length is None:
                length = len(arrow)
            elif len(arrow) != length:
                raise LogSchemaError(
                    f"append_many: column {name!r} has {len(arrow)} values, but column "
                    f"{self._names[0]!r} has {length}; all columns must have the same length")
            arrays.append(arrow)
        if not length:
            return
        batch = pa.RecordBatch.from_arrays(arrays, schema=self._arrow_schema)
        buffer = self._buffer
        self._rows_to_batch(buffer)
        buffer.batches, buffer.batch_rows = buffer.batches + [batch], buffer.batch_rows + length
        if buffer.n_rows >= self._flush_every or _time.monotonic() >= self._next_flush:
            self.flush()

    def _after_columns_fixed(self) -> None:
        self._metadata["columns"] = self._columns_metadata()

    def _rows_to_batch(self, buffer: _Buffer) -> None:
        """Validate and convert the buffered row tuples into one record batch (in place)."""
        rows = buffer.rows
        if not rows:
            return
        n = len(rows)
        first_tick = buffer.flushed_rows + buffer.batch_rows
        if self._string_names:
            float_rows = [r[0] for r in rows]
            string_rows = [r[1] for r in rows]
        else:
            float_rows, string_rows = rows, []
        arrays: dict[str, pa.Array] = {}
        bad_rows: dict[int, str] = {}
        if self._float_names:
            try:
                block = np.array(float_rows)
                fast = block.ndim == 2 and block.dtype.kind in "fiub"
            except (ValueError, TypeError):
                fast = False
            if fast:
                block = np.ascontiguousarray(block.T, dtype=np.float64)
                for j, name in enumerate(self._float_names):
                    arrays[name] = pa.array(block[j], type=pa.float64())
            else:
                for name, values in zip(self._float_names, zip(*float_rows)):
                    array, bad = _float_column(name, values)
                    for i in bad:
                        bad_rows.setdefault(i, _bad_float_message(
                            name, values[i], f"at tick {first_tick + i}"))
                    arrays[name] = pa.array(array, type=pa.float64())
        for name, values in zip(self._string_names, zip(*string_rows)):
            array, bad = _string_column(name, values)
            for i in bad:
                bad_rows.setdefault(i, _bad_string_message(name, values[i], f"at tick {first_tick + i}"))
            arrays[name] = array
        if bad_rows:
            # Drop only the bad rows, keep the rest buffered, and report the first problem.
            buffer.rows = [row for i, row in enumerate(rows) if i not in bad_rows]
            first = min(bad_rows)
            raise LogSchemaError(
                f"{bad_rows[first]}; {len(bad_rows)} row(s) with bad values were dropped")
        batch = pa.RecordBatch.from_arrays([arrays[name] for name in self._names],
                                           schema=self._arrow_schema)
        # no calls between these stores: an interrupt cannot split them
        buffer.rows, buffer.batches, buffer.batch_rows = [], buffer.batches + [batch], buffer.batch_rows + n

    # ------------------------------------------------------------------ events

    def event(self, time: float, event: str, side: str = "", **state: float) -> None:
        """Record a gait event at simulation time ``time`` (s).

        ``event`` is "touchdown", "takeoff", "apex" or any other non-empty str; ``side`` is
        "left", "right" or "" (not tied to a leg). ``state`` are float columns with the state
        at the event, by the log's names and units (e.g. ``com_x=..., com_z=..., com_vx=...,
        com_vz=...``); an event without some state column gets NaN there.
        """
        self._check_open("event")
        try:
            time_value = float(time)
        except (TypeError, ValueError):
            raise LogSchemaError(f"event: time must be a finite number (s), got {time!r}") from None
        if not math.isfinite(time_value):
            raise LogSchemaError(f"event: time must be a finite number (s), got {time!r}")
        if not isinstance(event, str) or not event:
            raise LogSchemaError(f"event: event must be a non-empty str such as "
                                 f"{schema.EVENT_TYPES}, got {event!r}")
        side = "" if side is None else side
        if side not in schema.EVENT_SIDES:
            raise LogSchemaError(f"event: side must be one of {schema.EVENT_SIDES}, got {side!r}")
        values: dict[str, float] = {}
        for key, value in state.items():
            if value is None:
                values[key] = math.nan
            elif _scalar_ok_float(value):
                values[key] = float(value)
            else:
                raise LogSchemaError(
                    f"event: state {key!r} got {value!r} of type {type(value).__name__}; "
                    "allowed: a real number or None (state columns are float64)")
            self._event_keys.setdefault(key, None)
        self._events.append((time_value, event, side, values))
        self._events_dirty = True

    def _events_table(self) -> pa.Table:
        events = self._events
        data: dict[str, pa.Array] = {
            schema.EVENT_TIME: pa.array([e[0] for e in events], type=pa.float64()),
            schema.EVENT_NAME: pa.array([e[1] for e in events], type=pa.string()),
            schema.EVENT_SIDE: pa.array([e[2] for e in events], type=pa.string()),
        }
        for key in self._event_keys:
            data[key] = pa.array([e[3].get(key, math.nan) for e in events], type=pa.float64())
        return pa.table(data)

    def _write_events(self) -> None:
        _atomic_write_table(self._path / schema.EVENTS_FILE, self._events_table(), self._compression)
        self._events_dirty = False
        self._events_written = len(self._events)

    # ------------------------------------------------------------------ flushing

    def set_status(self, status: str, reason: str = "") -> None:
        """Set the status the run will be closed with by a clean exit of the ``with`` block
        (or by ``close()`` without a status): "completed", "failing", "fell", "diverged",
        "interrupted", "terminated" or "error"; ``reason`` is free text (e.g. "torso pitch
        1.2 rad > 1.0 rad at t = 3.41 s")."""
        self._check_open("set_status")
        self._status, self._status_reason = _check_status(status, reason)

    def _write_metadata(self) -> None:
        text = json.dumps(self._metadata, indent=2, allow_nan=False, ensure_ascii=False)
        _atomic_write_bytes(self._path / schema.METADATA_FILE, text.encode("utf-8") + b"\n")

    def flush(self) -> None:
        """Write the buffered rows as one Parquet part file, rewrite events.parquet if new
        events came, and update metadata.json (n_ticks, sim_time_s, last_flush_utc).
        Called automatically every ``flush_every`` rows / ``flush_interval_s`` seconds."""
        self._check_open("flush")
        self._flush()

    def _flush(self) -> None:
        if self._flush_interval is not None:
            self._next_flush = _time.monotonic() + self._flush_interval
        buffer = self._buffer
        wrote_rows = False
        if buffer.rows or buffer.batches:
            self._rows_to_batch(buffer)  # may raise LogSchemaError (bad rows dropped)
            if buffer.batches:
                table = pa.Table.from_batches(buffer.batches, schema=self._arrow_schema)
                parts = self._path / schema.LOG_PARTS_DIR
                _atomic_write_table(parts / schema.part_file_name(buffer.part_index),
                                    table, self._compression)
                if self._time_index is not None and table.num_rows:
                    times = table.column(self._time_index)
                    if self._first_time is None:
                        self._first_time = float(times[0].as_py())
                    self._last_time = float(times[-1].as_py())
                # one attribute store: an interrupt before it rewrites the same part next time
                self._buffer = _Buffer(buffer.part_index + 1, buffer.flushed_rows + table.num_rows)
                wrote_rows = True
        if self._events_dirty:
            self._write_events()
        if wrote_rows or self._metadata["n_events"] != len(self._events):
            self._update_progress()
            self._metadata["last_flush_utc"] = _utc_now()
            self._write_metadata()

    def _update_progress(self) -> None:
        self._metadata["n_ticks"] = self._buffer.flushed_rows
        self._metadata["n_events"] = self._events_written
        if self._first_time is not None and self._last_time is not None:
            duration = self._last_time - self._first_time
            # rounded to 1 ns: a difference of sums of 1 ms steps is 19.998999999998738, not 19.999
            self._metadata["sim_time_s"] = round(duration, 9) if math.isfinite(duration) else None
        self._metadata["wall_time_s"] = _time.monotonic() - self._t0_wall

    # ------------------------------------------------------------------ closing

    def close(self, status: str | None = None, reason: str | None = None) -> None:
        """Finish the run: flush, merge the parts into ``log.parquet``, write the final
        ``metadata.json`` (status, status_reason, wall_time_s, sim_time_s, n_ticks, ...).

        ``status`` is one of "completed", "failing", "fell", "diverged", "interrupted",
        "terminated", "error";
        None uses the status given to :meth:`set_status`, or "completed". ``reason`` is free
        text (None: the one given to set_status, or ""). Closing twice does nothing.

        A ``completed`` run whose metadata names a gait criterion (its ``controller`` is one of
        :data:`atrias_pin.logs.gait.GAIT_CRITERIA`, or ``gait_criterion`` gives the thresholds)
        is judged on its last seconds (:func:`atrias_pin.logs.gait.gait_check`) and closed
        ``failing`` if the criterion fails (the failed checks prefixed to the reason); the
        verdict is stored as metadata ``gait_check``. :attr:`status` / :attr:`status_reason`
        give what the run was closed with.
        """
        if self._closed:
            return
        if status is None:
            status = self._status or schema.STATUS_COMPLETED
            if reason is None:
                reason = self._status_reason if self._status else ""
        status, reason = _check_status(status, "" if reason is None else reason)
        self._close(status, reason, raise_schema_errors=True)

    def _close(self, status: str, reason: str, *, raise_schema_errors: bool) -> None:
        if self._closed:
            return
        schema_error: LogSchemaError | None = None
        try:
            try:
                self._flush()
            except LogSchemaError as exc:  # bad rows were dropped: write the good ones
                schema_error = exc
                reason = (reason + "; " if reason else "") + f"rows dropped: {exc}"
                self._flush()
            self._write_events()
            self._merge_parts()
            if status == schema.STATUS_COMPLETED:
                status, reason = self._judge_gait(status, reason)
        except BaseException as exc:
            # The parts (readable) stay on disk; record why the close failed.
            failed = (schema.STATUS_INTERRUPTED if isinstance(exc, KeyboardInterrupt)
                      else schema.STATUS_ERROR)
            self._finish_metadata(failed,
                                  f"{reason + '; ' if reason else ''}closing the run failed: "
                                  f"{type(exc).__name__}: {exc} (status was {status!r}); "
                                  f"the log is in {schema.LOG_PARTS_DIR}/", merged=False)
            raise
        self._finish_metadata(status, reason, merged=True)
        shutil.rmtree(self._path / schema.LOG_PARTS_DIR, ignore_errors=True)
        if schema_error is not None and raise_schema_errors:
            raise schema_error

    def _judge_gait(self, status: str, reason: str) -> tuple[str, str]:
        """``completed`` -> ``failing`` when the run's gait criterion (:func:`gait.criterion_for`
        its metadata) fails on the merged log; the verdict goes to metadata ``gait_check``."""
        from . import gait  # noqa: PLC0415 - gait imports metrics, which is heavier than the writer

        try:
            criterion = gait.criterion_for(self._metadata)
        except (LogArgumentError, LogTypeError) as exc:
            self._metadata["gait_check"] = {"judged": False, "why": str(exc)}
            return status, reason
        if criterion is None:
            return status, reason
        names = self._names or []
        if any(c not in names for c in gait.GAIT_COLUMNS):
            self._metadata["gait_check"] = {
                "judged": False, "criterion": criterion.to_dict(),
                "why": f"the log lacks some of the columns {list(gait.GAIT_COLUMNS)}"}
            return status, reason
        wanted = [c for c in names if c in gait.GAIT_COLUMNS or c.startswith(
            (schema.TERRAIN_HEIGHT_PREFIX, schema.CONTACT_PREFIX))]
        log = pq.read_table(self._path / schema.LOG_FILE, columns=wanted).to_pandas()
        span = float(log[schema.TIME].iloc[-1] - log[schema.TIME].iloc[0]) if len(log) else 0.0
        if span < criterion.window:  # too short to tell a gait (e.g. a 0.2 s smoke test)
            self._metadata["gait_check"] = {
                "judged": False, "criterion": criterion.to_dict(),
                "why": f"the log spans {span:.3f} s, less than the criterion's window "
                       f"({criterion.window:g} s)"}
            return status, reason
        verdict = gait.gait_check(log, self._events_table().to_pandas(), criterion)
        self._metadata["gait_check"] = {
            "judged": True, "passed": verdict.passed, "criterion": criterion.to_dict(),
            "window_s": [verdict.start, verdict.end], "n_apexes": verdict.n_apexes,
            "min_apex_above_ground_m": _finite_or_none(verdict.min_apex_above_ground),
            "max_abs_pitch_rad": _finite_or_none(verdict.max_abs_pitch),
            "progress_m": _finite_or_none(verdict.progress)}
        if verdict.passed:
            return status, reason
        return schema.STATUS_FAILING, verdict.reason + (f"; {reason}" if reason else "")

    def _finish_metadata(self, status: str, reason: str, *, merged: bool) -> None:
        self._closed = True
        _OPEN_WRITERS.pop(id(self), None)
        self._update_progress()
        self._metadata.update(
            status=status, status_reason=reason, finished_utc=_utc_now(),
            n_events=len(self._events), columns=self._columns_metadata(),
            wall_time_s=_time.monotonic() - self._t0_wall,
        )
        if not merged:
            self._metadata["n_events"] = self._events_written
        try:
            self._write_metadata()
        except OSError:
            if merged:
                raise

    def _merge_parts(self) -> None:
        parts_dir = self._path / schema.LOG_PARTS_DIR
        parts = sorted(
            (index, entry) for entry in parts_dir.iterdir()
            if (index := schema.part_index(entry.name)) is not None
        ) if parts_dir.is_dir() else []
        target = self._path / schema.LOG_FILE
        tmp = target.with_name(f".{target.name}.tmp")
        arrow_schema = self._arrow_schema if self._arrow_schema is not None else pa.schema([])
        pending: list[pa.Table] = []
        pending_rows = 0
        with pq.ParquetWriter(tmp, arrow_schema,
                              **_parquet_options(arrow_schema, self._compression)) as writer:
            for _, part in parts:
                table = pq.read_table(part, schema=arrow_schema)
                pending.append(table)
                pending_rows += table.num_rows
                if pending_rows >= _MERGE_ROW_GROUP:
                    writer.write_table(pa.concat_tables(pending), row_group_size=_MERGE_ROW_GROUP)
                    pending, pending_rows = [], 0
            if pending:
                writer.write_table(pa.concat_tables(pending), row_group_size=_MERGE_ROW_GROUP)
            elif not parts:
                writer.write_table(arrow_schema.empty_table())
        os.replace(tmp, target)

    # ------------------------------------------------------------------ context manager

    def __enter__(self) -> "RunWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self._closed:
            return False
        if exc_type is None:
            self.close()
            return False
        if issubclass(exc_type, (KeyboardInterrupt, SystemExit, GeneratorExit)) or not issubclass(exc_type, Exception):
            status, reason = schema.STATUS_INTERRUPTED, _exception_text(exc_type, exc, tb)
        else:
            status, reason = schema.STATUS_ERROR, _exception_text(exc_type, exc, tb)
        try:
            self._close(status, reason, raise_schema_errors=False)
        except Exception as close_exc:  # keep the original exception; note the close failure
            if exc is not None and hasattr(exc, "add_note"):
                exc.add_note(f"RunWriter.close({status!r}) for {str(self._path)!r} also failed: "
                             f"{type(close_exc).__name__}: {close_exc}")
        return False


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _check_status(status: Any, reason: Any) -> tuple[str, str]:
    if status not in schema.FINAL_STATUSES:
        raise LogArgumentError(f"status must be one of {schema.FINAL_STATUSES}, got {status!r}")
    if not isinstance(reason, str):
        raise LogTypeError(f"reason must be a str, got {type(reason).__name__}")
    return status, reason


def _exception_text(exc_type, exc, tb) -> str:
    text = f"{exc_type.__name__}: {exc}" if str(exc) else exc_type.__name__
    frames = traceback.extract_tb(tb) if tb is not None else []
    if frames:
        last = frames[-1]
        text += f" (at {last.filename}:{last.lineno} in {last.name})"
    return text
