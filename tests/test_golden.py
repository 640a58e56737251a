"""CI regression: the paper scenario's verdicts and key metrics stay where the golden file says.

A verdict that flips fails this test, and so does a metric that moves beyond its stated tolerance. After an
intended change, regenerate with ``python tests/regenerate_golden.py`` and commit the file with the reason.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.regenerate_golden import GOLDEN, golden_view

pytestmark = pytest.mark.slow  # the full 120 s paper scenario

# Tolerances: the run is deterministic on one machine; these absorb floating-point differences between machines
# and library builds, and are far below what a regression of the controller or the physics moves.
MARGIN_TOLERANCE = {"no_collision": 0.01, "connectivity": 0.01, "region_tracking": 0.02, "bounded": 0.02}  # m, m, m, x
DISTANCE_TOLERANCE = 0.02  # m
GROWTH_TOLERANCE = 0.02  # the envelope ratio of bounded
ENTRY_TIME_TOLERANCE = 0.5  # s


@pytest.fixture(scope="module")
def current(paper_result):
    result, _ = paper_result
    return golden_view(json.loads(json.dumps(result.summary(), default=float)))


@pytest.fixture(scope="module")
def golden():
    return json.loads(GOLDEN.read_text())


def test_no_verdict_flips(current, golden):
    assert set(current["verdicts"]) == set(golden["verdicts"])
    for name, g in golden["verdicts"].items():
        assert current["verdicts"][name]["passed"] == g["passed"], f"verdict {name} flipped"
    assert current["passed"] == golden["passed"]


@pytest.mark.parametrize("name", list(MARGIN_TOLERANCE))
def test_margins_stay_within_tolerance(current, golden, name):
    assert current["verdicts"][name]["margin"] == pytest.approx(golden["verdicts"][name]["margin"], abs=MARGIN_TOLERANCE[name])


def test_key_metrics_stay_within_tolerance(current, golden):
    c, g = current["metrics"], golden["metrics"]
    assert c["growth"] == pytest.approx(g["growth"], abs=GROWTH_TOLERANCE)
    for key in ("min_distance", "max_link_distance"):
        assert c[key] == pytest.approx(g[key], abs=DISTANCE_TOLERANCE), key
    np.testing.assert_allclose(c["final_distance_to_q0"], g["final_distance_to_q0"], atol=DISTANCE_TOLERANCE)
    np.testing.assert_allclose(c["first_entry_time"], g["first_entry_time"], atol=ENTRY_TIME_TOLERANCE)


def test_the_paper_scenario_passes_every_verdict(current):
    """Today's run, not the committed file: the paper's four claims hold on the full physics."""
    assert current["passed"] and set(current["verdicts"]) == {"no_collision", "connectivity", "region_tracking", "bounded"}
    assert all(v["passed"] for v in current["verdicts"].values())
