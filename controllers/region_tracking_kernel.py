"""The region-tracking law of :mod:`controllers.region_tracking`, compiled: one numba call per control step.

The same equations as the readable numpy form (:meth:`controllers.region_tracking.RegionTracking.act_reference`),
in the same order, written as loops over vessels and edges: eqs. (8)-(10) and their derivatives (the potentials,
both variants), Step 1 (eqs. (21)-(27)) with the analytic alpha_dot or the command filter, Step 2 (eq. (34)) and
the adaptive law (eq. (35), integrated exactly over the control period). ``tests/test_region_tracking.py`` keeps
the two equal to 1e-12 along a closed-loop run. Cached on disk (``cache=True``): a second process does not compile.

Still decentralised: row i of tau is computed from vessel i's own state, the target and the edges whose
``edge_i`` is i (the neighbours it knows about), and nothing else.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# indices of the packed parameters (controllers.region_tracking.RegionTracking._packed)
P_VARIANT, P_R0, P_L, P_R, P_RC, P_C, P_CPSI, P_DELTA, P_CIJ, P_CQ, P_GUARD = range(11)  # P_RC: R, or -1 (None)
G_K1, G_K2, G_NETWORK, G_GAMMA, G_SIGMA, G_EPS, G_WIDTH, G_FILTER, G_T, G_H = range(10)


@njit(cache=True, fastmath=False)
def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True, fastmath=False)
def step(eta, nu, q0, deta_d, ddeta_d, psi_d, ei, ej, e_eta, e_nu, e_g, e_h, pot, gains, eps_star, axis, vscale,
         M, Minv, DL, W, alpha_f, have_f, tau, alpha_used, P0, Pe, Qe, wnorm):
    """One control step for every vessel. Writes tau (N, 3), alpha_used (N, 3), P0 (N,), Pe and Qe (E,) (the
    collision and connectivity potentials of each directed edge), wnorm (N,); updates W (N, l, 3) and alpha_f
    (N, 3) in place. Returns V1 (ordered sums)."""
    n = eta.shape[0]
    n_edges = ei.shape[0]
    grad = np.zeros((n, 3))
    dgrad = np.zeros((n, 3))
    eta_dot = np.empty((n, 3))
    cs = np.empty((n, 2))
    variant, r0 = pot[P_VARIANT], pot[P_R0]
    c_t, c_psi, delta = pot[P_C], pot[P_CPSI], pot[P_DELTA]
    V1 = 0.0
    H = np.zeros((3, 3))
    for i in range(n):
        psi = eta[i, 2]
        c, s = np.cos(psi), np.sin(psi)
        cs[i, 0], cs[i, 1] = c, s
        eta_dot[i, 0] = c * nu[i, 0] - s * nu[i, 1]  # eq. (1)
        eta_dot[i, 1] = s * nu[i, 0] + c * nu[i, 1]
        eta_dot[i, 2] = nu[i, 2]
        qx, qy = eta[i, 0] - q0[0], eta[i, 1] - q0[1]
        pt = _wrap(psi - psi_d)
        d2 = qx * qx + qy * qy
        g = d2 - r0 * r0
        H[:, :] = 0.0
        P = 0.0
        if variant == 1.0:  # the paper's eq. (8)
            if g > 0:
                F = g + pt * pt
                P = 0.5 * c_t * F * F
                dF0, dF1, dF2 = 2 * qx, 2 * qy, 2 * pt
                grad[i, 0], grad[i, 1], grad[i, 2] = c_t * F * dF0, c_t * F * dF1, c_t * F * dF2
                dF = (dF0, dF1, dF2)
                for a in range(3):
                    for b in range(3):
                        H[a, b] = c_t * (dF[a] * dF[b] + F * (2.0 if a == b else 0.0))
        else:  # the smooth variant
            if g > 0:
                d = math.sqrt(d2)
                e = d - r0
                rho = e**3 / (e + delta)
                drho = (2 * e**3 + 3 * delta * e**2) / (e + delta) ** 2
                ddrho = (2 * e**3 + 6 * delta * e**2 + 6 * delta**2 * e) / (e + delta) ** 3
                P = 0.5 * c_t * rho
                ux, uy = qx / d, qy / d
                grad[i, 0], grad[i, 1] = 0.5 * c_t * drho * ux, 0.5 * c_t * drho * uy
                u = (ux, uy)
                for a in range(2):
                    for b in range(2):
                        outer = u[a] * u[b]
                        H[a, b] = 0.5 * c_t * (ddrho * outer + (drho / d) * ((1.0 if a == b else 0.0) - outer))
            P += c_psi * (1.0 - np.cos(pt))
            grad[i, 2] = c_psi * np.sin(pt)
            H[2, 2] = c_psi * np.cos(pt)
        P0[i] = P
        V1 += P
        v0, v1, v2 = eta_dot[i, 0] - deta_d[0], eta_dot[i, 1] - deta_d[1], eta_dot[i, 2] - deta_d[2]
        for a in range(3):
            dgrad[i, a] = H[a, 0] * v0 + H[a, 1] * v1 + H[a, 2] * v2
    # pair terms, eqs. (9)-(10)
    L2, r2 = pot[P_L] ** 2, pot[P_R] ** 2
    k = 2 if variant == 1.0 else 3
    c_ij, c_q, guard, R = pot[P_CIJ], pot[P_CQ], pot[P_GUARD], pot[P_RC]
    for e in range(n_edges):
        i = ei[e]
        qx, qy = eta[i, 0] - e_eta[e, 0], eta[i, 1] - e_eta[e, 1]
        cj, sj = np.cos(e_eta[e, 2]), np.sin(e_eta[e, 2])
        qdx = eta_dot[i, 0] - (cj * e_nu[e, 0] - sj * e_nu[e, 1])
        qdy = eta_dot[i, 1] - (sj * e_nu[e, 0] + cj * e_nu[e, 1])
        sq = qx * qx + qy * qy
        P = dP = ddP = 0.0
        if sq <= r2:
            si = max(sq, L2 + guard * (r2 - L2))
            ell = np.log((r2 - L2) / (si - L2))
            P = c_ij * ell**k
            dP = -c_ij * k * ell ** (k - 1) / (si - L2)
            ddP = c_ij * k * ((k - 1) * ell ** (k - 2) + ell ** (k - 1)) / (si - L2) ** 2
        Q = dQ = ddQ = 0.0
        if R > 0:
            R2 = R * R
            sr = min(sq, R2 * (1.0 - guard))
            m = np.log(R2 / (R2 - sr))
            Q, dQ, ddQ = c_q * m**2, 2 * c_q * m / (R2 - sr), 2 * c_q * (1.0 + m) / (R2 - sr) ** 2
        h = 1.0 if e_h[e] else 0.0
        gg = 1.0 if e_g[e] else 0.0
        Pe[e], Qe[e] = P, Q
        V1 += h * P + gg * Q
        f1 = h * dP + gg * dQ
        f2 = h * ddP + gg * ddQ
        grad[i, 0] += 2.0 * (2.0 * f1 * qx)  # the factor 2 of grad V1 after eq. (20)
        grad[i, 1] += 2.0 * (2.0 * f1 * qy)
        h00 = 4.0 * f2 * (qx * qx) + 2.0 * f1
        h01 = 4.0 * f2 * (qx * qy)
        h11 = 4.0 * f2 * (qy * qy) + 2.0 * f1
        dgrad[i, 0] += 2.0 * (h00 * qdx + h01 * qdy)
        dgrad[i, 1] += 2.0 * (h01 * qdx + h11 * qdy)
    # Step 1 (eqs. (21)-(27)) and Step 2 (eq. (34)), vessel by vessel
    k1, k2 = gains[G_K1], gains[G_K2]
    network, filt, T, hh = gains[G_NETWORK] != 0.0, gains[G_FILTER] != 0.0, gains[G_T], gains[G_H]
    p = axis.shape[0]
    l_size = W.shape[1]
    width2 = gains[G_WIDTH] ** 2
    gamma, sigma, eps = gains[G_GAMMA], gains[G_SIGMA], gains[G_EPS]
    if sigma == 0.0:
        decay, gain = 1.0, gamma * hh
    else:
        decay = np.exp(-gamma * sigma * hh)
        gain = (1.0 - decay) / sigma
    f = np.empty((3, p))
    S = np.empty(l_size)
    alpha = np.empty(3)
    adot = np.empty(3)
    z2 = np.empty(3)
    y = np.empty(3)
    bg = np.empty(3)
    for i in range(n):
        c, s = cs[i, 0], cs[i, 1]
        w0, w1, w2 = -k1 * grad[i, 0] + deta_d[0], -k1 * grad[i, 1] + deta_d[1], -k1 * grad[i, 2] + deta_d[2]
        wd0, wd1, wd2 = -k1 * dgrad[i, 0] + ddeta_d[0], -k1 * dgrad[i, 1] + ddeta_d[1], -k1 * dgrad[i, 2] + ddeta_d[2]
        alpha[0], alpha[1], alpha[2] = c * w0 + s * w1, -s * w0 + c * w1, w2
        r = nu[i, 2]
        adot[0] = r * alpha[1] + c * wd0 + s * wd1
        adot[1] = -r * alpha[0] - s * wd0 + c * wd1
        adot[2] = wd2
        if filt:
            if not have_f:
                alpha_f[i, :] = alpha
            for a in range(3):
                adot[a] = (alpha[a] - alpha_f[i, a]) / T
                alpha_used[i, a] = alpha_f[i, a]
        else:
            alpha_used[i, :] = alpha
        bg[0], bg[1], bg[2] = c * grad[i, 0] + s * grad[i, 1], -s * grad[i, 0] + c * grad[i, 1], grad[i, 2]
        for a in range(3):
            z2[a] = nu[i, a] - alpha_used[i, a]  # eq. (22)
        for a in range(3):
            y[a] = z2[0] * Minv[a, 0] + z2[1] * Minv[a, 1] + z2[2] * Minv[a, 2]  # M^-1 z2
        u, v = nu[i, 0], nu[i, 1]
        c13 = -M[1, 1] * v - M[1, 2] * r
        c23 = M[0, 0] * u
        cor = (c13 * r, c23 * r, -c13 * u - c23 * v)  # C(nu) nu
        for a in range(3):
            t_a = -(bg[0] * M[a, 0] + bg[1] * M[a, 1] + bg[2] * M[a, 2])
            t_a -= k2 * z2[0] * M[a, 0] + k2 * z2[1] * M[a, 1] + k2 * z2[2] * M[a, 2]
            t_a += cor[a]
            t_a -= -(nu[i, 0] * DL[a, 0] + nu[i, 1] * DL[a, 1] + nu[i, 2] * DL[a, 2])  # - kappa(nu)
            t_a += adot[0] * M[a, 0] + adot[1] * M[a, 1] + adot[2] * M[a, 2]
            tau[i, a] = t_a
        if network:
            for a in range(3):
                za = nu[i, a] / vscale[a]
                for b in range(p):
                    f[a, b] = np.exp(-((za - axis[b]) ** 2) / width2)
            for b0 in range(p):
                for b1 in range(p):
                    for b2 in range(p):
                        S[(b0 * p + b1) * p + b2] = f[0, b0] * f[1, b1] * f[2, b2]
            for a in range(3):
                acc = 0.0
                for b in range(l_size):
                    acc += W[i, b, a] * S[b]
                tau[i, a] -= acc  # W_hat^T S(Z)
            for a in range(3):
                tau[i, a] -= eps_star[a] * np.tanh(y[a] * eps_star[a] / eps)
            norm = 0.0
            for b in range(l_size):
                gs = gain * S[b]
                for a in range(3):
                    W[i, b, a] = W[i, b, a] * decay + gs * y[a]  # eq. (35), for the next step
                    norm += W[i, b, a] * W[i, b, a]
            wnorm[i] = np.sqrt(norm)
        if filt:
            ef = np.exp(-hh / T)
            for a in range(3):
                alpha_f[i, a] = alpha[a] + (alpha_f[i, a] - alpha[a]) * ef
    return V1


@njit(cache=True, fastmath=False, nogil=True)
def vessel_step(i, t, eta, nu, tgt, rows0, ej, e_eta, e_nu, e_g, e_h, args, tau):
    """The law for vessel i in the harness's native loop (:class:`controllers.base.NativeStep`): :func:`step` on
    vessel i's own observation, as :meth:`controllers.region_tracking.RegionTracking.step` calls it for a fleet of
    one. ``args`` are the vessels' rows stacked (:meth:`controllers.region_tracking.VesselRegionTracking.native`);
    only row i is read or written. ``tgt`` is [q0 (2), dq0 and dpsi_d, ddq0 and ddpsi_d, psi_d]."""
    (pot, gains, eps_star, axis, vscale, M, Minv, DL, W, alpha_f, flags, alpha, P0, Pe, Qe, wnorm, V1, nedges,
     last_j, last_g, last_h) = args
    k = ej.shape[0]
    have_f = flags[i, 0] != 0.0
    if not have_f:
        alpha_f[i, :] = 0.0
    wnorm[i] = 0.0
    V1[i] = step(eta, nu, tgt[0:2], tgt[2:5], tgt[5:8], tgt[8], rows0, ej, e_eta, e_nu, e_g, e_h, pot[i], gains[i],
                 eps_star[i], axis[i], vscale[i], M[i], Minv[i], DL[i], W[i:i + 1], alpha_f[i:i + 1], have_f, tau,
                 alpha[i:i + 1], P0[i:i + 1], Pe[i, :k], Qe[i, :k], wnorm[i:i + 1])
    nedges[i] = k
    for r in range(k):  # the edges of the step, for the diagnostics' pairs and links
        last_j[i, r], last_g[i, r], last_h[i, r] = ej[r], e_g[r], e_h[r]
    flags[i, 0] = gains[i, G_FILTER]  # the filter's state is kept from the first step on; the analytic form has none
