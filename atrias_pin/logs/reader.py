"""Reading run directories: finished, failed, killed, or still being written."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from . import schema
from .errors import CorruptRunError, LogTypeError, RunDirectoryError

__all__ = ["RunDirectory", "read_run", "is_run_directory", "find_runs"]

_ARROW_TYPES = {"float64": pa.float64(), "string": pa.string()}


def _as_path(name: str, path: Any) -> Path:
    """``path`` (str or os.PathLike) as a Path, else :class:`LogTypeError` naming ``name``."""
    if not isinstance(path, (str, os.PathLike)) or not isinstance(os.fspath(path), str):
        raise LogTypeError(f"{name} = {path!r} ({type(path).__name__}): must be a run directory "
                           "path (str or pathlib.Path)")
    if not os.fspath(path):
        raise RunDirectoryError(f"{name} = {path!r}: must be a non-empty path")
    return Path(path)


def _load_metadata(path: Path) -> dict[str, Any]:
    """metadata.json of run directory ``path``; RunDirectoryError if it is not a run."""
    meta_path = path / schema.METADATA_FILE
    if not meta_path.is_file():
        raise RunDirectoryError(
            f"{str(path)!r} is not a run directory: it has no {schema.METADATA_FILE}")
    try:
        metadata = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise RunDirectoryError(
            f"{str(meta_path)!r} cannot be read as JSON: {exc}") from exc
    if not isinstance(metadata, dict) or metadata.get("format") != schema.FORMAT_NAME:
        found = metadata.get("format") if isinstance(metadata, dict) else type(metadata).__name__
        raise RunDirectoryError(
            f"{str(path)!r} is not a run directory: {schema.METADATA_FILE} has format "
            f"{found!r}, expected {schema.FORMAT_NAME!r}")
    return metadata


def is_run_directory(path: str | os.PathLike) -> bool:
    """True if ``path`` is a directory with an atrias-pin ``metadata.json`` (any status)."""
    try:
        _load_metadata(_as_path("path", path))
    except (RunDirectoryError, OSError):
        return False
    return True


def find_runs(root: str | os.PathLike) -> list[Path]:
    """Run directories at or below ``root``, sorted by path (does not look inside runs)."""
    root = _as_path("root", root)
    if not root.is_dir():
        raise RunDirectoryError(f"find_runs: root {str(root)!r} is not a directory")
    found: list[Path] = []
    for directory, subdirs, _files in os.walk(root):
        if is_run_directory(directory):
            found.append(Path(directory))
            subdirs.clear()
        else:
            subdirs.sort()
    return sorted(found)


class RunDirectory:
    """A run directory opened for reading.

    Attributes: ``path`` (Path), ``metadata`` (dict from metadata.json), ``status``
    ("running" while written or after a kill, else the final status), ``status_reason``,
    ``complete`` (True once the writer closed the run), ``log`` (per-tick pandas DataFrame,
    read on first access), ``events`` (DataFrame with ``time``, ``event``, ``side`` and
    state columns).

    The log is read from ``log.parquet`` when it exists (written atomically on close);
    otherwise from the part files in ``log.parquet.parts/`` (a killed or running writer),
    in write order; otherwise it is empty, with the columns recorded in the metadata, if the
    run has written no row yet. A run directory whose files contradict its metadata (a closed
    run without ``log.parquet``, fewer rows than ``n_ticks``, no ``events.parquet``) raises
    :class:`~atrias_pin.logs.CorruptRunError` when the log or the events are read.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        path = _as_path("path", path)
        if not path.exists():
            raise RunDirectoryError(f"run directory {str(path)!r} does not exist")
        if not path.is_dir():
            raise RunDirectoryError(
                f"{str(path)!r} is not a run directory: it is a file, not a directory")
        self.path = path
        self.metadata: dict[str, Any] = _load_metadata(path)
        self._log: pd.DataFrame | None = None
        self._events: pd.DataFrame | None = None

    # ------------------------------------------------------------------ status

    @property
    def status(self) -> str:
        """"running" (being written, or the writer was killed) or the final status:
        "completed", "fell", "diverged", "interrupted", "terminated", "error"."""
        return str(self.metadata.get("status", schema.STATUS_RUNNING))

    @property
    def status_reason(self) -> str:
        """Free text saying why the run ended with its status ("" if none)."""
        return str(self.metadata.get("status_reason") or "")

    @property
    def complete(self) -> bool:
        """True if the writer closed the run (any final status). False while it runs and
        after a hard kill: then the log holds the rows flushed before the kill."""
        return self.status in schema.FINAL_STATUSES

    @property
    def log_source(self) -> str | None:
        """Where :attr:`log` comes from: "log.parquet", "log.parquet.parts", or None."""
        if (self.path / schema.LOG_FILE).is_file():
            return schema.LOG_FILE
        if self._part_files():
            return schema.LOG_PARTS_DIR
        return None

    def __repr__(self) -> str:
        return f"RunDirectory({str(self.path)!r}, status={self.status!r}, complete={self.complete})"

    # ------------------------------------------------------------------ log

    def _part_files(self) -> list[Path]:
        parts_dir = self.path / schema.LOG_PARTS_DIR
        if not parts_dir.is_dir():
            return []
        indexed = [(index, entry) for entry in parts_dir.iterdir()
                   if (index := schema.part_index(entry.name)) is not None]
        return [entry for _, entry in sorted(indexed)]

    def _recorded_schema(self) -> pa.Schema:
        columns = self.metadata.get("columns") or {}
        return pa.schema([(name, _ARROW_TYPES.get((spec or {}).get("dtype"), pa.float64()))
                          for name, spec in columns.items()])

    def read_log(self, columns: list[str] | None = None) -> pd.DataFrame:
        """Read the per-tick log (or only ``columns``) as a DataFrame, one row per tick,
        with a RangeIndex; not cached (see :attr:`log`)."""
        if columns is not None:
            if isinstance(columns, (str, bytes)) or not hasattr(columns, "__iter__"):
                raise LogTypeError(f"columns = {columns!r}: must be None or a list of column names "
                                   "(e.g. ['time', 'com_z'])")
            columns = list(columns)
            bad = [c for c in columns if not isinstance(c, str)]
            if bad:
                raise LogTypeError(f"columns: {bad[0]!r} is not a column name (str)")
        merged = self.path / schema.LOG_FILE
        for attempt in range(2):
            try:
                if merged.is_file():
                    table = pq.read_table(merged, columns=columns)
                    self._check_rows(table.num_rows, schema.LOG_FILE)
                    return table.to_pandas()
                parts = self._part_files()
                if parts:
                    tables = [pq.read_table(part, columns=columns) for part in parts]
                    table = pa.concat_tables(tables)
                    self._check_rows(table.num_rows, schema.LOG_PARTS_DIR + "/")
                    return table.to_pandas()
                break
            except FileNotFoundError as exc:
                # A live writer closed the run between listing and reading the parts: the
                # merged log.parquet exists now; read again.
                if attempt or not merged.is_file():
                    raise RunDirectoryError(
                        f"run directory {str(self.path)!r}: cannot read the log: {exc}") from exc
            except (OSError, pa.ArrowException) as exc:
                raise RunDirectoryError(
                    f"run directory {str(self.path)!r}: cannot read the log: {exc}") from exc
        self._check_no_log()
        empty = self._recorded_schema().empty_table()
        if columns is not None:
            missing = [c for c in columns if c not in empty.column_names]
            if missing:
                raise RunDirectoryError(
                    f"run directory {str(self.path)!r}: the log has no columns {missing}; "
                    f"it has {empty.column_names}")
            empty = empty.select(columns)
        return empty.to_pandas()

    def _n_ticks(self) -> int:
        n = self.metadata.get("n_ticks")
        return n if isinstance(n, int) and not isinstance(n, bool) and n > 0 else 0

    def _check_rows(self, n_rows: int, source: str) -> None:
        """CorruptRunError if the log holds fewer rows than metadata.json's ``n_ticks`` (the
        writer counts only rows already on disk, so a whole log never has fewer)."""
        n_ticks = self._n_ticks()
        if n_rows < n_ticks:
            raise CorruptRunError(
                f"run directory {str(self.path)!r} is corrupted: {source} holds {n_rows} rows but "
                f"{schema.METADATA_FILE} says {n_ticks} ticks were written (status "
                f"{self.status!r}); a file of the log was removed or replaced")

    def _check_no_log(self) -> None:
        """Neither log.parquet nor parts: fine for a run that wrote no row yet, else
        CorruptRunError (a closed run always has log.parquet, or its parts if closing failed)."""
        n_ticks = self._n_ticks()
        closed_cleanly = self.complete and "closing the run failed" not in self.status_reason
        if n_ticks or closed_cleanly:
            raise CorruptRunError(
                f"run directory {str(self.path)!r} is corrupted: it has no {schema.LOG_FILE} "
                f"(and no {schema.LOG_PARTS_DIR}/), but {schema.METADATA_FILE} says status "
                f"{self.status!r} with {n_ticks} ticks written; the log was removed")

    @property
    def log(self) -> pd.DataFrame:
        """The per-tick log, one column per signal (read once, then cached)."""
        if self._log is None:
            self._log = self.read_log()
        return self._log

    @property
    def columns(self) -> list[str]:
        """Names of the log's columns (from the metadata, or the file schema)."""
        recorded = self.metadata.get("columns")
        if recorded:
            return list(recorded)
        merged = self.path / schema.LOG_FILE
        if merged.is_file():
            return list(pq.read_schema(merged).names)
        parts = self._part_files()
        return list(pq.read_schema(parts[0]).names) if parts else []

    # ------------------------------------------------------------------ events

    @property
    def events(self) -> pd.DataFrame:
        """The events table: ``time`` (s), ``event`` ("touchdown", "takeoff", "apex", ...),
        ``side`` ("left", "right", ""), then float state columns (NaN where not given)."""
        if self._events is None:
            path = self.path / schema.EVENTS_FILE
            if path.is_file():
                try:
                    self._events = pq.read_table(path).to_pandas()
                except (OSError, pa.ArrowException) as exc:
                    raise RunDirectoryError(f"{str(path)!r} cannot be read: {exc}") from exc
            else:
                # the writer writes events.parquet before metadata.json: a run never lacks it
                raise CorruptRunError(
                    f"run directory {str(self.path)!r} is corrupted: it has no "
                    f"{schema.EVENTS_FILE} (status {self.status!r}, "
                    f"{self.metadata.get('n_events', 0)} events recorded in "
                    f"{schema.METADATA_FILE}); the file was removed")
        return self._events


def read_run(path: str | os.PathLike) -> RunDirectory:
    """Open the run directory at ``path`` (see :class:`RunDirectory`).

    Raises RunDirectoryError if ``path`` does not exist, is not a directory, or has no
    (valid) metadata.json.
    """
    return RunDirectory(path)
