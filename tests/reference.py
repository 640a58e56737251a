"""An independent statement of eqs. (1)-(2) of Sun & Ge (2014), integrated with scipy, for the tests to compare with.

Written from the paper's matrices directly (M, C(nu), D(nu), R(psi)), not from the harness's split into MuJoCo's
rigid body plus callback terms. Only the coefficient values are read from the parameter table.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from harness.truth.params import CYBERSHIP2, VesselParameters
from harness.scenarios.scenario import parse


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


def rigid_body_and_added(p: VesselParameters, nu: np.ndarray):
    """(C_RB(nu), C_A(nu), M_A): the paper's C split into its rigid-body part (the same form with m, m, m x_g in
    place of m11, m22, m23) and its added-mass part (with -X_udot, -Y_vdot, -Y_rdot), and M_A."""
    u, v, r = nu
    c13, c23 = -p.m * v - p.m * p.x_g * r, p.m * u
    C_RB = np.array([[0, 0, c13], [0, 0, c23], [-c13, -c23, 0]])
    a13, a23 = p.Y_vdot * v + p.Y_rdot * r, -p.X_udot * u
    C_A = np.array([[0, 0, a13], [0, 0, a23], [-a13, -a23, 0]])
    M_A = -np.array([[p.X_udot, 0, 0], [0, p.Y_vdot, p.Y_rdot], [0, p.N_vdot, p.N_rdot]])
    return C_RB, C_A, M_A


def rhs(t, state, tau, disturbance, p: VesselParameters, current=None, **terms):
    """d/dt [eta, nu]: eq. (1) eta_dot = R nu; eq. (2) M nu_dot = tau - C nu - D nu + R^T d. With an earth-fixed
    current V_c = [V_x, V_y] (m/s): M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r = tau +
    R^T d, nu_r = nu - nu_c, nu_c = R^T [V_c, 0], and nu_c_dot = [r v_c, -r u_c, 0] (V_c constant)."""
    eta, nu = state[:3], state[3:]
    R = rotation(eta[2])
    if current is None:
        M, C, D = matrices(p, nu, **terms)
        nu_dot = np.linalg.solve(M, tau(t) - C @ nu - D @ nu + R.T @ disturbance(t))
    else:  # current: [V_x, V_y] (constant), or an object with velocity(t) and acceleration(t)
        assert not terms, "the terms switches are for still water"
        if hasattr(current, "velocity"):
            vc, ac = current.velocity(t), current.acceleration(t)
        else:
            vc, ac = current, (0.0, 0.0)
        nu_c = R.T @ np.array([vc[0], vc[1], 0.0])
        nu_r = nu - nu_c
        M, _, D = matrices(p, nu_r)
        C_RB, _, _ = rigid_body_and_added(p, nu)
        _, C_A, M_A = rigid_body_and_added(p, nu_r)
        # d/dt (R^T V_c) = -S(r) R^T V_c + R^T V_c_dot
        nu_c_dot = np.array([nu[2] * nu_c[1], -nu[2] * nu_c[0], 0.0]) + R.T @ np.array([ac[0], ac[1], 0.0])
        rhs_ = tau(t) - C_RB @ nu - C_A @ nu_r - D @ nu_r + M_A @ nu_c_dot + R.T @ disturbance(t)
        nu_dot = np.linalg.solve(M, rhs_)  # (M_RB + M_A) nu_dot
    return np.concatenate([R @ nu, nu_dot])


def integrate(eta0, nu0, segments, duration, disturbance=lambda t: np.zeros(3), p=CYBERSHIP2, current=None,
              max_step=np.inf, **terms):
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
            lambda t, y, tau=tau: rhs(t, y, lambda _t: tau, disturbance, p, current, **terms),
            (start, end), state, method="DOP853", rtol=1e-12, atol=1e-12, max_step=max_step,
        )
        assert sol.success, sol.message
        state = sol.y[:, -1]
    return state


def single_vessel_scenario(eta0, nu0, segments, duration, *, timestep=0.01, integrator="RK4", disturbance=None,
                           truth=None, current=None, hydrodynamics=None):
    """A one-vessel open-loop scenario document, parsed."""
    doc = {
        "name": "reference-case",
        "duration": duration,
        "physics": {"timestep": timestep, "integrator": integrator, "control_period": timestep, "record_period": timestep * 10},
        "fleet": {"initial_eta": [list(eta0)], "initial_nu": [list(nu0)]},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": s, "tau": list(t)} for s, t in segments]}},
    }
    if disturbance is not None:
        doc["disturbance"] = disturbance
    if truth is not None:
        doc["truth"] = dict(truth)
    if current is not None:
        doc["current"] = dict(current)
    if hydrodynamics is not None:
        doc["physics"]["hydrodynamics"] = hydrodynamics
    return parse(doc)


def head_on_text(duration: float) -> str:
    """A scenario file of two vessels facing each other 4 m apart at full ahead (open loop): they pass at 4 s and
    have collided by 8 s (tests of failing verdicts: JUnit XML, falsification)."""
    return f"""name = "head_on"
duration = {duration!r}
seed = 0

[physics]
timestep = 0.01
integrator = "RK4"
control_period = 0.01
record_period = 0.1

[fleet]
initial_eta = [[0.0, 0.0, 0.0], [4.0, 0.0, 3.14159]]  # facing each other, 4 m apart

[controller]
kind = "open_loop"
[controller.params]
segments = [ {{ start = 0.0, tau = [2.0, 0.0, 0.0] }} ]  # full ahead, both
"""


# --- thrusters (issue 15): the maps as the issue states them, written out again here ------------------------------

#: tau = B f, f = [T1, T2, T3, L1, L2], as issue 15 gives it (not computed from the sites).
ISSUE_B = np.array([[1.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0, 1.0], [0.078, -0.078, 0.466, -0.549, -0.549]])


def issue_forces(x, u_r, *, d=0.06):
    """f = [T1, T2, T3, L1, L2] (N) of the actual x = [n1, n2, n3, delta1, delta2] at relative surge speed u_r,
    one scalar at a time, from issue 15's formulas and numbers."""
    Tp_nn, Tp_nu, Tm_nn, Tm_nu = 3.65034e-3, 1.52468e-4, 5.10256e-3, 4.55822e-2

    def main(n):
        if n >= max(0.0, Tp_nu * u_r / Tp_nn):
            return Tp_nn * abs(n) * n - Tp_nu * abs(n) * u_r
        if n <= min(0.0, Tm_nu * u_r / Tm_nn):
            return Tm_nn * abs(n) * n - Tm_nu * abs(n) * u_r
        return 0.0

    def lift(delta, T):
        u_rud = u_r + 0.5 * (np.sqrt(max(0.0, 8 * T / (np.pi * 1000.0 * d**2) + u_r**2)) - u_r) if u_r >= 0 else u_r
        L_d, L_dd = (6.43306, 5.83594) if u_rud >= 0 else (3.19573, 2.34356)
        return (L_d * delta - L_dd * abs(delta) * delta) * abs(u_rud) * u_rud

    T1, T2 = main(x[0]), main(x[1])
    return np.array([T1, T2, 1.56822e-4 * abs(x[2]) * x[2], lift(x[3], T1), lift(x[4], T2)])


def integrate_thrusters(eta0, nu0, segments, duration, *, current, p=CYBERSHIP2, time_constants=(0.25, 0.25),
                        limits=(33.3, 33.3, 100.0, np.radians(35.0), np.radians(35.0))):
    """Final [eta, nu, x] of one vessel on thrusters after ``duration`` s of piecewise-constant commands (segments of
    (start, [n1, n2, n3, delta1, delta2])) in a constant current [V_x, V_y]: eq. (2) in relative velocity (:func:`rhs`)
    with tau = B f(x, u_r) and x_dot = (clip(command) - x) / T, x = 0 at t = 0 (DOP853, rtol = atol = 1e-12, each
    segment on its own interval)."""
    lags = np.array([time_constants[0]] * 3 + [time_constants[1]] * 2)
    state = np.concatenate([np.asarray(eta0, float), np.asarray(nu0, float), np.zeros(5)])
    bounds = [s for s, _ in segments] + [duration]
    vc = np.array([current[0], current[1], 0.0])

    def f(t, y, command):
        eta, nu, x = y[:3], y[3:6], y[6:]
        u_r = (rotation(eta[2]).T @ vc)
        u_r = nu[0] - u_r[0]
        tau = ISSUE_B @ issue_forces(x, u_r)
        return np.concatenate([rhs(t, y[:6], lambda _t: tau, lambda _t: np.zeros(3), p, current),
                               (command - x) / lags])

    for (start, command), end in zip(segments, bounds[1:]):
        command = np.clip(np.asarray(command, float), -np.asarray(limits), np.asarray(limits))
        sol = solve_ivp(lambda t, y, c=command: f(t, y, c), (start, end), state, method="DOP853", rtol=1e-12,
                        atol=1e-12)
        assert sol.success, sol.message
        state = sol.y[:, -1]
    return state
