"""Results read back: a run folder or a campaign folder, as Python objects.

::

    from harness import load_run, load_campaign

    run = load_run("runs/paper_2014-20261218-101500")
    run.passed, run.verdicts["region_tracking"]["margin"]   # summary.json
    run.trajectory.eta                                       # trajectory.npz: (T, N, 3)
    run.scenario["target"]["radius"]                         # scenario.toml, as it ran
    run.diagnostics()["potentials/V1"].values                # the controller's own, from recording.rrd
    run.error                                                # error.txt: the controller's traceback, or None
    run.requirements["keeps_apart"]["verdict"]["margin"]     # a [[requirements]] formula's verdict (summary.json)
    run.signals().eta                                        # signals.npz: every control step (judge reads it)

    campaign = load_campaign("runs/paper_monte_carlo")
    campaign.results                                         # results.parquet, a pandas DataFrame
    campaign.campaign["overall"]                             # campaign.json (comparison.json: .comparison)
    campaign.run(campaign.results.run_id[0])                 # runs/<id>/, a Run

Nothing here runs anything or imports the code under test: a reviewer can open a run made with a controller they do
not have. A folder that is not a run (or not a campaign) is refused with one line, a :class:`ResultsError`.
"""

from __future__ import annotations

import json
import math
import tomllib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from harness.loop.env import Trajectory

if TYPE_CHECKING:  # pandas is imported when a campaign is loaded
    import pandas

__all__ = ["load_run", "load_campaign", "Run", "Campaign", "Series", "ResultsError"]

#: What makes a folder a run (:mod:`harness.outputs.run_folder` writes them, and more).
RUN_FILES = ("summary.json", "trajectory.npz", "scenario.toml")
#: A campaign folder holds its table and its statistics: ``campaign.json`` (``campaign``) or ``comparison.json``
#: (``compare``).
TABLE, STATISTICS = "results.parquet", ("campaign.json", "comparison.json")


class ResultsError(Exception):
    """A folder that is not a run or a campaign, or whose files cannot be read: one line."""


class Series(NamedTuple):
    """One recorded series: sample times t (s) and the values at them."""

    t: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class Run:
    """A run folder: what ``cybership-harness run`` writes, and what a campaign keeps in ``runs/<id>/``."""

    folder: Path
    scenario: dict = field(repr=False)  # scenario.toml, as it ran (the TOML document: overrides written in)
    summary: dict = field(repr=False)  # summary.json: the verdicts, what was not judged, the controller, the metrics
    trajectory: Trajectory = field(repr=False)  # trajectory.npz, as arrays
    timing: dict | None = field(default=None, repr=False)  # timing.json (wall time); a campaign's runs have none
    recording: Path | None = None  # recording.rrd, when one was written
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __repr__(self) -> str:
        verdicts = ", ".join(f"{k} {'PASS' if v['passed'] else 'FAIL'}" for k, v in self.summary["verdicts"].items())
        return f"Run({str(self.folder)!r}, status={self.status}, verdicts: {verdicts or 'none'})"

    @property
    def verdicts(self) -> dict[str, dict]:
        """Each judged claim: ``passed``, ``margin`` (a float: infinite margins are read back as floats), ``unit``,
        ``scale``, ``detail`` and where it was decided."""
        return {name: {k: _number(v) if k in ("margin", "scale", "relative_margin") else v for k, v in verdict.items()}
                for name, verdict in self.summary["verdicts"].items()}

    @property
    def not_judged(self) -> dict[str, str]:
        """The claims left out of this run, and why (a claim not judged is never passed)."""
        return dict(self.summary.get("not_judged", {}))

    @property
    def requirements(self) -> dict[str, dict]:
        """The run's ``[[requirements]]`` (STL formulas), by name: ``formula``, ``description``, ``guide`` (a guide:
        judged and shown, never claimed), ``verdict`` (as in :attr:`verdicts`, where a claimed one is too; a guide's
        as measured; None when it was not judged) and ``not_judged`` (why, or None). Empty for a run without
        requirements."""
        verdicts, not_judged = self.verdicts, self.not_judged
        guides = {name: entry for name, entry in (self.summary.get("not_claimed") or {}).items() if entry.get("guide")}
        out = {}
        for r in self.summary.get("requirements") or ():
            name = r["name"]
            if name in guides:
                measured = guides[name].get("measured")
                verdict = None if measured is None else {
                    k: _number(v) if k in ("margin", "scale", "relative_margin") else v for k, v in measured.items()}
                why = guides[name]["why"].partition("; not judged: ")[2] or None
            else:
                verdict, why = verdicts.get(name), not_judged.get(name)
            out[name] = {"formula": r["formula"], "description": r.get("description", ""),
                         "guide": name in guides, "verdict": verdict, "not_judged": why}
        return out

    def signals(self):
        """The base signals the requirements were judged on, at every control step (``signals.npz``, a
        :class:`harness.judge.signals.Base`: t, eta, nu, tau, q0), or None when the run did not keep them."""
        path = self.folder / "signals.npz"
        if not path.is_file():
            return None
        from harness.judge.signals import Base

        try:
            return Base.load(path)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise ResultsError(f"{self.folder}: cannot read signals.npz: {type(exc).__name__}: {exc}") from None

    @property
    def passed(self) -> bool:
        return bool(self.summary["passed"])

    @property
    def status(self) -> str:
        """passed, failed or inconclusive (a claim not judged: never a pass); a run written before statuses existed
        reads as passed or failed."""
        return self.summary.get("status") or ("passed" if self.passed else "failed")

    @property
    def error(self) -> str | None:
        """The full traceback of the controller's exception that stopped the run (``error.txt``), or None.
        ``summary["error"]`` says where the user's code raised."""
        path = self.folder / "error.txt"
        return path.read_text(encoding="utf-8") if path.is_file() else None

    def diagnostics(self) -> dict[str, Series] | None:
        """The controller's own diagnostics as the recording holds them (``controller/...`` entities, judged by
        nothing), by entity path below ``controller/``: ``potentials/V1``, ``potentials/P_i0/3``, ``W_norm/3``,
        ``alpha/3/u``... None when the run has no recording; empty when the controller offered none."""
        if self.recording is None:
            return None
        if "diagnostics" not in self._cache:
            self._cache["diagnostics"] = _controller_series(self.recording)
        return self._cache["diagnostics"]


@dataclass(frozen=True)
class Campaign:
    """A campaign folder: what ``cybership-harness campaign`` and ``compare`` write."""

    folder: Path
    results: pandas.DataFrame = field(repr=False)  # results.parquet: a row per run (a controller column from compare)
    campaign: dict | None  # campaign.json (campaign): the statistics of every verdict and overall, the campaign's hash
    comparison: dict | None = None  # comparison.json (compare): each controller's statistics and the paired counts

    @property
    def run_ids(self) -> list[str]:
        """The runs that have a folder in ``runs/``."""
        runs = self.folder / "runs"
        return sorted(p.name for p in runs.iterdir() if p.is_dir()) if runs.is_dir() else []

    def run(self, run_id: str) -> Run:
        """The run ``runs/<run_id>/``."""
        return load_run(self.folder / "runs" / str(run_id))


def load_run(folder) -> Run:
    """Read a run folder back. Raises :class:`ResultsError` (one line) when it is not one."""
    folder = Path(folder)
    _is_folder(folder, "run")
    missing = [name for name in RUN_FILES if not (folder / name).is_file()]
    if missing and "summary.json" in missing and (folder / "error.txt").is_file():  # a campaign's task_error
        last = ((folder / "error.txt").read_text(encoding="utf-8", errors="replace").strip().splitlines() or [""])[-1]
        raise ResultsError(f"{folder}: the run raised before it could report ({last}); error.txt holds its "
                           "traceback")
    if missing:
        hint = "; it is a campaign folder: load_campaign" if (folder / TABLE).is_file() else ""
        raise ResultsError(f"{folder}: not a run folder (no {', '.join(missing)}){hint}")
    try:
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        scenario = tomllib.loads((folder / "scenario.toml").read_text(encoding="utf-8"))
        with np.load(folder / "trajectory.npz") as npz:
            arrays = {k: npz[k] for k in npz.files}
        timing_file = folder / "timing.json"
        timing = json.loads(timing_file.read_text(encoding="utf-8")) if timing_file.is_file() else None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, tomllib.TOMLDecodeError) as exc:  # a truncated file
        raise ResultsError(f"{folder}: cannot read the run: {type(exc).__name__}: {exc}") from None
    lacking = [k for k in ("verdicts", "passed") if not isinstance(summary, dict) or k not in summary]
    if lacking:
        raise ResultsError(f"{folder}: summary.json is not a run's summary (no {', '.join(lacking)})")
    known = {"t", "eta", "nu", "tau", *Trajectory._OPTIONAL}
    unknown = sorted(set(arrays) - known)
    if unknown or not {"t", "eta", "nu", "tau"} <= set(arrays):
        raise ResultsError(f"{folder}: trajectory.npz is not a run's trajectory (it holds {', '.join(sorted(arrays))})")
    recording = folder / "recording.rrd"
    return Run(folder, scenario, summary, Trajectory(**arrays), timing, recording if recording.is_file() else None)


def load_campaign(folder) -> Campaign:
    """Read a campaign folder back (``results.parquet`` as a pandas DataFrame; ``campaign.json``, or a comparison's
    ``comparison.json``). Raises :class:`ResultsError` (one line) when it is not one."""
    folder = Path(folder)
    _is_folder(folder, "campaign")
    have = [name for name in STATISTICS if (folder / name).is_file()]
    if not (folder / TABLE).is_file() or not have:
        missing = ([] if (folder / TABLE).is_file() else [TABLE]) + ([] if have else [" or ".join(STATISTICS)])
        hint = "; it is a run folder: load_run" if all((folder / n).is_file() for n in RUN_FILES) else ""
        raise ResultsError(f"{folder}: not a campaign folder (no {', '.join(missing)}){hint}")
    import pandas as pd

    try:
        results = pd.read_parquet(folder / TABLE)
        statistics = {name: json.loads((folder / name).read_text(encoding="utf-8")) for name in have}
    except (OSError, ValueError) as exc:
        raise ResultsError(f"{folder}: cannot read the campaign: {type(exc).__name__}: {exc}") from None
    return Campaign(folder, results, statistics.get("campaign.json"), statistics.get("comparison.json"))


def _is_folder(folder: Path, what: str) -> None:
    if not folder.exists():
        raise ResultsError(f"{folder}: no such folder")
    if not folder.is_dir():
        raise ResultsError(f"{folder}: not a {what} folder (a file)")


def _number(value):
    """summary.json writes infinite margins as the strings "inf" and "-inf" (JSON has no infinity)."""
    if isinstance(value, str) and value in ("inf", "-inf", "nan"):
        return float(value)
    return value


def _controller_series(path: Path) -> dict[str, Series]:
    """Every temporal scalar series under ``/controller/`` of a recording, by its path below it."""
    from rerun.chunk import RrdReader

    times: dict[str, list] = {}
    values: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        entity = chunk.entity_path
        if not entity.startswith("/controller/") or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        data = [n for n in batch.schema.names if batch.schema.field(n).metadata.get(b"rerun:kind") == b"data"]
        if "sim_time" not in batch.schema.names or not data:
            continue
        name = entity.removeprefix("/controller/")
        times.setdefault(name, []).append(batch.column("sim_time").cast("int64").to_numpy() / 1e9)
        values.setdefault(name, []).append(np.array([math.nan if v is None else float(np.ravel(v)[0])
                                                     for v in batch.column(data[0]).to_pylist()]))
    out = {}
    for name in sorted(times):
        t, v = np.concatenate(times[name]), np.concatenate(values[name])
        order = np.argsort(t, kind="stable")
        out[name] = Series(t[order], v[order])
    return out
