"""Campaign files: a scenario and the uncertainty it is run across, sampled into complete run scenarios.

A campaign file is TOML::

    name = "paper_monte_carlo"
    scenario = "paper_2014"            # a bundled scenario's name, or a path relative to this file
    sampler = "monte_carlo"            # monte_carlo | sobol | grid | saltelli
    runs = 200                         # monte_carlo, sobol, saltelli (at most); a grid has the product of its axes
    seed = 7                           # run k's draws depend only on (seed, k)
    duration = 60.0                    # optional: overrides the scenario's duration

    [[vary]]
    key = "fleet.initial_eta"          # any numeric scenario field, by its key path
    offset = [0.3, 0.3, 0.2]           # additive, uniform in [-offset, +offset], element-wise, every row

    [[vary]]
    key = "disturbance.force"          # absolute, uniform in the box [low, high]
    low = [-1.0, -1.0, 0.0]
    high = [1.0, 1.0, 0.0]

    [[vary]]
    key = "target.speed"
    values = [0.5, 1.0, 1.5]           # a discrete choice (an axis, with sampler = "grid")

    [[vary]]
    key = "seed"
    values = "per_run"                 # every run its own seed for the random processes

Every problem is one line naming its key path (``vary[1].low: ...``), raised together as a
:class:`harness.scenarios.schema.ScenarioError`, as a scenario's are. :func:`expand` turns a campaign into its runs: each a
complete scenario document, validated by the scenario rules; a sample that breaks them (vessels starting within L)
is *refused*, with the rule, and never run. A run's id is a content hash of its complete scenario (but its name and
its ``time_limit``, which change nothing the run computes). Every run has a time limit: ``--time-limit``
(:attr:`Campaign.time_limit`), else the scenario's ``time_limit``, else :func:`default_time_limit` of its duration.

Sampling. ``monte_carlo``: run k draws from ``numpy.random.default_rng([seed, k])``, axis by axis, so its values
depend only on (seed, k), not on the number of runs. ``sobol``: scrambled Sobol points (``scipy.stats.qmc``,
seeded), one dimension per continuous element and per discrete axis. ``grid``: the product of the ``values`` axes,
in file order (the last axis fastest). ``saltelli``: Saltelli's design for Sobol' indices
(:mod:`harness.campaigns.sensitivity`): n base samples of d + 2 runs each, n the largest power of 2 that ``runs``
affords (the campaign runs n (d + 2) runs, said before it starts); the engine then writes ``sensitivity.json`` and
``fig_sensitivity.png``. ``values = "per_run"`` on ``seed`` gives run k the seed drawn from
``numpy.random.SeedSequence([seed, k])``, whatever the sampler (but saltelli, whose indices assume a margin that
depends on the varied values only).
"""

from __future__ import annotations

import hashlib
import itertools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness.scenarios.schema import ScenarioError, suggest

RECORD_MODES = ("worst", "all", "none")  # which runs of a campaign (or compare) keep their folders: --record

SAMPLERS = ("monte_carlo", "sobol", "grid", "saltelli")
TOP_KEYS = ("name", "description", "scenario", "sampler", "runs", "seed", "duration", "vary", "requirements", "guides")
AXIS_KEYS = ("key", "offset", "low", "high", "values", "distribution", "mean", "sigma")
DISTRIBUTIONS = ("uniform", "normal", "truncated_normal")  # of a [[vary]] box: its values' law
PER_RUN = "per_run"
#: The most runs a campaign may have: every row is held in memory (about 1 kB) and results.parquet is rewritten
#: whole every WRITE_EVERY_S; a million rows is about 1 GB and a few seconds per write.
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Axis:
    """One ``[[vary]]`` entry: ``kind`` is offset, box, values or per_run."""

    key: str
    kind: str
    offset: np.ndarray | None = None
    base: np.ndarray | None = None  # the scenario file's value an offset is added to (every element its own draw)
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    values: tuple = ()
    distribution: str = "uniform"  # a box's law: uniform on [low, high], normal (mean, sigma), truncated_normal
    mean: np.ndarray | None = None  # normal and truncated_normal: the normal law's, before truncation
    sigma: np.ndarray | None = None

    @property
    def continuous_size(self) -> int:
        """The uniform numbers one sample of this axis takes (element-wise offsets and boxes; 1 for a choice)."""
        if self.kind == "offset":
            return int(np.size(self.base))
        if self.kind == "box":
            return int(np.size(self.low if self.low is not None else self.mean))
        return 1 if self.kind == "values" else 0


@dataclass(frozen=True)
class Campaign:
    name: str
    description: str
    scenario: Path  # the scenario file
    sampler: str
    runs: int
    seed: int
    duration: float | None
    axes: tuple[Axis, ...]
    source: str
    document: dict = field(repr=False, default_factory=dict)  # the scenario file's document
    params: dict = field(default_factory=dict)  # --param: [controller.params] keys set for every run
    time_limit: float | None = None  # --time-limit (s): every run's, in place of the scenario's and the default
    guides: tuple[str, ...] = ()  # falsify: requirements whose robustness guides the search, not its objective


#: A campaign's run whose scenario sets no ``time_limit`` (and no ``--time-limit`` is given) gets
#: TIME_LIMIT_BASE + TIME_LIMIT_PER_SECOND x duration s of wall time (:func:`default_time_limit`).
TIME_LIMIT_BASE, TIME_LIMIT_PER_SECOND = 60.0, 10.0


#: What a campaign's estimate before it starts assumes: vessel-seconds simulated per second of wall time on one
#: worker (the paper scenario, 8 vessels with the per-vessel bundled law: 26x real time, about 210; the
#: performance page), and the seconds each run costs besides (its model, its controller, its files).
VESSEL_SECONDS_PER_SECOND, RUN_OVERHEAD_S = 200.0, 1.0


def estimated_seconds(runs: int, duration: float, vessels: int, workers: int) -> float:
    """About how long ``runs`` runs of ``duration`` s with ``vessels`` vessels take on ``workers`` workers: said
    before a campaign starts (its progress line then says how long is left from what it measures)."""
    per_run = RUN_OVERHEAD_S + duration * vessels / VESSEL_SECONDS_PER_SECOND
    return runs * per_run / max(1, workers)


def default_time_limit(duration: float) -> float:
    """The time limit (s of wall time, counted once the model is built) of a campaign's run of ``duration``
    simulated seconds that sets none: 60 s + 10 x duration. The slowest configuration measured (1024 vessels) runs
    its loop at about real time (docs/performance.md), so a run that works finishes well within ten times its
    duration, and the 60 s leave a controller's reset (loading its weights, say) and a short run room; a controller
    that hangs costs its worker a bounded time."""
    return TIME_LIMIT_BASE + TIME_LIMIT_PER_SECOND * float(duration)


@dataclass(frozen=True)
class Run:
    """One sampled run: its index, its id (a content hash of ``text``), the varied values (a column per key path
    and element), and either the scenario text to run or the reason it was refused."""

    index: int
    id: str
    values: dict
    text: str
    refused: str | None = None
    seed: int = 0  # the seed of the run's random processes


def load(path, search: bool = False, params: dict | None = None) -> Campaign:
    """Read and validate a campaign file (every problem one line with its key path; raises ScenarioError). With
    ``search`` (``falsify``: the axes are a box to search), ``sampler`` and ``runs`` may be left out. ``params``
    (``--param``) are set in every run's ``[controller.params]``; they are checked by
    :func:`harness.scenarios.scenario.check_params` when the controllers are known."""
    from harness.resources import bundled_scenarios
    from harness.scenarios.scenario import read_document

    path = Path(path)
    source = str(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(["no such file"], source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([f"cannot read: {exc}"], source) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"not valid TOML: {exc}"], source) from None
    problems: list[str] = []
    for key in document:
        if key not in TOP_KEYS:
            problems.append(f"{key}: unknown key{suggest(key, list(TOP_KEYS))} (campaign keys: {', '.join(TOP_KEYS)})")
    scenario_spec = document.get("scenario")
    scenario_path = None
    if not isinstance(scenario_spec, str):
        problems.append("scenario: required, a bundled scenario's name or a path relative to this file")
    else:
        candidate = path.parent / scenario_spec
        bundled = bundled_scenarios()
        scenario_path = candidate if candidate.exists() else bundled.get(scenario_spec)
        if scenario_path is None:
            problems.append(f"scenario: {scenario_spec!r} is neither a file beside the campaign nor a bundled scenario"
                            f"{suggest(scenario_spec, list(bundled))} ({', '.join(bundled)})")
    sampler = document.get("sampler", "monte_carlo")
    if sampler not in SAMPLERS and not search:
        problems.append(f"sampler: expected one of {', '.join(SAMPLERS)}, got {sampler!r}"
                        f"{suggest(sampler, list(SAMPLERS)) if isinstance(sampler, str) else ''}")
    seed = document.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        problems.append(f"seed: expected an integer >= 0, got {seed!r}")
    duration = document.get("duration")
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, (int, float))
                                 or not duration > 0 or not math.isfinite(duration)):
        problems.append(f"duration: expected a positive number of seconds, got {duration!r}")
    base = None
    if scenario_path is not None:
        try:
            base, _ = read_document(scenario_path)
        except ScenarioError as exc:
            problems += [f"scenario: {scenario_path}: {p}" for p in exc.problems]
    axes = []
    vary = document.get("vary", [])
    if not isinstance(vary, list) or not all(isinstance(v, dict) for v in vary):
        problems.append("vary: expected [[vary]] tables")
        vary = []
    numeric, defaults = _numeric_keys(base, None if scenario_path is None else str(scenario_path))
    for i, table in enumerate(vary):
        axis = _axis(table, f"vary[{i}]", base, problems, numeric, defaults)
        if axis is not None:
            axes.append(axis)
    keys = [a.key for a in axes]
    for k in sorted({k for k in keys if keys.count(k) > 1}):
        problems.append(f"vary: {k} is varied more than once")
    runs = document.get("runs")
    if search:  # falsify: the axes are a box to search; sampler and runs are not used
        runs = 0
    elif sampler == "grid":
        if runs is not None:
            problems.append("runs: not used with sampler = grid (a grid has the product of its axes)")
        for i, axis in enumerate(axes):
            if axis.kind in ("offset", "box"):
                problems.append(f"vary[{i}]: a grid takes axes of values only (or sampler = monte_carlo or sobol)")
        runs = math.prod(len(a.values) for a in axes if a.kind == "values") if axes else 1
    elif runs is None:
        problems.append("runs: required, the number of samples (an integer >= 1)")
    elif isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        problems.append(f"runs: expected an integer >= 1, got {runs!r}")
    if sampler == "saltelli" and not search and isinstance(runs, int) and not isinstance(runs, bool) and runs >= 1:
        runs = _saltelli_runs(runs, axes, problems)
    if isinstance(runs, int) and not isinstance(runs, bool) and runs > MAX_RUNS:
        problems.append(f"{'runs' if sampler != 'grid' else 'vary'}: {runs:,} runs is more than a campaign's table "
                        f"holds ({MAX_RUNS:,}: its rows are kept in memory and results.parquet is rewritten "
                        f"whole); split it into campaigns of other seeds")
    if base is not None and ("requirements" in document or (base.get("requirements") and duration is not None)):
        base = _with_requirements(base, document.get("requirements"), duration, scenario_path, problems)
    guides = _guides(document.get("guides", []), base, problems)
    if base is not None and not problems:
        base = marked_guides(base, guides)
    if problems:
        raise ScenarioError(problems, source)
    return Campaign(str(document.get("name", path.stem)), str(document.get("description", "")), scenario_path,
                    sampler, int(runs), int(seed), None if duration is None else float(duration), tuple(axes), source,
                    base, dict(params or {}), guides=guides)


def _guides(guides, base: dict | None, problems: list[str]) -> tuple[str, ...]:
    """``guides``: names of requirements the runs are judged on (the scenario's or the campaign's) whose
    robustness falsify gives its optimiser as signals that warn of a failure, without a failure of theirs
    falsifying (docs/falsification.md)."""
    if not isinstance(guides, list) or not all(isinstance(g, str) for g in guides):
        problems.append(f"guides: expected a list of requirement names, got {guides!r}")
        return ()
    if base is None:
        return tuple(guides)
    written = [r.get("name") for r in base.get("requirements") or [] if isinstance(r, dict)]
    for i, name in enumerate(guides):
        if name not in written:
            problems.append(f"guides[{i}]: {name!r} is not a requirement of the campaign or its scenario"
                            f"{suggest(name, written)}" + (f" ({', '.join(written)})" if written else
                                                          " (it has none: add [[requirements]])"))
    for name in sorted({g for g in guides if guides.count(g) > 1}):
        problems.append(f"guides: {name} is named more than once")
    return tuple(guides)


def marked_guides(base: dict, guides, unmark=()) -> dict:
    """The scenario document with its requirements named in ``guides`` marked ``guide = true`` (judged and shown
    in every run, never claimed: a guide warns of a failure, it is not one). A requirement its file marked stays
    marked; ``unmark`` names requirements marked by a campaign's ``guides`` that are guides no longer."""
    def mark(r):
        kept = {k: v for k, v in r.items() if k != "guide"}
        guide = r.get("name") in guides or (r.get("guide") and r.get("name") not in unmark)
        return kept | ({"guide": True} if guide else {})

    requirements = [mark(r) for r in base.get("requirements") or []]
    return {**base, "requirements": requirements} if requirements else base


def with_guides(campaign: "Campaign", guides) -> "Campaign":
    """The campaign with ``guides`` in place of its file's ``guides`` (``falsify --guide``), its runs' scenarios
    marked so (a requirement marked ``guide = true`` in its own table stays a guide)."""
    import dataclasses

    unmark = [g for g in campaign.guides if g not in guides]
    return dataclasses.replace(campaign, guides=tuple(guides),
                               document=marked_guides(campaign.document, guides, unmark))


def _saltelli_runs(runs: int, axes: list[Axis], problems: list[str]) -> int:
    """The runs of Saltelli's design that ``runs`` affords (n (d + 2), n a power of 2), or ``runs`` with the
    problem said."""
    from harness.campaigns.sensitivity import base_samples, runs_needed

    if any(a.kind == "per_run" for a in axes):
        problems.append('sampler: saltelli takes no seed = "per_run" axis (Sobol\' indices assume a margin that '
                        "depends on the varied values only; a new noise seed per run adds to every total index)")
        return runs
    d = len(_free(axes))
    try:
        return runs_needed(base_samples(runs, d), d)
    except ValueError as exc:
        problems.append(f"runs: {exc}")
        return runs


def _with_requirements(base: dict, requirements, duration, scenario_path, problems: list[str]) -> dict:
    """The scenario document with the campaign's ``[[requirements]]`` added after its own, every run judged on
    them; each checked against the scenario (its signals, the campaign's duration) with the campaign file's key
    paths (``requirements[0].formula``)."""
    from harness.scenarios.fields import FIELDS
    from harness.scenarios.scenario import parse
    from harness.scenarios.schema import convert

    own = list(base.get("requirements") or [])
    if own and duration is not None:  # the scenario's own, over the campaign's duration
        try:
            parse({**base, "duration": duration}, source=str(scenario_path), resolve=False)
        except ScenarioError as exc:
            problems += [f"scenario: {scenario_path}: {q} (with the campaign's duration = {duration:g} s)"
                         for q in exc.problems if q.startswith("requirements")]
    if requirements is None:
        return base
    field_ = next(f for f in FIELDS if f.key == "requirements")
    mine = convert(field_, requirements, "requirements", problems)
    if mine is None:
        return base
    taken = {r.get("name") for r in own if isinstance(r, dict)}
    for i, r in enumerate(mine):
        if r["name"] in taken:
            problems.append(f"requirements[{i}].name: {r['name']!r} is a requirement of the scenario "
                            f"{scenario_path} already")
    alone = {**base, "requirements": mine}
    if duration is not None:
        alone["duration"] = duration
    try:
        parse(alone, source=str(scenario_path), resolve=False)
    except ScenarioError as exc:
        problems += [q for q in exc.problems if q.startswith("requirements")]
    return {**base, "requirements": own + mine}


NUMERIC = ("float", "int", "vec3", "vec3_or_rows3", "rows3")


def _numeric_keys(base: dict | None, source: str | None) -> tuple[dict[str, str], dict[str, object]]:
    """The key paths a ``[[vary]]`` can name, with their types: every numeric scenario field, and the numeric
    parameters the scenario's controller declares (``controller.params.k2``), with their defaults (an offset
    needs a value to offset when the file leaves a parameter at its default)."""
    from harness.scenarios import registry
    from harness.scenarios.fields import FIELDS

    numeric = {f.key: f.type for f in FIELDS if f.type in NUMERIC}
    defaults: dict[str, object] = {}
    table = base.get("controller") if isinstance(base, dict) else None
    if isinstance(table, dict):
        try:
            found = registry.find_in(table, source)
        except Exception:  # noqa: BLE001 - the scenario's own problem, reported when it is read
            return numeric, defaults
        for p in registry.declared(found.factory).parameters:
            if p.type_name in ("float", "int", "vec3"):
                key = f"{registry.PARAMS}.{p.name}"
                numeric[key] = p.type_name
                if p.default is not None and p.default is not registry.PARAMETER_REQUIRED:
                    defaults[key] = list(p.default) if isinstance(p.default, tuple) else p.default
    return numeric, defaults


def _axis(table: dict, where: str, base: dict | None, problems: list[str], numeric: dict[str, str],
          defaults: dict[str, object]) -> Axis | None:
    for key in table:
        if key not in AXIS_KEYS:
            problems.append(f"{where}.{key}: unknown key{suggest(key, list(AXIS_KEYS))} ([[vary]] keys: "
                            f"{', '.join(AXIS_KEYS)})")
    key = table.get("key")
    if not isinstance(key, str):
        problems.append(f"{where}.key: required, the key path of a numeric scenario field (or seed)")
        return None
    if key != "seed" and key not in numeric:
        problems.append(f"{where}.key: {key} is not a numeric scenario field or parameter of the scenario's "
                        f"controller{suggest(key, list(numeric) + ['seed'])}")
        return None
    distribution = table.get("distribution", "uniform")
    if distribution not in DISTRIBUTIONS:
        problems.append(f"{where}.distribution: expected one of {', '.join(DISTRIBUTIONS)}, got {distribution!r}"
                        f"{suggest(distribution, list(DISTRIBUTIONS)) if isinstance(distribution, str) else ''}")
        return None
    if distribution != "uniform":
        return _normal_axis(table, where, key, distribution, base, problems, numeric, defaults)
    for k in ("mean", "sigma"):
        if k in table:
            problems.append(f"{where}.{k}: only with distribution = \"normal\" or \"truncated_normal\"")
            return None
    given = [k for k in ("offset", "low", "values") if k in table]
    if len(given) != 1 or ("high" in table) != ("low" in table):
        problems.append(f"{where}: give exactly one of offset, low and high, or values")
        return None
    if "values" in table:
        values = table["values"]
        if values == PER_RUN:
            if key != "seed":
                problems.append(f'{where}.values: "per_run" is for key = "seed" only')
                return None
            return Axis(key, "per_run")
        if not isinstance(values, list) or not values:
            problems.append(f"{where}.values: expected a non-empty list (or \"per_run\" for seed)")
            return None
        kind = "int" if key == "seed" else numeric[key]
        shapes = {np.shape(v) for v in values}
        numbers = all(_is_number(x, integer=kind == "int") for v in values for x in np.ravel(np.asarray(v, object)))
        if not numbers or len(shapes) != 1 or (kind in ("float", "int") and shapes != {()}):
            problems.append(f"{where}.values: expected a list of {'integers' if kind == 'int' else 'numbers'}"
                            + ("" if kind in ("float", "int") else " or of lists of numbers, all of one shape")
                            + f" for {key}, got {values!r}")
            return None
        return Axis(key, "values", values=tuple(values))
    if key == "seed":
        problems.append(f'{where}: seed takes values = [...] or values = "per_run"')
        return None
    if numeric[key] == "int":
        problems.append(f"{where}: {key} is an integer field: give values = [...] (a range would give fractions)")
        return None
    current = _get(base, key) if base is not None else None
    if current is None:
        current = defaults.get(key)  # a controller's parameter left at its default
    if "offset" in table:
        offset = _numbers(table["offset"], f"{where}.offset", problems)
        if offset is None:
            return None
        if np.any(offset < 0):
            problems.append(f"{where}.offset: must be >= 0 (uniform in [-offset, +offset])")
        if current is None:
            problems.append(f"{where}: {key} is not in the scenario file: an offset needs a value to offset")
            return None
        base_value = np.asarray(current, float)
        try:
            np.broadcast_to(offset, base_value.shape)
        except ValueError:
            problems.append(f"{where}.offset: {offset.size} numbers do not fit {key} (shape {list(base_value.shape)})")
            return None
        return Axis(key, "offset", offset=offset, base=base_value)
    low = _numbers(table["low"], f"{where}.low", problems, rows=True)
    high = _numbers(table["high"], f"{where}.high", problems, rows=True)
    if low is None or high is None:
        return None
    if low.shape != high.shape:
        problems.append(f"{where}: low and high differ in shape ({low.size} and {high.size} numbers)")
        return None
    if np.any(high < low):
        problems.append(f"{where}.high: must be >= low, element-wise")
    # the box fits its field as an offset does: broadcast to the field's shape, every element its own draw (rows of
    # a field the scenario file does not set: the box gives their shape)
    shape = _field_shape(key, base, numeric, defaults, low)
    low = _fit(low, shape, f"{where}.low", key, problems)
    if low is None:  # high has low's shape: one line says it
        return None
    high = _fit(high, shape, f"{where}.high", key, problems)
    return Axis(key, "box", low=low, high=high)


def _field_shape(key: str, base: dict | None, numeric: dict[str, str], defaults: dict, given: np.ndarray):
    current = _get(base, key) if base is not None else None
    if current is None:
        current = defaults.get(key)
    shape = FIELD_SHAPES.get(numeric[key]) if current is None else np.shape(current)
    return given.shape if shape is None else shape


def _fit(value: np.ndarray, shape, where: str, key: str, problems: list[str]) -> np.ndarray | None:
    """``value`` broadcast to the field's ``shape`` (one number for all elements, or one for each), or None with the
    problem said."""
    if shape == () and value.size == 1:
        return value.reshape(())
    try:
        return np.broadcast_to(value, shape).copy()
    except ValueError:
        problems.append(f"{where}: {value.size} number{'s' if value.size != 1 else ''} do not fit {key} (shape "
                        f"{list(shape)}: give one number for every element, or one for all)")
        return None


def _normal_axis(table: dict, where: str, key: str, distribution: str, base, problems, numeric, defaults):
    """A ``[[vary]]`` of ``distribution = "normal"`` (mean, sigma) or ``"truncated_normal"`` (mean, sigma, low,
    high: the normal law's mean and sigma before truncation to [low, high]), element-wise, broadcast to the field."""
    wanted = ("mean", "sigma") + (("low", "high") if distribution == "truncated_normal" else ())
    for k in ("offset", "values") + (("low", "high") if distribution == "normal" else ()):
        if k in table:
            problems.append(f"{where}.{k}: not with distribution = {distribution!r} (it takes {', '.join(wanted)})")
            return None
    if key == "seed" or numeric.get(key) == "int":
        problems.append(f"{where}.distribution: {key} takes values = [...], not a {distribution} law")
        return None
    arrays = {}
    for k in wanted:
        if k not in table:
            problems.append(f"{where}.{k}: required with distribution = {distribution!r} ({', '.join(wanted)})")
            return None
        arr = _numbers(table[k], f"{where}.{k}", problems, rows=True)
        if arr is None:
            return None
        arrays[k] = arr
    shape = _field_shape(key, base, numeric, defaults, arrays["mean"])
    for k in wanted:
        arrays[k] = _fit(arrays[k], shape, f"{where}.{k}", key, problems)
        if arrays[k] is None:
            return None
    if np.any(arrays["sigma"] <= 0):
        problems.append(f"{where}.sigma: must be > 0, element-wise")
    if distribution == "truncated_normal" and np.any(arrays["high"] <= arrays["low"]):
        problems.append(f"{where}.high: must be > low, element-wise")
    return Axis(key, "box", low=arrays.get("low"), high=arrays.get("high"), distribution=distribution,
                mean=arrays["mean"], sigma=arrays["sigma"])


#: The shape of a numeric field of each type when the scenario file does not set it (rows: the box's own shape).
FIELD_SHAPES = {"float": (), "int": (), "vec3": (3,), "vec3_or_rows3": (3,)}


def _is_number(x, integer: bool = False) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    return isinstance(x, int) if integer else math.isfinite(x)


def _numbers(value, where: str, problems: list[str], rows: bool = False) -> np.ndarray | None:
    """A number or a list of numbers (and with ``rows``, a list of such lists: a law's element-wise parameters of a
    rows field such as ``fleet.initial_eta``)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim > (2 if rows else 1) or not np.all(np.isfinite(arr)) or isinstance(value, bool):
        problems.append(f"{where}: expected a number or a list of numbers"
                        + (" (or of rows of numbers)" if rows else "") + f", got {value!r}")
        return None
    return arr


def _get(document: dict, key: str):
    node = document
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def _set(document: dict, key: str, value) -> None:
    parts = key.split(".")
    node = document
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value


SOBOL_CHUNK = 1024  # sobol points are drawn this many at a time (the same points as one draw of them all)


def _iter_uniforms(campaign: Campaign):
    """The runs' points in [0, 1)^D (D = the continuous elements and the discrete choices of the axes), one at a
    time, as runs are submitted: monte_carlo's run k from ``default_rng([seed, k])``; sobol's from one scrambled
    engine, drawn in chunks (its points in order, the same as drawing them all at once)."""
    d = dimensions(campaign)
    if campaign.sampler == "saltelli":
        yield from saltelli_design(campaign)
        return
    if campaign.sampler == "sobol" and d:
        import warnings

        from scipy.stats import qmc

        engine = qmc.Sobol(d, scramble=True, seed=campaign.seed)
        left = campaign.runs
        while left > 0:
            with warnings.catch_warnings():  # not a power of 2: the balance properties weaken, the points are fine
                warnings.simplefilter("ignore", UserWarning)
                chunk = engine.random(min(SOBOL_CHUNK, left))
            left -= len(chunk)
            yield from chunk
        return
    for k in range(campaign.runs):
        yield np.random.default_rng([campaign.seed, k]).random(d)


def _free(axes) -> list[int]:
    """The unit point's coordinates that vary something: not an element of zero width (a box's low = high, an
    offset of 0, a choice of one value)."""
    out, c = [], 0
    for a in axes:
        size = a.continuous_size
        if a.kind == "offset":
            widths = np.broadcast_to(a.offset, a.base.shape).ravel()
        elif a.kind == "box" and a.distribution == "uniform":
            widths = (a.high - a.low).ravel()
        elif a.kind == "values":
            widths = np.array([len(a.values) - 1])
        else:  # a normal law varies every element
            widths = np.ones(size)
        out += [c + i for i, w in enumerate(widths) if w > 0]
        c += size
    return out


def free_dimensions(campaign: Campaign) -> list[int]:
    """The coordinates of a campaign's unit point that vary something (:func:`_free`): a saltelli campaign's design
    and its Sobol' indices are over these (an element of zero width would only spend runs)."""
    return _free(campaign.axes)


def saltelli_design(campaign: Campaign) -> np.ndarray:
    """A saltelli campaign's points in the unit cube [0, 1)^D: Saltelli's design of n base samples over the d free
    coordinates (:func:`free_dimensions`; the campaign's runs are n (d + 2)), seeded by the campaign's seed
    (:func:`harness.campaigns.sensitivity.saltelli_points`); an element of zero width at 0.5, which changes
    nothing."""
    from harness.campaigns.sensitivity import saltelli_points

    free = free_dimensions(campaign)
    design = saltelli_points([(0.0, 1.0)] * len(free), campaign.runs // (len(free) + 2), campaign.seed)
    points = np.full((len(design), dimensions(campaign)), 0.5)
    points[:, free] = design
    return points


def nominal_point(campaign: Campaign) -> tuple[np.ndarray, list[str]]:
    """The nominal scenario's point of the unit cube, and where each axis's nominal came from: an offset axis at
    0.5 (no offset: the scenario file's value); a box axis at the scenario's own value where the file (or the
    field's default, or the controller's declared default) gives one inside the box, element by element, else at
    the box's centre (0.5). ``falsify --shrink`` moves a counterexample toward this point."""
    from harness.scenarios.fields import FIELDS
    from harness.scenarios.schema import REQUIRED

    fields = {f.key: f for f in FIELDS}
    _, defaults = _numeric_keys(campaign.document, None if campaign.scenario is None else str(campaign.scenario))
    point, said = [], []
    for a in campaign.axes:
        size = a.continuous_size
        if a.kind != "box":
            point += [0.5] * size
            said.append(f"{a.key}: the scenario's value" if a.kind == "offset" else f"{a.key}: the middle choice")
            continue
        value = _get(campaign.document or {}, a.key)
        if value is None and a.key in fields and fields[a.key].default is not REQUIRED:
            value = fields[a.key].default
        if value is None:
            value = defaults.get(a.key)
        shape = (a.low if a.low is not None else a.mean).shape
        try:
            v = np.broadcast_to(np.asarray(value, float), shape) if value is not None else None
        except (TypeError, ValueError):
            v = None
        if v is None or a.low is None:
            point += [0.5] * size
            said.append(f"{a.key}: the box's centre")
            continue
        width = a.high - a.low
        inside = (v >= a.low) & (v <= a.high) & (width > 0)
        if a.distribution == "uniform":
            u = np.where(inside, (v - a.low) / np.where(width > 0, width, 1.0), 0.5)
        else:  # truncated normal: the law's distribution function at the value
            from scipy.stats import truncnorm

            lo, hi = (a.low - a.mean) / a.sigma, (a.high - a.mean) / a.sigma
            u = np.where(inside, truncnorm.cdf(v, lo, hi, loc=a.mean, scale=a.sigma), 0.5)
        point += [float(x) for x in np.ravel(u)]
        said.append(f"{a.key}: the scenario's value" if np.all(inside | (width == 0)) else
                    f"{a.key}: the scenario's value where inside the box, else the box's centre")
    return np.array(point, float), said


def values_at(campaign: Campaign, u) -> dict:
    """The values of one sample at the point ``u`` of the unit cube [0, 1]^D (D = the continuous elements and the
    discrete choices of the axes, in file order): a dict key path -> the value the run's scenario gets (for an
    offset axis, the file's value with the offsets added). Sampling and falsification both map through this."""
    u = np.asarray(u, float)
    row, c = {}, 0
    for a in campaign.axes:
        size = a.continuous_size
        x = u[c:c + size]
        c += size
        if a.kind == "offset":  # every element of every row its own draw in [-offset, +offset]
            row[a.key] = a.base + np.broadcast_to(a.offset, a.base.shape) * (2.0 * x.reshape(a.base.shape) - 1.0)
        elif a.kind == "box":
            row[a.key] = quantile(a, x)
        elif a.kind == "values":
            row[a.key] = a.values[min(int(x[0] * len(a.values)), len(a.values) - 1)]
    return row


#: How close to 0 and 1 a point's coordinate is taken for a normal law (whose quantiles there are infinite).
_EDGE = 2.0 ** -53


def quantile(axis: Axis, x) -> np.ndarray:
    """A box axis's values at the unit point ``x`` (its elements' coordinates): the inverse of its law's
    distribution function, element-wise (uniform: low + (high - low) x; normal and truncated normal: scipy's
    ``ppf``), so that a uniform point gives values of the axis's law."""
    shape = (axis.low if axis.low is not None else axis.mean).shape
    x = np.asarray(x, float).reshape(shape)
    if axis.distribution == "uniform":
        return (axis.low.ravel() + (axis.high - axis.low).ravel() * x.ravel()).reshape(shape)
    from scipy.stats import norm, truncnorm

    x = np.clip(x, _EDGE, 1.0 - _EDGE)
    if axis.distribution == "normal":
        return norm.ppf(x, loc=axis.mean, scale=axis.sigma)
    a, b = (axis.low - axis.mean) / axis.sigma, (axis.high - axis.mean) / axis.sigma
    return truncnorm.ppf(x, a, b, loc=axis.mean, scale=axis.sigma)


def marginals(campaign: Campaign) -> list[dict]:
    """Each continuous dimension's law, in the unit point's order (:func:`values_at`), as the rare-event estimator
    takes them (:func:`harness.campaigns.rare_events.marginal`): a box's element by its distribution, an offset's
    element uniform on [value - offset, value + offset]. Raises ValueError for an axis of discrete values."""
    out = []
    for a in campaign.axes:
        if a.kind == "values":
            raise ValueError(f"{a.key}: an axis of values is a discrete choice, which the estimate does not take")
        if a.kind == "offset":
            off = np.broadcast_to(a.offset, a.base.shape)
            out += [{"distribution": "uniform", "low": float(b - o), "high": float(b + o)}
                    for b, o in zip(a.base.ravel(), off.ravel())]
        elif a.kind == "box":
            size = a.continuous_size
            for i in range(size):
                spec = {"distribution": a.distribution}
                for k in ("low", "high", "mean", "sigma"):
                    arr = getattr(a, k)
                    if arr is not None and not (a.distribution == "uniform" and k in ("mean", "sigma")):
                        spec[k] = float(arr.ravel()[i])
                out.append(spec)
    return out


def values_of(campaign: Campaign, x) -> dict:
    """The values of one sample at the physical point ``x`` (each continuous dimension's value, in
    :func:`marginals`' order): what the estimator draws from the axes' laws, put into the run's scenario as it is."""
    x = np.asarray(x, float)
    row, c = {}, 0
    for a in campaign.axes:
        size = a.continuous_size
        if a.kind == "offset":
            row[a.key] = x[c:c + size].reshape(a.base.shape)
        elif a.kind == "box":
            row[a.key] = x[c:c + size].reshape((a.low if a.low is not None else a.mean).shape)
        c += size
    return row


def dimensions(campaign: Campaign) -> int:
    """D: the numbers in [0, 1) one sample takes."""
    return sum(a.continuous_size for a in campaign.axes)


def iter_samples(campaign: Campaign):
    """The values of every run, in the campaign's order, made as they are asked for (:func:`values_at` of the
    sampler's points; a grid's product of its axes)."""
    per_run = any(a.kind == "per_run" for a in campaign.axes)
    if campaign.sampler == "grid":
        axes = [a for a in campaign.axes if a.kind == "values"]
        rows = ({a.key: v for a, v in zip(axes, combo)} for combo in itertools.product(*(a.values for a in axes)))
    else:
        rows = (values_at(campaign, u) for u in _iter_uniforms(campaign))
    for k, row in enumerate(rows):
        if per_run:
            row["seed"] = int(np.random.SeedSequence([campaign.seed, k]).generate_state(1)[0] % (2**31))
        yield row


def samples(campaign: Campaign) -> list[dict]:
    """Every run's values (:func:`iter_samples`), as a list."""
    return list(iter_samples(campaign))


def run_document(campaign: Campaign, row: dict, controller: str | None = None) -> dict:
    """The complete scenario document of one run: the campaign's scenario with the row's values applied, and with
    ``controller`` (``compare``: a registered name or ``package.module:callable``) in place of the file's. A python
    controller's ``controller.path`` is made absolute (relative to the scenario file), so that the run's text runs
    in any worker's folder; one without a path gets the scenario file's folder and the current folder, where
    ``cybership-harness run`` would look."""
    import copy

    from harness.scenarios.scenario import with_controller, with_params

    document = copy.deepcopy(campaign.document)
    if controller is not None:
        document, _ = with_controller(document, controller, str(campaign.scenario))
    document = with_params(document, campaign.params)
    table = document.get("controller")
    if isinstance(table, dict) and isinstance(table.get("path"), list):
        table["path"] = [str((Path(campaign.scenario).parent / p).resolve()) for p in table["path"]]
    elif isinstance(table, dict) and table.get("kind") == "python":  # where `run` looks: the file's folder, then here
        table["path"] = [str(Path(campaign.scenario).parent.resolve()), str(Path.cwd().resolve())]
    if campaign.duration is not None:
        document["duration"] = campaign.duration
    for key, value in row.items():
        _set(document, key, value.tolist() if isinstance(value, np.ndarray) else value)
        _select_kind(document, key)
    duration = document.get("duration")
    if campaign.time_limit is not None:  # --time-limit, the scenario's own, else the default: every run has one
        document["time_limit"] = float(campaign.time_limit)
    elif "time_limit" not in document and _is_number(duration) and duration > 0:
        document["time_limit"] = default_time_limit(duration)
    document["name"] = f"{campaign.name}-{{id}}"
    return document


def _select_kind(document: dict, key: str) -> None:
    """A varied field of a section that has no kind (or ``none``) selects one: the one kind that takes the field
    (``disturbance.force``: ``constant``), or ``constant`` when it is among several (``current.speed``)."""
    from harness.scenarios.fields import FIELDS

    for f in FIELDS:
        if f.key == key and f.when is not None:
            selector, kinds = f.when
            if not isinstance(kinds, tuple) or _get(document, selector) not in (None, "none"):
                continue
            if len(kinds) == 1:
                _set(document, selector, kinds[0])
            elif "constant" in kinds:
                _set(document, selector, "constant")


def columns(row: dict) -> dict:
    """A row's values as table columns: one per key path and element (``disturbance.force[0]``)."""
    out = {}
    for key, value in row.items():
        arr = np.asarray(value)
        if arr.ndim == 0:
            out[key] = arr.item() if isinstance(value, (np.ndarray, np.generic)) else value
        else:
            for idx in np.ndindex(arr.shape):
                out[key + "".join(f"[{i}]" for i in idx)] = float(arr[idx])
    return out


def make_run(campaign: Campaign, index: int, row: dict, controller: str | None = None) -> Run:
    """The run of one sample's values: its complete scenario, its content-hash id, and the rule it breaks if the
    scenario rules refuse it."""
    import tomli_w

    from harness.scenarios.scenario import parse

    from harness.scenarios.scenario import params_as_toml

    document = run_document(campaign, row, controller)
    refused = None
    try:
        scenario = parse(document, source=f"{campaign.name} run {index}")
    except ScenarioError as exc:
        refused = "; ".join(exc.problems)
    else:  # the run's scenario.toml records the effective parameters, every default filled in
        params, _ = params_as_toml(scenario.controller)
        document["controller"] = {**{k: v for k, v in document["controller"].items() if k != "params"},
                                  **({"params": params} if params else {})}
    body = tomli_w.dumps(identity(document))

    run_id = hashlib.sha256(body.encode()).hexdigest()[:12]
    document["name"] = document["name"].format(id=run_id)
    text = tomli_w.dumps(document)
    return Run(index, run_id, columns(row), text, refused, int(document.get("seed", 0)))


def identity(document: dict) -> dict:
    """What a run's id hashes: its scenario, but not its name, its time limit (a bound on its wall time), nor the
    folders a python controller's module is looked up in (``controller.path``: absolute, and so of this machine and
    this working folder; what the module *is* goes into the campaign's versions instead,
    :func:`harness.campaigns.engine.versions`). Resumed from another folder or machine, a run keeps its id."""
    body = {key: value for key, value in document.items() if key not in ("name", "time_limit")}
    table = body.get("controller")
    if isinstance(table, dict) and "path" in table:
        body["controller"] = {k: v for k, v in table.items() if k != "path"}
    return body


def iter_runs(campaign: Campaign, controller: str | None = None):
    """Every run of the campaign in its order, made as it is asked for (:func:`make_run`)."""
    for k, row in enumerate(iter_samples(campaign)):
        yield make_run(campaign, k, row, controller)


def expand(campaign: Campaign, controller: str | None = None) -> list[Run]:
    """Every run of the campaign, each validated by the scenario rules (a refused one says which rule); with
    ``controller``, every run with that controller in place of the scenario file's (the same samples)."""
    return list(iter_runs(campaign, controller))
