"""Verdicts as JUnit XML, for CI systems (GitLab, Jenkins, GitHub): ``--junit FILE`` on ``run``, ``campaign`` and
``compare``.

One test case per run and verdict: its ``classname`` is the run (the scenario's name, or ``campaign.run-<index>``
and the run id, with the controller in ``compare``), its ``name`` the verdict. A verdict that failed is a
``<failure>`` whose message gives the margin with its unit and the verdict's one-line detail; one that passed
carries the same text in ``<system-out>``. A verdict left out of a run is ``<skipped>`` with the reason; a run that
makes no claim is one skipped case ``run``; guides are no test cases (they are not claimed). A run that
never ran to a verdict (refused by the scenario rules, or its worker lost) is one test case ``run``: skipped with
the rule, or an ``<error>``. The XML is written by ``junitparser``; the file is replaced atomically.
"""

from __future__ import annotations

import math
from pathlib import Path


def _margin(margin, unit: str) -> str:
    margin = float(margin)
    return f"{margin:+.6g} {unit}" if math.isfinite(margin) else f"{margin} {unit}"


def run_cases(classname: str, summary: dict, time: float | None = None) -> list:
    """The test cases of one run's ``summary.json`` content."""
    from junitparser import Error, Failure, Skipped, TestCase

    cases = []
    for name, v in summary["verdicts"].items():
        case = TestCase(name, classname, time)
        text = f"margin {_margin(v['margin'], v['unit'])}: {v.get('summary', '')}".rstrip(": ")
        if v["passed"]:
            case.system_out = text
        else:
            case.result = [Failure(text, "verdict_failed")]
        cases.append(case)
    for name, why in summary.get("not_judged", {}).items():
        case = TestCase(name, classname)
        case.result = [Skipped(why)]
        cases.append(case)
    if not cases and summary.get("status", "inconclusive") == "inconclusive" and summary.get("fault") is None:
        # a run that makes no claim (nothing judged, nothing unjudged): no answer, which a CI must not read as green
        case = TestCase("run", classname, time)
        case.result = [Skipped("inconclusive: the run makes no claim (nothing it claims was judged)")]
        cases.append(case)
    fault = summary.get("fault")
    if fault is not None:  # the run stopped early: it failed, whatever its verdicts say
        case = TestCase("fault", classname)
        case.result = [Error(f"{fault['kind']} at t = {fault['time']:g} s: {fault['message']}", fault["kind"])]
        cases.append(case)
    return cases


def row_cases(classname: str, row: dict, summary: dict | None) -> list:
    """The test cases of one campaign row: its verdicts (from its ``summary.json``), or the one case ``run`` of a
    run that was refused or failed."""
    from junitparser import Error, Failure, Skipped, TestCase

    if summary is not None:
        return run_cases(classname, summary, row.get("wall_s"))
    case = TestCase("run", classname)
    status = row["status"]
    if status == "refused":
        case.result = [Skipped(f"refused by the scenario rules: {row['refused']}")]
    elif status == "inconclusive":
        case.result = [Skipped("inconclusive: a claim could not be judged")]
    elif status in ("passed", "failed"):
        case.result = [Error("the run is in the table, but its runs/<id>/summary.json is missing", "missing")]
    elif status == "fault":  # the controller's doing: a failure (a factory that raised for this sample)
        case.result = [Failure(f"fault {row['fault']}: {row.get('error') or ''}".rstrip(": "), str(row["fault"]))]
    else:  # harness_error, worker_lost: the run did not finish, and it is not the controller's doing
        case.result = [Error(f"the run did not finish: {status}" + (f": {row['error']}" if row.get("error") else ""),
                             status)]
    return [case]


def write(path, suite_name: str, cases: list) -> Path:
    """One ``<testsuite>`` of ``cases`` in ``path``."""
    from junitparser import JUnitXml, TestSuite

    from harness.files import atomic_path

    suite = TestSuite(suite_name)
    for case in cases:
        suite.add_testcase(case)
    suite.update_statistics()
    xml = JUnitXml()
    xml.add_testsuite(suite)
    xml.update_statistics()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        xml.write(str(tmp), pretty=True)
    return path
