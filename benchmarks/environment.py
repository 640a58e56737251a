"""The real ship's environment against still water: the paper scenario (120 s, no recording) with a constant and
with a Gauss-Markov ocean current, against the same run without one (issue 15's goal: within 1.3x).

Interleaved, best of ``--repeat`` of each (the machine drifts by up to 2x within minutes), in one process after a
warm-up run, so that numba's compilation and the model's first build are not counted.
Usage: python benchmarks/environment.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

CURRENTS = {
    "still water": None,
    "constant current": {"kind": "constant", "speed": 0.2, "direction": 1.0},
    "gauss_markov current": {"kind": "gauss_markov", "speed": 0.2, "direction": 1.0, "speed_sigma": 0.05,
                             "direction_sigma": 0.3, "time_constant": 10.0, "period": 1.0},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    import tomllib

    from harness import runner
    from harness.resources import bundled_scenarios
    from harness.scenario import parse

    base = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    scenarios = {}
    for name, current in CURRENTS.items():
        document = dict(base)
        if current is not None:
            document["current"] = current
        scenarios[name] = parse(document)
        runner.execute(scenarios[name].with_duration(5.0))  # warm: compile the callback's kernel for this layout
    best = {name: float("inf") for name in CURRENTS}
    for _ in range(args.repeat):
        for name, scenario in scenarios.items():
            start = time.perf_counter()
            result = runner.execute(scenario)
            best[name] = min(best[name], time.perf_counter() - start)
            assert result.passed or name != "still water"
    for name in CURRENTS:
        print(f"paper_2014 (120 s, no recording), {name}: {best[name]:.2f} s, "
              f"{best[name] / best['still water']:.3f}x still water (goal <= 1.3x)")


if __name__ == "__main__":
    main()
