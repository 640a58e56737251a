"""How the default portfolio's settings were chosen: synthetic limit states (no physics, seconds), 20 seeds each,
the median simulations to falsify (a miss counted as the budget, 150) for uniform random search and for variants of
the portfolio (the corners tried, first or last in the first generation; the fraction of the budget explored before
the local searches; their sigma0).

The problems: a ball of radius 0.3 holding the box's centre and one off-centre (4-D), a face u0 > 0.85 (4-D) and
u2 > 0.9 (5-D), a band (the 'beam current': u0 > 0.7 and |u1 - 0.25| < 0.08, in 4-D and 5-D), and a small disc
(2-D, area 0.011). A corner-heavy start wins on the faces and loses on the interior. The portfolio's uniform points
are random's own stream, so its difference from random is what the corners and the local searches add or cost.
The suite on the physics is benchmarks/falsification.py.
Usage: python benchmarks/portfolio_design.py
"""

from __future__ import annotations

import numpy as np

from harness.campaigns import falsify
from harness.campaigns import optimizers as O

BUDGET, SEEDS = 150, 20


def ball(centre, radius):
    centre = np.asarray(centre, float)

    def value(u):
        return float(np.linalg.norm(u - centre) - radius)
    return value


def face(i, t):
    return lambda u: float(t - u[i])


def band(u):
    return float(max(0.7 - u[0], abs(u[1] - 0.25) - 0.08))


PROBLEMS = {"ball, centre, 4-D": (ball([0.6, 0.4, 0.55, 0.45], 0.3), 4),
            "ball, off-centre, 4-D": (ball([0.8, 0.3, 0.7, 0.6], 0.35), 4),
            "face, 4-D": (face(0, 0.85), 4), "face, 5-D": (face(2, 0.9), 5),
            "band, 4-D": (band, 4), "band, 5-D": (band, 5), "disc, 2-D": (ball([0.85, 0.8], 0.06), 2)}
# (corners, corners first, the fraction explored before local searches, their sigma0)
VARIANTS = [(4, True, 0.25, 0.2), (2, True, 0.25, 0.2), (4, False, 0.25, 0.2), (2, False, 0.25, 0.2),
            (2, False, 0.1, 0.2), (2, False, 0.5, 0.2), (2, False, 0.25, 0.1)]
KNOBS = ("CORNERS", "CORNERS_FIRST", "EXPLORE", "SIGMA")


def median(value, dims, optimizer) -> float:
    def evaluate(points, first, generation):
        return [falsify.Evaluation(first + k, generation, np.asarray(u), value(np.asarray(u)), value(np.asarray(u)) < 0)
                for k, u in enumerate(points)]
    sims = []
    for seed in range(SEEDS):
        done = falsify.search(evaluate, dims, budget=BUDGET, optimizer=optimizer, seed=seed)
        sims.append(next((e.index + 1 for e in done if e.falsified), BUDGET))
    return float(np.median(sims))


def main() -> None:
    print("| optimiser | " + " | ".join(PROBLEMS) + " |")
    print("|---|" + "---|" * len(PROBLEMS))
    print("| random | " + " | ".join(f"{median(v, d, 'random'):.0f}" for v, d in PROBLEMS.values()) + " |")
    defaults = tuple(getattr(O.Portfolio, k) for k in KNOBS)
    for variant in VARIANTS:
        for k, v in zip(KNOBS, variant):
            setattr(O.Portfolio, k, v)
        corners, first, explore, sigma = variant
        mark = " (the default)" if variant == defaults else ""
        print(f"| portfolio: {corners} corners {'first' if first else 'last'}, local after {explore:g} of the "
              f"budget, sigma0 {sigma}{mark} | "
              + " | ".join(f"{median(v, d, 'portfolio'):.0f}" for v, d in PROBLEMS.values()) + " |", flush=True)
    for k, v in zip(KNOBS, defaults):
        setattr(O.Portfolio, k, v)


if __name__ == "__main__":
    main()
