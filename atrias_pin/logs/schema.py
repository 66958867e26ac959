"""Names of the run directory's files and of the gait log's columns.

This module is the single place where the gait-log vocabulary is spelled. Writers (the
simulator), readers (viewer, plots, metrics) and docs/run_directory.md use these names.

Column names (one column per signal, SI units, angles in radians)::

    time                      s      simulation time of the tick
    com_x, com_z              m      centre of mass, world frame (x forward, z up)
    com_vx, com_vz            m/s    centre-of-mass velocity, world frame
    torso_pitch               rad    trunk pitch
    q.<joint>                 rad    joint position, <joint> is the URDF joint name
    v.<joint>                 rad/s  joint velocity
    tau.<actuator>            N*m    actuator torque
    grf.<side>.x, grf.<side>.z  N    ground reaction force on the <side> foot, world frame
    contact.<side>            -      contact state: "stick", "slip" or "none" (string column)
    terrain_height.<side>     m      terrain height (world z) below the <side> foot (NaN if unknown)
    ctrl.<name>               -      controller signal, free name, unit chosen by the controller

``<side>`` is ``"left"`` or ``"right"``. Every number is stored as float64; ``contact.*``
columns are strings.
"""

from __future__ import annotations

import re
from typing import NamedTuple

from .errors import LogArgumentError

__all__ = [
    # files
    "FORMAT_NAME", "FORMAT_VERSION", "METADATA_FILE", "LOG_FILE", "LOG_PARTS_DIR",
    "EVENTS_FILE", "PART_PREFIX", "PART_SUFFIX", "part_file_name", "part_index",
    # columns
    "TIME", "COM_X", "COM_Z", "COM_VX", "COM_VZ", "TORSO_PITCH",
    "Q_PREFIX", "V_PREFIX", "TAU_PREFIX", "GRF_PREFIX", "CONTACT_PREFIX",
    "TERRAIN_HEIGHT_PREFIX", "CTRL_PREFIX",
    "q", "v", "tau", "grf", "contact", "terrain_height", "ctrl",
    "ColumnName", "parse_column", "unit_of", "default_dtype", "DTYPES",
    # values
    "SIDES", "EVENT_SIDES", "GRF_AXES", "CONTACT_STICK", "CONTACT_SLIP", "CONTACT_NONE",
    "CONTACT_STATES", "TOUCHDOWN", "TAKEOFF", "APEX", "EVENT_TYPES",
    "EVENT_TIME", "EVENT_NAME", "EVENT_SIDE", "EVENT_BASE_COLUMNS",
    "STATUS_RUNNING", "STATUS_COMPLETED", "STATUS_FAILING", "STATUS_FELL", "STATUS_DIVERGED",
    "STATUS_INTERRUPTED", "STATUS_TERMINATED", "STATUS_ERROR", "FINAL_STATUSES",
]

# --------------------------------------------------------------------------- files

#: Value of ``metadata.json["format"]``; marks a directory as an atrias-pin run.
FORMAT_NAME = "atrias-pin-run"
#: Version of the run directory layout described in docs/run_directory.md.
FORMAT_VERSION = 1

METADATA_FILE = "metadata.json"
#: The merged per-tick log, written when the run is closed.
LOG_FILE = "log.parquet"
#: Directory of per-flush Parquet part files; exists while the run is open (and after a kill).
LOG_PARTS_DIR = "log.parquet.parts"
EVENTS_FILE = "events.parquet"

PART_PREFIX = "part-"
PART_SUFFIX = ".parquet"
_PART_RE = re.compile(r"^part-(\d{8})\.parquet$")


def part_file_name(index: int) -> str:
    """File name of the ``index``-th log part (``part-00000042.parquet``).

    The zero padding keeps lexicographic order equal to write order, which is the order
    pyarrow (and so ``pandas.read_parquet`` on the directory) reads them in.
    """
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < 10**8:
        raise LogArgumentError(f"part index must be an int in [0, 1e8), got {index!r}")
    return f"{PART_PREFIX}{index:08d}{PART_SUFFIX}"


def part_index(name: str) -> int | None:
    """Index of a log part file name, or None if ``name`` is not a part file name."""
    match = _PART_RE.match(name)
    return int(match.group(1)) if match else None


# --------------------------------------------------------------------------- columns

TIME = "time"
COM_X = "com_x"
COM_Z = "com_z"
COM_VX = "com_vx"
COM_VZ = "com_vz"
TORSO_PITCH = "torso_pitch"

Q_PREFIX = "q."
V_PREFIX = "v."
TAU_PREFIX = "tau."
GRF_PREFIX = "grf."
CONTACT_PREFIX = "contact."
TERRAIN_HEIGHT_PREFIX = "terrain_height."
CTRL_PREFIX = "ctrl."

SIDES = ("left", "right")
#: Allowed values of the events table's ``side`` column ("" = not tied to a leg).
EVENT_SIDES = ("left", "right", "")
GRF_AXES = ("x", "z")

CONTACT_STICK = "stick"
CONTACT_SLIP = "slip"
CONTACT_NONE = "none"
CONTACT_STATES = (CONTACT_STICK, CONTACT_SLIP, CONTACT_NONE)

#: The dtypes a log column can have.
DTYPES = ("float64", "string")

_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-]*$")
_CTRL_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-.]*$")


def _check_part(kind: str, value: str, pattern: re.Pattern = _NAME_RE) -> str:
    if not isinstance(value, str) or not pattern.match(value):
        raise LogArgumentError(
                               f"{kind} must be a non-empty name of letters, digits, '_' or '-' "
                               f"(ctrl names may also contain '.'), got {value!r}"
        )
    return value


def _check_side(side: str) -> str:
    if side not in SIDES:
        raise LogArgumentError(f"side must be one of {SIDES}, got {side!r}")
    return side


def q(joint: str) -> str:
    """Column of a joint position (rad): ``q.<joint>``, ``joint`` the URDF joint name."""
    return Q_PREFIX + _check_part("joint", joint)


def v(joint: str) -> str:
    """Column of a joint velocity (rad/s): ``v.<joint>``."""
    return V_PREFIX + _check_part("joint", joint)


def tau(actuator: str) -> str:
    """Column of an actuator torque (N*m): ``tau.<actuator>``."""
    return TAU_PREFIX + _check_part("actuator", actuator)


def grf(side: str, axis: str) -> str:
    """Column of a ground reaction force component (N, world frame): ``grf.<side>.<axis>``.

    ``side`` is "left" or "right", ``axis`` is "x" (forward) or "z" (up).
    """
    _check_side(side)
    if axis not in GRF_AXES:
        raise LogArgumentError(f"axis must be one of {GRF_AXES}, got {axis!r}")
    return f"{GRF_PREFIX}{side}.{axis}"


def contact(side: str) -> str:
    """Column of a foot's contact state (string "stick"/"slip"/"none"): ``contact.<side>``."""
    return CONTACT_PREFIX + _check_side(side)


def terrain_height(side: str) -> str:
    """Column of the terrain height (m, world z) below a foot: ``terrain_height.<side>``."""
    return TERRAIN_HEIGHT_PREFIX + _check_side(side)


def ctrl(name: str) -> str:
    """Column of a controller signal: ``ctrl.<name>`` (``name`` may contain dots)."""
    return CTRL_PREFIX + _check_part("controller signal name", name, _CTRL_RE)


class ColumnName(NamedTuple):
    """A parsed column name: ``quantity`` ("time", "com_z", "q", "grf", "ctrl", ...,
    or "other" for a name outside the convention) and the remaining dotted ``parts``."""

    quantity: str
    parts: tuple[str, ...]


_SCALARS = {TIME, COM_X, COM_Z, COM_VX, COM_VZ, TORSO_PITCH}
#: Per-actuator signals of the simulator's actuator models (``<quantity>.<actuator>``).
ACTUATOR_QUANTITIES = {"current": "A", "voltage": "V", "motor_torque": "N*m", "spring_torque": "N*m",
                       "motor_angle": "rad", "motor_speed": "rad/s"}
_PREFIXES = {
    Q_PREFIX: "q", V_PREFIX: "v", TAU_PREFIX: "tau", GRF_PREFIX: "grf",
    CONTACT_PREFIX: "contact", TERRAIN_HEIGHT_PREFIX: "terrain_height", CTRL_PREFIX: "ctrl",
    **{f"{q}.": q for q in ACTUATOR_QUANTITIES}, "energy.": "energy",
}
_UNITS = {
    TIME: "s", COM_X: "m", COM_Z: "m", COM_VX: "m/s", COM_VZ: "m/s", TORSO_PITCH: "rad",
    "q": "rad", "v": "rad/s", "tau": "N*m", "grf": "N", "contact": "", "terrain_height": "m",
    "energy": "J", **ACTUATOR_QUANTITIES,
}


def parse_column(name: str) -> ColumnName:
    """Split a column name into its quantity and parts.

    ``parse_column("grf.left.z") == ColumnName("grf", ("left", "z"))``;
    ``parse_column("com_z") == ColumnName("com_z", ())``; an unknown name gives
    ``ColumnName("other", (name,))``.
    """
    if name in _SCALARS:
        return ColumnName(name, ())
    for prefix, quantity in _PREFIXES.items():
        if name.startswith(prefix) and len(name) > len(prefix):
            rest = name[len(prefix):]
            parts = (rest,) if quantity == "ctrl" else tuple(rest.split("."))
            return ColumnName(quantity, parts)
    return ColumnName("other", (name,))


def unit_of(name: str) -> str | None:
    """SI unit of a column following the convention ("m", "rad/s", "N*m", ... ; "" for
    dimensionless or string columns), or None when the convention does not fix it
    (``ctrl.*`` and names outside the convention)."""
    return _UNITS.get(parse_column(name).quantity)


def default_dtype(name: str) -> str:
    """Storage dtype the convention gives a column: "string" for ``contact.*``, else "float64"."""
    return "string" if parse_column(name).quantity == "contact" else "float64"


# --------------------------------------------------------------------------- events

TOUCHDOWN = "touchdown"
TAKEOFF = "takeoff"
APEX = "apex"
#: Event names with a defined meaning; other non-empty strings are allowed too.
EVENT_TYPES = (TOUCHDOWN, TAKEOFF, APEX)

EVENT_TIME = "time"
EVENT_NAME = "event"
EVENT_SIDE = "side"
EVENT_BASE_COLUMNS = (EVENT_TIME, EVENT_NAME, EVENT_SIDE)

# --------------------------------------------------------------------------- status

STATUS_RUNNING = "running"
STATUS_COMPLETED = "completed"
#: Reached its end time, but the last seconds fail the gait criterion (:mod:`atrias_pin.logs.gait`).
STATUS_FAILING = "failing"
STATUS_FELL = "fell"
STATUS_DIVERGED = "diverged"
STATUS_INTERRUPTED = "interrupted"
#: Stopped by SIGTERM (the simulator turns it into an interrupt while a run is in progress).
STATUS_TERMINATED = "terminated"
STATUS_ERROR = "error"
#: Statuses a run can be closed with. "running" is only ever written at the start.
FINAL_STATUSES = (STATUS_COMPLETED, STATUS_FAILING, STATUS_FELL, STATUS_DIVERGED, STATUS_INTERRUPTED, STATUS_TERMINATED,
                  STATUS_ERROR)
