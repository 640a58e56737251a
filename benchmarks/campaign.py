"""Campaign throughput: the paper scenario (120 s) as a campaign on a LocalCluster of 1 and then 2 workers.

Prints runs per minute for each, the scaling efficiency (the 2-worker rate over twice the 1-worker rate; goal
>= 0.9) and the time a 1000-run campaign would take at the 2-worker rate (goal <= 15 min), extrapolated from the
measured slope: the rate is taken between the first and the last finished run, so the cluster's start-up cancels.

The machine's speed drifts by up to 2x within minutes, so the measurements are interleaved, in ``--reps``
rounds of: plain processes (1, then 2 in parallel, each running the scenario in a loop: the ceiling that the
hardware allows), then the campaign on 1 and on 2 workers. Ratios are taken within a round, and the medians over
rounds are reported.
Usage: python benchmarks/campaign.py [--runs 8] [--reps 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

CAMPAIGN = """name = "throughput"
scenario = "paper_2014"
sampler = "monte_carlo"
runs = {runs}
seed = 5

[[vary]]
key = "truth.linear_damping"
low = 0.9
high = 1.1
"""

LOOP = """
import sys, time
from harness.campaigns import engine
from harness.resources import bundled_scenarios
text = bundled_scenarios()["paper_2014"].read_text()
engine.run_text(text)  # warm: numba's cache loaded, the model built once
start = time.perf_counter()
for _ in range({runs}):
    engine.run_text(text)
print(time.perf_counter() - start)
"""


def plain(runs: int, processes: int) -> float:
    """Runs per minute of ``processes`` plain Python processes side by side, each running ``runs`` runs."""
    procs = [subprocess.Popen([sys.executable, "-c", LOOP.format(runs=runs)], stdout=subprocess.PIPE, text=True)
             for _ in range(processes)]
    walls = [float(p.communicate(timeout=1200)[0].split()[-1]) for p in procs]
    return sum(runs / w for w in walls) * 60.0


def rate(runs: int, workers: int) -> tuple[float, float]:
    """(runs per minute between the first and the last finished run, wall time of the whole campaign in s)."""
    from harness.campaigns import campaign, engine

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.toml"
        path.write_text(CAMPAIGN.format(runs=runs))
        spec = campaign.load(path)
        stamps = []

        class Stamps:  # the progress display: a time stamp per finished run
            def __init__(self, total):
                pass

            def update(self, passed):
                stamps.append(time.perf_counter())

            def note(self, text):
                pass

            def clear(self):
                pass

        start = time.perf_counter()
        engine.execute(spec, Path(tmp), workers=workers, record="none", progress=Stamps)
        wall = time.perf_counter() - start
    return (len(stamps) - 1) / (stamps[-1] - stamps[0]) * 60.0, wall


def measure(runs: int = 8, reps: int = 3) -> dict:
    """Print the rounds and the medians; return the medians (runs/min, and minutes for 1000 runs on 2 workers)."""
    rounds = []
    for rep in range(reps):
        r = {"plain1": plain(runs, 1), "plain2": plain(runs, 2)}
        r["one"], _ = rate(runs, 1)
        r["two"], r["wall2"] = rate(2 * runs, 2)
        rounds.append(r)
        print(f"round {rep + 1}: plain processes 1: {r['plain1']:.1f}, 2: {r['plain2']:.1f} runs/min; campaign "
              f"1 worker {r['one']:.1f}, 2 workers {r['two']:.1f} runs/min", flush=True)
    med = lambda f: statistics.median(f(r) for r in rounds)  # noqa: E731
    out = {"one": med(lambda r: r["one"]), "two": med(lambda r: r["two"]),
           "efficiency": med(lambda r: r["two"] / (2 * r["one"])),
           "hardware": med(lambda r: r["plain2"] / (2 * r["plain1"])), "against_plain": med(lambda r: r["two"] / r["plain2"]),
           "minutes_1000": med(lambda r: 1000 / r["two"])}
    print(f"paper_2014 (120 s) campaign, medians of {reps} interleaved rounds: 1 worker {out['one']:.1f} "
          f"runs/min, 2 workers {out['two']:.1f} runs/min ({2 * runs} runs a round)")
    print(f"scaling efficiency {out['efficiency']:.2f} (goal >= 0.9); plain processes' {out['hardware']:.2f} (the "
          f"hardware's); 2 workers against 2 plain processes {out['against_plain']:.2f}")
    print(f"1000 runs at the 2-worker rate: {out['minutes_1000']:.1f} min (goal <= 15 min)")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8, help="runs per worker in each measurement")
    ap.add_argument("--reps", type=int, default=3, help="interleaved rounds")
    args = ap.parse_args()
    measure(args.runs, args.reps)


if __name__ == "__main__":
    main()
