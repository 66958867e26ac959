"""Gaits as data: a spring-mass-model target with its swing-leg policy.

A *gait* is what the paper's layer 1 hands the robot: the SMM (mass, k0, l0, gravity), the target apex
(height and speed, hence E_sys), the energy reference the stance restores (``"conserved"``: a world
frame target; ``"ground"``: the target above the landing ground) and the policy alpha*(t).  Named
gaits ship with the package as TOML files (``atrias_pin/smm/gaits/*.toml``); a researcher's own gait
is a TOML file of the same schema::

    name = "mine"
    description = "..."
    [model]            # SMMParams, SI units
    mass = 60.412
    stiffness = 8820.0
    rest_length = 1.037112
    gravity = 5.900428
    [target]
    apex_height = 1.146          # m (above the landing ground for "ground")
    apex_speed = 2.467           # m/s
    energy_reference = "ground"  # or "conserved"
    [policy]
    kind = "deadbeat_family"     # paper | polynomial | deadbeat | apex_deadbeat | deadbeat_family
    ground_range = [-0.30, 0.22] # m (deadbeat, deadbeat_family)
    apex_range = [0.95, 1.39]    # m (apex_deadbeat, deadbeat_family)
    apex_step = 0.02             # m (deadbeat_family)
    n_ground = 81                # ground heights per member (deadbeat_family, default 41)
    clearance = 0.202            # m (deadbeat_family, optional)
    cache = "fig10_family.npz"   # optional: the synthesis stored beside the file
    [control.stance]             # optional: the running controller's [control.*] parameters this gait
    energy_gain = 22.9           # sets (Gait.control; applied by control.gaits.gait_control_params)

``kind = "polynomial"`` takes ``coefficients`` (highest power first, rad and s), ``switch_time`` [s]
and ``final_angle_deg``.  ``gait(name_or_path)`` returns a :class:`Gait`; its ``policy`` is what
:func:`~atrias_pin.smm.profile_run` and the controller take.  A policy that cannot be synthesized for
the gait raises :class:`GaitError` saying why.

Named gaits: ``fig9`` (the paper's printed target and polynomial) and ``fig10`` (our reconstruction of
the Fig. 10 gait); how each number was chosen is in their files and in docs/smm.md.
"""

from __future__ import annotations

import functools
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .dynamics import check_energy_reference
from .errors import SMMError, SMMParameterError
from .family import DeadbeatFamily, deadbeat_family
from .params import SMMParams
from .policies import PAPER_POLICY, PolynomialPolicy
from .synthesis import apex_deadbeat_policy, deadbeat_policy

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["Gait", "GaitError", "gait", "GAITS", "GAIT_DIR", "POLICY_KINDS"]

#: Where the named gaits' TOML files live.
GAIT_DIR = Path(__file__).with_name("gaits")
#: The policy kinds a gait file may name.
POLICY_KINDS = ("paper", "polynomial", "deadbeat", "apex_deadbeat", "deadbeat_family")


class GaitError(SMMParameterError):
    """A gait name or file that cannot be loaded, or a gait whose policy cannot be synthesized."""


def _names() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in GAIT_DIR.glob("*.toml")))


GAITS = _names()
"""The named gaits shipped with the package."""


@dataclass(frozen=True)
class Gait:
    """An SMM target with its policy (module docstring).

    Attributes: ``name``, ``params`` (:class:`SMMParams`), ``apex_height`` [m], ``apex_speed`` [m/s],
    ``energy_reference``, ``policy`` (a callable alpha(t) [rad] or a
    :class:`~atrias_pin.smm.family.DeadbeatFamily`), ``description``, ``path`` (the TOML file).
    """

    name: str
    params: SMMParams
    apex_height: float
    apex_speed: float
    energy_reference: str
    policy: Any = field(repr=False)
    description: str = ""
    path: str = ""
    #: the running controller's parameters this gait sets (the file's optional ``[control]`` table:
    #: ``{table: {key: value}}`` of ``[control.*]``, applied by
    #: :func:`atrias_pin.control.gaits.gait_control_params` after the gait's SMM numbers)
    control: dict = field(default_factory=dict, repr=False)

    @property
    def system_energy(self) -> float:
        """E_sys = m (v^2/2 + g y) [J] of the target apex."""
        return self.params.apex_energy(self.apex_height, self.apex_speed)


_KIND_TEXT = {float: "finite number", str: "string", "pair": "[low, high] pair of numbers",
              "list": "list of numbers"}


def _get(table: dict, key: str, where: str, kind=float):
    """``table[key]`` as a finite float, a string, a (low, high) pair or a list of floats."""
    if key not in table:
        raise GaitError(f"{where}: missing '{key}'")
    value = table[key]
    try:
        if kind is str:
            if not isinstance(value, str):
                raise TypeError
            return value
        if isinstance(value, bool):
            raise TypeError
        if kind is float:
            out = float(value)
            if not math.isfinite(out):
                raise ValueError
            return out
        numbers = [float(v) for v in value]
        if kind == "pair":
            lo, hi = numbers
            return (lo, hi)
        return numbers
    except (TypeError, ValueError):
        raise GaitError(f"{where}: '{key}' = {value!r} is not a valid {_KIND_TEXT[kind]}") from None


def _policy(spec: dict, params: SMMParams, y: float, v: float, reference: str, where: str, base: Path):
    kind = _get(spec, "kind", where, str)
    if kind not in POLICY_KINDS:
        raise GaitError(f"{where}: kind = {kind!r} is unknown; allowed: {', '.join(POLICY_KINDS)}")
    if kind == "paper":
        return PAPER_POLICY
    if kind == "polynomial":
        coefficients = _get(spec, "coefficients", where, "list")
        switch = float(spec.get("switch_time", math.inf))
        final = spec.get("final_angle_deg")
        return PolynomialPolicy(coefficients, switch_time=switch,
                                final_angle=None if final is None else math.radians(float(final)))
    if kind == "deadbeat":
        return deadbeat_policy(params, y, v, _get(spec, "ground_range", where, "pair"), reference)
    if kind == "apex_deadbeat":
        return apex_deadbeat_policy(params, y, v, _get(spec, "apex_range", where, "pair"))
    if reference != "ground":
        raise GaitError(f"{where}: kind = 'deadbeat_family' needs energy_reference = 'ground' (its members "
                        f"are indexed by the apex over the take-off ground), got {reference!r}")
    design = dict(ground_range=_get(spec, "ground_range", where, "pair"),
                  apex_range=_get(spec, "apex_range", where, "pair"),
                  apex_step=float(spec.get("apex_step", 0.02)),
                  n_ground=int(spec.get("n_ground", 41)),
                  clearance=None if spec.get("clearance") is None else float(spec["clearance"]))
    cache = spec.get("cache")
    if cache is not None:
        path = base / str(cache)
        if path.is_file():
            family = DeadbeatFamily.from_arrays(dict(np.load(path)))
            if _matches(family, params, y, v, design):
                return family
    return deadbeat_family(params, y, v, **design)


def _matches(family: DeadbeatFamily, params: SMMParams, y: float, v: float, design: dict) -> bool:
    """Whether a stored family was synthesized for this gait's numbers."""
    p = family.params
    same = (np.allclose([p.mass, p.stiffness, p.rest_length, p.gravity],
                        [params.mass, params.stiffness, params.rest_length, params.gravity], rtol=0, atol=1e-12)
            and math.isclose(family.apex_height, y, abs_tol=1e-12)
            and math.isclose(family.apex_speed, v, abs_tol=1e-12)
            and np.allclose(family.ground_range, design["ground_range"], rtol=0, atol=1e-12)
            and family.design.get("n_ground") == design["n_ground"]
            and math.isclose(family.design.get("apex_step", math.nan), design["apex_step"])
            and np.allclose(family.design.get("apex_range", (math.nan, math.nan)), design["apex_range"]))
    c = design["clearance"]
    return bool(same and ((c is None and family.clearance is None)
                          or (c is not None and family.clearance is not None and math.isclose(c, family.clearance))))


@functools.lru_cache(maxsize=16)
def _load(path: str, mtime_ns: int) -> Gait:
    where = path
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise GaitError(f"{path}: not valid TOML ({exc})") from None
    for table in ("model", "target", "policy"):
        if not isinstance(data.get(table), dict):
            raise GaitError(f"{path}: missing the [{table}] table")
    model, target = data["model"], data["target"]
    try:
        params = SMMParams(_get(model, "mass", f"{where} [model]"), _get(model, "stiffness", f"{where} [model]"),
                           _get(model, "rest_length", f"{where} [model]"), _get(model, "gravity", f"{where} [model]"),
                           source=f"gait file {path}")
    except SMMParameterError as exc:
        raise GaitError(f"{path} [model]: {exc}") from None
    y = _get(target, "apex_height", f"{where} [target]")
    v = _get(target, "apex_speed", f"{where} [target]")
    reference = _get(target, "energy_reference", f"{where} [target]", str)
    try:
        check_energy_reference(reference)
    except SMMParameterError as exc:
        raise GaitError(f"{path} [target]: {exc}") from None
    try:
        policy = _policy(data["policy"], params, y, v, reference, f"{where} [policy]", Path(path).parent)
    except GaitError:
        raise
    except SMMError as exc:
        raise GaitError(f"{path}: the gait's policy cannot be synthesized: {exc}") from None
    name = str(data.get("name", Path(path).stem))
    control = data.get("control", {})
    if not isinstance(control, dict) or not all(isinstance(t, dict) for t in control.values()):
        raise GaitError(f"{path} [control]: must hold tables of controller parameters ([control.<table>])")
    return Gait(name, params, y, v, reference, policy, str(data.get("description", "")), path,
                {k: dict(t) for k, t in control.items()})


def gait(name_or_path: str | os.PathLike = "fig9") -> Gait:
    """A named gait (:data:`GAITS`: ``"fig9"``, ``"fig10"``) or a gait TOML file (module docstring).

    Raises:
        GaitError: an unknown name, a missing or malformed file, or a policy that cannot be synthesized.
    """
    if isinstance(name_or_path, (str, os.PathLike)) and os.fspath(name_or_path) in GAITS:
        path = GAIT_DIR / f"{os.fspath(name_or_path)}.toml"
    elif isinstance(name_or_path, (str, os.PathLike)) and os.fspath(name_or_path).endswith(".toml"):
        path = Path(name_or_path)
        if not path.is_file():
            raise GaitError(f"gait file {os.fspath(path)!r}: no such file")
    else:
        raise GaitError(f"gait = {name_or_path!r}: unknown; allowed: {', '.join(repr(g) for g in GAITS)} "
                        "or a path to a .toml gait file")
    path = path.resolve()
    return _load(str(path), path.stat().st_mtime_ns)
