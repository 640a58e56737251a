"""The native closed loop: for a controller that declares a compiled step, a control period is one compiled call.

The runner (:mod:`harness.loop.runner`) takes this loop instead of the Python one when :func:`plan` finds the run
can: the controller, or every vessel's when it is made per vessel, offers a :class:`controllers.base.NativeStep`
(and asks for tau, not the actuators' commands); the fleet is on ideal motors, or on thrusters in still water or a
constant current (and waves), with the native callbacks and perfect sensors and links; no requirement reads a
reported signal, and the
information-structure check does not wrap the controller (it replays the Python act). A declared open loop is
checked here too, on the compiled step itself (:meth:`NativeLoop._check_open_loop`). Otherwise the Python loop
runs, and :func:`plan` says why (``timing.json`` ``loop``).

What runs compiled (:func:`harness.loop.native_kernel.periods`): the physics (``mj_step`` through MuJoCo's C API),
the observations with the links (:func:`harness.loop.observe.observe_edges`), each vessel's controller on its own
observation, the judge's per-step measures (:func:`harness.judge.measures.judge_step`) and the requirement signals
(:class:`harness.judge.signals.SignalLog`'s arrays). These are the functions the Python loop calls, in the same
order and on the same values, so both loops give bit-identical trajectories, signals and verdicts
(``tests/test_native_loop.py`` checks every bundled scenario the native loop takes). Python sees each recorded step
(the recorder, the progress line, Ctrl-C and the time limit are checked there), every contact (the judge counts
contact events), the faults and the end.

Not covered, so the Python loop runs: thrusters in a Gauss-Markov current (its velocity is evaluated in Python for
the allocation), imperfect sensors or links, the numpy hydrodynamics, reported signals, the information-structure
check. Those found only once the controller
is made (its ``native()`` returns None, the vessels' kernels differ, the loop cannot be written to the cache folder,
the native callbacks failed their check) fall back to the Python loop too (:class:`NativeUnavailable`). A compiled
step that raises is the controller's failure (``controller_exception``), as in the Python loop.

Compiled code has no memory isolation: each vessel's kernel is handed copies of its own rows and edge rows, but its
state is a row of the stacked state, which it could read past. The information-structure verdict therefore runs the
Python loop. A MuJoCo error raised
inside the compiled call (``mju_error``: out of arena memory under a pile of contacts) cannot be turned into the
fault ``mujoco_error`` there, and ends the process; the Python loop reports it.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
import threading
import time

import numpy as np

from harness.loop.env import Fault, Step, notify
from harness.truth.geometry import DIRECT_BELOW

#: The most control steps one compiled call runs before it returns (Ctrl-C is checked then).
BLOCK = 200
#: A large fleet's first buffers hold this many times the vessels, or the pairs within the danger radius at t = 0,
#: whichever is more; a step that finds more returns for room (``ROOM``) and resumes.
FIRST_ROOM = 4



def plan(scenario, made, env, *, actor, logs_reports: bool) -> tuple[list | None, str]:
    """(the controllers, "native") when the native loop can run this run, else (None, why not): the per-vessel
    controllers of a :class:`harness.loop.controller.PerVessel`, or [the fleet controller]. ``actor`` is what the
    runner calls: the controller, or a conformance check around it."""
    from harness.loop.conformance import OpenLoopCheck
    from harness.loop.controller import PerVessel, output_width

    ctrl = None if made is None else made.controller
    fleet = scenario.fleet
    if ctrl is None:
        return None, "the controller was handed over as an object, not made from the scenario"
    vessels = ctrl.controllers if isinstance(ctrl, PerVessel) else [ctrl]
    if not all(callable(getattr(c, "native", None)) for c in vessels):
        return None, "the controller declares no compiled step (native())"
    if output_width(ctrl) != 3:
        return None, "the controller commands the actuators"
    if actor is not ctrl and not (isinstance(actor, OpenLoopCheck) and actor.controller is ctrl):
        return None, "a conformance check wraps the controller (the information structure)"
    if getattr(fleet, "actuators", "tau") == "thrusters" and scenario.current.kind not in ("none", "constant"):
        return None, (f"a {scenario.current.kind} current on thrusters (the allocation's current is evaluated in "
                      "Python)")
    if scenario.physics.hydrodynamics != "native":
        return None, "physics.hydrodynamics is not native"
    from harness.loop.neighbours import Channel

    if Channel.needed(scenario.sensors, scenario.links):
        return None, "imperfect sensors or links ([sensors], [links])"
    if logs_reports:
        return None, "a requirement reads a reported signal"
    return list(vessels), "native"


_LIB = None
_PERIODS: dict = {}

#: The harness's modules the compiled loop calls into: their source is part of the generated loop's fingerprint.
_CALLED = ("harness.judge.measures", "harness.loop.observe", "harness.truth.allocation", "harness.truth.cells",
           "harness.truth.state", "harness.truth.thrusters_compiled")


class NativeUnavailable(RuntimeError):
    """The native loop cannot run this run after all (found once the controller is made): the Python loop runs,
    and ``timing.json`` says why."""


def _fingerprint(kernel, module) -> str:
    """What the generated loop's cached code depends on, besides the template: numba caches a function by its own
    file alone, not by the functions it calls. The numba version; the kernel's module's file (its path, so that two
    plugins of the same module name do not share a loop, and its text); the text of every other module whose numba
    functions that module holds (what the kernel may call); and the text of the harness's modules the loop calls."""
    import hashlib
    import importlib
    import inspect

    import numba

    parts = [numba.__version__, getattr(module, "__file__", "") or ""]
    files = set()
    for value in list(vars(module).values()) + [kernel]:
        py = getattr(value, "py_func", None)
        if py is not None:
            source = inspect.getsourcefile(py)
            if source:
                files.add(source)
    files.update(importlib.import_module(name).__file__ for name in _CALLED)
    for path in sorted(files):
        try:
            parts.append(path + "\n" + open(path, encoding="utf-8").read())
        except OSError:
            parts.append(path)
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def periods_for(kernel):
    """The compiled loop (:func:`harness.loop.native_kernel.periods`) calling ``kernel``: a copy of that template's
    source with its kernel line importing ``kernel``, written once to the user's cache folder
    (``$XDG_CACHE_HOME/cybership-harness/native``, else ``~/.cache/...``) and imported from there, so that numba
    caches it beside it (the first run of a kernel compiles it: some seconds)."""
    from harness.loop import native_kernel

    found = _PERIODS.get(kernel)
    if found is not None:
        return found
    import hashlib
    import importlib.util
    from pathlib import Path

    py = getattr(kernel, "py_func", None)
    if py is None:
        raise NativeUnavailable(f"the compiled step {kernel!r} is not a numba @njit function")
    module, name = py.__module__, py.__name__
    loaded_module = sys.modules.get(module)
    if loaded_module is None or getattr(loaded_module, name, None) is not kernel or module == "__main__":
        raise NativeUnavailable(f"the compiled step {module}.{name} cannot be imported by that name (a module-level "
                                "@njit function of an importable module is needed)")
    source = Path(native_kernel.__file__).read_text()
    line = next(x for x in source.splitlines() if x.endswith("# KERNEL"))
    source = source.replace(line, f"from {module} import {name} as kernel  # KERNEL\n"
                                  f"# fingerprint {_fingerprint(kernel, loaded_module)}", 1)
    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    folder = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "cybership-harness" / "native"
    path = folder / f"periods_{digest}.py"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_text() != source:  # written once: numba's cache is stamped with its mtime
            tmp = path.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
            tmp.write_text(source)
            os.replace(tmp, path)
    except OSError as exc:
        raise NativeUnavailable(f"the native loop cannot be written to {folder}: {exc}") from None
    name = f"harness_native_periods_{digest}"
    spec = importlib.util.spec_from_file_location(name, path)
    loaded = importlib.util.module_from_spec(spec)
    sys.modules[name] = loaded  # numba's cache finds the module of a cached function by its name
    spec.loader.exec_module(loaded)
    _PERIODS[kernel] = loaded.periods
    return loaded.periods


def _mujoco_functions():
    """(mj_step, mj_forward) of the MuJoCo library the bindings loaded, as ctypes function pointers."""
    global _LIB
    if _LIB is None:
        import mujoco

        folder = os.path.dirname(mujoco.__file__)
        paths = sorted(glob.glob(os.path.join(folder, "libmujoco.so*"))
                       + glob.glob(os.path.join(folder, "libmujoco*.dylib")) + glob.glob(os.path.join(folder, "mujoco.dll")))
        if not paths:
            raise RuntimeError(f"no MuJoCo library in {folder}")
        lib = ctypes.CDLL(paths[0])
        functions = []
        for name in ("mj_step", "mj_forward"):
            f = getattr(lib, name)
            f.argtypes, f.restype = [ctypes.c_void_p, ctypes.c_void_p], None
            functions.append(f)
        _LIB = tuple(functions)
    return _LIB


class NativeLoop:
    """One run's native loop, over a :class:`harness.loop.env.FleetEnv` reset, the controllers reset, and the
    runner's monitor and signal log (see the module docstring). ``others`` are the observers Python feeds at the
    recorded steps (the recorder's feed, the progress line)."""

    def __init__(self, env, controllers: list, monitor, log, others: list, *, fleet: bool = False, open_check=None):
        from harness.loop import native_kernel as nk

        self.nk = nk
        self.env, self.log, self.others = env, log, others
        self.fleet, self.open_check = fleet, open_check
        sim = env.simulation
        n, s = env.n, env.n_control + 1
        steps = [c.native() for c in controllers]
        if any(x is None for x in steps):
            raise NativeUnavailable("the controller's native() returned None (no compiled step for this run)")
        kernels = {x.kernel for x in steps}
        if len(kernels) != 1:
            raise NativeUnavailable("the vessels' controllers have different compiled steps")
        if not fleet and any(np.ndim(a) == 0 or np.shape(a)[0] != 1 for x in steps for a in x.args):
            raise NativeUnavailable("a compiled step's args must each have a leading axis of length 1 (its vessel's "
                                    "row)")
        self.kernel = kernels.pop()
        self.periods = periods_for(self.kernel)
        self.steps = steps
        if fleet:  # a fleet controller's own arrays, as they are
            self.args = tuple(steps[0].args)
            self._rows = [self.args]
        else:  # the vessels' rows stacked, and each vessel's rows (views)
            self.args = tuple(np.ascontiguousarray(np.concatenate([x.args[a] for x in steps])) for a in
                              range(len(steps[0].args)))
            self._rows = [tuple(a[i:i + 1] for a in self.args) for i in range(n)]
        self.check_at = np.zeros(s, dtype=np.bool_)
        if open_check is not None:
            self.check_at[sorted(open_check.sampled)] = True
        self.checked = -1  # the step the open-loop check has just checked
        self.pending = None  # (k, probe, observations): a checked step, compared once its decide has run
        self.raw_tau = np.zeros((n, 3))  # the tau the controller returned at a checked step
        self.stop_flag = np.zeros(1, dtype=np.int64)  # set by request_stop (the time limit), read every period
        self.own_eta, self.own_nu = np.zeros((1, 3)), np.zeros((1, 3))
        fast = {x.diagnostics for x in steps}
        self.diagnostics = fast.pop() if len(fast) == 1 else None  # the fleet's diagnostics from the stack
        if self.diagnostics is not None:
            from harness.loop.diagnostics import checked

            for observer in others:  # the recorder's feed reads them from here
                if hasattr(observer, "source"):
                    observer.source = lambda n: checked(self.diagnostics(self.args), n)
        self.step_fn, self.forward_fn = _mujoco_functions()
        if sim._native is None:
            raise NativeUnavailable("the native hydrodynamics callback did not pass its check (the numpy one runs)")
        self.thr = sim.thrusters is not None
        if self.thr:
            if sim._thr_views is None:
                raise NativeUnavailable("the thrusters are not in vessel order")
            self.ctrl, act = sim._thr_views
            al = env._allocator
            vc = np.zeros(2) if sim.current is None else np.asarray(sim.current.velocity(0.0), dtype=float)
            self.thr_args = (act, al._p, al._peaks, al.B, al.H, al._Hinv, al._pinv, vc, np.empty((n, 5)),
                             np.empty(n), np.empty((n, 5)), np.empty((n, 3)), np.empty((n, 5)), np.empty((n, 5)),
                             np.empty(n), np.empty(n, dtype=np.bool_), np.empty((n, 5)), np.empty((n, 5)),
                             np.empty((n, 2)), np.empty(n), env._allocation_error)
            self.wls = al.method == "wls"
        else:
            self.wls = False
            e5, e3, e1 = np.zeros((0, 5)), np.zeros((0, 3)), np.zeros(0)
            self.thr_args = (np.zeros((n, 5)), np.zeros(15), np.zeros(2), np.zeros((3, 5)), np.zeros((5, 5)),
                             np.zeros((5, 5)), np.zeros((5, 3)), np.zeros(2), e5, e1, e5, e3, e5, e5, e1,
                             np.zeros(0, dtype=np.bool_), e5, e5, np.zeros((0, 2)), e1, np.zeros((0, 0)))
            if sim.index.actuator is None:
                self.ctrl = sim.hydrodynamics.tau  # the callback applies it (physics.actuation = "callback")
            elif sim._ctrl_in_order:
                self.ctrl = sim._ctrl
            else:
                raise NativeUnavailable("the motors are not in vessel order")
        tt = env._targets
        self.targets = np.zeros((s, 9))
        if tt is not None:
            self.targets[:, 0:2], self.targets[:, 2:4], self.targets[:, 4] = tt.q, tt.dq, tt.dpsi
            self.targets[:, 5:7], self.targets[:, 7], self.targets[:, 8] = tt.ddq, tt.ddpsi, tt.psi
        self.recorded = np.zeros(s, dtype=np.bool_)
        self.recorded[env._record_steps] = True
        g = env._info._g
        self.g = g
        obs = env._obs
        u = len(obs.edge_i) // 2
        if n < DIRECT_BELOW:  # every pair may be within the danger radius
            self.h_pairs = np.zeros((0, 2), np.int64)
            self._edge_buffers(2 * (len(g) + n * (n - 1) // 2))
        else:  # room for the pairs within it (grown when a step needs more: ROOM)
            self.h_pairs = np.empty((int(FIRST_ROOM * max(n, u)), 2), np.int64)
            self._edge_buffers(2 * (len(g) + len(self.h_pairs)))
        self.v_ej, self.v_eta, self.v_nu = np.empty(n, np.int64), np.empty((n, 3)), np.empty((n, 3))
        self.v_g, self.v_h, self.rows0 = np.empty(n, np.bool_), np.empty(n, np.bool_), np.zeros(n, np.int64)
        self.eta, self.nu = np.ascontiguousarray(env._eta, dtype=float).copy(), np.ascontiguousarray(env._nu).copy()
        self.tau = np.zeros((n, 3))
        limits = env.scenario.fleet.thrust_limits
        self.limits = np.zeros(3) if limits is None else np.asarray(limits, dtype=float)
        self.counters = np.zeros(9, dtype=np.int64)
        self.bad = np.empty(n, dtype=np.int64)
        m = 2 * u
        self.ei[:m], self.ej[:m], self.e_eta[:m], self.e_nu[:m] = obs.edge_i, obs.edge_j, obs.edge_eta, obs.edge_nu
        self.in_g[:m], self.in_h[:m] = obs.edge_in_g, obs.edge_in_h
        self.counters[nk.C_EDGES] = u
        self.q0 = log.q0 if log.q0 is not None else np.zeros((s, 2))
        mon = monitor
        self.judge = (mon.state, mon.n < DIRECT_BELOW, -1.0 if mon.r0 is None else float(mon.r0),
                      -1.0 if mon.R is None else float(mon.R), float(mon.L), float(mon.settle_time),
                      float(mon._window_length), mon.first_entry, mon.max_dist_settled, mon.envelopes,
                      mon.worst_time, mon.envelope_time, mon.window_steps)
        self.k, self.phase = 0, nk.DECIDE
        self.points = env._points
        self.spent = 0.0  # s in the compiled calls

    def _call(self, stop_at: int):
        env, sim = self.env, self.env.simulation
        c0 = time.perf_counter()
        out = self.periods(
            self.k, self.phase, stop_at, env.n_control, env.substeps, self.recorded, self.step_fn, self.forward_fn,
            sim.model._address, sim.data._address, sim.data.qpos, sim.data.qvel, self.ctrl, sim._qidx, sim._dof,
            sim._warning_counts, sim.hydrodynamics.contact_count, self.targets, env._targets is not None, self.g,
            -1.0 if env._info.danger_radius is None else float(env._info.danger_radius), self.ei, self.ej,
            self.e_eta, self.e_nu, self.in_g, self.in_h, self.order, self.v_ej, self.v_eta, self.v_nu, self.v_g,
            self.v_h, self.rows0, self.eta, self.nu, self.tau, self.limits,
            env.scenario.fleet.thrust_limits is not None,
            self.counters, self.bad, self.args, self.log.t, self.log.eta, self.log.nu, self.log.tau,
            self.q0, *self.judge, float(env.control_period), self.thr, self.wls, self.thr_args, self.fleet,
            self.check_at, self.checked, self.raw_tau, self.stop_flag, self.own_eta, self.own_nu, self.h_pairs)
        self.spent += time.perf_counter() - c0
        return out

    def _edge_buffers(self, size: int) -> None:
        """The observation's edge rows, ``size`` of them (the compiled loop writes them at every step)."""
        self.ei, self.ej = np.empty(size, np.int64), np.empty(size, np.int64)
        self.e_eta, self.e_nu = np.empty((size, 3)), np.empty((size, 3))
        self.in_g, self.in_h = np.empty(size, np.bool_), np.empty(size, np.bool_)
        self.order = np.empty(size, np.int64)

    def _grow(self) -> None:
        """Room for the pairs within the danger radius the compiled loop found (``ROOM``), twice over."""
        pairs = int(self.counters[self.nk.C_PAIRS])
        self.h_pairs = np.empty((max(2 * pairs, len(self.h_pairs)), 2), np.int64)
        self._edge_buffers(2 * (len(self.g) + len(self.h_pairs)))

    def load(self) -> None:
        """Hand each controller its rows of the stacked state (its W_hat, its diagnostics)."""
        for x, rows in zip(self.steps, self._rows):
            x.load(rows)

    def prepare(self) -> None:
        """Compile the loop (or load it from numba's cache) with a call that stops at once."""
        self.stop_flag[0] = 1
        self._call(self.k)
        self.stop_flag[0] = 0
        self.spent = 0.0

    def request_stop(self) -> None:
        """Stop before the next control step's decide (the time limit's watch calls it, from its own thread)."""
        self.stop_flag[0] = 1

    def run(self, interrupted, timed_out) -> None:
        """Run to the end or a fault. ``interrupted()`` (checked whenever the compiled call returns: at least every
        :data:`BLOCK` control steps) gives the Fault of a Ctrl-C, or None; ``timed_out()`` the fault of the time limit,
        once :meth:`request_stop` has stopped the loop before a step."""
        nk, env, sim = self.nk, self.env, self.env.simulation
        h = env.control_period
        from harness.truth import hydrodynamics

        with hydrodynamics.installed(sim._native):
            while not env.done:
                try:
                    k, phase, why = self._call(min(env.n_control, self.k + BLOCK))
                except BaseException:  # the compiled step raised: the run stops at the step it was deciding
                    env._k = int(self.counters[nk.C_STEP])
                    self.log.steps = int(self.counters[nk.C_LOGGED])
                    raise
                self.k, self.phase = k, phase
                env._k = k
                self.log.steps = int(self.counters[nk.C_LOGGED])
                if self.pending is not None and (why == nk.TAU_NOT_FINITE or (k, phase) != (self.pending[0], nk.DECIDE)):
                    self._compare_open_loop()  # the checked step's decide has run
                if why == nk.STOPPED:
                    env.stop(timed_out())
                    break
                if why == nk.ROOM:  # more pairs within the danger radius than the buffers hold: the step resumes
                    self._grow()
                    continue
                if why == nk.CONTACTS:
                    rows = sim.take_contacts()
                    if phase == nk.AFTER_PHYSICS:  # as FleetEnv.step filters them (a reset by MuJoCo)
                        t_next = (k + 1) * h
                        if len(rows) and rows[:, 0].min() < t_next - h - 1e-9:
                            rows = rows[rows[:, 0] >= t_next - h - 1e-9]
                    env._contacts(rows)
                elif why == nk.CHECK:
                    self._check_open_loop(k)
                    self.checked = k
                elif why == nk.PRE_FORWARD:  # the final step's points are the last stage's, as FleetEnv has them
                    self.points = self._contact_points()
                elif why in (nk.RECORD, nk.FINAL):
                    if why == nk.RECORD or k == 0:  # where the last evaluation found contacts (FleetEnv's points)
                        self.points = self._contact_points()
                    self._recorded_step(k, why == nk.FINAL)
                    if why == nk.FINAL:
                        env.done = True
                        break
                elif why == nk.TAU_NOT_FINITE:
                    bad = np.flatnonzero(~np.all(np.isfinite(self.tau), axis=1))
                    env.stop(Fault("non_finite_tau", k * h, (bad + 1).tolist(), "the controller returned NaN or inf"))
                elif why == nk.WARNED:
                    env.stop(Fault("mujoco_warning", (k + 1) * h, [], "MuJoCo warned: " + ", ".join(sim.warnings())))
                elif why == nk.STATE_NOT_FINITE:
                    bad = self.bad[:self.counters[nk.C_BAD]]
                    env.stop(Fault("non_finite_state", k * h, (bad + 1).tolist(), "the state became NaN or inf"))
                if not env.done and why in (nk.RECORD, nk.BLOCK):
                    fault = interrupted()
                    if fault is not None:
                        env.stop(fault)
        env._saturated = int(self.counters[nk.C_SATURATED])
        if self.thr:
            env._allocation_saturated = int(self.counters[nk.C_ALLOC_SATURATED])
            env._allocation_unconverged = int(self.counters[nk.C_UNCONVERGED])
            env._allocated = int(self.counters[nk.C_ALLOCATED])
        self.load()

    def _check_open_loop(self, k: int) -> None:
        """Before the decide of step k, which the open-loop check checks: a probe of the compiled step on a copy of
        its state as it stands, and the observation. Once the decide has run, :meth:`_compare_open_loop` compares
        the tau the controller returned there with the probe's for the observation with every vessel's state
        changed (:meth:`harness.loop.conformance.OpenLoopCheck.check_step`)."""
        env = self.env
        target = env._targets.state(k) if env._targets is not None else None
        obs = env._info.observe(k * env.control_period, self.eta, self.nu, target)
        self.pending = (k, _KernelProbe(self), obs)

    def _compare_open_loop(self) -> None:
        k, probe, obs = self.pending
        self.pending = None
        self.open_check.check_step(k, probe, obs, self.raw_tau.copy())

    def _contact_points(self) -> np.ndarray:
        sim = self.env.simulation
        return sim.contact_points() if sim.hull_contacts() else self.env._points[:0]

    def _recorded_step(self, k: int, final: bool) -> None:
        """A recorded step, after its decide: its trajectory row, and the observers Python feeds."""
        env = self.env
        if self.diagnostics is None:
            self.load()  # the controllers' diagnostics of this step, through their own
        t = k * env.control_period
        target = env._targets.state(k) if env._targets is not None else None
        eta, nu, tau = self.eta.copy(), self.nu.copy(), self.tau.copy()
        tr, row = env._traj, env._row
        tr.t[row], tr.eta[row], tr.nu[row], tr.tau[row] = t, eta, nu, tau
        if tr.q0 is not None:
            tr.q0[row] = target.q0
        actual = thrust = requested = None
        if self.thr:
            a = self.thr_args
            actual, thrust, requested = a[8].copy(), a[10].copy(), a[11].copy()
            tr.command[row], tr.actuator[row], tr.thrust[row], tr.tau_requested[row] = a[12], actual, thrust, requested
        env._row += 1
        notify(self.others, Step(k, t, eta, nu, tau, target, self.points, True, final, actual, thrust, requested),
               env.timing)


class _KernelProbe:
    """A compiled step as a controller (``act(observations) -> tau``) on its own copy of the state: what the
    open-loop check probes in the native loop. Each vessel's kernel gets its own rows of the observation
    (:meth:`controllers.base.Observations.vessels`), as the compiled loop unpacks them."""

    def __init__(self, loop: NativeLoop):
        self.kernel, self.fleet, self.targets = loop.kernel, loop.fleet, loop.targets
        self.h = loop.env.control_period
        self.args = tuple(np.array(a, copy=True) for a in loop.args)

    def act(self, obs) -> np.ndarray:
        n = obs.n
        tau = np.zeros((n, 3))
        tgt = self.targets[int(round(obs.t / self.h))]  # the target row of the step (observations at t = k h)
        if self.fleet:
            self.kernel(-1, obs.t, np.ascontiguousarray(obs.eta), np.ascontiguousarray(obs.nu), tgt, obs.edge_i,
                        obs.edge_j, obs.edge_eta, obs.edge_nu, obs.edge_in_g, obs.edge_in_h, self.args, tau)
            return tau
        for i, own in enumerate(obs.vessels()):
            self.kernel(i, obs.t, own.eta[None, :], own.nu[None, :], tgt, np.zeros(len(own.edge_j), dtype=np.int64),
                        own.edge_j, own.edge_eta, own.edge_nu, own.edge_in_g, own.edge_in_h, self.args, tau[i:i + 1])
        return tau
