"""The table of every scenario field: its key path, type, unit, default and meaning, declared once.

Validation, the error messages, ``cybership-harness fields`` and the docs' field table all derive from
:data:`FIELDS`, by the schema engine (:mod:`harness.scenarios.schema`). A controller's parameters are not here: each
factory declares its own (:mod:`harness.scenarios.registry`), and ``[controller.params]`` is checked against that.
"""

from __future__ import annotations

from harness.judge.claims import CLAIMS
from harness.scenarios import registry
from harness.scenarios.schema import REQUIRED, Field
from harness.scenarios.schema import fields_markdown as _markdown
from harness.scenarios.target import PATHS
from harness.truth.params import MODELS

__all__ = ["FIELDS", "SECTIONS", "REQUIRED_SECTIONS", "fields_markdown"]


def _registered_kinds() -> tuple[str, ...]:
    return registry.kinds()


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

_CONST = ("disturbance.kind", ("constant",))
_SIN = ("disturbance.kind", ("sinusoidal",))
_GM = ("disturbance.kind", ("gauss_markov",))
_CUR = ("current.kind", ("constant", "gauss_markov"))
_THR = ("fleet.actuators", ("thrusters",))
_WAV = ("waves.kind", ("jonswap",))
_CUR_GM = ("current.kind", ("gauss_markov",))

FIELDS: tuple[Field, ...] = (
    Field("name", "str", None, "", "scenario name, used in output", default_doc="the file name without .toml"),
    Field("description", "str", "", "", "free text shown in summaries"),
    Field("duration", "float", REQUIRED, "s", "simulated time; a multiple of physics.control_period", positive=True),
    Field("seed", "int", 0, "", "seed of every random process (the Gauss-Markov disturbance)", nonnegative=True),
    Field("time_limit", "float", None, "s",
          "the longest wall-clock time the run may take once its model is built (the controller's reset and the "
          "control loop): a run still going then stops with the fault timeout and keeps what it finished "
          "(--time-limit sets it; see 'Time limits')",
          positive=True, default_doc="none in run; in campaign, compare and falsify 60 s + 10 x duration"),
    Field("requirements", "requirements", (), "",
          "[[requirements]] tables: name (an identifier, unique; the verdict's name), formula (Signal Temporal "
          "Logic in RTAMT's syntax over the signals of `cybership-harness signals`, time bounds in s) and "
          "description; each is judged beside the claims, its margin the formula's robustness at t = 0 (see "
          "'Requirements'); guide = true (default false) makes it a guide: judged and shown, never claimed (a "
          "campaign's guides are marked so)", default_doc="none"),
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
          "the controller's parameters, as its factory declares them ('cybership-harness controllers --params "
          "NAME' prints them): validated against the declaration, every one filled in with its default",
          default_doc="{}"),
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
    Field("verdicts.growth_factor", "float", 1.25, "-",
          "bounded: the growth allowed of the envelope of each component of nu and tau over [settle_time, duration]: "
          "it fails when the Theil-Sen trend's lower confidence bound of a growth is beyond this (1.25: +25 %)",
          positive=True),
    Field("verdicts.growth_window", "float", 30.0, "s",
          "bounded: growth is judged only over a settled window [settle_time, duration] at least this long",
          nonnegative=True),
    Field("verdicts.growth_windows", "int", 10, "",
          "bounded: K, the number of equal windows [settle_time, duration] is cut into, an envelope each: the points "
          "of the growth trend (at least 3); the fast-growth trend takes 3 K", positive=True),
    Field("verdicts.growth_fast_factor", "float", 4.0, "-",
          "bounded: the growth allowed in the fast-growth test (the trend over 3 K windows): it fails when the "
          "lower confidence bound of a growth is beyond this", positive=True),
    Field("verdicts.growth_alpha", "float", 0.01, "-",
          "bounded: the family-wise false-alarm level of the two trend tests, Bonferroni over both and the 6 N "
          "signals (each bound one-sided at growth_alpha / 12 N)", positive=True),
    Field("verdicts.bound", "float", 1e9, "-", "bounded: states and tau must stay below this in magnitude",
          positive=True),
    Field("verdicts.claims", "names", None, "",
          "the claims the scenario makes, when it narrows them on purpose (the others are reported as not claimed, "
          "not as unjudged); by default every claim that applies: no_collision with two vessels or more, "
          "connectivity with links, region_tracking with a target and bounded in closed loop",
          choices=CLAIMS[:4], default_doc="every claim that applies"),
    Field("verdicts.region_window", "float", 10.0, "s",
          "region_tracking is judged only over a settled window [settle_time, end] at least this long (one sample "
          "says nothing of staying in the region)", nonnegative=True),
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


def fields_markdown() -> str:
    """The table of every scenario field (key, meaning, unit, default), in Markdown (``cybership-harness fields``)."""
    return _markdown(FIELDS)
