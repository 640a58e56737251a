"""The fleet as an environment: a scenario's physics behind observations, stepped with tau.

::

    from harness.loop.env import FleetEnv
    env = FleetEnv("paper_2014")      # a Scenario, a scenario file, or the name of a bundled scenario
    obs = env.reset(seed=3)           # controllers.base.Observations at t = 0
    while not env.done:
        obs = env.step(tau)           # tau (N, 3): body-frame [X (N), Y (N), N (N m)] per vessel
    env.trajectory()                  # what trajectory.npz holds
    env.close()

**Time.** Step k applies tau_k from t_k = k h (h = ``physics.control_period``; zero-order hold) for one control
period, advancing the physics ``h / physics.timestep`` steps, and returns the observations at t_{k+1}. An episode
has ``duration / h + 1`` steps: the last, at the final time T, is judged and recorded (its tau is what the
controller commands at T) and ends the episode without advancing the physics. ``fleet.thrust_limits`` saturate tau
before it is applied: on ideal motors the saturated tau is exactly the force the physics applies over the period,
and it is the tau judged and recorded.

**Thrusters** (``fleet.actuators = "thrusters"``). The controller's tau (after ``fleet.thrust_limits``) is a
*request*: it is allocated to the five actuators once a period, from their actual state and the relative surge speed
at t_k (:mod:`harness.truth.allocation`), and the commands are held for the period. A step may instead give the
commands themselves, (N, 5) = [n1, n2, n3 (rev/s), delta1, delta2 (rad)] (a controller that declares
``commands = "actuators"``). Either way, the tau of the step, the one the observers judge and record
(:attr:`Step.tau`, ``trajectory.npz`` ``tau``), is the **delivered** generalised force at t_k:
tau_k = B f(n(t_k), delta(t_k), u_r(t_k)), the forces f = [T1, T2, T3, L1, L2] the propellers and rudders exert at the
sample time t_k from their actual (lagged) state at t_k and the relative surge speed at t_k
(:meth:`harness.truth.physics.Simulation.thruster_forces`), mapped to body-frame [X, Y, N] by the configuration matrix
B (:func:`harness.truth.thrusters.allocation_matrix`). It is the force on the hull at that instant (what MuJoCo's
first integrator stage of the period applies), computed from the same samples as the ``actuator`` and ``thrust``
rows of t_k: tau = B f, summed in the order f_1 .. f_5 (:func:`harness.truth.thrusters_compiled.delivered`;
numpy's thrust @ B.T agrees to rounding). It is not the period's mean: during [t_k, t_{k+1}) the
actuators move toward the new commands with their lags, and that motion shows in tau_{k+1}. A command takes effect
through the lags only: tau_0 is the force of the actuators at rest, 0. The request is kept as
:attr:`Step.tau_requested` and ``trajectory.npz`` ``tau_requested`` (NaN rows for a step given commands: nothing was
requested).

**The information structure holds by construction.** The environment hands out only
:class:`controllers.base.Observations` (each vessel's own state, the target, and its neighbours' states in G_i and
H_i(t), built by :class:`harness.loop.neighbours.InformationStructure`), never a MuJoCo object.

**Observers** watch every step from outside (dm_control's ``Environment`` and Gymnasium's wrappers keep the loop
this small): each object in ``env.observers`` has ``on_step(step)`` called with the :class:`Step` (the state at t_k
and the tau applied from t_k) before the physics advances; ``on_contacts(rows)``, if it has one, with the hull
contacts of every integrator stage of the physics steps just taken (:meth:`harness.truth.physics.Simulation.take_contacts`,
at reset those of the initial state); and ``on_fault(fault)``, if it has one, when the episode ends on a fault. The
verdict monitor and the recorder are observers (:mod:`harness.loop.runner`).

**Faults** end the episode early (``env.done``, ``env.fault``): a NaN or inf in tau (``non_finite_tau``) or in the
state (``non_finite_state``), a MuJoCo warning (``mujoco_warning``: MuJoCo resets the state after a bad acceleration,
so what would follow is not physics) or error (``mujoco_error``). :meth:`FleetEnv.stop` ends it with a fault from
outside (a controller's failure, Ctrl-C).

:class:`harness.loop.dm_env_adapter.DmEnv` adapts it to the ``dm_env`` API.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.base import Observations, TargetState
from harness.truth.state import all_finite
from harness.truth.thrusters_compiled import delivered
from harness.loop.neighbours import InformationStructure
from harness.truth.params import VesselParameters
from harness.scenarios.target import target_of


@dataclass
class Trajectory:
    """Samples of a run: t (T,), eta (T, N, 3), nu (T, N, 3), tau (T, N, 3), and q0 (T, 2) when there is a target.
    With thrusters (``fleet.actuators = "thrusters"``) also command (T, N, 5), the commands [n1, n2, n3 (rev/s),
    delta1, delta2 (rad)] applied from t; actuator (T, N, 5), their actual values at t; thrust (T, N, 5), the
    forces f = [T1, T2, T3, L1, L2] (N) at t; and tau_requested (T, N, 3), the controller's tau after thrust limits,
    the request that was allocated (NaN where a step gave commands). tau is then the delivered force B f at t, of
    the same samples: tau = B f (thrust @ B.T to rounding)."""

    t: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    tau: np.ndarray
    q0: np.ndarray | None = None
    command: np.ndarray | None = None
    actuator: np.ndarray | None = None
    thrust: np.ndarray | None = None
    tau_requested: np.ndarray | None = None

    _OPTIONAL = ("q0", "command", "actuator", "thrust", "tau_requested")

    def arrays(self) -> dict[str, np.ndarray]:
        out = {"t": self.t, "eta": self.eta, "nu": self.nu, "tau": self.tau}
        for name in self._OPTIONAL:
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out

    def first(self, rows: int) -> "Trajectory":
        """The first ``rows`` samples (a run that stopped early)."""
        return Trajectory(self.t[:rows], self.eta[:rows], self.nu[:rows], self.tau[:rows],
                          *(None if getattr(self, name) is None else getattr(self, name)[:rows]
                            for name in self._OPTIONAL))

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


@dataclass
class Fault:
    """Why a run stopped before its end: ``kind``, the time (s), the vessels concerned (1-based) and a message.

    Kinds: non_finite_state, non_finite_tau, mujoco_warning, mujoco_error (each fails ``bounded``),
    controller_exception, controller_output, timeout (the run's ``time_limit`` of wall time passed:
    :mod:`harness.loop.runner`), interrupted. Leaving a barrier's domain is not a fault: it fails
    ``no_collision`` or ``connectivity`` and the run goes on.
    """

    kind: str
    time: float
    vessels: list
    message: str

    def as_dict(self) -> dict:
        return {"kind": self.kind, "time": self.time, "vessels": self.vessels, "message": self.message}


@dataclass(slots=True)
class Step:
    """One control step as the observers see it: the state at t and the tau applied from t (on thrusters, the force
    delivered at t; see the module docstring). Observers read it and must not change it (not frozen only because a
    frozen dataclass costs microseconds a step to build)."""

    k: int  # control step, 0 .. n_control
    t: float  # s
    eta: np.ndarray  # (N, 3) x, y (m), psi (rad), earth frame
    nu: np.ndarray  # (N, 3) u, v (m/s), r (rad/s), body frame
    tau: np.ndarray  # (N, 3) X, Y (N), N (N m), body frame: on ideal motors the tau applied from t, after thrust
    #                  limits; on thrusters the delivered B f of the actuators' actual state at t
    target: TargetState | None
    contact_points: np.ndarray  # (K, 2) m, where MuJoCo's last evaluation (an integrator stage) found hull contacts
    recorded: bool  # a sample of trajectory.npz (every physics.record_period, and the final time)
    final: bool  # the final time: the physics does not advance after it
    actuator: np.ndarray | None = None  # (N, 5) thrusters' actual n1, n2, n3 (rev/s), delta1, delta2 (rad); recorded
    #                                     steps of a fleet on thrusters only
    thrust: np.ndarray | None = None  # (N, 5) their forces T1, T2, T3, L1, L2 (N), the same steps
    tau_requested: np.ndarray | None = None  # (N, 3) on thrusters, every step: the controller's tau after thrust
    #                                          limits, the request allocated from t (NaN: the step gave commands)


_NO_POINTS = np.zeros((0, 2))


def _timing_key(observer) -> str:
    """Where an observer's time goes in the breakdown: its ``timing_key``, else its class name."""
    return getattr(observer, "timing_key", None) or type(observer).__name__


def notify(observers, step, timing: dict) -> None:
    """``observer.on_step(step)`` for each, its time added to ``timing`` under its :func:`_timing_key`."""
    clock = time.perf_counter
    for observer in observers:
        c0 = clock()
        observer.on_step(step)
        key = _timing_key(observer)
        timing[key] = timing.get(key, 0.0) + clock() - c0


class FleetEnv:
    """A scenario's fleet as an environment (see the module docstring).

    ``params`` overrides the scenario's vessel table (tests use decoupled vessels); ``observers`` watch every step.
    """

    def __init__(self, scenario, *, params: VesselParameters | None = None, observers=()):
        self.scenario = _as_scenario(scenario)
        self._base = self.scenario
        self.params = params
        self.observers = list(observers)
        ph = self.scenario.physics
        self.control_period = ph.control_period
        self.substeps = int(round(ph.control_period / ph.timestep))
        self.n_control = int(round(self.scenario.duration / ph.control_period))
        per_record = int(round(ph.record_period / ph.control_period))
        steps = list(range(0, self.n_control + 1, per_record))
        if steps[-1] != self.n_control:
            steps.append(self.n_control)
        self._record_steps = steps
        fleet = self.scenario.fleet
        self._info = InformationStructure(fleet.initial_eta[:, :2], fleet.communication_radius, fleet.danger_radius)
        self._target = target_of(self.scenario)
        # the target at every control time, computed at once: t_k = k h, as the steps have it
        self._targets = None if self._target is None else self._target.table(
            np.arange(self.n_control + 1) * ph.control_period)
        self._model = None
        self._sim = None
        self._k = 0
        self.done = True
        self.fault: Fault | None = None
        self.timing: dict[str, float] = {}

    # --- what the environment tells ---------------------------------------------------------------------------------

    @property
    def n(self) -> int:
        """The number of vessels N."""
        return self.scenario.fleet.n

    @property
    def links(self) -> np.ndarray:
        """(K, 2) the initial communication links G (eq. (5)), unordered pairs i < j, 0-based."""
        return self._info.g_edges

    @property
    def time(self) -> float:
        """t of the current step, s."""
        return self._k * self.control_period

    @property
    def simulation(self):
        """The :class:`harness.truth.physics.Simulation` of the current episode: the harness's own handle on the physics
        (for its metrics and tests); it is never handed to a controller."""
        return self._sim

    # --- the episode ------------------------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None) -> Observations:
        """Start an episode at t = 0 and return its observations. ``seed`` overrides the scenario's seed (every
        random process: the Gauss-Markov disturbance); ``None`` uses the scenario's own."""
        from harness.truth.physics import Simulation, compile_model

        self.close()
        self.scenario = self._base if seed is None else self._base.with_seed(seed, key="seed")
        if self._model is None:  # building the fleet is most of the start-up: once per environment
            self._model = compile_model(self.scenario, self.params)
        self._sim = Simulation(self.scenario, self.params, model=self._model)
        from harness.loop.neighbours import Channel

        sc = self.scenario  # imperfect sensors and links, seeded with the episode's seed; None when perfect
        self._channel = (Channel(self.n, self.control_period, seed=sc.seed, sensors=sc.sensors, links=sc.links)
                         if Channel.needed(sc.sensors, sc.links) else None)
        n, T = self.n, len(self._record_steps)
        thrusters = self._sim.thrusters is not None
        self._traj = Trajectory(np.empty(T), np.empty((T, n, 3)), np.empty((T, n, 3)), np.empty((T, n, 3)),
                                np.empty((T, 2)) if self._target is not None else None,
                                *((*(np.empty((T, n, 5)) for _ in range(3)), np.empty((T, n, 3))) if thrusters
                                  else ()))
        self._allocator = None
        if thrusters:
            from harness.truth.allocation import Allocator

            self._allocator = Allocator(self._sim.thrusters.params, sc.fleet.thrusters["allocation"])
            self._allocation_error = np.full((self.n_control + 1, n), np.nan)  # NaN: a period given commands
            self._allocation_saturated = 0
            self._allocation_unconverged = 0
            self._allocated = 0
        self._row = 0
        self._k = 0
        self._saturated = 0
        self.done, self.fault = False, None
        self.timing = {"physics": 0.0, "observations": 0.0}
        self._points = self._sim.contact_points() if self._sim.hull_contacts() else _NO_POINTS
        self._contacts(self._sim.take_contacts())
        eta, nu, _ = self._sim.state()
        self._read_state(0.0, eta, nu)
        return self._obs

    def step(self, tau) -> Observations:
        """Apply tau (N, 3) from the current time for one control period (see the module docstring); return the
        observations at the next control time, or the current ones when the episode has ended."""
        self._started()
        if self.done:
            raise RuntimeError(f"the episode has ended at t = {self.time:g} s; call reset() to start another")
        tau = np.array(tau, dtype=float)  # a copy: the controller may reuse its array
        thrusters = self._allocator is not None
        commands = thrusters and tau.shape == (self.n, 5)
        if tau.shape != (self.n, 3) and not commands:
            raise ValueError(f"tau of shape {tau.shape}, expected ({self.n}, 3): one row [X, Y, N] per vessel"
                             + (f" (or commands ({self.n}, 5))" if thrusters else ""))
        t, k = self.time, self._k
        if not all_finite(tau):
            bad = np.flatnonzero(~np.all(np.isfinite(tau), axis=1))
            self.stop(Fault("non_finite_tau", t, (bad + 1).tolist(), "the controller returned NaN or inf"))
            return self._obs
        sim = self._sim
        final = k == self.n_control
        recorded = self._row < len(self._record_steps) and self._record_steps[self._row] == k
        command = actual = thrust = requested = None
        if thrusters:  # the actuators now: for the allocation, and the force they deliver now (the step's tau)
            actual = sim.actuator_state()
            thrust = sim.thruster_forces(actual)
        if commands:  # the actuators, commanded directly: nothing was requested
            command = tau
            requested = np.full((self.n, 3), np.nan)
        limits = self.scenario.fleet.thrust_limits
        if limits is not None and not commands:
            clipped = np.clip(tau, -limits, limits)
            self._saturated += int(np.any(clipped != tau, axis=1).sum())
            tau = clipped
        if thrusters and not commands:
            requested = tau
            current = sim.current
            allocation = self._allocator(tau, actual, eta=self._eta, nu=self._nu,
                                         current=None if current is None else current.velocity(t))
            command = allocation.command
            self._allocation_error[k] = allocation.error
            self._allocation_saturated += int(allocation.saturated.sum())
            self._allocation_unconverged += self._allocator.failed
            self._allocated += self.n
        if thrusters:  # what is judged and recorded: the generalised force the actuators deliver at t, B f
            tau = delivered(thrust, self._allocator.B, np.empty((self.n, 3)))
        if not recorded:  # the Step carries the actuators' record on recorded steps only
            actual = thrust = None
        step = Step(k, t, self._eta, self._nu, tau, self._tstate, self._points, recorded, final, actual, thrust,
                    requested)
        if recorded:
            tr, row = self._traj, self._row
            tr.t[row], tr.eta[row], tr.nu[row], tr.tau[row] = t, self._eta, self._nu, tau
            if tr.q0 is not None:
                tr.q0[row] = self._tstate.q0
            if thrusters:
                tr.command[row], tr.actuator[row], tr.thrust[row] = command, actual, thrust
                tr.tau_requested[row] = requested
            self._row += 1
        notify(self.observers, step, self.timing)
        clock = time.perf_counter
        if final:
            self.done = True
            return self._obs
        if thrusters:
            sim.command(command)
        else:
            sim.apply(tau)
        t_next = (k + 1) * self.control_period
        c0 = clock()
        try:
            sim.step(self.substeps)
        except Exception as exc:  # mujoco.FatalError, e.g. out of arena memory for a pile of contacts
            if type(exc).__name__ != "FatalError":
                raise
            self.stop(Fault("mujoco_error", t_next, [], f"MuJoCo stopped with an error: {str(exc).splitlines()[0]}"))
            return self._obs
        finally:
            self.timing["physics"] += clock() - c0
            rows = sim.take_contacts()  # the stages' contacts, also of a period that ends in a fault; but not those
            # after MuJoCo reset the state on a bad acceleration (its clock back at 0, every hull at qpos0): they
            # are not the physics, and would be judged as collisions of the run
            self._contacts(rows if not len(rows) or rows[:, 0].min() >= t_next - self.control_period - 1e-9
                           else rows[rows[:, 0] >= t_next - self.control_period - 1e-9])
        self._points = sim.contact_points() if sim.hull_contacts() else _NO_POINTS
        if sim.warned():  # MuJoCo resets the state on a bad acceleration: what follows is not the physics
            self.stop(Fault("mujoco_warning", t_next, [], "MuJoCo warned: " + ", ".join(sim.warnings())))
            return self._obs
        self._k = k + 1
        if self._k == self.n_control:  # the final state, evaluated once, so that its contacts are judged too
            sim.forward()
            self._contacts(sim.take_contacts())
        eta, nu, bad = sim.state()
        if len(bad):
            self.stop(Fault("non_finite_state", t_next, (bad + 1).tolist(), "the state became NaN or inf"))
            return self._obs
        self._read_state(t_next, eta, nu)
        return self._obs

    def _contacts(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        for observer in self.observers:
            if hasattr(observer, "on_contacts"):
                observer.on_contacts(rows)

    def stop(self, fault: Fault) -> None:
        """End the episode now, because of ``fault``; observers with ``on_fault`` are told."""
        if self.done:
            return
        self.done, self.fault = True, fault
        for observer in self.observers:
            if hasattr(observer, "on_fault"):
                observer.on_fault(fault)

    def trajectory(self) -> Trajectory:
        """The samples of the episode so far (every ``physics.record_period`` and the final time)."""
        self._started()
        return self._traj.first(self._row) if self._row < len(self._record_steps) else self._traj

    def metrics(self) -> dict:
        """Facts of the episode for ``summary.json``: steps, the hydrodynamics backend, MuJoCo's warnings, the
        largest |tau| recorded (on thrusters the delivered tau; the request's in ``thrusters``) and how often tau was
        saturated by ``fleet.thrust_limits``."""
        traj = self.trajectory()  # (and refuses before reset())
        return {
            "vessels": self.n,
            "duration_s": self.scenario.duration,
            "control_steps": self.n_control,
            "physics_steps": self.n_control * self.substeps,
            "hydrodynamics_backend": self._sim.hydrodynamics_backend,
            "mujoco_warnings": self._sim.warnings(),
            "max_abs_tau": np.abs(traj.tau).max(axis=(0, 1)).tolist() if len(traj.t) else None,
            "saturated_fraction": self._saturated / max(1, (self.n_control + 1) * self.n),
            **({"contact_rows_lost": self._sim.contacts_lost} if self._sim.contacts_lost else {}),
            **({"thrusters": self._thruster_metrics()} if self._allocator is not None else {}),
        }

    def _thruster_metrics(self) -> dict:
        """The allocation's record (summary.json ``metrics.thrusters``): the method, the vessel-periods allocated (the
        final time's included) and those whose active set did not converge (kept feasible; expected 0), the error
        ||B f - tau|| of every allocated vessel and period (N and N m in one norm) as mean, median, 95th percentile
        and maximum, the
        saturated fraction (periods whose allocation without limits would cross one), each actuator's largest
        actual |n| or |delta|, and the largest |tau| requested (the recorded requests; None when every step gave
        commands)."""
        errors = self._allocation_error[:self._k + 1]
        errors = errors[np.isfinite(errors)]
        traj = self.trajectory()
        out = {"allocation": self._allocator.method, "allocated": int(self._allocated),
               "unconverged": int(self._allocation_unconverged),
               "allocation_error": None, "saturated_fraction": None,
               "max_abs_actuator": (np.abs(traj.actuator).max(axis=(0, 1)).tolist() if len(traj.t) else None),
               "max_abs_tau_requested": None}
        asked = np.abs(traj.tau_requested)
        if np.isfinite(asked).any():
            out["max_abs_tau_requested"] = np.where(np.isnan(asked), -np.inf, asked).max(axis=(0, 1)).tolist()
        if len(errors):
            out["allocation_error"] = {"mean": float(errors.mean()), "median": float(np.median(errors)),
                                       "p95": float(np.quantile(errors, 0.95)), "max": float(errors.max())}
            out["saturated_fraction"] = self._allocation_saturated / max(1, self._allocated)
        return out

    def _started(self) -> None:
        if self._sim is None:
            raise RuntimeError("no episode yet: call reset() first")

    def close(self) -> None:
        """Release the physics of the current episode (its callback registrations)."""
        if self._sim is not None:
            self._sim.close()

    def __enter__(self) -> "FleetEnv":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _read_state(self, t: float, eta: np.ndarray, nu: np.ndarray) -> None:
        self._eta, self._nu = eta, nu
        self._tstate = self._targets.state(self._k) if self._target is not None else None
        c0 = time.perf_counter()
        self._obs = self._info.observe(t, self._eta, self._nu, self._tstate)
        if self._channel is not None:  # what the sensors and the radio make of it ([sensors], [links])
            self._obs = self._channel.process(self._obs)
        self.timing["observations"] += time.perf_counter() - c0


def _as_scenario(scenario):
    """A Scenario as it is, else the scenario file at that path, else the bundled scenario of that name."""
    from harness.scenarios.scenario import Scenario, load

    if isinstance(scenario, Scenario):
        return scenario
    from harness.resources import bundled_scenarios

    bundled = bundled_scenarios()
    path = Path(scenario)
    return load(bundled[str(scenario)] if not path.exists() and str(scenario) in bundled else path)
