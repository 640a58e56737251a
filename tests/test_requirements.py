"""Requirements in STL (issue 24): RTAMT's robustness against independent numpy computations, the problems refused
before a run (one line each), the issue's two example requirements on a bundled scenario, the paper's claims written
in STL against the native verdicts on every bundled scenario, and the signal names.

The numpy references here are written from RTAMT's discrete-time semantics as measured (rtamt 0.4.10), not from the
module under test:

* ``x >= c`` is x - c, ``x <= c`` is c - x; ``not`` negates, ``and``/``or`` are min/max, ``a implies b`` is
  max(-a, b);
* ``always[a:b] f`` / ``eventually[a:b] f`` at step k: min / max of f over the steps in [k + a, k + b], the window cut
  at the end of the trace (an empty window: +inf / -inf); unbounded: over [k, end];
* ``f until[a:b] g`` at step k: max over k' in [k + a, k + b] (cut at the end) of min(g(k'), min over k'' in [k, k')
  of f(k'')), f over the half-open interval; unbounded: k' over [k, end].
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view
from scipy.spatial.distance import pdist

from harness import cli
from harness.judge import requirements as rq
from harness.judge.requirements import (Requirement, RequirementError, claim_requirements, compile_requirement,
                                        judge_requirements, robustness)
from harness.judge.signals import SIGNALS, Base, Facts, derive, resolve
from harness.loop import runner
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import load, parse

PERIOD = 0.01
STEPS = 300
ATOL = 1e-12  # the robustness is min/max of differences: RTAMT's and numpy's arithmetic are the same, in fact exact


# --- 1. RTAMT's robustness against numpy, on hand-built signals ---------------------------------------------------

def _signals():
    """Two random signals of STEPS samples: random walks with noise (so that until's prefixes are not all short)."""
    rng = np.random.default_rng(24)
    x = np.cumsum(rng.normal(0.0, 0.15, STEPS)) + rng.normal(0.0, 0.1, STEPS)
    u = np.cumsum(rng.normal(0.0, 0.15, STEPS)) + rng.normal(0.0, 0.1, STEPS)
    return x, u


def _k(seconds: float) -> int:
    k = round(seconds / PERIOD)
    assert abs(k * PERIOD - seconds) < 1e-12
    return k


def _window(r, a, b, reduce, empty):
    """reduce(r[k + a : k + b + 1]) at every step k (b None: to the end), the window cut at the end of the trace."""
    n = len(r)
    out = np.full(n, empty)
    for k in range(n):
        lo, hi = k + a, n if b is None else min(k + b + 1, n)
        if lo < hi:
            out[k] = reduce(r[lo:hi])
    return out


def always(r, a=0.0, b=None):
    return _window(r, _k(a), None if b is None else _k(b), np.min, np.inf)


def eventually(r, a=0.0, b=None):
    return _window(r, _k(a), None if b is None else _k(b), np.max, -np.inf)


def until(phi, psi, a=0.0, b=None):
    """max over k' in [k + a, k + b] of min(psi(k'), min of phi over [k, k'))."""
    n, a = len(phi), _k(a)
    b = None if b is None else _k(b)
    out = np.full(n, -np.inf)
    for k in range(n):
        before = np.concatenate(([np.inf], np.minimum.accumulate(phi[k:])[:-1]))  # min phi over [k, k')
        vals = np.minimum(psi[k:], before)[a:None if b is None else b + 1]
        if len(vals):
            out[k] = vals.max()
    return out


def _and(*rs):
    return np.minimum.reduce(rs)


def _or(*rs):
    return np.maximum.reduce(rs)


CASES = {  # formula: the numpy reference, from (x, u) = (x_1, u_1)
    "x_1 >= 0.3": lambda x, u: x - 0.3,
    "x_1 <= -0.2": lambda x, u: -0.2 - x,
    "x_1 >= u_1": lambda x, u: x - u,
    "not (x_1 >= 0.3)": lambda x, u: -(x - 0.3),
    "(x_1 >= 0) and (u_1 <= 0.5)": lambda x, u: _and(x, 0.5 - u),
    "(x_1 >= 0) or (u_1 <= 0.5)": lambda x, u: _or(x, 0.5 - u),
    "(x_1 >= 0) and not (u_1 >= 0.5) and (x_1 <= 1)": lambda x, u: _and(x, -(u - 0.5), 1 - x),
    "(x_1 >= 0) implies (u_1 <= 0.5)": lambda x, u: _or(-x, 0.5 - u),
    "always (x_1 >= -1)": lambda x, u: always(x + 1),
    "eventually (x_1 >= 1)": lambda x, u: eventually(x - 1),
    "always[0.5:1.2] (x_1 >= 0)": lambda x, u: always(x, 0.5, 1.2),
    "eventually[0:0.35] (u_1 <= 0)": lambda x, u: eventually(-u, 0.0, 0.35),
    "eventually[0.2:0.2] (x_1 >= 0)": lambda x, u: eventually(x, 0.2, 0.2),
    "always[2:2.99] (x_1 >= 0)": lambda x, u: always(x, 2.0, 2.99),
    "(x_1 >= 0) until (u_1 >= 0.5)": lambda x, u: until(x, u - 0.5),
    "(x_1 >= -0.5) until[0.1:0.4] (u_1 >= 1)": lambda x, u: until(x + 0.5, u - 1, 0.1, 0.4),
    "(x_1 >= -0.5) until[0:0.3] (u_1 >= 1)": lambda x, u: until(x + 0.5, u - 1, 0.0, 0.3),
    "eventually[0:0.5] (always[0:0.2] (x_1 >= 0))": lambda x, u: eventually(always(x, 0.0, 0.2), 0.0, 0.5),
    "always[0:1] (eventually[0.1:0.3] ((x_1 >= 0) and not (u_1 >= 1)))":
        lambda x, u: always(eventually(_and(x, -(u - 1)), 0.1, 0.3), 0.0, 1.0),
    "always ((x_1 >= 1) implies eventually[0:0.1] (u_1 <= 0))":
        lambda x, u: always(_or(-(x - 1), eventually(-u, 0, 0.1))),
    "not (always[0:0.5] (x_1 >= 0) or eventually[0.2:0.6] (u_1 >= 1.5))":
        lambda x, u: -_or(always(x, 0, 0.5), eventually(u - 1.5, 0.2, 0.6)),
    "eventually[0.1:0.5] ((x_1 >= 0) until[0:0.2] (u_1 >= 0))":
        lambda x, u: eventually(until(x, u, 0.0, 0.2), 0.1, 0.5),
}


@pytest.mark.parametrize("formula", list(CASES))
def test_robustness_equals_numpy_on_hand_built_signals(formula):
    """The whole robustness series (every step, not only t = 0), to 1e-12, infinities where the windows are empty."""
    x, u = _signals()
    compiled = compile_requirement(Requirement("r", formula), Facts(n=2, has_target=False), PERIOD,
                                   (STEPS - 1) * PERIOD)
    got = robustness(compiled, {"x_1": x, "u_1": u}, STEPS)
    want = CASES[formula](x, u)
    assert got.shape == (STEPS,)
    np.testing.assert_allclose(got, want, rtol=0, atol=ATOL, err_msg=formula)
    assert np.isfinite(got[0])  # every formula here is judged at t = 0 on a full window


def test_robustness_of_per_vessel_signals_from_a_base():
    """The same monitor on signals derived from a Base whose columns are the hand-built signals (x_1, u_2, X_1)."""
    x, u = _signals()
    rng = np.random.default_rng(7)
    eta, nu, tau = (rng.normal(size=(STEPS, 2, 3)) for _ in range(3))
    eta[:, 0, 0], nu[:, 1, 0], tau[:, 0, 0] = x, u, x - u
    base = Base(np.arange(STEPS) * PERIOD, eta, nu, tau, None, Facts(n=2, has_target=False))
    formula = "always[0:1] ((x_1 >= -1) or eventually[0:0.2] (u_2 >= X_1))"
    compiled = compile_requirement(Requirement("r", formula), base.facts, PERIOD, (STEPS - 1) * PERIOD)
    got = robustness(compiled, derive(base, compiled.signals), STEPS)
    want = always(_or(x + 1, eventually(u - (x - u), 0, 0.2)), 0, 1)
    np.testing.assert_allclose(got, want, rtol=0, atol=ATOL)


# --- 2. problems before the run, one line each --------------------------------------------------------------------

F8 = Facts(n=8, has_target=False, links=((0, 1), (1, 2)), thrust_limits=None)
F8_FULL = Facts(n=8, has_target=True, links=((0, 1), (1, 2)), thrust_limits=(2.0, 1.5, 1.0))

REFUSED = [  # (formula, facts, duration, what the line says; a formula like it that is accepted)
    ("always (min_distance >= ", F8, 50.0, "syntax error", "always (min_distance >= 1)"),
    ("always (min_distnce >= 1)", F8, 50.0, "unknown signal 'min_distnce'", "always (min_distance >= 1)"),
    ("always (x_9 >= 0)", F8, 50.0, "vessel 9 of 8", "always (x_8 >= 0)"),
    ("always (x_0 >= 0)", F8, 50.0, "vessel 0 of 8", "always (x_1 >= 0)"),
    ("always (distance_2_2 >= 1)", F8, 50.0, "two different vessels", "always (distance_2_3 >= 1)"),
    ("always (link_length_1_3 <= 3)", F8, 50.0, "not linked", "always (link_length_2_3 <= 3)"),
    ("always (target_distance_1 <= 5)", F8, 50.0, "needs a [target]", None),
    ("always (max_target_distance <= 5)", F8, 50.0, "needs a [target]", None),
    ("always (max_thrust_use <= 0.8)", F8, 50.0, "needs fleet.thrust_limits", None),
    ("always (thrust_use_2 <= 0.8)", F8, 50.0, "needs fleet.thrust_limits", None),
    ("always[0:0.015] (x_1 >= 0)", F8, 50.0, "not a multiple of the control period", "always[0:0.02] (x_1 >= 0)"),
    ("always[2:1] (x_1 >= 0)", F8, 50.0, "ends before it begins", "always[1:2] (x_1 >= 0)"),
    ("always (x_1 >= 0) eventually (x_1 >= 1)", F8, 50.0, "more than one formula side by side",
     "always (x_1 >= 0) and eventually (x_1 >= 1)"),
    ("eventually[0:40] (always[0:20] (x_1 <= 3.0))", F8, 50.0, "past the run's duration",
     "eventually[0:30] (always[0:20] (x_1 <= 3.0))"),
    ("(x_1 >= 0) until[0:50.01] (u_1 >= 0)", F8, 50.0, "past the run's duration",
     "(x_1 >= 0) until[0:50] (u_1 >= 0)"),
    ("", F8, 50.0, "empty", None),
]


@pytest.mark.parametrize("formula, facts, duration, says, fixed", REFUSED, ids=[c[3] + ": " + c[0] for c in REFUSED])
def test_a_formula_that_cannot_be_judged_is_refused_in_one_line(formula, facts, duration, says, fixed):
    with pytest.raises(RequirementError) as exc:
        compile_requirement(Requirement("r", formula), facts, PERIOD, duration)
    line = str(exc.value)
    assert says in line and "\n" not in line, line
    if fixed is not None:  # the same formula, right, is accepted: the refusal is for what is wrong
        compile_requirement(Requirement("r", fixed), facts, PERIOD, duration)


def test_the_bad_formulas_above_are_accepted_on_a_scenario_that_has_their_signals():
    for formula in ("always (target_distance_1 <= 5)", "always (max_target_distance <= 5)",
                    "always (max_thrust_use <= 0.8)", "always (thrust_use_2 <= 0.8)"):
        compiled = compile_requirement(Requirement("r", formula), F8_FULL, PERIOD, 50.0)
        assert compiled.horizon == 0.0 and compiled.unbounded


BAD_FILE = '''
extends = "paper_2014"
duration = 50.0

[[requirements]]
name = "broken"
formula = "always (min_distance >= "

[[requirements]]
name = "unknown"
formula = "always (min_distnce >= 1.4)"

[[requirements]]
name = "broken"
formula = "always (min_distance >= 1.4)"

[[requirements]]
name = "no_collision"
formula = "always (min_distance >= 1.4)"

[[requirements]]
name = "too_far"
formula = "eventually[0:40] (always[0:20] (max_target_distance <= 3.0))"

[[requirements]]
name = "ninth"
formula = "always (x_9 >= 0)"

[[requirements]]
name = "fine"
formula = "always (x_8 >= -100)"

[[requirements]]
name = "off_grid"
formula = "always[0:0.005] (x_1 >= 0)"
'''


def test_cli_run_refuses_bad_requirements_one_line_each_and_writes_nothing(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_FILE)
    out = tmp_path / "out"
    code = cli.main(["run", str(path), "--out", str(out), "--no-recording"])
    captured = capsys.readouterr()
    assert code == 2
    assert not out.exists()
    lines = (captured.out + captured.err).strip().splitlines()
    expected = [("requirements[0].formula", "syntax error"), ("requirements[1].formula", "unknown signal"),
                ("requirements[2].name", "'broken' is the name of requirements[0]"),
                ("requirements[3].name", "'no_collision'"),
                ("requirements[4].formula", "past the run's duration"),
                ("requirements[5].formula", "vessel 9 of 8"),
                ("requirements[7].formula", "not a multiple of the control period")]
    assert len(lines) == len(expected), lines
    for line, (key, says) in zip(lines, expected):
        assert key in line and says in line, (line, key, says)
    assert not any("requirements[6]" in line for line in lines)


# --- 3. the issue's two example requirements on paper_2014 (60 s) -------------------------------------------------

KEEPS_APART = "always (min_distance >= 1.4)"
SETTLES = "eventually[0:40] (always[0:20] (max_target_distance <= 3.0))"
EXAMPLE_FILE = f'''
extends = "paper_2014"
duration = 60.0

[[requirements]]
name = "keeps_apart"
formula = "{KEEPS_APART}"
description = "no two hull centres closer than 1.4 m"

[[requirements]]
name = "settles"
formula = "{SETTLES}"
'''


def _example_margins(t, eta, q0):
    """keeps_apart's and settles' margins by numpy from the base arrays, on the control-step grid."""
    steps = len(t)
    dmin = np.array([pdist(eta[k, :, :2]).min() for k in range(steps)])
    keeps_apart = float(np.min(dmin - 1.4))
    far = np.sqrt(((eta[:, :, :2] - q0[:, None, :]) ** 2).sum(axis=2)).max(axis=1)  # max_i ||q_i - q0||
    inner = sliding_window_view(3.0 - far, 2001).min(axis=1)  # always[0:20]: steps k .. k + 2000, for k <= S - 2001
    settles = float(inner[:4001].max())  # eventually[0:40] at t = 0: k = 0 .. 4000
    return keeps_apart, settles


@pytest.fixture(scope="module")
def example_run():
    path = bundled_scenarios()["paper_2014"]
    with open(path, "rb") as f:
        document = tomllib.load(f)
    document["duration"] = 60.0
    document["requirements"] = [
        {"name": "keeps_apart", "formula": KEEPS_APART, "description": "no two hull centres closer than 1.4 m"},
        {"name": "settles", "formula": SETTLES, "description": ""}]
    scenario = parse(document, source=str(path), default_name="paper_2014")
    return runner.execute(scenario)


def test_the_issues_example_requirements_equal_numpy(example_run):
    base = example_run.signals
    assert len(base.t) == 6001 and abs(base.t[-1] - 60.0) < 1e-9
    np.testing.assert_allclose(np.diff(base.t), PERIOD, rtol=0, atol=1e-9)  # the control-step grid
    keeps_apart, settles = _example_margins(base.t, base.eta, base.q0)
    got = example_run.verdicts
    assert abs(got["keeps_apart"].margin - keeps_apart) <= ATOL, (got["keeps_apart"].margin, keeps_apart)
    assert abs(got["settles"].margin - settles) <= ATOL, (got["settles"].margin, settles)
    assert got["keeps_apart"].passed == (keeps_apart > 0) and got["settles"].passed == (settles > 0)
    assert got["keeps_apart"].unit == "m" and got["settles"].unit == "m"
    # the whole robustness series, where the windows of the later steps are cut at the end of the run
    dmin = np.array([pdist(base.eta[k, :, :2]).min() for k in range(len(base.t))])
    far = np.sqrt(((base.eta[:, :, :2] - base.q0[:, None, :]) ** 2).sum(axis=2)).max(axis=1)
    for name, formula, want in (("keeps_apart", KEEPS_APART, always(dmin - 1.4)),
                                ("settles", SETTLES, eventually(always(3.0 - far, 0.0, 20.0), 0.0, 40.0))):
        compiled = compile_requirement(Requirement(name, formula), base.facts, PERIOD, 60.0)
        series = robustness(compiled, derive(base, compiled.signals), len(base.t))
        np.testing.assert_allclose(series, want, rtol=0, atol=ATOL, err_msg=name)
        assert series[0] == got[name].margin
    print(f"\nkeeps_apart {keeps_apart:+.6f} (|diff| {abs(got['keeps_apart'].margin - keeps_apart):.3g}), "
          f"settles {settles:+.6f} (|diff| {abs(got['settles'].margin - settles):.3g})")


def test_the_issues_example_requirements_from_a_cli_run_folder(tmp_path, capsys, example_run):
    """The same from the run folder: from trajectory.npz recorded at every control step (record_period = the
    control period; the record period changes nothing of the run), and from signals.npz; the CLI's margins are the
    library run's, bit for bit."""
    path = tmp_path / "example.toml"
    path.write_text(EXAMPLE_FILE + "\n[physics]\nrecord_period = 0.01\n")
    out = tmp_path / "run"
    code = cli.main(["run", str(path), "--out", str(out), "--no-recording"])
    capsys.readouterr()
    with np.load(out / "trajectory.npz") as z:
        t, eta, q0 = z["t"], z["eta"], z["q0"]
    with np.load(out / "signals.npz") as z:
        np.testing.assert_array_equal(z["eta"], eta)  # the same steps, the same states
    keeps_apart, settles = _example_margins(t, eta, q0)
    summary = json.loads((out / "summary.json").read_text())
    margins = {name: v["margin"] for name, v in summary["verdicts"].items()}
    assert code == (0 if summary["passed"] else 1)  # settles fails on paper_2014 (-1.92 m): exit 1, as a failed claim
    assert abs(margins["keeps_apart"] - keeps_apart) <= ATOL
    assert abs(margins["settles"] - settles) <= ATOL
    assert margins["keeps_apart"] == example_run.verdicts["keeps_apart"].margin
    assert margins["settles"] == example_run.verdicts["settles"].margin
    np.testing.assert_array_equal(eta, example_run.signals.eta)


# --- 4. the claims written in STL equal the native verdicts on every bundled scenario -----------------------------

CLAIMS = ("no_collision", "connectivity", "region_tracking")


def _shortened(scenario):
    """Long enough that region_tracking is judged (settle_time + region_window, and 2 s more); open-loop scenarios
    without a target at most 30 s."""
    v = scenario.verdicts
    if scenario.target is not None:
        duration = min(scenario.duration, v["settle_time"] + v["region_window"] + 2.0)
    else:
        duration = min(scenario.duration, 30.0)
    return scenario.with_duration(duration)


@pytest.mark.parametrize("name", list(bundled_scenarios()))
def test_the_claims_in_stl_equal_the_native_verdicts(name):
    scenario = _shortened(load(bundled_scenarios()[name]))
    result = runner.execute(scenario)
    links = len(result.signals.facts.links)
    reqs = claim_requirements(scenario, links)
    assert all(r.builtin for r in reqs)
    stl, not_judged = judge_requirements(scenario, result.signals, reqs)
    assert not_judged == {}
    native = {k: v for k, v in result.verdicts.items() if k in CLAIMS}
    assert set(stl) == set(native) and native, (sorted(stl), sorted(native), result.not_judged)
    if scenario.target is not None:
        assert "region_tracking" in native
    diffs = {}
    for claim, verdict in stl.items():
        want = native[claim]
        if claim == "no_collision":
            d = want.detail
            distance_part = d["min_distance"] - d["L"]
            diffs[claim] = abs(verdict.margin - distance_part)
            if d["contact_events"]:  # the native margin is at most minus the deepest penetration
                assert want.margin == min(verdict.margin, -d["deepest_penetration"]["depth"])
            else:
                assert verdict.margin == want.margin
        else:
            diffs[claim] = abs(verdict.margin - want.margin)
            assert verdict.passed == want.passed
        assert diffs[claim] <= ATOL, (claim, verdict.margin, want.margin)
    print(f"\n{name}: " + ", ".join(f"{k} {stl[k].margin:+.6f} |diff| {v:.3g}" for k, v in diffs.items()))


# --- 5. the signal names ------------------------------------------------------------------------------------------

F3 = Facts(n=3, has_target=True, links=((0, 1), (1, 2)), thrust_limits=(2.0, 1.5, 1.0))


def _concrete(signal):
    """(name, stem, vessels from 0) of the signal's concrete names for three vessels."""
    stem = signal.name.removesuffix("_i_j").removesuffix("_i")
    if signal.family == "vessel":
        return [(f"{stem}_{i}", stem, (i - 1,)) for i in (1, 2, 3)]
    if signal.family == "pair":
        return [(f"{stem}_{i}_{j}", stem, (i - 1, j - 1)) for i, j in ((1, 2), (1, 3), (2, 3), (3, 1))]
    if signal.family == "link":
        return [(f"{stem}_{i}_{j}", stem, (i - 1, j - 1)) for i, j in ((1, 2), (2, 3), (2, 1))]
    return [(signal.name, signal.name, ())]


def _base3():
    rng = np.random.default_rng(3)
    steps = 50
    return Base(np.arange(steps) * PERIOD, rng.normal(size=(steps, 3, 3)), rng.normal(size=(steps, 3, 3)),
                rng.normal(size=(steps, 3, 3)), rng.normal(size=(steps, 2)), F3,
                {"w_norm": rng.uniform(0, 5, size=(steps, 3))})


def _expected(name, stem, idx, base):
    """Each concrete signal by numpy from the base."""
    eta, nu, tau, q0 = base.eta, base.nu, base.tau, base.q0
    limits = np.array(F3.thrust_limits)
    q = eta[:, :, :2]
    if name == "t":
        return base.t
    if name == "min_distance":
        return np.array([pdist(q[k]).min() for k in range(len(base.t))])
    if name == "max_link_length":
        return np.maximum(np.linalg.norm(q[:, 0] - q[:, 1], axis=1), np.linalg.norm(q[:, 1] - q[:, 2], axis=1))
    if name == "max_target_distance":
        return np.linalg.norm(q - q0[:, None], axis=2).max(axis=1)
    if name == "max_thrust_use":
        return (np.abs(tau) / limits).max(axis=(1, 2))
    if name == "reported_w_norm":
        return base.reported["w_norm"].max(axis=1)
    if stem == "reported_w_norm":
        return base.reported["w_norm"][:, idx[0]]
    if stem in ("distance", "link_length"):
        return np.linalg.norm(q[:, idx[0]] - q[:, idx[1]], axis=1)
    i = idx[0]
    columns = {"x": eta[:, i, 0], "y": eta[:, i, 1], "psi": eta[:, i, 2], "u": nu[:, i, 0], "v": nu[:, i, 1],
               "r": nu[:, i, 2], "X": tau[:, i, 0], "Y": tau[:, i, 1], "N": tau[:, i, 2],
               "speed": np.hypot(nu[:, i, 0], nu[:, i, 1]), "target_distance": np.linalg.norm(q[:, i] - q0, axis=1),
               "thrust_use": (np.abs(tau[:, i]) / limits).max(axis=1)}
    return columns[stem]


@pytest.mark.parametrize("signal", SIGNALS, ids=[s.name for s in SIGNALS])
def test_every_signal_resolves_lexes_and_derives(signal):
    base = _base3()
    assert signal.name not in rq.RESERVED
    for name, stem, idx in _concrete(signal):
        assert name not in rq.RESERVED
        assert resolve(name, F3) is None, (name, resolve(name, F3))
        assert rq.identifiers(name) == [name]
        assert rq.identifiers(f"always ({name} >= 0.5)") == [name]
        value = derive(base, [name])[name]
        np.testing.assert_allclose(value, _expected(name, stem, idx, base), rtol=1e-14, atol=1e-14, err_msg=name)
        # RTAMT reads it as a variable: the robustness of `name >= 0.5` is the signal minus 0.5
        compiled = compile_requirement(Requirement("r", f"{name} >= 0.5"), F3, PERIOD, 1.0)
        np.testing.assert_allclose(robustness(compiled, {name: value}, len(base.t)), value - 0.5, rtol=0,
                                   atol=ATOL, err_msg=name)
    if signal.family == "vessel":
        assert "vessel 4 of 3" in resolve(signal.name.removesuffix("_i") + "_4", F3)
    if signal.family == "link":
        assert "not linked" in resolve("link_length_1_3", F3)
    if signal.family in ("pair", "link"):
        assert "two different vessels" in resolve(signal.name.removesuffix("_i_j") + "_2_2", F3)
        assert "vessel 4 of 3" in resolve(signal.name.removesuffix("_i_j") + "_1_4", F3)
