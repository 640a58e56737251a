"""The real ship's environment against still water and ideal actuators (issue 15's goal: within 1.3x).

* the paper scenario (120 s, no recording) with a constant and with a Gauss-Markov ocean current, against the same
  run without one;
* the paper's fleet on CyberShip II's thrusters in a cross current (``slow_thrusters_current``: 8 vessels, 60 s, the
  scenario that passes on thrusters), and the same in waves (``slow_thrusters_waves``), against the same run on the
  three ideal motors in still water.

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


def best_times(scenarios: dict, repeat: int, must_pass) -> dict:
    """The best wall time of each scenario over ``repeat`` interleaved rounds, after a 5 s warm-up run of each
    (numba compiles the callbacks' kernels for their layouts once); ``must_pass(name)`` says which must pass."""
    from harness.loop import runner

    for scenario in scenarios.values():
        runner.execute(scenario.with_duration(5.0))
    best = {name: float("inf") for name in scenarios}
    for _ in range(repeat):
        for name, scenario in scenarios.items():
            start = time.perf_counter()
            result = runner.execute(scenario)
            best[name] = min(best[name], time.perf_counter() - start)
            assert result.passed or not must_pass(name), name
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    measure(args.repeat)


def measure(repeat: int = 3) -> dict:
    """Print every ratio; return {name: ratio to its baseline}."""
    import tomllib

    from harness.resources import bundled_scenarios
    from harness.scenarios.scenario import parse

    base = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    scenarios = {}
    for name, current in CURRENTS.items():
        document = dict(base)
        if current is not None:
            document["current"] = current
        scenarios[name] = parse(document)
    out = {}
    best = best_times(scenarios, repeat, lambda name: name == "still water")
    for name in CURRENTS:
        out[name] = best[name] / best["still water"]
        print(f"paper_2014 (120 s, no recording), {name}: {best[name]:.2f} s, "
              f"{out[name]:.3f}x still water (goal <= 1.3x)")
    thrusters = tomllib.loads(bundled_scenarios()["slow_thrusters_current"].read_text())
    ideal = {**thrusters, "fleet": {**thrusters["fleet"], "actuators": "tau"}}
    ideal.pop("current")
    waves = tomllib.loads(bundled_scenarios()["slow_thrusters_waves"].read_text())
    pair = {"ideal actuators, still water": parse(ideal), "thrusters, current": parse(thrusters),
            "thrusters, current and waves": parse(waves)}
    best = best_times(pair, repeat, lambda name: True)
    base_time = best["ideal actuators, still water"]
    for name in pair:
        out[name] = best[name] / base_time
        print(f"{pair[name].name} (8 vessels, 60 s, no recording), {name}: {best[name]:.2f} s, "
              f"{out[name]:.3f}x ideal actuators in still water (goal <= 1.3x)")
    return out


if __name__ == "__main__":
    main()
