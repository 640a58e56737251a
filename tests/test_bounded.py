"""``bounded`` is "ultimately bounded", tested as a statistic (issue 23, item 1): Theil-Sen trends of the signals'
log-envelopes over K windows of the settled window (the growth test) and over 3 K (the fast-growth test), failed
when a lower confidence bound of a growth (Bonferroni over both tests and the 6 N signals) is beyond its factor.

It fails the issue's controller (a surge force whose amplitude grows linearly in time, which the old two-halves
ratio let through), a linear growth of 50 % over the settled window and an e-fold growth in 12 s; it passes a
stationary oscillation, the paper scenario and the bundled law under Gauss-Markov disturbances. Its statistic is
scipy's Theil-Sen on the window envelopes, recomputed here from signals recorded at every control step. The
false-alarm rate over hundreds of seeds is measured by benchmarks/bounded_characteristic.py, not here."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from scipy import stats

from harness.judge.verdicts import Monitor, table
from harness.loop import runner
from harness.resources import bundled_scenarios
from harness.scenarios.scenario import parse

FLOORS = np.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])  # m/s, m/s, rad/s, N, N, N m: written out, not imported
LN = math.log(1.25)  # Np: the default growth_factor's threshold, bounded's scale


def judged_margin(t, nu, tau, settle: float, duration: float, *, windows: int = 10, factor: float = 1.25,
                  fast_factor: float = 4.0, alpha: float = 0.01) -> tuple[float, list[np.ndarray]]:
    """``bounded``'s margin computed here from signals at every control step (t (T,), nu and tau (T, N, 3)): the
    envelopes over 3 K fine windows of [settle, duration] (the last closed), over K windows the largest of each
    three; ln(envelope + floor) against the windows' centres with scipy's Theil-Sen, its lower bound one-sided at
    alpha / (2 x 6 N), times W; the margin min over the two tests of ln(factor) - the largest lower bound. Also
    returns the (K, N, 6) and (3 K, N, 6) envelopes."""
    s = np.abs(np.concatenate([nu, tau], axis=2))
    keep = t >= settle - 1e-9
    t, s = t[keep], s[keep]
    span, fine_k = duration - settle, 3 * windows
    index = np.minimum(np.floor((t - settle + 1e-9) / (span / fine_k)).astype(int), fine_k - 1)
    fine = np.stack([s[index == k].max(axis=0) for k in range(fine_k)])
    coarse = fine.reshape(windows, 3, *fine.shape[1:]).max(axis=1)
    level = alpha / (2 * 6 * s.shape[1])
    margins = []
    for env, f in ((coarse, factor), (fine, fast_factor)):
        centres = settle + (np.arange(len(env)) + 0.5) * span / len(env)
        lows = [stats.theilslopes(np.log(env[:, i, c] + FLOORS[c]), centres, 1.0 - 2.0 * level).low_slope * span
                for i in range(env.shape[1]) for c in range(6)]
        margins.append(math.log(f) - max(lows))
    return min(margins), [coarse, fine]


class Surge:
    """A controller written here: vessel 1's surge force is f(t), nothing else."""

    def __init__(self, f):
        self.f = f

    def reset(self, n, period):
        pass

    def act(self, obs):
        tau = np.zeros((obs.n, 3))
        tau[0, 0] = self.f(obs.t)
        return tau


def one_vessel(duration: float = 120.0, **verdicts):
    """One vessel at rest, 120 s, settle 30 s, every control step recorded (the trajectory holds what was judged)."""
    return parse({
        "name": "growth", "duration": duration,
        "physics": {"timestep": 0.01, "control_period": 0.01, "record_period": 0.01},
        "fleet": {"initial_eta": [[0.0, 0.0, 0.0]]},
        "controller": {"kind": "open_loop", "params": {"segments": [{"start": 0.0, "tau": [0.0, 0.0, 0.0]}]}},
        "verdicts": {"settle_time": 30.0, **verdicts},
    })


def _check_against_scipy(result, **settings):
    tr, sc = result.trajectory, result.scenario
    margin, _ = judged_margin(tr.t, tr.nu, tr.tau, sc.verdicts["settle_time"], sc.duration, **settings)
    assert result.verdicts["bounded"].margin == pytest.approx(margin, abs=1e-12)
    return margin


def test_the_issues_linearly_growing_surge_force_fails_bounded():
    """The issue's case: X = 0.02 t sin t for 120 s, settle 30 s. The old test compared the envelopes of the two
    halves of [30, 120] s: 2.5 / 1.6 = 1.56x with the floor, under its 2x, and it passed. Over 10 windows the envelope
    grows 4-fold, and at 99 % by at least 2x: it fails."""
    result = runner.execute(one_vessel(), Surge(lambda t: 0.02 * t * math.sin(t)))
    tr = result.trajectory
    x = np.abs(tr.tau[:, 0, 0])
    halves = (x[tr.t >= 75.0 - 1e-9].max() + 0.1) / (x[(tr.t >= 30.0 - 1e-9) & (tr.t < 75.0 - 1e-9)].max() + 0.1)
    assert 1.5 < halves < 1.6  # what the two halves said
    b = result.verdicts["bounded"]
    assert not b.passed and not result.passed and result.fault is None  # nothing diverged: the growth fails
    assert b.margin < -0.4 and b.unit == "Np" and b.scale == pytest.approx(LN) and b.relative_margin < -1.0
    growth = b.detail["growth"]
    assert growth["test"] == "growth" and growth["lower_bound"] > 2.0 and growth["fitted"] > 2.5
    assert b.worst["vessels"] == [1] and b.worst["signal"] in ("u", "X")
    assert b.worst["time"] == growth["last_window_time"] >= 111.0  # in the last window, where the envelope is
    _check_against_scipy(result)
    assert "FAIL" in table(result.verdicts).splitlines()[1]


@pytest.mark.parametrize("growth, passed", [(0.10, True), (0.50, False), (1.00, False)])
def test_an_envelope_growing_linearly_by_50_percent_or_more_over_the_window_fails(growth, passed):
    """X = (1 + growth (t - 30) / 90) sin t from 30 s: +10 % passes, +50 % and +100 % fail (noise-free, the
    lower bound is near the fitted growth: 1.09x, 1.37x, 1.68x)."""
    result = runner.execute(one_vessel(), Surge(lambda t: (1.0 + growth * max(t - 30.0, 0.0) / 90.0) * math.sin(t)))
    b = result.verdicts["bounded"]
    assert b.passed is passed
    g = b.detail["growth"]
    if not passed:
        assert g["signal"] == "X" and g["fitted"] == pytest.approx(1.0 + growth, rel=0.1)
    _check_against_scipy(result)


def test_the_growth_factor_is_what_it_is_judged_against():
    """+50 % fails against the default 1.25x and passes against 1.5x."""
    f = lambda t: (1.0 + 0.5 * max(t - 30.0, 0.0) / 90.0) * math.sin(t)  # noqa: E731
    assert not runner.execute(one_vessel(), Surge(f)).verdicts["bounded"].passed
    looser = runner.execute(one_vessel(growth_factor=1.5), Surge(f))
    assert looser.verdicts["bounded"].passed and looser.verdicts["bounded"].scale == pytest.approx(math.log(1.5))
    _check_against_scipy(looser, factor=1.5)


def test_an_e_fold_growth_in_12_s_fails():
    """X = 0.05 e^(t/12) sin t, 60 s, settle 30 s: every value modest (X reaches 7.4 N), the envelope 12x in 30 s."""
    result = runner.execute(one_vessel(60.0), Surge(lambda t: 0.05 * math.exp(t / 12.0) * math.sin(t)))
    b = result.verdicts["bounded"]
    assert np.abs(result.trajectory.tau).max() < 8.0 and result.fault is None
    assert not b.passed and b.margin < -1.5 and b.detail["growth"]["lower_bound"] > 5.0
    _check_against_scipy(result)


def test_a_stationary_oscillation_passes():
    result = runner.execute(one_vessel(60.0), Surge(lambda t: 2.0 * math.sin(t) + 0.5 * math.cos(0.7 * t)))
    b = result.verdicts["bounded"]
    assert b.passed and b.margin > 0.1 and b.detail["growth"]["lower_bound"] <= 1.0
    _check_against_scipy(result)


def test_the_paper_scenario_passes_bounded(paper_result):
    """The paper's 120 s: every lower bound well below 1.25x (the quietest signal sets the margin), and the
    verdict's numbers are scipy's on the envelopes it reports."""
    result, _ = paper_result
    b = result.verdicts["bounded"]
    assert b.passed and b.unit == "Np" and b.scale == pytest.approx(LN) and b.margin > 0.3
    g = b.detail["growth"]
    assert g["lower_bound"] < 0.85 and g["windows"] == 10 and len(b.detail["windows"]) == 10
    centres = np.mean(b.detail["windows"], axis=1)
    fit = stats.theilslopes(np.log(np.array(g["envelopes"]) + g["floor"]), centres,
                            1.0 - 2.0 * b.detail["one_sided_level"])
    assert b.detail["one_sided_level"] == pytest.approx(0.01 / (2 * 6 * 8))
    assert math.log(g["lower_bound"]) == pytest.approx(fit.low_slope * 90.0, abs=1e-12)
    assert math.log(g["fitted"]) == pytest.approx(fit.slope * 90.0, abs=1e-12)
    assert b.margin == pytest.approx(LN - fit.low_slope * 90.0, abs=1e-12)  # the growth test set it


def _monitor(n=1, settle=0.0, duration=30.0, **settings):
    return Monitor(n=n, L=1.0, g_edges=np.zeros((0, 2)), R=None, r0=None, duration=duration, settle_time=settle,
                   region_tolerance=0.1, bound=1e9, growth_window=0.0, **settings)


def _feed(m, t, x):
    """Steps at times t with vessel 1's |X| = x (everything else at rest, vessel 2 still)."""
    eta = np.zeros((m.n, 3))
    eta[:, 0] = 3.0 * np.arange(m.n)
    for tk, xk in zip(t, x):
        tau = np.zeros((m.n, 3))
        tau[0, 0] = xk
        m.update(float(tk), eta, np.zeros((m.n, 3)), tau, None)


def test_an_exactly_exponential_envelope_gives_the_hand_derived_margin():
    """|X| + 0.1 = e^(b t) exactly in each of the 30 fine windows of [0, 30] s (b = 1/60 per s: e^0.5 = 1.649x over
    the window): every pairwise slope is b, in both tests (over 10 windows too: the largest of each three is its
    last), so every bound is b W = 0.5 Np, and the margin is ln 1.25 - 0.5 = -0.2769 Np, -124 % of the scale."""
    m = _monitor()
    t = np.round(np.arange(3001) * 0.01, 10)
    window = np.minimum(np.floor((t + 1e-9) / 1.0), 29)
    _feed(m, t, np.exp((window + 0.5) / 60.0) - 0.1)
    b = m.verdicts()["bounded"]
    assert b.margin == pytest.approx(LN - 0.5, abs=1e-12) and not b.passed
    assert b.relative_margin == pytest.approx((LN - 0.5) / LN, abs=1e-12)
    g = b.detail["growth"]
    assert g["lower_bound"] == pytest.approx(math.exp(0.5)) == g["fitted"]
    assert g["upper_bound"] == pytest.approx(g["fitted"])
    assert (g["test"], g["signal"], b.worst["vessels"]) == ("growth", "X", [1])
    assert b.worst["time"] == pytest.approx(29.0)  # the last window's first step: its largest |X|, first reached


def test_the_lower_bound_is_sens_order_statistic_of_the_pairwise_slopes_at_the_bonferroni_level():
    """By hand for K = 10 (45 pairwise slopes), two vessels (2 tests x 12 signals, one-sided 0.01 / 24 each): Sen's
    interval (scipy's normal approximation to Kendall's S, variance 10 x 9 x 25 / 18 = 125) takes the slope of rank
    round((45 + z sqrt(125)) / 2) - 1 from the bottom, z the one-sided quantile; the margin is scipy's."""
    rng = np.random.default_rng(7)
    m = _monitor(n=2)
    t = np.round(np.arange(3001) * 0.01, 10)
    fine = np.minimum(np.floor((t + 1e-9) / 1.0), 29).astype(int)
    levels = rng.uniform(0.5, 2.0, 30)  # one |X| per fine window, a noisy trend-free envelope
    _feed(m, t, levels[fine])
    z = stats.norm.ppf(0.01 / 24)
    rank = int(np.round((45 + z * math.sqrt(125.0)) / 2.0)) - 1
    coarse = np.log(levels.reshape(10, 3).max(axis=1) + 0.1)
    centres = 1.5 + 3.0 * np.arange(10)
    slopes = np.sort([(coarse[j] - coarse[i]) / (centres[j] - centres[i]) for i in range(10) for j in range(i + 1, 10)])
    growth_test = m.trend()[0]
    assert growth_test[0, 0, 3] == pytest.approx(30.0 * slopes[rank], abs=1e-12)  # vessel 1's X
    assert m.one_sided_level == pytest.approx(0.01 / 24)
    expected, _ = judged_margin(t, np.zeros((len(t), 2, 3)), np.stack([np.c_[levels[fine], 0 * t, 0 * t],
                                                                       np.zeros((len(t), 3))], axis=1), 0.0, 30.0)
    assert m.margins()["bounded"] == pytest.approx(expected, abs=1e-12)


def test_bounded_waits_for_the_last_window_and_says_why():
    """A run that stops in the last window is not judged (a window cut short has a smaller envelope); too few
    windows, or windows without a control step, are not judged either, each with its reason."""
    m = _monitor(duration=30.0)
    t = np.round(np.arange(2951) * 0.01, 10)  # to 29.5 s: the last of the 30 fine windows begun, not complete
    _feed(m, t, np.ones(len(t)))
    assert "bounded" not in m.margins()
    assert m.not_judged()["bounded"] == ("the run ends at t = 29.5 s, before the end of the settled window [0, 30] s: "
                                         "growth is judged on its 10 windows complete (the last from 27 s); nothing "
                                         "diverged")
    _feed(m, [30.0], [1.0])
    assert "bounded" in m.margins() and "bounded" not in m.not_judged()
    few = _monitor(growth_windows=2)
    _feed(few, t, np.ones(len(t)))
    assert few.not_judged()["bounded"].startswith("growth_windows = 2: a trend needs at least 3 windows")
    sparse = _monitor()
    _feed(sparse, np.arange(0.0, 30.1, 2.0), np.ones(16))  # a control step every 2 s, fine windows of 1 s
    assert sparse.not_judged()["bounded"].startswith("14 of the 30 windows of 1 s of the settled window")


def test_divergence_still_fails_with_minus_infinity():
    m = _monitor()
    t = np.round(np.arange(3001) * 0.01, 10)
    _feed(m, t, np.ones(len(t)))
    assert m.verdicts()["bounded"].passed
    m.update(12.0, np.zeros((1, 3)), np.full((1, 3), np.inf), np.zeros((1, 3)), None)
    b = m.verdicts()["bounded"]
    assert not b.passed and b.margin == -math.inf and b.worst["time"] == 12.0 and b.unit == "Np"


GAUSS_MARKOV = {"kind": "gauss_markov", "mean": [0.0, 0.0, 0.0], "sigma": [0.5, 0.5, 0.1], "time_constant": 10.0,
                "period": 0.5}  # as benchmarks/bounded_characteristic.py has it


@pytest.mark.parametrize("seed", range(5))
def test_the_bundled_law_under_a_gauss_markov_disturbance_passes(seed):
    """The paper's scenario, 60 s (a 30 s settled window), under a Gauss-Markov disturbance: the law's responses
    are bounded, and the test says so (over 100 seeds and 120 s: the benchmark)."""
    doc = tomllib.loads(bundled_scenarios()["paper_2014"].read_text())
    doc.update(duration=60.0, seed=seed, disturbance=dict(GAUSS_MARKOV))
    result = runner.execute(parse(doc))
    b = result.verdicts["bounded"]
    assert b.passed and b.margin > 0.2, b.summary


def test_the_judges_theil_sen_is_scipys():
    """harness.judge.verdicts.theil_sen (written out so that a run does not import scipy.stats) against
    scipy.stats.theilslopes: slope and Sen's bounds equal on random samples, on samples with ties in y and in x,
    on constant ones, at several confidence levels, and with NaN in y."""
    from harness.judge.verdicts import theil_sen

    rng = np.random.default_rng(27)
    cases = []
    for k in (2, 3, 10, 30, 31):
        x = np.sort(rng.uniform(0.0, 100.0, k))
        cases += [(rng.normal(size=k), x), (np.round(rng.normal(size=k), 1), x), (np.full(k, 0.3), x),
                  (rng.normal(size=k), np.round(x / 20.0) * 20.0)]
    cases.append((np.array([0.1, np.nan, 0.4, 0.2, np.nan]), np.arange(5.0)))
    for y, x in cases:
        for confidence in (0.95, 1.0 - 2.0 * 0.01 / 96, 0.999999):
            ours = theil_sen(y, x, confidence)
            r = stats.theilslopes(y, x, confidence)
            np.testing.assert_array_equal(ours, (r.low_slope, r.slope, r.high_slope), err_msg=f"{y}, {x}")


def test_a_run_judges_bounded_without_importing_scipy_stats():
    """What theil_sen is written out for: a run of the paper scenario, in a fresh process, judges bounded and never
    imports scipy.stats (0.6 s of a 3 s run)."""
    import subprocess
    import sys

    code = ("import sys; from harness.loop import runner; from harness.resources import bundled_scenarios; "
            "from harness.scenarios.scenario import load; "
            "r = runner.execute(load(bundled_scenarios()['paper_2014'])); "
            "print('bounded' in r.verdicts, 'scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True", "False"], out.stdout
