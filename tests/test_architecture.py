"""The architecture, enforced: the harness's packages import only downwards, nothing imports in a cycle, the judge
imports nothing of the code under test, and the code under test cannot reach the simulator.

The layer order (lowest first) is :data:`LAYERS`; ``docs/architecture.md`` draws it. A module may import its own
package and any package below it, never one above: a new upward import fails
:func:`test_every_import_goes_down_the_layer_order` with the module, the line and both layers.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HARNESS = ROOT / "harness"
CONTROLLERS = ROOT / "controllers"
FORBIDDEN = ("mujoco", "dm_control", "harness")

#: The harness's packages, lowest first. Each may import those before it.
LAYERS = (
    ("harness.resources", "harness.files", "harness.tracebacks"),  # the package's data; atomic files; user tracebacks
    ("harness.truth",),  # the truth model: parameters, MJCF, hydrodynamics, thrusters, water, the Simulation
    ("harness.judge",),  # verdicts on what the harness measured
    ("harness.scenarios",),  # scenario files: the schema, the fields, the controller registry, the target
    ("harness.loop",),  # the closed loop: the environment, the information structure and links, the runner
    ("harness.outputs",),  # run folders, recordings, figures, JUnit, progress, results read back
    ("harness.campaigns",),  # campaigns on Dask, falsification, the convergence study
    ("harness.cli",),  # the command
)
#: The code under test's interface, which the harness may import: the plugin API.
INTERFACE = "controllers.base"
#: Where the harness imports a bundled controller's own code, and why (nothing else may).
BUNDLED_CODE_ALLOWED = {
    "harness.outputs.plots": "fig_potentials.png draws the paper's potentials (eqs. (8)-(10)) as a figure of the "
                             "controller's design, never as a verdict",
}
#: Packages that import nothing of controllers/, not even its interface.
NO_CONTROLLERS = ("harness.truth", "harness.judge")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """Every module ``path`` imports, anywhere in it (deferred imports in functions too), with its line."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.append((node.lineno, base))
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names]  # `from harness import loop`
    return out


def _layer(module: str) -> int | None:
    for rank, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return rank
    return None


def _harness_modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(HARNESS.rglob("*.py"))}


def upward_imports(modules: dict[str, Path]) -> list[str]:
    """Each import of a higher layer by a lower one, as ``module:line imports target (layer a -> layer b)``. What
    the package root itself offers (``from harness import load_run``) is above every layer."""
    found = []
    for name, path in modules.items():
        own = _layer(name)
        if own is None:
            continue  # harness/__init__.py: the package's map, above every layer
        for line, target in _imports(path):
            theirs = _layer(target)
            if theirs is None and target.startswith("harness.") and target.count(".") == 1:
                found.append(f"{name}:{line} imports {target} (the package root's, above every layer)")
            elif theirs is not None and theirs > own:
                found.append(f"{name}:{line} imports {target} ({LAYERS[own][0]} is below {LAYERS[theirs][0]})")
    return found


def test_every_harness_module_is_in_a_layer():
    unplaced = [m for m in _harness_modules() if m != "harness" and _layer(m) is None]
    assert not unplaced, f"modules in no layer of LAYERS: {unplaced}"


def test_every_import_goes_down_the_layer_order():
    offenders = upward_imports(_harness_modules())
    assert not offenders, "\n".join(offenders)


def test_the_layer_check_fails_on_an_upward_import(tmp_path):
    """The check itself can fail: a judge module that imports the closed loop is reported, with its line."""
    fake = tmp_path / "harness" / "judge" / "cheat.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("import numpy\n\n\ndef peek():\n    from harness.loop.runner import execute\n")
    global ROOT
    saved, ROOT = ROOT, tmp_path
    try:
        found = upward_imports({"harness.judge.cheat": fake})
    finally:
        ROOT = saved
    assert found == ["harness.judge.cheat:5 imports harness.loop.runner (harness.judge is below harness.loop)",
                     "harness.judge.cheat:5 imports harness.loop.runner.execute (harness.judge is below harness.loop)"]
    fake.write_text("from harness import load_run\n")  # through the package root's lazy attribute
    saved, ROOT = ROOT, tmp_path
    try:
        found = upward_imports({"harness.judge.cheat": fake})
    finally:
        ROOT = saved
    assert found == ["harness.judge.cheat:1 imports harness.load_run (the package root's, above every layer)"]


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), and modules that import themselves."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph.get(v, ()):
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_module_imports_in_a_cycle():
    """Over every import, deferred ones too: a cycle hidden in a function is still a cycle of the design."""
    modules = _harness_modules()
    graph = {}
    for name, path in modules.items():
        targets = set()
        for _, target in _imports(path):
            while target and target not in modules:  # `from harness.truth import native`: the module, else its package
                target = target.rpartition(".")[0]
            if target and target != name and not (path.name == "__init__.py" and target.startswith(name)):
                if not modules[target].name == "__init__.py":
                    targets.add(target)
        graph[name] = targets
    assert _cycles(graph) == []
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]  # the check can fail


def test_the_harness_imports_only_the_interface_of_the_code_under_test():
    """No harness module imports a bundled controller's code (the registry loads a controller by its entry point,
    at run time); the truth model and the judge import nothing of controllers/ at all."""
    offenders = []
    for name, path in _harness_modules().items():
        for line, target in _imports(path):
            if target.split(".")[0] != "controllers" or target == "controllers":
                continue
            strict = any(name == p or name.startswith(p + ".") for p in NO_CONTROLLERS)
            if strict or not (target == INTERFACE or target.startswith(INTERFACE + ".")) and name not in BUNDLED_CODE_ALLOWED:
                offenders.append(f"{name}:{line} imports {target}")
    assert not offenders, "\n".join(offenders)


def test_importing_the_judge_and_the_truth_model_loads_nothing_of_the_code_under_test():
    """Transitively, at run time: every module of harness.judge and harness.truth imported, no module of
    controllers/ is loaded."""
    modules = [m for m in _harness_modules() if m.startswith(("harness.judge", "harness.truth"))]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in modules)
            + "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'controllers')\nassert not bad, bad\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                            env={**os.environ, "MUJOCO_GL": "disable"})
    assert result.returncode == 0, result.stdout + result.stderr
    assert len(modules) >= 10  # the scan saw both packages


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
