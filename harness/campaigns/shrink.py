"""Shrinking a counterexample (``cybership-harness falsify --shrink``): move a failing point of the unit cube
[0, 1]^D toward the nominal scenario, and stop at the pass/fail boundary within a stated tolerance, so that a
reviewer gets the smallest change from nominal that still fails, per axis.

Pure numpy, and deterministic (no randomness): the same answers give the same evaluations in the same order.

The caller's ``fails(points)`` evaluates a batch of points (in parallel, on a cluster) and answers per point True
(it fails), False (it passes) or None (no evidence: a lost run). None is "not known to fail", and is treated as a
pass: the result is always a point observed to fail (an evaluation answered True, or ``u_found`` itself, which the
caller observed to fail and which is not evaluated again). Every point evaluated counts against
``max_evaluations``, the nominal included; when the budget runs out the best failing point so far is returned with
``complete=False``.

Tolerance: in units of the unit cube's side (a fraction of each ``[[vary]]`` axis's range), in the max-norm. A
bracket is done when its failing and its passing (or no-evidence) end differ by at most ``tolerance`` in every
coordinate: on the segment, (t_fail - t_pass) * max_i |u_found[i] - u0[i]| <= tolerance; on an axis,
|u_fail[i] - u_pass[i]| <= tolerance.

The algorithm:

0. Evaluate the nominal point u0 alone. If it fails, that is the answer (the nominal scenario fails; nothing to
   shrink).
1. The segment u(t) = u0 + t (u_found - u0), t in [0, 1]: u(0) passes, u(1) fails. A k-section search with
   k = ``parallel`` interior points per round (one batch of ``fails``) at t_pass + j (t_fail - t_pass) / (k + 1),
   j = 1..k; the new failing end is the first of them (nearest the nominal) observed to fail, the new passing end
   the point before it (or the old passing end), so t_pass < t_fail always, and the bracket shrinks by k + 1 a
   round: ceil(log_{k+1}(span / tolerance)) rounds, k points each (k = 1 is bisection). If the limit state is
   not monotone along the segment, this still ends at *a* pass/fail transition, the one nearest the nominal among
   those the grid saw.
2. Per axis, from the failing point of step 1, one coordinate at a time (those in ``free``, default all, whose
   value differs from nominal): first the point with that coordinate set back to its nominal value (one
   evaluation); if it still fails it is taken, the axis is not needed ("nothing else changed") and the coordinate
   is exactly nominal. Otherwise a k-section on that coordinate alone between its nominal value (passing) and its
   current value (failing), to within ``tolerance``; the failing end is kept. 1 + ceil(log_{k+1}(|du_i| /
   tolerance)) rounds an axis.

   Order: the smallest change |u[i] - u0[i]| first (in cube units, i.e. relative to each axis's range; ties by
   index). An axis that moved little is the likeliest to be irrelevant (an axis the failure does not depend on
   moves along the segment in proportion to u_found's offset, which is arbitrary), and dropping it back to
   nominal while the larger changes still hold the point in the failing region costs one evaluation; the axes
   that carry the failure are then shrunk last, each against the others already at their smallest. Each axis
   changes only its own coordinate, so the order decided after step 1 stays the order of the sizes.

   One pass over the axes suffices when the limit state is monotone in each |u[i] - u0[i]| (moving any coordinate
   toward nominal never turns a pass into a fail), as most margins are: a later axis only moves toward nominal,
   so an earlier axis's passing end still passes with the final coordinates, and the final point fails (observed);
   each changed axis's bracket then straddles the boundary with the final point, within ``tolerance``, and a
   second pass could move no coordinate by more than that. Without monotonicity the brackets are of the points
   observed (the passing end was observed with the other coordinates as they were when that axis was shrunk).
   So: after step 2, the failing point is at the boundary along each axis it changed, within the tolerance, given
   the points it observed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

Answer = bool | None
Fails = Callable[[list[np.ndarray]], Sequence[Answer]]


@dataclass
class Shrunk:
    """The result of :func:`shrink`.

    ``u``: the final failing point (an evaluation observed to fail, or ``u_found``); ``nominal_fails``: the nominal
    point failed (then ``u`` is it); ``evaluations``: every (point, answer) in the order evaluated, the nominal
    first; ``boundary``: per coordinate i that differs from nominal, (u[i], the nearest non-failing value observed
    on its axis, or on the segment for a coordinate step 2 did not shrink): the bracket; ``unchanged``: the
    coordinates exactly at nominal; ``complete``: False when ``max_evaluations`` ran out first; ``tolerance``: as
    given. Also ``u_segment``, the failing point of step 1, ``segment`` = (t_fail, t_pass) its bracket along
    u0 + t (u_found - u0), and ``rounds``, the calls of ``fails`` (batches, each at most ``parallel`` points)."""

    u: np.ndarray
    u_found: np.ndarray
    u_nominal: np.ndarray
    nominal_fails: bool
    evaluations: list[tuple[np.ndarray, Answer]]
    boundary: dict[int, tuple[float, float]]
    unchanged: list[int]
    complete: bool
    tolerance: float
    u_segment: np.ndarray
    segment: tuple[float, float]
    rounds: int

    def changes(self) -> dict[int, tuple[float, float]]:
        """Per coordinate i: (u[i] - u_nominal[i], the bracket's width |u[i] - its passing end|); (0.0, 0.0) for a
        coordinate back at nominal (its change is exactly 0)."""
        out = {}
        for i in range(self.u.size):
            fail, passing = self.boundary.get(i, (self.u[i], self.u[i]))
            out[i] = (float(self.u[i] - self.u_nominal[i]), abs(fail - passing))
        return out


class _Exhausted(Exception):
    """The evaluation budget ran out."""


class _Evaluator:
    """Calls ``fails`` by batches, checks its answers, records every evaluation and counts the budget."""

    def __init__(self, fails: Fails, budget: int) -> None:
        self.fails, self.budget = fails, budget
        self.evaluations: list[tuple[np.ndarray, Answer]] = []
        self.rounds = 0

    def room(self, wanted: int) -> int:
        """How many of ``wanted`` points the budget allows; raises :class:`_Exhausted` if none."""
        n = min(wanted, self.budget - len(self.evaluations))
        if n <= 0:
            raise _Exhausted
        return n

    def __call__(self, points: list[np.ndarray]) -> list[Answer]:
        answers = list(self.fails([p.copy() for p in points]))
        if len(answers) != len(points):
            raise ValueError(f"fails: {len(answers)} answers for {len(points)} points")
        for a in answers:
            if a is not None and not isinstance(a, (bool, np.bool_)):
                raise TypeError(f"fails: expected True, False or None per point, got {a!r}")
        answers = [None if a is None else bool(a) for a in answers]
        self.rounds += 1
        self.evaluations += zip(points, answers, strict=True)
        return answers


@dataclass
class _Bracket:
    """A scalar bracket (a parameter t, or one coordinate's value) and the points at its two ends."""

    x_pass: float
    x_fail: float
    u_pass: np.ndarray
    u_fail: np.ndarray


def _ksection(evaluate: _Evaluator, point_at: Callable[[float], np.ndarray], b: _Bracket, scale: float,
              tolerance: float, parallel: int) -> None:
    """Narrow ``b`` in place until |x_fail - x_pass| * scale <= tolerance, ``parallel`` interior points a round
    (fewer when the budget is short; :class:`_Exhausted` when it is out), keeping x_pass's point not failing and
    x_fail's point failing (observed)."""
    while abs(b.x_fail - b.x_pass) * scale > tolerance:
        k = evaluate.room(parallel)
        xs = [b.x_pass + (b.x_fail - b.x_pass) * j / (k + 1) for j in range(1, k + 1)]
        if xs[0] == b.x_pass or xs[-1] == b.x_fail:
            return  # the floats' resolution: nothing lies between
        points = [point_at(x) for x in xs]
        answers = evaluate(points)
        first = next((j for j, a in enumerate(answers) if a is True), None)
        if first is None:
            b.x_pass, b.u_pass = xs[-1], points[-1]
            continue
        b.x_fail, b.u_fail = xs[first], points[first]
        if first > 0:
            b.x_pass, b.u_pass = xs[first - 1], points[first - 1]


def _with(u: np.ndarray, i: int, value: float) -> np.ndarray:
    """``u`` with coordinate i set to ``value`` (a copy)."""
    out = u.copy()
    out[i] = value
    return out


def shrink(fails: Fails, u_found: Iterable[float], u_nominal: Iterable[float], *, tolerance: float = 1e-3,
           parallel: int = 1, max_evaluations: int = 200, free: Iterable[int] | None = None) -> Shrunk:
    """Move the failing point ``u_found`` toward ``u_nominal`` and stop at the pass/fail boundary (module
    docstring): the nominal first, then a k-section along the segment, then one pass over the coordinates in
    ``free`` (default all; the segment moves every coordinate), smallest change first.

    ``fails(points)`` answers per point True (fails), False (passes) or None (no evidence, taken as not failing);
    ``parallel`` points are evaluated per call (``parallel=1``: bisection); ``tolerance`` is in units of the unit
    cube's side, in the max-norm: the segment's bracket ends when (t_fail - t_pass) * max|u_found - u_nominal| <=
    tolerance, an axis's when its two values differ by at most ``tolerance``. At most ``max_evaluations`` points are
    evaluated, the nominal included (else ``complete=False``, with the best failing point so far)."""
    u_found, u0 = np.array(u_found, dtype=float), np.array(u_nominal, dtype=float)
    if u_found.ndim != 1 or u_found.shape != u0.shape:
        raise ValueError(f"u_found {u_found.shape} and u_nominal {u0.shape}: expected two points of one dimension")
    if not tolerance > 0:
        raise ValueError(f"tolerance: expected > 0, got {tolerance}")
    if parallel < 1 or max_evaluations < 1:
        raise ValueError(f"parallel and max_evaluations: expected >= 1, got {parallel} and {max_evaluations}")
    dims = u0.size
    axes = list(range(dims)) if free is None else sorted({int(i) for i in free})
    if any(not 0 <= i < dims for i in axes):
        raise ValueError(f"free: coordinates of 0..{dims - 1}, got {axes}")
    evaluate = _Evaluator(fails, max_evaluations)

    def result(u: np.ndarray, boundary: dict[int, tuple[float, float]], complete: bool, seg: _Bracket,
               nominal_fails: bool = False) -> Shrunk:
        return Shrunk(u=u.copy(), u_found=u_found, u_nominal=u0, nominal_fails=nominal_fails,
                      evaluations=evaluate.evaluations, boundary=boundary,
                      unchanged=[i for i in range(dims) if u[i] == u0[i]], complete=complete, tolerance=tolerance,
                      u_segment=seg.u_fail.copy(), segment=(float(seg.x_fail), float(seg.x_pass)),
                      rounds=evaluate.rounds)

    nominal = u0.copy()
    if evaluate([nominal])[0] is True:
        return result(nominal, {}, True, _Bracket(0.0, 0.0, nominal, nominal), nominal_fails=True)

    # Step 1: the segment.
    d = u_found - u0
    seg = _Bracket(0.0, 1.0, nominal, u_found)
    complete = True
    try:
        _ksection(evaluate, lambda t: u0 + t * d, seg, float(np.max(np.abs(d))), tolerance, parallel)
    except _Exhausted:
        complete = False
    u = seg.u_fail
    boundary = {i: (float(u[i]), float(seg.u_pass[i])) for i in range(dims) if u[i] != u0[i]}
    if not complete:
        return result(u, boundary, False, seg)

    # Step 2: one pass over the axes, the smallest change first.
    for i in sorted((i for i in axes if u[i] != u0[i]), key=lambda i: (abs(u[i] - u0[i]), i)):
        try:
            evaluate.room(1)
            trial = _with(u, i, u0[i])
            if evaluate([trial])[0] is True:
                u = trial
                del boundary[i]
                continue
            axis = _Bracket(float(u0[i]), float(u[i]), trial, u)
            try:
                _ksection(evaluate, lambda x, base=u, i=i: _with(base, i, x), axis, 1.0, tolerance, parallel)
            finally:
                u = axis.u_fail
                boundary[i] = (float(axis.x_fail), float(axis.x_pass))
        except _Exhausted:
            return result(u, boundary, False, seg)
    return result(u, boundary, True, seg)
