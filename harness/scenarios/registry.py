"""The controller registry: every controller under test, bundled or not, comes from here.

A controller is made by a factory, ``factory(context, **params) -> Controller`` (:mod:`controllers.base`), where
``context`` is a :class:`controllers.base.ControllerContext` and ``params`` are the scenario's keywords for it.
Factories are found in one of two ways:

* **by name**: installed distributions register factories under the entry-point group
  ``cybership_harness.controllers`` (:data:`GROUP`), and a scenario names one with ``[controller] kind = "<name>"``.
  The bundled ``open_loop``, ``region_tracking`` and ``backstepping`` are registered the same way, in this
  project's ``pyproject.toml``, so the path a plugin takes is the path the bundled controllers take;
* **by import path**, without packaging: ``kind = "python"`` with ``factory = "package.module:callable"``. The
  module is imported from the installed packages, else the folders of ``controller.path``, else the scenario file's
  folder, else the current folder (:func:`search_folders`).

Everything that can go wrong before the run starts (an unknown kind, a factory that cannot be imported, keywords it
does not take, a factory that raises or returns no controller) is a :class:`harness.scenarios.schema.ScenarioError` of one line
naming ``controller.kind`` or ``controller.factory`` (or the keyword), so the CLI exits 2 and writes nothing.
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata
import inspect
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controllers.base import ControllerContext, NominalModel
from harness.truth.params import MODELS, VesselParameters
from harness.scenarios.schema import ScenarioError, suggest

GROUP = "cybership_harness.controllers"
PYTHON = "python"  # the kind that names its factory by import path instead of by a registered name


@functools.cache
def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    """Registered factories by name (read once per process). Where two distributions register one name, the first
    found is used, as ``importlib.metadata`` orders them."""
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for ep in importlib.metadata.entry_points(group=GROUP):
        found.setdefault(ep.name, ep)
    return found


def kinds() -> tuple[str, ...]:
    """Every valid ``controller.kind``: the registered names, sorted, and ``python``."""
    return tuple(sorted(_entry_points())) + (PYTHON,)


def registered() -> list[dict]:
    """The registered factories, for ``cybership-harness controllers``: name, factory, distribution and version."""
    out = []
    for name in sorted(_entry_points()):
        ep = _entry_points()[name]
        dist = ep.dist
        out.append({"kind": name, "factory": ep.value, "distribution": dist.name if dist else None,
                    "version": dist.version if dist else None})
    return out


def nominal_model(params: VesselParameters) -> NominalModel:
    """What a controller is told of the vessel: M and C of eq. (2), and kappa(nu) = -D_L nu (eq. (4)).

    D_L holds the linear damping coefficients only; the nonlinear ones and the disturbance stay unknown.
    """
    p = params
    D_L = -np.array([[p.X_u, 0.0, 0.0], [0.0, p.Y_v, p.Y_r], [0.0, p.N_v, p.N_r]])
    return NominalModel(p.mass_matrix.copy(), D_L)


def context_for(scenario, params: VesselParameters | None = None) -> ControllerContext:
    """The :class:`ControllerContext` of a scenario. ``params`` overrides the vessel table the nominal model is
    taken from (by default the scenario's ``fleet.model``)."""
    fleet = scenario.fleet
    limits = fleet.thrust_limits
    return ControllerContext(
        n_vessels=fleet.n,
        control_period=scenario.physics.control_period,
        nominal=nominal_model(params if params is not None else MODELS[fleet.model]),
        collision_distance=fleet.collision_distance,
        danger_radius=fleet.danger_radius,
        communication_radius=fleet.communication_radius,
        target_radius=None if scenario.target is None else float(scenario.target.params["radius"]),
        thrust_limits=None if limits is None else tuple(float(x) for x in limits),
    )


@dataclass(frozen=True)
class Made:
    """A controller and where it came from (``summary.json``'s ``controller``)."""

    controller: object
    kind: str
    factory: str  # "package.module:callable"
    params: dict = field(default_factory=dict)
    distribution: str | None = None  # the installed distribution that provides the factory, when known
    version: str | None = None
    folder: Path | None = None  # where a python factory's module was found, when not among the installed packages

    def describe(self) -> dict:
        """As JSON data: tuples and arrays as lists, TOML dates and times as ISO 8601 text."""
        return {"kind": self.kind, "factory": self.factory, "params": _as_json(self.params),
                "distribution": self.distribution, "version": self.version}


def _as_json(value):
    if isinstance(value, dict):
        return {str(k): _as_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_as_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return _as_json(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if hasattr(value, "isoformat"):  # datetime, date, time: what TOML can hold besides JSON's types
        return value.isoformat()
    return value


def make_controller(scenario, params: VesselParameters | None = None) -> Made:
    """Make the controller of a scenario's ``[controller]`` section (see the module docstring). Raises
    :class:`ScenarioError` with one line naming the key (or ``--controller``, for the override) when it cannot."""
    spec = scenario.controller
    source = None if spec.origin else scenario.source  # an option's problem is not the file's
    folder = None
    if spec.kind == PYTHON:
        key, path = spec.origin or "controller.factory", spec.factory
        factory, folder = _import(path, scenario, key, source)
        dist = _distribution_of(path.partition(":")[0]) if folder is None else (None, None)
        name = f"factory {path!r}"
    else:
        key = spec.origin or "controller.kind"
        ep = _entry_points().get(spec.kind)
        if ep is None:
            raise ScenarioError([f"{key}: no controller named {spec.kind!r} is registered"
                                 f"{suggest(spec.kind, list(kinds()))}; registered: {', '.join(kinds())}"], source)
        path = ep.value
        name = f"kind {spec.kind!r} ({path})"
        try:
            factory = ep.load()
        except BaseException as exc:  # noqa: BLE001 - the plugin's import failed (SystemExit too): one line
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise ScenarioError([f"{key}: cannot load {name}: {_one_line(exc)}"], source) from None
        dist = (ep.dist.name, ep.dist.version) if ep.dist else (None, None)
    prefix = "controller" if spec.factory is None and _takes_keys_directly(spec.kind) else "controller.params"
    _check_keywords(factory, spec.params, name, prefix, source)
    context = context_for(scenario, params)
    try:
        controller = factory(context, **spec.params)
    except BaseException as exc:  # noqa: BLE001 - a factory that raises is bad input, not a crash
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise ScenarioError([f"{key}: {name} raised {_one_line(exc)}"], source) from None
    missing = [m for m in ("reset", "act") if not callable(getattr(controller, m, None))]
    if missing:
        raise ScenarioError([f"{key}: {name} returned {type(controller).__name__!r}, which has no "
                             f"{' and no '.join(m + '()' for m in missing)} method (see controllers.base.Controller)"],
                            source)
    commands = commands_of(controller)
    if commands not in COMMANDS:
        raise ScenarioError([f"{key}: {name} declares commands = {commands!r}; expected one of "
                             f"{', '.join(map(repr, COMMANDS))}"], source)
    if commands == "actuators" and getattr(scenario.fleet, "actuators", "tau") != "thrusters":
        raise ScenarioError([f"{key}: {name} commands the actuators directly (commands = 'actuators'), which needs "
                             'fleet.actuators = "thrusters"'], source)
    return Made(controller, spec.kind, path, dict(spec.params), *dist, folder=folder)


#: What a controller's ``act`` returns, as it declares with its attribute ``commands``: body-frame tau (N, 3), the
#: default, or thruster commands (N, 5) [n1, n2, n3, delta1, delta2] (``fleet.actuators = "thrusters"`` only).
COMMANDS = ("tau", "actuators")


def commands_of(controller) -> str:
    """What ``controller.act`` returns (:data:`COMMANDS`): its declared ``commands``, else ``"tau"``."""
    return getattr(controller, "commands", "tau")


def output_width(controller) -> int:
    """The columns of ``controller.act``'s (N, columns) output: 5 for thruster commands, else 3."""
    return 5 if commands_of(controller) == "actuators" else 3


def _takes_keys_directly(kind: str) -> bool:
    from harness.scenarios.scenario import BUNDLED_KINDS

    return kind in BUNDLED_KINDS


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def search_folders(scenario) -> list[Path]:
    """Where a ``python`` factory's module is looked for after the installed packages: the folders of
    ``controller.path`` (relative to the scenario file), the scenario file's folder, the current folder."""
    base = Path(scenario.source).resolve().parent if scenario.source else Path.cwd()
    return [(base / p).resolve() for p in scenario.controller.path] + [base, Path.cwd().resolve()]


def _import(path: str, scenario, key: str, source):
    """The object at ``package.module:callable``, and the folder of :func:`search_folders` its module came from
    (None when it came from the installed packages). The folders are appended to ``sys.path``."""
    module_name, _, attribute = path.partition(":")
    folders = search_folders(scenario)
    for folder in folders:
        if str(folder) not in sys.path:
            sys.path.append(str(folder))
    try:
        obj = importlib.import_module(module_name)
    except BaseException as exc:  # noqa: BLE001 - including SystemExit from the module's top level
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise ScenarioError([f"{key}: cannot import {path!r}: {_one_line(exc)}"], source) from None
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise ScenarioError([f"{key}: cannot import {path!r}: module {module_name!r} has no attribute "
                                 f"{attribute!r}"], source)
        obj = getattr(obj, part)
    if not callable(obj):
        raise ScenarioError([f"{key}: {path!r} is of type {type(obj).__name__}, not a callable factory"], source)
    top = sys.modules.get(module_name.split(".")[0])
    file = getattr(top, "__file__", None)
    found = None
    if file is not None:
        where = Path(file).resolve().parent
        where = where.parent if Path(file).name == "__init__.py" else where
        found = next((f for f in folders if f == where), None)
    return obj, found


def _distribution_of(module_name: str) -> tuple[str | None, str | None]:
    """The installed distribution that provides a top-level module, and its version, when one is known."""
    top = module_name.split(".")[0]
    names = importlib.metadata.packages_distributions().get(top) or []
    if not names:
        return None, None
    try:
        return names[0], importlib.metadata.version(names[0])
    except importlib.metadata.PackageNotFoundError:
        return names[0], None


def _check_keywords(factory, params: dict, name: str, prefix: str, source) -> None:
    """The scenario's keywords must fit the factory's signature: named keywords it does not take, and keywords it
    needs but is not given, are reported by key before the factory is called."""
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):  # a builtin or C callable: let the call itself decide
        return
    parameters = list(signature.parameters.values())[1:]  # the first is the context
    accepts_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters)
    named = {p.name: p for p in parameters if p.kind in (inspect.Parameter.KEYWORD_ONLY,
                                                         inspect.Parameter.POSITIONAL_OR_KEYWORD)}
    problems = []
    if not accepts_any:
        for key in params:
            if key not in named:
                takes = ", ".join(named) or "no keywords"
                problems.append(f"{prefix}.{key}: not a keyword of {name}{suggest(key, list(named))} (it takes: {takes})")
    for p in named.values():
        if p.default is inspect.Parameter.empty and p.name not in params:
            problems.append(f"{prefix}.{p.name}: missing: a keyword that {name} needs")
    if problems:
        raise ScenarioError(problems, source)
