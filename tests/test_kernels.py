"""The compiled per-step work (harness/truth/state.py, harness/loop/observe.py,
harness/judge/measures.py, harness/truth/native_kernel.py) against independent computations, and
numba's on-disk cache: a second process loads, it does not compile."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist, squareform

from harness.judge.measures import measure_step
from harness.truth.state import all_finite, any_nonzero, fleet_state
from harness.loop.neighbours import InformationStructure


@pytest.mark.parametrize("n", [1, 2, 8, 20, 40, 200])
@pytest.mark.parametrize("R, r", [(3.0, 2.0), (None, 2.0), (3.0, None), (None, None)])
def test_observations_hold_exactly_the_pairs_in_g_or_within_r(n, R, r):
    """Against scipy's KD-tree and dense distances: the union of G (t = 0) and H(t), both directions, the
    neighbour's own eta and nu, and the flags."""
    rng = np.random.default_rng(n)
    q0 = rng.uniform(0, 2 * np.sqrt(n), (n, 2))
    info = InformationStructure(q0, R, r)
    eta = np.c_[q0 + rng.normal(0, 0.5, (n, 2)), rng.uniform(-3, 3, n)]
    nu = rng.normal(size=(n, 3))
    obs = info.observe(1.0, eta, nu, None)
    g = set() if R is None else {tuple(p) for p in cKDTree(q0).query_pairs(R)}
    d = squareform(pdist(eta[:, :2])) if n > 1 else np.zeros((1, 1))
    h = set() if r is None else {(i, j) for i in range(n) for j in range(i + 1, n) if d[i, j] <= r}
    expected = {(i, j) for i, j in g | h} | {(j, i) for i, j in g | h}
    got = set(zip(obs.edge_i.tolist(), obs.edge_j.tolist()))
    assert got == expected and len(obs.edge_i) == len(expected)
    for e, (i, j) in enumerate(zip(obs.edge_i, obs.edge_j)):
        key = (min(i, j), max(i, j))
        assert obs.edge_in_g[e] == (key in g) and obs.edge_in_h[e] == (key in h)
        assert np.array_equal(obs.edge_eta[e], eta[j]) and np.array_equal(obs.edge_nu[e], nu[j])


def test_the_judges_measures_equal_numpy():
    rng = np.random.default_rng(3)
    n = 9
    eta, nu, tau = rng.normal(size=(n, 3)) * 4, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 50
    q0 = np.array([0.5, -0.2])
    g = np.array([[0, 1], [0, 4], [2, 7], [5, 8]])
    w = 7  # the window of bounded this step falls in, of 30 (the 3 K fine windows)
    first, far, env = np.full(n, np.nan), np.full(n, -np.inf), np.zeros((30, n, 6))
    when, env_when = np.full(n, np.nan), np.full((30, n, 6), np.nan)
    finite, dmin, i, j, link, k, largest = measure_step(eta, nu, tau, q0, True, g, True, 2.0, True, w, first, 7.5,
                                                         far, env, when, env_when)
    d = squareform(pdist(eta[:, :2]))
    np.fill_diagonal(d, np.inf)
    assert finite and dmin == pytest.approx(d.min(), abs=1e-14) and d[i, j] == dmin and i < j
    lengths = np.linalg.norm(eta[g[:, 0], :2] - eta[g[:, 1], :2], axis=1)
    assert k == int(np.argmax(lengths)) and link == pytest.approx(lengths.max(), abs=1e-14)
    dist = np.linalg.norm(eta[:, :2] - q0, axis=1)
    np.testing.assert_allclose(far, dist, atol=1e-14)
    np.testing.assert_array_equal(np.isnan(first), dist > 2.0)
    assert np.all(first[dist <= 2.0] == 7.5)
    assert largest == max(np.abs(eta[:, :2]).max(), np.abs(nu).max(), np.abs(tau).max())
    np.testing.assert_array_equal(env[w], np.abs(np.c_[nu, tau]))
    assert not np.delete(env, w, axis=0).any()  # the other windows untouched
    assert np.all(when == 7.5) and np.all(env_when[w] == 7.5) and np.isnan(np.delete(env_when, w, axis=0)).all()
    # a later step: the times move only where a maximum rose (a tie keeps the first time)
    eta2, nu2, tau2 = eta.copy(), nu.copy(), tau.copy()
    eta2[3, :2] = q0 + 1.5 * (eta[3, :2] - q0)  # vessel 4 farther from q0, the others where they were
    nu2[2, 0] = 2 * nu[2, 0] + np.sign(nu[2, 0])  # vessel 3's |u| larger
    measure_step(eta2, nu2, tau2, q0, True, g, True, 2.0, True, w, first, 7.6, far, env, when, env_when)
    expected = np.full(n, 7.5)
    expected[3] = 7.6
    np.testing.assert_array_equal(when, expected)
    expected = np.full((n, 6), 7.5)
    expected[2, 0] = 7.6
    np.testing.assert_array_equal(env_when[w], expected)
    # the next window: its own envelopes, from its first step; the earlier window's stay
    measure_step(eta, 0.5 * nu, tau, q0, True, g, True, 2.0, True, w + 1, first, 7.7, far, env, when, env_when)
    np.testing.assert_array_equal(env[w + 1], np.abs(np.c_[0.5 * nu, tau]))
    assert np.all(env_when[w + 1] == 7.7) and env[w, 2, 0] == abs(nu2[2, 0])
    tau[4, 1] = np.nan
    assert not measure_step(eta, nu, tau, q0, True, g, True, 2.0, True, w, first, 8.0, far, env, when, env_when)[0]


def test_the_fleet_state_and_the_checks_of_a_step():
    rng = np.random.default_rng(5)
    qpos, qvel = rng.normal(size=12), rng.normal(size=12)
    idx = np.arange(12).reshape(4, 3)
    eta, nu, bad = np.empty((4, 3)), np.empty((4, 3)), np.empty(4, dtype=np.int64)
    count = fleet_state(qpos, qvel, idx, idx, eta, nu, bad)
    psi = qpos[2::3]
    c, s = np.cos(psi), np.sin(psi)
    xd, yd = qvel[0::3], qvel[1::3]
    np.testing.assert_allclose(nu, np.c_[c * xd + s * yd, -s * xd + c * yd, qvel[2::3]], atol=1e-15)
    np.testing.assert_array_equal(eta, qpos.reshape(4, 3))
    assert count == 0
    qvel[4] = np.inf
    assert fleet_state(qpos, qvel, idx, idx, eta, nu, bad) == 1 and bad[0] == 1
    tau = np.ones((3, 3))
    assert all_finite(tau)
    tau[2, 1] = -np.inf
    assert not all_finite(tau)
    counts = np.zeros(8, dtype=np.int32)
    assert not any_nonzero(counts[::2])
    counts[6] = 1
    assert any_nonzero(counts[::2])


_PROBE = """
import json, os
os.environ["MUJOCO_GL"] = "disable"
from harness.loop import runner
from harness.scenarios.scenario import load
from harness.resources import bundled_scenarios
from harness.truth import native_kernel, allocation, thrusters_compiled
from harness.judge.measures import judge_step
from harness.loop.native import periods_for
from harness.loop.observe import observe_edges
from harness.truth.state import all_finite, any_nonzero, fleet_state
from controllers import region_tracking_kernel
result = runner.execute(load(bundled_scenarios()["paper_2014"]).with_duration(0.05))
ship = runner.execute(load(bundled_scenarios()["slow_thrusters_waves"]).with_duration(0.05), loop="python")  # waves
assert ship.metrics["hydrodynamics_backend"] == "native"
assert result.timing["loop"] == "native" and ship.timing["loop"] == "python"  # both loops' kernels
KERNELS = (observe_edges, judge_step, fleet_state, all_finite, any_nonzero, region_tracking_kernel.step,
           periods_for(region_tracking_kernel.vessel_step),  # (vessel_step is compiled into it)
           native_kernel.compiled_layout, allocation.allocate)
print(json.dumps({"backend": result.metrics["hydrodynamics_backend"],
                  "callback_hits": native_kernel.passive.cache_hits,
                  "hits": {f.__name__: sum(f.stats.cache_hits.values()) for f in KERNELS},
                  "misses": {f.__name__: sum(f.stats.cache_misses.values()) for f in KERNELS}}))
"""


@pytest.mark.slow  # two fresh processes, each loading every kernel
def test_a_second_process_loads_every_kernel_from_numbas_disk_cache(tmp_path):
    """The first process with an empty cache compiles (misses); the second loads everything (hits, no misses). The
    callback's cached object holds its body (``apply`` and the maps it calls), so the callback's own
    hits cover them; the allocation's is counted itself (its active set inside it)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), XDG_CACHE_HOME=str(tmp_path / "cache"))

    def probe():
        out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-2000:]
        return json.loads(out.stdout.strip().splitlines()[-1])

    first, second = probe(), probe()
    assert first["backend"] == second["backend"] == "native"
    assert first["callback_hits"] == 0 and all(v >= 1 for v in first["misses"].values()), first
    assert second["callback_hits"] == 1, second  # the passive callback (the thrusters' forces are in it)
    assert all(v >= 1 for v in second["hits"].values()) and not any(second["misses"].values()), second


_BLAS_PROBE = r"""
import json, sys
import numpy as np
from numba import njit
from harness.loop import runner
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import load
result = runner.execute(load(bundled_scenarios()["paper_2014"]).with_duration(1.0))
after_run = {"scipy.linalg": "scipy.linalg" in sys.modules, "cython_blas": "scipy.linalg.cython_blas" in sys.modules}
from numba.np import arraymath

@njit
def dot(a, b):
    return np.dot(a, b)

a = np.arange(12.0).reshape(3, 4)
compiled = dot(a, a.T)
import scipy.linalg
from scipy.linalg import cython_blas
print(json.dumps({"status": result.status, **after_run, "have_blas": arraymath._HAVE_BLAS,
                  "dot": bool(np.array_equal(compiled, a @ a.T)), "expm": float(scipy.linalg.expm(np.eye(2))[0, 0]),
                  "same_module": cython_blas is sys.modules["scipy.linalg.cython_blas"]}))
"""


def test_numba_starts_without_scipy_linalg_and_blas_still_works(tmp_path):
    """harness.truth.blas: a run in a fresh process loads numba's target without importing scipy.linalg (0.4 s of a
    warm run); numba still sees BLAS, a compiled np.dot gives numpy's product, and scipy.linalg imported afterwards
    works and shares the one cython_blas module."""
    env = dict(os.environ, MUJOCO_GL="egl")
    out = subprocess.run([sys.executable, "-c", _BLAS_PROBE], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got == {"status": got["status"], "scipy.linalg": False, "cython_blas": True, "have_blas": True,
                   "dot": True, "expm": pytest.approx(np.e, rel=1e-12), "same_module": True}, got
