"""The front door and the docs' code: the README is short and its quick start is what CI runs; the docs' example
controllers run and pass (or fail) as the page says; the tables of the plugin API's fields name every field; every
page the site lists exists."""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import json
import re
import shlex
import sys
from pathlib import Path

import pytest

from controllers import base
from harness.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
YOUR_CONTROLLER = ROOT / "docs" / "your-controller.md"


def test_the_readme_is_a_front_door_of_at_most_300_lines():
    assert len(README.read_text().splitlines()) <= 300


def test_the_readme_quick_start_is_the_two_commands_ci_runs():
    text = README.read_text()
    block = re.search(r"## Quick start\n\n```bash\n(.*?)```", text, re.S)
    assert block, "the README has a Quick start section with one bash block"
    commands = block.group(1).strip().splitlines()
    assert commands == ["pip install -e '.[test]' && cybership-harness run", "pytest"]
    ci = (ROOT / ".ci" / "run").read_text()
    for command in commands:
        assert re.search(rf"(?m)^{re.escape(command)}$", ci), f".ci/run does not run {command!r}"


def test_every_page_in_the_sites_nav_exists_and_every_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text().split("\nnav:\n", 1)[1].split("\n\n", 1)[0]
    listed = set(re.findall(r":\s*([\w/.-]+\.md)\s*$", nav, re.M))
    pages = {str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md")}
    assert listed == pages, (sorted(listed - pages), sorted(pages - listed))


def test_the_docs_example_controller_runs_and_passes_as_the_page_says(tmp_path, capsys):
    """docs/your-controller.md shows docs/examples/seek_region.py and the scenario beside it: the file that runs."""
    code = main(["run", str(ROOT / "docs" / "examples" / "seek_region.toml"), "--out", str(tmp_path / "r"),
                 "--no-recording", "--check-information-structure"])
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert code == 0 and summary["passed"], summary["verdicts"]
    assert set(summary["verdicts"]) == {"no_collision", "connectivity", "region_tracking", "bounded",
                                        "information_structure"}
    assert summary["controller"]["params"] == {"kp": 0.5, "kd": 1.5, "repulsion": 0.2}  # its declared default too


def minimal_controller_section() -> tuple[str, list[str], dict[str, dict[str, tuple[bool, float]]]]:
    """The page's opening example: the code of its first python block (marked ``# docs: minimal controller``), the
    command of the bash block after it, and its table of verdicts, {column header: {claim: (passed, margin)}}."""
    text = YOUR_CONTROLLER.read_text()
    section = text.split("\n## A minimal controller that runs\n", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert code.startswith("# docs: minimal controller\n"), "the page opens with the minimal controller"
    command = shlex.split(re.search(r"```bash\n(.*?)\n```", section, re.S).group(1))
    table = [line for line in section.splitlines() if line.startswith("| ")]
    headers = [cell.strip() for cell in table[0].strip("|").split("|")][1:]
    claims: dict[str, dict[str, tuple[bool, float]]] = {header: {} for header in headers}
    for line in table[1:]:
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        claim = cells[0].strip("`")
        for header, cell in zip(headers, cells[1:]):
            result = re.match(r"(PASS|FAIL), ([+-]\d+\.\d+) (m|x|Np)\b", cell)
            assert result, f"{claim}: {cell!r} does not start 'PASS, +0.123 m' or 'FAIL, -0.123 Np'"
            claims[header][claim] = (result[1] == "PASS", float(result[2]))
    return code, command, claims


def test_the_controller_page_opens_with_the_minimal_controller_and_its_command():
    text = YOUR_CONTROLLER.read_text()
    title, intro, rest = text.split("\n\n", 2)
    assert title == "# Your controller" and len(re.findall(r"\.(?:\s|$)", intro)) <= 2, intro
    assert rest.startswith("## A minimal controller that runs\n\n```python\n# docs: minimal controller\n")
    code, command, claims = minimal_controller_section()
    assert command[:2] == ["cybership-harness", "run"] and "paper_2014" in command
    assert len(code.strip().splitlines()) <= 40, "the minimal controller stays short"
    assert "import mujoco" not in code and "harness" not in code, "it imports only controllers.base"
    assert list(claims)[0] == "`my_law:make` as written"


@pytest.fixture
def my_law_folder(tmp_path, monkeypatch):
    """tmp_path as the current folder, holding the page's minimal controller as the module its command names."""
    code, command, _ = minimal_controller_section()
    module = command[command.index("--controller") + 1].split(":")[0]
    (tmp_path / f"{module}.py").write_text(code)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))  # the registry appends the current folder: put it back after
    sys.modules.pop(module, None)
    importlib.invalidate_caches()
    yield tmp_path
    sys.modules.pop(module, None)


def test_the_minimal_controller_runs_on_the_paper_scenario_as_its_table_says(my_law_folder):
    """docs/your-controller.md's opening block, saved as the page says, run with the page's command (and with each
    column's ``--param``): every claim it judges, passed or failed, and each margin, as in the page's table."""
    _, command, claims = minimal_controller_section()
    assert [name for name in claims["`my_law:make` as written"]] == ["no_collision", "connectivity",
                                                                     "region_tracking", "bounded"]
    assert claims["`my_law:make` as written"]["no_collision"][0], "the page's minimal controller passes no_collision"
    for k, (header, expected) in enumerate(claims.items()):
        extra = shlex.split(m[1]) if (m := re.search(r"`(--param [^`]+)`", header)) else []
        out = my_law_folder / f"run{k}"
        checks = ["--check-information-structure"] if not extra else []  # the page: it is decentralised
        code = main(command[1:] + extra + checks + ["--out", str(out), "--no-recording"])
        verdicts = json.loads((out / "summary.json").read_text())["verdicts"]
        measured = {name: (v["passed"], v["margin"]) for name, v in verdicts.items()}
        if checks:
            assert measured.pop("information_structure")[0], verdicts["information_structure"]
        # the page's margins are the measured ones to the last digit shown (a little slack for a rounding edge)
        assert measured == {claim: (passed, pytest.approx(margin, abs=6e-4))
                            for claim, (passed, margin) in expected.items()}, (header, measured)
        assert code == (0 if all(passed for passed, _ in expected.values()) else 1)


def public_names(cls) -> set[str]:
    """A class's fields, properties and public methods: what a controller can read of it."""
    names = {f.name for f in dataclasses.fields(cls)}
    return names | {name for name, value in vars(cls).items()
                    if not name.startswith("_") and (isinstance(value, property) or callable(value))}


def test_the_declared_field_tables_name_exactly_every_field_of_the_plugin_api():
    """controllers.base.INTERFACE_FIELDS, the docs' tables: a row per field, property and method of each class it
    covers (a new field without a row fails), with a shape, a unit and a meaning that fit in a Markdown table."""
    covered = set(base.INTERFACE_FIELDS)
    assert {"Observations", "TargetState", "Observation", "Neighbour", "ControllerContext", "NominalModel"} <= covered
    for name, (access, rows) in base.INTERFACE_FIELDS.items():
        cls = getattr(base, name)
        declared = [row[0].split("(")[0] for row in rows]
        assert len(declared) == len(set(declared)), f"{name}: a field twice"
        assert set(declared) == public_names(cls), (name, sorted(set(declared) ^ public_names(cls)))
        assert access.endswith("."), access
        for row in rows:
            assert len(row) == 4 and all(row) and not any("|" in cell for cell in row), (name, row)


def test_the_controller_page_shows_every_declared_field_table_and_no_hand_written_copy():
    text = YOUR_CONTROLLER.read_text()
    shown = re.findall(r"^<!-- generated: interface-fields (\w+) -->$", text, re.M)
    assert sorted(shown) == sorted(base.INTERFACE_FIELDS), "each declared table once on the page"
    assert not re.search(r"^\| `(obs|context)\.", text, re.M), "a hand-written table of the fields beside them"
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)  # the MkDocs hook that renders them
    table = hooks.interface_fields("TargetState").splitlines()
    assert table[0] == "| `obs.target.` | shape | unit | meaning |"
    assert "| `radius` | - | m | r0, the region's radius |" in table
