"""Campaign files (harness/campaigns/campaign.py): validation with key paths, sampling that depends only on (seed, k), runs
that are complete scenarios checked by the scenario rules. (The Dask engine is the next step of issue 13.)"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from harness.campaigns import campaign
from harness.scenarios.scenario import ScenarioError, parse

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "campaigns" / "paper_monte_carlo.toml"


def _write(tmp_path, text: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_the_bundled_campaign_expands_into_complete_scenarios_and_refuses_what_breaks_the_rules():
    c = campaign.load(PAPER)
    runs = campaign.expand(c)
    assert len(runs) == 200 and len({r.id for r in runs}) == 200
    refused = [r for r in runs if r.refused]
    assert 0 < len(refused) < 50  # offsets of 0.3 m on links of 2.5 m (R = 3 m) break the graph now and then
    assert all("Assumption 2" in r.refused or "initial" in r.refused for r in refused)
    ok = next(r for r in runs if not r.refused)
    document = tomllib.loads(ok.text)
    scenario = parse(document)  # the text is a complete scenario
    assert scenario.duration == 60.0 and scenario.disturbance.kind == "constant"
    np.testing.assert_allclose(scenario.disturbance.params["force"], [ok.values[f"disturbance.force[{i}]"] for i in range(3)])
    assert 0.7 <= scenario.truth["linear_damping"] <= 1.3 and scenario.truth["mass"] == 1.0
    base = np.array(tomllib.loads((ROOT / "scenarios" / "paper_2014.toml").read_text())["fleet"]["initial_eta"])
    offsets = scenario.fleet.initial_eta - base
    assert np.all(np.abs(offsets) <= [0.3, 0.3, 0.2]) and len(np.unique(offsets[:, 0])) == 8  # every vessel its own


def test_run_k_depends_only_on_the_seed_and_k(tmp_path):
    text = PAPER.read_text()
    few = campaign.samples(campaign.load(_write(tmp_path, text.replace("runs = 200", "runs = 20"))))
    many = campaign.samples(campaign.load(PAPER))
    for a, b in zip(few, many[:20]):
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    other = campaign.samples(campaign.load(_write(tmp_path, text.replace("seed = 7", "seed = 8"))))
    assert not np.array_equal(other[0]["disturbance.force"], many[0]["disturbance.force"])


def test_sobol_grid_and_per_run_seeds(tmp_path):
    sobol = campaign.load(_write(tmp_path, 'scenario = "paper_2014"\nsampler = "sobol"\nruns = 64\nseed = 3\n'
                                 '[[vary]]\nkey = "truth.mass"\nlow = 0.8\nhigh = 1.2\n'
                                 '[[vary]]\nkey = "target.speed"\nvalues = [0.5, 1.0]\n'
                                 '[[vary]]\nkey = "seed"\nvalues = "per_run"\n'))
    rows = campaign.samples(sobol)
    mass = np.array([r["truth.mass"] for r in rows]).ravel()
    assert np.all((0.8 <= mass) & (mass <= 1.2)) and abs(mass.mean() - 1.0) < 0.01  # low discrepancy: an even spread
    assert {r["target.speed"] for r in rows} == {0.5, 1.0}
    seeds = [r["seed"] for r in rows]
    assert len(set(seeds)) == 64 and seeds == [r["seed"] for r in campaign.samples(sobol)]
    grid = campaign.load(_write(tmp_path, 'scenario = "paper_2014"\nsampler = "grid"\n'
                                '[[vary]]\nkey = "target.speed"\nvalues = [0.5, 1.0, 1.5]\n'
                                '[[vary]]\nkey = "truth.linear_damping"\nvalues = [0.8, 1.2]\n'))
    assert grid.runs == 6
    combos = [(r["target.speed"], r["truth.linear_damping"]) for r in campaign.samples(grid)]
    assert combos == [(s, d) for s in (0.5, 1.0, 1.5) for d in (0.8, 1.2)]


def test_a_sample_that_breaks_the_scenario_rules_is_refused_with_the_rule(tmp_path):
    c = campaign.load(_write(tmp_path, 'scenario = "paper_2014"\nruns = 5\n'
                             '[[vary]]\nkey = "fleet.initial_eta"\noffset = [3.0, 3.0, 0.0]\n'))
    runs = campaign.expand(c)
    assert any(r.refused and "fleet.initial_eta" in r.refused for r in runs)


@pytest.mark.parametrize("text, expected", [
    ('scenario = "paper_2014"\nruns = 3\nsamplr = "sobol"\n', "samplr: unknown key"),
    ('runs = 3\n', "scenario: required"),
    ('scenario = "no_such"\nruns = 3\n', "scenario: 'no_such' is neither"),
    ('scenario = "paper_2014"\nruns = 0\n', "runs: expected an integer >= 1"),
    ('scenario = "paper_2014"\nruns = 3\nsampler = "latin"\n', "sampler: expected one of"),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "controller.kind"\nvalues = ["a"]\n',
     "vary[0].key: controller.kind is not a numeric scenario field"),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "truth.mass"\nlow = 1.2\nhigh = 0.8\n', "vary[0].high: must be >= low"),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "truth.mass"\nlow = 0.8\n', "vary[0]: give exactly one of"),
    ('scenario = "paper_2014"\nsampler = "grid"\nruns = 3\n[[vary]]\nkey = "truth.mass"\nvalues = [1.0]\n',
     "runs: not used with sampler = grid"),
    ('scenario = "paper_2014"\nsampler = "grid"\n[[vary]]\nkey = "truth.mass"\nlow = 0.8\nhigh = 1.2\n',
     "vary[0]: a grid takes axes of values only"),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "fleet.initial_eta"\noffset = [1.0, 1.0]\n',
     "vary[0].offset: 2 numbers do not fit fleet.initial_eta"),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "target.speed"\nvalues = "per_run"\n',
     'vary[0].values: "per_run" is for key = "seed" only'),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "truth.mass"\nvalues = [1]\n[[vary]]\nkey = "truth.mass"\nvalues = [2]\n',
     "vary: truth.mass is varied more than once"),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "controller.params.rbf_per_axis"\nlow = 2\nhigh = 4\n',
     "vary[0]: controller.params.rbf_per_axis is an integer field: give values"),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "target.speed"\nvalues = [1.0, "fast"]\n',
     "vary[0].values: expected a list of numbers for target.speed"),
    ('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "disturbance.force"\nvalues = [[1.0, 0.0, 0.0], 2.0]\n',
     "vary[0].values: expected a list of numbers or of lists of numbers, all of one shape"),
    ('scenario = [\n', "not valid TOML"),
])
def test_a_bad_campaign_file_gets_one_line_per_problem_with_its_key_path(tmp_path, text, expected):
    with pytest.raises(ScenarioError) as info:
        campaign.load(_write(tmp_path, text))
    assert any(expected in p for p in info.value.problems), info.value.problems
    assert all("\n" not in p for p in info.value.problems)


def test_a_falsification_box_needs_no_runs_or_sampler(tmp_path):
    spec = campaign.load(_write(tmp_path, 'scenario = "paper_2014"\nsampler = "grid"\n[[vary]]\nkey = "truth.mass"\n'
                                          'low = 0.8\nhigh = 1.2\n'), search=True)
    assert spec.runs == 0 and campaign.dimensions(spec) == 1
    assert campaign.values_at(spec, [0.25])["truth.mass"] == pytest.approx(0.9, abs=1e-15)


def test_a_python_controller_without_a_path_gets_where_run_would_look(tmp_path):
    (tmp_path / "s.toml").write_text(bundled_text("turning").replace(
        'kind = "open_loop"', 'kind = "python"\nfactory = "laws:make"').replace("segments = ", "# segments = "))
    spec = campaign.load(_write(tmp_path, 'scenario = "s.toml"\nruns = 1\n'))
    document = campaign.run_document(spec, {})
    assert document["controller"]["path"] == [str(tmp_path.resolve()), str(Path.cwd().resolve())]


def bundled_text(name):
    from harness.resources import bundled_scenarios

    return bundled_scenarios()[name].read_text()


def test_varying_a_current_on_still_water_selects_a_constant_current(tmp_path):
    spec = campaign.load(_write(tmp_path, 'scenario = "paper_2014"\nsampler = "grid"\n[[vary]]\nkey = "current.speed"\n'
                                          'values = [0.0, 0.2]\n'))
    runs = campaign.expand(spec)
    assert [r.refused for r in runs] == [None, None]
    assert [tomllib.loads(r.text)["current"] for r in runs] == [{"kind": "constant", "speed": 0.0},
                                                                 {"kind": "constant", "speed": 0.2}]
