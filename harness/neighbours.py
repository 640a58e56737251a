"""The information structure of Sun & Ge (2014): who knows what about whom, enforced when observations are built.

* G_i, eq. (5): the vessels within the communication radius R of vessel i at t = 0. Fixed for the whole run.
* H_i(t), Definition 2: the vessels within the danger radius r of vessel i now.

Vessel i's observation holds its own eta_i, nu_i, the target, and (eta_j, nu_j) for j in G_i or H_i(t): nothing
about any other vessel.
"""

from __future__ import annotations

import numpy as np

from controllers.base import Observations, TargetState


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

    pairs = cKDTree(q).query_pairs(radius, output_type="ndarray").astype(int)
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=int)
    pairs.sort(axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def closest_pair(q: np.ndarray) -> tuple[float, int, int]:
    """The smallest ||q_i - q_j|| and its pair (i < j): directly below :data:`DIRECT_BELOW` vessels, else by a
    KD-tree nearest-neighbour query, O(N log N)."""
    if len(q) < DIRECT_BELOW:
        i, j, dist = _every_pair(np.asarray(q, float))
        k = int(np.argmin(dist))
        return float(dist[k]), int(i[k]), int(j[k])
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(q).query(q, k=2)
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


class InformationStructure:
    """Builds each vessel's observation from the full state, keeping only what that vessel may know."""

    def __init__(self, initial_q: np.ndarray, communication_radius: float | None, danger_radius: float | None):
        self.n = len(initial_q)
        self.danger_radius = danger_radius
        self.g_edges = (
            pairs_within(initial_q, communication_radius) if communication_radius is not None else np.zeros((0, 2), int)
        )

    def observe(self, t: float, eta: np.ndarray, nu: np.ndarray, target: TargetState | None) -> Observations:
        n = self.n
        h_edges = pairs_within(eta[:, :2], self.danger_radius) if self.danger_radius is not None else np.zeros((0, 2), int)
        keys_g = self.g_edges[:, 0] * n + self.g_edges[:, 1]
        keys_h = h_edges[:, 0] * n + h_edges[:, 1]
        keys = np.union1d(keys_g, keys_h)
        if len(keys) == 0:
            return Observations(t, eta.copy(), nu.copy(), target)
        in_g, in_h = np.isin(keys, keys_g), np.isin(keys, keys_h)
        i, j = keys // n, keys % n
        ei = np.concatenate([i, j])  # both directions: i knows j, and j knows i
        ej = np.concatenate([j, i])
        return Observations(
            t, eta.copy(), nu.copy(), target,
            edge_i=ei, edge_j=ej, edge_eta=eta[ej].copy(), edge_nu=nu[ej].copy(),
            edge_in_g=np.concatenate([in_g, in_g]), edge_in_h=np.concatenate([in_h, in_h]),
        )
