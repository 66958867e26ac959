"""One resolver of names: the command line's and the sweep specs' names turned into objects.

``atrias run``, :func:`atrias_pin.sim.simulate` and the sweeps (:mod:`atrias_pin.experiments`) all
go through this module, so a name means the same thing everywhere:

* **terrain**: ``"flat"``; ``"tiles"`` (the paper's random tiles, SIM-2015's definition: heights in
  [0, A * 0.96 m] with the highest exactly A * 0.96 m, ``amplitude`` A a fraction of the robot's maximum
  leg length 0.96 m, default 0.2, and ``seed``: ``random_tiles(robot.travel_radius, amplitude=A,
  seed=seed)``); ``"symmetric-tiles"`` (this project's earlier tiles, heights uniform in [-A, +A] l0
  with l0 = 1.037112 m: ``symmetric_tiles(robot.travel_radius, PAPER_REST_LENGTH, ...)``); a path to a
  ``.csv`` file (``x_start,height``); or a :class:`~atrias_pin.sim.Terrain`, passed through.
* **actuators**: ``"sea"`` (with a ``torque_limit`` preset name, default ``paper-300``) or
  ``"ideal"``; or an actuator object, passed through.
* **torque limit**: a preset name of the preset's ``[actuators.torque_limits.*]`` tables
  (:func:`atrias_pin.sim.available_torque_limits`: ``paper-300``, ``upgrade-700``, ``code-60A``, ...).
* **controller**: a name of the :data:`CONTROLLERS` registry, ``name -> factory(robot, sim_params,
  actuators, **options)``; register one with :func:`register_controller`. Built in: ``"stand"``.
* **policy**: a name of the :data:`POLICIES` registry of swing-leg policies, ``name ->
  factory(robot, sim_params) -> policy``, passed as ``policy=`` to controllers whose factory accepts
  it; register one with :func:`register_policy`. Built in: ``"paper"`` (:data:`atrias_pin.smm.PAPER_POLICY`).
* **preset**: robot and simulator parameters by preset name (or a preset TOML path).

An option that does not apply is an error, never silently dropped: ``torque_limit`` with
``actuators="ideal"``, ``amplitude`` with a flat or CSV terrain, ``policy`` with a controller that
takes none, an option the controller's factory does not accept. Errors derive from
:mod:`atrias_pin.errors` and say the parameter, the value and what is allowed.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import names as _names
from .errors import AtriasTypeError, AtriasValueError

__all__ = [
    "ResolveError", "UnknownNameError", "NotApplicableError", "ResolveTypeError",
    "CONTROLLERS", "POLICIES", "register_controller", "register_policy", "available_controllers",
    "available_policies", "controller_options", "controller_accepts_policy",
    "RUN_OPTIONS", "RUN_DEFAULTS", "TERRAIN_NAMES", "STARTS", "start_state",
    "check_seed", "check_duration", "check_amplitude", "terrain_kind",
    "resolve_terrain", "resolve_torque_limit", "resolve_actuators", "resolve_policy", "resolve_gait",
    "resolve_controller", "resolve_preset", "resolve_sim_params", "load_robot_cached",
    "normalise_run_options", "check_control_overrides", "RunSetup", "build_run",
]


# --------------------------------------------------------------------------- errors

class ResolveError(AtriasValueError):
    """A name or option that cannot be turned into an object (the message names the parameter,
    the value and what is allowed)."""


class UnknownNameError(ResolveError):
    """A name that is not registered / not known; the message lists the available ones."""

    def __init__(self, parameter: str, value: Any, allowed: list[str] | str):
        shown = allowed if isinstance(allowed, str) else ", ".join(repr(a) for a in allowed)
        super().__init__(f"{parameter} = {value!r}: unknown; available: {shown}")
        self.parameter, self.value, self.allowed = parameter, value, allowed


class NotApplicableError(ResolveError):
    """An option that does not apply to the other choices (e.g. ``torque_limit`` with ideal
    actuators)."""


class ResolveTypeError(AtriasTypeError):
    """An argument of the wrong type (e.g. a number where a terrain name is expected)."""


# --------------------------------------------------------------------------- registries

#: Controller registry: name -> ``factory(robot, sim_params, actuators, **options) -> Controller``.
#: Add entries with :func:`register_controller`.
CONTROLLERS: dict[str, Callable[..., Any]] = {}
#: Swing-leg policy registry: name -> ``factory(robot, sim_params) -> policy`` (an alpha(t) object of
#: :mod:`atrias_pin.smm`). Add entries with :func:`register_policy`.
POLICIES: dict[str, Callable[..., Any]] = {}
_CONTROLLER_OPTIONS: dict[str, tuple[str, ...] | None] = {}


def _check_registry_name(kind: str, name: Any) -> str:
    if not isinstance(name, str) or not name.strip() or name != name.strip():
        raise ResolveTypeError(f"{kind} name = {name!r}: must be a non-empty str without "
                               "leading or trailing spaces")
    return name


def register_controller(name: str, factory: Callable[..., Any], *,
                        options: tuple[str, ...] | list[str] | None = None,
                        replace: bool = False) -> None:
    """Register ``factory(robot, sim_params, actuators, **options) -> Controller`` as ``name``.

    ``options``: the keyword options the factory accepts (a controller that takes a swing-leg policy
    lists ``"policy"``); default: the factory's keyword parameters after the first three (any option
    if it takes ``**kwargs``). ``replace`` allows replacing an existing entry. Sweeps ship the
    entries they use to their workers, so a controller registered at run time is seen there too
    (its factory must be picklable)."""
    _check_registry_name("controller", name)
    if not callable(factory):
        raise ResolveTypeError(f"controller factory for {name!r} = {factory!r}: must be callable")
    if name in CONTROLLERS and not replace and CONTROLLERS[name] is not factory:
        raise ResolveError(f"controller = {name!r}: already registered; pass replace=True to replace it")
    if options is not None:
        options = tuple(options)
        if not all(isinstance(o, str) for o in options):
            raise ResolveTypeError(f"options = {options!r}: must be a list of option names (str)")
    CONTROLLERS[name] = factory
    _CONTROLLER_OPTIONS[name] = options


def register_policy(name: str, factory: Callable[..., Any], *, replace: bool = False) -> None:
    """Register ``factory(robot, sim_params) -> policy`` as the swing-leg policy ``name``."""
    _check_registry_name("policy", name)
    if not callable(factory):
        raise ResolveTypeError(f"policy factory for {name!r} = {factory!r}: must be callable")
    if name in POLICIES and not replace and POLICIES[name] is not factory:
        raise ResolveError(f"policy = {name!r}: already registered; pass replace=True to replace it")
    POLICIES[name] = factory


def available_controllers() -> list[str]:
    """Names of the registered controllers."""
    return sorted(CONTROLLERS)


def available_policies() -> list[str]:
    """Names of the registered swing-leg policies."""
    return sorted(POLICIES)


def _factory(name: Any) -> Callable[..., Any]:
    if not isinstance(name, str):
        raise ResolveTypeError(f"controller = {name!r}: must be a controller name (str) or a "
                               f"controller object; available names: {available_controllers()}")
    if name not in CONTROLLERS:
        raise UnknownNameError("controller", name, available_controllers())
    return CONTROLLERS[name]


def controller_options(name: str) -> tuple[str, ...] | None:
    """Keyword options accepted by controller ``name`` (None: any, the factory takes ``**kwargs``)."""
    factory = _factory(name)
    if _CONTROLLER_OPTIONS.get(name) is not None:
        return _CONTROLLER_OPTIONS[name]
    try:
        params = list(inspect.signature(factory).parameters.values())
    except (TypeError, ValueError):
        return None
    if any(p.kind is p.VAR_KEYWORD for p in params):
        return None
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    skip = {p.name for p in positional[:3]}
    return tuple(p.name for p in params if p.name not in skip and p.kind is not p.VAR_POSITIONAL)


def controller_accepts_policy(name: str) -> bool:
    """True if controller ``name``'s factory takes a ``policy`` option."""
    opts = controller_options(name)
    return opts is None or "policy" in opts


def _standing_factory(robot, sim_params, actuators, **options):
    from .control import StandingController

    return StandingController(control_dt=sim_params.step.control_dt, **options)


def _standing_options() -> tuple[str, ...]:
    from .control import StandingController

    return tuple(n for n in inspect.signature(StandingController).parameters if n != "control_dt")


def _paper_policy(robot=None, sim_params=None):
    from .smm import PAPER_POLICY

    return PAPER_POLICY


#: The ground range (m) the ``deadbeat`` policy is synthesised for: +-6 % of l0.
DEADBEAT_GROUND_RANGE = (-0.062, 0.062)


@functools.lru_cache(maxsize=None)
def _deadbeat(ground_range: tuple[float, float]):
    from .smm import PAPER_PARAMS, deadbeat_family

    return deadbeat_family(PAPER_PARAMS, 1.057112, 1.5, ground_range, (0.99, 1.15), apex_step=0.01)


def _deadbeat_policy(robot=None, sim_params=None):
    """The deadbeat family of the paper's SMM (60.412 kg, 8820 N/m, l0 1.037112 m, g_red 5.900428
    m/s^2; target apex 1.057112 m at 1.5 m/s, so the same E_sys = 444.78 J as the paper's polynomial)
    for unobserved ground changes of +-6 % of l0 ("ground" energy reference; members for apexes
    0.99-1.15 m every 1 cm; :func:`atrias_pin.smm.deadbeat_family`): deadbeat for ground changes and
    stable (flat-ground multiplier +0.005). The controller uses the member of each predicted apex."""
    return _deadbeat(DEADBEAT_GROUND_RANGE)


def actuator_torque_limit(actuators) -> float:
    """The sagittal torque limit (N m at the joint) of an actuator model: the current limit times
    Kt N eta for series-elastic actuators, inf for ideal torque sources."""
    limit = getattr(actuators, "current_limit", None)
    per_amp = getattr(actuators, "torque_per_amp", None)
    if limit is None or per_amp is None or getattr(actuators, "name", "") == "ideal":
        return float("inf")
    return float(limit[0] * per_amp[0])


def _running_factory(mode):
    def factory(robot, sim_params, actuators, policy=None, **options):
        from .control import RunningController

        kind = "ideal" if getattr(actuators, "name", "sea") == "ideal" else "sea"
        return RunningController(robot, mode=mode, policy=policy, actuators=kind,
                                 torque_limit=actuator_torque_limit(actuators), **options)

    factory.__name__ = f"_{mode}_factory"
    factory.__qualname__ = factory.__name__
    return factory


_run_factory = _running_factory("run")
_hop_factory = _running_factory("hop")


def _running_options(policy: bool) -> tuple[str, ...]:
    return (("policy",) if policy else ()) + ("params", "primary", "start")


register_controller("stand", _standing_factory, options=_standing_options())
register_controller("run", _run_factory, options=_running_options(True))
register_controller("hop", _hop_factory, options=_running_options(False))
register_policy("paper", _paper_policy)
register_policy("deadbeat", _deadbeat_policy)


# --------------------------------------------------------------------------- scalar checks

def check_seed(seed: Any, parameter: str = "seed") -> int:
    """``seed`` as an int; a whole number >= 0 (Python or numpy int; bool and floats refused)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ResolveTypeError(f"{parameter} = {seed!r}: must be a whole number >= 0")
    if seed < 0:
        raise ResolveError(f"{parameter} = {seed!r}: must be a whole number >= 0")
    return int(seed)


def _number(parameter: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ResolveTypeError(f"{parameter} = {value!r}: must be a number")
    return float(value)


def check_duration(duration: Any, parameter: str = "duration") -> float:
    """Simulated time (s): a finite number > 0."""
    d = _number(parameter, duration)
    if not (math.isfinite(d) and d > 0):
        raise ResolveError(f"{parameter} = {duration!r}: must be a finite number of seconds > 0")
    return d


def check_amplitude(amplitude: Any, parameter: str = "amplitude") -> float:
    """Tile amplitude as a fraction of the leg length (0.96 m for "tiles", l0 for "symmetric-tiles"):
    finite, in [0, 1)."""
    a = _number(parameter, amplitude)
    if not (math.isfinite(a) and 0 <= a < 1):
        raise ResolveError(f"{parameter} = {amplitude!r}: must be a fraction of the leg length "
                           "in [0, 1) (0.2 is the paper's +-20 %)")
    return a


# --------------------------------------------------------------------------- terrain

#: Terrain names (besides a path to a .csv file).
TERRAIN_NAMES = ("flat", "tiles", "symmetric-tiles")
#: The terrain names that take ``amplitude`` and ``seed``.
TILE_TERRAINS = ("tiles", "symmetric-tiles")
_TERRAIN_ALLOWED = ("'flat', 'tiles', 'symmetric-tiles', a path to a .csv file (x_start,height) or a "
                    "Terrain object")


def terrain_kind(terrain: Any) -> str:
    """``"flat"``, ``"tiles"``, ``"symmetric-tiles"``, ``"csv"`` (a path ending in .csv) or ``"object"`` (a Terrain);
    an unknown name or type raises."""
    from .sim.terrain import Terrain

    if isinstance(terrain, Terrain):
        return "object"
    if isinstance(terrain, os.PathLike) or isinstance(terrain, str):
        text = os.fspath(terrain)
        if isinstance(terrain, str) and text in TERRAIN_NAMES:
            return text
        if text.lower().endswith(".csv"):
            return "csv"
        raise UnknownNameError("terrain", text, _TERRAIN_ALLOWED)
    raise ResolveTypeError(f"terrain = {terrain!r}: must be {_TERRAIN_ALLOWED}")


def resolve_terrain(terrain: Any = "flat", robot=None, *, amplitude: float | None = None,
                    seed: int = 0, base_dir: str | Path | None = None):
    """The terrain of a run (see the module docstring). ``amplitude`` (fraction of l0, default 0.2)
    and ``seed`` are for ``"tiles"``, which needs ``robot`` (its travel radius); ``amplitude`` with
    any other terrain is a :class:`NotApplicableError`. A relative CSV path is taken relative to
    ``base_dir`` (default: the working directory)."""
    from .sim.terrain import PAPER_REST_LENGTH, FlatTerrain, random_tiles, symmetric_tiles

    kind = terrain_kind(terrain)
    if kind not in TILE_TERRAINS and amplitude is not None:
        if kind == "object":
            what = "a Terrain object"
        elif kind == "csv":
            what = f"a CSV terrain ({os.fspath(terrain)!r})"
        else:
            what = f"terrain {terrain!r}"
        raise NotApplicableError(f"amplitude = {amplitude!r} does not apply to {what}; it is the "
                                 "height of random tiles (terrain 'tiles') only")
    if kind == "object":
        return terrain
    if kind == "flat":
        return FlatTerrain()
    if kind == "csv":
        path = Path(os.fspath(terrain))
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        return _csv_terrain(str(path), *_mtime_key(path))
    seed = check_seed(seed)
    amplitude = check_amplitude(0.2 if amplitude is None else amplitude)
    if robot is None or not hasattr(robot, "travel_radius"):
        raise ResolveTypeError(f"robot = {robot!r}: terrain {kind!r} needs the robot (its travel "
                               "radius); pass robot=load_robot(...)")
    if kind == "symmetric-tiles":
        return symmetric_tiles(robot.travel_radius, PAPER_REST_LENGTH, amplitude=amplitude, seed=seed)
    return random_tiles(robot.travel_radius, amplitude=amplitude, seed=seed)


def _mtime_key(path: Path) -> tuple[int, int]:
    try:
        st = path.stat()
        return st.st_mtime_ns, st.st_size
    except OSError:
        return -1, -1


@functools.lru_cache(maxsize=64)
def _csv_terrain(path: str, mtime_ns: int, size: int):  # noqa: ARG001 - cache keys
    from .sim.terrain import TerrainError, terrain_from_csv

    try:
        return terrain_from_csv(path)
    except TerrainError as exc:  # names the file and line
        raise ResolveError(f"terrain: {exc}") from None


# --------------------------------------------------------------------------- actuators

def resolve_torque_limit(torque_limit: Any, preset: str | Path = "paper") -> str:
    """A torque-limit preset name of ``preset`` (``paper-300``, ``upgrade-700``, ...)."""
    names = _torque_limits(*_preset_key(preset))
    if not isinstance(torque_limit, str):
        raise ResolveTypeError(f"torque_limit = {torque_limit!r}: must be a torque-limit preset name; "
                               f"available: {', '.join(map(repr, names))}")
    if torque_limit not in names:
        raise UnknownNameError("torque_limit", torque_limit, names)
    return torque_limit


@functools.lru_cache(maxsize=16)
def _torque_limits(preset: str, mtime_ns: int, size: int) -> list[str]:  # noqa: ARG001 - cache keys
    from .sim.actuator_params import available_torque_limits

    with _naming_preset(preset):
        return available_torque_limits(preset)


def resolve_actuators(actuators: Any = "sea", robot=None, *, torque_limit: str | None = None,
                      preset: str | Path = "paper"):
    """The actuators of a run: ``"sea"`` (series-elastic, with the ``torque_limit`` preset, default
    ``paper-300``) or ``"ideal"`` (torque sources, no limits; ``torque_limit`` is then a
    :class:`NotApplicableError`), parameters from ``preset``'s ``[actuators]`` tables; an actuator
    object is passed through."""
    from .sim.actuator_params import DEFAULT_TORQUE_LIMIT
    from .sim.actuators import ACTUATOR_MODES, make_actuators

    if isinstance(actuators, str):
        if actuators not in ACTUATOR_MODES:
            raise UnknownNameError("actuators", actuators, list(ACTUATOR_MODES))
        if actuators == "ideal" and torque_limit is not None:
            raise NotApplicableError(f"torque_limit = {torque_limit!r} does not apply to actuators "
                                     "'ideal' (torque sources without limits); use actuators 'sea'")
        if robot is None:
            raise ResolveTypeError(f"robot = None: actuators {actuators!r} need the robot")
        limit = resolve_torque_limit(DEFAULT_TORQUE_LIMIT if torque_limit is None else torque_limit, preset)
        with _naming_preset(preset):
            return make_actuators(robot, actuators, torque_limit=limit, preset=preset)
    if hasattr(actuators, "forces") and hasattr(actuators, "initial_state"):
        if torque_limit is not None:
            raise NotApplicableError(f"torque_limit = {torque_limit!r} does not apply to an actuator "
                                     "object (it has its limits already); give actuators 'sea' instead")
        return actuators
    raise ResolveTypeError(f"actuators = {actuators!r}: must be 'sea', 'ideal' or an actuator object "
                           "(atrias_pin.sim.make_actuators)")


# --------------------------------------------------------------------------- controller, policy

def resolve_gait(gait: Any):
    """A spring-mass gait (:func:`atrias_pin.smm.gait`): a name of :data:`atrias_pin.smm.GAITS`
    (``fig9``, ``fig10``) or a path to a .toml gait file; a bad one raises a :class:`ResolveError`
    that says why."""
    from .smm import GaitError, gait as load_gait

    try:
        return load_gait(gait)
    except GaitError as exc:
        raise ResolveError(str(exc)) from None


def resolve_policy(policy: Any, robot=None, sim_params=None):
    """A swing-leg policy: None (the controller's default), a :data:`POLICIES` name, or a policy
    object (a callable alpha(t)) passed through."""
    if policy is None:
        return None
    if isinstance(policy, str):
        if policy not in POLICIES:
            raise UnknownNameError("policy", policy, available_policies())
        return POLICIES[policy](robot, sim_params)
    if callable(policy):
        return policy
    raise ResolveTypeError(f"policy = {policy!r}: must be a policy name ({available_policies()}) "
                           "or a policy object (a callable alpha(t))")


def check_controller_options(controller: str, options: Mapping[str, Any] | None = None,
                             policy: Any = None) -> dict[str, Any]:
    """Check that controller ``controller`` is registered and takes ``options`` (and a
    ``policy`` if one is given); returns the options as a dict."""
    _factory(controller)
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise ResolveTypeError(f"controller_options = {options!r}: must be a table (dict) of "
                               f"options of controller {controller!r}")
    options = dict(options)
    accepted = controller_options(controller)
    bad = [k for k in options if not isinstance(k, str)]
    if bad:
        raise ResolveTypeError(f"controller_options: option names must be str, got {bad!r}")
    if "policy" in options:
        raise ResolveError("controller_options.policy: give the swing-leg policy as the policy "
                           "option, not inside controller_options")
    if accepted is not None:
        unknown = sorted(set(options) - set(accepted))
        if unknown:
            shown = [a for a in accepted if a != "policy"]
            raise NotApplicableError(f"controller_options {unknown} do not apply to controller "
                                     f"{controller!r}; its options: {shown}")
    if policy is not None and not controller_accepts_policy(controller):
        raise NotApplicableError(f"policy = {policy!r} does not apply to controller {controller!r} "
                                 "(it takes no swing-leg policy); controllers that take one: "
                                 f"{[n for n in available_controllers() if controller_accepts_policy(n)]}")
    return options


def resolve_controller(controller: Any, robot, sim_params, actuators, *, policy: Any = None,
                       options: Mapping[str, Any] | None = None):
    """A controller: a :data:`CONTROLLERS` name, built by its factory with ``options`` (and the
    resolved ``policy`` if given), or a controller object (``reset``, ``step``, ``signals``)
    passed through (``policy`` and ``options`` then do not apply)."""
    if isinstance(controller, str):
        opts = check_controller_options(controller, options, policy)
        if policy is not None:
            opts["policy"] = resolve_policy(policy, robot, sim_params)
        return CONTROLLERS[controller](robot, sim_params, actuators, **opts)
    if all(hasattr(controller, m) for m in ("reset", "step")):
        for name, val in (("policy", policy), ("controller_options", options)):
            if val:
                raise NotApplicableError(f"{name} = {val!r} does not apply to a controller object "
                                         f"({type(controller).__name__}); give a controller name instead")
        return controller
    raise ResolveTypeError(f"controller = {controller!r}: must be a controller name "
                           f"({available_controllers()}) or an object with reset() and step()")


# --------------------------------------------------------------------------- presets

def _preset_key(preset: Any) -> tuple[str, int, int]:
    if isinstance(preset, os.PathLike):
        preset = os.fspath(preset)
    if not isinstance(preset, str):
        raise ResolveTypeError(f"preset = {preset!r}: must be a preset name or a path to a .toml file")
    return (preset, *_mtime_key(Path(preset))) if preset.endswith(".toml") else (preset, 0, 0)


@contextlib.contextmanager
def _naming_preset(preset: Any):
    """The loaders say "preset has no [ground] table" without saying which preset: add it."""
    try:
        yield
    except AtriasValueError as exc:
        text = str(exc)
        if not text.startswith("preset has no ") or not isinstance(preset, (str, os.PathLike)):
            raise
        try:
            named = type(exc)(f"preset {os.fspath(preset)!r}: {text[len('preset '):]}")
        except TypeError:  # an error class with another constructor: keep it as it is
            raise exc from None
        raise named from None


@functools.lru_cache(maxsize=8)
def _robot(preset: str, mtime_ns: int, size: int):  # noqa: ARG001 - cache keys
    from .model import load_robot

    with _naming_preset(preset):
        return load_robot(preset)


@functools.lru_cache(maxsize=8)
def _sim_params(preset: str, mtime_ns: int, size: int):  # noqa: ARG001 - cache keys
    from .sim.params import load_sim_params

    with _naming_preset(preset):
        return load_sim_params(preset)


def load_robot_cached(preset: str | Path = "paper"):
    """:func:`atrias_pin.model.load_robot` of ``preset``, loaded once per process (a TOML path is
    reloaded when the file changes). The robot is shared: do not modify it."""
    return _robot(*_preset_key(preset))


def resolve_sim_params(preset: str | Path = "paper", dt: float | None = None):
    """Simulator parameters of ``preset`` with the plant step ``dt`` (s; None: the preset's)."""
    params = _sim_params(*_preset_key(preset))
    if dt is None:
        return params
    from .sim.params import ParameterError

    dt = _number("dt", dt)
    try:
        return params.with_step(dt=dt)
    except ParameterError as exc:
        raise ResolveError(str(exc)) from None


def resolve_preset(preset: str | Path = "paper", dt: float | None = None):
    """(robot, sim_params) of a preset name or TOML path."""
    return load_robot_cached(preset), resolve_sim_params(preset, dt)


# --------------------------------------------------------------------------- run options

#: The options of a run, as ``atrias run`` and sweep specs name them.
RUN_OPTIONS = ("controller", "controller_options", "policy", "terrain", "amplitude", "duration",
               "actuators", "torque_limit", "dt", "preset", "seed", "start", "gait", "control")
#: Their defaults (those of ``atrias run``); ``amplitude`` 0.2 applies to tiles only and
#: ``torque_limit`` ``paper-300`` to sea actuators only; ``dt`` None is the preset's plant step.
RUN_DEFAULTS: dict[str, Any] = {
    "controller": "run", "controller_options": {}, "policy": None, "terrain": "flat",
    "amplitude": 0.2, "duration": 10.0, "actuators": "sea", "torque_limit": "paper-300", "dt": None,
    "preset": "paper", "seed": 0, "start": None, "gait": None, "control": {},
}

#: How a run starts: ``standing`` (both feet on the ground, at rest), ``drop`` (the authors'
#: simulator start: released at rest with the COM 1.187 m up, :func:`atrias_pin.model.drop_configuration`)
#: or ``running`` (in flight at the policy's apex at 1.5 m/s, :func:`atrias_pin.model.running_start`;
#: the ``run`` controller is told so). Default per controller: ``stand`` standing, ``hop`` drop,
#: ``run`` running.
STARTS = ("standing", "drop", "running")
_DEFAULT_START = {"stand": "standing", "hop": "drop", "run": "running"}


def default_start(controller: str) -> str:
    """The :data:`STARTS` entry a run with ``controller`` (a name) starts from by default."""
    return _DEFAULT_START.get(controller, "standing")


def start_options(controller: str, start: str | None) -> dict:
    """The controller options a start implies: the ``run`` controller is told whether it starts in
    flight (``start="running"``) or at rest; other controllers need none."""
    return {"start": "running" if start == "running" else "rest"} if controller == "run" else {}


def normalise_run_options(options: Mapping[str, Any], *, base_dir: str | Path | None = None,
                          inapplicable: str = "error") -> tuple[dict[str, Any], list[str]]:
    """Complete and check the options of one run, without building anything big.

    ``options``: any of :data:`RUN_OPTIONS` (missing ones take :data:`RUN_DEFAULTS`); names only,
    no objects. Returns ``(inputs, dropped)``: ``inputs`` has every key of :data:`RUN_OPTIONS` with
    checked, canonical values (floats for ``duration``, ``amplitude``, ``dt`` - the preset's step if
    not given; an int ``seed``; an absolute path for a CSV terrain or a TOML preset, relative paths
    taken from ``base_dir``; None for an option that does not apply), and ``dropped`` the options
    given that do not apply. With ``inapplicable="error"`` (default) such an option raises
    :class:`NotApplicableError`; with ``"drop"`` it is set to None and listed in ``dropped``.
    A CSV terrain is parsed, so a bad file fails here.
    """
    if inapplicable not in ("error", "drop"):
        raise ResolveError(f"inapplicable = {inapplicable!r}: must be 'error' or 'drop'")
    if not isinstance(options, Mapping):
        raise ResolveTypeError(f"options = {options!r}: must be a dict of run options {list(RUN_OPTIONS)}")
    unknown = [k for k in options if k not in RUN_OPTIONS]
    if unknown:
        raise ResolveError(f"unknown run option(s) {unknown}; allowed: {list(RUN_OPTIONS)}")
    given = {k: v for k, v in options.items() if v is not None}
    out = {k: given.get(k, RUN_DEFAULTS[k]) for k in RUN_OPTIONS}
    dropped: list[str] = []

    def not_applicable(key: str, message: str) -> None:
        if inapplicable == "error":
            raise NotApplicableError(message)
        dropped.append(key)
        out[key] = None

    def absolute(value: Any) -> str:
        path = Path(os.fspath(value)).expanduser()
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        return str(path.resolve())

    # preset first: torque limits and dt depend on it
    preset = out["preset"]
    if isinstance(preset, os.PathLike) or (isinstance(preset, str) and preset.endswith(".toml")):
        preset = absolute(preset)
    elif not isinstance(preset, str):
        raise ResolveTypeError(f"preset = {preset!r}: must be a preset name or a path to a .toml file")
    out["preset"] = preset
    from .model.params import PresetError

    try:
        params = resolve_sim_params(preset)
    except PresetError as exc:
        raise ResolveError(str(exc)) from None
    out["dt"] = float(params.step.dt) if out["dt"] is None else float(resolve_sim_params(preset, out["dt"]).step.dt)
    out["duration"] = check_duration(out["duration"])
    out["seed"] = check_seed(out["seed"])

    kind = terrain_kind(out["terrain"])
    if kind == "object":
        raise ResolveTypeError("terrain: a Terrain object cannot be a run option here; give a name "
                               "or a CSV path, or pass the object to simulate()")
    if kind == "csv":
        out["terrain"] = absolute(out["terrain"])
        _csv_terrain(out["terrain"], *_mtime_key(Path(out["terrain"])))  # parse: a bad file fails now
    if kind in TILE_TERRAINS:
        out["amplitude"] = check_amplitude(out["amplitude"])
    elif "amplitude" in given:
        not_applicable("amplitude", f"amplitude = {given['amplitude']!r} does not apply to terrain "
                       f"{out['terrain']!r}; it is the height of random tiles (terrain 'tiles') only")
    else:
        out["amplitude"] = None

    from .sim.actuators import ACTUATOR_MODES

    if not isinstance(out["actuators"], str):
        raise ResolveTypeError(f"actuators = {out['actuators']!r}: must be one of {list(ACTUATOR_MODES)}")
    if out["actuators"] not in ACTUATOR_MODES:
        raise UnknownNameError("actuators", out["actuators"], list(ACTUATOR_MODES))
    if out["actuators"] == "sea":
        out["torque_limit"] = resolve_torque_limit(out["torque_limit"], preset)
    elif "torque_limit" in given:
        not_applicable("torque_limit", f"torque_limit = {given['torque_limit']!r} does not apply to "
                       f"actuators {out['actuators']!r} (torque sources without limits); use 'sea'")
    else:
        out["torque_limit"] = None

    controller = out["controller"]
    if not isinstance(controller, str):
        raise ResolveTypeError(f"controller = {controller!r}: must be a controller name; available: "
                               f"{available_controllers()}")
    if out["policy"] is not None:
        if not isinstance(out["policy"], str):
            raise ResolveTypeError(f"policy = {out['policy']!r}: must be a policy name; available: "
                                   f"{available_policies()}")
        if out["policy"] not in POLICIES:
            raise UnknownNameError("policy", out["policy"], available_policies())
        if not controller_accepts_policy(controller):
            _factory(controller)
            not_applicable("policy", f"policy = {out['policy']!r} does not apply to controller "
                           f"{controller!r} (it takes no swing-leg policy)")
    out["controller_options"] = check_controller_options(controller, out["controller_options"])
    if out["gait"] is not None:
        gait_name = out["gait"]
        if not isinstance(gait_name, (str, os.PathLike)):
            raise ResolveTypeError(f"gait = {gait_name!r}: must be a gait name or a path to a .toml gait file")
        if os.fspath(gait_name).endswith(".toml"):
            out["gait"] = absolute(gait_name)
        resolve_gait(out["gait"])  # a bad name or file fails now
        if controller != "run":
            not_applicable("gait", f"gait = {gait_name!r} does not apply to controller {controller!r}: "
                           "only 'run' follows a spring-mass gait")
        elif out["policy"] is not None:
            not_applicable("policy", f"policy = {out['policy']!r} does not apply with gait = {gait_name!r}: "
                           "the gait sets the policy")
    out["control"] = check_control_overrides(controller, out["control"], preset)
    if out["control"] == {} or out["control"] is None:
        out["control"] = {}
    elif "control" in given and "params" not in (controller_options(controller) or ()):
        not_applicable("control", f"control = {given['control']!r} does not apply to controller "
                       f"{controller!r}: only controllers with [control.*] parameters (run, hop) take it")
    start = out["start"]
    if start is None:
        out["start"] = default_start(controller)
    elif not isinstance(start, str) or start not in STARTS:
        raise UnknownNameError("start", start, list(STARTS))
    elif start == "running" and controller != "run":
        not_applicable("start", f"start = 'running' does not apply to controller {controller!r}: only "
                       "'run' can start in flight at the policy's apex")
    return out, dropped


def check_control_overrides(controller: str, control: Any, preset: str = "paper") -> dict:
    """Check the ``control`` run option: a table of [control.*] entries, {table: {key: value}}
    (e.g. ``{"hop": {"desired_speed": 0.444}}``), set on top of the preset's (and a gait's)
    controller parameters; returned as a plain dict of dicts. A bad table, key or value raises
    :class:`ResolveError` naming it and what is allowed."""
    if control is None:
        return {}
    if not isinstance(control, Mapping):
        raise ResolveTypeError(f"control = {control!r}: must be a table of [control.*] tables, e.g. "
                               "{'hop': {'desired_speed': 0.444}}")
    out: dict[str, dict] = {}
    for table, entries in control.items():
        if not isinstance(table, str) or not isinstance(entries, Mapping):
            raise ResolveTypeError(f"control.{table} = {entries!r}: must be a table of {{key: value}} "
                                   "entries of [control." f"{table}]")
        out[table] = dict(entries)
    if not out:
        return out
    import dataclasses

    from .control.params import ControlParameterError, load_control_params

    base = load_control_params(preset)
    tables = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    for table, entries in out.items():
        if table not in tables or not dataclasses.is_dataclass(tables[table]):
            raise ResolveError(f"control.{table}: unknown table; allowed: "
                               f"{sorted(k for k, v in tables.items() if dataclasses.is_dataclass(v))}")
        known = [f.name for f in dataclasses.fields(tables[table])]
        unknown = sorted(set(entries) - set(known))
        if unknown:
            raise ResolveError(f"control.{table}: unknown keys {unknown}; allowed: {sorted(known)}")
    try:
        base.with_(**out)
    except ControlParameterError as exc:
        raise ResolveError(str(exc)) from None
    return out


@dataclass(frozen=True)
class RunSetup:
    """The objects of one run, built by :func:`build_run` from normalised options."""

    robot: Any
    sim_params: Any
    terrain: Any
    actuators: Any
    controller: Any
    duration: float
    seed: int
    inputs: dict
    initial_configuration: Any = None
    initial_velocity: Any = None


def build_run(inputs: Mapping[str, Any], *, normalised: bool = False) -> RunSetup:
    """Build robot, parameters, terrain, actuators and controller of a run from its options
    (normalised with :func:`normalise_run_options` first unless ``normalised``)."""
    if not normalised:
        inputs, _ = normalise_run_options(inputs)
    inputs = dict(inputs)
    robot, params = resolve_preset(inputs["preset"], inputs["dt"])
    terrain = resolve_terrain(inputs["terrain"], robot, amplitude=inputs["amplitude"], seed=inputs["seed"])
    actuators = resolve_actuators(inputs["actuators"], robot, torque_limit=inputs["torque_limit"],
                                  preset=inputs["preset"])
    start = inputs.get("start") or default_start(inputs["controller"])
    options = {**start_options(inputs["controller"], start), **(inputs["controller_options"] or {})}
    gait = resolve_gait(inputs["gait"]) if inputs.get("gait") is not None else None
    policy = inputs["policy"]
    accepts_params = "params" in (controller_options(inputs["controller"]) or ())
    if accepts_params and options.get("params") is None:  # the run's preset's [control.*] tables
        from .control.params import load_control_params

        options["params"] = load_control_params(inputs["preset"])
    if gait is not None:  # the controller's E_sys, k0, l0 and policy follow the gait
        from .control.gaits import gait_control_params

        options["params"] = gait_control_params(options["params"], gait)
        policy = gait.policy
    if inputs.get("control"):  # the run's own [control.*] entries, on top of preset and gait
        options["params"] = options["params"].with_(**inputs["control"])
    controller = resolve_controller(inputs["controller"], robot, params, actuators,
                                    policy=policy, options=options)
    q0, v0 = start_state(robot, start, float(terrain.height(0.0)), gait)
    return RunSetup(robot, params, terrain, actuators, controller, float(inputs["duration"]),
                    int(inputs["seed"]), inputs, q0, v0)


def start_state(robot, start: str, ground_height: float = 0.0, gait=None):
    """(q, v or None) of a run's :data:`STARTS` entry over ground at ``ground_height`` (m); a
    ``running`` start with a ``gait`` is at the gait's apex and speed, the leg at its alpha*(0)."""
    from .model import drop_configuration, running_start, standing_configuration

    if start == "running":
        if gait is None:
            rs = running_start(robot, ground_height=ground_height)
        else:
            from .smm import policy_for_apex

            alpha = float(policy_for_apex(gait.policy, gait.apex_height, gait.apex_speed)(0.0))
            rs = running_start(robot, apex_height=gait.apex_height, speed=gait.apex_speed, alpha=alpha,
                               rest_length=gait.params.rest_length, ground_height=ground_height)
        return rs.q, rs.v
    if start == "drop":
        return drop_configuration(robot, ground_height=ground_height), None
    if start == "standing":
        return standing_configuration(robot, ground_height=ground_height), None
    raise UnknownNameError("start", start, list(STARTS))


# the simulator resolves the command line's names through this module (atrias_pin.names)
import sys as _sys  # noqa: E402

_names.install(_sys.modules[__name__])
