"""Requirements everywhere a claim goes (issue 24, item 5): a campaign's column and pass rate, a JUnit case, the
falsifier's objective, the recording's series, and a blueprint built from what the run has."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from rerun.chunk import RrdReader

from harness.loop import runner
from harness.outputs.recording import Recorder
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import parse

ROOT = bundled_scenarios()["paper_2014"].parents[1]
PD = ROOT / "examples" / "pd_formation"


def _cli(*args, cwd: Path, timeout: float = 300):
    """The command in a fresh process, bounded."""
    return subprocess.run([sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True, cwd=cwd,
                          env=dict(os.environ, MUJOCO_GL="egl"), timeout=timeout)


def _pd_scenario(tmp_path: Path, duration: float = 8.0) -> Path:
    """pd_formation (the example plugin, imported from its source folder), with thrust limits and two requirements."""
    path = tmp_path / "pd.toml"
    path.write_text(f'''extends = "{PD / "pd_formation.toml"}"
duration = {duration}

[fleet]
thrust_limits = [40.0, 40.0, 10.0]

[controller]
kind = "python"
factory = "pd_formation:make"
path = ["{PD / "src"}"]

[[requirements]]
name = "keeps_apart"
formula = "always (min_distance >= 1.3)"

[[requirements]]
name = "thrust_headroom"
formula = "always (max_thrust_use <= 0.8)"
''')
    return path


@pytest.mark.slow
def test_a_campaigns_requirements_get_a_column_and_a_rate_and_a_junit_case(tmp_path):
    scenario = _pd_scenario(tmp_path, duration=4.0)
    (tmp_path / "c.toml").write_text(f'''name = "pd_small"
scenario = "{scenario.name}"
sampler = "monte_carlo"
runs = 3
seed = 1

[[requirements]]
name = "quick_apart"
formula = "always[0:2] (min_distance >= 1.35)"

[[vary]]
key = "controller.params.repulsion"
low = 0.5
high = 1.5
''')
    proc = _cli("campaign", "c.toml", "--out", "out", "--workers", "2", "--junit", "out/junit.xml", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stdout + proc.stderr
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert len(rows) == 3
    for row in rows:  # the scenario's two, and the campaign's own, each a margin and a pass
        for name in ("keeps_apart", "thrust_headroom", "quick_apart"):
            assert isinstance(row[f"{name}.margin"], float) and row[f"{name}.passed"] == (row[f"{name}.margin"] > 0)
    stats = json.loads((tmp_path / "out" / "campaign.json").read_text())
    text = json.dumps(stats)
    for name in ("keeps_apart", "thrust_headroom", "quick_apart"):
        assert f'"{name}"' in text, name  # a pass rate per requirement
    junit = (tmp_path / "out" / "junit.xml").read_text()
    assert 'name="quick_apart"' in junit and 'name="thrust_headroom"' in junit
    # the recorded runs keep their signals, and `judge` re-scores them with a new requirement, simulating nothing
    kept = sorted((tmp_path / "out" / "runs").glob("*/signals.npz"))
    assert kept, "no recorded run kept signals.npz"
    (tmp_path / "new.toml").write_text('[[requirements]]\nname = "apart_15"\nformula = "always (min_distance >= 1.5)"\n')
    judged = _cli("judge", "out", "--requirements", "new.toml", cwd=tmp_path)
    assert judged.returncode in (0, 1, 3), judged.stdout + judged.stderr
    table = pq.read_table(tmp_path / "out" / "judged.parquet").to_pylist()
    assert {row["run_id"] for row in table} == {p.parent.name for p in kept}
    assert all(isinstance(row["apart_15.margin"], float) for row in table)


def test_a_shorter_duration_than_a_requirement_needs_is_one_line(tmp_path, capsys):
    from harness.cli import main

    scenario = _pd_scenario(tmp_path, duration=8.0)
    with open(scenario, "a") as f:
        f.write('\n[[requirements]]\nname = "late"\nformula = "eventually[0:6] (min_distance >= 2)"\n')
    assert main(["run", str(scenario), "--duration", "4", "--out", str(tmp_path / "r"), "--no-recording"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --duration: requirements[2].formula: its time bounds look 6 s ahead of t = "
                   "0, past the run's duration of 4 s"], err
    assert not (tmp_path / "r").exists()


def test_a_campaigns_bad_requirement_is_one_line_before_any_run(tmp_path):
    scenario = _pd_scenario(tmp_path)
    (tmp_path / "c.toml").write_text(f'''name = "bad"
scenario = "{scenario.name}"
runs = 2
duration = 4.0

[[requirements]]
name = "late"
formula = "eventually[0:9] (min_distance >= 2)"

[[requirements]]
name = "keeps_apart"
formula = "always (x_7 >= 0)"

[[vary]]
key = "controller.params.kp"
low = 0.3
high = 0.5
''')
    proc = _cli("campaign", "c.toml", "--out", "out", "--workers", "1", cwd=tmp_path)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert any("requirements[0].formula: its time bounds look 9 s ahead" in line for line in lines), lines
    assert any("requirements[1].name: 'keeps_apart' is a requirement of the scenario" in line for line in lines)
    assert any("requirements[1].formula: 'x_7': vessel 7 of 6" in line for line in lines), lines
    assert not (tmp_path / "out" / "results.parquet").exists()


@pytest.mark.slow
def test_falsify_takes_a_requirement_as_its_objective_and_replays_the_counterexample(tmp_path):
    scenario = _pd_scenario(tmp_path, duration=4.0)
    (tmp_path / "f.toml").write_text(f'''name = "apart"
scenario = "{scenario.name}"

[[vary]]
key = "controller.params.repulsion"
low = 0.05
high = 2.0
''')
    # --no-shrink: shrinking is tested in tests/test_falsify.py and tests/test_shrink.py; here it would add 40 runs
    proc = _cli("falsify", "f.toml", "--objective", "keeps_apart", "--optimizer", "random", "--budget", "4",
                "--workers", "2", "--no-shrink", "--out", "out", cwd=tmp_path)
    out = proc.stdout + proc.stderr
    table = pq.read_table(tmp_path / "out" / "evaluations.parquet").to_pylist()
    for row in table:  # the objective is the requirement's robustness, as its column has it
        assert row["objective"] == row["keeps_apart.margin"] and row["falsified"] == (not row["keeps_apart.passed"])
    result = json.loads((tmp_path / "out" / "falsification.json").read_text())
    if result["falsified"]:
        assert proc.returncode == 1, out
        assert result["replayed"]["equal"], out
    else:
        assert proc.returncode == 0, out
    bad = _cli("falsify", "f.toml", "--objective", "nothing_such", "--out", "out2", cwd=tmp_path)
    assert bad.returncode == 2 and "--objective: expected one of" in bad.stderr and "keeps_apart" in bad.stderr


def _entities(path: Path) -> set[str]:
    return {str(chunk.entity_path) for chunk in RrdReader(path).stream().to_chunks()}


def _blueprint_views(path: Path) -> str:
    """The text of the blueprint chunks (their view names and origins)."""
    reader = RrdReader(path)
    return " ".join(str(chunk.to_record_batch()) for chunk in reader.stream().to_chunks()
                    if "blueprint" in str(chunk.entity_path).lower()) or ""


def test_the_recording_has_each_requirements_robustness_and_only_the_panels_the_run_has(tmp_path):
    from harness.scenarios.scenario import read_document

    doc, _ = read_document(_pd_scenario(tmp_path))
    scenario = parse(doc, source=str(tmp_path / "pd.toml"))
    path = tmp_path / "recording.rrd"
    result = runner.execute(scenario, recorder=Recorder(path))
    entities = _entities(path)
    assert {"/requirements/keeps_apart", "/requirements/thrust_headroom"} <= entities
    # the series is RTAMT's robustness at every control step; its first value is the verdict's margin
    from harness.judge.requirements import judge_requirements

    series: dict = {}
    judge_requirements(scenario, result.signals, series=series)
    t, rho = series["keeps_apart"]
    assert rho[0] == result.verdicts["keeps_apart"].margin and len(t) == len(result.signals.t)
    # pd_formation offers no diagnostics and drives no thrusters: no empty panels for them
    from harness.outputs.recording import views

    recorder = Recorder(None)
    recorder.rows = [{"diagnostics": {}, "actuators": None}]
    recorder.robustness = series
    assert recorder._has() == {"requirements"}
    names = lambda has: [name for group in views(has) for name, _ in group]  # noqa: E731
    full, lean = names(None), names(recorder._has())
    assert any("P_i0" in n for n in full) and any("thrusters" in n for n in full)
    assert lean == ["verdict margins (the judge)", "requirements: robustness over time (STL)", "tau"]
    assert not any("/controller" in e or "/thrusters" in e for e in entities)


def test_the_worked_example_of_the_docs_gives_the_margins_the_page_shows():
    """docs/your-controller.md's worked example: docs/examples/pd_requirements.toml as the page quotes it (the
    plugin imported from its source folder, as it is not installed before the tests)."""
    from harness.scenarios.scenario import read_document

    doc, _ = read_document(ROOT / "docs" / "examples" / "pd_requirements.toml")
    doc["controller"] = {**doc["controller"], "kind": "python", "factory": "pd_formation:make",
                         "path": [str(PD / "src")]}
    result = runner.execute(parse(doc, source=str(ROOT / "docs" / "examples" / "pd_requirements.toml")))
    page = (ROOT / "docs" / "your-controller.md").read_text()
    for name in ("keeps_apart", "gathers", "thrust_headroom"):
        v = result.verdicts[name]
        assert v.passed, name
        shown = f"{v.margin:+.3f}"
        assert f"{name}" in page and shown in page, (name, shown)
