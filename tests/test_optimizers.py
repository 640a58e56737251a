"""Falsification's optimisers (harness/campaigns/optimizers.py): the entry-point registry, the ask/tell interface of
every bundled optimiser on synthetic problems whose failing region is known, the portfolio's corners and its bandit
over signals, and an optimiser from an outside package, installed and run from the command line."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import qmc

from harness.campaigns import falsify, optimizers
from tests.reference import head_on_text

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "sweep_optimizer"
BUNDLED = ("cmaes", "halton", "portfolio", "random", "tpe")


def region(centre, radius, guide=None, deceive=None):
    """A synthetic problem: falsified inside the ball (centre, radius). Its objective is the distance to the ball,
    or with ``deceive`` a misleading one (the distance to that point, never negative); ``guide`` adds the distance
    to the ball as the signal ``warn``."""
    centre = np.asarray(centre, float)

    def evaluate(points, first, generation):
        out = []
        for i, u in enumerate(points):
            inside = float(np.linalg.norm(np.asarray(u) - centre) - radius)
            value = inside if deceive is None else float(np.linalg.norm(np.asarray(u) - deceive)) + 0.05
            out.append(falsify.Evaluation(first + i, generation, np.asarray(u), value, inside < 0,
                                          signals={"warn": inside} if guide else {}))
        return out
    return evaluate


def simulations(done):
    return next((e.index + 1 for e in done if e.falsified), math.inf)


def test_the_bundled_optimizers_are_registered_by_entry_point_and_portfolio_is_the_default():
    assert set(BUNDLED) <= set(optimizers.names())
    rows = {r["name"]: r for r in optimizers.registered()}
    assert rows["portfolio"]["default"] and not rows["cmaes"]["default"]
    assert rows["tpe"]["factory"] == "harness.campaigns.optimizers:TPE"
    assert rows["cmaes"]["distribution"] == "cybership-harness"


def test_an_unknown_or_broken_optimizer_is_one_line_naming_the_option():
    with pytest.raises(optimizers.OptimizerError, match=r"^--optimizer: no optimizer named 'cmae' is registered "
                       r"\(did you mean 'cmaes'\?\); registered: .*portfolio"):
        optimizers.make("cmae", 2, seed=0, budget=10)

    class Wrong:
        def ask(self):
            return [np.zeros(3)]

        def tell(self, points, values):
            pass

    with pytest.raises(optimizers.OptimizerError, match="gave a point of 3 coordinates; the search has 2"):
        falsify.search(region([0.5, 0.5], 0.1), 2, budget=5, optimizer=Wrong())

    class Empty(Wrong):
        def ask(self):
            return []

    with pytest.raises(optimizers.OptimizerError, match="gave no points"):
        falsify.search(region([0.5, 0.5], 0.1), 2, budget=5, optimizer=Empty())


@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_optimizer_is_deterministic_stays_in_the_cube_and_respects_the_budget(name):
    problem = region([0.3, 0.7, 0.5], 0.01)  # almost nowhere: the whole budget is spent
    a = falsify.search(problem, 3, budget=23, optimizer=name, seed=4, minimise=True)
    b = falsify.search(problem, 3, budget=23, optimizer=name, seed=4, minimise=True)
    c = falsify.search(problem, 3, budget=23, optimizer=name, seed=5, minimise=True)
    assert len(a) == 23  # 23 is no whole number of generations: the last is cut, and told what ran
    assert [e.u.tolist() for e in a] == [e.u.tolist() for e in b]
    assert [e.u.tolist() for e in a] != [e.u.tolist() for e in c]
    assert all(((e.u >= 0) & (e.u <= 1)).all() for e in a)


def test_halton_fills_the_cube_more_evenly_than_random_points():
    def points(name):
        return np.array([e.u for e in falsify.search(region([2, 2], 0.1), 2, budget=64, optimizer=name, seed=1,
                                                     minimise=True)])
    # the centred L2 discrepancy (scipy): a scrambled Halton set of 64 is far below the expected value of uniform
    # points, ~ 0.0029 / 64 ** 0.5 for d = 2 against ~ 0.0005 for Halton (Owen, 1998)
    assert qmc.discrepancy(points("halton")) < 0.5 * qmc.discrepancy(points("random"))


def test_the_portfolio_tries_four_corners_first_interleaved_with_halton_points():
    done = falsify.search(region([9, 9], 0.1), 2, budget=8, optimizer="portfolio", seed=0, minimise=True)
    corners = [tuple(e.u) for e in done[0::2]]
    assert sorted(corners) == [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0)]  # in two dimensions: every corner
    assert all(((e.u > 0) & (e.u < 1)).all() for e in done[1::2])  # Halton points: inside
    done = falsify.search(region([9] * 5, 0.1), 5, budget=8, optimizer="portfolio", seed=3, minimise=True)
    assert len({tuple(e.u) for e in done[0::2]}) == 4 and all(set(e.u) <= {0.0, 1.0} for e in done[0::2])
    # so a failure at a corner of two dimensions (the strongest disturbance on both axes) is found within 7
    for seed in range(10):
        done = falsify.search(region([1, 0], 0.2), 2, budget=100, optimizer="portfolio", seed=seed)
        assert simulations(done) <= 7


def test_the_portfolio_beats_random_search_on_an_interior_region():
    # the failing disc of tests/test_falsify.py (area 0.0113): random's median is about ln 2 / area = 61
    sims = [simulations(falsify.search(region([0.85, 0.8], 0.06), 2, budget=150, optimizer="portfolio", seed=s))
            for s in range(10)]
    assert max(sims) <= 150 and np.median(sims) < 0.5 * math.log(2) / (math.pi * 0.06**2)


def test_a_guide_that_warns_leads_the_portfolio_where_the_objective_misleads():
    # The objective leads to the far side of the box (its minimum, +0.05, never fails); the failure is a disc on
    # an edge, not at a corner; the guide (the distance to it) warns. With the guide, the bandit gives the
    # generations to the guide's local search, which improves; without it, the search sits at the decoy.
    fail, decoy = [0.5, 0.95], np.array([0.5, 0.05])
    guided = [simulations(falsify.search(region(fail, 0.05, guide=True, deceive=decoy), 2, budget=120,
                                         optimizer="portfolio", seed=s)) for s in range(10)]
    blind = [simulations(falsify.search(region(fail, 0.05, deceive=decoy), 2, budget=120, optimizer="portfolio",
                                        seed=s)) for s in range(10)]
    # measured: guided 9 of 10 within the budget, unguided 2
    assert sum(s <= 120 for s in guided) >= 8 and sum(s <= 120 for s in blind) <= 3, (guided, blind)


def test_tpe_a_model_based_search_beats_random_on_an_interior_region():
    sims = [simulations(falsify.search(region([0.85, 0.8], 0.06), 2, budget=150, optimizer="tpe", seed=s))
            for s in range(10)]
    assert sum(s <= 150 for s in sims) >= 9 and np.median(sims) < math.log(2) / (math.pi * 0.06**2)


# --- an optimiser from an outside package, installed, from the command line --------------------------------------


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory):
    """examples/sweep_optimizer built and installed (pip, no network) into a folder of its own, on PYTHONPATH."""
    target = tmp_path_factory.mktemp("site")
    built = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--no-index",
         "--target", str(target), str(EXAMPLE)], capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout + built.stderr
    return target


def _cli(*args, pythonpath):
    env = dict(os.environ, MUJOCO_GL="egl",
               PYTHONPATH=os.pathsep.join([str(pythonpath), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    return subprocess.run([sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=900)


@pytest.mark.slow  # builds and installs the example plugin, and falsifies on a local Dask cluster
def test_an_installed_optimizer_runs_by_its_entry_point_name_from_the_cli(plugin_path, tmp_path):
    listed = _cli("optimizers", pythonpath=plugin_path)
    assert "sweep      sweep_optimizer:make  [cybership-sweep-optimizer 0.1.0]" in listed.stdout, listed.stdout
    (tmp_path / "head_on.toml").write_text(head_on_text(6.0))
    (tmp_path / "problem.toml").write_text('name = "p"\nscenario = "head_on.toml"\nseed = 0\n\n[[vary]]\n'
                                           'key = "fleet.initial_eta"\noffset = [1.0, 0.3, 0.0]\n')
    proc = _cli("falsify", str(tmp_path / "problem.toml"), "--out", str(tmp_path / "o"), "--optimizer", "sweep",
                "--budget", "8", "--workers", "1", pythonpath=plugin_path)
    assert proc.returncode in (0, 1), proc.stderr
    result = json.loads((tmp_path / "o" / "falsification.json").read_text())
    assert result["optimizer"]["name"] == "sweep"
    assert result["optimizer"]["distribution"] == "cybership-sweep-optimizer 0.1.0"
    assert result["optimizer"]["grid"].startswith("3, 5, 9")
    # the sweep's first generation is the grid's outermost points: with 4 free coordinates of 6 (the offsets of
    # vessels 1 and 2 in x and y; the headings' offsets are of zero width), coordinates of 0 or 1 only
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "o" / "evaluations.parquet").to_pylist()
    assert len(table) >= 4 and result["free_dimensions"] == [0, 1, 3, 4]
    unknown = _cli("falsify", str(tmp_path / "problem.toml"), "--out", str(tmp_path / "u"), "--optimizer", "swep",
                   pythonpath=plugin_path)
    assert unknown.returncode == 2 and unknown.stderr.strip().splitlines() == [
        "error: --optimizer: no optimizer named 'swep' is registered (did you mean 'sweep'?); registered: cmaes, "
        "halton, portfolio, random, sweep, tpe (cybership-harness optimizers)"]
    assert not (tmp_path / "u").exists()
