"""Running a campaign on Dask: ``cybership-harness campaign FILE --out DIR [--workers N] [--scheduler ADDRESS]
[--resume]``.

The engine is Dask's ``distributed``: a ``LocalCluster`` of single-threaded worker processes (one per core, or
``--workers N``), or an existing cluster at ``--scheduler tcp://host:port``. A task receives a run's scenario text
and returns its summary and trajectory (:func:`run_text`); workers never receive MuJoCo objects. This process is
the only writer of ``DIR``:

* ``DIR/results.parquet``: a row per run (done, refused or failed) with its id, index, every varied value (a column
  per key path and element), the seed, ``passed``, each verdict's ``passed`` and ``margin``, the fault kind and the
  wall time; rewritten atomically at intervals and at the end;
* ``DIR/campaign.json``: the runs done, refused and failed; for each verdict and overall, the pass count, the rate
  and its 95 % Clopper-Pearson interval (``scipy.stats.binomtest``); margin quantiles (min, 5 %, median); the ids of
  the worst runs;
* ``DIR/runs/<id>/``: ``scenario.toml`` (``cybership-harness run`` on it reproduces the row bit for bit),
  ``summary.json`` and ``trajectory.npz``.

A run that faults is a row, never an exception of the campaign. A worker that dies mid-run costs that run a retry
(Dask reschedules it); a run that kills its worker three times is the fault ``worker_lost``. Ctrl-C stops the
campaign with everything finished written; ``--resume`` finishes it (the runs already in ``results.parquet`` are
not run again), and refuses a folder made from a different campaign.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

import numpy as np

WRITE_EVERY_S = 10.0  # results.parquet and campaign.json are rewritten at least this often while runs finish
WORST = 3


def run_text(text: str) -> dict:
    """Run one scenario (TOML text) in this worker: its summary, wall time and trajectory arrays. Never raises for a
    run's own failure (a fault is in the summary)."""
    import tomllib

    os.environ.setdefault("MUJOCO_GL", "disable")
    from harness import runner
    from harness.scenario import parse

    start = time.perf_counter()
    result = runner.execute(parse(tomllib.loads(text)))
    return {"summary": result.summary(), "wall_s": time.perf_counter() - start,
            "trajectory": result.trajectory.arrays()}


def _row(run, outcome: dict | None, fault: str | None = None) -> dict:
    row = {"run_id": run.id, "index": run.index, **run.values, "seed": run.seed}
    if run.refused is not None:
        row.update(status="refused", passed=None, fault=None, wall_s=None, refused=run.refused)
        return row
    if outcome is None:
        row.update(status="failed", passed=False, fault=fault, wall_s=None, refused=None)
        return row
    summary = outcome["summary"]
    row.update(status="done", passed=bool(summary["passed"]),
               fault=None if summary["fault"] is None else summary["fault"]["kind"], wall_s=outcome["wall_s"],
               refused=None)
    for name, verdict in summary["verdicts"].items():
        margin = verdict["margin"]
        row[f"{name}.passed"] = bool(verdict["passed"])
        row[f"{name}.margin"] = float(margin)  # "inf" and "-inf" (summary.json's) read as floats
    return row


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """The exact 95 % interval of a pass rate k / n (scipy's binomtest)."""
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    return float(ci.low), float(ci.high)


def statistics(rows: list[dict], campaign_hash: str, total: int) -> dict:
    """The content of ``campaign.json`` from the table's rows."""
    done = [r for r in rows if r["status"] == "done"]
    failed = [r for r in rows if r["status"] == "failed"]
    out = {"campaign_hash": campaign_hash, "runs": total, "done": len(done), "refused":
           sum(r["status"] == "refused" for r in rows), "failed": len(failed), "verdicts": {}}
    judged = done + failed
    if judged:
        k = sum(bool(r["passed"]) for r in judged)
        low, high = clopper_pearson(k, len(judged))
        out["overall"] = {"passed": k, "of": len(judged), "rate": k / len(judged), "ci95": [low, high]}
    names = sorted({key[:-len(".passed")] for r in done for key in r if key.endswith(".passed")})
    for name in names:
        judged_rows = [r for r in done if r.get(f"{name}.passed") is not None]
        k = sum(bool(r[f"{name}.passed"]) for r in judged_rows)
        low, high = clopper_pearson(k, len(judged_rows))
        margins = np.array([r[f"{name}.margin"] for r in judged_rows], float)
        worst = sorted(judged_rows, key=lambda r: r[f"{name}.margin"])[:WORST]
        out["verdicts"][name] = {
            "passed": k, "of": len(judged_rows), "rate": k / len(judged_rows), "ci95": [low, high],
            "margin": {"min": float(np.min(margins)), "q05": float(np.quantile(margins, 0.05)),
                       "median": float(np.median(margins))},
            "worst_runs": [r["run_id"] for r in worst]}
    return out


def _write(out: Path, rows: list[dict], campaign_hash: str, total: int) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from harness.files import atomic_path, write_json_atomic

    ordered = sorted(rows, key=lambda r: r["index"])
    columns = list(dict.fromkeys(k for r in ordered for k in r))
    table = pa.table({c: [r.get(c) for r in ordered] for c in columns})
    with atomic_path(out / "results.parquet") as tmp:
        pq.write_table(table, tmp)
    write_json_atomic(out / "campaign.json", statistics(ordered, campaign_hash, total))


def _save_run(out: Path, run, outcome: dict) -> None:
    from harness.env import Trajectory
    from harness.files import atomic_path, write_json_atomic

    folder = out / "runs" / run.id
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "scenario.toml") as tmp:
        tmp.write_text(run.text)
    write_json_atomic(folder / "summary.json", outcome["summary"])
    a = outcome["trajectory"]
    Trajectory(a["t"], a["eta"], a["nu"], a["tau"], a.get("q0")).save(folder / "trajectory.npz")


class ResumeMismatch(ValueError):
    """``--resume`` on a folder made from another campaign file."""


def campaign_hash(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def execute(campaign, out: Path, *, workers: int | None = None, scheduler: str | None = None, resume: bool = False,
            progress=print, interrupted=lambda: False) -> dict:
    """Run every run of ``campaign`` not yet in ``out`` and write the results (see the module docstring). Returns
    the statistics. Raises :class:`ResumeMismatch` for a ``--resume`` on another campaign's folder."""
    import json

    from dask.distributed import Client, LocalCluster, as_completed
    from distributed import KilledWorker

    from harness.campaign import expand

    chash = campaign_hash(campaign.source)
    runs = expand(campaign)
    rows: dict[str, dict] = {}
    if resume and (out / "results.parquet").exists():
        stats = json.loads((out / "campaign.json").read_text())
        if stats.get("campaign_hash") != chash:
            raise ResumeMismatch(f"--resume {out}: made from a different campaign file")
        import pyarrow.parquet as pq

        for row in pq.read_table(out / "results.parquet").to_pylist():
            if row["status"] != "failed":  # a failed run (its worker lost) is tried again
                rows[row["run_id"]] = row
    for run in runs:
        if run.refused is not None and run.id not in rows:
            rows[run.id] = _row(run, None)
    todo = [r for r in runs if r.id not in rows]
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1")
    client = Client(scheduler if scheduler is not None else cluster)
    started, last_write = time.perf_counter(), time.perf_counter()
    try:
        futures = {client.submit(run_text, r.text, key=f"run-{r.id}", pure=False): r for r in todo}
        done = failures = 0
        for future in as_completed(futures):
            run = futures[future]
            try:
                outcome = future.result()
                rows[run.id] = _row(run, outcome)
                _save_run(out, run, outcome)
            except KilledWorker:
                rows[run.id] = _row(run, None, "worker_lost")
            except Exception as exc:  # noqa: BLE001 - a run's failure is a row
                rows[run.id] = _row(run, None, f"task_error: {type(exc).__name__}: {exc}")
            done += 1
            failures += not rows[run.id]["passed"]
            elapsed = time.perf_counter() - started
            eta = elapsed / done * (len(todo) - done)
            progress(f"runs {done}/{len(todo)} done, {failures} not passed, ETA {eta:.0f} s")
            if time.perf_counter() - last_write > WRITE_EVERY_S:
                _write(out, list(rows.values()), chash, len(runs))
                last_write = time.perf_counter()
            if interrupted():
                progress("interrupted: the runs finished so far are written; --resume finishes the campaign")
                break
    finally:
        _write(out, list(rows.values()), chash, len(runs))
        client.close()
        if cluster is not None:
            cluster.close()
    return statistics(sorted(rows.values(), key=lambda r: r["index"]), chash, len(runs))

