"""Every performance figure of the README in one run: ``python benchmarks/run_all.py``.

1. physics step: bare MuJoCo against native and numpy hydrodynamics, N = 8, 64 and 256 (ratios; goal <= 1.3);
2. the paper scenario end to end with its recording (real-time factor; goal >= 100), with the breakdown;
3. controller microseconds per control step for N = 8, 64, 512, 2048 (goal: linear in N);
4. the lattice family at N = 1024 (real-time factor; goal >= 1);
5. recording: the paper scenario with and without the recorder (goal: at most +20 %);
6. start-up: ``cybership-harness run --help`` (goal < 1 s).
Takes about six minutes. Figures are measured in this run, on this machine.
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
    return ", ".join(f"{k} {b[k]:.2f} s" for k in ("physics", "controller", "observations", "verdicts", "recording", "other"))


def main() -> None:
    from harness import runner
    from harness.recording import Recorder
    from harness.resources import bundled_scenarios
    from harness.scenario import load

    section("1. physics step (benchmarks/physics.py)")
    subprocess.run([sys.executable, str(HERE / "physics.py"), "--steps", "500"], check=True)

    section("2. the paper scenario end to end, with its recording")
    scenario = load(bundled_scenarios()["paper_2014"])
    runner.execute(scenario.with_duration(0.1))  # compile the native callback first: start-up is not the run
    with tempfile.TemporaryDirectory() as tmp:
        result = runner.execute(scenario, recorder=Recorder(Path(tmp) / "recording.rrd"))
    loop = result.timing["time_breakdown_s"]["loop"] + result.timing["time_breakdown_s"]["recording"]
    print(f"120 s simulated in {result.timing['wall_time_s']:.2f} s wall: {120 / result.timing['wall_time_s']:.1f}x "
          f"real time (goal 100x); {breakdown(result)}")
    print(f"hydrodynamics backend: {result.metrics['hydrodynamics_backend']}; loop and recording alone: "
          f"{120 / loop:.1f}x real time")

    section("3. controller per control step (benchmarks/controller.py)")
    subprocess.run([sys.executable, str(HERE / "controller.py"), "--repeat", "10"], check=True)

    section("4. the lattice family at N = 1024 (10 s simulated, no recording)")
    big = load(bundled_scenarios()["lattice"], vessels=1024).with_duration(10.0)
    start = time.perf_counter()
    result = runner.execute(big)
    wall = time.perf_counter() - start
    b = result.timing["time_breakdown_s"]
    print(f"10 s simulated in {wall:.1f} s wall ({10 / wall:.2f}x real time; the loop alone {10 / b['loop']:.2f}x; "
          f"goal 1x); {breakdown(result)}")
    print("verdicts: " + ", ".join(f"{k} {'PASS' if v.passed else 'FAIL'} ({v.margin:+.3f} {v.unit})"
                                   for k, v in result.verdicts.items()))
    if result.fault is not None:
        print(f"stopped at t = {result.fault.time:.2f} s: {result.fault.message}")

    section("5. recording (benchmarks/recording.py)")
    subprocess.run([sys.executable, str(HERE / "recording.py")], check=True)

    section("6. start-up")
    best = min(_timed([sys.executable, "-m", "harness.cli", "run", "--help"]) for _ in range(3))
    print(f"cybership-harness run --help: {best:.3f} s (goal < 1 s; interpreter start included)")


def _timed(cmd) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
