"""An example optimiser for ``cybership-harness falsify --optimizer sweep``: the ask/tell interface, nothing more.

It proposes, four at a time, the points of a grid that grows finer: a grid of 3, 5, 9, ... levels per axis, each
level's points not asked before, the farthest from the box's centre (in the max-norm) first. It ignores the objective
(``tell`` only counts); a real optimiser would use it. Registered in this package's pyproject.toml under the
entry-point group ``cybership_harness.optimizers``.
"""

from __future__ import annotations

import itertools

import numpy as np


class Sweep:
    def __init__(self, dims: int, seed: int, budget: int):
        self.dims, self.levels, self.seen, self.told = dims, 3, set(), 0
        self.queue: list[tuple] = []

    def _refill(self) -> None:
        while not self.queue:  # bounded: each level adds points not seen before
            grid = np.linspace(0.0, 1.0, self.levels)
            points = sorted(itertools.product(grid, repeat=self.dims),
                            key=lambda p: -max(abs(x - 0.5) for x in p))  # the box's edges first
            self.queue = [p for p in points if p not in self.seen]
            self.levels = 2 * self.levels - 1

    def ask(self):
        self._refill()
        batch, self.queue = self.queue[:4], self.queue[4:]
        self.seen.update(batch)
        return [np.array(p) for p in batch]

    def tell(self, points, values):
        self.told += len(values)

    def settings(self) -> dict:
        return {"grid": "3, 5, 9, ... levels per axis, the box's edges first", "generation": 4}


def make(dims: int, *, seed: int, budget: int) -> Sweep:
    """The factory falsify calls: the search's free dimensions, its seed and its budget."""
    return Sweep(dims, seed, budget)
