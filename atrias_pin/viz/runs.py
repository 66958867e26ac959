"""Opening run directories for viewing, with the viewer's error messages.

Uses :func:`atrias_pin.logs.read_run` (the project's reader). If :mod:`atrias_pin.logs` cannot be
imported, a small fallback reads the same files with pandas: ``metadata.json``, ``log.parquet``
(or the part files of ``log.parquet.parts/``) and ``events.parquet``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from .errors import NotARunError, RunNotFoundError, check_path

__all__ = ["ViewedRun", "open_run", "metadata_number", "find_in_metadata"]

METADATA_FILE = "metadata.json"
LOG_FILE = "log.parquet"
LOG_PARTS_DIR = "log.parquet.parts"
EVENTS_FILE = "events.parquet"
EVENT_COLUMNS = ("time", "event", "side")


@dataclass
class ViewedRun:
    """A run directory read for viewing: ``path``, ``metadata`` (dict), ``log`` (per-tick
    DataFrame: ``time`` in s, then one column per signal) and ``events`` (``time``, ``event``,
    ``side`` and state columns)."""

    path: Path
    metadata: dict[str, Any]
    log: pd.DataFrame
    events: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=list(EVENT_COLUMNS)))

    @property
    def status(self) -> str:
        """Run status from metadata.json ("completed", "fell", "running", ...; "" if absent)."""
        return str(self.metadata.get("status", ""))


def _check_directory(path: Path) -> None:
    if not path.exists():
        raise RunNotFoundError(f"run directory {str(path)!r} does not exist")
    if not path.is_dir():
        raise NotARunError(f"{str(path)!r} is not a run directory: it is a file, not a directory")
    if not (path / METADATA_FILE).is_file():
        raise NotARunError(f"{str(path)!r} is not a run directory: it has no {METADATA_FILE}")


def _fallback_read(path: Path) -> ViewedRun:
    try:
        metadata = json.loads((path / METADATA_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise NotARunError(f"{str(path / METADATA_FILE)!r} cannot be read as JSON: {exc}") from exc
    if not isinstance(metadata, dict):
        raise NotARunError(f"{str(path / METADATA_FILE)!r} holds a {type(metadata).__name__}, "
                           "expected a JSON object")
    try:
        if (path / LOG_FILE).is_file():
            log = pd.read_parquet(path / LOG_FILE)
        elif (path / LOG_PARTS_DIR).is_dir() and any((path / LOG_PARTS_DIR).glob("part-*.parquet")):
            parts = sorted((path / LOG_PARTS_DIR).glob("part-*.parquet"))
            log = pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)
        else:
            log = pd.DataFrame({"time": pd.Series(dtype=float)})
        events = (pd.read_parquet(path / EVENTS_FILE) if (path / EVENTS_FILE).is_file()
                  else pd.DataFrame(columns=list(EVENT_COLUMNS)))
    except (OSError, ValueError) as exc:
        raise NotARunError(f"run directory {str(path)!r}: cannot read its Parquet files: {exc}") from exc
    return ViewedRun(path, metadata, log, events)


def open_run(path: str | os.PathLike) -> ViewedRun:
    """Read the run directory at ``path``.

    Raises :class:`~atrias_pin.viz.errors.RunNotFoundError` if it does not exist and
    :class:`~atrias_pin.viz.errors.NotARunError` if it is not a run directory (no or invalid
    ``metadata.json``) or its files cannot be read.
    """
    path = Path(os.fspath(check_path("run_dir", path))).expanduser()
    _check_directory(path)
    try:
        from atrias_pin.logs import RunDirectoryError, read_run
    except ImportError:  # the logs layer is optional for viewing: same files, read with pandas
        return _fallback_read(path)
    try:
        run = read_run(path)
        return ViewedRun(path, dict(run.metadata), run.log, run.events)
    except RunDirectoryError as exc:
        raise NotARunError(str(exc)) from None


def find_in_metadata(metadata: Any, *keys: str) -> Any:
    """First value found for any of ``keys`` in a nested metadata mapping.

    A key is a dotted path (``"parameters.smm.mass"``) looked up from the top, or a bare name
    (``"sagittal_torque"``) searched at any depth (depth-first, in insertion order). Returns None
    if none is found.
    """
    for key in keys:
        if "." in key:
            node = metadata
            for part in key.split("."):
                if not isinstance(node, dict) or part not in node:
                    node = None
                    break
                node = node[part]
            if node is not None:
                return node
        else:
            found = _search(metadata, key)
            if found is not None:
                return found
    return None


def _search(node: Any, key: str) -> Any:
    if isinstance(node, dict):
        if key in node and node[key] is not None:
            return node[key]
        for value in node.values():
            found = _search(value, key)
            if found is not None:
                return found
    elif isinstance(node, list):
        for value in node:
            found = _search(value, key)
            if found is not None:
                return found
    return None


def metadata_number(metadata: Any, *keys: str) -> float | None:
    """:func:`find_in_metadata` as a finite float (strings like "1.5" are read; None if absent
    or not a finite number)."""
    value = find_in_metadata(metadata, *keys)
    if isinstance(value, bool) or value is None:
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None
