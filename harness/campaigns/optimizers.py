"""Falsification's optimisers: plugins with an ask/tell interface, found by entry point, as controllers are.

An optimiser searches the unit cube [0, 1]^D of a campaign's free dimensions (:mod:`harness.campaigns.falsify`
maps it to the search box) for a point of small objective: a robustness value, negative where a run fails. It is
made by a factory registered under the entry-point group ``cybership_harness.optimizers`` (:data:`GROUP`)::

    # pyproject.toml of a distribution that provides one
    [project.entry-points."cybership_harness.optimizers"]
    my_search = "my_package.search:make"

    def make(dims: int, *, seed: int, budget: int) -> Optimizer: ...

and the object it returns has

* ``ask() -> sequence of points``: the next generation, one or more points of [0, 1]^dims (arrays of length
  dims), evaluated in parallel on the Dask engine. Points outside the cube are clipped to it;
* ``tell(points, values)``: the objective of each point asked, in order (as floats clipped to [-1000, 1000]; a
  point that gave no evidence, refused or lost, is told +1000). The search may end a generation early at the
  budget: it then tells the points it ran, a prefix of those asked;
* optionally ``observe(points, signals)``, called before ``tell``: ``signals`` maps a name to a value per point,
  the objective (``"objective"``, what ``tell`` gets: in its unit for one verdict or requirement, else relative)
  and each requirement of the search's objective set and its guides, relative to its scale (margin / scale) so
  that they compare (docs/falsification.md). An optimiser that searches
  on more than one signal uses them; the others ignore them;
* optionally ``settings() -> dict``, reported in falsification.json.

Whether a point falsified is the harness's judgement, never the optimiser's. The bundled optimisers are registered
the same way, in this project's ``pyproject.toml``:

* ``random``: uniform points (``numpy.random.default_rng(seed)``): the baseline;
* ``halton``: scipy's scrambled Halton sequence (``scipy.stats.qmc.Halton``), seeded: space-filling;
* ``cmaes``: pycma's CMA-ES from the box's centre, with IPOP restarts (Auger & Hansen, CEC 2005);
* ``tpe``: Optuna's multivariate tree-structured Parzen estimator, a model-based optimiser (Optuna pinned);
* ``portfolio`` (the default): uniform points with two of the box's corners, then, every other generation, local
  CMA-ES searches, one per signal, chosen by a bandit (UCB1) on how much each improves its own signal.
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
import warnings

import numpy as np

GROUP = "cybership_harness.optimizers"
DEFAULT = "portfolio"
SIGMA0 = 0.3  # cmaes's initial step, in units of the unit cube's side
LOCAL_SIGMA0 = 0.2  # portfolio's local searches' initial step (chosen by measurement: docs/falsification.md)
IMPROVEMENT = 1e-4  # an improvement of the best objective (relative margins: 0.01 % of a threshold) that counts
MAX_CORNERS = 4  # corners(): all 2^D up to this many, else this many distinct ones drawn at random


class OptimizerError(ValueError):
    """An optimiser that cannot be found, loaded or made: one line, naming ``--optimizer``."""


def population(dims: int) -> int:
    """pycma's default population, 4 + floor(3 ln D): the generation of every bundled optimiser."""
    return 4 + int(3 * math.log(max(dims, 1)))


@functools.cache
def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for ep in importlib.metadata.entry_points(group=GROUP):
        found.setdefault(ep.name, ep)
    return found


def names() -> tuple[str, ...]:
    """The registered optimisers' names, sorted."""
    return tuple(sorted(_entry_points()))


def registered() -> list[dict]:
    """For ``cybership-harness optimizers``: name, factory, distribution and version, and the default marked."""
    out = []
    for name in names():
        ep = _entry_points()[name]
        out.append({"name": name, "factory": ep.value, "distribution": ep.dist.name if ep.dist else None,
                    "version": ep.dist.version if ep.dist else None, "default": name == DEFAULT})
    return out


def make(name: str, dims: int, *, seed: int, budget: int):
    """The optimiser registered as ``name``, made for ``dims`` dimensions. :class:`OptimizerError` (one line)
    when it is not registered, or its factory cannot be loaded or raises."""
    from harness.scenarios.registry import one_line
    from harness.scenarios.schema import suggest

    ep = _entry_points().get(name)
    if ep is None:
        raise OptimizerError(f"--optimizer: no optimizer named {name!r} is registered{suggest(name, list(names()))}; "
                             f"registered: {', '.join(names())}")
    try:
        return ep.load()(dims, seed=seed, budget=budget)
    except BaseException as exc:  # noqa: BLE001 - the plugin's failure, in one line
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise OptimizerError(f"--optimizer: cannot make optimizer {name!r} ({ep.value}): {one_line(exc)}") from None


def settings_of(optimizer, name: str, dims: int) -> dict:
    """What falsification.json reports of an optimiser: its name, dimensions, and its own ``settings()``."""
    out = {"name": name, "dimensions": dims}
    ep = _entry_points().get(name)
    if ep is not None and ep.dist is not None:
        out["distribution"] = f"{ep.dist.name} {ep.dist.version}"
    if hasattr(optimizer, "settings"):
        from harness.scenarios.registry import one_line

        try:
            out.update(optimizer.settings())
        except Exception as exc:  # noqa: BLE001 - a plugin's report of itself failed: say so, keep the search
            out["settings_error"] = one_line(exc)
    return out


# --- the bundled optimisers -------------------------------------------------------------------------------------


class RandomSearch:
    """Uniform points of [0, 1]^D, a generation of :func:`population` at a time: the baseline."""

    def __init__(self, dims: int, *, seed: int, budget: int):
        self.dims, self.lam = dims, population(dims)
        self.rng = np.random.default_rng(seed)

    def ask(self):
        return list(self.rng.random((self.lam, self.dims)))

    def tell(self, points, values):
        pass

    def settings(self) -> dict:
        return {"sampler": "numpy.random.default_rng(seed).random", "population": self.lam}


class HaltonSearch:
    """scipy's scrambled Halton sequence (Owen scrambling, seeded), a generation of :func:`population` at a time."""

    def __init__(self, dims: int, *, seed: int, budget: int):
        from scipy.stats import qmc

        self.lam = population(dims)
        self.engine = qmc.Halton(d=dims, scramble=True, seed=np.random.default_rng(seed))

    def ask(self):
        return list(self.engine.random(self.lam))

    def tell(self, points, values):
        pass

    def settings(self) -> dict:
        import scipy

        return {"sampler": f"scipy {scipy.__version__} stats.qmc.Halton(scramble=True)", "population": self.lam}


def pycma_seed(seed: int) -> int:
    """pycma's seed for ``--seed`` S: never 0, which pycma takes as the clock."""
    return int(np.random.SeedSequence([seed]).generate_state(1)[0] % (2**31 - 1)) + 1


def stagnation(dims: int, popsize: int) -> int:
    """Generations without an improvement of the best objective by :data:`IMPROVEMENT` after which CMA-ES restarts:
    10, or more for a large search (about 30 D / popsize, the evaluations of a few steps in every direction)."""
    return max(10, int(30 * dims / popsize))


class CMAES:
    """pycma's CMA-ES by ask/tell on [0, 1]^D (its ``bounds`` option), from ``x0`` (the centre) with step
    ``sigma0`` and pycma's default population. It restarts as IPOP-CMA-ES does when pycma stops by its own
    tolerances, or when the best objective has not improved by :data:`IMPROVEMENT` for :func:`stagnation`
    generations (a search stuck in a minimum that does not falsify, on a deceptive landscape): from a uniform random
    point of the box (seeded by (seed, restart)), with twice the population and the next seed."""

    def __init__(self, dims: int, *, seed: int, budget: int, x0=None, sigma0: float = SIGMA0):
        self.dims, self.seed, self.sigma0 = dims, seed, sigma0
        self.restart, self.best, self.since = 0, math.inf, 0
        self.es = self._es(np.full(dims, 0.5) if x0 is None else np.clip(np.asarray(x0, float), 0, 1))
        self.asked = None

    def _es(self, x0):
        import cma

        options = {"bounds": [0.0, 1.0], "seed": pycma_seed(self.seed + 7919 * self.restart), "verbose": -9,
                   "popsize": population(self.dims) * 2**self.restart}
        if self.dims == 1:  # pycma's bounded search cannot run in one dimension (its tell raises): a second,
            x0 = np.append(x0, 0.5)  # dummy coordinate the objective ignores, dropped from what is asked
        with warnings.catch_warnings():  # pycma warns of a 2-D search of a 1-D problem
            warnings.simplefilter("ignore")
            return cma.CMAEvolutionStrategy(x0, self.sigma0, options)

    def ask(self):
        if self.es.stop() or self.since >= stagnation(self.dims, population(self.dims) * 2**self.restart):
            self.restart += 1
            self.es = self._es(np.random.default_rng([self.seed, self.restart]).random(self.dims))
            self.best, self.since = math.inf, 0
        self.asked = [np.asarray(x, float) for x in self.es.ask()]
        return [x[:self.dims] for x in self.asked]

    def tell(self, points, values):
        if self.asked is not None and len(points) == len(self.asked):
            self.es.tell(self.asked, list(values))
        self.asked = None
        generation_best = min(values) if len(values) else math.inf
        self.since = 0 if generation_best < self.best - IMPROVEMENT else self.since + 1
        self.best = min(self.best, generation_best)

    def settings(self) -> dict:
        import cma

        return {"library": f"cma {cma.__version__}", "x0": "centre of the box", "sigma0": self.sigma0,
                "bounds": [0.0, 1.0], "population": population(self.dims),
                "restarts": "IPOP: when pycma stops, or after "
                f"{stagnation(self.dims, population(self.dims))} generations without an improvement of "
                f"{IMPROVEMENT:g}: from a random point, twice the population, the next seed"}


class TPE:
    """Optuna's multivariate TPE sampler (seeded, ``constant_liar`` for a generation asked at once), over D
    uniform parameters in [0, 1]: a model-based search (Bergstra et al., NeurIPS 2011; Falkner et al., 2018)."""

    def __init__(self, dims: int, *, seed: int, budget: int):
        import optuna
        from optuna.distributions import FloatDistribution

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.lam = population(dims)
        with warnings.catch_warnings():  # multivariate and constant_liar are "experimental" in Optuna
            warnings.simplefilter("ignore")
            sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                                 n_startup_trials=self.lam)
        self.study = optuna.create_study(sampler=sampler)
        self.space = {f"u{i}": FloatDistribution(0.0, 1.0) for i in range(dims)}
        self.trials = []

    def ask(self):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.trials = [self.study.ask(self.space) for _ in range(self.lam)]
        return [np.array([t.params[k] for k in self.space]) for t in self.trials]

    def tell(self, points, values):
        for trial, value in zip(self.trials, values):
            self.study.tell(trial, float(value))
        for trial in self.trials[len(values):]:  # asked, but not run (the budget ended the generation)
            self.study.tell(trial, state=__import__("optuna").trial.TrialState.FAIL)
        self.trials = []

    def settings(self) -> dict:
        import optuna

        return {"library": f"optuna {optuna.__version__}", "sampler": "TPESampler(multivariate=True, "
                f"constant_liar=True, n_startup_trials={self.lam})", "population": self.lam}


def corners(dims: int, seed: int, most: int = MAX_CORNERS) -> np.ndarray:
    """The box's corners in an order drawn from ``seed``: all 2^D when there are at most ``most``, else ``most``
    distinct ones drawn uniformly."""
    rng = np.random.default_rng([seed, 1])
    if 2**dims <= most:
        every = np.array([[(k >> i) & 1 for i in range(dims)] for k in range(2**dims)], float)
        return every[rng.permutation(len(every))]
    chosen: dict[tuple, None] = {}
    while len(chosen) < most:  # bounded: most < 2^D distinct corners exist
        chosen.setdefault(tuple(rng.integers(0, 2, dims)), None)
    return np.array(list(chosen), float)


class Portfolio:
    """Corners and uniform points first, local search on every signal once they have not sufficed:

    1. **Uniform points with two corners**: the first generation is uniform points and, last, two of the box's
       corners (:func:`corners`, drawn from the seed); then uniform points. Failures in this harness are often at an
       extreme of the box (the largest disturbance, the strongest mismatch), where a search led by margins may never
       go on a deceptive landscape; the uniform points are the baseline's own stream
       (``numpy.random.default_rng(seed)``, as ``random``), so that what the corners and the local searches add or
       cost is measured against it with common random numbers. The corners come last in their generation and are
       two: more, or earlier, delay the problems whose failure is inside the box (measured:
       ``benchmarks/portfolio_design.py``, docs/falsification.md).
    2. **After :data:`EXPLORE` of the budget** (at least two generations), every other generation goes to a **local
       CMA-ES search, one per signal** (the objective, and each requirement of the objective set and its guides,
       :meth:`observe`): each starts at the best point of everything evaluated so far by its own signal, with step
       :data:`LOCAL_SIGMA0` and IPOP restarts. Which one is chosen by UCB1 (Auer et al., 2002) on its reward: the
       relative improvement of its own signal's best in the generations it was given, clipped to [0, 1]. A signal
       that warns of a failure (thrust headroom shrinking toward a head wind) gets the generations while it
       improves, though the objective's smallest margin lies elsewhere. The others stay uniform.
    """

    CORNERS = 2  # the corners tried, last in the first generation
    CORNERS_FIRST = False  # benchmarks/portfolio_design.py: the corners first instead
    EXPLORE = 0.25  # the fraction of the budget of uniform points (and corners) before local searches begin
    SIGMA = LOCAL_SIGMA0

    def __init__(self, dims: int, *, seed: int, budget: int):
        self.dims, self.seed, self.budget, self.lam = dims, seed, budget, population(dims)
        self.rng = np.random.default_rng(seed)  # random's stream
        self.queue: list[np.ndarray] = []
        self.corners = list(corners(dims, seed, self.CORNERS))
        self.explore = max(2 * self.lam, int(self.EXPLORE * budget))
        self.generation = 0
        self.points: list[np.ndarray] = []
        self.signals: dict[str, list[float]] = {}
        self.arms: dict[str, dict] = {}  # signal -> {"es": CMAES, "pulls", "reward"}
        self.current = None

    def _uniform(self, n: int) -> list[np.ndarray]:
        while len(self.queue) < n:  # drawn a generation at a time, as random draws them
            self.queue += list(self.rng.random((self.lam, self.dims)))
        out, self.queue = self.queue[:n], self.queue[n:]
        return out

    def observe(self, points, signals):
        for name, values in signals.items():
            self.signals.setdefault(name, [math.inf] * len(self.points)).extend(float(v) for v in values)
        self._pending = len(points)

    def ask(self):
        self.generation += 1
        self.current = None
        if self.generation == 1:
            k = min(len(self.corners), self.lam - 1)
            if self.CORNERS_FIRST:
                return self.corners[:k] + self._uniform(self.lam - k)
            return self._uniform(self.lam - k) + self.corners[:k]
        if len(self.points) < self.explore or self.generation % 2 == 1:
            return self._uniform(self.lam)
        name = self._choose()
        arm = self.arms.get(name)
        if arm is None:
            best = int(np.argmin(self._signal(name)))
            arm = self.arms[name] = {"es": CMAES(self.dims, seed=self.seed + 104729 * (len(self.arms) + 1),
                                                 budget=self.budget, x0=self.points[best], sigma0=self.SIGMA),
                                     "pulls": 0, "reward": 0.0}
        self.current = name
        self._before = min(self._signal(name))
        return arm["es"].ask()

    def tell(self, points, values):
        values = [float(v) for v in values]
        if not self.signals or getattr(self, "_pending", None) != len(points):  # no observe: the objective alone
            self.signals.setdefault("objective", [math.inf] * len(self.points)).extend(values)
        self._pending = None
        self.points.extend(np.asarray(p, float) for p in points)
        for name, column in self.signals.items():  # a signal not given for this generation: no evidence
            column.extend([math.inf] * (len(self.points) - len(column)))
        if self.current is not None:
            arm = self.arms[self.current]
            own = self._signal(self.current)[-len(points):]
            arm["es"].tell(points, own)
            after = min(self._signal(self.current))
            gain = (self._before - after) / max(abs(self._before), 1e-9) if math.isfinite(self._before) else 0.0
            arm["pulls"] += 1
            arm["reward"] += float(np.clip(gain, 0.0, 1.0))

    def _signal(self, name: str) -> list[float]:
        return self.signals.get(name) or [math.inf] * len(self.points)

    def _choose(self) -> str:
        names = list(self.signals) or ["objective"]
        for name in names:  # every signal once, in order (the objective first)
            if name not in self.arms:
                return name
        total = sum(a["pulls"] for a in self.arms.values())
        return max(names, key=lambda n: self.arms[n]["reward"] / self.arms[n]["pulls"]
                   + math.sqrt(2 * math.log(total) / self.arms[n]["pulls"]))

    def settings(self) -> dict:
        return {"population": self.lam, "stage 1": f"uniform points (numpy.random.default_rng(seed), random's stream) "
                f"with {len(self.corners)} of the box's corners last in the first generation, for {self.explore} "
                "simulations", "stage 2": "every other generation uniform; the others a local CMA-ES per signal "
                f"(sigma0 {self.SIGMA}, from its signal's best point, IPOP restarts), a generation at a time by "
                "UCB1 on the relative improvement of its signal"}
