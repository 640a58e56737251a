"""Neighbour queries against a brute-force reference (scipy's pdist), on both sides of the direct/cell-list switch,
and the cell list against the direct checks to the bit."""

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
    monkeypatch.setattr(geometry, "DIRECT_BELOW", 2)  # force the cell list
    cells = pairs_within(q, 2.0), closest_pair(q)
    np.testing.assert_array_equal(direct[0], cells[0])
    assert direct[1] == cells[1]  # the same distance, to the bit, and the same pair


def _direct(q, radius):
    """Every pair (i < j) in lexicographic order, its distance as the loops compute it (math.sqrt of dx^2 + dy^2),
    the pairs within ``radius``, and the closest pair (the first of equal distances)."""
    import math

    n = len(q)
    pairs, best = [], (math.inf, -1, -1)
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = q[i, 0] - q[j, 0], q[i, 1] - q[j, 1]
            d = math.sqrt(dx * dx + dy * dy)
            if d <= radius:
                pairs.append((i, j))
            if d < best[0]:
                best = (d, i, j)
    return np.array(pairs, dtype=np.int64).reshape(-1, 2), best


@pytest.mark.parametrize("layout", ["uniform", "lattice", "clustered", "sparse", "far", "ties"])
def test_the_cell_list_is_the_direct_check_to_the_bit(layout):
    """harness.truth.cells against a plain double loop with the same arithmetic: the same pairs within the radius
    (pairs at exactly the radius included), the same closest distance to the bit and the same pair of equal ones,
    whatever the bound; on a uniform fleet, a perturbed lattice (the bundled `lattice`), clusters, a sparse fleet
    (coarser cells), one far from the origin, and a lattice of exact ties."""
    from harness.truth import cells

    rng = np.random.default_rng(7)
    n = 150
    if layout == "uniform":
        q = rng.uniform(-15, 15, (n, 2))
    elif layout == "lattice":
        q = np.stack(np.meshgrid(np.arange(15) * 1.8, np.arange(10) * 1.8), -1).reshape(-1, 2)
        q = q + rng.normal(0, 0.05, q.shape)
    elif layout == "clustered":
        q = rng.normal(0, 0.3, (n, 2)) + rng.integers(0, 3, (n, 1)) * 40.0
    elif layout == "sparse":
        q = rng.uniform(-5e3, 5e3, (n, 2))
    elif layout == "far":
        q = rng.uniform(-15, 15, (n, 2)) + [3e5, -7e4]
    else:  # exact ties: integer lattice, radius on lattice distances
        q = np.stack(np.meshgrid(np.arange(15.0), np.arange(10.0)), -1).reshape(-1, 2)
    for radius in (0.0, 0.5, 1.0, 2.0, float(np.sqrt(2.0)), 3.7):
        reference, best = _direct(q, radius)
        out = np.empty((len(reference) + 1, 2), dtype=np.int64)
        count = cells.pairs_within(q, len(q), radius, out)
        np.testing.assert_array_equal(out[:count], reference)
        if len(reference):
            assert cells.pairs_within(q, len(q), radius, out[:len(reference) - 1]) == len(reference)  # no room
    for bound in (np.nan, 1e-6, best[0], 1.05 * best[0] + 1e-6, 10.0, 1e9):
        assert cells.closest_pair(q, len(q), bound) == best, bound


def test_the_cell_list_falls_back_to_every_pair_when_it_cannot_bin():
    from harness.truth import cells

    q = np.array([[0.0, 0.0], [1.0, 0.0], [np.nan, 0.0], [0.5, 0.2]] + [[3.0 * k, 5.0] for k in range(40)])
    reference, best = _direct(q, 1.2)  # NaN is within nothing, and closest to nothing
    out = np.empty((100, 2), dtype=np.int64)
    np.testing.assert_array_equal(out[:cells.pairs_within(q, len(q), 1.2, out)], reference)
    assert cells.closest_pair(q, len(q), np.nan) == best


def test_components():
    assert components(5, np.array([[0, 1], [3, 4]])) == [[0, 1], [2], [3, 4]]
    assert components(3, np.zeros((0, 2), int)) == [[0], [1], [2]]


def test_a_bound_prunes_the_closest_pair_search_without_changing_the_answer():
    """Any bound, below, at or above the smallest distance, gives scipy's pdist answer (the cells are made wider
    until a pair is within them)."""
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
