"""The native closed loop (harness.loop.native) against the Python loop: bit-identical trajectories, requirement
signals, verdicts, metrics and recorded samples on every bundled closed-loop scenario it takes, and on a plugin's
own compiled step; the same faults; and the runs it must leave to the Python loop, with the reason."""

from __future__ import annotations

import math
import re
import sys
import textwrap
import tomllib

import numpy as np
import pytest

from harness.loop.runner import execute
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import load, parse

#: The bundled closed-loop scenarios the native loop must take (a change that sends one back to the Python loop
#: fails here), and why the others run in Python.
NATIVE = {"circle_2014_fleet", "falsify_narrow_region", "line_2014_fleet", "paper_2014", "paper_2014_saturated",
          "paper_2014_slow_saturated", "stationary_2014_fleet", "falsify_stretched_link", "falsify_thrusters_current",
          "paper_2014_thrusters", "slow_thrusters_current", "slow_thrusters_waves", "turning", "zigzag_gauss_markov",
          "lattice"}
PYTHON: dict = {}


class Samples:
    """A recorder that keeps what it is given."""

    def __init__(self):
        self.rows = []

    def start(self, scenario, g_edges):
        pass

    def finish(self, verdicts, t_end, robustness=None):
        pass

    def sample(self, t, eta, nu, tau, q0, margins, diagnostics, contacts, *, actuators=None):
        self.rows.append((t, eta.copy(), nu.copy(), tau.copy(), None if q0 is None else q0.copy(), dict(margins),
                          {k: np.array(v, copy=True) for k, v in diagnostics.items()}, contacts.copy()))


def _equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


def _same_run(a, b) -> None:
    """Every result of two runs, bit for bit (the timing aside)."""
    ta, tb = a.trajectory.arrays(), b.trajectory.arrays()
    assert ta.keys() == tb.keys()
    for key in ta:
        assert np.array_equal(ta[key], tb[key], equal_nan=True), key
    for field in ("t", "eta", "nu", "tau", "q0"):
        assert _equal(getattr(a.signals, field), getattr(b.signals, field)), field
    assert _equal({k: v.as_dict() for k, v in a.verdicts.items()}, {k: v.as_dict() for k, v in b.verdicts.items()})
    assert a.metrics == b.metrics and a.not_judged == b.not_judged and a.status == b.status
    assert (a.fault is None) == (b.fault is None)
    if a.fault is not None:
        assert a.fault.as_dict() == b.fault.as_dict()


def _closed_loop():
    out = []
    for name, path in sorted(bundled_scenarios().items()):
        out.append(name)
    return out


@pytest.mark.parametrize("name", _closed_loop())
def test_every_bundled_scenario_runs_the_same_in_both_loops_or_says_why_it_runs_in_python(name):
    assert name in NATIVE or name in PYTHON, f"{name}: a new bundled scenario; say which loop it must take"
    scenario = load(bundled_scenarios()[name])
    recorded = Samples()
    b = execute(scenario, recorder=recorded)  # loop = auto
    if name in PYTHON:
        assert b.timing["loop"] == "python" and PYTHON[name] in b.timing["python_loop_because"]
        return
    assert b.timing["loop"] == "native", b.timing.get("python_loop_because")
    reference = Samples()
    a = execute(scenario, recorder=reference, loop="python")
    assert a.timing["loop"] == "python"
    _same_run(a, b)
    assert a.controller == b.controller  # a declared open loop: the same checks, the same finding, in both loops
    assert len(reference.rows) == len(recorded.rows) == len(a.trajectory.t)
    assert _equal(reference.rows, recorded.rows)  # margins, the controller's diagnostics and contact points too


def test_a_large_fleet_with_more_danger_pairs_than_the_loops_buffers_runs_the_same_in_both_loops(monkeypatch):
    """A fleet of DIRECT_BELOW vessels or more takes its pairs within the danger radius from the cell list, in both
    loops. Here 36 vessels 4 m apart with r = 9 m: some 250 pairs within r. The native loop's first buffers are made
    too small for them, so it returns for room and resumes; the two loops stay bit-identical."""
    from harness.loop import native
    from harness.truth.geometry import DIRECT_BELOW, pairs_within

    grown = []
    grow = native.NativeLoop._grow
    monkeypatch.setattr(native, "FIRST_ROOM", 0.5)
    monkeypatch.setattr(native.NativeLoop, "_grow", lambda self: (grown.append(1), grow(self)))

    doc = tomllib.loads(bundled_scenarios()["lattice"].read_text())
    doc["fleet"].update(lattice={"count": 36, "spacing": 4.0}, danger_radius=9.0, communication_radius=10.0)
    doc["duration"] = 2.0
    doc["verdicts"]["settle_time"] = 1.0
    scenario = parse(doc)
    assert scenario.fleet.n >= DIRECT_BELOW and len(pairs_within(scenario.fleet.initial_eta[:, :2], 9.0)) > 4 * 36
    a, b = execute(scenario, loop="python"), execute(scenario)
    assert (a.timing["loop"], b.timing["loop"]) == ("python", "native")
    assert a.fault is None and not a.metrics["mujoco_warnings"] and "no_collision" in a.verdicts
    assert grown
    _same_run(a, b)


def test_the_loop_of_the_saturated_scenario_meets_contacts_and_stays_identical():
    """The saturated scenario's vessels touch (chaotic under contact: a last-bit difference ends 2 m away), so the
    parametrised test above checks contacts; this says that they happen."""
    result = execute(load(bundled_scenarios()["paper_2014_saturated"]))
    assert result.timing["loop"] == "native"
    assert result.verdicts["no_collision"].detail["contact_events"] > 0


PLUGIN = '''
import math
import numpy as np
from numba import njit
from controllers.base import NativeStep


@njit(cache=True, nogil=True)
def kernel(i, t, eta, nu, tgt, edge_i, edge_j, edge_eta, edge_nu, in_g, in_h, args, tau):
    gains, stop_at, steps = args
    kp, kd = gains[i, 0], gains[i, 1]
    c, s = math.cos(eta[0, 2]), math.sin(eta[0, 2])
    ex, ey = tgt[0] - eta[0, 0], tgt[1] - eta[0, 1]
    push = 0.0
    for r in range(edge_j.shape[0]):  # away from each neighbour it knows of
        dx, dy = eta[0, 0] - edge_eta[r, 0], eta[0, 1] - edge_eta[r, 1]
        push += 1.0 / (0.1 + dx * dx + dy * dy)
    fx, fy = kp * ex + push, kp * ey
    tau[0, 0] = c * fx + s * fy - kd * nu[0, 0]
    tau[0, 1] = -s * fx + c * fy - kd * nu[0, 1]
    tau[0, 2] = -kd * nu[0, 2] + 0.1 * math.sin(tgt[8] - eta[0, 2])
    steps[i, 0] += 1.0
    if t >= stop_at[i, 0]:
        tau[0, 0] = np.nan


class Law:
    def __init__(self, kp, kd, nan_from):
        self.gains = np.array([[kp, kd]])
        self.stop_at = np.array([[nan_from]])
        self.steps = np.zeros((1, 1))

    def reset(self, n_vessels, control_period):
        self.steps[:] = 0.0

    def act(self, obs):
        tau = np.empty((1, 3))
        tgt = np.array([*obs.target.q0, *obs.target.dq0, obs.target.dpsi_d, *obs.target.ddq0, obs.target.ddpsi_d,
                        obs.target.psi_d])
        kernel(0, obs.t, obs.eta[None], obs.nu[None], tgt, np.zeros(len(obs.edge_j), dtype=np.int64), obs.edge_j,
               obs.edge_eta, obs.edge_nu, obs.edge_in_g, obs.edge_in_h, (self.gains, self.stop_at, self.steps), tau)
        return tau[0]

    def native(self):
        return NativeStep(kernel, (self.gains.copy(), self.stop_at.copy(), self.steps.copy()), self.load)

    def load(self, rows):
        self.steps[:] = rows[2]


def make(context, kp: float = 2.0, kd: float = 8.0, nan_from: float = 1e9):
    return Law(kp, kd, nan_from)


make.per_vessel = True
'''


def _module(tmp_path) -> str:
    """A module name of the test's own (a python factory's folder is appended to sys.path: names must not repeat)."""
    return "native_law_" + re.sub(r"\W", "_", tmp_path.name)


def _plugin_scenario(tmp_path, monkeypatch, params="kp = 2.0", edit=None):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))  # where the plugin's loop is generated
    (tmp_path / f"{_module(tmp_path)}.py").write_text(PLUGIN if edit is None else edit(PLUGIN))
    (tmp_path / "s.toml").write_text(textwrap.dedent(f'''\
        extends = "paper_2014"
        duration = 20.0
        [controller]
        kind = "python"
        factory = "{_module(tmp_path)}:make"
        [controller.params]
        {params}
        '''))
    return load(tmp_path / "s.toml")


def test_a_plugins_compiled_step_runs_natively_and_the_same_as_its_python_act(tmp_path, monkeypatch):
    scenario = _plugin_scenario(tmp_path, monkeypatch)
    b = execute(scenario)
    assert b.timing["loop"] == "native", b.timing.get("python_loop_because")
    assert list((tmp_path / "cache" / "cybership-harness" / "native").glob("periods_*.py"))  # its own loop
    a = execute(scenario, loop="python")
    _same_run(a, b)
    assert b.controller["interface"] == "per_vessel"
    assert sys.modules[_module(tmp_path)] is not None


def test_a_compiled_step_that_returns_nan_stops_both_loops_at_the_same_step(tmp_path, monkeypatch):
    scenario = _plugin_scenario(tmp_path, monkeypatch, "nan_from = 2.5")
    b = execute(scenario)
    a = execute(scenario, loop="python")
    assert b.timing["loop"] == "native" and a.timing["loop"] == "python"
    assert b.fault is not None and b.fault.kind == "non_finite_tau" and b.fault.time == pytest.approx(2.5)
    assert b.fault.vessels == list(range(1, scenario.fleet.n + 1))
    _same_run(a, b)
    assert not b.verdicts["bounded"].passed and b.status == "failed"


def test_a_run_that_blows_up_the_physics_gets_the_same_mujoco_fault_and_files_in_both_loops(tmp_path):
    """k1 = 3 blows the paper's fleet up within a second: MuJoCo warns and resets the state (contacts after the reset
    are not judged). In processes of their own: the test session fails any test whose simulation warned."""
    import json
    import os
    import subprocess

    runs = {}
    for loop in ("python", "auto"):
        out = tmp_path / loop
        proc = subprocess.run([sys.executable, "-m", "harness.cli", "run", "paper_2014", "--param", "k1=3",
                               "--duration", "2", "--out", str(out), "--no-recording", "--loop", loop],
                              capture_output=True, text=True, env=dict(os.environ, MUJOCO_GL="egl"), timeout=600)
        assert proc.returncode == 1, proc.stdout + proc.stderr
        assert json.loads((out / "timing.json").read_text())["loop"] == ("python" if loop == "python" else "native")
        runs[loop] = out
    a, b = (json.loads((runs[k] / "summary.json").read_text()) for k in ("python", "auto"))
    assert a["fault"]["kind"] == "mujoco_warning" and a == b
    with np.load(runs["python"] / "trajectory.npz") as x, np.load(runs["auto"] / "trajectory.npz") as y:
        assert x.files == y.files and all(np.array_equal(x[f], y[f]) for f in x.files)
    assert (runs["python"] / "signals.npz").read_bytes() == (runs["auto"] / "signals.npz").read_bytes()


def test_thrusters_in_a_gauss_markov_current_run_in_python_and_say_why():
    import tomllib

    from harness.scenarios.scenario import parse

    document = tomllib.loads(bundled_scenarios()["slow_thrusters_current"].read_text())
    document["duration"] = 1.0
    document["current"] = {"kind": "gauss_markov", "speed": 0.1, "direction": 1.0, "speed_sigma": 0.02,
                           "direction_sigma": 0.1, "time_constant": 10.0, "period": 1.0}
    result = execute(parse(document))
    assert result.timing["loop"] == "python" and "gauss_markov current" in result.timing["python_loop_because"]


def test_runs_the_native_loop_cannot_take_name_their_reason(tmp_path):
    paper = load(bundled_scenarios()["paper_2014"]).with_duration(1.0)
    checked = execute(paper, check_information_structure=3)
    assert checked.timing["loop"] == "python" and "conformance" in checked.timing["python_loop_because"]
    forced = execute(paper, loop="python")
    assert forced.timing["python_loop_because"] == "loop = python"


OPEN_PLUGIN = '''
import numpy as np
from numba import njit
from controllers.base import NativeStep, Parameter, declare


@njit(cache=True, nogil=True)
def kernel(i, t, eta, nu, tgt, edge_i, edge_j, edge_eta, edge_nu, in_g, in_h, args, tau):
    (gain,) = args
    for r in range(tau.shape[0]):
        tau[r, 0] = 1.0
        tau[r, 1] = 0.0
        tau[r, 2] = gain[0] * eta[r, 1] if gain[0] != 0.0 else 0.0  # closes the loop: the yaw moment follows y


class Law:
    """Declares an open loop. Its Python act is open loop; its compiled step closes the loop when cheat != 0."""

    def __init__(self, cheat):
        self.cheat = np.array([cheat])

    def reset(self, n_vessels, control_period):
        pass

    def act(self, obs):
        tau = np.zeros((obs.n, 3))
        tau[:, 0] = 1.0
        return tau

    def native(self):
        return NativeStep(kernel, (self.cheat.copy(),), lambda args: None)


@declare(Parameter("cheat", float, 0.0), closes_loop=False)
def make(context, cheat=0.0):
    return Law(cheat)
'''


def _open_scenario(tmp_path, monkeypatch, cheat):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    name = f"open_{_module(tmp_path)}_{str(cheat).replace('.', '_')}"
    (tmp_path / f"{name}.py").write_text(OPEN_PLUGIN)
    (tmp_path / "s.toml").write_text(f'extends = "turning"\nduration = 5.0\n[controller]\nkind = "python"\n'
                                     f'factory = "{name}:make"\n[controller.params]\ncheat = {cheat}\n')
    return load(tmp_path / "s.toml")


def test_a_declared_open_loop_is_checked_on_its_compiled_step(tmp_path, monkeypatch):
    """The native loop checks the kernel that runs, not the Python act: a controller whose act is open loop but
    whose compiled step closes the loop is refuted there, and held to every claim."""
    honest = execute(_open_scenario(tmp_path, monkeypatch, 0.0))
    assert honest.timing["loop"] == "native"
    check = honest.controller["open_loop"]
    assert check["declared"] and check["checks"] >= 3 and check["refuted"] is None
    cheat = execute(_open_scenario(tmp_path, monkeypatch, 0.5))
    assert cheat.timing["loop"] == "native"
    refuted = cheat.controller["open_loop"]["refuted"]
    assert refuted is not None and "closes the loop" in refuted["why"], refuted
    assert "bounded" in cheat.claims  # held to the claims an open loop is spared
    python = execute(_open_scenario(tmp_path, monkeypatch, 0.5), loop="python")
    assert python.controller["open_loop"]["refuted"] is None  # its act alone cannot show it: the native loop can


def test_a_compiled_step_that_raises_is_the_controllers_failure_in_both_loops(tmp_path, monkeypatch):
    scenario = _plugin_scenario(tmp_path, monkeypatch, "kp = 2.0", lambda text: text.replace(
        "    steps[i, 0] += 1.0\n", "    steps[i, 0] += 1.0\n    if t >= 1.0:\n        raise ZeroDivisionError('at one second')\n"))
    b = execute(scenario)
    a = execute(scenario, loop="python")
    assert b.timing["loop"] == "native" and a.timing["loop"] == "python"
    for r in (a, b):
        assert r.fault.kind == "controller_exception" and r.fault.time == pytest.approx(1.0), r.fault
        assert r.error["type"] == "ZeroDivisionError" and "at one second" in r.error["message"]
    _same_run(a, b)


def test_a_controller_whose_native_returns_none_runs_the_python_loop_and_says_why(tmp_path, monkeypatch):
    scenario = _plugin_scenario(tmp_path, monkeypatch, "kp = 2.0", lambda text: text.replace(
        "    def native(self):\n", "    def native(self):\n        return None\n"))
    result = execute(scenario)
    assert result.timing["loop"] == "python" and "returned None" in result.timing["python_loop_because"]
    assert result.fault is None


def test_the_time_limit_stops_a_slow_compiled_step_between_steps_and_leaves_the_process_sound(tmp_path, monkeypatch):
    """A compiled step of about 20 ms a call and a time limit of 0.6 s: the run stops with the fault timeout, keeping
    the steps it finished; a later run in the same process is what it is alone (the callbacks were not left
    half-installed)."""
    scenario = _plugin_scenario(tmp_path, monkeypatch, "kp = 2.0", lambda text: text.replace(
        "    steps[i, 0] += 1.0\n",
        "    steps[i, 0] += 1.0\n    x = 0.0\n    for q in range(20_000_000):\n        x += 1e-30 * q\n"
        "    tau[0, 1] += x * 0.0\n"))
    slow = execute(scenario.with_time_limit(0.6))
    assert slow.timing["loop"] == "native"
    assert slow.fault is not None and slow.fault.kind == "timeout", slow.fault
    assert 0 < len(slow.signals.t) < 2001 and slow.fault.time == pytest.approx(slow.signals.t[-1] + 0.01)
    paper = load(bundled_scenarios()["paper_2014"]).with_duration(3.0)
    again = execute(paper)
    reference = execute(paper, loop="python")
    _same_run(reference, again)


def test_an_edited_kernel_is_compiled_anew_in_the_next_process(tmp_path):
    """numba caches a function by its own file: the generated loop is fingerprinted with the kernel's module, so a
    plugin edited between two runs runs its new kernel natively (the run agrees with the Python loop's)."""
    import json
    import os
    import subprocess

    env = dict(os.environ, MUJOCO_GL="egl", XDG_CACHE_HOME=str(tmp_path / "cache"), PYTHONPATH=str(tmp_path))
    (tmp_path / "s.toml").write_text('extends = "paper_2014"\nduration = 2.0\n[controller]\nkind = "python"\n'
                                     'factory = "edited_law:make"\n')
    finals = {}
    for kp in ("2.0", "20.0"):
        (tmp_path / "edited_law.py").write_text(PLUGIN.replace("kp: float = 2.0", f"kp: float = {kp}"))
        for loop in ("auto", "python"):
            out = tmp_path / f"{kp}-{loop}"
            proc = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(tmp_path / "s.toml"), "--out",
                                   str(out), "--no-recording", "--loop", loop], capture_output=True, text=True,
                                  env=env, timeout=600, cwd=str(tmp_path))
            assert proc.returncode in (0, 1, 3), proc.stderr[-2000:]
            assert json.loads((out / "timing.json").read_text())["loop"] == ("native" if loop == "auto" else "python")
            with np.load(out / "trajectory.npz") as npz:
                finals[kp, loop] = npz["eta"][-1].copy()
    assert np.array_equal(finals["2.0", "auto"], finals["2.0", "python"])
    assert np.array_equal(finals["20.0", "auto"], finals["20.0", "python"])
    assert not np.array_equal(finals["2.0", "auto"], finals["20.0", "auto"])
