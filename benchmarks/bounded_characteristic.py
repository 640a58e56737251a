"""The operating characteristic of ``bounded``'s growth test (docs/verdicts.md, "`bounded` is 'ultimately bounded'").

1. **False alarms** on stationary bounded responses: the bundled region-tracking law on

   * ``paper_2014`` with a Gauss-Markov disturbance (mean 0, sigma [0.5 N, 0.5 N, 0.1 N m], T = 10 s, sampled every
     0.5 s; 120 s);
   * ``stationary_2014_fleet`` with the same disturbance (the fleet held in a stationary region: the law's tau
     answers the disturbance, so its envelopes wander with it; 120 s);
   * ``line_2014_fleet`` with the same disturbance (120 s);
   * ``slow_thrusters_waves`` (beam seas of Hs 0.5 m full scale, on thrusters; the seed draws the sea state; 60 s),

   each over ``--seeds`` seeds (100 by default). A false alarm is a run whose ``bounded`` failed. The rate of each
   and of all of them pooled, with its Clopper-Pearson 95 % interval (``scipy.stats.binomtest``).
2. **Detection** against growth: in every one of those runs, in turn, each of its 6 N signals is made to grow over
   the settled window while the others stay as they were: its envelopes over the 3 K fine windows are multiplied by
   a(t) at the time of each one's largest magnitude (a lower bound of the envelope of the grown signal, so the rates
   are, if anything, low), a(t) growing from settle_time linearly by +10, +25, +50 or +100 % over the window, or
   e-fold every 60, 30 or 12 s; the two trend tests are recomputed for that signal as the judge computes them
   (``scipy.stats.theilslopes``; one case of each run is checked against ``Monitor`` itself). Detection rate: the
   share of (run, signal) pairs whose ``bounded`` then fails, over the signals whose envelope stays at least 5
   floors above zero in every window: a signal within a few floors of zero (a vessel's sway speed of 2 mm/s against
   the floor of 0.01 m/s) cannot show a modest growth, by design.
3. **Noise-free**: the same growths of a surge-force oscillation of 3 N on one vessel in open loop, run through the
   harness (``runner.execute``): the envelope grows exactly so.

Closed-loop runs with a growing oscillation *added* to the law's surge force are no measure of the test: the law
answers the force it did not ask for, and the tau it applies grows far less than the oscillation (in a trial: +50 %
injected, vessel 1's X grew 1.2x; e-fold in 60 s, 4.5x injected, 1.6x). That is disturbance rejection, not growth.

Plain processes (``concurrent.futures``, ``--workers`` 2): about 4.5 minutes on 2 cores. Usage::

    python benchmarks/bounded_characteristic.py [--seeds 100] [--workers 2]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("MUJOCO_GL", "egl")

GAUSS_MARKOV = {"kind": "gauss_markov", "mean": [0.0, 0.0, 0.0], "sigma": [0.5, 0.5, 0.1], "time_constant": 10.0,
                "period": 0.5}
#: The stationary benchmark scenarios: (label, bundled scenario, its [disturbance] or None).
STATIONARY = (("paper_2014 + Gauss-Markov", "paper_2014", GAUSS_MARKOV),
              ("stationary_2014_fleet + Gauss-Markov", "stationary_2014_fleet", GAUSS_MARKOV),
              ("line_2014_fleet + Gauss-Markov", "line_2014_fleet", GAUSS_MARKOV),
              ("slow_thrusters_waves (a sea state per seed)", "slow_thrusters_waves", None))
#: The growths over the settled window: (label, kind, value): linear by ``value``, or e-fold every ``value`` s.
GROWTHS = (("linear +10 %", "linear", 0.10), ("linear +25 %", "linear", 0.25), ("linear +50 %", "linear", 0.50),
           ("linear +100 %", "linear", 1.00), ("e-fold in 60 s", "exp", 60.0), ("e-fold in 30 s", "exp", 30.0),
           ("e-fold in 12 s", "exp", 12.0))


def document(name: str, disturbance: dict | None, seed: int) -> dict:
    """A stationary benchmark scenario: the bundled ``name`` with ``disturbance`` (None: its own) and ``seed``."""
    from harness.resources import bundled_scenarios

    doc = tomllib.loads(bundled_scenarios()[name].read_text())
    doc["seed"] = seed
    if disturbance is not None:
        doc["disturbance"] = dict(disturbance)
    return doc


def growth(t, settle: float, span: float, kind: str, value: float):
    """a(t): 1 until ``settle``, then linear growth by ``value`` over ``span`` s, or e-fold every ``value`` s."""
    import numpy as np

    s = np.maximum(np.asarray(t, dtype=float) - settle, 0.0)
    return 1.0 + value * s / span if kind == "linear" else np.exp(s / value)


def stationary_run(args) -> dict:
    """One stationary run: its verdict, and how many of its signals, each grown in turn by each of :data:`GROWTHS`,
    would fail ``bounded`` (read from a second ``Monitor`` fed the same steps as the run's own)."""
    import numpy as np

    from harness.judge.verdicts import Monitor
    from harness.loop import runner
    from harness.scenarios.scenario import parse

    name, disturbance, seed = args
    scenario = parse(document(name, disturbance, seed))
    twin = Monitor.for_scenario(scenario, np.zeros((0, 2), dtype=int))  # bounded needs no links
    result = runner.execute(scenario, progress=twin)
    b = result.verdicts.get("bounded")
    if b is None:
        return {"judged": False, "why": result.not_judged.get("bounded")}
    assert twin.margins()["bounded"] == b.margin  # the twin is the run's judge
    return {"judged": True, "passed": b.passed, "margin": b.margin,
            "lower": (b.detail.get("growth") or {}).get("lower_bound"),
            "detected": detections(twin, np.random.default_rng([seed, 23]))}


def detections(monitor, rng) -> list[int]:
    """For each of :data:`GROWTHS`, how many of the monitor's signals at least 5 floors above zero, each grown in turn
    while the others stay, fail ``bounded``; then how many signals those are. A grown signal's fine-window envelopes
    are its envelopes times a(t) at each one's time, and the growth test's are the largest of each three; its two
    lower bounds are recomputed with scipy as the judge computes them, the other signals' kept. One (signal, growth)
    of each run is checked against the judge itself (``Monitor``'s margin with the grown envelopes put in)."""
    import numpy as np
    from scipy import stats

    from harness.judge.verdicts import FAST, FLOORS

    tests, trends = monitor.growth_tests(), monitor.trend()
    span, confidence = monitor.duration - monitor.settle_time, 1.0 - 2.0 * monitor.one_sided_level
    fine, times = monitor.envelopes, monitor.envelope_time
    n = fine.shape[1]
    lowers = [fit[0].ravel() for fit in trends]
    large = tests[0]["envelopes"].min(axis=0) >= 5.0 * FLOORS  # (N, 6): the signals a growth can show in
    check = (int(rng.integers(len(GROWTHS))), int(rng.integers(n)), int(rng.integers(6)))
    counts = []
    for g, (_, kind, value) in enumerate(GROWTHS):
        k = 0
        for i in range(n):
            for c in range(6):
                if not large[i, c] and (g, i, c) != check:
                    continue
                grown = fine[:, i, c] * growth(times[:, i, c], monitor.settle_time, span, kind, value)
                margin = math.inf
                for test, lower, env in zip(tests, lowers, (grown.reshape(-1, FAST).max(axis=1), grown)):
                    low = stats.theilslopes(np.log(env + FLOORS[c]), test["centres"], confidence).low_slope * span
                    others = np.delete(lower, i * 6 + c).max()
                    margin = min(margin, math.log(test["factor"]) - max(others, low))
                k += bool(margin <= 0.0 and large[i, c])
                if (g, i, c) == check:  # the judge itself, on the same envelopes
                    saved = monitor.envelopes.copy()
                    monitor.envelopes[:, i, c] = grown
                    assert math.isclose(monitor.margins()["bounded"], margin, rel_tol=1e-12, abs_tol=1e-12)
                    monitor.envelopes[:] = saved
        counts.append(k)
    return counts + [int(large.sum())]


class Oscillation:
    """The noise-free case: a surge force of 3 N amplitude on vessel 1 (w = 1 rad/s), grown from t = 30 s."""

    def __init__(self, kind: str, value: float):
        self.kind, self.value = kind, value

    def reset(self, n, period):
        pass

    def act(self, obs):
        import numpy as np

        tau = np.zeros((obs.n, 3))
        tau[0, 0] = 3.0 * float(growth(obs.t, 30.0, 90.0, self.kind, self.value)) * math.sin(obs.t)
        return tau


def noise_free(kind: str, value: float):
    from harness.loop import runner
    from harness.scenarios.scenario import parse

    scenario = parse({"name": "oscillation", "duration": 120.0, "physics": {"timestep": 0.01, "control_period": 0.01},
                      "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
                      "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0, 0, 0]}]}},
                      "verdicts": {"settle_time": 30.0}})
    return runner.execute(scenario, Oscillation(kind, value)).verdicts["bounded"]


def _ci(k: int, n: int) -> str:
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    return f"{100 * ci.low:.1f}-{100 * ci.high:.1f} %"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=100, help="seeds of each stationary scenario (100)")
    parser.add_argument("--workers", type=int, default=2, help="processes (2)")
    opts = parser.parse_args()
    sys.stdout.reconfigure(line_buffering=True)  # each row as it is measured, into a file too
    from harness.scenarios.scenario import Scenario

    v = Scenario.__dataclass_fields__["verdicts"].default_factory()
    start = time.perf_counter()
    print(f"bounded: Theil-Sen trends of the log-envelopes over K = growth_windows = {v['growth_windows']} and "
          f"3 K windows; it fails when a growth's lower confidence bound (family-wise "
          f"{100 * (1 - v['growth_alpha']):g} %, Bonferroni over both tests and the 6 N signals) exceeds "
          f"growth_factor = {v['growth_factor']:g}x over K windows, or growth_fast_factor = "
          f"{v['growth_fast_factor']:g}x over 3 K")
    runs = {}
    with ProcessPoolExecutor(opts.workers) as pool:
        print(f"\n== false alarms: stationary bounded responses, {opts.seeds} seeds each")
        print(f"{'scenario':<44} {'runs':>5} {'alarms':>6} {'rate':>7}  {'95 % CI':<11} {'smallest margin':>15}  "
              f"{'largest lower bound':>19}")
        total_k = total_n = 0
        for label, name, disturbance in STATIONARY:
            rows = list(pool.map(stationary_run, [(name, disturbance, s) for s in range(opts.seeds)]))
            judged = runs[label] = [r for r in rows if r["judged"]]
            k = sum(not r["passed"] for r in judged)
            total_k, total_n = total_k + k, total_n + len(judged)
            print(f"{label:<44} {len(judged):>5} {k:>6} {100 * k / len(judged):>5.1f} %  {_ci(k, len(judged)):<11} "
                  f"{min(r['margin'] for r in judged):>+12.3f} Np  {max(r['lower'] for r in judged):>18.3f}x")
            if len(judged) < len(rows):
                print(f"  ({len(rows) - len(judged)} not judged: {next(r['why'] for r in rows if not r['judged'])})")
        print(f"{'all of them':<44} {total_n:>5} {total_k:>6} {100 * total_k / total_n:>5.1f} %  "
              f"{_ci(total_k, total_n):<11}")
        large = sum(r["detected"][-1] for name in runs for r in runs[name])
        print(f"\n== detection: each signal of each of those runs grown in turn over the settled window, the others "
              f"as they were: the share of the (run, signal) pairs that then fail ({large} signals at least 5 floors "
              "above zero)")
        labels = [label for label, _, _ in STATIONARY]
        short = {label: label.split(" ")[0] for label in labels}
        print(f"{'growth over the settled window':<31}" + "".join(f"{short[label]:>22}" for label in labels)
              + f"{'all':>7}  {'95 % CI':<11}  noise-free (1 vessel, open loop)")
        for g, (label, kind, value) in enumerate(GROWTHS):
            cells, k_all, n_all = [], 0, 0
            for name in labels:
                k = sum(r["detected"][g] for r in runs[name])
                n = sum(r["detected"][-1] for r in runs[name])
                k_all, n_all = k_all + k, n_all + n
                cells.append(f"{100 * k / n:>20.1f} %")
            b = noise_free(kind, value)
            lower = (b.detail.get("growth") or {}).get("lower_bound")
            alone = f"{'PASS' if b.passed else 'FAIL'} {b.margin:+.3f} Np" + (
                f" ({b.detail['growth']['test']} >= {lower:.3g}x)" if lower is not None else "")
            print(f"{label:<31}" + "".join(cells) + f"{100 * k_all / n_all:>5.1f} %  {_ci(k_all, n_all):<11}  {alone}")
    print(f"\n{time.perf_counter() - start:.0f} s wall on {opts.workers} processes")


if __name__ == "__main__":
    main()
