"""Determinism: the same scenario and seed give a bit-identical ``trajectory.npz`` and ``summary.json``, run after run,
in one process or in two; another seed changes the Gauss-Markov disturbance and so the run.

The closed loop is exercised (the paper's fleet, the adaptive controller with its RBF network, a Gauss-Markov
disturbance), since it has the most state to get wrong. Timings, which no two runs share, are in ``timing.json``.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from harness.loop import runner
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import parse

DISTURBANCE = {"kind": "gauss_markov", "mean": [0.2, 0.0, 0.0], "sigma": [1.0, 1.0, 0.1], "time_constant": 2.0,
               "period": 0.1}


def _document(seed: int) -> dict:
    doc = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    doc.update(duration=1.0, seed=seed, name=f"determinism_{seed}")
    doc["disturbance"] = dict(DISTURBANCE)
    return doc


def _toml(doc: dict) -> str:
    """A scenario document as TOML (only the value types this one holds)."""
    def value(v):
        if isinstance(v, bool):
            return str(v).lower()
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    top = [f"{k} = {value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    tables = [f"[{k}]\n" + "\n".join(f"{kk} = {value(vv)}" for kk, vv in v.items())
              for k, v in doc.items() if isinstance(v, dict)]
    return "\n".join(top) + "\n" + "\n".join(tables) + "\n"


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _cli_run(path, out):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    run = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(path), "--out", str(out), "--no-recording"],
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode in (0, 1, 3), run.stderr
    return out


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    """Three runs, each in its own process: seed 1 twice, seed 2 once."""
    base = tmp_path_factory.mktemp("determinism")
    runs = {}
    for label, seed in (("a", 1), ("b", 1), ("c", 2)):
        path = base / f"{label}.toml"
        doc = _document(seed)
        doc["name"] = "determinism"  # the same name, so that the summaries may be compared byte for byte
        path.write_text(_toml(doc))
        runs[label] = _cli_run(path, base / label)
    return runs


def test_the_toml_writer_round_trips():
    doc = _document(1)
    assert tomllib.loads(_toml(doc)) == doc


def test_two_processes_give_bit_identical_files(cli_runs):
    a, b = cli_runs["a"], cli_runs["b"]
    for name in ("trajectory.npz", "summary.json"):
        assert _sha(a / name) == _sha(b / name), f"{name} differs between two processes with the same seed"
    summary = json.loads((a / "summary.json").read_text())
    assert "wall_time_s" not in json.dumps(summary)  # timings are kept apart, in timing.json
    assert json.loads((a / "timing.json").read_text())["wall_time_s"] > 0


def test_another_seed_changes_the_disturbance_and_the_run(cli_runs):
    a, c = np.load(cli_runs["a"] / "trajectory.npz"), np.load(cli_runs["c"] / "trajectory.npz")
    assert _sha(cli_runs["a"] / "trajectory.npz") != _sha(cli_runs["c"] / "trajectory.npz")
    # the disturbance moves the vessels by more than rounding: 1 N of noise over 1 s on a 23.8 kg hull
    assert np.max(np.abs(a["eta"] - c["eta"])) > 1e-5
    np.testing.assert_array_equal(a["t"], c["t"])  # same sampling: the difference is the disturbance


def test_one_process_gives_the_same_files_as_another(cli_runs, tmp_path):
    """In this (pytest) process, which has run other simulations before: the same bytes as the CLI's processes."""
    doc = _document(1)
    doc["name"] = "determinism"
    result = runner.execute(parse(doc))
    result.trajectory.save(tmp_path / "trajectory.npz")
    again = runner.execute(parse(doc))
    again.trajectory.save(tmp_path / "again.npz")
    assert _sha(tmp_path / "trajectory.npz") == _sha(tmp_path / "again.npz") == _sha(cli_runs["a"] / "trajectory.npz")
    assert result.summary() == again.summary() == json.loads((cli_runs["a"] / "summary.json").read_text())


def test_the_trajectory_file_reads_back_exactly(tmp_path):
    rng = np.random.default_rng(0)
    traj = runner.Trajectory(rng.random(5), rng.random((5, 2, 3)), rng.random((5, 2, 3)), rng.random((5, 2, 3)),
                             rng.random((5, 2)))
    traj.save(tmp_path / "t.npz")
    with np.load(tmp_path / "t.npz") as back:
        assert sorted(back.files) == ["eta", "nu", "q0", "t", "tau"]
        for key, array in traj.arrays().items():
            np.testing.assert_array_equal(back[key], array)


def test_seed_on_the_command_line_and_the_run_folder_reproduces_the_run(tmp_path):
    """``--seed`` changes the disturbance; the folder's scenario.toml records it and runs to the same bytes."""
    _cli_args = ("zigzag_gauss_markov", "--duration", "3", "--no-recording")
    runs = {}
    for label, extra in (("file", ()), ("seed3", ("--seed", "3")), ("seed7", ("--seed", "7"))):
        out = tmp_path / label
        proc = subprocess.run([sys.executable, "-m", "harness.cli", "run", *_cli_args, *extra, "--out", str(out)],
                              capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"}, timeout=600)
        assert proc.returncode == 0, proc.stderr
        runs[label] = out
    assert tomllib.loads((runs["seed3"] / "scenario.toml").read_text())["seed"] == 3
    assert _sha(runs["seed7"] / "trajectory.npz") == _sha(runs["file"] / "trajectory.npz")  # the file's seed is 7
    assert _sha(runs["seed3"] / "trajectory.npz") != _sha(runs["file"] / "trajectory.npz")
    again = _cli_run(runs["seed3"] / "scenario.toml", tmp_path / "again")
    assert _sha(again / "trajectory.npz") == _sha(runs["seed3"] / "trajectory.npz")


def test_a_bad_seed_is_refused():
    from harness.scenarios.scenario import ScenarioError

    scenario = parse(_document(1))
    with pytest.raises(ScenarioError, match=r"seed: expected an integer >= 0, got -1"):
        scenario.with_seed(-1)
    assert scenario.with_seed(5).seed == 5
