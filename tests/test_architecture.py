"""The controller under test cannot reach the simulator: controllers/ imports neither mujoco nor the harness."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

CONTROLLERS = Path(__file__).resolve().parents[1] / "controllers"
FORBIDDEN = ("mujoco", "dm_control", "harness")


def test_controllers_import_neither_mujoco_nor_harness_internals():
    offenders = []
    for path in sorted(CONTROLLERS.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            elif isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")) in ("__import__", "import_module"):
                offenders.append(f"{path.name}:{node.lineno}: dynamic import")
            offenders += [f"{path.name}:{node.lineno}: {n}" for n in names if n.split(".")[0] in FORBIDDEN]
    assert not offenders, offenders
    assert len(list(CONTROLLERS.rglob("*.py"))) >= 3  # the scan saw the package


def test_importing_every_controller_loads_no_simulator_module():
    modules = [f"controllers.{p.stem}" for p in CONTROLLERS.glob("*.py") if p.stem != "__init__"]
    code = "import sys\n" + "".join(f"import {m}\n" for m in modules) + (
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}]\nprint(bad)\nassert not bad, bad\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=CONTROLLERS.parent)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_judge_imports_nothing_of_the_code_under_test():
    """harness/verdicts.py rests on what the harness measures: importing it loads no module of controllers/."""
    judge = CONTROLLERS.parent / "harness" / "verdicts.py"
    for node in ast.walk(ast.parse(judge.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0:
            assert not (node.module or "").startswith("controllers"), f"verdicts.py:{node.lineno}: {node.module}"
        if isinstance(node, ast.Import):
            assert not any(a.name.startswith("controllers") for a in node.names), f"verdicts.py:{node.lineno}"
    code = ("import sys, harness.verdicts\nbad = sorted(m for m in sys.modules if m.split('.')[0] == 'controllers')\n"
            "assert not bad, bad\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=CONTROLLERS.parent)
    assert result.returncode == 0, result.stdout + result.stderr
