"""The information structure of Sun & Ge (2014): who knows what about whom, enforced when observations are built.

* G_i, eq. (5): the vessels within the communication radius R of vessel i at t = 0. Fixed for the whole run.
* H_i(t), Definition 2: the vessels within the danger radius r of vessel i now.

Vessel i's observation holds its own eta_i, nu_i, the target, and (eta_j, nu_j) for j in G_i or H_i(t): nothing
about any other vessel.
"""

from __future__ import annotations

import numpy as np

from controllers.base import Observations, TargetState
from harness.truth.geometry import DIRECT_BELOW, pairs_within
from harness.loop.observe import observe_edges


class InformationStructure:
    """Builds each vessel's observation from the full state, keeping only what that vessel may know."""

    def __init__(self, initial_q: np.ndarray, communication_radius: float | None, danger_radius: float | None):
        self.n = len(initial_q)
        self.danger_radius = danger_radius
        self.g_edges = (
            pairs_within(initial_q, communication_radius) if communication_radius is not None else np.zeros((0, 2), int)
        )
        self._g = np.ascontiguousarray(self.g_edges, dtype=np.int64)
        self._buffers = None  # the kernel's output buffers, grown as needed

    def observe(self, t: float, eta: np.ndarray, nu: np.ndarray, target: TargetState | None) -> Observations:
        """Every vessel's observation at t from the full state (compiled: :func:`harness.loop.observe.observe_edges`)."""
        n = self.n
        eta = np.ascontiguousarray(eta, dtype=float)
        nu = np.ascontiguousarray(nu, dtype=float)
        direct = n < DIRECT_BELOW
        if direct or self.danger_radius is None:
            h_pairs = _NO_PAIRS
        else:
            h_pairs = np.ascontiguousarray(pairs_within(eta[:, :2], self.danger_radius), dtype=np.int64)
        radius = -1.0 if self.danger_radius is None else float(self.danger_radius)
        size = 2 * (len(self._g) + (n * (n - 1) // 2 if direct else len(h_pairs)))
        if self._buffers is None or len(self._buffers[0]) < size:
            self._buffers = (np.empty(size, np.int64), np.empty(size, np.int64), np.empty((size, 3)),
                             np.empty((size, 3)), np.empty(size, bool), np.empty(size, bool))
        b = self._buffers
        u = observe_edges(eta, nu, self._g, h_pairs, n, radius, direct, *b)
        if u == 0:
            return Observations(t, eta.copy(), nu.copy(), target, _NO_INT, _NO_INT, _NO_ROWS, _NO_ROWS, _NO_BOOL,
                                _NO_BOOL)
        m = 2 * u  # copies: an observation never shares memory with the next one
        return Observations(t, eta.copy(), nu.copy(), target, edge_i=b[0][:m].copy(), edge_j=b[1][:m].copy(),
                            edge_eta=b[2][:m].copy(), edge_nu=b[3][:m].copy(), edge_in_g=b[4][:m].copy(),
                            edge_in_h=b[5][:m].copy())


_NO_PAIRS = np.zeros((0, 2), dtype=np.int64)
# empty, so never written: safe to share between observations
_NO_INT, _NO_ROWS, _NO_BOOL = np.zeros(0, dtype=np.int64), np.zeros((0, 3)), np.zeros(0, dtype=bool)


class Channel:
    """What the sensors and the radio do to the observations ([sensors] and [links] of the scenario), seeded.

    * **Sensors**: each vessel measures its own eta and nu with Gaussian noise (``sensors.eta_sigma``,
      ``sensors.nu_sigma``), drawn anew every control step. The observation's own rows are the measurements, and
      what a vessel sends its neighbours is its measurement.
    * **Links**: every vessel sends its measured state to every other at every control step (what the observation
      then shows of j to vessel i is still only for j in G_i or H_i(t): the information structure is the
      harness's, from the true positions). A message arrives ``links.delay`` s later (a multiple of the control
      period), with Gaussian noise (``links.eta_sigma``, ``links.nu_sigma``), or is lost: each ordered pair's link
      is a two-state (Gilbert-Elliott) chain, lost in the bad state, with the stationary loss probability p =
      ``links.drop_probability`` and a mean burst of L = ``links.drop_burst`` steps: P(good -> bad) = p / (L (1 -
      p)), P(bad -> good) = 1 / L. Left out, L = 1 / (1 - p): independent losses. The chains start in their
      stationary distribution. A lost message leaves the last one that arrived in place, and ``edge_age`` says how
      old it is. Before the start, every vessel has every other's initial measured state, of age 0.
    * The verdicts, the trajectory and the recording keep the true states.

    The sensor noise, the message noise and the losses are drawn from three PCG64 streams seeded with [seed, 2, 0],
    [seed, 2, 1] and [seed, 2, 2], so the same seed gives the same run, and turning one on leaves the others' draws
    as they were (common random numbers across a campaign). With every setting at its default the channel is not
    made (the observations are the perfect ones, bit for bit). It keeps what every vessel has of every other:
    O(N^2) memory and work per control step (N = 1024: about 50 MB an array)."""

    def __init__(self, n: int, control_period: float, *, seed: int, sensors: dict, links: dict):
        self.n, self.h = n, float(control_period)
        self.sensor_rng, self.link_rng, self.loss_rng = (np.random.Generator(np.random.PCG64([seed, 2, k]))
                                                          for k in range(3))
        self.eta_sigma = np.asarray(sensors["eta_sigma"], float)
        self.nu_sigma = np.asarray(sensors["nu_sigma"], float)
        self.link_eta_sigma = np.asarray(links["eta_sigma"], float)
        self.link_nu_sigma = np.asarray(links["nu_sigma"], float)
        self.delay_steps = int(round(links["delay"] / self.h))
        p = float(links["drop_probability"])
        burst = links.get("drop_burst")
        burst = 1.0 / (1.0 - p) if burst is None else float(burst)  # left out: independent losses
        self.p_bad = 0.0 if p == 0 else p / (burst * (1.0 - p))  # good -> bad, so that P(bad) = p
        self.p_good = 1.0 / burst  # bad -> good
        self._history: list[np.ndarray] = []
        self.received = None  # (N, N, 6): what i has of j (eta, nu)
        self.age = None  # (N, N) s
        self.bad = self.loss_rng.random((n, n)) < p if p > 0 else np.zeros((n, n), bool)  # stationary start

    @staticmethod
    def needed(sensors: dict, links: dict) -> bool:
        return bool(np.any(np.asarray(sensors["eta_sigma"]) != 0) or np.any(np.asarray(sensors["nu_sigma"]) != 0)
                    or links["delay"] != 0 or links["drop_probability"] != 0
                    or np.any(np.asarray(links["eta_sigma"]) != 0) or np.any(np.asarray(links["nu_sigma"]) != 0))

    def process(self, obs: Observations) -> Observations:
        """The observation as the sensors and the radio give it (a new object; the arrays of ``obs`` are its own)."""
        n = self.n
        eta, nu = obs.eta, obs.nu
        if np.any(self.eta_sigma):
            eta = eta + self.sensor_rng.standard_normal((n, 3)) * self.eta_sigma
        if np.any(self.nu_sigma):
            nu = nu + self.sensor_rng.standard_normal((n, 3)) * self.nu_sigma
        state = np.concatenate([eta, nu], axis=1)  # (N, 6): what each vessel sends now
        self._history.append(state)
        if len(self._history) > self.delay_steps + 1:
            self._history.pop(0)
        sent = self._history[0]  # sent delay_steps ago (before that many steps have passed: the initial state)
        arriving = np.broadcast_to(sent[None, :, :], (n, n, 6)).copy()  # [i, j]: j's message to i
        sigma = np.concatenate([self.link_eta_sigma, self.link_nu_sigma])
        if np.any(sigma):
            arriving += self.link_rng.standard_normal((n, n, 6)) * sigma
        delay = min(self.delay_steps, len(self._history) - 1) * self.h
        if self.received is None:  # before the start: every vessel has every other's initial state
            self.received, self.age = arriving, np.zeros((n, n))
        else:
            if self.p_bad > 0:
                u = self.loss_rng.random((n, n))
                self.bad = np.where(self.bad, u >= self.p_good, u < self.p_bad)
            lost = self.bad
            self.received = np.where(lost[:, :, None], self.received, arriving)
            self.age = np.where(lost, self.age + self.h, delay)
        i, j = obs.edge_i, obs.edge_j
        got = self.received[i, j]
        return Observations(obs.t, eta, nu, obs.target, edge_i=i, edge_j=j, edge_eta=got[:, :3].copy(),
                            edge_nu=got[:, 3:].copy(), edge_in_g=obs.edge_in_g, edge_in_h=obs.edge_in_h,
                            edge_age=self.age[i, j].copy())
