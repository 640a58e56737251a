"""The verdicts are right on constructed cases, with margins checked against an independent computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness import runner
from harness.scenario import parse
from harness.verdicts import Monitor


def _open_loop(eta, tau, duration, **extra):
    doc = {
        "name": "constructed",
        "duration": duration,
        "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.01},  # record every control step
        "fleet": {"initial_eta": eta, **extra.pop("fleet", {})},
        "controller": {"kind": "open_loop", "segments": [{"start": 0.0, "tau": tau}]},
        **extra,
    }
    return runner.execute(parse(doc))


def _pair_distance(traj, i=0, j=1):
    return np.linalg.norm(traj.eta[:, i, :2] - traj.eta[:, j, :2], axis=1)


def test_a_head_on_open_loop_run_fails_no_collision_with_the_right_margin():
    """Two hulls driven bow to bow: they touch at a centre distance of L = 1.255 m, and MuJoCo's contact stops them."""
    result = _open_loop([[0.0, 0.0, 0.0], [6.0, 0.0, math.pi]], [2.0, 0.0, 0.0], 15.0)
    v = result.verdicts["no_collision"]
    d = _pair_distance(result.trajectory)
    assert not v.passed and not result.passed
    assert v.margin == pytest.approx(d.min() - 1.255, abs=1e-12)
    assert -0.05 < v.margin < 0  # bows touching: the soft contact lets them in by millimetres
    assert v.detail["hull_contacts"] > 0 and v.detail["pair"] == [1, 2]
    assert "connectivity" not in result.verdicts and "region_tracking" not in result.verdicts  # do not apply


def test_hull_contacts_alone_fail_no_collision():
    """Side by side at 0.3 m apart (centre distance below L only when they touch): contact counts."""
    result = _open_loop([[0.0, 0.0, 0.0], [0.0, 0.6, 0.0]], [0.0, 0.0, 0.0], 0.5,
                        fleet={"collision_distance": 0.2, "danger_radius": 1.0})
    v = result.verdicts["no_collision"]
    assert v.margin > 0 and v.detail["hull_contacts"] == 0 and v.passed  # 0.6 m apart, beams 0.29: no contact
    touching = _open_loop([[0.0, 0.0, 0.0], [0.0, 0.6, 0.0]], [0.0, 0.0, 0.0], 3.0,
                          fleet={"collision_distance": 0.2, "danger_radius": 1.0, "initial_nu": [[0, 0.3, 0], [0, -0.3, 0]]})
    v = touching.verdicts["no_collision"]
    assert v.margin > 0 and v.detail["hull_contacts"] > 0 and not v.passed


def test_a_run_that_stretches_a_link_fails_connectivity_with_the_right_margin():
    result = _open_loop([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0]], [1.0, 0.0, 0.0], 10.0,
                        fleet={"communication_radius": 3.0, "initial_nu": [[0, 0, 0], [0.5, 0, 0]]})
    v = result.verdicts["connectivity"]
    d = _pair_distance(result.trajectory)
    assert d[0] < 3.0 < d.max()
    assert not v.passed and v.margin == pytest.approx(3.0 - d.max(), abs=1e-12)
    assert v.detail["link"] == [1, 2]


def test_region_tracking_margin_and_entry_times_on_a_stationary_region():
    """One vessel starts inside, one outside and is pushed in: margins from the settle time, entry times per vessel."""
    result = _open_loop([[0.0, 0.0, 0.0], [-8.0, 0.0, 0.0]], [2.0, 0.0, 0.0], 20.0,
                        target={"radius": 5.0, "path": "stationary", "start": [2.0, 0.0]},
                        verdicts={"settle_time": 5.0, "region_tolerance": 0.0})
    traj = result.trajectory
    dist = np.linalg.norm(traj.eta[:, :, :2] - traj.q0[:, None, :], axis=2)
    v = result.verdicts["region_tracking"]
    settled = traj.t >= 5.0
    assert v.margin == pytest.approx(5.0 - dist[settled].max(), abs=1e-12)
    entry = v.detail["first_entry_time"]
    assert entry[0] == 0.0
    assert entry[1] == pytest.approx(traj.t[np.argmax(dist[:, 1] <= 5.0)], abs=1e-9)
    assert v.passed == (dist[settled].max() < 5.0)


class Tau:
    """An open-loop controller: tau(t) on vessel 1, nothing on the others."""

    def __init__(self, f):
        self.f = f

    def reset(self, n, period):
        self.n = n

    def act(self, obs):
        tau = np.zeros((obs.n, 3))
        tau[0] = self.f(obs.t)
        return tau


def _single(duration=60.0, **verdicts):
    return parse({
        "name": "growth", "duration": duration,
        "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.01},  # every control step recorded
        "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
        "controller": {"kind": "open_loop", "segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]},
        "verdicts": {"settle_time": 30.0, **verdicts},
    })


def _growth_of(traj, settle=30.0, duration=60.0):
    """The growth of ``bounded``, computed from the recorded samples on its own: envelopes of |u|, |v|, |r|, |X|,
    |Y|, |N| over [settle, split) and [split, T], floors added, the largest ratio."""
    split = settle + (duration - settle) / 2
    signals = np.concatenate([traj.nu, traj.tau], axis=2)  # (T, N, 6)
    first = np.abs(signals[(traj.t >= settle) & (traj.t < split)]).max(axis=0)
    second = np.abs(signals[traj.t >= split]).max(axis=0)
    floors = np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])
    return ((second + floors) / (first + floors)).max()


def test_bounded_fails_on_signals_that_stay_finite_but_grow():
    """The issue's case: tau = [0.05 e^(t/12) sin t, 0, 0] on one vessel for 60 s, settle_time 30 s. Every value is
    modest (tau reaches 7.4 N), but its envelope grows e-fold every 12 s, 3.5-fold from one half to the next."""
    result = runner.execute(_single(), Tau(lambda t: [0.05 * math.exp(t / 12.0) * math.sin(t), 0.0, 0.0]))
    b = result.verdicts["bounded"]
    g = _growth_of(result.trajectory)
    assert 3.0 < g < 3.6 and np.abs(result.trajectory.tau).max() < 8.0
    assert not b.passed and b.margin == pytest.approx(2.0 - g, abs=1e-12)
    assert b.detail["growth"]["vessel"] == 1 and b.detail["growth"]["signal"] == "X"
    assert result.fault is None  # nothing diverged: it is the growth that fails


def test_bounded_passes_a_steady_oscillation_with_its_margin():
    result = runner.execute(_single(), Tau(lambda t: [2.0 * math.sin(t), 0.0, 0.5 * math.cos(0.7 * t)]))
    b = result.verdicts["bounded"]
    g = _growth_of(result.trajectory)
    assert b.passed and g < 1.1 and b.margin == pytest.approx(2.0 - g, abs=1e-12)
    stricter = runner.execute(_single(growth_factor=0.9), Tau(lambda t: [2.0 * math.sin(t), 0.0, 0.0]))
    assert not stricter.verdicts["bounded"].passed  # the factor is what it is judged against


def test_bounded_fails_on_a_non_finite_state_or_a_magnitude_beyond_bound():
    m = Monitor(n=2, L=1.0, g_edges=np.zeros((0, 2)), R=None, r0=None, duration=1.0, settle_time=0.0,
                region_tolerance=0.1, bound=1e9)
    eta = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    m.update(0.0, eta, np.zeros((2, 3)), np.ones((2, 3)), None, 0)
    m.update(0.6, eta, np.zeros((2, 3)), np.ones((2, 3)), None, 0)
    assert m.verdicts()["bounded"].passed
    m.update(0.7, eta, np.full((2, 3), np.nan), np.ones((2, 3)), None, 0)
    b = m.verdicts()["bounded"]
    assert not b.passed and b.margin == -math.inf and b.detail["first_nonfinite_time"] == 0.7
    huge = Monitor(n=1, L=1.0, g_edges=np.zeros((0, 2)), R=None, r0=None, duration=100.0, settle_time=30.0,
                   region_tolerance=0.1, bound=1e3)
    huge.update(0.0, eta[:1], np.zeros((1, 3)), np.full((1, 3), 2e3), None, 0)  # before the settled window, even
    b = huge.verdicts()["bounded"]
    assert not b.passed and b.margin == -math.inf and "beyond bound" in b.summary
    assert "bounded" not in huge.not_judged()


def test_a_run_shorter_than_settle_time_leaves_region_tracking_and_bounded_out_and_says_why():
    result = _open_loop([[0.0, 0.0, 0.0], [-8.0, 0.0, 0.0]], [2.0, 0.0, 0.0], 2.0,
                        target={"radius": 5.0, "path": "stationary", "start": [2.0, 0.0]})
    assert "region_tracking" not in result.verdicts and "bounded" not in result.verdicts
    why = result.summary()["not_judged"]
    assert why["region_tracking"].startswith("the run ended at t = 2 s, before settle_time = 30 s")
    assert why["bounded"].startswith("the run ended at t = 2 s, before the second half of the settled window")
    assert result.verdicts["no_collision"].passed
