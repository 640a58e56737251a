"""A conformance check of the information structure, for any controller: is tau_i a function of what vessel i knows?

The paper's law is decentralised (Section II): vessel i uses its own state, the target, and the states of the
vessels in G_i (eq. (5)) and H_i(t) (Definition 2), nothing else. The harness builds each observation that way
(:mod:`harness.loop.neighbours`), but the packed :class:`controllers.base.Observations` hold every vessel's own row in
``eta`` and ``nu``, so a controller could read a non-neighbour's state and nothing would say so. This check would,
also when the controller keeps what it read in its memory and uses it later.

:class:`InformationStructureCheck` wraps the controller under test, the way a Gymnasium wrapper wraps an
environment. It samples S control steps spread evenly over the run (:data:`DEFAULT_STEPS`, the first and the last
among them) and, for each sampled step s, replays a window of K + 1 steps (``window`` = K, :data:`DEFAULT_WINDOW`):
it deep-copies the controller before it acts at step w = max(0, s - K) (at w = 0: the controller as ``reset`` left
it), keeps a copy of each observation of steps w..s as the controller received it (a controller may change its
observation in place) and of the process-wide random state before each of them, and lets the controller itself act
as usual. At step s, for every vessel i, a fresh copy of that snapshot is driven through steps w..s with the same
observations except that every other vessel has a different, plausible history: per vessel, one offset drawn once
per (seed, s, i) (moved 1-3 m, turned by 0.3-1.5 rad, its velocities changed) and applied at every step of the
window, a vessel that would come within r + 0.5 m of vessel i pushed out beyond r along its bearing, in its own
rows of ``eta`` and ``nu`` and in every other vessel's edge rows about it. Only what vessel i knows stays, at each
step: its own rows and its own edge rows (``edge_i == i``: what it received of its neighbours in G_i and H_i(t),
which over imperfect links is not their own rows). tau_i at step s must come out bit-identical: it may depend on a
neighbour only through the edge rows, now or in the K steps before. With K = 0 this is a check of the current
observation alone.

The default K = 10 (:data:`DEFAULT_WINDOW`) is 0.1 s at the bundled scenarios' control period of 0.01 s (0.5 s at
0.05 s). What K must cover is not how long the controller remembers but how long it takes what it read to first
reach tau: the comparison is bit for bit, so a leak stored in a filter, an integrator or an adaptive weight that
still touches tau_i at step s is caught however attenuated. The usual memories reach tau within a step or a few
(a finite difference of the previous positions, a state updated after tau is computed, a short buffer); ten steps
cover them with room, while the replays stay a modest part of the run (below). A leak that first reaches tau more than K steps after it was read is missed:
raise K (``--check-window``) for a controller with longer delays in it (a buffer that models link delays, say).

Its cost, per sampled step, is 1 + N deep copies of the controller (the snapshot at w, shared by windows that start
at the same step, and one per vessel for its replay), K + 1 deep copies of the observations as received (shared by
windows that overlap), N (K + 1) perturbed observations and N (K + 1) calls of ``act`` (more on a violation, to
bisect). Snapshots are taken only at the windows' first steps and observations copied only inside windows; what no
window to come needs is dropped at once.

The controller itself is never called with a perturbed observation, so the run is the same with or without the
check: the process-wide random generators (numpy's legacy one and ``random``) are set before each replayed ``act``
to what they were before the controller acted at that step of the run, and put back to what the controller left
after the replays.

A violation fails the verdict ``information_structure``; its detail names the vessel, the time and a
vessel whose state changed tau_i (found by bisecting the perturbed vessels, non-neighbours first: vessels that were
in none of vessel i's edge rows in the window), then the steps of the window whose perturbation alone changes it
(``leak_times``, by bisecting the window: an earlier step than s means the controller remembered it). The margin
counts checks, one per vessel at a sampled step (with another vessel to perturb): their number when all passed,
minus the number that failed otherwise (-inf when the controller cannot be copied).

What it cannot see: a leak that reaches tau more than K steps after it was read (it is in the snapshot already);
a leak that does not touch tau_i at a sampled step (read and used only between them: tau_i is compared at s
alone); a dependence on what vessel i does not know but the perturbation does not change (the other
vessels' edge rows about vessel i itself, and which edge rows the others have, with their flags and ages), or one
the offsets drawn do not excite (a quantity they leave unchanged, a branch taken only for states far from them);
and state shared outside the controller object, which a deep copy does not carry (module globals, class
attributes, caches, files, other threads or processes): a leak through it is not replayed, and the replays write
to it too, so for such a controller the run is not guaranteed to be the same with and without the check.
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
DEFAULT_WINDOW = 10  # K, control steps replayed before each sampled step (see the module docstring)


class InformationStructureCheck:
    """Wraps ``controller`` (same ``reset`` and ``act``) and checks it at ``steps`` of the ``n_control + 1`` control
    steps, each by replays of the ``window`` (K >= 0) control steps before it. ``danger_radius`` is r (perturbed
    vessels stay beyond it from vessel i); ``seed`` seeds the perturbations."""

    def __init__(self, controller, *, n_control: int, danger_radius: float, steps: int = DEFAULT_STEPS,
                 window: int = DEFAULT_WINDOW, seed: int = 0):
        self.controller = controller
        count = max(1, min(int(steps), n_control + 1))
        self.sampled = sorted({int(k) for k in np.round(np.linspace(0, n_control, count))})
        self._sampled = set(self.sampled)
        if int(window) != window or window < 0:
            raise ValueError(f"window: expected an integer >= 0 (control steps), got {window!r}")
        self.window = int(window)
        self._start = {s: max(0, s - self.window) for s in self.sampled}  # sampled step -> its window's first step
        self._starts = set(self._start.values())
        self._recorded = set().union(*(range(w, s + 1) for s, w in self._start.items()))  # steps inside a window
        self.r = float(danger_radius)
        self.seed = int(seed)
        self._k = 0
        self._snapshots: dict = {}  # first step of a window -> the controller as it was before acting there
        self._seen: dict = {}  # step -> (its observation as the controller got it, the random state before it acted)
        self.checked_steps: list[float] = []
        self.checks = 0
        self.violations = 0
        self.first_violation: dict | None = None
        self.error: str | None = None
        self.spent = 0.0  # s of wall time in the check (copies and probes), apart from the controller's own act

    def reset(self, n_vessels: int, control_period: float) -> None:
        self.controller.reset(n_vessels, control_period)
        self._k = 0
        self._snapshots, self._seen = {}, {}

    def act(self, observations: Observations):
        k = self._k
        self._k += 1
        if k not in self._recorded or self.error is not None:
            return self.controller.act(observations)
        c0 = time.perf_counter()
        if k in self._starts:
            try:
                self._snapshots[k] = copy.deepcopy(self.controller)
            except Exception as exc:  # noqa: BLE001 - a result of the check, not a crash
                self.error = (f"the controller cannot be deep-copied ({type(exc).__name__}: {exc}), so it cannot be "
                              "checked")
                self._snapshots, self._seen = {}, {}
                self.spent += time.perf_counter() - c0
                return self.controller.act(observations)
        # as the controller got it (it may change its observation in place), and the global generators' state (it
        # may draw from them, and a copy does not carry them)
        self._seen[k] = (copy.deepcopy(observations), _global_random_state())
        self.spent += time.perf_counter() - c0
        tau = self.controller.act(observations)
        if k not in self._sampled:
            return tau
        c0 = time.perf_counter()
        after = _global_random_state()
        try:
            w = self._start[k]
            self._probe(self._snapshots[w], [self._seen[j] for j in range(w, k + 1)], np.asarray(tau, dtype=float), k)
        finally:
            _set_global_random_state(after)  # the run goes on as if nothing had been probed
            self._forget(k)
        self.spent += time.perf_counter() - c0
        return tau

    def _forget(self, k: int) -> None:
        """Drop the snapshots and observations that no window after step ``k`` needs."""
        pending = [self._start[s] for s in self.sampled if s > k]
        first = min(pending, default=k + 1)
        self._seen = {j: seen for j, seen in self._seen.items() if j >= first}
        self._snapshots = {w: snapshot for w, snapshot in self._snapshots.items() if w in pending}

    # --- the probes -------------------------------------------------------------------------------------------------

    def _probe(self, snapshot, window: list, tau: np.ndarray, k: int) -> None:
        """Check every vessel at sampled step ``k``: ``window`` holds (observation, random state) of its steps."""
        obs = window[-1][0]
        n = obs.n
        if tau.ndim != 2 or tau.shape[0] != n or tau.shape[1] not in (3, 5):
            return  # the harness reports a malformed tau (or malformed thruster commands) itself
        self.checked_steps.append(obs.t)
        for i in range(n):
            # every vessel but i is perturbed at every step of the window: its own rows of eta and nu (which vessel
            # i never measures) and every other vessel's edge rows about it; vessel i's own edge rows keep what
            # arrived. Non-neighbours first: the vessels vessel i had no edge row about at any step of the window.
            known = set().union(*(o.edge_j[o.edge_i == i].tolist() for o, _ in window)) - {i}
            others = [j for j in range(n) if j != i and j not in known] + sorted(known)
            if not others:
                continue
            offsets = _offsets(np.random.default_rng([self.seed, k, i]), n)  # once per (seed, s, i), every step
            self.checks += 1
            changed, probe = self._changes(snapshot, window, i, tau, others, offsets)
            if not changed:
                continue
            self.violations += 1
            if self.first_violation is None:
                self.first_violation = self._culprit(snapshot, window, i, tau, others, offsets, probe)

    def _plausible(self, obs: Observations, i: int, subset: list[int], offsets) -> tuple[np.ndarray, np.ndarray]:
        """The states of one step with the vessels ``subset`` moved, turned and sped up or slowed by their
        ``offsets``, still outside vessel i's danger radius at that step."""
        eta, nu = obs.eta.copy(), obs.nu.copy()
        angle, shift, out, turn, dnu = (a[subset] for a in offsets)
        q = eta[subset, :2] + shift[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        away = q - eta[i, :2]
        dist = np.linalg.norm(away, axis=1)
        near = dist <= self.r + 0.5
        if near.any():  # push it back out beyond r, along the same bearing from vessel i (or any, if on top of it)
            unit = np.where(dist[near, None] > 1e-9, away[near] / np.maximum(dist[near, None], 1e-9), [1.0, 0.0])
            q[near] = eta[i, :2] + unit * (self.r + out[near])[:, None]
        eta[subset, :2] = q
        eta[subset, 2] += turn
        nu[subset] += dnu
        return eta, nu

    def _perturbed(self, obs: Observations, i: int, subset: list[int], offsets) -> Observations:
        """One step's observation with the vessels ``subset`` perturbed, all but what vessel i knows."""
        eta_p, nu_p = self._plausible(obs, i, subset, offsets)
        # the edge rows about the perturbed vessels carry their new states; every other row keeps what arrived
        # (over imperfect links, [links], that is not the sender's own row of eta and nu)
        rows = np.isin(obs.edge_j, subset) & (obs.edge_i != i)  # vessel i's own edge rows keep what arrived
        edge_eta, edge_nu = obs.edge_eta.copy(), obs.edge_nu.copy()
        edge_eta[rows], edge_nu[rows] = eta_p[obs.edge_j[rows]], nu_p[obs.edge_j[rows]]
        return dataclasses.replace(copy.deepcopy(obs), eta=eta_p, nu=nu_p, edge_eta=edge_eta, edge_nu=edge_nu)

    def _changes(self, snapshot, window, i, tau, subset, offsets, steps=None):
        """Whether tau_i at the window's last step changes when the vessels ``subset`` take their perturbed states
        at the window's ``steps`` (indices; all by default), and the replay's tau_i."""
        replica = copy.deepcopy(snapshot)
        try:
            for m, (obs, random_state) in enumerate(window):
                seen = (self._perturbed(obs, i, subset, offsets) if steps is None or m in steps
                        else copy.deepcopy(obs))
                _set_global_random_state(random_state)  # the draws the controller itself had before it acted
                out = replica.act(seen)
            probe = np.asarray(out, dtype=float)
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - it cannot act on what it could receive: a violation
            return True, f"raised {type(exc).__name__}: {exc}"
        if probe.shape != tau.shape:
            return True, f"returned tau of shape {probe.shape}"
        return probe[i].tobytes() != tau[i].tobytes(), probe[i]

    def _culprit(self, snapshot, window, i, tau, others, offsets, probe) -> dict:
        """The first violation's detail, with a vessel whose history alone changes tau_i (by bisection), or the
        smallest group found when no single one does, and then the steps of the window whose perturbation alone
        does (by bisection again)."""
        group = _bisect(list(others), lambda part: self._changes(snapshot, window, i, tau, part, offsets)[0])
        steps = _bisect(list(range(len(window))),
                        lambda part: self._changes(snapshot, window, i, tau, group, offsets, set(part))[0])
        obs = window[-1][0]
        heard = [set(window[m][0].edge_j[window[m][0].edge_i == i].tolist()) for m in steps]
        detail = {"vessel": i + 1, "time": obs.t, "non_neighbour": group[0] + 1,
                  "non_neighbours": [j + 1 for j in group], "tau": tau[i].tolist(),
                  "neighbours_own_row": all(j in h for j in group for h in heard),
                  "leak_times": [window[m][0].t for m in steps],
                  "leak_steps_back": [len(window) - 1 - m for m in steps]}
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

        detail = {"sampled_steps": len(self.sampled), "window": self.window, "checked_times": self.checked_steps,
                  "checks": self.checks, "violations": self.violations, "first_violation": self.first_violation,
                  "error": self.error}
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
        back = v["leak_steps_back"]
        when = ""
        if len(back) == 1 and back[0] > 0:  # what it read then reached tau_i only now: from the controller's memory
            when = (f" {back[0]} control step{'s' if back[0] > 1 else ''} earlier (at t = {v['leak_times'][0]:.2f} s, "
                    "remembered)")
        elif len(back) > 1:
            when = f" at t = {', '.join(f'{t:.2f}' for t in v['leak_times'])} s together"
        return Verdict("information_structure", False, -float(self.violations), "checks", detail,
                       f"vessel {v['vessel']} at t = {v['time']:.2f} s: tau_{v['vessel']} changed when {who} changed{when}; "
                       f"{self.violations} of {self.checks} checks failed", float(self.checks),
                       {"time": v["time"], "vessels": [v["vessel"]], "non_neighbours": v["non_neighbours"]})


def _offsets(rng, n: int) -> tuple:
    """Each vessel's perturbation, drawn once and applied at every step of a window: the bearing and length (1-3 m)
    of its move, how far beyond r it is put when the move brings it near vessel i, its turn (0.3-1.5 rad either way)
    and the change of its velocities."""
    angle = rng.uniform(0.0, 2.0 * np.pi, n)
    shift = rng.uniform(1.0, 3.0, n)
    out = rng.uniform(0.5, 2.0, n)
    turn = rng.choice([-1.0, 1.0], n) * rng.uniform(0.3, 1.5, n)
    dnu = rng.choice([-1.0, 1.0], (n, 3)) * rng.uniform([0.1, 0.05, 0.05], [0.5, 0.2, 0.3], (n, 3))
    return angle, shift, out, turn, dnu


def _bisect(group: list, changes) -> list:
    """The half of ``group`` for which ``changes`` holds, halved again while one half alone does."""
    while len(group) > 1:
        half = len(group) // 2
        a, b = group[:half], group[half:]
        if changes(a):
            group = a
        elif changes(b):
            group = b
        else:
            break
    return group


def _global_random_state():
    """The state of the process-wide generators a controller might draw from (numpy's legacy one and ``random``)."""
    return np.random.get_state(), random.getstate()


def _set_global_random_state(state) -> None:
    np.random.set_state(state[0])
    random.setstate(state[1])


class OpenLoopCheck:
    """A declared open loop, checked: a factory that declares ``closes_loop=False`` (:func:`controllers.base.declare`)
    claims that its tau never depends on the vessels' states, and so is not held to ``region_tracking`` and
    ``bounded`` (:func:`harness.judge.claims.needs`). A declaration is not evidence: a controller that tracks the
    target and declares an open loop would escape the claims it would fail. This wrapper tests the declaration.

    At ``steps`` control steps spread evenly over the run (the first and the last among them) it deep-copies the
    controller before it acts, lets it act as usual, and calls the copy with the same observation except that every
    vessel's state is different (moved 1-3 m, turned, its velocities changed, in its own rows and in every edge row
    about it; the time and the target kept, so that a schedule or a feed-forward of the target stays open loop). A
    tau that is not bit-identical refutes the declaration (:attr:`refuted`, with the time and the first vessel whose
    tau changed); so does a controller that cannot be copied (it cannot be checked, so it is held to every claim).
    The run itself is never given a perturbed observation, and the process-wide random generators are handled as
    :class:`InformationStructureCheck` handles them. ``probe`` is the controller to copy when ``controller`` is
    itself a wrapper (the information-structure check)."""

    def __init__(self, controller, *, n_control: int, steps: int = 5, seed: int = 0, probe=None):
        self.controller = controller
        self.probe = controller if probe is None else probe
        count = max(1, min(int(steps), n_control + 1))
        self._sampled = {int(k) for k in np.round(np.linspace(0, n_control, count))}
        self.seed = int(seed)
        self._k = 0
        self.checks = 0
        self.refuted: dict | None = None
        self.spent = 0.0

    def reset(self, n_vessels: int, control_period: float) -> None:
        self.controller.reset(n_vessels, control_period)
        self._k = 0

    def act(self, observations: Observations):
        k = self._k
        self._k += 1
        if k not in self._sampled or self.refuted is not None:
            return self.controller.act(observations)
        c0 = time.perf_counter()
        snapshot = self._copy(observations.t)
        if snapshot is None:
            self.spent += time.perf_counter() - c0
            return self.controller.act(observations)
        seen = copy.deepcopy(observations)
        before = _global_random_state()
        self.spent += time.perf_counter() - c0
        tau = np.asarray(self.controller.act(observations), dtype=float)
        c0 = time.perf_counter()
        after = _global_random_state()
        try:
            self._compare(snapshot, seen, tau, before)
        finally:
            _set_global_random_state(after)
        self.spent += time.perf_counter() - c0
        return tau

    @property
    def sampled(self) -> frozenset:
        """The control steps it checks."""
        return frozenset(self._sampled)

    def check_step(self, k: int, snapshot, observations: Observations, tau) -> None:
        """The check of control step k for a loop that calls the controller without this wrapper (the native loop,
        :mod:`harness.loop.native`): ``snapshot`` acts as the controller would before step k, on a state of its own,
        and ``tau`` is what the controller returned at k for ``observations``."""
        if k not in self._sampled or self.refuted is not None:
            return
        c0 = time.perf_counter()
        if self._copy(observations.t) is None:  # as act checks it: a controller that cannot be copied
            self.spent += time.perf_counter() - c0
            return
        self._k = k + 1  # as act leaves it (the perturbation is seeded with it)
        before = _global_random_state()
        try:
            self._compare(snapshot, copy.deepcopy(observations), np.asarray(tau, dtype=float), before)
        finally:
            _set_global_random_state(before)
        self.spent += time.perf_counter() - c0

    def _copy(self, t: float):
        """A deep copy of the controller; None, and the declaration refuted, when it cannot be copied (it cannot be
        checked, so it is held to every claim)."""
        try:
            return copy.deepcopy(self.probe)
        except Exception as exc:  # noqa: BLE001 - a result of the check, not a crash
            self.refuted = {"time": t, "why": f"the controller cannot be deep-copied ({type(exc).__name__}: {exc}), "
                                              "so its open loop cannot be checked"}
            return None

    def _compare(self, snapshot, obs: Observations, tau: np.ndarray, before) -> None:
        n = obs.n
        if tau.ndim != 2 or tau.shape[0] != n:
            return  # the harness reports a malformed tau itself
        rng = np.random.default_rng([self.seed, self._k])
        angle = rng.uniform(0.0, 2.0 * np.pi, n)
        shift = rng.uniform(1.0, 3.0, n)[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        eta, nu = obs.eta.copy(), obs.nu.copy()
        eta[:, :2] += shift
        eta[:, 2] += rng.choice([-1.0, 1.0], n) * rng.uniform(0.3, 1.5, n)
        nu += rng.choice([-1.0, 1.0], (n, 3)) * rng.uniform([0.1, 0.05, 0.05], [0.5, 0.2, 0.3], (n, 3))
        perturbed = dataclasses.replace(obs, eta=eta, nu=nu, edge_eta=eta[obs.edge_j], edge_nu=nu[obs.edge_j])
        _set_global_random_state(before)
        self.checks += 1
        try:
            probe = np.asarray(snapshot.act(perturbed), dtype=float)
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - it acts on the states after all
            self.refuted = {"time": obs.t, "why": f"given other vessel states it raised {type(exc).__name__}: {exc}"}
            return
        if probe.shape != tau.shape:
            self.refuted = {"time": obs.t, "why": f"given other vessel states it returned shape {probe.shape}"}
            return
        changed = [i for i in range(n) if probe[i].tobytes() != tau[i].tobytes()]
        if changed:
            self.refuted = {"time": obs.t, "vessel": changed[0] + 1,
                            "why": f"tau_{changed[0] + 1} changed at t = {obs.t:.2f} s when the vessels' states "
                                   "changed: it closes the loop"}
