"""The closed loop: a controller under test driving :class:`harness.loop.env.FleetEnv`, with the judge and the recorder
watching each step.

:func:`execute` makes the controller (:mod:`harness.loop.controller`), resets the environment and the controller, and
then, every control period, hands the controller its observations and the environment its tau, until the episode
ends. What the run is judged and recorded by are observers of the environment: the verdict monitor
(:class:`harness.judge.verdicts.Monitor`), the recorder (:mod:`harness.outputs.recording`) and the progress display
(:mod:`harness.outputs.progress`). The conformance check of the information structure (:mod:`harness.loop.conformance`) wraps
the controller. The runner itself only decides when the loop stops: at the end, on a fault of the physics
(reported by the environment), on a failure of the controller (an exception, or a tau of the wrong shape), or on
Ctrl-C between two steps.
"""

from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from harness.loop.diagnostics import diagnostics_of
from harness.loop.env import Fault, FleetEnv, Trajectory
from harness.truth.params import VesselParameters
from harness.loop.controller import Made, make_controller, output_width
from harness.scenarios.scenario import Scenario
from harness.judge import claims as claim_rules
from harness.judge.verdicts import Monitor, closest_call

__all__ = ["execute", "run", "RunResult", "Fault", "Trajectory", "NullRecorder", "sigint_flag"]


@dataclass
class RunResult:
    """Everything a run produced: the sampled trajectory, the finished simulation, the verdicts and metrics."""

    scenario: Scenario
    trajectory: Trajectory
    simulation: object  # harness.truth.physics.Simulation, finished
    verdicts: dict
    metrics: dict  # deterministic: the same scenario and seed give the same metrics (summary.json)
    fault: Fault | None = None
    timing: dict = field(default_factory=dict)  # wall time and its breakdown (timing.json): not repeatable
    controller: dict = field(default_factory=dict)  # which controller ran (summary.json)
    not_judged: dict = field(default_factory=dict)  # verdict -> why it was left out of this run (summary.json)
    error: dict | None = None  # the controller's exception: type, message, where, and its tracebacks (error.txt)
    not_claimed: dict = field(default_factory=dict)  # verdict -> why it is no claim of this run ([verdicts] claims)
    claims: tuple = claim_rules.CLAIMS  # the claims the run makes (harness.judge.claims.claimed)

    @property
    def claimed(self) -> dict:
        """The verdicts of the run's claims (``verdicts`` holds every one measured, claimed or not)."""
        return {k: v for k, v in self.verdicts.items() if k in self.claims}

    @property
    def status(self) -> str:
        """passed, failed or inconclusive (:func:`harness.judge.claims.status`): no claim passes unjudged, and only
        claims count."""
        return claim_rules.status(self.claimed, self.not_judged, self.fault)

    @property
    def passed(self) -> bool:
        return self.status == "passed"

    def summary(self) -> dict:
        """The content of ``summary.json``."""
        return {
            "scenario": self.scenario.name,
            "controller": self.controller,
            "passed": self.passed,
            "status": self.status,
            "scenario_warnings": list(self.scenario.warnings),
            "interrupted": self.fault is not None and self.fault.kind == "interrupted",
            "fault": None if self.fault is None else self.fault.as_dict(),
            "verdicts": {name: v.as_dict() for name, v in self.claimed.items()},
            "closest_call": closest_call(self.claimed),  # the verdict of the smallest margin / scale, and where
            "not_judged": self.not_judged,
            "not_claimed": {name: {"why": why, "measured": None if name not in self.verdicts else
                                   self.verdicts[name].as_dict()} for name, why in self.not_claimed.items()},
            "metrics": self.metrics,
            "error": None if self.error is None else {
                "file": "error.txt", **{k: self.error[k] for k in ("type", "message", "where")}},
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
    """The recorder interface, recording nothing (see :mod:`harness.outputs.recording`)."""

    def start(self, scenario: Scenario, g_edges: np.ndarray) -> None: ...

    def sample(self, t: float, eta, nu, tau, q0, margins: dict, diagnostics: dict, contacts: np.ndarray, *,
               actuators=None) -> None: ...

    def finish(self, verdicts: dict, t_end: float) -> None: ...


class _RecorderFeed:
    """The observer that feeds a recorder its samples: the state and tau of each recorded step, the judge's margins
    so far, and the controller's own diagnostics (:func:`harness.loop.diagnostics.diagnostics_of`, checked)."""

    timing_key = "recording"

    def __init__(self, recorder, monitor: Monitor, controller):
        self.recorder, self.monitor, self.controller = recorder, monitor, controller

    def on_step(self, step) -> None:
        if not step.recorded or isinstance(self.recorder, NullRecorder):
            return
        self.recorder.sample(step.t, step.eta, step.nu, step.tau, None if step.target is None else step.target.q0,
                             self.monitor.margins(), diagnostics_of(self.controller, len(step.eta)),
                             step.contact_points,
                             actuators=None if step.actuator is None else (step.actuator, step.thrust))


def execute(scenario: Scenario, controller=None, *, params: VesselParameters | None = None, recorder=None,
            on_start=None, progress=None, check_information_structure: int | None = None) -> RunResult:
    """Run a scenario to its end, judging the verdicts on every control step.

    ``controller`` is a :class:`harness.loop.controller.Made`, any object with ``reset`` and ``act``, or None for the
    scenario's own (made by the registry). ``params`` overrides the truth model's vessel table (and so the nominal
    model the controller is told). ``recorder`` gets the samples (:class:`harness.outputs.recording.Recorder`);
    ``progress`` is one more observer (:class:`harness.outputs.progress.Progress`). ``check_information_structure = K``
    adds the ``information_structure`` verdict, checked at K control steps. ``on_start()`` is called when the
    model is built and the control loop begins.
    """
    started = time.perf_counter()
    if controller is None:
        controller = make_controller(scenario, params)
    made = controller if isinstance(controller, Made) else None
    ctrl = made.controller if made is not None else controller
    described = made.describe() if made is not None else {
        "kind": "object", "factory": None, "params": {}, "distribution": None, "version": None,
        "class": f"{type(ctrl).__module__}.{type(ctrl).__qualname__}"}
    recorder = recorder if recorder is not None else NullRecorder()
    env = FleetEnv(scenario, params=params)
    monitor = Monitor.for_scenario(scenario, env.links)
    env.observers = ([monitor] + ([_RecorderFeed(recorder, monitor, ctrl)] if not isinstance(recorder, NullRecorder)
                                  else []) + ([progress] if progress is not None else []))
    actor = ctrl
    if check_information_structure:
        from harness.loop.conformance import InformationStructureCheck

        actor = InformationStructureCheck(ctrl, n_control=env.n_control, danger_radius=scenario.fleet.danger_radius,
                                          steps=check_information_structure, seed=scenario.seed)
    width = output_width(ctrl)  # tau (N, 3), or thruster commands (N, 5) from a controller that declares them
    clock = time.perf_counter
    spent_controller = 0.0
    error = None
    try:
        obs = env.reset()
        recorder.start(scenario, env.links)
        try:
            actor.reset(env.n, env.control_period)
        except (Exception, SystemExit) as exc:  # the controller under test failed: a result, not a crash
            error = _error(exc)
            env.stop(Fault("controller_exception", 0.0, [], f"the controller's reset raised {type(exc).__name__}: {exc}"))
        loop_start = clock()
        if on_start is not None:
            on_start()
        with sigint_flag() as interrupted:
            while not env.done:
                if interrupted():
                    env.stop(Fault("interrupted", env.time, [], "interrupted by SIGINT (Ctrl-C)"))
                    break
                c0 = clock()
                try:
                    tau = np.asarray(actor.act(obs), dtype=float)
                except (Exception, SystemExit) as exc:  # the controller under test failed: a result, not a crash
                    error = _error(exc)
                    env.stop(Fault("controller_exception", env.time, [],
                                   f"the controller raised {type(exc).__name__}: {exc}"))
                    break
                finally:
                    spent_controller += clock() - c0
                if tau.shape != (env.n, width):
                    env.stop(Fault("controller_output", env.time, [],
                                   f"{'commands' if width == 5 else 'tau'} of shape {tau.shape}, expected ({env.n}, "
                                   f"{width})"))
                    break
                obs = env.step(tau)
        loop = clock() - loop_start
        verdicts = monitor.verdicts()
        not_judged = monitor.not_judged()
        if actor is not ctrl:
            verdict = actor.verdict()
            if verdict is not None:
                verdicts[verdict.name] = verdict
            else:  # left out, as a verdict that does not apply is; but the run says why
                not_judged["information_structure"] = ("no control step was checked with another vessel to perturb "
                                                       "(a fleet of one vessel, or a run that ended at once)")
        # a controller handed over as an object, not made from the scenario: its declaration is unknown, so every
        # claim applies to it
        made_claims = claim_rules.claimed(scenario, len(env.links), actor is not ctrl, None if made is not None else True)
        claimed, not_judged, not_claimed = claim_rules.split(verdicts, not_judged, made_claims, scenario)
        c0 = clock()
        recorder.finish(claimed, env.fault.time if env.fault is not None else scenario.duration)
        spent = {"physics": env.timing["physics"], "observations": env.timing["observations"],
                 "controller": spent_controller - getattr(actor, "spent", 0.0),
                 "verdicts": env.timing.get("verdicts", 0.0),
                 "recording": env.timing.get("recording", 0.0) + clock() - c0}
        if actor is not ctrl:
            spent["information_structure_check"] = actor.spent
        wall = time.perf_counter() - started
        spent["other"] = wall - sum(spent.values())  # building the model, state reads, bookkeeping
        spent["loop"] = loop
        trajectory = env.trajectory()
        metrics = env.metrics()
        if scenario.target is not None and len(trajectory.t):
            dist = np.linalg.norm(trajectory.eta[-1, :, :2] - trajectory.q0[-1], axis=1)
            metrics["final_distance_to_q0"] = dist.tolist()
        if env.fault is not None:
            metrics["stopped_at_s"] = env.fault.time
        timing = {"wall_time_s": round(wall, 3), "time_breakdown_s": {k: round(v, 3) for k, v in spent.items()}}
        return RunResult(scenario, trajectory, env.simulation, verdicts, metrics, env.fault, timing, described, not_judged,
                         error, not_claimed, made_claims)
    finally:
        env.close()


def _error(exc: BaseException) -> dict:
    """What a run keeps of the controller's exception: its type, message, where the user's code raised
    (:func:`harness.tracebacks.user_frame`), and its tracebacks as text."""
    from harness.tracebacks import full_traceback, user_frame, user_traceback

    return {"type": type(exc).__name__, "message": str(exc), "where": user_frame(exc),
            "traceback": full_traceback(exc), "user_traceback": user_traceback(exc)}


def run(scenario: Scenario, controller=None, *, params: VesselParameters | None = None) -> tuple[Trajectory, object]:
    """Run a scenario to its end; return the sampled trajectory and the (finished) simulation."""
    result = execute(scenario, controller, params=params)
    return result.trajectory, result.simulation
