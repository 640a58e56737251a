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

from harness import runner  # noqa: E402


@pytest.fixture(autouse=True)
def no_mujoco_warnings(monkeypatch):
    """Fail any test in which a simulation raised a MuJoCo warning (as Menagerie's model tests do)."""
    created: list[runner.Simulation] = []
    original = runner.Simulation.__init__

    def tracking_init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        created.append(self)

    monkeypatch.setattr(runner.Simulation, "__init__", tracking_init)
    yield
    for sim in created:
        assert sim.warnings() == {}, f"MuJoCo warnings in {sim.scenario.name}: {sim.warnings()}"
