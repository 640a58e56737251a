"""Cost of a physics step: the bare fleet model against the same model with the eq. (2) hydrodynamics callback.

Prints microseconds per mj_step for the bare model, the native (compiled) callback and the numpy callback, and the
ratios to bare, measured in one run on this machine, for N = 8, 64 and 256.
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

from harness.truth import physics  # noqa: E402
from harness.scenarios.scenario import parse  # noqa: E402


def lattice(n: int, spacing: float = 2.5) -> list[list[float]]:
    side = int(np.ceil(np.sqrt(n)))
    return [[spacing * (i % side), spacing * (i // side), 0.0] for i in range(n)]


ROUNDS = 5


def per_step_us(sim: physics.Simulation, steps: int, hydro: bool) -> float:
    """One timed stretch of ``steps`` steps from the initial keyframe, in microseconds per step."""
    m, d = sim.model, sim.data
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "initial"))
    d.ctrl[:] = np.tile([2.0, 0.3, 0.2], sim.n)
    start = time.perf_counter()
    if hydro:
        sim.step(steps)
    else:
        mujoco.mj_step(m, d, nstep=steps)  # no callback installed outside sim.step
    return (time.perf_counter() - start) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--integrator", default="RK4")
    ap.add_argument("--timestep", type=float, default=0.001)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"MuJoCo {mujoco.__version__}, numpy {np.__version__}")
    print(f"integrator {args.integrator}, timestep {args.timestep} s, contacts on, {args.steps} steps; bare, native "
          f"and numpy timed in turn, {ROUNDS} rounds, best of each (the machine is shared)")
    print(f"{'N':>5} {'bare us/step':>13} {'native us/step':>15} {'numpy us/step':>14} {'native/bare':>12} {'numpy/bare':>11}")
    for n in (8, 64, 256):
        sims = {}
        for backend in ("native", "numpy"):
            doc = {
                "duration": 1.0,
                "physics": {"timestep": args.timestep, "integrator": args.integrator, "hydrodynamics": backend},
                "fleet": {"initial_eta": lattice(n)},
                "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [2.0, 0.3, 0.2]}]}},
            }
            sims[backend] = physics.Simulation(parse(doc))
            assert sims[backend].hydrodynamics_backend == backend, f"{backend} path unavailable"
        steps = args.steps if n <= 64 else max(100, args.steps // 4)
        row = dict.fromkeys(("bare", "native", "numpy"), float("inf"))
        for _ in range(ROUNDS):  # interleaved, so that a slow spell of the machine hits all three alike
            row["bare"] = min(row["bare"], per_step_us(sims["native"], steps, hydro=False))
            row["native"] = min(row["native"], per_step_us(sims["native"], steps, hydro=True))
            row["numpy"] = min(row["numpy"], per_step_us(sims["numpy"], steps, hydro=True))
        for sim in sims.values():
            sim.close()
        print(f"{n:>5} {row['bare']:>13.1f} {row['native']:>15.1f} {row['numpy']:>14.1f} "
              f"{row['native'] / row['bare']:>12.2f} {row['numpy'] / row['bare']:>11.2f}")

    print("\nthe motors' site transmissions (physics.actuation = \"actuators\", the default) against tau applied in the "
          "callback (\"callback\"), native hydrodynamics, same integrator and timestep:")
    print(f"{'N':>5} {'actuators us/step':>18} {'callback us/step':>17} {'actuators/callback':>19}")
    for n in (8, 64):
        sims = {}
        for actuation in ("actuators", "callback"):
            doc = {"duration": 1.0,
                   "physics": {"timestep": args.timestep, "integrator": args.integrator, "actuation": actuation},
                   "fleet": {"initial_eta": lattice(n)},
                   "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [2.0, 0.3, 0.2]}]}}}
            sims[actuation] = physics.Simulation(parse(doc))
        row = dict.fromkeys(sims, float("inf"))
        for _ in range(ROUNDS):
            for actuation, sim in sims.items():  # from the initial keyframe each time, as above
                m, d = sim.model, sim.data
                mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "initial"))
                sim.apply(np.tile([2.0, 0.3, 0.2], (n, 1)))
                start = time.perf_counter()
                sim.step(args.steps)
                row[actuation] = min(row[actuation], (time.perf_counter() - start) / args.steps * 1e6)
        for sim in sims.values():
            sim.close()
        print(f"{n:>5} {row['actuators']:>18.1f} {row['callback']:>17.1f} {row['actuators'] / row['callback']:>19.2f}")


if __name__ == "__main__":
    main()
