"""Scenario files: the table of every field, the typed :class:`Scenario` a run is made from, and how a file becomes one.

Every field is declared once, in :data:`FIELDS`, with its type, unit, default and meaning. Validation, the error
messages and the README's field table (``cybership-harness fields``) are all derived from that one list, by the
schema engine (:mod:`harness.scenarios.schema`). After the single fields, :func:`parse` checks what they must satisfy
together: multiples of the timestep, the geometry of Definition 2, and the paper's conditions
(:mod:`harness.scenarios.conditions`) for every controller that closes the loop.

Errors name the TOML key path (``fleet.initial_eta[3]``), one line per problem, and are raised together as a
:class:`ScenarioError`. Nothing in a file is evaluated as an expression: values are TOML data, read with the
standard library's ``tomllib``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controllers.potentials import VARIANTS, PotentialParams
from controllers.region_tracking import DEFAULT_TARGET_GAIN, Gains
from harness.scenarios import conditions
from harness.truth.params import MODELS
from harness.scenarios.schema import REQUIRED, AnyKindBut, Field, ScenarioError, check_multiple, read, suggest
from harness.scenarios.schema import fields_markdown as _markdown
from harness.scenarios.target import PATHS

__all__ = ["FIELDS", "SECTIONS", "Scenario", "ScenarioError", "ControllerSpec", "parse", "load", "fields_markdown"]


def _registered_kinds() -> tuple[str, ...]:
    from harness.scenarios.registry import kinds

    return kinds()


INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")  # as MJCF <option integrator=...> spells them
#: The bundled controllers, whose keys this table declares directly under [controller]. They are registered as
#: entry points like any plugin (see harness.scenarios.registry); other kinds take their keywords from [controller.params].
BUNDLED_KINDS = ("open_loop", "region_tracking", "backstepping")
OPEN_LOOP = "open_loop"  # the one bundled kind that does not close the loop: the paper's conditions do not apply
NEEDS_TARGET = ("region_tracking", "backstepping")  # bundled kinds whose factories need target_radius
DISTURBANCE_KINDS = ("none", "constant", "sinusoidal", "gauss_markov")
SECTIONS = ("physics", "fleet", "truth", "target", "controller", "disturbance", "current", "waves", "sensors", "links",
            "verdicts")
REQUIRED_SECTIONS = ("fleet", "controller")

_OL = ("controller.kind", ("open_loop",))
_CONST = ("disturbance.kind", ("constant",))
_SIN = ("disturbance.kind", ("sinusoidal",))
_GM = ("disturbance.kind", ("gauss_markov",))
_CUR = ("current.kind", ("constant", "gauss_markov"))
_THR = ("fleet.actuators", ("thrusters",))
_WAV = ("waves.kind", ("jonswap",))
_CUR_GM = ("current.kind", ("gauss_markov",))
_CL = ("controller.kind", NEEDS_TARGET)
_PLUGIN = ("controller.kind", AnyKindBut(BUNDLED_KINDS))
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
    Field("fleet.actuators", "str", "tau", "",
          "tau (three ideal motors apply the controller's body-frame tau) or thrusters (CyberShip II's two propellers "
          "with rudders and its bow thruster, as MuJoCo actuators with lags; tau is allocated to them)",
          choices=("tau", "thrusters")),
    Field("fleet.allocation", "str", "wls", "",
          "thrusters: how tau becomes thrusts and lifts: wls (box-constrained weighted least squares) or "
          "pseudo_inverse (B^+ tau, then clipped: the baseline)", choices=("wls", "pseudo_inverse"), when=_THR),
    Field("fleet.propeller_time_constant", "float", 0.25, "s",
          "thrusters: first-order lag of the propeller speeds n (assumed: none is published)", positive=True,
          when=_THR),
    Field("fleet.rudder_time_constant", "float", 0.25, "s",
          "thrusters: first-order lag of the rudder angles delta (assumed)", positive=True, when=_THR),
    Field("fleet.bow_thruster_limit", "float", 100.0, "rev/s",
          "thrusters: |n3| limit of the bow thruster (assumed: 1.57 N at the limit)", positive=True, when=_THR),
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
          "the controller under test, by its registered name: open_loop, region_tracking (the paper's adaptive neural "
          "law), backstepping (the same without the network), an installed plugin ('cybership-harness controllers' "
          "lists them), or python (with controller.factory)", choices=_registered_kinds),
    Field("controller.factory", "factory", REQUIRED, "",
          "package.module:callable, called as factory(context, **params) -> controller; imported from the installed "
          "packages, else the scenario file's folder, else the current folder", when=("controller.kind", ("python",))),
    Field("controller.path", "paths", None, "",
          "folders to import the factory's module from (after the installed packages, before the scenario file's "
          "folder and the current folder), relative to the scenario file", when=("controller.kind", ("python",)),
          default_doc="none"),
    Field("controller.params", "table", None, "",
          "keyword arguments of the factory (any TOML values; the bundled kinds take theirs directly under "
          "[controller])", when=_PLUGIN, default_doc="{}"),
    Field("controller.segments", "segments", REQUIRED, "s; N, N, N m; rev/s, rad",
          "list of { start, tau = [X, Y, N] }, starts increasing; tau is 0 before the first. With fleet.actuators = "
          "\"thrusters\", { start, command = [n1, n2, n3, delta1, delta2] } instead drives the actuators directly "
          "(0 before the first)", when=_OL),
    Field("controller.potentials", "str", "smooth", "", "smooth (C^2 variant) or paper (eqs. (8)-(10) as printed)",
          choices=VARIANTS, when=_CL),
    Field("controller.k1", "float", _G.k1, "1/s", "Step 1 gain: alpha = R^T (-k1 grad V1 + eta_d_dot)", positive=True, when=_CL),
    Field("controller.k2", "float", _G.k2, "1/s", "Step 2 gain on z2 (eq. (34))", positive=True, when=_CL),
    Field("controller.target_gain", "float", None, "-", "c_i of P_i0 (eq. (8))", positive=True, when=_CL,
          default_doc=", ".join(f"{g} ({v})" for v, g in DEFAULT_TARGET_GAIN.items())),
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
    Field("truth.mass", "float", 1.0, "-", "factor on m and I_z of the truth model's rigid body (the controller's "
          "nominal model stays the parameter table's)", positive=True),
    Field("truth.added_mass", "float", 1.0, "-", "factor on every added-mass coefficient of the truth model (M_A)",
          nonnegative=True),
    Field("truth.linear_damping", "float", 1.0, "-", "factor on the truth model's X_u, Y_v, Y_r, N_v, N_r",
          nonnegative=True),
    Field("truth.nonlinear_damping", "float", 1.0, "-", "factor on every other damping coefficient of the truth model",
          nonnegative=True),
    Field("verdicts.settle_time", "float", 30.0, "s",
          "region_tracking and bounded are judged from this time on; a run that ends before it leaves region_tracking "
          "out", nonnegative=True),
    Field("verdicts.region_tolerance", "float", 0.1, "m", "region_tracking passes within r0 + this", nonnegative=True),
    Field("verdicts.growth_factor", "float", 2.0, "-",
          "bounded: over the second half of [settle_time, duration], the envelope of each component of nu and tau may "
          "be at most this times that over the first half", positive=True),
    Field("verdicts.growth_window", "float", 30.0, "s",
          "bounded: growth is judged only over a settled window [settle_time, duration] at least this long",
          nonnegative=True),
    Field("verdicts.bound", "float", 1e9, "-", "bounded: states and tau must stay below this in magnitude",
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
    Field("current.kind", "str", "none", "", "none, constant or gauss_markov: an earth-fixed, irrotational ocean "
          "current of the truth model (damping and added-mass Coriolis act on the velocity relative to the water; "
          "the controller is not told)", choices=("none", "constant", "gauss_markov")),
    Field("current.speed", "float", REQUIRED, "m/s", "V_c, the current's speed (gauss_markov: its mean)",
          nonnegative=True, when=_CUR),
    Field("current.direction", "float", 0.0, "rad", "beta_c, the direction the current flows toward (earth frame, "
          "from the x axis; gauss_markov: its mean)", when=_CUR),
    Field("current.speed_sigma", "float", REQUIRED, "m/s", "stationary standard deviation of the speed",
          nonnegative=True, when=_CUR_GM),
    Field("current.direction_sigma", "float", REQUIRED, "rad", "stationary standard deviation of the direction",
          nonnegative=True, when=_CUR_GM),
    Field("current.time_constant", "float", REQUIRED, "s", "correlation time T of speed and direction",
          positive=True, when=_CUR_GM),
    Field("current.period", "float", 1.0, "s", "sampling period (a cubic spline between samples); a multiple of "
          "physics.timestep", positive=True, when=_CUR_GM),
    Field("waves.kind", "str", "none", "", "none or jonswap: a seeded sea state of the truth model, given at full "
          "scale and Froude-scaled to the model (first-order wave loads and a slowly varying drift; see 'Waves')",
          choices=("none", "jonswap")),
    Field("waves.significant_height", "float", REQUIRED, "m", "Hs of the sea state, full scale", positive=True,
          when=_WAV),
    Field("waves.peak_period", "float", REQUIRED, "s", "Tp of the sea state, full scale", positive=True, when=_WAV),
    Field("waves.scale", "float", 70.0, "-", "the model's Froude scale 1:scale (CyberShip II: 1:70 of a supply "
          "vessel): Hs / scale and Tp / sqrt(scale) at model scale", positive=True, when=_WAV),
    Field("waves.direction", "float", 0.0, "rad", "beta, the direction the waves travel toward (earth frame, from "
          "the x axis)", when=_WAV),
    Field("waves.peak_enhancement", "float", 3.3, "-", "gamma of the JONSWAP spectrum, 1 to 7", positive=True,
          when=_WAV),
    Field("waves.gain", "vec3", None, "N/m, N/m, N m/m", "[K_X, K_Y, K_N]: the first-order loads per metre of "
          "wave elevation (surge at cos chi, sway at sin chi, yaw at sin 2 chi; chi = beta - psi)", when=_WAV,
          default_doc="[m w_p^2, m w_p^2, 0] (Froude-Krylov of a long wave)"),
    Field("waves.drift_coefficient", "float", 1.0, "-", "C of the mean drift 1/2 rho g C L_p A^2 (the reflection "
          "coefficient squared: 1, a wall, is the upper bound)", nonnegative=True, when=_WAV),
    Field("waves.period", "float", 0.01, "s", "sampling period of the wave elevation (linear between samples, the "
          "same sea at every physics timestep); a multiple of physics.timestep, at most a twentieth of the "
          "model-scale peak period", positive=True, when=_WAV),
    Field("sensors.eta_sigma", "vec3", (0.0, 0.0, 0.0), "m, m, rad",
          "standard deviation of the noise on each vessel's measurement of its own eta (every control step)"),
    Field("sensors.nu_sigma", "vec3", (0.0, 0.0, 0.0), "m/s, m/s, rad/s",
          "standard deviation of the noise on each vessel's measurement of its own nu"),
    Field("links.delay", "float", 0.0, "s", "how late a neighbour's state arrives; a multiple of "
          "physics.control_period", nonnegative=True),
    Field("links.drop_probability", "float", 0.0, "-", "the share of messages lost, per ordered pair and control "
          "step (a lost message leaves the last one in place)", nonnegative=True),
    Field("links.drop_burst", "float", None, "steps", "mean length of a burst of losses, >= 1 (a two-state "
          "Gilbert-Elliott chain per link)", positive=True, default_doc="1 / (1 - drop_probability): independent "
          "losses"),
    Field("links.eta_sigma", "vec3", (0.0, 0.0, 0.0), "m, m, rad",
          "standard deviation of the noise on the eta each message carries"),
    Field("links.nu_sigma", "vec3", (0.0, 0.0, 0.0), "m/s, m/s, rad/s",
          "standard deviation of the noise on the nu each message carries"),
)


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
    """The ``[controller]`` section: which registered kind (or, for ``python``, which factory) and its keywords.

    For the bundled kinds ``params`` holds their validated keys (defaults filled in); for any other kind it is the
    ``[controller.params]`` table as written.
    """

    kind: str
    params: dict = field(default_factory=dict)
    factory: str | None = None  # "package.module:callable", for kind = "python"
    path: tuple[str, ...] = ()  # folders to import the factory's module from, for kind = "python"
    origin: str | None = None  # "--controller" when the command line chose it (problems are reported under it)

    @property
    def closed_loop(self) -> bool:
        """Whether it closes the loop (every kind but open_loop), so that the paper's conditions apply."""
        return self.kind != OPEN_LOOP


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
                                                    "growth_factor": 2.0, "growth_window": 30.0})
    truth: dict = field(default_factory=lambda: {"mass": 1.0, "added_mass": 1.0, "linear_damping": 1.0,
                                                 "nonlinear_damping": 1.0})  # factors on the truth model ([truth])
    source: str | None = None
    warnings: tuple[str, ...] = ()  # problems that do not stop a run (Assumption 5 at the danger radius)

    def with_duration(self, duration: float) -> "Scenario":
        """The same scenario with another duration (``--duration``), validated like the file's."""
        if not (math.isfinite(duration) and duration > 0):
            problems = [f"duration: must be a positive number of seconds, got {duration!r}"]
        else:
            problems = check_multiple(duration, self.physics.control_period, "duration", "physics.control_period")
        if problems:
            raise ScenarioError(problems, self.source)
        return dataclasses.replace(self, duration=float(duration))

    def with_timestep(self, timestep: float) -> "Scenario":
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
        if problems:
            raise ScenarioError(problems, self.source)
        return dataclasses.replace(self, physics=dataclasses.replace(self.physics, timestep=float(timestep)))

    def with_seed(self, seed: int) -> "Scenario":
        """The same scenario with another seed (``--seed``), validated like the file's."""
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError([f"seed: expected an integer >= 0, got {seed!r}"], self.source)
        return dataclasses.replace(self, seed=seed)


def parse(document: dict, *, source: str | None = None, default_name: str = "scenario") -> Scenario:
    """Validate a TOML document (already parsed into dicts) and return the :class:`Scenario`."""
    try:
        values = read(document, FIELDS, SECTIONS, REQUIRED_SECTIONS, source)
    except ScenarioError as exc:
        raise ScenarioError(_hint_plugin_keys(document, exc.problems), source) from None
    return _assemble(values, [], source, default_name)


def _hint_plugin_keys(document, problems: list[str]) -> list[str]:
    """Keys written directly under [controller] for a plugin kind: say where a plugin's keywords go."""
    table = document.get("controller") if isinstance(document, dict) else None
    kind = table.get("kind") if isinstance(table, dict) else None
    if not isinstance(kind, str) or kind in BUNDLED_KINDS:
        return problems
    hint = "; a plugin's keywords go in [controller.params]"
    return [p + hint if p.startswith("controller.") and ("unknown key" in p or "not used with kind" in p) else p
            for p in problems]


def _assemble(values: dict, problems: list[str], source, default_name) -> Scenario:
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
    limits = v["fleet.thrust_limits"]
    if limits is not None and np.any(np.asarray(limits) <= 0):
        problems.append(f"fleet.thrust_limits: every limit must be > 0 (N, N, N m), got {list(limits)}")
    kind = v["controller.kind"]
    thrusters = v["fleet.actuators"] == "thrusters"
    segments = v.get("controller.segments") or []
    if segments and len(segments[0][1]) == 5 and not thrusters:
        problems.append('controller.segments[0].command: commands drive thrusters; set fleet.actuators = "thrusters" '
                        "(or give tau)")
    gamma = v.get("waves.peak_enhancement")
    if gamma is not None and not 1.0 <= gamma <= 7.0:
        problems.append(f"waves.peak_enhancement: JONSWAP's gamma is between 1 and 7, got {gamma!r}")
    if thrusters and v["physics.actuation"] == "callback":
        problems.append('physics.actuation: "callback" applies an ideal tau; thrusters are MuJoCo actuators (use '
                        '"actuators")')
    closed_loop = kind != OPEN_LOOP
    has_target = "target.path" in v
    if kind in NEEDS_TARGET and not has_target:
        problems.append(f"target: missing section [target], which controller.kind = {kind!r} needs")
    if has_target and v["target.radius"] == "auto":
        if lattice is None:
            problems.append('target.radius: "auto" needs fleet.lattice (give a number for fleet.initial_eta)')
        else:
            cell = max(lattice["spacing"], r)  # the lattice cell, and at least the danger radius (Assumption 5)
            v["target.radius"] = cell * math.sqrt(n / math.pi) + (R if R is not None else r)
    warnings: list[str] = []
    if not problems:  # the cross-field conditions need the single fields to be right
        problems += conditions.initial_spacing(eta, L, lattice)
        if closed_loop and R is not None:
            problems += conditions.initial_graph(eta, R, lattice)
        if closed_loop and has_target:
            errors, warnings = conditions.region_room(n, v["target.radius"], L, r)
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
        fleet=Fleet(v["fleet.model"], eta, nu, L, r, R, None if limits is None else np.asarray(limits, float),
                    v["fleet.actuators"],
                    {k: v[f"fleet.{k}"] for k in ("allocation", "propeller_time_constant", "rudder_time_constant",
                                                  "bow_thruster_limit")} if thrusters else {}),
        target=section("target", "path") if has_target else None,
        controller=_controller(v),
        disturbance=section("disturbance"),
        current=section("current"),
        waves=section("waves"),
        sensors={k: np.asarray(v[f"sensors.{k}"], float) for k in ("eta_sigma", "nu_sigma")},
        links={k: (np.asarray(v[f"links.{k}"], float) if k.endswith("sigma") else
                   None if v[f"links.{k}"] is None else float(v[f"links.{k}"]))
               for k in ("delay", "drop_probability", "drop_burst", "eta_sigma", "nu_sigma")},
        verdicts={k: v[f"verdicts.{k}"] for k in ("settle_time", "region_tolerance", "bound", "growth_factor",
                                                   "growth_window")},
        truth={k: v[f"truth.{k}"] for k in ("mass", "added_mass", "linear_damping", "nonlinear_damping")},
        source=source,
        warnings=tuple(warnings),
    )


def _controller(v: dict) -> ControllerSpec:
    kind = v["controller.kind"]
    if kind in BUNDLED_KINDS:
        keys = [f for f in FIELDS if f.section == "controller" and f.name != "kind" and f.key in v]
        return ControllerSpec(kind, {f.name: _plain(v[f.key]) for f in keys})
    return ControllerSpec(kind, dict(v.get("controller.params") or {}), v.get("controller.factory"),
                          tuple(v.get("controller.path") or ()))


def _plain(value):
    """A validated value as a factory takes it: 3-vectors as tuples of floats, the rest as it is."""
    return tuple(float(x) for x in value) if isinstance(value, np.ndarray) and value.ndim == 1 else value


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


def with_controller(document: dict, controller: str) -> dict:
    """The document with its controller replaced (``--controller``): ``package.module:callable`` (kind python) or a
    registered name. The file's ``[controller.params]`` go to a plugin; a bundled kind keeps those of the file's
    bundled keys that it takes too (``region_tracking`` to ``backstepping`` keeps the gains of the law)."""
    from harness.scenarios.schema import FACTORY

    table = document.get("controller") if isinstance(document.get("controller"), dict) else {}
    old_bundled = table.get("kind") in BUNDLED_KINDS
    if FACTORY.fullmatch(controller):
        new = {"kind": "python", "factory": controller}
    elif controller in _registered_kinds() and controller != "python":
        new = {"kind": controller}
    else:
        plugins = [k for k in _registered_kinds() if k not in BUNDLED_KINDS + ("python",)]
        raise ScenarioError([f"--controller: expected 'package.module:callable' or a registered name "
                             f"({', '.join(k for k in _registered_kinds() if k != 'python')}), got {controller!r}"
                             + (suggest(controller, plugins + list(BUNDLED_KINDS)))])
    if new["kind"] in BUNDLED_KINDS:
        if old_bundled:
            takes = {f.name for f in FIELDS if f.section == "controller" and f.name != "kind"
                     and (f.when is None or new["kind"] in f.when[1])}
            new.update({k: v for k, v in table.items() if k in takes})
    elif not old_bundled and "params" in table:
        new["params"] = table["params"]
    return {**document, "controller": new}


def read_document(path) -> tuple[dict, str]:
    """The parsed TOML document of a scenario file, and its source name. Raises :class:`ScenarioError` (never another
    exception) when the file cannot be read or is not TOML."""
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
        return tomllib.loads(text), source
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"not valid TOML: {exc}"], source) from None


def load(path, *, vessels: int | None = None, controller: str | None = None) -> Scenario:
    """Read and validate a scenario file, with the ``--vessels`` and ``--controller`` overrides applied to the
    document. Raises :class:`ScenarioError` (never another exception) on bad input."""
    document, source = read_document(path)
    if vessels is not None:
        document = with_vessels(document, vessels, source)
    if controller is None:
        return parse(document, source=source, default_name=Path(path).stem)
    scenario = parse(with_controller(document, controller), source=source, default_name=Path(path).stem)
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, origin="--controller"))


def fields_markdown() -> str:
    """The table of every scenario field (key, meaning, unit, default), as it stands in the README."""
    return _markdown(FIELDS)
