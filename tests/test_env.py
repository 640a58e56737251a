"""The fleet as an environment: driven by hand, or through dm_env, it gives what ``cybership-harness run`` gives."""

from __future__ import annotations

import dataclasses

import json
import os
import subprocess
import sys
import tomllib

import dm_env
import numpy as np
import pytest

from controllers.base import Observations
from harness.loop.dm_env_adapter import TARGET_FIELDS, DmEnv, observations_from
from harness.loop.env import FleetEnv
from harness.loop.controller import make_controller
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import load, parse

DURATION = "2"


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``cybership-harness run paper_2014 --duration 2``, in its own process."""
    out = tmp_path_factory.mktemp("cli") / "run"
    result = subprocess.run([sys.executable, "-m", "harness.cli", "run", "paper_2014", "--duration", DURATION,
                             "--out", str(out), "--no-recording"], capture_output=True, text=True, timeout=300,
                            env=dict(os.environ, MUJOCO_GL="egl"))
    assert result.returncode == 3, result.stderr  # 2 s: region_tracking and bounded not judged yet: inconclusive
    with np.load(out / "trajectory.npz") as npz:
        return {k: npz[k] for k in npz.files}, json.loads((out / "summary.json").read_text())


def _paper():
    return load(bundled_scenarios()["paper_2014"]).with_duration(float(DURATION))


def _assert_same(arrays: dict, trajectory) -> None:
    mine = trajectory.arrays()
    assert set(mine) == set(arrays)
    for key, value in arrays.items():
        np.testing.assert_array_equal(mine[key], value, err_msg=key)  # bit for bit: no tolerance


def test_driving_fleet_env_by_hand_reproduces_the_cli_bit_for_bit(cli_run):
    arrays, _ = cli_run
    scenario = _paper()
    ctrl = make_controller(scenario).controller
    with FleetEnv(scenario) as env:
        obs = env.reset()
        ctrl.reset(env.n, env.control_period)
        steps = 0
        while not env.done:
            assert isinstance(obs, Observations)
            obs = env.step(ctrl.act(obs))
            steps += 1
        assert env.fault is None
        assert steps == env.n_control + 1 == 201  # t = 0, 0.01, ..., 2.0: the last is judged, not integrated
        _assert_same(arrays, env.trajectory())
        assert env.time == 2.0


def test_the_dm_env_adapter_reproduces_the_cli_bit_for_bit(cli_run):
    arrays, summary = cli_run
    scenario = _paper()
    ctrl = make_controller(scenario).controller
    env = DmEnv(scenario)
    n = scenario.fleet.n
    spec = env.observation_spec()
    assert spec["eta"].shape == (n, 3) and spec["in_g"].shape == (n, n) and spec["target"].shape == (len(TARGET_FIELDS),)
    assert env.action_spec().shape == (n, 3)
    ts = env.reset()
    assert ts.first() and ts.reward is None
    for key, s in spec.items():
        s.validate(ts.observation[key])
    ctrl.reset(n, scenario.physics.control_period)
    rewards = []
    while not ts.last():
        ts = env.step(ctrl.act(observations_from(ts.observation)))
        rewards.append(ts.reward)
    assert ts.step_type == dm_env.StepType.LAST and ts.discount == 1.0  # the duration ran out: a truncation
    _assert_same(arrays, env.env.trajectory())
    # the reward is the smallest relative margin (margin / scale, clipped to [-1, 1]) the verdicts would have if the
    # run ended there: at the end, the summary's
    relative = [v["relative_margin"] for v in summary["verdicts"].values()]
    assert rewards[-1] == max(-1.0, min(1.0, min(relative)))
    assert all(b <= a for a, b in zip(rewards, rewards[1:]))  # these margins are running extrema: they never rise
    after = env.step(np.zeros((n, 3)))  # after the last step, dm_env starts a new episode
    assert after.first()
    env.close()


@pytest.mark.parametrize("imperfect", [False, True])
def test_observations_survive_the_dm_env_packing_exactly(imperfect):
    scenario = _paper()
    if imperfect:  # what arrived over delayed, lossy, noisy links is packed too, with its age
        scenario = dataclasses.replace(scenario, links={**scenario.links, "delay": 0.02, "drop_probability": 0.3,
                                                        "eta_sigma": np.array([0.01, 0.01, 0.0])})
    env = FleetEnv(scenario)
    obs = env.reset()
    for _ in range(5):
        obs = env.step(np.zeros((env.n, 3)))
    dm = DmEnv(scenario)
    packed = dm._pack(obs)
    assert set(packed) == set(dm.observation_spec())
    again = observations_from(packed)
    names = ("eta", "nu", "edge_i", "edge_j", "edge_eta", "edge_nu", "edge_in_g", "edge_in_h")
    for name in names + (("edge_age",) if imperfect else ()):
        np.testing.assert_array_equal(getattr(again, name), getattr(obs, name), err_msg=name)
    if imperfect:
        assert not np.array_equal(obs.edge_eta, obs.eta[obs.edge_j])  # the links did change what arrived
    for f in ("t", "q0", "dq0", "ddq0", "dddq0", "psi_d", "dpsi_d", "ddpsi_d", "radius"):
        np.testing.assert_array_equal(getattr(again.target, f), getattr(obs.target, f), err_msg=f)
    assert len(obs.edge_i) > 0
    env.close()


def test_a_fault_ends_the_dm_env_episode_as_a_termination():
    scenario = _paper()
    env = DmEnv(scenario)
    env.reset()
    ts = env.step(np.full((scenario.fleet.n, 3), np.nan))
    assert ts.last() and ts.discount == 0.0 and env.env.fault.kind == "non_finite_tau"
    assert ts.reward == -1.0  # bounded fails with a margin of -inf: the reward is clipped, never -inf
    env.close()


def test_the_environment_hands_out_copies_never_the_simulators_memory():
    env = FleetEnv(_paper())
    obs = env.reset()
    data = env.simulation.data
    for array in (obs.eta, obs.nu, obs.edge_eta, obs.edge_nu):
        assert not np.shares_memory(array, data.qpos) and not np.shares_memory(array, data.qvel)
    obs.eta[:] = 1e6  # a controller scribbling on its observation changes nothing of the physics
    nxt = env.step(np.zeros((env.n, 3)))
    assert np.all(np.abs(nxt.eta[:, :2]) < 10)
    env.close()


def test_steps_outside_an_episode_and_malformed_tau_are_refused():
    env = FleetEnv(_paper().with_duration(0.02))
    for call in (lambda: env.step(np.zeros((8, 3))), env.trajectory, env.metrics):
        with pytest.raises(RuntimeError, match=r"no episode yet: call reset\(\) first"):
            call()
    env.reset()
    with pytest.raises(ValueError, match=r"tau of shape \(8, 2\), expected \(8, 3\)"):
        env.step(np.zeros((8, 2)))
    for _ in range(3):
        env.step(np.zeros((8, 3)))
    assert env.done
    with pytest.raises(RuntimeError, match=r"the episode has ended at t = 0.02 s"):
        env.step(np.zeros((8, 3)))
    env.close()


def _gauss_markov():
    doc = {
        "duration": 1.0, "seed": 1,
        "physics": {"timestep": 0.01},
        "fleet": {"initial_eta": [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]]},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [1.0, 0.0, 0.0]}]}},
        "disturbance": {"kind": "gauss_markov", "sigma": [2.0, 2.0, 0.2], "time_constant": 1.0},
    }
    return parse(doc)


def test_reset_repeats_an_episode_and_a_seed_changes_it():
    env = FleetEnv(_gauss_markov())

    def episode(**kw):
        env.reset(**kw)
        while not env.done:
            env.step(np.tile([1.0, 0.0, 0.0], (2, 1)))
        return env.trajectory().eta.copy()

    first, again, other, same_seed = episode(), episode(), episode(seed=2), episode(seed=1)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, same_seed)  # the scenario's own seed is 1
    assert not np.array_equal(first, other)
    env.close()


def test_observers_see_every_step_before_the_physics_advances():
    class Watch:
        def __init__(self):
            self.steps = []

        def on_step(self, step):
            self.steps.append((step.k, step.t, step.eta.copy(), step.tau.copy(), step.recorded, step.final))

    scenario = _gauss_markov().with_duration(0.25)
    watch = Watch()
    env = FleetEnv(scenario, observers=[watch])
    obs = env.reset()
    tau = np.tile([1.0, 0.5, 0.0], (2, 1))
    while not env.done:
        before = obs.eta.copy()
        obs = env.step(tau)
        assert np.array_equal(watch.steps[-1][2], before)  # the state at t, with the tau applied from t
    assert [s[0] for s in watch.steps] == list(range(26))
    assert [s[1] for s in watch.steps if s[4]] == pytest.approx([0.0, 0.1, 0.2, 0.25])
    np.testing.assert_array_equal(env.trajectory().t, [s[1] for s in watch.steps if s[4]])
    assert [s[5] for s in watch.steps] == [False] * 25 + [True]
    env.close()


def test_a_seeded_episode_reproduces_run_seed_bit_for_bit(tmp_path):
    """The Gauss-Markov disturbance is the one random process: reset(seed=3) is `run --seed 3`."""
    out = tmp_path / "seed3"
    result = subprocess.run([sys.executable, "-m", "harness.cli", "run", "zigzag_gauss_markov", "--duration", "3",
                             "--seed", "3", "--out", str(out), "--no-recording"], capture_output=True, text=True,
                            timeout=300, env=dict(os.environ, MUJOCO_GL="egl"))
    assert result.returncode == 0, result.stderr
    scenario = load(bundled_scenarios()["zigzag_gauss_markov"]).with_duration(3.0)
    ctrl = make_controller(scenario).controller
    with FleetEnv(scenario) as env:
        obs = env.reset(seed=3)
        ctrl.reset(env.n, env.control_period)
        while not env.done:
            obs = env.step(ctrl.act(obs))
        with np.load(out / "trajectory.npz") as npz:
            _assert_same({k: npz[k] for k in npz.files}, env.trajectory())
        obs = env.reset()  # the scenario's own seed: another disturbance, another run
        ctrl.reset(env.n, env.control_period)
        while not env.done:
            obs = env.step(ctrl.act(obs))
        with np.load(out / "trajectory.npz") as npz:
            assert not np.array_equal(env.trajectory().eta, npz["eta"])


def test_the_dm_env_verdicts_and_reward_are_the_runs():
    from harness.loop import runner

    document = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    document["duration"] = 1.0
    document.setdefault("verdicts", {}).update(settle_time=0.2, growth_window=0.5, region_window=0.5)  # all in 1 s
    scenario = parse(document)
    run = runner.execute(scenario)
    assert set(run.verdicts) == {"no_collision", "connectivity", "region_tracking", "bounded"}
    ctrl = make_controller(scenario).controller
    env = DmEnv(scenario)
    ts = env.reset()
    ctrl.reset(scenario.fleet.n, scenario.physics.control_period)
    while not ts.last():
        ts = env.step(ctrl.act(observations_from(ts.observation)))
    np.testing.assert_array_equal(env.env.trajectory().eta, run.trajectory.eta)
    assert ts.reward == max(-1.0, min(1.0, min(v.relative_margin for v in run.verdicts.values())))
    assert {k: (v.passed, v.margin, v.detail) for k, v in env.verdicts().items()} == \
        {k: (v.passed, v.margin, v.detail) for k, v in run.verdicts.items()}
    env.close()


def test_the_dm_env_reward_is_zero_while_no_verdict_applies():
    document = {"duration": 0.5, "physics": {"timestep": 0.01},
                "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
                "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [1.0, 0.0, 0.0]}]}}}
    env = DmEnv(parse(document))  # one vessel, no target, 0.5 s of a 30 s settle time: nothing to judge yet
    env.reset()
    reward = env.step(np.array([[1.0, 0.0, 0.0]])).reward  # nothing held or failed; a float, as reward_spec says
    assert reward == 0.0 and isinstance(reward, float)
    env.close()
