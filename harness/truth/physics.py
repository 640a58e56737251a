"""The physics: one fleet in MuJoCo with the hydrodynamics of eq. (2), and the checks that its native callback is right.

:class:`Simulation` owns an ``MjModel`` and ``MjData`` built from a scenario (:mod:`harness.truth.fleet`), the hydrodynamics
callback (:mod:`harness.truth.hydrodynamics`, compiled in :mod:`harness.truth.native`) and the disturbance. It reads the state
as eta and nu (eq. (1)), takes body-frame tau, and steps. It knows nothing of controllers, verdicts or recordings:
:class:`harness.loop.env.FleetEnv` wraps it for them.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from harness.truth import hydrodynamics
from harness.truth.disturbances import make_current, make_disturbance
from harness.truth.fleet import FleetIndex, fleet_spec
from harness.truth.state import any_nonzero, fleet_state
from harness.truth.kinematics import to_body
from harness.truth.params import CYBERSHIP2_THRUSTERS, MODELS, ThrusterParameters, VesselParameters, mismatched


def truth_parameters(scenario, params: VesselParameters | None = None) -> VesselParameters:
    """The truth model's vessel table: ``params`` (an override) or the scenario's ``fleet.model`` table, with the
    scenario's ``[truth]`` factors applied (:func:`harness.truth.params.mismatched`). The controller's nominal model is
    the table without them (:func:`harness.loop.controller.context_for`)."""
    base = params if params is not None else MODELS[scenario.fleet.model]
    return mismatched(base, getattr(scenario, "truth", {}))


def thruster_parameters(scenario) -> ThrusterParameters | None:
    """The thrusters of a scenario with ``fleet.actuators = "thrusters"`` (CyberShip II's table with the scenario's
    time constants and bow-thruster limit), else None."""
    fleet = scenario.fleet
    if getattr(fleet, "actuators", "tau") != "thrusters":
        return None
    t = fleet.thrusters
    return dataclasses.replace(CYBERSHIP2_THRUSTERS, propeller_time_constant=t["propeller_time_constant"],
                               rudder_time_constant=t["rudder_time_constant"], n3_max=t["bow_thruster_limit"])


_NO_CONTACTS = np.zeros((0, 4))  # empty, so never written: shared


def check_options(model) -> None:
    """Refuse the MuJoCo options under which the hydrodynamics would not be what eq. (2) says (ValueError):

    * springs and dampers both disabled: ``mj_passive`` then returns before calling the passive callback, and the
      added mass, Coriolis, damping and disturbance all vanish without a word;
    * the PGS solver, or noslip iterations: they work on the contact regulariser, which MuJoCo computes in the
      position stage from the rigid-body inertia, before the callback adds the added mass, so contacts would act on
      the wrong inertia. Newton (the default) and CG use the full mass matrix.
    """
    problems = []
    off = model.opt.disableflags
    both = int(mujoco.mjtDisableBit.mjDSBL_SPRING) | int(mujoco.mjtDisableBit.mjDSBL_DAMPER)
    if off & both == both:
        problems.append("springs and dampers are both disabled (mjDSBL_SPRING | mjDSBL_DAMPER): MuJoCo would never call "
                        "the passive callback, and the hydrodynamics would vanish")
    if model.opt.solver == int(mujoco.mjtSolver.mjSOL_PGS):
        problems.append("the PGS solver works on a contact regulariser computed from the rigid-body inertia, before the "
                        "callback adds the added mass: use Newton (the default) or CG")
    if model.opt.noslip_iterations > 0:
        problems.append(f"noslip_iterations = {model.opt.noslip_iterations}: noslip works on the rigid-body contact "
                        "regulariser, without the added mass; use 0")
    if problems:
        raise ValueError("this model's options would break the hydrodynamics of eq. (2): " + "; ".join(problems))


def compile_model(scenario, params: VesselParameters | None = None) -> "mujoco.MjModel":
    """The scenario's fleet as a compiled ``MjModel``: its vessels (the truth model, :func:`truth_parameters`, from
    ``params`` or the scenario's table) at their initial state (keyframe ``initial``), its timestep and integrator,
    and contacts disabled when ``physics.contacts`` is false."""
    params = truth_parameters(scenario, params)
    ph = scenario.physics
    model = fleet_spec(scenario.fleet.initial_eta, scenario.fleet.initial_nu, params, timestep=ph.timestep,
                       integrator=ph.integrator, actuators=ph.actuation == "actuators",
                       thrusters=thruster_parameters(scenario)).compile()
    if not ph.contacts:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return model


class Simulation:
    """One fleet in MuJoCo with the hydrodynamics of eq. (2): state access, forces in, steps.

    ``params`` overrides the scenario's vessel table (used by tests for decoupled test vessels). ``model`` is a
    compiled model of the same scenario to reuse (:func:`compile_model`); building one takes most of the start-up.
    """

    def __init__(self, scenario, params: VesselParameters | None = None, *, model=None):
        from harness.truth.blas import preload

        preload()  # before the first compiled function of the process loads (numba's BLAS check)
        self.scenario = scenario
        self.params = truth_parameters(scenario, params)
        ph = scenario.physics
        self.model = model if model is not None else compile_model(scenario, params)  # it applies [truth] itself
        check_options(self.model)
        self.data = mujoco.MjData(self.model)
        self.index = FleetIndex.from_model(self.model)
        self._qidx = np.ascontiguousarray(self.index.qpos, dtype=np.int64)
        self._dof = np.ascontiguousarray(self.index.dof, dtype=np.int64)
        actuator = self.index.actuator
        self._ctrl_in_order = actuator is not None and np.array_equal(actuator.ravel(), np.arange(self.model.nu))
        self._ctrl = self.data.ctrl.reshape(-1, 3) if self._ctrl_in_order else None  # a view of ctrl, (N, 3)
        key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "initial")
        mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        self.disturbance = make_disturbance(
            scenario.disturbance.kind,
            scenario.disturbance.params,
            n=scenario.fleet.n,
            seed=scenario.seed,
            duration=scenario.duration,
        )
        self.current = make_current(scenario.current.kind, scenario.current.params, seed=scenario.seed,
                                    duration=scenario.duration)
        from harness.truth.waves import make_waves

        self.waves = make_waves(scenario.waves.kind, scenario.waves.params, vessel=self.params, n=scenario.fleet.n,
                                duration=scenario.duration, seed=scenario.seed)
        self.hydrodynamics = hydrodynamics.Hydrodynamics(self.model, self.index, self.params, self.disturbance,
                                                         current=self.current, waves=self.waves)
        self.hydrodynamics.apply_tau = self.index.actuator is None and self.index.thruster is None
        #: The thrusters' forces (``fleet.actuators = "thrusters"``), applied by the hydrodynamics callback, or None.
        self.thrusters = None
        if self.index.thruster is not None:
            from harness.truth.thrusters import ThrusterForces

            self.thrusters = ThrusterForces(self.model, self.index, thruster_parameters(scenario), self.current)
            self.hydrodynamics.thruster_forces = self.thrusters
            self._thr_act = self.model.actuator_actadr[self.index.thruster]  # (N, 5)
            from harness.truth.thrusters import numbers

            self._thr_numbers = numbers(self.thrusters.params)
            ids = self.index.thruster.ravel()
            in_order = (np.array_equal(ids, np.arange(self.model.nu))
                        and np.array_equal(self._thr_act.ravel(), np.arange(self.model.na)))
            # views of ctrl and act, (N, 5), when the thrusters are all the actuators in vessel order (they are)
            self._thr_views = (self.data.ctrl.reshape(-1, 5), self.data.act.reshape(-1, 5)) if in_order else None
        self._native = None
        self.hydrodynamics_backend = "numpy"
        if ph.hydrodynamics == "native":
            self._native = _checked_native(self.model, self.data, self.hydrodynamics)
            if self._native is not None:
                self.hydrodynamics_backend = "native"
        hydrodynamics.register(self.data, self.hydrodynamics)
        self._warning_counts = self.data.warning.number  # a view: it follows the counts without a copy
        self._vessel_of_geom = np.full(self.model.ngeom, -1)
        self._vessel_of_geom[self.index.geom] = np.arange(self.index.n)
        self.contacts_lost = 0
        self.take_contacts()  # the native check's scratch states are not this run's contacts
        self.forward()

    @property
    def n(self) -> int:
        return self.index.n

    @property
    def time(self) -> float:
        return float(self.data.time)

    def eta(self) -> np.ndarray:
        """(N, 3): x, y (m), psi (rad), earth frame. psi is continuous (not wrapped)."""
        return self.data.qpos[self.index.qpos].copy()

    def nu(self) -> np.ndarray:
        """(N, 3): u, v (m/s), r (rad/s), body frame: nu = R(psi)^T eta_dot, eq. (1)."""
        psi = self.data.qpos[self.index.qpos[:, 2]]
        return to_body(np.cos(psi), np.sin(psi), self.data.qvel[self.index.dof])

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eta, nu, bad): :meth:`eta` and :meth:`nu` in one compiled call, with the 0-based vessels whose state is
        not finite (:func:`harness.truth.state.fleet_state`)."""
        n = len(self._qidx)
        eta, nu, bad = np.empty((n, 3)), np.empty((n, 3)), np.empty(n, dtype=np.int64)
        count = fleet_state(self.data.qpos, self.data.qvel, self._qidx, self._dof, eta, nu, bad)
        return eta, nu, bad[:count]

    def apply(self, tau: np.ndarray) -> None:
        """Set the body-frame forces tau (N, 3) = [X, Y, N] (held until changed): on the motors, or, for a fleet built
        without motors (``physics.actuation = "callback"``), in the buffer the hydrodynamics callback applies. A
        fleet on thrusters takes commands instead (:meth:`command`; tau is allocated by :class:`harness.loop.env.FleetEnv`)."""
        if self.thrusters is not None:
            raise RuntimeError("this fleet is on thrusters (fleet.actuators = \"thrusters\"): it takes commands "
                               "(Simulation.command), and FleetEnv allocates tau to them")
        if self.index.actuator is None:
            self.hydrodynamics.tau[:] = tau  # in place: the native callback holds this buffer's address
        elif self._ctrl_in_order:  # the motors are ctrl 0 .. 3N - 1 in vessel order: one contiguous copy
            self._ctrl[:] = tau
        else:
            self.data.ctrl[self.index.actuator] = tau

    def command(self, command: np.ndarray) -> None:
        """Set the thrusters' commands (N, 5) = [n1, n2, n3 (rev/s), delta1, delta2 (rad)] (held until changed; MuJoCo
        clamps them to their limits before the lags)."""
        if self._thr_views is not None:
            self._thr_views[0][:] = command
        else:
            self.data.ctrl[self.index.thruster] = command

    def actuator_state(self) -> np.ndarray:
        """(N, 5): the thrusters' actual [n1, n2, n3 (rev/s), delta1, delta2 (rad)], their lagged activations (a
        copy)."""
        if self._thr_views is not None:
            return self._thr_views[1].copy()
        return self.data.act[self._thr_act]

    def thruster_forces(self, actual: np.ndarray | None = None) -> np.ndarray:
        """(N, 5): f = [T1, T2, T3, L1, L2] (N) at the state now (the maps of :meth:`actuator_state` at
        :meth:`relative_surge`, compiled: :func:`harness.truth.thrusters_compiled.forces`; the hydrodynamics callback
        applies them at every integrator stage, and MuJoCo's ``actuator_force`` is 0: see
        :func:`harness.truth.fleet.add_thrusters`). ``actual`` is :meth:`actuator_state` when the caller has it."""
        from harness.truth.thrusters_compiled import forces

        if actual is None:
            actual = self.actuator_state()
        return forces(actual, self.relative_surge(), self._thr_numbers, np.empty_like(actual))

    def relative_surge(self, eta: np.ndarray | None = None, nu: np.ndarray | None = None) -> np.ndarray:
        """(N,): u_r, each vessel's surge speed relative to the water now, m/s (from the state now, or from its
        ``eta`` and ``nu`` (N, 3) when the caller has them: u_r = u - (R(psi)^T V_c)_x; compiled,
        :func:`harness.truth.thrusters_compiled.surge_all`, as the native loop computes it)."""
        from harness.truth.thrusters_compiled import surge_all

        if eta is None or nu is None:
            eta, nu, _ = self.state()
        vx, vy = (0.0, 0.0) if self.current is None else (float(v) for v in self.current.velocity(self.data.time))
        return surge_all(np.ascontiguousarray(eta, dtype=float), np.ascontiguousarray(nu, dtype=float), vx, vy,
                         np.empty(len(eta)))

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps, with the hydrodynamics callback installed."""
        with hydrodynamics.installed(self._native):
            mujoco.mj_step(self.model, self.data, nstep=n)

    def forward(self) -> None:
        """Recompute derived quantities (qacc included) for the current state, hydrodynamics included."""
        with hydrodynamics.installed(self._native):
            mujoco.mj_forward(self.model, self.data)

    def hull_contacts(self) -> int:
        """Number of active contacts now (every geom is a hull, so every contact is between two vessels)."""
        return int(self.data.ncon)

    def take_contacts(self) -> np.ndarray:
        """The hull contacts of every integrator stage since the last call, and forget them: (K, 4) rows
        (time (s), vessel i, vessel j (0-based, i < j), dist (m; < 0 a penetration)), in the order MuJoCo found them.

        A pile of hulls that overflows the log (:data:`harness.truth.hydrodynamics.CONTACT_CAPACITY` rows a control period)
        gives the rows that fit; :attr:`contacts_lost` counts the others."""
        hydro = self.hydrodynamics
        count = int(hydro.contact_count[0])
        if count == 0:
            return _NO_CONTACTS
        kept = min(count, len(hydro.contact_log))
        rows = hydro.contact_log[:kept].copy()
        hydro.contact_count[0] = 0
        self.contacts_lost += count - kept
        if kept:
            pair = np.sort(self._vessel_of_geom[rows[:, 1:3].astype(int)], axis=1)
            rows[:, 1:3] = pair
        return rows

    def linearise(self, eps: float = 1e-6, centered: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The linearisation of eqs. (1)-(2), hydrodynamics included, at the current state and tau, for control
        design: d(dx)/dt = A dx + B du, continuous time.

        x = [qpos, qvel] = [eta, eta_dot] of every vessel, in MuJoCo's coordinates (eta_dot = R(psi) nu, eq. (1));
        u = the motors' ctrl, the body-frame tau = [X, Y, N] of every vessel. A is (6N, 6N) and B (6N, 3N); with
        ``physics.actuation = "callback"`` the fleet has no motors and B has no columns. On thrusters x also holds
        their activations (the actual n and delta, after the velocities: A is (11N, 11N)) and u their commands
        (B is (11N, 5N)).

        How: MuJoCo's finite differences (``mjd_transitionFD``, which does not difference RK4) of one semi-implicit
        Euler step of length h, v+ = v + h a(x, u), q+ = q + h v+ (and act+ = act + h act_dot); so da/dx =
        (dv+/dx - [0 I 0]) / h and da/du = (dv+/du) / h, and A = [[0, I, 0], [da/dq, da/dv, da/dact],
        [dact_dot/dx]], B = [[0], [da/du], [dact_dot/du]]. The integrator is set back, and
        the state, time and derived quantities are left as they were, and so is the run's contact log.

        On thrusters, da/dact is differenced here instead, with complete ``mj_forward`` calls (central when
        ``centered``): MuJoCo's finite differences skip the position and velocity stages when they perturb an
        activation, since only actuators read it, but the thrusters' forces are applied in the velocity stage's passive
        callback (:func:`harness.truth.fleet.add_thrusters`), and would be missed.
        """
        m, d = self.model, self.data
        nv, nx = m.nv, 2 * m.nv + m.na
        Ad, Bd = np.zeros((nx, nx)), np.zeros((nx, m.nu))
        saved, pending = m.opt.integrator, int(self.hydrodynamics.contact_count[0])
        m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_EULER)
        try:
            with hydrodynamics.installed(self._native):
                mujoco.mjd_transitionFD(m, d, eps, centered, Ad, Bd, None, None)
                dadact = self._acceleration_by_activation(eps, centered) if self.thrusters is not None else None
                mujoco.mj_forward(m, d)  # the derived quantities (M, qacc, contacts) of the state itself again
        finally:
            m.opt.integrator = saved
            self.hydrodynamics.contact_count[0] = pending  # the perturbed states' contacts are not the run's
        h = m.opt.timestep
        A, B = np.zeros((nx, nx)), np.zeros((nx, m.nu))
        A[:nv, nv:2 * nv] = np.eye(nv)
        shift = np.zeros((nx - nv, nx))  # the identity part of the step's v+ and act+
        shift[:, nv:] = np.eye(nx - nv)
        A[nv:] = (Ad[nv:] - shift) / h
        B[nv:] = Bd[nv:] / h
        if dadact is not None:
            A[nv:2 * nv, 2 * nv:] = dadact
        return A, B

    def _acceleration_by_activation(self, eps: float, centered: bool) -> np.ndarray:
        """d(qacc)/d(act) (nv, na) by finite differences of complete ``mj_forward`` calls (see :meth:`linearise`);
        ``act`` is left as it was."""
        m, d = self.model, self.data
        out = np.empty((m.nv, m.na))
        mujoco.mj_forward(m, d)
        base = d.qacc.copy()
        for j in range(m.na):
            saved = d.act[j]
            d.act[j] = saved + eps
            mujoco.mj_forward(m, d)
            up = d.qacc.copy()
            if centered:
                d.act[j] = saved - eps
                mujoco.mj_forward(m, d)
                out[:, j] = (up - d.qacc) / (2.0 * eps)
            else:
                out[:, j] = (up - base) / eps
            d.act[j] = saved
        return out

    def contact_points(self) -> np.ndarray:
        """(K, 2) positions of the active contacts, m."""
        return self.data.contact.pos[: self.data.ncon, :2].copy()

    def warned(self) -> bool:
        """Whether MuJoCo has raised any warning so far: one read of a view on ``mjData.warning[].number``."""
        return any_nonzero(self._warning_counts)

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when there were none)."""
        return {mujoco.mjtWarning(i).name: int(c) for i, c in enumerate(self._warning_counts) if c}

    def close(self) -> None:
        hydrodynamics.unregister(self.data)
        if self._native is not None:
            from harness.truth import native

            native.unregister(self.data)


def _checked_native(model, data, hydro):
    """The native passive callback for ``data``, after checking that it gives what the numpy path gives (else None).

    Both paths run on a scratch MjData at a random moving state at t = 0.37 s (and, with thrusters, random actual
    propeller speeds and rudder angles, both signs); qfrc_passive (the thrusters' forces in it) and the mass matrix
    must agree to 1e-12 (relative to their size) and qacc to 1e-10.
    """
    from harness.truth import native

    scratch = mujoco.MjData(model)
    scratch.qpos[:] = data.qpos
    rng = np.random.default_rng(12345)
    scratch.qpos[hydro._psi] += rng.uniform(-np.pi, np.pi, len(hydro._psi))
    scratch.qvel[:] = rng.uniform(-1.0, 1.0, model.nv)
    lagged = np.flatnonzero(model.actuator_actadr >= 0)  # the thrusters: actual n and delta across their ranges
    scratch.act[model.actuator_actadr[lagged]] = rng.uniform(-1.0, 1.0, len(lagged)) * model.actuator_ctrlrange[lagged, 1]
    scratch.time = 0.37
    results = []
    for use_native in (True, False):
        cb = native.native_handler(model, scratch, hydro) if use_native else None
        if use_native and cb is None:
            native.unregister(scratch)
            return None
        if not use_native:
            hydrodynamics.register(scratch, hydro)
        with hydrodynamics.installed(cb):
            mujoco.mj_forward(model, scratch)
        results.append((scratch.qfrc_passive.copy(), scratch.M.copy(), scratch.qacc.copy()))
        native.unregister(scratch)
        hydrodynamics.unregister(scratch)
    (fa, Ma, aa), (fb, Mb, ab) = results
    scale = 1.0 + max(np.abs(fb).max(), np.abs(Mb).max())
    if max(np.abs(fa - fb).max(), np.abs(Ma - Mb).max()) > 1e-12 * scale:
        return None
    if not np.allclose(aa, ab, rtol=1e-10, atol=1e-12):
        return None
    return native.native_handler(model, data, hydro)
