"""The information structure of Sun & Ge (2014): who knows what about whom, enforced when observations are built.

* G_i, eq. (5): the vessels within the communication radius R of vessel i at t = 0. Fixed for the whole run.
* H_i(t), Definition 2: the vessels within the danger radius r of vessel i now.

Vessel i's observation holds its own eta_i, nu_i, the target, and (eta_j, nu_j) for j in G_i or H_i(t): nothing
about any other vessel.
"""

from __future__ import annotations

import numpy as np

from controllers.base import Observations, TargetState
from harness.geometry import DIRECT_BELOW, pairs_within


class InformationStructure:
    """Builds each vessel's observation from the full state, keeping only what that vessel may know."""

    def __init__(self, initial_q: np.ndarray, communication_radius: float | None, danger_radius: float | None):
        self.n = len(initial_q)
        self.danger_radius = danger_radius
        self.g_edges = (
            pairs_within(initial_q, communication_radius) if communication_radius is not None else np.zeros((0, 2), int)
        )
        self._g = np.ascontiguousarray(self.g_edges, dtype=np.int64)

    def observe(self, t: float, eta: np.ndarray, nu: np.ndarray, target: TargetState | None) -> Observations:
        """Every vessel's observation at t from the full state (compiled: :func:`harness.kernels.observe_edges`)."""
        from harness.kernels import observe_edges

        n = self.n
        eta = np.ascontiguousarray(eta, dtype=float)
        nu = np.ascontiguousarray(nu, dtype=float)
        direct = n < DIRECT_BELOW
        if direct or self.danger_radius is None:
            h_pairs = _NO_PAIRS
        else:
            h_pairs = np.ascontiguousarray(pairs_within(eta[:, :2], self.danger_radius), dtype=np.int64)
        radius = -1.0 if self.danger_radius is None else float(self.danger_radius)
        ei, ej, e_eta, e_nu, in_g, in_h = observe_edges(eta, nu, self._g, h_pairs, n, radius, direct)
        if len(ei) == 0:
            return Observations(t, eta.copy(), nu.copy(), target, _NO_INT, _NO_INT, _NO_ROWS, _NO_ROWS, _NO_BOOL,
                                _NO_BOOL)
        return Observations(t, eta.copy(), nu.copy(), target, edge_i=ei, edge_j=ej, edge_eta=e_eta, edge_nu=e_nu,
                            edge_in_g=in_g, edge_in_h=in_h)


_NO_PAIRS = np.zeros((0, 2), dtype=np.int64)
# empty, so never written: safe to share between observations
_NO_INT, _NO_ROWS, _NO_BOOL = np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0, dtype=bool)
