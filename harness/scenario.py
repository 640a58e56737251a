"""Scenario files: the TOML schema, its validation, and the typed :class:`Scenario` a run is made from.

Every field is declared once, in :data:`FIELDS`, with its type, unit, default and meaning. Validation, the error
messages and the README's field table (``cybership-harness fields``) are all derived from that one list.

Errors name the TOML key path (``fleet.initial_eta[3]``), one line per problem, and are raised together as a
:class:`ScenarioError`. Unknown keys are rejected with the nearest valid key as a suggestion. Nothing in a file is
evaluated as an expression: values are TOML data, read with the standard library's ``tomllib``.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.potentials import VARIANTS, PotentialParams
from controllers.region_tracking import Gains
from harness.params import MODELS
from harness.target import PATHS

REQUIRED = object()
_INVALID = object()  # a value that failed validation (its problem is already reported)


class ScenarioError(Exception):
    """One or more problems with a scenario, each a line ``key.path: message``."""

    def __init__(self, problems: list[str], source: str | None = None):
        self.problems = list(problems)
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__("\n".join(prefix + p for p in self.problems))


@dataclass(frozen=True)
class Field:
    """One scenario key. ``when`` = (selector key, kinds) limits it to sections of those kinds."""

    key: str
    type: str  # float | int | str | bool | vec3 | rows3 | vec3_or_rows3 | segments | components
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    choices: tuple = ()
    positive: bool = False
    nonnegative: bool = False
    when: tuple[str, tuple[str, ...]] | None = None
    default_doc: str | None = None  # how the default reads in the docs, when it is derived

    @property
    def section(self) -> str:
        return self.key.rpartition(".")[0]

    @property
    def name(self) -> str:
        return self.key.rpartition(".")[2]


INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")  # as MJCF <option integrator=...> spells them
CONTROLLER_KINDS = ("open_loop", "region_tracking", "backstepping")
CLOSED_LOOP = ("region_tracking", "backstepping")
DISTURBANCE_KINDS = ("none", "constant", "sinusoidal", "gauss_markov")
SECTIONS = ("physics", "fleet", "target", "controller", "disturbance", "verdicts")
REQUIRED_SECTIONS = ("fleet", "controller")

_OL = ("controller.kind", ("open_loop",))
_CONST = ("disturbance.kind", ("constant",))
_SIN = ("disturbance.kind", ("sinusoidal",))
_GM = ("disturbance.kind", ("gauss_markov",))
_CL = ("controller.kind", CLOSED_LOOP)
_NN = ("controller.kind", ("region_tracking",))
_G = Gains()
_P = PotentialParams(r0=1.0, L=1.0, r=2.0, R=3.0)  # only its gain defaults are read

FIELDS: tuple[Field, ...] = (
    Field("name", "str", None, "", "scenario name, used in output", default_doc="the file name without .toml"),
    Field("description", "str", "", "", "free text shown in summaries"),
    Field("duration", "float", REQUIRED, "s", "simulated time; a multiple of physics.control_period", positive=True),
    Field("seed", "int", 0, "", "seed of every random process (the Gauss-Markov disturbance)", nonnegative=True),
    Field("physics.timestep", "float", 0.01, "s", "MuJoCo physics timestep", positive=True),
    Field("physics.integrator", "str", "RK4", "", "MuJoCo integrator: Euler, RK4, implicit, implicitfast",
          choices=INTEGRATORS),
    Field("physics.control_period", "float", None, "s", "controller period; a multiple of physics.timestep",
          positive=True, default_doc="physics.timestep"),
    Field("physics.record_period", "float", 0.1, "s",
          "sampling period of trajectory.npz; a multiple of physics.control_period", positive=True),
    Field("physics.contacts", "bool", True, "", "vessel-vessel hull contact in MuJoCo"),
    Field("physics.actuation", "str", "actuators", "",
          "actuators (the MJCF motors, site transmission) or callback (the same R(psi) tau applied in the "
          "hydrodynamics callback: O(N) instead of O(N^2) per step, for large fleets)", choices=("actuators", "callback")),
    Field("physics.hydrodynamics", "str", "native", "",
          "native (compiled callback, checked against numpy at start; falls back to numpy) or numpy (the reference)",
          choices=("native", "numpy")),
    Field("fleet.model", "str", "cybership2", "", "vessel model (parameter table)", choices=tuple(MODELS)),
    Field("fleet.initial_eta", "rows3", None, "m, m, rad", "a row per vessel: x, y (earth frame), heading psi",
          default_doc="required, unless fleet.lattice"),
    Field("fleet.lattice", "lattice", None, "-, m",
          "{ count, spacing = 2.0 }: count vessels on a square lattice around the origin, heading 0 (instead of "
          "initial_eta; --vessels N sets count)", default_doc="none"),
    Field("fleet.initial_nu", "rows3", None, "m/s, m/s, rad/s", "a row per vessel: surge u, sway v, yaw rate r",
          default_doc="zeros"),
    Field("fleet.collision_distance", "float", None, "m", "L: pairs closer than this have collided (eq. (9))",
          positive=True, default_doc="the hull length, 1.255"),
    Field("fleet.danger_radius", "float", 2.0, "m", "r: H_i(t) holds the vessels within r of vessel i (Definition 2)",
          positive=True),
    Field("fleet.communication_radius", "float", None, "m",
          "R: G_i holds the vessels within R of vessel i at t = 0 (eq. (5)); none means no links", positive=True,
          default_doc="none"),
    Field("fleet.thrust_limits", "vec3", None, "N, N, N m",
          "[X_max, Y_max, N_max]: tau is saturated element-wise to these before it is applied", default_doc="none"),
    Field("target.radius", "radius", REQUIRED, "m",
          "r0, radius of the target region; \"auto\" (with fleet.lattice) = max(spacing, r) sqrt(count / pi) + R: an "
          "area max(spacing, r)^2 per vessel, so that all fit outside each other's danger radius, plus the communication "
          "range (Assumption 5)"),
    Field("target.path", "str", REQUIRED, "", "sinusoid, line, circle or stationary (see 'The target')", choices=PATHS),
    Field("target.start", "vec2", (0.0, 0.0), "m", "q0 at t = 0 (sinusoid, line, stationary)",
          when=("target.path", ("sinusoid", "line", "stationary"))),
    Field("target.speed", "float", 1.0, "m/s", "sinusoid: x speed (not 0); line: speed along heading (>= 0)",
          when=("target.path", ("sinusoid", "line"))),
    Field("target.amplitude", "float", 20.0, "m", "sinusoid: y amplitude", when=("target.path", ("sinusoid",))),
    Field("target.omega", "float", 0.1, "rad/s", "sinusoid: y frequency; circle: angular rate (not 0)",
          when=("target.path", ("sinusoid", "circle"))),
    Field("target.heading", "float", 0.0, "rad", "line: direction of travel; stationary: desired heading psi_d",
          when=("target.path", ("line", "stationary"))),
    Field("target.center", "vec2", (0.0, 0.0), "m", "circle: centre", when=("target.path", ("circle",))),
    Field("target.path_radius", "float", REQUIRED, "m", "circle: radius of the centre's path", positive=True,
          when=("target.path", ("circle",))),
    Field("controller.kind", "str", REQUIRED, "",
          "open_loop; region_tracking (the paper's adaptive neural law); backstepping (the same without the network)",
          choices=CONTROLLER_KINDS),
    Field("controller.segments", "segments", REQUIRED, "s; N, N, N m",
          "list of { start, tau = [X, Y, N] }, starts increasing; tau is 0 before the first", when=_OL),
    Field("controller.potentials", "str", "smooth", "", "smooth (C^2 variant) or paper (eqs. (8)-(10) as printed)",
          choices=VARIANTS, when=_CL),
    Field("controller.k1", "float", _G.k1, "1/s", "Step 1 gain: alpha = R^T (-k1 grad V1 + eta_d_dot)", positive=True, when=_CL),
    Field("controller.k2", "float", _G.k2, "1/s", "Step 2 gain on z2 (eq. (34))", positive=True, when=_CL),
    Field("controller.target_gain", "float", None, "-", "c_i of P_i0 (eq. (8))", positive=True, when=_CL,
          default_doc="1.0 (smooth), 0.02 (paper)"),
    Field("controller.heading_gain", "float", _P.heading_gain, "-", "c_psi of the heading term (smooth only)",
          nonnegative=True, when=_CL),
    Field("controller.region_smoothing", "float", _P.region_smoothing, "m", "delta of the C^2 region ramp (smooth only)",
          positive=True, when=_CL),
    Field("controller.collision_gain", "float", _P.collision_gain, "-", "c_ij of P_ij (eq. (9))", positive=True, when=_CL),
    Field("controller.connectivity_gain", "float", _P.connectivity_gain, "-", "c'_ij of Q_ij (eq. (10))", positive=True,
          when=_CL),
    Field("controller.known_damping", "str", "linear", "", "kappa(nu) the controller knows: linear (-D_L nu) or none",
          choices=("linear", "none"), when=_CL),
    Field("controller.alpha_dot", "str", _G.alpha_dot, "", "analytic (the paper's) or filter (dynamic surface)",
          choices=("analytic", "filter"), when=_CL),
    Field("controller.filter_time_constant", "float", _G.filter_time_constant, "s", "command filter time constant",
          positive=True, when=_CL),
    Field("controller.adaptation_gain", "float", _G.adaptation_gain, "-", "Gamma of eq. (35)", positive=True, when=_NN),
    Field("controller.sigma", "float", _G.sigma, "-", "sigma-modification of eq. (35)", nonnegative=True, when=_NN),
    Field("controller.robust_bound", "vec3", _G.robust_bound, "N, N, N m", "eps* of the tanh term (eq. (34))", when=_NN),
    Field("controller.robust_epsilon", "float", _G.robust_epsilon, "-", "epsilon of the tanh term", positive=True, when=_NN),
    Field("controller.rbf_per_axis", "int", _G.rbf_per_axis, "", "RBF centres per axis of Z (l = n^3)", positive=True,
          when=_NN),
    Field("controller.rbf_width", "float", _G.rbf_width, "-", "RBF width, in units of Z", positive=True, when=_NN),
    Field("controller.velocity_scale", "vec3", _G.velocity_scale, "m/s, m/s, rad/s",
          "normalisation of the network input Z = nu / velocity_scale", when=_NN),
    Field("verdicts.settle_time", "float", 30.0, "s",
          "region_tracking is judged from this time on (from the final time if the run is shorter)", nonnegative=True),
    Field("verdicts.region_tolerance", "float", 0.1, "m", "region_tracking passes within r0 + this", nonnegative=True),
    Field("verdicts.bound", "float", 1e9, "-", "bounded: states, tau and V1 must stay below this in magnitude",
          positive=True),
    Field("disturbance.kind", "str", "none", "", "none, constant, sinusoidal, gauss_markov (earth frame)",
          choices=DISTURBANCE_KINDS),
    Field("disturbance.force", "vec3_or_rows3", REQUIRED, "N, N, N m",
          "[Fx, Fy, Mz] for every vessel, or a row per vessel", when=_CONST),
    Field("disturbance.mean", "vec3_or_rows3", (0.0, 0.0, 0.0), "N, N, N m",
          "mean force [Fx, Fy, Mz], or a row per vessel", when=("disturbance.kind", ("sinusoidal", "gauss_markov"))),
    Field("disturbance.components", "components", REQUIRED, "N, rad/s, rad",
          "list of { amplitude = [Fx, Fy, Mz], omega, phase = [..] (default 0) }; adds sum of "
          "amplitude * sin(omega t + phase)", when=_SIN),
    Field("disturbance.sigma", "vec3_or_rows3", REQUIRED, "N, N, N m",
          "stationary standard deviation per axis", when=_GM),
    Field("disturbance.time_constant", "float", REQUIRED, "s", "correlation time T", positive=True,
          when=_GM),
    Field("disturbance.period", "float", 0.1, "s",
          "sampling period (linear between samples); a multiple of physics.timestep", positive=True,
          when=_GM),
)

_BY_KEY = {f.key: f for f in FIELDS}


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

    @property
    def n(self) -> int:
        return len(self.initial_eta)


@dataclass(frozen=True)
class Section:
    """A section selected by ``kind``, with the validated keys of that kind."""

    kind: str
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration: float
    seed: int
    physics: Physics
    fleet: Fleet
    target: Section | None  # kind = the path; params include radius
    controller: Section
    disturbance: Section
    verdicts: dict = field(default_factory=lambda: {"settle_time": 30.0, "region_tolerance": 0.1, "bound": 1e9})
    source: str | None = None
    warnings: tuple[str, ...] = ()  # problems that do not stop a run (Assumption 5 at the danger radius)

    def with_duration(self, duration: float) -> "Scenario":
        """The same scenario with another duration (``--duration``), validated like the file's."""
        if not (math.isfinite(duration) and duration > 0):
            problems = [f"duration: must be a positive number of seconds, got {duration!r}"]
        else:
            problems = _check_multiple(duration, self.physics.control_period, "duration", "physics.control_period")
        if problems:
            raise ScenarioError(problems, self.source)
        return dataclasses.replace(self, duration=float(duration))

    def with_seed(self, seed: int) -> "Scenario":
        """The same scenario with another seed (``--seed``), validated like the file's."""
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError([f"seed: expected an integer >= 0, got {seed!r}"], self.source)
        return dataclasses.replace(self, seed=seed)


# --- conversion of single values ----------------------------------------------------------------------------------


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _vec3(value, path: str, problems: list[str]):
    if not isinstance(value, list) or len(value) != 3 or not all(_is_number(x) for x in value):
        problems.append(f"{path}: expected 3 numbers, got {_show(value)}")
        return None
    if not all(math.isfinite(x) for x in value):
        problems.append(f"{path}: expected finite numbers, got {_show(value)}")
        return None
    return [float(x) for x in value]


def _rows3(value, path: str, problems: list[str]):
    if not isinstance(value, list) or len(value) == 0:
        problems.append(f"{path}: expected a non-empty list of rows of 3 numbers, got {_show(value)}")
        return None
    rows = [_vec3(row, f"{path}[{i}]", problems) for i, row in enumerate(value)]
    return None if any(r is None for r in rows) else np.array(rows, dtype=float)


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _convert(f: Field, value, path: str, problems: list[str]):
    t = f.type
    if t == "float":
        if not _is_number(value) or not math.isfinite(value):
            problems.append(f"{path}: expected a finite number{_unit(f)}, got {_show(value)}")
            return None
        value = float(value)
    elif t == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            problems.append(f"{path}: expected an integer, got {_show(value)}")
            return None
    elif t == "str":
        if not isinstance(value, str):
            problems.append(f"{path}: expected a string, got {_show(value)}")
            return None
    elif t == "bool":
        if not isinstance(value, bool):
            problems.append(f"{path}: expected true or false, got {_show(value)}")
            return None
    elif t == "lattice":
        if not isinstance(value, dict):
            problems.append(f"{path}: expected a table {{ count, spacing }}, got {_show(value)}")
            return None
        for k in value:
            if k not in ("count", "spacing"):
                problems.append(_unknown(f"{path}.{_bare(k)}", k, ["count", "spacing"]))
        count, spacing = value.get("count"), value.get("spacing", 2.0)
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            problems.append(f"{path}.count: expected an integer >= 1, got {_show(count)}")
            return None
        if not (_is_number(spacing) and math.isfinite(spacing) and spacing > 0):
            problems.append(f"{path}.spacing: expected a number > 0 (m), got {_show(spacing)}")
            return None
        return {"count": count, "spacing": float(spacing)}
    elif t == "radius":
        if value == "auto":
            return value
        if not _is_number(value) or not math.isfinite(value) or not value > 0:
            problems.append(f"{path}: expected a number > 0 (m) or \"auto\", got {_show(value)}")
            return None
        return float(value)
    elif t == "vec2":
        if not isinstance(value, list) or len(value) != 2 or not all(_is_number(x) and math.isfinite(x) for x in value):
            problems.append(f"{path}: expected 2 finite numbers, got {_show(value)}")
            return None
        return [float(x) for x in value]
    elif t == "vec3":
        return _vec3(value, path, problems)
    elif t == "rows3":
        return _rows3(value, path, problems)
    elif t == "vec3_or_rows3":
        if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
            return _rows3(value, path, problems)
        v = _vec3(value, path, problems)
        return None if v is None else np.array(v)
    elif t == "segments":
        return _segments(value, path, problems)
    elif t == "components":
        return _components(value, path, problems)
    else:  # pragma: no cover - a schema bug
        raise AssertionError(t)
    if f.choices and value not in f.choices:
        hint = _suggest(str(value), [str(c) for c in f.choices])
        problems.append(f"{path}: must be one of {', '.join(map(repr, f.choices))}, got {value!r}{hint}")
        return None
    if f.positive and not value > 0:
        problems.append(f"{path}: must be > 0{_unit(f)}, got {value!r}")
        return None
    if f.nonnegative and not value >= 0:
        problems.append(f"{path}: must be >= 0, got {value!r}")
        return None
    return value


def _unit(f: Field) -> str:
    return f" ({f.unit})" if f.unit else ""


def _table_items(value, path: str, allowed: dict[str, bool], problems: list[str]):
    """The (index, table) items of a list of inline tables, with unknown and missing keys and non-tables reported
    (allowed: key -> required); None when the value is not a non-empty list or any item is not a table."""
    if not isinstance(value, list) or len(value) == 0:
        problems.append(f"{path}: expected a non-empty list of tables, got {_show(value)}")
        return None
    items, ok = [], True
    for i, item in enumerate(value):
        p = f"{path}[{i}]"
        if not isinstance(item, dict):
            problems.append(f"{p}: expected a table like {{ {', '.join(allowed)} }}, got {_show(item)}")
            ok = False
            continue
        for k in item:
            if k not in allowed:
                problems.append(_unknown(f"{p}.{_bare(k)}", k, list(allowed)))
        for k, required in allowed.items():
            if required and k not in item:
                problems.append(f"{p}.{k}: missing")
        items.append((i, item))
    return items if ok else None


def _segments(value, path: str, problems: list[str]):
    items = _table_items(value, path, {"start": True, "tau": True}, problems)
    if items is None:
        return None
    out, ok = [], True
    for i, item in items:
        start = item.get("start")
        bad_start = "start" in item and not (_is_number(start) and math.isfinite(start) and start >= 0)
        if bad_start:
            problems.append(f"{path}[{i}].start: expected a time >= 0 (s), got {_show(start)}")
        tau = _vec3(item["tau"], f"{path}[{i}].tau", problems) if "tau" in item else None
        if tau is None or "start" not in item or bad_start:
            ok = False
            continue
        out.append((float(start), tau))
    if not ok:
        return None
    for i in range(1, len(out)):
        if out[i][0] <= out[i - 1][0]:
            problems.append(
                f"{path}[{i}].start: segments must be in increasing order of start, but {out[i][0]} follows "
                f"{out[i - 1][0]}"
            )
            return None
    return out


def _components(value, path: str, problems: list[str]):
    items = _table_items(value, path, {"amplitude": True, "omega": True, "phase": False}, problems)
    if items is None:
        return None
    out, ok = [], True
    for i, item in items:
        amp = _convert(Field("amplitude", "vec3_or_rows3"), item["amplitude"], f"{path}[{i}].amplitude", problems) if "amplitude" in item else None
        omega = item.get("omega")
        if "omega" in item and not (_is_number(omega) and math.isfinite(omega)):
            problems.append(f"{path}[{i}].omega: expected a finite number (rad/s), got {_show(omega)}")
            omega = None
        phase = (
            _convert(Field("phase", "vec3_or_rows3"), item["phase"], f"{path}[{i}].phase", problems)
            if "phase" in item
            else np.zeros(3)
        )
        if amp is None or omega is None or phase is None:
            ok = False
            continue
        out.append({"amplitude": amp, "omega": float(omega), "phase": phase})
    return out if ok else None


def _suggest(word: str, options: list[str]) -> str:
    """`` (did you mean 'x'?)`` for the nearest option, ignoring case, or an empty string."""
    lowered = {o.lower(): o for o in options}
    close = difflib.get_close_matches(word.lower(), list(lowered), n=1, cutoff=0.6)
    return f" (did you mean {lowered[close[0]]!r}?)" if close else ""


def _bare(key: str) -> str:
    """A key as TOML writes it in a dotted path: bare when it can be, else quoted (so a path stays one line)."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _unknown(path: str, key: str, valid: list[str]) -> str:
    return f"{path}: unknown key{_suggest(key, valid)}"


def _check_multiple(value: float, base: float, key: str, base_key: str) -> list[str]:
    ratio = value / base
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        return [f"{key}: must be a positive multiple of {base_key} = {base!r}, got {value!r}"]
    return []


# --- conditions across fields -------------------------------------------------------------------------------------

_LISTED = 5  # pairs or components named in one message; the rest are counted


def _fleet_key(lattice) -> str:
    """The key a problem with the initial positions is reported under."""
    return "fleet.lattice.spacing" if lattice is not None else "fleet.initial_eta"


def _pair_key(lattice, i: int, j: int) -> str:
    """The key(s) a problem with the initial positions of vessels i and j (0-based) is reported under."""
    return "fleet.lattice.spacing" if lattice is not None else f"fleet.initial_eta[{i}], fleet.initial_eta[{j}]"


def _initial_spacing(eta: np.ndarray, L: float, lattice) -> list[str]:
    """Every pair must start more than L apart (eq. (9)): a pair within L has collided before the run begins."""
    from harness.neighbours import pairs_within

    q = eta[:, :2]
    pairs = pairs_within(q, L)
    problems = []
    for i, j in pairs[:_LISTED]:
        d = float(np.linalg.norm(q[i] - q[j]))
        problems.append(f"{_pair_key(lattice, i, j)}: vessels {i + 1} and {j + 1} start {d:.3f} m apart, not more "
                        f"than the collision distance L = {L!r} m (eq. (9))")
    if len(pairs) > _LISTED:
        problems.append(f"{_fleet_key(lattice)}: and {len(pairs) - _LISTED} more pairs within L")
    return problems


def _vessel_list(group: list[int]) -> str:
    shown = ", ".join(str(i + 1) for i in group[:8])
    return "{" + (shown if len(group) <= 8 else f"{shown}, ... ({len(group)} vessels)") + "}"


def _initial_graph(eta: np.ndarray, R: float, lattice) -> list[str]:
    """The initial communication graph G(0), edges ||q_i - q_j|| <= R (eq. (5)), must be connected (Assumption 2)."""
    from harness.neighbours import components, pairs_within

    q = eta[:, :2]
    links = pairs_within(q, R)
    d = np.linalg.norm(q[links[:, 0]] - q[links[:, 1]], axis=1) if len(links) else np.zeros(0)
    at_R = links[d >= R * (1.0 - 1e-12)]
    problems = []
    if len(at_R):  # eq. (5) links them (<= R), but the connectivity potential Q_ij of eq. (10) is infinite at R
        i, j = at_R[0]
        problems.append(f"{_pair_key(lattice, i, j)}: vessels {i + 1} and {j + 1} start exactly R = {R!r} m apart: eq. (5) links them, "
                        f"and the connectivity potential of eq. (10) is infinite there (move them closer or farther)"
                        + (f"; {len(at_R) - 1} more such pairs" if len(at_R) > 1 else ""))
    groups = components(len(eta), links)
    if len(groups) == 1:
        return problems
    listed = ", ".join(_vessel_list(g) for g in groups[:_LISTED])
    more = f" and {len(groups) - _LISTED} more" if len(groups) > _LISTED else ""
    return problems + [f"{_fleet_key(lattice)}: the initial communication graph (links within R = {R!r} m) is not "
                       f"connected (Assumption 2): {len(groups)} components, vessels {listed}{more}"]


def region_capacity(n: int, spacing: float) -> float:
    """The smallest r0 whose disc can hold n points at mutual distances >= ``spacing``, by an area bound.

    Discs of radius spacing/2 around the points do not overlap and lie inside the disc of radius r0 + spacing/2, so
    n (spacing/2)^2 <= (r0 + spacing/2)^2, i.e. r0 >= (sqrt(n) - 1) spacing / 2. A necessary condition (no packing
    beats the area), not a sufficient one.
    """
    return (math.sqrt(n) - 1.0) * spacing / 2.0


def _region_room(n: int, r0: float, L: float, r: float) -> tuple[list[str], list[str]]:
    """Assumption 5 (the region is big enough for the fleet), made quantitative in two tiers.

    Error: the region cannot hold n vessels more than L apart, so convergence to it (Theorem 1's claim (i)) would
    force a collision (claim (ii)); the paper's claims contradict each other. Warning: it cannot hold them outside
    each other's danger radius r, so the collision potentials cannot all vanish at convergence; the run is valid,
    but its potentials stay active.
    """
    if n < 2:
        return [], []
    need_L, need_r = region_capacity(n, L), region_capacity(n, r)
    if r0 < need_L:
        return [f"target.radius: r0 = {r0!r} m cannot hold {n} vessels more than L = {L!r} m apart (Assumption 5): "
                f"it needs r0 >= (sqrt(N) - 1) L / 2 = {need_L:.3f} m"], []
    if r0 < need_r:
        return [], [f"target.radius: r0 = {r0!r} m cannot hold {n} vessels outside each other's danger radius r = "
                    f"{r!r} m (Assumption 5: r0 >= (sqrt(N) - 1) r / 2 = {need_r:.3f} m); collision potentials will "
                    f"stay active at convergence"]
    return [], []


# --- the document -------------------------------------------------------------------------------------------------


def _active(f: Field, values: dict) -> bool:
    if f.when is None:
        return True
    selector, kinds = f.when
    return values.get(selector) in kinds


def parse(document: dict, *, source: str | None = None, default_name: str = "scenario") -> Scenario:
    """Validate a TOML document (already parsed into dicts) and return the :class:`Scenario`."""
    problems: list[str] = []
    if not isinstance(document, dict):
        raise ScenarioError(["expected a TOML table at the top level"], source)
    top_fields = [f for f in FIELDS if not f.section]
    for key, value in document.items():
        if key in SECTIONS:
            if not isinstance(value, dict):
                problems.append(f"{key}: expected a table [{key}], got {_show(value)}")
        elif key not in {f.key for f in top_fields}:
            problems.append(_unknown(_bare(key), key, [f.key for f in top_fields] + list(SECTIONS)))
    for section in REQUIRED_SECTIONS:
        if section not in document:
            problems.append(f"{section}: missing section [{section}]")

    values: dict[str, Any] = {}
    # Selectors (kind keys) first, so that kind-specific keys know whether they apply.
    ordered = sorted(FIELDS, key=lambda f: f.when is not None)
    for f in ordered:
        table = document if not f.section else document.get(f.section, {})
        if not isinstance(table, dict) or not _active(f, values):
            continue
        if f.name in table:
            v = _convert(f, table[f.name], f.key, problems)
            values[f.key] = _INVALID if v is None else v
        elif f.default is REQUIRED:
            if f.section in document or not f.section:  # a missing required section is reported once, above
                problems.append(f"{f.key}: missing{_unit(f)}: {f.doc}")
                values[f.key] = _INVALID
        else:
            is_array = f.type in ("vec3", "vec3_or_rows3") and f.default is not None
            values[f.key] = np.array(f.default, dtype=float) if is_array else f.default

    for section in SECTIONS:
        table = document.get(section)
        if not isinstance(table, dict):
            continue
        known = [f for f in FIELDS if f.section == section]
        active = [f.name for f in known if _active(f, values)]
        for key in table:
            if key in active:
                continue
            other = [f for f in known if f.name == key]
            if other:
                selector, kinds = other[0].when
                if values.get(selector, _INVALID) is _INVALID:
                    continue  # the kind itself is wrong, and reported
                problems.append(
                    f"{section}.{key}: not used with {selector.split('.')[-1]} = {values.get(selector)!r} "
                    f"(only with {', '.join(map(repr, kinds))})"
                )
            else:
                problems.append(_unknown(f"{section}.{_bare(key)}", key, [f.name for f in known]))

    if problems or any(v is _INVALID for v in values.values()):
        raise ScenarioError(problems or ["invalid scenario"], source)
    return _assemble(values, problems, source, default_name)


def _assemble(values: dict, problems: list[str], source, default_name) -> Scenario:
    v = values
    timestep = v["physics.timestep"]
    control_period = v["physics.control_period"] if v["physics.control_period"] is not None else timestep
    problems += _check_multiple(control_period, timestep, "physics.control_period", "physics.timestep")
    problems += _check_multiple(v["physics.record_period"], control_period, "physics.record_period", "physics.control_period")
    problems += _check_multiple(v["duration"], control_period, "duration", "physics.control_period")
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
        problems += _check_multiple(v["disturbance.period"], timestep, "disturbance.period", "physics.timestep")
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
    limits = v["fleet.thrust_limits"]
    if limits is not None and np.any(np.asarray(limits) <= 0):
        problems.append(f"fleet.thrust_limits: every limit must be > 0 (N, N, N m), got {list(limits)}")
    kind = v["controller.kind"]
    has_target = "target.path" in v
    if kind in CLOSED_LOOP and not has_target:
        problems.append(f"target: missing section [target], which controller.kind = {kind!r} needs")
    if has_target and v["target.radius"] == "auto":
        if lattice is None:
            problems.append('target.radius: "auto" needs fleet.lattice (give a number for fleet.initial_eta)')
        else:
            cell = max(lattice["spacing"], r)  # the lattice cell, and at least the danger radius (Assumption 5)
            v["target.radius"] = cell * math.sqrt(n / math.pi) + (R if R is not None else r)
    warnings: list[str] = []
    if not problems:  # the cross-field conditions need the single fields to be right
        problems += _initial_spacing(eta, L, lattice)
        if kind in CLOSED_LOOP and R is not None:
            problems += _initial_graph(eta, R, lattice)
        if kind in CLOSED_LOOP and has_target:
            errors, warnings = _region_room(n, v["target.radius"], L, r)
            problems += errors
    if has_target:
        path = v["target.path"]
        if path == "sinusoid" and v["target.speed"] == 0:
            problems.append("target.speed: a sinusoid needs speed != 0, or its heading atan2(y', x') is undefined")
        if path == "line" and v["target.speed"] < 0:
            problems.append("target.speed: must be >= 0 for a line (set heading for the direction)")
        if path == "circle" and v["target.omega"] == 0:
            problems.append("target.omega: a circle needs omega != 0 (use path = 'stationary' for a fixed target)")
    if problems:
        raise ScenarioError(problems, source)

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
        fleet=Fleet(v["fleet.model"], eta, nu, L, r, R, None if limits is None else np.asarray(limits, float)),
        target=section("target", "path") if has_target else None,
        controller=section("controller"),
        disturbance=section("disturbance"),
        verdicts={k: v[f"verdicts.{k}"] for k in ("settle_time", "region_tolerance", "bound")},
        source=source,
        warnings=tuple(warnings),
    )


def lattice_poses(count: int, spacing: float) -> np.ndarray:
    """eta of ``count`` vessels on a square lattice centred on the origin, heading 0: (count, 3)."""
    side = int(math.ceil(math.sqrt(count)))
    k = np.arange(count)
    offset = spacing * (side - 1) / 2.0
    return np.stack([spacing * (k % side) - offset, spacing * (k // side) - offset, np.zeros(count)], axis=1)


def with_vessels(document: dict, count: int, source: str | None = None) -> dict:
    """The document with ``fleet.lattice.count`` set (``--vessels``)."""
    fleet = document.get("fleet")
    if not isinstance(fleet, dict) or not isinstance(fleet.get("lattice"), dict):
        raise ScenarioError(["--vessels: the scenario has no fleet.lattice to size"], source)
    document = {**document, "fleet": {**fleet, "lattice": {**fleet["lattice"], "count": count}}}
    return document


def load(path, *, vessels: int | None = None) -> Scenario:
    """Read and validate a scenario file. Raises :class:`ScenarioError` (never another exception) on bad input."""
    path = Path(path)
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
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"not valid TOML: {exc}"], source) from None
    if vessels is not None:
        document = with_vessels(document, vessels, source)
    return parse(document, source=source, default_name=path.stem)


def fields_markdown() -> str:
    """The table of every scenario field (key, meaning, unit, default), as it stands in the README."""
    lines = ["| key | meaning | unit | default |", "|---|---|---|---|"]
    for f in FIELDS:
        if f.default_doc is not None:
            default = f.default_doc
        elif f.default is REQUIRED:
            default = "required"
        elif isinstance(f.default, str):
            default = f'"{f.default}"' if f.default else '""'
        elif isinstance(f.default, bool):
            default = str(f.default).lower()
        elif isinstance(f.default, tuple):
            default = "[" + ", ".join(repr(x) for x in f.default) + "]"
        else:
            default = repr(f.default)
        key = f"`{f.key}`"
        if f.when:
            key += f" (kind {', '.join(f.when[1])})"
        lines.append(f"| {key} | {f.doc} | {f.unit or '-'} | {default} |")
    return "\n".join(lines)
