"""Running a campaign on Dask: ``cybership-harness campaign FILE --out DIR [--workers N] [--scheduler ADDRESS]
[--resume]``.

The engine is Dask's ``distributed``: a ``LocalCluster`` of single-threaded worker processes (one per core, or
``--workers N``), or an existing cluster at ``--scheduler tcp://host:port``. A task receives a run's scenario text
and returns its summary and trajectory (:func:`run_text`); workers never receive MuJoCo objects. This process is
the only writer of ``DIR``:

* ``DIR/results.parquet``: a row per run with its id, index, every varied value (a column per key path and
  element), the seed, its ``status`` (exactly one of :data:`STATUSES`), ``passed``, each verdict's ``passed`` and
  ``margin``, the fault kind and the wall time; rewritten atomically at intervals and at the end;
* ``DIR/campaign.json``: the count of each status; for each verdict and overall, the pass count over the judged
  runs (passed + failed + fault, a fault counting as failed), the rate and its 95 % Clopper-Pearson interval
  (``scipy.stats.binomtest``); margin quantiles (min, 5 %, median); the ids of the worst runs (faults first);
* ``DIR/runs/<id>/``: ``scenario.toml`` (``cybership-harness run`` on it reproduces the row bit for bit),
  ``summary.json`` and ``trajectory.npz``; ``recording.rrd`` for the worst runs (``--record worst``, the default:
  the 3 runs of smallest relative margin, re-run with a recorder once the others are done, and checked to give the
  row's margins again), for every run (``--record all``) or none (``--record none``);
* ``DIR/fig_margins.png``: each verdict's margin histogram, and each margin against each varied value.

``cybership-harness compare FILE --controller A --controller B`` runs the same samples for each controller
(:func:`execute` with ``controllers``): one table with a ``controller`` column, and ``comparison.json`` with each
controller's statistics side by side and the paired comparison: the samples A passes and B fails and the reverse,
McNemar's exact test and the paired interval on the difference (:mod:`harness.campaigns.inference`).

A run that faults is a row, never an exception of the campaign. A worker that dies mid-run costs that run a retry
(Dask reschedules it); a run that kills its worker three times is the fault ``worker_lost`` (on a LocalCluster,
whose scheduler gets ``allowed-failures = 2``; an existing cluster's scheduler keeps its own setting, Dask's
default 3: the fourth death). A run past its time limit (every run has one:
:func:`harness.campaigns.campaign.default_time_limit`) stops with the fault ``timeout`` in its worker
(:mod:`harness.loop.runner`), keeps what it finished in ``runs/<id>/``, and is a row of status ``fault`` (fault
``timeout``): failed, as every fault. Ctrl-C stops the campaign with everything finished written; ``--resume``
finishes it (the runs already in ``results.parquet`` are not run again, but those lost, met by the harness's own
error, or timed out: :func:`retried`), and refuses a folder made from a different campaign.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from harness.campaigns.campaign import RECORD_MODES
from harness.judge.claims import INTERRUPTED  # the fault of a run stopped by Ctrl-C

WRITE_EVERY_S = 10.0  # results.parquet and campaign.json are rewritten at least this often while runs finish
WORST = 3
ALLOWED_FAILURES = 2  # a LocalCluster's scheduler: the third worker a run kills makes it the fault worker_lost
TIMEOUT = "timeout"  # the fault of a run stopped by its time limit (status fault, fault timeout)


def run_text(text: str, record: bool = False) -> dict:
    """Run one scenario (TOML text) in this worker: its summary, wall time and trajectory arrays, and with
    ``record`` the bytes of its ``recording.rrd``. Never raises for a run's own failure (a fault is in the
    summary); a run that raised before it could report returns ``task_error`` (the exception in one line),
    ``error`` (its full traceback) and ``where`` (where the user's code raised) instead (its folder: :func:`_save_task_error`)."""
    os.environ.setdefault("MUJOCO_GL", "disable")
    import mujoco

    # MuJoCo prints its warnings (an unstable simulation) on the worker's terminal; the run detects them from the
    # data's warning counters all the same, and its row and summary.json carry them as the fault mujoco_warning.
    mujoco.set_mju_user_warning(_ignore)

    start = time.perf_counter()
    try:
        return _run_text(text, record, start)
    except Exception as exc:  # noqa: BLE001 - the run could not report (a factory that raised for this sample): a
        #                       result the engine records, not a task that fails (Dask would log it on the terminal)
        from harness.tracebacks import full_traceback, user_frame

        first = str(exc).splitlines()[0] if str(exc) else ""
        return {"task_error": f"{type(exc).__name__}: {first}",
                "error": getattr(exc, "full_traceback", None) or full_traceback(exc),
                "where": getattr(exc, "where", None) or user_frame(exc)}


def _run_text(text: str, record: bool, start: float) -> dict:
    import tempfile
    import tomllib

    from harness.loop import runner
    from harness.scenarios.scenario import parse

    scenario = parse(tomllib.loads(text))
    if not record:
        result = runner.execute(scenario)
        return {"summary": result.summary(), "wall_s": time.perf_counter() - start,
                "trajectory": result.trajectory.arrays(), "error": _traceback_of(result)}
    from harness.outputs.recording import Recorder

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "recording.rrd"
        result = runner.execute(scenario, recorder=Recorder(path))
        signals = io.BytesIO()
        result.signals.save(signals)  # a saved run's folder keeps what `judge` re-judges it from
        return {"summary": result.summary(), "wall_s": time.perf_counter() - start,
                "trajectory": result.trajectory.arrays(), "recording": path.read_bytes(),
                "signals": signals.getvalue(), "error": _traceback_of(result)}


def _traceback_of(result) -> str | None:
    """The full traceback of the controller's exception that stopped a run (its ``error.txt``), or None."""
    return None if result.error is None else result.error["traceback"]


def _ignore(message) -> None:
    pass


#: A row's status: exactly one of these. ``fault`` is the controller's doing (it diverged, raised, timed out, gave a
#: wrong output; the ``fault`` column names the kind) and counts as failed; ``harness_error`` is the harness's own
#: exception and ``worker_lost`` a run whose worker died (or was interrupted): neither is the controller's, and
#: neither is in a rate. ``refused``: the sample broke a scenario rule.
STATUSES = ("passed", "failed", "inconclusive", "fault", "harness_error", "worker_lost", "refused")
JUDGED = ("passed", "failed", "fault")  # the rows a pass rate is over: fault counts as failed
RETRIED = ("harness_error", "worker_lost")  # what --resume runs again (and a fault timeout: the limit may be larger)
NOT_THE_CONTROLLERS = {INTERRUPTED}  # fault kinds that are not the controller's doing: the run was lost


def row_of(run, outcome: dict | None, fault: str | None = None, controller: str | None = None,
           error: str | None = None) -> dict:
    """A run's row of the table, with its status (:data:`STATUSES`). ``outcome`` is :func:`run_text`'s, or None for
    a run that never reported: ``fault`` then says why (``worker_lost``, or ``harness_error: ...`` for an
    exception of the engine's). ``error`` is the column of the same name: the exception that stopped the run, in
    one line with where the user's code raised (its full traceback is the run folder's ``error.txt``)."""
    from harness.judge.verdicts import relative_margin

    row = {"run_id": run.id, "index": run.index, **({} if controller is None else {"controller": controller}),
           **run.values, "seed": run.seed}
    empty = dict(passed=None, fault=None, error=None, wall_s=None, refused=None, relative_margin=None,
                 worst_verdict=None)
    if run.refused is not None:
        row.update(empty, status="refused", refused=run.refused)
        return row
    if outcome is None:
        lost = fault == "worker_lost"
        row.update(empty, status="worker_lost" if lost else "harness_error", passed=False,
                   error=None if lost else (error or str(fault).removeprefix("harness_error: ")))
        return row
    if "task_error" in outcome:  # the run raised before it could report (run_text)
        where = outcome.get("where")
        text = outcome["task_error"] + (f" ({where})" if where else "")
        if where is None:  # no frame of the user's code: the harness's own exception
            row.update(empty, status="harness_error", passed=False, error=text)
            return row
        # the controller's factory (or module) raised for this sample: the controller's doing
        row.update(empty, status="fault", passed=False, fault="controller_exception", error=text)
        return row
    summary = outcome["summary"]
    raised = summary.get("error")
    fault_kind = None if summary["fault"] is None else summary["fault"]["kind"]
    status = summary.get("status", "passed" if summary["passed"] else "failed")
    if fault_kind in NOT_THE_CONTROLLERS:
        status = "worker_lost"
    elif fault_kind is not None:
        status = "fault"
    row.update(status=status, passed=status == "passed", fault=fault_kind,
               error=None if raised is None else f"{raised['type']}: {raised['message']}".splitlines()[0]
               + (f" ({raised['where']})" if raised["where"] else ""), wall_s=outcome["wall_s"], refused=None)
    relative = {}
    for name, verdict in summary["verdicts"].items():
        margin = float(verdict["margin"])  # "inf" and "-inf" (summary.json's) read as floats
        row[f"{name}.passed"] = bool(verdict["passed"])
        row[f"{name}.margin"] = margin
        relative[name] = row[f"{name}.relative_margin"] = relative_margin(margin, verdict["scale"])
    for name, entry in (summary.get("not_claimed") or {}).items():
        # a guide (marked so, or on what the controller reports about itself): its columns for a search, but no
        # part of the row's status, relative margin or worst verdict (it is no claim)
        if entry.get("guide") and entry.get("measured") is not None:
            margin = float(entry["measured"]["margin"])
            row[f"{name}.passed"] = bool(entry["measured"]["passed"])
            row[f"{name}.margin"] = margin
            row[f"{name}.relative_margin"] = relative_margin(margin, entry["measured"]["scale"])
            row[f"{name}.guide"] = True  # what tells a guide's columns from a claim's
    ranked = {k: (v if v == v else math.inf) for k, v in relative.items()}  # a NaN ranks last
    worst = min(ranked, key=ranked.get) if relative else None  # the first of equals, in the judge's order
    row["relative_margin"] = relative[worst] if relative else None
    row["worst_verdict"] = worst
    return row


def batch_rows(client, runs, prefix: str) -> list[dict]:
    """The rows of a batch of runs submitted at once and waited for (falsify's generations, estimate's blocks): a
    refused sample's row without running it, the others' by :func:`collect`."""
    futures = {i: client.submit(run_text, r.text, key=f"{prefix}-{r.index}-{r.id}", pure=False)
               for i, r in enumerate(runs) if r.refused is None}
    return [row_of(run, None) if run.refused is not None else collect(futures[i], run)[0]
            for i, run in enumerate(runs)]


def collect(future, run, controller: str | None = None) -> tuple[dict, dict | None]:
    """A finished run's row and :func:`run_text`'s outcome (None when it never reported: its worker lost three
    times, ``worker_lost``; the task raised in the harness, ``harness_error``)."""
    from distributed import KilledWorker

    try:
        outcome = future.result()
    except KilledWorker:
        return row_of(run, None, "worker_lost", controller), None
    except Exception as exc:  # noqa: BLE001 - a run's failure is a row
        return row_of(run, None, f"harness_error: {type(exc).__name__}: {exc}", controller), None
    return row_of(run, outcome, controller=controller), outcome


def retried(row: dict) -> bool:
    """Whether ``--resume`` runs this row again: the runs that were lost or met the harness's own error, those that
    timed out (how far they got depends on the machine and the limit, maybe a larger --time-limit now), and a row of
    a status this version does not know (a folder from before the statuses: ``done``, ``timeout``)."""
    return (row["status"] in RETRIED or row["status"] not in STATUSES
            or (row["status"] == "fault" and row.get("fault") == TIMEOUT))


def has_folder(row: dict) -> bool:
    """Whether the row's run wrote ``runs/<id>/summary.json`` (it reported: judged, inconclusive, or a fault it
    ran into; not a factory that raised before the run)."""
    return row["status"] in ("passed", "failed", "inconclusive") or (row["status"] == "fault"
                                                                       and row.get("wall_s") is not None)


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """The exact 95 % interval of a pass rate k / n (scipy's binomtest)."""
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    return float(ci.low), float(ci.high)


def _rate(k: int, n: int) -> dict:
    low, high = clopper_pearson(k, n)
    return {"passed": k, "of": n, "rate": k / n, "ci95": [low, high]}


def _quantiles(values) -> dict:
    """min, 5 % and median, as the empirical quantiles (``inverted_cdf``: the smallest margin with at least that
    share of runs at or below it, a margin some run had), so that the -inf of diverged runs is never interpolated."""
    values = np.asarray(values, float)
    return {"min": float(np.min(values)), "q05": float(np.quantile(values, 0.05, method="inverted_cdf")),
            "median": float(np.quantile(values, 0.5, method="inverted_cdf"))}


def worst_runs(rows: list[dict], count: int = WORST, key: str = "relative_margin") -> list[str]:
    """The ids of the ``count`` judged runs of smallest ``key`` (the relative margin, or one verdict's margin),
    faults first whatever their margins (a run stopped by the controller's exception may have had positive ones);
    ties: the lower index first."""
    def rank(r):
        value = r.get(key)
        value = -math.inf if value is None or value != value else value
        return (r["status"] != "fault", value, r["index"])

    judged = [r for r in rows if r["status"] == "fault" or (r["status"] in JUDGED + ("inconclusive",)
                                                             and r.get(key) is not None)]
    ids = dict.fromkeys(r["run_id"] for r in sorted(judged, key=rank))  # samples that share an id: once
    return list(ids)[:count]


def counts(rows: list[dict]) -> dict:
    """How many rows have each status (every status, zeros too), and the faults by kind."""
    out = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    kinds: dict[str, int] = {}
    for r in rows:
        if r["status"] == "fault":
            kinds[r["fault"]] = kinds.get(r["fault"], 0) + 1
    return {**out, "faults": dict(sorted(kinds.items()))}


def statistics(rows: list[dict], campaign_hash: str, total: int) -> dict:
    """The content of ``campaign.json`` from the table's rows: the count of each status, and the pass rates over the
    judged runs (passed, failed and fault; a fault counts as failed, for every verdict too)."""
    judged = [r for r in rows if r["status"] in JUDGED]
    out = {"campaign_hash": campaign_hash, "runs": total, "counts": counts(rows), "verdicts": {}}
    if judged:
        out["overall"] = _rate(sum(r["status"] == "passed" for r in judged), len(judged))
        relative = [r["relative_margin"] for r in judged if r.get("relative_margin") is not None]
        if relative:
            out["overall"]["relative_margin"] = _quantiles(relative)
        out["overall"]["worst_runs"] = worst_runs(rows)
        out["overall"]["failed_runs"] = [r["run_id"] for r in judged if r["status"] != "passed"]
        out["overall"]["fault_runs"] = [{"run_id": r["run_id"], "fault": r["fault"]} for r in judged
                                        if r["status"] == "fault"]
    for status in ("inconclusive", "harness_error", "worker_lost"):
        ids = [r["run_id"] for r in rows if r["status"] == status]
        if ids:
            out[f"{status}_runs"] = ids
    # each verdict's rate: over the runs that judged it (an inconclusive run judged those it could), and the faults,
    # which fail every verdict whatever the verdicts of however far they got
    reported = [r for r in rows if r["status"] in JUDGED or r["status"] == "inconclusive"]
    names = sorted({key[:-len(".passed")] for r in reported for key in r if key.endswith(".passed")})
    guides = {n for n in names if any(r.get(f"{n}.guide") for r in reported)}
    for name in names:
        judged_rows = [r for r in reported if r.get(f"{name}.passed") is not None or r["status"] == "fault"]
        margins = [r[f"{name}.margin"] for r in judged_rows if r.get(f"{name}.margin") is not None]
        # a guide's rate apart (``guides``): it warns, it is no claim (a fault fails it too, as every verdict)
        section = out.setdefault("guides", {}) if name in guides else out["verdicts"]
        section[name] = {
            **_rate(sum(bool(r.get(f"{name}.passed")) and r["status"] != "fault" for r in judged_rows),
                    len(judged_rows)),
            **({"margin": _quantiles(margins)} if margins else {}),
            "worst_runs": worst_runs(judged_rows, key=f"{name}.margin")}
    raised = [r for r in rows if r.get("error") and r["status"] == "fault"]
    out["raised"] = {"runs": len(raised), "first": [{"run_id": r["run_id"], "error": r["error"]} for r in raised[:3]]}
    harness = [r for r in rows if r["status"] == "harness_error"]
    if harness:
        out["harness_errors"] = [{"run_id": r["run_id"], "error": r["error"]} for r in harness[:3]]
    return out


def comparison(rows: list[dict], campaign_hash: str, controllers: list[str], total: int) -> dict:
    """The content of ``comparison.json``: each controller's statistics, side by side, and for every pair of
    controllers (A, B) the paired comparison over the samples both judged (passed, failed or fault in both; the
    others excluded and counted): the four cells, McNemar's exact test on the discordant pairs and Newcombe's
    interval on the paired difference of pass rates (:func:`harness.campaigns.inference.paired`)."""
    from harness.campaigns.inference import paired

    by = {c: [r for r in rows if r["controller"] == c] for c in controllers}
    out = {"campaign_hash": campaign_hash, "controllers": controllers, "samples": total,
           "statistics": {c: statistics(by[c], campaign_hash, total) for c in controllers}, "paired": []}
    for i, a in enumerate(controllers):
        for b in controllers[i + 1:]:
            ra = {r["index"]: r for r in by[a] if r["status"] in JUDGED}
            rb = {r["index"]: r for r in by[b] if r["status"] in JUDGED}
            both = sorted(ra.keys() & rb.keys())
            pa = [ra[k]["status"] == "passed" for k in both]
            pb = [rb[k]["status"] == "passed" for k in both]
            cells = {"a_passed_b_failed": sum(x and not y for x, y in zip(pa, pb)),
                     "b_passed_a_failed": sum(y and not x for x, y in zip(pa, pb)),
                     "both_passed": sum(x and y for x, y in zip(pa, pb)),
                     "both_failed": sum(not x and not y for x, y in zip(pa, pb))}
            entry = {"a": a, "b": b, "samples": len(both), "excluded": total - len(both), **cells}
            if both:
                test = paired(**cells)
                entry.update(difference=test["difference"], ci95=test["ci"], mcnemar_p=test["mcnemar_p"],
                             method=test["method"])
            out["paired"].append(entry)
    return out


#: The columns of a row that are not a varied value (falsify adds its own: evaluation, generation, objective, ...).
FIXED_COLUMNS = {"run_id", "index", "controller", "seed", "status", "passed", "fault", "error", "wall_s",
                 "refused",
                 "relative_margin", "worst_verdict", "evaluation", "generation", "objective", "falsified"}


def varied_columns(rows: list[dict]) -> list[str]:
    """The varied value columns of a table (every column a run's values put there), in table order."""
    return [c for c in dict.fromkeys(k for r in rows for k in r)
            if c not in FIXED_COLUMNS and not c.endswith((".passed", ".margin", ".relative_margin", ".guide"))]


def write_table(path: Path, rows: list[dict]) -> None:
    """Rows as a Parquet table (pyarrow), a column per key in first-seen order, written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from harness.files import atomic_path

    columns = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_path(path) as tmp:
        pq.write_table(pa.table({c: [r.get(c) for r in rows] for c in columns}), tmp)


def _write(out: Path, rows: list[dict], campaign_hash: str, total: int, controllers: list[str] | None = None,
           extras: dict | None = None, decision: dict | None = None) -> None:
    """results.parquet and campaign.json (or comparison.json): ``extras`` are the --param values every run was
    given, the versions that made the folder and any resume across versions; ``decision`` the sequential
    decision's report (``--decide``)."""
    from harness.files import write_json_atomic

    ordered = sorted(rows, key=lambda r: (r["index"], r.get("controller") or ""))
    write_table(out / "results.parquet", ordered)
    given = dict(extras or {"params": {}})
    if decision is not None:
        given["decision"] = decision
    if controllers is None:
        write_json_atomic(out / "campaign.json", {**statistics(ordered, campaign_hash, total), **given})
    else:
        write_json_atomic(out / "comparison.json", {**comparison(ordered, campaign_hash, controllers, total), **given})


def _save_run(out: Path, run, outcome: dict) -> None:
    from harness.loop.env import Trajectory
    from harness.outputs.run_folder import write_run

    folder = out / "runs" / run.id
    folder.mkdir(parents=True, exist_ok=True)
    write_run(folder, run.text, outcome["summary"], Trajectory(**outcome["trajectory"]), error=outcome.get("error"))
    _save_signals(folder, outcome)
    if "recording" in outcome:
        _save_recording(folder, outcome["recording"])


def _save_task_error(out: Path, run, outcome: dict) -> None:
    """The folder of a run that raised before it could report (a factory that raised for this sample; the
    harness's own error: its row by :func:`row_of`): ``scenario.toml`` and the full traceback in ``error.txt``."""
    from harness.files import atomic_path

    folder = out / "runs" / run.id
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "scenario.toml") as tmp:
        tmp.write_text(run.text)
    with atomic_path(folder / "error.txt") as tmp:
        tmp.write_text(outcome["error"])


def _save_recording(folder: Path, data: bytes) -> None:
    from harness.files import atomic_path

    with atomic_path(folder / "recording.rrd") as tmp:
        tmp.write_bytes(data)


class ResumeMismatch(ValueError):
    """``--resume`` on a folder made from another campaign file (or, for ``compare``, other controllers), or by
    other versions of the harness or the controller (unless ``--resume-across-versions``)."""


def campaign_hash(path, controllers: list[str] | None = None, params: dict | None = None) -> str:
    """The hash that ``--resume`` checks: the campaign file's bytes, the controllers compared, and the --param
    values. (The versions that made the folder are checked apart: :func:`versions`.)"""
    digest = hashlib.sha256(Path(path).read_bytes())
    if controllers is not None:
        digest.update(("\0" + "\0".join(controllers)).encode())
    if params:
        digest.update(("\0params\0" + json.dumps(params, sort_keys=True, default=str)).encode())
    return digest.hexdigest()[:16]


def versions(campaign, controllers: list[str] | None = None) -> dict:
    """What made a campaign's results, beside its file: the harness's version, and each controller's: the
    installed distribution and version that provides it, or for a module found in a folder (``kind = "python"``,
    which has no version) the sha256 of its source file. ``--resume`` refuses a folder made by other versions."""
    import sys

    import harness
    from harness.scenarios import registry
    from harness.scenarios.scenario import with_controller

    out = {"harness": harness.__version__, "controllers": {}}
    for c in (controllers or [None]):
        document = campaign.document if c is None else with_controller(campaign.document, c,
                                                                       str(campaign.scenario))[0]
        table = document.get("controller")
        if not isinstance(table, dict):
            continue
        try:
            found = registry.find_in(table, str(campaign.scenario))
        except Exception:  # noqa: BLE001 - a controller that cannot be found is the run's problem, said there
            continue
        if found.distribution is not None:
            entry = {"distribution": found.distribution, "version": found.version}
        else:
            module = sys.modules.get(getattr(found.factory, "__module__", ""), None)
            file = getattr(module, "__file__", None)
            entry = {"module": found.path.partition(":")[0],
                     "sha256": hashlib.sha256(Path(file).read_bytes()).hexdigest()[:16] if file else None}
        out["controllers"][c or "scenario"] = entry
    return out


class _Quiet:
    def update(self, passed: bool) -> None:
        pass

    def adjust(self, delta: int) -> None:
        pass

    def note(self, text: str) -> None:
        pass

    def clear(self) -> None:
        pass


def _labelled(campaign, controllers):
    """(controller, run) in the campaign's order, made as they are asked for: sample k for each controller."""
    from harness.campaigns.campaign import iter_runs

    if controllers is None:
        for run in iter_runs(campaign):
            yield None, run
        return
    iters = [iter_runs(campaign, controller=c) for c in controllers]
    for runs in zip(*iters):
        yield from zip(controllers, runs)


def execute(campaign, out: Path, *, workers: int | None = None, scheduler: str | None = None, resume: bool = False,
            record: str = "worst", controllers: list[str] | None = None, progress=None,
            interrupted=lambda: False, decide=None, across_versions: bool = False) -> dict:
    """Run every run of ``campaign`` not yet in ``out`` and write the results (see the module docstring). With
    ``controllers``, every sample once per controller (``compare``). ``progress(total)`` makes the progress display
    (:class:`harness.outputs.progress.CampaignProgress`) of the runs to do. ``decide``: a
    :class:`harness.campaigns.inference.SequentialDecision` fed the judged runs in the campaign's order; the
    campaign stops once it decides (``campaign.json``'s ``decision``). Runs are made and submitted as workers free
    up (a few per worker in flight), so a campaign of any size starts at once. Returns the statistics
    (``campaign.json``'s, or ``comparison.json``'s with controllers). Raises :class:`ResumeMismatch` for a
    ``--resume`` on another campaign's folder, or on one made by other versions (unless ``across_versions``,
    which records it)."""
    if record not in RECORD_MODES:
        raise ValueError(f"record: expected one of {', '.join(RECORD_MODES)}, got {record!r}")
    chash = campaign_hash(campaign.source, controllers, campaign.params)
    made_by = versions(campaign, controllers)
    total = campaign.runs
    summary_file = out / ("campaign.json" if controllers is None else "comparison.json")
    extras = {"params": dict(campaign.params or {}), "versions": made_by}
    # A row is keyed by (controller, index): two samples may be the same scenario (the same id), and stay two rows.
    earlier: dict[tuple, dict] = {}
    if resume and (out / "results.parquet").exists():
        stats = json.loads(summary_file.read_text()) if summary_file.exists() else {}
        if stats.get("campaign_hash") != chash:
            what = ("campaign file" if controllers is None else "campaign file, controllers") + " or --param values"
            raise ResumeMismatch(f"--resume {out}: made from a different {what}")
        mixed = list(stats.get("resumed_across_versions") or [])
        if stats.get("versions") != made_by:
            if not across_versions:
                raise ResumeMismatch(f"--resume {out}: made by {_said(stats.get('versions'))}, and this is "
                                     f"{_said(made_by)}; --resume-across-versions mixes them (and says so in "
                                     f"{summary_file.name})")
            mixed.append({"from": stats.get("versions"), "to": made_by})
        if mixed:
            extras["resumed_across_versions"] = mixed
        import pyarrow.parquet as pq

        for row in pq.read_table(out / "results.parquet").to_pylist():
            # a run lost, met by the harness's own error or timed out is tried again (retried); a row whose
            # scenario changed (the scenario file it names was edited: another id) is run again
            if not retried(row):
                earlier[row.get("controller"), row["index"]] = row
    per_sample = 1 if controllers is None else len(controllers)
    bar = progress(total * per_sample - len(earlier)) if progress is not None else _Quiet()
    state = _State(out, chash, total, record, controllers, bar, interrupted, extras, decide)
    state.campaign = campaign
    state.last_kept = max((k[1] for k in earlier), default=-1)
    labelled = _labelled(campaign, controllers)
    first = _take_done(state, labelled, earlier)  # once decided, it reads on to the end, placing the kept rows
    if first is None:  # nothing to run (every sample refused or decided, or a finished campaign resumed): no cluster
        return _execute(None, state, iter(()), earlier)
    with connect(workers, scheduler) as client:
        return _execute(client, state, labelled, earlier, first)


def _said(made: dict | None) -> str:
    """Versions in a few words: ``cybership-harness 0.1.0, controller pd_formation 0.2.0``."""
    if not made:
        return "an unknown version (a folder from before versions were recorded)"
    parts = [f"cybership-harness {made.get('harness')}"]
    for c, v in (made.get("controllers") or {}).items():
        parts.append(f"{c} " + (f"{v['distribution']} {v['version']}" if "distribution" in v else
                                f"module {v.get('module')} (source sha256 {v.get('sha256')})"))
    return ", ".join(parts)


class _State:
    """What one campaign's execution keeps: its rows, the runs by id, and the decision as it is fed."""

    def __init__(self, out, chash, total, record, controllers, bar, interrupted, extras, decide):
        self.out, self.chash, self.total, self.record = out, chash, total, record
        self.controllers, self.bar, self.interrupted, self.extras = controllers, bar, interrupted, extras
        self.decide = decide
        self.rows: dict[tuple, dict] = {}
        self.by_id: dict = {}
        self.fed = 0  # the samples the decision has been fed (its prefix of the campaign's order)
        self.campaign = None
        self.last_kept = -1  # the last sample index of a resumed folder's rows
        self.stopped = False  # interrupted (Ctrl-C)

    def feed(self) -> None:
        """Feed the decision the rows that complete the campaign's order from where it stands: the judged ones
        (passed; failed or fault: not passed); others (refused, inconclusive, lost, the harness's error) are
        skipped."""
        if self.decide is None:
            return
        while self.decide.decision is None and (None, self.fed) in self.rows:
            row = self.rows[None, self.fed]
            self.fed += 1
            if row["status"] in JUDGED:
                self.decide.update(row["status"] == "passed")

    @property
    def decided(self) -> bool:
        return self.decide is not None and self.decide.decision is not None

    def write(self) -> None:
        _write(self.out, list(self.rows.values()), self.chash, self.total, self.controllers, self.extras,
               self._decision())

    def _decision(self) -> dict | None:
        if self.decide is None:
            return None
        return {**self.decide.report(), "samples_used": self.fed, "interrupted": self.stopped}


def _take_done(state: _State, labelled, earlier: dict):
    """Put in the rows the samples that need no worker (refused; kept from the folder resumed), in order, until the
    next run to do, which is returned (None: none left). Once the decision is made, the rest of the kept rows are
    still put in (a resume keeps what the folder held) and nothing more is returned to run."""
    for controller, run in labelled:
        key = (controller, run.index)
        state.by_id[run.id] = (controller, run)
        kept = earlier.get(key)
        if kept is not None and kept["run_id"] == run.id:
            state.rows[key] = kept
        elif kept is not None and not state.decided:  # its scenario changed since (another id): run it again
            state.bar.adjust(+1)
            return controller, run
        elif run.refused is not None:
            state.rows[key] = row_of(run, None, controller=controller)
            state.bar.adjust(-1)  # a sample, not a run to do
        elif not state.decided:
            return controller, run
        state.feed()
        if state.decided and run.index >= state.last_kept:  # no kept row is left to place
            return None
    return None


def _in_flight(client) -> int:
    """How many runs to keep submitted: two per worker thread (one running, one waiting), at least 2."""
    try:
        threads = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values())
    except Exception:  # noqa: BLE001 - a scheduler that will not say: a small window
        threads = 1
    return max(2, 2 * threads)


@contextmanager
def connect(workers: int | None = None, scheduler: str | None = None):
    """A Dask client: of a new LocalCluster of ``workers`` single-threaded worker processes (default: one per core)
    on 127.0.0.1, whose scheduler gets ``allowed-failures = 2``, or of the existing cluster at ``scheduler``
    (which keeps its own settings). Both are closed on leaving."""
    from dask.distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:  # an existing cluster's scheduler keeps its own allowed-failures (Dask's default: 3)
        import dask

        with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
            # silence_logs: the cluster's own log lines below CRITICAL stay off the terminal. What they would say
            # of a run (a task that raised, a worker lost) comes back through its future and is the run's row; what
            # is left is comms noise, such as a worker's heartbeat that outlives the scheduler at shutdown, printed
            # with a traceback of Dask's (seen in CI on the campaign whose run hangs).
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address="127.0.0.1:0",  # its health routes only
                                   scheduler_kwargs={"dashboard": False}, silence_logs=logging.CRITICAL)
    try:
        client = Client(scheduler if scheduler is not None else cluster, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise ConnectError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class ConnectError(ConnectionError):
    """``--scheduler`` names no scheduler that answers."""


def _execute(client, state: _State, todo, earlier: dict, first=None) -> dict:
    """Submit ``first`` and then ``todo`` (an iterator of (controller, run) in the campaign's order, with
    :func:`_take_done` placing the samples that need no run) as workers free up, and keep the
    books: a row per finished run, the folder of each, the decision fed in order, results written at intervals
    and at the end."""
    from dask.distributed import as_completed

    out, bar, controllers = state.out, state.bar, state.controllers
    last_write = time.perf_counter()
    stopped = False
    futures: dict = {}
    pending = as_completed() if client is not None else None

    def submit(controller, run) -> None:
        future = client.submit(run_text, run.text, state.record == "all",
                               key=f"run-{controller or ''}-{run.index}-{run.id}", pure=False)
        futures[future] = (controller, run)
        state.by_id[run.id] = (controller, run)
        pending.add(future)

    def fill() -> None:
        while len(futures) < window and not state.decided:
            nxt = _take_done(state, todo, earlier)
            if nxt is None:
                return
            submit(*nxt)

    try:
        if client is not None:
            window = _in_flight(client)
            if first is not None:
                submit(*first)
            fill()
        while futures:
            future = next(pending)
            controller, run = futures.pop(future)
            key = (controller, run.index)
            state.rows[key], outcome = collect(future, run, controller)
            if outcome is not None and "task_error" in outcome:
                _save_task_error(out, run, outcome)
            elif outcome is not None:
                _save_run(out, run, outcome)  # an error writing DIR is the campaign's, not the run's
            bar.update(bool(state.rows[key]["passed"]))
            state.feed()
            if state.decided:
                bar.note(f"decided after {state.decide.runs} judged runs: {state.decide.decision}; the runs in "
                         f"flight are cancelled")
                client.cancel(list(futures))
                futures.clear()
                _take_done(state, todo, earlier)  # the rest of a resumed folder's rows stay in the table
                break
            if time.perf_counter() - last_write > WRITE_EVERY_S:
                state.write()
                last_write = time.perf_counter()
                window = _in_flight(client)  # workers that joined the cluster since (an adaptive one) get runs too
            if state.interrupted():
                stopped = state.stopped = True
                bar.note("interrupted: the runs finished so far are written; --resume finishes the campaign")
                client.cancel(list(futures))
                break
            fill()
        if state.decide is not None and state.decide.decision is None and not stopped and state.fed == state.total:
            state.decide.exhaust()
        if state.record == "worst" and not stopped and client is not None:
            _record_worst(client, out, list(state.rows.values()), state.by_id, controllers, bar)
    finally:
        bar.clear()
        state.write()
        ranking = _sensitivity(state, bar) if not stopped else None
        _figure(out, list(state.rows.values()), bar, ranking)
    ordered = sorted(state.rows.values(), key=lambda r: (r["index"], r.get("controller") or ""))
    if controllers is None:
        stats = statistics(ordered, state.chash, state.total)
        decision = state._decision()
        return stats if decision is None else {**stats, "decision": decision}
    return comparison(ordered, state.chash, controllers, state.total)


def _record_worst(client, out: Path, rows: list[dict], by_id: dict, controllers, bar) -> None:
    """Re-run the worst runs (per controller with ``compare``) with a recorder, in parallel, and write their
    ``recording.rrd``; a re-run whose margins differ from its row's is reported (the runs replay bit for bit)."""
    from dask.distributed import as_completed

    groups = [rows] if controllers is None else [[r for r in rows if r["controller"] == c] for c in controllers]
    ids = [i for g in groups for i in worst_runs(g) if not (out / "runs" / i / "recording.rrd").exists()]
    if not ids:
        return
    bar.note(f"recording the worst runs: {', '.join(ids)}")
    futures = {client.submit(run_text, by_id[i][1].text, True, key=f"record-{i}", pure=False): i for i in ids}
    table = {r["run_id"]: r for r in rows}
    for future in as_completed(futures):
        run_id = futures[future]
        try:
            outcome = future.result()
        except Exception as exc:  # noqa: BLE001 - a recording is a convenience; its run is already a row
            bar.note(f"recording of run {run_id} failed: {type(exc).__name__}: {exc}")
            continue
        again = row_of(by_id[run_id][1], outcome, controller=by_id[run_id][0])
        if any(again.get(k) != v for k, v in table[run_id].items() if k.endswith(".margin")):
            bar.note(f"warning: run {run_id} recorded with other margins than its row: the run does not replay")
        _save_recording(out / "runs" / run_id, outcome["recording"])
        _save_signals(out / "runs" / run_id, outcome)


def _save_signals(folder: Path, outcome: dict) -> None:
    """A recorded run's ``signals.npz``: what ``cybership-harness judge`` re-judges it from."""
    if "signals" not in outcome:
        return
    from harness.files import atomic_path

    with atomic_path(folder / "signals.npz") as tmp:
        tmp.write_bytes(outcome["signals"])


def _figure(out: Path, rows: list[dict], bar, ranking: dict | None = None) -> None:
    from harness.outputs.plots import PlotError, plot_margins

    try:
        plot_margins(rows, varied_columns(rows), out / "fig_margins.png", ranking=ranking or None)
    except PlotError as exc:
        bar.note(f"fig_margins.png not written: {exc}")


def sensitivity_outputs(rows: list[dict], total: int) -> dict[str, np.ndarray]:
    """Each verdict's margin over a saltelli campaign's runs, in the design's order, as the Sobol' analysis takes
    it: NaN where a run has none (refused, lost, the harness's error, a timeout: how far it got is the machine's;
    its block is dropped), -inf for every margin of a run that diverged (its blown-up state's margins are not
    numbers to rank; -inf is clipped to the worst finite margin)."""
    from harness.judge.verdicts import DIVERGENCE

    by_index = {r["index"]: r for r in rows}
    names = sorted({k[:-len(".margin")] for r in rows for k in r if k.endswith(".margin")})
    out = {}
    for name in names:
        values = np.full(total, np.nan)
        for k in range(total):
            r = by_index.get(k)
            if r is None or r["status"] not in JUDGED + ("inconclusive",) or (
                    r["status"] == "fault" and r.get("fault") == TIMEOUT):
                continue
            if r["status"] == "fault" and r.get("fault") in DIVERGENCE:
                values[k] = -np.inf
            elif r.get(f"{name}.margin") is not None:
                values[k] = float(r[f"{name}.margin"])
        out[name] = values
    return out


def _sensitivity(state: _State, bar) -> dict | None:
    """A finished saltelli campaign's ``sensitivity.json`` and ``fig_sensitivity.png``; the ranking of its axes
    (``fig_margins.png`` leads with them), or None."""
    campaign = getattr(state, "campaign", None)
    if campaign is None or campaign.sampler != "saltelli" or state.controllers is not None:
        return None
    if len(state.rows) < state.total:
        bar.note("sensitivity.json not written: the design is not complete (the campaign stopped early)")
        return None
    from harness.campaigns.campaign import free_dimensions, saltelli_design
    from harness.campaigns.sensitivity import axis_names, indices, ranking
    from harness.files import write_json_atomic
    from harness.outputs.plots import PlotError, plot_sensitivity

    free = free_dimensions(campaign)
    names = axis_names(campaign)
    result = indices([names[i] for i in free], saltelli_design(campaign)[:, free],
                     sensitivity_outputs(list(state.rows.values()), state.total), seed=campaign.seed)
    write_json_atomic(state.out / "sensitivity.json", result)
    try:
        plot_sensitivity(result, state.out / "fig_sensitivity.png")
    except PlotError as exc:
        bar.note(f"fig_sensitivity.png not written: {exc}")
    return ranking(result)
