"""CyberShip II's thrusters and rudders: the force maps (Skjetne, Smogeli & Fossen, MIC 25(1),
2004), vectorised over vessels. The numbers are :class:`harness.truth.params.ThrusterParameters`.

With ``[fleet] actuators = "thrusters"`` they are the forces of the fleet's actuators (:func:`harness.truth.fleet.
add_thrusters`). MuJoCo's actuators hold the commands and their lags (the activations, the actual propeller speeds n
(rev/s) and rudder angles delta (rad)); the forces are applied by the hydrodynamics callback, as the generalised force
R(psi) B f, at every integrator stage, from the actual n and delta and the surge speed relative to the water u_r (m/s):
:class:`ThrusterForces` here (the numpy reference) and its compiled twin in :mod:`harness.truth.native_kernel`,
which is checked against it before a run uses it.

* Main propellers: T = Tp_nn |n| n - Tp_nu |n| u_r for n >= n_u = max(0, Tp_nu u_r / Tp_nn); T = Tm_nn |n| n -
  Tm_nu |n| u_r for n <= n_l = min(0, Tm_nu u_r / Tm_nn); 0 in between (the maps are continuous: each is 0 at its
  bound).
* Bow thruster: T3 = T3_nn |n3| n3.
* Rudder inflow: u_rud = u_r + k_u (sqrt(max(0, 8 T / (pi rho d^2) + u_r^2)) - u_r) for u_r >= 0 (the propeller's
  slipstream, T of the propeller in front), and u_r otherwise.
* Rudder lift: L = (L_d delta - L_dd |delta| delta) |u_rud| u_rud, with the ahead coefficients for u_rud >= 0 and
  the astern ones otherwise.
* tau = B f, f = [T1, T2, T3, L1, L2], B the sites' geometry: the moment of each force about CO is x F_y - y F_x.
"""

from __future__ import annotations

import numpy as np

from harness.truth.params import CYBERSHIP2_THRUSTERS, ThrusterParameters


def propeller_thrust(n, u_r, p: ThrusterParameters = CYBERSHIP2_THRUSTERS) -> np.ndarray:
    """Main propeller thrust (N) at speed n (rev/s) and relative surge speed u_r (m/s)."""
    n, u_r = np.broadcast_arrays(np.asarray(n, float), np.asarray(u_r, float))
    n_u = np.maximum(0.0, p.Tp_nu * u_r / p.Tp_nn)
    n_l = np.minimum(0.0, p.Tm_nu * u_r / p.Tm_nn)
    forward = p.Tp_nn * np.abs(n) * n - p.Tp_nu * np.abs(n) * u_r
    reverse = p.Tm_nn * np.abs(n) * n - p.Tm_nu * np.abs(n) * u_r
    return np.where(n >= n_u, forward, np.where(n <= n_l, reverse, 0.0))


def bow_thrust(n3, p: ThrusterParameters = CYBERSHIP2_THRUSTERS) -> np.ndarray:
    """Bow tunnel thruster force (N, sway) at speed n3 (rev/s)."""
    n3 = np.asarray(n3, float)
    return p.T3_nn * np.abs(n3) * n3


def rudder_inflow(thrust, u_r, p: ThrusterParameters = CYBERSHIP2_THRUSTERS) -> np.ndarray:
    """The water speed at a rudder (m/s): the relative surge speed sped up by the slipstream of the propeller in
    front (thrust in N) when going ahead."""
    thrust, u_r = np.broadcast_arrays(np.asarray(thrust, float), np.asarray(u_r, float))
    slip = np.sqrt(np.maximum(0.0, 8.0 * thrust / (np.pi * p.rho * p.propeller_diameter**2) + u_r**2))
    return np.where(u_r >= 0.0, u_r + p.k_u * (slip - u_r), u_r)


def rudder_lift(delta, u_rud, p: ThrusterParameters = CYBERSHIP2_THRUSTERS) -> np.ndarray:
    """Rudder lift (N, sway) at angle delta (rad) and inflow u_rud (m/s)."""
    delta, u_rud = np.broadcast_arrays(np.asarray(delta, float), np.asarray(u_rud, float))
    ahead = u_rud >= 0.0
    L_d = np.where(ahead, p.L_d_ahead, p.L_d_astern)
    L_dd = np.where(ahead, p.L_dd_ahead, p.L_dd_astern)
    return (L_d * delta - L_dd * np.abs(delta) * delta) * np.abs(u_rud) * u_rud


def allocation_matrix(p: ThrusterParameters = CYBERSHIP2_THRUSTERS) -> np.ndarray:
    """B (3, 5): tau = B f for f = [T1, T2, T3, L1, L2], from the sites and directions (moment x F_y - y F_x)."""
    sites, directions = p.sites, p.directions
    return np.stack([directions[:, 0], directions[:, 1],
                     sites[:, 0] * directions[:, 1] - sites[:, 1] * directions[:, 0]])


def forces(command_state, u_r, p: ThrusterParameters = CYBERSHIP2_THRUSTERS) -> np.ndarray:
    """f (N, 5) = [T1, T2, T3, L1, L2] of the actual [n1, n2, n3, delta1, delta2] (N, 5) at relative surge speeds
    u_r (N,): each rudder in the slipstream of the propeller in front of it."""
    x = np.asarray(command_state, float)
    u_r = np.asarray(u_r, float)
    T1, T2 = propeller_thrust(x[:, 0], u_r, p), propeller_thrust(x[:, 1], u_r, p)
    T3 = bow_thrust(x[:, 2], p)
    L1 = rudder_lift(x[:, 3], rudder_inflow(T1, u_r, p), p)
    L2 = rudder_lift(x[:, 4], rudder_inflow(T2, u_r, p), p)
    return np.stack([T1, T2, T3, L1, L2], axis=1)


#: The numbers the compiled maps read (:mod:`harness.truth.thrusters_compiled`), in this order (:func:`numbers`).
NUMBERS = ("Tp_nn", "Tp_nu", "Tm_nn", "Tm_nu", "T3_nn", "k_u", "rho", "propeller_diameter", "L_d_ahead", "L_dd_ahead",
           "L_d_astern", "L_dd_astern", "n_max", "n3_max", "delta_max")


def numbers(p: ThrusterParameters = CYBERSHIP2_THRUSTERS) -> np.ndarray:
    """The :data:`NUMBERS` of a table, as the compiled maps take them."""
    return np.array([getattr(p, name) for name in NUMBERS], dtype=np.float64)


def relative_surge(psi, u, current_velocity=None) -> np.ndarray:
    """u_r = u - (R(psi)^T [V_c, 0])_x, the surge speed relative to the water (m/s), of the body-frame surge speed u
    (m/s) at heading psi in a current of earth-frame velocity V_c (m/s; still water when None)."""
    psi, u = np.asarray(psi, float), np.asarray(u, float)
    if current_velocity is None:
        return u.copy()
    return u - (np.cos(psi) * current_velocity[0] + np.sin(psi) * current_velocity[1])


class ThrusterForces:
    """The body-frame forces tau = B f of one fleet's thrusters at an integrator stage, in numpy: what the
    hydrodynamics callback adds to eq. (2)'s right-hand side (:class:`harness.truth.hydrodynamics.Hydrodynamics`), the
    reference the compiled callback (:mod:`harness.truth.native_kernel`) is checked against, and the path that runs
    without numba.

    :meth:`tau` maps the actual activations [n1, n2, n3, delta1, delta2] of each vessel (MuJoCo's ``act``) at the
    vessel's u_r now (:func:`forces`) through B (:func:`allocation_matrix`).
    """

    def __init__(self, model, index, params: ThrusterParameters = CYBERSHIP2_THRUSTERS, current=None):
        self.params = params
        self.current = current
        self.B = allocation_matrix(params)
        self._psi, self._dof = index.qpos[:, 2], index.dof
        self.act = model.actuator_actadr[index.thruster]  # (N, 5) activation addresses

    def tau(self, d) -> np.ndarray:
        """(N, 3): B f of every vessel at the state of ``d`` (an ``MjData``), body frame [X, Y, N]."""
        vc = None if self.current is None else self.current.velocity(d.time)
        psi = d.qpos[self._psi]
        xd, yd = d.qvel[self._dof[:, 0]], d.qvel[self._dof[:, 1]]
        u_r = relative_surge(psi, np.cos(psi) * xd + np.sin(psi) * yd, vc)  # eq. (1): u = (R^T eta_dot)_x
        return forces(d.act[self.act], u_r, self.params) @ self.B.T
