"""The information structure of Sun & Ge (2014): who knows what about whom, enforced when observations are built.

* G_i, eq. (5): the vessels within the communication radius R of vessel i at t = 0. Fixed for the whole run.
* H_i(t), Definition 2: the vessels within the danger radius r of vessel i now.

Vessel i's observation holds its own eta_i, nu_i, the target, and (eta_j, nu_j) for j in G_i or H_i(t): nothing
about any other vessel.
"""

from __future__ import annotations

import numpy as np

from controllers.base import Observations, TargetState
from harness.geometry import pairs_within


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
