"""Open-loop manoeuvring input: body-frame tau, or thruster commands, as piecewise-constant segments, the same for
every vessel."""

from __future__ import annotations

import bisect
from typing import Sequence

import numpy as np

from controllers.base import NativeStep, Observations, Parameter, declare


class OpenLoop:
    """tau(t) = tau of the last segment whose ``start`` is <= t; zero before the first segment.

    ``segments`` is a sequence of ``(start (s), tau = [X (N), Y (N), N (N m)])`` with increasing starts. The harness
    calls :meth:`act` once per control period, so a segment takes effect at the first control step at or after its
    start. Segments of five values are thruster commands [n1, n2, n3 (rev/s), delta1, delta2 (rad)] instead: the
    controller then declares ``commands = "actuators"`` (see :mod:`controllers.base`).
    """

    def __init__(self, segments: Sequence[tuple[float, Sequence[float]]]):
        self._starts = np.array([float(s) for s, _ in segments])
        width = len(segments[0][1]) if len(segments) else 3
        if width not in (3, 5) or any(len(values) != width for _, values in segments):
            raise ValueError("every segment gives tau (3 values), or every segment gives thruster commands (5 values)")
        self.commands = "actuators" if width == 5 else "tau"
        self._taus = np.array([np.asarray(tau, dtype=float) for _, tau in segments]).reshape(len(segments), width)
        if np.any(np.diff(self._starts) <= 0):
            raise ValueError("segment starts must increase")
        self._start_list = self._starts.tolist()
        self._n = 0

    def reset(self, n_vessels: int, control_period: float) -> None:
        self._n = n_vessels

    def tau_at(self, t: float) -> np.ndarray:
        k = bisect.bisect_right(self._start_list, t + 1e-9) - 1  # 1e-9 s: starts on the control grid
        return self._taus[k] if k >= 0 else np.zeros(self._taus.shape[1])

    def act(self, observations: Observations) -> np.ndarray:
        tau = np.empty((observations.n, self._taus.shape[1]))
        tau[:] = self.tau_at(observations.t)
        return tau

    def native(self) -> NativeStep | None:
        """The compiled step for the harness's native loop (:class:`controllers.base.NativeStep`, a fleet
        controller's: one call for every vessel): :func:`controllers.open_loop_kernel.step`, the same segments. None
        for thruster commands (the native loop takes tau)."""
        if self.commands != "tau":
            return None
        from controllers.open_loop_kernel import step

        return NativeStep(step, (self._starts.copy(), np.ascontiguousarray(self._taus, dtype=float)), _stateless)


def _stateless(args) -> None:
    """Nothing to take back: the input has no state."""


@declare(Parameter("segments", "segments", unit="s; N, N, N m; rev/s, rad",
                   doc="list of { start, tau = [X, Y, N] }, starts increasing; tau is 0 before the first. With "
                       "fleet.actuators = \"thrusters\", { start, command = [n1, n2, n3, delta1, delta2] } instead "
                       "drives the actuators directly (0 before the first)"),
         closes_loop=False)
def open_loop(context, *, segments) -> OpenLoop:
    """Factory of kind ``open_loop`` (see :mod:`harness.scenarios.registry`): the same segments for every vessel."""
    return OpenLoop(segments)
