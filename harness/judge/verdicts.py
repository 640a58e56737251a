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
* ``bounded`` (a growth factor): the paper's signals are *ultimately* bounded, so over the settled window
  [settle_time, T] they must not keep growing. The window is cut in two halves of equal length; for every vessel
  and every component of nu and tau, the envelope (the largest magnitude) over the second half, plus a floor, is
  divided by that over the first half, plus the same floor. The growth g is the largest such ratio, and the margin
  is ``growth_factor - g`` (default 2: the envelope may not double). The floors (:data:`FLOORS`: 0.01 m/s, 0.01 m/s,
  0.01 rad/s, 0.1 N, 0.1 N, 0.1 N m) keep signals that are all but zero from making a ratio of noise. It fails with
  -inf when anything was not finite, a fault of divergence stopped the run, or a magnitude exceeded ``bound``; it is
  left out (unless it failed so) when the run ends before the second half begins, or when the settled window is
  shorter than ``growth_window`` (30 s): over a short window the task's own manoeuvres move the envelopes (the
  paper's target turns, and over [30, 40] s the yaw moment of one vessel grows 14-fold with nothing diverging; from
  a 30 s window on, the paper's growth stays below 1.42).

Every verdict has a scale, its threshold in its unit, and so a relative margin, margin / scale
(:func:`relative_margin`), and a worst point (:attr:`Verdict.worst`): the control step's time and the vessel or pair
where its margin was set (for ``bounded``, the vessel and signal of the largest growth, at the step of that
signal's largest magnitude in the second half of the window). The run's *closest call* (:func:`closest_call`, the
last line of :func:`table`) is the verdict of the smallest relative margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from harness.truth.geometry import DIRECT_BELOW, closest_pair
from harness.judge.measures import measure_step

#: Floors of the growth ratio of ``bounded``, per component of nu (u, v, r) then tau (X, Y, N).
FLOORS = np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])
SIGNALS = ("u", "v", "r", "X", "Y", "N")
SIGNAL_UNITS = ("m/s", "m/s", "rad/s", "N", "N", "N m")
DIVERGENCE = ("non_finite_state", "non_finite_tau", "mujoco_warning", "mujoco_error")
_NO_Q0 = np.zeros(2)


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
    ``connectivity``, r0 + region_tolerance for ``region_tracking``, growth_factor for ``bounded``, the number of
    checks for ``information_structure``. Metres and growth factors then compare: a campaign's worst run, and
    falsification's objective, is the run with the smallest relative margin over its verdicts."""
    return float(margin) / float(scale)


def _json_number(x: float):
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf" if x < 0 else "nan")


class Monitor:
    """Accumulates what the verdicts need, one control step at a time (vessels are numbered from 1 in reports).

    An observer of :class:`harness.loop.env.FleetEnv`: :meth:`on_step` judges each step, :meth:`on_fault` a fault.
    ``duration`` (s) places the two halves of the settled window of ``bounded``.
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
                 settle_time: float, region_tolerance: float, bound: float, growth_factor: float = 2.0,
                 growth_window: float = 30.0, stage_spacing: float = 0.005, contacts: bool = True):
        self.n, self.L, self.R, self.r0 = n, L, R, r0
        self.g_edges = np.asarray(g_edges, dtype=int).reshape(-1, 2)
        self._g = np.ascontiguousarray(self.g_edges, dtype=np.int64)
        self.settle_time, self.region_tolerance, self.bound = settle_time, region_tolerance, bound
        self.growth_factor = growth_factor
        self.growth_window = growth_window
        self._window_ok = duration - settle_time >= growth_window - 1e-9
        self.duration = duration
        self.split = settle_time + (duration - settle_time) / 2.0  # where the second half of the settled window begins
        self.stage_spacing = stage_spacing  # s between the integrator's evaluations (where contacts are found)
        self.contacts_detected = contacts
        self.min_gap = (math.inf, None, None)  # (distance, pair, t)
        self._last_gap = None  # the closest distance at the last step (prunes the KD-tree search)
        self.max_link = (-math.inf, None, None)
        self.contact_events = 0
        self.first_contact = None  # (t, pair) of the first event
        self.deepest = (0.0, None, None)  # (penetration depth, pair, t)
        self._touching: dict[tuple[int, int], float] = {}  # pair -> the last time it was seen in contact
        self.first_entry = np.full(n, np.nan)  # s: when each vessel first came within r0 of q0 (NaN: not yet)
        self.max_dist_settled = np.full(n, -math.inf)
        self.worst_time = np.full(n, np.nan)  # s: the control step of each vessel's largest settled distance
        self.last_t = None
        self.settled_steps = 0
        self.largest = 0.0
        self.finite = True
        self.first_nonfinite = None
        self.envelopes = np.zeros((2, n, 6))  # the largest |nu|, |tau| of each vessel in each half of the window
        self.envelope_time = np.full((2, n, 6), np.nan)  # s: the control step of each of those largest magnitudes
        self.largest_time = None  # s: the control step of the largest magnitude (of the finite steps)
        self.stopped_at = None  # s: when a fault (or Ctrl-C) stopped the run, as the fault has it
        self.half_steps = [0, 0]
        self.steps = 0
        self.fault_detail = None
        self.first_collision = None  # (t, pair): the first step with ||q_i - q_j|| <= L (P_ij's domain left)
        self.first_break = None  # (t, link): the first step with a link >= R (Q_ij's domain left)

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

        The step's measures are compiled (:func:`harness.judge.measures.measure_step`); the closest pair of a large fleet
        comes from a KD-tree (:func:`harness.truth.geometry.closest_pair`)."""
        self.steps += 1
        self.last_t = t
        settled = t >= self.settle_time - 1e-9
        half = 1 if t >= self.split - 1e-9 else 0
        direct = self.n < DIRECT_BELOW
        has_q0 = q0 is not None
        finite, dmin, i, j, link, k, largest = measure_step(
            _floats(eta), _floats(nu), _floats(tau), q0 if has_q0 else _NO_Q0, has_q0, self._g, direct,
            -1.0 if self.r0 is None else float(self.r0), settled, half, self.first_entry, float(t),
            self.max_dist_settled, self.envelopes, self.worst_time, self.envelope_time)
        if self.n > 1 and finite:
            if not direct:  # a KD-tree, its search pruned just beyond the last step's closest distance
                last = self._last_gap
                dmin, i, j = closest_pair(eta[:, :2], bound=None if last is None else 1.05 * last + 1e-6)
                self._last_gap = dmin
            if dmin < self.min_gap[0]:
                self.min_gap = (dmin, (i + 1, j + 1), t)
            if dmin <= self.L and self.first_collision is None:
                self.first_collision = (t, [i + 1, j + 1])
        if k >= 0:
            if link > self.max_link[0]:
                self.max_link = (link, (int(self._g[k, 0]) + 1, int(self._g[k, 1]) + 1), t)
            if self.R is not None and link >= self.R and self.first_break is None:
                self.first_break = (t, [int(self._g[k, 0]) + 1, int(self._g[k, 1]) + 1])
        if has_q0 and settled:
            self.settled_steps += 1
        if not finite:
            if self.finite:
                self.finite = False
                self.first_nonfinite = t
            return
        if largest > self.largest:
            self.largest, self.largest_time = largest, t
        if settled:
            self.half_steps[half] += 1

    def fault(self, fault) -> None:
        """A run stopped by a fault: divergence (non-finite state or tau, a MuJoCo warning or error) fails ``bounded``;
        every fault (a controller's too, and Ctrl-C) ends the run early, which :meth:`not_judged` says."""
        self.stopped_at = float(fault.time)
        if fault.kind in DIVERGENCE and self.finite:
            self.finite = False
            self.first_nonfinite = fault.time
            self.fault_detail = fault.as_dict()

    # --- the verdicts -----------------------------------------------------------------------------------------------

    def _growth(self):
        """(g, vessel, component) of ``bounded``: the largest ratio of the envelopes of the two halves."""
        ratio = (self.envelopes[1] + FLOORS) / (self.envelopes[0] + FLOORS)
        i, c = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        return float(ratio[i, c]), int(i), int(c)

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
        if self.r0 is not None and self.settled_steps:
            out["region_tracking"] = self.r0 + self.region_tolerance - float(self.max_dist_settled.max())
        if self._diverged():
            out["bounded"] = -math.inf
        elif self._window_ok and self.half_steps[0] and self.half_steps[1]:
            out["bounded"] = self.growth_factor - self._growth()[0]
        return out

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
        elif not (self.half_steps[0] and self.half_steps[1]):
            out["bounded"] = (f"{stopped if early else f'the run ends at t = {ended:g} s'}, before the second half "
                              f"of the settled window [{self.settle_time:g}, {self.duration:g}] s (from "
                              f"{self.split:g} s): growth cannot be judged; nothing diverged")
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
        detail = {"finite": self.finite, "first_nonfinite_time": self.first_nonfinite, "largest_magnitude": self.largest,
                  "bound": self.bound, "growth_factor": self.growth_factor, "fault": self.fault_detail,
                  "windows": [[self.settle_time, self.split], [self.split, self.duration]], "growth": None}
        if not self.finite:
            summary = f"diverged at t = {self.first_nonfinite:.3f} s" + (
                f": {self.fault_detail['message']}" if self.fault_detail else "")
            vessels = self.fault_detail["vessels"] if self.fault_detail and self.fault_detail.get("vessels") else None
            return Verdict("bounded", False, margin, "x", detail, summary, self.growth_factor,
                           {"time": self.first_nonfinite, "vessels": vessels})
        if self.largest > self.bound:
            return Verdict("bounded", False, margin, "x", detail,
                           f"a magnitude reached {self.largest:.4g}, beyond bound = {self.bound:g}", self.growth_factor,
                           {"time": self.largest_time, "vessels": None})
        g, i, c = self._growth()
        e1, e2 = float(self.envelopes[0, i, c]), float(self.envelopes[1, i, c])
        when = float(self.envelope_time[1, i, c])  # the largest |signal| of the second half: where the envelope is
        detail["growth"] = {"ratio": g, "vessel": i + 1, "signal": SIGNALS[c], "unit": SIGNAL_UNITS[c],
                            "first_half_envelope": e1, "second_half_envelope": e2, "floor": float(FLOORS[c]),
                            "first_half_time": float(self.envelope_time[0, i, c]), "second_half_time": when}
        summary = (f"envelope growth {g:.3f}x (allowed {self.growth_factor:g}x): vessel {i + 1} {SIGNALS[c]} "
                   f"{e1:.3g} -> {e2:.3g} {SIGNAL_UNITS[c]} from [{self.settle_time:g}, {self.split:g}) to "
                   f"[{self.split:g}, {self.duration:g}] s")
        return Verdict("bounded", margin > 0, margin, "x", detail, summary, self.growth_factor,
                       {"time": when, "vessels": [i + 1], "signal": SIGNALS[c]})


#: How the closest-call line names each verdict's threshold (its scale).
_THRESHOLDS = {"no_collision": ("L", "m"), "connectivity": ("R", "m"), "region_tracking": ("r0 + tolerance", "m"),
               "bounded": ("growth_factor", "x")}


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
