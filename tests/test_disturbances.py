"""Disturbance models d(t) of eq. (2): values, per-vessel shapes, and the Gauss-Markov process's statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.loop import runner
from harness.truth.disturbances import GaussMarkovDisturbance, make_disturbance
from harness.scenarios.scenario import parse


def test_constant_takes_one_row_for_all_or_a_row_per_vessel():
    d = make_disturbance("constant", {"force": [1.0, 2.0, 3.0]}, n=2, seed=0, duration=1.0)
    np.testing.assert_array_equal(d.force(5.0), [[1, 2, 3], [1, 2, 3]])
    rows = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    d = make_disturbance("constant", {"force": rows}, n=2, seed=0, duration=1.0)
    np.testing.assert_array_equal(d.force(0.0), rows)


def test_sinusoidal_is_the_mean_plus_the_sum_of_its_components():
    params = {
        "mean": [0.1, 0.0, 0.0],
        "components": [
            {"amplitude": np.array([1.0, 0, 0]), "omega": 0.5, "phase": np.zeros(3)},
            {"amplitude": np.array([0, 2.0, 0.3]), "omega": 1.5, "phase": np.array([0, 0.2, 0.4])},
        ],
    }
    d = make_disturbance("sinusoidal", params, n=3, seed=0, duration=1.0)
    t = 2.7
    expected = [0.1 + math.sin(0.5 * t), 2.0 * math.sin(1.5 * t + 0.2), 0.3 * math.sin(1.5 * t + 0.4)]
    np.testing.assert_allclose(d.force(t), np.tile(expected, (3, 1)), rtol=1e-15, atol=1e-15)


def _gm(seed, n=2, duration=20000.0, period=0.5, time_constant=5.0, sigma=(0.3, 0.2, 0.05)):
    return GaussMarkovDisturbance([0.1, 0.0, 0.0], sigma, time_constant, period, duration, seed, n)


def test_gauss_markov_has_the_stationary_std_and_correlation_of_a_first_order_process():
    gm = _gm(seed=3)
    x = gm.samples[2000:]  # past the start at the mean (40 time constants)
    assert x.shape[1:] == (2, 3)
    # 38,000 samples with correlation phi: the std estimate is good to about 1.5 %; allow 5 %.
    np.testing.assert_allclose(x.std(axis=0), np.tile([0.3, 0.2, 0.05], (2, 1)), rtol=0.05)
    np.testing.assert_allclose(x.mean(axis=0), np.tile([0.1, 0.0, 0.0], (2, 1)), atol=0.05)
    phi = math.exp(-0.5 / 5.0)
    dev = x - x.mean(axis=0)
    lag1 = (dev[1:] * dev[:-1]).mean(axis=0) / dev.var(axis=0)
    np.testing.assert_allclose(lag1, phi, atol=0.03)
    # vessels and axes are independent realisations
    assert abs(np.corrcoef(x[:, 0, 0], x[:, 1, 0])[0, 1]) < 0.05


def test_gauss_markov_is_continuous_and_linear_between_samples():
    gm = _gm(seed=1, duration=10.0)
    np.testing.assert_array_equal(gm.force(0.0), gm.samples[0])
    np.testing.assert_array_equal(gm.force(1.5), gm.samples[3])
    np.testing.assert_allclose(gm.force(1.25), 0.5 * (gm.samples[2] + gm.samples[3]), rtol=1e-14)
    eps = 1e-12
    np.testing.assert_allclose(gm.force(1.5 - eps), gm.force(1.5 + eps), atol=1e-9)


def test_gauss_markov_same_seed_same_process_different_seed_different_process():
    a, b, c = _gm(seed=5, duration=50.0), _gm(seed=5, duration=50.0), _gm(seed=6, duration=50.0)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert not np.allclose(a.samples[1:], c.samples[1:])


def _gm_run(seed):
    doc = {
        "duration": 5.0, "seed": seed,
        "physics": {"timestep": 0.01, "record_period": 0.5},
        "fleet": {"initial_eta": [[0, 0, 0], [3, 0, 0]]},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [1.0, 0.0, 0.0]}]}},
        "disturbance": {"kind": "gauss_markov", "sigma": [1.0, 1.0, 0.1], "time_constant": 2.0, "period": 0.1},
    }
    traj, _ = runner.run(parse(doc))
    return traj


def test_a_seeded_gauss_markov_run_is_bit_identical_and_the_seed_changes_it():
    a, b, c = _gm_run(1), _gm_run(1), _gm_run(2)
    for key in ("eta", "nu"):
        np.testing.assert_array_equal(a.arrays()[key], b.arrays()[key])
    assert np.max(np.abs(a.eta - c.eta)) > 1e-4


@pytest.mark.parametrize("t", [0.0, 0.05, 0.1, 3.33])
def test_none_is_no_force(t):
    assert make_disturbance("none", {}, n=4, seed=0, duration=1.0).force(t) is None
