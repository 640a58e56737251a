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
from harness.kernels import observe_edges


class InformationStructure:
    """Builds each vessel's observation from the full state, keeping only what that vessel may know."""

    def __init__(self, initial_q: np.ndarray, communication_radius: float | None, danger_radius: float | None):
        self.n = len(initial_q)
        self.danger_radius = danger_radius
        self.g_edges = (
            pairs_within(initial_q, communication_radius) if communication_radius is not None else np.zeros((0, 2), int)
        )
        self._g = np.ascontiguousarray(self.g_edges, dtype=np.int64)
        self._buffers = None  # the kernel's output buffers, grown as needed

    def observe(self, t: float, eta: np.ndarray, nu: np.ndarray, target: TargetState | None) -> Observations:
        """Every vessel's observation at t from the full state (compiled: :func:`harness.kernels.observe_edges`)."""
        n = self.n
        eta = np.ascontiguousarray(eta, dtype=float)
        nu = np.ascontiguousarray(nu, dtype=float)
        direct = n < DIRECT_BELOW
        if direct or self.danger_radius is None:
            h_pairs = _NO_PAIRS
        else:
            h_pairs = np.ascontiguousarray(pairs_within(eta[:, :2], self.danger_radius), dtype=np.int64)
        radius = -1.0 if self.danger_radius is None else float(self.danger_radius)
        size = 2 * (len(self._g) + (n * (n - 1) // 2 if direct else len(h_pairs)))
        if self._buffers is None or len(self._buffers[0]) < size:
            self._buffers = (np.empty(size, np.int64), np.empty(size, np.int64), np.empty((size, 3)),
                             np.empty((size, 3)), np.empty(size, bool), np.empty(size, bool))
        b = self._buffers
        u = observe_edges(eta, nu, self._g, h_pairs, n, radius, direct, *b)
        if u == 0:
            return Observations(t, eta.copy(), nu.copy(), target, _NO_INT, _NO_INT, _NO_ROWS, _NO_ROWS, _NO_BOOL,
                                _NO_BOOL)
        m = 2 * u  # copies: an observation never shares memory with the next one
        return Observations(t, eta.copy(), nu.copy(), target, edge_i=b[0][:m].copy(), edge_j=b[1][:m].copy(),
                            edge_eta=b[2][:m].copy(), edge_nu=b[3][:m].copy(), edge_in_g=b[4][:m].copy(),
                            edge_in_h=b[5][:m].copy())


_NO_PAIRS = np.zeros((0, 2), dtype=np.int64)
# empty, so never written: safe to share between observations
_NO_INT, _NO_ROWS, _NO_BOOL = np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0, dtype=bool)
