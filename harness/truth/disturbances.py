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

The ocean current (``[current]``, :func:`make_current`): ``constant``, or ``gauss_markov`` (speed and direction as
Gauss-Markov processes, :class:`GaussMarkovCurrent`), each with ``velocity(t)`` and ``acceleration(t)``, earth
frame; the hydrodynamics callback takes the velocity relative to the water (:mod:`harness.truth.hydrodynamics`).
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


def gauss_markov_samples(mean: np.ndarray, sigma: np.ndarray, time_constant: float, period: float, duration: float,
                         generator: np.random.Generator) -> np.ndarray:
    """Exact samples every ``period`` s of b_dot = -(b - mean)/T + w with stationary standard deviation ``sigma``,
    from b_0 = mean, over ``duration`` s and two more: (S, *mean.shape). The one sampler of the disturbance and of
    the ocean current."""
    n_samples = int(math.ceil(duration / period + 1e-9)) + 2
    phi = math.exp(-period / time_constant)
    noise = generator.standard_normal((n_samples - 1, *np.shape(mean)))
    gain = sigma * math.sqrt(1.0 - phi * phi)
    samples = np.empty((n_samples, *np.shape(mean)))
    samples[0] = mean
    for k in range(n_samples - 1):
        samples[k + 1] = mean + phi * (samples[k] - mean) + gain * noise[k]
    return samples


class GaussMarkovDisturbance:
    """First-order Gauss-Markov process per vessel and axis (see the module docstring)."""

    def __init__(self, mean, sigma, time_constant: float, period: float, duration: float, seed: int, n: int):
        self.mean = per_vessel(mean, n)
        self.sigma = per_vessel(sigma, n)
        self.period = float(period)
        self.time_constant = float(time_constant)
        self.samples = gauss_markov_samples(self.mean, self.sigma, self.time_constant, self.period, duration,
                                            np.random.Generator(np.random.PCG64(seed)))

    def force(self, t: float) -> np.ndarray:
        x = t / self.period
        k = min(max(int(math.floor(x)), 0), len(self.samples) - 2)
        frac = x - k
        return self.samples[k] + frac * (self.samples[k + 1] - self.samples[k])


def make_disturbance(kind: str, params: dict, *, n: int, seed: int, duration: float):
    """The disturbance model of a validated ``[disturbance]`` table (see :mod:`harness.scenarios.scenario`)."""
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


# --- the ocean current ([current]), earth frame, the same for every vessel ----------------------------------------


@dataclass
class ConstantCurrent:
    """V_c [V_x, V_y] (m/s), earth frame."""

    value: np.ndarray  # (2,)

    def velocity(self, t: float) -> np.ndarray:
        return self.value

    def acceleration(self, t: float) -> np.ndarray:
        return np.zeros(2)


class GaussMarkovCurrent:
    """Speed and direction as first-order Gauss-Markov processes (as uuv_simulator drives its currents), sampled
    exactly every ``period`` s by :func:`gauss_markov_samples` from PCG64 seeded with [seed, 1] (independent of a
    Gauss-Markov disturbance's). The velocity V_c = V [cos beta, sin beta] is formed at the samples and interpolated
    between them by a cubic Hermite spline with Catmull-Rom tangents, so that V_c and its acceleration are both
    continuous: the force M_A R^T V_c_dot it adds has no jumps, which a Runge-Kutta stage at a sample time would
    otherwise straddle (with linear interpolation the acceleration jumps, and RK4's error grows to O(h) per sample)."""

    def __init__(self, speed: float, direction: float, speed_sigma: float, direction_sigma: float,
                 time_constant: float, period: float, duration: float, seed: int):
        self.period = float(period)
        generator = np.random.Generator(np.random.PCG64([seed, 1]))
        polar = gauss_markov_samples(np.array([speed, direction], float), np.array([speed_sigma, direction_sigma]),
                                     time_constant, period, duration, generator)
        speeds = np.maximum(polar[:, 0], 0.0)  # a speed, not a velocity: held at 0 (with speed_sigma near speed, the
        #                                        statistics are those of this clamped process)
        self.samples = np.stack([speeds * np.cos(polar[:, 1]), speeds * np.sin(polar[:, 1])], axis=1)  # (S, 2)
        tangents = np.empty_like(self.samples)  # per interval: (V_k+1 - V_k-1) / 2, one-sided at the ends
        tangents[1:-1] = 0.5 * (self.samples[2:] - self.samples[:-2])
        tangents[0] = self.samples[1] - self.samples[0]
        tangents[-1] = self.samples[-1] - self.samples[-2]
        self.tangents = tangents

    def _at(self, t: float):
        """The interval and the place in it (0..1), held at the ends: beyond the samples the current stays."""
        x = min(max(t / self.period, 0.0), len(self.samples) - 1.0)
        k = min(int(math.floor(x)), len(self.samples) - 2)
        return k, x - k

    def velocity(self, t: float) -> np.ndarray:
        k, s = self._at(t)
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        p, m = self.samples, self.tangents
        return h00 * p[k] + h10 * m[k] + h01 * p[k + 1] + h11 * m[k + 1]

    def acceleration(self, t: float) -> np.ndarray:
        k, s = self._at(t)
        d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        p, m = self.samples, self.tangents
        return (d00 * p[k] + d10 * m[k] + d01 * p[k + 1] + d11 * m[k + 1]) / self.period


def make_current(kind: str, params: dict, *, seed: int, duration: float):
    """The current of a validated ``[current]`` table, or None in still water."""
    if kind == "none":
        return None
    direction, speed = params["direction"], params["speed"]
    if kind == "constant":
        return ConstantCurrent(np.array([speed * math.cos(direction), speed * math.sin(direction)]))
    if kind == "gauss_markov":
        return GaussMarkovCurrent(speed, direction, params["speed_sigma"], params["direction_sigma"],
                                  params["time_constant"], params["period"], duration, seed)
    raise ValueError(f"unknown current kind {kind!r}")
