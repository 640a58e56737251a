"""rerun recordings of a run, on a ``sim_time`` timeline, with a default blueprint laid out like Figs. 4-6 of the paper.

Entities (vessels numbered from 1, as in the paper):

* ``map/target/path`` (static): the path of the region's centre q0(t); ``map/target/region``: the region's circle;
* ``map/vessels/<i>/hull``: the hull outline (static, in the body frame), posed at every sample by a transform
  (translation x, y and a rotation psi about z); ``map/vessels/<i>/trail``: its track so far (1 s resolution,
  updated every second);
  ``map/vessels/<i>/danger``: the danger circle of radius r;
* ``map/links``: the initial communication links G, coloured from green (short) to red (||q_ij|| = R);
* ``map/contacts``: MuJoCo hull contacts;
* ``tau/<i>/X|Y|N``: the tau applied, the ``tau`` of ``trajectory.npz``: on ideal motors the controller's after
  ``fleet.thrust_limits``; on thrusters the generalised force B f the propellers and rudders delivered at each sample
  (:class:`harness.loop.env.FleetEnv`), not the controller's request (``trajectory.npz`` ``tau_requested``);
* on thrusters (``fleet.actuators = "thrusters"``): ``thrusters/n/<i>/n1|n2|n3`` (rev/s) and
  ``thrusters/delta/<i>/delta1|delta2`` (rad), the actuators' actual values, and ``thrusters/force/<i>/T1|T2|T3|L1|L2``
  (N), their forces;
* ``verdicts/<name>``: each verdict's margin as the judge (:class:`harness.judge.verdicts.Monitor`) has it at that time,
  judged on every control step and sampled at the record period: the last sample is ``summary.json``'s margin;
* ``controller/...``: **the controller's own diagnostics** (:class:`controllers.base.Diagnostics`), when it offers
  them, recorded as it reports them and judged by nothing: ``controller/potentials/P_i0/<i>``,
  ``controller/potentials/P_ij/<i>-<j>``, ``controller/potentials/Q_ij/<i>-<j>``, ``controller/potentials/V1``,
  ``controller/W_norm/<i>`` and ``controller/alpha/<i>/u|v|r``.

Samples are buffered at the record period and sent in columns (``send_columns``) when the run ends, so recording
costs a fraction of the run (``benchmarks/recording.py``).

**Written by a helper process** (``Recorder(..., helper=True)``, what ``cybership-harness run`` does). Importing
rerun, and the pandas its blueprint pulls in, takes about a second, as long as the paper run itself. So ``run``
starts a helper process before the run, with the run's own module path (``python -P``, then the parent's
``sys.path``: the same harness, whatever the current folder holds). It imports them on the other core while the run
computes. At ``finish`` it is sent the samples (pickled, on its stdin, as a few arrays), writes the file and says so;
``finish`` waits for that, so the run's timing counts it. If the helper fails, or cannot be started, or does not say
it wrote the file, the recording is written in the run's own process, and a warning says why.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np

from harness.loop.diagnostics import PAIRED, PER_VESSEL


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


def views(has: set[str] | None = None) -> tuple[list, list]:
    """The panels and the tabs of the default layout, ``[(name, view)]`` each, for what the run has (``has``: any
    of requirements, P_i0, P_ij, V1, w_norm, alpha, thrusters; None: all of them)."""
    import rerun.blueprint as rrb

    every = {"requirements", "P_i0", "P_ij", "V1", "w_norm", "alpha", "thrusters"}
    has = every if has is None else set(has)
    own = "/controller/potentials"
    candidates = [
        ("verdict margins (the judge)", True, dict(origin="/verdicts")),
        ("requirements: robustness over time (STL)", "requirements" in has, dict(origin="/requirements")),
        ("P_i0, target tracking (the controller's own, Fig. 6)", "P_i0" in has, dict(origin=f"{own}/P_i0")),
        ("P_ij and Q_ij (the controller's own, Fig. 6)", "P_ij" in has,
         dict(origin=own, contents=[f"{own}/P_ij/**", f"{own}/Q_ij/**"])),
    ]
    tab_candidates = [
        ("V1 (the controller's own)", "V1" in has, dict(origin=f"{own}/V1")),
        ("tau", True, dict(origin="/tau")),
        ("||W_hat|| (the controller's own)", "w_norm" in has, dict(origin="/controller/W_norm")),
        ("alpha (the controller's own)", "alpha" in has, dict(origin="/controller/alpha")),
        ("thrusters: actual n (rev/s)", "thrusters" in has, dict(origin="/thrusters/n")),
        ("rudders: actual delta (rad)", "thrusters" in has, dict(origin="/thrusters/delta")),
        ("thrusters and rudders: forces f (N)", "thrusters" in has, dict(origin="/thrusters/force")),
    ]
    made = [[(name, rrb.TimeSeriesView(name=name, **kw)) for name, on, kw in group if on]
            for group in (candidates, tab_candidates)]
    return made[0], made[1]


def blueprint(has: set[str] | None = None):
    """The default layout, built from what the run has (``has``, as :func:`views`; None: everything): the map
    (Figs. 4-5) beside the verdict margins and, when the run has them, the requirements' robustness over time, the
    controller's own potentials (Fig. 6, only when the controller offered them), and tabs for tau and what else the
    run recorded (the controller's V1, ||W_hat|| and alpha; on thrusters the actuators)."""
    import rerun.blueprint as rrb

    panels, tabs = views(has)
    column = [view for _, view in panels] + [rrb.Tabs(*[view for _, view in tabs])]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="/map", name="Fleet and target region (Figs. 4-5)"),
            rrb.Vertical(*column, row_shares=[2] * len(column)),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


class Recorder:
    """Buffers a run's samples and writes them to ``path`` (an .rrd file) and/or a spawned viewer."""

    def __init__(self, path: Path | None = None, *, spawn: bool = False, helper: bool = False):
        self.path = Path(path) if path is not None else None
        self.spawn = spawn
        #: The helper process that will write the file (see the module docstring), or None: written here.
        self.helper = _Helper.start() if helper and self.path is not None and not spawn else None
        #: Why the helper did not write the recording, when it did not (it was then written here).
        self.helper_failed: str | None = None
        self.rows: list[dict] = []
        self.scenario = None
        self.final: dict = {}  # the verdicts' margins at the end (finish)
        self.t_end = None
        self.robustness: dict = {}  # each requirement's robustness over time (finish)

    # --- the runner's interface (see harness.loop.runner.NullRecorder) ---------------------------------------------------

    def start(self, scenario, g_edges: np.ndarray) -> None:
        self.scenario = scenario
        self.g_edges = np.asarray(g_edges, dtype=int).reshape(-1, 2)

    def sample(self, t, eta, nu, tau, q0, margins: dict, diagnostics: dict, contacts, *, actuators=None) -> None:
        """One recorded step: the state, the tau applied (on thrusters, delivered), the judge's margins so far
        (:meth:`Monitor.margins`), the controller's checked diagnostics
        (:func:`harness.loop.diagnostics.diagnostics_of`), the contact points (K, 2) and, on thrusters, (actual,
        forces), each (N, 5)."""
        self.rows.append({
            "t": float(t), "eta": eta.copy(), "tau": tau.copy(), "q0": None if q0 is None else np.array(q0, float),
            "margins": dict(margins), "diagnostics": diagnostics, "contacts": np.array(contacts, float).reshape(-1, 2),
            "actuators": None if actuators is None else (np.array(actuators[0], float), np.array(actuators[1], float)),
        })

    def finish(self, verdicts: dict, t_end: float | None = None, robustness: dict | None = None) -> None:
        """Write the recording. ``verdicts`` are the run's, as of ``t_end`` (its last time, or the fault's): each
        margin series ends with the verdict's margin there, so that it ends where ``summary.json`` does even when a
        fault or the steps after the last sample moved it. ``robustness`` is each requirement's robustness over time,
        ``{name: (t (S,), rho (S,))}`` on the control-step grid (its value at t = 0 is the margin)."""
        self.final = {name: v.margin for name, v in verdicts.items()}
        self.t_end = t_end
        self.robustness = dict(robustness or {})
        helper, self.helper = self.helper, None
        if helper is not None:
            self.helper_failed = helper.write(self)
            if self.helper_failed is None:
                return
            print(f"warning: the recording's helper process failed ({self.helper_failed}); writing {self.path} "
                  "in this process", file=sys.stderr)
        self.write()

    def close(self) -> None:
        """Stop the helper process if :meth:`finish` never ran (a run that did not start). Does nothing without a
        helper, or after :meth:`finish`."""
        helper, self.helper = self.helper, None
        if helper is not None:
            helper.stop()

    def __getstate__(self):
        """What the helper process is sent: the samples as a few arrays (:meth:`_content`), not as rows of small
        ones, which take longer to pickle and to load than to write."""
        return {**self.__dict__, "helper": None, "rows": [], "_packed": self._content()}

    def _content(self) -> dict:
        """The buffered samples as the file needs them, computed once: ``arrays`` (:meth:`arrays`), ``has``
        (:meth:`_has`), ``empty`` (no sample), and the contact points of all samples stacked (``contacts``) with
        each sample's count (``counts``)."""
        packed = getattr(self, "_packed", None)
        if packed is None:
            contacts = [row["contacts"] for row in self.rows]
            packed = {"arrays": self.arrays(), "has": self._has(), "empty": not self.rows,
                      "counts": [len(cp) for cp in contacts],
                      "contacts": np.vstack(contacts) if contacts else np.zeros((0, 2))}
        return packed

    def write(self) -> None:
        """Write the recording in this process (what the helper process does with the recorder it is sent)."""
        import rerun as rr

        rec = rr.RecordingStream(APP_ID)
        content = self._content()
        bp = blueprint(content["has"])
        if self.spawn:
            rec.spawn(default_blueprint=bp)
        tmp = None
        if self.path is not None:
            tmp = self.path.with_name(f".{self.path.name}.tmp")
            rec.save(tmp, default_blueprint=bp)
        try:
            if not content["empty"]:  # a run stopped before its first sample leaves a valid, empty recording
                self._send(rec, content)
            rec.flush()
        finally:
            rec.disconnect()
        if tmp is not None:
            tmp.replace(self.path)

    # --- the content --------------------------------------------------------------------------------------------------

    def _has(self) -> set[str]:
        """What the run has to show (:func:`blueprint`): requirements, the diagnostics any sample offered,
        thrusters."""
        offered = {k for r in self.rows for k in r["diagnostics"]}
        has = {k for k in ("P_i0", "V1", "w_norm", "alpha") if k in offered}
        if "pairs" in offered or "links" in offered:
            has.add("P_ij")
        if any(r.get("actuators") is not None for r in self.rows):
            has.add("thrusters")
        if getattr(self, "robustness", None):
            has.add("requirements")
        return has

    def arrays(self) -> dict:
        """The buffered samples as arrays (what is logged): t, eta, tau, q0; ``margins`` {verdict: (T,)} with NaN
        before a verdict applies; and the diagnostics any sample offered, NaN (or no pairs) where one did not."""
        rows = self.rows
        t = np.array([r["t"] for r in rows])
        n = rows[0]["eta"].shape[0] if rows else 0
        out = {"t": t, "eta": np.array([r["eta"] for r in rows]), "tau": np.array([r["tau"] for r in rows])}
        if rows and rows[0]["q0"] is not None:
            out["q0"] = np.array([r["q0"] for r in rows])
        if rows and rows[0].get("actuators") is not None:
            out["actuator"] = np.array([r["actuators"][0] for r in rows])
            out["thrust"] = np.array([r["actuators"][1] for r in rows])
        names = list(dict.fromkeys(k for r in rows for k in r["margins"]))
        out["margins"] = {k: np.array([r["margins"].get(k, np.nan) for r in rows], float) for k in names}
        offered = {k for r in rows for k in r["diagnostics"]}
        for name, tail in PER_VESSEL.items():
            if name in offered:
                out[name] = np.array([r["diagnostics"].get(name, np.full((n, *tail), np.nan)) for r in rows])
        if "V1" in offered:
            out["V1"] = np.array([r["diagnostics"].get("V1", np.nan) for r in rows])
        for index, values in PAIRED.items():
            if index in offered:
                out[index], out[values] = _pair_series([r["diagnostics"].get(index, np.zeros((0, 2))) for r in rows],
                                                       [r["diagnostics"].get(values, np.zeros(0)) for r in rows])
        return out

    def _send(self, rec, content: dict) -> None:
        import rerun as rr

        a = content["arrays"]
        t, eta, tau = a["t"], a["eta"], a["tau"]
        T, n = eta.shape[:2]
        sc = self.scenario
        r, R = sc.fleet.danger_radius, sc.fleet.communication_radius
        times = [rr.TimeColumn(TIMELINE, duration=t)]

        def series(path: str, values: np.ndarray, colour=None, name=None) -> None:
            rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=np.asarray(values, float)))
            if colour is not None or name is not None:
                rec.log(path, rr.SeriesLines(colors=colour, names=name), static=True)

        from harness.truth.params import MODELS

        p = MODELS[sc.fleet.model]
        outline = hull_outline(p.length, p.beam)
        ring = circle(r)
        zeros = np.zeros(T)
        stride = max(1, int(round(1.0 / sc.physics.record_period)))
        # the trail changes once a second (and at the end), not at every sample: T / stride strips, not T
        trail_rows = sorted(set(range(0, T, stride)) | {T - 1}) if T else []
        trail_times = [rr.TimeColumn(TIMELINE, duration=t[trail_rows])]
        for i in range(n):
            col = vessel_colour(i)
            base = f"map/vessels/{i + 1}"
            # the hull outline once, in the body frame, posed by a transform per sample: eta_i = (x, y, psi), a
            # rotation psi about z (eq. (1)); the danger circle by a translation. (Outlines per sample cost rerun a
            # conversion each: most of a recording's time.)
            position = np.stack([eta[:, i, 0], eta[:, i, 1], zeros], axis=1)
            half = eta[:, i, 2] / 2.0
            rotation = np.stack([zeros, zeros, np.sin(half), np.cos(half)], axis=1)  # quaternion x, y, z, w
            rec.log(f"{base}/hull", rr.LineStrips2D([outline], colors=col, radii=0.03, labels=str(i + 1),
                                                    show_labels=True), static=True)
            rec.send_columns(f"{base}/hull", indexes=times,
                             columns=rr.Transform3D.columns(translation=position, quaternion=rotation))
            rec.log(f"{base}/danger", rr.LineStrips2D([ring], colors=np.append(col, 90).astype(np.uint8), radii=0.01),
                    static=True)
            rec.send_columns(f"{base}/danger", indexes=times, columns=rr.Transform3D.columns(translation=position))
            trail = [np.vstack([eta[0:k + 1:stride, i, :2], eta[k, i, :2]]) for k in trail_rows]
            rec.send_columns(f"{base}/trail", indexes=trail_times, columns=rr.LineStrips2D.columns(strips=trail))
            rec.log(f"{base}/trail", rr.LineStrips2D.from_fields(colors=col, radii=0.02), static=True)
            for k, axis in enumerate("XYN"):
                series(f"tau/{i + 1}/{axis}", tau[:, i, k], col, f"tau_{axis} {i + 1}")
        if "actuator" in a:  # the thrusters: actual n and delta, and their forces
            names = (("n", "n1"), ("n", "n2"), ("n", "n3"), ("delta", "delta1"), ("delta", "delta2"))
            for i in range(n):
                col = vessel_colour(i)
                for k, (group, name) in enumerate(names):
                    series(f"thrusters/{group}/{i + 1}/{name}", a["actuator"][:, i, k], col, f"{name} {i + 1}")
                for k, name in enumerate(("T1", "T2", "T3", "L1", "L2")):
                    series(f"thrusters/force/{i + 1}/{name}", a["thrust"][:, i, k], col, f"{name} {i + 1}")
        if len(self.g_edges) and R is not None:
            q = eta[:, :, :2]
            ends = np.stack([q[:, self.g_edges[:, 0]], q[:, self.g_edges[:, 1]]], axis=2)  # (T, K, 2, 2)
            ratio = np.linalg.norm(ends[:, :, 0] - ends[:, :, 1], axis=2) / R
            colours = _green_to_red(np.clip(ratio, 0.0, 1.0)).reshape(-1, 4)
            K = len(self.g_edges)
            rec.send_columns("map/links", indexes=times, columns=rr.LineStrips2D.columns(
                strips=ends.reshape(-1, 2, 2), colors=colours).partition([K] * T))
        counts = content["counts"]
        if sum(counts):
            rec.send_columns("map/contacts", indexes=times, columns=rr.Points2D.columns(
                positions=content["contacts"]).partition(counts))
            rec.log("map/contacts", rr.Points2D.from_fields(colors=[255, 0, 0], radii=0.08), static=True)
        if "q0" in a:
            r0 = sc.target.params["radius"]
            rec.log("map/target/path", rr.LineStrips2D([a["q0"]], colors=[120, 120, 120], radii=0.02), static=True)
            rec.send_columns("map/target/region", indexes=times,
                             columns=rr.LineStrips2D.columns(strips=circle(r0, 96)[None] + a["q0"][:, None, :]))
            rec.log("map/target/region", rr.LineStrips2D.from_fields(colors=[0, 0, 0], radii=0.04), static=True)
        final = self.final
        t_end = t[-1] if self.t_end is None else self.t_end
        for name in list(dict.fromkeys([*a["margins"], *final])):  # the judge's, from when they apply
            values = a["margins"].get(name, np.full(len(t), np.nan))
            when, values = t[~np.isnan(values)], values[~np.isnan(values)]
            if name in final:  # and at the end, summary.json's
                keep = when < t_end - 1e-9
                when, values = np.append(when[keep], t_end), np.append(values[keep], final[name])
            rec.send_columns(f"verdicts/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=when)],
                             columns=rr.Scalars.columns(scalars=values))
            rec.log(f"verdicts/{name}", rr.SeriesLines(names=f"{name} margin"), static=True)
        for name, (when, rho) in getattr(self, "robustness", {}).items():  # each requirement's, over time
            keep = np.isfinite(rho)
            rec.send_columns(f"requirements/{name}", indexes=[rr.TimeColumn(TIMELINE, duration=when[keep])],
                             columns=rr.Scalars.columns(scalars=rho[keep]))
            rec.log(f"requirements/{name}", rr.SeriesLines(names=f"{name} robustness"), static=True)
        own = "controller/potentials"  # the controller's own diagnostics, as it reports them
        if "P_i0" in a:
            for i in range(n):
                series(f"{own}/P_i0/{i + 1}", a["P_i0"][:, i], vessel_colour(i), f"P_{i + 1},0")
        if "pairs" in a:
            for k in np.flatnonzero(np.any(a["P_ij"] > 0, axis=0)):
                i, j = a["pairs"][k]
                series(f"{own}/P_ij/{i + 1}-{j + 1}", a["P_ij"][:, k], None, f"P_{i + 1},{j + 1}")
        if "links" in a:
            for k, (i, j) in enumerate(a["links"]):
                series(f"{own}/Q_ij/{i + 1}-{j + 1}", a["Q_ij"][:, k], None, f"Q_{i + 1},{j + 1}")
        if "V1" in a:
            series(f"{own}/V1", a["V1"], [0, 0, 0], "V1 (the controller's)")
        if "w_norm" in a:
            for i in range(n):
                series(f"controller/W_norm/{i + 1}", a["w_norm"][:, i], vessel_colour(i), f"||W_{i + 1}||")
        if "alpha" in a:
            for i in range(n):
                for k, axis in enumerate("uvr"):
                    series(f"controller/alpha/{i + 1}/{axis}", a["alpha"][:, i, k], vessel_colour(i),
                           f"alpha_{axis} {i + 1}")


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


class _Helper:
    """The helper process that writes a recording (see the module docstring), started with rerun's imports ahead
    of it, given the recorder on its stdin."""

    TIMEOUT = 600.0  # s: a helper that has not written the file by then is stopped, and the run's process writes it
    DONE = b"recording written\n"  # what the helper prints once the file is in place

    def __init__(self, process: subprocess.Popen):
        self.process = process

    @classmethod
    def start(cls) -> "_Helper | None":
        import json

        env = dict(os.environ, CYBERSHIP_HARNESS_PATH=json.dumps(sys.path))
        code = ("import json, os, sys; sys.path[:] = json.loads(os.environ['CYBERSHIP_HARNESS_PATH']); "
                "from harness.outputs.recording import _helper_main; _helper_main()")
        try:
            return cls(subprocess.Popen([sys.executable, "-P", "-c", code], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                                        start_new_session=True))  # a Ctrl-C at the terminal is the run's alone
        except OSError:
            return None

    def write(self, recorder: Recorder) -> str | None:
        """Have the helper write ``recorder``'s file and wait for it; None when it did, else why not."""
        try:
            payload = pickle.dumps(recorder, protocol=pickle.HIGHEST_PROTOCOL)
            out, err = self.process.communicate(payload, timeout=self.TIMEOUT)
        except subprocess.TimeoutExpired:
            self.stop()
            return f"no recording after {self.TIMEOUT:g} s"
        except Exception as exc:  # pickling, or a broken pipe (the helper died): the run's process writes it
            self.stop()
            return f"{type(exc).__name__}: {exc}"
        if self.process.returncode != 0:
            lines = err.decode(errors="replace").strip().splitlines()
            return lines[-1] if lines else f"exit status {self.process.returncode}"
        if not (out or b"").endswith(self.DONE) or not recorder.path.exists():
            return "it did not write the file"
        return None

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        for stream in (self.process.stdin, self.process.stdout, self.process.stderr):
            if stream is not None:
                stream.close()


def _helper_main() -> None:
    """The helper process: import rerun (and pandas, which its blueprint needs), then write the recorder it is sent."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C stops the run, and the run's recording is still written
    import pandas  # noqa: F401 (pyarrow imports it at the blueprint's first conversion)
    import rerun  # noqa: F401
    import rerun.blueprint  # noqa: F401

    import harness.scenarios.scenario  # noqa: F401 (what the recorder's scenario unpickles into)

    payload = sys.stdin.buffer.read()
    if not payload:  # the run never finished (its process stopped the helper, or died)
        return
    recorder = pickle.loads(payload)
    recorder.write()
    sys.stdout.buffer.write(_Helper.DONE)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # the file is complete (written to a temporary name, then renamed): skip rerun's teardown (0.3 s)

