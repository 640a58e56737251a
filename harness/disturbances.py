"""Environmental disturbance models d_i(t) of eq. (2): earth-frame force [Fx (N), Fy (N), Mz (N m)] per vessel.

The hydrodynamics callback evaluates ``force(t)`` at every integrator stage, so every model is a function of time
that is continuous within a physics step (RK4 sees a well-defined right-hand side).

* ``none``: d = 0.
* ``constant``: d_i = force_i.
* ``sinusoidal``: d_i(t) = mean_i + sum_k amplitude_k sin(omega_k t + phase_k).
* ``gauss_markov``: first-order Gauss-Markov, b_dot = -(b - mean)/T + w, independent per vessel and axis, with
  stationary standard deviation ``sigma``. It is sampled exactly every ``period`` seconds,
  b_{k+1} = mean + phi (b_k - mean) + sigma sqrt(1 - phi^2) w_k with phi = exp(-period / T), w_k ~ N(0, 1), starting at
  b_0 = mean, and linearly interpolated between samples. The samples come from numpy's PCG64 seeded with the
  scenario seed, so the same seed gives the same disturbance, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def per_vessel(value, n: int) -> np.ndarray:
    """A 3-vector (the same for every vessel) or an (n, 3) array, as an (n, 3) float array."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == (3,):
        return np.tile(arr, (n, 1))
    if arr.shape == (n, 3):
        return arr.copy()
    raise ValueError(f"expected 3 numbers or {n} rows of 3, got shape {arr.shape}")


class NoDisturbance:
    def force(self, t: float) -> None:
        return None


@dataclass
class ConstantDisturbance:
    value: np.ndarray  # (N, 3)

    def force(self, t: float) -> np.ndarray:
        return self.value


@dataclass
class SinusoidalDisturbance:
    mean: np.ndarray  # (N, 3)
    amplitude: np.ndarray  # (K, N, 3)
    omega: np.ndarray  # (K,) rad/s
    phase: np.ndarray  # (K, N, 3) rad

    def force(self, t: float) -> np.ndarray:
        return self.mean + np.einsum("knj,knj->nj", self.amplitude, np.sin(self.omega[:, None, None] * t + self.phase))


class GaussMarkovDisturbance:
    """First-order Gauss-Markov process per vessel and axis (see the module docstring)."""

    def __init__(self, mean, sigma, time_constant: float, period: float, duration: float, seed: int, n: int):
        self.mean = per_vessel(mean, n)
        self.sigma = per_vessel(sigma, n)
        self.period = float(period)
        self.time_constant = float(time_constant)
        n_samples = int(math.ceil(duration / period + 1e-9)) + 2
        phi = math.exp(-period / time_constant)
        noise = np.random.Generator(np.random.PCG64(seed)).standard_normal((n_samples - 1, n, 3))
        gain = self.sigma * math.sqrt(1.0 - phi * phi)
        samples = np.empty((n_samples, n, 3))
        samples[0] = self.mean
        for k in range(n_samples - 1):
            samples[k + 1] = self.mean + phi * (samples[k] - self.mean) + gain * noise[k]
        self.samples = samples

    def force(self, t: float) -> np.ndarray:
        x = t / self.period
        k = min(max(int(math.floor(x)), 0), len(self.samples) - 2)
        frac = x - k
        return self.samples[k] + frac * (self.samples[k + 1] - self.samples[k])


def make_disturbance(kind: str, params: dict, *, n: int, seed: int, duration: float):
    """The disturbance model of a validated ``[disturbance]`` table (see :mod:`harness.scenario`)."""
    if kind == "none":
        return NoDisturbance()
    if kind == "constant":
        return ConstantDisturbance(per_vessel(params["force"], n))
    if kind == "sinusoidal":
        comps = params["components"]
        return SinusoidalDisturbance(
            mean=per_vessel(params["mean"], n),
            amplitude=np.array([per_vessel(c["amplitude"], n) for c in comps]).reshape(len(comps), n, 3),
            omega=np.array([c["omega"] for c in comps], dtype=float),
            phase=np.array([per_vessel(c["phase"], n) for c in comps]).reshape(len(comps), n, 3),
        )
    if kind == "gauss_markov":
        return GaussMarkovDisturbance(
            params["mean"], params["sigma"], params["time_constant"], params["period"], duration, seed, n
        )
    raise ValueError(f"unknown disturbance kind {kind!r}")
