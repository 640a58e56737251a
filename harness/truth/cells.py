"""A cell list: the pairs of a fleet's positions within a radius, and the closest pair, compiled (numba, cached).

The neighbour search of both closed loops, and of the judge, for fleets of :data:`harness.truth.geometry.DIRECT_BELOW`
vessels or more (below that, every pair is checked directly). The positions are binned in square cells at least as
wide as the radius, so a pair within it lies in the same or adjacent cells; only those are checked, which costs
about O(N) a call, against the direct N (N - 1) / 2. Only the cells that hold a vessel exist (a hash table finds
them), so a fleet spread far apart, or one vessel far from the rest, costs no more.

**The same answers as the direct checks, to the bit.** Every distance is ``math.sqrt(dx * dx + dy * dy)`` of the
pair (i < j), as in :func:`harness.loop.observe.observe_edges` and :func:`harness.judge.measures.measure_step`, and a
pair is within the radius when that distance is at most the radius. The pairs come out in lexicographic order; the
closest pair is the smallest distance and, of equal ones, the first pair in lexicographic order, as the direct scan
finds it. So a fleet gives the same observations and verdicts whichever way its pairs were found
(``tests/test_geometry.py`` checks both against brute force). (scipy's KD-tree, which this replaces, compares squared
distances and could differ at the radius itself.)

A position so far from the origin that its cell index would lose precision makes every cell wider (still correct,
only slower); a position that is not finite sends the search to the direct check of every pair
(:func:`direct_pairs`, :func:`direct_closest`), with the same arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: The cells are this much wider than the radius, so that rounding in x / size never puts a pair within the radius
#: two cells apart.
_WIDER = 1.0 + 1e-9
#: Cells are made wider until every position is within this many cells of the origin, so that a position's cell
#: index is exact to far better than _WIDER's margin (2e-10 of a cell), and the hash's products fit in int64.
_MAX_CELLS = 1e6


@njit(cache=True)
def _grid(q, n, size):
    """Bin the first n positions of q (N, >= 2) in square cells ``size`` wide (wider only for positions so far from
    the origin that a cell index would lose precision): (cells, cx, cy, order, start, slot_x, slot_y, slot_cell),
    each point's cell column and row, the points sorted by cell (a counting sort; increasing i within a cell) and
    where cell c starts in ``order`` (``start``, cells + 1 entries). Only the cells that hold a point exist: they
    are found by (column, row) in a hash table (``slot_*``, :func:`_find`), so a vessel far from the others costs
    nothing. cells = -1 when a position is not finite."""
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    size_p = 16
    while size_p < 2 * n:
        size_p *= 2
    slot_x = np.empty(size_p, dtype=np.int64)
    slot_y = np.empty(size_p, dtype=np.int64)
    slot_cell = np.full(size_p, -1, dtype=np.int64)
    start = np.zeros(n + 1, dtype=np.int64)
    far = 0.0
    for i in range(n):
        if not (math.isfinite(q[i, 0]) and math.isfinite(q[i, 1])):
            return -1, cx, cy, order, start, slot_x, slot_y, slot_cell
        far = max(far, abs(q[i, 0]), abs(q[i, 1]))
    if not (math.isfinite(size) and size > 0.0):
        return -1, cx, cy, order, start, slot_x, slot_y, slot_cell
    while far / size > _MAX_CELLS:
        size *= 2.0
    cell_of = np.empty(n, dtype=np.int64)
    cells = 0
    for i in range(n):
        cx[i] = int(math.floor(q[i, 0] / size))
        cy[i] = int(math.floor(q[i, 1] / size))
        h = _hash(cx[i], cy[i], size_p)
        while slot_cell[h] >= 0 and (slot_x[h] != cx[i] or slot_y[h] != cy[i]):
            h = (h + 1) & (size_p - 1)
        if slot_cell[h] < 0:
            slot_x[h], slot_y[h], slot_cell[h] = cx[i], cy[i], cells
            cells += 1
        cell_of[i] = slot_cell[h]
        start[slot_cell[h] + 1] += 1
    for c in range(cells):
        start[c + 1] += start[c]
    fill = start[:cells].copy()
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1
    return cells, cx, cy, order, start, slot_x, slot_y, slot_cell


@njit(cache=True)
def _hash(x, y, size_p):
    """The hash table's first slot for cell (x, y) (|x|, |y| <= 1e6 + 1: the products fit in int64)."""
    return ((x * 73856093) ^ (y * 19349663)) & (size_p - 1)


@njit(cache=True)
def _find(x, y, slot_x, slot_y, slot_cell):
    """The cell (x, y)'s index, or -1 when no point is in it."""
    size_p = slot_cell.shape[0]
    h = _hash(x, y, size_p)
    while slot_cell[h] >= 0:
        if slot_x[h] == x and slot_y[h] == y:
            return slot_cell[h]
        h = (h + 1) & (size_p - 1)
    return -1


@njit(cache=True)
def _scan(q, n, h, collect, capacity):
    """The pairs (i < j) of the first n positions of q within distance h, by the cells: (laid, count, packed, d, i,
    j), how many there are, with ``collect`` their keys i n + j (unsorted, at least ``capacity`` slots), and the
    closest of them (the first in lexicographic order of equal distances; i = -1 when there is none). laid is False
    when the cells cannot be laid out (nothing else is then computed)."""
    packed = np.empty(max(capacity, 16) if collect else 0, dtype=np.int64)
    cells, cx, cy, order, start, slot_x, slot_y, slot_cell = _grid(q, n, h * _WIDER if h > 0.0 else 1.0)
    if cells < 0:
        return False, 0, packed, np.inf, -1, -1
    count = 0
    dmin, bi, bj = np.inf, -1, -1
    for i in range(n):
        for a in range(cx[i] - 1, cx[i] + 2):
            for b in range(cy[i] - 1, cy[i] + 2):
                c = _find(a, b, slot_x, slot_y, slot_cell)
                if c < 0:
                    continue
                for s in range(start[c], start[c + 1]):
                    j = order[s]
                    if j <= i:
                        continue
                    dx = q[i, 0] - q[j, 0]
                    dy = q[i, 1] - q[j, 1]
                    d = math.sqrt(dx * dx + dy * dy)
                    if d > h:
                        continue
                    if d < dmin or (d == dmin and (i < bi or (i == bi and j < bj))):
                        dmin, bi, bj = d, i, j
                    if collect:
                        if count >= packed.shape[0]:
                            grown = np.empty(2 * packed.shape[0], dtype=np.int64)
                            grown[:count] = packed[:count]
                            packed = grown
                        packed[count] = i * n + j
                    count += 1
    return True, count, packed, dmin, bi, bj


@njit(cache=True)
def pairs_within(q, n, radius, out):
    """The unordered pairs (i < j) of the first n positions of q (N, >= 2) with ``sqrt(dx^2 + dy^2) <= radius``,
    written to ``out`` (capacity, 2) in lexicographic order. Returns how many there are; when that is more than
    ``out`` holds, what it holds is incomplete, and the caller calls again with room for them all."""
    if n < 2 or not radius >= 0.0:
        return 0
    laid, count, packed, _, _, _ = _scan(q, n, radius, True, out.shape[0])
    if not laid:
        return direct_pairs(q, n, radius, out)
    if count > out.shape[0]:
        return count
    packed = np.sort(packed[:count])
    for k in range(count):
        out[k, 0] = packed[k] // n
        out[k, 1] = packed[k] % n
    return count


@njit(cache=True)
def direct_pairs(q, n, radius, out):
    """:func:`pairs_within` by checking every pair: the direct check of a small fleet, and the cells' fallback."""
    count = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx = q[i, 0] - q[j, 0]
            dy = q[i, 1] - q[j, 1]
            if math.sqrt(dx * dx + dy * dy) <= radius:
                if count < out.shape[0]:
                    out[count, 0] = i
                    out[count, 1] = j
                count += 1
    return count


@njit(cache=True)
def direct_closest(q, n):
    """:func:`closest_pair` by checking every pair: the direct check of a small fleet, and the cells' fallback."""
    dmin, bi, bj = np.inf, -1, -1
    for i in range(n):
        for j in range(i + 1, n):
            dx = q[i, 0] - q[j, 0]
            dy = q[i, 1] - q[j, 1]
            d = math.sqrt(dx * dx + dy * dy)
            if d < dmin:
                dmin, bi, bj = d, i, j
    return dmin, bi, bj


@njit(cache=True)
def closest_pair(q, n, bound):
    """(d, i, j): the smallest ``sqrt(dx^2 + dy^2)`` of the first n positions of q (N, >= 2), n >= 2, and its pair
    (i < j), the first in lexicographic order of equal ones. ``bound`` (m), a guess at the distance (the last
    step's, a little more), sets the cells' size; when no pair is within it, it is doubled until one is (or the
    search becomes a direct one). Any bound gives the same answer; NaN or <= 0 starts from the fleet's mean
    spacing."""
    x_lo, x_hi, y_lo, y_hi = np.inf, -np.inf, np.inf, -np.inf
    for i in range(n):
        if not (math.isfinite(q[i, 0]) and math.isfinite(q[i, 1])):  # (min and max would skip a NaN)
            return direct_closest(q, n)
        x_lo, x_hi = min(x_lo, q[i, 0]), max(x_hi, q[i, 0])
        y_lo, y_hi = min(y_lo, q[i, 1]), max(y_hi, q[i, 1])
    span = math.sqrt((x_hi - x_lo) ** 2 + (y_hi - y_lo) ** 2)
    if not (math.isfinite(span) and span > 0.0):  # every position the same
        return direct_closest(q, n)
    h = bound if (bound > 0.0 and math.isfinite(bound)) else span / math.sqrt(n)
    for _ in range(64):
        if h >= span:  # every pair is within h
            return direct_closest(q, n)
        laid, count, _, dmin, bi, bj = _scan(q, n, h, False, 0)
        if not laid:
            return direct_closest(q, n)
        if bi >= 0:
            return dmin, bi, bj
        h *= 2.0
    return direct_closest(q, n)
