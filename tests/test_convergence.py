"""The timestep of the bundled scenarios is chosen by evidence: the convergence study (harness/campaigns/convergence.py)."""

from __future__ import annotations

import math

import pytest

from harness.campaigns import convergence
from harness.cli import main
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import load


@pytest.mark.slow  # the full 120 s paper scenario, twice
def test_the_paper_scenario_at_its_timestep_stays_within_1e_4_m_of_half_of_it():
    """The whole 120 s, every recorded sample: positions within 1e-4 m, the same verdicts, margins within 1e-4."""
    scenario = load(bundled_scenarios()["paper_2014"])
    h = scenario.physics.timestep
    assert h == scenario.physics.control_period  # the coarsest possible: one physics step per control step
    _, fault, (row,) = convergence.study(scenario, [h], reference=h / 2)
    assert fault is None and row.fault is None
    assert row.position <= 1e-4, row
    assert row.same_verdicts and row.margin <= 1e-4, row
    assert row.position > 0  # two different integrations: the comparison compared something


def test_candidates_divide_the_control_period():
    hs = convergence.candidates(0.01, 0.0005)
    assert [round(0.01 / h) for h in hs] == [1, 2, 4, 5, 10]
    assert all(math.isclose(round(0.01 / h) * h, 0.01) for h in hs)


def test_the_command_reports_each_candidate_and_refuses_bad_input(capsys):
    assert main(["convergence", "turning", "--duration", "1", "--timesteps", "0.01", "0.005"]) == 0
    out = capsys.readouterr().out
    assert "| 10 |" in out and "| 5 |" in out and "coarsest converged timestep" in out
    assert main(["convergence", "turning", "--reference", "-1"]) == 2
    assert main(["convergence", "turning", "--timesteps", "0.003"]) == 2  # not a divisor of the control period
    err = capsys.readouterr().err
    assert "--reference" in err and "physics.control_period" in err and "Traceback" not in err
