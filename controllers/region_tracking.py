"""The adaptive neural region-tracking controller of Sun & Ge (2014), Section III, eqs. (21)-(35), decentralised.

For each vessel i, from its own observation only (own eta_i, nu_i; the target; neighbours j in G_i or H_i(t)). The
factories make one controller per vessel (:class:`VesselRegionTracking`, the per-vessel interface of
:mod:`controllers.base`), so each is handed nothing else:

* Step 1 (eqs. 21-27): z_{i,1} = eta_i - eta_{i,d}; the virtual control
  alpha_i = R_i^T (-k1 grad_{eta_i} V1 + eta_d_dot), with grad_{eta_i} V1 of eq. (20) from ``controllers.potentials``.
* Step 2 (eqs. 28-35): z_{i,2} = nu_i - alpha_i (eq. 22) and

      tau_i = -M R_i^T grad_{eta_i} V1 - k2 M z2 + C(nu) nu - kappa(nu) - W_hat^T S(Z) + M alpha_dot
              - eps* o tanh((M^-1 z2) o eps* / epsilon)                                              (eq. 34)
      W_hat_dot = Gamma (S(Z) (M^-1 z2)^T - sigma W_hat)                                             (eq. 35)

  with o the element-wise product (the paper's eps*_i tanh(z^T M^-1 eps*/epsilon) must be a 3-vector; this is the form
  for which Lemma 1 bounds each component, eq. (39)).
* alpha_dot, analytic (the paper's): alpha_dot = -S(r_i) alpha_i + R_i^T (-k1 d/dt grad_{eta_i} V1 + eta_d_ddot),
  where d/dt grad_{eta_i} V1 = H_{P_i0} (eta_dot_i - eta_d_dot) + 2 sum_j (H_{P_ij} + H_{Q_ij}) (q_dot_i - q_dot_j):
  the Hessians of the potentials, the target's derivatives (psi_d_ddot needs q0's third derivative) and the
  neighbours' velocities q_dot_j = R_j nu_j. S(r) alpha = [-r alpha_v, r alpha_u, 0].
  Or, with ``alpha_dot = "filter"``, a first-order command filter (dynamic surface control): alpha_f follows alpha
  with time constant T, alpha_dot = (alpha - alpha_f) / T, and z2 = nu - alpha_f.

Deviations from the paper, named where they act: the potentials' variant (see ``controllers.potentials``); W_hat
is a matrix (see ``controllers.rbf``); the adaptive law is integrated exactly over each control period with S and
z2 held (the paper's is continuous-time); tau is held over the control period (zero-order hold).

The baseline (``network=False``, scenario kind ``backstepping``) is the same law without the network and the robust
term: model-based backstepping with the nominal model only, to show what the adaptive part buys.

The controller knows only :class:`controllers.base.NominalModel`: M, C and kappa(nu) = -D_L nu. It never sees the
nonlinear damping or the disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.base import (ControllerContext, Diagnostics, NativeStep, NominalModel, Observation, Observations,
                              Parameter, declare, to_body, to_earth)
from controllers.potentials import (
    VARIANTS,
    PotentialParams,
    collision_potential,
    connectivity_potential,
    pair_gradient_hessian,
    target_potential,
)
from controllers.rbf import RBFNetwork, adapt


@dataclass(frozen=True)
class Gains:
    """Design constants of eqs. (33)-(35); their defaults are the factories' (``cybership-harness controllers --params
    region_tracking``)."""

    k1: float = 0.5  # 1/s: Step 1
    k2: float = 5.0  # 1/s: Step 2
    network: bool = True
    adaptation_gain: float = 5000.0  # Gamma (scalar times identity); large because y = M^-1 z2 is small
    sigma: float = 1e-5  # sigma-modification: the steady W is S y^T / sigma, so sigma must be small against y
    robust_bound: tuple = (2.0, 2.0, 0.5)  # eps*, N, N, N m
    robust_epsilon: float = 0.05  # epsilon of the tanh term
    rbf_per_axis: int = 5
    rbf_width: float = 0.6  # in normalised velocity units
    velocity_scale: tuple = (2.5, 1.5, 1.0)  # m/s, m/s, rad/s: Z = nu / velocity_scale
    alpha_dot: str = "analytic"  # or "filter"
    filter_time_constant: float = 0.05  # s


class RegionTracking:
    """Eqs. (21)-(35) for every vessel; each row uses only that vessel's observation.

    ``act`` runs the compiled form (:mod:`controllers.region_tracking_kernel`, one numba call per control step);
    :meth:`act_reference` is the readable numpy form, vectorised over vessels, kept as the reference the compiled
    one is tested against (``compiled=False`` makes ``act`` use it).
    """

    def __init__(self, potentials: PotentialParams, nominal: NominalModel, gains: Gains = Gains(), *,
                 compiled: bool = True, vessel: int = 0):
        self.vessel = int(vessel)  # the fleet index of row 0 (its diagnostics' pairs), when it runs for one vessel
        self.p = potentials
        self.nominal = nominal
        self.gains = gains
        self.compiled = compiled
        self.M = np.asarray(nominal.mass_matrix, float)
        self.Minv = np.linalg.inv(self.M)
        self.net = RBFNetwork.grid(gains.rbf_per_axis, gains.rbf_width, gains.velocity_scale)
        self.eps_star = np.asarray(gains.robust_bound, float)
        self._diagnostics = Diagnostics()
        self._last = None  # the compiled step's outputs, for the diagnostics (assembled only when read)
        self._packed_for = None
        self.potentials: dict = {}
        self.W = np.zeros((0, self.net.size, 3))
        self._alpha_f = None
        self._h = 0.0

    def reset(self, n_vessels: int, control_period: float) -> None:
        self.W = np.zeros((n_vessels, self.net.size, 3))
        self._alpha_f = None
        self._h = float(control_period)
        self._last = None
        self._diagnostics = Diagnostics()

    @property
    def diagnostics(self) -> Diagnostics:
        """What the last ``act`` offers for inspection (:class:`controllers.base.Diagnostics`)."""
        if self._last is not None:
            self._diagnostics = self._assemble(*self._last)
            self._last = None
        return self._diagnostics

    def _assemble(self, edge_i, edge_j, edge_in_g, edge_in_h, alpha, P0, Pe, Qe, wnorm, V1) -> Diagnostics:
        ei = edge_i + self.vessel  # fleet indices
        once = ei < edge_j
        in_h, in_g = once & edge_in_h, once & edge_in_g
        return Diagnostics(alpha=alpha, w_norm=wnorm if self.gains.network else None, P_i0=P0,
                           pairs=_pairs(ei, edge_j, in_h), P_ij=Pe[in_h], links=_pairs(ei, edge_j, in_g),
                           Q_ij=Qe[in_g], V1=float(V1))

    def _packed(self):
        """The potentials' and gains' constants as the kernel takes them (rebuilt when ``p`` or ``gains`` change)."""
        if self._packed_for is not None and self._packed_for[0] is self.p and self._packed_for[1] is self.gains:
            return self._packed_for[2]
        from controllers.potentials import GUARD

        p, g = self.p, self.gains
        pot = np.array([1.0 if p.variant == "paper" else 0.0, p.r0, p.L, p.r, -1.0 if p.R is None else p.R,
                        p.target_gain, p.heading_gain, p.region_smoothing, p.collision_gain, p.connectivity_gain,
                        GUARD])
        gains = np.array([g.k1, g.k2, float(g.network), g.adaptation_gain, g.sigma, g.robust_epsilon, g.rbf_width,
                          float(g.alpha_dot == "filter"), g.filter_time_constant, 0.0])
        axis = self.net.axis if self.net.axis is not None else np.zeros(0)
        packed = (pot, gains, np.asarray(g.robust_bound, float), np.ascontiguousarray(axis, dtype=float),
                  np.asarray(g.velocity_scale, float), np.ascontiguousarray(self.M),
                  np.ascontiguousarray(self.Minv), np.ascontiguousarray(self.nominal.linear_damping, dtype=float))
        self._packed_for = (self.p, self.gains, packed)
        return packed

    def act(self, obs: Observations) -> np.ndarray:
        if not self.compiled or self.net.axis is None:
            return self.act_reference(obs)
        return self.step(obs.eta, obs.nu, obs.target, obs.edge_i, obs.edge_j, obs.edge_eta, obs.edge_nu,
                         obs.edge_in_g, obs.edge_in_h)

    def step(self, eta, nu, tgt, edge_i, edge_j, edge_eta, edge_nu, edge_in_g, edge_in_h) -> np.ndarray:
        """The compiled step on the arrays of :class:`controllers.base.Observations` (``act`` unpacked)."""
        G_H, step = _kernel()
        pot, gains, eps_star, axis, vscale, M, Minv, DL = self._packed()
        gains[G_H] = self._h
        n = len(eta)
        have_f = self._alpha_f is not None
        if not have_f:
            self._alpha_f = np.zeros((n, 3))
        tau, alpha, P0, wnorm = np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.zeros(n)
        E = len(edge_i)
        Pe, Qe = np.empty(E), np.empty(E)
        V1 = step(np.ascontiguousarray(eta, dtype=float), np.ascontiguousarray(nu, dtype=float),
                  np.array(tgt.q0, float), np.array([tgt.dq0[0], tgt.dq0[1], tgt.dpsi_d]),
                  np.array([tgt.ddq0[0], tgt.ddq0[1], tgt.ddpsi_d]), float(tgt.psi_d), edge_i, edge_j,
                  edge_eta, edge_nu, edge_in_g, edge_in_h, pot, gains, eps_star, axis, vscale, M,
                  Minv, DL, self.W, self._alpha_f, have_f, tau, alpha, P0, Pe, Qe, wnorm)
        if self.gains.alpha_dot != "filter":
            self._alpha_f = None
        self._last = (edge_i, edge_j, edge_in_g, edge_in_h, alpha, P0, Pe, Qe, wnorm, V1)
        return tau

    def virtual_control(self, obs: Observations):
        """alpha_i, analytic alpha_dot_i and grad_{eta_i} V1 for every vessel (Step 1, and alpha_dot of Step 2).

        The potentials' values of this observation are kept in ``self.potentials`` (for the diagnostics)."""
        eta, nu, tgt = obs.eta, obs.nu, obs.target
        psi = eta[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        eta_dot = to_earth(c, s, nu)  # eq. (1)
        deta_d, ddeta_d = tgt.deta_d, tgt.ddeta_d
        P0, grad, H0 = target_potential(self.p, eta[:, :2] - tgt.q0, psi - tgt.psi_d)
        grad = grad.copy()
        dgrad = np.einsum("nij,nj->ni", H0, eta_dot - deta_d)
        self.potentials = {"P_i0": P0, "V1": float(P0.sum())}
        if len(obs.edge_i):
            ei = obs.edge_i
            q_ij = eta[ei, :2] - obs.edge_eta[:, :2]
            psi_j = obs.edge_eta[:, 2]
            qd_j = to_earth(np.cos(psi_j), np.sin(psi_j), obs.edge_nu[:, :2])
            qd_ij = eta_dot[ei, :2] - qd_j
            sq = np.einsum("ei,ei->e", q_ij, q_ij)
            P, dP, ddP = collision_potential(self.p, sq)
            Q, dQ, ddQ = connectivity_potential(self.p, sq)
            h, g = obs.edge_in_h.astype(float), obs.edge_in_g.astype(float)
            fleet_i = ei + self.vessel  # fleet indices (row 0 is vessel self.vessel when it runs for one vessel)
            once = fleet_i < obs.edge_j  # each unordered pair once (the edges list both directions)
            in_h, in_g = once & obs.edge_in_h, once & obs.edge_in_g
            self.potentials.update(  # V1 with ordered sums: every unordered pair counts twice
                pairs=np.stack([fleet_i[in_h], obs.edge_j[in_h]], axis=1), P_ij=P[in_h],
                links=np.stack([fleet_i[in_g], obs.edge_j[in_g]], axis=1), Q_ij=Q[in_g],
                V1=self.potentials["V1"] + float((h * P + g * Q).sum()))
            gE, HE = pair_gradient_hessian(h * dP + g * dQ, h * ddP + g * ddQ, q_ij)
            np.add.at(grad[:, :2], ei, 2.0 * gE)  # the factor 2 of grad V1 after eq. (20)
            np.add.at(dgrad[:, :2], ei, 2.0 * np.einsum("eij,ej->ei", HE, qd_ij))
        k1 = self.gains.k1
        w = -k1 * grad + deta_d
        wdot = -k1 * dgrad + ddeta_d
        alpha = to_body(c, s, w)
        r = nu[:, 2]
        # -S(r) alpha + R^T w_dot, with S(r) alpha = [-r alpha_v, r alpha_u, 0], in one expression: summed in another
        # order the result differs in the last bit, and the saturated scenario, chaotic under contact, ends 2 m away.
        alpha_dot = np.stack(
            [r * alpha[:, 1] + c * wdot[:, 0] + s * wdot[:, 1], -r * alpha[:, 0] - s * wdot[:, 0] + c * wdot[:, 1], wdot[:, 2]],
            axis=1,
        )
        return alpha, alpha_dot, grad

    def act_reference(self, obs: Observations) -> np.ndarray:
        """Eqs. (21)-(35) in readable numpy, vectorised over vessels: the reference for the compiled ``act``."""
        gains, M = self.gains, self.M
        nu = obs.nu
        alpha, alpha_dot, grad = self.virtual_control(obs)
        if gains.alpha_dot == "filter":
            T = gains.filter_time_constant
            if self._alpha_f is None:
                self._alpha_f = alpha.copy()
            alpha_used = self._alpha_f
            alpha_dot = (alpha - self._alpha_f) / T
        else:
            alpha_used = alpha
        psi = obs.eta[:, 2]
        body_grad = to_body(np.cos(psi), np.sin(psi), grad)
        z2 = nu - alpha_used  # eq. (22)
        y = z2 @ self.Minv.T  # M^-1 z2
        tau = (
            -body_grad @ M.T  # -M R^T grad V1
            - gains.k2 * z2 @ M.T
            + self.nominal.coriolis_times_nu(nu)
            - self.nominal.kappa(nu)
            + alpha_dot @ M.T
        )
        if gains.network:
            S = self.net.basis(nu)
            tau -= np.einsum("nlk,nl->nk", self.W, S)  # W_hat^T S(Z)
            tau -= self.eps_star * np.tanh(y * self.eps_star / gains.robust_epsilon)
            adapt(self.W, S, y, gains.adaptation_gain, gains.sigma, self._h, out=self.W)  # eq. (35), for the next step
        if gains.alpha_dot == "filter":
            self._alpha_f = alpha + (self._alpha_f - alpha) * np.exp(-self._h / gains.filter_time_constant)
        self._last = None
        self._diagnostics = Diagnostics(
            alpha=alpha_used.copy(), w_norm=np.sqrt(np.einsum("nlk,nlk->n", self.W, self.W)) if gains.network else None,
            **self.potentials)
        return tau


class VesselRegionTracking:
    """The law for one vessel, through the per-vessel interface (:class:`controllers.base.VesselController`): what
    the factories make, one per vessel. It runs :class:`RegionTracking` on vessel i's own
    :class:`controllers.base.Observation`, packed as a fleet of one (:meth:`~controllers.base.Observation.as_fleet`),
    and holds vessel i's adaptive weights W_hat_i (eq. (35)) and command filter alone.

    Bit-identical to row i of the fleet form: the compiled step computes each row from that vessel's own rows and
    its edge rows only, in their order (``tests/test_per_vessel.py`` checks it on the bundled scenarios). Only the
    diagnostics' V1 is summed in another order by the harness (vessel by vessel), so it may differ in the last bit.
    """

    def __init__(self, law: RegionTracking):
        self.law = law
        self._rows = {}  # edge_i of a fleet of one, by the number of edges

    def reset(self, n_vessels: int, control_period: float) -> None:
        self.n_vessels = int(n_vessels)
        self.law.reset(1, control_period)

    def act(self, observation: Observation) -> np.ndarray:
        if not self.law.compiled or self.law.net.axis is None:
            return self.law.act(observation.as_fleet())[0]
        o = observation
        k = len(o.edge_j)
        rows = self._rows.get(k)
        if rows is None:
            rows = self._rows[k] = np.zeros(k, dtype=int)
        return self.law.step(o.eta[None, :], o.nu[None, :], o.target, rows, o.edge_j, o.edge_eta, o.edge_nu,
                             o.edge_in_g, o.edge_in_h)[0]

    @property
    def diagnostics(self) -> Diagnostics:
        return self.law.diagnostics

    def native(self) -> NativeStep | None:
        """The compiled step for the harness's native loop (:class:`controllers.base.NativeStep`): the same kernel
        as :meth:`act` (:func:`controllers.region_tracking_kernel.vessel_step`), on this vessel's W_hat_i and command
        filter; None for the readable numpy form (``compiled=False``). Call after :meth:`reset`."""
        law = self.law
        if not law.compiled or law.net.axis is None:
            return None
        from controllers.region_tracking_kernel import G_H, vessel_step

        pot, gains, eps_star, axis, vscale, M, Minv, DL = law._packed()
        gains = gains.copy()
        gains[G_H] = law._h
        n_edges = max(self.n_vessels - 1, 0)  # the most edge rows one vessel can have: every other vessel
        have_f = law._alpha_f is not None
        args = (pot[None], gains[None], eps_star[None], axis[None], vscale[None], M[None], Minv[None], DL[None],
                law.W.copy(), np.zeros((1, 3)) if not have_f else law._alpha_f.copy(),
                np.array([[1.0 if have_f else 0.0]]), np.zeros((1, 3)), np.zeros(1), np.zeros((1, n_edges)),
                np.zeros((1, n_edges)), np.zeros(1), np.zeros(1), np.full(1, -1, dtype=np.int64),
                np.zeros((1, n_edges), dtype=np.int64), np.zeros((1, n_edges), dtype=bool),
                np.zeros((1, n_edges), dtype=bool))
        return NativeStep(vessel_step, args, self._load, _fleet_diagnostics)

    def _load(self, rows) -> None:
        """Take the state back from the native loop's rows (:meth:`native`)."""
        law = self.law
        W, alpha_f, flags, alpha, P0, Pe, Qe, wnorm, V1, nedges, edge_j, in_g, in_h = rows[8:]
        law.W[...] = W
        law._alpha_f = alpha_f.copy() if flags[0, 0] != 0.0 else None
        k = int(nedges[0])
        if k >= 0:  # the last step's outputs, for the diagnostics (as step() leaves them)
            law._last = (np.zeros(k, dtype=np.int64), edge_j[0, :k].copy(), in_g[0, :k].copy(), in_h[0, :k].copy(),
                         alpha.copy(), P0.copy(), Pe[0, :k].copy(), Qe[0, :k].copy(), wnorm.copy(), float(V1[0]))


def _fleet_diagnostics(args) -> Diagnostics:
    """The fleet's diagnostics from the native loop's stacked rows (:meth:`VesselRegionTracking.native`): the vessels'
    own (:meth:`RegionTracking._assemble` of each), joined in vessel order as the harness joins them, V1 summed
    vessel by vessel; ``tests/test_native_loop.py`` compares the recorded diagnostics of both loops bit for bit."""
    from controllers.region_tracking_kernel import G_NETWORK

    gains, alpha, P0, Pe, Qe, wnorm, V1, nedges, last_j, last_g, last_h = (args[1], *args[11:])
    n, width = last_j.shape
    rows = np.repeat(np.arange(n)[:, None], width, axis=1)
    valid = np.arange(width)[None, :] < nedges[:, None]
    once = valid & (rows < last_j)
    in_h, in_g = once & last_h, once & last_g
    network = bool(np.all(gains[:, G_NETWORK] != 0.0))
    return Diagnostics(alpha=alpha.copy(), w_norm=wnorm.copy() if network else None, P_i0=P0.copy(),
                       pairs=_pairs(rows, last_j, in_h), P_ij=Pe[in_h], links=_pairs(rows, last_j, in_g),
                       Q_ij=Qe[in_g], V1=float(sum(V1.tolist())))


def _pairs(ei: np.ndarray, ej: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(M, 2) the pairs (ei, ej) of the edges in ``mask`` (np.stack, without its cost on arrays this small)."""
    out = np.empty((int(np.count_nonzero(mask)), 2), dtype=ei.dtype)
    out[:, 0], out[:, 1] = ei[mask], ej[mask]
    return out


def _kernel():
    """The compiled step (imported at first use: importing numba costs half a second, and validating a scenario
    file does not need it)."""
    global _KERNEL
    if _KERNEL is None:
        from controllers import region_tracking_kernel

        _KERNEL = (region_tracking_kernel.G_H, region_tracking_kernel.step)
    return _KERNEL


_KERNEL = None


# --- factories (registered as the kinds region_tracking and backstepping, see harness.scenarios.registry) ------

#: Keywords of the factories that shape the potentials (eqs. (8)-(10)); the rest are :class:`Gains`.
POTENTIAL_KEYWORDS = ("heading_gain", "region_smoothing", "collision_gain", "connectivity_gain")
#: c_i of P_i0 (eq. (8)) when the scenario gives none, by variant: the paper's quartic needs a much smaller gain.
DEFAULT_TARGET_GAIN = {"smooth": 1.0, "paper": 0.02}

_G = Gains()
_P = PotentialParams(r0=1.0, L=1.0, r=2.0, R=3.0)  # only its gains' defaults are read

#: The parameters of both laws: the potentials (eqs. (8)-(10)), the backstepping gains (eqs. (21)-(34)), alpha_dot.
LAW = (
    Parameter("potentials", "str", "smooth", "", "smooth (C^2 variant) or paper (eqs. (8)-(10) as printed)",
              choices=VARIANTS),
    Parameter("k1", float, _G.k1, "1/s", "Step 1 gain: alpha = R^T (-k1 grad V1 + eta_d_dot)", positive=True),
    Parameter("k2", float, _G.k2, "1/s", "Step 2 gain on z2 (eq. (34))", positive=True),
    Parameter("target_gain", float, None, "-", "c_i of P_i0 (eq. (8))", positive=True,
              default_doc=", ".join(f"{g} ({v})" for v, g in DEFAULT_TARGET_GAIN.items())),
    Parameter("heading_gain", float, _P.heading_gain, "-", "c_psi of the heading term (smooth only)",
              nonnegative=True),
    Parameter("region_smoothing", float, _P.region_smoothing, "m", "delta of the C^2 region ramp (smooth only)",
              positive=True),
    Parameter("collision_gain", float, _P.collision_gain, "-", "c_ij of P_ij (eq. (9))", positive=True),
    Parameter("connectivity_gain", float, _P.connectivity_gain, "-", "c'_ij of Q_ij (eq. (10))", positive=True),
    Parameter("known_damping", "str", "linear", "", "kappa(nu) the controller knows: linear (-D_L nu) or none",
              choices=("linear", "none")),
    Parameter("alpha_dot", "str", _G.alpha_dot, "", "analytic (the paper's) or filter (dynamic surface)",
              choices=("analytic", "filter")),
    Parameter("filter_time_constant", float, _G.filter_time_constant, "s", "command filter time constant",
              positive=True),
)
#: The parameters of the adaptive part, the RBF network and the robust term (eqs. (34)-(35)): region_tracking only.
NETWORK = (
    Parameter("adaptation_gain", float, _G.adaptation_gain, "-", "Gamma of eq. (35)", positive=True),
    Parameter("sigma", float, _G.sigma, "-", "sigma-modification of eq. (35)", nonnegative=True),
    Parameter("robust_bound", "vec3", _G.robust_bound, "N, N, N m", "eps* of the tanh term (eq. (34))"),
    Parameter("robust_epsilon", float, _G.robust_epsilon, "-", "epsilon of the tanh term", positive=True),
    Parameter("rbf_per_axis", int, _G.rbf_per_axis, "", "RBF centres per axis of Z (l = n^3)", positive=True),
    Parameter("rbf_width", float, _G.rbf_width, "-", "RBF width, in units of Z", positive=True),
    Parameter("velocity_scale", "vec3", _G.velocity_scale, "m/s, m/s, rad/s",
              "normalisation of the network input Z = nu / velocity_scale"),
)


@declare(*LAW, *NETWORK, needs_target=True, per_vessel=True)
def region_tracking(context: ControllerContext, **keywords) -> VesselRegionTracking:
    """Factory of kind ``region_tracking``: the paper's adaptive neural law, eqs. (21)-(35), one controller per
    vessel (``context.vessel``)."""
    return VesselRegionTracking(make_law(context, network=True, **keywords))


@declare(*LAW, needs_target=True, per_vessel=True)
def backstepping(context: ControllerContext, **keywords) -> VesselRegionTracking:
    """Factory of kind ``backstepping``: the same law without the network and the robust term (the baseline), one
    controller per vessel."""
    return VesselRegionTracking(make_law(context, network=False, **keywords))


def make_law(context: ControllerContext, *, network: bool, potentials: str = "smooth",
             target_gain: float | None = None, known_damping: str = "linear", **keywords) -> RegionTracking:
    """The law from the context's geometry and nominal model: for the whole fleet, vectorised, or, when
    ``context.vessel`` is set, for that vessel (row 0 of a fleet of one). ``known_damping = "none"`` withholds even
    the linear damping D_L; the other keywords are the potentials' gains (:data:`POTENTIAL_KEYWORDS`) and
    :class:`Gains`."""
    if context.target_radius is None:
        raise ValueError("the region-tracking law needs a target region ([target])")
    if known_damping not in ("linear", "none"):
        raise ValueError(f"known_damping must be 'linear' or 'none', got {known_damping!r}")
    unknown = sorted(set(keywords) - set(POTENTIAL_KEYWORDS) - set(Gains.__dataclass_fields__))
    if unknown:
        known = sorted(set(POTENTIAL_KEYWORDS) | set(Gains.__dataclass_fields__) - {"network"})
        raise TypeError(f"unknown keyword(s) {', '.join(unknown)}; it takes potentials, target_gain, known_damping, "
                        f"{', '.join(known)}")
    shape = {k: keywords.pop(k) for k in POTENTIAL_KEYWORDS if k in keywords}
    potentials_params = PotentialParams(
        r0=context.target_radius, L=context.collision_distance, r=context.danger_radius,
        R=context.communication_radius, variant=potentials,
        target_gain=target_gain if target_gain is not None else DEFAULT_TARGET_GAIN[potentials], **shape,
    )
    nominal = context.nominal
    if known_damping == "none":
        nominal = NominalModel(nominal.mass_matrix, np.zeros((3, 3)))
    return RegionTracking(potentials_params, nominal, Gains(network=network, **keywords),
                          vessel=context.vessel or 0)
