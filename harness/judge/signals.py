"""The signals requirements are written in: named time series on the control-step grid, each with its unit, all
derived from what the harness measures (the states, the tau applied, the target, the initial links), never from the
code under test.

A run keeps its *base*, :class:`Base`: t, eta, nu and tau of every vessel and q0 at every control step (the
:class:`SignalLog` observer fills it; a run folder keeps it as ``signals.npz``). Every signal is derived from the
base by one function, :func:`derive`, during the run and again when a finished run folder is judged offline, so both
give the same numbers, bit for bit.

:data:`SIGNALS` is the table (``cybership-harness signals`` prints it): fleet aggregates, one signal per vessel
(numbered from 1, ``x_3``), per pair (``distance_1_2``) and per initial link (``link_length_1_2``). A name is
resolved for a scenario by :func:`resolve`: an unknown name, a vessel beyond N, a signal the scenario cannot have
(a target distance without a target, a thrust use without thrust limits) are one line each.

One kind is not measured: the **reported** signals (``reported_w_norm``, ``needs = "report"``) are what the
controller says about itself (its :class:`controllers.base.Diagnostics`), kept in the base as it said it
(:data:`REPORTED`). They can warn a search (a falsification's ``guides``: the adaptive weights' growth), but a
requirement that reads one is never claimed (:func:`harness.judge.claims.claimed`): the verdicts rest on what the
harness measures, and a controller cannot pass, or fail, a claim by what it reports. A controller that reports no
such value at some step leaves it NaN there, and the requirement not judged; a value it reports that is not finite
is kept as +inf.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

#: Pairs of vessels per chunk of control steps when all pairwise distances are taken at once (memory: 8 bytes each).
_CHUNK = 2_000_000


@dataclass(frozen=True)
class Signal:
    """One signal (or family: ``x_i`` stands for ``x_1`` ... ``x_N``): its unit and meaning, and what a scenario
    needs to have it (``target``, ``links``, ``thrust_limits``, ``pairs``: two vessels or more)."""

    name: str
    unit: str
    meaning: str
    family: str = "fleet"  # fleet, vessel (_i), pair (_i_j), link (_i_j), time
    needs: str | None = None


SIGNALS: tuple[Signal, ...] = (
    Signal("t", "s", "the time of the control step", "time"),
    Signal("min_distance", "m", "the smallest centre distance ||q_i - q_j|| over every pair of vessels", "fleet",
           "pairs"),
    Signal("max_link_length", "m", "the longest initial link ||q_i - q_j||, (i, j) in G (eq. (5))", "fleet", "links"),
    Signal("max_target_distance", "m", "the largest distance ||q_i - q0|| of a vessel from the target's centre",
           "fleet", "target"),
    Signal("max_thrust_use", "1", "the largest |tau| / limit over vessels and axes (X, Y, N), of the tau the "
                                  "physics applied, against fleet.thrust_limits", "fleet", "thrust_limits"),
    Signal("x_i", "m", "vessel i's x, earth frame", "vessel"),
    Signal("y_i", "m", "vessel i's y, earth frame", "vessel"),
    Signal("psi_i", "rad", "vessel i's heading psi (unwrapped, as the physics integrates it)", "vessel"),
    Signal("u_i", "m/s", "vessel i's surge velocity, body frame", "vessel"),
    Signal("v_i", "m/s", "vessel i's sway velocity, body frame", "vessel"),
    Signal("r_i", "rad/s", "vessel i's yaw rate", "vessel"),
    Signal("X_i", "N", "the surge force on vessel i: the tau applied (on thrusters, the force they delivered)",
           "vessel"),
    Signal("Y_i", "N", "the sway force on vessel i, as X_i", "vessel"),
    Signal("N_i", "N m", "the yaw moment on vessel i, as X_i", "vessel"),
    Signal("speed_i", "m/s", "vessel i's speed over ground, sqrt(u^2 + v^2)", "vessel"),
    Signal("target_distance_i", "m", "||q_i - q0||, vessel i's distance from the target's centre", "vessel",
           "target"),
    Signal("thrust_use_i", "1", "the largest |tau| / limit over vessel i's axes, as max_thrust_use", "vessel",
           "thrust_limits"),
    Signal("reported_w_norm", "1", "the largest ||W_hat_i|| over vessels, the size of the adaptive weights as the "
           "controller reports it (Diagnostics.w_norm, its own units): its word, not a measure, so a requirement on "
           "it is never claimed and can only guide a search", "fleet", "report"),
    Signal("reported_w_norm_i", "1", "vessel i's ||W_hat_i||, as the controller reports it (as reported_w_norm)",
           "vessel", "report"),
    Signal("distance_i_j", "m", "||q_i - q_j||, the centre distance of vessels i and j", "pair", "pairs"),
    Signal("link_length_i_j", "m", "||q_i - q_j|| of an initial link (i, j) in G (eq. (5))", "link", "links"),
)

#: The reported signals' stems, and the field of the controller's diagnostics (harness.loop.diagnostics) each is.
REPORTED = {"reported_w_norm": "w_norm"}

_BY_STEM = {s.name.removesuffix("_i_j").removesuffix("_i"): s for s in SIGNALS}
_VESSEL = re.compile(r"^([A-Za-z]+(?:_[a-z]+)*)_(\d+)$")
_PAIR = re.compile(r"^([a-z]+(?:_[a-z]+)*)_(\d+)_(\d+)$")


@dataclass(frozen=True)
class Facts:
    """What a scenario offers its signals: N, whether it has a target, its initial links G (0-based pairs i < j) and
    thrust limits."""

    n: int
    has_target: bool
    links: tuple[tuple[int, int], ...] = ()
    thrust_limits: tuple[float, float, float] | None = None


def resolve(name: str, facts: Facts) -> str | None:
    """Why ``name`` is not a signal of a scenario with ``facts`` (one line), or None when it is."""
    signal, vessels = _parse(name)
    if signal is None:
        known = ", ".join(s.name for s in SIGNALS)
        return f"unknown signal {name!r} (the signals: {known}; `cybership-harness signals` says what each is)"
    for v in vessels:
        if not 1 <= v <= facts.n:
            return f"{name!r}: vessel {v} of {facts.n} (vessels are numbered from 1)"
    if signal.family in ("pair", "link") and vessels[0] == vessels[1]:
        return f"{name!r}: a pair of two different vessels"
    if signal.family == "link" and tuple(sorted(v - 1 for v in vessels)) not in set(facts.links):
        return (f"{name!r}: vessels {vessels[0]} and {vessels[1]} are not linked at t = 0 (the initial links G, within "
                "fleet.communication_radius)")
    need = signal.needs
    if need == "target" and not facts.has_target:
        return f"{name!r} needs a [target]"
    if need == "links" and not facts.links:
        return f"{name!r} needs initial links (fleet.communication_radius, and vessels within it at t = 0)"
    if need == "thrust_limits" and facts.thrust_limits is None:
        return f"{name!r} needs fleet.thrust_limits"
    if need == "pairs" and facts.n < 2:
        return f"{name!r} needs two vessels or more"
    return None


def reported(name: str) -> bool:
    """Whether a signal is the controller's own report (``needs = "report"``), not the harness's measure."""
    signal, _ = _parse(name)
    return signal is not None and signal.needs == "report"


def report_field(name: str) -> str:
    """The field of the controller's diagnostics a reported signal is (``w_norm``)."""
    signal, _ = _parse(name)
    return REPORTED[signal.name.removesuffix("_i")]


def _parse(name: str) -> tuple[Signal | None, tuple[int, ...]]:
    """The signal a name stands for, and its vessels (numbered from 1)."""
    plain = next((s for s in SIGNALS if s.family in ("fleet", "time") and s.name == name), None)
    if plain is not None:
        return plain, ()
    m = _PAIR.match(name)
    if m and _BY_STEM.get(m[1]) is not None and _BY_STEM[m[1]].family in ("pair", "link"):
        return _BY_STEM[m[1]], (int(m[2]), int(m[3]))
    m = _VESSEL.match(name)
    if m and _BY_STEM.get(m[1]) is not None and _BY_STEM[m[1]].family == "vessel":
        return _BY_STEM[m[1]], (int(m[2]),)
    return None, ()


@dataclass
class Base:
    """What every signal is derived from, at every control step (S of them): ``t`` (S,) s, ``eta``, ``nu`` and
    ``tau`` (S, N, 3), ``q0`` (S, 2) m (None without a target), and the scenario's facts; ``reported``, when a
    requirement reads a reported signal, the controller's own values by diagnostics field (``{"w_norm": (S, N)}``,
    NaN where it reported none)."""

    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    tau: np.ndarray
    q0: np.ndarray | None
    facts: Facts
    reported: dict | None = None

    def save(self, path) -> None:
        """As ``signals.npz`` (uncompressed float64: what was judged, bit for bit)."""
        f = self.facts
        extra = {} if self.q0 is None else {"q0": self.q0}
        extra.update({f"reported_{k}": v for k, v in (self.reported or {}).items()})
        np.savez(path, t=self.t, eta=self.eta, nu=self.nu, tau=self.tau, links=np.asarray(f.links, dtype=np.int64)
                 .reshape(-1, 2), thrust_limits=np.asarray(f.thrust_limits if f.thrust_limits is not None else
                                                            [np.nan] * 3, dtype=float), **extra)

    @classmethod
    def load(cls, path) -> "Base":
        with np.load(path) as z:
            limits = z["thrust_limits"]
            q0 = z["q0"] if "q0" in z.files else None
            facts = Facts(int(z["eta"].shape[1]), q0 is not None, tuple(map(tuple, z["links"].tolist())),
                          None if np.isnan(limits).all() else tuple(float(x) for x in limits))
            reported = {k.removeprefix("reported_"): z[k] for k in z.files if k.startswith("reported_")}
            return cls(z["t"], z["eta"], z["nu"], z["tau"], q0, facts, reported or None)


def derive(base: Base, names) -> dict[str, np.ndarray]:
    """Each named signal (resolved: :func:`resolve` said nothing) as an (S,) float array over the control steps."""
    out = {}
    for name in names:
        if name in out:
            continue
        signal, vessels = _parse(name)
        out[name] = _one(base, signal, tuple(v - 1 for v in vessels))
    return out


def _one(base: Base, signal: Signal, idx: tuple[int, ...]) -> np.ndarray:
    eta, nu, tau = base.eta, base.nu, base.tau
    stem = signal.name.removesuffix("_i_j").removesuffix("_i")
    if signal.family == "time":
        return np.asarray(base.t, dtype=float)
    if signal.needs == "report":  # the controller's word, as it gave it (NaN where it gave none)
        field = REPORTED[stem]
        values = (base.reported or {}).get(field)
        if values is None:
            return np.full(len(base.t), np.nan)
        return np.ascontiguousarray(values[:, idx[0]]) if idx else values.max(axis=1)
    if signal.family == "vessel":
        i = idx[0]
        columns = {"x": (eta, 0), "y": (eta, 1), "psi": (eta, 2), "u": (nu, 0), "v": (nu, 1), "r": (nu, 2),
                   "X": (tau, 0), "Y": (tau, 1), "N": (tau, 2)}
        if stem in columns:
            array, c = columns[stem]
            return np.ascontiguousarray(array[:, i, c])
        if stem == "speed":
            return np.sqrt(nu[:, i, 0] * nu[:, i, 0] + nu[:, i, 1] * nu[:, i, 1])
        if stem == "target_distance":
            return _distance(eta[:, i, :2], base.q0)
        if stem == "thrust_use":
            return _thrust_use(tau[:, i:i + 1], base.facts.thrust_limits)
    if signal.family in ("pair", "link"):
        i, j = idx
        return _distance(eta[:, i, :2], eta[:, j, :2])
    if signal.name == "min_distance":
        return _min_pair_distance(eta[:, :, :2])
    if signal.name == "max_link_length":
        links = np.asarray(base.facts.links, dtype=int).reshape(-1, 2)
        return _distance(eta[:, links[:, 0], :2], eta[:, links[:, 1], :2]).max(axis=1)
    if signal.name == "max_target_distance":
        return _distance(eta[:, :, :2], base.q0[:, None, :]).max(axis=1)
    if signal.name == "max_thrust_use":
        return _thrust_use(tau, base.facts.thrust_limits)
    raise ValueError(f"no derivation for {signal.name}")  # pragma: no cover - every SIGNALS row has one


def _distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """||a - b|| over the last axis (2), as sqrt(dx dx + dy dy): the judge's measures' own arithmetic."""
    dx = a[..., 0] - b[..., 0]
    dy = a[..., 1] - b[..., 1]
    return np.sqrt(dx * dx + dy * dy)


def _min_pair_distance(q: np.ndarray) -> np.ndarray:
    """The smallest centre distance over every pair, at every step (q: (S, N, 2)), in chunks of steps."""
    s, n = q.shape[0], q.shape[1]
    i, j = np.triu_indices(n, 1)
    out = np.empty(s)
    step = max(1, _CHUNK // max(len(i), 1))
    for a in range(0, s, step):
        out[a:a + step] = _distance(q[a:a + step, i], q[a:a + step, j]).min(axis=1)
    return out


def _thrust_use(tau: np.ndarray, limits) -> np.ndarray:
    """max over vessels and axes of |tau| / limit (tau: (S, M, 3))."""
    return (np.abs(tau) / np.asarray(limits, dtype=float)).max(axis=(1, 2))


class SignalLog:
    """The observer that keeps a run's :class:`Base`: every control step's t, eta, nu, tau and q0, into arrays
    sized for the whole run (``n_control + 1`` steps)."""

    timing_key = "signals"

    def __init__(self, n_control: int, facts: Facts, report=None):
        s, n = n_control + 1, facts.n
        self.facts = facts
        # report(): the controller's checked diagnostics (harness.loop.diagnostics.diagnostics_of), called at every
        # step only when a requirement reads a reported signal
        self.report = report
        self.reported = None if report is None else {f: np.full((s, n), np.nan) for f in REPORTED.values()}
        self.t = np.empty(s)
        self.eta, self.nu, self.tau = np.empty((s, n, 3)), np.empty((s, n, 3)), np.empty((s, n, 3))
        self.q0 = np.empty((s, 2)) if facts.has_target else None
        self.steps = 0

    def on_step(self, step) -> None:
        k = self.steps
        if k >= len(self.t):
            return
        self.t[k] = step.t
        self.eta[k], self.nu[k], self.tau[k] = step.eta, step.nu, step.tau
        if self.q0 is not None:
            self.q0[k] = step.target.q0
        if self.report is not None:
            # what the controller reports after its act at t_k, the one that gave the tau applied from t_k (a step
            # is observed then); a value reported not finite is kept as +inf (not finite), none as NaN
            said = self.report()
            for f, values in self.reported.items():
                if f in said:
                    values[k] = np.where(np.isfinite(said[f]), said[f], np.inf)
                else:
                    values[k] = np.nan
        self.steps = k + 1

    def base(self) -> Base:
        """The steps logged so far (a run stopped early has fewer than planned)."""
        k = self.steps
        return Base(self.t[:k].copy(), self.eta[:k].copy(), self.nu[:k].copy(), self.tau[:k].copy(),
                    None if self.q0 is None else self.q0[:k].copy(), self.facts,
                    None if self.reported is None else {f: v[:k].copy() for f, v in self.reported.items()})
