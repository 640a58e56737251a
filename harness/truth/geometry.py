"""Geometry of a fleet's positions: pairs within a radius, the closest pair, connected components.

Plain geometry on the measured positions q_i (N, 2), shared by the information structure (:mod:`harness.loop.neighbours`),
the scenario's conditions (:mod:`harness.scenarios.conditions`) and the judge (:mod:`harness.judge.verdicts`). It imports nothing of
the code under test.
"""

from __future__ import annotations

import numpy as np


# Below this many vessels, every pair is checked directly (N (N - 1) / 2 <= 528 distances, cheaper than building a
# KD-tree); from it on, a KD-tree, so that the cost grows as N log N. Both give the same pairs (tests/test_neighbours.py).
DIRECT_BELOW = 33
_TRIU: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _every_pair(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair (i < j, lexicographic order) of a small fleet and its distance ||q_i - q_j||."""
    n = len(q)
    if n not in _TRIU:
        _TRIU[n] = np.triu_indices(n, 1)
    i, j = _TRIU[n]
    d = q[i] - q[j]
    return i, j, np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


def pairs_within(q: np.ndarray, radius: float) -> np.ndarray:
    """Unordered pairs (i < j) with ||q_i - q_j|| <= radius, (K, 2), in lexicographic order: directly below
    :data:`DIRECT_BELOW` vessels, else by a KD-tree, O(N log N)."""
    q = np.asarray(q, float)
    if len(q) < 2:
        return np.zeros((0, 2), dtype=int)
    if len(q) < DIRECT_BELOW:
        i, j, dist = _every_pair(q)
        keep = dist <= radius
        return np.stack([i[keep], j[keep]], axis=1)
    from scipy.spatial import cKDTree

    pairs = cKDTree(q).query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=int)
    i, j = np.minimum(pairs[:, 0], pairs[:, 1]).astype(np.int64), np.maximum(pairs[:, 0], pairs[:, 1]).astype(np.int64)
    keys = np.sort(i * len(q) + j)  # lexicographic (i, j) as one integer sort
    return np.stack([keys // len(q), keys % len(q)], axis=1)


def closest_pair(q: np.ndarray, bound: float | None = None) -> tuple[float, int, int]:
    """The smallest ||q_i - q_j|| and its pair (i < j): directly below :data:`DIRECT_BELOW` vessels, else by a
    KD-tree nearest-neighbour query, O(N log N). ``bound`` (m), a guess at least the smallest distance, narrows the
    search to the pairs within it (the answer is the same: when no pair is within it, every vessel's nearest
    neighbour is queried)."""
    if len(q) < DIRECT_BELOW:
        i, j, dist = _every_pair(np.asarray(q, float))
        k = int(np.argmin(dist))
        return float(dist[k]), int(i[k]), int(j[k])
    from scipy.spatial import cKDTree

    tree = cKDTree(q)
    if bound is not None:  # the pairs within the bound (few, when it is just above the smallest distance)
        pairs = tree.query_pairs(bound, output_type="ndarray")
        if len(pairs):
            d = q[pairs[:, 0]] - q[pairs[:, 1]]
            dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
            k = int(np.argmin(dist))
            i, j = int(pairs[k, 0]), int(pairs[k, 1])
            return float(dist[k]), min(i, j), max(i, j)
    dist, idx = tree.query(q, k=2)  # no bound, or no pair within it
    i = int(np.argmin(dist[:, 1]))
    j = int(idx[i, 1])
    return float(dist[i, 1]), min(i, j), max(i, j)


def components(n: int, edges: np.ndarray) -> list[list[int]]:
    """Connected components of an undirected graph on 0..n-1, each sorted, ordered by their smallest vertex."""
    parent = list(range(n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for i, j in np.asarray(edges, dtype=int).reshape(-1, 2):
        parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return sorted(groups.values(), key=lambda g: g[0])
