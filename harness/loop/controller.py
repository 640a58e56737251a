"""The controller under test, made for a run: what its factory is told, the call, and what it must return.

The factory is the one the scenario names, found by :mod:`harness.scenarios.registry`, and is called as
``factory(context, **params)`` with the :class:`controllers.base.ControllerContext` of the scenario
(:func:`context_for`) and the parameters the scenario's ``[controller.params]`` gave, validated against the
factory's declaration (every declared one filled in). A factory that raises, or returns something without
``reset`` and ``act``, is bad input: a :class:`harness.scenarios.schema.ScenarioError` of one line naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controllers.base import ControllerContext, NominalModel
from harness.scenarios import registry
from harness.scenarios.schema import ScenarioError
from harness.truth.params import MODELS, VesselParameters

#: What a controller's ``act`` returns, as it declares with its attribute ``commands``: body-frame tau (N, 3), the
#: default, or thruster commands (N, 5) [n1, n2, n3, delta1, delta2] (``fleet.actuators = "thrusters"`` only).
COMMANDS = ("tau", "actuators")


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
    """Make the controller of a scenario's ``[controller]`` section. Raises :class:`ScenarioError` with one line
    naming the key (or ``--controller``, for the override) when it cannot."""
    spec = scenario.controller
    source = None if spec.origin else scenario.source  # an option's problem is not the file's
    key = registry.key_of(spec.kind, spec.origin)
    found = registry.find(spec.kind, spec.factory, spec.path, scenario.source, spec.origin)
    context = context_for(scenario, params)
    try:
        controller = found.factory(context, **spec.params)
    except BaseException as exc:  # noqa: BLE001 - a factory that raises is bad input, not a crash
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise ScenarioError([f"{key}: {found.name} raised {registry.one_line(exc)}"], source, error=exc) from None
    missing = [m for m in ("reset", "act") if not callable(getattr(controller, m, None))]
    if missing:
        raise ScenarioError([f"{key}: {found.name} returned {type(controller).__name__!r}, which has no "
                             f"{' and no '.join(m + '()' for m in missing)} method (see controllers.base.Controller)"],
                            source)
    commands = commands_of(controller)
    if commands not in COMMANDS:
        raise ScenarioError([f"{key}: {found.name} declares commands = {commands!r}; expected one of "
                             f"{', '.join(map(repr, COMMANDS))}"], source)
    if commands == "actuators" and getattr(scenario.fleet, "actuators", "tau") != "thrusters":
        raise ScenarioError([f"{key}: {found.name} commands the actuators directly (commands = 'actuators'), "
                             'which needs fleet.actuators = "thrusters"'], source)
    return Made(controller, spec.kind, found.path, dict(spec.params), found.distribution, found.version,
                folder=found.folder)


def commands_of(controller) -> str:
    """What ``controller.act`` returns (:data:`COMMANDS`): its declared ``commands``, else ``"tau"``."""
    return getattr(controller, "commands", "tau")


def output_width(controller) -> int:
    """The columns of ``controller.act``'s (N, columns) output: 5 for thruster commands, else 3."""
    return 5 if commands_of(controller) == "actuators" else 3
