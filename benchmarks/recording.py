"""What recording costs: the paper scenario run with and without the rerun recorder, measured in one run.

Prints wall times and their ratio (the goal: recording adds at most 20 %), for the scenario's own 120 s by default.
Usage: python benchmarks/recording.py [--duration 120]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from harness.loop import runner  # noqa: E402
from harness.outputs.recording import Recorder  # noqa: E402
from harness.resources import bundled_scenarios  # noqa: E402
from harness.scenarios.scenario import load  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=120.0)
    args = ap.parse_args()
    scenario = load(bundled_scenarios()["paper_2014"]).with_duration(args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        timings = {}
        for label in ("without recording", "with recording", "without recording ", "with recording "):
            recorder = Recorder(Path(tmp) / "r.rrd") if label.startswith("with ") else None
            start = time.perf_counter()
            runner.execute(scenario, recorder=recorder)
            timings.setdefault(label.strip(), []).append(time.perf_counter() - start)
        size = (Path(tmp) / "r.rrd").stat().st_size
    bare, rec = min(timings["without recording"]), min(timings["with recording"])
    print(f"paper_2014, {args.duration:g} s simulated, best of 2 (interleaved)")
    print(f"without recording: {bare:.2f} s wall; with recording: {rec:.2f} s wall; "
          f"ratio {rec / bare:.3f} (+{100 * (rec / bare - 1):.1f} %); recording.rrd {size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
