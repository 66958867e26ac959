"""Locate robot files shipped by example-robot-data (used as extra fixtures for generic code).

The example-robot-data wheel ships only the robot files under its cmeel prefix
(``cmeel.prefix/share/example-robot-data/robots/...``) with no Python loader, so they are found through
the installed distribution's file list rather than a hard-coded path.
"""

from __future__ import annotations

import importlib.metadata as md
from pathlib import Path


def example_robot_file(filename: str) -> Path:
    """Absolute path of a file of example-robot-data whose name is ``filename`` (e.g.
    ``"double_pendulum.urdf"``). Raises ``FileNotFoundError`` naming what is available."""
    try:
        dist = md.distribution("example-robot-data")
    except md.PackageNotFoundError:
        raise FileNotFoundError("example-robot-data is not installed (pip install example-robot-data)")
    matches = [f for f in (dist.files or []) if f.name == filename]
    if not matches:
        urdfs = sorted({f.name for f in (dist.files or []) if f.name.endswith(".urdf")})
        raise FileNotFoundError(f"filename = {filename!r}: not in example-robot-data; URDFs: {urdfs}")
    return Path(dist.locate_file(matches[0])).resolve()


def example_robot_package_dir() -> Path:
    """The ``robots`` directory of example-robot-data (the package path for mesh lookups)."""
    return example_robot_file("double_pendulum.urdf").parents[2]
