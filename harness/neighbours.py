"""The information structure of Sun & Ge (2014): who knows what about whom, enforced when observations are built.

* G_i, eq. (5): the vessels within the communication radius R of vessel i at t = 0. Fixed for the whole run.
* H_i(t), Definition 2: the vessels within the danger radius r of vessel i now.

Vessel i's observation holds its own eta_i, nu_i, the target, and (eta_j, nu_j) for j in G_i or H_i(t): nothing
about any other vessel.
"""

from __future__ import annotations

import numpy as np

from controllers.base import Observations, TargetState


def pairs_within(q: np.ndarray, radius: float) -> np.ndarray:
    """Unordered pairs (i < j) with ||q_i - q_j|| <= radius, (K, 2), in lexicographic order."""
    q = np.asarray(q, float)
    n = len(q)
    if n < 2:
        return np.zeros((0, 2), dtype=int)
    iu, ju = np.triu_indices(n, 1)
    d2 = ((q[iu] - q[ju]) ** 2).sum(axis=1)
    keep = d2 <= radius * radius
    return np.stack([iu[keep], ju[keep]], axis=1)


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
        h_edges = pairs_within(eta[:, :2], self.danger_radius) if self.danger_radius is not None else np.zeros((0, 2), int)
        pairs = {}
        for i, j in self.g_edges:
            pairs[(int(i), int(j))] = [True, False]
        for i, j in h_edges:
            pairs.setdefault((int(i), int(j)), [False, False])[1] = True
        if not pairs:
            return Observations(t, eta.copy(), nu.copy(), target)
        und = np.array(list(pairs), dtype=int)
        flags = np.array(list(pairs.values()), dtype=bool)
        ei = np.concatenate([und[:, 0], und[:, 1]])  # both directions: i knows j, and j knows i
        ej = np.concatenate([und[:, 1], und[:, 0]])
        fl = np.concatenate([flags, flags])
        return Observations(
            t, eta.copy(), nu.copy(), target,
            edge_i=ei, edge_j=ej, edge_eta=eta[ej].copy(), edge_nu=nu[ej].copy(),
            edge_in_g=fl[:, 0].copy(), edge_in_h=fl[:, 1].copy(),
        )
