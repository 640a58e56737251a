"""A conformance check of the information structure, for any controller: is tau_i a function of what vessel i knows?

The paper's law is decentralised (Section II): vessel i uses its own state, the target, and the states of the
vessels in G_i (eq. (5)) and H_i(t) (Definition 2), nothing else. The harness builds each observation that way
(:mod:`harness.loop.neighbours`), but the packed :class:`controllers.base.Observations` hold every vessel's own row in
``eta`` and ``nu``, so a controller could read a non-neighbour's state and nothing would say so. This check would.

:class:`InformationStructureCheck` wraps the controller under test, the way a Gymnasium wrapper wraps an
environment. At K control steps spread evenly over the run (:data:`DEFAULT_STEPS`, the first and the last among
them) it deep-copies the controller before it acts, lets the controller itself act as usual, and then, for every
vessel i, calls a fresh copy with the same observation except that every other vessel has a different, plausible
state: moved 1-3 m (staying farther than r from vessel i), turned by 0.3-1.5 rad, with its velocities changed, in
its own rows of ``eta`` and ``nu`` and in every other vessel's edge rows about it. Only what vessel i knows stays:
its own rows and its own edge rows (what it received of its neighbours, which over imperfect links is not their
own rows). tau_i must come out bit-identical: it may depend on a neighbour only through the edge rows. The controller itself is never called with a perturbed observation,
so the run is the same with or without the check: each probe gets its own copy of the observation as the controller
received it (a controller may change its observation in place), and the process-wide random generators (numpy's
legacy one and ``random``) are set for each probe to what they were before the controller acted, then put back to
what the controller left.

A violation fails the verdict ``information_structure``; its detail names the vessel, the time and a
vessel whose state changed tau_i (found by bisecting the perturbed vessels, non-neighbours first). The margin counts
checks, one per vessel at a sampled step (with another vessel to perturb): their number when all passed, minus the number that failed
otherwise (-inf when the controller cannot be copied). It costs, per sampled step, N + 1 deep copies of the
controller and N calls of ``act`` (more on a violation, to bisect).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import random
import time

import numpy as np

from controllers.base import Observations

DEFAULT_STEPS = 20


class InformationStructureCheck:
    """Wraps ``controller`` (same ``reset`` and ``act``) and checks it at ``steps`` of the ``n_control + 1`` control
    steps. ``danger_radius`` is r (perturbed non-neighbours stay beyond it); ``seed`` seeds the perturbations."""

    def __init__(self, controller, *, n_control: int, danger_radius: float, steps: int = DEFAULT_STEPS, seed: int = 0):
        self.controller = controller
        count = max(1, min(int(steps), n_control + 1))
        self.sampled = sorted({int(k) for k in np.round(np.linspace(0, n_control, count))})
        self._sampled = set(self.sampled)
        self.r = float(danger_radius)
        self.seed = int(seed)
        self._k = 0
        self.checked_steps: list[float] = []
        self.checks = 0
        self.violations = 0
        self.first_violation: dict | None = None
        self.error: str | None = None
        self.spent = 0.0  # s of wall time in the check (copies and probes), apart from the controller's own act

    def reset(self, n_vessels: int, control_period: float) -> None:
        self.controller.reset(n_vessels, control_period)
        self._k = 0

    def act(self, observations: Observations):
        k = self._k
        self._k += 1
        if k not in self._sampled or self.error is not None:
            return self.controller.act(observations)
        c0 = time.perf_counter()
        try:
            snapshot = copy.deepcopy(self.controller)
        except Exception as exc:  # noqa: BLE001 - a result of the check, not a crash
            self.error = f"the controller cannot be deep-copied ({type(exc).__name__}: {exc}), so it cannot be checked"
            self.spent += time.perf_counter() - c0
            return self.controller.act(observations)
        seen = copy.deepcopy(observations)  # as the controller got it: it may change its observation in place
        before = _global_random_state()  # and draw from the global generators, which a copy does not carry
        self.spent += time.perf_counter() - c0
        tau = self.controller.act(observations)
        c0 = time.perf_counter()
        after = _global_random_state()
        try:
            self._probe(snapshot, seen, np.asarray(tau, dtype=float), k, before)
        finally:
            _set_global_random_state(after)  # the run goes on as if nothing had been probed
        self.spent += time.perf_counter() - c0
        return tau

    # --- the probes -------------------------------------------------------------------------------------------------

    def _probe(self, snapshot, obs: Observations, tau: np.ndarray, k: int, random_state) -> None:
        n = obs.n
        if tau.ndim != 2 or tau.shape[0] != n or tau.shape[1] not in (3, 5):
            return  # the harness reports a malformed tau (or malformed thruster commands) itself
        self.checked_steps.append(obs.t)
        self._random_state = random_state
        for i in range(n):
            known = set(obs.edge_j[obs.edge_i == i].tolist())
            # every vessel but i is perturbed: its own rows of eta and nu (which vessel i never measures) and every
            # other vessel's edge rows about it; vessel i's own edge rows keep what arrived. Non-neighbours first.
            others = [j for j in range(n) if j != i and j not in known] + sorted(known - {i})
            if not others:
                continue
            self._known = known
            rng = np.random.default_rng([self.seed, k, i])
            eta, nu = self._plausible(obs, i, others, rng)
            self.checks += 1
            changed, probe = self._changes(snapshot, obs, i, tau, others, eta, nu)
            if not changed:
                continue
            self.violations += 1
            if self.first_violation is None:
                self.first_violation = self._culprit(snapshot, obs, i, tau, others, eta, nu, probe)

    def _plausible(self, obs: Observations, i: int, others: list[int], rng) -> tuple[np.ndarray, np.ndarray]:
        """New states for the vessels ``others``: moved, turned and sped up or slowed, still outside vessel i's
        danger radius."""
        eta, nu = obs.eta.copy(), obs.nu.copy()
        m = len(others)
        angle = rng.uniform(0.0, 2.0 * np.pi, m)
        shift = rng.uniform(1.0, 3.0, m)
        q = eta[others, :2] + shift[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        away = q - eta[i, :2]
        dist = np.linalg.norm(away, axis=1)
        near = dist <= self.r + 0.5
        if near.any():  # push it back out beyond r, along the same bearing from vessel i (or any, if on top of it)
            unit = np.where(dist[near, None] > 1e-9, away[near] / np.maximum(dist[near, None], 1e-9), [1.0, 0.0])
            q[near] = eta[i, :2] + unit * (self.r + rng.uniform(0.5, 2.0, int(near.sum())))[:, None]
        eta[others, :2] = q
        eta[others, 2] += rng.choice([-1.0, 1.0], m) * rng.uniform(0.3, 1.5, m)
        nu[others] += rng.choice([-1.0, 1.0], (m, 3)) * rng.uniform([0.1, 0.05, 0.05], [0.5, 0.2, 0.3], (m, 3))
        return eta, nu

    def _changes(self, snapshot, obs, i, tau, subset, eta, nu):
        """Whether tau_i changes when the vessels ``subset`` take their perturbed states (and the probe's tau_i)."""
        eta_p, nu_p = obs.eta.copy(), obs.nu.copy()
        eta_p[subset], nu_p[subset] = eta[subset], nu[subset]
        # the edge rows about the perturbed vessels carry their new states; every other row keeps what arrived
        # (over imperfect links, [links], that is not the sender's own row of eta and nu)
        rows = np.isin(obs.edge_j, subset) & (obs.edge_i != i)  # vessel i's own edge rows keep what arrived
        edge_eta, edge_nu = obs.edge_eta.copy(), obs.edge_nu.copy()
        edge_eta[rows], edge_nu[rows] = eta_p[obs.edge_j[rows]], nu_p[obs.edge_j[rows]]
        perturbed = dataclasses.replace(copy.deepcopy(obs), eta=eta_p, nu=nu_p, edge_eta=edge_eta, edge_nu=edge_nu)
        _set_global_random_state(self._random_state)  # the draws the controller itself had before it acted
        try:
            probe = np.asarray(copy.deepcopy(snapshot).act(perturbed), dtype=float)
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - it cannot act on what it could receive: a violation
            return True, f"raised {type(exc).__name__}: {exc}"
        if probe.shape != tau.shape:
            return True, f"returned tau of shape {probe.shape}"
        return probe[i].tobytes() != tau[i].tobytes(), probe[i]

    def _culprit(self, snapshot, obs, i, tau, others, eta, nu, probe) -> dict:
        """The first violation's detail, with a non-neighbour whose state alone changes tau_i (by bisection), or the
        smallest group found when no single one does."""
        group = list(others)
        while len(group) > 1:
            half = len(group) // 2
            a, b = group[:half], group[half:]
            if self._changes(snapshot, obs, i, tau, a, eta, nu)[0]:
                group = a
            elif self._changes(snapshot, obs, i, tau, b, eta, nu)[0]:
                group = b
            else:
                break
        detail = {"vessel": i + 1, "time": obs.t, "non_neighbour": group[0] + 1,
                  "non_neighbours": [j + 1 for j in group], "tau": tau[i].tolist(),
                  "neighbours_own_row": all(j in self._known for j in group)}
        if isinstance(probe, str):
            detail["perturbed"] = probe
        else:
            detail["tau_perturbed"] = probe.tolist()
        return detail

    # --- the verdict ------------------------------------------------------------------------------------------------

    def verdict(self):
        """The ``information_structure`` verdict, or None when nothing could be checked (no vessel had an
        other vessel at the steps reached): a verdict that does not apply is left out, never passed."""
        from harness.judge.verdicts import Verdict

        detail = {"sampled_steps": len(self.sampled), "checked_times": self.checked_steps, "checks": self.checks,
                  "violations": self.violations, "first_violation": self.first_violation, "error": self.error}
        if self.error is not None:
            return Verdict("information_structure", False, -math.inf, "checks", detail, self.error, max(1, self.checks))
        if self.checks == 0:
            return None
        if self.violations == 0:
            return Verdict("information_structure", True, float(self.checks), "checks", detail,
                           f"every tau_i bit-identical when what vessel i does not know changes: {self.checks} checks at "
                           f"{len(self.checked_steps)} steps", float(self.checks))
        v = self.first_violation
        who = (f"non-neighbour {v['non_neighbour']}" if len(v["non_neighbours"]) == 1
               else f"non-neighbours {', '.join(map(str, v['non_neighbours']))} together")
        if v.get("neighbours_own_row"):
            who = (f"the own row of neighbour {v['non_neighbour']} (not what vessel {v['vessel']} received of it)"
                   if len(v["non_neighbours"]) == 1 else
                   f"the own rows of neighbours {', '.join(map(str, v['non_neighbours']))} together")
        return Verdict("information_structure", False, -float(self.violations), "checks", detail,
                       f"vessel {v['vessel']} at t = {v['time']:.2f} s: tau_{v['vessel']} changed when {who} changed; "
                       f"{self.violations} of {self.checks} checks failed", float(self.checks),
                       {"time": v["time"], "vessels": [v["vessel"]], "non_neighbours": v["non_neighbours"]})


def _global_random_state():
    """The state of the process-wide generators a controller might draw from (numpy's legacy one and ``random``)."""
    return np.random.get_state(), random.getstate()


def _set_global_random_state(state) -> None:
    np.random.set_state(state[0])
    random.setstate(state[1])
