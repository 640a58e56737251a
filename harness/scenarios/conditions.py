"""The paper's conditions across scenario fields, checked before a run (Sun & Ge, 2014).

Each returns problems, one line each, that start with the key path they concern, like the schema's own:

* :func:`initial_spacing`: every pair starts more than L apart (eq. (9): a pair within L has already collided);
* :func:`initial_graph`: the initial communication graph G(0), links within R (eq. (5)), is connected
  (Assumption 2), and no pair starts exactly R apart (Q_ij of eq. (10) is infinite there);
* :func:`region_room`: the target region can hold the fleet (Assumption 5), as an error at the collision distance
  and a warning at the danger radius, from the area bound of :func:`region_capacity`.

``lattice`` is the scenario's ``fleet.lattice`` table or None: with a lattice, problems are reported under its
spacing, since that is what places the vessels.
"""

from __future__ import annotations

import math

import numpy as np

_LISTED = 5  # pairs or components named in one message; the rest are counted


def _fleet_key(lattice) -> str:
    """The key a problem with the initial positions is reported under."""
    return "fleet.lattice.spacing" if lattice is not None else "fleet.initial_eta"


def _pair_key(lattice, i: int, j: int) -> str:
    """The key(s) a problem with the initial positions of vessels i and j (0-based) is reported under."""
    return "fleet.lattice.spacing" if lattice is not None else f"fleet.initial_eta[{i}], fleet.initial_eta[{j}]"


def initial_spacing(eta: np.ndarray, L: float, lattice) -> list[str]:
    """Every pair must start more than L apart (eq. (9)): a pair within L has collided before the run begins."""
    from harness.truth.geometry import pairs_within

    q = eta[:, :2]
    pairs = pairs_within(q, L)
    problems = []
    for i, j in pairs[:_LISTED]:
        d = float(np.linalg.norm(q[i] - q[j]))
        problems.append(f"{_pair_key(lattice, i, j)}: vessels {i + 1} and {j + 1} start {d:.3f} m apart, not more "
                        f"than the collision distance L = {L!r} m (eq. (9))")
    if len(pairs) > _LISTED:
        problems.append(f"{_fleet_key(lattice)}: and {len(pairs) - _LISTED} more pairs within L")
    return problems


def _vessel_list(group: list[int]) -> str:
    shown = ", ".join(str(i + 1) for i in group[:8])
    return "{" + (shown if len(group) <= 8 else f"{shown}, ... ({len(group)} vessels)") + "}"


def initial_graph(eta: np.ndarray, R: float, lattice) -> list[str]:
    """The initial communication graph G(0), edges ||q_i - q_j|| <= R (eq. (5)), must be connected (Assumption 2)."""
    from harness.truth.geometry import components, pairs_within

    q = eta[:, :2]
    links = pairs_within(q, R)
    d = np.linalg.norm(q[links[:, 0]] - q[links[:, 1]], axis=1) if len(links) else np.zeros(0)
    at_R = links[d >= R * (1.0 - 1e-12)]
    problems = []
    if len(at_R):  # eq. (5) links them (<= R), but the connectivity potential Q_ij of eq. (10) is infinite at R
        i, j = at_R[0]
        problems.append(f"{_pair_key(lattice, i, j)}: vessels {i + 1} and {j + 1} start exactly R = {R!r} m apart: eq. (5) links them, "
                        f"and the connectivity potential of eq. (10) is infinite there (move them closer or farther)"
                        + (f"; {len(at_R) - 1} more such pairs" if len(at_R) > 1 else ""))
    groups = components(len(eta), links)
    if len(groups) == 1:
        return problems
    listed = ", ".join(_vessel_list(g) for g in groups[:_LISTED])
    more = f" and {len(groups) - _LISTED} more" if len(groups) > _LISTED else ""
    return problems + [f"{_fleet_key(lattice)}: the initial communication graph (links within R = {R!r} m) is not "
                       f"connected (Assumption 2): {len(groups)} components, vessels {listed}{more}"]


def region_capacity(n: int, spacing: float) -> float:
    """The smallest r0 whose disc can hold n points at mutual distances >= ``spacing``, by an area bound.

    Discs of radius spacing/2 around the points do not overlap and lie inside the disc of radius r0 + spacing/2, so
    n (spacing/2)^2 <= (r0 + spacing/2)^2, i.e. r0 >= (sqrt(n) - 1) spacing / 2. A necessary condition (no packing
    beats the area), not a sufficient one.
    """
    return (math.sqrt(n) - 1.0) * spacing / 2.0


def region_room(n: int, r0: float, L: float, r: float) -> tuple[list[str], list[str]]:
    """Assumption 5 (the region is big enough for the fleet), made quantitative in two tiers.

    Error: the region cannot hold n vessels more than L apart, so convergence to it (Theorem 1's claim (i)) would
    force a collision (claim (ii)); the paper's claims contradict each other. Warning: it cannot hold them outside
    each other's danger radius r, so the collision potentials cannot all vanish at convergence; the run is valid,
    but its potentials stay active.
    """
    if n < 2:
        return [], []
    need_L, need_r = region_capacity(n, L), region_capacity(n, r)
    if r0 < need_L:
        return [f"target.radius: r0 = {r0!r} m cannot hold {n} vessels more than L = {L!r} m apart (Assumption 5): "
                f"it needs r0 >= (sqrt(N) - 1) L / 2 = {need_L:.3f} m"], []
    if r0 < need_r:
        return [], [f"target.radius: r0 = {r0!r} m cannot hold {n} vessels outside each other's danger radius r = "
                    f"{r!r} m (Assumption 5: r0 >= (sqrt(N) - 1) r / 2 = {need_r:.3f} m); collision potentials will "
                    f"stay active at convergence"]
    return [], []
