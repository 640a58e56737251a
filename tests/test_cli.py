"""The command line, typed as a new user would type it."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from harness.resources import bundled_scenarios


def _cli(*args, cwd=None):
    env = dict(os.environ, MUJOCO_GL="egl")
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=300
    )


def test_run_a_bundled_manoeuvre_writes_the_trajectory(tmp_path):
    out = tmp_path / "turning"
    result = _cli("run", "turning", "--out", str(out), "--duration", "3")
    assert result.returncode == 0, result.stderr
    with np.load(out / "trajectory.npz") as npz:
        assert set(npz.files) == {"t", "eta", "nu", "tau"}
        t, eta, nu, tau = npz["t"], npz["eta"], npz["nu"], npz["tau"]
    np.testing.assert_allclose(t, np.arange(31) * 0.1, rtol=0, atol=1e-12)  # every record_period, t=0 to the end
    assert t[0] == 0.0 and t[-1] == 3.0
    assert eta.shape == nu.shape == tau.shape == (31, 2, 3)
    np.testing.assert_array_equal(eta[0], [[0.0, 0.0, 0.0], [12.0, 0.0, 1.57]])
    np.testing.assert_allclose(nu[0], [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]], atol=1e-15)
    np.testing.assert_array_equal(tau[:, 0], np.tile([2.0, 0.0, 0.0], (31, 1)))  # the first segment until 10 s
    assert eta[-1, 0, 0] > 0.1  # it moved


def test_duration_override_and_a_final_time_off_the_record_grid(tmp_path):
    result = _cli("run", str(bundled_scenarios()["turning"]), "--out", str(tmp_path / "r"), "--duration", "0.25")
    assert result.returncode == 0, result.stderr
    with np.load(tmp_path / "r" / "trajectory.npz") as npz:
        np.testing.assert_allclose(npz["t"], [0.0, 0.1, 0.2, 0.25], atol=1e-12)


def test_an_invalid_scenario_exits_2_with_one_line_and_no_traceback(tmp_path):
    bad = tmp_path / "typo.toml"
    bad.write_text(bundled_scenarios()["turning"].read_text().replace("duration =", "duraton ="))
    result = _cli("run", str(bad), "--out", str(tmp_path / "r"))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert lines == [f"error: {bad}: duraton: unknown key (did you mean 'duration'?)", f"error: {bad}: duration: missing (s): simulated time; a multiple of physics.control_period"]
    assert "Traceback" not in result.stderr + result.stdout
    assert not (tmp_path / "r").exists()


def test_a_missing_file_and_an_unknown_name_exit_2(tmp_path):
    for spec in (str(tmp_path / "nope.toml"), "turnign"):
        result = _cli("run", spec, "--out", str(tmp_path / "r"))
        assert result.returncode == 2
        assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr
    assert "did you mean 'turning'" in result.stderr


def test_an_earlier_run_is_not_overwritten_without_overwrite(tmp_path):
    out = tmp_path / "r"
    assert _cli("run", "turning", "--out", str(out), "--duration", "0.1").returncode == 0
    before = (out / "trajectory.npz").read_bytes()
    refused = _cli("run", "turning", "--out", str(out), "--duration", "0.2")
    assert refused.returncode == 2 and "--overwrite" in refused.stderr
    assert (out / "trajectory.npz").read_bytes() == before
    assert _cli("run", "turning", "--out", str(out), "--duration", "0.2", "--overwrite").returncode == 0


def test_models_are_reported_current():
    result = _cli("models")
    assert result.returncode == 0 and "up to date" in result.stdout


def test_a_run_writes_all_its_files_and_exits_by_its_verdicts(tmp_path):
    import json

    out = tmp_path / "r"
    result = _cli("run", "turning", "--out", str(out), "--duration", "2")
    assert result.returncode == 0, result.stderr
    assert {p.name for p in out.iterdir()} == {"trajectory.npz", "signals.npz", "summary.json", "timing.json",
                                               "recording.rrd", "scenario.toml"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "turning" and summary["passed"] is True
    assert set(summary["verdicts"]) == {"no_collision"}  # no target, no links: those are left out; an open loop
    assert summary["not_judged"] == {} and set(summary["not_claimed"]) == {"bounded"}  # claims no bound (Theorem 1)
    assert summary["status"] == "passed"
    for v in summary["verdicts"].values():
        assert set(v) >= {"passed", "margin", "detail"}
    assert "no_collision" in result.stdout and "PASS" in result.stdout
    assert "duration = 2.0" in (out / "scenario.toml").read_text()
    # a run whose claims fail exits 1, with its files written
    head_on = tmp_path / "head_on.toml"
    head_on.write_text(
        'duration = 12.0\n[fleet]\ninitial_eta = [[0.0, 0.0, 0.0], [6.0, 0.0, 3.14159]]\n'
        '[controller]\nkind = "open_loop"\n[controller.params]\nsegments = [{ start = 0.0, tau = [2.0, 0.0, 0.0] }]\n'
    )
    failed = _cli("run", str(head_on), "--out", str(tmp_path / "h"), "--no-recording")
    assert failed.returncode == 1 and "FAIL" in failed.stdout
    assert json.loads((tmp_path / "h" / "summary.json").read_text())["passed"] is False
    assert not (tmp_path / "h" / "recording.rrd").exists()


def test_plot_writes_the_figures_of_a_run(tmp_path):
    out = tmp_path / "p"
    assert _cli("run", "paper_2014", "--out", str(out), "--duration", "3", "--no-recording").returncode == 3  # short
    result = _cli("plot", str(out))
    assert result.returncode == 0, result.stderr
    for name in ("fig_trajectories.png", "fig_potentials.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    missing = _cli("plot", str(tmp_path))
    assert missing.returncode == 2 and "not a run folder (no summary.json, trajectory.npz, scenario.toml)" in missing.stderr
    assert "Traceback" not in missing.stderr


def test_vessels_sizes_a_lattice_and_is_refused_elsewhere(tmp_path):
    ok = _cli("run", "lattice", "--vessels", "9", "--duration", "0.5", "--out", str(tmp_path / "l"), "--no-recording")
    assert ok.returncode == 3, ok.stderr  # 0.5 s: region_tracking not judged, inconclusive
    with np.load(tmp_path / "l" / "trajectory.npz") as npz:
        assert npz["eta"].shape[1] == 9
    assert "count = 9" in (tmp_path / "l" / "scenario.toml").read_text()
    refused = _cli("run", "turning", "--vessels", "9", "--out", str(tmp_path / "t"))
    assert refused.returncode == 2 and "no fleet.lattice" in refused.stderr and "Traceback" not in refused.stderr


def test_a_seed_override_is_written_into_the_run_folders_scenario(tmp_path):
    """A file without a seed line gets one (top-level keys go before the first table), and it reads back."""
    import tomllib

    path = tmp_path / "noseed.toml"
    path.write_text('duration = 0.1\n[fleet]\ninitial_eta = [[0.0, 0.0, 0.0]]\n'
                    '[controller]\nkind = "open_loop"\n[controller.params]\nsegments = [{ start = 0.0, tau = [1.0, 0.0, 0.0] }]\n')
    result = _cli("run", str(path), "--seed", "4", "--out", str(tmp_path / "r"), "--no-recording")
    # one open-loop vessel makes no claim: the run is inconclusive, never passed
    assert result.returncode == 3 and "the run makes no claim" in result.stdout, result.stderr
    copy = tomllib.loads((tmp_path / "r" / "scenario.toml").read_text())
    assert copy["seed"] == 4 and copy["fleet"]["initial_eta"] == [[0.0, 0.0, 0.0]]
