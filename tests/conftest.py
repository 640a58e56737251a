"""Shared test setup: headless MuJoCo, no files in the home folder, and no MuJoCo warning in any test."""

from __future__ import annotations

import os
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("MESA_SHADER_CACHE_DISABLE", "true")
_xdg = tempfile.mkdtemp(prefix="cybership-xdg-")
for _var in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME"):
    os.environ.setdefault(_var, os.path.join(_xdg, _var.lower()))

import pytest  # noqa: E402

from harness.truth import physics  # noqa: E402
from harness.loop import runner
from harness.loop.controller import make_controller  # noqa: E402


@pytest.fixture(autouse=True)
def no_mujoco_warnings(monkeypatch):
    """Fail any test in which a simulation raised a MuJoCo warning (as Menagerie's model tests do)."""
    created: list[physics.Simulation] = []
    original = physics.Simulation.__init__

    def tracking_init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        created.append(self)

    monkeypatch.setattr(physics.Simulation, "__init__", tracking_init)
    yield
    for sim in created:
        assert sim.warnings() == {}, f"MuJoCo warnings in {sim.scenario.name}: {sim.warnings()}"


@pytest.fixture(scope="session")
def paper_result():
    """The paper scenario on the full physics (about a minute), run once per test session.

    Returns (RunResult, W norms (steps, N)): ||W_hat|| of every vessel recorded at every control step.
    """
    import numpy as np

    from harness.resources import bundled_scenarios
    from harness.scenarios.scenario import load

    scenario = load(bundled_scenarios()["paper_2014"])
    ctrl = make_controller(scenario).controller
    norms = []
    original = ctrl.act

    def act(obs):
        tau = original(obs)
        norms.append(ctrl.diagnostics.w_norm.copy())
        return tau

    ctrl.act = act
    result = runner.execute(scenario, ctrl)
    assert result.simulation.warnings() == {}
    return result, np.array(norms)
