"""Falsification: search a campaign's box for the scenario that breaks the claims, and hand it over as a file that
replays (``cybership-harness falsify FILE --out DIR``).

The search space is the campaign file's ``[[vary]]`` axes (:mod:`harness.campaigns.campaign`): every element of an
``offset`` axis in [-offset, +offset] and of a ``low``/``high`` box in [low, high], mapped from the unit cube
[0, 1]^D by :func:`harness.campaigns.campaign.values_at`, exactly as a campaign samples. Axes of discrete ``values`` and
``seed = "per_run"`` are refused (a point must be one scenario, and the box continuous); ``sampler`` and ``runs``
are not used.

The optimiser searches the free dimensions only (an element of zero width stays at its value).

The objective is a robustness value (the verdicts' signed margins):

* ``any`` (the default): the run's ``relative_margin``, the smallest over its judged verdicts of margin / scale,
  each verdict's scale being its threshold (:func:`harness.judge.verdicts.relative_margin`: L, R, r0 +
  region_tolerance, growth_factor), so that metres and growth factors compare. A run falsifies when it did not
  pass: a judged verdict failed, or a fault stopped it. A run past its time limit (the fault ``timeout``) is the
  controller's fault, as its exception is: its objective is of what it finished, and it falsifies.
* ``NAME`` (a verdict: ``no_collision``, ``connectivity``, ``region_tracking``, ``bounded``; or a requirement the
  runs are judged on): its margin, in its unit; a run falsifies when it failed. A run that does not judge it
  counts as no evidence.
* a set, ``"a,b"``: the smallest relative margin over its members; a run falsifies when any member does.

**Guides** (``--guide``, the campaign key ``guides``) are requirements whose relative margins the optimiser
observes beside the objective; the runs judge them as guides (``guide = true``: shown, never claimed), so a guide's
failure falsifies nothing, and ``any`` leaves guides out. A requirement on a reported signal (what the controller
says about itself: ``reported_w_norm``) can only be a guide.

The optimiser sees the objective clipped to [-:data:`CLIP`, +:data:`CLIP`]; a point refused by the scenario rules,
a run whose worker was lost, and a run that does not judge the objective get +:data:`CLIP` (and count against the
budget: the budget is of evaluations). Optimisers are plugins (:mod:`harness.campaigns.optimizers`): ``random``,
``halton``, ``cmaes``, ``tpe`` and the default ``portfolio``, each a generation at a time, evaluated in parallel on
the Dask engine.

By default the search stops after the generation holding the first falsifying run; ``minimise`` spends the whole
budget and keeps the worst. ``simulations`` is the number of evaluations up to and including the first falsifying
one, in the order the optimiser proposed them (what a sequential search would count; the runs of its generation
after it were run too, in parallel: ``simulations_run``). Then ``shrink`` (the default, not with ``minimise``)
moves the counterexample toward the nominal scenario (:mod:`harness.campaigns.shrink`) and hands that over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from harness.campaigns import optimizers
from harness.campaigns.optimizers import DEFAULT as DEFAULT_OPTIMIZER
from harness.campaigns.optimizers import OptimizerError, population  # noqa: F401 - population: the generation
from harness.scenarios.schema import ScenarioError

VERDICTS = ("no_collision", "connectivity", "region_tracking", "bounded")
OBJECTIVES = ("any",) + VERDICTS
CLIP = 1e3  # the objective the optimiser sees is clipped to [-CLIP, CLIP] (a diverged run's -inf, and penalties)
DEFAULT_BUDGET = 100
SHRINK_TOLERANCE = 1e-3  # --shrink stops within this fraction of each axis's range of the pass/fail boundary
SHRINK_PARALLEL = 2  # --shrink's points a round (a k-section with k = 2: a third of the bracket a round)


@dataclass
class Evaluation:
    """One point the optimiser proposed: its number (from 0, in proposal order), generation, point in the unit
    cube, objective (None: no evidence), whether it falsified, the harness's record of the run, and the signals
    the optimiser may observe (name -> relative robustness, None: not judged)."""

    index: int
    generation: int
    u: np.ndarray
    objective: float | None
    falsified: bool
    record: dict = field(default_factory=dict)
    signals: dict = field(default_factory=dict)

    @property
    def seen(self) -> float:
        """The objective as the optimiser sees it."""
        return seen(self.objective)


def seen(value: float | None) -> float:
    """A value as the optimiser sees it: clipped to [-CLIP, CLIP], and +CLIP for no evidence (None or NaN)."""
    if value is None or math.isnan(value):
        return CLIP
    return float(np.clip(value, -CLIP, CLIP))


def search(evaluate, dims: int, *, budget: int, optimizer=DEFAULT_OPTIMIZER, seed: int = 0,
           minimise: bool = False, on_generation=None, interrupted=lambda: False, name: str | None = None
           ) -> list[Evaluation]:
    """Minimise the objective over [0, 1]^dims with ``optimizer`` (a registered name, or an object with
    ask/tell, :mod:`harness.campaigns.optimizers`; ``name``: how messages call it). ``evaluate(points, first_index,
    generation)`` returns an :class:`Evaluation` per point, in order. Stops at the budget, after the first
    generation with a falsifying evaluation (unless ``minimise``), or when ``interrupted()``.
    ``on_generation(evaluations so far)`` after each. An optimiser that raises, asks for nothing, or for points of
    the wrong length or not finite, is an :class:`OptimizerError` naming it and its method."""
    name = name or (optimizer if isinstance(optimizer, str) else type(optimizer).__name__)
    opt = optimizers.make(optimizer, dims, seed=seed, budget=budget) if isinstance(optimizer, str) else optimizer
    done: list[Evaluation] = []
    generation = 0
    while len(done) < budget:
        asked = _asked(opt, name, dims, len(done))
        batch = asked[:budget - len(done)]
        evaluations = evaluate(batch, len(done), generation)
        done += evaluations
        generation += 1
        if hasattr(opt, "observe"):
            names = dict.fromkeys(k for e in evaluations for k in e.signals)
            _call(name, "observe", len(done), opt.observe, batch, {
                "objective": [e.seen for e in evaluations],
                **{k: [seen(e.signals.get(k)) for e in evaluations] for k in names}})
        _call(name, "tell", len(done), opt.tell, batch, [e.seen for e in evaluations])
        if on_generation is not None:
            on_generation(done)
        if (not minimise and any(e.falsified for e in done)) or interrupted():
            break
    return done


def _call(name: str, method: str, after: int, function, *args):
    """An optimiser's method, its exception one line naming it (the evaluations so far are kept)."""
    from harness.scenarios.registry import one_line

    try:
        return function(*args)
    except Exception as exc:  # noqa: BLE001 - the optimiser's own bug, in one line
        raise OptimizerError(f"--optimizer {name}: its {method}() raised {one_line(exc)}"
                             + (f" after {after} simulations (evaluations.parquet keeps them)" if after else "")
                             ) from None


def _asked(opt, name: str, dims: int, after: int) -> list[np.ndarray]:
    """The optimiser's next generation as points of the unit cube (clipped to it), checked."""
    raw = _call(name, "ask", after, opt.ask)
    try:
        asked = [np.asarray(x, float).reshape(-1) for x in raw]
    except (TypeError, ValueError) as exc:
        raise OptimizerError(f"--optimizer {name}: its ask() gave something that is not points: {exc}") from None
    if not asked:
        raise OptimizerError(f"--optimizer {name}: its ask() gave no points")
    wrong = [len(x) for x in asked if len(x) != dims]
    if wrong:
        raise OptimizerError(f"--optimizer {name}: its ask() gave a point of {wrong[0]} coordinates; the search has "
                             f"{dims} dimensions")
    if not all(np.isfinite(x).all() for x in asked):
        raise OptimizerError(f"--optimizer {name}: its ask() gave a point that is not finite")
    return [np.clip(x, 0.0, 1.0) for x in asked]


def check(campaign) -> None:
    """Refuse a campaign whose axes cannot be searched (one line per problem, with its key path)."""
    problems = []
    for i, axis in enumerate(campaign.axes):
        if axis.kind == "values":
            problems.append(f"vary[{i}].values: falsify searches continuous boxes; a discrete axis cannot be "
                            f"searched (give {axis.key} low and high, or fix it in the scenario)")
        elif axis.kind == "per_run":
            problems.append(f'vary[{i}].values: seed = "per_run" gives every point another random process; '
                            "falsify needs one scenario per point (fix the seed in the scenario)")
        elif axis.distribution == "normal":
            problems.append(f'vary[{i}].distribution: falsify searches a box, and a normal law has none (give '
                            'low and high, or distribution = "truncated_normal")')
    if not campaign.axes:
        problems.append("vary: falsify needs at least one [[vary]] axis to search")
    elif not problems:
        from harness.campaigns.campaign import free_dimensions

        if not free_dimensions(campaign):
            problems.append("vary: every element of the box has zero width (low = high): nothing to search")
    if problems:
        raise ScenarioError(problems, campaign.source)


def members(objective) -> tuple[str, ...]:
    """The objective set: ``"any"``, one name, or names separated by commas (``"keeps_apart,settles"``), in order,
    each once."""
    names = objective.split(",") if isinstance(objective, str) else list(objective)
    return tuple(dict.fromkeys(n.strip() for n in names if n.strip()))


def objective_of(row: dict, objective, guides=()) -> tuple[float | None, bool]:
    """(objective, falsified) of a run's table row (:func:`harness.campaigns.engine.row_of`). A fault (a run that
    diverged, raised or timed out) is the controller's doing: judged on what it finished, and with ``any`` it
    falsifies. A run lost, refused, inconclusive or met by the harness's own error falsifies nothing.

    One verdict or requirement: its margin, in its unit; it falsifies when that failed. A set of them (and ``any``
    among them): the smallest relative margin (margin / scale) over the set; it falsifies when any member does.
    ``guides`` are left out of ``any``: a guide warns, and its failure falsifies nothing."""
    if row["status"] not in ("passed", "failed", "fault", "inconclusive"):
        return None, False
    names = members(objective)
    if names == ("any",) and not guides:
        value = row.get("relative_margin")
        return (None if value is None else float(value)), row["status"] in ("failed", "fault")
    if len(names) == 1 and names[0] != "any":
        if row.get(f"{names[0]}.passed") is None:
            return None, False
        return float(row[f"{names[0]}.margin"]), not row[f"{names[0]}.passed"]
    values, falsified = [], False
    for name in names:
        if name == "any":
            judged = [v for v in _judged(row) if not _guide(row, v, guides)]
            falsified |= row["status"] == "fault" or any(not row[f"{v}.passed"] for v in judged)
            values += [row[f"{v}.relative_margin"] for v in judged]
        elif row.get(f"{name}.passed") is not None:
            falsified |= not row[f"{name}.passed"]
            values.append(row[f"{name}.relative_margin"])
    values = [float(v) for v in values if v is not None]
    if not values:
        return None, falsified
    return min(values, key=lambda v: math.inf if math.isnan(v) else v), falsified


def signals_of(row: dict, objective, guides=()) -> dict:
    """What the optimiser may observe of a run beside its objective: the relative margin (margin / scale) of each
    verdict or requirement in the objective set and of each guide, by name (None: not judged)."""
    names = [n for n in members(objective) if n != "any"] + [g for g in guides if g not in members(objective)]
    return {n: row.get(f"{n}.relative_margin") for n in names}


def execute(campaign, out, *, budget: int = DEFAULT_BUDGET, optimizer: str = DEFAULT_OPTIMIZER,
            objective: str = "any", guides=None, seed: int = 0, minimise: bool = False, workers: int | None = None,
            scheduler: str | None = None, progress=print, interrupted=lambda: False, replay: bool = True,
            client=None, shrink: bool = True, shrink_tolerance: float = SHRINK_TOLERANCE) -> dict:
    """Search ``campaign``'s box on the Dask engine and write ``out`` (see docs/falsification.md):
    ``evaluations.parquet`` (after every generation), ``falsification.json``, ``arch.csv``, and when a run
    falsified, ``counterexample.toml`` and its run folder ``counterexample/``, replayed in a fresh process and
    checked to give the evaluation's margins bit for bit (unless not ``replay``). ``objective``: ``any``, a verdict,
    a requirement, or a set of them separated by commas; ``guides``: requirements whose robustness the optimiser
    observes (None: the campaign file's ``guides``). The optimiser searches the free dimensions only (an element
    of zero width stays at its value). ``client``: a Dask client to use instead of connecting (the benchmark's
    replications share one). Returns falsification.json's content."""
    from contextlib import nullcontext

    import time

    from harness.campaigns import engine
    from harness.campaigns.campaign import dimensions, free_dimensions, make_run, values_at

    check(campaign)
    objective = ",".join(members(objective))
    guides = tuple(campaign.guides if guides is None else guides)
    if set(guides) != set(campaign.guides):  # the runs judge the guides as guides: shown, never claimed
        from harness.campaigns.campaign import with_guides

        written = {r.get("name") for r in campaign.document.get("requirements") or [] if isinstance(r, dict)}
        campaign = with_guides(campaign, [g for g in guides if g in written])
    free = free_dimensions(campaign)
    dims = len(free)
    optimizer_object = optimizers.make(optimizer, dims, seed=seed, budget=budget)
    started = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)

    def full(u) -> np.ndarray:
        point = np.full(dimensions(campaign), 0.5)
        point[free] = u
        return point

    def evaluate_with(client):
        def evaluate(points, first, generation):
            runs = [make_run(campaign, first + i, values_at(campaign, full(u))) for i, u in enumerate(points)]
            evaluations = []
            for i, (u, run, row) in enumerate(zip(points, runs, engine.batch_rows(client, runs, "eval"))):
                value, falsified = objective_of(row, objective, guides)
                signals = signals_of(row, objective, guides)
                row = {"evaluation": first + i, "generation": generation, **row, "objective": value,
                       "falsified": falsified}
                row.pop("index", None)
                evaluations.append(Evaluation(first + i, generation, full(u), value, falsified,
                                              {"row": row, "text": run.text, "id": run.id}, signals))
            return evaluations
        return evaluate

    def on_generation(done):
        _write_table(out, done)
        best = min((e for e in done if e.objective is not None), key=lambda e: e.objective, default=None)
        first = next((e for e in done if e.falsified), None)
        text = (f"generation {done[-1].generation + 1}: {len(done)}/{budget} simulations, best objective "
                + ("-" if best is None else f"{best.objective:+.4g}"))
        if first is not None:
            text += f"; falsified at simulation {first.index + 1}"
        progress(text)

    shrunk, shrink_report = None, None
    with (nullcontext(client) if client is not None else engine.connect(workers, scheduler)) as client:
        done = search(evaluate_with(client), dims, budget=budget, optimizer=optimizer_object, seed=seed,
                      minimise=minimise, on_generation=on_generation, interrupted=interrupted, name=optimizer)
        _write_table(out, done)
        falsifying = [e for e in done if e.falsified]
        first = falsifying[0] if falsifying else None
        best = (min(falsifying, key=lambda e: e.seen) if minimise and falsifying else first) or min(
            done, key=lambda e: e.seen, default=None)
        if shrink and first is not None and not minimise and not interrupted():
            shrunk, shrink_report = _shrink(campaign, client, best, objective, guides, evaluate_with(client),
                                            tolerance=shrink_tolerance, first_index=len(done), out=out,
                                            progress=progress, interrupted=interrupted)
    wall = time.perf_counter() - started
    judged = sum(e.objective is not None for e in done)
    result = {
        "falsified": first is not None, "interrupted": bool(interrupted()) and len(done) < budget,
        "judged": judged, "simulations": first.index + 1 if first is not None else len(done),
        "simulations_run": len(done), "budget": budget, "objective": objective, "minimise": minimise,
        "best": None if best is None else _block(best, objective, guides),
        "wall_time_s": round(wall, 3), "guides": list(guides), "seed": seed,
        "optimizer": optimizers.settings_of(optimizer_object, optimizer, dims),
        "free_dimensions": free,  # the coordinates of the unit point searched (of zero width: not)
        "campaign": str(campaign.source), "scenario": str(campaign.scenario), "replayed": None,
        "params": dict(campaign.params),  # --param: the controller parameters every evaluation ran with
    }
    result["shrink"] = shrink_report
    if first is not None:
        handed = shrunk or best
        if shrunk is not None:
            _write_found(out, best, objective)
            result["counterexample"] = _block(shrunk, objective, guides)
        result["replayed"] = _counterexample(out, handed, objective) if replay else None
    from harness.files import write_json_atomic

    write_json_atomic(out / "falsification.json", result)
    handed = (shrunk or best) if first is not None else best  # arch.csv: the counterexample handed over
    _write_arch(out, campaign, result, handed, time.perf_counter() - started)
    return result


def _block(e: Evaluation, objective: str, guides) -> dict:
    """An evaluation as falsification.json reports it."""
    row = e.record["row"]
    return {"evaluation": e.index, "objective": e.objective, "falsified": e.falsified,
            "verdict": _deciding_verdict(row, objective, guides), "run_id": e.record["id"],
            "error": row.get("error"),  # the controller raised in that run: where
            "fault": row.get("fault"),  # the fault that stopped it (timeout: past its time limit)
            "values": {k: v for k, v in row.items() if k in _value_columns(row)}}


class _Stopped(Exception):
    """Ctrl-C during the shrinking: the counterexample is handed over as found."""


def _shrink(campaign, client, found: Evaluation, objective: str, guides, evaluate, *, tolerance: float,
            first_index: int, out, progress, interrupted) -> tuple[Evaluation | None, dict]:
    """``--shrink``: move the counterexample toward the nominal scenario (:func:`harness.campaigns.campaign.
    nominal_point`) to the pass/fail boundary, within ``tolerance`` of each axis's range
    (:func:`harness.campaigns.shrink.shrink`, points evaluated as many at once as the cluster has threads); write
    ``shrink.parquet``; return the shrunk counterexample's evaluation (None when nothing moved) and the report."""
    from harness.campaigns.campaign import free_dimensions, nominal_point
    from harness.campaigns.shrink import shrink
    from harness.campaigns.engine import write_table

    if found.record["row"].get("fault") == "timeout":  # how far a run gets by its time limit depends on the machine
        return None, {"skipped": "a counterexample that timed out is not shrunk (its margins depend on the machine)"}
    nominal, said = nominal_point(campaign)
    free = free_dimensions(campaign)
    parallel = SHRINK_PARALLEL  # fixed, not the cluster's threads: the same counterexample on any cluster
    seen: list[Evaluation] = []

    def fails(points):
        if interrupted():
            raise _Stopped
        evaluations = evaluate([np.asarray(p)[free] for p in points], first_index + len(seen), -1)
        seen.extend(evaluations)
        write_table(out / "shrink.parquet", [e.record["row"] for e in seen])
        progress(f"shrinking: {len(seen)} simulations")
        return [e.falsified if e.objective is not None or e.falsified else None for e in evaluations]

    try:
        result = shrink(fails, found.u, nominal, tolerance=tolerance, parallel=parallel, free=free)
    except _Stopped:
        return None, {"interrupted": True, "simulations": len(seen)}
    by_point = {tuple(e.u): e for e in seen}
    shrunk = by_point.get(tuple(result.u))  # None: the counterexample as found is the smallest seen
    report = {"tolerance": tolerance, "simulations": len(seen), "complete": result.complete,
              "nominal": said, "nominal_fails": result.nominal_fails,
              "changes": _changes(campaign, result, nominal), "parallel": parallel}
    report["text"] = _change_text(report)
    return shrunk, report


def _changes(campaign, result, nominal) -> list[dict]:
    """Per element of the box: the nominal value, the shrunk counterexample's, and the nearest passing value seen
    on that axis (the bracket), in the field's unit."""
    from harness.campaigns.campaign import columns, values_at
    from harness.campaigns.sensitivity import axis_names

    names = axis_names(campaign)
    at = lambda u: columns(values_at(campaign, u))  # noqa: E731
    base, fail = at(nominal), at(result.u)
    out = []
    for i, name in enumerate(names):
        if i in result.unchanged or fail[name] == base[name]:
            continue
        passing = result.boundary.get(i)
        bracket = None  # the nearest value of this axis seen to pass, with the others as they were then
        if passing is not None and any(answer is False and float(point[i]) == float(passing[1])
                                       for point, answer in result.evaluations):
            u = np.array(result.u, float)
            u[i] = passing[1]
            bracket = at(u)[name]
        out.append({"key": name, "nominal": base[name], "value": fail[name], "change": fail[name] - base[name],
                    "passes_at": bracket, "unit": _unit(name)})
    return out


def _unit(column: str) -> str:
    """The unit of a table column's field (``disturbance.force[0]``: N; ``[2]``: N m), or ''."""
    from harness.scenarios.fields import FIELDS

    key, _, rest = column.partition("[")
    unit = next((f.unit for f in FIELDS if f.key == key), "")
    parts = [p.strip() for p in unit.split(",")] if unit else []
    if len(parts) > 1 and rest:
        index = int(rest.rstrip("]").split("][")[-1])
        return parts[index] if index < len(parts) else ""
    return "" if unit == "-" else unit


def _change_text(report: dict) -> str:
    """The minimal failing change in words: 'disturbance.force[0] = -1.431 N (nominal 0; passes at -1.428),
    nothing else changed'."""
    if report["nominal_fails"]:
        return "the nominal scenario itself fails: nothing to shrink"
    parts = []
    for c in report["changes"]:
        unit = f" {c['unit']}" if c["unit"] else ""
        passes = ("; no passing value of this axis seen" if c["passes_at"] is None
                  else f"; passes at {c['passes_at']:.6g}")
        parts.append(f"{c['key']} = {c['value']:.6g}{unit} (nominal {c['nominal']:.6g}{passes})")
    return ", ".join(parts) + ", nothing else changed" if parts else "no change from nominal"


def _write_found(out, found: Evaluation, objective: str) -> None:
    """found.toml: the counterexample as the search found it, before shrinking."""
    from harness.files import atomic_path

    header = (f"# The counterexample as cybership-harness falsify found it (evaluation {found.index}, objective "
              f"{objective} = {found.objective!r}), before --shrink moved it to counterexample.toml.\n")
    with atomic_path(out / "found.toml") as tmp:
        tmp.write_text(header + found.record["text"])


def _value_columns(row: dict) -> list[str]:
    from harness.campaigns.engine import varied_columns

    return varied_columns([row])


def _judged(row: dict) -> list[str]:
    """The verdicts and requirements a row judged (its ``<name>.passed`` columns that are not empty)."""
    return [k[:-len(".passed")] for k in row if k.endswith(".passed") and row[k] is not None]


def _guide(row: dict, name: str, guides) -> bool:
    """Whether ``name`` is a guide of the row: named in ``guides``, or its run judged it as one (``<name>.guide``)."""
    return name in guides or bool(row.get(f"{name}.guide"))


def _deciding_verdict(row: dict, objective: str, guides=()) -> str | None:
    """The verdict the objective came from: the objective's own, or (``any``, a set) the one of smallest margin /
    scale, with the fault when one stopped the run."""
    names = members(objective)
    if len(names) == 1 and names[0] != "any":
        return names[0]
    if names == ("any",) and not guides:
        worst = row.get("worst_verdict")
    else:
        pool = [v for v in _judged(row) if v in names or ("any" in names and not _guide(row, v, guides))]
        ranked = {v: row[f"{v}.relative_margin"] for v in pool if row.get(f"{v}.relative_margin") is not None}
        worst = min(ranked, key=lambda v: math.inf if math.isnan(ranked[v]) else ranked[v], default=None)
    if row.get("fault"):
        return f"{worst} (fault: {row['fault']})" if worst else f"fault: {row['fault']}"
    return worst


def _write_table(out, done: list[Evaluation]) -> None:
    from harness.campaigns.engine import write_table

    write_table(out / "evaluations.parquet", [e.record["row"] for e in done])


def _counterexample(out, best: Evaluation, objective: str) -> dict:
    """Write counterexample.toml, replay it with ``cybership-harness run`` in a fresh process into
    counterexample/, and compare every verdict's margin and the pass/fail with the evaluation's, exactly."""
    import os
    import subprocess
    import sys

    from harness.files import atomic_path

    row = best.record["row"]
    what = ("shrunk toward the nominal scenario by --shrink from found.toml" if best.generation < 0 else
            f"evaluation {best.index}")
    header = (f"# A counterexample found by cybership-harness falsify ({what}, objective "
              f"{objective} = {best.objective!r}). Replay it: cybership-harness run counterexample.toml\n")
    path = out / "counterexample.toml"
    with atomic_path(path) as tmp:
        tmp.write_text(header + best.record["text"])
    folder = out / "counterexample"
    try:
        proc = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(path), "--out", str(folder),
                               "--overwrite"], capture_output=True, text=True, env=dict(os.environ), timeout=3600)
    except subprocess.TimeoutExpired:
        return {"equal": False, "exit_code": None, "why": ["the replay did not finish within an hour"]}
    from harness.outputs.results import ResultsError, load_run

    try:
        summary = load_run(folder).summary
    except ResultsError:  # the replay wrote no run: its own last line says why
        return {"equal": False, "exit_code": proc.returncode, "why": proc.stderr.strip().splitlines()[-1:]}
    if row.get("fault") == "timeout":  # how far a run got by its time limit depends on the machine: the replay
        #                               shows the counterexample when it times out too
        fault = (summary.get("fault") or {}).get("kind")
        return {"equal": fault == "timeout", "exit_code": proc.returncode, "folder": str(folder),
                "differences": [] if fault == "timeout" else [f"the replay did not time out (fault: {fault})"],
                "note": "a run that timed out replays as timed out; its margins, of how far it got, are not compared"}
    differences = []
    guides = {name: entry["measured"] for name, entry in (summary.get("not_claimed") or {}).items()
              if entry.get("guide") and entry.get("measured") is not None}  # the guides' margins are compared too
    for name, verdict in {**summary["verdicts"], **guides}.items():
        margin = float(verdict["margin"])
        if row.get(f"{name}.margin") != margin or row.get(f"{name}.passed") != verdict["passed"]:
            differences.append(f"{name}: {row.get(f'{name}.margin')!r} in the search, {margin!r} replayed")
    if bool(row["passed"]) != bool(summary["passed"]):
        differences.append("passed differs")
    return {"equal": not differences, "exit_code": proc.returncode, "differences": differences,
            "folder": str(folder)}


def _write_arch(out, campaign, result: dict, best: Evaluation | None, wall: float) -> None:
    """arch.csv: one row in the ARCH-COMP falsification layout."""
    import csv

    from harness.files import atomic_path

    values = [] if best is None else [best.record["row"][k] for k in _value_columns(best.record["row"])]
    row = {"system": campaign.scenario.stem, "property": result["objective"], "instance": campaign.name,
           "input": "[]", "parameters": "[" + " ".join(repr(float(v)) for v in values) + "]",
           "falsified": "yes" if result["falsified"] else "no", "simulations": result["simulations"],
           "time": f"{wall:.3f}", "robustness": "" if best is None or best.objective is None else repr(best.objective)}
    with atomic_path(out / "arch.csv") as tmp:
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(row))
            writer.writeheader()
            writer.writerow(row)
