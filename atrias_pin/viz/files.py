"""Writing output files (HTML, PNG) safely: checked paths, atomic replacement."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import OutputPathError, check_path

__all__ = ["check_output_path", "write_atomic"]


def check_output_path(path: str | os.PathLike, what: str = "output") -> Path:
    """Check that a file can be created at ``path`` (its directory exists and is writable, the path
    is not a directory); returns it as a Path, else raises :class:`OutputPathError`."""
    p = Path(os.fspath(check_path(what, path))).expanduser()
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise OutputPathError(f"{what} {str(p)!r} is a directory; give a file name")
    for ancestor in [parent, *parent.parents]:
        if ancestor.exists():
            if not ancestor.is_dir():
                raise OutputPathError(f"{what} {str(p)!r} cannot be written: {str(ancestor)!r} is a "
                                      "file, not a directory")
            break
    if not parent.is_dir():
        raise OutputPathError(f"{what} {str(p)!r} cannot be written: directory {str(parent)!r} "
                              "does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what} {str(p)!r} cannot be written: directory {str(parent)!r} is "
                              "not writable")
    return p


def write_atomic(path: str | os.PathLike, data: bytes, what: str = "output") -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename (no half-written file)."""
    p = check_output_path(path, what)
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + p.name + ".", suffix=".tmp", dir=p.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.chmod(tmp, 0o644)
            os.replace(tmp, p)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    except OSError as exc:
        raise OutputPathError(f"{what} {str(p)!r} cannot be written: {exc.strerror or exc}") from None
    return p
