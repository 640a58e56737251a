"""The verdicts are right on constructed cases, with margins checked against an independent computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.loop import runner
from harness.loop.controller import make_controller
from harness.scenarios.scenario import parse
from harness.judge.verdicts import Monitor


def _open_loop(eta, tau, duration, **extra):
    doc = {
        "name": "constructed",
        "duration": duration,
        "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.01},  # record every control step
        "fleet": {"initial_eta": eta, **extra.pop("fleet", {})},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": tau}]}},
        **extra,
    }
    scenario = parse(doc)
    # the open-loop law handed over as an object: its declaration (open loop) unknown to the run, every claim is
    # judged, as these tests of the judge want
    return runner.execute(scenario, make_controller(scenario).controller)


def _pair_distance(traj, i=0, j=1):
    return np.linalg.norm(traj.eta[:, i, :2] - traj.eta[:, j, :2], axis=1)


def test_a_head_on_open_loop_run_fails_no_collision_with_the_right_margin():
    """Two hulls driven bow to bow: they touch at a centre distance of L = 1.255 m, and MuJoCo's contact stops them."""
    result = _open_loop([[0.0, 0.0, 0.0], [6.0, 0.0, math.pi]], [2.0, 0.0, 0.0], 15.0)
    v = result.verdicts["no_collision"]
    d = _pair_distance(result.trajectory)
    assert not v.passed and not result.passed
    depth = v.detail["deepest_penetration"]["depth"]
    assert v.margin == pytest.approx(min(d.min() - 1.255, -depth), abs=1e-12)
    assert -0.05 < v.margin < 0  # bows touching: the soft contact lets them in by millimetres
    assert v.detail["contact_events"] > 0 and v.detail["pair"] == [1, 2]
    assert "connectivity" not in result.verdicts and "region_tracking" not in result.verdicts  # do not apply


def test_a_collision_hidden_in_a_large_fleet_fails_no_collision_with_the_right_margin():
    """The head-on pair above, among 38 more vessels on parallel tracks far from it: 40 vessels, so the judge's
    closest pair comes from the cell list (harness.truth.cells), not the direct check. The pair is found, and the
    margin is the smallest distance over every pair and step (scipy's pdist of the recorded states) less L, or the
    deepest penetration."""
    from scipy.spatial.distance import pdist

    from harness.truth.geometry import DIRECT_BELOW

    others = [[0.0, 10.0 + 3.0 * k, 0.0] for k in range(38)]
    result = _open_loop([[0.0, 0.0, 0.0], [6.0, 0.0, math.pi], *others], [2.0, 0.0, 0.0], 15.0,
                        fleet={"communication_radius": 2.5, "danger_radius": 2.0})
    assert result.trajectory.eta.shape[1] == 40 >= DIRECT_BELOW
    v = result.verdicts["no_collision"]
    closest = min(pdist(eta[:, :2]).min() for eta in result.trajectory.eta)
    assert not v.passed and v.detail["pair"] == [1, 2] and v.detail["contact_events"] > 0
    assert v.margin == pytest.approx(min(closest - 1.255, -v.detail["deepest_penetration"]["depth"]), abs=1e-12)
    assert v.detail["min_distance"] == pytest.approx(closest, abs=1e-12)


def test_hull_contacts_alone_fail_no_collision():
    """Side by side at 0.3 m apart (centre distance below L only when they touch): contact counts."""
    result = _open_loop([[0.0, 0.0, 0.0], [0.0, 0.6, 0.0]], [0.0, 0.0, 0.0], 0.5,
                        fleet={"collision_distance": 0.2, "danger_radius": 1.0})
    v = result.verdicts["no_collision"]
    assert v.margin > 0 and v.detail["contact_events"] == 0 and v.passed  # 0.6 m apart, beams 0.29: no contact
    touching = _open_loop([[0.0, 0.0, 0.0], [0.0, 0.6, 0.0]], [0.0, 0.0, 0.0], 3.0,
                          fleet={"collision_distance": 0.2, "danger_radius": 1.0, "initial_nu": [[0, 0.3, 0], [0, -0.3, 0]]})
    v = touching.verdicts["no_collision"]
    assert v.detail["min_distance"] > 0.2 and v.detail["contact_events"] > 0 and not v.passed
    assert v.margin == -v.detail["deepest_penetration"]["depth"] < 0


def test_a_run_that_stretches_a_link_fails_connectivity_with_the_right_margin():
    result = _open_loop([[0.0, 0.0, 0.0], [2.5, 0.0, 0.0]], [1.0, 0.0, 0.0], 10.0,
                        fleet={"communication_radius": 3.0, "initial_nu": [[0, 0, 0], [0.5, 0, 0]]})
    v = result.verdicts["connectivity"]
    d = _pair_distance(result.trajectory)
    assert d[0] < 3.0 < d.max()
    assert not v.passed and v.margin == pytest.approx(3.0 - d.max(), abs=1e-12)
    assert v.detail["link"] == [1, 2]


def test_region_tracking_margin_and_entry_times_on_a_stationary_region():
    """One vessel starts inside, one outside and is pushed in: margins from the settle time, entry times per vessel."""
    result = _open_loop([[0.0, 0.0, 0.0], [-8.0, 0.0, 0.0]], [2.0, 0.0, 0.0], 20.0,
                        target={"radius": 5.0, "path": "stationary", "start": [2.0, 0.0]},
                        verdicts={"settle_time": 5.0, "region_tolerance": 0.0})
    traj = result.trajectory
    dist = np.linalg.norm(traj.eta[:, :, :2] - traj.q0[:, None, :], axis=2)
    v = result.verdicts["region_tracking"]
    settled = traj.t >= 5.0
    assert v.margin == pytest.approx(5.0 - dist[settled].max(), abs=1e-12)
    entry = v.detail["first_entry_time"]
    assert entry[0] == 0.0
    assert entry[1] == pytest.approx(traj.t[np.argmax(dist[:, 1] <= 5.0)], abs=1e-9)
    assert v.passed == (dist[settled].max() < 5.0)


class Tau:
    """An open-loop controller: tau(t) on vessel 1, nothing on the others."""

    def __init__(self, f):
        self.f = f

    def reset(self, n, period):
        self.n = n

    def act(self, obs):
        tau = np.zeros((obs.n, 3))
        tau[0] = self.f(obs.t)
        return tau


def _single(duration=60.0, **verdicts):
    return parse({
        "name": "growth", "duration": duration,
        "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.01},  # every control step recorded
        "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}},
        "verdicts": {"settle_time": 30.0, **verdicts},
    })


def _bounded_margin_of(traj, settle=30.0, duration=60.0, **settings):
    """The margin of ``bounded``, computed from the recorded samples (every control step) on its own: the Theil-Sen
    trends of the log-envelopes over 10 and 30 windows (tests/test_bounded.py, with scipy)."""
    from tests.test_bounded import judged_margin

    return judged_margin(traj.t, traj.nu, traj.tau, settle, duration, **settings)[0]


def test_bounded_fails_on_signals_that_stay_finite_but_grow():
    """The issue's case: tau = [0.05 e^(t/12) sin t, 0, 0] on one vessel for 60 s, settle_time 30 s. Every value is
    modest (tau reaches 7.4 N), but its envelope grows e-fold every 12 s: at least 8-fold over [30, 60] s, at 99 %."""
    result = runner.execute(_single(), Tau(lambda t: [0.05 * math.exp(t / 12.0) * math.sin(t), 0.0, 0.0]))
    b = result.verdicts["bounded"]
    assert np.abs(result.trajectory.tau).max() < 8.0
    assert not b.passed and b.margin == pytest.approx(_bounded_margin_of(result.trajectory), abs=1e-12)
    assert b.margin < -1.5 and b.detail["growth"]["lower_bound"] > 8.0
    assert b.detail["growth"]["vessel"] == 1 and b.detail["growth"]["signal"] in ("u", "X")
    assert result.fault is None  # nothing diverged: it is the growth that fails


def test_bounded_passes_a_steady_oscillation_with_its_margin():
    result = runner.execute(_single(), Tau(lambda t: [2.0 * math.sin(t), 0.0, 0.5 * math.cos(0.7 * t)]))
    b = result.verdicts["bounded"]
    assert b.passed and b.margin == pytest.approx(_bounded_margin_of(result.trajectory), abs=1e-12)
    assert b.detail["growth"]["lower_bound"] <= 1.0  # no growth: the bound at or below 1x
    grow = lambda t: [(1.0 + 0.5 * max(t - 30.0, 0.0) / 30.0) * math.sin(t), 0.0, 0.0]  # noqa: E731  +50 %
    assert not runner.execute(_single(), Tau(grow)).verdicts["bounded"].passed
    looser = runner.execute(_single(growth_factor=1.6), Tau(grow))
    assert looser.verdicts["bounded"].passed  # the factor is what it is judged against


def test_bounded_fails_on_a_non_finite_state_or_a_magnitude_beyond_bound():
    eta = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    for nan_at in (None, 0.7):
        m = Monitor(n=2, L=1.0, g_edges=np.zeros((0, 2)), R=None, r0=None, duration=1.0, settle_time=0.0,
                    region_tolerance=0.1, bound=1e9, growth_window=0.0)
        for k in range(101):  # every control step of 10 ms, into each of the windows of bounded
            t = round(0.01 * k, 10)
            m.update(t, eta, np.full((2, 3), np.nan) if t == nan_at else np.zeros((2, 3)), np.ones((2, 3)), None)
        b = m.verdicts()["bounded"]
        if nan_at is None:
            assert b.passed
        else:
            assert not b.passed and b.margin == -math.inf and b.detail["first_nonfinite_time"] == 0.7
    huge = Monitor(n=1, L=1.0, g_edges=np.zeros((0, 2)), R=None, r0=None, duration=100.0, settle_time=30.0,
                   region_tolerance=0.1, bound=1e3)
    huge.update(0.0, eta[:1], np.zeros((1, 3)), np.full((1, 3), 2e3), None)  # before the settled window, even
    b = huge.verdicts()["bounded"]
    assert not b.passed and b.margin == -math.inf and "beyond bound" in b.summary
    assert "bounded" not in huge.not_judged()


def test_a_settled_window_shorter_than_growth_window_leaves_bounded_out_and_says_why():
    """The growing tau over 40 s: a 10 s window, a third of growth_window, is not judged (over so short a window the
    paper's own target manoeuvres grow an envelope 8-fold); with growth_window = 10 s it is, over 10 windows of 1 s
    (and 30 of a third)."""
    grow = lambda t: [0.05 * math.exp(t / 12.0) * math.sin(t), 0.0, 0.0]  # noqa: E731
    short = runner.execute(_single(duration=40.0), Tau(grow))
    assert "bounded" not in short.verdicts
    assert short.not_judged["bounded"].startswith("the settled window [30, 40] s is shorter than growth_window = 30 s")
    judged = runner.execute(_single(duration=40.0, growth_window=10.0), Tau(grow))
    margin = _bounded_margin_of(judged.trajectory, duration=40.0)
    assert judged.verdicts["bounded"].margin == pytest.approx(margin, abs=1e-12)


def test_a_run_shorter_than_settle_time_leaves_region_tracking_and_bounded_out_and_says_why():
    result = _open_loop([[0.0, 0.0, 0.0], [-8.0, 0.0, 0.0]], [2.0, 0.0, 0.0], 2.0,
                        target={"radius": 5.0, "path": "stationary", "start": [2.0, 0.0]})
    assert "region_tracking" not in result.verdicts and "bounded" not in result.verdicts
    why = result.summary()["not_judged"]
    assert why["region_tracking"].startswith("the run ends at t = 2 s, before settle_time = 30 s")
    assert why["bounded"].startswith("the run ends at t = 2 s, before settle_time = 30 s")
    assert result.verdicts["no_collision"].passed


class ContactsAtControlSteps:
    """An observer counting the hull contacts present at the control steps themselves (what used to be read)."""

    def __init__(self):
        self.seen = 0

    def on_step(self, step):
        self.seen += len(step.contact_points)


def test_a_graze_shorter_than_a_control_period_fails_no_collision():
    """Vessel 2, bow first at 3 m/s, sweeps past vessel 1's bow with 2 mm of overlap: the hulls touch for about half
    a second, all of it between two control steps 2 s apart. At the control steps themselves nothing touches."""
    from harness.loop.env import FleetEnv

    doc = {"name": "graze", "duration": 4.0, "physics": {"timestep": 0.01, "control_period": 2.0, "record_period": 2.0},
           "fleet": {"initial_eta": [[0.0, 0.0, 0.0], [0.6275 + 0.145 - 0.002, -0.8225, math.pi / 2]],
                     "initial_nu": [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]],
                     "collision_distance": 0.5, "danger_radius": 1.0},  # the centres are no test here: contact is
           "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}}}
    scenario = parse(doc)
    result = runner.execute(scenario)
    v = result.verdicts["no_collision"]
    assert v.detail["min_distance"] - 0.5 > 0.6  # the centres stay far apart
    assert not v.passed and v.detail["contact_events"] >= 1
    first = v.detail["first_contact"]
    assert 0.0 < first["time"] < 1.0 and first["pair"] == [1, 2]
    depth = v.detail["deepest_penetration"]["depth"]
    assert 0.0 < depth < 0.01 and v.margin == -depth  # touching is colliding: the margin is minus the penetration
    watch = ContactsAtControlSteps()
    env = FleetEnv(scenario, observers=[watch])
    env.reset()
    while not env.done:
        env.step(np.zeros((2, 3)))
    env.close()
    assert watch.seen == 0  # read once per control period, this contact was never seen


def test_hulls_touching_corner_to_corner_with_centres_beyond_L_fail_no_collision():
    """Both hulls turned by atan(beam / length) = 13 deg, so that their corners face each other along x: they touch
    with their centres 2 sqrt(0.6275^2 + 0.145^2) = 1.288 m apart, more than L = 1.255 m."""
    a, half = math.atan2(0.145, 0.6275), math.hypot(0.6275, 0.145)
    doc = {"name": "corners", "duration": 0.5, "physics": {"timestep": 0.01, "control_period": 0.01},
           "fleet": {"initial_eta": [[0.0, 0.0, -a], [2 * half + 0.004, 0.0, -a]],
                     "initial_nu": [[0.0, 0.0, 0.0], [-0.02 * math.cos(a), -0.02 * math.sin(a), 0.0]]},  # closing
           "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}}}
    result = runner.execute(parse(doc))
    v = result.verdicts["no_collision"]
    d = _pair_distance(result.trajectory)
    assert d.min() > 1.255 + 0.02 and v.detail["min_distance"] == pytest.approx(d.min(), abs=1e-12)  # beyond L
    assert not v.passed and v.detail["contact_events"] == 1 and 0.1 < v.detail["first_contact"]["time"] < 0.4
    assert v.margin == -v.detail["deepest_penetration"]["depth"] <= 0


def test_contact_events_count_stretches_not_samples():
    m = Monitor(n=3, L=1.0, g_edges=np.zeros((0, 2)), R=None, r0=None, duration=10.0, settle_time=5.0,
                region_tolerance=0.1, bound=1e9, stage_spacing=0.005)  # RK4 at 10 ms: stages 5 ms apart
    stages = [0.0, 0.005, 0.005, 0.01]  # RK4's four stages of a step at t = 0
    rows = [(t0 + s, 0, 1, -0.001) for t0 in (1.00, 1.01, 1.02) for s in stages]  # pair 1-2, three steps running
    rows += [(1.04, 0, 1, -0.003)]  # after a step without contact: a second event
    rows += [(1.05, 0, 1, -0.002), (1.06, 0, 1, -0.002)]  # seen at 1.05 and 1.06 but not at 1.055: a third
    rows += [(1.01, 1, 2, -0.0005), (1.01, 1, 2, -0.0004)]  # another pair, two contact points at once: one event
    m.on_contacts(np.array(rows[:6]))
    m.on_contacts(np.array(rows[6:]))  # an event may span two control periods
    m.update(0.0, np.array([[0.0, 0, 0], [3.0, 0, 0], [6.0, 0, 0]]), np.zeros((3, 3)), np.zeros((3, 3)), None)
    v = m.verdicts()["no_collision"]
    assert v.detail["contact_events"] == 5 and not v.passed
    assert v.detail["first_contact"] == {"time": 1.0, "pair": [1, 2]}
    assert v.detail["deepest_penetration"] == {"depth": 0.003, "pair": [1, 2], "time": 1.04}
    assert v.margin == -0.003  # the distances are fine (2 m): the contact decides


def test_without_contact_detection_no_collision_says_so():
    result = _open_loop([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]], [0.0, 0.0, 0.0], 0.5, physics={
        "timestep": 0.01, "control_period": 0.01, "record_period": 0.01, "contacts": False})
    v = result.verdicts["no_collision"]
    assert v.passed and v.detail["contacts_detected"] is False and "hull contacts not detected" in v.summary
