"""What the judge measures of each control step, compiled (numba, cached on disk): the one implementation, called
by :class:`harness.judge.verdicts.Monitor` and tested against numpy (distances, envelopes). Nothing here imports the
code under test."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from harness.truth.cells import closest_pair, direct_closest


@njit(cache=True)
def measure_step(eta, nu, tau, q0, has_q0, g_edges, direct, r0, settled, window, first_entry, t, max_dist_settled,
                 envelopes, worst_time, envelope_time):
    """What the judge takes from one control step (:meth:`harness.judge.verdicts.Monitor.update`).

    Returns (finite, dmin, i, j, link, k, largest): whether eta, nu and tau are all finite; with ``direct``, the
    closest pair's distance and pair (i < j; else dmin = inf, for the cell list: :func:`judge_closest`); the longest initial link's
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
        dmin, bi, bj = direct_closest(eta, n)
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


# The slots of a monitor's running state (:attr:`harness.judge.verdicts.Monitor.state`, float64): what
# :func:`judge_step` keeps between control steps, so that the Python loop and the native one
# (:mod:`harness.loop.native`) judge a step with the same compiled code. A pair or link of -1 is none yet; a time of
# NaN is none yet.
(S_STEPS, S_LAST_T, S_GAP, S_GAP_I, S_GAP_J, S_GAP_T, S_LINK, S_LINK_K, S_LINK_T, S_COLL_T, S_COLL_I, S_COLL_J,
 S_BREAK_T, S_BREAK_K, S_SETTLED, S_FINITE, S_NONFINITE_T, S_LARGEST, S_LARGEST_T, S_LAST_GAP) = range(20)
N_SLOTS = 20


def initial_state() -> np.ndarray:
    """A monitor's state before its first control step."""
    s = np.full(N_SLOTS, np.nan)
    s[S_STEPS], s[S_SETTLED], s[S_LARGEST] = 0.0, 0.0, 0.0
    s[S_GAP], s[S_GAP_I], s[S_GAP_J] = np.inf, -1.0, -1.0
    s[S_LINK], s[S_LINK_K] = -np.inf, -1.0
    s[S_COLL_I], s[S_COLL_J], s[S_BREAK_K] = -1.0, -1.0, -1.0
    s[S_FINITE] = 1.0
    return s


@njit(cache=True)
def window_of(t, settle_time, window_length, windows):
    """Which of the ``windows`` fine windows of ``bounded`` the settled control step at t falls in: [edges[k],
    edges[k + 1]) with edges[k] = settle_time + k window_length, the last one closed at the end (and the steps of a
    run that goes on beyond it)."""
    if window_length <= 0.0:
        return 0
    k = int(math.floor((t - settle_time + 1e-9) / window_length))
    return min(max(k, 0), windows - 1)


@njit(cache=True)
def judge_gap(state, dmin, i, j, t, L):
    """The closest pair of a finite step (dmin, i < j, 0-based) into the state: the smallest so far, and the first
    step at or below L."""
    if dmin < state[S_GAP]:
        state[S_GAP], state[S_GAP_I], state[S_GAP_J], state[S_GAP_T] = dmin, i, j, t
    if dmin <= L and state[S_COLL_I] < 0:
        state[S_COLL_T], state[S_COLL_I], state[S_COLL_J] = t, i, j


@njit(cache=True)
def judge_closest(state, eta, t, L):
    """The closest pair of a finite step of a large fleet (:data:`harness.truth.geometry.DIRECT_BELOW` vessels or
    more) into the state (:func:`judge_gap`), found by the cell list (:func:`harness.truth.cells.closest_pair`), its
    cells sized just beyond the last step's closest distance (the answer does not depend on it)."""
    last = state[S_LAST_GAP]
    d, i, j = closest_pair(eta, eta.shape[0], np.nan if math.isnan(last) else 1.05 * last + 1e-6)
    state[S_LAST_GAP] = d
    judge_gap(state, d, i, j, t, L)


@njit(cache=True)
def judge_step(state, t, eta, nu, tau, q0, has_q0, g_edges, direct, r0, R, L, settle_time, window_length,
               first_entry, max_dist_settled, envelopes, worst_time, envelope_time, window_steps):
    """Judge one control step (:meth:`harness.judge.verdicts.Monitor.update`): :func:`measure_step`, then the running
    state (``state``, the slots above): the closest pair (with ``direct`` from :func:`measure_step`, otherwise from
    the cell list, :func:`judge_closest`), the longest link and the first at or beyond R (R < 0: no links), the settled steps, the
    first non-finite step, the largest magnitude and the finite steps of each fine window. Returns whether the
    step was finite."""
    state[S_STEPS] += 1.0
    state[S_LAST_T] = t
    settled = t >= settle_time - 1e-9
    windows = window_steps.shape[0]
    window = window_of(t, settle_time, window_length, windows) if settled else 0
    n = eta.shape[0]
    finite, dmin, i, j, link, k, largest = measure_step(
        eta, nu, tau, q0, has_q0, g_edges, direct, r0, settled, window, first_entry, t, max_dist_settled, envelopes,
        worst_time, envelope_time)
    if n > 1 and finite:
        if direct:
            judge_gap(state, dmin, i, j, t, L)
        else:
            judge_closest(state, eta, t, L)
    if k >= 0:
        if link > state[S_LINK]:
            state[S_LINK], state[S_LINK_K], state[S_LINK_T] = link, k, t
        if R >= 0 and link >= R and state[S_BREAK_K] < 0:
            state[S_BREAK_T], state[S_BREAK_K] = t, k
    if has_q0 and settled:
        state[S_SETTLED] += 1.0
    if not finite:
        if state[S_FINITE] != 0.0:
            state[S_FINITE] = 0.0
            state[S_NONFINITE_T] = t
        return False
    if largest > state[S_LARGEST]:
        state[S_LARGEST], state[S_LARGEST_T] = largest, t
    if settled:
        window_steps[window] += 1
    return True
