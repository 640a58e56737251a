"""Verdicts: the four claims of Theorem 1 of Sun & Ge (2014), judged on every control step, each with a signed margin.

A margin is a robustness value in the sense of signal temporal logic: positive when the claim held, by that much;
negative when it failed, by that much. A verdict that does not apply to a run is left out, never passed, and the
run says why (``Monitor.not_judged``).

The judge rests only on what the harness measures: the states eta and nu, the tau applied, MuJoCo's hull contacts
and the target. It imports nothing of the code under test (``controllers/``; a test checks it): a bug in the
controller's potentials cannot bias its own verdict.

* ``no_collision`` (m): min over pairs and control steps of ||q_i - q_j|| - L; it also fails on any hull contact
  MuJoCo reports at any integrator stage of any physics step (two hulls can touch corner to corner with their centres
  up to 1.288 m apart, more than L, and a graze can begin and end within one control period), and then its margin
  is at most minus the deepest penetration (so at most 0: a positive margin always means the claim held). Contacts
  are counted as events: a pair's stretch of contact over consecutive evaluations (the integrator's stages: h/2
  apart for RK4, h for the others) is one event. It reports the first event's time and pair, and the deepest
  penetration. Without contact detection (``physics.contacts = false``) it says so: only the distance is judged.
* ``connectivity`` (m): R - max over the initial links G (eq. (5)) and control steps of ||q_i - q_j||. Left out
  without a communication radius or without links.
* ``region_tracking`` (m): r0 + region_tolerance - max over vessels and control steps with t >= settle_time of
  ||q_i - q0||. Also reports when each vessel first entered the region. Left out without a target, and when the run
  ends before settle_time (one sample says nothing of convergence).
* ``bounded`` (Np, nepers: the natural log of a growth factor): the paper's signals are *ultimately* bounded, so
  over the settled window [settle_time, T] (of length W) they must not keep growing. Two trend tests, with a stated
  false-alarm rate. For every vessel and every component of nu and tau (6N signals), the envelope (the largest
  magnitude) is taken over each of K = ``growth_windows`` (10) windows of equal length (the *growth* test), and over
  each third of them (the *fast growth* test, 3K windows). y_k = ln(envelope_k + floor) (:data:`FLOORS`: 0.01 m/s,
  0.01 m/s, 0.01 rad/s, 0.1 N, 0.1 N, 0.1 N m, so that signals that are all but zero make no trend of noise), at the
  window's centre t_k. The Theil-Sen slope of y_k on t_k (:func:`theil_sen`, ``scipy.stats.theilslopes``'s), times W, is the log of the
  envelope's fitted growth over the settled window; Sen's confidence bound on it, one-sided at level
  ``growth_alpha`` / (2 x 6N) (Bonferroni over both tests and every signal: the family-wise false-alarm rate on
  envelopes that do not grow, independent from window to window, is at most ``growth_alpha``, 1 %), its lower bound
  ln G_low. The claim fails when, for some signal, even that bound is beyond ``growth_factor`` (1.25) in the growth
  test, or beyond ``growth_fast_factor`` (4) in the fast one (finer windows resolve a fast growth in a noisy envelope;
  their envelopes are more correlated, hence the larger factor). The margin is the smaller of ln(growth_factor) -
  max ln G_low and ln(growth_fast_factor) - max ln G_low (fast), in Np; its scale ln(growth_factor). Stationary
  envelopes have a fitted growth near 1 and a lower bound below it (the noisier, the lower): a margin beyond the
  scale means that. It fails with -inf when anything was not finite, a fault of divergence stopped the run, or a
  magnitude exceeded ``bound``; it is left out (unless it failed so) when the run ends before the last window is
  complete, or when the settled window is shorter than ``growth_window`` (30 s): over a short window the task's own
  manoeuvres move the envelopes (the paper's target turns, and over [30, 40] s the sway force of one vessel grows
  8.5-fold, at least 3.7-fold at 99 %, with nothing diverging; from a 30 s window on, the paper's largest lower
  bound stays at or below 0.74).

Every verdict has a scale, its threshold in its unit, and so a relative margin, margin / scale
(:func:`relative_margin`), and a worst point (:attr:`Verdict.worst`): the control step's time and the vessel or pair
where its margin was set (for ``bounded``, the vessel and signal of the largest lower bound of growth in the test
that set the margin, at the step of that signal's largest magnitude in that test's last window). The run's *closest
call* (:func:`closest_call`, the last line of :func:`table`) is the verdict of the smallest relative margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from harness.truth.geometry import DIRECT_BELOW
from harness.judge.measures import (S_BREAK_K, S_BREAK_T, S_COLL_I, S_COLL_J, S_COLL_T, S_FINITE, S_GAP, S_GAP_I,
                                    S_GAP_J, S_GAP_T, S_LARGEST, S_LARGEST_T, S_LAST_T, S_LINK, S_LINK_K, S_LINK_T,
                                    S_NONFINITE_T, S_SETTLED, S_STEPS, initial_state, judge_step, window_of)

#: Floors of the log-envelopes of ``bounded`` (ln(envelope + floor)), per component of nu (u, v, r) then tau (X, Y, N).
FLOORS = np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])
SIGNALS = ("u", "v", "r", "X", "Y", "N")
SIGNAL_UNITS = ("m/s", "m/s", "rad/s", "N", "N", "N m")
#: ``bounded``'s fast-growth test cuts each of the K windows of its growth test in this many.
FAST = 3
DIVERGENCE = ("non_finite_state", "non_finite_tau", "mujoco_warning", "mujoco_error")
_NO_Q0 = np.zeros(2)


def theil_sen(y, x, confidence: float) -> tuple[float, float, float]:
    """(low, slope, high): the Theil-Sen slope of y on x (the median of the pairwise slopes) and Sen's two-sided
    ``confidence`` interval on it (Sen 1968, eq. (2.6), with its correction for ties in x and in y); all NaN when
    a sample is.

    ``scipy.stats.theilslopes``'s computation, step for step, written here because importing ``scipy.stats`` costs
    0.6 s of a 3 s run (issue 27), and every run with a settled window fits one. The normal quantile is the standard
    library's (:class:`statistics.NormalDist`) where scipy uses its ``ndtri``. ``tests/test_bounded.py`` compares it
    with scipy's on random and tied samples: equal.
    """
    from statistics import NormalDist

    y = np.asarray(y, dtype=float).ravel()
    x = np.asarray(x, dtype=float).ravel()
    if np.isnan(y).any() or np.isnan(x).any():  # scipy's nan_policy "propagate"
        return math.nan, math.nan, math.nan
    dx = x[:, np.newaxis] - x
    dy = y[:, np.newaxis] - y
    ahead = dx > 0
    slopes = np.sort(dy[ahead] / dx[ahead])
    slope = float(np.median(slopes))
    alpha = 1.0 - confidence
    if alpha > 0.5:
        alpha = 1.0 - alpha
    z = NormalDist().inv_cdf(alpha / 2.0)
    n, nt = len(y), len(slopes)
    sigsq = (n * (n - 1) * (2 * n + 5) - _ties(x) - _ties(y)) / 18.0
    if nt == 0 or not sigsq >= 0.0:
        return math.nan, slope, math.nan
    sigma = math.sqrt(sigsq)
    upper = min(int(np.round((nt - z * sigma) / 2.0)), nt - 1)
    lower = max(int(np.round((nt + z * sigma) / 2.0)) - 1, 0)
    return float(slopes[lower]), slope, float(slopes[upper])


def _ties(v: np.ndarray) -> float:
    """sum over groups of k > 1 equal values of k (k - 1) (2 k + 5): Sen's (2.6) correction for ties."""
    v = np.sort(v)
    starts = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])  # each NaN its own group, as in scipy
    counts = np.diff(np.r_[starts, v.size])
    k = counts[counts > 1].astype(float)
    return float(np.sum(k * (k - 1) * (2 * k + 5)))


def _floats(a):
    """``a`` as a C-contiguous float array (as it is, when it is one already: the environment's arrays are)."""
    return a if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous else np.ascontiguousarray(a, dtype=float)


@dataclass
class Verdict:
    name: str
    passed: bool
    margin: float
    unit: str
    detail: dict = field(default_factory=dict)
    summary: str = ""
    scale: float = 1.0  # the verdict's own threshold, in its unit: margin / scale compares across verdicts
    #: where the margin was set: {"time": s or None, "vessels": [i] or [i, j] (numbered from 1) or None, ...}
    worst: dict = field(default_factory=lambda: {"time": None, "vessels": None})

    @property
    def relative_margin(self) -> float:
        """margin / scale (:func:`relative_margin`)."""
        return relative_margin(self.margin, self.scale)

    def as_dict(self) -> dict:
        return {"passed": self.passed, "margin": _json_number(self.margin), "unit": self.unit, "scale": self.scale,
                "relative_margin": _json_number(self.relative_margin), "worst": _worst(self.worst),
                "summary": self.summary, "detail": self.detail}


def _worst(worst: dict | None) -> dict:
    """A verdict's worst point with its time and vessels always there (None when it has none)."""
    worst = dict(worst or {})
    return {"time": worst.pop("time", None), "vessels": worst.pop("vessels", None), **worst}


def relative_margin(margin: float, scale: float) -> float:
    """A margin as a fraction of its verdict's threshold (:attr:`Verdict.scale`): L for ``no_collision``, R for
    ``connectivity``, r0 + region_tolerance for ``region_tracking``, ln(growth_factor) for ``bounded``, the number of
    checks for ``information_structure``. Metres and growth factors then compare: a campaign's worst run, and
    falsification's objective, is the run with the smallest relative margin over its verdicts."""
    return float(margin) / float(scale)


def _json_number(x: float):
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf" if x < 0 else "nan")


class Monitor:
    """Accumulates what the verdicts need, one control step at a time (vessels are numbered from 1 in reports).

    An observer of :class:`harness.loop.env.FleetEnv`: :meth:`on_step` judges each step, :meth:`on_fault` a fault.
    ``duration`` (s) places the K windows of the settled window of ``bounded``.
    """

    timing_key = "verdicts"

    @classmethod
    def for_scenario(cls, scenario, g_edges: np.ndarray) -> "Monitor":
        """The monitor of a scenario's claims, with its initial links G (eq. (5))."""
        fleet = scenario.fleet
        return cls(n=fleet.n, L=fleet.collision_distance, g_edges=g_edges, R=fleet.communication_radius,
                   r0=None if scenario.target is None else scenario.target.params["radius"],
                   duration=scenario.duration, contacts=scenario.physics.contacts,
                   stage_spacing=scenario.physics.timestep / (2.0 if scenario.physics.integrator == "RK4" else 1.0),
                   **scenario.verdicts)

    def __init__(self, *, n: int, L: float, g_edges: np.ndarray, R: float | None, r0: float | None, duration: float,
                 settle_time: float, region_tolerance: float, bound: float, growth_factor: float = 1.25,
                 growth_window: float = 30.0, growth_windows: int = 10, growth_fast_factor: float = 4.0,
                 growth_alpha: float = 0.01, region_window: float = 10.0, stage_spacing: float = 0.005,
                 contacts: bool = True):
        self.n, self.L, self.R, self.r0 = n, L, R, r0
        self.g_edges = np.asarray(g_edges, dtype=int).reshape(-1, 2)
        self._g = np.ascontiguousarray(self.g_edges, dtype=np.int64)
        self.settle_time, self.region_tolerance, self.bound = settle_time, region_tolerance, bound
        self.growth_factor, self.growth_fast_factor = growth_factor, growth_fast_factor
        self.growth_window = growth_window
        self.growth_windows, self.growth_alpha = int(growth_windows), float(growth_alpha)  # K, the family-wise level
        self.region_window = region_window  # s: region_tracking needs a settled window at least this long
        self._window_ok = duration - settle_time >= growth_window - 1e-9
        self.duration = duration
        k = FAST * max(self.growth_windows, 1)  # the fine windows the envelopes are taken over: 3 K
        span = max(duration - settle_time, 0.0)  # W (s): the settled window's length
        self._window_length = span / k  # s: each fine window
        self.window_edges = settle_time + self._window_length * np.arange(k + 1)  # s: [edges[k], edges[k + 1]) each
        self.signals = 6 * n  # the signals: u, v, r, X, Y, N of every vessel
        self.one_sided_level = min(self.growth_alpha / (2 * self.signals), 0.25)  # Bonferroni: 2 tests x 6 N signals
        self._trend_cache = None  # (envelopes, trends): the trends of the envelopes as they stood when last computed
        self.stage_spacing = stage_spacing  # s between the integrator's evaluations (where contacts are found)
        self.contacts_detected = contacts
        #: The running state of the control steps judged (:data:`harness.judge.measures.N_SLOTS` float64 slots):
        #: what :func:`harness.judge.measures.judge_step` updates, in the Python loop and in the native one alike.
        #: The closest pair, the longest link, their first violations, the settled steps, finiteness and the largest
        #: magnitude are read from it (the properties below).
        self.state = initial_state()
        self.contact_events = 0
        self.first_contact = None  # (t, pair) of the first event
        self.deepest = (0.0, None, None)  # (penetration depth, pair, t)
        self._touching: dict[tuple[int, int], float] = {}  # pair -> the last time it was seen in contact
        self.first_entry = np.full(n, np.nan)  # s: when each vessel first came within r0 of q0 (NaN: not yet)
        self.max_dist_settled = np.full(n, -math.inf)
        self.worst_time = np.full(n, np.nan)  # s: the control step of each vessel's largest settled distance
        self.envelopes = np.zeros((k, n, 6))  # the largest |nu|, |tau| of each vessel in each of the 3 K fine windows
        self.envelope_time = np.full((k, n, 6), np.nan)  # s: the control step of each of those largest magnitudes
        self.stopped_at = None  # s: when a fault (or Ctrl-C) stopped the run, as the fault has it
        self.window_steps = np.zeros(k, dtype=np.int64)  # the finite control steps judged in each fine window
        self.fault_detail = None

    # --- the observer -----------------------------------------------------------------------------------------------

    def on_step(self, step) -> None:
        """Judge a :class:`harness.loop.env.Step`."""
        self.update(step.t, step.eta, step.nu, step.tau, None if step.target is None else step.target.q0)

    def on_contacts(self, rows: np.ndarray) -> None:
        """Count the contact events in rows (time, vessel i, vessel j, dist) of every integrator stage."""
        if not len(rows):
            return
        order = np.lexsort((rows[:, 3], rows[:, 0], rows[:, 2], rows[:, 1]))  # by pair, time, then the deepest
        rows = rows[order]
        first = np.ones(len(rows), dtype=bool)  # one row per pair and time (a box pair gives up to 4 points)
        first[1:] = np.any(rows[1:, :3] != rows[:-1, :3], axis=1)
        for t, i, j, dist in rows[first]:
            pair = (int(i), int(j))
            last = self._touching.get(pair)
            if last is None or t - last > self.stage_spacing * (1.0 + 1e-6):  # an evaluation without contact between
                self.contact_events += 1
                if self.first_contact is None or t < self.first_contact[0]:
                    self.first_contact = (float(t), [pair[0] + 1, pair[1] + 1])
            self._touching[pair] = float(t) if last is None else max(last, float(t))
            if -dist > self.deepest[0]:
                self.deepest = (float(-dist), [pair[0] + 1, pair[1] + 1], float(t))

    def on_fault(self, fault) -> None:
        self.fault(fault)

    def update(self, t: float, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray, q0: np.ndarray | None) -> None:
        """Judge one control step: the state at t and the tau applied from t (contacts come by :meth:`on_contacts`).

        The step's measures are compiled (:func:`harness.judge.measures.judge_step`); the closest pair of a large fleet
        comes from a cell list (:func:`harness.judge.measures.judge_closest`)."""
        has_q0 = q0 is not None
        direct = self.n < DIRECT_BELOW
        judge_step(self.state, float(t), _floats(eta), _floats(nu), _floats(tau), q0 if has_q0 else _NO_Q0, has_q0,
                   self._g, direct, -1.0 if self.r0 is None else float(self.r0),
                   -1.0 if self.R is None else float(self.R), float(self.L), float(self.settle_time),
                   float(self._window_length), self.first_entry, self.max_dist_settled, self.envelopes,
                   self.worst_time, self.envelope_time, self.window_steps)

    # --- the running state, as the verdicts read it -----------------------------------------------------------------

    @property
    def steps(self) -> int:
        return int(self.state[S_STEPS])

    @property
    def last_t(self) -> float | None:
        """s: the last control step judged (None before the first)."""
        return None if math.isnan(self.state[S_LAST_T]) else float(self.state[S_LAST_T])

    @property
    def min_gap(self) -> tuple:
        """(distance, pair (1-based), t) of the closest approach; (inf, None, None) before one."""
        s = self.state
        if s[S_GAP_I] < 0:
            return (math.inf, None, None)
        return (float(s[S_GAP]), (int(s[S_GAP_I]) + 1, int(s[S_GAP_J]) + 1), float(s[S_GAP_T]))

    @property
    def max_link(self) -> tuple:
        """(length, link (1-based), t) of the longest initial link; (-inf, None, None) without one."""
        s = self.state
        if s[S_LINK_K] < 0:
            return (-math.inf, None, None)
        k = int(s[S_LINK_K])
        return (float(s[S_LINK]), (int(self._g[k, 0]) + 1, int(self._g[k, 1]) + 1), float(s[S_LINK_T]))

    @property
    def first_collision(self) -> tuple | None:
        """(t, pair) of the first step with ||q_i - q_j|| <= L (P_ij's domain left), or None."""
        s = self.state
        return None if s[S_COLL_I] < 0 else (float(s[S_COLL_T]), [int(s[S_COLL_I]) + 1, int(s[S_COLL_J]) + 1])

    @property
    def first_break(self) -> tuple | None:
        """(t, link) of the first step with a link >= R (Q_ij's domain left), or None."""
        s = self.state
        if s[S_BREAK_K] < 0:
            return None
        k = int(s[S_BREAK_K])
        return (float(s[S_BREAK_T]), [int(self._g[k, 0]) + 1, int(self._g[k, 1]) + 1])

    @property
    def settled_steps(self) -> int:
        return int(self.state[S_SETTLED])

    @property
    def finite(self) -> bool:
        return bool(self.state[S_FINITE])

    @property
    def first_nonfinite(self) -> float | None:
        """s: the first step that was not finite, or the time of a divergence's fault (None: none)."""
        return None if math.isnan(self.state[S_NONFINITE_T]) else float(self.state[S_NONFINITE_T])

    @property
    def largest(self) -> float:
        """The largest magnitude of the positions, nu and tau of the finite steps."""
        return float(self.state[S_LARGEST])

    @property
    def largest_time(self) -> float | None:
        """s: the control step of the largest magnitude (of the finite steps)."""
        return None if math.isnan(self.state[S_LARGEST_T]) else float(self.state[S_LARGEST_T])

    def fault(self, fault) -> None:
        """A run stopped by a fault: divergence (non-finite state or tau, a MuJoCo warning or error) fails ``bounded``;
        every fault (a controller's too, and Ctrl-C) ends the run early, which :meth:`not_judged` says."""
        self.stopped_at = float(fault.time)
        if fault.kind in DIVERGENCE and self.finite:
            self.state[S_FINITE] = 0.0
            self.state[S_NONFINITE_T] = fault.time
            self.fault_detail = fault.as_dict()

    # --- the verdicts -----------------------------------------------------------------------------------------------

    def _window_of(self, t: float) -> int:
        """Which of the 3 K fine windows of ``bounded`` the control step at t (settled) falls in: [edges[k],
        edges[k + 1]), the last one closed at the end (and the steps of a run that goes on beyond it)."""
        return window_of(float(t), float(self.settle_time), float(self._window_length), len(self.window_steps))

    def _growth_judged(self) -> bool:
        """Whether ``bounded``'s trends can be judged: a settled window of at least ``growth_window``, at least three
        windows, and every one of them complete: a finite step judged in each fine window, the last at the end of the
        run (a window cut short would have a smaller envelope than the others)."""
        return (self._window_ok and self.growth_windows >= 3 and bool(self.window_steps.all())
                and self.last_t is not None and self.last_t >= self.duration - 1e-9)

    def growth_tests(self) -> list[dict]:
        """The two trend tests of ``bounded``, each a dict: ``name`` (``growth``, then ``fast growth``), ``windows``
        (K, then 3 K), ``factor`` (growth_factor, growth_fast_factor), ``edges`` (K + 1,) s, ``centres`` (K,) s,
        ``envelopes`` and ``times`` (K, N, 6): the largest |signal| over each window (over the K windows, the largest
        of their three fine windows) and the control step where it was first reached."""
        fine, times = self.envelopes, self.envelope_time
        k = len(fine) // FAST
        grouped = fine.reshape(k, FAST, *fine.shape[1:])
        first = grouped.argmax(axis=1)[:, None]  # the first of equals: the earliest fine window
        coarse_times = np.take_along_axis(times.reshape(grouped.shape), first, axis=1)[:, 0]
        out = []
        for name, env, when, edges, factor in (
                ("growth", grouped.max(axis=1), coarse_times, self.window_edges[::FAST], self.growth_factor),
                ("fast growth", fine, times, self.window_edges, self.growth_fast_factor)):
            out.append({"name": name, "windows": len(env), "factor": factor, "edges": edges,
                        "centres": 0.5 * (edges[:-1] + edges[1:]), "envelopes": env, "times": when})
        return out

    def trend(self) -> list[np.ndarray]:
        """The trend of every signal's log-envelope in each of :meth:`growth_tests`, (3, N, 6) each: Sen's lower
        confidence bound, the Theil-Sen slope and Sen's upper bound (:func:`theil_sen` of ln(envelope +
        floor) on the windows' centres, the bounds one-sided at ``one_sided_level`` = growth_alpha / (2 x 6 N)
        each), times W: the natural log of the envelope's growth over the settled window. Computed once for the
        envelopes as they stand (the margins and the verdict ask for it)."""
        if self._trend_cache is not None and np.array_equal(self._trend_cache[0], self.envelopes):
            return self._trend_cache[1]
        span = self.duration - self.settle_time
        confidence = 1.0 - 2.0 * self.one_sided_level  # theilslopes' two-sided interval
        out = []
        for test in self.growth_tests():
            env = test["envelopes"]
            fit = np.empty((3,) + env.shape[1:])
            for i in range(env.shape[1]):
                for c in range(env.shape[2]):
                    fit[:, i, c] = np.array(theil_sen(np.log(env[:, i, c] + FLOORS[c]), test["centres"],
                                                      confidence)) * span
            out.append(fit)
        self._trend_cache = (self.envelopes.copy(), out)
        return out

    def _growth_margin(self) -> tuple[float, int]:
        """(margin, which test set it): min over the two tests of ln(factor) - the largest lower bound (Np); of
        equals, the first test."""
        margins = [math.log(test["factor"]) - float(fit[0].max()) for test, fit in zip(self.growth_tests(),
                                                                                        self.trend())]
        which = int(np.argmin(margins))
        return margins[which], which

    def _growth_scale(self) -> float:
        """``bounded``'s scale, its threshold in Np: ln(growth_factor); 1 Np when growth_factor <= 1 (envelopes that
        must shrink: no threshold above 0 to compare with)."""
        return math.log(self.growth_factor) if self.growth_factor > 1.0 else 1.0

    def _diverged(self) -> bool:
        return not self.finite or self.largest > self.bound

    def margins(self) -> dict[str, float]:
        """The margin of every verdict that applies, as :meth:`verdicts` would give it if the run ended now (without
        the details). The recording's margin series are these, sampled at the record period."""
        out = {}
        if self.n > 1 and self.min_gap[1] is not None:
            out["no_collision"] = self.min_gap[0] - self.L
            if self.contact_events:  # touching is colliding: at most minus the deepest penetration
                out["no_collision"] = min(out["no_collision"], -self.deepest[0])
        if self.R is not None and len(self.g_edges) and self.max_link[1] is not None:
            out["connectivity"] = self.R - self.max_link[0]
        if self.r0 is not None and self._region_judged():
            out["region_tracking"] = self.r0 + self.region_tolerance - float(self.max_dist_settled.max())
        if self._diverged():
            out["bounded"] = -math.inf
        elif self._growth_judged():
            out["bounded"] = self._growth_margin()[0]
        return out

    def _region_judged(self) -> bool:
        """Whether region_tracking has a settled window to judge: control steps from settle_time on, spanning at
        least ``region_window`` (one sample, or a moment, says nothing of staying in the region)."""
        return bool(self.settled_steps) and self.last_t - self.settle_time >= self.region_window - 1e-9

    def not_judged(self) -> dict[str, str]:
        """Why a verdict that could apply to this scenario was left out of this run. A run stopped early (a fault,
        Ctrl-C) says when it stopped (the fault's time, as ``STOPPED at`` and ``metrics.stopped_at_s`` have it; the
        last step judged is the control step before); otherwise the planned end is named."""
        out = {}
        ended = self.last_t if self.last_t is not None else 0.0
        early = self.stopped_at is not None and self.stopped_at < self.duration - 1e-9
        stopped = (f"the run stopped at t = {self.stopped_at:g} s (it was to end at {self.duration:g} s)" if early
                   else "")
        if not self.steps:  # stopped before its first control step (the controller's reset raised)
            why = f"{stopped or 'the run stopped at t = 0 s'} before its first control step: nothing was measured"
            if self.n > 1:
                out["no_collision"] = why
            if self.R is not None and len(self.g_edges):
                out["connectivity"] = why
        if self.r0 is not None and not self.settled_steps:
            out["region_tracking"] = (f"{stopped if early else f'the run ends at t = {ended:g} s'}, before "
                                      f"settle_time = {self.settle_time:g} s: convergence cannot be judged on the "
                                      "transient")
        elif self.r0 is not None and not self._region_judged():
            out["region_tracking"] = (f"{stopped if early else f'the run ends at t = {ended:g} s'}, "
                                      f"{ended - self.settle_time:g} s after settle_time = {self.settle_time:g} s: "
                                      f"staying in the region is judged over at least region_window = "
                                      f"{self.region_window:g} s")
        if self._diverged():
            pass
        elif self.duration <= self.settle_time + 1e-9:
            out["bounded"] = (f"{stopped if early else f'the run ends at t = {self.duration:g} s'}, before settle_time "
                              f"= {self.settle_time:g} s: there is no settled window to judge growth on; nothing "
                              "diverged")
        elif not self._window_ok:
            out["bounded"] = (f"the settled window [{self.settle_time:g}, {self.duration:g}] s is shorter than "
                              f"growth_window = {self.growth_window:g} s: over so short a window the task's own "
                              "manoeuvres move the envelopes; nothing diverged" + (f"; {stopped}" if early else ""))
        elif self.growth_windows < 3:
            out["bounded"] = (f"growth_windows = {self.growth_windows}: a trend needs at least 3 windows of the "
                              "settled window; nothing diverged")
        elif self.last_t is None or self.last_t < self.duration - 1e-9:
            out["bounded"] = (f"{stopped if early else f'the run ends at t = {ended:g} s'}, before the end of the "
                              f"settled window [{self.settle_time:g}, {self.duration:g}] s: growth is judged on its "
                              f"{self.growth_windows} windows complete (the last from "
                              f"{self.window_edges[-1 - FAST]:g} s); nothing diverged")
        elif not self.window_steps.all():
            out["bounded"] = (f"{int((self.window_steps == 0).sum())} of the {len(self.window_steps)} windows of "
                              f"{self._window_length:g} s of the settled window (3 growth_windows) hold no control "
                              "step: growth cannot be judged at this control period; nothing diverged")
        return out

    def verdicts(self) -> dict[str, Verdict]:
        out: dict[str, Verdict] = {}
        margins = self.margins()
        if "no_collision" in margins:
            dmin, pair, t = self.min_gap
            margin = margins["no_collision"]
            passed = margin > 0 and self.contact_events == 0
            first = self.first_contact
            contact = (("no hull contact" if self.contacts_detected else "hull contacts not detected "
                        "(physics.contacts = false): the distance alone is judged") if first is None else
                       f"{self.contact_events} contact event{'s' if self.contact_events > 1 else ''}, the first at "
                       f"t = {first[0]:.3f} s (vessels {first[1][0]}-{first[1][1]}), deepest penetration "
                       f"{1000 * self.deepest[0]:.1f} mm")
            at = (t, list(pair))  # the closest approach, unless a contact set the margin: the deepest (or the first)
            if self.contact_events and -self.deepest[0] < dmin - self.L:
                at = (self.deepest[2], self.deepest[1]) if self.deepest[1] is not None else first
            out["no_collision"] = Verdict(
                "no_collision", passed, margin, "m",
                {"min_distance": dmin, "pair": list(pair), "time": t, "L": self.L,
                 "contacts_detected": self.contacts_detected, "contact_events": self.contact_events,
                 "first_contact": None if first is None else {"time": first[0], "pair": first[1]},
                 "deepest_penetration": None if self.deepest[1] is None else
                 {"depth": self.deepest[0], "pair": self.deepest[1], "time": self.deepest[2]},
                 "first_violation": None if self.first_collision is None else
                 {"time": self.first_collision[0], "pair": self.first_collision[1]}},
                f"closest vessels {pair[0]}-{pair[1]}: {dmin:.3f} m at t = {t:.2f} s; {contact}", self.L,
                {"time": float(at[0]), "vessels": [int(v) for v in at[1]]},
            )
        if "connectivity" in margins:
            dmax, pair, t = self.max_link
            out["connectivity"] = Verdict(
                "connectivity", margins["connectivity"] > 0, margins["connectivity"], "m",
                {"max_link_distance": dmax, "link": list(pair), "time": t, "R": self.R, "links": len(self.g_edges),
                 "first_violation": None if self.first_break is None else
                 {"time": self.first_break[0], "link": self.first_break[1]}},
                f"longest link {pair[0]}-{pair[1]}: {dmax:.3f} m at t = {t:.2f} s (R = {self.R:g} m, "
                f"{len(self.g_edges)} link{'s' if len(self.g_edges) != 1 else ''})", self.R,
                {"time": float(t), "vessels": list(pair)},
            )
        if "region_tracking" in margins:
            worst = self.max_dist_settled
            k = int(np.argmax(worst))
            margin = margins["region_tracking"]
            entry = [None if math.isnan(e) else float(e) for e in self.first_entry]
            when = float(self.worst_time[k])
            out["region_tracking"] = Verdict(
                "region_tracking", margin > 0, margin, "m",
                {"max_distance": float(worst[k]), "vessel": k + 1, "time": when, "judged_from": self.settle_time,
                 "r0": self.r0, "region_tolerance": self.region_tolerance, "first_entry_time": entry},
                f"farthest from q0 after {self.settle_time:g} s: vessel {k + 1} at {worst[k]:.3f} m "
                f"(r0 = {self.r0:g} m + {self.region_tolerance:g} m)", self.r0 + self.region_tolerance,
                {"time": when, "vessels": [k + 1]},
            )
        if "bounded" in margins:
            out["bounded"] = self._bounded(margins["bounded"])
        return out

    def _bounded(self, margin: float) -> Verdict:
        scale = self._growth_scale()
        detail = {"finite": self.finite, "first_nonfinite_time": self.first_nonfinite, "largest_magnitude": self.largest,
                  "bound": self.bound, "growth_factor": self.growth_factor, "fault": self.fault_detail,
                  "test": "theil_sen", "growth_fast_factor": self.growth_fast_factor, "growth_alpha": self.growth_alpha,
                  "signals": self.signals, "one_sided_level": self.one_sided_level,
                  "windows": [[float(a), float(b)] for a, b in zip(self.window_edges[:-FAST:FAST],
                                                                   self.window_edges[FAST::FAST])],
                  "fast_windows": len(self.window_steps), "growth": None}
        if not self.finite:
            summary = f"diverged at t = {self.first_nonfinite:.3f} s" + (
                f": {self.fault_detail['message']}" if self.fault_detail else "")
            vessels = self.fault_detail["vessels"] if self.fault_detail and self.fault_detail.get("vessels") else None
            return Verdict("bounded", False, margin, "Np", detail, summary, scale,
                           {"time": self.first_nonfinite, "vessels": vessels})
        if self.largest > self.bound:
            return Verdict("bounded", False, margin, "Np", detail,
                           f"a magnitude reached {self.largest:.4g}, beyond bound = {self.bound:g}", scale,
                           {"time": self.largest_time, "vessels": None})
        _, which = self._growth_margin()
        test, fit = self.growth_tests()[which], self.trend()[which]
        i, c = np.unravel_index(int(np.argmax(fit[0])), fit[0].shape)  # the first of equals: vessel, then u ... N
        low, fitted, high = (math.exp(float(x)) for x in fit[:, i, c])
        env, times = test["envelopes"][:, i, c], test["times"][:, i, c]
        when = float(times[-1])  # the largest |signal| of the last window: where the envelope is
        detail["growth"] = {"test": test["name"], "windows": test["windows"], "factor": test["factor"], "ratio": low,
                            "lower_bound": low, "fitted": fitted, "upper_bound": high, "vessel": int(i) + 1,
                            "signal": SIGNALS[c], "unit": SIGNAL_UNITS[c], "floor": float(FLOORS[c]),
                            "envelopes": [float(e) for e in env], "envelope_times": [float(x) for x in times],
                            "last_window_time": when}
        level = 100.0 * (1.0 - self.growth_alpha)
        length = (self.duration - self.settle_time) / test["windows"]
        summary = (f"{test['name']} at least {low:.3f}x at {level:g} % (allowed {test['factor']:g}x over "
                   f"{test['windows']} windows of {length:.3g} s in [{self.settle_time:g}, {self.duration:g}] s): "
                   f"vessel {i + 1} {SIGNALS[c]}, fitted {fitted:.3f}x, {env[0]:.3g} -> {env[-1]:.3g} "
                   f"{SIGNAL_UNITS[c]}")
        return Verdict("bounded", margin > 0, margin, "Np", detail, summary, scale,
                       {"time": when, "vessels": [int(i) + 1], "signal": SIGNALS[c]})


#: How the closest-call line names each verdict's threshold (its scale).
_THRESHOLDS = {"no_collision": ("L", "m"), "connectivity": ("R", "m"), "region_tracking": ("r0 + tolerance", "m"),
               "bounded": ("ln growth_factor", "Np")}


def closest(verdicts: dict[str, Verdict]) -> Verdict | None:
    """The verdict with the smallest relative margin (margin / scale), failed or not: the first of equals, in the
    judge's order, a NaN last (as a campaign ranks its runs); None without verdicts."""
    if not verdicts:
        return None
    ranked = {k: (r if r == r else math.inf) for k, r in ((k, v.relative_margin) for k, v in verdicts.items())}
    return verdicts[min(ranked, key=ranked.get)]


def closest_call(verdicts: dict[str, Verdict]) -> dict | None:
    """``summary.json``'s ``closest_call``: {verdict, relative_margin, time, vessels} of :func:`closest`, or None."""
    v = closest(verdicts)
    if v is None:
        return None
    worst = _worst(v.worst)
    return {"verdict": v.name, "relative_margin": _json_number(v.relative_margin), "time": worst["time"],
            "vessels": worst["vessels"]}


def _percent(fraction: float) -> str:
    """A relative margin in %, signed: one decimal, or two significant digits below 0.1 % (never a +0.0 that hides
    a margin of 0.04 %)."""
    p = 100.0 * fraction
    if not math.isfinite(p):
        return f"{p} %"
    return f"{p:+.1f} %" if p == 0 or abs(p) >= 0.1 else f"{p:+.2g} %"


def _where(worst: dict | None) -> str:
    """A worst point in words: ``vessels 1-2 at t = 0.56 s``, ``vessel 6 N at t = 98.10 s``, ``t = 0.51 s``, or
    ``-`` without one."""
    worst = _worst(worst)
    t, vessels = worst["time"], worst["vessels"]
    who = ("" if not vessels else f"vessel {vessels[0]}" if len(vessels) == 1 else
           f"vessels {'-'.join(map(str, vessels))}" if len(vessels) == 2 else f"vessels {', '.join(map(str, vessels))}")
    if worst.get("signal"):
        who = f"{who} {worst['signal']}".strip()
    when = "" if t is None or not math.isfinite(t) else f"t = {t:.2f} s"
    return " at ".join(p for p in (who, when) if p) or "-"


def _threshold(v: Verdict) -> str:
    label, unit = _THRESHOLDS.get(v.name, (None, v.unit))
    if v.unit == "checks":
        return f"{v.scale:g} checks"
    if unit == "Np":  # bounded: ln growth_factor
        return f"{label} = {v.scale:.3g} Np" if label else f"{v.scale:.3g} Np"
    value = f"{v.scale:g}x" if unit == "x" else f"{v.scale:g} {unit}"
    return f"{label} = {value}" if label else value


def closest_call_line(verdicts: dict[str, Verdict]) -> str | None:
    """The table's last line: ``closest call: region_tracking, +2.4 % of its threshold (r0 + tolerance = 5.1 m),
    vessel 8 at t = 65.00 s``; None without verdicts."""
    v = closest(verdicts)
    if v is None:
        return None
    where = _where(v.worst)
    return (f"closest call: {v.name}, {_percent(v.relative_margin)} of its threshold ({_threshold(v)})"
            + ("" if where == "-" else f", {where}"))


def table(verdicts: dict[str, Verdict]) -> str:
    """The verdicts as a text table, for the terminal: each verdict's result, margin, relative margin (margin /
    scale, in %), worst point and detail, one line per verdict (a log stays greppable; a narrow terminal wraps it),
    then a line naming the closest call (:func:`closest_call_line`; none without verdicts)."""
    if not verdicts:
        return "no verdict was judged (the claims not judged are listed below)"
    rows = [("verdict", "result", "margin", "relative", "worst point", "detail")]
    for v in verdicts.values():
        digits = 0 if v.unit == "checks" else 3  # a count
        m = f"{v.margin:+.{digits}f} {v.unit}" if math.isfinite(v.margin) else f"{v.margin} {v.unit}"
        rows.append((v.name, "PASS" if v.passed else "FAIL", m, _percent(v.relative_margin), _where(v.worst),
                     v.summary))
    widths = [max(len(r[k]) for r in rows) for k in range(5)]
    lines = [(f"{r[0]:<{widths[0]}}  {r[1]:<{widths[1]}}  {r[2]:>{widths[2]}}  {r[3]:>{widths[3]}}  "
              f"{r[4]:<{widths[4]}}  {r[5]}").rstrip() for r in rows]
    last = closest_call_line(verdicts)
    return "\n".join(lines + ([] if last is None else [last]))
