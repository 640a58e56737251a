"""Controller cost per control step for N = 8, 64, 512 and 2048 vessels, measured in one run.

A square lattice (spacing 2 m, so every vessel has up to 8 links within R = 3 m and its 4 nearest within the danger
radius r = 2 m) around a stationary region. Prints microseconds per control step for building the observations
(the cell list's neighbour search, from 33 vessels on) and for the controller (eqs. (21)-(35)) as the factory makes it, one controller per vessel
(the per-vessel interface, ``harness.loop.controller.PerVessel``), and for the same law in its vectorised fleet form
(``controllers.region_tracking.RegionTracking``, one compiled call for every vessel, bit-identical), their ratio,
and the costs per vessel: flat per-vessel figures mean cost linear in N.
Usage: python benchmarks/controller.py [--repeat 20]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from controllers.region_tracking import make_law  # noqa: E402
from harness.loop.controller import context_for, make_controller  # noqa: E402
from harness.loop.neighbours import InformationStructure  # noqa: E402
from harness.scenarios.scenario import parse  # noqa: E402
from harness.scenarios.target import target_of  # noqa: E402


def lattice_scenario(n: int, spacing: float = 2.0):
    side = int(np.ceil(np.sqrt(n)))
    eta = [[spacing * (i % side), spacing * (i // side), 0.0] for i in range(n)]
    centre = spacing * (side - 1) / 2
    return parse({
        "duration": 1.0,
        "fleet": {"initial_eta": eta, "danger_radius": 2.0, "communication_radius": 3.0},
        "target": {"radius": spacing * side, "path": "stationary", "start": [centre, centre]},
        "controller": {"kind": "region_tracking"},
    })


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    print(f"{'N':>6} {'observe us':>11} {'per-vessel us':>14} {'fleet form us':>14} {'ratio':>6} "
          f"{'observe us/vessel':>18} {'per-vessel us/vessel':>21}")
    rng = np.random.default_rng(0)
    for n in (8, 64, 512, 2048):
        scenario = lattice_scenario(n)
        ctrl = make_controller(scenario).controller
        fleet = make_law(context_for(scenario), network=True, **scenario.controller.params)
        target = target_of(scenario)
        info = InformationStructure(scenario.fleet.initial_eta[:, :2], 3.0, 2.0)
        eta = scenario.fleet.initial_eta + rng.normal(0, 0.05, (n, 3))
        nu = rng.normal(0, 0.2, (n, 3))
        obs = info.observe(0.0, eta, nu, target.state(0.0))
        start = time.perf_counter()
        for k in range(args.repeat):
            obs = info.observe(0.01 * k, eta, nu, target.state(0.01 * k))
        t_obs = (time.perf_counter() - start) / args.repeat * 1e6
        times = []
        for c in (ctrl, fleet):
            c.reset(n, 0.01)
            c.act(obs)  # warm up
            start = time.perf_counter()
            for _ in range(args.repeat):
                c.act(obs)
            times.append((time.perf_counter() - start) / args.repeat * 1e6)
        t_ctrl, t_fleet = times
        print(f"{n:>6} {t_obs:>11.0f} {t_ctrl:>14.0f} {t_fleet:>14.0f} {t_ctrl / t_fleet:>6.1f} {t_obs / n:>18.2f} "
              f"{t_ctrl / n:>21.2f}")


if __name__ == "__main__":
    main()
