"""What the judge measures of each control step, compiled (numba, cached on disk): the one implementation, called
by :class:`harness.judge.verdicts.Monitor` and tested against numpy (distances, envelopes). Nothing here imports the
code under test."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def measure_step(eta, nu, tau, q0, has_q0, g_edges, direct, r0, settled, window, first_entry, t, max_dist_settled,
                 envelopes, worst_time, envelope_time):
    """What the judge takes from one control step (:meth:`harness.judge.verdicts.Monitor.update`).

    Returns (finite, dmin, i, j, link, k, largest): whether eta, nu and tau are all finite; with ``direct``, the
    closest pair's distance and pair (i < j; else dmin = inf, for the caller's KD-tree); the longest initial link's
    length and index in ``g_edges`` (-inf, -1 without links); the largest magnitude of the positions, nu and tau.
    With a target (``has_q0``): the first time each vessel is within r0 of q0 goes into ``first_entry`` (NaN until
    then) and, when ``settled``, the largest distance into ``max_dist_settled``, and the time t of the step where it
    rose into ``worst_time`` (N,). When finite and ``settled``, the envelopes of |nu| and |tau| of window ``window``
    (0 to K - 1) of the K equal windows of the settled window are raised: ``envelopes`` (K, N, 6), and the time of the
    step where each rose (the first step of the window included) goes into ``envelope_time`` (K, N, 6; NaN until
    then). A maximum reached again later keeps its first time, as a NaN distance keeps its first (it sticks, as
    np.maximum has it). The cost per step does not depend on K: one window's row is touched.
    """
    n = eta.shape[0]
    finite = True
    largest = 0.0
    for i in range(n):
        for c in range(3):
            if not (math.isfinite(eta[i, c]) and math.isfinite(nu[i, c]) and math.isfinite(tau[i, c])):
                finite = False
    dmin, bi, bj = np.inf, -1, -1
    if direct and finite:
        for i in range(n):
            for j in range(i + 1, n):
                dx = eta[i, 0] - eta[j, 0]
                dy = eta[i, 1] - eta[j, 1]
                d = math.sqrt(dx * dx + dy * dy)
                if d < dmin:
                    dmin, bi, bj = d, i, j
    link, bk = -np.inf, -1
    for k in range(g_edges.shape[0]):
        dx = eta[g_edges[k, 0], 0] - eta[g_edges[k, 1], 0]
        dy = eta[g_edges[k, 0], 1] - eta[g_edges[k, 1], 1]
        d = math.sqrt(dx * dx + dy * dy)
        if d > link:
            link, bk = d, k
    if has_q0:
        for i in range(n):
            dx = eta[i, 0] - q0[0]
            dy = eta[i, 1] - q0[1]
            d = math.sqrt(dx * dx + dy * dy)
            if d <= r0 and math.isnan(first_entry[i]):
                first_entry[i] = t
            if settled and not math.isnan(max_dist_settled[i]) and (d > max_dist_settled[i] or math.isnan(d)):
                max_dist_settled[i] = d  # a NaN sticks, as np.maximum has it, with its first time
                worst_time[i] = t
    if finite:
        for i in range(n):
            largest = max(largest, abs(eta[i, 0]), abs(eta[i, 1]))
            for c in range(3):
                largest = max(largest, abs(nu[i, c]), abs(tau[i, c]))
        if settled:
            for i in range(n):
                for c in range(3):
                    x = abs(nu[i, c])
                    if x > envelopes[window, i, c] or math.isnan(envelope_time[window, i, c]):
                        envelopes[window, i, c] = max(envelopes[window, i, c], x)
                        envelope_time[window, i, c] = t
                    x = abs(tau[i, c])
                    if x > envelopes[window, i, 3 + c] or math.isnan(envelope_time[window, i, 3 + c]):
                        envelopes[window, i, 3 + c] = max(envelopes[window, i, 3 + c], x)
                        envelope_time[window, i, 3 + c] = t
    return finite, dmin, bi, bj, link, bk, largest
