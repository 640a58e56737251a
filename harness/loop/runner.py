"""The closed loop: a controller under test driving :class:`harness.loop.env.FleetEnv`, with the judge and the recorder
watching each step.

:func:`execute` makes the controller (:mod:`harness.loop.controller`), resets the environment and the controller, and
then, every control period, hands the controller its observations and the environment its tau, until the episode
ends. What the run is judged and recorded by are observers of the environment: the verdict monitor
(:class:`harness.judge.verdicts.Monitor`), the recorder (:mod:`harness.outputs.recording`) and the progress display
(:mod:`harness.outputs.progress`). The conformance check of the information structure (:mod:`harness.loop.conformance`) wraps
the controller. The runner itself only decides when the loop stops: at the end, on a fault of the physics
(reported by the environment), on a failure of the controller (an exception, or a tau of the wrong shape), on
Ctrl-C between two steps, or past the scenario's ``time_limit`` of wall time (the fault ``timeout``: a controller
that hangs or is too slow; see :class:`_Loop` for how a call that does not return is ended, and what cannot be).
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
from harness.loop.controller import Made, VesselOutputError, make_controller, output_width
from harness.loop.native import plan as plan_native
from harness.scenarios.scenario import Scenario
from harness.judge import claims as claim_rules
from harness.judge.requirements import judge_requirements, reads_report
from harness.judge.signals import Base, SignalLog
from harness.judge.verdicts import Monitor, closest_call
from harness.scenarios.scenario import signal_facts

__all__ = ["execute", "run", "RunResult", "Fault", "Trajectory", "NullRecorder", "sigint_flag", "RunTimeout",
           "TIMEOUT_GRACE"]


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
    signals: Base | None = None  # every control step's t, eta, nu, tau and q0: what requirements are judged on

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
            "requirements": [{"name": r.name, "formula": r.formula, "description": r.description,
                              **({"guide": True} if r.name in self.not_claimed else {})}
                             for r in self.scenario.requirements],
            "closest_call": closest_call(self.claimed),  # the verdict of the smallest margin / scale, and where
            "not_judged": self.not_judged,
            "not_claimed": {name: {"why": why, "measured": None if name not in self.verdicts else
                                   self.verdicts[name].as_dict(),
                                   **({"guide": True} if name not in claim_rules.CLAIMS else {})}
                            for name, why in self.not_claimed.items()},
            "metrics": self.metrics,
            "error": None if self.error is None else {
                "file": "error.txt", **{k: self.error[k] for k in ("type", "message", "where")}},
        }


_SIGINT = {"depth": 0, "hit": False}


@contextmanager
def sigint_flag():
    """While running, Ctrl-C (SIGINT) sets a flag that the loop checks every control step (the native loop: whenever
    its compiled call returns), so the run stops between steps and writes what it has. Re-entrant: the CLI holds it
    for a whole command, so a Ctrl-C while the model is still being built stops the run at its first step. Outside the main thread the default handling stays."""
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

    def finish(self, verdicts: dict, t_end: float, robustness: dict | None = None) -> None: ...


class _RecorderFeed:
    """The observer that feeds a recorder its samples: the state and tau of each recorded step, the judge's margins
    so far, and the controller's own diagnostics (:func:`harness.loop.diagnostics.diagnostics_of`, checked)."""

    timing_key = "recording"

    def __init__(self, recorder, monitor: Monitor, controller):
        self.recorder, self.monitor, self.controller = recorder, monitor, controller
        #: what gives the diagnostics of the step being recorded: the controller's (checked), unless the native loop
        #: reads them from its compiled step's state (harness.loop.native)
        self.source = lambda n: diagnostics_of(self.controller, n)

    def on_step(self, step) -> None:
        if not step.recorded or isinstance(self.recorder, NullRecorder):
            return
        self.recorder.sample(step.t, step.eta, step.nu, step.tau, None if step.target is None else step.target.q0,
                             self.monitor.margins(), self.source(len(step.eta)),
                             step.contact_points,
                             actuators=None if step.actuator is None else (step.actuator, step.thrust))


def execute(scenario: Scenario, controller=None, *, params: VesselParameters | None = None, recorder=None,
            on_start=None, progress=None, check_information_structure: int | None = None,
            information_window: int | None = None, loop: str = "auto") -> RunResult:
    """Run a scenario to its end, judging the verdicts on every control step.

    ``controller`` is a :class:`harness.loop.controller.Made`, any object with ``reset`` and ``act``, or None for the
    scenario's own (made by the registry). ``params`` overrides the truth model's vessel table (and so the nominal
    model the controller is told). ``recorder`` gets the samples (:class:`harness.outputs.recording.Recorder`);
    ``progress`` is one more observer (:class:`harness.outputs.progress.Progress`). ``check_information_structure = K``
    adds the ``information_structure`` verdict, checked at K control steps, each by replays of the
    ``information_window`` control steps before it (None: :data:`harness.loop.conformance.DEFAULT_WINDOW`; 0: the
    current observation alone). ``on_start()`` is called when the model is built and the control loop begins.
    ``loop`` is ``auto`` (the native loop, :mod:`harness.loop.native`, when the controller declares a compiled step
    and the run allows it; bit-identical to the Python loop) or ``python``.
    """
    if loop not in ("auto", "python"):
        raise ValueError(f"loop: expected 'auto' or 'python', got {loop!r}")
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
    logs_reports = any(reads_report(r) for r in scenario.requirements)  # only then: diagnostics at every step
    log = SignalLog(env.n_control, signal_facts(scenario.fleet.n, scenario.fleet.initial_eta,
                                                scenario.fleet.communication_radius, scenario.target is not None,
                                                scenario.fleet.thrust_limits),
                    report=(lambda: diagnostics_of(ctrl, scenario.fleet.n)) if logs_reports else None)
    env.observers = ([monitor, log] + ([_RecorderFeed(recorder, monitor, ctrl)] if not isinstance(recorder, NullRecorder)
                                       else []) + ([progress] if progress is not None else []))
    actor = ctrl
    if check_information_structure:
        from harness.loop.conformance import DEFAULT_WINDOW, InformationStructureCheck

        window = DEFAULT_WINDOW if information_window is None else information_window
        actor = InformationStructureCheck(ctrl, n_control=env.n_control, danger_radius=scenario.fleet.danger_radius,
                                          steps=check_information_structure, window=window, seed=scenario.seed)
    open_check = None
    if made is not None and not scenario.controller.closed_loop:  # a declared open loop is tested, not trusted
        from harness.loop.conformance import OpenLoopCheck

        actor = open_check = OpenLoopCheck(actor, n_control=env.n_control, seed=scenario.seed, probe=ctrl)
    width = output_width(ctrl)  # tau (N, 3), or thruster commands (N, 5) from a controller that declares them
    clock = time.perf_counter
    # the native loop (one compiled call per control period) when the controller declares a compiled step and the
    # run allows it (harness.loop.native.plan); else, or with loop = "python", the Python loop
    vessels, loop_why = (None, "loop = python") if loop == "python" else plan_native(
        scenario, made, env, actor=actor, logs_reports=logs_reports)
    native = None if vessels is None else {"controllers": vessels, "monitor": monitor, "log": log,
                                           "others": env.observers[2:], "fleet": not made.per_vessel,
                                           "open_check": open_check}
    try:
        # the control loop, from the episode's reset to its end (_Loop); with a time limit, in a thread of its own
        looped = _Loop(env, actor, recorder, width, on_start, scenario.time_limit, native)
        with sigint_flag() as interrupted:
            looped.run(interrupted)
        spent_controller, error, loop = looped.spent_controller, looped.error, looped.wall
        verdicts = monitor.verdicts()
        not_judged = monitor.not_judged()
        checked = actor.controller if open_check is not None else actor  # the information-structure check, if any
        if checked is not ctrl:
            verdict = checked.verdict()
            if verdict is not None:
                verdicts[verdict.name] = verdict
            else:  # left out, as a verdict that does not apply is; but the run says why
                not_judged["information_structure"] = ("no control step was checked with another vessel to perturb "
                                                       "(a fleet of one vessel, or a run that ended at once)")
        base = log.base()
        c0 = clock()
        robustness: dict = {}
        judged, unjudged = judge_requirements(scenario, base, series=robustness)  # [[requirements]], in STL (RTAMT)
        verdicts.update(judged)
        not_judged.update(unjudged)
        requirements_time = clock() - c0
        # a controller handed over as an object, not made from the scenario: its declaration is unknown, so every
        # claim applies to it; so does one whose factory declared an open loop that its tau refuted
        closes_loop = True if made is None or (open_check is not None and open_check.refuted) else None
        if open_check is not None:
            described = {**described, "open_loop": {"declared": True, "checks": open_check.checks,
                                                    "refuted": open_check.refuted}}
        made_claims = claim_rules.claimed(scenario, len(env.links), checked is not ctrl, closes_loop)
        claimed, not_judged, not_claimed = claim_rules.split(verdicts, not_judged, made_claims, scenario)
        c0 = clock()
        recorder.finish(claimed, env.fault.time if env.fault is not None else scenario.duration, robustness)
        spent = {"physics": env.timing["physics"], "observations": env.timing["observations"],
                 **({"native_loop": looped.native_spent} if looped.native is not None else {}),
                 "controller": spent_controller - (0.0 if looped.native is not None else  # (native: no act called)
                                                   sum(w.spent for w in (open_check, checked)
                                                       if w is not None and w is not ctrl)),
                 "verdicts": env.timing.get("verdicts", 0.0) + env.timing.get("signals", 0.0) + requirements_time,
                 "recording": env.timing.get("recording", 0.0) + clock() - c0}
        if checked is not ctrl:
            spent["information_structure_check"] = checked.spent
        if open_check is not None:
            spent["open_loop_check"] = open_check.spent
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
        timing = {"wall_time_s": round(wall, 3), "time_breakdown_s": {k: round(v, 3) for k, v in spent.items()},
                  "loop": "native" if looped.native is not None else "python",
                  **({"python_loop_because": looped.native_why or loop_why} if looped.native is None else {})}
        return RunResult(scenario, trajectory, env.simulation, verdicts, metrics, env.fault, timing, described, not_judged,
                         error, not_claimed, made_claims, base)
    finally:
        env.close()


def _error(exc: BaseException) -> dict:
    """What a run keeps of the controller's exception: its type, message, where the user's code raised
    (:func:`harness.tracebacks.user_frame`), and its tracebacks as text."""
    from harness.tracebacks import full_traceback, user_frame, user_traceback

    return {"type": type(exc).__name__, "message": str(exc), "where": user_frame(exc),
            "traceback": full_traceback(exc), "user_traceback": user_traceback(exc)}


class RunTimeout(BaseException):
    """Raised in the thread of a run past its time limit, inside the controller's call that has not returned
    (:class:`_Loop`). A BaseException, so that a controller's ``except Exception`` does not swallow it; the run turns
    it into the fault ``timeout``."""


#: After the time limit, how long (s) the controller's call still running gets to end once :class:`RunTimeout` has
#: been raised in it (a loop in Python ends within milliseconds), before the run is reported without waiting for
#: it: a call stuck in compiled code (``time.sleep``, a C extension) takes the exception only when it returns.
TIMEOUT_GRACE = 2.0


class _Loop:
    """The control loop of one run, from the episode's reset to its end: the controller's reset, then every control
    step until the end, a fault, Ctrl-C or the time limit.

    Without a time limit it runs in the calling thread. With one (``scenario.time_limit``, s of wall time counted
    from the end of the model's build: the controller's reset and the control loop) it runs in a daemon thread of
    its own, which the calling thread watches (:meth:`_watch`): the same in the CLI's main thread and in a Dask
    worker's thread, where no signal can be used. The loop stops by itself at the first control step past the
    limit. A controller's call still running then gets :class:`RunTimeout` raised in it
    (``PyThreadState_SetAsyncExc``), and only while the controller has control (:attr:`calling`, under
    :attr:`lock`), so that the harness's state is never cut between two updates: the run keeps every step it
    finished. A call that has not ended :data:`TIMEOUT_GRACE` s later (stuck in compiled code) is given up: the
    calling thread reports the run from what it finished, which the stuck call, holding only its arguments, cannot
    change; its thread ends when the call returns and the pending exception fires. Building the model (the
    harness's own code, which ends; seconds, or some 20 s on numba's cold cache) is not counted, nor cut short.
    """

    def __init__(self, env: FleetEnv, actor, recorder, width: int, on_start, limit: float | None, native=None):
        self.env, self.actor, self.recorder, self.width, self.on_start = env, actor, recorder, width, on_start
        self.native = native  # the native loop's parts (harness.loop.native), or None: the Python loop
        self.native_why = None  # why the native loop planned did not run after all (NativeUnavailable)
        self.native_loop = None  # the NativeLoop running, whose stop flag the watch raises at the time limit
        self.preparing = False  # the native loop is being compiled (the time limit waits)
        self.native_spent = 0.0  # s in the native loop's compiled calls
        self.limit = limit
        self.deadline = None  # time.perf_counter() past which the run stops: the limit after the model is built
        self.spent_controller = 0.0  # s in the controller's calls
        self.error = None  # the controller's exception (_error), when one stopped the run
        self.wall = 0.0  # s, the loop's wall time (after the reset)
        self.lock = threading.Lock()  # held to change, or to act on, whether the controller has control
        self.calling = None  # "reset" or "act" while the controller has control
        self.since = 0.0  # when that call began
        self.last_call = None  # the controller's last call begun: reset or act
        self.abandoned = False  # the watch gave up on a stuck call and reported the run itself
        self.built = threading.Event()  # the model is built (or building it failed)
        self.exception = None  # the harness's own exception in the run's thread, raised again in the calling one
        self._loop_start = None

    def run(self, interrupted) -> None:
        """Run the loop to its end; ``interrupted()`` says when Ctrl-C asks it to stop."""
        if self.limit is None:
            self._run(interrupted)
            return
        import contextvars

        thread = threading.Thread(target=contextvars.copy_context().run, args=(self._thread, interrupted),
                                  name="cybership-harness run", daemon=True)
        thread.start()
        self._watch(thread)
        if self.exception is not None:
            exc, self.exception = self.exception, None
            raise exc

    def _thread(self, interrupted) -> None:
        try:
            self._run(interrupted)
        except RunTimeout:  # delivered after the loop ended (the watch gave up on it): nothing left to do
            pass
        except BaseException as exc:  # noqa: BLE001 - the harness's own error: raised again in the calling thread
            self.exception = exc
        finally:
            self.built.set()

    def _run(self, interrupted) -> None:
        env, actor, clock = self.env, self.actor, time.perf_counter
        obs = env.reset()
        self.recorder.start(env.scenario, env.links)
        if self.limit is not None:  # the clock starts now: the controller's reset and the loop
            self.deadline = clock() + self.limit
        self.built.set()
        try:
            try:
                self._call("reset", actor.reset, env.n, env.control_period)
            except RunTimeout:
                raise
            except BaseException as exc:  # noqa: BLE001 - the controller under test failed: a result, not a crash
                # (KeyboardInterrupt too: Ctrl-C sets a flag here, never raises in the controller's call, so one
                # raised there is the controller's own, and must not pass for an interruption, which is no failure)
                self._failed(exc, "'s reset")
            self._loop_start = clock()
            if self.on_start is not None:
                self.on_start()
            if self.native is not None and not env.done:
                self._run_native(interrupted)
            while not env.done:
                if interrupted():
                    env.stop(Fault("interrupted", env.time, [], "interrupted by SIGINT (Ctrl-C)"))
                    break
                if self.deadline is not None and clock() >= self.deadline:
                    env.stop(self._timeout())
                    break
                try:
                    tau = np.asarray(self._call("act", actor.act, obs), dtype=float)
                except VesselOutputError as exc:  # a per-vessel controller's tau_i of the wrong shape
                    env.stop(Fault("controller_output", env.time, [], str(exc)))
                    break
                except RunTimeout:
                    raise
                except BaseException as exc:  # noqa: BLE001 - the controller failed (KeyboardInterrupt too: above)
                    self._failed(exc)
                    break
                if tau.shape != (env.n, self.width):
                    env.stop(Fault("controller_output", env.time, [],
                                   f"{'commands' if self.width == 5 else 'tau'} of shape {tau.shape}, expected "
                                   f"({env.n}, {self.width})"))
                    break
                obs = env.step(tau)
        except RunTimeout:  # raised by the watch in the controller's call (or as it returned)
            with self.lock:
                if not self.abandoned:
                    env.stop(self._timeout(self.last_call))
        finally:
            if self._loop_start is not None and not self.abandoned:
                self.wall = clock() - self._loop_start

    def _run_native(self, interrupted) -> None:
        """The loop as the native one (:class:`harness.loop.native.NativeLoop`): Ctrl-C is checked whenever its
        compiled call returns (every recorded step, and every :data:`harness.loop.native.BLOCK` steps), the time limit
        at every step (the watch raises the loop's stop flag). A compiled step that raises is the controller's
        failure, as in the Python loop."""
        from harness.loop.native import NativeLoop

        from harness.loop.native import NativeUnavailable

        parts = self.native
        try:
            native = NativeLoop(self.env, parts["controllers"], parts["monitor"], parts["log"], parts["others"],
                                fleet=parts["fleet"], open_check=parts["open_check"])
        except NativeUnavailable as exc:  # found only once the controller is made and reset: the Python loop runs
            self.native, self.native_why = None, str(exc)
            return
        c0 = time.perf_counter()
        self.preparing = True
        try:
            native.prepare()  # compiled, or loaded from numba's cache: the harness's own work, not counted
        finally:
            if self.deadline is not None:
                self.deadline += time.perf_counter() - c0
            self.native_loop = native
            self.preparing = False

        def stopped():
            if interrupted():
                return Fault("interrupted", self.env.time, [], "interrupted by SIGINT (Ctrl-C)")
            return None

        try:
            native.run(stopped, self._timeout)
        except RunTimeout:
            raise
        except BaseException as exc:  # noqa: BLE001 - the compiled step (or its load) raised: the controller failed
            if isinstance(exc, KeyboardInterrupt):
                raise
            self._failed(exc)
        finally:
            self.native_spent = native.spent

    def _failed(self, exc: BaseException, call: str = "") -> None:
        """The controller (its ``call``: "" for act, "'s reset") raised: the fault ``controller_exception``, now."""
        self.error = _error(exc)
        self.env.stop(Fault("controller_exception", self.env.time, [],
                            f"the controller{call} raised {type(exc).__name__}: {exc}"))

    def _call(self, name: str, method, *args):
        """``method(*args)``, a call of the controller's: while it runs, the controller has control."""
        clock = time.perf_counter
        with self.lock:
            self.calling, self.since, self.last_call = name, clock(), name
        try:
            return method(*args)
        finally:
            with self.lock:
                self.calling = None
                self.spent_controller += clock() - self.since
                abandoned = self.abandoned
            if abandoned:  # the watch gave up on this call and reported the run: nothing more of it
                raise RunTimeout

    def _timeout(self, call: str | None = None, stuck: bool = False) -> Fault:
        what = f"the run took longer than its time limit of {self.limit:g} s of wall time (time_limit)"
        if call is not None:
            what += f": the controller's {call} had not returned"
        if stuck and call is not None:
            what += (f", nor ended {TIMEOUT_GRACE:g} s after RunTimeout was raised in it (stuck in compiled code: a "
                     "sleep, a C extension); it was left running in a daemon thread")
        elif stuck:
            what += (f": the run's thread had not ended {TIMEOUT_GRACE:g} s later, outside the controller's reset "
                     "and act (in the code a step calls: its diagnostics, say); it was left running in a daemon thread")
        return Fault("timeout", self.env.time, [], what)

    def _watch(self, thread: threading.Thread) -> None:
        """Wait for the run's thread until the time limit; then raise RunTimeout in the controller's call that is
        running, and after :data:`TIMEOUT_GRACE` s more give it up and stop the run here."""
        clock = time.perf_counter
        self.built.wait()  # building the model is the harness's own, and ends: not counted, never cut short
        if self.deadline is None:  # building it failed: the thread ends with the harness's exception
            thread.join()
            return
        # (the deadline moves on while the native loop compiles)
        while thread.is_alive() and (clock() < self.deadline or self.preparing):
            thread.join(max(0.0, min(0.05, self.deadline - clock())))
        if not thread.is_alive():
            return
        give_up = self.deadline + TIMEOUT_GRACE
        sent = False
        while thread.is_alive():
            if self.native_loop is not None:  # the compiled loop stops itself before its next control step
                self.native_loop.request_stop()
            with self.lock:
                if self.calling is not None and not sent:  # only while the controller has control
                    _raise_in(thread, RunTimeout)
                    sent = True
                    # a moment for it to take, also when this thread got the GIL back only now (from a call of
                    # compiled code that held it): a call that ends at once is not reported as stuck
                    give_up = max(give_up, clock() + 0.2)
                if clock() >= give_up:
                    self.abandoned = True
                    call, since = self.calling, self.since
                    # again: a controller that swallowed the first gets another; a thread stuck outside the
                    # controller (the harness's compiled code) ends at its next step of Python
                    _raise_in(thread, RunTimeout)
                    break
            thread.join(0.01)
        else:
            return
        now = clock()
        if call is not None:
            self.spent_controller += now - since
        if self._loop_start is not None:
            self.wall = now - self._loop_start
        self.env.stop(self._timeout(call, stuck=True))


def _raise_in(thread: threading.Thread, exc_type: type) -> None:
    """Raise ``exc_type`` in ``thread`` at its next step of Python bytecode (CPython's PyThreadState_SetAsyncExc)."""
    import ctypes

    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread.ident), ctypes.py_object(exc_type))


def run(scenario: Scenario, controller=None, *, params: VesselParameters | None = None) -> tuple[Trajectory, object]:
    """Run a scenario to its end; return the sampled trajectory and the (finished) simulation."""
    result = execute(scenario, controller, params=params)
    return result.trajectory, result.simulation
