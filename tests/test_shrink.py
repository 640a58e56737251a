"""Shrinking a counterexample (harness/campaigns/shrink.py): against synthetic limit states whose boundary is known in
closed form, with TOL the stated tolerance (unit-cube side, max-norm)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.campaigns.shrink import Shrunk, shrink

TOL = 1e-3
NOMINAL = np.full(3, 0.5)


class Counting:
    """A limit state ``fails_at(u) -> bool | None`` as a batch ``fails``, counting its calls and batch sizes."""

    def __init__(self, fails_at):
        self.fails_at, self.batches = fails_at, []

    def __call__(self, points):
        self.batches.append(len(points))
        return [self.fails_at(np.asarray(p)) for p in points]


def observed_failing(result: Shrunk, u) -> bool:
    """``u`` is one of the result's evaluations, answered True."""
    return any(np.array_equal(p, u) and a is True for p, a in result.evaluations)


def check_consistent(result: Shrunk, fails_at, parallel: int = 1):
    """What holds for every result: the final point was observed to fail, every bracket is (failing, not failing)
    under the true limit state and within TOL, the unchanged coordinates are exactly nominal, every point is in the
    cube, and no batch is larger than ``parallel``."""
    assert observed_failing(result, result.u) and fails_at(result.u) is True
    for i, (fail, passing) in result.boundary.items():
        assert result.u[i] == fail != result.u_nominal[i]
        if result.complete:
            assert abs(fail - passing) <= TOL
    assert result.unchanged == [i for i in range(result.u.size) if result.u[i] == result.u_nominal[i]]
    assert set(result.unchanged).isdisjoint(result.boundary)
    for p, _ in result.evaluations:
        assert np.all((p >= 0) & (p <= 1))
    assert len(result.evaluations) <= 200


def half_space(u):
    return bool(u[0] > 0.9)


def test_half_space_only_the_axis_that_matters_changes():
    fails = Counting(half_space)
    result = shrink(fails, [0.95, 0.1, 0.8], NOMINAL, tolerance=TOL)
    assert result.complete and not result.nominal_fails
    assert 0.9 < result.u[0] <= 0.9 + TOL
    assert result.u[1] == 0.5 and result.u[2] == 0.5  # exactly nominal: "nothing else changed"
    assert result.unchanged == [1, 2] and list(result.boundary) == [0]
    fail, passing = result.boundary[0]
    assert passing <= 0.9 < fail and fail - passing <= TOL
    assert observed_failing(result, result.u) and observed_failing(result, result.u_segment)  # evaluated, failed
    check_consistent(result, half_space)
    change, width = result.changes()[0]
    assert change == pytest.approx(0.4, abs=TOL) and width <= TOL
    assert result.changes()[1] == result.changes()[2] == (0.0, 0.0)
    # The hand count, bisection: the nominal; the segment, span 0.45: ceil(log2(0.45 / TOL)) = 9; axes 2 and 1 (the
    # smaller changes) back to nominal, 1 each; axis 0: its nominal, then ceil(log2(du / TOL)).
    du = result.u_segment[0] - 0.5
    assert len(result.evaluations) == 1 + 9 + 1 + 1 + 1 + math.ceil(math.log2(du / TOL))
    assert fails.batches == [1] * len(result.evaluations)
    # The axis order: smallest change first, 2 (0.3 t) then 1 (0.4 t) then 0.
    first_axis_trials = [p for p, _ in result.evaluations[10:13]]
    assert first_axis_trials[0][2] == 0.5 and first_axis_trials[0][1] != 0.5
    assert first_axis_trials[1][1] == 0.5 and first_axis_trials[2][0] == 0.5


CENTRE, RADIUS = np.array([0.8, 0.55]), 0.15  # the failing disc, away from the nominal (0.5, 0.5)


def disc(u):
    return bool(np.linalg.norm(u - CENTRE) < RADIUS)


def test_disc_ends_on_the_boundary_along_the_segment_and_per_axis():
    u0, found = np.full(2, 0.5), np.array([0.85, 0.65])
    result = shrink(Counting(disc), found, u0, tolerance=TOL)
    assert result.complete and not result.nominal_fails
    # The segment u0 + t d enters the disc at the smaller root of |w + t d|^2 = r^2, w = u0 - c.
    d, w = found - u0, u0 - CENTRE
    a, b, c = d @ d, 2 * w @ d, w @ w - RADIUS**2
    t_star = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)  # 0.4306
    span = np.max(np.abs(d))
    t_fail, t_pass = result.segment
    assert t_pass <= t_star < t_fail <= t_star + TOL / span
    assert (t_fail - t_pass) * span <= TOL
    x_seg, y_seg = result.u_segment
    # Axis 1 first (the smaller change, 0.15 t against 0.35 t): y back to 0.5 passes, so y goes down to the disc's
    # lower edge at x = x_seg; then x goes back to the disc's left edge at the final y.
    y_star = CENTRE[1] - math.sqrt(RADIUS**2 - (x_seg - CENTRE[0]) ** 2)
    x_final, y_final = result.u
    assert y_star < y_final <= y_star + TOL
    assert y_final < y_seg - 0.02  # it did shrink y (from 0.5646 to 0.5355)
    x_star = CENTRE[0] - math.sqrt(RADIUS**2 - (y_final - CENTRE[1]) ** 2)
    assert x_star < x_final <= x_star + TOL
    assert result.unchanged == [] and set(result.boundary) == {0, 1}
    check_consistent(result, disc)
    for i, (_, passing) in result.boundary.items():  # the brackets straddle the boundary at the final point
        moved = result.u.copy()
        moved[i] = passing
        assert not disc(moved)


def test_disc_with_an_axis_that_is_not_needed():
    """The disc centred at the nominal's y: y back to 0.5 still fails; x shrinks to the disc's edge, 0.8 - r."""
    centre = np.array([0.8, 0.5])

    def fails_at(u):
        return bool(np.linalg.norm(u - centre) < RADIUS)

    result = shrink(Counting(fails_at), [0.85, 0.6], [0.5, 0.5], tolerance=TOL)
    assert result.u[1] == 0.5 and result.unchanged == [1]
    assert 0.8 - RADIUS < result.u[0] <= 0.8 - RADIUS + TOL
    check_consistent(result, fails_at)


def two_axis(u):
    return bool(u[0] + u[1] > 1.5)


def test_two_axes_both_needed_brackets_straddle_the_boundary():
    result = shrink(Counting(two_axis), [0.95, 0.9], [0.5, 0.5], tolerance=TOL)
    assert result.complete and result.unchanged == []
    x, y = result.u
    assert 1.5 < x + y <= 1.5 + 2 * TOL
    # The segment crosses at t = 0.5 / 0.85; axis 1 (smaller change) first, to 1.5 - x_seg, then axis 0 to 1.5 - y.
    t_fail, _ = result.segment
    assert 0.5 / 0.85 < t_fail <= 0.5 / 0.85 + TOL / 0.45
    assert 1.5 - result.u_segment[0] < y <= 1.5 - result.u_segment[0] + TOL
    assert 1.5 - y < x <= 1.5 - y + TOL
    for i, (fail, passing) in result.boundary.items():
        assert abs(fail - passing) <= TOL
        moved = result.u.copy()
        moved[i] = passing
        assert two_axis(result.u) and not two_axis(moved)  # straddles, with the final other coordinate
    check_consistent(result, two_axis)


def test_the_nominal_fails_nothing_to_shrink():
    fails = Counting(lambda u: True)
    result = shrink(fails, [0.95, 0.1, 0.8], NOMINAL, parallel=3)
    assert result.nominal_fails and result.complete
    assert np.array_equal(result.u, NOMINAL) and result.boundary == {} and result.unchanged == [0, 1, 2]
    assert len(result.evaluations) == 1 and fails.batches == [1]
    assert np.array_equal(result.evaluations[0][0], NOMINAL) and result.evaluations[0][1] is True


@pytest.mark.parametrize("parallel", [1, 2, 3])
def test_parallel_k_section_within_tolerance_and_the_hand_count(parallel):
    found = [0.95, 0.1, 0.8]  # span 0.45
    # The segment alone (free=[]): the nominal, then ceil(log_{k+1}(0.45 / TOL)) rounds of k points.
    fails = Counting(half_space)
    result = shrink(fails, found, NOMINAL, tolerance=TOL, parallel=parallel, free=[])
    rounds = {1: 9, 2: 6, 3: 5}[parallel]  # log2 450 = 8.81, log3 450 = 5.56, log4 450 = 4.41
    assert rounds == math.ceil(math.log(0.45 / TOL, parallel + 1))
    assert fails.batches == [1] + [parallel] * rounds and result.rounds == 1 + rounds
    assert len(result.evaluations) == 1 + parallel * rounds
    t_fail, t_pass = result.segment
    assert t_pass <= 0.4 / 0.45 < t_fail and (t_fail - t_pass) * 0.45 <= TOL
    assert 0.9 < result.u[0] <= 0.9 + TOL and result.complete
    assert set(result.boundary) == {0, 1, 2} and result.unchanged == []  # step 2 not run: the segment's brackets
    # The whole shrink.
    fails = Counting(half_space)
    result = shrink(fails, found, NOMINAL, tolerance=TOL, parallel=parallel)
    assert 0.9 < result.u[0] <= 0.9 + TOL and result.unchanged == [1, 2]
    check_consistent(result, half_space, parallel)
    assert max(fails.batches) == parallel


def test_more_parallel_means_fewer_rounds():
    calls = {}
    for parallel in (1, 2, 3):
        fails = Counting(disc)
        result = shrink(fails, [0.85, 0.65], [0.5, 0.5], tolerance=TOL, parallel=parallel)
        check_consistent(result, disc, parallel)
        calls[parallel] = len(fails.batches)
    assert calls[1] > calls[2] > calls[3]


def test_no_evidence_is_never_taken_as_failing():
    """Runs lost on 0.9 < u[0] < 0.92 and at the nominal: the result fails for real, beyond the lost band."""
    def fails_at(u):
        if np.array_equal(u, NOMINAL) or 0.9 < u[0] < 0.92:
            return None
        return half_space(u)

    result = shrink(Counting(fails_at), [0.95, 0.1, 0.8], NOMINAL, tolerance=TOL)
    assert not result.nominal_fails and result.evaluations[0][1] is None
    assert any(a is None for _, a in result.evaluations[1:])
    assert 0.92 <= result.u[0] <= 0.92 + TOL and result.unchanged == [1, 2]
    assert observed_failing(result, result.u)
    assert all(not np.array_equal(p, result.u) for p, a in result.evaluations if a is not True)


def test_everything_lost_returns_u_found():
    found = np.array([0.95, 0.1, 0.8])
    result = shrink(Counting(lambda u: None), found, NOMINAL, tolerance=TOL)
    assert np.array_equal(result.u, found) and result.complete and not result.nominal_fails
    assert result.unchanged == [] and all(a is None for _, a in result.evaluations)


@pytest.mark.parametrize("budget, parallel", [(1, 1), (5, 1), (6, 3), (13, 1), (14, 2)])
def test_the_budget_is_respected(budget, parallel):
    fails = Counting(half_space)
    result = shrink(fails, [0.95, 0.1, 0.8], NOMINAL, tolerance=TOL, parallel=parallel, max_evaluations=budget)
    assert len(result.evaluations) == budget and sum(fails.batches) == budget and not result.complete
    assert max(fails.batches) <= parallel
    found = np.array([0.95, 0.1, 0.8])
    assert half_space(result.u) and (np.array_equal(result.u, found) or observed_failing(result, result.u))
    assert set(result.boundary) == {i for i in range(3) if result.u[i] != 0.5}


def test_a_budget_exactly_enough_is_complete():
    full = shrink(Counting(half_space), [0.95, 0.1, 0.8], NOMINAL, tolerance=TOL)
    again = shrink(Counting(half_space), [0.95, 0.1, 0.8], NOMINAL, tolerance=TOL,
                   max_evaluations=len(full.evaluations))
    assert again.complete and np.array_equal(again.u, full.u)


def test_deterministic():
    runs = [shrink(Counting(disc), [0.85, 0.65], [0.5, 0.5], tolerance=TOL, parallel=2) for _ in range(2)]
    first, second = (r.evaluations for r in runs)
    assert len(first) == len(second)
    assert all(np.array_equal(p, q) and a == b for (p, a), (q, b) in zip(first, second, strict=True))
    assert np.array_equal(runs[0].u, runs[1].u) and runs[0].boundary == runs[1].boundary


def test_a_nominal_other_than_the_centre():
    """A per-coordinate nominal value: fails when u[0] < 0.3, nominal (0.7, 0.2), found (0.1, 0.9)."""
    def fails_at(u):
        return bool(u[0] < 0.3)

    result = shrink(Counting(fails_at), [0.1, 0.9], [0.7, 0.2], tolerance=TOL)
    assert 0.3 - TOL <= result.u[0] < 0.3 and result.u[1] == 0.2 and result.unchanged == [1]
    check_consistent(result, fails_at)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="answers"):
        shrink(lambda points: [], [0.9], [0.5])
    with pytest.raises(TypeError, match="True, False or None"):
        shrink(lambda points: ["yes"] * len(points), [0.9], [0.5])
    with pytest.raises(ValueError, match="dimension"):
        shrink(Counting(half_space), [0.9, 0.1], [0.5])
    with pytest.raises(ValueError, match="tolerance"):
        shrink(Counting(half_space), [0.9], [0.5], tolerance=0)
    with pytest.raises(ValueError, match="parallel"):
        shrink(Counting(half_space), [0.9], [0.5], parallel=0)
    with pytest.raises(ValueError, match="free"):
        shrink(Counting(half_space), [0.9], [0.5], free=[1])
