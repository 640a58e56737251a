"""Falsification, ARCH-COMP style: 10 replications of each bundled problem for cmaes and for random, with the same
budget per problem, on one LocalCluster of 2 workers.

Prints, per problem and optimiser, the falsification rate and the mean and median simulations to falsify (over
the replications that falsified; and the median counting a replication that did not as its whole budget, a lower
bound), in one Markdown table. Seeds 0-9. The replay check of each counterexample is left out here (the falsify
command runs it; tests/test_falsify.py checks it).
Usage: python benchmarks/falsification.py [--reps 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

HERE = Path(__file__).resolve().parent
PROBLEMS = [("falsify_slow_saturated", 200), ("falsify_damping", 50)]  # (campaign file in campaigns/, budget)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from harness.campaigns import campaign, engine, falsify

    rows = []
    with engine.connect(args.workers) as client:
        for name, budget in PROBLEMS:
            spec = campaign.load(HERE.parent / "campaigns" / f"{name}.toml", search=True)
            for optimizer in ("cmaes", "random"):
                sims, found, start = [], 0, time.perf_counter()
                for seed in range(args.reps):
                    with tempfile.TemporaryDirectory() as tmp:
                        r = falsify.execute(spec, Path(tmp), budget=budget, optimizer=optimizer, seed=seed,
                                            progress=lambda line: None, replay=False, client=client)
                    found += r["falsified"]
                    sims.append((r["falsified"], r["simulations"]))
                    print(f"{name} {optimizer} seed {seed}: {'falsified' if r['falsified'] else 'not falsified'} "
                          f"in {r['simulations']} simulations", flush=True)
                hits = [s for f, s in sims if f]
                rows.append((name, optimizer, budget, found, len(sims),
                             statistics.mean(hits) if hits else None, statistics.median(hits) if hits else None,
                             statistics.median(s if f else budget for f, s in sims), time.perf_counter() - start))
    print()
    print("| problem | optimiser | budget | falsified | mean simulations | median simulations | median, a miss counted "
          "as the budget | wall |")
    print("|---|---|---|---|---|---|---|---|")
    for name, optimizer, budget, found, reps, mean, median, median_all, wall in rows:
        fmt = lambda x: "-" if x is None else f"{x:.1f}"  # noqa: E731
        print(f"| {name} | {optimizer} | {budget} | {found}/{reps} | {fmt(mean)} | {fmt(median)} | "
              f"{fmt(median_all)} | {wall:.0f} s |")


if __name__ == "__main__":
    main()
