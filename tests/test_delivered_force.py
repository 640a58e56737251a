"""The ship as it moved, and rewards in one unit (issue 23, items 4 and 6).

* On thrusters the tau that is judged and recorded is the generalised force the propellers and rudders delivered at
  each sample time t_k, B f(n(t_k), delta(t_k), u_r(t_k)), of the same actuator state as the ``actuator`` row of t_k;
  the controller's request is kept as ``tau_requested``.
* Under ``fleet.thrust_limits`` (ideal motors) tau is the saturated force the physics applied.
* The dm_env reward is the smallest relative margin (margin / scale), clipped to [-1, 1]: finite, also when a run
  diverges; dm_env's own ``EnvironmentTestMixin`` passes, through the end of an episode.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from harness.judge.verdicts import Monitor, relative_margin
from harness.loop.controller import make_controller
from harness.loop.dm_env_adapter import REWARD_RANGE, DmEnv, observations_from
from harness.loop.env import FleetEnv
from harness.loop.runner import execute
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import load, parse
from harness.truth import thrusters
from harness.truth.params import CYBERSHIP2_THRUSTERS as P
from harness.truth.thrusters_compiled import delivered

#: |recorded tau - B f(recorded actuator)| with f from the numpy maps, N and N m: the run's f comes from the compiled
#: twin of the same maps (:func:`harness.truth.thrusters_compiled.forces`), which agrees to float rounding (forces of
#: order 1 N: a few 1e-16 N); the bound leaves three orders of magnitude.
TOLERANCE = 1e-12


def _document(name: str) -> dict:
    return tomllib.loads(bundled_scenarios()[name].read_text())


@pytest.fixture(scope="module")
def thruster_run():
    """``slow_thrusters_current`` (thrusters, a 0.05 m/s cross current), 4 s, every control step recorded, and a
    settled window short enough that ``bounded`` is judged: the run, and every Step its observers were given."""
    document = _document("slow_thrusters_current")
    document["duration"] = 4.0
    document["physics"]["record_period"] = document["physics"]["control_period"]
    document["verdicts"] = {"settle_time": 1.0, "growth_window": 2.0}
    scenario = parse(document)

    class Steps:  # an observer: what the judge and the recorder are given
        def __init__(self):
            self.rows = []

        def on_step(self, step):
            self.rows.append((step.t, step.tau.copy(), step.tau_requested.copy(), step.recorded))

    steps = Steps()
    with FleetEnv(scenario) as env:
        links = env.links
    result = execute(scenario, progress=steps)
    return scenario, result, links, steps.rows


def test_the_recorded_tau_is_b_f_of_the_recorded_actuator_states(thruster_run):
    _, result, _, _ = thruster_run
    tr = result.trajectory
    assert result.fault is None and tr.tau_requested.shape == tr.tau.shape == (401, 8, 3)
    B = thrusters.allocation_matrix(P)
    # the tau recorded is B f of the thrust recorded in the same row: exactly the product of the one implementation
    # (summed f_1 .. f_5), and numpy's to rounding (OpenBLAS sums in its own order, with fused multiply-adds)
    np.testing.assert_array_equal(tr.tau, delivered(tr.thrust.reshape(-1, 5), B, np.empty((tr.thrust[..., 0].size, 3)))
                                  .reshape(tr.tau.shape))
    np.testing.assert_allclose(tr.tau, tr.thrust @ B.T, rtol=1e-14, atol=1e-13)
    # and f is the maps of the recorded actuator state at the sample's relative surge speed, computed here anew with
    # the model's numpy functions (the run used the compiled twin)
    current = result.simulation.current
    u_r = np.stack([thrusters.relative_surge(tr.eta[k, :, 2], tr.nu[k, :, 0], current.velocity(t))
                    for k, t in enumerate(tr.t)])
    f = np.stack([thrusters.forces(tr.actuator[k], u_r[k], P) for k in range(len(tr.t))])
    np.testing.assert_allclose(tr.thrust, f, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(tr.tau, f @ B.T, rtol=0, atol=TOLERANCE)
    assert np.abs(tr.tau).max() > 0.1  # something was delivered


def test_one_sample_by_hand_from_the_models_documentation(thruster_run):
    """tau = B f, f = [T1, T2, T3, L1, L2], written out from docs/thrusters-and-water.md for one sample, with the
    published numbers (Skjetne, Smogeli & Fossen 2004; models/README.md)."""
    _, result, _, _ = thruster_run
    tr = result.trajectory
    k, i = 200, 3  # t = 2 s, vessel 4: both propellers ahead, rudders over
    n1, n2, n3, d1, d2 = tr.actuator[k, i]
    psi, u = tr.eta[k, i, 2], tr.nu[k, i, 0]
    V = 0.05  # the scenario's current: 0.05 m/s toward +y (direction pi/2 as written, 1.5708 rad)
    u_r = u - (math.cos(psi) * V * math.cos(1.5708) + math.sin(psi) * V * math.sin(1.5708))
    Tp_nn, Tp_nu, T3_nn, L_d, L_dd, k_u, rho, d = 3.65034e-3, 1.52468e-4, 1.56822e-4, 6.43306, 5.83594, 0.5, 1000.0, 0.06
    assert u_r > 0 and min(n1, n2) > Tp_nu * u_r / Tp_nn  # ahead of the dead band: the forward branch
    T1 = Tp_nn * abs(n1) * n1 - Tp_nu * abs(n1) * u_r
    T2 = Tp_nn * abs(n2) * n2 - Tp_nu * abs(n2) * u_r
    T3 = T3_nn * abs(n3) * n3
    u_rud1 = u_r + k_u * (math.sqrt(max(0.0, 8 * T1 / (math.pi * rho * d**2) + u_r**2)) - u_r)
    u_rud2 = u_r + k_u * (math.sqrt(max(0.0, 8 * T2 / (math.pi * rho * d**2) + u_r**2)) - u_r)
    L1 = (L_d * d1 - L_dd * abs(d1) * d1) * abs(u_rud1) * u_rud1
    L2 = (L_d * d2 - L_dd * abs(d2) * d2) * abs(u_rud2) * u_rud2
    assert min(abs(d1), abs(d2)) > 1e-3 and min(abs(L1), abs(L2)) > 1e-4  # the rudders do lift
    B = np.array([[1, 1, 0, 0, 0], [0, 0, 1, 1, 1], [0.078, -0.078, 0.466, -0.549, -0.549]])
    np.testing.assert_allclose(tr.thrust[k, i], [T1, T2, T3, L1, L2], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tr.tau[k, i], B @ [T1, T2, T3, L1, L2], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(thrusters.allocation_matrix(P), B, rtol=0, atol=1e-15)


def test_the_request_is_kept_and_differs_where_the_actuators_lag(thruster_run):
    _, result, _, rows = thruster_run
    tr = result.trajectory
    # the actuators start at rest: nothing is delivered at t = 0, whatever is asked
    np.testing.assert_array_equal(tr.tau[0], 0.0)
    assert np.abs(tr.tau_requested[0]).max() > 0.1
    gap = np.abs(tr.tau_requested - tr.tau).max(axis=(1, 2))
    assert gap[:10].min() > 0.05  # the first 0.1 s: the 0.25 s lags have not caught up
    assert np.all(np.isfinite(tr.tau_requested))
    assert result.metrics["max_abs_tau"] == np.abs(tr.tau).max(axis=(0, 1)).tolist()
    assert result.metrics["thrusters"]["max_abs_tau_requested"] == np.abs(tr.tau_requested).max(axis=(0, 1)).tolist()
    # the Step an observer is given carries both, every control step; the recorded rows are the trajectory's
    assert len(rows) == len(tr.t) and all(recorded for *_, recorded in rows)
    np.testing.assert_array_equal(np.array([r[1] for r in rows]), tr.tau)
    np.testing.assert_array_equal(np.array([r[2] for r in rows]), tr.tau_requested)


def test_the_judge_saw_the_delivered_tau(thruster_run):
    """A monitor fed the recorded rows with the delivered tau gives the run's ``bounded`` verdict exactly; fed the
    requests instead, it keeps other envelopes of X, Y and N."""
    scenario, result, links, _ = thruster_run
    tr = result.trajectory
    assert "bounded" in result.verdicts

    def replay(tau):
        monitor = Monitor.for_scenario(scenario, links)
        for k, t in enumerate(tr.t):
            monitor.update(t, tr.eta[k], tr.nu[k], tau[k], tr.q0[k])
        return monitor

    delivered, requested, run = replay(tr.tau), replay(tr.tau_requested), result.verdicts["bounded"]
    mine = delivered.verdicts()["bounded"]
    assert (mine.margin, mine.detail) == (run.margin, run.detail)
    # the envelopes of X, Y, N the judge keeps (the columns after u, v, r) are the delivered tau's, not the request's
    assert np.array_equal(delivered.envelopes[..., :3], requested.envelopes[..., :3])
    assert not np.array_equal(delivered.envelopes[..., 3:], requested.envelopes[..., 3:])
    assert delivered.envelopes[..., 3:].max() <= np.abs(tr.tau).max() < requested.envelopes[..., 3:].max()


def test_a_saturated_request_on_thrusters_is_not_what_the_ship_got():
    """The paper's scenario on thrusters asks for more than the ship has (saturated in every period): the request
    grows past anything the actuators give, the delivered tau stays within their reach."""
    result = execute(load(bundled_scenarios()["paper_2014_thrusters"]).with_duration(5.0))
    tr = result.trajectory
    np.testing.assert_allclose(tr.tau, tr.thrust @ thrusters.allocation_matrix(P).T, rtol=1e-14, atol=1e-13)
    # the actuators' reach in surge: two propellers at +-n_max at the sample's u_r (the map is monotone in n; still
    # water, so u_r = u)
    u_r = tr.nu[..., 0]
    reach = 2 * np.maximum(np.abs(thrusters.propeller_thrust(P.n_max, u_r, P)),
                           np.abs(thrusters.propeller_thrust(-P.n_max, u_r, P)))
    assert np.all(np.abs(tr.tau[..., 0]) <= reach + 1e-9)
    assert np.abs(tr.tau_requested[..., :2]).max() > 5 * np.abs(tr.tau[..., :2]).max()
    assert result.metrics["thrusters"]["saturated_fraction"] > 0.9


def test_under_thrust_limits_tau_is_the_saturated_force_the_physics_applied():
    """The saturated paper scenario (ideal motors, |X| <= 2 N, |Y| <= 1.5 N, |N| <= 1.5 N m): the recorded tau is
    within the limits and at them when saturated; and it is exactly what the physics applied: the same scenario
    without limits, driven by the same controller clipped by hand, gives the same trajectory bit for bit."""
    scenario = load(bundled_scenarios()["paper_2014_saturated"]).with_duration(3.0)
    limits = np.asarray(scenario.fleet.thrust_limits, float)
    result = execute(scenario)
    tr = result.trajectory
    assert np.all(np.abs(tr.tau) <= limits)
    assert np.any(np.abs(tr.tau) == limits) and result.metrics["saturated_fraction"] > 0
    assert tr.tau_requested is None and "tau_requested" not in tr.arrays()  # ideal motors: tau is the request

    class ClippedByHand:
        def __init__(self, inner):
            self.inner = inner

        def reset(self, n, h):
            self.inner.reset(n, h)

        def act(self, observations):
            return np.clip(self.inner.act(observations), -limits, limits)

    free = dataclasses.replace(scenario, fleet=dataclasses.replace(scenario.fleet, thrust_limits=None))
    by_hand = execute(free, ClippedByHand(make_controller(scenario).controller))
    np.testing.assert_array_equal(by_hand.trajectory.tau, tr.tau)
    np.testing.assert_array_equal(by_hand.trajectory.eta, tr.eta)
    np.testing.assert_array_equal(by_hand.trajectory.nu, tr.nu)


# --- the dm_env reward ------------------------------------------------------------------------------------------------

def _clipped(r: float) -> float:
    lo, hi = REWARD_RANGE
    return lo if math.isnan(r) else min(max(r, lo), hi)


def test_the_reward_is_the_smallest_relative_margin_at_every_step():
    document = _document("paper_2014")
    document["duration"] = 1.0
    document["verdicts"] = {"settle_time": 0.2, "growth_window": 0.5}  # every verdict applies within 1 s
    scenario = parse(document)
    ctrl = make_controller(scenario).controller
    env = DmEnv(scenario)
    ts = env.reset()
    ctrl.reset(scenario.fleet.n, scenario.physics.control_period)
    rewards = []
    while not ts.last():
        ts = env.step(ctrl.act(observations_from(ts.observation)))
        verdicts = env.verdicts()
        expected = min(_clipped(relative_margin(v.margin, v.scale)) for v in verdicts.values())
        assert ts.reward == expected and isinstance(ts.reward, float)
        rewards.append(ts.reward)
    assert {"no_collision", "connectivity", "bounded"} <= set(env.verdicts())
    assert REWARD_RANGE == (-1.0, 1.0) and all(-1.0 <= r <= 1.0 for r in rewards)
    env.close()


def test_the_reward_is_finite_when_the_run_diverges():
    """A surge force that grows tenfold every 0.4 s: past ``bounded``'s bound (here 20; the judge's divergence, as
    1e9 is by default, without driving MuJoCo to a bad acceleration) the margin is -inf, the reward -1, to the end."""
    document = _document("turning")
    document["duration"] = 2.0
    document["verdicts"] = {"bound": 20.0}
    scenario = parse(document)
    env = DmEnv(scenario)
    ts = env.reset()
    k, rewards, margins = 0, [], []
    while not ts.last():
        tau = np.zeros((scenario.fleet.n, 3))
        tau[:, 0] = min(10.0 ** (k / 40.0), 30.0)
        ts = env.step(tau)
        rewards.append(ts.reward)
        margins.append(env._monitor.margins().get("bounded"))
        k += 1
    assert all(isinstance(r, float) and math.isfinite(r) for r in rewards)
    assert -math.inf in margins and rewards[-1] == -1.0  # bounded failed by infinity; the reward says -1
    assert env.verdicts()["bounded"].margin == -math.inf
    env.close()


def test_a_fault_is_a_reward_of_minus_one():
    env = DmEnv(load(bundled_scenarios()["paper_2014"]).with_duration(1.0))
    env.reset()
    ts = env.step(np.full((8, 3), np.nan))
    assert ts.last() and ts.discount == 0.0 and ts.reward == -1.0
    env.close()


class _Mixin(test_utils.EnvironmentTestMixin):
    """dm_env's own conformance tests, with an action sequence long enough to end two episodes (and start the next:
    the contract around the end of an episode is checked)."""

    scenario_name = "paper_2014"

    def make_object_under_test(self):
        return DmEnv(load(bundled_scenarios()[self.scenario_name]).with_duration(0.2))  # 21 steps an episode

    def make_action_sequence(self):
        for _ in range(50):
            yield self.make_action()

    def test_the_sequence_reaches_the_end_of_an_episode(self):
        self.reset_environment()
        last = 0
        for action in self.make_action_sequence():
            last += self.step_environment(action).last()
        assert last == 2


class DmEnvConformanceTest(_Mixin, absltest.TestCase):
    pass


class DmEnvSaturatedConformanceTest(_Mixin, absltest.TestCase):
    scenario_name = "paper_2014_saturated"  # a bounded action spec


class DmEnvThrustersConformanceTest(_Mixin, absltest.TestCase):
    scenario_name = "paper_2014_thrusters"
