"""What a campaign's numbers mean (issue 25): every row exactly one status and the rates over the judged ones, the
paired comparison of compare, decisions that stop early, resumes that cannot mix, and campaign files checked by shape
and size. The statistics are checked against hand-worked values; the engine parts run a real Dask LocalCluster."""

from __future__ import annotations

import json
import math
import shutil

import pyarrow.parquet as pq
import pytest

from harness.campaigns import campaign, engine
from harness.campaigns.inference import SequentialDecision
from harness.cli import main


def _row(k, status, margin=1.0, fault=None, controller=None):
    row = {"run_id": f"r{k}", "index": k, "status": status, "passed": status == "passed", "fault": fault,
           "error": None, "relative_margin": None if status in ("refused", "worker_lost", "harness_error") else margin}
    if controller is not None:
        row["controller"] = controller
    if status in ("passed", "failed", "fault", "inconclusive"):
        row["no_collision.passed"] = margin > 0
        row["no_collision.margin"] = margin
    return row


# --- statuses kept apart ---------------------------------------------------------------------------------------------


def test_each_status_is_counted_and_the_rate_is_over_passed_failed_and_fault():
    rows = [_row(0, "passed", 0.5), _row(1, "passed", 0.2), _row(2, "failed", -0.1),
            _row(3, "fault", 0.9, fault="controller_exception"),  # positive margins, stopped by its exception
            _row(4, "inconclusive", 0.3), _row(5, "harness_error"), _row(6, "worker_lost"), _row(7, "refused"),
            _row(8, "fault", -math.inf, fault="non_finite_state")]
    stats = engine.statistics(rows, "h", 9)
    assert stats["counts"] == {"passed": 2, "failed": 1, "inconclusive": 1, "fault": 2, "harness_error": 1,
                               "worker_lost": 1, "refused": 1,
                               "faults": {"controller_exception": 1, "non_finite_state": 1}}
    overall = stats["overall"]
    assert (overall["passed"], overall["of"]) == (2, 5)  # passed + failed + fault; a fault is a failure
    # the faults lead the worst runs whatever their margins, then the smallest margins
    assert overall["worst_runs"] == ["r8", "r3", "r2"]
    assert overall["failed_runs"] == ["r2", "r3", "r8"]
    assert [f["run_id"] for f in overall["fault_runs"]] == ["r3", "r8"]
    assert stats["harness_error_runs"] == ["r5"] and stats["worker_lost_runs"] == ["r6"]
    assert stats["inconclusive_runs"] == ["r4"]
    # a verdict's rate: the runs that judged it (the inconclusive one among them) and the faults, which fail it
    nc = stats["verdicts"]["no_collision"]
    assert (nc["passed"], nc["of"]) == (3, 6)


def test_a_row_of_every_kind_gets_its_status():
    run = campaign.Run(0, "abc", {}, "", None, 0)
    summary = {"passed": True, "status": "passed", "fault": None, "verdicts": {}, "error": None}
    assert engine.row_of(run, {"summary": summary, "wall_s": 1.0})["status"] == "passed"
    stopped = {**summary, "passed": False, "status": "failed", "fault": {"kind": "timeout"}}
    assert (engine.row_of(run, {"summary": stopped, "wall_s": 1.0})["status"],
            engine.row_of(run, {"summary": stopped, "wall_s": 1.0})["fault"]) == ("fault", "timeout")
    assert engine.row_of(run, None, "worker_lost")["status"] == "worker_lost"
    assert engine.row_of(run, None, "harness_error: OSError: disk full")["error"] == "OSError: disk full"
    users = {"task_error": "ValueError: bad gain", "where": "/x/laws.py:3 in make", "error": "..."}
    assert engine.row_of(run, users)["status"] == "fault"  # the factory's exception: the controller's doing
    ours = {"task_error": "KeyError: 'x'", "where": None, "error": "..."}
    assert engine.row_of(run, ours)["status"] == "harness_error"
    assert engine.row_of(campaign.Run(0, "abc", {}, "", "overlap", 0), None)["status"] == "refused"
    retried = [s for s in engine.STATUSES if engine.retried({"status": s, "fault": None})]
    assert retried == ["harness_error", "worker_lost"]
    assert engine.retried({"status": "fault", "fault": "timeout"})


# --- compare: a paired test -------------------------------------------------------------------------------------------


def _wilson(k, n, z):
    """The Wilson score interval, written out (Newcombe 1998, method 10's building block)."""
    p = k / n
    centre, half = (2 * k + z * z), z * math.sqrt(z * z + 4 * k * (1 - p))
    return (centre - half) / (2 * (n + z * z)), (centre + half) / (2 * (n + z * z))


def test_compare_pairs_the_samples_judged_in_both_with_mcnemar_and_newcombe_by_hand():
    """A: 7 passed; B: 4 passed, over 10 samples judged in both; one more sample lost for B and one refused:
    excluded and counted. Cells: both passed 3, A only 4, B only 1, both failed 2."""
    a = ["passed"] * 3 + ["passed"] * 4 + ["failed"] + ["fault"] * 2 + ["passed", "refused"]
    b = ["passed"] * 3 + ["failed"] * 3 + ["fault"] + ["passed"] + ["failed"] * 2 + ["worker_lost", "refused"]
    rows = ([_row(k, s, 1.0 if s == "passed" else -1.0, controller="A") for k, s in enumerate(a)]
            + [_row(k, s, 1.0 if s == "passed" else -1.0, controller="B") for k, s in enumerate(b)])
    result = engine.comparison(rows, "h", ["A", "B"], 12)
    p = result["paired"][0]
    assert (p["samples"], p["excluded"]) == (10, 2)
    assert (p["both_passed"], p["a_passed_b_failed"], p["b_passed_a_failed"], p["both_failed"]) == (3, 4, 1, 2)
    # McNemar's exact test: two-sided binomial on the 5 discordant pairs, 4 against 1
    exact = min(1.0, 2 * sum(math.comb(5, i) for i in range(0, 2)) / 2 ** 5)
    assert p["mcnemar_p"] == pytest.approx(exact, abs=1e-12) == pytest.approx(0.375, abs=1e-12)
    # Newcombe's hybrid score interval for the paired difference, by hand
    z = 1.959963984540054
    n, pa, pb = 10, 7 / 10, 4 / 10
    l1, u1 = _wilson(7, n, z)
    l2, u2 = _wilson(4, n, z)
    e, f, g, h = 3, 4, 1, 2  # both, A only, B only, neither
    ad_bc = e * h - f * g  # 6 - 4 = 2 > 0: reduced by n / 2 and floored at 0
    phi = max(ad_bc - n / 2, 0) / math.sqrt((e + f) * (g + h) * (e + g) * (f + h))
    d = pa - pb
    low = d - math.sqrt((pa - l1) ** 2 - 2 * phi * (pa - l1) * (u2 - pb) + (u2 - pb) ** 2)
    high = d + math.sqrt((u1 - pa) ** 2 - 2 * phi * (u1 - pa) * (pb - l2) + (pb - l2) ** 2)
    assert p["difference"] == pytest.approx(0.3, abs=1e-12)
    assert p["ci95"] == pytest.approx([low, high], abs=1e-12)
    assert low < 0 < high  # 4 against 1 does not tell them apart at 95 %, and neither does McNemar


def test_the_bundled_comparisons_table_by_hand():
    """compare_damping as measured (docs/findings.md): region_tracking passed all 32 samples, backstepping none."""
    rows = ([_row(k, "passed", controller="region_tracking") for k in range(32)]
            + [_row(k, "failed", -1.0, controller="backstepping") for k in range(32)])
    p = engine.comparison(rows, "h", ["region_tracking", "backstepping"], 32)["paired"][0]
    assert p["mcnemar_p"] == pytest.approx(2 * 0.5 ** 32, rel=1e-12)  # 4.66e-10
    z = 1.959963984540054
    l1 = 32 / (32 + z * z)  # Wilson's lower limit at k = n; backstepping's upper at k = 0 is 1 - l1
    assert p["ci95"] == pytest.approx([1 - math.sqrt(2) * (1 - l1), 1.0], abs=1e-12)  # phi = 0: a margin is empty


# --- decisions that stop early ---------------------------------------------------------------------------------------


QUICK = """name = "quick"
scenario = "turning"
runs = 40
seed = 2
duration = 2.0

[[vary]]
key = "truth.mass"
low = 0.9
high = 1.1
"""


@pytest.mark.slow  # a Dask cluster
def test_decide_stops_a_campaign_once_decided_and_replays(tmp_path, capsys):
    path = tmp_path / "q.toml"
    path.write_text(QUICK.replace("runs = 40", "runs = 200"))
    code = main(["campaign", str(path), "--out", str(tmp_path / "a"), "--workers", "2", "--record", "none",
                 "--decide", "pass_rate >= 0.5"])
    out = capsys.readouterr().out
    stats = json.loads((tmp_path / "a" / "campaign.json").read_text())
    decision = stats["decision"]
    # every run passes: each pass moves the log likelihood ratio by log(0.45 / 0.55); Wald's lower bound is
    # log(0.05 / 0.95): "holds" after ceil(2.944 / 0.2007) = 15 runs, by hand
    steps = math.ceil(math.log(0.05 / 0.95) / math.log(0.45 / 0.55))
    assert steps == 15 and code == 0
    assert (decision["decision"], decision["runs"], decision["passes"], decision["samples_used"]) == (
        "holds", 15, 15, 15)
    rows = pq.read_table(tmp_path / "a" / "results.parquet").to_pylist()
    # the runs in flight when it decided may have finished, and so may runs after an early one that was slow (the
    # decision takes the runs in the campaign's order: seen in CI, when every later run of 40 finished while a
    # worker's first run started); the rest never ran
    assert 15 <= len(rows) < 200
    assert [r["index"] for r in rows][:15] == list(range(15))
    assert "decision: pass_rate >= 0.5 holds after 15 judged runs" in out
    assert main(["campaign", str(path), "--out", str(tmp_path / "b"), "--workers", "1", "--record", "none",
                 "--decide", "pass_rate >= 0.5"]) == 0
    again = json.loads((tmp_path / "b" / "campaign.json").read_text())["decision"]
    assert again == decision  # in the campaign's order: the same decision on one worker as on two


def test_bad_decide_options_are_one_line(tmp_path, capsys):
    path = tmp_path / "q.toml"
    path.write_text(QUICK)
    for extra, said in ((["--decide", "pass_rate > 0.9"], "--decide: expected"),
                        (["--decide", "pass_rate >= 0.98"], "--decide: "),
                        (["--alpha", "0.1"], "--alpha: only with --decide")):
        assert main(["campaign", str(path), "--out", str(tmp_path / "o"), *extra]) == 2
        err = capsys.readouterr().err
        assert said in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_a_decision_skips_what_was_not_judged_in_order():
    decide = SequentialDecision(0.5)
    state = engine._State(None, "h", 4, "none", None, engine._Quiet(), lambda: False, {}, decide)
    state.rows[None, 1] = _row(1, "passed")  # finished first, but sample 0 is not in yet: not fed
    state.feed()
    assert decide.runs == 0
    state.rows[None, 0] = _row(0, "inconclusive")
    state.rows[None, 2] = _row(2, "fault", fault="timeout")
    state.feed()
    assert (decide.runs, decide.passes, state.fed) == (2, 1, 3)  # 0 skipped; 1 passed; 2 a failure


# --- resume that cannot mix ------------------------------------------------------------------------------------------


LAW = """import numpy as np

class Still:
    def reset(self, n, dt):
        self.n = n

    def act(self, obs):
        return np.zeros((self.n, 3))


def make(context):
    return Still()
"""


@pytest.mark.slow  # a Dask cluster
def test_resume_from_another_folder_reruns_nothing_and_another_version_is_refused(tmp_path, monkeypatch, capsys):
    import harness

    project = tmp_path / "project"
    project.mkdir()
    (project / "still_law.py").write_text(LAW)
    (project / "s.toml").write_text('extends = "turning"\n[controller]\nkind = "python"\nfactory = "still_law:make"\n'
                                    '[verdicts]\nclaims = ["no_collision"]\n')
    (project / "c.toml").write_text('scenario = "s.toml"\nruns = 3\nduration = 1.0\n[[vary]]\nkey = "truth.mass"\n'
                                    'low = 0.9\nhigh = 1.1\n')
    out = tmp_path / "out"
    monkeypatch.chdir(project)
    assert main(["campaign", "c.toml", "--out", str(out), "--workers", "1", "--record", "none"]) == 0
    first = pq.read_table(out / "results.parquet").to_pylist()
    made = json.loads((out / "campaign.json").read_text())["versions"]
    assert made["harness"] == harness.__version__ and made["controllers"]["scenario"]["module"] == "still_law"
    moved = tmp_path / "moved"  # the project copied elsewhere, resumed from another working folder
    shutil.copytree(project, moved)
    monkeypatch.chdir(moved)
    capsys.readouterr()
    assert main(["campaign", "c.toml", "--out", str(out), "--workers", "1", "--record", "none", "--resume"]) == 0
    assert pq.read_table(out / "results.parquet").to_pylist() == first  # the same rows, wall times and all: none ran
    # the controller's source changed: another version of it
    (moved / "still_law.py").write_text(LAW + "\n# a change\n")
    monkeypatch.syspath_prepend(str(moved))
    import sys

    sys.modules.pop("still_law", None)
    assert main(["campaign", "c.toml", "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "made by cybership-harness" in err[0] and "--resume-across-versions" in err[0], err
    monkeypatch.setattr(harness, "__version__", "9.9.9")  # a version bump of the harness
    assert main(["campaign", "c.toml", "--out", str(out), "--resume"]) == 2
    assert "9.9.9" in capsys.readouterr().err
    assert main(["campaign", "c.toml", "--out", str(out), "--workers", "1", "--record", "none", "--resume",
                 "--resume-across-versions"]) == 0
    mixed = json.loads((out / "campaign.json").read_text())["resumed_across_versions"]
    assert mixed[-1]["to"]["harness"] == "9.9.9" and mixed[-1]["from"] == made


def test_a_run_id_does_not_depend_on_the_folder(tmp_path, monkeypatch):
    (tmp_path / "s.toml").write_text('extends = "turning"\n[controller]\nkind = "python"\nfactory = "law:make"\n')
    (tmp_path / "c.toml").write_text('scenario = "s.toml"\nruns = 2\n[[vary]]\nkey = "truth.mass"\nlow = 0.9\n'
                                     'high = 1.1\n')
    here = [r.id for r in campaign.expand(campaign.load(tmp_path / "c.toml"))]
    elsewhere = tmp_path / "elsewhere"
    shutil.copytree(tmp_path, elsewhere, ignore=shutil.ignore_patterns("elsewhere"))
    monkeypatch.chdir(elsewhere)
    runs = campaign.expand(campaign.load(elsewhere / "c.toml"))
    assert [r.id for r in runs] == here
    assert str(elsewhere) in runs[0].text  # the text still says where to look, on this machine


# --- campaign files checked by shape and size ------------------------------------------------------------------------


def test_a_box_is_broadcast_to_its_field_as_an_offset_is(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('scenario = "paper_2014"\nruns = 3\n[[vary]]\nkey = "disturbance.force"\nlow = -1.0\n'
                    'high = 1.0\n')
    runs = campaign.expand(campaign.load(path))
    assert all(r.refused is None for r in runs)
    for r in runs:  # every element its own draw in [-1, 1]
        values = [r.values[f"disturbance.force[{i}]"] for i in range(3)]
        assert len(set(values)) == 3 and all(-1.0 <= v <= 1.0 for v in values)


@pytest.mark.parametrize("text, said", [
    ('[[vary]]\nkey = "disturbance.force"\nlow = [-1.0, 0.0]\nhigh = [1.0, 0.0]\n',
     "vary[0].low: 2 numbers do not fit disturbance.force (shape [3]"),
    ('[[vary]]\nkey = "truth.mass"\nlow = [0.9, 0.9, 0.9]\nhigh = [1.1, 1.1, 1.1]\n',
     "vary[0].low: 3 numbers do not fit truth.mass (shape []"),
])
def test_a_box_that_does_not_fit_its_field_is_one_line_before_anything_runs(tmp_path, capsys, text, said):
    path = tmp_path / "c.toml"
    path.write_text('scenario = "paper_2014"\nruns = 3\n' + text)
    assert main(["campaign", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0], err
    assert not (tmp_path / "o").exists()


def test_a_campaign_too_large_for_its_table_is_refused_at_once(tmp_path, capsys):
    import time

    path = tmp_path / "c.toml"
    path.write_text('scenario = "paper_2014"\nruns = 1000000000000\n[[vary]]\nkey = "truth.mass"\nlow = 0.9\n'
                    'high = 1.1\n')
    start = time.perf_counter()
    assert main(["campaign", str(path), "--out", str(tmp_path / "o")]) == 2
    assert time.perf_counter() - start < 30  # a bound for a hang, not a timing: it computes nothing per run
    err = capsys.readouterr().err
    assert "runs: 1,000,000,000,000 runs is more than a campaign's table holds (1,000,000" in err


def test_a_large_campaign_is_sampled_lazily_and_says_its_size_and_time(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('scenario = "paper_2014"\nsampler = "sobol"\nruns = 1000000\n[[vary]]\nkey = "truth.mass"\n'
                    'low = 0.9\nhigh = 1.1\n')
    spec = campaign.load(path)
    import warnings

    from scipy.stats import qmc

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(1, scramble=True, seed=spec.seed).random(3000)[:, 0]  # all at once, by scipy
    chunked = [r["truth.mass"] for _, r in zip(range(3000), campaign.iter_samples(spec))]  # 1024 at a time
    assert chunked == pytest.approx(list(0.9 + 0.2 * u), abs=1e-15)
    # about 1 + 120 s x 8 vessels / 200 = 5.8 s a run
    assert campaign.estimated_seconds(1000, 120.0, 8, 2) == pytest.approx(1000 * 5.8 / 2, rel=1e-12)


# --- which uncertainty matters: a saltelli campaign -------------------------------------------------------------------


SALTELLI = """name = "which"
scenario = "turning"
sampler = "saltelli"
runs = 30
seed = 5
duration = 1.0

[[vary]]
key = "truth.mass"
low = 0.7
high = 1.3

[[vary]]
key = "disturbance.force"
low = [-0.5, 0.0, 0.0]
high = [0.5, 0.0, 0.0]
"""


@pytest.mark.slow  # a Dask cluster
def test_a_saltelli_campaign_writes_the_sobol_indices_of_its_table(tmp_path, capsys):
    from harness.campaigns.sensitivity import indices

    path = tmp_path / "s.toml"
    path.write_text(SALTELLI)
    spec = campaign.load(path)
    # d = 2 free elements (the force's y and N have zero width: no runs spent on them), blocks of 4: 30 runs afford
    # n = 7, the power of 2 below: 4
    assert spec.runs == 4 * (2 + 2)
    assert main(["campaign", str(path), "--out", str(tmp_path / "o"), "--workers", "2", "--record", "none"]) == 0
    out = tmp_path / "o"  # turning is an open loop: no_collision is its claim
    result = json.loads((out / "sensitivity.json").read_text())
    assert (out / "fig_sensitivity.png").is_file()
    rows = sorted(pq.read_table(out / "results.parquet").to_pylist(), key=lambda r: r["index"])
    assert len(rows) == spec.runs and result["runs"] == spec.runs
    import numpy as np

    u = campaign.saltelli_design(spec)  # run k is the design's point k: its values, as the table has them
    for k in (0, 7, spec.runs - 1):
        assert rows[k]["truth.mass"] == pytest.approx(0.7 + 0.6 * u[k, 0], abs=1e-12)
    assert result["axes"] == ["truth.mass", "disturbance.force[0]"]
    margins = {"no_collision": np.array([r["no_collision.margin"] for r in rows], float)}
    again = indices(result["axes"], u[:, [0, 1]], margins, seed=spec.seed)
    assert again["outputs"]["no_collision"] == result["outputs"]["no_collision"]
    assert "sensitivity of" in capsys.readouterr().out


@pytest.mark.parametrize("text, said", [
    ('[[vary]]\nkey = "seed"\nvalues = "per_run"\n[[vary]]\nkey = "truth.mass"\nlow = 0.9\nhigh = 1.1\n',
     'sampler: saltelli takes no seed = "per_run" axis'),
    ('[[vary]]\nkey = "truth.mass"\nlow = 0.9\nhigh = 1.1\n', "runs: 5 runs are fewer than the 6"),
])
def test_a_saltelli_campaign_that_cannot_be_one_is_said(tmp_path, text, said):
    from harness.scenarios.schema import ScenarioError

    path = tmp_path / "c.toml"
    path.write_text('scenario = "turning"\nsampler = "saltelli"\nruns = 5\n' + text)
    with pytest.raises(ScenarioError) as info:
        campaign.load(path)
    assert any(said in p for p in info.value.problems), info.value.problems


# --- resuming: kept, refused and rerun rows interleaved (review of issue 25) -----------------------------------------


TEN = """name = "ten"
scenario = "turning"
runs = 10
seed = 3
duration = 1.0

[[vary]]
key = "fleet.initial_eta"
values = [[[0.0, 0.0, 0.0], [12.0, 0.0, 1.57]], [[0.0, 0.0, 0.0], [12.0, 0.0, 1.57]], [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]]

[[vary]]
key = "truth.mass"
low = 0.9
high = 1.1
"""


@pytest.mark.slow  # Dask clusters
def test_a_resume_runs_only_what_it_must_and_never_a_refused_sample(tmp_path):
    import pyarrow as pa

    path = tmp_path / "ten.toml"
    path.write_text(TEN)
    out = tmp_path / "o"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1", "--record", "none"]) == 0
    first = {r["index"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}
    refused = [k for k, r in first.items() if r["status"] == "refused"]
    assert refused and not any((out / "runs" / first[k]["run_id"]).exists() for k in refused)  # never sent to run
    ran = [k for k, r in first.items() if r["status"] != "refused"]
    lost = ran[::2]  # every other run lost: interleaved with kept and refused rows
    rows = [dict(r, status="worker_lost") if k in lost else r for k, r in sorted(first.items())]
    table = pq.read_table(out / "results.parquet")
    pq.write_table(pa.Table.from_pylist(rows, schema=table.schema), out / "results.parquet")
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1", "--record", "none", "--resume"]) == 0
    again = {r["index"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}
    assert sorted(again) == list(range(10))
    for k, r in again.items():
        if k in lost:  # run again: the same margins, another wall time
            assert r["status"] == "passed" and r["no_collision.margin"] == first[k]["no_collision.margin"]
        else:  # kept as it was, wall time and all
            assert r == first[k], k


@pytest.mark.slow  # Dask clusters
def test_a_resume_with_decide_keeps_every_row_of_the_folder(tmp_path):
    path = tmp_path / "q.toml"
    path.write_text(QUICK.replace("runs = 40", "runs = 20"))
    out = tmp_path / "o"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "2", "--record", "none"]) == 0
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1", "--record", "none", "--resume",
                 "--decide", "pass_rate >= 0.5"]) == 0
    stats = json.loads((out / "campaign.json").read_text())
    assert stats["decision"]["decision"] == "holds" and stats["decision"]["samples_used"] == 15
    assert len(pq.read_table(out / "results.parquet").to_pylist()) == 20  # the 5 after the decision too


def test_an_interrupted_decision_says_so_and_exits_1(tmp_path, capsys, monkeypatch):
    from harness.loop import runner

    path = tmp_path / "q.toml"
    path.write_text(QUICK)
    import contextlib

    @contextlib.contextmanager
    def at_once():  # Ctrl-C before the first run finishes
        yield lambda: True

    monkeypatch.setattr(runner, "sigint_flag", at_once)
    assert main(["campaign", str(path), "--out", str(tmp_path / "o"), "--workers", "1", "--record", "none",
                 "--decide", "pass_rate >= 0.5"]) == 3
    assert "decision: none: interrupted" in capsys.readouterr().out
    decision = json.loads((tmp_path / "o" / "campaign.json").read_text())["decision"]
    assert decision["decision"] is None and decision["interrupted"]


def test_decide_refuses_a_grid_and_a_design(tmp_path, capsys):
    path = tmp_path / "g.toml"
    path.write_text('scenario = "turning"\nsampler = "grid"\n[[vary]]\nkey = "truth.mass"\nvalues = [0.9, 1.1]\n')
    assert main(["campaign", str(path), "--out", str(tmp_path / "o"), "--decide", "pass_rate >= 0.5"]) == 2
    assert "--decide: a grid campaign's runs in order are no random sample" in capsys.readouterr().err
    assert main(["campaign", str(path), "--out", str(tmp_path / "o"), "--resume-across-versions"]) == 2
    assert "--resume-across-versions: only with --resume" in capsys.readouterr().err
