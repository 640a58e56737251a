"""MuJoCo's passive callback is global to the process; simulations must still never see each other's forces."""

from __future__ import annotations

import numpy as np

from harness.truth import physics
from tests.reference import single_vessel_scenario

A = single_vessel_scenario((0, 0, 0), (0, 0, 0), [(0.0, (2.0, 0.5, 0.3))], 5.0,
                           disturbance={"kind": "constant", "force": [0.5, -0.2, 0.0]})
B = single_vessel_scenario((3, 1, 1.0), (0.4, 0.1, -0.1), [(0.0, (-1.0, 0.2, -0.2))], 5.0,
                           disturbance={"kind": "sinusoidal", "components": [{"amplitude": [1.0, 0.5, 0.1], "omega": 2.0}]})
STEPS = 500


def _alone(scenario):
    sim = physics.Simulation(scenario)
    sim.apply(scenario.controller.params["segments"][0][1] * np.ones((1, 3)))
    states = []
    for _ in range(STEPS):
        sim.step()
        states.append(np.concatenate([sim.eta().ravel(), sim.nu().ravel()]))
    sim.close()
    return np.array(states)


def test_two_simulations_run_one_after_the_other_match_each_run_alone():
    a1, b1 = _alone(A), _alone(B)
    a2, b2 = _alone(A), _alone(B)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(b1, b2)
    assert not np.allclose(a1, b1)


def test_two_simulations_interleaved_step_by_step_match_each_run_alone():
    a_alone, b_alone = _alone(A), _alone(B)
    sims = [physics.Simulation(A), physics.Simulation(B)]
    for sim, sc in zip(sims, (A, B)):
        sim.apply(sc.controller.params["segments"][0][1] * np.ones((1, 3)))
    out = [[], []]
    for _ in range(STEPS):
        for k, sim in enumerate(sims):
            sim.step()
            out[k].append(np.concatenate([sim.eta().ravel(), sim.nu().ravel()]))
    np.testing.assert_array_equal(np.array(out[0]), a_alone)
    np.testing.assert_array_equal(np.array(out[1]), b_alone)
    for sim in sims:
        sim.close()
