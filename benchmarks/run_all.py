"""Every performance figure of docs/performance.md in one run: ``python benchmarks/run_all.py``.

1. the paper scenario end to end with its recording: ms per simulated second from the slope of two durations (30 s
   and 120 s, so start-up cancels), the real-time factor (goal >= 100x) and the breakdown;
2. an open-loop 8-vessel run (Euler, 1 ms, control 10 ms, no recording) against a bare ``mj_step`` of the same model
   (goal: at most 1.5x);
3. ``lattice --vessels 1024``, no recording (real-time factor; goal >= 1x);
4. ``cybership-harness run`` of the paper scenario from the shell, cold (an empty numba cache) and warm (goal <= 3 s
   warm), and ``run --help``;
5. the physics step (benchmarks/physics.py): bare MuJoCo against native and numpy hydrodynamics, and the motors'
   site transmissions against the callback actuation;
6. the controller per control step for N = 8 ... 2048 (benchmarks/controller.py);
7. the recording's cost (benchmarks/recording.py);
8. campaign throughput on 1 and 2 workers, and a 1000-run campaign extrapolated (benchmarks/campaign.py);
9. the ocean current's cost against still water, and the thrusters in a current against ideal motors
   (benchmarks/environment.py; goal <= 1.3x);

and then issue 27's table: each of its rows as measured in this run, beside its figure before and its goal.

Ratios are measured side by side in this run, on this machine (it is shared and drifts by up to 2x within an hour).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
HERE = Path(__file__).resolve().parent


def section(title: str) -> None:
    print(f"\n== {title}", flush=True)


def breakdown(result) -> str:
    b = result.timing["time_breakdown_s"]
    return f"{result.timing['loop']} loop: " + ", ".join(
        f"{k} {b[k]:.2f} s" for k in ("native_loop", "physics", "controller", "observations", "verdicts", "recording",
                                      "other") if k in b)


def _timed(cmd, env=None) -> float:
    """Wall time of a command that must exit 0, 1 or 3 (passed, failed or inconclusive: a short run judges little)."""
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, env=env)
    if done.returncode not in (0, 1, 3):
        raise RuntimeError(f"{' '.join(cmd)} exited {done.returncode}: {done.stderr.decode()[-2000:]}")
    return time.perf_counter() - start


def paper_slope():
    from harness.loop import runner
    from harness.outputs.recording import Recorder
    from harness.resources import bundled_scenarios
    from harness.scenarios.scenario import load

    scenario = load(bundled_scenarios()["paper_2014"])
    runner.execute(scenario.with_duration(0.1))  # compile or load the kernels first
    walls, results = {}, {}
    for _ in range(2):  # interleaved, best of two
        for duration in (30.0, 120.0):
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                result = runner.execute(scenario.with_duration(duration), recorder=Recorder(Path(tmp) / "r.rrd"))
                wall = time.perf_counter() - start
            if wall < walls.get(duration, float("inf")):
                walls[duration], results[duration] = wall, result
    per_s = (walls[120.0] - walls[30.0]) / 90.0
    print(f"timestep {scenario.physics.timestep * 1000:g} ms, control period {scenario.physics.control_period * 1000:g} "
          f"ms, recording on: 30 s in {walls[30.0]:.2f} s, 120 s in {walls[120.0]:.2f} s wall")
    print(f"slope {per_s * 1000:.1f} ms per simulated second: {1 / per_s:.1f}x real time (goal >= 100x)")
    print(f"120 s breakdown: {breakdown(results[120.0])}")
    steps = results[120.0].metrics["control_steps"]
    b = results[120.0].timing["time_breakdown_s"]
    print("per control step, us: " + ", ".join(f"{k} {b[k] / steps * 1e6:.1f}" for k in
                                                ("native_loop", "physics", "controller", "observations", "verdicts",
                                                 "recording") if k in b))
    print(f"hydrodynamics backend: {results[120.0].metrics['hydrodynamics_backend']}")
    return 1 / per_s


def open_loop_ratio():
    import mujoco
    import numpy as np

    from harness.loop import runner
    from harness.truth.physics import Simulation
    from harness.scenarios.scenario import parse

    eta = [[2.5 * (i % 3), 2.5 * (i // 3), 0.0] for i in range(8)]
    doc = {"duration": 20.0, "physics": {"timestep": 0.001, "integrator": "Euler", "control_period": 0.01},
           "fleet": {"initial_eta": eta},
           "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [2.0, 0.3, 0.2]}]}}}
    scenario = parse(doc)
    runner.execute(scenario.with_duration(0.1))
    sim = Simulation(scenario)
    m, d = sim.model, sim.data
    best_h, best_b = float("inf"), float("inf")
    for _ in range(3):  # interleaved, best of three
        result = runner.execute(scenario)
        best_h = min(best_h, result.timing["time_breakdown_s"]["loop"] / 20.0)
        mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "initial"))
        d.ctrl[:] = np.tile([2.0, 0.3, 0.2], 8)
        start = time.perf_counter()
        mujoco.mj_step(m, d, nstep=20000)  # no callback installed outside Simulation.step
        best_b = min(best_b, (time.perf_counter() - start) / 20.0)
    sim.close()
    print(f"harness loop {best_h * 1000:.1f} ms, bare mj_step {best_b * 1000:.1f} ms per simulated second: "
          f"{best_h / best_b:.2f}x (goal <= 1.5x); breakdown of the last run: {breakdown(result)}")
    return best_h / best_b


def lattice_1024():
    from harness.loop import runner
    from harness.resources import bundled_scenarios
    from harness.scenarios.scenario import load

    start = time.perf_counter()
    big = load(bundled_scenarios()["lattice"], vessels=1024).with_duration(10.0)
    result = runner.execute(big)
    wall = time.perf_counter() - start
    b = result.timing["time_breakdown_s"]
    print(f"10 s simulated in {wall:.1f} s wall ({10 / wall:.2f}x real time; the loop alone {10 / b['loop']:.2f}x; "
          f"goal 1x); {breakdown(result)}")
    steps = result.metrics["control_steps"]
    parts = ("native_loop",) if result.timing["loop"] == "native" else ("physics", "controller", "observations",
                                                                         "verdicts")
    print(f"the {result.timing['loop']} loop; per control step, ms: " +
          ", ".join(f"{k} {b[k] / steps * 1e3:.2f}" for k in parts))
    print("verdicts: " + ", ".join(f"{k} {'PASS' if v.passed else 'FAIL'} ({v.margin:+.3f} {v.unit})"
                                   for k, v in result.verdicts.items()))
    if result.fault is not None:
        print(f"stopped at t = {result.fault.time:.2f} s: {result.fault.message}")


def start_up():
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))
        cmd = [sys.executable, "-m", "harness.cli", "run", "paper_2014", "--out", str(Path(tmp) / "run"), "--overwrite"]
        cold = _timed(cmd, env)
        warm = min(_timed(cmd, env) for _ in range(2))
        short = cmd + ["--duration", "0.1"]
        warm_short = min(_timed(short, env) for _ in range(2))
    helped = min(_timed([sys.executable, "-m", "harness.cli", "run", "--help"]) for _ in range(3))
    print(f"cybership-harness run paper_2014 (120 s, recording on), prompt to prompt: cold {cold:.2f} s (an empty "
          f"numba cache), warm {warm:.2f} s (goal <= 3 s)")
    print(f"the same with --duration 0.1 (start-up alone), warm: {warm_short:.2f} s; run --help: {helped:.3f} s")
    return warm


def _module(name: str):
    """A benchmark script of this folder, imported (its ``measure`` returns the figures it prints)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: Issue 27's table: each row's figure before it (measured on main at the issue's filing) and its goal.
TABLE = (
    ("paper scenario end to end, recording on (x real time)", "66x", ">= 100x", lambda x: x >= 100.0, "{:.0f}x"),
    ("open-loop harness / bare mj_step, 8 vessels", "1.79", "<= 1.5", lambda x: x <= 1.5, "{:.2f}"),
    ("cybership-harness run paper_2014, warm, prompt to prompt", "3.6 s", "<= 3 s", lambda x: x <= 3.0, "{:.2f} s"),
    ("1000 paper runs on this 2-core machine (2 workers)", "20.8 min", "<= 15 min", lambda x: x <= 15.0, "{:.1f} min"),
    ("thrusters in a current / ideal motors", "1.48x", "<= 1.3x", lambda x: x <= 1.3, "{:.2f}x"),
)


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description="Every performance figure of docs/performance.md in one run.")
    ap.add_argument("--only", default="1,2,3,4,5,6,7,8,9", help="the sections to run, e.g. 4,8 (default: all)")
    try:
        only = {int(x) for x in ap.parse_args().only.split(",")}
    except ValueError:
        ap.error("--only: section numbers 1-9, separated by commas, e.g. 4,8")
    figures = {}
    sections = (
        (1, "the paper scenario end to end, with its recording", 0, paper_slope),
        (2, "open loop, 8 vessels, Euler 1 ms, control 10 ms, no recording, against a bare mj_step", 1,
         open_loop_ratio),
        (3, "the lattice family at N = 1024 (10 s simulated, no recording)", None, lattice_1024),
        (4, "start-up", 2, start_up),
        (5, "physics step (benchmarks/physics.py)", None,
         lambda: subprocess.run([sys.executable, str(HERE / "physics.py"), "--steps", "500"], check=True)),
        (6, "controller per control step (benchmarks/controller.py)", None,
         lambda: subprocess.run([sys.executable, str(HERE / "controller.py"), "--repeat", "10"], check=True)),
        (7, "recording (benchmarks/recording.py)", None,
         lambda: subprocess.run([sys.executable, str(HERE / "recording.py")], check=True)),
        (8, "campaign throughput (benchmarks/campaign.py)", 3, lambda: _module("campaign").measure()["minutes_1000"]),
        (9, "the ocean current and the thrusters against still water and ideal motors (benchmarks/environment.py)", 4,
         lambda: _module("environment").measure()["thrusters, current"]),
    )
    for number, title, row, measure in sections:
        if number in only:
            section(f"{number}. {title}")
            figure = measure()
            if row is not None:
                figures[row] = figure
    section("issue 27's table, measured in this run")
    width = max(len(row[0]) for row in TABLE)
    print(f"{'what':{width}s}  {'before':>9s}  {'now':>9s}  {'goal':>9s}  met")
    for k, (what, before, goal, met, fmt) in enumerate(TABLE):
        now = fmt.format(figures[k]) if k in figures else "-"
        verdict = ("yes" if met(figures[k]) else "NO") if k in figures else "not run"
        print(f"{what:{width}s}  {before:>9s}  {now:>9s}  {goal:>9s}  {verdict}")


if __name__ == "__main__":
    main()
