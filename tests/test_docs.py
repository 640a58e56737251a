"""The front door and the docs' code: the README is short and its quick start is what CI runs; the docs' example
controller runs and passes as the page says; every page the site lists exists."""

from __future__ import annotations

import json
import re
from pathlib import Path

from harness.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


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
