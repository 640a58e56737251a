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

    class NotFinite(Wrong):
        def ask(self):
            return [np.array([0.5, np.nan])]

    with pytest.raises(optimizers.OptimizerError, match="^--optimizer mine: its ask\\(\\) gave a point that is not finite"):
        falsify.search(region([0.5, 0.5], 0.1), 2, budget=5, optimizer=NotFinite(), name="mine")

    class Raises(Wrong):
        def ask(self):
            return [np.array([0.5, 0.5])]

        def tell(self, points, values):
            raise RuntimeError("a bug of the plugin's\nsecond line")

    with pytest.raises(optimizers.OptimizerError) as error:
        falsify.search(region([0.9, 0.9], 0.01), 2, budget=5, optimizer=Raises(), name="mine")
    assert str(error.value) == ("--optimizer mine: its tell() raised RuntimeError: a bug of the plugin's after 1 "
                                "simulations (evaluations.parquet keeps them)")


@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_optimizer_searches_one_dimension(name):
    # pycma cannot run a bounded search in one dimension: cmaes (and the portfolio's local searches) add a dummy
    def near(points, first, generation):  # a minimum at 0.3 that never falsifies: the whole budget is spent
        return [falsify.Evaluation(first + k, generation, np.asarray(u), abs(float(u[0]) - 0.3) + 0.01, False)
                for k, u in enumerate(points)]
    done = falsify.search(near, 1, budget=120, optimizer=name, seed=1)
    assert len(done) == 120 and all(e.u.shape == (1,) for e in done)
    assert min(e.objective for e in done) < 0.02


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


def test_the_portfolio_is_random_search_with_two_corners_at_the_end_of_its_first_generation():
    lam = optimizers.population(2)  # 6
    far = region([9, 9], 0.1)  # never falsified
    mine = [e.u for e in falsify.search(far, 2, budget=100, optimizer="portfolio", seed=3, minimise=True)]
    baseline = [e.u for e in falsify.search(far, 2, budget=100, optimizer="random", seed=3, minimise=True)]
    assert all(set(u) <= {0.0, 1.0} for u in mine[lam - 2:lam]) and not np.array_equal(mine[lam - 2], mine[lam - 1])
    # the rest is random's own stream, shifted by the two corners (common random numbers), until the local searches
    # take every other generation after a quarter of the budget: 25 points, so from the 6th generation (31st point)
    assert np.array_equal(np.array(mine[:lam - 2] + mine[lam:5 * lam]), np.array(baseline[:5 * lam - 2]))
    assert not np.array_equal(mine[5 * lam], baseline[5 * lam - 2])


def test_the_portfolio_costs_random_search_at_most_its_two_corners_while_it_explores():
    # before the local searches begin (a quarter of the budget, at least two generations), the portfolio's first
    # failure is random's, two later when it came after the corners: worked out seed by seed
    lam, budget = optimizers.population(2), 150
    explore = max(2 * lam, budget // 4)
    problem = region([0.85, 0.8], 0.06)  # area 0.0113
    checked = 0
    for seed in range(20):
        r = simulations(falsify.search(problem, 2, budget=budget, optimizer="random", seed=seed))
        if r + 2 <= explore:
            checked += 1
            mine = simulations(falsify.search(problem, 2, budget=budget, optimizer="portfolio", seed=seed))
            assert mine == (r if r <= lam - 2 else r + 2), (seed, r, mine)
    assert checked >= 5
    # and a failure at a corner of the box is met at the end of the first generation when it is one of the two
    for seed in range(10):
        done = falsify.search(region([1, 0], 0.2), 2, budget=100, optimizer="portfolio", seed=seed)
        if any(np.array_equal(e.u, [1.0, 0.0]) for e in done[lam - 2:lam]):
            assert simulations(done) <= lam


def test_a_guide_that_warns_leads_the_portfolio_where_the_objective_misleads():
    # The objective leads to the far side of the box (its minimum, +0.05, never fails); the failure is a small disc
    # on an edge (radius 0.02, area 0.0013: random search needs about 550 simulations), not at a corner; the guide
    # (the distance to it) warns. With the guide, the bandit gives the local generations to the guide's search,
    # which improves; without it, they sit at the decoy, and only the uniform generations can find it.
    fail, decoy = [0.5, 0.95], np.array([0.5, 0.05])

    def runs(optimizer, guide):
        return [simulations(falsify.search(region(fail, 0.02, guide=guide, deceive=decoy), 2, budget=200,
                                           optimizer=optimizer, seed=s)) for s in range(10)]
    guided, blind, uniform = runs("portfolio", True), runs("portfolio", False), runs("random", False)
    # measured: guided 9 of 10 within the budget, unguided 3, random 3
    found = lambda sims: sum(s <= 200 for s in sims)  # noqa: E731
    assert found(guided) >= 8 and found(blind) <= 4 and found(uniform) <= 4, (guided, blind, uniform)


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
    # 4 free coordinates of 6: the offsets of vessels 1 and 2 in x and y (the headings' offsets are of zero width)
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "o" / "evaluations.parquet").to_pylist()
    assert len(table) >= 4 and result["free_dimensions"] == [0, 1, 3, 4]
    unknown = _cli("falsify", str(tmp_path / "problem.toml"), "--out", str(tmp_path / "u"), "--optimizer", "swep",
                   pythonpath=plugin_path)
    assert unknown.returncode == 2 and unknown.stderr.strip().splitlines() == [
        "error: --optimizer: no optimizer named 'swep' is registered (did you mean 'sweep'?); registered: cmaes, "
        "halton, portfolio, random, sweep, tpe (cybership-harness optimizers)"]
    assert not (tmp_path / "u").exists()
