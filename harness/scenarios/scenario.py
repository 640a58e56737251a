"""Scenario files: the typed :class:`Scenario` a run is made from, and how a file becomes one.

Every field is declared once, in :data:`harness.scenarios.fields.FIELDS`, with its type, unit, default and meaning,
and read by the schema engine (:mod:`harness.scenarios.schema`). The controller's ``[controller.params]`` are
checked against what its factory declares (:mod:`harness.scenarios.registry`). After the single fields,
:func:`parse` checks what they must satisfy together: multiples of the timestep, the geometry of Definition 2, and
the paper's conditions (:mod:`harness.scenarios.conditions`) for every controller that closes the loop.

Errors name the TOML key path (``fleet.initial_eta[3]``), one line per problem, and are raised together as a
:class:`ScenarioError`. Nothing in a file is evaluated as an expression: values are TOML data, read with the
standard library's ``tomllib``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.judge import claims as claim_rules
from harness.judge.requirements import Requirement
from harness.judge.signals import Facts
from harness.scenarios import conditions, registry
from harness.scenarios.fields import FIELDS, REQUIRED_SECTIONS, SECTIONS
from harness.scenarios.schema import FACTORY, ScenarioError, check_multiple, read, suggest
from harness.truth.geometry import pairs_within
from harness.truth.params import MODELS

__all__ = ["Scenario", "ScenarioError", "ControllerSpec", "parse", "load", "with_controller", "with_vessels"]


@dataclass(frozen=True)
class Physics:
    timestep: float
    integrator: str
    control_period: float
    record_period: float
    contacts: bool
    hydrodynamics: str = "native"
    actuation: str = "actuators"


@dataclass(frozen=True)
class Fleet:
    model: str
    initial_eta: np.ndarray  # (N, 3)
    initial_nu: np.ndarray  # (N, 3)
    collision_distance: float = 1.255  # L, m
    danger_radius: float = 2.0  # r, m
    communication_radius: float | None = None  # R, m
    thrust_limits: np.ndarray | None = None  # (3,) N, N, N m
    actuators: str = "tau"  # "tau" or "thrusters"
    thrusters: dict = field(default_factory=dict)  # allocation and the time constants and limit, when thrusters

    @property
    def n(self) -> int:
        return len(self.initial_eta)


@dataclass(frozen=True)
class Section:
    """A section selected by ``kind``, with the validated keys of that kind."""

    kind: str
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class ControllerSpec:
    """The ``[controller]`` section: which registered kind (or, for ``python``, which factory) and its parameters.

    ``params`` are ``[controller.params]`` validated against the factory's declaration, every declared parameter
    filled in with its default (as written when the scenario was read with ``resolve=False``).
    """

    kind: str
    params: dict = field(default_factory=dict)
    factory: str | None = None  # "package.module:callable", for kind = "python"
    path: tuple[str, ...] = ()  # folders to import the factory's module from, for kind = "python"
    origin: str | None = None  # "--controller" when the command line chose it (problems are reported under it)
    closed_loop: bool = True  # whether it closes the loop, as its factory declares: the paper's conditions apply
    needs_target: bool = False  # whether its factory declares that it needs the scenario's [target]
    written: dict = field(default_factory=dict)  # [controller.params] as the document wrote them (TOML data)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration: float
    seed: int
    physics: Physics
    fleet: Fleet
    target: Section | None  # kind = the path; params include radius
    controller: ControllerSpec
    disturbance: Section
    current: Section = field(default_factory=lambda: Section("none", {}))  # [current]: the ocean current
    waves: Section = field(default_factory=lambda: Section("none", {}))  # [waves]: the sea state
    sensors: dict = field(default_factory=lambda: {"eta_sigma": np.zeros(3), "nu_sigma": np.zeros(3)})
    links: dict = field(default_factory=lambda: {"delay": 0.0, "drop_probability": 0.0, "drop_burst": None,
                                                 "eta_sigma": np.zeros(3), "nu_sigma": np.zeros(3)})
    verdicts: dict = field(default_factory=lambda: {"settle_time": 30.0, "region_tolerance": 0.1, "bound": 1e9,
                                                    "growth_factor": 1.25, "growth_window": 30.0,
                                                    "growth_windows": 10, "growth_fast_factor": 4.0,
                                                    "growth_alpha": 0.01, "region_window": 10.0})
    truth: dict = field(default_factory=lambda: {"mass": 1.0, "added_mass": 1.0, "linear_damping": 1.0,
                                                 "nonlinear_damping": 1.0})  # factors on the truth model ([truth])
    source: str | None = None
    warnings: tuple[str, ...] = ()  # problems that do not stop a run (Assumption 5 at the danger radius)
    claims: tuple[str, ...] | None = None  # [verdicts] claims: the claims narrowed on purpose (None: all that apply)
    requirements: tuple[Requirement, ...] = ()  # [[requirements]]: STL formulas judged beside the claims
    time_limit: float | None = None  # s of wall time the run may take (None: no limit); the fault timeout past it

    def with_duration(self, duration: float) -> "Scenario":
        """The same scenario with another duration (``--duration``), validated like the file's."""
        if not (math.isfinite(duration) and duration > 0):
            problems = [f"--duration: must be a positive number of seconds, got {duration!r}"]
        else:
            problems = check_multiple(duration, self.physics.control_period, "--duration", "physics.control_period")
        if not problems and self.requirements:  # a formula that looks past the new end cannot be judged
            fleet = self.fleet
            problems = [f"--duration: {q}" for q in _requirement_problems(
                self.requirements, fleet.initial_eta, fleet.communication_radius, self.target is not None,
                fleet.thrust_limits, self.physics.control_period, float(duration))]
        if problems:  # the option's problem, not the file's
            raise ScenarioError(problems, self.source)
        return dataclasses.replace(self, duration=float(duration))

    def with_timestep(self, timestep: float, key: str = "--timesteps") -> "Scenario":
        """The same scenario with another physics timestep (the convergence study), validated like the file's: the
        control period and the disturbance's sampling period must stay multiples of it."""
        problems = [] if math.isfinite(timestep) and timestep > 0 else [
            f"physics.timestep: must be a positive number of seconds, got {timestep!r}"]
        if not problems:
            problems = check_multiple(self.physics.control_period, timestep, "physics.control_period",
                                      "physics.timestep")
            if "period" in self.disturbance.params:
                problems += check_multiple(self.disturbance.params["period"], timestep, "disturbance.period",
                                           "physics.timestep")
            if "period" in self.current.params:
                problems += check_multiple(self.current.params["period"], timestep, "current.period",
                                           "physics.timestep")
            if "period" in self.waves.params:
                problems += check_multiple(self.waves.params["period"], timestep, "waves.period",
                                           "physics.timestep")
        if problems:  # the study's timestep is the option's (--timesteps, --reference), not the file's
            raise ScenarioError([f"{key} {timestep!r}: {p}" for p in problems], self.source)
        return dataclasses.replace(self, physics=dataclasses.replace(self.physics, timestep=float(timestep)))

    def with_time_limit(self, limit: float | None, key: str = "--time-limit") -> "Scenario":
        """The same scenario with another time limit (``--time-limit``, s of wall time; None: no limit), validated
        like the file's."""
        if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, float))
                                  or not (math.isfinite(limit) and limit > 0)):
            raise ScenarioError([f"{key}: expected a positive number of seconds, got {limit!r}"], self.source)
        return dataclasses.replace(self, time_limit=None if limit is None else float(limit))

    def with_seed(self, seed: int, key: str = "--seed") -> "Scenario":
        """The same scenario with another seed (``--seed``, or ``key``), validated like the file's."""
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError([f"{key}: expected an integer >= 0, got {seed!r}"], self.source)
        return dataclasses.replace(self, seed=seed)


def parse(document: dict, *, source: str | None = None, default_name: str = "scenario", origin: str | None = None,
          resolve: bool = True) -> Scenario:
    """Validate a TOML document (already parsed into dicts) and return the :class:`Scenario`.

    With ``resolve`` (the default) the controller's factory is found and ``[controller.params]`` is checked against
    its declaration; ``origin`` (``--controller``) names who chose the controller in its problems. ``resolve=False``
    reads the scenario as data, without loading the code under test (a run folder's copy, read back for a figure):
    the parameters stay as written and the paper's conditions, checked when it ran, are not checked again."""
    try:
        values = read(document, FIELDS, SECTIONS, REQUIRED_SECTIONS, source)
    except ScenarioError as exc:
        problems = _moved_keys(document, exc.problems, source)
        traced = None
        if resolve and not any(p.startswith("controller") for p in problems):
            more, traced = _params_problems(document, source, origin)  # every problem at once, the parameters' too
            problems += more
        raise _traced(ScenarioError(problems, source), traced) from None
    return _assemble(values, [], source, default_name, origin, resolve)


def _traced(exc: ScenarioError, cause: ScenarioError | None) -> ScenarioError:
    """``exc`` with the user's traceback of ``cause`` (the controller's import or factory raised), when it has one."""
    if cause is not None and cause.user_traceback is not None:
        exc.user_traceback, exc.full_traceback, exc.where = cause.user_traceback, cause.full_traceback, cause.where
    return exc


def _params_problems(document: dict, source, origin) -> tuple[list[str], ScenarioError | None]:
    """The problems of ``[controller.params]`` against the declaration, when the rest of [controller] is right, and
    the error that said them (it may carry the user's traceback)."""
    table = document.get("controller")
    try:
        found = registry.find_in(table, source, origin)
        registry.validate(registry.declared(found.factory), table.get("params"), found.name, source,
                          registry.key_of(table["kind"], origin))
    except ScenarioError as exc:
        return exc.problems, exc
    return [], None


#: The keys of [controller] itself; anything else under it is a parameter written in the wrong place.
CONTROLLER_KEYS = ("kind", "factory", "path", "params")


def _moved_keys(document, problems: list[str], source: str | None = None) -> list[str]:
    """Keys written directly under [controller] (the old place of the bundled controllers' parameters): say where
    they go now, and for a parameter the controller declares, that it moved."""
    table = document.get("controller") if isinstance(document, dict) else None
    if not isinstance(table, dict):
        return problems
    takes: list[str] = []
    try:
        kind = table.get("kind")
        found = registry.find_in(table, source)
        takes = registry.declared(found.factory).names()
        kind = found.path if kind == registry.PYTHON else kind  # `controllers --params` takes a factory's path too
    except Exception:  # noqa: BLE001 - the kind or factory is itself wrong, and reported
        kind = None
    out = []
    for p in problems:
        key = p.partition(":")[0].removeprefix("controller.")
        if p.startswith("controller.") and "unknown key" in p and "." not in key and key not in CONTROLLER_KEYS:
            if key in takes:
                p = (f"controller.{key}: moved: a controller's parameters are in [controller.params] now; write "
                     f"controller.params.{key} (see: cybership-harness controllers --params {kind})")
            else:
                p += "; a controller's parameters go in [controller.params]"
        out.append(p)
    return out


def _assemble(values: dict, problems: list[str], source, default_name, origin=None, resolve=True) -> Scenario:
    v = values
    timestep = v["physics.timestep"]
    control_period = v["physics.control_period"] if v["physics.control_period"] is not None else timestep
    problems += check_multiple(control_period, timestep, "physics.control_period", "physics.timestep")
    problems += check_multiple(v["physics.record_period"], control_period, "physics.record_period", "physics.control_period")
    problems += check_multiple(v["duration"], control_period, "duration", "physics.control_period")
    eta, lattice = v["fleet.initial_eta"], v["fleet.lattice"]
    if (eta is None) == (lattice is None):
        problems.append("fleet.initial_eta: give exactly one of fleet.initial_eta and fleet.lattice")
        raise ScenarioError(problems, source)
    if lattice is not None:
        eta = lattice_poses(lattice["count"], lattice["spacing"])
    n = len(eta)
    nu = v["fleet.initial_nu"]
    if nu is None:
        nu = np.zeros((n, 3))
    elif len(nu) != n:
        problems.append(f"fleet.initial_nu: expected {n} rows (one per vessel in fleet.initial_eta), got {len(nu)}")
    for key in ("disturbance.force", "disturbance.mean", "disturbance.sigma"):
        arr = v.get(key)
        if arr is not None and arr.ndim == 2 and len(arr) != n:
            problems.append(f"{key}: expected 3 numbers or {n} rows (one per vessel), got {len(arr)} rows")
    sigma = v.get("disturbance.sigma")
    if sigma is not None and np.any(sigma < 0):
        problems.append("disturbance.sigma: standard deviations must be >= 0")
    if "disturbance.period" in v:
        problems += check_multiple(v["disturbance.period"], timestep, "disturbance.period", "physics.timestep")
    if "current.period" in v:
        problems += check_multiple(v["current.period"], timestep, "current.period", "physics.timestep")
    if "waves.period" in v:
        problems += check_multiple(v["waves.period"], timestep, "waves.period", "physics.timestep")
        tp, scale = v.get("waves.peak_period"), v.get("waves.scale")
        model_tp = tp / math.sqrt(scale) if isinstance(tp, float) and isinstance(scale, float) else math.inf
        if v["waves.period"] > model_tp / 20.0:
            problems.append(f"waves.period: at most a twentieth of the model-scale peak period Tp / sqrt(scale) = "
                            f"{model_tp:.4g} s, so that the waves are resolved; got {v['waves.period']!r}")
    if v.get("links.delay"):
        problems += check_multiple(v["links.delay"], control_period, "links.delay", "physics.control_period")
    p_drop, burst = v.get("links.drop_probability", 0.0), v.get("links.drop_burst")
    if p_drop >= 1.0:
        problems.append(f"links.drop_probability: must be < 1 (every message lost is no link), got {p_drop!r}")
    elif burst is not None and burst >= 1.0 and p_drop > burst / (burst + 1.0):
        problems.append(f"links.drop_probability: at most drop_burst / (drop_burst + 1) = {burst / (burst + 1):.4g} "
                        f"for bursts of {burst:g} steps on average, got {p_drop!r}")
    if burst is not None and burst < 1.0:
        problems.append(f"links.drop_burst: a mean burst is at least 1 step, got {burst!r}")
    for key in ("sensors.eta_sigma", "sensors.nu_sigma", "links.eta_sigma", "links.nu_sigma"):
        if key in v and np.any(np.asarray(v[key]) < 0):
            problems.append(f"{key}: standard deviations must be >= 0")
    for i, comp in enumerate(v.get("disturbance.components") or []):
        for key in ("amplitude", "phase"):
            arr = comp[key]
            if arr.ndim == 2 and len(arr) != n:
                problems.append(f"disturbance.components[{i}].{key}: expected 3 numbers or {n} rows, got {len(arr)} rows")
    L = v["fleet.collision_distance"] if v["fleet.collision_distance"] is not None else MODELS[v["fleet.model"]].length
    r, R = v["fleet.danger_radius"], v["fleet.communication_radius"]
    if not L < r:
        problems.append(f"fleet.danger_radius: must exceed the collision distance L = {L!r} (Definition 2), got {r!r}")
    if R is not None and not r < R:
        problems.append(f"fleet.communication_radius: must exceed the danger radius r = {r!r} (Definition 2), got {R!r}")
    problems += _angles(v, eta if lattice is None else None)
    limits = v["fleet.thrust_limits"]
    if limits is not None and np.any(np.asarray(limits) <= 0):
        problems.append(f"fleet.thrust_limits: every limit must be > 0 (N, N, N m), got {list(limits)}")
    thrusters = v["fleet.actuators"] == "thrusters"
    traced = None
    try:
        controller = _controller(v, source, origin, resolve)
    except ScenarioError as exc:
        if origin is not None and exc.source is None:
            raise  # the option's problem (--controller), not the file's
        problems += exc.problems
        traced = exc
        controller = ControllerSpec(v["controller.kind"], {}, v.get("controller.factory"), (), origin)
    segments = controller.params.get("segments") if resolve and controller.kind == "open_loop" else None
    if (isinstance(segments, list) and segments and isinstance(segments[0], (list, tuple))
            and len(segments[0][1]) == 5 and not thrusters):
        problems.append('controller.params.segments[0].command: commands drive thrusters; set fleet.actuators = '
                        '"thrusters" (or give tau)')
    gamma = v.get("waves.peak_enhancement")
    if gamma is not None and not 1.0 <= gamma <= 7.0:
        problems.append(f"waves.peak_enhancement: JONSWAP's gamma is between 1 and 7, got {gamma!r}")
    if thrusters and v["physics.actuation"] == "callback":
        problems.append('physics.actuation: "callback" applies an ideal tau; thrusters are MuJoCo actuators (use '
                        '"actuators")')
    closed_loop = controller.closed_loop
    has_target = "target.path" in v
    if controller.needs_target and not has_target:
        who = (f"--controller {controller.factory or controller.kind}" if origin else
               f"controller.kind = {controller.kind!r}" + (f" ({controller.factory})" if controller.factory else ""))
        problems.append(f"target: missing section [target], which {who} needs")
    if has_target and v["target.radius"] == "auto":
        if lattice is None:
            problems.append('target.radius: "auto" needs fleet.lattice (give a number for fleet.initial_eta)')
        else:
            cell = max(lattice["spacing"], r)  # the lattice cell, and at least the danger radius (Assumption 5)
            v["target.radius"] = cell * math.sqrt(n / math.pi) + (R if R is not None else r)
    warnings: list[str] = []
    if not problems and resolve:  # the cross-field conditions need the single fields to be right
        problems += conditions.initial_spacing(eta, L, lattice)
        if closed_loop and R is not None:
            problems += conditions.initial_graph(eta, R, lattice)
        if closed_loop and has_target:
            errors, warnings = conditions.region_room(n, v["target.radius"], L, r)
            problems += errors
    needs = claim_rules.needs(n, R is not None, has_target, closed_loop)
    for i, claim in enumerate(v.get("verdicts.claims") or ()):  # a claim the scenario cannot make
        if not needs[claim][0]:
            problems.append(f"verdicts.claims[{i}]: {claim} needs {needs[claim][1]}")
    if has_target:
        path = v["target.path"]
        if path == "sinusoid" and v["target.speed"] == 0:
            problems.append("target.speed: a sinusoid needs speed != 0, or its heading atan2(y', x') is undefined")
        if path == "line" and v["target.speed"] < 0:
            problems.append("target.speed: must be >= 0 for a line (set heading for the direction)")
        if path == "circle" and v["target.omega"] == 0:
            problems.append("target.omega: a circle needs omega != 0 (use path = 'stationary' for a fixed target)")
    requirements = tuple(Requirement(r["name"], r["formula"], r["description"], guide=r.get("guide", False))
                         for r in v.get("requirements") or ())
    problems += _requirement_problems(requirements, eta, R, has_target, limits, control_period, v["duration"])
    if problems:
        raise _traced(ScenarioError(problems, source), traced)

    def section(name: str, selector: str = "kind") -> Section:
        kind = v[f"{name}.{selector}"]
        params = {f.name: v[f.key] for f in FIELDS if f.section == name and f.name != selector and f.key in v}
        return Section(kind, params)

    return Scenario(
        name=v["name"] if v["name"] is not None else default_name,
        description=v["description"],
        duration=v["duration"],
        seed=v["seed"],
        physics=Physics(timestep, v["physics.integrator"], control_period, v["physics.record_period"],
                        v["physics.contacts"], v["physics.hydrodynamics"], v["physics.actuation"]),
        fleet=Fleet(v["fleet.model"], eta, nu, L, r, R, None if limits is None else np.asarray(limits, float),
                    v["fleet.actuators"],
                    {k: v[f"fleet.{k}"] for k in ("allocation", "propeller_time_constant", "rudder_time_constant",
                                                  "bow_thruster_limit")} if thrusters else {}),
        target=section("target", "path") if has_target else None,
        controller=controller,
        disturbance=section("disturbance"),
        current=section("current"),
        waves=section("waves"),
        sensors={k: np.asarray(v[f"sensors.{k}"], float) for k in ("eta_sigma", "nu_sigma")},
        links={k: (np.asarray(v[f"links.{k}"], float) if k.endswith("sigma") else
                   None if v[f"links.{k}"] is None else float(v[f"links.{k}"]))
               for k in ("delay", "drop_probability", "drop_burst", "eta_sigma", "nu_sigma")},
        verdicts={k: v[f"verdicts.{k}"] for k in ("settle_time", "region_tolerance", "bound", "growth_factor",
                                                   "growth_window", "growth_windows", "growth_fast_factor",
                                                   "growth_alpha", "region_window")},
        truth={k: v[f"truth.{k}"] for k in ("mass", "added_mass", "linear_damping", "nonlinear_damping")},
        source=source,
        warnings=tuple(warnings),
        claims=v.get("verdicts.claims"),
        time_limit=v["time_limit"],
        requirements=requirements,
    )


def signal_facts(n: int, eta, R, has_target: bool, limits) -> Facts:
    """What a scenario offers its signals (:class:`harness.judge.signals.Facts`): its initial links G are the pairs
    within R at t = 0 (eq. (5))."""
    links = () if R is None else tuple(map(tuple, pairs_within(np.asarray(eta)[:, :2], R).tolist()))
    return Facts(n, has_target, links, None if limits is None else tuple(float(x) for x in limits))


def _requirement_problems(requirements, eta, R, has_target, limits, period, duration) -> list[str]:
    """One line per requirement that cannot be judged on this scenario (``requirements[i].formula: ...``), and
    names taken by a claim."""
    if not requirements:
        return []
    from harness.judge.requirements import RequirementError, compile_requirement

    facts = signal_facts(len(eta), eta, R, has_target, limits)
    out, seen = [], {}
    for i, req in enumerate(requirements):
        if req.name in seen:
            out.append(f"requirements[{i}].name: {req.name!r} is the name of requirements[{seen[req.name]}] too")
        seen.setdefault(req.name, i)
        if req.name in claim_rules.CLAIMS or req.name == "information_structure":
            out.append(f"requirements[{i}].name: {req.name!r} is a verdict of the harness's own; choose another name")
            continue
        try:
            compile_requirement(req, facts, period, duration)
        except RequirementError as exc:
            out.append(f"requirements[{i}].formula: {exc}")
    return out


def _controller(v: dict, source, origin, resolve) -> ControllerSpec:
    """The [controller] section: its factory found and its parameters validated against the declaration."""
    kind, factory, path = v["controller.kind"], v.get("controller.factory"), tuple(v.get("controller.path") or ())
    params = dict(v.get("controller.params") or {})
    if not resolve:
        return ControllerSpec(kind, params, factory, path, origin)
    found = registry.find(kind, factory, path, source, origin)
    declared = registry.declared(found.factory)
    params = registry.validate(declared, params, found.name, None if origin else source, registry.key_of(kind, origin))
    d = declared.declaration
    written = dict(v.get("controller.params") or {})
    return ControllerSpec(kind, params, factory, path, origin, d.closes_loop, d.needs_target, written)


def _angles(v: dict, eta) -> list[str]:
    """Angles beyond a full turn, refused: every field in rad, and the headings of ``fleet.initial_eta``. A heading
    of 90 is degrees written where radians are read (90 rad is 14 turns and a bit)."""
    problems = []
    turn = 2.0 * math.pi
    for f in FIELDS:
        if f.unit == "rad" and f.type == "float" and isinstance(v.get(f.key), float) and abs(v[f.key]) > turn + 1e-12:
            problems.append(f"{f.key}: {v[f.key]!r} is beyond 2 pi: angles are in radians "
                            f"({v[f.key]!r} degrees would be {math.radians(v[f.key]):.6g})")
    if eta is not None:
        for i, row in enumerate(np.asarray(eta, float)):
            if abs(row[2]) > turn + 1e-12:
                problems.append(f"fleet.initial_eta[{i}][2]: psi = {float(row[2])!r} is beyond 2 pi: angles are in radians "
                                f"({float(row[2])!r} degrees would be {math.radians(row[2]):.6g})")
    return problems


def lattice_poses(count: int, spacing: float) -> np.ndarray:
    """eta of ``count`` vessels on a square lattice centred on the origin, heading 0: (count, 3)."""
    side = int(math.ceil(math.sqrt(count)))
    k = np.arange(count)
    offset = spacing * (side - 1) / 2.0
    return np.stack([spacing * (k % side) - offset, spacing * (k // side) - offset, np.zeros(count)], axis=1)


def with_vessels(document: dict, count: int, source: str | None = None) -> dict:
    """The document with ``fleet.lattice.count`` set (``--vessels``)."""
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ScenarioError([f"--vessels: expected an integer >= 1, got {count!r}"], source)
    fleet = document.get("fleet")
    if not isinstance(fleet, dict) or not isinstance(fleet.get("lattice"), dict):
        raise ScenarioError(["--vessels: the scenario has no fleet.lattice to size"], source)
    document = {**document, "fleet": {**fleet, "lattice": {**fleet["lattice"], "count": count}}}
    return document


def with_controller(document: dict, controller: str, source: str | None = None) -> tuple[dict, list[str]]:
    """The document with its controller replaced (``--controller``): ``package.module:callable`` (kind python) or a
    registered name, and the keys of the file's ``[controller.params]`` that the new controller does not take: it
    keeps those it declares (all of them, for a factory that takes any keywords). ``source`` is the scenario file
    (a python factory is looked for beside it)."""
    table = document.get("controller") if isinstance(document.get("controller"), dict) else {}
    if FACTORY.fullmatch(controller):
        new = {"kind": registry.PYTHON, "factory": controller}
    elif controller in registry.kinds() and controller != registry.PYTHON:
        new = {"kind": controller}
    else:
        names = [k for k in registry.kinds() if k != registry.PYTHON]
        raise ScenarioError([f"--controller: expected 'package.module:callable' or a registered name "
                             f"({', '.join(names)}), got {controller!r}{suggest(controller, names)}"])
    params = table.get("params")
    dropped: list[str] = []
    found = registry.find(new["kind"], new.get("factory"), (), source, origin="--controller")  # or one line, now
    if isinstance(params, dict) and params:
        _check_own_params(table, source)  # a typo in the file is the file's problem, whatever runs instead
        declared = registry.declared(found.factory)
        kept = params if declared.open else {k: x for k, x in params.items() if k in declared.names()}
        dropped = [k for k in params if k not in kept]
        if kept:
            new["params"] = dict(kept)
    return {**document, "controller": new}, dropped


def _check_own_params(table: dict, source: str | None) -> None:
    """The file's [controller.params] against the file's own controller, when it can be found (the reason for
    ``--controller`` may be that it cannot): raises :class:`ScenarioError` with the file's problems."""
    try:
        found = registry.find_in(table, source)
    except ScenarioError:
        return
    registry.validate(registry.declared(found.factory), table.get("params"), found.name, source,
                      registry.key_of(table.get("kind")))


#: The top-level key by which a scenario file extends another: a bundled scenario's name, or a path relative to the
#: file. Only the overrides are written (:func:`extended`).
EXTENDS = "extends"
#: The key that selects what a table's other keys are, where it is not ``kind``: a table whose selector the file
#: changes replaces the base's table instead of merging with it.
SELECTORS = {"target": "path"}


def read_document(path, _chain: tuple[Path, ...] = ()) -> tuple[dict, str]:
    """The parsed TOML document of a scenario file, with what it ``extends`` merged in (:func:`extended`), and its
    source name. Raises :class:`ScenarioError` (never another exception) when the file, or one it extends, cannot be
    read, is not TOML, is missing, or makes a cycle."""
    path = Path(path)
    document, source = _read_toml(path)
    if EXTENDS not in document:
        return document, source
    return extended(document, path, _chain), source


def extended(document: dict, path: Path, chain: tuple[Path, ...] = ()) -> dict:
    """The complete document of a scenario file that ``extends`` another: the base's document (itself extended),
    with the file's keys merged in. Tables merge key by key; anything else (numbers, strings, arrays, arrays of
    tables) replaces the base's. A table whose selector changes (``kind``; ``target.path``) replaces the base's
    table whole: a new kind's keys are not the old one's. ``name`` is not inherited (a run is named after its own
    file). The base's ``controller.path`` folders are made absolute, and a python factory is also looked for
    beside the base file. ``chain`` is the files extending this one, to find a cycle."""
    source = str(path)
    spec = document[EXTENDS]
    here = path.resolve()
    if not isinstance(spec, str) or not spec:
        raise ScenarioError([f"{EXTENDS}: expected a bundled scenario's name or a path relative to this file, got "
                             f"{spec!r}"], source)
    base_path = _base_path(spec, path)
    if base_path.resolve() in chain + (here,):
        names = " -> ".join(p.name for p in chain + (here, base_path.resolve()))
        raise ScenarioError([f"{EXTENDS}: {spec!r} makes a cycle ({names})"], source)
    try:
        base, _ = read_document(base_path, chain + (here,))
    except ScenarioError as exc:
        raise ScenarioError([f"{EXTENDS}: {spec!r}: {base_path}: {p}" for p in exc.problems], source) from None
    base.pop("name", None)
    controller = base.get("controller")
    if isinstance(controller, dict):
        folder = base_path.resolve().parent
        paths = controller.get("path")
        if isinstance(paths, list):
            controller["path"] = [str((folder / p).resolve()) if isinstance(p, str) else p for p in paths]
        if controller.get("kind") == registry.PYTHON and folder != here.parent:
            controller["path"] = list(controller.get("path") or []) + [str(folder)]
    over = {k: v for k, v in document.items() if k != EXTENDS}
    return merge(base, over)


#: Keys of which a scenario gives exactly one: an override that gives one drops the base's other.
EXCLUSIVE = {"fleet.initial_eta": "fleet.lattice", "fleet.lattice": "fleet.initial_eta"}


def merge(base: dict, over: dict, table: str = "") -> dict:
    """``over`` merged into ``base`` (a new dict; neither is changed): tables key by key, other values replaced. A
    table of ``over`` whose selector (:data:`SELECTORS`, else ``kind``) differs from the base's keeps only the base's
    keys that the new kind also takes (``target.radius`` across paths; nothing of another controller's); a key of
    :data:`EXCLUSIVE` drops the base's other (``fleet.initial_eta`` over a ``fleet.lattice``)."""
    import copy

    out = copy.deepcopy(base)
    for key, value in over.items():
        path = f"{table}.{key}" if table else key
        old = out.get(key)
        if path in EXCLUSIVE:
            other = EXCLUSIVE[path].partition(".")[2]
            out.pop(other, None)
        if isinstance(value, dict) and isinstance(old, dict):
            selector = SELECTORS.get(path, "kind")
            if selector in value and value[selector] != old.get(selector):
                kept = {} if path == "controller" else {k: v for k, v in old.items()
                                                        if k != selector and _applies(path, k, selector, value[selector])}
                out[key] = merge(kept, value, path)
            else:
                out[key] = merge(old, value, path)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _applies(section: str, key: str, selector: str, kind) -> bool:
    """Whether ``[section] key`` is a field of a section whose selector is ``kind`` (True for a key that is no
    field: it is reported as unknown)."""
    f = next((f for f in FIELDS if f.key == f"{section}.{key}"), None)
    if f is None or f.when is None or f.when[0] != f"{section}.{selector}":
        return True
    return kind in f.when[1]


def _inherited(problems: list[str], path: Path, merged: dict) -> list[str]:
    """The problems of a file that ``extends`` another, each whose key the file does not write itself (it came from
    a base) said as inherited, naming the file's ``extends``: the fix may be in the base, or an override here."""
    try:
        raw, _ = _read_toml(Path(path))
    except ScenarioError:
        return problems
    if EXTENDS not in raw:
        return problems
    out = []
    for p in problems:
        key = p.partition(":")[0]
        parts = [k for k in re.split(r"\[\d+\]|\.", key) if k]
        if parts and not key.startswith("--") and _has(merged, parts) and not _has(raw, parts):
            p += f" (inherited: extends = {raw[EXTENDS]!r})"
        out.append(p)
    return out


def _has(document, parts: list[str]) -> bool:
    node = document
    for part in parts:
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _base_path(spec: str, path: Path) -> Path:
    """The file ``extends = spec`` names: a file beside ``path`` (or a relative path from its folder), else a bundled
    scenario's name. Raises :class:`ScenarioError` naming ``extends`` when it is neither."""
    from harness.resources import bundled_scenarios

    candidate = path.parent / spec
    if candidate.is_file():
        return candidate
    bundled = bundled_scenarios()
    if spec in bundled:
        return bundled[spec]
    if not candidate.suffix and candidate.with_suffix(".toml").is_file():
        return candidate.with_suffix(".toml")
    raise ScenarioError([f"{EXTENDS}: {spec!r} is neither a file beside this one ({candidate}) nor a bundled "
                         f"scenario{suggest(spec, list(bundled))}; bundled: {', '.join(bundled)}"], str(path))


def _read_toml(path: Path) -> tuple[dict, str]:
    """The TOML document of a file as written (nothing merged), and its source name."""
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(["no such file"], source) from None
    except IsADirectoryError:
        raise ScenarioError(["is a folder, not a scenario file"], source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([f"cannot read: {exc}"], source) from None
    try:
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"not valid TOML: {exc}"], source) from None


def param_option(text: str) -> tuple[str, object]:
    """``--param KEY=VALUE``: the parameter's name and its value, read as a TOML value (``2``, ``0.5``,
    ``[2.0, 2.0, 0.5]``, ``true``, ``"smooth"``), or as text when it is not one (``smooth``). Raises
    :class:`ScenarioError` (one line under ``--param``) when it is not KEY=VALUE."""
    import re

    key, eq, value = text.partition("=")
    key = key.strip()
    if not eq or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
        raise ScenarioError([f"--param {text}: expected KEY=VALUE, a parameter's name and its value (k1=2)"])
    try:
        return key, tomllib.loads(f"value = {value.strip()}")["value"]
    except tomllib.TOMLDecodeError:
        return key, value.strip()


def params_as_toml(spec: ControllerSpec) -> tuple[dict, list[str]]:
    """A controller's effective parameters as a ``[controller.params]`` table that reads back to them: those the
    document gave as it wrote them (a table stays a table), every other one at its default (tuples as lists); and
    the names of those whose value is None ("not set": TOML has no None, and leaving them out gives None again)."""
    params = spec.params
    def plain(value):
        if isinstance(value, dict):
            return {str(k): plain(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        return value.tolist() if hasattr(value, "tolist") else value

    table = {k: spec.written[k] if k in spec.written else plain(v) for k, v in params.items() if v is not None}
    return table, sorted(k for k, v in params.items() if v is None)


def with_params(document: dict, params: dict) -> dict:
    """The document with ``[controller.params]`` keys set (``--param``)."""
    if not params:
        return document
    table = document.get("controller") if isinstance(document.get("controller"), dict) else {}
    old = table.get("params") if isinstance(table.get("params"), dict) else {}
    return {**document, "controller": {**table, "params": {**old, **params}}}


def _as_options(exc: ScenarioError, params: dict) -> ScenarioError:
    """The problems of the parameters given by ``--param``, said under ``--param KEY`` (the option's, not the
    file's)."""
    if not params:
        return exc
    out = []
    for p in exc.problems:
        key = p.partition(":")[0]
        name = key.removeprefix(f"{registry.PARAMS}.").partition("[")[0]
        if key.startswith(f"{registry.PARAMS}.") and name in params:
            p = f"--param {name}{key.removeprefix(f'{registry.PARAMS}.{name}')}:{p.partition(':')[2]}"
        out.append(p)
    return _traced(ScenarioError(out, exc.source), exc)


def check_params(document: dict, params: dict, source: str | None = None) -> None:
    """``--param`` values checked against the declaration of the document's controller, before any run (a
    campaign's runs would otherwise each be refused): raises :class:`ScenarioError`, the problems under
    ``--param KEY``."""
    if not params:
        return
    table = with_params(document, params)["controller"]
    try:
        found = registry.find_in(table, source)
        registry.validate(registry.declared(found.factory), table.get("params"), found.name, source,
                          registry.key_of(table.get("kind")))
    except ScenarioError as exc:
        raise _as_options(exc, params) from None


def load(path, *, vessels: int | None = None, controller: str | None = None, params: dict | None = None) -> Scenario:
    """Read and validate a scenario file, with the ``--vessels``, ``--controller`` and ``--param`` overrides applied
    to the document (a parameter of the file's that the new controller does not take is left out, with a warning).
    Raises :class:`ScenarioError` (never another exception) on bad input."""
    try:
        return _load(path, vessels, controller, params or {})
    except ScenarioError as exc:
        raise _as_options(exc, params or {}) from None


def _load(path, vessels, controller, params) -> Scenario:
    document, source = read_document(path)
    try:
        return _load_document(path, document, source, vessels, controller, params)
    except ScenarioError as exc:
        raise _traced(ScenarioError(_inherited(exc.problems, Path(path), document), exc.source), exc) from None


def _load_document(path, document, source, vessels, controller, params) -> Scenario:
    if vessels is not None:
        document = with_vessels(document, vessels, source)
    if controller is None:
        return parse(with_params(document, params), source=source, default_name=Path(path).stem)
    problems = _moved_keys(document, [f"controller.{k}: unknown key" for k in (document.get("controller") or {})
                                      if isinstance(document.get("controller"), dict) and k not in CONTROLLER_KEYS],
                           source)
    if problems:  # an old-style file is refused with or without --controller
        raise ScenarioError(problems, source)
    document, dropped = with_controller(document, controller, source)
    scenario = parse(with_params(document, params), source=source, default_name=Path(path).stem, origin="--controller")
    notes = tuple(f"--controller: controller.params.{k} of the file is not a parameter of {controller}: left out"
                  for k in dropped)
    return dataclasses.replace(scenario, warnings=scenario.warnings + notes)
