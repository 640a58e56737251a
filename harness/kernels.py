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
def observe_edges(eta, nu, g_edges, h_pairs, n, danger_radius, direct):
    """The directed edges of every vessel's observation: the union of the links G (``g_edges``, (K, 2), i < j,
    lexicographic) and the pairs within the danger radius, each unordered pair listed as (i, j) then, after all of
    them, as (j, i), in increasing i n + j. With ``direct`` the pairs within ``danger_radius`` are found here, every
    pair checked (a small fleet); otherwise they are ``h_pairs`` ((M, 2), i < j, lexicographic), or none when
    ``danger_radius`` < 0.

    Returns (edge_i, edge_j, edge_eta, edge_nu, edge_in_g, edge_in_h).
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
    ui = np.empty(ng + nh, dtype=np.int64)
    uj = np.empty(ng + nh, dtype=np.int64)
    ug = np.empty(ng + nh, dtype=np.bool_)
    uh = np.empty(ng + nh, dtype=np.bool_)
    a = b = u = 0
    while a < ng or b < nh:  # merge two sorted lists of keys i n + j
        ka = g_edges[a, 0] * n + g_edges[a, 1] if a < ng else -1
        kb = h[b, 0] * n + h[b, 1] if b < nh else -1
        if kb < 0 or (ka >= 0 and ka < kb):
            ui[u], uj[u], ug[u], uh[u] = g_edges[a, 0], g_edges[a, 1], True, False
            a += 1
        elif ka < 0 or kb < ka:
            ui[u], uj[u], ug[u], uh[u] = h[b, 0], h[b, 1], False, True
            b += 1
        else:
            ui[u], uj[u], ug[u], uh[u] = h[b, 0], h[b, 1], True, True
            a += 1
            b += 1
        u += 1
    ei = np.empty(2 * u, dtype=np.int64)
    ej = np.empty(2 * u, dtype=np.int64)
    e_eta = np.empty((2 * u, 3))
    e_nu = np.empty((2 * u, 3))
    in_g = np.empty(2 * u, dtype=np.bool_)
    in_h = np.empty(2 * u, dtype=np.bool_)
    for k in range(u):
        for side in range(2):
            e = k + side * u
            i, j = (ui[k], uj[k]) if side == 0 else (uj[k], ui[k])
            ei[e], ej[e] = i, j
            for c in range(3):
                e_eta[e, c] = eta[j, c]
                e_nu[e, c] = nu[j, c]
            in_g[e], in_h[e] = ug[k], uh[k]
    return ei, ej, e_eta, e_nu, in_g, in_h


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
def fleet_state(qpos, qvel, qidx, dof):
    """eta (N, 3) and nu = R(psi)^T eta_dot (N, 3) (eq. (1)) from MuJoCo's qpos and qvel (the same formula as
    :func:`harness.kinematics.to_body`), and the 0-based vessels whose eta or nu is not finite."""
    n = qidx.shape[0]
    eta = np.empty((n, 3))
    nu = np.empty((n, 3))
    bad = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        for c in range(3):
            eta[i, c] = qpos[qidx[i, c]]
        psi = eta[i, 2]
        c_, s_ = np.cos(psi), np.sin(psi)
        x, y = qvel[dof[i, 0]], qvel[dof[i, 1]]
        nu[i, 0] = c_ * x + s_ * y
        nu[i, 1] = -s_ * x + c_ * y
        nu[i, 2] = qvel[dof[i, 2]]
        for c in range(3):
            if not (math.isfinite(eta[i, c]) and math.isfinite(nu[i, c])):
                bad[i] = True
    return eta, nu, np.flatnonzero(bad)
