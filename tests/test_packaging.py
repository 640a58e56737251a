"""A non-editable install works: models and bundled scenarios travel inside the wheel as package data.

The wheel is built without build isolation and without an index (hatchling comes with the test extra): no network.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow  # a wheel build


def test_the_wheel_carries_models_and_scenarios_and_runs_outside_the_checkout(tmp_path):
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "--quiet", "-w", str(tmp_path / "dist"), str(ROOT)],
        capture_output=True, text=True, timeout=600,
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = (tmp_path / "dist").glob("cybership_harness-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for expected in ("harness/_data/models/cybership2.xml", "harness/_data/models/cybership_fleet.xml",
                     "harness/_data/scenarios/turning.toml", "controllers/open_loop.py"):
        assert expected in names, sorted(names)

    site = tmp_path / "site"
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--quiet", "--target", str(site), str(wheel)],
        capture_output=True, text=True, timeout=600,
    )
    assert install.returncode == 0, install.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = dict(os.environ, PYTHONPATH=str(site), MUJOCO_GL="egl")
    code = (
        "import harness, harness.resources as r, sys; from harness.cli import main; "
        "assert harness.__file__.startswith(sys.argv[1]), harness.__file__; "
        "assert str(r.models_dir()).startswith(sys.argv[1]); "
        "sys.exit(main(['run', 'turning', '--duration', '0.5', '--out', 'out']))"
    )
    run = subprocess.run([sys.executable, "-c", code, str(site)], cwd=elsewhere, env=env, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    with np.load(elsewhere / "out" / "trajectory.npz") as npz:
        assert npz["t"][-1] == 0.5
