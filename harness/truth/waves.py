"""Waves at model scale: a seeded sea state of the truth model, given at full scale.

**The sea state.** ``[waves] significant_height`` Hs and ``peak_period`` Tp are full-scale values; the model sees
them Froude-scaled by ``scale`` (CyberShip II is a 1:70 model of a supply vessel): Hs_m = Hs / scale,
Tp_m = Tp / sqrt(scale) (:func:`froude_scale`). Its spectrum is JONSWAP in the DNV-RP-C205 form (:func:`jonswap`),
S(w) = (1 - 0.287 ln gamma) 5/16 Hs^2 w_p^4 w^-5 exp(-5/4 (w_p / w)^4) gamma^exp(-(w - w_p)^2 / (2 s^2 w_p^2)),
s = 0.07 below the peak w_p = 2 pi / Tp and 0.09 above, as Fossen's MSS toolbox has it (``waveSpectrum``, type 7).

**The wave elevation a vessel feels, y(t)** (m): Fossen's linear wave response approximation (Handbook of Marine
Craft Hydrodynamics and Motion Control, 2021, Section 10.2.1; MSS ``exLinspec``), the output of
h(s) = K_w s / (s^2 + 2 lambda w_p s + w_p^2) driven by white noise, with lambda fitted to the JONSWAP spectrum's
shape by nonlinear least squares (scipy's ``least_squares``, on Fossen's Pyy(w) = 4 (lambda w_p sigma)^2 w^2 /
((w_p^2 - w^2)^2 + 4 (lambda w_p w)^2), sigma^2 = max S) and K_w set so that the variance of y is the spectrum's
m0 = Hs_m^2 / 16 (:class:`SeaState`). It is sampled exactly (the discrete-time equivalent, Van Loan's method, with
scipy's ``expm``) every ``period`` s (10 ms by default, whatever the physics timestep, so that a finer timestep sees
the same sea) from the stationary distribution, independently for each vessel (the fleet spans several
wavelengths: 0.56 m at a full-scale Tp of 5 s, 1.8 m at 9 s), from PCG64([seed, 3]), and linearly interpolated
between samples.

**The loads.** With chi = beta - psi the angle of the waves' direction of travel beta (earth frame) from the bow:

* first order, body frame: tau_1 = [K_X G cos(chi), K_Y G sin(chi), K_N sin(2 chi)] y(t), the gains ``gain``
  (N/m, N/m, N m/m); by default K_X = K_Y = m w_p^2 (the Froude-Krylov force of a long wave on the displaced
  volume, rho g k_p V with k_p = w_p^2 / g and rho V = m) and K_N = 0 (no yaw moment is estimated). G(chi) =
  sinc(k_p L cos(chi) / 2) sinc(k_p B sin(chi) / 2), sinc(x) = sin(x) / x, is the Froude-Krylov pressure of a
  wave of the peak wave number averaged over the waterplane of a box L x B: a hull longer than the waves feels
  little of them (k_p L / 2 = 7 at a model-scale Tp of 0.6 s in following seas: G = 0.10);
* second order, a slowly varying mean drift along beta (earth frame): F_d = 1/2 rho g C L_p(chi) A(t)^2, with
  A(t)^2 = y^2 + (y_dot / w_p)^2 the squared envelope of the narrow-band y (Newman's approximation of the slowly
  varying drift by the wave groups; w_p z, z the integral of y, stands for y_dot / w_p, which white noise does not
  define), L_p = L |sin chi| + B |cos chi| the hull's width across the waves, and C
  (``drift_coefficient``) Longuet-Higgins' reflection coefficient squared (1: a wall, which reflects all of a short
  wave). Its mean is 1/2 rho g C L_p 2 m0.

Not modelled: the encounter frequency (each vessel's realisation is taken at a fixed point: a vessel at 0.3 m/s
against a phase speed of 0.93 m/s at Tp_m = 0.6 s would meet the waves +-30 % faster or slower in head or following
seas), the waves' direction spreading, their phase across the fleet (each vessel has its own realisation),
wave-frequency motion of the hull in heave, roll and pitch (the body is planar), the waves' effect on the
propellers and rudders, radiation and diffraction beyond the gains, and the coupling of the drift with the current.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G = 9.81  # m/s^2
RHO = 1000.0  # kg/m^3, as the thrusters' table (fresh water of the model basin)


def froude_scale(significant_height: float, peak_period: float, scale: float) -> tuple[float, float]:
    """(Hs, Tp) at model scale of a full-scale sea state: lengths / scale, times / sqrt(scale)."""
    return significant_height / scale, peak_period / math.sqrt(scale)


def jonswap(omega, significant_height: float, peak_period: float, gamma: float = 3.3) -> np.ndarray:
    """S(omega) (m^2 s) of the JONSWAP spectrum, DNV-RP-C205 form (see the module docstring)."""
    w = np.asarray(omega, dtype=float)
    wp = 2.0 * math.pi / peak_period
    s = np.where(w < wp, 0.07, 0.09)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        base = 5.0 / 16.0 * significant_height**2 * wp**4 * w**-5.0 * np.exp(-1.25 * (wp / w) ** 4)
        peak = gamma ** np.exp(-((w - wp) ** 2) / (2.0 * s**2 * wp**2))
    return np.where(w > 0.0, (1.0 - 0.287 * math.log(gamma)) * base * peak, 0.0)


def linear_psd(omega, lam: float, wp: float, sigma: float) -> np.ndarray:
    """Fossen's Pyy(w) = 4 (lambda w_p sigma)^2 w^2 / ((w_p^2 - w^2)^2 + 4 (lambda w_p w)^2)."""
    w = np.asarray(omega, dtype=float)
    return 4.0 * (lam * wp * sigma) ** 2 * w**2 / ((wp**2 - w**2) ** 2 + 4.0 * (lam * wp * w) ** 2)


def fit_damping(significant_height: float, peak_period: float, gamma: float = 3.3) -> float:
    """lambda of the linear approximation, fitted to the JONSWAP spectrum on (0, 3 w_p] by least squares."""
    from scipy.optimize import least_squares

    wp = 2.0 * math.pi / peak_period
    w = np.linspace(1e-3 * wp, 3.0 * wp, 600)
    S = jonswap(w, significant_height, peak_period, gamma)
    sigma = math.sqrt(S.max())
    fit = least_squares(lambda x: (linear_psd(w, x[0], wp, sigma) - S) / S.max(), x0=[0.1], bounds=([1e-3], [1.0]))
    return float(fit.x[0])


@dataclass(frozen=True)
class SeaState:
    """A sea state at model scale and the linear filter of its wave elevation (see the module docstring)."""

    significant_height: float  # m, model scale
    peak_period: float  # s, model scale
    gamma: float
    damping: float  # lambda, fitted

    @classmethod
    def full_scale(cls, significant_height: float, peak_period: float, scale: float, gamma: float = 3.3):
        hs, tp = froude_scale(significant_height, peak_period, scale)
        return cls(hs, tp, gamma, fit_damping(hs, tp, gamma))

    @property
    def peak_frequency(self) -> float:
        return 2.0 * math.pi / self.peak_period

    @property
    def variance(self) -> float:
        """m0 = Hs^2 / 16 (m^2): the variance the realisation is given."""
        return self.significant_height**2 / 16.0

    def system(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) of x_dot = A x + b w, y = x[1] (x = [z, y], z the integral of y) with w unit white noise: the
        controllable form of K_w s / (s^2 + 2 lambda w_p s + w_p^2), K_w giving var(y) = m0 (for this transfer
        function and unit-intensity noise, var(y) = K_w^2 / (4 lambda w_p))."""
        wp, lam = self.peak_frequency, self.damping
        gain = math.sqrt(self.variance * 4.0 * lam * wp)
        A = np.array([[0.0, 1.0], [-wp * wp, -2.0 * lam * wp]])
        return A, np.array([0.0, gain])

    def samples(self, period: float, count: int, size: int, generator: np.random.Generator) -> np.ndarray:
        """(count, size, 2): ``size`` independent realisations of [y, w_p z] every ``period`` s (z the integral of
        y, so w_p z is y's quadrature and y^2 + (w_p z)^2 its squared envelope, of mean 2 m0), exact (the
        discrete-time equivalent of :meth:`system`), started from the stationary distribution."""
        from scipy.linalg import cholesky, expm, solve_continuous_lyapunov

        A, b = self.system()
        n = len(b)
        block = np.zeros((2 * n, 2 * n))  # Van Loan: expm([[-A, b b^T], [0, A^T]] h)
        block[:n, :n], block[:n, n:], block[n:, n:] = -A, np.outer(b, b), A.T
        E = expm(block * period)
        Phi = E[n:, n:].T
        Q = Phi @ E[:n, n:]
        Q = 0.5 * (Q + Q.T)
        P = solve_continuous_lyapunov(A, -np.outer(b, b))  # the stationary covariance
        Lq = cholesky(Q + 1e-300 * np.eye(n), lower=True)
        x = generator.standard_normal((size, n)) @ cholesky(P, lower=True).T
        out = np.empty((count, size, 2))
        wp = self.peak_frequency
        noise = generator.standard_normal((count, size, n))
        for k in range(count):  # x = [z, y], y = z_dot: w_p z is y's quadrature (-Hilbert(y) for a narrow band)
            out[k, :, 0] = x[:, 1]
            out[k, :, 1] = wp * x[:, 0]
            x = x @ Phi.T + noise[k] @ Lq.T
        return out


class Waves:
    """The wave loads of one run (see the module docstring): ``loads(t, psi)`` in the earth frame, (N, 3), for the
    hydrodynamics callback, from samples of [y, w_p z] every ``period`` s, linearly interpolated."""

    def __init__(self, sea: SeaState, *, direction: float, gain, drift_coefficient: float, length: float,
                 beam: float, n: int, period: float, duration: float, seed: int):
        self.sea = sea
        self.wavenumber = sea.peak_frequency**2 / G  # k_p, deep water
        self.direction = float(direction)
        self.gain = np.asarray(gain, dtype=float)
        self.drift_gain = 0.5 * RHO * G * float(drift_coefficient)
        self.length, self.beam = float(length), float(beam)
        self.period = float(period)
        count = int(math.ceil(duration / period + 1e-9)) + 2
        self.samples = sea.samples(period, count, n, np.random.Generator(np.random.PCG64([seed, 3])))

    def elevation(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(y, A^2) (N,) at t: the wave elevation (m) and its squared envelope (m^2)."""
        x = min(max(t / self.period, 0.0), len(self.samples) - 1.0)
        k = min(int(math.floor(x)), len(self.samples) - 2)
        q = x - k
        s = self.samples[k] + q * (self.samples[k + 1] - self.samples[k])  # (N, 2)
        return s[:, 0], s[:, 0] ** 2 + s[:, 1] ** 2

    def loads(self, t: float, psi: np.ndarray) -> np.ndarray:
        """(N, 3): the earth-frame generalised force [Fx, Fy, Mz] of the waves on each vessel at heading psi."""
        y, a2 = self.elevation(t)
        chi = self.direction - psi
        c, s = np.cos(psi), np.sin(psi)
        half = 0.5 * self.wavenumber
        g = _sinc(half * self.length * np.cos(chi)) * _sinc(half * self.beam * np.sin(chi))
        X, Y = self.gain[0] * g * np.cos(chi) * y, self.gain[1] * g * np.sin(chi) * y
        N = self.gain[2] * np.sin(2 * chi) * y
        drift = self.drift_gain * (self.length * np.abs(np.sin(chi)) + self.beam * np.abs(np.cos(chi))) * a2
        out = np.empty((len(psi), 3))
        out[:, 0] = c * X - s * Y + drift * math.cos(self.direction)
        out[:, 1] = s * X + c * Y + drift * math.sin(self.direction)
        out[:, 2] = N
        return out


def _sinc(x):
    """sin(x) / x, 1 at 0."""
    return np.sinc(np.asarray(x) / np.pi)


def default_gain(sea: SeaState, mass: float) -> np.ndarray:
    """[K_X, K_Y, K_N] = [m w_p^2, m w_p^2, 0]: the long-wave Froude-Krylov estimate (see the module docstring)."""
    k = mass * sea.peak_frequency**2
    return np.array([k, k, 0.0])


def make_waves(kind: str, params: dict, *, vessel, n: int, duration: float, seed: int):
    """The waves of a validated ``[waves]`` table (None without waves). ``vessel`` is the truth model's
    :class:`harness.truth.params.VesselParameters` (its mass, length and beam)."""
    if kind == "none":
        return None
    if kind != "jonswap":
        raise ValueError(f"unknown waves kind {kind!r}")
    sea = SeaState.full_scale(params["significant_height"], params["peak_period"], params["scale"],
                              params["peak_enhancement"])
    gain = params.get("gain")
    return Waves(sea, direction=params["direction"], gain=default_gain(sea, vessel.m) if gain is None else gain,
                 drift_coefficient=params["drift_coefficient"], length=vessel.length, beam=vessel.beam, n=n,
                 period=params["period"], duration=duration, seed=seed)
