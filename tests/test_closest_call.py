"""The closest call of a run (issue 22, item 5): every verdict's relative margin (margin / scale) and its worst
point (the time and the vessel or pair where the margin was set), the table's closest-call line and
``summary.json``'s ``closest_call``; checked against hand-derived values (two vessels at rest) and against numpy
over a trajectory recorded at every control step. Also: a run stopped early says when it stopped in
``not_judged``."""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest

from harness.judge.verdicts import Verdict, closest_call, relative_margin, table
from harness.loop import runner
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import parse

# The harness's times are k * control_period: what it reports as a time is a control step's time, exactly (the
# trajectory's t at record_period == control_period is the same float). Distances are compared to 1e-12 m.
EXACT = 1e-12


def _at_rest(q0, duration=16.0, **verdicts):
    """Two vessels at rest 2 m apart (no tau, no disturbance: they do not move, to the bit), linked (R = 3 m), a
    stationary region of r0 = 5 m at q0; judged from 5 s, growth over a settled window of at least 10 s."""
    return parse({
        "name": "rest", "duration": duration,
        "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.01},
        "fleet": {"initial_eta": [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]], "communication_radius": 3.0},
        "target": {"radius": 5.0, "path": "stationary", "start": list(q0)},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}},
        "verdicts": {"settle_time": 5.0, "growth_window": 10.0, **verdicts},
    })


def _still(scenario):
    """The scenario's own zero-tau open loop, handed over as an object: its declaration (open loop) unknown to the
    run, every claim is judged, as these tests of the judge want."""
    from harness.loop.controller import make_controller

    return runner.execute(scenario, make_controller(scenario).controller)


def test_two_vessels_at_rest_give_the_hand_derived_relative_margins_worst_points_and_closest_call():
    """By hand: L = 1.255 m (the default), d = 2 m: no_collision (2 - 1.255) / 1.255 = 59.36 %; connectivity
    (3 - 2) / 3 = 33.33 %; region_tracking with q0 = (-2.9, 0): vessel 2 at 4.9 m, (5.1 - 4.9) / 5.1 = 3.92 %;
    bounded: every envelope 0, so every log-envelope is its floor's, every slope 0 and every growth 1x, and the
    margin is ln 1.25 - 0 = its scale, 100 %. Nothing moves, so every worst point is the first step judged (the
    first of equals): t = 0 for the pair, t = 5 s (settle_time) for the region, t = 14.9 s (the first step of the
    last of the 10 windows of [5, 16] s) for bounded, on vessel 1's u (the first signal of equals)."""
    result = _still(_at_rest([-2.9, 0.0]))
    tr = result.trajectory
    assert np.abs(tr.eta - tr.eta[0]).max() == 0.0 and np.abs(tr.nu).max() == 0.0  # at rest, as assumed
    v = result.verdicts
    expected = {"no_collision": (0.745 / 1.255, 0.0, [1, 2]), "connectivity": (1.0 / 3.0, 0.0, [1, 2]),
                "region_tracking": (0.2 / 5.1, 5.0, [2]), "bounded": (1.0, 14.9, [1])}
    assert set(v) == set(expected)
    summary = json.loads(json.dumps(result.summary()))
    for name, (rel, t, vessels) in expected.items():
        assert v[name].relative_margin == pytest.approx(rel, abs=1e-12), name
        entry = summary["verdicts"][name]
        assert entry["relative_margin"] == relative_margin(entry["margin"], entry["scale"])  # the one implementation
        assert entry["worst"]["time"] == pytest.approx(t, abs=1e-9) and entry["worst"]["vessels"] == vessels, name
    assert summary["verdicts"]["bounded"]["worst"]["signal"] == "u"
    assert summary["verdicts"]["region_tracking"]["detail"]["time"] == pytest.approx(5.0, abs=1e-9)
    call = summary["closest_call"]
    assert call["verdict"] == "region_tracking" and call["vessels"] == [2]
    assert call["relative_margin"] == pytest.approx(0.2 / 5.1, abs=1e-12) and call["time"] == pytest.approx(5.0)
    lines = table(result.verdicts).splitlines()
    assert lines[-1] == ("closest call: region_tracking, +3.9 % of its threshold (r0 + tolerance = 5.1 m), "
                         "vessel 2 at t = 5.00 s")
    assert lines[0].split() == ["verdict", "result", "margin", "relative", "worst", "point", "detail"]
    rows = {line.split()[0]: line for line in lines[1:-1] if not line.startswith(" ")}
    assert "+59.4 %" in rows["no_collision"] and "vessels 1-2 at t = 0.00 s" in rows["no_collision"]
    assert "+33.3 %" in rows["connectivity"] and "+100.0 %" in rows["bounded"] and "+0.223 Np" in rows["bounded"]
    assert "vessel 1 u at t = 14.90 s" in rows["bounded"]
    assert len(lines) == len(result.verdicts) + 2  # a line per verdict, under the header, then the closest call


def test_vessels_tied_in_distance_give_the_first_vessel_and_a_failure_is_still_the_closest_call():
    """q0 = (1, 6) is as far from both vessels (sqrt(1 + 36) = 6.083 m, bit for bit: dx = -1 and +1), beyond
    r0 + 0.1: region_tracking fails by 0.983 m, -19.3 %, the closest call although it failed; the tie goes to
    vessel 1 (the first of equals), at the first settled step."""
    result = _still(_at_rest([1.0, 6.0]))
    v = result.verdicts["region_tracking"]
    d = math.sqrt(1.0 + 36.0)
    assert not v.passed and v.margin == pytest.approx(5.1 - d, abs=EXACT)
    assert v.worst == {"time": pytest.approx(5.0, abs=1e-9), "vessels": [1]} and v.detail["vessel"] == 1
    call = result.summary()["closest_call"]
    assert call["verdict"] == "region_tracking" and call["relative_margin"] == pytest.approx((5.1 - d) / 5.1)
    assert table(result.verdicts).splitlines()[-1].startswith(
        f"closest call: region_tracking, {100 * (5.1 - d) / 5.1:+.1f} % of its threshold")
    assert (5.1 - d) / 5.1 < 0


def test_no_verdict_no_closest_call():
    """One vessel, no target, a run shorter than the settle time: nothing is judged, and nothing is said."""
    scenario = parse({"name": "alone", "duration": 1.0, "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
                      "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0, 0, 0]}]}}})
    result = runner.execute(scenario)
    assert result.verdicts == {} and result.summary()["closest_call"] is None
    assert closest_call({}) is None
    assert "closest call" not in table(result.verdicts) and table({}).splitlines() == [table({})]


def test_the_closest_call_ranks_by_relative_margin_ties_first_and_a_nan_last():
    a = Verdict("a", True, 1.0, "m", scale=4.0, worst={"time": 1.0, "vessels": [1, 2]})  # 25 %
    b = Verdict("b", True, 0.5, "x", scale=2.0, worst={"time": 2.0, "vessels": [3]})  # 25 %, a tie: a first
    c = Verdict("c", True, math.nan, "m", scale=1.0)
    assert closest_call({"c": c, "a": a, "b": b}) == {"verdict": "a", "relative_margin": 0.25, "time": 1.0,
                                                      "vessels": [1, 2]}
    assert closest_call({"c": c})["verdict"] == "c"  # nothing else to name
    d = Verdict("d", False, -math.inf, "x", scale=2.0)
    assert closest_call({"a": a, "d": d}) == {"verdict": "d", "relative_margin": "-inf", "time": None,
                                              "vessels": None}
    assert table({"a": a, "d": d}).splitlines()[-1] == "closest call: d, -inf % of its threshold (2x)"
    assert table({"a": Verdict("a", True, 0.0004, "m", scale=1.0)}).splitlines()[-1].startswith(
        "closest call: a, +0.04 % of its threshold")  # a small margin is not shown as +0.0


@pytest.fixture(scope="module")
def paper_every_step():
    """The paper's scenario for 80 s, recorded at every control step (record_period = control_period = 0.01 s)."""
    doc = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    doc["duration"] = 80.0
    doc["physics"]["record_period"] = doc["physics"]["control_period"]
    return runner.execute(parse(doc))


def test_the_worst_points_are_numpys_over_every_control_step(paper_every_step):
    """Recomputed from the trajectory alone: the first argmax (np.argmax keeps the first of equals, as the judge
    does). Times compare exactly (they are the same k * control_period floats), distances to 1e-12 m."""
    result = paper_every_step
    tr = result.trajectory
    assert np.allclose(np.diff(tr.t), 0.01, atol=1e-12)  # every control step is a sample
    v = result.verdicts
    settle = result.scenario.verdicts["settle_time"]
    # region_tracking: each vessel's largest distance to q0 from settle_time on, and when
    dist = np.linalg.norm(tr.eta[:, :, :2] - tr.q0[:, None, :], axis=2)
    settled = tr.t >= settle - 1e-9
    k = int(np.argmax(dist[settled].max(axis=0)))
    step = int(np.argmax(dist[settled, k]))
    worst_t = tr.t[settled][step]
    rt = v["region_tracking"]
    assert rt.worst["vessels"] == [k + 1] and rt.worst["time"] == worst_t
    assert settle < worst_t < tr.t[-1]  # inside the window: not a trivial first or last step
    assert rt.detail["max_distance"] == pytest.approx(dist[settled, k].max(), abs=EXACT)
    assert rt.relative_margin == pytest.approx(rt.margin / (5.0 + 0.1), rel=1e-12)
    # no_collision: the closest pair over every step, and when
    n = tr.eta.shape[1]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    gaps = np.stack([np.linalg.norm(tr.eta[:, i, :2] - tr.eta[:, j, :2], axis=1) for i, j in pairs], axis=1)
    flat = int(np.argmin(gaps))  # row-major: the first time, then the first pair of equals
    s, p = divmod(flat, len(pairs))
    nc = v["no_collision"]
    assert nc.detail["contact_events"] == 0  # the closest approach sets the margin (no contact)
    assert nc.worst["time"] == tr.t[s] and nc.worst["vessels"] == [pairs[p][0] + 1, pairs[p][1] + 1]
    # connectivity: the longest initial link over every step, and when
    links = [tuple(pair) for pair in np.argwhere(np.triu(np.linalg.norm(
        tr.eta[0, :, None, :2] - tr.eta[0, None, :, :2], axis=2) < result.scenario.fleet.communication_radius, 1))]
    lengths = np.stack([np.linalg.norm(tr.eta[:, i, :2] - tr.eta[:, j, :2], axis=1) for i, j in links], axis=1)
    s, p = divmod(int(np.argmax(lengths)), len(links))
    cv = v["connectivity"]
    assert cv.detail["links"] == len(links)
    assert cv.worst["time"] == tr.t[s] and sorted(cv.worst["vessels"]) == [links[p][0] + 1, links[p][1] + 1]
    # bounded: its margin, recomputed from every control step with scipy; the largest |signal| of the last window
    # (of the test that set the margin), for the vessel and signal of the largest lower bound of growth, and when
    from tests.test_bounded import judged_margin

    bd = v["bounded"]
    assert bd.margin == pytest.approx(judged_margin(tr.t, tr.nu, tr.tau, settle, result.scenario.duration)[0],
                                      abs=1e-12)
    windows = bd.detail["growth"]["windows"]
    last = tr.t >= settle + (result.scenario.duration - settle) * (windows - 1) / windows - 1e-9
    i, c = bd.worst["vessels"][0] - 1, "uvrXYN".index(bd.worst["signal"])
    signal = np.concatenate([tr.nu, tr.tau], axis=2)[:, i, c]
    assert bd.worst["time"] == tr.t[last][int(np.argmax(np.abs(signal[last])))]
    assert bd.detail["growth"]["envelopes"][-1] == np.abs(signal[last]).max()
    # the closest call: the smallest margin / scale, named in the table's last line
    rel = {name: x.margin / x.scale for name, x in v.items()}
    name = min(rel, key=rel.get)
    call = result.summary()["closest_call"]
    assert call["verdict"] == name and call["relative_margin"] == pytest.approx(rel[name], rel=1e-12)
    assert call["time"] == v[name].worst["time"] and call["vessels"] == v[name].worst["vessels"]
    lines = table(v).splitlines()
    assert lines[-1].startswith(f"closest call: {name}, {100 * rel[name]:+.1f} % of its threshold")
    assert len(lines) == len(v) + 2  # a line per verdict, under the header, then the closest call


class RaisesAfter:
    """Holds still, then raises at the first control step after ``t`` s."""

    def __init__(self, t):
        self.t = t

    def reset(self, n, period):
        pass

    def act(self, obs):
        if obs.t > self.t:
            raise KeyError(f"boom at t>{self.t}")
        return np.zeros((obs.n, 3))


def test_a_run_stopped_early_says_when_it_stopped_in_not_judged():
    """The issue's case: a 2 s run whose controller raises at t = 0.51 s said 'the run ends at t = 2 s'."""
    result = runner.execute(_at_rest([-2.9, 0.0], duration=2.0, settle_time=30.0), RaisesAfter(0.5))
    assert result.fault is not None and result.fault.kind == "controller_exception"
    assert result.fault.time == pytest.approx(0.51)
    why = result.summary()["not_judged"]
    assert why["region_tracking"].startswith("the run stopped at t = 0.51 s (it was to end at 2 s), before "
                                             "settle_time = 30 s")
    assert why["bounded"].startswith("the run stopped at t = 0.51 s (it was to end at 2 s), before settle_time = 30 s")
    assert not any("t = 2 s," in reason for reason in why.values())
    # a window long enough, stopped before its end: 'before the end of the settled window', at the time it stopped
    stopped = runner.execute(_at_rest([-2.9, 0.0], duration=16.0, region_window=2.0), RaisesAfter(7.0))
    assert stopped.not_judged["bounded"].startswith(
        "the run stopped at t = 7.01 s (it was to end at 16 s), before the end of the settled window [5, 16] s: "
        "growth is judged on its 10 windows complete (the last from 14.9 s)")
    assert "region_tracking" in stopped.verdicts  # judged from 5 s to 7.01 s
    # a run that ends as planned names its planned end
    planned = _still(_at_rest([-2.9, 0.0], duration=2.0, settle_time=30.0))
    assert planned.not_judged["bounded"].startswith("the run ends at t = 2 s, before settle_time = 30 s")
    assert planned.not_judged["region_tracking"].startswith("the run ends at t = 2 s, before settle_time = 30 s")


class Cheat:
    """Vessel i pulled towards vessel (i + 2) mod N, read from the full eta: in a row of four vessels 3 m apart
    (R = 3.5 m: links to the next ones only; r = 1.5 m), that vessel is 6 m away, no neighbour."""

    def reset(self, n, period):
        pass

    def act(self, obs):
        tau = np.zeros((obs.n, 3))
        other = (np.arange(obs.n) + 2) % obs.n
        tau[:, :2] = 1e-3 * (obs.eta[other, :2] - obs.eta[:, :2])
        return tau


def test_information_structures_worst_point_is_its_first_violation():
    scenario = parse({
        "name": "row", "duration": 0.5,
        "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.01},
        "fleet": {"initial_eta": [[3.0 * k, 0.0, 0.0] for k in range(4)], "communication_radius": 3.5,
                  "danger_radius": 1.5},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}},
    })
    result = runner.execute(scenario, Cheat(), check_information_structure=5)
    v = result.verdicts["information_structure"]
    first = v.detail["first_violation"]
    assert not v.passed and v.worst == {"time": first["time"], "vessels": [first["vessel"]],
                                        "non_neighbours": first["non_neighbours"]}
    assert first["non_neighbours"] == [(first["vessel"] + 1) % 4 + 1]  # vessel i + 2 (numbered from 1)
    entry = json.loads(json.dumps(result.summary()))["verdicts"]["information_structure"]
    assert entry["worst"]["time"] == first["time"] and entry["relative_margin"] == -v.detail["violations"] / v.scale
    assert result.summary()["closest_call"]["verdict"] == "information_structure"  # -100 %: the others hold


def test_a_hull_contact_that_sets_no_collisions_margin_is_its_worst_point():
    """Two hulls driven bow to bow (the head-on case of test_verdicts): MuJoCo's contact stops them; the margin is
    the smaller of (closest distance - L) and minus the deepest penetration, and the worst point is that one's."""
    scenario = parse({
        "name": "head_on", "duration": 15.0,
        "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.01},
        "fleet": {"initial_eta": [[0.0, 0.0, 0.0], [6.0, 0.0, math.pi]]},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [2.0, 0.0, 0.0]}]}},
    })
    result = runner.execute(scenario)
    v = result.verdicts["no_collision"]
    tr = result.trajectory
    d = np.linalg.norm(tr.eta[:, 0, :2] - tr.eta[:, 1, :2], axis=1)
    deepest = v.detail["deepest_penetration"]
    assert v.detail["contact_events"] > 0 and deepest is not None
    assert -deepest["depth"] < d.min() - 1.255 < 0  # here the penetration (6.7 mm) is deeper than d - L (6.2 mm)
    assert v.worst == {"time": deepest["time"], "vessels": deepest["pair"]}  # an integrator stage's time
    assert v.relative_margin == pytest.approx(min(d.min() - 1.255, -deepest["depth"]) / 1.255, abs=1e-12)
    last = table(result.verdicts).splitlines()[-1]
    assert last.startswith("closest call: no_collision, -") and "(L = 1.255 m), vessels 1-2 at t = " in last
