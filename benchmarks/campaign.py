"""Campaign throughput: the paper scenario (120 s) as a campaign on a LocalCluster of 1 and then 2 workers.

Prints runs per minute for each, the scaling efficiency (the 2-worker rate over twice the 1-worker rate; goal
>= 0.9) and the time a 1000-run campaign would take at the 2-worker rate (goal <= 15 min), extrapolated from the
measured slope: the rate is taken between the first and the last finished run, so the cluster's start-up cancels.
Usage: python benchmarks/campaign.py [--runs 8]
"""

from __future__ import annotations

import argparse
import os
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


def rate(runs: int, workers: int) -> tuple[float, float]:
    """(runs per minute between the first and the last finished run, wall time of the whole campaign in s)."""
    from harness import campaign, engine

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.toml"
        path.write_text(CAMPAIGN.format(runs=runs))
        spec = campaign.load(path)
        stamps = []
        start = time.perf_counter()
        engine.execute(spec, Path(tmp), workers=workers, progress=lambda line: stamps.append(time.perf_counter()))
        wall = time.perf_counter() - start
    return (len(stamps) - 1) / (stamps[-1] - stamps[0]) * 60.0, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    args = ap.parse_args()
    one, wall1 = rate(args.runs, 1)
    two, wall2 = rate(2 * args.runs, 2)
    print(f"paper_2014 (120 s) campaign: 1 worker {one:.1f} runs/min ({args.runs} runs, {wall1:.1f} s wall); "
          f"2 workers {two:.1f} runs/min ({2 * args.runs} runs, {wall2:.1f} s wall)")
    print(f"scaling efficiency {two / (2 * one):.2f} (goal >= 0.9); 1000 runs at the 2-worker rate: "
          f"{1000 / two:.1f} min (goal <= 15 min)")


if __name__ == "__main__":
    main()
