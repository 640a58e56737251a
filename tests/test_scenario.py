"""Scenario files: every bundled one validates, and bad input gets one clear line naming the key."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from harness.resources import bundled_scenarios
from harness.scenario import FIELDS, ScenarioError, fields_markdown, load, parse

README = Path(__file__).resolve().parents[1] / "README.md"

MINIMAL = {
    "duration": 1.0,
    "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
    "controller": {"kind": "open_loop", "segments": [{"start": 0.0, "tau": [1.0, 0.0, 0.0]}]},
}


def _problems(doc) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        parse(doc)
    return info.value.problems


def _with(path: str, value, doc=None):
    doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in (doc or MINIMAL).items()}
    *sections, key = path.split(".")
    table = doc
    for s in sections:
        table = table.setdefault(s, {})
    table[key] = value
    return doc


@pytest.mark.parametrize("name", sorted(bundled_scenarios()))
def test_every_bundled_scenario_is_valid(name):
    scenario = load(bundled_scenarios()[name])
    assert scenario.name == name


ISSUE_EXAMPLE = """
name = "turning-test"
duration = 30.0                 # s
seed = 0
[physics]
timestep = 0.01                 # s
integrator = "RK4"              # MuJoCo integrator: Euler, RK4, implicit, implicitfast
control_period = 0.01           # s, a multiple of timestep
record_period = 0.1             # s, a multiple of control_period
[fleet]
model = "cybership2"
initial_eta = [[0.0, 0.0, 0.0], [5.0, 0.0, 1.57]]   # a row per vessel: x, y (m), psi (rad)
initial_nu = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]]     # optional, default zeros: u, v (m/s), r (rad/s)
[controller]
kind = "open_loop"
segments = [ { start = 0.0, tau = [2.0, 0.0, 0.0] }, { start = 10.0, tau = [2.0, 0.5, 0.3] } ]  # X, Y (N), N (N m)
[disturbance]
kind = "constant"               # none | constant | sinusoidal | gauss_markov
force = [0.5, -0.2, 0.0]        # earth frame: Fx, Fy (N), Mz (N m)
"""


def test_the_issue_example_keys_work_as_written(tmp_path):
    path = tmp_path / "example.toml"
    path.write_text(ISSUE_EXAMPLE)
    s = load(path)
    assert s.name == "turning-test"
    assert (s.duration, s.seed, s.physics.timestep, s.physics.integrator) == (30.0, 0, 0.01, "RK4")
    assert (s.physics.control_period, s.physics.record_period) == (0.01, 0.1)
    np.testing.assert_array_equal(s.fleet.initial_eta, [[0.0, 0.0, 0.0], [5.0, 0.0, 1.57]])
    np.testing.assert_array_equal(s.fleet.initial_nu, [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]])
    assert s.controller.params["segments"] == [(0.0, [2.0, 0.0, 0.0]), (10.0, [2.0, 0.5, 0.3])]
    np.testing.assert_array_equal(s.disturbance.params["force"], [0.5, -0.2, 0.0])


def test_the_closed_loop_keys_work_as_written():
    s = load(bundled_scenarios()["paper_2014"])
    assert (s.fleet.collision_distance, s.fleet.danger_radius, s.fleet.communication_radius) == (1.255, 2.0, 3.0)
    assert s.target.kind == "sinusoid"
    assert {k: s.target.params[k] for k in ("radius", "speed", "amplitude", "omega")} == {
        "radius": 5.0, "speed": 1.0, "amplitude": 20.0, "omega": 0.1}
    assert s.target.params["start"] == [0.0, 0.0]
    assert s.controller.kind == "region_tracking" and s.controller.params["potentials"] == "smooth"
    assert s.fleet.n == 8 and s.duration >= 120.0


def test_defaults_fill_what_a_file_leaves_out():
    s = parse(MINIMAL)
    assert s.physics.control_period == s.physics.timestep == 0.01
    assert s.disturbance.kind == "none"
    np.testing.assert_array_equal(s.fleet.initial_nu, np.zeros((1, 3)))


@pytest.mark.parametrize(
    "doc, expected",
    [
        (_with("duraton", 3.0), r"^duraton: unknown key \(did you mean 'duration'\?\)$"),
        (_with("physics.timestpe", 0.01), r"^physics\.timestpe: unknown key \(did you mean 'timestep'\?\)$"),
        (_with("fleet.initial_eta", [[0, 0, 0], [0, 0, 0], [1, 2, 3], [1, 2]]), r"^fleet\.initial_eta\[3\]: expected 3 numbers"),
        (_with("fleet.initial_eta", [[0, 0, "x"]]), r"^fleet\.initial_eta\[0\]: expected 3 numbers"),
        (_with("physics.integrator", "rk4"), r"^physics\.integrator: must be one of .* \(did you mean 'RK4'\?\)$"),
        (_with("physics.timestep", -0.01), r"^physics\.timestep: must be > 0 \(s\)"),
        (_with("physics.timestep", "0.01"), r"^physics\.timestep: expected a finite number \(s\)"),
        (_with("physics.record_period", 0.015), r"^physics\.record_period: must be a positive multiple of physics\.control_period"),
        (_with("duration", 0.005), r"^duration: must be a positive multiple of physics\.control_period"),
        (_with("controller.segments", [{"start": 2.0, "tau": [0, 0, 0]}, {"start": 1.0, "tau": [0, 0, 0]}]),
         r"^controller\.segments\[1\]\.start: segments must be in increasing order"),
        (_with("controller.segments", [{"start": 0.0, "tua": [0, 0, 0]}]), r"^controller\.segments\[0\]\.tua: unknown key \(did you mean 'tau'\?\)$"),
        (_with("disturbance.force", [1, 2, 3]), r"^disturbance\.force: not used with kind = 'none'"),
        (_with("disturbance.kind", "constant"), r"^disturbance\.force: missing"),
        (_with("fleet.initial_nu", [[0, 0, 0], [0, 0, 0]]), r"^fleet\.initial_nu: expected 1 rows"),
        ({k: v for k, v in MINIMAL.items() if k != "controller"}, r"^controller: missing section \[controller\]$"),
        ({k: v for k, v in MINIMAL.items() if k != "duration"}, r"^duration: missing"),
        ({**MINIMAL, "controller": {"kind": "region_tracking"}}, r"^target: missing section \[target\], which controller\.kind = 'region_tracking' needs$"),
        (_with("target.path", "spiral", _with("target.radius", 5.0)), r"^target\.path: must be one of"),
        (_with("target.amplitude", 3.0, _with("target.path", "line", _with("target.radius", 5.0))),
         r"^target\.amplitude: not used with path = 'line'"),
        (_with("target.speed", 0.0, _with("target.path", "sinusoid", _with("target.radius", 5.0))), r"^target\.speed: a sinusoid needs speed != 0"),
        (_with("target.path", "circle", _with("target.radius", 5.0)), r"^target\.path_radius: missing"),
        (_with("fleet.danger_radius", 1.0), r"^fleet\.danger_radius: must exceed the collision distance L = 1\.255"),
        (_with("fleet.communication_radius", 1.5), r"^fleet\.communication_radius: must exceed the danger radius r = 2\.0"),
        (_with("controller.k1", 1.0), r"^controller\.k1: not used with kind = 'open_loop'"),
        (_with("controller.sigma", 0.1, _with("controller.kind", "backstepping", _with("target.path", "stationary", _with("target.radius", 5.0)))),
         r"^controller\.sigma: not used with kind = 'backstepping' \(only with 'region_tracking'\)$"),
    ],
)
def test_bad_input_gets_one_line_naming_the_key(doc, expected):
    problems = _problems(doc)
    assert any(re.search(expected, p) for p in problems), problems
    assert all("\n" not in p for p in problems)


def test_a_file_that_is_not_toml_or_does_not_exist_gets_the_same_treatment(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = = 3\n")
    with pytest.raises(ScenarioError, match=r"bad\.toml: not valid TOML"):
        load(bad)
    with pytest.raises(ScenarioError, match=r"missing\.toml: no such file"):
        load(tmp_path / "missing.toml")


def test_readme_documents_every_field_with_unit_and_default():
    text = README.read_text()
    assert fields_markdown() in text, "README's field table is stale: paste the output of 'cybership-harness fields'"
    for f in FIELDS:
        assert f"`{f.key}`" in text


def test_the_lattice_family_is_sized_on_the_command_line_and_its_region_scales():
    import math

    from harness.neighbours import components, pairs_within

    s = load(bundled_scenarios()["lattice"], vessels=100)
    assert s.fleet.n == 100
    np.testing.assert_allclose(s.fleet.initial_eta.mean(axis=0), [0.0, 0.0, 0.0], atol=1e-12)
    assert s.target.params["radius"] == pytest.approx(1.8 * math.sqrt(100 / math.pi) + 3.0)
    links = pairs_within(s.fleet.initial_eta[:, :2], s.fleet.communication_radius)
    assert len(components(100, links)) == 1  # the communication graph is connected (Assumption 2)
    d = np.linalg.norm(s.fleet.initial_eta[:, :2], axis=1)
    assert d.max() + s.fleet.communication_radius <= s.target.params["radius"] + 1.8  # room for the fleet


@pytest.mark.parametrize(
    "fleet, target_radius, expected",
    [
        ({"initial_eta": [[0, 0, 0]], "lattice": {"count": 4}}, 5.0, r"give exactly one of fleet\.initial_eta and fleet\.lattice"),
        ({"initial_eta": [[0, 0, 0]]}, "auto", r'target\.radius: "auto" needs fleet\.lattice'),
        ({"lattice": {"count": 0}}, 5.0, r"fleet\.lattice\.count: expected an integer >= 1"),
        ({"lattice": {"count": 4, "spaceing": 2.0}}, 5.0, r"fleet\.lattice\.spaceing: unknown key \(did you mean 'spacing'\?\)"),
    ],
)
def test_lattice_errors(fleet, target_radius, expected):
    doc = {"duration": 1.0, "fleet": fleet, "target": {"radius": target_radius, "path": "stationary"},
           "controller": {"kind": "region_tracking"}}
    assert any(re.search(expected, p) for p in _problems(doc)), _problems(doc)
