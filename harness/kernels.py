"""The harness's per-control-step work, compiled (numba, cached on disk): building the observations, and what the
judge measures of each step.

Each kernel is the one implementation of its concept, called by :mod:`harness.neighbours` and
:mod:`harness.verdicts`; the tests check them against independent computations (scipy's KD-tree for the pairs,
numpy for the distances and envelopes). Nothing here imports the code under test.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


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
        count = 0
        buf = np.empty((n * (n - 1) // 2, 2), dtype=np.int64)
        if danger_radius >= 0:
            for i in range(n):
                for j in range(i + 1, n):
                    dx = eta[i, 0] - eta[j, 0]
                    dy = eta[i, 1] - eta[j, 1]
                    if math.sqrt(dx * dx + dy * dy) <= danger_radius:
                        buf[count, 0] = i
                        buf[count, 1] = j
                        count += 1
        h = buf[:count]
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


@njit(cache=True)
def measure_step(eta, nu, tau, q0, has_q0, g_edges, direct, r0, settled, half, first_entry, t, max_dist_settled,
                 envelopes):
    """What the judge takes from one control step (:meth:`harness.verdicts.Monitor.update`).

    Returns (finite, dmin, i, j, link, k, largest): whether eta, nu and tau are all finite; with ``direct``, the
    closest pair's distance and pair (i < j; else dmin = inf, for the caller's KD-tree); the longest initial link's
    length and index in ``g_edges`` (-inf, -1 without links); the largest magnitude of the positions, nu and tau.
    With a target (``has_q0``): the first time each vessel is within r0 of q0 goes into ``first_entry`` (NaN until
    then) and, when ``settled``, the largest distance into ``max_dist_settled``. When finite and ``settled``, the
    envelopes of |nu| and |tau| of half ``half`` (0 or 1) of the settled window are raised: ``envelopes`` (2, N, 6).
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
            if settled and (d > max_dist_settled[i] or math.isnan(d)):  # NaN sticks, as np.maximum has it
                max_dist_settled[i] = d
    if finite:
        for i in range(n):
            largest = max(largest, abs(eta[i, 0]), abs(eta[i, 1]))
            for c in range(3):
                largest = max(largest, abs(nu[i, c]), abs(tau[i, c]))
        if settled:
            for i in range(n):
                for c in range(3):
                    envelopes[half, i, c] = max(envelopes[half, i, c], abs(nu[i, c]))
                    envelopes[half, i, 3 + c] = max(envelopes[half, i, 3 + c], abs(tau[i, c]))
    return finite, dmin, bi, bj, link, bk, largest


@njit(cache=True)
def fleet_state(qpos, qvel, qidx, dof, eta, nu, bad):
    """eta (N, 3) and nu = R(psi)^T eta_dot (N, 3) (eq. (1)) from MuJoCo's qpos and qvel (the same formula as
    :func:`harness.kinematics.to_body`), written into ``eta`` and ``nu``; the 0-based vessels whose eta or nu is not
    finite go into ``bad``, and their number is returned."""
    n = qidx.shape[0]
    count = 0
    for i in range(n):
        for c in range(3):
            eta[i, c] = qpos[qidx[i, c]]
        psi = eta[i, 2]
        c_, s_ = np.cos(psi), np.sin(psi)
        x, y = qvel[dof[i, 0]], qvel[dof[i, 1]]
        nu[i, 0] = c_ * x + s_ * y
        nu[i, 1] = -s_ * x + c_ * y
        nu[i, 2] = qvel[dof[i, 2]]
        finite = True
        for c in range(3):
            if not (math.isfinite(eta[i, c]) and math.isfinite(nu[i, c])):
                finite = False
        if not finite:
            bad[count] = i
            count += 1
    return count


@njit(cache=True)
def all_finite(a):
    """Whether every element of the 2-D array ``a`` is finite."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


@njit(cache=True)
def any_nonzero(a):
    """Whether any element of the 1-D array ``a`` is not zero (MuJoCo's warning counters)."""
    for i in range(a.shape[0]):
        if a[i] != 0:
            return True
    return False
