"""Verdicts: the four claims of Theorem 1 of Sun & Ge (2014), judged on every control step, each with a signed margin.

A margin is a robustness value in the sense of signal temporal logic: positive when the claim held, by that much;
negative when it failed, by that much. A verdict that does not apply to a scenario is left out, never passed.

* ``no_collision`` (m): min over pairs and control steps of ||q_i - q_j|| - L; it also fails when MuJoCo reports
  any hull contact.
* ``connectivity`` (m): R - max over the initial links G (eq. (5)) and control steps of ||q_i - q_j||. Left out
  without a communication radius or without links.
* ``region_tracking`` (m): r0 + region_tolerance - max over vessels and control steps with t >= settle_time of
  ||q_i - q0||. Also reports when each vessel first entered the region. Left out without a target.
* ``bounded`` (orders of magnitude): log10(bound / largest magnitude) over states, tau and V1, and -inf when any was
  not finite. Also reports the maximum of V1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.potentials import PotentialParams, fleet_potentials
from harness.neighbours import closest_pair, pairs_within


@dataclass
class Verdict:
    name: str
    passed: bool
    margin: float
    unit: str
    detail: dict = field(default_factory=dict)
    summary: str = ""

    def as_dict(self) -> dict:
        return {"passed": self.passed, "margin": _json_number(self.margin), "unit": self.unit, "detail": self.detail}


def _json_number(x: float):
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf" if x < 0 else "nan")


def potentials_for(scenario, controller):
    """The potentials V1 is judged and recorded with: the controller's own when it offers them as ``controller.p``, a
    :class:`controllers.potentials.PotentialParams` (the bundled region-tracking law does), else the scenario's
    geometry with the default (smooth) gains. None without a target. (Anything else called ``p``, a gain say, is
    not potentials and is ignored.)"""
    if scenario.target is None:
        return None
    p = getattr(controller, "p", None)
    if isinstance(p, PotentialParams):
        return p
    f = scenario.fleet
    return PotentialParams(r0=scenario.target.params["radius"], L=f.collision_distance, r=f.danger_radius,
                           R=f.communication_radius)


class Monitor:
    """Accumulates what the verdicts need, one control step at a time (vessels are numbered from 1 in reports).

    An observer of :class:`harness.env.FleetEnv`: :meth:`on_step` judges each step, :meth:`on_fault` a fault.
    """

    timing_key = "verdicts"

    @classmethod
    def for_scenario(cls, scenario, g_edges: np.ndarray, potentials: PotentialParams | None) -> "Monitor":
        """The monitor of a scenario's claims, with its initial links G (eq. (5)) and the potentials of V1."""
        fleet = scenario.fleet
        return cls(n=fleet.n, L=fleet.collision_distance, g_edges=g_edges, R=fleet.communication_radius,
                   r0=None if scenario.target is None else scenario.target.params["radius"], potentials=potentials,
                   **scenario.verdicts)

    def __init__(self, *, n: int, L: float, g_edges: np.ndarray, R: float | None, r0: float | None,
                 settle_time: float, region_tolerance: float, bound: float, potentials: PotentialParams | None):
        self.n, self.L, self.R, self.r0 = n, L, R, r0
        self.g_edges = np.asarray(g_edges, dtype=int).reshape(-1, 2)
        self.settle_time, self.region_tolerance, self.bound = settle_time, region_tolerance, bound
        self.potentials = potentials
        self.min_gap = (math.inf, None, None)  # (distance, pair, t)
        self.max_link = (-math.inf, None, None)
        self.contacts = 0
        self.first_contact = None
        self.first_entry = [None] * n
        self.max_dist_settled = np.full(n, -math.inf)
        self.last_dist = None
        self.last_t = None
        self.settled_steps = 0
        self.largest = 0.0
        self.finite = True
        self.first_nonfinite = None
        self.max_v1 = -math.inf
        self.steps = 0
        self.fault_detail = None
        self.first_collision = None  # (t, pair): the first step with ||q_i - q_j|| <= L (P_ij's domain left)
        self.first_break = None  # (t, link): the first step with a link >= R (Q_ij's domain left)
        self.last_potentials = None  # the terms of V1 at the last step judged (for the recorder)

    def on_step(self, step) -> None:
        """Judge a :class:`harness.env.Step`."""
        target = step.target
        self.last_potentials = self.update(step.t, step.eta, step.nu, step.tau, None if target is None else target.q0,
                                           None if target is None else target.eta_d, step.contacts)

    def on_fault(self, fault) -> None:
        self.fault(fault)

    def update(self, t: float, eta: np.ndarray, nu: np.ndarray, tau: np.ndarray, q0: np.ndarray | None,
               eta_d: np.ndarray | None, contacts: int) -> dict | None:
        """Judge one control step. Returns the potentials of this step (or None), for the recorder."""
        self.steps += 1
        self.last_t = t
        q = eta[:, :2]
        finite = bool(np.all(np.isfinite(eta)) and np.all(np.isfinite(nu)) and np.all(np.isfinite(tau)))
        if self.n > 1 and finite:
            dmin, i, j = closest_pair(q)
            if dmin < self.min_gap[0]:
                self.min_gap = (dmin, (i + 1, j + 1), t)
            if dmin <= self.L and self.first_collision is None:
                self.first_collision = (t, [i + 1, j + 1])
        if len(self.g_edges):
            dl = np.sqrt(((q[self.g_edges[:, 0]] - q[self.g_edges[:, 1]]) ** 2).sum(axis=1))
            k = int(np.argmax(dl))
            if dl[k] > self.max_link[0]:
                self.max_link = (float(dl[k]), (int(self.g_edges[k, 0]) + 1, int(self.g_edges[k, 1]) + 1), t)
            if self.R is not None and dl[k] >= self.R and self.first_break is None:
                self.first_break = (t, [int(self.g_edges[k, 0]) + 1, int(self.g_edges[k, 1]) + 1])
        if contacts:
            self.contacts += contacts
            if self.first_contact is None:
                self.first_contact = t
        pots = None
        if q0 is not None:
            dist = np.sqrt(((q - q0) ** 2).sum(axis=1))
            self.last_dist = dist
            for i in np.flatnonzero(dist <= self.r0):
                if self.first_entry[i] is None:
                    self.first_entry[i] = t
            if t >= self.settle_time - 1e-9:
                self.max_dist_settled = np.maximum(self.max_dist_settled, dist)
                self.settled_steps += 1
            if self.potentials is not None:
                pots = fleet_potentials(self.potentials, eta, eta_d, self.g_edges,
                                        pairs=pairs_within(q, self.potentials.r) if finite else None,
                                        gradient=False)
                finite &= bool(np.isfinite(pots["V1"]))
                if np.isfinite(pots["V1"]):
                    self.max_v1 = max(self.max_v1, float(pots["V1"]))
        if finite:
            mags = [np.abs(eta[:, :2]).max(), np.abs(nu).max(), np.abs(tau).max()]
            self.largest = max(self.largest, *map(float, mags), self.max_v1 if self.max_v1 > -math.inf else 0.0)
        elif self.finite:
            self.finite = False
            self.first_nonfinite = t
        return pots

    def fault(self, fault) -> None:
        """A run stopped by a fault: divergence (non-finite state or tau, a MuJoCo warning or error) fails ``bounded``."""
        if fault.kind in ("non_finite_state", "non_finite_tau", "mujoco_warning", "mujoco_error") and self.finite:
            self.finite = False
            self.first_nonfinite = fault.time
            self.fault_detail = fault.as_dict()

    def margins(self) -> dict[str, float]:
        """The margin of every verdict that applies, as :meth:`verdicts` would give it if the run ended now (without
        the details): before ``settle_time``, region_tracking is judged at the last step, as for a short run."""
        out = {}
        if self.n > 1 and self.min_gap[1] is not None:
            out["no_collision"] = self.min_gap[0] - self.L
        if self.R is not None and len(self.g_edges) and self.max_link[1] is not None:
            out["connectivity"] = self.R - self.max_link[0]
        if self.r0 is not None and self.last_dist is not None:
            worst = self.max_dist_settled if self.settled_steps else self.last_dist
            out["region_tracking"] = self.r0 + self.region_tolerance - float(worst.max())
        out["bounded"] = math.log10(self.bound / max(self.largest, 1e-300)) if self.finite else -math.inf
        return out

    def verdicts(self) -> dict[str, Verdict]:
        out: dict[str, Verdict] = {}
        if self.n > 1 and self.min_gap[1] is not None:
            dmin, pair, t = self.min_gap
            margin = dmin - self.L
            passed = margin > 0 and self.contacts == 0
            out["no_collision"] = Verdict(
                "no_collision", passed, margin, "m",
                {"min_distance": dmin, "pair": list(pair), "time": t, "L": self.L, "hull_contacts": self.contacts,
                 "first_contact_time": self.first_contact,
                 "first_violation": None if self.first_collision is None else
                 {"time": self.first_collision[0], "pair": self.first_collision[1]}},
                f"closest vessels {pair[0]}-{pair[1]}: {dmin:.3f} m at t = {t:.2f} s; {self.contacts} hull contacts",
            )
        if self.R is not None and len(self.g_edges) and self.max_link[1] is not None:
            dmax, pair, t = self.max_link
            out["connectivity"] = Verdict(
                "connectivity", self.R - dmax > 0, self.R - dmax, "m",
                {"max_link_distance": dmax, "link": list(pair), "time": t, "R": self.R, "links": len(self.g_edges),
                 "first_violation": None if self.first_break is None else
                 {"time": self.first_break[0], "link": self.first_break[1]}},
                f"longest link {pair[0]}-{pair[1]}: {dmax:.3f} m at t = {t:.2f} s (R = {self.R:g} m, "
                f"{len(self.g_edges)} links)",
            )
        if self.r0 is not None and self.last_dist is not None:
            worst = self.max_dist_settled if self.settled_steps else self.last_dist
            judged_from = self.settle_time if self.settled_steps else self.last_t
            k = int(np.argmax(worst))
            margin = self.r0 + self.region_tolerance - float(worst[k])
            entry = [None if e is None else float(e) for e in self.first_entry]
            out["region_tracking"] = Verdict(
                "region_tracking", margin > 0, margin, "m",
                {"max_distance": float(worst[k]), "vessel": k + 1, "judged_from": judged_from, "r0": self.r0,
                 "region_tolerance": self.region_tolerance, "first_entry_time": entry},
                f"farthest from q0 after {judged_from:g} s: vessel {k + 1} at {worst[k]:.3f} m "
                f"(r0 = {self.r0:g} m + {self.region_tolerance:g} m)",
            )
        margin = math.log10(self.bound / max(self.largest, 1e-300)) if self.finite else -math.inf
        out["bounded"] = Verdict(
            "bounded", self.finite and margin > 0, margin, "decades",
            {"finite": self.finite, "first_nonfinite_time": self.first_nonfinite, "largest_magnitude": self.largest,
             "bound": self.bound, "max_V1": self.max_v1 if self.max_v1 > -math.inf else None,
             "fault": self.fault_detail},
            ("all finite" if self.finite else f"diverged at t = {self.first_nonfinite:.3f} s"
             + (f": {self.fault_detail['message']}" if self.fault_detail else ""))
            + (f"; max V1 = {self.max_v1:.4g}" if self.max_v1 > -math.inf else ""),
        )
        return out


def table(verdicts: dict[str, Verdict]) -> str:
    """The verdicts as a text table, for the terminal."""
    rows = [("verdict", "result", "margin", "detail")]
    for v in verdicts.values():
        digits = 0 if v.unit == "checks" else 3  # a count
        m = f"{v.margin:+.{digits}f} {v.unit}" if math.isfinite(v.margin) else f"{v.margin} {v.unit}"
        rows.append((v.name, "PASS" if v.passed else "FAIL", m, v.summary))
    widths = [max(len(r[k]) for r in rows) for k in range(3)]
    return "\n".join(f"{r[0]:<{widths[0]}}  {r[1]:<{widths[1]}}  {r[2]:>{widths[2]}}  {r[3]}" for r in rows)
