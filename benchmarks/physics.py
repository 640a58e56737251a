"""Cost of a physics step: the bare fleet model against the same model with the eq. (2) hydrodynamics callback.

Prints microseconds per mj_step and their ratio, measured in one run on this machine, for N = 8 and N = 64.
Usage: python benchmarks/physics.py [--steps 2000] [--integrator RK4]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from harness import runner  # noqa: E402
from harness.scenario import parse  # noqa: E402


def lattice(n: int, spacing: float = 2.5) -> list[list[float]]:
    side = int(np.ceil(np.sqrt(n)))
    return [[spacing * (i % side), spacing * (i // side), 0.0] for i in range(n)]


def per_step_us(sim: runner.Simulation, steps: int, hydro: bool) -> float:
    m, d = sim.model, sim.data
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "initial")
    best = float("inf")
    for _ in range(3):  # best of three: the machine is shared
        mujoco.mj_resetDataKeyframe(m, d, key)
        d.ctrl[:] = np.tile([2.0, 0.3, 0.2], sim.n)
        start = time.perf_counter()
        if hydro:
            sim.step(steps)
        else:
            mujoco.mj_step(m, d, nstep=steps)  # no callback installed outside sim.step
        best = min(best, (time.perf_counter() - start) / steps * 1e6)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--integrator", default="RK4")
    ap.add_argument("--timestep", type=float, default=0.001)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"MuJoCo {mujoco.__version__}, numpy {np.__version__}")
    print(f"integrator {args.integrator}, timestep {args.timestep} s, contacts on, {args.steps} steps, best of 3")
    print(f"{'N':>5} {'bare us/step':>13} {'hydro us/step':>14} {'ratio':>7}")
    for n in (8, 64):
        doc = {
            "duration": 1.0,
            "physics": {"timestep": args.timestep, "integrator": args.integrator},
            "fleet": {"initial_eta": lattice(n)},
            "controller": {"kind": "open_loop", "segments": [{"start": 0.0, "tau": [2.0, 0.3, 0.2]}]},
        }
        sim = runner.Simulation(parse(doc))
        bare = per_step_us(sim, args.steps, hydro=False)
        hydro = per_step_us(sim, args.steps, hydro=True)
        print(f"{n:>5} {bare:>13.1f} {hydro:>14.1f} {hydro / bare:>7.2f}")
        sim.close()


if __name__ == "__main__":
    main()
