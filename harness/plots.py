"""Figures for reports, like Figs. 4-6 of Sun & Ge (2014): ``cybership-harness plot DIR``.

Reads ``DIR/trajectory.npz`` and ``DIR/scenario.toml`` (the copy every run writes) and writes

* ``DIR/fig_trajectories.png``: the vessels' tracks, the path of the region's centre, and the fleet with its region,
  danger circles and links at five instants (Figs. 4-5);
* ``DIR/fig_potentials.png``: P_i0 per vessel, P_ij, Q_ij and V1 over time (Fig. 6).

matplotlib is an optional extra: ``pip install -e '.[plot]'``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.kinematics import to_earth


class PlotError(Exception):
    """A run folder that cannot be plotted (missing files, or matplotlib not installed)."""


def _load(run_dir: Path):
    from harness.scenario import ScenarioError, load

    npz, toml = run_dir / "trajectory.npz", run_dir / "scenario.toml"
    for f in (npz, toml):
        if not f.exists():
            raise PlotError(f"{run_dir}: no {f.name}; is this the folder of a run?")
    try:
        scenario = load(toml)
    except ScenarioError as exc:
        raise PlotError(str(exc).splitlines()[0]) from None
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files}
    return scenario, arrays


def potentials_over_time(scenario, arrays):
    """P_i0 (T, N), P_ij (T, pairs), Q_ij (T, K), V1 (T,) of the paper's potentials (eqs. (8)-(10)) recomputed from
    the trajectory, and the pairs: a figure of the controller's design, not a verdict. The bundled region-tracking
    kinds' own potentials, else the scenario's geometry with the default gains. None without a target."""
    from controllers.potentials import PotentialParams, fleet_potentials
    from harness.neighbours import InformationStructure
    from harness.registry import make_controller
    from harness.scenario import NEEDS_TARGET, ScenarioError
    from harness.target import target_of

    if scenario.target is None:
        return None
    f = scenario.fleet
    p = PotentialParams(r0=scenario.target.params["radius"], L=f.collision_distance, r=f.danger_radius,
                        R=f.communication_radius)
    if scenario.controller.kind in NEEDS_TARGET:
        try:
            p = make_controller(scenario).controller.p
        except ScenarioError as exc:
            raise PlotError(str(exc).splitlines()[0]) from None
    target = target_of(scenario)
    g = InformationStructure(scenario.fleet.initial_eta[:, :2], scenario.fleet.communication_radius,
                             scenario.fleet.danger_radius).g_edges
    from harness.geometry import pairs_within
    from harness.recording import _pair_series

    rows = [fleet_potentials(p, arrays["eta"][k], target.state(t).eta_d, g, pairs=pairs_within(arrays["eta"][k, :, :2], p.r))
            for k, t in enumerate(arrays["t"])]
    pairs, values = _pair_series([r["pairs"] for r in rows], [r["P_pairs"] for r in rows])
    return {
        "P0": np.array([r["P0"] for r in rows]), "P_pairs": values, "pairs": pairs,
        "Q": np.array([r["Q"] for r in rows]), "V1": np.array([r["V1"] for r in rows]), "g_edges": g,
    }


def plot_run(run_dir) -> list[Path]:
    run_dir = Path(run_dir)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlotError("plotting needs matplotlib: pip install -e '.[plot]'") from None
    from harness.params import MODELS
    from harness.recording import PALETTE, circle, hull_outline

    scenario, a = _load(run_dir)
    t, eta = a["t"], a["eta"]
    n = eta.shape[1]
    colours = PALETTE[np.arange(n) % len(PALETTE)] / 255.0
    pots = potentials_over_time(scenario, a)
    written = []

    fig, ax = plt.subplots(figsize=(11, 6.5))
    if "q0" in a:
        ax.plot(a["q0"][:, 0], a["q0"][:, 1], "k--", lw=1, label="q0(t), centre of the target region")
    p = MODELS[scenario.fleet.model]
    outline = hull_outline(p.length, p.beam)
    for i in range(n):
        ax.plot(eta[:, i, 0], eta[:, i, 1], color=colours[i], lw=1, label=f"vessel {i + 1}")
    for k in np.linspace(0, len(t) - 1, 5).astype(int):
        if "q0" in a:
            ring = circle(scenario.target.params["radius"], 96) + a["q0"][k]
            ax.plot(ring[:, 0], ring[:, 1], color="0.3", lw=1.2)
            ax.annotate(f"t = {t[k]:g} s", a["q0"][k] + [0, scenario.target.params["radius"] + 0.8], ha="center", fontsize=8)
        if pots is not None:
            for i, j in pots["g_edges"]:
                ax.plot(eta[k, [i, j], 0], eta[k, [i, j], 1], color="0.6", lw=0.6)
        for i in range(n):
            hull = to_earth(np.cos(eta[k, i, 2]), np.sin(eta[k, i, 2]), outline) + eta[k, i, :2]
            ax.fill(hull[:, 0], hull[:, 1], color=colours[i])
            danger = circle(scenario.fleet.danger_radius) + eta[k, i, :2]
            ax.plot(danger[:, 0], danger[:, 1], color=colours[i], lw=0.4, alpha=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{scenario.name}: vessels tracking the target region (cf. Figs. 4-5 of Sun & Ge 2014)")
    ax.legend(fontsize=7, loc="best", ncol=2)
    fig.tight_layout()
    written.append(run_dir / "fig_trajectories.png")
    fig.savefig(written[-1], dpi=130)
    plt.close(fig)

    if pots is not None:
        fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
        for i in range(n):
            axes[0].plot(t, pots["P0"][:, i], color=colours[i], lw=1, label=f"P_{i + 1},0")
        axes[0].set_ylabel("P_i0")
        axes[0].legend(fontsize=7, ncol=4)
        for k, (i, j) in enumerate(pots["pairs"]):
            if np.any(pots["P_pairs"][:, k] > 0):
                axes[1].plot(t, pots["P_pairs"][:, k], lw=1, label=f"P_{i + 1},{j + 1}")
        axes[1].set_ylabel("P_ij")
        if axes[1].lines:
            axes[1].legend(fontsize=7, ncol=4)
        for k, (i, j) in enumerate(pots["g_edges"]):
            axes[2].plot(t, pots["Q"][:, k], lw=1, label=f"Q_{i + 1},{j + 1}")
        axes[2].set_ylabel("Q_ij")
        if axes[2].lines:
            axes[2].legend(fontsize=7, ncol=5)
        axes[3].plot(t, pots["V1"], "k", lw=1.2)
        axes[3].set_ylabel("V1")
        axes[3].set_xlabel("t (s)")
        axes[0].set_title(f"{scenario.name}: potential functions (cf. Fig. 6 of Sun & Ge 2014)")
        fig.tight_layout()
        written.append(run_dir / "fig_potentials.png")
        fig.savefig(written[-1], dpi=130)
        plt.close(fig)
    return written
