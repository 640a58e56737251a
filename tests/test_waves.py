"""Waves (harness/truth/waves.py): the Froude scaling and the JONSWAP spectrum by hand and by quadrature, the linear
approximation's realisation against its own spectrum (scipy's Welch estimate), the loads by hand, and a free vessel
in waves against scipy's DOP853 of eq. (2) with the loads written out again."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.signal import welch

from harness.truth import waves
from harness.truth.params import CYBERSHIP2 as P


def test_froude_scaling_and_the_spectrum():
    hs, tp = waves.froude_scale(3.0, 9.0, 70.0)
    assert hs == pytest.approx(3.0 / 70.0, rel=1e-15) and tp == pytest.approx(9.0 / math.sqrt(70.0), rel=1e-15)
    wp = 2 * math.pi / tp
    m0 = quad(lambda w: float(waves.jonswap(w, hs, tp)), 1e-3 * wp, 40 * wp, limit=400, points=[wp])[0]
    assert m0 == pytest.approx(hs**2 / 16, rel=0.01)  # the DNV form's (1 - 0.287 ln gamma) is an approximation
    w = np.linspace(0.5 * wp, 2 * wp, 3001)
    assert w[np.argmax(waves.jonswap(w, hs, tp))] == pytest.approx(wp, rel=1e-3)
    # gamma = 1 is the Pierson-Moskowitz shape: 5/16 Hs^2 w_p^4 w^-5 exp(-5/4 (w_p/w)^4), by hand at w = 2 w_p
    assert waves.jonswap(2 * wp, hs, tp, 1.0) == pytest.approx(5 / 16 * hs**2 * wp**4 / (2 * wp) ** 5
                                                               * math.exp(-1.25 / 16), rel=1e-12)


def test_the_fitted_damping_is_a_least_squares_optimum():
    hs, tp = waves.froude_scale(3.0, 9.0, 70.0)
    lam = waves.fit_damping(hs, tp)
    assert 0.05 < lam < 0.2  # Fossen's fits of JONSWAP (gamma = 3.3) give about 0.1
    wp = 2 * math.pi / tp
    w = np.linspace(1e-3 * wp, 3 * wp, 600)
    S = waves.jonswap(w, hs, tp)
    sigma = math.sqrt(S.max())

    def cost(x):
        return float(np.sum((waves.linear_psd(w, x, wp, sigma) - S) ** 2))

    assert cost(lam) < min(cost(0.9 * lam), cost(1.1 * lam))


def test_the_realisation_has_the_sea_states_variance_and_the_filters_spectrum():
    sea = waves.SeaState.full_scale(3.0, 9.0, 70.0)
    h = 0.01
    x = sea.samples(h, 200_000, 8, np.random.Generator(np.random.PCG64(7)))  # 2000 s, 8 vessels
    y = x[:, :, 0]
    # correlation time ~ 1 / (lambda w_p) = 1.7 s: the variance is estimated to about 2 % (1 sigma)
    assert y.var() == pytest.approx(sea.variance, rel=0.06)
    assert np.mean(x[:, :, 0] ** 2 + x[:, :, 1] ** 2) == pytest.approx(2 * sea.variance, rel=0.06)  # E[A^2] = 2 m0
    assert abs(np.corrcoef(y[:, 0], y[:, 1])[0, 1]) < 0.05  # independent per vessel
    f, pxx = welch(y, fs=1 / h, nperseg=8192, axis=0)
    omega = 2 * np.pi * f
    one_sided = pxx.mean(axis=1) / (2 * np.pi)  # per rad/s
    A, b = sea.system()
    wp = sea.peak_frequency
    analytic = b[1] ** 2 * omega**2 / ((wp**2 - omega**2) ** 2 + (2 * sea.damping * wp * omega) ** 2) / np.pi
    band = (omega > 0.7 * wp) & (omega < 1.4 * wp)
    # about 390 averaged periodograms: 5 % a bin (1 sigma); the power in the band to 2 %
    np.testing.assert_allclose(one_sided[band], analytic[band], rtol=0.3)
    assert one_sided[band].sum() == pytest.approx(analytic[band].sum(), rel=0.06)
    # and the same seed gives the same sea
    again = sea.samples(h, 1000, 8, np.random.Generator(np.random.PCG64(7)))
    np.testing.assert_array_equal(again, x[:1000])


def _waves(direction=0.7, gain=(100.0, 200.0, 30.0), drift=0.8):
    sea = waves.SeaState.full_scale(3.0, 9.0, 70.0)
    return waves.Waves(sea, direction=direction, gain=gain, drift_coefficient=drift, length=P.length, beam=P.beam,
                       n=2, period=0.01, duration=5.0, seed=4)


def test_the_loads_by_hand():
    w = _waves()
    t, psi = 1.234, np.array([0.3, -2.0])
    j, q = 123, 0.4  # t / period = 123.4
    s = w.samples[j] + q * (w.samples[j + 1] - w.samples[j])
    got = w.loads(t, psi)
    for i in range(2):
        y, yq = s[i]
        chi = 0.7 - psi[i]
        k = (2 * math.pi / (9.0 / math.sqrt(70.0))) ** 2 / 9.81  # deep water: w^2 = g k
        a, b = k * P.length * math.cos(chi) / 2, k * P.beam * math.sin(chi) / 2
        g = math.sin(a) / a * math.sin(b) / b
        body = np.array([100 * g * math.cos(chi) * y, 200 * g * math.sin(chi) * y])
        c, sn = math.cos(psi[i]), math.sin(psi[i])
        drift = 0.5 * 1000 * 9.81 * 0.8 * (P.length * abs(math.sin(chi)) + P.beam * abs(math.cos(chi))) * (y * y + yq * yq)
        expected = [c * body[0] - sn * body[1] + drift * math.cos(0.7), sn * body[0] + c * body[1] + drift * math.sin(0.7),
                    30 * math.sin(2 * chi) * y]
        np.testing.assert_allclose(got[i], expected, rtol=1e-12, atol=1e-15)


def _scenario(hydrodynamics="native", duration=10.0, seed=0):
    from harness.scenarios.scenario import parse

    return parse({"duration": duration, "seed": seed,
                  "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.1,
                              "hydrodynamics": hydrodynamics},
                  "fleet": {"initial_eta": [[0.0, 0.0, 0.4]], "initial_nu": [[0.2, 0.0, 0.0]]},
                  "waves": {"kind": "jonswap", "significant_height": 2.0, "peak_period": 8.0, "direction": 1.2,
                            "gain": [300.0, 500.0, 40.0]},
                  "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.5, 0.0, 0.0]}]}}})


def test_a_free_vessel_in_waves_agrees_with_an_independent_integration():
    """MuJoCo (RK4, 10 ms, compiled callback) against DOP853 (1e-11) of eq. (2) with the loads written out again
    from the same samples, integrated sample interval by sample interval: 10 s, to 1e-6 m."""
    from harness.loop.runner import execute
    from tests.reference import matrices, rotation

    result = execute(_scenario())
    assert result.simulation.hydrodynamics_backend == "native"
    samples = result.simulation.waves.samples[:, 0]  # (S, 2): [y, w_p z] of the one vessel
    lg = 0.5 * 1000.0 * 9.81 * 1.0
    kp = (2 * math.pi / (8.0 / math.sqrt(70.0))) ** 2 / 9.81

    def rhs(t, state, k):
        eta, nu = state[:3], state[3:]
        q = t / 0.01 - k
        y, yq = samples[k] + q * (samples[k + 1] - samples[k])
        chi = 1.2 - eta[2]
        a, b = kp * P.length * math.cos(chi) / 2, kp * P.beam * math.sin(chi) / 2
        g = math.sin(a) / a * math.sin(b) / b
        body = np.array([300 * g * math.cos(chi) * y, 500 * g * math.sin(chi) * y, 40 * math.sin(2 * chi) * y])
        drift = lg * (P.length * abs(math.sin(chi)) + P.beam * abs(math.cos(chi))) * (y * y + yq * yq)
        earth = np.array([drift * math.cos(1.2), drift * math.sin(1.2), 0.0])
        M, C, D = matrices(P, nu)
        R = rotation(eta[2])
        tau = np.array([0.5, 0.0, 0.0]) + body + R.T @ earth
        return np.concatenate([R @ nu, np.linalg.solve(M, tau - C @ nu - D @ nu)])

    state = np.array([0.0, 0.0, 0.4, 0.2, 0.0, 0.0])
    for k in range(1000):
        sol = solve_ivp(rhs, (0.01 * k, 0.01 * (k + 1)), state, args=(k,), method="DOP853", rtol=1e-11, atol=1e-12)
        state = sol.y[:, -1]
    tr = result.trajectory
    assert np.abs(tr.eta[-1, 0] - state[:3]).max() < 1e-6
    assert np.abs(tr.eta[-1, 0, :2] - tr.eta[0, 0, :2]).max() > 0.5  # it went somewhere


def test_the_numpy_and_compiled_wave_loads_agree_and_the_seed_decides_the_sea():
    from harness.loop.runner import execute

    a, b = execute(_scenario("numpy", 1.0)), execute(_scenario("native", 1.0))
    assert (a.simulation.hydrodynamics_backend, b.simulation.hydrodynamics_backend) == ("numpy", "native")
    np.testing.assert_allclose(a.trajectory.eta, b.trajectory.eta, rtol=0, atol=1e-12)
    c = execute(_scenario("native", 1.0, seed=1))
    assert np.abs(c.trajectory.eta[-1] - b.trajectory.eta[-1]).max() > 1e-5


def test_bad_waves_name_their_key():
    from harness.scenarios.scenario import parse
    from harness.scenarios.schema import ScenarioError

    base = {"duration": 1.0, "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
            "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}}}
    for waves_table, key in [({"kind": "jonswap", "peak_period": 8.0}, "waves.significant_height: missing"),
                             ({"kind": "jonswap", "significant_height": 2.0, "peak_period": 8.0,
                               "peak_enhancement": 9.0}, "waves.peak_enhancement"),
                             ({"kind": "jonswap", "significant_height": -2.0, "peak_period": 8.0},
                              "waves.significant_height"),
                             ({"kind": "none", "significant_height": 2.0}, "waves.significant_height"),
                             ({"kind": "swell"}, "waves.kind")]:
        with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
            parse({**base, "waves": waves_table})
