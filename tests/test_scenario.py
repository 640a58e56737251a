"""Scenario files: every bundled one validates, and bad input gets one clear line naming the key."""

from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np
import pytest

from harness.resources import bundled_scenarios
from harness.scenarios.fields import FIELDS
from harness.scenarios.registry import parameters_markdown
from harness.scenarios.schema import default_text
from harness.scenarios.scenario import ScenarioError, load, parse

ROOT = Path(__file__).resolve().parents[1]

MINIMAL = {
    "duration": 1.0,
    "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
    "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [1.0, 0.0, 0.0]}]}},
}


def _problems(doc) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        parse(doc)
    return info.value.problems


def _with(path: str, value, doc=None):
    doc = copy.deepcopy(doc or MINIMAL)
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
[controller.params]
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
        (_with("physics.control_period", 0.025), r"^physics\.control_period: must be a positive multiple of physics\.timestep"),
        (_with("physics.control_period", 0.005), r"^physics\.control_period: must be a positive multiple of physics\.timestep"),
        (_with("fleet.thrust_limits", [2.0, 0.0, 1.0]), r"^fleet\.thrust_limits: every limit must be > 0"),
        (_with("fleet.thrust_limits", [2.0, 1.0]), r"^fleet\.thrust_limits: expected 3 numbers"),
        (_with("fleet.initial_eta", []), r"^fleet\.initial_eta: expected a non-empty list of rows of 3 numbers"),
        (_with("fleet.initial_eta", [[0, 0, float("inf")]]), r"^fleet\.initial_eta\[0\]: expected finite numbers"),
        (_with("disturbance.period", 0.015, _with("disturbance.kind", "gauss_markov", _with("disturbance.sigma", [1, 1, 1], _with("disturbance.time_constant", 1.0)))),
         r"^disturbance\.period: must be a positive multiple of physics\.timestep"),
        (_with("controller.params.segments", [{"start": 2.0, "tau": [0, 0, 0]}, {"start": 1.0, "tau": [0, 0, 0]}]),
         r"^controller\.params\.segments\[1\]\.start: segments must be in increasing order"),
        (_with("controller.params.segments", [{"start": [1.0], "tau": [0, 0, 0]}]),  # found by the fuzz test
         r"^controller\.params\.segments\[0\]\.start: expected a time >= 0 \(s\), got \[1\.0\]$"),
        (_with("controller.params.segments", [{"start": 0.0, "tua": [0, 0, 0]}]), r"^controller\.params\.segments\[0\]\.tua: unknown key \(did you mean 'tau'\?\)$"),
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
        (_with("controller.params.k1", 1.0), r"^controller\.params\.k1: not a parameter of kind 'open_loop' \(controllers"
         r"\.open_loop:open_loop\) \(it takes: segments\)$"),
        (_with("controller.params.sigma", 0.1, _with("controller.kind", "backstepping", _with("controller.params", {}, _with("target.path", "stationary", _with("target.radius", 5.0))))),
         r"^controller\.params\.sigma: not a parameter of kind 'backstepping' .* \(did you mean 'k1'\?\)|^controller\.params\.sigma: not a parameter of kind 'backstepping'"),
        (_with("controller.k2", 5.0, _with("controller.kind", "region_tracking", _with("controller.params", {}, _with("target.path", "stationary", _with("target.radius", 5.0))))),
         r"^controller\.k2: moved: a controller's parameters are in \[controller\.params\] now; write controller\.params\.k2 "
         r"\(see: cybership-harness controllers --params region_tracking\)$"),
        (_with("controller.params.k2", -1.0, _with("controller.kind", "region_tracking", _with("controller.params", {}, _with("target.path", "stationary", _with("target.radius", 5.0))))),
         r"^controller\.params\.k2: must be > 0 \(1/s\), got -1\.0$"),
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


def _docs_hooks():
    import importlib.util

    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_docs_field_table_is_generated_from_the_field_table():
    """docs/scenarios.md holds a marker, not a copy: the site's hook puts fields_markdown() there when it builds,
    so the page cannot drift from the schema. Every field is on the page, with its unit and default."""
    class Page:
        class file:
            src_uri = "scenarios.md"

    source = (ROOT / "docs" / "scenarios.md").read_text()
    assert "<!-- generated: scenario-fields -->" in source and "| `fleet.initial_eta`" not in source
    built = _docs_hooks().on_page_markdown(source, Page, None, None)
    assert "<!-- generated:" not in built
    for f in FIELDS:
        rows = [line for line in built.splitlines() if line.startswith(f"| `{f.key}`")]
        assert len(rows) == 1, f.key
        cells = [c.replace("\\|", "|") for c in rows[0][2:-2].split(" | ")]
        assert cells[2] == (f.unit or "-") and cells[3] == default_text(f), (f.key, cells)


def test_the_docs_parameter_tables_are_generated_from_the_declarations():
    class Page:
        class file:
            src_uri = "controllers.md"

    source = (ROOT / "docs" / "controllers.md").read_text()
    built = _docs_hooks().on_page_markdown(source, Page, None, None)
    for kind in ("open_loop", "region_tracking", "backstepping"):
        assert f"<!-- generated: controller-parameters {kind} -->" in source
        assert parameters_markdown(kind).splitlines()[2] in built  # the table's header row, as the code writes it
    assert "| `adaptation_gain` | float | - | 5000.0 | Gamma of eq. (35) |" in built


def test_the_lattice_family_is_sized_on_the_command_line_and_its_region_scales():
    import math

    from harness.truth.geometry import components, pairs_within

    s = load(bundled_scenarios()["lattice"], vessels=100)
    assert s.fleet.n == 100
    np.testing.assert_allclose(s.fleet.initial_eta.mean(axis=0), [0.0, 0.0, 0.0], atol=1e-12)
    # max(spacing 1.8, r = 2) sqrt(N / pi) + R: an area r^2 per vessel (all can sit outside each other's r), plus R
    assert s.target.params["radius"] == pytest.approx(2.0 * math.sqrt(100 / math.pi) + 3.0)
    assert not s.warnings  # clear of the Assumption 5 tiers: (sqrt(N) - 1) r / 2 = 9 m < 14.3 m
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


# --- conditions across fields ---------------------------------------------------------------------------------------

PAPER_L = 1.255


def _closed_loop(eta, radius=5.0, **fleet):
    return {"duration": 1.0, "fleet": {"initial_eta": eta, "communication_radius": 3.0, **fleet},
            "target": {"radius": radius, "path": "stationary"}, "controller": {"kind": "region_tracking"}}


def test_a_pair_that_starts_within_L_is_named_with_its_distance():
    eta = [[0, 0, 0], [2.0, 0, 0], [2.0, 0.9, 1.0], [4.0, 0, 0]]  # vessels 2 and 3 (rows 1, 2) are 0.9 m apart
    problems = _problems(_closed_loop(eta))
    assert problems == [
        "fleet.initial_eta[1], fleet.initial_eta[2]: vessels 2 and 3 start 0.900 m apart, not more than the collision "
        "distance L = 1.255 m (eq. (9))"]
    # exactly L apart is a collision too (eq. (9) needs ||q_ij|| > L); just beyond it is valid
    assert _problems(_closed_loop([[0, 0, 0], [PAPER_L, 0, 0]]))[0].startswith("fleet.initial_eta[0], fleet.initial_eta[1]")
    parse(_closed_loop([[0, 0, 0], [PAPER_L + 1e-9, 0, 0]]))


def test_the_spacing_check_holds_for_open_loop_runs_and_lattices_too():
    problems = _problems(_with("fleet.initial_eta", [[0, 0, 0], [0.5, 0.5, 0]]))
    assert problems[0].startswith("fleet.initial_eta[0], fleet.initial_eta[1]: vessels 1 and 2 start 0.707 m apart")
    doc = {"duration": 1.0, "fleet": {"lattice": {"count": 9, "spacing": 1.0}, "communication_radius": 3.0},
           "target": {"radius": "auto", "path": "stationary"}, "controller": {"kind": "region_tracking"}}
    problems = _problems(doc)
    assert problems[0].startswith("fleet.lattice.spacing: vessels 1 and 2 start 1.000 m apart")
    assert problems[-1] == "fleet.lattice.spacing: and 7 more pairs within L"  # 12 lattice edges, 5 named


def test_a_disconnected_initial_graph_names_its_components():
    eta = [[0, 0, 0], [2.5, 0, 0], [10, 0, 0], [12.5, 0, 0], [12.5, 2.5, 0], [30, 0, 0]]
    problems = _problems(_closed_loop(eta, radius=20.0))
    assert problems == [
        "fleet.initial_eta: the initial communication graph (links within R = 3.0 m) is not connected (Assumption 2): "
        "3 components, vessels {1, 2}, {3, 4, 5}, {6}"]
    # the links are those within R (eq. (5)): vessel 3 just beyond R from vessel 2 is cut off, just inside is linked
    assert "2 components, vessels {1, 2}, {3}" in _problems(_closed_loop(eta[:2] + [[5.5 + 1e-6, 0, 0]], radius=20.0))[0]
    parse(_closed_loop(eta[:2] + [[5.5 - 1e-6, 0, 0]], radius=20.0))
    both = _problems(_closed_loop(eta[:2] + [[5.5, 0, 0], [30, 0, 0]], radius=20.0))  # at R, and cut off: both said
    assert len(both) == 2 and "exactly R" in both[0] and "2 components, vessels {1, 2, 3}, {4}" in both[1]
    # exactly R apart: linked by eq. (5), but on the connectivity barrier, where the potential is infinite
    assert _problems(_closed_loop(eta[:2] + [[5.5, 0, 0]], radius=20.0)) == [
        "fleet.initial_eta[1], fleet.initial_eta[2]: vessels 2 and 3 start exactly R = 3.0 m apart: eq. (5) links them, "
        "and the connectivity potential of eq. (10) is infinite there (move them closer or farther)"]


def test_an_open_loop_fleet_needs_no_links():
    s = load(bundled_scenarios()["turning"])  # two vessels 12 m apart, no communication radius
    assert s.fleet.n == 2 and not s.warnings


def test_a_region_too_small_for_the_fleet_is_an_error_and_a_tight_one_a_warning():
    import math

    eta = [[2.0 * (k % 3), 2.0 * (k // 3), 0.0] for k in range(8)]  # 8 vessels, 2 m apart
    need_L = (math.sqrt(8) - 1) * PAPER_L / 2  # 1.147 m: 8 discs of diameter L in a disc of radius r0 + L/2
    need_r = (math.sqrt(8) - 1) * 2.0 / 2  # 1.828 m: the same for the danger radius r = 2 m
    problems = _problems(_closed_loop(eta, radius=need_L - 1e-3))
    assert problems == [f"target.radius: r0 = {need_L - 1e-3!r} m cannot hold 8 vessels more than L = 1.255 m apart "
                        f"(Assumption 5): it needs r0 >= (sqrt(N) - 1) L / 2 = 1.147 m"]
    s = parse(_closed_loop(eta, radius=need_L + 1e-3))
    assert len(s.warnings) == 1 and s.warnings[0].startswith(
        f"target.radius: r0 = {need_L + 1e-3!r} m cannot hold 8 vessels outside each other's danger radius r = 2.0 m")
    assert "1.828 m" in s.warnings[0]
    assert parse(_closed_loop(eta, radius=need_r + 1e-3)).warnings == ()


def test_the_cli_prints_the_warning_and_the_summary_keeps_it(tmp_path):
    import json
    import subprocess
    import sys

    eta = [[2.0 * (k % 3), 2.0 * (k // 3), 0.0] for k in range(8)]
    path = tmp_path / "tight.toml"
    path.write_text(f"duration = 0.02\n[fleet]\ninitial_eta = {eta}\ncommunication_radius = 3.0\n"
                    "[target]\nradius = 1.5\npath = \"stationary\"\n[controller]\nkind = \"backstepping\"\n")
    run = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(path), "--out", str(tmp_path / "out"),
                          "--no-recording"], capture_output=True, text=True)
    assert run.returncode in (0, 1, 3), run.stderr
    warnings = [line for line in run.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "danger radius" in warnings[0] and "Traceback" not in run.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["scenario_warnings"] == [warnings[0].split(": ", 2)[2]]


def test_nothing_in_a_scenario_is_evaluated(tmp_path, monkeypatch):
    """Expressions where numbers belong are refused as text, and are never run (the sentinel file stays absent)."""
    monkeypatch.chdir(tmp_path)
    payload = "__import__('pathlib').Path('SENTINEL').touch() or 1.0"
    path = tmp_path / "expr.toml"
    path.write_text(f'duration = "{payload}"\n[physics]\ntimestep = "1e-3"\n[fleet]\ninitial_eta = [[0, 0, "2*3"]]\n'
                    '[controller]\nkind = "open_loop"\n[controller.params]\nsegments = [{ start = 0.0, tau = ["1+1", 0, 0] }]\n')
    with pytest.raises(ScenarioError) as info:
        load(path)
    keys = sorted(p.split(":")[0] for p in info.value.problems)
    assert keys == ["controller.params.segments[0].tau", "duration", "fleet.initial_eta[0]", "physics.timestep"], keys
    assert not (tmp_path / "SENTINEL").exists()


def test_the_harness_has_no_eval():
    import ast

    root = Path(__file__).resolve().parents[1]
    for source in sorted((root / "harness").glob("*.py")) + sorted((root / "controllers").glob("*.py")):
        for node in ast.walk(ast.parse(source.read_text())):
            if isinstance(node, ast.Call):  # the builtins by name (re.compile is fine), and ast.literal_eval
                builtin = isinstance(node.func, ast.Name) and node.func.id in ("eval", "exec", "compile")
                literal = isinstance(node.func, ast.Attribute) and node.func.attr == "literal_eval"
                assert not (builtin or literal), f"{source.name}:{node.lineno} evaluates text"
