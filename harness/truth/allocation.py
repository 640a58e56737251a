"""Thrust allocation: the controller's body-frame tau to CyberShip II's five actuators, as the
ship's own control system does it, once per control period.

For each vessel, from the actual propeller speeds n and the relative surge speed u_r at the start of the period:

1. **Bounds on f = [T1, T2, T3, L1, L2]** (N). T1, T2 in [T(-n_max, u_r), T(n_max, u_r)] (the propeller map is
   monotone in n); T3 in +-T3_nn n3_max^2; a rudder's lift in +-c_max u_rud^2, with u_rud the inflow the *present*
   thrust of its propeller gives (:func:`harness.truth.thrusters.rudder_inflow`) and c_max the largest
   L_d |delta| - L_dd delta^2 over |delta| <= delta_max (at delta = min(delta_max, L_d / (2 L_dd)): 31.6 degrees
   ahead, where CyberShip II's lift curve peaks below the 35-degree limit). A rudder whose propeller pushes backward
   (T < 0) is asked for no lift.
2. **f.** ``wls`` (the default): min ||B f - tau||^2 + lambda ||f||^2 over the box, lambda = :data:`REGULARISATION`
   (it picks the least-force f among the exact ones, moving tau by about 1e-8). Solved by a compiled primal
   active-set method (:func:`box_least_squares`, batched over vessels: 5 us a period for 8 vessels), tested against
   scipy's ``lsq_linear`` (bounded-variable least squares): the same cost to 1e-12, f to 1e-5 N (measured 4e-7 N,
   where the cost is nearly flat); ``lsq_linear`` itself costs about 0.3 ms a call, and a paper run has 96 000. ``pseudo_inverse`` (the baseline): f = B^+ tau, clipped to the box.
3. **The commands**, by inverting the maps at u_r: n from T on its forward or reverse branch, n3 from T3, delta from
   L at the inflow of step 1 (:func:`commands`).

What it reports (:class:`Allocation`): the allocation error ||B f - tau|| of each vessel and period (N and N m in one
norm: the units of tau) and whether it was saturated: whether the allocation without limits (the same cost, no box)
would cross one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.truth.params import CYBERSHIP2_THRUSTERS, ThrusterParameters
from harness.truth.thrusters import allocation_matrix, numbers
from harness.truth.thrusters_compiled import (DELTA_MAX, N3_MAX, N_MAX, T3_NN, TM_NN, TM_NU, TP_NN, TP_NU, inflow,
                                        lift_coefficients, propeller, surge_relative)

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; without it the same code runs as Python
    def njit(*args, **kwargs):
        return args[0] if args and callable(args[0]) else (lambda f: f)

METHODS = ("wls", "pseudo_inverse")
_STILL = np.zeros(2)

#: lambda of the ``wls`` cost ||B f - tau||^2 + lambda ||f||^2.
REGULARISATION = 1e-8


@njit(cache=True)
def _solve_free(H, rhs, free, m, out):
    """Solve H[free, free] y = rhs[:m] (m <= 5, SPD) by Gaussian elimination without pivoting, into out[:m]."""
    A = np.empty((5, 6))
    for a in range(m):
        for b in range(m):
            A[a, b] = H[free[a], free[b]]
        A[a, m] = rhs[a]
    for c in range(m):
        for a in range(c + 1, m):
            factor = A[a, c] / A[c, c]
            for b in range(c, m + 1):
                A[a, b] -= factor * A[c, b]
    for a in range(m - 1, -1, -1):
        acc = A[a, m]
        for b in range(a + 1, m):
            acc -= A[a, b] * out[b]
        out[a] = acc / A[a, a]


@njit(cache=True)
def box_least_squares(H, Hinv, g, lb, ub, x):
    """min 1/2 x^T H x - g^T x subject to lb <= x <= ub, for each row (H (K, K) symmetric positive definite, K <= 5,
    shared, and its inverse; g, lb, ub, x (N, K)): a primal active-set method from the clipped unconstrained solution,
    written into x. A variable with lb == ub stays there. Returns the number of rows that did not converge in 4 K + 4
    iterations (they keep a feasible x)."""
    N, K = g.shape
    failed = 0
    state = np.zeros(K, dtype=np.int64)  # 0 free, -1 at lb, +1 at ub, 2 pinned (lb == ub)
    y, free, rhs, sol = np.empty(K), np.empty(K, dtype=np.int64), np.empty(K), np.empty(K)
    for row in range(N):
        clipped = False
        for k in range(K):
            z = 0.0
            for j in range(K):
                z += Hinv[k, j] * g[row, j]
            if ub[row, k] - lb[row, k] <= 0.0:
                x[row, k], state[k] = lb[row, k], 2
                clipped = True
            elif z <= lb[row, k]:
                x[row, k], state[k] = lb[row, k], -1
                clipped = True
            elif z >= ub[row, k]:
                x[row, k], state[k] = ub[row, k], 1
                clipped = True
            else:
                x[row, k], state[k] = z, 0
        if not clipped:  # the unconstrained solution is inside the box
            continue
        done = False
        for _ in range(4 * K + 4):
            m = 0
            for k in range(K):
                y[k] = x[row, k]
                if state[k] == 0:
                    free[m] = k
                    m += 1
            if m:
                for a in range(m):
                    rhs[a] = g[row, free[a]]
                    for k in range(K):
                        if state[k] != 0:
                            rhs[a] -= H[free[a], k] * x[row, k]
                _solve_free(H, rhs, free, m, sol)
                for a in range(m):
                    y[free[a]] = sol[a]
            alpha, block = 1.0, -1
            for a in range(m):
                k = free[a]
                step = y[k] - x[row, k]
                if y[k] < lb[row, k] and step < 0.0:
                    t = (lb[row, k] - x[row, k]) / step
                    if t < alpha:
                        alpha, block = t, k
                elif y[k] > ub[row, k] and step > 0.0:
                    t = (ub[row, k] - x[row, k]) / step
                    if t < alpha:
                        alpha, block = t, k
            for a in range(m):
                k = free[a]
                x[row, k] += alpha * (y[k] - x[row, k])
            if block >= 0:  # a bound blocks the step: it joins the active set
                if y[block] < lb[row, block]:
                    x[row, block], state[block] = lb[row, block], -1
                else:
                    x[row, block], state[block] = ub[row, block], 1
                continue
            scale = 0.0
            for k in range(K):
                scale = max(scale, abs(g[row, k]))
            worst, release = -1e-12 * (1.0 + scale), -1
            for k in range(K):  # the multipliers of the active bounds: the gradient's sign at each
                if state[k] == -1 or state[k] == 1:
                    grad = -g[row, k]
                    for j in range(K):
                        grad += H[k, j] * x[row, j]
                    lam = grad if state[k] == -1 else -grad
                    if lam < worst:
                        worst, release = lam, k
            if release < 0:
                done = True
                break
            state[release] = 0
        if not done:
            failed += 1
    return failed


@njit(cache=True)
def allocate(p, peaks, B, H, Hinv, pinv, wls, tau, actual, eta, nu, vc, u_r, command, f, error, saturated, lb, ub,
             u_rud):
    """The whole allocation of one period for N vessels (the module docstring's steps 1-3), in place: u_r (N,),
    command, f (N, 5), error (N,), saturated (N,) out; lb, ub (N, 5) and u_rud (N, 2) scratch, left holding the box
    and the rudders' inflow. u_r = u - (R(psi)^T V_c)_x from eta, nu (N, 3) and the current's V_c (2,). p:
    :func:`harness.truth.thrusters.numbers`; peaks: c_max ahead and astern. Returns the rows that did not converge."""
    N = len(u_r)
    g = np.empty((N, 5))
    for i in range(N):
        u_r[i] = surge_relative(eta[i, 2], nu[i, 0], vc[0], vc[1])
        u = u_r[i]
        lb[i, 0] = lb[i, 1] = propeller(-p[N_MAX], u, p)
        ub[i, 0] = ub[i, 1] = propeller(p[N_MAX], u, p)
        lb[i, 2], ub[i, 2] = -p[T3_NN] * p[N3_MAX] ** 2, p[T3_NN] * p[N3_MAX] ** 2
        for k in range(2):
            T = propeller(actual[i, k], u, p)
            w = inflow(T, u, p)
            u_rud[i, k] = w
            peak = 0.0 if T < 0.0 else (peaks[0] if w >= 0.0 else peaks[1]) * w * w
            lb[i, 3 + k], ub[i, 3 + k] = -peak, peak
        for k in range(5):
            g[i, k] = B[0, k] * tau[i, 0] + B[1, k] * tau[i, 1] + B[2, k] * tau[i, 2]
    if wls:
        failed = box_least_squares(H, Hinv, g, lb, ub, f)
    else:
        failed = 0
        for i in range(N):
            for k in range(5):
                x = pinv[k, 0] * tau[i, 0] + pinv[k, 1] * tau[i, 1] + pinv[k, 2] * tau[i, 2]
                f[i, k] = min(max(x, lb[i, k]), ub[i, k])
    for i in range(N):
        e2 = 0.0
        for a in range(3):
            r = -tau[i, a]
            for k in range(5):
                r += B[a, k] * f[i, k]
            e2 += r * r
        error[i] = np.sqrt(e2)
        sat = False
        for k in range(5):  # the allocation without limits: does it cross one?
            x = 0.0
            for j in range(5):
                x += Hinv[k, j] * g[i, j]
            span = 1e-9 * (1.0 + abs(x))
            if x < lb[i, k] - span or x > ub[i, k] + span:
                sat = True
        saturated[i] = sat
        u = u_r[i]
        for k in range(2):  # n from T, on the branch of T's sign (the propeller map inverted)
            T = f[i, k]
            if T > 0.0:
                n = (p[TP_NU] * u + np.sqrt((p[TP_NU] * u) ** 2 + 4.0 * p[TP_NN] * T)) / (2.0 * p[TP_NN])
            elif T < 0.0:
                n = (p[TM_NU] * u - np.sqrt((p[TM_NU] * u) ** 2 - 4.0 * p[TM_NN] * T)) / (2.0 * p[TM_NN])
            else:
                n = 0.0
            command[i, k] = min(max(n, -p[N_MAX]), p[N_MAX])
        n3 = np.sqrt(abs(f[i, 2]) / p[T3_NN])
        command[i, 2] = min(n3, p[N3_MAX]) * (1.0 if f[i, 2] >= 0.0 else -1.0)
        for k in range(2):  # delta from L at the inflow of the bounds (the lift map inverted)
            w = u_rud[i, k]
            q = abs(w) * w
            L_d, L_dd = lift_coefficients(w, p)
            c = f[i, 3 + k] / q if q != 0.0 else 0.0
            mag = (L_d - np.sqrt(max(0.0, L_d * L_d - 4.0 * L_dd * abs(c)))) / (2.0 * L_dd)
            command[i, 3 + k] = min(mag, p[DELTA_MAX]) * (1.0 if c >= 0.0 else -1.0)
    return failed


@dataclass
class Allocation:
    """One period's allocation for every vessel: the commands (N, 5) [n1, n2, n3, delta1, delta2] (rev/s, rad), the
    forces asked f (N, 5), the allocation error ||B f - tau|| (N,), whether it was saturated (N,), and the box
    (lb, ub (N, 5)), rudder inflow (N, 2) and relative surge speeds (N,) it used."""

    command: np.ndarray
    forces: np.ndarray
    error: np.ndarray
    saturated: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    u_rud: np.ndarray
    u_r: np.ndarray


class Allocator:
    """tau -> f -> commands for a fleet of CyberShip II vessels (see the module docstring): one compiled call a
    period (:func:`allocate`)."""

    def __init__(self, params: ThrusterParameters = CYBERSHIP2_THRUSTERS, method: str = "wls"):
        if method not in METHODS:
            raise ValueError(f"allocation method {method!r}: expected one of {', '.join(METHODS)}")
        self.params, self.method = params, method
        self.B = allocation_matrix(params)
        self.H = self.B.T @ self.B + REGULARISATION * np.eye(5)
        self._Hinv = np.linalg.inv(self.H)
        self._out: Allocation | None = None
        self._pinv = np.linalg.pinv(self.B)
        p = params
        self._p = numbers(p)
        self._peaks = np.array([_peak_lift(p.L_d_ahead, p.L_dd_ahead, p.delta_max),
                                _peak_lift(p.L_d_astern, p.L_dd_astern, p.delta_max)])

    def __call__(self, tau: np.ndarray, actual: np.ndarray, u_r: np.ndarray | None = None, *, eta=None, nu=None,
                 current=None) -> Allocation:
        """The allocation of tau (N, 3) at the actual [n1, n2, n3, delta1, delta2] (N, 5) and the relative surge
        speeds: u_r (N,), or the state eta, nu (N, 3) and the current's earth-frame velocity (2,; None: still
        water), from which :func:`allocate` computes them. Its arrays are reused by the next call: copy what must
        outlive it."""
        n = len(tau)
        out = self._out
        if out is None or len(out.error) != n:
            out = self._out = Allocation(np.empty((n, 5)), np.empty((n, 5)), np.empty(n), np.empty(n, dtype=np.bool_),
                                         np.empty((n, 5)), np.empty((n, 5)), np.empty((n, 2)), np.empty(n))
        if u_r is not None:  # given: as the surge speed of a state with psi = 0 in still water
            eta, nu, current = np.zeros((n, 3)), np.zeros((n, 3)), None
            nu[:, 0] = u_r
        vc = _STILL if current is None else np.asarray(current, dtype=float)
        self.failed = allocate(self._p, self._peaks, self.B, self.H, self._Hinv, self._pinv, self.method == "wls",
                               np.ascontiguousarray(tau, dtype=float), np.ascontiguousarray(actual, dtype=float),
                               np.ascontiguousarray(eta, dtype=float), np.ascontiguousarray(nu, dtype=float), vc,
                               out.u_r, out.command, out.forces, out.error, out.saturated, out.lb, out.ub, out.u_rud)
        return out


def _peak_lift(L_d: float, L_dd: float, delta_max: float) -> float:
    """max of L_d |delta| - L_dd delta^2 over |delta| <= delta_max."""
    delta = min(delta_max, L_d / (2.0 * L_dd))
    return L_d * delta - L_dd * delta**2
