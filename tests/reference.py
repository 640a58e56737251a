"""An independent statement of eqs. (1)-(2) of Sun & Ge (2014), integrated with scipy, for the tests to compare with.

Written from the paper's matrices directly (M, C(nu), D(nu), R(psi)), not from the harness's split into MuJoCo's
rigid body plus callback terms. Only the coefficient values are read from the parameter table.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from harness.params import CYBERSHIP2, VesselParameters
from harness.scenario import parse


def rotation(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def matrices(p: VesselParameters, nu: np.ndarray, *, coriolis: bool = True, damping: bool = True):
    """M, C(nu), D(nu) of eq. (2), entry by entry as the paper writes them."""
    u, v, r = nu
    m11, m22, m23 = p.m - p.X_udot, p.m - p.Y_vdot, p.m * p.x_g - p.Y_rdot
    m32, m33 = p.m * p.x_g - p.N_vdot, p.I_z - p.N_rdot
    M = np.array([[m11, 0, 0], [0, m22, m23], [0, m32, m33]])
    c13, c23 = -m22 * v - m23 * r, m11 * u
    C = np.array([[0, 0, c13], [0, 0, c23], [-c13, -c23, 0]]) if coriolis else np.zeros((3, 3))
    d11 = -p.X_u - p.X_absu_u * abs(u) - p.X_uuu * u**2
    d22 = -p.Y_v - p.Y_absv_v * abs(v) - p.Y_absr_v * abs(r)
    d23 = -p.Y_r - p.Y_absv_r * abs(v) - p.Y_absr_r * abs(r)
    d32 = -p.N_v - p.N_absv_v * abs(v) - p.N_absr_v * abs(r)
    d33 = -p.N_r - p.N_absv_r * abs(v) - p.N_absr_r * abs(r)
    D = np.array([[d11, 0, 0], [0, d22, d23], [0, d32, d33]]) if damping else np.zeros((3, 3))
    return M, C, D


def rhs(t, state, tau, disturbance, p: VesselParameters, **terms):
    """d/dt [eta, nu]: eq. (1) eta_dot = R nu; eq. (2) M nu_dot = tau - C nu - D nu + R^T d."""
    eta, nu = state[:3], state[3:]
    M, C, D = matrices(p, nu, **terms)
    R = rotation(eta[2])
    nu_dot = np.linalg.solve(M, tau(t) - C @ nu - D @ nu + R.T @ disturbance(t))
    return np.concatenate([R @ nu, nu_dot])


def integrate(eta0, nu0, segments, duration, disturbance=lambda t: np.zeros(3), p=CYBERSHIP2, **terms):
    """Final [eta, nu] after ``duration`` s of piecewise-constant tau; each segment integrated on its own interval
    (DOP853, rtol = atol = 1e-12), so the switches are resolved exactly."""
    state = np.concatenate([np.asarray(eta0, float), np.asarray(nu0, float)])
    bounds = [s for s, _ in segments] + [duration]
    if bounds[0] > 0:
        bounds.insert(0, 0.0)
        segments = [(0.0, [0.0, 0.0, 0.0])] + list(segments)
    for (start, tau), end in zip(segments, bounds[1:]):
        tau = np.asarray(tau, float)
        sol = solve_ivp(
            lambda t, y, tau=tau: rhs(t, y, lambda _t: tau, disturbance, p, **terms),
            (start, end), state, method="DOP853", rtol=1e-12, atol=1e-12,
        )
        assert sol.success, sol.message
        state = sol.y[:, -1]
    return state


def single_vessel_scenario(eta0, nu0, segments, duration, *, timestep=0.01, integrator="RK4", disturbance=None,
                           truth=None):
    """A one-vessel open-loop scenario document, parsed."""
    doc = {
        "name": "reference-case",
        "duration": duration,
        "physics": {"timestep": timestep, "integrator": integrator, "control_period": timestep, "record_period": timestep * 10},
        "fleet": {"initial_eta": [list(eta0)], "initial_nu": [list(nu0)]},
        "controller": {"kind": "open_loop", "segments": [{"start": s, "tau": list(t)} for s, t in segments]},
    }
    if disturbance is not None:
        doc["disturbance"] = disturbance
    if truth is not None:
        doc["truth"] = dict(truth)
    return parse(doc)
