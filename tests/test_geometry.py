"""Neighbour queries against a brute-force reference (scipy's pdist), on both sides of the direct/KD-tree switch."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import pdist, squareform

from harness.truth import geometry
from harness.truth.geometry import DIRECT_BELOW, closest_pair, components, pairs_within


def _reference_pairs(q, radius):
    d = squareform(pdist(q))
    i, j = np.nonzero(np.triu(d <= radius, 1))
    return np.stack([i, j], axis=1)


@pytest.mark.parametrize("n", [2, 3, 8, DIRECT_BELOW - 1, DIRECT_BELOW, 100, 700])
@pytest.mark.parametrize("seed", [0, 1])
def test_pairs_and_the_closest_pair_match_brute_force(n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.0, 1.0, size=(n, 2)) * np.sqrt(n) * 1.5  # about 2-3 neighbours each within 2 m
    for radius in (0.5, 2.0, 3.0):
        np.testing.assert_array_equal(pairs_within(q, radius), _reference_pairs(q, radius))
    d = squareform(pdist(q))
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    dmin, a, b = closest_pair(q)
    assert dmin == pytest.approx(d[i, j], rel=1e-14) and (a, b) == (min(i, j), max(i, j))


def test_the_two_paths_agree_where_they_meet(monkeypatch):
    rng = np.random.default_rng(3)
    q = rng.uniform(-6, 6, size=(DIRECT_BELOW - 1, 2))  # the direct path
    direct = pairs_within(q, 2.0), closest_pair(q)
    monkeypatch.setattr(geometry, "DIRECT_BELOW", 2)  # force the KD-tree
    tree = pairs_within(q, 2.0), closest_pair(q)
    np.testing.assert_array_equal(direct[0], tree[0])
    assert direct[1][1:] == tree[1][1:] and direct[1][0] == pytest.approx(tree[1][0], rel=1e-14)


def test_components():
    assert components(5, np.array([[0, 1], [3, 4]])) == [[0, 1], [2], [3, 4]]
    assert components(3, np.zeros((0, 2), int)) == [[0], [1], [2]]


def test_a_bound_prunes_the_closest_pair_search_without_changing_the_answer():
    """Any bound, below, at or above the smallest distance, gives scipy's pdist answer (the search is repeated
    without it when no pair is within it)."""
    from scipy.spatial.distance import pdist, squareform

    from harness.truth.geometry import closest_pair

    rng = np.random.default_rng(11)
    for _ in range(20):
        n = int(rng.integers(33, 300))
        q = rng.uniform(0, 30, (n, 2))
        d = squareform(pdist(q))
        np.fill_diagonal(d, np.inf)
        for bound in (None, 0.01, d.min(), 1.05 * d.min(), 100.0):
            dmin, i, j = closest_pair(q, bound=bound)
            assert dmin == pytest.approx(d.min(), abs=1e-12) and d[i, j] == pytest.approx(d.min(), abs=1e-12) and i < j
