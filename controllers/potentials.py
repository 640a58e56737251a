"""Artificial potentials of Sun & Ge (2014), Section II-B, with analytic gradients and Hessians.

* P_i0, target tracking, eq. (8); P_ij, collision avoidance, eq. (9); Q_ij, connectivity maintenance, eq. (10);
* V1 = sum_i P_i0 + sum_i sum_{j in H_i} P_ij + sum_i sum_{j in G_i} Q_ij (Section III), ordered sums, so each
  unordered pair counts twice;
* grad_{eta_i} V1 = dP_i0/deta_i + 2 sum_{j in H_i} dP_ij/deta_i + 2 sum_{j in G_i} dQ_ij/deta_i (after eq. (20)).
  With the ordered sums above, the factor 2 makes this the exact gradient of V1 (P_ij = P_ji depends on
  ||q_i - q_j|| only); the tests check it against finite differences.

Two variants, chosen by ``PotentialParams.variant``:

``"paper"`` -- eqs. (8)-(10) as printed, with the two repairs any implementation needs:
  heading errors are taken on the circle (smallest signed angle; the paper's psi_d uses atan, the harness gives
  atan2 continued in time), and the logarithms are evaluated on a guarded domain (see below). Its defects remain
  and are the reason it is not the default:

  * P_i0 (eq. 8) is discontinuous at the region boundary: just outside, F_i = (psi_i - psi_d)^2 != 0, so P_i0 jumps
    from 0 to (c/2)(psi_i - psi_d)^4;
  * inside the region grad_psi P_i0 = 0, so heading is never corrected (yaw only follows psi_d_dot);
  * P_ij (eq. 9) with (ln x)^2 is C^1 at ||q_ij|| = r but not C^2: its Hessian, and so the analytic alpha_dot,
    jumps there.

``"smooth"`` (default) -- a C^2 variant with the same properties (the lists after eqs. 8-10):

  * P_i0 = (c/2) rho(e) + c_psi (1 - cos(psi_i - psi_d)), with e = ||q_i - q0|| - r0 and rho(e) = e^3 / (e + delta)
    for e > 0, 0 inside. rho is C^2 at the boundary and grows like e^2 far away, so the pull towards the region is a
    spring in the distance to it (eq. 8's (c/2) F^2 grows like ||q~||^4 and commands speeds that grow with the cube
    of the distance). The heading term is separate, periodic, and acts everywhere, so heading converges to psi_d
    inside the region too. The position part satisfies properties 1-3 of eq. (8) exactly.
  * P_ij = c_ij (ln x)^3, x = (r^2 - L^2) / (||q_ij||^2 - L^2), for ||q_ij|| <= r, else 0: C^2 at r, and properties
    1-4 of eq. (9) hold.
  * Q_ij is eq. (10) unchanged (already smooth on its domain).

Domain guard (both variants): the logarithms of eqs. (9)-(10) are undefined for ||q_ij|| <= L and ||q_ij|| >= R.
Outside ``GUARD`` of those limits the squared distance is clamped, so the controller returns large but finite
forces instead of NaN; the harness reports leaving a barrier's domain as a failed claim.

All functions are vectorised: over vessels (N, ...) for P_i0, over pairs (E, ...) for P_ij and Q_ij.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GUARD = 1e-6  # fraction of the barrier's range kept between the clamped distance and the singularity

VARIANTS = ("smooth", "paper")


def wrap_angle(a):
    """Smallest signed angle equal to a modulo 2 pi, in [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class PotentialParams:
    """Geometry (m) and gains of the potentials. Gains are dimensionless multipliers of the potentials' units."""

    r0: float  # target region radius
    L: float  # collision distance (hull length)
    r: float  # danger radius
    R: float | None  # communication radius (None: no connectivity potential)
    variant: str = "smooth"
    target_gain: float = 1.0  # c_i of eq. (8)
    heading_gain: float = 1.0  # c_psi (smooth variant only)
    region_smoothing: float = 0.5  # delta (m) of rho (smooth variant only)
    collision_gain: float = 1.0  # c_ij of eq. (9)
    connectivity_gain: float = 1.0  # c'_ij of eq. (10)

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if not (0 < self.L < self.r) or (self.R is not None and not self.r < self.R):
            raise ValueError(f"need 0 < L < r < R, got L={self.L}, r={self.r}, R={self.R}")


# --- P_i0, eq. (8) ------------------------------------------------------------------------------------------------


def target_potential(p: PotentialParams, q_tilde: np.ndarray, psi_tilde: np.ndarray, hessian: bool = True):
    """P_i0 of eq. (8) (or its smooth variant), its gradient and Hessian with respect to eta_i.

    q_tilde = q_i - q0 (N, 2), psi_tilde = psi_i - psi_d (N,) (wrapped here). Returns (P (N,), grad (N, 3),
    hess (N, 3, 3)), the derivatives with respect to (x_i, y_i, psi_i); those with respect to eta_d are their
    negatives. With ``hessian=False`` the Hessian is left zero (cheaper, for V1 alone).
    """
    q_tilde = np.asarray(q_tilde, float)
    psi_tilde = wrap_angle(psi_tilde)
    n = len(q_tilde)
    P = np.zeros(n)
    grad = np.zeros((n, 3))
    hess = np.zeros((n, 3, 3))
    d2 = np.einsum("ni,ni->n", q_tilde, q_tilde)
    g = d2 - p.r0**2  # R_Ti of Section II-A
    out = g > 0
    if p.variant == "paper":
        c = p.target_gain
        F = g + psi_tilde**2  # eq. (6)
        qo, Fo, so = q_tilde[out], F[out], psi_tilde[out]
        P[out] = 0.5 * c * Fo**2
        dF = np.concatenate([2 * qo, 2 * so[:, None]], axis=1)  # dF/deta (M, 3)
        grad[out] = c * Fo[:, None] * dF
        if not hessian:
            return P, grad, hess
        d2F = np.zeros((len(qo), 3, 3))
        d2F[:, 0, 0] = d2F[:, 1, 1] = d2F[:, 2, 2] = 2.0
        hess[out] = c * (np.einsum("mi,mj->mij", dF, dF) + Fo[:, None, None] * d2F)
        return P, grad, hess
    # smooth variant
    c, delta = p.target_gain, p.region_smoothing
    d = np.sqrt(d2[out])
    e = d - p.r0
    qo = q_tilde[out]
    rho = e**3 / (e + delta)
    drho = (2 * e**3 + 3 * delta * e**2) / (e + delta) ** 2
    ddrho = (2 * e**3 + 6 * delta * e**2 + 6 * delta**2 * e) / (e + delta) ** 3
    P[out] = 0.5 * c * rho
    unit = qo / d[:, None]
    grad[out, :2] = 0.5 * c * drho[:, None] * unit
    ch = p.heading_gain
    P += ch * (1.0 - np.cos(psi_tilde))
    grad[:, 2] = ch * np.sin(psi_tilde)
    if hessian:
        outer = np.einsum("mi,mj->mij", unit, unit)
        eye = np.eye(2)[None]
        hess[out, :2, :2] = 0.5 * c * (ddrho[:, None, None] * outer + (drho / d)[:, None, None] * (eye - outer))
        hess[:, 2, 2] = ch * np.cos(psi_tilde)
    return P, grad, hess


# --- P_ij, eq. (9), and Q_ij, eq. (10), as functions of s = ||q_ij||^2 --------------------------------------------


def collision_potential(p: PotentialParams, s: np.ndarray):
    """P_ij of eq. (9) (or its smooth variant) and its first two derivatives with respect to s = ||q_ij||^2.

    P = c_ij (ln x)^k, x = (r^2 - L^2)/(s - L^2), for s <= r^2 (k = 2 paper, 3 smooth), else 0.
    """
    s = np.asarray(s, float)
    L2, r2 = p.L**2, p.r**2
    inside = s <= r2
    si = np.maximum(s[inside], L2 + GUARD * (r2 - L2))
    k = 2 if p.variant == "paper" else 3
    c = p.collision_gain
    ell = np.log((r2 - L2) / (si - L2))
    P = np.zeros_like(s)
    dP = np.zeros_like(s)
    ddP = np.zeros_like(s)
    P[inside] = c * ell**k
    dP[inside] = -c * k * ell ** (k - 1) / (si - L2)
    ddP[inside] = c * k * ((k - 1) * ell ** (k - 2) + ell ** (k - 1)) / (si - L2) ** 2
    return P, dP, ddP


def connectivity_potential(p: PotentialParams, s: np.ndarray):
    """Q_ij of eq. (10) and its first two derivatives with respect to s = ||q_ij||^2 (same in both variants).

    Q = c'_ij m^2, m = ln(R^2 / (R^2 - s)).
    """
    s = np.asarray(s, float)
    if p.R is None:
        z = np.zeros_like(s)
        return z, z, z
    R2 = p.R**2
    s = np.minimum(s, R2 * (1.0 - GUARD))
    c = p.connectivity_gain
    m = np.log(R2 / (R2 - s))
    return c * m**2, 2 * c * m / (R2 - s), 2 * c * (1.0 + m) / (R2 - s) ** 2


def pair_gradient_hessian(dP: np.ndarray, ddP: np.ndarray, q_ij: np.ndarray):
    """Gradient (E, 2) and Hessian (E, 2, 2) with respect to q_i of a pair potential f(s), s = ||q_i - q_j||^2.

    grad = 2 f'(s) q_ij; hess = 4 f''(s) q_ij q_ij^T + 2 f'(s) I. With respect to q_j both change sign.
    """
    grad = 2.0 * dP[:, None] * q_ij
    hess = 4.0 * ddP[:, None, None] * np.einsum("ei,ej->eij", q_ij, q_ij) + 2.0 * dP[:, None, None] * np.eye(2)[None]
    return grad, hess


# --- V1 of the whole fleet (a centralised reference, for the harness and the tests) -------------------------------


def fleet_potentials(p: PotentialParams, eta: np.ndarray, eta_d: np.ndarray, g_edges: np.ndarray,
                     pairs: np.ndarray | None = None, *, gradient: bool = True):
    """All terms of V1 for the whole fleet, from the full state.

    eta (N, 3); eta_d = [q0x, q0y, psi_d]; g_edges (K, 2) unordered initial links (i < j) of eq. (5); pairs (M, 2)
    unordered pairs (i < j) that include every pair within r (P_ij is zero beyond r), by default all pairs.
    Returns a dict: P0 (N,), pairs and P_pairs (M,), Q (K,), V1 (ordered sums, so pairs count twice), and
    grad (N, 3) = grad_{eta_i} V1 of eq. (20) (None with ``gradient=False``, for V1 alone).
    """
    eta = np.asarray(eta, float)
    n = len(eta)
    P0, g0, _ = target_potential(p, eta[:, :2] - eta_d[:2], eta[:, 2] - eta_d[2], hessian=False)
    grad = g0.copy()
    if pairs is None:
        pairs = np.stack(np.triu_indices(n, 1), axis=1)
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    iu, ju = pairs[:, 0], pairs[:, 1]
    q_ij = eta[iu, :2] - eta[ju, :2]
    s = np.einsum("ei,ei->e", q_ij, q_ij)
    Pp, dPp, _ = collision_potential(p, s)
    g_edges = np.asarray(g_edges, dtype=int).reshape(-1, 2)
    q_g = eta[g_edges[:, 0], :2] - eta[g_edges[:, 1], :2]
    Q, dQ, _ = connectivity_potential(p, np.einsum("ei,ei->e", q_g, q_g))
    V1 = P0.sum() + 2.0 * Pp.sum() + 2.0 * Q.sum()
    if not gradient:
        return {"P0": P0, "P_pairs": Pp, "pairs": pairs, "Q": Q, "V1": V1, "grad": None}
    gp = 2.0 * dPp[:, None] * q_ij
    np.add.at(grad[:, :2], iu, 2.0 * gp)
    np.add.at(grad[:, :2], ju, -2.0 * gp)
    gq = 2.0 * dQ[:, None] * q_g
    np.add.at(grad[:, :2], g_edges[:, 0], 2.0 * gq)
    np.add.at(grad[:, :2], g_edges[:, 1], -2.0 * gq)
    return {"P0": P0, "P_pairs": Pp, "pairs": pairs, "Q": Q, "V1": V1, "grad": grad}
