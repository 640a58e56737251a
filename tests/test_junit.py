"""JUnit XML of the verdicts (harness/outputs/junit.py, `--junit FILE` on run; campaign and compare in test_engine.py),
read back with the standard library's XML parser and checked against the run's summary.json."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

from harness.cli import main
from tests.reference import head_on_text



@pytest.mark.parametrize("duration, code", [(4.0, 0), (8.0, 1)])  # apart at 4 s; collided by 8 s
def test_a_runs_verdicts_are_test_cases_with_the_margin_and_detail(tmp_path, duration, code):
    scenario = tmp_path / "s.toml"
    scenario.write_text(head_on_text(duration))
    xml = tmp_path / "verdicts.xml"
    assert main(["run", str(scenario), "--out", str(tmp_path / "r"), "--no-recording", "--junit", str(xml)]) == code
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    root = ET.parse(xml).getroot()
    suite = root.find("testsuite")
    assert suite.get("name") == "head_on"
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    verdict = summary["verdicts"]["no_collision"]
    case = cases["no_collision"]
    text = f"margin {float(verdict['margin']):+.6g} m: {verdict['summary']}"
    if verdict["passed"]:
        assert case.find("failure") is None and case.find("system-out").text == text
    else:
        assert case.find("failure").get("message") == text and float(verdict["margin"]) < 0
    assert "bounded" not in cases  # an open loop claims no bound: not a test case (summary.json: not_claimed)
    assert int(suite.get("failures")) == (0 if summary["passed"] else 1) and int(suite.get("tests")) == 1


def test_an_inconclusive_runs_unjudged_claims_are_skipped_cases(tmp_path):
    """paper_2014 for 2 s: its region_tracking and bounded are claims it cannot judge yet: skipped, with why; exit 3."""
    xml = tmp_path / "v.xml"
    assert main(["run", "paper_2014", "--duration", "2", "--out", str(tmp_path / "r"), "--no-recording", "--junit",
                 str(xml)]) == 3
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["status"] == "inconclusive" and summary["passed"] is False
    suite = ET.parse(xml).getroot().find("testsuite")
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    for name in ("region_tracking", "bounded"):
        assert cases[name].find("skipped").get("message") == summary["not_judged"][name]
    assert int(suite.get("skipped")) == 2 and int(suite.get("failures")) == 0


def test_junit_into_a_missing_folder_is_bad_input_before_the_run(tmp_path, capsys):
    assert main(["run", "turning", "--out", str(tmp_path / "r"), "--junit", str(tmp_path / "no" / "x.xml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: --junit") and not (tmp_path / "r").exists()
