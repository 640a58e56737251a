"""Imperfect links and sensors ([links], [sensors]; harness/loop/neighbours.py Channel): delays, losses and noise as
stated, the verdicts on the true states, the information structure still checked, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.base import Observations
from harness.loop.env import FleetEnv
from harness.loop.neighbours import Channel
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import ScenarioError, parse

H = 0.01  # s, the paper scenario's control period


def paper(duration: float = 2.0, **tables) -> dict:
    import tomllib

    document = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    document["duration"] = duration
    document.update(tables)
    return document


class Truth:
    """An observer of FleetEnv: the true state at every control step."""

    def __init__(self):
        self.eta, self.nu = [], []

    def on_step(self, step):
        self.eta.append(step.eta.copy())
        self.nu.append(step.nu.copy())


def _episode(document, steps: int):
    truth = Truth()
    env = FleetEnv(parse(document), observers=[truth])
    obs = [env.reset()]
    for _ in range(steps):
        obs.append(env.step(np.zeros((env.n, 3))))
    return obs, truth


def test_a_delayed_link_carries_the_neighbours_state_of_that_many_steps_ago():
    obs, truth = _episode(paper(links={"delay": 3 * H}), 20)
    for k in range(3, 20):
        o = obs[k]
        np.testing.assert_array_equal(o.eta, truth.eta[k])  # no sensor noise: the own rows are the truth
        np.testing.assert_array_equal(o.edge_eta, truth.eta[k - 3][o.edge_j])
        np.testing.assert_array_equal(o.edge_nu, truth.nu[k - 3][o.edge_j])
        np.testing.assert_allclose(o.edge_age, 3 * H, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(obs[1].edge_eta, truth.eta[0][obs[1].edge_j])  # before 3 steps: the start
    assert len(obs[5].vessel(0).neighbours) and obs[5].vessel(0).neighbours[0].age == pytest.approx(3 * H)


def test_sensor_noise_has_its_stated_deviation_and_the_judge_sees_the_truth():
    sigma = np.array([0.01, 0.02, 0.005])
    obs, truth = _episode(paper(5.0, sensors={"eta_sigma": sigma.tolist()}), 400)
    errors = np.array([o.eta - t for o, t in zip(obs, truth.eta)])  # (K, N, 3)
    std = errors.reshape(-1, 3).std(axis=0)
    n = errors.shape[0] * errors.shape[1]
    np.testing.assert_allclose(std, sigma, rtol=5 / np.sqrt(2 * n))  # within 5 standard errors
    np.testing.assert_array_equal(obs[7].edge_eta, obs[7].eta[obs[7].edge_j])  # what is sent is the measurement


def _full(n: int, t: float, state: np.ndarray) -> Observations:
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    return Observations(t, state[:, :3].copy(), state[:, 3:].copy(), None, edge_i=i, edge_j=j,
                        edge_eta=state[j, :3].copy(), edge_nu=state[j, 3:].copy(),
                        edge_in_g=np.ones(len(i), bool), edge_in_h=np.zeros(len(i), bool))


@pytest.mark.parametrize("burst", [4.0, None])  # None: independent losses, bursts of 1 / (1 - p) on average
def test_losses_come_at_their_rate_in_bursts_of_their_length_and_keep_the_last_message(burst):
    n, p, steps = 6, 0.3, 4000
    links = {"delay": 0.0, "drop_probability": p, "drop_burst": burst, "eta_sigma": np.zeros(3),
             "nu_sigma": np.zeros(3)}
    channel = Channel(n, H, seed=5, sensors={"eta_sigma": np.zeros(3), "nu_sigma": np.zeros(3)}, links=links)
    lost = []
    previous = None
    for k in range(steps):
        state = np.full((n, 6), float(k))  # every vessel's state is the step number: what arrived says when
        o = channel.process(_full(n, k * H, state))
        age_steps = np.rint(o.edge_age / H).astype(int)
        np.testing.assert_array_equal(o.edge_eta[:, 0], k - age_steps)  # a lost message leaves the last one
        if previous is not None:
            kept = age_steps > 0
            assert np.all(age_steps[kept] == previous[kept] + 1)
        previous = age_steps
        lost.append(age_steps > 0)
    lost = np.array(lost[1:])  # (K, E)
    assert abs(lost.mean() - p) < 0.02  # the stationary share of losses
    runs = []  # the lengths of the bursts of losses, link by link
    for e in range(lost.shape[1]):
        x = np.concatenate([[0], lost[:, e].astype(int), [0]])
        starts, ends = np.flatnonzero(np.diff(x) == 1), np.flatnonzero(np.diff(x) == -1)
        runs += (ends - starts).tolist()
    expected = burst if burst is not None else 1.0 / (1.0 - p)
    assert abs(np.mean(runs) - expected) < 0.1 * expected
    if burst is None:  # independent: a loss says nothing of the next step
        x = lost.astype(float)
        assert abs(np.corrcoef(x[:-1].ravel(), x[1:].ravel())[0, 1]) < 0.03


def test_the_same_seed_gives_the_same_channel_and_perfect_links_make_none():
    document = paper(links={"delay": H, "drop_probability": 0.2, "eta_sigma": [0.01, 0.01, 0.0]},
                     sensors={"nu_sigma": [0.01, 0.0, 0.0]})
    a, _ = _episode(document, 30)
    b, _ = _episode(document, 30)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.edge_eta, y.edge_eta)
        np.testing.assert_array_equal(x.nu, y.nu)
    scenario = parse(paper())
    assert not Channel.needed(scenario.sensors, scenario.links)
    env = FleetEnv(scenario)
    assert env.reset().edge_age is None


def test_the_information_structure_is_still_checked_over_imperfect_links():
    from harness.loop import runner

    scenario = parse(paper(links={"delay": 2 * H, "drop_probability": 0.2, "drop_burst": 2.0,
                                  "eta_sigma": [0.01, 0.01, 0.005]}, sensors={"eta_sigma": [0.005, 0.005, 0.002]}))
    result = runner.execute(scenario, check_information_structure=10)
    verdict = result.verdicts["information_structure"]
    assert verdict.passed and verdict.margin > 0, verdict.summary


@pytest.mark.parametrize("links, expected", [
    ({"drop_probability": 1.0}, "links.drop_probability: must be < 1"),
    ({"drop_probability": 0.7, "drop_burst": 2.0}, "links.drop_probability: at most drop_burst"),
    ({"drop_burst": 0.5}, "links.drop_burst"),
    ({"delay": 0.015}, "links.delay"),
    ({"eta_sigma": [0.1, -0.1, 0.0]}, "links.eta_sigma"),
    ({"dleay": 0.01}, "links.dleay: unknown key"),
])
def test_bad_links_are_one_line_with_their_key_path(links, expected):
    with pytest.raises(ScenarioError) as info:
        parse(paper(links=links))
    assert any(p.startswith(expected) for p in info.value.problems), info.value.problems
