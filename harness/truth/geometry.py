"""Geometry of a fleet's positions: pairs within a radius, the closest pair, connected components.

Plain geometry on the measured positions q_i (N, 2), shared by the information structure (:mod:`harness.loop.neighbours`),
the scenario's conditions (:mod:`harness.scenarios.conditions`) and the judge (:mod:`harness.judge.verdicts`). It imports nothing of
the code under test.
"""

from __future__ import annotations

import math

import numpy as np


# Below this many vessels, every pair is checked directly (N (N - 1) / 2 <= 528 distances); from it on, a cell list
# (harness.truth.cells, compiled), so that the cost grows as N. Both give the same pairs and the same closest pair, to
# the bit (tests/test_geometry.py).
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
    :data:`DIRECT_BELOW` vessels, else by a cell list (:func:`harness.truth.cells.pairs_within`), O(N)."""
    q = np.asarray(q, float)
    if len(q) < 2:
        return np.zeros((0, 2), dtype=int)
    if len(q) < DIRECT_BELOW:
        i, j, dist = _every_pair(q)
        keep = dist <= radius
        return np.stack([i[keep], j[keep]], axis=1)
    from harness.truth import cells
    from harness.truth.blas import preload

    preload()
    q = np.ascontiguousarray(q)
    out = np.empty((4 * len(q), 2), dtype=np.int64)
    count = cells.pairs_within(q, len(q), float(radius), out)
    if count > len(out):
        out = np.empty((count, 2), dtype=np.int64)
        count = cells.pairs_within(q, len(q), float(radius), out)
    return out[:count].copy()


def closest_pair(q: np.ndarray, bound: float | None = None) -> tuple[float, int, int]:
    """The smallest ||q_i - q_j|| and its pair (i < j; of equal ones, the first in lexicographic order): directly
    below :data:`DIRECT_BELOW` vessels, else by a cell list (:func:`harness.truth.cells.closest_pair`). ``bound``
    (m), a guess at the smallest distance, sizes the cells (the answer is the same whatever it is)."""
    if len(q) < DIRECT_BELOW:
        i, j, dist = _every_pair(np.asarray(q, float))
        k = int(np.argmin(dist))
        return float(dist[k]), int(i[k]), int(j[k])
    from harness.truth import cells
    from harness.truth.blas import preload

    preload()
    d, i, j = cells.closest_pair(np.ascontiguousarray(q, dtype=float), len(q), math.nan if bound is None else bound)
    return float(d), int(i), int(j)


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
