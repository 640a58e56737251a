"""The campaign engine on a real Dask LocalCluster (harness/engine.py, `cybership-harness campaign`)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.stats import binomtest

from harness import campaign, engine
from harness.cli import main

SMALL = """name = "small"
scenario = "turning"
sampler = "monte_carlo"
runs = 6
seed = 1
duration = 3.0

[[vary]]
key = "truth.mass"
low = 0.8
high = 1.2

[[vary]]
key = "disturbance.force"
low = [-0.5, -0.5, 0.0]
high = [0.5, 0.5, 0.0]
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("campaign")
    path = folder / "small.toml"
    path.write_text(SMALL)
    out = folder / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "2"]) == 0
    return path, out


def test_every_run_is_a_row_and_the_statistics_are_scipys_from_the_table(small):
    path, out = small
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [r["index"] for r in table] == list(range(6)) and len({r["run_id"] for r in table}) == 6
    assert all(r["status"] == "done" for r in table)
    assert {"truth.mass", "disturbance.force[0]", "disturbance.force[1]", "seed"} <= set(table[0])
    stats = json.loads((out / "campaign.json").read_text())
    k = sum(r["no_collision.passed"] for r in table)
    ci = binomtest(k, len(table)).proportion_ci(method="exact")
    assert stats["verdicts"]["no_collision"]["ci95"] == pytest.approx([ci.low, ci.high], abs=1e-12)
    margins = np.array([r["no_collision.margin"] for r in table])
    assert stats["verdicts"]["no_collision"]["margin"]["median"] == pytest.approx(np.median(margins), abs=1e-12)


def test_a_rows_scenario_replays_with_run_bit_for_bit(small, tmp_path):
    path, out = small
    row = pq.read_table(out / "results.parquet").to_pylist()[3]
    folder = out / "runs" / row["run_id"]
    again = tmp_path / "again"
    proc = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(folder / "scenario.toml"), "--out",
                           str(again), "--no-recording"], capture_output=True, text=True,
                          env=dict(os.environ, MUJOCO_GL="egl"), timeout=300)
    assert proc.returncode == 0, proc.stderr
    with np.load(folder / "trajectory.npz") as a, np.load(again / "trajectory.npz") as b:
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])
    summary = json.loads((again / "summary.json").read_text())
    assert summary["verdicts"]["no_collision"]["margin"] == row["no_collision.margin"]


def test_an_interrupted_campaign_resumed_equals_an_uninterrupted_one(small, tmp_path):
    path, out = small
    spec = campaign.load(path)
    partial = tmp_path / "partial"
    partial.mkdir()
    seen = []
    engine.execute(spec, partial, workers=2, progress=seen.append, interrupted=lambda: len(seen) >= 2)
    first = pq.read_table(partial / "results.parquet").to_pylist()
    assert 2 <= len(first) < 6
    assert main(["campaign", str(path), "--out", str(partial), "--workers", "2", "--resume"]) == 0
    resumed = pq.read_table(partial / "results.parquet").to_pylist()
    whole = pq.read_table(out / "results.parquet").to_pylist()
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(resumed) == strip(whole)


def test_resume_refuses_another_campaigns_folder_and_bad_input_is_one_line(small, tmp_path, capsys):
    path, out = small
    other = tmp_path / "other.toml"
    other.write_text(SMALL.replace("seed = 1", "seed = 2"))
    assert main(["campaign", str(other), "--out", str(out), "--resume"]) == 2
    assert main(["campaign", str(path), "--out", str(out)]) == 2  # an earlier campaign, without --resume
    bad = tmp_path / "bad.toml"
    bad.write_text(SMALL.replace("low = 0.8", "low = 1.5"))
    assert main(["campaign", str(bad), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "made from a different campaign" in err and "--resume" in err and "vary[0].high: must be >= low" in err
    assert "Traceback" not in err and not (tmp_path / "x" / "results.parquet").exists()
