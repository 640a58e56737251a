"""Hydrodynamics MuJoCo lacks, applied in every physics step through the passive callback.

MuJoCo's rigid body (mass m at x_g, I_z about CO; see :mod:`harness.truth.fleet`) already gives the rigid-body part of
eq. (2), ``M_RB nu_dot + C_RB(nu) nu``. This module adds everything else in eq. (2) of Sun & Ge (2014):

* the added mass M_A = M - M_RB, applied **exactly**: the vessel's 3x3 block of MuJoCo's mass matrix ``d.M`` is set
  to ``R M R^T``, M the whole of eq. (2)'s (MuJoCo's own block there is ``R M_RB R^T``), and the matrix is refactored
  (``mj_factorM``), so qacc solves the full system ``(M_RB + M_A) nu_dot = ...`` of the current step. The block is
  assigned, not added to, so the callback gives the same M however often MuJoCo calls it on one state (finite
  differencing, ``mjd_transitionFD``, runs the velocity stage without the position stage). No lagged accelerations
  are used;
* the added-mass Coriolis terms ``C_A(nu) nu = C(nu) nu - C_RB(nu) nu`` (C of eq. (2), C_RB of the rigid body);
* the full nonlinear damping ``D(nu) nu`` with every coefficient of :class:`harness.truth.params.VesselParameters`;
* the thrusters' forces ``tau = B f`` (``fleet.actuators = "thrusters"``, :class:`harness.truth.thrusters.ThrusterForces`:
  MuJoCo's actuators hold only their lags, see :func:`harness.truth.fleet.add_thrusters`), or, with
  ``physics.actuation = "callback"``, the ideal tau;
* the environmental force ``R(psi)^T d(t)``, with d in the earth frame (:mod:`harness.truth.disturbances`);
* the waves' first-order loads and slowly varying drift (``[waves]``, :mod:`harness.truth.waves`), which depend on the
  heading;
* an ocean current (``[current]``), earth-fixed and irrotational with velocity V_c: the motion is then
  ``M_RB nu_dot + C_RB(nu) nu + M_A nu_r_dot + C_A(nu_r) nu_r + D(nu_r) nu_r = tau + R^T d`` with
  ``nu_r = nu - nu_c``, ``nu_c = R(psi)^T [V_c, 0]`` (the relative-velocity form of Fossen's Handbook of Marine
  Craft Hydrodynamics and Motion Control, and of his MSS toolbox). For a constant V_c,
  ``nu_c_dot = -S(r) nu_c``, so ``M_A nu_r_dot = M_A nu_dot + M_A S(r) nu_c``, and the force below becomes the
  same expression in nu_r: ``R [M_A S(r) nu_r - C_A(nu_r) nu_r - D(nu_r) nu_r]`` (r_r = r: the current does not
  turn). One subtraction, in both callbacks. A current that changes (``gauss_markov``) adds the term of its own
  acceleration, ``nu_c_dot = -S(r) nu_c + R^T [V_c_dot, 0]``, so ``+ R M_A R^T [V_c_dot, 0]``.

Derivation. With qvel = R nu (eq. (1)) and R_dot = R S(r), nu_dot = R^T qacc - S(r) nu, where S(r) nu = [-r v, r u, 0].
The body-frame force MuJoCo lacks is f = -M_A nu_dot - C_A(nu) nu - D(nu) nu + R^T d, a generalised force R f, so

    (M_mujoco + R M_A R^T) qacc = ... + R [M_A S(r) nu - C_A(nu) nu - D(nu) nu] + d.

The matrix part goes into ``d.M`` (as ``R M R^T``, the rigid body's part included), the rest into
``d.qfrc_passive``.

**Contacts at every integrator stage.** MuJoCo detects contacts in the position stage, before the passive
callback, so the callback sees the contacts of every stage of every physics step (RK4: four). It logs each one,
(time, geom1, geom2, dist), in :attr:`Hydrodynamics.contact_log` (dist < 0 is a penetration); the simulation
drains the log every control period (:meth:`harness.truth.physics.Simulation.take_contacts`). Logging costs nothing while
no hull touches another: one read of ``ncon``.

MuJoCo's passive callback is global to the process. One dispatcher looks the ``MjData`` up in a registry
(:func:`register`), so several simulations, run one after another or interleaved, each get their own hydrodynamics
and never each other's. An unregistered ``MjData`` gets nothing (or the callback that was installed before ours, if
any). The dispatcher is installed only while the harness steps (:func:`installed`).

Known limitation: MuJoCo projects contact constraints (``efc_AR``, used for constraint softness) in its position
stage, before the passive callback runs, so during a vessel-vessel contact the constraint regulariser is computed
from the rigid-body inertia; the contact dynamics themselves use the full mass matrix with the Newton and CG
solvers. The PGS solver and noslip iterations work on that regulariser alone, so under them contacts would ignore
the added mass: :class:`harness.truth.physics.Simulation` refuses them, and the option flags under which MuJoCo would
not call the callback at all.
"""

from __future__ import annotations

import weakref
from typing import Callable, Protocol

import mujoco
import numpy as np

from harness.truth.kinematics import to_body, to_earth
from harness.truth.params import VesselParameters


class Disturbance(Protocol):
    """Environmental force d(t) of eq. (2), earth frame."""

    def force(self, t: float) -> np.ndarray | None:
        """(N, 3) array [Fx (N), Fy (N), Mz (N m)] per vessel at time t, or None for no force."""


def _csr_position(model, row: int, col: int) -> int:
    """Index into ``d.M`` (CSR, lower triangle) of entry (row, col), row >= col."""
    start = model.M_rowadr[row]
    cols = model.M_colind[start : start + model.M_rownnz[row]]
    hits = np.flatnonzero(cols == col)
    if len(hits) != 1:
        raise RuntimeError(
            f"MuJoCo's sparse mass matrix has no entry ({row}, {col}); the vessel block is not stored in full "
            "(is the body 'simple'?), so the added mass cannot be applied exactly"
        )
    return int(start + hits[0])


#: Rows of the contact log between two drains (a control period): a pile of hulls overflows it, which is reported.
CONTACT_CAPACITY = 65536

#: The velocity features that every term of f is linear in (see :func:`force_coefficients`).
FEATURES = ("u", "|u|u", "u^3", "v", "|v|v", "|r|v", "r", "|v|r", "|r|r", "vr", "rr", "ur", "uv")


def force_coefficients(p: VesselParameters) -> np.ndarray:
    """W (13, 3) with f = phi(nu) W, phi the :data:`FEATURES`, f = M_A S(r) nu - C_A(nu) nu - D(nu) nu (body frame).

    Worked out from eq. (2) once, so the callback does one matrix product. With a_ij the entries of M_A and
    c13 = -m22 v - m23 r, c23 = m11 u (paper), C_RB nu = [-m x_g r^2 - m v r, m u r, m x_g u r] (rigid body):

    * f_X = -a11 v r - c13 r + (C_RB nu)_X - d11 u           = (m22 - m11) v r + a23 r^2 - d11(u) u
    * f_Y =  a22 u r - c23 r + (C_RB nu)_Y - d22 v - d23 r   = (a22 - a11) u r - d22(nu) v - d23(nu) r
    * f_N =  a32 u r + c13 u + c23 v + (C_RB nu)_N - d32 v - d33 r = (m11 - m22) u v - d32(nu) v - d33(nu) r

    (the u r terms of f_N cancel because a32 = a23). The damping terms carry every coefficient of the table, e.g.
    -d11(u) u = X_u u + X_|u|u |u| u + X_uuu u^3.
    """
    ma = p.added_mass_matrix
    W = np.zeros((len(FEATURES), 3))
    col = {name: i for i, name in enumerate(FEATURES)}
    W[col["u"], 0], W[col["|u|u"], 0], W[col["u^3"], 0] = p.X_u, p.X_absu_u, p.X_uuu
    for axis, (lin_v, vv, rv, lin_r, vr, rr) in (
        (1, (p.Y_v, p.Y_absv_v, p.Y_absr_v, p.Y_r, p.Y_absv_r, p.Y_absr_r)),
        (2, (p.N_v, p.N_absv_v, p.N_absr_v, p.N_r, p.N_absv_r, p.N_absr_r)),
    ):
        W[col["v"], axis], W[col["|v|v"], axis], W[col["|r|v"], axis] = lin_v, vv, rv
        W[col["r"], axis], W[col["|v|r"], axis], W[col["|r|r"], axis] = lin_r, vr, rr
    W[col["vr"], 0] = p.m22 - p.m11
    W[col["rr"], 0] = ma[1, 2]
    W[col["ur"], 1] = ma[1, 1] - ma[0, 0]
    W[col["uv"], 2] = p.m11 - p.m22
    return W


class Hydrodynamics:
    """The eq. (2) terms MuJoCo lacks, for every vessel of one fleet model (see the module docstring).

    Vectorised over vessels with numpy. ``index`` is a :class:`harness.truth.fleet.FleetIndex`.
    """

    def __init__(self, model, index, params: VesselParameters, disturbance: Disturbance | None = None, *,
                 current=None, waves=None):
        self.params = params
        self.disturbance = disturbance
        #: The waves (:class:`harness.truth.waves.Waves`: ``loads(t, psi)``, earth frame), or None (calm water).
        self.waves = waves
        #: The ocean current (:mod:`harness.truth.disturbances`: ``velocity(t)`` and ``acceleration(t)``, earth frame,
        #: m/s and m/s^2), or None (still water).
        self.current = current
        self._ma = params.added_mass_matrix
        self._dof = index.dof  # (N, 3)
        self._psi = index.qpos[:, 2]
        # Lower-triangle entries of each vessel's 3x3 block: (0,0) (1,0) (1,1) (2,0) (2,1) (2,2).
        pairs = ((0, 0), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2))
        self._mpos = np.array(
            [[_csr_position(model, dofs[a], dofs[b]) for a, b in pairs] for dofs in index.dof]
        ).T.copy()  # (6, N), all distinct
        self._block = np.empty(self._mpos.shape)
        M = params.mass_matrix  # M = M^T (checked by the parameter table)
        self._m11, self._m22, self._m23, self._m33 = M[0, 0], M[1, 1], M[1, 2], M[2, 2]
        self._W = force_coefficients(params)
        self._phi = np.empty((len(self._psi), len(FEATURES)))
        self._block[5] = self._m33
        # Contacts of every stage: rows (time, geom1, geom2, dist), ``contact_count[0]`` of them (it may exceed the
        # capacity: the rows beyond are lost, and the count says how many there were).
        self.contact_log = np.zeros((CONTACT_CAPACITY, 4))
        self.contact_count = np.zeros(1, dtype=np.int64)
        # Body-frame tau applied here when the fleet has no motors (actuation = "callback"): the generalised force
        # R(psi) tau, exactly what the site transmission of the motors gives, at every integrator stage.
        self.tau = np.zeros((len(self._psi), 3))
        self.apply_tau = False
        #: The fleet's thrusters (:class:`harness.truth.thrusters.ThrusterForces`), whose body-frame B f is applied
        #: here at every integrator stage (see :func:`harness.truth.fleet.add_thrusters`), or None.
        self.thruster_forces = None

    def body_force(self, nu: np.ndarray) -> np.ndarray:
        """f = M_A S(r) nu - C_A(nu) nu - D(nu) nu, body frame, (N, 3), for nu (N, 3): eq. (2) less M_RB, C_RB."""
        u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
        phi = self._phi if len(nu) == len(self._phi) else np.empty((len(nu), len(FEATURES)))
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging state is the runner's to report, not numpy's
            self._features(phi, u, v, r)
            return phi @ self._W

    @staticmethod
    def _features(phi, u, v, r) -> None:
        phi[:, 0] = u
        phi[:, 1] = np.abs(u) * u
        phi[:, 2] = u * u * u
        phi[:, 3] = v
        phi[:, 4] = np.abs(v) * v
        phi[:, 5] = np.abs(r) * v
        phi[:, 6] = r
        phi[:, 7] = np.abs(v) * r
        phi[:, 8] = np.abs(r) * r
        phi[:, 9] = v * r
        phi[:, 10] = r * r
        phi[:, 11] = u * r
        phi[:, 12] = u * v

    def __call__(self, m, d) -> None:
        psi = d.qpos[self._psi]
        c, s = np.cos(psi), np.sin(psi)
        nu = to_body(c, s, d.qvel[self._dof])  # eq. (1): qvel = eta_dot = R nu
        if self.current is not None:  # nu_r = nu - R^T [V_c, 0]: the velocity relative to the water
            vc, ac = self.current.velocity(d.time), self.current.acceleration(d.time)
            nu = nu.copy()
            nu[:, 0] -= c * vc[0] + s * vc[1]
            nu[:, 1] -= -s * vc[0] + c * vc[1]
            f = self.body_force(nu)
            if ac[0] or ac[1]:  # + M_A R^T [V_c_dot, 0]
                body = np.stack([c * ac[0] + s * ac[1], -s * ac[0] + c * ac[1], np.zeros_like(c)], axis=1)
                f = f + body @ self._ma.T
        else:
            f = self.body_force(nu)
        if self.apply_tau:
            f = f + self.tau
        if self.thruster_forces is not None:
            f = f + self.thruster_forces.tau(d)
        gen = to_earth(c, s, f)  # the generalised force R f of the body-frame force f
        if self.disturbance is not None:
            dist = self.disturbance.force(d.time)
            if dist is not None:
                gen += dist  # R (R^T d) = d: an earth-frame force enters the world-frame joints as it is
        if self.waves is not None:
            gen += self.waves.loads(d.time, psi)
        d.qfrc_passive[self._dof] += gen
        # R M R^T, lower triangle (0,0) (1,0) (1,1) (2,0) (2,1) (2,2); M = [[m11,0,0],[0,m22,m23],[0,m23,m33]].
        m11, m22, m23 = self._m11, self._m22, self._m23
        cc, ss = c * c, s * s
        blk = self._block
        blk[0] = m11 * cc + m22 * ss
        blk[1] = (m11 - m22) * c * s
        blk[2] = m11 * ss + m22 * cc
        blk[3] = -m23 * s
        blk[4] = m23 * c  # blk[5] = m33, set once
        d.M[self._mpos] = blk
        mujoco.mj_factorM(m, d)
        if d.ncon:
            self.log_contacts(d)

    def log_contacts(self, d) -> None:
        """Append this stage's contacts to :attr:`contact_log`."""
        con = d.contact
        k, n = int(self.contact_count[0]), int(d.ncon)
        room = max(0, min(n, CONTACT_CAPACITY - k))
        if room:
            rows = self.contact_log[k:k + room]
            rows[:, 0] = d.time
            rows[:, 1] = con.geom1[:room]
            rows[:, 2] = con.geom2[:room]
            rows[:, 3] = con.dist[:room]
        self.contact_count[0] = k + n


# --- the process-wide callback -----------------------------------------------------------------------------------

_HANDLERS: dict[int, Callable] = {}
_previous: list = [None]  # the callback that was installed when ours went in, chained for other MjData


def _dispatch(m, d) -> None:
    handler = _HANDLERS.get(d._address)
    if handler is not None:
        handler(m, d)
    elif _previous[0] is not None:
        _previous[0](m, d)


def register(data, handler: Callable) -> None:
    """Run ``handler(m, d)`` in the passive stage of ``data``'s steps taken inside :func:`installed`."""
    address = data._address
    _HANDLERS[address] = handler
    weakref.finalize(data, _drop, address, handler)  # an MjData dropped without unregister takes its handler along


def _drop(address: int, handler, registry=_HANDLERS) -> None:
    if registry.get(address) is handler:  # not a handler registered since for a new MjData at the same address
        del registry[address]


def unregister(data) -> None:
    """Stop applying hydrodynamics to ``data``."""
    _HANDLERS.pop(data._address, None)


_active: list = [None]  # the callback this module has installed now, if any


class installed:
    """Install a passive callback for the duration of a block of steps: ``callback`` (a native one, see
    :mod:`harness.truth.native`) or, by default, the Python dispatcher. Used as ``with installed(callback): ...``.

    The callback is global to the process and, while a Python callable is installed, MuJoCo cannot compile a model
    (its compiler runs the callback on an internal MjData that has no Python wrapper, and compiling fails with
    "Python exception raised"). So it is installed only around stepping, and whatever was there before is restored.
    (A class, not a generator: entered every control step, it must cost little.)
    """

    __slots__ = ("wanted", "current", "outer", "nested")

    def __init__(self, callback=None):
        self.wanted = callback if callback is not None else _dispatch

    def __enter__(self):
        self.nested = _active[0] is self.wanted
        if self.nested:
            return self
        self.current = mujoco.get_mjcb_passive()
        _previous[0] = None if _active[0] is not None else self.current
        mujoco.set_mjcb_passive(self.wanted)
        self.outer, _active[0] = _active[0], self.wanted
        return self

    def __exit__(self, *exc):
        if self.nested:
            return False
        mujoco.set_mjcb_passive(self.current if self.outer is None else self.outer)
        _active[0] = self.outer
        _previous[0] = None
        return False
