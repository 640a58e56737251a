"""CyberShip II's thruster and rudder maps for one vessel at a time, compiled (numba, cached): the twin of the numpy
maps of :mod:`harness.truth.thrusters` (the reference), read by the native hydrodynamics callback
(:mod:`harness.truth.native_kernel`), by both closed loops (the delivered tau) and by the allocation
(:mod:`harness.truth.allocation`). ``p`` is
:func:`harness.truth.thrusters.numbers` (the order of :data:`harness.truth.thrusters.NUMBERS`).

The native callback is checked against the numpy one before every run that uses it (to 1e-12 N), and the allocation
against the numpy maps in the tests, so a change here that a stale numba cache of a caller missed would be caught.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# indices into p (harness.truth.thrusters.NUMBERS)
TP_NN, TP_NU, TM_NN, TM_NU, T3_NN, K_U, RHO, DIAMETER, LD_AHEAD, LDD_AHEAD, LD_ASTERN, LDD_ASTERN = range(12)
N_MAX, N3_MAX, DELTA_MAX = 12, 13, 14


@njit(cache=True)
def propeller(n, u_r, p):
    """harness.truth.thrusters.propeller_thrust."""
    if n >= max(0.0, p[TP_NU] * u_r / p[TP_NN]):
        return p[TP_NN] * abs(n) * n - p[TP_NU] * abs(n) * u_r
    if n <= min(0.0, p[TM_NU] * u_r / p[TM_NN]):
        return p[TM_NN] * abs(n) * n - p[TM_NU] * abs(n) * u_r
    return 0.0


@njit(cache=True)
def inflow(thrust, u_r, p):
    """harness.truth.thrusters.rudder_inflow."""
    if u_r < 0.0:
        return u_r
    return u_r + p[K_U] * (np.sqrt(max(0.0, 8.0 * thrust / (np.pi * p[RHO] * p[DIAMETER] ** 2) + u_r * u_r)) - u_r)


@njit(cache=True)
def lift_coefficients(u_rud, p):
    """(L_d, L_dd) of the inflow's sign (harness.truth.thrusters.rudder_lift)."""
    if u_rud >= 0.0:
        return p[LD_AHEAD], p[LDD_AHEAD]
    return p[LD_ASTERN], p[LDD_ASTERN]


@njit(cache=True)
def lift(delta, u_rud, p):
    """harness.truth.thrusters.rudder_lift."""
    L_d, L_dd = lift_coefficients(u_rud, p)
    return (L_d * delta - L_dd * abs(delta) * delta) * abs(u_rud) * u_rud


@njit(cache=True)
def surge_relative(psi, u, vx, vy):
    """harness.truth.thrusters.relative_surge: u - (R(psi)^T [V_c, 0])_x."""
    return u - (np.cos(psi) * vx + np.sin(psi) * vy)


@njit(cache=True)
def vessel_forces(n1, n2, n3, delta1, delta2, u_r, p):
    """harness.truth.thrusters.forces of one vessel: (T1, T2, T3, L1, L2) of its actual n and delta at u_r, each
    rudder in the slipstream of the propeller in front of it."""
    T1, T2 = propeller(n1, u_r, p), propeller(n2, u_r, p)
    return (T1, T2, p[T3_NN] * abs(n3) * n3, lift(delta1, inflow(T1, u_r, p), p), lift(delta2, inflow(T2, u_r, p), p))


@njit(cache=True)
def forces(actual, u_r, p, out):
    """harness.truth.thrusters.forces, into out (N, 5): f = [T1, T2, T3, L1, L2] of the actual [n1, n2, n3, delta1,
    delta2] (N, 5) at u_r (N,)."""
    for i in range(len(u_r)):
        f = vessel_forces(actual[i, 0], actual[i, 1], actual[i, 2], actual[i, 3], actual[i, 4], u_r[i], p)
        for k in range(5):
            out[i, k] = f[k]
    return out


@njit(cache=True)
def vessel_tau(f, B):
    """tau = B f of one vessel's forces f (a 5-tuple or array): (X, Y, N), each component summed in the order
    f_1 .. f_5 (as :func:`delivered`)."""
    X = 0.0
    Y = 0.0
    N = 0.0
    for k in range(5):
        X += B[0, k] * f[k]
        Y += B[1, k] * f[k]
        N += B[2, k] * f[k]
    return X, Y, N


@njit(cache=True)
def surge_all(eta, nu, vx, vy, out):
    """u_r (N,) into ``out``: :func:`surge_relative` of every vessel of eta, nu (N, 3) in a current (vx, vy)."""
    for i in range(eta.shape[0]):
        out[i] = surge_relative(eta[i, 2], nu[i, 0], vx, vy)
    return out


@njit(cache=True)
def delivered(f, B, out):
    """tau = B f of every vessel, into ``out`` (N, 3): the generalised force [X, Y, N] of the forces f (N, 5), each
    component summed in the order f_1 .. f_5. The one implementation of the delivered tau, for both loops (numpy's
    ``f @ B.T`` may sum in another order, with fused multiply-adds: it agrees to rounding)."""
    for i in range(f.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = vessel_tau(f[i], B)
    return out
