"""The runner: builds the physics of a scenario, closes the loop with a controller, and records the trajectory.

Timing. The physics advances in steps of ``physics.timestep``. Every ``physics.control_period`` the controller gets
one observation per vessel and returns tau, which is held (zero-order hold) until the next control step. Every
``physics.record_period`` and at the final time the runner samples t, eta, nu and tau; tau(t) is the force applied
from t on, so the last row is what the controller commands at the final time.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field

import mujoco
import numpy as np

from controllers.base import NominalModel
from harness import hydrodynamics
from harness.disturbances import make_disturbance
from harness.fleet import FleetIndex, build_fleet
from harness.neighbours import InformationStructure
from harness.params import MODELS, VesselParameters
from harness.scenario import Scenario
from harness.target import Target


@dataclass
class Trajectory:
    """Samples of a run: t (T,), eta (T, N, 3), nu (T, N, 3), tau (T, N, 3), and q0 (T, 2) when there is a target."""

    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    tau: np.ndarray
    q0: np.ndarray | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        out = {"t": self.t, "eta": self.eta, "nu": self.nu, "tau": self.tau}
        if self.q0 is not None:
            out["q0"] = self.q0
        return out

    def first(self, rows: int) -> "Trajectory":
        """The first ``rows`` samples (a run that stopped early)."""
        return Trajectory(self.t[:rows], self.eta[:rows], self.nu[:rows], self.tau[:rows],
                          None if self.q0 is None else self.q0[:rows])

    def save(self, path) -> None:
        """Write ``trajectory.npz`` atomically (a temporary file in the same folder, then a rename).

        The file is byte-for-byte reproducible: the same arrays give the same bytes (``np.savez`` would stamp each
        member with the current time). It reads back with ``np.load``.
        """
        import zipfile

        from harness.files import atomic_path

        with atomic_path(path) as tmp:
            with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as zf:
                for name, array in self.arrays().items():
                    info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                    with zf.open(info, "w", force_zip64=True) as fh:
                        np.lib.format.write_array(fh, np.ascontiguousarray(array), allow_pickle=False)


class Simulation:
    """One fleet in MuJoCo with the hydrodynamics of eq. (2): state access, forces in, steps.

    ``params`` overrides the scenario's vessel table (used by tests for decoupled test vessels).
    """

    def __init__(self, scenario: Scenario, params: VesselParameters | None = None):
        self.scenario = scenario
        self.params = params if params is not None else MODELS[scenario.fleet.model]
        ph = scenario.physics
        arena = build_fleet(
            scenario.fleet.initial_eta,
            scenario.fleet.initial_nu,
            self.params,
            timestep=ph.timestep,
            integrator=ph.integrator,
            actuators=ph.actuation == "actuators",
        )
        self.model = mujoco.MjModel.from_xml_string(arena.to_xml_string(precision=17))
        if not ph.contacts:
            self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.data = mujoco.MjData(self.model)
        self.index = FleetIndex.from_model(self.model)
        key = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, "initial")
        mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        self.disturbance = make_disturbance(
            scenario.disturbance.kind,
            scenario.disturbance.params,
            n=scenario.fleet.n,
            seed=scenario.seed,
            duration=scenario.duration,
        )
        self.hydrodynamics = hydrodynamics.Hydrodynamics(self.model, self.index, self.params, self.disturbance)
        self.hydrodynamics.apply_tau = self.index.actuator is None
        self._native = None
        self.hydrodynamics_backend = "numpy"
        if ph.hydrodynamics == "native":
            self._native = _checked_native(self.model, self.data, self.hydrodynamics)
            if self._native is not None:
                self.hydrodynamics_backend = "native"
        hydrodynamics.register(self.data, self.hydrodynamics)
        self._warning_counts = self.data.warning.number  # a view: it follows the counts without a copy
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
        return hydrodynamics.body_velocity(np.cos(psi), np.sin(psi), self.data.qvel[self.index.dof])

    def apply(self, tau: np.ndarray) -> None:
        """Set the body-frame forces tau (N, 3) = [X, Y, N] (held until changed): on the motors, or, for a fleet built
        without motors (``physics.actuation = "callback"``), in the buffer the hydrodynamics callback applies."""
        if self.index.actuator is None:
            self.hydrodynamics.tau[:] = tau  # in place: the native callback holds this buffer's address
        else:
            self.data.ctrl[self.index.actuator] = tau

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps, with the hydrodynamics callback installed."""
        with hydrodynamics.installed(self._native):
            mujoco.mj_step(self.model, self.data, nstep=n)

    def forward(self) -> None:
        """Recompute derived quantities (qacc included) for the current state, hydrodynamics included."""
        with hydrodynamics.installed(self._native):
            mujoco.mj_forward(self.model, self.data)

    def hull_contacts(self) -> int:
        """Number of active contacts (every geom is a hull, so every contact is between two vessels)."""
        return int(self.data.ncon)

    def contact_points(self) -> np.ndarray:
        """(K, 2) positions of the active contacts, m."""
        return self.data.contact.pos[: self.data.ncon, :2].copy()

    def warned(self) -> bool:
        """Whether MuJoCo has raised any warning so far: one read of a view on ``mjData.warning[].number``."""
        return bool(self._warning_counts.any())

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far, by name (empty when there were none)."""
        return {mujoco.mjtWarning(i).name: int(c) for i, c in enumerate(self._warning_counts) if c}

    def close(self) -> None:
        hydrodynamics.unregister(self.data)
        if self._native is not None:
            from harness import native

            native.unregister(self.data)


def _checked_native(model, data, hydro):
    """The native callback for ``data``, after checking that it gives what the numpy path gives (else None).

    Both paths run on a scratch MjData at a random moving state at t = 0.37 s; qfrc_passive and the mass matrix must
    agree to 1e-12 (relative to their size) and qacc to 1e-10.
    """
    from harness import native

    scratch = mujoco.MjData(model)
    scratch.qpos[:] = data.qpos
    rng = np.random.default_rng(12345)
    scratch.qpos[hydro._psi] += rng.uniform(-np.pi, np.pi, len(hydro._psi))
    scratch.qvel[:] = rng.uniform(-1.0, 1.0, model.nv)
    scratch.time = 0.37
    results = []
    for use_native in (True, False):
        cb = native.native_handler(model, scratch, hydro) if use_native else None
        if use_native and cb is None:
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


def nominal_model(params: VesselParameters, known_damping: str = "linear") -> NominalModel:
    """What the controller is told of the vessel: M and C of eq. (2), and kappa(nu) = -D_L nu (eq. (4)).

    D_L holds the linear damping coefficients only; the nonlinear ones and the disturbance stay unknown.
    """
    p = params
    D_L = -np.array([[p.X_u, 0.0, 0.0], [0.0, p.Y_v, p.Y_r], [0.0, p.N_v, p.N_r]])
    return NominalModel(p.mass_matrix.copy(), D_L if known_damping == "linear" else np.zeros((3, 3)))


def make_controller(scenario: Scenario, params: VesselParameters | None = None):
    """The controller of a scenario's ``[controller]`` section."""
    kind, c = scenario.controller.kind, scenario.controller.params
    if kind == "open_loop":
        from controllers.open_loop import OpenLoop

        return OpenLoop(c["segments"])
    if kind in ("region_tracking", "backstepping"):
        from controllers.potentials import PotentialParams
        from controllers.region_tracking import Gains, RegionTracking

        fleet = scenario.fleet
        default_target_gain = 1.0 if c["potentials"] == "smooth" else 0.02
        potentials = PotentialParams(
            r0=scenario.target.params["radius"], L=fleet.collision_distance, r=fleet.danger_radius,
            R=fleet.communication_radius, variant=c["potentials"],
            target_gain=c["target_gain"] if c["target_gain"] is not None else default_target_gain,
            heading_gain=c["heading_gain"], region_smoothing=c["region_smoothing"],
            collision_gain=c["collision_gain"], connectivity_gain=c["connectivity_gain"],
        )
        gain_keys = [f for f in Gains.__dataclass_fields__ if f in c]
        gains = Gains(network=(kind == "region_tracking"), **{k: _plain(c[k]) for k in gain_keys})
        params = params if params is not None else MODELS[fleet.model]
        return RegionTracking(potentials, nominal_model(params, c["known_damping"]), gains)
    raise ValueError(f"unknown controller kind {kind!r}")


def _plain(value):
    return tuple(float(x) for x in value) if isinstance(value, np.ndarray) else value


def make_target(scenario: Scenario) -> Target | None:
    if scenario.target is None:
        return None
    return Target(scenario.target.kind, scenario.target.params["radius"], scenario.target.params)


@dataclass
class Fault:
    """Why a run stopped before its end: ``kind``, the time (s), the vessels concerned (1-based) and a message.

    Kinds: non_finite_state, non_finite_tau, mujoco_warning, mujoco_error (each fails ``bounded``),
    controller_exception, controller_output, interrupted. Leaving a barrier's domain is not a fault: it fails ``no_collision`` or
    ``connectivity`` and the run goes on.
    """

    kind: str
    time: float
    vessels: list
    message: str

    def as_dict(self) -> dict:
        return {"kind": self.kind, "time": self.time, "vessels": self.vessels, "message": self.message}


@dataclass
class RunResult:
    """Everything a run produced: the sampled trajectory, the finished simulation, the verdicts and metrics."""

    scenario: Scenario
    trajectory: Trajectory
    simulation: Simulation
    verdicts: dict
    metrics: dict  # deterministic: the same scenario and seed give the same metrics (summary.json)
    fault: Fault | None = None
    timing: dict = field(default_factory=dict)  # wall time and its breakdown (timing.json): not repeatable

    @property
    def passed(self) -> bool:
        return self.fault is None and all(v.passed for v in self.verdicts.values())

    def summary(self) -> dict:
        """The content of ``summary.json``."""
        return {
            "scenario": self.scenario.name,
            "passed": self.passed,
            "scenario_warnings": list(self.scenario.warnings),
            "interrupted": self.fault is not None and self.fault.kind == "interrupted",
            "fault": None if self.fault is None else self.fault.as_dict(),
            "verdicts": {name: v.as_dict() for name, v in self.verdicts.items()},
            "metrics": self.metrics,
        }


_SIGINT = {"depth": 0, "hit": False}


@contextmanager
def sigint_flag():
    """While running, Ctrl-C (SIGINT) sets a flag that the loop checks every control step, so the run stops between
    steps and writes what it has. Re-entrant: the CLI holds it for a whole command, so a Ctrl-C while the model is
    still being built stops the run at its first step. Outside the main thread the default handling stays."""
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    if _SIGINT["depth"] == 0:
        _SIGINT["hit"] = False

        def handler(signum, frame):
            _SIGINT["hit"] = True

        previous = signal.signal(signal.SIGINT, handler)
    _SIGINT["depth"] += 1
    try:
        yield lambda: _SIGINT["hit"]
    finally:
        _SIGINT["depth"] -= 1
        if _SIGINT["depth"] == 0:
            signal.signal(signal.SIGINT, previous)


class NullRecorder:
    """The recorder interface, recording nothing (see :mod:`harness.recording`)."""

    def start(self, scenario: Scenario, g_edges: np.ndarray, potentials) -> None: ...

    def sample(self, t: float, eta, nu, tau, q0, pots, w_norm, contacts: np.ndarray) -> None: ...

    def finish(self, verdicts: dict) -> None: ...


def potentials_for(scenario: Scenario, controller):
    """The potentials V1 is judged and recorded with: the controller's own, else the scenario's geometry with the
    default (smooth) gains. None without a target."""
    if scenario.target is None:
        return None
    p = getattr(controller, "p", None)
    if p is not None:
        return p
    from controllers.potentials import PotentialParams

    f = scenario.fleet
    return PotentialParams(r0=scenario.target.params["radius"], L=f.collision_distance, r=f.danger_radius,
                           R=f.communication_radius)


def execute(scenario: Scenario, controller=None, *, params: VesselParameters | None = None, recorder=None,
            on_start=None) -> RunResult:
    """Run a scenario to its end, judging the verdicts on every control step. ``on_start()`` is called when the
    model is built and the control loop begins."""
    from harness.verdicts import Monitor

    import time as _time

    started = _time.perf_counter()
    sim = Simulation(scenario, params)
    recorder = recorder if recorder is not None else NullRecorder()
    try:
        controller = controller if controller is not None else make_controller(scenario, params)
        target = make_target(scenario)
        fleet = scenario.fleet
        info = InformationStructure(fleet.initial_eta[:, :2], fleet.communication_radius, fleet.danger_radius)
        potentials = potentials_for(scenario, controller)
        monitor = Monitor(
            n=sim.n, L=fleet.collision_distance, g_edges=info.g_edges, R=fleet.communication_radius,
            r0=None if target is None else target.radius, potentials=potentials, **scenario.verdicts,
        )
        recorder.start(scenario, info.g_edges, potentials)
        ph = scenario.physics
        substeps = int(round(ph.control_period / ph.timestep))
        per_record = int(round(ph.record_period / ph.control_period))
        n_control = int(round(scenario.duration / ph.control_period))
        controller.reset(sim.n, ph.control_period)
        record_steps = list(range(0, n_control + 1, per_record))
        if record_steps[-1] != n_control:
            record_steps.append(n_control)
        T = len(record_steps)
        out = Trajectory(np.empty(T), np.empty((T, sim.n, 3)), np.empty((T, sim.n, 3)), np.empty((T, sim.n, 3)),
                         np.empty((T, 2)) if target is not None else None)
        limits = fleet.thrust_limits
        saturated = 0
        row = 0
        contacts = 0
        clock = _time.perf_counter
        spent = dict.fromkeys(("physics", "observations", "controller", "verdicts", "recording"), 0.0)
        loop_start = clock()
        fault = None
        if on_start is not None:
            on_start()
        with sigint_flag() as interrupted:
            for k in range(n_control + 1):
                t = k * ph.control_period
                if interrupted():
                    fault = Fault("interrupted", t, [], "interrupted by SIGINT (Ctrl-C)")
                    break
                eta, nu = sim.eta(), sim.nu()
                tstate = target.state(t) if target is not None else None
                c0 = clock()
                obs = info.observe(t, eta, nu, tstate)
                c1 = clock()
                try:
                    tau = np.asarray(controller.act(obs), dtype=float)
                except Exception as exc:  # the controller under test failed: a result, not a crash of the harness
                    fault = Fault("controller_exception", t, [], f"the controller raised {type(exc).__name__}: {exc}")
                    break
                c2 = clock()
                spent["observations"] += c1 - c0
                spent["controller"] += c2 - c1
                if tau.shape != (sim.n, 3):
                    fault = Fault("controller_output", t, [], f"tau of shape {tau.shape}, expected ({sim.n}, 3)")
                    break
                bad = np.flatnonzero(~np.all(np.isfinite(tau), axis=1))
                if len(bad):
                    fault = Fault("non_finite_tau", t, (bad + 1).tolist(), "the controller returned NaN or inf")
                    break
                if limits is not None:
                    clipped = np.clip(tau, -limits, limits)
                    saturated += int(np.any(clipped != tau, axis=1).sum())
                    tau = clipped
                q0 = tstate.q0 if tstate is not None else None
                c0 = clock()
                pots = monitor.update(t, eta, nu, tau, q0, None if tstate is None else tstate.eta_d, contacts)
                spent["verdicts"] += clock() - c0
                if row < T and record_steps[row] == k:
                    out.t[row], out.eta[row], out.nu[row], out.tau[row] = t, eta, nu, tau
                    if target is not None:
                        out.q0[row] = q0
                    diag = getattr(controller, "diagnostics", None)
                    c0 = clock()
                    recorder.sample(t, eta, nu, tau, q0, pots, getattr(diag, "w_norm", None), sim.contact_points())
                    spent["recording"] += clock() - c0
                    row += 1
                if k == n_control:
                    break
                sim.apply(tau)
                t_next = (k + 1) * ph.control_period
                c0 = clock()
                try:
                    sim.step(substeps)
                except mujoco.FatalError as exc:  # e.g. out of arena memory for a pile of contacts: no physics follows
                    fault = Fault("mujoco_error", t_next, [], f"MuJoCo stopped with an error: {str(exc).splitlines()[0]}")
                    break
                finally:
                    spent["physics"] += clock() - c0
                contacts = sim.hull_contacts()
                if sim.warned():  # MuJoCo resets the state on a bad acceleration: what follows is not the physics
                    fault = Fault("mujoco_warning", t_next, [], "MuJoCo warned: " + ", ".join(sim.warnings()))
                    break
                state = np.concatenate([sim.eta(), sim.nu()], axis=1)
                bad = np.flatnonzero(~np.all(np.isfinite(state), axis=1))
                if len(bad):
                    fault = Fault("non_finite_state", t_next, (bad + 1).tolist(), "the state became NaN or inf")
                    break
        if fault is not None:
            monitor.fault(fault)
            out = out.first(row)
        loop = clock() - loop_start
        verdicts = monitor.verdicts()
        c0 = clock()
        recorder.finish(verdicts)
        spent["recording"] += clock() - c0
        wall = _time.perf_counter() - started
        spent["other"] = wall - sum(spent.values())  # building the model, state reads, bookkeeping
        spent["loop"] = loop
        metrics = {
            "vessels": sim.n,
            "duration_s": scenario.duration,
            "control_steps": n_control,
            "physics_steps": n_control * substeps,
            "hydrodynamics_backend": sim.hydrodynamics_backend,
            "mujoco_warnings": sim.warnings(),
            "max_abs_tau": np.abs(out.tau).max(axis=(0, 1)).tolist() if len(out.t) else None,
            "saturated_fraction": saturated / max(1, (n_control + 1) * sim.n),
        }
        if target is not None and len(out.t):
            dist = np.linalg.norm(out.eta[-1, :, :2] - out.q0[-1], axis=1)
            metrics["final_distance_to_q0"] = dist.tolist()
        if fault is not None:
            metrics["stopped_at_s"] = fault.time
        timing = {"wall_time_s": round(wall, 3), "time_breakdown_s": {k: round(v, 3) for k, v in spent.items()}}
        return RunResult(scenario, out, sim, verdicts, metrics, fault, timing)
    finally:
        sim.close()


def run(scenario: Scenario, controller=None, *, params: VesselParameters | None = None) -> tuple[Trajectory, Simulation]:
    """Run a scenario to its end; return the sampled trajectory and the (finished) simulation."""
    result = execute(scenario, controller, params=params)
    return result.trajectory, result.simulation
