"""Falsification (harness/campaigns/falsify.py, `cybership-harness falsify`): the search on a synthetic problem whose failing
region is known, determinism under a seed, the counterexample replayed in a fresh process, and bad input."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.stats import binomtest

from harness.campaigns import falsify
from harness.cli import main
from tests.reference import head_on_text

ROOT = Path(__file__).resolve().parents[1]
CENTRE, RADIUS = np.array([0.85, 0.8]), 0.06  # the failing disc, inside the unit square
AREA = math.pi * RADIUS**2


def disc(points, first, generation):
    """A cheap synthetic problem: the objective is the distance to the disc (negative inside: falsified)."""
    out = []
    for i, u in enumerate(points):
        value = float(np.linalg.norm(np.asarray(u) - CENTRE) - RADIUS)
        out.append(falsify.Evaluation(first + i, generation, np.asarray(u), value, value < 0))
    return out


def test_cmaes_finds_the_known_failing_region_within_budget_every_time():
    sims = []
    for seed in range(10):
        done = falsify.search(disc, 2, budget=150, optimizer="cmaes", seed=seed)
        first = next(e for e in done if e.falsified)  # StopIteration: not found within the budget
        assert np.linalg.norm(first.u - CENTRE) < RADIUS
        sims.append(first.index + 1)
    assert np.median(sims) < 0.5 / AREA  # well under random's median, ln 2 / AREA = 61
    assert all(0.0 <= e.u.min() and e.u.max() <= 1.0 for e in done)  # CMA-ES kept to the box


def test_random_falsifies_at_the_rate_of_the_regions_measure():
    done = falsify.search(disc, 2, budget=4000, optimizer="random", seed=3, minimise=True)
    assert len(done) == 4000
    k = sum(e.falsified for e in done)
    assert binomtest(k, len(done), AREA).pvalue > 0.01, (k, AREA * len(done))


def test_the_same_seed_gives_the_same_search_evaluation_for_evaluation():
    for optimizer in ("cmaes", "random"):
        a = falsify.search(disc, 2, budget=40, optimizer=optimizer, seed=5, minimise=True)
        b = falsify.search(disc, 2, budget=40, optimizer=optimizer, seed=5, minimise=True)
        c = falsify.search(disc, 2, budget=40, optimizer=optimizer, seed=6, minimise=True)
        assert [e.u.tolist() for e in a] == [e.u.tolist() for e in b]
        assert [e.u.tolist() for e in a] != [e.u.tolist() for e in c]
        assert [e.generation for e in a] == [e.generation for e in b]


def test_a_search_stops_after_the_generation_that_falsified_unless_minimising():
    done = falsify.search(disc, 2, budget=400, optimizer="random", seed=1)
    first = next(e for e in done if e.falsified)
    assert done[-1].generation == first.generation and len(done) < 400
    assert len(done) % falsify.population(2) == 0  # whole batches



PROBLEM = """name = "head_on_search"
scenario = "head_on.toml"
duration = 6.0

[[vary]]
key = "fleet.initial_eta"
offset = [1.0, 0.3, 0.0]
"""


@pytest.fixture(scope="module")
def found(tmp_path_factory):
    folder = tmp_path_factory.mktemp("falsify")
    (folder / "head_on.toml").write_text(head_on_text(6.0))
    (folder / "problem.toml").write_text(PROBLEM)
    out = folder / "out"
    code = main(["falsify", str(folder / "problem.toml"), "--out", str(out), "--budget", "60", "--seed", "2",
                 "--workers", "2"])
    return folder, out, code


@pytest.mark.slow  # falsify on a local Dask cluster
def test_a_counterexample_is_written_shrunk_replayed_and_reported(found, tmp_path):
    folder, out, code = found
    assert code == 1
    result = json.loads((out / "falsification.json").read_text())
    assert result["falsified"] and result["replayed"]["equal"] and result["optimizer"]["name"] == "portfolio"
    assert result["free_dimensions"] == [0, 1, 3, 4]  # the headings' offsets are of zero width: not searched
    table = pq.read_table(out / "evaluations.parquet").to_pylist()
    assert [r["evaluation"] for r in table] == list(range(len(table))) == list(range(result["simulations_run"]))
    first = next(r for r in table if r["falsified"])
    assert result["simulations"] == first["evaluation"] + 1 and not first["passed"]
    assert first["objective"] == pytest.approx(first["no_collision.margin"] / 1.255, abs=1e-12)  # margin / L
    # shrunk: the counterexample handed over is the one nearest the nominal scenario (no offsets) that still fails
    shrink = result["shrink"]
    assert shrink["complete"] and not shrink["nominal_fails"] and shrink["tolerance"] == 0.001
    rows = pq.read_table(out / "shrink.parquet").to_pylist()
    assert len(rows) == shrink["simulations"] and {r["generation"] for r in rows} == {-1}
    shrunk = next(r for r in rows if r["run_id"] == result["counterexample"]["run_id"])
    assert shrunk["falsified"] and not shrunk["passed"]
    gap = lambda r: r["fleet.initial_eta[1][0]"] - r["fleet.initial_eta[0][0]"]  # noqa: E731
    assert gap(first) <= gap(shrunk) < 4.0  # nearer the nominal 4 m than the search's, and still meeting in 6 s
    for change in shrink["changes"]:  # within the tolerance of the boundary: 0.001 of the axis's range (2 x offset)
        width = 2 * (1.0 if change["key"].endswith("[0]") else 0.3)
        assert abs(change["value"] - change["passes_at"]) <= 0.001 * width + 1e-12
        assert abs(change["passes_at"] - change["nominal"]) < abs(change["value"] - change["nominal"])
    passed = [r for r in rows if r["passed"]]  # every bracket's passing end was run and passed
    assert all(any(r[c["key"]] == c["passes_at"] for r in passed) for c in shrink["changes"])
    assert "nothing else changed" in shrink["text"] and (out / "found.toml").exists()
    # replayed here too, as a new user would: the same failing verdict and margin, bit for bit
    again = tmp_path / "again"
    proc = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(out / "counterexample.toml"), "--out",
                           str(again), "--no-recording"], capture_output=True, text=True,
                          env=dict(os.environ, MUJOCO_GL="egl"), timeout=300)
    assert proc.returncode == 1, proc.stderr
    verdict = json.loads((again / "summary.json").read_text())["verdicts"]["no_collision"]
    assert not verdict["passed"] and verdict["margin"] == shrunk["no_collision.margin"]
    assert (out / "counterexample" / "recording.rrd").exists()
    with open(out / "arch.csv", newline="") as f:
        arch = list(csv.DictReader(f))
    assert list(arch[0]) == ["system", "property", "instance", "input", "parameters", "falsified", "simulations",
                             "time", "robustness"]
    assert arch[0]["falsified"] == "yes" and int(arch[0]["simulations"]) == result["simulations"]
    # arch.csv describes the counterexample handed over (the shrunk one), the simulations are the search's
    assert float(arch[0]["robustness"]) == shrunk["objective"] and arch[0]["parameters"].startswith("[")


@pytest.mark.slow  # falsify on a local Dask cluster
def test_the_same_file_and_seed_give_the_same_evaluations(found):
    folder, out, _ = found
    again = folder / "again"
    assert main(["falsify", str(folder / "problem.toml"), "--out", str(again), "--budget", "60", "--seed", "2",
                 "--workers", "2"]) == 1
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(pq.read_table(again / "evaluations.parquet").to_pylist()) == strip(
        pq.read_table(out / "evaluations.parquet").to_pylist())


@pytest.mark.slow  # falsify on a local Dask cluster
def test_bad_input_is_one_line_with_exit_2(found, tmp_path, capsys):
    folder, out, _ = found
    problem = folder / "problem.toml"
    discrete = tmp_path / "discrete.toml"
    discrete.write_text(PROBLEM.replace('scenario = "head_on.toml"', f'scenario = "{folder / "head_on.toml"}"')
                        + '\n[[vary]]\nkey = "physics.record_period"\nvalues = [0.1, 0.2]\n')
    cases = [
        (["falsify", str(discrete), "--out", str(tmp_path / "a")], "vary[1].values: falsify searches continuous"),
        (["falsify", str(problem), "--out", str(tmp_path / "b"), "--objective", "speed"], "--objective"),
        (["falsify", str(problem), "--out", str(tmp_path / "c"), "--budget", "0"], "--budget"),
        (["falsify", str(problem), "--out", str(out)], "holds an earlier falsification"),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


@pytest.mark.slow  # falsify on a local Dask cluster
def test_a_search_where_nothing_was_judged_is_not_a_pass(found, tmp_path, capsys):
    folder, _, _ = found
    problem = tmp_path / "p.toml"
    problem.write_text(PROBLEM.replace('scenario = "head_on.toml"', f'scenario = "{folder / "head_on.toml"}"'))
    # 6 s: region_tracking is never judged (no target), so --objective region_tracking has no evidence
    assert main(["falsify", str(problem), "--out", str(tmp_path / "o"), "--budget", "5", "--objective",
                 "region_tracking", "--optimizer", "random", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "no evaluation of 5 judged the objective region_tracking" in err and "Traceback" not in err
    assert json.loads((tmp_path / "o" / "falsification.json").read_text())["judged"] == 0


# --- exit codes that say what happened (issue 26 item 5) ------------------------------------------------------------


CALM = """name = "calm"
scenario = "calm.toml"
duration = 1.0

[[vary]]
key = "truth.mass"
low = 0.9
high = 1.1
"""


@pytest.mark.slow  # falsify on a local Dask cluster
def test_an_interrupted_search_with_nothing_found_is_no_answer(tmp_path, monkeypatch, capsys):
    """Ctrl-C after the first generation of a search that finds nothing: exit 3, not the 0 of a searched budget."""
    import contextlib

    from harness.loop import runner

    (tmp_path / "calm.toml").write_text('extends = "turning"\n')
    (tmp_path / "p.toml").write_text(CALM)

    @contextlib.contextmanager
    def at_once():
        yield lambda: True

    monkeypatch.setattr(runner, "sigint_flag", at_once)
    assert main(["falsify", str(tmp_path / "p.toml"), "--out", str(tmp_path / "o"), "--optimizer", "random",
                 "--budget", "40", "--workers", "1"]) == 3
    result = json.loads((tmp_path / "o" / "falsification.json").read_text())
    assert result["interrupted"] and not result["falsified"] and result["simulations_run"] < 40
    assert "interrupted after" in capsys.readouterr().err


@pytest.mark.slow  # the found fixture's search
def test_a_counterexample_that_does_not_replay_is_no_answer(found, tmp_path, monkeypatch, capsys):
    from harness.campaigns import falsify

    folder, _, _ = found
    monkeypatch.setattr(falsify, "_counterexample",
                        lambda out, best, objective: {"equal": False, "exit_code": 0, "why": ["margins differ"]})
    assert main(["falsify", str(folder / "problem.toml"), "--out", str(tmp_path / "o"), "--budget", "60", "--seed",
                 "2", "--workers", "2"]) == 3
    assert "the counterexample did not replay as found: margins differ" in capsys.readouterr().err


# --- objective sets and guides --------------------------------------------------------------------------------

ROW = {"status": "failed", "passed": False, "relative_margin": -0.5, "worst_verdict": "thrust_headroom",
       "fault": None, "no_collision.passed": True, "no_collision.margin": 0.6, "no_collision.relative_margin": 0.5,
       "keeps_apart.passed": True, "keeps_apart.margin": 0.28, "keeps_apart.relative_margin": 0.2,
       "thrust_headroom.passed": False, "thrust_headroom.margin": -0.49, "thrust_headroom.relative_margin": -0.5}


def test_an_objective_set_takes_the_smallest_relative_margin_and_a_guide_falsifies_nothing():
    # one member: its margin in its unit; it falsifies when it failed
    assert falsify.objective_of(ROW, "keeps_apart") == (0.28, False)
    assert falsify.objective_of(ROW, "thrust_headroom") == (-0.49, True)
    # a set: the smallest relative margin (margin / scale) over its members; any member failing falsifies
    assert falsify.objective_of(ROW, "no_collision,keeps_apart") == (0.2, False)
    assert falsify.objective_of(ROW, "keeps_apart,thrust_headroom") == (-0.5, True)
    # any, with thrust_headroom a guide: the guide's failure is not the run's, and its margin is not the objective
    assert falsify.objective_of(ROW, "any") == (-0.5, True)
    assert falsify.objective_of(ROW, "any", guides=("thrust_headroom",)) == (0.2, False)
    assert falsify.signals_of(ROW, "any", ("thrust_headroom",)) == {"thrust_headroom": -0.5}
    assert falsify.signals_of(ROW, "keeps_apart,no_collision", ("thrust_headroom",)) == {
        "keeps_apart": 0.2, "no_collision": 0.5, "thrust_headroom": -0.5}
    assert falsify._deciding_verdict(ROW, "any", ("thrust_headroom",)) == "keeps_apart"
    faulted = {**ROW, "status": "fault", "fault": "diverged"}
    assert falsify.objective_of(faulted, "any", guides=("thrust_headroom",)) == (0.2, True)  # a fault falsifies


def test_bad_objectives_and_guides_are_one_line_with_exit_2(tmp_path, capsys):
    (tmp_path / "head_on.toml").write_text(head_on_text(6.0))
    requirement = '\n[[requirements]]\nname = "apart"\nformula = "always (min_distance >= 1.0)"\n'
    (tmp_path / "p.toml").write_text(PROBLEM + requirement)
    (tmp_path / "g.toml").write_text('guides = ["apartt"]\n' + PROBLEM + requirement)
    cases = [
        (["--objective", "any,speed"], "--objective: expected one of any, no_collision, connectivity, region_tracking,"
         " bounded, apart (or several, separated by commas), got 'speed'"),
        (["--guide", "apat"], "--guide: 'apat' is not a requirement of the campaign or its scenario (did you mean "
         "'apart'?) (apart)"),
        (["--guide", "apart", "--objective", "any,apart"], "--guide: 'apart' is in --objective too"),
        (["--optimizer", "cmae"], "--optimizer: no optimizer named 'cmae' is registered (did you mean 'cmaes'?)"),
        (["--shrink-tolerance", "0.7"], "--shrink-tolerance: expected a fraction"),
    ]
    for i, (options, message) in enumerate(cases):
        assert main(["falsify", str(tmp_path / "p.toml"), "--out", str(tmp_path / f"o{i}"), *options]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err and "Traceback" not in err, err
        assert not (tmp_path / f"o{i}").exists()
    assert main(["falsify", str(tmp_path / "g.toml"), "--out", str(tmp_path / "g")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "guides[0]: 'apartt' is not a requirement of the campaign or its scenario (did " \
        "you mean 'apart'?)" in err, err


def test_the_nominal_point_and_the_change_in_words(tmp_path):
    from harness.campaigns import campaign

    spec = campaign.load(ROOT / "campaigns" / "falsify" / "damping_holds.toml", search=True)
    u, said = campaign.nominal_point(spec)
    # damping factors 1.0 in [0.7, 1.5]: (1.0 - 0.7) / 0.8 = 0.375; the force's box (no disturbance): its centre
    assert u.tolist() == pytest.approx([0.375, 0.375, 0.5, 0.5, 0.5], abs=1e-15)
    assert said[0] == "truth.linear_damping: the scenario's value" and said[2] == "disturbance.force: the box's centre"
    assert falsify._unit("disturbance.force[0]") == "N" and falsify._unit("disturbance.force[2]") == "N m"
    assert falsify._unit("truth.linear_damping") == ""
    report = {"nominal_fails": False, "changes": [
        {"key": "disturbance.force[0]", "nominal": 0.0, "value": -1.4296875, "passes_at": -1.4267578, "unit": "N"},
        {"key": "truth.linear_damping", "nominal": 1.0, "value": 1.3, "passes_at": None, "unit": ""}]}
    assert falsify._change_text(report) == (
        "disturbance.force[0] = -1.42969 N (nominal 0; passes at -1.42676), truth.linear_damping = 1.3 (nominal 1; "
        "no passing value of this axis seen), nothing else changed")


def test_a_box_of_zero_width_is_refused(tmp_path, capsys):
    (tmp_path / "head_on.toml").write_text(head_on_text(6.0))
    (tmp_path / "p.toml").write_text(PROBLEM.replace("offset = [1.0, 0.3, 0.0]", "offset = [0.0, 0.0, 0.0]"))
    assert main(["falsify", str(tmp_path / "p.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "vary: every element of the box has zero width" in err, err
