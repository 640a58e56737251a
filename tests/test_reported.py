"""Reported signals: what the controller says about itself (``reported_w_norm``), kept as it said it, never claimed.

A requirement on a reported signal can guide a search (a falsification's ``guides``), and nothing else: the verdicts
rest on what the harness measures. Each test below has a controller that tries to win something by what it reports.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from controllers.base import Diagnostics
from harness.campaigns.engine import row_of
from harness.cli import main
from harness.judge.requirements import Requirement, judge_requirements, reads_report
from harness.judge.signals import Base, Facts, derive
from harness.loop.runner import execute
from harness.scenarios.scenario import parse

PERIOD = 0.1


class Reporter:
    """Holds every vessel still (tau = 0) and reports ``w_norm`` as it is told: by default the number of its acts
    so far, so that the log shows which call each value came from."""

    def __init__(self, said=None):
        self.said = said if said is not None else (lambda k, n: np.full(n, float(k)))
        self.k, self.n = 0, 0

    def reset(self, n_vessels, control_period):
        self.k, self.n = 0, n_vessels

    def act(self, observation):
        self.k += 1
        return np.zeros((self.n, 3))

    @property
    def diagnostics(self):
        value = self.said(self.k, self.n)
        return None if value is None else Diagnostics(w_norm=value)


def _doc(claims=("no_collision",), duration=1.0):
    return {"name": "reported", "duration": duration, "seed": 0,
            "physics": {"timestep": 0.01, "integrator": "RK4", "control_period": PERIOD, "record_period": PERIOD},
            "fleet": {"model": "cybership2", "initial_eta": [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]],
                      "collision_distance": 1.0},
            "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}},
            "verdicts": {"claims": list(claims)}}


def _scenario(requirements, *, claims=("no_collision",), duration=1.0):
    doc = {"name": "reported", "duration": duration, "seed": 0,
           "physics": {"timestep": 0.01, "integrator": "RK4", "control_period": PERIOD, "record_period": PERIOD},
           "fleet": {"model": "cybership2", "initial_eta": [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]],
                     "collision_distance": 1.0},
           "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}},
           "requirements": [{"name": n, "formula": f} for n, f in requirements]}
    if claims is not None:
        doc["verdicts"] = {"claims": list(claims)}  # the object handed over is held to every claim, else
    return parse(doc, source="<test>")


def test_reported_signals_derive_from_the_base_as_the_controller_said_them():
    rng = np.random.default_rng(0)
    w = rng.uniform(0, 3, size=(20, 3))
    w[5, 1] = np.inf  # reported, not finite
    base = Base(np.arange(20) * PERIOD, np.zeros((20, 3, 3)), np.zeros((20, 3, 3)), np.zeros((20, 3, 3)), None,
                Facts(3, False), {"w_norm": w})
    got = derive(base, ["reported_w_norm", "reported_w_norm_2"])
    np.testing.assert_array_equal(got["reported_w_norm"], w.max(axis=1))
    np.testing.assert_array_equal(got["reported_w_norm_2"], w[:, 1])
    unreported = Base(base.t, base.eta, base.nu, base.tau, None, Facts(3, False))
    assert np.isnan(derive(unreported, ["reported_w_norm"])["reported_w_norm"]).all()


def test_the_log_keeps_each_report_at_the_step_it_describes_and_signals_npz_keeps_it(tmp_path):
    """The value at t_k is what the controller said after its act at t_k (the one whose tau is applied from t_k),
    as the recording shows it. A real run, saved and loaded back bit for bit."""
    scenario = _scenario([("small", "always (reported_w_norm <= 100.0)")])
    result = execute(scenario, Reporter())
    w = result.signals.reported["w_norm"]
    assert w.shape == (len(result.signals.t), 2)
    np.testing.assert_array_equal(w[:, 0], np.arange(1, len(w) + 1))  # 1 act at t = 0, 2 at t_1, ...
    result.signals.save(tmp_path / "signals.npz")
    back = Base.load(tmp_path / "signals.npz")
    np.testing.assert_array_equal(back.reported["w_norm"], w)
    assert result.verdicts["small"].margin == pytest.approx(100.0 - len(w), abs=1e-12)


def test_a_requirement_on_a_report_is_never_claimed_and_decides_no_status(tmp_path):
    """A controller that reports tiny weights passes no claim by it, and one that reports huge weights fails none:
    the requirement is measured and shown, not claimed; the run's status rests on no_collision alone."""
    for said, passes in ((lambda k, n: np.zeros(n), True), (lambda k, n: np.full(n, 1e9), False)):
        scenario = _scenario([("weights", "always (reported_w_norm <= 1.0)")])
        assert reads_report(scenario.requirements[0]) == ("reported_w_norm",)
        result = execute(scenario, Reporter(said))
        assert "weights" not in result.claimed and "weights" in result.not_claimed
        assert result.verdicts["weights"].passed is passes
        assert result.status == "passed"  # no_collision held, whatever the report said
        summary = result.summary()
        assert "weights" not in summary["verdicts"]
        entry = summary["not_claimed"]["weights"]
        assert entry["guide"] is True and entry["measured"]["passed"] is passes
        # a campaign's row: the requirement's columns for a guide, and nothing of it in the row's decision
        row = row_of(_Run(), {"summary": json.loads(json.dumps(summary, default=str)), "wall_s": 1.0})
        assert row["weights.passed"] is passes and row["status"] == "passed"
        assert row["worst_verdict"] == "no_collision"
        assert row["relative_margin"] == pytest.approx(row["no_collision.relative_margin"])


def test_a_run_whose_only_claim_is_a_report_is_inconclusive_never_passed(tmp_path):
    """[verdicts] claims = [] leaves only the requirement, which reads the controller's report: nothing claimed
    was judged, so the run exits 3 from the CLI, and `judge` says the same offline."""
    scenario_file = tmp_path / "s.toml"
    scenario_file.write_text(
        'extends = "paper_2014"\nduration = 2.0\n[verdicts]\nclaims = []\n'
        '[[requirements]]\nname = "weights"\nformula = "always (reported_w_norm <= 1e6)"\n')
    out = tmp_path / "r"
    junit = tmp_path / "r.xml"
    assert main(["run", str(scenario_file), "--out", str(out), "--no-recording", "--junit", str(junit)]) == 3
    from junitparser import JUnitXml, Skipped

    cases = [c for suite in JUnitXml.fromfile(str(junit)) for c in suite]
    assert [(c.name, type(c.result[0])) for c in cases] == [("run", Skipped)]  # never an empty, green file
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "inconclusive" and summary["verdicts"] == {}
    assert summary["not_claimed"]["weights"]["measured"]["passed"] is True  # the bundled law reports its weights
    assert main(["judge", str(out)]) == 3


def test_a_controller_that_reports_nothing_leaves_the_requirement_not_judged():
    scenario = _scenario([("weights", "always (reported_w_norm <= 1.0)")])
    result = execute(scenario, Reporter(lambda k, n: None if k == 4 else np.zeros(n)))  # none after act 4: t = 0.3
    assert "weights" not in result.verdicts
    assert "weights" not in result.not_judged  # it is no claim: not judged is said of it, apart
    why = result.summary()["not_claimed"]["weights"]["why"]
    assert why.endswith("not judged: reported_w_norm is what the controller reports about itself, and it reported "
                        "none at t = 0.3 s (Diagnostics.w_norm)"), why
    assert result.status == "passed"


def test_a_report_not_finite_fails_the_requirement_as_a_divergence():
    scenario = _scenario([("weights", "always (reported_w_norm <= 1.0)")])
    result = execute(scenario, Reporter(lambda k, n: np.full(n, np.nan if k >= 5 else 0.0)))
    v = result.verdicts["weights"]
    assert not v.passed and v.margin == -math.inf
    assert result.status == "passed"  # it is still no claim


class _Run:
    id, index, values, seed, refused = "r0", 0, {}, 0, None


def test_a_guide_or_a_report_is_never_the_objective_of_falsify_or_estimate(tmp_path, capsys):
    """One line naming it, exit 2, before any run: a requirement on the controller's report, and one its file
    marks guide = true (which the campaign's run texts keep marked, with the campaign's own guides)."""
    from harness.campaigns.campaign import load, make_run, values_at

    campaign = tmp_path / "c.toml"
    campaign.write_text(
        'name = "c"\nscenario = "paper_2014"\nduration = 5.0\nguides = ["listed"]\n'
        '[[vary]]\nkey = "disturbance.force"\nlow = [-0.5, 0.0, 0.0]\nhigh = [0.5, 0.0, 0.0]\n'
        '[[requirements]]\nname = "weights"\nformula = "always (reported_w_norm <= 500.0)"\n'
        '[[requirements]]\nname = "marked"\nformula = "always (min_distance >= 0.5)"\nguide = true\n'
        '[[requirements]]\nname = "listed"\nformula = "always (min_distance >= 0.6)"\n'
        '[[requirements]]\nname = "claimed"\nformula = "always (min_distance >= 0.7)"\n')
    for command, name, said in (("falsify", "weights", "reads reported_w_norm"), ("falsify", "marked", "is a guide"),
                                ("estimate", "weights", "reads reported_w_norm"), ("estimate", "marked", "is a guide"),
                                ("estimate", "listed", "is a guide")):
        out = tmp_path / f"{command}-{name}"
        code = main([command, str(campaign), "--out", str(out), "--objective", name])
        err = capsys.readouterr().err
        assert code == 2 and f"--objective: {name!r} {said}" in err and "Traceback" not in err, err
        assert not out.exists()
    spec = load(campaign, search=True)
    text = make_run(spec, 0, values_at(spec, np.full(3, 0.5))).text
    scenario = parse(__import__("tomllib").loads(text), source="<run>")
    assert {r.name: r.guide for r in scenario.requirements} == {"weights": False, "marked": True, "listed": True,
                                                                "claimed": False}
    from harness.campaigns.campaign import with_guides

    again = with_guides(spec, ["claimed"])  # falsify --guide claimed: the file's mark stays, its guides' go
    marks = {r["name"]: r.get("guide", False) for r in again.document["requirements"]}
    assert marks == {"weights": False, "marked": True, "listed": False, "claimed": True}


def test_any_leaves_out_every_guide_column_whatever_the_guides_given():
    """A row whose controller reported huge weights: the guide's columns are marked, and `any` with other guides
    named leaves them out all the same."""
    from harness.campaigns import falsify

    row = {"status": "passed", "passed": True, "relative_margin": 0.4, "worst_verdict": "no_collision",
           "no_collision.passed": True, "no_collision.margin": 0.5, "no_collision.relative_margin": 0.4,
           "x.passed": True, "x.margin": 1.0, "x.relative_margin": 0.9, "x.guide": True,
           "weights.passed": False, "weights.margin": -1e9, "weights.relative_margin": -1e9, "weights.guide": True}
    assert falsify.objective_of(row, "any", ("x",)) == (0.4, False)
    assert falsify.objective_of(row, "any") == (0.4, False)
    assert falsify._deciding_verdict(row, "any", ("x",)) == "no_collision"


def test_a_guide_marked_so_is_shown_and_never_claimed(tmp_path):
    """guide = true: a requirement that fails in every run (the closest pair is never 0 m apart) decides nothing."""
    scenario = parse({**_doc(), "requirements": [{"name": "never", "formula": "always (min_distance <= 0.0)",
                                                  "guide": True}]}, source="<test>")
    result = execute(scenario, Reporter())
    assert result.verdicts["never"].passed is False and "never" not in result.claimed
    assert result.status == "passed"
    assert result.not_claimed["never"].startswith("a guide (guide = true)")
    wrong = {**_doc(), "requirements": [{"name": "never", "formula": "always (min_distance <= 0.0)", "guide": 1}]}
    with pytest.raises(Exception, match=r"requirements\[0\]\.guide: expected true or false"):
        parse(wrong, source="<test>")


def test_a_campaigns_guides_are_judged_in_every_run_and_claimed_in_none(tmp_path, capsys):
    """A real Dask cluster: a campaign whose guide fails in every run passes on its claims (exit 0), with the
    guide's columns in results.parquet; without `guides` the same requirement is claimed, and the campaign fails."""
    import pyarrow.parquet as pq

    text = ('name = "g"\nscenario = "turning"\nruns = 2\nseed = 0\nduration = 2.0\n{guides}'
            '[[vary]]\nkey = "disturbance.force"\nlow = [0.0, 0.0, 0.0]\nhigh = [0.1, 0.0, 0.0]\n'
            '[[requirements]]\nname = "never"\nformula = "always (min_distance <= 0.0)"\n')
    for guides, code in (('guides = ["never"]\n', 0), ("", 1)):
        path = tmp_path / f"c{code}.toml"
        path.write_text(text.format(guides=guides))
        out = tmp_path / f"out{code}"
        assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == code
        rows = pq.read_table(out / "results.parquet").to_pylist()
        assert [r["never.passed"] for r in rows] == [False, False]
        assert [r["status"] for r in rows] == (["passed"] * 2 if code == 0 else ["failed"] * 2)
        assert all(r["worst_verdict"] == ("no_collision" if code == 0 else "never") for r in rows)
        stats = json.loads((out / "campaign.json").read_text())
        assert ("never" in stats["verdicts"]) is (code == 1) and ("never" in stats.get("guides", {})) is (code == 0)
