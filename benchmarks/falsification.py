"""Falsification, scored the ARCH-COMP way: 10 replications of every problem in campaigns/falsify/ for each
optimiser, with the same budget per problem, on one LocalCluster of 2 workers.

Prints, per problem and optimiser, the falsification rate, the mean and median simulations to falsify (over the
replications that falsified), the median counting a miss as the whole budget, and the wall time, in one Markdown
table; then, for each problem, the default optimiser's median (a miss as the budget) against uniform random's, and
whether a problem listed as holding reported a counterexample (a false alarm). Seeds 0-9. The replay check and
the shrinking of each counterexample are left out here (the falsify command runs them; tests/test_falsify.py checks
them). Each row is printed as it is finished too, so that a stopped run keeps them.
Usage: python benchmarks/falsification.py [--reps 10] [--optimizers portfolio,random,tpe] [--problems head_wind,...]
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
SUITE = HERE.parent / "campaigns" / "falsify"
# (campaign file in campaigns/falsify/, budget, whether it has a counterexample)
PROBLEMS = [("head_wind", 100, True), ("narrow_region_mismatch", 100, True), ("pd_formation_requirement", 100, True),
            ("thrusters_current", 100, True), ("stretched_link", 100, True), ("damping_holds", 30, False)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--optimizers", default="portfolio,random,tpe,cmaes")
    ap.add_argument("--problems", default=",".join(p for p, _, _ in PROBLEMS))
    args = ap.parse_args()
    from harness.campaigns import campaign, engine, falsify
    from harness.campaigns.optimizers import DEFAULT

    chosen = args.problems.split(",")
    rows, started = [], time.perf_counter()
    with engine.connect(args.workers) as client:
        for name, budget, falsifiable in [p for p in PROBLEMS if p[0] in chosen]:
            spec = campaign.load(SUITE / f"{name}.toml", search=True)
            for optimizer in args.optimizers.split(","):
                sims, start = [], time.perf_counter()
                for seed in range(args.reps):
                    with tempfile.TemporaryDirectory() as tmp:
                        r = falsify.execute(spec, Path(tmp), budget=budget, optimizer=optimizer, seed=seed,
                                            progress=lambda line: None, replay=False, shrink=False,
                                            client=client)
                    sims.append((r["falsified"], r["simulations"]))
                    print(f"{name} {optimizer} seed {seed}: {'falsified' if r['falsified'] else 'not falsified'} "
                          f"in {r['simulations']} simulations", flush=True)
                hits = [s for f, s in sims if f]
                rows.append({"problem": name, "optimizer": optimizer, "budget": budget, "falsifiable": falsifiable,
                             "found": len(hits), "reps": len(sims),
                             "mean": statistics.mean(hits) if hits else None,
                             "median": statistics.median(hits) if hits else None,
                             "median_all": statistics.median(s if f else budget for f, s in sims),
                             "wall": time.perf_counter() - start})
                r = rows[-1]  # each row as it is finished: an interrupted benchmark keeps them
                print(f"row: {name} {optimizer}: {r['found']}/{r['reps']} falsified, median (a miss as the budget) "
                      f"{r['median_all']:.1f}, {r['wall']:.0f} s", flush=True)
    fmt = lambda x: "-" if x is None else f"{x:.1f}"  # noqa: E731
    print()
    print("| problem | optimiser | budget | falsified | mean simulations | median simulations | median, a miss counted "
          "as the budget | wall |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['problem']} | {r['optimizer']} | {r['budget']} | {r['found']}/{r['reps']} | {fmt(r['mean'])} | "
              f"{fmt(r['median'])} | {fmt(r['median_all'])} | {r['wall']:.0f} s |")
    print()
    for problem in dict.fromkeys(r["problem"] for r in rows):
        mine = {r["optimizer"]: r for r in rows if r["problem"] == problem}
        if DEFAULT not in mine:
            continue
        d = mine[DEFAULT]
        if not d["falsifiable"]:
            print(f"{problem}: holds; {DEFAULT} reported {d['found']} counterexamples in {d['reps']} replications "
                  f"({'no false alarm' if d['found'] == 0 else 'FALSE ALARMS'})")
        elif "random" in mine:
            ratio = d["median_all"] / mine["random"]["median_all"]
            print(f"{problem}: {DEFAULT} {d['found']}/{d['reps']}, median {d['median_all']:.1f} against random's "
                  f"{mine['random']['median_all']:.1f}: ratio {ratio:.2f} (goal: <= 1.25; head_wind: <= 0.5)")
    print(f"\nwhole benchmark: {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
