"""rerun recordings of a run, on a ``sim_time`` timeline, with a default blueprint laid out like Figs. 4-6 of the paper.

Entities (vessels numbered from 1, as in the paper):

* ``map/target/path`` (static): the path of the region's centre q0(t); ``map/target/region``: the region's circle;
* ``map/vessels/<i>/hull``: the posed hull outline; ``map/vessels/<i>/trail``: its track so far (1 s resolution);
  ``map/vessels/<i>/danger``: the danger circle of radius r;
* ``map/links``: the initial communication links G, coloured from green (short) to red (||q_ij|| = R);
* ``map/contacts``: MuJoCo hull contacts;
* ``potentials/P_i0/<i>``, ``potentials/P_ij/<i>-<j>`` (pairs that ever come within r), ``potentials/Q_ij/<i>-<j>``,
  ``potentials/V1``; ``tau/<i>/X|Y|N``; ``network/W_norm/<i>``; ``verdicts/<name>``: the margins so far, sampled at
  the record period (``summary.json`` holds the exact ones, judged every control step).

Samples are buffered at the record period and sent in columns (``send_columns``) when the run ends, so recording
costs a fraction of the run (``benchmarks/recording.py``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from harness.kinematics import to_earth

APP_ID = "cybership-harness"
TIMELINE = "sim_time"
PALETTE = np.array([
    [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75],
    [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
], dtype=np.uint8)


def vessel_colour(i: int) -> np.ndarray:
    return PALETTE[i % len(PALETTE)]


def hull_outline(length: float, beam: float) -> np.ndarray:
    """Closed outline of the hull in the body frame (a pointed bow), (6, 2)."""
    a, b = length / 2, beam / 2
    return np.array([[-a, -b], [a - b, -b], [a, 0.0], [a - b, b], [-a, b], [-a, -b]])


def circle(radius: float, n: int = 48) -> np.ndarray:
    phi = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)


def blueprint():
    """The default layout: the map (Figs. 4-5) beside the potentials (Fig. 6), tau, ||W_hat|| and the margins."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/map", name="Fleet and target region (Figs. 4-5)"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/potentials/P_i0", name="P_i0: target tracking (Fig. 6)"),
                rrb.TimeSeriesView(origin="/potentials", contents=["/potentials/P_ij/**", "/potentials/Q_ij/**"],
                                   name="P_ij and Q_ij: collision and connectivity (Fig. 6)"),
                rrb.TimeSeriesView(origin="/potentials/V1", name="V1"),
                rrb.Tabs(
                    rrb.TimeSeriesView(origin="/verdicts", name="verdict margins"),
                    rrb.TimeSeriesView(origin="/tau", name="tau"),
                    rrb.TimeSeriesView(origin="/network", name="||W_hat||"),
                ),
                row_shares=[2, 2, 1, 2],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


class Recorder:
    """Buffers a run's samples and writes them to ``path`` (an .rrd file) and/or a spawned viewer."""

    def __init__(self, path: Path | None = None, *, spawn: bool = False):
        self.path = Path(path) if path is not None else None
        self.spawn = spawn
        self.rows: list[tuple] = []
        self.scenario = None

    # --- the runner's interface (see harness.runner.NullRecorder) ---------------------------------------------------

    def start(self, scenario, g_edges: np.ndarray, potentials) -> None:
        self.scenario = scenario
        self.g_edges = np.asarray(g_edges, dtype=int).reshape(-1, 2)
        self.potentials = potentials

    def sample(self, t, eta, nu, tau, q0, pots, w_norm, contacts) -> None:
        self.rows.append((
            float(t), eta.copy(), tau.copy(), None if q0 is None else np.array(q0, float),
            None if pots is None else {k: np.array(pots[k]) for k in ("P0", "P_pairs", "pairs", "Q", "V1")},
            None if w_norm is None else np.array(w_norm, float), np.array(contacts, float).reshape(-1, 2),
        ))

    def finish(self, verdicts: dict) -> None:
        import rerun as rr

        rec = rr.RecordingStream(APP_ID)
        bp = blueprint()
        if self.spawn:
            rec.spawn(default_blueprint=bp)
        tmp = None
        if self.path is not None:
            tmp = self.path.with_name(f".{self.path.name}.tmp")
            rec.save(tmp, default_blueprint=bp)
        try:
            if self.rows:  # a run stopped before its first sample leaves a valid, empty recording
                self._send(rec, verdicts)
            rec.flush()
        finally:
            rec.disconnect()
        if tmp is not None:
            tmp.replace(self.path)

    # --- the content --------------------------------------------------------------------------------------------------

    def arrays(self) -> dict:
        """The buffered samples as arrays (what is logged)."""
        t = np.array([r[0] for r in self.rows])
        out = {"t": t, "eta": np.array([r[1] for r in self.rows]), "tau": np.array([r[2] for r in self.rows])}
        if self.rows and self.rows[0][3] is not None:
            out["q0"] = np.array([r[3] for r in self.rows])
        if self.rows and self.rows[0][4] is not None:
            for k in ("P0", "Q"):
                out[k] = np.array([r[4][k] for r in self.rows])
            out["V1"] = np.array([float(r[4]["V1"]) for r in self.rows])
            out["pairs"], out["P_pairs"] = _pair_series([r[4]["pairs"] for r in self.rows], [r[4]["P_pairs"] for r in self.rows])
        if self.rows and self.rows[0][5] is not None:
            out["w_norm"] = np.array([r[5] for r in self.rows])
        return out

    def _send(self, rec, verdicts: dict) -> None:
        import rerun as rr

        a = self.arrays()
        t, eta, tau = a["t"], a["eta"], a["tau"]
        T, n = eta.shape[:2]
        sc = self.scenario
        L, r, R = sc.fleet.collision_distance, sc.fleet.danger_radius, sc.fleet.communication_radius
        times = [rr.TimeColumn(TIMELINE, duration=t)]

        def series(path: str, values: np.ndarray, colour=None, name=None) -> None:
            rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=np.asarray(values, float)))
            if colour is not None or name is not None:
                rec.log(path, rr.SeriesLines(colors=colour, names=name), static=True)

        from harness.params import MODELS

        p = MODELS[sc.fleet.model]
        outline = hull_outline(p.length, p.beam)
        c, s = np.cos(eta[:, :, 2]), np.sin(eta[:, :, 2])
        ring = circle(r)
        stride = max(1, int(round(1.0 / sc.physics.record_period)))
        for i in range(n):
            col = vessel_colour(i)
            base = f"map/vessels/{i + 1}"
            hull = to_earth(c[:, i, None], s[:, i, None], outline[None]) + eta[:, i, None, :2]  # (T, 6, 2)
            rec.send_columns(f"{base}/hull", indexes=times, columns=rr.LineStrips2D.columns(strips=hull))
            rec.log(f"{base}/hull", rr.LineStrips2D.from_fields(colors=col, radii=0.03, labels=str(i + 1), show_labels=True), static=True)
            rec.send_columns(f"{base}/danger", indexes=times,
                             columns=rr.LineStrips2D.columns(strips=ring[None] + eta[:, i, None, :2]))
            rec.log(f"{base}/danger", rr.LineStrips2D.from_fields(colors=np.append(col, 90).astype(np.uint8), radii=0.01), static=True)
            trail = [np.vstack([eta[0:k + 1:stride, i, :2], eta[k, i, :2]]) for k in range(T)]
            rec.send_columns(f"{base}/trail", indexes=times, columns=rr.LineStrips2D.columns(strips=trail))
            rec.log(f"{base}/trail", rr.LineStrips2D.from_fields(colors=col, radii=0.02), static=True)
            for k, axis in enumerate("XYN"):
                series(f"tau/{i + 1}/{axis}", tau[:, i, k], col, f"tau_{axis} {i + 1}")
        if len(self.g_edges) and R is not None:
            q = eta[:, :, :2]
            ends = np.stack([q[:, self.g_edges[:, 0]], q[:, self.g_edges[:, 1]]], axis=2)  # (T, K, 2, 2)
            ratio = np.linalg.norm(ends[:, :, 0] - ends[:, :, 1], axis=2) / R
            colours = _green_to_red(np.clip(ratio, 0.0, 1.0)).reshape(-1, 4)
            K = len(self.g_edges)
            rec.send_columns("map/links", indexes=times, columns=rr.LineStrips2D.columns(
                strips=ends.reshape(-1, 2, 2), colors=colours).partition([K] * T))
        contacts = [row[6] for row in self.rows]
        counts = [len(cp) for cp in contacts]
        if sum(counts):
            rec.send_columns("map/contacts", indexes=times, columns=rr.Points2D.columns(
                positions=np.vstack([cp for cp in contacts if len(cp)])).partition(counts))
            rec.log("map/contacts", rr.Points2D.from_fields(colors=[255, 0, 0], radii=0.08), static=True)
        if "q0" in a:
            r0 = sc.target.params["radius"]
            rec.log("map/target/path", rr.LineStrips2D([a["q0"]], colors=[120, 120, 120], radii=0.02), static=True)
            rec.send_columns("map/target/region", indexes=times,
                             columns=rr.LineStrips2D.columns(strips=circle(r0, 96)[None] + a["q0"][:, None, :]))
            rec.log("map/target/region", rr.LineStrips2D.from_fields(colors=[0, 0, 0], radii=0.04), static=True)
        if "V1" in a:
            for i in range(n):
                series(f"potentials/P_i0/{i + 1}", a["P0"][:, i], vessel_colour(i), f"P_{i + 1},0")
            for k in np.flatnonzero(np.any(a["P_pairs"] > 0, axis=0)):
                i, j = a["pairs"][k]
                series(f"potentials/P_ij/{i + 1}-{j + 1}", a["P_pairs"][:, k], None, f"P_{i + 1},{j + 1}")
            for k, (i, j) in enumerate(self.g_edges):
                series(f"potentials/Q_ij/{i + 1}-{j + 1}", a["Q"][:, k], None, f"Q_{i + 1},{j + 1}")
            series("potentials/V1", a["V1"], [0, 0, 0], "V1")
        if "w_norm" in a:
            for i in range(n):
                series(f"network/W_norm/{i + 1}", a["w_norm"][:, i], vessel_colour(i), f"||W_{i + 1}||")
        for name, values in self._running_margins(a, L, R).items():
            series(f"verdicts/{name}", values, None, f"{name} margin")

    def _running_margins(self, a: dict, L: float, R: float | None) -> dict:
        """Each verdict's margin over [0, t], at the record samples."""
        eta, t = a["eta"], a["t"]
        n = eta.shape[1]
        q = eta[:, :, :2]
        out = {}
        if n > 1:
            from harness.neighbours import closest_pair

            d = np.array([closest_pair(qk)[0] if np.all(np.isfinite(qk)) else np.nan for qk in q])
            out["no_collision"] = np.fmin.accumulate(d) - L
        if R is not None and len(self.g_edges):
            dl = np.linalg.norm(q[:, self.g_edges[:, 0]] - q[:, self.g_edges[:, 1]], axis=2).max(axis=1)
            out["connectivity"] = R - np.maximum.accumulate(dl)
        if "q0" in a:
            v = self.scenario.verdicts
            dist = np.linalg.norm(q - a["q0"][:, None, :], axis=2).max(axis=1)
            dist = np.where(t >= v["settle_time"] - 1e-9, dist, -math.inf)
            running = np.maximum.accumulate(dist)
            out["region_tracking"] = np.where(np.isfinite(running), self.scenario.target.params["radius"]
                                              + v["region_tolerance"] - running, np.nan)
        return out


def _pair_series(pairs_per_sample: list, values_per_sample: list) -> tuple[np.ndarray, np.ndarray]:
    """Pair potentials sampled over time, each sample for its own pairs, as (union of pairs (U, 2), values (T, U)),
    zero where a pair was not listed (it was beyond r, where P_ij = 0)."""
    lists = [np.asarray(p, dtype=int).reshape(-1, 2) for p in pairs_per_sample]
    union = np.unique(np.vstack(lists), axis=0) if any(len(p) for p in lists) else np.zeros((0, 2), dtype=int)
    out = np.zeros((len(lists), len(union)))
    if len(union):
        n = int(union.max()) + 1
        keys = union[:, 0] * n + union[:, 1]
        for k, (p, v) in enumerate(zip(lists, values_per_sample)):
            if len(p):
                out[k, np.searchsorted(keys, p[:, 0] * n + p[:, 1])] = v
    return union, out


def _green_to_red(x: np.ndarray) -> np.ndarray:
    """RGBA (..., 4) uint8 from 0 (green) to 1 (red)."""
    rgba = np.empty(x.shape + (4,), dtype=np.uint8)
    rgba[..., 0] = (255 * x).astype(np.uint8)
    rgba[..., 1] = (200 * (1 - x)).astype(np.uint8)
    rgba[..., 2] = 40
    rgba[..., 3] = 255
    return rgba
