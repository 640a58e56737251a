"""The interface between the harness and a controller under test.

A controller never sees the simulator. Every control period the harness hands it one :class:`Observation` per
vessel, holding only what that vessel may know, and takes back body-frame forces tau_i = [X (N), Y (N), N (N m)]
(eq. (2) of Sun & Ge, 2014). This package imports neither ``mujoco`` nor the harness.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np


@dataclass(frozen=True)
class Observation:
    """What vessel ``vessel`` knows at time ``t``: its own pose and velocity.

    eta = [x (m), y (m), psi (rad)] in the earth frame (eq. (1)); nu = [u (m/s), v (m/s), r (rad/s)] in the body frame.
    """

    vessel: int
    t: float
    eta: np.ndarray
    nu: np.ndarray


class Controller(Protocol):
    """What the harness calls. ``act`` returns an (N, 3) array, row i the tau of vessel i."""

    def reset(self, n_vessels: int, control_period: float) -> None: ...

    def act(self, observations: Sequence[Observation]) -> np.ndarray: ...
