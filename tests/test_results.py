"""load_run and load_campaign give back what run and campaign wrote: compared with the files, read independently."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import harness
from harness.cli import main
from harness.outputs.results import ResultsError, load_campaign, load_run

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """2 s of the paper scenario with its recording: the region-tracking law offers its diagnostics."""
    out = tmp_path_factory.mktemp("run") / "paper"
    assert main(["run", "paper_2014", "--duration", "2", "--out", str(out)]) == 3  # 2 s: inconclusive
    return out


def test_load_run_gives_back_every_file_of_the_run_folder(paper_run):
    run = load_run(paper_run)
    assert run.summary == json.loads((paper_run / "summary.json").read_text())
    assert run.scenario == tomllib.loads((paper_run / "scenario.toml").read_text())
    assert run.timing == json.loads((paper_run / "timing.json").read_text())
    with np.load(paper_run / "trajectory.npz") as npz:
        assert sorted(run.trajectory.arrays()) == sorted(npz.files)
        for key in npz.files:
            np.testing.assert_array_equal(getattr(run.trajectory, key), npz[key])
    assert run.trajectory.eta.shape == (21, 8, 3)  # 2 s at the 0.1 s record period, 8 vessels
    assert run.passed is run.summary["passed"]
    assert run.verdicts["no_collision"]["margin"] == run.summary["verdicts"]["no_collision"]["margin"]
    assert set(run.not_judged) == {"region_tracking", "bounded"}  # 2 s is before the settle time
    assert run.recording == paper_run / "recording.rrd"
    assert harness.load_run is load_run and harness.load_campaign is load_campaign


def test_the_controllers_diagnostics_come_back_from_the_recording(paper_run):
    from tests.test_recording import _columns  # the recording test's own reader of an entity's chunks

    diagnostics = load_run(paper_run).diagnostics()
    assert {"potentials/V1", "potentials/P_i0/1", "W_norm/8", "alpha/1/u"} <= set(diagnostics)
    for name in ("potentials/V1", "W_norm/8"):
        t, rows = _columns(paper_run / "recording.rrd", f"/controller/{name}")
        np.testing.assert_array_equal(diagnostics[name].t, t)
        np.testing.assert_array_equal(diagnostics[name].values, [row[0] for row in rows])
    assert len(diagnostics["potentials/V1"].t) == 21


def test_a_run_without_a_recording_has_no_diagnostics(tmp_path):
    assert main(["run", "turning", "--duration", "1", "--out", str(tmp_path / "r"), "--no-recording"]) == 0
    run = load_run(tmp_path / "r")
    assert run.recording is None and run.diagnostics() is None


def test_infinite_margins_are_read_back_as_floats(tmp_path, paper_run):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(paper_run, copy)
    summary = json.loads((copy / "summary.json").read_text())
    summary["verdicts"]["no_collision"]["margin"] = "inf"  # as summary.json writes an infinite margin
    (copy / "summary.json").write_text(json.dumps(summary))
    assert load_run(copy).verdicts["no_collision"]["margin"] == float("inf")


@pytest.mark.slow
def test_load_campaign_gives_back_the_table_and_the_statistics(tmp_path):
    """campaigns/ci_small.toml on a real local Dask cluster, read back."""
    out = tmp_path / "c"
    assert main(["campaign", str(ROOT / "campaigns" / "ci_small.toml"), "--out", str(out), "--workers", "2"]) == 0
    campaign = load_campaign(out)
    pd.testing.assert_frame_equal(campaign.results, pd.read_parquet(out / "results.parquet"))
    assert campaign.campaign == json.loads((out / "campaign.json").read_text()) and campaign.comparison is None
    assert len(campaign.results) == campaign.campaign["runs"] == 4
    assert campaign.run_ids == sorted(campaign.results.run_id)
    first = campaign.run(campaign.results.run_id[0])
    assert first.summary == json.loads((out / "runs" / campaign.results.run_id[0] / "summary.json").read_text())
    assert first.timing is None  # a campaign's runs keep no wall times
    assert bool(campaign.results.passed[0]) == first.passed
    with pytest.raises(ResultsError, match=r"not a run folder \(no summary.json, trajectory.npz, scenario.toml\); it "
                                           r"is a campaign folder: load_campaign$"):
        load_run(out)


def test_a_folder_that_is_not_a_run_or_a_campaign_is_refused_in_one_line(tmp_path, paper_run):
    cases = [
        (lambda: load_run(tmp_path / "nowhere"), f"{tmp_path / 'nowhere'}: no such folder"),
        (lambda: load_run(tmp_path), f"{tmp_path}: not a run folder (no summary.json, trajectory.npz, scenario.toml)"),
        (lambda: load_campaign(paper_run), f"{paper_run}: not a campaign folder (no results.parquet, campaign.json or "
                                           "comparison.json); it is a run folder: load_run"),
        (lambda: load_run(paper_run / "summary.json"), f"{paper_run / 'summary.json'}: not a run folder (a file)"),
    ]
    for call, message in cases:
        with pytest.raises(ResultsError) as info:
            call()
        assert str(info.value) == message and "\n" not in str(info.value)
    import shutil

    for name, broken_text, message in [("summary.json", "{", "cannot read the run: JSONDecodeError"),
                                       ("trajectory.npz", None, "cannot read the run: BadZipFile"),
                                       ("scenario.toml", "[", "cannot read the run: TOMLDecodeError"),
                                       ("summary.json", '{"verdicts": {}}', "summary.json is not a run's summary "
                                                                           "(no passed)")]:
        broken = tmp_path / f"broken_{name}"
        shutil.copytree(paper_run, broken, dirs_exist_ok=True)
        file = broken / name
        if broken_text is None:
            file.write_bytes(file.read_bytes()[:200])  # a truncated zip, as a crash would leave it
        else:
            file.write_text(broken_text)
        with pytest.raises(ResultsError) as info:
            load_run(broken)
        assert str(info.value).startswith(f"{broken}: {message}") and "\n" not in str(info.value), info.value
    assert repr(load_run(paper_run)) == (f"Run({str(paper_run)!r}, status=inconclusive, verdicts: no_collision PASS, "
                                         "connectivity PASS)")
