"""The conformance check of the information structure catches a controller that reads a non-neighbour, passes the
bundled ones, and changes nothing else of the run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import tomllib

import numpy as np
import pytest

from harness.loop import runner
from harness.loop.conformance import DEFAULT_STEPS, InformationStructureCheck
from harness.loop.controller import make_controller
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import load, parse

PAPER = load(bundled_scenarios()["paper_2014"]).with_duration(3.0)


class Honest:
    """A PD pull towards q0 plus a push from each listed neighbour: only what the observation lists."""

    def reset(self, n_vessels, control_period):
        pass

    def act(self, obs):
        tau = np.zeros((obs.n, 3))
        tau[:, :2] = 5.0 * (obs.target.q0 - obs.eta[:, :2]) - 10.0 * obs.nu[:, :2]
        d = obs.eta[obs.edge_i, :2] - obs.edge_eta[:, :2]
        np.add.at(tau[:, :2], obs.edge_i, 2.0 * d)
        return tau


class Cheat(Honest):
    """The same, plus a pull of vessel i towards vessel (i + 4) mod N, read from the full eta: not decentralised."""

    def act(self, obs):
        tau = super().act(obs)
        other = (np.arange(obs.n) + 4) % obs.n
        tau[:, :2] += 1e-3 * (obs.eta[other, :2] - obs.eta[:, :2])
        return tau


class Locked(Honest):
    """Holds a lock, which cannot be deep-copied."""

    def __init__(self):
        self.lock = threading.Lock()


def _run(controller, check=DEFAULT_STEPS, scenario=PAPER):
    return runner.execute(scenario, controller, check_information_structure=check)


def test_a_controller_reading_a_non_neighbour_fails_and_is_named():
    result = _run(Cheat(), check=31)  # every 0.1 s over 3 s: the checked steps are recorded samples
    v = result.verdicts["information_structure"]
    assert not v.passed and not result.passed and v.margin == -v.detail["violations"] < 0
    first = v.detail["first_violation"]
    i, j, t = first["vessel"] - 1, first["non_neighbour"] - 1, first["time"]
    assert j == (i + 4) % 8 and first["non_neighbours"] == [j + 1]
    # independently of the harness's neighbour code: j was no link of i (more than R apart at t = 0, eq. (5)) and
    # not within the danger radius r of i at that time (Definition 2)
    k = int(round(t / 0.1))
    assert result.trajectory.t[k] == pytest.approx(t)
    q0, q = PAPER.fleet.initial_eta[:, :2], result.trajectory.eta[k, :, :2]
    assert np.linalg.norm(q0[i] - q0[j]) > PAPER.fleet.communication_radius
    assert np.linalg.norm(q[i] - q[j]) > PAPER.fleet.danger_radius
    assert f"vessel {i + 1} at t = {t:.2f} s: tau_{i + 1} changed when non-neighbour {j + 1} changed" in v.summary


def test_an_honest_controller_passes():
    v = _run(Honest()).verdicts["information_structure"]
    assert v.passed and v.margin == v.detail["checks"] > 0 and v.detail["violations"] == 0
    assert len(v.detail["checked_times"]) == DEFAULT_STEPS


@pytest.mark.parametrize("name", ["paper_2014", "turning", "zigzag_gauss_markov"])
def test_the_bundled_controllers_pass(name):
    scenario = load(bundled_scenarios()[name]).with_duration(2.0)
    result = _run(None, scenario=scenario)
    v = result.verdicts["information_structure"]
    assert v.passed, v.summary
    assert v.detail["checks"] > 0


def test_backstepping_passes():
    document = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    document["controller"] = {"kind": "backstepping"}
    document["duration"] = 2.0
    scenario = parse(document)
    result = _run(make_controller(scenario), scenario=scenario)
    assert result.controller["kind"] == "backstepping"
    assert result.verdicts["information_structure"].passed


def test_the_check_changes_nothing_else_of_the_run():
    plain = runner.execute(PAPER, make_controller(PAPER))
    checked = _run(make_controller(PAPER))
    assert checked.verdicts["information_structure"].passed
    for key, value in plain.trajectory.arrays().items():
        np.testing.assert_array_equal(checked.trajectory.arrays()[key], value, err_msg=key)
    without = {k: v for k, v in checked.summary()["verdicts"].items() if k != "information_structure"}
    assert without == plain.summary()["verdicts"]
    assert checked.summary()["metrics"] == plain.summary()["metrics"]


def test_a_controller_that_cannot_be_copied_fails_the_check_with_a_clear_reason_and_the_run_goes_on():
    result = _run(Locked())
    v = result.verdicts["information_structure"]
    assert not v.passed and v.margin == -np.inf
    assert v.summary.startswith("the controller cannot be deep-copied (TypeError: cannot pickle '_thread.lock' object)")
    assert result.fault is None and result.trajectory.t[-1] == 3.0  # the run itself went on to its end
    assert set(result.verdicts) == {"no_collision", "connectivity", "information_structure"}  # 3 s: the rest not judged


def test_the_sampled_steps_are_spread_over_the_run_first_and_last_included():
    check = InformationStructureCheck(Honest(), n_control=300, danger_radius=2.0, steps=20)
    assert len(check.sampled) == 20 and check.sampled[0] == 0 and check.sampled[-1] == 300
    assert InformationStructureCheck(Honest(), n_control=5, danger_radius=2.0, steps=20).sampled == list(range(6))


def test_the_cli_flag_adds_the_verdict_to_the_table_and_the_summary(tmp_path):
    out = tmp_path / "r"
    result = subprocess.run([sys.executable, "-m", "harness.cli", "run", "paper_2014", "--duration", "1", "--out",
                             str(out), "--no-recording", "--check-information-structure", "--check-steps", "5"],
                            capture_output=True, text=True, timeout=300, env=dict(os.environ, MUJOCO_GL="egl"))
    assert result.returncode == 3, result.stderr  # 1 s: region_tracking and bounded not judged
    assert "information_structure  PASS" in result.stdout
    verdict = json.loads((out / "summary.json").read_text())["verdicts"]["information_structure"]
    assert verdict["passed"] and verdict["detail"]["checks"] == 5 * 8 and verdict["unit"] == "checks"
    refused = subprocess.run([sys.executable, "-m", "harness.cli", "run", "turning", "--check-steps", "5", "--out",
                              str(tmp_path / "x")], capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "--check-steps: only with --check-information-structure" in refused.stderr


class InPlace(Honest):
    """Honest, but works on its observation in place (centres it on q0), as some controllers do."""

    def act(self, obs):
        obs.eta[:, :2] -= obs.target.q0
        tau = np.zeros((obs.n, 3))
        tau[:, :2] = -5.0 * obs.eta[:, :2] - 10.0 * obs.nu[:, :2]
        d = obs.eta[obs.edge_i, :2] - (obs.edge_eta[:, :2] - obs.target.q0)
        np.add.at(tau[:, :2], obs.edge_i, 2.0 * d)
        return tau


class Noisy(Honest):
    """Honest, with noise drawn from numpy's global generator (seeded in reset)."""

    def reset(self, n_vessels, control_period):
        np.random.seed(0)

    def act(self, obs):
        return super().act(obs) + np.random.normal(0.0, 0.1, (obs.n, 3))


def test_controllers_that_change_their_observation_or_draw_global_random_numbers_are_judged_fairly():
    assert _run(InPlace()).verdicts["information_structure"].passed
    plain = runner.execute(PAPER, Noisy())
    checked = _run(Noisy())
    assert checked.verdicts["information_structure"].passed
    np.testing.assert_array_equal(checked.trajectory.eta, plain.trajectory.eta)  # the probes drew nothing of its noise


class ReadsOwnRows(Honest):
    """Pushes from its neighbours as Honest does, but reads their states from their own rows of eta, not from
    the edge rows: over a delayed or lossy link that is a state vessel i never received."""

    def act(self, obs):
        tau = super().act(obs)
        d = obs.eta[obs.edge_i, :2] - obs.eta[obs.edge_j, :2]
        np.add.at(tau[:, :2], obs.edge_i, 1e-3 * d)
        return tau


def test_a_fleet_where_everyone_knows_everyone_is_checked_on_its_neighbours_own_rows():
    """No vessel has a non-neighbour, so only the neighbours' own rows are perturbed (vessel i's edge rows keep
    what arrived): the honest law passes, and a law that reads a neighbour's own row instead of its message fails,
    named so."""
    document = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    document["fleet"]["initial_eta"] = [[0.0, 0.0, 0.0], [1.5, 0.0, 0.0], [0.0, 1.5, 0.0]]
    document["duration"] = 0.5
    honest = _run(Honest(), scenario=parse(document)).verdicts["information_structure"]
    assert honest.passed and honest.detail["checks"] == 3 * 20
    reads = _run(ReadsOwnRows(), scenario=parse(document)).verdicts["information_structure"]
    assert not reads.passed and reads.detail["first_violation"]["neighbours_own_row"]
    assert "the own row of neighbour" in reads.summary
