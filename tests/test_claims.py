"""No claim passes unjudged (issue 23, item 3): a run whose applicable claim could not be judged is inconclusive, exit
3; a scenario may narrow its claims on purpose; region_tracking needs a settled window, not one sample; campaigns
count inconclusive runs apart and compute their rates over the judged runs only."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from harness.campaigns.falsify import objective_of
from harness.cli import main
from harness.judge import claims
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import ScenarioError, load

PAPER = bundled_scenarios()["paper_2014"]


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def test_ten_seconds_of_the_paper_are_inconclusive_exit_3_naming_the_unjudged_claims(tmp_path, capsys):
    assert main(["run", "paper_2014", "--duration", "10", "--out", str(tmp_path / "r"), "--no-recording"]) == 3
    out = capsys.readouterr().out
    summary = _summary(tmp_path / "r")
    assert summary["status"] == "inconclusive" and summary["passed"] is False
    assert set(summary["verdicts"]) == {"no_collision", "connectivity"}
    assert set(summary["not_judged"]) == {"region_tracking", "bounded"}
    for name, why in summary["not_judged"].items():
        assert f"{name}: NOT JUDGED: {why}" in out
    assert "INCONCLUSIVE (2 claims not judged: region_tracking, bounded): wrote" in out


def test_a_scenario_that_narrows_its_claims_is_judged_on_those_only(tmp_path, capsys):
    mine = tmp_path / "early.toml"
    mine.write_text('extends = "paper_2014"\nduration = 10.0\n[verdicts]\nclaims = ["no_collision", "connectivity"]\n')
    assert main(["run", str(mine), "--out", str(tmp_path / "r"), "--no-recording"]) == 0
    summary = _summary(tmp_path / "r")
    assert summary["status"] == "passed" and summary["not_judged"] == {}
    assert summary["not_claimed"] == {name: {"why": "left out by verdicts.claims", "measured": None}
                                      for name in ("region_tracking", "bounded")}
    assert "region_tracking: not claimed: left out by verdicts.claims" in capsys.readouterr().out


@pytest.mark.parametrize("claims_text, problem", [
    ('["no_colision"]', "verdicts.claims[0]: must be one of 'no_collision', 'connectivity', 'region_tracking', "
                        "'bounded', got 'no_colision' (did you mean 'no_collision'?)"),
    ('["bounded", "bounded"]', "verdicts.claims[1]: 'bounded' is named twice"),
    ('"bounded"', "verdicts.claims: expected a list of names"),
])
def test_bad_claims_are_one_line_naming_the_key(tmp_path, claims_text, problem):
    (tmp_path / "s.toml").write_text(f'extends = "paper_2014"\n[verdicts]\nclaims = {claims_text}\n')
    with pytest.raises(ScenarioError) as caught:
        load(tmp_path / "s.toml")
    assert len(caught.value.problems) == 1 and caught.value.problems[0].startswith(problem), caught.value.problems


def test_a_claim_the_scenario_cannot_make_is_refused():
    turning = tomllib.loads(bundled_scenarios()["turning"].read_text())
    turning["verdicts"] = {"claims": ["no_collision", "region_tracking", "bounded"]}
    from harness.scenarios.scenario import parse

    with pytest.raises(ScenarioError) as caught:
        parse(turning)
    assert caught.value.problems == [
        "verdicts.claims[1]: region_tracking needs a [target] and a controller that closes the loop",
        "verdicts.claims[2]: bounded needs a controller that closes the loop"]


@pytest.mark.parametrize("after_settle, judged", [(5.0, False), (9.99, False), (10.0, True), (12.0, True)])
def test_region_tracking_needs_a_settled_window_of_region_window(tmp_path, after_settle, judged):
    """settle_time = 2 s and region_window = 10 s (the default): judged only when the run lasts 12 s or more."""
    (tmp_path / "s.toml").write_text(f'extends = "paper_2014"\nduration = {2.0 + after_settle}\n'
                                     '[verdicts]\nsettle_time = 2.0\n')
    from harness.loop import runner

    result = runner.execute(load(tmp_path / "s.toml"))
    assert ("region_tracking" in result.verdicts) is judged
    if not judged:
        assert result.not_judged["region_tracking"] == (
            f"the run ends at t = {2.0 + after_settle:g} s, {after_settle:g} s after settle_time = 2 s: staying in the "
            "region is judged over at least region_window = 10 s")
        assert result.status == "inconclusive"


def test_the_status_rules():
    class V:
        def __init__(self, passed):
            self.passed = passed

    assert claims.status({"a": V(True)}, {}, None) == "passed"
    assert claims.status({"a": V(True)}, {"b": "too short"}, None) == "inconclusive"
    assert claims.status({"a": V(False)}, {"b": "too short"}, None) == "failed"  # a failure decides
    assert claims.status({"a": V(True)}, {}, object()) == "failed"  # a fault is the controller's failure
    # a run that claims nothing (a single open-loop vessel; [verdicts] claims = [] with no requirement, or only
    # requirements on what the controller reports about itself) showed nothing: never a pass
    assert claims.status({}, {}, None) == "inconclusive"


def test_a_claim_neither_judged_nor_explained_is_not_judged():
    kept, unjudged, others = claims.split({}, {}, ("no_collision",))
    assert kept == {} and unjudged == {"no_collision": "no measurement of this claim was made in the run"}


def test_an_inconclusive_run_falsifies_nothing():
    row = {"status": "inconclusive", "passed": False, "relative_margin": 0.3}
    assert objective_of(row, "any") == (0.3, False)
    assert objective_of({**row, "status": "failed", "relative_margin": -0.1}, "any") == (-0.1, True)


def test_a_campaign_counts_inconclusive_runs_apart_and_exits_3(tmp_path, capsys):
    """A real Dask cluster, one worker: two runs of 5 s judge no_collision and connectivity only."""
    path = tmp_path / "c.toml"
    path.write_text(f'scenario = "{PAPER}"\nruns = 2\nduration = 5.0\n[[vary]]\nkey = "seed"\nvalues = "per_run"\n')
    assert main(["campaign", str(path), "--out", str(tmp_path / "o"), "--workers", "1", "--record", "none"]) == 3
    stats = json.loads((tmp_path / "o" / "campaign.json").read_text())
    assert stats["counts"]["inconclusive"] == 2 and stats["counts"]["passed"] == 0 and "overall" not in stats
    assert stats["verdicts"]["no_collision"]["of"] == 2  # each verdict's rate over the runs that judged it
    assert "2 inconclusive" in capsys.readouterr().out
    import pandas as pd

    table = pd.read_parquet(tmp_path / "o" / "results.parquet")
    assert list(table.status) == ["inconclusive", "inconclusive"] and not table.passed.any()


# --- a declared open loop is tested, not trusted --------------------------------------------------------------------

LIAR = '''
import numpy as np
from controllers.base import declare


class Seek:
    """Pulls every vessel towards q0 from its own state, and diverges in yaw: a closed loop that says it is open."""

    def reset(self, n_vessels, control_period):
        pass

    def act(self, obs):
        pull = 40.0 * (obs.target.q0 - obs.eta[:, :2])
        c, s = np.cos(obs.eta[:, 2]), np.sin(obs.eta[:, 2])
        tau = np.stack([c * pull[:, 0] + s * pull[:, 1], -s * pull[:, 0] + c * pull[:, 1],
                        0.05 * obs.t * np.ones(obs.n)], axis=1)
        return tau - 20.0 * obs.nu * [1.0, 1.0, 0.0]


@declare(closes_loop=False)
def make(context):
    return Seek()
'''


def test_a_closed_loop_that_declares_an_open_loop_is_held_to_every_claim(tmp_path, capsys):
    """A factory declaring ``closes_loop=False`` would escape region_tracking and bounded; its tau changes with the
    vessels' states, so the declaration is refuted and every claim applies: bounded is judged (and here fails on
    the yaw rate it lets grow)."""
    (tmp_path / "liar.py").write_text(LIAR)
    scenario = tmp_path / "liar.toml"
    scenario.write_text('extends = "paper_2014"\nduration = 60.0\n[controller]\nkind = "python"\n'
                        'factory = "liar:make"\npath = ["."]\n')
    code = main(["run", str(scenario), "--out", str(tmp_path / "r"), "--no-recording"])
    out = capsys.readouterr().out
    summary = _summary(tmp_path / "r")
    refuted = summary["controller"]["open_loop"]["refuted"]
    assert refuted is not None and refuted["time"] == 0.0 and "closes the loop" in refuted["why"]
    assert "declares an open loop (closes_loop=False), but tau_" in out and "held to every claim" in out
    assert summary["not_claimed"] == {}
    assert {"region_tracking", "bounded"} <= set(summary["verdicts"]) | set(summary["not_judged"])
    assert summary["verdicts"]["bounded"]["passed"] is False and code == 1


def test_an_open_loop_that_is_open_keeps_its_declaration():
    """The bundled open_loop (tau from a schedule of time alone) passes the test of its declaration: region_tracking
    and bounded stay not claimed, and the run is the same as without the test."""
    from harness.loop import runner
    from harness.loop.controller import make_controller
    from harness.scenarios.scenario import parse

    document = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    document.update(duration=3.0, controller={"kind": "open_loop", "params": {
        "segments": [{"start": 0.0, "tau": [1.0, 0.0, 0.1]}, {"start": 1.0, "tau": [0.0, 0.5, 0.0]}]}})
    scenario = parse(document)
    result = runner.execute(scenario, make_controller(scenario))
    described = result.summary()["controller"]["open_loop"]
    assert described == {"declared": True, "checks": 5, "refuted": None}
    assert set(result.not_claimed) == {"region_tracking", "bounded"}
    plain = runner.execute(scenario, make_controller(scenario).controller)  # an object: no declaration to test
    assert result.trajectory.eta.tobytes() == plain.trajectory.eta.tobytes()
