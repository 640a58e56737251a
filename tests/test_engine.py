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


def test_a_worker_killed_mid_campaign_costs_a_retry_not_a_run(tmp_path):
    """A real `dask scheduler` and two `dask worker` processes on 127.0.0.1; one worker (with its nanny) is killed
    with SIGKILL once runs are finishing: the campaign completes on the other, every run present exactly once."""
    import signal
    import time

    path = tmp_path / "c.toml"
    path.write_text(SMALL.replace("runs = 6", "runs = 10").replace("duration = 3.0", "duration = 8.0"))
    env = dict(os.environ, MUJOCO_GL="egl", DASK_DISTRIBUTED__WORKER__DAEMON="False")
    bindir = os.path.dirname(sys.executable)
    scheduler_file = tmp_path / "scheduler.json"
    procs = []

    def start(*cmd):
        proc = subprocess.Popen([os.path.join(bindir, "dask"), *cmd], env=env, cwd=tmp_path, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(proc)
        return proc

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
              str(scheduler_file))
        for _ in range(300):  # bounded: 30 s for the scheduler to write its address
            if scheduler_file.exists() and scheduler_file.read_text().strip():
                break
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        workers = [start("worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--host",
                         "127.0.0.1") for _ in range(2)]
        out = tmp_path / "out"
        campaign_proc = subprocess.Popen([sys.executable, "-m", "harness.cli", "campaign", str(path), "--out", str(out),
                                          "--scheduler", address], env=env, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True)
        killed = False
        for line in campaign_proc.stderr:  # the progress lines; bounded by the campaign's end
            if not killed and line.startswith("runs 2/"):
                os.killpg(workers[0].pid, signal.SIGKILL)  # the worker and its nanny
                killed = True
        campaign_proc.wait(timeout=600)
        assert killed and campaign_proc.returncode in (0, 1), campaign_proc.stdout.read()
        table = pq.read_table(out / "results.parquet").to_pylist()
        assert sorted(r["index"] for r in table) == list(range(10))  # every run exactly once
        assert all(r["status"] == "done" for r in table), [r["fault"] for r in table]
    finally:
        for proc in procs:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=30)
