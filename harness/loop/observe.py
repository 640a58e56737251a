"""Building every vessel's observation, compiled (numba, cached on disk): the one implementation of the edge lists
of :class:`harness.loop.neighbours.InformationStructure`, tested against scipy's KD-tree and a direct loop. A large fleet's
pairs within the danger radius come from the cell list (:func:`harness.truth.cells.pairs_within`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from harness.truth.cells import direct_pairs


@njit(cache=True)
def observe_edges(eta, nu, g_edges, h_pairs, n, danger_radius, direct, ei, ej, e_eta, e_nu, in_g, in_h):
    """The directed edges of every vessel's observation: the union of the links G (``g_edges``, (K, 2), i < j,
    lexicographic) and the pairs within the danger radius, each unordered pair listed as (i, j) then, after all of
    them, as (j, i), in increasing i n + j. With ``direct`` the pairs within ``danger_radius`` are found here, every
    pair checked (a small fleet); otherwise they are ``h_pairs`` ((M, 2), i < j, lexicographic), or none when
    ``danger_radius`` < 0.

    Writes the first 2U rows of the buffers edge_i, edge_j, edge_eta, edge_nu, edge_in_g, edge_in_h (sized for
    every pair of G and H at once: 2 (K + N (N - 1) / 2) rows when ``direct``, else 2 (K + M)) and returns U, the
    number of unordered pairs. (Buffers, because a numba function that returns new arrays costs microseconds each.)
    """
    if direct:
        buf = np.empty((n * (n - 1) // 2, 2), dtype=np.int64)
        h = buf[:direct_pairs(eta, n, danger_radius, buf) if danger_radius >= 0 else 0]
    else:
        h = h_pairs
    ng, nh = g_edges.shape[0], h.shape[0]
    a = b = u = 0
    while a < ng or b < nh:  # merge two sorted lists of keys i n + j; the first pass writes the (i, j) rows
        ka = g_edges[a, 0] * n + g_edges[a, 1] if a < ng else -1
        kb = h[b, 0] * n + h[b, 1] if b < nh else -1
        if kb < 0 or (ka >= 0 and ka < kb):
            ei[u], ej[u], in_g[u], in_h[u] = g_edges[a, 0], g_edges[a, 1], True, False
            a += 1
        elif ka < 0 or kb < ka:
            ei[u], ej[u], in_g[u], in_h[u] = h[b, 0], h[b, 1], False, True
            b += 1
        else:
            ei[u], ej[u], in_g[u], in_h[u] = h[b, 0], h[b, 1], True, True
            a += 1
            b += 1
        u += 1
    for k in range(u):  # then the (j, i) rows
        ei[u + k], ej[u + k], in_g[u + k], in_h[u + k] = ej[k], ei[k], in_g[k], in_h[k]
    for e in range(2 * u):
        j = ej[e]
        for c in range(3):
            e_eta[e, c] = eta[j, c]
            e_nu[e, c] = nu[j, c]
    return u
