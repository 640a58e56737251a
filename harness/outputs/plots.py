"""Figures for reports, like Figs. 4-6 of Sun & Ge (2014): ``cybership-harness plot DIR``.

Reads ``DIR/trajectory.npz`` and ``DIR/scenario.toml`` (the copy every run writes) and writes

* ``DIR/fig_trajectories.png``: the vessels' tracks, the path of the region's centre, and the fleet with its region,
  danger circles and links at five instants (Figs. 4-5);
* ``DIR/fig_potentials.png``: P_i0 per vessel, P_ij, Q_ij and V1 over time (Fig. 6);

and, for a campaign (:func:`plot_margins`, written by ``cybership-harness campaign`` and ``compare``),

* ``DIR/fig_margins.png``: each verdict's margin histogram over the runs done, and each margin against each varied
  value that differs between runs (a point per run; the claim failed below the dashed zero line, drawn where it
  does not hide the spread).

matplotlib is a dependency of the package.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.truth.kinematics import to_earth


class PlotError(Exception):
    """A run folder that cannot be plotted (missing files, or matplotlib not installed)."""


def _load(run_dir: Path):
    """The run folder read back (:func:`harness.outputs.results.load_run`), its scenario parsed: with its controller
    when its code is here, else as data (the figures need only the data)."""
    from harness.outputs.results import ResultsError, load_run
    from harness.scenarios.scenario import ScenarioError, parse

    try:
        run = load_run(run_dir)
    except ResultsError as exc:
        raise PlotError(str(exc)) from None
    source = str(run.folder / "scenario.toml")
    try:
        scenario = parse(run.scenario, source=source)
    except ScenarioError:
        try:  # the controller's code is not here (a run made elsewhere)
            scenario = parse(run.scenario, source=source, resolve=False)
        except ScenarioError as exc:
            raise PlotError(str(exc).splitlines()[0]) from None
    return scenario, run.trajectory.arrays()


def potentials_over_time(scenario, arrays):
    """P_i0 (T, N), P_ij (T, pairs), Q_ij (T, K), V1 (T,) of the paper's potentials (eqs. (8)-(10)) recomputed from
    the trajectory, and the pairs: a figure of the controller's design, not a verdict. The bundled region-tracking
    laws' own potentials, else the scenario's geometry with the default gains. None without a target."""
    from controllers.potentials import PotentialParams, fleet_potentials
    from harness.loop.neighbours import InformationStructure
    from harness.loop.controller import make_controller
    from harness.scenarios.scenario import ScenarioError
    from harness.scenarios.target import target_of

    if scenario.target is None:
        return None
    f = scenario.fleet
    p = PotentialParams(r0=scenario.target.params["radius"], L=f.collision_distance, r=f.danger_radius,
                        R=f.communication_radius)
    if scenario.controller.needs_target:  # a region-tracking law: its own potentials, when it has them
        try:
            own = getattr(make_controller(scenario).controller, "p", None)
        except ScenarioError as exc:
            raise PlotError(str(exc).splitlines()[0]) from None
        p = own if isinstance(own, PotentialParams) else p
    target = target_of(scenario)
    g = InformationStructure(scenario.fleet.initial_eta[:, :2], scenario.fleet.communication_radius,
                             scenario.fleet.danger_radius).g_edges
    from harness.truth.geometry import pairs_within
    from harness.outputs.recording import _pair_series

    rows = [fleet_potentials(p, arrays["eta"][k], target.state(t).eta_d, g, pairs=pairs_within(arrays["eta"][k, :, :2], p.r))
            for k, t in enumerate(arrays["t"])]
    pairs, values = _pair_series([r["pairs"] for r in rows], [r["P_pairs"] for r in rows])
    return {
        "P0": np.array([r["P0"] for r in rows]), "P_pairs": values, "pairs": pairs,
        "Q": np.array([r["Q"] for r in rows]), "V1": np.array([r["V1"] for r in rows]), "g_edges": g,
    }


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise PlotError("plotting needs matplotlib: pip install matplotlib") from None
    return plt


def _display_range(margins: np.ndarray) -> tuple[float, float]:
    """The margins' range on the axes: all of them, except that far outliers (a diverged run's connectivity margin
    of -1e36 m) are held to 1.5 times the 5-95 % spread beyond it, so that they do not squash the others."""
    q05, q95 = np.quantile(margins, [0.05, 0.95])
    pad = 1.5 * max(q95 - q05, 1e-9 * max(1.0, abs(q95)))
    return max(float(margins.min()), q05 - pad), min(float(margins.max()), q95 + pad)


#: At most this many rows of fig_margins.png plot a margin against a varied value (a campaign that varies the 8
#: vessels' initial poses varies 24 values: 25 rows would make a figure 4860 px high).
MAX_VARIED_ROWS = 8


def influence(rows: list[dict], varied: list[str], names: list[str]) -> dict[str, float]:
    """Each varied column's influence on the margins: the largest, over the verdicts, of the absolute Spearman rank
    correlation between the column and the verdict's finite margins over ``rows`` (0 with fewer than 3 such runs,
    or when either side is constant)."""
    from scipy.stats import spearmanr

    out = {}
    for column in varied:
        x = np.array([r.get(column, np.nan) for r in rows], float)
        best = 0.0
        for name in names:
            m = np.array([r.get(f"{name}.margin", np.nan) for r in rows], float)
            keep = np.isfinite(x) & np.isfinite(m)
            if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(m[keep]) == 0:
                continue
            rho = float(spearmanr(x[keep], m[keep]).statistic)
            best = max(best, abs(rho)) if rho == rho else best
        out[column] = best
    return out


def shown_columns(rows: list[dict], varied: list[str], names: list[str],
                  limit: int = MAX_VARIED_ROWS) -> tuple[list[str], dict[str, float]]:
    """The varied columns fig_margins.png draws, and every column's :func:`influence` when some are left out: all
    of them, in table order, up to ``limit``; beyond it the ``limit`` most influential, strongest first (ties in
    table order)."""
    if len(varied) <= limit:
        return list(varied), {}
    rho = influence(rows, varied, names)
    order = sorted(range(len(varied)), key=lambda k: (-rho[varied[k]], k))
    return [varied[k] for k in order[:limit]], rho


def plot_margins(rows: list[dict], varied: list[str], path) -> Path:
    """``fig_margins.png`` of a campaign's table rows (``harness.campaigns.engine``): the first row of panels holds each
    verdict's margin histogram, then a row per varied column with each verdict's margin against it. Margins of
    -inf are counted in the panel's title, not drawn. Runs that diverged (a fault of
    :data:`harness.judge.verdicts.DIVERGENCE`: their margins were measured on a blown-up state, -1e36 m) are left out and
    counted in the figure's title, unless every run diverged; finite margins beyond the
    display range (:func:`_display_range`) are drawn on its edge as triangles and counted in the title. The zero
    line (the claim failed below it) is drawn where it does not squash the spread. With a ``controller`` column,
    one colour per controller. Beyond :data:`MAX_VARIED_ROWS` varied values, only that many rows are drawn, of the
    values most influential on a margin (:func:`shown_columns`: the strongest absolute Spearman rank correlation,
    given in each panel's label); the title says how many were left out."""
    from harness.judge.verdicts import DIVERGENCE

    plt = _pyplot()
    done = [r for r in rows if r["status"] == "done"]
    if not done:
        raise PlotError("no run done yet")
    kept = [r for r in done if r.get("fault") not in DIVERGENCE]
    diverged = len(done) - len(kept) if kept else 0  # when every run diverged, they are all drawn
    done = kept or done
    names = list(dict.fromkeys(k[:-len(".margin")] for r in done for k in r if k.endswith(".margin")))
    if not names:
        raise PlotError("no verdict was judged")
    varied = [c for c in varied if len({r.get(c) for r in done}) > 1]  # a box of zero width varies nothing
    every_varied = len(varied)
    varied, rho = shown_columns(done, varied, names)
    groups = list(dict.fromkeys(r.get("controller") for r in done))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(1 + len(varied), len(names), figsize=(3.4 * len(names), 2.5 * (1 + len(varied))),
                             squeeze=False, layout="constrained")
    for j, name in enumerate(names):
        every = np.array([r.get(f"{name}.margin", np.nan) for r in done], float)
        finite_all = every[np.isfinite(every)]
        lo, hi = _display_range(finite_all) if finite_all.size else (-1.0, 1.0)
        span = hi - lo
        near = lo - span <= 0.0 <= hi + span
        outside = int(np.sum((finite_all < lo) | (finite_all > hi)))
        down = int(np.sum(every == -np.inf))
        notes = [f"{down} at -inf"] * bool(down) + [f"{outside} beyond the axis"] * bool(outside)
        if finite_all.size and not near:
            notes += ["all > 0"] * bool(finite_all.min() > 0) + ["all < 0"] * bool(finite_all.max() < 0)
        axes[0, j].set_title(f"{name} margin" + (f" ({', '.join(notes)})" if notes else ""), fontsize=9)
        for g, group in enumerate(groups):
            colour = colours[g % len(colours)]
            label = group if group is not None else None
            m = np.array([r.get(f"{name}.margin", np.nan) for r in done if r.get("controller") == group], float)
            finite = m[np.isfinite(m)]
            if finite.size:
                axes[0, j].hist(np.clip(finite, lo, hi), bins=30, range=(lo, hi) if hi > lo else None,
                                alpha=0.6 if len(groups) > 1 else 1.0, color=colour, label=label)
            for i, column in enumerate(varied):
                x = np.array([r.get(column, np.nan) for r in done if r.get("controller") == group], float)
                keep = np.isfinite(m) & np.isfinite(x)
                inside = keep & (m >= lo) & (m <= hi)
                ax = axes[1 + i, j]
                ax.scatter(x[inside], m[inside], s=6, color=colour, label=label)
                below, above = keep & (m < lo), keep & (m > hi)
                ax.scatter(x[below], np.full(below.sum(), lo), s=14, marker="v", color=colour)
                ax.scatter(x[above], np.full(above.sum(), hi), s=14, marker="^", color=colour)
        if near:
            axes[0, j].axvline(0.0, color="k", ls="--", lw=0.8)
        axes[0, j].set_ylabel("runs", fontsize=8)
        if len(groups) > 1:
            axes[0, j].legend(fontsize=7)
        for i, column in enumerate(varied):
            ax = axes[1 + i, j]
            if near:
                ax.axhline(0.0, color="k", ls="--", lw=0.8)
            ax.set_xlabel(column + (f" (|rho| = {rho[column]:.2f})" if rho else ""), fontsize=8)
            ax.set_ylabel(f"{name} margin", fontsize=8)
        for ax in axes[:, j]:
            ax.tick_params(labelsize=7)
    left_out = (f"; {diverged} runs that diverged are left out (their margins were measured on a blown-up state; "
                "campaign.json counts them)" if diverged else "")
    title = [f"margins of {len(done)} runs (the claim failed below 0, dashed){left_out}"]
    if rho:
        title.append(f"{every_varied - len(varied)} of the {every_varied} varied values are not drawn: the "
                     f"{len(varied)} drawn have the strongest rank correlation |rho| (Spearman) with a margin")
    import textwrap

    chars = max(40, int(3.4 * len(names) * 72 / 6))  # about 6 px a character at 10 pt and 72 dpi
    fig.suptitle("\n".join(textwrap.fill(line, chars) for line in title), fontsize=10)
    from harness.files import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=72, format="png")
    plt.close(fig)
    return path


def plot_run(run_dir) -> list[Path]:
    run_dir = Path(run_dir)
    plt = _pyplot()
    from harness.truth.params import MODELS
    from harness.outputs.recording import PALETTE, circle, hull_outline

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
